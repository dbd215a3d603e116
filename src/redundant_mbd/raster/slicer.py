"""Slicing a mesh with parallel planes and chaining each plane's segments into pieces: open
polylines and closed loops, each segment with the face it lies on."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .mesh import PartMesh

#: Segment ends closer than this (relative to the mesh's size) are one point of a chain.
JOIN_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Piece:
    """A connected part of one plane's cut through the mesh.

    Attributes:
        points: (k, 3) polyline on the surface (a closed loop repeats its first point last).
        faces: (k - 1,) the face each segment lies on.
        closed: Whether it is a loop.
    """

    points: np.ndarray
    faces: np.ndarray
    closed: bool


def heights(mesh: PartMesh, step: np.ndarray, spacing: float) -> np.ndarray:
    """Plane offsets along ``step``: ``ceil(width / spacing)`` planes ``spacing`` apart, centred
    on the mesh, so each stroke covers a band of one spacing and the outer bands end within
    half a spacing of the edges."""
    along = mesh.vertices @ step
    lo, hi = float(along.min()), float(along.max())
    n = max(1, math.ceil((hi - lo) / spacing - 1e-6))  # a width of float32 vertices
    return 0.5 * (lo + hi) + spacing * (np.arange(n) - 0.5 * (n - 1))


def slice_mesh(mesh: PartMesh, step: np.ndarray, offset: float) -> list[Piece]:
    """The pieces of the plane ``x . step = offset`` through ``mesh``."""
    from trimesh.intersections import mesh_plane

    segments, faces = mesh_plane(mesh.trimesh(), step, step * offset, return_faces=True)
    if len(segments) == 0:
        return []
    return _chain(np.asarray(segments, float), np.asarray(faces, int), _size(mesh))


def _size(mesh: PartMesh) -> float:
    return float(np.ptp(mesh.vertices, axis=0).max())


def _chain(segments: np.ndarray, faces: np.ndarray, size: float) -> list[Piece]:
    """Join segments (m, 2, 3) that share ends into polylines; a vertex where more than two
    segments meet ends the chains through it."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    ends = segments.reshape(-1, 3)
    pairs = cKDTree(ends).query_pairs(JOIN_TOLERANCE * max(size, 1.0), output_type="ndarray")
    n = len(ends)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, node = connected_components(graph, directed=False)
    a, b = node[0::2], node[1::2]
    seen: set[tuple[int, int]] = set()
    edges: list[tuple[int, int, int]] = []  # (node, node, face)
    for k, (i, j) in enumerate(zip(a.tolist(), b.tolist(), strict=True)):
        key = (min(i, j), max(i, j))
        if i != j and key not in seen:  # no zero-length segment, an in-plane edge once
            seen.add(key)
            edges.append((i, j, int(faces[k])))
    position = np.zeros((node.max() + 1, 3))
    position[node] = ends
    return _walk(edges, position)


def _walk(edges: list[tuple[int, int, int]], position: np.ndarray) -> list[Piece]:
    incident: dict[int, list[int]] = {}
    for e, (i, j, _) in enumerate(edges):
        incident.setdefault(i, []).append(e)
        incident.setdefault(j, []).append(e)
    used = np.zeros(len(edges), bool)
    pieces = []
    # Open chains start at their ends (and at branch points); what is left are loops.
    starts = [v for v, es in incident.items() if len(es) != 2]
    starts += [v for v, es in incident.items() if len(es) == 2]
    for start in starts:
        for first in incident[start]:
            if used[first]:
                continue
            nodes, chain_faces, e, v = [start], [], first, start
            while True:
                used[e] = True
                i, j, face = edges[e]
                v = j if i == v else i
                nodes.append(v)
                chain_faces.append(face)
                if v == start or len(incident[v]) != 2:
                    break
                e = next((f for f in incident[v] if not used[f]), -1)
                if e < 0:
                    break
            pieces.append(
                Piece(
                    position[nodes], np.asarray(chain_faces), closed=v == start and len(nodes) > 3
                )
            )
    return pieces
