"""Desired Cartesian paths in the workpiece TCP frame.

File format: CSV with a header row, columns ``x,y`` (planar task), ``x,y,z`` (3D position task) or
``x,y,z,nx,ny,nz`` (3D position task plus a direction per point, e.g. the surface normal, that a
chosen tool axis must follow within an angle tolerance), metres, in the workpiece arm's TCP frame. Row ``i`` (0-based, header excluded) is reached at
``s_i = i / (N - 1)``: equally spaced points make a constant path speed mean a constant Cartesian
speed.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .exceptions import PathError

#: Accepted column sets and the task dimension they define.
COLUMN_SETS = {("x", "y"): 2, ("x", "y", "z"): 3, ("x", "y", "z", "nx", "ny", "nz"): 3}


@dataclass(frozen=True)
class CartesianPath:
    """Points of the desired relative path.

    Attributes:
        points: Desired positions, shape (N, m) with m = 2 (x, y) or 3 (x, y, z), metres, in the
            workpiece TCP frame.
        source: Where the points came from (used in messages).
        normals: Optional directions per point, shape (N, 3), in the workpiece TCP frame
            (normalised on construction; zero-length directions are an error).
    """

    points: np.ndarray
    source: str = "<array>"
    normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise PathError(
                f"{self.source}: path points must have shape (N, 2) or (N, 3), got {pts.shape}"
            )
        if pts.shape[0] < 2:
            raise PathError(f"{self.source}: a path needs at least 2 points, got {pts.shape[0]}")
        bad = ~np.isfinite(pts)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise PathError(f"{self.source}: point {row} has a non-finite value in column {col}")
        steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(steps == 0.0):
            i = int(np.flatnonzero(steps == 0.0)[0])
            raise PathError(f"{self.source}: points {i} and {i + 1} are equal (duplicate point)")
        object.__setattr__(self, "points", pts)
        if self.normals is not None:
            nrm = np.asarray(self.normals, dtype=float)
            if nrm.shape != (pts.shape[0], 3) or pts.shape[1] != 3:
                raise PathError(
                    f"{self.source}: normals need shape ({pts.shape[0]}, 3) beside x, y, z points, "
                    f"got {nrm.shape}"
                )
            if not np.all(np.isfinite(nrm)):
                row = int(np.argwhere(~np.isfinite(nrm))[0, 0])
                raise PathError(f"{self.source}: point {row} has a non-finite normal")
            length = np.linalg.norm(nrm, axis=1)
            if np.any(length < 1e-12):
                row = int(np.flatnonzero(length < 1e-12)[0])
                raise PathError(f"{self.source}: point {row} has a normal of zero length")
            object.__setattr__(self, "normals", nrm / length[:, None])

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def dim(self) -> int:
        """Task dimension m: 2 for a planar (x, y) task, 3 for a 3D position task."""
        return int(self.points.shape[1])

    @property
    def s(self) -> np.ndarray:
        """Path parameters ``s_i = i / (N - 1)``, shape (N,)."""
        return np.linspace(0.0, 1.0, self.n_points)

    @property
    def length(self) -> float:
        """Polyline length, metres."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    @classmethod
    def from_csv(cls, file: str | Path) -> CartesianPath:
        """Read a path file (see the module docstring for the format).

        Raises:
            PathError: The file is missing or empty, has another column set, a non-numeric or
                non-finite cell, fewer than two points or two equal consecutive points.
        """
        file = Path(file)
        try:
            with file.open(newline="") as fh:
                rows = [r for r in csv.reader(fh) if any(cell.strip() for cell in r)]
        except FileNotFoundError:
            raise PathError(f"{file}: path file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise PathError(f"{file}: cannot read path file ({exc})") from exc
        if not rows:
            raise PathError(f"{file}: path file is empty")
        header = tuple(cell.strip().lower() for cell in rows[0])
        if header not in COLUMN_SETS:
            raise PathError(
                f"{file}: header {list(header)} is not one of {[','.join(c) for c in COLUMN_SETS]}"
            )
        values = np.empty((len(rows) - 1, len(header)))
        for i, row in enumerate(rows[1:]):
            if len(row) != len(header):
                raise PathError(
                    f"{file}: line {i + 2} has {len(row)} cells, expected {len(header)}"
                )
            for j, cell in enumerate(row):
                try:
                    values[i, j] = float(cell)
                except ValueError:
                    raise PathError(
                        f"{file}: line {i + 2}, column {header[j]!r}: {cell.strip()!r} is not a "
                        "number"
                    ) from None
        if values.shape[1] == 6:
            return cls(values[:, :3], source=str(file), normals=values[:, 3:])
        return cls(values, source=str(file))
