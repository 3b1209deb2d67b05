"""Argument validation shared by every public function.

All checks happen at the boundary, before any computation, and every message names the argument,
what was expected and what was given (shapes, dtypes, ranges).
"""

from __future__ import annotations

import numbers
import os
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, DTypeLike

__all__ = [
    "BACKENDS",
    "OUTSIDE_MODES",
    "as_real_array",
    "check_backend",
    "check_finite",
    "check_int",
    "check_knots",
    "check_outside",
    "result_dtype",
    "write_through",
]

Backend = Literal["opencl", "numpy"]
Outside = Literal["extrapolate", "clamp", "nan", "raise"]
BACKENDS: tuple[str, ...] = ("opencl", "numpy")
OUTSIDE_MODES: tuple[str, ...] = ("extrapolate", "clamp", "nan", "raise")


def result_dtype(*arrays: Any) -> np.dtype:
    """Floating dtype of a result computed from ``arrays``, following numpy's promotion.

    float32 inputs give float32; anything involving float64 or integers gives float64.
    Complex, boolean-only and non-numeric inputs raise :class:`TypeError`.
    """
    dtypes = []
    for a in arrays:
        dt = np.asarray(a).dtype if not isinstance(a, np.dtype) else a
        if dt.kind not in "biuf":
            raise TypeError(f"expected real numbers, got an array of dtype {dt}")
        # integers and booleans count as float64 (numpy promotes int16 with float32 to float32)
        dtypes.append(dt if dt.kind == "f" else np.dtype(np.float64))
    dt = np.result_type(*dtypes, np.float32) if dtypes else np.dtype(np.float64)
    if dt.itemsize > 8:  # float128/longdouble: compute in float64
        dt = np.dtype(np.float64)
    if dt == np.float16:
        dt = np.dtype(np.float32)
    return np.dtype(dt)


def as_real_array(
    a: ArrayLike,
    name: str,
    *,
    dtype: DTypeLike | None = None,
    ndim: int | tuple[int, ...] | None = None,
    min_ndim: int | None = None,
    finite: bool = True,
    allow_empty: bool = True,
) -> np.ndarray:
    """Convert ``a`` to a real floating array and check it.

    Parameters
    ----------
    a : array_like
        The argument.
    name : str
        The argument's name, used in error messages.
    dtype : dtype, optional
        Target dtype; by default float32 stays float32 and everything else becomes float64.
    ndim : int or tuple of int, optional
        Allowed numbers of dimensions.
    min_ndim : int, optional
        Minimum number of dimensions.
    finite : bool
        Reject NaN and infinities.
    allow_empty : bool
        Accept arrays with zero elements.

    Returns
    -------
    ndarray
        The converted array (a view when no conversion was needed).
    """
    try:
        arr = np.asarray(a)
    except (ValueError, TypeError) as exc:  # ragged nested sequences
        raise ValueError(f"{name} must be an array of real numbers: {exc}") from None
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    target = np.dtype(dtype) if dtype is not None else result_dtype(arr)
    arr = arr.astype(target, copy=False)
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if arr.ndim not in allowed:
            want = " or ".join(str(n) for n in allowed)
            raise ValueError(
                f"{name} must have {want} dimension(s), got shape {arr.shape} ({arr.ndim}-D)"
            )
    if min_ndim is not None and arr.ndim < min_ndim:
        raise ValueError(
            f"{name} must have at least {min_ndim} dimension(s), got shape {arr.shape}"
        )
    if not allow_empty and arr.size == 0:
        raise ValueError(f"{name} must not be empty, got shape {arr.shape}")
    if finite:
        check_finite(arr, name)
    return arr


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise :class:`ValueError` if ``arr`` holds NaN or infinities, saying how many and where."""
    if arr.dtype.kind != "f" or arr.size == 0:
        return
    # Fast exact tests without a temporary. x.x is a sum of non-negative terms, so it is finite
    # when every value is finite and not too large (one BLAS pass); on overflow fall back to min
    # and max, which propagate NaN and are finite exactly when every value is.
    if arr.flags.c_contiguous and arr.size >= 4096:
        flat = arr.reshape(-1)
        with np.errstate(over="ignore", invalid="ignore"):
            if np.isfinite(np.dot(flat, flat)):
                return
    if np.isfinite(arr.min()) and np.isfinite(arr.max()):
        return
    ok = np.isfinite(arr)
    if not ok.all():
        bad = ~ok
        count = int(np.count_nonzero(bad))
        first = np.unravel_index(int(np.argmax(bad)), arr.shape)
        raise ValueError(
            f"{name} must be finite: {count} of {arr.size} values are NaN or infinite "
            f"(first at index {tuple(int(i) for i in first)}: {arr[first]})"
        )


def check_int(value: Any, name: str, lo: int | None = None, hi: int | None = None) -> int:
    """Validate an integer argument (a degree, a dimension, a derivative order).

    Booleans and non-integral floats are rejected; numpy integers are accepted.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise TypeError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
    value = int(value)
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        rng = (f"in [{lo}, {hi}]" if lo is not None and hi is not None
               else f">= {lo}" if lo is not None else f"<= {hi}")
        raise ValueError(f"{name} must be {rng}, got {value}")
    return value


def check_knots(t: ArrayLike, k: int, n: int | None = None, name: str = "t") -> np.ndarray:
    """Validate a knot vector in the standard convention, ``len(t) == n + k + 1``.

    Checks: 1-D, finite, non-decreasing, at least ``2k + 2`` knots, no knot of multiplicity above
    ``k + 1``, a non-empty base interval ``t[k] < t[n]`` and, when ``n`` is given, the length.
    Returns the knots as float64.
    """
    t = as_real_array(t, name, dtype=np.float64, ndim=1)
    k = check_int(k, "k", 0)
    if n is not None and t.size != n + k + 1:
        raise ValueError(
            f"need len({name}) == len(c) + k + 1 = {n} + {k} + 1 = {n + k + 1} knots, "
            f"got {t.size}"
        )
    if t.size < 2 * k + 2:
        raise ValueError(
            f"degree k={k} needs at least 2k+2 = {2 * k + 2} knots, got {t.size}"
        )
    d = np.diff(t)
    if (d < 0).any():
        i = int(np.argmax(d < 0))
        raise ValueError(
            f"knots {name} must be non-decreasing: {name}[{i}]={t[i]} > {name}[{i + 1}]={t[i + 1]}"
        )
    nn = t.size - k - 1
    if not t[k] < t[nn]:
        raise ValueError(
            f"knots {name} have an empty base interval: {name}[k]={t[k]} == {name}[n]={t[nn]}"
        )
    # multiplicity > k+1 makes a basis function identically zero
    if t.size > k + 1:
        run = t[k + 1 :] == t[: -(k + 1)]
        if run.any():
            i = int(np.argmax(run))
            raise ValueError(
                f"knot {name}[{i}]={t[i]} has multiplicity above k+1={k + 1}"
            )
    return t


def check_outside(outside: str) -> str:
    """Validate the ``outside=`` rule."""
    if outside not in OUTSIDE_MODES:
        raise ValueError(f"outside must be one of {OUTSIDE_MODES}, got {outside!r}")
    return outside


def check_backend(backend: str) -> str:
    """Validate the ``backend=`` argument."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    return backend


def write_through(path: str | os.PathLike[str]) -> Path:
    """The file that writing ``path`` must replace: the final target of a symbolic link (as
    ``cp`` and ``open(path, "w")`` write through links; renaming a temporary file over the link
    itself would leave its target unchanged), else ``path``."""
    p = Path(path)
    return Path(os.path.realpath(p)) if p.is_symlink() else p
