"""clinterp.interpolate: design_matrix (kernels/interpolate.cl and its numpy reference) and
make_interp_spline.

Oracles: scipy.interpolate.BSpline.design_matrix and scipy.interpolate.make_interp_spline on the
same inputs; the basis by its recursive definition in exact rational arithmetic
(fractions.Fraction); the dense rows against de Boor evaluation of the identity coefficients
(a different algorithm); the interpolation and boundary conditions themselves.
"""

from __future__ import annotations

import sys
from fractions import Fraction

import numpy as np
import pytest
from conftest import size
from scipy.interpolate import BSpline as SciBSpline
from scipy.interpolate import make_interp_spline as sci_make_interp_spline

import clinterp.interpolate as ci
from clinterp import BSpline, engine
from clinterp.interpolate import design_matrix, design_matrix_bound, make_interp_spline

pytestmark = pytest.mark.kernel

EPS32 = float(np.finfo(np.float32).eps)


def _f32(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _knots(name: str, k: int) -> np.ndarray:
    """Knot vectors: clamped uniform, non-uniform with repeated interior knots (float32
    exact), knots float32 does not hold (the compensated-pair path), degenerate ends."""
    rng = np.random.default_rng(10 + k)
    if name == "uniform":
        return np.r_[[0.0] * k, np.linspace(0, 1, 11), [1.0] * k]
    if name == "repeated":
        inner = np.sort(_f32(rng.uniform(0.05, 0.95, 9)))
        inner = np.r_[inner[:3], [inner[3]] * max(k, 1), inner[4:6], [inner[6]] * min(2, k + 1),
                      inner[7:]]
        return np.r_[[0.0] * (k + 1), inner, [1.0] * (k + 1)]
    if name == "unclamped":  # not clamped, offset: knots float32 does not hold
        return 1000.0 + np.cumsum(rng.uniform(0.01, 0.1, 2 * k + 9))
    if name == "degenerate":  # empty last interval (t[n-1] == t[n]): scipy's zero rows
        if k == 0:
            return np.array([0.0, 0.25, 0.5, 0.75, 0.8, 1.0])
        return np.r_[[0.0] * (k + 1), [0.25, 0.5], [0.75] * 2, [0.8] * 2, [1.0] * k]
    raise AssertionError(name)


KNOTS = ["uniform", "repeated", "unclamped", "degenerate"]
DEGREES = [0, 1, 2, 3, 5]


def _points(t: np.ndarray, k: int, m: int, dtype: type) -> np.ndarray:
    """Unsorted points of the base interval: random ones, every knot in it, both ends."""
    rng = np.random.default_rng(7)
    n = t.size - k - 1
    x = np.r_[rng.uniform(t[k], t[n], m), t[k : n + 1]]
    x = rng.permutation(x).astype(dtype)
    # float32: points rounded out of the base interval move one ulp back in
    x = np.where(x < t[k], np.nextafter(x, dtype(np.inf)), x)
    return np.where(x > t[n], np.nextafter(x, dtype(-np.inf)), x)


def _ratio(t: np.ndarray, k: int) -> float:
    n = t.size - k - 1
    d = np.diff(t[k : n + 1])
    return float(np.abs(t).max() / d[d > 0].min())


def _check_against_scipy(a, x, t, k, extrapolate, dtype) -> None:
    b = SciBSpline.design_matrix(np.asarray(x, dtype=np.float64), t, k, extrapolate)
    assert a.format == "csr" and a.shape == b.shape
    assert a.dtype == np.dtype(dtype)
    assert a.indices.dtype == np.int32 and a.indptr.dtype == np.int32
    np.testing.assert_array_equal(a.indptr, b.indptr)
    np.testing.assert_array_equal(a.indices, b.indices)
    err = np.abs(a.data.astype(np.float64) - b.data)
    scale = max(1.0, float(np.abs(b.data).max()))
    if dtype == np.float64:
        tol = 1e-15 * scale
    else:
        tol = design_matrix_bound(k, _ratio(t, k)) * EPS32 * scale
    assert err.max(initial=0) <= tol, (err.max(), tol)


@pytest.mark.parametrize("k", DEGREES)
@pytest.mark.parametrize("knots", KNOTS)
def test_design_matrix_matches_scipy(backend, dtype, knots, k):
    """Identical indices and indptr, data to 1e-15 (float64) or design_matrix_bound (float32),
    points on every knot and on both ends of the base interval included."""
    t = _knots(knots, k)
    x = _points(t, k, size(500), dtype)
    a = design_matrix(x, t, k, backend=backend)
    _check_against_scipy(a, x, t, k, False, dtype)


@pytest.mark.parametrize("k", [1, 3, 4])
def test_design_matrix_extrapolate(backend, dtype, k):
    """extrapolate=True extends the end pieces like scipy (indices identical; float32 data to a
    relative 1e-5: no bound holds outside the base interval); False raises before any work."""
    t = _knots("repeated", k)
    rng = np.random.default_rng(3)
    x = np.r_[rng.uniform(-0.5, 1.5, size(300)), -0.5, 1.5, 0.0, 1.0].astype(dtype)
    a = design_matrix(x, t, k, True, backend=backend)
    b = SciBSpline.design_matrix(x.astype(np.float64), t, k, True)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(a.indptr, b.indptr)
    rel = 1e-15 if dtype == np.float64 else 1e-5
    scale = float(np.abs(b.data).max())
    np.testing.assert_allclose(a.data, b.data, rtol=0, atol=rel * scale)
    with pytest.raises(ValueError, match=r"base interval .*extrapolate=False"):
        design_matrix(x, t, k, backend=backend)
    with pytest.raises(ValueError, match=r"first offender 1\.5"):
        design_matrix(np.array([0.5, 1.5], dtype=dtype), t, k, False, backend=backend)


def test_design_matrix_periodic(backend):
    """extrapolate='periodic' maps the points into the base interval, as scipy."""
    t = _knots("uniform", 3)
    x = np.linspace(-2.3, 3.7, size(200))
    a = design_matrix(x, t, 3, "periodic", backend=backend)
    b = SciBSpline.design_matrix(x, t, 3, "periodic")
    np.testing.assert_array_equal(a.indices, b.indices)
    assert np.abs(a.data - b.data).max() <= 1e-15


@pytest.mark.parametrize("k", [0, 2, 3, 5])
def test_dense_rows_are_the_basis(backend, dtype, k):
    """Dense rows equal de Boor evaluation of the identity coefficients (clinterp.BSpline, numpy
    backend: another algorithm) and scipy's BSpline of the identity."""
    t = _knots("repeated", k)
    n = t.size - k - 1
    x = _points(t, k, size(200), dtype)
    dense = design_matrix(x, t, k, backend=backend).toarray()
    x64 = x.astype(np.float64)
    de_boor = BSpline(t, np.eye(n), k)(x64, backend="numpy")
    scipy_basis = SciBSpline(t, np.eye(n), k)(x64)
    tol = 1e-15 if dtype == np.float64 else design_matrix_bound(k, _ratio(t, k)) * EPS32
    # de Boor's own rounding (clinterp.bounds "bspline": (5.5 k + 1.5) eps64)
    tol += (5.5 * k + 1.5) * 2.2e-16
    assert np.abs(dense - de_boor).max() <= tol
    assert np.abs(dense - scipy_basis).max() <= tol


def _basis_exact(t: list[Fraction], k: int, j: int, x: Fraction, last: int) -> Fraction:
    """N_{j,k}(x) by the recursive definition, in exact rational arithmetic (the last non-empty
    interval ``last`` closed on the right)."""
    if k == 0:
        inside = t[j] <= x < t[j + 1] or (j == last and x == t[j + 1])
        return Fraction(int(inside))
    out = Fraction(0)
    if t[j + k] > t[j]:
        out += (x - t[j]) / (t[j + k] - t[j]) * _basis_exact(t, k - 1, j, x, last)
    if t[j + k + 1] > t[j + 1]:
        out += (t[j + k + 1] - x) / (t[j + k + 1] - t[j + 1]) * _basis_exact(
            t, k - 1, j + 1, x, last)
    return out


@pytest.mark.parametrize("k", [1, 2, 3])
def test_design_matrix_exact(backend, k):
    """Against the basis in exact rational arithmetic on dyadic knots with a double knot,
    at dyadic points including the knots: within (2.5 k + 1) eps64 (the float32 growth
    constant of design_matrix_bound, with float64 eps)."""
    t = np.r_[[0.0] * (k + 1), 0.125, 0.375, 0.375, 0.5, 0.8125, [1.0] * (k + 1)]
    n = t.size - k - 1
    x = np.r_[np.arange(0, 65) / 64.0, t[k : n + 1]]
    tf = [Fraction(v) for v in t]
    dense = design_matrix(x, t, k, backend=backend).toarray()
    exact = np.array([[float(_basis_exact(tf, k, j, Fraction(v), n - 1)) for j in range(n)]
                      for v in x])
    assert np.abs(dense - exact).max() <= (2.5 * k + 1) * 2.2e-16


def test_design_matrix_large_and_chunked(backend, monkeypatch):
    """Many points (every vector lane and the scalar tail) and several launches give scipy's
    matrix; neither the chunk size nor where the kernel writes (arrays of the result, pooled
    outputs, device buffers copied back) changes it."""
    t = _knots("unclamped", 3)
    rng = np.random.default_rng(5)
    x = rng.uniform(t[3], t[-4], size(100_003, 203))
    a = design_matrix(x, t, 3, backend=backend)
    _check_against_scipy(a, x, t, 3, False, np.float64)
    if backend == "opencl":
        rt = engine.Runtime(engine.get_runtime().device)
        rt.zero_copy = not rt.zero_copy
        others = [design_matrix(x, t, 3, chunk=37), design_matrix(x, t, 3, device=rt)]
        monkeypatch.setattr(ci, "_OWN_ROWS", False)
        others.append(design_matrix(x, t, 3))
        for b in others:
            np.testing.assert_array_equal(a.data, b.data)
            np.testing.assert_array_equal(a.indices, b.indices)
            np.testing.assert_array_equal(a.indptr, b.indptr)


@pytest.mark.parametrize("k", [9, 25])
def test_design_matrix_high_degree(backend, dtype, k):
    """Degrees above the kernel's unrolling limit (8), up to MAX_DEGREE."""
    t = np.r_[[0.0] * k, np.linspace(0, 1, 30), [1.0] * k]
    x = _points(t, k, size(300), dtype)
    _check_against_scipy(design_matrix(x, t, k, backend=backend), x, t, k, False, dtype)


def test_design_matrix_empty_and_shapes(backend, dtype):
    t = _knots("uniform", 3)
    a = design_matrix(np.zeros(0, dtype), t, 3, backend=backend)
    assert a.shape == (0, t.size - 4) and a.nnz == 0 and a.dtype == np.dtype(dtype)
    a = design_matrix([0.5], t, 3, backend=backend)  # list input -> float64
    assert a.shape == (1, t.size - 4) and a.dtype == np.float64


@pytest.mark.parametrize("ext", [False, True, "periodic"])
def test_design_matrix_scalar_x_is_one_row(backend, dtype, ext):
    """A scalar (0-d) x gives one row, as scipy's design_matrix (which makes x at least 1-D)."""
    t = _knots("repeated", 3)
    for xv in (0.3, float(t[5]), 1.0, 1.7):
        if ext is False and xv > 1.0:
            continue
        a = design_matrix(dtype(xv), t, 3, ext, backend=backend)
        b = SciBSpline.design_matrix(np.float64(dtype(xv)), t, 3, ext)
        assert a.shape == b.shape == (1, t.size - 4) and a.dtype == np.dtype(dtype)
        np.testing.assert_array_equal(a.indices, b.indices)
        np.testing.assert_array_equal(a.indptr, b.indptr)
        tol = 1e-15 if dtype == np.float64 else 1e-5
        np.testing.assert_allclose(a.data, b.data, rtol=0, atol=tol * np.abs(b.data).max())
    a = design_matrix(0.5, t, 3, backend=backend)  # a Python float
    assert a.shape == (1, t.size - 4) and a.dtype == np.float64


@pytest.mark.parametrize(
    "args, exc, match",
    [
        (([0.5], [0, 0, 1, 1], -1), ValueError, "k must be in"),
        (([0.5], [0, 0, 1, 1], 1.5), TypeError, "k must be an integer"),
        (([0.5], [0, 0, 1, 1], 26), ValueError, r"k must be in \[0, 25\]"),
        (([0.5], [0, 1, 0.5, 1], 1), ValueError, "non-decreasing"),
        (([0.5], [0, 0, 1], 1), ValueError, "at least 2k\\+2"),
        (([[0.5]], [0, 0, 1, 1], 1), ValueError, r"x must have 0 or 1 dimension.*\(1, 1\)"),
        (([np.nan], [0, 0, 1, 1], 1), ValueError, "x must be finite"),
        (([0.5], [0, 0, np.inf, np.inf], 1), ValueError, "t must be finite"),
        ((["a"], [0, 0, 1, 1], 1), TypeError, "x must hold real numbers"),
    ],
)
def test_design_matrix_bad_input(backend, args, exc, match):
    with pytest.raises(exc, match=match):
        design_matrix(*args, backend=backend)


def test_design_matrix_bad_options():
    t = [0, 0, 1, 1]
    with pytest.raises(ValueError, match="extrapolate must be True, False or 'periodic'"):
        design_matrix([0.5], t, 1, "wrap")
    with pytest.raises(TypeError, match="extrapolate must be True, False"):
        design_matrix([0.5], t, 1, None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="backend must be one of"):
        design_matrix([0.5], t, 1, backend="cuda")


def test_design_matrix_without_scipy(backend, monkeypatch):
    """scipy is optional: a clear ImportError naming the extra."""
    monkeypatch.setitem(sys.modules, "scipy.sparse", None)
    with pytest.raises(ImportError, match=r"clinterp\[bench\]"):
        design_matrix([0.5], [0, 0, 1, 1], 1, backend=backend)


def test_design_matrix_bound_values():
    assert design_matrix_bound(3, pairs=False) == 8.5
    assert design_matrix_bound(3, 0.0) == 11.5
    assert design_matrix_bound(3, 1e8) > design_matrix_bound(3, 1.0)


# ------------------------------------------------------------------------ make_interp_spline

X = np.r_[0.0, np.cumsum(np.random.default_rng(2).uniform(0.2, 1.0, 11))]


def _same_spline(ours, theirs, x_eval, backend, rtol=1e-12) -> None:
    """t identical, c to rtol (relative to max|c|), values to rtol on x_eval."""
    np.testing.assert_array_equal(ours.t, theirs.t)
    assert ours.k == theirs.k
    c_ref = np.asarray(theirs.c)
    assert ours.c.shape == c_ref.shape
    scale = max(1.0, float(np.abs(c_ref).max()))
    assert np.abs(ours.c - c_ref).max() <= rtol * scale
    got = ours(x_eval, backend=backend)
    want = theirs(x_eval)
    assert np.abs(got - want).max() <= rtol * scale


BCS = [
    (1, None), (2, None), (3, None), (4, None), (5, None), (3, "not-a-knot"), (5, "not-a-knot"),
    (3, "clamped"), (3, "natural"), (3, ([(1, 0.5)], [(2, -1.0)])), (2, ([(1, 0.0)], None)),
    (2, (None, [(2, 3.0)])), (5, ([(1, 1.0), (2, 0.0)], [(1, -2.0), (2, 0.5)])),
    (4, ([(1, 0.0)], [(1, 0.0), (3, 1.0)])), (3, ("clamped", "natural")),
]


@pytest.mark.parametrize("k, bc", BCS, ids=[f"k{k}-{bc}" for k, bc in BCS])
def test_make_interp_spline_matches_scipy(backend, k, bc):
    y = np.sin(X) + 0.1 * X
    ours = make_interp_spline(X, y, k, bc_type=bc)
    theirs = sci_make_interp_spline(X, y, k, bc_type=bc)
    xe = np.linspace(X[0], X[-1], size(257))
    _same_spline(ours, theirs, xe, backend)
    # the conditions themselves (independent of scipy)
    assert np.abs(ours(X, backend=backend) - y).max() <= 1e-12
    if isinstance(bc, tuple):
        for side, xe0 in zip(bc, (X[0], X[-1])):
            for nu, val in side if isinstance(side, list) else []:
                assert abs(ours(xe0, nu, backend=backend) - val) <= 1e-10


def test_make_interp_spline_vector_and_axis(backend):
    """Vector-valued y and axis != 0: scipy's c (interpolation axis first) and its values
    with the points moved to axis 0."""
    rng = np.random.default_rng(4)
    y = rng.normal(size=(X.size, 3))
    xe = np.linspace(X[0], X[-1], size(101))
    _same_spline(make_interp_spline(X, y), sci_make_interp_spline(X, y), xe, backend)
    y3 = rng.normal(size=(2, X.size, 3))
    for axis in (1, -2):
        ours = make_interp_spline(X, y3, 3, bc_type="natural", axis=axis)
        theirs = sci_make_interp_spline(X, y3, 3, bc_type="natural", axis=axis)
        np.testing.assert_array_equal(ours.t, theirs.t)
        assert ours.c.shape == (X.size + 2, 2, 3)  # natural: two boundary rows
        assert np.abs(ours.c - theirs.c).max() <= 1e-12 * np.abs(theirs.c).max()
        np.testing.assert_allclose(ours(xe, backend=backend), np.moveaxis(theirs(xe), 1, 0),
                                   rtol=0, atol=1e-12 * np.abs(theirs.c).max())
    # clamped with a vector-valued derivative, and a scalar broadcast to the value shape
    ours = make_interp_spline(X, y, 3, bc_type=([(1, [1.0, 2.0, 3.0])], [(2, 0.0)]))
    theirs = sci_make_interp_spline(X, y, 3, bc_type=([(1, [1.0, 2.0, 3.0])], [(2, [0.0] * 3)]))
    _same_spline(ours, theirs, xe, backend)


def test_make_interp_spline_given_knots(backend):
    """Knots passed in: scipy's not-a-knot vector and a clamped vector with boundary data."""
    y = np.cos(X)
    t = sci_make_interp_spline(X, y, 3).t
    xe = np.linspace(X[0], X[-1], size(99))
    _same_spline(make_interp_spline(X, y, 3, t=t), sci_make_interp_spline(X, y, 3, t=t), xe,
                 backend)
    t2 = np.r_[[X[0]] * 4, X[1:-1], [X[-1]] * 4]
    bc = ([(2, 0.0)], [(1, 0.0)])
    _same_spline(make_interp_spline(X, y, 3, t=t2, bc_type=bc),
                 sci_make_interp_spline(X, y, 3, t=t2, bc_type=bc), xe, backend)


@pytest.mark.parametrize("k", [2, 3, 4, 5])
@pytest.mark.parametrize("npts", [4, 12])
def test_make_interp_spline_periodic(backend, k, npts):
    """t identical, c to 1e-12 and values on the base interval, as scipy."""
    x = X[:npts]
    y = np.c_[np.sin(x), np.cos(x)]
    y[-1] = y[0]
    ours = make_interp_spline(x, y, k, bc_type="periodic")
    theirs = sci_make_interp_spline(x, y, k, bc_type="periodic")
    xe = np.linspace(x[0], x[-1], size(101))
    _same_spline(ours, theirs, xe, backend)
    assert np.abs(ours(x, backend=backend) - y).max() <= 1e-12


def test_make_interp_spline_periodic_extrapolation(backend):
    """Outside the base interval the periodic spline repeats, as scipy's."""
    x = X[:9]
    y = np.sin(x)
    y[-1] = y[0]
    ours = make_interp_spline(x, y, 3, bc_type="periodic")
    theirs = sci_make_interp_spline(x, y, 3, bc_type="periodic")
    assert ours.extrapolate == "periodic"
    period = x[-1] - x[0]
    xe = np.linspace(x[0] - 1.5 * period, x[-1] + 2.2 * period, size(301))
    np.testing.assert_allclose(ours(xe, backend=backend), theirs(xe), rtol=0, atol=1e-12)


def test_make_interp_spline_low_degrees(backend):
    """k=1: scipy's knots and c = y. k=0: knots x, c = y[:-1] (clinterp.BSpline rejects
    scipy's doubled last knot): scipy's function on [x[0], x[-1])."""
    y = X**2
    xe = np.linspace(X[0], X[-1], size(200))
    _same_spline(make_interp_spline(X, y, 1), sci_make_interp_spline(X, y, 1), xe, backend)
    s0 = make_interp_spline(X, y, 0)
    np.testing.assert_array_equal(s0.t, X)
    np.testing.assert_array_equal(s0.c, y[:-1])
    inside = xe[xe < X[-1]]
    np.testing.assert_array_equal(s0(inside, backend=backend),
                                  sci_make_interp_spline(X, y, 0)(inside))


def test_make_interp_spline_float32():
    """float32 y: solved in float64, c rounded once to float32."""
    y = np.sin(X).astype(np.float32)
    ours = make_interp_spline(X, y)
    theirs = sci_make_interp_spline(X, y.astype(np.float64))
    assert ours.c.dtype == np.float32
    c32 = theirs.c.astype(np.float32)
    assert (np.abs(ours.c - c32) <= np.spacing(np.abs(c32))).all()


@pytest.mark.parametrize("bc, k", [(None, 3), ("natural", 3), (None, 4), ("periodic", 3)])
def test_make_interp_spline_numpy_solvers(monkeypatch, bc, k):
    """Without scipy's solvers (the dense numpy fallback) the coefficients agree."""
    y = np.sin(X)
    if bc == "periodic":
        y[-1] = y[0]
    theirs = sci_make_interp_spline(X, y, k, bc_type=bc)
    monkeypatch.setattr(ci, "_FORCE_NUMPY_SOLVE", True)
    ours = make_interp_spline(X, y, k, bc_type=bc)
    assert np.abs(ours.c - theirs.c).max() <= 1e-12 * np.abs(theirs.c).max()
    monkeypatch.setattr(ci, "DENSE_LIMIT", 5)
    with pytest.raises(ImportError, match="Install scipy"):
        make_interp_spline(X, y, k, bc_type=bc)


def test_make_interp_spline_unchecked():
    """check_finite=False skips the checks of x, y and t (same spline for finite data); a NaN
    then reaches the solve and the NaN coefficients are refused by clinterp.BSpline (scipy
    would return them)."""
    y = np.sin(X)
    np.testing.assert_array_equal(make_interp_spline(X, y, check_finite=False).c,
                                  make_interp_spline(X, y).c)
    y[3] = np.nan
    with pytest.raises(ValueError, match="c must be finite"):
        make_interp_spline(X, y, check_finite=False)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"x": X[::-1]}, ValueError, "strictly increasing"),
        ({"x": np.r_[X[:3], X[2:]][:-1]}, ValueError, r"strictly increasing: x\[2\]"),
        ({"y": np.zeros(X.size - 1)}, ValueError, r"shapes of x \(12,\) and y \(11,\)"),
        ({"x": X[:3], "y": np.zeros(3)}, ValueError, "at least k\\+1 = 4 points"),
        ({"x": X[:4], "y": np.zeros(4), "k": 5}, ValueError, "at least k\\+1 = 6 points"),
        ({"x": np.r_[X[:-1], np.nan]}, ValueError, "x must be finite"),
        ({"y": np.r_[np.zeros(X.size - 1), np.inf]}, ValueError, "y must be finite"),
        ({"k": -1}, ValueError, "k must be in"),
        ({"k": 2.5}, TypeError, "k must be an integer"),
        ({"bc_type": "wrap"}, ValueError, "bc_type must be None"),
        ({"bc_type": 3}, ValueError, "bc_type must be None, a string or a pair"),
        ({"bc_type": ("clamped", "loose")}, ValueError, "unknown right boundary condition"),
        ({"bc_type": ([(1, 0.0)], None)}, ValueError, "number of boundary derivatives"),
        ({"bc_type": ([(4, 0.0)], [(1, 0.0)])}, ValueError, "derivative order of the left"),
        ({"bc_type": ([1.0], [(1, 0.0)])}, ValueError, "list of \\(order, value\\) pairs"),
        ({"bc_type": ([(1, [0.0, 1.0])], [(1, 0.0)])}, ValueError, "does not broadcast"),
        ({"bc_type": "periodic"}, ValueError, "y\\[0\\] == y\\[-1\\]"),
        ({"k": 1, "bc_type": "clamped"}, ValueError, "k=1 takes no boundary"),
        ({"k": 0, "bc_type": "natural"}, ValueError, "k=0 takes no t"),
        ({"axis": 1}, ValueError, "axis 1 is out of bounds for y of shape \\(12,\\)"),
        ({"axis": 0.0}, TypeError, "axis must be an integer"),
        ({"t": np.r_[[X[0]] * 4, X[2:-2], [X[-1]] * 3]}, ValueError, "need at least"),
        ({"t": np.r_[[X[1]] * 4, X[2:-2], [X[-1]] * 4]}, ValueError, "base interval"),
        ({"t": np.r_[[X[0]] * 4, X[3:-2][::-1], [X[-1]] * 4]}, ValueError, "non-decreasing"),
    ],
)
def test_make_interp_spline_bad_input(kwargs, exc, match):
    args = {"x": X, "y": np.sin(X), "k": 3}
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        make_interp_spline(**args)


def test_make_interp_spline_singular():
    """Knots violating Schoenberg-Whitney (no data site in a span): singular, LinAlgError."""
    x = np.linspace(0, 1, 8)
    t = np.r_[[0.0] * 4, 0.9, 0.92, 0.94, 0.96, [1.0] * 4]
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        make_interp_spline(x, np.sin(x), 3, t=t)
    with pytest.raises(ValueError, match="t cannot be given"):
        make_interp_spline(x, np.r_[np.sin(x[:-1]), 0.0], 3, t=t, bc_type="periodic")
