"""SCP's named tolerances (what its own tests keep from the problem's) and status codes."""

#: What SCP's own feasibility test keeps from the tolerances, m (errors) or rad (angles): its
#: arithmetic on control points and the float64 re-verification on monomial coefficients differ by
#: far less (conditioning of the monomial basis, tests/conftest.py), so a step it takes is feasible
#: in the re-verification too.
FEASIBILITY_MARGIN = 1e-8

#: What SCP's own clearance test keeps above the required clearance at the path points, m: room
#: for the dip of a distance between two path points (the re-verification checks ten times as
#: many points) and for GJK's precision on curved shapes.
CLEARANCE_MARGIN = 1e-4
#: Pairs closer than the clearance plus this (m) at a subproblem's points get a linearised
#: distance row: a step of the trust region's size moves a link by about this much.
CLEARANCE_BAND = 0.05
#: A step whose path points keep the clearance is also checked on the re-verification's dense
#: grid, around the path points closer than the clearance plus this, m.
DENSE_WINDOW = 0.005
#: A step whose path points meet the tolerance is also checked on the re-verification's dense
#: grid around the path points whose error is a local maximum above this fraction of the
#: tolerance: between two path points the error can rise above both.
DENSE_ERROR_WINDOW = 0.95
#: A contact starts in a subproblem when it is within this many clearance units (the larger of
#: the clearance and the tolerance) of its level; the others join when the model violates them.
CONTACT_SCREEN = 0.5

#: ``history["status"]`` codes of each subproblem: solved, solved to reduced accuracy, failed
#: (the iterate is kept and the trust region shrinks).
STATUS_SOLVED, STATUS_INACCURATE, STATUS_FAILED = 0, 1, 2

#: The dense interior-point method's statuses (:func:`~.dense.solve_dense`, its compiled loop's
#: codes): solved, solved to its reduced tolerance only, not solved, certified infeasible.
DENSE_SOLVED, DENSE_REDUCED, DENSE_NOT_SOLVED, DENSE_INFEASIBLE = 0, 1, 2, 3
