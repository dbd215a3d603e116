"""A small layout study through the Python API: where should the workpiece arm stand?

Loads ``sweeps/fanblade_layout.toml``, keeps the jobs of one tool angle (6 layouts), runs them on
the local engine and prints the layouts by their best feasible cycle (the scene's objective: run-up + t_f + run-out). ``--out DIR`` keeps the study
(rerun to resume); the default is a temporary folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

from redundant_mbd.sweep import LocalEngine, load_sweep, run_sweep, score, table_rows

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="folder of the study")
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    sweep = load_sweep(ROOT / "sweeps" / "fanblade_layout.toml")
    jobs = tuple(j for j in sweep.jobs if j.overrides["initial_guess.tool_angles"] == [1.04])
    sweep = dataclasses.replace(sweep, jobs=jobs)
    out = args.out or Path(tempfile.mkdtemp(prefix="fanblade_sweep_"))
    report = run_sweep(sweep, out, LocalEngine(workers=args.workers))
    print(
        f"{report.ran} jobs ran, {report.skipped} done before, {report.failed} failed, "
        f"{report.wall_s:.1f} s; outputs in {out}"
    )
    rows = sorted((r for r in table_rows(sweep, out) if r.get("feasible")), key=score)
    print(
        f"{'cycle (s)':>9} {'t_f (s)':>8} {'error (mm)':>10}  base_xyz          holding pose "
        "(workpiece TCP)"
    )
    for r in rows:
        print(
            f"{score(r):9.4f} {r['t_f']:8.4f} {r['max_error_mm']:10.2f}  "
            f"{r['workpiece_arm.base_xyz']:<17} "
            f"{r['initial_guess.workpiece_tcp_xyz']}"
        )


if __name__ == "__main__":
    main()
