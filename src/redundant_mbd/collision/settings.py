"""The collision settings of a scene (:class:`CollisionSettings`), one checked body
(:class:`Body`) and a pair's clearance along a trajectory (:class:`Clearance`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InputError
from ..shapes import Shape

#: ``geometry`` choices: which URDF elements the arms' bodies come from.
GEOMETRY_TYPES = ("collision", "visual")


@dataclass(frozen=True)
class CollisionSettings:
    """The scene's ``[collision]`` table.

    Attributes:
        clearance: Smallest allowed distance between the bodies of every checked pair, m (>= 0).
        geometry: The arms' bodies from their URDFs' ``"collision"`` or ``"visual"`` elements.
        self_collision: Also check the non-adjacent links of each arm against each other.
        allowed: Pairs of body names never checked (``"tool/<link>"``, ``"workpiece/<link>"``,
            ``"part"``, ``"obstacle/<name>"``).
        part: The held part's bodies, fixed in the workpiece TCP frame.
        obstacles: ``(name, shape)`` of the static bodies, fixed in the world frame.
    """

    clearance: float = 0.01
    geometry: str = "collision"
    self_collision: bool = False
    allowed: tuple[tuple[str, str], ...] = ()
    part: tuple[Shape, ...] = ()
    obstacles: tuple[tuple[str, Shape], ...] = ()

    def __post_init__(self) -> None:
        if not (np.isfinite(self.clearance) and self.clearance >= 0):
            raise InputError(f"clearance must be a number >= 0 (metres), got {self.clearance!r}")
        if self.geometry not in GEOMETRY_TYPES:
            raise InputError(
                f"geometry must be one of {', '.join(GEOMETRY_TYPES)}, got {self.geometry!r}"
            )
        names = [name for name, _ in self.obstacles]
        for name in names:
            if not name or "/" in name or names.count(name) > 1:
                raise InputError(f"obstacle name {name!r} must be unique, without '/'")


@dataclass
class Body:
    """One collision geometry: what it is attached to and its bounding sphere.

    Attributes:
        name: The body's name (``tool/<link>``, ``workpiece/<link>``, ``part``,
            ``obstacle/<name>``).
        owner: ``"tool"``, ``"workpiece"`` (a link of that arm), ``"part"`` or ``"world"``.
        joint: The arm's joint the body moves with (0: fixed to the arm's base); for the part,
            the joint of the workpiece TCP frame.
        local: Placement relative to that joint (part: to the workpiece TCP frame; obstacle: to
            the world).
        geometry: The coal geometry distances are computed with (meshes: their convex hull).
        spheres: Spheres whose union contains the geometry (:func:`covering_spheres`): centres
            in the body's frame and radii, shape (k, 4), m.
    """

    name: str
    owner: str
    joint: int
    local: pin.SE3
    geometry: Any
    spheres: np.ndarray = field(repr=False)

    @property
    def arm(self) -> str | None:
        """The arm the body moves with (``"tool"`` or ``"workpiece"``: the part moves with the
        workpiece arm), None for a body of the world."""
        return (
            None if self.owner == "world" else ("workpiece" if self.owner == "part" else self.owner)
        )

    @property
    def static(self) -> bool:
        """Fixed in the world whatever the configuration."""
        return self.owner == "world" or (self.owner in ("tool", "workpiece") and self.joint == 0)


@dataclass(frozen=True)
class Clearance:
    """The smallest distance over checked pairs and configurations (see
    :meth:`CollisionModel.profile`).

    Attributes:
        distance: Per configuration, the smallest distance of its checked pairs, m (M,).
        pair: Per configuration, the index of that pair in :attr:`CollisionModel.pairs` (M,).
        lower: Per configuration and checked pair, a lower bound of its distance (M, P), m:
            the exact distance where it was computed, else the bound that made computing it
            unnecessary (the ``prior`` of a next :meth:`CollisionModel.profile`).
        q: The configurations (M, n_joints) of ``lower``.
    """

    distance: np.ndarray
    pair: np.ndarray
    lower: np.ndarray | None = None
    q: np.ndarray | None = None

    @property
    def worst(self) -> int:
        """The configuration with the smallest distance."""
        return int(np.argmin(self.distance))
