"""A program (:class:`Program`): its phases, evaluation at any time, the limits checked on the
exact motion (ruckig's segments, the process polynomial's extrema), and its exports (CSV,
ROS 2 ``JointTrajectory`` YAML per arm, the JSON summary)."""

from __future__ import annotations

import csv
import io
import itertools
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..basis import poly_range
from ..constants import POSITION_LIMIT_SLACK, RATE_LIMIT_SLACK
from ..dual_arm import JointRef
from ..exceptions import InputError, RedundantMBDError
from ..files import write_text_atomic
from ..jerk_segments import Segment, profile_segments, segment_extrema
from ..trajectory import Trajectory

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
        phase: Index into :data:`PHASES` of each sample, shape (K,): the process phase holds
            both its ends (the samples where the tool goes on and off), the run-up and the
            run-out the samples before and after.
        tool_on: Whether the tool is on: the samples of the process phase, (K,).
        q, qd, qdd: Joint positions, velocities, accelerations, shape (K, n_joints).
    """

    t: np.ndarray
    phase: np.ndarray
    tool_on: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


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
        run_up, run_out: Ruckig's trajectories of the two phases (``at_time(t)``, ``profiles``),
            or a :class:`Chain` of them through via configurations around an obstacle.
        source: The result file it came from, for ``program.json`` (set by the caller).
        path_length: The path's length (m) where the program knows its problem, else None.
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
    path_length: float | None = None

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
    def tcp_speed(self) -> float | None:
        """The tool's speed along the path while it is on, m/s (path length over the process's
        duration: constant, the path's points being evenly spaced), or None without the path."""
        return None if self.path_length is None else self.path_length / self.process_duration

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
        return phase_times(np.asarray(self.boundaries), rate)

    def sample(self, rate: float) -> ProgramSamples:
        """The program at ``rate`` Hz (see :meth:`times`)."""
        t = self.times(rate)
        q, qd, qdd = self.evaluate(t)
        _, t1, t2, _ = self.boundaries
        tool_on = (t >= t1) & (t <= t2)
        phase = np.where(t < t1, 0, np.where(tool_on, 1, 2))
        return ProgramSamples(t, phase, tool_on, q, qd, qdd)

    # --- limits ---------------------------------------------------------------------------------

    def limit_ratios(self) -> dict[str, PhaseLimits]:
        """The exact worst ratios to the limits of every phase (see :class:`PhaseLimits`)."""
        return {
            "run-up": self._ruckig_limits(self.run_up),
            "process": self._process_limits(),
            "run-out": self._ruckig_limits(self.run_out),
        }

    def _phase_limits(self, peaks: Peaks) -> PhaseLimits:
        return phase_limits(
            [f"{j.arm}/{j.name}" for j in self.joints],
            peaks,
            (self.velocity_limits, self.acceleration_limits, self.jerk_limits),
            self.lower,
            self.upper,
        )

    def _ruckig_limits(self, trajectory: Any) -> PhaseLimits:
        return self._phase_limits(ruckig_peaks(trajectory, len(self.joints)))

    def _process_limits(self) -> PhaseLimits:
        return self._phase_limits(polynomial_peaks(self.process.theta, self.process.duration))

    # --- writing --------------------------------------------------------------------------------

    def to_csv(self, file: str | Path, rate: float) -> ProgramSamples:
        """Write ``t [s], phase, tool_on`` then every joint's q, qd, qdd at ``rate`` Hz."""
        smp = self.sample(rate)
        write_samples_csv(
            file,
            self.joints,
            self.prismatic,
            smp,
            {"phase": [PHASES[k] for k in smp.phase], "tool_on": smp.tool_on.astype(int)},
        )
        return smp

    def ros2_messages(self, rate: float) -> dict[str, dict[str, Any]]:
        """One ``trajectory_msgs/msg/JointTrajectory`` per arm (``"tool"``, ``"workpiece"``) as
        plain data, shaped like ``ros2 topic echo`` prints it."""
        return ros2_messages(self.joints, self.sample(rate))

    def to_ros2_yaml(self, folder: str | Path, rate: float) -> list[Path]:
        """Write ``<folder>/<arm>_trajectory.yaml`` per arm (see :meth:`ros2_messages`)."""
        return write_ros2_yaml(self.ros2_messages(rate), folder)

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
            "tcp_speed": self.tcp_speed,
            "limits": {name: lim.to_dict() for name, lim in self.limit_ratios().items()},
            "home_start": by_arm(self.home_start),
            "home_end": by_arm(self.home_end),
            "jerk_limits": dict(zip(names, map(float, self.jerk_limits), strict=True)),
            "clearance": self.clearance,
            "vias": {
                "run-up": getattr(self.run_up, "vias", 0),
                "run-out": getattr(self.run_out, "vias", 0),
            },
        }


def phase_times(edges: np.ndarray, rate: float) -> np.ndarray:
    """Sample times at ``rate`` Hz within each phase between consecutive ``edges`` (s), every
    edge included (a phase's last interval can be shorter than ``1 / rate``; one closer than
    ``_MIN_SAMPLE_GAP`` to the phase's end is left out)."""
    if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
        raise InputError(f"rate must be a number > 0 Hz, got {rate!r}")
    parts = []
    for start, end in itertools.pairwise(edges):
        length = end - start
        grid = np.arange(math.ceil(length * rate - 1e-9)) / rate
        grid = grid[grid < length - _MIN_SAMPLE_GAP]
        parts.append(start + grid)
    parts.append(np.array([edges[-1]]))
    return np.concatenate(parts)


class Peaks(NamedTuple):
    """A motion's largest ``|velocity|``, ``|acceleration|``, ``|jerk|`` per joint and its
    position range (``lo``, ``hi``), each (n_joints,), on the exact motion."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def ruckig_peaks(trajectory: Any, n: int) -> Peaks:
    """:class:`Peaks` of a ruckig motion (or :class:`Chain`), segment by segment."""
    peaks = np.zeros((3, n))
    lo, hi = np.full(n, np.inf), np.full(n, -np.inf)
    for k in range(n):
        for seg in ruckig_segments(trajectory, k):
            v, a, p = segment_extrema(seg)
            peaks[0, k] = max(peaks[0, k], v)
            peaks[1, k] = max(peaks[1, k], a)
            if seg.duration > 0:
                peaks[2, k] = max(peaks[2, k], abs(seg.j))
            lo[k], hi[k] = min(lo[k], p[0]), max(hi[k], p[1])
    return Peaks(peaks[0], peaks[1], peaks[2], lo, hi)


def polynomial_peaks(theta: np.ndarray, duration: float) -> Peaks:
    """:class:`Peaks` of ``q(t) = p(t / duration) theta`` (monomial ``theta``, (n, d)), from
    the roots of the polynomial's derivatives."""
    lo, hi = poly_range(theta, 0)
    v, a, j = (
        np.maximum(np.abs(x), np.abs(y)) / duration**k
        for k, (x, y) in ((k, poly_range(theta, k)) for k in (1, 2, 3))
    )
    return Peaks(v, a, j, lo, hi)


def phase_limits(
    names: list[str],
    peaks: Peaks,
    rates: tuple[np.ndarray, np.ndarray, np.ndarray],
    lower: np.ndarray,
    upper: np.ndarray,
) -> PhaseLimits:
    """The :class:`PhaseLimits` of a motion's peaks against the velocity, acceleration and
    jerk limits (``rates``) and the position limits."""
    rv, ra, rj = (peak / limit for peak, limit in zip(peaks[:3], rates, strict=True))
    excess = np.maximum(lower - peaks.lo, peaks.hi - upper)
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


class Chain:
    """Ruckig motions one after the other, each from where the last one ended (a run-up or
    run-out through via configurations at rest: :mod:`.detour`); read like one (``duration``,
    ``at_time``)."""

    def __init__(self, parts: list[Any]) -> None:
        self.parts = list(parts)
        #: Start time of each part, and the end of the last.
        self.offsets = np.concatenate([[0.0], np.cumsum([float(p.duration) for p in parts])])

    @property
    def duration(self) -> float:
        return float(self.offsets[-1])

    @property
    def vias(self) -> int:
        """The via configurations it stops at."""
        return len(self.parts) - 1

    def at_time(self, t: float) -> tuple[Any, Any, Any]:
        k = int(np.clip(np.searchsorted(self.offsets, t, side="right") - 1, 0, len(self.parts) - 1))
        return self.parts[k].at_time(
            min(max(t - float(self.offsets[k]), 0.0), self.parts[k].duration)
        )


def ruckig_segments(trajectory: Any, dof: int) -> list[Segment]:
    """The constant-jerk segments of one joint of a single-section ruckig trajectory (or of each
    part of a :class:`Chain`, one after the other), in time order: its brake (or acceleration)
    pre-phase, then its seven-segment profile."""
    if isinstance(trajectory, Chain):
        return [
            replace(seg, t0=seg.t0 + float(offset))
            for offset, part in zip(trajectory.offsets[:-1], trajectory.parts, strict=True)
            for seg in ruckig_segments(part, dof)
        ]
    return profile_segments(trajectory, dof)


def write_samples_csv(
    file: str | Path,
    joints: tuple[JointRef, ...],
    prismatic: np.ndarray,
    samples: Any,
    labels: dict[str, Any],
) -> None:
    """Write ``t [s]``, the ``labels`` columns (name: one value per sample), then every joint's
    q, qd, qdd of ``samples`` (``t``, ``q``, ``qd``, ``qdd``) to ``file``, atomically."""
    names = [f"{j.arm}/{j.name}" for j in joints]
    units = {"q": ("rad", "m"), "qd": ("rad/s", "m/s"), "qdd": ("rad/s^2", "m/s^2")}
    header = ["t [s]", *labels] + [
        f"{n}/{k} [{units[k][int(lin)]}]"
        for k in ("q", "qd", "qdd")
        for n, lin in zip(names, prismatic, strict=True)
    ]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    values = np.column_stack([samples.q, samples.qd, samples.qdd])
    columns = list(labels.values())
    for k in range(len(samples.t)):
        writer.writerow(
            [repr(float(samples.t[k]))]
            + [column[k] for column in columns]
            + [repr(float(v)) for v in values[k]]
        )
    write_text_atomic(buf.getvalue(), file)


def ros2_messages(joints: tuple[JointRef, ...], samples: Any) -> dict[str, dict[str, Any]]:
    """One ``trajectory_msgs/msg/JointTrajectory`` per arm (``"workpiece"``, ``"tool"``) of
    ``samples`` (``t``, ``q``, ``qd``, ``qdd``) as plain data, shaped like ``ros2 topic echo``
    prints it."""
    out: dict[str, dict[str, Any]] = {}
    for arm in ("workpiece", "tool"):
        cols = [k for k, j in enumerate(joints) if j.arm == arm]
        points = []
        for k in range(len(samples.t)):
            sec, nanosec = ros_time(float(samples.t[k]))
            points.append(
                {
                    "positions": [float(v) for v in samples.q[k, cols]],
                    "velocities": [float(v) for v in samples.qd[k, cols]],
                    "accelerations": [float(v) for v in samples.qdd[k, cols]],
                    "effort": [],
                    "time_from_start": {"sec": sec, "nanosec": nanosec},
                }
            )
        out[arm] = {
            "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "joint_names": [joints[k].name for k in cols],
            "points": points,
        }
    return out


def write_ros2_yaml(messages: dict[str, dict[str, Any]], folder: str | Path) -> list[Path]:
    """Write ``<folder>/<arm>_trajectory.yaml`` per message of :func:`ros2_messages`."""
    import yaml

    folder = Path(folder)
    files = []
    for arm, message in messages.items():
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


def ros_time(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a ``builtin_interfaces/Duration``."""
    total = round(t * 1e9)
    return total // 1_000_000_000, total % 1_000_000_000
