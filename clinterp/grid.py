"""Interpolation on rectilinear grids: :class:`GridInterpolator` (owns kernels/grid.cl).

:class:`GridInterpolator` behaves like ``scipy.interpolate.RegularGridInterpolator`` with
``method="linear"`` (kernel ``grid_eval``), ``"nearest"`` (kernel ``grid_nearest``, bitwise
scipy's choice of node, ties included) or ``"cubic"`` (the tensor cubic not-a-knot spline,
solved exactly on the host and evaluated by the tensor B-spline kernel of
:mod:`clinterp.tensor`), with an ``outside=`` rule instead of ``bounds_error``/``fill_value``:

=================  ====================================================================
``outside``        scipy equivalent
=================  ====================================================================
``"raise"``        ``bounds_error=True`` (the default, as in scipy)
``"nan"``          ``bounds_error=False, fill_value=np.nan``
``"fill"``         ``bounds_error=False, fill_value=<number>`` (any float: finite, inf or
                   nan), with ``fill_value=`` given; passing ``fill_value`` alone selects it
``"extrapolate"``  ``bounds_error=False, fill_value=None``
``"clamp"``        evaluate at the point clipped to the grid box (nearest: the same as
                   ``"extrapolate"``)
=================  ====================================================================

``fill_value`` goes with ``outside="fill"`` only: with any other rule it raises ValueError, as
``outside="fill"`` without a fill value does.

Kernel twins of the references in :mod:`clinterp.reference.linear` (same signatures plus
``device=, chunk=, stats=``): :func:`grid_interpolate_cl` (``grid_interpolate``),
:func:`grid_nearest_cl` (``grid_nearest``), :func:`grid_cubic_cl` (``grid_cubic``) and
:func:`grid_evaluate_cl` (``grid_evaluate``, every method).
"""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import engine
from ._validate import as_real_array, check_backend, check_finite, check_int, check_outside
from .reference.linear import (
    _check_points,
    check_cubic_grid,
    check_grid,
    check_grid_outside,
    check_method,
    cubic_spline_evaluate,
    grid_cubic_spline,
    grid_evaluate,
    grid_interpolate,
    grid_nearest,
    outside_mask,
    raise_outside,
    real_dtype,
)

__all__ = [
    "GridInterpolator",
    "grid_cubic_cl",
    "grid_evaluate_cl",
    "grid_interpolate_cl",
    "grid_nearest_cl",
]

#: an axis counts as uniform (cell found arithmetically) when no node is further than this fraction
#: of the mean spacing from its uniform position; the exact correction step makes the result
#: independent of this choice
UNIFORM_RTOL = 0.01

_INT_MAX = 2**31 - 1

#: points per work-group of the AVX-512 lane kernels (4 items of 16 float32 points, 8 of 8 float64)
_LOCAL_POINTS_LANES = 64
#: lane kernel and its points per work-item, per dtype
_LANE_KERNELS = {np.dtype(np.float32): ("grid_eval16", 16), np.dtype(np.float64): ("grid_eval8", 8)}


@dataclass(frozen=True)
class _PreparedGrid:
    """Device-ready tables of one grid in one dtype."""

    dtype: np.dtype
    axes: list[np.ndarray]
    values: np.ndarray  # (L_0, ..., L_{N-1}, V) flattened to 1-D
    value_shape: tuple[int, ...]
    nodes: np.ndarray  # concatenated axes
    rh: np.ndarray  # concatenated reciprocal widths
    meta: np.ndarray  # int32 (N, 5)
    unif: np.ndarray  # (N, 2)
    uni_mask: int  # bit k: axis k uniform
    bsteps: int  # binary-search steps for the largest non-uniform axis

    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def vsize(self) -> int:
        return int(np.prod(self.value_shape, dtype=np.int64))


def _prepare(
    axes: list[np.ndarray], values: np.ndarray, search: str = "auto"
) -> _PreparedGrid:
    """Build the kernel tables for validated ``axes``/``values`` (all in one dtype)."""
    dt = values.dtype
    n = len(axes)
    if not 1 <= n <= 4:
        raise ValueError(f"the opencl backend supports grids of 1 to 4 dimensions, got {n}")
    if values.size > _INT_MAX:
        raise ValueError(
            f"values has {values.size} elements; the opencl backend indexes at most 2**31-1"
        )
    lens = [a.size for a in axes]
    vshape = values.shape[n:]
    vsize = int(np.prod(vshape, dtype=np.int64))
    meta = np.zeros((n, 5), dtype=np.int32)
    unif = np.zeros((n, 2), dtype=dt)
    rh = []
    noff = coff = 0
    mask = bsteps = 0
    for k, a in enumerate(axes):
        a64 = a.astype(np.float64)
        stride = vsize * int(np.prod(lens[k + 1 :], dtype=np.int64))
        h = (a64[-1] - a64[0]) / (a.size - 1)
        dev = np.abs(a64 - (a64[0] + h * np.arange(a.size))).max()
        uniform = search == "auto" and dev <= UNIFORM_RTOL * h
        meta[k] = (noff, coff, a.size, stride, int(uniform))
        if uniform:
            mask |= 1 << k
        else:
            bsteps = max(bsteps, int(a.size - 2).bit_length())  # ceil(log2(cells))
        unif[k] = (a64[0], 1.0 / h)
        rh.append((1.0 / np.diff(a64)).astype(dt))
        noff += a.size
        coff += a.size - 1
    return _PreparedGrid(
        dtype=dt,
        axes=axes,
        values=np.ascontiguousarray(values).reshape(-1),
        value_shape=tuple(vshape),
        nodes=np.concatenate(axes).astype(dt),
        rh=np.concatenate(rh),
        meta=meta,
        unif=unif,
        uni_mask=mask,
        bsteps=bsteps,
    )


def _kernel_names(prog: Any) -> set[str]:
    import pyopencl as cl

    return set(prog.get_info(cl.program_info.KERNEL_NAMES).split(";"))


def _outside_defines(outside: str, fill: float | None, dtype: np.dtype) -> dict[str, int]:
    """``OUTSIDE`` (and the fill's bits ``FILL_LO``/``FILL_HI``) for kernels/grid.cl: "raise"
    runs as extrapolate (the host has checked), "fill" as "nan" writing the fill instead."""
    if outside == "fill":
        assert fill is not None
        from .reference.linear import fill_in_dtype

        f = fill_in_dtype(fill, dtype)
        bits = int(f.view(np.uint32 if dtype == np.float32 else np.uint64))
        return {"OUTSIDE": engine.OUTSIDE_CODES["nan"], "FILL_LO": bits & 0xFFFFFFFF,
                "FILL_HI": bits >> 32}
    return {"OUTSIDE": engine.OUTSIDE_CODES["extrapolate" if outside == "raise" else outside]}


def _run(
    prep: _PreparedGrid,
    xf: np.ndarray,
    outside: str,
    *,
    fill: float | None = None,
    method: str = "linear",
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
    lanes: bool = True,
) -> np.ndarray:
    """Evaluate validated flat points ``xf`` (m, N) on the device; returns (m, V).

    ``method="linear"``: a CPU device uses the lane kernel ``grid_eval16`` (float32, 16 points
    per work-item) or ``grid_eval8`` (float64, 8 points) with AVX-512 gathers when the device
    compiles it (PoCL defines ``__AVX512F__`` there), else ``grid_eval``; ``lanes=False``
    forces ``grid_eval``. Both give bitwise identical results. ``method="nearest"``:
    ``grid_nearest``. ``outside`` may be "fill" (with ``fill``).
    """
    rt = engine.get_runtime(device)
    defines = {"N": prep.ndim, "V": prep.vsize, "UNI": prep.uni_mask, "BSTEPS": prep.bsteps,
               **_outside_defines(outside, fill, prep.dtype)}
    # keep the kernel's int indices (gid * V, gid * N) in range
    cap = _INT_MAX // max(prep.ndim, prep.vsize, 1)
    if chunk is None:
        chunk = min(engine.default_chunk(rt, xf.itemsize * (prep.ndim + prep.vsize)), cap)
    else:
        chunk = min(check_int(chunk, "chunk", 1), cap)
    if method == "nearest":
        if prep.dtype == np.float32 and rt.fp64:
            defines["TIE_F64"] = 1  # scipy's half-way test, in float64
        (out,) = engine.launch(
            rt, rt.program("grid", prep.dtype, defines), "grid_nearest", n=xf.shape[0],
            inputs=[xf], outputs=[((prep.vsize,), prep.dtype)],
            consts=[prep.nodes, prep.values, prep.meta, prep.unif], chunk=chunk,
            local_size=rt.layout("grid_nearest", prep.dtype).local_size, stats=stats,
        )
        if stats is not None:
            stats["kernel"] = "grid_nearest"
        return out
    kernel, ppi, local = "grid_eval", 1, rt.layout("grid", prep.dtype).local_size
    if lanes and rt.variant == "lanes":
        prog = rt.program("grid", prep.dtype, {**defines, "LANES16": 1})
        name, lanes_ppi = _LANE_KERNELS[prep.dtype]
        if name in _kernel_names(prog):
            kernel, ppi, local = name, lanes_ppi, _LOCAL_POINTS_LANES // lanes_ppi
        else:
            prog = rt.program("grid", prep.dtype, defines)
    else:
        prog = rt.program("grid", prep.dtype, defines)
    (out,) = engine.launch(
        rt,
        prog,
        kernel,
        n=xf.shape[0],
        inputs=[xf],
        outputs=[((prep.vsize,), prep.dtype)],
        consts=[prep.nodes, prep.rh, prep.values, prep.meta, prep.unif],
        chunk=chunk,
        points_per_item=ppi,
        local_size=local,
        stats=stats,
    )
    if stats is not None:
        stats["kernel"] = kernel
    return out


def grid_interpolate_cl(
    axes: Sequence[ArrayLike],
    values: ArrayLike,
    x: ArrayLike,
    outside: str = "raise",
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.linear.grid_interpolate`.

    Parameters
    ----------
    axes, values, x, outside
        As in :func:`clinterp.reference.linear.grid_interpolate` (grids of 1 to 4 dimensions).
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts.
    chunk : int, optional
        Points per kernel launch (results do not depend on it).
    stats : dict, optional
        Filled by :func:`clinterp.engine.launch` (``kernel_s``, ``chunks``, ``chunk``).

    Returns
    -------
    ndarray, shape x.shape[:-1] + value_shape
    """
    check_outside(outside)
    if chunk is not None:
        check_int(chunk, "chunk", 1)
    dt = real_dtype(x=x, values=values)
    ax, v = check_grid(axes, values, dt)
    x = _points(x, len(ax), dt)
    prep = _prepare(ax, v)
    return _evaluate(prep, x, outside, device=device, chunk=chunk, stats=stats, count=False)[0]


#: rows of ``block`` points reduced per step of :func:`_column_range` (about 512 KiB, so the max
#: pass finds the data the min pass just read in cache)
_RANGE_STEP_BYTES = 1 << 19
#: below this many points :func:`_column_range` stays on the calling thread
_RANGE_THREADED = 1 << 18

#: worker threads of :func:`_column_range`
_RANGE_WORKERS = max(1, min(4, os.cpu_count() or 1))
_POOL: Any = None
_POOL_LOCK = threading.Lock()


def _pool() -> Any:
    """The worker threads of :func:`_column_range` (created on first use; numpy reductions
    release the GIL, so two threads use both cores the kernel will use next)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            from concurrent.futures import ThreadPoolExecutor

            _POOL = ThreadPoolExecutor(_RANGE_WORKERS, thread_name_prefix="clinterp-range")
        return _POOL


def _column_range(
    xf: np.ndarray, block: int = 4096, threads: bool | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-column min and max of ``xf`` (m, N), m > 0, in one sweep of the data.

    numpy reduces a C-ordered (m, 3) array along axis 0 slowly (one narrow row at a time);
    viewing it as (m / block, block * N) makes the reduction vectorise. The rows are reduced in
    steps of about 512 KiB (min, then max while the step is still in cache), split over worker
    threads when there are many (``threads=None``: from ``_RANGE_THREADED`` points on). NaN
    propagates into both results and infinities reach them, so ``lo`` and ``hi`` are all finite
    exactly when every value of ``xf`` is (the finiteness check shares this sweep).
    """
    m, n = xf.shape
    full = m - m % block
    lo = np.full(n, np.inf, dtype=xf.dtype)
    hi = np.full(n, -np.inf, dtype=xf.dtype)
    if full:
        a = xf[:full].reshape(-1, block * n)
        rows = a.shape[0]
        step = max(1, _RANGE_STEP_BYTES // (block * n * xf.itemsize))

        def sweep(r0: int, r1: int) -> tuple[np.ndarray, np.ndarray]:
            acc_lo = a[r0:min(r1, r0 + step)].min(axis=0)
            acc_hi = a[r0:min(r1, r0 + step)].max(axis=0)
            for s in range(r0 + step, r1, step):
                part = a[s:min(r1, s + step)]
                np.minimum(acc_lo, part.min(axis=0), out=acc_lo)
                np.maximum(acc_hi, part.max(axis=0), out=acc_hi)
            return acc_lo, acc_hi

        if threads is None:
            threads = full >= _RANGE_THREADED
        pool = _pool() if threads else None
        workers = min(_RANGE_WORKERS, -(-rows // step)) if pool is not None else 1
        if workers > 1 and pool is not None:
            bounds = np.linspace(0, rows, workers + 1).astype(int)
            parts = [pool.submit(sweep, int(b0), int(b1))
                     for b0, b1 in itertools.pairwise(bounds)]
            res = [p.result() for p in parts]
        else:
            res = [sweep(0, rows)]
        lo = np.minimum.reduce([r[0] for r in res]).reshape(block, n).min(axis=0)
        hi = np.maximum.reduce([r[1] for r in res]).reshape(block, n).max(axis=0)
    if full < m:
        lo = np.minimum(lo, xf[full:].min(axis=0))
        hi = np.maximum(hi, xf[full:].max(axis=0))
    return lo, hi


def _points(x: ArrayLike, ndim: int, dt: np.dtype) -> np.ndarray:
    """``x`` as a real array of shape (..., ndim) in ``dt``; finiteness is checked later, in the
    same sweep as the range (:func:`_check_range`)."""
    xa = as_real_array(x, "x", dtype=dt, min_ndim=1, finite=False)
    if xa.shape[-1] != ndim:
        raise ValueError(
            f"x must have shape (..., {ndim}) for a {ndim}-D grid, got {xa.shape}"
        )
    return xa


def _check_range(
    prep: _PreparedGrid, x: np.ndarray, xf: np.ndarray, outside: str, count: bool
) -> int:
    """Finiteness of ``x``, ``outside="raise"`` and the outside count, from one sweep.

    Raises ValueError (non-finite points, as :func:`clinterp._validate.check_finite`) or
    :class:`OutsideDomainError`; returns the number of points outside (-1 when not counted).
    """
    if xf.shape[0] == 0:
        return 0 if (outside == "raise" or count) else -1
    lo, hi = _column_range(xf)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        check_finite(x, "x")  # raises with the count and the first index
    if not (outside == "raise" or count):
        return -1
    if (lo < prep.nodes[prep.meta[:, 0]]).any() or (
        hi > prep.nodes[prep.meta[:, 0] + prep.meta[:, 2] - 1]
    ).any():  # only then build the per-point mask
        mask = outside_mask(prep.axes, xf)
        if outside == "raise":
            raise_outside(mask)
        return int(np.count_nonzero(mask))
    return 0


def _evaluate(
    prep: _PreparedGrid,
    x: np.ndarray,
    outside: str,
    *,
    fill: float | None = None,
    method: str = "linear",
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
    count: bool = True,
) -> tuple[np.ndarray, int]:
    """Check (finite; ``outside="raise"``), count (``count=True``; else -1) and evaluate
    (``method`` "linear" or "nearest")."""
    n = prep.ndim
    xf = np.ascontiguousarray(x.reshape(-1, n))
    n_out = _check_range(prep, x, xf, outside, count)
    if prep.vsize == 0:  # empty value shape: nothing to compute (or to launch)
        out = np.empty((xf.shape[0], 0), dtype=prep.dtype)
    else:
        out = _run(prep, xf, outside, fill=fill, method=method, device=device, chunk=chunk,
                   stats=stats)
    return out.reshape(x.shape[:-1] + prep.value_shape), n_out


@dataclass(frozen=True)
class _CubicGrid:
    """The cubic not-a-knot spline of one grid in one dtype (coefficients solved in float64 on
    the grid rounded to the dtype, then rounded to it once)."""

    axes: list[np.ndarray]
    t: tuple[np.ndarray, ...]
    c: np.ndarray

    @classmethod
    def build(cls, axes: list[np.ndarray], values: np.ndarray) -> _CubicGrid:
        t, c = grid_cubic_spline(axes, values)
        return cls(axes, t, c.astype(values.dtype))


def _evaluate_cubic(
    cub: _CubicGrid,
    prep: _PreparedGrid,
    x: np.ndarray,
    outside: str,
    *,
    fill: float | None = None,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
    count: bool = True,
) -> tuple[np.ndarray, int]:
    """:func:`_evaluate` for the cubic spline: one launch of the tensor B-spline kernel
    (:func:`clinterp.tensor.tensor_bspline_evaluate_cl`), "clamp" by clipping the points
    first, "nan" by ``extrapolate=False``, "fill" by writing the fill at the outside points."""
    from .reference.linear import _apply_outside_value
    from .tensor import tensor_bspline_evaluate_cl

    n = prep.ndim
    xf = np.ascontiguousarray(x.reshape(-1, n))
    n_out = _check_range(prep, x, xf, outside, count or outside == "fill")
    mask = None
    if outside == "fill" and n_out > 0:
        mask = outside_mask(cub.axes, xf)
    if outside == "clamp":
        lo = np.array([a[0] for a in cub.axes], dtype=xf.dtype)
        hi = np.array([a[-1] for a in cub.axes], dtype=xf.dtype)
        xf = np.clip(xf, lo, hi)
    if prep.vsize == 0:
        out = np.empty((xf.shape[0], 0), dtype=prep.dtype)
    else:
        out = tensor_bspline_evaluate_cl(cub.t, cub.c, 3, xf, outside != "nan", device=device,
                                         chunk=chunk, stats=stats)
        out = out.reshape(xf.shape[0], prep.vsize)
        if mask is not None:
            _apply_outside_value(out, mask, outside, fill)
    if stats is not None:
        stats["kernel"] = "tensor_bspline"
    return out.reshape(x.shape[:-1] + prep.value_shape), (n_out if count else -1)


def _twin(
    method: str,
    axes: Sequence[ArrayLike],
    values: ArrayLike,
    x: ArrayLike,
    outside: str,
    fill_value: float | None,
    device: Any,
    chunk: int | None,
    stats: dict | None,
) -> np.ndarray:
    """Validate like the reference, then run ``method`` on the device."""
    rule, fill = check_grid_outside(outside, fill_value)
    if chunk is not None:
        check_int(chunk, "chunk", 1)
    dt = real_dtype(x=x, values=values)
    ax, v = check_grid(axes, values, dt)
    if method == "cubic":
        check_cubic_grid(ax)
    xa = _points(x, len(ax), dt)
    prep = _prepare(ax, v)
    if method == "cubic":
        return _evaluate_cubic(_CubicGrid.build(ax, v), prep, xa, rule, fill=fill, device=device,
                               chunk=chunk, stats=stats, count=False)[0]
    return _evaluate(prep, xa, rule, fill=fill, method=method, device=device, chunk=chunk,
                     stats=stats, count=False)[0]


def grid_nearest_cl(
    axes: Sequence[ArrayLike],
    values: ArrayLike,
    x: ArrayLike,
    outside: str = "raise",
    fill_value: float | None = None,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.linear.grid_nearest` (kernel ``grid_nearest``).

    Parameters
    ----------
    axes, values, x, outside, fill_value
        As in the reference (grids of 1 to 4 dimensions).
    device, chunk, stats
        As in :func:`grid_interpolate_cl`.

    Returns
    -------
    ndarray, shape x.shape[:-1] + value_shape
        Bitwise the reference's (and scipy's) on a device with fp64; float32 on a device
        without it takes the half-way test in float32 (a point within a few float32 ulps of a
        cell's midpoint may then get the other node).
    """
    return _twin("nearest", axes, values, x, outside, fill_value, device, chunk, stats)


def grid_cubic_cl(
    axes: Sequence[ArrayLike],
    values: ArrayLike,
    x: ArrayLike,
    outside: str = "raise",
    fill_value: float | None = None,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.linear.grid_cubic`.

    The coefficients are solved on the host (:func:`clinterp.reference.linear.grid_cubic_spline`,
    float64, rounded once to the result dtype) and the spline is evaluated by one launch of the
    tensor B-spline kernel (kernels/tensor.cl).

    Parameters
    ----------
    axes, values, x, outside, fill_value
        As in the reference (grids of 1 to 4 dimensions, at least 4 nodes per axis).
    device, chunk, stats
        As in :func:`grid_interpolate_cl`.

    Returns
    -------
    ndarray, shape x.shape[:-1] + value_shape
    """
    return _twin("cubic", axes, values, x, outside, fill_value, device, chunk, stats)


def grid_evaluate_cl(
    axes: Sequence[ArrayLike],
    values: ArrayLike,
    x: ArrayLike,
    method: str = "linear",
    outside: str = "raise",
    fill_value: float | None = None,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.linear.grid_evaluate` (every method).

    Parameters
    ----------
    axes, values, x, method, outside, fill_value
        As in the reference (grids of 1 to 4 dimensions).
    device, chunk, stats
        As in :func:`grid_interpolate_cl`.

    Returns
    -------
    ndarray, shape x.shape[:-1] + value_shape
    """
    return _twin(check_method(method), axes, values, x, outside, fill_value, device, chunk,
                 stats)


def _coordinate_tuple(x: Any, ndim: int) -> Any:
    """scipy's tuple form of the points: a tuple of ``ndim`` coordinate arrays (a meshgrid,
    or anything that broadcasts) becomes ``stack(broadcast_arrays(*x), axis=-1)``; any other
    ``x`` is returned as it is."""
    if not (isinstance(x, tuple) and len(x) == ndim):
        return x
    parts = [np.asarray(p) for p in x]
    try:
        same = np.broadcast_arrays(*parts)
    except ValueError:
        raise ValueError(
            f"x: a tuple of {ndim} coordinate arrays must broadcast to one shape (scipy's "
            f"(X, Y, ...) form), got shapes {[p.shape for p in parts]}"
        ) from None
    return np.stack(same, axis=-1)


def _resolve_outside(outside: str | None, fill_value: Any) -> tuple[str, float | None]:
    """The rule from ``outside=`` and ``fill_value=`` as given: neither -> "raise"; a fill value
    alone -> "fill"; otherwise :func:`clinterp.reference.linear.check_grid_outside`."""
    if outside is None:
        outside = "raise" if fill_value is None else "fill"
    return check_grid_outside(outside, fill_value)


class GridInterpolator:
    """Interpolator on a rectilinear grid (like scipy's ``RegularGridInterpolator``).

    Parameters
    ----------
    axes : sequence of N array_like
        Strictly increasing (or strictly decreasing: reversed with the values, as scipy does,
        and :attr:`grid` is ascending) node coordinates per dimension, any lengths >= 2 (>= 4 for
        ``method="cubic"``, as scipy requires; N = 1..4 for the opencl backend, any N for
        numpy). Deliberate differences from scipy: an axis of a single node (scipy takes it
        for "linear" and "nearest") is refused, and so are NaN or infinite points (ValueError,
        as everywhere in clinterp; scipy gives NaN there).
    values : array_like, shape (len(axes[0]), ..., len(axes[N-1]), *value_shape)
        Node values (any trailing value shape).
    method : {"linear", "nearest", "cubic"}
        Default method (each call may override it): N-linear, nearest node (scipy's rule:
        a point half-way between two nodes takes the lower one), or the tensor cubic
        not-a-knot spline (scipy's ``method="cubic"`` solved exactly; the coefficients are
        computed once per dtype, on first use).
    outside : {"raise", "extrapolate", "clamp", "nan", "fill"}, optional
        Default rule for points outside the grid box (see the module docstring). Default
        "raise", or "fill" when ``fill_value`` is given.
    fill_value : float, optional
        The value outside (rule "fill"): any real number, finite, ``nan`` or ``inf``, rounded to
        the result dtype (so 1e300 is inf in float32). Only with ``outside`` None or "fill":
        with another rule ValueError (conflicting options), as ``outside="fill"`` without it.
    backend : {"opencl", "numpy"}
        Default implementation: the kernels or the numpy reference.
    device : optional
        Default OpenCL device (anything :func:`clinterp.engine.get_runtime` accepts).

    Examples
    --------
    >>> import numpy as np
    >>> from clinterp import GridInterpolator
    >>> ax = [np.linspace(0, 1, 5), np.array([0.0, 0.5, 2.0])]
    >>> f = GridInterpolator(ax, ax[0][:, None] + 10 * ax[1][None, :], backend="numpy")
    >>> round(float(f([0.25, 1.0])), 12)
    10.25
    >>> float(f([0.25, 1.0], "nearest"))
    5.25
    >>> float(f([3.0, 1.0], fill_value=-1.0))
    -1.0
    """

    def __init__(
        self,
        axes: Sequence[ArrayLike],
        values: ArrayLike,
        method: str = "linear",
        *,
        outside: str | None = None,
        fill_value: float | None = None,
        backend: str = "opencl",
        device: Any = None,
    ) -> None:
        self.method = check_method(method)
        self.outside, self.fill_value = _resolve_outside(outside, fill_value)
        self.backend = check_backend(backend)
        self.device = device
        # float64 axes (validated), values in their own dtype; per-dtype copies made on demand
        dt = real_dtype(values=values)
        ax64, _ = check_grid(axes, values, np.float64)
        ax, vals = check_grid(axes, values, dt)  # decreasing axes reversed, with the values
        if self.backend == "opencl" and not 1 <= len(ax) <= 4:
            raise ValueError(
                f"the opencl backend supports grids of 1 to 4 dimensions, got {len(ax)}"
            )
        if self.method == "cubic":
            check_cubic_grid(ax64)
        self._axes64 = ax64
        self.values = vals
        self._prepared: dict[np.dtype, _PreparedGrid] = {}
        self._cubic: dict[np.dtype, _CubicGrid] = {}

    @property
    def grid(self) -> tuple[np.ndarray, ...]:
        """The node coordinates per axis (float64)."""
        return tuple(self._axes64)

    @property
    def ndim(self) -> int:
        """Number of grid dimensions N."""
        return len(self._axes64)

    @property
    def value_shape(self) -> tuple[int, ...]:
        """Trailing shape of the values at one node."""
        return self.values.shape[self.ndim :]

    def __repr__(self) -> str:
        shape = tuple(a.size for a in self._axes64)
        fill = f", fill_value={self.fill_value!r}" if self.outside == "fill" else ""
        return (
            f"GridInterpolator(grid {shape}, value_shape {self.value_shape}, "
            f"method={self.method!r}, outside={self.outside!r}{fill}, backend={self.backend!r})"
        )

    def _prep(self, dt: np.dtype) -> _PreparedGrid:
        prep = self._prepared.get(dt)
        if prep is None:
            ax, v = check_grid(self._axes64, self.values, dt)
            prep = _prepare(ax, v)
            self._prepared[dt] = prep
        return prep

    def _cubic_spline(self, dt: np.dtype) -> _CubicGrid:
        """The cubic spline's coefficients in ``dt`` (computed on first use, then cached)."""
        cub = self._cubic.get(dt)
        if cub is None:
            ax, v = check_grid(self._axes64, self.values, dt)
            cub = _CubicGrid.build(ax, v)
            self._cubic[dt] = cub
        return cub

    def __call__(
        self,
        x: ArrayLike,
        method: str | None = None,
        *,
        outside: str | None = None,
        fill_value: float | None = None,
        return_outside: bool = False,
        backend: str | None = None,
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray | tuple[np.ndarray, int]:
        """Interpolate at points ``x``.

        Parameters
        ----------
        x : array_like, shape (..., N), or tuple of N array_like
            Points (a single point of shape (N,) is accepted: the result has shape
            ``value_shape``, where scipy gives ``(1, *value_shape)``). As in scipy, a tuple of
            N coordinate arrays ``(X, Y, ...)`` that broadcast together (a meshgrid, say) is
            the points ``stack(broadcast_arrays(X, Y, ...), axis=-1)``: the result has their
            broadcast shape (a tuple of N points is read this way too; pass an array for
            points).
        method : {"linear", "nearest", "cubic"}, optional
            Overrides the constructor's method (as scipy's ``__call__(xi, method=)``).
        outside : {"raise", "extrapolate", "clamp", "nan", "fill"}, optional
            Overrides the constructor's rule; ``"fill"`` uses this call's ``fill_value`` or
            else the constructor's (ValueError when neither has one).
        fill_value : float, optional
            Overrides the fill value; given alone it selects ``outside="fill"`` for this call.
            With an ``outside`` other than "fill" in the same call: ValueError.
        return_outside : bool
            Also return the number of points outside the grid box.
        backend : {"opencl", "numpy"}, optional
            Overrides the constructor's backend.
        device : optional
            Overrides the constructor's device.
        chunk : int, optional
            Points per kernel launch (opencl; results do not depend on it).

        Returns
        -------
        values : ndarray, shape x.shape[:-1] + value_shape
            In ``result_dtype(x, values)``.
        n_outside : int
            Only with ``return_outside=True``.

        Raises
        ------
        OutsideDomainError
            ``outside="raise"`` and some points are outside the grid (before any work).
        ValueError
            Bad arguments, conflicting ``outside``/``fill_value``, ``method="cubic"`` on a grid
            with fewer than 4 nodes on an axis.

        Notes
        -----
        float32, linear: within ``(5 N + 1) * T**N * eps32 * max|values|`` of the float64
        interpolation at the same float32 inputs (``T = max(|t| + |1 - t|)`` over the cell
        coordinates ``t``: 1 inside the grid, larger when extrapolating); derived and tested in
        :mod:`clinterp.bounds` ("grid_linear").

        nearest: the value of one node, so exact; the node is bitwise scipy's choice (the
        half-way test in float64, also for float32 inputs on a device with fp64).

        float32, cubic: the coefficients ``c`` (float64 solve of the float32 grid) rounded to
        float32 cost ``eps32/2 * S``, the evaluation ``GROWTH["tensor_bspline"](N, 3N, rho) *
        eps32 * S`` (:mod:`clinterp.bounds`): within ``(GROWTH + 1/2) * eps32 * S`` of the
        float64 spline at the same float32 inputs, ``S = max|c|`` inside the box (the bases
        sum to 1 there), times ``max prod_a sum_j |N_j(x_a)|`` over the points outside, where
        ``rho = 1 + distance outside / smallest node gap``. float64: the solve is exact to a
        few ulps of ``max|c|`` (tested against scipy to 1e-12 relative).
        """
        meth = check_method(method if method is not None else self.method)
        x = _coordinate_tuple(x, self.ndim)
        if outside is None and fill_value is None:
            rule, fill = self.outside, self.fill_value
        else:
            if outside == "fill" and fill_value is None:
                fill_value = self.fill_value
            rule, fill = _resolve_outside(outside, fill_value)
        be = check_backend(backend if backend is not None else self.backend)
        dev = device if device is not None else self.device
        if not isinstance(return_outside, (bool, np.bool_)):
            raise TypeError(f"return_outside must be a bool, got {return_outside!r}")
        if chunk is not None:
            check_int(chunk, "chunk", 1)
        if meth == "cubic":
            check_cubic_grid(self._axes64)
        dt = real_dtype(x=x, values=self.values)
        if be == "numpy":
            xa = _check_points(x, self.ndim, dt)
            ax, v = check_grid(self._axes64, self.values, dt)
            if meth == "linear" and rule != "fill":
                res = grid_interpolate(ax, v, xa, rule)
            elif meth == "cubic":
                mask = outside_mask(ax, xa.reshape(-1, self.ndim))
                if rule == "raise" and mask.any():
                    raise_outside(mask)
                cub = self._cubic_spline(dt)
                res = cubic_spline_evaluate(ax, cub.t, cub.c, xa, rule, fill, mask)
            elif meth == "nearest":
                res = grid_nearest(ax, v, xa, rule, fill)
            else:
                res = grid_evaluate(ax, v, xa, meth, rule, fill)
            count = (int(np.count_nonzero(outside_mask(ax, xa.reshape(-1, self.ndim))))
                     if return_outside else -1)
        else:
            xa = _points(x, self.ndim, dt)  # finite: checked with the range, in one sweep
            if not 1 <= self.ndim <= 4:
                raise ValueError(
                    f"the opencl backend supports grids of 1 to 4 dimensions, got {self.ndim}"
                )
            if meth == "cubic":
                res, count = _evaluate_cubic(self._cubic_spline(dt), self._prep(dt), xa, rule,
                                             fill=fill, device=dev, chunk=chunk,
                                             count=return_outside)
            else:
                res, count = _evaluate(self._prep(dt), xa, rule, fill=fill, method=meth,
                                       device=dev, chunk=chunk, count=return_outside)
        return (res, count) if return_outside else res
