"""The shipped part's raster and its strokes planned: how long ``redundant-mbd raster`` takes on
``robots/parts/panel.stl`` (a fresh process, and the work alone in a warm one), and every stroke
of ``paths/panel/`` solved with the default method (``scp``, the scene's settings) from each
start of ``robots/two_ur5_panel.toml``, re-verified with the scene's collision model.

    python benchmarks/raster.py            # writes benchmarks/results/raster.txt
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import ROOT, machine, paper_scene
from redundant_mbd.raster import RasterSettings, raster
from redundant_mbd.solvers.scp import solve_scp

sys.path.insert(0, str(ROOT / "robots" / "parts"))
from make_panel import RASTER

PART = ROOT / "robots" / "parts" / "panel.stl"
STROKES = ROOT / "paths" / "panel"
SCENE = ROOT / "robots" / "two_ur5_panel.toml"
OUT = ROOT / "benchmarks" / "results" / "raster.txt"


def _cli_args() -> list[str]:
    args = []
    for key, value in RASTER.items():
        flag = "--" + key.replace("_", "-")
        args += [flag, *(map(str, value) if isinstance(value, tuple) else [str(value)])]
    return args


def time_raster(repeat: int) -> list[str]:
    fresh: dict[str, list[float]] = {"": [], "--no-preview": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            for extra, times in fresh.items():
                command = [sys.executable, "-m", "redundant_mbd.cli", "raster", str(PART)]
                command += ["--out", tmp, *_cli_args(), *([extra] if extra else [])]
                t0 = time.perf_counter()
                subprocess.run(command, check=True, capture_output=True)
                times.append(time.perf_counter() - t0)
    settings = RasterSettings(**RASTER)
    raster(PART, settings)  # imports
    warm = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        made = raster(PART, settings)
        warm.append(time.perf_counter() - t0)
    return [
        f"raster of {PART.relative_to(ROOT)} ({made.mesh.faces.shape[0]} triangles): "
        f"{len(made.strokes)} strokes, {made.length:.3f} m",
        f"  raster() in a warm process: median {statistics.median(warm):.3f} s of {repeat}",
        f"  redundant-mbd raster, a fresh process (imports included), --no-preview: median "
        f"{statistics.median(fresh['--no-preview']):.2f} s of {repeat}",
        f"  redundant-mbd raster, a fresh process, with the preview PNG: median "
        f"{statistics.median(fresh['']):.2f} s of {repeat}",
    ]


def solve_strokes() -> list[str]:
    scene = paper_scene(SCENE)
    doc = json.loads((STROKES / "raster.json").read_text())
    lines = [
        "",
        f"strokes of {STROKES.relative_to(ROOT)} on {SCENE.relative_to(ROOT)}: scp, each start "
        f"of the scene ({len(scene.starts)}), tolerance {1e3 * scene.tolerance:g} mm, "
        f"clearance {1e3 * scene.collision.clearance:g} mm",
        f"{'stroke':<15} {'points':>6} {'length (m)':>10} {'t_f (s)':>15} {'feasible':>8} "
        f"{'clearance (mm)':>14} {'wall/start (s)':>14}",
    ]
    feasible = total = 0
    best_tf = []
    for entry in doc["strokes"]:
        stroke = dataclasses.replace(scene, path_file=STROKES / entry["file"])
        problem = stroke.problem
        answers, walls = [], []
        for start in stroke.starts:
            theta0 = stroke.initial_guess(start).theta0
            t0 = time.perf_counter()
            answers.append(solve_scp(problem, theta0, stroke.scp))
            walls.append(time.perf_counter() - t0)
        ok = [r for r in answers if r.feasible]
        feasible += len(ok)
        total += len(answers)
        if ok:
            best_tf.append(min(r.duration for r in ok))
        clear = [r.verification.min_clearance for r in answers]
        lines.append(
            f"{entry['file']:<15} {entry['points']:>6} {entry['length']:>10.4f} "
            f"{' '.join(f'{r.duration:.4f}' for r in answers):>15} "
            f"{len(ok):>4}/{len(answers):<3} "
            f"{' '.join(f'{1e3 * c:.1f}' for c in clear):>14} {np.mean(walls):>14.2f}"
        )
        print(lines[-1], flush=True)
    lines.append(
        f"feasible and clear on {feasible} of {total} stroke starts; the best start per stroke: "
        f"sum of t_f {sum(best_tf):.4f} s over {len(best_tf)} strokes"
    )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    lines = [f"machine: {machine()}", "", *time_raster(args.repeat)]
    print("\n".join(lines), flush=True)
    lines += solve_strokes()
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
