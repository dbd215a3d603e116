"""PNG plots of a result (matplotlib, headless): joint profiles against their limits, the Cartesian
error along the path, the path itself and the solver history."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import InputError
from ..problem import MinTimeProblem
from ..trajectory import Trajectory


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise InputError("plots need matplotlib: pip install 'redundant_mbd[plots]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_result(doc: dict[str, Any], problem: MinTimeProblem, out_dir: str | Path) -> list[Path]:
    """Write ``joints.png``, ``error.png``, ``path.png`` and ``history.png`` to ``out_dir``.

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
    dual = problem.dual_arm
    traj = Trajectory.from_result(doc)
    theta0 = np.asarray(doc["theta0"], dtype=float)
    files = []

    # Joint positions, velocities and accelerations against their limits.
    t = traj.times(max(200.0, 500.0 / traj.duration))
    q, qd, qdd = traj.sample(t)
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
    files.append(out / "joints.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)

    # Cartesian error along the path, initial vs optimised.
    s = problem.path.s
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(s, 1e3 * problem.tracking_errors(theta0), color="0.5", label="initial guess")
    ax.plot(s, 1e3 * problem.tracking_errors(traj.theta), color="C0", label="optimised")
    ax.axhline(1e3 * problem.tolerance, color="C3", ls="--", label="tolerance")
    ax.set_xlabel("path parameter s")
    ax.set_ylabel("Cartesian error (mm)")
    ax.legend()
    fig.tight_layout()
    files.append(out / "error.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)

    # The path in the workpiece frame.
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(
        problem.desired[:, 0], problem.desired[:, 1], color="k", lw=3, alpha=0.3, label="desired"
    )
    for theta, label, color in ((theta0, "initial guess", "0.5"), (traj.theta, "optimised", "C0")):
        pts = problem.relative_positions(theta)
        ax.plot(pts[:, 0], pts[:, 1], color=color, lw=1, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m), workpiece TCP frame")
    ax.set_ylabel("y (m)")
    ax.legend()
    fig.tight_layout()
    files.append(out / "path.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)

    # Solver history.
    hist = doc.get("history") or {}
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    if hist.get("duration"):
        steps = np.arange(1, len(hist["duration"]) + 1)
        axes[0].plot(steps, hist["duration"], label="iterate")
        axes[0].plot(steps, hist["best_duration"], label="best feasible")
        axes[0].legend()
        axes[1].plot(steps, 1e3 * np.asarray(hist["max_error"]))
        axes[1].axhline(1e3 * problem.tolerance, color="C3", ls="--")
        axes[2].plot(steps, hist["penalty_weight"])
    axes[0].set_ylabel("t_f (s)")
    axes[1].set_ylabel("E (mm)")
    axes[2].set_ylabel("λ")
    axes[2].set_xlabel("reverse diffusion step")
    fig.tight_layout()
    files.append(out / "history.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)
    return files
