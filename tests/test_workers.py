"""Batches side by side (:mod:`redundant_mbd.workers`): the same results as one after the other,
errors and dead workers reported, Ctrl-C stops the workers, no fork under live threads."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from conftest import FANBLADE, cli_process, ctrl_c_reaches_children
from redundant_mbd import fast, workers
from redundant_mbd.exceptions import InputError, WorkerDied
from redundant_mbd.solvers import SCPSettings, solve_scp, solve_scp_batch
from redundant_mbd.workers import can_fork, map_parallel

LINUX = sys.platform.startswith("linux")


def _square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def _fails_on_three(x: int) -> int:
    if x == 3:
        raise ValueError(f"bad item {x}")
    return x


def _dies_on_two(x: int) -> int:
    if x == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def test_results_in_order_and_on_other_processes_where_forking_is_safe():
    forks = can_fork()
    out = map_parallel(_square_and_pid, range(7), workers=2)
    assert [v for v, _ in out] == [x * x for x in range(7)]
    pids = {pid for _, pid in out}
    if forks:
        assert os.getpid() not in pids and 1 <= len(pids) <= 2
    else:
        assert pids == {os.getpid()}  # threads


def test_one_worker_runs_in_this_process():
    assert map_parallel(_square_and_pid, [1, 2, 3], workers=1) == [
        (1, os.getpid()),
        (4, os.getpid()),
        (9, os.getpid()),
    ]


def test_no_fork_while_another_thread_runs():
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert not can_fork()
        out = map_parallel(_square_and_pid, range(4), workers=2)  # threads, the same answers
        assert [v for v, _ in out] == [0, 1, 4, 9]
        assert {pid for _, pid in out} == {os.getpid()}
    finally:
        release.set()
        other.join()


@pytest.mark.skipif(not LINUX, reason="forked workers run on Linux only")
def test_the_kernel_pools_idle_threads_are_ended_before_a_fork():
    main = threading.main_thread()
    others = [t for t in threading.enumerate() if t is not main]
    if any(not t.name.startswith(fast.POOL_THREAD_PREFIX) for t in others):
        pytest.skip("other threads than the kernels' pool run in this test process")
    list(fast._pool().map(abs, [-1, -2, -3]))  # starts the kernels' pool
    assert threading.active_count() > 1
    assert can_fork()
    assert threading.active_count() == 1


def test_the_kernel_pool_is_left_alone_beside_a_thread_of_the_caller():
    list(fast._pool().map(abs, [-1, -2, -3]))
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert not can_fork()
        names = [t.name for t in threading.enumerate()]
        assert any(n.startswith(fast.POOL_THREAD_PREFIX) for n in names)  # still there
    finally:
        release.set()
        other.join()


@pytest.mark.skipif(not LINUX, reason="forked workers run on Linux only")
def test_a_fresh_process_forks_its_workers():
    """In an interpreter of its own (no test machinery's threads), a batch forks."""
    code = textwrap.dedent(
        """
        import os
        from redundant_mbd.workers import can_fork, map_parallel
        def pid(_):
            return os.getpid()
        assert can_fork()
        pids = set(map_parallel(pid, range(4), workers=2))
        print(os.getpid() not in pids)
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"


def test_the_pool_setting_keeps_a_batch_on_threads(monkeypatch):
    monkeypatch.setenv("REDUNDANT_MBD_POOL", "threads")
    assert not can_fork()
    out = map_parallel(_square_and_pid, range(4), workers=2)
    assert {pid for _, pid in out} == {os.getpid()}


def test_a_bad_pool_setting_names_the_variable(monkeypatch):
    monkeypatch.setenv("REDUNDANT_MBD_POOL", "fibers")
    with pytest.raises(InputError, match="REDUNDANT_MBD_POOL must be one of processes, threads"):
        map_parallel(_square_and_pid, [1], workers=1)


def test_an_error_of_the_function_reaches_the_caller():
    with pytest.raises(ValueError, match="bad item 3"):
        map_parallel(_fails_on_three, range(6), workers=2)
    assert workers._TASK is None  # the next batch starts clean
    assert map_parallel(_fails_on_three, [0, 1], workers=2) == [0, 1]


@pytest.mark.skipif(not LINUX, reason="forked workers run on Linux only")
def test_a_killed_worker_is_an_error_not_a_hang(monkeypatch):
    monkeypatch.setattr(workers, "can_fork", lambda: True)
    with pytest.raises(WorkerDied, match="REDUNDANT_MBD_THREADS=1"):
        map_parallel(_dies_on_two, range(5), workers=2)
    assert workers._TASK is None


def _two_busy_workers(code: str) -> tuple[subprocess.Popen, list[int]]:
    """``python -c code`` (a batch whose two workers each print their pid, then sleep) started as
    a terminal would start it; the process and the two workers' pids, once both are busy."""
    with ctrl_c_reaches_children():
        proc = subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
    assert proc.stdout is not None
    return proc, [int(proc.stdout.readline()) for _ in range(2)]


@pytest.mark.skipif(not LINUX, reason="forked workers run on Linux only")
def test_ctrl_c_stops_the_workers():
    code = textwrap.dedent(
        """
        import os, sys, time
        from redundant_mbd.workers import map_parallel
        def slow(_):
            os.write(1, f"{os.getpid()}\\n".encode())  # one write: lines of two workers never interleave
            time.sleep(60)
        try:
            map_parallel(slow, range(4), workers=2)
        except KeyboardInterrupt:
            sys.exit(130)
        """
    )
    proc, children = _two_busy_workers(code)
    began = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    assert time.monotonic() - began < 20  # not after the workers' minute of sleep
    for pid in children:  # gone, not orphaned
        deadline = time.monotonic() + 10
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(pid)


def test_a_ctrl_c_during_a_batch_is_raised_between_two_waits():
    """Inside the batch's guard a SIGINT only sets a flag (no ``KeyboardInterrupt`` inside the
    pool's locks); it is raised on the way out, and the handler is Python's default again."""
    with ctrl_c_reaches_children():  # a background test run would ignore SIGINT
        with pytest.raises(KeyboardInterrupt):
            with workers._ctrl_c_as_flag() as flag:
                os.kill(os.getpid(), signal.SIGINT)
                deadline = time.monotonic() + 10
                while not flag.is_set() and time.monotonic() < deadline:
                    time.sleep(0.01)  # the handler runs in this thread, between bytecodes
                reached = True  # not interrupted here
        assert reached and flag.is_set()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_ignored_ctrl_c_stays_ignored_in_a_batch():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with workers._ctrl_c_as_flag() as flag:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        assert not flag.is_set() and signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.skipif(not LINUX, reason="forked workers run on Linux only")
def test_stop_kills_a_worker_that_ignores_sigterm():
    code = textwrap.dedent(
        """
        import os, signal, sys, time
        from redundant_mbd import workers
        from redundant_mbd.workers import map_parallel
        workers.STOP_SECONDS = 1.0
        def stubborn(_):
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            os.write(1, f"{os.getpid()}\\n".encode())
            time.sleep(60)
        try:
            map_parallel(stubborn, range(2), workers=2)
        except KeyboardInterrupt:
            sys.exit(130)
        """
    )
    proc, children = _two_busy_workers(code)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr
    for pid in children:
        assert not _alive(pid)  # killed and reaped by stop(), before the parent ended


@pytest.mark.skipif(not LINUX, reason="forked workers and prctl are Linux's")
def test_workers_end_when_their_parent_is_killed():
    """A parent that cannot stop its pool (SIGKILL; or a Ctrl-C while the pool forks, which
    leaves a worker the pool has not recorded): its workers end with it, not waiting on the
    pool's queue for ever."""
    code = textwrap.dedent(
        """
        import os, time
        from redundant_mbd.workers import map_parallel
        def slow(_):
            os.write(1, f"{os.getpid()}\\n".encode())
            time.sleep(60)
        map_parallel(slow, range(4), workers=2)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    children = [int(proc.stdout.readline()) for _ in range(2)]  # both workers are busy
    proc.kill()
    proc.wait(timeout=10)
    for pid in children:
        deadline = time.monotonic() + 10
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(pid), "a worker outlived its parent"


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False


def test_scp_batch_gives_each_start_its_serial_answer(problem, guesses):
    settings = SCPSettings(iterations=6)
    theta0 = np.stack([g.theta0 for g in guesses[:3]])
    batch = solve_scp_batch(problem, theta0, settings)
    for t0, result in zip(theta0, batch, strict=True):
        alone = solve_scp(problem, t0, settings)
        np.testing.assert_array_equal(result.theta, alone.theta)  # the same arithmetic
        assert result.duration == alone.duration and result.feasible == alone.feasible
        assert result.source == alone.source


def _where(pid: int) -> str:
    """Each thread of ``pid`` and of its children: its state and the kernel call it waits in."""
    lines = []
    for proc in [pid, *_children(pid)]:
        for task in sorted(os.listdir(f"/proc/{proc}/task")) if _alive(proc) else []:
            base = f"/proc/{proc}/task/{task}"
            try:
                with open(f"{base}/stat") as f:
                    state = f.read().split(")")[-1].split()[0]
                with open(f"{base}/comm") as f, open(f"{base}/wchan") as g:
                    lines.append(f"{proc}/{task} {f.read().strip()} {state} {g.read()}")
            except OSError:
                continue
    return "; ".join(lines)


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(c) for c in f.read().split()]
    except FileNotFoundError:
        pytest.skip("this kernel does not list a process's children in /proc")


@pytest.mark.skipif(not LINUX, reason="forked workers run on Linux only")
def test_ctrl_c_during_a_batch_solve_of_the_cli(tmp_path):
    expected = min(workers.WORKERS, 8)  # the child's count: the same environment
    if expected < 2:
        pytest.skip("one worker: the starts run in the CLI's own process")
    command = ["solve", str(FANBLADE), "--all-starts", "--output-dir", str(tmp_path)]
    proc = cli_process(*command)
    deadline = time.monotonic() + 120
    while (
        len(_children(proc.pid)) < expected and time.monotonic() < deadline and proc.poll() is None
    ):
        time.sleep(0.05)
    workers_seen = _children(proc.pid)
    assert len(workers_seen) == expected, "the eight starts run on worker processes"
    proc.send_signal(signal.SIGINT)
    try:
        _, stderr = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        where = _where(proc.pid)  # what still runs: the message says where it hangs
        proc.kill()
        pytest.fail(f"the CLI did not end 30 s after Ctrl-C: {where}")
    assert proc.returncode == 130 and stderr == "redundant-mbd: interrupted\n", stderr
    assert not list(tmp_path.iterdir())  # nothing written
    for pid in workers_seen:
        deadline = time.monotonic() + 10
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(pid)


@pytest.mark.parametrize("pool", ["processes", "serial"])
def test_scp_batch_progress_shows_every_starts_iterations(problem, guesses, pool, monkeypatch):
    """The progress board sees every iteration of every start, from forked workers (shared
    memory, read by the caller's poll) and in this process (one worker): its last view has
    every start done at the iteration count of the start's history, and its t_f is the
    answer's last iterate."""
    if pool == "serial":
        monkeypatch.setattr(workers, "WORKERS", 1)
    views: list[tuple[list, float]] = []
    theta0 = np.stack([g.theta0 for g in guesses[:2]])
    results = solve_scp_batch(
        problem, theta0, SCPSettings(iterations=5), progress=lambda s, t: views.append((s, t))
    )
    assert views
    last, elapsed = views[-1]
    assert elapsed > 0 and all(s.done for s in last)
    for state, result in zip(last, results, strict=True):
        assert state.iteration == len(result.history["duration"])
        assert state.duration == result.history["duration"][-1]
    for a, b in itertools.pairwise(views):  # iterations only grow
        assert all(x.iteration <= y.iteration for x, y in zip(a[0], b[0], strict=True))


def test_the_cli_progress_line_names_the_running_starts():
    import io

    from redundant_mbd.cli.solve import _StartsProgress
    from redundant_mbd.progress import StartProgress

    out = io.StringIO()
    line = _StartsProgress("8 starts", enabled=True, stream=out)
    running = StartProgress(3, 12, 0.1452, 6.1e-4, 0.0, True, False)
    waiting = StartProgress(4, 0, 0.0, 0.0, 0.0, False, False)
    missing = StartProgress(5, 2, 0.4, 2e-3, 0.35, False, False)
    line([running, waiting, missing], 4.2)
    text = out.getvalue()
    assert "scp 0/3 starts done" in text and "start 4" not in text
    assert "start 3: iteration 12, t_f 0.1452 s, E 0.61 mm, meets the tolerances" in text
    assert "start 5: iteration 2, t_f 0.4000 s, E 2.00 mm, violation 0.35" in text
    line([StartProgress(k, 5, 0.1, 0.0, 0.0, True, True) for k in range(3)], 9.0)
    assert out.getvalue().endswith("\r\033[K")  # cleared when all are done
    quiet = io.StringIO()
    _StartsProgress("x", enabled=False, stream=quiet)([running], 1.0)
    assert quiet.getvalue() == ""
    other = io.StringIO()  # a start-by-start method: its name and the count
    ended = StartProgress(0, 3, 0.2, 1e-3, 0.0, True, True)
    _StartsProgress("2 starts", True, other, method="bilevel")([ended, waiting], 7.0)
    assert other.getvalue() == "\r2 starts: bilevel 1/2 starts done, 7 s\033[K"
