"""From a planned trajectory to a program a cell can run: run-up, process, run-out.

A plan moves at full constant path speed from its first sample to its last. A program adds what a
controller needs around it, for both arms together (one time-synchronised motion of every joint):

- **run-up**: from rest at a home configuration to the plan's start state ``(q(0), qd(0),
  qdd(0))``, time-optimal under the velocity, acceleration and jerk limits (ruckig);
- **process**: the plan itself, ``q(s)`` with ``s = (t - t_up) / T``; the tool is on;
- **run-out**: from the plan's end state ``(q(1), qd(1), qdd(1))`` back to rest at home.

Position, velocity and acceleration are continuous at both joins (ruckig reaches its target state
exactly); the jerk jumps there, within its limit. Every limit is checked on the exact motion
before anything is written: the ruckig phases segment by segment (constant jerk per segment,
interior extrema included), the process phase through the roots of its polynomial's
derivatives. A plan keeps its velocity and acceleration limits at the path points only; between
them the polynomial can pass them by a few parts per million, so the process duration ``T`` is
the plan's ``t_f`` stretched by the smallest factor that keeps them everywhere (the factor is
reported; 1 when the limits hold between the points). ``speed_scale`` slows the process further
(``T = t_f * stretch / speed_scale``).

A state reached at full speed is not always reachable from rest: a joint at its velocity limit
that decelerates at ``s = 0`` was faster just before. Ruckig refuses such a target; a start state
that cannot be stopped without passing a limit it does not refuse (it brakes and overshoots).
Both are caught here with one line that names the joint and the fix: a lower ``speed_scale``,
larger jerk limits, or a plan solved with ``[problem] reachable_from_rest = true``.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .basis import poly_range
from .constants import POSITION_LIMIT_SLACK, RATE_LIMIT_SLACK
from .dual_arm import DualArm, JointRef
from .exceptions import InputError, RedundantMBDError
from .results import write_text_atomic
from .trajectory import Trajectory

#: Names of the three phases, in order.
PHASES = ("run-up", "process", "run-out")

#: A phase's last regular sample closer than this to its end (s) is replaced by the end itself.
_MIN_SAMPLE_GAP = 1e-6


class ProgramError(RedundantMBDError):
    """A program cannot be built within the limits (the message says which joint and the fix)."""


@dataclass(frozen=True)
class PhaseLimits:
    """The worst ratios of one phase's exact motion to the limits.

    Attributes:
        velocity, acceleration, jerk: Largest ``|value| / limit`` over the phase's joints.
        velocity_joint, acceleration_joint, jerk_joint: The joint of each (``arm/name``).
        position_excess: Largest excess over a position limit (rad or m; <= 0: within).
        position_joint: Its joint.
    """

    velocity: float
    acceleration: float
    jerk: float
    velocity_joint: str
    acceleration_joint: str
    jerk_joint: str
    position_excess: float
    position_joint: str

    @property
    def within(self) -> bool:
        """Every ratio <= 1 (up to rounding) and every position within its limits."""
        return (
            max(self.velocity, self.acceleration, self.jerk) <= 1.0 + RATE_LIMIT_SLACK
            and self.position_excess <= POSITION_LIMIT_SLACK
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "velocity": self.velocity,
            "velocity_joint": self.velocity_joint,
            "acceleration": self.acceleration,
            "acceleration_joint": self.acceleration_joint,
            "jerk": self.jerk,
            "jerk_joint": self.jerk_joint,
            "position_excess": self.position_excess,
            "position_joint": self.position_joint,
        }


@dataclass(frozen=True)
class ProgramSamples:
    """A program sampled for a controller.

    Attributes:
        t: Times, s, shape (K,), strictly increasing; every phase boundary is a sample.
        phase: Index into :data:`PHASES` of each sample, shape (K,) (a boundary belongs to the
            phase it starts, the last sample to the run-out).
        tool_on: Whether the tool is on (the process phase, both its ends included), (K,).
        q, qd, qdd: Joint positions, velocities, accelerations, shape (K, n_joints).
    """

    t: np.ndarray
    phase: np.ndarray
    tool_on: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@dataclass(frozen=True)
class _Segment:
    """A constant-jerk piece of one joint's ruckig motion: start time and state, jerk, length."""

    t0: float
    duration: float
    p: float
    v: float
    a: float
    j: float


@dataclass
class Program:
    """Run-up, process and run-out of both arms (see the module docstring).

    Build it with :func:`build_program`. Joint order is the plan's, ``[workpiece..., tool...]``.

    Attributes:
        joints: The joints.
        process: The process phase as a trajectory of duration ``T`` (s).
        plan_duration: The plan's ``t_f``, s.
        speed_scale: The requested path-speed factor (<= 1 slows the process down).
        stretch: The factor on ``t_f`` that keeps every limit between the path points too (>= 1).
        home_start, home_end: Rest configurations at the start and the end, (n_joints,).
        velocity_limits, acceleration_limits, jerk_limits, lower, upper: The limits, (n_joints,).
        prismatic: Which joints are prismatic (units m instead of rad), (n_joints,).
        run_up, run_out: Ruckig's trajectories of the two phases (``at_time(t)``, ``profiles``).
        source: The result file it came from, for ``program.json`` (set by the caller).
    """

    joints: tuple[JointRef, ...]
    process: Trajectory
    plan_duration: float
    speed_scale: float
    stretch: float
    home_start: np.ndarray
    home_end: np.ndarray
    velocity_limits: np.ndarray
    acceleration_limits: np.ndarray
    jerk_limits: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    prismatic: np.ndarray
    run_up: Any = field(repr=False)  # ruckig.Trajectory
    run_out: Any = field(repr=False)
    source: str = ""
    #: With a scene's ``[collision]`` table: the smallest checked-pair distance (m) in the
    #: run-up and the run-out (each at least the clearance); None without one.
    clearance: dict[str, float] | None = None

    # --- timing ---------------------------------------------------------------------------------

    @property
    def run_up_duration(self) -> float:
        return float(self.run_up.duration)

    @property
    def process_duration(self) -> float:
        return float(self.process.duration)

    @property
    def run_out_duration(self) -> float:
        return float(self.run_out.duration)

    @property
    def duration(self) -> float:
        """The cycle time, s (a program replays like a trajectory of this duration)."""
        return self.cycle_time

    @property
    def cycle_time(self) -> float:
        """Run-up + process + run-out, s: what the cell pays per part."""
        return self.run_up_duration + self.process_duration + self.run_out_duration

    @property
    def tool_on(self) -> tuple[float, float]:
        """The interval (s) during which the tool is on: the process phase."""
        return self.run_up_duration, self.run_up_duration + self.process_duration

    @property
    def boundaries(self) -> tuple[float, float, float, float]:
        """Start and end of the phases: ``0, t_up, t_up + T, cycle``."""
        a, b = self.tool_on
        return 0.0, a, b, self.cycle_time

    # --- evaluation -----------------------------------------------------------------------------

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at ``times`` (s), each (len(times), n)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        n = len(self.joints)
        q, qd, qdd = (np.empty((len(times), n)) for _ in range(3))
        _, t1, t2, _ = self.boundaries
        up, out = times < t1, times > t2
        mid = ~up & ~out
        for k in np.flatnonzero(up):
            q[k], qd[k], qdd[k] = self.run_up.at_time(max(float(times[k]), 0.0))
        for k in np.flatnonzero(out):
            t = min(float(times[k]) - t2, self.run_out_duration)
            q[k], qd[k], qdd[k] = self.run_out.at_time(t)
        if mid.any():
            q[mid], qd[mid], qdd[mid] = self.process.sample(times[mid] - t1)
        return q, qd, qdd

    def times(self, rate: float) -> np.ndarray:
        """Sample times at ``rate`` Hz within each phase, every phase boundary included (so a
        phase's last interval can be shorter than ``1 / rate``)."""
        if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
            raise InputError(f"rate must be a number > 0 Hz, got {rate!r}")
        edges = self.boundaries
        parts = []
        for start, end in itertools.pairwise(edges):
            length = end - start
            grid = np.arange(math.ceil(length * rate - 1e-9)) / rate
            grid = grid[grid < length - _MIN_SAMPLE_GAP]
            parts.append(start + grid)
        parts.append(np.array([edges[-1]]))
        return np.concatenate(parts)

    def sample(self, rate: float) -> ProgramSamples:
        """The program at ``rate`` Hz (see :meth:`times`)."""
        t = self.times(rate)
        q, qd, qdd = self.evaluate(t)
        _, t1, t2, _ = self.boundaries
        phase = np.where(t < t1, 0, np.where(t < t2, 1, 2))
        phase[-1] = 2
        tool_on = (t >= t1) & (t <= t2)
        return ProgramSamples(t, phase, tool_on, q, qd, qdd)

    # --- limits ---------------------------------------------------------------------------------

    def limit_ratios(self) -> dict[str, PhaseLimits]:
        """The exact worst ratios to the limits of every phase (see :class:`PhaseLimits`)."""
        return {
            "run-up": self._ruckig_limits(self.run_up),
            "process": self._process_limits(),
            "run-out": self._ruckig_limits(self.run_out),
        }

    def _phase_limits(
        self,
        peak_v: np.ndarray,
        peak_a: np.ndarray,
        peak_j: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> PhaseLimits:
        names = [f"{j.arm}/{j.name}" for j in self.joints]
        rv, ra, rj = (
            peak_v / self.velocity_limits,
            peak_a / self.acceleration_limits,
            peak_j / self.jerk_limits,
        )
        excess = np.maximum(self.lower - lo, hi - self.upper)
        return PhaseLimits(
            velocity=float(rv.max()),
            acceleration=float(ra.max()),
            jerk=float(rj.max()),
            velocity_joint=names[int(np.argmax(rv))],
            acceleration_joint=names[int(np.argmax(ra))],
            jerk_joint=names[int(np.argmax(rj))],
            position_excess=float(excess.max()),
            position_joint=names[int(np.argmax(excess))],
        )

    def _ruckig_limits(self, trajectory: Any) -> PhaseLimits:
        n = len(self.joints)
        peaks = np.zeros((3, n))
        lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
        for k in range(n):
            for seg in ruckig_segments(trajectory, k):
                v, a, p = _segment_extrema(seg)
                peaks[0, k] = max(peaks[0, k], v)
                peaks[1, k] = max(peaks[1, k], a)
                if seg.duration > 0:
                    peaks[2, k] = max(peaks[2, k], abs(seg.j))
                lo[k], hi[k] = min(lo[k], p[0]), max(hi[k], p[1])
        return self._phase_limits(peaks[0], peaks[1], peaks[2], lo, hi)

    def _process_limits(self) -> PhaseLimits:
        theta, T = self.process.theta, self.process.duration
        lo, hi = poly_range(theta, 0)
        peaks = [
            np.maximum(np.abs(a), np.abs(b)) for a, b in (poly_range(theta, k) for k in (1, 2, 3))
        ]
        return self._phase_limits(peaks[0] / T, peaks[1] / T**2, peaks[2] / T**3, lo, hi)

    # --- writing --------------------------------------------------------------------------------

    def to_csv(self, file: str | Path, rate: float) -> ProgramSamples:
        """Write ``t [s], phase, tool_on`` then every joint's q, qd, qdd at ``rate`` Hz."""
        smp = self.sample(rate)
        names = [f"{j.arm}/{j.name}" for j in self.joints]
        units = {"q": ("rad", "m"), "qd": ("rad/s", "m/s"), "qdd": ("rad/s^2", "m/s^2")}
        header = ["t [s]", "phase", "tool_on"] + [
            f"{n}/{k} [{units[k][int(lin)]}]"
            for k in ("q", "qd", "qdd")
            for n, lin in zip(names, self.prismatic, strict=True)
        ]
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(header)
        values = np.column_stack([smp.q, smp.qd, smp.qdd])
        for k in range(len(smp.t)):
            writer.writerow(
                [repr(float(smp.t[k])), PHASES[smp.phase[k]], int(smp.tool_on[k])]
                + [repr(float(v)) for v in values[k]]
            )
        write_text_atomic(buf.getvalue(), file)
        return smp

    def ros2_messages(self, rate: float) -> dict[str, dict[str, Any]]:
        """One ``trajectory_msgs/msg/JointTrajectory`` per arm (``"tool"``, ``"workpiece"``) as
        plain data, shaped like ``ros2 topic echo`` prints it."""
        smp = self.sample(rate)
        out: dict[str, dict[str, Any]] = {}
        for arm in ("workpiece", "tool"):
            cols = [k for k, j in enumerate(self.joints) if j.arm == arm]
            points = []
            for k in range(len(smp.t)):
                sec, nanosec = _ros_time(float(smp.t[k]))
                points.append(
                    {
                        "positions": [float(v) for v in smp.q[k, cols]],
                        "velocities": [float(v) for v in smp.qd[k, cols]],
                        "accelerations": [float(v) for v in smp.qdd[k, cols]],
                        "effort": [],
                        "time_from_start": {"sec": sec, "nanosec": nanosec},
                    }
                )
            out[arm] = {
                "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                "joint_names": [self.joints[k].name for k in cols],
                "points": points,
            }
        return out

    def to_ros2_yaml(self, folder: str | Path, rate: float) -> list[Path]:
        """Write ``<folder>/<arm>_trajectory.yaml`` per arm (see :meth:`ros2_messages`)."""
        import yaml

        folder = Path(folder)
        files = []
        for arm, message in self.ros2_messages(rate).items():
            file = folder / f"{arm}_trajectory.yaml"
            text = yaml.dump(  # libyaml's emitter where PyYAML has it (ten times faster)
                message,
                Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper),
                sort_keys=False,
                default_flow_style=False,
            )
            write_text_atomic(text, file)
            files.append(file)
        return files

    def summary(self) -> dict[str, Any]:
        """The program's facts for ``program.json``."""
        names = [f"{j.arm}/{j.name}" for j in self.joints]

        def by_arm(q: np.ndarray) -> dict[str, dict[str, float]]:
            return {
                arm: {
                    n.split("/", 1)[1]: float(v)
                    for n, v in zip(names, q, strict=True)
                    if n.startswith(arm + "/")
                }
                for arm in ("workpiece", "tool")
            }

        on = self.tool_on
        return {
            "schema": "redundant_mbd.program/1",
            "source": self.source,
            "durations": {
                "run-up": self.run_up_duration,
                "process": self.process_duration,
                "run-out": self.run_out_duration,
            },
            "cycle_time": self.cycle_time,
            "tool_on": [on[0], on[1]],
            "plan_t_f": self.plan_duration,
            "speed_scale": self.speed_scale,
            "stretch": self.stretch,
            "limits": {name: lim.to_dict() for name, lim in self.limit_ratios().items()},
            "home_start": by_arm(self.home_start),
            "home_end": by_arm(self.home_end),
            "jerk_limits": dict(zip(names, map(float, self.jerk_limits), strict=True)),
            "clearance": self.clearance,
        }


# --- building -----------------------------------------------------------------------------------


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
    limits = _Limits(dual)
    theta, t_f = trajectory.theta, trajectory.duration
    stretch = _stretch(theta, t_f, limits, speed_scale)
    T = t_f * stretch / speed_scale
    process = Trajectory(theta, T, trajectory.joints)
    q, qd, qdd = process.sample(np.array([0.0, T]))
    starts = _home(dual, home_tool, home_workpiece, q[0])
    ends = _home(dual, home_tool, home_workpiece, q[1])
    _check_reachable(qd[0], qdd[0], limits, theta, t_f * stretch, "start")
    _check_reachable(qd[1], qdd[1], limits, theta, t_f * stretch, "end")
    zero = np.zeros(len(q[0]))
    run_up = _ruckig(starts, zero, zero, q[0], qd[0], qdd[0], limits, "run-up")
    run_out = _ruckig(q[1], qd[1], qdd[1], ends, zero, zero, limits, "run-out")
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
            raise ProgramError(_broken(phase, lim))
    from .problem import MinTimeProblem

    # a Scene or a problem: its collision model, if any (a DualArm has none)
    problem = arms if isinstance(arms, MinTimeProblem) else getattr(arms, "problem", None)
    collision = None if problem is None else problem.collision
    if collision is not None:
        program.clearance = {
            phase: _phase_clearance(program, collision, phase) for phase in ("run-up", "run-out")
        }
    return program


#: Largest joint motion between two configurations of a run-up's or run-out's collision check,
#: rad (or m): about 2 mm at the tool of a 1 m arm.
CLEARANCE_STEP = 2e-3


def _phase_clearance(program: Program, collision: Any, phase: str) -> float:
    """The smallest distance of any checked pair over a ruckig phase (the process phase is the
    plan, checked by its own verification), sampled so that no joint moves more than
    :data:`CLEARANCE_STEP` between samples; a phase closer than the clearance is an error."""
    t0, t1 = (0.0, program.run_up_duration) if phase == "run-up" else program.boundaries[2:]
    count = max(2, math.ceil((t1 - t0) * float(program.velocity_limits.max()) / CLEARANCE_STEP) + 1)
    times = np.linspace(t0, t1, count)
    q = program.evaluate(times)[0]
    profile = collision.profile(q, cap=collision.clearance + 1.0)
    k = profile.worst
    distance = float(profile.distance[k])
    if distance < collision.clearance:
        a, b = collision.pair_names(int(profile.pair[k]))
        where = (
            f"within {1e3 * distance:.1f} mm of"
            if distance >= 0
            else f"{-1e3 * distance:.1f} mm into"
        )
        raise ProgramError(
            f"the {phase} brings {a} {where} {b} at t = "
            f"{times[k]:.3f} s (clearance {1e3 * collision.clearance:g} mm; ruckig does not avoid "
            "collisions): give the arms homes (--home-tool / --home-workpiece or the arms' home "
            "keys) from which they come to the path clear of each other"
        )
    return distance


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


class _Limits:
    def __init__(self, dual: DualArm) -> None:
        self.v, self.a, self.j = dual.velocity_limits, dual.acceleration_limits, dual.jerk_limits
        self.lower, self.upper = dual.lower, dual.upper
        self.names = dual.joint_names


def _stretch(theta: np.ndarray, t_f: float, limits: _Limits, scale: float) -> float:
    """The smallest factor (>= 1) on ``t_f / scale`` that keeps the velocity, acceleration and
    jerk limits on the whole polynomial, not only at the path points. A plan passes its limits
    between the points by parts per million at most; one that needs more than ``PLAN_EXCESS``
    (a plan that ignores jerk, or one solved for other limits) is refused with the speed scale
    that would do."""
    peaks = [np.max(np.abs(poly_range(theta, k)), axis=0) for k in (1, 2, 3)]
    kinds = (("velocity", limits.v), ("acceleration", limits.a), ("jerk", limits.j))
    factor = 1.0
    for power, (peak, (kind, limit)) in enumerate(zip(peaks, kinds, strict=True), start=1):
        value = peak * (scale / t_f) ** power  # at the requested speed
        ratio = value / limit
        k = int(np.argmax(ratio))
        if ratio[k] > 1.0 + PLAN_EXCESS:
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
    qd: np.ndarray, qdd: np.ndarray, limits: _Limits, theta: np.ndarray, t_f: float, end: str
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


def _rest_ratio(qd: np.ndarray, qdd: np.ndarray, limits: _Limits, end: str) -> np.ndarray:
    """Per joint, the velocity passed on the way from rest into the state (``end`` "start") or
    from it to rest ("end"), over the velocity limit."""
    sign = -1.0 if end == "start" else 1.0
    worse = sign * qd * qdd > 0
    return (np.abs(qd) + np.where(worse, qdd**2 / (2.0 * limits.j), 0.0)) / limits.v


def _largest_scale(theta: np.ndarray, t_f: float, limits: _Limits, end: str) -> float:
    """The largest path-speed factor ``F`` in (0, 1] at which the state at ``end`` (at the
    duration ``t_f / F``) is reachable from rest (bisection: the velocity passed grows with F)."""
    from .basis import MonomialBasis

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
    limits = _Limits(dual)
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


def _home(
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


def _ruckig(
    p0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    p1: np.ndarray,
    v1: np.ndarray,
    a1: np.ndarray,
    limits: _Limits,
    phase: str,
) -> Any:
    """Ruckig's time-optimal, time-synchronised motion from one state to the other."""
    from ruckig import InputParameter, Ruckig, RuckigError, Synchronization
    from ruckig import Trajectory as RuckigTrajectory

    n = len(p0)
    inp = InputParameter(n)
    inp.current_position, inp.current_velocity, inp.current_acceleration = (
        [float(x) for x in arr] for arr in (p0, v0, a0)
    )
    inp.target_position, inp.target_velocity, inp.target_acceleration = (
        [float(x) for x in arr] for arr in (p1, v1, a1)
    )
    inp.max_velocity = [float(x) for x in limits.v]
    inp.max_acceleration = [float(x) for x in limits.a]
    inp.max_jerk = [float(x) for x in limits.j]
    inp.synchronization = Synchronization.Time
    out = RuckigTrajectory(n)
    try:
        Ruckig(n).calculate(inp, out)
    except RuckigError as exc:
        message = " ".join(str(exc).replace("[ruckig]", "").split())
        raise ProgramError(f"the {phase} is impossible (ruckig: {message})") from None
    return out


def _broken(phase: str, lim: PhaseLimits) -> str:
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


# --- exact extrema ------------------------------------------------------------------------------


def ruckig_segments(trajectory: Any, dof: int) -> list[_Segment]:
    """The constant-jerk segments of one joint of a single-section ruckig trajectory, in time
    order: its brake (or acceleration) pre-phase, then its seven-segment profile."""
    profile = trajectory.profiles[0][dof]
    segments = []
    t = 0.0
    brake = profile.brake
    for k in range(len(brake.t)):
        if brake.t[k] > 0:
            segments.append(_Segment(t, brake.t[k], brake.p[k], brake.v[k], brake.a[k], brake.j[k]))
            t += brake.t[k]
    for k in range(len(profile.t)):
        segments.append(
            _Segment(t, profile.t[k], profile.p[k], profile.v[k], profile.a[k], profile.j[k])
        )
        t += profile.t[k]
    accel = profile.accel
    for k in range(len(accel.t)):
        if accel.t[k] > 0:
            segments.append(_Segment(t, accel.t[k], accel.p[k], accel.v[k], accel.a[k], accel.j[k]))
            t += accel.t[k]
    return segments


def _segment_extrema(seg: _Segment) -> tuple[float, float, tuple[float, float]]:
    """Largest ``|v|``, largest ``|a|`` and the position range over one segment."""
    T, p, v, a, j = seg.duration, seg.p, seg.v, seg.a, seg.j

    def vel(t: float) -> float:
        return v + a * t + 0.5 * j * t * t

    def pos(t: float) -> float:
        return p + v * t + 0.5 * a * t * t + j * t**3 / 6.0

    times = [0.0, T]
    if j != 0 and 0 < -a / j < T:
        times.append(-a / j)
    peak_v = max(abs(vel(t)) for t in times)
    peak_a = max(abs(a), abs(a + j * T))
    # Position extrema where v(t) = 0.
    cand = [0.0, T]
    if j != 0 or a != 0:
        roots = np.roots(np.trim_zeros(np.array([0.5 * j, a, v]), "f"))
        cand += [float(r.real) for r in roots if abs(r.imag) < 1e-9 and 0 < r.real < T]
    ps = [pos(t) for t in cand]
    return peak_v, peak_a, (min(ps), max(ps))


def _ros_time(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ``builtin_interfaces/Duration``."""
    total = round(t * 1e9)
    return total // 1_000_000_000, total % 1_000_000_000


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
