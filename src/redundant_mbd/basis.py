"""Trajectory bases: ``q_j(s) = p(s) theta_j`` on the path parameter ``s`` in [0, 1].

A basis maps a coefficient row ``theta_j`` (shape ``(n_coeffs,)``) to a joint trajectory. The one
evaluation signature, ``evaluate(s, order)``, returns the row vectors ``p(s)``, ``p'(s)`` or
``p''(s)`` stacked over the given ``s`` (shape ``(len(s), n_coeffs)``), so that
``q = evaluate(s, 0) @ theta_j`` and so on.

:class:`MonomialBasis` is the paper's basis and the stored parameterisation of every result
(``q_j(s) = sum_k theta[j, k] * s**powers[k]`` with ``powers = [degree, ..., 1, 0]``).
:class:`BernsteinBasis` spans the same polynomials with coefficients that are control points of the
trajectory (in rad or m): its coefficients are well scaled, it has the convex-hull property, and it
is what the solver samples in by default; :meth:`Basis.change_to` maps coefficients between bases.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from math import comb

import numpy as np

from .exceptions import InputError


class Basis(ABC):
    """A finite polynomial basis on ``s`` in [0, 1]."""

    #: Short name used in scene and result files.
    kind: str = ""

    def __init__(self, degree: int) -> None:
        if isinstance(degree, bool) or not isinstance(degree, int | np.integer):
            raise InputError(f"basis degree must be an integer, got {degree!r}")
        if degree < 2:
            raise InputError(
                f"basis degree must be >= 2 (accelerations need a second derivative), got {degree}"
            )
        self.degree = int(degree)

    @property
    def n_coeffs(self) -> int:
        """Number of coefficients per joint, ``degree + 1``."""
        return self.degree + 1

    @abstractmethod
    def evaluate(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        """Basis row vectors or their derivatives in ``s``.

        Args:
            s: Path parameters, shape (N,), in [0, 1].
            order: 0 for ``p(s)``, 1 for ``p'(s) = dp/ds``, 2 for ``p''(s)``, 3 for the third
                derivative.

        Returns:
            Array of shape (N, n_coeffs).
        """

    @abstractmethod
    def constant(self) -> np.ndarray:
        """Coefficients of the constant trajectory ``q(s) = 1``, shape (n_coeffs,)."""

    def to_dict(self) -> dict[str, object]:
        """JSON-ready description of the basis."""
        return {"kind": self.kind, "degree": self.degree}

    def change_to(self, other: Basis) -> np.ndarray:
        """Matrix ``C`` (n_coeffs x n_coeffs) with ``other``-coefficients ``= C @ self``-coefficients.

        Both bases must span the same polynomial space (same degree). Computed by exact
        interpolation at Chebyshev nodes, which is well conditioned for these sizes.
        """
        if other.degree != self.degree:
            raise InputError(f"cannot change basis from degree {self.degree} to {other.degree}")
        nodes = 0.5 - 0.5 * np.cos(np.pi * (np.arange(self.n_coeffs) + 0.5) / self.n_coeffs)
        return np.linalg.solve(other.evaluate(nodes, 0), self.evaluate(nodes, 0))

    def _check(self, s: np.ndarray, order: int) -> np.ndarray:
        if order not in (0, 1, 2, 3):
            raise InputError(f"derivative order must be 0, 1, 2 or 3, got {order!r}")
        return np.atleast_1d(np.asarray(s, dtype=float))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(degree={self.degree})"


class MonomialBasis(Basis):
    """Monomials ``p(s) = [s**degree, ..., s, 1]`` (the paper's basis; descending powers)."""

    kind = "monomial"

    @property
    def powers(self) -> np.ndarray:
        """Exponents in coefficient order, ``[degree, ..., 1, 0]``."""
        return np.arange(self.degree, -1, -1)

    def evaluate(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        s = self._check(s, order)
        k = self.powers
        factor = np.ones(self.n_coeffs)
        for r in range(order):  # k (k - 1) ... (k - order + 1)
            factor = factor * (k - r)
        exponent = np.maximum(k - order, 0)
        return factor[None, :] * s[:, None] ** exponent[None, :]

    def constant(self) -> np.ndarray:
        return (self.powers == 0).astype(float)

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, "degree": self.degree, "powers": self.powers.tolist()}


class BernsteinBasis(Basis):
    """Bernstein polynomials ``b_k(s) = C(degree, k) s**k (1 - s)**(degree - k)``, k = 0..degree.

    Coefficients are control points: ``q(0)`` is the first, ``q(1)`` the last, and the trajectory
    lies in the convex hull of the control points.
    """

    kind = "bernstein"

    def evaluate(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        s = self._check(s, order)
        if order > self.degree:
            return np.zeros((s.shape[0], self.n_coeffs))
        return _bernstein(self.degree, s, order)

    def constant(self) -> np.ndarray:
        return np.ones(self.n_coeffs)


def _bernstein(degree: int, s: np.ndarray, order: int) -> np.ndarray:
    if order == 0:
        k = np.arange(degree + 1)
        binom = np.array([comb(degree, int(i)) for i in k], dtype=float)
        return binom * s[:, None] ** k * (1.0 - s[:, None]) ** (degree - k)
    # d/ds b_{k,n} = n (b_{k-1,n-1} - b_{k,n-1})
    lower = _bernstein(degree - 1, s, order - 1)
    out = np.zeros((s.shape[0], degree + 1))
    out[:, 1:] += lower
    out[:, :-1] -= lower
    return degree * out


#: Bases selectable by name in scene files.
BASES: dict[str, type[Basis]] = {"monomial": MonomialBasis, "bernstein": BernsteinBasis}


def make_basis(kind: str, degree: int) -> Basis:
    """A basis by name (``"monomial"`` or ``"bernstein"``) and degree."""
    try:
        cls = BASES[kind]
    except KeyError:
        raise InputError(f"unknown basis {kind!r}; choose one of {sorted(BASES)}") from None
    return cls(degree)


#: Rows per product in :func:`matmul_rows`: with M x N x K at most 2048 x 10 x 10, OpenBLAS keeps
#: a product on the calling thread (it goes parallel above 262144), so that its worker threads do
#: not spin against the kernels' threads between the solver's steps.
MATMUL_CHUNK = 2048


def matmul_rows(x: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``x @ matrix`` for a stack ``x`` (..., d) of coefficient rows, as 2-D products of at most
    :data:`MATMUL_CHUNK` rows (about twice as fast as a stacked matmul with a small last axis)."""
    flat = x.reshape(-1, x.shape[-1])
    out = np.empty((flat.shape[0], matrix.shape[1]), dtype=np.result_type(x, matrix))
    for a in range(0, flat.shape[0], MATMUL_CHUNK):
        np.matmul(flat[a : a + MATMUL_CHUNK], matrix, out=out[a : a + MATMUL_CHUNK])
    return out.reshape(*x.shape[:-1], matrix.shape[1])


def poly_range(theta: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """The smallest and largest value over ``s`` in [0, 1] of each joint's ``order``-th
    derivative of ``q_j(s)`` (monomial coefficients, descending powers, (n, d)), per unit
    ``s``: exact, from the end points and the real roots of the next derivative."""
    lo, hi = np.empty(len(theta)), np.empty(len(theta))
    for k, row in enumerate(np.asarray(theta, dtype=float)):
        poly = np.polyder(row, order) if order else row
        cand = [0.0, 1.0]
        slope = np.polyder(poly)
        if np.any(slope != 0) and len(slope) > 1:
            roots = np.roots(np.trim_zeros(slope, "f"))
            cand += [float(r.real) for r in roots if abs(r.imag) < 1e-6 and 0 < r.real < 1]
        values = np.polyval(poly, np.array(cand))
        lo[k], hi[k] = values.min(), values.max()
    return lo, hi
