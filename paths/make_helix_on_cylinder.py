"""Generate ``helix_on_cylinder.csv``: a quarter turn of a helix on a cylinder, with normals.

The cylinder (radius 6 cm) stands on the workpiece TCP's z axis; the helix climbs from z = 0.05 to
0.15 m over a quarter turn around the side that faces -x (angles 3pi/4 to 5pi/4), 300 points
equally spaced in arc length (a helix has constant speed in its angle). Columns x, y, z (m) and nx, ny, nz: the outward surface normal, in the workpiece TCP frame.
Run: ``python paths/make_helix_on_cylinder.py``.
"""

from pathlib import Path

import numpy as np

RADIUS, Z0, RISE, N = 0.06, 0.05, 0.10, 300
A0, A1 = 0.75 * np.pi, 1.25 * np.pi

if __name__ == "__main__":
    a = np.linspace(A0, A1, N)
    points = np.column_stack(
        [RADIUS * np.cos(a), RADIUS * np.sin(a), Z0 + RISE * (a - A0) / (A1 - A0)]
    )
    normals = np.column_stack([np.cos(a), np.sin(a), np.zeros(N)])
    out = Path(__file__).with_name("helix_on_cylinder.csv")
    np.savetxt(out, np.hstack([points, normals]), delimiter=",", header="x,y,z,nx,ny,nz",
               comments="", fmt="%.12f")
    print(f"wrote {out}")
