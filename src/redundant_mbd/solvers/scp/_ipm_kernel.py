"""The compiled loop of :mod:`.dense`'s interior-point method (numba, ``nogil``: the starts of a
batch solve their subproblems in parallel threads).

Plain loops over the rows, BLAS for the cones' part of the normal matrix (``np.dot``) and LAPACK
for its Cholesky factor. ``W`` is the Nesterov-Todd scaling: on a nonnegative row the number
``dl = sqrt(s / z)``, on a second-order cone ``eta (2 v v' - J)`` with ``v' J v = 1``, ``J =
diag(1, -1, ..., -1)``, and ``W^-1 = (2 J v v' J - J) / eta``; ``lam = W z = W^-1 s``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .constants import DENSE_INFEASIBLE as INFEASIBLE_STATUS
from .constants import DENSE_NOT_SOLVED as FAILED
from .constants import DENSE_REDUCED as REDUCED
from .constants import DENSE_SOLVED as SOLVED


def _jit(function):
    """``function`` compiled by numba, cached on disk where numba finds a writable place."""
    try:
        return njit(cache=True, nogil=True)(function)
    except RuntimeError:  # no writable cache location: compiled once per process
        return njit(nogil=True)(function)


#: ``||G' z|| <= INFEASIBLE * (-h' z)`` with ``z`` in the cones: the iterate's ``z`` certifies that
#: no ``x`` has ``h - G x`` in the cones (Farkas), as clarabel's ``tol_infeas_rel``.
INFEASIBLE = 1e-8
#: The smallest diagonal shift (relative to the largest diagonal entry) tried on a normal matrix
#: that has no Cholesky factor (:func:`_factor`).
REGULARISATION = 1e-14
#: Iterative-refinement steps of each Newton solve on the normal equations.
REFINEMENT = 2
#: The fraction of the step to the cones' boundary that an iteration takes.
STEP_FRACTION = 0.99
#: A linear row with more nonzeros than this is added to the normal matrix by BLAS with the cones.
DENSE_ROW = 24


@_jit
def _scale(s, z, nl, size, count, dl, v, eta, lam):  # pragma: no cover - compiled
    """The scaling at ``(s, z)`` into ``dl, v, eta`` and ``lam``; False when a point left the
    cones' interior."""
    for i in range(nl):
        if s[i] <= 0.0 or z[i] <= 0.0:
            return False
        dl[i] = math.sqrt(s[i] / z[i])
        lam[i] = math.sqrt(s[i] * z[i])
    for c in range(count):
        o = nl + c * size
        s1, z1, sz = 0.0, 0.0, s[o] * z[o]
        for j in range(1, size):
            s1 += s[o + j] * s[o + j]
            z1 += z[o + j] * z[o + j]
            sz += s[o + j] * z[o + j]
        s1, z1 = math.sqrt(s1), math.sqrt(z1)
        # s' J s as (s0 - |s1|)(s0 + |s1|): no cancellation near the cone's boundary
        ss, zz = (s[o] - s1) * (s[o] + s1), (z[o] - z1) * (z[o] + z1)
        if ss <= 0.0 or zz <= 0.0 or s[o] <= 0.0 or z[o] <= 0.0:
            return False
        ns, nz = math.sqrt(ss), math.sqrt(zz)
        gamma = math.sqrt(0.5 * (1.0 + sz / (ns * nz)))
        # the scaling point w = (s/ns + J z/nz) / (2 gamma), then v = (w + e) / sqrt(2 (w0 + 1))
        w0 = (s[o] / ns + z[o] / nz) / (2.0 * gamma)
        f = 1.0 / math.sqrt(2.0 * (w0 + 1.0))
        v[c, 0] = (w0 + 1.0) * f
        for j in range(1, size):
            v[c, j] = (s[o + j] / ns - z[o + j] / nz) / (2.0 * gamma) * f
        eta[c] = math.sqrt(ns / nz)
    _apply(z, lam, nl, size, count, dl, v, eta, False, nl)
    return True


@_jit
def _apply(u, out, nl, size, count, dl, v, eta, inverse, first):  # pragma: no cover
    """``out = W u`` or ``W^-1 u`` on the rows from ``first`` (``nl``: the cones only)."""
    for i in range(first, nl):
        out[i] = u[i] / dl[i] if inverse else u[i] * dl[i]
    sign = -1.0 if inverse else 1.0
    for c in range(count):
        o = nl + c * size
        vu = v[c, 0] * u[o]
        for j in range(1, size):
            vu += sign * v[c, j] * u[o + j]
        f = 1.0 / eta[c] if inverse else eta[c]
        out[o] = f * (2.0 * vu * v[c, 0] - u[o])
        for j in range(1, size):
            out[o + j] = f * (2.0 * vu * sign * v[c, j] + u[o + j])


@_jit
def _product(u, w, out, nl, size, count):  # pragma: no cover
    """The Jordan product ``out = u o w``."""
    for i in range(nl):
        out[i] = u[i] * w[i]
    for c in range(count):
        o = nl + c * size
        acc = 0.0
        for j in range(size):
            acc += u[o + j] * w[o + j]
        for j in range(1, size):
            out[o + j] = u[o] * w[o + j] + w[o] * u[o + j]
        out[o] = acc


@_jit
def _divide(lam, r, out, nl, size, count):  # pragma: no cover
    """``out`` with ``lam o out = r``."""
    for i in range(nl):
        out[i] = r[i] / lam[i]
    for c in range(count):
        o = nl + c * size
        det, num = lam[o] * lam[o], lam[o] * r[o]
        for j in range(1, size):
            det -= lam[o + j] * lam[o + j]
            num -= lam[o + j] * r[o + j]
        x0 = num / det
        for j in range(1, size):
            out[o + j] = (r[o + j] - x0 * lam[o + j]) / lam[o]
        out[o] = x0


@_jit
def _max_step(u, du, nl, size, count):  # pragma: no cover
    """The largest ``a`` (inf when none) with ``u + a du`` in the cones, ``u`` inside."""
    a = math.inf
    for i in range(nl):
        if du[i] < 0.0:
            a = min(a, -u[i] / du[i])
    for c in range(count):
        o = nl + c * size
        qa, qb, qc = du[o] * du[o], u[o] * du[o], u[o] * u[o]
        for j in range(1, size):
            qa -= du[o + j] * du[o + j]
            qb -= u[o + j] * du[o + j]
            qc -= u[o + j] * u[o + j]
        # (u + a du)' J (u + a du) = qa a^2 + 2 qb a + qc, qc > 0: its smallest positive root
        if qa == 0.0:
            if qb < 0.0:
                a = min(a, -qc / (2.0 * qb))
            continue
        disc = qb * qb - qa * qc
        if disc < 0.0:
            continue
        root = math.sqrt(disc)
        big = -(qb + root) if qb >= 0.0 else -(qb - root)
        for cand in (big / qa, qc / big if big != 0.0 else math.inf):
            if cand > 0.0:
                a = min(a, cand)
    return a


@_jit
def _shift_inside(u, nl, size, count):  # pragma: no cover
    """``u`` moved along the cones' identity into their interior (CVXOPT's initial point)."""
    worst = -math.inf
    for i in range(nl):
        worst = max(worst, -u[i])
    for c in range(count):
        o = nl + c * size
        acc = 0.0
        for j in range(1, size):
            acc += u[o + j] * u[o + j]
        worst = max(worst, math.sqrt(acc) - u[o])
    if worst >= 0.0:
        step = 1.0 + worst
        for i in range(nl):
            u[i] += step
        for c in range(count):
            u[nl + c * size] += step


@_jit
def _times(indptr, indices, vals, gc, x, out, nl):  # pragma: no cover
    """``out = G x``."""
    for r in range(nl):
        acc = 0.0
        for k in range(indptr[r], indptr[r + 1]):
            acc += vals[k] * x[indices[k]]
        out[r] = acc
    if gc.shape[0]:
        out[nl:] = np.dot(gc, x)


@_jit
def _times_transposed(indptr, indices, vals, gc, u, out, nl):  # pragma: no cover
    """``out = G' u``."""
    out[:] = 0.0
    for r in range(nl):
        for k in range(indptr[r], indptr[r + 1]):
            out[indices[k]] += vals[k] * u[r]
    if gc.shape[0]:
        out += np.dot(gc.T, u[nl:])


@_jit
def _normal_matrix(
    indptr, indices, vals, sparse, gd, dense, p, dl, v, eta, nl, size, count, hmat, scaled
):  # pragma: no cover
    """``hmat = diag(p) + G' W^-2 G``. The ``sparse`` linear rows add their nonzeros' outer
    products; the cones' rows and the ``dense`` linear rows (``gd``: the cones' rows, then those)
    are scaled by ``W^-1`` into ``scaled`` and added as one BLAS product."""
    n = hmat.shape[0]
    hmat[:, :] = 0.0
    for i in range(n):
        hmat[i, i] = p[i]
    for r in sparse:
        w = 1.0 / (dl[r] * dl[r])
        for a in range(indptr[r], indptr[r + 1]):
            wa = w * vals[a]
            ia = indices[a]
            for b in range(indptr[r], indptr[r + 1]):
                hmat[ia, indices[b]] += wa * vals[b]
    for c in range(count):
        o = c * size
        f = 1.0 / eta[c]
        for col in range(n):
            vg = v[c, 0] * gd[o, col]
            for j in range(1, size):
                vg -= v[c, j] * gd[o + j, col]
            scaled[o, col] = f * (2.0 * vg * v[c, 0] - gd[o, col])
            for j in range(1, size):
                scaled[o + j, col] = f * (-2.0 * vg * v[c, j] + gd[o + j, col])
    for k in range(len(dense)):
        f = 1.0 / dl[dense[k]]
        o = count * size + k
        for col in range(n):
            scaled[o, col] = f * gd[o, col]
    if scaled.shape[0]:
        hmat += np.dot(scaled.T, scaled)


@_jit
def _factor(hmat):  # pragma: no cover
    """The Cholesky factor of ``hmat``, or of ``hmat + d I`` with the smallest ``d`` of
    ``REGULARISATION`` times 1, 100, 10^4, ... its largest diagonal entry that has one (near the
    cones' boundary ``W^-2`` spans many decades and the factorisation can lose definiteness);
    None when none up to 1e-4 of it has."""
    try:
        return np.linalg.cholesky(hmat)
    except Exception:  # numba raises LinAlgError for a non-definite matrix
        pass
    top = 0.0
    for i in range(hmat.shape[0]):
        top = max(top, hmat[i, i])
    shift = REGULARISATION * top
    while shift <= 1e-4 * top:
        trial = hmat.copy()
        for i in range(hmat.shape[0]):
            trial[i, i] += shift
        try:
            return np.linalg.cholesky(trial)
        except Exception:
            shift *= 100.0
    return None


@_jit
def _cholesky_solve(low, b, out):  # pragma: no cover
    """``out = (L L')^-1 b``."""
    n = len(b)
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= low[i, k] * out[k]
        out[i] = acc / low[i, i]
    for i in range(n - 1, -1, -1):
        acc = out[i]
        for k in range(i + 1, n):
            acc -= low[k, i] * out[k]
        out[i] = acc / low[i, i]


@_jit
def _equilibrate(indptr, indices, data, nl, size, count, n):  # pragma: no cover
    """Row factors (one per linear row and one per cone: a positive factor keeps the cone) and
    column factors that give every row and then every column unit norm."""
    m = len(indptr) - 1
    rs = np.ones(m)
    for r in range(m):
        acc = 0.0
        for k in range(indptr[r], indptr[r + 1]):
            acc += data[k] * data[k]
        rs[r] = acc
    for c in range(count):
        o = nl + c * size
        acc = 0.0
        for j in range(size):
            acc += rs[o + j]
        for j in range(size):
            rs[o + j] = acc
    for r in range(m):
        rs[r] = 1.0 / math.sqrt(rs[r]) if rs[r] > 0.0 else 1.0
    cs = np.zeros(n)
    for r in range(m):
        for k in range(indptr[r], indptr[r + 1]):
            cs[indices[k]] += (data[k] * rs[r]) ** 2
    for i in range(n):
        cs[i] = 1.0 / math.sqrt(cs[i]) if cs[i] > 0.0 else 1.0
    return rs, cs


@_jit
def _setup(indptr, indices, data, h, q, p, nl, size, count):  # pragma: no cover
    """The equilibrated program: its values, ``h, q, p``, the column factors, the cones' rows
    dense (``gc``), the dense block (``gd``: the cones' rows, then the linear rows with many
    nonzeros, the tool-axis and clearance rows that touch every joint) and which linear rows
    are in it (``dense``) or not (``sparse``)."""
    m, n = len(h), len(q)
    rs, cs = _equilibrate(indptr, indices, data, nl, size, count, n)
    vals = np.empty(len(data))
    for r in range(m):
        for k in range(indptr[r], indptr[r + 1]):
            vals[k] = data[k] * rs[r] * cs[indices[k]]
    nc = count * size
    gc = np.zeros((nc, n))
    for r in range(nl, m):
        for k in range(indptr[r], indptr[r + 1]):
            gc[r - nl, indices[k]] = vals[k]
    nnz = indptr[1 : nl + 1] - indptr[:nl]
    dense = np.flatnonzero(nnz > DENSE_ROW)
    sparse = np.flatnonzero(nnz <= DENSE_ROW)
    gd = np.zeros((nc + len(dense), n))
    gd[:nc] = gc
    for k in range(len(dense)):
        r = dense[k]
        for j in range(indptr[r], indptr[r + 1]):
            gd[nc + k, indices[j]] = vals[j]
    return vals, h * rs, q * cs, p * cs * cs, cs, gc, gd, dense, sparse


@_jit
def _initial_point(indptr, indices, vals, gc, hs, qs, hmat, nl, size, count):  # pragma: no cover
    """CVXOPT's initial point: the least-squares pair of the KKT system with ``W = I``
    (``hmat = P + G' G``), both moved along the cones' identity into their interior."""
    n, m = len(qs), len(hs)
    low = np.linalg.cholesky(hmat)
    x, s, z, rhs = np.empty(n), np.empty(m), np.empty(m), np.empty(n)
    _times_transposed(indptr, indices, vals, gc, hs, rhs, nl)
    _cholesky_solve(low, rhs - qs, x)
    _times(indptr, indices, vals, gc, x, s, nl)
    s[:] = hs - s
    z[:] = -s
    _shift_inside(s, nl, size, count)
    _shift_inside(z, nl, size, count)
    return x, s, z


@_jit
def _residuals(indptr, indices, vals, gc, hs, qs, ps, x, s, z, rx, rz, nl):  # pragma: no cover
    """``rx = P x + q + G' z`` and ``rz = G x + s - h`` in place; ``(measure, gap)``: the
    largest of the relative residuals (clarabel's: inf-norms relative to the largest term of
    their sums) and the relative gap, or -1 when ``z`` certifies that the program is infeasible
    (``G' z = 0``, ``z`` in the cones, ``h' z < 0``: Farkas)."""
    _times_transposed(indptr, indices, vals, gc, z, rx, nl)
    hz = np.dot(hs, z)
    if hz < 0.0 and math.sqrt(np.dot(rx, rx)) <= INFEASIBLE * -hz:
        return -1.0, 0.0
    gz_inf = np.abs(rx).max()
    px = ps * x
    rx += px + qs
    _times(indptr, indices, vals, gc, x, rz, nl)
    m = len(rz)
    gx_inf = np.abs(rz).max() if m else 0.0
    rz += s - hs
    gap = np.dot(s, z)
    primal = np.dot(qs, x) + 0.5 * np.dot(px, x)
    h_inf = np.abs(hs).max() if m else 0.0
    res = max(
        (np.abs(rz).max() if m else 0.0) / max(1.0, h_inf, gx_inf, np.abs(s).max() if m else 0.0),
        np.abs(rx).max() / max(1.0, np.abs(qs).max(), np.abs(px).max(), gz_inf),
        min(gap, gap / max(abs(primal), 1e-12)),
    )
    return res, gap


@_jit
def solve(indptr, indices, data, h, q, p, nl, size, count, tol, reduced, max_iter, x_out):
    """Solves ``min q x + x diag(p) x / 2`` s.t. ``h - G x`` in the cones (``G`` in CSR: the
    first ``nl`` rows nonnegative, then ``count`` second-order cones of ``size`` rows) into
    ``x_out``; returns ``status + 4 * iterations`` (status :data:`SOLVED`, :data:`REDUCED`: to
    ``reduced`` only, :data:`FAILED`, :data:`INFEASIBLE_STATUS`: certified)."""
    m, n = len(h), len(q)
    vals, hs, qs, ps, cs, gc, gd, dense, sparse = _setup(
        indptr, indices, data, h, q, p, nl, size, count
    )
    dl, v, eta = np.ones(nl), np.zeros((count, size)), np.ones(count)
    for c in range(count):
        v[c, 0] = 1.0
    hmat, scaled = np.empty((n, n)), np.empty((gd.shape[0], n))
    _normal_matrix(
        indptr, indices, vals, sparse, gd, dense, ps, dl, v, eta, nl, size, count, hmat, scaled
    )
    x, s, z = _initial_point(indptr, indices, vals, gc, hs, qs, hmat, nl, size, count)
    rhs, tmp, tmp2 = np.empty(n), np.empty(m), np.empty(m)
    corr, step = np.empty(n), np.empty(n)
    lam, lam2, lr, rhat, wdz = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    ds, dz, rz, rc = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    dx, rx = np.empty(n), np.empty(n)
    best = math.inf
    it = 0
    while it < max_iter:
        res, gap = _residuals(indptr, indices, vals, gc, hs, qs, ps, x, s, z, rx, rz, nl)
        if res < 0.0:
            return INFEASIBLE_STATUS + 4 * it
        if res <= tol:
            x_out[:] = x * cs
            return SOLVED + 4 * it
        if res <= reduced and res < best:
            best = res
            x_out[:] = x * cs
        if not _scale(s, z, nl, size, count, dl, v, eta, lam):
            break
        mu = gap / (nl + count)
        _normal_matrix(
            indptr, indices, vals, sparse, gd, dense, ps, dl, v, eta, nl, size, count, hmat, scaled
        )
        factor = _factor(hmat)
        if factor is None:
            break
        low = factor
        _product(lam, lam, lam2, nl, size, count)
        rc[:] = -lam2
        alpha = 0.0
        for corrector in range(2):
            # G dx + ds = -rz, P dx + G' dz = -rx, lam o (W dz + W^-1 ds) = rc
            _divide(lam, rc, lr, nl, size, count)
            _apply(rz, rhat, nl, size, count, dl, v, eta, True, 0)
            rhat += lr
            _apply(rhat, tmp, nl, size, count, dl, v, eta, True, 0)
            _times_transposed(indptr, indices, vals, gc, tmp, rhs, nl)
            rhs[:] = -rx - rhs
            _cholesky_solve(low, rhs, dx)
            for _ in range(REFINEMENT):  # the factor may be of a shifted matrix (_factor)
                corr[:] = rhs - np.dot(hmat, dx)
                _cholesky_solve(low, corr, step)
                dx += step
            _times(indptr, indices, vals, gc, dx, tmp, nl)
            _apply(tmp, wdz, nl, size, count, dl, v, eta, True, 0)
            wdz += rhat
            _apply(wdz, dz, nl, size, count, dl, v, eta, True, 0)
            tmp2[:] = lr - wdz
            _apply(tmp2, ds, nl, size, count, dl, v, eta, False, 0)
            alpha = min(_max_step(s, ds, nl, size, count), _max_step(z, dz, nl, size, count))
            if corrector == 0:
                a = min(1.0, alpha)
                sigma = (np.dot(s + a * ds, z + a * dz) / gap) ** 3 if gap > 0.0 else 0.0
                _apply(ds, tmp, nl, size, count, dl, v, eta, True, 0)  # W^-1 ds
                _apply(dz, tmp2, nl, size, count, dl, v, eta, False, 0)  # W dz
                _product(tmp, tmp2, rc, nl, size, count)
                rc[:] = -lam2 - rc
                for i in range(nl):
                    rc[i] += sigma * mu
                for c in range(count):
                    rc[nl + c * size] += sigma * mu
        a = min(1.0, STEP_FRACTION * alpha)
        x += a * dx
        s += a * ds
        z += a * dz
        it += 1
    if best < math.inf:
        return REDUCED + 4 * it
    return FAILED + 4 * it
