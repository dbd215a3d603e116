"""The shipped job (``jobs/panel.toml``: every stroke of the panel's raster in the two-UR5 cell)
planned as one program: how long planning takes from cold and on a rerun with one stroke
changed, the cycle of stop-and-go and flying transitions in the given order and in the chosen
order and directions, an independent re-check of the program, the order heuristic against the
exact order on random jobs, and (with Ray installed) the same job on a local Ray.

The independent re-check reads ``program.csv`` written at 1.6 kHz (no joint moves more than
2 mrad between two samples at its velocity limit): every q, qd, qdd against the limits, the
jerk from the differences of qdd, and every checked pair's distance computed again with
Pinocchio's forward kinematics of each arm (``pin.updateGeometryPlacements``) and coal's
distance between the URDF's collision **meshes** and the part's mesh as loaded (not the convex
hulls the planner checks, which contain them), pair by pair, no screening.

    python benchmarks/job.py            # writes benchmarks/results/job.txt and job.json
    python benchmarks/job.py --quick    # no Ray, fewer random jobs (not written)
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import ROOT, machine

JOB = ROOT / "jobs" / "panel.toml"
OUT_TXT = ROOT / "benchmarks" / "results" / "job.txt"
OUT_JSON = ROOT / "benchmarks" / "results" / "job.json"
TIMELINE = ROOT / "docs" / "images" / "job_timeline.png"
#: Option sets compared (the first is the baseline of the ratios).
CASES = (
    ("stop-and-go, given order", dict(order="fixed", direction="fixed", transitions="stop")),
    ("flying, given order", dict(order="fixed", direction="fixed", transitions="flying")),
    ("stop-and-go, chosen order", dict(order="free", direction="free", transitions="stop")),
    (
        "flying, chosen order and directions",
        dict(order="free", direction="free", transitions="flying"),
    ),
)
CHECK_RATE = 1600.0
#: The shipped job's stroke-plan keys, and the rows that plan the strokes otherwise (comments
#: of the job file are kept: only the values change; a leash row adds a [solver.scp] table).
SHIPPED_PLANS = "rest_velocity_fraction = 0.35"
STROKE_PLANS = (
    ("a 0.5", "rest_velocity_fraction = 0.5"),
    ("a 0.25", "rest_velocity_fraction = 0.25"),
    ("objective = cycle", 'rest_velocity_fraction = 0.8\nobjective = "cycle"'),
    ("leash 0.15", f"{SHIPPED_PLANS}\n\n[solver.scp]\nleash = 0.15"),
    ("leash 1.0", f"{SHIPPED_PLANS}\n\n[solver.scp]\nleash = 1.0"),
)


def _cli(*args: str) -> tuple[float, str]:
    began = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "redundant_mbd.cli", *args], capture_output=True, text=True
    )
    wall = time.perf_counter() - began
    if done.returncode != 0:
        raise SystemExit(f"redundant-mbd {' '.join(args)} failed: {done.stderr.strip()}")
    return wall, done.stdout


def planning(tmp: Path) -> dict:
    """Cold, rerun, one stroke changed: fresh processes, one strokes cache."""
    out = tmp / "run"
    cold, _ = _cli("job", str(JOB), "--out", str(out))
    again, _ = _cli("job", str(JOB), "--out", str(out))
    # The same job with stroke 4 moved by 1 mm along x (a new stroke; the others unchanged).
    paths = tmp / "paths"
    shutil.copytree(ROOT / "paths" / "panel", paths)
    stroke = paths / "stroke_004.csv"
    lines = stroke.read_text().splitlines()
    header, rows = lines[0], [list(map(float, r.split(","))) for r in lines[1:] if r.strip()]
    rows = [[r[0] + 1e-3, *r[1:]] for r in rows]
    stroke.write_text(header + "\n" + "\n".join(",".join(repr(v) for v in r) for r in rows) + "\n")
    job = tmp / "changed.toml"
    text = JOB.read_text().replace('"../robots/', f'"{ROOT}/robots/')
    job.write_text(text.replace('"../paths/panel/raster.json"', f'"{paths}/raster.json"'))
    changed, _ = _cli("job", str(job), "--out", str(out))
    planned = json.loads((out / "job.json").read_text())["planning"]
    return {
        "cold_s": cold,
        "rerun_s": again,
        "one_changed_s": changed,
        "one_changed_planned": planned["strokes_planned"],
        "one_changed_cached": planned["strokes_cached"],
    }


def cycles(tmp: Path) -> tuple[list[dict], object]:
    from redundant_mbd.job import load_job, plan_job, write_job

    spec = load_job(JOB)
    rows, shipped = [], None
    for name, options in CASES:
        plan = plan_job(spec.with_options(**options), tmp / "run")
        rows.append(_row(name, options, plan))
        shipped = plan
    write_job(shipped, tmp / "shipped")
    # The stroke plans' options, measured: the same job with the [problem] keys of each row.
    text = JOB.read_text().replace('"../', f'"{ROOT}/')
    assert SHIPPED_PLANS in text, "jobs/panel.toml's [problem] keys changed: update SHIPPED_PLANS"
    for k, (name, keys) in enumerate(STROKE_PLANS):
        job = tmp / f"plans_{k}.toml"
        job.write_text(text.replace(SHIPPED_PLANS, keys))
        plan = plan_job(load_job(job), tmp / "run")
        rows.append(_row(f"same, strokes planned with {name}", CASES[-1][1], plan))
    return rows, shipped


def _row(name: str, options: dict, plan: object) -> dict:
    p = plan.program  # type: ignore[attr-defined]
    nodes = [plan.variants[n] for n in plan.tour.nodes]  # type: ignore[attr-defined]
    return {
        "case": name,
        **options,
        "cycle": p.cycle_time,
        "run_up": p.kind_time("run-up"),
        "strokes": p.kind_time("stroke"),
        "transitions": p.kind_time("transition"),
        "run_out": p.kind_time("run-out"),
        "tool_on_share": p.tool_on_time / p.cycle_time,
        "vias": sum(ph.vias for ph in p.phases),
        "order": [v.stroke for v in nodes],
        "backwards": [v.backwards for v in nodes],
        "searches": plan.searches,  # type: ignore[attr-defined]
        "plan_s": plan.wall_s,  # type: ignore[attr-defined]
    }


def independent_check(plan: object, tmp: Path) -> dict:
    """See the module docstring."""
    import coal
    import pinocchio as pin

    from redundant_mbd.scene import Scene

    program = plan.program  # type: ignore[attr-defined]
    spec = plan.spec  # type: ignore[attr-defined]
    scene = Scene.from_dict(copy.deepcopy(spec.scene), spec.scene_file)
    dual, model = scene.dual_arm, scene.problem.collision
    file = tmp / "check.csv"
    program.to_csv(file, CHECK_RATE)
    data = np.loadtxt(file, delimiter=",", skiprows=1, usecols=None, dtype=str)
    t = data[:, 0].astype(float)
    n = len(dual.joints)
    values = data[:, 4:].astype(float)
    q, qd, qdd = values[:, :n], values[:, n : 2 * n], values[:, 2 * n :]
    on = data[:, 3] == "1"
    phase = data[:, 2]
    lim = program.limits
    jerk = np.abs(np.diff(qdd, axis=0)) / np.diff(t)[:, None]
    rates = {
        "position_excess": float(np.max(np.maximum(lim.lower - q, q - lim.upper))),
        "velocity": float(np.max(np.abs(qd) / lim.v)),
        "acceleration": float(np.max(np.abs(qdd) / lim.a)),
        "jerk_of_differences": float(np.max(jerk / lim.j)),
        "joint_step_rad": float(np.max(np.abs(np.diff(q, axis=0)))),
        "tool_on_only_in_strokes": bool(np.array_equal(on, phase == "stroke")),
    }
    # Bodies: every collision mesh of each arm (BVH, as the URDF gives it) and the part's mesh.
    bodies: dict[str, list] = {}
    arms = {}
    for owner in ("tool", "workpiece"):
        arm = getattr(dual, owner)
        geom = pin.buildGeomFromUrdf(
            arm.model, str(arm.urdf_path), pin.GeometryType.COLLISION, None, list(arm.package_dirs)
        )
        arms[owner] = (arm, geom, geom.createData(), arm.model.createData())
        for k, obj in enumerate(geom.geometryObjects):
            name = f"{owner}/{arm.model.frames[obj.parentFrame].name}"
            bodies.setdefault(name, []).append((owner, k, obj.geometry))
    shapes = scene.collision.part if scene.collision is not None else ()
    parts = [(s.placement, s.geometry()) for s in shapes]
    pairs = sorted({model.pair_names(p) for p in range(len(model.pairs))})
    request = coal.DistanceRequest()
    smallest, where = math.inf, None
    began = time.perf_counter()
    for k in range(len(t)):
        q_tool, q_work = dual.split(q[k])
        placed: dict[str, list] = {}
        for owner, qa in (("tool", q_tool), ("workpiece", q_work)):
            arm, geom, gdata, mdata = arms[owner]
            pin.forwardKinematics(arm.model, mdata, qa)
            pin.updateGeometryPlacements(arm.model, mdata, geom, gdata)
            for name, items in bodies.items():
                if name.startswith(owner + "/"):
                    placed[name] = [(arm.base * gdata.oMg[i], g) for _, i, g in items]
        pin.framesForwardKinematics(dual.workpiece.model, arms["workpiece"][3], q_work)
        tcp = dual.workpiece.base * arms["workpiece"][3].oMf[dual.workpiece.tcp_frame_id]
        placed["part"] = [(tcp * placement, g) for placement, g in parts]
        for a, b in pairs:
            for pa, ga in placed[a]:
                for pb, gb in placed[b]:
                    result = coal.DistanceResult()
                    d = coal.distance(
                        ga,
                        coal.Transform3s(pa.rotation, pa.translation),
                        gb,
                        coal.Transform3s(pb.rotation, pb.translation),
                        request,
                        result,
                    )
                    if d < smallest:
                        smallest, where = d, (a, b, float(t[k]))
    return {
        **rates,
        "samples": len(t),
        "pairs": len(pairs),
        "smallest_mesh_distance": smallest,
        "closest": where,
        "clearance": model.clearance,
        "planner_smallest_hull_distance": min(
            ph.clearance for ph in program.phases if ph.clearance is not None
        ),
        "check_s": time.perf_counter() - began,
    }


def order_gap(jobs: int, seed: int = 0) -> list[dict]:
    """Random jobs: G strokes, segments in a 1 m square, two variants each (directions), a
    transition costs its distance at 1 m/s plus 0.2 s; heuristic against Held-Karp."""
    from redundant_mbd.job.order import exact_tour, heuristic_tour

    rng = np.random.default_rng(seed)
    rows = []
    for strokes in (8, 10, 12):
        gaps, times = [], []
        for _ in range(jobs):
            a = rng.uniform(0, 1, (strokes, 2))
            b = a + rng.normal(0, 0.2, (strokes, 2))
            starts = np.concatenate([a, b])  # node g: a -> b; node G + g: b -> a
            ends = np.concatenate([b, a])
            group = np.concatenate([np.arange(strokes)] * 2)
            order = np.argsort(group, kind="stable")
            starts, ends, group = starts[order], ends[order], group[order]
            cost = 0.2 + np.linalg.norm(ends[:, None] - starts[None], axis=2)
            dur = np.linalg.norm(ends - starts, axis=1)
            up = 0.2 + np.linalg.norm(starts, axis=1)
            out = 0.2 + np.linalg.norm(ends, axis=1)
            exact = exact_tour(group, up, dur, out, cost)
            t0 = time.perf_counter()
            heuristic = heuristic_tour(group, up, dur, out, cost)
            times.append(time.perf_counter() - t0)
            gaps.append(heuristic.cycle / exact.cycle - 1)
        rows.append(
            {
                "strokes": strokes,
                "jobs": jobs,
                "mean_gap": float(np.mean(gaps)),
                "max_gap": float(np.max(gaps)),
                "exact_share": float(np.mean(np.array(gaps) < 1e-9)),
                "heuristic_s": float(np.median(times)),
            }
        )
    return rows


def ray_same(tmp: Path, local: Path) -> dict | None:
    """The shipped job planned again on a local Ray, from cold, in a fresh folder, against the
    program the local engine planned (``local``)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return None
    wall, _ = _cli("job", str(JOB), "--out", str(tmp / "ray"), "--engine", "ray")
    same = (tmp / "ray" / "program.csv").read_bytes() == (local / "program.csv").read_bytes()
    return {"wall_s": wall, "program_csv_identical": same}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        plan_times = planning(tmp)
        rows, shipped = cycles(tmp)
        check = independent_check(shipped, tmp)
        gaps = order_gap(5 if args.quick else 30)
        ray = None if args.quick else ray_same(tmp, tmp / "shipped")
        from redundant_mbd.viz.plots import plot_job

        if not args.quick:
            plot_job(shipped.program, TIMELINE)
    base = rows[0]["cycle"]
    lines = [f"machine: {machine()}", ""]
    lines.append(
        f"planning jobs/panel.toml ({len(shipped.spec.strokes)} strokes, fresh processes): from "
        f"cold {plan_times['cold_s']:.1f} s, rerun {plan_times['rerun_s']:.1f} s, one stroke "
        f"changed {plan_times['one_changed_s']:.1f} s ({plan_times['one_changed_planned']} "
        f"planned, {plan_times['one_changed_cached']} from the cache)"
    )
    lines += [
        "",
        f"{'case':45s} {'cycle':>7s} {'ratio':>6s} {'run-up':>7s} {'strokes':>8s} "
        f"{'transit.':>8s} {'run-out':>7s} {'tool on':>7s}  order (< backwards)",
    ]
    for r in rows:
        order = " ".join(
            f"{s}{'<' if b else ''}" for s, b in zip(r["order"], r["backwards"], strict=True)
        )
        lines.append(
            f"{r['case']:45s} {r['cycle']:7.3f} {r['cycle'] / base:6.3f} {r['run_up']:7.3f} "
            f"{r['strokes']:8.3f} {r['transitions']:8.3f} {r['run_out']:7.3f} "
            f"{100 * r['tool_on_share']:6.1f}%  {order}"
        )
    lines += [
        "",
        f"independent re-check of the shipped program (flying, chosen order and directions; {check['samples']} samples at "
        f"{CHECK_RATE:g} Hz, largest joint step {1e3 * check['joint_step_rad']:.2f} mrad):",
        f"  limits: velocity {check['velocity']:.6f}, acceleration {check['acceleration']:.6f}, "
        f"jerk (differences of qdd) {check['jerk_of_differences']:.6f} of the limits; position "
        f"excess {check['position_excess']:.3g}; tool on only in strokes: "
        f"{check['tool_on_only_in_strokes']}",
        f"  clearance: smallest mesh-to-mesh distance {1e3 * check['smallest_mesh_distance']:.2f} mm "
        f"({check['closest'][0]} - {check['closest'][1]} at t = {check['closest'][2]:.3f} s) over "
        f"{check['pairs']} pairs; planner's smallest hull distance "
        f"{1e3 * check['planner_smallest_hull_distance']:.2f} mm; clearance "
        f"{1e3 * check['clearance']:g} mm ({check['check_s']:.0f} s)",
        "",
        "order heuristic against the exact order (Held-Karp), random jobs:",
    ]
    for g in gaps:
        lines.append(
            f"  {g['strokes']:2d} strokes, {g['jobs']} jobs: mean gap {100 * g['mean_gap']:.2f} %, "
            f"largest {100 * g['max_gap']:.2f} %, exact on {100 * g['exact_share']:.0f} %, "
            f"heuristic {1e3 * g['heuristic_s']:.0f} ms"
        )
    if ray is not None:
        lines += [
            "",
            f"local Ray (--engine ray, a fresh folder): {ray['wall_s']:.1f} s, "
            f"program.csv byte-identical to the local engine's: {ray['program_csv_identical']}",
        ]
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.quick:
        OUT_TXT.write_text(text)
        OUT_JSON.write_text(
            json.dumps(
                {
                    "machine": machine(),
                    "planning": plan_times,
                    "cases": rows,
                    "check": check,
                    "order_gap": gaps,
                    "ray": ray,
                },
                indent=2,
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
