"""``redundant-mbd sweep FILE --out DIR``: a layout or batch study, locally or on Ray."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from ..exceptions import RedundantMBDError
from .common import EXIT_INTERRUPTED, EXIT_MISSED, EXIT_OK


class SweepProgress:
    """A one-line progress bar of a sweep (or a job's strokes) on stderr, shown only when
    stderr is a terminal."""

    def __init__(self, label: str = "sweep") -> None:
        self.enabled = sys.stderr.isatty()
        self.label = label

    def __call__(self, state: Any) -> None:
        if not self.enabled:
            return
        done = int(30 * state.done / max(state.total, 1))
        eta = "?" if not math.isfinite(state.eta_s) else f"{state.eta_s:.0f} s"
        sys.stderr.write(
            f"\r{self.label} [{'#' * done}{'.' * (30 - done)}] {state.done}/{state.total} done, "
            f"{state.failed} failed, {state.running} running, {state.rate:.1f} jobs/min, "
            f"ETA {eta}\033[K"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def engine_from_args(args: argparse.Namespace) -> Any:
    """The engine of ``--engine``, ``--address``, ``--workers`` and ``--retries``."""
    from ..sweep import DEFAULT_RETRIES, LocalEngine, RayEngine

    if args.address is not None and args.engine != "ray":
        raise RedundantMBDError("--address names a Ray cluster: use it with --engine ray")
    if args.address is not None and args.workers is not None:
        raise RedundantMBDError(
            "--workers sets the CPUs of a local Ray; a cluster at --address has its own"
        )
    retries = DEFAULT_RETRIES if args.retries is None else args.retries
    if retries < 0:
        raise RedundantMBDError(f"--retries must be >= 0, got {retries}")
    if args.engine == "ray":
        return RayEngine(address=args.address, workers=args.workers, max_retries=retries)
    return LocalEngine(workers=args.workers, max_retries=retries)


def run(args: argparse.Namespace) -> int:
    from ..sweep import best_per_job, load_sweep, run_sweep, score, table_rows
    from ..sweep.outputs import score_name

    engine = engine_from_args(args)
    sweep = load_sweep(args.sweep)
    if args.out.exists() and not args.out.is_dir():
        raise RedundantMBDError(f"--out {args.out}: exists and is not a folder")
    bar = SweepProgress()
    try:
        report = run_sweep(sweep, args.out, engine, progress=bar)
    finally:
        bar.close()
    rows = table_rows(sweep, args.out)
    best = best_per_job(rows)
    feasible = sum(1 for v in best.values() if not math.isnan(v))
    print(
        f"sweep {sweep.file.name}: {report.total} jobs ({args.engine}), {report.ran} ran, "
        f"{report.skipped} done before, {report.failed} failed, {feasible} with a feasible start"
    )
    ranked = sorted((r for r in rows if r.get("feasible")), key=score)
    if ranked:
        top = ranked[0]
        where = ", ".join(f"{k} = {top[k]}" for k in sweep.keys)
        cycle = "" if top.get("cycle_s") is None else f"cycle {top['cycle_s']:.4f} s, "
        print(
            f"best {score_name(rows)}: {cycle}t_f {top['t_f']:.4f} s (job {top['job']}, start "
            f"{top['start']}): {where}"
        )
    print("wrote " + ", ".join(str(f) for f in report.files))
    rate = f", {60.0 * report.ran / report.wall_s:.1f} jobs/min" if report.ran else ""
    print(f"wall {report.wall_s:.1f} s{rate}")
    if report.interrupted:
        print(
            f"redundant-mbd: interrupted: {report.total - len(best)} jobs left; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    return EXIT_OK if report.failed == 0 else EXIT_MISSED
