"""Compiled (numba) kernels for the solver's hot loop: fused, batched evaluation and projection.

Per candidate trajectory (one thread per block of candidates), the kernels rebuild ``q``, ``q'`` and
``q''`` at the path points from the coefficients, walk both chains and reduce on the fly, with
every inner loop running over the path points so that LLVM vectorises it (AVX2/AVX-512).
``sin``/``cos`` are a branch-free Cody-Waite + minimax polynomial pair (fdlibm's kernels, float64,
error below 2 ulp for the joint angles seen here) because libm calls do not vectorise. No
``(samples x points x joints)`` temporaries are made: memory is per thread, ``O(points x joints)``.

The chain data are the arrays of :class:`~redundant_mbd.kinematics.SerialChain`, so every serial
revolute/prismatic chain is supported. :mod:`redundant_mbd.kinematics` and
:class:`~redundant_mbd.problem.MinTimeProblem`'s NumPy code are the reference these kernels are
tested against. numba is optional at import time: :data:`AVAILABLE` tells whether it is installed.
"""

from __future__ import annotations

import itertools
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .kinematics import DualChain, SerialChain

try:
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

#: Threads that evaluate candidates (disjoint ranges, the kernels release the GIL).
THREADS = max(1, int(os.environ.get("REDUNDANT_MBD_THREADS", os.cpu_count() or 1)))
_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None or _POOL._max_workers != THREADS:
        if _POOL is not None:
            _POOL.shutdown()
        _POOL = ThreadPoolExecutor(max_workers=THREADS, thread_name_prefix="redundant_mbd")
    return _POOL


# fdlibm: pi/2 in three parts for the Cody-Waite reduction, and the sin/cos kernels on [-pi/4, pi/4].
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


def chain_arrays(
    chain: SerialChain, dtype: type = np.float64, offset: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(rotations, translations, prismatic, identity)`` as contiguous arrays for the kernels.

    ``offset`` (3,) is subtracted from the world position of the chain's start: a common shift of
    both chains leaves the relative chain unchanged and keeps float32 magnitudes small.
    """
    identity = np.array([np.array_equal(r, np.eye(3)) for r in chain.rotations])
    translations = np.array(chain.translations, dtype=np.float64)
    if offset is not None:
        translations[0] -= offset
    return (
        np.ascontiguousarray(chain.rotations, dtype=dtype),
        np.ascontiguousarray(translations, dtype=dtype),
        np.ascontiguousarray(chain.prismatic, dtype=np.bool_),
        identity,
    )


# Cephes sinf/cosf: pi/2 in three parts (exact products with k up to 2^12) and the kernels.
_F = np.float32
_INV_PIO2_F, _HALF_F, _ONE_F = _F(0.636619772367581343), _F(0.5), _F(1.0)
_DP1_F, _DP2_F, _DP3_F = _F(1.5703125), _F(4.837512969970703125e-4), _F(7.54978995489188216e-8)
_SF1, _SF2, _SF3 = _F(-1.6666654611e-1), _F(8.3321608736e-3), _F(-1.9515295891e-4)
_CF1, _CF2, _CF3 = _F(4.166664568298827e-2), _F(-1.388731625493765e-3), _F(2.443315711809948e-5)


def _sincos(x):  # pragma: no cover - only its numba overload runs
    """(sin x, cos x); see the numba overload below."""
    return np.sin(x), np.cos(x)


if AVAILABLE:
    from numba import types
    from numba.extending import overload

    _FAST = {"nsz", "contract", "reassoc", "nnan", "ninf"}  # reductions only (no NaN inside)

    @njit(cache=True, inline="always")
    def _quadrant(s, c, n):
        """(sin x, cos x) from sin r, cos r of the reduced angle and the quadrant n = k mod 4."""
        sin = c if (n & 1) == 1 else s
        cos = s if (n & 1) == 1 else c
        if (n & 2) == 2:
            sin = -sin
        if ((n + 1) & 2) == 2:
            cos = -cos
        return sin, cos

    @overload(_sincos, inline="always")
    def _sincos_overload(x):
        """Branch-free sin/cos, so that loops over them vectorise; float32 or float64."""
        if isinstance(x, types.Float) and x.bitwidth == 32:

            def impl32(x):
                k = np.floor(x * _INV_PIO2_F + _HALF_F)
                r = ((x - k * _DP1_F) - k * _DP2_F) - k * _DP3_F
                z = r * r
                s = r + r * z * (_SF1 + z * (_SF2 + z * _SF3))
                c = _ONE_F - _HALF_F * z + z * z * (_CF1 + z * (_CF2 + z * _CF3))
                return _quadrant(s, c, np.int32(k) & 3)

            return impl32

        def impl64(x):
            k = np.floor(x * _INV_PIO2 + 0.5)
            r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
            z = r * r
            s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
            c = (
                1.0
                - 0.5 * z
                + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
            )
            return _quadrant(s, c, np.int64(k) & 3)

        return impl64

    @njit(cache=True)
    def _max_inplace(x):
        """Largest element of x (x is overwritten): a halving tree of elementwise maxima, which
        vectorises where a running maximum does not."""
        n = x.shape[0]
        while n > 1:
            h = (n + 1) // 2
            for i in range(n - h):
                a = x[i]
                b = x[i + h]
                x[i] = a if a > b else b
            n = h
        return x[0]

    @njit(cache=True, fastmath=_FAST)
    def _dot(a, b):
        acc = a[0] * b[0]
        for i in range(1, a.shape[0]):
            acc += a[i] * b[i]
        return acc

    @njit(cache=True)
    def _basis(coeffs, bt, out):
        """out[i] = sum_c coeffs[c] * bt[c, i] (one joint, all points)."""
        n_points = out.shape[0]
        c0 = coeffs[0]
        for i in range(n_points):
            out[i] = c0 * bt[0, i]
        for c in range(1, coeffs.shape[0]):
            cc = coeffs[c]
            for i in range(n_points):
                out[i] += cc * bt[c, i]

    @njit(cache=True)
    def _fk(q, rots, trans, prism, ident, rot, pos, axz, axo, want_axes):
        """Walk a chain at all points: q (n, N) -> rot (3, 3, N), pos (3, N); per-joint axes."""
        n_points = q.shape[1]
        for a in range(3):
            for i in range(n_points):
                pos[a, i] = trans[0, a]
            for b in range(3):
                for i in range(n_points):
                    rot[a, b, i] = rots[0, a, b]
        for k in range(prism.shape[0]):
            if want_axes:
                for a in range(3):
                    for i in range(n_points):
                        axz[k, a, i] = rot[a, 2, i]
                        axo[k, a, i] = pos[a, i]
            if prism[k]:
                for a in range(3):
                    for i in range(n_points):
                        pos[a, i] += rot[a, 2, i] * q[k, i]
            else:
                for i in range(n_points):
                    s, c = _sincos(q[k, i])
                    for a in range(3):
                        x = rot[a, 0, i]
                        y = rot[a, 1, i]
                        rot[a, 0, i] = x * c + y * s
                        rot[a, 1, i] = y * c - x * s
            for b in range(3):  # pos += rot @ t, skipping zero components (common in URDFs)
                tb = trans[k + 1, b]
                if tb != 0:
                    for a in range(3):
                        for i in range(n_points):
                            pos[a, i] += rot[a, b, i] * tb
            if not ident[k + 1]:
                f = rots[k + 1]
                for a in range(3):
                    for i in range(n_points):
                        r0 = rot[a, 0, i]
                        r1 = rot[a, 1, i]
                        r2 = rot[a, 2, i]
                        rot[a, 0, i] = r0 * f[0, 0] + r1 * f[1, 0] + r2 * f[2, 0]
                        rot[a, 1, i] = r0 * f[0, 1] + r1 * f[1, 1] + r2 * f[2, 1]
                        rot[a, 2, i] = r0 * f[0, 2] + r1 * f[1, 2] + r2 * f[2, 2]

    @njit(cache=True)
    def _relative(rot_b, pos_b, pos_a, desired_t, m, err):
        """err[a, i] = desired - R_B^T (p_A - p_B), rows a < m."""
        n_points = pos_a.shape[1]
        for a in range(m):
            for i in range(n_points):
                err[a, i] = desired_t[a, i] - (
                    rot_b[0, a, i] * (pos_a[0, i] - pos_b[0, i])
                    + rot_b[1, a, i] * (pos_a[1, i] - pos_b[1, i])
                    + rot_b[2, a, i] * (pos_a[2, i] - pos_b[2, i])
                )

    @njit(cache=True)
    def _corrections(err, rot_b, pos_a, axz, axo, pa, m, damping, jac, gram, x, dq):
        """dq (n_tool, N) = J^T (J J^T + damping I)^-1 err, J the tool arm's task Jacobian."""
        na = pa.shape[0]
        n_points = pos_a.shape[1]
        for k in range(na):
            prismatic = pa[k]
            for i in range(n_points):
                z0, z1, z2 = axz[k, 0, i], axz[k, 1, i], axz[k, 2, i]
                if prismatic:
                    w0, w1, w2 = z0, z1, z2
                else:
                    r0 = pos_a[0, i] - axo[k, 0, i]
                    r1 = pos_a[1, i] - axo[k, 1, i]
                    r2 = pos_a[2, i] - axo[k, 2, i]
                    w0 = z1 * r2 - z2 * r1
                    w1 = z2 * r0 - z0 * r2
                    w2 = z0 * r1 - z1 * r0
                # all three rows, unrolled (a runtime-length inner loop would stop vectorisation)
                jac[0, k, i] = rot_b[0, 0, i] * w0 + rot_b[1, 0, i] * w1 + rot_b[2, 0, i] * w2
                jac[1, k, i] = rot_b[0, 1, i] * w0 + rot_b[1, 1, i] * w1 + rot_b[2, 1, i] * w2
                jac[2, k, i] = rot_b[0, 2, i] * w0 + rot_b[1, 2, i] * w1 + rot_b[2, 2, i] * w2
        for a in range(6):
            for i in range(n_points):
                gram[a, i] = 0
        for k in range(na):
            for i in range(n_points):
                j0 = jac[0, k, i]
                j1 = jac[1, k, i]
                gram[0, i] += j0 * j0
                gram[1, i] += j0 * j1
                gram[3, i] += j1 * j1
            if m == 3:
                for i in range(n_points):
                    j0 = jac[0, k, i]
                    j1 = jac[1, k, i]
                    j2 = jac[2, k, i]
                    gram[2, i] += j0 * j2
                    gram[4, i] += j1 * j2
                    gram[5, i] += j2 * j2
        if m == 2:
            for i in range(n_points):
                g00 = gram[0, i] + damping
                g01 = gram[1, i]
                g11 = gram[3, i] + damping
                det = g00 * g11 - g01 * g01
                x[0, i] = (g11 * err[0, i] - g01 * err[1, i]) / det
                x[1, i] = (g00 * err[1, i] - g01 * err[0, i]) / det
        else:
            for i in range(n_points):
                g00 = gram[0, i] + damping
                g01 = gram[1, i]
                g02 = gram[2, i]
                g11 = gram[3, i] + damping
                g12 = gram[4, i]
                g22 = gram[5, i] + damping
                c00 = g11 * g22 - g12 * g12
                c01 = g02 * g12 - g01 * g22
                c02 = g01 * g12 - g02 * g11
                c11 = g00 * g22 - g02 * g02
                c12 = g01 * g02 - g00 * g12
                c22 = g00 * g11 - g01 * g01
                det = g00 * c00 + g01 * c01 + g02 * c02
                e0, e1, e2 = err[0, i], err[1, i], err[2, i]
                x[0, i] = (c00 * e0 + c01 * e1 + c02 * e2) / det
                x[1, i] = (c01 * e0 + c11 * e1 + c12 * e2) / det
                x[2, i] = (c02 * e0 + c12 * e1 + c22 * e2) / det
        for k in range(na):
            for i in range(n_points):
                dq[k, i] = jac[0, k, i] * x[0, i]
            for a in range(1, m):
                for i in range(n_points):
                    dq[k, i] += jac[a, k, i] * x[a, i]

    @njit(cache=True, nogil=True)
    def project_evaluate_block(
        ctrl,
        first,
        last,
        bt0,
        bt1,
        bt2,
        bt0s,
        fit,
        desired_s,
        desired_t,
        normals_t,
        axis,
        lim,
        iterations,
        damping,
        nb,
        rb,
        tb,
        pb,
        ib,
        ra,
        ta,
        pa,
        ia,
        out,
    ):
        """Project (``iterations`` Gauss-Newton steps on the tool arm) and evaluate candidates
        ``first`` to ``last - 1``, in place. Runs without the GIL: threads take disjoint ranges.

        Args:
            ctrl: Bernstein control points, (S, n, d); projected in place.
            first, last: The range of candidates to process.
            bt0, bt1, bt2: Bernstein rows and derivatives at the path points, transposed, (d, N).
            bt0s: Bernstein rows at the points the projection runs on (every ``stride``-th path
                point, the last included), (d, Ns).
            fit: Least-squares fit of values at those points onto control points, (d, Ns).
            desired_s: Desired path at those points, (m, Ns).
            desired_t: Desired path, (m, N).
            lim: Rows lower, upper, 1/velocity upper, 1/velocity lower, 1/acceleration upper,
                1/acceleration lower, (6, n).
            iterations: Gauss-Newton iterations (0: evaluate only).
            damping: Damping of the min-norm solve.
            normals_t: Path directions, (3, N) (ignored when ``axis`` is all zeros).
            axis: The tool axis in the tool TCP frame, (3,), or zeros (no orientation task).
            nb, rb, ...: Workpiece joint count and the two chains' arrays (:func:`chain_arrays`).
            out: (4, S) output: V, E, the position-limit violation and the largest angle between
                the tool axis and the path direction (0 without orientation task).
        """
        _, n_joints, d = ctrl.shape
        m, n_points = desired_t.shape
        n_sub = desired_s.shape[1]
        same = n_sub == n_points  # the projection runs on every path point
        na = n_joints - nb
        dt = ctrl.dtype
        # Thread-local copies of the arrays sliced in the loops: a view bumps its parent's
        # reference count atomically, and threads sharing a parent would contend on it.
        fit = fit.copy()
        rb = rb.copy()
        ra = ra.copy()
        local = ctrl[first:last].copy()
        values = np.empty((4, last - first))
        use_axis = axis[0] != 0 or axis[1] != 0 or axis[2] != 0
        q = np.empty((n_joints, n_points), dt)
        dd = np.empty(n_points, dt)
        rot_b = np.empty((3, 3, n_points), dt)
        pos_b = np.empty((3, n_points), dt)
        rot_a = np.empty((3, 3, n_points), dt)
        pos_a = np.empty((3, n_points), dt)
        err = np.empty((3, n_points), dt)
        # Buffers of the projection, at its points.
        qs = np.empty((n_joints, n_sub), dt)
        rot_bs = np.empty((3, 3, n_sub), dt)
        pos_bs = np.empty((3, n_sub), dt)
        rot_as = np.empty((3, 3, n_sub), dt)
        pos_as = np.empty((3, n_sub), dt)
        axz = np.empty((na, 3, n_sub), dt)
        axo = np.empty((na, 3, n_sub), dt)
        err_s = np.empty((3, n_sub), dt)
        jac = np.empty((3, na, n_sub), dt)
        gram = np.empty((6, n_sub), dt)  # 00 01 02 11 12 22
        x = np.empty((3, n_sub), dt)
        dq = np.empty((na, n_sub), dt)
        acc_v = np.empty(n_points, dt)
        acc_p = np.empty(n_points, dt)
        dummy = np.empty((1, 3, 1), dt)
        for s in range(last - first):
            c = local[s]
            if iterations > 0:
                for j in range(n_joints):
                    _basis(c[j], bt0s, qs[j])
                _fk(qs[:nb], rb, tb, pb, ib, rot_bs, pos_bs, dummy, dummy, False)
                for _ in range(iterations):
                    _fk(qs[nb:], ra, ta, pa, ia, rot_as, pos_as, axz, axo, True)
                    _relative(rot_bs, pos_bs, pos_as, desired_s, m, err_s)
                    _corrections(err_s, rot_bs, pos_as, axz, axo, pa, m, damping, jac, gram, x, dq)
                    for k in range(na):
                        for cc in range(d):
                            c[nb + k, cc] += _dot(fit[cc], dq[k])
                        _basis(c[nb + k], bt0s, qs[nb + k])
            if iterations > 0 and same:  # reuse what the projection computed at every point
                q[:] = qs
                rot_b[:] = rot_bs
                pos_b[:] = pos_bs
            else:
                for j in range(n_joints):
                    _basis(c[j], bt0, q[j])
                _fk(q[:nb], rb, tb, pb, ib, rot_b, pos_b, dummy, dummy, False)
            _fk(q[nb:], ra, ta, pa, ia, rot_a, pos_a, dummy, dummy, False)
            _relative(rot_b, pos_b, pos_a, desired_t, m, err)
            for i in range(n_points):
                dd[i] = err[0, i] * err[0, i]
            for a in range(1, m):
                for i in range(n_points):
                    dd[i] += err[a, i] * err[a, i]
            values[1, s] = np.sqrt(_max_inplace(dd))
            if use_axis:  # cos of the angle between R_B^T R_A axis and the path direction
                a0, a1, a2 = axis[0], axis[1], axis[2]
                for i in range(n_points):
                    w0 = rot_a[0, 0, i] * a0 + rot_a[0, 1, i] * a1 + rot_a[0, 2, i] * a2
                    w1 = rot_a[1, 0, i] * a0 + rot_a[1, 1, i] * a1 + rot_a[1, 2, i] * a2
                    w2 = rot_a[2, 0, i] * a0 + rot_a[2, 1, i] * a1 + rot_a[2, 2, i] * a2
                    cos = (
                        (rot_b[0, 0, i] * w0 + rot_b[1, 0, i] * w1 + rot_b[2, 0, i] * w2)
                        * normals_t[0, i]
                        + (rot_b[0, 1, i] * w0 + rot_b[1, 1, i] * w1 + rot_b[2, 1, i] * w2)
                        * normals_t[1, i]
                        + (rot_b[0, 2, i] * w0 + rot_b[1, 2, i] * w1 + rot_b[2, 2, i] * w2)
                        * normals_t[2, i]
                    )
                    dd[i] = -cos
                worst = -_max_inplace(dd)
                values[3, s] = np.arccos(min(1.0, max(-1.0, worst)))
            else:
                values[3, s] = 0.0
            for i in range(n_points):
                acc_v[i] = 0
                acc_p[i] = 0
            for j in range(n_joints):
                lo, hi = lim[0, j], lim[1, j]
                for i in range(n_points):
                    v = q[j, i]
                    a = lo - v
                    b = v - hi
                    a = a if a > b else b
                    acc_p[i] = a if a > acc_p[i] else acc_p[i]
                _basis(c[j], bt1, dd)
                iu, il = lim[2, j], lim[3, j]
                for i in range(n_points):
                    a = dd[i] * iu
                    b = dd[i] * il
                    a = a if a > b else b
                    a = a * a
                    acc_v[i] = a if a > acc_v[i] else acc_v[i]
                _basis(c[j], bt2, dd)
                iu, il = lim[4, j], lim[5, j]
                for i in range(n_points):
                    a = dd[i] * iu
                    b = dd[i] * il
                    a = a if a > b else b
                    acc_v[i] = a if a > acc_v[i] else acc_v[i]
            values[0, s] = _max_inplace(acc_v)
            values[2, s] = _max_inplace(acc_p)
        ctrl[first:last] = local
        out[:, first:last] = values


#: The projection keeps at least this many points per trajectory coefficient (a smaller stride is
#: used on short paths), so that its least-squares refit stays well overdetermined.
PROJECTION_POINTS_PER_COEFF = 4


def projection_points(n_points: int, stride: int, n_coeffs: int = 1) -> np.ndarray:
    """Indices of the path points a projection with ``stride`` runs on: every ``stride``-th point
    and the last one, with the stride lowered until there are at least
    ``PROJECTION_POINTS_PER_COEFF * n_coeffs`` points (or all of them)."""
    if stride < 1:
        raise ValueError(f"projection stride must be >= 1, got {stride}")
    need = min(n_points, PROJECTION_POINTS_PER_COEFF * n_coeffs)
    while True:
        idx = np.unique(np.r_[np.arange(0, n_points, stride), n_points - 1])
        if stride == 1 or len(idx) >= need:
            return idx
        stride -= 1


class FastChain:
    """The kernels bound to one relative chain, one path and one set of limits.

    The kernels take Bernstein control points (well scaled, so float32 is safe) instead of
    monomial coefficients: :meth:`evaluate` and :meth:`corrections` convert in float64 first.

    Args:
        chain: The relative chain.
        s: Path parameters, shape (N,).
        degree: Polynomial degree of the trajectories.
        to_control: Matrix mapping monomial coefficients to Bernstein control points (d x d):
            ``control = theta @ to_control.T``.
        desired: Desired path, shape (N, m).
        limits: Rows lower, upper, velocity upper, velocity lower, acceleration upper,
            acceleration lower; shape (6, n).
        precision: ``"float64"`` or ``"float32"`` arithmetic in the kernels.
        normals: Path directions (N, 3) of an orientation task, or None.
        tool_axis: Tool axis (3,) in the tool TCP frame that must follow ``normals``.
    """

    def __init__(
        self,
        chain: DualChain,
        s: np.ndarray,
        degree: int,
        to_control: np.ndarray,
        desired: np.ndarray,
        limits: np.ndarray,
        precision: str = "float64",
        normals: np.ndarray | None = None,
        tool_axis: np.ndarray | None = None,
    ) -> None:
        if not AVAILABLE:
            raise ImportError("numba is not installed: use backend='numpy'")
        from .basis import BernsteinBasis

        self.dtype = {"float64": np.float64, "float32": np.float32}[precision]
        self.nb = chain.n_workpiece
        offset = 0.5 * (chain.workpiece.translations[0] + chain.tool.translations[0])
        self.args = (
            *chain_arrays(chain.workpiece, self.dtype, offset),
            *chain_arrays(chain.tool, self.dtype, offset),
        )
        basis = BernsteinBasis(degree)
        self.to_control = np.asarray(to_control, dtype=np.float64)
        self.from_control = np.linalg.inv(self.to_control)
        rows = [basis.evaluate(s, k) for k in range(3)]
        self.bt = [np.ascontiguousarray(r.T, dtype=self.dtype) for r in rows]
        self._rows0 = rows[0]
        self._desired = np.asarray(desired, dtype=np.float64)
        self._subsets: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.desired_t = np.ascontiguousarray(desired.T, dtype=self.dtype)
        n_points = desired.shape[0]
        if normals is None or tool_axis is None:
            self.normals_t = np.zeros((3, n_points), dtype=self.dtype)
            self.axis = np.zeros(3, dtype=self.dtype)
        else:
            self.normals_t = np.ascontiguousarray(normals.T, dtype=self.dtype)
            self.axis = np.ascontiguousarray(tool_axis, dtype=self.dtype)
        lim = np.array(limits, dtype=np.float64)
        lim[2:] = 1.0 / lim[2:]  # the kernel multiplies by inverse limits
        self.limits = np.ascontiguousarray(lim, dtype=self.dtype)

    def subset(self, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(bt0s, fit, desired_s)`` of the projection on every ``stride``-th path point (the last
        point included): Bernstein rows (d, Ns), their least-squares fit (d, Ns), the path (m, Ns)."""
        if stride not in self._subsets:
            idx = projection_points(self._desired.shape[0], stride, self._rows0.shape[1])
            rows = self._rows0[idx]
            self._subsets[stride] = (
                np.ascontiguousarray(rows.T, dtype=self.dtype),
                np.ascontiguousarray(np.linalg.pinv(rows), dtype=self.dtype),
                np.ascontiguousarray(self._desired[idx].T, dtype=self.dtype),
            )
        return self._subsets[stride]

    @staticmethod
    def threads() -> int:
        """Threads the kernels run on (``REDUNDANT_MBD_THREADS``, default: the CPU count)."""
        return THREADS

    def project_evaluate(
        self, theta: np.ndarray, iterations: int, damping: float, stride: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Project a batch of monomial coefficients (S, n, d) and evaluate the result.

        The projection runs on every ``stride``-th path point (:func:`projection_points`); the
        evaluation always on every point.

        Returns:
            ``(theta_out, values)``: projected coefficients (float64, S x n x d) and ``[V, E,
            position violation, angle error]`` (4, S). Non-finite samples come back unchanged with NaN values.
        """
        theta = np.asarray(theta, dtype=np.float64)
        finite = np.isfinite(theta).all(axis=(1, 2))
        if not finite.all():
            safe = np.where(finite[:, None, None], theta, 0.0)
            theta_out, values = self.project_evaluate(safe, iterations, damping, stride)
            theta_out[~finite] = theta[~finite]
            values[:, ~finite] = np.nan
            return theta_out, values
        ctrl = np.ascontiguousarray(theta @ self.to_control.T, dtype=self.dtype)
        ctrl_out = ctrl.copy()
        n = ctrl.shape[0]
        values = np.empty((4, n))
        b0, b1, b2 = self.bt
        b0s, fit, desired_s = self.subset(stride)
        args = (
            b0,
            b1,
            b2,
            b0s,
            fit,
            desired_s,
            self.desired_t,
            self.normals_t,
            self.axis,
            self.limits,
            iterations,
            self.dtype(damping),
            self.nb,
            *self.args,
            values,
        )
        bounds = np.linspace(0, n, min(THREADS, n) + 1).astype(int)
        if len(bounds) == 2:
            project_evaluate_block(ctrl_out, 0, n, *args)
        else:
            jobs = [
                _pool().submit(project_evaluate_block, ctrl_out, int(a), int(b), *args)
                for a, b in itertools.pairwise(bounds)
            ]
            for job in jobs:
                job.result()
        theta_out = theta.copy()
        if iterations > 0:  # only the tool arm moved: add its change, keep the rest exact
            tool = slice(self.nb, theta.shape[1])
            delta = ctrl_out[:, tool].astype(np.float64) - ctrl[:, tool].astype(np.float64)
            theta_out[:, tool] += delta @ self.from_control.T
        return theta_out, values

    def evaluate(self, theta: np.ndarray) -> np.ndarray:
        """``[V, E, position violation, angle error]`` of a batch ``theta`` (S, n, d) -> (4, S)."""
        return self.project_evaluate(theta, 0, 0.0)[1]


__all__ = ["AVAILABLE", "FastChain", "chain_arrays", "projection_points"]
