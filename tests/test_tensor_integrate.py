"""Integrals over a box: ``TensorBernstein.integrate`` and ``TensorBSpline.integrate``.

The integral is computed on the host (float64, rounded once to the coefficients' dtype) by the
reference (:func:`clinterp.reference.tensor.tensor_bernstein_integrate`,
``tensor_bspline_integrate``): per-axis basis integrals from the antiderivative, then a
contraction. Oracles (scipy's NdBSpline has no ``integrate``):

- exact rationals (fractions): Bernstein bases expanded by the binomial theorem and
  integrated term by term, on any sub-box; the B-spline identity
  ``int N_{i,k} = (t_{i+k+1} - t_i) / (k + 1)`` over the whole (clamped) domain;
- separable coefficients: the product of scipy ``BSpline.integrate`` per axis (with
  ``extrapolate=True/False``, limits beyond the base interval, reversed limits);
- general coefficients: dense Gauss-Legendre quadrature of scipy ``NdBSpline`` (``k + 1`` nodes
  per polynomial piece and axis: exact up to rounding), to 1e-13;
- a ``DistortionModel`` displacement field: quadrature of ``correct(x) - x`` (the kernels);
- properties (hypothesis): additivity over a split, orientation, constants.

Error bound (float64, limits inside the domain). Per axis each basis integral is formed from
one basis evaluation per limit (``3 d`` roundings relative to ``sum |B| = 1``) and a tail sum of
``d + 2`` terms, so it is within ``(5 d + 8) eps h / (d + 1)`` of the exact one (``h`` the
axis width, ``h / (d + 1)`` the integral of a basis function over the whole axis); the
contraction adds ``K_a`` roundings per axis. So ``|I - I_exact| <= G_int eps sum_I |c_I|
prod_a h_a / (d_a + 1)`` with ``G_int = sum_a (5 d_a + 8 + K_a)``; float32 coefficients add the
final rounding, ``eps32 / 2 |I|``. Below ``G_int`` is used as stated.
"""

from __future__ import annotations

import itertools
from fractions import Fraction
from math import comb, prod

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import BSpline, NdBSpline

from clinterp import TensorBernstein, TensorBSpline
from clinterp.distortion import DistortionModel
from clinterp.reference.tensor import tensor_bernstein_integrate, tensor_bspline_integrate

EPS64 = float(np.finfo(np.float64).eps)
EPS32 = float(np.finfo(np.float32).eps)


def _exact_bernstein_axis(d: int, lo: Fraction, hi: Fraction, a: Fraction, b: Fraction):
    """int_a^b B_{i,d}((x - lo) / (hi - lo)) dx, i = 0..d, exactly."""
    h = hi - lo
    ua, ub = (a - lo) / h, (b - lo) / h
    out = []
    for i in range(d + 1):
        s = Fraction(0)
        for j in range(d - i + 1):
            p = i + j + 1
            s += comb(d - i, j) * (-1) ** j * (ub**p - ua**p) / p
        out.append(comb(d, i) * s * h)
    return out


def _exact_contract(c: np.ndarray, gs: list[list[Fraction]]) -> list[Fraction]:
    """sum_I c[I, v] prod_a g_a[I_a] per value component v, exactly (c holds floats)."""
    grid = c.shape[: len(gs)]
    flat = c.reshape(*grid, -1)
    out = [Fraction(0)] * flat.shape[-1]
    for idx in itertools.product(*(range(n) for n in grid)):
        g = prod((gs[a][i] for a, i in enumerate(idx)), start=Fraction(1))
        for v in range(flat.shape[-1]):
            out[v] += Fraction(float(flat[idx][v])) * g
    return out


def _g_int(degrees) -> float:
    return float(sum(5 * d + 8 + d + 1 for d in degrees))


def _bernstein_tol(c, degrees, widths, dtype, exact):
    nd = len(degrees)
    s = float(np.abs(np.asarray(c, np.float64)).reshape(*c.shape[:nd], -1).sum(
        axis=tuple(range(nd))).max())
    tol = _g_int(degrees) * EPS64 * s * prod(w / (d + 1) for w, d in zip(widths, degrees))
    if np.dtype(dtype) == np.float32:
        tol = tol + 0.5 * EPS32 * np.abs(np.asarray(exact, np.float64))
    return tol


@pytest.mark.parametrize("dtype", [np.float64, np.float32], ids=["f64", "f32"])
@pytest.mark.parametrize(
    "degrees,vshape,limits",
    [((3, 2), (2,), None),
     ((3, 2), (2,), ((Fraction(1, 4), Fraction(-1, 2)), (Fraction(3, 2), Fraction(5, 2)))),
     ((2, 1, 2), (), ((Fraction(1, 8), Fraction(-1), Fraction(1, 2)),
                      (Fraction(15, 8), Fraction(3), Fraction(3, 4)))),
     ((4,), (3,), ((Fraction(-1, 2),), (Fraction(5, 2),))),  # beyond the box: extended
     ((0, 5), (), ((Fraction(1, 2), Fraction(5, 2)), (Fraction(0), Fraction(1, 2))))],  # reversed
    ids=["whole", "subbox2d", "subbox3d", "beyond1d", "reversed"])
def test_bernstein_exact_fractions(dtype, degrees, vshape, limits):
    rng = np.random.default_rng(21)
    nd = len(degrees)
    lo = [Fraction(0), Fraction(-1), Fraction(1, 4)][:nd]
    hi = [Fraction(2), Fraction(3), Fraction(1)][:nd]
    c = rng.integers(-8, 9, (*(d + 1 for d in degrees), *vshape)).astype(dtype) / 4
    a, b = (lo, hi) if limits is None else (list(limits[0]), list(limits[1]))
    gs = [_exact_bernstein_axis(d, lo[i], hi[i], a[i], b[i]) for i, d in enumerate(degrees)]
    exact = np.array([float(v) for v in _exact_contract(c, gs)]).reshape(vshape)
    p = TensorBernstein(c, [float(v) for v in lo], [float(v) for v in hi])
    got = (p.integrate() if limits is None else
           p.integrate([float(v) for v in a], [float(v) for v in b]))
    assert got.dtype == dtype and got.shape == vshape
    widths = [float(h - l_) for l_, h in zip(lo, hi)]
    amp = 1.0
    if limits is not None:  # bases beyond the box grow like (|u| + |1 - u|)^(d+1)
        for i, d in enumerate(degrees):
            for x in (a[i], b[i]):
                u = float((x - lo[i]) / (hi[i] - lo[i]))
                amp *= max(1.0, (abs(u) + abs(1 - u)) ** (d + 1))
    tol = amp * _bernstein_tol(c, degrees, widths, dtype, exact)
    np.testing.assert_array_less(np.abs(got.astype(np.float64) - exact), tol + 1e-300)


@pytest.mark.parametrize("dtype", [np.float64, np.float32], ids=["f64", "f32"])
def test_bspline_whole_domain_exact(dtype):
    """Over the whole clamped domain int N_{i,k} = (t_{i+k+1} - t_i) / (k + 1) (exact)."""
    rng = np.random.default_rng(22)
    k = (3, 1, 2)
    t = [np.r_[[0.0] * 4, 0.25, 0.5, 0.625, [1.0] * 4],
         np.r_[-1.0, -1.0, 0.0, 0.5, 2.0, 2.0],
         np.r_[[3.0] * 3, 3.5, [5.0] * 3]]
    n = [ta.size - ka - 1 for ta, ka in zip(t, k)]
    c = (rng.integers(-8, 9, (*n, 2)) / 8).astype(dtype)
    gs = [[(Fraction(float(ta[i + ka + 1])) - Fraction(float(ta[i]))) / (ka + 1)
           for i in range(na)] for ta, ka, na in zip(t, k, n)]
    exact = np.array([float(v) for v in _exact_contract(c, gs)])
    got = TensorBSpline(tuple(t), c, k).integrate()
    assert got.dtype == dtype and got.shape == (2,)
    tol = 64 * EPS64 * float(np.abs(c).sum()) * prod(float(ta[-1] - ta[0]) for ta in t)
    if dtype == np.float32:
        tol += 0.5 * EPS32 * float(np.abs(exact).max())
    np.testing.assert_allclose(got.astype(np.float64), exact, rtol=0, atol=tol)


# --------------------------------------------------------------------------------------------
# Separable coefficients: products of scipy BSpline.integrate
# --------------------------------------------------------------------------------------------

KNOTS = [
    (np.r_[[0.0] * 4, 0.2, 0.45, 0.7, [1.0] * 4], 3),
    (np.r_[-2.0, -2.0, -2.0, -1.0, 0.5, 1.0, 1.0, 1.0], 2),
    (np.r_[0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5], 2),  # not clamped
]


@pytest.mark.parametrize("extrapolate", [True, False], ids=["extrap", "noextrap"])
@pytest.mark.parametrize(
    "lo,hi",
    [(None, None), ([0.1, -1.5, 1.2], [0.9, 0.75, 2.3]),
     ([-0.3, -2.5, 0.2], [1.4, 1.5, 3.4]),  # beyond the base intervals
     ([0.8, 0.75, 2.3], [0.1, -1.5, 1.2])],  # reversed on every axis
    ids=["whole", "inside", "beyond", "reversed"])
def test_bspline_separable_matches_scipy(extrapolate, lo, hi):
    rng = np.random.default_rng(23)
    t = tuple(kt[0] for kt in KNOTS)
    k = tuple(kt[1] for kt in KNOTS)
    factors = [rng.uniform(-1, 1, ta.size - ka - 1) for ta, ka in zip(t, k)]
    s = np.array([1.0, -2.0, 0.5])
    c = np.einsum("i,j,k,v->ijkv", *factors, s)
    spl = TensorBSpline(t, c, k, extrapolate=extrapolate)
    got = spl.integrate(lo, hi)
    one = 1.0
    for a, (ta, ka) in enumerate(zip(t, k)):
        la = ta[ka] if lo is None else lo[a]
        ha = ta[ta.size - ka - 1] if hi is None else hi[a]
        one *= float(BSpline(ta, factors[a], ka).integrate(la, ha, extrapolate=extrapolate))
    np.testing.assert_allclose(got, one * s, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("limits", [None, ([0.25, 1.0], [1.5, 3.0]), ([-1.0, 0.5], [2.5, 2.0])],
                         ids=["whole", "inside", "beyond"])
def test_bernstein_separable_matches_scipy(limits):
    rng = np.random.default_rng(24)
    deg = (4, 2)
    lo, hi = np.array([0.0, 1.0]), np.array([2.0, 3.0])
    factors = [rng.uniform(-1, 1, d + 1) for d in deg]
    c = np.einsum("i,j->ij", *factors)
    p = TensorBernstein(c, lo, hi)
    got = p.integrate() if limits is None else p.integrate(*limits)
    a, b = (lo, hi) if limits is None else limits
    expected = 1.0
    for i, d in enumerate(deg):
        tb = np.r_[[lo[i]] * (d + 1), [hi[i]] * (d + 1)]
        expected *= float(BSpline(tb, factors[i], d).integrate(a[i], b[i], extrapolate=True))
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15)


# --------------------------------------------------------------------------------------------
# General coefficients: dense Gauss-Legendre quadrature
# --------------------------------------------------------------------------------------------


def _gauss_axis(breaks: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of m-point Gauss-Legendre on every piece between the breakpoints."""
    z, wz = np.polynomial.legendre.leggauss(m)
    nodes, weights = [], []
    for a, b in itertools.pairwise(breaks):
        nodes.append((a + b) / 2 + (b - a) / 2 * z)
        weights.append((b - a) / 2 * wz)
    return np.concatenate(nodes), np.concatenate(weights)


def _quadrature(evaluate, knots, degrees, lo, hi):
    """Tensor Gauss-Legendre of ``evaluate`` over [lo, hi], split at the knots (exact for
    piecewise polynomials of these degrees)."""
    axes = []
    for ta, d, a, b in zip(knots, degrees, lo, hi):
        br = np.unique(np.concatenate([[a, b], ta[(ta > a) & (ta < b)]]))
        axes.append(_gauss_axis(br, d // 2 + 2))
    grids = np.meshgrid(*[ax[0] for ax in axes], indexing="ij")
    pts = np.stack([g.ravel() for g in grids], axis=-1)
    wts = np.ones(1)
    for ax in axes:
        wts = np.multiply.outer(wts, ax[1])
    vals = evaluate(pts)
    return np.tensordot(wts.ravel(), vals.reshape(pts.shape[0], -1), axes=1)


@pytest.mark.parametrize("extrapolate", [True, False], ids=["extrap", "noextrap"])
@pytest.mark.parametrize("lo,hi", [(None, None), ([0.1, -1.9, 0.7], [0.95, 0.3, 3.1]),
                                   ([-0.2, -2.4, 0.1], [1.3, 1.6, 3.6])],
                         ids=["whole", "inside", "beyond"])
def test_bspline_general_matches_quadrature(extrapolate, lo, hi):
    rng = np.random.default_rng(25)
    t = tuple(kt[0] for kt in KNOTS)
    k = tuple(kt[1] for kt in KNOTS)
    c = rng.uniform(-1, 1, (*(ta.size - ka - 1 for ta, ka in zip(t, k)), 2, 2))
    spl = TensorBSpline(t, c, k, extrapolate=extrapolate)
    got = spl.integrate(lo, hi)
    base_lo = np.array([ta[ka] for ta, ka in zip(t, k)])
    base_hi = np.array([ta[ta.size - ka - 1] for ta, ka in zip(t, k)])
    a = base_lo if lo is None else np.array(lo)
    b = base_hi if hi is None else np.array(hi)
    if not extrapolate:  # the spline is 0 beyond the base intervals
        a, b = np.maximum(a, base_lo), np.minimum(b, base_hi)
    ref = NdBSpline(t, c, k, extrapolate=True)
    expected = _quadrature(ref, t, k, a, b).reshape(2, 2)
    assert got.shape == (2, 2)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13 * np.abs(c).sum() / 10)


def test_bernstein_general_matches_quadrature():
    rng = np.random.default_rng(26)
    deg = (5, 3, 4)
    lo, hi = np.array([-1.0, 0.0, 10.0]), np.array([1.0, 0.5, 12.0])
    c = rng.uniform(-1, 1, (*(d + 1 for d in deg), 3))
    t = [np.r_[[lo[i]] * (d + 1), [hi[i]] * (d + 1)] for i, d in enumerate(deg)]
    ref = NdBSpline(tuple(t), c, deg, extrapolate=True)
    p = TensorBernstein(c, lo, hi)
    for a, b in [(lo, hi), ([-0.5, 0.1, 10.5], [0.75, 0.6, 11.0])]:
        got = p.integrate(a, b)
        expected = _quadrature(ref, t, deg, np.array(a), np.array(b))
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13 * float(
            np.abs(expected).max()))


# --------------------------------------------------------------------------------------------
# A correction field's mass: DistortionModel's displacement
# --------------------------------------------------------------------------------------------


@pytest.mark.kernel
@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
def test_distortion_displacement_mass(basis):
    """``model.displacement.integrate()`` (the "mass" of the correction field, per component)
    against the quadrature of ``model.correct(x) - x`` (the distortion kernels)."""
    rng = np.random.default_rng(27)
    lo, hi = np.array([10.0, 20.0, 0.0]), np.array([60.0, 45.0, 5.0])
    deg = (3, 2, 4)
    if basis == "bernstein":
        knots = None
        coef = rng.uniform(-0.05, 0.05, (*(d + 1 for d in deg), 3))
        qknots = [np.r_[lo[a], hi[a]] for a in range(3)]
    else:
        knots = [np.r_[[lo[a]] * (deg[a] + 1), lo[a] + (hi[a] - lo[a]) * np.array([0.3, 0.6]),
                       [hi[a]] * (deg[a] + 1)] for a in range(3)]
        coef = rng.uniform(-0.05, 0.05, (*(len(t) - d - 1 for t, d in zip(knots, deg)), 3))
        qknots = knots
    model = DistortionModel(basis, deg, (lo, hi), coef, knots)
    mass = model.displacement.integrate()
    np.testing.assert_array_equal(model.integrate(), mass)
    expected = _quadrature(lambda x: model.correct(x) - x, qknots, deg, lo, hi)
    # correct(x) - x cancels ~ eps |x| per node: relative ~ 60 eps / 0.05 of the mass scale
    vol = float(np.prod(hi - lo))
    np.testing.assert_allclose(mass, expected, rtol=0, atol=2e-12 * vol * 0.05)
    # a sub-box: the mass of the field where it is applied
    a, b = lo + 0.25 * (hi - lo), lo + 0.8 * (hi - lo)
    sub = model.displacement.integrate(a, b)
    np.testing.assert_array_equal(model.integrate(a, b), sub)
    expected = _quadrature(lambda x: model.correct(x) - x, qknots, deg, a, b)
    np.testing.assert_allclose(sub, expected, rtol=0, atol=2e-12 * vol * 0.05)
    np.testing.assert_array_equal(model.integrate(b, a), -sub)
    with pytest.raises(ValueError, match=r"hi \[.*\] lies outside the model's box"):
        model.integrate(lo, hi + 1)
    with pytest.raises(ValueError, match=r"lo must have shape \(3,\), got \(2,\)"):
        model.integrate(lo[:2], hi)


# --------------------------------------------------------------------------------------------
# Properties
# --------------------------------------------------------------------------------------------


@given(deg=st.lists(st.integers(0, 5), min_size=1, max_size=3),
       split=st.floats(0.05, 0.95), seed=st.integers(0, 2**32 - 1))
def test_bernstein_additive_oriented_constant(deg, split, seed):
    rng = np.random.default_rng(seed)
    nd = len(deg)
    c = rng.uniform(-1, 1, (*(d + 1 for d in deg), 2))
    lo = rng.uniform(-2, 0, nd)
    hi = lo + rng.uniform(0.5, 2, nd)
    p = TensorBernstein(c, lo, hi)
    whole = p.integrate()
    mid = lo + split * (hi - lo)
    # split the first axis: I[lo, hi] = I[lo, mid] + I[mid, hi]
    m1 = hi.copy()
    m1[0] = mid[0]
    m2 = lo.copy()
    m2[0] = mid[0]
    scale = np.abs(c).sum() * np.prod(hi - lo)
    np.testing.assert_allclose(p.integrate(lo, m1) + p.integrate(m2, hi), whole, rtol=0,
                               atol=64 * EPS64 * scale)
    # orientation: swapping the limits of one axis flips the sign, exactly
    r_lo, r_hi = lo.copy(), hi.copy()
    r_lo[-1], r_hi[-1] = hi[-1], lo[-1]
    np.testing.assert_array_equal(p.integrate(r_lo, r_hi), -whole)
    # constant coefficients: the volume times the constant (partition of unity)
    const = TensorBernstein(np.full(c.shape, 3.0), lo, hi)
    np.testing.assert_allclose(const.integrate(), 3.0 * np.prod(hi - lo), rtol=8 * EPS64 * nd)


@given(seed=st.integers(0, 2**32 - 1))
def test_bspline_constant_and_linear(seed):
    """A constant spline integrates to the box volume; with extrapolate=False limits beyond
    the base interval change nothing."""
    rng = np.random.default_rng(seed)
    t = tuple(kt[0] for kt in KNOTS[:2])
    k = tuple(kt[1] for kt in KNOTS[:2])
    shape = tuple(ta.size - ka - 1 for ta, ka in zip(t, k))
    v = float(rng.uniform(-3, 3))
    spl = TensorBSpline(t, np.full(shape, v), k, extrapolate=False)
    vol = (1.0 - 0.0) * (1.0 - -2.0)
    np.testing.assert_allclose(spl.integrate(), v * vol, rtol=1e-14)
    np.testing.assert_allclose(spl.integrate([-5, -7], [4, 9]), v * vol, rtol=1e-14)
    # beyond the base interval with extrapolation: a constant is extended as a constant
    np.testing.assert_allclose(spl.integrate([-1, -3], [2, 2], extrapolate=True),
                               v * 3.0 * 5.0, rtol=1e-13)
    # both limits beyond the same end without extrapolation: 0
    assert spl.integrate([1.5, -1], [2.5, 0])[()] == 0.0


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def test_bad_limits_rejected():
    p = TensorBernstein(np.ones((3, 3)), [0, 0], [1, 1])
    spl = TensorBSpline((np.r_[0, 0, 1, 1.0],), np.ones(2), 1)
    with pytest.raises(ValueError, match="given together"):
        p.integrate([0, 0])
    with pytest.raises(ValueError, match="given together"):
        spl.integrate(hi=[1.0])
    with pytest.raises(ValueError, match=r"shape \(2,\).*\(3,\)"):
        p.integrate([0, 0, 0], [1, 1, 1])
    with pytest.raises(ValueError, match="lo"):
        p.integrate([0, np.nan], [1, 1])
    with pytest.raises(ValueError, match="hi"):
        p.integrate([0, 0], [1, np.inf])
    with pytest.raises(TypeError, match="extrapolate"):
        spl.integrate(extrapolate="yes")
    with pytest.raises(NotImplementedError, match="rational"):
        TensorBernstein(np.ones((3, 3)), w=np.ones((3, 3))).integrate()
    with pytest.raises(NotImplementedError, match="rational"):
        TensorBSpline((np.r_[0, 0, 1, 1.0],), np.ones(2), 1, w=np.ones(2)).integrate()
    # the reference functions validate the same way
    with pytest.raises(ValueError, match="lo < hi"):
        tensor_bernstein_integrate(np.ones(3), [1.0], [0.0])
    with pytest.raises(ValueError, match="len"):
        tensor_bspline_integrate((np.r_[0, 1.0],), np.ones(3), 1)
