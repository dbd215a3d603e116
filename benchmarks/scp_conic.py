"""The conic solvers on the subproblems SCP really solves: SCP's dense interior-point method
(``solver = "dense"``) against clarabel, the same matrices, one after the other.

One ``scp`` start per scene (start 0, the defaults) is run with its subproblems recorded: every
subproblem built is kept as the dense method gets it and as clarabel gets it (with a copy of
``t`` per joint where the subproblem has many rate rows, ``SPLIT_T_ROWS``: clarabel's faster
form). Every ``--every``-th recorded subproblem is then solved by both, best of two runs each;
printed per band of error cones: solves, mean time of each, the ratio; and over all of them the
largest difference of the objectives relative to clarabel's, and how many each found infeasible.

Run: ``python benchmarks/scp_conic.py [--scenes fanblade,two_ur5_helix,panda_ur5_helix]
[--every 2]`` (the spatial scenes need the ``robots`` extra). Output:
``benchmarks/results/scp_conic.txt``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, machine, paper_scene
from redundant_mbd.solvers.scp import SCPSettings, conic, solve_scp
from redundant_mbd.solvers.scp import subproblem as scp_subproblem
from redundant_mbd.solvers.scp.dense import solve_dense

BANDS = ((0, 10), (10, 20), (20, 30), (30, 50), (50, 10**9))


def record(scene_name: str) -> list[tuple[conic.Matrices, conic.Matrices]]:
    """``(dense form, clarabel form)`` of every subproblem one default start builds (the dense
    method's form with one ``t``, clarabel's with its copies where it has many rate rows)."""
    scene = paper_scene(ROOT / "robots" / f"{scene_name}.toml")
    recorded: list[tuple[conic.Matrices, conic.Matrices]] = []
    build = scp_subproblem.Subproblem._build

    def recording(self: scp_subproblem.Subproblem) -> conic.Matrices:
        settings, split = self.model.settings, scp_subproblem.SPLIT_T_ROWS
        try:
            self.model.settings = replace(settings, solver="clarabel")
            for_clarabel = build(self)
            scp_subproblem.SPLIT_T_ROWS = 10**9  # the dense method's form: one t
            for_dense = build(self)
        finally:
            self.model.settings, scp_subproblem.SPLIT_T_ROWS = settings, split
        recorded.append((for_dense, for_clarabel))
        return build(self)  # what SCP solves

    scp_subproblem.Subproblem._build = recording  # type: ignore[method-assign]
    try:
        solve_scp(scene.problem, scene.initial_guess(scene.starts[0]).theta0, SCPSettings())
    finally:
        scp_subproblem.Subproblem._build = build  # type: ignore[method-assign]
    return recorded


def _best_of_two(fn):  # type: ignore[no-untyped-def]
    times, out = [], None
    for _ in range(2):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def compare(scene_name: str, every: int, out: list[str]) -> None:
    recorded = record(scene_name)[::every]
    solve_dense(*_dense_args(recorded[0][0]))  # the kernel loaded before timing
    bands = {band: [0, 0.0, 0.0] for band in BANDS}
    worst, infeasible = 0.0, [0, 0]
    for mats, for_clarabel in recorded:
        t_c, (x_c, _) = _best_of_two(lambda m=for_clarabel: conic.clarabel_solve(m, {}))
        t_d, (x_d, status, _) = _best_of_two(lambda m=mats: solve_dense(*_dense_args(m)))
        count = mats.cones[1]
        band = next(b for b in BANDS if b[0] <= count < b[1])
        bands[band][0] += 1
        bands[band][1] += t_c
        bands[band][2] += t_d
        infeasible[0] += x_c is None
        infeasible[1] += status == 3
        if x_c is not None and x_d is not None:
            f_c = _objective(for_clarabel, x_c)
            f_d = _objective(mats, x_d)
            worst = max(worst, abs(f_d - f_c) / max(1e-12, abs(f_c)))
    total_c = sum(v[1] for v in bands.values())
    total_d = sum(v[2] for v in bands.values())
    out.append(
        f"\n{scene_name}: {len(recorded)} subproblems of start 0 (one in {every}); "
        f"clarabel {total_c:.2f} s, dense {total_d:.2f} s, ratio {total_c / total_d:.2f}; "
        f"largest objective difference {worst:.1e} (relative); infeasible: clarabel "
        f"{infeasible[0]}, dense {infeasible[1]}"
    )
    out.append("| error cones | solves | clarabel (ms) | dense (ms) | ratio |")
    out.append("| --- | --- | --- | --- | --- |")
    for (low, high), (n, t_c, t_d) in bands.items():
        if n:
            name = f"{low}-{high - 1}" if high < 10**9 else f">= {low}"
            out.append(
                f"| {name} | {n} | {1e3 * t_c / n:.2f} | {1e3 * t_d / n:.2f} | {t_c / t_d:.2f} |"
            )


def _dense_args(mats: conic.Matrices) -> tuple:  # type: ignore[type-arg]
    return (mats.a, mats.b, mats.cost, mats.hessian, mats.n_linear, mats.cones)


def _objective(mats: conic.Matrices, x: np.ndarray) -> float:
    return float(mats.cost @ x + 0.5 * (mats.hessian * x) @ x)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", default="fanblade,two_ur5_helix,panda_ur5_helix")
    parser.add_argument("--every", type=int, default=2)
    args = parser.parse_args()
    out = [f"machine: {machine()}"]
    for name in args.scenes.split(","):
        compare(name, args.every, out)
        print(f"{name} done", flush=True)
    path = ROOT / "benchmarks" / "results" / "scp_conic.txt"
    path.write_text("\n".join(out) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
