"""A ruckig motion of one joint as the constant-jerk segments it is made of, and the exact
extrema of a segment: what the program's limit checks (:mod:`redundant_mbd.program`) and the
cycle's position room (:mod:`redundant_mbd.cycle`) read. Ruckig's own ``position_extrema``
looks at the segments' ends only, and a position extremum where the velocity crosses zero
inside a segment is missed there."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Segment:
    """A constant-jerk piece of one joint's ruckig motion: start time and state, jerk, length."""

    t0: float
    duration: float
    p: float
    v: float
    a: float
    j: float


def profile_segments(trajectory: Any, dof: int) -> list[Segment]:
    """The constant-jerk segments of one joint of a single-section ruckig trajectory, in time
    order: its brake (or acceleration) pre-phase, then its seven-segment profile."""
    profile = trajectory.profiles[0][dof]
    segments = []
    t = 0.0
    for part in (profile.brake, profile, profile.accel):
        is_profile = part is profile
        for k in range(len(part.t)):
            if is_profile or part.t[k] > 0:
                segments.append(Segment(t, part.t[k], part.p[k], part.v[k], part.a[k], part.j[k]))
                t += part.t[k]
    return segments


def segment_extrema(seg: Segment) -> tuple[float, float, tuple[float, float]]:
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


def position_range(trajectory: Any, dof: int) -> tuple[float, float]:
    """The lowest and highest position of one joint of a single-section ruckig trajectory."""
    ranges = [segment_extrema(seg)[2] for seg in profile_segments(trajectory, dof)]
    return min(r[0] for r in ranges), max(r[1] for r in ranges)
