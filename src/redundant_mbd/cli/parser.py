"""The command line's parser: every command and option (the commands' code is imported only when
one runs, so that ``--help`` stays fast)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, NoReturn

from .. import __version__
from ..constants import OBJECTIVES
from ..solvers.methods import DEFAULT_METHOD, METHOD_TABLE, METHODS, in_words
from .common import EXIT_INPUT

#: The first line of ``redundant-mbd --help``.
DESCRIPTION = (
    "Minimum-time dual-arm path following: solve, verify, collisions, replay, plot, export, "
    "program, sweep, job, inspect, raster"
)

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
    parser = _Parser(prog="redundant-mbd", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    _solve_command(sub)
    _verify_command(sub)
    _inspect_command(sub)
    _collisions_command(sub)
    _replay_command(sub)
    _plot_command(sub)
    _export_command(sub)
    _program_command(sub)
    _sweep_command(sub)
    _job_command(sub)
    _raster_command(sub)
    return parser


def _solve_command(sub: Any) -> None:
    """The ``solve`` command's options."""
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
        help="; ".join(f"{m.name}: {m.summary}" for m in METHOD_TABLE.values())
        + " (docs/solvers.md)"
        + "".join(
            f"; {in_words([m.name for m in METHOD_TABLE.values() if m.extra == extra])} need "
            f"the '{extra}' extra"
            for extra in sorted({m.extra for m in METHOD_TABLE.values() if m.extra})
        ),
    )
    solve.add_argument(
        "--objective",
        choices=list(OBJECTIVES),
        default=None,
        help="what the plan minimises, over the scene's [problem] objective: cycle (run-up + "
        "t_f + run-out, the default) or t_f (the paper's problem; every method minimises it)",
    )
    solve.add_argument(
        "--quiet",
        action="store_true",
        help="no progress display (shown only on a terminal anyway)",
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
    others = [m.name for m in METHOD_TABLE.values() if m.iterations_field or m.wall_time_field]
    base = solve.add_argument_group(
        f"overrides of the other methods (--method {', '.join(others)})"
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


def _verify_command(sub: Any) -> None:
    """The ``verify`` command's options."""
    verify = sub.add_parser(
        "verify", help="re-verify a result file against its scene, or a job folder"
    )
    verify.add_argument("result", type=Path, help="result file, or a job folder (job.json)")
    _scene_option(verify)


def _inspect_command(sub: Any) -> None:
    """The ``inspect`` command's options."""
    inspect = sub.add_parser("inspect", help="list a URDF's joints, limits and links")
    inspect.add_argument("urdf", type=Path)


def _collisions_command(sub: Any) -> None:
    """The ``collisions`` command's options."""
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


def _replay_command(sub: Any) -> None:
    """The ``replay`` command's options."""
    replay = sub.add_parser(
        "replay", help="replay a result or a job folder in meshcat (browser) or as HTML"
    )
    replay.add_argument("result", type=Path, help="result file, or a job folder (job.json)")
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


def _plot_command(sub: Any) -> None:
    """The ``plot`` command's options."""
    plot = sub.add_parser(
        "plot", help="write PNG plots of a result, or a job folder's timeline (needs matplotlib)"
    )
    plot.add_argument("result", type=Path, help="result file, or a job folder (job.json)")
    _scene_option(plot)
    plot.add_argument("--out", type=Path, required=True, help="folder for the PNG files")


def _export_command(sub: Any) -> None:
    """The ``export`` command's options."""
    export = sub.add_parser("export", help="write the timed joint trajectory as CSV")
    export.add_argument("result", type=Path)
    _scene_option(export)
    export.add_argument("--rate", type=_finite_float, default=1000.0, help="samples per second")
    export.add_argument("--out", type=Path, required=True, help="CSV file to write")


def _program_command(sub: Any) -> None:
    """The ``program`` command's options."""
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


#: The raster's lengths on the command line: flag, default (RasterSettings'), what it is.
RASTER_LENGTHS = (
    ("--spacing", 0.01, "between strokes"),
    ("--point-spacing", 0.002, "between points"),
    ("--standoff", 0.0, "nozzle above the surface"),
    ("--extend", 0.0, "lead-in and lead-out"),
    ("--gap", 0.01, "bridge gaps narrower than this"),
    ("--min-length", 0.01, "drop shorter strokes"),
)


def _raster_command(sub: Any) -> None:
    """The ``raster`` command's options (defaults: :class:`~redundant_mbd.raster.RasterSettings`)."""
    raster = sub.add_parser(
        "raster",
        help="cover a part's mesh with strokes: one path CSV per stroke in the workpiece TCP "
        "frame, raster.json and a preview (docs/raster.md)",
    )
    raster.add_argument("mesh", type=Path, help="the part (STL, OBJ, PLY, ...)")
    raster.add_argument("--out", type=Path, required=True, help="folder for the files")
    for flag, default, what in RASTER_LENGTHS:
        raster.add_argument(
            flag, type=_finite_float, default=default, help=f"{what}, m (default %(default)s)"
        )
    xyz = {"nargs": 3, "type": _finite_float, "metavar": ("X", "Y", "Z")}
    raster.add_argument(
        "--direction", **xyz, default=(1.0, 0.0, 0.0), help="the strokes' way (default 1 0 0)"
    )
    raster.add_argument(
        "--side",
        nargs="+",
        default=["0", "0", "1"],
        metavar="SIDE",
        help="X Y Z: cover the faces facing this way (within --side-angle; default 0 0 1), or all",
    )
    raster.add_argument(
        "--side-angle", type=_finite_float, default=60.0, help="degrees (default %(default)s)"
    )
    raster.add_argument(
        "--step",
        **xyz,
        default=None,
        help="the planes' normal (default: side x direction)",
    )
    raster.add_argument("--order", choices=("snake", "one-way"), default="snake")
    raster.add_argument("--cross-hatch", action="store_true", help="a second pass across the first")
    raster.add_argument("--units", choices=("m", "cm", "mm", "in"), default="m", help="the mesh's")
    raster.add_argument(
        "--xyz",
        **xyz,
        default=(0.0, 0.0, 0.0),
        help="the mesh in the workpiece TCP frame, m",
    )
    raster.add_argument("--rpy", **xyz, default=(0.0, 0.0, 0.0), help="its roll-pitch-yaw, rad")
    raster.add_argument("--no-preview", action="store_true", help="no raster.png")


def _sweep_command(sub: Any) -> None:
    """The ``sweep`` command's options."""
    sweep = sub.add_parser(
        "sweep",
        help="run a layout or batch study: every job of a sweep file, locally or on Ray",
    )
    sweep.add_argument("sweep", type=Path, help="sweep file (TOML, docs/sweeps.md)")
    sweep.add_argument("--out", type=Path, required=True, help="folder of the study")
    _engine_options(sweep, "job")


def _job_command(sub: Any) -> None:
    """The ``job`` command's options."""
    job = sub.add_parser(
        "job",
        help="plan a whole part as one program: every stroke, the transitions, the best order",
    )
    job.add_argument("job", type=Path, help="job file (TOML, docs/job.md)")
    job.add_argument("--out", type=Path, required=True, help="folder of the job's program")
    _engine_options(job, "stroke")


def _engine_options(parser: argparse.ArgumentParser, what: str) -> None:
    """Where the jobs (of a sweep) or strokes (of a job) are solved."""
    parser.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="local worker processes (default) or Ray tasks (the 'cluster' extra)",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="Ray cluster address (auto, ray://host:10001); default: a new local Ray that "
        "listens on loopback only",
    )
    parser.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        help="worker processes / CPUs of a local Ray (default: the CPU count)",
    )
    parser.add_argument(
        "--retries",
        type=int,
        default=None,
        help=f"runs of a {what} whose worker died, beyond the first (default 3)",
    )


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
