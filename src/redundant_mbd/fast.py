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

import numpy as np

from .kinematics import DualChain, SerialChain

try:
    from numba import get_num_threads, njit, prange

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

#: Candidates per work block of a thread (amortises the per-block scratch allocation).
BLOCK = 8

# fdlibm: pi/2 in three parts for the Cody-Waite reduction, and the sin/cos kernels on [-pi/4, pi/4].
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


def chain_arrays(chain: SerialChain) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(rotations, translations, prismatic, identity)`` as contiguous arrays for the kernels."""
    identity = np.array([np.array_equal(r, np.eye(3)) for r in chain.rotations])
    return (
        np.ascontiguousarray(chain.rotations, dtype=np.float64),
        np.ascontiguousarray(chain.translations, dtype=np.float64),
        np.ascontiguousarray(chain.prismatic, dtype=np.bool_),
        identity,
    )


if AVAILABLE:
    _FAST = {"nsz", "contract", "reassoc", "nnan", "ninf"}  # reductions only (no NaN inside)

    @njit(cache=True, inline="always")
    def _sincos(x):
        """(sin x, cos x), branch-free so that loops over it vectorise."""
        k = np.floor(x * _INV_PIO2 + 0.5)
        r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
        z = r * r
        s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
        c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
        n = np.int64(k) & 3
        swap = (n & 1) == 1
        sin = c if swap else s
        cos = s if swap else c
        if (n & 2) == 2:
            sin = -sin
        if ((n + 1) & 2) == 2:
            cos = -cos
        return sin, cos

    @njit(cache=True, fastmath=_FAST)
    def _minmax(x):
        lo = x[0]
        hi = x[0]
        for i in range(1, x.shape[0]):
            lo = min(lo, x[i])
            hi = max(hi, x[i])
        return lo, hi

    @njit(cache=True, fastmath=_FAST)
    def _max(x):
        hi = x[0]
        for i in range(1, x.shape[0]):
            hi = max(hi, x[i])
        return hi

    @njit(cache=True)
    def _basis(theta_j, pt, out):
        """out[i] = sum_c theta_j[c] * pt[c, i] (one joint, all points)."""
        n_points = out.shape[0]
        for i in range(n_points):
            out[i] = 0.0
        for c in range(theta_j.shape[0]):
            tc = theta_j[c]
            for i in range(n_points):
                out[i] += tc * pt[c, i]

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
            t0, t1, t2 = trans[k + 1, 0], trans[k + 1, 1], trans[k + 1, 2]
            for a in range(3):
                for i in range(n_points):
                    pos[a, i] += rot[a, 0, i] * t0 + rot[a, 1, i] * t1 + rot[a, 2, i] * t2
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

    @njit(cache=True, parallel=True)
    def evaluate_kernel(theta, pt0, pt1, pt2, desired_t, lim, nb, rb, tb, pb, ib, ra, ta, pa, ia):
        """V, E and the position-limit violation of every candidate.

        theta (S, n, d); pt0/pt1/pt2 (d, N) basis rows transposed; desired_t (m, N); lim (6, n)
        rows: lower, upper, velocity upper, velocity lower, acceleration upper, acceleration lower.
        """
        n_samples, n_joints, _ = theta.shape
        m, n_points = desired_t.shape
        out = np.empty((3, n_samples))
        n_blocks = (n_samples + BLOCK - 1) // BLOCK
        for blk in prange(n_blocks):
            q = np.empty((n_joints, n_points))
            d = np.empty(n_points)
            rot_b = np.empty((3, 3, n_points))
            pos_b = np.empty((3, n_points))
            rot_a = np.empty((3, 3, n_points))
            pos_a = np.empty((3, n_points))
            err = np.empty((3, n_points))
            e2 = np.empty(n_points)
            dummy = np.empty((1, 3, 1))
            for s in range(blk * BLOCK, min(n_samples, (blk + 1) * BLOCK)):
                v = 0.0
                viol = 0.0
                for j in range(n_joints):
                    _basis(theta[s, j], pt0, q[j])
                    lo, hi = _minmax(q[j])
                    viol = max(viol, lim[0, j] - lo, hi - lim[1, j])
                    _basis(theta[s, j], pt1, d)
                    lo, hi = _minmax(d)
                    v = max(v, (max(hi, 0.0) / lim[2, j]) ** 2, (min(lo, 0.0) / lim[3, j]) ** 2)
                    _basis(theta[s, j], pt2, d)
                    lo, hi = _minmax(d)
                    v = max(v, max(hi, 0.0) / lim[4, j], min(lo, 0.0) / lim[5, j])
                _fk(q[:nb], rb, tb, pb, ib, rot_b, pos_b, dummy, dummy, False)
                _fk(q[nb:], ra, ta, pa, ia, rot_a, pos_a, dummy, dummy, False)
                _relative(rot_b, pos_b, pos_a, desired_t, m, err)
                for i in range(n_points):
                    e2[i] = err[0, i] * err[0, i]
                for a in range(1, m):
                    for i in range(n_points):
                        e2[i] += err[a, i] * err[a, i]
                out[0, s] = v
                out[1, s] = np.sqrt(_max(e2))
                out[2, s] = max(viol, 0.0)
        return out

    @njit(cache=True, parallel=True)
    def correction_kernel(theta, pt0, desired_t, damping, nb, rb, tb, pb, ib, ra, ta, pa, ia):
        """Damped min-norm tool-joint corrections dq = J^T (J J^T + damping I)^-1 e per point.

        Returns dq, shape (S, n_tool, N); the least-squares refit is a matrix product outside.
        """
        n_samples, n_joints, _ = theta.shape
        m, n_points = desired_t.shape
        na = n_joints - nb
        out = np.empty((n_samples, na, n_points))
        n_blocks = (n_samples + BLOCK - 1) // BLOCK
        for blk in prange(n_blocks):
            q = np.empty((n_joints, n_points))
            rot_b = np.empty((3, 3, n_points))
            pos_b = np.empty((3, n_points))
            rot_a = np.empty((3, 3, n_points))
            pos_a = np.empty((3, n_points))
            axz = np.empty((na, 3, n_points))
            axo = np.empty((na, 3, n_points))
            err = np.empty((3, n_points))
            jac = np.empty((3, na, n_points))
            gram = np.empty((6, n_points))  # 00 01 02 11 12 22
            x = np.empty((3, n_points))
            dummy = np.empty((1, 3, 1))
            for s in range(blk * BLOCK, min(n_samples, (blk + 1) * BLOCK)):
                for j in range(n_joints):
                    _basis(theta[s, j], pt0, q[j])
                _fk(q[:nb], rb, tb, pb, ib, rot_b, pos_b, dummy, dummy, False)
                _fk(q[nb:], ra, ta, pa, ia, rot_a, pos_a, axz, axo, True)
                _relative(rot_b, pos_b, pos_a, desired_t, m, err)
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
                        for a in range(m):
                            jac[a, k, i] = (
                                rot_b[0, a, i] * w0 + rot_b[1, a, i] * w1 + rot_b[2, a, i] * w2
                            )
                gram[:, :] = 0.0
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
                        out[s, k, i] = jac[0, k, i] * x[0, i]
                    for a in range(1, m):
                        for i in range(n_points):
                            out[s, k, i] += jac[a, k, i] * x[a, i]
        return out


class FastChain:
    """The kernels bound to one :class:`~redundant_mbd.kinematics.DualChain` and one problem's
    basis rows and path.

    Args:
        chain: The relative chain.
        p0, p1, p2: Basis rows at the path points and their derivatives, shape (N, d).
        desired: Desired path, shape (N, m).
        lower, upper: Position limits, shape (n,).
        velocity_upper, velocity_lower, acceleration_upper, acceleration_lower: Two-sided limits,
            shape (n,) (lower ones negative).
    """

    def __init__(
        self,
        chain: DualChain,
        p0: np.ndarray,
        p1: np.ndarray,
        p2: np.ndarray,
        desired: np.ndarray,
        limits: np.ndarray,
    ) -> None:
        if not AVAILABLE:
            raise ImportError("numba is not installed: use backend='numpy'")
        self.nb = chain.n_workpiece
        self.args = (*chain_arrays(chain.workpiece), *chain_arrays(chain.tool))
        self.pt0 = np.ascontiguousarray(p0.T)
        self.pt1 = np.ascontiguousarray(p1.T)
        self.pt2 = np.ascontiguousarray(p2.T)
        self.desired_t = np.ascontiguousarray(desired.T)
        self.limits = np.ascontiguousarray(limits, dtype=np.float64)

    @staticmethod
    def threads() -> int:
        return int(get_num_threads())

    def evaluate(self, theta: np.ndarray) -> np.ndarray:
        """``[V, E, position violation]`` of a batch ``theta`` (S, n, d) -> (3, S).

        Rows of non-finite samples are NaN (the kernel itself assumes finite input).
        """
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        finite = np.isfinite(theta).all(axis=(1, 2))
        if not finite.all():
            safe = np.where(finite[:, None, None], theta, 0.0)
            out = self.evaluate(safe)
            out[:, ~finite] = np.nan
            return out
        return evaluate_kernel(
            theta, self.pt0, self.pt1, self.pt2, self.desired_t, self.limits, self.nb, *self.args
        )

    def corrections(self, theta: np.ndarray, damping: float) -> np.ndarray:
        """Tool-joint corrections at the path points, shape (S, n_tool, N)."""
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        return correction_kernel(theta, self.pt0, self.desired_t, damping, self.nb, *self.args)


__all__ = ["AVAILABLE", "FastChain", "chain_arrays"]
