"""``mbd-polish``: MBD, then a short local refinement of its answer by the bi-level primal-dual
steps (best feasible iterate kept, stopping as soon as it stops improving)."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..mbd import MBDResult, MBDSettings, RngLike, solve_mbd_batch
from ..problem import MinTimeProblem
from .bilevel import BilevelSettings, solve_bilevel

#: The refinement: bi-level steps from MBD's answer, smaller first steps (it starts feasible), the
#: best feasible iterate kept, stopped after 500 iterations without improvement.
POLISH = BilevelSettings(iterations=5000, step=1e-3, keep_best=True, patience=500)


def solve_mbd_polish(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: MBDSettings | None = None,
    rng: RngLike = 0,
    polish: BilevelSettings = POLISH,
) -> list[MBDResult]:
    """MBD on every start of ``theta0`` (n_starts, n, d) in one batched call, then the refinement
    per start. Each result's ``theta0``/``initial_*`` are the MBD start's, its runtime the sum."""
    mbd = solve_mbd_batch(problem, theta0, settings, rng=rng)
    out = []
    for first in mbd:
        t0 = time.perf_counter()
        refined = solve_bilevel(problem, first.theta, polish)
        better = refined.feasible and (not first.feasible or refined.duration < first.duration)
        best = refined if better else first
        out.append(
            replace(
                best,
                theta0=first.theta0,
                initial_duration=first.initial_duration,
                initial_max_error=first.initial_max_error,
                runtime_s=first.runtime_s + time.perf_counter() - t0,
                source=f"polish-{best.source}" if better else first.source,
            )
        )
    return out
