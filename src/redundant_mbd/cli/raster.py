"""``redundant-mbd raster MESH --out DIR``: strokes that cover a part, as path CSVs."""

from __future__ import annotations

import argparse
import time

from ..exceptions import InputError
from .common import EXIT_OK


def run(args: argparse.Namespace) -> int:
    from ..raster import RasterSettings, raster, write_raster

    side = None if args.side.strip().lower() == "all" else _side(args.side)
    settings = RasterSettings(
        spacing=args.spacing,
        point_spacing=args.point_spacing,
        standoff=args.standoff,
        extend=args.extend,
        gap=args.gap,
        min_length=args.min_length,
        direction=args.direction,
        side=side,
        side_angle=args.side_angle,
        step=args.step,
        order=args.order,
        cross_hatch=args.cross_hatch,
        units=args.units,
        xyz=args.xyz,
        rpy=args.rpy,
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


def _side(text: str) -> tuple[float, float, float]:
    parts = text.replace(",", " ").split()
    try:
        x, y, z = (float(p) for p in parts)
    except ValueError:  # not numbers, or not three
        raise InputError(f"--side: give 'x,y,z' or 'all', got {text!r}") from None
    return x, y, z
