"""The shapes of a cell's held part and static obstacles (``[[collision.part]]``,
``[[collision.obstacle]]``): primitives and meshes, their coal geometry and placement."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .decompose import DECOMPOSITIONS, DEFAULT_CONCAVITY
from .exceptions import InputError

#: Shapes of parts and obstacles and the keys each needs.
SHAPES = {
    "box": ("size",),
    "sphere": ("radius",),
    "cylinder": ("radius", "length"),
    "capsule": ("radius", "length"),
    "mesh": ("file",),
}


@dataclass(frozen=True)
class Shape:
    """A part or obstacle body: a primitive or a mesh at a placement.

    Attributes:
        kind: One of :data:`SHAPES`.
        size: Box edge lengths (x, y, z), m.
        radius: Sphere, cylinder or capsule radius, m.
        length: Cylinder or capsule length along its z axis, m.
        file: Mesh file (any format assimp reads), already resolved.
        scale: Mesh scale per axis.
        xyz: Position in its frame (part: the workpiece TCP frame; obstacle: the world), m.
        rpy: Orientation, roll-pitch-yaw, rad.
        decomposition: How a mesh is checked: ``"hull"`` (its convex hull) or ``"coacd"``
            (the union of CoACD's convex pieces, :mod:`.decompose`; the ``parts`` extra).
        concavity: CoACD's concavity threshold, in (0, 1] (smaller: more, tighter pieces).
    """

    kind: str
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    file: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    decomposition: str = "hull"
    concavity: float = DEFAULT_CONCAVITY

    def __post_init__(self) -> None:
        if self.kind not in SHAPES:
            raise InputError(f"shape {self.kind!r}: choose one of {', '.join(SHAPES)}")
        for key in SHAPES[self.kind]:
            if getattr(self, key) is None:
                raise InputError(f"a {self.kind} needs {key!r}")
        positive = {
            "size": self.size,
            "radius": self.radius,
            "length": self.length,
            "scale": self.scale if self.kind == "mesh" else None,
        }
        for key, value in positive.items():
            if value is not None and not np.all(np.asarray(value, dtype=float) > 0):
                raise InputError(f"{key} must be > 0, got {value!r}")
        if self.file is not None and not Path(self.file).is_file():
            raise InputError(f"file {str(self.file)!r} not found")
        if self.decomposition not in DECOMPOSITIONS:
            raise InputError(
                f"decomposition must be one of {', '.join(DECOMPOSITIONS)}, "
                f"got {self.decomposition!r}"
            )
        if self.decomposition != "hull" and self.kind != "mesh":
            raise InputError(
                f"decomposition = {self.decomposition!r} is for meshes, not a {self.kind}"
            )
        if not (isinstance(self.concavity, int | float) and 0.0 < self.concavity <= 1.0):
            raise InputError(f"concavity must be in (0, 1], got {self.concavity!r}")

    def geometry(self) -> Any:
        """The coal geometry (meshes: their convex hull)."""
        import coal

        if self.kind == "box":
            return coal.Box(*self.size)  # type: ignore[misc]
        if self.kind == "sphere":
            return coal.Sphere(self.radius)
        if self.kind == "cylinder":
            return coal.Cylinder(self.radius, self.length)
        if self.kind == "capsule":
            return coal.Capsule(self.radius, self.length)
        try:
            mesh = coal.MeshLoader().load(str(self.file), np.asarray(self.scale, dtype=float))
        except Exception as exc:  # assimp cannot read it
            raise InputError(
                f"file {str(self.file)!r}: cannot read the mesh ({_loader_reason(str(exc))})"
            ) from None
        return mesh

    def convex_pieces(self) -> list[Any]:
        """The coal geometries whose union is checked for this body: a primitive itself, a
        mesh as loaded (the collision model checks its hull, ``collision.convex``), or
        (``decomposition = "coacd"``) the hulls of its CoACD pieces."""
        import coal

        if self.decomposition == "coacd":
            assert self.file is not None
            from .decompose import pieces

            return [
                coal.ConvexBase.convexHull(list(v), True, "Qt")
                for v in pieces(self.file, self.scale, self.concavity)
            ]
        return [self.geometry()]

    @property
    def placement(self) -> pin.SE3:
        return pin.SE3(pin.rpy.rpyToMatrix(np.asarray(self.rpy, float)), np.asarray(self.xyz))


def _loader_reason(message: str) -> str:
    """The reason in coal's mesh-loader error, without the C++ file, function and line it gives
    first (``message: Could not load resource F`` and assimp's own sentence, on one line)."""
    lines = [line.strip() for line in message.splitlines() if line.strip()]
    kept = [
        line.removeprefix("message:").strip()
        for line in lines
        if not line.startswith(("From file:", "in function:", "at line:", "Hint:"))
        and "Could not load resource" not in line
    ]
    return " ".join(kept) or "unreadable"
