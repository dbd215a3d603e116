"""What a cell pays: t_f and the cycle time (run-up + process + run-out) of plans made for
``t_f`` and for the cycle.

Per scene and start, the default solver (``scp``) on:
- ``paper``: the paper's problem (objective ``t_f``, no jerk limit, ends at full speed); its
  program runs at the largest speed scale the limits allow (``program --speed-scale auto``);
- ``reachable+jerk``: ``reachable_from_rest`` and ``jerk_limited`` with the default
  ``rest_velocity_fraction`` (0.5), objective ``t_f``;
- ``cycle``: the scene as shipped, whose default objective is the cycle (run-up + t_f +
  run-out minimised; its share 0.8), and other shares (``a=...``).
Every program is built by ``fastest_program`` (the largest speed scale <= 1 at which it keeps
every limit: a ``scale`` of 1 is the plan's own speed), which checks every phase exactly and, with
a ``[collision]`` table, the run-up and run-out against the clearance (``clear``: their smallest
distance); then independently here: the whole cycle sampled at 20 kHz, every velocity and
acceleration within its limit and the jerk (finite differences of the accelerations) within its
limit, and (``[collision]``) the run-up and run-out within the clearance on samples 1 mrad of
joint motion apart. ``tcp m/s``: the tool's speed along the path in the process phase (path length
over its duration; the shipped paths' points are evenly spaced to 3e-6). Build time: median of 5.

Run: ``python benchmarks/program.py [--scenes fanblade,two_ur5_helix_post,panda_ur5_helix]``
(the spatial scenes need the ``robots`` extra). Output: ``benchmarks/results/program.txt``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, machine, median_time
from redundant_mbd import Scene
from redundant_mbd.constants import DEFAULT_SCENE_OBJECTIVE, POSITION_LIMIT_SLACK
from redundant_mbd.program import build_program, fastest_program
from redundant_mbd.solvers.registry import solve

FRACTIONS = (0.5, 0.9)
#: The independent check's sampling rate, Hz, and its slack on the finite-difference jerk (the
#: difference of two samples 50 us apart across a ruckig segment boundary mixes two constant jerks
#: and never exceeds the larger of them; rounding of accelerations of order 10-100 rad/s^2 over
#: 5e-5 s adds about 1e-9 relative).
CHECK_RATE = 20000.0
JERK_SLACK = 1e-6


def variants(name: str) -> list[tuple[str, dict]]:
    out: list[tuple[str, dict]] = [
        ("paper", {"objective": "t_f"}),
        (
            "reachable+jerk",
            {"objective": "t_f", "reachable_from_rest": True, "jerk_limited": True},
        ),
        ("cycle", {}),  # the scene as shipped: the default objective
    ]
    assert DEFAULT_SCENE_OBJECTIVE == "cycle", "the cycle row is the default's"
    out += [
        (f"cycle a={f:g}", {"objective": "cycle", "rest_velocity_fraction": f}) for f in FRACTIONS
    ]
    return out


def independent_check(prog, scene) -> float | None:
    """Every limit on 20 kHz samples of the whole cycle and, with a collision model, the run-up
    and run-out's clearance on samples 1 mrad of joint motion apart; raises if one is broken.
    Returns the smallest distance (m) or None."""
    n = int(prog.cycle_time * CHECK_RATE) + 1
    times = np.linspace(0.0, prog.cycle_time, n)
    _, qd, qdd = prog.evaluate(times)
    v, a, j = prog.velocity_limits, prog.acceleration_limits, prog.jerk_limits
    assert np.all(np.abs(qd) <= v * (1 + 1e-9)), "velocity"
    assert np.all(np.abs(qdd) <= a * (1 + 1e-9)), "acceleration"
    jerk = np.abs(np.diff(qdd, axis=0)) / np.diff(times)[:, None]
    assert np.all(jerk <= j * (1 + JERK_SLACK)), f"jerk {float((jerk / j).max())}"
    q = prog.evaluate(times)[0]
    slack = POSITION_LIMIT_SLACK
    assert np.all(q >= prog.lower - slack) and np.all(q <= prog.upper + slack), "position"
    collision = scene.problem.collision
    if collision is None:
        return None
    low = math.inf
    for t0, t1 in ((0.0, prog.run_up_duration), tuple(prog.boundaries[2:])):
        count = max(2, math.ceil((t1 - t0) * float(v.max()) / 1e-3) + 1)
        qs = prog.evaluate(np.linspace(t0, t1, count))[0]
        low = min(low, float(collision.profile(qs, cap=collision.clearance + 1.0).distance.min()))
    assert low >= collision.clearance, f"clearance {low}"
    return low


def run_scene(name: str, out: list[str]) -> None:
    base = Scene.load(ROOT / "robots" / f"{name}.toml")
    out.append(f"\n{name}: {len(base.starts)} starts, jerk limits = acceleration limits / 0.05 s")
    out.append(
        f"{'variant':<22} {'start':>5} {'t_f (s)':>8} {'scale':>6} {'tcp m/s':>7} {'run-up':>7} "
        f"{'process':>8} {'run-out':>8} {'cycle (s)':>9} {'feasible':>8} {'solve (s)':>9} "
        f"{'program (ms)':>12} {'clear (mm)':>10}"
    )
    summary = []
    for label, options in variants(name):
        scene = dataclasses.replace(base, **options)
        problem = scene.problem
        theta0 = [scene.initial_guess(s).theta0 for s in scene.starts]
        cycles, tfs, scales, walls = [], [], [], []
        for k, th in enumerate(theta0):
            began = time.perf_counter()
            (result,) = solve(
                "scp", problem, th[None], scene.solver, rng=scene.seed, method_settings=scene.scp
            )
            wall = time.perf_counter() - began
            ver = result.verification
            prog = fastest_program(result, scene)
            if prog is None:
                out.append(f"{label:<22} {k:>5} {ver.duration:8.4f}  no program within the limits")
                print(out[-1], flush=True)
                continue
            assert all(lim.within for lim in prog.limit_ratios().values())
            low = independent_check(prog, scene)
            scale = prog.speed_scale
            clear = "" if low is None else f"{1e3 * low:.1f}"
            tcp = problem.path.length / prog.process_duration
            build = median_time(
                lambda r=result, c=scene, s=scale: build_program(r, c, speed_scale=s), 5
            )
            cycles.append(prog.cycle_time)
            tfs.append(ver.duration)
            scales.append(scale)
            walls.append(wall)
            out.append(
                f"{label:<22} {k:>5} {ver.duration:8.4f} {scale:6.3f} {tcp:7.3f} "
                f"{prog.run_up_duration:7.4f} "
                f"{prog.process_duration:8.4f} {prog.run_out_duration:8.4f} "
                f"{prog.cycle_time:9.4f} {ver.feasible!s:>8} {wall:9.1f} {1e3 * build:12.1f} "
                f"{clear:>10}"
            )
            print(out[-1], flush=True)
        if cycles:
            low, high = min(scales), max(scales)
            spread = f"{low:.3f}" if f"{low:.3f}" == f"{high:.3f}" else f"{low:.2f}-{high:.2f}"
            summary.append(
                (
                    label,
                    statistics.mean(tfs),
                    statistics.mean(cycles),
                    spread,
                    len(cycles),
                    statistics.mean(walls),
                )
            )
    out.append("")
    out.append(
        f"{name} means: {'variant':<22} {'t_f (s)':>8} {'cycle (s)':>9} {'scale':>11} "
        f"{'programs':>8} {'solve (s)':>9}"
    )
    for label, tf, cycle, scales, count, solve_s in summary:
        out.append(
            f"{name} means: {label:<22} {tf:8.4f} {cycle:9.4f} {scales:>11} {count:>8} "
            f"{solve_s:9.1f}"
        )


#: First word of the ratios paragraph (docs/program.md renders it).
RATIOS = "ratios:"


def ratios(lines: list[str]) -> list[str]:
    """The comparisons docs/program.md states, from the ``<scene> means:`` lines: each scene's
    mean cycle and t_f of the cycle objective against the paper's plans and against the t_f
    objective with both options, the cycle of alpha 0.5 and 0.9 against 0.8, the solve time
    against the t_f objective's, and the smallest speed scale of the paper's plans."""
    means: dict[str, dict[str, list[str]]] = {}
    for line in lines:
        if " means: " in line and not line.split(" means: ")[1].startswith("variant"):
            scene, rest = line.split(" means: ")
            label = rest[:22].strip()
            means.setdefault(scene, {})[label] = rest[22:].split()
    out = [
        "",
        f"{RATIOS} {'scene':<20} {'cycle/paper':>11} {'cycle/reach+jerk':>16} "
        f"{'t_f cycle/paper':>15} {'a=0.5/a=0.8':>11} {'a=0.9/a=0.8':>11} "
        f"{'solve cycle/reach+jerk':>22} {'paper scale':>11}",
    ]
    for scene, rows in means.items():
        tf = {k: float(v[0]) for k, v in rows.items()}
        cycle = {k: float(v[1]) for k, v in rows.items()}
        solve = {k: float(v[4]) for k, v in rows.items()}
        out.append(
            f"{RATIOS} {scene:<20} {cycle['cycle'] / cycle['paper']:11.3f} "
            f"{cycle['cycle'] / cycle['reachable+jerk']:16.3f} "
            f"{tf['cycle'] / tf['paper']:15.2f} {cycle['cycle a=0.5'] / cycle['cycle']:11.3f} "
            f"{cycle['cycle a=0.9'] / cycle['cycle']:11.3f} "
            f"{solve['cycle'] / solve['reachable+jerk']:22.1f} {rows['paper'][2]:>11}"
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="fanblade,two_ur5_helix_post,panda_ur5_helix")
    parser.add_argument(
        "--ratios-only",
        action="store_true",
        help="rewrite the ratios paragraph of the recorded program.txt from its means (no run)",
    )
    args = parser.parse_args()
    target = ROOT / "benchmarks" / "results" / "program.txt"
    if args.ratios_only:
        out = [ln for ln in target.read_text().splitlines() if not ln.startswith(RATIOS)]
        while out and not out[-1].strip():
            out.pop()
    else:
        out = [f"machine: {machine()}"]
        for name in args.scenes.split(","):
            run_scene(name, out)
    out += ratios(out)
    target.write_text("\n".join(out) + "\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
