"""Tests of rational Bezier curves (``Bezier(c, w=...)``, kernel ``bezier_rational`` in
kernels/bezier.cl) and of the polynomial ``Bezier.antiderivative`` / ``Bezier.integrate``.

Every evaluation test runs once per backend (numpy reference, OpenCL kernel) and per dtype.
Oracles: geomdl (a Bezier curve is a NURBS curve with knots [0]*(k+1) + [1]*(k+1); geomdl
evaluates and differentiates it with Piegl & Tiller's algorithms A4.1/A4.2, in pure Python),
the exact conic (the quarter circle has radius 1 everywhere), the non-rational curve (equal
weights), scipy.interpolate.BPoly (antiderivative, integrate) and exact Fraction arithmetic.
"""

from __future__ import annotations

import math
import zlib
from fractions import Fraction

import numpy as np
import pytest
from conftest import size
from geomdl import NURBS
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import BPoly

from clinterp import engine
from clinterp.bezier import (
    MAX_KERNEL_RATIONAL_NU,
    Bezier,
    rational_bezier_evaluate_cl,
)
from clinterp.reference.bernstein import (
    bezier_antiderivative_coefficients,
    bezier_derivative_coefficients,
    rational_bezier_evaluate,
    rational_to_homogeneous,
)

pytestmark = pytest.mark.kernel

EPS = {np.dtype(np.float32): float(np.finfo(np.float32).eps),
       np.dtype(np.float64): float(np.finfo(np.float64).eps)}


def _rng(*key: object) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(repr(key).encode()))  # the same in every run


def _geomdl(c: np.ndarray, w: np.ndarray, s: np.ndarray, order: int = 0) -> np.ndarray:
    """Values and derivatives up to ``order`` by geomdl, shape (order + 1, len(s), dim)."""
    c = np.asarray(c, dtype=np.float64).reshape(c.shape[0], -1)
    w = np.asarray(w, dtype=np.float64)
    n = c.shape[0] - 1
    crv = NURBS.Curve()
    crv.degree = n
    crv.ctrlptsw = [[*(ci * wi).tolist(), float(wi)] for ci, wi in zip(c, w)]
    crv.knotvector = [0.0] * (n + 1) + [1.0] * (n + 1)
    out = np.array([crv.derivatives(float(si), order=order) for si in s])  # (S, order+1, dim)
    return out.transpose(1, 0, 2)


def _rational_bound(c: np.ndarray, w: np.ndarray, s: np.ndarray, nu: int,
                    dtype: type) -> np.ndarray:
    """First-order running error bound of the rational evaluation, per point and component.

    With ``u = eps/2``: ``A^(q)`` and ``W^(q)`` (de Casteljau of the rounded hodographs
    ``h^(q)`` of ``[w c, w]``, degree ``N_q = max(N - q, 0)``) carry
    ``E_q = (1.5 N_q + 1) eps max|h^(q)|`` (clinterp.bounds "bezier"); the recursion
    ``P_m = (A_m - sum_j binom(m, j) W_j P_{m-j}) / W_0`` propagates them:
    ``e_m = (E^A_m + sum_j binom(m, j) (E^W_j |P_{m-j}| + |W_j| e_{m-j})
    + 2 (m + 1) u (|A_m| + sum_j binom(m, j) |W_j| |P_{m-j}|)) / W_0 + u |P_m|`` (the sum's
    roundings and the division), computed here from the float64 values, times 2 for the
    second-order terms.
    """
    eps = EPS[np.dtype(dtype)]
    u = eps / 2
    h = rational_to_homogeneous(c, w)
    d = c.reshape(c.shape[0], -1).shape[1]
    vals, errs = [], []
    for q in range(nu + 1):
        hq = bezier_derivative_coefficients(h, q)
        nq = hq.shape[0] - 1
        vals.append(BPoly(hq[:, None, :], [0.0, 1.0])(s))  # (S, d + 1)
        errs.append((1.5 * nq + 1) * eps * np.abs(hq).max(axis=0) + 0 * vals[-1])
    wv = [v[:, d:] for v in vals]
    ew = [e[:, d:] for e in errs]
    p, e = [], []
    for m in range(nu + 1):
        a, ea = vals[m][:, :d], errs[m][:, :d]
        num = a.copy()
        mag = np.abs(a)
        err = ea.copy()
        for j in range(1, m + 1):
            cb = math.comb(m, j)
            num = num - cb * wv[j] * p[m - j]
            mag = mag + cb * np.abs(wv[j] * p[m - j])
            err = err + cb * (ew[j] * np.abs(p[m - j]) + np.abs(wv[j]) * e[m - j])
        pm = num / wv[0]
        p.append(pm)
        e.append((err + 2 * (m + 1) * u * mag) / wv[0] + u * np.abs(pm))
    return 2 * e[nu]


def _check(got: np.ndarray, want: np.ndarray, dtype: type, tol64: float,
           bound32: np.ndarray | float) -> None:
    assert got.dtype == np.dtype(dtype)
    assert got.shape == want.shape, (got.shape, want.shape)
    err = np.abs(got.astype(np.float64) - want)
    tol = tol64 if np.dtype(dtype) == np.float64 else bound32
    assert (err <= tol).all(), f"max error {err.max():.3e}, worst excess {(err - tol).max():.3e}"


# ------------------------------------------------------------------------------------ oracles


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("degree", [1, 2, 3, 5, 8])
def test_vs_geomdl(backend: str, dtype: type, degree: int, dim: int) -> None:
    rng = _rng("geomdl", degree, dim)
    c = rng.uniform(-3, 3, (degree + 1, dim)).astype(dtype)
    w = rng.uniform(0.3, 3.0, degree + 1).astype(dtype)
    s = np.concatenate([[0.0, 1.0, 0.5], rng.random(37)]).astype(dtype)
    s64 = s.astype(np.float64)
    want = _geomdl(c, w, s64, order=2)
    bz = Bezier(c, w=w, backend=backend)
    for nu in range(3):
        got = bz(s, nu)
        scale = float(np.abs(want[nu]).max()) + 1.0
        bnd = _rational_bound(c.astype(np.float64), w.astype(np.float64), s64, nu, dtype)
        _check(got, want[nu], dtype, 1e-12 * scale, bnd)


@pytest.mark.parametrize("nu", [0, 1, 2])
def test_derivative_object_vs_geomdl(backend: str, dtype: type, nu: int) -> None:
    # derivative() of a rational curve is a rational curve of degree (nu + 1) N
    # (P^(nu) = D_nu / W^(nu + 1))
    rng = _rng("derobj", nu)
    c = rng.uniform(-2, 2, (4, 3)).astype(dtype)
    w = rng.uniform(0.5, 2.0, 4).astype(dtype)
    s = rng.random(25)
    der = Bezier(c, w=w, backend=backend).derivative(nu)
    assert der.rational and der.degree == 3 * (nu + 1)
    assert der.c.dtype == np.dtype(dtype) and der.w is not None and (der.w > 0).all()
    want = _geomdl(c, w, s, order=nu)[nu]
    got = der(s.astype(dtype))
    scale = float(np.abs(want).max()) + 1.0
    if np.dtype(dtype) == np.float64:
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)
    else:
        # the new control points and weights are rounded once to float32 (relative u each),
        # then evaluated: the bound of the derivative curve itself, plus that perturbation
        bnd = _rational_bound(der.c.astype(np.float64), der.w.astype(np.float64), s, 0, dtype)
        np.testing.assert_allclose(got, want, rtol=0,
                                   atol=float(bnd.max()) + 64 * EPS[np.dtype(dtype)] * scale)


@pytest.mark.parametrize("nu", [3, 5])
def test_derivative_object_wide_weights(backend: str, dtype: type, nu: int) -> None:
    # weights that vary by 1e6 (float32 too), and a derivative order whose curve a 2^nu N
    # degree would put beyond the kernel (a cubic's 5th derivative: 96 > MAX_KERNEL_DEGREE);
    # the weights of W^(nu + 1) are scaled by a power of two (exact), so they neither overflow
    # nor underflow the dtype
    rng = _rng("derwide", nu)
    c = rng.uniform(-2, 2, (4, 2)).astype(dtype)
    w = np.array([1.0, 1e6, 1e-0, 30.0], dtype=dtype)
    s = np.linspace(0, 1, 11)
    der = Bezier(c, w=w, backend=backend).derivative(nu)
    assert der.degree == 3 * (nu + 1) and der.w.dtype == np.dtype(dtype)
    assert np.isfinite(der.w).all() and (der.w > 0).all() and der.w.max() <= 1
    want = _geomdl(c, w, s, order=nu)[nu]
    got = der(s.astype(dtype), backend=backend)
    scale = float(np.abs(want).max())
    # one rounding of each control point and weight of a curve of degree 3 (nu + 1) whose
    # weights span 1e6^(nu + 1), then its evaluation: measured 3.1e-8 (float32) and 2.4e-16
    # (float64) relative to max|P^(nu)|, both backends
    tol = (64 * EPS[np.dtype(dtype)] if np.dtype(dtype) == np.float32 else 1e-12) * scale
    np.testing.assert_allclose(got, want, rtol=0, atol=tol)
    # a weight vector scaled by 2^600 (its squares overflow float64) gives the same curve
    if np.dtype(dtype) == np.float64:
        huge = Bezier(c, w=w * 2.0**600, backend=backend).derivative(nu)
        np.testing.assert_array_equal(huge.c, der.c)
        np.testing.assert_array_equal(huge.w, der.w)
    # weights whose powers no dtype can hold: a clear error
    big = 1e30 if np.dtype(dtype) == np.float32 else 1e300
    with pytest.raises(ValueError, match=r"derivative\(3\) of this rational curve needs weights"):
        Bezier(c, w=np.array([1.0, big, 1.0, 1.0], dtype=dtype)).derivative(3)


def test_quarter_circle(backend: str, dtype: type) -> None:
    # the exact conic: control points (1,0), (1,1), (0,1), weights 1, sqrt(2)/2, 1
    c = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], dtype=dtype)
    w = np.array([1.0, math.sqrt(2) / 2, 1.0], dtype=dtype)
    s = np.linspace(0, 1, size(10_001)).astype(dtype)
    bz = Bezier(c, w=w, backend=backend)
    p = bz(s).astype(np.float64)
    r = np.hypot(p[:, 0], p[:, 1])
    eps = EPS[np.dtype(dtype)]
    # measured on 1e5 points: float64 max |r - 1| = 1.00 eps64 (numpy, both kernel layouts);
    # float32 0.93 eps32 (kernel, lanes and scalar), 1.04 eps32 (numpy)
    assert np.abs(r - 1).max() <= 4 * eps, np.abs(r - 1).max() / eps
    np.testing.assert_array_equal(p[0], [1, 0])
    np.testing.assert_array_equal(p[-1], [0, 1])
    # the tangent is perpendicular to the radius: P . P' = 0
    dp = bz(s, 1).astype(np.float64)
    assert np.abs((p * dp).sum(axis=1)).max() <= 32 * eps * np.abs(dp).max()
    # and the parameter moves monotonically along the arc
    assert (np.diff(np.arctan2(p[:, 1], p[:, 0])) >= 0).all()


@given(
    degree=st.sampled_from([0, 1, 2, 5]),
    dim=st.sampled_from([1, 3]),
    weight=st.floats(0.125, 8.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_equal_weights_are_polynomial(backend: str, dtype: type, degree: int, dim: int,
                                      weight: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    c = rng.uniform(-5, 5, (degree + 1, dim)).astype(dtype)
    w = np.full(degree + 1, weight, dtype=dtype)
    s = rng.random(23).astype(dtype)
    rat = Bezier(c, w=w, backend=backend)(s)
    poly = Bezier(c, backend=backend)(s)
    assert rat.dtype == poly.dtype == np.dtype(dtype)
    # A = w P and W = w (rounded hodographs of w c): both carry the de Casteljau error of the
    # polynomial, relative; the quotient adds 2 more roundings
    eps = EPS[np.dtype(dtype)]
    tol = 2 * (1.5 * degree + 2) * eps * float(np.abs(c).max())
    np.testing.assert_allclose(rat, poly, rtol=0, atol=tol)


@pytest.mark.parametrize("s", [0.0, 0.3, 0.5, 1.0])
def test_split_and_elevate_vs_geomdl(backend: str, dtype: type, s: float) -> None:
    rng = _rng("split", s)
    c = rng.uniform(-2, 2, (5, 3)).astype(dtype)
    w = rng.uniform(0.5, 2.0, 5).astype(dtype)
    bz = Bezier(c, w=w, backend=backend)
    t = np.linspace(0, 1, 17)
    left, right = bz.split(s)
    up = bz.elevate()
    assert left.rational and right.rational and up.degree == 5 and up.rational
    assert left.c.dtype == np.dtype(dtype) and left.w.dtype == np.dtype(dtype)
    tol = 1e-12 if np.dtype(dtype) == np.float64 else 64 * EPS[np.dtype(dtype)]
    tol *= 4  # |P| <= 2 and the curve's Lipschitz constant on [0, 1]
    for piece, param in ((left, s * t), (right, s + (1 - s) * t), (up, t)):
        want = _geomdl(c, w, param)[0]
        got = piece(t.astype(dtype))
        np.testing.assert_allclose(got, want, rtol=0, atol=tol)


# --------------------------------------------------------------------- layouts and chunking


@pytest.mark.parametrize("variant", ["lanes", "scalar"])
@pytest.mark.parametrize("vshape", [(), (2,), (3,), (2, 3)], ids=str)
def test_chunks_tails_and_variants(dtype: type, variant: str, vshape: tuple) -> None:
    rng = _rng("chunks", vshape)
    c = rng.standard_normal((5, *vshape)).astype(dtype)
    w = rng.uniform(0.5, 2, 5).astype(dtype)
    rt = engine.get_runtime().with_variant(variant)
    x = rng.random(size(3 * 16 + 7, 37)).astype(dtype)
    whole = rational_bezier_evaluate_cl(c, w, x, device=rt)
    assert whole.shape == x.shape + vshape and whole.dtype == np.dtype(dtype)
    want = rational_bezier_evaluate(c.astype(np.float64), w.astype(np.float64),
                                    x.astype(np.float64))
    bnd = _rational_bound(c.astype(np.float64), w.astype(np.float64), x.astype(np.float64), 0,
                          dtype)
    tol = 1e-12 if np.dtype(dtype) == np.float64 else bnd.reshape(want.shape)
    assert (np.abs(whole - want) <= tol).all()
    for chunk in (1, 5, 16):
        st_: dict = {}
        got = rational_bezier_evaluate_cl(c, w, x, chunk=chunk, device=rt, stats=st_)
        np.testing.assert_array_equal(got, whole)  # independent of chunking and lanes
        assert st_["chunks"] == -(-x.size // chunk)
    # derivatives through the same layouts
    got1 = rational_bezier_evaluate_cl(c, w, x, 2, device=rt, chunk=7)
    want1 = rational_bezier_evaluate(c.astype(np.float64), w.astype(np.float64),
                                     x.astype(np.float64), 2)
    np.testing.assert_allclose(got1, want1, rtol=0,
                               atol=(1e-11 if np.dtype(dtype) == np.float64 else 1e-3)
                               * (np.abs(want1).max() + 1))


def test_shapes_and_empty(backend: str) -> None:
    c = _rng("shapes").standard_normal((4, 2, 3))
    w = np.array([1.0, 2.0, 0.5, 1.0])
    bz = Bezier(c, w=w, backend=backend)
    assert bz.rational and bz.w is not None and "rational=True" in repr(bz)
    x = np.linspace(0, 1, 12).reshape(3, 4)
    out = bz(x)
    assert out.shape == (3, 4, 2, 3)
    want = _geomdl(c, w, x.reshape(-1))[0].reshape(3, 4, 2, 3)
    np.testing.assert_allclose(out, want, atol=1e-13)
    assert bz(0.25).shape == (2, 3)
    assert bz(np.zeros((0, 5))).shape == (0, 5, 2, 3)
    assert Bezier(np.zeros((3, 0)), w=[1, 2, 3], backend=backend)(np.zeros(4)).shape == (4, 0)
    scalar = Bezier([1.0, 3.0], w=[1.0, 3.0], backend=backend)
    # (1 * 1 * (1 - s) + 3 * 3 * s) / ((1 - s) + 3 s) at s = 1/2: 10/4
    assert float(scalar(0.5)) == 2.5
    # beyond the derivative order where a polynomial vanishes, a rational one does not
    assert np.abs(scalar(0.5, 3)).max() > 0


def test_high_derivative_numpy_only() -> None:
    c = _rng("highnu").standard_normal((3, 2))
    w = np.array([1.0, 0.7, 1.3])
    s = np.linspace(0.1, 0.9, 5)
    nu = MAX_KERNEL_RATIONAL_NU + 1
    got = Bezier(c, w=w, backend="numpy")(s, 5)
    np.testing.assert_allclose(got, _geomdl(c, w, s, 5)[5], rtol=1e-9)
    with pytest.raises(ValueError, match=rf"nu <= {MAX_KERNEL_RATIONAL_NU}, got nu {nu}"):
        Bezier(c, w=w)(s, nu)


# -------------------------------------------------------------------------------- bad input


def test_weight_errors() -> None:
    c = np.ones((3, 2))
    with pytest.raises(ValueError, match=r"w must have shape \(3,\) \(one weight per control "
                       r"point\), got shape \(2,\)"):
        Bezier(c, w=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"w must have 1 dimension\(s\), got shape \(3, 1\)"):
        Bezier(c, w=np.ones((3, 1)))
    with pytest.raises(ValueError, match=r"w must be > 0 \(every weight\), got w\[1\] = "):
        Bezier(c, w=[1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"w must be > 0 .* got w\[2\] = "):
        Bezier(c, w=[1.0, 1.0, -2.0])
    with pytest.raises(ValueError, match=r"w must be finite"):
        Bezier(c, w=[1.0, np.nan, 1.0])
    with pytest.raises(TypeError, match=r"w must hold real numbers"):
        Bezier(c, w=["a", "b", "c"])
    with pytest.raises(ValueError, match=r"w must have shape \(3,\)"):
        rational_bezier_evaluate_cl(c, [1.0], [0.5])
    bz = Bezier(c, w=[1.0, 2.0, 1.0])
    with pytest.raises(NotImplementedError, match=r"antiderivative\(\) is defined for "
                       r"polynomial Bezier curves only"):
        bz.antiderivative()
    with pytest.raises(NotImplementedError, match=r"integrate\(\) is defined"):
        bz.integrate(0, 1)
    with pytest.raises(ValueError, match=r"non-positive weights"):
        Bezier(c, w=[1.0, 5.0, 1.0]).split(3.0)


# ------------------------------------------------------------------ polynomial integrals


def _bpoly(c: np.ndarray) -> BPoly:
    c = np.asarray(c, dtype=np.float64)
    return BPoly(c.reshape(c.shape[0], 1, *c.shape[1:]), [0.0, 1.0])


def _exact_integral(c: np.ndarray, a: Fraction, b: Fraction) -> np.ndarray:
    """int_a^b sum_k c_k binom(N,k) (1-x)^(N-k) x^k dx in Fractions (power form, term by term)."""
    n = c.shape[0] - 1
    cf = c.reshape(n + 1, -1)
    out = []
    for d in range(cf.shape[1]):
        p = [Fraction(0)] * (n + 1)
        for k in range(n + 1):
            ck = Fraction(float(cf[k, d])) * math.comb(n, k)
            for i in range(n - k + 1):
                p[k + i] += ck * math.comb(n - k, i) * (-1) ** i
        out.append(float(sum((p[j] * (b ** (j + 1) - a ** (j + 1)) / (j + 1)
                              for j in range(n + 1)), Fraction(0))))
    return np.array(out).reshape(c.shape[1:])


@pytest.mark.parametrize("vshape", [(), (3,)], ids=str)
@pytest.mark.parametrize("degree", [0, 1, 3, 7])
def test_antiderivative_vs_bpoly(backend: str, dtype: type, degree: int, vshape: tuple) -> None:
    rng = _rng("anti", degree, vshape)
    c = rng.standard_normal((degree + 1, *vshape)).astype(dtype)
    bz = Bezier(c, backend=backend)
    x = np.concatenate([[0.0, 1.0], rng.uniform(-0.5, 1.5, 30)]).astype(dtype)
    for nu in (1, 2):
        anti = bz.antiderivative(nu)
        assert anti.degree == degree + nu and anti.c.dtype == np.dtype(dtype)
        ref = _bpoly(c.astype(np.float64)).antiderivative(nu)
        # same control points as BPoly's antiderivative (its c is (k + 1 + nu, 1, ...))
        np.testing.assert_allclose(anti.c, ref.c[:, 0], rtol=0,
                                   atol=4 * EPS[np.dtype(dtype)] * np.abs(ref.c).max())
        want = ref(x.astype(np.float64))
        growth = float(np.max(np.abs(x.astype(np.float64)) + np.abs(1 - x.astype(np.float64))))
        scale = float(np.abs(anti.c).max()) * growth ** (degree + nu)
        tol = (1.5 * (degree + nu) + 2) * EPS[np.dtype(dtype)] * scale
        np.testing.assert_allclose(anti(x), want, rtol=0,
                                   atol=max(tol, 1e-13 * scale))
    # the derivative of the antiderivative is the curve (exact: N+1 * (e_{j+1} - e_j) = c_j)
    back = bezier_derivative_coefficients(
        bezier_antiderivative_coefficients(c.astype(np.float64)), 1)
    np.testing.assert_allclose(back, c, rtol=0, atol=4 * EPS[np.dtype(dtype)] * np.abs(c).max())


@pytest.mark.parametrize(("a", "b"), [(0, 1), (0.25, 0.75), (1, 0), (-0.5, 2.0), (1.5, 3.0)])
@pytest.mark.parametrize("degree", [0, 2, 5])
def test_integrate_vs_bpoly_and_fractions(dtype: type, degree: int, a: float, b: float) -> None:
    rng = _rng("integ", degree)
    c = rng.uniform(-2, 2, (degree + 1, 2)).astype(dtype)
    bz = Bezier(c)
    got = bz.integrate(a, b)
    assert got.shape == (2,) and got.dtype == np.dtype(dtype)
    exact = _exact_integral(c, Fraction(a), Fraction(b))
    via_scipy = _bpoly(c).integrate(a, b, extrapolate=True)
    reach = max(1.0, abs(a), abs(b), abs(1 - a), abs(1 - b))
    scale = float(np.abs(c).max()) * reach ** (degree + 2)
    tol = (1e-13 if np.dtype(dtype) == np.float64 else EPS[np.dtype(dtype)]) * scale
    np.testing.assert_allclose(got, exact, rtol=0, atol=tol)
    np.testing.assert_allclose(via_scipy, exact, rtol=0, atol=1e-13 * scale)
    if (a, b) == (0, 1):  # sum c_k / (N + 1), exactly (up to the rounding of the sum)
        np.testing.assert_allclose(got, c.astype(np.float64).sum(axis=0) / (degree + 1),
                                   rtol=0, atol=tol)
    scalar = Bezier(c[:, 0]).integrate(a, b)
    assert scalar.shape == ()
    np.testing.assert_allclose(scalar, exact[0], rtol=0, atol=tol)
