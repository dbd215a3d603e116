"""The fan-blade case through the Python API: build the problem, solve every start, print a table.

Run: ``python examples/fanblade_api.py [--steps N]`` (default: the scene's 200 steps).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from redundant_mbd import Scene, solve_mbd

SCENE = Path(__file__).resolve().parents[1] / "robots" / "fanblade.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=None, help="reverse diffusion steps")
    args = parser.parse_args()

    # MBD solves the paper's problem (objective t_f); a scene's own default is the cycle.
    scene = dataclasses.replace(Scene.load(SCENE), objective="t_f")
    problem = scene.problem  # two planar 3R arms from URDF, the path, V(theta) and E(theta)
    settings = scene.solver
    if args.steps is not None:
        settings = dataclasses.replace(settings, steps=args.steps)
    print(
        f"{problem.n_joints} joints {list(problem.dual_arm.joint_names)}, "
        f"{problem.n_points} path points, tolerance {1e3 * problem.tolerance:g} mm"
    )
    print(f"{'phi':>5} {'t_f(theta0)':>11} {'t_f':>7} {'E (mm)':>7} {'feasible':>8} {'time':>6}")
    durations = []
    for phi in scene.tool_angles:
        guess = scene.initial_guess(phi)  # analytic planar IK + degree-9 fit
        result = solve_mbd(problem, guess.theta0, settings, rng=scene.seed)
        durations.append((result.initial_duration, result.duration))
        print(
            f"{phi:5.2f} {result.initial_duration:11.3f} {result.duration:7.3f} "
            f"{1e3 * result.max_error:7.2f} {result.feasible!s:>8} {result.runtime_s:6.2f}"
        )
    init, opt = np.array(durations).T
    print(
        f"mean t_f {init.mean():.3f} s -> {opt.mean():.3f} s "
        f"({100 * (1 - opt.mean() / init.mean()):.1f} % lower)"
    )


if __name__ == "__main__":
    main()
