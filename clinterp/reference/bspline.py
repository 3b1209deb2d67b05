"""B-splines in the standard knot convention (pure numpy reference).

A spline of degree ``k`` with ``n`` coefficients has ``n + k + 1`` knots ``t``; the basis function
``N_{j,0}`` is 1 on ``[t_j, t_{j+1})`` (the last non-empty interval is closed on the right) and the
base interval is ``[t_k, t_n]``. This is scipy's convention; see ERRATA 2 and 3 for how it relates
to the cookbook's (Farin's) indexing.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_real_array, check_int, check_knots, result_dtype

__all__ = [
    "bspline_basis",
    "bspline_derivative_coefficients",
    "bspline_evaluate",
    "cox_de_boor",
    "de_boor_farin",
    "farin_to_standard_knots",
    "find_interval",
    "standard_to_farin_knots",
    "uniform_cubic_basis",
    "uniform_cubic_evaluate",
]

#: largest degree accepted by the evaluators (the kernels unroll loops of this length)
MAX_DEGREE = 25


def find_interval(t: np.ndarray, k: int, x: np.ndarray) -> np.ndarray:
    """Index ``i`` with ``t[i] <= x < t[i+1]`` and ``k <= i <= n-1``, for each ``x``.

    Points left of the base interval get the first non-empty interval (``k`` unless
    ``t[k] == t[k+1]``); points at or right of ``t[n]`` get the last non-empty interval (so
    ``x == t[n]`` belongs to it and is evaluated by its polynomial piece). The result always has
    ``t[i] < t[i+1]``.
    """
    n = t.size - k - 1
    i = np.searchsorted(t, x, side="right") - 1
    # last non-empty interval: largest i <= n-1 with t[i] < t[i+1]
    last = n - 1
    while t[last] == t[last + 1]:
        last -= 1
    first = k
    while t[first] == t[first + 1]:
        first += 1
    return np.clip(i, first, last)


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
            jv = i - p + r  # new index (one per point)
            acc = np.zeros(m)
            if r - 1 >= 0:  # N_{j, p-1} is entry r-1 of previous level
                den = t[jv + p] - t[jv]
                with np.errstate(divide="ignore", invalid="ignore"):
                    acc += np.where(den > 0, b[:, r - 1] / np.where(den > 0, den, 1), 0.0)
            if r <= p - 1:  # N_{j+1, p-1} is entry r
                den = t[jv + p + 1] - t[jv + 1]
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


def _last_nonempty(t: np.ndarray, k: int) -> int:
    """Largest ``i <= n-1`` with ``t[i] < t[i+1]`` (exists for a valid knot vector)."""
    last = t.size - k - 2
    while t[last] == t[last + 1]:
        last -= 1
    return last


def cox_de_boor(t: ArrayLike, k: int, j: int, x: ArrayLike) -> np.ndarray:
    """One basis function ``N_{j,k}`` at ``x`` by the plain recursive (Cox-de Boor) definition.

    ``N_{j,0}(x) = 1`` on the half-open ``[t_j, t_{j+1})``, except that the last non-empty interval
    of the base interval ``[t_k, t_n]`` is closed on the right (so the partition of unity holds at
    ``x = t_n``); ``N_{j,p} = w_{j,p} N_{j,p-1} + (1 - w_{j+1,p}) N_{j+1,p-1}`` with
    ``w_{j,p}(x) = (x - t_j) / (t_{j+p} - t_j)`` and a term with a zero denominator taken as 0
    (ERRATA 3). Exponential in ``k``: this is the readable definition, the oracle for the fast
    algorithms, not an evaluator.

    Parameters
    ----------
    t : array_like, shape (m,)
        Knots, non-decreasing (the standard convention: ``n = m - k - 1`` basis functions).
    k : int
        Degree, ``>= 0``.
    j : int
        Index of the basis function, ``0 <= j < n``.
    x : array_like
        Points, any shape.

    Returns
    -------
    ndarray
        ``N_{j,k}(x)``, float64, shaped like ``x`` (0 outside ``[t_j, t_{j+k+1}]``).
    """
    k = check_int(k, "k", 0)
    t = check_knots(t, k)
    n = t.size - k - 1
    j = check_int(j, "j", 0, n - 1)
    x = as_real_array(x, "x", dtype=np.float64)
    last = _last_nonempty(t, k)

    def rec(jj: int, p: int) -> np.ndarray:
        if p == 0:
            inside = (t[jj] <= x) & (x < t[jj + 1])
            if jj == last:
                inside |= x == t[jj + 1]
            return inside.astype(np.float64)
        out = np.zeros(x.shape)
        den = t[jj + p] - t[jj]
        if den > 0:
            out += (x - t[jj]) / den * rec(jj, p - 1)
        den = t[jj + p + 1] - t[jj + 1]
        if den > 0:
            out += (t[jj + p + 1] - x) / den * rec(jj + 1, p - 1)
        return out

    return rec(j, k)


def _check_spline(t: ArrayLike, c: ArrayLike, k: int) -> tuple[np.ndarray, np.ndarray, int]:
    k = check_int(k, "k", 0, MAX_DEGREE)
    c = as_real_array(c, "c", min_ndim=1)
    t = check_knots(t, k)
    n = t.size - k - 1
    if c.shape[0] != n:
        raise ValueError(
            f"c must have len(t) - k - 1 = {t.size} - {k} - 1 = {n} rows, got shape {c.shape}"
        )
    return t, c, k


def bspline_derivative_coefficients(
    t: ArrayLike, c: ArrayLike, k: int, nu: int = 1
) -> tuple[np.ndarray, np.ndarray, int]:
    """Knots, coefficients and degree of the ``nu``-th derivative of a spline.

    Applies ``nu`` times ``c'_j = p (c_{j+1} - c_j) / (t_{j+p+1} - t_{j+1})`` (``0/0 := 0``: such a
    coefficient multiplies an identically zero basis function), ``t' = t[1:-1]``, ``p' = p - 1``;
    the base interval is unchanged. For ``nu > k`` the derivative is the zero spline of degree 0 on
    the base interval ``[t_k, t_n]``.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Knots.
    c : array_like, shape (n, ...)
        Coefficients.
    k : int
        Degree.
    nu : int
        Derivative order, ``>= 0``.

    Returns
    -------
    t_nu : ndarray
        Knots of the derivative, float64.
    c_nu : ndarray
        Its coefficients, float64, shape ``(n - nu, ...)`` (``(1, ...)`` of zeros if ``nu > k``).
    k_nu : int
        Its degree, ``max(k - nu, 0)``.

    Notes
    -----
    The returned knots can carry an interior knot of multiplicity ``k_nu + 2`` when the original
    spline has one of multiplicity ``k + 1``; every evaluator here handles that (de Boor never
    divides by the length of an empty interval).
    """
    t, c, k = _check_spline(t, c, k)
    nu = check_int(nu, "nu", 0)
    c = c.astype(np.float64)
    n = t.size - k - 1
    if nu > k:
        return np.array([t[k], t[n]]), np.zeros((1, *c.shape[1:])), 0
    for p in range(k, k - nu, -1):
        den = t[p + 1 : -1] - t[1 : -p - 1]
        den = den.reshape((-1,) + (1,) * (c.ndim - 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(den > 0, p * (c[1:] - c[:-1]) / np.where(den > 0, den, 1.0), 0.0)
        t = t[1:-1]
    return t.copy(), c, k - nu


def _de_boor(t: np.ndarray, c: np.ndarray, k: int, x: np.ndarray) -> np.ndarray:
    """de Boor on flat ``x`` (float64), ``c`` of shape (n, d): the standard form of ERRATA 4."""
    i = find_interval(t, k, x)
    # d[:, r] = d_{i-k+r}; start from the coefficients c_{i-k..i}
    d = c[i[:, None] - k + np.arange(k + 1)[None, :]]  # (m, k+1, d)
    for r in range(1, k + 1):
        for jj in range(k, r - 1, -1):  # descending, in place
            j = i - k + jj
            alpha = ((x - t[j]) / (t[j + k + 1 - r] - t[j]))[:, None]
            d[:, jj] = (1.0 - alpha) * d[:, jj - 1] + alpha * d[:, jj]
    return d[:, k]


def bspline_evaluate(
    t: ArrayLike,
    c: ArrayLike,
    k: int,
    x: ArrayLike,
    nu: int = 0,
    extrapolate: bool = True,
) -> np.ndarray:
    """Evaluate a B-spline (or its ``nu``-th derivative) by de Boor's algorithm.

    Standard convention (scipy's): ``len(t) == n + k + 1``, ``c`` of shape ``(n, ...)``. For each
    point the interval ``t_i <= x < t_{i+1}`` (``k <= i <= n-1``, non-empty) is found, ``d_j = c_j``
    for ``j = i-k..i`` and for ``r = 1..k``, ``j = i..i-k+r`` (descending, in place)
    ``d_j = (1 - a) d_{j-1} + a d_j`` with ``a = (x - t_j) / (t_{j+k+1-r} - t_j)``; the value is
    ``d_i`` (ERRATA 4). Derivatives evaluate the spline of
    :func:`bspline_derivative_coefficients`, as scipy does.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Knots, non-decreasing.
    c : array_like, shape (n, ...)
        Coefficients; trailing axes are the value shape.
    k : int
        Degree, ``0 <= k <= MAX_DEGREE``.
    x : array_like
        Points, any shape, finite.
    nu : int
        Derivative order, ``>= 0``.
    extrapolate : bool
        Outside the base interval ``[t_k, t_n]``: extend the end pieces (True) or return NaN
        (False). ``x == t_n`` belongs to the last non-empty interval.

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``; float32 when ``x`` and ``c`` are float32, else float64
        (computed in float64 either way).
    """
    t, c, k = _check_spline(t, c, k)
    nu = check_int(nu, "nu", 0)
    x = as_real_array(x, "x")
    dt = result_dtype(x, c)
    n = t.size - k - 1
    lo, hi = t[k], t[n]
    vshape = c.shape[1:]
    flat = x.reshape(-1).astype(np.float64)
    td, cd, kd = bspline_derivative_coefficients(t, c, k, nu)
    c2 = cd.reshape(cd.shape[0], -1)
    if flat.size == 0 or c2.shape[1] == 0:
        out = np.zeros((flat.size, c2.shape[1]))
    else:
        out = _de_boor(td, c2, kd, flat)
    if not extrapolate:
        out[(flat < lo) | (flat > hi)] = np.nan
    return out.reshape(x.shape + vshape).astype(dt, copy=False)


def _check_farin(u: ArrayLike, D: int, name: str = "u") -> tuple[np.ndarray, int]:
    D = check_int(D, "D", 1, MAX_DEGREE)
    u = as_real_array(u, name, dtype=np.float64, ndim=1)
    if u.size < 2 * D:
        raise ValueError(
            f"Farin knots for degree D={D} need at least 2D = {2 * D} values "
            f"(L+2D-1 with L >= 1), got {u.size}"
        )
    return u, D


def farin_to_standard_knots(u: ArrayLike, D: int) -> np.ndarray:
    """Convert Farin's knot vector (ERRATA 2) to the standard convention.

    Farin's spline of degree ``D`` has ``L + D`` coefficients and ``L + 2D - 1`` knots
    ``u_0..u_{L+2D-2}``; the standard vector has ``L + 2D + 1`` knots: ``t_{j+1} = u_j`` plus one
    knot at each end. The two added knots never influence the spline (de Boor and the derivative
    formula only read ``t_1..t_{n+k-1}``), so any values ``t_0 <= u_0`` and ``t_{n+k} >= u_end``
    describe the same curve; this function chooses repeats of the end knots, ``t_0 = u_0`` and
    ``t_{n+k} = u_{L+2D-2}`` (a clamped Farin vector, ends of multiplicity ``D``, becomes the usual
    clamped vector with ends of multiplicity ``D + 1``).

    Parameters
    ----------
    u : array_like, shape (L + 2D - 1,)
        Farin's knots, non-decreasing, ``L >= 1``.
    D : int
        Degree, ``>= 1`` (Farin's degree-0 basis needs the dropped knots themselves).

    Returns
    -------
    ndarray, shape (L + 2D + 1,)
        Standard knots, float64, validated with ``check_knots``.
    """
    u, D = _check_farin(u, D)
    t = np.concatenate([u[:1], u, u[-1:]])
    return check_knots(t, D, name="farin_to_standard_knots(u)")


def standard_to_farin_knots(t: ArrayLike, k: int) -> np.ndarray:
    """Convert standard knots (``n + k + 1`` values) to Farin's (``n + k - 1``): drop both ends.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Standard knots (validated with ``check_knots``).
    k : int
        Degree, ``>= 1``.

    Returns
    -------
    ndarray, shape (n + k - 1,)
        ``t[1:-1]`` as float64.
    """
    k = check_int(k, "k", 1, MAX_DEGREE)
    t = check_knots(t, k)
    return t[1:-1].copy()


def de_boor_farin(u: ArrayLike, c: ArrayLike, D: int, x: ArrayLike) -> np.ndarray:
    """de Boor's algorithm in Farin's indexing (the cookbook's first form, corrected).

    With ``L + D`` coefficients and knots ``u_0..u_{L+2D-2}``: find ``i`` with
    ``u_i <= x < u_{i+1}`` and ``D-1 <= i <= L+D-2`` (non-empty; ``x`` at the right end and beyond
    uses the last piece, left of the domain the first); let ``r`` be the number of knots
    ``u_{i-r+1} = ... = u_i`` equal to ``x`` (at most ``D``); set ``d_j^0 = c_j`` for
    ``i-D+1 <= j <= i+1`` and for ``m = 1..D-r``, ``j = i-D+1+m..i+1``

        ``d_j^m = ((u_{j+D-m} - x) d_{j-1}^{m-1} + (x - u_{j-1}) d_j^{m-1})
        / (u_{j+D-m} - u_{j-1})``

    The value is ``d_{i+1-r}^{D-r}``: the cookbook's ``d_{i+1}^{D-r}`` is right only for
    ``r = 0``, and its multiplicity condition ``u_{i-r} = ... = u_i`` counts one knot too many.
    The denominators are never zero: ``j+D-m >= i+1`` and ``j-1 <= i``.

    Parameters
    ----------
    u : array_like, shape (L + 2D - 1,)
        Farin's knots.
    c : array_like, shape (L + D, ...)
        Coefficients.
    D : int
        Degree, ``>= 1``.
    x : array_like
        Points, any shape; extrapolated outside ``[u_{D-1}, u_{L+D-1}]``.

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``, float64.
    """
    u, D = _check_farin(u, D)
    c = as_real_array(c, "c", dtype=np.float64, min_ndim=1)
    if c.shape[0] != u.size - D + 1:
        raise ValueError(
            f"c must have len(u) - D + 1 = {u.size} - {D} + 1 = {u.size - D + 1} rows "
            f"(L + D coefficients for L + 2D - 1 knots), got shape {c.shape}"
        )
    check_knots(np.concatenate([u[:1], u, u[-1:]]), D, name="u (extended)")
    x = as_real_array(x, "x", dtype=np.float64)
    vshape = c.shape[1:]
    c2 = c.reshape(c.shape[0], -1)
    flat = x.reshape(-1)
    L = u.size - 2 * D + 1
    last = L + D - 2
    while u[last] == u[last + 1]:
        last -= 1
    first = D - 1
    while u[first] == u[first + 1]:  # the first non-empty interval, as find_interval
        first += 1
    i = np.clip(np.searchsorted(u, flat, side="right") - 1, first, last)
    out = np.empty((flat.size, c2.shape[1]))
    for s in range(flat.size):  # written for clarity: one point at a time
        xs, ii = flat[s], int(i[s])
        r = 0
        while r < D and ii - r >= 0 and u[ii - r] == xs:
            r += 1
        d = {j: c2[j].copy() for j in range(ii - D + 1, ii + 2)}
        for m in range(1, D - r + 1):
            new = {}
            for j in range(ii - D + 1 + m, ii + 2):
                hi_, lo_ = u[j + D - m], u[j - 1]
                new[j] = ((hi_ - xs) * d[j - 1] + (xs - lo_) * d[j]) / (hi_ - lo_)
            d = new
        out[s] = d[ii + 1 - r]
    return out.reshape(x.shape + vshape)


def uniform_cubic_basis(s: ArrayLike) -> np.ndarray:
    """The uniform cubic B-spline ``N(s)`` with knots ``0, 1, 2, 3, 4`` (ERRATA 5 pieces).

    ``s^3/6`` on [0,1); ``(-3(s-1)^3 + 3(s-1)^2 + 3(s-1) + 1)/6`` on [1,2);
    ``(3(s-2)^3 - 6(s-2)^2 + 4)/6`` on [2,3); ``(4-s)^3/6`` on [3,4); 0 elsewhere. For knots
    ``t_j = j``, ``N_{j,3}(x) = N(x - j)``.

    Parameters
    ----------
    s : array_like
        Local parameter ``x - j``, any shape.

    Returns
    -------
    ndarray
        Same shape, float64.
    """
    s = as_real_array(s, "s", dtype=np.float64)
    a, b, c = s - 1, s - 2, 4 - s
    return np.select(
        [(s >= 0) & (s < 1), (s >= 1) & (s < 2), (s >= 2) & (s < 3), (s >= 3) & (s < 4)],
        [s**3 / 6, (-3 * a**3 + 3 * a**2 + 3 * a + 1) / 6, (3 * b**3 - 6 * b**2 + 4) / 6, c**3 / 6],
        0.0,
    )


def uniform_cubic_evaluate(c: ArrayLike, x: ArrayLike) -> np.ndarray:
    """Cubic spline with knots ``t_j = j`` (``j = 0..n+3``) by the closed form.

    ``P(x) = sum_j c_j N(x - j)`` over the four ``j = i-3..i`` with ``i = floor(x)`` clipped to the
    base interval ``[3, n]`` (``x = n`` uses the last piece). Only valid on ``[3, n]``: outside, the
    closed-form pieces are not the polynomial continuation (use :func:`bspline_evaluate`).

    Parameters
    ----------
    c : array_like, shape (n, ...)
        Coefficients, ``n >= 4``.
    x : array_like
        Points in ``[3, n]``, any shape.

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``, float64.
    """
    c = as_real_array(c, "c", dtype=np.float64, min_ndim=1)
    n = c.shape[0]
    if n < 4:
        raise ValueError(f"c must have at least 4 rows for a cubic spline, got shape {c.shape}")
    x = as_real_array(x, "x", dtype=np.float64)
    if x.size and (x.min() < 3 or x.max() > n):
        raise ValueError(
            f"x must lie in the base interval [3, {n}], got values in [{x.min()}, {x.max()}]"
        )
    flat = x.reshape(-1)
    i = np.clip(np.floor(flat).astype(np.int64), 3, n - 1)
    c2 = c.reshape(n, -1)
    out = np.zeros((flat.size, c2.shape[1]))
    for q in range(4):
        j = i - 3 + q
        out += uniform_cubic_basis(flat - j)[:, None] * c2[j]
    return out.reshape(x.shape + c.shape[1:])
