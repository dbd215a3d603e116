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

With collision checking, a run-up or run-out that ruckig's direct motion brings closer than the
clearance goes through via configurations at rest pushed clear of the obstacles (:mod:`.detour`).

The modules: :mod:`.model` (the program, its checks and exports), :mod:`.build` (from a plan),
:mod:`.detour` (around obstacles).
"""

from .build import MIN_SPEED_SCALE, build_program, fastest_program, largest_speed_scale
from .model import (
    PHASES,
    Chain,
    PhaseLimits,
    Program,
    ProgramError,
    ProgramSamples,
    ruckig_segments,
)

__all__ = [
    "MIN_SPEED_SCALE",
    "PHASES",
    "Chain",
    "PhaseLimits",
    "Program",
    "ProgramError",
    "ProgramSamples",
    "build_program",
    "fastest_program",
    "largest_speed_scale",
    "ruckig_segments",
]
