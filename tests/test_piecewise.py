"""Tests of clinterp.piecewise.PiecewiseBezier and its kernel twin (``bpoly_eval`` in
kernels/bezier.cl).

Every evaluation test runs once per backend (numpy reference, OpenCL kernel) and per dtype.
Oracles: scipy.interpolate.BPoly on the same c, x (values, derivatives, antiderivative,
integrate, breakpoints, outside points, NaN, periodic), exact Fraction arithmetic, and the
single-interval Bezier curve.
"""

from __future__ import annotations

import math
import zlib
from fractions import Fraction

import numpy as np
import pytest
from conftest import size
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import BPoly

from clinterp import engine
from clinterp.bezier import MAX_KERNEL_DEGREE, Bezier
from clinterp.piecewise import (
    PiecewiseBezier,
    piecewise_bezier_bound,
    piecewise_bezier_evaluate_cl,
)
from clinterp.reference.piecewise import bpoly_derivative_coefficients, bpoly_evaluate

pytestmark = pytest.mark.kernel

DEGREES = [0, 1, 3, 6]
EXTRAPOLATE = [True, False, "periodic"]


def _rng(*key: object) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(repr(key).encode()))  # the same in every run


def _breaks(rng: np.random.Generator, m: int, dtype: type, decreasing: bool = False) -> np.ndarray:
    """m + 1 strictly increasing breakpoints in [-2, 3] that dtype holds exactly."""
    while True:
        xb = np.sort(rng.uniform(-2, 3, m + 1)).astype(dtype)
        if (np.diff(xb) > 0).all():
            break
    return xb[::-1].copy() if decreasing else xb


def _scipy(c: np.ndarray, xb: np.ndarray, pts: np.ndarray, nu: int = 0,
           ext: bool | str = True) -> np.ndarray:
    """BPoly in float64 (derivatives beyond the degree are 0, which BPoly rejects)."""
    bp = BPoly(np.asarray(c, dtype=np.float64), np.asarray(xb, dtype=np.float64),
               extrapolate=ext)
    pts = np.asarray(pts, dtype=np.float64)
    if nu > c.shape[0] - 1:
        return bp(pts) * 0.0  # keeps BPoly's NaN pattern
    return bp(pts, nu)


def _check(got: np.ndarray, want: np.ndarray, dtype: type, degree: int, scale: float) -> None:
    """NaN patterns equal; float64 1e-12 * scale; float32 the stated bound (4.5 k + 2) eps M."""
    assert got.dtype == np.dtype(dtype)
    assert got.shape == want.shape, (got.shape, want.shape)
    ng, nw = np.isnan(got), np.isnan(want)
    assert (ng == nw).all(), f"NaN pattern differs at {np.argwhere(ng != nw)[:5].tolist()}"
    err = np.abs(got.astype(np.float64) - want)[~nw]
    tol = 1e-12 * scale if np.dtype(dtype) == np.float64 else piecewise_bezier_bound(
        dtype, degree, scale)
    assert err.size == 0 or err.max() <= tol, f"max error {err.max():.3e} > {tol:.3e}"


def _scale(c: np.ndarray, xb: np.ndarray, nu: int) -> float:
    d = bpoly_derivative_coefficients(np.asarray(c, dtype=np.float64), xb, nu)
    return max(float(np.abs(d).max()), 1e-300)


# ------------------------------------------------------------------------------- values


@pytest.mark.parametrize("vshape", [(), (3,), (2, 2)], ids=str)
@pytest.mark.parametrize("m", [1, 10, 1000])
@pytest.mark.parametrize("degree", DEGREES)
def test_vs_bpoly_inside(backend: str, dtype: type, degree: int, m: int, vshape: tuple) -> None:
    rng = _rng("inside", degree, m, vshape)
    xb = _breaks(rng, m, dtype)
    c = rng.standard_normal((degree + 1, m, *vshape)).astype(dtype)
    pts = np.concatenate([xb, rng.uniform(xb[0], xb[-1], size(500, 40))]).astype(dtype)
    pp = PiecewiseBezier(c, xb, backend=backend)
    for nu in (0, 1, 2):
        got = pp(pts, nu)
        assert got.shape == pts.shape + vshape
        _check(got, _scipy(c, xb, pts, nu), dtype, max(degree - nu, 0), _scale(c, xb, nu))


@pytest.mark.parametrize("decreasing", [False, True], ids=["incr", "decr"])
@pytest.mark.parametrize("ext", EXTRAPOLATE, ids=str)
@pytest.mark.parametrize("degree", [0, 2, 5])
def test_vs_bpoly_breakpoints_outside_nan(backend: str, dtype: type, degree: int,
                                          ext: bool | str, decreasing: bool) -> None:
    rng = _rng("rules", degree, str(ext), decreasing)
    m = 6
    xb = _breaks(rng, m, dtype, decreasing)
    c = rng.standard_normal((degree + 1, m, 2)).astype(dtype)
    lo, hi = float(min(xb[0], xb[-1])), float(max(xb[0], xb[-1]))
    span = hi - lo
    # every breakpoint exactly, its float neighbours, points outside on both sides, NaN
    near = np.concatenate([np.nextafter(xb, np.inf), np.nextafter(xb, -np.inf)])
    pts = np.concatenate([xb, near, [np.nan, lo - 0.3 * span, hi + 0.45 * span, lo - 2 * span,
                                     hi + 1.5 * span, np.nan],
                          rng.uniform(lo - span, hi + span, 40)]).astype(dtype)
    pp = PiecewiseBezier(c, xb, extrapolate=ext, backend=backend)
    s_max = 1 + 3 * span / float(np.abs(np.diff(xb.astype(np.float64))).min())
    if ext == "periodic" and np.dtype(dtype) == np.float32:
        # the period map runs in float64 and its result is rounded to float32 (an error
        # relative to |x|, not to the interval): the float32 evaluation is held to its bound at
        # the rounded points it evaluates, and BPoly's float64 map gives its NaN pattern
        x0, period = float(xb[0]), float(xb[-1]) - float(xb[0])
        mapped = (x0 + (pts.astype(np.float64) - x0) % period).astype(np.float32)
    for nu in (0, 1):
        got = pp(pts, nu)
        want = _scipy(c, xb, pts, nu, ext)
        if ext == "periodic" and np.dtype(dtype) == np.float32:
            want = _scipy(c, xb, mapped, nu, False)
        k = max(degree - nu, 0)
        # outside: de Casteljau's growth (|s| + |1 - s|)^k, s the local parameter
        scale = _scale(c, xb, nu) * (2 * s_max) ** k if ext is True else _scale(c, xb, nu)
        _check(got, want, dtype, k, scale)
        if ext is False:
            assert np.isnan(got[np.abs(pts.astype(np.float64) - (lo + hi) / 2) > span / 2]).all()
    # the extrapolate argument of __call__ overrides the object's rule
    other = True if ext is not True else False
    _check(pp(pts, 0, other), _scipy(c, xb, pts, 0, other), dtype, degree,
           _scale(c, xb, 0) * (2 * s_max) ** degree)


def test_breakpoint_takes_right_interval(backend: str, dtype: type) -> None:
    # a discontinuous piecewise constant: 0, 1, 2 on [0, 1), [1, 2), [2, 3]
    c = np.array([[0.0, 1.0, 2.0]], dtype=dtype)
    pp = PiecewiseBezier(c, np.array([0.0, 1.0, 2.0, 3.0], dtype=dtype), backend=backend)
    got = pp(np.array([0.0, 1.0, 2.0, 3.0, -1.0, 4.0, np.nan], dtype=dtype))
    np.testing.assert_array_equal(got, [0, 1, 2, 2, 0, 2, np.nan])
    dec = PiecewiseBezier(c, np.array([3.0, 2.0, 1.0, 0.0], dtype=dtype), backend=backend)
    got = dec(np.array([3.0, 2.0, 1.0, 0.0, 4.0, -1.0], dtype=dtype))
    np.testing.assert_array_equal(got, [0, 1, 2, 2, 0, 2])


@given(
    degree=st.sampled_from([0, 1, 3]),
    m=st.integers(1, 20),
    seed=st.integers(0, 2**32 - 1),
)
def test_single_interval_is_bezier_and_exact(backend: str, degree: int, m: int,
                                            seed: int) -> None:
    rng = np.random.default_rng(seed)
    xb = np.cumsum(rng.integers(1, 5, m + 1)).astype(np.float64) / 4  # exact quarters
    c = rng.integers(-8, 9, (degree + 1, m)).astype(np.float64)
    i = int(rng.integers(0, m))
    s = np.array([0.0, 0.25, 0.5, 0.75])
    pts = xb[i] + s * (xb[i + 1] - xb[i])
    got = PiecewiseBezier(c, xb, backend=backend)(pts)
    # the piece on interval i is the Bezier curve of its column, on the local parameter
    np.testing.assert_allclose(got, Bezier(c[:, i], backend="numpy")(s), rtol=0, atol=1e-13)
    # and in exact arithmetic (the local parameters are exact binary fractions here)
    for p, sv in zip(got, s):
        f = Fraction(float(sv))
        want = sum(Fraction(int(c[a, i])) * math.comb(degree, a) * (1 - f) ** (degree - a)
                   * f**a for a in range(degree + 1))
        assert abs(p - float(want)) <= 1e-13 * (1 + abs(float(want)))


@pytest.mark.parametrize("decreasing", [False, True], ids=["incr", "decr"])
def test_clustered_breakpoints(backend: str, dtype: type, decreasing: bool) -> None:
    # the kernel's search table has uniform cells: a cluster of tiny intervals (many
    # breakpoints in one cell) next to wide ones, and breakpoints far apart in magnitude
    rng = _rng("cluster", decreasing)
    xb = np.concatenate([[-50.0], 1 + np.arange(40) * 2.0**-16, [2.0, 3.0, 700.0]])
    xb = xb.astype(dtype)
    if decreasing:
        xb = xb[::-1].copy()
    m = xb.size - 1
    c = rng.standard_normal((3, m)).astype(dtype)
    pts = np.concatenate([xb, (xb[:-1] + xb[1:]) / 2, rng.uniform(0.99, 1.0007, 60),
                          rng.uniform(-50, 700, 60)]).astype(dtype)
    got = PiecewiseBezier(c, xb, backend=backend)(pts)
    _check(got, _scipy(c, xb, pts), dtype, 2, _scale(c, xb, 0))


# ------------------------------------------------------------------ derivative / integrals


@pytest.mark.parametrize("decreasing", [False, True], ids=["incr", "decr"])
@pytest.mark.parametrize("degree", [0, 1, 4])
def test_derivative_antiderivative_vs_bpoly(backend: str, dtype: type, degree: int,
                                            decreasing: bool) -> None:
    rng = _rng("calc", degree, decreasing)
    m = 7
    xb = _breaks(rng, m, dtype, decreasing)
    c = rng.standard_normal((degree + 1, m, 3)).astype(dtype)
    pp = PiecewiseBezier(c, xb, backend=backend)
    bp = BPoly(c.astype(np.float64), xb.astype(np.float64))
    lo, hi = float(min(xb[0], xb[-1])), float(max(xb[0], xb[-1]))
    pts = np.concatenate([xb, rng.uniform(lo, hi, 60)]).astype(dtype)
    for nu in (1, 2):
        der = pp.derivative(nu)
        assert der.degree == max(degree - nu, 0) and der.c.dtype == np.dtype(dtype)
        ref = bp.derivative(nu)
        np.testing.assert_allclose(der.c, ref.c, rtol=1e-6 if dtype == np.float32 else 1e-13,
                                   atol=1e-300)
        _check(der(pts), _scipy(c, xb, pts, nu), dtype, der.degree, _scale(c, xb, nu))
        anti = pp.antiderivative(nu)
        ref = bp.antiderivative(nu)
        assert anti.degree == degree + nu and anti.extrapolate is True
        assert anti.c.shape == ref.c.shape
        scale = float(np.abs(ref.c).max())
        np.testing.assert_allclose(anti.c, ref.c, rtol=0, atol=8 * np.finfo(dtype).eps * scale
                                   * (m if dtype == np.float32 else 1) + 1e-14 * scale)
        _check(anti(pts), ref(pts.astype(np.float64)), dtype, degree + nu, scale)
    # derivative(antiderivative) == the polynomial (in float64: in float32 the rounding of the
    # antiderivative's coefficients, relative to their size, is amplified by (k + 1) / h)
    back = PiecewiseBezier(c.astype(np.float64), xb, backend=backend).antiderivative().derivative()
    _check(back(pts.astype(np.float64)), _scipy(c, xb, pts), np.float64, degree,
           _scale(c, xb, 0) * 4)


def test_negative_orders_as_bpoly() -> None:
    # BPoly: derivative(-n) is antiderivative(n) and antiderivative(-n) is derivative(n)
    rng = _rng("negnu")
    xb = np.array([0.0, 0.5, 2.0, 3.0])
    c = rng.standard_normal((4, 3, 2))
    pp, bp = PiecewiseBezier(c, xb), BPoly(c, xb)
    for n in (1, 2):
        for got, want in ((pp.derivative(-n), bp.derivative(-n)),
                          (pp.antiderivative(-n), bp.antiderivative(-n))):
            assert got.c.shape == want.c.shape
            np.testing.assert_allclose(got.c, want.c, rtol=0, atol=1e-13 * np.abs(want.c).max())
    # orders beyond the degree downwards: the zero polynomial, as derivative() gives
    np.testing.assert_array_equal(pp.antiderivative(-9).c, np.zeros((1, 3, 2)))


@pytest.mark.parametrize("ext", EXTRAPOLATE, ids=str)
@pytest.mark.parametrize(("a", "b"), [(-1.0, 2.5), (0.3, 0.31), (2.5, -1.0), (-7.0, 9.0),
                                      (-2.0, 3.0)])
def test_integrate_vs_bpoly(dtype: type, ext: bool | str, a: float, b: float) -> None:
    rng = _rng("integ", a, b)
    m = 5
    xb = np.array([-2.0, -0.5, 0.25, 1.0, 2.0, 3.0], dtype=dtype)
    c = rng.standard_normal((4, m, 2)).astype(dtype)
    pp = PiecewiseBezier(c, xb, extrapolate=ext)
    bp = BPoly(c.astype(np.float64), xb.astype(np.float64), extrapolate=ext)
    got = pp.integrate(a, b)
    want = bp.integrate(a, b)
    assert got.shape == (2,) and got.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    scale = float(np.abs(c).max()) * max(abs(b - a), 1) * 20.0**4
    tol = (1e-13 if dtype == np.float64 else 2 * np.finfo(np.float32).eps) * scale
    np.testing.assert_allclose(got, want, rtol=0, atol=tol)
    # the override of the rule, and a scalar-valued polynomial (0-d result)
    np.testing.assert_allclose(pp.integrate(a, b, extrapolate=True), bp.integrate(a, b, True),
                               rtol=0, atol=tol)
    scalar = PiecewiseBezier(c[..., 0], xb, extrapolate=ext).integrate(a, b)
    assert scalar.shape == ()
    np.testing.assert_allclose(scalar, want[0], rtol=0, atol=tol)


@pytest.mark.parametrize(("a", "b"), [(-3.0, 13.7), (13.7, -3.0), (0.2, 0.9), (3.5, 9.25)])
def test_integrate_periodic_decreasing(a: float, b: float) -> None:
    # decreasing breakpoints, "periodic": the period is |x_m - x_0|. scipy 1.17's BPoly
    # (PPoly.integrate) takes x_m - x_0 < 0 as the period there and returns other numbers, so
    # the oracle is BPoly on the same polynomial written over increasing breakpoints:
    # reversed intervals, and reversed coefficients (s -> 1 - s)
    rng = _rng("perdec", a, b)
    xd = np.array([4.0, 2.5, 1.0, 0.0])
    c = rng.standard_normal((4, 3, 2))
    want = BPoly(c[::-1, ::-1], xd[::-1], extrapolate="periodic").integrate(a, b)
    pp = PiecewiseBezier(c, xd, extrapolate="periodic")
    tol = 1e-13 * float(np.abs(c).max()) * max(abs(b - a), 1.0)
    np.testing.assert_allclose(pp.integrate(a, b), want, rtol=0, atol=tol)
    # the same numbers as the increasing object itself
    inc = PiecewiseBezier(c[::-1, ::-1], xd[::-1], extrapolate="periodic")
    np.testing.assert_allclose(pp.integrate(a, b), inc.integrate(a, b), rtol=0, atol=tol)


def test_integrate_exact() -> None:
    # integer coefficients on quarter breakpoints: int over [x_i, x_i+1] = h_i * sum c / (k + 1)
    c = np.array([[1.0, -2.0, 3.0], [4.0, 0.0, -1.0], [2.0, 5.0, 7.0]])
    xb = np.array([0.0, 0.25, 1.0, 2.0])
    want = sum(Fraction(xb[i + 1] - xb[i]) * sum(Fraction(v) for v in c[:, i]) / 3
               for i in range(3))
    ulp = np.spacing(float(want))
    # the sum of the partial sums and the thirds round a few times (a few ulp of the result)
    assert abs(PiecewiseBezier(c, xb).integrate(0.0, 2.0) - float(want)) <= 4 * ulp
    assert abs(PiecewiseBezier(c, xb).integrate(2.0, 0.0) + float(want)) <= 4 * ulp


# ------------------------------------------------------------------- kernel paths, sizes


@pytest.mark.parametrize("variant", ["lanes", "scalar"])
def test_chunks_and_variants(dtype: type, variant: str) -> None:
    rng = _rng("chunks", variant)
    m = 33
    xb = _breaks(rng, m, dtype)
    c = rng.standard_normal((4, m, 3)).astype(dtype)
    pts = np.concatenate([rng.uniform(-3, 4, size(301, 45)), [np.nan]]).astype(dtype)
    rt = engine.get_runtime().with_variant(variant)
    whole = piecewise_bezier_evaluate_cl(c, xb, pts, device=rt)
    _check(whole, _scipy(c, xb, pts), dtype, 3,
           _scale(c, xb, 0) * (2 + 2 * 5 / float(np.diff(xb.astype(np.float64)).min())) ** 3)
    # the kernel and the reference take the same intervals and local parameters
    ref = bpoly_evaluate(c, xb, pts)
    inside = (pts >= xb[0]) & (pts <= xb[-1])
    _check(whole[inside], ref[inside].astype(np.float64), dtype, 3, 2 * _scale(c, xb, 0))
    for chunk in (1, 7, 64):
        st_: dict = {}
        got = piecewise_bezier_evaluate_cl(c, xb, pts, chunk=chunk, device=rt, stats=st_)
        np.testing.assert_array_equal(got, whole)
        assert st_["chunks"] == -(-pts.size // chunk)


def test_shapes_dtypes_and_repr(backend: str) -> None:
    rng = _rng("shapes")
    c = rng.standard_normal((3, 4, 2, 3))
    xb = np.array([0.0, 1.0, 2.0, 4.0, 5.0])
    pp = PiecewiseBezier(c, xb, backend=backend)
    assert pp.degree == 2 and pp.intervals == 4 and pp.value_shape == (2, 3)
    pts = np.linspace(0, 5, 12).reshape(3, 4)
    assert pp(pts).shape == (3, 4, 2, 3)
    assert pp(1.5).shape == (2, 3)
    assert pp(np.zeros((0, 2))).shape == (0, 2, 2, 3)
    assert PiecewiseBezier(np.zeros((2, 4, 0)), xb, backend=backend)(pts).shape == (3, 4, 0)
    c32, x32 = c.astype(np.float32), np.float32(1.5)
    assert PiecewiseBezier(c32, xb, backend=backend)(np.array([x32])).dtype == np.float32
    assert PiecewiseBezier(c32, xb, backend=backend)([1.5]).dtype == np.float64
    assert PiecewiseBezier(c, xb, backend=backend)(np.array([x32])).dtype == np.float64
    assert pp.x.dtype == np.float64 and "intervals=4" in repr(pp)
    assert pp.derivative().backend == backend and pp.antiderivative(0).degree == 2


def test_high_degree_numpy_only() -> None:
    rng = _rng("high")
    c = rng.standard_normal((MAX_KERNEL_DEGREE + 2, 2))
    xb = np.array([0.0, 1.0, 2.0])
    pts = np.linspace(0, 2, 9)
    np.testing.assert_allclose(PiecewiseBezier(c, xb, backend="numpy")(pts), _scipy(c, xb, pts),
                               atol=1e-11)
    with pytest.raises(ValueError, match=rf"degree <= {MAX_KERNEL_DEGREE}, got degree 65"):
        PiecewiseBezier(c, xb)(pts)
    # its derivative fits the kernel
    np.testing.assert_allclose(PiecewiseBezier(c, xb)(pts, 1), _scipy(c, xb, pts, 1),
                               rtol=1e-10, atol=1e-9)


def test_caller_arrays_stay_writable(backend: str) -> None:
    # read-only copies: the caller's c and x stay writable and later writes do not reach the
    # object (as with BPoly, which does not freeze them either)
    c = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])
    xb = np.array([0.0, 1.0, 3.0])
    pp = PiecewiseBezier(c, xb, backend=backend)
    before = pp([0.5, 2.0])
    assert c.flags.writeable and xb.flags.writeable
    c[:] = 7.0
    xb[1] = 2.0
    np.testing.assert_array_equal(pp([0.5, 2.0]), before)
    assert not pp.c.flags.writeable and not pp.x.flags.writeable


def test_extrapolate_attribute_checked_on_use(backend: str) -> None:
    # the rule is a plain attribute (as on BPoly); a bad value set later is refused when used,
    # not read as "true" (which would extrapolate)
    pp = PiecewiseBezier(np.ones((2, 1)), [0.0, 1.0], backend=backend)
    pp.extrapolate = False
    assert np.isnan(pp(2.0)) and np.isnan(pp.integrate(0.0, 2.0))
    pp.extrapolate = "wrap"
    with pytest.raises(ValueError, match=r"extrapolate must be True, False or 'periodic', got "
                       r"'wrap'"):
        pp(2.0)
    with pytest.raises(ValueError, match=r"got 'wrap'"):
        pp.integrate(0.0, 2.0)
    assert pp(2.0, extrapolate=True) == 1.0  # an explicit rule in the call still works


# ------------------------------------------------------------------------------- bad input


def test_errors(backend: str) -> None:
    c = np.ones((3, 2))
    with pytest.raises(ValueError, match=r"Shapes of x \(4,\) and c \(3, 2\) are incompatible"):
        PiecewiseBezier(c, [0.0, 1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"at least 2 dimensions, got shape \(3,\)"):
        PiecewiseBezier(np.ones(3), [0.0, 1.0])
    with pytest.raises(ValueError, match=r"one coefficient and one interval, got shape \(3, 0\)"):
        PiecewiseBezier(np.ones((3, 0)), [0.0])
    with pytest.raises(ValueError, match=r"x must be strictly increasing or strictly decreasing"
                       r", got x\[1\] = 1.0, x\[2\] = 1.0"):
        PiecewiseBezier(c, [0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=r"x must be strictly .* got x\[1\] = 2.0, x\[2\] = 3.0$"):
        PiecewiseBezier(c, [3.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"x must be finite"):
        PiecewiseBezier(c, [0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match=r"c must be finite"):
        PiecewiseBezier(np.full((3, 2), np.inf), [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match=r"x must have 1 dimension\(s\)"):
        PiecewiseBezier(c, [[0.0, 1.0, 2.0]])
    with pytest.raises(ValueError, match=r"extrapolate must be True, False or 'periodic', got "
                       r"'wrap'"):
        PiecewiseBezier(c, [0.0, 1.0, 2.0], extrapolate="wrap")
    with pytest.raises(TypeError, match=r"extrapolate must be True, False or 'periodic', got "
                       r"None"):
        PiecewiseBezier(c, [0.0, 1.0, 2.0], extrapolate=None)
    pp = PiecewiseBezier(c, [0.0, 1.0, 2.0], backend=backend)
    with pytest.raises(ValueError, match=r"x must not hold infinities \(NaN is allowed and "
                       r"gives NaN\): 1 of 3 values are infinite \(first at index \(1,\)\)"):
        pp([0.5, np.inf, 1.0])
    with pytest.raises(TypeError, match=r"x must hold real numbers, got dtype complex128"):
        pp(np.array([0.5j]))
    with pytest.raises(ValueError, match=r"nu must be >= 0, got -1"):
        pp(0.5, -1)
    with pytest.raises(ValueError, match=r"chunk must be >= 1, got 0"):
        pp(0.5, chunk=0)
    with pytest.raises(ValueError, match=r"backend must be one of"):
        pp(0.5, backend="cuda")
    with pytest.raises(TypeError, match=r"extrapolate must be"):
        pp(0.5, 0, 3)
    with pytest.raises(ValueError, match=r"a must be finite"):
        pp.integrate(np.nan, 1.0)
    with pytest.raises(TypeError, match=r"stats must be a dict or None, got list"):
        piecewise_bezier_evaluate_cl(c, [0.0, 1.0, 2.0], [0.5], stats=[])
    # breakpoints that float32 merges
    c32 = np.ones((2, 2), dtype=np.float32)
    near = PiecewiseBezier(c32, [1.0, 1.0 + 1e-9, 2.0], backend=backend)
    with pytest.raises(ValueError, match=r"once rounded to float32 \(use float64 data\)"):
        near(np.array([1.5], dtype=np.float32))
