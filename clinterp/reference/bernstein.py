"""Bernstein polynomials and Bezier curves (pure numpy reference).

``B_{N,k}(v) = binom(N, k) (1 - v)^(N-k) v^k``, ``k = 0..N``; the barycentric (homogeneous) form is
``B_{N,k}(u, v) = binom(N, k) u^(N-k) v^k``. A Bezier curve of degree ``N`` with control points
``c_0..c_N`` is ``P(v) = sum_k c_k B_{N,k}(v)``; de Casteljau's algorithm evaluates it by repeated
linear interpolation, ``b_j <- (1 - v) b_j + v b_{j+1}``.

Every function here is vectorised over points and over the value shape of the coefficients:
coefficient arrays have shape ``(N + 1, *value_shape)`` and results are shaped
``x.shape + value_shape``, like :class:`scipy.interpolate.BPoly`.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_real_array, check_int, result_dtype

__all__ = [
    "bernstein_basis",
    "bernstein_basis_uv",
    "bernstein_evaluate",
    "bernstein_product",
    "bernstein_to_power",
    "bezier_antiderivative_coefficients",
    "bezier_derivative_coefficients",
    "bezier_evaluate",
    "bezier_integrate",
    "bezier_split",
    "de_casteljau",
    "degree_elevate",
    "power_to_bernstein",
    "rational_bezier_evaluate",
    "rational_from_homogeneous",
    "rational_to_homogeneous",
]

#: points evaluated at once by :func:`de_casteljau` (bounds its temporary memory)
_BLOCK = 1 << 16


def bernstein_basis(degree: int, v: ArrayLike, nu: int = 0) -> np.ndarray:
    """All Bernstein basis polynomials of ``degree`` (or their ``nu``-th derivative) at ``v``.

    Computed by the triangular recurrence ``B_{j,k} = (1-v) B_{j-1,k} + v B_{j-1,k-1}``, which is
    stable on [0, 1] (no binomials, no powers).

    Parameters
    ----------
    degree : int
        Polynomial degree N >= 0.
    v : array_like
        Parameter values, any shape.
    nu : int
        Derivative order >= 0.

    Returns
    -------
    ndarray
        Shape ``v.shape + (degree + 1,)``; float32 for float32 input, else float64.
    """
    n = check_int(degree, "degree", 0)
    nu = check_int(nu, "nu", 0)
    v = as_real_array(v, "v")
    out = np.zeros((*v.shape, n + 1), dtype=v.dtype)
    if nu > n:
        return out
    m = n - nu
    out[..., 0] = 1
    u = 1 - v
    for j in range(1, m + 1):
        # update in place from the top so each B_{j-1,k-1} is read before it is overwritten
        out[..., j] = v * out[..., j - 1]
        for k in range(j - 1, 0, -1):
            out[..., k] = u * out[..., k] + v * out[..., k - 1]
        out[..., 0] = u * out[..., 0]
    # derivative: d/dv B_{p,k} = p (B_{p-1,k-1} - B_{p-1,k}), applied nu times
    for p in range(m + 1, n + 1):
        prev = out[..., :p].copy()
        out[..., p] = p * prev[..., p - 1]
        out[..., 1:p] = p * (prev[..., : p - 1] - prev[..., 1:p])
        out[..., 0] = -p * prev[..., 0]
    return out


def bernstein_basis_uv(degree: int, u: ArrayLike, v: ArrayLike) -> np.ndarray:
    """Barycentric Bernstein basis ``B_{N,k}(u, v) = binom(N, k) u^(N-k) v^k``, ``k = 0..N``.

    Computed by the recurrence ``B_{j,k} = u B_{j-1,k} + v B_{j-1,k-1}`` (no binomials, no
    powers).

    Parameters
    ----------
    degree : int
        Polynomial degree N >= 0.
    u, v : array_like
        Barycentric coordinates, broadcast against each other. The usual case is ``u + v = 1``,
        a promise the caller makes; it is not checked. Otherwise the result is the homogeneous
        form itself: it still equals ``binom(N, k) u^(N-k) v^k`` exactly in exact arithmetic, the
        basis then sums to ``(u + v)^N`` instead of 1, and it coincides with the one-parameter
        basis :func:`bernstein_basis` only when ``u = 1 - v``.

    Returns
    -------
    ndarray
        Shape ``broadcast(u, v).shape + (degree + 1,)``; float32 when both are float32, else
        float64.

    Raises
    ------
    ValueError
        If ``u`` and ``v`` do not broadcast, or hold NaN/infinity.
    """
    n = check_int(degree, "degree", 0)
    u = as_real_array(u, "u")
    v = as_real_array(v, "v")
    dt = result_dtype(u, v)
    try:
        u, v = np.broadcast_arrays(u.astype(dt, copy=False), v.astype(dt, copy=False))
    except ValueError:
        raise ValueError(
            f"Shapes of u {u.shape} and v {v.shape} do not broadcast together"
        ) from None
    out = np.zeros((*u.shape, n + 1), dtype=dt)
    out[..., 0] = 1
    for j in range(1, n + 1):
        out[..., j] = v * out[..., j - 1]
        for k in range(j - 1, 0, -1):
            out[..., k] = u * out[..., k] + v * out[..., k - 1]
        out[..., 0] = u * out[..., 0]
    return out


def _coefficients(c: ArrayLike, name: str = "c") -> np.ndarray:
    """Validate a coefficient array of shape ``(N + 1, *value_shape)``."""
    c = as_real_array(c, name, min_ndim=1)
    if c.shape[0] < 1:
        raise ValueError(
            f"{name} must have shape (degree + 1, ...) with at least one coefficient, "
            f"got shape {c.shape}"
        )
    return c


def bernstein_evaluate(c: ArrayLike, v: ArrayLike) -> np.ndarray:
    """Evaluate ``sum_k c_k B_{N,k}(v)`` as an explicit sum over the basis.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Coefficients (control points); trailing axes form the value shape.
    v : array_like
        Parameter values, any shape. Values outside [0, 1] evaluate the polynomial.

    Returns
    -------
    ndarray
        Shape ``v.shape + c.shape[1:]``, dtype ``result_dtype(v, c)``.
    """
    c = _coefficients(c)
    v = as_real_array(v, "v")
    dt = result_dtype(v, c)
    basis = bernstein_basis(c.shape[0] - 1, v.astype(dt, copy=False))
    return np.tensordot(basis, c.astype(dt, copy=False), axes=([-1], [0]))


def _conversion_matrix(n: int, to_power: bool, exact: bool) -> np.ndarray:
    """Lower-triangular matrix M with ``a = M c`` (to power) or ``c = M a`` (to Bernstein)."""
    m = np.zeros((n + 1, n + 1), dtype=object if exact else np.float64)
    for j in range(n + 1):
        for k in range(j + 1):
            if to_power:
                # coefficient of v^j in B_{n,k}(v): binom(n, j) binom(j, k) (-1)^(j-k)
                val: int | Fraction = (-1) ** (j - k) * math.comb(n, j) * math.comb(j, k)
            else:
                # v^k = sum_{j>=k} binom(j, k) / binom(n, k) B_{n,j}(v), so c_j gets a_k times it
                val = Fraction(math.comb(j, k), math.comb(n, k))
            m[j, k] = val if exact else float(val)
    return m


def _convert(c: ArrayLike, to_power: bool, name: str) -> np.ndarray:
    arr = np.asarray(c)
    exact = arr.dtype == object
    if exact:
        if arr.ndim < 1 or arr.shape[0] < 1:
            raise ValueError(
                f"{name} must have shape (degree + 1, ...) with at least one coefficient, "
                f"got shape {arr.shape}"
            )
        for val in arr.flat:
            if not isinstance(val, (int, Fraction)) or isinstance(val, bool):
                raise TypeError(
                    f"an object-dtype {name} must hold int or fractions.Fraction values, "
                    f"got {type(val).__name__}"
                )
    else:
        arr = _coefficients(arr, name).astype(np.float64, copy=False)
    n = arr.shape[0] - 1
    m = _conversion_matrix(n, to_power, exact)
    out = np.tensordot(m, arr, axes=([1], [0]))
    if exact:
        out = np.asarray(out, dtype=object)
    return out


def bernstein_to_power(c: ArrayLike) -> np.ndarray:
    """Power-basis coefficients ``a`` with ``sum_j a_j v^j == sum_k c_k B_{N,k}(v)``.

    ``a_j = binom(N, j) sum_{k<=j} (-1)^(j-k) binom(j, k) c_k``.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Bernstein coefficients. A float array is converted in float64; an ``object`` array of
        ``int``/:class:`fractions.Fraction` is converted exactly (the result is then an object
        array of Fractions and ints).

    Returns
    -------
    ndarray
        Shape ``c.shape``.

    Notes
    -----
    The conversion is ill conditioned: the matrix entries reach about ``3^N`` in magnitude with
    alternating signs, so in floating point the power coefficients of a degree-``N`` polynomial
    carry absolute errors of roughly ``3^N eps max|c|`` (about 1e-6 relative at ``N = 20`` in
    float64). The power form itself is also much less stable to evaluate on [0, 1] than the
    Bernstein form. Use object arrays for exact results at high degree.
    """
    return _convert(c, True, "c")


def power_to_bernstein(a: ArrayLike) -> np.ndarray:
    """Bernstein coefficients ``c`` with ``sum_k c_k B_{N,k}(v) == sum_j a_j v^j``.

    ``c_k = sum_{j<=k} binom(k, j) / binom(N, j) a_j``.

    Parameters
    ----------
    a : array_like, shape (N + 1, ...)
        Power-basis coefficients (``a_j`` multiplies ``v^j``). Float arrays are converted in
        float64; an ``object`` array of ``int``/:class:`fractions.Fraction` exactly.

    Returns
    -------
    ndarray
        Shape ``a.shape``.

    Notes
    -----
    This direction has non-negative weights ``binom(k, j) / binom(N, j) <= 1`` and is well
    conditioned for a single coefficient; the inverse map (:func:`bernstein_to_power`) is the one
    that amplifies errors.
    """
    return _convert(a, False, "a")


def _points(c: np.ndarray, x: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.dtype]:
    x = as_real_array(x, "x")
    dt = result_dtype(x, c)
    return c.astype(dt, copy=False), x.astype(dt, copy=False), dt


def de_casteljau(c: ArrayLike, x: ArrayLike) -> np.ndarray:
    """Evaluate the Bezier polynomial with control points ``c`` at ``x`` by de Casteljau.

    The iterative form: ``b_j <- c_j``; for ``k = 1..N``, for ``j = 0..N-k``:
    ``b_j <- (1 - x) b_j + x b_{j+1}``; the value is ``b_0``.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points; trailing axes form the value shape.
    x : array_like
        Parameter values, any shape. The domain is [0, 1], where every step is a convex
        combination; values outside it evaluate the same polynomial (extrapolation), with
        errors that grow like ``(|x| + |1 - x|)^N``.

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``, dtype ``result_dtype(x, c)``.
    """
    c = _coefficients(c)
    c, x, dt = _points(c, x)
    vshape = c.shape[1:]
    n = c.shape[0] - 1
    flat = x.reshape(-1)
    cf = c.reshape(n + 1, 1, -1)
    out = np.empty((flat.size, cf.shape[2]), dtype=dt)
    for start in range(0, flat.size, _BLOCK):
        v = flat[start : start + _BLOCK, None]
        u = 1 - v
        b = np.repeat(cf, v.shape[0], axis=1)  # (N+1, m, D)
        for k in range(1, n + 1):
            for j in range(n - k + 1):
                b[j] = u * b[j] + v * b[j + 1]
        out[start : start + v.shape[0]] = b[0]
    return out.reshape(x.shape + vshape)


def bezier_derivative_coefficients(c: ArrayLike, nu: int = 1) -> np.ndarray:
    """Control points of the ``nu``-th derivative (the hodograph) of a Bezier polynomial.

    One differentiation maps degree ``N`` to ``N - 1`` with ``d_k = N (c_{k+1} - c_k)``.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points.
    nu : int
        Derivative order >= 0.

    Returns
    -------
    ndarray
        Shape ``(N - nu + 1, *c.shape[1:])``; for ``nu > N`` the zero polynomial of degree 0,
        shape ``(1, *c.shape[1:])``. float32 stays float32, anything else becomes float64.
    """
    c = _coefficients(c)
    nu = check_int(nu, "nu", 0)
    d = c.copy()
    for _ in range(nu):
        m = d.shape[0] - 1
        if m == 0:
            return np.zeros((1, *c.shape[1:]), dtype=c.dtype)
        d = m * (d[1:] - d[:-1])
    return d


def bezier_evaluate(c: ArrayLike, x: ArrayLike, nu: int = 0) -> np.ndarray:
    """Value (``nu = 0``) or ``nu``-th derivative of the Bezier polynomial at ``x``.

    The derivative is the de Casteljau evaluation of the hodograph control points
    (:func:`bezier_derivative_coefficients`), formed in float64 and rounded once to the result
    dtype.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points; trailing axes form the value shape.
    x : array_like
        Parameter values, any shape (outside [0, 1]: the polynomial is extrapolated).
    nu : int
        Derivative order >= 0 (zero for ``nu > N``).

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``, dtype ``result_dtype(x, c)``.
    """
    c = _coefficients(c)
    nu = check_int(nu, "nu", 0)
    x = as_real_array(x, "x")
    dt = result_dtype(x, c)
    d = bezier_derivative_coefficients(c.astype(np.float64), nu).astype(dt)
    return de_casteljau(d, x.astype(dt, copy=False))


def bezier_split(c: ArrayLike, s: float) -> tuple[np.ndarray, np.ndarray]:
    """Subdivide a Bezier polynomial at parameter ``s`` (de Casteljau subdivision).

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points.
    s : float
        Split parameter, usually in (0, 1).

    Returns
    -------
    left, right : ndarray
        Control points, each of shape ``c.shape``, such that ``P(s t) = left(t)`` and
        ``P(s + (1 - s) t) = right(t)`` for every ``t``.
    """
    c = _coefficients(c)
    s_arr = as_real_array(s, "s", ndim=0)
    dt = result_dtype(c, s_arr)
    sv = s_arr.astype(dt)[()]
    b = c.astype(dt, copy=True)
    n = b.shape[0] - 1
    left = np.empty_like(b)
    right = np.empty_like(b)
    left[0], right[n] = b[0], b[n]
    for k in range(1, n + 1):
        b[: n - k + 1] = (1 - sv) * b[: n - k + 1] + sv * b[1 : n - k + 2]
        left[k] = b[0]
        right[n - k] = b[n - k]
    return left, right


def degree_elevate(c: ArrayLike) -> np.ndarray:
    """Control points of the same polynomial written with degree ``N + 1``.

    ``e_i = i / (N + 1) c_{i-1} + (1 - i / (N + 1)) c_i`` for ``i = 0..N+1``.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points.

    Returns
    -------
    ndarray
        Shape ``(N + 2, *c.shape[1:])``.
    """
    c = _coefficients(c)
    n = c.shape[0] - 1
    shape = (n + 2,) + (1,) * (c.ndim - 1)
    a = (np.arange(n + 2, dtype=np.float64) / (n + 1)).reshape(shape).astype(c.dtype)
    out = np.zeros((n + 2, *c.shape[1:]), dtype=c.dtype)
    out[1:] += a[1:] * c
    out[:-1] += (1 - a[:-1]) * c
    return out


# ------------------------------------------------------------------ integrals and products


def bezier_antiderivative_coefficients(c: ArrayLike, nu: int = 1) -> np.ndarray:
    """Control points of the ``nu``-th antiderivative of a Bezier polynomial (zero at 0).

    One integration maps degree ``N`` to ``N + 1`` with ``e_0 = 0`` and
    ``e_j = (c_0 + ... + c_{j-1}) / (N + 1)``, ``j = 1..N+1``: the derivative of that degree
    ``N + 1`` polynomial is ``(N + 1) (e_{j+1} - e_j) = c_j``.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points.
    nu : int
        Order >= 0 (each integration constant is chosen so that the antiderivative is 0 at 0).

    Returns
    -------
    ndarray
        Shape ``(N + nu + 1, *c.shape[1:])``; float32 stays float32, anything else is float64.
    """
    c = _coefficients(c)
    nu = check_int(nu, "nu", 0)
    e = c.copy()
    for _ in range(nu):
        m = e.shape[0]  # new degree N + 1
        nxt = np.zeros((m + 1, *e.shape[1:]), dtype=e.dtype)
        nxt[1:] = np.cumsum(e, axis=0) / m
        e = nxt
    return e


def bezier_integrate(c: ArrayLike, a: float = 0.0, b: float = 1.0) -> np.ndarray:
    """Definite integral ``int_a^b sum_k c_k B_{N,k}(v) dv`` of a Bezier polynomial.

    Evaluated as ``E(b) - E(a)`` with ``E`` the antiderivative
    (:func:`bezier_antiderivative_coefficients`) by de Casteljau, in float64. Limits outside
    [0, 1] integrate the same polynomial (extrapolation); ``a > b`` gives the negated integral.
    For ``a = 0, b = 1`` the result is ``sum_k c_k / (N + 1)``.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points.
    a, b : float
        Integration limits (finite).

    Returns
    -------
    ndarray
        Shape ``c.shape[1:]``, float64 (the caller rounds).
    """
    c = _coefficients(c)
    av = float(as_real_array(a, "a", ndim=0, dtype=np.float64))
    bv = float(as_real_array(b, "b", ndim=0, dtype=np.float64))
    e = bezier_antiderivative_coefficients(c.astype(np.float64), 1)
    ends = de_casteljau(e, np.array([av, bv]))
    return np.asarray(ends[1] - ends[0])


def bernstein_product(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """Bernstein coefficients of the product of two Bernstein polynomials.

    For ``p = sum_i a_i B_{m,i}`` and ``q = sum_j b_j B_{n,j}``:
    ``p q = sum_k d_k B_{m+n,k}`` with
    ``d_k = sum_{i+j=k} binom(m, i) binom(n, j) / binom(m+n, k) a_i b_j``.

    Parameters
    ----------
    a : array_like, shape (m + 1, ...)
        Coefficients of ``p``.
    b : array_like, shape (n + 1, ...)
        Coefficients of ``q``; the trailing shapes of ``a`` and ``b`` broadcast (a scalar
        polynomial times a vector one is the usual case).

    Returns
    -------
    ndarray
        Shape ``(m + n + 1, *broadcast(a.shape[1:], b.shape[1:]))``, float64.
    """
    a = _coefficients(a, "a").astype(np.float64)
    b = _coefficients(b, "b").astype(np.float64)
    m, n = a.shape[0] - 1, b.shape[0] - 1
    try:
        vshape = np.broadcast_shapes(a.shape[1:], b.shape[1:])
    except ValueError:
        raise ValueError(
            f"value shapes of a {a.shape[1:]} and b {b.shape[1:]} do not broadcast together"
        ) from None
    out = np.zeros((m + n + 1, *vshape))
    for i in range(m + 1):
        for j in range(n + 1):
            wgt = math.comb(m, i) * math.comb(n, j) / math.comb(m + n, i + j)
            out[i + j] = out[i + j] + wgt * (a[i] * b[j])
    return out


# ---------------------------------------------------------------------- rational curves


def _weights(w: ArrayLike, n_points: int) -> np.ndarray:
    """Validate rational weights: shape ``(n_points,)``, finite, > 0."""
    w = as_real_array(w, "w", ndim=1)
    if w.shape != (n_points,):
        raise ValueError(
            f"w must have shape ({n_points},) (one weight per control point), got shape {w.shape}"
        )
    if not (w > 0).all():
        j = int(np.argmax(~(w > 0)))
        raise ValueError(f"w must be > 0 (every weight), got w[{j}] = {float(w[j])!r}")
    return w


def rational_to_homogeneous(c: ArrayLike, w: ArrayLike) -> np.ndarray:
    """Homogeneous control points ``[w_k c_k, w_k]`` of a rational Bezier curve, in float64.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points.
    w : array_like, shape (N + 1,)
        Weights, > 0.

    Returns
    -------
    ndarray
        Shape ``(N + 1, D + 1)`` with ``D = prod(c.shape[1:])``: the flattened ``w_k c_k``
        followed by ``w_k``.
    """
    c = _coefficients(c).astype(np.float64)
    w = _weights(w, c.shape[0]).astype(np.float64)
    flat = c.reshape(c.shape[0], -1)
    return np.concatenate([flat * w[:, None], w[:, None]], axis=1)


def rational_from_homogeneous(
    h: np.ndarray, value_shape: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Control points and weights ``(c, w)`` from homogeneous points ``[w c, w]`` (float64)."""
    w = h[:, -1]
    c = (h[:, :-1] / w[:, None]).reshape((h.shape[0], *value_shape))
    return c, w.copy()


def rational_bezier_evaluate(c: ArrayLike, w: ArrayLike, x: ArrayLike, nu: int = 0) -> np.ndarray:
    """Value (``nu = 0``) or ``nu``-th derivative of a rational Bezier curve at ``x``.

    ``P(x) = sum_k w_k c_k B_{N,k}(x) / sum_k w_k B_{N,k}(x) = A(x) / W(x)``. ``A`` and ``W``
    (and their derivatives, from the hodographs of the homogeneous control points
    :func:`rational_to_homogeneous`, formed in float64 and rounded once to the result dtype) are
    evaluated by de Casteljau; derivatives follow from the generalised Leibniz rule applied to
    ``A = W P``: ``P^(m) = (A^(m) - sum_{j=1}^{m} binom(m, j) W^(j) P^(m-j)) / W``.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points; trailing axes form the value shape.
    w : array_like, shape (N + 1,)
        Weights, > 0 (so ``W > 0`` on [0, 1]; outside it ``W`` may vanish and the result is
        then infinite or NaN).
    x : array_like
        Parameter values, any shape.
    nu : int
        Derivative order >= 0.

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``, dtype ``result_dtype(x, c)``.
    """
    c = _coefficients(c)
    nu = check_int(nu, "nu", 0)
    x = as_real_array(x, "x")
    dt = result_dtype(x, c)
    h = rational_to_homogeneous(c, w)
    xs = x.astype(dt, copy=False)
    vals = [de_casteljau(bezier_derivative_coefficients(h, m).astype(dt), xs)
            for m in range(nu + 1)]
    wv = [v[..., -1] for v in vals]
    p: list[np.ndarray] = []
    for m in range(nu + 1):
        s = vals[m][..., :-1]
        for j in range(1, m + 1):
            s = s - dt.type(math.comb(m, j)) * wv[j][..., None] * p[m - j]
        p.append(s / wv[0][..., None])
    return p[nu].reshape(x.shape + c.shape[1:])
