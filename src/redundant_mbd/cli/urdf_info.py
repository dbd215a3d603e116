"""``redundant-mbd inspect URDF``: a URDF's joints, limits, links and Pinocchio frames."""

from __future__ import annotations

import argparse

from .common import EXIT_OK


def run(args: argparse.Namespace) -> int:
    from ..urdf import inspect_urdf

    info = inspect_urdf(args.urdf)
    print(info.format_table())
    try:
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(args.urdf))
        print(f"\nPinocchio frames ({model.nframes}): " + ", ".join(f.name for f in model.frames))
    except Exception as exc:  # the yourdfpy table is still useful
        print(f"\nPinocchio cannot build the model: {exc}")
    return EXIT_OK
