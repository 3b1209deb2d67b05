"""Frames under a spatial warp: surface normals and orientations corrected by the Jacobian.

A warp ``x -> f(x)`` (a distortion correction) moves points; attached directions move with its
Jacobian ``J = df/dx`` (``J[..., a, b] = d f_a / d x_b``, shape ``(..., 3, 3)``):

- a tangent vector ``t`` becomes ``J t``;
- a surface normal ``n`` becomes ``J^{-T} n`` (it must stay orthogonal to every mapped tangent),
  renormalised: :func:`transform_normals`;
- an orientation (a rotation ``R``, e.g. the pose of a tracked sensor) becomes ``Q R`` with ``Q``
  the rotation factor of the polar decomposition ``J = Q S`` (the rotation closest to ``J``;
  ``S`` symmetric positive definite carries the local stretch): :func:`polar_rotation`,
  :func:`correct_rotations`.

Quaternions are scalar-last ``(x, y, z, w)``, as in
:meth:`scipy.spatial.transform.Rotation.from_quat` / ``as_quat``; returned quaternions are
canonical (``w >= 0``, see :func:`matrix_to_quaternion`).

Everything is computed in float64 (float32 in -> float32 out), in blocks of rows that stay in
cache. NaN or infinite input rows give NaN output rows (so ``outside="nan"`` Jacobians pass
through); every other bad input raises (nothing partial is returned), naming the argument, how
many rows are bad and the first one.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterator
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from ._validate import as_real_array, result_dtype

__all__ = [
    "correct_rotations",
    "matrix_to_quaternion",
    "polar_rotation",
    "quaternion_to_matrix",
    "transform_normals",
]

PolarMethod = Literal["newton", "svd"]
POLAR_METHODS: tuple[str, ...] = ("newton", "svd")

#: rows per block: 9 float64 component arrays of this length stay in L2 cache
_CHUNK = 8192
#: Newton iterations before a row falls back to the SVD (near-identity Jacobians need 3-4)
NEWTON_MAX_ITER = 12
#: a row has converged when an update moves no entry by more than this; the quadratic
#: convergence then leaves the accepted iterate within ~tol^2 / 2 ~ 1e-16 of the polar factor
NEWTON_TOL = 2.0**-26
#: below this ``|det|`` of a power-of-two normalised matrix its sign is recomputed by LU
_DET_RECHECK = 1e-12
#: default orthonormality tolerance ``max |R^T R - I|`` of rotation matrices, per input dtype
ROTATION_ATOL: dict[np.dtype, float] = {
    np.dtype(np.float32): 1e-5,
    np.dtype(np.float64): 1e-12,
}


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _as_stack(a: ArrayLike, name: str, tail: tuple[int, ...], what: str) -> np.ndarray:
    """``a`` as a real array of shape ``(..., *tail)`` (float32 kept, else float64; NaN
    allowed)."""
    arr = as_real_array(a, name, min_ndim=len(tail), finite=False)
    if arr.shape[arr.ndim - len(tail):] != tail:
        want = ", ".join(("...", *(str(t) for t in tail)))
        raise ValueError(f"{name} must be {what} of shape ({want}), got shape {arr.shape}")
    return arr


def _broadcast_lead(*named: tuple[str, np.ndarray, int]) -> tuple[int, ...]:
    """Broadcast leading shapes; ``named`` holds ``(name, array, number of trailing dims)``."""
    leads = [a.shape[: a.ndim - k] for _, a, k in named]
    try:
        return tuple(np.broadcast_shapes(*leads))
    except ValueError:
        desc = ", ".join(
            f"{name} {a.shape} (leading {a.shape[: a.ndim - k]})" for name, a, k in named
        )
        raise ValueError(f"leading shapes do not broadcast: {desc}") from None


def _flat(a: np.ndarray, lead: tuple[int, ...], tail: tuple[int, ...]) -> np.ndarray:
    """``a`` broadcast to ``lead + tail`` and flattened to ``(n, *tail)`` (a view if it can)."""
    return np.broadcast_to(a, lead + tail).reshape((-1, *tail))


def _index(flat_index: int, lead: tuple[int, ...]) -> tuple[int, ...]:
    return tuple(int(i) for i in np.unravel_index(flat_index, lead)) if lead else ()


def _check_atol(atol: Any, dtype: np.dtype) -> float:
    if atol is None:
        return ROTATION_ATOL[np.dtype(dtype)]
    if isinstance(atol, bool) or not isinstance(atol, numbers.Real):
        raise TypeError(f"atol must be a real number, got {atol!r} ({type(atol).__name__})")
    value = float(atol)
    if not (value > 0 and np.isfinite(value)):
        raise ValueError(f"atol must be a positive finite number, got {atol!r}")
    return value


def _check_rotations(r: np.ndarray, name: str, atol: float) -> np.ndarray:
    """Raise unless every finite ``(3, 3)`` matrix of ``r`` is a rotation: orthonormal within
    ``atol`` (``max |R^T R - I| <= atol``) and ``det R > 0``. Returns the flat mask of the
    finite matrices."""
    lead = r.shape[:-2]
    flat = r.reshape(-1, 3, 3)
    n = flat.shape[0]
    err = np.empty(n)
    det = np.empty(n)
    for sl in _chunks(n):
        x = _block(flat[sl])
        a, b, c = x[:, 0], x[:, 1], x[:, 2]
        with np.errstate(invalid="ignore", over="ignore"):
            e = np.abs(_dot(a, a) - 1)
            for u, v in ((b, b), (c, c)):
                np.maximum(e, np.abs(_dot(u, v) - 1), out=e)
            for u, v in ((a, b), (a, c), (b, c)):
                np.maximum(e, np.abs(_dot(u, v)), out=e)
            err[sl] = e
            det[sl] = _dot(a, _cross(b, c))
    finite = np.isfinite(err)
    not_orth = finite & (err > atol)
    if not_orth.any():
        count = int(np.count_nonzero(not_orth))
        i = int(np.argmax(not_orth))
        raise ValueError(
            f"{name} must be rotation matrices (orthonormal within atol={atol:g}, det +1): "
            f"{count} of {n} are not orthonormal (first at index {_index(i, lead)}: "
            f"max |R^T R - I| = {err[i]:.3g})"
        )
    reflect = finite & ~(det > 0)
    if reflect.any():
        count = int(np.count_nonzero(reflect))
        i = int(np.argmax(reflect))
        raise ValueError(
            f"{name} must be rotation matrices (det +1): {count} of {n} are reflections "
            f"(first at index {_index(i, lead)}: det = {det[i]:.6g})"
        )
    return finite


# --------------------------------------------------------------------------------------------
# 3x3 arithmetic on blocks: X has shape (3, 3, c), X[i, j] the (i, j) entries of c matrices
# --------------------------------------------------------------------------------------------


def _chunks(n: int) -> Iterator[slice]:
    size = _CHUNK
    for start in range(0, n, size):
        yield slice(start, min(start + size, n))


def _block(m: np.ndarray) -> np.ndarray:
    """``(c, 3, 3)`` -> a new contiguous float64 ``(3, 3, c)`` block (always a copy: blocks
    are modified in place)."""
    return np.array(np.moveaxis(m, 0, -1), dtype=np.float64, order="C", copy=True)


def _pow2_normalise(x: np.ndarray) -> None:
    """Scale each matrix/vector of a block (last axis: the row) in place by the power of two
    that brings its largest entry into [0.5, 1): exact, and keeps cofactors, determinants and
    squared norms clear of overflow and underflow. Zero and non-finite rows are left alone."""
    axes = tuple(range(x.ndim - 1))
    x *= _pow2_scale(np.abs(x).max(axis=axes))


def _pow2_scale(big: np.ndarray) -> np.ndarray:
    """``2**-e`` with ``big = f 2**e``, ``0.5 <= f < 1`` (1 for zero and non-finite ``big``);
    clipped to the normal range, so a subnormal maximum is brought to at least ``2**-53``."""
    with np.errstate(invalid="ignore"):
        _, e = np.frexp(big)
    return np.ldexp(1.0, np.clip(-e, -1022, 1022))


def _cofactor(x: np.ndarray, out: np.ndarray, tmp: np.ndarray) -> np.ndarray:
    """Cofactor matrix ``cof(X) = det(X) X^{-T}`` of a block: with ``a, b, c`` the columns of
    ``X`` its columns are ``b x c``, ``c x a``, ``a x b``."""
    cols = x[:, 0], x[:, 1], x[:, 2]
    for j in range(3):
        u, v = cols[(j + 1) % 3], cols[(j + 2) % 3]
        for i in range(3):
            p, q = (i + 1) % 3, (i + 2) % 3
            o = out[i, j]
            np.multiply(u[p], v[q], out=o)
            np.multiply(u[q], v[p], out=tmp)
            o -= tmp
    return out


def _det_from_cofactor(x: np.ndarray, cof: np.ndarray) -> np.ndarray:
    """``det X = a . (b x c)``."""
    det = x[0, 0] * cof[0, 0]
    det += x[1, 0] * cof[1, 0]
    det += x[2, 0] * cof[2, 0]
    return det


def _recheck_det(x: np.ndarray, det: np.ndarray) -> np.ndarray:
    """Redo, in place, the determinants of a power-of-two normalised block that are too small
    for the triple product's sign to be trusted (its absolute error is ~1e-15 with entries
    below 1) by LU with partial pivoting, whose error is relative to ``det`` itself."""
    small = np.flatnonzero(np.abs(det) <= _DET_RECHECK)
    if small.size:
        det[small] = np.linalg.det(np.moveaxis(x[:, :, small], -1, 0))
    return det


def _det_rows(m: np.ndarray) -> np.ndarray:
    """Determinants of a ``(c, 3, 3)`` stack by the triple product of its columns."""
    a, b, c = m[:, :, 0], m[:, :, 1], m[:, :, 2]
    return np.einsum("ni,ni->n", a, np.cross(b, c))


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Dot products of ``(3, c)`` column blocks."""
    d = u[0] * v[0]
    d += u[1] * v[1]
    d += u[2] * v[2]
    return d


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross products of ``(3, c)`` column blocks."""
    return np.stack([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                     u[0] * v[1] - u[1] * v[0]])


# --------------------------------------------------------------------------------------------
# normals
# --------------------------------------------------------------------------------------------


def transform_normals(jacobian: ArrayLike, normals: ArrayLike) -> np.ndarray:
    """Map surface normals through a warp: ``n' = J^{-T} n / |J^{-T} n|``.

    Computed without an inverse: ``J^{-T} = cof(J) / det(J)``, so
    ``n' = sign(det J) cof(J) n / |cof(J) n|``, with the cofactor matrix built from cross
    products of the columns of ``J`` (each matrix and normal first scaled by a power of two, so
    that neither large nor tiny entries overflow). Orientation-reversing warps (``det J < 0``)
    are handled by the sign; ``n'`` is orthogonal to ``J t`` for every tangent ``t . n = 0``.

    Parameters
    ----------
    jacobian : array_like, shape (..., 3, 3)
        ``J[..., a, b] = d f_a / d x_b`` at the points the normals belong to.
    normals : array_like, shape (..., 3)
        Normals; need not be unit length. The leading shapes of ``jacobian`` and ``normals``
        broadcast against each other (one Jacobian for many normals, or the reverse).

    Returns
    -------
    ndarray, shape (broadcast leading shape, 3)
        Unit normals, float32 for float32 ``normals``, else float64 (computed in float64
        either way).

        - A zero normal gives a zero normal (the usual "no normal" marker), whatever ``J``
          (as long as it is finite).
        - A non-zero normal at a singular ``J`` (``det J == 0`` in floating point: the warp
          collapses the neighbourhood and the normal's sign is undefined) gives NaN.
        - NaN or infinite values in the ``J`` or ``n`` of a row give NaN for that row.

    Raises
    ------
    TypeError
        Non-real input (complex, strings, objects).
    ValueError
        Wrong shapes, or leading shapes that do not broadcast.
    """
    jac = _as_stack(jacobian, "jacobian", (3, 3), "Jacobian matrices")
    nrm = _as_stack(normals, "normals", (3,), "vectors")
    out_dtype = result_dtype(nrm)
    lead = _broadcast_lead(("jacobian", jac, 2), ("normals", nrm, 1))
    jf = _flat(jac, lead, (3, 3))
    nf = _flat(nrm, lead, (3,))
    n = jf.shape[0]
    out = np.empty((n, 3), dtype=out_dtype)
    c = min(n, _CHUNK)
    cof = np.empty((3, 3, c))
    tmp = np.empty(c)
    for sl in _chunks(n):
        k = sl.stop - sl.start
        x = _block(jf[sl])
        v = np.array(nf[sl].T, dtype=np.float64)  # (3, k)
        finite = np.isfinite(x).all(axis=(0, 1)) & np.isfinite(v).all(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):  # non-finite rows: NaN below
            _pow2_normalise(x)
            _pow2_normalise(v)
            cf = _cofactor(x, cof[..., :k], tmp[:k])
            det = _recheck_det(x, _det_from_cofactor(x, cf))
            m = cf[:, 0] * v[0]
            m += cf[:, 1] * v[1]
            m += cf[:, 2] * v[2]
            length = np.sqrt(_dot(m, m))
            scale = np.where(length > 0, np.sign(det) / length, 0.0)
            nonzero = (v != 0).any(axis=0)
            scale[finite & ~nonzero] = 0.0  # zero stays zero
            scale[~finite | (nonzero & (det == 0))] = np.nan
            m *= scale
        out[sl] = m.T
    return out.reshape((*lead, 3))


# --------------------------------------------------------------------------------------------
# polar decomposition
# --------------------------------------------------------------------------------------------


def _polar_newton_block(
    x: np.ndarray, cof: np.ndarray, tmp: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scaled Newton iteration for the polar factor of a block with ``det > 0`` (rows already
    power-of-two normalised): ``X <- (zeta X + zeta^{-1} X^{-T}) / 2`` with the determinant
    scaling ``zeta = det(X)^{-1/3}``, i.e. ``X <- zeta (X + zeta cof(X)) / 2``.

    Returns the last iterate, a mask of the rows that converged (last update <=
    :data:`NEWTON_TOL` with ``det > 0``) and the determinants of the input rows. ``x`` and
    ``cof`` are overwritten.
    """
    ok = np.zeros(x.shape[-1], dtype=bool)
    det0 = np.empty(0)
    for it in range(NEWTON_MAX_ITER):
        cf = _cofactor(x, cof, tmp)
        det = _det_from_cofactor(x, cf)
        if it == 0:
            det0 = _recheck_det(x, det).copy()
        positive = det > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            zeta = np.cbrt(det, out=det)
            np.reciprocal(zeta, out=zeta)
            cf *= zeta
            cf += x
            cf *= 0.5 * zeta
            x -= cf
            np.abs(x, out=x)
            step = x.max(axis=(0, 1))
        x, cof = cf, x
        ok = positive & (step <= NEWTON_TOL)
        if ok.all():
            break
    return x, ok, det0


def _polar_svd(m: np.ndarray) -> np.ndarray:
    """Polar factor ``U V^T`` of a ``(k, 3, 3)`` float64 stack of finite matrices with
    ``det > 0``, by the SVD (a smallest-singular-vector sign fix keeps ``det = +1`` when
    rounding makes ``det(U V^T) < 0`` for a nearly singular matrix)."""
    u, _, vt = np.linalg.svd(m)
    r = np.matmul(u, vt)
    flip = _det_rows(r) < 0
    if flip.any():
        u[flip, :, 2] *= -1
        r[flip] = np.matmul(u[flip], vt[flip])
    return r


def _polar64(jf: np.ndarray, lead: tuple[int, ...], method: str) -> np.ndarray:
    """Polar factors of a flat ``(n, 3, 3)`` stack, float64; raises for ``det <= 0``.

    Determinants are taken on power-of-two normalised rows, so they cannot underflow or
    overflow for any finite matrix of full numerical rank. For ``"newton"`` they come from the
    first iteration (no separate pass); the error is raised before anything is returned.
    """
    n = jf.shape[0]
    out = np.empty((n, 3, 3))
    det = np.empty(n)
    finite = np.empty(n, dtype=bool)
    c = min(n, _CHUNK)
    cof = np.empty((3, 3, c))
    tmp = np.empty(c)
    fallback: list[np.ndarray] = []
    for sl in _chunks(n):
        k = sl.stop - sl.start
        x = _block(jf[sl])
        fin = np.isfinite(x).all(axis=(0, 1))
        finite[sl] = fin
        if not fin.all():
            x[:, :, ~fin] = np.eye(3)[:, :, None]
        _pow2_normalise(x)
        if method == "svd":
            d = _det_from_cofactor(x, _cofactor(x, cof[..., :k], tmp[:k]))
            det[sl] = _recheck_det(x, d)
            continue
        r, ok, det[sl] = _polar_newton_block(x, cof[..., :k], tmp[:k])
        if not fin.all():
            r[:, :, ~fin] = np.nan
            ok |= ~fin
        out[sl] = np.moveaxis(r, -1, 0)
        if not ok.all():
            fallback.append(sl.start + np.flatnonzero(~ok))
    bad = finite & ~(det > 0)
    if bad.any():
        count = int(np.count_nonzero(bad))
        i = int(np.argmax(bad))
        raise ValueError(
            f"jacobian must be orientation preserving (det > 0) for a polar rotation: "
            f"{count} of {n} matrices have det <= 0 (first at index {_index(i, lead)}: "
            f"det = {np.linalg.det(np.asarray(jf[i], dtype=np.float64)):.6g}); the warp "
            f"folds space there"
        )
    if method == "svd":
        out[~finite] = np.nan
        fallback = [np.flatnonzero(finite)]
    if fallback:
        idx = np.concatenate(fallback)
        if idx.size:
            out[idx] = _polar_svd(np.asarray(jf[idx], dtype=np.float64))
    return out


def polar_rotation(jacobian: ArrayLike, *, method: PolarMethod = "newton") -> np.ndarray:
    """Rotation factor ``R`` of the polar decomposition ``J = R S`` (``S`` symmetric positive
    definite): the rotation closest to ``J`` in the Frobenius norm.

    Parameters
    ----------
    jacobian : array_like, shape (..., 3, 3)
        Jacobians of an orientation-preserving warp (``det J > 0``).
    method : {"newton", "svd"}
        ``"newton"`` (default): Newton's iteration ``X <- (zeta X + zeta^{-1} X^{-T}) / 2``
        with determinant scaling and cofactor inverses, on blocks of rows; it converges
        quadratically (3-4 iterations for the usual near-identity distortion Jacobians) to
        within ~1e-16 and is ~15x faster than the SVD at 1e6 matrices. Rows that have not
        converged after :data:`NEWTON_MAX_ITER` iterations are redone by the SVD.
        ``"svd"``: ``R = U V^T`` from a batched SVD ``J = U diag(s) V^T`` for every row.

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rotations (orthonormal, ``det R = +1``), float32 for float32 input, else float64
        (computed in float64). Rows of ``J`` holding NaN or infinities give NaN rows.

    Raises
    ------
    TypeError
        Non-real input.
    ValueError
        Wrong shape, an unknown ``method``, or a finite ``J`` with ``det J <= 0`` (the warp is
        not orientation preserving there, so no rotation represents it; the message says how
        many and the first index).
    """
    jac = _as_stack(jacobian, "jacobian", (3, 3), "Jacobian matrices")
    if method not in POLAR_METHODS:
        raise ValueError(f"method must be one of {POLAR_METHODS}, got {method!r}")
    lead = jac.shape[:-2]
    r = _polar64(jac.reshape(-1, 3, 3), lead, method)
    return r.astype(result_dtype(jac), copy=False).reshape((*lead, 3, 3))


# --------------------------------------------------------------------------------------------
# quaternions (x, y, z, w)
# --------------------------------------------------------------------------------------------


def _unit_quaternions(qf: np.ndarray, lead: tuple[int, ...], name: str) -> np.ndarray:
    """Normalised float64 copy of a flat ``(n, 4)`` stack; zero rows raise, non-finite rows
    become NaN."""
    q = np.array(qf, dtype=np.float64)
    big = np.abs(q).max(axis=1) if q.shape[0] else np.empty(0)
    zero = big == 0
    if zero.any():
        count = int(np.count_nonzero(zero))
        i = int(np.argmax(zero))
        raise ValueError(
            f"{name} must be non-zero quaternions (x, y, z, w) to normalise: {count} of "
            f"{q.shape[0]} are zero (first at index {_index(i, lead)})"
        )
    finite = np.isfinite(big)
    q[~finite] = np.nan
    q *= _pow2_scale(big)[:, None]
    q /= np.sqrt(np.einsum("ij,ij->i", q, q))[:, None]
    return q


def _quat_to_matrix64(q: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(n, 4)`` (x, y, z, w) -> rotation matrices ``(n, 3, 3)``."""
    n = q.shape[0]
    out = np.empty((n, 3, 3))
    for sl in _chunks(n):
        x, y, z, w = np.array(q[sl].T)
        r = np.empty((3, 3, x.size))
        xx, yy, zz = x * x, y * y, z * z
        xy, xz, yz = x * y, x * z, y * z
        wx, wy, wz = w * x, w * y, w * z
        r[0, 0] = 1 - 2 * (yy + zz)
        r[0, 1] = 2 * (xy - wz)
        r[0, 2] = 2 * (xz + wy)
        r[1, 0] = 2 * (xy + wz)
        r[1, 1] = 1 - 2 * (xx + zz)
        r[1, 2] = 2 * (yz - wx)
        r[2, 0] = 2 * (xz - wy)
        r[2, 1] = 2 * (yz + wx)
        r[2, 2] = 1 - 2 * (xx + yy)
        out[sl] = np.moveaxis(r, -1, 0)
    return out


def _canonical(q: np.ndarray) -> np.ndarray:
    """Flip ``q`` to ``-q`` where needed so that the first non-zero of ``(w, x, y, z)`` is
    positive (scipy's ``as_quat(canonical=True)``); ``-0.0`` becomes ``0.0``."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    neg = (w < 0) | ((w == 0) & ((x < 0) | ((x == 0) & ((y < 0) | ((y == 0) & (z < 0))))))
    q[neg] *= -1
    q += 0.0
    return q


def _matrix_to_quat64(r: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(n, 3, 3)`` -> canonical unit quaternions ``(n, 4)`` by Shepperd's
    method: of ``t_x = 4x^2 = 1 + R_00 - R_11 - R_22``, ``t_y``, ``t_z`` and
    ``t_w = 4w^2 = 1 + tr R`` take the largest, ``t_k >= 1`` for a rotation, and
    ``s = 4 |q_k| = 2 sqrt(t_k)``; then ``q_k = t_k / s`` and the other three components are
    sums/differences of opposite off-diagonal entries divided by ``s``, so no division is
    ill-conditioned."""
    n = r.shape[0]
    out = np.empty((n, 4))
    for sl in _chunks(n):
        m = _block(r[sl])
        r00, r11, r22 = m[0, 0], m[1, 1], m[2, 2]
        t = np.stack([1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22,
                      1 + r00 + r11 + r22])
        case = np.argmax(t, axis=0)  # 0, 1, 2, 3: x, y, z, w largest
        tk = np.take_along_axis(t, case[None], axis=0)[0]
        with np.errstate(invalid="ignore", divide="ignore"):
            inv = 0.5 / np.sqrt(tk)  # 1 / s
        d21, d02, d10 = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]
        s01, s02, s12 = m[0, 1] + m[1, 0], m[0, 2] + m[2, 0], m[1, 2] + m[2, 1]
        # numerators of (x, y, z, w) per case (rows: the case, columns: the component)
        table = ((tk, s01, s02, d21), (s01, tk, s12, d02), (s02, s12, tk, d10),
                 (d21, d02, d10, tk))
        q = np.empty((4, tk.size))
        for j in range(4):
            np.choose(case, [table[k][j] for k in range(4)], out=q[j])
        q *= inv
        # exact for an orthonormal R; renormalise the small defect of one within atol
        with np.errstate(invalid="ignore"):
            q /= np.sqrt(_dot4(q))
        out[sl] = q.T
    return _canonical(out)


def _dot4(q: np.ndarray) -> np.ndarray:
    d = q[0] * q[0]
    for j in (1, 2, 3):
        d += q[j] * q[j]
    return d


def quaternion_to_matrix(q: ArrayLike) -> np.ndarray:
    """Rotation matrices from quaternions ``(x, y, z, w)`` (scalar last, like
    :meth:`scipy.spatial.transform.Rotation.from_quat`).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions; normalised first (any non-zero length is accepted, ``q`` and ``-q`` give
        the same rotation).

    Returns
    -------
    ndarray, shape (..., 3, 3)
        Rotation matrices, float32 for float32 input, else float64 (computed in float64). Rows
        holding NaN or infinities give NaN.

    Raises
    ------
    TypeError
        Non-real input.
    ValueError
        Wrong shape, or a zero quaternion (says how many and the first index).
    """
    qq = _as_stack(q, "q", (4,), "quaternions (x, y, z, w)")
    lead = qq.shape[:-1]
    unit = _unit_quaternions(qq.reshape(-1, 4), lead, "q")
    r = _quat_to_matrix64(unit)
    return r.astype(result_dtype(qq), copy=False).reshape((*lead, 3, 3))


def matrix_to_quaternion(r: ArrayLike, *, atol: float | None = None) -> np.ndarray:
    """Quaternions ``(x, y, z, w)`` of rotation matrices, by Shepperd's method.

    Parameters
    ----------
    r : array_like, shape (..., 3, 3)
        Rotation matrices: orthonormal within ``atol`` and ``det = +1``.
    atol : float, optional
        Tolerance on ``max |R^T R - I|``; default :data:`ROTATION_ATOL` of the input dtype
        (1e-5 for float32, 1e-12 for float64). Loosen it for matrices read from text with few
        digits.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions, float32 for float32 input, else float64 (computed in float64).
        Canonical sign: ``w >= 0``, and when ``w == 0`` the first non-zero of ``x, y, z`` is
        positive (as scipy's ``Rotation.as_quat(canonical=True)``). Rows holding NaN or
        infinities give NaN.

    Raises
    ------
    TypeError
        Non-real input, or a non-numeric ``atol``.
    ValueError
        Wrong shape, a matrix that is not orthonormal within ``atol`` or is a reflection
        (says how many and the first index), or a bad ``atol``.
    """
    rr = _as_stack(r, "r", (3, 3), "rotation matrices")
    tol = _check_atol(atol, result_dtype(rr))
    _check_rotations(rr, "r", tol)
    lead = rr.shape[:-2]
    q = _matrix_to_quat64(np.asarray(rr.reshape(-1, 3, 3), dtype=np.float64))
    return q.astype(result_dtype(rr), copy=False).reshape((*lead, 4))


# --------------------------------------------------------------------------------------------
# orientations
# --------------------------------------------------------------------------------------------


def correct_rotations(
    jacobian: ArrayLike, rotations: ArrayLike, *, atol: float | None = None
) -> np.ndarray:
    """Carry orientations through a warp: ``R' = polar_rotation(J) @ R``.

    Parameters
    ----------
    jacobian : array_like, shape (..., 3, 3)
        Jacobians of the warp at the poses' positions (``det J > 0``).
    rotations : array_like, shape (..., 3, 3) or (..., 4)
        Orientations as rotation matrices (orthonormal within ``atol``, ``det +1``) or as
        quaternions ``(x, y, z, w)`` (normalised first; not zero). The trailing shape picks the
        representation: ``(3, 3)`` matrices, ``(4,)`` quaternions. Leading shapes broadcast
        against those of ``jacobian``.
    atol : float, optional
        Orthonormality tolerance of rotation matrices (see :func:`matrix_to_quaternion`);
        ignored for quaternions.

    Returns
    -------
    ndarray, shape (broadcast leading shape, 3, 3) or (broadcast leading shape, 4)
        The corrected orientations in the representation of ``rotations``, float32 for float32
        ``rotations``, else float64 (computed in float64). Quaternions come back canonical
        (``w >= 0``, see :func:`matrix_to_quaternion`), whatever the sign of the input. Rows
        where ``J`` or the rotation holds NaN or infinities give NaN.

    Raises
    ------
    TypeError
        Non-real input, or a non-numeric ``atol``.
    ValueError
        Wrong shapes, leading shapes that do not broadcast, matrices that are not rotations,
        zero quaternions, or ``det J <= 0`` (see :func:`polar_rotation`).
    """
    jac = _as_stack(jacobian, "jacobian", (3, 3), "Jacobian matrices")
    rot = as_real_array(rotations, "rotations", min_ndim=1, finite=False)
    out_dtype = result_dtype(rot)
    if rot.shape[-1] == 4:
        lead = _broadcast_lead(("jacobian", jac, 2), ("rotations", rot, 1))
        rm = _quat_to_matrix64(_unit_quaternions(rot.reshape(-1, 4), rot.shape[:-1],
                                                 "rotations"))
        rm = rm.reshape((*rot.shape[:-1], 3, 3))
    elif rot.ndim >= 2 and rot.shape[-2:] == (3, 3):
        tol = _check_atol(atol, out_dtype)
        lead = _broadcast_lead(("jacobian", jac, 2), ("rotations", rot, 2))
        finite = _check_rotations(rot, "rotations", tol)
        rm = np.array(rot, dtype=np.float64)
        if not finite.all():
            rm.reshape(-1, 3, 3)[~finite] = np.nan
    else:
        raise ValueError(
            "rotations must be rotation matrices of shape (..., 3, 3) or quaternions "
            f"(x, y, z, w) of shape (..., 4), got shape {rot.shape}"
        )
    jlead = jac.shape[:-2]
    p = _polar64(jac.reshape(-1, 3, 3), jlead, "newton").reshape((*jlead, 3, 3))
    corrected = np.matmul(p, rm)  # broadcasts the leading shapes to ``lead``
    if rot.shape[-1] == 4:
        q = _matrix_to_quat64(corrected.reshape(-1, 3, 3))
        return q.astype(out_dtype, copy=False).reshape((*lead, 4))
    return corrected.astype(out_dtype, copy=False).reshape((*lead, 3, 3))
