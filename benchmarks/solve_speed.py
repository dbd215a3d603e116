"""Wall time of fan-blade solves, time to quality, and memory.

Sections (all by default; pick with --only):
  single    one start, 200 steps x 256 samples, after warm-up (float32 and float64 kernels)
  cold      a first solve in a fresh process: compilation included (empty numba cache), then cached
  batch     all eight starts in one batched call
  quality   mean t_f over the eight starts for a grid of budgets (steps x samples), against 200 x 256
  memory    peak resident memory of short solves for samples x points up to 4096 x 2000
  seeds     the --fast preset and its neighbours against 200 x 256 over three seeds
  stride    the projection on every k-th path point: kernel time per step and solve quality
Run: ``python benchmarks/solve_speed.py [--only single,batch]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from _common import ROOT, SCENE, machine, median_time, paper_scene
from redundant_mbd import (
    BernsteinBasis,
    MBDSettings,
    Scene,
    solve_mbd,
    solve_mbd_batch,
)
from redundant_mbd.fast import projection_points

COLD = """
import json, sys, time
t0 = time.perf_counter()
import dataclasses
from redundant_mbd import Scene, MBDSettings, solve_mbd
scene = dataclasses.replace(Scene.load(sys.argv[1]), objective="t_f")  # the paper's problem
guess = scene.initial_guess(scene.tool_angles[0])
t1 = time.perf_counter()
r = solve_mbd(scene.problem, guess.theta0, MBDSettings(precision=sys.argv[2]), rng=0)
t2 = time.perf_counter()
print(json.dumps({"setup": t1 - t0, "solve": t2 - t1, "t_f": r.duration}))
"""

MEMORY = """
import json, resource, sys
import numpy as np
sys.path.insert(0, sys.argv[4])
from make_fanblade_leading_edge import arc_length_resample
from redundant_mbd import CartesianPath, MBDSettings, MinTimeProblem, Scene, solve_mbd
samples, points = int(sys.argv[2]), int(sys.argv[3])
scene = Scene.load(sys.argv[1])
problem = MinTimeProblem(scene.dual_arm, CartesianPath(arc_length_resample(points)), 0.005)
theta0 = problem.fit(np.zeros((6, points))) + scene.initial_guess(5.12).theta0
solve_mbd(problem, theta0, MBDSettings(steps=1, samples=8), rng=0)  # compile, load
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
r = solve_mbd(problem, theta0, MBDSettings(steps=3, samples=samples), rng=0)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"base_mb": base / 1024, "peak_mb": peak / 1024, "step_s": r.runtime_s / 3}))
"""


def run_script(code: str, args: list[str], env: dict[str, str] | None = None) -> dict:
    """Run ``code`` in a fresh Python process; the JSON document on its last line of output."""
    out = subprocess.run(
        [sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, check=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def single(scene: Scene) -> None:
    guess = scene.initial_guess(scene.tool_angles[0])
    print("\none start (phi = 5.12), 200 steps x 256 samples, N = 500, projection on")
    print(f"{'kernels':<10} {'median wall (s)':>16} {'t_f (s)':>8}")
    for prec in ("float32", "float64"):
        settings = MBDSettings(precision=prec)
        result = solve_mbd(scene.problem, guess.theta0, settings, rng=0)
        wall = median_time(
            lambda s=settings: solve_mbd(scene.problem, guess.theta0, s, rng=0), repeat=3, warmup=0
        )
        print(f"{prec:<10} {wall:16.3f} {result.duration:8.3f}")


def cold() -> None:
    print("\nfirst solve in a fresh process (one start, 200 x 256); empty: new kernel folder and")
    print("numba cache (a fresh machine), warm: the same folders again (numba import is in solve)")
    print(
        f"{'kernels':<10} {'compile helper':<15} {'cache':<6} {'import+setup (s)':>16} "
        f"{'solve (s)':>10} {'total (s)':>10}"
    )
    for prec in ("float32", "float64"):
        for helper in ("on", "off"):
            with tempfile.TemporaryDirectory() as folder:
                env = dict(
                    os.environ,
                    NUMBA_CACHE_DIR=os.path.join(folder, "numba"),
                    REDUNDANT_MBD_KERNEL_DIR=os.path.join(folder, "kernels"),
                    REDUNDANT_MBD_COMPILE_HELPER="1" if helper == "on" else "0",
                )
                for label in ("empty", "warm"):
                    doc = run_script(COLD, [str(SCENE), prec], env)
                    print(
                        f"{prec:<10} {helper:<15} {label:<6} {doc['setup']:16.2f} "
                        f"{doc['solve']:10.2f} {doc['setup'] + doc['solve']:10.2f}"
                    )


def batch(scene: Scene) -> None:
    theta0 = np.stack([scene.initial_guess(phi).theta0 for phi in scene.tool_angles])
    settings = MBDSettings()
    results = solve_mbd_batch(scene.problem, theta0, settings, rng=0)
    wall = median_time(
        lambda: solve_mbd_batch(scene.problem, theta0, settings, rng=0), repeat=3, warmup=0
    )
    tf = np.mean([r.duration for r in results])
    print(
        f"\nall {len(theta0)} starts in one batched call (200 x 256 each): median wall "
        f"{wall:.2f} s, mean t_f {tf:.4f} s, feasible {sum(r.feasible for r in results)}/8"
    )


def quality(scene: Scene, steps_grid: list[int], samples_grid: list[int]) -> None:
    theta0 = np.stack([scene.initial_guess(phi).theta0 for phi in scene.tool_angles])
    rows = []
    for steps in steps_grid:
        for samples in samples_grid:
            settings = MBDSettings(steps=steps, samples=samples)
            t0 = time.perf_counter()
            results = solve_mbd_batch(scene.problem, theta0, settings, rng=0)
            wall = time.perf_counter() - t0
            rows.append(
                (
                    steps,
                    samples,
                    np.mean([r.duration for r in results]),
                    wall,
                    sum(r.feasible for r in results),
                )
            )
    ref = next(r[2] for r in rows if r[0] == 200 and r[1] == 256)
    print(f"\ntime to quality: eight starts batched, mean t_f against 200 x 256 ({ref:.4f} s)")
    print(
        f"{'steps':>5} {'samples':>7} {'budget':>7} {'mean t_f':>9} {'vs ref':>7} "
        f"{'feasible':>8} {'wall (s)':>8}"
    )
    for steps, samples, tf, wall, feas in sorted(rows, key=lambda r: r[0] * r[1]):
        mark = " *" if tf <= 1.01 * ref else ""
        print(
            f"{steps:5d} {samples:7d} {steps * samples:7d} {tf:9.4f} {100 * (tf / ref - 1):+6.1f}%"
            f" {feas:>6}/8 {wall:8.2f}{mark}"
        )
    within = [r for r in rows if r[2] <= 1.01 * ref]
    best = min(within, key=lambda r: r[0] * r[1])
    print(
        f"smallest budget within 1 %: {best[0]} steps x {best[1]} samples, {best[3]:.2f} s "
        "for the eight starts"
    )


def seeds(scene: Scene, budgets: list[tuple[int, int]], seeds: tuple[int, ...] = (0, 1, 2)) -> None:
    theta0 = np.stack([scene.initial_guess(phi).theta0 for phi in scene.tool_angles])
    print(f"\nmean t_f of the eight starts per seed {list(seeds)} (one batched call each)")
    print(f"{'steps':>5} {'samples':>7} {'per seed':>28} {'mean':>7} {'median wall (s)':>15}")
    for steps, samples in budgets:
        tfs, walls = [], []
        for seed in seeds:
            t0 = time.perf_counter()
            results = solve_mbd_batch(
                scene.problem, theta0, MBDSettings(steps=steps, samples=samples), rng=seed
            )
            walls.append(time.perf_counter() - t0)
            tfs.append(np.mean([r.duration for r in results]))
        per_seed = " ".join(f"{v:.4f}" for v in tfs)
        print(
            f"{steps:5d} {samples:7d} {per_seed:>28} {np.mean(tfs):7.4f} {np.median(walls):15.2f}"
        )


def stride(scene: Scene, strides: tuple[int, ...] = (1, 2, 4, 8)) -> None:
    problem = scene.problem
    guess = scene.initial_guess(scene.tool_angles[0])
    theta0 = np.stack([scene.initial_guess(phi).theta0 for phi in scene.tool_angles])
    rng = np.random.default_rng(0)
    change = BernsteinBasis(9).change_to(problem.basis)
    samples = guess.theta0 + rng.normal(scale=0.05, size=(256, 6, 10)) @ change.T
    step: dict[int, list[float]] = {k: [] for k in strides}
    for _ in range(5):  # interleaved: the machine's drift hits every stride alike
        for k in strides:
            step[k].append(
                median_time(
                    lambda k=k: problem.project_evaluate(samples, 2, precision="float32", stride=k),
                    repeat=9,
                )
            )
    print("\nprojection stride: one 256-sample step (2 Gauss-Newton iterations + evaluation)")
    print("and the eight starts batched, 200 x 256, seed 0")
    print(
        f"{'stride':>6} {'points':>6} {'step (ms)':>9} {'vs 1':>6} {'8 starts (s)':>12} "
        f"{'mean t_f':>9} {'feasible':>8} {'max E (mm)':>10}"
    )
    base = float(np.median(step[strides[0]]))
    for k in strides:
        t0 = time.perf_counter()
        results = solve_mbd_batch(problem, theta0, MBDSettings(projection_stride=k), rng=0)
        wall = time.perf_counter() - t0
        ms = float(np.median(step[k]))
        print(
            f"{k:6d} {len(projection_points(problem.n_points, k, problem.n_coeffs)):6d} "
            f"{1e3 * ms:9.2f} {ms / base:6.2f} {wall:12.2f} "
            f"{np.mean([r.duration for r in results]):9.4f} "
            f"{sum(r.feasible for r in results):>6}/8 "
            f"{1e3 * max(r.max_error for r in results):10.2f}"
        )


def memory(configs: list[tuple[int, int]]) -> None:
    print("\npeak resident memory and time per step of a 3-step solve (one start), float32")
    print(
        f"{'samples':>7} {'points':>6} {'samples x points':>16} {'peak (MB)':>10} "
        f"{'above baseline (MB)':>20} {'s per step':>10} {'ns per sample-point':>20}"
    )
    for samples, points in configs:
        doc = run_script(MEMORY, [str(SCENE), str(samples), str(points), str(ROOT / "paths")])
        print(
            f"{samples:7d} {points:6d} {samples * points:16d} {doc['peak_mb']:10.0f} "
            f"{doc['peak_mb'] - doc['base_mb']:20.0f} {doc['step_s']:10.4f} "
            f"{1e9 * doc['step_s'] / (samples * points):20.1f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="single,cold,batch,quality,memory,seeds,stride")
    args = parser.parse_args()
    sections = set(args.only.split(","))
    print(f"machine: {machine()}")
    scene = paper_scene(SCENE)
    if "single" in sections:
        single(scene)
    if "cold" in sections:
        cold()
    if "batch" in sections:
        batch(scene)
    if "quality" in sections:
        quality(scene, [25, 50, 100, 200], [32, 64, 128, 256])
    if "seeds" in sections:
        seeds(scene, [(50, 32), (50, 64), (100, 64), (50, 128), (200, 256)])
    if "stride" in sections:
        stride(scene)
    if "memory" in sections:
        memory([(256, 500), (1024, 500), (4096, 500), (1024, 2000), (4096, 2000)])


if __name__ == "__main__":
    main()
