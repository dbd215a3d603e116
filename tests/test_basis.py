"""Basis values and derivatives against closed forms and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from redundant_mbd import BernsteinBasis, InputError, MonomialBasis, make_basis

BASES = [MonomialBasis(9), BernsteinBasis(9), MonomialBasis(3), BernsteinBasis(5)]


@pytest.mark.parametrize("basis", BASES, ids=repr)
@pytest.mark.parametrize("order", [1, 2])
def test_derivatives_match_finite_differences(basis, order):
    s = np.linspace(0.02, 0.98, 37)
    h = 1e-5
    lower = basis.evaluate(s - h, order - 1)
    upper = basis.evaluate(s + h, order - 1)
    np.testing.assert_allclose(basis.evaluate(s, order), (upper - lower) / (2 * h), atol=1e-5)


def test_monomial_is_descending_powers():
    basis = MonomialBasis(9)
    assert basis.powers.tolist() == list(range(9, -1, -1))
    s = np.array([0.0, 0.3, 1.0])
    np.testing.assert_allclose(basis.evaluate(s), s[:, None] ** basis.powers[None, :])
    np.testing.assert_allclose(basis.evaluate(s, 2)[:, 0], 72 * s**7)
    assert basis.to_dict() == {"kind": "monomial", "degree": 9, "powers": list(range(9, -1, -1))}


@pytest.mark.parametrize("basis", BASES, ids=repr)
def test_constant_coefficients(basis):
    s = np.linspace(0, 1, 11)
    np.testing.assert_allclose(basis.evaluate(s) @ basis.constant(), 1.0, atol=1e-12)
    np.testing.assert_allclose(basis.evaluate(s, 1) @ basis.constant(), 0.0, atol=1e-9)


def test_bernstein_partition_of_unity_and_end_points():
    basis = BernsteinBasis(9)
    s = np.linspace(0, 1, 50)
    values = basis.evaluate(s)
    np.testing.assert_allclose(values.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(values >= 0)
    np.testing.assert_allclose(values[0], np.eye(10)[0])
    np.testing.assert_allclose(values[-1], np.eye(10)[-1])


def test_change_of_basis_reproduces_the_polynomial(rng):
    mono, bern = MonomialBasis(9), BernsteinBasis(9)
    change = bern.change_to(mono)
    coeffs = rng.normal(size=10)
    s = np.linspace(0, 1, 101)
    np.testing.assert_allclose(
        mono.evaluate(s) @ (change @ coeffs), bern.evaluate(s) @ coeffs, atol=1e-10
    )
    np.testing.assert_allclose(mono.change_to(bern) @ change, np.eye(10), atol=1e-8)


@pytest.mark.parametrize("bad", [1, 0, -3, 2.5, True])
def test_bad_degree(bad):
    with pytest.raises(InputError, match="degree"):
        MonomialBasis(bad)


@pytest.mark.parametrize("degree", [2, 3, 9])
def test_third_derivative_rows(degree):
    """Third-derivative rows of both bases against central differences of the second
    derivative, and against each other through the change of basis."""
    s = np.linspace(0.05, 0.95, 7)
    h = 1e-5
    mono, bern = MonomialBasis(degree), BernsteinBasis(degree)
    for basis in (mono, bern):
        fd = (basis.evaluate(s + h, 2) - basis.evaluate(s - h, 2)) / (2 * h)
        np.testing.assert_allclose(basis.evaluate(s, 3), fd, atol=1e-6 * max(1, degree**3))
    theta = np.random.default_rng(degree).normal(size=degree + 1)
    np.testing.assert_allclose(
        bern.evaluate(s, 3) @ (mono.change_to(bern) @ theta),
        mono.evaluate(s, 3) @ theta,
        atol=1e-9 * degree**3,
    )


def test_bad_order_and_kind():
    with pytest.raises(InputError, match="order"):
        MonomialBasis(9).evaluate(np.array([0.5]), 4)
    with pytest.raises(InputError, match="unknown basis 'chebyshev'"):
        make_basis("chebyshev", 9)
