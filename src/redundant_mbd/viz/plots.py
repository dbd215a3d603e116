"""PNG plots of a result (matplotlib, headless): joint profiles against their limits, the Cartesian
error along the path, the path itself, the solver history and the program's whole cycle."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import InputError
from ..problem import MinTimeProblem
from ..program import Program
from ..trajectory import Trajectory
from ..verification import dense_grid


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise InputError("plots need matplotlib: pip install 'redundant_mbd[plots]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_result(doc: dict[str, Any], problem: MinTimeProblem, out_dir: str | Path) -> list[Path]:
    """Write ``joints.png``, ``error.png``, ``path.png``, ``history.png``, with collision
    checking ``clearance.png``, and ``program.png`` (:func:`plot_program` of the plan's program
    at the largest speed scale <= 1 its limits allow) to ``out_dir``.

    Args:
        doc: A result document (:func:`redundant_mbd.results.read_result`).
        problem: The result's problem (from its scene).
        out_dir: Folder to write to (created if missing).

    Returns:
        The files written.
    """
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    traj = Trajectory.from_result(doc)
    theta0 = np.asarray(doc["theta0"], dtype=float)
    files = [
        _plot_joints(plt, problem, traj, out / "joints.png"),
        _plot_error(plt, problem, theta0, traj.theta, out / "error.png"),
        _plot_path(plt, problem, theta0, traj.theta, out / "path.png"),
        _plot_history(plt, problem, doc.get("history") or {}, out / "history.png"),
    ]
    if problem.collision is not None:
        files.append(_plot_clearance(plt, problem, traj.theta, out / "clearance.png"))
    from ..program import fastest_program

    program = fastest_program(doc, problem.dual_arm)
    if program is not None:
        files.append(plot_program(program, out / "program.png"))
    return files


def _plot_joints(plt: Any, problem: MinTimeProblem, traj: Trajectory, file: Path) -> Path:
    """Joint positions, velocities and accelerations against their limits."""
    t = traj.times(max(200.0, 500.0 / traj.duration))
    q, qd, qdd = traj.sample(t)
    dual = problem.dual_arm
    names = dual.joint_names
    limits = [
        (dual.lower, dual.upper, "position (rad)"),
        (-dual.velocity_limits, dual.velocity_limits, "velocity (rad/s)"),
        (-dual.acceleration_limits, dual.acceleration_limits, "acceleration (rad/s²)"),
    ]
    fig, axes = plt.subplots(
        3, len(names), figsize=(3.0 * len(names), 7.5), sharex=True, squeeze=False
    )
    for row, (values, (lo, hi, label)) in enumerate(zip((q, qd, qdd), limits, strict=True)):
        for j, name in enumerate(names):
            ax = axes[row, j]
            ax.plot(t, values[:, j], color="C0")
            peak = np.max(np.maximum(values[:, j] / hi[j], values[:, j] / lo[j]))
            style = {"color": "C3" if peak > 0.999 else "0.5", "ls": "--", "lw": 1.0}
            if row > 0 or np.ptp(values[:, j]) > 0.05 * (hi[j] - lo[j]):
                ax.axhline(hi[j], **style)
                ax.axhline(lo[j], **style)
            if row == 0:
                ax.set_title(name, fontsize=9)
            if j == 0:
                ax.set_ylabel(label)
            if row == 2:
                ax.set_xlabel("t (s)")
    fig.suptitle(f"joint profiles at t_f = {traj.duration:.3f} s (red dashes: active limit)")
    fig.tight_layout()
    fig.savefig(file, dpi=90)
    plt.close(fig)
    return file


def _plot_error(
    plt: Any, problem: MinTimeProblem, theta0: np.ndarray, theta: np.ndarray, file: Path
) -> Path:
    """The Cartesian error along the path, initial guess and answer."""
    s = problem.path.s
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(s, 1e3 * problem.tracking_errors(theta0), color="0.5", label="initial guess")
    ax.plot(s, 1e3 * problem.tracking_errors(theta), color="C0", label="optimised")
    ax.axhline(1e3 * problem.tolerance, color="C3", ls="--", label="tolerance")
    ax.set_xlabel("path parameter s")
    ax.set_ylabel("Cartesian error (mm)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(file, dpi=90)
    plt.close(fig)
    return file


def _plot_path(
    plt: Any, problem: MinTimeProblem, theta0: np.ndarray, theta: np.ndarray, file: Path
) -> Path:
    """The path in the workpiece frame, desired, initial guess and answer."""
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(
        problem.desired[:, 0], problem.desired[:, 1], color="k", lw=3, alpha=0.3, label="desired"
    )
    for coeffs, label, color in ((theta0, "initial guess", "0.5"), (theta, "optimised", "C0")):
        pts = problem.relative_positions(coeffs)
        ax.plot(pts[:, 0], pts[:, 1], color=color, lw=1, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m), workpiece TCP frame")
    ax.set_ylabel("y (m)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(file, dpi=90)
    plt.close(fig)
    return file


def _plot_history(plt: Any, problem: MinTimeProblem, history: dict[str, Any], file: Path) -> Path:
    """The solver's history: t_f, the error and MBD's penalty weight or SCP's trust radius."""
    hist = {k: np.asarray(v, dtype=float) for k, v in history.items() if v}
    # MBD records its penalty weight per step, SCP its trust radius per subproblem.
    third, third_label = (
        ("penalty_weight", "λ")
        if "penalty_weight" in hist
        else (
            "trust_radius",
            "trust radius (rad)",
        )
    )
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    if "duration" in hist:
        steps = np.arange(1, len(hist["duration"]) + 1)
        axes[0].plot(steps, hist["duration"], label="iterate")
        if "best_duration" in hist:
            axes[0].plot(steps, hist["best_duration"], label="best feasible")
        axes[0].legend()
        if "max_error" in hist:
            axes[1].plot(steps, 1e3 * hist["max_error"])
        axes[1].axhline(1e3 * problem.tolerance, color="C3", ls="--")
        if third in hist:
            axes[2].plot(steps, hist[third])
            if third == "trust_radius":
                axes[2].set_yscale("log")
    axes[0].set_ylabel("t_f (s)")
    axes[1].set_ylabel("E (mm)")
    axes[2].set_ylabel(third_label)
    axes[2].set_xlabel("MBD step" if third == "penalty_weight" else "iteration")
    fig.tight_layout()
    fig.savefig(file, dpi=90)
    plt.close(fig)
    return file


def plot_program(program: Program, file: str | Path) -> Path:
    """Each joint's q, qd, qdd and jerk over the whole cycle (run-up, process, run-out), with
    the phase boundaries and the limits; written to ``file``."""
    plt = _pyplot()
    file = Path(file)
    t = program.times(max(1000.0, 2000.0 / program.cycle_time))
    q, qd, qdd = program.evaluate(t)
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]  # mean jerk of each interval
    t_mid = 0.5 * (t[1:] + t[:-1])
    names = [f"{j.arm}/{j.name}" for j in program.joints]
    rows = [
        (t, q, program.lower, program.upper, "position"),
        (t, qd, -program.velocity_limits, program.velocity_limits, "velocity"),
        (t, qdd, -program.acceleration_limits, program.acceleration_limits, "acceleration"),
        (t_mid, jerk, -program.jerk_limits, program.jerk_limits, "jerk"),
    ]
    fig, axes = plt.subplots(
        4, len(names), figsize=(3.0 * len(names), 9.0), sharex=True, squeeze=False
    )
    edges = program.boundaries
    for r, (x, values, lo, hi, label) in enumerate(rows):
        for j, name in enumerate(names):
            ax = axes[r, j]
            ax.axvspan(edges[1], edges[2], color="C2", alpha=0.12, lw=0)  # the tool is on
            ax.plot(x, values[:, j], color="C0", lw=1.0)
            if r > 0 or np.ptp(values[:, j]) > 0.05 * (hi[j] - lo[j]):
                for bound in (lo[j], hi[j]):
                    ax.axhline(bound, color="C3", ls="--", lw=0.8)
            for edge in edges[1:3]:
                ax.axvline(edge, color="0.4", lw=0.8)
            if r == 0:
                ax.set_title(name, fontsize=9)
            if j == 0:
                unit = "rad" + ("" if r == 0 else f"/s{'' if r == 1 else '²³'[r - 2]}")
                ax.set_ylabel(f"{label} ({unit})")
            if r == 3:
                ax.set_xlabel("t (s)")
    up, proc, out = program.run_up_duration, program.process_duration, program.run_out_duration
    scale = "" if program.speed_scale == 1.0 else f", speed scale {program.speed_scale:.3g}"
    fig.suptitle(
        f"program: run-up {up:.3f} s, process {proc:.3f} s (green: tool on{scale}), run-out "
        f"{out:.3f} s, cycle {program.cycle_time:.3f} s (red dashes: limits)"
    )
    fig.tight_layout()
    fig.savefig(file, dpi=90)
    plt.close(fig)
    return file


def _plot_clearance(plt: Any, problem: MinTimeProblem, theta: np.ndarray, file: Path) -> Path:
    """The distance of the closest checked pairs along s (ten times the path points), with the
    required clearance."""
    model = problem.collision
    assert model is not None
    s = dense_grid(problem.n_points)
    q = (theta @ problem.basis.evaluate(s, 0).T).T
    rot, pos = model.body_placements(model.joint_placements(q))
    floor = model.pair_bounds(q).min(axis=0)  # (P,): no pair comes closer
    curves: dict[int, np.ndarray] = {}
    for p in np.argsort(floor):  # the five closest pairs, exactly: stop when no other can be
        fifth = sorted(c.min() for c in curves.values())[4] if len(curves) >= 5 else np.inf
        if floor[p] > fifth:
            break
        curves[p] = np.array([model.pair_distance(p, rot[k], pos[k]) for k in range(len(s))])
    closest = sorted(curves, key=lambda p: curves[p].min())[:5]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for p in closest:
        ax.plot(s, 1e3 * curves[p], label=" - ".join(model.pair_names(p)), lw=1.2)
    ax.axhline(1e3 * model.clearance, color="C3", ls="--", label="clearance")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("path parameter s")
    ax.set_ylabel("distance (mm)")
    ax.set_title("the closest pairs of bodies (convex hulls)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(file, dpi=90)
    plt.close(fig)
    return file


#: Colours of a job's phase kinds in its timeline.
JOB_COLOURS = {"run-up": "0.55", "stroke": "C2", "transition": "C0", "run-out": "0.55"}


def plot_job(program: Any, file: str | Path) -> Path:
    """A job's timeline (:class:`~redundant_mbd.job.JobProgram`): its phases as bars (strokes
    green, labelled with their index; transitions blue), and under it every joint's velocity
    and acceleration as a share of its limit, with the tool-on intervals shaded; written to
    ``file``."""
    plt = _pyplot()
    file = Path(file)
    t = program.times(max(1000.0, 4000.0 / program.cycle_time))
    _, qd, qdd = program.evaluate(t)
    lim = program.limits
    fig, axes = plt.subplots(
        3, 1, figsize=(12.0, 6.5), sharex=True, gridspec_kw={"height_ratios": [1, 3, 3]}
    )
    bar = axes[0]
    for phase in program.phases:
        bar.barh(
            0,
            phase.duration,
            left=phase.start,
            color=JOB_COLOURS[phase.kind],
            edgecolor="white",
            height=0.8,
        )
        if phase.kind == "stroke":
            bar.text(
                phase.start + 0.5 * phase.duration,
                0,
                str(phase.stroke),
                ha="center",
                va="center",
                fontsize=8,
                color="white",
            )
    bar.set_yticks([])
    bar.set_ylabel("phases")
    for ax, values, limit, label in (
        (axes[1], qd, lim.v, "|velocity| / limit"),
        (axes[2], qdd, lim.a, "|acceleration| / limit"),
    ):
        for a, b in program.tool_intervals():
            ax.axvspan(a, b, color="C2", alpha=0.15, lw=0)
        ax.plot(t, np.abs(values) / limit, lw=0.7)
        ax.axhline(1.0, color="C3", ls="--", lw=0.8)
        ax.set_ylim(0, 1.08)
        ax.set_ylabel(label)
    axes[2].set_xlabel("t (s)")
    share = 100 * program.tool_on_time / program.cycle_time
    fig.suptitle(
        f"job: cycle {program.cycle_time:.3f} s; strokes {program.kind_time('stroke'):.3f} s "
        f"(green, tool on {share:.0f} %), transitions {program.kind_time('transition'):.3f} s "
        f"(blue), run-up + run-out "
        f"{program.kind_time('run-up') + program.kind_time('run-out'):.3f} s (grey)"
    )
    fig.tight_layout()
    fig.savefig(file, dpi=90)
    plt.close(fig)
    return file
