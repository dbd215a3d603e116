"""The spatial examples as a user runs them: ``python examples/two_ur5_helix.py`` and
``python examples/panda_ur5_helix.py`` (the ``robots`` extra), each in a fresh process, their
tables and wall times (start-up, IK, both starts of the default method, re-verification).

    python benchmarks/examples.py           # writes benchmarks/results/examples.txt
"""

from __future__ import annotations

import subprocess
import sys
import time

from _common import ROOT, machine

EXAMPLES = ("two_ur5_helix.py", "panda_ur5_helix.py")
OUT = ROOT / "benchmarks" / "results" / "examples.txt"


def main() -> None:
    parts = [f"machine: {machine()}"]
    for name in EXAMPLES:
        began = time.perf_counter()
        done = subprocess.run(
            [sys.executable, str(ROOT / "examples" / name)], capture_output=True, text=True
        )
        wall = time.perf_counter() - began
        if done.returncode != 0:
            raise SystemExit(f"examples/{name} failed: {done.stderr.strip()}")
        parts.append(f"examples/{name}: wall {wall:.1f} s\n{done.stdout.rstrip()}")
    text = "\n\n".join(parts) + "\n"
    print(text)
    OUT.write_text(text)


if __name__ == "__main__":
    main()
