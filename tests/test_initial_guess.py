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
