"""The README's main job as a user runs it: ``redundant-mbd solve robots/fanblade.toml
--all-starts`` in fresh processes (start-up included), its table and its wall time.

    python benchmarks/default_solve.py          # writes benchmarks/results/default_solve.txt
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time

from _common import ROOT, machine

REPEAT = 3
OUT = ROOT / "benchmarks" / "results" / "default_solve.txt"


def main() -> None:
    walls, table = [], ""
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(REPEAT):
            command = [sys.executable, "-m", "redundant_mbd.cli", "solve"]
            command += [str(ROOT / "robots" / "fanblade.toml"), "--all-starts"]
            began = time.perf_counter()
            done = subprocess.run(
                [*command, "--output-dir", f"{tmp}/results"],
                capture_output=True,
                text=True,
                cwd=tmp,
            )
            walls.append(time.perf_counter() - began)
            if done.returncode != 0:
                raise SystemExit(f"the solve failed: {done.stderr.strip()}")
            table = table or done.stdout.replace(f"{tmp}/", "")
    text = (
        f"machine: {machine()}\n\n"
        "redundant-mbd solve robots/fanblade.toml --all-starts (the first of the runs):\n"
        f"{table.rstrip()}\n\n"
        f"wall from start to exit, a fresh process each, {REPEAT} runs: median "
        f"{statistics.median(walls):.2f} s (each: {', '.join(f'{w:.2f}' for w in walls)} s)\n"
    )
    print(text)
    OUT.write_text(text)


if __name__ == "__main__":
    main()
