"""Barycentric coordinates and interpolation on one n-simplex (owns kernels/barycentric.cl).

The host validates the simplex (see :func:`clinterp.reference.barycentric.check_simplex` for the
degeneracy test), inverts the centred (n+1)x(n+1) system once in float64, and the kernel applies
the inverse to every point (``lambda = W [p - c, 1]``) and optionally interpolates the vertex
values (``sum_k lambda_k A_k``). Kernel twins: :func:`barycentric_coordinates_cl`,
:func:`barycentric_interpolate_cl` (the reference's signatures plus ``device=, chunk=, stats=``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import engine
from ._validate import as_real_array, check_backend, check_int
from .reference import barycentric as ref
from .reference.barycentric import _check_points, check_simplex, simplex_system
from .reference.linear import real_dtype

__all__ = [
    "MAX_KERNEL_DIM",
    "barycentric_coordinates",
    "barycentric_coordinates_cl",
    "barycentric_interpolate",
    "barycentric_interpolate_cl",
    "inside_simplex",
]

#: largest simplex dimension n the kernels are compiled for (private arrays of n+1 reals)
MAX_KERNEL_DIM = 32

_INT_MAX = 2**31 - 1



def _check_kernel_dim(n: int) -> None:
    if n > MAX_KERNEL_DIM:
        raise ValueError(
            f"the opencl backend supports simplices of dimension n <= {MAX_KERNEL_DIM}, got {n}; "
            "use backend='numpy'"
        )


def _chunk(chunk: int | None, per_point: int) -> int | None:
    cap = _INT_MAX // max(per_point, 1)
    if chunk is None:
        return cap if cap < engine.DEFAULT_CHUNK else None
    return min(check_int(chunk, "chunk", 1), cap)


def _tables(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, w = simplex_system(v)
    return np.ascontiguousarray(w.astype(v.dtype)), c.astype(v.dtype)


def barycentric_coordinates_cl(
    vertices: ArrayLike,
    points: ArrayLike,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.barycentric.barycentric_coordinates`.

    Parameters
    ----------
    vertices : array_like, shape (n+1, n)
        The simplex (n <= :data:`MAX_KERNEL_DIM`).
    points : array_like, shape (..., n)
        Points.
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts.
    chunk : int, optional
        Points per kernel launch (results do not depend on it).
    stats : dict, optional
        Filled by :func:`clinterp.engine.launch`.

    Returns
    -------
    ndarray, shape (..., n+1)
    """
    if chunk is not None:
        check_int(chunk, "chunk", 1)
    dt = real_dtype(vertices=vertices, points=points)
    v = check_simplex(vertices, dt)
    n = v.shape[1]
    _check_kernel_dim(n)
    p = _check_points(points, n, dt)
    w, c = _tables(v)
    rt = engine.get_runtime(device)
    prog = rt.program("barycentric", dt, {"D": n, "V": 0})
    (lam,) = engine.launch(
        rt,
        prog,
        "bary_coords",
        n=int(np.prod(p.shape[:-1], dtype=np.int64)),
        inputs=[p.reshape(-1, n)],
        outputs=[((n + 1,), dt)],
        consts=[w, c],
        chunk=_chunk(chunk, n + 1),
        local_size=rt.layout("barycentric", dt).local_size,
        stats=stats,
    )
    return lam.reshape(*p.shape[:-1], n + 1)


def barycentric_interpolate_cl(
    vertices: ArrayLike,
    values: ArrayLike,
    points: ArrayLike,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.barycentric.barycentric_interpolate`.

    Parameters
    ----------
    vertices : array_like, shape (n+1, n)
        The simplex (n <= :data:`MAX_KERNEL_DIM`).
    values : array_like, shape (n+1, *S)
        Vertex values.
    points : array_like, shape (..., n)
        Points.
    device, chunk, stats
        As in :func:`barycentric_coordinates_cl`.

    Returns
    -------
    ndarray, shape points.shape[:-1] + S
    """
    if chunk is not None:
        check_int(chunk, "chunk", 1)
    dt = real_dtype(vertices=vertices, values=values, points=points)
    v = check_simplex(vertices, dt)
    n = v.shape[1]
    _check_kernel_dim(n)
    a = as_real_array(values, "values", dtype=dt, min_ndim=1)
    if a.shape[0] != n + 1:
        raise ValueError(
            f"values must have shape (n+1, ...) = ({n + 1}, ...) for {n + 1} vertices, "
            f"got {a.shape}"
        )
    p = _check_points(points, n, dt)
    vshape = a.shape[1:]
    vsize = int(np.prod(vshape, dtype=np.int64))
    m = int(np.prod(p.shape[:-1], dtype=np.int64))
    if vsize == 0:
        return np.empty(p.shape[:-1] + vshape, dtype=dt)
    w, c = _tables(v)
    rt = engine.get_runtime(device)
    prog = rt.program("barycentric", dt, {"D": n, "V": vsize})
    (out,) = engine.launch(
        rt,
        prog,
        "bary_interp",
        n=m,
        inputs=[p.reshape(-1, n)],
        outputs=[((vsize,), dt)],
        consts=[w, c, np.ascontiguousarray(a.reshape(n + 1, vsize))],
        chunk=_chunk(chunk, max(n, vsize)),
        local_size=rt.layout("barycentric", dt).local_size,
        stats=stats,
    )
    return out.reshape(p.shape[:-1] + vshape)


def barycentric_coordinates(
    vertices: ArrayLike,
    points: ArrayLike,
    *,
    backend: str = "opencl",
    device: Any = None,
    chunk: int | None = None,
) -> np.ndarray:
    """Barycentric coordinates of points with respect to an n-simplex in n dimensions.

    Solves the cookbook's system ``[[a_0 ... a_n], [1 ... 1]] lambda = [p, 1]``, so the
    coordinates sum to 1 and ``sum_k lambda_k a_k == p``; points outside the simplex get negative
    coordinates (see :func:`inside_simplex`).

    Parameters
    ----------
    vertices : array_like, shape (n+1, n)
        The simplex; a degenerate one (flat or with coincident vertices, judged by the relative
        smallest singular value of its edge matrix) raises :class:`ValueError`.
    points : array_like, shape (..., n)
        Points.
    backend : {"opencl", "numpy"}
        The kernels (n <= :data:`MAX_KERNEL_DIM`) or the numpy reference.
    device : optional
        OpenCL device (anything :func:`clinterp.engine.get_runtime` accepts).
    chunk : int, optional
        Points per kernel launch (opencl; results do not depend on it).

    Returns
    -------
    ndarray, shape (..., n+1)
        In ``result_dtype(vertices, points)``.

    Notes
    -----
    float32: coordinate ``r`` within ``((n + 3) / 2 + 1) * eps32 * S_r`` of the float64 one,
    ``S_r = sum_j |W_rj| |q_j|`` (``W`` the inverse of the centred system, ``q = (p - c, 1)``);
    clinterp.bounds "barycentric_coords".

    Examples
    --------
    >>> from clinterp import barycentric_coordinates
    >>> barycentric_coordinates([[0, 0], [1, 0], [0, 1]], [0.25, 0.5], backend="numpy")
    array([0.25, 0.25, 0.5 ])
    """
    if check_backend(backend) == "numpy":
        if chunk is not None:
            check_int(chunk, "chunk", 1)
        return ref.barycentric_coordinates(vertices, points)
    return barycentric_coordinates_cl(vertices, points, device=device, chunk=chunk)


def barycentric_interpolate(
    vertices: ArrayLike,
    values: ArrayLike,
    points: ArrayLike,
    *,
    backend: str = "opencl",
    device: Any = None,
    chunk: int | None = None,
) -> np.ndarray:
    """Linear interpolation on an n-simplex: ``sum_k lambda_k(p) A_k``.

    Parameters
    ----------
    vertices : array_like, shape (n+1, n)
        The simplex (see :func:`barycentric_coordinates`).
    values : array_like, shape (n+1, *S)
        Values at the vertices, any value shape ``S``.
    points : array_like, shape (..., n)
        Points (outside points extrapolate linearly).
    backend, device, chunk
        As in :func:`barycentric_coordinates`.

    Returns
    -------
    ndarray, shape points.shape[:-1] + S
        In ``result_dtype(vertices, values, points)``.

    Notes
    -----
    float32: within ``(n + 3) * eps32 * max sum_r S_r |A_r|`` of the float64 interpolation
    (``S_r`` as in :func:`barycentric_coordinates`); clinterp.bounds "barycentric_interp".
    """
    if check_backend(backend) == "numpy":
        if chunk is not None:
            check_int(chunk, "chunk", 1)
        return ref.barycentric_interpolate(vertices, values, points)
    return barycentric_interpolate_cl(vertices, values, points, device=device, chunk=chunk)


def inside_simplex(
    coords: ArrayLike, tol: float = 0.0, *, backend: str = "opencl", device: Any = None
) -> np.ndarray:
    """Whether points with barycentric coordinates ``coords`` lie in the closed simplex.

    Parameters
    ----------
    coords : array_like, shape (..., n+1)
        Barycentric coordinates.
    tol : float
        Non-negative slack: inside when every coordinate is ``>= -tol`` (default 0, the exact
        definition).
    backend : {"opencl", "numpy"}
        Accepted for a uniform signature; validated. The test is one vectorised comparison on
        the host for both (a kernel launch would cost more than it saves).
    device : optional
        Accepted for a uniform signature and ignored (no device work).

    Returns
    -------
    ndarray of bool, shape (...)
    """
    check_backend(backend)
    return ref.inside_simplex(coords, tol)
