"""B-splines in the standard knot convention (pure numpy reference).

A spline of degree ``k`` with ``n`` coefficients has ``n + k + 1`` knots ``t``; the basis function
``N_{j,0}`` is 1 on ``[t_j, t_{j+1})`` (the last non-empty interval is closed on the right) and the
base interval is ``[t_k, t_n]``. This is scipy's convention; see ERRATA 2 and 3 for how it relates
to the cookbook's (Farin's) indexing.

Rational splines (NURBS) carry positive weights ``w``: ``C(x) = sum w_j c_j N_j / sum w_j N_j``,
evaluated in homogeneous form (the spline of the rows ``(w_j c_j, w_j)``, then one division),
derivatives by the quotient (generalised Leibniz) rule, :func:`rational_quotient_rule`.
``extrapolate='periodic'`` maps ``x`` to ``t_k + (x - t_k) % (t_n - t_k)`` first, as
:class:`scipy.interpolate.BSpline` does (:func:`periodic_points`).
"""

from __future__ import annotations

from bisect import bisect_right
from math import comb
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_real_array, check_int, check_knots, result_dtype

__all__ = [
    "bspline_antiderivative_coefficients",
    "bspline_basis",
    "bspline_derivative_coefficients",
    "bspline_evaluate",
    "bspline_insert_knot",
    "bspline_integrate",
    "check_extrapolate",
    "check_weights",
    "cox_de_boor",
    "de_boor_farin",
    "farin_to_standard_knots",
    "find_interval",
    "homogeneous_rows",
    "periodic_points",
    "rational_quotient_rule",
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


def check_extrapolate(extrapolate: Any) -> bool | str:
    """Validate ``extrapolate=``: True, False or ``"periodic"`` (returned as bool or the string).

    Another string raises ValueError, anything else that is not a bool TypeError (the rule
    and message of every ``extrapolate=`` in clinterp: BSpline, design_matrix,
    PiecewiseBezier).
    """
    if isinstance(extrapolate, str):
        if extrapolate == "periodic":
            return "periodic"
        raise ValueError(f"extrapolate must be True, False or 'periodic', got {extrapolate!r}")
    if not isinstance(extrapolate, (bool, np.bool_)):
        raise TypeError(
            "extrapolate must be True, False or 'periodic', got "
            f"{extrapolate!r} ({type(extrapolate).__name__})"
        )
    return bool(extrapolate)


def check_weights(w: ArrayLike, n: int) -> np.ndarray:
    """Validate NURBS weights: shape ``(n,)``, finite, ``> 0``; returned as float64."""
    w = as_real_array(w, "w", dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"w must have shape (n,) = ({n},) (one weight per coefficient), "
                         f"got shape {w.shape}")
    if not (w > 0).all():
        j = int(np.argmax(~(w > 0)))
        raise ValueError(f"weights w must be > 0, got w[{j}]={w[j]}")
    return w


def homogeneous_rows(c: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The rows ``(w_j c_j, w_j)`` of a rational spline's evaluation, ``c`` of shape (n, d).

    The weights are first scaled by the power of two ``2**-e`` that centres their binary
    exponents on 0 (``e`` the mean of the exponents of ``min w`` and ``max w``): a common
    factor of the weights does not change the curve or its derivatives, the scaling is exact
    in float64 (so the float64 results keep their bits wherever nothing under- or overflows),
    and weights beyond the float32 range (all near 1e-50, or 1e40) then fit float32.

    Parameters
    ----------
    c : ndarray, shape (n, d)
        Coefficients, float64.
    w : ndarray, shape (n,)
        Validated weights (float64, ``> 0``).

    Returns
    -------
    ndarray, shape (n, d + 1)
        float64.
    """
    e = (int(np.frexp(w.max())[1]) + int(np.frexp(w.min())[1])) // 2
    ws = np.ldexp(w, -e)
    return np.concatenate([c * ws[:, None], ws[:, None]], axis=1)


def periodic_points(t: np.ndarray, k: int, x: np.ndarray) -> np.ndarray:
    """scipy's periodic map ``t_k + (x - t_k) % (t_n - t_k)`` (float64, numpy's remainder)."""
    n = t.size - k - 1
    x = np.asarray(x, dtype=np.float64)
    return t[k] + (x - t[k]) % (t[n] - t[k])


def rational_quotient_rule(a: list[np.ndarray], w: list[np.ndarray]) -> np.ndarray:
    """``nu``-th derivative of ``C = A / W`` from ``A^(i)``, ``W^(i)``, ``i = 0..nu``.

    The generalised Leibniz rule ``A^(nu) = sum_i binom(nu, i) W^(i) C^(nu - i)`` solved for
    ``C^(nu)``: ``C^(j) = (A^(j) - sum_{i=1..j} binom(j, i) W^(i) C^(j-i)) / W`` for
    ``j = 0..nu`` in turn.

    Parameters
    ----------
    a : list of ndarray, each shape (m, d)
        Derivatives 0..nu of the homogeneous numerator ``A = sum w_j c_j N_j``.
    w : list of ndarray, each shape (m,)
        Derivatives 0..nu of the weight function ``W = sum w_j N_j``.

    Returns
    -------
    ndarray, shape (m, d)
        ``C^(nu)``, float64.
    """
    if len(a) != len(w) or not a:
        raise ValueError(f"need as many derivatives of A as of W (>= 1), got {len(a)} and "
                         f"{len(w)}")
    w0 = np.asarray(w[0], dtype=np.float64)[:, None]
    cs: list[np.ndarray] = []
    for j in range(len(a)):
        acc = np.asarray(a[j], dtype=np.float64).copy()
        for i in range(1, j + 1):
            acc -= comb(j, i) * np.asarray(w[i], dtype=np.float64)[:, None] * cs[j - i]
        cs.append(acc / w0)
    return cs[-1]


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
    extrapolate: bool | str = True,
    *,
    w: ArrayLike | None = None,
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
    extrapolate : bool or "periodic"
        Outside the base interval ``[t_k, t_n]``: extend the end pieces (True), return NaN
        (False), or map ``x`` into it periodically first (``"periodic"``, scipy's rule
        ``t_k + (x - t_k) % (t_n - t_k)``; the mapped point is then evaluated, never NaN).
        ``x == t_n`` belongs to the last non-empty interval.
    w : array_like, shape (n,), optional
        Weights of a rational spline (NURBS), finite and ``> 0``: the value is
        ``sum w_j c_j N_j / sum w_j N_j``, its derivatives by :func:`rational_quotient_rule`
        from the derivatives of the homogeneous spline with rows ``(w_j c_j, w_j)``.

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``; float32 when ``x`` and ``c`` are float32, else float64
        (computed in float64 either way).
    """
    t, c, k = _check_spline(t, c, k)
    nu = check_int(nu, "nu", 0)
    extrapolate = check_extrapolate(extrapolate)
    n = t.size - k - 1
    if w is not None:
        w = check_weights(w, n)
    x = as_real_array(x, "x")
    dt = result_dtype(x, c)
    lo, hi = t[k], t[n]
    vshape = c.shape[1:]
    flat = x.reshape(-1).astype(np.float64)
    if extrapolate == "periodic":
        flat = periodic_points(t, k, flat)
    c2 = c.reshape(n, -1).astype(np.float64)
    if flat.size == 0 or c2.shape[1] == 0:
        out = np.zeros((flat.size, c2.shape[1]))
    elif w is None:
        td, cd, kd = bspline_derivative_coefficients(t, c2, k, nu)
        out = _de_boor(td, cd, kd, flat)
    else:
        ch = homogeneous_rows(c2, w)
        hs = []
        for j in range(nu + 1):
            td, cd, kd = bspline_derivative_coefficients(t, ch, k, j)
            hs.append(_de_boor(td, cd, kd, flat))
        out = rational_quotient_rule([h[:, :-1] for h in hs], [h[:, -1] for h in hs])
    if extrapolate is False:
        out[(flat < lo) | (flat > hi)] = np.nan
    return out.reshape(x.shape + vshape).astype(dt, copy=False)


def bspline_antiderivative_coefficients(
    t: ArrayLike, c: ArrayLike, k: int, nu: int = 1
) -> tuple[np.ndarray, np.ndarray, int]:
    """Knots, coefficients and degree of the ``nu``-th antiderivative (0 at ``t[0]``).

    Applies ``nu`` times: knots ``(t_0, t, t_end)``, degree ``p + 1`` and coefficients
    ``C_0 = 0``, ``C_{j+1} = C_j + c_j (t_{j+p+1} - t_j) / (p + 1)`` (the integral of ``N_{j,p}``
    over its support is ``(t_{j+p+1} - t_j) / (p + 1)``), ``n + 1`` of them. The base interval
    is unchanged; outside it the end pieces are the antiderivatives of the original's end pieces.
    This is :func:`scipy.interpolate.splantider` (scipy pads ``c`` to ``len(t)`` rows; these
    are its first ``n + 1``).

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Knots (a derivative's knots, with multiplicity ``k + 2``, are accepted too).
    c : array_like, shape (n, ...)
        Coefficients.
    k : int
        Degree.
    nu : int
        Order, ``>= 0`` with ``k + nu <= MAX_DEGREE``.

    Returns
    -------
    t_nu : ndarray, shape (n + k + 1 + 2 nu,)
        Knots, float64.
    c_nu : ndarray, shape (n + nu, ...)
        Coefficients, float64.
    k_nu : int
        ``k + nu``.
    """
    k = check_int(k, "k", 0, MAX_DEGREE)
    nu = check_int(nu, "nu", 0, MAX_DEGREE - k)
    t = as_real_array(t, "t", dtype=np.float64, ndim=1)
    c = as_real_array(c, "c", dtype=np.float64, min_ndim=1)
    if c.shape[0] != t.size - k - 1:
        raise ValueError(
            f"c must have len(t) - k - 1 = {t.size} - {k} - 1 = {t.size - k - 1} rows, "
            f"got shape {c.shape}"
        )
    for _ in range(nu):
        dt = (t[k + 1 :] - t[: -k - 1]).reshape((-1,) + (1,) * (c.ndim - 1))
        c = np.concatenate([np.zeros((1, *c.shape[1:])), np.cumsum(c * dt, axis=0) / (k + 1)])
        t = np.concatenate([t[:1], t, t[-1:]])
        k += 1
    return t.copy(), c, k


def bspline_integrate(
    t: ArrayLike, c: ArrayLike, k: int, a: float, b: float, extrapolate: bool | str = True
) -> np.ndarray:
    """Definite integral of a spline from ``a`` to ``b`` (scipy's ``BSpline.integrate`` rules).

    ``extrapolate=True``: the integral of the extended end pieces too; False: over the
    intersection of ``[min(a, b), max(a, b)]`` with the base interval (0 when it is empty;
    scipy returns NaN there for vector-valued ``c``); ``"periodic"``: whole periods plus the
    remainder mapped into the base interval. ``b < a`` changes the sign. Computed in float64
    from the antiderivative :func:`bspline_antiderivative_coefficients`.

    Parameters
    ----------
    t, c, k
        The spline (as for :func:`bspline_evaluate`).
    a, b : float
        Limits, finite.
    extrapolate : bool or "periodic"
        The rule above.

    Returns
    -------
    ndarray
        Shape ``c.shape[1:]`` (0-d for scalar ``c``), float32 if ``c`` is float32, else float64.
    """
    t, c, k = _check_spline(t, c, k)
    extrapolate = check_extrapolate(extrapolate)
    a = _check_limit(a, "a")
    b = _check_limit(b, "b")
    return _integrate(t, c, k, a, b, extrapolate)


def _check_limit(v: Any, name: str) -> float:
    arr = as_real_array(v, name, dtype=np.float64)
    if arr.shape != ():
        raise ValueError(f"{name} must be a scalar, got shape {arr.shape}")
    return float(arr)


def _integrate(
    t: np.ndarray,
    c: np.ndarray,
    k: int,
    a: float,
    b: float,
    extrapolate: bool | str,
    anti: tuple[np.ndarray, np.ndarray, int] | None = None,
) -> np.ndarray:
    """:func:`bspline_integrate` on validated arguments (also for derivative objects);
    ``anti``: the antiderivative of ``(t, c.reshape(n, -1), k)`` if already known."""
    dt = result_dtype(c)
    vshape = c.shape[1:]
    n = t.size - k - 1
    if anti is None:
        anti = bspline_antiderivative_coefficients(t, c.reshape(c.shape[0], -1), k, 1)
    ta, ca, ka = anti

    first, last = ka, ta.size - ka - 2
    while ta[first] == ta[first + 1]:
        first += 1
    while ta[last] == ta[last + 1]:
        last -= 1
    tl = ta.tolist()

    def prim(*xs: float) -> np.ndarray:
        # a few points: the k+1 basis values by de Boor's BSPLVB triangle in Python floats
        # (a numpy de Boor costs ~100 us in call overhead here), then one product with c
        rows = []
        for xv in xs:
            i = min(max(bisect_right(tl, xv) - 1, first), last)
            b = [1.0]
            for j in range(1, ka + 1):
                saved = 0.0
                nb = []
                for r in range(j):
                    right, left = tl[i + r + 1] - xv, xv - tl[i + r + 1 - j]
                    temp = b[r] / (right + left)
                    nb.append(saved + right * temp)
                    saved = left * temp
                nb.append(saved)
                b = nb
            rows.append(np.asarray(b) @ ca[i - ka : i + 1])
        return np.asarray(rows)

    sign = 1.0
    if b < a:
        a, b, sign = b, a, -1.0
    ts, te = float(t[k]), float(t[n])
    if extrapolate == "periodic":
        period = te - ts
        n_periods, left = divmod(b - a, period)
        v = prim(ts, te)
        total = (v[1] - v[0]) * n_periods if n_periods > 0 else np.zeros(ca.shape[1])
        a = ts + (a - ts) % period
        b = a + left
        if b <= te:
            v = prim(a, b)
            total = total + (v[1] - v[0])
        else:
            v = prim(a, te, ts, ts + b - te)
            total = total + (v[1] - v[0]) + (v[3] - v[2])
    else:
        if not extrapolate:
            a, b = max(a, ts), min(b, te)
        if a >= b:
            total = np.zeros(ca.shape[1])
        else:
            v = prim(a, b)
            total = v[1] - v[0]
    return (sign * total).reshape(vshape).astype(dt)


def bspline_insert_knot(
    t: ArrayLike,
    c: ArrayLike,
    k: int,
    x: float,
    m: int = 1,
    periodic: bool = False,
    *,
    w: ArrayLike | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Insert the knot ``x`` ``m`` times (Boehm's algorithm); the spline is unchanged.

    One insertion: with ``t_l <= x < t_{l+1}`` the interval of ``x`` (:func:`find_interval`;
    ``x = t_n`` uses the last non-empty interval), the new knots are
    ``t_0..t_l, x, t_{l+1}..``, the new coefficients ``c_j`` for ``j <= l - k``,
    ``(1 - a_j) c_{j-1} + a_j c_j`` with ``a_j = (x - t_j) / (t_{j+k} - t_j)`` for
    ``l - k < j <= l``, and ``c_{j-1}`` for ``j > l``. A rational spline is refined in
    homogeneous space (rows ``(w_j c_j, w_j)``), so its new weights are the refined ``w``.
    ``periodic=True`` keeps FITPACK's periodic boundary conditions (``t`` and ``c`` at each end
    repeat the other end shifted by the period), as ``scipy.interpolate.BSpline.insert_knot``
    does for ``extrapolate='periodic'``.

    Parameters
    ----------
    t, c, k
        The spline.
    x : float
        The new knot, ``t_k <= x <= t_n``.
    m : int
        How many times, ``>= 1``; the multiplicity of ``x`` must stay ``<= k + 1``.
    periodic : bool
        Keep the periodic boundary conditions.
    w : array_like, shape (n,), optional
        Weights of a rational spline.

    Returns
    -------
    t_new : ndarray, shape (n + k + 1 + m,)
        Knots, float64.
    c_new : ndarray, shape (n + m, ...)
        Coefficients, float64.
    w_new : ndarray or None
        The refined weights (None for a non-rational spline).
    """
    t, c, k = _check_spline(t, c, k)
    n = t.size - k - 1
    if w is not None:
        w = check_weights(w, n)
    xv = _check_limit(x, "x")
    m = check_int(m, "m", 1)
    lo, hi = t[k], t[n]
    if not lo <= xv <= hi:
        raise ValueError(f"cannot insert a knot at x={xv}: outside the base interval "
                         f"[t[k], t[n]] = [{lo}, {hi}]")
    mult = int(np.count_nonzero(t == xv))
    if mult + m > k + 1:
        raise ValueError(
            f"inserting x={xv} m={m} times gives it multiplicity {mult + m}, above k+1 = {k + 1} "
            f"(it has {mult} already)"
        )
    vshape = c.shape[1:]
    cc = c.reshape(n, -1).astype(np.float64)
    if w is not None:
        cc = np.concatenate([cc * w[:, None], w[:, None]], axis=1)
    tt = t.copy()
    for _ in range(m):
        tt, cc = _insert_once(tt, cc, k, xv, periodic)
    if w is None:
        return tt, cc.reshape((cc.shape[0], *vshape)), None
    wn = cc[:, -1].copy()
    return tt, (cc[:, :-1] / wn[:, None]).reshape((cc.shape[0], *vshape)), wn


def _insert_once(
    t: np.ndarray, c: np.ndarray, k: int, x: float, periodic: bool
) -> tuple[np.ndarray, np.ndarray]:
    """One Boehm insertion on ``c`` of shape (n, d) (see :func:`bspline_insert_knot`)."""
    n = t.size - k - 1
    l = int(find_interval(t, k, np.array([x]))[0])  # noqa: E741
    if periodic and l + 1 <= 2 * k and l + 1 >= t.size - 2 * k:
        # FITPACK's condition: k interior knots on one side of x to copy the boundary from
        raise ValueError(
            f"cannot insert x={x} into this periodic spline: it needs at least k={k} interior "
            "knots t[j] with t[k+1] < t[j] <= x or with x <= t[j] < t[n-k]"
        )
    tn = np.concatenate([t[: l + 1], [x], t[l + 1 :]])
    cn = np.empty((n + 1, c.shape[1]))
    cn[: l - k + 1] = c[: l - k + 1]
    cn[l + 1 :] = c[l:]
    for j in range(l - k + 1, l + 1):
        a = (x - t[j]) / (t[j + k] - t[j])
        cn[j] = (1.0 - a) * c[j - 1] + a * c[j]
    if periodic:
        size = tn.size
        nk = size - k - 1
        n2k = size - 2 * k - 1
        per = tn[nk] - tn[k]
        if l >= nk - k:  # the right end changed: copy it to the left boundary
            tn[:k] = tn[nk - k : nk] - per
            cn[:k] = cn[n2k : n2k + k]
        if l <= 2 * k - 1:  # the left end changed: copy it to the right boundary
            tn[size - k :] = tn[k + 1 : 2 * k + 1] + per
            cn[n2k : n2k + k] = cn[:k]
    return tn, cn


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
