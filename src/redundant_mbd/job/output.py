"""A planned job written to its folder (:func:`write_job`): ``program.csv`` (stroke, phase and
tool-on columns), ``workpiece_trajectory.yaml`` and ``tool_trajectory.yaml`` (ROS 2
``JointTrajectory``), and ``job.json``: the order, each stroke's plan and speed, each motion's
time, clearance and the states it joins (what :mod:`.verify` rebuilds the exact motion from),
the cycle and the tool-on share."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from ..files import write_text_atomic
from ..program.model import Chain
from .plan import JobPlan
from .program import KINDS

#: Schema of ``job.json``.
JOB_SCHEMA = "redundant_mbd.job/1"


def write_job(plan: JobPlan, out: str | Path) -> list[Path]:
    """Write the job's files into ``out`` (atomically, each); the files written."""
    import json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    program, rate = plan.program, plan.spec.rate
    program.to_csv(out / "program.csv", rate)
    files = [out / "program.csv", *program.to_ros2_yaml(out, rate)]
    write_text_atomic(json.dumps(job_document(plan), indent=2) + "\n", out / "job.json")
    return [*files, out / "job.json"]


def job_document(plan: JobPlan) -> dict[str, Any]:
    """The facts of ``job.json`` (see the module)."""
    spec, program = plan.spec, plan.program
    ratios = program.limit_ratios()
    names = [f"{j.arm}/{j.name}" for j in program.joints]
    chosen = {plan.variants[n].stroke: plan.variants[n] for n in plan.tour.nodes}
    strokes = []
    for stroke in spec.strokes:
        v = chosen[stroke.index]
        strokes.append(
            {
                "index": stroke.index,
                "file": str(stroke.file),
                "sha256": hashlib.sha256(stroke.file.read_bytes()).hexdigest(),
                "length": stroke.length,
                "spacing_spread": stroke.spacing_spread,
                "start": v.plan.start,
                "backwards": v.backwards,
                "plan_t_f": v.plan.t_f,
                "fastest": v.plan.fastest,
                "duration": v.duration,
                "tcp_speed": stroke.length / v.duration,
                "turns": list(v.plan.turns) if v.plan.turns is not None else None,
                "theta": v.plan.theta.tolist(),
            }
        )
    phases = []
    for phase, lim in zip(program.phases, ratios, strict=True):
        entry: dict[str, Any] = {
            "kind": phase.kind,
            "stroke": phase.stroke,
            "start": phase.start,
            "duration": phase.duration,
            "clearance": phase.clearance,
            "vias": phase.vias,
            "limits": lim.to_dict(),
        }
        if not phase.tool_on:
            entry["motion"] = _motion_record(phase.motion)
        phases.append(entry)
    by_kind = {k: program.kind_time(k) for k in KINDS}
    clear = [p.clearance for p in program.phases if p.clearance is not None]
    return {
        "schema": JOB_SCHEMA,
        "job": str(spec.file),
        "scene": str(spec.scene_file),
        "options": {
            "order": spec.order,
            "direction": spec.direction,
            "tcp_speed": spec.tcp_speed,
            "transitions": spec.transitions,
            "rate": spec.rate,
        },
        "joints": names,
        "cycle_time": program.cycle_time,
        "tool_on_time": program.tool_on_time,
        "tool_on_share": program.tool_on_time / program.cycle_time,
        "durations": by_kind,
        "order": [plan.variants[n].stroke for n in plan.tour.nodes],
        "order_exact": plan.tour.exact,
        "order_searches": plan.searches,
        "refused": plan.refused,
        "smallest_clearance": min(clear) if clear else None,
        "clearance_required": _clearance(plan),
        "strokes": strokes,
        "phases": phases,
        "planning": {
            "wall_s": plan.wall_s,
            "strokes_planned": plan.sweep.ran if plan.sweep is not None else None,
            "strokes_cached": plan.sweep.skipped if plan.sweep is not None else None,
        },
    }


def _clearance(plan: JobPlan) -> float | None:
    collision = plan.spec.scene.get("collision")
    return None if collision is None else float(collision.get("clearance", 0.0))


def _motion_record(motion: Any) -> dict[str, Any]:
    """A motion (one :class:`~.transitions.Part` or a :class:`Chain` of them) as the inputs
    that make it again: each part's kind, start and end state (see :class:`.Part`)."""
    parts = motion.parts if isinstance(motion, Chain) else [motion]
    out = []
    for part in parts:
        out.append(
            {
                "kind": part.kind,
                "start": [x.tolist() for x in part.start],
                "end": None if part.end is None else [x.tolist() for x in part.end],
                "duration": part.duration,
            }
        )
    return {"parts": out}
