"""The entry points: :func:`solve_scp` (one start; the collision-first phases) and
:func:`solve_scp_batch` (every start side by side)."""

from __future__ import annotations

import itertools
import time
from contextlib import AbstractContextManager, nullcontext
from typing import Any

import numpy as np

from ... import plan_ends
from ...exceptions import InputError
from ...problem import MinTimeProblem
from ...progress import Board, Show
from ..solution import Solution
from .model import Model
from .run import HISTORY_KEYS, Run
from .settings import SCPSettings


def solve_scp(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: SCPSettings | None = None,
    callback: Any = None,
) -> Solution:
    """Minimise ``t_f`` (or, with ``objective = "cycle"``, run-up + t_f + run-out) s.t. the
    tolerances and the joint limits by sequential convex programming.

    With a recipe's ``tcp_speed`` the plan is shaped with its duration free first; a cycle
    problem then minimises the run-up and run-out at the recipe's duration from that answer.

    With collision checking (``problem.collision``) and ``settings.collision_first`` (the
    default), the problem is first solved without it: if that answer keeps the clearance it is
    the answer (no collision row can make a plan faster); otherwise the collision-aware solve
    starts from it, and from ``theta0`` too when that does not end feasible.

    Args:
        problem: The problem (any URDF pair, 2D or 3D path, with or without an orientation task,
            with or without collision checking).
        theta0: Initial coefficients, shape (n_joints, n_coeffs); feasible or not.
        settings: Solver settings (default :class:`SCPSettings`).
        callback: Called after every subproblem with the iteration index and the history entry.

    Returns:
        The re-verified result (the shared result type of every method), ``history`` with one
        entry per subproblem: ``duration``, ``max_error``, ``max_angle_error`` of the iterate,
        ``trust_radius``, ``margin``, ``penalty``, ``violation`` (the iterate's largest excess of
        each tolerance over the stage's level, summed), ``feasibility`` (1 in the feasibility
        phase), ``model_improvement``, ``true_improvement``,
        ``linearisation_error`` (units of the tolerance), ``accepted`` (1/0), ``status``
        (:data:`STATUS_SOLVED`, ...; the worst of the iteration's solves) and ``rows`` (summed
        over the iteration's solves); the solves of every phase one after the other.
    """
    settings = settings or SCPSettings()
    theta0 = np.asarray(problem._check_theta(theta0), dtype=float)
    if theta0.ndim != 2:
        raise InputError(f"theta0 must have shape {problem.theta_shape}, got {theta0.shape}")
    start = time.perf_counter()
    runs: list[Run] = []
    candidates: list[tuple[Any, ...]] = [("initial", theta0)]
    counter = itertools.count()

    def numbered(k: int, entry: dict[str, float]) -> None:
        if callback is not None:
            callback(next(counter), entry)

    def phase(target: MinTimeProblem, start_theta: np.ndarray, name: str) -> list:
        """One solve from ``start_theta``; its candidates (also added to ``candidates``)."""
        run, model = _run(target, start_theta, settings, numbered, theta0)
        runs.append(run)
        found = [(f"{name}iterate", *_plan(model, run.current))]
        if run.best is not None and run.best is not run.current:
            found.append((f"{name}best feasible iterate", *_plan(model, run.best)))
        candidates.extend(found)
        return found

    with _blas_scope(settings):
        if problem.fixed_duration is not None:
            # A recipe's duration: the plan's shape first with the duration free; then, for the
            # cycle, the run-up and run-out at the recipe's duration from it.
            free = plan_ends.free_duration(problem)
            _, shaped, ver = problem.best_verified(_phases(free, theta0, settings, phase))
            if ver.feasible and problem.objective == "cycle":
                phase(problem, shaped, "at the recipe's speed: ")
        else:
            _phases(problem, theta0, settings, phase)
    source, theta, ver = problem.best_verified(candidates)
    return Solution.verified(
        problem,
        theta,
        theta0,
        source,
        time.perf_counter() - start,
        sum(run.evaluations for run in runs),
        {
            key: np.concatenate([run.history[key] for run in runs]).astype(float)
            for key in HISTORY_KEYS
        },
        settings,
        verification=ver,
    )


def _phases(problem: MinTimeProblem, theta0: np.ndarray, settings: SCPSettings, phase: Any) -> list:
    """The candidates of the collision-first phases (or the one phase) from ``theta0``."""
    if problem.collision is None or not settings.collision_first:
        return phase(problem, theta0, "")
    found = phase(problem.without_collision(), theta0, "collision-free problem's ")
    _, free, ver = problem.best_verified(found)
    if ver.feasible:
        return found
    more = phase(problem, free, "")
    if not problem.best_verified(more)[2].feasible:
        more += phase(problem, theta0, "from theta0: ")
    return found + more


def _plan(model: Model, point: Any) -> tuple[np.ndarray, float | None]:
    """A candidate's ``(theta, duration)``: the iterate's own duration where the objective makes
    it a variable (``"cycle"``), else None (the shortest its limits allow)."""
    return model.theta(point.c), (point.duration if model.cycle and model.fixed is None else None)


def _blas_scope(settings: SCPSettings) -> AbstractContextManager[None]:
    """One BLAS thread for the dense method's solves (:func:`.dense.one_blas_thread`)."""
    if settings.solver != "dense":
        return nullcontext()
    from .dense import one_blas_thread

    return one_blas_thread()


def _run(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: SCPSettings,
    callback: Any,
    anchor: np.ndarray,
) -> tuple[Run, Model]:
    """One SCP solve from ``theta0``: its final state and model; with ``settings.leash``, held
    near ``anchor`` (the coefficients the whole solve started from)."""
    model = Model(problem, settings)
    if settings.leash is not None:
        model.hold_near(anchor @ model.to_control.T, settings.leash)
    run = Run(model, model.point(theta0 @ model.to_control.T, jacobians=True))
    for k in range(settings.iterations):
        entry = run.step()
        callback(k, entry)
        if run.finished:
            break
    return run, model


def solve_scp_batch(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: SCPSettings | None = None,
    progress: Show | None = None,
) -> list[Solution]:
    """:func:`solve_scp` for every start of ``theta0`` (n_starts, n_joints, n_coeffs), side by
    side on ``REDUNDANT_MBD_THREADS`` workers (default: the CPU count; forked processes where
    that is safe, else threads: :func:`redundant_mbd.workers.map_parallel`); each start's
    arithmetic is the same as alone. ``progress``, where given, is shown every start's state
    (:class:`~redundant_mbd.progress.StartProgress`) and the seconds since the batch began, about
    twice a second while the starts run and once at the end."""
    from ...workers import map_parallel

    theta0 = np.asarray(theta0, dtype=float)
    if theta0.ndim != 3:
        raise InputError(
            f"theta0 must have shape (n_starts, n_joints, n_coeffs), got {theta0.shape}"
        )
    if progress is None:
        return map_parallel(lambda t0: solve_scp(problem, t0, settings), list(theta0))
    board = Board(len(theta0), progress)

    def one(k: int) -> Solution:
        result = solve_scp(problem, theta0[k], settings, lambda i, e: board.update(k, i, e))
        board.finish(k)
        return result

    results = map_parallel(one, range(len(theta0)), poll=board.poll)
    board.poll()  # the final state, whatever the pool
    return results
