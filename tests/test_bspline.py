"""B-splines: reference (clinterp.reference.bspline), public BSpline and the bspline.cl kernel.

Oracles: scipy.interpolate.BSpline, exact rational arithmetic (fractions.Fraction, Cox-de Boor by
its definition), the dense basis matrix, the two de Boor forms against each other, the uniform
cubic closed form, hypothesis properties (partition of unity, non-negativity).
"""

from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest
from _tol import EPS, assert_close, bound
from conftest import size
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import BSpline as SciBSpline

import clinterp
from clinterp import BSpline
from clinterp.bspline import bspline_evaluate_cl
from clinterp.reference import bspline as ref

DEGREES = [0, 1, 2, 3, 4, 5, 15]
VSHAPES = [(), (1,), (3,), (2, 2)]
VS_IDS = ["scalar", "1", "3", "2x2"]

pytestmark = pytest.mark.kernel


def _f32_exact(a: np.ndarray) -> np.ndarray:
    """Round to float32 and back: inputs that both dtypes represent exactly (same oracle)."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def random_knots(
    rng: np.random.Generator, k: int, n: int, interior_repeat: bool = True
) -> np.ndarray:
    """Clamped non-uniform knots on [0, 1], n coefficients, optionally a double interior knot."""
    inner = np.sort(rng.uniform(0.05, 0.95, n - k - 1))
    if interior_repeat and k >= 1 and inner.size >= 3:
        inner[1] = inner[2]
    t = np.concatenate([np.zeros(k + 1), inner, np.ones(k + 1)])
    return _f32_exact(t)


def inside_points(rng: np.random.Generator, t: np.ndarray, k: int, m: int) -> np.ndarray:
    """Unsorted points of the base interval, including every knot in it and both ends."""
    n = t.size - k - 1
    x = rng.uniform(t[k], t[n], m)
    return rng.permutation(_f32_exact(np.concatenate([x, t[k : n + 1]])))


def evaluate(backend: str, t, c, k, x, nu=0, extrapolate=True, **kw):
    s = BSpline(t, c, k, backend=backend)
    return s(x, nu, extrapolate, **kw)


def check(actual, expected, dtype, k, scale):
    """float32: the derived de Boor bound; float64: about 1e-12 relative (same bound, eps64)."""
    assert actual.dtype == np.dtype(dtype)
    assert_close(actual, expected, "bspline", dtype, scale=scale, k=k)


# --------------------------------------------------------------------------------- vs scipy


@pytest.mark.parametrize("vshape", VSHAPES, ids=VS_IDS)
@pytest.mark.parametrize("k", DEGREES)
def test_matches_scipy(backend, dtype, k, vshape):
    rng = np.random.default_rng(1000 + k)
    n = k + 7
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, *vshape)).astype(dtype)
    x = inside_points(rng, t, k, size(300)).astype(dtype)  # unsorted, every knot, both ends
    got = evaluate(backend, t, c, k, x)
    assert got.shape == x.shape + vshape
    want = SciBSpline(t, c.astype(np.float64), k)(x.astype(np.float64))
    check(got, want, dtype, k, np.abs(c).max())


@pytest.mark.parametrize("k", DEGREES)
def test_derivatives_match_scipy(backend, dtype, k):
    rng = np.random.default_rng(1100 + k)
    n = k + 7
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, 3)).astype(dtype)
    x = inside_points(rng, t, k, size(200)).astype(dtype)
    spl = SciBSpline(t, c.astype(np.float64), k)
    for nu in range(1, min(k, 2) + 1):
        got = evaluate(backend, t, c, k, x, nu)
        cnu = ref.bspline_derivative_coefficients(t, c, k, nu)[1]  # for the scale only
        check(got, spl(x.astype(np.float64), nu), dtype, k - nu, np.abs(cnu).max())
    # above the degree the derivative is exactly zero
    got = evaluate(backend, t, c, k, x, k + 1)
    assert got.shape == (*x.shape, 3) and not got.any()


def test_float32_bound_is_tight_enough():
    # the bound must be meaningful: well below the values' size, and 1e-12 relative in float64
    assert bound("bspline", np.float32, 1.0, k=3) < 1e-5
    assert bound("bspline", np.float64, 1.0, k=15) < 1e-12


# --------------------------------------------------------------------------- exact rationals


def _cox_de_boor_fraction(t: list[Fraction], k: int, j: int, x: Fraction, last: int) -> Fraction:
    """N_{j,k}(x) exactly, by the recursive definition (half-open, last interval closed)."""
    if k == 0:
        inside = t[j] <= x < t[j + 1] or (j == last and x == t[j + 1])
        return Fraction(int(inside))
    out = Fraction(0)
    if t[j + k] != t[j]:
        out += (x - t[j]) / (t[j + k] - t[j]) * _cox_de_boor_fraction(t, k - 1, j, x, last)
    if t[j + k + 1] != t[j + 1]:
        out += (t[j + k + 1] - x) / (t[j + k + 1] - t[j + 1]) * _cox_de_boor_fraction(
            t, k - 1, j + 1, x, last
        )
    return out


@pytest.mark.parametrize("k", [0, 1, 2, 3, 4])
def test_exact_rationals(backend, dtype, k):
    # dyadic knots, coefficients and points: exactly representable in float32 and float64
    tq = [Fraction(0)] * (k + 1) + [Fraction(1, 4), Fraction(1, 2), Fraction(1, 2), Fraction(3, 4)]
    tq += [Fraction(1)] * (k + 1)
    if k == 0:
        tq = [Fraction(0), Fraction(1, 4), Fraction(1, 2), Fraction(3, 4), Fraction(1)]
    n = len(tq) - k - 1
    cq = [Fraction((-1) ** j * (j + 1), 8) for j in range(n)]
    xq = [Fraction(i, 16) for i in range(17)]
    last = max(i for i in range(k, n) if tq[i] < tq[i + 1])
    exact = [
        sum(cq[j] * _cox_de_boor_fraction(tq, k, j, x, last) for j in range(n)) for x in xq
    ]
    t = np.array([float(v) for v in tq])
    c = np.array([float(v) for v in cq], dtype=dtype)
    x = np.array([float(v) for v in xq], dtype=dtype)
    got = evaluate(backend, t, c, k, x)
    expected = np.array([float(v) for v in exact])
    check(got, expected, dtype, k, max(abs(float(v)) for v in cq))
    if dtype == np.float64:
        # a few ulps of the exact value
        assert np.all(np.abs(got - expected) <= 8 * EPS[np.dtype(np.float64)])


# ------------------------------------------------------------- basis: partition of unity etc.


@pytest.mark.parametrize("k", [0, 1, 2, 3, 5])
@given(data=st.data())
def test_partition_of_unity_and_nonnegativity(backend, dtype, k, data):
    n = k + 5
    # interior knots on a grid of eighths, any multiplicity up to k+1 (at least one interval)
    inner = data.draw(
        st.lists(st.integers(1, 7), min_size=n - k - 1, max_size=n - k - 1, unique=k == 0).filter(
            lambda v: max(v.count(a) for a in v) <= k + 1
        )
    )
    t = np.concatenate([np.zeros(k + 1), np.sort(inner) / 8, np.ones(k + 1)])
    x = _f32_exact(
        np.array([*data.draw(st.lists(st.floats(0, 1), min_size=1, max_size=20)), 0.0, 1.0])
    ).astype(dtype)
    # coefficients = identity: the value at x is the vector of all basis functions N_j(x)
    basis = evaluate(backend, t, np.eye(n, dtype=dtype), k, x)
    tol = bound("bspline", dtype, 1.0, k=k)
    assert basis.shape == (x.size, n)
    assert np.all(basis >= -tol)
    assert np.all(np.abs(basis.sum(axis=1) - 1) <= n * tol)


@pytest.mark.parametrize("vshape", VSHAPES, ids=VS_IDS)
@pytest.mark.parametrize("k", DEGREES)
def test_de_boor_equals_dense_basis_sum(backend, dtype, k, vshape):
    rng = np.random.default_rng(2000 + k)
    n = k + 6
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, *vshape)).astype(dtype)
    x = inside_points(rng, t, k, size(100)).astype(dtype)
    a = ref.bspline_basis(t, k, x.astype(np.float64))  # (m, n), checked against scipy below
    want = np.tensordot(a, c.astype(np.float64), axes=(1, 0))
    check(evaluate(backend, t, c, k, x), want, dtype, k, np.abs(c).max())


@pytest.mark.parametrize("k", [0, 1, 2, 3, 5])
def test_reference_bases_agree(k):
    # Cox-de Boor by the plain recursion == dense basis (BSPLVB) == scipy's design matrix
    rng = np.random.default_rng(3000 + k)
    n = k + 6
    t = random_knots(rng, k, n)
    x = inside_points(rng, t, k, 50)
    cox = np.stack([ref.cox_de_boor(t, k, j, x) for j in range(n)], axis=-1)
    dense = ref.bspline_basis(t, k, x)
    sci = SciBSpline.design_matrix(x, t, k).toarray()
    np.testing.assert_allclose(cox, sci, atol=1e-14)
    np.testing.assert_allclose(dense, sci, atol=1e-14)
    # derivatives of the dense basis against scipy (each basis function as a spline)
    for nu in range(1, k + 1):
        sci_nu = np.stack(
            [SciBSpline(t, np.eye(n)[j], k)(x, nu) for j in range(n)], axis=-1
        )
        np.testing.assert_allclose(
            ref.bspline_basis(t, k, x, nu), sci_nu, atol=1e-10 * np.abs(sci_nu).max()
        )


# ------------------------------------------------------------------- the two de Boor forms


@pytest.mark.parametrize("vshape", [(), (3,)], ids=["scalar", "3"])
@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 15])
def test_farin_de_boor_agrees(backend, k, vshape):
    rng = np.random.default_rng(4000 + k)
    n = k + 6
    t = random_knots(rng, k, n)
    u = ref.standard_to_farin_knots(t, k)
    assert u.size == n + k - 1  # L + 2D - 1 with L + D = n
    np.testing.assert_array_equal(ref.farin_to_standard_knots(u, k), t)
    c = rng.normal(size=(n, *vshape))
    # on knots of every multiplicity, inside and slightly outside (extrapolated)
    x = np.concatenate([inside_points(rng, t, k, 40), [-0.1, 1.1]])
    farin = ref.de_boor_farin(u, c, k, x)
    std = ref.bspline_evaluate(t, c, k, x)
    np.testing.assert_allclose(farin, std, rtol=0, atol=1e-12 * np.abs(std).max())
    pub = BSpline.from_farin(u, c, k, backend=backend)(x)
    np.testing.assert_allclose(pub, std, rtol=0, atol=1e-12 * np.abs(std).max())


def test_farin_converter_choice_of_end_knots():
    u = np.array([0.0, 0.0, 0.5, 1.0, 1.0])  # D = 2 clamped in Farin's convention
    t = clinterp.farin_to_standard_knots(u, 2)
    np.testing.assert_array_equal(t, [0, 0, 0, 0.5, 1, 1, 1])
    # the added end knots never change the spline: any other choice gives the same values
    c = np.array([1.0, -2.0, 3.0, 0.5])
    x = np.linspace(-0.5, 1.5, 41)
    t2 = t.copy()
    t2[0], t2[-1] = -7.0, 9.0
    np.testing.assert_allclose(SciBSpline(t2, c, 2)(x), SciBSpline(t, c, 2)(x), atol=1e-13)
    np.testing.assert_allclose(ref.de_boor_farin(u, c, 2, x), SciBSpline(t, c, 2)(x), atol=1e-13)


# ----------------------------------------------------------------------------- uniform cubic


def test_uniform_cubic_basis_pieces():
    # against scipy's basis element on knots 0..4; C2 at the joins; sums to 1 on a unit interval
    s = np.linspace(-1, 5, 601)
    elem = SciBSpline.basis_element(np.arange(5.0), extrapolate=False)(s)
    np.testing.assert_allclose(ref.uniform_cubic_basis(s), np.nan_to_num(elem), atol=1e-15)
    h = 1e-4
    for j in (1.0, 2.0, 3.0):
        v = ref.uniform_cubic_basis(np.array([j - 2 * h, j - h, j, j + h, j + 2 * h]))
        d2_left = (v[2] - 2 * v[1] + v[0]) / h**2
        d2_right = (v[4] - 2 * v[3] + v[2]) / h**2
        assert abs(d2_left - d2_right) < 1e-3
    u = np.linspace(0, 1, 11)
    total = sum(ref.uniform_cubic_basis(u + j) for j in range(4))
    np.testing.assert_allclose(total, 1.0, atol=1e-15)


@pytest.mark.parametrize("vshape", [(), (3,)], ids=["scalar", "3"])
def test_uniform_cubic_equals_de_boor(backend, dtype, vshape):
    rng = np.random.default_rng(5)
    n = 12
    t = np.arange(n + 4, dtype=np.float64)
    c = rng.normal(size=(n, *vshape)).astype(dtype)
    x = np.concatenate([rng.uniform(3, n, size(200)), np.arange(3.0, n + 1)]).astype(dtype)
    closed = ref.uniform_cubic_evaluate(c, x)
    check(evaluate(backend, t, c, 3, x), closed, dtype, 3, np.abs(c).max())


# ------------------------------------------------------------ knots, ends, outside, chunks


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_full_multiplicity_knots(backend, dtype, k):
    # clamped ends and an interior knot of multiplicity k+1 (the curve may jump there)
    rng = np.random.default_rng(6000 + k)
    t = np.concatenate([np.zeros(k + 1), [0.25], np.full(k + 1, 0.5), [0.75], np.ones(k + 1)])
    n = t.size - k - 1
    c = rng.normal(size=(n, 2)).astype(dtype)
    x = np.concatenate([np.linspace(0, 1, 33), [0.25, 0.5, 0.75]]).astype(dtype)
    spl = SciBSpline(t, c.astype(np.float64), k)
    check(evaluate(backend, t, c, k, x), spl(x.astype(np.float64)), dtype, k, np.abs(c).max())
    # the derivative spline gets multiplicity k+1 > (k-1)+1: still evaluated correctly
    d = BSpline(t, c, k, backend=backend).derivative()
    assert d.k == k - 1
    want = spl(x.astype(np.float64), 1)  # (scipy's .derivative() refuses this spline)
    check(d(x), want, dtype, k - 1, np.abs(d.c).max())
    # at the jump the right-hand piece is used: value is the first coefficient after it
    at = evaluate(backend, t, c, k, np.array([0.5], dtype=dtype))
    j = int(np.searchsorted(t, 0.5, side="right")) - 1 - k
    np.testing.assert_allclose(at[0], c[j], rtol=0, atol=bound("bspline", dtype, 1, k=k) * 4)


@pytest.mark.parametrize("k", [0, 1, 3, 5])
def test_ends_and_outside(backend, dtype, k):
    rng = np.random.default_rng(7000 + k)
    n = k + 6
    t = random_knots(rng, k, n, interior_repeat=False)
    # unclamped at the ends, so extrapolation extends genuinely non-trivial pieces
    t[: k + 1] = _f32_exact(np.linspace(-0.3, 0, k + 1))
    t[n:] = _f32_exact(np.linspace(1, 1.3, k + 1))
    c = rng.normal(size=(n, 3)).astype(dtype)
    lo, hi = t[k], t[n]
    outside = _f32_exact([lo - 0.2, lo - 1e-3, hi + 1e-3, hi + 0.2])
    ends = np.array([lo, hi])
    x = np.concatenate([outside, ends, t[k : n + 1]]).astype(dtype)
    spl = SciBSpline(t, c.astype(np.float64), k)
    # extrapolate=False: NaN exactly outside [t_k, t_n], the ends belong to the domain
    got = evaluate(backend, t, c, k, x, extrapolate=False)
    want = SciBSpline(t, c.astype(np.float64), k, extrapolate=False)(x.astype(np.float64))
    assert np.isnan(got[:4]).all() and not np.isnan(got[4:]).any()
    check(got, want, dtype, k, np.abs(c).max())
    # the object's default applies when the call does not override it
    s = BSpline(t, c, k, extrapolate=False, backend=backend)
    assert np.isnan(s(x)[:4]).all() and not np.isnan(s(x, extrapolate=True)).any()
    # extrapolate=True: the end polynomial pieces continue (float64: the convex-combination
    # bound does not hold outside, where the de Boor weights leave [0, 1])
    if dtype == np.float64:
        got = evaluate(backend, t, c, k, x)
        np.testing.assert_allclose(got, spl(x), rtol=0, atol=1e-12 * np.abs(spl(x)).max())


@pytest.mark.parametrize("m", [0, 1, 36, 37, 38, 75])
def test_sizes_and_chunks(dtype, m):
    rng = np.random.default_rng(8)
    k, n = 3, 20
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, 3)).astype(dtype)
    x = rng.uniform(0, 1, m).astype(dtype)
    s = BSpline(t, c, k)
    whole = s(x)
    assert whole.shape == (m, 3) and whole.dtype == np.dtype(dtype)
    stats: dict = {}
    chunked = bspline_evaluate_cl(t, c, k, x, chunk=37, stats=stats)
    np.testing.assert_array_equal(chunked, whole)
    assert stats["chunks"] == -(-m // 37)
    np.testing.assert_array_equal(s(x, chunk=37), whole)
    np.testing.assert_array_equal(s(x, chunk=1), whole)
    if m:
        want = SciBSpline(t, c.astype(np.float64), k)(x.astype(np.float64))
        check(whole, want, dtype, k, np.abs(c).max())
    # scalar x gives value_shape, 2-D x gives x.shape + value_shape
    assert s(np.asarray(0.5, dtype=dtype)).shape == (3,)
    assert s(np.zeros((2, 0), dtype=dtype)).shape == (2, 0, 3)


@pytest.mark.parametrize(
    "layout", ["clustered", "offset", "one-interval", "tiny-domain", "many-repeats"]
)
def test_interval_search_hard_knots(dtype, layout):
    # knot layouts that stress the kernel's search table: a wide window, cells narrower than
    # float32 resolution, a single interval, repeated knots at every position
    rng = np.random.default_rng(13)
    k = 3
    if layout == "clustered":
        inner = np.concatenate([0.5 + np.sort(rng.uniform(0, 1e-4, 200)), [0.1, 0.9]])
    elif layout == "offset":
        inner = 1000 + np.sort(rng.uniform(0, 1, 50))
    elif layout == "one-interval":
        inner = np.array([])
    elif layout == "tiny-domain":
        inner = 1 + np.sort(rng.uniform(0, 1e-3, 10))
    else:
        inner = np.repeat(np.sort(rng.uniform(0.1, 0.9, 10)), k)
    inner = np.sort(inner)
    lo = 1000.0 if layout == "offset" else (1.0 if layout == "tiny-domain" else 0.0)
    hi = 1001.0 if layout == "offset" else (1.001 if layout == "tiny-domain" else 1.0)
    t = _f32_exact(np.concatenate([np.full(k + 1, lo), inner, np.full(k + 1, hi)]))
    n = t.size - k - 1
    c = rng.normal(size=(n, 2)).astype(dtype)
    x = np.concatenate([rng.uniform(lo, hi, size(400)), t[k : n + 1]])
    x = rng.permutation(_f32_exact(np.concatenate([x, x + 1e-7 * (hi - lo)]).clip(lo, hi)))
    x = x.astype(dtype)
    got = BSpline(t, c, k)(x)
    want = SciBSpline(t, c.astype(np.float64), k)(x.astype(np.float64))
    check(got, want, dtype, k, np.abs(c).max())


@pytest.mark.parametrize("k", [0, 3])
def test_portable_vector_path(dtype, k, monkeypatch):
    # the lane-by-lane gathers that GPUs and Oclgrind compile, checked here on PoCL too
    import clinterp.bspline as mod

    monkeypatch.setattr(mod, "_FORCE_GENERIC", True)
    rng = np.random.default_rng(12 + k)
    n = 30
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, 3)).astype(dtype)
    x = rng.uniform(-0.05, 1.05, size(203)).astype(dtype)
    got = mod.bspline_evaluate_cl(t, c, k, x, extrapolate=False)
    want = SciBSpline(t, c.astype(np.float64), k, extrapolate=False)(x.astype(np.float64))
    check(got, want, dtype, k, np.abs(c).max())


@pytest.mark.slow
def test_million_points_cubic_3d(dtype):
    rng = np.random.default_rng(9)
    k, n = 3, 1000
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, 3)).astype(dtype)
    x = rng.uniform(0, 1, size(1_000_000)).astype(dtype)  # unsorted
    got = BSpline(t, c, k)(x)
    want = SciBSpline(t, c.astype(np.float64), k)(x.astype(np.float64))
    check(got, want, dtype, k, np.abs(c).max())


# ------------------------------------------------- knots that float32 cannot separate (#9)


def _all_float32(a: float, b: float) -> np.ndarray:
    """Every float32 number in [a, b] (a, b > 0, few of them), as float32."""
    ia = int(np.float32(a).view(np.int32))
    ib = int(np.float32(b).view(np.int32))
    x = np.arange(ia, ib + 1, dtype=np.int32).view(np.float32)
    return x[(x >= a) & (x <= b)]


def _knot_ratio(t: np.ndarray, k: int) -> float:
    """R = max|t| / (shortest non-empty span of the base interval), for "bspline_knot_pairs"."""
    n = t.size - k - 1
    span = np.diff(t[k : n + 1])
    return float(np.abs(t).max() / span[span > 0].min())


def _hard_knots(layout: str, k: int) -> np.ndarray:
    if layout == "offset":  # float32 spacing at 1e6 is 0.0625: ~6 knots per float32 number
        return 1e6 + 0.01 * np.arange(640 + 2 * k)
    # a cluster 1 + 1e-7 j (float32 spacing at 1 is 1.2e-7) among ordinary knots
    inner = np.concatenate([[0.25, 0.5, 0.75, 1.25, 1.5, 1.75], 1 + 1e-7 * np.arange(10)])
    return np.concatenate([np.zeros(k + 1), np.sort(inner), np.full(k + 1, 2.0)])


def _hard_points(layout: str, t: np.ndarray, k: int) -> np.ndarray:
    n = t.size - k - 1
    lo, hi = t[k], t[n]
    if layout == "offset":
        x = _all_float32(lo, hi)  # every float32 of the base interval (~100)
    else:  # every float32 around the cluster, and ordinary points
        rng = np.random.default_rng(17)
        x = np.concatenate([_all_float32(1 - 1e-6, 1 + 2e-6), rng.uniform(lo, hi, 200)])
    x = np.concatenate([x, [lo, hi]]).astype(np.float32)
    return x[(x >= lo) & (x <= hi)]  # (lo, hi rounded to float32 may fall outside)


@pytest.mark.parametrize("nu", [0, 1])
@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("layout", ["offset", "clustered"])
def test_float32_knots_float32_cannot_separate(backend, layout, k, nu):
    # float32 data on knots that float32 cannot hold apart: the kernel passes them as
    # compensated float32 pairs; the result must meet the derived float32 bound against scipy in
    # float64 (float64 knots, the float32 points and coefficients), where rounding the knots to
    # float32 (the old kernel) is off by about max|c|
    t = _hard_knots(layout, k)
    n = t.size - k - 1
    rng = np.random.default_rng(31 + k)
    c = rng.normal(size=(n, 3)).astype(np.float32)
    x = _hard_points(layout, t, k)
    x64 = x.astype(np.float64)
    want = SciBSpline(t, c.astype(np.float64), k)(x64, nu)
    s = BSpline(t, c, k, backend=backend)
    got = s(x, nu)
    assert got.dtype == np.float32
    scale = float(np.abs(ref.bspline_derivative_coefficients(t, c, k, nu)[1]).max())
    ratio = _knot_ratio(t, k)
    assert ratio > 1e7  # the knots are genuinely below float32 resolution
    assert_close(got, want, "bspline_knot_pairs", np.float32, scale=scale, k=k - nu, ratio=ratio)
    if nu:  # the derivative object (float32 coefficients) evaluates the same values
        d = s.derivative(nu)
        assert d.c.dtype == np.float32
        np.testing.assert_array_equal(d(x), got)
    # the old approach, knots rounded to float32, fails that bound by far: not vacuous
    t32 = t.astype(np.float32).astype(np.float64)
    naive = SciBSpline(t32, c.astype(np.float64), k)(x64, nu)
    tol = bound("bspline_knot_pairs", np.float32, scale, k=k - nu, ratio=ratio)
    assert np.abs(naive - want).max() > 1000 * tol
    # float64: knots exact, the plain kernel, about 1e-12 relative
    got64 = BSpline(t, c.astype(np.float64), k, backend=backend)(x64, nu)
    check(got64, want, np.float64, k - nu, scale)


@pytest.mark.parametrize("k", [1, 3])
def test_float32_knot_pairs_outside_and_chunks(k):
    # extrapolate=False: NaN exactly outside [t_k, t_n] (float32 points next to the ends);
    # chunked launches give the same bits
    t = _hard_knots("offset", k)
    n = t.size - k - 1
    c = np.random.default_rng(41).normal(size=(n, 2)).astype(np.float32)
    lo, hi = t[k], t[n]
    x = np.concatenate([_all_float32(lo - 0.2, hi + 0.2), [lo, hi]]).astype(np.float32)
    got = bspline_evaluate_cl(t, c, k, x, extrapolate=False)
    want = SciBSpline(t, c.astype(np.float64), k, extrapolate=False)(x.astype(np.float64))
    assert np.isnan(got).any()
    assert_close(got, want, "bspline_knot_pairs", np.float32, scale=float(np.abs(c).max()),
                 k=k, ratio=_knot_ratio(t, k))
    np.testing.assert_array_equal(bspline_evaluate_cl(t, c, k, x, extrapolate=False, chunk=7), got)


@pytest.mark.parametrize("k", [0, 3])
def test_float32_pair_path_equals_plain_path_on_float32_knots(k, monkeypatch):
    # knots that float32 holds exactly have lo = 0: the host then compiles the plain kernel, and
    # the pair kernel gives the same bits (both vector paths, tail items included)
    import clinterp.bspline as mod

    rng = np.random.default_rng(51 + k)
    n = 25
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, 3)).astype(np.float32)
    x = rng.uniform(-0.05, 1.05, 203).astype(np.float32)
    for generic in (False, True):
        monkeypatch.setattr(mod, "_FORCE_GENERIC", generic)
        monkeypatch.setattr(mod, "_FORCE_PAIRS", False)
        plain = mod.bspline_evaluate_cl(t, c, k, x, extrapolate=False)
        monkeypatch.setattr(mod, "_FORCE_PAIRS", True)
        pairs = mod.bspline_evaluate_cl(t, c, k, x, extrapolate=False)
        np.testing.assert_array_equal(pairs.view(np.uint32), plain.view(np.uint32))


def test_float32_unresolved_knots_warn():
    # two distinct float64 knots with the same compensated pair (the low part would need more
    # than 24 bits): a warning names them; ordinary knots give none
    k = 2
    a = 1 + 2.0**-25
    t = np.array([0, 0, 0, 0.5, a, a + 2.0**-52, 1.5, 2, 2, 2])
    c = np.arange(t.size - k - 1, dtype=np.float32)
    x = np.linspace(0, 2, 9, dtype=np.float32)
    with pytest.warns(RuntimeWarning, match=r"knot spans t\[4\]\.\.t\[5\] are not resolved"):
        BSpline(t, c, k)(x)
    with pytest.warns(RuntimeWarning, match=r"t\[4\]\.\.t\[5\]"):  # derivative: same indices
        BSpline(t, c, k)(x, 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tc = _hard_knots("clustered", k)
        BSpline(tc, np.ones(tc.size - k - 1, np.float32), k)(x)
        BSpline(t, c.astype(np.float64), k)(x)  # float64: nothing to warn about
    with pytest.raises(ValueError, match=r"beyond the float32 range"):
        BSpline([0, 0, 1, 1e39], np.ones(2, np.float32), 1)(np.float32([0.5]))


# ---------------------------------------------------------------------- class and dtypes


def test_class_attributes_and_derivative(backend):
    rng = np.random.default_rng(10)
    k, n = 3, 9
    t = random_knots(rng, k, n, interior_repeat=False)  # scipy's .derivative() needs C^(k-1)
    c = rng.normal(size=(n, 2))
    s = BSpline(t, c, k, backend=backend)
    assert s.k == k and s.extrapolate is True and s.t.dtype == np.float64
    np.testing.assert_array_equal(s.t, t)
    np.testing.assert_array_equal(s.c, c)
    assert "k=3" in repr(s)
    x = inside_points(rng, t, k, 30)
    for nu in range(0, k + 1):
        d = s.derivative(nu)
        ds = SciBSpline(t, c, k).derivative(nu) if nu else SciBSpline(t, c, k)
        assert d.k == k - nu and d.t.size == ds.t.size
        np.testing.assert_allclose(d(x), ds(x), rtol=0, atol=1e-11 * np.abs(ds(x)).max())
        np.testing.assert_allclose(s(x, nu), ds(x), rtol=0, atol=1e-11 * np.abs(ds(x)).max())


@pytest.mark.parametrize("nu", [1, 2])
def test_derivative_keeps_the_dtype(backend, dtype, nu):
    # the rule of every method that returns a new curve (as Bezier's): coefficients computed in
    # float64 and rounded once to the dtype of c; values within the bound of that dtype
    rng = np.random.default_rng(60 + nu)
    k, n = 3, 12
    t = random_knots(rng, k, n)
    c = rng.normal(size=(n, 3)).astype(dtype)
    d = BSpline(t, c, k, backend=backend).derivative(nu)
    cd = ref.bspline_derivative_coefficients(t, c.astype(np.float64), k, nu)[1]
    assert d.c.dtype == np.dtype(dtype) and d.k == k - nu
    np.testing.assert_array_equal(d.c, cd.astype(dtype))
    x = inside_points(rng, t, k, 50).astype(dtype)
    want = SciBSpline(t, c.astype(np.float64), k)(x.astype(np.float64), nu)
    check(d(x), want, dtype, k - nu, np.abs(cd).max())


def test_dtype_promotion():
    t = [0, 0, 0, 1, 2, 2, 2]
    c32 = np.arange(4, dtype=np.float32)
    x32 = np.array([0.5, 1.5], dtype=np.float32)
    for be in ("numpy", "opencl"):
        assert BSpline(t, c32, 2, backend=be)(x32).dtype == np.float32
        assert BSpline(t, c32, 2, backend=be)(x32.astype(np.float64)).dtype == np.float64
        assert BSpline(t, c32.astype(np.float64), 2, backend=be)(x32).dtype == np.float64
        assert BSpline(t, [0, 1, 2, 3], 2, backend=be)([1, 2]).dtype == np.float64


def test_reference_derivative_coefficients_vs_scipy():
    rng = np.random.default_rng(11)
    k, n = 4, 10
    t = random_knots(rng, k, n, interior_repeat=False)  # scipy's .derivative() needs C^(k-1)
    c = rng.normal(size=(n, 3))
    for nu in range(0, k + 1):
        td, cd, kd = ref.bspline_derivative_coefficients(t, c, k, nu)
        sd = SciBSpline(t, c, k).derivative(nu) if nu else SciBSpline(t, c, k)
        assert kd == sd.k
        np.testing.assert_array_equal(td, sd.t)
        np.testing.assert_allclose(cd, sd.c[: cd.shape[0]], rtol=1e-12, atol=1e-12)
    td, cd, kd = ref.bspline_derivative_coefficients(t, c, k, k + 2)
    assert kd == 0 and not cd.any() and cd.shape == (1, 3)


# ----------------------------------------------------------------------------- bad arguments


T3 = [0, 0, 0, 0, 0.5, 1, 1, 1, 1]
C3 = np.zeros(5)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"t": T3, "c": np.zeros(4), "k": 3}, ValueError, r"c must have .* 5 rows, got shape"),
        ({"t": T3, "c": np.float64(1.0), "k": 3}, ValueError, r"c must have at least 1 dim"),
        ({"t": [0, 0, 0, 0, 1, 0.5, 1, 1, 1], "c": C3, "k": 3}, ValueError, r"non-decreasing"),
        ({"t": [0, 0, 1, 1], "c": np.zeros(0), "k": 3}, ValueError, r"at least 2k\+2 = 8 knots"),
        ({"t": [], "c": np.zeros(0), "k": 1}, ValueError, r"at least 2k\+2 = 4 knots, got 0"),
        ({"t": [0, 0, 0, 0, np.nan, 1, 1, 1, 1], "c": C3, "k": 3}, ValueError, r"t must be finite"),
        ({"t": np.zeros((3, 3)), "c": C3, "k": 3}, ValueError, r"t must have 1 dim"),
        ({"t": T3, "c": C3, "k": 2.5}, TypeError, r"k must be an integer, got 2.5"),
        ({"t": T3, "c": C3, "k": -1}, ValueError, r"k must be in \[0, 25\], got -1"),
        ({"t": T3, "c": C3, "k": 26}, ValueError, r"k must be in \[0, 25\], got 26"),
        ({"t": T3, "c": [1, 2, np.inf, 4, 5], "k": 3}, ValueError, r"c must be finite"),
        ({"t": T3, "c": C3.astype(complex), "k": 3}, TypeError, r"c must hold real numbers"),
        ({"t": [0, 0, 0, 0, 0, 1, 1, 1, 1], "c": C3, "k": 3}, ValueError, r"multiplicity above"),
        ({"t": T3, "c": C3, "k": 3, "extrapolate": "Periodic"}, ValueError,
         r"extrapolate must be True, False or 'periodic', got 'Periodic'"),
        ({"t": T3, "c": C3, "k": 3, "extrapolate": 1}, TypeError, r"extrapolate must be True"),
        ({"t": T3, "c": C3, "k": 3, "backend": "cuda"}, ValueError, r"backend must be one of"),
    ],
    ids=[
        "c-rows", "c-0d", "decreasing", "too-few-knots", "empty-knots", "nan-knot", "t-2d",
        "k-float", "k-neg", "k-big", "c-inf", "c-complex", "multiplicity", "periodic-typo",
        "extrap-type", "backend",
    ],
)
def test_constructor_rejects(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        BSpline(**kwargs)


@pytest.mark.parametrize(
    ("args", "kwargs", "exc", "match"),
    [
        (([0.5, np.nan],), {}, ValueError, r"x must be finite: 1 of 2"),
        (([0.5, np.inf],), {}, ValueError, r"x must be finite"),
        (([0.5],), {"nu": -1}, ValueError, r"nu must be >= 0, got -1"),
        (([0.5],), {"nu": 1.5}, TypeError, r"nu must be an integer, got 1.5"),
        (([0.5],), {"extrapolate": "no"}, ValueError,
         r"extrapolate must be True, False or 'periodic', got 'no'"),
        (([0.5],), {"backend": "gpu"}, ValueError, r"backend must be one of"),
        (([0.5],), {"chunk": 0}, ValueError, r"chunk must be >= 1, got 0"),
        ((["a"],), {}, TypeError, r"x must hold real numbers"),
        (([[0.5], [0.1, 0.2]],), {}, ValueError, r"x must be an array of real numbers"),
        (([0.5],), {"device": 1.5}, TypeError, r"device must be None, an index"),
    ],
    ids=["x-nan", "x-inf", "nu-neg", "nu-float", "extrap", "backend", "chunk", "x-str",
         "x-ragged", "device"],
)
def test_call_rejects(args, kwargs, exc, match):
    s = BSpline(T3, C3, 3)
    with pytest.raises(exc, match=match):
        s(*args, **kwargs)


def test_kernel_twin_and_reference_reject_like_the_class():
    for fn in (ref.bspline_evaluate, bspline_evaluate_cl):
        with pytest.raises(ValueError, match=r"c must have .* 5 rows"):
            fn(T3, np.zeros(6), 3, [0.5])
        with pytest.raises(ValueError, match=r"x must be finite"):
            fn(T3, C3, 3, [np.nan])
        with pytest.raises(TypeError, match=r"nu must be an integer"):
            fn(T3, C3, 3, [0.5], nu=0.5)


def test_derivative_and_farin_reject():
    s = BSpline(T3, C3, 3)
    with pytest.raises(ValueError, match=r"nu must be in \[0, 3\], got 4"):
        s.derivative(4)
    with pytest.raises(ValueError, match=r"D must be in \[1, 25\], got 0"):
        BSpline.from_farin([0, 1], [1, 2], 0)
    with pytest.raises(ValueError, match=r"at least 2D = 6 values .* got 4"):
        clinterp.farin_to_standard_knots([0, 0, 1, 1], 3)
    with pytest.raises(ValueError, match=r"c must have len\(u\) - D \+ 1 = 5 - 2 \+ 1 = 4 rows"):
        ref.de_boor_farin([0, 0, 1, 1, 1], np.zeros(3), 2, [0.5])
    with pytest.raises(ValueError, match=r"non-decreasing"):
        clinterp.farin_to_standard_knots([0, 1, 0.5, 1], 2)
    with pytest.raises(ValueError, match=r"j must be in \[0, 4\], got 5"):
        ref.cox_de_boor(T3, 3, 5, [0.5])
    with pytest.raises(ValueError, match=r"x must lie in the base interval \[3, 5\]"):
        ref.uniform_cubic_evaluate(np.zeros(5), [2.0])
    with pytest.raises(ValueError, match=r"at least 4 rows"):
        ref.uniform_cubic_evaluate(np.zeros(3), [3.0])
