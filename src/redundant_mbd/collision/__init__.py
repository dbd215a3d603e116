"""Collision geometry of a dual-arm cell: both URDFs' links, the held part and static obstacles.

The bodies come from each arm's URDF (``<collision>`` elements, or ``<visual>`` ones) through
Pinocchio's :class:`pinocchio.GeometryModel`, the part (fixed in the workpiece TCP frame) and the
obstacles (fixed in the world) from the scene. Distances are coal's (GJK/EPA, signed: negative is
penetration) between:

- primitives (box, sphere, cylinder, capsule) as they are;
- meshes as their **convex hulls** (as TrajOpt does): a hull contains its mesh, so the distance
  between hulls is a lower bound of the distance between the meshes: a plan whose hulls keep
  the clearance keeps it with the meshes too, never the other way round. A concave part (a bowl)
  is conservative: give it ``decomposition = "coacd"`` (the union of CoACD's convex pieces,
  :mod:`redundant_mbd.decompose`) or split it by hand (several ``[[collision.part]]`` entries).

A checked pair's distance along a trajectory is screened with spheres that cover each body (a
lower bound: :func:`covering_spheres`, compiled and batched over configurations:
:meth:`CollisionModel.pair_bounds`), and coal is asked only where the bound does not already
decide: the result is the exact hull distance, as if every pair were computed.

Body names: ``tool/<link>``, ``workpiece/<link>``, ``part``, ``obstacle/<name>``.

The modules: :mod:`.settings`, :mod:`.spheres` (hulls and covering spheres), :mod:`.model`.
"""

from ..shapes import Shape
from .model import PROFILE_REFINE, CollisionModel, pair_minimum
from .settings import GEOMETRY_TYPES, Body, Clearance, CollisionSettings
from .spheres import SLAB_FRACTION, convex, covering_spheres

__all__ = [
    "GEOMETRY_TYPES",
    "PROFILE_REFINE",
    "SLAB_FRACTION",
    "Body",
    "Clearance",
    "CollisionModel",
    "CollisionSettings",
    "Shape",
    "convex",
    "covering_spheres",
    "pair_minimum",
]
