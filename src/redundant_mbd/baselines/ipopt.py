"""IPOPT on the full minimum-time problem as one smooth NLP, built with CasADi.

Variables: the Bernstein control points ``c`` (n_joints x n_coeffs, radians) of every joint and
an epigraph variable ``tau = t_f^2 / V0`` (``V0 = V(theta0)``, so ``tau = 1`` at the start).
Minimise ``tau`` subject to, at every path point ``s_i`` and joint ``j``,

* velocity: ``(q'_j(s_i) / v_j)^2 / V0 <= tau``,
* acceleration: ``+- q''_j(s_i) / a_j / V0 <= tau``,
* position error: ``||k(q(s_i)) - x_d(s_i)||^2 / eps^2 <= 1``,
* position limits: ``lower_j <= q_j(s_i) <= upper_j``,
* and, for a path with normals, ``n_i . axis(q(s_i)) >= cos(angle_tolerance)``.

Every constraint is a ratio to its limit (the scaling that makes IPOPT converge here; unscaled it
stalls). The forward kinematics is generated from the same
:class:`~redundant_mbd.kinematics.SerialChain` data as the batched evaluators, so any URDF pair
works; derivatives are exact (CasADi's algorithmic differentiation, exact Hessian). The minimum of
``tau`` is ``V(theta) / V0``: the velocity and acceleration constraints are ``V``'s max terms.

CasADi is an optional dependency: ``pip install "redundant-mbd[baselines]"``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..basis import BernsteinBasis
from ..constants import POSITION_LIMIT_SLACK
from ..exceptions import InputError
from ..kinematics import SerialChain
from ..problem import MinTimeProblem
from ..solvers.solution import Solution
from ._optional import require


@dataclass(frozen=True)
class IpoptSettings:
    """Settings of :func:`solve_ipopt`.

    Attributes:
        max_iterations: IPOPT's iteration cap (``max_iter``).
        max_wall_time: IPOPT's wall-time cap, seconds (``max_wall_time``).
        tol: IPOPT's convergence tolerance (``tol``, on the scaled NLP).
        print_level: IPOPT's verbosity, 0 (silent) to 12.
        linear_solver: IPOPT's linear solver (``mumps`` ships with CasADi's wheels).
        mu_init: IPOPT's initial barrier parameter. The start is feasible and the epigraph
            variable sits in thousands of inactive constraints whose barrier terms push it away
            from the optimum; IPOPT's default (0.1) spends most of the iteration cap on that, 1e-5
            reaches a far lower ``t_f`` in the same iterations (docs/solvers.md, ``ipopt``).
        expand: Expand the NLP to CasADi's scalar graph (slower to build, about as fast to solve).
        patience: Stop IPOPT (``User_Requested_Stop``) once this many iterations have passed
            without the best feasible iterate's ``t_f`` improving by ``min_improvement``
            (relative); None: run to IPOPT's own termination or a cap. Feasible means the error,
            position-limit and angle rows of the iterate's constraints hold.
        min_improvement: See ``patience``.
        options: Further IPOPT options, ``{"name": value}``.
    """

    max_iterations: int = 500
    max_wall_time: float = 300.0
    tol: float = 1e-8
    print_level: int = 0
    linear_solver: str = "mumps"
    mu_init: float = 1e-5
    expand: bool = False
    patience: int | None = None
    min_improvement: float = 1e-3
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.max_iterations <= 0 or self.max_wall_time <= 0 or self.tol <= 0:
            raise InputError(f"invalid IPOPT settings {self}")

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def chain_forward(ca: Any, chain: SerialChain, q: Any) -> tuple[Any, Any]:
    """Symbolic tool frame ``(R, p)`` (3x3, 3x1 CasADi expressions) of ``chain`` at ``q``: the same
    constant placements and z-axis joint motions as :meth:`SerialChain.forward`."""
    rot = ca.DM(chain.rotations[0])
    pos = ca.DM(chain.translations[0])
    for k in range(chain.n_joints):
        if chain.prismatic[k]:
            pos = pos + rot[:, 2] * q[k]
        else:
            c, s = ca.cos(q[k]), ca.sin(q[k])
            x, y = rot[:, 0], rot[:, 1]
            rot = ca.horzcat(x * c + y * s, y * c - x * s, rot[:, 2])
        pos = pos + rot @ ca.DM(chain.translations[k + 1])
        rot = rot @ ca.DM(chain.rotations[k + 1])
    return rot, pos


def _recorder(
    ca: Any, nx: int, ng: int, npar: int, monitor: Callable[[np.ndarray, np.ndarray], bool]
) -> Any:
    """A CasADi callback that stores IPOPT's iterate ``x`` at every iteration and asks IPOPT to
    stop when ``monitor(x, g)`` says so."""

    class Recorder(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.iterates: list[np.ndarray] = []
            self.construct("recorder", {})

        def get_n_in(self) -> int:
            return int(ca.nlpsol_n_out())

        def get_n_out(self) -> int:
            return 1

        def get_name_in(self, i: int) -> str:
            return str(ca.nlpsol_out(i))

        def get_name_out(self, i: int) -> str:
            return "ret"

        def get_sparsity_in(self, i: int) -> Any:
            size = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": npar}
            return ca.Sparsity.dense(size.get(str(ca.nlpsol_out(i)), 0), 1)

        def eval(self, arg: list[Any]) -> list[int]:
            x = np.asarray(arg[0], dtype=float).ravel()
            self.iterates.append(x)
            return [int(monitor(x, np.asarray(arg[2], dtype=float).ravel()))]

    return Recorder()


#: The constraint blocks that bound ``V / V0`` (the time scaling's terms).
RATE_BLOCKS = (
    "velocity",
    "acceleration_upper",
    "acceleration_lower",
    "jerk",
    "rest_velocity",
    "rest_acceleration_upper",
    "rest_acceleration_lower",
)


def _extra_blocks(
    ca: Any, problem: MinTimeProblem, bern: BernsteinBasis, c: Any, tau: Any, v0: Any
) -> list[tuple[str, Any, Any, Any]]:
    """The rows of ``jerk_limited`` (``(B3 c / j)**2 / V0**3 <= tau**3``: ``|jerk| <= j`` at
    ``V = tau V0``) and ``reachable_from_rest`` (the velocity and acceleration rows at the ends
    with the reduced limits)."""
    blocks: list[tuple[str, Any, Any, Any]] = []
    npts = problem.n_points
    if problem.jerk_limited:
        d3 = c @ ca.DM(bern.evaluate(problem.path.s, 3).T)
        inv = ca.DM(1.0 / problem.jerk_limits) @ ca.DM.ones(1, npts)
        blocks.append(("jerk", ca.vec((inv * d3) ** 2 / v0**3 - tau**3), -np.inf, 0.0))
    if problem.reachable_from_rest:
        ends = np.array([0.0, 1.0])
        e1 = c @ ca.DM(bern.evaluate(ends, 1).T)
        e2 = c @ ca.DM(bern.evaluate(ends, 2).T)
        inv_v = ca.DM(1.0 / problem.rest_velocity) @ ca.DM.ones(1, 2)
        inv_a = ca.DM(1.0 / problem.rest_acceleration) @ ca.DM.ones(1, 2)
        blocks += [
            ("rest_velocity", ca.vec((inv_v * e1) ** 2 / v0 - tau), -np.inf, 0.0),
            ("rest_acceleration_upper", ca.vec(inv_a * e2 / v0 - tau), -np.inf, 0.0),
            ("rest_acceleration_lower", ca.vec(-inv_a * e2 / v0 - tau), -np.inf, 0.0),
        ]
    return blocks


class IpoptNLP:
    """The NLP of one problem (built once, solved from any start).

    Attributes:
        g_blocks: ``(name, size)`` of the constraint blocks in the order of ``g``.
    """

    def __init__(self, problem: MinTimeProblem, settings: IpoptSettings) -> None:
        ca = require("casadi", "ipopt")
        self.problem = problem
        self.settings = settings
        n, d, npts, m = problem.n_joints, problem.n_coeffs, problem.n_points, problem.task_dim
        chain = problem.chain
        bern = BernsteinBasis(problem.basis.degree)
        s = problem.path.s
        b0, b1, b2 = (bern.evaluate(s, k) for k in range(3))  # (N, d)
        self.to_monomial = bern.change_to(problem.basis)  # theta = c @ C.T

        # One configuration -> relative position (3) and relative tool axis (3).
        qs = ca.SX.sym("q", n)
        nb = chain.n_workpiece
        rot_b, pos_b = chain_forward(ca, chain.workpiece, qs[:nb])
        rot_a, pos_a = chain_forward(ca, chain.tool, qs[nb:])
        rel = rot_b.T @ (pos_a - pos_b)
        axis = rot_b.T @ (rot_a @ ca.DM(problem.tool_axis))
        self.kinematics = ca.Function("relative", [qs], [rel, axis]).map(npts)

        x = ca.MX.sym("x", n * d + 1)
        c = ca.reshape(x[: n * d], d, n).T  # row-major control points (n, d)
        tau = x[-1]
        v0 = ca.MX.sym("v0")  # V(theta0): a parameter, set per start
        q = c @ ca.DM(b0.T)  # (n, N)
        d1 = c @ ca.DM(b1.T)
        d2 = c @ ca.DM(b2.T)
        vel = ca.DM(1.0 / problem.velocity_upper)
        acc = ca.DM(1.0 / problem.acceleration_upper)
        ones = ca.DM.ones(1, npts)
        vel_ratio = ((vel @ ones) * d1) ** 2 / v0 - tau
        acc_ratio = (acc @ ones) * d2 / v0
        rel_q, axis_q = self.kinematics(q)
        diff = rel_q[:m, :] - ca.DM(problem.desired.T)
        err = ca.sum1(diff**2) / problem.tolerance**2
        blocks: list[tuple[str, Any, Any, Any]] = [
            ("velocity", ca.vec(vel_ratio), -np.inf, 0.0),
            ("acceleration_upper", ca.vec(acc_ratio - tau), -np.inf, 0.0),
            ("acceleration_lower", ca.vec(-acc_ratio - tau), -np.inf, 0.0),
            *_extra_blocks(ca, problem, bern, c, tau, v0),
            ("error", ca.vec(err), -np.inf, 1.0),
            # vec() of an (n, N) matrix is column-major: point-major, joints fastest.
            ("position", ca.vec(q), np.tile(problem.lower, npts), np.tile(problem.upper, npts)),
        ]
        if problem.normals is not None:
            assert problem.angle_tolerance is not None
            cos = ca.sum1(axis_q * ca.DM(problem.normals.T))
            blocks.append(("angle", ca.vec(cos), np.cos(problem.angle_tolerance), np.inf))
        self.g_blocks = [(name, int(expr.shape[0])) for name, expr, _, _ in blocks]
        g = ca.vertcat(*(expr for _, expr, _, _ in blocks))
        lbg = np.concatenate(
            [np.broadcast_to(lo, (expr.shape[0],)) for _, expr, lo, _ in blocks]
        ).astype(float)
        ubg = np.concatenate(
            [np.broadcast_to(hi, (expr.shape[0],)) for _, expr, _, hi in blocks]
        ).astype(float)
        self.lbg, self.ubg = lbg, ubg
        self.g_function = ca.Function("g", [x, v0], [g])
        options = {
            "print_time": False,
            "ipopt.max_iter": settings.max_iterations,
            "ipopt.max_wall_time": settings.max_wall_time,
            "ipopt.tol": settings.tol,
            "ipopt.print_level": settings.print_level,
            "ipopt.linear_solver": settings.linear_solver,
            "ipopt.mu_init": settings.mu_init,
            "ipopt.sb": "yes",
            **{f"ipopt.{k}": v for k, v in settings.options.items()},
        }
        options["expand"] = settings.expand
        self.recorder = _recorder(ca, n * d + 1, int(g.shape[0]), 1, self._monitor)
        self._best, self._since_best = np.inf, 0
        options["iteration_callback"] = self.recorder
        self.solver = ca.nlpsol("ipopt", "ipopt", {"x": x, "p": v0, "f": tau, "g": g}, options)
        self.n_vars = n * d + 1

    def iterate_speed_bound(self, x: np.ndarray, g: np.ndarray) -> float:
        """``V(theta) / V0`` of an iterate from its constraint values, or inf when the iterate
        violates the error, position or angle rows (the rows that make a trajectory feasible)."""
        rows = {name: g[self.block_slice(name)] for name, _ in self.g_blocks}
        pos = self.block_slice("position")
        ok = (
            rows["error"].max() <= 1.0
            and np.all(rows["position"] >= self.lbg[pos] - POSITION_LIMIT_SLACK)
            and np.all(rows["position"] <= self.ubg[pos] + POSITION_LIMIT_SLACK)
        )
        if "angle" in rows:
            ok = ok and bool(rows["angle"].min() >= self.lbg[self.block_slice("angle")][0])
        if not ok:
            return np.inf
        terms = [t for t in RATE_BLOCKS if t in rows]
        tau = float(x[-1])
        # Every rate block is ``ratio - tau``, but the jerk block's ``ratio - tau**3``.
        values = [rows[t].max() + tau for t in terms if t != "jerk"]
        if "jerk" in rows:
            values.append(float(np.cbrt(rows["jerk"].max() + tau**3)))
        return float(max(values))

    def _monitor(self, x: np.ndarray, g: np.ndarray) -> bool:
        """Patience rule of the settings: True asks IPOPT to stop."""
        if self.settings.patience is None:
            return False
        v = self.iterate_speed_bound(x, g)
        self._since_best += 1
        if v < self._best * (1.0 - self.settings.min_improvement) ** 2:
            self._best, self._since_best = v, 0
        return self._since_best > self.settings.patience

    def reset(self) -> None:
        """Forget the iterates and the patience state of the previous solve."""
        self.recorder.iterates.clear()
        self._best, self._since_best = np.inf, 0

    def block_slice(self, name: str) -> slice:
        """Rows of the constraint block ``name`` in ``g``."""
        offset = 0
        for block, size in self.g_blocks:
            if block == name:
                return slice(offset, offset + size)
            offset += size
        raise KeyError(name)

    def pack(self, theta: np.ndarray) -> np.ndarray:
        """Decision vector (control points, row-major, then ``tau = 1``) of coefficients theta."""
        control = theta @ np.linalg.inv(self.to_monomial).T
        return np.concatenate([control.ravel(), [1.0]])

    def unpack(self, x: np.ndarray) -> np.ndarray:
        """Monomial coefficients of a decision vector."""
        p = self.problem
        control = np.asarray(x[:-1], dtype=float).reshape(p.n_joints, p.n_coeffs)
        return control @ self.to_monomial.T

    def constraints(self, x: np.ndarray, v0: float) -> np.ndarray:
        """The NLP's own constraint values ``g(x)`` (for checks against the evaluators)."""
        return np.asarray(self.g_function(x, v0)).ravel()


def solve_ipopt(
    problem: MinTimeProblem,
    theta0: np.ndarray,
    settings: IpoptSettings | None = None,
    nlp: IpoptNLP | None = None,
) -> Solution:
    """Solve the NLP with IPOPT from ``theta0`` (shape (n_joints, n_coeffs)).

    ``nlp``: a prebuilt :class:`IpoptNLP` of ``problem`` (reused across starts; its settings win).
    Returns an :class:`~redundant_mbd.solvers.solution.Solution` (``settings`` holds the IPOPT settings),
    re-verified in float64 like every other method; ``source`` is IPOPT's return status and
    ``history`` holds, per iteration, the iterate's ``duration`` and ``max_error`` and IPOPT's
    ``constraint_violation`` and ``dual_infeasibility`` of the scaled NLP. The returned trajectory
    is IPOPT's final iterate or, when that violates the constraints (a capped run), the fastest
    iterate that met them, whichever is feasible and faster in the float64 re-verification;
    ``source`` says which and IPOPT's return status.
    """
    start = time.perf_counter()
    nlp = nlp or IpoptNLP(problem, settings or IpoptSettings())
    theta0 = np.asarray(problem._check_theta(theta0), dtype=float)
    v0 = float(problem.speed_bound(theta0))
    if not v0 > 0:
        raise InputError("the ipopt baseline needs a moving start (V(theta0) > 0)")
    nlp.reset()
    sol = nlp.solver(x0=nlp.pack(theta0), p=v0, lbg=nlp.lbg, ubg=nlp.ubg)
    stats = nlp.solver.stats()
    final = nlp.unpack(np.asarray(sol["x"]).ravel())
    # IPOPT stopped by a cap returns its last iterate, which may violate the constraints by a
    # little: the fastest iterate that meets them (float64 kernels) is the other candidate.
    iterates = np.stack([nlp.unpack(x) for x in nlp.recorder.iterates] or [final])
    ev = problem.evaluate(iterates, precision="float64") if len(iterates) > 1 else None
    candidates = [("final", final)]
    if ev is not None:
        ok = problem.feasible(ev)
        if ok.any():
            candidates.append(
                ("best", iterates[int(np.argmin(np.where(ok, ev.speed_bound, np.inf)))])
            )
    source, theta, ver = problem.best_verified(candidates)
    its = stats.get("iterations", {})
    history = {
        "duration": np.sqrt(ev.speed_bound) if ev is not None else np.array([ver.duration]),
        "max_error": ev.max_error if ev is not None else np.array([ver.max_error]),
        "constraint_violation": np.asarray(its.get("inf_pr", []), dtype=float),
        "dual_infeasibility": np.asarray(its.get("inf_du", []), dtype=float),
    }
    return Solution.verified(
        problem,
        theta,
        theta0,
        f"{source}: {stats.get('return_status', 'unknown')}",
        time.perf_counter() - start,
        int(stats.get("n_call_nlp_g", 0)),
        history,
        nlp.settings,
        verification=ver,
    )
