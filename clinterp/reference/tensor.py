"""Tensor-product Bernstein and B-spline polynomials (pure numpy reference).

``P(u) = sum_{i1..iN} c[i1, ..., iN] A_{i1}(u_1) ... A_{iN}(u_N)`` with one degree per axis and any
value shape (``c.shape[N:]``). The sum is contracted one axis at a time (first axis first), so a
3-D degree-5 polynomial costs ``6*(216 + 36 + 6)*V`` multiply-adds per point instead of
``216*3*V`` products of basis values.

For Bernstein polynomials the points are first mapped to the unit box,
``u = ScaleToBox(x, lo, hi) = (x - lo) / (hi - lo)``; ``outside=`` decides what happens to points
outside ``[lo, hi]``.

Rational tensor products (``w=``: ``sum w c A / sum w A``) are evaluated from the homogeneous
coefficients ``[w c, w]`` (:func:`homogeneous_coefficients`), their derivatives by the quotient
and generalised Leibniz rules (:func:`rational_quotient`, :func:`rational_leibniz`). Integrals
over a box (:func:`tensor_bernstein_integrate`, :func:`tensor_bspline_integrate`) contract the
coefficients with the per-axis integrals of the basis functions.

Everything is computed in float64 (the oracle); results are float32 when the inputs are.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from math import comb
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import (
    as_real_array,
    check_finite,
    check_int,
    check_knots,
    check_outside,
    result_dtype,
)
from ..errors import OutsideDomainError
from .bernstein import bernstein_basis
from .bspline import bspline_basis

__all__ = [
    "bernstein_integrals",
    "bspline_integrals",
    "check_box",
    "check_bspline_args",
    "check_nu",
    "check_points",
    "check_weights",
    "homogeneous_coefficients",
    "outside_mask",
    "raise_if_outside",
    "rational_leibniz",
    "tensor_bernstein_correct",
    "tensor_bernstein_correct_jacobian",
    "tensor_bernstein_evaluate",
    "tensor_bernstein_integrate",
    "tensor_bernstein_jacobian",
    "tensor_bernstein_records",
    "tensor_bspline_evaluate",
    "tensor_bspline_integrate",
    "tensor_bspline_jacobian",
]

#: points per block in the reference contraction (bounds the temporaries to a few MiB)
_BLOCK = 8192


def check_box(lo: ArrayLike, hi: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Validate a box: ``lo`` and ``hi`` 1-D of the same length >= 1, finite, ``lo < hi``.

    Parameters
    ----------
    lo, hi : array_like, shape (N,)
        Lower and upper corners.

    Returns
    -------
    lo, hi : ndarray
        float64 copies.
    """
    lo = as_real_array(lo, "lo", dtype=np.float64, ndim=1)
    hi = as_real_array(hi, "hi", dtype=np.float64, ndim=1)
    if lo.size == 0:
        raise ValueError("lo must hold at least one value (one per dimension), got shape (0,)")
    if lo.shape != hi.shape:
        raise ValueError(f"lo and hi must have the same shape, got {lo.shape} and {hi.shape}")
    bad = ~(lo < hi)
    if bad.any():
        a = int(np.argmax(bad))
        raise ValueError(
            f"the box must satisfy lo < hi on every axis: axis {a} has lo={float(lo[a])!r} "
            f">= hi={float(hi[a])!r}"
        )
    return lo.copy(), hi.copy()


def check_points(x: ArrayLike, ndim: int, dtype: np.dtype | None = None) -> np.ndarray:
    """Validate evaluation points: shape ``(..., ndim)``, real, finite.

    Parameters
    ----------
    x : array_like
        The points.
    ndim : int
        Required length of the last axis.
    dtype : dtype, optional
        Target dtype (default: float32 stays float32, anything else becomes float64).

    Returns
    -------
    ndarray
        ``x`` as a floating array (a view when no conversion was needed).
    """
    x = as_real_array(x, "x", dtype=dtype, finite=False)
    if x.ndim == 0 or x.shape[-1] != ndim:
        raise ValueError(
            f"x must have shape (..., {ndim}) (last axis = number of dimensions N={ndim}), "
            f"got shape {x.shape}"
        )
    check_finite(x, "x")
    return x


def outside_mask(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Boolean mask of the points of ``x`` outside the closed box ``[lo, hi]``.

    The comparison is done in ``x``'s dtype (the box rounded to it), as the kernels do.

    Parameters
    ----------
    x : ndarray, shape (..., N)
        Points.
    lo, hi : ndarray, shape (N,)
        The box.

    Returns
    -------
    ndarray of bool
        Shape ``x.shape[:-1]``.
    """
    lo_ = lo.astype(x.dtype)
    hi_ = hi.astype(x.dtype)
    return np.asarray(((x < lo_) | (x > hi_)).any(axis=-1))


def raise_if_outside(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Raise :class:`~clinterp.errors.OutsideDomainError` if any point is outside the box.

    Parameters
    ----------
    x : ndarray, shape (..., N)
        Points.
    lo, hi : ndarray, shape (N,)
        The box.

    Raises
    ------
    OutsideDomainError
        With ``count`` (points outside) and ``first_index`` (flat index of the first one).
    """
    flat = x.reshape(-1, x.shape[-1])
    if flat.shape[0] == 0:
        return
    lo_ = lo.astype(x.dtype)
    hi_ = hi.astype(x.dtype)
    if (flat.min(axis=0) >= lo_).all() and (flat.max(axis=0) <= hi_).all():
        return
    mask = outside_mask(flat, lo, hi)
    count = int(np.count_nonzero(mask))
    first = int(np.argmax(mask))
    raise OutsideDomainError(
        f"{count} of {flat.shape[0]} points are outside the box lo={lo.tolist()}, "
        f"hi={hi.tolist()} (first at flat index {first}: {flat[first].tolist()}); "
        "pass outside='extrapolate', 'clamp' or 'nan' to evaluate them",
        count=count,
        first_index=first,
    )


def _contract(c: np.ndarray, bases: list[np.ndarray]) -> np.ndarray:
    """``sum c[i1..iN, ...] b1[m, i1] ... bN[m, iN]`` for each point ``m``, axis by axis."""
    tmp = np.tensordot(bases[0], c, axes=([1], [0]))  # (m, K2, ..., KN, *V)
    for b in bases[1:]:
        # contract the point's own basis values along the next axis
        tmp = np.einsum("mi,mi...->m...", b, tmp)
    return tmp


def _check_coefficients(c: ArrayLike, ndim: int) -> np.ndarray:
    c = as_real_array(c, "c")
    if c.ndim < ndim:
        raise ValueError(
            f"c must have at least N={ndim} dimensions (one per axis, then the value shape), "
            f"got shape {c.shape}"
        )
    if any(s == 0 for s in c.shape[:ndim]):
        raise ValueError(f"c must have at least one coefficient per axis, got shape {c.shape}")
    return c


def check_nu(nu: Any, ndim: int) -> tuple[int, ...]:
    """Validate derivative orders ``nu``: None (values) or one int >= 0 per axis."""
    if nu is None:
        return (0,) * ndim
    if isinstance(nu, (int, np.integer)) and not isinstance(nu, bool):
        raise TypeError(f"nu must be a sequence of {ndim} ints (one order per axis), got {nu!r}")
    try:
        items = list(nu)
    except TypeError:
        raise TypeError(f"nu must be a sequence of {ndim} ints, got {nu!r}") from None
    if len(items) != ndim:
        raise ValueError(f"nu must have one derivative order per axis ({ndim}), got {nu!r}")
    return tuple(check_int(v, f"nu[{a}]", 0) for a, v in enumerate(items))


def _clamped_axes(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(m, N) bool: the coordinate is outside [lo, hi] on that axis (compared in float64)."""
    return (x < lo) | (x > hi)


def tensor_bernstein_evaluate(
    c: ArrayLike, lo: ArrayLike, hi: ArrayLike, x: ArrayLike, outside: str = "extrapolate",
    nu: Any = None, w: ArrayLike | None = None,
) -> np.ndarray:
    """Evaluate a tensor-product Bernstein polynomial on the box ``[lo, hi]``.

    Parameters
    ----------
    c : array_like, shape (K_1, ..., K_N, *value_shape)
        Coefficients; the degree on axis ``a`` is ``K_a - 1``.
    lo, hi : array_like, shape (N,)
        The box, ``lo < hi`` on every axis.
    x : array_like, shape (..., N)
        Points.
    outside : {"extrapolate", "clamp", "nan", "raise"}
        Points outside the box: evaluate the polynomial there, clamp ``u`` to ``[0, 1]``, give NaN,
        or raise :class:`~clinterp.errors.OutsideDomainError` before any work.
    nu : sequence of N int, optional
        Orders of the partial derivative per axis, ``d^(nu_1 + ... + nu_N) P / dx_1^nu_1 ...``
        (with respect to ``x``, not ``u``; like :class:`scipy.interpolate.NdBSpline`). Under
        ``outside="clamp"`` the polynomial is constant along a clamped axis, so a point
        clamped on an axis with ``nu_a > 0`` gets 0.
    w : array_like, shape (K_1, ..., K_N), optional
        Weights (finite, > 0) of a rational polynomial,
        ``R = sum w c B / sum w B`` (:func:`homogeneous_coefficients`); its partial
        derivatives by the generalised Leibniz rule (:func:`rational_leibniz`).

    Returns
    -------
    ndarray
        Shape ``x.shape[:-1] + value_shape``; float32 if ``c`` and ``x`` (and ``w``) are, else
        float64.
    """
    lo, hi = check_box(lo, hi)
    ndim = lo.size
    c = _check_coefficients(c, ndim)
    outside = check_outside(outside)
    x = check_points(x, ndim)
    nus = check_nu(nu, ndim)
    if w is not None:
        w = check_weights(w, c.shape[:ndim])
        out_dtype = result_dtype(x, c, w)
        if outside == "raise":
            raise_if_outside(x.astype(out_dtype, copy=False), lo, hi)
            outside = "extrapolate"
        h = homogeneous_coefficients(c, w, ndim)
        x64 = x.astype(np.float64)
        vals = rational_leibniz(
            lambda m: tensor_bernstein_evaluate(h, lo, hi, x64, outside, nu=m), nus)
        return vals.reshape((*x.shape[:-1], *c.shape[ndim:])).astype(out_dtype, copy=False)
    out_dtype = result_dtype(x, c)
    if outside == "raise":
        raise_if_outside(x.astype(out_dtype, copy=False), lo, hi)
    degrees = [s - 1 for s in c.shape[:ndim]]
    vshape = c.shape[ndim:]
    lead = x.shape[:-1]
    flat = x.reshape(-1, ndim)
    c64 = c.astype(np.float64)
    out = np.empty((flat.shape[0], *vshape), dtype=np.float64)
    for s in range(0, flat.shape[0], _BLOCK):
        xb = flat[s : s + _BLOCK]
        u = (xb.astype(np.float64) - lo) / (hi - lo)
        if outside == "clamp":
            clamped = (u < 0) | (u > 1)
            u = np.clip(u, 0.0, 1.0)
        bases = [bernstein_basis(degrees[a], u[:, a], nus[a]) / (hi[a] - lo[a]) ** nus[a]
                 for a in range(ndim)]
        if outside == "clamp":
            for a in range(ndim):
                if nus[a]:
                    bases[a][clamped[:, a]] = 0.0
        vals = _contract(c64, bases)
        if outside == "nan":
            vals[outside_mask(xb.astype(out_dtype, copy=False), lo, hi)] = np.nan
        out[s : s + _BLOCK] = vals
    return out.reshape((*lead, *vshape)).astype(out_dtype, copy=False)


def tensor_bernstein_correct(
    c: ArrayLike, lo: ArrayLike, hi: ArrayLike, x: ArrayLike, outside: str = "extrapolate",
    clamp_point: bool = False,
) -> np.ndarray:
    """Apply a displacement field: ``x + D(x)``, ``D`` the tensor Bernstein polynomial ``c``.

    ``D(x) = sum c[i1..iN, :] B_{i1}(u_1) ... B_{iN}(u_N)`` with ``u = (x - lo) / (hi - lo)``,
    as :func:`tensor_bernstein_evaluate`; everything in float64 (the local coordinate
    ``x - lo``, ``D`` and the sum), rounded once to the points' dtype. This is the float32
    oracle of the kernel: float32 points at any offset get ``fl32(x + D(x))``.

    Parameters
    ----------
    c : array_like, shape (K_1, ..., K_N, N)
        Coefficients of the displacement (N components).
    lo, hi : array_like, shape (N,)
        The box.
    x : array_like, shape (..., N)
        Points.
    outside : {"extrapolate", "clamp", "nan", "raise"}
        Outside the box: extend the polynomial, hold the displacement at its value on the
        nearest point of the box (``D(clamp(x))``), give NaN, or raise
        :class:`~clinterp.errors.OutsideDomainError` before any work.
    clamp_point : bool
        With ``outside="clamp"``: return ``clamp(x) + D(clamp(x))`` instead, the corrected
        position of the nearest point of the box (the rule of format-1 model files).

    Returns
    -------
    ndarray
        Shape of ``x``; float32 for float32 points, else float64.
    """
    lo, hi = check_box(lo, hi)
    ndim = lo.size
    c = _check_coefficients(c, ndim)
    if c.shape[ndim:] != (ndim,):
        raise ValueError(f"a displacement field in {ndim}-D needs c of shape (K_1, ..., K_N, "
                         f"{ndim}), got {c.shape}")
    outside = check_outside(outside)
    x = check_points(x, ndim)
    x64 = x.astype(np.float64)
    d = tensor_bernstein_evaluate(c.astype(np.float64), lo, hi, x64, outside)
    base = x64
    if outside == "clamp" and clamp_point:
        base = np.clip(x64, lo, hi)
    return (base + d).astype(result_dtype(x), copy=False)


def tensor_bernstein_jacobian(
    c: ArrayLike, lo: ArrayLike, hi: ArrayLike, x: ArrayLike, outside: str = "extrapolate",
    w: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Values and all first partial derivatives of a tensor Bernstein polynomial.

    Parameters
    ----------
    c, lo, hi, x, outside, w
        As in :func:`tensor_bernstein_evaluate` (rational with ``w``: the quotient rule
        ``dR/dx_a = (dA/dx_a - R dW/dx_a) / W`` on the homogeneous values ``A = sum w c B``,
        ``W = sum w B``).

    Returns
    -------
    values : ndarray
        Shape ``x.shape[:-1] + value_shape``.
    jacobian : ndarray
        Shape ``x.shape[:-1] + value_shape + (N,)``: ``[..., a] = dP/dx_a``
        (:func:`tensor_bernstein_evaluate` with ``nu`` the unit vector ``e_a``).
    """
    lo, hi = check_box(lo, hi)
    ndim = lo.size
    if w is not None:
        cc = _check_coefficients(c, ndim)
        ww = check_weights(w, cc.shape[:ndim])
        xx = check_points(x, ndim)
        out_dtype = result_dtype(xx, cc, ww)
        outside = check_outside(outside)
        if outside == "raise":
            raise_if_outside(xx.astype(out_dtype, copy=False), lo, hi)
            outside = "extrapolate"
        h = homogeneous_coefficients(cc, ww, ndim)
        x64 = xx.astype(np.float64)
        hv, hj = tensor_bernstein_jacobian(h, lo, hi, x64, outside)
        vals, jac = rational_quotient(hv, hj)
        shape = (*xx.shape[:-1], *cc.shape[ndim:])
        return (vals.reshape(shape).astype(out_dtype, copy=False),
                jac.reshape((*shape, ndim)).astype(out_dtype, copy=False))
    values = tensor_bernstein_evaluate(c, lo, hi, x, outside)
    if outside == "raise":
        outside = "extrapolate"  # checked above
    parts = [tensor_bernstein_evaluate(c, lo, hi, x, outside, nu=tuple(int(b == a)
                                                                      for b in range(ndim)))
             for a in range(ndim)]
    return values, np.stack(parts, axis=-1)


def tensor_bernstein_correct_jacobian(
    c: ArrayLike, lo: ArrayLike, hi: ArrayLike, x: ArrayLike, outside: str = "extrapolate",
    clamp_point: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The corrected points ``x + D(x)`` and the Jacobian of the correction, ``I + dD/dx``.

    Parameters
    ----------
    c, lo, hi, x, outside, clamp_point
        As in :func:`tensor_bernstein_correct`.

    Returns
    -------
    corrected : ndarray
        As :func:`tensor_bernstein_correct`.
    jacobian : ndarray
        Shape ``x.shape + (N,)``, ``[..., i, a] = d corrected_i / dx_a``; in the points'
        dtype. Under ``outside="clamp"`` the partials of ``D`` along a clamped axis vanish (and
        with ``clamp_point`` that axis's row of the identity too: the point itself is held).
    """
    lo, hi = check_box(lo, hi)
    corrected = tensor_bernstein_correct(c, lo, hi, x, outside, clamp_point)
    xx = check_points(x, lo.size)
    x64 = xx.astype(np.float64)
    c64 = as_real_array(c, "c", dtype=np.float64)
    _, jd = tensor_bernstein_jacobian(c64, lo, hi, x64,
                                      "extrapolate" if outside == "raise" else outside)
    n = lo.size
    eye = np.broadcast_to(np.eye(n), jd.shape).copy()
    if outside == "clamp" and clamp_point:
        held = _clamped_axes(x64, lo, hi)  # (..., N): d clamp(x)_a / dx_a = 0
        eye[held[..., None, :] & np.eye(n, dtype=bool)] = 0.0
    if outside == "nan":
        eye[outside_mask(x64, lo, hi)] = np.nan
    return corrected, (eye + jd).astype(result_dtype(xx), copy=False)


#: flag values of :func:`tensor_bernstein_records`
RECORD_OUTSIDE = 1
RECORD_OVERFLOW = 2


def check_records(records: Any, record_length: Any, scales: Any, offsets: Any,
                  out_scales: Any, out_offsets: Any) -> tuple[np.ndarray, int, np.ndarray]:
    """Validate the arguments of :func:`tensor_bernstein_records`; the records as ``(n, L)``
    uint8 and the 12 conversion constants (in scale, in offset, out scale, out offset)."""
    from .._validate import check_int

    L = check_int(record_length, "record_length", 12)
    if not (isinstance(records, np.ndarray) and records.dtype == np.uint8
            and records.flags.c_contiguous and records.flags.writeable):
        raise TypeError("records must be a writeable C-contiguous uint8 ndarray, got "
                        f"{type(records).__name__}"
                        + (f" of dtype {records.dtype}" if isinstance(records, np.ndarray)
                           else ""))
    if records.size % L:
        raise ValueError(f"records hold {records.size} bytes, not a multiple of record_length "
                         f"{L}")
    conv = []
    for name, v in (("scales", scales), ("offsets", offsets), ("out_scales", out_scales),
                    ("out_offsets", out_offsets)):
        a = as_real_array(v, name, dtype=np.float64, ndim=1)
        if a.shape != (3,):
            raise ValueError(f"{name} must have shape (3,), got {a.shape}")
        if name.endswith("scales") and not (a != 0).all():
            raise ValueError(f"{name} must be non-zero, got {a.tolist()}")
        conv.append(a)
    return records.reshape(-1, L), L, np.concatenate(conv)


def tensor_bernstein_records(
    c: ArrayLike, lo: ArrayLike, hi: ArrayLike, records: np.ndarray, record_length: int,
    scales: ArrayLike, offsets: ArrayLike, out_scales: ArrayLike, out_offsets: ArrayLike,
    outside: str = "extrapolate", *, displacement: bool = False, clamp_point: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 3-D -> 3-D tensor Bernstein polynomial applied in place to packed LAS point records.

    Every record starts with the int32 fields X, Y, Z; the point is
    ``x = X * scales + offsets``, its image ``y = P(x)`` (as :func:`tensor_bernstein_evaluate`
    computes it, in float64) is stored back as ``rint((y - out_offsets) / out_scales)``. A point
    whose rounded image does not fit int32 (or is NaN) keeps its fields.

    Parameters
    ----------
    c : array_like, shape (K_0, K_1, K_2, 3)
        Coefficients.
    lo, hi : array_like, shape (3,)
        The box.
    records : ndarray of uint8
        ``n * record_length`` bytes (any shape, C-contiguous, writeable), updated in place.
    record_length : int
        Bytes per record (>= 12).
    scales, offsets, out_scales, out_offsets : array_like, shape (3,)
        The stored coordinates' scale and offset, before and after.
    outside : {"extrapolate", "clamp"}
        The polynomial's rule outside the box (``"nan"`` and ``"raise"`` have no integer
        meaning here: the caller checks the box).
    displacement : bool
        ``c`` is a displacement field: the image is ``x + P(x)``
        (:func:`tensor_bernstein_correct`, with ``clamp_point``).
    clamp_point : bool
        As in :func:`tensor_bernstein_correct`.

    Returns
    -------
    flags : ndarray of uint8, shape (n,)
        Per point: :data:`RECORD_OUTSIDE` (outside the box) | :data:`RECORD_OVERFLOW` (kept).
    lo, hi : ndarray of int64, shape (3,)
        Minimum and maximum of the integers stored (``2**31 - 1`` and ``-2**31`` when none was).
    """
    rec, L, conv = check_records(records, record_length, scales, offsets, out_scales,
                                 out_offsets)
    if outside not in ("extrapolate", "clamp"):
        raise ValueError(f"outside must be 'extrapolate' or 'clamp' here, got {outside!r}")
    lo, hi = check_box(lo, hi)
    n = rec.shape[0]
    ints = np.ndarray((n, 3), dtype="<i4", buffer=rec, strides=(L, 4))
    x = ints * conv[0:3] + conv[3:6]
    if displacement:
        y = tensor_bernstein_correct(c, lo, hi, x, outside, clamp_point)
    else:
        y = tensor_bernstein_evaluate(c, lo, hi, x, outside)
    with np.errstate(invalid="ignore"):
        r = np.rint((y - conv[9:12]) / conv[6:9])
        bad = ~((r >= -(2.0**31)) & (r <= 2.0**31 - 1)).all(axis=1)
    ok = ~bad
    ints[ok] = r[ok].astype(np.int32)
    flags = outside_mask(x, lo, hi).astype(np.uint8) * RECORD_OUTSIDE
    flags |= bad.astype(np.uint8) * RECORD_OVERFLOW
    if ok.any():
        stored = r[ok]
        return flags, stored.min(axis=0).astype(np.int64), stored.max(axis=0).astype(np.int64)
    return flags, np.full(3, 2**31 - 1, np.int64), np.full(3, -(2**31), np.int64)


def tensor_bspline_evaluate(
    t: tuple[ArrayLike, ...] | list[ArrayLike],
    c: ArrayLike,
    k: int | tuple[int, ...],
    x: ArrayLike,
    extrapolate: bool = True,
    nu: Any = None,
    w: ArrayLike | None = None,
) -> np.ndarray:
    """Evaluate a tensor-product B-spline (like :class:`scipy.interpolate.NdBSpline`).

    Parameters
    ----------
    t : sequence of N array_like
        Knot vectors, standard convention: ``len(t[a]) == c.shape[a] + k[a] + 1``.
    c : array_like, shape (n_1, ..., n_N, *value_shape)
        Coefficients.
    k : int or sequence of N int
        Degree per axis (an int applies to every axis).
    x : array_like, shape (..., N)
        Points.
    extrapolate : bool
        Outside the base intervals ``[t_a[k_a], t_a[n_a]]``: extend the end pieces (True) or
        give NaN (False).
    nu : sequence of N int, optional
        Orders of the partial derivative per axis (as ``NdBSpline(...)(x, nu=)``).
    w : array_like, shape (n_1, ..., n_N), optional
        Weights (finite, > 0) of a rational tensor B-spline (NURBS),
        ``R = sum w c N / sum w N``; derivatives by the generalised Leibniz rule
        (:func:`rational_leibniz`).

    Returns
    -------
    ndarray
        Shape ``x.shape[:-1] + value_shape``; float32 if ``c`` and ``x`` (and ``w``) are, else
        float64.
    """
    t, c, k = check_bspline_args(t, c, k)
    ndim = len(t)
    if not isinstance(extrapolate, (bool, np.bool_)):
        raise TypeError(f"extrapolate must be a bool, got {extrapolate!r}")
    x = check_points(x, ndim)
    nus = check_nu(nu, ndim)
    if w is not None:
        w = check_weights(w, c.shape[:ndim])
        out_dtype = result_dtype(x, c, w)
        h = homogeneous_coefficients(c, w, ndim)
        x64 = x.astype(np.float64)
        vals = rational_leibniz(
            lambda m: tensor_bspline_evaluate(t, h, k, x64, extrapolate, nu=m), nus)
        return vals.reshape((*x.shape[:-1], *c.shape[ndim:])).astype(out_dtype, copy=False)
    out_dtype = result_dtype(x, c)
    vshape = c.shape[ndim:]
    lead = x.shape[:-1]
    flat = x.reshape(-1, ndim).astype(np.float64)
    c64 = c.astype(np.float64)
    out = np.empty((flat.shape[0], *vshape), dtype=np.float64)
    for s in range(0, flat.shape[0], _BLOCK):
        xb = flat[s : s + _BLOCK]
        bases = [
            bspline_basis(t[a], k[a], xb[:, a], nu=nus[a], extrapolate=bool(extrapolate))
            for a in range(ndim)
        ]
        out[s : s + _BLOCK] = _contract(c64, bases)
    return out.reshape((*lead, *vshape)).astype(out_dtype, copy=False)


def tensor_bspline_jacobian(
    t: tuple[ArrayLike, ...] | list[ArrayLike],
    c: ArrayLike,
    k: int | tuple[int, ...],
    x: ArrayLike,
    extrapolate: bool = True,
    w: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Values and all first partial derivatives of a tensor-product B-spline.

    Parameters
    ----------
    t, c, k, x, extrapolate, w
        As in :func:`tensor_bspline_evaluate` (rational: the quotient rule, as
        :func:`tensor_bernstein_jacobian`).

    Returns
    -------
    values : ndarray
        Shape ``x.shape[:-1] + value_shape``.
    jacobian : ndarray
        Shape ``x.shape[:-1] + value_shape + (N,)``: ``[..., a] = dS/dx_a``.
    """
    t, c, ks = check_bspline_args(t, c, k)
    ndim = len(t)
    if w is not None:
        ww = check_weights(w, c.shape[:ndim])
        xx = check_points(x, ndim)
        out_dtype = result_dtype(xx, c, ww)
        h = homogeneous_coefficients(c, ww, ndim)
        hv, hj = tensor_bspline_jacobian(t, h, ks, xx.astype(np.float64), extrapolate)
        vals, jac = rational_quotient(hv, hj)
        shape = (*xx.shape[:-1], *c.shape[ndim:])
        return (vals.reshape(shape).astype(out_dtype, copy=False),
                jac.reshape((*shape, ndim)).astype(out_dtype, copy=False))
    values = tensor_bspline_evaluate(t, c, ks, x, extrapolate)
    parts = [tensor_bspline_evaluate(t, c, ks, x, extrapolate,
                                     nu=tuple(int(b == a) for b in range(ndim)))
             for a in range(ndim)]
    return values, np.stack(parts, axis=-1)


def check_bspline_args(
    t: tuple[ArrayLike, ...] | list[ArrayLike], c: ArrayLike, k: int | tuple[int, ...]
) -> tuple[tuple[np.ndarray, ...], np.ndarray, tuple[int, ...]]:
    """Validate ``(t, c, k)`` of a tensor-product B-spline.

    Parameters
    ----------
    t : sequence of N array_like
        Knot vectors, ``len(t[a]) == c.shape[a] + k[a] + 1``.
    c : array_like
        Coefficients, at least N dimensions.
    k : int or sequence of N int
        Degrees.

    Returns
    -------
    t : tuple of ndarray
        float64 knots.
    c : ndarray
        The coefficients as a floating array.
    k : tuple of int
        One degree per axis.
    """
    if isinstance(t, np.ndarray) or not isinstance(t, (tuple, list)):
        raise TypeError(
            f"t must be a tuple of N knot vectors (one per axis), got {type(t).__name__}"
        )
    ndim = len(t)
    if ndim == 0:
        raise ValueError("t must hold at least one knot vector, got an empty sequence")
    if isinstance(k, (tuple, list, np.ndarray)):
        if len(k) != ndim:
            raise ValueError(f"k must be an int or have one degree per axis ({ndim}), got {k!r}")
        ks = tuple(check_int(v, f"k[{a}]", 0) for a, v in enumerate(k))
    else:
        ks = (check_int(k, "k", 0),) * ndim
    c = _check_coefficients(c, ndim)
    knots = []
    for a in range(ndim):
        ta = np.asarray(t[a])
        n_a = c.shape[a]
        if ta.ndim != 1 or ta.size != n_a + ks[a] + 1:
            raise ValueError(
                f"t[{a}] must be 1-D with len(t[{a}]) == c.shape[{a}] + k[{a}] + 1 = "
                f"{n_a} + {ks[a]} + 1 = {n_a + ks[a] + 1}, got shape {ta.shape}"
            )
        knots.append(check_knots(ta, ks[a], n_a, name=f"t[{a}]"))
    return tuple(knots), c, ks


# ---------------------------------------------------------------------------------------------
# Rational tensor products (NURBS): weights, homogeneous coefficients, quotient rules
# ---------------------------------------------------------------------------------------------


def check_weights(w: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    """Validate the weights of a rational tensor product: the coefficient grid's shape, finite,
    every weight > 0.

    Parameters
    ----------
    w : array_like
        The weights.
    shape : tuple of int
        The coefficient grid, ``c.shape[:N]``.

    Returns
    -------
    ndarray
        ``w`` as a floating array (float32 stays float32).
    """
    w = as_real_array(w, "w")
    if w.shape != tuple(shape):
        raise ValueError(
            f"w must have the shape of the coefficient grid c.shape[:N] = {tuple(shape)}, got "
            f"shape {w.shape}"
        )
    bad = ~(w > 0)
    if bad.any():
        i = np.unravel_index(int(np.argmax(bad)), w.shape)
        raise ValueError(f"weights must be > 0, got w[{', '.join(map(str, i))}] = "
                         f"{float(w[i])!r}")
    return w


def homogeneous_coefficients(c: ArrayLike, w: ArrayLike, ndim: int) -> np.ndarray:
    """The homogeneous coefficients ``[w c, w]`` of a rational tensor product, float64.

    Parameters
    ----------
    c : array_like, shape (K_1, ..., K_N, *value_shape)
        Coefficients (control points).
    w : array_like, shape (K_1, ..., K_N)
        Weights.
    ndim : int
        N.

    Returns
    -------
    ndarray
        Shape ``(K_1, ..., K_N, V + 1)``, ``V = prod(value_shape)``: the value components
        times the weight (flattened), then the weight. Evaluating it as a polynomial gives
        ``(A, W)``; the rational value is ``A / W``.

    Notes
    -----
    The weights are first scaled by the power of two that brings the largest into ``[1, 2)``
    (``A / W`` and all its derivatives are homogeneous of degree 0 in ``w``). A power of two
    commutes with every rounding, so the results are bitwise those of the weights as given
    wherever those do not overflow or underflow, and weights of any magnitude (``1e30`` in
    float32, ``1e300`` in float64) give the values of weights near 1 instead of ``inf / inf``.
    """
    c64 = np.asarray(c, dtype=np.float64)
    grid = c64.shape[:ndim]
    nv = int(np.prod(c64.shape[ndim:], dtype=np.int64))
    w64 = np.asarray(w, dtype=np.float64)
    if w64.size:
        w64 = np.ldexp(w64, 1 - int(np.frexp(w64.max())[1]))
    w64 = w64[..., None]
    return np.concatenate([c64.reshape(*grid, nv) * w64, w64], axis=-1)


def rational_quotient(hv: np.ndarray, hj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values and first partials of ``R = A / W`` from the homogeneous ones (quotient rule).

    Parameters
    ----------
    hv : ndarray, shape (..., V + 1)
        ``(A, W)`` at the points.
    hj : ndarray, shape (..., V + 1, N)
        Their partials.

    Returns
    -------
    values : ndarray, shape (..., V)
        ``A / W``.
    jacobian : ndarray, shape (..., V, N)
        ``(dA/dx_a - R dW/dx_a) / W``.
    """
    wv = hv[..., -1:]
    r = hv[..., :-1] / wv
    jac = (hj[..., :-1, :] - r[..., None] * hj[..., -1:, :]) / wv[..., None]
    return r, jac


def rational_leibniz(h: Callable[[tuple[int, ...]], np.ndarray], nu: tuple[int, ...]
                     ) -> np.ndarray:
    """The partial derivative ``D^nu (A / W)`` from the homogeneous derivatives.

    With ``A = R W``, the generalised Leibniz rule
    ``D^m A = sum_{j <= m} C(m, j) D^j W D^(m-j) R`` gives, for every multi-index ``m <= nu``
    in lexicographic order, ``D^m R = (D^m A - sum_{0 != j <= m} C(m, j) D^j W D^(m-j) R) / W``
    (the NURBS book's algorithm A4.4 in N dimensions); ``C(m, j) = prod_a C(m_a, j_a)``.

    Parameters
    ----------
    h : callable
        ``h(m)`` returns ``D^m (A, W)`` at the points, shape ``(..., V + 1)``, float64.
    nu : tuple of int
        Orders per axis.

    Returns
    -------
    ndarray
        ``D^nu R``, shape ``(..., V)``, float64 (``prod(nu_a + 1)`` calls of ``h``).
    """
    zero = (0,) * len(nu)
    ms = list(itertools.product(*(range(n + 1) for n in nu)))
    hs = {m: np.asarray(h(m), dtype=np.float64) for m in ms}
    w0 = hs[zero][..., -1:]
    rs: dict[tuple[int, ...], np.ndarray] = {}
    for m in ms:
        acc = hs[m][..., :-1].copy()
        for j in ms:
            if j == zero or any(ja > ma for ja, ma in zip(j, m)):
                continue
            coef = 1
            for ja, ma in zip(j, m):
                coef *= comb(ma, ja)
            rest = tuple(ma - ja for ja, ma in zip(j, m))
            acc -= coef * hs[j][..., -1:] * rs[rest]
        rs[m] = acc / w0
    return rs[tuple(nu)]


# ---------------------------------------------------------------------------------------------
# Integrals over a box
# ---------------------------------------------------------------------------------------------


def bernstein_integrals(degree: int, a: float, b: float) -> np.ndarray:
    """``int_a^b B_{i,d}(u) du`` for ``i = 0..d`` (any real ``a``, ``b``; oriented), float64.

    From the antiderivative in Bernstein form (degree raised by one, a cumulative sum):
    ``int_0^u B_{i,d} = (1 / (d + 1)) sum_{j=i+1}^{d+1} B_{j,d+1}(u)``.

    Parameters
    ----------
    degree : int
        d >= 0.
    a, b : float
        Limits, in the unit parameter ``u``.

    Returns
    -------
    ndarray, shape (d + 1,)
    """
    d = check_int(degree, "degree", 0)
    bb = bernstein_basis(d + 1, np.array([a, b], dtype=np.float64))
    diff = bb[1] - bb[0]
    tail = np.cumsum(diff[::-1])[::-1]  # tail[j] = sum_{l >= j} diff[l]
    return tail[1:] / (d + 1)


def bspline_integrals(t: ArrayLike, k: int, a: float, b: float, extrapolate: bool = True
                      ) -> np.ndarray:
    """``int_a^b N_{i,k}(x) dx`` for every basis function (oriented: ``b < a`` gives minus the
    integral over ``[b, a]``), float64, as :meth:`scipy.interpolate.BSpline.integrate`.

    The antiderivative of ``N_{i,k}`` is ``(t_{i+k+1} - t_i) / (k + 1) sum_{j > i}
    N_{j,k+1}`` on the knots ``[t_0, t, t_end]`` (:func:`scipy.interpolate.splantider`).
    ``extrapolate=True`` integrates the end pieces extended beyond the base interval
    ``[t_k, t_n]``; False takes the spline as 0 there.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Knots.
    k : int
        Degree.
    a, b : float
        Limits.
    extrapolate : bool
        As above.

    Returns
    -------
    ndarray, shape (n,)
    """
    k = check_int(k, "k", 0)
    t = check_knots(t, k)
    n = t.size - k - 1
    sign = 1.0
    if b < a:
        a, b, sign = b, a, -1.0
    if not extrapolate:
        a, b = max(a, float(t[k])), min(b, float(t[n]))
        if not a < b:
            return np.zeros(n)
    scale = (t[k + 1 :] - t[:n]) / (k + 1)
    ta = np.concatenate([t[:1], t, t[-1:]])
    bb = bspline_basis(ta, k + 1, np.array([a, b], dtype=np.float64))  # (2, n + 1)
    diff = bb[1] - bb[0]
    tail = np.cumsum(diff[::-1])[::-1]
    return sign * scale * tail[1:]


def _check_limits(lo: ArrayLike | None, hi: ArrayLike | None, dlo: np.ndarray,
                  dhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The integration box: both or neither (default ``(dlo, dhi)``), shape (N,), finite."""
    if (lo is None) != (hi is None):
        raise ValueError("the integration limits lo and hi must be given together (or "
                         "neither, for the whole domain)")
    if lo is None or hi is None:
        return dlo.copy(), dhi.copy()
    a = as_real_array(lo, "lo", dtype=np.float64, ndim=1)
    b = as_real_array(hi, "hi", dtype=np.float64, ndim=1)
    if a.shape != dlo.shape or b.shape != dlo.shape:
        raise ValueError(f"the integration limits lo and hi must have shape {dlo.shape} (one "
                         f"per axis), got {a.shape} and {b.shape}")
    return a, b


def _contract_vectors(c: np.ndarray, gs: list[np.ndarray]) -> np.ndarray:
    """``sum c[i1..iN, ...] g1[i1] ... gN[iN]``: the value shape remains."""
    out = c
    for g in gs:
        out = np.tensordot(g, out, axes=([0], [0]))
    return out


def tensor_bernstein_integrate(
    c: ArrayLike, lo: ArrayLike, hi: ArrayLike, a: ArrayLike | None = None,
    b: ArrayLike | None = None,
) -> np.ndarray:
    """The integral of a tensor Bernstein polynomial over the axis-aligned box ``[a, b]``.

    Exact for the polynomial up to rounding: per axis the integrals of the basis functions
    (:func:`bernstein_integrals`, times ``hi - lo``), then the contraction with ``c`` (float64).
    Limits outside ``[lo, hi]`` integrate the polynomial extended there; ``b_a < a_a`` counts
    that axis negatively (oriented, like :meth:`scipy.interpolate.BSpline.integrate`).

    Parameters
    ----------
    c : array_like, shape (K_1, ..., K_N, *value_shape)
        Coefficients.
    lo, hi : array_like, shape (N,)
        The polynomial's box.
    a, b : array_like, shape (N,), optional
        The integration box (both or neither; default ``lo, hi``).

    Returns
    -------
    ndarray
        Shape ``value_shape``; float32 if ``c`` is, else float64.
    """
    lo, hi = check_box(lo, hi)
    ndim = lo.size
    c = _check_coefficients(c, ndim)
    a_, b_ = _check_limits(a, b, lo, hi)
    width = hi - lo
    gs = [width[i] * bernstein_integrals(c.shape[i] - 1, (a_[i] - lo[i]) / width[i],
                                          (b_[i] - lo[i]) / width[i]) for i in range(ndim)]
    out = _contract_vectors(c.astype(np.float64), gs)
    return np.asarray(out).astype(result_dtype(c))


def tensor_bspline_integrate(
    t: tuple[ArrayLike, ...] | list[ArrayLike],
    c: ArrayLike,
    k: int | tuple[int, ...],
    a: ArrayLike | None = None,
    b: ArrayLike | None = None,
    extrapolate: bool = True,
) -> np.ndarray:
    """The integral of a tensor-product B-spline over the axis-aligned box ``[a, b]``.

    Per axis the integrals of the basis functions (:func:`bspline_integrals`, the
    antiderivative spline), then the contraction with ``c`` (float64); exact up to rounding.

    Parameters
    ----------
    t, c, k
        As in :func:`tensor_bspline_evaluate`.
    a, b : array_like, shape (N,), optional
        The integration box (both or neither; default: the base intervals
        ``[t_a[k_a], t_a[n_a]]``); ``b_a < a_a`` counts that axis negatively.
    extrapolate : bool
        Beyond the base intervals: integrate the extended end pieces (True) or take the spline
        as 0 there (False).

    Returns
    -------
    ndarray
        Shape ``value_shape``; float32 if ``c`` is, else float64.
    """
    t, c, ks = check_bspline_args(t, c, k)
    if not isinstance(extrapolate, (bool, np.bool_)):
        raise TypeError(f"extrapolate must be a bool, got {extrapolate!r}")
    ndim = len(t)
    dlo = np.array([t[i][ks[i]] for i in range(ndim)])
    dhi = np.array([t[i][c.shape[i]] for i in range(ndim)])
    a_, b_ = _check_limits(a, b, dlo, dhi)
    gs = [bspline_integrals(t[i], ks[i], float(a_[i]), float(b_[i]), bool(extrapolate))
          for i in range(ndim)]
    out = _contract_vectors(c.astype(np.float64), gs)
    return np.asarray(out).astype(result_dtype(c))
