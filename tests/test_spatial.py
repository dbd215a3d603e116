"""Spatial arms: numerical IK, example-robot-data models, locked joints and a two-UR5 solve."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import ROOT, make_orientation_problem
from redundant_mbd import Arm, MBDSettings, Scene, UnsupportedModelError, URDFError, solve_mbd
from redundant_mbd.initial_guess import _tool_rotations, numerical_ik, tool_path_in_world
from redundant_mbd.robot import example_robot_data_dir, resolve_urdf


def test_numerical_ik_reaches_reachable_poses(spatial_urdf, rng):
    arm = Arm.from_urdf(
        spatial_urdf, "tool", [1.0] * 4, base_xyz=(0.2, 0.1, 0.0), base_rpy=(0.0, 0.3, 1.0)
    )
    for _ in range(5):
        q_true = rng.uniform(0.8 * arm.lower, 0.8 * arm.upper)
        target = arm.tcp_placement(q_true)
        q, res = numerical_ik(
            arm, target, q_true + rng.normal(scale=0.1, size=4), position_only=True
        )
        assert res < 1e-6
        assert np.linalg.norm(arm.tcp_placement(q).translation - target.translation) < 1e-6
        assert np.all(q >= arm.lower) and np.all(q <= arm.upper)


def test_unknown_example_robot():
    with pytest.raises(URDFError, match=r"unknown robot 'ur55'.*known: \['panda'"):
        resolve_urdf("example-robot-data:ur55", ROOT)


def test_locked_joint_errors(spatial_urdf):
    with pytest.raises(URDFError, match="locked joint 'j9' not in model"):
        Arm.from_urdf(spatial_urdf, "tool", [1.0] * 3, locked_joints={"j9": 0.0})
    arm = Arm.from_urdf(spatial_urdf, "tool", [1.0] * 3, locked_joints={"j3": 0.1})
    assert arm.joint_names == ("j1", "j2", "j4")
    # Locking j3 at 0.1 equals the full model with q3 = 0.1.
    full = Arm.from_urdf(spatial_urdf, "tool", [1.0] * 4)
    q = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(
        arm.tcp_placement(q).translation,
        full.tcp_placement(np.array([0.3, -0.2, 0.1, 0.5])).translation,
        atol=1e-12,
    )


try:
    example_robot_data_dir()
    HAVE_ERD = True
except URDFError:
    HAVE_ERD = False
needs_erd = pytest.mark.skipif(
    not HAVE_ERD, reason="needs example-robot-data: pip install '.[robots]'"
)


@needs_erd
def test_panda_with_locked_fingers_is_a_serial_arm():
    path, dirs = resolve_urdf("example-robot-data:panda", ROOT)
    with pytest.raises(UnsupportedModelError, match=r"not a serial chain|hangs off"):
        Arm.from_urdf(path, "panda_hand_tcp", [10.0] * 9)
    arm = Arm.from_urdf(
        path,
        "panda_hand_tcp",
        [10.0] * 7,
        package_dirs=dirs,
        locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
    )
    assert arm.n_joints == 7
    data = arm.model.createData()
    q = pin.neutral(arm.model)
    pin.framesForwardKinematics(arm.model, data, q)
    assert np.isfinite(data.oMf[arm.tcp_frame_id].translation).all()


@needs_erd
def test_two_ur5_initial_guess_and_reduced_solve():
    scene = Scene.load(ROOT / "robots" / "two_ur5_helix.toml")
    # The scene's [collision] table is the subject of test_collision.py and of the test of the
    # alternatives below, not of this test.
    problem = scene.problem.without_collision()
    guess = scene.initial_guess(scene.starts[0])
    # The IK reaches every path point with the target orientation (the start's, turned onto the
    # path's normals); the guess's only error is the basis fit.
    world = tool_path_in_world(problem, guess.q_workpiece)
    rotations = _tool_rotations(problem, guess.q_workpiece, np.array(scene.starts[0]))
    for i in range(0, problem.n_points, 7):
        placement = problem.dual_arm.tool.tcp_placement(guess.q_ik[i])
        assert np.linalg.norm(placement.translation - world[i]) < 1e-6
        assert np.linalg.norm(pin.log3(placement.rotation.T @ rotations[i])) < 1e-6
    assert guess.max_error < 1e-4
    result = solve_mbd(problem, guess.theta0, MBDSettings(steps=30, samples=64, spread=0.03), rng=0)
    assert result.feasible and result.max_error <= problem.tolerance
    assert result.duration < guess.duration


def test_angle_errors_hand_made(spatial_urdf):
    problem, theta = make_orientation_problem(spatial_urdf)
    # On the trajectory that generated the directions: zero angle everywhere.
    np.testing.assert_allclose(problem.angle_errors(theta), 0.0, atol=1e-6)
    # The opposite axis is at pi everywhere; an orthogonal axis at pi / 2.
    flipped, _ = make_orientation_problem(spatial_urdf, axis="-z")
    np.testing.assert_allclose(flipped.angle_errors(theta), np.pi, atol=1e-6)
    side, _ = make_orientation_problem(spatial_urdf, axis="x")
    np.testing.assert_allclose(side.angle_errors(theta), np.pi / 2, atol=1e-9)
    # Rotating the last tool joint (about an axis tilted from z) changes the angle, and the
    # batched kernels agree with the reference.
    from redundant_mbd import MinTimeProblem

    ref = MinTimeProblem(
        problem.dual_arm, problem.path, 0.01, backend="numpy", tool_axis="z", angle_tolerance=0.1
    )
    moved = np.stack([theta, theta.copy(), theta.copy()])
    moved[1, 7, -1] += 0.2
    moved[2, 7, -1] -= 0.4
    expected = ref.max_angle_error(moved)
    assert expected[0] < 1e-6 < expected[1] < expected[2]
    for precision, atol in (("float64", 1e-7), ("float32", 1e-3)):
        got = problem.evaluate(moved, precision).max_angle_error
        np.testing.assert_allclose(got, expected, atol=atol)
    ver = ref.verify(moved[2])
    assert ver.max_angle_error == pytest.approx(expected[2]) and not ver.feasible


def test_orientation_inputs(spatial_urdf, tmp_path):
    from redundant_mbd import CartesianPath, InputError, MinTimeProblem, PathError

    bad = tmp_path / "zero_normal.csv"
    bad.write_text("x,y,z,nx,ny,nz\n0,0,0,1,0,0\n1,0,0,0,0,0\n")
    with pytest.raises(PathError, match="point 1 has a normal of zero length"):
        CartesianPath.from_csv(bad)
    cols = tmp_path / "cols.csv"
    cols.write_text("x,y,z,nx\n0,0,0,1\n1,0,0,1\n")
    with pytest.raises(PathError, match="header"):
        CartesianPath.from_csv(cols)
    problem, _ = make_orientation_problem(spatial_urdf)
    with pytest.raises(InputError, match="angle_tolerance goes with a path that has normals"):
        MinTimeProblem(problem.dual_arm, problem.path, 0.01)
    with pytest.raises(InputError, match="tool_axis must be one of"):
        MinTimeProblem(problem.dual_arm, problem.path, 0.01, tool_axis="w", angle_tolerance=0.1)


@needs_erd
def test_two_ur5_orientation_task_solve():
    scene = Scene.load(ROOT / "robots" / "two_ur5_helix.toml")
    problem = scene.problem.without_collision()  # collisions: test_collision.py
    assert problem.angle_tolerance == pytest.approx(0.05)
    guess = scene.initial_guess(scene.starts[0])
    assert problem.verify(guess.theta0).max_angle_error < 1e-4  # IK puts the axis on the normals
    result = solve_mbd(problem, guess.theta0, MBDSettings(steps=20, samples=64, spread=0.03), rng=0)
    ver = problem.verify(result.theta)
    assert result.feasible and ver.max_angle_error <= 0.05 and ver.max_error <= problem.tolerance
    assert result.duration < guess.duration
    assert "angle_weight" in result.history


@needs_erd
def test_panda_ur5_scene_solves_within_both_tolerances():
    scene = Scene.load(ROOT / "robots" / "panda_ur5_helix.toml")
    problem = scene.problem
    assert problem.dual_arm.tool.n_joints == 7  # fingers locked
    guess = scene.initial_guess(scene.starts[0])
    assert problem.verify(guess.theta0).feasible
    result = solve_mbd(problem, guess.theta0, MBDSettings(steps=20, samples=64, spread=0.03), rng=0)
    assert result.feasible and result.duration < guess.duration
    assert result.verification.max_angle_error <= problem.angle_tolerance


@needs_erd
@pytest.mark.parametrize("scene_name", ["two_ur5_helix.toml", "panda_ur5_helix.toml"])
def test_example_pairs_chain_and_jacobian_match_pinocchio(scene_name, rng):
    dual = Scene.load(ROOT / "robots" / scene_name).dual_arm
    q = rng.uniform(np.maximum(dual.lower, -3), np.minimum(dual.upper, 3), size=(6, dual.n_joints))
    pos, jac = dual.chain.relative_position_jacobian(q)
    for k in range(len(q)):
        np.testing.assert_allclose(pos[k], dual.relative_position(q[k]), atol=1e-12)
        np.testing.assert_allclose(jac[k], dual.relative_jacobian(q[k])[:3], atol=1e-12)


@needs_erd
def test_a_colliding_start_is_replaced_by_a_clear_branch():
    """The two-UR5 scene's start 0 as given brings the tool arm's upper arm into the workpiece
    arm's wrist; with alternatives (the default) the start's other IK branches and twists are
    tried and a clear one is returned, which follows the same path within the tolerances and
    says what the start as given missed; without them the colliding theta0 comes back."""
    import dataclasses

    scene = Scene.load(ROOT / "robots" / "two_ur5_helix.toml")
    problem = scene.problem
    as_given = dataclasses.replace(scene, alternatives=False).initial_guess(scene.starts[0])
    ver = problem.verify(as_given.theta0)
    assert as_given.branch == "as given" and ver.min_clearance < 0  # the premise: it collides
    guess = scene.initial_guess(scene.starts[0])
    chosen = problem.verify(guess.theta0)
    assert guess.branch != "as given" and chosen.feasible
    assert chosen.min_clearance >= problem.collision.clearance
    tried = dict(guess.tried)
    assert tried["as given"].startswith("clearance ") and "short" in tried["as given"]
    # The chosen branch still follows the path with the start's orientation on the normals.
    world = tool_path_in_world(problem, guess.q_workpiece)
    for i in range(0, problem.n_points, 15):
        placement = problem.dual_arm.tool.tcp_placement(guess.q_ik[i])
        assert np.linalg.norm(placement.translation - world[i]) < 1e-6
    assert chosen.max_angle_error < 1e-4
