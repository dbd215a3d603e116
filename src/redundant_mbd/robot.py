"""One arm: a Pinocchio model loaded from URDF, a TCP frame, a base placement and joint limits."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from .constants import DEFAULT_JERK_RAMP_TIME
from .exceptions import FrameNotFound, LimitsError, UnsupportedModelError, URDFError
from .urdf import validate_urdf

logger = logging.getLogger(__name__)

#: Pinocchio joint models the library can compile into a batched chain.
SUPPORTED_JOINTS = (
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
)


#: Robots of the ``example-robot-data`` package that scenes can name as ``example-robot-data:NAME``
#: (URDF path below the package's ``robots`` folder).
EXAMPLE_ROBOTS = {
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
}
EXAMPLE_ROBOT_PREFIX = "example-robot-data:"


def example_robot_data_dir() -> Path:
    """The installed ``example-robot-data`` share folder (holding ``robots/``).

    Raises:
        URDFError: The package is not installed.
    """
    import site
    import sysconfig

    roots = [sysconfig.get_paths()["purelib"], *site.getsitepackages()]
    for root in roots:
        share = Path(root) / "cmeel.prefix" / "share" / "example-robot-data"
        if (share / "robots").is_dir():
            return share
    raise URDFError(
        "example-robot-data is not installed: pip install 'redundant_mbd[robots]' "
        "(or pip install example-robot-data)"
    )


def resolve_urdf(spec: str, base_dir: Path) -> tuple[Path, tuple[str, ...]]:
    """A scene's ``urdf`` value -> (URDF file, package directories for ``package://`` meshes).

    ``example-robot-data:NAME`` names a robot of that package (see :data:`EXAMPLE_ROBOTS`);
    anything else is a file path relative to ``base_dir``.
    """
    if spec.startswith(EXAMPLE_ROBOT_PREFIX):
        name = spec[len(EXAMPLE_ROBOT_PREFIX) :]
        if name not in EXAMPLE_ROBOTS:
            raise URDFError(f"unknown robot {name!r} in {spec!r}; known: {sorted(EXAMPLE_ROBOTS)}")
        share = example_robot_data_dir()
        return share / "robots" / EXAMPLE_ROBOTS[name], (str(share.parent),)
    return (base_dir / spec).resolve(), ()


def placement_from_xyz_rpy(
    xyz: Sequence[float] | np.ndarray, rpy: Sequence[float] | np.ndarray
) -> pin.SE3:
    """An SE(3) placement from a translation (m) and roll-pitch-yaw angles (rad), URDF convention.

    Args:
        xyz: Translation, shape (3,), in metres.
        rpy: Roll, pitch, yaw, shape (3,), in radians (``R = Rz(yaw) Ry(pitch) Rx(roll)``).
    """
    xyz_a = np.asarray(xyz, dtype=float).reshape(3)
    rpy_a = np.asarray(rpy, dtype=float).reshape(3)
    return pin.SE3(pin.rpy.rpyToMatrix(rpy_a), xyz_a)


def _limit_vector(
    value: Sequence[float] | np.ndarray,
    n: int,
    what: str,
    source: str,
    joint_names: Sequence[str],
) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise LimitsError(
            f"{source}: {what} needs {n} values (joints {list(joint_names)}), got {arr.tolist()}"
        )
    bad = ~np.isfinite(arr) | (arr <= 0.0)
    if bad.any():
        names = [joint_names[int(i)] for i in np.flatnonzero(bad)]
        raise LimitsError(
            f"{source}: {what} must be finite and > 0, got {arr.tolist()} (joints {names})"
        )
    return arr


class Arm:
    """A serial arm: Pinocchio model, TCP frame, base placement in the world and joint limits.

    The model's root (Pinocchio's ``universe``) is the arm's base frame; ``base`` places it in the
    world. Position and velocity limits default to the model's (the URDF's); acceleration limits
    have no URDF field and must be given. Jerk limits (no URDF field either) default to the
    acceleration limits over :data:`~redundant_mbd.constants.DEFAULT_JERK_RAMP_TIME` (the full
    acceleration built up in 50 ms).

    Args:
        model: Pinocchio model of a serial chain of 1-DoF revolute or prismatic joints.
        tcp_frame: Name of the tool centre point frame; it must hang off the last joint.
        acceleration_limits: Joint acceleration limits, shape (n_joints,), rad/s^2 or m/s^2, > 0.
        base: Placement of the base frame in the world (default: identity).
        velocity_limits: Override of the model's velocity limits, shape (n_joints,), > 0.
        position_limits: Override of the model's position limits as ``(lower, upper)``.
        jerk_limits: Joint jerk limits, shape (n_joints,), rad/s^3 or m/s^3, > 0 (default: see
            above; they bound programs' run-up and run-out and, for problems that ask, the plan).
        home: A rest configuration of the arm, shape (n_joints,), rad or m, within the position
            limits: where a program starts and ends (None: at the path's ends).
        name: A label used in messages (``"tool"``, ``"workpiece"``, ...).
        source: Where the model came from (a file name), used in messages.

    Raises:
        FrameNotFound: ``tcp_frame`` is not a frame of the model.
        UnsupportedModelError: The model is not a serial chain of supported 1-DoF joints.
        LimitsError: A limit vector has the wrong length or a non-positive / non-finite value.
    """

    def __init__(
        self,
        model: pin.Model,
        tcp_frame: str,
        acceleration_limits: Sequence[float] | np.ndarray,
        base: pin.SE3 | None = None,
        velocity_limits: Sequence[float] | np.ndarray | None = None,
        position_limits: tuple[Sequence[float], Sequence[float]] | None = None,
        name: str = "arm",
        source: str = "<model>",
        jerk_limits: Sequence[float] | np.ndarray | None = None,
        home: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.name = name
        self.source = source
        self.base = pin.SE3.Identity() if base is None else pin.SE3(base)

        for i in range(1, model.njoints):
            joint = model.joints[i]
            if joint.shortname() not in SUPPORTED_JOINTS:
                raise UnsupportedModelError(
                    f"{source}: joint {model.names[i]!r} is a {joint.shortname()}; supported are "
                    "1-DoF revolute and prismatic joints (continuous, floating and planar joints are "
                    "not)"
                )
            if model.parents[i] != i - 1:
                raise UnsupportedModelError(
                    f"{source}: joint {model.names[i]!r} does not follow joint "
                    f"{model.names[i - 1]!r}: the model is not a serial chain"
                )
        if model.njoints < 2:
            raise UnsupportedModelError(f"{source}: the model has no moving joint")

        frame_names = [f.name for f in model.frames]
        if not model.existFrame(tcp_frame):
            raise FrameNotFound(tcp_frame, frame_names, source)
        self.tcp_frame = tcp_frame
        self.tcp_frame_id = model.getFrameId(tcp_frame)
        if self.tcp_frame_id >= model.nframes:  # getFrameId returns nframes for unknown names
            raise FrameNotFound(tcp_frame, frame_names, source)
        parent = model.frames[self.tcp_frame_id].parentJoint
        if parent != model.njoints - 1:
            raise UnsupportedModelError(
                f"{source}: TCP frame {tcp_frame!r} hangs off joint {model.names[parent]!r}, not the "
                f"last joint {model.names[model.njoints - 1]!r}; lock or remove the joints after it"
            )

        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        n = self.n_joints
        if position_limits is None:
            lower = np.array(model.lowerPositionLimit, dtype=float)
            upper = np.array(model.upperPositionLimit, dtype=float)
        else:
            lower = np.asarray(position_limits[0], dtype=float)
            upper = np.asarray(position_limits[1], dtype=float)
        if lower.shape != (n,) or upper.shape != (n,):
            raise LimitsError(
                f"{source}: position limits need {n} values each (joints {list(self.joint_names)})"
            )
        bad = ~np.isfinite(lower) | ~np.isfinite(upper) | (lower >= upper)
        if bad.any():
            names = [self.joint_names[i] for i in np.flatnonzero(bad)]
            raise LimitsError(
                f"{source}: position limits of joints {names} are missing or empty "
                f"(lower {lower[bad].tolist()}, upper {upper[bad].tolist()})"
            )
        self.lower = lower
        self.upper = upper
        vel = model.velocityLimit if velocity_limits is None else velocity_limits
        what = (
            "velocity limits (URDF <limit velocity>)"
            if velocity_limits is None
            else ("velocity_limits")
        )
        self.velocity_limits = _limit_vector(vel, n, what, source, self.joint_names)
        self.acceleration_limits = _limit_vector(
            acceleration_limits, n, "acceleration_limits", source, self.joint_names
        )
        self.jerk_limits = (
            self.acceleration_limits / DEFAULT_JERK_RAMP_TIME
            if jerk_limits is None
            else _limit_vector(jerk_limits, n, "jerk_limits", source, self.joint_names)
        )
        self.home = None if home is None else self.check_home(home, source)

    def check_home(self, home: Sequence[float] | np.ndarray, source: str) -> np.ndarray:
        """``home`` as a configuration, shape (n_joints,), rad or m, checked: as many numbers as
        joints, each within its position limits (``LimitsError`` naming ``source`` otherwise)."""
        try:
            q = np.asarray(home, dtype=float)
        except (TypeError, ValueError):
            raise LimitsError(
                f"{source}: home must be {self.n_joints} numbers, got {home!r}"
            ) from None
        if q.shape != (self.n_joints,):
            raise LimitsError(
                f"{source}: home needs {self.n_joints} values (joints {list(self.joint_names)}), "
                f"got {q.tolist()}"
            )
        out = ~np.isfinite(q) | (q < self.lower) | (q > self.upper)
        if out.any():
            k = int(np.flatnonzero(out)[0])
            raise LimitsError(
                f"{source}: home of joint {self.joint_names[k]!r} is {q[k]!r}, outside its "
                f"position limits [{self.lower[k]:g}, {self.upper[k]:g}]"
            )
        return q

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        tcp_frame: str,
        acceleration_limits: Sequence[float] | np.ndarray,
        base_xyz: Sequence[float] = (0.0, 0.0, 0.0),
        base_rpy: Sequence[float] = (0.0, 0.0, 0.0),
        velocity_limits: Sequence[float] | np.ndarray | None = None,
        position_limits: tuple[Sequence[float], Sequence[float]] | None = None,
        name: str = "arm",
        package_dirs: Sequence[str | Path] = (),
        locked_joints: dict[str, float] | None = None,
        jerk_limits: Sequence[float] | np.ndarray | None = None,
        home: Sequence[float] | np.ndarray | None = None,
    ) -> Arm:
        """Load an arm from a URDF file (validated with yourdfpy first, then parsed by Pinocchio).

        Args:
            path: URDF file.
            tcp_frame: TCP frame name (a link or a fixed joint of the URDF).
            acceleration_limits: Joint acceleration limits, shape (n_joints,), rad/s^2 or m/s^2.
            base_xyz: Base position in the world, metres.
            base_rpy: Base orientation in the world, roll-pitch-yaw in radians.
            velocity_limits: Optional override of the URDF velocity limits.
            position_limits: Optional override of the URDF position limits, ``(lower, upper)``.
            name: Label used in messages.
            package_dirs: Directories that resolve ``package://`` mesh URIs (unused for kinematics).
            locked_joints: Joints to lock at the given positions (rad or m), removed from the model
                with Pinocchio's reduced model (e.g. a gripper's fingers).
            jerk_limits: Optional joint jerk limits, shape (n_joints,), rad/s^3 or m/s^3.
            home: Optional rest configuration, shape (n_joints,), rad or m.

        Raises:
            URDFError: The file is missing or malformed.
        """
        path = Path(path)
        validate_urdf(path)
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # Pinocchio raises std::invalid_argument / RuntimeError
            raise URDFError(f"{path}: Pinocchio cannot build the model: {exc}") from exc
        if locked_joints:
            model = _lock_joints(model, locked_joints, path)
        arm = cls(
            model,
            tcp_frame,
            acceleration_limits,
            base=placement_from_xyz_rpy(base_xyz, base_rpy),
            velocity_limits=velocity_limits,
            position_limits=position_limits,
            name=name,
            source=str(path),
            jerk_limits=jerk_limits,
            home=home,
        )
        arm.urdf_path = path
        arm.package_dirs = tuple(str(p) for p in package_dirs)
        arm.locked_joints = dict(locked_joints) if locked_joints else None
        return arm

    urdf_path: Path | None = None
    package_dirs: tuple[str, ...] = ()
    locked_joints: dict[str, float] | None = None

    @property
    def n_joints(self) -> int:
        """Number of joints (= ``model.nq``)."""
        return int(self.model.nq)

    def tcp_placement(self, q: np.ndarray) -> pin.SE3:
        """World placement of the TCP frame at configuration ``q`` (shape (n_joints,)), via Pinocchio."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.base * self.data.oMf[self.tcp_frame_id]

    def tcp_jacobian(self, q: np.ndarray) -> np.ndarray:
        """TCP Jacobian at ``q``, shape (6, n_joints): linear rows (TCP origin velocity) then angular,
        both expressed in world axes (Pinocchio ``LOCAL_WORLD_ALIGNED`` rotated by the base)."""
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jac = pin.getFrameJacobian(
            self.model, self.data, self.tcp_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        rot = self.base.rotation
        out = np.empty_like(jac)
        out[:3] = rot @ jac[:3]
        out[3:] = rot @ jac[3:]
        return out

    def within_limits(self, q: np.ndarray) -> bool:
        """Whether ``q`` (shape (n_joints,)) lies within the position limits."""
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def __repr__(self) -> str:
        return (
            f"Arm(name={self.name!r}, source={self.source!r}, joints={list(self.joint_names)}, "
            f"tcp_frame={self.tcp_frame!r})"
        )


def _lock_joints(model: pin.Model, locked: dict[str, float], source: Path) -> pin.Model:
    """The reduced model with ``locked`` joints fixed at the given positions."""
    q_ref = pin.neutral(model)
    ids = []
    for name, value in locked.items():
        if not model.existJointName(name):
            raise URDFError(
                f"{source}: locked joint {name!r} not in model; joints: {list(model.names[1:])}"
            )
        jid = model.getJointId(name)
        if model.joints[jid].nq != 1:
            raise URDFError(f"{source}: locked joint {name!r} has {model.joints[jid].nq} DoF")
        q_ref[model.joints[jid].idx_q] = float(value)
        ids.append(jid)
    return pin.buildReducedModel(model, ids, q_ref)
