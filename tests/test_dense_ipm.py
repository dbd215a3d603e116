"""SCP's dense interior-point method (:mod:`redundant_mbd.solvers.scp.dense`) against clarabel
on random second-order cone programs of the subproblems' shape, its Nesterov-Todd scaling
against its definition, its infeasibility certificate, and its hand-over to clarabel."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

pytest.importorskip("numba", reason="needs numba (a required dependency): pip install numba")
pytest.importorskip(
    "clarabel", reason="needs clarabel (a required dependency): pip install clarabel"
)

from redundant_mbd.solvers.scp import _ipm_kernel, conic
from redundant_mbd.solvers.scp.conic import Matrices
from redundant_mbd.solvers.scp.dense import solve_dense


def _inside(rng, nl, size, count, margin=0.5):
    """A random point strictly inside ``R+^nl x Q^size x ... x Q^size``."""
    v = rng.standard_normal(nl + size * count)
    v[:nl] = np.abs(v[:nl]) + margin
    cones = v[nl:].reshape(count, size)
    cones[:, 0] = np.linalg.norm(cones[:, 1:], axis=1) + margin
    return v


def _program(rng, n=12, nl=30, size=4, count=5, p_zero=3):
    """``min q x + x diag(p) x / 2`` s.t. ``h - G x`` in K, feasible (``x0`` is strictly) and
    bounded (a box on every variable among the linear rows); a few dense linear rows."""
    x0 = rng.standard_normal(n)
    sparse_rows = sp.random(nl - 2 * n, n, density=0.3, random_state=rng).toarray()
    sparse_rows[:3] = rng.standard_normal((3, n))  # dense linear rows (the angle rows' kind)
    box = np.vstack([np.eye(n), -np.eye(n)])
    g = np.vstack([box, sparse_rows, rng.standard_normal((size * count, n))])
    s0 = _inside(rng, nl, size, count)
    h = g @ x0 + s0
    q = rng.standard_normal(n)
    p = np.abs(rng.standard_normal(n))
    p[:p_zero] = 0.0  # as t and the slacks: no quadratic term
    return sp.csc_matrix(g), h, q, p, nl, (size, count)


def _clarabel(g, h, q, p, nl, cones):
    x, status = conic.clarabel_solve(Matrices(g, h, q, p, nl, cones), {})
    return x, status


def _objective(x, q, p):
    return float(q @ x + 0.5 * (p * x) @ x)


@pytest.mark.parametrize("seed", range(8))
def test_random_programs_match_clarabel(seed):
    rng = np.random.default_rng(seed)
    g, h, q, p, nl, cones = _program(rng, count=seed % 4 * 3)
    x, status, iterations = solve_dense(g, h, q, p, nl, cones)
    ref, _ = _clarabel(g, h, q, p, nl, cones)
    assert status == 0 and x is not None and 0 < iterations < 80
    # Both solve to relative gaps of 1e-8: the objectives agree to that scale, and the point
    # is feasible to the residual tolerance (h - G x in K up to 1e-7 of the data's size).
    scale = max(1.0, abs(_objective(ref, q, p)))
    assert _objective(x, q, p) == pytest.approx(_objective(ref, q, p), abs=1e-6 * scale)
    s = h - g @ x
    tol = 1e-7 * max(1.0, float(np.abs(h).max()))
    assert s[:nl].min() >= -tol
    size, count = cones
    c = s[nl:].reshape(count, size)
    assert np.all(c[:, 0] - np.linalg.norm(c[:, 1:], axis=1) >= -tol)


def test_a_strongly_convex_program_has_clarabels_point():
    """With ``p >= 1`` everywhere the objective is 1-strongly convex, so two points within a
    gap ``g`` of the optimum are within ``2 sqrt(2 g)`` of each other (both solve to a relative
    gap of 1e-8; 1e-7 of the objective's scale leaves room for their residuals)."""
    g, h, q, p, nl, cones = _program(np.random.default_rng(99), p_zero=0)
    p = 1.0 + p
    x, status, _ = solve_dense(g, h, q, p, nl, cones)
    ref, _ = _clarabel(g, h, q, p, nl, cones)
    assert status == 0
    gap = 1e-7 * max(1.0, abs(_objective(ref, q, p)))
    assert np.linalg.norm(x - ref) <= 2.0 * np.sqrt(2.0 * gap)


def test_an_infeasible_program_is_certified():
    rng = np.random.default_rng(3)
    g, h, q, p, nl, cones = _program(rng)
    # x_0 <= -1 and -x_0 <= -1 (x_0 >= 1): no x has h - G x in K.
    row = np.zeros(g.shape[1])
    row[0] = 1.0
    g2 = sp.vstack([sp.csr_matrix(np.vstack([row, -row])), g]).tocsc()
    h2 = np.concatenate([[-1.0, -1.0], h])
    x, status, iterations = solve_dense(g2, h2, q, p, nl + 2, cones)
    assert x is None and status == 3 and iterations < 80
    assert _clarabel(g2, h2, q, p, nl + 2, cones)[0] is None


def test_the_scaling_maps_both_points_to_lambda():
    """Nesterov-Todd, against ``W`` written out as a matrix: ``W^2 z = s``, ``W z = W^-1 s =
    lam``, ``W W^-1 = I``, and the Jordan division inverts the product (the identities the
    Newton system is built on)."""
    rng = np.random.default_rng(0)
    nl, size, count = 3, 4, 2
    s, z = _inside(rng, nl, size, count, 0.1), _inside(rng, nl, size, count, 0.1)
    dl, v, eta, lam = np.empty(nl), np.empty((count, size)), np.empty(count), np.empty(len(s))
    assert _ipm_kernel._scale(s, z, nl, size, count, dl, v, eta, lam)
    # W as a matrix from its definition: diag(dl), and eta (2 v v' - J) per cone, v' J v = 1.
    w = np.zeros((len(s), len(s)))
    w[:nl, :nl] = np.diag(dl)
    j = np.diag([1.0] + [-1.0] * (size - 1))
    for c in range(count):
        o = nl + c * size
        w[o : o + size, o : o + size] = eta[c] * (2.0 * np.outer(v[c], v[c]) - j)
        assert v[c] @ j @ v[c] == pytest.approx(1.0, rel=1e-12)
    # The defining property, independent of lam: W^2 z = s (W symmetric positive definite).
    # The points stand 0.1 inside their cones, so s' J s and z' J z, under the square roots of
    # the scaling, are >= ~0.01 of |s|^2: a few hundred ulps of the entries at most.
    assert np.all(np.linalg.eigvalsh(w) > 0)
    np.testing.assert_allclose(w @ (w @ z), s, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(w @ z, lam, rtol=1e-10, atol=1e-12)
    winv_s = np.empty_like(s)
    _ipm_kernel._apply(s, winv_s, nl, size, count, dl, v, eta, True, 0)
    np.testing.assert_allclose(winv_s, lam, rtol=1e-10, atol=1e-12)
    wz = np.empty_like(s)
    u = rng.standard_normal(len(s))
    back = np.empty_like(u)
    _ipm_kernel._apply(u, wz, nl, size, count, dl, v, eta, False, 0)
    _ipm_kernel._apply(wz, back, nl, size, count, dl, v, eta, True, 0)
    np.testing.assert_allclose(back, u, atol=1e-12)
    prod, quot = np.empty_like(u), np.empty_like(u)
    _ipm_kernel._product(lam, u, prod, nl, size, count)
    _ipm_kernel._divide(lam, prod, quot, nl, size, count)
    np.testing.assert_allclose(quot, u, atol=1e-12)


def test_the_step_to_the_boundary_is_exact():
    rng = np.random.default_rng(1)
    nl, size, count = 2, 4, 3
    u = _inside(rng, nl, size, count)
    du = 3.0 * rng.standard_normal(len(u))
    a = _ipm_kernel._max_step(u, du, nl, size, count)
    assert np.isfinite(a) and a > 0

    def margin(point):
        c = point[nl:].reshape(count, size)
        return min(point[:nl].min(), (c[:, 0] - np.linalg.norm(c[:, 1:], axis=1)).min())

    assert margin(u + 0.999 * a * du) > 0 > margin(u + 1.001 * a * du)


def test_a_program_it_does_not_solve_goes_to_clarabel(monkeypatch):
    from redundant_mbd.solvers.scp import dense

    rng = np.random.default_rng(5)
    g, h, q, p, nl, cones = _program(rng, count=conic.DENSE_MIN_CONES)
    monkeypatch.setattr(dense, "MAX_ITERATIONS", 2)
    x, status = conic.dense_solve(Matrices(g, h, q, p, nl, cones), {})
    ref, _ = _clarabel(g, h, q, p, nl, cones)
    assert status == conic.STATUS_SOLVED
    np.testing.assert_allclose(x, ref)  # clarabel's own answer, handed back


def test_a_program_with_few_cones_goes_to_clarabel(monkeypatch):
    """Below ``DENSE_MIN_CONES`` error cones clarabel's sparse factorisation is the faster one
    (docs/benchmarks.md#a-dense-interior-point-method): the dense method is not called."""
    from redundant_mbd.solvers.scp import dense

    def never(*args):
        raise AssertionError("the dense method was called")

    monkeypatch.setattr(dense, "solve_dense", never)
    g, h, q, p, nl, cones = _program(np.random.default_rng(6), count=conic.DENSE_MIN_CONES - 1)
    x, status = conic.dense_solve(Matrices(g, h, q, p, nl, cones), {})
    np.testing.assert_allclose(x, _clarabel(g, h, q, p, nl, cones)[0])
    assert status == conic.STATUS_SOLVED


def test_a_program_of_the_wrong_shape_is_refused():
    """The compiled loop indexes without bounds checks: rows that are not ``n_linear`` plus the
    cones' (an equality row of clarabel's form, say) are refused before it runs."""
    g, h, q, p, nl, cones = _program(np.random.default_rng(7), count=conic.DENSE_MIN_CONES)
    with pytest.raises(ValueError, match="shapes do not fit"):
        solve_dense(g, h, q, p, nl - 1, cones)


_BLAS_CHECK = """
import json
from threadpoolctl import threadpool_info
from redundant_mbd.solvers.scp.dense import one_blas_thread

def counts():
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]

before = counts()
first, second = one_blas_thread(), one_blas_thread()
with first:  # in a fresh process: the kernel and its BLAS (SciPy's) are not loaded yet
    inside = counts()
    second.__enter__()
second_alone = counts()
second.__exit__(None, None, None)
print(json.dumps([before, inside, second_alone, counts()]))
"""


def test_blas_runs_on_one_thread_while_any_solve_is_inside():
    """In a fresh process (nothing loaded but NumPy's BLAS): inside, every BLAS, the one the
    compiled kernel calls included, runs on one thread; the limit holds while either of two
    overlapping callers (two starts in threads) is inside; the thread counts come back when the
    last one leaves."""
    pytest.importorskip("threadpoolctl")
    import json
    import subprocess
    import sys

    run = subprocess.run(
        [sys.executable, "-c", _BLAS_CHECK], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr
    before, inside, second_alone, after = json.loads(run.stdout)
    assert len(inside) > len(before)  # the kernel's BLAS was loaded inside
    assert set(inside) == {1} and set(second_alone) == {1}
    assert len(after) == len(inside) and max(after) == max(before)  # the counts come back
