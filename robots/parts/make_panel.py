"""Generate ``panel.stl``: a doubly curved, slightly twisted panel, 4 mm thick, with a hole, and
its raster in ``paths/panel/`` (``redundant-mbd raster``'s defaults for this part).

In the workpiece TCP frame (metres): the sprayed face looks towards -x, spans y in [-0.08, 0.08]
and z in [0.03, 0.19], and lies on ``x = -0.06 + y^2 / (2 * 0.25) + (z - 0.11)^2 / (2 * 0.40) +
0.3 y (z - 0.11)`` (radii of curvature 0.25 m across and 0.40 m along, a twist of 0.3 rad/m);
the hole (radius 15 mm) is centred at y = 0.03, z = 0.12. The back face is the front one moved
4 mm along +x; a rim joins them on the outline and round the hole. The mesh is closed and its
normals point outwards; about 7 000 triangles.

Run: ``python robots/parts/make_panel.py`` (rewrites ``panel.stl`` and ``paths/panel/``).
"""

from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import Delaunay

Y, Z = (-0.08, 0.08), (0.03, 0.19)
HOLE_CENTRE, HOLE_RADIUS = (0.03, 0.12), 0.015
THICKNESS = 0.004
GRID = 41  # points per side of the outline's grid
HOLE_POINTS = 48

#: The raster shipped in paths/panel/ (redundant-mbd raster options).
RASTER = {
    "spacing": 0.02,
    "point_spacing": 0.002,
    "standoff": 0.02,
    "extend": 0.01,
    "gap": 0.01,
    "min_length": 0.02,
    "direction": (0.0, 1.0, 0.0),
    "side": (-1.0, 0.0, 0.0),
    "side_angle": 60.0,
}


def front_x(y: np.ndarray, z: np.ndarray) -> np.ndarray:
    zc = z - 0.11
    return -0.06 + y**2 / (2 * 0.25) + zc**2 / (2 * 0.40) + 0.3 * y * zc


def panel() -> trimesh.Trimesh:
    gy, gz = np.meshgrid(np.linspace(*Y, GRID), np.linspace(*Z, GRID), indexing="ij")
    yz = np.column_stack([gy.ravel(), gz.ravel()])
    keep = np.hypot(yz[:, 0] - HOLE_CENTRE[0], yz[:, 1] - HOLE_CENTRE[1]) > HOLE_RADIUS + 0.002
    a = np.linspace(0, 2 * np.pi, HOLE_POINTS, endpoint=False)
    ring = np.column_stack(
        [HOLE_CENTRE[0] + HOLE_RADIUS * np.cos(a), HOLE_CENTRE[1] + HOLE_RADIUS * np.sin(a)]
    )
    yz = np.vstack([yz[keep], ring])
    tri = Delaunay(yz).simplices
    centre = yz[tri].mean(axis=1)
    tri = tri[np.hypot(centre[:, 0] - HOLE_CENTRE[0], centre[:, 1] - HOLE_CENTRE[1]) > HOLE_RADIUS]
    front = np.column_stack([front_x(yz[:, 0], yz[:, 1]), yz])
    n = len(front)
    # Front faces look towards -x: (y, z) counter-clockwise seen from -x is (z, y) order flipped.
    a0, b0, c0 = (front[tri[:, k]] for k in range(3))
    flip = np.cross(b0 - a0, c0 - a0)[:, 0] > 0
    tri[flip] = tri[flip][:, ::-1]
    back = front + np.array([THICKNESS, 0.0, 0.0])
    faces = [tri, tri[:, ::-1] + n]
    edges = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, index, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    for i, j in edges[index[counts == 1]]:  # the outline and the hole, as the front runs them
        faces.append(np.array([[j, i, i + n], [j, i + n, j + n]]))
    mesh = trimesh.Trimesh(np.vstack([front, back]), np.vstack(faces), process=True)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    return mesh


if __name__ == "__main__":
    from redundant_mbd.raster import RasterSettings, raster, write_raster

    here = Path(__file__).parent
    mesh = panel()
    mesh.export(here / "panel.stl")
    print(f"wrote {here / 'panel.stl'}: {len(mesh.faces)} triangles")
    made = raster(here / "panel.stl", RasterSettings(**RASTER))
    out = here.parent.parent / "paths" / "panel"
    doc = write_raster(made, out)
    print(f"wrote {out}: {len(doc['strokes'])} strokes, {doc['length']:.3f} m")
