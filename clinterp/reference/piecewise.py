"""Piecewise Bezier (Bernstein) polynomials in :class:`scipy.interpolate.BPoly`'s layout
(pure numpy reference).

Coefficients ``c`` have shape ``(k + 1, m, *value_shape)`` for ``m`` intervals between the
breakpoints ``breaks`` (shape ``(m + 1,)``, strictly increasing or strictly decreasing); on
interval ``i`` the value is ``sum_a c[a, i] B_{a,k}(s)`` with
``s = (x - breaks[i]) / (breaks[i+1] - breaks[i])``.

Rules (BPoly's): a point lies in the interval ``i`` with ``breaks[i] <= x < breaks[i+1]`` (for
decreasing breakpoints: ``breaks[i] >= x > breaks[i+1]``), so a point exactly on a breakpoint
takes the interval on its right, except the last breakpoint, which belongs to the last interval.
Outside ``[breaks[0], breaks[m]]``: ``extrapolate=True`` extends the first / last piece,
``False`` gives NaN, ``"periodic"`` maps ``x`` to ``breaks[0] + (x - breaks[0]) % period``
(in float64, then rounded to the computation dtype) and then evaluates without extrapolation.
NaN points give NaN; infinite points are rejected (ValueError).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_real_array, check_int, result_dtype
from .bspline import check_extrapolate  # the one rule of every extrapolate= in clinterp

__all__ = [
    "bpoly_antiderivative_coefficients",
    "bpoly_derivative_coefficients",
    "bpoly_evaluate",
    "bpoly_integrate",
    "bpoly_interval",
    "check_extrapolate",
]

#: points evaluated at once (bounds the temporary memory of the gathered coefficients)
_BLOCK = 1 << 15


def _check_bpoly(c: ArrayLike, breaks: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``(c, breaks)``; returns c (float32 kept, else float64) and float64 breaks."""
    c = as_real_array(c, "c")
    if c.ndim < 2:
        raise ValueError(
            f"c must have shape (k + 1, m, ...) with at least 2 dimensions, got shape {c.shape}"
        )
    if c.shape[0] < 1 or c.shape[1] < 1:
        raise ValueError(
            f"c must have at least one coefficient and one interval, got shape {c.shape}"
        )
    breaks = as_real_array(breaks, "x", dtype=np.float64, ndim=1)
    if breaks.size != c.shape[1] + 1:
        raise ValueError(
            f"Shapes of x {breaks.shape} and c {c.shape} are incompatible: x must have "
            f"c.shape[1] + 1 = {c.shape[1] + 1} breakpoints"
        )
    _check_monotone(breaks, "x")
    return c, breaks


def _check_monotone(breaks: np.ndarray, name: str, note: str = "") -> None:
    dx = np.diff(breaks)
    if not ((dx > 0).all() or (dx < 0).all()):
        j = int(np.argmax(dx <= 0)) if dx[0] > 0 else int(np.argmax(dx >= 0))
        raise ValueError(
            f"{name} must be strictly increasing or strictly decreasing{note}, got "
            f"{name}[{j}] = {float(breaks[j])!r}, {name}[{j + 1}] = {float(breaks[j + 1])!r}"
        )


def _points(x: ArrayLike) -> np.ndarray:
    """Points: real, NaN allowed (gives NaN), infinities rejected."""
    x = as_real_array(x, "x", finite=False)
    if x.dtype.kind == "f" and np.isinf(x).any():
        j = np.unravel_index(int(np.argmax(np.isinf(x))), x.shape)
        raise ValueError(
            f"x must not hold infinities (NaN is allowed and gives NaN): {int(np.isinf(x).sum())} "
            f"of {x.size} values are infinite (first at index {tuple(int(i) for i in j)})"
        )
    return x


def _breaks_in(breaks: np.ndarray, dt: np.dtype) -> np.ndarray:
    """Breakpoints rounded to ``dt``; they must stay strictly monotone."""
    xb = breaks.astype(dt)
    if dt != np.float64:
        _check_monotone(xb, "x", f" once rounded to {dt} (use float64 data)")
    return xb


def periodic_map(x: np.ndarray, breaks: np.ndarray, dt: np.dtype) -> np.ndarray:
    """``breaks[0] + (x - breaks[0]) % (breaks[-1] - breaks[0])`` in float64, rounded to dt."""
    x0 = breaks[0]
    with np.errstate(invalid="ignore"):
        return (x0 + (x.astype(np.float64) - x0) % (breaks[-1] - x0)).astype(dt)


def bpoly_interval(breaks: ArrayLike, x: ArrayLike) -> np.ndarray:
    """Interval index of every point (BPoly's rule, see the module docstring).

    Parameters
    ----------
    breaks : array_like, shape (m + 1,)
        Breakpoints, strictly monotone.
    x : array_like
        Points (not NaN).

    Returns
    -------
    ndarray of intp
        Shape ``x.shape``, values in ``0 .. m - 1`` (points outside: the first or last
        interval).
    """
    xb = np.asarray(breaks)
    x = np.asarray(x)
    sgn = 1 if xb[-1] > xb[0] else -1
    i = np.searchsorted(sgn * xb, sgn * x, side="right") - 1
    return np.clip(i, 0, xb.size - 2)


def bpoly_derivative_coefficients(c: ArrayLike, breaks: ArrayLike, nu: int = 1) -> np.ndarray:
    """Coefficients of the ``nu``-th derivative: ``k (c[a+1, i] - c[a, i]) / h_i`` per step.

    Parameters
    ----------
    c : array_like, shape (k + 1, m, ...)
        Coefficients.
    breaks : array_like, shape (m + 1,)
        Breakpoints.
    nu : int
        Order >= 0; beyond the degree the result is the zero polynomial of degree 0.

    Returns
    -------
    ndarray
        Shape ``(max(k - nu, 0) + 1, m, ...)``; float32 stays float32, else float64.
    """
    c, breaks = _check_bpoly(c, breaks)
    nu = check_int(nu, "nu", 0)
    h = np.diff(breaks).reshape((1, -1) + (1,) * (c.ndim - 2))
    d = c.copy()
    for _ in range(nu):
        k = d.shape[0] - 1
        if k == 0:
            return np.zeros((1, *c.shape[1:]), dtype=c.dtype)
        d = (k * np.diff(d.astype(np.float64), axis=0) / h).astype(c.dtype)
    return d


def bpoly_antiderivative_coefficients(
    c: ArrayLike, breaks: ArrayLike, nu: int = 1
) -> np.ndarray:
    """Coefficients of the ``nu``-th antiderivative, continuous and 0 at ``breaks[0]``.

    Per interval (width ``h_i``) the indefinite integral has the coefficients
    ``e[0] = 0``, ``e[a] = h_i (c[0, i] + ... + c[a-1, i]) / (k + 1)``; the constant of interval
    ``i > 0`` is the integral over the intervals before it (the last coefficients of theirs).

    Parameters
    ----------
    c : array_like, shape (k + 1, m, ...)
        Coefficients.
    breaks : array_like, shape (m + 1,)
        Breakpoints.
    nu : int
        Order >= 0.

    Returns
    -------
    ndarray
        Shape ``(k + nu + 1, m, ...)``, float64.
    """
    c, breaks = _check_bpoly(c, breaks)
    nu = check_int(nu, "nu", 0)
    h = np.diff(breaks).reshape((1, -1) + (1,) * (c.ndim - 2))
    e = c.astype(np.float64)
    for _ in range(nu):
        k1 = e.shape[0]
        nxt = np.zeros((k1 + 1, *e.shape[1:]))
        nxt[1:] = np.cumsum(e, axis=0) / k1 * h
        # the integral up to the start of each interval: sum of the previous intervals' totals
        start = np.concatenate([np.zeros((1, *e.shape[2:])), np.cumsum(nxt[-1], axis=0)[:-1]])
        e = nxt + start[None]
    return e


def bpoly_evaluate(
    c: ArrayLike,
    breaks: ArrayLike,
    x: ArrayLike,
    nu: int = 0,
    extrapolate: bool | str = True,
) -> np.ndarray:
    """Value or ``nu``-th derivative of the piecewise polynomial at ``x``.

    The computation dtype is ``result_dtype(x, c)``: the breakpoints, the derivative's
    coefficients (formed in float64) and ``x`` are rounded to it; the interval search, the local
    parameter ``s`` and de Casteljau run in it.

    Parameters
    ----------
    c : array_like, shape (k + 1, m, ...)
        Bernstein coefficients of each interval; trailing axes form the value shape.
    breaks : array_like, shape (m + 1,)
        Breakpoints, strictly monotone.
    x : array_like
        Points, any shape; NaN gives NaN; no infinities.
    nu : int
        Derivative order >= 0 (zero beyond the degree).
    extrapolate : bool or "periodic"
        Rule outside ``[breaks[0], breaks[m]]`` (see the module docstring).

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[2:]``, dtype ``result_dtype(x, c)``.
    """
    c, breaks = _check_bpoly(c, breaks)
    nu = check_int(nu, "nu", 0)
    ext = check_extrapolate(extrapolate)
    x = _points(x)
    dt = result_dtype(x, c)
    xs = x.astype(dt, copy=False)
    if ext == "periodic":
        xs, ext = periodic_map(xs, breaks, dt), False
    xb = _breaks_in(breaks, dt)
    d = bpoly_derivative_coefficients(c.astype(np.float64), breaks, nu).astype(dt)
    k, m = d.shape[0] - 1, d.shape[1]
    vshape = c.shape[2:]
    dflat = d.reshape(k + 1, m, -1)
    flat = xs.reshape(-1)
    out = np.empty((flat.size, dflat.shape[2]), dtype=dt)
    sgn = dt.type(1 if xb[-1] > xb[0] else -1)
    for start in range(0, flat.size, _BLOCK):
        v = flat[start : start + _BLOCK]
        nan = np.isnan(v)
        i = bpoly_interval(xb, np.where(nan, xb[0], v))
        s = ((v - xb[i]) / (xb[i + 1] - xb[i]))[:, None]
        t = 1 - s
        b = dflat[:, i, :].copy()  # (k + 1, points, D)
        for r in range(1, k + 1):
            for j in range(k - r + 1):
                b[j] = t * b[j] + s * b[j + 1]
        res = b[0]
        bad = nan
        if not ext:
            y = sgn * v
            with np.errstate(invalid="ignore"):
                bad = bad | (y < sgn * xb[0]) | (y > sgn * xb[-1])
        res[bad] = np.nan
        out[start : start + v.size] = res
    return out.reshape(x.shape + vshape)


def bpoly_integrate(
    c: ArrayLike, breaks: ArrayLike, a: float, b: float, extrapolate: bool | str = True
) -> np.ndarray:
    """Definite integral from ``a`` to ``b`` (BPoly's rules), in float64.

    ``extrapolate=True``: the end pieces are extended; ``False``: NaN when a limit lies outside
    ``[breaks[0], breaks[m]]``; ``"periodic"``: whole periods plus the remainder, wrapped.
    ``a > b`` gives the negated integral.

    Returns
    -------
    ndarray
        Shape ``c.shape[2:]``, float64.
    """
    c, breaks = _check_bpoly(c, breaks)
    ext = check_extrapolate(extrapolate)
    av = float(as_real_array(a, "a", ndim=0, dtype=np.float64))
    bv = float(as_real_array(b, "b", ndim=0, dtype=np.float64))
    e = bpoly_antiderivative_coefficients(c.astype(np.float64), breaks, 1)

    def ib(*pts: float) -> np.ndarray:
        return bpoly_evaluate(e, breaks, np.array(pts), 0, ext != "periodic" and ext)

    if ext != "periodic":
        ends = ib(av, bv)
        return np.asarray(ends[1] - ends[0])
    sign = 1.0
    if av > bv:
        av, bv, sign = bv, av, -1.0
    xs, xe = breaks[0], breaks[-1]
    if xs > xe:  # decreasing breakpoints: a period is still |xe - xs| in x
        xs, xe = xe, xs
    period = xe - xs
    n_periods, left = divmod(bv - av, period)
    whole = ib(xs, xe)
    res = n_periods * (whole[1] - whole[0])
    av = xs + (av - xs) % period
    bv = av + left
    if bv <= xe:
        p = ib(av, bv)
        res = res + (p[1] - p[0])
    else:
        p = ib(av, xe, xs, xs + left + av - xe)
        res = res + (p[1] - p[0]) + (p[3] - p[2])
    return np.asarray(sign * res)
