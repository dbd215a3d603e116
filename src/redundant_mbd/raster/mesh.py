"""A part's mesh for a raster: read (STL, OBJ, PLY, anything trimesh reads), scaled to metres,
placed in the workpiece TCP frame, the faces to cover selected, and smooth outward normals."""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import InputError
from .settings import UNITS, RasterSettings

#: Faces around a vertex that bend less than this (degrees) from a face share its normal there.
SMOOTH_ANGLE = 30.0


@dataclass(frozen=True)
class PartMesh:
    """A triangle mesh in the workpiece TCP frame (metres).

    Attributes:
        vertices: (V, 3) positions.
        faces: (F, 3) vertex indices, counter-clockwise seen from outside.
        source: The file, for messages.
        sha256: The file's content hash (None for a mesh made in memory).
    """

    vertices: np.ndarray
    faces: np.ndarray
    source: str = "<mesh>"
    sha256: str | None = None

    @cached_property
    def corner_normals(self) -> np.ndarray:
        """(F, 3, 3) unit outward normals at each face's corners: the angle-weighted mean of
        the faces around the corner's vertex that bend less than :data:`SMOOTH_ANGLE` from this
        face. Interpolated across a face they vary smoothly from face to face, and a crease (a
        box's edge, a blade's rim) stays sharp. Computed when first needed."""
        return corner_normals(self.vertices, self.faces)

    @cached_property
    def _trimesh(self) -> Any:
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    @property
    def face_normals(self) -> np.ndarray:
        tri = self.vertices[self.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def trimesh(self) -> Any:
        """The mesh as a :class:`trimesh.Trimesh` (made once; do not change it)."""
        return self._trimesh

    def normals_at(self, face: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Unit normals at ``points`` (n, 3) on faces ``face`` (n,): the vertex normals
        interpolated with the points' barycentric coordinates."""
        tri = self.vertices[self.faces[face]]  # (n, 3, 3)
        bary = _barycentric(tri, points)
        n = np.einsum("nk,nkd->nd", bary, self.corner_normals[face])
        return n / np.linalg.norm(n, axis=1, keepdims=True)


def load_part_mesh(file: str | Path, settings: RasterSettings) -> PartMesh:
    """The mesh of ``file`` in metres (``settings.units``), placed at ``settings.xyz/rpy``, with
    merged vertices. One-line :class:`InputError` naming the file when it is missing, not a
    mesh, or has no area."""
    import trimesh

    path = Path(file)
    if not path.is_file():
        raise InputError(f"{path}: mesh file not found")
    data = path.read_bytes()
    if not data.strip():
        raise InputError(f"{path}: the mesh file is empty")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # trimesh's loaders raise anything from ValueError to IndexError
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{path}: cannot read a mesh ({reason})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"{path}: no triangles in the file (not a mesh?)")
    mesh = from_arrays(
        np.asarray(loaded.vertices, float) * UNITS[settings.units],
        np.asarray(loaded.faces, int),
        settings,
        source=str(path),
    )
    return PartMesh(mesh.vertices, mesh.faces, str(path), hashlib.sha256(data).hexdigest())


def from_arrays(
    vertices: np.ndarray,
    faces: np.ndarray,
    settings: RasterSettings | None = None,
    source: str = "<mesh>",
) -> PartMesh:
    """A :class:`PartMesh` from arrays in metres, placed at ``settings.xyz/rpy`` (if given);
    vertices closer than 1e-9 m are merged and faces without area dropped."""
    import trimesh

    v = np.asarray(vertices, float)
    if settings is not None:
        rotation = rpy_matrix(settings.rpy)
        v = v @ rotation.T + np.asarray(settings.xyz, float)
    tm = trimesh.Trimesh(v, np.asarray(faces, int), process=False)
    tm.merge_vertices(digits_vertex=9)
    tm.update_faces(tm.nondegenerate_faces(height=1e-12))
    tm.remove_unreferenced_vertices()
    if len(tm.faces) == 0 or tm.area <= 0.0:
        raise InputError(f"{source}: the mesh has no area")
    vertices, faces = np.array(tm.vertices), np.array(tm.faces)
    return PartMesh(vertices, faces, source)


def rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """The rotation of roll-pitch-yaw angles (URDF's and Pinocchio's convention,
    ``Rz(yaw) Ry(pitch) Rx(roll)``)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def select_faces(mesh: PartMesh, settings: RasterSettings) -> PartMesh:
    """The faces to cover: those whose normal is within ``side_angle`` of ``side`` (all of
    them when ``side`` is None), with their own vertex normals (a crease at the selection's edge
    does not bend them). One line when nothing is selected."""
    side = settings.frame[2]
    if side is None:
        return mesh
    keep = mesh.face_normals @ side >= settings.cos_side - 1e-12
    if not np.any(keep):
        raise InputError(
            f"{mesh.source}: side {list(settings.side or ())} with side_angle "
            f"{settings.side_angle} selects no face"
        )
    used, faces = np.unique(mesh.faces[keep], return_inverse=True)
    vertices = mesh.vertices[used]
    faces = faces.reshape(-1, 3)
    return PartMesh(vertices, faces, mesh.source, mesh.sha256)


def corner_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3, 3) unit normals at the faces' corners (see :class:`PartMesh`): the mean of the
    neighbouring faces' normals weighted by their angle at the vertex, which does not depend
    on how a surface was split into triangles (Thuermer and Wuethrich 1998)."""
    tri = vertices[faces]
    unit = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    weighted = unit[:, None, :] * _corner_angles(tri)[:, :, None]  # (F, 3 corners, 3)
    n_faces = len(faces)
    corner_vertex = faces.ravel()
    corner_face = np.repeat(np.arange(n_faces), 3)
    by_vertex = np.argsort(corner_vertex, kind="stable")
    starts = np.searchsorted(corner_vertex[by_vertex], np.arange(len(vertices) + 1))
    degree = np.diff(starts)[corner_vertex]  # corners at each corner's vertex
    owner = np.repeat(np.arange(3 * n_faces), degree)  # (corner, neighbouring corner) pairs
    offset = np.arange(len(owner)) - np.repeat(np.cumsum(degree) - degree, degree)
    other = by_vertex[np.repeat(starts[corner_vertex], degree) + offset]
    cos_bend = np.einsum("nd,nd->n", unit[corner_face[owner]], unit[corner_face[other]])
    smooth = cos_bend >= math.cos(math.radians(SMOOTH_ANGLE))
    out = np.zeros((3 * n_faces, 3))
    np.add.at(out, owner[smooth], weighted.reshape(-1, 3)[other[smooth]])
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out.reshape(n_faces, 3, 3)


def _corner_angles(tri: np.ndarray) -> np.ndarray:
    """(F, 3) the triangles' interior angles at their corners."""
    out = np.empty(tri.shape[:2])
    for k in range(3):
        u = tri[:, (k + 1) % 3] - tri[:, k]
        v = tri[:, (k + 2) % 3] - tri[:, k]
        out[:, k] = np.arctan2(np.linalg.norm(np.cross(u, v), axis=1), np.einsum("nd,nd->n", u, v))
    return out


def _barycentric(tri: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (n, 3) of ``points`` (n, 3) in triangles ``tri`` (n, 3, 3),
    clipped to the triangle (the points lie on it up to rounding)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, points - a
    d00 = np.einsum("nd,nd->n", v0, v0)
    d01 = np.einsum("nd,nd->n", v0, v1)
    d11 = np.einsum("nd,nd->n", v1, v1)
    d20 = np.einsum("nd,nd->n", v2, v0)
    d21 = np.einsum("nd,nd->n", v2, v1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    bary = np.clip(np.stack([1.0 - v - w, v, w], axis=1), 0.0, 1.0)
    return bary / bary.sum(axis=1, keepdims=True)
