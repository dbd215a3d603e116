"""Compare the methods on the eight fan-blade starts and write a report.

Methods: ``mbd`` (defaults), ``mbd-fast`` (the --fast budget), ``mbd-paper`` (Algorithm 1 as printed),
``bilevel`` (the predecessor's primal-dual method, ``redundant_mbd.baselines``) and ``mbd-polish``
(MBD, then bi-level steps from its answer until they stop improving). Every method
starts from the same theta0 per start and every result is re-verified in float64 by the same code.
Writes ``benchmarks/results/fanblade.md`` and ``fanblade.json`` (and ``fanblade.png`` with
matplotlib). Run: ``python benchmarks/fanblade.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from _common import ROOT, SCENE, machine
from redundant_mbd import MBDSettings, Scene, solve_mbd_batch
from redundant_mbd.baselines import POLISH, BilevelSettings, solve_bilevel, solve_mbd_polish

OUT = ROOT / "benchmarks" / "results"


def run(quick: bool) -> dict:
    scene = Scene.load(SCENE)
    problem = scene.problem
    angles = scene.tool_angles[:3] if quick else scene.tool_angles
    theta0 = np.stack([scene.initial_guess(phi).theta0 for phi in angles])
    scale = 10 if quick else 1
    methods = {
        "mbd": lambda: solve_mbd_batch(problem, theta0, MBDSettings(steps=200 // scale), rng=0),
        "mbd-fast": lambda: solve_mbd_batch(
            problem, theta0, MBDSettings(steps=50, samples=32), rng=0
        ),
        "mbd-paper": lambda: solve_mbd_batch(
            problem, theta0, MBDSettings.paper(steps=200 // scale), rng=0
        ),
        "bilevel": lambda: [
            solve_bilevel(problem, t0, BilevelSettings(iterations=5000 // scale)) for t0 in theta0
        ],
        "mbd-polish": lambda: solve_mbd_polish(
            problem,
            theta0,
            MBDSettings(steps=200 // scale),
            rng=0,
            polish=replace(POLISH, iterations=5000 // scale),
        ),
    }
    solve_mbd_batch(problem, theta0[:1], MBDSettings(steps=2, samples=8), rng=0)  # compile
    report: dict = {
        "machine": machine(),
        "quick": quick,
        "tool_angles": list(angles),
        "methods": {},
    }
    for name, solve in methods.items():
        t0 = time.perf_counter()
        results = solve()
        wall = time.perf_counter() - t0
        report["methods"][name] = {
            "wall_s": wall,
            "runs": [
                {
                    "tool_angle": float(phi),
                    "t_f": r.duration,
                    "max_error": r.max_error,
                    "feasible": r.feasible,
                    "runtime_s": r.runtime_s,
                    "initial_t_f": r.initial_duration,
                }
                for phi, r in zip(angles, results, strict=True)
            ],
        }
    return report


def markdown(report: dict) -> str:
    lines = [
        "# Fan-blade comparison",
        "",
        f"Machine: {report['machine']}.",
        "",
        "Every method from the same theta0 per start; t_f and error re-verified in float64. "
        "`runtime` is per start (batched MBD: its share of one batched call).",
        "",
    ]
    summary = [
        "| method | mean t_f (s) | mean / max error (mm) | feasible | mean runtime (s) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, data in report["methods"].items():
        runs = data["runs"]
        lines += [
            f"## {name}",
            "",
            "| φ (rad) | optimized t_f (s) | max Cart. err. (mm) | runtime (s) |",
            "| --- | --- | --- | --- |",
        ]
        for r in runs:
            flag = "" if r["feasible"] else " (over)"
            lines.append(
                f"| {r['tool_angle']:.2f} | {r['t_f']:.3f} | "
                f"{1e3 * r['max_error']:.2f}{flag} | {r['runtime_s']:.2f} |"
            )
        tf = np.array([r["t_f"] for r in runs])
        err = 1e3 * np.array([r["max_error"] for r in runs])
        rt = np.array([r["runtime_s"] for r in runs])
        lines += [
            f"| Avg | {tf.mean():.3f} | {err.mean():.2f} | {rt.mean():.2f} |",
            f"| Std | {tf.std():.3f} | {err.std():.2f} | {rt.std():.2f} |",
            "",
        ]
        summary.append(
            f"| {name} | {tf.mean():.3f} | {err.mean():.2f} / {err.max():.2f} | "
            f"{sum(r['feasible'] for r in runs)}/{len(runs)} | {rt.mean():.2f} |"
        )
    init = np.mean([r["initial_t_f"] for r in next(iter(report["methods"].values()))["runs"]])
    return (
        "\n".join(["# Summary", "", f"Mean t_f(θ0) = {init:.3f} s.", "", *summary, "", *lines[1:]])
        + "\n"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 starts, a tenth of the budgets")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    report = run(args.quick)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "fanblade_quick" if args.quick else "fanblade"
    (args.out / f"{stem}.json").write_text(json.dumps(report, indent=1) + "\n")
    text = markdown(report)
    (args.out / f"{stem}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
