"""Compiled (numba) kernels for the solver's hot loop: batched E(theta) and the projection.

Each kernel runs one candidate trajectory per thread (``prange`` over samples) and, per path point,
rebuilds ``q`` from the coefficients, walks both chains and reduces on the fly, so no
``(samples x points x joints)`` temporaries are made. The chain data are the arrays of
:class:`~redundant_mbd.kinematics.SerialChain`, so every serial revolute/prismatic chain is
supported. :mod:`redundant_mbd.kinematics` (NumPy) is the reference these kernels are tested against.

numba is optional at import time: :data:`AVAILABLE` tells whether it is installed.
"""

from __future__ import annotations

import numpy as np

try:
    from numba import njit, prange

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

from .kinematics import DualChain, SerialChain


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

    @njit(cache=True, inline="always")
    def _fk(q, rots, trans, prism, ident, rot, pos, axes_z, axes_o, want_axes):
        """Walk one chain at one configuration; writes rot (3, 3), pos (3,) and per-joint axes."""
        for a in range(3):
            pos[a] = trans[0, a]
            for b in range(3):
                rot[a, b] = rots[0, a, b]
        n = prism.shape[0]
        for k in range(n):
            if want_axes:
                for a in range(3):
                    axes_z[k, a] = rot[a, 2]
                    axes_o[k, a] = pos[a]
            qk = q[k]
            if prism[k]:
                for a in range(3):
                    pos[a] += rot[a, 2] * qk
            else:
                c = np.cos(qk)
                s = np.sin(qk)
                for a in range(3):
                    x = rot[a, 0]
                    y = rot[a, 1]
                    rot[a, 0] = x * c + y * s
                    rot[a, 1] = y * c - x * s
            t0, t1, t2 = trans[k + 1, 0], trans[k + 1, 1], trans[k + 1, 2]
            for a in range(3):
                pos[a] += rot[a, 0] * t0 + rot[a, 1] * t1 + rot[a, 2] * t2
            if not ident[k + 1]:
                for a in range(3):
                    r0, r1, r2 = rot[a, 0], rot[a, 1], rot[a, 2]
                    for b in range(3):
                        rot[a, b] = (
                            r0 * rots[k + 1, 0, b] + r1 * rots[k + 1, 1, b] + r2 * rots[k + 1, 2, b]
                        )

    @njit(cache=True, parallel=True)
    def max_error_kernel(theta, p0, desired, nb, rb, tb, pb, ib, ra, ta, pa, ia):
        """E for every sample: theta (S, n, d), p0 (N, d), desired (N, m) -> (S,)."""
        n_samples, n_joints, d = theta.shape
        n_points, m = desired.shape
        out = np.empty(n_samples)
        for s in prange(n_samples):
            q = np.empty(n_joints)
            rot_b = np.empty((3, 3))
            pos_b = np.empty(3)
            rot_a = np.empty((3, 3))
            pos_a = np.empty(3)
            dummy = np.empty((1, 3))
            worst = 0.0
            for i in range(n_points):
                for j in range(n_joints):
                    acc = 0.0
                    for k in range(d):
                        acc += theta[s, j, k] * p0[i, k]
                    q[j] = acc
                _fk(q[:nb], rb, tb, pb, ib, rot_b, pos_b, dummy, dummy, False)
                _fk(q[nb:], ra, ta, pa, ia, rot_a, pos_a, dummy, dummy, False)
                err2 = 0.0
                for a in range(m):
                    rel = (
                        rot_b[0, a] * (pos_a[0] - pos_b[0])
                        + rot_b[1, a] * (pos_a[1] - pos_b[1])
                        + rot_b[2, a] * (pos_a[2] - pos_b[2])
                    )
                    diff = desired[i, a] - rel
                    err2 += diff * diff
                if not err2 <= worst:  # also propagates NaN
                    worst = err2
            out[s] = np.sqrt(worst)
        return out

    @njit(cache=True, parallel=True)
    def project_kernel(
        theta, p0, fit, desired, iterations, damping, nb, rb, tb, pb, ib, ra, ta, pa, ia
    ):
        """Gauss-Newton projection of the tool arm's coefficients (see MinTimeProblem.project)."""
        n_samples, n_joints, d = theta.shape
        n_points, m = desired.shape
        na = n_joints - nb
        out = theta.copy()
        for s in prange(n_samples):
            q = np.empty(n_joints)
            rot_b = np.empty((3, 3))
            pos_b = np.empty(3)
            rot_a = np.empty((3, 3))
            pos_a = np.empty(3)
            axes_z = np.empty((na, 3))
            axes_o = np.empty((na, 3))
            dummy = np.empty((1, 3))
            jac = np.empty((3, na))
            delta = np.zeros((na, d))
            for _ in range(iterations):
                delta[:] = 0.0
                for i in range(n_points):
                    for j in range(n_joints):
                        acc = 0.0
                        for k in range(d):
                            acc += out[s, j, k] * p0[i, k]
                        q[j] = acc
                    _fk(q[:nb], rb, tb, pb, ib, rot_b, pos_b, dummy, dummy, False)
                    _fk(q[nb:], ra, ta, pa, ia, rot_a, pos_a, axes_z, axes_o, True)
                    e = np.zeros(3)
                    for a in range(m):
                        rel = (
                            rot_b[0, a] * (pos_a[0] - pos_b[0])
                            + rot_b[1, a] * (pos_a[1] - pos_b[1])
                            + rot_b[2, a] * (pos_a[2] - pos_b[2])
                        )
                        e[a] = desired[i, a] - rel
                    for k in range(na):
                        z0, z1, z2 = axes_z[k, 0], axes_z[k, 1], axes_z[k, 2]
                        if pa[k]:
                            w0, w1, w2 = z0, z1, z2
                        else:
                            r0 = pos_a[0] - axes_o[k, 0]
                            r1 = pos_a[1] - axes_o[k, 1]
                            r2 = pos_a[2] - axes_o[k, 2]
                            w0 = z1 * r2 - z2 * r1
                            w1 = z2 * r0 - z0 * r2
                            w2 = z0 * r1 - z1 * r0
                        for a in range(m):
                            jac[a, k] = rot_b[0, a] * w0 + rot_b[1, a] * w1 + rot_b[2, a] * w2
                    # gram = J J^T + damping I (m x m, m <= 3), solve gram x = e by Cramer's rule
                    g = np.zeros((3, 3))
                    for a in range(3):
                        g[a, a] = 1.0
                    for a in range(m):
                        for b in range(m):
                            acc = 0.0
                            for k in range(na):
                                acc += jac[a, k] * jac[b, k]
                            g[a, b] = acc
                        g[a, a] += damping
                    det = (
                        g[0, 0] * (g[1, 1] * g[2, 2] - g[1, 2] * g[2, 1])
                        - g[0, 1] * (g[1, 0] * g[2, 2] - g[1, 2] * g[2, 0])
                        + g[0, 2] * (g[1, 0] * g[2, 1] - g[1, 1] * g[2, 0])
                    )
                    x0 = (
                        e[0] * (g[1, 1] * g[2, 2] - g[1, 2] * g[2, 1])
                        - g[0, 1] * (e[1] * g[2, 2] - g[1, 2] * e[2])
                        + g[0, 2] * (e[1] * g[2, 1] - g[1, 1] * e[2])
                    ) / det
                    x1 = (
                        g[0, 0] * (e[1] * g[2, 2] - g[1, 2] * e[2])
                        - e[0] * (g[1, 0] * g[2, 2] - g[1, 2] * g[2, 0])
                        + g[0, 2] * (g[1, 0] * e[2] - e[1] * g[2, 0])
                    ) / det
                    x2 = (
                        g[0, 0] * (g[1, 1] * e[2] - e[1] * g[2, 1])
                        - g[0, 1] * (g[1, 0] * e[2] - e[1] * g[2, 0])
                        + e[0] * (g[1, 0] * g[2, 1] - g[1, 1] * g[2, 0])
                    ) / det
                    for k in range(na):
                        dq = jac[0, k] * x0
                        if m > 1:
                            dq += jac[1, k] * x1
                        if m > 2:
                            dq += jac[2, k] * x2
                        for c in range(d):
                            delta[k, c] += fit[c, i] * dq
                for k in range(na):
                    for c in range(d):
                        out[s, nb + k, c] += delta[k, c]
        return out


class FastChain:
    """The kernels bound to one :class:`~redundant_mbd.kinematics.DualChain`."""

    def __init__(self, chain: DualChain) -> None:
        if not AVAILABLE:
            raise ImportError("numba is not installed: use backend='numpy'")
        self.nb = chain.n_workpiece
        self.args = (*chain_arrays(chain.workpiece), *chain_arrays(chain.tool))

    def max_error(self, theta: np.ndarray, p0: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """E of a batch ``theta`` (S, n, d) -> (S,)."""
        return max_error_kernel(
            np.ascontiguousarray(theta, dtype=np.float64), p0, desired, self.nb, *self.args
        )

    def project(
        self,
        theta: np.ndarray,
        p0: np.ndarray,
        fit: np.ndarray,
        desired: np.ndarray,
        iterations: int,
        damping: float,
    ) -> np.ndarray:
        """Projected copy of a batch ``theta`` (S, n, d)."""
        return project_kernel(
            np.ascontiguousarray(theta, dtype=np.float64),
            p0,
            np.ascontiguousarray(fit),
            desired,
            iterations,
            damping,
            self.nb,
            *self.args,
        )


__all__ = ["AVAILABLE", "FastChain", "chain_arrays"]
