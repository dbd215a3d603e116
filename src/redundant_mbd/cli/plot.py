"""``redundant-mbd plot RESULT --out DIR``: the result's PNG plots (the ``plots`` extra); of a job
folder, its timeline."""

from __future__ import annotations

import argparse

from .common import EXIT_OK, load_result


def run(args: argparse.Namespace) -> int:
    if args.result.is_dir():
        from ..job import load_program
        from ..viz.plots import plot_job

        args.out.mkdir(parents=True, exist_ok=True)
        print(f"wrote {plot_job(load_program(args.result), args.out / 'job.png')}")
        return EXIT_OK
    from ..viz.plots import plot_result

    doc, scene = load_result(args)
    for file in plot_result(doc, scene.problem, args.out):
        print(f"wrote {file}")
    return EXIT_OK
