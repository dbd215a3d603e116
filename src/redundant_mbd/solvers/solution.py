"""The result type every method returns (qpsolvers' ``Solution`` is the model): the returned
coefficients with their float64 re-verification, the start's, the method's history and
settings."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..problem import MinTimeProblem
from ..verification import Verification


@dataclass
class Solution:
    """The outcome of one start of any method (MBD, SCP, the pipelines and every baseline).

    Attributes:
        theta: Returned monomial coefficients, shape (n_joints, n_coeffs).
        theta0: Initial coefficients, same shape.
        duration: ``t_f`` of ``theta`` (float64 re-verification), seconds.
        max_error: ``E(theta)``, metres.
        feasible: Re-verified: tolerance and position limits hold at every path point.
        initial_duration: ``t_f(theta0)``, seconds.
        initial_max_error: ``E(theta0)``, metres.
        source: Which candidate was returned (``"iterate"``, ``"elite"``, ``"initial"``, or a
            method's own names).
        runtime_s: Wall time of the solve, seconds (a batched solve's wall time divided by its
            number of starts).
        n_evaluations: Trajectories evaluated (samples and iterates).
        n_invalid: Samples excluded for non-finite values.
        verification: The float64 verification of ``theta``.
        history: The method's per-iteration record, arrays by key (MBD: ``duration`` and
            ``max_error`` of the iterate, ``penalty_weight``, ``best_duration``, ``n_feasible``;
            SCP: :data:`~redundant_mbd.solvers.scp.HISTORY_KEYS`).
        settings: The method's settings (a dataclass with ``to_dict``).
    """

    theta: np.ndarray
    theta0: np.ndarray
    duration: float
    max_error: float
    feasible: bool
    initial_duration: float
    initial_max_error: float
    source: str
    runtime_s: float
    n_evaluations: int
    n_invalid: int
    verification: Verification
    history: dict[str, np.ndarray]
    settings: Any

    @classmethod
    def verified(
        cls,
        problem: MinTimeProblem,
        theta: np.ndarray,
        theta0: np.ndarray,
        source: str,
        runtime_s: float,
        n_evaluations: int,
        history: dict[str, np.ndarray],
        settings: object,
        n_invalid: int = 0,
        verification: Verification | None = None,
    ) -> Solution:
        """A result whose figures are the float64 re-verification of ``theta`` (and of
        ``theta0`` for the ``initial_*`` fields): how every baseline reports."""
        ver = verification if verification is not None else problem.verify(theta)
        initial = problem.verify(theta0)
        return cls(
            theta=theta,
            theta0=theta0,
            duration=ver.duration,
            max_error=ver.max_error,
            feasible=ver.feasible,
            initial_duration=initial.duration,
            initial_max_error=initial.max_error,
            source=source,
            runtime_s=runtime_s,
            n_evaluations=n_evaluations,
            n_invalid=n_invalid,
            verification=ver,
            history=history,
            settings=settings,
        )

    @property
    def improvement(self) -> float:
        """Relative reduction of ``t_f`` from theta0 (0.25 means 25 % faster)."""
        return 1.0 - self.duration / self.initial_duration if self.initial_duration > 0 else 0.0
