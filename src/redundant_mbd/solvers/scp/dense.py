"""A dense primal-dual interior-point method for SCP's subproblems: few columns (the control
points' step, ``t``, the slacks: 20-150), many rows, second-order cones whose rows are dense.

``min q . x + x . diag(p) x / 2  s.t.  h - G x = s,  s in K = R+^l x Q^k x ... x Q^k``: Mehrotra's
predictor-corrector on the Nesterov-Todd scaled Newton system (Vandenberghe, "The CVXOPT linear
and quadratic cone program solvers", 2010), reduced to the normal equations ``(P + G' W^-2 G)
dx = r`` of the columns and solved by one Cholesky factorisation per iteration. What makes it
fast where a sparse solver is slow: the error cones' rows are dense in every control point, so a
sparse LDL factorisation eliminates each of them into a dense block in scalar code, while here
their part of the normal matrix is one BLAS product ``(W^-1 G_c)' (W^-1 G_c)`` of the cones'
rows, and each linear row (a rate or position row touches one joint's control points and ``t``)
adds its few nonzeros' outer product. Measured against clarabel on recorded subproblems in
docs/benchmarks.md#a-dense-interior-point-method.

Infeasible-start and without a homogeneous embedding: an infeasible subproblem (a hard one whose
levels the box cannot reach) is certified from the dual iterate (``G' z = 0``, ``h' z < 0``, as
clarabel does); one it does not solve within :data:`MAX_ITERATIONS` is reported as not solved,
and :func:`~.conic.dense_solve` hands it to clarabel.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import scipy.sparse as sp

from .constants import DENSE_INFEASIBLE as INFEASIBLE
from .constants import DENSE_NOT_SOLVED as NOT_SOLVED

#: Interior-point iterations before the solve is handed over: the subproblems take 10-50.
MAX_ITERATIONS = 80
#: Relative primal and dual residuals and duality gap of a solution (clarabel's defaults).
TOLERANCE = 1e-8
#: A solution whose residuals are within this is "almost solved" when the iterations run out.
REDUCED_TOLERANCE = 1e-5

_KERNEL: Any = None
_BLAS_LOCK = threading.Lock()
_BLAS_USERS = 0
_BLAS_LIMIT: Any = None


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS and LAPACK on one thread while any caller is inside (threadpoolctl; counted, so
    that starts solved side by side in threads share one limit, restored when the last one
    leaves). The dense method's products and factorisations are of matrices of a hundred-odd
    columns: BLAS threads gain nothing there, and beside other starts' threads or processes
    they spin against each other (measured in docs/benchmarks.md#a-dense-interior-point-method)."""
    global _BLAS_USERS, _BLAS_LIMIT
    from threadpoolctl import threadpool_limits

    _kernel()  # loads the BLAS the kernel calls (SciPy's), which a limit reaches only once loaded
    with _BLAS_LOCK:
        if _BLAS_USERS == 0:
            _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")
        _BLAS_USERS += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS_USERS -= 1
            if _BLAS_USERS == 0 and _BLAS_LIMIT is not None:
                _BLAS_LIMIT.restore_original_limits()
                _BLAS_LIMIT = None


def _kernel() -> Callable[..., int]:
    """The compiled :func:`._ipm_kernel.solve` (numba compiles it on the first call, once per
    machine, or loads it from its cache; under a file lock, as the other kernels)."""
    global _KERNEL
    if _KERNEL is None:
        from numba import types

        from ... import cache, fast
        from . import _ipm_kernel

        function = _ipm_kernel.solve
        if hasattr(function, "compile"):  # not under NUMBA_DISABLE_JIT
            f8, i8 = types.float64, types.int64
            a1, i1 = types.Array(f8, 1, "C"), types.Array(i8, 1, "C")
            signature = (i1, i1, a1, a1, a1, a1, i8, i8, i8, f8, f8, i8, a1)
            with fast.exclusive(cache.kernel_directory() / "ipm.lock"):
                fast.compile_or_heal(
                    (function,), lambda: function.compile(signature), "the subproblem solver"
                )
        _KERNEL = function
    return _KERNEL


def solve_dense(
    g: sp.csc_matrix,
    h: np.ndarray,
    q: np.ndarray,
    p: np.ndarray,
    n_linear: int,
    cones: tuple[int, int],
) -> tuple[np.ndarray | None, int, int]:
    """``(x, status, iterations)`` of ``min q x + x diag(p) x / 2`` s.t. ``h - G x`` in ``K``
    (the first ``n_linear`` rows nonnegative, then ``cones = (size, count)`` second-order cones);
    status one of :mod:`.constants`' ``DENSE_SOLVED``, ``DENSE_REDUCED`` (to
    :data:`REDUCED_TOLERANCE` only), ``DENSE_NOT_SOLVED``, ``DENSE_INFEASIBLE`` (``x`` None for
    the last two)."""
    rows, cols = g.shape
    if rows != len(h) or cols != len(q) or len(p) != cols or rows != n_linear + cones[0] * cones[1]:
        # the compiled loop indexes without bounds checks: a wrong shape must not reach it
        raise ValueError(
            f"the program's shapes do not fit: G {g.shape}, h {len(h)}, q {len(q)}, p {len(p)}, "
            f"{n_linear} nonnegative rows and {cones[1]} cones of {cones[0]}"
        )
    csr = sp.csr_matrix(g)
    csr.sort_indices()
    x = np.zeros(g.shape[1])
    try:
        code = _kernel()(
            csr.indptr.astype(np.int64),
            csr.indices.astype(np.int64),
            csr.data.astype(np.float64),
            np.ascontiguousarray(h, dtype=float),
            np.ascontiguousarray(q, dtype=float),
            np.ascontiguousarray(p, dtype=float),
            n_linear,
            cones[0],
            cones[1],
            TOLERANCE,
            REDUCED_TOLERANCE,
            MAX_ITERATIONS,
            x,
        )
    except np.linalg.LinAlgError:  # the normal matrix lost its definiteness near the boundary
        return None, NOT_SOLVED, 0
    status, iterations = code % 4, code // 4
    return (None if status in (NOT_SOLVED, INFEASIBLE) else x), status, iterations
