"""The bi-level primal-dual method of Fried & Paternain (arXiv 2506.03982), the predecessor of MBD.

Upper level: projected (sub)gradient steps on the Lagrangian
``L(theta, mu) = V(theta) / V0 + mu (S(theta) / budget - 1)`` with ``S = sum_i ||e_i||^2`` the
squared 2-norm of the position errors (its smooth surrogate of the L-infinity tolerance), the
subgradient of the active max term of ``V`` and the relative Jacobian for ``S``; dual ascent on
``mu``. The steps are taken on Bernstein control points (well scaled; clipping them to the position
limits is a projection that keeps the whole trajectory within the limits, by the convex hull) and
normalised to a step length per iteration that decays as ``1 / sqrt(1 + k / decay)``. The final
iterate is returned, re-verified like every other method, with its true L-infinity error.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from ..basis import BernsteinBasis
from ..exceptions import InputError
from ..problem import MinTimeProblem
from ..solvers.solution import Solution


@dataclass(frozen=True)
class BilevelSettings:
    """Settings of :func:`solve_bilevel`.

    Attributes:
        iterations: Primal-dual iterations.
        step: Initial step length: the largest change of a control point per iteration, rad.
        decay: Iterations over which the step length halves (about), ``step / sqrt(1 + k / decay)``.
        dual_step: Step of the dual ascent on ``S / budget - 1``.
        rms_fraction: The error budget ``S <= N (rms_fraction * tolerance)^2``: the 2-norm surrogate
            allows an RMS error of this fraction of the L-infinity tolerance.
        keep_best: Return the best iterate that meets the L-infinity tolerance (checked at every
            iteration from the same errors, at no extra cost) instead of the last iterate.
        patience: Stop after this many iterations without a better such iterate (None: run all
            iterations). With ``keep_best`` this is a local refinement that stops as soon as it
            stops improving.
    """

    iterations: int = 5000
    step: float = 2e-3
    decay: float = 300.0
    dual_step: float = 0.5
    rms_fraction: float = 0.5
    keep_best: bool = False
    patience: int | None = None

    def __post_init__(self) -> None:
        if self.iterations <= 0 or self.step <= 0 or self.decay <= 0 or self.dual_step < 0:
            raise InputError(f"invalid bilevel settings {self}")
        if not 0 < self.rms_fraction <= 1:
            raise InputError(f"rms_fraction must be in (0, 1], got {self.rms_fraction}")

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


class BilevelObjective:
    """``V``, ``S`` and their (sub)gradients with respect to Bernstein control points."""

    def __init__(self, problem: MinTimeProblem) -> None:
        self.problem = problem
        basis = BernsteinBasis(problem.basis.degree)
        s = problem.path.s
        self.b0, self.b1, self.b2, self.b3 = (basis.evaluate(s, k) for k in range(4))  # (N, d)
        ends = np.array([0.0, 1.0])
        self.e1, self.e2 = basis.evaluate(ends, 1), basis.evaluate(ends, 2)  # (2, d)
        self.to_monomial = basis.change_to(problem.basis)  # theta = control @ C.T

    def theta(self, control: np.ndarray) -> np.ndarray:
        return control @ self.to_monomial.T

    def speed_bound(self, control: np.ndarray) -> tuple[float, np.ndarray]:
        """``V`` and a subgradient (the active max term's gradient), shape (n, d)."""
        p = self.problem
        d1, d2 = control @ self.b1.T, control @ self.b2.T  # (n, N)
        vlim = np.where(d1 >= 0, p.velocity_upper[:, None], p.velocity_lower[:, None])
        alim = np.where(d2 >= 0, p.acceleration_upper[:, None], p.acceleration_lower[:, None])
        # Each term: (values (n, K), gradient of one value with respect to its joint's row).
        terms = [
            ((d1 / vlim) ** 2, lambda j, i: 2.0 * d1[j, i] / vlim[j, i] ** 2 * self.b1[i]),
            (d2 / alim, lambda j, i: self.b2[i] / alim[j, i]),
        ]
        if p.jerk_limited:
            d3 = control @ self.b3.T
            r3 = np.abs(d3) / p.jerk_limits[:, None]
            terms.append(
                (
                    np.cbrt(r3) ** 2,  # (|d3| / j)^(2/3)
                    lambda j, i: (
                        (2.0 / 3.0)
                        * np.cbrt(r3[j, i]) ** -1
                        * np.sign(d3[j, i])
                        / p.jerk_limits[j]
                        * self.b3[i]
                    ),
                )
            )
        if p.reachable_from_rest:
            e1, e2 = control @ self.e1.T, control @ self.e2.T  # (n, 2)
            rv, ra = p.rest_velocity[:, None], p.rest_acceleration[:, None]
            terms += [
                ((e1 / rv) ** 2, lambda j, i: 2.0 * e1[j, i] / rv[j, 0] ** 2 * self.e1[i]),
                (
                    np.abs(e2) / ra,
                    lambda j, i: np.sign(e2[j, i]) / ra[j, 0] * self.e2[i],
                ),
            ]
        best = max(range(len(terms)), key=lambda k: float(terms[k][0].max()))
        values, gradient = terms[best]
        j, i = np.unravel_index(np.argmax(values), values.shape)
        grad = np.zeros_like(control)
        grad[j] = gradient(j, i)
        return float(values[j, i]), grad

    def squared_error(self, control: np.ndarray) -> tuple[float, np.ndarray, float]:
        """``S = sum_i ||e_i||^2`` (m^2), its gradient (n, d) and ``E = max_i ||e_i||`` (m)."""
        p = self.problem
        q = control @ self.b0.T  # (n, N)
        rel, jac = p.chain.relative_position_jacobian_cm(np.ascontiguousarray(q))
        m = p.task_dim
        err = p.desired.T - rel[:m]  # (m, N)
        grad_q = -2.0 * np.einsum("ai,aji->ji", err, jac[:m])  # dS/dq_j(s_i), (n, N)
        norms2 = (err**2).sum(axis=0)
        return float(norms2.sum()), grad_q @ self.b0, float(np.sqrt(norms2.max()))


def solve_bilevel(
    problem: MinTimeProblem, theta0: np.ndarray, settings: BilevelSettings | None = None
) -> Solution:
    """Run the bi-level primal-dual method from ``theta0`` (shape (n_joints, n_coeffs)).

    Returns an :class:`~redundant_mbd.solvers.solution.Solution` (``settings`` holds the bilevel settings) so
    that reports treat every method alike. Deterministic: no random numbers.
    """
    settings = settings or BilevelSettings()
    start = time.perf_counter()
    objective = BilevelObjective(problem)
    theta0 = np.asarray(problem._check_theta(theta0), dtype=float)
    control = theta0 @ np.linalg.inv(objective.to_monomial).T
    lower, upper = problem.lower[:, None], problem.upper[:, None]
    v0, _ = objective.speed_bound(control)
    v_scale = v0 if v0 > 0 else 1.0
    budget = problem.n_points * (settings.rms_fraction * problem.tolerance) ** 2
    mu = 1.0
    best_control, best_v, since_best = None, np.inf, 0
    hist: dict[str, list[float]] = {k: [] for k in ("duration", "squared_error", "dual")}
    for k in range(settings.iterations):
        v, grad_v = objective.speed_bound(control)
        sq, grad_s, e_inf = objective.squared_error(control)
        since_best += 1
        if e_inf <= problem.tolerance and v < best_v:
            best_control, best_v, since_best = control.copy(), v, 0
        if settings.patience is not None and since_best > settings.patience:
            break
        grad = grad_v / v_scale + mu * grad_s / budget
        size = np.abs(grad).max()
        if size > 0:
            step = settings.step / np.sqrt(1.0 + k / settings.decay)
            control = np.clip(control - step * grad / size, lower, upper)
        mu = max(0.0, mu + settings.dual_step * (sq / budget - 1.0))
        hist["duration"].append(float(np.sqrt(v)))
        hist["squared_error"].append(sq)
        hist["dual"].append(mu)
    theta, source = objective.theta(control), "iterate"
    if settings.keep_best and best_control is not None:
        best_theta = objective.theta(best_control)
        if problem.verify(best_theta).feasible:
            theta, source = best_theta, "best"
    return Solution.verified(
        problem,
        theta,
        theta0,
        source,
        time.perf_counter() - start,
        len(hist["duration"]),
        {key: np.asarray(val) for key, val in hist.items()},
        settings,
    )
