"""Named numerical tolerances and defaults used across the library (SI units)."""

from __future__ import annotations

#: Schema tag written into every result file.
RESULT_SCHEMA = "redundant_mbd.result/1"

#: Default Cartesian tolerance, in metres (the paper's 5 mm).
DEFAULT_TOLERANCE = 5e-3

#: Relative slack allowed when re-verifying joint position limits (radians or metres).
POSITION_LIMIT_SLACK = 1e-9

#: Smallest standard deviation of the costs treated as non-zero in the softmax normalisation.
COST_STD_FLOOR = 1e-12

#: Damping of the min-norm (damped least squares) correction in the projection step, in m^2.
PROJECTION_DAMPING = 1e-8

#: Condition number of the basis fit above which :meth:`MinTimeProblem.fit_matrix` warns.
FIT_CONDITION_WARNING = 1e12

#: How many times the path points the dense re-check of a result uses.
DENSE_CHECK_FACTOR = 10

#: Default jerk limit of a joint: its acceleration limit built up in this time, s (so the default
#: jerk limit is 20 times the acceleration limit per second).
DEFAULT_JERK_RAMP_TIME = 0.05

#: Relative slack of a velocity, acceleration or jerk ratio to its limit in checks (rounding of
#: the time scaling: a ratio of 1 + 1e-9 is at the limit).
RATE_LIMIT_SLACK = 1e-9

#: Share of its velocity limit a joint may have at the ends of a plan with
#: ``reachable_from_rest`` (the cycle time of the programs measured best with 0.5: docs/program.md).
DEFAULT_REST_VELOCITY_FRACTION = 0.5
#: The same share with ``objective = "cycle"``, where the objective weighs the ends' speed against
#: ``t_f`` itself and the share only bounds it (fan-blade cycle measured best with 0.8:
#: docs/program.md).
CYCLE_REST_VELOCITY_FRACTION = 0.8

#: A recipe's TCP speed (``tcp_speed``) needs a path whose segments differ by at most this share
#: of their mean (the shipped paths: 3e-6).
EVEN_SPACING_TOLERANCE = 0.01

#: A scene's ``[problem] objective`` when it gives none: the program's cycle (run-up + t_f +
#: run-out), chosen by measurement (docs/program.md); ``"t_f"`` is the paper's problem and
#: ``MinTimeProblem``'s own default.
DEFAULT_SCENE_OBJECTIVE = "cycle"

#: What the solvers can minimise (``MinTimeProblem``'s ``objective``).
OBJECTIVES = ("t_f", "cycle")
