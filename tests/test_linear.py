"""Reference linear, bilinear and N-linear interpolation (clinterp.reference.linear).

Oracles: exact rational arithmetic (fractions.Fraction), the cookbook's worked example, the
product-of-weights form of multilinear interpolation, scipy's RegularGridInterpolator on the unit
cell, and hypothesis properties (ERRATA 1's correct bilinear expansion).
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import RegularGridInterpolator

from clinterp.reference.linear import bilinear, lerp, line_parameter, nlinear_interpolate

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
unit = st.floats(0, 1, allow_nan=False)


def weights_exact(lams: list[Fraction], c: int) -> Fraction:
    """Multilinear weight of corner ``c`` (bit k <-> lambda_{k+1}), exactly."""
    w = Fraction(1)
    for k, lam in enumerate(lams):
        w *= lam if (c >> k) & 1 else 1 - lam
    return w


# ---------------------------------------------------------------- lerp


def test_lerp_endpoints_exact() -> None:
    a, b = np.array([1e-8, -3.0, 7.0]), np.array([1.0, 1e8, -7.0])
    assert np.array_equal(lerp(a, b, 0.0), a)
    assert np.array_equal(lerp(a, b, 1.0), b)


@pytest.mark.parametrize("num", range(9))
def test_lerp_dyadic_exact(num: int) -> None:
    lam = Fraction(num, 8)
    a, b = Fraction(-5, 4), Fraction(23, 2)
    assert lerp(float(a), float(b), float(lam)) == float((1 - lam) * a + lam * b)


def test_lerp_dtype_follows_inputs() -> None:
    assert lerp(np.float32(1), np.float32(2), np.float32(0.5)).dtype == np.float32
    assert lerp(1, 2, 0.5).dtype == np.float64


def test_lerp_broadcasts_vectors() -> None:
    out = lerp(np.zeros(3), np.ones(3), np.array([[0.25], [0.75]]))
    assert out.shape == (2, 3)
    assert np.array_equal(out[1], [0.75] * 3)


# ---------------------------------------------------------------- line_parameter


def test_line_parameter_cookbook_example() -> None:
    # p1=(10,15,20), p2=(40,30,20), p3=(20,20,20): lambda = 375/1125 = 1/3 exactly
    lam = line_parameter([10, 15, 20], [40, 30, 20], [20, 20, 20])
    p1, p2, p3 = (np.array(p, dtype=object) for p in ([10, 15, 20], [40, 30, 20], [20, 20, 20]))
    exact = Fraction(int(np.dot(p3 - p1, p2 - p1)), int(np.dot(p2 - p1, p2 - p1)))
    assert exact == Fraction(1, 3)
    assert lam == float(exact)
    # the interpolated density of the slide: rho_3 = rho_1 + lambda (rho_2 - rho_1) = 10
    assert lerp(5.0, 20.0, lam) == pytest.approx(10.0, rel=1e-15)


def test_line_parameter_vectorised() -> None:
    p1, p2 = np.array([1.0, 2.0]), np.array([5.0, -2.0])
    lams = np.array([-0.5, 0.0, 0.3, 1.0, 2.0])
    pts = p1 + lams[:, None] * (p2 - p1) + np.array([1.0, 1.0]) * 0.7  # (1,1) is normal to p2-p1
    out = line_parameter(p1, p2, pts)
    assert out.shape == (5,)
    np.testing.assert_allclose(out, lams, rtol=1e-14, atol=1e-14)


@given(st.lists(finite, min_size=9, max_size=9))
def test_line_parameter_projection_is_orthogonal(c: list[float]) -> None:
    p1, p2, p3 = np.array(c[:3]), np.array(c[3:6]), np.array(c[6:])
    d = p2 - p1
    if np.dot(d, d) < 1e-6:
        return
    lam = line_parameter(p1, p2, p3)
    resid = p3 - (p1 + lam * d)
    scale = np.linalg.norm(d) * (np.linalg.norm(p3 - p1) + np.linalg.norm(d))
    assert abs(np.dot(resid, d)) <= 1e-12 * scale


def test_line_parameter_errors() -> None:
    with pytest.raises(ValueError, match="zero length"):
        line_parameter([1, 2, 3], [1, 2, 3], [0, 0, 0])
    with pytest.raises(ValueError, match="zero length"):
        line_parameter(np.zeros((2, 2)), [[0, 0], [0, 0]], [[1, 1], [2, 2]])
    with pytest.raises(ValueError, match="same last dimension"):
        line_parameter([0, 0], [1, 1, 1], [0, 0, 0])
    with pytest.raises(ValueError, match="do not broadcast"):
        line_parameter(np.zeros((2, 3)), np.ones((3, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="p3 must be finite"):
        line_parameter([0, 0], [1, 1], [np.nan, 0])
    with pytest.raises(TypeError, match="p1 must hold real numbers"):
        line_parameter(["a", "b"], [1, 1], [0, 0])


# ---------------------------------------------------------------- bilinear


@given(st.lists(finite, min_size=4, max_size=4), unit, unit)
def test_bilinear_errata1_expansion(u: list[float], lam: float, mu: float) -> None:
    u00, u10, u11, u01 = u
    got = bilinear(u00, u10, u11, u01, lam, mu)
    expanded = (u00 + lam * (u10 - u00) + mu * (u01 - u00)
                + lam * mu * (u11 - u10 - u01 + u00))
    assert got == pytest.approx(expanded, abs=1e-12 * (1 + max(map(abs, u))))


def test_bilinear_slide_expansion_is_wrong() -> None:
    # ERRATA 1: the slide's lam*mu*(u11 - u00) term gives 2 here; the value at (1, 1) is u11 = 0
    u00, u10, u11, u01 = 0.0, 1.0, 0.0, 1.0
    slide = u00 + 1 * (u10 - u00) + 1 * (u01 - u00) + 1 * (u11 - u00)
    assert slide == 2.0
    assert bilinear(u00, u10, u11, u01, 1.0, 1.0) == 0.0


def test_bilinear_corner_order_and_exact_dyadics() -> None:
    u = {(0, 0): Fraction(3), (1, 0): Fraction(-1, 2), (1, 1): Fraction(7, 4), (0, 1): Fraction(5)}
    for li, mi in itertools.product(range(5), repeat=2):
        lam, mu = Fraction(li, 4), Fraction(mi, 4)
        exact = sum(
            (lam if i else 1 - lam) * (mu if j else 1 - mu) * u[i, j] for i, j in u
        )
        got = bilinear(*(float(u[k]) for k in [(0, 0), (1, 0), (1, 1), (0, 1)]),
                       float(lam), float(mu))
        assert got == float(exact)


def test_bilinear_matrix_values_vectorised() -> None:
    rng = np.random.default_rng(0)
    u00, u10, u11, u01 = rng.normal(size=(4, 2, 3))
    lam, mu = rng.random(7), rng.random(7)
    got = bilinear(u00, u10, u11, u01, lam, mu)
    assert got.shape == (7, 2, 3)
    for p in range(7):
        exp = (lam[p] * (mu[p] * u11 + (1 - mu[p]) * u10)
               + (1 - lam[p]) * (mu[p] * u01 + (1 - mu[p]) * u00))
        np.testing.assert_allclose(got[p], exp, rtol=1e-14, atol=1e-14)


def test_bilinear_shape_mismatch() -> None:
    with pytest.raises(ValueError, match="must have one shape"):
        bilinear(np.zeros(2), np.zeros(2), np.zeros(3), np.zeros(2), 0.5, 0.5)


# ---------------------------------------------------------------- nlinear_interpolate


@pytest.mark.parametrize("ndim", [1, 2, 3, 4])
@pytest.mark.parametrize("vshape", [(), (3,), (2, 2)], ids=["scalar", "vec3", "mat22"])
def test_nlinear_vs_scipy_unit_cell(ndim: int, vshape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(ndim)
    corners = rng.normal(size=(2**ndim, *vshape))
    # docstring mapping: corners[c] sits at lambda_k = bit k-1 of c -> grid[b_1, ..., b_N]
    grid = np.empty((2,) * ndim + vshape)
    for c in range(2**ndim):
        grid[tuple((c >> k) & 1 for k in range(ndim))] = corners[c]
    lams = rng.random((50, ndim)) * 1.4 - 0.2  # some outside [0, 1]: extrapolation
    oracle = RegularGridInterpolator([np.array([0.0, 1.0])] * ndim, grid,
                                     bounds_error=False, fill_value=None)(lams)
    got = nlinear_interpolate(lams, corners)
    assert got.shape == (50, *vshape)
    np.testing.assert_allclose(got, oracle, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("ndim", [1, 2, 3])
def test_nlinear_exact_fractions(ndim: int) -> None:
    rng = np.random.default_rng(10 + ndim)
    corners = [Fraction(int(k), 8) for k in rng.integers(-64, 64, size=2**ndim)]
    for combo in itertools.product(range(0, 9, 2), repeat=ndim):
        lams = [Fraction(i, 8) for i in combo]
        exact = sum(weights_exact(lams, c) * corners[c] for c in range(2**ndim))
        got = nlinear_interpolate([float(x) for x in lams], [float(c) for c in corners])
        assert got == float(exact)


def test_nlinear_first_half_is_lambda_n_zero() -> None:
    corners = np.array([1.0, 2.0, 3.0, 4.0, 10.0, 20.0, 30.0, 40.0])
    # lambda_3 = 0 uses only corners[:4]; lambda_3 = 1 only corners[4:]
    assert nlinear_interpolate([0.0, 0.0, 0.0], corners) == 1.0
    assert nlinear_interpolate([1.0, 1.0, 0.0], corners) == 4.0
    assert nlinear_interpolate([1.0, 0.0, 1.0], corners) == 20.0
    assert nlinear_interpolate([0.0, 1.0, 1.0], corners) == 30.0


@given(st.integers(1, 4), st.data())
def test_nlinear_corners_reproduced(ndim: int, data: st.DataObject) -> None:
    corners = np.array(data.draw(st.lists(finite, min_size=2**ndim, max_size=2**ndim)))
    lams = np.array([[(c >> k) & 1 for k in range(ndim)] for c in range(2**ndim)], dtype=float)
    assert np.array_equal(nlinear_interpolate(lams, corners), corners)


def test_nlinear_float32_stays_float32() -> None:
    out = nlinear_interpolate(np.full((3, 2), 0.5, np.float32), np.ones(4, np.float32))
    assert out.dtype == np.float32 and out.shape == (3,)


def test_nlinear_errors() -> None:
    with pytest.raises(ValueError, match=r"2\*\*N = 4 entries along axis 0 for N = 2"):
        nlinear_interpolate([0.5, 0.5], np.zeros(3))
    with pytest.raises(ValueError, match="lams must be finite"):
        nlinear_interpolate([np.nan], np.zeros(2))
    with pytest.raises(ValueError, match="corners must be finite"):
        nlinear_interpolate([0.5], [0.0, np.inf])
