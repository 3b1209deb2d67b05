"""Rational tensor products (NURBS): ``TensorBSpline(..., w=)`` and ``TensorBernstein(..., w=)``.

Every body runs against the numpy reference and the OpenCL kernels (``backend`` fixture) in
float64 and float32 (``dtype`` fixture). Oracles:

- geomdl 5.4 ``NURBS.Surface`` (pure Python, float64): values (``evaluate_list``) and the
  rational derivatives ``derivatives(u, v, order)`` (the NURBS book's A4.4), on float64
  copies of the (float32-rounded) inputs; control points u-major, ``ctrlpts_size_u/v``;
- scipy ``NdBSpline`` on the homogeneous coefficients ``(w c, w)``, the quotient taken here,
  for volumes and 4-D (geomdl has no 4-D);
- exact geometry: a quarter cylinder and a sphere octant (degree 2 with the sqrt(2)/2 weight)
  have radius exactly 1 at every parameter;
- equal weights give the polynomial (hypothesis), and a high-order central difference of the
  values checks the Jacobian.

Tolerances (derived, per point). With ``G`` the float32 growth of the polynomial evaluator
(clinterp.bounds: "tensor_bspline" / "tensor_bernstein"), the homogeneous values ``A`` and ``W``
are within ``G eps S_A`` and ``G eps S_W`` (``S_A = max|w c|``, ``S_W = max w``; the
homogeneous coefficients add one rounding, ``+ eps/2 S_A``), so ``R = A / W`` is within
``eps ((G + 1) S_A + |R| G S_W) / W + eps |R|`` (the division's rounding) to first order;
inside the domain ``W >= min w``. For the derivatives the same first-order propagation through
the Leibniz recursion ``D^m R = (D^m A - sum C(m, j) D^j W D^(m-j) R) / W``, with the
homogeneous derivative bounds ``G eps S_m`` (``S_m`` = max|coefficient| of the derivative
spline), is computed by :func:`_leibniz_tol`. In float64 the oracle (geomdl) has an error of
the same order as ours, so the float64 bound is doubled.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from conftest import size
from geomdl import NURBS
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import NdBSpline

from clinterp import OutsideDomainError, TensorBernstein, TensorBSpline
from clinterp.bounds import EPS, GROWTH
from clinterp.tensor import tensor_bernstein_evaluate_cl, tensor_bspline_evaluate_cl

pytestmark = pytest.mark.kernel

S2 = math.sqrt(0.5)


def _f32(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _clamped_knots(n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """Clamped knots on [0, 1], ``n`` coefficients, random (float32-exact) interior knots."""
    inner = np.sort(_f32(rng.uniform(0.05, 0.95, n - k - 1)))
    return np.concatenate([np.zeros(k + 1), inner, np.ones(k + 1)])


def _nurbs_problem(dtype, rng, shape=(7, 5), k=(3, 2), dim=3):
    """Knots, control points (u-major), weights in [0.5, 2] and parameters, all exactly
    representable in ``dtype``."""
    t = tuple(_clamped_knots(n, kk, rng) for n, kk in zip(shape, k))
    c = _f32(rng.uniform(-2.0, 2.0, (*shape, dim)))
    w = _f32(rng.uniform(0.5, 2.0, shape))
    return t, c.astype(dtype), w.astype(dtype), k


def _geomdl_surface(t, c, w, k) -> NURBS.Surface:
    s = NURBS.Surface()
    s.degree_u, s.degree_v = int(k[0]), int(k[1])
    s.ctrlpts_size_u, s.ctrlpts_size_v = c.shape[0], c.shape[1]
    s.ctrlpts = c.astype(np.float64).reshape(-1, c.shape[-1]).tolist()
    s.weights = w.astype(np.float64).reshape(-1).tolist()
    s.knotvector_u = [float(v) for v in t[0]]
    s.knotvector_v = [float(v) for v in t[1]]
    return s


def _value_tol(dtype, growth, c, w, r):
    """Per-point bound of the rational values (module docstring), inside the domain."""
    eps = EPS[np.dtype(dtype)] * (2.0 if np.dtype(dtype) == np.float64 else 1.0)
    c64, w64 = np.asarray(c, np.float64), np.asarray(w, np.float64)
    nd = w64.ndim
    s_a = float(np.max(np.abs(c64 * w64.reshape(w64.shape + (1,) * (c64.ndim - nd)))))
    s_w = float(w64.max())
    wmin = float(w64.min())
    ra = np.abs(np.asarray(r, np.float64))
    return eps * (((growth + 1) * s_a + ra * growth * s_w) / wmin + ra)


def _hom_derivative_scales(t, c, w, k, nus, box=None):
    """``S_m``: max|coefficient| of the homogeneous derivative splines (or, with ``box``, of the
    Bernstein polynomials on it), for every m <= nus."""
    w64 = np.asarray(w, np.float64)
    c64 = np.asarray(c, np.float64).reshape(*w64.shape, -1)
    hc = np.concatenate([c64 * w64[..., None], w64[..., None]], axis=-1)
    h = TensorBSpline(t, hc, k) if box is None else TensorBernstein(hc, *box)
    out = {}
    for m in itertools.product(*(range(n + 1) for n in nus)):
        d = h.derivative(m) if any(m) else h
        out[m] = (float(np.max(np.abs(d.c[..., :-1]))), float(np.max(np.abs(d.c[..., -1]))))
    return out


def _leibniz_tol(dtype, growth, scales, exact_r, exact_w, nus):
    """First-order error bound of D^nus R by the Leibniz recursion (module docstring).

    ``exact_r[m]`` (points, V) and ``exact_w[m]`` (points,) are float64 oracle values of D^m R
    and D^m W for every m <= nus; ``scales[m]`` = (S_m of A, S_m of W)."""
    eps = EPS[np.dtype(dtype)] * (2.0 if np.dtype(dtype) == np.float64 else 1.0)
    zero = (0,) * len(nus)
    ms = list(itertools.product(*(range(n + 1) for n in nus)))
    w0 = np.abs(exact_w[zero])[:, None]
    err: dict = {}
    for m in ms:
        e = (growth + 1) * eps * scales[m][0] + np.zeros_like(exact_r[m])
        for j in ms:
            if j == zero or any(a > b for a, b in zip(j, m)):
                continue
            coef = math.prod(math.comb(b, a) for a, b in zip(j, m))
            rest = tuple(b - a for a, b in zip(j, m))
            e = e + coef * (np.abs(exact_w[j])[:, None] * err[rest]
                            + growth * eps * scales[j][1] * np.abs(exact_r[rest]))
        e = e + np.abs(exact_r[m]) * growth * eps * scales[zero][1]
        err[m] = e / w0 + 2 * eps * np.abs(exact_r[m])
    return err[tuple(nus)]


def _assert_within(actual, expected, tol, what):
    a = np.asarray(actual, np.float64)
    e = np.asarray(expected, np.float64)
    assert a.shape == e.shape, f"{what}: shape {a.shape} != {e.shape}"
    err = np.abs(a - e)
    bad = err > tol
    if bad.any():
        i = np.unravel_index(int(np.argmax(err - tol)), err.shape)
        bound = np.broadcast_to(tol, err.shape)[i]
        raise AssertionError(f"{what}: {int(bad.sum())} of {bad.size} beyond the bound; worst "
                             f"at {i}: error {err[i]:.3e} > bound {bound:.3e}")


# --------------------------------------------------------------------------------------------
# NURBS surfaces against geomdl
# --------------------------------------------------------------------------------------------


def test_surface_values_match_geomdl(backend, dtype):
    rng = np.random.default_rng(11)
    t, c, w, k = _nurbs_problem(dtype, rng)
    s = _geomdl_surface(t, c, w, k)
    uv = _f32(rng.uniform(0, 1, (size(300, 40), 2)))
    uv[:4] = [[0, 0], [1, 1], [0, 1], [float(t[0][4]), float(t[1][3])]]  # corners, a knot
    expected = np.array(s.evaluate_list(uv.tolist()))
    spl = TensorBSpline(t, c, k, w=w, backend=backend)
    got = spl(uv.astype(dtype))
    assert got.dtype == dtype and got.shape == (uv.shape[0], 3)
    g = GROWTH["tensor_bspline"](ndim=2, ksum=sum(k), ratio=1.0)
    _assert_within(got, expected, _value_tol(dtype, g, c, w, expected), "NURBS values")
    # the corners interpolate the corner control points
    np.testing.assert_allclose(got[0], c[0, 0], rtol=0, atol=4 * EPS[np.dtype(dtype)] * 2)


@pytest.mark.parametrize("nu", [(1, 0), (0, 1), (1, 1), (2, 0), (0, 2), (2, 1), (3, 2)],
                         ids=lambda v: f"nu{v[0]}{v[1]}")
def test_surface_derivatives_match_geomdl(backend, dtype, nu):
    rng = np.random.default_rng(12)
    t, c, w, k = _nurbs_problem(dtype, rng)
    s = _geomdl_surface(t, c, w, k)
    uv = _f32(rng.uniform(0, 1, (size(60, 12), 2)))
    order = sum(nu)
    ders = [s.derivatives(float(p[0]), float(p[1]), order=order) for p in uv]
    spl = TensorBSpline(t, c, k, w=w, backend=backend)
    got = spl(uv.astype(dtype), nu=nu)
    assert got.dtype == dtype
    expected = np.array([d[nu[0]][nu[1]] for d in ders])
    # the bound needs D^m R and D^m W for m <= nu: D^m R from geomdl, D^m W from scipy
    exact_r = {m: np.array([d[m[0]][m[1]] for d in ders])
               for m in itertools.product(range(nu[0] + 1), range(nu[1] + 1))}
    wspl = NdBSpline(t, w.astype(np.float64), k)
    exact_w = {m: wspl(uv, nu=m) for m in exact_r}
    g = GROWTH["tensor_bspline"](ndim=2, ksum=sum(k), ratio=1.0)
    tol = _leibniz_tol(dtype, g, _hom_derivative_scales(t, c, w, k, nu), exact_r, exact_w, nu)
    _assert_within(got, expected, tol, f"NURBS derivative nu={nu}")


def test_surface_jacobian_matches_geomdl(backend, dtype):
    rng = np.random.default_rng(13)
    t, c, w, k = _nurbs_problem(dtype, rng)
    s = _geomdl_surface(t, c, w, k)
    uv = _f32(rng.uniform(0, 1, (size(80, 20), 2)))
    ders = [s.derivatives(float(p[0]), float(p[1]), order=1) for p in uv]
    spl = TensorBSpline(t, c, k, w=w, backend=backend)
    vals, jac = spl.jacobian(uv.astype(dtype), return_values=True)
    assert jac.shape == (uv.shape[0], 3, 2) and jac.dtype == dtype and vals.dtype == dtype
    g = GROWTH["tensor_bspline"](ndim=2, ksum=sum(k), ratio=1.0)
    wspl = NdBSpline(t, w.astype(np.float64), k)
    for a, nu in enumerate([(1, 0), (0, 1)]):
        exact_r = {(0, 0): np.array([d[0][0] for d in ders]),
                   nu: np.array([d[nu[0]][nu[1]] for d in ders])}
        exact_w = {m: wspl(uv, nu=m) for m in exact_r}
        tol = _leibniz_tol(dtype, g, _hom_derivative_scales(t, c, w, k, nu), exact_r,
                           exact_w, nu)
        _assert_within(jac[..., a], exact_r[nu], tol, f"NURBS Jacobian axis {a}")
    _assert_within(vals, np.array([d[0][0] for d in ders]),
                   _value_tol(dtype, g, c, w, np.array([d[0][0] for d in ders])),
                   "Jacobian's values")


def test_rational_bezier_patch_matches_geomdl(backend, dtype):
    """TensorBernstein(w=) on a box = a NURBS with Bezier knots at u = (x - lo) / (hi - lo);
    d/dx = d/du / (hi - lo)."""
    rng = np.random.default_rng(14)
    deg = (3, 4)
    c = _f32(rng.uniform(-1, 1, (deg[0] + 1, deg[1] + 1, 3))).astype(dtype)
    w = _f32(rng.uniform(0.5, 2.0, (deg[0] + 1, deg[1] + 1))).astype(dtype)
    lo, hi = np.array([-1.0, 2.0]), np.array([3.0, 2.5])
    t = tuple(np.r_[np.zeros(d + 1), np.ones(d + 1)] for d in deg)
    s = _geomdl_surface(t, c, w, deg)
    u = _f32(rng.uniform(0, 1, (size(50, 12), 2)))
    x = lo + u * (hi - lo)
    x32 = x.astype(dtype)
    u = (x32.astype(np.float64) - lo) / (hi - lo)  # the parameter of the points as given
    ders = [s.derivatives(float(p[0]), float(p[1]), order=1) for p in u]
    poly = TensorBernstein(c, lo, hi, w=w, backend=backend)
    vals, jac = poly.jacobian(x32, return_values=True)
    g = GROWTH["tensor_bernstein"](ndim=2, dsum=sum(deg), ratio=float(
        np.max(np.maximum(np.abs(lo), np.abs(hi)) / (hi - lo))))
    ev = np.array([d[0][0] for d in ders])
    _assert_within(vals, ev, _value_tol(dtype, g, c, w, ev), "rational Bezier values")
    _assert_within(poly(x32), ev, _value_tol(dtype, g, c, w, ev), "rational Bezier call")
    width = hi - lo
    wpoly = TensorBernstein(w.astype(np.float64), lo, hi, ndim=2, backend="numpy")
    x64 = x32.astype(np.float64)
    for a in range(2):
        nu = (int(a == 0), int(a == 1))
        e = np.array([d[nu[0]][nu[1]] for d in ders]) / width[a]
        exact_r, exact_w = {(0, 0): ev, nu: e}, {(0, 0): wpoly(x64), nu: wpoly(x64, nu=nu)}
        tol = _leibniz_tol(dtype, g, _hom_derivative_scales(None, c, w, None, nu, (lo, hi)),
                           exact_r, exact_w, nu)
        _assert_within(jac[..., a], e, tol, f"rational Bezier Jacobian axis {a}")
        _assert_within(poly(x32, nu=nu), e, tol, f"rational Bezier nu={nu}")


# --------------------------------------------------------------------------------------------
# Exact geometry: radius 1 everywhere
# --------------------------------------------------------------------------------------------


def _quarter_circle():
    return np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]), np.array([1.0, S2, 1.0])


def _cylinder():
    """Quarter cylinder x^2 + y^2 = 1, 0 <= z <= 1: degree (2, 1)."""
    q, wq = _quarter_circle()
    c = np.zeros((3, 2, 3))
    c[:, :, :2] = q[:, None, :]
    c[:, 1, 2] = 1.0
    return c, np.repeat(wq[:, None], 2, axis=1), (2, 1)


def _sphere_octant():
    """Unit-sphere octant as the surface of revolution of a quarter circle: degree (2, 2),
    P_ij = (q_i.x p_j.x, q_i.y p_j.x, p_j.z), w_ij = wq_i wp_j."""
    q, wq = _quarter_circle()
    p = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])  # profile (radius, z)
    c = np.zeros((3, 3, 3))
    for i in range(3):
        for j in range(3):
            c[i, j] = (q[i, 0] * p[j, 0], q[i, 1] * p[j, 0], p[j, 1])
    return c, np.outer(wq, wq), (2, 2)


#: measured max |radius - 1| over 2e4 parameters (PoCL): float64 1.5-2 eps64 (<= 4.4e-16);
#: float32 0.4 eps32 (numpy, float64 inside) and 1.1 (cylinder) / 1.7 (sphere) eps32 = 2.0e-7
#: (kernels; the weight sqrt(2)/2 is itself rounded to float32)
@pytest.mark.parametrize("shape", ["cylinder", "sphere"])
@pytest.mark.parametrize("kind", ["bernstein", "bspline"])
def test_exact_radius(backend, dtype, shape, kind):
    c, w, k = _cylinder() if shape == "cylinder" else _sphere_octant()
    n = size(2000, 64)
    rng = np.random.default_rng(15)
    uv = rng.uniform(0, 1, (n, 2))
    uv[:5] = [[0, 0], [1, 1], [0.5, 0.5], [0, 1], [1, 0]]
    if kind == "bernstein":
        ev = TensorBernstein(c.astype(dtype), w=w.astype(dtype), backend=backend)
    else:
        t = tuple(np.r_[np.zeros(kk + 1), np.ones(kk + 1)] for kk in k)
        ev = TensorBSpline(t, c.astype(dtype), k, w=w.astype(dtype), backend=backend)
    p = ev(uv.astype(dtype)).astype(np.float64)
    radius = np.sqrt(p[:, 0] ** 2 + p[:, 1] ** 2 + (p[:, 2] ** 2 if shape == "sphere" else 0))
    dev = float(np.max(np.abs(radius - 1)))
    eps = EPS[np.dtype(dtype)]
    # float64: the homogeneous sums have relative error ~ (G eps) and the quotient cancels most
    # of it; measured 1 ulp, held to 4 ulp. float32: the weight's own rounding (eps32/2
    # relative) moves the conic off the circle by up to ~eps32, plus the evaluation: 4 eps32.
    assert dev <= 4 * eps, f"{shape} radius deviates by {dev:.3e} ({dev / eps:.2f} eps)"
    if shape == "cylinder":
        np.testing.assert_allclose(p[:, 2], uv.astype(dtype)[:, 1], rtol=0, atol=4 * eps)


# --------------------------------------------------------------------------------------------
# Properties
# --------------------------------------------------------------------------------------------


@given(
    # a few fixed shapes (each is one kernel build), random weights, coefficients and points
    deg=st.sampled_from([(3,), (0, 2), (2, 1, 3)]),
    w0=st.floats(0.1, 10.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_equal_weights_give_the_polynomial(backend, dtype, deg, w0, seed):
    rng = np.random.default_rng(seed)
    c = _f32(rng.uniform(-1, 1, (*(d + 1 for d in deg), 2))).astype(dtype)
    w = np.full(c.shape[:-1], w0, dtype=dtype)
    lo = np.zeros(len(deg))
    hi = np.ones(len(deg)) * 2
    x = rng.uniform(0, 2, (33, len(deg))).astype(dtype)
    plain = TensorBernstein(c, lo, hi, backend=backend)(x)
    rational = TensorBernstein(c, lo, hi, w=w, backend=backend)(x)
    g = GROWTH["tensor_bernstein"](ndim=len(deg), dsum=sum(deg), ratio=1.0)
    # |rational - exact| by the value bound, |plain - exact| <= G eps max|c|
    tol = _value_tol(dtype, g, c, w, plain) + g * EPS[np.dtype(dtype)] * float(np.abs(c).max())
    _assert_within(rational, plain, tol, "equal weights (Bernstein)")
    # and the B-spline: equal weights on a clamped spline with interior knots
    k = tuple(max(d, 1) for d in deg)
    t = tuple(_clamped_knots(kk + 3, kk, rng) for kk in k)
    cs = _f32(rng.uniform(-1, 1, (*(kk + 3 for kk in k), 2))).astype(dtype)
    ws = np.full(cs.shape[:-1], w0, dtype=dtype)
    xs = rng.uniform(0, 1, (33, len(deg))).astype(dtype)
    ps = TensorBSpline(t, cs, k, backend=backend)(xs)
    rs = TensorBSpline(t, cs, k, w=ws, backend=backend)(xs)
    gs = GROWTH["tensor_bspline"](ndim=len(deg), ksum=sum(k), ratio=1.0)
    tol = _value_tol(dtype, gs, cs, ws, ps) + gs * EPS[np.dtype(dtype)] * float(np.abs(cs).max())
    _assert_within(rs, ps, tol, "equal weights (B-spline)")


@given(seed=st.integers(0, 2**32 - 1))
def test_scaling_all_weights_changes_nothing(backend, seed):
    """R is homogeneous of degree 0 in w (float64; a power of two scales exactly)."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, (4, 3, 3))
    w = rng.uniform(0.5, 2, (4, 3))
    x = rng.uniform(0, 1, (17, 2))
    a = TensorBernstein(c, w=w, backend=backend)(x, nu=(1, 1))
    b = TensorBernstein(c, w=8 * w, backend=backend)(x, nu=(1, 1))
    np.testing.assert_array_equal(a, b)


def test_jacobian_central_differences(backend):
    """float64 Jacobian against a 4th-order central difference of the values, h = 2e-4
    (truncation ~ h^4 |f^(5)| / 30, rounding ~ eps |f| / h: together below 1e-9)."""
    rng = np.random.default_rng(16)
    t, c, w, k = _nurbs_problem(np.float64, rng, shape=(6, 6), k=(3, 3))
    spl = TensorBSpline(t, c, k, w=w, backend=backend)
    # points away from the knots (the difference stencil stays on one polynomial piece)
    x = rng.uniform(0.1, 0.9, (size(100, 16), 2))
    knots = np.unique(np.concatenate(t))
    h = 2e-4
    far = np.all(np.min(np.abs(x[:, :, None] - knots[None, None, :]), axis=2) > 2.5 * h,
                 axis=1)
    x = x[far]
    jac = spl.jacobian(x)
    for a in range(2):
        e = np.zeros(2)
        e[a] = h
        fd = (8 * (spl(x + e) - spl(x - e)) - (spl(x + 2 * e) - spl(x - 2 * e))) / (12 * h)
        np.testing.assert_allclose(jac[..., a], fd, rtol=0, atol=1e-9 * max(1, np.abs(fd).max()))
    # and the Jacobian equals the Leibniz path nu = e_a (two different algorithms)
    for a in range(2):
        nu = tuple(int(b == a) for b in range(2))
        np.testing.assert_allclose(jac[..., a], spl(x, nu=nu), rtol=0,
                                   atol=1e-13 * np.abs(jac).max())


# --------------------------------------------------------------------------------------------
# Volumes, 4-D, many components: against scipy NdBSpline on the homogeneous coefficients
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k,vshape", [((2, 3, 1), (2, 2)), ((1, 2, 1, 2), ()),
                                      ((3,), (20,)), ((2, 2), (17,))],
                         ids=["vol_v2x2", "4d_scalar", "curve_v20", "surf_v17"])
def test_against_scipy_homogeneous(backend, dtype, k, vshape):
    rng = np.random.default_rng(17)
    nd = len(k)
    shape = tuple(kk + 2 for kk in k)
    t = tuple(_clamped_knots(n, kk, rng) for n, kk in zip(shape, k))
    c = _f32(rng.uniform(-1, 1, (*shape, *vshape)))
    w = _f32(rng.uniform(0.5, 2.0, shape))
    x = _f32(rng.uniform(0, 1, (size(101, 19), nd)))
    nv = int(np.prod(vshape, dtype=int))
    a_spl = NdBSpline(t, c.reshape(*shape, nv) * w[..., None], k)
    w_spl = NdBSpline(t, w, k)
    av, wv = a_spl(x), w_spl(x)
    expected = (av / wv[:, None]).reshape((x.shape[0], *vshape))
    spl = TensorBSpline(t, c.astype(dtype), k, w=w.astype(dtype), backend=backend)
    got = spl(x.astype(dtype))
    assert got.shape == expected.shape and got.dtype == dtype
    g = GROWTH["tensor_bspline"](ndim=nd, ksum=sum(k), ratio=1.0)
    _assert_within(got, expected, _value_tol(dtype, g, c, w, expected), "values")
    vals, jac = spl.jacobian(x.astype(dtype), return_values=True)
    assert jac.shape == (*expected.shape, nd)
    _assert_within(vals, expected, _value_tol(dtype, g, c, w, expected), "jacobian values")
    for a in range(nd):
        nu = tuple(int(b == a) for b in range(nd))
        r1 = ((a_spl(x, nu=nu) - av / wv[:, None] * w_spl(x, nu=nu)[:, None]) / wv[:, None])
        r1 = r1.reshape(expected.shape)
        exact_r = {(0,) * nd: expected.reshape(x.shape[0], nv), nu: r1.reshape(x.shape[0], nv)}
        exact_w = {(0,) * nd: wv, nu: w_spl(x, nu=nu)}
        tol = _leibniz_tol(dtype, g, _hom_derivative_scales(t, c, w, k, nu), exact_r,
                           exact_w, nu).reshape(expected.shape)
        _assert_within(jac[..., a], r1, tol, f"jacobian axis {a}")


def test_twins_take_weights(backend):
    """The module-level OpenCL twins take w= like the reference (float64)."""
    rng = np.random.default_rng(18)
    c = rng.uniform(-1, 1, (3, 4, 2))
    w = rng.uniform(0.5, 2, (3, 4))
    x = rng.uniform(0, 1, (37, 2))
    ref = TensorBernstein(c, w=w, backend="numpy")(x)
    np.testing.assert_allclose(tensor_bernstein_evaluate_cl(c, [0, 0], [1, 1], x, w=w), ref,
                               rtol=0, atol=1e-14)
    t = (np.r_[0, 0, 0, 1, 1, 1.0], np.r_[0, 0, 0, 0, 1, 1, 1, 1.0])
    ref = TensorBSpline(t, c, (2, 3), w=w, backend="numpy")(x)
    np.testing.assert_allclose(tensor_bspline_evaluate_cl(t, c, (2, 3), x, w=w), ref,
                               rtol=0, atol=1e-14)


# --------------------------------------------------------------------------------------------
# Outside rules (TensorBernstein), extrapolate (TensorBSpline)
# --------------------------------------------------------------------------------------------


def test_outside_rules(backend, dtype):
    rng = np.random.default_rng(19)
    c = _f32(rng.uniform(-1, 1, (3, 4, 3))).astype(dtype)
    w = _f32(rng.uniform(0.5, 2, (3, 4))).astype(dtype)
    lo, hi = np.array([0.0, 1.0]), np.array([2.0, 2.0])
    x = np.array([[1.0, 1.5], [-0.5, 1.5], [1.0, 2.25], [2.5, 0.5]], dtype=dtype)
    p = TensorBernstein(c, lo, hi, w=w, backend=backend)
    inside = np.array([True, False, False, False])
    v, n_out = p(x, outside="nan", return_outside=True)
    assert n_out == 3
    assert np.isnan(v[~inside]).all() and np.isfinite(v[inside]).all()
    clamped = np.clip(x.astype(np.float64), lo, hi).astype(dtype)
    tol = 8 * 64 * EPS[np.dtype(dtype)]
    np.testing.assert_allclose(p(x, outside="clamp"), p(clamped), rtol=0, atol=tol)
    # the derivative along a clamped axis is 0; along the other, that of the clamped point
    d = p(x, nu=(1, 0), outside="clamp")
    assert (d[1] == 0).all() and (d[3] == 0).all()
    np.testing.assert_allclose(d[2], p(clamped, nu=(1, 0))[2], rtol=0, atol=tol * 8)
    jc = p.jacobian(x, outside="clamp")
    assert (jc[1, :, 0] == 0).all() and (jc[2, :, 1] == 0).all()
    assert np.isnan(p.jacobian(x, outside="nan")[~inside]).all()
    with pytest.raises(OutsideDomainError):
        p(x, outside="raise")
    with pytest.raises(OutsideDomainError):
        p(x, nu=(0, 1), outside="raise")
    # B-spline: extrapolate=False gives NaN outside the base interval
    t = (np.r_[0, 0, 0, 1, 1, 1.0], np.r_[0, 0, 0, 0, 1, 1, 1, 1.0])
    s = TensorBSpline(t, c, (2, 3), w=w, extrapolate=False, backend=backend)
    xs = np.array([[0.5, 0.5], [1.5, 0.5]], dtype=dtype)
    v = s(xs)
    assert np.isfinite(v[0]).all() and np.isnan(v[1]).all()
    assert np.isnan(s.jacobian(xs)[1]).all()


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def test_bad_weights_rejected():
    c = np.ones((3, 4, 2))
    t = (np.r_[0, 0, 0, 1, 1, 1.0], np.r_[0, 0, 0, 0, 1, 1, 1, 1.0])
    for cls, args in ((TensorBernstein, (c,)), (TensorBSpline, (t, c, (2, 3)))):
        with pytest.raises(ValueError, match=r"w must have the shape.*\(3, 4\).*\(4, 3\)"):
            cls(*args, w=np.ones((4, 3)), ndim=2) if cls is TensorBernstein else cls(
                *args, w=np.ones((4, 3)))
        bad = np.ones((3, 4))
        bad[1, 2] = 0.0
        with pytest.raises(ValueError, match=r"weights must be > 0.*w\[1, 2\] = 0.0"):
            cls(*args, w=bad)
        bad[1, 2] = -1.0
        with pytest.raises(ValueError, match="> 0"):
            cls(*args, w=bad)
        bad[1, 2] = np.nan
        with pytest.raises(ValueError, match="w"):
            cls(*args, w=bad)
        bad[1, 2] = np.inf
        with pytest.raises(ValueError, match="w"):
            cls(*args, w=bad)
        with pytest.raises(TypeError):
            cls(*args, w=np.full((3, 4), 1 + 1j))
        ev = cls(*args, w=np.ones((3, 4)))
        with pytest.raises(NotImplementedError, match="rational"):
            ev.derivative((1, 0))
        with pytest.raises(NotImplementedError, match="rational"):
            ev.integrate()
        assert "rational" in repr(ev)
    with pytest.raises(ValueError, match="w must have the shape"):
        tensor_bernstein_evaluate_cl(c, [0, 0], [1, 1], np.zeros((1, 2)), w=np.ones(3))
    with pytest.raises(ValueError, match="w must have the shape"):
        tensor_bspline_evaluate_cl(t, c, (2, 3), np.zeros((1, 2)), w=np.ones(3))


def test_dtype_follows_weights(backend):
    """float32 c and x with float64 weights give float64, as numpy promotes."""
    c = np.ones((2, 2, 3), dtype=np.float32)
    x = np.full((3, 2), 0.5, dtype=np.float32)
    assert TensorBernstein(c, w=np.ones((2, 2)), backend=backend)(x).dtype == np.float64
    got = TensorBernstein(c, w=np.ones((2, 2), np.float32), backend=backend)(x)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, np.ones((3, 3), np.float32))


# --------------------------------------------------------------------------------------------
# Audit (issue 13): the scale of the weights
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ["bernstein", "bspline"])
def test_weight_scale_is_free(backend, dtype, cls):
    """R is homogeneous of degree 0 in w, so weights of any magnitude must give the result of
    the same weights scaled by a power of two to near 1: bitwise (the homogeneous coefficients
    are normalised by a power of two, which commutes with every rounding). Before, weights
    near 2**120 (float32) or 2**1020 (float64) overflowed ``w c`` to inf (NaN values, or a
    ValueError blaming c), and tiny ones lost the homogeneous values to underflow."""
    rng = np.random.default_rng(31)
    c = _f32(rng.uniform(-1e3, 1e3, (3, 4, 2))).astype(dtype)
    w = _f32(rng.uniform(0.5, 2.0, (3, 4)))
    x = _f32(rng.uniform(-0.2, 1.2, (23, 2))).astype(dtype)
    big = 120 if np.dtype(dtype) == np.float32 else 1020
    t = (np.r_[0, 0, 0, 0.5, 1, 1, 1.0], np.r_[0, 0, 0, 0, 1, 1, 1, 1.0])

    def make(scale):
        ws = (w * scale).astype(dtype)
        if cls == "bernstein":
            return TensorBernstein(c, w=ws, backend=backend)
        return TensorBSpline(t, np.concatenate([c, c[:1]]), (2, 3),
                             w=np.concatenate([ws, ws[:1]]), backend=backend)

    ref = make(1.0)
    r0, j0, n0 = ref(x), ref.jacobian(x), ref(x, nu=(1, 2))
    assert np.isfinite(r0).all() and np.isfinite(j0).all() and np.isfinite(n0).all()
    for e in (big, -big):
        spl = make(2.0 ** e)
        np.testing.assert_array_equal(spl(x), r0)
        np.testing.assert_array_equal(spl.jacobian(x), j0)
        np.testing.assert_array_equal(spl(x, nu=(1, 2)), n0)


def _exact_rational_derivatives(c, w, u, nu):
    """``{m: (D^m R, D^m W)}`` for every ``m <= nu`` at ``u`` on the unit square, exactly
    (fractions), ``R = sum w c B / sum w B``: the Taylor coefficients of ``A`` and ``W`` at
    ``u`` (the Bernstein polynomials expanded about ``u``), then the power series
    ``R = A / W`` from ``W R = A``, order by order."""
    from fractions import Fraction as F

    def mul(a, b):
        out = [F(0)] * (len(a) + len(b) - 1)
        for i, x in enumerate(a):
            for j, y in enumerate(b):
                out[i + j] += x * y
        return out

    def shifted(d, i, u0):  # coefficients in s of B_{d,i}(u0 + s)
        p = [F(math.comb(d, i))]
        for _ in range(i):
            p = mul(p, [u0, F(1)])
        for _ in range(d - i):
            p = mul(p, [1 - u0, F(-1)])
        return p

    (d0, d1), (p, q) = (c.shape[0] - 1, c.shape[1] - 1), nu
    bu = [shifted(d0, i, F(float(u[0]))) for i in range(d0 + 1)]
    bv = [shifted(d1, j, F(float(u[1]))) for j in range(d1 + 1)]
    A = [[F(0)] * (q + 1) for _ in range(p + 1)]
    W = [[F(0)] * (q + 1) for _ in range(p + 1)]
    for i in range(d0 + 1):
        for j in range(d1 + 1):
            wc, cc = F(float(w[i, j])), F(float(c[i, j]))
            for a in range(min(p, d0) + 1):
                for b in range(min(q, d1) + 1):
                    term = bu[i][a] * bv[j][b] * wc
                    W[a][b] += term
                    A[a][b] += term * cc
    R = [[F(0)] * (q + 1) for _ in range(p + 1)]
    for a in range(p + 1):
        for b in range(q + 1):
            s = A[a][b]
            for i in range(a + 1):
                for j in range(b + 1):
                    if i or j:
                        s -= W[i][j] * R[a - i][b - j]
            R[a][b] = s / W[0][0]
    f = math.factorial
    return {(a, b): (R[a][b] * f(a) * f(b), W[a][b] * f(a) * f(b))
            for a in range(p + 1) for b in range(q + 1)}


@pytest.mark.parametrize("nu", [(1, 0), (1, 1), (0, 3), (3, 4), (5, 5)])
def test_leibniz_orders_above_the_degree_exact(backend, nu):
    """float64 ``nu=`` of a rational Bezier patch whose weights vary by 1e6, orders up to and
    above the degrees (2, 3), on a box that scales x, against the exact derivatives
    (fractions, series division), within the module's Leibniz bound (:func:`_leibniz_tol`,
    from the exact ``D^m R`` and ``D^m W``, ``m <= nu``). The derivatives of a rational
    function do not vanish above the degree; here they reach 1e60."""
    rng = np.random.default_rng(41)
    c = rng.standard_normal((3, 4))
    w = np.where(rng.uniform(size=(3, 4)) > 0.5, 1e6, 1.0)
    u = np.array([[0.3, 0.6], [0.9, 0.1], [0.5, 0.5], [0.0, 1.0], [1.0, 0.25]])
    lo, hi = np.array([1.0, -2.0]), np.array([3.0, 0.5])
    ders = [_exact_rational_derivatives(c, w, p, nu) for p in u]
    exact_r, exact_w = {}, {}
    for m in ders[0]:
        scale = float(np.prod((hi - lo) ** np.array(m, dtype=float)))
        exact_r[m] = np.array([[float(d[m][0])] for d in ders]) / scale
        exact_w[m] = np.array([float(d[m][1]) for d in ders]) / scale
    got = TensorBernstein(c, lo, hi, w=w, backend=backend)(lo + u * (hi - lo), nu=nu)
    g = GROWTH["tensor_bernstein"](ndim=2, dsum=5, ratio=float(
        np.max(np.maximum(np.abs(lo), np.abs(hi)) / (hi - lo))))
    scales = _hom_derivative_scales(None, c[..., None], w, None, nu, (lo, hi))
    tol = _leibniz_tol(np.float64, g, scales, exact_r, exact_w, nu)
    _assert_within(got, exact_r[nu][:, 0], tol[:, 0], f"nu={nu}")
