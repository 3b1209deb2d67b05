"""Tests of clinterp.Bezier and its kernel twin bezier_evaluate_cl (kernels/bezier.cl).

Every evaluation test runs once per backend (the numpy reference and the OpenCL kernel) and per
dtype. Oracles: scipy.interpolate.BPoly, the ``bezier`` package, exact ``fractions.Fraction``
arithmetic and hypothesis properties.
"""

from __future__ import annotations

import math
from fractions import Fraction

import bezier as bezier_pkg
import numpy as np
import pytest
from _tol import assert_close, bound
from conftest import size
from hypothesis import given
from hypothesis import strategies as st
from scipy.interpolate import BPoly

import clinterp
from clinterp.bezier import MAX_KERNEL_DEGREE, Bezier, bezier_evaluate_cl
from clinterp.reference.bernstein import (
    bernstein_evaluate,
    bezier_derivative_coefficients,
    bezier_evaluate,
    bezier_split,
    degree_elevate,
)

pytestmark = pytest.mark.kernel

DEGREES = [0, 1, 2, 5, 15, 30]
VSHAPES = [(), (3,), (2, 3)]


def _rng(*key: object) -> np.random.Generator:
    return np.random.default_rng(abs(hash(repr(key))) % 2**32)


def _bpoly(c: np.ndarray, x: np.ndarray, nu: int = 0) -> np.ndarray:
    """scipy's BPoly in float64 (the derivative of order nu > degree is 0, which BPoly rejects)."""
    c = np.asarray(c, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if nu > c.shape[0] - 1:
        return np.zeros(x.shape + c.shape[1:])
    return BPoly(c.reshape(c.shape[0], 1, *c.shape[1:]), [0.0, 1.0])(x, nu)


def _check(got: np.ndarray, want: np.ndarray, dtype: type, degree: int, scale: float) -> None:
    """float32: the derived de Casteljau bound; float64: 1e-12 relative to the scale."""
    assert got.dtype == np.dtype(dtype)
    if np.dtype(dtype) == np.float32:
        assert_close(got, want, "bezier", dtype, scale=scale, degree=degree)
    else:
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)


# ------------------------------------------------------------------------------------ oracles


@pytest.mark.parametrize("vshape", VSHAPES, ids=str)
@pytest.mark.parametrize("degree", DEGREES)
def test_vs_bpoly(backend: str, dtype: type, degree: int, vshape: tuple) -> None:
    rng = _rng("bpoly", degree, vshape)
    c = rng.standard_normal((degree + 1, *vshape)).astype(dtype)
    x = np.concatenate([[0.0, 1.0, 0.5], rng.random(197)]).astype(dtype)
    got = Bezier(c, backend=backend)(x)
    assert got.shape == x.shape + vshape
    _check(got, _bpoly(c, x), dtype, degree, float(np.abs(c).max()))


@pytest.mark.parametrize("dim", [1, 3])
@pytest.mark.parametrize("degree", DEGREES)
def test_vs_bezier_package(backend: str, dtype: type, degree: int, dim: int) -> None:
    rng = _rng("pkg", degree, dim)
    nodes = rng.uniform(-5, 5, (dim, degree + 1))
    s = rng.random(101)
    c = nodes.T.astype(dtype)
    curve = bezier_pkg.Curve(np.asfortranarray(c.T.astype(np.float64)), degree=degree)
    want = curve.evaluate_multi(s.astype(dtype).astype(np.float64)).T
    got = Bezier(c, backend=backend)(s.astype(dtype))
    _check(got, want, dtype, degree, float(np.abs(c).max()))


def _exact(c: np.ndarray, x: float, nu: int) -> np.ndarray:
    """The nu-th derivative at x of sum_k c_k binom(N,k) (1-x)^(N-k) x^k, in exact arithmetic.

    Computed from the power form obtained by expanding each basis polynomial with the binomial
    theorem in Fractions, then differentiated term by term.
    """
    n = c.shape[0] - 1
    xf = Fraction(float(x))
    out = []
    for d in range(c.shape[1]):
        # power coefficients p_j of the polynomial
        p = [Fraction(0)] * (n + 1)
        for k in range(n + 1):
            ck = Fraction(float(c[k, d])) * math.comb(n, k)
            for i in range(n - k + 1):  # (1-x)^(n-k) = sum_i binom(n-k, i) (-x)^i
                p[k + i] += ck * math.comb(n - k, i) * (-1) ** i
        val = sum(
            (p[j] * math.perm(j, nu) * xf ** (j - nu) for j in range(nu, n + 1)), Fraction(0)
        )
        out.append(float(val))
    return np.array(out)


@pytest.mark.parametrize("nu", [0, 1, 2])
@pytest.mark.parametrize("degree", [0, 1, 2, 3, 5])
def test_exact_fractions(backend: str, dtype: type, degree: int, nu: int) -> None:
    rng = _rng("exact", degree, nu)
    c = rng.uniform(-2, 2, (degree + 1, 3)).astype(dtype)
    x = np.array([0.0, 0.0625, 0.25, 1 / 3, 0.5, 0.9, 1.0]).astype(dtype)
    want = np.array([_exact(c, xi, nu) for xi in x])
    got = Bezier(c, backend=backend)(x, nu)
    d = bezier_derivative_coefficients(c.astype(np.float64), nu)
    assert_close(got, want, "bezier", dtype, scale=max(float(np.abs(d).max()), 1e-300),
                 degree=max(degree - nu, 0))


# (degree, nu) chosen so that the hodograph degrees reuse the programs of the other tests
@pytest.mark.parametrize(
    ("degree", "nu"), [(0, 1), (1, 1), (2, 2), (3, 1), (6, 1), (7, 2), (6, 7), (17, 2), (31, 1)]
)
def test_derivative_vs_bpoly(backend: str, dtype: type, degree: int, nu: int) -> None:
    rng = _rng("der", degree, nu)
    c = rng.standard_normal((degree + 1, 3)).astype(dtype)
    x = rng.random(64).astype(dtype)
    bz = Bezier(c, backend=backend)
    got = bz(x, nu)
    assert got.shape == (64, 3)
    # the hodograph's control points bound the derivative (convex combination of them)
    d = bezier_derivative_coefficients(c.astype(np.float64), nu)
    scale = max(float(np.abs(d).max()), 1.0)
    _check(got, _bpoly(c, x, nu), dtype, max(degree - nu, 0), scale)
    # derivative() is the same polynomial as a Bezier object
    der = bz.derivative(nu)
    assert der.degree == max(degree - nu, 0)
    assert der.c.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(der(x), got)


def test_derivative_vs_finite_difference(backend: str) -> None:
    c = _rng("fd").standard_normal((7, 3))
    bz = Bezier(c, backend=backend)
    x = np.linspace(0.05, 0.95, 19)
    h = 1e-5
    fd = (bz(x + h) - bz(x - h)) / (2 * h)
    np.testing.assert_allclose(bz(x, 1), fd, rtol=0, atol=1e-7)


@pytest.mark.parametrize("degree", [1, 5, 15])
def test_outside_domain_extrapolates(backend: str, dtype: type, degree: int) -> None:
    rng = _rng("outside", degree)
    c = rng.standard_normal((degree + 1, 3)).astype(dtype)
    x = np.linspace(-0.5, 1.5, 81).astype(dtype)
    got = Bezier(c, backend=backend)(x)
    want = _bpoly(c, x)
    # the de Casteljau bound with |B_k|(|u|, |x|) summing to (|x| + |1 - x|)^N
    growth = float(np.max(np.abs(x.astype(np.float64)) + np.abs(1 - x.astype(np.float64))))
    scale = float(np.abs(c).max()) * growth**degree
    if np.dtype(dtype) == np.float32:
        assert_close(got, want, "bezier", dtype, scale=scale, degree=degree)
    else:
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)


# --------------------------------------------------------------------------------- properties


@given(
    degree=st.sampled_from([0, 1, 2, 5]),
    dim=st.sampled_from([1, 3]),
    seed=st.integers(0, 2**32 - 1),
)
def test_endpoint_interpolation(backend: str, dtype: type, degree: int, dim: int,
                                seed: int) -> None:
    c = np.random.default_rng(seed).uniform(-10, 10, (degree + 1, dim)).astype(dtype)
    got = Bezier(c, backend=backend)(np.array([0.0, 1.0], dtype=dtype))
    # u = 1, x = 0 (or u = 0, x = 1) makes every de Casteljau step exact
    np.testing.assert_array_equal(got[0], c[0])
    np.testing.assert_array_equal(got[1], c[-1])


@given(
    degree=st.sampled_from([1, 2, 5]),
    seed=st.integers(0, 2**32 - 1),
    x=st.lists(st.floats(0, 1, width=32), min_size=1, max_size=40),
)
def test_affine_invariance(backend: str, dtype: type, degree: int, seed: int,
                           x: list[float]) -> None:
    rng = np.random.default_rng(seed)
    c = rng.standard_normal((degree + 1, 3)).astype(dtype)
    a = rng.standard_normal((3, 3))
    t = rng.standard_normal(3)
    xs = np.array(x, dtype=dtype)
    moved = (c.astype(np.float64) @ a.T + t).astype(dtype)
    lhs = Bezier(moved, backend=backend)(xs)
    rhs = Bezier(c, backend=backend)(xs).astype(np.float64) @ a.T + t
    # both sides carry the de Casteljau error, the right one amplified by |a|
    scale = float(np.abs(moved).max()) + float(np.abs(a).sum(axis=1).max() * np.abs(c).max())
    tol = 2 * bound("bezier", dtype, scale, degree=degree) + 4 * np.finfo(dtype).eps * scale
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=tol)


@given(
    degree=st.sampled_from([0, 1, 2, 5, 15]),
    dim=st.sampled_from([1, 3]),
    seed=st.integers(0, 2**32 - 1),
)
def test_de_casteljau_equals_bernstein_sum(backend: str, degree: int, dim: int,
                                           seed: int) -> None:
    rng = np.random.default_rng(seed)
    c = rng.standard_normal((degree + 1, dim))
    x = rng.random(37)
    got = Bezier(c, backend=backend)(x)
    want = bernstein_evaluate(c, x)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(c).max())


# ------------------------------------------------------------------------- sizes and chunking


@pytest.mark.parametrize("chunk", [1, 5, 16, 23])
@pytest.mark.parametrize("vshape", [(), (3,), (2, 5)], ids=str)
def test_sizes_and_chunks(dtype: type, chunk: int, vshape: tuple) -> None:
    rng = _rng("chunk", chunk, vshape)
    c = rng.standard_normal((6, *vshape)).astype(dtype)
    whole = rng.random(3 * chunk + 40).astype(dtype)
    want_all = bezier_evaluate_cl(c, whole)
    for n in sorted({0, 1, max(chunk - 1, 0), chunk, chunk + 1, 2 * chunk + 17}):
        x = whole[:n]
        st_: dict = {}
        got = bezier_evaluate_cl(c, x, chunk=chunk, stats=st_)
        assert got.shape == (n, *vshape) and got.dtype == np.dtype(dtype)
        # a point's result does not depend on the chunking or on its lane: bit-identical
        np.testing.assert_array_equal(got, want_all[:n])
        assert st_["chunks"] == -(-n // chunk)
        _check(got, _bpoly(c, x), dtype, 5, float(np.abs(c).max()))


def test_shapes(backend: str) -> None:
    c = _rng("shapes").standard_normal((6, 2, 3))
    bz = Bezier(c, backend=backend)
    assert bz.degree == 5 and bz.dim == 6 and bz.value_shape == (2, 3)
    x = np.linspace(0, 1, 12).reshape(3, 4)
    out = bz(x)
    assert out.shape == (3, 4, 2, 3)
    np.testing.assert_allclose(out, _bpoly(c, x), atol=1e-13)
    assert bz(0.25).shape == (2, 3)
    assert bz(np.zeros((0, 5))).shape == (0, 5, 2, 3)
    scalar = Bezier([1.0, 3.0], backend=backend)
    assert scalar.dim == 1 and scalar.value_shape == ()
    assert float(scalar(0.5)) == 2.0
    empty_values = Bezier(np.zeros((3, 0)), backend=backend)
    assert empty_values(np.zeros(4)).shape == (4, 0)
    assert "degree=5" in repr(bz)


def test_dtype_promotion(backend: str) -> None:
    c32 = np.array([[0.0, 1.0, 4.0], [2.0, 3.0, 5.0]], dtype=np.float32)
    x32 = np.array([0.25, 0.75], dtype=np.float32)
    assert Bezier(c32, backend=backend)(x32).dtype == np.float32
    assert Bezier(c32, backend=backend)(x32.astype(np.float64)).dtype == np.float64
    assert Bezier(c32.astype(np.float64), backend=backend)(x32).dtype == np.float64
    assert Bezier([[0, 1, 2], [2, 3, 4]], backend=backend)(x32).dtype == np.float64
    assert Bezier(c32, backend=backend)([0, 1]).dtype == np.float64  # integer x


def test_backend_and_device_overrides() -> None:
    c = _rng("override").standard_normal((6, 3))
    x = np.linspace(0, 1, 9)
    bz = Bezier(c, backend="numpy")
    np.testing.assert_allclose(bz(x, backend="opencl", device=0), bz(x), atol=1e-14)
    bz_cl = Bezier(c, device=0)
    np.testing.assert_allclose(bz_cl(x, chunk=4), bz(x), atol=1e-14)
    assert clinterp.Bezier is Bezier


def test_high_degree_numpy_only() -> None:
    c = _rng("high").standard_normal(MAX_KERNEL_DEGREE + 2)
    x = np.linspace(0, 1, 5)
    # degree 65 is beyond the kernel but fine for the reference; its first derivative fits
    np.testing.assert_allclose(Bezier(c, backend="numpy")(x), _bpoly(c, x), atol=1e-11)
    np.testing.assert_allclose(Bezier(c)(x, 1), _bpoly(c, x, 1),
                               atol=1e-12 * np.abs(np.diff(c)).max() * 65)


@pytest.mark.slow
def test_million_points(dtype: type) -> None:
    n = size(1_000_000)
    rng = _rng("million")
    c = rng.standard_normal((6, 3)).astype(dtype)
    x = rng.random(n).astype(dtype)
    st_: dict = {}
    got = bezier_evaluate_cl(c, x, stats=st_)
    assert st_["kernel_s"] > 0
    want = bezier_evaluate(c.astype(np.float64), x.astype(np.float64))
    _check(got, want, dtype, 5, float(np.abs(c).max()))


def test_caller_arrays_stay_writable(backend: str) -> None:
    # the curve keeps read-only copies: the caller's c and w stay writable, and writing to
    # them afterwards does not change the curve (scipy's BPoly does not freeze them either)
    c = np.array([[0.0, 1.0], [1.0, 2.0], [3.0, 1.0]])
    w = np.array([1.0, 2.0, 1.0])
    poly, rat = Bezier(c, backend=backend), Bezier(c, w=w, backend=backend)
    before = poly(0.5), rat(0.5)
    assert c.flags.writeable and w.flags.writeable
    c[:] = 7.0
    w[1] = 9.0
    np.testing.assert_array_equal(poly(0.5), before[0])
    np.testing.assert_array_equal(rat(0.5), before[1])
    assert not poly.c.flags.writeable and not rat.w.flags.writeable


# -------------------------------------------------------------------------------- bad input


def test_constructor_errors() -> None:
    with pytest.raises(ValueError, match=r"c must have at least 1 dimension\(s\), got shape \(\)"):
        Bezier(1.0)
    with pytest.raises(ValueError, match=r"at least one coefficient, got shape \(0, 3\)"):
        Bezier(np.zeros((0, 3)))
    with pytest.raises(ValueError, match=r"c must be finite: 1 of 4 values"):
        Bezier([[0.0, 1.0], [np.nan, 2.0]])
    with pytest.raises(TypeError, match=r"c must hold real numbers, got dtype complex128"):
        Bezier(np.array([1.0, 2.0j]))
    with pytest.raises(TypeError, match=r"c must hold real numbers, got dtype <U1"):
        Bezier(["a", "b"])
    with pytest.raises(ValueError, match=r"c must be an array of real numbers"):
        Bezier([[1.0, 2.0], [3.0]])
    with pytest.raises(ValueError, match=r"backend must be one of \('opencl', 'numpy'\), got 'cu"):
        Bezier([1.0, 2.0], backend="cuda")
    with pytest.raises(TypeError, match=r"device must be None, an index"):
        Bezier([1.0, 2.0], device=True)


def test_call_errors(backend: str) -> None:
    bz = Bezier([[0.0, 1.0, 0.0], [1.0, 0.0, 1.0], [2.0, 2.0, 3.0]], backend=backend)
    with pytest.raises(ValueError, match=r"x must be finite: 1 of 3 .* \(first at index \(1,\)"):
        bz([0.1, np.nan, 0.3])
    with pytest.raises(TypeError, match=r"x must hold real numbers, got dtype complex128"):
        bz(np.array([0.5j]))
    with pytest.raises(ValueError, match=r"nu must be >= 0, got -1"):
        bz(0.5, -1)
    with pytest.raises(TypeError, match=r"nu must be an integer, got 1.5"):
        bz(0.5, 1.5)
    with pytest.raises(ValueError, match=r"chunk must be >= 1, got 0"):
        bz(0.5, chunk=0)
    with pytest.raises(ValueError, match=r"backend must be one of .* got 'gpu'"):
        bz(0.5, backend="gpu")
    with pytest.raises(ValueError, match=r"nu must be >= 0, got -2"):
        bz.derivative(-2)


def test_kernel_twin_errors() -> None:
    c = np.ones((MAX_KERNEL_DEGREE + 2, 3))
    with pytest.raises(ValueError, match=rf"degree <= {MAX_KERNEL_DEGREE}, got degree "
                       rf"{MAX_KERNEL_DEGREE + 1} \(c has shape \({MAX_KERNEL_DEGREE + 2}, 3\)\)"):
        bezier_evaluate_cl(c, [0.5])
    with pytest.raises(ValueError, match=r"degree <= 64"):
        Bezier(c)(0.5)
    with pytest.raises(TypeError, match=r"stats must be a dict or None, got list"):
        bezier_evaluate_cl([1.0, 2.0], [0.5], stats=[])
    with pytest.raises(TypeError, match=r"chunk must be an integer, got 'big'"):
        bezier_evaluate_cl([1.0, 2.0], [0.5], chunk="big")
    with pytest.raises(TypeError, match=r"device must be None, an index"):
        bezier_evaluate_cl([1.0, 2.0], [0.5], device=3.5)


@pytest.mark.parametrize("s", [0.0, 0.25, 0.5, 1.0])
def test_split_and_elevate(backend: str, s: float) -> None:
    c = _rng("split", s).standard_normal((6, 3))
    bz = Bezier(c, backend=backend)
    left, right = bz.split(s)
    assert left.degree == right.degree == 5
    t = np.linspace(0, 1, 21)
    np.testing.assert_allclose(left(t), _bpoly(c, s * t), atol=1e-13)
    np.testing.assert_allclose(right(t), _bpoly(c, s + (1 - s) * t), atol=1e-13)
    up = bz.elevate()
    assert up.degree == 6 and up.backend == backend
    np.testing.assert_allclose(up(t), _bpoly(c, t), atol=1e-13)
    with pytest.raises(ValueError, match=r"s must have 0 dimension\(s\), got shape \(2,\)"):
        bz.split([0.1, 0.2])


# method -> (new curves of a Bezier, their control points by the reference in float64, the
# original polynomial's parameter for each new curve's parameter x, derivative order)
_NEW_CURVES = {
    "derivative": (
        lambda bz: [bz.derivative(2)],
        lambda c64: [bezier_derivative_coefficients(c64, 2)],
        [lambda x: x],
        2,
    ),
    "split": (
        lambda bz: list(bz.split(0.3)),
        lambda c64: list(bezier_split(c64, 0.3)),
        [lambda x: 0.3 * x, lambda x: 0.3 + 0.7 * x],
        0,
    ),
    "split-f32-s": (  # the dtype of s does not matter, only that of c
        lambda bz: list(bz.split(np.float32(0.625))),
        lambda c64: list(bezier_split(c64, 0.625)),
        [lambda x: 0.625 * x, lambda x: 0.625 + 0.375 * x],
        0,
    ),
    "elevate": (
        lambda bz: [bz.elevate()],
        lambda c64: [degree_elevate(c64)],
        [lambda x: x],
        0,
    ),
}


@pytest.mark.parametrize("method", list(_NEW_CURVES))
def test_new_curves_keep_the_dtype(backend: str, dtype: type, method: str) -> None:
    # one rule for every method that returns a curve: the control points are computed in float64
    # and rounded once to the dtype of c (float32 stays float32), and the new curve's values
    # match the float64 polynomial within the float32 (float64) bound
    make, ref64, maps, nu = _NEW_CURVES[method]
    c = _rng("newcurve", method).standard_normal((7, 3)).astype(dtype)
    c64 = c.astype(np.float64)
    bz = Bezier(c, backend=backend)
    x = np.linspace(0, 1, 33).astype(dtype)
    for new, want_c, param in zip(make(bz), ref64(c64), maps):
        assert new.c.dtype == np.dtype(dtype)
        assert new.backend == backend
        np.testing.assert_array_equal(new.c, want_c.astype(dtype))  # rounded once
        got = new(x)
        want = _bpoly(c64, param(x.astype(np.float64)), nu)
        _check(got, want, dtype, new.degree, float(np.abs(want_c).max()))


@pytest.mark.parametrize("vw", [1, 2])
def test_kernel_narrow_lanes(vw: int) -> None:
    # the host picks 4..16 lanes; the kernel also supports 1 and 2 (scalar / narrow devices)
    from clinterp import engine
    from clinterp.bezier import _slot_table

    rng = _rng("lanes", vw)
    c = rng.standard_normal((6, 3))
    x = rng.random(2 * vw + 1)
    rt = engine.get_runtime()
    prog = rt.program("bezier", np.float64, {"N": 5, "DIM": 3, "VW": vw})
    (out,) = engine.launch(rt, prog, "bezier_eval", n=x.size, inputs=[x],
                           outputs=[((3,), np.float64)], consts=[_slot_table(c, vw)],
                           points_per_item=vw, chunk=vw + 1)
    np.testing.assert_allclose(out, _bpoly(c, x), rtol=0, atol=1e-13)


@pytest.mark.parametrize("dim", [1, 2, 3, 4, 5])
@pytest.mark.parametrize(("dt", "vw"), [(np.float32, 16), (np.float64, 8), (np.float64, 4)],
                         ids=["f32-16", "f64-8", "f64-4"])
def test_kernel_lane_layouts(dt: type, vw: int, dim: int) -> None:
    # every value size with a constant-swizzle path in bezier.cl (DIM 1..4 at 4, 8, 16 lanes)
    # and the generic shuffle path (DIM 5); full blocks and a tail block, against scipy
    from clinterp import engine
    from clinterp.bezier import _slot_table

    rng = _rng("layouts", dim, vw)
    c = rng.standard_normal((6, dim))
    x = rng.random(3 * vw + vw // 2 + 1)
    rt = engine.get_runtime()
    prog = rt.program("bezier", dt, {"N": 5, "DIM": dim, "VW": vw})
    (out,) = engine.launch(rt, prog, "bezier_eval", n=x.size, inputs=[x.astype(dt)],
                           outputs=[((dim,), dt)], consts=[_slot_table(c.astype(dt), vw)],
                           points_per_item=vw)
    _check(out, _bpoly(c.astype(dt), x.astype(dt)), dt, 5, float(np.abs(c).max()))


def test_default_chunk(monkeypatch: pytest.MonkeyPatch) -> None:
    # zero-copy (CPU) devices: one launch per largest allocation unless CLINTERP_CHUNK is set
    from clinterp import engine

    rng = _rng("default-chunk")
    c = rng.standard_normal((6, 3))
    x = rng.random(1000)
    want = _bpoly(c, x)
    st_: dict = {}
    got = bezier_evaluate_cl(c, x, stats=st_)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
    if engine.get_runtime().zero_copy:
        assert st_["chunks"] == 1
        assert st_["chunk"] == min(engine.get_runtime().max_alloc // (8 * 4), 2**31 - 1)
    monkeypatch.setenv("CLINTERP_CHUNK", "300")
    st_ = {}
    got = bezier_evaluate_cl(c, x, stats=st_)
    assert st_["chunks"] == 4 and st_["chunk"] == 300
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)


@pytest.mark.slow
@pytest.mark.parametrize("dtype_", [np.float32, np.float64], ids=["float32", "float64"])
def test_max_kernel_degree(dtype_: type) -> None:
    # the largest unrolled kernel (degree 64, 3-D; ~6 s to compile) over many work-groups: the
    # shuffle() version of bezier.cl crashed PoCL here (float32, 16 lanes, 5e4 points)
    rng = _rng("maxdeg", dtype_)
    c = rng.standard_normal((MAX_KERNEL_DEGREE + 1, 3)).astype(dtype_)
    x = rng.random(size(50_000)).astype(dtype_)
    _check(Bezier(c)(x), _bpoly(c, x), dtype_, MAX_KERNEL_DEGREE, float(np.abs(c).max()))
