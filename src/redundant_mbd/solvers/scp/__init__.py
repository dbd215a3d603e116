"""Sequential convex programming (``scp``): a trust-region sequence of second-order cone programs.

The variables of each subproblem are the Bernstein control points ``c`` (n_joints x n_coeffs, rad
or m) of the joint trajectories, as a step ``dc`` from the current iterate, and ``t = t_f``:

- velocity ``vl_j t <= B1_i c_j <= vu_j t``: linear and exact;
- acceleration ``al_j t^2 <= B2_i c_j <= au_j t^2``, with ``t^2`` replaced by its tangent
  ``2 t_k t - t_k^2`` at the current ``t_k``: linear and conservative (``t^2`` is convex, so the
  tangent lies below it and every solution of the model meets the true limits);
- position limits ``lower_j <= B0_i c_j <= upper_j`` at the path points: linear and exact;
- the Cartesian error at each point, ``||k(q_i) - chi_i + J_i dq_i|| <= (1 - margin) eps +
  eps s_i``, linearised with the relative Jacobian: one second-order cone per point;
- with an orientation task, the tool axis's part across the normal, ``u_i = (I - n_i n_i^T) a``
  (its length the sine of their angle), in a cone: ``||u_i + (I - n_i n_i^T) (da/dq) dq_i|| <=
  sin((1 - margin) tol) + ...`` with the exact ``da/dq_j = w_j x a`` of the chain
  (:meth:`DualChain.relative_axis_jacobian_cm`).
- with collision checking, ``d + n . (J_2(p_2) - J_1(p_1)) dq_i >= clearance + margin * unit``
  for every checked pair near the clearance at the linearised samples, from coal's witness points
  ``p_1, p_2`` and normal ``n`` (TrajOpt's linearised signed distance); a step is judged on the
  exact distances at every path point and on the re-verification's dense grid around close
  minima; with ``collision_first`` the problem is solved without collisions first.

A box of half-width ``Delta`` on ``dc`` is the trust region (:class:`~.run.Run`). From a feasible
iterate the subproblem is hard (error and angle cones at the stage's level ``1 - margin``, objective
``t``) and a step is taken when its true trajectory, on every path point, still meets the real
tolerances and is faster; the box then grows by ``expand``, else it shrinks by ``shrink``. The
objective also holds a small proximal term ``(proximal_weight t_k / 2) ||dc||^2``: of the many
steps that reach nearly the same ``t`` it picks the shortest. From an infeasible iterate a
feasibility phase runs first: one slack per tolerance (error, angle, clearance), the largest
excess of its rows over their level, and the objective is their sum with
``feasibility_time_weight * t / t_0`` as a tie-break (IPOPT's restoration phase; TrajOpt,
Schulman et al. 2014, reference code ``joschu/trajopt``, ``sco/optimizers.cpp``, for the
penalty); a step is judged by the same measure on every path point (ratio test against
``accept_ratio``), and the subproblem always holds the rows that set the iterate's own merit (the
worst point of each tolerance, the rate rows that set ``t_k``), so its value at zero step is the
true merit. A hard subproblem without a solution from a feasible iterate is solved again elastic
with the exact penalty ``t + penalty * violation``. The margins run in
stages (``margins``): room for the linearisation error, large first, small at the end. A
rejected step from a feasible iterate (mostly: its trajectory left the tolerances) is restored
(``restorations``): the subproblem linearised again at that trajectory and solved there in a
smaller box, until a trajectory meets the tolerances; it is taken when that one is also
faster. Optionally a rejected step gets second-order corrections (``corrections``: the
subproblem solved again with its residuals shifted by what the step's true trajectory showed).

A subproblem holds only the rows that matter (on every ``stride``-th path point): each row kind's
local maxima within ``screen`` of its limit, the rows the last solution held active, and the rows
a rejected step's true trajectory violated at any point, each linear one with its ``neighbours``
at the next subproblem points; the model's solution is checked against the other rows of its
points and re-solved with the violated ones and the nearly active rows of their kinds
(``generation_band``; constraint generation, at most ``generation_rounds`` times). A step is
taken only if its trajectory also meets the tolerance on the re-verification's dense grid around
the path points near the tolerance, and the position limits on the whole polynomial. The returned
trajectory is the fastest of theta0, the final iterate and the best feasible iterate in the
float64 re-verification (:meth:`MinTimeProblem.verify`).

One concept per module: :mod:`.settings` (:class:`SCPSettings`), :mod:`.constants` (named
tolerances, status codes), :mod:`.model` (an iterate's true values and SCP's own test of a
step), :mod:`.rows` (one builder per row kind), :mod:`.selection` (which points and rows a
subproblem holds), :mod:`.subproblem` (screening, assembly, constraint generation, the working
set), :mod:`.conic` (the sparse rows and the conic solver), :mod:`.run` (the trust-region run)
and :mod:`.solve` (the entry points).
"""

from typing import TYPE_CHECKING

from ..._lazy import lazy_exports

_EXPORTS = {
    "CONIC_SOLVERS": ".settings",
    "HISTORY_KEYS": ".run",
    "STATUS_FAILED": ".constants",
    "STATUS_INACCURATE": ".constants",
    "STATUS_SOLVED": ".constants",
    "SCPSettings": ".settings",
    "solve_scp": ".solve",
    "solve_scp_batch": ".solve",
}

# Imported on first use: the settings (what a scene reads) without the solver and SciPy.
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .constants import STATUS_FAILED, STATUS_INACCURATE, STATUS_SOLVED
    from .run import HISTORY_KEYS
    from .settings import CONIC_SOLVERS, SCPSettings
    from .solve import solve_scp, solve_scp_batch

__all__ = [
    "CONIC_SOLVERS",
    "HISTORY_KEYS",
    "STATUS_FAILED",
    "STATUS_INACCURATE",
    "STATUS_SOLVED",
    "SCPSettings",
    "solve_scp",
    "solve_scp_batch",
]
