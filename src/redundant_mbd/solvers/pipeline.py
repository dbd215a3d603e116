"""``mbd-scp``: MBD over every start, then SCP from each MBD answer; the better of the two.

MBD is cheap and robust from any start (it never returns worse than a feasible theta0); SCP
turns a feasible trajectory into a local optimum of the full problem. The pipeline returns, per
start, the faster feasible one of MBD's answer and SCP's in the float64 re-verification, so it is
never worse than ``mbd`` alone (docs/solvers.md, with the measurements that chose it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..problem import MinTimeProblem
from ..progress import Show
from .mbd import MBDSettings, RngLike, solve_mbd_batch
from .scp import SCPSettings, solve_scp_batch
from .solution import Solution


@dataclass(frozen=True)
class PipelineSettings:
    """The settings of both stages of :func:`solve_mbd_scp` (what its results record)."""

    mbd: MBDSettings = field(default_factory=MBDSettings)
    scp: SCPSettings = field(default_factory=SCPSettings)

    def to_dict(self) -> dict[str, object]:
        return {"mbd": self.mbd.to_dict(), "scp": self.scp.to_dict()}


def solve_mbd_scp(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: MBDSettings | None = None,
    scp: SCPSettings | None = None,
    rng: RngLike = 0,
    callback: Callable[[int, list[dict[str, float]]], None] | None = None,
    progress: Show | None = None,
) -> list[Solution]:
    """MBD over all starts (one batched call), then SCP from each MBD answer.

    Args:
        problem: The problem.
        theta0: Initial coefficients per start, shape (n_starts, n_joints, n_coeffs).
        settings: MBD settings (default :class:`MBDSettings()`).
        scp: SCP settings (default :class:`SCPSettings()`).
        rng: MBD's seed (one stream per start).
        callback: MBD's per-step callback.
        progress: SCP's display of every start's state (:func:`.solve_scp_batch`).

    Returns:
        One re-verified result per start; ``source`` says which stage gave it, ``runtime_s``
        is MBD's share plus SCP's (the starts' SCP runs share a pool of workers), ``history`` is
        SCP's, and MBD's with its keys prefixed ``mbd_``.
    """
    first = solve_mbd_batch(problem, theta0, settings, rng=rng, callback=callback)
    began = time.perf_counter()
    second = solve_scp_batch(problem, np.stack([r.theta for r in first]), scp, progress)
    share = (time.perf_counter() - began) / len(first)
    results = []
    for start, mbd, refined in zip(theta0, first, second, strict=True):
        source, theta, ver = problem.best_verified(
            [(f"mbd: {mbd.source}", mbd.theta), (f"scp: {refined.source}", refined.theta)]
        )
        history = dict(refined.history)
        history.update({f"mbd_{key}": value for key, value in mbd.history.items()})
        results.append(
            Solution.verified(
                problem,
                theta,
                start,
                source,
                mbd.runtime_s + share,
                mbd.n_evaluations + refined.n_evaluations,
                history,
                PipelineSettings(mbd.settings, refined.settings),
                n_invalid=mbd.n_invalid,
                verification=ver,
            )
        )
    return results
