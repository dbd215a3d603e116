"""The bi-level baseline: its (sub)gradients against finite differences, and a reduced solve."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, THETA_RTOL, assert_reverified, require
from redundant_mbd.baselines import BilevelSettings, solve_bilevel
from redundant_mbd.baselines.bilevel import BilevelObjective


def _fd(fun, x, h=1e-6):
    grad = np.zeros_like(x)
    for idx in np.ndindex(*x.shape):
        dx = np.zeros_like(x)
        dx[idx] = h
        grad[idx] = (fun(x + dx) - fun(x - dx)) / (2 * h)
    return grad


def test_gradients_match_finite_differences(problem, guesses, rng):
    objective = BilevelObjective(problem)
    control = guesses[0].theta0 @ np.linalg.inv(objective.to_monomial).T
    control = control + rng.normal(scale=0.01, size=control.shape)
    _, grad_s, _ = objective.squared_error(control)
    fd_s = _fd(lambda c: objective.squared_error(c)[0], control)
    np.testing.assert_allclose(grad_s, fd_s, rtol=1e-5, atol=1e-9)
    # V is a max: away from ties its subgradient is the active term's gradient.
    _, grad_v = objective.speed_bound(control)
    fd_v = _fd(lambda c: objective.speed_bound(c)[0], control, h=1e-7)
    np.testing.assert_allclose(grad_v, fd_v, rtol=1e-4, atol=1e-6)
    assert np.count_nonzero(np.abs(grad_v).sum(axis=1)) == 1  # one active joint
    # And V agrees with the problem's closed form.
    v, _ = objective.speed_bound(control)
    assert v == pytest.approx(float(problem.speed_bound(objective.theta(control))), rel=THETA_RTOL)


def test_reduced_bilevel_solve_is_reverified(problem, guesses):
    result = solve_bilevel(problem, guesses[0].theta0, BilevelSettings(iterations=300))
    assert_reverified(result, problem)
    assert result.duration < guesses[0].duration
    q = problem.joint_positions(result.theta)
    assert np.all(q >= problem.lower[:, None] - 1e-9) and np.all(q <= problem.upper[:, None] + 1e-9)
    assert len(result.history["dual"]) == 300


def test_quick_benchmark_writes_its_report(tmp_path):
    require("casadi", "baselines")  # the benchmark runs every method, ipopt and cmaes too
    require("cma", "baselines")
    require("matplotlib", "plots")  # its plot
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "fanblade.py"),
            "--quick",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / "fanblade_quick.md").read_text()
    for method in (
        "mbd",
        "mbd-fast",
        "mbd-paper",
        "bilevel",
        "ipopt",
        "cmaes",
        "mbd-polish",
        "mbd-polish-bilevel",
    ):
        assert f"| {method} |" in text and f"## {method}\n" in text
    assert "## Goals" in text and "speed-up vs ipopt" in text
    import json

    report = json.loads((tmp_path / "fanblade_quick.json").read_text())
    assert len(report["methods"]["ipopt"]["runs"]) == 3
    png = (tmp_path / "fanblade_quick.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000
    # Rerunning one row into the report keeps the others and says so.
    again = tmp_path / "again"
    rerun = [
        sys.executable,
        str(ROOT / "benchmarks" / "fanblade.py"),
        "--from-json",
        str(tmp_path / "fanblade_quick.json"),
        "--out",
        str(again),
    ]
    proc = subprocess.run(
        [*rerun, "--rerun", "mbd-fast", "--reason", "a test"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    updated = json.loads((again / "fanblade_quick.json").read_text())
    assert updated["methods"]["ipopt"] == report["methods"]["ipopt"]
    assert list(updated["methods"]) == list(report["methods"])
    assert updated["reruns"][0]["methods"] == ["mbd-fast"]
    assert "Rows mbd-fast were run again on" in (again / "fanblade_quick.md").read_text()
    bad = subprocess.run([*rerun, "--rerun", "nope"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "unknown methods ['nope']" in bad.stderr


def test_cli_selects_the_bilevel_method(tmp_path, capsys):
    from conftest import FANBLADE
    from redundant_mbd.cli import main

    out = tmp_path / "bl.json"
    code = main(
        ["solve", str(FANBLADE), "--method", "bilevel", "--objective", "t_f", "--output", str(out)]
    )
    import json

    doc = json.loads(out.read_text())
    assert code == (
        0 if doc["feasible"] else 1
    )  # the exit status says whether it met the tolerance
    assert doc["method"] == "bilevel" and doc["settings"]["iterations"] == 5000
    assert main(["verify", str(out)]) == (0 if doc["feasible"] else 1)


def test_mbd_polish_never_worse_than_mbd(problem, guesses):
    from redundant_mbd import MBDSettings, solve_mbd_batch
    from redundant_mbd.baselines import POLISH_BILEVEL, solve_mbd_polish

    theta0 = np.stack([g.theta0 for g in guesses[:2]])
    settings = MBDSettings(steps=10, samples=32)
    plain = solve_mbd_batch(problem, theta0, settings, rng=0)
    polished = solve_mbd_polish(
        problem, theta0, settings, rng=0, polish=dataclasses.replace(POLISH_BILEVEL, iterations=400)
    )
    for a, b in zip(plain, polished, strict=True):
        assert b.feasible and b.duration <= a.duration + 1e-12
        assert b.initial_duration == a.initial_duration
        assert_reverified(b, problem)


@pytest.mark.parametrize("method", ["bilevel", "mbd-polish"])
def test_a_start_by_start_method_reports_each_start_as_it_ends(problem, guesses, method):
    """``bilevel`` (as ``ipopt`` and ``cmaes``) solves its starts in turn, and so does
    ``mbd-polish`` after its batched MBD: the progress display sees none done before the first,
    then one more after each, each with the start's answer."""
    from redundant_mbd import MBDSettings, solve

    views = []
    theta0 = np.stack([g.theta0 for g in guesses[:2]])
    results = solve(
        method,
        problem,
        theta0,
        MBDSettings(steps=3, samples=16),
        method_settings=BilevelSettings(iterations=3),
        progress=lambda states, elapsed: views.append((list(states), elapsed)),
    )
    assert [sum(s.done for s in states) for states, _ in views] == [0, 1, 2]
    last, elapsed = views[-1]
    assert elapsed >= 0.0
    for state, result in zip(last, results, strict=True):
        assert state.done and state.duration == result.duration
        assert state.max_error == result.max_error and state.feasible == result.feasible
