"""The SCP solver: its subproblem's rows against the library's own evaluators and finite
differences, its guarantees (never worse than a feasible theta0, feasible from an infeasible one,
deterministic), a failing conic solve, and its settings' validation."""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import numpy as np
import pytest

from conftest import (
    FK_ATOL,
    THETA_ATOL,
    THETA_RTOL,
    assert_reverified,
    make_orientation_problem,
)
from redundant_mbd import InputError, MinTimeProblem
from redundant_mbd.solvers import SCPSettings, solve_scp
from redundant_mbd.solvers.scp import conic, constants
from redundant_mbd.solvers.scp.model import Model
from redundant_mbd.solvers.scp.run import Run
from redundant_mbd.solvers.scp.subproblem import Subproblem

pytest.importorskip(
    "clarabel", reason="needs clarabel (a required dependency): pip install clarabel"
)

SHORT = SCPSettings(iterations=25)


def _subproblem(problem, theta, radius=0.01, margin=0.05, penalty=None, **settings):
    """A subproblem at ``theta`` holding every row and cone (no screening)."""
    model = Model(problem, SCPSettings(screen=0.999999, stride=1, **settings))
    point = model.point(theta @ model.to_control.T, jacobians=True)
    sub = Subproblem(model, point, radius, penalty, margin)
    for mask in sub.rows:
        mask[:] = True
    sub.cones[:] = True
    if sub.angles is not None:
        sub.angles[:] = True
    return model, point, sub


def _rows_at(sub, mats, dc, t):
    """``b - A x`` (the cone's slack) at the step ``dc`` and time ``t`` (slacks 0; every copy of
    ``t`` equal to it), without the equalities that tie the copies to ``t``: the linear rows
    first, then the cones."""
    x = np.zeros(mats.a.shape[1])
    x[: dc.size] = dc.ravel()
    x[dc.size] = t
    x[sub.t_columns] = t
    return (mats.b - mats.a @ x)[mats.n_zero :]


def test_linear_rows_match_the_problem(problem, guesses, rng):
    """Velocity, acceleration (with the tangent of t^2) and position rows at a step, against the
    problem's own joint derivatives of the stepped trajectory."""
    theta = guesses[0].theta0
    model, point, sub = _subproblem(problem, theta)
    mats = sub._build()
    dc = rng.uniform(-0.01, 0.01, size=(model.n, model.d))
    t = 1.1 * point.duration
    slack = _rows_at(sub, mats, dc, t)
    theta_new = (point.c + dc) @ model.to_theta.T
    d1 = theta_new @ problem.p1.T  # (n, N), the problem's own derivatives
    d2 = theta_new @ problem.p2.T
    q = problem.joint_positions(theta_new)
    tk = point.duration
    tangent = 2 * tk * t - tk**2
    n, big_n = d1.shape
    expected = [
        problem.velocity_upper[:, None] * t - d1,
        d1 - problem.velocity_lower[:, None] * t,
        problem.acceleration_upper[:, None] * tangent - d2,
        d2 - problem.acceleration_lower[:, None] * tangent,
        problem.upper[:, None] - q,
        q - problem.lower[:, None],
    ]
    # Rows are kind by kind, joint-major (np.nonzero order), every (joint, point) present.
    for k, want in enumerate(expected):
        got = slack[k * n * big_n : (k + 1) * n * big_n].reshape(n, big_n)
        scale = np.abs(want).max()
        np.testing.assert_allclose(got, want, rtol=0, atol=THETA_RTOL * scale + THETA_ATOL)


def test_error_cones_match_the_chain_and_finite_differences(problem, guesses, rng):
    """The cone of each point holds ``(level, (k(q) - chi + J dq) / eps)``: ``k(q) - chi`` from the
    problem's relative positions, ``J dq`` against a central difference of them along the step."""
    theta = guesses[1].theta0
    model, point, sub = _subproblem(problem, theta, margin=0.05)
    mats = sub._build()
    size, count = mats.cones
    assert count == problem.n_points and size == 1 + problem.task_dim
    dc = rng.normal(scale=1e-3, size=(model.n, model.d))
    cone = _rows_at(sub, mats, dc, point.duration)[mats.n_linear :].reshape(count, size)
    np.testing.assert_allclose(cone[:, 0], 0.95)
    h = 1e-6
    rel = [
        problem.relative_positions((point.c + s * dc) @ model.to_theta.T)
        for s in (-h / np.abs(dc).max(), h / np.abs(dc).max())
    ]
    directional = (rel[1] - rel[0]) / (2 * h / np.abs(dc).max())
    residual = problem.relative_positions(theta) - problem.desired
    expected = (residual + directional) / problem.tolerance
    # The directional derivative by differences is exact to O(h^2 |k'''|) ~ 1e-12 m.
    np.testing.assert_allclose(cone[:, 1:], expected, rtol=0, atol=1e-6)


def test_angle_cones_match_finite_differences(spatial_urdf, rng):
    """Each angle cone holds ``(level, (u + J_u dq) / sin(tol))``, ``u = (I - n n^T) a`` the
    tool axis's part across the normal: ``u`` from the chain's axis, ``J_u dq`` against a central
    difference along the step, and ``||u||`` the sine of the problem's own angle."""
    problem, theta_true = make_orientation_problem(spatial_urdf, tol=0.2)
    theta = theta_true + rng.normal(scale=0.01, size=theta_true.shape)
    model, point, sub = _subproblem(problem, theta, margin=0.0)
    mats = sub._build()
    size, count = mats.cones
    n_points = problem.n_points
    assert size == 4 and count == 2 * n_points  # the error cones, then the angle cones
    unit = np.sin(problem.angle_tolerance)

    def across(c):
        q = np.ascontiguousarray(problem.joint_positions(c @ model.to_theta.T))
        a = problem.chain.relative_axis_cm(q, problem.tool_axis)
        normals = problem.normals.T
        return a - normals * (normals * a).sum(axis=0)

    at_zero = _rows_at(sub, mats, np.zeros((model.n, model.d)), point.duration)
    cones = at_zero[mats.n_linear :].reshape(count, size)[n_points:]
    np.testing.assert_allclose(cones[:, 0], 1.0)  # sin(tol) / sin(tol) at margin 0
    np.testing.assert_allclose(cones[:, 1:], across(point.c).T / unit, rtol=0, atol=1e-12)
    # |u| = sin(angle) of a unit axis: the same float64 quantities, a few ulps apart.
    lengths = np.linalg.norm(cones[:, 1:], axis=1)
    np.testing.assert_allclose(
        lengths, np.sin(problem.angle_errors(theta)) / unit, rtol=0, atol=1e-9
    )
    dc = rng.normal(scale=1e-4, size=(model.n, model.d))
    stepped = _rows_at(sub, mats, dc, point.duration)[mats.n_linear :].reshape(count, size)
    # Central differences at h |dc| ~ 1e-7 rad: truncation ~1e-14 (third derivative times the
    # step cubed over h), rounding ~1e-17 / 2h ~ 1e-14; the model itself is linear in dc.
    h = 1e-3
    directional = (across(point.c + h * dc) - across(point.c - h * dc)) / (2 * h)
    expected = (across(point.c) + directional).T / unit
    np.testing.assert_allclose(stepped[n_points:, 1:], expected, rtol=0, atol=1e-9)


def test_relative_axis_jacobian_matches_finite_differences(spatial_urdf, rng):
    from conftest import make_spatial_dual

    dual = make_spatial_dual(spatial_urdf)
    q = rng.uniform(dual.lower, dual.upper, size=(20, dual.n_joints)).T.copy()
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    a, da = dual.chain.relative_axis_jacobian_cm(q, axis)
    np.testing.assert_allclose(a, dual.chain.relative_axis_cm(q, axis), atol=FK_ATOL)
    h = 1e-6
    for j in range(dual.n_joints):
        step = np.zeros_like(q)
        step[j] = h
        fd = (
            dual.chain.relative_axis_cm(q + step, axis)
            - dual.chain.relative_axis_cm(q - step, axis)
        ) / (2 * h)
        # Central differences of unit vectors: truncation O(h^2) ~ 1e-12, rounding eps/h ~ 1e-10.
        np.testing.assert_allclose(da[:, j], fd, atol=1e-8)


def test_dense_error_is_the_reverifications_dense_check(problem, guesses):
    """Around the path points whose error is near the tolerance, SCP's own check between the
    points computes what the re-verification's dense check does (the same cubic spline of the
    path on the same grid; Bernstein control points against monomial coefficients round the
    positions differently by about 1e-13 m, so 1 nm is the tolerance). Far below the tolerance it
    looks at nothing."""
    for guess in guesses:
        model = Model(problem, SCPSettings())
        c = guess.theta0 @ model.to_control.T
        error = problem.tracking_errors(guess.theta0)
        assert model.dense_error(c, error) == 0.0  # 1.6-1.7 mm: below 95 % of 5 mm
        model.eps = error.max() / (0.5 * (1.0 + constants.DENSE_ERROR_WINDOW))
        assert abs(model.dense_error(c, error) - problem.dense_max_error(guess.theta0)) < 1e-9


def test_a_step_over_the_tolerance_between_the_path_points_is_not_taken(scene):
    """A trajectory within the tolerance at every path point but above it between two of them is
    not feasible for SCP, so SCP never takes such a step: theta0 of the fan-blade on every 25th
    of its path points, whose error between those points (against the re-verification's spline
    through them) is 11 um above its largest error at them, with the tolerance set in between."""
    from redundant_mbd import CartesianPath, MinTimeProblem

    coarse = MinTimeProblem(scene.dual_arm, CartesianPath(scene.problem.path.points[::25]), 0.005)
    theta = scene.initial_guess(scene.tool_angles[0]).theta0
    at_points = coarse.tracking_errors(theta).max()
    between = coarse.dense_max_error(theta)
    assert between > at_points + 1e-6  # the premise: 1 um more between the points
    model = Model(coarse, SCPSettings())
    model.eps = 0.5 * (at_points + between)
    c = theta @ model.to_control.T
    assert model.point(c).error.max() <= model.eps - constants.FEASIBILITY_MARGIN
    assert not model.point(c).feasible
    model.eps = between + 2 * constants.FEASIBILITY_MARGIN
    assert model.point(c).feasible


def test_the_proximal_term_picks_a_shorter_step_of_nearly_the_same_t(problem, guesses):
    """The subproblem with and without the proximal term ``h ||dc||^2`` (h = w t_k / 2): each
    solution is feasible for the other's rows, so optimality alone gives ``t_0 <= t_w`` and
    ``t_w + h ||dc_w||^2 <= t_0 + h ||dc_0||^2``; the model's LP is degenerate at theta0 (its
    interior-point solution is not the shortest optimal step), so the step gets shorter."""
    theta = guesses[0].theta0
    steps = {}
    for weight in (0.0, 0.01):
        _, point, sub = _subproblem(problem, theta, radius=0.05, proximal_weight=weight)
        dc, value, status, _ = sub.solve()
        assert dc is not None and status == constants.STATUS_SOLVED
        steps[weight] = (value, float((dc**2).sum()))
    h = 0.01 * point.duration / 2
    (t_0, norm_0), (t_w, norm_w) = steps[0.0], steps[0.01]
    # clarabel's default tolerances: a relative gap of 1e-8 of objectives of order t_k.
    tol = 1e-6 * point.duration
    assert t_0 <= t_w + tol
    assert t_w + h * norm_w <= t_0 + h * norm_0 + tol
    assert norm_w < 0.9 * norm_0  # the premise: a degenerate LP, the step picked shorter
    assert t_w - t_0 <= 1e-3 * point.duration  # and t nearly the LP's optimum


@pytest.mark.parametrize("radius", [0.05, 0.3])
def test_constraint_generation_reaches_the_optimum_of_every_row(problem, guesses, radius):
    """A subproblem with the default screening (the rows near their limits, their neighbouring
    points, the rows each solution violates and the nearly active ones of their kind) and one
    holding every row and cone of the same points: the same convex program once generation
    stops adding rows, so the same optimum (the proximal term makes it unique in ``dc``), and
    the screened step meets every row of the full one. Without the neighbours and the band
    (the plain generation of the violated rows) the same optimum."""
    settings = SCPSettings(generation_rounds=50)
    model = Model(problem, settings)
    point = model.point(guesses[0].theta0 @ model.to_control.T, jacobians=True)
    screened = Subproblem(model, point, radius, None, 0.05)
    full = Subproblem(model, point, radius, None, 0.05)
    for mask, kind in zip(full.rows, full.kinds, strict=True):
        mask |= kind.points  # with the rows every subproblem holds (the iterate's merit)
    full.cones |= model.candidates
    assert sum(m.sum() for m in screened.rows) < 0.5 * sum(m.sum() for m in full.rows)
    dc_s, value_s, status_s, _ = screened.solve()
    dc_f, value_f, status_f, _ = full.solve()
    assert status_s == status_f == constants.STATUS_SOLVED
    assert screened._violated(dc_s, screened.t, screened.slack) == 0  # generation stopped by itself
    # clarabel's default tolerances: gaps of 1e-8 of objectives of order t_k.
    tol = 1e-6 * point.duration
    h = settings.proximal_weight * point.duration / 2
    assert abs((value_s + h * (dc_s**2).sum()) - (value_f + h * (dc_f**2).sum())) <= tol
    # Strong convexity 2h in dc: an objective within tol of the optimum is within
    # sqrt(2 tol / (2h)) of its step.
    np.testing.assert_allclose(dc_s, dc_f, rtol=0, atol=np.sqrt(tol / h))
    mats = full._build()
    slack = _rows_at(full, mats, dc_s, screened.t)
    assert slack[: mats.n_linear].min() >= -tol
    size, count = mats.cones
    cone = slack[mats.n_linear :].reshape(count, size)
    assert np.all(np.linalg.norm(cone[:, 1:], axis=1) <= cone[:, 0] + tol)
    plain_model = Model(problem, replace(settings, neighbours=0, generation_band=0.0))
    plain = Subproblem(plain_model, point, radius, None, 0.05)
    dc_p, value_p, _, _ = plain.solve()
    assert abs((value_p + h * (dc_p**2).sum()) - (value_s + h * (dc_s**2).sum())) <= tol


def test_a_copy_of_t_per_joint_is_the_same_subproblem(problem, guesses, monkeypatch):
    """With many rate rows the subproblem gives each joint its own copy of ``t`` (an equality
    per joint, for the solver's factorisation); the program is the same: the same optimum and
    step (the proximal term makes it unique), within clarabel's tolerances. (Clarabel only:
    the dense method takes no equalities and never splits.)"""
    from redundant_mbd.solvers.scp import subproblem as module

    model = Model(problem, SCPSettings(solver="clarabel"))
    point = model.point(guesses[0].theta0 @ model.to_control.T, jacobians=True)
    answers = {}
    for threshold in (10**9, 0):  # never, always
        monkeypatch.setattr(module, "SPLIT_T_ROWS", threshold)
        sub = Subproblem(model, point, 0.05, None, 0.05)
        mats = sub._build()
        assert (mats.n_zero > 0) == (threshold == 0)
        dc, value, status, _ = sub.solve()
        assert dc is not None and status == constants.STATUS_SOLVED
        answers[threshold] = (dc, value)
    (dc_shared, t_shared), (dc_split, t_split) = answers.values()
    tol = 1e-6 * point.duration  # a relative gap of 1e-8 of objectives of order t_k
    assert abs(t_split - t_shared) <= tol
    h = SCPSettings().proximal_weight * point.duration / 2  # strong convexity 2h in dc
    np.testing.assert_allclose(dc_split, dc_shared, rtol=0, atol=np.sqrt(2 * tol / h))


@pytest.mark.parametrize("elastic", [False, True])
def test_the_dense_method_and_clarabel_take_the_same_step(problem, guesses, elastic):
    """The same subproblem (hard, and elastic) solved by SCP's dense interior-point method and
    by clarabel: the same model value and step, within the solvers' tolerances (relative gaps
    of 1e-8 on objectives of order t_k; the proximal term makes the step unique)."""
    from redundant_mbd.solvers.scp.subproblem import Elastic

    point = None
    answers = []
    for solver in ("dense", "clarabel"):
        model = Model(problem, SCPSettings(solver=solver))
        point = model.point(guesses[1].theta0 @ model.to_control.T, jacobians=True)
        objective = Elastic(0.01 / point.duration, 1.0) if elastic else None
        sub = Subproblem(model, point, 0.05, objective, 0.05)
        dc, value, status, _ = sub.solve()
        assert dc is not None and status == constants.STATUS_SOLVED
        answers.append((dc, value))
    (dc_dense, v_dense), (dc_ref, v_ref) = answers
    assert point is not None
    tol = 1e-6 * point.duration
    assert abs(v_dense - v_ref) <= tol
    h = SCPSettings().proximal_weight * point.duration / 2  # strong convexity 2h in dc
    np.testing.assert_allclose(dc_dense, dc_ref, rtol=0, atol=np.sqrt(2 * tol / h))


def test_a_step_over_a_position_limit_between_the_path_points_is_not_taken(problem, guesses):
    """A joint whose polynomial peaks between two path points (the path points' largest value
    below the peak): with the upper limit between the two the path points keep it, the
    trajectory does not, and SCP's own test says so; with the limit above the exact maximum
    (from the roots, redundant_mbd.basis.poly_range) it holds."""
    import copy

    from redundant_mbd.basis import MonomialBasis, poly_range

    model = Model(problem, SCPSettings())
    c = guesses[0].theta0 @ model.to_control.T
    q = c @ model.b0.T
    to_monomial = problem.basis.change_to(MonomialBasis(problem.basis.degree))
    _, peak = poly_range(guesses[0].theta0 @ to_monomial.T, 0)
    gaps = peak - q.max(axis=1)
    j = int(np.argmax(gaps))
    assert gaps[j] > 10 * constants.FEASIBILITY_MARGIN  # the premise: a peak between points
    assert model.point(c).feasible
    for level, expected in ((peak[j] - gaps[j] / 2, False), (peak[j] + 1e-6, True)):
        tight = copy.copy(problem)
        tight.upper = problem.upper.copy()
        tight.upper[j] = level
        tight_model = Model(tight, SCPSettings())
        assert (q[j] < level - constants.FEASIBILITY_MARGIN).all()  # the path points keep it
        assert tight_model.within_limits(c, q) is expected
        assert tight_model.point(c).feasible is expected


def _merit_case(case, problem, guesses, spatial_urdf, post_scene):
    """``(problem, theta)`` of an iterate for the merit tests, and the tolerances it misses."""
    if case == "feasible":
        return problem, guesses[0].theta0, ()
    if case == "error":  # the fan-blade with 0.7 mm: theta0's 1.5-1.9 mm miss it everywhere
        tight = MinTimeProblem(problem.dual_arm, problem.path, 0.0007)
        return tight, guesses[0].theta0, ("error",)
    if case == "angle":
        oriented, theta_true, change = _reachable_orientation_problem(spatial_urdf, 0.02)
        rng = np.random.default_rng(5)
        theta = theta_true + rng.normal(scale=0.03, size=theta_true.shape) @ change.T
        return oriented, theta, ("error", "angle")
    # The fastest plan without collision checking drives a link through the post.
    post = post_scene.problem
    free = solve_scp(
        post.without_collision(), post_scene.initial_guess(post_scene.starts[0]).theta0
    )
    return post, free.theta, ("clearance",)


@pytest.mark.parametrize("case", ["feasible", "error", "angle", "collision"])
def test_the_model_at_zero_step_is_the_true_merit(case, problem, guesses, spatial_urdf, post_scene):
    """One merit, two evaluations: at the iterate, the subproblem's objective at zero step
    (from the rows it holds: the rate rows for ``t``, the worst point of each tolerance for the
    slacks) is the true merit on every path point (``t_f``, and the largest excess of each
    tolerance over its level), hard and elastic, feasible and not, with the angle task and with
    collisions; and the gain the model predicts in a box of radius ``r`` goes to zero with
    ``r`` (linearly: a tenth of the box, a tenth of the gain)."""
    target, theta, missed = _merit_case(case, problem, guesses, spatial_urdf, post_scene)
    model = Model(target, SCPSettings())
    point = model.point(theta @ model.to_control.T, jacobians=True)
    run = Run(model, point)
    excess = model.excess(point, 0.0)  # over the real tolerances
    # The premise: the iterate misses exactly the tolerances the case is about.
    for name in ("error", "angle", "clearance"):
        assert (getattr(excess, name) > 0) == (name in missed), (name, excess)
    assert point.feasible == (not missed)
    # The clearance term compares coal distances of configurations that BLAS may round
    # differently (q from two products): within GJK's tolerance, in clearance units.
    slack = 2e-6 * max(1.0, float(np.abs(point.clear).max())) if point.clear is not None else 0.0
    for elastic in (run.elastic(), None):
        sub = Subproblem(model, point, run.radius, elastic, run.margin)
        true = run.merit(point, elastic) if elastic is not None else point.duration
        assert sub.value_at_zero() == pytest.approx(true, rel=1e-12, abs=slack)
    elastic = run.elastic()
    before = run.merit(point, elastic)
    gains = []
    # Near zero the model's gain is linear in the box (piecewise linear, concave: a row that
    # becomes active at a larger box bends it; one at 1e-5 rad did on the post scene's iterate).
    for radius in (1e-6, 1e-7):
        sub = Subproblem(model, point, radius, elastic, run.margin)
        dc, value, status, _ = sub.solve()
        assert dc is not None and status == constants.STATUS_SOLVED
        gains.append(before - value)
    # clarabel's accuracy: a relative gap of 1e-8 of the objective.
    tol = 1e-7 * (1.0 + abs(before))
    assert gains[0] > -tol and abs(gains[1]) <= 0.2 * abs(gains[0]) + tol, gains


def test_a_stage_that_a_shrunk_box_ends_gets_a_normal_box_once(problem, guesses):
    """A small gain from a step that fills a box shrunk below the stages' starting box does
    not end the stage the first time: the box goes back to ``trust_radius``; the second time,
    or with a step inside its box, or a box that had not shrunk, the stage ends."""
    from redundant_mbd.solvers.scp import run as run_module

    settings = SCPSettings()
    model = Model(problem, settings)
    run = Run(model, model.point(guesses[0].theta0 @ model.to_control.T, jacobians=True))
    small = 0.5 * settings.min_improvement * run.current.duration

    def iteration(radius, fill):
        dc = np.zeros((model.n, model.d))
        dc[0, 0] = fill * radius
        return run_module._Iteration(None, dc, 0, 0, None, run.current.duration, small)

    shrunk = 0.5 * run_module.STAGE_FLOOR * settings.trust_radius
    run.radius = shrunk
    assert not run._converged(iteration(shrunk, 1.0))
    assert run.radius == settings.trust_radius
    run.radius = shrunk
    assert run._converged(iteration(shrunk, 1.0))  # once per stage
    run._next_round()  # the next stage: a reset is allowed again
    run.radius = shrunk
    assert run._converged(iteration(shrunk, 0.5))  # the model's own optimum, inside its box
    run.radius = 2 * run_module.STAGE_FLOOR * settings.trust_radius
    assert run._converged(iteration(run.radius, 1.0))  # a box that had not shrunk


def test_feasible_theta0_is_never_returned_worse(problem, guesses):
    for guess in guesses[:2]:
        result = solve_scp(problem, guess.theta0, SHORT)
        assert_reverified(result, problem)
        assert result.feasible and result.duration < guess.duration
        assert len(result.history["duration"]) <= SHORT.iterations
        assert np.all(
            np.diff(result.history["duration"]) <= 1e-12
        )  # feasible iterates only improve


def test_a_leash_holds_every_joint_near_its_start(problem, guesses):
    """With ``leash`` every joint of the answer stays within it of its range over theta0, on a
    dense grid independent of the solver's own root-based check (sampling 20 001 points
    underestimates a range by at most max|q''| h^2 / 8, about 1e-8 rad here), and the answer is
    feasible and faster than theta0. The answer reaches the leash (the premise: the leash is
    what holds it; without one, this start's answer travels radians)."""
    leash = 0.1
    guess = guesses[0]
    result = solve_scp(problem, guess.theta0, SCPSettings(leash=leash))
    assert_reverified(result, problem)
    assert result.feasible and result.duration < guess.duration
    s = np.linspace(0.0, 1.0, 20001)
    q0 = problem.basis.evaluate(s) @ guess.theta0.T
    q = problem.basis.evaluate(s) @ result.theta.T
    travel = np.maximum(q0.min(axis=0) - q.min(axis=0), q.max(axis=0) - q0.max(axis=0))
    assert travel.max() <= leash + 1e-6
    assert travel.max() >= 0.5 * leash


def test_a_long_step_out_of_the_tolerance_is_restored(problem, guesses):
    """A step from a feasible iterate whose trajectory leaves the tolerance (a box six times the
    default one: the linearisation error) is linearised again at that trajectory and brought
    back: the restored trajectory meets the tolerances in the float64 re-verification and is
    faster than the iterate; asked to beat a duration that nothing reaches, it returns none."""
    settings = SCPSettings()
    model = Model(problem, settings)
    start = model.point(guesses[0].theta0 @ model.to_control.T, jacobians=True)
    run = Run(model, start)
    assert start.feasible
    run.radius = 6 * settings.trust_radius
    sub = Subproblem(model, start, run.radius, None, run.margin)
    dc, _, _, _ = sub.solve()
    trial = model.point(start.c + dc)
    assert trial.error.max() > problem.tolerance  # the premise: the step left the tolerance
    restored, solves, _, _ = run._restore(trial, start.duration)
    assert restored is not None and 1 <= solves <= settings.restorations
    verification = problem.verify(model.theta(restored.c))
    assert verification.feasible and verification.duration < start.duration
    # The same trajectory in two bases (control points, monomials): their rounding only.
    np.testing.assert_allclose(restored.duration, verification.duration, rtol=1e-8)
    assert run._restore(trial, 0.0)[0] is None


def test_same_input_same_result(problem, guesses):
    a = solve_scp(problem, guesses[0].theta0, SCPSettings(iterations=8))
    b = solve_scp(problem, guesses[0].theta0, SCPSettings(iterations=8))
    np.testing.assert_array_equal(a.theta, b.theta)
    assert a.source == b.source


def _reachable_orientation_problem(urdf, angle_tolerance):
    """A 3D path with normals traced by a trajectory within the joint limits (so the problem is
    feasible), and that trajectory."""
    from conftest import make_spatial_dual
    from redundant_mbd import BernsteinBasis, CartesianPath, MinTimeProblem, MonomialBasis

    dual = make_spatial_dual(urdf)
    change = BernsteinBasis(9).change_to(MonomialBasis(9))
    rng = np.random.default_rng(3)
    mid = 0.5 * (dual.lower + dual.upper)
    control = mid[:, None] + np.cumsum(rng.normal(scale=0.02, size=(dual.n_joints, 10)), 1)
    theta = control @ change.T
    q = (theta @ MonomialBasis(9).evaluate(np.linspace(0, 1, 40)).T).T
    normals = np.array([dual.relative_placement(qi).rotation[:, 2] for qi in q])
    path = CartesianPath(dual.chain.relative_position(q), normals=normals)
    problem = MinTimeProblem(dual, path, 0.01, tool_axis="z", angle_tolerance=angle_tolerance)
    assert problem.verify(theta).feasible
    return problem, theta, change


def test_infeasible_theta0_reaches_both_tolerances(spatial_urdf, rng):
    """From a start that misses both the position and the angle tolerance."""
    problem, theta_true, change = _reachable_orientation_problem(spatial_urdf, 0.02)
    theta0 = theta_true + rng.normal(scale=0.03, size=theta_true.shape) @ change.T
    start = problem.verify(theta0)
    assert start.max_error > problem.tolerance and start.max_angle_error > problem.angle_tolerance
    result = solve_scp(problem, theta0, SCPSettings(iterations=150))
    assert_reverified(result, problem)
    assert result.feasible
    assert result.verification.max_angle_error <= problem.angle_tolerance


def test_a_failing_conic_solve_keeps_the_iterate(problem, guesses, monkeypatch):
    def broken(mats, options):
        raise RuntimeError("forced failure")

    for name in conic.BACKENDS:
        monkeypatch.setitem(conic.BACKENDS, name, broken)
    guess = guesses[0]
    result = solve_scp(problem, guess.theta0, SCPSettings(iterations=5))
    assert_reverified(result, problem)
    # Nothing moved: theta0 itself (or its round trip through the control points) comes back.
    np.testing.assert_allclose(
        problem.joint_positions(result.theta),
        problem.joint_positions(guess.theta0),
        atol=THETA_ATOL,
    )
    assert np.all(result.history["status"] == constants.STATUS_FAILED)
    assert np.all(result.history["accepted"] == 0)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("trust_radius", 0.0, "must be a number > 0"),
        ("trust_radius", 1.0, "must lie in [min_trust_radius, max_trust_radius]"),
        ("accept_ratio", 1.5, "must be in (0, 1)"),
        ("penalty", -1.0, "must be a number > 0"),
        ("feasibility_time_weight", -1.0, "must be a number >= 0"),
        ("margins", (0.01, 0.05), "decreasing"),
        ("solver", "gurobi", "must be one of ['dense', 'clarabel']"),
        ("iterations", 0, "must be an integer > 0"),
        ("stride", 2.5, "must be an integer > 0"),
        ("proximal_weight", -0.1, "must be a number >= 0"),
        ("proximal_weight", float("nan"), "must be a number >= 0"),
        ("restorations", -1, "must be an integer >= 0"),
        ("restoration_radius", 0.0, "must be in (0, 1]"),
        ("restoration_radius", 1.5, "must be in (0, 1]"),
        ("neighbours", -1, "must be an integer >= 0"),
        ("neighbours", 1.0, "must be an integer >= 0"),
        ("generation_band", 1.0, "must be in [0, 1)"),
        ("generation_band", -0.01, "must be in [0, 1)"),
        ("leash", 0.0, "must be a number > 0"),
        ("leash", float("inf"), "must be a number > 0"),
    ],
)
def test_bad_settings_name_the_key(key, value, message):
    with pytest.raises(
        InputError,
        match=rf"SCP setting {key}=.*{message}".replace("[", r"\[")
        .replace("(", r"\(")
        .replace(")", r"\)"),
    ):
        SCPSettings(**{key: value})


def test_every_conic_solver_named_in_the_settings_has_a_backend():
    from redundant_mbd.solvers.scp.settings import CONIC_SOLVERS

    assert set(conic.BACKENDS) == set(CONIC_SOLVERS)


def test_every_setting_is_a_scene_key():
    from redundant_mbd.scene_keys import SCP_TYPES

    assert set(SCP_TYPES) == {f.name for f in dataclasses.fields(SCPSettings)}


def test_settings_round_trip_as_a_dict():
    settings = SCPSettings(margins=[0.1, 0.01], solver_options={"max_iter": 50})
    assert settings.margins == (0.1, 0.01)
    assert SCPSettings(**settings.to_dict()) == dataclasses.replace(settings)


def test_scene_solver_scp_table_reaches_the_cli(tmp_path):
    """``[solver.scp]`` keys become the default method's settings, and the result records them."""
    import json

    from conftest import fanblade_copy
    from redundant_mbd import Scene
    from redundant_mbd.cli import main

    scene_file = fanblade_copy(
        tmp_path,
        "scp.toml",
        append="\n[solver.scp]\niterations = 7\nmargins = [0.1, 0.01]\n"
        "solver_options = { max_iter = 80 }\n",
    )
    scene = Scene.load(scene_file)
    assert scene.scp == SCPSettings(
        iterations=7, margins=(0.1, 0.01), solver_options={"max_iter": 80}
    )
    out = tmp_path / "r.json"
    assert main(["solve", str(scene_file), "--output", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["settings"]["iterations"] == 7 and doc["settings"]["margins"] == [0.1, 0.01]
    assert doc["settings"]["solver_options"] == {"max_iter": 80}
    assert len(doc["history"]["duration"]) <= 7


def test_jerk_and_rest_rows_match_the_problem(scene, rng):
    """With ``jerk_limited`` and ``reachable_from_rest``: the jerk rows (tangent of t^3, below
    it: conservative) and the ends' rows with the reduced limits, against the problem's own
    derivatives of the stepped trajectory."""
    problem = dataclasses.replace(scene, jerk_limited=True, reachable_from_rest=True).problem
    theta = scene.initial_guess(scene.starts[0]).theta0
    model, point, sub = _subproblem(problem, theta)
    mats = sub._build()
    dc = rng.uniform(-0.01, 0.01, size=(model.n, model.d))
    t = 1.1 * point.duration
    slack = _rows_at(sub, mats, dc, t)
    theta_new = (point.c + dc) @ model.to_theta.T
    d1, d2 = theta_new @ problem.p1.T, theta_new @ problem.p2.T
    d3 = theta_new @ problem.p3.T
    tk = point.duration
    square, cube = 2 * tk * t - tk**2, 3 * tk**2 * t - 2 * tk**3
    assert cube <= t**3 and square <= t**2
    j, rv, ra = (
        problem.jerk_limits[:, None],
        problem.rest_velocity[:, None],
        problem.rest_acceleration[:, None],
    )
    expected = {
        4: j * cube - d3,
        5: d3 + j * cube,
        6: rv * t - d1,
        7: d1 + rv * t,
        8: ra * square - d2,
        9: d2 + ra * square,
    }
    n, big_n = d1.shape
    for k, want in expected.items():
        got = slack[k * n * big_n : (k + 1) * n * big_n].reshape(n, big_n)
        scale = np.abs(want).max()
        np.testing.assert_allclose(got, want, rtol=0, atol=THETA_RTOL * scale + THETA_ATOL)
    # The model's duration is the problem's, options included.
    assert point.duration == pytest.approx(float(problem.duration(theta)), rel=THETA_RTOL)
