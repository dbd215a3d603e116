"""The URDF visuals as meshcat draws them: Pinocchio resolves the URDF's visuals (files through
the package dirs, placements, scales), meshes go as the triangles trimesh reads (with the file's
unit, the URDF's scale and the materials' colours), primitives as meshcat primitives. meshcat's
three.js Collada loader silently drops some example-robot-data meshes (the UR5's
``upperarm.dae``), which left the arms without their upper arms and forearms. A geometry that is
neither is drawn as its bounding box and named in a warning: no link is dropped silently."""

from __future__ import annotations

import logging
import warnings
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InputError
from ..robot import Arm

logger = logging.getLogger(__name__)


#: Vertices, faces and vertex colours of the meshes converted in this process, by file and scale.
_MESHES: dict[tuple[str, tuple[float, ...]], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def load_mesh(path: str, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices (V, 3) in metres, faces (F, 3) and vertex colours (V, 3, RGB in [0, 1]) of a mesh
    file, every sub-mesh in the file's own frame with its unit (trimesh; cached per file and
    scale).

    trimesh, not coal's assimp import: coal merges the vertices of some example-robot-data
    Collada files (the UR5's wrists) onto the wrong triangles, which draws as slivers across
    the link. The sub-meshes keep their material colours (grey where a file has none).

    Raises:
        ValueError: The file cannot be read as a triangle mesh.
    """
    import trimesh

    key = (str(path), tuple(np.asarray(scale, dtype=float)))
    if key in _MESHES:
        return _MESHES[key]
    loaded: Any = trimesh.load(str(path), force="scene")
    meshes = [m for m in loaded.dump() if len(getattr(m, "faces", ())) > 0]
    if not meshes:
        raise ValueError(f"{path}: no triangles")
    vertices, faces, colours, offset = [], [], [], 0
    for mesh in meshes:
        vertices.append(np.asarray(mesh.vertices, dtype=float) * key[1])
        faces.append(np.asarray(mesh.faces, dtype=np.int64) + offset)
        offset += len(mesh.vertices)
        colours.append(np.broadcast_to(_mesh_colour(mesh), (len(mesh.vertices), 3)))
    _MESHES[key] = (
        np.concatenate(vertices).astype(np.float32),
        np.concatenate(faces).astype(np.uint32),
        np.concatenate(colours).astype(np.float32),
    )
    return _MESHES[key]


def _mesh_colour(mesh: Any) -> np.ndarray:
    """The RGB colour in [0, 1] of one trimesh sub-mesh: its material's, or grey."""
    visual = mesh.visual
    colour = None
    if getattr(visual, "kind", None) == "vertex":
        colour = np.asarray(visual.vertex_colors, dtype=float)[:, :3].mean(axis=0)
    elif getattr(visual, "material", None) is not None:
        colour = getattr(visual.material, "main_color", None)
    if colour is None:
        return np.full(3, 0.6)
    return np.asarray(colour, dtype=float)[:3] / 255.0


def meshcat_geometry(
    obj: pin.GeometryObject, arm: Arm
) -> tuple[Any, np.ndarray, np.ndarray | None]:
    """The meshcat geometry of one visual object, its local bounding-box corners (8, 3) and
    its mesh's vertex colours (None for primitives and boxes)."""
    import coal
    import meshcat.geometry as g
    from pinocchio.visualize.meshcat_visualizer import loadPrimitive

    geom = obj.geometry
    geom.computeLocalAABB()
    box = geom.aabb_local
    lo, hi = np.asarray(box.min_), np.asarray(box.max_)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    if isinstance(geom, coal.BVHModelBase) and obj.meshPath:
        try:
            vertices, faces, colours = load_mesh(obj.meshPath, np.asarray(obj.meshScale))
        except Exception as exc:  # unreadable by trimesh: its box below, with the reason
            logger.warning("%s: %s", obj.meshPath, exc)
        else:
            return g.TriangularMeshGeometry(vertices, faces), corners, colours
    if isinstance(geom, coal.ShapeBase):
        with warnings.catch_warnings():  # Pinocchio warns and returns None for other shapes
            warnings.simplefilter("ignore", UserWarning)
            try:
                primitive = loadPrimitive(obj)
            except Exception:  # a primitive meshcat cannot draw: its box below
                primitive = None
        if primitive is not None:
            return primitive, corners, None
    if not (np.all(np.isfinite(corners)) and np.abs(corners).max() < 1e3):  # unbounded shapes
        corners = np.array(
            [[x, y, z] for x in (-0.05, 0.05) for y in (-0.05, 0.05) for z in (-0.05, 0.05)]
        )
        lo, hi = corners.min(axis=0), corners.max(axis=0)
    logger.warning(
        "%s: cannot draw the visual geometry %r (%s) of link %r; drawing its bounding box",
        arm.urdf_path,
        obj.name,
        type(geom).__name__,
        arm.model.frames[obj.parentFrame].name,
    )
    return g.Box(tuple(np.maximum(hi - lo, 1e-3))), corners, None


def visual_model(arm: Arm, name: str) -> pin.GeometryModel:
    """The arm's URDF visuals through Pinocchio (meshes resolved through its package dirs)."""
    if arm.urdf_path is None:
        raise InputError(f"{arm.source}: the {name} arm has no URDF file to draw")
    try:
        return pin.buildGeomFromUrdf(
            arm.model, str(arm.urdf_path), pin.GeometryType.VISUAL, None, list(arm.package_dirs)
        )
    except Exception as exc:  # missing meshes, unknown package:// paths
        raise InputError(f"{arm.urdf_path}: cannot load the visual geometry: {exc}") from exc
