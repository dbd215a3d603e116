"""The README's Python snippets run as written, in order, in one namespace (as qpsolvers'
``tests/test_readme.py`` does), and give what the README says they give."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import ROOT


def readme_snippets() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.DOTALL | re.MULTILINE)


def test_readme_has_the_three_snippets():
    snippets = readme_snippets()
    assert len(snippets) == 3
    assert "Scene.load" in snippets[0] and "Arm.from_urdf" in snippets[1]
    assert "import METHODS, solve" in snippets[2]


def test_readme_snippets_run(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)  # the snippets use paths relative to the repository
    namespace: dict[str, object] = {"__name__": "readme"}
    for k, snippet in enumerate(readme_snippets()):
        try:
            exec(compile(snippet, f"README.md snippet {k + 1}", "exec"), namespace)
        except Exception as exc:  # say which snippet broke
            pytest.fail(f"README snippet {k + 1} raised {type(exc).__name__}: {exc}")
    printed = capsys.readouterr().out.splitlines()
    # Snippet 1: a feasible answer, faster than theta0, re-verified.
    result, guess = namespace["result"], namespace["guess"]
    assert result.feasible and result.duration < guess.duration
    assert printed[0] == f"{result.duration} {result.max_error} {result.feasible}"
    # Snippet 2: the batch of four trajectories; the Jacobian is 6 x n.
    dual, theta = namespace["dual"], namespace["theta"]
    assert dual.relative_jacobian(namespace["q"]).shape == (6, dual.n_joints)
    assert dual.chain.relative_position(namespace["Q"]).shape == (100, 3)
    problem = namespace["problem"]
    assert problem is not namespace["scene"].problem  # snippet 2 made its own
    durations = problem.duration(theta)
    assert durations.shape == (4,) and np.all(np.diff(durations) > 0)  # larger turns take longer
    # Snippet 3: one re-verified result per start.
    results = namespace["results"]
    assert len(results) == 2 and all(r.feasible for r in results)
    assert printed[1] == str([round(r.duration, 3) for r in results])
    assert set(namespace["METHODS"]) >= {"mbd", "mbd-paper", "bilevel", "ipopt", "cmaes"}


def _anchors(markdown: str) -> set[str]:
    """GitHub's anchors of a page's headings: lower case, punctuation dropped, spaces to '-'."""
    headings = re.findall(r"^#+ (.+)$", markdown, flags=re.MULTILINE)
    return {re.sub(r"[^\w\- ]", "", h).strip().lower().replace(" ", "-") for h in headings}


@pytest.mark.parametrize(
    "page", ["README.md", "CONTRIBUTING.md", *sorted(p.name for p in (ROOT / "docs").glob("*.md"))]
)
def test_documentation_links_resolve(page):
    """Every relative link of the README, CONTRIBUTING and docs/ names a file that exists, and an
    anchor that is one of that page's headings."""
    file = ROOT / page if (ROOT / page).exists() else ROOT / "docs" / page
    text = file.read_text()
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    for link in links:
        if re.match(r"[a-z]+://", link):
            continue
        target, _, anchor = link.partition("#")
        path = (file.parent / target).resolve() if target else file
        assert path.exists(), f"{page}: {link} does not exist"
        if anchor:
            assert anchor in _anchors(path.read_text()), f"{page}: no heading for #{anchor}"
