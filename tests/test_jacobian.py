"""Partial derivatives and Jacobians: TensorBernstein / TensorBSpline ``nu=`` and ``.jacobian``,
and the Jacobian of the distortion correction.

Every body runs against the numpy reference (which differentiates the basis) and the OpenCL
kernels (which evaluate the derivative polynomial for ``nu=``, and the values and all first
partials in one pass for ``.jacobian``), in float64 and float32. Oracles:
scipy.interpolate.NdBSpline(..., nu=) (a Bernstein polynomial is a B-spline with Bezier knots),
exact rational arithmetic on the power form, and central differences of the correction.

float32 bounds: GROWTH["tensor_bernstein"] / GROWTH["tensor_bspline"] (tests/_tol.py) at the
scale of the derivative: a first partial along axis a is a combination of the coefficients with
weights ``d/dx_a`` of the basis, whose absolute values sum to at most ``2 d_a / w_a`` (Bernstein,
``w_a = hi_a - lo_a``) or ``2 k_a / h_a`` (B-splines, ``h_a`` the smallest knot span), so
``scale = max|c| * 2 d_a / w_a`` (times the growth of the bases outside the box) for column a.
"""

from __future__ import annotations

from fractions import Fraction
from math import comb

import numpy as np
import pytest
from _tol import assert_close
from conftest import size
from scipy.interpolate import NdBSpline

from clinterp import TensorBernstein, TensorBSpline
from clinterp.fitting import uniform_clamped_knots
from clinterp.reference.tensor import tensor_bernstein_evaluate
from clinterp.tensor import bernstein_derivative_coefficients

pytestmark = pytest.mark.kernel

B_CASES = [((3,), ()), ((2, 4), (3,)), ((5, 5, 5), (3,)), ((0, 2, 1), (2,)),
           ((2, 1, 3, 1), ())]
B_IDS = ["d" + "-".join(map(str, d)) for d, _ in B_CASES]
# nu= builds one program per derivative's degrees: smaller polynomials keep the cold compile
# time of the suite down (the 3-D degree-5 kernels are covered by the Jacobian tests)
NU_CASES = [((3,), ()), ((2, 4), (3,)), ((2, 3, 2), (3,)), ((0, 2, 1), (2,)),
            ((2, 1, 1, 1), ())]
NU_IDS = ["d" + "-".join(map(str, d)) for d, _ in NU_CASES]


def _f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def _bern_problem(degrees, vshape, dtype, n, seed, spread=0.0):
    rng = np.random.default_rng(seed)
    ndim = len(degrees)
    c = _f32(rng.standard_normal((*(d + 1 for d in degrees), *vshape)))
    lo = _f32(rng.uniform(-2.0, 1.0, ndim))
    hi = _f32(lo + rng.uniform(0.5, 3.0, ndim))
    w = hi - lo
    x = _f32(rng.uniform(lo - spread * w, hi + spread * w, (n, ndim)))
    return c.astype(dtype), lo, hi, x.astype(dtype)


def _bezier_knots(degrees, lo, hi):
    return tuple(np.r_[[lo[a]] * (d + 1), [hi[a]] * (d + 1)] for a, d in enumerate(degrees))


def _ratio(lo, hi):
    return float(np.max(np.maximum(np.abs(lo), np.abs(hi)) / (hi - lo)))


def _nus(degrees):
    """Derivative orders to try: each unit vector, a mixed one, and one above a degree."""
    n = len(degrees)
    out = [tuple(int(b == a) for b in range(n)) for a in range(n)]
    out.append(tuple(min(2, d) for d in degrees))
    out.append(tuple(d + 1 if a == 0 else 0 for a, d in enumerate(degrees)))
    return out


# --------------------------------------------------------------------------------------------
# TensorBernstein(..., nu=)


@pytest.mark.parametrize(("degrees", "vshape"), NU_CASES, ids=NU_IDS)
def test_bernstein_nu_matches_scipy(backend, dtype, degrees, vshape):
    c, lo, hi, x = _bern_problem(degrees, vshape, dtype, 257, sum(degrees) + 3)
    p = TensorBernstein(c, lo, hi, backend=backend)
    ref = NdBSpline(_bezier_knots(degrees, lo, hi), c.astype(np.float64), degrees)
    for nu in _nus(degrees):
        got = p(x, nu=nu)
        assert got.dtype == dtype and got.shape == (x.shape[0], *vshape)
        want = ref(x.astype(np.float64), nu=nu)
        dc = bernstein_derivative_coefficients(c, lo, hi, nu)
        assert_close(got, want, "tensor_bernstein", dtype, scale=float(np.abs(dc).max()) + 1e-300,
                     ndim=len(degrees), dsum=sum(degrees), ratio=_ratio(lo, hi))
        # the derivative object is the same polynomial
        d = p.derivative(nu)
        assert d.degrees == tuple(max(dd - m, 0) for dd, m in zip(degrees, nu))
        assert_close(d(x), want, "tensor_bernstein", dtype,
                     scale=float(np.abs(dc).max()) + 1e-300, ndim=len(degrees),
                     dsum=sum(degrees), ratio=_ratio(lo, hi))


def _power_form(c1d_tensor, degrees):
    """Exact power-basis coefficients in u of a tensor Bernstein polynomial (one component):
    B_{i,d}(u) = sum_j C(d,i) C(d-i,j) (-1)^j u^(i+j)."""
    out = {}
    for idx in np.ndindex(*(d + 1 for d in degrees)):
        terms = [{}]
        for a, i in enumerate(idx):
            d = degrees[a]
            new = []
            for t in terms:
                for j in range(d - i + 1):
                    e = dict(t)
                    e[a] = i + j
                    e["w"] = t.get("w", Fraction(1)) * comb(d, i) * comb(d - i, j) * (-1) ** j
                    new.append(e)
            terms = new
        for t in terms:
            key = tuple(t[a] for a in range(len(degrees)))
            out[key] = out.get(key, Fraction(0)) + Fraction(int(c1d_tensor[idx])) * t["w"]
    return out


def test_bernstein_nu_exact_rationals(backend):
    """Integer coefficients, a power-of-two box and dyadic points: the derivative of the power
    form, evaluated in Fractions, is what float64 must give (to rounding)."""
    degrees = (3, 2, 2)
    rng = np.random.default_rng(5)
    c = rng.integers(-4, 5, size=(4, 3, 3)).astype(float)
    lo, hi = np.array([0.0, -2.0, 1.0]), np.array([2.0, 2.0, 2.0])
    poly = _power_form(c, degrees)
    pts = [(Fraction(1, 2), Fraction(-3, 4), Fraction(5, 4)),
           (Fraction(3, 2), Fraction(1, 8), Fraction(15, 8)), (Fraction(0), Fraction(2), 1)]
    x = np.array([[float(v) for v in p] for p in pts])
    p = TensorBernstein(c, lo, hi, backend=backend)
    for nu in [(1, 0, 0), (0, 1, 1), (2, 2, 0), (3, 0, 2)]:
        got = p(x, nu=nu)
        for r, pt in enumerate(pts):
            u = [(Fraction(pt[a]) - Fraction(lo[a])) / Fraction(hi[a] - lo[a]) for a in range(3)]
            tot = Fraction(0)
            for e, coef in poly.items():
                term = coef
                for a in range(3):
                    if e[a] < nu[a]:
                        term = Fraction(0)
                        break
                    falling = 1
                    for q in range(nu[a]):
                        falling *= e[a] - q
                    term *= falling * u[a] ** (e[a] - nu[a]) / Fraction(hi[a] - lo[a]) ** nu[a]
                tot += term
            assert abs(got[r] - float(tot)) <= 1e-13 * max(1.0, abs(float(tot))), (nu, r)


# --------------------------------------------------------------------------------------------
# TensorBernstein.jacobian


def _jac_scale(c, lo, hi, degrees, x, clamp=False):
    """Per axis: max|c| * 2 d_a / w_a * growth of the bases at the points (1 in the box)."""
    from clinterp.reference.bernstein import bernstein_basis

    u = (x.astype(np.float64) - lo) / (hi - lo)
    if clamp:
        u = np.clip(u, 0, 1)
    amp = np.ones(u.shape[0])
    for a, d in enumerate(degrees):
        amp *= np.abs(bernstein_basis(d, u[:, a])).sum(axis=-1)
    m = float(np.abs(c).max()) * float(amp.max(initial=1.0))
    return [m * max(2 * d, 1) / (hi[a] - lo[a]) for a, d in enumerate(degrees)]


@pytest.mark.parametrize(("degrees", "vshape"), B_CASES, ids=B_IDS)
@pytest.mark.parametrize("outside", ["extrapolate", "clamp", "nan"])
def test_bernstein_jacobian_matches_scipy(backend, dtype, degrees, vshape, outside):
    c, lo, hi, x = _bern_problem(degrees, vshape, dtype, size(301), 11 + sum(degrees),
                                 spread=0.1)
    p = TensorBernstein(c, lo, hi, backend=backend)
    jac = p.jacobian(x, outside=outside)
    n = len(degrees)
    assert jac.dtype == dtype and jac.shape == (x.shape[0], *vshape, n)
    vals, jac2 = p.jacobian(x, outside=outside, return_values=True)
    assert np.array_equal(jac, jac2, equal_nan=True)
    assert_close(vals, p(x, outside=outside, backend="numpy"), "tensor_bernstein", dtype,
                 scale=_jac_scale(c, lo, hi, degrees, x)[0] * (hi[0] - lo[0]) + 1.0,
                 ndim=n, dsum=sum(degrees), ratio=_ratio(lo, hi))
    ref = NdBSpline(_bezier_knots(degrees, lo, hi), c.astype(np.float64), degrees)
    x64 = x.astype(np.float64)
    out = ((x64 < lo) | (x64 > hi))
    xe = np.clip(x64, lo, hi) if outside == "clamp" else x64
    scales = _jac_scale(c, lo, hi, degrees, x, clamp=outside == "clamp")
    for a in range(n):
        want = ref(xe, nu=tuple(int(b == a) for b in range(n)))
        if outside == "clamp":
            want[out[:, a]] = 0.0  # constant along a clamped axis
        if outside == "nan":
            want[out.any(axis=1)] = np.nan
        assert_close(jac[..., a], want, "tensor_bernstein", dtype, scale=scales[a],
                     ndim=n, dsum=sum(degrees), ratio=_ratio(lo, hi))


@pytest.mark.parametrize("n", [0, 1, 15, 16, 17, 37])
def test_bernstein_jacobian_sizes_chunks_and_shapes(backend, dtype, n):
    c, lo, hi, x = _bern_problem((2, 3), (2, 2), dtype, n, 4)
    p = TensorBernstein(c, lo, hi, backend=backend)
    whole = p.jacobian(x)
    assert whole.shape == (n, 2, 2, 2)
    assert np.array_equal(p.jacobian(x, chunk=16), whole)
    if n >= 12:
        lead = p.jacobian(x[:12].reshape(3, 4, 2))
        assert lead.shape == (3, 4, 2, 2, 2)
        assert np.array_equal(lead.reshape(12, 2, 2, 2), p.jacobian(x[:12]))
    scalar = TensorBernstein(c[..., 0, 0], lo, hi, backend=backend).jacobian(x)
    assert scalar.shape == (n, 2)  # the gradient of a scalar polynomial


def test_jacobian_argument_errors():
    p = TensorBernstein(np.ones((3, 3, 3)), [0, 0], [1, 1])
    with pytest.raises(ValueError, match=r"x must have shape \(\.\.\., 2\)"):
        p.jacobian(np.zeros((4, 3)))
    with pytest.raises(TypeError, match="return_values must be a bool"):
        p.jacobian(np.zeros((4, 2)), return_values=1)
    with pytest.raises(ValueError, match=r"nu must have one derivative order per axis \(2\)"):
        p(np.zeros((4, 2)), nu=(1,))
    with pytest.raises(ValueError, match=r"nu\[1\] must be"):
        p(np.zeros((4, 2)), nu=(1, -1))
    with pytest.raises(TypeError, match="nu must be a sequence of 2 ints"):
        p(np.zeros((4, 2)), nu=1)


# --------------------------------------------------------------------------------------------
# TensorBSpline nu= and .jacobian

S_CASES = [((3,), (2,), ()), ((2, 1), (3, 2), (3,)), ((2, 3, 2), (2, 1, 1), (3,)),
           ((0, 1, 2), (1, 2, 2), ()), ((2, 1, 3, 2), (1, 1, 2, 0), (2,))]
S_IDS = ["k" + "-".join(map(str, k)) for k, _, _ in S_CASES]


def _spline_problem(ks, n_int, vshape, dtype, n, seed, spread=0.0):
    rng = np.random.default_rng(seed)
    t = tuple(_f32(uniform_clamped_knots(-1.0 + a, 1.5 + 2 * a, k, m))
              for a, (k, m) in enumerate(zip(ks, n_int)))
    c = _f32(rng.standard_normal((*(tt.size - k - 1 for tt, k in zip(t, ks)), *vshape)))
    lo = np.array([tt[0] for tt in t])
    hi = np.array([tt[-1] for tt in t])
    w = hi - lo
    x = _f32(rng.uniform(lo - spread * w, hi + spread * w, (n, len(ks))))
    hmin = [float(np.diff(tt)[np.diff(tt) > 0].min()) for tt in t]
    return t, c.astype(dtype), x.astype(dtype), hmin


@pytest.mark.parametrize(("ks", "n_int", "vshape"), S_CASES, ids=S_IDS)
def test_bspline_nu_and_jacobian_match_scipy(backend, dtype, ks, n_int, vshape):
    t, c, x, hmin = _spline_problem(ks, n_int, vshape, dtype, size(233), sum(ks) + 1)
    spl = TensorBSpline(t, c, ks, backend=backend)
    ref = NdBSpline(t, c.astype(np.float64), ks)
    x64 = x.astype(np.float64)
    n = len(ks)
    cm = float(np.abs(c).max())
    for nu in _nus(ks):
        got = spl(x, nu=nu)
        assert got.dtype == dtype and got.shape == (x.shape[0], *vshape)
        scale = cm * np.prod([(2 * k / h) ** m if m <= k else 0.0
                              for k, h, m in zip(ks, hmin, nu)])
        assert_close(got, ref(x64, nu=nu), "tensor_bspline", dtype, scale=scale + 1e-300,
                     ndim=n, ksum=sum(ks), ratio=1.0 + 2 * max(ks))
    vals, jac = spl.jacobian(x, return_values=True)
    assert jac.shape == (x.shape[0], *vshape, n) and jac.dtype == dtype
    assert_close(vals, ref(x64), "tensor_bspline", dtype, scale=cm, ndim=n, ksum=sum(ks),
                 ratio=1.0)
    for a in range(n):
        nu = tuple(int(b == a) for b in range(n))
        assert_close(jac[..., a], ref(x64, nu=nu), "tensor_bspline", dtype,
                     scale=cm * max(2 * ks[a], 1) / hmin[a], ndim=n, ksum=sum(ks),
                     ratio=1.0 + 2 * max(ks))


def test_bspline_jacobian_outside_the_base_interval(backend):
    t, c, x, _ = _spline_problem((2, 3), (2, 1), (), np.float64, 200, 8, spread=0.2)
    ref = NdBSpline(t, c, (2, 3), extrapolate=False)
    spl = TensorBSpline(t, c, (2, 3), backend=backend, extrapolate=False)
    jac = spl.jacobian(x)
    for a in range(2):
        want = ref(x, nu=tuple(int(b == a) for b in range(2)))
        assert np.isnan(want).any()
        np.testing.assert_allclose(jac[..., a], want, rtol=1e-12, atol=1e-12)
    ext = spl.jacobian(x, extrapolate=True)
    assert np.isfinite(ext).all()
    np.testing.assert_allclose(ext[..., 1], NdBSpline(t, c, (2, 3))(x, nu=(0, 1)), rtol=1e-12,
                               atol=1e-12)


def test_reference_nu_orders_beyond_the_degree_are_zero():
    c = np.arange(12.0).reshape(3, 4)
    x = np.random.default_rng(0).uniform(size=(10, 2))
    assert (tensor_bernstein_evaluate(c, [0, 0], [1, 1], x, nu=(3, 0)) == 0).all()
    assert (TensorBSpline((np.r_[0, 0, 0, 1, 1, 1.0], np.r_[0, 0, 0, 0, 1, 1, 1, 1.0]), c,
                          (2, 3))(x, nu=(0, 4)) == 0).all()


# --------------------------------------------------------------------------------------------
# the distortion correction: J = I + dD/dx, normals, poses

from clinterp.distortion import DistortionModel, fit_distortion  # noqa: E402


def _warp_model(basis: str, offset: float = 5e5, size_m: float = 30.0):
    rng = np.random.default_rng(21)
    ext = size_m * np.array([1.0, 0.8, 0.3])
    lo = offset * np.array([1.0, 1.04, 0.0])
    m = lo + ext * rng.uniform(size=(1200, 3))
    s = 2 * (m - lo) / ext - 1
    d = 0.02 * size_m * np.stack([s[:, 0] * s[:, 1] + 0.5 * s[:, 2] ** 2,
                                  s[:, 1] ** 2 - 0.3 * s[:, 0] * s[:, 2],
                                  0.4 * s[:, 0] ** 3 + s[:, 1] * s[:, 2]], -1)
    kw = {"basis": "bspline", "n_knots": 1} if basis == "bspline" else {}
    model = fit_distortion(m, m + d, 3, **kw)
    q = lo + ext * rng.uniform(0.02, 0.98, size=(size(400), 3))
    return model, q


@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
def test_distortion_jacobian_is_the_derivative_of_correct(backend, dtype, basis):
    model, q = _warp_model(basis)
    q = q.astype(dtype).astype(np.float64)  # the oracle sees the points the dtype holds
    jac = model.jacobian(q.astype(dtype), backend=backend)
    assert jac.shape == (q.shape[0], 3, 3) and jac.dtype == dtype
    # central differences of the float64 correction, h = 1 mm (truncation ~h^2 D''' ~ 1e-8)
    h = 1e-3
    fd = np.empty((q.shape[0], 3, 3))
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        fd[:, :, a] = (model.correct(q + e, backend="numpy")
                       - model.correct(q - e, backend="numpy")) / (2 * h)
    tol = 1e-6 if dtype == np.float64 else 2e-5
    np.testing.assert_allclose(jac, fd, rtol=0, atol=tol)
    # I + the displacement's own Jacobian, and the corrected points from the same pass
    disp = model.displacement.jacobian(q, backend="numpy")
    if dtype == np.float64:
        np.testing.assert_allclose(jac, np.eye(3) + disp, rtol=0, atol=1e-12)
    pts, jac2 = model.jacobian(q.astype(dtype), return_points=True, backend=backend)
    assert np.array_equal(jac2, jac)
    np.testing.assert_array_equal(pts, model.correct(q.astype(dtype), backend=backend))


@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
@pytest.mark.parametrize("rule", ["clamp", "clamp-point", "nan", "extrapolate"])
def test_distortion_jacobian_outside_rules(backend, basis, rule):
    model, _ = _warp_model(basis)
    lo, hi = model.box
    outside, point = rule.split("-")[0], rule.endswith("point")
    if point:
        model = DistortionModel(model.basis, model.degree, model.box, model.coefficients,
                                model.knots, clamp_rule="point")
    p = np.array([lo - np.array([2.0, 0, 0]), hi + np.array([0, 3.0, 0]), (lo + hi) / 2])
    jac = model.jacobian(p, outside=outside, backend=backend)
    inner = model.jacobian(p[2:], backend="numpy")
    np.testing.assert_allclose(jac[2], inner[0], rtol=0, atol=1e-12)
    if outside == "nan":
        assert np.isnan(jac[:2]).all()
        return
    if outside == "extrapolate":
        np.testing.assert_allclose(jac, model.jacobian(p, backend="numpy"), atol=1e-12)
        return
    # clamped on x (first) and y (second): D is constant along that axis
    for i, a in ((0, 0), (1, 1)):
        col = jac[i, :, a]
        want = np.zeros(3) if point else np.eye(3)[a]
        np.testing.assert_allclose(col, want, atol=1e-12)
        # the other columns are those at the clamped point (displacement) / of the point rule
        pc = np.clip(p[i], lo, hi)
        other = model.jacobian(pc[None], backend="numpy")[0]
        for b in set(range(3)) - {a}:
            np.testing.assert_allclose(jac[i, :, b], other[:, b], atol=1e-12)
    # and the numpy reference agrees with the kernel
    np.testing.assert_allclose(jac, model.jacobian(p, outside=outside, backend="numpy"),
                               atol=1e-12)


@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
def test_correct_normals_stay_orthogonal_to_the_surface(backend, dtype, basis):
    """A planar patch: the corrected normal is orthogonal to the corrected tangents."""
    model, q = _warp_model(basis)
    q = q.astype(dtype).astype(np.float64)
    rng = np.random.default_rng(4)
    n = rng.standard_normal(q.shape)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t1 = np.cross(n, rng.standard_normal(q.shape))
    t2 = np.cross(n, t1)
    pts, got = model.correct_normals(q.astype(dtype), n.astype(dtype), return_points=True,
                                     backend=backend)
    assert got.dtype == dtype and got.shape == q.shape
    np.testing.assert_allclose(np.linalg.norm(got.astype(np.float64), axis=1), 1.0,
                               atol=1e-6 if dtype == np.float32 else 1e-14)
    jac = model.jacobian(q, backend="numpy")
    for t in (t1, t2):
        jt = np.einsum("nij,nj->ni", jac, t)
        cos = np.abs(np.sum(jt * got, axis=1)) / np.linalg.norm(jt, axis=1)
        assert cos.max() < (1e-5 if dtype == np.float32 else 1e-13)
    # the same as the explicit inverse transpose, and the same way round (n' . n > 0 here)
    want = np.einsum("nji,nj->ni", np.linalg.inv(jac), n)
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    np.testing.assert_allclose(got, want, atol=2e-5 if dtype == np.float32 else 1e-12)
    np.testing.assert_array_equal(pts, model.correct(q.astype(dtype), backend=backend))


def test_correct_normals_argument_errors():
    model, q = _warp_model("bernstein")
    with pytest.raises(ValueError, match=r"normals must have the shape of points \(\d+, 3\)"):
        model.correct_normals(q, q[:10])
    with pytest.raises(TypeError, match="return_points must be a bool"):
        model.correct_normals(q, q, return_points="yes")


def _rigid_model(basis: str):
    """x -> Q x + b exactly (degree 1 in each basis), Q a rotation: J = Q everywhere."""
    from scipy.spatial.transform import Rotation

    q_rot = Rotation.from_rotvec([0.02, -0.01, 0.03]).as_matrix()
    b = np.array([0.5, -0.2, 0.1])
    lo, hi = np.array([4.9e5, 5.2e6, 0.0]), np.array([4.9e5 + 40, 5.2e6 + 30, 10.0])
    centre = (lo + hi) / 2
    g = [np.linspace(lo[a], hi[a], 2) for a in range(3)]
    grid = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1)
    coef = (grid - centre) @ q_rot.T + centre + b  # the corrected position at the corners
    model = DistortionModel("bernstein", 1, (lo, hi), coef, field="absolute")
    if basis == "bspline":
        knots = tuple(np.r_[lo[a], lo[a], hi[a], hi[a]] for a in range(3))
        model = DistortionModel("bspline", 1, (lo, hi), coef, knots, field="absolute")
    return model, q_rot, lo, hi


@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
@pytest.mark.parametrize("rep", ["matrix", "quaternion"])
def test_correct_poses_of_a_rigid_warp(backend, basis, rep):
    from scipy.spatial.transform import Rotation

    model, q_rot, lo, hi = _rigid_model(basis)
    rng = np.random.default_rng(9)
    pos = lo + (hi - lo) * rng.uniform(size=(size(200), 3))
    rot = Rotation.random(pos.shape[0], random_state=3)
    given = rot.as_matrix() if rep == "matrix" else rot.as_quat()
    new_pos, new_rot = model.correct_poses(pos, given, backend=backend)
    np.testing.assert_allclose(new_pos, model.correct(pos, backend="numpy"), rtol=0,
                               atol=1e-9)
    want = Rotation.from_matrix(q_rot) * rot
    if rep == "matrix":
        assert new_rot.shape == (pos.shape[0], 3, 3)
        np.testing.assert_allclose(new_rot, want.as_matrix(), atol=1e-12)
    else:
        assert new_rot.shape == (pos.shape[0], 4)
        np.testing.assert_allclose(new_rot, want.as_quat(canonical=True), atol=1e-12)
    # float32 poses stay float32
    p32, r32 = model.correct_poses(pos.astype(np.float32), given.astype(np.float32),
                                   backend=backend)
    assert p32.dtype == np.float32 and r32.dtype == np.float32


def test_correct_poses_argument_errors():
    model, _, lo, hi = _rigid_model("bernstein")
    pos = np.tile((lo + hi) / 2, (4, 1))
    with pytest.raises(ValueError, match=r"rotations must have shape \(4, 3, 3\)"):
        model.correct_poses(pos, np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"orthonormal|rotation"):
        model.correct_poses(pos, np.ones((4, 3, 3)))


def _cdb(t, j, k, x, nu):
    """Cox-de Boor in exact Fractions: N_{j,k}(x) or its nu-th derivative (by the derivative
    recursion N' = k (N_{j,k-1} / (t_{j+k} - t_j) - N_{j+1,k-1} / (t_{j+k+1} - t_{j+1})))."""
    if nu > 0:
        if k == 0:
            return Fraction(0)
        a = t[j + k] - t[j]
        b = t[j + k + 1] - t[j + 1]
        left = _cdb(t, j, k - 1, x, nu - 1) / a if a else Fraction(0)
        right = _cdb(t, j + 1, k - 1, x, nu - 1) / b if b else Fraction(0)
        return k * (left - right)
    if k == 0:
        last = j + 1 == max(i for i in range(len(t) - 1) if t[i] < t[i + 1]) + 1
        inside = t[j] <= x < t[j + 1] or (last and x == t[j + 1])
        return Fraction(1 if inside else 0)
    out = Fraction(0)
    if t[j + k] != t[j]:
        out += (x - t[j]) / (t[j + k] - t[j]) * _cdb(t, j, k - 1, x, 0)
    if t[j + k + 1] != t[j + 1]:
        out += (t[j + k + 1] - x) / (t[j + k + 1] - t[j + 1]) * _cdb(t, j + 1, k - 1, x, 0)
    return out


def test_bspline_nu_and_jacobian_exact_rationals(backend):
    """Dyadic knots (one repeated), integer coefficients, dyadic points: the derivatives from
    the exact Cox-de Boor recursion are what float64 must give, to rounding."""
    ks = (2, 3)
    t = (np.array([0, 0, 0, 0.5, 1.5, 1.5, 2, 2, 2]), np.array([-1, -1, -1, -1, 0, 1, 1, 1, 1.0]))
    rng = np.random.default_rng(2)
    c = rng.integers(-6, 7, size=(t[0].size - 3, t[1].size - 4)).astype(float)
    pts = [(Fraction(1, 4), Fraction(-3, 4)), (Fraction(3, 2), Fraction(1, 2)),
           (Fraction(7, 4), Fraction(0)), (Fraction(2), Fraction(1))]
    x = np.array([[float(p) for p in q] for q in pts])
    tf = [[Fraction(v) for v in ta] for ta in t]
    spl = TensorBSpline(t, c, ks, backend=backend)
    jac = spl.jacobian(x)
    for nu in [(1, 0), (0, 1), (2, 1), (1, 3)]:
        got = spl(x, nu=nu)
        for r, (p0, p1) in enumerate(pts):
            exact = sum(Fraction(int(c[i, j])) * _cdb(tf[0], i, ks[0], p0, nu[0])
                        * _cdb(tf[1], j, ks[1], p1, nu[1])
                        for i in range(c.shape[0]) for j in range(c.shape[1]))
            tol = 1e-12 * max(1.0, abs(float(exact)))
            assert abs(got[r] - float(exact)) <= tol, (nu, r)
            if sum(nu) == 1:
                assert abs(jac[r, nu.index(1)] - float(exact)) <= tol, (nu, r)
