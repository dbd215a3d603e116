"""``redundant-mbd job JOB.toml --out DIR``: a whole part planned as one program."""

from __future__ import annotations

import argparse

from ..exceptions import RedundantMBDError
from .common import EXIT_OK
from .sweep import SweepProgress, engine_from_args


def run(args: argparse.Namespace) -> int:
    from ..job import load_job, plan_job, write_job

    engine = engine_from_args(args)
    spec = load_job(args.job)
    if args.out.exists() and not args.out.is_dir():
        raise RedundantMBDError(f"--out {args.out}: exists and is not a folder")
    bar = SweepProgress("strokes")
    try:
        plan = plan_job(spec, args.out, engine, progress=bar)
    finally:
        bar.close()
    files = write_job(plan, args.out)
    program = plan.program
    sweep = plan.sweep
    print(
        f"job {spec.file.name}: {len(spec.strokes)} strokes ({sweep.ran} planned now, "
        f"{sweep.skipped} from the cache), order {spec.order}, direction {spec.direction}, "
        f"transitions {spec.transitions}, tcp_speed {spec.tcp_speed}"
    )
    order = " ".join(
        f"{plan.variants[n].stroke}{'<' if plan.variants[n].backwards else ''}"
        for n in plan.tour.nodes
    )
    print(f"order (< backwards): {order}{'' if plan.tour.exact else ' (heuristic)'}")
    speeds = sorted(plan.speeds)
    print(
        f"cycle {program.cycle_time:.3f} s: run-up {program.kind_time('run-up'):.3f}, strokes "
        f"{program.kind_time('stroke'):.3f} (tool on {100 * program.tool_on_time / program.cycle_time:.0f} %), "
        f"transitions {program.kind_time('transition'):.3f}, run-out "
        f"{program.kind_time('run-out'):.3f} s; TCP speed {speeds[0]:.3f}-{speeds[-1]:.3f} m/s"
    )
    clear = [p.clearance for p in program.phases if p.clearance is not None]
    if clear:
        print(f"smallest clearance {1e3 * min(clear):.2f} mm (every phase, exact motion sampled)")
    print("wrote " + ", ".join(str(f) for f in files))
    print(f"wall {plan.wall_s:.1f} s")
    return EXIT_OK
