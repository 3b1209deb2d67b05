"""B-splines in the standard knot convention (pure numpy reference).

A spline of degree ``k`` with ``n`` coefficients has ``n + k + 1`` knots ``t``; the basis function
``N_{j,0}`` is 1 on ``[t_j, t_{j+1})`` (the last non-empty interval is closed on the right) and the
base interval is ``[t_k, t_n]``. This is scipy's convention; see ERRATA 2 and 3 for how it relates to
the cookbook's (Farin's) indexing.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_real_array, check_int, check_knots

__all__ = ["bspline_basis", "find_interval"]


def find_interval(t: np.ndarray, k: int, x: np.ndarray) -> np.ndarray:
    """Index ``i`` with ``t[i] <= x < t[i+1]`` and ``k <= i <= n-1``, for each ``x``.

    Points left of the base interval get ``k``; points at or right of ``t[n]`` get the last
    non-empty interval (so ``x == t[n]`` belongs to it and is evaluated by its polynomial piece).
    """
    n = t.size - k - 1
    i = np.searchsorted(t, x, side="right") - 1
    # last non-empty interval: largest i <= n-1 with t[i] < t[i+1]
    last = n - 1
    while t[last] == t[last + 1]:
        last -= 1
    return np.clip(i, k, last)


def _local_basis(t: np.ndarray, k: int, x: np.ndarray, i: np.ndarray, nu: int) -> np.ndarray:
    """Values of the ``k+1`` basis functions ``N_{i-k..i, k}`` (``nu``-th derivative) at ``x``."""
    m = x.shape[0]
    out = np.zeros((m, k + 1), dtype=np.float64)
    if nu > k:
        return out
    p0 = k - nu
    # degree p0 values by the triangular Cox-de Boor recurrence (de Boor's BSPLVB)
    b = np.zeros((m, k + 1))
    b[:, 0] = 1.0
    left = np.zeros((m, k + 1))
    right = np.zeros((m, k + 1))
    for j in range(1, p0 + 1):
        left[:, j] = x - t[i + 1 - j]
        right[:, j] = t[i + j] - x
        saved = np.zeros(m)
        for r in range(j):
            den = right[:, r + 1] + left[:, j - r]
            temp = b[:, r] / den
            b[:, r] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        b[:, j] = saved
    # b[:, r] = N_{i-p0+r, p0}; raise the degree with the derivative recurrence
    # d/dx N_{j,p} = p (N_{j,p-1}/(t_{j+p}-t_j) - N_{j+1,p-1}/(t_{j+p+1}-t_{j+1})), 0/0 := 0
    for p in range(p0 + 1, k + 1):
        nb = np.zeros((m, k + 1))
        for r in range(p + 1):
            j = i - p + r  # new index
            acc = np.zeros(m)
            if r - 1 >= 0:  # N_{j, p-1} is entry r-1 of previous level
                den = t[j + p] - t[j]
                with np.errstate(divide="ignore", invalid="ignore"):
                    acc += np.where(den > 0, b[:, r - 1] / np.where(den > 0, den, 1), 0.0)
            if r <= p - 1:  # N_{j+1, p-1} is entry r
                den = t[j + p + 1] - t[j + 1]
                with np.errstate(divide="ignore", invalid="ignore"):
                    acc -= np.where(den > 0, b[:, r] / np.where(den > 0, den, 1), 0.0)
            nb[:, r] = p * acc
        b = nb
    out[:, :] = b
    return out


def bspline_basis(
    t: ArrayLike, k: int, x: ArrayLike, nu: int = 0, extrapolate: bool = True
) -> np.ndarray:
    """Dense matrix of all B-spline basis functions (or derivatives) at ``x``.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Knots, non-decreasing.
    k : int
        Degree.
    x : array_like
        Evaluation points, any shape.
    nu : int
        Derivative order.
    extrapolate : bool
        Outside ``[t[k], t[n]]``: extend the end polynomial pieces (True) or give NaN (False).

    Returns
    -------
    ndarray
        Shape ``x.shape + (n,)``, float64; row ``s`` holds ``N_{j,k}^{(nu)}(x_s)`` for
        ``j = 0..n-1``.
    """
    k = check_int(k, "k", 0)
    t = check_knots(t, k)
    nu = check_int(nu, "nu", 0)
    x = as_real_array(x, "x", dtype=np.float64)
    n = t.size - k - 1
    flat = x.reshape(-1)
    i = find_interval(t, k, flat)
    local = _local_basis(t, k, flat, i, nu)
    out = np.zeros((flat.size, n))
    rows = np.arange(flat.size)[:, None]
    cols = i[:, None] - k + np.arange(k + 1)[None, :]
    out[rows, cols] = local
    if not extrapolate:
        outside = (flat < t[k]) | (flat > t[n])
        out[outside] = np.nan
    return out.reshape((*x.shape, n))
