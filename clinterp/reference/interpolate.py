"""B-spline design matrices (pure numpy reference of ``kernels/interpolate.cl``).

:func:`design_matrix_reference` is the oracle of :func:`clinterp.interpolate.design_matrix`:
the same signature (less ``backend`` / ``device``) and the same result, a
:class:`scipy.sparse.csr_array` built exactly as :meth:`scipy.interpolate.BSpline.design_matrix`
builds it. :func:`design_rows` gives its parts (the ``k + 1`` values and the first column of each
row) without scipy; :func:`clinterp.interpolate.make_interp_spline` assembles its collocation
matrix from them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_real_array, check_finite, check_int, check_knots
from .bspline import MAX_DEGREE, check_extrapolate

__all__ = ["design_matrix_reference", "design_rows", "scipy_interval"]

_INT32_MAX = int(np.iinfo(np.int32).max)


def _scipy_sparse() -> Any:
    try:
        import scipy.sparse
    except ImportError as exc:
        raise ImportError(
            "design_matrix returns a scipy.sparse.csr_array and needs scipy, which is not "
            f"installed ({exc}); install it with `pip install 'clinterp[bench]'` (the extra that "
            "brings scipy) or `pip install scipy`"
        ) from None
    return scipy.sparse


def _check_design(
    x: ArrayLike, t: ArrayLike, k: int, extrapolate: Any
) -> tuple[np.ndarray, np.ndarray, int, bool | str]:
    """Validate the arguments of a design matrix (shared by both backends).

    Returns ``x`` (1-D: a scalar becomes one point, as scipy's ``design_matrix`` makes ``x`` at
    least 1-D; float32 stays float32, anything else becomes float64), ``t`` (float64),
    ``k`` and ``extrapolate`` (True, False or ``"periodic"``). With ``extrapolate=False`` a point
    outside the base interval ``[t[k], t[n]]`` raises ValueError (as scipy does), compared in
    float64.
    """
    k = check_int(k, "k", 0, MAX_DEGREE)
    t = check_knots(t, k)
    # finiteness from min and max (they propagate NaN; needed below anyway): one pass less
    x = as_real_array(x, "x", ndim=(0, 1), finite=False).reshape(-1)
    lo = hi = 0.0
    if x.size:
        lo, hi = float(x.min()), float(x.max())
        if not (np.isfinite(lo) and np.isfinite(hi)):
            check_finite(x, "x")
    ext = check_extrapolate(extrapolate)
    n = t.size - k - 1
    if ext is False and x.size:
        if lo < t[k] or hi > t[n]:
            bad = lo if lo < t[k] else hi
            raise ValueError(
                f"x must lie in the base interval [t[k], t[n]] = [{t[k]}, {t[n]}] with "
                f"extrapolate=False, got x values in [{lo}, {hi}] (first offender {bad}); "
                "pass extrapolate=True to extend the end pieces"
            )
    return x, t, k, ext


def _periodic_points(x: np.ndarray, t: np.ndarray, k: int) -> np.ndarray:
    """``x`` mapped into the base interval, ``t[k] + (x - t[k]) mod (t[n] - t[k])`` (float64),
    as scipy's ``extrapolate='periodic'`` does."""
    n = t.size - k - 1
    x64 = x.astype(np.float64)
    return t[k] + (x64 - t[k]) % (t[n] - t[k])


def scipy_interval(t: np.ndarray, k: int, x: np.ndarray) -> np.ndarray:
    """scipy's knot interval of each ``x`` (``_find_interval`` of ``__fitpack.h``): the largest
    ``i`` with ``t[i] <= x``, clipped to ``[k, n-1]``. Unlike
    :func:`clinterp.reference.bspline.find_interval` it does not skip empty intervals: a point
    that lands on one (``x >= t[n]`` when ``t[n-1] == t[n]``, ``x < t[k]`` when
    ``t[k] == t[k+1]``) gets a row of zeros, as in scipy."""
    n = t.size - k - 1
    return np.clip(np.searchsorted(t, x, side="right") - 1, k, n - 1)


def design_rows(t: np.ndarray, k: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``k + 1`` non-zero basis values of every point and their first column.

    de Boor's BSPLVB triangle in the form of scipy's ``_deBoor_D``, vectorised over points:
    ``h = [1]``; for ``j = 1..k``, ``hh = h``, ``h[0] = 0`` and for ``m = 1..j`` with
    ``xb = t[i+m]``, ``xa = t[i+m-j]``: ``h[m] = 0`` if ``xb == xa`` else ``w = hh[m-1] / (xb -
    xa)``, ``h[m-1] += w (xb - x)``, ``h[m] = w (x - xa)``. ``h[r] = N_{i-k+r, k}(x)``.

    Parameters
    ----------
    t : ndarray, shape (n + k + 1,)
        Validated knots, float64.
    k : int
        Degree.
    x : ndarray, shape (m,)
        Points (float64 is used for the computation).

    Returns
    -------
    values : ndarray, shape (m, k + 1)
        float64.
    first : ndarray, shape (m,)
        ``i - k`` (int64), the column of ``values[:, 0]``.
    """
    x = np.asarray(x, dtype=np.float64)
    i = scipy_interval(t, k, x)
    h = np.zeros((x.size, k + 1))
    h[:, 0] = 1.0
    for j in range(1, k + 1):
        hh = h[:, :j].copy()
        h[:, 0] = 0.0
        for m in range(1, j + 1):
            xb = t[i + m]
            xa = t[i + m - j]
            span = xb - xa
            ok = span != 0
            with np.errstate(divide="ignore", invalid="ignore"):
                w = np.where(ok, hh[:, m - 1] / np.where(ok, span, 1.0), 0.0)
            h[:, m - 1] = np.where(ok, h[:, m - 1] + w * (xb - x), h[:, m - 1])
            h[:, m] = np.where(ok, w * (x - xa), 0.0)
    return h, i - k


def _csr_from_rows(values: np.ndarray, first: np.ndarray, n: int) -> Any:
    """The CSR array of rows with ``k + 1`` consecutive entries, with scipy's index dtype
    (int32 when ``m (k + 1) < 2**31 - 1``, else int64); ``first`` may already be the full
    ``(m, k + 1)`` table of column indices."""
    sparse = _scipy_sparse()
    m, k1 = values.shape
    nnz = m * k1
    idt = np.int32 if nnz < _INT32_MAX else np.int64
    cols: np.ndarray
    if first.ndim == 1:
        cols = np.add.outer(first.astype(idt), np.arange(k1, dtype=idt))
    else:
        cols = first.astype(idt, copy=False)
    indptr = np.arange(0, (m + 1) * k1, k1, dtype=idt)
    return sparse.csr_array((values.reshape(-1), cols.reshape(-1), indptr), shape=(m, n))


def design_matrix_reference(
    x: ArrayLike, t: ArrayLike, k: int, extrapolate: bool | str = False
) -> Any:
    """B-spline design matrix, numpy reference of :func:`clinterp.interpolate.design_matrix`.

    Parameters
    ----------
    x : array_like, shape (m,) or scalar
        Points, finite (a scalar is one point: one row).
    t : array_like, shape (n + k + 1,)
        Knots (validated with ``check_knots``).
    k : int
        Degree, ``0 <= k <= MAX_DEGREE``.
    extrapolate : bool or "periodic"
        False: points outside ``[t[k], t[n]]`` raise ValueError; True: the end pieces extend;
        "periodic": points are first mapped into the base interval.

    Returns
    -------
    scipy.sparse.csr_array
        Shape ``(m, n)``; row ``s`` holds ``N_{j,k}(x_s)`` in the ``k + 1`` columns
        ``i-k .. i`` of the point's interval ``i`` (scipy's rule, :func:`scipy_interval`).
        float32 data for float32 ``x`` (computed in float64, rounded once), else float64;
        int32 indices and indptr (int64 from ``2**31 - 1`` non-zeros on), as scipy.
    """
    x, t, k, ext = _check_design(x, t, k, extrapolate)
    _scipy_sparse()
    dt = x.dtype
    xs = _periodic_points(x, t, k) if ext == "periodic" else x
    values, first = design_rows(t, k, xs)
    return _csr_from_rows(values.astype(dt, copy=False), first, t.size - k - 1)
