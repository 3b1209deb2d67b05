"""GridInterpolator methods "nearest" and "cubic", and fill values (issue 13).

Oracles:

- ``scipy.interpolate.RegularGridInterpolator`` on the same (rounded) inputs: ``method="nearest"``
  (compared bitwise, ties and half-way points included) and ``method="cubic"`` with the exact
  solver ``solver=scipy.sparse.linalg.spsolve`` (scipy's default, ``gcrotmk``, is iterative and
  only accurate to about 1e-4 on some grids); ``bounds_error=False, fill_value=...`` for the
  outside rules, and scipy at clipped points for ``"clamp"``.
- Per-axis ``scipy.interpolate.make_interp_spline(k=3)`` (LAPACK's banded solve) for the cubic
  coefficients; cubic polynomials, which a not-a-knot cubic reproduces exactly.
- Exact rational arithmetic (fractions) for the half-way test of "nearest", to show that the
  tests tell scipy's floating-point rule from the exact midpoint rule.

float64 must agree to 1e-12 relative to ``max|c|`` (the spline's coefficients; = max|values|
for linear and nearest). float32 bounds (cubic): the float64 solve's coefficients rounded to
float32 cost ``eps/2 max|c|``, the float32 evaluation ``GROWTH["tensor_bspline"](N, 3N, rho)
eps max|c|`` (:mod:`clinterp.bounds`), scaled by the bases' growth outside the box (the
largest ``prod_a sum_j |N_j(x_a)|`` over the points); nearest is exact in both dtypes.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from _tol import EPS, GROWTH
from conftest import size
from scipy.interpolate import RegularGridInterpolator, make_interp_spline
from scipy.sparse.linalg import spsolve

from clinterp import GridInterpolator, OutsideDomainError
from clinterp.grid import (
    _prepare,
    _run,
    grid_cubic_cl,
    grid_evaluate_cl,
    grid_interpolate_cl,
    grid_nearest_cl,
)
from clinterp.reference.bspline import bspline_basis
from clinterp.reference.linear import (
    check_grid,
    grid_cubic,
    grid_cubic_spline,
    grid_evaluate,
    grid_nearest,
    not_a_knot_solve,
)

pytestmark = pytest.mark.kernel

VSHAPES = {"scalar": (), "vec3": (3,), "mat22": (2, 2)}
LENS = (6, 5, 7, 4)


def make_axes(ndim: int, rng: np.random.Generator, lens: tuple[int, ...] = LENS) -> list:
    """Even k uniform, odd k non-uniform (gaps 0.5..1.5: a well-conditioned cubic solve)."""
    axes = []
    for k in range(ndim):
        n = lens[k]
        if k % 2 == 0:
            axes.append(np.linspace(-1.0 + k, 2.0 + k, n))
        else:
            axes.append(np.cumsum(rng.uniform(0.5, 1.5, n)) - 1.0)
    return axes


def special_coords(a: np.ndarray, dtype: type) -> np.ndarray:
    """Nodes, half-way points (in ``dtype``) and their neighbours one ulp either side."""
    a = a.astype(dtype)
    a64 = a.astype(np.float64)
    mid = ((a64[:-1] + a64[1:]) / 2).astype(dtype)
    inf = np.array(np.inf, dtype=dtype)
    return np.concatenate([a, mid, np.nextafter(mid, inf), np.nextafter(mid, -inf)])


def make_points(axes: list, m: int, rng: np.random.Generator, dtype: type,
                pad: float = 0.3) -> np.ndarray:
    """Random points in the box padded by ``pad`` per side; half of the coordinates are nodes,
    half-way points or one ulp from them."""
    ndim = len(axes)
    lo = np.array([a[0] for a in axes])
    hi = np.array([a[-1] for a in axes])
    span = hi - lo
    x = (lo - pad * span + rng.random((m, ndim)) * (1 + 2 * pad) * span).astype(dtype)
    for k in range(ndim):
        on = rng.random(m) < 0.5
        x[:, k] = np.where(on, rng.choice(special_coords(axes[k], dtype), m), x[:, k])
    return x


def rounded(axes: list, values: np.ndarray, x: np.ndarray, dtype: type) -> tuple:
    """Inputs in ``dtype`` and the same numbers in float64 for the oracle."""
    ax = [a.astype(dtype) for a in axes]
    v = values.astype(dtype)
    xx = x.astype(dtype)
    return (ax, v, xx, [a.astype(np.float64) for a in ax], v.astype(np.float64),
            xx.astype(np.float64))


def scipy_oracle(ax64: list, v64: np.ndarray, x64: np.ndarray, method: str, outside: str,
                 fill: float | None = None) -> np.ndarray:
    """scipy's RegularGridInterpolator under each rule (cubic with the exact solver)."""
    kw = {"solver": spsolve} if method == "cubic" else {}
    if outside == "clamp":
        lo = np.array([a[0] for a in ax64])
        hi = np.array([a[-1] for a in ax64])
        return RegularGridInterpolator(ax64, v64, method=method, **kw)(np.clip(x64, lo, hi))
    if outside == "raise":
        return RegularGridInterpolator(ax64, v64, method=method, **kw)(x64)
    fv = {"extrapolate": None, "nan": np.nan, "fill": fill}[outside]
    return RegularGridInterpolator(ax64, v64, method=method, bounds_error=False,
                                   fill_value=fv, **kw)(x64)


def outside_of(ax64: list, x64: np.ndarray) -> np.ndarray:
    """Which points lie outside the grid box (any coordinate)."""
    out = np.zeros(x64.shape[0], bool)
    for k, a in enumerate(ax64):
        out |= (x64[:, k] < a[0]) | (x64[:, k] > a[-1])
    return out


def per_axis_coefficients(ax64: list, v64: np.ndarray) -> np.ndarray:
    """The cubic not-a-knot coefficients by scipy's make_interp_spline along each axis."""
    c = v64
    for k, a in enumerate(ax64):
        c = np.moveaxis(make_interp_spline(a, np.moveaxis(c, k, 0), k=3).c, 0, k)
    return c


def basis_growth(ax64: list, x64: np.ndarray) -> tuple[float, float]:
    """(max over points of prod_a sum_j |N_j(x_a)|, the largest rho) for the cubic bound."""
    from clinterp.reference.linear import not_a_knot_knots

    growth = np.ones(x64.shape[0])
    rho = 1.0
    for k, a in enumerate(ax64):
        b = bspline_basis(not_a_knot_knots(a), 3, x64[:, k])
        growth *= np.abs(b).sum(axis=1)
        dist = np.maximum(np.maximum(a[0] - x64[:, k], x64[:, k] - a[-1]), 0.0)
        rho = max(rho, 1.0 + float(dist.max(initial=0.0)) / float(np.diff(a).min()))
    return float(growth.max(initial=1.0)), rho


def check_cubic(got: np.ndarray, expected: np.ndarray, dtype: type, cmax: float, ndim: int,
                growth: float = 1.0, rho: float = 1.0) -> float:
    """Assert the module docstring's bounds; returns the error relative to max|c| * growth."""
    assert got.dtype == np.dtype(dtype)
    g, e = got.astype(np.float64), np.asarray(expected, dtype=np.float64)
    assert g.shape == e.shape
    assert np.array_equal(np.isnan(g), np.isnan(e))
    ok = np.isfinite(e)
    assert np.array_equal(g[~ok], e[~ok], equal_nan=True)  # fills / NaN exactly
    scale = cmax * growth
    if np.dtype(dtype) == np.float64:
        tol = 1e-12 * scale
    else:
        tol = (GROWTH["tensor_bspline"](ndim=ndim, ksum=3 * ndim, ratio=rho) + 0.5) * EPS[
            np.dtype(np.float32)] * scale
    err = float(np.max(np.abs(g[ok] - e[ok]), initial=0.0))
    assert err <= tol, f"max error {err:.3e} > {tol:.3e}"
    return err / scale


# ------------------------------------------------------------------ nearest


# every N with a value shape, each outside rule (a subset of the product: each distinct
# (N, value size, rule, fill) compiles its own program)
NEAREST_CASES = [
    (1, "scalar", "extrapolate", None), (1, "vec3", "fill", -2.5),
    (2, "vec3", "nan", None), (2, "scalar", "clamp", None),
    (3, "mat22", "fill", np.inf), (3, "scalar", "extrapolate", None),
    (4, "scalar", "fill", np.nan), (4, "vec3", "raise", None),
]


@pytest.mark.parametrize(("ndim", "vname", "outside", "fill"), NEAREST_CASES)
def test_nearest_bitwise_scipy(backend: str, dtype: type, ndim: int, vname: str, outside: str,
                               fill: float | None) -> None:
    rng = np.random.default_rng(10 * ndim + len(vname))
    axes = make_axes(ndim, rng)
    values = rng.normal(size=tuple(a.size for a in axes) + VSHAPES[vname])
    x = make_points(axes, size(400), rng, dtype, pad=0.0 if outside == "raise" else 0.3)
    ax, v, xx, ax64, v64, x64 = rounded(axes, values, x, dtype)
    oracle = scipy_oracle(ax64, v64, x64, "nearest", outside, fill).astype(dtype)
    f = GridInterpolator(ax, v, "nearest", outside=None if outside == "fill" else outside,
                         fill_value=fill, backend=backend)
    got = f(xx)
    assert got.dtype == np.dtype(dtype) and got.shape == (x.shape[0], *VSHAPES[vname])
    assert np.array_equal(got, oracle, equal_nan=True)
    if outside in ("nan", "fill"):  # the sample has points outside and inside
        assert 0 < np.count_nonzero(outside_of(ax64, x64)) < x.shape[0]


@pytest.mark.parametrize("dt", [np.float64, np.float32])
def test_nearest_half_way_rule_is_scipys_not_the_exact_midpoint(backend: str, dt: type) -> None:
    # scipy takes node i when fl(fl(x - a_i) / fl(a_{i+1} - a_i)) <= 0.5 (in float64, float32
    # inputs converted first). Near the half-way points this differs, for float64, from the
    # exact rule x - a_i <= (a_{i+1} - a_i) / 2 (for float32 inputs the float64 test is
    # exact) and, for float32, from the same test in float32 arithmetic: the sample below
    # contains such points (so this test can fail) and the result must be scipy's on each.
    rng = np.random.default_rng(0)
    # nodes of mixed magnitudes, so that x - a_i and a_{i+1} - a_i round
    a = np.unique(np.concatenate([rng.uniform(-3.0, 7.0, 20),
                                  10.0 ** rng.uniform(-3, 3, 20)]).astype(dt))
    a64 = a.astype(np.float64)
    mid = ((a64[:-1] + a64[1:]) / 2).astype(dt)
    inf = np.array(np.inf, dtype=dt)
    x = np.concatenate([mid, np.nextafter(mid, inf), np.nextafter(mid, -inf),
                        np.nextafter(np.nextafter(mid, inf), inf)]).astype(dt)
    values = np.arange(a.size, dtype=dt)
    oracle = RegularGridInterpolator([a64], values.astype(np.float64), method="nearest")(
        x.astype(np.float64)[:, None]).astype(dt)
    got = GridInterpolator([a], values, "nearest", backend=backend)(x[:, None])
    assert np.array_equal(got, oracle)
    i = np.clip(np.searchsorted(a64, x.astype(np.float64), side="right") - 1, 0, a.size - 2)
    exact = np.array([
        ii if 2 * (Fraction(float(xv)) - Fraction(float(a64[ii])))
        <= Fraction(float(a64[ii + 1])) - Fraction(float(a64[ii])) else ii + 1
        for xv, ii in zip(x, i)])
    if dt == np.float64:  # the exact rational rule disagrees with scipy somewhere here
        assert (exact != oracle.astype(int)).any()
    else:  # float32 inputs: scipy's float64 test is the exact rule; float32 arithmetic is not
        assert np.array_equal(exact, oracle.astype(int))
        y32 = (x - a[i]) / (a[i + 1] - a[i])
        naive = np.where(y32 <= np.float32(0.5), i, i + 1)
        assert (naive != oracle.astype(int)).any()


def test_nearest_ties_on_a_dyadic_grid(backend: str, dtype: type) -> None:
    # exact half-way points: the lower node (scipy's ``y <= 0.5``); one ulp above: the upper
    a = np.array([0.0, 1.0, 2.0, 4.0, 8.0], dtype=dtype)
    v = np.array([10.0, 11.0, 12.0, 13.0, 14.0], dtype=dtype)
    x = np.array([0.5, 1.5, 3.0, 6.0, -1.0, 9.0, 0.0, 8.0], dtype=dtype)
    up = np.nextafter(x[:4], np.array(np.inf, dtype=dtype))
    f = GridInterpolator([a], v, "nearest", outside="extrapolate", backend=backend)
    assert np.array_equal(f(x[:, None]), np.array([10, 11, 12, 13, 10, 14, 10, 14], dtype))
    assert np.array_equal(f(up[:, None]), np.array([11, 12, 13, 14], dtype))


def test_nearest_binary_search_path_equals_uniform_path(dtype: type) -> None:
    rng = np.random.default_rng(13)
    axes = [np.linspace(0, 1, 17), np.linspace(-3, 5, 9), np.linspace(2, 3, 2)]
    values = rng.normal(size=(17, 9, 2, 2))
    x = make_points(axes, size(2000), rng, dtype, pad=0.5)
    ax, v = check_grid(axes, values, np.dtype(dtype))
    fast, slow = _prepare(ax, v), _prepare(ax, v, search="binary")
    assert fast.uni_mask == 0b111 and slow.uni_mask == 0
    for rule in ("extrapolate", "nan"):
        a_ = _run(fast, x, rule, method="nearest")
        b_ = _run(slow, x, rule, method="nearest")
        assert np.array_equal(a_, b_, equal_nan=True)


# ------------------------------------------------------------------ cubic

CUBIC_CASES = [
    (1, "scalar", "extrapolate", None), (1, "vec3", "fill", 7.0),
    (2, "vec3", "nan", None), (2, "scalar", "clamp", None),
    (3, "scalar", "fill", -np.inf), (3, "mat22", "extrapolate", None),
    (4, "scalar", "nan", None), (4, "vec3", "raise", None),
]


@pytest.mark.parametrize(("ndim", "vname", "outside", "fill"), CUBIC_CASES)
def test_cubic_vs_scipy_exact_solver(backend: str, dtype: type, ndim: int, vname: str,
                                     outside: str, fill: float | None) -> None:
    rng = np.random.default_rng(20 * ndim + len(vname))
    axes = make_axes(ndim, rng)
    values = rng.normal(size=tuple(a.size for a in axes) + VSHAPES[vname])
    m = size(300, 40) if ndim == 4 else size(300)  # scipy's NdBSpline is slow in 4-D
    x = make_points(axes, m, rng, dtype, pad=0.0 if outside == "raise" else 0.2)
    ax, v, xx, ax64, v64, x64 = rounded(axes, values, x, dtype)
    oracle = scipy_oracle(ax64, v64, x64, "cubic", outside, fill)
    f = GridInterpolator(ax, v, "cubic", outside=None if outside == "fill" else outside,
                         fill_value=fill, backend=backend)
    got = f(xx)
    assert got.shape == (x.shape[0], *VSHAPES[vname])
    cmax = float(np.abs(per_axis_coefficients(ax64, v64)).max())
    growth, rho = basis_growth(ax64, x64) if outside == "extrapolate" else (1.0, 1.0)
    check_cubic(got, oracle, dtype, cmax, ndim, growth, rho)
    if outside in ("nan", "fill"):  # the sample has points outside and inside
        assert 0 < np.count_nonzero(outside_of(ax64, x64)) < x.shape[0]


def test_cubic_coefficients_match_per_axis_make_interp_spline() -> None:
    rng = np.random.default_rng(5)
    for lens in [(4,), (5, 4), (9, 6, 4), (4, 5, 6, 7), (200,)]:
        axes = [np.cumsum(rng.uniform(0.1, 2.0, n)) for n in lens]  # wide gap ratios
        values = rng.normal(size=(*lens, 2))
        t, c = grid_cubic_spline(axes, values)
        ref = per_axis_coefficients(axes, values)
        assert np.max(np.abs(c - ref)) <= 1e-13 * np.abs(ref).max(), lens
        for k, a in enumerate(axes):
            s = make_interp_spline(a, np.zeros(a.size), k=3)
            assert np.array_equal(t[k], s.t)
    # the banded elimination against a dense solve of the same collocation matrix
    a = np.cumsum(rng.uniform(0.05, 3.0, 30))
    y = rng.normal(size=(30, 4))
    t1, c1 = not_a_knot_solve(a, y)
    dense = bspline_basis(t1, 3, a)
    np.testing.assert_allclose(dense @ c1, y, rtol=0, atol=1e-13 * np.abs(c1).max())
    np.testing.assert_allclose(c1, np.linalg.solve(dense, y), rtol=0,
                               atol=1e-13 * np.abs(c1).max())


def test_cubic_reproduces_tensor_cubics(backend: str) -> None:
    # a not-a-knot cubic interpolant of a cubic polynomial is that polynomial, also outside
    # (float64: the float32 bound is checked against scipy's spline of the rounded inputs)
    rng = np.random.default_rng(8)
    axes = [np.cumsum(rng.uniform(0.5, 1.5, n)) - 2.0 for n in (5, 4, 6)]
    coef = rng.normal(size=(4, 4, 4))

    def poly(p: np.ndarray) -> np.ndarray:
        pw = [np.stack([p[..., k] ** e for e in range(4)], -1) for k in range(3)]
        return np.einsum("...i,...j,...k,ijk->...", *pw, coef)

    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    values = poly(mesh)
    x = make_points(axes, size(300), rng, np.float64, pad=0.1)
    got = GridInterpolator(axes, values, "cubic", outside="extrapolate", backend=backend)(x)
    cmax = float(np.abs(per_axis_coefficients(axes, values)).max())
    growth, _ = basis_growth(axes, x)
    assert growth > 1.0  # some points outside: the end pieces extend the polynomial too
    assert np.max(np.abs(got - poly(x))) <= 1e-12 * cmax * growth


# ------------------------------------------------------------------ every method


@pytest.mark.parametrize("method", ["linear", "nearest", "cubic"])
def test_nodes_reproduced(backend: str, dtype: type, method: str) -> None:
    rng = np.random.default_rng(3)
    axes = [a.astype(dtype) for a in make_axes(3, rng)]
    values = rng.normal(size=(*[a.size for a in axes], 3)).astype(dtype)
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    got = GridInterpolator(axes, values, method, backend=backend)(nodes)
    if method == "cubic":  # solved coefficients: the nodes within the cubic bound
        cmax = float(np.abs(per_axis_coefficients([a.astype(float) for a in axes],
                                                  values.astype(float))).max())
        check_cubic(got, values, dtype, cmax, 3)
    else:
        assert np.array_equal(got, values)


FILLS = [0.0, -3.25, 1e300, np.inf, -np.inf, np.nan, 7, np.float32(2.5)]


@pytest.mark.parametrize("method", ["linear", "nearest", "cubic"])
def test_fill_values_like_scipy(backend: str, dtype: type, method: str) -> None:
    rng = np.random.default_rng(4)
    axes = make_axes(2, rng)
    values = rng.normal(size=(6, 5, 2))
    x = make_points(axes, size(200), rng, dtype, pad=0.3)
    ax, v, xx, ax64, v64, x64 = rounded(axes, values, x, dtype)
    f = GridInterpolator(ax, v, method, backend=backend)  # default outside="raise"
    inside = RegularGridInterpolator(ax64, v64, method=method, bounds_error=False,
                                     fill_value=None,
                                     **({"solver": spsolve} if method == "cubic" else {}))(x64)
    out = outside_of(ax64, x64)
    assert 0 < out.sum() < out.size
    vmax = float(np.abs(v64).max())
    for fill in FILLS:
        got, count = f(xx, fill_value=fill, return_outside=True)
        assert count == int(out.sum())
        with np.errstate(over="ignore"):
            want_fill = np.asarray(fill, dtype=np.float64).astype(dtype)
        # outside: the fill rounded to the dtype, bit for bit (1e300 is inf in float32)
        assert np.array_equal(got[out], np.broadcast_to(want_fill, got[out].shape),
                              equal_nan=True)
        assert got.dtype == np.dtype(dtype)
        if method == "nearest":
            assert np.array_equal(got[~out], inside[~out].astype(dtype))
        elif method == "linear":  # tests/test_grid.py's bounds (T = 1 inside)
            tol = (1e-12 if dtype == np.float64
                   else GROWTH["grid_linear"](ndim=2) * EPS[np.dtype(np.float32)])
            assert np.max(np.abs(got[~out] - inside[~out])) <= tol * vmax
    # scipy with the same number gives the same array (bounds_error=False, fill_value=fill)
    oracle = scipy_oracle(ax64, v64, x64, method, "fill", -3.25)
    got = GridInterpolator(ax, v, method, fill_value=-3.25, backend=backend)(xx)
    assert np.array_equal(got[out], oracle[out].astype(dtype))


@pytest.mark.parametrize("method", ["linear", "nearest", "cubic"])
def test_raise_and_counts(backend: str, method: str) -> None:
    rng = np.random.default_rng(6)
    axes = make_axes(3, rng)
    values = rng.normal(size=tuple(a.size for a in axes))
    x = make_points(axes, 50, rng, np.float64, pad=0.0)
    f = GridInterpolator(axes, values, method, backend=backend)
    oracle = scipy_oracle(axes, values, x, method, "raise")
    got = f(x)
    if method == "cubic":
        check_cubic(got, oracle, np.float64,
                    float(np.abs(per_axis_coefficients(axes, values)).max()), 3)
    else:
        assert np.max(np.abs(got - oracle)) <= 1e-12 * np.abs(values).max()
    bad = x.copy()
    bad[[7, 20, 21], 1] = axes[1][-1] + 0.5
    bad[30, 2] = axes[2][0] - 1e-9
    with pytest.raises(ValueError, match="out of bounds"):
        scipy_oracle(axes, values, bad, method, "raise")
    with pytest.raises(OutsideDomainError, match=r"4 of 50 points lie outside .* index 7"):
        f(bad)
    res, count = f(bad, outside="nan", return_outside=True)
    assert count == 4 and np.isnan(res).sum() == 4


def test_method_override_and_cache(backend: str, dtype: type) -> None:
    rng = np.random.default_rng(7)
    axes = [a.astype(dtype) for a in make_axes(2, rng)]
    values = rng.normal(size=(6, 5)).astype(dtype)
    x = make_points(axes, 100, rng, dtype, pad=0.0)
    f = GridInterpolator(axes, values, backend=backend)
    for method in ("nearest", "cubic", "linear"):
        own = GridInterpolator(axes, values, method, backend=backend)(x)
        assert np.array_equal(f(x, method), own)
        assert np.array_equal(f(x, method=method), own)
    # the coefficients are solved once per dtype
    cached = f._cubic[np.dtype(dtype)]
    f(x, "cubic")
    assert f._cubic[np.dtype(dtype)] is cached
    if dtype == np.float32:
        f(x.astype(np.float64), "cubic")
        assert set(f._cubic) == {np.dtype(np.float32), np.dtype(np.float64)}
        assert f._cubic[np.dtype(np.float64)].c.dtype == np.float64
        assert cached.c.dtype == np.float32


def test_outside_and_fill_resolution(backend: str) -> None:
    axes = [np.arange(4.0), np.arange(5.0)]
    values = np.arange(20.0).reshape(4, 5)
    x = np.array([[1.5, 2.0], [9.0, 1.0]])
    f = GridInterpolator(axes, values, backend=backend)
    assert (f.outside, f.fill_value) == ("raise", None)
    g = GridInterpolator(axes, values, fill_value=-1)  # a fill value alone selects "fill"
    assert (g.outside, g.fill_value) == ("fill", -1.0)
    assert "fill_value=-1.0" in repr(g)
    assert GridInterpolator(axes, values, outside="fill", fill_value=2).outside == "fill"
    np.testing.assert_array_equal(g(x, backend=backend), [9.5, -1.0])
    np.testing.assert_array_equal(f(x, fill_value=5.0), [9.5, 5.0])  # per call
    np.testing.assert_array_equal(g(x, outside="nan", backend=backend), [9.5, np.nan])
    np.testing.assert_array_equal(g(x, outside="fill", backend=backend), [9.5, -1.0])
    np.testing.assert_array_equal(g(x, outside="clamp", backend=backend), [9.5, 16.0])
    np.testing.assert_array_equal(g(x, outside="fill", fill_value=3, backend=backend),
                                  [9.5, 3.0])


# ------------------------------------------------------------------ twins, chunks


def test_kernel_twins_agree_with_references(dtype: type) -> None:
    rng = np.random.default_rng(9)
    axes = make_axes(3, rng, lens=(5, 4, 6))
    values = rng.normal(size=(5, 4, 6, 2)).astype(dtype)
    x = make_points(axes, size(300), rng, dtype, pad=0.2)
    for rule, fill in [("extrapolate", None), ("fill", 1.5), ("clamp", None)]:
        a = grid_nearest(axes, values, x, rule, fill)
        assert np.array_equal(grid_nearest_cl(axes, values, x, rule, fill), a)
        assert np.array_equal(grid_evaluate_cl(axes, values, x, "nearest", rule, fill), a)
        assert np.array_equal(grid_evaluate(axes, values, x, "nearest", rule, fill), a)
        c_ref = grid_cubic(axes, values, x, rule, fill)
        c_cl = grid_cubic_cl(axes, values, x, rule, fill)
        assert np.array_equal(np.isfinite(c_ref), np.isfinite(c_cl))
        assert np.array_equal(grid_evaluate(axes, values, x, "cubic", rule, fill), c_ref)
        cmax = float(np.abs(grid_cubic_spline(axes, values.astype(np.float64))[1]).max())
        growth, rho = (basis_growth(axes, x.astype(np.float64)) if rule == "extrapolate"
                       else (1.0, 1.0))
        # both within the bound of the float64 spline, so within twice the bound of each other
        check_cubic(c_cl, c_ref, dtype, 2 * cmax, 3, growth, rho)
    lin = grid_evaluate(axes, values, x, "linear", "fill", 1.5)
    lin_cl = grid_evaluate_cl(axes, values, x, "linear", "fill", 1.5)
    # inside points (T = 1): each within the "grid_linear" bound of the exact value
    tol = 2 * GROWTH["grid_linear"](ndim=3) * EPS[np.dtype(dtype)] * float(np.abs(values).max())
    np.testing.assert_allclose(lin_cl, lin, rtol=0, atol=tol)
    assert np.array_equal(lin == 1.5, lin_cl == 1.5)


@pytest.mark.parametrize("method", ["nearest", "cubic"])
def test_chunks_do_not_change_results(method: str) -> None:
    rng = np.random.default_rng(11)
    axes = make_axes(2, rng)
    values = rng.normal(size=(6, 5, 3))
    x = make_points(axes, size(500), rng, np.float64, pad=0.1)
    st: dict = {}
    whole = grid_evaluate_cl(axes, values, x, method, "extrapolate")
    parts = grid_evaluate_cl(axes, values, x, method, "extrapolate", chunk=97, stats=st)
    assert np.array_equal(whole, parts)
    assert st["chunks"] == -(-x.shape[0] // 97)


def test_empty_inputs(backend: str) -> None:
    axes = [np.arange(4.0), np.arange(5.0)]
    for method in ("nearest", "cubic"):
        f = GridInterpolator(axes, np.zeros((4, 5, 2)), method, backend=backend)
        assert f(np.zeros((0, 2))).shape == (0, 2)
        g = GridInterpolator(axes, np.zeros((4, 5, 0)), method, backend=backend)
        assert g(np.zeros((3, 2))).shape == (3, 0)
        assert f([1.0, 2.0]).shape == (2,)


# ------------------------------------------------------------------ bad arguments


def test_bad_method_and_fill_arguments(backend: str) -> None:
    axes = [np.arange(4.0), np.arange(5.0)]
    v = np.zeros((4, 5))
    with pytest.raises(ValueError, match=r"method must be one of \('linear', 'nearest', "
                                         r"'cubic'\), got 'quintic'"):
        GridInterpolator(axes, v, "quintic")
    f = GridInterpolator(axes, v, backend=backend)
    with pytest.raises(ValueError, match=r"method must be one of .* got 'spline'"):
        f(np.zeros((1, 2)), "spline")
    with pytest.raises(ValueError, match="conflicts with outside='nan'"):
        GridInterpolator(axes, v, outside="nan", fill_value=1.0)
    with pytest.raises(ValueError, match="conflicts with outside='extrapolate'"):
        f(np.zeros((1, 2)), outside="extrapolate", fill_value=0.0)
    with pytest.raises(ValueError, match="outside='fill' needs a fill_value"):
        GridInterpolator(axes, v, outside="fill")
    with pytest.raises(ValueError, match="outside='fill' needs a fill_value"):
        f(np.zeros((1, 2)), outside="fill")
    with pytest.raises(ValueError, match="outside must be one of"):
        GridInterpolator(axes, v, outside="wrap")
    for bad in ("1.0", True, [1.0, 2.0], 1j, np.array([1.0, 2.0])):
        with pytest.raises(TypeError, match="fill_value must be a real number"):
            GridInterpolator(axes, v, fill_value=bad)
    with pytest.raises(TypeError, match="fill_value must be a real number"):
        f(np.zeros((1, 2)), fill_value="x")


def test_cubic_needs_four_nodes_per_axis(backend: str) -> None:
    axes = [np.arange(4.0), np.arange(3.0)]
    v = np.zeros((4, 3))
    with pytest.raises(ValueError, match="points in dimension 1"):  # scipy's rule
        RegularGridInterpolator(axes, v, method="cubic")
    with pytest.raises(ValueError, match=r"method='cubic' needs at least 4 nodes per axis "
                                         r".*got 3 nodes on axes\[1\]"):
        GridInterpolator(axes, v, "cubic", backend=backend)
    f = GridInterpolator(axes, v, backend=backend)  # linear is fine with 3 nodes
    with pytest.raises(ValueError, match=r"got 3 nodes on axes\[1\]"):
        f(np.zeros((1, 2)), "cubic")
    with pytest.raises(ValueError, match=r"got 3 nodes on axes\[1\]"):
        grid_cubic(axes, v, np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"got 3 nodes on axes\[1\]"):
        grid_cubic_cl(axes, v, np.zeros((1, 2)))


def test_twins_validate_like_references() -> None:
    axes = [np.arange(4.0)]
    for fn in (grid_nearest, grid_nearest_cl, grid_cubic, grid_cubic_cl):
        with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 1\)"):
            fn(axes, np.zeros(4), np.zeros(5))
        with pytest.raises(OutsideDomainError):
            fn(axes, np.zeros(4), [[4.5]])
        with pytest.raises(ValueError, match="outside='fill' needs a fill_value"):
            fn(axes, np.zeros(4), [[1.0]], "fill")
        with pytest.raises(ValueError, match="conflicts with outside='raise'"):
            fn(axes, np.zeros(4), [[1.0]], "raise", 2.0)
    with pytest.raises(ValueError, match="method must be one of"):
        grid_evaluate_cl(axes, np.zeros(4), [[1.0]], "cubicc")
    with pytest.raises(ValueError, match="method must be one of"):
        grid_evaluate(axes, np.zeros(4), [[1.0]], "cubicc")
    with pytest.raises(ValueError, match="outside must be one of"):
        grid_interpolate_cl(axes, np.zeros(4), [[1.0]], outside="fill")


# ------------------------------------------------------------------ audit (issue 13)


@pytest.mark.parametrize("method", ["linear", "nearest", "cubic"])
def test_descending_axes_like_scipy(backend: str, dtype: type, method: str) -> None:
    """scipy accepts strictly decreasing axes (it reverses them and the values): so do
    GridInterpolator and the functions. The results are bitwise those on the reversed
    (ascending) grid, ``.grid`` is ascending, and they match scipy on the descending grid
    (nearest bitwise, ties included; linear and cubic to the module's bounds)."""
    rng = np.random.default_rng(21)
    axes = make_axes(3, rng, lens=(6, 5, 4))
    values = rng.normal(size=(6, 5, 4, 2)).astype(dtype)
    x = make_points(axes, size(200), rng, dtype, pad=0.0)
    desc = [axes[0][::-1], axes[1], axes[2][::-1]]
    vdesc = values[::-1, :, ::-1]
    f = GridInterpolator(desc, vdesc, method, backend=backend)
    asc = GridInterpolator(axes, values, method, backend=backend)
    got = f(x)
    assert np.array_equal(got, asc(x))
    assert all(np.array_equal(g, a)
               for g, a in zip(f.grid, axes, strict=True))
    fn = grid_evaluate if backend == "numpy" else grid_evaluate_cl
    assert np.array_equal(fn(desc, vdesc, x, method), got)
    *_, ax64, v64, x64 = rounded(desc, vdesc, x, dtype)
    oracle = scipy_oracle(ax64, v64, x64, method, "raise")
    if method == "nearest":
        assert np.array_equal(got, oracle.astype(dtype))
    elif method == "cubic":
        asc64 = [a.astype(dtype).astype(np.float64) for a in axes]
        cmax = float(np.abs(grid_cubic_spline(asc64, values.astype(np.float64))[1]).max())
        check_cubic(got, oracle, dtype, cmax, 3)
    else:
        tol = GROWTH["grid_linear"](ndim=3) * EPS[np.dtype(dtype)] * float(np.abs(v64).max())
        np.testing.assert_allclose(got, oracle, rtol=0, atol=max(tol, 1e-15))
    # a reversed axis with a tie is still refused, naming the axis and the pair
    with pytest.raises(ValueError, match=r"axes\[0\] must be strictly monotonic .*"
                                         r"axes\[0\]\[1\]=1.0 <= axes\[0\]\[2\]=1.0"):
        GridInterpolator([np.array([2.0, 1.0, 1.0]), np.arange(4.0)], np.zeros((3, 4)))
    with pytest.raises(ValueError, match=r"axes\[0\] is not strictly decreasing in float32: "
                                         r"axes\[0\]\[1\] and axes\[0\]\[2\] round"):
        GridInterpolator([np.array([2.0, 1.0 + 1e-12, 1.0, 0.0])], np.zeros(4, np.float32))


@pytest.mark.parametrize("method", ["linear", "nearest", "cubic"])
def test_tuple_of_coordinate_arrays_like_scipy(backend: str, method: str) -> None:
    """scipy's ``interp((X, Y))``: a tuple of N coordinate arrays (broadcast together, e.g. a
    meshgrid) is the points ``stack(..., axis=-1)``, result of their broadcast shape. Before,
    the tuple was read as an array of points: an error, or (when the last axis of X happened
    to have length N) silently other points."""
    rng = np.random.default_rng(23)
    axes = make_axes(2, rng, lens=(6, 5))
    values = rng.normal(size=(6, 5, 3))
    f = GridInterpolator(axes, values, method, backend=backend)
    kw = {"solver": spsolve} if method == "cubic" else {}
    sp = RegularGridInterpolator(axes, values, method=method, **kw)
    for shape in ((4, 7), (6, 2), (2,)):  # (6, 2): last axis N = 2, the silent case
        X, Y = np.meshgrid(np.linspace(axes[0][0], axes[0][-1], shape[0]),
                           np.linspace(axes[1][0], axes[1][-1], shape[-1]), indexing="ij")
        X, Y = X[..., :shape[-1]], Y[..., :shape[-1]]
        if len(shape) == 1:
            X, Y = X[0], Y[0]
        got = f((X, Y))
        assert got.shape == (*X.shape, 3)
        assert np.array_equal(got, f(np.stack([X, Y], axis=-1)))
        np.testing.assert_allclose(got, sp((X, Y)), rtol=0, atol=1e-12 * np.abs(values).max())
    # broadcasting: a column of x against a row of y, and a scalar against an array
    xs, ys = np.linspace(axes[0][0], axes[0][-1], 4), np.linspace(axes[1][0], axes[1][-1], 3)
    np.testing.assert_array_equal(f((xs[:, None], ys[None, :])),
                                  f(np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)))
    assert f((xs[1], ys)).shape == (3, 3)
    assert f((xs[1], ys[2])).shape == (3,)  # one point, as f([x, y])
    g = GridInterpolator([axes[0]], values[:, 0], method, backend=backend)  # 1-D: (X,)
    np.testing.assert_array_equal(g((xs,)), g(xs[:, None]))
    with pytest.raises(ValueError, match=r"x: a tuple of 2 coordinate arrays must broadcast"):
        f((xs, ys))
