"""URDF validation and inspection with yourdfpy, before Pinocchio parses the file.

Pinocchio's URDF parser reports problems through C++ exceptions with little context, or silently
accepts odd models. :func:`inspect_urdf` reads the file with yourdfpy first, collects its validation
errors, and checks what a serial arm needs (a tree with one root, known joint types, joint limits),
so that users get a readable one-line error naming the file and the joint or link at fault.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from .exceptions import URDFError

logger = logging.getLogger(__name__)

#: URDF joint types with one degree of freedom that the chain compiler understands.
MOVING_JOINT_TYPES = ("revolute", "prismatic", "continuous")


@dataclass(frozen=True)
class JointInfo:
    """One URDF joint as written in the file.

    Attributes:
        name: Joint name.
        type: URDF joint type (``revolute``, ``prismatic``, ``continuous``, ``fixed``, ...).
        parent: Parent link name.
        child: Child link name.
        axis: Joint axis in the joint frame, shape (3,), as written (not normalised).
        lower: Lower position limit (rad or m), or ``None`` if absent.
        upper: Upper position limit (rad or m), or ``None`` if absent.
        velocity: Velocity limit (rad/s or m/s), or ``None`` if absent.
    """

    name: str
    type: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float | None
    upper: float | None
    velocity: float | None


@dataclass(frozen=True)
class URDFInfo:
    """What :func:`inspect_urdf` found in a URDF file.

    Attributes:
        path: The file.
        robot_name: The ``<robot name=...>`` attribute.
        links: Link names in file order.
        joints: All joints in file order, fixed ones included.
        root: The root link (the arm's base frame).
    """

    path: Path
    robot_name: str
    links: tuple[str, ...]
    joints: tuple[JointInfo, ...]
    root: str

    @property
    def moving_joints(self) -> tuple[JointInfo, ...]:
        """Joints with one degree of freedom, in file order."""
        return tuple(j for j in self.joints if j.type in MOVING_JOINT_TYPES)

    def format_table(self) -> str:
        """A human-readable table of joints, limits and links (for ``redundant-mbd inspect``)."""

        def fmt(value: float | None) -> str:
            return "-" if value is None else f"{value:.4g}"

        lines = [f"robot {self.robot_name!r} ({self.path})", f"root link: {self.root}", ""]
        header = f"{'joint':<24} {'type':<10} {'lower':>9} {'upper':>9} {'velocity':>9}  axis"
        lines.append(header)
        lines.append("-" * len(header))
        for j in self.joints:
            axis = " ".join(f"{a:g}" for a in j.axis) if j.type in MOVING_JOINT_TYPES else ""
            lines.append(
                f"{j.name:<24} {j.type:<10} {fmt(j.lower):>9} {fmt(j.upper):>9} "
                f"{fmt(j.velocity):>9}  {axis}"
            )
        lines.append("")
        lines.append(f"links ({len(self.links)}): " + ", ".join(self.links))
        return "\n".join(lines)


def inspect_urdf(path: str | Path) -> URDFInfo:
    """Read and validate a URDF file with yourdfpy.

    Args:
        path: The URDF file.

    Returns:
        The joints, limits and links found in the file.

    Raises:
        URDFError: The file is missing, is not well-formed XML, fails yourdfpy's validation, or is not a
            tree with a single root link.
    """
    import yourdfpy  # local import: yourdfpy pulls in trimesh, which is slow to import

    path = Path(path)
    if not path.is_file():
        raise URDFError(f"{path}: URDF file not found")
    try:  # yourdfpy silently recovers from malformed XML: check well-formedness first
        ElementTree.parse(path)
    except ElementTree.ParseError as exc:
        raise URDFError(f"{path}: cannot parse URDF (malformed XML: {exc})") from None
    except OSError as exc:
        raise URDFError(f"{path}: cannot read URDF ({exc})") from exc
    try:
        urdf = yourdfpy.URDF.load(
            str(path), build_scene_graph=False, load_meshes=False, build_collision_scene_graph=False
        )
    except Exception as exc:  # yourdfpy raises lxml, KeyError, ValueError, ... on malformed files
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise URDFError(f"{path}: cannot parse URDF ({type(exc).__name__}: {detail})") from exc

    errors: list[str] = []

    def collect(errs: list[object]) -> bool:
        errors.extend(str(e) for e in errs)
        return not errs

    urdf.validate(validation_fn=collect)
    if errors:
        raise URDFError(f"{path}: invalid URDF: {'; '.join(errors)}")

    robot = urdf.robot
    links = tuple(link.name for link in robot.links)
    for j in robot.joints:
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise URDFError(
                    f"{path}: joint {j.name!r} has {role} link {link!r}, which is not defined"
                )
    children = {j.child for j in robot.joints}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise URDFError(f"{path}: expected one root link, found {len(roots)}: {roots}")

    joints = []
    for j in robot.joints:
        limit = j.limit
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        if j.type in MOVING_JOINT_TYPES and not np.linalg.norm(axis) > 0.0:
            raise URDFError(f"{path}: joint {j.name!r} has a zero axis")
        joints.append(
            JointInfo(
                name=j.name,
                type=j.type,
                parent=j.parent,
                child=j.child,
                axis=(float(axis[0]), float(axis[1]), float(axis[2])),
                lower=None if limit is None or limit.lower is None else float(limit.lower),
                upper=None if limit is None or limit.upper is None else float(limit.upper),
                velocity=None if limit is None or limit.velocity is None else float(limit.velocity),
            )
        )
    logger.debug("%s: %d links, %d joints", path, len(links), len(joints))
    return URDFInfo(
        path=path, robot_name=robot.name, links=links, joints=tuple(joints), root=roots[0]
    )


def validate_urdf(path: str | Path) -> None:
    """:func:`inspect_urdf`'s checks, once per file content: a URDF that passed them is
    remembered by the SHA-256 of its bytes, this module and yourdfpy's version (an empty file
    under :func:`redundant_mbd.cache.kernel_directory`), so that loading it again skips yourdfpy
    and trimesh (more than a second to import: the command line's start-up).

    Raises:
        URDFError: As :func:`inspect_urdf` (a file that fails is never remembered).
    """
    import hashlib
    from importlib import metadata

    from .cache import kernel_directory

    path = Path(path)
    try:
        digest = hashlib.sha256(path.read_bytes())
        digest.update(Path(__file__).read_bytes())
        digest.update(metadata.version("yourdfpy").encode())
        marker = kernel_directory() / "valid-urdf" / digest.hexdigest()
    except (OSError, metadata.PackageNotFoundError):
        inspect_urdf(path)  # its own error for a file that cannot be read
        return
    if marker.exists():
        return
    inspect_urdf(path)
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
    except OSError:  # a read-only cache: validate every time
        pass
