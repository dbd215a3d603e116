"""One job in a worker: the scene solved with the job's method, and its record (the schema, the
file it is written to, the worker's environment and the tests' fault hook)."""

from __future__ import annotations

import copy
import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import RedundantMBDError
from ..results import result_to_dict
from .spec import DEFAULT, JOB_SCHEMA, Job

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


def run_job(job: Job) -> dict[str, Any]:
    """Solve one job: its record (``status`` ``ok`` with one entry per start, or ``failed``
    with a one-line ``reason``). Errors of the job's own input (an invalid scene, IK that
    fails, a method whose extra is missing) are failures, not exceptions."""
    from ..scene import Scene
    from ..solvers.methods import DEFAULT_METHOD
    from ..solvers.registry import solve as solve_method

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
        record.update(status="failed", reason=one_line(exc))
    except Exception as exc:
        record.update(status="failed", reason=one_line(exc, type(exc).__name__ + ": "))
    record["runtime_s"] = time.perf_counter() - began
    record["worker"] = _worker()
    return record


def _worker() -> dict[str, Any]:
    """Where a job ran: host, process and its thread counts (the library's own; numba's, or
    None where the job did not use numba)."""
    import platform
    import sys

    from ..fast import THREADS

    numba = sys.modules.get("numba")
    return {
        "host": platform.node(),
        "pid": os.getpid(),
        "threads": THREADS,
        "numba_threads": numba.config.NUMBA_NUM_THREADS if numba is not None else None,
    }


def one_line(exc: BaseException, prefix: str = "") -> str:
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


def init_worker() -> None:
    """A local worker: no Ctrl-C of its own (the driver stops the pool)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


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


def lost_record(job: Job, attempts: int, what: str) -> dict[str, Any]:
    return _record(job, "failed", f"{what} ({attempts} attempts)")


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
