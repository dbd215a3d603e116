"""Two UR5 arms: one holds a cylinder-like part, the other traces a helix segment on it.

Uses the robots of ``example-robot-data`` (``pip install ".[robots]"``), the numerical IK initial
guess (the tool axis put on the surface normals) and a 3D position task with a 1 mm tolerance plus
an orientation task: the nozzle axis within 0.05 rad of the surface normal at every point.
Run: ``python examples/two_ur5_helix.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from redundant_mbd import Scene, solve_mbd_batch

SCENE = Path(__file__).resolve().parents[1] / "robots" / "two_ur5_helix.toml"


def run(scene_file: Path) -> None:
    """Solve every start of a spatial scene in one batched call and print a table."""
    scene = Scene.load(scene_file)
    problem = scene.problem
    print(
        f"{problem.n_joints} joints, {problem.n_points} path points (x, y, z), tolerance "
        f"{1e3 * problem.tolerance:g} mm"
    )
    guesses = [scene.initial_guess(rpy) for rpy in scene.starts]  # numerical IK + fit
    results = solve_mbd_batch(
        problem, np.stack([g.theta0 for g in guesses]), scene.solver, rng=scene.seed
    )
    print(
        f"tool axis {problem.tool_axis} within {np.degrees(problem.angle_tolerance):.2f} deg "
        "of the surface normals"
    )
    print(
        f"{'tool rpy':>18} {'t_f(theta0)':>11} {'t_f':>7} {'E (mm)':>7} {'angle (deg)':>11} "
        f"{'feasible':>8}"
    )
    for rpy, result in zip(scene.starts, results, strict=True):
        label = ", ".join(f"{v:.2f}" for v in rpy)
        angle = np.degrees(result.verification.max_angle_error)
        print(
            f"{label:>18} {result.initial_duration:11.3f} {result.duration:7.3f} "
            f"{1e3 * result.max_error:7.3f} {angle:11.2f} {result.feasible!s:>8}"
        )


if __name__ == "__main__":
    run(SCENE)
