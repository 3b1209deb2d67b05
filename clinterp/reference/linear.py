"""Linear, bilinear, N-linear and rectilinear-grid interpolation (pure numpy reference).

Conventions
-----------
- ``lerp(a, b, lam) = (1 - lam) a + lam b``: ``lam = 0`` gives ``a``, ``lam = 1`` gives ``b``.
- N-linear corners (the cookbook's recursive ``NlinearInterpolate``): ``corners[c]`` is the value
  at the cell corner whose k-th parameter ``lambda_k`` (k = 1..N) is bit ``k-1`` of ``c``, i.e.
  ``lambda_1`` is the least significant bit and ``lambda_N`` the most significant; the first half
  of ``corners`` (``c < 2**(N-1)``) belongs to ``lambda_N = 0``.
- Rectilinear grids: ``values[i_1, ..., i_N, ...]`` is the value at
  ``(axes[0][i_1], ..., axes[N-1][i_N])``; axis ``k`` of the grid carries ``lambda_{k+1}``. A
  point ``x`` lies in the cell ``i`` with ``axes[k][i_k] <= x_k < axes[k][i_k + 1]`` (the last
  node belongs to the last cell), so a point exactly on a node gets ``lambda = 0`` there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

from .._validate import as_real_array, check_outside, result_dtype
from ..errors import OutsideDomainError

__all__ = [
    "bilinear",
    "check_grid",
    "find_cells",
    "grid_interpolate",
    "lerp",
    "line_parameter",
    "nlinear_interpolate",
    "outside_mask",
]


def real_dtype(**arrays: ArrayLike) -> np.dtype:
    """``result_dtype`` of the named arguments, with a :class:`TypeError` naming a bad one."""
    for name, a in arrays.items():
        try:
            dt = np.asarray(a).dtype if not isinstance(a, np.ndarray) else a.dtype
        except (ValueError, TypeError) as exc:  # ragged nested sequences
            raise ValueError(f"{name} must be an array of real numbers: {exc}") from None
        if dt.kind not in "biuf":
            raise TypeError(f"{name} must hold real numbers, got dtype {dt}")
    return result_dtype(*arrays.values())


def lerp(a: ArrayLike, b: ArrayLike, lam: ArrayLike) -> np.ndarray:
    """Linear interpolation ``(1 - lam) a + lam b``.

    Parameters
    ----------
    a, b : array_like
        End values (scalars or arrays of one shape; broadcast against ``lam``).
    lam : array_like
        Interpolation parameter; 0 gives ``a``, 1 gives ``b``, values outside [0, 1]
        extrapolate along the line.

    Returns
    -------
    ndarray
        ``(1 - lam) * a + lam * b`` in the promoted floating dtype. Exact at ``lam`` = 0 and 1.
    """
    dt = real_dtype(a=a, b=b, lam=lam)
    a = as_real_array(a, "a", dtype=dt, finite=False)
    b = as_real_array(b, "b", dtype=dt, finite=False)
    lam = as_real_array(lam, "lam", dtype=dt, finite=False)
    return (1 - lam) * a + lam * b


def line_parameter(p1: ArrayLike, p2: ArrayLike, p3: ArrayLike) -> np.ndarray:
    """Parameter of the orthogonal projection of ``p3`` on the line ``p1 -> p2``.

    ``lambda = ((p3 - p1) . (p2 - p1)) / ((p2 - p1) . (p2 - p1))`` (the cookbook's barycentric
    form of linear interpolation): ``p1 + lambda (p2 - p1)`` is the point of the line nearest
    ``p3``; 0 at ``p1``, 1 at ``p2``.

    Parameters
    ----------
    p1, p2 : array_like, shape (d,) or (..., d)
        Segment ends (broadcast against each other and ``p3``).
    p3 : array_like, shape (..., d)
        Points to project.

    Returns
    -------
    ndarray, shape (...)
        One parameter per point (broadcast shape without the last axis).

    Raises
    ------
    ValueError
        If the last dimensions differ, an input is not finite, or a segment has zero length.
    """
    dt = real_dtype(p1=p1, p2=p2, p3=p3)
    p1 = as_real_array(p1, "p1", dtype=dt, min_ndim=1)
    p2 = as_real_array(p2, "p2", dtype=dt, min_ndim=1)
    p3 = as_real_array(p3, "p3", dtype=dt, min_ndim=1)
    if not p1.shape[-1] == p2.shape[-1] == p3.shape[-1]:
        raise ValueError(
            "p1, p2, p3 must have the same last dimension, got shapes "
            f"{p1.shape}, {p2.shape}, {p3.shape}"
        )
    try:
        np.broadcast_shapes(p1.shape, p2.shape, p3.shape)
    except ValueError:
        raise ValueError(
            f"shapes of p1 {p1.shape}, p2 {p2.shape} and p3 {p3.shape} do not broadcast"
        ) from None
    d = p2 - p1
    den = np.einsum("...i,...i->...", d, d)
    if np.any(den == 0):
        raise ValueError("line_parameter needs p1 != p2: the segment p1 -> p2 has zero length")
    return np.einsum("...i,...i->...", p3 - p1, d) / den


def bilinear(
    u00: ArrayLike, u10: ArrayLike, u11: ArrayLike, u01: ArrayLike, lam: ArrayLike, mu: ArrayLike
) -> np.ndarray:
    """Bilinear interpolation in the cookbook's corner order.

    ``u(lam, mu) = lam (mu u11 + (1 - mu) u10) + (1 - lam) (mu u01 + (1 - mu) u00)``, where
    ``uIJ`` is the value at ``(lam, mu) = (I, J)`` (the cookbook's ``u[i+I, j+J]``). ERRATA 1: the
    slide's expanded second line is wrong; the correct expansion is
    ``u00 + lam (u10 - u00) + mu (u01 - u00) + lam mu (u11 - u10 - u01 + u00)``.

    Parameters
    ----------
    u00, u10, u11, u01 : array_like
        Corner values of one shape ``S`` (scalars, vectors, matrices...), in the cookbook order
        ``{u[i,j], u[i+1,j], u[i+1,j+1], u[i,j+1]}``.
    lam, mu : array_like, shape P
        Parameters along the first and second grid direction (one per point).

    Returns
    -------
    ndarray, shape P + S
    """
    dt = real_dtype(u00=u00, u10=u10, u11=u11, u01=u01, lam=lam, mu=mu)
    corners = [as_real_array(u, nm, dtype=dt) for u, nm in
               zip((u00, u10, u11, u01), ("u00", "u10", "u11", "u01"))]
    shapes = {c.shape for c in corners}
    if len(shapes) != 1:
        raise ValueError(
            "u00, u10, u11, u01 must have one shape, got "
            + ", ".join(str(c.shape) for c in corners)
        )
    u00, u10, u11, u01 = corners
    # nlinear order: bit 0 <-> lam, bit 1 <-> mu
    return nlinear_interpolate(np.stack(np.broadcast_arrays(lam, mu), axis=-1),
                               np.stack([u00, u10, u01, u11]))


def nlinear_interpolate(lams: ArrayLike, corners: ArrayLike) -> np.ndarray:
    """N-linear interpolation by the cookbook's recursive definition.

    ``NlinearInterpolate(Lambda_N, A) = (1 - lambda_N) NlinearInterpolate(Lambda_{N-1}, A[:h])
    + lambda_N NlinearInterpolate(Lambda_{N-1}, A[h:])`` with ``h = 2**(N-1)``.

    Parameters
    ----------
    lams : array_like, shape (..., N)
        Parameters ``lambda_1 .. lambda_N`` per point (``P = lams.shape[:-1]``); usually in
        [0, 1], other values extrapolate.
    corners : array_like, shape (2**N, *S)
        Corner values. ``corners[c]`` belongs to the corner with ``lambda_k = (c >> (k-1)) & 1``
        (k = 1..N): ``lambda_1`` is the least significant bit, the first half of ``corners`` is
        ``lambda_N = 0``. For N = 2 the order is ``u00, u10, u01, u11`` (``uIJ`` at
        ``lambda_1 = I, lambda_2 = J``).

    Returns
    -------
    ndarray, shape P + S
    """
    dt = real_dtype(lams=lams, corners=corners)
    lams = as_real_array(lams, "lams", dtype=dt, min_ndim=1)
    corners = as_real_array(corners, "corners", dtype=dt, min_ndim=1)
    n = lams.shape[-1]
    if corners.shape[0] != 2**n:
        raise ValueError(
            f"corners must have 2**N = {2**n} entries along axis 0 for N = {n} parameters, "
            f"got shape {corners.shape}"
        )
    pshape = lams.shape[:-1]
    vshape = corners.shape[1:]
    ones = (1,) * len(vshape)

    def rec(k: int, block: np.ndarray) -> np.ndarray:
        # interpolate block (2**k corners) with lambda_1..lambda_k
        if k == 0:
            return np.broadcast_to(block[0], pshape + vshape)
        h = 2 ** (k - 1)
        lk = lams[..., k - 1].reshape(pshape + ones)
        return (1 - lk) * rec(k - 1, block[:h]) + lk * rec(k - 1, block[h:])

    return np.array(rec(n, corners), dtype=dt)


def check_grid(
    axes: Sequence[ArrayLike], values: ArrayLike, dtype: DTypeLike | None = None
) -> tuple[list[np.ndarray], np.ndarray]:
    """Validate a rectilinear grid and convert it to ``dtype``.

    Parameters
    ----------
    axes : sequence of N array_like
        Strictly increasing, finite 1-D node coordinates, each of length >= 2 (N >= 1).
    values : array_like, shape (len(axes[0]), ..., len(axes[N-1]), *S)
        Finite node values.
    dtype : dtype, optional
        Computation dtype; default ``result_dtype(values)``. The axes are checked to be strictly
        increasing after conversion to it.

    Returns
    -------
    axes : list of ndarray
    values : ndarray
    """
    if isinstance(axes, np.ndarray) and axes.ndim == 1:
        axes = [axes]
    if not isinstance(axes, (list, tuple)) and not (
        isinstance(axes, np.ndarray) and axes.ndim == 2
    ):
        raise TypeError(
            f"axes must be a sequence of 1-D arrays (one per dimension), got {type(axes).__name__}"
        )
    if len(axes) == 0:
        raise ValueError("axes must hold at least one axis, got 0")
    values = np.asarray(values) if not isinstance(values, np.ndarray) else values
    dt = np.dtype(dtype) if dtype is not None else real_dtype(values=values)
    out = []
    for k, a in enumerate(axes):
        name = f"axes[{k}]"
        a = as_real_array(a, name, ndim=1)
        if a.size < 2:
            raise ValueError(f"{name} must have at least 2 nodes, got {a.size}")
        d = np.diff(a)
        if (d <= 0).any():
            i = int(np.argmax(d <= 0))
            raise ValueError(
                f"{name} must be strictly increasing: {name}[{i}]={a[i]} >= "
                f"{name}[{i + 1}]={a[i + 1]}"
            )
        ac = a.astype(dt)
        dc = np.diff(ac)
        if (dc <= 0).any():
            i = int(np.argmax(dc <= 0))
            raise ValueError(
                f"{name} is not strictly increasing in {dt}: {name}[{i}] and {name}[{i + 1}] "
                f"round to the same value {ac[i]}"
            )
        out.append(ac)
    v = as_real_array(values, "values", dtype=dt)
    shape = tuple(a.size for a in out)
    if v.shape[: len(shape)] != shape:
        raise ValueError(
            f"values must have shape {shape} + value_shape (the axis lengths first), "
            f"got {v.shape}"
        )
    return out, v


def _check_points(x: ArrayLike, ndim: int, dt: np.dtype) -> np.ndarray:
    x = as_real_array(x, "x", dtype=dt, min_ndim=1)
    if x.shape[-1] != ndim:
        raise ValueError(
            f"x must have shape (..., {ndim}) for a {ndim}-D grid, got {x.shape}"
        )
    return x


def outside_mask(axes: Sequence[np.ndarray], x: np.ndarray) -> np.ndarray:
    """Which points of ``x`` (shape (..., N)) lie outside the grid box (any coordinate)."""
    out = np.zeros(x.shape[:-1], dtype=bool)
    for k, a in enumerate(axes):
        out |= (x[..., k] < a[0]) | (x[..., k] > a[-1])
    return out


def find_cells(a: np.ndarray, xk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell index ``i`` (``a[i] <= x < a[i+1]``, clipped to [0, len(a)-2]) and ``lambda``.

    ``lambda = (x - a[i]) / (a[i+1] - a[i])`` is not clipped: it is below 0 / above 1 for
    points left / right of the axis (linear extension of the edge cells).
    """
    i = np.clip(np.searchsorted(a, xk, side="right") - 1, 0, a.size - 2)
    lam = (xk - a[i]) / (a[i + 1] - a[i])
    return i, lam


def grid_interpolate(
    axes: Sequence[ArrayLike], values: ArrayLike, x: ArrayLike, outside: str = "raise"
) -> np.ndarray:
    """N-linear interpolation on a rectilinear grid (like scipy's RegularGridInterpolator).

    Parameters
    ----------
    axes : sequence of N array_like
        Strictly increasing node coordinates per dimension (any lengths >= 2).
    values : array_like, shape (len(axes[0]), ..., len(axes[N-1]), *S)
        Node values.
    x : array_like, shape (..., N)
        Points.
    outside : {"raise", "extrapolate", "clamp", "nan"}
        Rule for points outside the grid box: raise :class:`~clinterp.errors.OutsideDomainError`
        (before any work), extend the edge cells linearly, clamp the point to the box, or return
        NaN.

    Returns
    -------
    ndarray, shape x.shape[:-1] + S
        In ``result_dtype(x, values)``.

    Raises
    ------
    ValueError
        Bad grid, point shape or non-finite input.
    OutsideDomainError
        ``outside="raise"`` and some points are outside (``count``, ``first_index`` attributes).
    """
    check_outside(outside)
    dt = real_dtype(x=x, values=values)
    ax, v = check_grid(axes, values, dt)
    n = len(ax)
    x = _check_points(x, n, dt)
    pshape = x.shape[:-1]
    vshape = v.shape[n:]
    xf = x.reshape(-1, n)
    out_mask = outside_mask(ax, xf)
    if outside == "raise" and out_mask.any():
        raise_outside(out_mask)
    if outside == "clamp":
        xf = np.stack([np.clip(xf[:, k], ax[k][0], ax[k][-1]) for k in range(n)], axis=-1)
    m = xf.shape[0]
    idx = []
    lams = np.empty((m, n), dtype=dt)
    for k in range(n):
        i, lam = find_cells(ax[k], xf[:, k])
        idx.append(i)
        lams[:, k] = lam
    # corners[c] with bit k of c <-> axis k (lambda_{k+1})
    corners = np.empty((2**n, m, *vshape), dtype=dt)
    for c in range(2**n):
        sel = tuple(idx[k] + ((c >> k) & 1) for k in range(n))
        corners[c] = v[sel]
    # nlinear_interpolate broadcasts P over corners' value axes: do it per point
    res = _nlinear_per_point(lams, corners)
    if outside == "nan":
        res[out_mask] = np.nan
    return res.reshape(pshape + vshape)


def _nlinear_per_point(lams: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Recursive N-linear interpolation with per-point corners ``(2**N, m, *S)``."""
    n = lams.shape[1]
    extra = (1,) * (corners.ndim - 2)
    block = corners
    # the recursion, unrolled bottom-up: reduce lambda_1 (lowest bit) first
    for k in range(n):
        lk = lams[:, k].reshape(-1, *extra)
        block = (1 - lk) * block[0::2] + lk * block[1::2]
    return block[0]


def raise_outside(mask: np.ndarray) -> None:
    """Raise :class:`OutsideDomainError` for the flat boolean ``mask`` of outside points."""
    flat = mask.reshape(-1)
    count = int(np.count_nonzero(flat))
    first = int(np.argmax(flat))
    raise OutsideDomainError(
        f"{count} of {flat.size} points lie outside the grid (first at flat index {first}); "
        "pass outside='extrapolate', 'clamp' or 'nan' to evaluate them",
        count=count,
        first_index=first,
    )
