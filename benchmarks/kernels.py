"""Throughput of the batched evaluators: E(theta) + V(theta) and the projection.

Prints one table per chain (the fan-blade dual planar 3R, 6 joints; two spatial 7-DoF arms, 14
joints): relative-chain point evaluations per second for a Pinocchio per-point loop, the NumPy
float64 reference, and the numba kernels in float64 and float32, with ratios against NumPy.
Run: ``python benchmarks/kernels.py [--samples 256]``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from _common import SCENE, machine, median_time, paper_scene, seven_dof_urdf
from redundant_mbd import (
    Arm,
    BernsteinBasis,
    CartesianPath,
    DualArm,
    MinTimeProblem,
    MonomialBasis,
)


def fanblade_case(samples: int) -> tuple[str, MinTimeProblem, np.ndarray]:
    scene = paper_scene(SCENE)
    guess = scene.initial_guess(scene.tool_angles[0])
    change = BernsteinBasis(9).change_to(scene.problem.basis)
    rng = np.random.default_rng(0)
    theta = guess.theta0 + rng.normal(scale=0.1, size=(samples, 6, 10)) @ change.T
    return "fan-blade, 2 x planar 3R (6 joints)", scene.problem, theta


def spatial_case(samples: int, folder: Path) -> tuple[str, MinTimeProblem, np.ndarray]:
    urdf = folder / "arm7.urdf"
    urdf.write_text(seven_dof_urdf("arm7"))
    acc = [10.0] * 7
    tool = Arm.from_urdf(urdf, "tcp", acc, base_xyz=(0, 0, 0), name="tool")
    work = Arm.from_urdf(
        urdf, "tcp", acc, base_xyz=(0.9, 0.1, 0.0), base_rpy=(0, 0, 3.0), name="workpiece"
    )
    dual = DualArm(tool, work)
    rng = np.random.default_rng(1)
    change = BernsteinBasis(9).change_to(MonomialBasis(9))
    # A reachable path: the relative positions of a smooth random trajectory.
    theta_true = (rng.uniform(-1, 1, (14, 1)) + rng.normal(scale=0.2, size=(14, 10))) @ change.T
    q = theta_true @ MonomialBasis(9).evaluate(np.linspace(0, 1, 500)).T
    path = CartesianPath(dual.chain.relative_position(q.T))
    problem = MinTimeProblem(dual, path, 0.005)
    theta = theta_true + rng.normal(scale=0.05, size=(samples, 14, 10)) @ change.T
    return "two spatial 7-DoF arms (14 joints)", problem, theta


def pinocchio_loop_rate(problem: MinTimeProblem, theta: np.ndarray) -> float:
    """Points/s of a Python loop over points calling Pinocchio's FK on both arms."""
    dual = problem.dual_arm
    q = problem.joint_positions(theta[0])  # (n, N)
    tool, work = dual.tool, dual.workpiece
    dt, dw = tool.model.createData(), work.model.createData()
    nb = work.n_joints

    def run() -> float:
        worst = 0.0
        for i in range(q.shape[1]):
            pin.framesForwardKinematics(work.model, dw, q[:nb, i])
            pin.framesForwardKinematics(tool.model, dt, q[nb:, i])
            ob = work.base * dw.oMf[work.tcp_frame_id]
            oa = tool.base * dt.oMf[tool.tcp_frame_id]
            e = problem.desired[i] - ob.actInv(oa.translation)[: problem.task_dim]
            worst = max(worst, float(e @ e))
        return worst

    return q.shape[1] / median_time(run, repeat=5)


#: Repeats of a kernel call (a few milliseconds each): enough that a burst of load on the shared
#: machine moves the median little.
NUMBA_REPEAT = 31


def table(label: str, problem: MinTimeProblem, theta: np.ndarray) -> None:
    points = theta.shape[0] * problem.n_points
    numpy_p = MinTimeProblem(problem.dual_arm, problem.path, problem.tolerance, backend="numpy")
    rows = [("Pinocchio per-point loop (FK only)", pinocchio_loop_rate(problem, theta))]
    rows.append(
        ("NumPy float64 reference", points / median_time(lambda: numpy_p.evaluate(theta), repeat=5))
    )
    for prec in ("float64", "float32"):
        rate = points / median_time(lambda p=prec: problem.evaluate(theta, p), repeat=NUMBA_REPEAT)
        rows.append((f"numba {prec}", rate))
    proj = [
        (
            "NumPy float64 reference",
            points / median_time(lambda: numpy_p.project_evaluate(theta, 2), repeat=3),
        )
    ]
    for prec in ("float64", "float32"):
        proj.append(
            (
                f"numba {prec}",
                points
                / median_time(
                    lambda p=prec: problem.project_evaluate(theta, 2, precision=p),
                    repeat=NUMBA_REPEAT,
                ),
            )
        )
    ref = rows[1][1]
    print(f"\n{label}: {theta.shape[0]} samples x {problem.n_points} points")
    print(f"{'E + V':<38} {'M points/s':>11} {'vs NumPy':>9}")
    for name, rate in rows:
        print(f"{name:<38} {rate / 1e6:11.2f} {rate / ref:8.1f}x")
    print(f"{'projection (2 GN steps) + E + V':<38} {'M points/s':>11} {'vs NumPy':>9}")
    for name, rate in proj:
        print(f"{name:<38} {rate / 1e6:11.2f} {rate / proj[0][1]:8.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=256)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory() as tmp:
        for case in (fanblade_case(args.samples), spatial_case(args.samples, Path(tmp))):
            table(*case)


if __name__ == "__main__":
    main()
