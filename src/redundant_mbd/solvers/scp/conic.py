"""The conic backends: sparse rows collected block by block, the subproblem's matrices, and the
calls to the conic solvers (:data:`~.settings.CONIC_SOLVERS`): SCP's own dense interior-point
method (:mod:`.dense`) and clarabel."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from .constants import (
    DENSE_INFEASIBLE,
    DENSE_REDUCED,
    DENSE_SOLVED,
    STATUS_FAILED,
    STATUS_INACCURATE,
    STATUS_SOLVED,
)

logger = logging.getLogger(__name__)

#: clarabel settings SCP starts from (``solver_options`` override them): no iterative refinement
#: of the KKT solves, a large share of its time on these small subproblems for digits that SCP
#: does not use (it judges every step on the true trajectory; measured in docs/benchmarks.md#scp).
CLARABEL_DEFAULTS: Mapping[str, Any] = {"iterative_refinement_enable": False}


class Rows:
    """Sparse rows collected block by block (COO triplets and right-hand sides)."""

    def __init__(self) -> None:
        self.r: list[Any] = []
        self.c: list[Any] = []
        self.v: list[Any] = []
        self.rhs: list[Any] = []
        self.n = 0

    def add(self, rhs: np.ndarray) -> np.ndarray:
        """Reserve ``len(rhs)`` rows; their indices."""
        idx = self.n + np.arange(len(rhs))
        self.rhs.append(np.asarray(rhs, dtype=float))
        self.n += len(rhs)
        return idx

    def put(self, rows: Any, cols: Any, values: Any) -> None:
        self.r.append(np.asarray(rows))
        self.c.append(np.asarray(cols))
        self.v.append(np.asarray(values, dtype=float))

    def matrix(self, n_cols: int) -> sp.csc_matrix:
        if not self.v:
            return sp.csc_matrix((self.n, n_cols))
        return sp.csc_matrix(
            (np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
            shape=(self.n, n_cols),
        )


@dataclass
class Matrices:
    """``min cost . x + x . diag(hessian) x / 2`` s.t. ``b - a x`` in the cones: the first
    ``n_zero`` rows zero (equalities), the next ``n_linear`` nonnegative, then ``cones =
    (size, count)`` second-order cones of dimension ``size``."""

    a: sp.csc_matrix
    b: np.ndarray
    cost: np.ndarray
    hessian: np.ndarray
    n_linear: int
    cones: tuple[int, int]
    n_zero: int = 0

    @property
    def rows(self) -> int:
        return int(self.a.shape[0])


def clarabel_solve(mats: Matrices, options: Mapping[str, Any]) -> tuple[np.ndarray | None, int]:
    """``(x, status)`` of the program ``mats`` by clarabel (``options``: ``DefaultSettings``
    attributes over :data:`CLARABEL_DEFAULTS`); x is None when it found no solution."""
    import clarabel

    nx = len(mats.cost)
    size, count = mats.cones
    cones = [clarabel.ZeroConeT(mats.n_zero)] if mats.n_zero else []
    cones += [clarabel.NonnegativeConeT(mats.n_linear)]
    cones += [clarabel.SecondOrderConeT(size)] * count
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in {**CLARABEL_DEFAULTS, **options}.items():
        setattr(settings, key, value)
    on = np.flatnonzero(mats.hessian)
    indptr = np.searchsorted(on, np.arange(nx + 1))
    hessian = sp.csc_matrix((mats.hessian[on], on, indptr), shape=(nx, nx))
    solution = clarabel.DefaultSolver(hessian, mats.cost, mats.a, mats.b, cones, settings).solve()
    name = str(solution.status)
    if name.endswith("AlmostSolved"):
        return np.asarray(solution.x), STATUS_INACCURATE
    if name.endswith("Solved"):
        return np.asarray(solution.x), STATUS_SOLVED
    logger.info("scp: clarabel status %s", name)
    return None, STATUS_FAILED


#: Subproblems with fewer error cones than this go to clarabel under ``solver = "dense"``: its
#: sparse factorisation is the faster one there (measured on recorded spatial subproblems,
#: docs/benchmarks.md#a-dense-interior-point-method).
DENSE_MIN_CONES = 10


def dense_solve(mats: Matrices, options: Mapping[str, Any]) -> tuple[np.ndarray | None, int]:
    """``(x, status)`` of the program ``mats`` by the dense interior-point method
    (:mod:`.dense`), or by clarabel when it holds fewer than :data:`DENSE_MIN_CONES` error
    cones (or equalities, which the dense method does not take); a program it neither solves
    nor proves infeasible within its iterations is handed to clarabel (``options``: clarabel's,
    as for :func:`clarabel_solve`); one solved to its reduced tolerance only is "inaccurate",
    as clarabel's "almost solved"."""
    from . import dense

    if mats.n_zero or mats.cones[1] < DENSE_MIN_CONES:
        return clarabel_solve(mats, options)
    x, status, _ = dense.solve_dense(
        mats.a, mats.b, mats.cost, mats.hessian, mats.n_linear, mats.cones
    )
    if status == DENSE_SOLVED:
        return x, STATUS_SOLVED
    if status == DENSE_REDUCED:
        return x, STATUS_INACCURATE
    if status == DENSE_INFEASIBLE:
        return None, STATUS_FAILED  # a certificate, as clarabel's
    logger.info("scp: the dense solve stopped short of its tolerances; clarabel solves it")
    return clarabel_solve(mats, options)


#: The conic solvers by name (``SCPSettings.solver``; :data:`~.settings.CONIC_SOLVERS` lists the
#: same names for the settings' validation).
BACKENDS = {"dense": dense_solve, "clarabel": clarabel_solve}


def solve(mats: Matrices, solver: str, options: Mapping[str, Any]) -> tuple[np.ndarray | None, int]:
    """``(x, status)`` of the program ``mats`` by the conic solver named ``solver``."""
    return BACKENDS[solver](mats, options)
