"""``redundant-mbd export RESULT --out CSV``: the timed joint trajectory."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .common import EXIT_OK, load_result


def run(args: argparse.Namespace) -> int:
    from ..trajectory import Trajectory, export_csv, limit_ratios

    doc, scene = load_result(args)
    dual = scene.dual_arm
    chain = dual.chain
    prismatic = np.concatenate([chain.workpiece.prismatic, chain.tool.prismatic])
    t, _, qd, qdd = export_csv(Trajectory.from_result(doc), args.rate, args.out, prismatic)
    vel, acc = limit_ratios(qd, qdd, dual.velocity_limits, dual.acceleration_limits)
    print(
        f"wrote {args.out}: {len(t)} samples at {args.rate:g} Hz over {t[-1]:.4f} s; worst "
        f"velocity / limit {vel:.4f}, acceleration / limit {acc:.4f}"
    )
    if max(vel, acc) > 1.0 + 1e-6:
        print(
            "note: t_f is exact at the path points; between them the polynomial exceeds a "
            f"limit by {100 * (max(vel, acc) - 1):.2f} %",
            file=sys.stderr,
        )
    return EXIT_OK
