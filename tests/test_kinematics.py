"""Relative chain and Jacobians against Pinocchio, a closed form and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import FK_ATOL, make_spatial_dual
from redundant_mbd import SerialChain


def planar_fk(q: np.ndarray, base_xy: np.ndarray, lengths=(2.0, 1.5, 1.0)):
    """Closed-form planar 3R FK (the paper's eq. for the experiment): (x, y, phi)."""
    a = np.cumsum(q, axis=-1)
    x = base_xy[0] + sum(lk * np.cos(a[..., k]) for k, lk in enumerate(lengths))
    y = base_xy[1] + sum(lk * np.sin(a[..., k]) for k, lk in enumerate(lengths))
    return x, y, a[..., -1]


def test_tcp_placement_matches_pinocchio(dual_arm, rng):
    for arm in (dual_arm.tool, dual_arm.workpiece):
        chain = SerialChain.from_arm(arm)
        q = rng.uniform(arm.lower, arm.upper, size=(20, arm.n_joints))
        rot, pos, _ = chain.forward(q.T.copy())
        for k, qk in enumerate(q):
            data = arm.model.createData()
            pin.framesForwardKinematics(arm.model, data, qk)
            ref = arm.base * data.oMf[arm.tcp_frame_id]
            np.testing.assert_allclose(pos[:, k], ref.translation, atol=1e-12)
            np.testing.assert_allclose(rot[:, :, k], ref.rotation, atol=1e-12)


def test_relative_chain_matches_planar_closed_form(dual_arm, rng):
    q = rng.uniform(-np.pi, np.pi, size=(50, 6))
    qb, qa = q[:, :3], q[:, 3:]
    xa, ya, _ = planar_fk(qa, np.array([0.0, 0.0]))
    xb, yb, phib = planar_fk(qb, np.array([0.0, 4.0]))
    # Tool TCP in the workpiece TCP frame: rotate the world difference by -phi_B.
    dx, dy = xa - xb, ya - yb
    expected = np.column_stack(
        [
            np.cos(phib) * dx + np.sin(phib) * dy,
            -np.sin(phib) * dx + np.cos(phib) * dy,
            np.zeros(len(q)),
        ]
    )
    np.testing.assert_allclose(dual_arm.chain.relative_position(q), expected, atol=1e-12)
    for k in range(5):
        np.testing.assert_allclose(dual_arm.relative_position(q[k]), expected[k], atol=1e-12)


def _fd_jacobian(fun, q, h=1e-6):
    cols = []
    for j in range(len(q)):
        dq = np.zeros_like(q)
        dq[j] = h
        cols.append((fun(q + dq) - fun(q - dq)) / (2 * h))
    return np.stack(cols, axis=-1)


def test_spatial_chain_matches_pinocchio(spatial_urdf, rng):
    dual = make_spatial_dual(spatial_urdf)
    q = rng.uniform(dual.lower, dual.upper, size=(30, dual.n_joints))
    batched = dual.chain.relative_position(q)
    for k in range(len(q)):
        ref = dual.relative_placement(q[k])
        # Independent composition from Pinocchio's own frame placements.
        qt, qw = dual.split(q[k])
        ma, mb = dual.tool.model.createData(), dual.workpiece.model.createData()
        pin.framesForwardKinematics(dual.tool.model, ma, qt)
        pin.framesForwardKinematics(dual.workpiece.model, mb, qw)
        oMa = dual.tool.base * ma.oMf[dual.tool.tcp_frame_id]
        oMb = dual.workpiece.base * mb.oMf[dual.workpiece.tcp_frame_id]
        np.testing.assert_allclose(ref.translation, (oMb.inverse() * oMa).translation, atol=1e-12)
        np.testing.assert_allclose(batched[k], ref.translation, atol=1e-12)


def test_relative_jacobian_pinocchio_and_finite_differences(spatial_urdf, rng):
    dual = make_spatial_dual(spatial_urdf)
    for _ in range(10):
        q = rng.uniform(dual.lower, dual.upper)
        jac = dual.relative_jacobian(q)
        fd = _fd_jacobian(dual.relative_position, q)
        np.testing.assert_allclose(jac[:3], fd, atol=1e-7)
        # Angular rows: finite differences of the relative rotation (log map).
        r0 = dual.relative_placement(q).rotation

        def rot_log(qq, r0=r0):
            return pin.log3(r0.T @ dual.relative_placement(qq).rotation)

        fd_ang = _fd_jacobian(rot_log, q)
        # rot_log gives the local (tool-frame) angular velocity; rotate into the workpiece frame.
        np.testing.assert_allclose(jac[3:], r0 @ fd_ang, atol=1e-6)
        _, batched = dual.chain.relative_position_jacobian(q[None])
        np.testing.assert_allclose(batched[0], jac[:3], atol=1e-12)


def test_tool_jacobian_columns_match_pinocchio(dual_arm, rng):
    q = rng.uniform(-3, 3, size=(8, 6))
    _, jt = dual_arm.chain.relative_position_jacobian(q, tool_only=True)
    _, jall = dual_arm.chain.relative_position_jacobian(q)
    np.testing.assert_allclose(jt, jall[..., 3:], atol=FK_ATOL)
    for k in range(len(q)):
        np.testing.assert_allclose(jall[k], dual_arm.relative_jacobian(q[k])[:3], atol=1e-12)


def test_frozen_workpiece_equals_single_arm_fk_in_its_frame(spatial_urdf, rng):
    dual = make_spatial_dual(spatial_urdf)
    qw = rng.uniform(dual.workpiece.lower, dual.workpiece.upper)
    oMb = dual.workpiece.tcp_placement(qw)
    for _ in range(10):
        qt = rng.uniform(dual.tool.lower, dual.tool.upper)
        single = oMb.actInv(dual.tool.tcp_placement(qt)).translation
        np.testing.assert_allclose(dual.relative_position(dual.stack(qt, qw)), single, atol=1e-12)


def test_joint_order_is_workpiece_then_tool(dual_arm):
    assert [j.arm for j in dual_arm.joints] == ["workpiece"] * 3 + ["tool"] * 3
    assert dual_arm.joint_names[0] == "workpiece/joint1"
    assert dual_arm.joint_names[3] == "tool/joint1"
    q = np.arange(6.0)
    qt, qw = dual_arm.split(q)
    np.testing.assert_array_equal(dual_arm.stack(qt, qw), q)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_batched_shapes(dual_arm, rng, dtype):
    q = rng.uniform(-1, 1, size=(4, 5, 6)).astype(dtype)
    pos = dual_arm.chain.relative_position(q)
    assert pos.shape == (4, 5, 3)
    np.testing.assert_allclose(
        pos,
        dual_arm.chain.relative_position(q.astype(float)),
        atol=1e-5 if dtype == np.float32 else 0,
    )


def test_component_major_cross_product_is_numpys(rng):
    from redundant_mbd.kinematics import _cross

    # Entries of order 1 (products of standard normals): rounding is ~1e-15, a wrong component
    # or sign is off by order 1.
    a, b = rng.normal(size=(3, 7)), rng.normal(size=(3, 7))
    np.testing.assert_allclose(_cross(a, b), np.cross(a, b, axis=0), rtol=0, atol=1e-12)
    a, b = rng.normal(size=(3, 4, 7)), rng.normal(size=(3, 1, 7))  # broadcast, as the axis uses
    np.testing.assert_allclose(_cross(a, b), np.cross(a, b, axis=0), rtol=0, atol=1e-12)
