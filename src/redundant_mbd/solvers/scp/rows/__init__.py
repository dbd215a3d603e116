"""The subproblem's row kinds, one builder each (pink's ``Limit.compute_qp_inequalities`` is the
model): the time scaling (:mod:`.velocity`, :mod:`.acceleration`, :mod:`.jerk`), the joint
positions (:mod:`.position`), the Cartesian error cones (:mod:`.error`), the tool-axis angle cones
(:mod:`.angle`) and the clearance of the checked pairs (:mod:`.clearance`).

The variables are ``x = (dc, t, slacks)``: the step of the Bernstein control points ``dc``
(n_joints x n_coeffs, flattened joint-major), ``t = t_f`` and, in an elastic subproblem, one
slack per error cone, angle cone and contact. A linear kind (:class:`~.linear.LinearKind`) holds
one candidate row per joint and path point; the other builders add their selected rows to a
:class:`~redundant_mbd.solvers.scp.conic.Rows` directly.
"""

from .acceleration import acceleration_kinds
from .angle import angle_cones
from .clearance import clearance_rows
from .end_times import EndTimeRows, end_time_model, end_time_rows
from .error import error_cones
from .jerk import jerk_kinds
from .linear import LinearKind, linear_rows
from .position import position_kinds
from .velocity import velocity_kinds

__all__ = [
    "EndTimeRows",
    "LinearKind",
    "acceleration_kinds",
    "angle_cones",
    "clearance_rows",
    "end_time_model",
    "end_time_rows",
    "error_cones",
    "jerk_kinds",
    "linear_rows",
    "position_kinds",
    "velocity_kinds",
]
