"""The default method from starts that miss the tolerances or collide.

Variants of the shipped scenes, written as scene files under ``benchmarks/results/variants/``
(run them yourself: ``redundant-mbd solve benchmarks/results/variants/NAME.toml --all-starts``):

- ``fanblade_tol0.7mm``, ``fanblade_tol0.5mm``: the fan-blade with the tolerance tightened (theta0's
  errors are 1.5-1.9 mm); methods ``scp`` (the default), ``mbd-scp`` and ``mbd-polish``.
- ``two_ur5_helix_tol0.5mm``, ``panda_ur5_helix_tol0.5mm``: the spatial examples with their
  tolerance halved; ``scp`` and ``mbd-scp``.
- ``two_ur5_helix_colliding``: starts whose tool twist makes theta0 collide (tool upper arm in the
  workpiece wrist, 18.6 mm deep; tool forearm in the part, 20.7 mm), solved from those theta0
  (``[initial_guess] alternatives = false``) and as shipped (``alternatives = true``: the start
  is replaced by a clear IK branch or twist first).
- ``panda_ur5_helix_far``: the Panda cell has no twist that collides (measured: every 30 deg gives
  34.8 mm of clearance with the cylinder table of the two-UR5 scene); starts whose twist leaves
  theta0 5-13 mm off the path instead, with and without alternatives.

Every answer is re-verified in float64 (feasible means the tolerances, the position limits and,
with ``[collision]``, the clearance on ten times the path points). For the fan-blade variants
the whole CLI command is timed too (``redundant-mbd solve VARIANT --all-starts``, start-up
included).

Run: ``python benchmarks/infeasible_starts.py [--only fanblade|spatial] [--methods scp,mbd-scp]``
(the spatial variants need the ``robots`` extra, ``mbd-polish`` the ``baselines`` extra). Output:
``benchmarks/results/infeasible_starts.txt``.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import PAPER_OBJECTIVE, ROOT, machine, write_scene_variant
from redundant_mbd import Scene
from redundant_mbd.solvers.registry import DEFAULT_METHOD
from redundant_mbd.solvers.registry import solve as solve_method

VARIANTS = ROOT / "benchmarks" / "results" / "variants"
OUT = ROOT / "benchmarks" / "results" / "infeasible_starts.txt"
#: Twisted starts of the spatial cells (roll, pitch, yaw of the first path point; found with a
#: scan of the twist about the tool axis in 30 deg steps from the shipped first start).
COLLIDING_TWO_UR5 = [[0.0, 1.570796, 0.0], [-1.570796, 1.047198, -1.570796]]
FAR_PANDA = [[-1.570796, -0.523599, -1.570796], [1.570796, 0.0, 1.570796]]


def _tolerance(factor: float):
    def change(table: dict) -> None:
        table["problem"]["tolerance"] = round(table["problem"]["tolerance"] * factor, 12)

    return change


def _starts(rpys: list[list[float]], alternatives: bool):
    def change(table: dict) -> None:
        table["initial_guess"]["tool_rpys"] = rpys
        table["initial_guess"]["alternatives"] = alternatives

    return change


def _paper(change):
    """``change`` and the paper's objective (the variants are of the paper's problem)."""

    def both(table: dict) -> None:
        change(table)
        table["problem"]["objective"] = PAPER_OBJECTIVE

    return both


def variants(only: str | None) -> list[tuple[str, Path, tuple[str, ...]]]:
    """``(name, scene file, methods)`` of every variant (written now)."""
    robots = ROOT / "robots"
    out = []
    if only in (None, "fanblade"):
        for mm in (0.7, 0.5):
            file = write_scene_variant(
                robots / "fanblade.toml",
                VARIANTS / f"fanblade_tol{mm}mm.toml",
                _paper(_tolerance(mm / 5.0)),
            )
            methods = ["scp", "mbd-scp"]
            if importlib.util.find_spec("casadi") is not None:
                methods.append("mbd-polish")
            out.append((file.stem, file, tuple(methods)))
    if only in (None, "spatial"):
        for name in ("two_ur5_helix", "panda_ur5_helix"):
            file = write_scene_variant(
                robots / f"{name}.toml", VARIANTS / f"{name}_tol0.5mm.toml", _paper(_tolerance(0.5))
            )
            out.append((file.stem, file, ("scp", "mbd-scp")))
        for name, rpys, tag in (
            ("two_ur5_helix", COLLIDING_TWO_UR5, "colliding"),
            ("panda_ur5_helix", FAR_PANDA, "far"),
        ):
            for alternatives in (False, True):
                suffix = "" if alternatives else "_as_given"
                file = write_scene_variant(
                    robots / f"{name}.toml",
                    VARIANTS / f"{name}_{tag}{suffix}.toml",
                    _paper(_starts(rpys, alternatives)),
                )
                out.append((file.stem, file, ("scp",) if alternatives else ("scp", "mbd-scp")))
    return out


def _missed(ver) -> str:
    return "; ".join(str(s) for s in ver.shortfalls()) or "-"


def run_variant(name: str, file: Path, methods: tuple[str, ...], out: list[str]) -> None:
    scene = Scene.load(file)
    problem = scene.problem
    began = time.perf_counter()
    guesses = [scene.initial_guess(s) for s in scene.starts]
    guess_wall = time.perf_counter() - began
    theta0 = np.stack([g.theta0 for g in guesses])
    out.append(
        f"\n{name} ({file.relative_to(ROOT)}): {len(guesses)} starts, theta0 in {guess_wall:.1f} s"
    )
    for k, g in enumerate(guesses):
        ver = g.verification or problem.verify(g.theta0)
        tried = "; ".join(why for b, why in g.tried if b == "as given")
        out.append(
            f"  start {k}: theta0 from {g.branch}: t_f {ver.duration:.3f} s, E {1e3 * ver.max_error:.2f} mm, "
            f"{'feasible' if ver.feasible else 'misses ' + _missed(ver)}"
            + (f" (as given: {tried})" if tried and g.branch != "as given" else "")
        )
    header = f"  {'method':<11} {'feasible':>8} {'mean t_f (s)':>12} {'vs best':>8} {'wall (s)':>8}  per start: t_f (s) or what it misses"
    out.append(header)
    rows = {}
    for method in methods:
        began = time.perf_counter()
        results = solve_method(
            method,
            problem,
            theta0,
            scene.solver,
            rng=scene.seed,
            method_settings=scene.scp if method in ("scp", "mbd-scp") else None,
        )
        rows[method] = (results, time.perf_counter() - began)
    feasible_means = {
        m: float(np.mean([r.duration for r in res]))
        for m, (res, _) in rows.items()
        if all(r.feasible for r in res)
    }
    best = min(feasible_means.values()) if feasible_means else float("nan")
    for method, (results, wall) in rows.items():
        n_ok = sum(r.feasible for r in results)
        mean = float(np.mean([r.duration for r in results]))
        ratio = mean / best if method in feasible_means else float("nan")
        cells = " ".join(
            f"{r.duration:.4f}" if r.feasible else f"[{_missed(r.verification)}]" for r in results
        )
        tag = " (default)" if method == DEFAULT_METHOD else ""
        out.append(
            f"  {method + tag:<11} {n_ok:>4}/{len(results):<3} {mean:12.4f} {ratio:8.3f} {wall:8.1f}  {cells}"
        )
    print("\n".join(out[-(len(rows) + len(guesses) + 2) :]), flush=True)


def cli_wall(file: Path) -> tuple[float, int]:
    """Seconds of ``redundant-mbd solve FILE --all-starts`` (start-up included) and its exit code."""
    began = time.perf_counter()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "redundant_mbd.cli",
            "solve",
            str(file),
            "--all-starts",
            "--output-dir",
            "/tmp/redundant_mbd_infeasible_starts",
        ],
        capture_output=True,
        text=True,
    )
    return time.perf_counter() - began, proc.returncode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", choices=("fanblade", "spatial"), default=None)
    parser.add_argument(
        "--methods",
        default=None,
        help="comma-separated methods to run (of each variant's); the others' rows are left out",
    )
    args = parser.parse_args()
    keep = None if args.methods is None else set(args.methods.split(","))
    out = [f"machine: {machine()}", f"default method: {DEFAULT_METHOD}"]
    print(out[0], flush=True)
    for name, file, methods in variants(args.only):
        run_variant(name, file, tuple(m for m in methods if keep is None or m in keep), out)
        if name.startswith("fanblade"):
            wall, code = cli_wall(file)
            out.append(
                f"  CLI: redundant-mbd solve {file.relative_to(ROOT)} --all-starts: {wall:.1f} s, exit {code}"
            )
            print(out[-1], flush=True)
    target = OUT if args.only is None else OUT.with_name(f"infeasible_starts_{args.only}.txt")
    target.write_text("\n".join(out) + "\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
