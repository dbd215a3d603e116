"""A whole job as one program (:class:`JobProgram`): run-up, stroke, transition, stroke, ...,
run-out, one motion of every joint of both arms; evaluated at any time, its limits checked on
the exact motion, written as ``program.csv``, ROS 2 ``JointTrajectory`` YAML per arm and the
facts of ``job.json``."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..program.model import (
    PhaseLimits,
    phase_limits,
    phase_times,
    polynomial_peaks,
    ros2_messages,
    ruckig_peaks,
    write_ros2_yaml,
    write_samples_csv,
)
from ..trajectory import Trajectory

#: Phase kinds, as ``program.csv`` writes them.
KINDS = ("run-up", "stroke", "transition", "run-out")


@dataclass(frozen=True)
class Phase:
    """One phase of a job's program.

    Attributes:
        kind: One of :data:`KINDS`.
        stroke: The stroke sprayed (``stroke``), the one it leads to (``run-up``,
            ``transition``) or the last one (``run-out``): its index in the job file.
        start: When it starts, s from the program's start.
        motion: A :class:`~redundant_mbd.trajectory.Trajectory` (a stroke), or ruckig's motion
            (``duration``, ``at_time``; a :class:`~redundant_mbd.program.Chain` through vias).
        clearance: Its smallest checked-pair distance on the exact motion's samples, m (None
            without collision checking).
        vias: Via configurations at rest it goes through (0: direct).
    """

    kind: str
    stroke: int
    start: float
    motion: Any
    clearance: float | None = None
    vias: int = 0

    @property
    def duration(self) -> float:
        return float(self.motion.duration)

    @property
    def end(self) -> float:
        return self.start + self.duration

    @property
    def tool_on(self) -> bool:
        return self.kind == "stroke"

    def evaluate(self, local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd at times ``local`` (s from the phase's start), each (len, n)."""
        if isinstance(self.motion, Trajectory):
            return self.motion.sample(local)
        rows = [self.motion.at_time(min(max(float(t), 0.0), self.duration)) for t in local]
        q, qd, qdd = (np.array([r[i] for r in rows], dtype=float) for i in range(3))
        return q, qd, qdd

    def at_time(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One state, like a ruckig motion (the clearance sampler reads phases this way)."""
        q, qd, qdd = self.evaluate(np.array([t]))
        return q[0], qd[0], qdd[0]


@dataclass(frozen=True)
class JobSamples:
    """A job's program sampled for a controller: times (K,), the phase index of each sample
    (into :attr:`JobProgram.phases`; a boundary sample belongs to the stroke it starts or ends,
    else to the phase it starts), the tool on (the samples of strokes, both ends included),
    and q, qd, qdd (K, n)."""

    t: np.ndarray
    phase: np.ndarray
    tool_on: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@dataclass
class JobProgram:
    """Every phase of a job, one after the other (see the module).

    Attributes:
        joints: The joints, ``[workpiece..., tool...]``.
        prismatic: Which are prismatic (m instead of rad), (n,).
        limits: The joints' limits (:class:`~redundant_mbd.program.build.JointLimits`).
        phases: The phases in time order, each starting where the last ended.
    """

    joints: tuple[Any, ...]
    prismatic: np.ndarray
    limits: Any
    phases: list[Phase]

    @property
    def duration(self) -> float:
        return self.cycle_time

    @property
    def cycle_time(self) -> float:
        return self.phases[-1].end

    @property
    def tool_on_time(self) -> float:
        return sum(p.duration for p in self.phases if p.tool_on)

    def kind_time(self, kind: str) -> float:
        return sum(p.duration for p in self.phases if p.kind == kind)

    @property
    def boundaries(self) -> np.ndarray:
        return np.array([p.start for p in self.phases] + [self.cycle_time])

    def tool_intervals(self) -> list[tuple[float, float]]:
        return [(p.start, p.end) for p in self.phases if p.tool_on]

    def is_tool_on(self, times: np.ndarray) -> np.ndarray:
        """Whether the tool is on at each time (a stroke's both ends included)."""
        times = np.asarray(times, dtype=float)
        on = np.zeros(times.shape, dtype=bool)
        for a, b in self.tool_intervals():
            on |= (times >= a) & (times <= b)
        return on

    def phase_at(self, times: np.ndarray) -> np.ndarray:
        """The phase index of each time: a stroke's ends are the stroke's, other boundaries the
        phase they start (the program's end: the last phase)."""
        times = np.asarray(times, dtype=float)
        index = np.searchsorted(self.boundaries, times, side="right") - 1
        index = np.clip(index, 0, len(self.phases) - 1)
        for k, p in enumerate(self.phases):
            if p.tool_on:
                index[(times >= p.start) & (times <= p.end)] = k
        return index

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, qd, qdd at ``times`` (s), each (len(times), n)."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        n = len(self.joints)
        q, qd, qdd = (np.empty((len(times), n)) for _ in range(3))
        index = self.phase_at(times)
        for k in np.unique(index):
            mask = index == k
            phase = self.phases[int(k)]
            q[mask], qd[mask], qdd[mask] = phase.evaluate(times[mask] - phase.start)
        return q, qd, qdd

    def times(self, rate: float) -> np.ndarray:
        """Sample times at ``rate`` Hz within each phase, every phase boundary included."""
        return phase_times(self.boundaries, rate)

    def sample(self, rate: float) -> JobSamples:
        t = self.times(rate)
        q, qd, qdd = self.evaluate(t)
        return JobSamples(t, self.phase_at(t), self.is_tool_on(t), q, qd, qdd)

    # --- limits ---------------------------------------------------------------------------------

    def limit_ratios(self) -> list[PhaseLimits]:
        """Each phase's exact worst ratios to the limits (strokes from their polynomial's
        extrema, the others segment by segment)."""
        names = [f"{j.arm}/{j.name}" for j in self.joints]
        lim = self.limits
        out = []
        for p in self.phases:
            if isinstance(p.motion, Trajectory):
                peaks = polynomial_peaks(p.motion.theta, p.motion.duration)
            else:
                peaks = ruckig_peaks(p.motion, len(self.joints))
            out.append(phase_limits(names, peaks, (lim.v, lim.a, lim.j), lim.lower, lim.upper))
        return out

    def joins(self) -> float:
        """The largest jump of q, qd or qdd where one phase ends and the next starts (each
        relative to its limit; 0 for a continuous motion)."""
        lim = self.limits
        worst = 0.0
        for a, b in itertools.pairwise(self.phases):
            end = a.evaluate(np.array([a.duration]))
            start = b.evaluate(np.array([0.0]))
            for x, y, scale in zip(end, start, (1.0, lim.v, lim.a), strict=True):
                worst = max(worst, float(np.max(np.abs(x[0] - y[0]) / scale)))
        return worst

    # --- writing --------------------------------------------------------------------------------

    def to_csv(self, file: str | Path, rate: float) -> JobSamples:
        """Write ``t [s], stroke, phase, tool_on`` then every joint's q, qd, qdd at ``rate``
        Hz (``stroke``: the stroke's index in the job file)."""
        smp = self.sample(rate)
        write_samples_csv(
            file,
            self.joints,
            self.prismatic,
            smp,
            {
                "stroke": [self.phases[k].stroke for k in smp.phase],
                "phase": [self.phases[k].kind for k in smp.phase],
                "tool_on": smp.tool_on.astype(int),
            },
        )
        return smp

    def to_ros2_yaml(self, folder: str | Path, rate: float) -> list[Path]:
        """``<folder>/<arm>_trajectory.yaml`` per arm, sampled at ``rate`` Hz."""
        return write_ros2_yaml(ros2_messages(self.joints, self.sample(rate)), folder)
