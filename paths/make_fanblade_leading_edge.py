"""Generate ``fanblade_leading_edge.csv``: a synthetic fan-blade leading edge.

The paper publishes no coordinates of its fan-blade path, so this is a mock-up of the same size:
``x(u) = 1.2 (u - 0.5)``, ``y(u) = 0.25 sin(pi u) - 0.08 sin(2 pi u)`` (metres, in the workpiece
arm's TCP frame), resampled to 500 points uniformly spaced in arc length (the paper's "500 uniformly
spaced points"). Run from anywhere: ``python paths/make_fanblade_leading_edge.py``.
"""

from pathlib import Path

import numpy as np


def leading_edge(u: np.ndarray) -> np.ndarray:
    """Points of the curve at parameters ``u`` in [0, 1], shape (len(u), 2), metres."""
    return np.column_stack(
        [1.2 * (u - 0.5), 0.25 * np.sin(np.pi * u) - 0.08 * np.sin(2.0 * np.pi * u)]
    )


def arc_length_resample(n_points: int = 500, n_dense: int = 200_001) -> np.ndarray:
    """``n_points`` points equally spaced in arc length (dense polyline, linear interpolation)."""
    u = np.linspace(0.0, 1.0, n_dense)
    dense = leading_edge(u)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    u_target = np.interp(np.linspace(0.0, arc[-1], n_points), arc, u)
    return leading_edge(u_target)


if __name__ == "__main__":
    out = Path(__file__).with_name("fanblade_leading_edge.csv")
    np.savetxt(out, arc_length_resample(), delimiter=",", header="x,y", comments="", fmt="%.12f")
    print(f"wrote {out}")
