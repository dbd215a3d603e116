"""Compare every method on the eight fan-blade starts and write a report.

Methods (``redundant_mbd.solvers.solve``): ``scp`` (sequential convex programming from theta0, the
default), ``mbd-scp`` (MBD, then SCP from its answers), ``mbd`` (defaults), ``mbd-fast`` (the --fast budget),
``mbd-paper`` (Algorithm 1 as printed), ``bilevel`` (the predecessor's primal-dual method),
``ipopt`` (IPOPT on the full NLP, 500 iterations), ``cmaes`` (CMA-ES on MBD's objective and
budget), ``mbd-polish`` (MBD, then IPOPT from its answer until it stops improving) and
``mbd-polish-bilevel`` (MBD, then bi-level steps). Every method starts from the same theta0 per
start and every result is re-verified in float64 by the same code. Writes
``benchmarks/results/fanblade.md``, ``fanblade.json``, ``fanblade.png`` (t_f against error) and
``fanblade_time.png`` (time to quality), the plots with matplotlib.
Run: ``python benchmarks/fanblade.py [--quick]`` (needs the ``baselines`` extra).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from _common import ROOT, SCENE, machine, paper_scene
from redundant_mbd import MBDSettings, Scene, solve, solve_mbd_batch
from redundant_mbd.baselines import (
    POLISH,
    POLISH_BILEVEL,
    BilevelSettings,
    CMAESSettings,
    IpoptSettings,
)
from redundant_mbd.cli import FAST_PRESET
from redundant_mbd.program import fastest_program
from redundant_mbd.solvers import SCPSettings

OUT = ROOT / "benchmarks" / "results"
BASELINES = ("bilevel", "ipopt", "cmaes")
#: The paper's own Tables I and II (its geometry, unpublished; not run here).
PAPER = {
    "mbd (paper)": (0.89, 3.35, 11.56, "8/8"),
    "bilevel (paper)": (0.84, 5.09, 413.0, "5/8"),
}


def plan(quick: bool) -> dict[str, tuple[str, MBDSettings | None, object]]:
    """name -> (method, MBD settings, the method's own settings)."""
    k = 10 if quick else 1
    ipopt_iterations = 25 if quick else 500
    wall = 2.0 if quick else IpoptSettings().max_wall_time
    mbd = MBDSettings(steps=200 // k)
    scp = SCPSettings(iterations=200 // k)
    return {
        "scp": ("scp", None, scp),
        "mbd-scp": ("mbd-scp", mbd, scp),
        "mbd": ("mbd", mbd, None),
        "mbd-fast": ("mbd", MBDSettings(**FAST_PRESET), None),
        "mbd-paper": ("mbd-paper", MBDSettings.paper(steps=200 // k), None),
        "bilevel": ("bilevel", None, BilevelSettings(iterations=5000 // k)),
        "ipopt": (
            "ipopt",
            None,
            IpoptSettings(max_iterations=ipopt_iterations, max_wall_time=wall),
        ),
        "cmaes": ("cmaes", None, CMAESSettings.matching(mbd)),
        "mbd-polish": (
            "mbd-polish",
            mbd,
            replace(POLISH, max_iterations=ipopt_iterations, max_wall_time=wall),
        ),
        "mbd-polish-bilevel": ("mbd-polish", mbd, replace(POLISH_BILEVEL, iterations=5000 // k)),
    }


def _thin(values: np.ndarray, n: int = 200) -> list[float]:
    """At most ``n`` evenly spaced entries of a history (the last one included)."""
    values = np.asarray(values, dtype=float)
    if len(values) <= n:
        return values.tolist()
    idx = np.unique(np.linspace(0, len(values) - 1, n).round().astype(int))
    return values[idx].tolist()


def run(quick: bool, only: list[str] | None = None) -> dict:
    """Run every method of the plan (or the ``only`` ones) on the starts; the raw report."""
    scene = paper_scene(SCENE)
    problem = scene.problem
    angles = scene.tool_angles[:3] if quick else scene.tool_angles
    theta0 = np.stack([scene.initial_guess(phi).theta0 for phi in angles])
    solve_mbd_batch(problem, theta0[:1], MBDSettings(steps=2, samples=8), rng=0)  # compile
    report: dict = {
        "machine": machine(),
        "quick": quick,
        "tool_angles": list(angles),
        "tolerance": problem.tolerance,
        "path_length": problem.path.length,
        "methods": {},
    }
    for name, (method, settings, own) in plan(quick).items():
        if only is not None and name not in only:
            continue
        t0 = time.perf_counter()
        results = solve(method, problem, theta0, settings, rng=0, method_settings=own)
        wall = time.perf_counter() - t0
        used = own if own is not None else settings
        report["methods"][name] = {
            "method": method,
            "settings": used.to_dict() if used is not None else {},
            "wall_s": wall,
            "runs": [
                {
                    "tool_angle": float(phi),
                    "t_f": r.duration,
                    "max_error": r.max_error,
                    "feasible": r.feasible,
                    "runtime_s": r.runtime_s,
                    "n_evaluations": r.n_evaluations,
                    "initial_t_f": r.initial_duration,
                    "source": r.source,
                    "history_t_f": _thin(r.history["duration"]),
                    **_cycle(r, scene),
                }
                for phi, r in zip(angles, results, strict=True)
            ],
        }
        print(f"{name}: {wall:.1f} s", flush=True)
    return report


def _cycle(result, scene: Scene) -> dict[str, float | None]:
    """The cycle time of a feasible answer's program (``redundant-mbd program``, default homes,
    the largest speed scale <= 1 that keeps every limit) and that scale; None otherwise."""
    prog = fastest_program(result, scene) if result.feasible else None
    if prog is None:
        return {"cycle_time": None, "speed_scale": None}
    return {"cycle_time": prog.cycle_time, "speed_scale": prog.speed_scale}


def _stats(runs: list[dict]) -> dict[str, float]:
    tf = np.array([r["t_f"] for r in runs])
    err = 1e3 * np.array([r["max_error"] for r in runs])
    rt = np.array([r["runtime_s"] for r in runs])
    return {
        "tf": tf.mean(),
        "tf_std": tf.std(),
        "err": err.mean(),
        "err_max": err.max(),
        "feasible": sum(r["feasible"] for r in runs),
        "rt": rt.mean(),
        "rt_std": rt.std(),
        "evals": float(np.mean([r["n_evaluations"] for r in runs])),
        "cycle": _mean_or_nan([r.get("cycle_time") for r in runs]),
    }


def _mean_or_nan(values: list) -> float:
    """The mean of ``values`` when every one is known (a row of every start), else NaN."""
    return float(np.mean(values)) if values and all(v is not None for v in values) else np.nan


def _cell(value: float | None, digits: int = 3) -> str:
    return "–" if value is None or not np.isfinite(value) else f"{value:.{digits}f}"


def _tool_speed(run: dict, path_length: float) -> float | None:
    """The tool's speed along the path (m/s) in the answer's program: the plan's
    ``length / t_f`` times the program's speed scale; None where there is no program."""
    scale = run.get("speed_scale")
    return None if scale is None else path_length * scale / run["t_f"]


def goals(report: dict) -> list[str]:
    """The issue's goals, each with the measured numbers and whether it holds."""
    m = report["methods"]
    s = {name: _stats(data["runs"]) for name, data in m.items()}
    n = len(report["tool_angles"])
    lines = []

    def say(ok: bool, text: str) -> None:
        lines.append(f"- {'met' if ok else '**not met**'}: {text}")

    say(s["mbd"]["feasible"] == n, f"`mbd` within tolerance on {s['mbd']['feasible']}/{n} starts")
    say(
        s["mbd"]["tf"] < s["mbd-paper"]["tf"],
        f"`mbd` mean t_f {s['mbd']['tf']:.3f} s < `mbd-paper` {s['mbd-paper']['tf']:.3f} s",
    )
    for base in ("bilevel", "ipopt"):
        ratio = s[base]["rt"] / s["mbd"]["rt"]
        say(ratio >= 30, f"`mbd` runtime {ratio:.1f}x below `{base}` (goal: 30x)")
    feasible_bases = [b for b in BASELINES if s[b]["feasible"] == n]
    if feasible_bases:
        best = min(feasible_bases, key=lambda b: s[b]["tf"])
        limit = 1.02 * s[best]["tf"]
        say(
            s["mbd-polish"]["tf"] <= limit and s["mbd-polish"]["feasible"] == n,
            f"`mbd-polish` mean t_f {s['mbd-polish']['tf']:.3f} s vs 1.02 x the best baseline "
            f"feasible on every start (`{best}`, {s[best]['tf']:.3f} s) = {limit:.3f} s",
        )
    else:
        lines.append("- no baseline is feasible on every start: the `mbd-polish` goal is moot")
    ratio = s["ipopt"]["rt"] / s["mbd-polish"]["rt"]
    say(ratio >= 2, f"`mbd-polish` runtime {ratio:.1f}x below `ipopt` from θ0")
    mbd_runs = m["mbd"]["runs"]
    for base in BASELINES:
        wins = [
            f"φ = {r['tool_angle']:.2f} ({r['t_f']:.3f} s vs {q['t_f']:.3f} s)"
            for r, q in zip(m[base]["runs"], mbd_runs, strict=True)
            if r["feasible"] and r["t_f"] < q["t_f"]
        ]
        if wins:
            lines.append(
                f"- `{base}` beats `mbd` (feasible and faster) on {len(wins)}/{n} starts: "
                + ", ".join(wins)
            )
        else:
            lines.append(f"- `{base}` beats `mbd` on no start")
    return lines


def markdown(report: dict) -> str:
    m = report["methods"]
    s = {name: _stats(data["runs"]) for name, data in m.items()}
    init = np.mean([r["initial_t_f"] for r in next(iter(m.values()))["runs"]])
    n = len(report["tool_angles"])
    length = report.get("path_length") or Scene.load(SCENE).path.length  # older reports
    out = [
        "# Fan-blade comparison",
        "",
        f"Machine: {report['machine']}.",
        "",
        *(
            f"Rows {', '.join(r['methods'])} were run again on {r['date']} "
            f"({r['reason']}); the other rows are from the first run."
            for r in report.get("reruns", [])
        ),
        "",
        f"{n} starts, every method from the same θ0 per start (mean t_f(θ0) = {init:.3f} s); "
        "t_f and the error are re-verified in float64 by the same code for every method. "
        "`runtime` is per start (batched MBD: its share of one batched call); `evals` counts "
        "trajectory evaluations (IPOPT: constraint evaluations). Speed-up: the baseline's mean "
        "runtime over the method's.",
        "",
        "## Summary",
        "",
        "| method | mean t_f (s) | mean cycle (s) | mean / max error (mm) | feasible "
        "| runtime mean ± std (s) | evals | speed-up vs bilevel | speed-up vs ipopt |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, st in s.items():
        out.append(
            f"| {name} | {st['tf']:.3f} | {_cell(st['cycle'])} | {st['err']:.2f} / "
            f"{st['err_max']:.2f} | {st['feasible']}/{n} | {st['rt']:.2f} ± {st['rt_std']:.2f} | "
            f"{st['evals']:.0f} | {s['bilevel']['rt'] / st['rt']:.1f}x | "
            f"{s['ipopt']['rt'] / st['rt']:.1f}x |"
        )
    out += [
        "",
        "Cycle: run-up from rest + process + run-out to rest of the answer's program "
        "(`redundant-mbd program`: default homes and jerk limits, at the largest speed scale ≤ 1 "
        "that keeps every limit, [program](../../docs/program.md)); the mean over the starts when "
        "every start's answer is feasible and was run with it (– otherwise: rows run before the "
        "cycle was recorded, or an infeasible answer). Tool speed: the speed along the path "
        f"({length:.4f} m) in that program, the plan's length / t_f times the speed scale; "
        "below the plan's own speed wherever the scale is below 1 (the program slows the "
        'process to fit its run-up: `[problem] objective = "cycle"` plans avoid that, '
        "[program](../../docs/program.md)).",
    ]
    out += [
        "",
        "The paper's own figures (Tables I and II, on the paper's unpublished geometry and "
        "machine; not comparable with the rows above):",
        "",
        "| paper's method | mean t_f (s) | mean error (mm) | runtime (s) | feasible |",
        "| --- | --- | --- | --- | --- |",
        *(f"| {k} | {v[0]:.2f} | {v[1]:.2f} | {v[2]:.2f} | {v[3]} |" for k, v in PAPER.items()),
        "",
        "## Goals",
        "",
        *goals(report),
        "",
    ]
    for name, data in m.items():
        st = s[name]
        out += [
            f"## {name}",
            "",
            f"Settings: `{json.dumps(data['settings'])}`",
            "",
            "| φ (rad) | optimized t_f (s) | cycle (s) | speed scale | tool speed (m/s) "
            "| max Cart. err. (mm) | runtime (s) | returned |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in data["runs"]:
            flag = "" if r["feasible"] else " (over)"
            out.append(
                f"| {r['tool_angle']:.2f} | {r['t_f']:.3f} | {_cell(r.get('cycle_time'))} | "
                f"{_cell(r.get('speed_scale'))} | {_cell(_tool_speed(r, length))} | "
                f"{1e3 * r['max_error']:.2f}{flag} | "
                f"{r['runtime_s']:.2f} | {r['source']} |"
            )
        out += [
            f"| Avg | {st['tf']:.3f} | {_cell(st['cycle'])} | | | {st['err']:.2f} | "
            f"{st['rt']:.2f} | |",
            f"| Std | {st['tf_std']:.3f} | | | | "
            f"{np.std([1e3 * r['max_error'] for r in data['runs']]):.2f} | {st['rt_std']:.2f} | |",
            "",
        ]
    return "\n".join(out) + "\n"


def plot(report: dict, file: Path) -> bool:
    """t_f against the max error per method and start, with the tolerance line."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot (pip install '.[plots]')")
        return False
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    markers = "osD^v<>Px"
    for k, (name, data) in enumerate(report["methods"].items()):
        err = [1e3 * r["max_error"] for r in data["runs"]]
        tf = [r["t_f"] for r in data["runs"]]
        ax.scatter(err, tf, label=name, marker=markers[k % len(markers)], alpha=0.8)
    tol = 1e3 * report["tolerance"]
    ax.axvline(tol, color="red", linestyle="--", label=f"tolerance {tol:g} mm")
    ax.set_xscale("log")
    ax.set_xlabel("max Cartesian error (mm)")
    ax.set_ylabel("optimized t_f (s)")
    ax.set_title("Fan-blade: every method and start (same θ0 per start)")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(file, dpi=120)
    plt.close(fig)
    return True


def plot_time(report: dict, file: Path) -> bool:
    """Time to quality: the mean over the starts of each method's iterate t_f against the time
    per start (log axis). The report keeps per-iteration t_f, not time stamps: each run's
    iterations are spread evenly over its runtime (the plot says so)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    grid = np.logspace(-2, 3, 300)
    for name, data in report["methods"].items():
        curves = []
        for run in data["runs"]:
            hist = np.asarray(run["history_t_f"], dtype=float)
            if not len(hist) or run["runtime_s"] <= 0:
                continue
            # theta0 until the first iteration, the best iterate so far, the answer at the end.
            times = run["runtime_s"] * np.arange(1, len(hist) + 1) / len(hist)
            hist = np.where(np.isfinite(hist), hist, np.inf)
            best = np.minimum.accumulate(np.concatenate([[run["initial_t_f"]], hist]))
            best[-1] = run["t_f"]
            idx = np.searchsorted(times, grid, side="right")
            curves.append(best[idx])
        if curves:
            ax.plot(grid, np.nanmean(np.array(curves), axis=0), label=name)
    ax.set_xscale("log")
    ax.set_xlabel("time per start (s; iterations spread evenly over each run's runtime)")
    ax.set_ylabel("mean over starts: t_f of θ0, best iterate, answer (s)")
    ax.set_title("Fan-blade: time to quality, every method (same θ0 per start)")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(file, dpi=120)
    plt.close(fig)
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick",
        action="store_true",
        help="3 starts, a tenth of the budgets (IPOPT 25 iterations, 2 s)",
    )
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument(
        "--from-json", type=Path, help="re-render the report and plot from a raw-numbers file"
    )
    parser.add_argument(
        "--rerun",
        help="comma-separated methods to run again into the --from-json report (the other rows "
        "are kept, and the report says which rows were rerun and why)",
    )
    parser.add_argument("--reason", default="", help="why the --rerun rows were run again")
    args = parser.parse_args()
    report = json.loads(args.from_json.read_text()) if args.from_json else run(args.quick)
    args.quick = report["quick"]
    if args.rerun:
        if not args.from_json:
            parser.error("--rerun needs --from-json (the report to update)")
        names = args.rerun.split(",")
        unknown = sorted(set(names) - set(plan(args.quick)))
        if unknown:
            parser.error(f"--rerun: unknown methods {unknown}; known: {sorted(plan(args.quick))}")
        fresh = run(args.quick, only=names)
        report["methods"].update(fresh["methods"])
        report.setdefault("reruns", []).append(
            {
                "methods": names,
                "date": time.strftime("%Y-%m-%d"),
                "reason": args.reason,
                "machine": fresh["machine"],
            }
        )
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "fanblade_quick" if args.quick else "fanblade"
    if not args.from_json or args.rerun:
        (args.out / f"{stem}.json").write_text(json.dumps(report, indent=1) + "\n")
    text = markdown(report)
    (args.out / f"{stem}.md").write_text(text)
    plot(report, args.out / f"{stem}.png")
    plot_time(report, args.out / f"{stem}_time.png")
    print(text)


if __name__ == "__main__":
    main()
