"""``redundant-mbd plot RESULT --out DIR``: the result's PNG plots (the ``plots`` extra)."""

from __future__ import annotations

import argparse

from .common import EXIT_OK, load_result


def run(args: argparse.Namespace) -> int:
    from ..viz.plots import plot_result

    doc, scene = load_result(args)
    for file in plot_result(doc, scene.problem, args.out):
        print(f"wrote {file}")
    return EXIT_OK
