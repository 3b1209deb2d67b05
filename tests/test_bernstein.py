"""Tests of the pure-numpy Bernstein / Bezier reference (clinterp.reference.bernstein).

Oracles: scipy.interpolate.BPoly, the ``bezier`` package, exact ``fractions.Fraction``
arithmetic, numpy.polynomial, and hypothesis properties.
"""

from __future__ import annotations

import math
from fractions import Fraction

import bezier as bezier_pkg
import numpy as np
import pytest
from _tol import assert_close
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import BPoly

from clinterp.reference.bernstein import (
    bernstein_basis,
    bernstein_basis_uv,
    bernstein_evaluate,
    bernstein_to_power,
    bezier_derivative_coefficients,
    bezier_evaluate,
    bezier_split,
    de_casteljau,
    degree_elevate,
    power_to_bernstein,
)

DEGREES = [0, 1, 2, 5, 15, 30]
VSHAPES = [(), (1,), (3,), (2, 3)]


def _rng(*key: object) -> np.random.Generator:
    return np.random.default_rng(abs(hash(repr(key))) % 2**32)


def _exact_value(c: np.ndarray, x: float) -> np.ndarray:
    """sum_k c_k binom(N,k) (1-x)^(N-k) x^k in exact rational arithmetic (c: (N+1, D))."""
    n = c.shape[0] - 1
    xf = Fraction(float(x))
    out = []
    for d in range(c.shape[1]):
        s = sum(
            Fraction(float(c[k, d])) * math.comb(n, k) * (1 - xf) ** (n - k) * xf**k
            for k in range(n + 1)
        )
        out.append(float(s))
    return np.array(out)


def _bpoly(c: np.ndarray) -> BPoly:
    c = np.asarray(c, dtype=np.float64)
    return BPoly(c.reshape(c.shape[0], 1, *c.shape[1:]), [0.0, 1.0])


def _bpoly_eval(c: np.ndarray, x: np.ndarray, nu: int = 0) -> np.ndarray:
    """scipy's BPoly value or derivative (it rejects nu > degree: the derivative is then 0)."""
    c = np.asarray(c, dtype=np.float64)
    if nu > c.shape[0] - 1:
        return np.zeros(np.shape(x) + c.shape[1:])
    return _bpoly(c)(np.asarray(x, dtype=np.float64), nu)


# ---------------------------------------------------------------------------------------- basis


@pytest.mark.parametrize("degree", DEGREES)
@pytest.mark.parametrize("nu", [0, 1, 2])
def test_basis_vs_bpoly(degree: int, nu: int, dtype: type) -> None:
    v = np.linspace(0, 1, 41).astype(dtype)
    got = bernstein_basis(degree, v, nu)
    assert got.shape == (41, degree + 1) and got.dtype == dtype
    for k in range(degree + 1):
        e = np.zeros(degree + 1)
        e[k] = 1.0
        want = _bpoly_eval(e, v, nu)
        if nu == 0:
            # the triangular recurrence is de Casteljau on a unit coefficient vector
            assert_close(got[:, k], want, "bezier", dtype, scale=1.0, degree=degree)
            continue
        # derivative: nu differencing steps of values bounded by 1, each scaled by p <= N, so
        # the error is at most ~ N!/(N-nu)! 2^nu times the basis error
        scale = math.perm(degree, nu) * 2.0**nu
        tol = 2 * scale * (1.5 * degree + 1) * np.finfo(dtype).eps
        np.testing.assert_allclose(got[:, k], want, rtol=0, atol=max(tol, 1e-300))


@given(
    degree=st.integers(0, 30),
    v=st.lists(st.floats(0, 1), min_size=1, max_size=20),
)
def test_basis_partition_of_unity_and_nonnegative(degree: int, v: list[float]) -> None:
    b = bernstein_basis(degree, np.array(v))
    assert (b >= 0).all()
    np.testing.assert_allclose(b.sum(axis=-1), 1.0, rtol=0, atol=(degree + 1) * 1e-15)


@pytest.mark.parametrize("degree", DEGREES)
def test_basis_uv_equals_1d_form(degree: int) -> None:
    v = _rng("uv", degree).random(50)
    np.testing.assert_array_equal(bernstein_basis_uv(degree, 1 - v, v), bernstein_basis(degree, v))


@given(
    degree=st.integers(0, 12),
    u=st.fractions(-2, 2, max_denominator=64),
    v=st.fractions(-2, 2, max_denominator=64),
)
def test_basis_uv_homogeneous_form_exact(degree: int, u: Fraction, v: Fraction) -> None:
    # u + v != 1 allowed: the result is binom(N,k) u^(N-k) v^k and sums to (u + v)^N
    got = bernstein_basis_uv(degree, float(u), float(v))
    want = np.array([float(math.comb(degree, k) * u ** (degree - k) * v**k)
                     for k in range(degree + 1)])
    big = float(math.comb(degree, degree // 2)) * 2.0**degree
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * big)
    np.testing.assert_allclose(got.sum(), float((u + v) ** degree), rtol=0,
                               atol=(degree + 1) * 1e-14 * big)


def test_basis_uv_broadcasts() -> None:
    out = bernstein_basis_uv(3, np.full((4, 1), 0.25), np.full((1, 5), 0.75))
    assert out.shape == (4, 5, 4)
    assert bernstein_basis_uv(2, np.float32(0.5), np.float32(0.5)).dtype == np.float32
    assert bernstein_basis_uv(2, np.float32(0.5), 0.5).dtype == np.float64


# ------------------------------------------------------------------------- evaluation: oracles


@pytest.mark.parametrize("vshape", VSHAPES, ids=str)
@pytest.mark.parametrize("degree", DEGREES)
def test_de_casteljau_vs_bpoly(degree: int, vshape: tuple, dtype: type) -> None:
    rng = _rng("dc", degree, vshape)
    c = rng.standard_normal((degree + 1, *vshape)).astype(dtype)
    x = np.concatenate([[0.0, 1.0], rng.random(61)]).astype(dtype)
    got = de_casteljau(c, x)
    assert got.shape == x.shape + vshape and got.dtype == dtype
    want = _bpoly(c)(x.astype(np.float64))
    scale = float(np.abs(c).max())
    if dtype == np.float32:
        assert_close(got, want, "bezier", dtype, scale=scale, degree=degree)
    else:
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("degree", [0, 1, 2, 5, 15, 30])
def test_de_casteljau_vs_bezier_package(degree: int) -> None:
    rng = _rng("pkg", degree)
    c = rng.standard_normal((degree + 1, 3))
    s = rng.random(40)
    want = bezier_pkg.Curve(np.asfortranarray(c.T), degree=degree).evaluate_multi(s).T
    np.testing.assert_allclose(de_casteljau(c, s), want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("degree", [0, 1, 2, 3, 5, 8])
def test_de_casteljau_exact_fractions(degree: int, dtype: type) -> None:
    rng = _rng("frac", degree)
    c = rng.uniform(-3, 3, (degree + 1, 2)).astype(dtype)
    x = np.array([0.0, 0.125, 1 / 3, 0.5, 0.7, 1.0]).astype(dtype)
    want = np.array([_exact_value(c, xi) for xi in x])
    got = de_casteljau(c, x)
    # the exact value of the rounded data; float64 is held to ~1e-15 here
    assert_close(got, want, "bezier", dtype, scale=float(np.abs(c).max()), degree=degree)


@given(
    degree=st.integers(0, 12),
    dim=st.integers(1, 3),
    seed=st.integers(0, 2**32 - 1),
    x=st.lists(st.floats(0, 1), min_size=1, max_size=10),
)
def test_de_casteljau_equals_bernstein_sum(degree: int, dim: int, seed: int, x: list) -> None:
    c = np.random.default_rng(seed).standard_normal((degree + 1, dim))
    a = de_casteljau(c, np.array(x))
    b = bernstein_evaluate(c, np.array(x))
    np.testing.assert_allclose(a, b, rtol=0, atol=(2 * degree + 2) * 2.3e-16 * np.abs(c).max())


@pytest.mark.parametrize("degree", [0, 3, 15])
def test_bernstein_evaluate_float32_bound(degree: int) -> None:
    rng = _rng("bsum", degree)
    c = rng.standard_normal((degree + 1, 3)).astype(np.float32)
    x = rng.random(100).astype(np.float32)
    got = bernstein_evaluate(c, x)
    assert got.dtype == np.float32
    want = _bpoly(c)(x.astype(np.float64))
    assert_close(got, want, "bernstein_sum", np.float32, scale=float(np.abs(c).max()),
                 degree=degree)


def test_evaluate_shapes_and_outside_domain() -> None:
    c = _rng("shape").standard_normal((4, 2, 3))
    x = np.linspace(-1, 2, 12).reshape(3, 4)
    assert de_casteljau(c, x).shape == (3, 4, 2, 3)
    assert de_casteljau(c, 0.5).shape == (2, 3)
    assert de_casteljau(c, np.zeros(0)).shape == (0, 2, 3)
    # outside [0, 1] the same polynomial is evaluated
    np.testing.assert_allclose(de_casteljau(c, x), _bpoly(c)(x), rtol=1e-12, atol=1e-12)
    # more points than one internal block
    xs = np.linspace(0, 1, (1 << 16) + 3)
    np.testing.assert_allclose(de_casteljau(c[:, 0, 0], xs), _bpoly(c[:, 0, 0])(xs), atol=1e-14)


# ------------------------------------------------------------------- power <-> Bernstein basis


@pytest.mark.parametrize("degree", [0, 1, 2, 5, 12, 20])
def test_power_bernstein_round_trip_exact(degree: int) -> None:
    rng = _rng("exact", degree)
    c = np.array([Fraction(int(p), int(q)) for p, q in
                  zip(rng.integers(-50, 50, degree + 1), rng.integers(1, 20, degree + 1))],
                 dtype=object)
    a = bernstein_to_power(c)
    assert a.dtype == object
    back = power_to_bernstein(a)
    assert list(back) == list(c)
    # the two forms agree exactly at rational points (evaluated independently)
    for xf in (Fraction(0), Fraction(1, 3), Fraction(5, 7), Fraction(1), Fraction(-2)):
        bern = sum(c[k] * math.comb(degree, k) * (1 - xf) ** (degree - k) * xf**k
                   for k in range(degree + 1))
        power = sum(a[j] * xf**j for j in range(degree + 1))
        assert bern == power


def test_power_to_bernstein_known_cases() -> None:
    n = 6
    # 1 = sum_k B_k (partition of unity); x = sum_k (k/N) B_k (linear precision)
    one = np.zeros(n + 1, dtype=object)
    one[0] = 1
    assert list(power_to_bernstein(one)) == [1] * (n + 1)
    lin = np.zeros(n + 1, dtype=object)
    lin[1] = Fraction(1)
    assert list(power_to_bernstein(lin)) == [Fraction(k, n) for k in range(n + 1)]


@pytest.mark.parametrize("degree", [0, 1, 4, 8])
def test_power_conversion_float(degree: int) -> None:
    rng = _rng("pf", degree)
    c = rng.standard_normal((degree + 1, 2))
    a = bernstein_to_power(c)
    x = rng.random(30)
    want = _bpoly(c)(x)
    np.testing.assert_allclose(np.polynomial.polynomial.polyval(x, a).T, want,
                               atol=3.0**degree * 1e-14)
    np.testing.assert_allclose(power_to_bernstein(a), c, atol=3.0**degree * 1e-14)


def test_power_conversion_errors() -> None:
    with pytest.raises(TypeError, match=r"object-dtype c must hold int or fractions.Fraction"):
        bernstein_to_power(np.array([Fraction(1), 0.5], dtype=object))
    with pytest.raises(TypeError, match=r"object-dtype a must hold"):
        power_to_bernstein(np.array([True, 1], dtype=object))
    with pytest.raises(ValueError, match=r"c must have shape \(degree \+ 1, ...\).*shape \(0,\)"):
        bernstein_to_power(np.zeros(0, dtype=object))
    with pytest.raises(ValueError, match=r"a must have at least 1 dimension"):
        power_to_bernstein(1.0)


# --------------------------------------------------------------- derivatives, split, elevation


@pytest.mark.parametrize("degree", [0, 1, 2, 5, 15])
@pytest.mark.parametrize("nu", [0, 1, 2, 3, 6])
def test_derivative_vs_bpoly(degree: int, nu: int) -> None:
    rng = _rng("der", degree, nu)
    c = rng.standard_normal((degree + 1, 3))
    d = bezier_derivative_coefficients(c, nu)
    assert d.shape == (max(degree - nu, 0) + 1, 3)
    x = rng.random(25)
    want = _bpoly_eval(c, x, nu)
    scale = max(1.0, float(np.abs(d).max()))
    np.testing.assert_allclose(bezier_evaluate(c, x, nu), want, rtol=0, atol=1e-12 * scale)
    if nu > degree:
        assert not bezier_evaluate(c, x, nu).any()


def test_derivative_vs_finite_difference() -> None:
    c = _rng("fd").standard_normal((6, 2))
    x = np.linspace(0.1, 0.9, 9)
    h = 1e-5
    fd = (de_casteljau(c, x + h) - de_casteljau(c, x - h)) / (2 * h)
    np.testing.assert_allclose(bezier_evaluate(c, x, 1), fd, rtol=0, atol=1e-7)


@pytest.mark.parametrize("degree", [0, 1, 3, 7])
@pytest.mark.parametrize("s", [0.0, 0.3, 0.5, 1.0])
def test_split(degree: int, s: float) -> None:
    c = _rng("split", degree).standard_normal((degree + 1, 2))
    left, right = bezier_split(c, s)
    t = np.linspace(0, 1, 17)
    np.testing.assert_allclose(de_casteljau(left, t), de_casteljau(c, s * t), atol=1e-13)
    np.testing.assert_allclose(de_casteljau(right, t), de_casteljau(c, s + (1 - s) * t),
                               atol=1e-13)
    if degree > 0:
        want = bezier_pkg.Curve(np.asfortranarray(c.T), degree=degree).specialize(0, s).nodes.T
        np.testing.assert_allclose(left, want, atol=1e-13)


@pytest.mark.parametrize("degree", [0, 1, 4, 9])
def test_degree_elevate(degree: int) -> None:
    c = _rng("elev", degree).standard_normal((degree + 1, 3))
    e = degree_elevate(c)
    assert e.shape == (degree + 2, 3)
    x = np.linspace(0, 1, 13)
    np.testing.assert_allclose(de_casteljau(e, x), de_casteljau(c, x), atol=1e-13)
    want = bezier_pkg.Curve(np.asfortranarray(c.T), degree=degree).elevate().nodes.T
    np.testing.assert_allclose(e, want, atol=1e-13)


# -------------------------------------------------------------------------------- bad input


def test_reference_errors() -> None:
    with pytest.raises(ValueError, match=r"degree must be >= 0, got -1"):
        bernstein_basis(-1, 0.5)
    with pytest.raises(TypeError, match=r"degree must be an integer, got 2.5"):
        bernstein_basis_uv(2.5, 0.5, 0.5)
    with pytest.raises(ValueError, match=r"Shapes of u \(2,\) and v \(3,\) do not broadcast"):
        bernstein_basis_uv(2, np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match=r"u must be finite"):
        bernstein_basis_uv(2, np.nan, 0.5)
    with pytest.raises(ValueError, match=r"c must have at least 1 dimension\(s\), got shape \(\)"):
        de_casteljau(1.0, 0.5)
    with pytest.raises(ValueError, match=r"at least one coefficient, got shape \(0, 3\)"):
        bernstein_evaluate(np.zeros((0, 3)), 0.5)
    with pytest.raises(ValueError, match=r"x must be finite: 1 of 2 values"):
        de_casteljau([1.0, 2.0], [0.5, np.inf])
    with pytest.raises(TypeError, match=r"x must hold real numbers, got dtype complex128"):
        bezier_evaluate([1.0, 2.0], np.array([0.5j]))
    with pytest.raises(ValueError, match=r"nu must be >= 0, got -1"):
        bezier_derivative_coefficients([1.0, 2.0], -1)
    with pytest.raises(ValueError, match=r"s must have 0 dimension\(s\), got shape \(2,\)"):
        bezier_split([1.0, 2.0], [0.1, 0.2])
    with pytest.raises(ValueError, match=r"c must be finite"):
        degree_elevate([1.0, np.nan])
