"""Two UR5 arms: one holds a cylindrical part, the other traces a helix segment on it.

Uses the robots of ``example-robot-data`` (``pip install ".[robots]"``), the numerical IK initial
guess (the tool axis put on the surface normals) and a 3D position task with a 1 mm tolerance plus
an orientation task: the nozzle axis within 0.05 rad of the surface normal at every point. The
scene's ``[collision]`` table keeps the arms, the part (and, in ``two_ur5_helix_post.toml``, a
post) 1 cm apart; the default solver (``scp``) keeps that clearance and, with the scene's
default objective, minimises the cycle (run-up from the arms' homes + t_f + run-out).
Run: ``python examples/two_ur5_helix.py [SCENE.toml]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from redundant_mbd import Scene
from redundant_mbd.solvers import DEFAULT_METHOD, solve

SCENE = Path(__file__).resolve().parents[1] / "robots" / "two_ur5_helix.toml"


def run(scene_file: Path) -> None:
    """Solve every start of a spatial scene with the default method and print a table."""
    scene = Scene.load(scene_file)
    problem = scene.problem
    print(
        f"{problem.n_joints} joints, {problem.n_points} path points (x, y, z), tolerance "
        f"{1e3 * problem.tolerance:g} mm, tool axis {problem.tool_axis} within "
        f"{np.degrees(problem.angle_tolerance):.2f} deg of the surface normals"
    )
    guesses = [scene.initial_guess(rpy) for rpy in scene.starts]  # numerical IK + fit
    results = solve(DEFAULT_METHOD, problem, np.stack([g.theta0 for g in guesses]))
    collision = problem.collision
    if collision is not None:
        print(f"clearance {1e3 * collision.clearance:g} mm between {len(collision.pairs)} pairs")
    print(
        f"{'tool rpy':>18} {'t_f(theta0)':>11} {'t_f':>7} {'E (mm)':>7} {'angle (deg)':>11} "
        f"{'clear (mm)':>10} {'cycle (s)':>9} {'feasible':>8}"
    )
    for rpy, result in zip(scene.starts, results, strict=True):
        label = ", ".join(f"{v:.2f}" for v in rpy)
        ver = result.verification
        clear = "-" if ver.min_clearance is None else f"{1e3 * ver.min_clearance:.1f}"
        cycle = "-" if ver.cycle is None else f"{ver.cycle:.3f}"  # with objective = "cycle"
        print(
            f"{label:>18} {result.initial_duration:11.3f} {result.duration:7.3f} "
            f"{1e3 * result.max_error:7.3f} {np.degrees(ver.max_angle_error):11.2f} "
            f"{clear:>10} {cycle:>9} {result.feasible!s:>8}"
        )


if __name__ == "__main__":
    run(Path(sys.argv[1]) if len(sys.argv) > 1 else SCENE)
