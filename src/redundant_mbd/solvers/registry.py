"""Every solver of the upper-level problem by name, behind one call (the API and the CLI use it);
what each method is lives in :mod:`.methods` (:data:`~.methods.METHOD_TABLE`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InputError
from .methods import DEFAULT_METHOD, METHODS, MethodCall, method_spec

if TYPE_CHECKING:
    from ..problem import MinTimeProblem
    from ..progress import Show
    from .mbd import MBDSettings, RngLike
    from .solution import Solution

__all__ = ["DEFAULT_METHOD", "METHODS", "solve"]


def solve(
    method: str,
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: MBDSettings | None = None,
    rng: RngLike = 0,
    method_settings: Any = None,
    callback: Callable[[int, list[dict[str, float]]], None] | None = None,
    progress: Show | None = None,
) -> list[Solution]:
    """Solve every start of ``theta0`` (n_starts, n_joints, n_coeffs) with ``method``.

    Args:
        method: One of :data:`~.methods.METHODS`.
        problem: The problem.
        theta0: Initial coefficients per start (the same for every method).
        settings: MBD settings of ``mbd``, ``mbd-scp`` and ``mbd-polish`` (default
            :class:`MBDSettings()`) and of ``mbd-paper`` (default :meth:`MBDSettings.paper`).
        rng: Seed of the random methods (MBD per start, CMA-ES).
        method_settings: The method's own settings (:class:`.SCPSettings` for ``scp`` and
            ``mbd-scp``, :class:`.BilevelSettings`,
            :class:`.IpoptSettings`, :class:`.CMAESSettings`, or the polish's
            :class:`.BilevelSettings`); None: its defaults (for ``cmaes``: the budget, spread
            and projection of ``settings``, :meth:`.CMAESSettings.matching`). CMA-ES start ``k``
            gets the seed ``rng + k``.
        callback: MBD's per-step callback (``mbd``, ``mbd-paper``, ``mbd-scp``).
        progress: Shown every start's state while SCP runs (``scp``, ``mbd-scp``; see
            :func:`~redundant_mbd.solvers.scp.solve_scp_batch`).

    Returns:
        One re-verified :class:`~redundant_mbd.solvers.solution.Solution` per start.

    Raises:
        InputError: An unknown method (the message lists them), a method that does not minimise
            the problem's objective, or a theta0 of the wrong rank.
    """
    spec = method_spec(method)
    if problem.objective != "t_f" and not spec.optimises_cycle:
        cycle = ", ".join(name for name in METHODS if method_spec(name).optimises_cycle)
        raise InputError(
            f"method {method!r} minimises t_f only; objective = {problem.objective!r} is "
            f"minimised by {cycle}: choose one of them, or objective 't_f' (the paper's problem: "
            "[problem] objective = 't_f', or solve --objective t_f)"
        )
    theta0 = np.asarray(theta0, dtype=float)
    if theta0.ndim != 3:
        raise InputError(
            f"theta0 must have shape (n_starts, n_joints, n_coeffs), got {theta0.shape}"
        )
    return spec.run(MethodCall(problem, theta0, settings, rng, method_settings, callback, progress))
