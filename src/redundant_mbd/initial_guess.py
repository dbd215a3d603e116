"""Initial guess theta0 (paper section VI): hold the part still, follow the path with the tool arm.

1. The workpiece arm B holds the part at a fixed TCP pose: its IK is solved once and its joints stay
   constant (coefficients: the constant term only).
2. The tool arm A follows the path, mapped to the world through B's TCP, by analytic planar 3R IK
   with a constant TCP angle ``phi`` (the tool TCP's angle about the world z axis).
3. Angles are unwrapped along the path for continuity and shifted by whole turns towards zero.
4. A least-squares fit of the trajectory basis gives ``theta0``. Each ``phi`` admits two elbow
   branches; :func:`initial_guess` keeps the one with the smaller ``t_f(theta0)``.

Only planar 3R arms (three revolute joints about parallel axes normal to the world xy plane) have the
analytic IK implemented here; :class:`PlanarArmIK` refuses other models with a clear message.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from .exceptions import IKError, UnsupportedModelError
from .kinematics import SerialChain
from .problem import MinTimeProblem
from .robot import Arm, placement_from_xyz_rpy
from .turns import central_turns
from .verification import Verification

logger = logging.getLogger(__name__)

_PLANAR_ATOL = 1e-9


def _wrap(angle: np.ndarray | float) -> np.ndarray:
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


class PlanarArmIK:
    """Analytic IK of a planar 3R arm whose joint axes are parallel to the world z axis.

    The arm's compiled chain is ``F_0 Rz(q_1) F_1 Rz(q_2) F_2 Rz(q_3) F_3`` with every ``F_k`` a
    rotation about z by ``alpha_k`` plus a translation; in the plane, the TCP is at
    ``t_0 + R(a_1) t_1 + R(a_2) t_2 + R(a_3) t_3`` with cumulative angles ``a_k``, and its angle is
    ``phi = alpha_0 + q_1 + alpha_1 + q_2 + alpha_2 + q_3 + alpha_3``.

    Raises:
        UnsupportedModelError: The arm is not such a planar 3R arm.
    """

    def __init__(self, arm: Arm) -> None:
        chain = SerialChain.from_arm(arm)
        self.arm = arm
        if chain.n_joints != 3 or chain.prismatic.any():
            raise UnsupportedModelError(
                f"{arm.source}: the analytic planar IK needs 3 revolute joints, the {arm.name} arm "
                f"has {chain.n_joints} joints"
            )
        for k, rot in enumerate(chain.rotations):
            if abs(rot[2, 2] - 1.0) > _PLANAR_ATOL:
                raise UnsupportedModelError(
                    f"{arm.source}: the {arm.name} arm is not planar in the world xy plane "
                    f"(placement {k} tilts the joint axis); the analytic planar IK does not apply"
                )
        self.alpha = np.arctan2(chain.rotations[:, 1, 0], chain.rotations[:, 0, 0])  # (4,)
        self.t = chain.translations[:, :2]  # (4, 2)
        self.height = float(chain.translations[:, 2].sum())
        self.lengths = np.linalg.norm(self.t[1:3], axis=1)
        self.betas = np.arctan2(self.t[1:3, 1], self.t[1:3, 0])
        if np.any(self.lengths <= _PLANAR_ATOL):
            raise UnsupportedModelError(
                f"{arm.source}: a link of the {arm.name} arm has zero length"
            )

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Planar FK: ``q`` (..., 3) -> TCP position (..., 2) and angle (...), world frame."""
        q = np.asarray(q, dtype=float)
        angle = np.full(q.shape[:-1], self.alpha[0])
        pos = np.broadcast_to(self.t[0], (*q.shape[:-1], 2)).copy()
        for k in range(3):
            angle = angle + q[..., k]
            c, s = np.cos(angle), np.sin(angle)
            tx, ty = self.t[k + 1]
            pos = pos + np.stack([c * tx - s * ty, s * tx + c * ty], axis=-1)
            angle = angle + self.alpha[k + 1]
        return pos, angle

    def solve(self, xy: np.ndarray, phi: np.ndarray | float, elbow: int) -> np.ndarray:
        """IK for TCP positions ``xy`` (N, 2) and angles ``phi`` (rad, world), one elbow branch.

        Args:
            xy: TCP positions in the world plane, shape (N, 2), metres.
            phi: TCP angles about world z, scalar or shape (N,), radians.
            elbow: +1 or -1, the sign of the relative angle of the two middle links.

        Returns:
            Joint angles, shape (N, 3), wrapped to (-pi, pi]; NaN rows where a point is out of reach.
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        phi = np.broadcast_to(np.asarray(phi, dtype=float), xy.shape[:1])
        a, t = self.alpha, self.t
        psi3 = phi - a[3]  # cumulative angle after joint 3
        c3, s3 = np.cos(psi3), np.sin(psi3)
        wrist = xy - np.stack([c3 * t[3, 0] - s3 * t[3, 1], s3 * t[3, 0] + c3 * t[3, 1]], axis=-1)
        w = wrist - t[0]
        l2, l3 = self.lengths
        b2, b3 = self.betas
        d2 = (w**2).sum(axis=-1)
        cos_delta = (d2 - l2**2 - l3**2) / (2.0 * l2 * l3)
        reach = np.abs(cos_delta) <= 1.0 + 1e-12
        delta = elbow * np.arccos(np.clip(cos_delta, -1.0, 1.0))
        u1 = np.arctan2(w[:, 1], w[:, 0]) - np.arctan2(l3 * np.sin(delta), l2 + l3 * np.cos(delta))
        u2 = u1 + delta
        q1 = u1 - b2 - a[0]
        psi1 = a[0] + q1
        q2 = u2 - b3 - psi1 - a[1]
        psi2 = psi1 + a[1] + q2
        q3 = psi3 - psi2 - a[2]
        q = _wrap(np.stack([q1, q2, q3], axis=-1))
        q[~reach] = np.nan
        return q


@dataclass(frozen=True)
class InitialGuess:
    """One start of the solver.

    Attributes:
        theta0: Coefficients, shape (n_joints, n_coeffs).
        tool_angle: The tool TCP angle ``phi`` used, radians.
        elbow: The tool arm's elbow branch (+1 or -1).
        q_workpiece: The workpiece arm's holding configuration, shape (n_workpiece,).
        q_ik: The tool arm's IK solution at the path points, shape (N, n_tool).
        duration: ``t_f(theta0)``, seconds.
        max_error: ``E(theta0)``, metres (the basis fit error).
        branch: Which IK branch or tool twist gave ``theta0`` (``elbow +1``; ``as given``,
            ``IK branch 2``, ``twist +30 deg``).
        tool_rpy: The tool orientation of the first path point the numerical IK used (the
            start's, or twisted about the tool axis), or None (planar IK).
        verification: ``theta0``'s float64 re-verification (tolerances, clearance), or None
            where the start was not checked.
        tried: The candidates checked before this one and why they lost, ``(branch, what)``.
    """

    theta0: np.ndarray
    tool_angle: float
    elbow: int
    q_workpiece: np.ndarray
    q_ik: np.ndarray
    duration: float
    max_error: float
    branch: str = ""
    tool_rpy: tuple[float, float, float] | None = None
    verification: Verification | None = None
    tried: tuple[tuple[str, str], ...] = ()


def hold_workpiece(arm: Arm, tcp_xyz: np.ndarray, tcp_rpy: np.ndarray) -> np.ndarray:
    """Workpiece arm configuration that puts its TCP at ``tcp_xyz`` with orientation ``tcp_rpy``.

    Of the two elbow branches within the position limits, the one closest to the zero configuration
    is taken. Only the planar 3R case is implemented (the pose's roll and pitch must be zero).

    Raises:
        IKError: The pose is out of reach or outside the joint limits.
    """
    ik = PlanarArmIK(arm)
    pose = placement_from_xyz_rpy(tcp_xyz, tcp_rpy)
    if abs(pose.rotation[2, 2] - 1.0) > 1e-9:
        raise IKError(
            f"workpiece_tcp_rpy {_fmt(tcp_rpy)} tilts the TCP out of the plane of the planar arm"
        )
    phi = float(np.arctan2(pose.rotation[1, 0], pose.rotation[0, 0]))
    candidates = []
    for elbow in (1, -1):
        q = ik.solve(np.asarray(pose.translation[:2])[None], phi, elbow)[0]
        if np.all(np.isfinite(q)) and arm.within_limits(q):
            candidates.append(q)
    if not candidates:
        raise IKError(
            f"workpiece TCP pose xyz={_fmt(tcp_xyz)} rpy={_fmt(tcp_rpy)} is out of reach of the "
            "workpiece arm or outside its joint limits"
        )
    return min(candidates, key=lambda q: float(np.linalg.norm(q)))


def _fmt(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{float(v):g}" for v in np.ravel(values)) + "]"


def _unwrap_towards_zero(q: np.ndarray) -> np.ndarray:
    """Unwrap each column along the path and shift it by whole turns so its mean is nearest 0."""
    q = np.unwrap(q, axis=0)
    turns = np.round(q.mean(axis=0) / (2.0 * np.pi))
    return q - 2.0 * np.pi * turns


def fit_start(problem: MinTimeProblem, q_work: np.ndarray, q_tool: np.ndarray) -> np.ndarray:
    """theta0 from a still workpiece arm (``q_work``, exactly constant) and the tool arm's IK at the
    path points (``q_tool``, shape (N, n_tool)), least-squares fitted."""
    dual = problem.dual_arm
    q_all = np.empty((problem.n_joints, problem.n_points))
    q_all[dual.workpiece_slice] = q_work[:, None]
    q_all[dual.tool_slice] = q_tool.T
    theta0 = problem.fit(q_all)
    theta0[dual.workpiece_slice] = q_work[:, None] * problem.basis.constant()[None, :]
    return theta0


def tool_path_in_world(problem: MinTimeProblem, q_workpiece: np.ndarray) -> np.ndarray:
    """The desired path mapped to the world through the workpiece TCP, shape (N, 3), metres."""
    oMb = problem.dual_arm.workpiece.tcp_placement(q_workpiece)
    pts = problem.desired
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(len(pts))])
    return (oMb.rotation @ pts.T).T + oMb.translation


def initial_guess(
    problem: MinTimeProblem,
    tool_angle: float,
    workpiece_tcp_xyz: np.ndarray,
    workpiece_tcp_rpy: np.ndarray,
) -> InitialGuess:
    """theta0 for one tool angle ``phi`` (see the module docstring).

    Args:
        problem: The problem (arms, path, basis).
        tool_angle: Tool TCP angle about the world z axis, radians, constant along the path.
        workpiece_tcp_xyz: Where the workpiece arm holds the part (its TCP position), metres.
        workpiece_tcp_rpy: The workpiece TCP orientation, roll-pitch-yaw, radians.

    Raises:
        IKError: A path point is out of the tool arm's reach for this ``phi`` on both elbow
            branches (the message names the first such path index), or no branch stays within the
            position limits.
    """
    dual = problem.dual_arm
    q_work = hold_workpiece(dual.workpiece, workpiece_tcp_xyz, workpiece_tcp_rpy)
    world = tool_path_in_world(problem, q_work)
    ik = PlanarArmIK(dual.tool)
    candidates: list[InitialGuess] = []
    unreachable: list[int] = []
    for elbow in (1, -1):
        q_tool = ik.solve(world[:, :2], tool_angle, elbow)
        bad = ~np.isfinite(q_tool).all(axis=1)
        if bad.any():
            unreachable.append(int(np.flatnonzero(bad)[0]))
            continue
        q_tool = _unwrap_towards_zero(q_tool)
        theta0 = fit_start(problem, q_work, q_tool)
        ev = problem.evaluate(theta0)
        if float(ev.position_violation) > 0.0:
            continue
        candidates.append(
            InitialGuess(
                theta0=theta0,
                tool_angle=float(tool_angle),
                elbow=elbow,
                q_workpiece=q_work,
                q_ik=q_tool,
                duration=float(np.sqrt(ev.speed_bound)),
                max_error=float(ev.max_error),
                branch=f"elbow {elbow:+d}",
            )
        )
    if not candidates:
        if len(unreachable) == 2:
            raise IKError(
                f"path point {min(unreachable)} is out of reach of the tool arm for tool angle "
                f"{tool_angle:g} rad (both elbow branches)",
                index=min(unreachable),
            )
        raise IKError(
            f"no elbow branch stays within the joint limits for tool angle {tool_angle:g}"
        )
    checked = [replace(g, verification=problem.verify(g.theta0)) for g in candidates]
    best = min(checked, key=_preference)
    logger.debug(
        "phi=%g: elbow %+d, t_f=%.4f s, E=%.3g m",
        tool_angle,
        best.elbow,
        best.duration,
        best.max_error,
    )
    return replace(best, tried=tuple((g.branch, _verdict(g)) for g in checked if g is not best))


def _preference(guess: InitialGuess) -> tuple[bool, float, float]:
    """The order of candidate starts: those whose theta0 meets every tolerance and the clearance
    first, then the least violation (:attr:`Verification.violation`), then the smaller
    ``t_f(theta0)``."""
    ver = guess.verification
    assert ver is not None
    return (not ver.feasible, ver.violation, guess.duration)


def _verdict(guess: InitialGuess) -> str:
    """What a candidate start's theta0 misses, or that it meets everything."""
    ver = guess.verification
    if ver is None:
        return "not checked"
    if ver.feasible:
        return f"meets the tolerances, t_f(theta0) {guess.duration:.3f} s"
    return ", ".join(str(s) for s in ver.shortfalls())


# --- numerical IK, for arms without an analytic solution ---------------------------------------


def numerical_ik(
    arm: Arm,
    target: pin.SE3,
    q_start: np.ndarray,
    position_only: bool = False,
    tolerance: float = 1e-7,
    max_iterations: int = 300,
    damping: float = 1e-6,
    axis: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Damped least-squares (Levenberg-Marquardt) IK of the TCP on Pinocchio, within joint limits.

    Args:
        arm: The arm (its base placement included).
        target: Desired TCP placement in the world.
        q_start: Starting configuration, shape (n_joints,).
        position_only: Only the TCP position is constrained (orientation free).
        axis: If given (unit, TCP frame), only the TCP position and the direction of this axis
            are constrained: the axis must point along the target's ``axis`` direction, the
            rotation about it is free (5-DoF task).
        tolerance: Stop when the error norm (m and rad) is below this.
        max_iterations: Iteration cap.
        damping: Levenberg-Marquardt damping.

    Returns:
        ``(q, residual)``: the configuration and its final error norm (m and rad).
    """
    model, data = arm.model, arm.data
    target_base = arm.base.actInv(target)  # the model's world is the arm's base frame
    q = np.clip(np.asarray(q_start, dtype=float), arm.lower, arm.upper)
    residual = np.inf
    for _ in range(max_iterations):
        pin.framesForwardKinematics(model, data, q)
        current = data.oMf[arm.tcp_frame_id]
        if axis is not None:
            jac6 = pin.computeFrameJacobian(
                model, data, q, arm.tcp_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            w = current.rotation @ axis
            d = target_base.rotation @ axis
            # residual r = [p - p_t; w x d] with dr/dq = [J_lin; [d]x [w]x J_ang]; step on -r
            err = np.concatenate([target_base.translation - current.translation, np.cross(d, w)])
            jac = np.vstack([jac6[:3], pin.skew(d) @ pin.skew(w) @ jac6[3:]])
        elif position_only:
            err = current.rotation.T @ (target_base.translation - current.translation)
            jac = pin.computeFrameJacobian(
                model, data, q, arm.tcp_frame_id, pin.ReferenceFrame.LOCAL
            )[:3]
        else:
            delta = current.actInv(target_base)
            err = pin.log6(delta).vector
            jac = pin.Jlog6(delta) @ pin.computeFrameJacobian(
                model, data, q, arm.tcp_frame_id, pin.ReferenceFrame.LOCAL
            )
            # d(log(current^-1 target))/dq = -Jlog6 * J_local (target fixed): step along +J^T
        residual = float(np.linalg.norm(err))
        if residual < tolerance:
            break
        lam = damping + 1e-3 * residual**2
        step = jac.T @ np.linalg.solve(jac @ jac.T + lam * np.eye(len(err)), err)
        q = np.clip(q + step, arm.lower, arm.upper)
    return q, residual


def hold_workpiece_numerical(
    arm: Arm, tcp_xyz: np.ndarray, tcp_rpy: np.ndarray, rng: np.random.Generator, tries: int = 20
) -> np.ndarray:
    """Holding configuration of the workpiece arm by numerical IK (several seeds; the solution
    nearest the middle of the joint ranges wins).

    Raises:
        IKError: No seed reached the pose (the message gives the smallest residual).
    """
    target = placement_from_xyz_rpy(tcp_xyz, tcp_rpy)
    mid = 0.5 * (arm.lower + arm.upper)
    seeds = [mid] + [rng.uniform(arm.lower, arm.upper) for _ in range(tries - 1)]
    best, best_res = None, np.inf
    for seed in seeds:
        q, res = numerical_ik(arm, target, seed)
        if res < 1e-6 and (best is None or np.linalg.norm(q - mid) < np.linalg.norm(best - mid)):
            best = q
        best_res = min(best_res, res)
    if best is None:
        raise IKError(
            f"workpiece TCP pose xyz={_fmt(tcp_xyz)} rpy={_fmt(tcp_rpy)}: numerical IK failed "
            f"(smallest residual {best_res:.3g} after {tries} seeds)"
        )
    return best


def _min_rotation(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``u`` to unit vector ``v``."""
    axis = np.cross(u, v)
    sin, cos = np.linalg.norm(axis), float(u @ v)
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        perp = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(u, [0.0, 1.0, 0.0])
        return np.asarray(pin.exp3(np.pi * perp / np.linalg.norm(perp)))
    return np.asarray(pin.exp3(axis / sin * np.arctan2(sin, cos)))


def _tool_rotations(
    problem: MinTimeProblem, q_work: np.ndarray, tool_rpy: np.ndarray
) -> np.ndarray:
    """Tool TCP orientation (world) at every path point, shape (N, 3, 3).

    Without normals: the constant ``tool_rpy``. With normals: ``tool_rpy`` turned by the smallest
    rotation that puts the tool axis on the first point's direction, then carried from point to
    point by the smallest rotations that follow the directions (no twist about the axis).
    """
    rotation = placement_from_xyz_rpy((0.0, 0.0, 0.0), tool_rpy).rotation
    n = problem.n_points
    if problem.normals is None:
        return np.broadcast_to(rotation, (n, 3, 3))
    oMb = problem.dual_arm.workpiece.tcp_placement(q_work)
    directions = problem.normals @ oMb.rotation.T  # world directions, (N, 3)
    out = np.empty((n, 3, 3))
    current = rotation
    for i in range(n):
        current = _min_rotation(current @ problem.tool_axis, directions[i]) @ current
        out[i] = current
    return out


#: Twists about the tool axis (degrees from the start's own) tried in this order when a start's
#: theta0 misses a tolerance or collides and the path's normals leave the twist free.
TWISTS_DEG = (30, -30, 60, -60, 90, -90, 120, -120, 150, -150, 180)
#: IK solutions of the first path point further apart than this (rad or m, any joint) are
#: different branches; at most :data:`MAX_BRANCHES` of them are followed.
BRANCH_DISTANCE = 0.1
MAX_BRANCHES = 4


def initial_guess_numerical(
    problem: MinTimeProblem,
    tool_rpy: np.ndarray,
    workpiece_tcp_xyz: np.ndarray,
    workpiece_tcp_rpy: np.ndarray,
    seed: int = 0,
    tries: int = 20,
    alternatives: bool = True,
) -> InitialGuess:
    """theta0 for spatial arms: the workpiece arm holds the part still (numerical IK), the tool arm
    follows the path point to point by warm-started numerical IK with a constant TCP orientation
    ``tool_rpy`` (world frame) — or, when the path has normals, the orientation that puts the tool
    axis on each point's direction with the least rotation from the previous point — then the
    basis fit.

    With ``alternatives``, a theta0 that misses a tolerance or collides (its float64
    re-verification) is not the end: the other IK branches of the first path point are followed,
    then, when the path's normals leave the rotation about the tool axis free, the start twisted
    about it by :data:`TWISTS_DEG`; the first candidate that meets everything is returned, else
    the one nearest to it (:attr:`~redundant_mbd.verification.Verification.violation`). ``branch``
    and ``tried`` say which and why.

    Raises:
        IKError: The holding pose or a path point cannot be reached (the message names the path
            index and the residual), by every candidate.
    """
    rng = np.random.default_rng(seed)
    dual = problem.dual_arm
    q_work = hold_workpiece_numerical(dual.workpiece, workpiece_tcp_xyz, workpiece_tcp_rpy, rng)
    world = tool_path_in_world(problem, q_work)
    given = np.asarray(tool_rpy, dtype=float)
    tried: list[tuple[str, str]] = []
    checked: list[InitialGuess] = []
    failure: IKError | None = None
    for branch, rpy, q_first in _candidate_starts(problem, q_work, world, given, rng, tries):
        try:
            if q_first is None:  # the first path point is out of reach with this orientation
                raise _unreachable_first_point(rpy)
            guess = _guess_from(problem, q_work, world, rpy, q_first, branch)
        except IKError as exc:
            failure = failure or exc
            tried.append((branch, str(exc)))
            if not alternatives:
                raise
            continue
        checked.append(guess)
        if not alternatives or guess.verification is None or guess.verification.feasible:
            break
        tried.append((branch, _verdict(guess)))
    if not checked:
        assert failure is not None
        raise failure
    best = min(checked, key=_preference) if alternatives else checked[0]
    return replace(best, tried=tuple(t for t in tried if t[0] != best.branch))


def _unreachable_first_point(rpy: np.ndarray) -> IKError:
    """The IK error of a tool orientation whose first path point nothing reaches."""
    return IKError(
        f"path point 0 is out of reach of the tool arm with tool_rpy {_fmt(rpy)}", index=0
    )


def _candidate_starts(
    problem: MinTimeProblem,
    q_work: np.ndarray,
    world: np.ndarray,
    given: np.ndarray,
    rng: np.random.Generator,
    tries: int,
):
    """``(branch, tool_rpy, first-point configuration or None)`` in the order they are tried:
    the start itself on the IK branch nearest the middle of the joint ranges, its other
    branches, then (normals: the twist is free) the start twisted about the tool axis."""
    solutions = _first_point_solutions(problem, q_work, world, given, rng, tries)
    if not solutions:
        yield "as given", given, None
    for k, q in enumerate(solutions[:MAX_BRANCHES]):
        yield ("as given" if k == 0 else f"IK branch {k + 1}"), given, q
    if problem.normals is None:
        return
    rotation = placement_from_xyz_rpy((0.0, 0.0, 0.0), given).rotation
    for degrees in TWISTS_DEG:
        twisted = rotation @ pin.exp3(np.radians(degrees) * problem.tool_axis)
        rpy = np.asarray(pin.rpy.matrixToRpy(twisted))
        found = _first_point_solutions(problem, q_work, world, rpy, rng, tries)
        yield f"twist {degrees:+d} deg", rpy, (found[0] if found else None)


def _first_point_solutions(
    problem: MinTimeProblem,
    q_work: np.ndarray,
    world: np.ndarray,
    tool_rpy: np.ndarray,
    rng: np.random.Generator,
    tries: int,
) -> list[np.ndarray]:
    """The tool arm's distinct IK solutions at the first path point (several seeds), nearest
    to the middle of the joint ranges first."""
    tool = problem.dual_arm.tool
    mid = 0.5 * (tool.lower + tool.upper)
    rotations = _tool_rotations(problem, q_work, tool_rpy)
    first = pin.SE3(rotations[0], world[0])
    starts = [mid] + [rng.uniform(tool.lower, tool.upper) for _ in range(tries - 1)]
    solutions = [numerical_ik(tool, first, s) for s in starts]
    good = sorted(
        (q for q, res in solutions if res < 1e-6), key=lambda x: float(np.linalg.norm(x - mid))
    )
    distinct: list[np.ndarray] = []
    for q in good:
        if all(np.abs(q - other).max() > BRANCH_DISTANCE for other in distinct):
            distinct.append(q)
    return distinct


def _guess_from(
    problem: MinTimeProblem,
    q_work: np.ndarray,
    world: np.ndarray,
    tool_rpy: np.ndarray,
    q_first: np.ndarray,
    branch: str,
) -> InitialGuess:
    """The start that follows the path from ``q_first`` (warm-started IK), fitted, checked."""
    tool = problem.dual_arm.tool
    rotations = _tool_rotations(problem, q_work, tool_rpy)
    q = q_first
    q_tool = np.empty((problem.n_points, tool.n_joints))
    # With normals only the tool axis is prescribed: the rotation about it stays free (5-DoF IK).
    axis = problem.tool_axis if problem.normals is not None else None
    for i in range(problem.n_points):
        q, res = numerical_ik(tool, pin.SE3(rotations[i], world[i]), q, axis=axis)
        if res > 1e-6:
            raise IKError(
                f"path point {i} is out of reach of the tool arm with tool_rpy {_fmt(tool_rpy)} "
                f"(IK residual {res:.3g})",
                index=i,
            )
        q_tool[i] = q
    q_tool = central_turns(q_tool, tool.lower, tool.upper, problem.chain.tool.prismatic)
    theta0 = fit_start(problem, q_work, q_tool)
    ev = problem.evaluate(theta0)
    return InitialGuess(
        theta0=theta0,
        tool_angle=float("nan"),
        elbow=0,
        q_workpiece=q_work,
        q_ik=q_tool,
        duration=float(np.sqrt(ev.speed_bound)),
        max_error=float(ev.max_error),
        branch=branch,
        tool_rpy=(float(tool_rpy[0]), float(tool_rpy[1]), float(tool_rpy[2])),
        verification=problem.verify(theta0),
    )
