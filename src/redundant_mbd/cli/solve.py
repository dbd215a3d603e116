"""``redundant-mbd solve SCENE``: one start or every start of a scene, any method; the result files
and the solve table."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import RedundantMBDError
from ..progress import StartProgress
from ..results import result_to_dict, write_json_atomic
from ..scene import Scene
from ..solvers.mbd import MBDSettings
from ..solvers.methods import METHOD_TABLE, in_words, method_spec
from ..solvers.registry import solve as solve_method
from ..solvers.solution import Solution
from .common import EXIT_MISSED, EXIT_OK
from .parser import FAST_PRESET
from .table import missed, solve_table


def _settings(args: argparse.Namespace, scene: Scene) -> MBDSettings:
    """MBD's settings for this solve: the scene's ``[solver]`` (or the paper's, ``--paper``),
    ``--fast`` and the MBD options; an error when the method reads none of them."""
    given = [f.name for f in fields(MBDSettings) if getattr(args, f.name, None) is not None]
    spec = method_spec(args.method)
    if not spec.reads_mbd_settings and not args.paper and (given or args.fast):
        names = ", ".join(["--" + n.replace("_", "-") for n in given] + ["--fast"] * args.fast)
        own = " (SCP reads [solver.scp])" if args.method == "scp" else ""
        readers = in_words([m.name for m in METHOD_TABLE.values() if m.reads_mbd_settings])
        raise RedundantMBDError(
            f"{names}: MBD settings, unused by --method {args.method}{own}; the methods that "
            f"read them: {readers}"
        )
    paper = args.paper or args.method == "mbd-paper"
    settings = MBDSettings.paper() if paper else scene.solver
    if args.fast:
        settings = replace(settings, **FAST_PRESET)
    return replace(settings, **{name: getattr(args, name) for name in given})


def _method_settings(args: argparse.Namespace, method: str, scene: Scene) -> Any:
    """The method's own settings (a scene's, e.g. ``[solver.scp]``, where it has them) with the
    command line's ``--iterations`` and ``--max-wall-time``, or None for its defaults."""
    spec = method_spec(method)
    takes = {
        "--iterations": [m.name for m in METHOD_TABLE.values() if m.iterations_field],
        "--max-wall-time": [m.name for m in METHOD_TABLE.values() if m.wall_time_field],
    }
    changes: dict[str, Any] = {}
    for option, value, field_name in (
        ("--iterations", args.iterations, spec.iterations_field),
        ("--max-wall-time", args.max_wall_time, spec.wall_time_field),
    ):
        if value is None:
            continue
        if field_name is None:
            raise RedundantMBDError(
                f"{option} applies to --method {in_words(takes[option])}, not {method}"
            )
        if option == "--max-wall-time" and value <= 0:
            raise RedundantMBDError(f"--max-wall-time {value}: must be > 0 seconds")
        changes[field_name] = value
    base = spec.from_scene(scene) if spec.from_scene is not None else None
    if not changes:
        return base
    if base is None:
        assert spec.defaults is not None, f"{method} takes options but has no default settings"
        base = spec.defaults()
    return replace(base, **changes)


class _Progress:
    """MBD's one-line progress bar on stderr, shown only when stderr is a terminal."""

    def __init__(self, label: str, steps: int, enabled: bool) -> None:
        self.label, self.steps = label, steps
        self.enabled = enabled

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


class _StartsProgress:
    """The progress line on stderr of a method that reports its starts (``scp``, ``mbd-scp``
    after its MBD bar; ``bilevel``, ``ipopt`` and ``cmaes`` as each start ends): how many
    starts are done and, for each start running, its iteration, t_f, error and whether its
    iterate meets the tolerances yet."""

    def __init__(self, label: str, enabled: bool, stream: Any = None, method: str = "scp") -> None:
        self.label, self.enabled, self.method = label, enabled, method
        self.stream = sys.stderr if stream is None else stream

    def __call__(self, states: list[StartProgress], elapsed: float) -> None:
        if not self.enabled:
            return
        done = sum(s.done for s in states)
        if done == len(states):
            self.stream.write("\r\033[K")
            self.stream.flush()
            return
        name = "scp" if self.method == "mbd-scp" else self.method  # after MBD's bar: its SCP
        parts = [f"{self.label}: {name} {done}/{len(states)} starts done, {elapsed:.0f} s"]
        for s in states:
            if s.iteration and not s.done:
                meets = "meets the tolerances" if s.feasible else f"violation {s.violation:.3g}"
                parts.append(
                    f"start {s.start}: iteration {s.iteration}, t_f {s.duration:.4f} s, "
                    f"E {1e3 * s.max_error:.2f} mm, {meets}"
                )
        self.stream.write("\r" + " | ".join(parts) + "\033[K")
        self.stream.flush()


def run(args: argparse.Namespace) -> int:
    scene = Scene.load(args.scene)
    if args.objective is not None:
        scene = replace(scene, objective=args.objective)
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
    avoiding = [m.name for m in METHOD_TABLE.values() if m.avoids_collisions]
    if problem.collision is not None and method not in avoiding:
        print(
            f"redundant-mbd: note: {method} does not avoid collisions; its answers are checked "
            f"for them (the [collision] section); {', '.join(avoiding)} avoid them",
            file=sys.stderr,
        )
    stacked = np.stack([g.theta0 for _, _, g in guesses])
    shown = sys.stderr.isatty() and not args.quiet
    began = time.perf_counter()
    results = solve_method(
        method,
        problem,
        stacked,
        settings,
        rng=seed,
        method_settings=_method_settings(args, method, scene),
        callback=_Progress(label, settings.steps, shown),
        progress=_StartsProgress(label, shown, method=method),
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
    print(solve_table(rows, problem, time.perf_counter() - began))
    for label, result, _, _ in rows:
        ver = result.verification
        if problem.tcp_speed is not None and ver.duration < ver.min_duration:
            print(
                f"redundant-mbd: start {label}: tcp_speed {problem.tcp_speed:g} m/s is faster than "
                f"this plan can go: at most {problem.path.length / ver.min_duration:.4g} m/s "
                f"(t_f {ver.min_duration:.4f} s against {ver.duration:.4f} s); lower "
                "[problem] tcp_speed",
                file=sys.stderr,
            )
    return EXIT_OK if all(r.feasible for _, r, _, _ in rows) else EXIT_MISSED


def _start_note(k: int | None, start: Any, guess: Any) -> str:
    """What the solve table cannot say about a start's theta0 before the solve: that the start
    as given collides or misses a tolerance and which branch or twist replaced it, or that the
    theta0 it solves from collides (the pair and the depth)."""
    name = f"start {k}" if k is not None else f"tool angle {_start_label(start)}"
    given = dict(guess.tried).get("as given")
    ver = guess.verification
    if given is not None and guess.branch != "as given":
        now = "meets the tolerances" if ver is not None and ver.feasible else missed(ver)
        return f"{name}: theta0 as given misses: {given}; {guess.branch} {now}: solving from it"
    if ver is not None and any(s.constraint == "clearance" for s in ver.shortfalls()):
        depth = (
            f", {1e3 * -ver.min_clearance:.1f} mm deep"
            if ver.min_clearance is not None and ver.min_clearance < 0
            else ""
        )
        return f"{name}: theta0 ({guess.branch}) collides{depth}: {missed(ver)}"
    return ""


def _start_label(start: Any) -> str:
    """A start's label in the table: the tool angle, or the tool orientation (rpy)."""
    if np.ndim(start) == 0:
        return f"{float(start):.2f}"
    return "(" + ",".join(f"{float(v):.2f}" for v in start) + ")"
