"""The documentation's rendered blocks are their results files (``benchmarks/render_docs.py``):
a benchmark rerun that changes a number and a page that still shows the old one fail here."""

from __future__ import annotations

import importlib.util
import re

import pytest

from conftest import ROOT

_spec = importlib.util.spec_from_file_location(
    "render_docs", ROOT / "benchmarks" / "render_docs.py"
)
assert _spec is not None and _spec.loader is not None
render_docs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(render_docs)


def _block(file: str, select: str, body: str) -> str:
    fenced = body if file.endswith(".md") else f"```text\n{body}```\n"
    return f"<!-- results: {file}{select} -->\n{fenced}<!-- /results -->"


@pytest.mark.parametrize("page", render_docs.pages(), ids=lambda p: p.name)
def test_rendered_blocks_match_their_results_files(page):
    text = page.read_text()
    assert render_docs.render(text) == text, (
        f"{page.name}: a rendered block differs from its results file; run "
        "python benchmarks/render_docs.py"
    )


def test_the_docs_have_rendered_blocks():
    blocks = [m for p in render_docs.pages() for m in render_docs.BLOCK.finditer(p.read_text())]
    assert len(blocks) >= 5
    assert {m["file"] for m in blocks} >= {
        "benchmarks/results/scp.txt",
        "benchmarks/results/startup.txt",
    }


def test_a_changed_results_file_makes_the_page_differ(tmp_path):
    (tmp_path / "r.txt").write_text("machine: X\n\nfan: 8 starts\nscp 0.1358\n\nur5: 2 starts\n")
    page = "intro\n" + _block(
        "r.txt", " machine: ;; fan:", "machine: X\n\nfan: 8 starts\nscp 0.1358\n"
    )
    assert render_docs.render(page, tmp_path) == page  # as rendered
    (tmp_path / "r.txt").write_text("machine: X\n\nfan: 8 starts\nscp 0.1370\n\nur5: 2 starts\n")
    changed = render_docs.render(page, tmp_path)
    assert changed != page and "scp 0.1370" in changed and "ur5" not in changed
    assert changed.startswith("intro\n") and changed.endswith("<!-- /results -->")


def test_a_markdown_table_is_rendered_unfenced(tmp_path):
    table = "| method | t_f |\n| --- | --- |\n| scp | 0.136 |\n"
    (tmp_path / "r.md").write_text("# Report\n\nintro\n\n" + table + "\nmore\n")
    page = _block("r.md", " | method |", "stale\n")
    rendered = render_docs.render(page, tmp_path)
    assert rendered == _block("r.md", " | method |", table) and "```" not in rendered


def test_a_missing_file_or_paragraph_is_an_error(tmp_path):
    (tmp_path / "r.txt").write_text("fan: 1\n")
    with pytest.raises(render_docs.RenderError, match="no such results file"):
        render_docs.render(_block("nowhere.txt", "", ""), tmp_path)
    with pytest.raises(render_docs.RenderError, match="no paragraph starts with 'ur5:'"):
        render_docs.render(_block("r.txt", " ur5:", ""), tmp_path)


def test_no_results_file_number_is_copied_by_hand_into_a_code_block():
    """A code block that reproduces lines of a results file must be a rendered block: a block of
    three or more lines that all occur in one results file and is not rendered fails."""
    results = {
        p: set(p.read_text().splitlines()) for p in (ROOT / "benchmarks" / "results").glob("*.txt")
    }
    for page in render_docs.pages():
        text = render_docs.BLOCK.sub("", page.read_text())
        for body in re.findall(r"^```[a-z]*\n(.*?)^```", text, flags=re.DOTALL | re.MULTILINE):
            lines = [line for line in body.splitlines() if re.search(r"\d\.\d", line)]
            for file, known in results.items():
                copied = [line for line in lines if line in known]
                assert len(copied) < 3, f"{page.name}: a code block copies {file.name}; render it"


#: The pages of current results: outside their rendered blocks they state no measured time.
RESULTS_PAGES = ("README.md", "docs/benchmarks.md")
_TIME = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?:[–-]\d+(?:\.\d+)?)?\s?(?:s|ms)\b")


@pytest.mark.parametrize("page", RESULTS_PAGES)
def test_the_results_pages_type_no_time_by_hand(page):
    """A time typed into README.md or docs/benchmarks.md drifts from the next run; it belongs in a
    rendered block (current results) or in docs/history.md (what was measured once)."""
    text = render_docs.BLOCK.sub("", (ROOT / page).read_text())
    typed = [m.group(0) for m in _TIME.finditer(text)]
    assert not typed, f"{page}: times outside rendered blocks: {typed[:5]}"


def test_a_typed_time_is_found():
    text = "ran 12.9 s per start, 3 ms per solve, 17-25 s to compile; 5 mm, 10 starts"
    assert [m.group(0) for m in _TIME.finditer(text)] == ["12.9 s", "3 ms", "17-25 s"]
