"""Sweeps at scale: the 24-job fan-blade layout grid (``sweeps/fanblade_layout.toml``) on the
local engine and on a local Ray, the two tables compared, throughput, Ray's overhead per task,
a worker killed in the middle of a job, and a resume of the finished sweep.

Run: ``python benchmarks/sweep.py [--workers 2]`` (Ray rows need the ``cluster`` extra).
Output: ``benchmarks/results/sweep.txt`` and the local run's ``summary.md`` as
``benchmarks/results/sweep_summary.md`` (docs/sweeps.md renders both) and its plot as
``docs/images/sweep_fanblade_layout.png``.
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
#: The local run's summary and plot (docs/sweeps.md renders the one and shows the other).
SUMMARY = ROOT / "benchmarks" / "results" / "sweep_summary.md"
PLOT = ROOT / "docs" / "images" / "sweep_fanblade_layout.png"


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


#: First word of the scale estimate's lines (docs/sweeps.md renders them).
ESTIMATE = "estimate:"
#: Jobs of the scale estimate, and the cluster sizes it is made for (nodes, cores each).
ESTIMATE_JOBS = 10_000
CLUSTERS = ((16, 16), (64, 16))


def estimate(lines: list[str]) -> list[str]:
    """What the measured engine rows mean for :data:`ESTIMATE_JOBS` jobs of the same kind: on
    this machine (the measured overhead per job added), and the jobs' own time on Ray clusters
    of :data:`CLUSTERS` (start-up and the last wave not included)."""
    workers = int(next(ln for ln in lines if ln.startswith("sweep:")).split(", ")[-1].split()[0])
    rows = {
        ln.split()[0]: ln.split()
        for ln in lines
        if ln.split() and ln.split()[0] in ("local", "ray") and len(ln.split()) == 8
    }
    jobs, total = int(rows["local"][1]), float(rows["local"][6])
    mean = total / jobs
    n = ESTIMATE_JOBS
    out = ["", f"{ESTIMATE} {n} jobs like these: mean job {mean:.2f} s on one core"]
    for name, row in rows.items():
        overhead = float(row[7])
        wall = n * mean / workers + n * overhead
        out.append(
            f"{ESTIMATE} this machine, {name} engine, {workers} workers: {n} x {mean:.2f} s / "
            f"{workers} + {n} x {overhead:.3f} s overhead = {wall:.0f} s ({wall / 3600:.1f} h)"
        )
    for nodes, cores in CLUSTERS:
        share = n * mean / (nodes * cores)
        out.append(
            f"{ESTIMATE} a Ray cluster of {nodes} nodes x {cores} cores: {n} x {mean:.2f} s / "
            f"{nodes * cores} = {share:.0f} s of jobs, plus start-up and the last wave"
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--estimate-only",
        action="store_true",
        help="rewrite the scale estimate of the recorded sweep.txt from its rows (no run)",
    )
    args = parser.parse_args()
    target = ROOT / "benchmarks" / "results" / "sweep.txt"
    if args.estimate_only:
        kept = [ln for ln in target.read_text().splitlines() if not ln.startswith(ESTIMATE)]
        while kept and not kept[-1].strip():
            kept.pop()
        target.write_text("\n".join(kept + estimate(kept)) + "\n")
        print(f"wrote {target}")
        return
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
        if name == "local":  # the study's own outputs, for docs/sweeps.md
            shutil.copyfile(folder / "summary.md", SUMMARY)
            if (folder / "sweep.png").is_file():
                shutil.copyfile(folder / "sweep.png", PLOT)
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
    text = "\n".join(out + estimate(out)) + "\n"
    print(text)
    target.write_text(text)


if __name__ == "__main__":
    main()
