"""Model-based diffusion (MBD) for the upper-level problem (the paper's Algorithm 1).

The diffusion state ``y`` (shape ``(n_joints, n_coeffs)``) maps to coefficients by
``theta(y) = theta0 + C (spread * y)`` row by row, where ``C`` changes from the sampling coordinates
to the monomial coefficients (``C = I`` for ``coordinates="monomial"``, the paper's choice; the
default samples Bernstein control points, which are in radians and well scaled). Each reverse step
draws ``samples`` candidates around the current state, clips them to [-1, 1], optionally projects
them onto the path constraint, scores them with the adaptive penalty cost
``R = V / V0 + lambda (E / tolerance - 1)``, and moves the state to the softmax-weighted mean through
the MBD score. ``lambda`` follows dual ascent on ``E - tolerance``. With collision checking the
samples are also scored on linearised pair distances (:class:`_Clearances`), with their own
adaptive weight; the returned trajectory's clearance is the exact dense check of its
re-verification.

Deviations from the printed algorithm are options of :class:`MBDSettings`, documented there and in
docs/method.md; :meth:`MBDSettings.paper` gives the printed algorithm.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Literal

import numpy as np

from ..basis import BernsteinBasis, MonomialBasis, matmul_rows
from ..constants import COST_STD_FLOOR, POSITION_LIMIT_SLACK
from ..exceptions import InputError
from ..problem import Evaluation, MinTimeProblem
from .solution import Solution

logger = logging.getLogger(__name__)

Coordinates = Literal["bernstein", "monomial"]
SpreadRule = Literal["absolute", "paper"]
NoiseRule = Literal["reference", "paper"]
InitRule = Literal["zeros", "normal"]
DualRule = Literal["ascent", "paper"]
Precision = Literal["float64", "float32"]
RngLike = np.random.Generator | int | None

#: Tolerance margin (m) a float32-scored sample needs to count as feasible (float32 E is within
#: about 1e-6 m of float64 on the shipped scene; see tests/test_fast.py).
FLOAT32_MARGIN = 1e-5
#: The same for the angle of an orientation task, radians.
FLOAT32_ANGLE_MARGIN = 1e-4
#: With collision checking: the checked pairs that come within this distance (m) of the
#: clearance at the reference trajectory are linearised for scoring the samples.
CONTACT_BAND = 0.05
#: ... at every k-th path point (and the last one).
CONTACT_STRIDE = 4
#: ... around a reference that is the iterate of every k-th step (and theta0 at the start).
CONTACT_INTERVAL = 20
#: Room (m) above the clearance that a sample's linearised distance must keep to count as
#: feasible: the linearisation error of a sample (docs/solvers.md, "MBD and collisions").
CONTACT_MARGIN = 0.002


@dataclass(frozen=True)
class MBDSettings:
    """Settings of :func:`solve_mbd` (defaults chosen by measurement: docs/benchmarks.md).

    Attributes:
        steps: Reverse diffusion steps ``N~`` (> 0).
        samples: Candidates per step ``N_s`` (> 1).
        temperature: Softmax temperature ``tau`` on standardised costs (> 0).
        beta_start: First value of the linear beta schedule.
        beta_end: Last value of the linear beta schedule.
        spread: Exploration range ``sigma``: radians (or metres) per sampling coordinate for
            ``spread_rule="absolute"``; unused for ``"paper"``.
        spread_rule: ``"absolute"``: ``sigma = spread`` for every coefficient. ``"paper"``: the
            paper's rule ``|theta0_jk| + sigma_jk = qbar_j / d`` in monomial coordinates, with
            negative values (frequent for degree-9 fits) set to 0.
        coordinates: Sampling coordinates, ``"bernstein"`` (control points) or ``"monomial"``.
        noise: Sampling standard deviation at step t: ``"reference"``: ``sqrt(1 - abar_t)`` (the
            reference MBD code); ``"paper"``: ``sqrt(1 / abar_{t-1} - 1)`` (Algorithm 1).
        init: Initial diffusion state: ``"zeros"`` (start at theta0) or ``"normal"`` (``N(0, I)``,
            the paper).
        penalty_weight: Initial adaptive weight ``lambda`` (>= 0).
        dual_step: Step ``gamma`` of the ``lambda`` update (>= 0).
        dual_update: ``"ascent"``: ``lambda <- max(0, lambda + gamma (E/eps - 1))``; ``"paper"``:
            the printed ``lambda <- max(0, lambda - gamma (E - eps))`` (shrinks lambda while the
            error is too large).
        projection: Project every sample onto the path constraint before it is scored (one
            Gauss-Newton step of the tool arm, :meth:`MinTimeProblem.project`).
        projection_iterations: Gauss-Newton iterations per projection.
        projection_stride: The projection runs on every ``projection_stride``-th path point (and
            the last; at least 4 points per coefficient); samples are always scored on every
            point. 4 by measurement: a much cheaper step than 1 on the fan-blade scene, mean t_f
            and feasibility held (docs/benchmarks.md, "Projection stride").
        elitism: Track the best sample meeting the tolerance and the position limits (theta0
            included) and return it when it beats the final iterate.
        clip: Clip samples to [-1, 1] (Algorithm 1, line 6).
        precision: Arithmetic of the compiled kernels that score the samples, ``"float64"`` or
            ``"float32"``. The returned trajectory is always re-verified in float64; with float32,
            a sample counts as feasible only if it meets the tolerance with a margin of
            ``FLOAT32_MARGIN``.
    """

    steps: int = 200
    samples: int = 256
    temperature: float = 0.1
    beta_start: float = 1e-4
    beta_end: float = 1e-2
    spread: float = 0.1
    spread_rule: SpreadRule = "absolute"
    coordinates: Coordinates = "bernstein"
    noise: NoiseRule = "reference"
    init: InitRule = "zeros"
    penalty_weight: float = 1.0
    dual_step: float = 0.1
    dual_update: DualRule = "ascent"
    projection: bool = True
    projection_iterations: int = 2
    projection_stride: int = 4
    elitism: bool = True
    clip: bool = True
    precision: Precision = "float32"

    def __post_init__(self) -> None:
        def need(ok: bool, key: str, what: str) -> None:
            if not ok:
                raise InputError(f"solver setting {key}={getattr(self, key)!r}: {what}")

        for key in ("steps", "samples", "projection_iterations", "projection_stride"):
            value = getattr(self, key)
            need(
                isinstance(value, int | np.integer) and not isinstance(value, bool),
                key,
                "must be an integer",
            )
        need(self.steps > 0, "steps", "must be > 0")
        need(self.samples > 1, "samples", "must be > 1")
        need(self.projection_iterations > 0, "projection_iterations", "must be > 0")
        need(self.projection_stride > 0, "projection_stride", "must be > 0")
        need(np.isfinite(self.temperature) and self.temperature > 0, "temperature", "must be > 0")
        need(0 < self.beta_start < 1, "beta_start", "must be in (0, 1)")
        need(0 < self.beta_end < 1, "beta_end", "must be in (0, 1)")
        need(np.isfinite(self.spread) and self.spread > 0, "spread", "must be > 0")
        need(
            np.isfinite(self.penalty_weight) and self.penalty_weight >= 0,
            "penalty_weight",
            "must be >= 0",
        )
        need(np.isfinite(self.dual_step) and self.dual_step >= 0, "dual_step", "must be >= 0")
        for key, choices in (
            ("spread_rule", ("absolute", "paper")),
            ("coordinates", ("bernstein", "monomial")),
            ("noise", ("reference", "paper")),
            ("init", ("zeros", "normal")),
            ("dual_update", ("ascent", "paper")),
            ("precision", ("float64", "float32")),
        ):
            need(getattr(self, key) in choices, key, f"choose one of {list(choices)}")

    @classmethod
    def paper(cls, **overrides: object) -> MBDSettings:
        """Algorithm 1 as printed: monomial coordinates, the paper's spread rule, noise and
        initialisation, the printed lambda update, no projection and no elitism."""
        base = cls(
            coordinates="monomial",
            spread_rule="paper",
            noise="paper",
            init="normal",
            dual_update="paper",
            projection=False,
            elitism=False,
        )
        return replace(base, **overrides)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def penalty_cost(
    problem: MinTimeProblem,
    speed_bound: np.ndarray,
    max_error: np.ndarray,
    max_angle_error: np.ndarray,
    v_scale: float,
    penalty_weight: float,
    angle_weight: float,
    clearance_excess: np.ndarray | None = None,
    clearance_weight: float = 0.0,
) -> np.ndarray:
    """The adaptive penalty cost that MBD and CMA-ES rank samples by:
    ``V / V0 + lambda (E / tolerance - 1)`` (``+ mu (A / angle_tolerance - 1)`` with an
    orientation task, ``+ nu max(0, x)`` with the clearance excess ``x`` of collision checking),
    for evaluated samples (arrays of one shape; the weights are scalars)."""
    cost = speed_bound / v_scale + penalty_weight * (max_error / problem.tolerance - 1.0)
    if problem.angle_tolerance is not None:
        cost = cost + angle_weight * (max_angle_error / problem.angle_tolerance - 1.0)
    if clearance_excess is not None:
        cost = cost + clearance_weight * np.maximum(clearance_excess, 0.0)
    return cost


class _Clearances:
    """The checked pair distances of one start's samples, linearised at a reference trajectory.

    At every ``CONTACT_STRIDE``-th path point, each pair closer than ``clearance +
    CONTACT_BAND`` at the reference is a contact ``d(q) ~ d_ref + g . (q - q_ref)`` (coal's
    exact distance and its witness-point gradient, :meth:`CollisionModel.near`); a sample's
    clearance is the smallest of its contacts' values, capped at ``clearance + CONTACT_BAND``.
    This scores the samples only: the returned trajectory's clearance is the dense exact check
    of the re-verification.
    """

    def __init__(self, problem: MinTimeProblem) -> None:
        collision = problem.collision
        assert collision is not None
        self.collision = collision
        self.clearance = float(collision.clearance)
        #: Excesses are counted in this unit (m): the larger of the clearance and the tolerance.
        self.unit = max(self.clearance, problem.tolerance)
        self.cap = self.clearance + CONTACT_BAND
        n = problem.n_points
        points = np.unique(np.r_[np.arange(0, n, CONTACT_STRIDE), n - 1])
        self.basis = problem.p0[points]  # (P, d)
        #: Per contact, its distance as an affine function of the coefficients (n * d,):
        #: ``d_ref + g . (q - q_ref) = offset + slope . theta`` with ``q = theta @ basis_row``.
        self.slope = np.zeros((0, problem.n_joints * problem.n_coeffs))
        self.offset = np.zeros(0)

    def update(self, theta: np.ndarray) -> None:
        """Linearise at the trajectory ``theta`` (n, d)."""
        q = theta @ self.basis.T  # (n, P)
        near = self.collision.near(q.T, CONTACT_BAND)
        idx = np.array([k for k, _, _, _ in near], dtype=int)
        d_ref = np.array([d for _, _, d, _ in near], dtype=float)
        grad = np.array([g for _, _, _, g in near], dtype=float).reshape(len(idx), len(q))
        self.slope = (grad[:, :, None] * self.basis[idx][:, None, :]).reshape(len(idx), theta.size)
        self.offset = d_ref - self.slope @ theta.ravel()

    def minimum(self, thetas: np.ndarray) -> np.ndarray:
        """The smallest linearised pair distance (m) of each trajectory of ``thetas``
        (..., n, d), capped at ``clearance + CONTACT_BAND``."""
        if not len(self.offset):
            return np.full(thetas.shape[:-2], self.cap)
        flat = thetas.reshape(*thetas.shape[:-2], -1)
        dist = flat @ self.slope.T + self.offset
        return np.minimum(dist.min(axis=-1), self.cap)

    def excess(self, distance: np.ndarray) -> np.ndarray:
        """``(clearance + CONTACT_MARGIN - distance) / unit``: > 0 where a sample is not
        feasible."""
        return (self.clearance + CONTACT_MARGIN - distance) / self.unit

    def feasible(self, distance: np.ndarray) -> np.ndarray:
        return self.excess(distance) <= 0.0


def _schedule(settings: MBDSettings) -> tuple[np.ndarray, np.ndarray]:
    """``alphas`` (index 1..T at positions 1..T) and ``abar`` (``abar[0] = 1``), length T + 1."""
    betas = np.linspace(settings.beta_start, settings.beta_end, settings.steps)
    alphas = np.concatenate([[1.0], 1.0 - betas])
    return alphas, np.cumprod(alphas)


def sampling_map(
    problem: MinTimeProblem, theta0: np.ndarray, settings: MBDSettings
) -> tuple[np.ndarray, np.ndarray]:
    """``(C, sigma)``: ``theta = theta0 + (sigma * y) @ C.T`` (C: n_coeffs x n_coeffs)."""
    if not isinstance(problem.basis, MonomialBasis):
        raise InputError(
            f"the MBD solver stores monomial coefficients; got a {problem.basis.kind} basis"
        )
    d = problem.n_coeffs
    if settings.coordinates == "bernstein":
        change = BernsteinBasis(problem.basis.degree).change_to(problem.basis)
    else:
        change = np.eye(d)
    if settings.spread_rule == "paper":
        qbar = np.maximum(np.abs(problem.lower), np.abs(problem.upper))
        sigma = np.maximum(qbar[:, None] / d - np.abs(theta0), 0.0)
        if settings.coordinates != "monomial":
            raise InputError("spread_rule='paper' is defined for coordinates='monomial' only")
    else:
        sigma = np.full(theta0.shape, settings.spread)
    return change, sigma


def _generators(rng: RngLike | Sequence[RngLike], n: int) -> list[np.random.Generator]:
    """One generator per start: a Generator is used as is (n = 1 only), a seed seeds each start."""
    if isinstance(rng, Sequence) and not isinstance(rng, str):
        if len(rng) != n:
            raise InputError(f"got {len(rng)} random generators for {n} starts")
        return [r if isinstance(r, np.random.Generator) else np.random.default_rng(r) for r in rng]
    if isinstance(rng, np.random.Generator):
        if n != 1:
            raise InputError("pass one Generator per start (a list), or a seed")
        return [rng]
    return [np.random.default_rng(rng) for _ in range(n)]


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
    """:func:`solve_mbd` for several starts in one vectorised run.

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
    n_starts = theta0.shape[0]
    rngs = _generators(rng, n_starts)
    start = time.perf_counter()
    shape = problem.theta_shape
    n_samples = settings.samples
    maps = [sampling_map(problem, t0, settings) for t0 in theta0]
    change = maps[0][0]
    change_inv = np.linalg.inv(change)
    sigma = np.stack([m[1] for m in maps])  # (K, n, d)
    safe_sigma = np.where(sigma > 0, sigma, 1.0)
    tol = problem.tolerance
    precision = settings.precision

    every = slice(0, n_starts)

    def to_theta(y: np.ndarray, g: slice = every) -> np.ndarray:  # y (K, ..., n, d)
        extra = (slice(None),) + (None,) * (y.ndim - 3)
        return theta0[g][extra] + matmul_rows(sigma[g][extra] * y, change.T)

    def to_y(theta: np.ndarray, g: slice) -> np.ndarray:  # theta (K, S, n, d)
        dev = matmul_rows(theta - theta0[g, None], change_inv.T) / safe_sigma[g, None]
        return np.where(sigma[g, None] > 0, dev, 0.0)

    margin = FLOAT32_MARGIN if precision == "float32" else 0.0

    # An orientation task (tool axis vs path normals) has its own tolerance and adaptive weight.
    angle_tol = problem.angle_tolerance
    angle_margin = FLOAT32_ANGLE_MARGIN if precision == "float32" else 0.0

    # theta0 with the float64 NumPy reference (one trajectory each)
    initial_ev = [problem.evaluate(t0) for t0 in theta0]
    initial = Evaluation(
        *(
            np.array([getattr(e, f) for e in initial_ev])
            for f in ("speed_bound", "max_error", "position_violation", "max_angle_error")
        )
    )
    v0 = initial.speed_bound
    v_scale = np.where(v0 > 0, v0, 1.0)
    best_theta = theta0.copy()
    initial_ok = problem.feasible(initial)
    # With collision checking the samples are scored on linearised pair distances.
    clear: list[_Clearances] | None = None
    if problem.collision is not None:
        clear = [_Clearances(problem) for _ in range(n_starts)]
        for k in range(n_starts):
            clear[k].update(theta0[k])
            initial_ok[k] &= bool(clear[k].feasible(clear[k].minimum(theta0[k])))
    best_v = np.where(settings.elitism & initial_ok, v0, np.inf)

    alphas, abar = _schedule(settings)
    if settings.init == "zeros":
        y = np.zeros((n_starts, *shape))
    else:
        y = np.stack([r.standard_normal(shape) for r in rngs])
    lam = np.full(n_starts, float(settings.penalty_weight))
    mu = np.full(n_starts, float(settings.penalty_weight))  # weight of the angle constraint
    nu = np.full(n_starts, float(settings.penalty_weight))  # weight of the clearance
    n_invalid = np.zeros(n_starts, dtype=int)
    keys: tuple[str, ...] = (
        "duration",
        "max_error",
        "penalty_weight",
        "best_duration",
        "n_feasible",
    )
    if angle_tol is not None:
        keys += ("max_angle_error", "angle_weight")
    if clear is not None:
        keys += ("min_clearance", "clearance_weight")
    hist: list[dict[str, list[float]]] = [{k: [] for k in keys} for _ in range(n_starts)]
    # Starts are split into groups whose steps are pipelined: while the kernels score the other
    # groups' samples (on every core, without the GIL), this thread does the bookkeeping of one.
    # Each start's arithmetic and random stream are those of a solve on its own.
    groups = _groups(n_starts, problem.can_overlap(precision))
    entries: list[dict[str, float]] = [{} for _ in range(n_starts)]

    def launch(g: slice, t: int) -> tuple[np.ndarray, np.ndarray, Callable[[], tuple]]:
        """Draw group ``g``'s samples of step ``t`` and start scoring them."""
        if settings.noise == "paper":
            std = np.sqrt(1.0 / abar[t - 1] - 1.0)
        else:
            std = np.sqrt(1.0 - abar[t])
        center = y[g] / np.sqrt(abar[t - 1])
        ys = np.empty((g.stop - g.start, n_samples, *shape))
        for j, k in enumerate(_range(g)):
            rngs[k].standard_normal(out=ys[j])
        ys *= std
        ys += center[:, None]
        if settings.clip:
            np.clip(ys, -1.0, 1.0, out=ys)
        flat = to_theta(ys, g).reshape(-1, *shape)
        iterations = settings.projection_iterations if settings.projection else 0
        pending = problem.project_evaluate_async(
            flat,
            iterations,
            precision=precision,
            stride=settings.projection_stride,
            overlap=len(groups) > 1,
        )
        return center, ys, pending

    def finish(g: slice, t: int, center: np.ndarray, ys: np.ndarray, pending) -> None:
        """Collect group ``g``'s scores of step ``t`` and take its step."""
        flat, ev = pending()
        n_group = g.stop - g.start
        thetas = flat.reshape(n_group, n_samples, *shape)
        if settings.projection:
            ys = to_y(thetas, g)
        v_s = ev.speed_bound.reshape(n_group, n_samples)
        e_s = ev.max_error.reshape(n_group, n_samples)
        p_s = ev.position_violation.reshape(n_group, n_samples)
        a_s = np.broadcast_to(ev.max_angle_error, (n_group * n_samples,)).reshape(
            n_group, n_samples
        )
        finite = np.isfinite(v_s) & np.isfinite(e_s) & np.isfinite(a_s)
        n_invalid[g] += (~finite).sum(axis=1)
        valid = finite & (p_s <= POSITION_LIMIT_SLACK)
        feas = problem.feasible(ev, margin, angle_margin).reshape(n_group, n_samples)

        excess = None
        if clear is not None:  # the samples' linearised clearances: a cost term and feasibility
            dist = np.stack([clear[k].minimum(thetas[j]) for j, k in enumerate(_range(g))])
            excess = clear[g.start].excess(dist)
            feas &= clear[g.start].feasible(dist)
        y_bar = center.copy()  # a start with nothing usable keeps its (rescaled) state
        for j, k in enumerate(_range(g)):
            if settings.elitism and feas[j].any():
                i = int(np.argmin(np.where(feas[j], v_s[j], np.inf)))
                if v_s[j, i] < best_v[k]:
                    best_theta[k], best_v[k] = thetas[j, i], v_s[j, i]
            if valid[j].any():
                ok = valid[j]
                cost = penalty_cost(
                    problem,
                    v_s[j, ok],
                    e_s[j, ok],
                    a_s[j, ok],
                    v_scale[k],
                    lam[k],
                    mu[k],
                    None if excess is None else excess[j, ok],
                    nu[k],
                )
                c = -cost
                spread_c = c.std()
                if spread_c > COST_STD_FLOOR:
                    z = (c - c.mean()) / (spread_c * settings.temperature)
                    w = np.exp(z - z.max())
                else:
                    w = np.ones_like(c)
                y_bar[j] = np.tensordot(w / w.sum(), ys[j, valid[j]], axes=1)
        score = (-y[g] + np.sqrt(abar[t]) * y_bar) / (1.0 - abar[t])
        y[g] = (y[g] + (1.0 - abar[t]) * score) / np.sqrt(alphas[t])

        iterate = to_theta(y[g], g)
        it = problem.evaluate(iterate, precision)
        e_it = it.max_error
        if settings.dual_update == "ascent":
            lam[g] = np.maximum(0.0, lam[g] + settings.dual_step * (e_it / tol - 1.0))
        else:
            lam[g] = np.maximum(0.0, lam[g] - settings.dual_step * (e_it - tol))
        if angle_tol is not None:  # dual ascent on the angle constraint (both update rules)
            a_it = np.asarray(it.max_angle_error)
            mu[g] = np.maximum(0.0, mu[g] + settings.dual_step * (a_it / angle_tol - 1.0))
        better = (
            settings.elitism
            & problem.feasible(it, margin, angle_margin)
            & (it.speed_bound < best_v[g])
        )
        d_it = None
        if clear is not None:
            d_it = np.array([clear[k].minimum(iterate[j]) for j, k in enumerate(_range(g))])
            # dual ascent; the decrease bounded like the angle's (whose excess is >= -1)
            x_it = np.maximum(clear[g.start].excess(d_it), -1.0)
            nu[g] = np.maximum(0.0, nu[g] + settings.dual_step * x_it)
            better &= clear[g.start].feasible(d_it)
        best_theta[g][better] = iterate[better]
        best_v[g] = np.where(better, it.speed_bound, best_v[g])
        if clear is not None and (settings.steps - t + 1) % CONTACT_INTERVAL == 0 and t > 1:
            for j, k in enumerate(_range(g)):  # the next samples are scored around the iterate
                clear[k].update(iterate[j])
        for j, k in enumerate(_range(g)):
            entry = {
                "duration": float(np.sqrt(it.speed_bound[j])),
                "max_error": float(e_it[j]),
                "penalty_weight": float(lam[k]),
                "best_duration": float(np.sqrt(best_v[k])),
                "n_feasible": float(feas[j].sum()),
            }
            if angle_tol is not None:
                entry["max_angle_error"] = float(np.asarray(it.max_angle_error)[j])
                entry["angle_weight"] = float(mu[k])
            if clear is not None and d_it is not None:
                entry["min_clearance"] = float(d_it[j])
                entry["clearance_weight"] = float(nu[k])
            for key, value in entry.items():
                hist[k][key].append(value)
            entries[k] = entry

    pending = [launch(g, settings.steps) for g in groups]
    for step, t in enumerate(range(settings.steps, 0, -1)):
        for gi, g in enumerate(groups):
            finish(g, t, *pending[gi])
            if t > 1:
                pending[gi] = launch(g, t - 1)
        if callback is not None:
            callback(step, list(entries))

    final = to_theta(y)
    runtime = (time.perf_counter() - start) / n_starts
    results = []
    for k in range(n_starts):
        candidates = [("iterate", final[k])]
        if settings.elitism:
            candidates += [("elite", best_theta[k]), ("initial", theta0[k])]
        source, theta, ver = problem.best_verified(candidates)
        if np.array_equal(theta, theta0[k]):
            source = "initial"
        logger.info(
            "MBD: t_f %.4f -> %.4f s, E %.3g m, %s",
            np.sqrt(v0[k]),
            ver.duration,
            ver.max_error,
            source,
        )
        results.append(
            Solution(
                theta=theta,
                theta0=theta0[k].copy(),
                duration=ver.duration,
                max_error=ver.max_error,
                feasible=ver.feasible,
                initial_duration=float(np.sqrt(v0[k])),
                initial_max_error=float(initial.max_error[k]),
                source=source,
                runtime_s=runtime,
                n_evaluations=1 + settings.steps * (n_samples + 1),
                n_invalid=int(n_invalid[k]),
                verification=ver,
                history={key: np.asarray(v) for key, v in hist[k].items()},
                settings=settings,
            )
        )
    return results


#: Groups of starts whose steps a batched solve pipelines (fewer with fewer starts). Four was the
#: fastest of 2, 3, 4 and 8 on the fan-blade scene (docs/benchmarks.md): the kernel threads always
#: have another group's samples queued while this thread does one group's bookkeeping; with
#: eight, per-call overhead takes over.
PIPELINE_GROUPS = 4


def _groups(n_starts: int, overlap: bool) -> list[slice]:
    """Up to :data:`PIPELINE_GROUPS` pipelined groups of the starts (as equal as can be) where
    the kernels run in the background, else one group."""
    k = min(n_starts, PIPELINE_GROUPS) if overlap else 1
    bounds = [n_starts * i // k for i in range(k + 1)]
    return [slice(a, b) for a, b in itertools.pairwise(bounds)]


def _range(g: slice) -> range:
    return range(g.start, g.stop)
