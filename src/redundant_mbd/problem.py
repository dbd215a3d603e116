"""The upper-level problem: minimise ``V(theta)`` s.t. ``E(theta) <= tolerance`` and position limits.

For joint coefficients ``theta`` (shape ``(n_joints, n_coeffs)``, or a batch ``(n_samples,
n_joints, n_coeffs)``), joint ``j`` follows ``q_j(s) = p(s) theta_j`` and, at constant path speed
``s_dot``, ``dq/dt = p'(s) theta_j s_dot`` and ``d2q/dt2 = p''(s) theta_j s_dot**2``. The lower level
has the closed form (Fried & Paternain, Theorem 1)::

    V(theta) = max_{i, j} max{ (p'_i theta_j / qd_lim_j)**2, |p''_i theta_j| / qdd_lim_j }

(the limit on the side of the sign of the derivative), so the fastest constant path speed is
``1 / sqrt(V)`` and the traversal time ``t_f = sqrt(V)``. Two options add terms of the same kind,
so that the lower level stays closed-form (each derivative scales as a power of the path speed):
``jerk_limited`` adds ``(|p'''_i theta_j| / jerk_lim_j)**(2/3)`` at every point, and
``reachable_from_rest`` adds the ends' velocity and acceleration under reduced limits (see
:class:`MinTimeProblem`); ``objective = "cycle"`` adds the run-up and run-out to what is
minimised (:mod:`.plan_ends`). ``E(theta)`` is the largest Euclidean distance over the path
points between the desired relative position and ``k(q(s_i))``, evaluated batched.
"""

from __future__ import annotations

import copy
import os
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from . import plan_ends
from .basis import Basis, BernsteinBasis, MonomialBasis
from .collision import CollisionModel
from .constants import (
    DEFAULT_TOLERANCE,
    DENSE_CHECK_FACTOR,
    FIT_CONDITION_WARNING,
    PROJECTION_DAMPING,
)
from .cycle import EndTimes
from .dual_arm import DualArm
from .exceptions import InputError
from .path import CartesianPath
from .projection import project_numpy
from .spline import not_a_knot_spline
from .verification import (
    Evaluation,
    Verification,
    best_verified,
    dense_grid,
    meets_tolerances,
    verify,
)

#: Environment variable that sets the evaluator of problems made with ``backend="auto"``
#: (``numpy``: the float64 reference everywhere, no compiled kernels).
BACKEND_VARIABLE = "REDUNDANT_MBD_BACKEND"


class MinTimeProblem:
    """Minimum-time constant-speed path following for a dual arm.

    Args:
        dual_arm: The two arms (configuration ``q = [q_workpiece, q_tool]``).
        path: Desired relative path in the workpiece TCP frame (2D: x, y are constrained; 3D: x,
            y, z).
        tolerance: Cartesian tolerance ``epsilon``, metres, > 0.
        basis: Trajectory basis (default: monomial of degree 9, the paper's).
        backend: Evaluator of ``E`` and of the projection in batches: ``"numba"`` (compiled
            kernels, :mod:`redundant_mbd.fast`), ``"numpy"`` (the reference) or ``"auto"``
            (numba when installed, unless the environment variable ``REDUNDANT_MBD_BACKEND``
            says ``numpy``). :meth:`verify` always uses the NumPy reference.
        precision: Arithmetic of the compiled kernels, ``"float64"`` or ``"float32"`` (about twice
            as fast; E within about a micrometre of float64). Results are always re-verified in
            float64.
        tool_axis: The tool TCP frame's axis that must follow the path's directions (``"x"``,
            ``"y"``, ``"z"``, ``"-z"``, ... or a 3-vector); used when the path has normals.
        angle_tolerance: Largest angle (rad) between that axis and the path's direction at every
            point; required exactly when the path has normals.
        collision: Collision checking (:class:`~redundant_mbd.collision.CollisionModel`): every
            checked pair of bodies keeps its clearance along the whole trajectory; None: none.
        reachable_from_rest: The states at ``s = 0`` and ``s = 1`` must be reachable from rest
            and stoppable to rest under the jerk limits without passing a velocity limit:
            ``|qd| + qdd**2 / (2 jerk_lim) <= qd_lim`` per joint. Planned with the conservative
            pair ``|qd| <= alpha qd_lim``, ``|qdd| <= min(qdd_lim, sqrt(2 jerk_lim (1 - alpha)
            qd_lim))`` folded into ``V`` (so ``t_f`` is the smallest time at which it holds);
            :meth:`verify` checks the exact condition.
        jerk_limited: ``V`` also keeps the jerk limits ``|p''' theta_j| s_dot**3 <= jerk_lim_j``
            at the path points.
        rest_velocity_fraction: ``alpha`` above, in (0, 1) (default
            :data:`~redundant_mbd.constants.DEFAULT_REST_VELOCITY_FRACTION`, with ``"cycle"``
            :data:`~redundant_mbd.constants.CYCLE_REST_VELOCITY_FRACTION`). A lower share
            lengthens ``t_f`` and shortens the run-up and run-out of a program (docs/program.md).
        objective: What the solvers minimise: ``"t_f"`` (the paper's problem) or ``"cycle"``,
            the program's cycle ``t_f + run-up + run-out`` (:meth:`cycle_time`): each end's
            slowest joint's time-optimal motion from or to rest at its home under the velocity,
            acceleration and jerk limits (:mod:`redundant_mbd.cycle`). A cycle plan runs at its
            own speed, so ``"cycle"`` turns ``jerk_limited`` and ``reachable_from_rest`` on
            (None: the objective decides; False with ``"cycle"`` is an error). Optimised by the
            methods whose ``optimises_cycle`` is set (``scp``, ``mbd-scp``).
        tcp_speed: A recipe's tool speed along the path, m/s, or None: every answer runs in
            :func:`.plan_ends.fixed_duration` (feasible if its limits allow it; ``"cycle"``
            minimises the run-up and run-out there).

    Attributes:
        home: Each joint's rest position at both ends of a program, shape (n_joints,), NaN for
            the joints of an arm without a ``home`` (they rest at the plan's own configuration).
    """

    def __init__(
        self,
        dual_arm: DualArm,
        path: CartesianPath,
        tolerance: float = DEFAULT_TOLERANCE,
        basis: Basis | None = None,
        backend: str = "auto",
        precision: str = "float64",
        tool_axis: str | Sequence[float] = "z",
        angle_tolerance: float | None = None,
        collision: CollisionModel | None = None,
        reachable_from_rest: bool | None = None,
        jerk_limited: bool | None = None,
        rest_velocity_fraction: float | None = None,
        objective: str = "t_f",
        tcp_speed: float | None = None,
    ) -> None:
        if not np.isfinite(tolerance) or tolerance <= 0.0:
            raise InputError(f"tolerance must be a finite number > 0 (metres), got {tolerance!r}")
        self.dual_arm = dual_arm
        self.path = path
        self.tolerance = float(tolerance)
        self.basis = basis if basis is not None else MonomialBasis(9)
        s = path.s
        #: Basis rows at the path points, shape (N, n_coeffs), for orders 0, 1, 2.
        self.p0 = self.basis.evaluate(s, 0)
        self.p1 = self.basis.evaluate(s, 1)
        self.p2 = self.basis.evaluate(s, 2)
        self.chain = dual_arm.chain
        self.lower = dual_arm.lower
        self.upper = dual_arm.upper
        self.velocity_upper = dual_arm.velocity_limits
        self.velocity_lower = -dual_arm.velocity_limits
        self.acceleration_upper = dual_arm.acceleration_limits
        self.acceleration_lower = -dual_arm.acceleration_limits
        #: Jerk limits, shape (n_joints,), rad/s^3 or m/s^3 (V keeps them with ``jerk_limited``).
        self.jerk_limits = dual_arm.jerk_limits
        #: Third-derivative rows at the path points, shape (N, n_coeffs).
        self.p3 = self.basis.evaluate(s, 3)
        options = plan_ends.options(
            objective, jerk_limited, reachable_from_rest, rest_velocity_fraction, self
        )
        #: ``"t_f"`` or ``"cycle"``, and the options it implies (see the class's arguments).
        self.objective, self.jerk_limited = options.objective, options.jerk_limited
        self.reachable_from_rest = options.reachable_from_rest
        self.rest_velocity_fraction = options.rest_velocity_fraction
        #: Velocity and acceleration limits at the ends with ``reachable_from_rest``, (n_joints,).
        self.rest_velocity = options.rest_velocity
        self.rest_acceleration = options.rest_acceleration
        #: The recipe's tool speed (m/s) and the plan duration it fixes (s), or None.
        self.tcp_speed, self.fixed_duration = tcp_speed, plan_ends.fixed_duration(path, tcp_speed)
        #: Rows of p' and p'' at s = 0 and s = 1, shape (2, n_coeffs) each.
        self.end_p1 = self.basis.evaluate(np.array([0.0, 1.0]), 1)
        self.end_p2 = self.basis.evaluate(np.array([0.0, 1.0]), 2)
        self.end_p0 = self.basis.evaluate(np.array([0.0, 1.0]), 0)
        self.home = plan_ends.homes(dual_arm)
        self.desired = path.points  # (N, m)
        self.normals = path.normals  # (N, 3) or None
        if (path.normals is None) != (angle_tolerance is None):
            raise InputError(
                "an angle_tolerance goes with a path that has normals (columns nx, ny, nz), and "
                f"only with one (path {path.source}, angle_tolerance {angle_tolerance!r})"
            )
        if angle_tolerance is not None and not (
            np.isfinite(angle_tolerance) and 0 < angle_tolerance < np.pi
        ):
            raise InputError(f"angle_tolerance must be in (0, pi) rad, got {angle_tolerance!r}")
        self.angle_tolerance = None if angle_tolerance is None else float(angle_tolerance)
        self.tool_axis = _axis(tool_axis)
        if backend not in ("auto", "numba", "numpy"):
            raise InputError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
        if backend == "auto":
            backend = os.environ.get(BACKEND_VARIABLE) or "auto"
            if backend not in ("auto", "numba", "numpy"):
                raise InputError(
                    f"{BACKEND_VARIABLE}={backend!r}: must be 'auto', 'numba' or 'numpy'"
                )
        from . import fast

        if backend == "numba" and not fast.AVAILABLE:
            raise InputError("backend 'numba' requested but numba is not installed")
        self.backend = "numba" if backend != "numpy" and fast.AVAILABLE else "numpy"
        self.precision = _check_precision(precision)
        self._kernels: dict[str, object] = {}
        self.collision = collision
        self._clearances: dict[bytes, tuple[float, tuple[str, str] | None, float]] = {}
        self._dense_desired: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def _fast(self, precision: str | None):
        """The compiled kernels in ``precision`` (None: the problem's), or None for NumPy."""
        if self.backend != "numba":
            return None
        precision = self.precision if precision is None else _check_precision(precision)
        if precision not in self._kernels:
            from . import fast

            if not isinstance(self.basis, MonomialBasis):
                raise InputError("the numba backend takes monomial coefficients; use 'numpy'")
            limits = np.stack(
                [
                    self.lower,
                    self.upper,
                    self.velocity_upper,
                    self.velocity_lower,
                    self.acceleration_upper,
                    self.acceleration_lower,
                ]
            )
            to_control = self.basis.change_to(BernsteinBasis(self.basis.degree))
            self._kernels[precision] = fast.FastChain(
                self.chain,
                self.path.s,
                self.basis.degree,
                to_control,
                self.desired,
                limits,
                precision,
                normals=self.normals,
                tool_axis=self.tool_axis,
            )
        return self._kernels[precision]

    @property
    def n_joints(self) -> int:
        return self.dual_arm.n_joints

    @property
    def n_coeffs(self) -> int:
        return self.basis.n_coeffs

    @property
    def n_points(self) -> int:
        return self.path.n_points

    @property
    def task_dim(self) -> int:
        return self.path.dim

    @property
    def theta_shape(self) -> tuple[int, int]:
        """Shape of one coefficient array, ``(n_joints, n_coeffs)``."""
        return (self.n_joints, self.n_coeffs)

    def _check_theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.shape[-2:] != self.theta_shape:
            raise InputError(
                f"theta must have shape (..., {self.n_joints}, {self.n_coeffs}), got {theta.shape}"
            )
        return theta

    # --- joint space ------------------------------------------------------------------------------

    def joint_positions(self, theta: np.ndarray) -> np.ndarray:
        """``q_j(s_i)``, shape (..., n_joints, N)."""
        return self._check_theta(theta) @ self.p0.T

    def speed_bound(self, theta: np.ndarray) -> np.ndarray:
        """``V(theta)`` (s^2): the squared minimum traversal time, shape (...)."""
        theta = self._check_theta(theta)
        d1 = theta @ self.p1.T  # (..., n, N)
        d2 = theta @ self.p2.T
        vu, vl = self.velocity_upper[:, None], self.velocity_lower[:, None]
        au, al = self.acceleration_upper[:, None], self.acceleration_lower[:, None]
        vel = np.maximum(d1 / vu, d1 / vl)  # both limits are > 0 / < 0: this is the ratio >= 0
        acc = np.maximum(d2 / au, d2 / al)
        v = np.maximum((vel**2).max(axis=(-2, -1)), acc.max(axis=(-2, -1)))
        extra = self.extra_speed_bound(theta)
        return v if extra is None else np.maximum(v, extra)

    def extra_speed_bound(self, theta: np.ndarray) -> np.ndarray | None:
        """The terms of ``V`` (s^2) that ``jerk_limited`` and ``reachable_from_rest`` add, shape
        (...), or None without them (the compiled kernels compute the paper's terms only)."""
        if not (self.jerk_limited or self.reachable_from_rest):
            return None
        theta = self._check_theta(theta)
        out = np.zeros(theta.shape[:-2])
        if self.jerk_limited:
            d3 = np.abs(theta @ self.p3.T) / self.jerk_limits[:, None]
            out = np.maximum(out, np.cbrt(d3.max(axis=(-2, -1))) ** 2)
        if self.reachable_from_rest:
            e1 = np.abs(theta @ self.end_p1.T) / self.rest_velocity[:, None]
            e2 = np.abs(theta @ self.end_p2.T) / self.rest_acceleration[:, None]
            out = np.maximum(out, np.maximum((e1**2).max(axis=(-2, -1)), e2.max(axis=(-2, -1))))
        return out

    def rest_reachability(
        self, theta: np.ndarray, duration: float | None = None
    ) -> tuple[float, int, int]:
        """:func:`.plan_ends.rest_reachability`: the largest ratio, its joint and end (0 or 1)."""
        return plan_ends.rest_reachability(self, self._check_theta(theta), duration)

    def end_times(self, theta: np.ndarray, duration: float | None = None) -> EndTimes:
        """Each joint's run-up and run-out to and from rest at :attr:`home`
        (:func:`.plan_ends.end_times`)."""
        return plan_ends.end_times(self, self._check_theta(theta), duration)

    def cycle_time(self, theta: np.ndarray, duration: float | None = None) -> float:
        """``t_f`` plus the slowest joint's run-up and run-out, s: what ``objective = "cycle"``
        minimises (:func:`.plan_ends.cycle_time`)."""
        return plan_ends.cycle_time(self, self._check_theta(theta), duration)

    def duration(self, theta: np.ndarray) -> np.ndarray:
        """``t_f = sqrt(V(theta))``, seconds, shape (...)."""
        return np.sqrt(self.speed_bound(theta))

    def path_speed(self, theta: np.ndarray) -> np.ndarray:
        """Largest constant path speed ``s_dot = 1 / t_f`` (1/s), shape (...); inf if no motion."""
        with np.errstate(divide="ignore"):
            return 1.0 / self.duration(theta)

    def position_violation(self, theta: np.ndarray) -> np.ndarray:
        """Largest excess of ``q_j(s_i)`` over its position limits, shape (...); 0 if none."""
        return self._violation(self.joint_positions(theta))

    def _violation(self, q: np.ndarray) -> np.ndarray:
        lo = (self.lower[:, None] - q).max(axis=(-2, -1))
        hi = (q - self.upper[:, None]).max(axis=(-2, -1))
        return np.maximum(np.maximum(lo, hi), 0.0)

    # --- Cartesian space --------------------------------------------------------------------------

    def relative_positions(self, theta: np.ndarray) -> np.ndarray:
        """``k(q(s_i))`` (first ``task_dim`` coordinates), shape (..., N, task_dim), metres."""
        q = self.joint_positions(theta)
        lead = q.shape[:-2]
        q_cm = np.ascontiguousarray(np.moveaxis(q, -2, 0).reshape(self.n_joints, -1))
        rel = self.chain.relative_position_cm(q_cm)[: self.task_dim]
        return np.moveaxis(rel.reshape(self.task_dim, *lead, self.n_points), 0, -1)

    def tracking_errors(self, theta: np.ndarray) -> np.ndarray:
        """Euclidean error at every path point, shape (..., N), metres."""
        diff = self.relative_positions(theta) - self.desired
        return np.sqrt((diff**2).sum(axis=-1))

    def max_error(self, theta: np.ndarray, precision: str | None = None) -> np.ndarray:
        """``E(theta)``: the L-infinity norm over path points of the position error (m), shape (...).

        A single ``theta`` is always evaluated with the float64 NumPy reference.
        """
        theta = self._check_theta(theta)
        if self._fast(precision) is None or theta.ndim == 2:
            return self.tracking_errors(theta).max(axis=-1)
        return self.evaluate(theta, precision).max_error

    def angle_errors(self, theta: np.ndarray) -> np.ndarray:
        """Angle between the tool axis and the path's direction at every point, shape (..., N),
        radians (zeros without an orientation task)."""
        q = self.joint_positions(theta)
        lead = q.shape[:-2]
        if self.normals is None:
            return np.zeros((*lead, self.n_points))
        q_cm = np.ascontiguousarray(np.moveaxis(q, -2, 0).reshape(self.n_joints, -1))
        axis = self.chain.relative_axis_cm(q_cm, self.tool_axis).reshape(3, *lead, self.n_points)
        cos = np.einsum("i...n,ni->...n", axis, self.normals)
        return np.arccos(np.clip(cos, -1.0, 1.0))

    def max_angle_error(self, theta: np.ndarray) -> np.ndarray:
        """Largest tool-axis angle error over the path points (rad), shape (...)."""
        return self.angle_errors(theta).max(axis=-1)

    # --- all at once ------------------------------------------------------------------------------

    def evaluate(self, theta: np.ndarray, precision: str | None = None) -> Evaluation:
        """``V``, ``E`` and the position-limit violation of one or many ``theta``.

        Batches go to the compiled kernels (in ``precision``, default the problem's) when the
        backend is numba; a single ``theta`` is always evaluated with the float64 NumPy reference.
        """
        theta = self._check_theta(theta)
        kernels = self._fast(precision)
        if kernels is not None and theta.ndim > 2:
            lead = theta.shape[:-2]
            out = kernels.evaluate(theta.reshape(-1, *self.theta_shape))
            v, e, viol, ang = (row.reshape(lead) for row in out)
            extra = self.extra_speed_bound(theta)
            if extra is not None:
                v = np.maximum(v, extra.astype(v.dtype))
            return Evaluation(
                speed_bound=v, max_error=e, position_violation=viol, max_angle_error=ang
            )
        return Evaluation(
            speed_bound=self.speed_bound(theta),
            max_error=self.max_error(theta),
            position_violation=self.position_violation(theta),
            max_angle_error=self.max_angle_error(theta),
        )

    def feasible(
        self, ev: Evaluation, margin: float = 0.0, angle_margin: float = 0.0
    ) -> np.ndarray:
        """Which evaluated trajectories meet the tolerances (:func:`.verification.meets_tolerances`:
        the one rule), with the Cartesian and the angle tolerance less ``margin`` and
        ``angle_margin``. Shape of ``ev``'s arrays."""
        return meets_tolerances(self, ev, margin, angle_margin)

    def verify(self, theta: np.ndarray, duration: float | None = None) -> Verification:
        """Re-verify one trajectory in float64 (:func:`.verification.verify`)."""
        return verify(self, theta, duration)

    def best_verified(self, candidates: Sequence[tuple]) -> tuple[str, np.ndarray, Verification]:
        """The candidate every solver returns (:func:`.verification.best_verified`)."""
        return best_verified(self, candidates)

    def project(
        self,
        theta: np.ndarray,
        iterations: int = 1,
        damping: float = PROJECTION_DAMPING,
        precision: str | None = None,
        stride: int = 1,
    ) -> np.ndarray:
        """Gauss-Newton projection of the tool arm's coefficients onto the path constraint.

        Per path point, the tool arm's joints get the damped min-norm correction
        ``dq = J^T (J J^T + damping I)^-1 e`` that cancels the position error ``e`` to first order
        (``J``: relative Jacobian of the tool arm's joints, task rows only); the corrections are then
        fitted by least squares onto the tool arm's coefficients. The workpiece arm's coefficients
        are left unchanged.

        Args:
            theta: Coefficients, shape (..., n_joints, n_coeffs).
            iterations: Gauss-Newton iterations.
            damping: Damping of the min-norm solve, m^2.
            precision: Kernel precision (numba backend), default the problem's.
            stride: Run on every ``stride``-th path point (and the last one): the corrections
                are fitted on those points only (a least-squares fit of ``n_coeffs``
                coefficients needs far fewer than N points); lowered on short paths to keep at
                least ``4 n_coeffs`` points (:func:`redundant_mbd.fast.projection_points`).

        Returns:
            Projected coefficients, same shape as ``theta`` (a new array).
        """
        theta = np.array(self._check_theta(theta), dtype=float)
        kernels = self._fast(precision)
        if kernels is not None:
            flat = theta.reshape(-1, *self.theta_shape)
            out = kernels.project_evaluate(flat, iterations, damping, stride)[0]
            return out.reshape(theta.shape)
        return project_numpy(self, theta, iterations, damping, stride)

    def project_evaluate(
        self,
        theta: np.ndarray,
        iterations: int,
        damping: float = PROJECTION_DAMPING,
        precision: str | None = None,
        stride: int = 1,
    ) -> tuple[np.ndarray, Evaluation]:
        """:meth:`project` a batch ``theta`` (S, n, d) (on every ``stride``-th point), then
        :meth:`evaluate` it on every point (one fused kernel with the numba backend)."""
        return self.project_evaluate_async(theta, iterations, damping, precision, stride, False)()

    def can_overlap(self, precision: str | None = None) -> bool:
        """Whether :meth:`project_evaluate_async` runs in the background (compiled kernels)."""
        return self._fast(precision) is not None

    def project_evaluate_async(
        self,
        theta: np.ndarray,
        iterations: int,
        damping: float = PROJECTION_DAMPING,
        precision: str | None = None,
        stride: int = 1,
        overlap: bool = True,
    ) -> Callable[[], tuple[np.ndarray, Evaluation]]:
        """:meth:`project_evaluate` of a batch (S, n, d), started now; the returned function
        waits for it and returns its result. With the compiled kernels and ``overlap``, the
        work runs on the kernel threads only, so the caller can do other work meanwhile; the
        NumPy reference computes it at once."""
        theta = self._check_theta(theta)
        kernels = self._fast(precision)
        if kernels is None or theta.ndim != 3:
            projected = (
                self.project(theta, iterations, damping, stride=stride) if iterations else theta
            )
            result = (projected, self.evaluate(projected))
            return lambda: result
        wait = kernels.submit(theta, iterations, damping, stride, use_caller=not overlap)

        def finish() -> tuple[np.ndarray, Evaluation]:
            projected, (v, e, viol, ang) = wait()
            extra = self.extra_speed_bound(projected)
            if extra is not None:
                v = np.maximum(v, extra.astype(v.dtype))
            return projected, Evaluation(
                speed_bound=v, max_error=e, position_violation=viol, max_angle_error=ang
            )

        return finish

    def fit(self, q: np.ndarray) -> np.ndarray:
        """Least-squares coefficients of joint samples at the path points.

        Args:
            q: Joint positions at the path points, shape (..., n_joints, N).

        Returns:
            ``theta``, shape (..., n_joints, n_coeffs).
        """
        return q @ self.fit_matrix.T

    @property
    def fit_matrix(self) -> np.ndarray:
        """The pseudo-inverse ``P0^+`` of the basis rows, shape (n_coeffs, N)."""
        if not hasattr(self, "_fit_matrix"):
            cond = float(np.linalg.cond(self.p0))
            if cond > FIT_CONDITION_WARNING:
                warnings.warn(
                    f"the least-squares fit of the {self.basis!r} basis on {self.n_points} path "
                    f"points is ill-conditioned (condition number {cond:.3g}); lower the degree",
                    RuntimeWarning,
                    stacklevel=2,
                )
            self._fit_matrix = np.linalg.pinv(self.p0, rcond=1e-14)
        return self._fit_matrix

    def dense_max_error(self, theta: np.ndarray, factor: int = DENSE_CHECK_FACTOR) -> float:
        """E of one ``theta`` on ``factor`` times as many points as the path has: the desired
        path is interpolated by a cubic spline through the path points (in ``s``), metres.

        It shows what happens between the path points, where ``E`` does not look.
        """
        theta = self._check_theta(theta)
        s_dense, desired = self.dense_desired(factor)
        q = theta @ self.basis.evaluate(s_dense, 0).T
        rel = self.chain.relative_position(np.ascontiguousarray(q.T))[:, : self.task_dim]
        return float(np.sqrt(((rel - desired) ** 2).sum(axis=1)).max())

    def dense_desired(self, factor: int = DENSE_CHECK_FACTOR) -> tuple[np.ndarray, np.ndarray]:
        """The dense checks' grid (``factor`` times as many points as the path has, in ``s``) and
        the desired path on it: the not-a-knot cubic spline through the path points, shape
        (points, task dimension); computed once per factor."""
        found = self._dense_desired.get(factor)
        if found is None:
            s_dense = dense_grid(self.n_points, factor)
            desired = not_a_knot_spline(self.path.s, self.desired, s_dense)
            s_dense.flags.writeable = desired.flags.writeable = False  # shared by every caller
            found = self._dense_desired[factor] = (s_dense, desired)
        return found

    def without_collision(self) -> MinTimeProblem:
        """The same problem without collision checking (shares the kernels)."""
        other = copy.copy(self)
        other.collision, other._clearances = None, {}
        return other

    def dense_clearance(
        self, theta: np.ndarray, factor: int = DENSE_CHECK_FACTOR
    ) -> tuple[float, tuple[str, str] | None, float]:
        """The smallest distance of any checked pair over ``factor`` times as many points as the
        path has (m; negative: penetration), its two bodies and its path parameter ``s``
        (cached per ``theta``: the solvers verify their candidates more than once)."""
        if self.collision is None:
            raise InputError("this problem has no collision checking")
        theta = self._check_theta(theta)
        key = np.ascontiguousarray(theta).tobytes() + bytes([factor % 256])
        found = self._clearances.get(key)
        if found is None:
            s_dense = dense_grid(self.n_points, factor)
            q = (theta @ self.basis.evaluate(s_dense, 0).T).T
            profile = self.collision.profile(q)
            k = profile.worst
            pair = None if profile.pair[k] < 0 else self.collision.pair_names(profile.pair[k])
            found = (float(profile.distance[k]), pair, float(s_dense[k]))
            if len(self._clearances) > 64:  # (threads may share the problem: no read after this)
                self._clearances = {}
            self._clearances[key] = found
        return found


def _axis(axis: str | Sequence[float]) -> np.ndarray:
    """A unit axis from ``"x"``, ``"-y"``, ... or a 3-vector."""
    if isinstance(axis, str):
        names = {"x": 0, "y": 1, "z": 2}
        key = axis.strip().lower()
        sign = -1.0 if key.startswith("-") else 1.0
        key = key.lstrip("+-")
        if key not in names:
            raise InputError(f"tool_axis must be one of x, y, z, -x, -y, -z, got {axis!r}")
        out = np.zeros(3)
        out[names[key]] = sign
        return out
    vec = np.asarray(axis, dtype=float)
    if vec.shape != (3,) or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) < 1e-12:
        raise InputError(f"tool_axis must be a non-zero 3-vector, got {axis!r}")
    return vec / np.linalg.norm(vec)


def _check_precision(precision: str) -> str:
    if precision not in ("float64", "float32"):
        raise InputError(f"precision must be 'float64' or 'float32', got {precision!r}")
    return precision
