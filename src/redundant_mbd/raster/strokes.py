"""From a part's mesh to strokes: slice, orient, bridge small gaps, offset by the standoff,
extend, resample at an even point spacing along the nozzle's path, order."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import InputError
from .mesh import PartMesh, load_part_mesh, select_faces
from .settings import RasterSettings
from .slicer import Piece, heights, slice_mesh

#: The surface curve is sampled this many times finer than ``point_spacing`` before the standoff
#: offset and the even resampling (the nozzle's path bends where the normals turn).
DENSE = 8


@dataclass(frozen=True)
class Stroke:
    """One stroke in the workpiece TCP frame (metres).

    Attributes:
        points: (n, 3) the nozzle path (surface + standoff x normal), evenly spaced in arc length.
        normals: (n, 3) unit outward surface normals (held on the lead-in and lead-out).
        surface: (n, 3) the surface points under the nozzle, ``points - standoff * normals``
            (on the mesh to second order in its sampling, about 1e-8 m at 2 mm spacing on a
            0.1 m radius; on the lead-in and lead-out: the end tangent's straight line).
        pass_index: 0, or 1 for the cross-hatch pass.
        slice_index: Which plane of its pass, from the lowest along ``step``.
        closed: A loop (no lead-in or lead-out; its last point is its first).
        reversed: Runs against ``direction`` (every other slice of a snake).
        surface_length: Length on the part, before ``extend``.
    """

    points: np.ndarray
    normals: np.ndarray
    surface: np.ndarray
    pass_index: int
    slice_index: int
    closed: bool
    reversed: bool
    surface_length: float

    @property
    def length(self) -> float:
        """The nozzle path's length (lead-in and lead-out included)."""
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())

    @property
    def point_spacing(self) -> float:
        return self.length / (len(self.points) - 1)


@dataclass(frozen=True)
class Raster:
    """The strokes that cover a part, in spraying order, with what made them."""

    strokes: list[Stroke]
    settings: RasterSettings
    mesh: PartMesh

    @property
    def length(self) -> float:
        return float(sum(s.length for s in self.strokes))


def raster(mesh: PartMesh | str | Path, settings: RasterSettings | None = None) -> Raster:
    """Cover ``mesh`` (a :class:`PartMesh` in the workpiece TCP frame, or a mesh file placed by
    ``settings``) with strokes. One-line :class:`InputError` when no stroke is left."""
    settings = settings or RasterSettings()
    part = mesh if isinstance(mesh, PartMesh) else load_part_mesh(mesh, settings)
    covered = select_faces(part, settings)
    along, step, _ = settings.frame
    passes = [(along, step)]
    if settings.cross_hatch:
        passes.append((step, along))
    strokes: list[Stroke] = []
    for index, (a, s) in enumerate(passes):
        strokes += _pass(covered, settings, a, s, index)
    if not strokes:
        raise InputError(
            f"{part.source}: no stroke of at least min_length {settings.min_length} m "
            f"(spacing {settings.spacing} m)"
        )
    return Raster(strokes, settings, part)


def _pass(
    mesh: PartMesh, settings: RasterSettings, along: np.ndarray, step: np.ndarray, index: int
) -> list[Stroke]:
    out: list[Stroke] = []
    turned = False
    for k, offset in enumerate(heights(mesh, step, settings.spacing)):
        pieces = [_orient(p, along, step) for p in slice_mesh(mesh, step, offset)]
        dense = [_dense(mesh, p, settings) for p in pieces]
        curves = _bridge(dense, along, settings.gap, settings.point_spacing / DENSE)
        curves = [c for c in curves if c.length >= settings.min_length]
        if not curves:
            continue
        backwards = settings.order == "snake" and turned
        if backwards:
            curves = [c.flipped() for c in reversed(curves)]
        out += [_stroke(c, settings, index, k, backwards) for c in curves]
        turned = not turned
    return out


def _orient(piece: Piece, along: np.ndarray, step: np.ndarray) -> Piece:
    """Open pieces run along ``along``; loops turn counter-clockwise about ``step`` and start
    where they cross the half-plane through their centre towards ``along`` (the same seam on
    every slice)."""
    p = piece.points
    if not piece.closed:
        if (p[-1] - p[0]) @ along < 0:
            return Piece(p[::-1].copy(), piece.faces[::-1].copy(), False)
        return piece
    ring, faces = p[:-1], piece.faces
    centre = ring.mean(axis=0)
    side = np.cross(step, along)
    angle = np.arctan2((ring - centre) @ side, (ring - centre) @ along)
    turn = np.sum(np.unwrap(np.diff(np.append(angle, angle[0]))))
    if turn < 0:  # clockwise: reverse (segment k joins ring k and k + 1)
        ring, faces = ring[::-1].copy(), faces[::-1].copy()
        angle = angle[::-1]
        ring, faces, angle = np.roll(ring, 1, 0), faces, np.roll(angle, 1)
    nxt = np.roll(angle, -1)
    crossing = np.flatnonzero((angle < 0) & (nxt >= 0) & (nxt - angle < math.pi))
    k = int(crossing[0]) if len(crossing) else int(np.argmin(np.abs(angle)))
    t = -angle[k] / (nxt[k] - angle[k]) if len(crossing) and nxt[k] != angle[k] else 0.0
    seam = ring[k] + t * (ring[(k + 1) % len(ring)] - ring[k])
    order = np.roll(np.arange(len(ring)), -(k + 1))
    points = np.vstack([seam, ring[order], seam])
    faces = np.concatenate([[faces[k]], faces[order]])
    return Piece(points, faces, True)


@dataclass(frozen=True)
class _Curve:
    """A densely sampled surface curve with its normals."""

    surface: np.ndarray
    normals: np.ndarray
    closed: bool

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.surface, axis=0), axis=1).sum())

    def flipped(self) -> _Curve:
        return _Curve(self.surface[::-1].copy(), self.normals[::-1].copy(), self.closed)


def _dense(mesh: PartMesh, piece: Piece, settings: RasterSettings) -> _Curve:
    """Points every ``point_spacing / DENSE`` or closer along each segment, with the normals
    interpolated on the segment's face."""
    a, b = piece.points[:-1], piece.points[1:]
    count = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) * DENSE / settings.point_spacing))
    count = count.astype(int)
    segment = np.repeat(np.arange(len(a)), count)
    t = (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)) / count[segment]
    points = a[segment] + t[:, None] * (b - a)[segment]
    normals = mesh.normals_at(piece.faces[segment], points)
    last_normal = mesh.normals_at(piece.faces[-1:], piece.points[-1:])
    return _Curve(
        np.vstack([points, piece.points[-1:]]), np.vstack([normals, last_normal]), piece.closed
    )


def _bridge(curves: list[_Curve], along: np.ndarray, gap: float, spacing: float) -> list[_Curve]:
    """Open curves of one slice in order along ``along``; neighbours less than ``gap`` apart
    joined by a straight bridge sampled every ``spacing`` (normals interpolated)."""
    loops = [c for c in curves if c.closed]
    open_ = sorted((c for c in curves if not c.closed), key=lambda c: float(c.surface[0] @ along))
    joined: list[_Curve] = []
    for curve in open_:
        if joined and np.linalg.norm(curve.surface[0] - joined[-1].surface[-1]) < gap:
            prev = joined.pop()
            a, b = prev.surface[-1], curve.surface[0]
            t = np.linspace(0.0, 1.0, max(2, math.ceil(np.linalg.norm(b - a) / spacing) + 1))
            t = t[1:-1, None]
            normals = (1 - t) * prev.normals[-1] + t * curve.normals[0]
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            joined.append(
                _Curve(
                    np.vstack([prev.surface, a + t * (b - a), curve.surface]),
                    np.vstack([prev.normals, normals, curve.normals]),
                    False,
                )
            )
        else:
            joined.append(curve)
    return joined + loops


def _stroke(
    curve: _Curve, settings: RasterSettings, pass_index: int, slice_index: int, backwards: bool
) -> Stroke:
    surface, normals = curve.surface, curve.normals
    if settings.extend > 0 and not curve.closed:
        surface, normals = _extended(surface, normals, settings.extend, settings.point_spacing)
    nozzle = surface + settings.standoff * normals
    points, nrm = _resample(nozzle, normals, settings.point_spacing)
    surf = points - settings.standoff * nrm  # on the mesh to second order in its sampling
    return Stroke(points, nrm, surf, pass_index, slice_index, curve.closed, backwards, curve.length)


def _extended(
    surface: np.ndarray, normals: np.ndarray, extend: float, point_spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Straight continuations of ``extend`` at both ends along the tangent over the last
    ``point_spacing`` (or the whole curve when shorter), normals held."""

    def tangent(curve: np.ndarray) -> np.ndarray:
        run = np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))
        k = min(int(np.searchsorted(run, point_spacing)) + 1, len(curve) - 1)
        d = curve[0] - curve[k]
        return d / np.linalg.norm(d)

    head = surface[0] + extend * tangent(surface)
    tail = surface[-1] + extend * tangent(surface[::-1])
    return (
        np.vstack([head, surface, tail]),
        np.vstack([normals[:1], normals, normals[-1:]]),
    )


def _resample(
    nozzle: np.ndarray, normals: np.ndarray, point_spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Evenly spaced points along the nozzle's path: its length split into the whole number of
    intervals nearest to ``point_spacing``; the normals at the same arc length."""
    steps = np.linalg.norm(np.diff(nozzle, axis=0), axis=1)
    keep = np.concatenate([[True], steps > 0])  # a seam's repeated point
    nozzle, normals = nozzle[keep], normals[keep]
    s = np.concatenate([[0.0], np.cumsum(steps[steps > 0])])
    n = max(1, round(s[-1] / point_spacing))
    target = np.linspace(0.0, s[-1], n + 1)

    def at(values: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(target, s, values[:, d]) for d in range(3)], axis=1)

    nrm = at(normals)
    return at(nozzle), nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
