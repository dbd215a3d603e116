""":func:`run_sweep`: the jobs not done yet handed to an engine, each record written atomically
as it comes back, the outputs written at the end."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..results import write_json_atomic
from .engines import LocalEngine, RayEngine
from .job import job_file
from .outputs import read_records, write_outputs
from .spec import DEFAULT, Sweep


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
    from ..scene import Scene
    from ..solvers.methods import DEFAULT_METHOD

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
