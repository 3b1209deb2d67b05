"""The tolerance checks of the tests; the bounds and their derivations are in
:mod:`clinterp.bounds` (``GROWTH``, ``bound``)."""

from __future__ import annotations

import numpy as np

from clinterp.bounds import EPS, GROWTH, bound

__all__ = ["EPS", "GROWTH", "assert_close", "assert_float32_correction", "bound"]


def assert_close(actual: object, expected: object, kind: str, dtype: object,
                 scale: float | None = None, **params: float) -> None:
    """Assert ``actual`` matches ``expected`` within :func:`bound` (NaNs must coincide)."""
    a = np.asarray(actual, dtype=np.float64)
    e = np.asarray(expected, dtype=np.float64)
    assert a.shape == e.shape, f"shape {a.shape} != expected {e.shape}"
    na, ne = np.isnan(a), np.isnan(e)
    assert (na == ne).all(), f"NaN pattern differs at {np.argwhere(na != ne)[:5].tolist()}"
    if scale is None:
        scale = float(np.max(np.abs(e[~ne]))) if (~ne).any() else 1.0
    tol = bound(kind, dtype, scale, **params)
    err = np.abs(a - e)[~ne]
    worst = float(err.max()) if err.size else 0.0
    assert worst <= tol, (
        f"{kind}: max error {worst:.3e} > bound {tol:.3e} "
        f"(dtype {np.dtype(dtype)}, scale {scale:.3e}, {params})"
    )


def assert_float32_correction(actual: object, expected: object, max_d: float) -> None:
    """Issue 9's float32 target for ``x + D(x)``: every coordinate within one ulp of the
    float64 correction ``expected`` rounded to float32, or within ``ulp/2 + 8 eps32 max|D|``
    of ``expected`` (the clause for coordinates near 0, whose ulp is below D's own error)."""
    a = np.asarray(actual)
    assert a.dtype == np.float32, f"dtype {a.dtype}, expected float32"
    e = np.asarray(expected, dtype=np.float64)
    assert a.shape == e.shape, f"shape {a.shape} != expected {e.shape}"
    na, ne = np.isnan(a), np.isnan(e)
    assert (na == ne).all(), f"NaN pattern differs at {np.argwhere(na != ne)[:5].tolist()}"
    a64 = a.astype(np.float64)[~ne]
    e64 = e[~ne]
    e32 = e64.astype(np.float32)
    ulp = np.spacing(np.abs(e32)).astype(np.float64)
    one_ulp = np.abs(a64 - e32.astype(np.float64)) <= ulp
    near0 = np.abs(a64 - e64) <= 0.5 * ulp + 8 * EPS[np.dtype(np.float32)] * max_d
    bad = ~(one_ulp | near0)
    if bad.any():
        i = int(np.argmax(bad))
        raise AssertionError(
            f"{int(bad.sum())} of {bad.size} coordinates miss the float32 target; first: got "
            f"{a64[i]!r}, float64 {e64[i]!r} (ulp {ulp[i]:.3g}, max|D| {max_d:.3g})")
