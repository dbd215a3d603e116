"""How much SCP's answer depends on the last bits of its input: a scene's starts (the fan-blade's
eight by default), each solved as it is and with theta0 perturbed by 1e-9 rad (normal, two
seeds), with earlier defaults and with the current ones.

A perturbation of 1e-9 rad is what another CPU, BLAS build or thread count does to the arithmetic
of the initial guess; an answer that moves by percent under it was decided by rounding, not by
the method. Reported per settings: mean, median and best t_f over the solves, the largest
spread of one start's three answers, feasibility (float64 re-verification and the dense check),
mean wall time and time to within 1 % of the final t_f per solve.

Settings: ``stride8`` (stride 8, no proximal term, plain constraint generation: the defaults of
2026-12-16), ``plain`` (the proximal term and the stride by path length, plain constraint
generation: the defaults of 2026-12-17 morning), ``current``.

Run: ``python benchmarks/scp_perturbed.py`` (fan-blade, every settings) or
``python benchmarks/scp_perturbed.py --scene panda_ur5_helix --settings plain,current``.
Output: ``benchmarks/results/scp_perturbed.txt`` (fan-blade) or
``benchmarks/results/scp_perturbed_<scene>.txt``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scp import _scp  # benchmarks/scp.py: one solve, its wall time and time to 1 %

from _common import ROOT, machine, paper_scene
from redundant_mbd.solvers import SCPSettings

PLAIN = {"neighbours": 0, "generation_band": 0.0}  # constraint generation of violated rows only
SETTINGS = {
    "stride8": (
        "stride 8, no proximal term, plain generation",
        SCPSettings(stride=8, proximal_weight=0.0, **PLAIN),
    ),
    "plain": ("proximal term, stride by length, plain generation", SCPSettings(**PLAIN)),
    "current": ("current defaults", SCPSettings()),
}
SEEDS = (0, 1, 2)  # 0: theta0 as it is
PERTURBATION = 1e-9  # rad


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="fanblade")
    parser.add_argument("--settings", default=",".join(SETTINGS), help="of " + ", ".join(SETTINGS))
    args = parser.parse_args()
    chosen = args.settings.split(",")
    if unknown := set(chosen) - set(SETTINGS):
        parser.error(f"unknown settings {sorted(unknown)}; valid: {list(SETTINGS)}")
    scene = paper_scene(ROOT / "robots" / f"{args.scene}.toml")
    problem = scene.problem
    theta0 = [scene.initial_guess(s).theta0 for s in scene.starts]
    out = [
        f"machine: {machine()}",
        f"scene: {args.scene}, perturbation: {PERTURBATION} rad, seeds {SEEDS}",
        "",
    ]
    header = "| settings | mean t_f | median | best | worst spread of a start | feasible | s/solve | to 1 % |"
    out += [header, "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    detail = []
    for name, settings in (SETTINGS[key] for key in chosen):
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
    suffix = "" if args.scene == "fanblade" else f"_{args.scene}"
    (ROOT / "benchmarks" / "results" / f"scp_perturbed{suffix}.txt").write_text(text)


if __name__ == "__main__":
    main()
