"""The solve table: each start's theta0 and answer, what an answer misses, the cycle columns."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .common import clearance_of

if TYPE_CHECKING:
    from ..solvers.solution import Solution


def missed(ver: Any) -> str:
    """A verification's shortfalls in one cell, or ``-`` when it is feasible."""
    if ver is None:
        return "-"
    return "; ".join(str(s) for s in ver.shortfalls()) or "-"


@dataclass(frozen=True)
class _Column:
    """One column of the solve table: numbers (mean and std under them) or yes/NO flags (a count)."""

    name: str
    values: list[Any]
    digits: int = 3
    label: bool = False  # the first column: its summary cells say Avg / Std

    def cell(self, value: Any) -> str:
        if isinstance(value, (bool, np.bool_)):
            return "yes" if value else "NO"
        if isinstance(value, float) and math.isnan(value):
            return "-"
        return value if isinstance(value, str) else f"{value:.{self.digits}f}"

    def summary(self, which: str) -> str:
        if isinstance(self.values[0], str):
            return which if self.label else ""
        if isinstance(self.values[0], (bool, np.bool_)):
            return f"{sum(self.values)}/{len(self.values)}" if which == "Avg" else ""
        stat = np.mean if which == "Avg" else np.std
        return self.cell(float(stat(np.asarray(self.values, dtype=float))))


def solve_table(rows: list[tuple[str, Solution, Path, str]], problem: Any, wall: float) -> str:
    """The solve table: each start's theta0 (its error and whether it met the tolerances) and its
    answer; with several starts, their mean and spread and the t_f reduction over the starts whose
    theta0 was feasible (a reduction from an infeasible start is no reduction)."""
    from ..program import fastest_program

    results = [r for _, r, _, _ in rows]
    initial = [problem.verify(r.theta0) for r in results]  # float64, like every answer
    programs = [fastest_program(r, problem) for r in results]  # with its collision check
    cycles = [
        (math.nan, math.nan, math.nan)
        if p is None
        else (p.cycle_time, p.speed_scale, math.nan if p.tcp_speed is None else p.tcp_speed)
        for p in programs
    ]
    angles = problem.angle_tolerance is not None  # an orientation task
    labels = [label for label, _, _, _ in rows]
    first = "phi (rad)" if max(map(len, labels)) <= 9 else "tool rpy (rad)"
    columns = [
        _Column(first, labels, label=True),
        _Column("theta0 from", [branch for _, _, _, branch in rows]),
        _Column("initial t_f (s)", [v.duration for v in initial]),
        _Column("initial error (mm)", [1e3 * v.max_error for v in initial], 2),
        *(
            [_Column("initial angle (deg)", [np.degrees(v.max_angle_error) for v in initial], 2)]
            if angles
            else []
        ),
        _Column("initial ok", [v.feasible for v in initial]),
        _Column("optimized t_f (s)", [r.duration for r in results]),
        _Column("max error (mm)", [1e3 * r.max_error for r in results], 2),
        *(
            [
                _Column(
                    "max angle (deg)",
                    [np.degrees(r.verification.max_angle_error) for r in results],
                    2,
                )
            ]
            if angles
            else []
        ),
        *(
            [
                _Column("initial clearance (mm)", [1e3 * clearance_of(v) for v in initial], 1),
                _Column("clearance (mm)", [1e3 * clearance_of(r.verification) for r in results], 1),
            ]
            if problem.collision is not None
            else []
        ),
        _Column("feasible", [r.feasible for r in results]),
        _Column("missed", [missed(r.verification) for r in results]),
        _Column("cycle (s)", [c[0] for c in cycles]),
        _Column("speed scale", [c[1] for c in cycles]),
        _Column("tool speed (m/s)", [c[2] for c in cycles]),
        _Column("runtime (s)", [r.runtime_s for r in results], 2),
    ]
    widths = [max(len(c.name), *(len(c.cell(v)) for v in c.values)) for c in columns]

    def line(cells: list[str], last: str = "") -> str:
        text = "  ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True))
        return f"{text}  {last}".rstrip()

    header = line([c.name for c in columns], "result")
    lines = [header, "-" * len(header)]
    for k, (_, _, out, _) in enumerate(rows):
        lines.append(line([c.cell(c.values[k]) for c in columns], str(out)))
    if len(rows) == 1:
        return "\n".join([*lines, _objective_note(problem), _CYCLE_NOTE])
    lines.append("-" * len(header))
    lines += [line([c.summary(which) for c in columns]) for which in ("Avg", "Std")]
    tolerances = f"tolerance {1e3 * problem.tolerance:g} mm" + (
        f", {np.degrees(problem.angle_tolerance):.3g} deg" if angles else ""
    )
    if problem.collision is not None:
        tolerances += f", clearance {1e3 * problem.collision.clearance:g} mm"
    ok = [k for k, v in enumerate(initial) if v.feasible]
    if ok:
        before = np.mean([initial[k].duration for k in ok])
        after = np.mean([results[k].duration for k in ok])
        over = (
            "every start"
            if len(ok) == len(rows)
            else f"the {len(ok)} of {len(rows)} starts whose theta0 met the tolerances"
        )
        lines.append(
            f"mean t_f reduction: {100 * (1 - after / before):.1f} % over {over} ({tolerances})"
        )
    else:
        lines.append(
            f"mean t_f reduction: none to report: no start's theta0 met the tolerances ({tolerances})"
        )
    lines.append(
        f"all starts solved in {wall:.2f} s of wall time (runtime column: each start's own "
        "solve time, or its share of a batched one)"
    )
    lines += [_objective_note(problem), _CYCLE_NOTE]
    return "\n".join(lines)


def _objective_note(problem: Any) -> str:
    """What the plans minimised, and how to ask for the other objective."""
    if problem.objective == "cycle":
        return (
            "objective: cycle (run-up + t_f + run-out from the homes; the plans run at their own "
            "speed); --objective t_f solves the paper's problem"
        )
    return (
        "objective: t_f (the paper's problem); the default, cycle, minimises run-up + t_f + run-out"
    )


#: What the cycle columns of the solve table mean.
_CYCLE_NOTE = (
    "cycle: run-up from rest + process + run-out to rest of `redundant-mbd program` (homes: the "
    "scene's, else the path's ends), at the largest speed scale <= 1 that keeps every limit "
    "(1: the plan runs at its own speed; below 1: solve it for the cycle, the default objective, "
    "for a plan that does); tool speed: along the path while the tool is on"
)
