"""The convex geometry of a body: a mesh's convex hull, its oriented bounding box, and the spheres
that cover it (:func:`covering_spheres`), whose distances bound the pair distances from below."""

from __future__ import annotations

from typing import Any

import numpy as np


def convex(geometry: Any) -> Any:
    """A mesh's convex hull (a coal Convex computed by qhull); primitives unchanged.

    ``BVHModelBase.buildConvexRepresentation`` is not a hull: it wraps the mesh's own vertices
    and triangles, and GJK's hill-climbing support on a non-convex mesh stops at local maxima
    (a UR5 forearm 4 mm from a part read as 351 mm away), so the hull is built from the vertices.
    """
    import coal

    if isinstance(geometry, coal.BVHModelBase):
        geometry.buildConvexRepresentation(False)
        vertices = np.asarray(geometry.convex.points(), dtype=float)
        return coal.ConvexBase.convexHull(list(vertices), True, "Qt")
    return geometry


def _oriented_box(geometry: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A box that contains ``geometry``: its centre (3,), axes (3, 3; columns, the longest
    first) and half extents (3,), in the geometry's frame."""
    import coal

    if isinstance(geometry, coal.ConvexBase):
        points = np.asarray(geometry.points())
        centred = points - points.mean(axis=0)
        axes = np.linalg.svd(centred, full_matrices=False)[2].T  # principal axes (columns)
        local = centred @ axes
        lo, hi = local.min(axis=0), local.max(axis=0)
        centre = points.mean(axis=0) + axes @ (0.5 * (lo + hi))
        half = 0.5 * (hi - lo)
    elif isinstance(geometry, coal.Sphere):
        centre, axes, half = np.zeros(3), np.eye(3), np.full(3, float(geometry.radius))
    elif isinstance(geometry, coal.Box):
        centre, axes, half = np.zeros(3), np.eye(3), np.asarray(geometry.halfSide, dtype=float)
    elif isinstance(geometry, coal.Cylinder | coal.Capsule):
        r, h = float(geometry.radius), float(geometry.halfLength)
        if isinstance(geometry, coal.Capsule):
            h += r
        centre, axes, half = np.zeros(3), np.eye(3), np.array([r, r, h])
    else:
        geometry.computeLocalAABB()
        lo, hi = np.asarray(geometry.aabb_local.min_), np.asarray(geometry.aabb_local.max_)
        centre, axes, half = 0.5 * (lo + hi), np.eye(3), 0.5 * (hi - lo)
    order = np.argsort(-half)
    return centre, axes[:, order], half[order]


#: Half thickness of a covering sphere's slab, as a fraction of the body's radius about its long
#: axis: the spheres' radii are about ``sqrt(1 + f^2)`` times that radius (1.12 at 0.5).
SLAB_FRACTION = 0.5


def covering_spheres(geometry: Any, max_spheres: int = 64) -> np.ndarray:
    """Spheres whose union contains ``geometry``, in the geometry's frame: rows ``(x, y, z,
    radius)``, m. A sphere is itself. Otherwise, in its oriented box (:func:`_oriented_box`,
    half extents ``h0 >= h1 >= h2``):

    - an elongated body (``h1 < 2 h2``: a link, a post) is cut into slabs across its longest
      axis, of half thickness about ``SLAB_FRACTION rho``, where ``rho`` is the body's largest
      distance from that axis (for a hull, from its vertices: the distance to a line is convex,
      so its maximum over the hull is at a vertex). A primitive's slab lies in a sphere of
      radius ``sqrt(slab^2 + rho^2)`` (about ``1.12 rho``, where the box's circumscribed
      spheres would take up to ``sqrt(3) rho``); a hull's in a sphere around the piece of the
      hull in that slab (:func:`_slab_spheres`), smaller where the hull is thinner;
    - a flat body (a plate, a table top) is cut into about square cells over its two longest
      axes, each inside its circumscribed sphere (spheres are a poor fit for a plate: their
      bound can be as much as a cell's size below the distance).

    A distance between two sets of spheres is a lower bound of the distance between what they
    contain, and is what the screens compute (:meth:`CollisionModel.pair_bounds`)."""
    import coal

    if isinstance(geometry, coal.Sphere):
        return np.array([[0.0, 0.0, 0.0, float(geometry.radius)]])
    centre, axes, half = _oriented_box(geometry)
    h0, h1, h2 = (max(float(h), 1e-9) for h in half)
    if h1 < 2.0 * h2:
        rho = float(np.hypot(h1, h2))
        if isinstance(geometry, coal.ConvexBase):
            local = (np.asarray(geometry.points()) - centre) @ axes
            rho = min(rho, float(np.hypot(local[:, 1], local[:, 2]).max()))
        elif isinstance(geometry, coal.Cylinder | coal.Capsule) and abs(axes[2, 0]) == 1.0:
            rho = float(geometry.radius)  # its longest box axis is its own (z) axis
        count = int(np.clip(np.ceil(h0 / (SLAB_FRACTION * rho)), 1, max_spheres))
        if isinstance(geometry, coal.ConvexBase):  # each slab's own piece of the hull
            return _slab_spheres(np.asarray(geometry.points()), centre, axes[:, 0], h0, count)
        slab = h0 / count
        offsets = (-h0 + slab * (2 * np.arange(count) + 1))[:, None] * axes[:, 0]
        radius = float(np.hypot(slab, rho))
        return np.column_stack([centre + offsets, np.full(count, radius)])
    side = max(h2, np.sqrt(h0 * h1 / max_spheres))  # cell half size
    while np.ceil(h0 / side) * np.ceil(h1 / side) > max_spheres:
        side *= 1.1
    n0, n1 = int(np.ceil(h0 / side)), int(np.ceil(h1 / side))
    s0, s1 = h0 / n0, h1 / n1
    u = (-h0 + s0 * (2 * np.arange(n0) + 1))[:, None, None] * axes[:, 0]
    v = (-h1 + s1 * (2 * np.arange(n1) + 1))[None, :, None] * axes[:, 1]
    cells = (centre + u + v).reshape(-1, 3)
    radius = float(np.sqrt(s0**2 + s1**2 + h2**2))
    return np.column_stack([cells, np.full(len(cells), radius)])


def _slab_spheres(
    vertices: np.ndarray, centre: np.ndarray, axis: np.ndarray, half: float, count: int
) -> np.ndarray:
    """Spheres around the slabs of a convex hull cut across ``axis`` (``count`` slabs of the
    extent ``centre +- half axis``), each around what of the hull is in its slab: that part is
    the hull of the vertices inside the slab and of the hull's edges' crossings of its two
    planes, so a sphere around those points (centred in their bounding box) contains it. Rows
    ``(x, y, z, radius)``, m."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(vertices)
    edges = np.unique(
        np.sort(
            np.concatenate(
                [hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]], hull.simplices[:, [0, 2]]]
            ),
            axis=1,
        ),
        axis=0,
    )
    t = (vertices - centre) @ axis  # axial coordinates
    planes = -half + (2.0 * half / count) * np.arange(count + 1)
    ta, tb = t[edges[:, 0]], t[edges[:, 1]]
    out = []
    for k in range(count):
        lo, hi = planes[k], planes[k + 1]
        # (the outer slabs take every vertex beyond them: rounding may put one a hair outside)
        below = -np.inf if k == 0 else lo
        above = np.inf if k == count - 1 else hi
        points = [vertices[(t >= below) & (t <= above)]]
        for plane in (lo, hi):
            crossing = (ta - plane) * (tb - plane) < 0
            a, b = edges[crossing, 0], edges[crossing, 1]
            w = ((plane - t[a]) / (t[b] - t[a]))[:, None]
            points.append(vertices[a] + w * (vertices[b] - vertices[a]))
        inside = np.concatenate(points)
        if not len(inside):  # (a slab the hull does not reach: none)
            continue
        middle = 0.5 * (inside.min(axis=0) + inside.max(axis=0))
        out.append([*middle, float(np.linalg.norm(inside - middle, axis=1).max())])
    return np.array(out)
