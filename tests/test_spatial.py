"""Spatial arms: numerical IK, example-robot-data models, locked joints and a two-UR5 solve."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import ROOT
from redundant_mbd import Arm, MBDSettings, Scene, UnsupportedModelError, URDFError, solve_mbd
from redundant_mbd.initial_guess import numerical_ik, tool_path_in_world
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
needs_erd = pytest.mark.skipif(not HAVE_ERD, reason="example-robot-data not installed ([robots])")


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
    problem = scene.problem
    guess = scene.initial_guess(scene.starts[0])
    # The IK reaches every path point with the start's orientation (the guess's only error is
    # the basis fit).
    world = tool_path_in_world(problem, guess.q_workpiece)
    rotation = pin.rpy.rpyToMatrix(np.array(scene.starts[0]))
    for i in range(0, problem.n_points, 7):
        placement = problem.dual_arm.tool.tcp_placement(guess.q_ik[i])
        assert np.linalg.norm(placement.translation - world[i]) < 1e-6
        assert np.linalg.norm(pin.log3(placement.rotation.T @ rotation)) < 1e-6
    assert guess.max_error < 1e-4
    result = solve_mbd(problem, guess.theta0, MBDSettings(steps=30, samples=64, spread=0.03), rng=0)
    assert result.feasible and result.max_error <= problem.tolerance
    assert result.duration < guess.duration
