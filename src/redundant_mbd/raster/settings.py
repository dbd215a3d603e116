"""The options of a raster (:class:`RasterSettings`), each checked with a one-line error that
names it."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..exceptions import InputError

#: Length units a part mesh may be written in, and their size in metres.
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
#: How the strokes follow each other: ``snake`` turns back on every other slice, ``one-way``
#: runs every stroke along ``direction``.
ORDERS = ("snake", "one-way")


@dataclass(frozen=True)
class RasterSettings:
    """How a part's surface is covered with strokes (lengths in metres, angles in degrees).

    Attributes:
        spacing: Distance between neighbouring slicing planes (between strokes), > 0.
        point_spacing: Distance between neighbouring points of a stroke, > 0 (each stroke's
            length is split into a whole number of equal intervals nearest to it).
        standoff: The nozzle path's distance from the surface along the outward normal, >= 0
            (0: the tool TCP is the spray spot on the surface).
        extend: Straight lead-in and lead-out added at both ends of every open stroke along its
            end tangent, normals held, >= 0.
        gap: Pieces of one slice closer than this are bridged into one stroke (wider gaps and
            holes split it), >= 0.
        min_length: Strokes shorter than this (before ``extend``) are dropped, >= 0.
        direction: The way the strokes run (the first one, with ``order = "snake"``), in the
            workpiece TCP frame.
        side: Cover the faces whose outward normal is within ``side_angle`` of this direction;
            None: every face.
        side_angle: See ``side``, in (0, 180].
        step: Normal of the slicing planes (from one stroke to the next); None: ``side`` x
            ``direction`` (needed when ``side`` is None).
        order: One of :data:`ORDERS`.
        cross_hatch: A second pass with ``direction`` and ``step`` swapped.
        units: The mesh file's length unit, one of :data:`UNITS`.
        xyz: The mesh's position in the workpiece TCP frame (m, after ``units``).
        rpy: Its orientation, roll-pitch-yaw (rad).
    """

    spacing: float = 0.01
    point_spacing: float = 0.002
    standoff: float = 0.0
    extend: float = 0.0
    gap: float = 0.01
    min_length: float = 0.01
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    side: tuple[float, float, float] | None = (0.0, 0.0, 1.0)
    side_angle: float = 60.0
    step: tuple[float, float, float] | None = None
    order: str = "snake"
    cross_hatch: bool = False
    units: str = "m"
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _frame: Any = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("spacing", "point_spacing"):
            _number(name, getattr(self, name), positive=True)
        for name in ("standoff", "extend", "gap", "min_length"):
            _number(name, getattr(self, name), positive=False)
        angle = _number("side_angle", self.side_angle, positive=True)
        if angle > 180.0:
            raise InputError(f"side_angle must be in (0, 180] degrees, got {self.side_angle!r}")
        if self.order not in ORDERS:
            raise InputError(f"order must be one of {', '.join(ORDERS)}, got {self.order!r}")
        if self.units not in UNITS:
            raise InputError(f"units must be one of {', '.join(UNITS)}, got {self.units!r}")
        if not isinstance(self.cross_hatch, bool):
            raise InputError(f"cross_hatch must be true or false, got {self.cross_hatch!r}")
        for name in ("xyz", "rpy"):
            _vector(name, getattr(self, name), unit=False)
        direction = _vector("direction", self.direction)
        side = None if self.side is None else _vector("side", self.side)
        if self.step is not None:
            step = _vector("step", self.step)
        elif side is None:
            raise InputError("step is needed when side covers every face (side = all)")
        else:
            step = np.cross(side, direction)
            if np.linalg.norm(step) < 1e-9:
                raise InputError("direction is parallel to side: give step (the planes' normal)")
            step = step / np.linalg.norm(step)
        along = direction - (direction @ step) * step
        if np.linalg.norm(along) < 1e-9:
            raise InputError("direction is parallel to step: strokes must run across the planes")
        object.__setattr__(self, "_frame", (along / np.linalg.norm(along), step, side))

    @property
    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Unit vectors: the strokes' direction in the planes, the planes' normal, the side."""
        return self._frame

    @property
    def cos_side(self) -> float:
        return math.cos(math.radians(self.side_angle))

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out.pop("_frame")
        return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}


def _number(name: str, value: Any, positive: bool) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or (value <= 0 if positive else value < 0):
        bound = "> 0" if positive else ">= 0"
        raise InputError(f"{name} must be a number {bound}, got {value!r}")
    return float(value)


def _vector(name: str, value: Any, unit: bool = True) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        v = np.empty(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be three finite numbers, got {value!r}")
    if unit:
        norm = float(np.linalg.norm(v))
        if norm < 1e-12:
            raise InputError(f"{name} must not have zero length, got {value!r}")
        v = v / norm
    return v
