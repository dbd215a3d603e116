"""V(theta), E(theta), limits and projection against brute-force and per-point references."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import FK_ATOL, THETA_ATOL
from redundant_mbd import BernsteinBasis, InputError


def _brute_force_duration(problem, theta, iters=200):
    """Smallest t_f meeting every velocity/acceleration limit at the path points, by bisection on
    the path speed (checks the limits directly, not the closed form)."""
    d1 = theta @ problem.p1.T
    d2 = theta @ problem.p2.T

    def ok(sdot):
        v = d1 * sdot
        a = d2 * sdot**2
        return (
            np.all(v <= problem.velocity_upper[:, None] + 1e-15)
            and np.all(v >= problem.velocity_lower[:, None] - 1e-15)
            and np.all(a <= problem.acceleration_upper[:, None] + 1e-15)
            and np.all(a >= problem.acceleration_lower[:, None] - 1e-15)
        )

    lo, hi = 0.0, 1.0
    while ok(hi):
        hi *= 2
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return 1.0 / lo


def test_speed_bound_matches_brute_force(problem, guesses, rng):
    thetas = [g.theta0 for g in guesses]
    thetas += [
        guesses[0].theta0 + rng.normal(scale=0.05, size=problem.theta_shape) for _ in range(5)
    ]
    batched = problem.duration(np.array(thetas))
    for theta, tf in zip(thetas, batched, strict=True):
        assert tf == pytest.approx(_brute_force_duration(problem, theta), rel=1e-9)
        assert problem.path_speed(theta) == pytest.approx(1.0 / tf)


def test_speed_bound_uses_the_limit_on_the_side_of_the_sign(problem):
    theta = np.zeros(problem.theta_shape)
    theta[3, -2] = -2.0  # tool joint 1: q = -2 s, velocity -2 / t_f
    assert problem.duration(theta) == pytest.approx(2.0 / 1.75)
    problem_asym = problem
    vl = problem_asym.velocity_lower.copy()
    try:
        problem_asym.velocity_lower = vl.copy()
        problem_asym.velocity_lower[3] = -0.5
        assert problem_asym.duration(theta) == pytest.approx(2.0 / 0.5)
    finally:
        problem_asym.velocity_lower = vl


def test_speed_bound_of_pure_acceleration(problem):
    theta = np.zeros(problem.theta_shape)
    theta[5, -3] = 3.0  # tool joint 3: q = 3 s^2: q' = 6 s (max 6), q'' = 6
    # velocity bound: (6 / 1.0)^2 = 36; acceleration bound: 6 / 20 = 0.3
    assert problem.speed_bound(theta) == pytest.approx(36.0)
    theta[5, -3] = 0.0
    assert problem.speed_bound(theta) == 0.0  # no motion: t_f = 0


def test_max_error_matches_pinocchio_loop(problem, guesses):
    theta = guesses[0].theta0
    q = problem.joint_positions(theta)
    ref = np.array(
        [
            np.linalg.norm(problem.dual_arm.relative_position(q[:, i])[:2] - problem.desired[i])
            for i in range(problem.n_points)
        ]
    )
    # The same q both ways: forward kinematics agrees to a few ulp of the reach.
    np.testing.assert_allclose(problem.tracking_errors(theta), ref, atol=FK_ATOL)
    assert problem.max_error(theta) == pytest.approx(ref.max(), abs=FK_ATOL)
    # A batch goes to the compiled kernels, which evaluate q from control points.
    batch = np.stack([theta, theta + 0.01])
    assert problem.max_error(batch)[0] == pytest.approx(ref.max(), abs=THETA_ATOL)


def test_position_violation(problem, guesses):
    theta = guesses[0].theta0.copy()
    assert problem.position_violation(theta) == 0.0
    theta[1, -1] += 10.0  # shift workpiece joint 2 by 10 rad: above +2 pi
    q = problem.joint_positions(theta)
    assert problem.position_violation(theta) == pytest.approx(q[1].max() - 2 * np.pi)
    assert not problem.verify(theta).feasible


def test_projection_reduces_the_error(problem, guesses, rng):
    # Perturb the control points by 0.02 rad, the solver's default spread.
    change = BernsteinBasis(9).change_to(problem.basis)
    theta = guesses[0].theta0 + rng.normal(scale=0.02, size=(8, *problem.theta_shape)) @ change.T
    before = problem.max_error(theta)
    after = problem.max_error(problem.project(theta, iterations=2))
    assert np.all(after < before)
    assert np.all(after < problem.tolerance)
    # The workpiece arm's coefficients are untouched.
    np.testing.assert_array_equal(problem.project(theta)[:, :3], theta[:, :3])


def test_verify_reports_the_worst_point(problem, guesses):
    ver = problem.verify(guesses[0].theta0)
    errors = problem.tracking_errors(guesses[0].theta0)
    assert ver.worst_point == int(np.argmax(errors))
    assert ver.feasible and ver.max_error == pytest.approx(errors.max())


def test_bad_theta_shape(problem):
    with pytest.raises(InputError, match="theta must have shape"):
        problem.speed_bound(np.zeros((6, 9)))


def test_feasible_checks_every_constraint(problem):
    from redundant_mbd import Evaluation

    tol = problem.tolerance
    ev = Evaluation(
        speed_bound=np.array([1.0, np.inf, 1.0, 1.0, 1.0]),
        max_error=np.array([tol, 0.0, tol * 1.001, 0.0, tol - 5e-6]),
        position_violation=np.array([0.0, 0.0, 0.0, 1e-3, 0.0]),
    )
    np.testing.assert_array_equal(problem.feasible(ev), [True, False, False, False, True])
    # A margin tightens the tolerance (float32-scored samples).
    np.testing.assert_array_equal(problem.feasible(ev, margin=1e-5), [False] * 5)


def test_verify_and_the_solvers_test_apply_one_rule(problem, guesses, rng):
    """``verify(theta).feasible`` (this problem has no clearance or rest conditions) is the
    solvers' vectorised test of the same trajectories' evaluation: one rule, on trajectories
    on both sides of it (theta0 moved by up to 1e-3 rad: errors up to a few tolerances)."""
    theta = np.stack(
        [
            g.theta0 + rng.uniform(-1, 1, g.theta0.shape) * scale
            for g in guesses
            for scale in (0, 3e-4, 1e-3)
        ]
    )
    vectorised = problem.feasible(problem.evaluate(theta))
    one_by_one = [problem.verify(t).feasible for t in theta]
    assert vectorised.tolist() == one_by_one
    assert 0 < sum(one_by_one) < len(one_by_one)  # both sides of the rule are exercised


def test_the_dense_grid_holds_every_path_point(problem):
    from redundant_mbd.verification import dense_grid

    grid = dense_grid(problem.n_points, 10)
    assert len(grid) == 10 * (problem.n_points - 1) + 1
    np.testing.assert_allclose(grid[::10], problem.path.s, rtol=0, atol=1e-12)


def test_best_verified_prefers_the_fastest_feasible_candidate(problem, guesses):
    """The one candidate selection every solver returns through: feasible beats infeasible,
    then the shorter t_f; with none feasible, the smaller error."""
    fast_bad = guesses[0].theta0.copy()
    fast_bad[3:] *= 0.5  # the tool arm moves half as far: quicker, and off the path
    slow_ok, slower_ok = guesses[0].theta0, guesses[2].theta0
    ver = {
        name: problem.verify(t) for name, t in [("a", fast_bad), ("b", slow_ok), ("c", slower_ok)]
    }
    assert not ver["a"].feasible and ver["b"].feasible and ver["c"].feasible
    assert ver["a"].duration < ver["b"].duration < ver["c"].duration
    name, theta, v = problem.best_verified([("a", fast_bad), ("c", slower_ok), ("b", slow_ok)])
    assert name == "b" and theta is slow_ok and v == ver["b"]
    name, _, _ = problem.best_verified([("a", fast_bad), ("a2", fast_bad * 1.01)])
    errors = {"a": ver["a"].max_error, "a2": problem.verify(fast_bad * 1.01).max_error}
    assert name == min(errors, key=errors.get)
