"""Fill the documentation's rendered blocks from the benchmarks' results files, so that a number
in the docs is the number a benchmark wrote (``tests/test_docs_rendered.py`` fails when they
differ).

A rendered block in README.md or docs/*.md is::

    <!-- results: benchmarks/results/scp.txt machine: ;; fanblade: -->
    ```text
    ... (written by this script) ...
    ```
    <!-- /results -->

The file is relative to the repository's root. Without selectors the block is the whole file;
with them (separated by ``;;``) it is, for each selector in order, the paragraph of the file
(lines up to the next blank line) whose first line starts with it, paragraphs separated by a
blank line. A text file's block is fenced as above; a Markdown file's (``.md``, e.g. a table of
``benchmarks/results/fanblade.md``) is written as it is, between the two comment lines.

    python benchmarks/render_docs.py           # rewrite the blocks that differ
    python benchmarks/render_docs.py --check   # list them, exit 1 if any (what the test does)
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(
    r"(?P<head><!-- results: (?P<file>\S+)(?P<select>[^>]*?) -->\n)"
    r"(?P<body>.*?)"
    r"(?P<tail><!-- /results -->)",
    flags=re.DOTALL,
)
#: Between two selectors of a block.
SEPARATOR = ";;"


class RenderError(ValueError):
    """A block names a results file that does not exist, or a paragraph the file lacks."""


def pages(root: Path = ROOT) -> list[Path]:
    """The pages that may hold rendered blocks."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def selected(text: str, selectors: list[str], file: str) -> str:
    """The paragraphs of ``text`` that the selectors name (all of it without selectors)."""
    if not selectors:
        return text if text.endswith("\n") else text + "\n"
    paragraphs = [p.strip("\n") for p in re.split(r"\n\s*\n", text) if p.strip()]
    out = []
    for selector in selectors:
        found = [p for p in paragraphs if p.startswith(selector)]
        if not found:
            raise RenderError(f"{file}: no paragraph starts with {selector!r}")
        out.append(found[0])
    return "\n\n".join(out) + "\n"


def render(page: str, root: Path = ROOT) -> str:
    """``page`` with every rendered block filled from its results file."""

    def fill(match: re.Match[str]) -> str:
        file = match["file"]
        path = root / file
        if not path.is_file():
            raise RenderError(f"{file}: no such results file")
        selectors = [s.strip() for s in match["select"].split(SEPARATOR) if s.strip()]
        body = selected(path.read_text(), selectors, file)
        if path.suffix != ".md":
            body = f"```text\n{body}```\n"
        return match["head"] + body + match["tail"]

    return BLOCK.sub(fill, page)


def drifted(root: Path = ROOT) -> list[str]:
    """The pages whose rendered blocks differ from their results files."""
    return [
        str(p.relative_to(root))
        for p in pages(root)
        if render(p.read_text(), root) != p.read_text()
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only list the pages that differ")
    args = parser.parse_args()
    try:
        stale = drifted()
    except RenderError as exc:
        print(f"render_docs: error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        for page in stale:
            print(f"{page}: rendered blocks differ from their results files")
        return 1 if stale else 0
    for page in stale:
        path = ROOT / page
        path.write_text(render(path.read_text()))
        print(f"rendered {page}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
