"""Independent solves side by side: forked worker processes where that is safe, else threads.

A third of a start's SCP solve is Python (assembly, the model's checks) that holds the GIL, so
threads overlap only the rest (the conic solves, NumPy); processes overlap all of it. Forking
keeps the problem, its kinematics and collision models where they are (nothing to pickle but
each start's result; a spawned worker would import the caller's main module again), and a worker
starts in milliseconds. It is done only where it is safe: on Linux, from the main thread of a
process with no other Python thread alive (a thread holding a lock at the fork would leave that
lock held forever in the child; the library's own idle kernel pool is shut down first, when its
threads are the only others). The
native threads such a process has are OpenBLAS's, which OpenBLAS itself stops before a fork
(``pthread_atfork``); clarabel starts none. ``REDUNDANT_MBD_POOL=threads`` keeps every batch on
threads (a BLAS build that is not fork-safe, or a host process with native threads of its own).
The answers are the same either way: each start's arithmetic is that of a serial solve.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool, _process_worker
from contextlib import contextmanager
from typing import Any, TypeVar

from .exceptions import InputError, WorkerDied
from .fast import POOL_THREAD_PREFIX, THREADS, shutdown_pool

T = TypeVar("T")
R = TypeVar("R")

#: Workers of a batch, processes or threads: ``REDUNDANT_MBD_THREADS`` (default: the CPU count),
#: the same number as the compiled kernels' threads.
WORKERS = THREADS

#: ``REDUNDANT_MBD_POOL``: what a batch runs on where forking is safe.
POOLS = ("processes", "threads")

#: The function and items of the forked batch in flight; the workers inherit them at the fork.
_TASK: tuple[Callable[[Any], Any], Sequence[Any]] | None = None


def map_parallel(
    fn: Callable[[T], R],
    items: Sequence[T],
    workers: int | None = None,
    poll: Callable[[], None] | None = None,
) -> list[R]:
    """``[fn(x) for x in items]``, in order, on up to ``workers`` workers (default
    :data:`WORKERS`): forked processes where :func:`can_fork`, else threads, serially for one.

    ``poll``, where given, is called in this thread every :data:`POLL_SECONDS` while workers run
    and once when all are done (a progress display; not called for one worker, whose work runs
    in this thread). An exception of ``fn`` reaches the caller as it is; Ctrl-C stops every
    worker at once.
    """
    _pool_kind()  # a bad setting is an error whatever the batch's size
    items = list(items)
    workers = max(1, min(WORKERS if workers is None else workers, len(items)))
    if workers == 1:
        return [fn(x) for x in items]
    if can_fork():
        return _map_forked(fn, items, workers, poll)
    with ThreadPoolExecutor(workers) as pool:
        futures = [pool.submit(fn, x) for x in items]
        _wait(futures, poll)
        return [f.result() for f in futures]


#: How often :func:`map_parallel` calls its ``poll`` while the workers run, s.
POLL_SECONDS = 0.5


def _wait(
    futures: list[Future], poll: Callable[[], None] | None, ctrl_c: threading.Event | None = None
) -> None:
    """Until every future is done, calling ``poll`` every :data:`POLL_SECONDS` (if given);
    ``KeyboardInterrupt`` here, between two waits, once ``ctrl_c`` is set."""
    if poll is None and ctrl_c is None:
        return
    pending = set(futures)
    while pending:
        _, pending = wait(pending, timeout=POLL_SECONDS)
        if ctrl_c is not None and ctrl_c.is_set():
            raise KeyboardInterrupt
        if poll is not None:
            poll()


@contextmanager
def _ctrl_c_as_flag() -> Iterator[threading.Event]:
    """While inside, a Ctrl-C (SIGINT at Python's default handler) only sets the flag yielded,
    which :func:`_wait` turns into ``KeyboardInterrupt`` between two waits; the handler is
    restored on the way out, and a Ctrl-C that came is raised then if nothing raised it yet.

    Raised where the signal lands, a ``KeyboardInterrupt`` can come between a lock's acquire
    and the ``try`` that releases it (in the process pool's fork of a worker, in a future's
    condition): the pool's manager thread then waits on that lock for ever, and so does the
    interpreter's exit, which joins it. Main thread only (Python's rule for signal handlers)."""
    flag = threading.Event()
    previous = signal.getsignal(signal.SIGINT)
    if previous is not signal.default_int_handler:  # ignored (a background run), or the caller's
        yield flag
        return
    signal.signal(signal.SIGINT, lambda *_: flag.set())
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)
    if flag.is_set():
        raise KeyboardInterrupt


def can_fork() -> bool:
    """Whether a batch may run in forked processes here: Linux, and no other Python thread
    alive once the library's idle kernel pool is shut down, and ``REDUNDANT_MBD_POOL`` is not
    ``threads``."""
    if _pool_kind() == "threads":
        return False
    if not sys.platform.startswith("linux") or _TASK is not None:  # not from within a batch
        return False
    if "fork" not in multiprocessing.get_all_start_methods():
        return False
    if threading.current_thread() is not threading.main_thread():
        return False
    others = [t for t in threading.enumerate() if t is not threading.main_thread()]
    if others and all(t.name.startswith(POOL_THREAD_PREFIX) for t in others):
        shutdown_pool()  # idle: only this thread hands it work, and it is here
    return threading.active_count() == 1


def _pool_kind() -> str:
    pool = os.environ.get("REDUNDANT_MBD_POOL", "processes")
    if pool not in POOLS:
        raise InputError(f"REDUNDANT_MBD_POOL must be one of {', '.join(POOLS)}, got {pool!r}")
    return pool


def _call(index: int) -> Any:
    assert _TASK is not None, "a forked worker inherits the batch"
    fn, items = _TASK
    return fn(items[index])


def _worker_init(parent: int) -> None:
    """A forked worker: no Ctrl-C of its own (the parent stops the pool), and on Linux a SIGTERM
    when the parent ends (``prctl(PR_SET_PDEATHSIG)``): a parent killed outright (SIGKILL, the
    system out of memory) cannot :func:`stop` its pool, whose workers would otherwise wait on
    the pool's queue for ever, holding the parent's stdout."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux's C library: the parent's stop() alone
        return
    if os.getppid() != parent:  # the parent ended before the prctl took hold
        os._exit(1)


#: ``<sys/prctl.h>``: the signal a process gets when the thread that forked it ends.
_PR_SET_PDEATHSIG = 1


def _map_forked(
    fn: Callable[[T], R], items: list[T], workers: int, poll: Callable[[], None] | None = None
) -> list[R]:
    global _TASK
    _TASK = (fn, items)
    pool = ProcessPoolExecutor(
        workers,
        mp_context=multiprocessing.get_context("fork"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        with _ctrl_c_as_flag() as ctrl_c:
            # Every worker is forked at the first submit, before the pool starts its threads.
            futures = [pool.submit(_call, k) for k in range(len(items))]
            _wait(futures, poll, ctrl_c)
        results = [f.result() for f in futures]
    except BrokenProcessPool as exc:
        stop(pool)
        raise WorkerDied(
            "a worker process ended without its result (killed, or out of memory?); "
            "REDUNDANT_MBD_THREADS=1 runs the starts one after the other in this process"
        ) from exc
    except BaseException:  # the function's own error, Ctrl-C
        stop(pool)
        raise
    finally:
        _TASK = None
    pool.shutdown(wait=True)
    return results


def stop(pool: Executor) -> None:
    """Ends a process pool's workers now (their work is lost) and drops its queued work.

    Then waits (at most :data:`STOP_SECONDS`) for the pool's manager thread, which closes its
    wake-up pipe on the way out: Python 3.11's exit hook writes to that pipe without the lock
    the closing takes, and a Ctrl-C that ends the process while the thread is closing it printed
    ``OSError: [Errno 9] Bad file descriptor`` under the one-line message."""
    manager = getattr(pool, "_executor_manager_thread", None)  # (shutdown forgets it)
    queue = getattr(pool, "_call_queue", None)
    processes = set((getattr(pool, "_processes", None) or {}).values())
    # A worker forked by a submit that an error interrupted is not in the pool's table yet.
    if queue is not None:
        processes |= {p for p in multiprocessing.active_children() if _pool_queue(p) is queue}
    for process in processes:
        process.terminate()
    deadline = time.monotonic() + STOP_SECONDS
    for process in processes:  # SIGTERM is the polite request; what ignores it is killed
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    if manager is not None and manager.ident is not None:  # started (a Ctrl-C can come before)
        manager.join(timeout=STOP_SECONDS)


def _pool_queue(process: multiprocessing.process.BaseProcess) -> Any:
    """The call queue a process pool's worker reads (its first argument), else None."""
    args = getattr(process, "_args", ())
    return args[0] if args and getattr(process, "_target", None) is _process_worker else None


#: How long :func:`stop` waits for a stopped process pool's manager thread, s.
STOP_SECONDS = 5.0
