"""How a default ``scp`` start's time grows with the path points and the joints.

Scenes: the fan-blade (planar pair, 6 joints), the two UR5s (12 joints) with and without their
``[collision]`` table, the Panda and UR5 (13 joints). Each scene's path is resampled to 100,
300 and 1 000 points (a cubic spline of the path file through its points, by the path
parameter; normals resampled the same way and normalised) and written, with a scene variant
that uses it, under a temporary folder. One start per scene (start 0), the default settings.

Printed per row: time of the start, SCP iterations, conic solves, their mean time and the share
of the start they take, the time spent evaluating trial trajectories (true errors, Jacobians,
clearances), t_f and feasibility (float64 re-verification, dense check, clearance).

Then a ``growth:`` paragraph computed from the rows: per scene, the time per SCP iteration at the
fewest and the most points and its growth, the start's growth, and what dominates at the most
points (the conic solves' and the trial evaluations' shares of the start).

Run: ``python benchmarks/scp_scaling.py [--points 100,300,1000] [--scenes ...]`` (the spatial
scenes need the ``robots`` extra); ``--growth-only`` recomputes the growth paragraph of the
recorded file (no run). Output: ``benchmarks/results/scp_scaling.txt``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, machine, paper_scene, write_scene_variant
from redundant_mbd.solvers.scp import conic, solve_scp
from redundant_mbd.solvers.scp import model as scp_model

SCENES = {
    "fanblade": ("fanblade", True),
    "two_ur5_helix": ("two_ur5_helix", True),
    "two_ur5_helix (no collision)": ("two_ur5_helix", False),
    "panda_ur5_helix": ("panda_ur5_helix", True),
}


def resampled_path(source: Path, points: int, out: Path) -> Path:
    """The path file ``source`` resampled to ``points`` points by a cubic spline in ``s``."""
    with source.open(newline="") as fh:
        rows = [r for r in csv.reader(fh) if r]
    header, values = rows[0], np.array([[float(v) for v in r] for r in rows[1:]])
    s = np.linspace(0.0, 1.0, len(values))
    new = CubicSpline(s, values, axis=0)(np.linspace(0.0, 1.0, points))
    if values.shape[1] == 6:
        new[:, 3:] /= np.linalg.norm(new[:, 3:], axis=1, keepdims=True)
    with out.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(new.tolist())
    return out


class _Timers:
    """Wall time inside the conic solver and inside the true model's trial evaluations."""

    def __init__(self) -> None:
        self.conic = self.point = 0.0
        self.solves = 0

    def __enter__(self) -> _Timers:
        self._backends = dict(conic.BACKENDS)
        self._point = scp_model.Model.point

        def timed(solve):  # type: ignore[no-untyped-def]
            def backend(mats, options):  # type: ignore[no-untyped-def]
                began = time.perf_counter()
                try:
                    return solve(mats, options)
                finally:
                    self.conic += time.perf_counter() - began
                    self.solves += 1

            return backend

        def point(model, *args, **keywords):
            began = time.perf_counter()
            try:
                return self._point(model, *args, **keywords)
            finally:
                self.point += time.perf_counter() - began

        for name, solve in self._backends.items():  # whichever the settings name
            conic.BACKENDS[name] = timed(solve)
        scp_model.Model.point = point
        return self

    def __exit__(self, *exc: object) -> None:
        conic.BACKENDS.update(self._backends)
        scp_model.Model.point = self._point


#: First word of the growth paragraph (docs/benchmarks.md renders it).
GROWTH = "growth:"


def growth(lines: list[str]) -> list[str]:
    """Per scene, from the table's rows: time per SCP iteration at its fewest and most points and
    their ratio (against the ratio of the points), the ratio of the start's times and of its
    iterations, and the shares of the conic solves and the trial evaluations at the most
    points (what dominates there)."""
    rows: dict[str, list[list[str]]] = {}
    for line in lines:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 11 and cells[2].isdigit():
            rows.setdefault(cells[0], []).append(cells)
    out = [
        "",
        f"{GROWTH} {'scene':<29} {'points':>10} {'ms/iteration':>15} {'ratio':>6} "
        f"{'start ratio':>11} {'iterations':>10} {'at most points: conic':>21} {'trials':>6}",
    ]
    for scene, found in rows.items():
        few, most = min(found, key=lambda r: int(r[2])), max(found, key=lambda r: int(r[2]))
        per = [1e3 * float(r[3]) / int(r[4]) for r in (few, most)]
        out.append(
            f"{GROWTH} {scene:<29} {few[2] + '-' + most[2]:>10} "
            f"{f'{per[0]:.1f}-{per[1]:.1f}':>15} {per[1] / per[0]:6.2f} "
            f"{float(most[3]) / float(few[3]):11.2f} {few[4] + '-' + most[4]:>10} "
            f"{most[7]:>21} {100 * float(most[8]) / float(most[3]):5.0f} %"
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", default="100,300,1000")
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument(
        "--growth-only",
        action="store_true",
        help="rewrite the growth paragraph of the recorded scp_scaling.txt from its rows (no run)",
    )
    args = parser.parse_args()
    target = ROOT / "benchmarks" / "results" / "scp_scaling.txt"
    if args.growth_only:
        kept = [ln for ln in target.read_text().splitlines() if not ln.startswith(GROWTH)]
        while kept and not kept[-1].strip():
            kept.pop()
        target.write_text("\n".join(kept + growth(kept)) + "\n")
        print(f"wrote {target}")
        return
    sizes = [int(v) for v in args.points.split(",")]
    out = [f"machine: {machine()}", ""]
    header = (
        "| scene | joints | points | time (s) | iterations | conic solves | ms per solve | "
        "conic share | trial evaluations (s) | t_f (s) | feasible |"
    )
    out += [header, "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    print(out[0], flush=True)
    with tempfile.TemporaryDirectory() as folder:
        for label in args.scenes.split(","):
            name, with_collision = SCENES[label]
            source = ROOT / "robots" / f"{name}.toml"
            base = paper_scene(source)
            for n in sizes:
                path = resampled_path(base.path_file, n, Path(folder) / f"{name}_{n}.csv")

                def change(table: dict, path: Path = path, keep: bool = with_collision) -> None:
                    table["path"]["file"] = str(path)
                    if not keep:
                        table.pop("collision", None)

                variant = write_scene_variant(source, Path(folder) / f"{name}_{n}.toml", change)
                # The variant's path is absolute here (a temporary file).
                scene = paper_scene(variant)
                if not with_collision:
                    scene = replace(scene, collision=None)
                problem = scene.problem
                theta0 = scene.initial_guess(scene.starts[0]).theta0
                solve_scp(problem, theta0, replace(scene.scp, iterations=2))  # kernels warm
                with _Timers() as timers:
                    began = time.perf_counter()
                    result = solve_scp(problem, theta0, scene.scp)
                    wall = time.perf_counter() - began
                ok = result.feasible and result.verification.dense_max_error <= problem.tolerance
                out.append(
                    f"| {label} | {problem.n_joints} | {n} | {wall:.2f} | "
                    f"{len(result.history['duration'])} | {timers.solves} | "
                    f"{1e3 * timers.conic / max(timers.solves, 1):.1f} | "
                    f"{100 * timers.conic / wall:.0f} % | {timers.point:.2f} | "
                    f"{result.duration:.4f} | {'yes' if ok else 'NO'} |"
                )
                print(out[-1], flush=True)
    target.write_text("\n".join(out + growth(out)) + "\n")


if __name__ == "__main__":
    main()
