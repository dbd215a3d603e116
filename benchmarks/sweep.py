"""Sweeps at scale: the 24-job fan-blade layout grid (``sweeps/fanblade_layout.toml``) on the
local engine and on a local Ray, the two tables compared, throughput, Ray's overhead per task,
a worker killed in the middle of a job, and a resume of the finished sweep.

Run: ``python benchmarks/sweep.py [--workers 2]`` (Ray rows need the ``cluster`` extra).
Output: ``benchmarks/results/sweep.txt``; docs/sweeps.md quotes it.
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, machine
from redundant_mbd.sweep import (
    FAULT_ENV,
    LocalEngine,
    RayEngine,
    load_sweep,
    read_record,
    run_sweep,
)

SWEEP = ROOT / "sweeps" / "fanblade_layout.toml"


def _table(out: Path) -> list[dict[str, str]]:
    """The results table without its run-dependent column (runtime)."""
    with open(out / "results.csv") as fh:
        return [{k: v for k, v in r.items() if k != "runtime_s"} for r in csv.DictReader(fh)]


def _job_times(out: Path) -> list[float]:
    return [
        r["runtime_s"]
        for f in sorted((out / "jobs").iterdir())
        if (r := read_record(f)) is not None and r["runtime_s"] is not None
    ]


def ray_overhead(workers: int, tasks: int = 400) -> tuple[float, float]:
    """(start-up s, seconds per trivial task) of a local Ray with ``workers`` CPUs."""
    import ray

    began = time.perf_counter()
    ray.init(num_cpus=workers, logging_level="ERROR", log_to_driver=False, include_dashboard=False)

    @ray.remote(num_cpus=1)
    def nothing(k: int) -> int:
        return k

    ray.get([nothing.remote(k) for k in range(workers * 4)])  # workers started
    startup = time.perf_counter() - began
    began = time.perf_counter()
    ray.get([nothing.remote(k) for k in range(tasks)])
    per_task = (time.perf_counter() - began) / tasks
    ray.shutdown()
    return startup, per_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    sweep = load_sweep(SWEEP)
    out = [
        f"machine: {machine()}",
        f"sweep: {SWEEP.relative_to(ROOT)}, {len(sweep.jobs)} jobs, "
        f"method {sweep.method}, {args.workers} workers",
    ]
    work = Path(tempfile.mkdtemp(prefix="sweep_bench_"))
    try:
        import ray  # noqa: F401

        engines = ["local", "ray"]
    except ImportError:
        engines = ["local"]
        out.append("ray: not installed (pip install '.[cluster]'), its rows are left out")
    out.append(
        f"{'engine':<8} {'jobs':>5} {'failed':>6} {'wall (s)':>9} {'jobs/min':>9} "
        f"{'job median (s)':>14} {'job sum (s)':>11} {'overhead/job (s)':>16}"
    )
    tables = {}
    for name in engines:
        folder = work / name
        engine = LocalEngine(args.workers) if name == "local" else RayEngine(workers=args.workers)
        report = run_sweep(sweep, folder, engine)
        times = _job_times(folder)
        # Wall time beyond the jobs' own work spread over the workers, per job.
        overhead = (report.wall_s - sum(times) / args.workers) / report.ran
        out.append(
            f"{name:<8} {report.ran:>5} {report.failed:>6} {report.wall_s:9.1f} "
            f"{60 * report.ran / report.wall_s:9.1f} {statistics.median(times):14.2f} "
            f"{sum(times):11.1f} {overhead:16.3f}"
        )
        print(out[-1], flush=True)
        tables[name] = _table(folder)
    if len(tables) == 2:
        same = tables["local"] == tables["ray"]
        out.append(f"tables equal (every column but runtime, as written): {same}")
    # Resume: the finished sweep again, as a user runs it (the CLI, start-up included).
    began = time.perf_counter()
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "redundant_mbd.cli",
            "sweep",
            str(SWEEP),
            "--out",
            str(work / "local"),
        ],
        capture_output=True,
        text=True,
    )
    resume = time.perf_counter() - began
    out.append(
        f"resume of the finished sweep (CLI, start-up included): {resume:.2f} s, rc {done.returncode}, "
        f"{done.stdout.splitlines()[0] if done.stdout else done.stderr.strip()}"
    )
    # A worker killed in the middle of a job, on each engine.
    for name in engines:
        folder = work / f"fault_{name}"
        marker = work / f"killed_{name}"
        os.environ[FAULT_ENV] = str(marker)
        engine = LocalEngine(args.workers) if name == "local" else RayEngine(workers=args.workers)
        report = run_sweep(sweep, folder, engine)
        del os.environ[FAULT_ENV]
        files = sorted(p.name for p in (folder / "jobs").iterdir())
        whole = all(read_record(folder / "jobs" / f) is not None for f in files)
        out.append(
            f"fault ({name}): worker killed {marker.exists()}, records {len(files)}/{len(sweep.jobs)} "
            f"(each once: {files == sorted(f'{j.id}.json' for j in sweep.jobs)}, whole: {whole}), "
            f"table equal to the clean run: {_table(folder) == tables['local']}, wall {report.wall_s:.1f} s"
        )
        print(out[-1], flush=True)
    if "ray" in engines:
        startup, per_task = ray_overhead(args.workers)
        out.append(
            f"ray: start-up of a local Ray with {args.workers} CPUs {startup:.1f} s, "
            f"{1e3 * per_task:.2f} ms per trivial task"
        )
    shutil.rmtree(work, ignore_errors=True)
    text = "\n".join(out) + "\n"
    print(text)
    (ROOT / "benchmarks" / "results" / "sweep.txt").write_text(text)


if __name__ == "__main__":
    main()
