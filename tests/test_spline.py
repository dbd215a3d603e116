"""The dense checks' spline against SciPy's ``CubicSpline`` (the reference it replaces)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from redundant_mbd.spline import not_a_knot_spline


@pytest.mark.parametrize("n", [2, 3, 4, 5, 17, 500])
def test_the_spline_is_scipys_not_a_knot_spline(n):
    rng = np.random.default_rng(n)
    x = np.cumsum(rng.uniform(0.2, 3.0, n))  # uneven knots, spacings up to 15x apart
    y = rng.normal(size=(n, 3))
    x_new = np.concatenate([np.linspace(x[0] - 0.5, x[-1] + 0.5, 4001), x])
    ours = not_a_knot_spline(x, y, x_new)
    theirs = CubicSpline(x, y, axis=0)(x_new)
    # Both solve the same well-conditioned system in float64: values of size 1 to rounding.
    assert ours.shape == theirs.shape == (x_new.size, 3)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9 * np.abs(theirs).max())
    np.testing.assert_allclose(ours[-n:], y, rtol=0, atol=1e-12)  # through every point


def test_a_cubic_is_reproduced_exactly():
    """Not-a-knot ends make the spline through samples of one cubic that cubic (a closed form)."""
    x = np.array([0.0, 0.1, 0.35, 0.4, 0.8, 1.0])
    cubic = np.polynomial.Polynomial([0.3, -1.0, 2.0, 5.0])
    s = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(not_a_knot_spline(x, cubic(x), s), cubic(s), atol=1e-12)


@pytest.mark.parametrize(
    ("x", "y", "match"),
    [([0.0], [[1.0]], "n >= 2"), ([0.0, 1.0, 1.0], [1.0, 2.0, 3.0], "strictly increasing")],
)
def test_bad_knots_are_refused(x, y, match):
    with pytest.raises(ValueError, match=match):
        not_a_knot_spline(np.array(x), np.array(y), np.array([0.5]))
