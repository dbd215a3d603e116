"""Every stroke of a job planned (:func:`plan_strokes`), and the ways each can be sprayed
(:func:`variants`): from each start the scene solved feasibly, forwards or backwards, at the TCP
speed the job asks for.

The strokes are the jobs of a sweep (:func:`~redundant_mbd.sweep.path_sweep`): planned with the
library's default method in worker processes or on Ray, one record per stroke under
``DIR/strokes/jobs``, its id a hash of the scene with the stroke's points, so a rerun re-plans only
the strokes that changed.

A plan moves at constant path speed ``1 / t_f`` through the stroke's points, which the raster
spaces evenly in arc length: constant path speed is then constant TCP speed, ``length / T`` for a
stroke that lasts ``T`` (a stroke file with uneven spacing varies the speed by its spacing
spread, which ``job.json`` reports). Backwards is the same plan in reverse time,
``q_back(s) = q(1 - s)``: it traces the same points in the other order with the same tolerance,
clearance and limits (velocity and jerk change sign, acceleration does not), so it is exact and
costs no solve. Slowing a plan from ``t_f`` to ``T >= t_f`` keeps its geometry and scales its
velocities by ``t_f / T``, accelerations by its square and jerks by its cube: a stroke keeps its
limits at any speed below its own largest.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from math import comb
from pathlib import Path
from typing import Any

import numpy as np

from ..program.build import JointLimits, stretch_factor
from ..program.detour import State
from ..trajectory import Trajectory
from .spec import JobError, JobSpec

#: Uniform speeds are rounded down to this (m/s): a recipe value, not a float's last digits.
SPEED_QUANTUM = 1e-4


@dataclass(frozen=True)
class StrokePlan:
    """One feasible plan of a stroke (one start of the scene).

    Attributes:
        stroke: The stroke's index in the job.
        start: The scene start it came from.
        theta: Monomial coefficients, (n_joints, d), forwards.
        t_f: The plan's duration, s.
        fastest: The shortest duration that keeps every limit on the whole polynomial
            (``t_f`` stretched where it passes a limit between the path points), s.
        clearance: The plan's verified smallest clearance, m (None without ``[collision]``).
        turns: Whole turns added to each joint (:func:`align_turns`), None before.
    """

    stroke: int
    start: int
    theta: np.ndarray
    t_f: float
    fastest: float
    clearance: float | None
    turns: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Variant:
    """A stroke as the program sprays it: one plan, a direction, a duration.

    Attributes:
        plan: The plan.
        backwards: Sprayed from its last point to its first.
        duration: How long the tool is on, s (>= ``plan.fastest``).
        motion: The stroke as a trajectory of that duration, in the direction sprayed.
        begin, end: Its state (q, qd, qdd) where the tool goes on and off.
    """

    plan: StrokePlan
    backwards: bool
    duration: float
    motion: Trajectory
    begin: State
    end: State

    @property
    def stroke(self) -> int:
        return self.plan.stroke


def plan_strokes(
    spec: JobSpec, limits: JointLimits, out: Path, engine: Any = None, progress: Any = None
) -> tuple[list[list[StrokePlan]], Any]:
    """Plan every stroke (cached under ``out/strokes``): the feasible plans of each (their
    shortest durations under ``limits``, the scene's), and the sweep's report.

    Raises:
        JobError: A stroke with no feasible start (out of reach, or its plan failed: the
            record's reason).
    """
    from ..sweep import DEFAULT, path_sweep, run_sweep
    from ..sweep.outputs import read_records

    sweep = path_sweep(
        spec.file, spec.scene_file, spec.scene, DEFAULT, [str(s.file) for s in spec.strokes]
    )
    report = run_sweep(sweep, out / "strokes", engine, progress=progress)
    records = read_records(sweep, out / "strokes")
    plans: list[list[StrokePlan]] = []
    for stroke, job in zip(spec.strokes, sweep.jobs, strict=True):
        record = records.get(job.id)
        where = f"{spec.file}: stroke {stroke.index} ({stroke.name})"
        if record is None:
            raise JobError(f"{where}: not planned (the run was interrupted)")
        if record["status"] != "ok":
            raise JobError(f"{where}: its plan failed: {record['reason']}")
        found = []
        for entry in record["starts"]:
            doc = entry["result"]
            if not doc["feasible"]:
                continue
            theta = np.asarray(doc["theta"], dtype=float)
            t_f = float(doc["t_f"])
            fastest = t_f * stretch_factor(theta, t_f, limits, 1.0, strict=False)
            found.append(
                StrokePlan(
                    stroke.index, int(entry["start"]), theta, t_f, fastest, doc.get("min_clearance")
                )
            )
        if not found:
            errors = [e["result"]["max_error"] for e in record["starts"]]
            best = (
                f"; the best start misses the path by {1e3 * min(errors):.3g} mm" if errors else ""
            )
            raise JobError(
                f"{where}: no start of the scene plans it feasibly (out of reach, or closer than "
                f"the clearance){best}"
            )
        plans.append(found)
    return plans, report


def reversed_theta(theta: np.ndarray) -> np.ndarray:
    """Coefficients of ``q(1 - s)`` from those of ``q(s)``, (n, d), in the monomial basis's
    column order (:class:`~redundant_mbd.basis.MonomialBasis` ``powers``): the coefficient of
    ``s^m`` is ``(-1)^m sum_{k >= m} C(k, m) c_k``."""
    from ..basis import MonomialBasis

    powers = MonomialBasis(theta.shape[1] - 1).powers
    flip = np.array(
        [[(-1) ** int(m) * comb(int(k), int(m)) if k >= m else 0 for m in powers] for k in powers],
        dtype=float,
    )
    return theta @ flip


def align_turns(
    plans: list[list[StrokePlan]], limits: JointLimits, prismatic: np.ndarray
) -> list[list[StrokePlan]]:
    """Every plan with each revolute joint turned by the whole number of turns (2 pi) that
    brings its middle configuration nearest the first plan's, within its position limits.

    A revolute joint at ``q + 2 pi k`` places every body exactly as at ``q``: the path, the
    clearance and every rate are the same, and only the motions between strokes change. Arms
    with joint ranges of several turns (a UR5's wrists: +-2 pi) otherwise meet plans that wind
    a wrist by a whole turn from one stroke to the next, and a transition that unwinds it."""
    from ..basis import MonomialBasis, poly_range

    reference = _middle(plans[0][0].theta)
    constant = int(np.flatnonzero(MonomialBasis(plans[0][0].theta.shape[1] - 1).powers == 0)[0])
    out = []
    for stroke in plans:
        turned = []
        for plan in stroke:
            lo, hi = poly_range(plan.theta, 0)
            middle = _middle(plan.theta)
            shift = np.zeros(len(middle))
            for j in np.flatnonzero(~np.asarray(prismatic, dtype=bool)):
                ks = np.arange(-3, 4)
                fits = (lo[j] + 2 * np.pi * ks >= limits.lower[j]) & (
                    hi[j] + 2 * np.pi * ks <= limits.upper[j]
                )
                if fits.any():
                    gap = np.abs(middle[j] + 2 * np.pi * ks - reference[j])
                    shift[j] = 2 * np.pi * ks[fits][np.argmin(gap[fits])]
            theta = plan.theta.copy()
            theta[:, constant] += shift
            turned.append(replace(plan, theta=theta, turns=tuple(shift / (2 * np.pi))))
        out.append(turned)
    return out


def _middle(theta: np.ndarray) -> np.ndarray:
    from ..basis import MonomialBasis

    return (MonomialBasis(theta.shape[1] - 1).evaluate(np.array([0.5])) @ theta.T)[0]


def speeds(
    plans: list[list[StrokePlan]], lengths: list[float], tcp_speed: Any, where: list[str]
) -> list[float | None]:
    """The TCP speed (m/s) of each stroke, or None for "as fast as each plan allows"
    (``max``): one speed for all (``uniform``: the slowest stroke's largest, rounded down to
    :data:`SPEED_QUANTUM`), or the given one.

    Raises:
        JobError: A given speed that a stroke cannot keep (it names the stroke and its largest).
    """
    fastest = [max(L / p.fastest for p in ps) for L, ps in zip(lengths, plans, strict=True)]
    if tcp_speed == "max":
        return [None] * len(plans)
    if tcp_speed == "uniform":
        common = np.floor(min(fastest) / SPEED_QUANTUM) * SPEED_QUANTUM
        return [float(common)] * len(plans)
    for k, top in enumerate(fastest):
        if tcp_speed > top:
            raise JobError(
                f"{where[k]}: cannot keep tcp_speed {tcp_speed:g} m/s: its largest is "
                f"{top:.4g} m/s (every stroke's: {', '.join(f'{v:.4g}' for v in fastest)})"
            )
    return [float(tcp_speed)] * len(plans)


def variants(
    plans: list[StrokePlan], length: float, speed: float | None, joints: Any, backwards: bool
) -> list[Variant]:
    """The ways to spray one stroke: each plan that can keep ``speed`` (None: each at its own
    largest), forwards and, with ``backwards``, in reverse."""
    out = []
    for plan in plans:
        duration = plan.fastest if speed is None else length / speed
        if duration < plan.fastest * (1 - 1e-12):
            continue  # this start's plan is slower than the speed asked for
        duration = max(duration, plan.fastest)
        for back in (False, True) if backwards else (False,):
            theta = reversed_theta(plan.theta) if back else plan.theta
            motion = Trajectory(theta, duration, joints)
            q, qd, qdd = motion.sample(np.array([0.0, duration]))
            out.append(
                Variant(
                    plan,
                    back,
                    duration,
                    motion,
                    State(q[0], qd[0], qdd[0]),
                    State(q[1], qd[1], qdd[1]),
                )
            )
    return out
