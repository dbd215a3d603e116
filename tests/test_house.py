"""The house rules a reviewer can check (docs/architecture.md): no import circle, lower modules
never import higher ones, ``solvers`` never imports ``baselines`` at module level, one method
table, and functions and files of a readable size (with the known exceptions listed here, to be
split, and checked not to grow)."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

from conftest import ROOT

PACKAGE = ROOT / "src" / "redundant_mbd"

#: The floors of the house, bottom first: a module imports only modules of its floor or below
#: (by its first name under the package; ``__init__`` of the package itself is the top).
LAYERS = [
    [
        "exceptions",
        "constants",
        "_network",
        "_lazy",
        "cache",
        "files",
        "basis",
        "path",
        "decompose",
        "shapes",
        "spline",
        "jerk_segments",
        "turns",
        "cycle",
        "verification",
        "raster",
    ],
    [
        "robot",
        "urdf",
        "kinematics",
        "dual_arm",
        "plan_ends",
        "_emitter",
        "_kernelgen",
        "_sphere_kernel",
        "fast",
        "collision",
        "workers",
        "progress",
    ],
    ["problem", "projection", "initial_guess"],
    ["solvers", "baselines"],
    ["scene", "scene_keys", "results", "trajectory", "program", "sweep", "job", "viz"],
    ["cli"],
]

#: Functions over :data:`MAX_FUNCTION` lines still to be split, with their length today (none).
LONG_FUNCTIONS: dict[tuple[str, str], int] = {}
MAX_FUNCTION = 100
#: Files over :data:`MAX_FILE` lines still to be split, with their length today (none).
LONG_FILES: dict[str, int] = {}
MAX_FILE = 600


def _modules() -> dict[str, Path]:
    out = {}
    for file in PACKAGE.rglob("*.py"):
        parts = list(file.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = file
    return out


def _imports(modules: dict[str, Path], module_level_only: bool = False) -> dict[str, set[str]]:
    """Which of the package's modules each module imports (relative imports resolved; imports
    under ``if TYPE_CHECKING:`` left out: they never run)."""
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, file in modules.items():
        tree = ast.parse(file.read_text())
        package = name.split(".") if file.name == "__init__.py" else name.split(".")[:-1]
        skipped = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
                skipped |= {id(sub) for sub in ast.walk(node)}
        nodes = tree.body if module_level_only else list(ast.walk(tree))
        for node in nodes:
            if id(node) in skipped:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if not target.startswith("redundant_mbd"):
                    continue
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    graph[name].add(sub if sub in modules else target)
            elif isinstance(node, ast.Import):
                graph[name] |= {a.name for a in node.names if a.name.startswith("redundant_mbd")}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(graph)))
    try:
        for v in graph:
            if v not in index:
                visit(v)
    finally:
        sys.setrecursionlimit(limit)
    return out


def test_the_import_graph_reader_sees_a_circle():
    """The reader itself: a made-up pair that import each other is a circle, a chain is not."""
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_no_two_modules_import_each_other_not_even_inside_a_function():
    assert _cycles(_imports(_modules())) == []


def test_lower_floors_never_import_higher_ones():
    floor = {name: k for k, names in enumerate(LAYERS) for name in names}
    modules = _modules()
    listed = {m.split(".")[1] for m in modules if m.count(".") >= 1}
    assert listed <= set(floor), f"modules on no floor: {sorted(listed - set(floor))}"
    upward = []
    for name, targets in _imports(modules).items():
        if name == "redundant_mbd":
            continue
        here = floor[name.split(".")[1]]
        for target in targets:
            if target != "redundant_mbd" and floor[target.split(".")[1]] > here:
                upward.append(f"{name} -> {target}")
    assert upward == []


def test_solvers_never_import_baselines_at_module_level():
    graph = _imports(_modules(), module_level_only=True)
    crossing = [
        f"{name} -> {target}"
        for name, targets in graph.items()
        if name.startswith("redundant_mbd.solvers")
        for target in targets
        if target.startswith("redundant_mbd.baselines")
    ]
    assert crossing == []


def test_one_method_table_every_name_runs_through_it():
    from redundant_mbd import METHODS, solve
    from redundant_mbd.exceptions import InputError
    from redundant_mbd.solvers.methods import METHOD_TABLE

    assert tuple(METHOD_TABLE) == METHODS and len(set(METHODS)) == len(METHODS)
    assert all(spec.name == name for name, spec in METHOD_TABLE.items())
    with pytest.raises(InputError, match=r"unknown method 'nope'; choose one of scp, mbd-scp"):
        solve("nope", None, [[[0.0]]])


def _function_lengths() -> dict[tuple[str, str], int]:
    out = {}
    for file in PACKAGE.rglob("*.py"):
        rel = file.relative_to(PACKAGE).as_posix()
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                key = (rel, node.name)
                out[key] = max(out.get(key, 0), length)
    return out


def test_functions_and_files_stay_readable():
    """No function over 100 lines and no file over 600 but the ones listed (each no longer than
    it is today): a new long one fails here."""
    long = {k: v for k, v in _function_lengths().items() if v > MAX_FUNCTION}
    grown = {k: v for k, v in long.items() if v > LONG_FUNCTIONS.get(k, MAX_FUNCTION)}
    assert grown == {}
    files = {
        f.relative_to(PACKAGE).as_posix(): len(f.read_text().splitlines())
        for f in PACKAGE.rglob("*.py")
    }
    assert {k: v for k, v in files.items() if v > LONG_FILES.get(k, MAX_FILE)} == {}


def test_an_exported_name_wins_over_its_submodule():
    """``redundant_mbd.initial_guess`` is the function even after another module imported the
    submodule ``redundant_mbd.initial_guess`` (the import system binds it on the package), in a
    fresh interpreter so that nothing imported it before."""
    import subprocess

    code = (
        "import redundant_mbd, redundant_mbd.scene\n"
        "from redundant_mbd.initial_guess import tool_path_in_world\n"
        "from redundant_mbd import initial_guess\n"
        "print(callable(initial_guess), callable(redundant_mbd.initial_guess))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.split() == ["True", "True"]


def test_the_architecture_page_lists_the_floors():
    """docs/architecture.md's table of floors is :data:`LAYERS`, floor by floor."""
    import re

    rows = re.findall(r"^\| (\d) \| (.+?) \|", (ROOT / "docs/architecture.md").read_text(), re.M)
    documented = [sorted(n.strip("`/") for n in names.split(", ")) for _, names in rows]
    assert documented == [sorted(floor) for floor in LAYERS]
