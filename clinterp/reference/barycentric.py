"""Barycentric coordinates and interpolation on an n-simplex (pure numpy reference).

For vertices ``a_0 .. a_n`` in n dimensions, the barycentric coordinates of a point ``p`` solve the
cookbook's (n+1)x(n+1) system ``[[a_0 ... a_n], [1 ... 1]] lambda = [p, 1]``. The system is set up
with the vertices' centroid as origin (``a_k - c``, ``p - c``); this is an affine change of
coordinates, so the solution is the same, but it keeps the last column of the matrix from
dominating far from the origin.
"""

from __future__ import annotations

import numbers

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_real_array
from .linear import real_dtype

__all__ = [
    "DEGENERACY_FACTOR",
    "barycentric_coordinates",
    "barycentric_interpolate",
    "check_simplex",
    "inside_simplex",
    "simplex_system",
]

#: a simplex is degenerate when ``sigma_min(E) <= DEGENERACY_FACTOR * n * eps * sigma_max(E)``
DEGENERACY_FACTOR = 100.0


def check_simplex(vertices: ArrayLike, dtype: np.dtype | None = None) -> np.ndarray:
    """Validate the vertices of an n-simplex in n dimensions.

    Degeneracy is judged by the relative condition of the edge matrix
    ``E = [a_1 - a_0, ..., a_n - a_0]`` (n x n): the simplex is rejected when its smallest
    singular value is at most ``DEGENERACY_FACTOR * n * eps(dtype) * sigma_max(E)`` (flat, i.e.
    relative volume ``|det E| / sigma_max**n`` that small, or with coincident vertices). This test
    is scale and rotation invariant.

    Parameters
    ----------
    vertices : array_like, shape (n+1, n)
        Finite vertex coordinates, ``n >= 1``.
    dtype : dtype, optional
        Computation dtype (sets ``eps``); default ``result_dtype(vertices)``.

    Returns
    -------
    ndarray, shape (n+1, n)
        The vertices in ``dtype``.
    """
    dt = np.dtype(dtype) if dtype is not None else real_dtype(vertices=vertices)
    v = as_real_array(vertices, "vertices", dtype=dt, ndim=2)
    n = v.shape[1]
    if n < 1 or v.shape[0] != n + 1:
        raise ValueError(
            f"vertices of an n-simplex in n dimensions must have shape (n+1, n), got {v.shape}"
        )
    e = (v[1:] - v[0]).astype(np.float64)
    s = np.linalg.svd(e, compute_uv=False)
    tol = DEGENERACY_FACTOR * n * float(np.finfo(dt).eps) * float(s[0])
    if s[0] == 0 or s[-1] <= tol:
        ratio = float(s[-1] / s[0]) if s[0] > 0 else 0.0
        raise ValueError(
            f"degenerate simplex: the edge matrix has relative smallest singular value "
            f"sigma_min/sigma_max = {ratio:.3e} <= {DEGENERACY_FACTOR * n * np.finfo(dt).eps:.3e}"
            f" (vertices coincide or lie in a lower-dimensional flat, {dt})"
        )
    return v


def simplex_system(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid ``c`` and inverse ``W`` of the centred (n+1)x(n+1) system, both in float64.

    ``lambda = W @ [p - c, 1]``. ``c`` is rounded to the vertices' dtype first, so a kernel that
    receives ``c`` in that dtype computes ``p - c`` with the same ``c`` that ``W`` was built for.
    """
    v = np.asarray(vertices)
    n = v.shape[1]
    c = v.astype(np.float64).mean(axis=0).astype(v.dtype).astype(np.float64)
    m = np.ones((n + 1, n + 1))
    m[:n, :] = (v.astype(np.float64) - c).T
    return c, np.linalg.inv(m)


def _check_points(points: ArrayLike, n: int, dt: np.dtype) -> np.ndarray:
    p = as_real_array(points, "points", dtype=dt, min_ndim=1)
    if p.shape[-1] != n:
        raise ValueError(
            f"points must have shape (..., {n}) for a simplex in {n} dimensions, got {p.shape}"
        )
    return p


def barycentric_coordinates(vertices: ArrayLike, points: ArrayLike) -> np.ndarray:
    """Barycentric coordinates of points with respect to an n-simplex in n dimensions.

    Solves ``[[a_0 ... a_n], [1 ... 1]] lambda = [p, 1]`` (centred at the vertices' centroid),
    so ``sum(lambda) == 1`` and ``sum_k lambda_k a_k == p``.

    Parameters
    ----------
    vertices : array_like, shape (n+1, n)
        The simplex (not degenerate, see :func:`check_simplex`).
    points : array_like, shape (..., n)
        Points; those outside the simplex get some negative coordinates.

    Returns
    -------
    ndarray, shape (..., n+1)
        In ``result_dtype(vertices, points)`` (computed in float64, then rounded).
    """
    dt = real_dtype(vertices=vertices, points=points)
    v = check_simplex(vertices, dt)
    n = v.shape[1]
    p = _check_points(points, n, dt)
    c, w = simplex_system(v)
    q = p.reshape(-1, n).astype(np.float64) - c
    lam = q @ w[:, :n].T + w[:, n]
    return lam.astype(dt).reshape(*p.shape[:-1], n + 1)


def barycentric_interpolate(
    vertices: ArrayLike, values: ArrayLike, points: ArrayLike
) -> np.ndarray:
    """Linear interpolation on a simplex: ``sum_k lambda_k(p) A_k``.

    Parameters
    ----------
    vertices : array_like, shape (n+1, n)
        The simplex.
    values : array_like, shape (n+1, *S)
        Values ``A_k`` at the vertices (any value shape).
    points : array_like, shape (..., n)
        Points (outside points extrapolate linearly).

    Returns
    -------
    ndarray, shape points.shape[:-1] + S
        In ``result_dtype(vertices, values, points)``.
    """
    dt = real_dtype(vertices=vertices, values=values, points=points)
    v = check_simplex(vertices, dt)
    n = v.shape[1]
    a = as_real_array(values, "values", dtype=dt, min_ndim=1)
    if a.shape[0] != n + 1:
        raise ValueError(
            f"values must have shape (n+1, ...) = ({n + 1}, ...) for {n + 1} vertices, "
            f"got {a.shape}"
        )
    p = _check_points(points, n, dt)
    lam = barycentric_coordinates(v.astype(np.float64), p.astype(np.float64))
    lam = lam.reshape(-1, n + 1)
    res = lam @ a.reshape(n + 1, -1).astype(np.float64)
    return res.astype(dt).reshape(p.shape[:-1] + a.shape[1:])


def inside_simplex(coords: ArrayLike, tol: float = 0.0) -> np.ndarray:
    """Whether points with barycentric coordinates ``coords`` lie in the (closed) simplex.

    Parameters
    ----------
    coords : array_like, shape (..., n+1)
        Barycentric coordinates (from :func:`barycentric_coordinates`).
    tol : float
        Non-negative slack: a point is inside when every coordinate is ``>= -tol``. The default
        0 is the exact definition; pass a few ``eps`` to accept points on faces that rounding
        pushed slightly out.

    Returns
    -------
    ndarray of bool, shape (...)
    """
    c = as_real_array(coords, "coords", min_ndim=1)
    if c.shape[-1] < 2:
        raise ValueError(
            f"coords must have shape (..., n+1) with n >= 1, got {c.shape}"
        )
    if isinstance(tol, bool) or not isinstance(tol, numbers.Real):
        raise TypeError(f"tol must be a real number, got {tol!r} ({type(tol).__name__})")
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be finite and >= 0, got {tol}")
    return np.all(c >= -tol, axis=-1)
