"""Planar IK and the initial guess of the paper's section VI."""

from __future__ import annotations

import numpy as np
import pytest

from redundant_mbd import IKError, PlanarArmIK, UnsupportedModelError, initial_guess
from redundant_mbd.initial_guess import tool_path_in_world


def test_planar_ik_round_trip_against_pinocchio(dual_arm, rng):
    arm = dual_arm.tool
    ik = PlanarArmIK(arm)
    q = rng.uniform(-np.pi, np.pi, size=(40, 3))
    xy = np.array([arm.tcp_placement(qk).translation[:2] for qk in q])
    phi = np.sum(q, axis=1)
    for elbow in (1, -1):
        sol = ik.solve(xy, phi, elbow)
        pos, ang = ik.forward(sol)
        np.testing.assert_allclose(pos, xy, atol=1e-9)
        np.testing.assert_allclose(np.cos(ang - phi), 1.0, atol=1e-12)
        for k in range(5):
            ref = arm.tcp_placement(sol[k])
            np.testing.assert_allclose(ref.translation[:2], xy[k], atol=1e-9)
    # One of the two branches is the configuration we started from.
    up, down = ik.solve(xy, phi, 1), ik.solve(xy, phi, -1)
    wrapped = (q + np.pi) % (2 * np.pi) - np.pi
    match = np.minimum(np.abs(up - wrapped).max(axis=1), np.abs(down - wrapped).max(axis=1))
    assert np.all(match < 1e-7)


def test_planar_ik_marks_unreachable_points(dual_arm):
    ik = PlanarArmIK(dual_arm.tool)
    sol = ik.solve(np.array([[10.0, 0.0], [2.0, 1.0]]), 0.0, 1)
    assert np.isnan(sol[0]).all() and np.isfinite(sol[1]).all()


def test_planar_ik_refuses_a_spatial_arm(spatial_urdf):
    from redundant_mbd import Arm

    arm = Arm.from_urdf(spatial_urdf, "tool", [1.0] * 4)
    with pytest.raises(UnsupportedModelError, match="3 revolute joints"):
        PlanarArmIK(arm)


@pytest.mark.parametrize("k", range(8))
def test_initial_guess_error_well_inside_tolerance(scene, problem, k):
    phi = scene.tool_angles[k]
    guess = scene.initial_guess(phi)
    # The IK itself is exact: the only error is the degree-9 least-squares fit.
    world = tool_path_in_world(problem, guess.q_workpiece)
    pos, ang = PlanarArmIK(problem.dual_arm.tool).forward(guess.q_ik)
    np.testing.assert_allclose(pos, world[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.cos(ang - phi), 1.0, atol=1e-12)
    assert 0.5e-3 < guess.max_error < 2.5e-3  # measured 1.5-1.9 mm on this path
    assert problem.verify(guess.theta0).feasible
    # The workpiece arm is constant: zero velocity.
    q = problem.joint_positions(guess.theta0)
    np.testing.assert_allclose(
        q[:3], np.broadcast_to(guess.q_workpiece[:, None], q[:3].shape), atol=1e-12
    )


def test_initial_guess_picks_the_faster_elbow(scene, problem):
    phi = scene.tool_angles[0]
    best = scene.initial_guess(phi)
    ik = PlanarArmIK(problem.dual_arm.tool)
    world = tool_path_in_world(problem, best.q_workpiece)
    durations = {}
    for elbow in (1, -1):
        q = np.unwrap(ik.solve(world[:, :2], phi, elbow), axis=0)
        q_all = np.vstack([np.repeat(best.q_workpiece[:, None], problem.n_points, 1), q.T])
        durations[elbow] = float(problem.duration(problem.fit(q_all)))
    assert best.duration == pytest.approx(min(durations.values()), rel=1e-9)
    assert best.elbow == min(durations, key=durations.get)


def test_unreachable_path_names_index_and_angle(problem):
    with pytest.raises(IKError, match=r"path point \d+ is out of reach .* tool angle 0.3") as info:
        initial_guess(problem, 0.3, np.array([0.0, 6.0, 0.0]), np.array([0.0, 0.0, np.pi]))
    assert info.value.index is not None or "workpiece" in str(info.value)


def test_unreachable_workpiece_pose(problem):
    with pytest.raises(IKError, match="workpiece TCP pose"):
        initial_guess(problem, 0.3, np.array([0.0, 20.0, 0.0]), np.array([0.0, 0.0, np.pi]))


def _elbows(problem, scene, phi):
    """Both elbow branches' theta0 for tool angle ``phi``, built here from the planar IK and
    the fit (the reference the choice is checked against)."""
    from redundant_mbd.initial_guess import fit_start, hold_workpiece

    q_work = hold_workpiece(
        problem.dual_arm.workpiece,
        np.asarray(scene.workpiece_tcp_xyz),
        np.asarray(scene.workpiece_tcp_rpy),
    )
    world = tool_path_in_world(problem, q_work)
    ik = PlanarArmIK(problem.dual_arm.tool)
    out = {}
    for elbow in (1, -1):
        q = np.unwrap(ik.solve(world[:, :2], phi, elbow), axis=0)
        q -= 2 * np.pi * np.round(q.mean(axis=0) / (2 * np.pi))  # whole turns towards zero
        out[elbow] = fit_start(problem, q_work, q)
    return out


def test_the_elbow_that_meets_the_tolerance_wins_else_the_faster(scene, problem):
    """Both elbows within the tolerance (the shipped 5 mm): the smaller t_f(theta0), as before.
    A tolerance between the two branches' errors: the branch within it, whatever its t_f, and
    ``tried`` says what the other misses."""
    from redundant_mbd import MinTimeProblem

    phi = scene.tool_angles[0]
    guess = scene.initial_guess(phi)
    errors = {e: float(problem.max_error(t)) for e, t in _elbows(problem, scene, phi).items()}
    durations = {e: float(problem.duration(t)) for e, t in _elbows(problem, scene, phi).items()}
    assert guess.elbow == min(durations, key=durations.get)
    assert guess.branch == f"elbow {guess.elbow:+d}" and guess.verification.feasible
    low, high = sorted(errors.values())
    assert high - low > 1e-5  # the premise: the branches' fit errors differ
    tight = MinTimeProblem(problem.dual_arm, problem.path, 0.5 * (low + high))
    chosen = initial_guess(
        tight, phi, np.asarray(scene.workpiece_tcp_xyz), np.asarray(scene.workpiece_tcp_rpy)
    )
    assert chosen.elbow == min(errors, key=errors.get)
    assert chosen.verification.feasible
    ((branch, why),) = chosen.tried
    assert branch == f"elbow {-chosen.elbow:+d}" and why.startswith("error ") and "over" in why
    # Neither within the tolerance: the nearer one.
    tighter = MinTimeProblem(problem.dual_arm, problem.path, 0.5 * low)
    nearest = initial_guess(
        tighter, phi, np.asarray(scene.workpiece_tcp_xyz), np.asarray(scene.workpiece_tcp_rpy)
    )
    assert nearest.elbow == min(errors, key=errors.get) and not nearest.verification.feasible


def test_shortfalls_say_what_feasible_says(scene, problem, guesses, spatial_urdf):
    """A verification's shortfalls are empty exactly when it is feasible, and each amount is its
    definition: the error over the tolerance, the angle over the angle tolerance, the clearance
    missing (the pair named), the position limit passed."""
    from conftest import make_orientation_problem
    from redundant_mbd import MinTimeProblem

    ver = problem.verify(guesses[0].theta0)
    assert ver.feasible and ver.shortfalls() == () and ver.violation == 0.0
    tight = MinTimeProblem(problem.dual_arm, problem.path, 0.001)
    ver = tight.verify(guesses[0].theta0)
    ((error,),) = [ver.shortfalls()]
    assert not ver.feasible and error.constraint == "error"
    assert error.amount == pytest.approx(ver.max_error - 0.001, rel=1e-12)
    assert ver.violation == pytest.approx(error.amount / 0.001, rel=1e-12)
    assert str(error) == f"error {1e3 * error.amount:.3g} mm over"
    oriented, theta = make_orientation_problem(spatial_urdf, tol=0.05)
    const = int(np.flatnonzero(np.all(np.isclose(oriented.p0, 1.0), axis=0))[0])
    bent = theta.copy()
    bent[-1, const] += 0.4  # the last joint turned: the tool axis leaves the normals
    ver = oriented.verify(bent)
    names = [s.constraint for s in ver.shortfalls()]
    assert not ver.feasible and "angle" in names
    angle = ver.shortfalls()[names.index("angle")]
    assert angle.amount == pytest.approx(ver.max_angle_error - 0.05, rel=1e-12)
    theta = guesses[0].theta0  # within every position limit (the fan-blade's start 0)
    const = int(np.flatnonzero(np.all(np.isclose(problem.p0, 1.0), axis=0))[0])
    past = theta.copy()
    j = 0
    past[j, const] += (problem.upper[j] - problem_joint_max(problem, theta, j)) + 0.01
    ver = problem.verify(past)
    limit = [s for s in ver.shortfalls() if s.constraint == "position limit"]
    assert limit and limit[0].amount == pytest.approx(ver.position_violation, rel=1e-12)
    assert limit[0].amount == pytest.approx(0.01, abs=1e-9)


def problem_joint_max(problem, theta, j):
    """The largest position of joint ``j`` at the path points."""
    return float(problem.joint_positions(theta)[j].max())


def test_central_turns_leave_each_revolute_joint_the_most_room():
    """A revolute joint a turn from the middle of a +-2 pi range comes back by 2 pi (every body
    where it was: cos and sin of the angle unchanged), one that a turn would take past a limit
    stays, and a prismatic joint never turns."""
    from redundant_mbd.turns import central_turns

    lower, upper = np.array([-2 * np.pi, -2.5, -1.0]), np.array([2 * np.pi, 2.5, 1.0])
    q = np.array([[6.20, 2.2, 0.5], [6.25, 2.3, 0.6], [6.10, 2.4, 0.7]])
    out = central_turns(q, lower, upper, np.array([False, False, True]))
    np.testing.assert_allclose(out[:, 0], q[:, 0] - 2 * np.pi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.cos(out[:, 0]), np.cos(q[:, 0]), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out[:, 1:], q[:, 1:])  # no room a turn away; prismatic
    room = np.minimum(out[:, 0].min() - lower[0], upper[0] - out[:, 0].max())
    assert room > 2.0  # was 0.03 rad from the upper limit
