"""``redundant-mbd program RESULT --out DIR``: the program a cell runs (CSV, ROS 2 YAML, JSON)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from ..exceptions import RedundantMBDError
from ..results import write_json_atomic
from .common import EXIT_OK, load_result

if TYPE_CHECKING:
    from ..scene import Scene


def run(args: argparse.Namespace) -> int:
    if args.rate <= 0:
        raise RedundantMBDError(f"--rate must be > 0 Hz, got {args.rate:g}")
    doc, scene = load_result(args)
    prog = build_from_args(args, doc, scene)
    args.out.mkdir(parents=True, exist_ok=True)
    samples = prog.to_csv(args.out / "program.csv", args.rate)
    yamls = prog.to_ros2_yaml(args.out, args.rate)
    summary = prog.summary()
    summary["rate"] = args.rate
    summary["samples"] = len(samples.t)
    write_json_atomic(summary, args.out / "program.json")
    up, proc, out = (summary["durations"][p] for p in ("run-up", "process", "run-out"))
    speed = "" if prog.tcp_speed is None else f", tool speed {prog.tcp_speed:.4g} m/s"
    print(
        f"cycle {prog.cycle_time:.4f} s: run-up {up:.4f} s, process {proc:.4f} s (plan t_f "
        f"{prog.plan_duration:.4f} s, speed scale {prog.speed_scale:g}, stretch "
        f"{prog.stretch:.7f}{speed}), run-out {out:.4f} s; tool on from {prog.tool_on[0]:.4f} s "
        f"to {prog.tool_on[1]:.4f} s"
    )
    for phase, lim in prog.limit_ratios().items():
        print(
            f"  {phase:>8}: worst velocity / limit {lim.velocity:.4f} ({lim.velocity_joint}), "
            f"acceleration {lim.acceleration:.4f} ({lim.acceleration_joint}), jerk "
            f"{lim.jerk:.4f} ({lim.jerk_joint})"
        )
    files = [args.out / "program.csv", *yamls, args.out / "program.json"]
    print(f"wrote {', '.join(map(str, files))} ({len(samples.t)} samples at {args.rate:g} Hz)")
    return EXIT_OK


def build_from_args(args: argparse.Namespace, doc: dict[str, Any], scene: Scene) -> Any:
    """The program of the command line's options (homes, speed scale)."""
    from ..program import build_program, largest_speed_scale

    scale = args.speed_scale
    if scale == "auto":
        largest = largest_speed_scale(doc, scene, args.home_tool, args.home_workpiece)
        if largest <= 0:
            raise RedundantMBDError(
                f"{args.result}: no speed scale gives a program within the limits with these "
                "homes (the run-up or run-out passes a position limit at any speed)"
            )
        scale = min(float(f"{largest:.3g}"), largest)  # three digits, never above the largest
    prog = build_program(doc, scene, args.home_tool, args.home_workpiece, speed_scale=scale)
    prog.source = str(args.result)
    return prog
