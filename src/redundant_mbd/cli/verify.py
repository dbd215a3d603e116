"""``redundant-mbd verify RESULT``: a result file re-verified against its scene, or a job folder's
program rebuilt and re-checked."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import numpy as np

from .common import EXIT_MISSED, EXIT_OK, clearance_of, load_result


def run(args: argparse.Namespace) -> int:
    if args.result.is_dir():
        return _job_folder(args)
    doc, scene = load_result(args)
    problem = scene.problem
    # A cycle plan's duration is its own (at least the shortest its limits allow): checked there.
    duration = float(doc["t_f"]) if problem.objective == "cycle" else None
    ver = problem.verify(np.asarray(doc["theta"], dtype=float), duration)
    recorded: dict[str, Any] = {
        "t_f": doc["t_f"],
        "max_error": doc["max_error"],
        "feasible": doc["feasible"],
    }
    print(
        f"{args.result}: t_f {ver.duration:.6f} s (recorded {recorded['t_f']:.6f}), "
        f"max error {1e3 * ver.max_error:.4f} mm (recorded {1e3 * recorded['max_error']:.4f}), "
        f"position limits {'ok' if ver.position_violation <= 0 else 'VIOLATED'}, "
        f"feasible {ver.feasible} (recorded {recorded['feasible']}); on 10x the points against a "
        f"spline of the path: {1e3 * ver.dense_max_error:.4f} mm"
    )
    if ver.clearance is not None:
        pair = " - ".join(ver.clearance_pair) if ver.clearance_pair else "no checked pair"
        recorded_clear = doc.get("min_clearance")
        was = "" if recorded_clear is None else f" (recorded {1e3 * recorded_clear:.2f})"
        print(
            f"{args.result}: smallest clearance {1e3 * clearance_of(ver):.2f} mm{was} between {pair} at "
            f"s = {ver.clearance_s:.4f} (required {1e3 * ver.clearance:g} mm, on 10x the points)"
        )
    if duration is not None:
        print(
            f"{args.result}: objective cycle: the plan runs in {ver.duration:.6f} s, its limits "
            f"allow {ver.min_duration:.6f} s; run-up + t_f + run-out {ver.cycle:.6f} s (the "
            "slowest joint at each end)"
        )
    if ver.rest_reachability is not None:
        print(
            f"{args.result}: reachable from rest: a joint passes {ver.rest_reachability:.4f} of its "
            "velocity limit joining the ends to rest under its jerk limit (required <= 1)"
        )
    agree = (
        math.isclose(ver.duration, doc["t_f"], rel_tol=1e-9, abs_tol=1e-12)
        and math.isclose(ver.max_error, doc["max_error"], rel_tol=1e-6, abs_tol=1e-12)
        and ver.feasible == doc["feasible"]
    )
    if not agree:
        print(f"{args.result}: recorded values do not match the re-verification", file=sys.stderr)
        return EXIT_MISSED
    return EXIT_OK if ver.feasible else EXIT_MISSED


def _job_folder(args: argparse.Namespace) -> int:
    """A job folder (``redundant-mbd job``): its exact motion rebuilt and re-checked."""
    from ..exceptions import InputError
    from ..job import verify_job

    if args.scene is not None:
        raise InputError(f"{args.result}: a job folder names its own scene; drop --scene")
    check = verify_job(args.result)
    clear = (
        ""
        if check.smallest_clearance is None or check.clearance_required is None
        else f", smallest clearance {1e3 * check.smallest_clearance:.2f} mm (required "
        f"{1e3 * check.clearance_required:g})"
    )
    print(
        f"{args.result}: cycle {check.cycle_time:.4f} s rebuilt from job.json; worst limit ratio "
        f"{check.worst_ratio:.6f}{clear}; program.csv: {check.samples} samples checked against "
        "the rebuilt motion"
    )
    for line in check.problems:
        print(f"{args.result}: {line}", file=sys.stderr)
    return EXIT_OK if check.ok else EXIT_MISSED
