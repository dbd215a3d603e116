"""Command-line interface of redundant-mbd: solve, verify, collisions, replay, plot, export, program,
sweep, inspect.

The only module that prints. Exit codes: 0 success (every solve met the tolerance; a sweep: every
job has a record of a run), 1 a solve ran but missed the tolerance (results are still written; a
sweep: some jobs failed, their reasons recorded), 2 invalid input (one-line error, no traceback),
130 interrupted.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from . import __version__
from .exceptions import RedundantMBDError
from .results import (
    check_against_problem,
    read_result,
    result_to_dict,
    write_json_atomic,
    write_text_atomic,
)
from .scene import Scene
from .solvers.mbd import MBDSettings
from .solvers.registry import DEFAULT_METHOD, METHODS
from .solvers.registry import solve as solve_method
from .solvers.solution import Solution

EXIT_OK, EXIT_MISSED, EXIT_INPUT = 0, 1, 2
#: The methods that keep a scene's clearance while they optimise (the others are checked only).
COLLISION_METHODS = ("scp", "mbd-scp", "mbd", "mbd-paper")

#: Budget of ``--fast``: the smallest steps x samples whose mean t_f over the fan-blade scene's eight
#: starts stayed within 1 % of 200 x 256 (``benchmarks/solve_speed.py --only quality``).
FAST_PRESET: dict[str, Any] = {"steps": 50, "samples": 64}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse's default too)
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text}")
    return value


def _scene_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scene",
        type=Path,
        default=None,
        help="scene file (default: the one recorded in the result)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="redundant-mbd", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    solve = sub.add_parser("solve", help="optimise a scene's trajectory (one start or all)")
    solve.add_argument("scene", type=Path, help="scene file (TOML)")
    which = solve.add_mutually_exclusive_group()
    which.add_argument(
        "--start",
        type=int,
        default=None,
        help="0-based index into initial_guess.tool_angles or tool_rpys (default 0)",
    )
    which.add_argument(
        "--tool-angle",
        type=_finite_float,
        default=None,
        metavar="PHI",
        help="tool TCP angle in the world frame, radians",
    )
    which.add_argument("--all-starts", action="store_true", help="solve every tool angle")
    solve.add_argument("--seed", type=int, default=None, help="random seed (default: scene's)")
    solve.add_argument(
        "--output",
        type=Path,
        default=None,
        help="result file of a single solve (default: OUTPUT_DIR/<scene>_start<K>.json)",
    )
    solve.add_argument(
        "--output-dir",
        type=Path,
        default=Path("results"),
        help="folder of the result files (default: ./results)",
    )
    solve.add_argument(
        "--method",
        choices=list(METHODS),
        default=DEFAULT_METHOD,
        help="scp (default: sequential convex programming from theta0, docs/solvers.md), "
        "mbd-scp (mbd, then scp from its answers), mbd (model-based diffusion), "
        "mbd-paper (Algorithm 1 as printed, like --paper), bilevel "
        "(the predecessor's primal-dual method), ipopt (IPOPT on the full NLP), cmaes (CMA-ES on "
        "mbd's objective and budget) or mbd-polish (mbd, then IPOPT with an L-BFGS Hessian from "
        "its answer until it stops improving); ipopt, cmaes and mbd-polish need the 'baselines' "
        "extra",
    )
    solve.add_argument(
        "--paper",
        action="store_true",
        help="Algorithm 1 as printed in the paper (no projection, no elitism, ...)",
    )
    group = solve.add_argument_group("solver overrides (default: the scene's [solver] table)")
    group.add_argument("--steps", type=_positive_int)
    group.add_argument("--samples", type=_positive_int)
    group.add_argument("--temperature", type=_finite_float)
    group.add_argument("--spread", type=_finite_float)
    group.add_argument("--no-projection", dest="projection", action="store_false", default=None)
    group.add_argument("--no-elitism", dest="elitism", action="store_false", default=None)
    group.add_argument("--projection-iterations", type=_positive_int)
    group.add_argument("--projection-stride", type=_positive_int)
    group.add_argument(
        "--precision",
        choices=["float32", "float64"],
        help="arithmetic of the sampling kernels (results are re-verified in float64)",
    )
    group.add_argument(
        "--fast",
        action="store_true",
        help=f"the smallest budget measured to stay within 1 %% of the default's mean t_f: "
        f"{FAST_PRESET['steps']} steps x {FAST_PRESET['samples']} samples (docs/benchmarks.md)",
    )
    base = solve.add_argument_group(
        "overrides of the other methods (--method scp, mbd-scp, bilevel, ipopt, mbd-polish)"
    )
    base.add_argument(
        "--iterations",
        type=_positive_int,
        help="SCP's subproblem cap (default 200; the scene's [solver.scp] iterations), bilevel "
        "iterations (default 5000) or IPOPT's iteration cap (default 500; mbd-polish: of its "
        "refinement)",
    )
    base.add_argument(
        "--max-wall-time",
        type=_finite_float,
        help="IPOPT's wall-time cap per start, seconds (default 300)",
    )

    verify = sub.add_parser("verify", help="re-verify a result file against its scene")
    verify.add_argument("result", type=Path)
    _scene_option(verify)

    inspect = sub.add_parser("inspect", help="list a URDF's joints, limits and links")
    inspect.add_argument("urdf", type=Path)

    collisions = sub.add_parser(
        "collisions",
        help="list a scene's collision bodies and pairs, with the clearance of theta0 per pair",
    )
    collisions.add_argument("scene", type=Path)
    collisions.add_argument(
        "--start", type=int, default=0, help="the start whose theta0 is checked (default 0)"
    )
    collisions.add_argument(
        "--result", type=Path, default=None, help="check this result's trajectory instead"
    )
    collisions.add_argument(
        "--all", action="store_true", help="list every checked pair (default: the 12 closest)"
    )

    replay = sub.add_parser("replay", help="replay a result in meshcat (browser) or as HTML")
    replay.add_argument("result", type=Path)
    _scene_option(replay)
    replay.add_argument(
        "--html",
        type=Path,
        default=None,
        help="write a self-contained HTML page (animation included) and exit",
    )
    replay.add_argument(
        "--hold",
        type=_finite_float,
        default=None,
        metavar="SECONDS",
        help="serve for this long, then stop (default: until Ctrl-C)",
    )
    replay.add_argument(
        "--tube", action="store_true", help="also draw the tolerance tube around the path"
    )
    replay.add_argument(
        "--frame",
        choices=["scene", "path"],
        default="scene",
        help="what the camera frames: both arms over the trajectory (default) or the path",
    )
    replay.add_argument(
        "--colours",
        choices=["arms", "mesh", "links"],
        default="arms",
        help="one colour per arm (default), the meshes' own colours, or a distinct flat colour "
        "per link (to see that every link is drawn)",
    )
    replay.add_argument(
        "--program",
        action="store_true",
        help="play the whole program: run-up from rest, the plan (the traced path shows while "
        "the tool is on), run-out to rest",
    )
    _program_options(replay)
    replay.add_argument(
        "--host",
        default=None,
        metavar="ADDRESS",
        help="address the live replay listens on (default 127.0.0.1: this machine only); "
        "another address opens it to a network on purpose, with a warning",
    )

    plot = sub.add_parser("plot", help="write PNG plots of a result (needs matplotlib)")
    plot.add_argument("result", type=Path)
    _scene_option(plot)
    plot.add_argument("--out", type=Path, required=True, help="folder for the PNG files")

    export = sub.add_parser("export", help="write the timed joint trajectory as CSV")
    export.add_argument("result", type=Path)
    _scene_option(export)
    export.add_argument("--rate", type=_finite_float, default=1000.0, help="samples per second")
    export.add_argument("--out", type=Path, required=True, help="CSV file to write")

    program = sub.add_parser(
        "program",
        help="write the program a cell runs: run-up from rest, the plan, run-out to rest "
        "(CSV, ROS 2 JointTrajectory YAML per arm, JSON summary)",
    )
    program.add_argument("result", type=Path)
    _scene_option(program)
    program.add_argument("--out", type=Path, required=True, help="folder for the files")
    program.add_argument(
        "--rate", type=_finite_float, default=250.0, help="samples per second (default 250)"
    )
    _program_options(program)

    sweep = sub.add_parser(
        "sweep",
        help="run a layout or batch study: every job of a sweep file, locally or on Ray",
    )
    sweep.add_argument("sweep", type=Path, help="sweep file (TOML, docs/sweeps.md)")
    sweep.add_argument("--out", type=Path, required=True, help="folder of the study")
    sweep.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="local worker processes (default) or Ray tasks (the 'cluster' extra)",
    )
    sweep.add_argument(
        "--address",
        default=None,
        help="Ray cluster address (auto, ray://host:10001); default: a new local Ray that "
        "listens on loopback only",
    )
    sweep.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="worker processes / CPUs of a local Ray (default: the CPU count)",
    )
    sweep.add_argument(
        "--retries",
        type=int,
        default=None,
        help="runs of a job whose worker died, beyond the first (default 3)",
    )
    return parser


def _program_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("program (run-up, process, run-out)")
    group.add_argument(
        "--home-tool",
        type=_finite_float,
        nargs="+",
        default=None,
        metavar="Q",
        help="rest configuration of the tool arm (default: the scene's home, else the path's "
        "start and end configurations)",
    )
    group.add_argument(
        "--home-workpiece",
        type=_finite_float,
        nargs="+",
        default=None,
        metavar="Q",
        help="rest configuration of the workpiece arm (as --home-tool)",
    )
    group.add_argument(
        "--speed-scale",
        type=_speed_scale,
        default=1.0,
        metavar="F",
        help="path-speed factor in (0, 1] (default 1: the plan's speed), or 'auto': the largest "
        "that the limits allow",
    )


def _speed_scale(text: str) -> float | str:
    if text == "auto":
        return text
    value = _finite_float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1] or 'auto', got {text}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``redundant-mbd`` command."""
    args = build_parser().parse_args(argv)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    try:
        if args.command == "solve":
            return _solve(args)
        if args.command == "verify":
            return _verify(args)
        if args.command == "replay":
            return _replay(args)
        if args.command == "export":
            return _export(args)
        if args.command == "plot":
            return _plot(args)
        if args.command == "collisions":
            return _collisions(args)
        if args.command == "program":
            return _program(args)
        if args.command == "sweep":
            return _sweep(args)
        return _inspect(args)
    except RedundantMBDError as exc:
        print(f"redundant-mbd: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("redundant-mbd: interrupted", file=sys.stderr)
        return 130


def _settings(args: argparse.Namespace, scene: Scene) -> MBDSettings:
    if args.method == "scp" and not args.paper:
        given = [f.name for f in fields(MBDSettings) if getattr(args, f.name, None) is not None]
        if given or args.fast:
            names = ", ".join(["--" + n.replace("_", "-") for n in given] + ["--fast"] * args.fast)
            raise RedundantMBDError(
                f"{names}: MBD settings, unused by --method scp (SCP reads [solver.scp]); "
                "use --method mbd or mbd-scp"
            )
    paper = args.paper or args.method == "mbd-paper"
    settings = MBDSettings.paper() if paper else scene.solver
    if args.fast:
        settings = replace(settings, **FAST_PRESET)
    overrides = {
        f.name: getattr(args, f.name)
        for f in fields(MBDSettings)
        if getattr(args, f.name, None) is not None
    }
    return replace(settings, **overrides)


def _method_settings(args: argparse.Namespace, method: str, scene: Scene) -> Any:
    """The method's own settings with the CLI's overrides, or None for its defaults."""
    if method in ("scp", "mbd-scp"):
        if args.max_wall_time is not None:
            raise RedundantMBDError("--max-wall-time applies to --method ipopt and mbd-polish")
        if args.iterations is None:
            return scene.scp
        return replace(scene.scp, iterations=args.iterations)
    if args.iterations is None and args.max_wall_time is None:
        return None
    if args.max_wall_time is not None and args.max_wall_time <= 0:
        raise RedundantMBDError(f"--max-wall-time {args.max_wall_time}: must be > 0 seconds")
    from .baselines import POLISH, BilevelSettings, IpoptSettings

    if method == "bilevel":
        if args.max_wall_time is not None:
            raise RedundantMBDError("--max-wall-time applies to --method ipopt and mbd-polish")
        return BilevelSettings(iterations=args.iterations)
    if method in ("ipopt", "mbd-polish"):
        base = IpoptSettings() if method == "ipopt" else POLISH
        changes: dict[str, Any] = {}
        if args.iterations is not None:
            changes["max_iterations"] = args.iterations
        if args.max_wall_time is not None:
            changes["max_wall_time"] = args.max_wall_time
        return replace(base, **changes)
    raise RedundantMBDError(
        "--iterations/--max-wall-time apply to --method scp, mbd-scp, bilevel, ipopt and "
        f"mbd-polish, not {method}"
    )


class _Progress:
    """A one-line progress bar on stderr, shown only when stderr is a terminal."""

    def __init__(self, label: str, steps: int) -> None:
        self.label, self.steps = label, steps
        self.enabled = sys.stderr.isatty()

    def __call__(self, step: int, entries: list[dict[str, float]]) -> None:
        if not self.enabled:
            return
        entry = {key: float(np.mean([e[key] for e in entries])) for key in entries[0]}
        done = int(30 * (step + 1) / self.steps)
        sys.stderr.write(
            f"\r{self.label} [{'#' * done}{'.' * (30 - done)}] {step + 1}/{self.steps} "
            f"t_f {entry['duration']:.3f} s  E {1e3 * entry['max_error']:.2f} mm  "
            f"lambda {entry['penalty_weight']:.3g}  best {entry['best_duration']:.3f} s"
        )
        if step + 1 == self.steps:
            sys.stderr.write("\r\033[K")
        sys.stderr.flush()


def _solve(args: argparse.Namespace) -> int:
    scene = Scene.load(args.scene)
    settings = _settings(args, scene)
    seed = scene.seed if args.seed is None else args.seed
    all_starts = scene.starts
    starts: list[tuple[int | None, Any]]
    if args.all_starts:
        starts = list(enumerate(all_starts))
    elif args.tool_angle is not None:
        if not scene.tool_angles:
            raise RedundantMBDError(
                f"--tool-angle: {scene.file} uses tool_rpys (numerical IK); use --start K"
            )
        starts = [(None, args.tool_angle)]
    else:
        k = 0 if args.start is None else args.start
        if not 0 <= k < len(all_starts):
            raise RedundantMBDError(
                f"--start {k}: {scene.file} has {len(all_starts)} starts "
                f"(valid: 0..{len(all_starts) - 1})"
            )
        starts = [(k, all_starts[k])]
    if args.output is not None and len(starts) > 1:
        raise RedundantMBDError("--output names one file; with --all-starts use --output-dir")

    problem = scene.problem
    guesses = [(k, phi, scene.initial_guess(phi)) for k, phi in starts]  # fail fast on IK errors
    for k, phi, guess in guesses:
        note = _start_note(k, phi, guess)
        if note:
            print(f"redundant-mbd: note: {note}", file=sys.stderr)
    label = f"{len(starts)} starts" if len(starts) > 1 else _start_label(starts[0][1])
    method = "mbd-paper" if args.paper else args.method
    if problem.collision is not None and method not in COLLISION_METHODS:
        print(
            f"redundant-mbd: note: {method} does not avoid collisions; its answers are checked "
            f"for them (the [collision] section); {', '.join(COLLISION_METHODS)} avoid them",
            file=sys.stderr,
        )
    stacked = np.stack([g.theta0 for _, _, g in guesses])
    began = time.perf_counter()
    results = solve_method(
        method,
        problem,
        stacked,
        settings,
        rng=seed,
        method_settings=_method_settings(args, method, scene),
        callback=_Progress(label, settings.steps),
    )
    rows: list[tuple[str, Solution, Path, str]] = []
    for (k, phi, guess), result in zip(guesses, results, strict=True):
        if args.output is not None:
            out = args.output
        else:
            tag = f"start{k}" if k is not None else f"phi{float(phi):.4f}"
            out = args.output_dir / f"{scene.file.stem}_{tag}.json"
        planar = np.ndim(phi) == 0
        doc = result_to_dict(
            result,
            problem,
            str(args.scene),
            float(phi) if planar else None,
            seed,
            method=method,
        )
        doc["initial"]["branch"] = guess.branch
        if planar:
            doc["initial"]["elbow"] = guess.elbow
        else:
            doc["tool_rpy"] = [float(v) for v in phi]
            if guess.tool_rpy is not None:
                doc["initial"]["tool_rpy"] = list(guess.tool_rpy)
        write_json_atomic(doc, out)
        rows.append((_start_label(phi), result, out, guess.branch))
    print(_table(rows, problem, time.perf_counter() - began))
    return EXIT_OK if all(r.feasible for _, r, _, _ in rows) else EXIT_MISSED


def _start_note(k: int | None, start: Any, guess: Any) -> str:
    """What the solve table cannot say about a start's theta0 before the solve: that the start
    as given collides or misses a tolerance and which branch or twist replaced it, or that the
    theta0 it solves from collides (the pair and the depth)."""
    name = f"start {k}" if k is not None else f"tool angle {_start_label(start)}"
    given = dict(guess.tried).get("as given")
    ver = guess.verification
    if given is not None and guess.branch != "as given":
        now = "meets the tolerances" if ver is not None and ver.feasible else _missed(ver)
        return f"{name}: theta0 as given misses: {given}; {guess.branch} {now}: solving from it"
    if ver is not None and any(s.constraint == "clearance" for s in ver.shortfalls()):
        depth = (
            f", {1e3 * -ver.min_clearance:.1f} mm deep"
            if ver.min_clearance is not None and ver.min_clearance < 0
            else ""
        )
        return f"{name}: theta0 ({guess.branch}) collides{depth}: {_missed(ver)}"
    return ""


def _missed(ver: Any) -> str:
    """A verification's shortfalls in one cell, or ``-`` when it is feasible."""
    if ver is None:
        return "-"
    return "; ".join(str(s) for s in ver.shortfalls()) or "-"


def _start_label(start: Any) -> str:
    """A start's label in the table: the tool angle, or the tool orientation (rpy)."""
    if np.ndim(start) == 0:
        return f"{float(start):.2f}"
    return "(" + ",".join(f"{float(v):.2f}" for v in start) + ")"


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


def _table(rows: list[tuple[str, Solution, Path, str]], problem: Any, wall: float) -> str:
    """The solve table: each start's theta0 (its error and whether it met the tolerances) and its
    answer; with several starts, their mean and spread and the t_f reduction over the starts whose
    theta0 was feasible (a reduction from an infeasible start is no reduction)."""
    from .program import fastest_program

    results = [r for _, r, _, _ in rows]
    initial = [problem.verify(r.theta0) for r in results]  # float64, like every answer
    programs = [fastest_program(r, problem) for r in results]  # with its collision check
    cycles = [
        (math.nan, math.nan) if p is None else (p.cycle_time, p.speed_scale) for p in programs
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
                _Column("initial clearance (mm)", [1e3 * _clear(v) for v in initial], 1),
                _Column("clearance (mm)", [1e3 * _clear(r.verification) for r in results], 1),
            ]
            if problem.collision is not None
            else []
        ),
        _Column("feasible", [r.feasible for r in results]),
        _Column("missed", [_missed(r.verification) for r in results]),
        _Column("cycle (s)", [c[0] for c in cycles]),
        _Column("speed scale", [c[1] for c in cycles]),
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
        return "\n".join([*lines, _CYCLE_NOTE])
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
    lines.append(_CYCLE_NOTE)
    return "\n".join(lines)


#: What the cycle columns of the solve table mean.
_CYCLE_NOTE = (
    "cycle: run-up from rest + process + run-out to rest of `redundant-mbd program` (homes: the "
    "scene's, else the path's ends), at the largest speed scale <= 1 that keeps every limit "
    "(1: the plan runs at its own speed; below 1: solve with [problem] reachable_from_rest and "
    "jerk_limited for a plan that does)"
)


def _clear(ver: Any) -> float:
    """The verified smallest clearance, m (inf without a checked pair)."""
    return math.inf if ver.min_clearance is None else float(ver.min_clearance)


def _load_result(args: argparse.Namespace) -> tuple[dict[str, Any], Scene]:
    """The result file and its scene (checked to match)."""
    doc = read_result(args.result)
    scene = Scene.load(args.scene if args.scene is not None else Path(doc["scene"]))
    check_against_problem(doc, scene.problem, args.result)
    return doc, scene


def _verify(args: argparse.Namespace) -> int:
    doc, scene = _load_result(args)
    problem = scene.problem
    ver = problem.verify(np.asarray(doc["theta"], dtype=float))
    recorded: dict[str, Any] = {
        "t_f": doc["t_f"],
        "max_error": doc["max_error"],
        "feasible": doc["feasible"],
    }
    print(
        f"{args.result}: t_f {ver.duration:.6f} s (recorded {recorded['t_f']:.6f}), "
        f"max error {1e3 * ver.max_error:.4f} mm (recorded {1e3 * recorded['max_error']:.4f}), "
        f"position limits {'ok' if ver.position_violation <= 0 else 'VIOLATED'}, "
        f"feasible {ver.feasible} (recorded {recorded['feasible']}); on 10x the points against a "
        f"spline of the path: {1e3 * ver.dense_max_error:.4f} mm"
    )
    if ver.clearance is not None:
        pair = " - ".join(ver.clearance_pair) if ver.clearance_pair else "no checked pair"
        recorded_clear = doc.get("min_clearance")
        was = "" if recorded_clear is None else f" (recorded {1e3 * recorded_clear:.2f})"
        print(
            f"{args.result}: smallest clearance {1e3 * _clear(ver):.2f} mm{was} between {pair} at "
            f"s = {ver.clearance_s:.4f} (required {1e3 * ver.clearance:g} mm, on 10x the points)"
        )
    if ver.rest_reachability is not None:
        print(
            f"{args.result}: reachable from rest: a joint passes {ver.rest_reachability:.4f} of its "
            "velocity limit joining the ends to rest under its jerk limit (required <= 1)"
        )
    agree = (
        math.isclose(ver.duration, doc["t_f"], rel_tol=1e-9, abs_tol=1e-12)
        and math.isclose(ver.max_error, doc["max_error"], rel_tol=1e-6, abs_tol=1e-12)
        and ver.feasible == doc["feasible"]
    )
    if not agree:
        print(f"{args.result}: recorded values do not match the re-verification", file=sys.stderr)
        return EXIT_MISSED
    return EXIT_OK if ver.feasible else EXIT_MISSED


def _replay(args: argparse.Namespace) -> int:
    import time

    from ._network import is_loopback
    from .trajectory import Trajectory
    from .viz.meshcat_replay import build_replay, static_html
    from .viz.server import LOOPBACK, MeshcatServer

    if args.html is not None and args.host is not None:
        raise RedundantMBDError("--host applies to a live replay, not to --html (no server stays)")
    host = LOOPBACK if args.host is None else args.host
    doc, scene = _load_result(args)
    trajectory = Trajectory.from_result(doc)
    motion = _build_program(args, doc, scene) if args.program else trajectory
    with MeshcatServer.start(host) as server:
        replay = build_replay(
            scene.problem,
            motion,
            server.visualizer(),
            tube=args.tube,
            colours=args.colours,
            frame=args.frame,
        )
        if args.html is not None:
            write_text_atomic(static_html(replay), args.html)
            print(f"wrote {args.html} ({_replayed(motion)}, open it in a browser)")
            return EXIT_OK
        if not is_loopback(host):
            print(
                f"redundant-mbd: warning: the replay listens on {host}, port {server.port}: "
                "anyone who can reach this machine there can open it",
                file=sys.stderr,
            )
        if server.port_moved:
            print(f"port {server.requested_port} is in use: serving on {server.port}")
        try:  # from the moment the URL is out, Ctrl-C is the way to stop: exit 0
            print(
                f"meshcat replay at {server.web_url} ({_replayed(motion)}, server "
                f"pid {server.pid}); Ctrl-C to stop",
                flush=True,
            )
            if args.hold is not None:
                time.sleep(args.hold)
            else:
                while True:
                    time.sleep(3600)
        except KeyboardInterrupt:
            pass
    return EXIT_OK


def _replayed(motion: Any) -> str:
    """What a replay shows, for its one-line message."""
    if hasattr(motion, "cycle_time"):
        return (
            f"program, cycle {motion.cycle_time:.3f} s, tool on for {motion.process_duration:.3f} s"
        )
    return f"t_f {motion.duration:.3f} s"


def _plot(args: argparse.Namespace) -> int:
    from .viz.plots import plot_result

    doc, scene = _load_result(args)
    for file in plot_result(doc, scene.problem, args.out):
        print(f"wrote {file}")
    return EXIT_OK


def _export(args: argparse.Namespace) -> int:
    from .trajectory import Trajectory, export_csv, limit_ratios

    doc, scene = _load_result(args)
    dual = scene.dual_arm
    chain = dual.chain
    prismatic = np.concatenate([chain.workpiece.prismatic, chain.tool.prismatic])
    t, _, qd, qdd = export_csv(Trajectory.from_result(doc), args.rate, args.out, prismatic)
    vel, acc = limit_ratios(qd, qdd, dual.velocity_limits, dual.acceleration_limits)
    print(
        f"wrote {args.out}: {len(t)} samples at {args.rate:g} Hz over {t[-1]:.4f} s; worst "
        f"velocity / limit {vel:.4f}, acceleration / limit {acc:.4f}"
    )
    if max(vel, acc) > 1.0 + 1e-6:
        print(
            "note: t_f is exact at the path points; between them the polynomial exceeds a "
            f"limit by {100 * (max(vel, acc) - 1):.2f} %",
            file=sys.stderr,
        )
    return EXIT_OK


def _build_program(args: argparse.Namespace, doc: dict[str, Any], scene: Scene) -> Any:
    """The program of the command line's options (homes, speed scale)."""
    from .program import build_program, largest_speed_scale

    scale = args.speed_scale
    if scale == "auto":
        largest = largest_speed_scale(doc, scene, args.home_tool, args.home_workpiece)
        if largest <= 0:
            raise RedundantMBDError(
                f"{args.result}: no speed scale gives a program within the limits with these "
                "homes (the run-up or run-out passes a position limit at any speed)"
            )
        scale = min(float(f"{largest:.3g}"), largest)  # three digits, never above the largest
    prog = build_program(doc, scene, args.home_tool, args.home_workpiece, speed_scale=scale)
    prog.source = str(args.result)
    return prog


class _SweepProgress:
    """A one-line progress bar of a sweep on stderr, shown only when stderr is a terminal."""

    def __init__(self) -> None:
        self.enabled = sys.stderr.isatty()

    def __call__(self, state: Any) -> None:
        if not self.enabled:
            return
        done = int(30 * state.done / max(state.total, 1))
        eta = "?" if not math.isfinite(state.eta_s) else f"{state.eta_s:.0f} s"
        sys.stderr.write(
            f"\rsweep [{'#' * done}{'.' * (30 - done)}] {state.done}/{state.total} done, "
            f"{state.failed} failed, {state.running} running, {state.rate:.1f} jobs/min, "
            f"ETA {eta}\033[K"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def _sweep(args: argparse.Namespace) -> int:
    from .sweep import (
        DEFAULT_RETRIES,
        LocalEngine,
        RayEngine,
        best_per_job,
        load_sweep,
        run_sweep,
        table_rows,
    )

    if args.address is not None and args.engine != "ray":
        raise RedundantMBDError("--address names a Ray cluster: use it with --engine ray")
    if args.address is not None and args.workers is not None:
        raise RedundantMBDError(
            "--workers sets the CPUs of a local Ray; a cluster at --address has its own"
        )
    retries = DEFAULT_RETRIES if args.retries is None else args.retries
    if retries < 0:
        raise RedundantMBDError(f"--retries must be >= 0, got {retries}")
    sweep = load_sweep(args.sweep)
    if args.out.exists() and not args.out.is_dir():
        raise RedundantMBDError(f"--out {args.out}: exists and is not a folder")
    engine: LocalEngine | RayEngine
    if args.engine == "ray":
        engine = RayEngine(address=args.address, workers=args.workers, max_retries=retries)
    else:
        engine = LocalEngine(workers=args.workers, max_retries=retries)
    bar = _SweepProgress()
    try:
        report = run_sweep(sweep, args.out, engine, progress=bar)
    finally:
        bar.close()
    rows = table_rows(sweep, args.out)
    best = best_per_job(rows)
    feasible = sum(1 for v in best.values() if not math.isnan(v))
    print(
        f"sweep {sweep.file.name}: {report.total} jobs ({args.engine}), {report.ran} ran, "
        f"{report.skipped} done before, {report.failed} failed, {feasible} with a feasible start"
    )
    ranked = sorted((r for r in rows if r.get("feasible")), key=lambda r: r["t_f"])
    if ranked:
        top = ranked[0]
        where = ", ".join(f"{k} = {top[k]}" for k in sweep.keys)
        print(f"best t_f {top['t_f']:.4f} s (job {top['job']}, start {top['start']}): {where}")
    print("wrote " + ", ".join(str(f) for f in report.files))
    rate = f", {60.0 * report.ran / report.wall_s:.1f} jobs/min" if report.ran else ""
    print(f"wall {report.wall_s:.1f} s{rate}")
    if report.interrupted:
        print(
            f"redundant-mbd: interrupted: {report.total - len(best)} jobs left; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        return 130
    return EXIT_OK if report.failed == 0 else EXIT_MISSED


def _program(args: argparse.Namespace) -> int:
    if args.rate <= 0:
        raise RedundantMBDError(f"--rate must be > 0 Hz, got {args.rate:g}")
    doc, scene = _load_result(args)
    prog = _build_program(args, doc, scene)
    args.out.mkdir(parents=True, exist_ok=True)
    samples = prog.to_csv(args.out / "program.csv", args.rate)
    yamls = prog.to_ros2_yaml(args.out, args.rate)
    summary = prog.summary()
    summary["rate"] = args.rate
    summary["samples"] = len(samples.t)
    write_json_atomic(summary, args.out / "program.json")
    up, proc, out = (summary["durations"][p] for p in ("run-up", "process", "run-out"))
    print(
        f"cycle {prog.cycle_time:.4f} s: run-up {up:.4f} s, process {proc:.4f} s (plan t_f "
        f"{prog.plan_duration:.4f} s, speed scale {prog.speed_scale:g}, stretch "
        f"{prog.stretch:.7f}), run-out {out:.4f} s; tool on from {prog.tool_on[0]:.4f} s to "
        f"{prog.tool_on[1]:.4f} s"
    )
    for phase, lim in prog.limit_ratios().items():
        print(
            f"  {phase:>8}: worst velocity / limit {lim.velocity:.4f} ({lim.velocity_joint}), "
            f"acceleration {lim.acceleration:.4f} ({lim.acceleration_joint}), jerk "
            f"{lim.jerk:.4f} ({lim.jerk_joint})"
        )
    files = [args.out / "program.csv", *yamls, args.out / "program.json"]
    print(f"wrote {', '.join(map(str, files))} ({len(samples.t)} samples at {args.rate:g} Hz)")
    return EXIT_OK


def _collisions(args: argparse.Namespace) -> int:
    from .collision import pair_minimum

    scene = Scene.load(args.scene)
    problem = scene.problem
    model = problem.collision
    if model is None:
        raise RedundantMBDError(f"{scene.file}: no [collision] table (docs/scene-file.md)")
    if args.result is not None:
        doc = read_result(args.result)
        check_against_problem(doc, problem, args.result)
        theta, what = np.asarray(doc["theta"], dtype=float), str(args.result)
    else:
        if not 0 <= args.start < len(scene.starts):
            raise RedundantMBDError(
                f"--start {args.start}: {scene.file} has {len(scene.starts)} starts "
                f"(valid: 0..{len(scene.starts) - 1})"
            )
        theta = scene.initial_guess(scene.starts[args.start]).theta0
        what = f"theta0 of start {args.start}"
    info = model.describe()
    print(f"{scene.file}: {len(info['bodies'])} bodies: {', '.join(info['bodies'])}")
    for a, b, why in info["allowed"]:
        print(f"  allowed: {a} - {b} ({why})")
    for a, b in info["static"]:
        print(f"  not checked: {a} - {b} (neither moves)")
    s_dense = np.linspace(0.0, 1.0, 10 * (problem.n_points - 1) + 1)
    q = (theta @ problem.basis.evaluate(s_dense, 0).T).T
    distances = pair_minimum(model, q)
    print(
        f"{len(distances)} checked pairs, clearance {1e3 * model.clearance:g} mm; smallest "
        f"distance of each over {what} (10x the path points), closest first:"
    )
    ranked = sorted(distances.items(), key=lambda item: item[1])
    shown = ranked if args.all else ranked[:12]
    width = max((len(f"{a} - {b}") for (a, b), _ in shown), default=0)
    for (a, b), d in shown:
        flag = "" if d >= model.clearance else "  BELOW THE CLEARANCE"
        print(f"  {f'{a} - {b}':<{width}}  {1e3 * d:9.2f} mm{flag}")
    if len(shown) < len(ranked):
        print(
            f"  ... {len(ranked) - len(shown)} more, from {1e3 * ranked[len(shown)][1]:.2f} mm (--all)"
        )
    return EXIT_OK if min(distances.values(), default=math.inf) >= model.clearance else EXIT_MISSED


def _inspect(args: argparse.Namespace) -> int:
    from .urdf import inspect_urdf

    info = inspect_urdf(args.urdf)
    print(info.format_table())
    try:
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(args.urdf))
        print(f"\nPinocchio frames ({model.nframes}): " + ", ".join(f.name for f in model.frames))
    except Exception as exc:  # the yourdfpy table is still useful
        print(f"\nPinocchio cannot build the model: {exc}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
