"""A job folder re-checked (:func:`verify_job`): the exact motion rebuilt from ``job.json`` (each
stroke's plan, each ruckig part from the states it joins), then every limit on it (strokes from
their polynomial's extrema, ruckig parts segment by segment), the joins between phases, the
clearance on samples at most :data:`~redundant_mbd.program.detour.CLEARANCE_STEP` of joint
motion apart, the tool on exactly during strokes, and ``program.csv`` against the rebuilt motion
at every one of its samples."""

from __future__ import annotations

import csv
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import InputError
from ..program.build import JointLimits
from ..program.detour import CLEARANCE_STEP, State
from ..program.model import Chain
from ..trajectory import Trajectory
from .output import JOB_SCHEMA
from .program import JobProgram, Phase
from .strokes import reversed_theta
from .transitions import brake, move

#: ``program.csv`` agrees with the rebuilt motion when every value is within this share of its
#: limit (the file's ``repr`` floats are exact; the rebuilt ruckig parts agree to rounding).
CSV_AGREEMENT = 1e-9


@dataclass
class JobCheck:
    """What :func:`verify_job` found: ``problems`` (one line each; none: the job holds) and
    the measured values (``cycle_time``, ``worst_ratio`` of any limit, ``smallest_clearance``,
    ``samples`` of ``program.csv``)."""

    cycle_time: float
    worst_ratio: float
    smallest_clearance: float | None
    clearance_required: float | None
    samples: int
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def verify_job(folder: str | Path) -> JobCheck:
    """Re-check the job written in ``folder`` (see the module).

    Raises:
        InputError: No readable ``job.json`` or ``program.csv`` there, or a ``job.json`` of
            another schema.
    """
    from ..scene import Scene

    folder = Path(folder)
    doc = _read_json(folder / "job.json")
    scene = Scene.load(Path(doc["scene"]))
    dual = scene.dual_arm
    limits = JointLimits(dual)
    if list(limits.names) != doc["joints"]:
        raise InputError(
            f"{folder / 'job.json'}: its joints are not the scene's {list(limits.names)}"
        )
    program = rebuild(doc, dual, limits)
    check = JobCheck(program.cycle_time, 0.0, None, doc.get("clearance_required"), 0)
    _check_phases(doc, program, check)
    _check_clearance(program, scene.problem.collision, check)
    _check_csv(folder / "program.csv", program, doc, check)
    return check


def load_program(folder: str | Path) -> JobProgram:
    """The exact program of a job folder, rebuilt from its ``job.json`` (for replay and plot;
    :func:`verify_job` checks it)."""
    from ..scene import Scene

    doc = _read_json(Path(folder) / "job.json")
    dual = Scene.load(Path(doc["scene"])).dual_arm
    return rebuild(doc, dual, JointLimits(dual))


def _read_json(file: Path) -> dict[str, Any]:
    try:
        doc = json.loads(file.read_text())
    except FileNotFoundError:
        raise InputError(f"{file}: not found (is this a job folder?)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{file}: cannot read it ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != JOB_SCHEMA:
        raise InputError(f"{file}: not a job file (schema {JOB_SCHEMA})")
    return doc


def rebuild(doc: dict[str, Any], dual: Any, limits: JointLimits) -> JobProgram:
    """The exact motion of a ``job.json`` (see the module)."""
    strokes = {s["index"]: s for s in doc["strokes"]}
    phases, t = [], 0.0
    for entry in doc["phases"]:
        if entry["kind"] == "stroke":
            s = strokes[entry["stroke"]]
            theta = np.asarray(s["theta"], dtype=float)
            motion: Any = Trajectory(
                reversed_theta(theta) if s["backwards"] else theta,
                float(s["duration"]),
                dual.joints,
            )
        else:
            parts = []
            for part in entry["motion"]["parts"]:
                start = State(*(np.asarray(x, float) for x in part["start"]))
                if part["kind"] == "brake":
                    parts.append(brake(start, limits))
                else:
                    end = State(*(np.asarray(x, float) for x in part["end"]))
                    parts.append(move(start, end, limits, entry["kind"]))
            motion = parts[0] if len(parts) == 1 else Chain(parts)
        phases.append(Phase(entry["kind"], int(entry["stroke"]), t, motion))
        t += float(motion.duration)
    prismatic = np.concatenate([dual.chain.workpiece.prismatic, dual.chain.tool.prismatic])
    return JobProgram(dual.joints, prismatic, limits, phases)


def _check_phases(doc: dict[str, Any], program: JobProgram, check: JobCheck) -> None:
    for k, (entry, phase, lim) in enumerate(
        zip(doc["phases"], program.phases, program.limit_ratios(), strict=True)
    ):
        name = f"phase {k} ({phase.kind}, stroke {phase.stroke})"
        if abs(phase.start - entry["start"]) > 1e-9:
            check.problems.append(
                f"{name}: starts at {phase.start:.9f} s rebuilt, {entry['start']:.9f} s recorded"
            )
        if not math.isclose(phase.duration, entry["duration"], rel_tol=1e-9, abs_tol=1e-12):
            check.problems.append(
                f"{name}: lasts {phase.duration:.9f} s rebuilt, {entry['duration']:.9f} s recorded"
            )
        check.worst_ratio = max(check.worst_ratio, lim.velocity, lim.acceleration, lim.jerk)
        if not lim.within:
            check.problems.append(
                f"{name}: velocity {lim.velocity:.6f} ({lim.velocity_joint}), acceleration "
                f"{lim.acceleration:.6f} ({lim.acceleration_joint}), jerk {lim.jerk:.6f} "
                f"({lim.jerk_joint}) of the limits, position excess {lim.position_excess:.3g} "
                f"({lim.position_joint})"
            )
    jump = program.joins()
    if jump > 1e-6:
        check.problems.append(f"the phases do not join: a jump of {jump:.3g} (share of the limits)")
    kinds = [p.kind for p in program.phases]
    if (
        kinds[0] != "run-up"
        or kinds[-1] != "run-out"
        or any((a == "stroke") == (b == "stroke") for a, b in itertools.pairwise(kinds))
    ):
        check.problems.append(
            f"the phases are not run-up, stroke, transition, ..., run-out: {kinds}"
        )
    sprayed = sorted(p.stroke for p in program.phases if p.tool_on)
    if sprayed != sorted(s["index"] for s in doc["strokes"]):
        check.problems.append(f"the strokes sprayed {sprayed} are not the job's, once each")


def _check_clearance(program: JobProgram, collision: Any, check: JobCheck) -> None:
    if collision is None:
        return
    speed = float(program.limits.v.max())
    worst = math.inf
    for k, phase in enumerate(program.phases):
        count = max(2, math.ceil(phase.duration * speed / CLEARANCE_STEP) + 1)
        times = np.linspace(0.0, phase.duration, count)
        q = phase.evaluate(times)[0]
        profile = collision.profile(q, cap=collision.clearance + 1.0)
        i = int(np.argmin(profile.distance))
        d = float(profile.distance[i])
        worst = min(worst, d)
        if d < collision.clearance:
            a, b = collision.pair_names(int(profile.pair[i]))
            check.problems.append(
                f"phase {k} ({phase.kind}, stroke {phase.stroke}): {a} and {b} "
                f"{1e3 * d:.3f} mm apart at t = {phase.start + times[i]:.4f} s (clearance "
                f"{1e3 * collision.clearance:g} mm)"
            )
    check.smallest_clearance = worst


def _check_csv(file: Path, program: JobProgram, doc: dict[str, Any], check: JobCheck) -> None:
    try:
        with file.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(f"{file}: cannot read it ({exc})") from None
    header, body = rows[0], rows[1:]
    n = len(program.joints)
    if header[:4] != ["t [s]", "stroke", "phase", "tool_on"] or len(header) != 4 + 3 * n:
        check.problems.append(f"{file}: not a job program's columns")
        return
    t = np.array([float(r[0]) for r in body])
    values = np.array([[float(x) for x in r[4:]] for r in body])
    check.samples = len(t)
    q, qd, qdd = program.evaluate(t)
    lim = program.limits
    scale = np.concatenate([np.maximum(lim.upper - lim.lower, 1.0), lim.v, lim.a])
    gap = np.abs(values - np.column_stack([q, qd, qdd])) / scale
    if gap.max() > CSV_AGREEMENT:
        row, col = np.unravel_index(int(np.argmax(gap)), gap.shape)
        check.problems.append(
            f"{file}: row {row + 1} column {header[4 + col]!r} differs from the motion by "
            f"{gap.max():.3g} of its range"
        )
    on = np.array([r[3] == "1" for r in body])
    stroke = np.array([r[2] == "stroke" for r in body])
    # The recorded stroke intervals (the file's times come from the same numbers).
    sprayed = np.zeros(len(t), dtype=bool)
    for entry in doc["phases"]:
        if entry["kind"] == "stroke":
            sprayed |= (t >= entry["start"]) & (t <= entry["start"] + entry["duration"])
    if not np.array_equal(on, sprayed) or not np.array_equal(on, stroke):
        check.problems.append(f"{file}: tool_on is not on exactly during the strokes")
    if abs(t[-1] - program.cycle_time) > 1e-9 or t[0] != 0.0:
        check.problems.append(f"{file}: does not run from 0 to the cycle time")
