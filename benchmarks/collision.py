"""Collision-aware planning: the default solver with and without the scenes' ``[collision]``
tables, and the cost of the exact (dense) clearance check.

Per scene and start (every answer re-verified in float64 with the scene's collision model):
- ``scp, no collision``: the scene's problem without its ``[collision]`` table;
- ``scp``: the scene as shipped (collision rows in the convex subproblems).
Columns: t_f, the smallest clearance on ten times the path points, feasibility, wall time.
Then: the dense clearance check of one trajectory (ten times the path points, every checked
pair, exact hull distances), median of 5 cold runs; and MBD (the scene's settings, all starts in
one batch) without and with the collision table: each start's answer, and the median time of one
reverse step over 3 runs of each (from the step callbacks: sampling, kernels, the linearised
clearances of the samples and their re-linearisation, without the final re-verification).

Run: ``python benchmarks/collision.py [--scenes two_ur5_helix_post,two_ur5_helix]`` (needs the
``robots`` extra). Output: ``benchmarks/results/collision.txt``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, machine, paper_scene
from redundant_mbd import Scene, solve_mbd_batch
from redundant_mbd.solvers import solve_scp


def run_scene(name: str, out: list[str]) -> None:
    scene = paper_scene(ROOT / "robots" / f"{name}.toml")
    problem = scene.problem
    free_problem = problem.without_collision()
    collision = problem.collision
    out.append(
        f"\n{name}: {len(collision.pairs)} checked pairs, clearance "
        f"{1e3 * collision.clearance:g} mm, {problem.n_points} path points"
    )
    out.append(
        f"{'start':>5} {'method':<18} {'t_f (s)':>8} {'clearance (mm)':>14} {'pair':<44} "
        f"{'feasible':>8} {'wall (s)':>8}"
    )
    for k, start in enumerate(scene.starts):
        theta0 = scene.initial_guess(start).theta0
        ver0 = problem.verify(theta0)
        out.append(
            f"{k:>5} {'theta0':<18} {ver0.duration:8.4f} {1e3 * ver0.min_clearance:14.2f} "
            f"{' - '.join(ver0.clearance_pair):<44} {ver0.feasible!s:>8} {'':>8}"
        )
        for label, target in (("scp, no collision", free_problem), ("scp", problem)):
            began = time.perf_counter()
            result = solve_scp(target, theta0)
            wall = time.perf_counter() - began
            ver = problem.verify(result.theta)
            out.append(
                f"{k:>5} {label:<18} {ver.duration:8.4f} {1e3 * ver.min_clearance:14.2f} "
                f"{' - '.join(ver.clearance_pair):<44} {ver.feasible!s:>8} {wall:8.1f}"
            )
            print(out[-1], flush=True)
    theta = scene.initial_guess(scene.starts[0]).theta0
    times = []
    for _ in range(5):
        fresh = problem.without_collision()
        fresh.collision = collision  # an empty clearance cache: a cold check
        began = time.perf_counter()
        fresh.dense_clearance(theta)
        times.append(time.perf_counter() - began)
    out.append(
        f"dense clearance check of one trajectory ({10 * (problem.n_points - 1) + 1} "
        f"configurations x {len(collision.pairs)} pairs): median {statistics.median(times):.3f} s"
    )
    print(out[-1], flush=True)
    run_mbd(scene, out)


def run_mbd(scene: Scene, out: list[str], repeats: int = 3) -> None:
    problem = scene.problem
    theta0 = np.stack([scene.initial_guess(start).theta0 for start in scene.starts])
    out.append(
        f"{'start':>5} {'method':<18} {'t_f (s)':>8} {'clearance (mm)':>14} {'pair':<44} "
        f"{'feasible':>8} {'answer':>8}"
    )
    steps: dict[str, list[float]] = {}
    answers = {}
    for _ in range(repeats):
        for label, target in (("mbd, no collision", problem.without_collision()), ("mbd", problem)):
            stamps: list[float] = []
            answers[label] = solve_mbd_batch(
                target,
                theta0,
                scene.solver,
                rng=scene.seed,
                callback=lambda k, e, stamps=stamps: stamps.append(time.perf_counter()),
            )
            steps.setdefault(label, []).append((stamps[-1] - stamps[0]) / (len(stamps) - 1))
    for label, results in answers.items():
        for k, result in enumerate(results):
            ver = problem.verify(result.theta)
            out.append(
                f"{k:>5} {label:<18} {ver.duration:8.4f} {1e3 * ver.min_clearance:14.2f} "
                f"{' - '.join(ver.clearance_pair):<44} {ver.feasible!s:>8} {result.source:>8}"
            )
            print(out[-1], flush=True)
    free, aware = (statistics.median(steps[k]) for k in ("mbd, no collision", "mbd"))
    out.append(
        f"MBD step ({len(theta0)} starts x {scene.solver.samples} samples, {problem.n_joints} "
        f"joints): median {1e3 * free:.1f} ms without, {1e3 * aware:.1f} ms with the collision "
        f"table ({aware / free:.2f}x)"
    )
    print(out[-1], flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="two_ur5_helix_post,two_ur5_helix")
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "collision.txt"
    )
    args = parser.parse_args()
    out = [f"machine: {machine()}"]
    print(out[0], flush=True)
    for name in args.scenes.split(","):
        run_scene(name, out)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
