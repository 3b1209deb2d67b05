"""Tensor-product Bernstein and B-spline polynomials (clinterp.tensor, reference.tensor).

Every body runs against the numpy reference and the OpenCL kernels (``backend`` fixture) in
float64 and float32 (``dtype`` fixture). Oracles: scipy.interpolate.NdBSpline (a Bernstein
polynomial on [lo, hi] is a B-spline with Bezier knots), a dense design matrix built from the
explicit binomial formula, exact Fractions, and hypothesis properties. float32 results are held
to the bounds GROWTH["tensor_bernstein"] / GROWTH["tensor_bspline"] (tests/_tol.py), computed at
a scale that includes the growth of the bases outside the box.
"""

from __future__ import annotations

import itertools
from fractions import Fraction
from math import comb, prod

import numpy as np
import pytest
from _tol import assert_close
from conftest import size
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import NdBSpline

from clinterp import OutsideDomainError, TensorBernstein, TensorBSpline
from clinterp.reference.bernstein import bernstein_basis
from clinterp.reference.bspline import bspline_basis
from clinterp.reference.tensor import tensor_bernstein_evaluate, tensor_bspline_evaluate
from clinterp.tensor import tensor_bernstein_evaluate_cl, tensor_bspline_evaluate_cl

pytestmark = pytest.mark.kernel

# (degrees per axis, value shape): N = 1..4, mixed degrees, degree 0 axes, value shapes
CASES = [
    ((3,), ()),
    ((0,), (3,)),
    ((6,), (2, 2)),
    ((1, 3), (2, 2)),
    ((4, 0), ()),
    ((2, 2), (3,)),
    ((5, 5, 5), (3,)),
    ((1, 3, 2), ()),
    ((0, 2, 1), (2, 2)),
    ((2, 1, 3, 1), (3,)),
    ((1, 1, 1, 1), ()),
    ((0, 2, 0, 1), (2, 2)),
]
CASE_IDS = ["d" + "-".join(map(str, d)) + "_v" + "x".join(map(str, v)) for d, v in CASES]


def _f32(a: np.ndarray) -> np.ndarray:
    """Round to float32 and back, so the float64 oracle sees exactly the float32 inputs."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _problem(degrees, vshape, dtype, n, rng, spread=0.1):
    """Coefficients, a box and points (10% outside the box on each side) in ``dtype``."""
    ndim = len(degrees)
    c = rng.standard_normal((*(d + 1 for d in degrees), *vshape))
    lo = _f32(rng.uniform(-2.0, 1.0, ndim))
    hi = _f32(lo + rng.uniform(0.5, 3.0, ndim))
    w = hi - lo
    x = rng.uniform(lo - spread * w, hi + spread * w, (n, ndim))
    if dtype == np.float32:
        c, x = _f32(c), _f32(x)
    return c.astype(dtype), lo, hi, x.astype(dtype)


def _bernstein_scale(c, lo, hi, x, degrees, clamp=False):
    """max|c| times the largest prod_a sum_k |B_{d_a,k}(u_a)| over the points (1 inside the box)."""
    u = (x.astype(np.float64) - lo) / (hi - lo)
    if clamp:
        u = np.clip(u, 0, 1)
    amp = np.ones(u.shape[0])
    for a, d in enumerate(degrees):
        amp *= np.abs(bernstein_basis(d, u[:, a])).sum(axis=-1)
    return float(np.max(np.abs(c))) * float(amp.max(initial=1.0))


def _bezier_knots(degrees, lo, hi):
    return tuple(np.r_[[lo[a]] * (d + 1), [hi[a]] * (d + 1)] for a, d in enumerate(degrees))


def _eval_bernstein(backend, c, lo, hi, x, **kw):
    return TensorBernstein(c, lo, hi, backend=backend)(x, **kw)


# --------------------------------------------------------------------------------------------
# Bernstein: oracles


@pytest.mark.parametrize(("degrees", "vshape"), CASES, ids=CASE_IDS)
def test_bernstein_matches_scipy_ndbspline(backend, dtype, degrees, vshape):
    rng = np.random.default_rng(sum(degrees) * 7 + len(vshape))
    c, lo, hi, x = _problem(degrees, vshape, dtype, 333, rng)
    got = _eval_bernstein(backend, c, lo, hi, x)
    assert got.dtype == dtype
    assert got.shape == (x.shape[0], *vshape)
    want = NdBSpline(_bezier_knots(degrees, lo, hi), c.astype(np.float64), degrees)(
        x.astype(np.float64)
    )
    assert_close(got, want, "tensor_bernstein", dtype,
                 scale=_bernstein_scale(c, lo, hi, x, degrees),
                 ndim=len(degrees), dsum=sum(degrees), ratio=_ratio(lo, hi))


def _ratio(lo, hi):
    return float(np.max(np.maximum(np.abs(lo), np.abs(hi)) / (hi - lo)))


def _dense_design(degrees, u):
    """Rows prod_a binom(d_a, i_a) (1-u_a)^(d_a-i_a) u_a^(i_a), columns in C order of c."""
    cols = []
    for idx in itertools.product(*(range(d + 1) for d in degrees)):
        col = np.ones(u.shape[0])
        for a, (d, i) in enumerate(zip(degrees, idx)):
            col = col * comb(d, i) * (1 - u[:, a]) ** (d - i) * u[:, a] ** i
        cols.append(col)
    return np.stack(cols, axis=1)


@pytest.mark.parametrize(("degrees", "vshape"), CASES, ids=CASE_IDS)
def test_bernstein_matches_dense_design_matrix(backend, dtype, degrees, vshape):
    rng = np.random.default_rng(100 + sum(degrees))
    c, lo, hi, x = _problem(degrees, vshape, dtype, 200, rng)
    got = _eval_bernstein(backend, c, lo, hi, x)
    u = (x.astype(np.float64) - lo) / (hi - lo)
    m = _dense_design(degrees, u)
    nb = prod(d + 1 for d in degrees)
    want = (m @ c.astype(np.float64).reshape(nb, -1)).reshape(x.shape[0], *vshape)
    assert_close(got, want, "tensor_bernstein", dtype,
                 scale=_bernstein_scale(c, lo, hi, x, degrees),
                 ndim=len(degrees), dsum=sum(degrees), ratio=_ratio(lo, hi))


def test_bernstein_exact_fractions(backend, dtype):
    """2-D degrees (2, 1), 2 values, dyadic data: the exact rational value."""
    c = np.array([[[1, -2], [3, 0.5]], [[-1.25, 2], [0, 1]], [[2, 2], [-3, 0.75]]])
    lo, hi = np.array([-1.0, 2.0]), np.array([3.0, 4.0])
    pts = np.array([[-1, 2], [3, 4], [0, 3], [1.5, 2.25], [-2, 5], [2.75, 3.5]])
    got = _eval_bernstein(backend, c.astype(dtype), lo, hi, pts.astype(dtype))

    def exact(p):
        u = [(Fraction(p[a]) - Fraction(lo[a])) / (Fraction(hi[a]) - Fraction(lo[a]))
             for a in range(2)]
        out = []
        for v in range(2):
            s = Fraction(0)
            for i in range(3):
                for j in range(2):
                    s += (Fraction(c[i, j, v]) * comb(2, i) * (1 - u[0]) ** (2 - i) * u[0] ** i
                          * comb(1, j) * (1 - u[1]) ** (1 - j) * u[1] ** j)
            out.append(float(s))
        return out

    want = np.array([exact(p) for p in pts])
    assert_close(got, want, "tensor_bernstein", dtype,
                 scale=_bernstein_scale(c, lo, hi, pts, (2, 1)), ndim=2, dsum=3,
                 ratio=_ratio(lo, hi))
    # the box corners reproduce the corner coefficients
    np.testing.assert_allclose(got[0], c[0, 0], rtol=0, atol=4 * np.finfo(dtype).eps)
    np.testing.assert_allclose(got[1], c[2, 1], rtol=0, atol=4 * np.finfo(dtype).eps)


@given(
    case=st.sampled_from([(3,), (2, 4), (5, 5, 5), (1, 0, 3), (2, 1, 1, 2)]),
    seed=st.integers(0, 2**32 - 1),
)
def test_bernstein_partition_of_unity(backend, dtype, case, seed):
    rng = np.random.default_rng(seed)
    ndim = len(case)
    lo = _f32(rng.uniform(-5, 5, ndim))
    hi = _f32(lo + rng.uniform(0.1, 10, ndim))
    x = rng.uniform(lo, hi, (size(50, 20), ndim)).astype(dtype)
    c = np.ones(tuple(d + 1 for d in case), dtype=dtype)
    got = _eval_bernstein(backend, c, lo, hi, x)
    assert_close(got, np.ones(x.shape[0]), "tensor_bernstein", dtype, scale=1.0,
                 ndim=ndim, dsum=sum(case), ratio=_ratio(lo, hi))


@given(seed=st.integers(0, 2**32 - 1), shift=st.floats(-3, 3))
def test_bernstein_affine_reproduction(backend, dtype, seed, shift):
    """Coefficients c[i, j, k] = A (i/d0, j/d1, k/d2) + b reproduce the affine map (degree
    elevation invariance); mixed degrees."""
    rng = np.random.default_rng(seed)
    degrees = (5, 2, 3)
    lo = _f32(rng.uniform(-1, 1, 3) + shift)
    hi = _f32(lo + rng.uniform(0.5, 2, 3))
    a = rng.standard_normal((3, 2))
    b = rng.standard_normal(2)
    grid = np.stack(np.meshgrid(*(np.arange(d + 1) / d for d in degrees), indexing="ij"), -1)
    c = (grid @ a + b).astype(dtype)
    x = rng.uniform(lo, hi, (size(40, 16), 3)).astype(dtype)
    got = _eval_bernstein(backend, c, lo, hi, x)
    u = (x.astype(np.float64) - lo) / (hi - lo)
    want = u @ a + b
    assert_close(got, want, "tensor_bernstein", dtype,
                 scale=float(np.abs(c).max()) * 2, ndim=3, dsum=10, ratio=_ratio(lo, hi))


# --------------------------------------------------------------------------------------------
# Bernstein: box faces, corners, outside rules and the count


def _face_points(lo, hi, rng):
    """Corners, face centres, interior points, and points just and far outside each face."""
    ndim = lo.size
    corners = np.array(list(itertools.product(*zip(lo, hi))))
    mid = (lo + hi) / 2
    faces = []
    for a in range(ndim):
        for v in (lo[a], hi[a]):
            p = mid.copy()
            p[a] = v
            faces.append(p)
    inside = rng.uniform(lo, hi, (5, ndim))
    outside = []
    for a in range(ndim):
        p = mid.copy()
        p[a] = hi[a] + 0.25 * (hi[a] - lo[a])
        outside.append(p)
        q = mid.copy()
        q[a] = lo[a] - 0.125 * (hi[a] - lo[a])
        outside.append(q)
    corner_out = hi + 0.0625 * (hi - lo)
    pts = np.vstack([corners, np.array(faces), inside, np.array(outside), corner_out[None]])
    n_out = len(outside) + 1
    return pts, n_out


@pytest.mark.parametrize("outside", ["extrapolate", "clamp", "nan", "raise"])
@pytest.mark.parametrize(("degrees", "vshape"), [((3,), ()), ((2, 3), (3,)), ((5, 5, 5), (3,)),
                                                 ((1, 2, 1, 2), (2, 2))],
                         ids=["1d", "2d", "3d555", "4d"])
def test_bernstein_box_faces_and_outside(backend, dtype, degrees, vshape, outside):
    rng = np.random.default_rng(len(degrees))
    ndim = len(degrees)
    c = rng.standard_normal((*(d + 1 for d in degrees), *vshape)).astype(dtype)
    lo = np.array([-1.0, 0.5, 2.0, -4.0][:ndim])
    hi = np.array([1.0, 2.5, 6.0, -3.5][:ndim])
    pts, n_out = _face_points(lo, hi, rng)
    pts = pts.astype(dtype)
    is_out = ((pts < lo) | (pts > hi)).any(axis=1)
    assert is_out.sum() == n_out
    p = TensorBernstein(c, lo, hi, backend=backend)
    if outside == "raise":
        with pytest.raises(OutsideDomainError, match=rf"{n_out} of {len(pts)} points are outside"
                           ) as info:
            p(pts, outside="raise")
        assert info.value.count == n_out
        assert info.value.first_index == int(np.argmax(is_out))
        # the points inside pass
        vals, cnt = p(pts[~is_out], outside="raise", return_outside=True)
        assert cnt == 0
        return
    vals, cnt = p(pts, outside=outside, return_outside=True)
    assert cnt == n_out
    assert vals.shape == (len(pts), *vshape)
    xe = pts.astype(np.float64)
    if outside == "clamp":
        xe = np.clip(xe, lo, hi)
    want = NdBSpline(_bezier_knots(degrees, lo, hi), c.astype(np.float64), degrees)(xe)
    if outside == "nan":
        want[is_out] = np.nan
    assert_close(vals, want, "tensor_bernstein", dtype,
                 scale=_bernstein_scale(c, lo, hi, pts, degrees, clamp=outside == "clamp"),
                 ndim=ndim, dsum=sum(degrees), ratio=_ratio(lo, hi))
    # Bernstein polynomials interpolate the corner coefficients
    ncorner = 2**ndim
    for r, idx in enumerate(itertools.product(*([0, d] for d in degrees))):
        assert r < ncorner
        np.testing.assert_allclose(vals[r], c[idx], rtol=0,
                                   atol=8 * sum(degrees) * np.finfo(dtype).eps * np.abs(c).max())


def test_bernstein_outside_count_is_exact_on_the_boundary(backend, dtype):
    """x == lo / hi is inside; the next representable number outward is outside."""
    lo, hi = np.array([0.0, -2.0, 1.0]), np.array([1.0, 2.0, 1.5])
    c = np.ones((3, 2, 4))
    base = (lo + hi) / 2
    pts = []
    for a in range(3):
        for v, out in ((lo[a], False), (hi[a], False),
                       (np.nextafter(dtype(lo[a]), dtype(-np.inf)), True),
                       (np.nextafter(dtype(hi[a]), dtype(np.inf)), True)):
            p = base.copy()
            p[a] = v
            pts.append((p, out))
    x = np.array([p for p, _ in pts], dtype=dtype)
    vals, cnt = TensorBernstein(c.astype(dtype), lo, hi, backend=backend)(
        x, outside="nan", return_outside=True)
    expect = np.array([o for _, o in pts])
    assert cnt == int(expect.sum()) == 6
    np.testing.assert_array_equal(np.isnan(vals), expect)


# --------------------------------------------------------------------------------------------
# Bernstein: sizes, chunks, shapes


@pytest.mark.parametrize("n", [0, 1, 15, 16, 17, 36, 37, 38, 3 * 37 + 5])
def test_bernstein_sizes_and_chunks(backend, dtype, n):
    """n = 0, 1, around one work-item (16 float32 lanes / 8 float64) and around chunk=37."""
    rng = np.random.default_rng(n)
    degrees, vshape = (2, 3, 1), (3,)
    c, lo, hi, x = _problem(degrees, vshape, dtype, n, rng)
    p = TensorBernstein(c, lo, hi, backend=backend)
    want = NdBSpline(_bezier_knots(degrees, lo, hi), c.astype(np.float64), degrees)(
        x.astype(np.float64)) if n else np.zeros((0, 3))
    for chunk in (None, 37, 1):
        got, cnt = p(x, chunk=chunk, return_outside=True)
        assert got.shape == (n, 3)
        assert cnt == int(((x < lo) | (x > hi)).any(axis=1).sum())
        if n:
            assert_close(got, want, "tensor_bernstein", dtype,
                         scale=_bernstein_scale(c, lo, hi, x, degrees), ndim=3, dsum=6,
                         ratio=_ratio(lo, hi))


def test_bernstein_leading_shape_and_defaults(backend, dtype):
    rng = np.random.default_rng(5)
    c = rng.standard_normal((3, 4, 2, 2)).astype(dtype)
    p = TensorBernstein(c, ndim=2, backend=backend)
    assert p.ndim == 2 and p.degrees == (2, 3) and p.value_shape == (2, 2)
    np.testing.assert_array_equal(p.lo, [0, 0])
    np.testing.assert_array_equal(p.hi, [1, 1])
    assert p.c.dtype == dtype
    x = rng.uniform(0, 1, (2, 5, 2)).astype(dtype)
    got = p(x)
    assert got.shape == (2, 5, 2, 2) and got.dtype == dtype
    flat = p(x.reshape(-1, 2))
    np.testing.assert_array_equal(got.reshape(-1, 2, 2), flat)
    # scalar values: N = c.ndim
    q = TensorBernstein(c[..., 0, 0], backend=backend)
    assert q.ndim == 2 and q.value_shape == ()
    assert q(x).shape == (2, 5)
    # a single point of shape (N,)
    assert q(x[0, 0]).shape == ()
    # mixed dtypes compute in float64
    q64 = TensorBernstein(c[..., 0, 0].astype(np.float64), backend=backend)
    assert q64(x.astype(np.float32)).dtype == np.float64


def test_bernstein_kernel_twin_matches_reference(dtype):
    """Same signature, same results (both checked against scipy above); stats filled."""
    rng = np.random.default_rng(9)
    c, lo, hi, x = _problem((4, 2), (3,), dtype, 101, rng)
    for outside in ("extrapolate", "clamp", "nan"):
        stats: dict = {}
        got = tensor_bernstein_evaluate_cl(c, lo, hi, x, outside, stats=stats)
        want = tensor_bernstein_evaluate(c, lo, hi, x, outside)
        assert_close(got, want.astype(np.float64), "tensor_bernstein", dtype,
                     scale=_bernstein_scale(c, lo, hi, x, (4, 2)), ndim=2, dsum=6,
                     ratio=_ratio(lo, hi))
        assert stats["chunks"] == 1 and stats["kernel_s"] >= 0
        assert stats["n_outside"] == int(((x < lo) | (x > hi)).any(axis=1).sum())


@pytest.mark.parametrize("vshape", [(17,), (5, 7), (0,), (2, 0)], ids=str)
def test_value_shapes_beyond_one_launch_and_empty(backend, dtype, vshape):
    """More than MAX_KERNEL_VALUES (16) components run in several launches; empty values too."""
    rng = np.random.default_rng(4)
    c, lo, hi, x = _problem((2, 3), vshape, dtype, 41, rng)
    got, cnt = TensorBernstein(c, lo, hi, backend=backend)(x, return_outside=True)
    assert got.shape == (41, *vshape) and got.dtype == dtype
    assert cnt == int(((x < lo) | (x > hi)).any(axis=1).sum())
    want = NdBSpline(_bezier_knots((2, 3), lo, hi), c.astype(np.float64), (2, 3))(
        x.astype(np.float64)) if c.size else np.zeros((41, *vshape))
    assert_close(got, want, "tensor_bernstein", dtype,
                 scale=_bernstein_scale(c, lo, hi, x, (2, 3)) if c.size else 1.0, ndim=2,
                 dsum=5, ratio=_ratio(lo, hi))
    t, cb, xb = _bspline_problem(((1, 2), (3, 4), vshape, "clamped"), dtype, 23, rng)
    gotb = TensorBSpline(t, cb, (1, 2), backend=backend)(xb)
    assert gotb.shape == (23, *vshape)
    if cb.size:
        wantb = NdBSpline(t, cb.astype(np.float64), (1, 2))(xb.astype(np.float64))
        scale, ratio = _bspline_scale_amp(t, cb, (1, 2), xb)
        assert_close(gotb, wantb, "tensor_bspline", dtype, scale=scale, ndim=2, ksum=3,
                     ratio=ratio)


@pytest.mark.slow
def test_bernstein_one_million_points_3d_degree5(dtype):
    n = size(10**6)
    rng = np.random.default_rng(1)
    degrees = (5, 5, 5)
    c, lo, hi, x = _problem(degrees, (3,), dtype, n, rng)
    got, cnt = TensorBernstein(c, lo, hi)(x, return_outside=True)
    assert cnt == int(((x < lo) | (x > hi)).any(axis=1).sum())
    want = tensor_bernstein_evaluate(c.astype(np.float64), lo, hi, x.astype(np.float64))
    assert_close(got, want, "tensor_bernstein", dtype,
                 scale=_bernstein_scale(c, lo, hi, x, degrees), ndim=3, dsum=15,
                 ratio=_ratio(lo, hi))


# --------------------------------------------------------------------------------------------
# B-splines


def _knots(rng, n, k, lo, hi, kind):
    """Knot vectors: clamped, clamped with a repeated interior knot, or unclamped uniform."""
    if kind == "uniform":
        return np.linspace(lo, hi, n + k + 1)
    m = n - k - 1  # interior knots
    inner = np.sort(rng.uniform(lo, hi, m))
    if kind == "repeated" and m >= 2:
        inner[m // 2] = inner[m // 2 - 1]
    return np.r_[[lo] * (k + 1), inner, [hi] * (k + 1)]


BSPL_CASES = [
    ((3,), (6,), (), "clamped"),
    ((0,), (4,), (3,), "clamped"),
    ((2,), (7,), (2, 2), "uniform"),
    ((1, 3), (4, 7), (2,), "repeated"),
    ((2, 2), (5, 3), (), "uniform"),
    ((3, 3, 3), (7, 5, 4), (3,), "clamped"),
    ((1, 2, 0), (3, 6, 2), (2, 2), "repeated"),
    ((2, 1, 1, 3), (4, 3, 2, 5), (), "clamped"),
    ((1, 1, 2, 0), (2, 4, 3, 2), (3,), "uniform"),
]
BSPL_IDS = ["k" + "-".join(map(str, k)) + "_" + kind for k, _, _, kind in BSPL_CASES]


def _bspline_problem(case, dtype, npts, rng, spread=0.1):
    ks, ns, vshape, kind = case
    t = tuple(_f32(_knots(rng, n, k, -1.0 + a, 1.0 + 2 * a, kind))
              for a, (k, n) in enumerate(zip(ks, ns)))
    c = rng.standard_normal((*ns, *vshape))
    lo = np.array([tt[k] for tt, k in zip(t, ks)])
    hi = np.array([tt[n] for tt, n in zip(t, ns)])
    w = hi - lo
    x = rng.uniform(lo - spread * w, hi + spread * w, (npts, len(ks)))
    if dtype == np.float32:
        c, x = _f32(c), _f32(x)
    return t, c.astype(dtype), x.astype(dtype)


def _bspline_scale_amp(t, c, ks, x):
    """max|c| * max over points of prod_a sum_j |N_j(x_a)|, and the ratio 1 + (distance
    outside the base interval) / (smallest knot span) of GROWTH["tensor_bspline"]."""
    amp = np.ones(x.shape[0])
    ratio = 1.0
    for a, k in enumerate(ks):
        amp *= np.abs(bspline_basis(t[a], k, x[:, a].astype(np.float64))).sum(axis=-1)
        n = t[a].size - k - 1
        lo, hi = t[a][k], t[a][n]
        span = np.diff(t[a])
        h = span[span > 0].min()
        far = max(0.0, float(lo - x[:, a].min()), float(x[:, a].max() - hi))
        ratio = max(ratio, 1.0 + far / h)
    return float(np.abs(c).max()) * float(amp.max(initial=1.0)), ratio


@pytest.mark.parametrize("case", BSPL_CASES, ids=BSPL_IDS)
@pytest.mark.parametrize("extrapolate", [True, False], ids=["extrap", "noextrap"])
def test_bspline_matches_scipy_ndbspline(backend, dtype, case, extrapolate):
    rng = np.random.default_rng(len(case[0]) * 31 + sum(case[1]))
    ks, _, vshape, _ = case
    t, c, x = _bspline_problem(case, dtype, 300, rng)
    # also the knots themselves and the ends of the base intervals
    extra = np.array([[tt[min(i, tt.size - 1)] for tt in t] for i in range(max(map(len, t)))])
    x = np.vstack([x, extra.astype(dtype)])
    k = ks[0] if len(set(ks)) == 1 else ks
    spl = TensorBSpline(t, c, k, extrapolate=extrapolate, backend=backend)
    assert spl.ndim == len(ks) and spl.k == ks and spl.value_shape == vshape
    got = spl(x)
    assert got.dtype == dtype and got.shape == (x.shape[0], *vshape)
    want = NdBSpline(t, c.astype(np.float64), ks, extrapolate=extrapolate)(x.astype(np.float64))
    scale, ratio = _bspline_scale_amp(t, c, ks, x)
    assert_close(got, want, "tensor_bspline", dtype, scale=scale, ndim=len(ks), ksum=sum(ks),
                 ratio=ratio)
    # the call-time override
    other = spl(x, extrapolate=not extrapolate)
    want_other = NdBSpline(t, c.astype(np.float64), ks, extrapolate=not extrapolate)(
        x.astype(np.float64))
    assert np.isnan(want_other).any() == extrapolate  # some points are outside
    assert_close(other, want_other, "tensor_bspline", dtype, scale=scale, ndim=len(ks),
                 ksum=sum(ks), ratio=ratio)


def test_bspline_exact_fractions(backend, dtype):
    """1 x 2-D linear-by-quadratic spline on dyadic knots: exact rational values by Cox-de
    Boor in Fractions (0/0 := 0, half-open intervals)."""
    t0 = [0, 0, 0.5, 1, 1]  # k=1, n=3
    t1 = [0, 0, 0, 0.25, 1, 1, 1]  # k=2, n=4
    c = np.array([[1, -2, 0.5, 3], [0, 1.5, -1, 2], [2, 0.25, 1, -0.5]])
    pts = np.array([[0, 0], [1, 1], [0.5, 0.25], [0.75, 0.5], [0.125, 0.875], [0.25, 0.0625]])

    def basis(t, k, j, x):
        t = [Fraction(v) for v in t]
        if k == 0:
            n = len(t) - 1
            last = max(i for i in range(n) if t[i] < t[i + 1])
            return Fraction(int(t[j] <= x < t[j + 1] or (j == last and x == t[j + 1])))
        out = Fraction(0)
        if t[j + k] != t[j]:
            out += (x - t[j]) / (t[j + k] - t[j]) * basis(t, k - 1, j, x)
        if t[j + k + 1] != t[j + 1]:
            out += (t[j + k + 1] - x) / (t[j + k + 1] - t[j + 1]) * basis(t, k - 1, j + 1, x)
        return out

    want = []
    for p in pts:
        s = Fraction(0)
        for i in range(3):
            for j in range(4):
                s += (Fraction(c[i, j]) * basis(t0, 1, i, Fraction(p[0]))
                      * basis(t1, 2, j, Fraction(p[1])))
        want.append(float(s))
    got = TensorBSpline((np.array(t0), np.array(t1)), c.astype(dtype), (1, 2),
                        backend=backend)(pts.astype(dtype))
    assert_close(got, np.array(want), "tensor_bspline", dtype, scale=float(np.abs(c).max()),
                 ndim=2, ksum=3, ratio=1.0)


@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["clamped", "uniform", "repeated"]))
def test_bspline_partition_of_unity(backend, dtype, seed, kind):
    rng = np.random.default_rng(seed)
    ks, ns = (2, 3, 1), (5, 6, 3)
    t = tuple(_f32(_knots(rng, n, k, -1.0, 2.0, kind)) for k, n in zip(ks, ns))
    lo = np.array([tt[k] for tt, k in zip(t, ks)])
    hi = np.array([tt[n] for tt, n in zip(t, ns)])
    x = rng.uniform(lo, hi, (size(40, 16), 3)).astype(dtype)
    got = TensorBSpline(t, np.ones(ns, dtype=dtype), ks, backend=backend)(x)
    _, ratio = _bspline_scale_amp(t, np.ones(1), ks, x)
    assert_close(got, np.ones(x.shape[0]), "tensor_bspline", dtype, scale=1.0, ndim=3, ksum=6,
                 ratio=ratio)


@pytest.mark.parametrize("n", [0, 1, 36, 37, 38])
def test_bspline_sizes_and_chunks(backend, dtype, n):
    rng = np.random.default_rng(n)
    case = ((2, 1), (5, 4), (3,), "clamped")
    t, c, x = _bspline_problem(case, dtype, n, rng)
    spl = TensorBSpline(t, c, (2, 1), backend=backend)
    want = (NdBSpline(t, c.astype(np.float64), (2, 1))(x.astype(np.float64)) if n
            else np.zeros((0, 3)))
    scale, ratio = _bspline_scale_amp(t, c, (2, 1), x) if n else (1.0, 1.0)
    for chunk in (None, 37, 1):
        got = spl(x, chunk=chunk)
        assert got.shape == (n, 3)
        assert_close(got, want, "tensor_bspline", dtype, scale=scale, ndim=2, ksum=3,
                     ratio=ratio)
    assert spl(x.reshape(1, n, 2)).shape == (1, n, 3)


def test_bspline_kernel_twin_matches_reference(dtype):
    rng = np.random.default_rng(3)
    case = ((3, 2, 1), (6, 4, 3), (2,), "repeated")
    t, c, x = _bspline_problem(case, dtype, 77, rng)
    for extrapolate in (True, False):
        got = tensor_bspline_evaluate_cl(t, c, (3, 2, 1), x, extrapolate)
        want = tensor_bspline_evaluate(t, c, (3, 2, 1), x, extrapolate)
        scale, ratio = _bspline_scale_amp(t, c, (3, 2, 1), x)
        assert_close(got, want, "tensor_bspline", dtype, scale=scale, ndim=3, ksum=6,
                     ratio=ratio)


@pytest.mark.slow
def test_bspline_one_million_points(dtype):
    n = size(10**6)
    rng = np.random.default_rng(2)
    case = ((3, 3, 3), (8, 8, 8), (3,), "clamped")
    t, c, x = _bspline_problem(case, dtype, n, rng)
    got = TensorBSpline(t, c, 3)(x)
    want = NdBSpline(t, c.astype(np.float64), 3)(x.astype(np.float64))
    scale, ratio = _bspline_scale_amp(t, c, (3, 3, 3), x[:20000])
    assert_close(got, want, "tensor_bspline", dtype, scale=scale * 1.5, ndim=3, ksum=9,
                 ratio=ratio)


# --------------------------------------------------------------------------------------------
# bad arguments (checked before any work, with the argument and shapes in the message)


def _c3():
    return np.zeros((3, 3, 3, 3))


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        (dict(c=np.zeros((3, 3)), lo=[0, 0, 0], hi=[1, 1, 1]), ValueError,
         r"c must have at least N=3 dimensions .* got shape \(3, 3\)"),
        (dict(c=np.zeros((3, 0, 2)), lo=[0, 0], hi=[1, 1]), ValueError,
         r"at least one coefficient per axis, got shape \(3, 0, 2\)"),
        (dict(c=_c3(), lo=[0, 0, 0], hi=[1, 1]), ValueError,
         r"lo and hi must have the same shape, got \(3,\) and \(2,\)"),
        (dict(c=_c3(), lo=[[0, 0, 0]], hi=[[1, 1, 1]]), ValueError,
         r"lo must have 1 dimension\(s\), got shape \(1, 3\)"),
        (dict(c=_c3(), lo=[0, 1, 0], hi=[1, 1, 1]), ValueError,
         r"lo < hi on every axis: axis 1 has lo=1.0 >= hi=1.0"),
        (dict(c=_c3(), lo=[0, 2, 0], hi=[1, 1, 1]), ValueError, r"axis 1 has lo=2.0 >= hi=1.0"),
        (dict(c=_c3(), lo=[0, np.nan, 0], hi=[1, 1, 1]), ValueError, r"lo must be finite"),
        (dict(c=_c3(), lo=[0, 0, 0]), ValueError, r"lo and hi must be given together"),
        (dict(c=_c3(), lo=[0, 0], hi=[1, 1], ndim=3), ValueError,
         r"ndim=3 contradicts the box of 2 dimension"),
        (dict(c=_c3(), ndim=0), ValueError, r"ndim must be >= 1, got 0"),
        (dict(c=_c3(), ndim=5), ValueError, r"c must have at least N=5 dimensions"),
        (dict(c=np.array(1.0)), ValueError, r"at least 1 dimension"),
        (dict(c=_c3().astype(complex)), TypeError, r"c must hold real numbers, got dtype complex"),
        (dict(c=[[1, 2], [3]]), ValueError, r"c must be an array of real numbers"),
        (dict(c=_c3(), backend="cuda"), ValueError, r"backend must be one of"),
        (dict(c=np.full((2, 2), np.inf)), ValueError, r"c must be finite"),
    ],
)
def test_bernstein_constructor_errors(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        TensorBernstein(**kwargs)


@pytest.mark.parametrize(
    ("x", "kw", "exc", "match"),
    [
        (np.zeros((4, 2)), {}, ValueError,
         r"x must have shape \(\.\.\., 3\) .* got shape \(4, 2\)"),
        (np.zeros(()), {}, ValueError, r"x must have shape \(\.\.\., 3\) .* got shape \(\)"),
        (np.array([[0, np.nan, 0]]), {}, ValueError,
         r"x must be finite: 1 of 3 values are NaN or infinite \(first at index \(0, 1\)"),
        (np.array([[0, 0, 0], [0, 0, np.inf]]), {}, ValueError, r"first at index \(1, 2\)"),
        (np.zeros((2, 3), dtype=complex), {}, TypeError, r"x must hold real numbers"),
        (np.zeros((2, 3)), dict(outside="wrap"), ValueError,
         r"outside must be one of \('extrapolate', 'clamp', 'nan', 'raise'\), got 'wrap'"),
        (np.zeros((2, 3)), dict(return_outside=1), TypeError, r"return_outside must be a bool"),
        (np.zeros((2, 3)), dict(chunk=0), ValueError, r"chunk must be >= 1, got 0"),
        (np.zeros((2, 3)), dict(chunk=2.5), TypeError, r"chunk must be an integer"),
        (np.zeros((2, 3)), dict(backend="gpu"), ValueError, r"backend must be one of"),
        (np.array([[0, 0, 2.0]]), dict(outside="raise"), OutsideDomainError,
         r"1 of 1 points are outside the box .*first at flat index 0"),
    ],
)
def test_bernstein_call_errors(backend, x, kw, exc, match):
    p = TensorBernstein(np.zeros((2, 3, 2)), lo=[0, 0, 0], hi=[1, 1, 1], backend=backend)
    with pytest.raises(exc, match=match):
        p(x, **kw)


def test_bernstein_kernel_limits():
    """What the kernels cannot compile is refused with a pointer to backend='numpy'."""
    x5 = np.zeros((2, 5))
    p5 = TensorBernstein(np.ones((2,) * 5))
    with pytest.raises(ValueError, match=r"1 to 4 dimensions, got N=5; use backend='numpy'"):
        p5(x5)
    np.testing.assert_allclose(p5(x5, backend="numpy"), 1.0)
    with pytest.raises(ValueError, match=r"degrees up to 20 per axis, got degree 21 on axis 0"):
        TensorBernstein(np.ones((22, 2)))(np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"at most 10000 coefficients per value component "
                       r"\(prod\(degree \+ 1\)\), got 18522 for degrees \(20, 20, 20, 1\)"):
        TensorBernstein(np.ones((21, 21, 21, 2)))(np.zeros((1, 4)))
    with pytest.raises(ValueError, match=r"x must have shape"):
        tensor_bernstein_evaluate_cl(np.ones((2, 2)), [0, 0], [1, 1], np.zeros((3, 3)))


@pytest.mark.parametrize(
    ("args", "kw", "exc", "match"),
    [
        ((np.r_[0, 0, 1, 1.0], np.zeros(2), 1), {}, TypeError, r"t must be a tuple of N knot"),
        (((), np.zeros(2), 1), {}, ValueError, r"t must hold at least one knot vector"),
        (((np.r_[0, 0, 1, 1.0],), np.zeros(3), 1), {}, ValueError,
         r"len\(t\[0\]\) == c.shape\[0\] \+ k\[0\] \+ 1 = 3 \+ 1 \+ 1 = 5, got shape \(4,\)"),
        (((np.r_[0, 0, 1, 1.0], np.r_[0, 0, 1, 1.0]), np.zeros((2, 2)), (1, 1, 1)), {},
         ValueError, r"k must be an int or have one degree per axis \(2\)"),
        (((np.r_[0, 0, 1, 1.0],), np.zeros(2), -1), {}, ValueError, r"k must be >= 0"),
        (((np.r_[0, 0, 1, 1.0],), np.zeros(2), 1.5), {}, TypeError, r"k must be an integer"),
        (((np.r_[0, 1, 0, 1.0],), np.zeros(2), 1), {}, ValueError,
         r"knots t\[0\] must be non-decreasing"),
        (((np.r_[0, 0, 1, 1.0], np.r_[0, 0, 1, 1.0]), np.zeros(2), 1), {}, ValueError,
         r"c must have at least N=2 dimensions"),
        (((np.r_[0, 0, 1, 1.0],), np.zeros(2), 1), dict(extrapolate="yes"), TypeError,
         r"extrapolate must be a bool"),
        (((np.r_[0, 0, 1, 1.0],), np.zeros(2), 1), dict(backend="x"), ValueError,
         r"backend must be one of"),
        (((np.r_[0, 0, np.nan, 1.0],), np.zeros(2), 1), {}, ValueError, r"t\[0\] must be finite"),
    ],
)
def test_bspline_constructor_errors(args, kw, exc, match):
    with pytest.raises(exc, match=match):
        TensorBSpline(*args, **kw)


@pytest.mark.parametrize(
    ("x", "kw", "exc", "match"),
    [
        (np.zeros((3, 1)), {}, ValueError, r"x must have shape \(\.\.\., 2\)"),
        (np.array([[0.5, np.nan]]), {}, ValueError, r"x must be finite"),
        (np.zeros((1, 2)), dict(extrapolate=None, chunk=-1), ValueError,
         r"chunk must be >= 1, got -1"),
        (np.zeros((1, 2)), dict(extrapolate=2), TypeError, r"extrapolate must be a bool"),
    ],
)
def test_bspline_call_errors(backend, x, kw, exc, match):
    t = (np.r_[0, 0, 1, 1.0], np.r_[0, 0, 0, 1, 1, 1.0])
    spl = TensorBSpline(t, np.zeros((2, 3)), (1, 2), backend=backend)
    with pytest.raises(exc, match=match):
        spl(x, **kw)


def test_bspline_kernel_limits():
    t = tuple(np.r_[0, 0, 1, 1.0] for _ in range(5))
    spl = TensorBSpline(t, np.ones((2,) * 5), 1)
    with pytest.raises(ValueError, match=r"support 1 to 4 dimensions, got N=5"):
        spl(np.zeros((1, 5)))
    np.testing.assert_allclose(spl(np.full((1, 5), 0.5), backend="numpy"), 1.0)


# --------------------------------------------------------------------------------------------
# float32 knots that float32 cannot hold (knots as compensated pairs, TBS_PAIRS)


def _offset_knots(off, h, n, k):
    return np.r_[[off] * (k + 1), off + h * np.arange(1, n), [off + h * n] * (k + 1)]


@pytest.mark.parametrize("kind", ["offset", "clustered"])
def test_bspline_float32_knots_float32_cannot_hold(backend, kind):
    """Knots 1e6 + 0.01 j (and a cluster 1 + 1e-7 j) in float32: the kernel takes them as
    float32 pairs; the former rounding of the knots to float32 misses the bound by far."""
    k = 3
    rng = np.random.default_rng(17)
    if kind == "offset":
        t0 = _offset_knots(1e6, 0.01, 8, k)
        x0 = rng.uniform(1e6, 1e6 + 0.08, 400)
    else:
        t0 = np.r_[[0.0] * 4, 1.0 + 1e-7 * np.arange(1, 6), [2.0] * 4]
        x0 = np.r_[rng.uniform(0, 2, 200), 1.0 + 1e-7 * rng.uniform(0, 6, 200)]
    t = (t0, _offset_knots(-3.0, 0.5, 5, 2))
    ks = (k, 2)
    c = _f32(rng.standard_normal((t[0].size - k - 1, t[1].size - 3, 2)))
    x = np.c_[x0, rng.uniform(-3.0, -0.5, x0.size)].astype(np.float32)
    want = NdBSpline(t, c, ks)(x.astype(np.float64))
    got = TensorBSpline(t, c.astype(np.float32), ks, backend=backend)(x)
    assert got.dtype == np.float32
    h = min(float(np.diff(tt)[np.diff(tt) > 0].min()) for tt in t)
    R = max(float(np.abs(tt).max()) for tt in t) / h
    assert_close(got, want, "tensor_bspline_pairs", np.float32, scale=float(np.abs(c).max()),
                 ndim=2, ksum=sum(ks), ratio=1.0, R=R)
    # not vacuous: with the knots rounded to float32 the same evaluation is far off
    t32 = tuple(tt.astype(np.float32).astype(np.float64) for tt in t)
    if kind == "offset" or len(np.unique(t32[0])) < len(np.unique(t[0])):
        with np.errstate(all="ignore"):
            naive = NdBSpline(t32, c, ks)(x.astype(np.float64))
        with pytest.raises(AssertionError):
            assert_close(naive, want, "tensor_bspline_pairs", np.float32,
                         scale=float(np.abs(c).max()), ndim=2, ksum=sum(ks), ratio=1.0, R=R)
    # the Jacobian kernel takes the same pairs
    jac = TensorBSpline(t, c.astype(np.float32), ks, backend=backend).jacobian(x)
    want_j = NdBSpline(t, c, ks)(x.astype(np.float64), nu=(0, 1))
    assert_close(jac[..., 1], want_j, "tensor_bspline_pairs", np.float32,
                 scale=float(np.abs(c).max()) * 2 * 2 / 0.5, ndim=2, ksum=sum(ks), ratio=1.0,
                 R=R)
