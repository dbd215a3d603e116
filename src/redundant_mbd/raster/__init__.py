"""Tool paths from a part's mesh: plane-slicer rasters with standoff, lead-in/out, smooth
normals, snake or one-way order and cross-hatching, written as path CSVs in the workpiece TCP
frame (``redundant-mbd raster``, docs/raster.md)."""

from .mesh import PartMesh, from_arrays, load_part_mesh, select_faces
from .output import write_raster
from .settings import ORDERS, UNITS, RasterSettings
from .strokes import Raster, Stroke, raster

__all__ = [
    "ORDERS",
    "UNITS",
    "PartMesh",
    "Raster",
    "RasterSettings",
    "Stroke",
    "from_arrays",
    "load_part_mesh",
    "raster",
    "select_faces",
    "write_raster",
]
