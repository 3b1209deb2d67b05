"""B-spline calculus and refinement: extrapolate="periodic", antiderivative, integrate,
insert_knot (clinterp.bspline.BSpline, clinterp.reference.bspline, the periodic kernel path).

Oracles: scipy.interpolate.BSpline (``extrapolate="periodic"`` on periodic knot vectors from
``make_interp_spline(..., bc_type="periodic")`` and on arbitrary ones, ``antiderivative``,
``integrate``, ``insert_knot``), exact rational arithmetic (a piecewise polynomial integrated
with fractions), geomdl ``operations.insert_knot`` for NURBS, and the curve itself (values
before and after knot insertion).

float32 periodic bound: the kernel maps ``x`` with ``lo = fl32(t_k)`` and
``per = fl32(t_n - t_k)``; the mapped point errs by ``|dx| <= eps32 (|x - t_k| + |t_k| + per)``
(see :func:`clinterp.bspline.bspline_evaluate_cl`), so the value errs by the de Boor bound plus
``max|S^(nu+1)| |dx|`` (``max|S^(nu+1)|`` <= the largest coefficient of that derivative).
"""

from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest
from _tol import EPS, bound
from conftest import size
from geomdl import NURBS, operations
from scipy.interpolate import BSpline as SciBSpline
from scipy.interpolate import make_interp_spline

from clinterp.bspline import BSpline
from clinterp.reference import bspline as ref

pytestmark = pytest.mark.kernel


def _f32_exact(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def random_knots(rng: np.random.Generator, k: int, n: int, clamped: bool = True) -> np.ndarray:
    """Knots exact in float32: clamped on [0, 1], or all distinct on about [-1, 2]."""
    if clamped:
        inner = np.sort(rng.uniform(0.05, 0.95, n - k - 1))
        t = np.concatenate([np.zeros(k + 1), inner, np.ones(k + 1)])
    else:
        t = np.sort(rng.uniform(-1, 2, n + k + 1))
    return _f32_exact(t)


def periodic_spline(k: int, m: int = 12, vdim: int | None = None,
                    exact32: bool = True) -> SciBSpline:
    """scipy's periodic interpolant of a smooth periodic function on [0, 6.5]; ``exact32``:
    knots and coefficients rounded to float32 (then periodic only to about 1e-8)."""
    x = _f32_exact(np.sort(np.r_[0.0, np.random.default_rng(k).uniform(0.3, 6.0, m - 2), 6.5]))
    y = np.sin(2 * np.pi * x / 6.5) + 0.3 * np.cos(4 * np.pi * x / 6.5)
    if vdim is not None:
        y = np.column_stack([y * (j + 1) for j in range(vdim)])
    y[-1] = y[0]
    spl = make_interp_spline(x, y, k, bc_type="periodic")
    if not exact32:
        return SciBSpline(spl.t, spl.c, k, extrapolate="periodic")
    return SciBSpline(_f32_exact(spl.t), _f32_exact(spl.c), k, extrapolate="periodic")


def float32_periodic_tol(spl: SciBSpline, x64: np.ndarray, nu: int) -> np.ndarray:
    """Per-point bound of the float32 periodic kernel (module docstring), per value."""
    t, k = spl.t, spl.k
    n = t.size - k - 1
    eps = EPS[np.dtype(np.float32)]
    cnu = ref.bspline_derivative_coefficients(t, spl.c, k, nu)[1]
    cn1 = ref.bspline_derivative_coefficients(t, spl.c, k, nu + 1)[1]
    dx = eps * (np.abs(x64 - t[k]) + abs(t[k]) + (t[n] - t[k]))
    tol = bound("bspline", np.float32, np.abs(cnu).max(), k=k - nu) + np.abs(cn1).max() * dx
    return tol.reshape(x64.shape + (1,) * (spl.c.ndim - 1))


# ------------------------------------------------------------------------------- periodic


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_periodic_matches_scipy_on_periodic_knots(backend, dtype, k):
    spl = periodic_spline(k, vdim=2)
    rng = np.random.default_rng(20 + k)
    # many periods on both sides, negative, and the base interval itself
    x = _f32_exact(np.concatenate([rng.uniform(-300, 300, size(400)), rng.uniform(0, 6.5, 50),
                                   [-6.5, 0, 6.5, 13, -1e3 - 0.25]]))
    if dtype == np.float32:
        x = x[np.abs(x) < 400]
    s = BSpline(spl.t, spl.c.astype(dtype), k, "periodic", backend=backend)
    for nu in range(0, k):
        got = s(x.astype(dtype), nu)
        # scipy's derivative spline: its direct s(x, nu) rounds relative to max|c| / h^nu
        want = spl.derivative(nu)(x) if nu else spl(x)
        assert got.dtype == np.dtype(dtype) and got.shape == want.shape
        if dtype == np.float64:
            cnu = ref.bspline_derivative_coefficients(spl.t, spl.c, k, nu)[1]
            tol = bound("bspline", dtype, np.abs(cnu).max(), k=k - nu)
        else:
            tol = float32_periodic_tol(spl, x, nu)
        assert (np.abs(got - want) <= tol).all(), np.abs(got - want).max()


@pytest.mark.parametrize("k", [0, 1, 3, 4])
def test_periodic_matches_scipy_on_arbitrary_knots(backend, dtype, k):
    rng = np.random.default_rng(30 + k)
    n = k + 9
    t = random_knots(rng, k, n, clamped=False)
    c = _f32_exact(rng.normal(size=(n, 3)))
    spl = SciBSpline(t, c, k, extrapolate="periodic")
    x = _f32_exact(np.concatenate([rng.uniform(-50, 50, size(300)), t, -t, t + 7 * (t[n] - t[k])]))
    lo, per = t[k], t[n] - t[k]
    if dtype == np.float32:
        # a non-periodic spline jumps at the ends of the period (and k = 0 at every knot): keep
        # the points whose float32 map cannot cross them
        r = (x - lo) % per
        dx = EPS[np.dtype(np.float32)] * (np.abs(x - lo) + abs(lo) + per)
        keep = (r > 2 * dx) & (per - r > 2 * dx)
        if k == 0:
            xm = lo + r
            keep &= np.min(np.abs(xm[:, None] - t[None, :]), axis=1) > 2 * dx
        x = x[keep]
    s = BSpline(t, c.astype(dtype), k, "periodic", backend=backend)
    for nu in range(0, max(k, 1)):
        got = s(x.astype(dtype), nu)
        want = spl.derivative(nu)(x) if nu else spl(x)
        if dtype == np.float64:
            cnu = ref.bspline_derivative_coefficients(t, c, k, nu)[1]
            tol = bound("bspline", dtype, np.abs(cnu).max(), k=k - nu)
        else:
            tol = float32_periodic_tol(spl, x, nu)
        assert (np.abs(got - want) <= tol).all(), np.abs(got - want).max()


def test_periodic_huge_x_float32_bound_is_stated():
    # the float32 map loses |x| eps32 in the parameter: at |x| = 1e4 periods the bound is still
    # honoured (and is large), in float64 the same points match scipy to 1e-12
    spl = periodic_spline(3)
    x = np.float32([1e4 * 6.5 + 1.3, -1e4 * 6.5 - 2.1, 3.3e5])
    x64 = x.astype(np.float64)
    got32 = BSpline(spl.t, spl.c.astype(np.float32), 3, "periodic")(x)
    assert (np.abs(got32 - spl(x64)) <= float32_periodic_tol(spl, x64, 0)).all()
    got64 = BSpline(spl.t, spl.c, 3, "periodic")(x64)
    np.testing.assert_allclose(got64, spl(x64), rtol=0, atol=1e-12)


def test_periodic_derivative_object_and_override(backend):
    spl = periodic_spline(4)
    s = BSpline(spl.t, spl.c, 4, "periodic", backend=backend)
    x = np.linspace(-20, 20, size(301))
    d = s.derivative(2)
    assert d.extrapolate == "periodic"
    np.testing.assert_allclose(d(x), spl.derivative(2)(x), rtol=0, atol=1e-11)
    # the call's rule overrides the object's, both ways
    plain = BSpline(spl.t, spl.c, 4, backend=backend)
    np.testing.assert_allclose(plain(x, 1, "periodic"), spl(x, 1), rtol=0, atol=1e-11)
    out = s(np.array([-20.0, 20.0]), extrapolate=False)
    assert np.isnan(out).all()


# ------------------------------------------------------------------------- antiderivative


@pytest.mark.parametrize("vshape", [(), (3,), (2, 2)], ids=["scalar", "3", "2x2"])
@pytest.mark.parametrize("k", [0, 1, 3])
def test_antiderivative_matches_scipy(backend, dtype, k, vshape):
    rng = np.random.default_rng(40 + k)
    n = k + 7
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, *vshape)).astype(dtype)
    c64 = c.astype(np.float64)
    s = BSpline(t, c, k, backend=backend)
    x = _f32_exact(rng.uniform(-0.2, 1.2, size(200)))
    for nu in (1, 2):
        a = s.antiderivative(nu)
        sa = SciBSpline(t, c64, k).antiderivative(nu)
        assert a.k == sa.k == k + nu and a.c.dtype == np.dtype(dtype)
        np.testing.assert_array_equal(a.t, sa.t)
        m = n + nu  # scipy pads c to len(t) rows
        np.testing.assert_allclose(a.c, sa.c[:m], rtol=0,
                                   atol=4 * EPS[np.dtype(dtype)] * np.abs(sa.c).max())
        assert a.c.shape == (m, *vshape)
        want = sa(x)
        got = a(x.astype(dtype))
        tol = 1e-12 if dtype == np.float64 else 2e-5
        np.testing.assert_allclose(got, want, rtol=0, atol=tol * np.abs(want).max())
    # the derivative of the antiderivative is the spline
    xi = x[(x >= 0) & (x <= 1)]
    np.testing.assert_allclose(s.antiderivative().derivative()(xi.astype(dtype)),
                               s(xi.astype(dtype)), rtol=0,
                               atol=(1e-12 if dtype == np.float64 else 1e-5) * np.abs(c).max())


def test_antiderivative_rules():
    spl = periodic_spline(3)
    s = BSpline(spl.t, spl.c, 3, "periodic")
    a = s.antiderivative()
    assert a.extrapolate is False and spl.antiderivative().extrapolate is False
    assert BSpline(spl.t, spl.c, 3, False).antiderivative().extrapolate is False
    assert s.antiderivative(0).k == 3
    with pytest.raises(ValueError, match=r"nu must be in \[0, 22\], got 23"):
        s.antiderivative(23)
    # the antiderivative of a derivative object (knots of multiplicity k+2 allowed)
    t = [0, 0, 0, 0, 0.5, 0.5, 0.5, 0.5, 1, 1, 1, 1]
    c = np.array([0.0, 1, 2, 3, 3, 4, 6, 5])  # continuous at 0.5 (c[3] == c[4]), kinked
    d = BSpline(t, c, 3).derivative()
    ad = d.antiderivative()
    x = np.linspace(0, 1, 41)
    sc = SciBSpline(t, c, 3)  # (scipy's derivative() refuses these knots)
    np.testing.assert_allclose(ad(x, backend="numpy"), sc(x) - sc(0.0), rtol=0, atol=1e-12)
    # an interior knot of multiplicity k+1 (a jump): the second derivative's antiderivative
    # would be a degree-2 spline with a knot of multiplicity 4, which no evaluator accepts;
    # refused when it is made, not when it is first evaluated
    d2 = BSpline(t, np.arange(8.0), 3).derivative(2)
    with pytest.raises(ValueError, match=r"antiderivative of this derivative: .*multiplicity"):
        d2.antiderivative()
    sm = SciBSpline(t, np.arange(8.0), 3)
    xs = np.r_[x, 0.5 - 1e-9, 0.5 + 1e-9]
    a2 = d2.antiderivative(2)  # degree 3 again: multiplicity 4 = k + 1 is fine
    # a2 = s - s(0) - s'(0) x less the jumps of s and s' at 0.5 (the piecewise second
    # derivative has none: a C^-1 join at a knot of multiplicity k + 1)
    pl, pr = SciBSpline(t[:8], np.arange(4.0), 3), SciBSpline(t[4:], np.arange(4.0, 8.0), 3)
    js, jd = pr(0.5) - pl(0.5), pr(0.5, 1) - pl(0.5, 1)
    want = sm(xs) - sm(0.0) - sm(0.0, 1) * xs - np.where(xs >= 0.5, js + jd * (xs - 0.5), 0.0)
    np.testing.assert_allclose(a2(xs, backend="numpy"), want, rtol=0, atol=1e-12)
    a0 = d2.antiderivative(0)  # the same spline, still evaluated through the original
    assert a0.k == 1
    np.testing.assert_allclose(a0(xs), sm(xs, 2), rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------- integrate


LIMITS = [(0.1, 0.7), (0.7, 0.1), (-1.0, 2.0), (2.0, -1.0), (-0.5, 0.5), (0.2, 3.0),
          (2.0, 3.0), (3.0, 2.0), (-3.0, -2.0), (0.3, 0.3), (0.0, 1.0)]


@pytest.mark.parametrize("ext", [True, False, "periodic"], ids=["extrap", "no-extrap", "per"])
@pytest.mark.parametrize("vshape", [(), (3,)], ids=["scalar", "3"])
@pytest.mark.parametrize("clamped", [True, False], ids=["clamped", "unclamped"])
def test_integrate_matches_scipy(ext, vshape, clamped):
    rng = np.random.default_rng(50)
    k, n = 3, 10
    t = random_knots(rng, k, n, clamped)
    c = rng.normal(size=(n, *vshape))
    s, sp = BSpline(t, c, k), SciBSpline(t, c, k)
    for a, b in [*LIMITS, (-7.3, 11.9), (11.9, -7.3)]:
        got = s.integrate(a, b, ext)
        want = np.asarray(sp.integrate(a, b, ext))
        assert got.shape == vshape == want.shape
        if ext is False and np.isnan(want).any():
            # scipy's vector path evaluates outside the base interval there: NaN; the
            # integral over the empty intersection is 0
            lo, hi = t[k], t[n]
            assert max(min(a, b), lo) >= min(max(a, b), hi)
            assert not got.any()
            continue
        scale = max(1.0, float(np.abs(want).max()))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * scale)
    # extrapolate=None takes the object's rule
    for rule in (True, False, "periodic"):
        obj = BSpline(t, c, k, rule)
        np.testing.assert_array_equal(obj.integrate(-2.5, 4.0), s.integrate(-2.5, 4.0, rule))


def test_integrate_dtype_and_periodic_whole_periods():
    spl = periodic_spline(3)
    s32 = BSpline(spl.t, spl.c.astype(np.float32), 3, "periodic")
    assert s32.integrate(0, 1).dtype == np.float32
    s = BSpline(spl.t, spl.c, 3, "periodic")
    one = s.integrate(0, 6.5)
    np.testing.assert_allclose(s.integrate(-13, 13), 4 * one, rtol=0, atol=1e-13)
    np.testing.assert_allclose(s.integrate(1.0, 1.0 + 6.5 * 3), 3 * one, rtol=0, atol=1e-13)
    assert s.integrate(2.0, 1.0) == -s.integrate(1.0, 2.0)


def _exact_de_boor(t: list[Fraction], c: list[Fraction], k: int, x: Fraction) -> Fraction:
    """The spline's value, exactly, by its recursive definition (x inside a non-empty span)."""

    def basis(j: int, p: int) -> Fraction:
        if p == 0:
            return Fraction(int(t[j] <= x < t[j + 1]))
        out = Fraction(0)
        if t[j + p] != t[j]:
            out += (x - t[j]) / (t[j + p] - t[j]) * basis(j, p - 1)
        if t[j + p + 1] != t[j + 1]:
            out += (t[j + p + 1] - x) / (t[j + p + 1] - t[j + 1]) * basis(j + 1, p - 1)
        return out

    return sum((cj * basis(j, k) for j, cj in enumerate(c)), Fraction(0))


def _exact_integral(t, c, k, a: Fraction, b: Fraction) -> Fraction:
    """Piece by piece: the polynomial through k+1 exact values on each span, integrated."""
    total = Fraction(0)
    n = len(t) - k - 1
    for i in range(k, n):
        lo, hi = max(t[i], a), min(t[i + 1], b)
        if not lo < hi:
            continue
        nodes = [t[i] + (t[i + 1] - t[i]) * Fraction(j + 1, k + 2) for j in range(k + 1)]
        vals = [_exact_de_boor(t, c, k, z) for z in nodes]
        # integrate the Lagrange basis exactly: coefficients of prod (x - z_m) / (z_j - z_m)
        for j in range(k + 1):
            poly = [Fraction(1)]
            den = Fraction(1)
            for m_, z in enumerate(nodes):
                if m_ == j:
                    continue
                poly = [Fraction(0), *poly]  # times x
                for q in range(len(poly) - 1):
                    poly[q] -= z * poly[q + 1]
                den *= nodes[j] - z
            integ = sum(p * (hi ** (q + 1) - lo ** (q + 1)) / (q + 1) for q, p in enumerate(poly))
            total += vals[j] * integ / den
    return total


@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_integrate_exact_rationals(k):
    tq = ([Fraction(0)] * (k + 1) + [Fraction(1, 4), Fraction(1, 2), Fraction(1, 2),
                                      Fraction(3, 4)] + [Fraction(1)] * (k + 1))
    if k == 0:
        tq = [Fraction(0), Fraction(1, 4), Fraction(1, 2), Fraction(3, 4), Fraction(1)]
    n = len(tq) - k - 1
    cq = [Fraction((-1) ** j * (j + 1), 8) + Fraction(j, 3) for j in range(n)]
    s = BSpline([float(v) for v in tq], [float(v) for v in cq], k)
    # ``c`` rounded to float64 (thirds): the exact integral of the rounded coefficients
    cf = [Fraction(float(v)) for v in cq]
    for a, b in [(Fraction(0), Fraction(1)), (Fraction(1, 8), Fraction(5, 8)),
                 (Fraction(3, 16), Fraction(1, 4)), (Fraction(7, 8), Fraction(1, 16))]:
        lo, hi = min(a, b), max(a, b)
        want = _exact_integral(tq, cf, k, lo, hi) * (1 if a <= b else -1)
        got = s.integrate(float(a), float(b))
        assert abs(Fraction(float(got)) - want) <= 8 * EPS[np.dtype(np.float64)] * max(
            abs(want), Fraction(1, 100))


# ------------------------------------------------------------------------------ insert_knot


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_insert_knot_matches_scipy(backend, dtype, k):
    rng = np.random.default_rng(60 + k)
    n = k + 8
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, 2)).astype(dtype)
    c64 = c.astype(np.float64)
    s = BSpline(t, c, k, backend=backend)
    sp = SciBSpline(t, c64, k)
    x = _f32_exact(np.concatenate([rng.uniform(0, 1, size(200)), t]))
    cases = [(0.37, 1), (float(t[k + 2]), 1), (0.61, k), (0.5, k + 1), (1e-3, 2)]
    for xv, m in cases:
        mult = int(np.count_nonzero(t == xv))
        if mult + m > k + 1:
            m = k + 1 - mult
        r = s.insert_knot(xv, m)
        rs = sp.insert_knot(xv, m)
        np.testing.assert_array_equal(r.t, rs.t)
        assert r.c.dtype == np.dtype(dtype) and r.k == k
        np.testing.assert_allclose(r.c, rs.c, rtol=0,
                                   atol=4 * EPS[np.dtype(dtype)] * np.abs(c64).max())
        # the same curve
        got = r(x.astype(dtype))
        want = sp(x)
        if dtype == np.float64:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15 * k * np.abs(want).max())
        else:
            tol = bound("bspline", dtype, np.abs(c64).max(), k=k) + EPS[np.dtype(dtype)]
            assert np.abs(got - want).max() <= tol


@pytest.mark.parametrize("ext", [True, "periodic"])
def test_insert_knot_of_a_derivative_matches_scipy(backend, ext):
    """``s.derivative(nu).insert_knot(x)`` refines the derivative spline, as scipy's (whose
    derivative is a plain BSpline): same knots, coefficients and curve."""
    spl = periodic_spline(3, m=14, exact32=False)
    s = BSpline(spl.t, spl.c, 3, ext, backend=backend)
    sp = SciBSpline(spl.t, spl.c, 3, extrapolate=ext)
    x = np.linspace(-2, 9, size(301))
    for nu, xv, m in [(1, 0.05, 1), (1, 3.1, 2), (2, float(spl.t[6]), 1), (2, 6.45, 1)]:
        r = s.derivative(nu).insert_knot(xv, m)
        rs = sp.derivative(nu).insert_knot(xv, m)
        np.testing.assert_allclose(r.t, rs.t, rtol=0, atol=1e-14)
        assert r.k == rs.k == 3 - nu and r.extrapolate == ext
        np.testing.assert_allclose(r.c, rs.c[: r.c.shape[0]], rtol=0, atol=1e-13)
        np.testing.assert_allclose(r(x), rs(x), rtol=0, atol=1e-13)
        np.testing.assert_allclose(r(x), sp(x, nu), rtol=0, atol=1e-13)


def test_insert_knot_periodic_matches_scipy(backend):
    spl = periodic_spline(3, m=14, exact32=False)  # periodic coefficients: c[-3:] == c[:3]
    assert np.array_equal(spl.c[-3:], spl.c[:3])
    s = BSpline(spl.t, spl.c, 3, "periodic", backend=backend)
    x = np.linspace(-15, 15, size(601))
    n = spl.t.size - 4
    for xv in (0.05, 3.1, 6.45, float(spl.t[5])):
        r = s.insert_knot(xv)
        rs = spl.insert_knot(xv)
        np.testing.assert_allclose(r.t, rs.t, rtol=0, atol=1e-15 * 7)
        np.testing.assert_allclose(r.c, rs.c, rtol=0, atol=1e-14)
        assert r.extrapolate == "periodic"
        np.testing.assert_allclose(r(x), spl(x), rtol=0, atol=1e-14)
    assert n == s.c.shape[0]


@pytest.mark.parametrize("m", [1, 2])
def test_insert_knot_rational_matches_geomdl(backend, m):
    rng = np.random.default_rng(70 + m)
    k, n = 3, 9
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, 3))
    w = rng.uniform(0.4, 2.5, n)
    g = NURBS.Curve(normalize_kv=False)
    g.degree = k
    g.ctrlptsw = np.column_stack([c * w[:, None], w]).tolist()
    g.knotvector = t.tolist()
    s = BSpline(t, c, k, w=w, backend=backend)
    xv = 0.4321
    r = s.insert_knot(xv, m)
    gi = operations.insert_knot(g, [xv], [m], inplace=False)
    np.testing.assert_allclose(r.t, gi.knotvector, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.w, gi.weights, rtol=0, atol=1e-14)
    np.testing.assert_allclose(r.c, np.array(gi.ctrlpts), rtol=0, atol=1e-14)
    x = np.linspace(0, 1, size(401))
    np.testing.assert_allclose(r(x), s(x), rtol=0, atol=2e-15 * np.abs(s(x)).max())
    np.testing.assert_allclose(r(x, 2), s(x, 2), rtol=0, atol=1e-12 * np.abs(s(x, 2)).max())


def test_insert_knot_rejects():
    t = [0, 0, 0, 0, 0.5, 1, 1, 1, 1]
    s = BSpline(t, np.arange(5.0), 3)
    with pytest.raises(ValueError, match=r"cannot insert a knot at x=1.5: outside the base"):
        s.insert_knot(1.5)
    with pytest.raises(ValueError, match=r"cannot insert a knot at x=-0.1"):
        s.insert_knot(-0.1)
    with pytest.raises(ValueError, match=r"m must be >= 1, got 0"):
        s.insert_knot(0.3, 0)
    with pytest.raises(ValueError, match=r"multiplicity 5, above k\+1 = 4 \(it has 4 already"):
        s.insert_knot(1.0)
    with pytest.raises(ValueError, match=r"multiplicity 5, above k\+1 = 4 \(it has 1 already"):
        s.insert_knot(0.5, 4)
    with pytest.raises(ValueError, match=r"x must be finite"):
        s.insert_knot(np.nan)
    with pytest.raises(ValueError, match=r"x must be a scalar"):
        s.insert_knot([0.2, 0.3])
    # a derivative whose knots are no valid knot vector (an interior knot of multiplicity k+1
    # in the spline, k+2 in its derivative): there is no spline to refine
    tm = [0, 0, 0, 0, 0.5, 0.5, 0.5, 0.5, 1, 1, 1, 1]
    with pytest.raises(ValueError, match=r"insert_knot of this derivative: .*multiplicity"):
        BSpline(tm, np.arange(8.0), 3).derivative().insert_knot(0.2)
    # periodic: FITPACK's condition on the interior knots
    tp = np.arange(-3.0, 8.0)  # k = 3, n = 7: 3 interior knots in the base interval [0, 4]
    sp = BSpline(tp, np.zeros(7), 3, "periodic")
    with pytest.raises(ValueError, match=r"needs at least k=3 interior knots"):
        sp.insert_knot(2.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match=r"Not enough internal knots"):
            SciBSpline(tp, np.zeros(7), 3, extrapolate="periodic").insert_knot(2.5)


def test_periodic_repr_quotes_the_rule():
    """repr shows extrapolate='periodic' as PiecewiseBezier's does (a Python literal)."""
    spl = periodic_spline(3)
    assert "extrapolate='periodic'" in repr(BSpline(spl.t, spl.c, 3, "periodic"))
    assert "extrapolate=False" in repr(BSpline(spl.t, spl.c, 3, False))


def test_integrate_and_periodic_reject():
    s = BSpline([0, 0, 1, 1], [1.0, 2.0], 1)
    with pytest.raises(ValueError, match=r"a must be finite"):
        s.integrate(np.inf, 1)
    with pytest.raises(ValueError, match=r"b must be a scalar, got shape \(2,\)"):
        s.integrate(0, [1, 2])
    with pytest.raises(ValueError, match=r"extrapolate must be True, False or 'periodic', got "):
        s.integrate(0, 1, "wrap")
    with pytest.raises(ValueError, match=r"extrapolate must be True, False or 'periodic', got "):
        BSpline([0, 0, 1, 1], [1.0, 2.0], 1, extrapolate="Periodic")


@pytest.mark.parametrize("bad, exc", [("wrap", ValueError), ("Periodic", ValueError),
                                      (None, TypeError), (1, TypeError), ("", ValueError)])
def test_extrapolate_rule_errors_agree(bad, exc):
    """One rule for a bad ``extrapolate=`` across the B-spline API and PiecewiseBezier: a
    wrong string is a ValueError, anything else not a bool a TypeError, with one message."""
    from clinterp import PiecewiseBezier
    from clinterp.interpolate import design_matrix

    t, c = [0, 0, 1, 1], [1.0, 2.0]
    s = BSpline(t, c, 1)
    calls = [
        lambda: BSpline(t, c, 1, extrapolate=bad),
        lambda: ref.bspline_evaluate(t, c, 1, [0.5], extrapolate=bad),
        lambda: design_matrix([0.5], t, 1, bad),
        lambda: PiecewiseBezier([[1.0], [2.0]], [0, 1], extrapolate=bad),
    ]
    if bad is not None:  # None means the object's own rule on calls
        calls += [lambda: s([0.5], extrapolate=bad), lambda: s.integrate(0, 1, bad)]
    msgs = set()
    pattern = r"^extrapolate must be True, False or 'periodic', got "
    for call in calls:
        with pytest.raises(exc, match=pattern) as ei:
            call()
        msgs.add(str(ei.value))
    assert len(msgs) == 1, msgs
