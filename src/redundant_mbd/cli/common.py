"""What the commands share: the exit codes, a result file with its scene, the clearance cell."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

#: Exit codes: every solve met the tolerances (a sweep: every job has a record of a run); a solve
#: ran but missed them (its results are written; a sweep: some jobs failed); invalid input (one
#: line, no traceback, nothing written); a worker process died (killed by the system); interrupted.
EXIT_OK, EXIT_MISSED, EXIT_INPUT, EXIT_WORKER, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def clearance_of(ver: Any) -> float:
    """The verified smallest clearance, m (inf without a checked pair)."""
    return math.inf if ver.min_clearance is None else float(ver.min_clearance)


def load_result(args: argparse.Namespace) -> tuple[dict[str, Any], Any]:
    """The result file and its scene (checked to match), with the objective the result was
    solved for."""
    from ..results import check_against_problem, read_result
    from ..scene import Scene

    doc = read_result(args.result)
    scene = Scene.load(args.scene if args.scene is not None else Path(doc["scene"]))
    # The result was solved for its recorded objective, whatever the scene (or the default) says now.
    recorded = doc.get("objective", "t_f")
    if recorded != scene.objective:
        scene = dataclasses.replace(scene, objective=recorded)
    check_against_problem(doc, scene.problem, args.result)
    return doc, scene
