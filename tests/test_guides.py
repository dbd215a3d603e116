"""The guides' commands run as written (docs/your-own-cell.md, docs/troubleshooting.md,
docs/raster.md): each
``$ redundant-mbd ...`` line of a ``console`` block, in order, from a folder that sees the
repository's files as its root does (its outputs land there, not in the repository)."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys

import pytest

from conftest import ROOT

GUIDES = ("your-own-cell.md", "troubleshooting.md", "raster.md")
#: Commands that the guides show failing on purpose, with their exit code (2: a refusal).
EXPECTED_EXIT = {"redundant-mbd program results/fanblade_start0.json --out program": 2}
#: What each refusal must say (the guide's text explains it).
EXPECTED_ERROR = {"redundant-mbd program results/fanblade_start0.json --out program": "speed scale"}


def guide_commands(page: str) -> list[str]:
    text = (ROOT / "docs" / page).read_text()
    blocks = re.findall(r"^```console\n(.*?)^```", text, flags=re.DOTALL | re.MULTILINE)
    return [
        line[2:].strip() for block in blocks for line in block.splitlines() if line.startswith("$ ")
    ]


def test_the_guides_have_commands():
    for page in GUIDES:
        commands = guide_commands(page)
        assert commands and all(c.startswith("redundant-mbd ") for c in commands), page


@pytest.mark.slow
@pytest.mark.parametrize("page", GUIDES)
def test_guide_commands_run(page, tmp_path):
    for name in ("robots", "paths", "benchmarks"):
        (tmp_path / name).symlink_to(ROOT / name)
    for command in guide_commands(page):
        args = shlex.split(command)[1:]
        run = subprocess.run(
            [sys.executable, "-m", "redundant_mbd.cli", *args],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=600,
        )
        expected = EXPECTED_EXIT.get(command, 0)
        assert run.returncode == expected, f"{page}: {command}\n{run.stdout}\n{run.stderr}"
        assert "Traceback" not in run.stderr, f"{page}: {command}\n{run.stderr}"
        if command in EXPECTED_ERROR:
            assert len(run.stderr.strip().splitlines()) == 1, run.stderr
            assert EXPECTED_ERROR[command] in run.stderr, run.stderr


def test_guides_are_linked_from_the_readme():
    readme = (ROOT / "README.md").read_text()
    assert all(f"docs/{page}" in readme for page in GUIDES)
