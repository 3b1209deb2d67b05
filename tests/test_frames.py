"""Normals and orientations under a warp (clinterp.frames).

Oracles: ``np.linalg.inv(J).T @ n`` for normals, the geometric invariant ``J t . n' = 0`` for
tangents ``t . n = 0``, scipy.linalg.polar on individual matrices for the polar factor (plus
its defining properties: ``R`` orthonormal with det +1, ``R^T J`` symmetric positive
definite), and scipy.spatial.transform.Rotation for quaternions (scalar last, canonical sign).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from clinterp import frames
from clinterp.frames import (
    correct_rotations,
    matrix_to_quaternion,
    polar_rotation,
    quaternion_to_matrix,
    transform_normals,
)

EPS64 = float(np.finfo(np.float64).eps)
EPS32 = float(np.finfo(np.float32).eps)


def rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    return Rotation.random(n, rng=rng).as_matrix()


def near_identity(rng: np.random.Generator, n: int, eps: float) -> np.ndarray:
    return np.eye(3) + eps * rng.standard_normal((n, 3, 3))


def conditioned(rng: np.random.Generator, n: int, cond: float, sign: int = 1) -> np.ndarray:
    """``U diag(s) V`` with singular values in ``[1, cond]`` times a random scale, det sign
    ``sign``."""
    s = np.exp(rng.uniform(0, np.log(cond), (n, 3)))
    s[:, 0], s[:, 1] = 1.0, cond
    s *= 10.0 ** rng.uniform(-2, 2, (n, 1))
    m = rotations(rng, n) @ (s[:, :, None] * rotations(rng, n))
    if sign < 0:
        m[:, :, 0] *= -1
    return m


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def scipy_polar(m: np.ndarray) -> np.ndarray:
    flat = m.reshape(-1, 3, 3)
    return np.array([sla.polar(a)[0] for a in flat]).reshape(m.shape)


def canonical(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(q.reshape(-1, 4)).as_quat(canonical=True).reshape(q.shape)


# --------------------------------------------------------------------------------------------
# transform_normals
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(), (7,), (4, 5)])
@pytest.mark.parametrize("sign", [1, -1], ids=["det>0", "det<0"])
def test_normals_match_inverse_transpose(dtype, shape, sign):
    rng = np.random.default_rng(1)
    n = int(np.prod(shape))
    jac = conditioned(rng, n, 10.0, sign).reshape((*shape, 3, 3))
    nrm = rng.standard_normal((*shape, 3)).astype(dtype)
    out = transform_normals(jac, nrm)
    assert out.shape == (*shape, 3)
    assert out.dtype == dtype
    expected = unit(np.einsum("...ji,...j->...i", np.linalg.inv(jac), nrm.astype(np.float64)))
    # float64: the cofactor route is backward stable, error ~ cond * eps; float32: rounding
    # the float64 result
    tol = 100 * EPS64 if dtype == np.float64 else EPS32
    np.testing.assert_allclose(out, expected, rtol=0, atol=tol)
    np.testing.assert_allclose(np.linalg.norm(out.astype(np.float64), axis=-1), 1.0,
                               rtol=0, atol=4 * (EPS64 if dtype == np.float64 else EPS32))


@given(
    e=arrays(np.float64, (3, 3), elements=st.floats(-0.3, 0.3)),
    n=arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(
        lambda v: np.linalg.norm(v) > 1e-3),
    w=arrays(np.float64, 3, elements=st.floats(-1, 1)),
)
def test_mapped_tangents_stay_orthogonal_to_mapped_normal(e, n, w):
    """``(J t) . (J^{-T} n) = t . n = 0`` for a tangent ``t``: the corrected normal is normal
    to the corrected surface."""
    jac = np.eye(3) + e  # ||e||_2 <= 0.9: det > 0, cond <= 19
    t = np.cross(n, w)
    assume(np.abs(t).max() > 1e-6)
    t = t - (t @ n) / (n @ n) * n  # exactly tangent up to rounding
    n2 = transform_normals(jac, n)
    jt = jac @ t
    assert abs(jt @ n2) <= 64 * EPS64 * max(np.linalg.norm(jt), np.linalg.norm(t))
    assert abs(np.linalg.norm(n2) - 1) <= 4 * EPS64


def test_normals_tangent_plane_random_batch():
    rng = np.random.default_rng(2)
    jac = near_identity(rng, 2000, 0.05)
    n = unit(rng.standard_normal((2000, 3)))
    t1 = unit(np.cross(n, rng.standard_normal((2000, 3))))
    t2 = np.cross(n, t1)
    n2 = transform_normals(jac, n)
    for t in (t1, t2):
        assert np.abs(np.einsum("nij,nj,ni->n", jac, t, n2)).max() <= 1e-14


def test_normals_orientation_reversing_and_scale():
    rng = np.random.default_rng(3)
    n = rng.standard_normal((10, 3))
    mirror = np.diag([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(transform_normals(mirror, n), unit(n * [-1, 1, 1]),
                               rtol=0, atol=4 * EPS64)
    jac = conditioned(rng, 10, 5.0)
    ref = transform_normals(jac, n)
    # power-of-two scaling inside: huge and tiny Jacobians and normals give the same result
    for s_j, s_n in [(1e200, 1.0), (1e-200, 1.0), (1.0, 1e-300), (1e150, 1e300)]:
        np.testing.assert_allclose(transform_normals(jac * s_j, n * s_n), ref,
                                   rtol=0, atol=8 * EPS64)
    # subnormal input: the oracle is the same (already rounded) values, scaled up
    tiny_j, tiny_n = jac * 1e-310, n * 1e-315
    np.testing.assert_allclose(transform_normals(tiny_j, tiny_n),
                               transform_normals(tiny_j * 1e300, tiny_n * 1e300),
                               rtol=0, atol=8 * EPS64)
    # a uniform scaling or a rotation maps normals like points
    q = rotations(rng, 10)
    np.testing.assert_allclose(transform_normals(3.0 * q, n), unit(np.einsum("nij,nj->ni", q, n)),
                               rtol=0, atol=8 * EPS64)


def test_normals_zero_singular_and_nan_rows():
    jac = np.stack([np.eye(3)] * 6)
    jac[1] = np.diag([1.0, 1.0, 0.0])  # singular
    jac[2, 0, 1] = np.nan
    jac[5] = np.diag([1.0, 0.0, 0.0])  # singular, with a zero normal
    n = np.array([[1.0, 2, 2], [0, 0, 1], [0, 0, 1], [0, 0, 0], [np.inf, 0, 0], [0, 0, 0]])
    with np.errstate(all="raise"):  # no floating-point warnings leak out
        out = transform_normals(jac, n)
    np.testing.assert_allclose(out[0], [1 / 3, 2 / 3, 2 / 3], rtol=0, atol=4 * EPS64)
    assert np.isnan(out[1]).all()  # singular J, non-zero normal
    assert np.isnan(out[2]).all()  # NaN in J
    assert (out[3] == 0).all()  # zero normal stays zero
    assert np.isnan(out[4]).all()  # infinite normal
    assert (out[5] == 0).all()  # zero normal stays zero, even where J is singular


def test_normals_broadcast_and_empty():
    rng = np.random.default_rng(4)
    jac = near_identity(rng, 6, 0.1)
    n = rng.standard_normal((6, 3))
    per_row = transform_normals(jac, n)
    one_j = transform_normals(jac[2], n)
    np.testing.assert_array_equal(one_j[2], per_row[2])
    assert one_j.shape == (6, 3)
    one_n = transform_normals(jac, n[4])
    np.testing.assert_array_equal(one_n[4], per_row[4])
    outer = transform_normals(jac[:, None], n[None, :])
    assert outer.shape == (6, 6, 3)
    np.testing.assert_array_equal(outer[3, 3], per_row[3])
    empty = transform_normals(np.zeros((0, 3, 3)), np.zeros((0, 3), np.float32))
    assert empty.shape == (0, 3) and empty.dtype == np.float32


def test_normals_chunking(monkeypatch):
    rng = np.random.default_rng(5)
    jac = near_identity(rng, 50, 0.1)
    n = rng.standard_normal((50, 3))
    ref = transform_normals(jac, n)
    monkeypatch.setattr(frames, "_CHUNK", 7)
    np.testing.assert_array_equal(transform_normals(jac, n), ref)


def test_normals_dtypes():
    jac32 = np.eye(3, dtype=np.float32)
    assert transform_normals(jac32, np.ones(3, np.float32)).dtype == np.float32
    assert transform_normals(jac32, np.ones(3)).dtype == np.float64
    assert transform_normals(np.eye(3), np.ones(3, np.float32)).dtype == np.float32
    assert transform_normals(np.eye(3, dtype=int), [0, 0, 2]).dtype == np.float64


@pytest.mark.parametrize(
    ("jac", "n", "err", "msg"),
    [
        (np.zeros((5, 3, 4)), np.zeros((5, 3)), ValueError,
         r"jacobian must be Jacobian matrices of shape \(\.\.\., 3, 3\), got shape \(5, 3, 4\)"),
        (np.zeros(3), np.zeros(3), ValueError, r"jacobian must have at least 2 dimension"),
        (np.zeros((5, 3, 3)), np.zeros((5, 2)), ValueError,
         r"normals must be vectors of shape \(\.\.\., 3\), got shape \(5, 2\)"),
        (np.zeros((5, 3, 3)), np.zeros((4, 3)), ValueError,
         r"leading shapes do not broadcast: jacobian \(5, 3, 3\) \(leading \(5,\)\), "
         r"normals \(4, 3\) \(leading \(4,\)\)"),
        (np.zeros((2, 3, 3), complex), np.zeros(3), TypeError,
         r"jacobian must hold real numbers, got dtype complex128"),
        (np.eye(3), ["a", "b", "c"], TypeError, r"normals must hold real numbers"),
    ],
)
def test_normals_errors(jac, n, err, msg):
    with pytest.raises(err, match=msg):
        transform_normals(jac, n)


# --------------------------------------------------------------------------------------------
# polar_rotation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["newton", "svd"])
@pytest.mark.parametrize(
    ("kind", "param", "tol"),
    [
        ("near_identity", 1e-3, 2e-14),
        ("near_identity", 1e-1, 2e-14),
        ("conditioned", 10.0, 1e-13),
        ("conditioned", 1e4, 1e-10),
    ],
)
def test_polar_matches_scipy(method, kind, param, tol):
    rng = np.random.default_rng(6)
    jac = near_identity(rng, 300, param) if kind == "near_identity" else conditioned(
        rng, 300, param)
    jac = jac[np.linalg.det(jac) > 0].reshape(-1, 3, 3, 3)[:50]  # leading shape (50, 3)
    r = polar_rotation(jac, method=method)
    assert r.shape == jac.shape and r.dtype == np.float64
    np.testing.assert_allclose(r, scipy_polar(jac), rtol=0, atol=tol)


@pytest.mark.parametrize("method", ["newton", "svd"])
def test_polar_defining_properties(method):
    rng = np.random.default_rng(7)
    jac = near_identity(rng, 1000, 0.05)
    r = polar_rotation(jac, method=method)
    gram = np.swapaxes(r, 1, 2) @ r
    # scipy's SVD-based factor is good to ~5e-15; the Newton iteration to ~1e-15
    tol = 2e-15 if method == "newton" else 2e-14
    assert np.abs(gram - np.eye(3)).max() <= tol
    np.testing.assert_allclose(np.linalg.det(r), 1.0, rtol=0, atol=tol)
    s = np.swapaxes(r, 1, 2) @ jac
    assert np.abs(s - np.swapaxes(s, 1, 2)).max() <= tol
    assert (np.linalg.eigvalsh((s + np.swapaxes(s, 1, 2)) / 2) > 0).all()


@pytest.mark.parametrize("scale", [1.0, 1e-150, 1e150, 3.0])
def test_polar_of_a_rotation_is_itself(scale):
    q = rotations(np.random.default_rng(8), 200)
    np.testing.assert_allclose(polar_rotation(scale * q), q, rtol=0, atol=4 * EPS64)


def test_polar_subnormal_input():
    tiny = rotations(np.random.default_rng(8), 20) * 1e-310
    r = polar_rotation(tiny)
    np.testing.assert_allclose(r, polar_rotation(tiny * 1e300), rtol=0, atol=4 * EPS64)


def test_polar_svd_fallback(monkeypatch):
    """Rows that do not converge within NEWTON_MAX_ITER are redone by the SVD."""
    rng = np.random.default_rng(9)
    easy = near_identity(rng, 20, 1e-3)  # 3 iterations
    hard = conditioned(rng, 20, 1e6)  # ~8 iterations
    jac = np.concatenate([easy, hard])[rng.permutation(40)]
    ref = scipy_polar(jac)
    monkeypatch.setattr(frames, "_CHUNK", 16)
    calls = []
    svd = frames._polar_svd
    monkeypatch.setattr(frames, "_polar_svd", lambda m: calls.append(len(m)) or svd(m))
    np.testing.assert_allclose(polar_rotation(jac), ref, rtol=0, atol=1e-9)
    assert calls == []
    monkeypatch.setattr(frames, "NEWTON_MAX_ITER", 5)
    np.testing.assert_allclose(polar_rotation(jac), ref, rtol=0, atol=1e-9)
    assert calls == [20]  # just the hard rows, gathered from every chunk
    monkeypatch.setattr(frames, "NEWTON_MAX_ITER", 1)
    np.testing.assert_allclose(polar_rotation(jac), ref, rtol=0, atol=1e-9)
    assert calls[-1] == 40


@pytest.mark.parametrize("method", ["newton", "svd"])
def test_polar_nan_rows_and_empty(method):
    rng = np.random.default_rng(10)
    jac = near_identity(rng, 5, 0.1)
    jac[1, 2, 2] = np.nan
    jac[3, 0, 0] = -np.inf
    with np.errstate(all="raise"):
        r = polar_rotation(jac, method=method)
    assert np.isnan(r[[1, 3]]).all()
    ok = [0, 2, 4]
    np.testing.assert_allclose(r[ok], scipy_polar(jac[ok]), rtol=0, atol=2e-14)
    assert polar_rotation(np.zeros((0, 2, 3, 3)), method=method).shape == (0, 2, 3, 3)


def test_polar_float32():
    rng = np.random.default_rng(11)
    jac = near_identity(rng, 100, 0.1).astype(np.float32)
    r = polar_rotation(jac)
    assert r.dtype == np.float32
    np.testing.assert_allclose(r, scipy_polar(jac.astype(np.float64)), rtol=0, atol=EPS32)


def test_polar_ill_conditioned_near_singular():
    """Even far from the identity the Newton iteration stays as accurate as the SVD."""
    rng = np.random.default_rng(12)
    jac = conditioned(rng, 200, 1e10)
    r = polar_rotation(jac)
    assert np.abs(np.swapaxes(r, 1, 2) @ r - np.eye(3)).max() <= 4e-15
    np.testing.assert_allclose(np.linalg.det(r), 1.0, rtol=0, atol=4e-15)
    np.testing.assert_allclose(r, scipy_polar(jac), rtol=0, atol=1e-5)


@pytest.mark.parametrize("method", ["newton", "svd"])
def test_polar_rejects_orientation_reversing(method):
    jac = np.stack([np.eye(3)] * 12).reshape(3, 4, 3, 3)
    jac[0, 2] = np.diag([1.0, -1.0, 1.0])  # a reflection: det -1
    jac[1, 1] = np.diag([1.0, 1.0, 0.0])  # singular
    jac[2, 0] = 0.0  # zero
    jac[2, 3, 0, 0] = np.nan  # NaN rows are not counted
    with pytest.raises(
        ValueError,
        match=r"jacobian must be orientation preserving \(det > 0\) for a polar rotation: "
        r"3 of 12 matrices have det <= 0 \(first at index \(0, 2\): det = -1\)",
    ):
        polar_rotation(jac, method=method)
    with pytest.raises(ValueError, match=r"1 of 1 matrices have det <= 0 \(first at index \(\)"):
        polar_rotation(-np.eye(3), method=method)


def test_polar_sign_of_tiny_determinant_by_lu():
    """A nearly singular J whose triple-product determinant is pure rounding: the sign comes
    from LU, and the rotation is still proper."""
    rng = np.random.default_rng(13)
    jac = conditioned(rng, 100, 1e14)
    r = polar_rotation(jac)
    assert np.isfinite(r).all()
    np.testing.assert_allclose(np.linalg.det(r), 1.0, rtol=0, atol=1e-14)


@pytest.mark.parametrize(
    ("jac", "kw", "err", "msg"),
    [
        (np.zeros((2, 2)), {}, ValueError, r"jacobian must be Jacobian matrices of shape"),
        (np.eye(3), {"method": "qr"}, ValueError,
         r"method must be one of \('newton', 'svd'\), got 'qr'"),
        (np.eye(3, dtype=complex), {}, TypeError, r"jacobian must hold real numbers"),
    ],
)
def test_polar_errors(jac, kw, err, msg):
    with pytest.raises(err, match=msg):
        polar_rotation(jac, **kw)


# --------------------------------------------------------------------------------------------
# quaternions
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(), (9,), (2, 3)])
def test_quaternion_to_matrix_matches_scipy(dtype, shape):
    rng = np.random.default_rng(14)
    n = int(np.prod(shape))
    q = rng.standard_normal((n, 4)) * rng.uniform(0.1, 10, (n, 1))  # not normalised
    q = q.astype(dtype)
    r = quaternion_to_matrix(q.reshape((*shape, 4)))
    assert r.shape == (*shape, 3, 3) and r.dtype == dtype
    expected = Rotation.from_quat(q.astype(np.float64)).as_matrix().reshape((*shape, 3, 3))
    tol = 8 * EPS64 if dtype == np.float64 else EPS32
    np.testing.assert_allclose(r, expected, rtol=0, atol=tol)


@pytest.mark.parametrize("shape", [(), (50,), (5, 4)])
def test_matrix_to_quaternion_matches_scipy_canonical(dtype, shape):
    rng = np.random.default_rng(15)
    n = int(np.prod(shape))
    r = rotations(rng, n).astype(dtype)
    q = matrix_to_quaternion(r.reshape((*shape, 3, 3)))
    assert q.shape == (*shape, 4) and q.dtype == dtype
    expected = Rotation.from_matrix(r.astype(np.float64)).as_quat(canonical=True)
    tol = 8 * EPS64 if dtype == np.float64 else EPS32
    np.testing.assert_allclose(q.reshape(-1, 4), expected, rtol=0, atol=tol)
    assert (q[..., 3] >= 0).all()


def test_half_turns_canonical_sign():
    """``w == 0``: the first non-zero of x, y, z is positive, as scipy's canonical form."""
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, -1, 0], [0, 1, -1], [0, -1, 1],
                     [-1, 2, 3], [0, 0, -1]], dtype=np.float64)
    rot = Rotation.from_rotvec(np.pi * unit(axes))
    r = np.array([np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])])
    q = matrix_to_quaternion(np.concatenate([rot.as_matrix(), r]))
    expected = np.concatenate([rot.as_quat(canonical=True),
                               Rotation.from_matrix(r).as_quat(canonical=True)])
    np.testing.assert_allclose(q, expected, rtol=0, atol=8 * EPS64)
    np.testing.assert_array_equal(q[-3:], np.eye(4)[:3])  # exact, and no -0.0
    assert not np.signbit(q[-3:]).any()


@given(q=arrays(np.float64, 4, elements=st.floats(-1e3, 1e3)).filter(
    lambda v: np.abs(v).max() > 1e-3))
def test_quaternion_round_trip(q):
    r = quaternion_to_matrix(q)
    np.testing.assert_allclose(r, Rotation.from_quat(q).as_matrix(), rtol=0, atol=8 * EPS64)
    back = matrix_to_quaternion(r)
    assert back[3] >= 0
    expected = canonical(q)
    if abs(expected[3]) <= 8 * EPS64:  # w == 0 up to rounding: either sign is canonical
        expected *= np.sign(expected @ back)
    np.testing.assert_allclose(back, expected, rtol=0, atol=8 * EPS64)


def test_quaternion_scale_invariance_and_nan():
    rng = np.random.default_rng(16)
    q = rng.standard_normal((4, 4))
    ref = quaternion_to_matrix(q)
    for s in (1e-300, 1e300, -1.0):
        np.testing.assert_allclose(quaternion_to_matrix(s * q), ref, rtol=0, atol=4 * EPS64)
    tiny = q * 1e-315  # subnormal: compare with the same rounded values, scaled up
    np.testing.assert_allclose(quaternion_to_matrix(tiny), quaternion_to_matrix(tiny * 1e300),
                               rtol=0, atol=4 * EPS64)
    q[2, 1] = np.nan
    q[3, 0] = np.inf
    with np.errstate(all="raise"):
        r = quaternion_to_matrix(q)
        back = matrix_to_quaternion(r)
    assert np.isnan(r[2:]).all() and np.isnan(back[2:]).all()
    np.testing.assert_array_equal(r[:2], ref[:2])


def test_rotation_tolerance_per_dtype():
    r = rotations(np.random.default_rng(17), 200)
    matrix_to_quaternion(r.astype(np.float32))  # float32-rounded rotations pass the default
    noisy = r + 1e-9 * np.random.default_rng(18).standard_normal(r.shape)
    with pytest.raises(ValueError, match=r"not orthonormal"):
        matrix_to_quaternion(noisy)
    q = matrix_to_quaternion(noisy, atol=1e-7)  # e.g. matrices read from text
    np.testing.assert_allclose(q, matrix_to_quaternion(r), rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=4 * EPS64)


@pytest.mark.parametrize(
    ("func", "arg", "kw", "err", "msg"),
    [
        (quaternion_to_matrix, np.array([[0.0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 0]]), {},
         ValueError, r"q must be non-zero quaternions \(x, y, z, w\) to normalise: 2 of 3 are "
         r"zero \(first at index \(1,\)\)"),
        (quaternion_to_matrix, np.zeros((2, 3)), {}, ValueError,
         r"q must be quaternions \(x, y, z, w\) of shape \(\.\.\., 4\), got shape \(2, 3\)"),
        (matrix_to_quaternion, np.stack([np.eye(3), 2 * np.eye(3)]), {}, ValueError,
         r"r must be rotation matrices \(orthonormal within atol=1e-12, det \+1\): 1 of 2 are "
         r"not orthonormal \(first at index \(1,\): max \|R\^T R - I\| = 3\)"),
        (matrix_to_quaternion, np.diag([1.0, 1.0, -1.0]), {}, ValueError,
         r"r must be rotation matrices \(det \+1\): 1 of 1 are reflections \(first at index "
         r"\(\): det = -1\)"),
        (matrix_to_quaternion, np.eye(3, dtype=np.float32) * 1.0001, {}, ValueError,
         r"orthonormal within atol=1e-05"),
        (matrix_to_quaternion, np.zeros((4, 4)), {}, ValueError,
         r"r must be rotation matrices of shape \(\.\.\., 3, 3\), got shape \(4, 4\)"),
        (matrix_to_quaternion, np.eye(3), {"atol": "1e-6"}, TypeError,
         r"atol must be a real number, got '1e-6' \(str\)"),
        (matrix_to_quaternion, np.eye(3), {"atol": -1.0}, ValueError,
         r"atol must be a positive finite number, got -1.0"),
        (matrix_to_quaternion, np.eye(3), {"atol": True}, TypeError, r"atol must be a real"),
    ],
)
def test_quaternion_errors(func, arg, kw, err, msg):
    with pytest.raises(err, match=msg):
        func(arg, **kw)


# --------------------------------------------------------------------------------------------
# correct_rotations
# --------------------------------------------------------------------------------------------


def test_pure_rotation_warp_rotates_poses():
    """J = Q (a rigid warp) gives R' = Q R exactly, in both representations."""
    rng = np.random.default_rng(19)
    q_warp = rotations(rng, 100)
    r = rotations(rng, 100)
    out = correct_rotations(q_warp, r)
    np.testing.assert_allclose(out, q_warp @ r, rtol=0, atol=4 * EPS64)
    quats = Rotation.from_matrix(r).as_quat() * rng.choice([-1, 1], (100, 1))  # either sign
    out_q = correct_rotations(q_warp, quats)
    expected = (Rotation.from_matrix(q_warp) * Rotation.from_quat(quats)).as_quat(canonical=True)
    np.testing.assert_allclose(out_q, expected, rtol=0, atol=8 * EPS64)
    assert (out_q[:, 3] >= 0).all()


def test_correct_rotations_general_warp(dtype):
    rng = np.random.default_rng(20)
    jac = near_identity(rng, 60, 0.05).reshape(3, 20, 3, 3)
    r = rotations(rng, 60).reshape(3, 20, 3, 3)
    out = correct_rotations(jac, r.astype(dtype))
    assert out.shape == (3, 20, 3, 3) and out.dtype == dtype
    expected = scipy_polar(jac) @ r.astype(dtype).astype(np.float64)
    tol = 2e-14 if dtype == np.float64 else EPS32
    np.testing.assert_allclose(out, expected, rtol=0, atol=tol)
    q = matrix_to_quaternion(r).astype(dtype)
    out_q = correct_rotations(jac, q)
    assert out_q.shape == (3, 20, 4) and out_q.dtype == dtype
    expected_q = Rotation.from_matrix(scipy_polar(jac).reshape(-1, 3, 3)) * Rotation.from_quat(
        q.reshape(-1, 4).astype(np.float64))
    np.testing.assert_allclose(out_q.reshape(-1, 4), expected_q.as_quat(canonical=True),
                               rtol=0, atol=tol)


def test_correct_rotations_broadcast_dtypes_and_nan():
    rng = np.random.default_rng(21)
    jac = near_identity(rng, 8, 0.05)
    r = rotations(rng, 8)
    per_row = correct_rotations(jac, r)
    np.testing.assert_allclose(correct_rotations(jac[3], r)[3], per_row[3], rtol=0,
                               atol=2 * EPS64)
    np.testing.assert_allclose(correct_rotations(jac, r[5])[5], per_row[5], rtol=0,
                               atol=2 * EPS64)
    assert correct_rotations(jac[:, None], r[None]).shape == (8, 8, 3, 3)
    assert correct_rotations(jac.astype(np.float32), r).dtype == np.float64
    assert correct_rotations(jac, r.astype(np.float32)).dtype == np.float32
    q = matrix_to_quaternion(r)
    assert correct_rotations(jac, q.astype(np.float32)).dtype == np.float32
    jac[2, 1, 1] = np.nan
    r[4, 0, 0] = np.nan
    q[6, 3] = np.nan
    with np.errstate(all="raise"):
        out = correct_rotations(jac, r)
        out_q = correct_rotations(jac, q)
    assert np.isnan(out[[2, 4]]).all() and np.isnan(out_q[[2, 6]]).all()
    good = [0, 1, 3, 5, 7]
    np.testing.assert_allclose(out[good], per_row[good], rtol=0, atol=2 * EPS64)


@pytest.mark.parametrize(
    ("jac", "rot", "err", "msg"),
    [
        (np.eye(3), np.eye(3) * 1.01, ValueError,
         r"rotations must be rotation matrices \(orthonormal within atol=1e-12, det \+1\): "
         r"1 of 1 are not orthonormal"),
        (np.eye(3), np.stack([np.eye(3), np.diag([-1.0, 1, 1])]), ValueError,
         r"rotations must be rotation matrices \(det \+1\): 1 of 2 are reflections "
         r"\(first at index \(1,\)"),
        (np.eye(3), np.zeros((2, 4)), ValueError,
         r"rotations must be non-zero quaternions \(x, y, z, w\) to normalise: 2 of 2"),
        (np.diag([1.0, 1, -1]), np.eye(3), ValueError,
         r"jacobian must be orientation preserving \(det > 0\)"),
        (np.diag([1.0, 1, -1]), [0, 0, 0, 1], ValueError,
         r"jacobian must be orientation preserving \(det > 0\)"),
        (np.eye(3), np.zeros((5, 3)), ValueError,
         r"rotations must be rotation matrices of shape \(\.\.\., 3, 3\) or quaternions "
         r"\(x, y, z, w\) of shape \(\.\.\., 4\), got shape \(5, 3\)"),
        (np.eye(3), np.zeros(3), ValueError, r"got shape \(3,\)"),
        (np.zeros((4, 3, 3)), np.zeros((5, 4)), ValueError, r"leading shapes do not broadcast"),
        (np.zeros((4, 3, 3)), np.zeros((5, 3, 3)), ValueError,
         r"leading shapes do not broadcast"),
        (np.zeros((4, 3)), np.eye(3), ValueError, r"jacobian must be Jacobian matrices"),
    ],
)
def test_correct_rotations_errors(jac, rot, err, msg):
    with pytest.raises(err, match=msg):
        correct_rotations(jac, rot)


def test_correct_rotations_atol():
    noisy = np.eye(3) + 1e-8
    with pytest.raises(ValueError, match=r"not orthonormal"):
        correct_rotations(np.eye(3), noisy)
    np.testing.assert_allclose(correct_rotations(np.eye(3), noisy, atol=1e-6), noisy,
                               rtol=0, atol=4 * EPS64)


def test_public_names():
    assert sorted(frames.__all__) == [
        "correct_rotations", "matrix_to_quaternion", "polar_rotation", "quaternion_to_matrix",
        "transform_normals",
    ]
