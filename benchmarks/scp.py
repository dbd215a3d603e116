"""The SCP solver and the pipelines built on it, on the fan-blade scene's eight starts and on the
shipped spatial examples: mean t_f, feasibility, wall time, and the time to within 1 % of the
final t_f (mean and worst over the starts); the spread of each start's ``scp`` answer under 1e-9
rad perturbations of theta0; the best t_f known per start (any method, any run recorded in
``benchmarks/results/best_known.json``).

Rows (every answer re-verified in float64):
- ``mbd``: the MBD solver (defaults, all starts in one batched call).
- ``scp``: SCP from theta0, start by start.
- ``mbd-scp``: MBD (batched), then SCP from each MBD answer, start by start; the better of the two.

Run: ``python benchmarks/scp.py [--scenes fanblade,two_ur5_helix,panda_ur5_helix]`` (the spatial
scenes need the ``robots`` extra). Output: ``benchmarks/results/scp.txt``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, machine, paper_scene
from redundant_mbd import solve_mbd_batch
from redundant_mbd.solvers import SCPSettings, solve_scp

#: The perturbation of theta0 (rad) of the reproducibility check: what another CPU, BLAS build
#: or thread count does to the initial guess's arithmetic.
PERTURBATION = 1e-9


def _time_to_within(history_times: list[tuple[float, float]], final: float, start: float) -> float:
    """Seconds from ``start`` until the iterate's t_f was within 1 % of ``final``."""
    for stamp, duration in history_times:
        if duration <= 1.01 * final:
            return stamp - start
    return float("nan")


def _scp(problem, theta0, settings):
    stamps: list[tuple[float, float]] = []
    start = time.perf_counter()
    result = solve_scp(
        problem,
        theta0,
        settings,
        callback=lambda k, e: stamps.append((time.perf_counter(), e["duration"])),
    )
    wall = time.perf_counter() - start
    return result, wall, _time_to_within(stamps, result.duration, start)


def run_scene(name: str, out: list[str]) -> None:
    scene = paper_scene(ROOT / "robots" / f"{name}.toml")
    problem = scene.problem
    theta0 = np.stack([scene.initial_guess(s).theta0 for s in scene.starts])
    init = [problem.verify(t) for t in theta0]
    settings = scene.solver
    start = time.perf_counter()
    mbd = solve_mbd_batch(problem, theta0, settings, rng=scene.seed)
    mbd_wall = time.perf_counter() - start
    rows = {"mbd": [], "scp": [], "mbd-scp": []}
    for k, t0 in enumerate(theta0):
        rows["mbd"].append((mbd[k], mbd_wall / len(theta0), float("nan")))
        rows["scp"].append(_scp(problem, t0, SCPSettings()))
        polished, wall, to1 = _scp(problem, mbd[k].theta, SCPSettings())
        best = polished if polished.feasible and polished.duration < mbd[k].duration else mbd[k]
        rows["mbd-scp"].append((best, wall + mbd_wall / len(theta0), to1))
    out.append(
        f"\n{name}: {len(theta0)} starts, mean t_f(theta0) {np.mean([v.duration for v in init]):.4f} s, "
        f"theta0 feasible {sum(v.feasible for v in init)}/{len(init)}"
    )
    out.append(
        f"{'method':<10} {'mean t_f (s)':>12} {'feasible':>9} {'dense ok':>8} {'wall/start (s)':>14} "
        f"{'to 1% (s)':>9} {'worst':>5}  per start t_f"
    )
    for method, entries in rows.items():
        results = [e[0] for e in entries]
        to1 = [e[2] for e in entries if np.isfinite(e[2])]  # mbd has no iterates to time
        dense = sum(r.verification.dense_max_error <= problem.tolerance for r in results)
        out.append(
            f"{method:<10} {np.mean([r.duration for r in results]):12.4f} "
            f"{sum(r.feasible for r in results):>5}/{len(results):<3} {dense:>5}/{len(results):<2} "
            f"{np.mean([e[1] for e in entries]):14.2f} {np.mean(to1) if to1 else float('nan'):9.2f} "
            f"{max(to1) if to1 else float('nan'):5.2f}  "
            + " ".join(f"{r.duration:.4f}" for r in results)
        )
    # Reproducibility: each start's scp answer with theta0 moved by 1e-9 rad (two seeds).
    spreads = []
    for k, t0 in enumerate(theta0):
        answers = [rows["scp"][k][0].duration]
        for seed in (1, 2):
            moved = t0 + PERTURBATION * np.random.default_rng(seed).standard_normal(t0.shape)
            answers.append(_scp(problem, moved, SCPSettings())[0].duration)
        spreads.append((max(answers) - min(answers)) / min(answers))
    out.append(
        f"scp under {PERTURBATION:g} rad perturbations (two seeds): largest spread of a start "
        f"{100 * max(spreads):.1f} %, per start " + " ".join(f"{100 * v:.1f}" for v in spreads)
    )
    best = _best_known(
        name,
        [
            min(e[0].duration for e in (rows[m][k] for m in rows) if e[0].feasible)
            for k in range(len(theta0))
        ],
    )
    out.append(
        "best t_f known per start (any method, any recorded run): "
        + " ".join(f"{v:.4f}" for v in best)
        + f", mean {np.mean(best):.4f}"
    )
    print("\n".join(out[-7:]), flush=True)


def _best_known(scene: str, found: list[float]) -> list[float]:
    """The best feasible t_f per start of ``scene`` that any recorded run has produced
    (``benchmarks/results/best_known.json``), updated with this run's ``found``."""
    import json

    file = ROOT / "benchmarks" / "results" / "best_known.json"
    table = json.loads(file.read_text()) if file.exists() else {}
    known = table.get(scene, [float("inf")] * len(found))
    best = [min(a, b) for a, b in zip(known, found, strict=True)]
    table[scene] = best
    file.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="fanblade,two_ur5_helix,panda_ur5_helix")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "scp.txt")
    args = parser.parse_args()
    out = [f"machine: {machine()}", f"SCP settings: {SCPSettings().to_dict()}"]
    print("\n".join(out), flush=True)
    for name in args.scenes.split(","):
        run_scene(name, out)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
