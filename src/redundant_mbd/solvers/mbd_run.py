"""One batched MBD solve (:class:`MBDRun`): the diffusion states of every start, their adaptive
weights and best samples, and a reverse step in named parts (draw, score, move, record); the
pieces it shares with CMA-ES (the penalty cost, the sampling map) and with collision checking
(:class:`Clearances`)."""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable, Sequence

import numpy as np

from ..basis import BernsteinBasis, MonomialBasis, matmul_rows
from ..constants import COST_STD_FLOOR, POSITION_LIMIT_SLACK
from ..exceptions import InputError
from ..problem import MinTimeProblem
from ..verification import Evaluation
from .mbd_settings import (
    CONTACT_BAND,
    CONTACT_INTERVAL,
    CONTACT_MARGIN,
    CONTACT_STRIDE,
    FLOAT32_ANGLE_MARGIN,
    FLOAT32_MARGIN,
    MBDSettings,
    RngLike,
)
from .solution import Solution

logger = logging.getLogger(__name__)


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


class Clearances:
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


def generators(rng: RngLike | Sequence[RngLike], n: int) -> list[np.random.Generator]:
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


class MBDRun:
    """The state of one batched MBD solve: per start its diffusion state ``y``, the adaptive
    weights of the error (``lam``), the angle (``mu``) and the clearance (``nu``), the best
    feasible sample seen (elitism) and the history. :meth:`launch` draws a group of starts'
    samples of a step and starts scoring them, :meth:`finish` takes the step from their scores;
    :func:`~.mbd.solve_mbd_batch` pipelines the groups (:data:`PIPELINE_GROUPS`)."""

    def __init__(
        self,
        problem: MinTimeProblem,
        theta0: np.ndarray,
        settings: MBDSettings,
        rngs: list[np.random.Generator],
    ) -> None:
        self.problem, self.theta0, self.settings, self.rngs = problem, theta0, settings, rngs
        n_starts = theta0.shape[0]
        self.shape = problem.theta_shape
        maps = [sampling_map(problem, t0, settings) for t0 in theta0]
        self.change = maps[0][0]
        self.change_inv = np.linalg.inv(self.change)
        self.sigma = np.stack([m[1] for m in maps])  # (K, n, d)
        self.safe_sigma = np.where(self.sigma > 0, self.sigma, 1.0)
        float32 = settings.precision == "float32"
        self.margin = FLOAT32_MARGIN if float32 else 0.0
        # An orientation task (tool axis vs path normals) has its own tolerance and weight.
        self.angle_margin = FLOAT32_ANGLE_MARGIN if float32 else 0.0
        # theta0 with the float64 NumPy reference (one trajectory each)
        initial_ev = [problem.evaluate(t0) for t0 in theta0]
        self.initial = Evaluation(
            *(
                np.array([getattr(e, f) for e in initial_ev])
                for f in ("speed_bound", "max_error", "position_violation", "max_angle_error")
            )
        )
        self.v0 = self.initial.speed_bound
        self.v_scale = np.where(self.v0 > 0, self.v0, 1.0)
        self.best_theta = theta0.copy()
        initial_ok = problem.feasible(self.initial)
        # With collision checking the samples are scored on linearised pair distances.
        self.clear: list[Clearances] | None = None
        if problem.collision is not None:
            self.clear = [Clearances(problem) for _ in range(n_starts)]
            for k in range(n_starts):
                self.clear[k].update(theta0[k])
                initial_ok[k] &= bool(self.clear[k].feasible(self.clear[k].minimum(theta0[k])))
        self.best_v = np.where(settings.elitism & initial_ok, self.v0, np.inf)
        self.alphas, self.abar = _schedule(settings)
        if settings.init == "zeros":
            self.y = np.zeros((n_starts, *self.shape))
        else:
            self.y = np.stack([r.standard_normal(self.shape) for r in rngs])
        self.lam = np.full(n_starts, float(settings.penalty_weight))
        self.mu = np.full(n_starts, float(settings.penalty_weight))  # the angle's weight
        self.nu = np.full(n_starts, float(settings.penalty_weight))  # the clearance's weight
        self.n_invalid = np.zeros(n_starts, dtype=int)
        keys: tuple[str, ...] = (
            "duration",
            "max_error",
            "penalty_weight",
            "best_duration",
            "n_feasible",
        )
        if problem.angle_tolerance is not None:
            keys += ("max_angle_error", "angle_weight")
        if self.clear is not None:
            keys += ("min_clearance", "clearance_weight")
        self.history: list[dict[str, list[float]]] = [{k: [] for k in keys} for _ in theta0]
        #: Each start's last history entry.
        self.entries: list[dict[str, float]] = [{} for _ in theta0]
        # Starts are split into groups whose steps are pipelined: while the kernels score the
        # other groups' samples (on every core, without the GIL), this thread does the
        # bookkeeping of one. Each start's arithmetic and random stream are those of a solve on
        # its own.
        self.groups = _groups(n_starts, problem.can_overlap(settings.precision))

    def to_theta(self, y: np.ndarray, g: slice | None = None) -> np.ndarray:
        """Coefficients of diffusion states ``y`` (K, ..., n, d) of the starts ``g``."""
        g = slice(0, len(self.theta0)) if g is None else g
        extra = (slice(None),) + (None,) * (y.ndim - 3)
        return self.theta0[g][extra] + matmul_rows(self.sigma[g][extra] * y, self.change.T)

    def to_y(self, theta: np.ndarray, g: slice) -> np.ndarray:
        """Diffusion states of coefficients ``theta`` (K, S, n, d) of the starts ``g``."""
        dev = (
            matmul_rows(theta - self.theta0[g, None], self.change_inv.T) / self.safe_sigma[g, None]
        )
        return np.where(self.sigma[g, None] > 0, dev, 0.0)

    def launch(self, g: slice, t: int) -> tuple[np.ndarray, np.ndarray, Callable[[], tuple]]:
        """Draw group ``g``'s samples of step ``t`` and start scoring them: ``(the states'
        centre, the samples, a function that waits for their scores)``."""
        st, abar = self.settings, self.abar
        if st.noise == "paper":
            std = np.sqrt(1.0 / abar[t - 1] - 1.0)
        else:
            std = np.sqrt(1.0 - abar[t])
        center = self.y[g] / np.sqrt(abar[t - 1])
        ys = np.empty((g.stop - g.start, st.samples, *self.shape))
        for j, k in enumerate(_range(g)):
            self.rngs[k].standard_normal(out=ys[j])
        ys *= std
        ys += center[:, None]
        if st.clip:
            np.clip(ys, -1.0, 1.0, out=ys)
        flat = self.to_theta(ys, g).reshape(-1, *self.shape)
        iterations = st.projection_iterations if st.projection else 0
        pending = self.problem.project_evaluate_async(
            flat,
            iterations,
            precision=st.precision,
            stride=st.projection_stride,
            overlap=len(self.groups) > 1,
        )
        return center, ys, pending

    def finish(self, g: slice, t: int, center: np.ndarray, ys: np.ndarray, pending) -> None:
        """Collect group ``g``'s scores of step ``t`` and take its step."""
        flat, ev = pending()
        n_group, n_samples = g.stop - g.start, self.settings.samples
        thetas = flat.reshape(n_group, n_samples, *self.shape)
        if self.settings.projection:
            ys = self.to_y(thetas, g)
        y_bar, feas = self._weighted_mean(g, center, ys, thetas, ev)
        abar = self.abar
        score = (-self.y[g] + np.sqrt(abar[t]) * y_bar) / (1.0 - abar[t])
        self.y[g] = (self.y[g] + (1.0 - abar[t]) * score) / np.sqrt(self.alphas[t])
        iterate = self.to_theta(self.y[g], g)
        it, d_it = self._adapt(g, t, iterate)
        self._record(g, it, d_it, feas)

    def _weighted_mean(
        self, g: slice, center: np.ndarray, ys: np.ndarray, thetas: np.ndarray, ev: Evaluation
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(the softmax-weighted mean of each start's valid samples, which samples are
        feasible)``; the best feasible sample of each start kept (elitism). A start with
        nothing usable keeps its (rescaled) state."""
        st, problem = self.settings, self.problem
        n_group, n_samples = g.stop - g.start, st.samples
        v_s = ev.speed_bound.reshape(n_group, n_samples)
        e_s = ev.max_error.reshape(n_group, n_samples)
        p_s = ev.position_violation.reshape(n_group, n_samples)
        a_s = np.broadcast_to(ev.max_angle_error, (n_group * n_samples,)).reshape(
            n_group, n_samples
        )
        finite = np.isfinite(v_s) & np.isfinite(e_s) & np.isfinite(a_s)
        self.n_invalid[g] += (~finite).sum(axis=1)
        valid = finite & (p_s <= POSITION_LIMIT_SLACK)
        feas = problem.feasible(ev, self.margin, self.angle_margin).reshape(n_group, n_samples)
        excess = None
        if self.clear is not None:  # the samples' linearised clearances: a cost and feasibility
            clear = self.clear
            dist = np.stack([clear[k].minimum(thetas[j]) for j, k in enumerate(_range(g))])
            excess = clear[g.start].excess(dist)
            feas &= clear[g.start].feasible(dist)
        y_bar = center.copy()
        for j, k in enumerate(_range(g)):
            if st.elitism and feas[j].any():
                i = int(np.argmin(np.where(feas[j], v_s[j], np.inf)))
                if v_s[j, i] < self.best_v[k]:
                    self.best_theta[k], self.best_v[k] = thetas[j, i], v_s[j, i]
            if valid[j].any():
                ok = valid[j]
                cost = penalty_cost(
                    problem,
                    v_s[j, ok],
                    e_s[j, ok],
                    a_s[j, ok],
                    self.v_scale[k],
                    self.lam[k],
                    self.mu[k],
                    None if excess is None else excess[j, ok],
                    self.nu[k],
                )
                c = -cost
                spread_c = c.std()
                if spread_c > COST_STD_FLOOR:
                    z = (c - c.mean()) / (spread_c * st.temperature)
                    w = np.exp(z - z.max())
                else:
                    w = np.ones_like(c)
                y_bar[j] = np.tensordot(w / w.sum(), ys[j, valid[j]], axes=1)
        return y_bar, feas

    def _adapt(self, g: slice, t: int, iterate: np.ndarray) -> tuple[Evaluation, np.ndarray | None]:
        """The new iterates of group ``g``: the weights' dual ascent, the best feasible one
        kept, the contacts linearised again every :data:`CONTACT_INTERVAL` steps. ``(their
        evaluation, their linearised clearances or None)``."""
        st, problem = self.settings, self.problem
        it = problem.evaluate(iterate, st.precision)
        e_it = it.max_error
        if st.dual_update == "ascent":
            self.lam[g] = np.maximum(
                0.0, self.lam[g] + st.dual_step * (e_it / problem.tolerance - 1.0)
            )
        else:
            self.lam[g] = np.maximum(0.0, self.lam[g] - st.dual_step * (e_it - problem.tolerance))
        angle_tol = problem.angle_tolerance
        if angle_tol is not None:  # dual ascent on the angle constraint (both update rules)
            a_it = np.asarray(it.max_angle_error)
            self.mu[g] = np.maximum(0.0, self.mu[g] + st.dual_step * (a_it / angle_tol - 1.0))
        better = (
            st.elitism
            & problem.feasible(it, self.margin, self.angle_margin)
            & (it.speed_bound < self.best_v[g])
        )
        d_it = None
        if self.clear is not None:
            clear = self.clear
            d_it = np.array([clear[k].minimum(iterate[j]) for j, k in enumerate(_range(g))])
            # dual ascent; the decrease bounded like the angle's (whose excess is >= -1)
            x_it = np.maximum(clear[g.start].excess(d_it), -1.0)
            self.nu[g] = np.maximum(0.0, self.nu[g] + st.dual_step * x_it)
            better &= clear[g.start].feasible(d_it)
        self.best_theta[g][better] = iterate[better]
        self.best_v[g] = np.where(better, it.speed_bound, self.best_v[g])
        if self.clear is not None and (st.steps - t + 1) % CONTACT_INTERVAL == 0 and t > 1:
            for j, k in enumerate(_range(g)):  # the next samples are scored around the iterate
                self.clear[k].update(iterate[j])
        return it, d_it

    def _record(self, g: slice, it: Evaluation, d_it: np.ndarray | None, feas: np.ndarray) -> None:
        """Group ``g``'s history entries of this step."""
        for j, k in enumerate(_range(g)):
            entry = {
                "duration": float(np.sqrt(it.speed_bound[j])),
                "max_error": float(it.max_error[j]),
                "penalty_weight": float(self.lam[k]),
                "best_duration": float(np.sqrt(self.best_v[k])),
                "n_feasible": float(feas[j].sum()),
            }
            if self.problem.angle_tolerance is not None:
                entry["max_angle_error"] = float(np.asarray(it.max_angle_error)[j])
                entry["angle_weight"] = float(self.mu[k])
            if self.clear is not None and d_it is not None:
                entry["min_clearance"] = float(d_it[j])
                entry["clearance_weight"] = float(self.nu[k])
            for key, value in entry.items():
                self.history[k][key].append(value)
            self.entries[k] = entry

    def run(self, callback: Callable[[int, list[dict[str, float]]], None] | None) -> None:
        """Every reverse step, the groups pipelined; ``callback(step, entries)`` after each."""
        st, groups = self.settings, self.groups
        pending = [self.launch(g, st.steps) for g in groups]
        for step, t in enumerate(range(st.steps, 0, -1)):
            for gi, g in enumerate(groups):
                self.finish(g, t, *pending[gi])
                if t > 1:
                    pending[gi] = self.launch(g, t - 1)
            if callback is not None:
                callback(step, list(self.entries))

    def results(self, runtime: float) -> list[Solution]:
        """Each start's answer: the best re-verified of its final iterate, its best feasible
        sample and theta0 (the last two with elitism)."""
        st, problem, theta0 = self.settings, self.problem, self.theta0
        final = self.to_theta(self.y)
        results = []
        for k in range(len(theta0)):
            candidates = [("iterate", final[k])]
            if st.elitism:
                candidates += [("elite", self.best_theta[k]), ("initial", theta0[k])]
            source, theta, ver = problem.best_verified(candidates)
            if np.array_equal(theta, theta0[k]):
                source = "initial"
            logger.info(
                "MBD: t_f %.4f -> %.4f s, E %.3g m, %s",
                np.sqrt(self.v0[k]),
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
                    initial_duration=float(np.sqrt(self.v0[k])),
                    initial_max_error=float(self.initial.max_error[k]),
                    source=source,
                    runtime_s=runtime,
                    n_evaluations=1 + st.steps * (st.samples + 1),
                    n_invalid=int(self.n_invalid[k]),
                    verification=ver,
                    history={key: np.asarray(v) for key, v in self.history[k].items()},
                    settings=st,
                )
            )
        return results
