"""Layout and batch studies: a sweep file names a base scene and what varies; every job is the base
scene with one set of overrides, solved with one method; engines run the jobs in worker
processes (:class:`LocalEngine`) or on a Ray cluster (:class:`RayEngine`).

A job's result is one JSON record under ``DIR/jobs/<job id>.json``, written atomically by the
driver as the job comes back; the id is a hash of the resolved scene (with the contents of its
path and URDF files), the overrides and the method, so a rerun skips what is done and a job's
seed (from its id) is the same on every engine and worker. docs/sweeps.md has the file format.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import glob
import hashlib
import io
import itertools
import json
import math
import os
import signal
import time
import tomllib
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._network import is_loopback
from .exceptions import InputError, RedundantMBDError, SweepError
from .results import result_to_dict, write_json_atomic, write_text_atomic
from .scene_keys import check_scene_value

#: Schema of a job record (``DIR/jobs/<id>.json``).
JOB_SCHEMA = "redundant_mbd.sweep-job/1"
#: The sweep file's method that stands for the library's default method.
DEFAULT = "default"
#: Thread counts of a worker: one job per core, nothing oversubscribed (Ray sets
#: ``OMP_NUM_THREADS`` for its tasks, not numba's or the library's own).
WORKER_ENV = {
    "NUMBA_NUM_THREADS": "1",
    "REDUNDANT_MBD_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
#: Test hook: a worker that finds this variable set creates the file it names and kills itself
#: in the middle of its job (once: the file's existence is the claim), as a lost worker would;
#: ``always``: every worker kills itself.
FAULT_ENV = "REDUNDANT_MBD_SWEEP_FAULT"
#: Attempts of a job whose worker died, beyond the first.
DEFAULT_RETRIES = 3

_TOP_KEYS = ("scene", "method", "solver", "grid", "random", "paths")


@dataclass(frozen=True)
class Job:
    """One solve of a sweep.

    Attributes:
        id: The job's id (hex): a hash of ``scene`` with the contents of its files, the
            overrides and the method.
        overrides: Scene key paths and their values (the sweep file's order).
        path: The path file of this job when the sweep has ``[paths]``, else None.
        method: The solver's name (``default``: the library's default method).
        scene: The resolved scene table (the base scene with the overrides).
        scene_file: The base scene file (anchors the scene's relative paths).
    """

    id: str
    overrides: dict[str, Any]
    path: str | None
    method: str
    scene: dict[str, Any]
    scene_file: str

    @property
    def seed(self) -> int:
        """The job's random seed, from its id (the same on every engine and worker)."""
        return int(self.id[:15], 16)


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file.

    Attributes:
        file: The sweep file.
        scene_file: The base scene.
        method: The method of every job.
        jobs: The jobs (grid product x random samples x path files, in that nesting).
        keys: The overridden scene keys (columns of the table), ``path`` last when the sweep
            has ``[paths]``.
        kind: ``grid``, ``random`` or ``grid+random`` (how the plot shows it).
    """

    file: Path
    scene_file: Path
    method: str
    jobs: tuple[Job, ...]
    keys: tuple[str, ...]
    kind: str


def load_sweep(file: str | Path) -> Sweep:
    """Parse and check a sweep file; every job's scene table is resolved (not yet validated as
    a scene: a job whose scene is invalid is a recorded failure when it runs).

    Raises:
        SweepError: Unreadable file or TOML, an unknown key, a key path that is not a scene key
            or a value of the wrong type, an empty grid or list, ``count <= 0``, a random
            distribution that is not ``uniform = [low, high]`` or ``choice = [...]``, a path
            glob that matches nothing, an unknown method; one line naming the file and key.
    """
    file = Path(file)
    raw = _read_sweep(file)
    scene_file, base, method = _base_scene(raw, file)
    axes = _grid_axes(raw.get("grid"), file)
    samples = _random_samples(raw.get("random"), file)
    paths = _path_files(raw.get("paths"), file)
    if not axes and not samples and paths is None:
        raise SweepError(f"{file}: nothing varies: give [grid], [random] or [paths]")
    keys = [k for k, _ in axes]
    for sample in samples[:1]:
        keys += [k for k in sample if k not in keys]
    kind = "+".join(w for w, on in (("grid", bool(axes)), ("random", bool(samples))) if on)
    jobs = _jobs(base, scene_file, method, axes, keys, samples, paths)
    ids = Counter(j.id for j in jobs)
    twice = [i for i, n in ids.items() if n > 1]
    if twice:
        first = next(j for j in jobs if j.id == twice[0])
        raise SweepError(
            f"{file}: {len(twice)} jobs repeat another one (e.g. {first.overrides}): "
            "a grid or choice lists a value twice"
        )
    return Sweep(
        file=file,
        scene_file=scene_file,
        method=method,
        jobs=tuple(jobs),
        keys=tuple(keys) + (("path",) if paths is not None else ()),
        kind=kind or "paths",
    )


def _read_sweep(file: Path) -> dict[str, Any]:
    """The sweep file's TOML, its top-level keys checked."""
    try:
        raw = tomllib.loads(file.read_text())
    except FileNotFoundError:
        raise SweepError(f"{file}: sweep file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"{file}: cannot read sweep file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{file}: invalid TOML: {exc}") from None
    for key in raw:
        if key not in _TOP_KEYS:
            raise SweepError(f"{file}: unknown key {key!r}; valid keys: {sorted(_TOP_KEYS)}")
    return raw


def _base_scene(raw: dict[str, Any], file: Path) -> tuple[Path, dict[str, Any], str]:
    """``(scene file, its TOML with the sweep's [solver] table applied, method)``; the base
    scene validated, as every job starts from it."""
    from .scene import Scene
    from .solvers.methods import METHODS

    if not isinstance(raw.get("scene"), str) or not raw["scene"]:
        raise SweepError(f"{file}: 'scene' must name the base scene file (a non-empty string)")
    scene_file = (file.parent / raw["scene"]).resolve()
    try:
        base = tomllib.loads(scene_file.read_text())
    except FileNotFoundError:
        raise SweepError(f"{file}: scene {raw['scene']!r}: file not found ({scene_file})") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(f"{file}: scene {raw['scene']!r}: {exc}") from None
    method = raw.get("method", DEFAULT)
    if method != DEFAULT and method not in METHODS:
        raise SweepError(
            f"{file}: method {method!r} is unknown; choose {DEFAULT} or one of {', '.join(METHODS)}"
        )
    solver = raw.get("solver", {})
    if not isinstance(solver, dict):
        raise SweepError(f"{file}: [solver] must be a table")
    base.setdefault("solver", {})
    for key, value in _flatten(solver, "solver"):
        _check(key, value, file)
        _set(base, key, value)
    try:
        Scene.from_dict(copy.deepcopy(base), scene_file)
    except RedundantMBDError as exc:
        raise SweepError(f"{file}: scene {raw['scene']!r}: {exc}") from None
    return scene_file, base, method


def _grid_axes(grid: Any, file: Path) -> list[tuple[str, list[Any]]]:
    """The ``[grid]`` table's ``(key path, values)``, each value checked; [] without one."""
    axes: list[tuple[str, list[Any]]] = []
    if grid is None:
        return axes
    if not isinstance(grid, dict) or not grid:
        raise SweepError(f"{file}: [grid] is empty: give scene key paths with lists of values")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepError(f"{file}: grid.{key} must be a non-empty list of values")
        for v in values:
            _check(key, v, file, f"grid.{key}")
        axes.append((key, values))
    return axes


def _jobs(
    base: dict[str, Any],
    scene_file: Path,
    method: str,
    axes: list[tuple[str, list[Any]]],
    keys: list[str],
    samples: list[dict[str, Any]],
    paths: list[str] | None,
) -> list[Job]:
    """One job per grid point, random sample and path file: the base scene with its values."""
    hashes: dict[Path, str] = {}
    jobs = []
    for point in itertools.product(*(values for _, values in axes)):
        for sample in samples or [{}]:
            for path in paths or [None]:  # type: ignore[list-item]
                overrides = dict(zip(keys, point, strict=False))
                overrides.update(sample)
                scene = copy.deepcopy(base)
                for key, value in overrides.items():
                    _set(scene, key, value)
                if path is not None:
                    scene.setdefault("path", {})["file"] = path
                jobs.append(
                    Job(
                        id=_job_id(scene, scene_file, overrides, method, hashes),
                        overrides=overrides,
                        path=path,
                        method=method,
                        scene=scene,
                        scene_file=str(scene_file),
                    )
                )
    return jobs


def _flatten(table: dict[str, Any], prefix: str) -> Iterator[tuple[str, Any]]:
    """``(key path, value)`` of a nested table's leaves (``solver.scp`` stays one table)."""
    for key, value in table.items():
        path = f"{prefix}.{key}"
        if isinstance(value, dict) and path == "solver.scp":
            yield from _flatten(value, path)
        else:
            yield path, value


def _check(key: str, value: Any, file: Path, where: str | None = None) -> None:
    if key == "path.file":
        raise SweepError(f"{file}: {where or key}: give path files in [paths] files = [...]")
    try:
        check_scene_value(key, value, file)
    except InputError as exc:
        text = str(exc)
        if where and where != key:
            text = text.replace(f"{file}: ", f"{file}: {where}: ", 1)
        raise SweepError(text) from None


def _set(table: dict[str, Any], key: str, value: Any) -> None:
    *parents, name = key.split(".")
    for part in parents:
        table = table.setdefault(part, {})
    table[name] = copy.deepcopy(value)


def _random_samples(table: Any, file: Path) -> list[dict[str, Any]]:
    """The ``[random]`` table's samples (seeded): ``count`` dicts of key -> value."""
    if table is None:
        return []
    if not isinstance(table, dict):
        raise SweepError(f"{file}: [random] must be a table")
    count, seed = table.get("count"), table.get("seed", 0)
    if isinstance(count, bool) or not isinstance(count, int) or count <= 0:
        raise SweepError(f"{file}: random.count must be an integer > 0, got {count!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"{file}: random.seed must be an integer >= 0, got {seed!r}")
    specs = {k: v for k, v in table.items() if k not in ("count", "seed")}
    if not specs:
        raise SweepError(f"{file}: [random] names no scene key to sample")
    rng = np.random.default_rng(seed)
    columns: dict[str, list[Any]] = {}
    for key, spec in specs.items():
        where = f"random.{key}"
        if (
            not isinstance(spec, dict)
            or len(spec) != 1
            or next(iter(spec))
            not in (
                "uniform",
                "choice",
            )
        ):
            raise SweepError(
                f"{file}: {where} must be {{ uniform = [low, high] }} or "
                f"{{ choice = [value, ...] }}, got {spec!r}"
            )
        if "choice" in spec:
            values = spec["choice"]
            if not isinstance(values, list) or not values:
                raise SweepError(f"{file}: {where}.choice must be a non-empty list")
            for v in values:
                _check(key, v, file, where)
            columns[key] = [copy.deepcopy(values[i]) for i in rng.integers(len(values), size=count)]
            continue
        bounds = spec["uniform"]
        low, high = bounds if isinstance(bounds, list) and len(bounds) == 2 else (None, None)
        try:
            lo, hi = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        except (TypeError, ValueError):
            lo = hi = np.zeros(0)
        if (
            lo.shape != hi.shape
            or lo.size == 0
            or not (np.all(np.isfinite(lo)) and np.all(lo <= hi))
        ):
            raise SweepError(
                f"{file}: {where}.uniform must be [low, high] with low <= high (numbers or "
                f"lists of one length), got {bounds!r}"
            )
        draws = rng.uniform(lo, hi, size=(count, *lo.shape))
        values = [d.tolist() for d in draws]
        _check(key, values[0], file, where)
        columns[key] = values
    return [{k: columns[k][i] for k in specs} for i in range(count)]


def _path_files(table: Any, file: Path) -> list[str] | None:
    if table is None:
        return None
    if not isinstance(table, dict) or set(table) != {"files"}:
        raise SweepError(f'{file}: [paths] takes one key, files = ["glob", ...]')
    patterns = table["files"]
    if (
        not isinstance(patterns, list)
        or not patterns
        or not all(isinstance(p, str) and p for p in patterns)
    ):
        raise SweepError(f"{file}: paths.files must be a non-empty list of file globs")
    out: list[str] = []
    for pattern in patterns:
        found = sorted(glob.glob(str(file.parent / pattern)))
        if not found:
            raise SweepError(f"{file}: paths.files: {pattern!r} matches no file")
        out += [str(Path(f).resolve()) for f in found if str(Path(f).resolve()) not in out]
    return out


def _job_id(
    scene: dict[str, Any],
    scene_file: Path,
    overrides: dict[str, Any],
    method: str,
    hashes: dict[Path, str],
) -> str:
    """Hash of the resolved scene with the contents of the files it names (not where they
    are), the overrides and the method."""
    # Files enter by their contents, not by where they are (the same id on every machine).
    located = copy.deepcopy(scene)
    for key, name in _file_keys(scene):
        target = (scene_file.parent / name).resolve()
        if target.is_file():
            if target not in hashes:
                hashes[target] = hashlib.sha256(target.read_bytes()).hexdigest()
            _set(located, key, {"sha256": hashes[target]})
    doc = {
        "schema": JOB_SCHEMA,
        "scene": located,
        "overrides": {k: v for k, v in overrides.items() if k not in dict(_file_keys(scene))},
        "method": method,
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _file_keys(scene: dict[str, Any]) -> Iterator[tuple[str, str]]:
    for arm in ("tool_arm", "workpiece_arm"):
        urdf = scene.get(arm, {}).get("urdf")
        if isinstance(urdf, str):
            yield f"{arm}.urdf", urdf
    name = scene.get("path", {}).get("file")
    if isinstance(name, str):
        yield "path.file", name


# --- one job --------------------------------------------------------------------------------


def run_job(job: Job) -> dict[str, Any]:
    """Solve one job: its record (``status`` ``ok`` with one entry per start, or ``failed``
    with a one-line ``reason``). Errors of the job's own input (an invalid scene, IK that
    fails, a method whose extra is missing) are failures, not exceptions."""
    from .scene import Scene
    from .solvers.methods import DEFAULT_METHOD
    from .solvers.registry import solve as solve_method

    began = time.perf_counter()
    record = _record(job, "ok", None)
    try:
        scene = Scene.from_dict(copy.deepcopy(job.scene), Path(job.scene_file))
        problem = scene.problem
        guesses = [scene.initial_guess(s) for s in scene.starts]
        _fault_hook()
        method = DEFAULT_METHOD if job.method == DEFAULT else job.method
        results = solve_method(
            method,
            problem,
            np.stack([g.theta0 for g in guesses]),
            scene.solver,
            rng=job.seed,
            method_settings=scene.scp if method in ("scp", "mbd-scp") else None,
        )
        for k, (start, result) in enumerate(zip(scene.starts, results, strict=True)):
            planar = np.ndim(start) == 0
            doc = result_to_dict(
                result,
                problem,
                job.scene_file,
                float(start) if planar else None,  # type: ignore[arg-type]
                job.seed,
                method=method,
            )
            if not planar:
                doc["tool_rpy"] = [float(v) for v in start]  # type: ignore[union-attr]
            record["starts"].append({"start": k, "result": doc})
    except (RedundantMBDError, ImportError) as exc:
        record.update(status="failed", reason=_one_line(exc))
    except Exception as exc:
        record.update(status="failed", reason=_one_line(exc, type(exc).__name__ + ": "))
    record["runtime_s"] = time.perf_counter() - began
    record["worker"] = _worker()
    return record


def _worker() -> dict[str, Any]:
    """Where a job ran: host, process and its thread counts (the library's own; numba's, or
    None where the job did not use numba)."""
    import platform
    import sys

    from .fast import THREADS

    numba = sys.modules.get("numba")
    return {
        "host": platform.node(),
        "pid": os.getpid(),
        "threads": THREADS,
        "numba_threads": numba.config.NUMBA_NUM_THREADS if numba is not None else None,
    }


def _one_line(exc: BaseException, prefix: str = "") -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return prefix + text


def _fault_hook() -> None:
    marker = os.environ.get(FAULT_ENV)
    if not marker:
        return
    if marker == "always":
        os.kill(os.getpid(), signal.SIGKILL)
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return
    os.close(fd)
    os.kill(os.getpid(), signal.SIGKILL)


def _worker_init() -> None:
    """A local worker: no Ctrl-C of its own (the driver stops the pool)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# --- engines --------------------------------------------------------------------------------

#: ``engine(jobs, on_record)``: runs the jobs, calls ``on_record(record)`` in the driver as
#: each one comes back, and ``on_running(n)`` with the jobs in flight.
RecordSink = Callable[[dict[str, Any]], None]


def _record(job: Job, status: str, reason: str | None) -> dict[str, Any]:
    """A job's record before its starts, worker and runtime are filled in."""
    return {
        "schema": JOB_SCHEMA,
        "job": job.id,
        "overrides": job.overrides,
        "path": job.path,
        "method": job.method,
        "seed": job.seed,
        "scene": job.scene,
        "scene_file": job.scene_file,
        "status": status,
        "reason": reason,
        "starts": [],
        "worker": None,
        "runtime_s": None,
    }


def _lost(job: Job, attempts: int, what: str) -> dict[str, Any]:
    return _record(job, "failed", f"{what} ({attempts} attempts)")


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@dataclass
class LocalEngine:
    """Worker processes on this machine (``spawn``ed, one thread each); a job whose worker died
    runs again, up to ``max_retries`` more times."""

    workers: int | None = None
    max_retries: int = DEFAULT_RETRIES
    name: str = field(default="local", init=False)

    def run(
        self, jobs: Sequence[Job], on_record: RecordSink, on_running: Callable[[int], None]
    ) -> None:
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        from .workers import stop

        workers = max(1, min(self.workers or os.cpu_count() or 1, len(jobs)))
        attempts = dict.fromkeys((j.id for j in jobs), 0)
        queue = list(jobs)
        context = multiprocessing.get_context("spawn")
        while queue:
            with _environment(WORKER_ENV):
                pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_init)
            try:
                running: dict[Any, Job] = {}
                broken = False
                while (queue or running) and not broken:
                    while queue and len(running) < workers:
                        try:
                            with _environment(WORKER_ENV):
                                future = pool.submit(run_job, queue[0])
                        except BrokenProcessPool:  # a worker died since the last wait
                            broken = True
                            break
                        job = queue.pop(0)
                        attempts[job.id] += 1
                        running[future] = job
                    if broken:
                        break
                    on_running(len(running))
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in done:
                        job = running.pop(future)
                        try:
                            on_record(future.result())
                        except BrokenProcessPool:
                            broken = True
                            running[future] = job
                # A dead worker breaks the pool: every job in flight whose result did not come
                # back runs again in a new one.
                for future, job in running.items():
                    if future.done() and not future.cancelled() and future.exception() is None:
                        on_record(future.result())
                    elif attempts[job.id] > self.max_retries:
                        on_record(_lost(job, attempts[job.id], "its worker process died"))
                    else:
                        queue.insert(0, job)
            except KeyboardInterrupt:
                stop(pool)  # now: the workers' jobs are lost (they run again on the next run)
                raise
            pool.shutdown(wait=True)


@dataclass
class RayEngine:
    """Ray tasks: on the cluster at ``address`` (``auto``, ``ray://host:10001``: the user's choice
    of network), or on a local Ray started for the sweep (``workers`` CPUs) that listens on
    loopback only. Ray retries a task whose worker died (``max_retries``); a job's own failures
    are records, never retried."""

    address: str | None = None
    workers: int | None = None
    max_retries: int = DEFAULT_RETRIES
    name: str = field(default="ray", init=False)

    def run(
        self, jobs: Sequence[Job], on_record: RecordSink, on_running: Callable[[int], None]
    ) -> None:
        try:
            import ray
        except ImportError:
            raise SweepError(
                "--engine ray needs Ray: pip install 'redundant_mbd[cluster]'"
            ) from None
        env = dict(WORKER_ENV)
        if os.environ.get(FAULT_ENV):
            env[FAULT_ENV] = os.environ[FAULT_ENV]
        started = not ray.is_initialized()
        if started:
            options: dict[str, Any] = {
                "logging_level": "ERROR",
                "log_to_driver": False,
                "include_dashboard": False,
            }
            if self.address is not None:
                _check_reachable(self.address)
                try:
                    ray.init(address=self.address, **options)
                except (ConnectionError, RuntimeError, ValueError) as exc:
                    raise SweepError(f"--address {self.address}: {_one_line(exc)}") from None
            else:
                _start_local_ray(ray, self.workers or os.cpu_count() or 1, options)
        task = ray.remote(num_cpus=1, max_retries=self.max_retries, retry_exceptions=False)(run_job)
        try:
            pending = {task.options(runtime_env={"env_vars": env}).remote(job): job for job in jobs}
            refs = list(pending)
            while refs:
                # In flight: at most one task per CPU of the cluster.
                cpus = int(ray.cluster_resources().get("CPU", 1))
                on_running(min(len(refs), max(1, cpus)))
                # Up to 100 results per call (one call costs O(refs): 10 000 jobs stay cheap).
                ready, refs = ray.wait(refs, num_returns=min(len(refs), 100), timeout=1.0)
                for ref in ready:
                    job = pending.pop(ref)
                    try:
                        on_record(ray.get(ref))
                    except ray.exceptions.RayError as exc:  # a worker lost more often than retried
                        on_record(_lost(job, self.max_retries + 1, _one_line(exc)[:200]))
        except KeyboardInterrupt:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        finally:
            if started:
                ray.shutdown()


def _start_local_ray(ray: Any, cpus: int, options: dict[str, Any]) -> None:
    """Start a Ray of ``cpus`` CPUs for this process alone, reachable from this machine only.

    Ray runs any code a client that reaches its servers sends it. On Linux it takes the machine's
    network address as the node's and binds its gRPC servers (GCS, raylet, every worker) to every
    interface, and ``ray.init(_node_ip_address="127.0.0.1")`` does not change that (Ray 2.61 maps a
    loopback node address back to the network address). Its single-machine mode, Ray's default on
    macOS and Windows (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), takes loopback as the node
    address, and with it every listener is on loopback (docs/sweeps.md#running-ray-safely). That
    setting is read when Ray is imported, so the constant it sets is set here for the start. The
    node address is then checked: where a Ray does not honour the mode, nothing runs.
    ``address="local"``: a new Ray, never one that ``RAY_ADDRESS`` or an earlier ``ray start``
    on this machine points to.
    """
    import importlib

    ray_constants: Any = None
    with contextlib.suppress(ImportError):  # a Ray without the module: the check below decides
        ray_constants = importlib.import_module("ray._private.ray_constants")
    single_machine = getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
    if single_machine is not None:
        ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        ray.init(address="local", num_cpus=cpus, **options)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise SweepError(f"a local Ray did not start: {_one_line(exc)}") from None
    finally:
        if single_machine is not None:
            ray_constants.ENABLE_RAY_CLUSTER = single_machine
    node = ray.util.get_node_ip_address()
    if not is_loopback(node):
        ray.shutdown()
        raise SweepError(
            f"a local Ray would listen on {node}, reachable from the network (Ray "
            f"{ray.__version__} ignores its single-machine mode); nothing was run: start a head "
            "on a network you trust (ray start --head) and pass --address, or use --engine local"
        )


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast on a ``host:port`` or ``ray://host:port`` nobody listens on (Ray itself keeps
    trying to connect for minutes); ``auto`` and other forms are left to Ray."""
    import socket

    target = address.removeprefix("ray://")
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise SweepError(
            f"--address {address}: no Ray cluster reachable there ({exc.strerror or exc})"
        ) from None


# --- the driver -----------------------------------------------------------------------------


@dataclass
class SweepReport:
    """What :func:`run_sweep` did.

    Attributes:
        total: Jobs of the sweep.
        skipped: Jobs whose record was there already (not run again).
        ran: Jobs run now.
        failed: Jobs with a failed record (of all, skipped ones included).
        interrupted: The run was stopped (Ctrl-C) before every job was done.
        wall_s: Seconds of the run.
        files: The table, summary and plot written.
    """

    total: int
    skipped: int
    ran: int
    failed: int
    interrupted: bool
    wall_s: float
    files: list[Path]


@dataclass
class Progress:
    """Counts the driver passes to a progress callback."""

    total: int
    done: int = 0
    failed: int = 0
    running: int = 0
    started: float = field(default_factory=time.perf_counter)
    skipped: int = 0

    @property
    def rate(self) -> float:
        """Jobs finished per minute in this run."""
        elapsed = time.perf_counter() - self.started
        ran = self.done - self.skipped
        return 60.0 * ran / elapsed if elapsed > 0 else 0.0

    @property
    def eta_s(self) -> float:
        rate = self.rate
        return 60.0 * (self.total - self.done) / rate if rate > 0 else math.inf


def job_file(out: Path, job_id: str) -> Path:
    return out / "jobs" / f"{job_id}.json"


def read_record(file: Path, job_id: str | None = None) -> dict[str, Any] | None:
    """A job record, or None when the file is missing, damaged or another job's."""
    try:
        doc = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(doc, dict) or doc.get("schema") != JOB_SCHEMA:
        return None
    if job_id is not None and doc.get("job") != job_id:
        return None
    return doc


def run_sweep(
    sweep: Sweep,
    out: str | Path,
    engine: LocalEngine | RayEngine | None = None,
    progress: Callable[[Progress], None] | None = None,
) -> SweepReport:
    """Run the jobs of ``sweep`` that have no record under ``out/jobs`` yet, then write the
    table, the summary and the plot of every record there. Ctrl-C stops the engine; the
    outputs of what finished are still written and the report says ``interrupted``."""
    out = Path(out)
    engine = engine or LocalEngine()
    began = time.perf_counter()
    records = read_records(sweep, out)
    pending = [j for j in sweep.jobs if j.id not in records]
    state = Progress(total=len(sweep.jobs))
    state.done = state.skipped = len(records)
    state.failed = sum(1 for r in records.values() if r["status"] != "ok")

    def on_record(record: dict[str, Any]) -> None:
        write_json_atomic(record, job_file(out, record["job"]))
        records[record["job"]] = record
        state.done += 1
        state.failed += record["status"] != "ok"
        if progress is not None:
            progress(state)

    def on_running(n: int) -> None:
        state.running = n
        if progress is not None:
            progress(state)

    interrupted = False
    if pending:
        _warm_up(sweep)
        try:
            engine.run(pending, on_record, on_running)
        except KeyboardInterrupt:
            interrupted = True
    state.running = 0
    files = write_outputs(sweep, out, records)
    return SweepReport(
        total=len(sweep.jobs),
        skipped=state.skipped,
        ran=state.done - state.skipped,
        failed=state.failed,
        interrupted=interrupted,
        wall_s=time.perf_counter() - began,
        files=files,
    )


def _warm_up(sweep: Sweep) -> None:
    """Compile the base scene's kernels here, before the fan-out, when the method uses them
    (the workers then load them from numba's cache; other chain structures are compiled by the
    first worker that needs them, under :mod:`redundant_mbd.fast`'s lock)."""
    from .scene import Scene
    from .solvers.methods import DEFAULT_METHOD

    method = DEFAULT_METHOD if sweep.method == DEFAULT else sweep.method
    if method in ("scp", "bilevel", "ipopt"):
        return  # NumPy evaluation only
    try:
        scene = Scene.from_dict(copy.deepcopy(sweep.jobs[0].scene), sweep.scene_file)
        problem = scene.problem
        theta = np.stack([scene.initial_guess(scene.starts[0]).theta0] * 2)
        problem.evaluate(theta)
        problem.project_evaluate(theta, 1)
    except Exception:
        return


# --- outputs --------------------------------------------------------------------------------

#: Columns of the table after the job id, the start and the overrides.
RESULT_COLUMNS = (
    "status",
    "reason",
    "method",
    "t_f",
    "max_error_mm",
    "max_angle_error_deg",
    "dense_max_error_mm",
    "min_clearance_mm",
    "feasible",
    "runtime_s",
    "result_file",
)


def read_records(sweep: Sweep, out: Path) -> dict[str, dict[str, Any]]:
    """The records of the sweep's jobs under ``out`` (damaged or missing ones left out)."""
    found = {}
    for job in sweep.jobs:
        record = read_record(job_file(out, job.id), job.id)
        if record is not None:
            found[job.id] = record
    return found


def table_rows(
    sweep: Sweep, out: Path, records: dict[str, dict[str, Any]] | None = None
) -> list[dict[str, Any]]:
    """One row per job and start (one row for a failed job), in the sweep's job order; jobs
    without a record are left out. ``records``: read from ``out`` when None."""
    records = read_records(sweep, out) if records is None else records
    rows = []
    for job in sweep.jobs:
        record = records.get(job.id)
        if record is None:
            continue
        base: dict[str, Any] = {"job": job.id}
        for key in sweep.keys:
            value: Any = job.path if key == "path" else job.overrides.get(key)
            base[key] = json.dumps(value) if isinstance(value, list | dict) else value
        base.update(
            status=record["status"],
            reason=record["reason"],
            method=record["method"],
            result_file=str(Path("jobs") / f"{job.id}.json"),
        )
        if record["status"] != "ok":
            rows.append({"start": None, **base})
            continue
        for entry in record["starts"]:
            doc = entry["result"]
            mm = lambda v: None if v is None else 1e3 * v  # noqa: E731
            angle = doc.get("max_angle_error")
            rows.append(
                {
                    "start": entry["start"],
                    **base,
                    "t_f": doc["t_f"],
                    "max_error_mm": mm(doc["max_error"]),
                    "max_angle_error_deg": None if angle is None else math.degrees(angle),
                    "dense_max_error_mm": mm(doc.get("dense_max_error")),
                    "min_clearance_mm": mm(doc.get("min_clearance")),
                    "feasible": bool(doc["feasible"]),
                    "runtime_s": doc["runtime_s"],
                }
            )
    return rows


def write_outputs(
    sweep: Sweep, out: Path, records: dict[str, dict[str, Any]] | None = None
) -> list[Path]:
    """``results.csv``, ``results.parquet`` (with pyarrow), ``summary.md``, ``sweep.png``
    (with matplotlib) from the records under ``out`` (or ``records``); the files written."""
    rows = table_rows(sweep, out, records)
    columns = ["job", "start", *sweep.keys, *RESULT_COLUMNS]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_cell(row.get(k)) for k in columns})
    files = [write_text_atomic(buffer.getvalue(), out / "results.csv")]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        pass
    else:
        table = pa.table({k: _arrow_column(pa, [r.get(k) for r in rows]) for k in columns})
        tmp = out / ".results.parquet.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, out / "results.parquet")
        files.append(out / "results.parquet")
    files.append(write_text_atomic(summary(sweep, rows), out / "summary.md"))
    plot = write_plot(sweep, rows, out / "sweep.png")
    if plot is not None:
        files.append(plot)
    return files


def _arrow_column(pa: Any, values: list[Any]) -> Any:
    """A Parquet column: its values' own type, or text when they mix types (a grid of ints and
    floats stays numeric) or are all missing."""
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {int, float} and float in kinds:
        values = [None if v is None else float(v) for v in values]
    elif len(kinds) != 1:
        return pa.array([None if v is None else str(v) for v in values], pa.string())
    return pa.array(values)


def _csv_cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value


def best_per_job(rows: list[dict[str, Any]]) -> dict[str, float]:
    """The smallest feasible t_f of each job (NaN where no start is feasible or it failed)."""
    out: dict[str, float] = {}
    for row in rows:
        value = row["t_f"] if row.get("feasible") else math.nan
        old = out.get(row["job"], math.nan)
        out[row["job"]] = value if math.isnan(old) or value < old else old
    return out


def summary(sweep: Sweep, rows: list[dict[str, Any]]) -> str:
    """The Markdown summary: counts, the best layouts, the spread of t_f, failures by reason."""
    jobs = {r["job"] for r in rows}
    failed = [r for r in rows if r["status"] != "ok"]
    best = best_per_job(rows)
    feasible = sorted(v for v in best.values() if not math.isnan(v))
    lines = [
        f"# Sweep {sweep.file.name}",
        "",
        f"Base scene `{sweep.scene_file.name}`, method `{sweep.method}`, {len(sweep.jobs)} jobs "
        f"({sweep.kind}); {len(jobs)} with a record, {len({r['job'] for r in failed})} failed, "
        f"{len(feasible)} with a feasible start.",
        "",
        "## Best layouts (smallest feasible t_f)",
        "",
    ]
    ranked = sorted(
        (r for r in rows if r.get("feasible")), key=lambda r: (r["t_f"], r["job"], r["start"])
    )
    if ranked:
        lines.append("| t_f (s) | error (mm) | " + " | ".join(sweep.keys) + " | start | job |")
        lines.append("| --- | --- | " + " | ".join("---" for _ in sweep.keys) + " | --- | --- |")
        for r in ranked[:10]:
            cells = [_short(r.get(k)) for k in sweep.keys]
            lines.append(
                f"| {r['t_f']:.4f} | {r['max_error_mm']:.2f} | "
                + " | ".join(cells)
                + f" | {r['start']} | `{r['job']}` |"
            )
    else:
        lines.append("No feasible answer.")
    lines += ["", "## Spread of t_f (best feasible start per job)", ""]
    if feasible:
        q = np.quantile(feasible, [0.0, 0.1, 0.5, 0.9, 1.0])
        lines.append("| min | 10 % | median | 90 % | max | jobs |")
        lines.append("| --- | --- | --- | --- | --- | --- |")
        lines.append("| " + " | ".join(f"{v:.4f}" for v in q) + f" | {len(feasible)} |")
    else:
        lines.append("None.")
    infeasible = sum(1 for r in rows if r["status"] == "ok" and not r["feasible"])
    lines += ["", "## Failures by reason", ""]
    reasons = Counter(r["reason"] for r in failed)
    if infeasible:
        lines.append(f"- {infeasible} starts ran but missed a tolerance (infeasible answers)")
    for reason, n in reasons.most_common():
        lines.append(f"- {n} jobs: {reason}")
    if not reasons and not infeasible:
        lines.append("None.")
    return "\n".join(lines) + "\n"


def _short(value: Any) -> str:
    """A table cell of the summary: numbers to 4 decimals (the CSV keeps every digit), a path
    file by its name."""
    if isinstance(value, str) and value.startswith("["):
        value = json.loads(value)
    if isinstance(value, list):
        return "[" + ", ".join(_short(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.4f}".rstrip("0").rstrip(".") if abs(value) >= 1e-4 else f"{value:.2g}"
    if isinstance(value, str) and os.sep in value:
        return Path(value).name
    return str(value)


def components(sweep: Sweep) -> list[tuple[str, list[float]]]:
    """The varied scalar components of the overrides (``key`` or ``key[i]``), each with its
    value per job, the most varied first (by distinct values, then spread). Values that are not
    numbers (path files, URDF names, flags) count as categories 0, 1, ... in sorted order."""
    out = []
    for key in sweep.keys:
        raw = [j.path if key == "path" else j.overrides.get(key) for j in sweep.jobs]
        try:
            values = [np.atleast_1d(np.asarray(v, dtype=float)) for v in raw]
        except (TypeError, ValueError):
            names = sorted({json.dumps(v) for v in raw})
            out.append((key, [float(names.index(json.dumps(v))) for v in raw]))
            continue
        if any(v.ndim != 1 for v in values):  # lists of lists (tool_rpys)
            names = sorted({json.dumps(v) for v in raw})
            out.append((key, [float(names.index(json.dumps(v))) for v in raw]))
            continue
        width = min(len(v) for v in values)
        for i in range(width):
            column = [float(v[i]) for v in values]
            name = key if max(len(v) for v in values) == 1 else f"{key}[{i}]"
            out.append((name, column))
    varied = [(n, c) for n, c in out if len(set(c)) > 1]
    return sorted(varied, key=lambda nc: (-len(set(nc[1])), -float(np.ptp(nc[1]))))


def write_plot(sweep: Sweep, rows: list[dict[str, Any]], file: Path) -> Path | None:
    """t_f over the two most varied components: a heatmap (smallest t_f over the other axes)
    for a grid, a scatter for random samples; jobs without a feasible start marked x. None
    without matplotlib or without a varied component."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    axes = components(sweep)
    if not axes:
        return None
    best = best_per_job(rows)
    value = np.array([best.get(j.id, math.nan) for j in sweep.jobs])
    done = np.array([j.id in best for j in sweep.jobs])
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    (nx, x_values), *rest = axes
    x = np.asarray(x_values)
    y = np.asarray(rest[0][1]) if rest else np.zeros_like(x)
    ny = rest[0][0] if rest else ""
    if sweep.kind == "grid":
        xs, ys = np.unique(x), np.unique(y)
        grid = np.full((len(ys), len(xs)), np.nan)
        miss = np.zeros_like(grid, dtype=bool)
        for xi, yi, v, d in zip(x, y, value, done, strict=True):
            i, k = np.searchsorted(ys, yi), np.searchsorted(xs, xi)
            if not math.isnan(v):
                grid[i, k] = v if math.isnan(grid[i, k]) else min(grid[i, k], v)
            miss[i, k] |= d and math.isnan(v)
        image = ax.imshow(grid, origin="lower", cmap="viridis_r", aspect="auto")
        for i, k in zip(*np.nonzero(miss & np.isnan(grid)), strict=True):
            ax.text(k, i, "x", ha="center", va="center", color="red", fontsize=14)
        for i, k in zip(*np.nonzero(~np.isnan(grid)), strict=True):
            ax.text(
                k,
                i,
                f"{grid[i, k]:.3f}",
                ha="center",
                va="center",
                fontsize=8,
                bbox={"facecolor": "white", "alpha": 0.7, "linewidth": 0},
            )
        ax.set_xticks(range(len(xs)), [f"{v:.3g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:.3g}" for v in ys])
        fig.colorbar(image, ax=ax, label="best feasible t_f (s)")
    else:
        ok = ~np.isnan(value)
        points = ax.scatter(x[ok], y[ok], c=value[ok], cmap="viridis_r", s=28)
        ax.scatter(x[done & ~ok], y[done & ~ok], marker="x", color="red", label="no feasible start")
        if ok.any():
            fig.colorbar(points, ax=ax, label="best feasible t_f (s)")
        if (done & ~ok).any():
            ax.legend(loc="best", fontsize=8)
    ax.set_xlabel(nx)
    ax.set_ylabel(ny)
    title = f"{sweep.file.name}: {int(done.sum())}/{len(sweep.jobs)} jobs"
    others = [name for name, _ in axes[2:]]
    if others and sweep.kind == "grid":
        title += "\ncells: the best over " + ", ".join(others)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    tmp = file.with_name(f".{file.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, file)
    return file
