"""Rational B-splines (NURBS): BSpline(..., w=), clinterp.reference.bspline and bspline.cl.

Oracles: geomdl ``NURBS.Curve`` (values and derivatives, evaluated by its own algorithms),
exact conics (the unit circle: radius 1 at every parameter, the tangent perpendicular to the
radius), scipy's non-rational BSpline on the homogeneous coordinates (``A / W`` and the
first-derivative quotient rule written out), and the hypothesis property that equal weights
give the non-rational curve.

float32 bound (derived in ``rational_bound``): the homogeneous numerator ``A`` and weight
``W`` each carry the de Boor bound ``g = GROWTH["bspline"](k - j)`` of their ``j``-th
derivative's coefficients; ``C = A / W`` then errs by
``(|dA| + |C| |dW|) / W + eps/2 |C|``, and ``C^(j) = (A^(j) - sum binom(j, i) W^(i) C^(j-i)) / W``
propagates the errors of every term (to first order).
"""

from __future__ import annotations

from math import comb

import numpy as np
import pytest
from _tol import EPS, bound
from conftest import size
from geomdl import NURBS
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import BSpline as SciBSpline

from clinterp.bspline import BSpline, bspline_evaluate_cl
from clinterp.reference import bspline as ref

pytestmark = pytest.mark.kernel

S2 = np.sqrt(0.5)
QUARTER = ([0, 0, 0, 1, 1, 1], [[1, 0], [1, 1], [0, 1]], [1, S2, 1])
FULL_T = [0, 0, 0, 0.25, 0.25, 0.5, 0.5, 0.75, 0.75, 1, 1, 1]
FULL_C = [[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1], [1, 0]]
FULL_W = [1, S2, 1, S2, 1, S2, 1, S2, 1]


def _f32_exact(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def random_nurbs(rng: np.random.Generator, k: int, n: int, dim: int, dtype: type):
    """Clamped knots on [0, 1] exact in float32, control points (dtype), weights in [0.3, 3]."""
    inner = np.sort(rng.uniform(0.05, 0.95, n - k - 1))
    t = _f32_exact(np.concatenate([np.zeros(k + 1), inner, np.ones(k + 1)]))
    c = rng.normal(size=(n, dim)).astype(dtype)
    w = rng.uniform(0.3, 3.0, n)
    return t, c, w


def geomdl_curve(t, c, k, w) -> NURBS.Curve:
    g = NURBS.Curve(normalize_kv=False)
    g.degree = k
    c = np.asarray(c, dtype=np.float64)
    g.ctrlptsw = np.column_stack([c * w[:, None], w]).tolist()
    g.knotvector = list(map(float, t))
    return g


def rational_bound(t, c, k, w, x, nu, dtype) -> np.ndarray:
    """Per-point, per-value error bound of C^(nu) (module docstring), from float64 values."""
    eps = EPS[np.dtype(dtype)]
    c64 = np.asarray(c, dtype=np.float64)
    c2 = c64.reshape(c64.shape[0], -1)
    ch = np.column_stack([c2 * w[:, None], w])
    x = np.asarray(x, dtype=np.float64)
    ea, ew, wv, cv, ec = [], [], [], [], []
    for j in range(nu + 1):
        if j <= k:
            cj = ref.bspline_derivative_coefficients(t, ch, k, j)[1]
            ea.append(bound("bspline", dtype, np.abs(cj[:, :-1]).max(), k=k - j))
            ew.append(bound("bspline", dtype, np.abs(cj[:, -1]).max(), k=k - j))
            wv.append(np.abs(SciBSpline(t, w, k)(x, j)))
        else:
            ea.append(0.0)
            ew.append(0.0)
            wv.append(np.zeros_like(x))
        cv.append(np.abs(ref.bspline_evaluate(t, c2, k, x, j, w=w)))
    w0 = wv[0][:, None]
    for j in range(nu + 1):
        e = ea[j] + np.zeros_like(cv[0])  # the numerator's own error
        for i in range(0, j + 1):
            e = e + comb(j, i) * ew[i] * cv[j - i]  # error of W^(i) times C^(j-i)
        for i in range(1, j + 1):
            e = e + comb(j, i) * wv[i][:, None] * ec[j - i]  # W^(i) times the error of C^(j-i)
        ec.append(e / w0 + 0.5 * eps * cv[j] + 8 * EPS[np.dtype(np.float64)] * cv[j].max())
    return ec[nu].reshape(x.shape + np.asarray(c).shape[1:])


def check_rational(got, want, tol, dtype):
    assert got.dtype == np.dtype(dtype)
    got = np.asarray(got, dtype=np.float64)
    assert got.shape == want.shape
    err = np.abs(got - want)
    assert (err <= tol).all(), (
        f"max error {err.max():.3e}, worst ratio to the bound {np.max(err / tol):.3g}"
    )


def radius(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    return np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)


# ------------------------------------------------------------------------------ exact conics


def test_quarter_circle_radius(backend, dtype):
    # radius 1 at every parameter: |r - 1| <= 4 ulp of 1 (np.spacing(1) = eps) in each dtype;
    # measured: float64 1.0 eps (numpy and opencl), float32 0.35 eps (numpy: float64 rounded
    # once), 0.98 eps (opencl: float32 de Boor and division)
    t, c, w = QUARTER
    s = BSpline(t, np.array(c, dtype=dtype), 2, w=w, backend=backend)
    x = np.linspace(0, 1, size(20001, 257)).astype(dtype)
    p = s(x)
    assert p.dtype == np.dtype(dtype) and p.shape == (x.size, 2)
    dev = np.abs(radius(p) - 1).max()
    assert dev <= 4 * EPS[np.dtype(dtype)], dev / EPS[np.dtype(dtype)]
    # the ends and the middle are the exact points (1, 0), (0, 1), (s, s)
    ends = s(np.array([0, 0.5, 1], dtype=dtype)).astype(np.float64)
    np.testing.assert_allclose(ends, [[1, 0], [S2, S2], [0, 1]], rtol=0,
                               atol=2 * EPS[np.dtype(dtype)])
    # the curve moves counter-clockwise from angle 0 to pi/2, monotonically
    ang = np.arctan2(p[:, 1].astype(np.float64), p[:, 0].astype(np.float64))
    assert ang[0] == 0 and abs(ang[-1] - np.pi / 2) < 1e-6 and (np.diff(ang) >= 0).all()


def test_full_circle_radius_and_periodic(backend, dtype):
    s = BSpline(FULL_T, np.array(FULL_C, dtype=dtype), 2, w=FULL_W, backend=backend)
    x = np.linspace(0, 1, size(40001, 257)).astype(dtype)
    dev = np.abs(radius(s(x)) - 1).max()
    # measured: float64 1.0 eps, float32 1.0 eps (both backends)
    assert dev <= 4 * EPS[np.dtype(dtype)], dev / EPS[np.dtype(dtype)]
    # periodic: far outside, on the circle too, and at the same points as the mapped parameter
    sp = BSpline(FULL_T, np.array(FULL_C, dtype=dtype), 2, "periodic", w=FULL_W,
                 backend=backend)
    xf = (np.linspace(-20, 20, size(4001, 97)) + 0.125).astype(dtype)
    pf = sp(xf)
    assert np.abs(radius(pf) - 1).max() <= 4 * EPS[np.dtype(dtype)]
    # float32: the map errs by eps32 (|x| + 1) (20 periods): well below 1e-5 in the parameter
    tol = 1e-12 if dtype == np.float64 else 2 * np.pi * 25 * EPS[np.dtype(dtype)] * 2
    np.testing.assert_allclose(pf.astype(np.float64),
                               s(np.mod(xf.astype(np.float64), 1.0)).astype(np.float64),
                               rtol=0, atol=tol)


@pytest.mark.parametrize("nu", [1, 2])
def test_circle_derivatives_are_geometric(backend, nu):
    # |p| = 1 gives p . p' = 0 and p . p'' + |p'|^2 = 0 (no formula for p' needed)
    s = BSpline(FULL_T, FULL_C, 2, w=FULL_W, backend=backend)
    x = np.linspace(0, 1, size(2001, 101))
    p, d1 = s(x), s(x, 1)
    speed = np.sqrt((d1**2).sum(-1))
    assert speed.min() > 1  # a regular parametrisation
    if nu == 1:
        resid = (p * d1).sum(-1)
    else:
        resid = (p * s(x, 2)).sum(-1) + (d1**2).sum(-1)
    scale = speed.max() ** nu
    assert np.abs(resid).max() <= 1e-13 * scale


# ----------------------------------------------------------------------------- vs geomdl


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_matches_geomdl(backend, dtype, k, dim):
    rng = np.random.default_rng(300 + 10 * k + dim)
    n = k + 6
    t, c, w = random_nurbs(rng, k, n, dim, dtype)
    x = _f32_exact(np.concatenate([rng.uniform(0, 1, size(150)), t[k : n + 1]]))
    g = geomdl_curve(t, c, k, w)
    order = min(k + 1, 3)
    want = np.array([g.derivatives(float(u), order=order) for u in x])  # (m, order+1, dim)
    s = BSpline(t, c, k, w=w, backend=backend)
    for nu in range(order + 1):
        got = s(x.astype(dtype), nu)
        tol = rational_bound(t, c, k, w, x, nu, dtype)
        check_rational(got, want[:, nu], tol, dtype)


def test_geomdl_evaluate_list_many_points(backend):
    rng = np.random.default_rng(7)
    t, c, w = random_nurbs(rng, 3, 20, 3, np.float64)
    g = geomdl_curve(t, c, 3, w)
    x = np.linspace(0, 1, size(2000))
    want = np.array(g.evaluate_list(x.tolist()))
    got = BSpline(t, c, 3, w=w, backend=backend)(x)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * np.abs(want).max())


# ---------------------------------------------------------- homogeneous scipy, value shapes


@pytest.mark.parametrize("vshape", [(), (1,), (2, 2), (5,)], ids=["scalar", "1", "2x2", "5"])
@pytest.mark.parametrize("k", [0, 1, 3, 4])
def test_homogeneous_scipy(backend, dtype, k, vshape):
    rng = np.random.default_rng(400 + k)
    n = k + 8
    t, c, w = random_nurbs(rng, k, n, 1, dtype)
    c = rng.normal(size=(n, *vshape)).astype(dtype)
    x = _f32_exact(rng.uniform(0, 1, size(200)))
    c64 = c.astype(np.float64)
    cw = c64 * w.reshape((-1,) + (1,) * len(vshape))
    A, W = SciBSpline(t, cw, k), SciBSpline(t, w, k)
    wx = W(x).reshape((-1,) + (1,) * len(vshape))
    s = BSpline(t, c, k, w=w, backend=backend)
    got = s(x.astype(dtype))
    assert got.shape == x.shape + vshape
    check_rational(got, A(x) / wx, rational_bound(t, c, k, w, x, 0, dtype), dtype)
    if k >= 1:  # C' = (A' W - A W') / W^2, written out
        w1 = W(x, 1).reshape(wx.shape)
        want = (A(x, 1) * wx - A(x) * w1) / wx**2
        check_rational(s(x.astype(dtype), 1), want, rational_bound(t, c, k, w, x, 1, dtype),
                       dtype)


def test_extrapolate_false_and_outside(backend, dtype):
    rng = np.random.default_rng(8)
    t, c, w = random_nurbs(rng, 3, 9, 2, dtype)
    x = np.array([-0.5, -1e-3, 0, 0.5, 1, 1.001, 2], dtype=dtype)
    s = BSpline(t, c, 3, w=w, backend=backend)
    got = s(x, extrapolate=False)
    assert np.isnan(got[[0, 1, 5, 6]]).all() and not np.isnan(got[2:5]).any()
    # extrapolated: the end pieces of A and W, divided (homogeneous scipy)
    c64 = c.astype(np.float64)
    x64 = x.astype(np.float64)
    want = SciBSpline(t, c64 * w[:, None], 3)(x64) / SciBSpline(t, w, 3)(x64)[:, None]
    tol = 1e-12 if dtype == np.float64 else 1e-4
    np.testing.assert_allclose(s(x).astype(np.float64), want, rtol=tol, atol=tol)


# ------------------------------------------------------------- equal weights = non-rational


@given(
    k=st.integers(0, 5),
    extra=st.integers(1, 8),
    wval=st.floats(0.01, 100.0),
    seed=st.integers(0, 2**32 - 1),
    nu=st.integers(0, 2),
)
def test_equal_weights_give_the_non_rational_curve(backend, dtype, k, extra, wval, seed, nu):
    rng = np.random.default_rng(seed)
    n = k + 1 + extra
    t, c, _ = random_nurbs(rng, k, n, 3, dtype)
    x = _f32_exact(rng.uniform(0, 1, 40)).astype(dtype)
    w = np.full(n, wval)
    rat = BSpline(t, c, k, w=w, backend=backend)(x, nu)
    plain = BSpline(t, c, k, backend=backend)(x, nu)
    assert rat.dtype == plain.dtype == np.dtype(dtype)
    cnu = ref.bspline_derivative_coefficients(t, c, k, nu)[1] if nu <= k else np.zeros(1)
    # both within the rational bound of the float64 curve; W' = 0, so it is 2 g eps max|c_nu|
    # plus the division's rounding (and 1e-300 for the zero derivatives above the degree)
    kd = max(k - nu, 0)
    tol = (2 * bound("bspline", dtype, np.abs(cnu).max(), k=kd) * 2
           + EPS[np.dtype(dtype)] * np.abs(plain).max() + 1e-300)
    np.testing.assert_allclose(rat.astype(np.float64), plain.astype(np.float64), rtol=0,
                               atol=tol)


@pytest.mark.parametrize("scale", [2.0**-200, 1e-50, 1e40, 1e300])
@pytest.mark.parametrize("nu", [0, 1])
def test_weights_beyond_float32_range(backend, dtype, scale, nu):
    """A common factor of the weights does not change the curve; weights float32 cannot hold
    (1e-50, 1e40) still give the quarter circle in float32 (the kernel sees the weights scaled
    by a power of two, which float64 applies exactly: the same bits as with ``w`` itself)."""
    t, c, w = QUARTER
    x = np.linspace(0, 1, 33).astype(dtype)
    w = np.asarray(w)
    with np.errstate(all="raise"):
        got = BSpline(t, np.asarray(c, dtype=dtype), 2, w=w * scale, backend=backend)(x, nu)
    ref_ = BSpline(t, np.asarray(c, dtype=dtype), 2, w=w, backend=backend)(x, nu)
    assert got.dtype == np.dtype(dtype)
    if dtype == np.float64 and scale == 2.0**-200:
        np.testing.assert_array_equal(got, ref_)
    want = ref.bspline_evaluate(t, np.asarray(c, dtype=np.float64), 2, x.astype(np.float64),
                                nu, w=w)
    check_rational(got, want, rational_bound(t, c, 2, w, x, nu, dtype), dtype)


# --------------------------------------------------------------------- kernel paths, chunks


def test_rational_float32_knot_pairs_and_generic_path(monkeypatch):
    # knots float32 cannot separate (1e6 + 0.01 j): the compensated-pair path with BSP_RATIONAL,
    # on the AVX-512 gathers and on the portable vector path
    import clinterp.bspline as mod

    rng = np.random.default_rng(9)
    k, n = 3, 12
    t = 1e6 + 0.01 * np.r_[[0] * k, np.arange(n - k + 1), [n - k] * k]
    c = rng.normal(size=(n, 3)).astype(np.float32)
    w = rng.uniform(0.5, 2, n)
    x = np.float32(t[k]) + rng.uniform(0.001, 0.089, size(300)).astype(np.float32)
    x64 = x.astype(np.float64)
    want = ref.bspline_evaluate(t, c.astype(np.float64), k, x64, w=w)
    ch = np.column_stack([c.astype(np.float64) * w[:, None], w])
    ratio = np.abs(t).max() / 0.01
    g = bound("bspline_knot_pairs", np.float32, 1.0, k=k, ratio=ratio) / EPS[np.dtype(np.float32)]
    scale = (np.abs(ch[:, :3]).max() + np.abs(want).max() * w.max()) / w.min()
    tol = g * EPS[np.dtype(np.float32)] * scale + EPS[np.dtype(np.float32)] * np.abs(want).max()
    for generic in (False, True):
        monkeypatch.setattr(mod, "_FORCE_GENERIC", generic)
        got = mod.bspline_evaluate_cl(t, c, k, x, w=w)
        assert got.dtype == np.float32
        assert np.abs(got - want).max() <= tol


@pytest.mark.parametrize("dtype_", [np.float32, np.float64], ids=["f32", "f64"])
def test_rational_chunks_and_tail(dtype_):
    rng = np.random.default_rng(10)
    t, c, w = random_nurbs(rng, 3, 15, 3, dtype_)
    m = size(100003, 77)  # not a multiple of the lanes: the scalar tail of the vector items
    x = rng.uniform(-0.1, 1.1, m).astype(dtype_)
    whole = bspline_evaluate_cl(t, c, 3, x, w=w)
    parts = bspline_evaluate_cl(t, c, 3, x, w=w, chunk=997)
    np.testing.assert_array_equal(whole, parts)
    for nu in (0, 2):
        per = bspline_evaluate_cl(t, c, 3, x, nu, "periodic", w=w, chunk=1000)
        want = ref.bspline_evaluate(t, c.astype(np.float64), 3,
                                    ref.periodic_points(t, 3, x.astype(np.float64)), nu, w=w)
        tol = 1e-12 if dtype_ == np.float64 else 1e-3
        np.testing.assert_allclose(per, want, rtol=tol, atol=tol * np.abs(want).max())


# ---------------------------------------------------------------------- class, bad arguments


def test_rational_class_rules(backend):
    t, c, w = QUARTER
    s = BSpline(t, c, 2, w=w, backend=backend)
    assert s.w is not None and s.w.dtype == np.float64 and "rational" in repr(s)
    assert "rational" not in repr(BSpline(t, c, 2))
    with pytest.raises(NotImplementedError, match=r"derivative of a rational .* s\(x, nu\)"):
        s.derivative()
    with pytest.raises(NotImplementedError, match=r"antiderivative of a rational"):
        s.antiderivative()
    with pytest.raises(NotImplementedError, match=r"integral of a rational"):
        s.integrate(0, 1)
    # derivatives above the degree are not zero for a rational curve
    assert np.abs(s([0.3], 3)).max() > 0.1
    # float32 control points stay float32 (the weights are float64 like the knots)
    s32 = BSpline(t, np.array(c, np.float32), 2, w=np.float32(w), backend=backend)
    assert s32.w.dtype == np.float64 and s32(np.float32([0.5])).dtype == np.float32


@pytest.mark.parametrize(
    ("w", "exc", "match"),
    [
        ([1, 1], ValueError, r"w must have shape \(n,\) = \(3,\) .* got shape \(2,\)"),
        ([[1, 1, 1]], ValueError, r"w must have shape \(n,\) = \(3,\)"),
        ([1, 0, 1], ValueError, r"weights w must be > 0, got w\[1\]=0.0"),
        ([1, -2, 1], ValueError, r"weights w must be > 0, got w\[1\]=-2.0"),
        ([1, np.nan, 1], ValueError, r"w must be finite"),
        ([1, np.inf, 1], ValueError, r"w must be finite"),
        ([1, 1j, 1], TypeError, r"w must hold real numbers"),
    ],
    ids=["short", "2d", "zero", "negative", "nan", "inf", "complex"],
)
def test_weights_rejected(w, exc, match):
    t, c, _ = QUARTER
    with pytest.raises(exc, match=match):
        BSpline(t, c, 2, w=w)
    for fn in (ref.bspline_evaluate, bspline_evaluate_cl):
        with pytest.raises(exc, match=match):
            fn(t, c, 2, [0.5], w=w)


@pytest.mark.parametrize(("k", "dim"), [(12, 2), (4, 20)], ids=["k12", "dim20"])
def test_rational_periodic_high_degree_and_many_values(backend, k, dim):
    # the loop (not unrolled) forms of the kernel: degree above 8, more than 16 values
    rng = np.random.default_rng(11 + k)
    n = k + 5
    t = np.sort(rng.uniform(-1, 2, n + k + 1))
    c = rng.normal(size=(n, dim))
    w = rng.uniform(0.5, 2.0, n)
    x = rng.uniform(-5, 5, size(300))
    s = BSpline(t, c, k, "periodic", w=w, backend=backend)
    lo, per = t[k], t[n] - t[k]
    xm = lo + (x - lo) % per
    want = SciBSpline(t, c * w[:, None], k)(xm) / SciBSpline(t, w, k)(xm)[:, None]
    np.testing.assert_allclose(s(x), want, rtol=0, atol=1e-11 * np.abs(want).max())
