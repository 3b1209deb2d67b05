"""Bernstein polynomials and Bezier curves (pure numpy reference).

``B_{N,k}(v) = binom(N, k) (1 - v)^(N-k) v^k``, ``k = 0..N``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_real_array, check_int

__all__ = ["bernstein_basis"]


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
