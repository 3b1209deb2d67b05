"""Least-squares fitting: 1-D (power, Bernstein, B-spline), scattered N-D tensor, regular grid.

Oracles: numpy.polynomial.polynomial.polyfit, scipy.interpolate.make_lsq_spline, dense design
matrices built here independently (explicit binomial Bernstein formula, scipy's
BSpline.design_matrix) solved with numpy.linalg.lstsq, and an exact rational (Fraction) solve of
the normal equations.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import scipy.interpolate as si
from hypothesis import given
from hypothesis import strategies as st

import clinterp
from clinterp.errors import FitError
from clinterp.fitting import (
    PowerPolynomial,
    fit_polynomial_1d,
    fit_tensor,
    fit_tensor_grid,
    tensor_fit,
    tensor_fit_grid,
)

# --------------------------------------------------------------------------------------------
# independent oracles
# --------------------------------------------------------------------------------------------


def bern_dense(deg: int, u: np.ndarray) -> np.ndarray:
    """Bernstein basis by the explicit formula binom(d, i) (1-u)^(d-i) u^i."""
    u = np.asarray(u, dtype=np.float64)[..., None]
    i = np.arange(deg + 1)
    binom = np.array([math.comb(deg, j) for j in i], dtype=np.float64)
    return binom * (1 - u) ** (deg - i) * u**i


def spline_dense(t: np.ndarray, k: int, x: np.ndarray) -> np.ndarray:
    return si.BSpline.design_matrix(x, t, k, extrapolate=True).toarray()


def tensor_design(mats: list[np.ndarray]) -> np.ndarray:
    """Row-wise Kronecker product built with explicit index loops over the multi-index."""
    n = mats[0].shape[0]
    shape = [m.shape[1] for m in mats]
    cols = []
    for idx in np.ndindex(*shape):
        col = np.ones(n)
        for a, i in enumerate(idx):
            col = col * mats[a][:, i]
        cols.append(col)
    return np.stack(cols, axis=1)


def dense_eval_bernstein(c: np.ndarray, lo, hi, x: np.ndarray) -> np.ndarray:
    ndim = x.shape[1]
    degs = c.shape[:ndim]
    mats = [bern_dense(d - 1, (x[:, a] - lo[a]) / (hi[a] - lo[a])) for a, d in enumerate(degs)]
    a = tensor_design(mats)
    return (a @ c.reshape(a.shape[1], -1)).reshape((x.shape[0], *c.shape[ndim:]))


def rel_err(a, b) -> float:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def frac_solve(a: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """Exact Gaussian elimination."""
    n = len(a)
    m = [[*row, b[i]] for i, row in enumerate(a)]
    for col in range(n):
        piv = next(r for r in range(col, n) if m[r][col] != 0)
        m[col], m[piv] = m[piv], m[col]
        for r in range(n):
            if r != col and m[r][col] != 0:
                f = m[r][col] / m[col][col]
                m[r] = [vr - f * vc for vr, vc in zip(m[r], m[col])]
    return [m[i][n] / m[i][i] for i in range(n)]


RNG = np.random.default_rng(20261212)

# --------------------------------------------------------------------------------------------
# 1-D
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("vshape", [(), (3,)], ids=["scalar", "vec3"])
@pytest.mark.parametrize("weighted", [False, True], ids=["unweighted", "weighted"])
@pytest.mark.parametrize("deg", [0, 1, 4, 9])
def test_power_matches_polyfit(deg, weighted, vshape):
    x = RNG.uniform(-3.0, 5.0, 80)
    y = np.sin(x)[:, None] * np.arange(1, 4) + x[:, None] ** 2 * 0.1 if vshape else np.cos(x)
    w = RNG.uniform(0.2, 3.0, x.size) if weighted else None
    p = fit_polynomial_1d(x, y, deg, weights=w)
    assert isinstance(p, PowerPolynomial) and p.degree == deg and p.value_shape == vshape
    ref = np.polynomial.polynomial.polyfit(x, y, deg, w=w)
    xe = np.linspace(-3, 5, 37)
    expect = np.polynomial.polynomial.polyval(xe, ref)
    expect = expect.T if vshape else expect
    assert p(xe).shape == xe.shape + vshape
    assert rel_err(p(xe), expect) < 1e-10
    # the numpy Polynomial conversion evaluates the same
    conv = p.to_numpy()
    if vshape:
        assert conv.shape == vshape
        got = np.stack([q(xe) for q in conv], axis=-1)
    else:
        got = conv(xe)
    assert rel_err(got, expect) < 1e-10


@pytest.mark.parametrize("k", [1, 3, 5])
@pytest.mark.parametrize("weighted", [False, True], ids=["unweighted", "weighted"])
def test_bspline_matches_make_lsq_spline(k, weighted):
    x = np.sort(RNG.uniform(0.0, 10.0, 120))
    y = np.c_[np.sin(x), np.cos(0.7 * x), x]
    t = np.r_[[0.0] * (k + 1), [1.5, 4.0, 4.5, 7.0, 8.2], [10.0] * (k + 1)]
    w = RNG.uniform(0.5, 2.0, x.size) if weighted else None
    spl = fit_polynomial_1d(x, y, k, basis="bspline", t=t, weights=w)
    ref = si.make_lsq_spline(x, y, t, k, w=w)
    assert isinstance(spl, clinterp.BSpline)
    assert np.array_equal(spl.t, t) and spl.k == k
    assert rel_err(spl.c, ref.c) < 1e-10
    xe = np.linspace(0, 10, 41)
    assert rel_err(spl(xe, backend="numpy"), ref(xe)) < 1e-10


def test_bspline_interior_knot_count_gives_uniform_clamped_knots():
    x = np.sort(RNG.uniform(2.0, 6.0, 60))
    y = np.exp(x / 3)
    spl = fit_polynomial_1d(x, y, 3, basis="bspline", t=4, lo=2.0, hi=6.0)
    want = np.r_[[2.0] * 4, np.linspace(2, 6, 6)[1:-1], [6.0] * 4]
    assert np.allclose(spl.t, want, rtol=0, atol=1e-15)
    ref = si.make_lsq_spline(x, y, want, 3)
    assert rel_err(spl.c, ref.c) < 1e-10


@pytest.mark.parametrize("deg", [0, 2, 5, 12])
def test_bernstein_matches_dense_lstsq(deg):
    x = RNG.uniform(-1.0, 3.0, 90)
    y = np.c_[np.tanh(x), x**3]
    lo, hi = -1.5, 3.5
    fit = tensor_fit(x[:, None], y, deg, lo=lo, hi=hi)
    a = bern_dense(deg, (x - lo) / (hi - lo))
    ref, *_ = np.linalg.lstsq(a, y, rcond=None)
    assert fit.coefficients.shape == (deg + 1, 2)
    assert rel_err(fit.coefficients, ref) < 1e-9 * max(1.0, np.linalg.cond(a) / 1e3)


def test_bernstein_fit_exact_rational():
    """Degree-3 Bernstein fit on [0, 1] checked against the normal equations solved exactly."""
    xs = [Fraction(i, 9) for i in range(10)]
    ys = [Fraction((3 * i * i - 7 * i + 2) % 11, 5) for i in range(10)]
    d = 3

    def b(i: int, u: Fraction) -> Fraction:
        return math.comb(d, i) * (1 - u) ** (d - i) * u**i

    a = [[b(i, u) for i in range(d + 1)] for u in xs]
    ata = [[sum(a[s][i] * a[s][j] for s in range(len(xs))) for j in range(d + 1)]
           for i in range(d + 1)]
    aty = [sum(a[s][i] * ys[s] for s in range(len(xs))) for i in range(d + 1)]
    exact = np.array([float(v) for v in frac_solve(ata, aty)])
    p = fit_polynomial_1d(np.array([float(v) for v in xs]), np.array([float(v) for v in ys]),
                          d, basis="bernstein", lo=0.0, hi=1.0)
    assert isinstance(p, clinterp.TensorBernstein)
    assert p.degrees == (d,) and np.allclose(p.lo, [0.0]) and np.allclose(p.hi, [1.0])
    assert rel_err(p.c, exact) < 1e-13


@pytest.mark.kernel
@pytest.mark.parametrize("vshape", [(), (2,)], ids=["scalar", "vec2"])
def test_bernstein_1d_evaluator(backend, vshape):
    x = RNG.uniform(10.0, 20.0, 50)
    y = np.c_[np.sqrt(x), 1 / x] if vshape else np.log(x)
    p = fit_polynomial_1d(x, y, 6, basis="bernstein")
    assert np.allclose(p.lo, [x.min()]) and np.allclose(p.hi, [x.max()])
    a = bern_dense(6, (x - x.min()) / (x.max() - x.min()))
    ref, *_ = np.linalg.lstsq(a, y, rcond=None)
    xe = np.linspace(10, 20, 33)
    expect = bern_dense(6, (xe - x.min()) / (x.max() - x.min())) @ ref
    got = p(xe[:, None], backend=backend)
    assert got.shape == (33, *vshape)
    assert rel_err(got, expect) < 1e-10


@given(
    deg=st.integers(0, 7),
    coef=st.lists(st.floats(-10, 10), min_size=8, max_size=8),
    extra=st.integers(0, 20),
    basis=st.sampled_from(["power", "bernstein"]),
)
def test_1d_fit_reproduces_polynomials_of_its_degree(deg, coef, extra, basis):
    """A polynomial of degree <= deg is reproduced exactly by a degree-deg fit."""
    x = np.linspace(-2.0, 7.0, deg + 2 + extra)
    y = np.polynomial.polynomial.polyval(x, coef[: deg + 1])
    p = fit_polynomial_1d(x, y, deg, basis=basis)
    xe = np.linspace(-2.0, 7.0, 13)
    expect = np.polynomial.polynomial.polyval(xe, coef[: deg + 1])
    got = p(xe) if basis == "power" else p(xe[:, None], backend="numpy")
    scale = max(1.0, float(np.max(np.abs(expect))))
    assert np.max(np.abs(got - expect)) <= 1e-9 * scale * 4.5**deg


# --------------------------------------------------------------------------------------------
# scattered N-D
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "degrees,vshape", [((3,), (2,)), ((2, 4), ()), ((3, 2, 1), (3,)), ((1, 1, 2, 1), (2,))],
    ids=["1d", "2d", "3d", "4d"],
)
def test_scattered_bernstein_matches_dense_lstsq(degrees, vshape):
    ndim = len(degrees)
    n = 40 * int(np.prod([d + 1 for d in degrees])) // 4 + 30
    x = RNG.uniform(-1.0, 2.0, (n, ndim)) * np.arange(1, ndim + 1)
    y = RNG.normal(size=(n, *vshape))
    fit = tensor_fit(x, y, degrees)
    lo, hi = x.min(axis=0), x.max(axis=0)
    a = tensor_design([bern_dense(d, (x[:, ax] - lo[ax]) / (hi[ax] - lo[ax]))
                       for ax, d in enumerate(degrees)])
    ref, *_ = np.linalg.lstsq(a, y.reshape(n, -1), rcond=None)
    shape = tuple(d + 1 for d in degrees)
    assert fit.coefficients.shape == shape + vshape
    assert rel_err(fit.coefficients, ref.reshape(shape + vshape)) < 1e-10
    assert fit.info.rank == a.shape[1] and fit.info.n_samples == n
    assert np.allclose(fit.fitted, (a @ ref).reshape(fit.fitted.shape), rtol=0, atol=1e-10)


@pytest.mark.parametrize("ndim", [2, 3])
def test_scattered_bspline_matches_dense_lstsq(ndim):
    k = (2, 3, 1)[:ndim]
    t = (np.r_[[0.0] * 3, 0.3, 0.6, [1.0] * 3],
         np.r_[[-1.0] * 4, 0.2, [2.0] * 4],
         np.r_[[5.0] * 2, 5.5, 6.0, 6.5, [7.0] * 2])[:ndim]
    lo = np.array([0.0, -1.0, 5.0])[:ndim]
    hi = np.array([1.0, 2.0, 7.0])[:ndim]
    n = 600
    x = lo + (hi - lo) * RNG.uniform(size=(n, ndim))
    y = np.c_[np.sin(x.sum(axis=1)), np.prod(x, axis=1)]
    fit = tensor_fit(x, y, None, basis="bspline", t=t, k=k)
    a = tensor_design([spline_dense(t[ax], k[ax], x[:, ax]) for ax in range(ndim)])
    ref, *_ = np.linalg.lstsq(a, y, rcond=None)
    shape = tuple(tt.size - kk - 1 for tt, kk in zip(t, k))
    assert fit.coefficients.shape == (*shape, 2)
    assert rel_err(fit.coefficients, ref.reshape(*shape, 2)) < 1e-10


@pytest.mark.kernel
@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
def test_fit_tensor_returns_evaluator(backend, basis):
    n = 500
    x = RNG.uniform(0.0, 4.0, (n, 3))
    y = np.c_[np.cos(x[:, 0]) * x[:, 1], x[:, 2] ** 2 - x[:, 0]]
    kw = {"t": 2} if basis == "bspline" else {}
    model = fit_tensor(x, y, (2, 3, 2), basis=basis, **kw)
    cls = clinterp.TensorBernstein if basis == "bernstein" else clinterp.TensorBSpline
    assert isinstance(model, cls)
    xe = RNG.uniform(0.0, 4.0, (70, 3))
    if basis == "bernstein":
        lo, hi = x.min(axis=0), x.max(axis=0)
        expect = dense_eval_bernstein(model.c, lo, hi, xe)
    else:
        a = tensor_design([spline_dense(model.t[ax], model.k[ax], xe[:, ax]) for ax in range(3)])
        expect = (a @ model.c.reshape(a.shape[1], -1)).reshape(70, 2)
    fit = tensor_fit(x, y, (2, 3, 2), basis=basis, **kw)
    assert np.array_equal(model.c, fit.coefficients)
    assert rel_err(model(xe, backend=backend), expect) < 1e-11


@given(
    degs=st.tuples(st.integers(0, 3), st.integers(0, 3)),
    seed=st.integers(0, 2**32 - 1),
    a=st.floats(-5, 5),
    b=st.floats(-5, 5),
)
def test_scattered_fit_reproduces_tensor_polynomials_and_is_linear(degs, seed, a, b):
    rng = np.random.default_rng(seed)
    n = 3 * (degs[0] + 1) * (degs[1] + 1) + 5
    x = rng.uniform(-1.0, 1.0, (n, 2))
    cpow = rng.normal(size=(degs[0] + 1, degs[1] + 1))
    y = np.polynomial.polynomial.polyval2d(x[:, 0], x[:, 1], cpow)
    fit = tensor_fit(x, y, degs)
    assert np.max(np.abs(fit.fitted - y)) < 1e-9 * max(1.0, np.max(np.abs(y)))
    # linearity in the data: fit(a y + b) = a fit(y) + b (partition of unity carries b)
    y2 = rng.normal(size=n)
    f1 = tensor_fit(x, y2, degs).coefficients
    f2 = tensor_fit(x, a * y2 + b, degs).coefficients
    assert np.allclose(f2, a * f1 + b, rtol=0, atol=1e-9 * (1 + abs(a) + abs(b)))


# --------------------------------------------------------------------------------------------
# regular grid == full solve (ERRATA 6)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "degrees,grid,vshape",
    [((4,), (9,), (2,)), ((3, 2), (7, 5), ()), ((2, 3, 1), (5, 6, 4), (3,)),
     ((1, 2, 1, 2), (3, 4, 3, 4), ())],
    ids=["1d", "2d", "3d", "4d"],
)
@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
def test_grid_fit_equals_full_fit(degrees, grid, vshape, basis):
    rng = np.random.default_rng(sum(grid))
    axes = [np.sort(rng.uniform(-2.0, 3.0, n)) for n in grid]
    values = rng.normal(size=(*grid, *vshape))
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(grid))
    kw: dict = {"t": 1, "k": [min(d, 2) for d in degrees]} if basis == "bspline" else {}
    degs = None if basis == "bspline" else degrees
    if basis == "bspline" and min(grid) < 4:
        kw["t"] = 0
    g = tensor_fit_grid(axes, values, degs, basis=basis, **kw)
    f = tensor_fit(pts, values.reshape(pts.shape[0], *vshape), degs, basis=basis, **kw)
    assert g.coefficients.shape == f.coefficients.shape
    assert rel_err(g.coefficients, f.coefficients) < 1e-10
    assert g.info.rank == f.info.rank == f.info.n_coefficients
    assert g.info.n_samples == f.info.n_samples
    assert g.info.condition == pytest.approx(f.info.condition, rel=1e-6)


@pytest.mark.kernel
def test_fit_tensor_grid_returns_evaluator(backend):
    axes = [np.linspace(0, 1, 8), np.linspace(-1, 1, 9)]
    xx, yy = np.meshgrid(*axes, indexing="ij")
    values = np.stack([xx**2 * yy, np.cos(xx + yy)], axis=-1)
    model = fit_tensor_grid(axes, values, (2, 3))
    assert isinstance(model, clinterp.TensorBernstein)
    # x^2 y is in the span of degrees (2, 3): reproduced exactly
    xe = RNG.uniform([0, -1], [1, 1], (40, 2))
    got = model(xe, backend=backend)
    assert np.max(np.abs(got[:, 0] - xe[:, 0] ** 2 * xe[:, 1])) < 1e-12
    pts = np.stack([xx, yy], axis=-1).reshape(-1, 2)
    full = fit_tensor(pts, values.reshape(-1, 2), (2, 3))
    assert rel_err(model.c, full.c) < 1e-10


# --------------------------------------------------------------------------------------------
# underdetermined / rank deficient
# --------------------------------------------------------------------------------------------


def test_underdetermined_1d_raises_fit_error():
    x = np.linspace(0, 1, 5)
    with pytest.raises(FitError, match=r"underdetermined: 5 samples for 7 coefficients") as ei:
        fit_polynomial_1d(x, x, 6)
    assert ei.value.n_samples == 5 and ei.value.n_coefficients == 7 and ei.value.rank is None


def test_repeated_abscissas_are_rank_deficient():
    x = np.repeat([0.0, 0.5, 1.0], 10)
    with pytest.raises(FitError, match=r"rank deficient.*numerical rank 3 < 6") as ei:
        fit_polynomial_1d(x, x**2, 5, basis="bernstein")
    e = ei.value
    assert (e.n_samples, e.n_coefficients, e.rank) == (30, 6, 3)
    assert e.condition > 1e12


def test_empty_knot_interval_is_rank_deficient():
    x = np.r_[np.linspace(0, 0.4, 20), np.linspace(0.8, 1, 20)]
    t = np.r_[[0.0] * 2, 0.5, 0.6, 0.7, [1.0] * 2]  # k=1: the hat at 0.6 sees no sample
    with pytest.raises(FitError, match=r"rank deficient.*vanish at every sample") as ei:
        fit_polynomial_1d(x, x, 1, basis="bspline", t=t)
    assert ei.value.rank == ei.value.n_coefficients - 1


def test_scattered_points_on_a_line_are_rank_deficient():
    s = RNG.uniform(0, 1, 100)
    x = np.c_[s, 2 * s + 1]
    with pytest.raises(FitError, match=r"rank deficient") as ei:
        fit_tensor(x, s, (2, 2))
    assert ei.value.n_coefficients == 9 and ei.value.rank < 9


def test_grid_axis_with_too_few_points():
    axes = [np.linspace(0, 1, 3), np.linspace(0, 1, 10)]
    with pytest.raises(FitError, match=r"axis 0.*underdetermined: 3 samples for 5") as ei:
        fit_tensor_grid(axes, np.zeros((3, 10)), (4, 2))
    assert ei.value.n_samples == 30 and ei.value.n_coefficients == 15
    assert ei.value.rank == 3 * 3 and ei.value.condition == float("inf")
    # a rank-deficient axis (repeated coordinates): rank of the Kronecker product
    axes = [np.repeat([0.0, 0.5, 1.0], 2), np.linspace(0, 1, 10)]
    with pytest.raises(FitError, match=r"axis 0.*rank deficient.*rank 3 < 5") as ei:
        fit_tensor_grid(axes, np.zeros((6, 10)), (4, 2))
    assert ei.value.rank == 3 * 3 and ei.value.n_samples == 60


# --------------------------------------------------------------------------------------------
# bad arguments
# --------------------------------------------------------------------------------------------

X1 = np.linspace(0, 1, 20)


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        ({"basis": "chebyshev"}, ValueError, r"basis must be 'power', 'bernstein' or 'bspline'"),
        ({"x": np.zeros((20, 2))}, ValueError,
         r"x must have 1 dimension\(s\), got shape \(20, 2\)"),
        ({"x": np.zeros(0), "y": np.zeros(0)}, ValueError, r"x must not be empty"),
        ({"y": np.zeros(19)}, ValueError, r"mismatched lengths: 20 samples in x, 19 in y"),
        ({"y": np.r_[np.nan, np.zeros(19)]}, ValueError, r"y must be finite: 1 of 20"),
        ({"x": np.r_[np.inf, X1[1:]]}, ValueError, r"x must be finite"),
        ({"y": np.array(["a"] * 20)}, TypeError, r"y must hold real numbers"),
        ({"degree": -1}, ValueError, r"degree must be >= 0, got -1"),
        ({"degree": 2.5}, TypeError, r"degree must be an integer"),
        ({"weights": np.ones(19)}, ValueError, r"weights must have shape \(20,\)"),
        ({"weights": -np.ones(20)}, ValueError, r"weights must be non-negative"),
        ({"t": 3}, ValueError, r"t \(knots\) is only used with basis='bspline'"),
        ({"basis": "bspline"}, ValueError, r"basis='bspline' needs t"),
        ({"basis": "bspline", "t": [0, 0, 0, 1, 0.5, 1, 1, 1]}, ValueError, r"non-decreasing"),
        ({"basis": "bspline", "t": -1}, ValueError,
         r"number of interior knots\) must be >= 0, got -1"),
        ({"lo": 1.0, "hi": 0.0}, ValueError, r"degenerate box on axis 0: need lo < hi"),
        ({"lo": [0.0, 1.0]}, ValueError, r"lo must be a scalar or have shape \(1,\)"),
        ({"x": np.ones(20)}, ValueError, r"degenerate box on axis 0.*same coordinate"),
    ],
)
def test_fit_polynomial_1d_bad_arguments(kwargs, exc, match):
    args = {"x": X1, "y": X1**2, "degree": 2, **kwargs}
    x, y, d = args.pop("x"), args.pop("y"), args.pop("degree")
    with pytest.raises(exc, match=match):
        fit_polynomial_1d(x, y, d, **args)


XN = RNG.uniform(0, 1, (50, 2))


@pytest.mark.parametrize(
    "call,exc,match",
    [
        (lambda: fit_tensor(XN[:, 0], XN[:, 0], 2), ValueError, r"x must have 2 dimension"),
        (lambda: fit_tensor(XN, XN[:40], 2), ValueError, r"mismatched lengths: 50 .* 40"),
        (lambda: fit_tensor(XN, XN, (2, 2, 2)),
         ValueError, r"degrees must be an int or a sequence of 2 ints"),
        (lambda: fit_tensor(XN, XN, 2, basis="power"),
         ValueError, r"basis must be 'bernstein' or 'bspline'"),
        (lambda: fit_tensor(XN, XN, 2, t=1),
         ValueError, r"t and k are only used with basis='bspline'"),
        (lambda: fit_tensor(XN, XN, None), ValueError, r"degrees is required"),
        (lambda: fit_tensor(XN, XN, 2, basis="bspline", t=[1, 2, 3]),
         ValueError, r"expected 2, got 3"),
        (lambda: fit_tensor(XN, XN, 2, basis="bspline", t=1, k=3), ValueError, r"disagree"),
        (lambda: fit_tensor(XN, XN, None, basis="bspline", t=1),
         ValueError, r"needs the spline degree"),
        (lambda: fit_tensor(XN, XN, 2, lo=[0, 0], hi=[1, 0]),
         ValueError, r"degenerate box on axis 1"),
        (lambda: fit_tensor_grid([np.arange(4.0)], np.zeros(5), 1),
         ValueError, r"values must have shape \(4,\)"),
        (lambda: fit_tensor_grid(5, np.zeros(5), 1), TypeError, r"axes must be a sequence"),
        (lambda: fit_tensor_grid([], np.zeros(5), 1), ValueError, r"at least one axis"),
        (lambda: fit_tensor_grid([np.zeros((2, 2))], np.zeros(5), 1),
         ValueError, r"axes\[0\] must have 1 dimension"),
    ],
)
def test_tensor_fit_bad_arguments(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


def test_power_polynomial_bad_domain():
    with pytest.raises(ValueError, match=r"domain must be \(lo, hi\) with lo < hi"):
        PowerPolynomial([1.0, 2.0], (1.0, 1.0))


@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
def test_blocked_solve_equals_single_block(monkeypatch, basis):
    """Large designs are triangularised block by block (tall-skinny QR): same answer."""
    x = RNG.uniform(-1.0, 1.0, (1000, 3))
    y = np.c_[np.exp(x[:, 0]) * x[:, 1], np.sin(3 * x[:, 2])]
    kw = {"t": 1} if basis == "bspline" else {}
    one = tensor_fit(x, y, 2, basis=basis, **kw)
    import clinterp.fitting as fitting

    monkeypatch.setattr(fitting, "_BLOCK_BYTES", 8 * 64 * 90)  # blocks of <= 90 rows
    many = tensor_fit(x, y, 2, basis=basis, **kw)
    assert rel_err(many.coefficients, one.coefficients) < 1e-11
    assert np.allclose(many.fitted, one.fitted, rtol=0, atol=1e-11)
    assert many.info.rank == one.info.rank
    assert many.info.condition == pytest.approx(one.info.condition, rel=1e-9)
    with pytest.raises(FitError, match=r"rank deficient"):
        tensor_fit(np.c_[x[:, :2], x[:, 0]], y, 2, basis=basis, **kw)
