"""The compiled kernels against the NumPy reference, on the planar and on a spatial chain."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import THETA_ATOL, THETA_RTOL, make_spatial_dual
from redundant_mbd import (
    BernsteinBasis,
    CartesianPath,
    MinTimeProblem,
    MonomialBasis,
    fast,
)

pytestmark = pytest.mark.skipif(
    not fast.AVAILABLE, reason="needs numba (a required dependency): pip install numba"
)


def _spatial_problem(spatial_urdf, backend, dim=3):
    dual = make_spatial_dual(spatial_urdf)
    # A reachable path: the relative positions of a smooth trajectory theta_true.
    theta_true = _smooth_theta(dual, np.random.default_rng(5))
    q = theta_true @ MonomialBasis(9).evaluate(np.linspace(0, 1, 60)).T
    pts = dual.chain.relative_position(q.T)[:, :dim]
    return MinTimeProblem(dual, CartesianPath(pts), 0.01, backend=backend), theta_true


def _smooth_theta(dual, rng, scale=0.4):
    change = BernsteinBasis(9).change_to(MonomialBasis(9))
    mid = 0.5 * (dual.lower + dual.upper)
    control = mid[:, None] + np.cumsum(rng.normal(scale=scale / 3, size=(dual.n_joints, 10)), 1)
    return control @ change.T


def _perturbed(theta_true, rng, n=16, scale=0.02):
    change = BernsteinBasis(9).change_to(MonomialBasis(9))
    return theta_true + rng.normal(scale=scale, size=(n, *theta_true.shape)) @ change.T


@pytest.mark.parametrize("dim", [2, 3])
def test_spatial_kernels_match_reference(spatial_urdf, rng, dim):
    fast_p, theta_true = _spatial_problem(spatial_urdf, "numba", dim)
    ref_p, _ = _spatial_problem(spatial_urdf, "numpy", dim)
    assert fast_p.backend == "numba" and ref_p.backend == "numpy"
    assert ref_p.max_error(theta_true) < THETA_ATOL
    theta = _perturbed(theta_true, rng)
    assert np.all(ref_p.max_error(theta) > 1e-3)
    np.testing.assert_allclose(fast_p.max_error(theta), ref_p.max_error(theta), atol=THETA_ATOL)
    # Compared in joint space: monomial coefficients reach 1e3 and amplify rounding. Near-singular
    # points of this random chain amplify it too, so the check is relative to the correction.
    q0 = ref_p.joint_positions(theta)
    dq_fast = ref_p.joint_positions(fast_p.project(theta, 1)) - q0
    dq_ref = ref_p.joint_positions(ref_p.project(theta, 1)) - q0
    scale = np.abs(dq_ref).max()
    np.testing.assert_allclose(dq_fast, dq_ref, atol=1e-6 * scale)
    np.testing.assert_allclose(
        fast_p.max_error(fast_p.project(theta, 2)),
        ref_p.max_error(ref_p.project(theta, 2)),
        rtol=1e-5,
    )


def test_planar_kernels_match_reference(scene, guesses, rng):
    ref_p = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numpy")
    fast_p = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numba")
    change = BernsteinBasis(9).change_to(ref_p.basis)
    theta = guesses[0].theta0 + rng.normal(scale=0.05, size=(32, 6, 10)) @ change.T
    np.testing.assert_allclose(fast_p.max_error(theta), ref_p.max_error(theta), atol=THETA_ATOL)
    ev_fast, ev_ref = fast_p.evaluate(theta), ref_p.evaluate(theta)
    np.testing.assert_allclose(ev_fast.speed_bound, ev_ref.speed_bound, rtol=THETA_RTOL)
    np.testing.assert_allclose(
        ev_fast.position_violation, ev_ref.position_violation, atol=THETA_ATOL
    )
    np.testing.assert_allclose(
        ref_p.joint_positions(fast_p.project(theta, 2)),
        ref_p.joint_positions(ref_p.project(theta, 2)),
        atol=THETA_ATOL,
    )


def test_float32_kernels_within_a_micrometre(scene, guesses, rng):
    ref_p = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numpy")
    f32 = MinTimeProblem(
        scene.dual_arm, scene.path, scene.tolerance, backend="numba", precision="float32"
    )
    change = BernsteinBasis(9).change_to(ref_p.basis)
    for guess in guesses:
        theta = guess.theta0 + rng.normal(scale=0.1, size=(256, 6, 10)) @ change.T
        theta = ref_p.project(theta, 2)  # near the path, as the solver's samples are
        ev32, ev64 = f32.evaluate(theta), ref_p.evaluate(theta)
        assert np.abs(ev32.max_error - ev64.max_error).max() < 1e-6
        np.testing.assert_allclose(ev32.speed_bound, ev64.speed_bound, rtol=1e-5)
        q32 = ref_p.joint_positions(f32.project(theta, 1))
        q64 = ref_p.joint_positions(ref_p.project(theta, 1))
        assert np.abs(q32 - q64).max() < 1e-5  # rad


def test_nan_sample_propagates(scene, guesses):
    fast_p = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numba")
    theta = np.stack([guesses[0].theta0, guesses[0].theta0])
    theta[1, 4, 3] = np.nan
    e = fast_p.max_error(theta)
    assert np.isfinite(e[0]) and np.isnan(e[1])


@pytest.mark.parametrize("stride", [2, 3, 7])
def test_subsampled_projection_matches_reference(scene, guesses, spatial_urdf, rng, stride):
    """The kernels' projection on every stride-th point equals the reference's, and the samples
    are still scored on every point."""
    from redundant_mbd.fast import projection_points

    idx = projection_points(scene.path.n_points, stride, 10)
    assert idx[0] == 0 and idx[-1] == scene.path.n_points - 1 and np.all(np.diff(idx) <= stride)
    assert len(projection_points(500, 4, 10)) == 126
    # Short paths keep at least 4 points per coefficient: the stride is lowered.
    assert len(projection_points(60, 7, 10)) >= 40 and len(projection_points(30, 3, 10)) == 30
    ref_p = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numpy")
    fast_p = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numba")
    change = BernsteinBasis(9).change_to(ref_p.basis)
    theta = guesses[0].theta0 + rng.normal(scale=0.05, size=(16, 6, 10)) @ change.T
    proj_fast, ev = fast_p.project_evaluate(theta, 2, stride=stride)
    proj_ref = ref_p.project(theta, 2, stride=stride)
    np.testing.assert_allclose(
        ref_p.joint_positions(proj_fast), ref_p.joint_positions(proj_ref), atol=THETA_ATOL
    )
    np.testing.assert_allclose(ev.max_error, ref_p.max_error(proj_ref), atol=THETA_ATOL)
    # A different stride is a different projection (it is not ignored), and it still projects.
    assert np.abs(proj_ref - ref_p.project(theta, 2)).max() > 1e-9
    assert np.all(ref_p.max_error(proj_ref) < 0.1 * ref_p.max_error(theta))
    # A spatial chain with a prismatic joint and rotated bases.
    fs, theta_true = _spatial_problem(spatial_urdf, "numba")
    rs, _ = _spatial_problem(spatial_urdf, "numpy")
    th = _perturbed(theta_true, rng)
    q0 = rs.joint_positions(th)
    dq_fast = rs.joint_positions(fs.project(th, 1, stride=stride)) - q0
    dq_ref = rs.joint_positions(rs.project(th, 1, stride=stride)) - q0
    np.testing.assert_allclose(dq_fast, dq_ref, atol=1e-6 * np.abs(dq_ref).max())
