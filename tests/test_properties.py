"""Property-based tests (hypothesis) of the problem functions, the evaluators and result files."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from conftest import REVERIFY_RTOL, THETA_ATOL, THETA_RTOL
from redundant_mbd import (
    Arm,
    BernsteinBasis,
    CartesianPath,
    DualArm,
    MBDSettings,
    MinTimeProblem,
    MonomialBasis,
    read_result,
    result_to_dict,
    solve_mbd,
    write_json_atomic,
)

SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
CHANGE = BernsteinBasis(9).change_to(MonomialBasis(9))


def _theta(seed: int, n: int, scale: float) -> np.ndarray:
    """A smooth random trajectory: Bernstein control points of a random walk."""
    rng = np.random.default_rng(seed)
    control = rng.uniform(-1, 1, (n, 1)) + np.cumsum(rng.normal(scale=scale, size=(n, 10)), 1)
    return control @ CHANGE.T


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(0.01, 0.5))
def test_speed_bound_is_invariant_under_time_reversal(problem, seed, scale):
    theta = _theta(seed, problem.n_joints, scale)
    q = problem.joint_positions(theta)
    reversed_theta = problem.fit(q[:, ::-1].copy())  # q(1 - s): exact for a degree-9 polynomial
    np.testing.assert_allclose(problem.joint_positions(reversed_theta), q[:, ::-1], atol=1e-8)
    assert problem.speed_bound(reversed_theta) == pytest.approx(
        problem.speed_bound(theta), rel=1e-6
    )


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), c=st.floats(0.2, 2.0))
def test_scaling_velocity_limits_scales_a_velocity_bound_duration(problem, seed, c):
    theta = _theta(seed, problem.n_joints, 0.05) * 5.0  # large motion: the velocity limits bind
    scaled = copy.copy(problem)
    scaled.velocity_upper = problem.velocity_upper * c
    scaled.velocity_lower = problem.velocity_lower * c
    d1, d2 = theta @ problem.p1.T, theta @ problem.p2.T
    vel = (np.abs(d1) / problem.velocity_upper[:, None]).max() ** 2
    acc = (np.abs(d2) / problem.acceleration_upper[:, None]).max()
    assume(vel > acc and vel / c**2 > acc)  # velocity-bound before and after the scaling
    assert scaled.duration(theta) == pytest.approx(problem.duration(theta) / c, rel=1e-9)


def _random_chain_urdf(rng: np.random.Generator, kinds: str, name: str) -> str:
    """A chain with random axes, origins and orientations; ``kinds``: "r"/"p" per joint."""
    joints, links = [], ['<link name="l0"/>']
    n = len(kinds)
    for k in range(n):
        kind = "prismatic" if kinds[k] == "p" else "revolute"
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        xyz = rng.uniform(-0.4, 0.4, 3)
        rpy = rng.uniform(-np.pi, np.pi, 3)
        links.append(f'<link name="l{k + 1}"/>')
        joints.append(
            f'<joint name="j{k + 1}" type="{kind}"><parent link="l{k}"/><child link="l{k + 1}"/>'
            f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
            f'<limit lower="-3" upper="3" velocity="2" effort="1"/></joint>'
        )
    links.append('<link name="tcp"/>')
    joints.append(
        f'<joint name="tcp_joint" type="fixed"><parent link="l{n}"/><child link="tcp"/>'
        '<origin xyz="0.1 0 0.05" rpy="0 0.2 0"/></joint>'
    )
    return f'<robot name="{name}">{"".join(links)}{"".join(joints)}</robot>'


#: Joint kinds (tool, workpiece, task dimension) of the random chains: the compiled kernel is
#: specialised on these (and on which constant entries are 0 or +-1, never the case for random
#: geometry), so a few kinds with random geometry cover the values without a compile per example.
RANDOM_KINDS = [("rrprrrr", "r", 3), ("rp", "rprrr", 2)]


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**32 - 1), kinds=st.sampled_from(RANDOM_KINDS))
def test_fast_evaluator_equals_reference_on_random_chains(tmp_path, seed, kinds):
    tool_kinds, work_kinds, dim = kinds
    na, nb = len(tool_kinds), len(work_kinds)
    rng = np.random.default_rng(seed)
    files = []
    for name, k in (("a", tool_kinds), ("b", work_kinds)):
        f = tmp_path / f"{name}{seed}.urdf"
        f.write_text(_random_chain_urdf(rng, k, name))
        files.append(f)
    tool = Arm.from_urdf(files[0], "tcp", [5.0] * na, base_rpy=rng.uniform(-1, 1, 3))
    work = Arm.from_urdf(files[1], "tcp", [5.0] * nb, base_xyz=rng.uniform(-1, 1, 3))
    dual = DualArm(tool, work)
    theta_true = _theta(seed, na + nb, 0.1)
    q = theta_true @ MonomialBasis(9).evaluate(np.linspace(0, 1, 50)).T
    path = CartesianPath(dual.chain.relative_position(q.T)[:, :dim])
    ref = MinTimeProblem(dual, path, 0.01, backend="numpy")
    fast = MinTimeProblem(dual, path, 0.01, backend="numba")
    # E = 0 on a path generated by FK of theta, E >= 0 everywhere.
    assert ref.max_error(theta_true) < THETA_ATOL
    theta = theta_true + rng.normal(scale=0.05, size=(6, na + nb, 10)) @ CHANGE.T
    e_ref = ref.evaluate(theta)
    e_fast = fast.evaluate(theta, "float64")
    assert np.all(e_ref.max_error >= 0)
    np.testing.assert_allclose(e_fast.max_error, e_ref.max_error, atol=THETA_ATOL)
    np.testing.assert_allclose(e_fast.speed_bound, e_ref.speed_bound, rtol=THETA_RTOL)
    np.testing.assert_allclose(e_fast.position_violation, e_ref.position_violation, atol=THETA_ATOL)


@settings(
    max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 1000))
def test_result_json_round_trip(scene, guesses, tmp_path, seed):
    problem = scene.problem
    result = solve_mbd(problem, guesses[0].theta0, MBDSettings(steps=2, samples=8), rng=seed)
    doc = result_to_dict(result, problem, str(scene.file), scene.tool_angles[0], seed)
    file = write_json_atomic(doc, tmp_path / f"r{seed}.json")
    back = read_result(file)
    # Every number read back is the solver's own, bit for bit (JSON floats round-trip exactly).
    np.testing.assert_array_equal(np.array(back["theta"]), result.theta)
    np.testing.assert_array_equal(np.array(back["theta0"]), result.theta0)
    assert (back["t_f"], back["max_error"], back["feasible"]) == (
        result.duration,
        result.max_error,
        result.feasible,
    )
    assert back["initial"] == {
        "t_f": result.initial_duration,
        "max_error": result.initial_max_error,
    }
    assert back["seed"] == seed and back["source"] == result.source
    assert MBDSettings(**back["settings"]) == result.settings
    for key, values in result.history.items():
        recorded = np.array([np.nan if v is None else v for v in back["history"][key]])
        np.testing.assert_array_equal(recorded, np.asarray(values, dtype=float))
    # And the file alone re-verifies: the same float64 check on the theta read back.
    assert problem.verify(np.array(back["theta"])).duration == pytest.approx(
        back["t_f"], rel=REVERIFY_RTOL
    )
