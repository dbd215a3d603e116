"""Every solver of the upper-level problem by name, behind one call (the API and the CLI use it).

====================  ==========================================================================
``scp``               sequential convex programming from theta0 (:mod:`.scp`; the default)
``mbd-scp``           MBD, then SCP from its answers (:mod:`.pipeline`)
``mbd``               the library's MBD solver (:func:`~redundant_mbd.solvers.mbd.solve_mbd_batch`)
``mbd-paper``         Algorithm 1 as printed (:meth:`~redundant_mbd.solvers.mbd.MBDSettings.paper`)
``bilevel``           the predecessor's primal-dual method (:mod:`.bilevel`)
``ipopt``             IPOPT on the full NLP (:mod:`.ipopt`, needs the ``baselines`` extra)
``cmaes``             CMA-ES on MBD's objective and budget (:mod:`.cmaes`, ``baselines`` extra)
``mbd-polish``        MBD, then IPOPT with an L-BFGS Hessian from its answer (:mod:`.polish`,
                      ``baselines`` extra; ``polish=POLISH_BILEVEL``: bi-level steps instead)
====================  ==========================================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from ..exceptions import InputError
from ..problem import MinTimeProblem
from .mbd import MBDSettings, RngLike, solve_mbd_batch
from .pipeline import solve_mbd_scp
from .scp import solve_scp_batch
from .solution import Solution

METHODS = ("scp", "mbd-scp", "mbd", "mbd-paper", "bilevel", "ipopt", "cmaes", "mbd-polish")
#: The method of ``redundant-mbd solve`` and of :func:`solve` when none is named.
DEFAULT_METHOD = "scp"


def solve(
    method: str,
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: MBDSettings | None = None,
    rng: RngLike = 0,
    method_settings: Any = None,
    callback: Callable[[int, list[dict[str, float]]], None] | None = None,
) -> list[Solution]:
    """Solve every start of ``theta0`` (n_starts, n_joints, n_coeffs) with ``method``.

    Args:
        method: One of :data:`METHODS`.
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

    Returns:
        One re-verified :class:`~redundant_mbd.solvers.solution.Solution` per start.
    """
    theta0 = np.asarray(theta0, dtype=float)
    if theta0.ndim != 3:
        raise InputError(
            f"theta0 must have shape (n_starts, n_joints, n_coeffs), got {theta0.shape}"
        )
    seed = rng if isinstance(rng, int) or rng is None else 0
    if method == "scp":
        return solve_scp_batch(problem, theta0, method_settings)
    if method == "mbd-scp":
        return solve_mbd_scp(problem, theta0, settings, method_settings, rng=rng, callback=callback)
    if method == "mbd":
        return solve_mbd_batch(problem, theta0, settings, rng=rng, callback=callback)
    if method == "mbd-paper":
        paper = settings if settings is not None else MBDSettings.paper()
        return solve_mbd_batch(problem, theta0, paper, rng=rng, callback=callback)
    if method == "bilevel":
        from ..baselines.bilevel import solve_bilevel

        return [solve_bilevel(problem, t0, method_settings) for t0 in theta0]
    if method == "ipopt":
        from ..baselines.ipopt import IpoptNLP, IpoptSettings, solve_ipopt

        nlp = IpoptNLP(problem, method_settings or IpoptSettings())
        return [solve_ipopt(problem, t0, nlp=nlp) for t0 in theta0]
    if method == "cmaes":
        from ..baselines.cmaes import CMAESSettings, solve_cmaes

        cma_settings = method_settings or CMAESSettings.matching(settings or MBDSettings())
        return [
            solve_cmaes(problem, t0, replace(cma_settings, seed=(seed or 0) + k))
            for k, t0 in enumerate(theta0)
        ]
    if method == "mbd-polish":
        from ..baselines.polish import POLISH, solve_mbd_polish

        return solve_mbd_polish(
            problem, theta0, settings, rng=rng, polish=method_settings or POLISH
        )
    raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
