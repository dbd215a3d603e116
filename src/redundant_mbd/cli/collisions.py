"""``redundant-mbd collisions SCENE``: a scene's bodies and pairs, the clearance of theta0 or a result."""

from __future__ import annotations

import argparse
import math

import numpy as np

from ..constants import DENSE_CHECK_FACTOR
from ..exceptions import RedundantMBDError
from ..results import check_against_problem, read_result
from ..scene import Scene
from ..verification import dense_grid
from .common import EXIT_MISSED, EXIT_OK


def run(args: argparse.Namespace) -> int:
    from ..collision import pair_minimum

    scene = Scene.load(args.scene)
    problem = scene.problem
    model = problem.collision
    if model is None:
        raise RedundantMBDError(f"{scene.file}: no [collision] table (docs/scene-file.md)")
    if args.result is not None:
        doc = read_result(args.result)
        check_against_problem(doc, problem, args.result)
        theta, what = np.asarray(doc["theta"], dtype=float), str(args.result)
    else:
        if not 0 <= args.start < len(scene.starts):
            raise RedundantMBDError(
                f"--start {args.start}: {scene.file} has {len(scene.starts)} starts "
                f"(valid: 0..{len(scene.starts) - 1})"
            )
        theta = scene.initial_guess(scene.starts[args.start]).theta0
        what = f"theta0 of start {args.start}"
    info = model.describe()
    print(f"{scene.file}: {len(info['bodies'])} bodies: {', '.join(info['bodies'])}")
    for a, b, why in info["allowed"]:
        print(f"  allowed: {a} - {b} ({why})")
    for a, b in info["static"]:
        print(f"  not checked: {a} - {b} (neither moves)")
    s_dense = dense_grid(problem.n_points)
    q = (theta @ problem.basis.evaluate(s_dense, 0).T).T
    distances = pair_minimum(model, q)
    print(
        f"{len(distances)} checked pairs, clearance {1e3 * model.clearance:g} mm; smallest "
        f"distance of each over {what} ({DENSE_CHECK_FACTOR}x the path points), closest first:"
    )
    ranked = sorted(distances.items(), key=lambda item: item[1])
    shown = ranked if args.all else ranked[:12]
    width = max((len(f"{a} - {b}") for (a, b), _ in shown), default=0)
    for (a, b), d in shown:
        flag = "" if d >= model.clearance else "  BELOW THE CLEARANCE"
        print(f"  {f'{a} - {b}':<{width}}  {1e3 * d:9.2f} mm{flag}")
    if len(shown) < len(ranked):
        print(
            f"  ... {len(ranked) - len(shown)} more, from {1e3 * ranked[len(shown)][1]:.2f} mm (--all)"
        )
    return EXIT_OK if min(distances.values(), default=math.inf) >= model.clearance else EXIT_MISSED
