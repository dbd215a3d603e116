"""The IPOPT and CMA-ES baselines (extra ``baselines``): the NLP's own constraint values against the
library's evaluators, and reduced solves that the float64 re-verification confirms."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import (
    THETA_ATOL,
    THETA_RTOL,
    assert_reverified,
    make_orientation_problem,
)
from redundant_mbd import CartesianPath, MinTimeProblem

pytest.importorskip("casadi", reason="needs casadi: pip install '.[baselines]'")
pytest.importorskip("cma", reason="needs cma: pip install '.[baselines]'")

from redundant_mbd import METHODS, solve
from redundant_mbd.baselines import (
    CMAESSettings,
    IpoptNLP,
    IpoptSettings,
    solve_cmaes,
    solve_ipopt,
)


@pytest.fixture(scope="module")
def reduced(scene, problem):
    """The fan-blade problem on 60 points resampled along the same parameter s (theta0 stays a
    valid start)."""
    s = np.linspace(0.0, 1.0, 60)
    pts = np.stack([np.interp(s, problem.path.s, col) for col in problem.desired.T], axis=1)
    return MinTimeProblem(scene.dual_arm, CartesianPath(pts), problem.tolerance)


def _check_constraints(nlp: IpoptNLP, problem: MinTimeProblem, x: np.ndarray) -> None:
    """Every block of ``g(x)`` against the library's own evaluators of ``theta(x)``."""
    theta = nlp.unpack(x)
    v0 = 0.7  # any positive scale: the blocks are ratios to V0
    g = nlp.constraints(x, v0)
    tau = x[-1]
    n = problem.n_joints
    block = {name: g[nlp.block_slice(name)] for name, _ in nlp.g_blocks}
    # Point-major rows, joints fastest.
    q = problem.joint_positions(theta)  # (n, N)
    np.testing.assert_allclose(block["position"].reshape(-1, n).T, q, rtol=0, atol=THETA_ATOL)
    # The error rows are e^2 / eps^2: compared as errors, in metres.
    errors = np.sqrt(block["error"]) * problem.tolerance
    np.testing.assert_allclose(errors, problem.tracking_errors(theta), rtol=0, atol=THETA_ATOL)
    # V's max terms: the largest velocity / acceleration row + tau is V / V0, the closed form.
    v_rows = np.concatenate(
        [block["velocity"], block["acceleration_upper"], block["acceleration_lower"]]
    )
    assert v_rows.max() + tau == pytest.approx(
        float(problem.speed_bound(theta)) / v0, rel=THETA_RTOL
    )
    # And the batched (compiled, float64) evaluator agrees on E and V.
    ev = problem.evaluate(theta[None], precision="float64")
    assert errors.max() == pytest.approx(float(ev.max_error[0]), rel=0, abs=THETA_ATOL)
    assert (v_rows.max() + tau) * v0 == pytest.approx(float(ev.speed_bound[0]), rel=THETA_RTOL)
    # The patience rule's V from the rows: V / V0 when the iterate is feasible, else inf.
    ver = problem.verify(theta)
    monitored = nlp.iterate_speed_bound(x, g)
    if ver.feasible:
        assert monitored * v0 == pytest.approx(ver.duration**2, rel=THETA_RTOL)
    else:
        assert monitored == np.inf
    if problem.normals is not None:
        np.testing.assert_allclose(
            np.arccos(np.clip(block["angle"], -1, 1)), problem.angle_errors(theta), atol=1e-6
        )


def test_nlp_constraints_match_the_evaluators(reduced, guesses, rng):
    nlp = IpoptNLP(reduced, IpoptSettings())
    theta = guesses[0].theta0 + rng.normal(scale=1e-3, size=guesses[0].theta0.shape)
    x = nlp.pack(theta)
    # pack/unpack change basis (monomial <-> Bernstein): compared as joint trajectories, in rad.
    np.testing.assert_allclose(
        reduced.joint_positions(nlp.unpack(x)), reduced.joint_positions(theta), atol=THETA_ATOL
    )
    _check_constraints(nlp, reduced, np.concatenate([x[:-1], [1.3]]))


def test_nlp_orientation_block(spatial_urdf):
    problem, theta = make_orientation_problem(spatial_urdf, tol=0.2)
    nlp = IpoptNLP(problem, IpoptSettings())
    rng = np.random.default_rng(5)
    x = nlp.pack(theta + rng.normal(scale=0.02, size=theta.shape))
    _check_constraints(nlp, problem, x)


def test_reduced_ipopt_solve_is_reverified_and_consistent(reduced, guesses):
    theta0 = guesses[0].theta0
    settings = IpoptSettings(max_iterations=40)
    nlp = IpoptNLP(reduced, settings)
    result = solve_ipopt(reduced, theta0, nlp=nlp)
    assert_reverified(result, reduced)
    assert result.feasible and result.duration < reduced.verify(theta0).duration
    assert result.settings is settings
    # The recorded iterates are IPOPT's (how many depends on the CasADi/MUMPS build: at most the
    # cap and its start): its constraints at the last one agree with the evaluators.
    final = nlp.recorder.iterates[-1]
    _check_constraints(nlp, reduced, final)
    assert 2 <= len(nlp.recorder.iterates) <= settings.max_iterations + 1
    assert len(result.history["duration"]) == len(nlp.recorder.iterates)


def test_patience_stops_ipopt_early(reduced, guesses):
    # Demand a 50 % better t_f every 5 iterations: IPOPT is asked to stop soon.
    settings = IpoptSettings(max_iterations=300, patience=5, min_improvement=0.5)
    nlp = IpoptNLP(reduced, settings)
    result = solve_ipopt(reduced, guesses[0].theta0, nlp=nlp)
    assert "User_Requested_Stop" in result.source
    assert 6 <= len(nlp.recorder.iterates) < 300
    assert result.feasible  # the start iterate is feasible and kept


def test_reduced_cmaes_solve_is_reverified(reduced, guesses):
    theta0 = guesses[0].theta0
    a = solve_cmaes(reduced, theta0, CMAESSettings(evaluations=600, seed=3))
    b = solve_cmaes(reduced, theta0, CMAESSettings(evaluations=600, seed=3))
    assert_reverified(a, reduced)
    assert a.feasible
    assert a.duration < reduced.verify(theta0).duration
    np.testing.assert_array_equal(a.theta, b.theta)  # seeded: reproducible
    assert 600 <= a.n_evaluations <= 600 + 2 * len(a.history["duration"]) + 20
    # MBD's box: every control point within theta0 +- spread (the projection moves the tool arm
    # only, so the workpiece arm's control points stay in the box).
    from redundant_mbd import BernsteinBasis

    to_control = np.linalg.inv(BernsteinBasis(9).change_to(reduced.basis)).T
    offset = (a.theta - theta0) @ to_control
    nb = reduced.dual_arm.chain.n_workpiece
    assert np.abs(offset[:nb]).max() <= 0.1 + 1e-9


def test_matching_settings_take_mbd_budget():
    from redundant_mbd import MBDSettings

    cma = CMAESSettings.matching(MBDSettings(steps=50, samples=32, spread=0.2, projection=False))
    assert (cma.evaluations, cma.spread, cma.projection_iterations) == (1600, 0.2, 0)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_by_name(method, reduced, guesses):
    """Each method on the reduced instance through the one entry point, re-verified."""
    from dataclasses import replace

    from redundant_mbd import MBDSettings
    from redundant_mbd.baselines import POLISH, BilevelSettings

    theta0 = np.stack([g.theta0 for g in guesses[:1]])
    small = {
        "bilevel": BilevelSettings(iterations=100),
        "ipopt": IpoptSettings(max_iterations=15),
        "cmaes": CMAESSettings(evaluations=300),
        "mbd-polish": replace(POLISH, max_iterations=15),
    }.get(method)
    settings = (
        MBDSettings.paper(steps=5) if method == "mbd-paper" else MBDSettings(steps=5, samples=16)
    )
    (result,) = solve(method, reduced, theta0, settings, rng=0, method_settings=small)
    assert_reverified(result, reduced)
    # Methods that keep their best feasible candidate (theta0 is one, or IPOPT's start iterate)
    # never return worse than the start; the primal-dual bilevel iterate and the printed
    # algorithm carry no such guarantee.
    if method not in ("mbd-paper", "bilevel"):
        assert result.feasible and result.duration <= result.initial_duration


def test_unknown_method(reduced, guesses):
    from redundant_mbd import InputError

    with pytest.raises(InputError, match="unknown method 'gradient'"):
        solve("gradient", reduced, guesses[0].theta0[None])


@pytest.mark.parametrize(
    ("method", "extra"),
    [
        ("ipopt", ["--iterations", "5"]),
        ("cmaes", ["--fast"]),
        ("mbd-polish", ["--iterations", "3"]),
    ],
)
def test_cli_methods_write_verifiable_results(method, extra, tmp_path):
    import json

    from conftest import FANBLADE
    from redundant_mbd.cli import main

    out = tmp_path / f"{method}.json"
    args = ["--method", method, *extra, "--objective", "t_f", "--output", str(out)]
    code = main(["solve", str(FANBLADE), *args])
    doc = json.loads(out.read_text())
    assert code == (0 if doc["feasible"] else 1)
    assert doc["method"] == method
    if method == "ipopt":
        assert doc["settings"]["max_iterations"] == 5
    if method == "cmaes":
        from redundant_mbd.cli import FAST_PRESET

        budget = FAST_PRESET["steps"] * FAST_PRESET["samples"]
        assert doc["settings"]["evaluations"] == budget  # the --fast budget, MBD's
    assert main(["verify", str(out)]) == code


def test_cli_baseline_overrides_reject_other_methods(tmp_path, capsys):
    from conftest import FANBLADE
    from redundant_mbd.cli import main

    out = tmp_path / "x.json"
    assert (
        main(
            [
                "solve",
                str(FANBLADE),
                "--method",
                "mbd",
                "--iterations",
                "5",
                "--objective",
                "t_f",
                "--output",
                str(out),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--iterations applies to" in err[0] and "not mbd" in err[0]
    assert not out.exists()
    code = main(["solve", str(FANBLADE), "--method", "bilevel", "--max-wall-time", "5"])
    assert code == 2 and "--max-wall-time applies to" in capsys.readouterr().err


def test_nlp_jerk_and_rest_blocks(scene, reduced, guesses, rng):
    """With ``jerk_limited`` and ``reachable_from_rest``: V / V0 from the NLP's rate blocks (the
    jerk block is ``ratio - tau**3``) is the problem's closed form, and a short IPOPT solve keeps
    both (re-verified: the exact reachability condition)."""
    from redundant_mbd.baselines.ipopt import RATE_BLOCKS

    opts = MinTimeProblem(
        scene.dual_arm, reduced.path, reduced.tolerance, jerk_limited=True, reachable_from_rest=True
    )
    nlp = IpoptNLP(opts, IpoptSettings())
    names = [name for name, _ in nlp.g_blocks]
    assert {"jerk", "rest_velocity", "rest_acceleration_upper"} <= set(names)
    theta = guesses[0].theta0 + rng.normal(scale=1e-3, size=guesses[0].theta0.shape)
    x = nlp.pack(theta)
    x[-1] = 1.3
    v0 = 0.7
    g = nlp.constraints(x, v0)
    block = {name: g[nlp.block_slice(name)] for name in names}
    tau = x[-1]
    values = [block[t].max() + tau for t in RATE_BLOCKS if t in block and t != "jerk"]
    values.append(np.cbrt(block["jerk"].max() + tau**3))
    assert max(values) * v0 == pytest.approx(float(opts.speed_bound(theta)), rel=THETA_RTOL)
    (result,) = solve(
        "ipopt", opts, guesses[0].theta0[None], method_settings=IpoptSettings(max_iterations=30)
    )
    ver = opts.verify(result.theta)
    assert ver.feasible and ver.rest_reachability <= 1.0 + 1e-9
    assert ver.duration <= float(opts.duration(guesses[0].theta0)) * (1 + 1e-12)
