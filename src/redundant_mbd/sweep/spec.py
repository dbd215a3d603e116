"""A sweep file read and checked: the base scene, what varies, one :class:`Job` per set of
overrides, each with its id (a hash of what it solves)."""

from __future__ import annotations

import copy
import glob
import hashlib
import itertools
import json
import tomllib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..constants import DEFAULT_SCENE_OBJECTIVE
from ..exceptions import InputError, RedundantMBDError, SweepError
from ..files import read_toml
from ..scene_keys import check_scene_value

#: Schema of a job record (``DIR/jobs/<id>.json``).
JOB_SCHEMA = "redundant_mbd.sweep-job/1"

#: The sweep file's method that stands for the library's default method.
DEFAULT = "default"

_TOP_KEYS = ("scene", "method", "problem", "solver", "grid", "random", "paths")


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


def path_sweep(
    file: Path, scene_file: Path, base: dict[str, Any], method: str, paths: list[str]
) -> Sweep:
    """A sweep made in code: the scene table ``base`` (its files relative to ``scene_file``)
    solved on each path file with ``method`` (a job's strokes); ``file`` names it in the
    outputs. Same ids as a sweep file with ``[paths]`` and nothing else varied."""
    jobs = _jobs(base, scene_file, method, [], [], [], paths)
    return Sweep(file, scene_file, method, tuple(jobs), ("path",), "paths")


def _read_sweep(file: Path) -> dict[str, Any]:
    """The sweep file's TOML, its top-level keys checked."""
    raw = read_toml(file, "sweep", SweepError)
    for key in raw:
        if key not in _TOP_KEYS:
            raise SweepError(f"{file}: unknown key {key!r}; valid keys: {sorted(_TOP_KEYS)}")
    return raw


def _base_scene(raw: dict[str, Any], file: Path) -> tuple[Path, dict[str, Any], str]:
    """``(scene file, its TOML with the sweep's [problem] and [solver] tables applied,
    method)``; the base scene validated, as every job starts from it."""
    from ..scene import Scene
    from ..solvers.methods import METHODS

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
    for table in ("problem", "solver"):
        given = raw.get(table, {})
        if not isinstance(given, dict):
            raise SweepError(f"{file}: [{table}] must be a table")
        base.setdefault(table, {})
        for key, value in _flatten(given, table):
            _check(key, value, file)
            _set(base, key, value)
    try:
        scene = Scene.from_dict(copy.deepcopy(base), scene_file)
    except RedundantMBDError as exc:
        raise SweepError(f"{file}: scene {raw['scene']!r}: {exc}") from None
    _check_objective(raw, method, scene.objective, file)
    return scene_file, base, method


def _check_objective(raw: dict[str, Any], method: str, objective: str, file: Path) -> None:
    """A method that minimises only t_f on a base scene solved for the cycle (and no grid or
    random axis over the objective) is one line, before any job runs."""
    from ..solvers.methods import method_spec

    varied = [*(raw.get("grid") or {}), *(raw.get("random") or {})]
    if method == DEFAULT or objective != "cycle" or "problem.objective" in varied:
        return
    if not method_spec(method).optimises_cycle:
        raise SweepError(
            f"{file}: method {method!r} minimises t_f only and the scene's objective is "
            "'cycle' (a scene's default): add [problem] objective = \"t_f\" (the paper's "
            "problem) or choose scp or mbd-scp"
        )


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
    """Hash of the resolved scene with the contents of the files it names (URDFs, the path,
    the collision meshes; not where they are), the objective it is solved for (the scene's or
    the default), the overrides and the method."""
    # Files enter by their contents, not by where they are (the same id on every machine).
    located = copy.deepcopy(scene)

    def digest(name: str) -> dict[str, str] | None:
        target = (scene_file.parent / name).resolve()
        if not target.is_file():
            return None
        if target not in hashes:
            hashes[target] = hashlib.sha256(target.read_bytes()).hexdigest()
        return {"sha256": hashes[target]}

    for key, name in _file_keys(scene):
        found = digest(name)
        if found is not None:
            _set(located, key, found)
    for kind in ("part", "obstacle"):  # the meshes of [[collision.part]] / [[collision.obstacle]]
        entries = located.get("collision", {}).get(kind, [])
        for entry in entries if isinstance(entries, list) else []:
            if isinstance(entry, dict) and isinstance(entry.get("file"), str):
                entry["file"] = digest(entry["file"]) or entry["file"]
    problem = located.get("problem", {})
    doc = {
        "schema": JOB_SCHEMA,
        "scene": located,
        # Defaults enter too: a record solved under another default is not this job's.
        "objective": problem.get("objective", DEFAULT_SCENE_OBJECTIVE)
        if isinstance(problem, dict)
        else None,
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
