"""GridInterpolator, reference.linear.grid_interpolate and kernels/grid.cl.

Oracles: scipy.interpolate.RegularGridInterpolator(method="linear") (every outside rule it can
express), exact rational arithmetic on dyadic grids, affine reproduction and node reproduction
(hypothesis), and the binary-search path of the kernel against its arithmetic (uniform-axis) path.
"""

from __future__ import annotations

import itertools
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from _tol import EPS, assert_close
from conftest import size
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import RegularGridInterpolator

from clinterp import GridInterpolator, OutsideDomainError, engine
from clinterp.grid import _column_range, _prepare, _run, grid_interpolate_cl
from clinterp.reference.linear import check_grid, grid_interpolate

pytestmark = pytest.mark.kernel

VSHAPES = {"scalar": (), "vec3": (3,), "mat22": (2, 2)}


def make_axes(ndim: int, rng: np.random.Generator, lens: tuple[int, ...] = (5, 7, 4, 3)) -> list:
    """Mixed axes: even k uniform, odd k non-uniform (random gaps), any lengths."""
    axes = []
    for k in range(ndim):
        n = lens[k]
        if k % 2 == 0:
            axes.append(np.linspace(-1.0 + k, 2.0 + k, n))
        else:
            axes.append(np.cumsum(rng.uniform(0.2, 1.5, n)) - 1.0)
    return axes


def points_for(axes: list, m: int, rng: np.random.Generator, pad: float = 0.3) -> np.ndarray:
    """Random points in the box padded by ``pad`` of each side, plus nodes and face points."""
    ndim = len(axes)
    lo = np.array([a[0] for a in axes])
    hi = np.array([a[-1] for a in axes])
    span = hi - lo
    x = lo - pad * span + rng.random((m, ndim)) * (1 + 2 * pad) * span
    # a quarter of the points get some coordinates exactly on nodes (faces, edges, nodes)
    q = m // 4
    for k in range(ndim):
        on = rng.random(q) < 0.5
        x[:q, k] = np.where(on, rng.choice(axes[k], q), x[:q, k])
    return x


def t_max(axes: list, x: np.ndarray) -> float:
    """T = max(|t| + |1 - t|) over points and axes (1 inside the grid) for the tolerance."""
    T = 1.0
    for k, a in enumerate(axes):
        i = np.clip(np.searchsorted(a, x[:, k], side="right") - 1, 0, a.size - 2)
        t = (x[:, k] - a[i]) / (a[i + 1] - a[i])
        T = max(T, float(np.max(np.abs(t) + np.abs(1 - t), initial=1.0)))
    return T


def check(actual: np.ndarray, expected: np.ndarray, dtype: type, scale: float, ndim: int,
          T: float = 1.0) -> None:
    """float32: the derived bound (tests/_tol.py grid_linear); float64: 1e-12 relative."""
    assert actual.dtype == np.dtype(dtype)
    if np.dtype(dtype) == np.float32:
        assert_close(actual, expected, "grid_linear", dtype, scale=scale, ndim=ndim, T=T)
    else:
        a, e = np.asarray(actual), np.asarray(expected)
        assert (np.isnan(a) == np.isnan(e)).all()
        ok = ~np.isnan(e)
        assert np.max(np.abs(a - e)[ok], initial=0.0) <= 1e-12 * scale


def rounded(axes: list, values: np.ndarray, x: np.ndarray, dtype: type):
    """Inputs rounded to ``dtype`` and the same values in float64 for the oracle."""
    ax = [a.astype(dtype) for a in axes]
    v = values.astype(dtype)
    xx = x.astype(dtype)
    return ax, v, xx, [a.astype(np.float64) for a in ax], v.astype(np.float64), xx.astype(
        np.float64)


# ------------------------------------------------------------------ agreement with scipy


# N = 1..4 and every value shape, each outside rule scipy can express (a subset of the full
# product: every distinct (N, value size, rule) compiles its own kernel)
SCIPY_CASES = [
    *[(n, v, rule) for n, v in [(1, "scalar"), (2, "vec3"), (3, "mat22"), (4, "scalar")]
      for rule in ("extrapolate", "nan", "clamp")],
    (1, "mat22", "extrapolate"), (2, "scalar", "nan"), (3, "vec3", "extrapolate"),
    (4, "vec3", "clamp"),
]


@pytest.mark.parametrize(("ndim", "vname", "outside"), SCIPY_CASES)
def test_vs_scipy(backend: str, dtype: type, ndim: int, vname: str, outside: str) -> None:
    rng = np.random.default_rng(100 * ndim + len(vname))
    vshape = VSHAPES[vname]
    axes = make_axes(ndim, rng)
    values = rng.normal(size=tuple(a.size for a in axes) + vshape)
    x = points_for(axes, size(300), rng)
    ax, v, xx, ax64, v64, x64 = rounded(axes, values, x, dtype)
    if outside == "clamp":
        lo = np.array([a[0] for a in ax64])
        hi = np.array([a[-1] for a in ax64])
        oracle = RegularGridInterpolator(ax64, v64)(np.clip(x64, lo, hi))
    else:
        fill = None if outside == "extrapolate" else np.nan
        oracle = RegularGridInterpolator(ax64, v64, bounds_error=False, fill_value=fill)(x64)
    f = GridInterpolator(ax, v, outside=outside, backend=backend)
    got = f(xx)
    assert got.shape == (x.shape[0], *vshape)
    T = t_max(ax64, x64) if outside == "extrapolate" else 1.0
    check(got, oracle, dtype, float(np.abs(v64).max()), ndim, T)
    if outside == "nan":
        assert np.isnan(got).any() and not np.isnan(got).all()


def test_raise_like_scipy_bounds_error(backend: str) -> None:
    rng = np.random.default_rng(3)
    axes = make_axes(3, rng)
    values = rng.normal(size=tuple(a.size for a in axes))
    x = points_for(axes, 50, rng, pad=0.0)
    f = GridInterpolator(axes, values, backend=backend)  # default outside="raise"
    np.testing.assert_allclose(f(x), RegularGridInterpolator(axes, values)(x), rtol=1e-12,
                               atol=1e-12)
    bad = x.copy()
    bad[[7, 20, 21], 1] = axes[1][-1] + 0.5
    bad[30, 2] = axes[2][0] - 1e-9
    with pytest.raises(ValueError, match="out of bounds"):
        RegularGridInterpolator(axes, values)(bad)
    with pytest.raises(OutsideDomainError, match=r"4 of 50 points lie outside .* index 7") as ei:
        f(bad)
    assert ei.value.count == 4 and ei.value.first_index == 7
    assert isinstance(ei.value, ValueError)
    # per-call override and the count
    res, count = f(bad, outside="nan", return_outside=True)
    assert count == 4 and np.isnan(res).sum() == 4
    res, count = f(x, return_outside=True)
    assert count == 0


def test_raise_reports_flat_index_of_nd_points(backend: str) -> None:
    f = GridInterpolator([np.arange(3.0), np.arange(4.0)], np.zeros((3, 4)), backend=backend)
    x = np.ones((2, 3, 2))
    x[1, 2] = [5.0, 0.0]
    with pytest.raises(OutsideDomainError, match="1 of 6 points") as ei:
        f(x)
    assert ei.value.first_index == 5


# ------------------------------------------------------------------ exact cases


@pytest.mark.parametrize("ndim", [1, 2, 3])
def test_exact_fractions_dyadic(backend: str, dtype: type, ndim: int) -> None:
    # dyadic nodes with power-of-two gaps, small dyadic values and points: every operation is
    # exact in float32 and float64, so results must equal the rational value
    axes_f = [[Fraction(0), Fraction(1, 2), Fraction(1), Fraction(2)],
              [Fraction(-1), Fraction(0), Fraction(4)],
              [Fraction(1, 4), Fraction(1, 2)]][:ndim]
    rng = np.random.default_rng(ndim)
    shape = tuple(len(a) for a in axes_f)
    vals_f = np.array([Fraction(int(k), 4) for k in rng.integers(-40, 40, int(np.prod(shape)))],
                      dtype=object).reshape(shape)
    pts_f = []
    for combo in itertools.product(*[range(2 * len(a) - 1) for a in axes_f]):
        p = []
        for k, j in enumerate(combo):  # nodes and cell midpoints
            a = axes_f[k]
            p.append(a[j // 2] if j % 2 == 0 else (a[j // 2] + a[j // 2 + 1]) / 2)
        pts_f.append(p)
    exact = []
    for p in pts_f:
        cell = [max(i for i in range(len(a) - 1) if a[i] <= p[k]) for k, a in enumerate(axes_f)]
        lam = [(p[k] - axes_f[k][cell[k]]) / (axes_f[k][cell[k] + 1] - axes_f[k][cell[k]])
               for k in range(ndim)]
        tot = Fraction(0)
        for c in range(2**ndim):
            w = Fraction(1)
            idx = []
            for k in range(ndim):
                bit = (c >> k) & 1
                w *= lam[k] if bit else 1 - lam[k]
                idx.append(cell[k] + bit)
            tot += w * vals_f[tuple(idx)]
        exact.append(tot)
    axes = [np.array([float(v) for v in a], dtype=dtype) for a in axes_f]
    values = np.vectorize(float)(vals_f).astype(dtype)
    x = np.array([[float(v) for v in p] for p in pts_f], dtype=dtype)
    got = GridInterpolator(axes, values, backend=backend)(x)
    assert got.dtype == np.dtype(dtype)
    assert np.array_equal(got, np.array([float(e) for e in exact], dtype=dtype))


@pytest.mark.parametrize(("ndim", "vname"), [(1, "scalar"), (2, "vec3"), (3, "mat22"),
                                             (4, "scalar")])
def test_nodes_reproduce_values_exactly(backend: str, dtype: type, ndim: int, vname: str) -> None:
    # (same grids and value sizes as test_vs_scipy: the compiled programs are shared)
    rng = np.random.default_rng(7 + ndim)
    axes = [a.astype(dtype) for a in make_axes(ndim, rng)]
    values = rng.normal(size=(*[a.size for a in axes], *VSHAPES[vname])).astype(dtype)
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    got = GridInterpolator(axes, values, backend=backend)(nodes)
    assert np.array_equal(got, values)


@settings(max_examples=12)
@given(ndim=st.integers(1, 3), data=st.data())
def test_affine_reproduced(backend: str, dtype: type, ndim: int, data: st.DataObject) -> None:
    lens = data.draw(st.lists(st.sampled_from([2, 3, 6]), min_size=ndim, max_size=ndim))
    seed = data.draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    axes = []
    for n in lens:
        if data.draw(st.booleans()):
            axes.append(np.linspace(rng.uniform(-2, 0), rng.uniform(0.5, 3), n))
        else:
            axes.append(np.cumsum(rng.uniform(0.1, 2.0, n)) - 1.0)
    axes = [a.astype(dtype).astype(np.float64) for a in axes]
    coef = rng.normal(size=(ndim + 1, 2))
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    values = (coef[0] + mesh @ coef[1:]).astype(dtype)
    x = points_for(axes, 40, rng, pad=0.2).astype(dtype)
    got = GridInterpolator(axes, values, outside="extrapolate", backend=backend)(x)
    # oracle: the affine function of the rounded inputs; the grid values carry their own rounding
    # (<= eps/2 |v|), which N-linear interpolation propagates with weight at most T^N
    x64 = x.astype(np.float64)
    exact = coef[0] + x64 @ coef[1:]
    T = t_max(axes, x64)
    vmax = float(np.abs(values.astype(np.float64)).max())
    tol = (5.0 * ndim + 1.0 + 0.5) * T**ndim * EPS[np.dtype(dtype)] * vmax
    if np.dtype(dtype) == np.float64:
        tol = max(tol, 1e-12 * vmax * T**ndim)
    assert np.max(np.abs(got - exact)) <= tol


def test_binary_search_path_equals_uniform_path(dtype: type) -> None:
    rng = np.random.default_rng(11)
    axes = [np.linspace(0, 1, 17), np.linspace(-3, 5, 9), np.linspace(2, 3, 2)]
    values = rng.normal(size=(17, 9, 2, 3))
    x = points_for(axes, size(2000), rng, pad=0.5).astype(dtype)
    ax, v = check_grid(axes, values, np.dtype(dtype))
    fast = _prepare(ax, v)
    slow = _prepare(ax, v, search="binary")
    assert fast.uni_mask == 0b111 and slow.uni_mask == 0
    for rule in ("extrapolate", "nan"):
        a = _run(fast, x.reshape(-1, 3), rule)
        b = _run(slow, x.reshape(-1, 3), rule)
        assert np.array_equal(a, b, equal_nan=True)


LANE_CASES = [(1, (), "extrapolate"), (2, (3,), "nan"), (3, (2, 2), "clamp"), (4, (), "nan")]


@pytest.mark.parametrize(("ndim", "vshape", "outside"), LANE_CASES)
def test_lane_kernel_equals_scalar_kernel(ndim: int, vshape: tuple, outside: str) -> None:
    # float32 on a CPU: grid_eval16 (16 points per item, AVX-512 gathers) where PoCL compiles it;
    # it must give exactly grid_eval's results (tails of partial items included)
    rng = np.random.default_rng(ndim + 7 * len(vshape))
    axes = make_axes(ndim, rng)
    values = rng.normal(size=(*[a.size for a in axes], *vshape)).astype(np.float32)
    ax, v = check_grid(axes, values, np.dtype(np.float32))
    prep = _prepare(ax, v)
    for m in (1, 15, 16, 17, size(1003)):
        x = points_for(axes, m, rng, pad=0.3).astype(np.float32)
        st_: dict = {}
        a = _run(prep, x, outside, stats=st_)
        b = _run(prep, x, outside, lanes=False)
        assert np.array_equal(a, b, equal_nan=True), (m, st_["kernel"])
    info = Path("/proc/cpuinfo")
    avx512 = info.exists() and "avx512f" in info.read_text()
    rt = engine.get_runtime()
    if (rt.variant == "lanes" and avx512
            and "portable computing language" in rt.name.lower()):
        assert st_["kernel"] == "grid_eval16"  # PoCL on this CPU takes the lane kernel


@pytest.mark.parametrize(("ndim", "vshape", "outside"),
                         [*LANE_CASES, (3, (3,), "extrapolate"), (2, (), "clamp")])
def test_float64_lane_kernel_equals_scalar_kernel(ndim: int, vshape: tuple, outside: str) -> None:
    # float64 on a CPU: grid_eval8 (8 points per item, AVX-512 gathers) where PoCL compiles it;
    # bitwise equal to grid_eval (partial items, binary-search axes and the outside rules included)
    rng = np.random.default_rng(100 + ndim + 7 * len(vshape))
    axes = make_axes(ndim, rng)
    if ndim >= 2:
        axes[1] = np.sort(rng.uniform(-2.0, 3.0, 9))  # irregular: the binary search
    values = rng.normal(size=(*[a.size for a in axes], *vshape))
    ax, v = check_grid(axes, values, np.dtype(np.float64))
    prep = _prepare(ax, v)
    for m in (1, 7, 8, 9, size(1003)):
        x = points_for(axes, m, rng, pad=0.3)
        st_: dict = {}
        a = _run(prep, x, outside, stats=st_)
        b = _run(prep, x, outside, lanes=False)
        assert np.array_equal(a, b, equal_nan=True), (m, st_["kernel"])
    info = Path("/proc/cpuinfo")
    avx512 = info.exists() and "avx512f" in info.read_text()
    rt = engine.get_runtime()
    if (rt.variant == "lanes" and avx512
            and "portable computing language" in rt.name.lower()):
        assert st_["kernel"] == "grid_eval8"


def test_nearly_uniform_axis_finds_exact_cells(dtype: type) -> None:
    # nodes within 1% of uniform: the arithmetic estimate is corrected to the exact cell
    a = np.linspace(0, 10, 11)
    a[1:-1] += np.array([0.009, -0.009, 0.005, -0.002, 0.009, -0.009, 0.0, 0.003, -0.009]) * 1.0
    values = np.arange(11.0) ** 2
    ax, v = check_grid([a], values, np.dtype(dtype))
    prep = _prepare(ax, v)
    assert prep.uni_mask == 1
    x = np.concatenate([ax[0], np.nextafter(ax[0], -np.inf), np.nextafter(ax[0], np.inf),
                        np.linspace(-1, 11, 301, dtype=dtype)]).astype(dtype)
    got = _run(prep, x[:, None], "extrapolate")[:, 0]
    ref = grid_interpolate([ax[0]], v, x[:, None], "extrapolate")
    check(got, ref, dtype, float(np.abs(v).max()), 1, t_max([ax[0].astype(float)],
                                                           x[:, None].astype(float)))


# ------------------------------------------------------------------ sizes and chunks


@pytest.mark.parametrize("m", [0, 1, 6, 7, 8])
def test_sizes_and_chunks(backend: str, dtype: type, m: int) -> None:
    rng = np.random.default_rng(m)
    axes = make_axes(2, rng)
    values = rng.normal(size=(5, 7, 3)).astype(dtype)
    x = points_for(axes, max(m, 1), rng, pad=0.0)[:m].astype(dtype)
    f = GridInterpolator(axes, values, backend=backend)
    got = f(x, chunk=7)
    assert got.shape == (m, 3) and got.dtype == np.dtype(dtype)
    ref = grid_interpolate(axes, values, x)
    assert np.array_equal(got, f(x))  # chunking never changes a result
    check(got, ref, dtype, float(np.abs(values).max()), 2)


@pytest.mark.parametrize("m", [1, 63, 64, 65, 200])
def test_column_range(m: int) -> None:
    x = np.random.default_rng(m).normal(size=(m, 3))
    lo, hi = _column_range(x)
    assert np.array_equal(lo, x.min(axis=0)) and np.array_equal(hi, x.max(axis=0))


@pytest.mark.parametrize("threads", [False, True])
@pytest.mark.parametrize(("m", "block"), [(4095, 4096), (4096, 4096), (3 * 4096 + 5, 4096),
                                          (300_001, 4096), (1000, 64), (1000, 8)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_column_range_blocks_and_threads(m: int, block: int, threads: bool, dtype: type) -> None:
    x = np.random.default_rng(m).normal(size=(m, 3)).astype(dtype)
    lo, hi = _column_range(x, block, threads)
    assert np.array_equal(lo, x.min(axis=0)) and np.array_equal(hi, x.max(axis=0))
    # the finiteness check shares this sweep: NaN and infinities anywhere reach lo or hi
    for bad, at in [(np.nan, (m - 1, 0)), (np.inf, (m // 2, 2)), (-np.inf, (0, 1))]:
        y = x.copy()
        y[at] = bad
        lo, hi = _column_range(y, block, threads)
        assert not (np.isfinite(lo).all() and np.isfinite(hi).all())


@pytest.mark.kernel
def test_nonfinite_points_raise_before_the_kernel() -> None:
    axes = [np.linspace(0.0, 1.0, 5)] * 3
    f = GridInterpolator(axes, np.zeros((5, 5, 5, 3), dtype=np.float32), outside="nan")
    x = np.full((size(300_000, 5000), 3), 0.5, dtype=np.float32)
    x[-2, 1] = np.nan
    with pytest.raises(ValueError, match=rf"x must be finite: 1 of {x.size} values .*"
                                         rf"index \({x.shape[0] - 2}, 1\)"):
        f(x)
    x[-2, 1] = -np.inf
    with pytest.raises(ValueError, match="x must be finite: 1 of"):
        grid_interpolate_cl(axes, f.values, x, "extrapolate")


def test_empty_value_shape(backend: str) -> None:
    f = GridInterpolator([np.arange(3.0)], np.zeros((3, 0)), backend=backend)
    assert f(np.zeros((5, 1))).shape == (5, 0)


def test_chunk_does_not_change_results(dtype: type) -> None:
    rng = np.random.default_rng(5)
    axes = make_axes(3, rng)
    values = rng.normal(size=(5, 7, 4, 2)).astype(dtype)
    x = points_for(axes, size(1000), rng, pad=0.1).astype(dtype)
    st_: dict = {}
    whole = grid_interpolate_cl(axes, values, x, "extrapolate")
    parts = grid_interpolate_cl(axes, values, x, "extrapolate", chunk=97, stats=st_)
    assert np.array_equal(whole, parts)
    assert st_["chunks"] == -(-x.shape[0] // 97)


def test_single_point_and_nd_point_arrays(backend: str) -> None:
    axes = [np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0])]
    values = np.array([[0.0, 2.0], [1.0, 3.0], [3.0, 5.0]])  # x + y
    f = GridInterpolator(axes, values, backend=backend)
    assert f([2.0, 1.0]).shape == ()
    assert float(f([2.0, 1.0])) == pytest.approx(3.0, rel=1e-15)
    x = np.full((2, 3, 2), 0.5)
    assert f(x).shape == (2, 3)


def test_dtype_promotion(backend: str) -> None:
    axes = [np.linspace(0, 1, 3)]
    f32 = GridInterpolator(axes, np.arange(3, dtype=np.float32), backend=backend)
    assert f32(np.array([[0.5]], np.float32)).dtype == np.float32
    assert f32(np.array([[0.5]])).dtype == np.float64
    fint = GridInterpolator(axes, np.arange(3), backend=backend)
    assert fint(np.array([[0.25]], np.float32)).dtype == np.float64


def test_reference_twin_signature_agrees(dtype: type) -> None:
    rng = np.random.default_rng(9)
    axes = make_axes(4, rng, lens=(3, 4, 2, 3))
    values = rng.normal(size=(3, 4, 2, 3, 2)).astype(dtype)
    x = points_for(axes, size(200), rng, pad=0.2).astype(dtype)
    for rule in ("extrapolate",):
        a = grid_interpolate(axes, values, x, rule)
        b = grid_interpolate_cl(axes, values, x, rule)
        T = t_max(axes, x.astype(float)) if rule == "extrapolate" else 1.0
        # both are within the bound of the exact value, so within twice of each other
        check(b, a, dtype, 2 * float(np.abs(values).max()), 4, T)


@pytest.mark.slow
def test_million_points_trilinear_float32() -> None:
    rng = np.random.default_rng(1)
    axes = [np.linspace(0, 1, 64)] * 3
    values = rng.random((64, 64, 64, 3)).astype(np.float32)
    x = rng.random((size(10**6), 3)).astype(np.float32)
    got = GridInterpolator(axes, values)(x)
    oracle = RegularGridInterpolator([a.astype(np.float32).astype(float) for a in axes],
                                     values.astype(float))(x.astype(float))
    check(got, oracle, np.float32, 1.0, 3)


# ------------------------------------------------------------------ bad arguments


def test_bad_grids() -> None:
    v = np.zeros((3, 4))
    with pytest.raises(ValueError, match=r"axes\[1\] must be strictly increasing: "
                                         r"axes\[1\]\[2\]=1.0 >= axes\[1\]\[3\]=1.0"):
        GridInterpolator([np.arange(3.0), np.array([0.0, 0.5, 1.0, 1.0])], v)
    with pytest.raises(ValueError, match=r"axes\[0\] must be strictly increasing: "
                                         r"axes\[0\]\[1\]=2.0 >= axes\[0\]\[2\]=1.0"):
        GridInterpolator([np.array([0.0, 2.0, 1.0]), np.arange(4.0)], v)  # not monotonic
    with pytest.raises(ValueError, match=r"axes\[0\] must be strictly monotonic"):
        GridInterpolator([np.array([2.0, 0.0, 1.0]), np.arange(4.0)], v)
    with pytest.raises(ValueError, match=r"axes\[0\] must have at least 2 nodes, got 1"):
        GridInterpolator([np.array([0.0])], np.zeros(1))
    with pytest.raises(ValueError, match=r"values must have shape \(3, 5\) \+ value_shape"
                                         r".*got \(3, 4\)"):
        GridInterpolator([np.arange(3.0), np.arange(5.0)], v)
    with pytest.raises(ValueError, match=r"axes\[1\] must be finite"):
        GridInterpolator([np.arange(3.0), np.array([0, 1, np.nan, 3])], v)
    with pytest.raises(ValueError, match="values must be finite: 1 of 12"):
        bad = v.copy()
        bad[2, 3] = np.inf
        GridInterpolator([np.arange(3.0), np.arange(4.0)], bad)
    with pytest.raises(ValueError, match=r"axes\[0\] must have 1 dimension"):
        GridInterpolator([np.zeros((3, 1)), np.arange(4.0)], v)
    with pytest.raises(ValueError, match="at least one axis"):
        GridInterpolator([], v)
    with pytest.raises(TypeError, match="axes must be a sequence of 1-D arrays"):
        GridInterpolator(3.0, v)
    with pytest.raises(ValueError, match="not strictly increasing in float32"):
        GridInterpolator([np.array([0.0, 1.0, 1.0 + 1e-12])], np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="supports grids of 1 to 4 dimensions, got 5"):
        GridInterpolator([np.arange(2.0)] * 5, np.zeros((2,) * 5))
    with pytest.raises(ValueError, match="outside must be one of"):
        GridInterpolator([np.arange(3.0), np.arange(4.0)], v, outside="wrap")
    with pytest.raises(ValueError, match="backend must be one of"):
        GridInterpolator([np.arange(3.0), np.arange(4.0)], v, backend="cuda")
    with pytest.raises(TypeError, match="values must hold real numbers"):
        GridInterpolator([np.arange(3.0)], np.array([1j, 2, 3]))


def test_numpy_backend_any_dimension() -> None:
    axes = [np.array([0.0, 1.0])] * 5
    values = np.arange(32.0).reshape((2,) * 5)
    f = GridInterpolator(axes, values, backend="numpy")
    assert f(np.full(5, 0.5)) == pytest.approx(values.mean(), rel=1e-14)
    with pytest.raises(ValueError, match="supports grids of 1 to 4 dimensions"):
        f(np.full(5, 0.5), backend="opencl")


def test_bad_call_arguments(backend: str) -> None:
    f = GridInterpolator([np.arange(3.0), np.arange(4.0)], np.zeros((3, 4)), backend=backend)
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 2\) for a 2-D grid, "
                                         r"got \(5, 3\)"):
        f(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="x must be finite: 1 of 10 values"):
        f(np.array([[0.5, 0.5]] * 4 + [[np.nan, 0.5]]))
    with pytest.raises(ValueError, match="outside must be one of"):
        f(np.zeros((1, 2)), outside="zero")
    with pytest.raises(ValueError, match="chunk must be >= 1, got"):
        f(np.zeros((1, 2)), chunk=0)
    with pytest.raises(TypeError, match="return_outside must be a bool"):
        f(np.zeros((1, 2)), return_outside="yes")
    with pytest.raises(TypeError, match="x must hold real numbers"):
        f(np.array([["a", "b"]]))
    with pytest.raises(ValueError, match="backend must be one of"):
        f(np.zeros((1, 2)), backend="gpu")


def test_twin_validates_like_reference() -> None:
    axes = [np.arange(3.0)]
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 1\)"):
        grid_interpolate_cl(axes, np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 1\)"):
        grid_interpolate(axes, np.zeros(3), np.zeros(4))
    with pytest.raises(OutsideDomainError):
        grid_interpolate_cl(axes, np.zeros(3), [[3.5]])
    with pytest.raises(OutsideDomainError):
        grid_interpolate(axes, np.zeros(3), [[3.5]])
    with pytest.raises(ValueError, match="outside must be one of"):
        grid_interpolate_cl(axes, np.zeros(3), [[1.0]], outside="bogus")
