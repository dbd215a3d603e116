""":func:`plan_job`: a job file's strokes planned, its order and variants chosen, its
transitions made and checked, one :class:`~.program.JobProgram`.

The order search (:mod:`.order`) works on ruckig's direct durations, lower bounds of any motion
between the same states. The tour it returns has its run-up, transitions and run-out made for
real (:func:`.transitions.checked`: exact limits, clearance, a detour where needed); a motion
that is longer than its bound, or refused, changes its cost and the order is searched again,
until every motion of the best tour is one that was made. Then the tour is the best over the
motions this library makes, and every one of them was checked.
"""

from __future__ import annotations

import copy
import itertools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..program.build import JointLimits, rest_configuration
from ..program.detour import State, closest
from .order import Tour, best_tour
from .program import JobProgram, Phase
from .spec import JobError, JobSpec
from .strokes import StrokePlan, Variant, align_turns, plan_strokes, speeds, variants
from .transitions import Motion, Refused, checked, duration


@dataclass
class JobPlan:
    """What :func:`plan_job` made.

    Attributes:
        spec: The job.
        program: The whole program.
        variants: Every node the order search chose from; ``tour`` indexes it.
        tour: The chosen order (nodes in the order sprayed), its cycle, exact or heuristic.
        plans: The feasible plans of each stroke.
        speeds: Each stroke's TCP speed, m/s (as sprayed).
        searches: How many times the order was searched (once, plus once per motion that
            turned out longer than its bound or refused).
        refused: The motions refused on the way, one line each.
        sweep: The stroke sweep's report (strokes planned now, found in the cache).
        wall_s: Seconds of planning (strokes, order, transitions).
    """

    spec: JobSpec
    program: JobProgram
    variants: list[Variant]
    tour: Tour
    plans: list[list[StrokePlan]]
    speeds: list[float]
    searches: int
    refused: list[str] = field(default_factory=list)
    sweep: Any = None
    wall_s: float = 0.0


def plan_job(spec: JobSpec, out: str | Path, engine: Any = None, progress: Any = None) -> JobPlan:
    """Plan the job (strokes cached under ``out/strokes``; nothing else written).

    Raises:
        JobError: A stroke that cannot be planned or cannot keep the asked speed, or a stroke
            that no checked motion joins to the others (the message names the strokes and the
            bodies or joint).
    """
    from ..scene import Scene

    began = time.perf_counter()
    scene = Scene.from_dict(copy.deepcopy(spec.scene), spec.scene_file)
    dual = scene.dual_arm
    limits = JointLimits(dual)
    plans, report = plan_strokes(spec, limits, Path(out), engine, progress)
    collision = scene.problem.collision
    lengths = [s.length for s in spec.strokes]
    where = [f"{spec.file}: stroke {s.index} ({s.name})" for s in spec.strokes]
    speed = speeds(plans, lengths, spec.tcp_speed, where)
    prismatic = np.concatenate([dual.chain.workpiece.prismatic, dual.chain.tool.prismatic])
    plans = align_turns(plans, limits, prismatic)
    nodes = [
        v
        for k, ps in enumerate(plans)
        for v in variants(ps, lengths[k], speed[k], dual.joints, spec.direction == "free")
    ]
    search = _Search(spec, dual, limits, collision, nodes)
    tour, searches = search.run()
    program = search.program(tour)
    _check_strokes(program, limits, collision, spec)
    chosen = {nodes[n].stroke: nodes[n] for n in tour.nodes}
    return JobPlan(
        spec=spec,
        program=program,
        variants=nodes,
        tour=tour,
        plans=plans,
        speeds=[lengths[k] / chosen[k].duration for k in range(len(lengths))],
        searches=searches,
        refused=search.refused,
        sweep=report,
        wall_s=time.perf_counter() - began,
    )


class _Search:
    """The lazy order search of the module docstring."""

    def __init__(
        self, spec: JobSpec, dual: Any, limits: JointLimits, collision: Any, nodes: list[Variant]
    ) -> None:
        self.spec, self.limits, self.collision, self.nodes = spec, limits, collision, nodes
        self.prismatic = np.concatenate([dual.chain.workpiece.prismatic, dual.chain.tool.prismatic])
        zero = np.zeros(len(dual.joints))
        self.home_start = [
            State(rest_configuration(dual, None, None, v.begin.p), zero, zero) for v in nodes
        ]
        self.home_end = [
            State(rest_configuration(dual, None, None, v.end.p), zero, zero) for v in nodes
        ]
        self.group = np.array([v.stroke for v in nodes])
        self.dur = np.array([v.duration for v in nodes])
        self.up = np.array(
            [
                duration(h, v.begin, limits, "flying")
                for h, v in zip(self.home_start, nodes, strict=True)
            ]
        )
        self.out = np.array(
            [
                duration(v.end, h, limits, "flying")
                for h, v in zip(self.home_end, nodes, strict=True)
            ]
        )
        n = len(nodes)
        self.cost = np.full((n, n), math.inf)
        for a in range(n):
            for b in range(n):
                if self.group[a] != self.group[b]:
                    self.cost[a, b] = duration(
                        nodes[a].end, nodes[b].begin, limits, spec.transitions
                    )
        #: Motions made: key ("up", n) / ("out", n) / (a, b) -> Motion.
        self.made: dict[Any, Motion] = {}
        self.refused: list[str] = []

    def _name(self, n: int) -> str:
        v = self.nodes[n]
        stroke = self.spec.strokes[v.stroke]
        return f"stroke {stroke.index} ({stroke.name}{', backwards' if v.backwards else ''})"

    def _make(self, key: Any) -> bool:
        """Make one motion of the tour; False where its cost changed (longer, or refused)."""
        if key in self.made:
            return True
        kind, a, b = key
        if kind == "up":
            start, end, what, bound = (
                self.home_start[a],
                self.nodes[a].begin,
                (f"run-up into {self._name(a)}"),
                self.up[a],
            )
            motion_kind = "flying"
        elif kind == "out":
            start, end, what, bound = (
                self.nodes[a].end,
                self.home_end[a],
                (f"run-out from {self._name(a)}"),
                self.out[a],
            )
            motion_kind = "flying"
        else:
            start, end, bound = self.nodes[a].end, self.nodes[b].begin, self.cost[a, b]
            what = f"transition from {self._name(a)} to {self._name(b)}"
            motion_kind = self.spec.transitions
        try:
            made = checked(start, end, self.limits, motion_kind, self.collision, what)
        except Refused as exc:
            self.refused.append(str(exc))
            self._set(kind, a, b, math.inf)
            return False
        self.made[key] = made
        if made.duration > bound * (1 + 1e-9) + 1e-12:
            self._set(kind, a, b, made.duration)
            return False
        return True

    def _set(self, kind: str, a: int, b: int, value: float) -> None:
        if kind == "up":
            self.up[a] = value
        elif kind == "out":
            self.out[a] = value
        else:
            self.cost[a, b] = value

    def _keys(self, tour: Tour) -> list[Any]:
        nodes = tour.nodes
        return (
            [("up", nodes[0], None)]
            + [("move", a, b) for a, b in itertools.pairwise(nodes)]
            + [("out", nodes[-1], None)]
        )

    def run(self) -> tuple[Tour, int]:
        searches = 0
        while True:
            tour = best_tour(self.group, self.up, self.dur, self.out, self.cost, self.spec.order)
            searches += 1
            if not math.isfinite(tour.cycle):
                raise JobError(f"{self.spec.file}: {self._impossible()}")
            if all([self._make(key) for key in self._keys(tour)]):
                return tour, searches

    def _impossible(self) -> str:
        if self.refused:
            return (
                f"no order of the strokes can be joined by checked motions: {self.refused[-1]}"
                f"{f' ({len(self.refused)} motions refused)' if len(self.refused) > 1 else ''}"
            )
        return (
            "ruckig finds no motion that joins the strokes (a stroke's end state cannot be reached)"
        )

    def program(self, tour: Tour) -> JobProgram:
        phases: list[Phase] = []
        t = 0.0
        for key in self._keys(tour):
            kind, a, b = key
            made = self.made[key]
            label = {"up": "run-up", "out": "run-out", "move": "transition"}[kind]
            stroke = self.nodes[b if kind == "move" else a].stroke
            phases.append(Phase(label, stroke, t, made.motion, made.clearance, made.vias))
            t += made.duration
            if kind != "out":
                node = self.nodes[b if kind == "move" else a]
                phases.append(Phase("stroke", node.stroke, t, node.motion))
                t += node.duration
        return JobProgram(
            joints=self.nodes[0].motion.joints,
            prismatic=self.prismatic,
            limits=self.limits,
            phases=phases,
        )


def _check_strokes(program: JobProgram, limits: JointLimits, collision: Any, spec: JobSpec) -> None:
    """Each stroke phase within its limits (exact) and, with collision checking, at least the
    clearance apart on samples as fine as the transitions' (recorded on the phase; the plan
    itself was checked on ten times its path points)."""
    ratios = program.limit_ratios()
    for k, (phase, lim) in enumerate(zip(program.phases, ratios, strict=True)):
        if not lim.within:
            raise JobError(
                f"{spec.file}: the {phase.kind} of stroke {phase.stroke} breaks a limit "
                f"(velocity {lim.velocity:.4f}, acceleration {lim.acceleration:.4f}, jerk "
                f"{lim.jerk:.4f} of the limits, position excess {lim.position_excess:.3g})"
            )
        if phase.tool_on and collision is not None:
            worst = closest(phase, collision, float(limits.v.max()))
            if worst.distance < collision.clearance:  # between the plan's own check points
                a, b = collision.pair_names(worst.pair)
                raise JobError(
                    f"{spec.file}: stroke {phase.stroke} ({spec.strokes[phase.stroke].name}) "
                    f"brings {a} and {b} {1e3 * worst.distance:.3f} mm apart between its checked "
                    f"points (clearance {1e3 * collision.clearance:g} mm): raise [problem] "
                    "degree or the path's point count"
                )
            program.phases[k] = Phase(
                phase.kind, phase.stroke, phase.start, phase.motion, worst.distance, 0
            )
