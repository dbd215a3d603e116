"""``mbd-polish``: MBD, then a local refinement warm-started from its answer, stopped once it stops
improving: IPOPT on the full NLP with an L-BFGS Hessian (default; the ``baselines`` extra) or the
bi-level primal-dual steps (no extra dependency). The refinement's answer replaces MBD's only when
it is feasible and faster in the float64 re-verification."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..problem import MinTimeProblem
from ..progress import Show, in_turn
from ..solvers.mbd import MBDSettings, RngLike, solve_mbd_batch
from ..solvers.solution import Solution
from .bilevel import BilevelSettings, solve_bilevel
from .ipopt import IpoptNLP, IpoptSettings, solve_ipopt

#: IPOPT from MBD's answer with a limited-memory (L-BFGS) Hessian, stopped 300 iterations after the
#: best feasible iterate last improved t_f by 0.1 % (or at 500 iterations). From the fan-blade
#: scene's MBD answers the exact Hessian stalled on some starts in repeated inertia corrections
#: and a patience of 100 stopped too early on one; this converged on all eight
#: (docs/solvers.md, ``mbd-polish``).
POLISH = IpoptSettings(
    max_iterations=500,
    patience=300,
    min_improvement=1e-3,
    options={"hessian_approximation": "limited-memory"},
)
#: Bi-level steps from MBD's answer: smaller first steps (it starts feasible), the best feasible
#: iterate kept, stopped after 500 iterations without improvement.
POLISH_BILEVEL = BilevelSettings(iterations=5000, step=1e-3, keep_best=True, patience=500)


def solve_mbd_polish(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: MBDSettings | None = None,
    rng: RngLike = 0,
    polish: IpoptSettings | BilevelSettings = POLISH,
    callback: Callable[[int, list[dict[str, float]]], None] | None = None,
    progress: Show | None = None,
) -> list[Solution]:
    """MBD on every start of ``theta0`` (n_starts, n, d) in one batched call, then the refinement
    ``polish`` per start (:class:`.IpoptSettings` or :class:`.BilevelSettings`). Each result's
    ``theta0``/``initial_*`` are the MBD start's, its runtime the sum of both stages.
    ``callback`` is MBD's per-step callback; ``progress`` sees the polished starts as each ends
    (:func:`redundant_mbd.progress.in_turn`)."""
    mbd = solve_mbd_batch(problem, theta0, settings, rng=rng, callback=callback)
    nlp = IpoptNLP(problem, polish) if isinstance(polish, IpoptSettings) else None
    return in_turn(mbd, lambda _, first: _polish(problem, first, nlp, polish), progress)


def _polish(
    problem: MinTimeProblem,
    first: Solution,
    nlp: IpoptNLP | None,
    polish: IpoptSettings | BilevelSettings,
) -> Solution:
    """One MBD answer refined by ``polish``; the better re-verified of the two."""
    t0 = time.perf_counter()
    if nlp is not None:
        refined = solve_ipopt(problem, first.theta, nlp=nlp)
    else:
        refined = solve_bilevel(problem, first.theta, polish)  # type: ignore[arg-type]
    better = refined.feasible and (not first.feasible or refined.duration < first.duration)
    best = refined if better else first
    return replace(
        best,
        theta0=first.theta0,
        initial_duration=first.initial_duration,
        initial_max_error=first.initial_max_error,
        runtime_s=first.runtime_s + time.perf_counter() - t0,
        n_evaluations=first.n_evaluations + refined.n_evaluations,
        source=f"polish-{best.source}" if better else first.source,
    )
