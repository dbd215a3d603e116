"""What a cell pays: t_f and the cycle time (run-up + process + run-out) of plans with and
without the plan options that make them programmable.

Per scene and start, the default solver (``scp``) on:
- ``paper``: the scene's problem as shipped (no jerk limit, ends at full speed); its program
  runs at the largest speed scale the limits allow (``program --speed-scale auto``);
- ``reachable``: ``reachable_from_rest = true``; program at the largest speed scale;
- ``reachable+jerk``: ``reachable_from_rest`` and ``jerk_limited``, the default
  ``rest_velocity_fraction`` (0.5) and others (``a=...``); program at the largest speed scale
  too (1 unless a run-up near the path's start would pass a position limit).
Every program is checked against every limit in every phase (exact) and, with a ``[collision]``
table, its run-up and run-out against the clearance (``clear``: their smallest distance) before
its numbers count
(``fastest_program``: the largest speed scale <= 1 at which it keeps them); its build time at that
scale is the median of 5.

Run: ``python benchmarks/program.py [--scenes fanblade,two_ur5_helix,panda_ur5_helix]``
(the spatial scenes need the ``robots`` extra). Output: ``benchmarks/results/program.txt``.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, machine, median_time
from redundant_mbd import Scene
from redundant_mbd.program import build_program, fastest_program
from redundant_mbd.solvers.registry import solve

FRACTIONS = (0.3, 0.7)


def variants(name: str) -> list[tuple[str, dict]]:
    out: list[tuple[str, dict]] = [
        ("paper", {}),
        ("reachable", {"reachable_from_rest": True}),
        ("reachable+jerk", {"reachable_from_rest": True, "jerk_limited": True}),
    ]
    out += [
        (
            f"reachable+jerk a={f:g}",
            {"reachable_from_rest": True, "jerk_limited": True, "rest_velocity_fraction": f},
        )
        for f in FRACTIONS
    ]
    return out


def run_scene(name: str, out: list[str]) -> None:
    base = Scene.load(ROOT / "robots" / f"{name}.toml")
    out.append(f"\n{name}: {len(base.starts)} starts, jerk limits = acceleration limits / 0.05 s")
    out.append(
        f"{'variant':<22} {'start':>5} {'t_f (s)':>8} {'scale':>6} {'run-up':>7} {'process':>8} "
        f"{'run-out':>8} {'cycle (s)':>9} {'feasible':>8} {'solve (s)':>9} {'program (ms)':>12} "
        f"{'clear (mm)':>10}"
    )
    summary = []
    for label, options in variants(name):
        scene = dataclasses.replace(base, **options)
        problem = scene.problem
        theta0 = [scene.initial_guess(s).theta0 for s in scene.starts]
        cycles, tfs = [], []
        for k, th in enumerate(theta0):
            began = time.perf_counter()
            (result,) = solve(
                "scp", problem, th[None], scene.solver, rng=scene.seed, method_settings=scene.scp
            )
            wall = time.perf_counter() - began
            ver = problem.verify(result.theta)
            prog = fastest_program(result, scene)
            if prog is None:
                out.append(f"{label:<22} {k:>5} {ver.duration:8.4f}  no program within the limits")
                print(out[-1], flush=True)
                continue
            assert all(lim.within for lim in prog.limit_ratios().values())
            scale = prog.speed_scale
            clear = "" if prog.clearance is None else f"{1e3 * min(prog.clearance.values()):.1f}"
            build = median_time(
                lambda r=result, c=scene, s=scale: build_program(r, c, speed_scale=s), 5
            )
            cycles.append(prog.cycle_time)
            tfs.append(ver.duration)
            out.append(
                f"{label:<22} {k:>5} {ver.duration:8.4f} {scale:6.3f} {prog.run_up_duration:7.4f} "
                f"{prog.process_duration:8.4f} {prog.run_out_duration:8.4f} "
                f"{prog.cycle_time:9.4f} {ver.feasible!s:>8} {wall:9.1f} {1e3 * build:12.1f} "
                f"{clear:>10}"
            )
            print(out[-1], flush=True)
        if cycles:
            summary.append((label, statistics.mean(tfs), statistics.mean(cycles), len(cycles)))
    out.append(f"{'mean over the programs':<22} {'t_f (s)':>14} {'cycle (s)':>9} {'programs':>8}")
    for label, tf, cycle, count in summary:
        out.append(f"{label:<22} {tf:14.4f} {cycle:9.4f} {count:>8}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="fanblade,two_ur5_helix,panda_ur5_helix")
    args = parser.parse_args()
    out = [f"machine: {machine()}"]
    for name in args.scenes.split(","):
        run_scene(name, out)
    target = ROOT / "benchmarks" / "results" / "program.txt"
    target.write_text("\n".join(out) + "\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
