"""How long the command line takes before it does its work: ``--help``, a command's help, and
``verify`` of a fan-blade result (median of fresh processes, each a new interpreter, numba's
cache warm), with the modules that cost the most to import in the ``verify`` process.

    python benchmarks/startup.py            # writes benchmarks/results/startup.txt
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import ROOT, SCENE, machine

#: What each row may take (issue targets, s): None for rows shown for reference.
TARGETS = {"redundant-mbd --help": 0.3, "redundant-mbd verify RESULT": 0.8}


def _cli(*args: str) -> list[str]:
    """The installed console script (beside this interpreter), else ``python -m``."""
    script = Path(sys.executable).with_name("redundant-mbd")
    return (
        [str(script), *args]
        if script.is_file()
        else [sys.executable, "-m", "redundant_mbd.cli", *args]
    )


def _median_wall(command: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat + 1):  # the first run warms the OS's file cache
        began = time.perf_counter()
        subprocess.run(command, check=False, capture_output=True, cwd=ROOT)
        times.append(time.perf_counter() - began)
    return statistics.median(times[1:])


def _heaviest_imports(command: list[str], count: int) -> list[tuple[float, str]]:
    """The ``count`` top-level imports with the largest cumulative time (``-X importtime``)."""
    run = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "redundant_mbd.cli", *command[1:]],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    rows = []
    for line in run.stderr.splitlines():
        found = re.match(r"import time:\s+\d+ \|\s+(\d+) \|( *)(\S+)", line)
        if found and len(found.group(2)) <= 1:  # a top-level import of the process
            rows.append((int(found.group(1)) * 1e-6, found.group(3)))
    return sorted(rows, reverse=True)[:count]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/startup.txt")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        solved = subprocess.run(
            _cli("solve", str(SCENE), "--output-dir", tmp), capture_output=True, text=True
        )
        if solved.returncode != 0:
            raise SystemExit(f"solving the fan-blade scene failed: {solved.stderr.strip()}")
        result = str(Path(tmp) / "fanblade_start0.json")
        rows = {
            "python -c 'import redundant_mbd'": [sys.executable, "-c", "import redundant_mbd"],
            "redundant-mbd --help": _cli("--help"),
            "redundant-mbd solve --help": _cli("solve", "--help"),
            "redundant-mbd verify RESULT": _cli("verify", result),
        }
        lines = [f"machine: {machine()}", f"median of {args.repeat} fresh processes each", ""]
        lines.append(f"{'command':36s} {'wall (s)':>9s} {'target (s)':>11s}  met")
        for name, command in rows.items():
            wall = _median_wall(command, args.repeat)
            target = TARGETS.get(name)
            met = "" if target is None else ("yes" if wall <= target else "NO")
            shown = "" if target is None else f"{target:.2f}"
            lines.append(f"{name:36s} {wall:9.3f} {shown:>11s}  {met}")
        lines += ["", "heaviest top-level imports of 'redundant-mbd verify RESULT' (cumulative s):"]
        lines += [
            f"  {s:6.3f}  {name}"
            for s, name in _heaviest_imports(rows["redundant-mbd verify RESULT"], 6)
        ]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    args.out.write_text(text)


if __name__ == "__main__":
    main()
