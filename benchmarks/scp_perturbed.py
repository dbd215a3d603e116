"""How much SCP's answer depends on the last bits of its input: the fan-blade scene's eight
starts, each solved as it is and with theta0 perturbed by 1e-9 rad (normal, two seeds), with
the previous defaults (no proximal term, stride 8) and with the current ones.

A perturbation of 1e-9 rad is what another CPU, BLAS build or thread count does to the arithmetic
of the initial guess; an answer that moves by percent under it was decided by rounding, not by
the method. Reported per settings: mean, median and best t_f over the 24 solves, the largest
spread of one start's three answers, feasibility (float64 re-verification and the dense check),
mean wall time and time to within 1 % of the final t_f per solve.

Run: ``python benchmarks/scp_perturbed.py``. Output: ``benchmarks/results/scp_perturbed.txt``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scp import _scp  # benchmarks/scp.py: one solve, its wall time and time to 1 %

from _common import ROOT, machine
from redundant_mbd import Scene
from redundant_mbd.solvers import SCPSettings

SETTINGS = {
    "previous (stride 8, no proximal term)": SCPSettings(stride=8, proximal_weight=0.0),
    "current defaults": SCPSettings(),
}
SEEDS = (0, 1, 2)  # 0: theta0 as it is
PERTURBATION = 1e-9  # rad


def main() -> None:
    scene = Scene.load(ROOT / "robots" / "fanblade.toml")
    problem = scene.problem
    theta0 = [scene.initial_guess(s).theta0 for s in scene.starts]
    out = [f"machine: {machine()}", f"perturbation: {PERTURBATION} rad, seeds {SEEDS}", ""]
    header = "| settings | mean t_f | median | best | worst spread of a start | feasible | s/solve | to 1 % |"
    out += [header, "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    detail = []
    for name, settings in SETTINGS.items():
        durations = np.zeros((len(theta0), len(SEEDS)))
        walls, to1, ok = [], [], 0
        for k, t0 in enumerate(theta0):
            for j, seed in enumerate(SEEDS):
                rng = np.random.default_rng(seed)
                start_theta = t0 + (PERTURBATION if seed else 0.0) * rng.standard_normal(t0.shape)
                result, wall, to_within = _scp(problem, start_theta, settings)
                walls.append(wall)
                to1.append(to_within)
                durations[k, j] = result.duration
                ok += bool(
                    result.feasible and result.verification.dense_max_error <= problem.tolerance
                )
        spread = (durations.max(axis=1) - durations.min(axis=1)) / durations.min(axis=1)
        out.append(
            f"| {name} | {durations.mean():.4f} | {np.median(durations):.4f} | "
            f"{durations.min():.4f} | {100 * spread.max():.1f} % | {ok}/{durations.size} | "
            f"{np.mean(walls):.2f} | {np.mean(to1):.2f} |"
        )
        detail.append(f"{name}: t_f per start (as is, seed 1, seed 2)")
        detail += [
            f"  start {k}: " + " ".join(f"{d:.4f}" for d in row) for k, row in enumerate(durations)
        ]
        print(out[-1], flush=True)
    out += ["", *detail]
    text = "\n".join(out) + "\n"
    print(text)
    (ROOT / "benchmarks" / "results" / "scp_perturbed.txt").write_text(text)


if __name__ == "__main__":
    main()
