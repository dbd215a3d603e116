"""Model-based diffusion (MBD) for the upper-level problem (the paper's Algorithm 1).

The diffusion state ``y`` (shape ``(n_joints, n_coeffs)``) maps to coefficients by
``theta(y) = theta0 + C (spread * y)`` row by row, where ``C`` changes from the sampling coordinates
to the monomial coefficients (``C = I`` for ``coordinates="monomial"``, the paper's choice; the
default samples Bernstein control points, which are in radians and well scaled). Each reverse step
draws ``samples`` candidates around the current state, clips them to [-1, 1], optionally projects
them onto the path constraint, scores them with the adaptive penalty cost
``R = V / V0 + lambda (E / tolerance - 1)``, and moves the state to the softmax-weighted mean through
the MBD score. ``lambda`` follows dual ascent on ``E - tolerance``.

Deviations from the printed algorithm are options of :class:`MBDSettings`, documented there and in
the README ("Deviations from the paper"); :meth:`MBDSettings.paper` gives the printed algorithm.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Literal

import numpy as np

from .basis import BernsteinBasis, MonomialBasis
from .constants import COST_STD_FLOOR, POSITION_LIMIT_SLACK
from .exceptions import InputError
from .problem import MinTimeProblem, Verification

logger = logging.getLogger(__name__)

Coordinates = Literal["bernstein", "monomial"]
SpreadRule = Literal["absolute", "paper"]
NoiseRule = Literal["reference", "paper"]
InitRule = Literal["zeros", "normal"]
DualRule = Literal["ascent", "paper"]


@dataclass(frozen=True)
class MBDSettings:
    """Settings of :func:`solve_mbd` (defaults chosen by measurement; see the README).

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
        elitism: Track the best sample meeting the tolerance and the position limits (theta0
            included) and return it when it beats the final iterate.
        clip: Clip samples to [-1, 1] (Algorithm 1, line 6).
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
    elitism: bool = True
    clip: bool = True

    def __post_init__(self) -> None:
        def need(ok: bool, key: str, what: str) -> None:
            if not ok:
                raise InputError(f"solver setting {key}={getattr(self, key)!r}: {what}")

        for key in ("steps", "samples", "projection_iterations"):
            value = getattr(self, key)
            need(
                isinstance(value, int | np.integer) and not isinstance(value, bool),
                key,
                "must be an integer",
            )
        need(self.steps > 0, "steps", "must be > 0")
        need(self.samples > 1, "samples", "must be > 1")
        need(self.projection_iterations > 0, "projection_iterations", "must be > 0")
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


@dataclass
class MBDResult:
    """Outcome of :func:`solve_mbd`.

    Attributes:
        theta: Returned coefficients, shape (n_joints, n_coeffs), monomial... in the problem's basis.
        theta0: Initial coefficients, same shape.
        duration: ``t_f`` of ``theta`` (float64 re-verification), seconds.
        max_error: ``E(theta)``, metres.
        feasible: Re-verified: tolerance and position limits hold at every path point.
        initial_duration: ``t_f(theta0)``, seconds.
        initial_max_error: ``E(theta0)``, metres.
        source: Which candidate was returned: ``"iterate"``, ``"elite"`` or ``"initial"``.
        runtime_s: Wall time of the solve, seconds.
        n_evaluations: Trajectories evaluated (samples and iterates).
        n_invalid: Samples excluded for non-finite values.
        verification: The float64 verification of ``theta``.
        history: Per step: ``duration`` and ``max_error`` of the iterate, ``penalty_weight``,
            ``best_duration`` (best feasible so far), ``n_feasible`` (samples meeting all
            constraints).
        settings: The settings used.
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
    settings: MBDSettings
    extras: dict[str, object] = field(default_factory=dict)

    @property
    def improvement(self) -> float:
        """Relative reduction of ``t_f`` from theta0 (0.25 means 25 % faster)."""
        return 1.0 - self.duration / self.initial_duration if self.initial_duration > 0 else 0.0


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


def solve_mbd(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: MBDSettings | None = None,
    rng: np.random.Generator | int | None = 0,
    callback: Callable[[int, dict[str, float]], None] | None = None,
) -> MBDResult:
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
    settings = settings or MBDSettings()
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    theta0 = np.array(problem._check_theta(theta0), dtype=float)
    if theta0.ndim != 2:
        raise InputError(f"theta0 must have shape {problem.theta_shape}, got {theta0.shape}")
    start = time.perf_counter()
    shape = problem.theta_shape
    change, sigma = sampling_map(problem, theta0, settings)
    change_inv = np.linalg.inv(change)
    safe_sigma = np.where(sigma > 0, sigma, 1.0)
    tol = problem.tolerance

    def to_theta(y: np.ndarray) -> np.ndarray:
        return theta0 + (sigma * y) @ change.T

    def to_y(theta: np.ndarray) -> np.ndarray:
        return np.where(sigma > 0, ((theta - theta0) @ change_inv.T) / safe_sigma, 0.0)

    initial = problem.evaluate(theta0)
    v0 = float(initial.speed_bound)
    v_scale = v0 if v0 > 0 else 1.0

    def feasible_mask(ev) -> np.ndarray:  # type: ignore[no-untyped-def]
        return (
            np.isfinite(ev.speed_bound)
            & (ev.max_error <= tol)
            & (ev.position_violation <= POSITION_LIMIT_SLACK)
        )

    best_theta, best_v = None, np.inf
    if settings.elitism and bool(feasible_mask(initial)):
        best_theta, best_v = theta0.copy(), v0

    alphas, abar = _schedule(settings)
    y = np.zeros(shape) if settings.init == "zeros" else rng.standard_normal(shape)
    lam = float(settings.penalty_weight)
    n_eval, n_invalid = 1, 0
    hist: dict[str, list[float]] = {
        k: [] for k in ("duration", "max_error", "penalty_weight", "best_duration", "n_feasible")
    }
    for step, t in enumerate(range(settings.steps, 0, -1)):
        if settings.noise == "paper":
            std = np.sqrt(1.0 / abar[t - 1] - 1.0)
        else:
            std = np.sqrt(1.0 - abar[t])
        center = y / np.sqrt(abar[t - 1])
        ys = center + std * rng.standard_normal((settings.samples, *shape))
        if settings.clip:
            np.clip(ys, -1.0, 1.0, out=ys)
        thetas = to_theta(ys)
        if settings.projection:
            thetas = problem.project(thetas, iterations=settings.projection_iterations)
            ys = to_y(thetas)
        ev = problem.evaluate(thetas)
        n_eval += settings.samples
        finite = np.isfinite(ev.speed_bound) & np.isfinite(ev.max_error)
        n_invalid += int((~finite).sum())
        valid = finite & (ev.position_violation <= POSITION_LIMIT_SLACK)

        feas = feasible_mask(ev) & valid
        if settings.elitism and feas.any():
            k = int(np.argmin(np.where(feas, ev.speed_bound, np.inf)))
            if ev.speed_bound[k] < best_v:
                best_theta, best_v = thetas[k].copy(), float(ev.speed_bound[k])

        if valid.any():
            cost = np.full(settings.samples, np.inf)
            cost[valid] = ev.speed_bound[valid] / v_scale + lam * (ev.max_error[valid] / tol - 1.0)
            c = -cost[valid]
            spread_c = c.std()
            if spread_c > COST_STD_FLOOR:
                z = (c - c.mean()) / (spread_c * settings.temperature)
                w = np.exp(z - z.max())
            else:
                w = np.ones_like(c)
            w /= w.sum()
            y_bar = np.tensordot(w, ys[valid], axes=1)
        else:
            y_bar = center  # nothing usable: keep the (rescaled) state
        score = (-y + np.sqrt(abar[t]) * y_bar) / (1.0 - abar[t])
        y = (y + (1.0 - abar[t]) * score) / np.sqrt(alphas[t])

        it = problem.evaluate(to_theta(y))
        n_eval += 1
        e_it = float(it.max_error)
        if settings.dual_update == "ascent":
            lam = max(0.0, lam + settings.dual_step * (e_it / tol - 1.0))
        else:
            lam = max(0.0, lam - settings.dual_step * (e_it - tol))
        if settings.elitism and bool(feasible_mask(it)) and float(it.speed_bound) < best_v:
            best_theta, best_v = to_theta(y), float(it.speed_bound)
        entry = {
            "duration": float(np.sqrt(it.speed_bound)),
            "max_error": e_it,
            "penalty_weight": lam,
            "best_duration": float(np.sqrt(best_v)),
            "n_feasible": float(feas.sum()),
        }
        for key, value in entry.items():
            hist[key].append(value)
        if callback is not None:
            callback(step, entry)

    final = to_theta(y)
    final_ver = problem.verify(final)
    theta, source, ver = final, "iterate", final_ver
    if best_theta is not None:
        best_ver = problem.verify(best_theta)
        better = best_ver.feasible and (
            not final_ver.feasible or best_ver.duration < final_ver.duration
        )
        if better:
            theta, ver = best_theta, best_ver
            source = "initial" if np.array_equal(best_theta, theta0) else "elite"
    runtime = time.perf_counter() - start
    logger.info(
        "MBD: t_f %.4f -> %.4f s, E %.3g m, %s, %.2f s",
        np.sqrt(v0),
        ver.duration,
        ver.max_error,
        source,
        runtime,
    )
    return MBDResult(
        theta=theta,
        theta0=theta0,
        duration=ver.duration,
        max_error=ver.max_error,
        feasible=ver.feasible,
        initial_duration=float(np.sqrt(v0)),
        initial_max_error=float(initial.max_error),
        source=source,
        runtime_s=runtime,
        n_evaluations=n_eval,
        n_invalid=n_invalid,
        verification=ver,
        history={k: np.asarray(v) for k, v in hist.items()},
        settings=settings,
    )
