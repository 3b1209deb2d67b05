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
    "CUBIC_MIN_NODES",
    "GRID_METHODS",
    "GRID_OUTSIDE",
    "bilinear",
    "check_fill_value",
    "check_grid",
    "check_grid_outside",
    "check_method",
    "find_cells",
    "grid_cubic",
    "grid_cubic_spline",
    "grid_evaluate",
    "grid_interpolate",
    "grid_nearest",
    "lerp",
    "line_parameter",
    "nearest_indices",
    "nlinear_interpolate",
    "not_a_knot_knots",
    "not_a_knot_solve",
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
        Strictly increasing or strictly decreasing, finite 1-D node coordinates, each of
        length >= 2 (N >= 1). A decreasing axis is reversed, and the values with it, as scipy's
        ``RegularGridInterpolator`` does: the grid is the same, the result is that of the
        ascending one.
    values : array_like, shape (len(axes[0]), ..., len(axes[N-1]), *S)
        Finite node values.
    dtype : dtype, optional
        Computation dtype; default ``result_dtype(values)``. The axes are checked to be strictly
        increasing after conversion to it.

    Returns
    -------
    axes : list of ndarray
        Ascending.
    values : ndarray
        Reversed along the axes that were given decreasing.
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
    flip = []
    for k, a in enumerate(axes):
        name = f"axes[{k}]"
        a = as_real_array(a, name, ndim=1)
        if a.size < 2:
            raise ValueError(f"{name} must have at least 2 nodes, got {a.size}")
        d = np.diff(a)
        if a[-1] < a[0]:  # a decreasing axis: reversed with the values, as scipy does
            if (d >= 0).any():
                i = int(np.argmax(d >= 0))
                raise ValueError(
                    f"{name} must be strictly monotonic (this one decreases): {name}[{i}]="
                    f"{a[i]} <= {name}[{i + 1}]={a[i + 1]}"
                )
            a, d = a[::-1], -d[::-1]
            flip.append(k)
        if (d <= 0).any():
            i = int(np.argmax(d <= 0))
            raise ValueError(
                f"{name} must be strictly increasing: {name}[{i}]={a[i]} >= "
                f"{name}[{i + 1}]={a[i + 1]}"
            )
        ac = a.astype(dt)
        dc = np.diff(ac)
        if (dc <= 0).any():
            j = int(np.argmax(dc <= 0))
            rev = bool(flip) and flip[-1] == k
            i = a.size - 2 - j if rev else j  # the pair's place in the axis as given
            raise ValueError(
                f"{name} is not strictly {'de' if rev else 'in'}creasing in {dt}: {name}[{i}] "
                f"and {name}[{i + 1}] round to the same value {ac[j]}"
            )
        out.append(ac)
    v = as_real_array(values, "values", dtype=dt)
    shape = tuple(a.size for a in out)
    if v.shape[: len(shape)] != shape:
        raise ValueError(
            f"values must have shape {shape} + value_shape (the axis lengths first), "
            f"got {v.shape}"
        )
    if flip:
        v = np.flip(v, axis=tuple(flip))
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


# --------------------------------------------------------------------------------------------
# methods of the rectilinear-grid interpolator: nearest, cubic (not-a-knot), fill values
# --------------------------------------------------------------------------------------------

#: interpolation methods on a rectilinear grid (the names of scipy's RegularGridInterpolator)
GRID_METHODS: tuple[str, ...] = ("linear", "nearest", "cubic")
#: outside rules of the grid methods: :data:`clinterp._validate.OUTSIDE_MODES` plus ``"fill"``
#: (a given value outside: scipy's ``bounds_error=False, fill_value=<number>``)
GRID_OUTSIDE: tuple[str, ...] = ("extrapolate", "clamp", "nan", "raise", "fill")
#: nodes per axis that ``method="cubic"`` needs (scipy: "requires at least k+1 points")
CUBIC_MIN_NODES = 4


def check_method(method: str) -> str:
    """Validate ``method=`` (one of :data:`GRID_METHODS`)."""
    if not isinstance(method, str) or method not in GRID_METHODS:
        raise ValueError(f"method must be one of {GRID_METHODS}, got {method!r}")
    return method


def check_fill_value(fill_value: object) -> float:
    """A real number (finite, NaN or infinite) as a Python float; TypeError otherwise."""
    if isinstance(fill_value, np.ndarray) and fill_value.ndim == 0:
        fill_value = fill_value[()]
    if isinstance(fill_value, (bool, np.bool_)) or not isinstance(
        fill_value, (int, float, np.integer, np.floating)
    ):
        raise TypeError(
            "fill_value must be a real number (finite, nan or inf), got "
            f"{fill_value!r} ({type(fill_value).__name__})"
        )
    return float(fill_value)


def check_grid_outside(outside: str, fill_value: object = None) -> tuple[str, float | None]:
    """Validate an outside rule of :data:`GRID_OUTSIDE` with its ``fill_value``.

    ``fill_value`` is required with ``outside="fill"`` and refused with every other rule.

    Returns
    -------
    outside : str
    fill_value : float or None
        The fill as a float (None unless ``outside="fill"``).
    """
    if not isinstance(outside, str) or outside not in GRID_OUTSIDE:
        raise ValueError(f"outside must be one of {GRID_OUTSIDE}, got {outside!r}")
    if outside == "fill":
        if fill_value is None:
            raise ValueError("outside='fill' needs a fill_value (a real number), got None")
        return outside, check_fill_value(fill_value)
    if fill_value is not None:
        raise ValueError(
            f"fill_value={fill_value!r} conflicts with outside={outside!r}: a fill value is "
            "only used with outside='fill'"
        )
    return outside, None


def fill_in_dtype(fill_value: float, dtype: DTypeLike) -> np.ndarray:
    """The fill value rounded to ``dtype`` as numpy assignment does (1e300 -> inf in float32)."""
    with np.errstate(over="ignore"):
        return np.asarray(fill_value, dtype=np.float64).astype(dtype)


def _apply_outside_value(res: np.ndarray, mask: np.ndarray, outside: str,
                         fill_value: float | None) -> np.ndarray:
    """Write NaN (``"nan"``) or the fill (``"fill"``) at the outside points ``mask`` of the flat
    result ``res`` (m, ...)."""
    if outside == "nan":
        res[mask] = np.nan
    elif outside == "fill":
        assert fill_value is not None
        res[mask] = fill_in_dtype(fill_value, res.dtype)
    return res


def nearest_indices(a: np.ndarray, xk: np.ndarray) -> np.ndarray:
    """Index of the nearest node of ``a`` for each ``xk``, by scipy's rule.

    scipy's ``RegularGridInterpolator(method="nearest")``: the cell ``i`` of :func:`find_cells`
    (``a[i] <= x < a[i+1]``, clipped to ``[0, len(a)-2]``), ``y = (x - a[i]) / (a[i+1] - a[i])``
    in float64 (float32 inputs are converted first, as scipy does) and ``i`` where ``y <= 0.5``
    (a point half-way between two nodes takes the lower one), else ``i + 1``. Points outside the
    axis get its first or last node.
    """
    i = np.clip(np.searchsorted(a, xk, side="right") - 1, 0, a.size - 2)
    a64 = np.asarray(a, dtype=np.float64)
    x64 = np.asarray(xk, dtype=np.float64)
    y = (x64 - a64[i]) / (a64[i + 1] - a64[i])
    return np.where(y <= 0.5, i, i + 1)


def _grid_prologue(
    axes: Sequence[ArrayLike], values: ArrayLike, x: ArrayLike, outside: str,
    fill_value: object,
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, str, float | None, np.ndarray]:
    """Validated ``axes, values`` (in the result dtype), flat points, rule, fill, outside mask;
    raises for ``outside="raise"`` before any work."""
    rule, fill = check_grid_outside(outside, fill_value)
    dt = real_dtype(x=x, values=values)
    ax, v = check_grid(axes, values, dt)
    n = len(ax)
    xa = _check_points(x, n, dt)
    xf = xa.reshape(-1, n)
    mask = outside_mask(ax, xf)
    if rule == "raise" and mask.any():
        raise_outside(mask)
    return ax, v, xa, rule, fill, mask


def grid_nearest(
    axes: Sequence[ArrayLike], values: ArrayLike, x: ArrayLike, outside: str = "raise",
    fill_value: float | None = None,
) -> np.ndarray:
    """Nearest-node interpolation on a rectilinear grid, bitwise scipy's ``method="nearest"``.

    Parameters
    ----------
    axes : sequence of N array_like
        Strictly increasing node coordinates per dimension (any lengths >= 2).
    values : array_like, shape (len(axes[0]), ..., len(axes[N-1]), *S)
        Node values.
    x : array_like, shape (..., N)
        Points.
    outside : {"raise", "extrapolate", "clamp", "nan", "fill"}
        Points outside the grid box: raise :class:`~clinterp.errors.OutsideDomainError` (before
        any work), take the nearest node of the box (``"extrapolate"`` and ``"clamp"`` agree
        here, as scipy's ``fill_value=None`` does), NaN, or ``fill_value``.
    fill_value : float, optional
        The value outside with ``outside="fill"`` (required there, refused otherwise); rounded
        to the result dtype.

    Returns
    -------
    ndarray, shape x.shape[:-1] + S
        ``values`` at the nearest node per axis (:func:`nearest_indices`), in
        ``result_dtype(x, values)``.
    """
    ax, v, xa, rule, fill, mask = _grid_prologue(axes, values, x, outside, fill_value)
    n = len(ax)
    xf = xa.reshape(-1, n)
    idx = tuple(nearest_indices(ax[k], xf[:, k]) for k in range(n))
    res = np.array(v[idx], dtype=v.dtype)
    _apply_outside_value(res, mask, rule, fill)
    return res.reshape(xa.shape[:-1] + v.shape[n:])


def not_a_knot_knots(a: ArrayLike) -> np.ndarray:
    """Cubic not-a-knot knots on the nodes ``a`` (n >= 4): ``a[0]`` and ``a[-1]`` four times,
    the interior nodes but ``a[1]`` and ``a[-2]`` once (n + 4 knots, n coefficients); scipy's
    ``make_interp_spline(k=3)`` and ``make_ndbspl`` use the same."""
    a = np.asarray(a, dtype=np.float64)
    return np.concatenate([np.full(4, a[0]), a[2:-2], np.full(4, a[-1])])


def not_a_knot_solve(a: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of the cubic not-a-knot spline through ``(a[s], y[s])`` (along axis 0).

    Solves the collocation system ``sum_j N_j(a_s) c_j = y_s`` exactly (in float64): the
    matrix is banded (at most 3 sub- and 3 super-diagonals for these knots) and totally
    positive, so Gaussian elimination without pivoting is backward stable (de Boor and Pinkus,
    "Backward error analysis for totally positive linear systems", Numer. Math. 27, 1977) and
    costs ``O(n)`` per right-hand side.

    Parameters
    ----------
    a : array_like, shape (n,)
        Strictly increasing nodes, n >= 4.
    y : array_like, shape (n, ...)
        Values at the nodes (any trailing shape).

    Returns
    -------
    t : ndarray, shape (n + 4,)
        The knots (:func:`not_a_knot_knots`).
    c : ndarray, shape y.shape
        The coefficients, float64.
    """
    from .bspline import _local_basis, find_interval

    a = np.asarray(a, dtype=np.float64)
    n = a.size
    if n < CUBIC_MIN_NODES:
        raise ValueError(f"the cubic not-a-knot spline needs at least {CUBIC_MIN_NODES} nodes, "
                         f"got {n}")
    y = np.asarray(y, dtype=np.float64)
    if y.shape[:1] != (n,):
        raise ValueError(f"y must have shape ({n}, ...) for {n} nodes, got {y.shape}")
    t = not_a_knot_knots(a)
    rows = find_interval(t, 3, a)
    local = _local_basis(t, 3, a, rows, 0)  # N_{i-3..i}(a_s), i = rows[s]
    kl = ku = 3
    band = np.zeros((n, kl + ku + 1))  # band[s, d] = A[s, s + d - kl]
    for s in range(n):
        for q in range(4):
            d = int(rows[s]) - 3 + q - s + kl
            if not 0 <= d <= kl + ku:  # pragma: no cover - guaranteed by the knots
                raise AssertionError("collocation entry outside the band")
            band[s, d] = local[s, q]
    c = y.reshape(n, -1).copy()
    w = band.tolist()  # scalar arithmetic on Python floats: the loops below are O(n)
    for p in range(n):
        piv = w[p][kl]
        for q in range(p + 1, min(n, p + kl + 1)):
            f = w[q][p - q + kl]
            if f == 0.0:
                continue
            f /= piv
            for col in range(p, min(n, p + ku + 1)):
                w[q][col - q + kl] -= f * w[p][col - p + kl]
            c[q] -= f * c[p]
    for p in range(n - 1, -1, -1):
        acc = c[p].copy()
        for col in range(p + 1, min(n, p + ku + 1)):
            acc -= w[p][col - p + kl] * c[col]
        c[p] = acc / w[p][kl]
    return t, c.reshape(y.shape)


def check_cubic_grid(axes: Sequence[np.ndarray]) -> None:
    """Raise ValueError unless every axis has :data:`CUBIC_MIN_NODES` nodes (scipy's rule)."""
    for k, a in enumerate(axes):
        if len(a) < CUBIC_MIN_NODES:
            raise ValueError(
                f"method='cubic' needs at least {CUBIC_MIN_NODES} nodes per axis (as scipy's "
                f"RegularGridInterpolator), got {len(a)} nodes on axes[{k}]"
            )


def grid_cubic_spline(
    axes: Sequence[ArrayLike], values: ArrayLike
) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """Knots and coefficients of the tensor cubic not-a-knot spline interpolating a grid.

    The tensor interpolation system is the Kronecker product of the per-axis collocation
    matrices, so its exact solution is one :func:`not_a_knot_solve` along each axis in turn
    (the spline scipy's ``RegularGridInterpolator(method="cubic")`` defines through
    ``make_ndbspl``, there solved iteratively).

    Parameters
    ----------
    axes : sequence of N array_like
        Strictly increasing nodes, at least 4 per axis.
    values : array_like, shape (len(axes[0]), ..., len(axes[N-1]), *S)
        Node values.

    Returns
    -------
    t : tuple of N ndarray
        Knots per axis (float64), ``len(t[k]) == len(axes[k]) + 4``.
    c : ndarray, shape values.shape
        float64 coefficients of the degree-3 tensor B-spline ``(t, c, 3)``.
    """
    ax, v = check_grid(axes, values, np.float64)
    check_cubic_grid(ax)
    c = v
    knots = []
    for k, a in enumerate(ax):
        t, ck = not_a_knot_solve(a, np.moveaxis(c, k, 0))
        c = np.moveaxis(ck, 0, k)
        knots.append(t)
    return tuple(knots), np.ascontiguousarray(c)


def cubic_spline_evaluate(
    axes: Sequence[np.ndarray], t: tuple[np.ndarray, ...], c: np.ndarray, x: np.ndarray,
    outside: str, fill_value: float | None, mask: np.ndarray | None = None,
) -> np.ndarray:
    """Evaluate the spline of :func:`grid_cubic_spline` at validated points ``x`` (..., N) in
    the dtype of ``x`` under a validated rule (``"raise"`` is checked by the caller)."""
    from .tensor import tensor_bspline_evaluate

    n = len(axes)
    xf = x.reshape(-1, n)
    if outside == "clamp":
        lo = np.array([a[0] for a in axes], dtype=xf.dtype)
        hi = np.array([a[-1] for a in axes], dtype=xf.dtype)
        xf = np.clip(xf, lo, hi)
    res = tensor_bspline_evaluate(t, c.astype(x.dtype, copy=False), 3, xf,
                                  extrapolate=outside != "nan")
    if outside == "fill":
        if mask is None:
            mask = outside_mask(axes, xf)
        res = np.array(res, copy=True)
        _apply_outside_value(res, mask, outside, fill_value)
    return res.reshape(x.shape[:-1] + c.shape[n:])


def grid_cubic(
    axes: Sequence[ArrayLike], values: ArrayLike, x: ArrayLike, outside: str = "raise",
    fill_value: float | None = None,
) -> np.ndarray:
    """Tensor cubic not-a-knot spline interpolation on a rectilinear grid.

    The exact form of scipy's ``RegularGridInterpolator(method="cubic")``
    (:func:`grid_cubic_spline`, evaluated as a degree-3 tensor B-spline).

    Parameters
    ----------
    axes, values, x
        As in :func:`grid_nearest` (at least 4 nodes per axis).
    outside : {"raise", "extrapolate", "clamp", "nan", "fill"}
        Points outside the grid box: raise, extend the end polynomial pieces (scipy's
        ``fill_value=None``), evaluate at the point clipped to the box, NaN, or ``fill_value``.
    fill_value : float, optional
        As in :func:`grid_nearest`.

    Returns
    -------
    ndarray, shape x.shape[:-1] + S
        In ``result_dtype(x, values)``: the coefficients are solved in float64 from the grid
        rounded to that dtype and rounded to it once.
    """
    ax, v, xa, rule, fill, mask = _grid_prologue(axes, values, x, outside, fill_value)
    check_cubic_grid(ax)
    t, c = grid_cubic_spline(ax, v)
    return cubic_spline_evaluate(ax, t, c.astype(v.dtype), xa, rule, fill, mask)


def grid_evaluate(
    axes: Sequence[ArrayLike], values: ArrayLike, x: ArrayLike, method: str = "linear",
    outside: str = "raise", fill_value: float | None = None,
) -> np.ndarray:
    """Interpolate on a rectilinear grid with ``method`` (scipy's RegularGridInterpolator).

    Parameters
    ----------
    axes, values, x
        As in :func:`grid_interpolate`.
    method : {"linear", "nearest", "cubic"}
        :func:`grid_interpolate`, :func:`grid_nearest` or :func:`grid_cubic`.
    outside : {"raise", "extrapolate", "clamp", "nan", "fill"}
        As in :func:`grid_cubic`; ``"fill"`` writes ``fill_value`` at the outside points.
    fill_value : float, optional
        Required with ``outside="fill"``, refused otherwise.

    Returns
    -------
    ndarray, shape x.shape[:-1] + S
    """
    check_method(method)
    if method == "nearest":
        return grid_nearest(axes, values, x, outside, fill_value)
    if method == "cubic":
        return grid_cubic(axes, values, x, outside, fill_value)
    rule, fill = check_grid_outside(outside, fill_value)
    if rule != "fill":
        return grid_interpolate(axes, values, x, rule)
    ax, v, xa, rule, fill, mask = _grid_prologue(axes, values, x, outside, fill_value)
    res = grid_interpolate(ax, v, xa, "extrapolate")
    n = len(ax)
    flat = res.reshape((-1, *v.shape[n:]))
    _apply_outside_value(flat, mask, rule, fill)
    return flat.reshape(res.shape)
