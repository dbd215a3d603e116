"""``redundant-mbd raster MESH --out DIR``: strokes that cover a part, as path CSVs."""

from __future__ import annotations

import argparse
import time

from ..exceptions import InputError
from .common import EXIT_OK


def run(args: argparse.Namespace) -> int:
    from ..raster import RasterSettings, raster, write_raster

    side = None if [w.lower() for w in args.side] == ["all"] else _side(args.side)
    settings = RasterSettings(
        spacing=args.spacing,
        point_spacing=args.point_spacing,
        standoff=args.standoff,
        extend=args.extend,
        gap=args.gap,
        min_length=args.min_length,
        direction=tuple(args.direction),
        side=side,
        side_angle=args.side_angle,
        step=None if args.step is None else tuple(args.step),
        order=args.order,
        cross_hatch=args.cross_hatch,
        units=args.units,
        xyz=tuple(args.xyz),
        rpy=tuple(args.rpy),
    )
    t0 = time.perf_counter()
    made = raster(args.mesh, settings)  # every check before anything is written
    seconds = time.perf_counter() - t0
    doc = write_raster(made, args.out, preview=not args.no_preview)
    lengths = [s["length"] for s in doc["strokes"]]
    print(
        f"{len(lengths)} strokes, {doc['length']:.4f} m in all (shortest {min(lengths):.4f} m, "
        f"longest {max(lengths):.4f} m), made in {seconds:.2f} s: {args.out}/raster.json"
    )
    if doc["preview"] is None and not args.no_preview:
        print("no preview: pip install 'redundant-mbd[plots]' for raster.png")
    return EXIT_OK


def _side(words: list[str]) -> tuple[float, float, float]:
    try:
        x, y, z = (float(w) for w in words)
    except ValueError:  # not numbers, or not three
        raise InputError(f"--side: give X Y Z or all, got {' '.join(words)!r}") from None
    return x, y, z
