"""Barycentric coordinates and interpolation (clinterp.barycentric, its reference and kernels).

Oracles: the cookbook's (n+1)x(n+1) system solved densely (numpy.linalg.solve, uncentred) and
exactly (Gauss-Jordan in fractions.Fraction), scipy's LinearNDInterpolator on the single simplex,
and hypothesis properties (sum to 1, reproduction of the point, affine invariance, inside <=> all
coordinates >= 0).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from _tol import assert_close
from conftest import size
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import LinearNDInterpolator

from clinterp import barycentric_coordinates, barycentric_interpolate, inside_simplex
from clinterp.barycentric import barycentric_coordinates_cl, barycentric_interpolate_cl
from clinterp.reference import barycentric as ref

pytestmark = pytest.mark.kernel


def well_shaped(n: int, rng: np.random.Generator, scale: float = 1.0,
                offset: float = 0.0) -> np.ndarray:
    """A random, not too thin n-simplex: the unit corner simplex under a random affine map."""
    base = np.vstack([np.zeros(n), np.eye(n)])
    while True:
        a = rng.normal(size=(n, n))
        s = np.linalg.svd(a, compute_uv=False)
        if s[-1] / s[0] > 0.1:
            return scale * base @ a.T + offset + rng.normal(size=n)


def solve_oracle(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The cookbook's uncentred system [[a_k], [1]] lambda = [p, 1], solved densely in float64."""
    v = vertices.astype(np.float64)
    n = v.shape[1]
    m = np.vstack([v.T, np.ones(n + 1)])
    rhs = np.vstack([points.reshape(-1, n).astype(np.float64).T, np.ones(points.size // n)])
    return np.linalg.solve(m, rhs).T.reshape(*points.shape[:-1], n + 1)


def fraction_solve(vertices: list[list[Fraction]], p: list[Fraction]) -> list[Fraction]:
    """Exact Gauss-Jordan elimination of the (n+1)x(n+1) system."""
    n = len(p)
    rows = [[vertices[k][i] for k in range(n + 1)] + [p[i]] for i in range(n)]
    rows.append([Fraction(1)] * (n + 1) + [Fraction(1)])
    for col in range(n + 1):
        piv = next(r for r in range(col, n + 1) if rows[r][col] != 0)
        rows[col], rows[piv] = rows[piv], rows[col]
        pv = rows[col][col]
        rows[col] = [x / pv for x in rows[col]]
        for r in range(n + 1):
            if r != col and rows[r][col] != 0:
                f = rows[r][col]
                rows[r] = [a - f * b for a, b in zip(rows[r], rows[col])]
    return [rows[r][n + 1] for r in range(n + 1)]


def coord_scale(vertices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """S_r = sum_j |W_rj| |q_j| per point and coordinate (the float32 bound's scale)."""
    v = vertices.astype(np.float64)
    n = v.shape[1]
    c = v.mean(axis=0)
    m = np.vstack([(v - c).T, np.ones(n + 1)])
    w = np.abs(np.linalg.inv(m))
    q = np.hstack([np.abs(points.reshape(-1, n).astype(np.float64) - c),
                   np.ones((points.size // n, 1))])
    return q @ w.T


def check_coords(got: np.ndarray, expected: np.ndarray, dtype: type, vertices: np.ndarray,
                 points: np.ndarray) -> None:
    n = vertices.shape[1]
    assert got.dtype == np.dtype(dtype)
    scale = float(coord_scale(vertices, points).max(initial=1.0))
    if np.dtype(dtype) == np.float32:
        assert_close(got, expected, "barycentric_coords", dtype, scale=scale, n=n)
    else:
        assert np.max(np.abs(got - expected), initial=0.0) <= 1e-12 * scale


# ------------------------------------------------------------------ coordinates vs oracles


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6])
def test_coordinates_vs_dense_solve(backend: str, dtype: type, n: int) -> None:
    rng = np.random.default_rng(n)
    v = well_shaped(n, rng, scale=3.0, offset=10.0).astype(dtype)
    p = (v.astype(np.float64).mean(0) + rng.normal(size=(size(500), n)) * 3).astype(dtype)
    got = barycentric_coordinates(v, p, backend=backend)
    assert got.shape == (p.shape[0], n + 1)
    check_coords(got, solve_oracle(v, p), dtype, v, p)


@pytest.mark.parametrize("n", [2, 3])
def test_coordinates_exact_fractions(backend: str, n: int) -> None:
    rng = np.random.default_rng(20 + n)
    while True:
        vf = [[Fraction(int(k), 4) for k in rng.integers(-20, 20, n)] for _ in range(n + 1)]
        v = np.array([[float(x) for x in row] for row in vf])
        if abs(np.linalg.det(v[1:] - v[0])) > 1:
            break
    pf = [[Fraction(int(k), 8) for k in rng.integers(-40, 40, n)] for _ in range(20)]
    exact = np.array([[float(x) for x in fraction_solve(vf, p)] for p in pf])
    got = barycentric_coordinates(v, np.array([[float(x) for x in p] for p in pf]),
                                  backend=backend)
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-13 * np.abs(exact).max())


def test_cookbook_triangle(backend: str) -> None:
    # p(lambda, mu) = p3 + lambda (p1 - p3) + mu (p2 - p3) = lambda p1 + mu p2 + (1-lambda-mu) p3
    p1, p2, p3 = np.array([1.0, 0.0]), np.array([0.0, 2.0]), np.array([-1.0, -1.0])
    lam, mu = 0.2, 0.5
    p = p3 + lam * (p1 - p3) + mu * (p2 - p3)
    got = barycentric_coordinates(np.stack([p1, p2, p3]), p, backend=backend)
    np.testing.assert_allclose(got, [lam, mu, 1 - lam - mu], rtol=0, atol=1e-15)


def test_vertices_get_unit_coordinates(backend: str, dtype: type) -> None:
    v = well_shaped(3, np.random.default_rng(4)).astype(dtype)
    got = barycentric_coordinates(v, v, backend=backend)
    check_coords(got, np.eye(4), dtype, v, v)


# ------------------------------------------------------------------ properties


@settings(max_examples=20)
@given(n=st.integers(1, 4), seed=st.integers(0, 2**31), far=st.booleans())
def test_sum_to_one_and_reproduce_point(backend: str, dtype: type, n: int, seed: int,
                                        far: bool) -> None:
    rng = np.random.default_rng(seed)
    v = well_shaped(n, rng, scale=rng.uniform(0.1, 10), offset=100.0 if far else 0.0)
    v = v.astype(dtype)
    p = (v.astype(np.float64).mean(0) + rng.normal(size=(30, n))).astype(dtype)
    lam = barycentric_coordinates(v, p, backend=backend).astype(np.float64)
    s = coord_scale(v, p)  # per point and coordinate
    tol = (1e-12 if np.dtype(dtype) == np.float64 else 5 * 2.0**-23) * (n + 3)
    assert np.all(np.abs(lam.sum(-1) - 1) <= tol * s.sum(-1))
    recon = lam @ v.astype(np.float64)
    vmax = np.abs(v.astype(np.float64)).max()
    assert np.all(np.abs(recon - p) <= tol * (s.sum(-1, keepdims=True) * vmax))


@settings(max_examples=20)
@given(n=st.integers(1, 4), seed=st.integers(0, 2**31))
def test_affine_invariance(backend: str, n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    v = well_shaped(n, rng)
    p = rng.normal(size=(25, n)) * 2
    while True:
        a = rng.normal(size=(n, n))
        s = np.linalg.svd(a, compute_uv=False)
        if s[-1] / s[0] > 0.1:
            break
    b = rng.normal(size=n) * 5
    lam = barycentric_coordinates(v, p, backend=backend)
    lam2 = barycentric_coordinates(v @ a.T + b, p @ a.T + b, backend=backend)
    np.testing.assert_allclose(lam2, lam, rtol=0, atol=1e-11 * (1 + np.abs(lam).max()))


@settings(max_examples=20)
@given(n=st.integers(1, 4), seed=st.integers(0, 2**31))
def test_inside_iff_all_nonnegative(backend: str, dtype: type, n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    v = well_shaped(n, rng).astype(dtype).astype(np.float64)
    # true weights bounded away from 0 (|w| >= 0.01), half the points with one negative weight
    w = rng.dirichlet(np.ones(n + 1), size=40) * 0.9 + 0.1 / (n + 1)
    neg = rng.random(40) < 0.5
    k = rng.integers(0, n + 1, 40)
    shift = rng.uniform(0.05, 0.5, 40)
    w[np.arange(40), k] -= np.where(neg, w[np.arange(40), k] + shift, 0)
    w /= w.sum(-1, keepdims=True)
    p = (w @ v).astype(dtype)
    lam = barycentric_coordinates(v.astype(dtype), p, backend=backend)
    truth = (w >= 0).all(-1)
    assert np.array_equal(inside_simplex(lam, backend=backend), truth)
    assert np.array_equal(inside_simplex(lam), (lam >= 0).all(-1))


def test_inside_simplex_tolerance_and_faces() -> None:
    lam = np.array([[0.5, 0.5, 0.0], [0.5, 0.5 + 1e-17, -1e-17], [0.2, 0.9, -0.1]])
    assert inside_simplex(lam).tolist() == [True, False, False]
    assert inside_simplex(lam, tol=1e-15).tolist() == [True, True, False]
    assert inside_simplex(lam.reshape(3, 1, 3)).shape == (3, 1)


# ------------------------------------------------------------------ interpolation


@pytest.mark.parametrize("n", [1, 2, 3, 5])
@pytest.mark.parametrize("vshape", [(), (3,), (2, 2)], ids=["scalar", "vec3", "mat22"])
def test_interpolate_vs_linearnd(backend: str, dtype: type, n: int,
                                 vshape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(n * 10 + len(vshape))
    v = well_shaped(n, rng).astype(dtype)
    vals = rng.normal(size=(n + 1, *vshape)).astype(dtype)
    w = rng.dirichlet(np.ones(n + 1), size=size(200))
    p = (w @ v.astype(np.float64)).astype(dtype)
    got = barycentric_interpolate(v, vals, p, backend=backend)
    assert got.shape == (p.shape[0], *vshape) and got.dtype == np.dtype(dtype)
    v64, vals64, p64 = v.astype(np.float64), vals.astype(np.float64), p.astype(np.float64)
    if n >= 2:
        oracle = LinearNDInterpolator(v64, vals64.reshape(n + 1, -1))(p64)
        oracle = oracle.reshape(p.shape[0], *vshape)
    else:
        lam = solve_oracle(v64, p64)
        oracle = np.einsum("pk,k...->p...", lam, vals64)
    inside = ~np.isnan(oracle.reshape(p.shape[0], -1)).any(-1)  # scipy: nan on rounding-outside
    s = coord_scale(v, p)  # (m, n+1)
    scale = float((s @ np.abs(vals64.reshape(n + 1, -1))).max())
    if np.dtype(dtype) == np.float32:
        assert_close(got[inside], oracle[inside], "barycentric_interp", dtype, scale=scale, n=n)
    else:
        assert np.max(np.abs(got[inside] - oracle[inside])) <= 1e-12 * scale


def test_interpolate_extrapolates_affine(backend: str) -> None:
    rng = np.random.default_rng(2)
    v = well_shaped(3, rng)
    coef = rng.normal(size=(4, 2))
    vals = coef[0] + v @ coef[1:]
    p = rng.normal(size=(50, 3)) * 4  # mostly outside
    got = barycentric_interpolate(v, vals, p, backend=backend)
    np.testing.assert_allclose(got, coef[0] + p @ coef[1:], rtol=1e-12, atol=1e-11)


# ------------------------------------------------------------------ sizes and chunks


@pytest.mark.parametrize("m", [0, 1, 4, 5, 6])
def test_sizes_and_chunks(backend: str, dtype: type, m: int) -> None:
    rng = np.random.default_rng(m)
    v = well_shaped(2, rng).astype(dtype)
    p = rng.normal(size=(m, 2)).astype(dtype)
    vals = rng.normal(size=(3, 2)).astype(dtype)
    lam = barycentric_coordinates(v, p, backend=backend, chunk=5)
    assert lam.shape == (m, 3) and lam.dtype == np.dtype(dtype)
    check_coords(lam, solve_oracle(v, p), dtype, v, p)
    out = barycentric_interpolate(v, vals, p, backend=backend, chunk=5)
    assert out.shape == (m, 2)
    np.testing.assert_allclose(out, lam.astype(np.float64) @ vals.astype(np.float64),
                               rtol=0, atol=1e-4 if dtype == np.float32 else 1e-12)


def test_nd_points_and_single_point(backend: str) -> None:
    v = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    p = np.full((2, 3, 2), 0.25)
    assert barycentric_coordinates(v, p, backend=backend).shape == (2, 3, 3)
    assert barycentric_coordinates(v, [0.25, 0.25], backend=backend).shape == (3,)
    assert barycentric_interpolate(v, np.ones((3, 4)), p, backend=backend).shape == (2, 3, 4)


def test_chunking_and_stats(dtype: type) -> None:
    rng = np.random.default_rng(8)
    v = well_shaped(3, rng).astype(dtype)
    p = rng.normal(size=(size(1000), 3)).astype(dtype)
    st_: dict = {}
    a = barycentric_coordinates_cl(v, p)
    b = barycentric_coordinates_cl(v, p, chunk=33, stats=st_)
    assert np.array_equal(a, b) and st_["chunks"] == -(-p.shape[0] // 33)
    vals = rng.normal(size=(4, 2)).astype(dtype)
    assert np.array_equal(barycentric_interpolate_cl(v, vals, p),
                          barycentric_interpolate_cl(v, vals, p, chunk=33))


@pytest.mark.slow
def test_million_points_float32() -> None:
    rng = np.random.default_rng(0)
    v = well_shaped(3, rng).astype(np.float32)
    p = rng.normal(size=(size(10**6), 3)).astype(np.float32)
    got = barycentric_coordinates(v, p)
    check_coords(got, ref.barycentric_coordinates(v.astype(float), p.astype(float)),
                 np.float32, v, p)


# ------------------------------------------------------------------ bad arguments


def test_degenerate_simplices(backend: str) -> None:
    with pytest.raises(ValueError, match="degenerate simplex"):
        barycentric_coordinates([[0, 0], [1, 1], [2, 2]], [0, 0], backend=backend)  # collinear
    with pytest.raises(ValueError, match="degenerate simplex"):
        barycentric_coordinates([[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 1]], [0, 0, 0],
                                backend=backend)  # coincident vertices
    with pytest.raises(ValueError, match="degenerate simplex"):
        barycentric_coordinates([[3.0], [3.0]], [0.0], backend=backend)
    flat = np.array([[0, 0], [1, 0], [0.5, 1e-15]])
    with pytest.raises(ValueError, match=r"sigma_min/sigma_max = .* <= "):
        barycentric_interpolate(flat, [1, 2, 3], [0.5, 0.0], backend=backend)
    # the test is relative: a tiny but well-shaped simplex is fine
    tiny = np.array([[0, 0], [1, 0], [0, 1]]) * 1e-200
    np.testing.assert_allclose(barycentric_coordinates(tiny, [2.5e-201, 2.5e-201],
                                                       backend=backend), [0.5, 0.25, 0.25])
    # thin in float32 terms, fine in float64
    thin = np.array([[0, 0], [1, 0], [0.5, 1e-6]])
    barycentric_coordinates(thin, [0.5, 0.0], backend=backend)
    with pytest.raises(ValueError, match=r"degenerate simplex.*float32"):
        barycentric_coordinates(thin.astype(np.float32), np.zeros(2, np.float32),
                                backend=backend)


def test_bad_shapes_and_values(backend: str) -> None:
    v = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match=r"shape \(n\+1, n\), got \(3, 3\)"):
        barycentric_coordinates(np.eye(3), [0, 0, 0], backend=backend)
    with pytest.raises(ValueError, match=r"vertices must have 2 dimension"):
        barycentric_coordinates([0.0, 1.0], [0.5], backend=backend)
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 2\) .* got \(4, 3\)"):
        barycentric_coordinates(v, np.zeros((4, 3)), backend=backend)
    with pytest.raises(ValueError, match="points must be finite: 1 of 4"):
        barycentric_coordinates(v, [[0, 0], [np.nan, 0]], backend=backend)
    with pytest.raises(ValueError, match="vertices must be finite"):
        barycentric_coordinates(np.where(v == 1, np.inf, v), [0, 0], backend=backend)
    with pytest.raises(ValueError, match=r"values must have shape \(n\+1, \.\.\.\) = \(3, \.\.\.\)"
                                         r".*got \(2, 4\)"):
        barycentric_interpolate(v, np.zeros((2, 4)), [0, 0], backend=backend)
    with pytest.raises(ValueError, match="values must be finite"):
        barycentric_interpolate(v, [0, np.nan, 1], [0, 0], backend=backend)
    with pytest.raises(TypeError, match="points must hold real numbers"):
        barycentric_coordinates(v, np.array([1 + 1j, 0]), backend=backend)
    with pytest.raises(ValueError, match="backend must be one of"):
        barycentric_coordinates(v, [0, 0], backend="cuda")
    with pytest.raises(ValueError, match="chunk must be >= 1, got"):
        barycentric_coordinates(v, [0, 0], backend=backend, chunk=0)


def test_inside_simplex_bad_arguments() -> None:
    with pytest.raises(ValueError, match="tol must be finite and >= 0, got -1"):
        inside_simplex([0.5, 0.5], tol=-1)
    with pytest.raises(TypeError, match="tol must be a real number"):
        inside_simplex([0.5, 0.5], tol="0")
    with pytest.raises(ValueError, match=r"coords must have shape \(\.\.\., n\+1\) with n >= 1"):
        inside_simplex([[1.0]])
    with pytest.raises(ValueError, match="coords must be finite"):
        inside_simplex([np.nan, 1.0])
    with pytest.raises(ValueError, match="backend must be one of"):
        inside_simplex([0.5, 0.5], backend="gpu")


def test_kernel_dimension_limit() -> None:
    n = 33
    v = np.vstack([np.zeros(n), np.eye(n)])
    with pytest.raises(ValueError, match="n <= 32, got 33"):
        barycentric_coordinates(v, np.full(n, 0.01))
    lam = barycentric_coordinates(v, np.full(n, 0.01), backend="numpy")
    np.testing.assert_allclose(lam[1:], 0.01, rtol=1e-12)
