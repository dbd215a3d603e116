"""Solver settings study on the fan-blade scene: one setting changed from the defaults per row.

Each row solves the eight starts in one batched call (200 steps x 256 samples unless the row says
otherwise, seed 0) and prints the mean optimised t_f, its reduction from the mean t_f(theta0), the
feasible count, the largest error and the wall time. Run: ``python benchmarks/solver_study.py``.
"""

from __future__ import annotations

import time

import numpy as np

from _common import SCENE, machine, paper_scene
from redundant_mbd import MBDSettings, solve_mbd_batch

ROWS = [
    ("defaults", {}),
    ("spread 0.02 rad", {"spread": 0.02}),
    ("spread 0.05 rad", {"spread": 0.05}),
    ("spread 0.15 rad", {"spread": 0.15}),
    ("spread 0.2 rad", {"spread": 0.2}),
    ("spread 0.4 rad", {"spread": 0.4}),
    ("temperature 0.05", {"temperature": 0.05}),
    ("temperature 0.3", {"temperature": 0.3}),
    ("noise = paper", {"noise": "paper"}),
    ("init = normal", {"init": "normal"}),
    ("64 samples", {"samples": 64}),
    ("1 projection iteration", {"projection_iterations": 1}),
    ("3 projection iterations", {"projection_iterations": 3}),
    ("no projection", {"projection": False}),
    ("Algorithm 1 as printed (MBDSettings.paper())", None),
]


def main() -> None:
    print(f"machine: {machine()}")
    scene = paper_scene(SCENE)
    theta0 = np.stack([scene.initial_guess(phi).theta0 for phi in scene.tool_angles])
    solve_mbd_batch(scene.problem, theta0, MBDSettings(steps=2), rng=0)  # compile / load kernels
    print(
        f"{'setting':<46} {'mean t_f (s)':>12} {'reduction':>9} {'feasible':>8} "
        f"{'max E (mm)':>10} {'wall (s)':>8}"
    )
    for label, overrides in ROWS:
        settings = MBDSettings.paper() if overrides is None else MBDSettings(**overrides)
        t0 = time.perf_counter()
        results = solve_mbd_batch(scene.problem, theta0, settings, rng=0)
        wall = time.perf_counter() - t0
        tf = np.mean([r.duration for r in results])
        init = np.mean([r.initial_duration for r in results])
        print(
            f"{label:<46} {tf:12.3f} {100 * (1 - tf / init):8.1f}% "
            f"{sum(r.feasible for r in results):>6}/8 "
            f"{1e3 * max(r.max_error for r in results):10.2f} {wall:8.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
