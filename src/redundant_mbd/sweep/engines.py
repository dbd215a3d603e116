"""Where jobs run: :class:`LocalEngine` (worker processes here) and :class:`RayEngine` (a Ray
cluster; a local one listens on the loopback interface only)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from .._network import is_loopback
from ..exceptions import SweepError
from .job import FAULT_ENV, WORKER_ENV, init_worker, lost_record, one_line, run_job
from .spec import Job

#: Attempts of a job whose worker died, beyond the first.
DEFAULT_RETRIES = 3

#: ``engine(jobs, on_record)``: runs the jobs, calls ``on_record(record)`` in the driver as
#: each one comes back, and ``on_running(n)`` with the jobs in flight.
RecordSink = Callable[[dict[str, Any]], None]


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

        from ..workers import stop

        workers = max(1, min(self.workers or os.cpu_count() or 1, len(jobs)))
        attempts = dict.fromkeys((j.id for j in jobs), 0)
        queue = list(jobs)
        context = multiprocessing.get_context("spawn")
        while queue:
            with _environment(WORKER_ENV):
                pool = ProcessPoolExecutor(workers, mp_context=context, initializer=init_worker)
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
                        on_record(lost_record(job, attempts[job.id], "its worker process died"))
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
                    raise SweepError(f"--address {self.address}: {one_line(exc)}") from None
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
                        on_record(lost_record(job, self.max_retries + 1, one_line(exc)[:200]))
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
        raise SweepError(f"a local Ray did not start: {one_line(exc)}") from None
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
