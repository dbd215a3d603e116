"""The MBD solver: improvement, feasibility, determinism, the adaptive weight and edge cases."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import assert_reverified
from redundant_mbd import (
    Arm,
    DualArm,
    InputError,
    MBDSettings,
    MinTimeProblem,
    solve_mbd,
    solve_mbd_batch,
)

SMALL = MBDSettings(steps=15, samples=48)


def test_reduced_budget_solve_meets_tolerance_and_lowers_tf(problem, guesses):
    guess = guesses[0]
    result = solve_mbd(problem, guess.theta0, SMALL, rng=0)
    assert result.feasible
    assert result.max_error <= problem.tolerance
    assert result.duration < 0.9 * guess.duration  # measured: about 25 % lower at this budget
    assert_reverified(result, problem)
    assert result.initial_duration == pytest.approx(guess.duration)
    assert len(result.history["duration"]) == SMALL.steps
    assert result.n_evaluations == 1 + SMALL.steps * (SMALL.samples + 1)


def test_same_seed_same_result(problem, guesses):
    a = solve_mbd(problem, guesses[1].theta0, dataclasses.replace(SMALL, steps=5), rng=7)
    b = solve_mbd(problem, guesses[1].theta0, dataclasses.replace(SMALL, steps=5), rng=7)
    c = solve_mbd(problem, guesses[1].theta0, dataclasses.replace(SMALL, steps=5), rng=8)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)
    # A Generator works too and is consumed, not reset.
    gen = np.random.default_rng(7)
    d = solve_mbd(problem, guesses[1].theta0, dataclasses.replace(SMALL, steps=5), rng=gen)
    np.testing.assert_array_equal(a.theta, d.theta)


def test_feasible_start_is_never_made_worse(problem, guesses):
    # A tiny budget without projection rarely finds anything better; elitism returns theta0 then.
    settings = MBDSettings(steps=2, samples=4, projection=False, spread=0.5)
    result = solve_mbd(problem, guesses[0].theta0, settings, rng=0)
    assert result.feasible
    assert result.duration <= guesses[0].duration + 1e-12


def _infeasible_start(problem, guess):
    theta = guess.theta0.copy()
    theta[3:, -1] += 0.02  # offset the tool arm's joints: E is about 5-8 cm
    assert problem.max_error(theta) > problem.tolerance
    return theta


def test_dual_ascent_grows_lambda_while_error_too_large(problem, guesses):
    theta = _infeasible_start(problem, guesses[0])
    settings = MBDSettings(
        steps=10,
        samples=16,
        projection=False,
        elitism=False,
        spread=1e-4,
        penalty_weight=0.5,
        dual_step=0.05,
    )
    result = solve_mbd(problem, theta, settings, rng=0)
    lam = result.history["penalty_weight"]
    err = result.history["max_error"]
    assert np.all(err > problem.tolerance)
    expected = 0.5 + 0.05 * np.cumsum(err / problem.tolerance - 1.0)
    # The same ten-odd steps summed in another order: a few ulp apart; a wrong rule is 5 % off.
    np.testing.assert_allclose(lam, expected, rtol=1e-9)
    assert np.all(np.diff(lam) > 0)
    assert not result.feasible


def test_printed_lambda_update_shrinks_lambda_while_error_too_large(problem, guesses):
    theta = _infeasible_start(problem, guesses[0])
    settings = MBDSettings.paper(steps=10, samples=16, penalty_weight=0.5, dual_step=0.5)
    result = solve_mbd(problem, theta, settings, rng=0)
    lam = result.history["penalty_weight"]
    assert np.all(np.diff(lam) <= 0) and lam[-1] < 0.5


def test_paper_settings(problem, guesses):
    settings = MBDSettings.paper(steps=5, samples=16)
    assert settings.coordinates == "monomial" and not settings.projection
    result = solve_mbd(problem, guesses[0].theta0, settings, rng=0)
    assert np.all(np.isfinite(result.theta))
    assert result.source == "iterate"
    assert_reverified(result, problem)


def test_all_equal_costs_do_not_break_the_weights(problem, guesses):
    # With the paper's noise, the last step draws zero noise: every sample is equal (std = 0).
    settings = MBDSettings(steps=3, samples=8, noise="paper")
    result = solve_mbd(problem, guesses[0].theta0, settings, rng=0)
    assert np.all(np.isfinite(result.theta)) and result.feasible


def test_returned_theta_respects_position_limits(scene, guesses):
    # Limit a workpiece joint to +-1 mrad around its held value: samples that move it further
    # violate the limit, must get no weight and can never be returned.
    theta0 = guesses[0].theta0
    q_hold = guesses[0].q_workpiece
    spec = scene.workpiece_arm
    lower, upper = np.full(3, -2 * np.pi), np.full(3, 2 * np.pi)
    lower[0], upper[0] = q_hold[0] - 1e-3, q_hold[0] + 1e-3
    work = Arm.from_urdf(
        spec.urdf,
        spec.tcp_frame,
        spec.acceleration_limits,
        base_xyz=spec.base_xyz,
        position_limits=(lower, upper),
    )
    problem = MinTimeProblem(DualArm(scene.dual_arm.tool, work), scene.path, scene.tolerance)
    result = solve_mbd(problem, theta0, MBDSettings(steps=5, samples=32, spread=0.05), rng=0)
    q = problem.joint_positions(result.theta)
    assert lower[0] <= q[0].min() and q[0].max() <= upper[0]
    assert result.feasible
    assert result.duration < guesses[0].duration  # the other joints still improve it


def test_callback_receives_every_step(problem, guesses):
    seen = []
    solve_mbd(
        problem,
        guesses[0].theta0,
        MBDSettings(steps=4, samples=8),
        rng=0,
        callback=lambda step, entry: seen.append((step, sorted(entry))),
    )
    assert [s for s, _ in seen] == [0, 1, 2, 3]
    assert seen[0][1] == ["best_duration", "duration", "max_error", "n_feasible", "penalty_weight"]


@pytest.mark.parametrize(
    "key,value",
    [
        ("steps", 0),
        ("samples", 1),
        ("temperature", 0.0),
        ("spread", -1.0),
        ("beta_end", 1.5),
        ("noise", "loud"),
        ("coordinates", "cartesian"),
        ("dual_step", -0.1),
        ("steps", 2.5),
    ],
)
def test_settings_validation(key, value):
    with pytest.raises(InputError, match=key):
        MBDSettings(**{key: value})


def test_batch_equals_single_starts(problem, guesses):
    settings = MBDSettings(steps=6, samples=24)
    theta0 = np.stack([g.theta0 for g in guesses])
    batch = solve_mbd_batch(problem, theta0, settings, rng=3)
    for guess, res in zip(guesses, batch, strict=True):
        single = solve_mbd(problem, guess.theta0, settings, rng=3)
        np.testing.assert_array_equal(res.theta, single.theta)
        assert res.duration == single.duration and res.source == single.source
        np.testing.assert_array_equal(
            res.history["penalty_weight"], single.history["penalty_weight"]
        )


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_precisions_agree_and_verify_in_float64(problem, guesses, precision):
    result = solve_mbd(
        problem, guesses[0].theta0, MBDSettings(steps=8, samples=32, precision=precision), rng=0
    )
    assert_reverified(
        result, problem
    )  # the NumPy float64 reference, whatever the kernels' precision
    assert result.feasible and result.duration < guesses[0].duration


def test_penalty_cost_is_the_papers_cost_plus_the_angle_term(spatial_urdf, problem):
    from conftest import make_orientation_problem
    from redundant_mbd.solvers import penalty_cost

    v, e, a = np.array([0.5, 2.0]), np.array([0.004, 0.007]), np.array([0.05, 0.2])
    # Without an orientation task: R = V / V0 + lambda (E / tol - 1), the angle ignored.
    got = penalty_cost(problem, v, e, a, 2.0, 3.0, 5.0)
    # costs of order 1 from a few float64 operations: equal to well below 1e-12
    np.testing.assert_allclose(got, v / 2.0 + 3.0 * (e / problem.tolerance - 1.0), rtol=1e-12)
    oriented, _ = make_orientation_problem(spatial_urdf, tol=0.1)
    got = penalty_cost(oriented, v, e, a, 2.0, 3.0, 5.0)
    expected = v / 2.0 + 3.0 * (e / oriented.tolerance - 1.0) + 5.0 * (a / 0.1 - 1.0)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    # With a clearance excess: its hinge times its weight (nothing where it is <= 0).
    x = np.array([-0.5, 0.25])
    got = penalty_cost(oriented, v, e, a, 2.0, 3.0, 5.0, x, 7.0)
    np.testing.assert_allclose(got, expected + 7.0 * np.array([0.0, 0.25]), rtol=1e-12)


def test_the_former_module_and_result_name_are_gone_and_the_new_ones_resolve():
    """0.1.0's shims are gone (CHANGELOG.md): ``redundant_mbd.mbd``, ``MBDResult``,
    ``redundant_mbd.baselines.methods``; every name the package lists resolves, lazily."""
    import importlib

    import redundant_mbd
    from redundant_mbd import solvers

    for gone in ("redundant_mbd.mbd", "redundant_mbd.baselines.methods"):
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(gone)
    with pytest.raises(AttributeError, match=r"MBDResult.*its names"):
        _ = redundant_mbd.MBDResult
    for name in redundant_mbd.__all__:
        assert getattr(redundant_mbd, name) is not None
    assert redundant_mbd.solve_scp is solvers.solve_scp and redundant_mbd.solve is solvers.solve
    assert sorted(dir(redundant_mbd)) == sorted(
        n for n in redundant_mbd.__all__ if n != "__version__"
    )
