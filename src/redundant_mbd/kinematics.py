"""Batched forward kinematics of serial chains compiled from Pinocchio models.

Pinocchio evaluates one configuration per call; the solver needs the relative chain at
``samples x path points`` configurations per step. :class:`SerialChain` compiles a Pinocchio arm
into a list of constant placements interleaved with joint motions about the local z axis (a
revolute joint about any axis ``a`` is ``A Rz(q) A^T`` with ``A e_z = a``, so the constant rotations
absorb the axes), and evaluates it for many configurations at once with NumPy.

Arrays are *component-major* inside this module: configurations ``q`` have shape ``(n_joints, M)``,
positions ``(3, M)`` and rotations ``(3, 3, M)`` for ``M`` configurations, so that every arithmetic
step runs over one long contiguous vector. This is the reference evaluator the fast paths are tested
against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robot import Arm

_IDENTITY = np.eye(3)


def _align_z(axis: np.ndarray) -> np.ndarray:
    """A rotation ``A`` with ``A @ [0, 0, 1] = axis`` (axis of unit length)."""
    a = axis / np.linalg.norm(axis)
    if np.allclose(a, [0.0, 0.0, 1.0], atol=1e-12):
        return np.eye(3)
    if np.allclose(a, [0.0, 0.0, -1.0], atol=1e-12):
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross([0.0, 0.0, 1.0], a)
    return np.asarray(pin.exp3(v / np.linalg.norm(v) * np.arccos(np.clip(a[2], -1.0, 1.0))))


def _joint_axis(joint: pin.JointModel) -> tuple[np.ndarray, bool]:
    """(unit axis in the joint frame, is_prismatic) of a supported 1-DoF joint."""
    name = joint.shortname()
    prismatic = name.startswith("JointModelP")
    if name.endswith("Unaligned"):
        axis = np.array(joint.extract().axis, dtype=float)
    else:
        axis = np.array(
            {"X": [1.0, 0.0, 0.0], "Y": [0.0, 1.0, 0.0], "Z": [0.0, 0.0, 1.0]}[name[-1]]
        )
    return axis / np.linalg.norm(axis), prismatic


@dataclass(frozen=True)
class SerialChain:
    """A serial chain as constant placements and joint motions about the local z axis.

    The tool frame in the world is
    ``T = F_0 J_0(q_0) F_1 J_1(q_1) ... J_{n-1}(q_{n-1}) F_n`` where ``F_k = (rotations[k],
    translations[k])`` are constant and ``J_k`` is a rotation about z (revolute) or a translation
    along z (prismatic). ``F_0`` includes the arm's base placement.

    Attributes:
        rotations: Constant rotations, shape (n_joints + 1, 3, 3).
        translations: Constant translations, shape (n_joints + 1, 3), in metres.
        prismatic: Joint kinds, shape (n_joints,), ``True`` for prismatic.
    """

    rotations: np.ndarray
    translations: np.ndarray
    prismatic: np.ndarray

    @property
    def n_joints(self) -> int:
        return int(self.prismatic.shape[0])

    @classmethod
    def from_arm(cls, arm: Arm) -> SerialChain:
        """Compile an :class:`~redundant_mbd.robot.Arm` (base placement and TCP frame included)."""
        model = arm.model
        rotations, translations, prismatic = [], [], []
        previous = pin.SE3(arm.base)  # accumulated constant placement before the next joint
        for i in range(1, model.njoints):
            axis, is_prismatic = _joint_axis(model.joints[i])
            align = pin.SE3(_align_z(axis), np.zeros(3))
            fixed = previous * model.jointPlacements[i] * align
            rotations.append(np.array(fixed.rotation))
            translations.append(np.array(fixed.translation))
            prismatic.append(is_prismatic)
            previous = align.inverse()
        tip = previous * model.frames[arm.tcp_frame_id].placement
        rotations.append(np.array(tip.rotation))
        translations.append(np.array(tip.translation))
        return cls(
            rotations=np.array(rotations),
            translations=np.array(translations),
            prismatic=np.array(prismatic, dtype=bool),
        )

    def forward(
        self, q: np.ndarray, with_axes: bool = False
    ) -> tuple[np.ndarray, np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
        """Tool frames of ``M`` configurations.

        Args:
            q: Joint positions, shape (n_joints, M), component-major.
            with_axes: Also return, per joint, its world z axis and origin (for Jacobians).

        Returns:
            ``(R, p, axes)``: rotations (3, 3, M), positions (3, M) in the world, and a list of
            ``(z, o)`` pairs of shape (3, M) per joint (empty unless ``with_axes``).
        """
        dtype = np.result_type(q.dtype, np.float32)
        m = q.shape[1]
        rot = np.broadcast_to(self.rotations[0].astype(dtype)[:, :, None], (3, 3, m)).copy()
        pos = np.broadcast_to(self.translations[0].astype(dtype)[:, None], (3, m)).copy()
        axes: list[tuple[np.ndarray, np.ndarray]] = []
        for k in range(self.n_joints):
            if with_axes:
                axes.append((rot[:, 2].copy(), pos.copy()))
            qk = q[k]
            if self.prismatic[k]:
                pos += rot[:, 2] * qk
            else:
                c, s = np.cos(qk), np.sin(qk)
                x = rot[:, 0].copy()
                rot[:, 0] = x * c + rot[:, 1] * s
                rot[:, 1] = rot[:, 1] * c - x * s
            rot, pos = _compose_constant(rot, pos, self.rotations[k + 1], self.translations[k + 1])
        return rot, pos, axes


def _compose_constant(
    rot: np.ndarray, pos: np.ndarray, r_fixed: np.ndarray, t_fixed: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(rot, pos) * (r_fixed, t_fixed)`` for component-major ``rot`` (3, 3, M), ``pos`` (3, M)."""
    if np.any(t_fixed != 0.0):
        pos = pos + np.einsum("ijm,j->im", rot, t_fixed.astype(rot.dtype))
    if not np.array_equal(r_fixed, _IDENTITY):
        rot = np.einsum("ikm,kj->ijm", rot, r_fixed.astype(rot.dtype))
    return rot, pos


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b, axis=0)`` for component-major arrays (3, ...), broadcast: the same
    products and differences, without ``np.cross``'s axis moves, as costly as the arithmetic on
    arrays of this size (docs/benchmarks.md#scp)."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@dataclass(frozen=True)
class DualChain:
    """The relative chain tB -> bB -> bA -> tA of a workpiece arm B and a tool arm A.

    Configurations stack the workpiece arm's joints first: ``q = [q_workpiece, q_tool]``.
    ``relative position = R_B^T (p_A - p_B)``: the tool TCP origin in the workpiece TCP frame.
    """

    workpiece: SerialChain
    tool: SerialChain

    @property
    def n_workpiece(self) -> int:
        return self.workpiece.n_joints

    @property
    def n_tool(self) -> int:
        return self.tool.n_joints

    @property
    def n_joints(self) -> int:
        return self.n_workpiece + self.n_tool

    def relative_position_cm(self, q: np.ndarray) -> np.ndarray:
        """Relative positions, component-major: ``q`` (n_joints, M) -> (3, M), metres."""
        nb = self.n_workpiece
        rot_b, pos_b, _ = self.workpiece.forward(q[:nb])
        _, pos_a, _ = self.tool.forward(q[nb:])
        diff = pos_a - pos_b
        return np.einsum("jim,jm->im", rot_b, diff)

    def relative_axis_cm(self, q: np.ndarray, axis: np.ndarray) -> np.ndarray:
        """The tool TCP frame's ``axis`` (3,) in the workpiece TCP frame, component-major:
        ``q`` (n_joints, M) -> (3, M), unit vectors ``R_B^T R_A axis``."""
        nb = self.n_workpiece
        rot_b, _, _ = self.workpiece.forward(q[:nb])
        rot_a, _, _ = self.tool.forward(q[nb:])
        world = np.einsum("ijm,j->im", rot_a, axis)
        return np.einsum("jim,jm->im", rot_b, world)

    def relative_axis_jacobian_cm(
        self, q: np.ndarray, axis: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The tool axis in the workpiece TCP frame and its derivatives, component-major.

        A revolute tool joint turns the tool frame about its axis ``z`` (world), a revolute
        workpiece joint turns the workpiece frame, i.e. the tool frame seen from it, the other
        way; prismatic joints do not turn it. In the workpiece TCP frame that is the angular
        Jacobian column ``w_j = +-R_B^T z_j``, and ``da/dq_j = w_j x a``.

        Args:
            q: Joint positions, shape (n_joints, M).
            axis: The tool TCP axis, shape (3,), unit length.

        Returns:
            ``(a, da)``: unit axes (3, M) and derivatives (3, n_joints, M), workpiece columns
            first.
        """
        nb = self.n_workpiece
        rot_b, _, axes_b = self.workpiece.forward(q[:nb], with_axes=True)
        rot_a, _, axes_a = self.tool.forward(q[nb:], with_axes=True)
        a = np.einsum("jim,jm->im", rot_b, np.einsum("ijm,j->im", rot_a, axis))
        cols = [
            np.zeros_like(z) if self.workpiece.prismatic[k] else -z
            for k, (z, _) in enumerate(axes_b)
        ]
        cols += [
            np.zeros_like(z) if self.tool.prismatic[k] else z for k, (z, _) in enumerate(axes_a)
        ]
        omega = np.einsum("jim,jcm->icm", rot_b, np.stack(cols, axis=1))  # (3, n, M)
        return a, _cross(omega, a[:, None, :])

    def relative_position_jacobian_cm(
        self, q: np.ndarray, tool_only: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Relative positions and their Jacobian, component-major.

        Args:
            q: Joint positions, shape (n_joints, M).
            tool_only: Only the columns of the tool arm's joints.

        Returns:
            ``(p, J)``: positions (3, M) and Jacobian (3, n_cols, M) in the workpiece TCP frame, with
            ``n_cols = n_tool`` if ``tool_only`` else ``n_joints`` (workpiece columns first).
        """
        nb = self.n_workpiece
        rot_b, pos_b, axes_b = self.workpiece.forward(q[:nb], with_axes=not tool_only)
        _, pos_a, axes_a = self.tool.forward(q[nb:], with_axes=True)
        diff = pos_a - pos_b
        rel = np.einsum("jim,jm->im", rot_b, diff)
        cols = []
        if not tool_only:
            for k, (z, o) in enumerate(axes_b):
                cols.append(-z if self.workpiece.prismatic[k] else -_cross(z, pos_a - o))
        for k, (z, o) in enumerate(axes_a):
            cols.append(z if self.tool.prismatic[k] else _cross(z, pos_a - o))
        world = np.stack(cols, axis=1)  # (3, n_cols, M)
        jac = np.einsum("jim,jcm->icm", rot_b, world)
        return rel, jac

    def relative_position(self, q: np.ndarray) -> np.ndarray:
        """Relative positions for configurations ``q`` of shape (..., n_joints) -> (..., 3)."""
        q = np.asarray(q)
        flat = q.reshape(-1, q.shape[-1]).T
        return self.relative_position_cm(np.ascontiguousarray(flat)).T.reshape(*q.shape[:-1], 3)

    def relative_position_jacobian(
        self, q: np.ndarray, tool_only: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions (..., 3) and Jacobians (..., 3, n_cols) for ``q`` of shape (..., n_joints)."""
        q = np.asarray(q)
        flat = np.ascontiguousarray(q.reshape(-1, q.shape[-1]).T)
        rel, jac = self.relative_position_jacobian_cm(flat, tool_only=tool_only)
        lead = q.shape[:-1]
        return rel.T.reshape(*lead, 3), np.moveaxis(jac, -1, 0).reshape(*lead, 3, jac.shape[1])
