"""Building a program from a plan (:func:`build_program`): the process stretched to keep its
limits between the path points, ruckig's run-up and run-out from and to rest at home, the
checks that a start state is reachable, the fastest speed scale (:func:`largest_speed_scale`,
:func:`fastest_program`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..basis import poly_range
from ..constants import POSITION_LIMIT_SLACK, RATE_LIMIT_SLACK
from ..dual_arm import DualArm
from ..exceptions import InputError
from ..plan_ends import rest_ratio
from ..trajectory import Trajectory
from . import detour
from .detour import Closest, State, around, closest
from .model import PhaseLimits, Program, ProgramError


def build_program(
    result: Any,
    arms: Any,
    home_tool: Sequence[float] | None = None,
    home_workpiece: Sequence[float] | None = None,
    speed_scale: float = 1.0,
) -> Program:
    """The program of a plan: run-up from rest at home, the plan, run-out to rest at home.

    Args:
        result: A result document (:func:`~redundant_mbd.results.read_result`) or a solver
            result (anything with ``theta``, monomial coefficients (n_joints, d), and
            ``duration``, s).
        arms: The :class:`~redundant_mbd.scene.Scene`, the
            :class:`~redundant_mbd.problem.MinTimeProblem` or the
            :class:`~redundant_mbd.dual_arm.DualArm` of the plan (limits, jerk limits, homes; a
            scene's or problem's collision model also checks the run-up and run-out).
        home_tool, home_workpiece: Rest configuration of each arm (rad or m), overriding the
            arm's ``home``; an arm without one starts at the plan's first configuration and ends
            at its last.
        speed_scale: Factor on the path speed, in (0, 1]: the process lasts
            ``t_f * stretch / speed_scale``.

    Raises:
        InputError: A bad home (length, non-numeric, outside the position limits) or scale.
        ProgramError: The plan's start or end state cannot be joined to rest within the limits
            (the message names the joint and the largest speed scale that would do), a phase
            breaks a limit, or (a scene with ``[collision]``) the run-up or run-out comes closer
            than the clearance.
    """
    dual: DualArm = getattr(arms, "dual_arm", arms)
    trajectory = _plan(result, dual)
    if not (
        isinstance(speed_scale, int | float)
        and not isinstance(speed_scale, bool)
        and math.isfinite(speed_scale)
        and 0.0 < speed_scale <= 1.0
    ):
        raise InputError(f"speed scale must be in (0, 1], got {speed_scale!r}")
    limits = JointLimits(dual)
    theta, t_f = trajectory.theta, trajectory.duration
    stretch = stretch_factor(theta, t_f, limits, speed_scale)
    T = t_f * stretch / speed_scale
    process = Trajectory(theta, T, trajectory.joints)
    q, qd, qdd = process.sample(np.array([0.0, T]))
    starts = rest_configuration(dual, home_tool, home_workpiece, q[0])
    ends = rest_configuration(dual, home_tool, home_workpiece, q[1])
    _check_reachable(qd[0], qdd[0], limits, theta, t_f * stretch, "start")
    _check_reachable(qd[1], qdd[1], limits, theta, t_f * stretch, "end")
    zero = np.zeros(len(q[0]))
    run_up = ruckig_motion(starts, zero, zero, q[0], qd[0], qdd[0], limits, "run-up")
    run_out = ruckig_motion(q[1], qd[1], qdd[1], ends, zero, zero, limits, "run-out")
    program = Program(
        joints=trajectory.joints,
        process=process,
        plan_duration=t_f,
        speed_scale=float(speed_scale),
        stretch=stretch,
        home_start=starts,
        home_end=ends,
        velocity_limits=limits.v,
        acceleration_limits=limits.a,
        jerk_limits=limits.j,
        lower=limits.lower,
        upper=limits.upper,
        prismatic=np.concatenate([dual.chain.workpiece.prismatic, dual.chain.tool.prismatic]),
        run_up=run_up,
        run_out=run_out,
    )
    for phase, lim in program.limit_ratios().items():
        if not lim.within:
            raise ProgramError(broken_message(phase, lim))
    from ..problem import MinTimeProblem

    # a Scene or a problem: its collision model, if any (a DualArm has none)
    problem = arms if isinstance(arms, MinTimeProblem) else getattr(arms, "problem", None)
    collision = None if problem is None else problem.collision
    if problem is not None:
        program.path_length = problem.path.length
    if collision is not None:
        _clear_phases(program, collision, limits, (q, qd, qdd))
    return program


def _clear_phases(program: Program, collision: Any, limits: JointLimits, ends: tuple) -> None:
    """Each ruckig phase kept clear of the obstacles: as it is, or through via configurations
    (:func:`.detour.around`) where the direct motion comes closer than the clearance; then
    every limit checked again on what changed, and each phase's smallest distance recorded. A
    phase that no detour clears is an error naming the two bodies of its closest approach."""
    q, qd, qdd = ends
    zero = np.zeros(len(q[0]))
    states = {
        "run-up": (State(program.home_start, zero, zero), State(q[0], qd[0], qdd[0])),
        "run-out": (State(q[1], qd[1], qdd[1]), State(program.home_end, zero, zero)),
    }
    speed = float(limits.v.max())
    homes = np.array([program.home_start, program.home_end])
    profile = collision.profile(homes, cap=collision.clearance + 1.0)
    for k, which in enumerate(("start", "end")):
        if profile.distance[k] < collision.clearance:
            a, b = collision.pair_names(int(profile.pair[k]))
            raise ProgramError(
                f"the home at the program's {which} puts {a} {how_close(profile.distance[k])} "
                f"{b} (clearance {1e3 * collision.clearance:g} mm): give the arms homes clear of "
                "the obstacles and of each other"
            )
    program.clearance = {}
    for phase, (start, end) in states.items():
        motion = program.run_up if phase == "run-up" else program.run_out
        worst = closest(motion, collision, speed)
        if not worst.clear:
            chain = around(
                start,
                end,
                motion,
                collision,
                limits,
                lambda a, b, phase=phase: ruckig_motion(*a, *b, limits, phase),  # type: ignore[call-arg]
            )
            if chain is None:
                t0 = 0.0 if phase == "run-up" else program.boundaries[2]
                raise ProgramError(_too_close(phase, worst, collision, t0))
            if phase == "run-up":
                program.run_up = chain
            else:
                program.run_out = chain
            worst = closest(chain, collision, speed)
        program.clearance[phase] = worst.distance
    for phase, lim in program.limit_ratios().items():
        if not lim.within:
            raise ProgramError(broken_message(phase, lim))


def _too_close(phase: str, worst: Closest, collision: Any, t0: float) -> str:
    a, b = collision.pair_names(worst.pair)
    return (
        f"the {phase} brings {a} {how_close(worst.distance)} {b} at t = {t0 + worst.time:.3f} s "
        f"(clearance {1e3 * collision.clearance:g} mm; ruckig does not avoid collisions, and no detour through "
        f"{detour.MAX_VIAS} via configurations cleared it): give the arms homes (--home-tool / "
        "--home-workpiece or the arms' home keys) from which they come to the path clear of each "
        "other"
    )


def how_close(distance: float) -> str:
    return (
        f"within {1e3 * distance:.2f} mm of" if distance >= 0 else f"{-1e3 * distance:.2f} mm into"
    )


def _plan(result: Any, dual: DualArm) -> Trajectory:
    """The plan's trajectory, checked against the arms."""
    if isinstance(result, dict):
        trajectory = Trajectory.from_result(result)
    else:
        trajectory = Trajectory(
            np.asarray(result.theta, dtype=float), float(result.duration), dual.joints
        )
    if trajectory.joints != dual.joints:
        raise InputError(
            f"the plan's joints {[f'{j.arm}/{j.name}' for j in trajectory.joints]} are not the "
            f"arms' {list(dual.joint_names)}"
        )
    return trajectory


class JointLimits:
    """Every joint's limits, stacked like the plan's joints: ``v``, ``a``, ``j`` (velocity,
    acceleration, jerk), ``lower``, ``upper`` (positions), ``names`` (``arm/joint``)."""

    def __init__(self, dual: DualArm) -> None:
        self.v, self.a, self.j = dual.velocity_limits, dual.acceleration_limits, dual.jerk_limits
        self.lower, self.upper = dual.lower, dual.upper
        self.names = dual.joint_names


def stretch_factor(
    theta: np.ndarray, t_f: float, limits: JointLimits, scale: float, strict: bool = True
) -> float:
    """The smallest factor (>= 1) on ``t_f / scale`` that keeps the velocity, acceleration and
    jerk limits on the whole polynomial, not only at the path points. A plan passes its limits
    between the points by parts per million at most; one that needs more than ``PLAN_EXCESS``
    (a plan that ignores jerk, or one solved for other limits) is refused with the speed scale
    that would do, unless not ``strict`` (a job's stroke: slowed, its speed reported)."""
    peaks = [np.max(np.abs(poly_range(theta, k)), axis=0) for k in (1, 2, 3)]
    kinds = (("velocity", limits.v), ("acceleration", limits.a), ("jerk", limits.j))
    factor = 1.0
    for power, (peak, (kind, limit)) in enumerate(zip(peaks, kinds, strict=True), start=1):
        value = peak * (scale / t_f) ** power  # at the requested speed
        ratio = value / limit
        k = int(np.argmax(ratio))
        if strict and ratio[k] > 1.0 + PLAN_EXCESS:
            advice = (
                "solve the plan with [problem] jerk_limited = true, raise jerk_limits"
                if kind == "jerk"
                else "check that the plan was solved for this scene's limits"
            )
            raise ProgramError(
                f"the process phase needs {ratio[k]:.3g} x the {kind} limit of "
                f"{limits.names[k]} ({value[k]:.4g} against {limit[k]:.4g}): {advice}, or use a "
                f"speed scale of {_floor3(scale / ratio[k] ** (1.0 / power))} or less"
            )
        factor = max(factor, float(ratio[k]) ** (1.0 / power))
    return factor


#: How far (relative) a plan may pass a limit between its path points before the program calls
#: the plan itself too fast, rather than stretching it by that factor.
PLAN_EXCESS = 1e-3

#: The search for the largest speed scale gives up below this scale (0: no program): a plan
#: whose run-up or run-out breaks a limit even this slowly has a cause that slowing down does not
#: remove (a home outside the limits, an obstacle in the way).
MIN_SPEED_SCALE = 1e-3


def _check_reachable(
    qd: np.ndarray, qdd: np.ndarray, limits: JointLimits, theta: np.ndarray, t_f: float, end: str
) -> None:
    """The start state must be reachable from rest (a deceleration there means a higher speed
    just before: ``|qd| + qdd**2 / (2 j)``), the end state stoppable (an acceleration there
    raises the speed by as much) without passing a velocity limit."""
    ratio = _rest_ratio(qd, qdd, limits, end)
    k = int(np.argmax(ratio))
    if ratio[k] <= 1.0 + RATE_LIMIT_SLACK:
        return
    largest = _largest_scale(theta, t_f, limits, end)
    doing = "decelerating" if end == "start" else "accelerating"
    phase = "run-up to" if end == "start" else "run-out from"
    raise ProgramError(
        f"the {phase} the path's {end} is impossible: {limits.names[k]} is at "
        f"{abs(qd[k]) / limits.v[k]:.3f} of its velocity limit while {doing} at "
        f"{abs(qdd[k]) / limits.a[k]:.3f} of its acceleration limit, so it passes "
        f"{ratio[k]:.3f} x the velocity limit under its jerk limit {limits.j[k]:.4g}; use a speed "
        f"scale of {_floor3(largest)} or less, larger jerk_limits, or solve the plan with "
        "[problem] reachable_from_rest = true"
    )


def _rest_ratio(qd: np.ndarray, qdd: np.ndarray, limits: JointLimits, end: str) -> np.ndarray:
    """:func:`~redundant_mbd.plan_ends.rest_ratio` of the state at ``end`` ("start" or "end")."""
    return rest_ratio(qd, qdd, limits.j, limits.v, 0 if end == "start" else 1)


def _largest_scale(theta: np.ndarray, t_f: float, limits: JointLimits, end: str) -> float:
    """The largest path-speed factor ``F`` in (0, 1] at which the state at ``end`` (at the
    duration ``t_f / F``) is reachable from rest (bisection: the velocity passed grows with F)."""
    from ..basis import MonomialBasis

    basis = MonomialBasis(theta.shape[1] - 1)
    s = np.array([0.0 if end == "start" else 1.0])
    u = (basis.evaluate(s, 1) @ theta.T)[0] / t_f
    w = (basis.evaluate(s, 2) @ theta.T)[0] / t_f**2
    if np.all(_rest_ratio(u, w, limits, end) <= 1.0):
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = np.all(_rest_ratio(mid * u, mid**2 * w, limits, end) <= 1.0)
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def largest_speed_scale(
    result: Any,
    arms: Any,
    home_tool: Sequence[float] | None = None,
    home_workpiece: Sequence[float] | None = None,
) -> float:
    """The largest speed scale in (0, 1] whose program (with these homes) keeps every limit, or
    0 when none does: the closed-form bound of the process's jerk and of the ends' reachability,
    then, when the run-up or run-out passes a position limit there (ruckig keeps none) or, for a
    scene with ``[collision]``, the clearance, the largest scale below it at which
    :func:`build_program` succeeds (bisection to 0.1 %)."""
    dual: DualArm = getattr(arms, "dual_arm", arms)
    trajectory = _plan(result, dual)
    limits = JointLimits(dual)
    theta, t_f = trajectory.theta, trajectory.duration
    lo_q, hi_q = poly_range(theta, 0)
    if max((limits.lower - lo_q).max(), (hi_q - limits.upper).max()) > POSITION_LIMIT_SLACK:
        return 0.0  # the process itself passes a position limit: no speed scale changes that
    jerk = float((np.max(np.abs(poly_range(theta, 3)), axis=0) / (t_f**3 * limits.j)).max())
    # Up to PLAN_EXCESS above the limit between the path points, the stretch takes over.
    scale = 1.0 if jerk <= 1.0 + PLAN_EXCESS else jerk ** (-1.0 / 3.0)
    for end in ("start", "end"):
        scale = min(scale, _largest_scale(theta, t_f, limits, end))

    def works(f: float) -> bool:
        try:
            build_program(result, arms, home_tool, home_workpiece, speed_scale=f)
        except ProgramError:
            return False
        return True

    if works(scale):
        return scale
    lo, hi = 0.0, scale
    while hi - lo > 1e-3 * hi and hi > MIN_SPEED_SCALE:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if works(mid) else (lo, mid)
    return lo


def _floor3(x: float) -> str:
    """``x`` rounded down to three significant digits, as text."""
    if x <= 0:
        return "0"
    digits = 2 - math.floor(math.log10(x))
    return f"{math.floor(x * 10**digits) / 10**digits:.{max(digits, 0)}f}"


def rest_configuration(
    dual: DualArm,
    home_tool: Sequence[float] | None,
    home_workpiece: Sequence[float] | None,
    default: np.ndarray,
) -> np.ndarray:
    """The stacked rest configuration: the given homes, else the arms' own, else ``default``
    (the plan's configuration at that end of the program)."""
    default_tool, default_work = dual.split(default)
    parts = {}
    for arm, given, fallback in (
        (dual.tool, home_tool, default_tool),
        (dual.workpiece, home_workpiece, default_work),
    ):
        if given is not None:
            parts[arm.name] = arm.check_home(given, f"home of the {arm.name} arm")
        elif arm.home is not None:
            parts[arm.name] = arm.home
        else:
            parts[arm.name] = fallback
    return dual.stack(parts[dual.tool.name], parts[dual.workpiece.name])


def ruckig_motion(
    p0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    p1: np.ndarray | None,
    v1: np.ndarray,
    a1: np.ndarray,
    limits: JointLimits,
    phase: str,
) -> Any:
    """Ruckig's time-optimal, time-synchronised motion from one state to the other; with
    ``p1`` None, its velocity interface: to the velocity ``v1`` and acceleration ``a1``
    wherever that leaves the joints (a stop, with both zero)."""
    from ruckig import ControlInterface, InputParameter, Ruckig, RuckigError, Synchronization
    from ruckig import Trajectory as RuckigTrajectory

    n = len(p0)
    inp = InputParameter(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = (
        [float(x) for x in arr] for arr in (p0, v0, a0)
    )
    if p1 is None:
        inp.control_interface = ControlInterface.Velocity
    else:
        inp.target_position = [float(x) for x in p1]
    inp.target_velocity, inp.target_acceleration = ([float(x) for x in arr] for arr in (v1, a1))
    inp.max_velocity = [float(x) for x in limits.v]
    inp.max_acceleration = [float(x) for x in limits.a]
    inp.max_jerk = [float(x) for x in limits.j]
    inp.synchronization = Synchronization.Time
    out = RuckigTrajectory(n)
    try:
        Ruckig(n).calculate(inp, out)
    except (RuckigError, ValueError) as exc:  # ValueError: a result code the binding lacks
        message = " ".join(str(exc).replace("[ruckig]", "").split())
        raise ProgramError(f"the {phase} is impossible (ruckig: {message})") from None
    return out


def broken_message(phase: str, lim: PhaseLimits) -> str:
    worst = max(
        ("velocity", lim.velocity, lim.velocity_joint),
        ("acceleration", lim.acceleration, lim.acceleration_joint),
        ("jerk", lim.jerk, lim.jerk_joint),
        key=lambda x: x[1],
    )
    if lim.position_excess > POSITION_LIMIT_SLACK:
        arm = lim.position_joint.split("/", 1)[0]
        return (
            f"the {phase} passes the position limits of {lim.position_joint} by "
            f"{lim.position_excess:.4g} (ruckig keeps no position limits): use a lower speed "
            f"scale (--speed-scale auto finds the largest that works), or give the {arm} arm a "
            f"home (--home-{arm} or [{arm}_arm] home) from which it can come to the path "
            "within them"
        )
    return (
        f"the {phase} would reach {worst[1]:.6f} x the {worst[0]} limit of {worst[2]}; no program "
        "written"
    )


def fastest_program(result: Any, arms: Any) -> Program | None:
    """The plan's program with the arms' homes at the largest speed scale <= 1 that keeps every
    limit (:func:`largest_speed_scale`), or None when no scale does."""
    try:
        return build_program(result, arms)
    except ProgramError:
        pass
    scale = largest_speed_scale(result, arms)
    if scale <= 0:
        return None
    return build_program(result, arms, speed_scale=scale)
