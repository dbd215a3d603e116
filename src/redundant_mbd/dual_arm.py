"""Two arms and their relative kinematic chain tB -> bB -> bA -> tA.

The configuration stacks the workpiece arm first, as in the paper: ``q = [q_B, q_A] =
[q_workpiece, q_tool]``. :attr:`DualArm.joints` names every entry in that order.

The relative pose ``k(q)`` is the tool TCP frame (A) expressed in the workpiece TCP frame (B):
``T_rel = (T_world_B)^-1 T_world_A``. Because the desired path is written in B's TCP frame, it does
not depend on where or how the part is held.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from .kinematics import DualChain, SerialChain
from .robot import Arm


@dataclass(frozen=True)
class JointRef:
    """One entry of the stacked configuration: which arm, which joint."""

    arm: str  # "tool" or "workpiece"
    name: str


class DualArm:
    """A tool arm A and a workpiece arm B.

    Args:
        tool: The arm whose TCP traces the path (A).
        workpiece: The arm that holds the part; the path is expressed in its TCP frame (B).
    """

    def __init__(self, tool: Arm, workpiece: Arm) -> None:
        self.tool = tool
        self.workpiece = workpiece

    @property
    def n_joints(self) -> int:
        return self.workpiece.n_joints + self.tool.n_joints

    @property
    def workpiece_slice(self) -> slice:
        """Indices of the workpiece arm's joints in ``q``."""
        return slice(0, self.workpiece.n_joints)

    @property
    def tool_slice(self) -> slice:
        """Indices of the tool arm's joints in ``q``."""
        return slice(self.workpiece.n_joints, self.n_joints)

    @property
    def joints(self) -> tuple[JointRef, ...]:
        """Every joint of ``q`` in order: the workpiece arm's, then the tool arm's."""
        return tuple(JointRef("workpiece", n) for n in self.workpiece.joint_names) + tuple(
            JointRef("tool", n) for n in self.tool.joint_names
        )

    @property
    def joint_names(self) -> tuple[str, ...]:
        """``"workpiece/<name>"`` and ``"tool/<name>"`` labels in the order of ``q``."""
        return tuple(f"{j.arm}/{j.name}" for j in self.joints)

    def _stack(self, tool_value: np.ndarray, workpiece_value: np.ndarray) -> np.ndarray:
        return np.concatenate([workpiece_value, tool_value])

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits, shape (n_joints,)."""
        return self._stack(self.tool.lower, self.workpiece.lower)

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits, shape (n_joints,)."""
        return self._stack(self.tool.upper, self.workpiece.upper)

    @property
    def velocity_limits(self) -> np.ndarray:
        """Symmetric velocity limits, shape (n_joints,), rad/s or m/s."""
        return self._stack(self.tool.velocity_limits, self.workpiece.velocity_limits)

    @property
    def acceleration_limits(self) -> np.ndarray:
        """Symmetric acceleration limits, shape (n_joints,), rad/s^2 or m/s^2."""
        return self._stack(self.tool.acceleration_limits, self.workpiece.acceleration_limits)

    @property
    def jerk_limits(self) -> np.ndarray:
        """Symmetric jerk limits, shape (n_joints,), rad/s^3 or m/s^3."""
        return self._stack(self.tool.jerk_limits, self.workpiece.jerk_limits)

    def split(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(q_tool, q_workpiece)`` from a stacked configuration of shape (n_joints,)."""
        q = np.asarray(q, dtype=float)
        return q[self.tool_slice], q[self.workpiece_slice]

    def stack(self, q_tool: np.ndarray, q_workpiece: np.ndarray) -> np.ndarray:
        """Stacked configuration ``[q_workpiece, q_tool]``."""
        return self._stack(np.asarray(q_tool, float), np.asarray(q_workpiece, float))

    # --- reference evaluation with Pinocchio, one configuration at a time -------------------------

    def relative_placement(self, q: np.ndarray) -> pin.SE3:
        """Tool TCP frame in the workpiece TCP frame at ``q`` (shape (n_joints,)), via Pinocchio."""
        q_tool, q_work = self.split(q)
        return self.workpiece.tcp_placement(q_work).actInv(self.tool.tcp_placement(q_tool))

    def relative_position(self, q: np.ndarray) -> np.ndarray:
        """``k(q)``: tool TCP position in the workpiece TCP frame, shape (3,), metres."""
        return np.array(self.relative_placement(q).translation)

    def relative_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Relative Jacobian at ``q``, shape (6, n_joints), in the workpiece TCP frame.

        Rows 0-2 map joint velocities to the velocity of the tool TCP origin relative to the
        workpiece TCP frame; rows 3-5 to the relative angular velocity. Columns follow ``q``.
        """
        q_tool, q_work = self.split(q)
        oMa = self.tool.tcp_placement(q_tool)
        oMb = self.workpiece.tcp_placement(q_work)
        ja = self.tool.tcp_jacobian(q_tool)
        jb = self.workpiece.tcp_jacobian(q_work)
        r = oMa.translation - oMb.translation
        rt = oMb.rotation.T
        jac = np.zeros((6, self.n_joints))
        nb = self.workpiece.n_joints
        # d/dt [R_B^T (p_A - p_B)] = R_B^T (v_A - v_B + r x w_B)
        jac[:3, :nb] = rt @ (-jb[:3] + pin.skew(r) @ jb[3:])
        jac[3:, :nb] = -rt @ jb[3:]
        jac[:3, nb:] = rt @ ja[:3]
        jac[3:, nb:] = rt @ ja[3:]
        return jac

    @cached_property
    def chain(self) -> DualChain:
        """The relative chain compiled for batched evaluation (see :mod:`redundant_mbd.kinematics`)."""
        return DualChain(
            workpiece=SerialChain.from_arm(self.workpiece), tool=SerialChain.from_arm(self.tool)
        )

    def __repr__(self) -> str:
        return f"DualArm(tool={self.tool!r}, workpiece={self.workpiece!r})"
