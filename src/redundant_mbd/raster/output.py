"""A raster on disk: one ``x,y,z,nx,ny,nz`` CSV per stroke (the path format of ``paths/``),
``raster.json`` and a preview picture."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..files import write_text_atomic
from .strokes import Raster

#: Triangles drawn in the preview at most (a larger mesh is drawn with every k-th face).
PREVIEW_FACES = 20_000


def write_raster(raster: Raster, out: str | Path, preview: bool = True) -> dict[str, Any]:
    """Write ``raster`` into the folder ``out`` (made if missing; strokes of an earlier raster
    there are removed) and return what ``raster.json`` holds (the mesh's path relative to
    ``out``). The preview (``raster.png``)
    needs matplotlib (the ``plots`` extra); without it ``preview`` is null in the JSON."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("stroke_*.csv"):
        old.unlink()
    width = max(3, len(str(len(raster.strokes) - 1)))
    strokes = []
    for k, stroke in enumerate(raster.strokes):
        name = f"stroke_{k:0{width}d}.csv"
        table = np.hstack([stroke.points, stroke.normals])
        write_text_atomic(_csv(table), folder / name)
        strokes.append(
            {
                "file": name,
                "points": len(stroke.points),
                "length": stroke.length,
                "surface_length": stroke.surface_length,
                "point_spacing": stroke.point_spacing,
                "pass": stroke.pass_index,
                "slice": stroke.slice_index,
                "closed": stroke.closed,
                "reversed": stroke.reversed,
            }
        )
    picture = _preview(raster, folder / "raster.png") if preview else None
    doc = {
        "frame": "workpiece TCP",
        "units": "m",
        "mesh": _relative(raster.mesh.source, folder),
        "mesh_sha256": raster.mesh.sha256,
        "settings": raster.settings.to_dict(),
        "strokes": strokes,
        "length": raster.length,
        "preview": picture,
    }
    write_text_atomic(json.dumps(doc, indent=2) + "\n", folder / "raster.json")
    return doc


def _relative(source: str, folder: Path) -> str:
    """A mesh file's path relative to the raster's folder (as a scene file names its files);
    a mesh made in memory keeps its name."""
    path = Path(source)
    if not path.is_file():
        return source
    return Path(os.path.relpath(path.resolve(), folder.resolve())).as_posix()


def _csv(table: np.ndarray) -> str:
    rows = "\n".join(",".join(f"{v:.9f}" for v in row) for row in table)
    return "x,y,z,nx,ny,nz\n" + rows + "\n"


def _preview(raster: Raster, file: Path) -> str | None:
    """The mesh in grey and the strokes in order (colour from first to last, a dot at each
    start), seen from the covered side; None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    except ImportError:
        return None
    mesh = raster.mesh
    faces = mesh.faces[:: max(1, len(mesh.faces) // PREVIEW_FACES)]
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(
        Poly3DCollection(
            mesh.vertices[faces],
            facecolor=(0.8, 0.8, 0.8, 0.35),
            edgecolor=(0.6, 0.6, 0.6, 0.2),
            linewidth=0.2,
        )
    )
    colours = plt.get_cmap("viridis")(np.linspace(0, 1, max(2, len(raster.strokes))))
    for stroke, colour in zip(raster.strokes, colours, strict=False):
        p = stroke.points
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=colour, linewidth=1.2)
        ax.scatter(*p[0], color=colour, s=8)
    points = np.vstack([mesh.vertices, *(s.points for s in raster.strokes)])
    centre, half = points.mean(axis=0), 0.55 * np.ptp(points, axis=0).max()
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    side = raster.settings.frame[2]
    if side is not None:  # from the covered side, turned a little to show the relief
        ax.view_init(
            elev=float(np.degrees(np.arcsin(np.clip(side[2], -1, 1)))) + 20.0,
            azim=float(np.degrees(np.arctan2(side[1], side[0]))) + 30.0,
        )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(
        f"{len(raster.strokes)} strokes, {raster.length:.3f} m, spacing "
        f"{raster.settings.spacing} m (dots: starts)"
    )
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    plt.close(fig)
    return file.name
