"""Model-based diffusion (MBD) for the upper-level problem (the paper's Algorithm 1).

The diffusion state ``y`` (shape ``(n_joints, n_coeffs)``) maps to coefficients by
``theta(y) = theta0 + C (spread * y)`` row by row, where ``C`` changes from the sampling coordinates
to the monomial coefficients (``C = I`` for ``coordinates="monomial"``, the paper's choice; the
default samples Bernstein control points, which are in radians and well scaled). Each reverse step
draws ``samples`` candidates around the current state, clips them to [-1, 1], optionally projects
them onto the path constraint, scores them with the adaptive penalty cost
``R = V / V0 + lambda (E / tolerance - 1)``, and moves the state to the softmax-weighted mean through
the MBD score. ``lambda`` follows dual ascent on ``E - tolerance``. With collision checking the
samples are also scored on linearised pair distances (:class:`~.mbd_run.Clearances`), with their own
adaptive weight; the returned trajectory's clearance is the exact dense check of its
re-verification.

Deviations from the printed algorithm are options of :class:`MBDSettings`, documented there and in
docs/method.md; :meth:`MBDSettings.paper` gives the printed algorithm.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from ..exceptions import InputError
from ..problem import MinTimeProblem
from .mbd_run import MBDRun, generators, penalty_cost, sampling_map
from .mbd_settings import (
    CONTACT_BAND,
    CONTACT_INTERVAL,
    CONTACT_MARGIN,
    CONTACT_STRIDE,
    FLOAT32_ANGLE_MARGIN,
    FLOAT32_MARGIN,
    Coordinates,
    DualRule,
    InitRule,
    MBDSettings,
    NoiseRule,
    Precision,
    RngLike,
    SpreadRule,
)
from .solution import Solution

__all__ = [
    "CONTACT_BAND",
    "CONTACT_INTERVAL",
    "CONTACT_MARGIN",
    "CONTACT_STRIDE",
    "FLOAT32_ANGLE_MARGIN",
    "FLOAT32_MARGIN",
    "Coordinates",
    "DualRule",
    "InitRule",
    "MBDSettings",
    "NoiseRule",
    "Precision",
    "RngLike",
    "SpreadRule",
    "penalty_cost",
    "sampling_map",
    "solve_mbd",
    "solve_mbd_batch",
]


def solve_mbd(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: MBDSettings | None = None,
    rng: RngLike = 0,
    callback: Callable[[int, dict[str, float]], None] | None = None,
) -> Solution:
    """Minimise ``V(theta)`` s.t. ``E(theta) <= tolerance`` and position limits, by MBD.

    Args:
        problem: The problem.
        theta0: Initial coefficients (e.g. :func:`~redundant_mbd.initial_guess.initial_guess`),
            shape (n_joints, n_coeffs).
        settings: Solver settings (default :class:`MBDSettings`).
        rng: A ``numpy.random.Generator`` or a seed; the same seed gives the same result.
        callback: Called after each step with the step index (0-based) and the history entries.

    Returns:
        The result; ``feasible`` is set from a float64 re-verification of the returned ``theta``.
    """
    theta0 = np.asarray(problem._check_theta(theta0), dtype=float)
    if theta0.ndim != 2:
        raise InputError(f"theta0 must have shape {problem.theta_shape}, got {theta0.shape}")
    batch_callback = None
    if callback is not None:

        def batch_callback(step: int, entries: list[dict[str, float]]) -> None:
            callback(step, entries[0])

    return solve_mbd_batch(problem, theta0[None], settings, [rng], batch_callback)[0]


def solve_mbd_batch(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: MBDSettings | None = None,
    rng: RngLike | Sequence[RngLike] = 0,
    callback: Callable[[int, list[dict[str, float]]], None] | None = None,
) -> list[Solution]:
    """:func:`solve_mbd` for several starts in one vectorised run (:class:`~.mbd_run.MBDRun`).

    Every step scores the samples of all starts in one kernel call (``starts x samples``
    candidates), which keeps both cores busy. Each start has its own random stream, so start ``k``
    gives exactly what ``solve_mbd(problem, theta0[k], settings, rng[k])`` gives.

    Args:
        problem: The problem.
        theta0: Initial coefficients of the starts, shape (n_starts, n_joints, n_coeffs).
        settings: Solver settings, shared by all starts.
        rng: A seed (each start is seeded with it), or one Generator/seed per start.
        callback: Called after each step with the step index and one history entry per start.

    Returns:
        One result per start. Each ``runtime_s`` is the wall time of the whole batch divided by
        the number of starts.
    """
    settings = settings or MBDSettings()
    theta0 = np.array(problem._check_theta(theta0), dtype=float)
    if theta0.ndim != 3:
        raise InputError(
            f"theta0 must have shape (n_starts, {problem.n_joints}, {problem.n_coeffs}), "
            f"got {theta0.shape}"
        )
    rngs = generators(rng, theta0.shape[0])
    start = time.perf_counter()
    run = MBDRun(problem, theta0, settings, rngs)
    run.run(callback)
    return run.results((time.perf_counter() - start) / theta0.shape[0])
