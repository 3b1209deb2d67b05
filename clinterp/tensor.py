"""Tensor-product Bernstein and B-spline polynomials: evaluator classes and OpenCL kernel twins.

:class:`TensorBernstein` evaluates ``P(u) = sum c[i1..iN] B_{d1,i1}(u1) ... B_{dN,iN}(uN)`` on a
box (``u = (x - lo) / (hi - lo)``); it is the kernel behind 3-D distortion correction.
:class:`TensorBSpline` is the same with B-spline bases, like :class:`scipy.interpolate.NdBSpline`.

``backend="numpy"`` uses :mod:`clinterp.reference.tensor`; ``backend="opencl"`` (the default) runs
``kernels/tensor.cl`` through :func:`clinterp.engine.launch`. The OpenCL kernels support
1 to 4 dimensions.

Both classes take weights, ``w=`` (rational tensor products: NURBS surfaces and volumes,
rational Bezier patches), evaluated homogeneously in the same kernels (one more value
component, one division per value: the ``RATIONAL`` build), and integrate over a box
(``integrate``, exact for the polynomial pieces, on the host).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import engine
from ._validate import as_real_array, check_backend, check_int, check_outside, result_dtype
from .reference.tensor import (
    _check_coefficients,
    check_box,
    check_bspline_args,
    check_nu,
    check_points,
    check_records,
    check_weights,
    homogeneous_coefficients,
    outside_mask,
    raise_if_outside,
    rational_leibniz,
    tensor_bernstein_evaluate,
    tensor_bernstein_integrate,
    tensor_bernstein_jacobian,
    tensor_bspline_evaluate,
    tensor_bspline_integrate,
    tensor_bspline_jacobian,
)

__all__ = [
    "MAX_KERNEL_DEGREE",
    "MAX_KERNEL_NDIM",
    "MAX_KERNEL_TERMS",
    "MAX_KERNEL_VALUES",
    "TensorBSpline",
    "TensorBernstein",
    "tensor_bernstein_correct_cl",
    "tensor_bernstein_evaluate_cl",
    "tensor_bspline_evaluate_cl",
]

#: the OpenCL kernels handle 1..MAX_KERNEL_NDIM dimensions (the numpy reference: any)
MAX_KERNEL_NDIM = 4
#: largest degree per axis the kernels are compiled for (loops are unrolled at compile time)
MAX_KERNEL_DEGREE = 20
#: value components computed per launch; larger value shapes are split into groups of this size
MAX_KERNEL_VALUES = 16
#: largest number of coefficients per component, prod(degree + 1), the kernels accept (their
#: contraction is unrolled at compile time: 3-D degree 20 is 9261 terms and compiles in seconds)
MAX_KERNEL_TERMS = 10000
#: unrolled multiply-adds per program: value groups shrink so that terms * group stays below this
_UNROLL_BUDGET = 4096


def _private_bytes(degrees: tuple[int, ...], nv: int, lanes: int, itemsize: int) -> int:
    """Upper bound of one work-item's private arrays in tensor.cl (``lanes`` points): the
    coordinates, the basis values and derivatives per axis, the contraction's accumulators per
    level and the lane-transposing scratch of the loads and stores."""
    ndim = len(degrees)
    vectors = (4 * ndim + 2 * sum(d + 1 for d in degrees) + 4 * nv * (ndim + 1)
               + 2 * nv * ndim + 8)
    return vectors * lanes * itemsize


def _check_kernel_shape(ndim: int, degrees: tuple[int, ...]) -> None:
    if ndim > MAX_KERNEL_NDIM:
        raise ValueError(
            f"the OpenCL kernels support 1 to {MAX_KERNEL_NDIM} dimensions, got N={ndim}; "
            "use backend='numpy' for more"
        )
    for a, d in enumerate(degrees):
        if d > MAX_KERNEL_DEGREE:
            raise ValueError(
                f"the OpenCL kernels support degrees up to {MAX_KERNEL_DEGREE} per axis, got "
                f"degree {d} on axis {a}; use backend='numpy'"
            )
    terms = int(np.prod([d + 1 for d in degrees], dtype=np.int64))
    if terms > MAX_KERNEL_TERMS:
        raise ValueError(
            f"the OpenCL kernels support at most {MAX_KERNEL_TERMS} coefficients per value "
            f"component (prod(degree + 1)), got {terms} for degrees {tuple(degrees)}; "
            "use backend='numpy'"
        )


def _check_chunk(chunk: Any) -> int | None:
    return None if chunk is None else check_int(chunk, "chunk", 1)


def tensor_bernstein_evaluate_cl(
    c: ArrayLike,
    lo: ArrayLike,
    hi: ArrayLike,
    x: ArrayLike,
    outside: str = "extrapolate",
    *,
    w: ArrayLike | None = None,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.tensor.tensor_bernstein_evaluate` (values).

    Parameters
    ----------
    c, lo, hi, x, outside
        As in the reference (``N = len(lo)`` must be 1 to 4).
    w : array_like, shape (K_1, ..., K_N), optional
        Weights of a rational polynomial: the kernel contracts the homogeneous coefficients
        ``[w c, w]`` and divides once per value (RATIONAL build).
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts.
    chunk : int, optional
        Points per launch chunk (results do not depend on it).
    stats : dict, optional
        Filled with the launcher's ``kernel_s``, ``chunks``, ``chunk`` and with ``n_outside``, the
        number of points outside the box, counted by the kernel (only when ``stats`` is given).

    Returns
    -------
    ndarray
        Shape ``x.shape[:-1] + c.shape[N:]``.
    """
    lo, hi = check_box(lo, hi)
    ndim = lo.size
    c = _check_coefficients(c, ndim)
    outside = check_outside(outside)
    ww = None if w is None else check_weights(w, c.shape[:ndim])
    x = check_points(x, ndim)
    chunk = _check_chunk(chunk)
    return _bernstein_cl(c, lo, hi, x, outside, device, chunk, stats, w=ww)


def tensor_bernstein_correct_cl(
    c: ArrayLike,
    lo: ArrayLike,
    hi: ArrayLike,
    x: ArrayLike,
    outside: str = "extrapolate",
    clamp_point: bool = False,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.tensor.tensor_bernstein_correct`: ``x + D(x)``.

    The kernel takes the local coordinate ``x - lo`` as ``(x - o_hi) - o_lo`` with the box's
    corner split into two numbers of the points' dtype (``o_hi = fl(lo)``,
    ``o_lo = fl(lo - o_hi)``, computed in float64 here), so float32 points far from the origin
    lose nothing before the displacement is evaluated; the displacement is then added to the
    point in its own dtype.

    Parameters
    ----------
    c, lo, hi, x, outside, clamp_point
        As in the reference (``N = len(lo)`` must be 1 to 4, ``c.shape[N:] == (N,)``).
    device, chunk, stats
        As in :func:`tensor_bernstein_evaluate_cl`.

    Returns
    -------
    ndarray
        Shape and dtype of ``x`` (float32 stays float32).
    """
    lo, hi = check_box(lo, hi)
    ndim = lo.size
    c = _check_coefficients(c, ndim)
    if c.shape[ndim:] != (ndim,):
        raise ValueError(f"a displacement field in {ndim}-D needs c of shape (K_1, ..., K_N, "
                         f"{ndim}), got {c.shape}")
    outside = check_outside(outside)
    x = check_points(x, ndim)
    chunk = _check_chunk(chunk)
    return _bernstein_cl(c, lo, hi, x, outside, device, chunk, stats, disp=True,
                         clamp_point=bool(clamp_point))


def displacement_box(lo: np.ndarray, hi: np.ndarray, dtype: Any) -> np.ndarray:
    """The box table of the displacement kernels, in ``dtype``: ``o_hi, o_lo, w, lo, hi``.

    ``o_hi = fl(lo)`` and ``o_lo = fl(lo - o_hi)`` split the origin so that ``(x - o_hi) - o_lo``
    is ``x - lo`` to an ulp of the result; ``w = fl(hi - lo)``.
    """
    dt = np.dtype(dtype)
    o_hi = lo.astype(dt)
    o_lo = (lo - o_hi.astype(np.float64)).astype(dt)
    w = (hi - lo).astype(dt)
    return np.concatenate([o_hi, o_lo, w, lo.astype(dt), hi.astype(dt)])


def _bernstein_cl(
    c: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    x: np.ndarray,
    outside: str,
    device: Any,
    chunk: int | None,
    stats: dict | None,
    disp: bool = False,
    clamp_point: bool = False,
    jac: bool = False,
    w: np.ndarray | None = None,
) -> Any:
    """The kernel launch of :func:`tensor_bernstein_evaluate_cl` (and of the displacement
    twin, ``disp=True``) on validated arguments; with ``jac``, ``(values, jacobian)``; with
    weights ``w`` (not with ``disp``), the rational polynomial (RATIONAL build)."""
    ndim = lo.size
    degrees = tuple(s - 1 for s in c.shape[:ndim])
    vshape = c.shape[ndim:]
    nv = int(np.prod(vshape, dtype=np.int64))
    _check_kernel_shape(ndim, degrees)
    rational = w is not None
    if rational and disp:
        raise ValueError("a displacement field cannot be rational (w must be None with disp)")
    # a displacement is added to the points in their dtype (float32 stays float32)
    dtype = result_dtype(x) if disp else (result_dtype(x, c, w) if rational
                                          else result_dtype(x, c))
    rt = engine.get_runtime(device)
    rt.check_dtype(dtype)
    xf = x.reshape(-1, ndim).astype(dtype, copy=False)
    if outside == "raise":
        raise_if_outside(xf.astype(np.float64) if disp else xf, lo, hi)
        outside = "extrapolate"
    count = stats is not None
    n = xf.shape[0]
    lay = rt.layout("tensor_bernstein", dtype)
    lanes = lay.lanes
    if stats is not None:
        stats.update(kernel_s=0.0, chunks=0, chunk=0, n_outside=0)
    shape = (*x.shape[:-1], *vshape)
    if nv == 0 or n == 0:
        if count and n:
            assert stats is not None
            stats["n_outside"] = int(np.count_nonzero(outside_mask(xf, lo, hi)))
        empty = np.empty(shape, dtype=dtype)
        return (empty, np.empty((*shape, ndim), dtype=dtype)) if jac else empty
    box = displacement_box(lo, hi, dtype) if disp else np.concatenate([lo, hi]).astype(dtype)
    table = _coefficient_table(c, w, ndim, nv, dtype)
    parts = []
    jparts = []
    # the Jacobian kernel does about twice the multiply-adds per coefficient and component
    groups = [(0, nv)] if disp else _value_groups(nv, table.shape[0] * (2 if jac else 1),
                                                  reserve=int(rational))
    for g, (v0, v1) in enumerate(groups):
        defines = {"KIND": 0, "NDIM": ndim, "NV": v1 - v0, "DISP": int(disp), "JAC": int(jac),
                   "LANES": lanes}
        coef = _group_coefficients(table, v0, v1, nv, rational, dtype, defines)
        for a, d in enumerate(degrees):
            defines[f"D{a}"] = d
        prog = rt.program("tensor", dtype, defines)
        # the flags are written only when counting (np.empty: untouched pages cost nothing)
        outputs: list[tuple[tuple[int, ...], Any]] = [((v1 - v0,), dtype)]
        if jac:
            outputs.append(((v1 - v0, ndim), dtype))
        outputs.append(((), np.uint8))
        part_stats: dict = {}
        res = engine.launch(
            rt, prog, "tensor_bernstein", n=n, inputs=[xf], outputs=outputs,
            consts=[coef.reshape(-1), box],
            scalars=[np.int32(engine.OUTSIDE_CODES[outside]), np.int32(count and g == 0),
                     np.int32(clamp_point)],
            chunk=chunk, points_per_item=lanes, local_size=lay.local_size,
            private_bytes=_private_bytes(degrees, v1 - v0, lanes, dtype.itemsize),
            stats=part_stats,
        )
        _merge_stats(stats, part_stats)
        if count and g == 0:
            assert stats is not None
            stats["n_outside"] = int(np.count_nonzero(res[-1]))
        parts.append(res[0])
        if jac:
            jparts.append(res[1])
    out = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
    if not jac:
        return out.reshape(shape)
    jout = jparts[0] if len(jparts) == 1 else np.concatenate(jparts, axis=1)
    return out.reshape(shape), jout.reshape((*shape, ndim))


def tensor_bernstein_records_cl(
    c: ArrayLike,
    lo: ArrayLike,
    hi: ArrayLike,
    records: np.ndarray,
    record_length: int,
    scales: ArrayLike,
    offsets: ArrayLike,
    out_scales: ArrayLike,
    out_offsets: ArrayLike,
    outside: str = "extrapolate",
    *,
    displacement: bool = False,
    clamp_point: bool = False,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OpenCL twin of :func:`clinterp.reference.tensor.tensor_bernstein_records`.

    The kernel reads the X/Y/Z fields of the packed records, converts them, evaluates and writes
    the rounded results back, all in float64 (the same bits as the reference: the conversions
    are not contracted into fused multiply-adds), so the host only moves bytes.

    Parameters
    ----------
    c, lo, hi, records, record_length, scales, offsets, out_scales, out_offsets, outside
        As in the reference (3-D -> 3-D, degrees up to :data:`MAX_KERNEL_DEGREE`).
    displacement, clamp_point
        As in the reference.
    device, chunk, stats
        As in :func:`tensor_bernstein_evaluate_cl`.

    Returns
    -------
    flags, lo, hi
        As the reference's (the bounds from one row per work-item, reduced here).
    """
    rec, L, conv = check_records(records, record_length, scales, offsets, out_scales,
                                 out_offsets)
    if outside not in ("extrapolate", "clamp"):
        raise ValueError(f"outside must be 'extrapolate' or 'clamp' here, got {outside!r}")
    lo, hi = check_box(lo, hi)
    if lo.size != 3:
        raise ValueError(f"the box must be 3-D, got {lo.size}-D")
    c = _check_coefficients(c, 3)
    if c.shape[3:] != (3,):
        raise ValueError(f"c must have shape (K0, K1, K2, 3), got {c.shape}")
    degrees = tuple(k - 1 for k in c.shape[:3])
    _check_kernel_shape(3, degrees)
    chunk = _check_chunk(chunk)
    rt = engine.get_runtime(device)
    dtype = np.dtype(np.float64)
    rt.check_dtype(dtype)
    defines = {"KIND": 2, "NDIM": 3, "NV": 3, "D0": degrees[0], "D1": degrees[1],
               "D2": degrees[2], "DISP": int(bool(displacement))}
    lay = rt.layout("tensor_records", dtype)
    defines["LANES"] = lay.lanes
    box = (displacement_box(lo, hi, dtype) if displacement
           else np.concatenate([lo, hi]).astype(np.float64))
    prog = rt.program("tensor", dtype, defines)
    n = rec.shape[0]
    flags, bounds = engine.launch(
        rt, prog, "tensor_bernstein_records", n=n, inouts=[rec],
        outputs=[((), np.uint8), ((6,), np.int32, "item")],
        consts=[np.ascontiguousarray(c, np.float64).reshape(-1),
                box, conv],
        scalars=[np.int32(engine.OUTSIDE_CODES[outside]), np.int32(1),
                 np.int32(bool(clamp_point)), np.int32(L)],
        chunk=chunk, points_per_item=lay.lanes, local_size=lay.local_size,
        private_bytes=_private_bytes(degrees, 3, lay.lanes, 8),
        stats=stats,
    )
    if n == 0:
        return flags, np.full(3, 2**31 - 1, np.int64), np.full(3, -(2**31), np.int64)
    return (flags, bounds[:, :3].min(axis=0).astype(np.int64),
            bounds[:, 3:].max(axis=0).astype(np.int64))


def _value_groups(nv: int, terms: int, reserve: int = 0) -> list[tuple[int, int]]:
    """Split ``nv`` value components into launches of at most :data:`MAX_KERNEL_VALUES`, fewer
    when the polynomial has many terms (the unrolled kernel stays a few thousand FMAs long);
    ``reserve`` components per launch are kept for extra ones (the weight of a rational
    build)."""
    g = max(1, min(MAX_KERNEL_VALUES, _UNROLL_BUDGET // max(1, terms)) - reserve)
    return [(v, min(nv, v + g)) for v in range(0, nv, g)]


def _coefficient_table(c: np.ndarray, w: np.ndarray | None, ndim: int, nv: int,
                       dtype: np.dtype) -> np.ndarray:
    """The coefficients of a launch as a (terms, components) table: ``c`` in ``dtype``, or
    with weights the homogeneous ``[w c, w]`` (float64, rounded once per value group by
    :func:`_group_coefficients`)."""
    if w is not None:
        return homogeneous_coefficients(c, w, ndim).reshape(-1, nv + 1)
    return c.astype(dtype, copy=False).reshape(-1, nv)


def _group_coefficients(table: np.ndarray, v0: int, v1: int, nv: int, rational: bool,
                        dtype: np.dtype, defines: dict) -> np.ndarray:
    """Components ``v0:v1`` of :func:`_coefficient_table`, contiguous in ``dtype``; a
    rational build takes one more component, the weight ``W`` (``NV`` one larger and
    ``RATIONAL`` set in ``defines``: the kernel writes ``v1 - v0`` quotients)."""
    if not rational:
        return np.ascontiguousarray(table[:, v0:v1])
    defines["NV"] = v1 - v0 + 1
    defines["RATIONAL"] = 1
    return np.concatenate([table[:, v0:v1], table[:, nv:]], axis=1).astype(dtype)


def _merge_stats(stats: dict | None, part: dict) -> None:
    """Accumulate one launch's stats (kernel time, chunks) into the caller's dict."""
    if stats is None:
        return
    stats["kernel_s"] = stats.get("kernel_s", 0.0) + part.get("kernel_s", 0.0)
    stats["chunks"] = stats.get("chunks", 0) + part.get("chunks", 0)
    stats["chunk"] = part.get("chunk", 0)


def tensor_bspline_evaluate_cl(
    t: tuple[ArrayLike, ...] | list[ArrayLike],
    c: ArrayLike,
    k: int | tuple[int, ...],
    x: ArrayLike,
    extrapolate: bool = True,
    *,
    w: ArrayLike | None = None,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """OpenCL twin of :func:`clinterp.reference.tensor.tensor_bspline_evaluate` (values).

    Parameters
    ----------
    t, c, k, x, extrapolate
        As in the reference (``N = len(t)`` must be 1 to 4).
    w : array_like, shape (n_1, ..., n_N), optional
        Weights of a rational tensor B-spline (NURBS): the kernel contracts the homogeneous
        coefficients ``[w c, w]`` and divides once per value (RATIONAL build).
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts.
    chunk : int, optional
        Points per launch chunk (results do not depend on it).
    stats : dict, optional
        Filled with the launcher's ``kernel_s``, ``chunks`` and ``chunk``.

    Returns
    -------
    ndarray
        Shape ``x.shape[:-1] + c.shape[N:]``.
    """
    t, c, ks = check_bspline_args(t, c, k)
    ndim = len(t)
    if not isinstance(extrapolate, (bool, np.bool_)):
        raise TypeError(f"extrapolate must be a bool, got {extrapolate!r}")
    ww = None if w is None else check_weights(w, c.shape[:ndim])
    x = check_points(x, ndim)
    chunk = _check_chunk(chunk)
    return _bspline_cl(t, c, ks, x, bool(extrapolate), device, chunk, stats, w=ww)


def _bspline_cl(
    t: tuple[np.ndarray, ...],
    c: np.ndarray,
    ks: tuple[int, ...],
    x: np.ndarray,
    extrapolate: bool,
    device: Any,
    chunk: int | None,
    stats: dict | None,
    jac: bool = False,
    w: np.ndarray | None = None,
) -> Any:
    """The kernel launch of :func:`tensor_bspline_evaluate_cl` on validated arguments; with
    ``jac``, ``(values, jacobian)`` from one pass; with weights ``w``, the rational spline."""
    ndim = len(t)
    vshape = c.shape[ndim:]
    nv = int(np.prod(vshape, dtype=np.int64))
    _check_kernel_shape(ndim, ks)
    rational = w is not None
    dtype = result_dtype(x, c, w) if rational else result_dtype(x, c)
    rt = engine.get_runtime(device)
    rt.check_dtype(dtype)
    xf = x.reshape(-1, ndim).astype(dtype, copy=False)
    meta = np.zeros(3 * ndim, dtype=np.int32)
    degrees = {}
    off = 0
    for a in range(ndim):
        n_a = c.shape[a]
        last = n_a - 1  # the last non-empty interval t[last] < t[last + 1]
        while t[a][last] == t[a][last + 1]:
            last -= 1
        degrees[f"BK{a}"] = ks[a]
        meta[3 * a : 3 * a + 3] = (n_a, last, off)
        off += t[a].size
    if stats is not None:
        stats.update(kernel_s=0.0, chunks=0, chunk=0)
    shape = (*x.shape[:-1], *vshape)
    if nv == 0 or xf.shape[0] == 0:
        empty = np.empty(shape, dtype=dtype)
        return (empty, np.empty((*shape, ndim), dtype=dtype)) if jac else empty
    knot_tables = [np.concatenate(t).astype(dtype)]
    pairs = False
    if dtype == np.float32:
        # knots float32 cannot hold become compensated pairs (kernels/tensor.cl, TBS_PAIRS)
        from .bspline import _knot_pairs

        split = [_knot_pairs(ta) for ta in t]
        lo_parts = np.concatenate([sp[1] for sp in split])
        if lo_parts.any():
            pairs = True
            knot_tables = [np.concatenate([sp[0] for sp in split]), lo_parts]
    table = _coefficient_table(c, w, ndim, nv, dtype)
    parts, jparts = [], []
    terms = int(np.prod([k + 1 for k in ks])) * (2 if jac else 1)
    for v0, v1 in _value_groups(nv, terms, reserve=int(rational)):
        part_stats: dict = {}
        defines = {"KIND": 1, "NDIM": ndim, "NV": v1 - v0, "JAC": int(jac),
                   "TBS_PAIRS": int(pairs), **degrees}
        coef = _group_coefficients(table, v0, v1, nv, rational, dtype, defines)
        prog = rt.program("tensor", dtype, defines)
        outputs: list[tuple[tuple[int, ...], Any]] = [((v1 - v0,), dtype)]
        if jac:
            outputs.append(((v1 - v0, ndim), dtype))
        res = engine.launch(
            rt, prog, "tensor_bspline", n=xf.shape[0], inputs=[xf],
            outputs=outputs,
            consts=[coef.reshape(-1), *knot_tables, meta],
            scalars=[np.int32(bool(extrapolate))], chunk=chunk,
            local_size=rt.layout("tensor_bspline", dtype).local_size,
            private_bytes=_private_bytes(tuple(ks), v1 - v0, 1, dtype.itemsize),
            stats=part_stats,
        )
        _merge_stats(stats, part_stats)
        parts.append(res[0])
        if jac:
            jparts.append(res[1])
    out = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
    if not jac:
        return out.reshape(shape)
    jout = jparts[0] if len(jparts) == 1 else np.concatenate(jparts, axis=1)
    return out.reshape(shape), jout.reshape((*shape, ndim))


def bernstein_derivative_coefficients(
    c: np.ndarray, lo: np.ndarray, hi: np.ndarray, nu: tuple[int, ...]
) -> np.ndarray:
    """Coefficients of ``d^nu P / dx^nu`` in the Bernstein basis of degrees ``d_a - nu_a`` on the
    same box: ``nu_a`` times ``c' = d (c[1:] - c[:-1]) / (hi - lo)`` along axis ``a`` (float64);
    an order above the degree gives the zero polynomial of degree 0 on that axis."""
    out = np.asarray(c, dtype=np.float64)
    for a, m in enumerate(nu):
        for _ in range(m):
            d = out.shape[a] - 1
            if d == 0:
                shape = list(out.shape)
                shape[a] = 1
                out = np.zeros(shape)
                break
            out = d * np.diff(out, axis=a) / (hi[a] - lo[a])
    return out


def _zero_clamped(vals: np.ndarray, x: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  axes: Any, nd: int) -> np.ndarray:
    """Zero the rows of ``vals`` whose point is outside ``[lo, hi]`` on one of ``axes`` (the
    derivative of a clamped polynomial along a clamped axis). ``vals``: ``(m, *rest)``."""
    axes = [a for a in axes]
    if not axes:
        return vals
    x64 = x.reshape(-1, nd).astype(np.float64)
    bad = ((x64[:, axes] < lo[axes]) | (x64[:, axes] > hi[axes])).any(axis=1)
    if bad.any():
        vals = np.array(vals, copy=True)
        vals.reshape(bad.size, -1)[bad] = 0.0
    return vals


def _drop_null_basis(t: np.ndarray, c: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Remove the basis functions with an empty support (``t[i] == t[i + k + 1]``: a derivative
    of a spline with a knot of multiplicity ``k + 1`` has one of multiplicity ``k' + 2``), with
    one copy of that knot: the same spline, on knots every evaluator accepts."""
    while True:
        if t.size <= k + 1:
            return t, c
        empty = np.flatnonzero(t[k + 1 :] == t[: -(k + 1)])
        if empty.size == 0:
            return t, c
        i = int(empty[0])
        t = np.delete(t, i)
        c = np.delete(c, i, axis=0)


class TensorBernstein:
    """Tensor-product Bernstein polynomial on a box.

    ``P(x) = sum_{i1..iN} c[i1, .., iN] B_{d1,i1}(u1) ... B_{dN,iN}(uN)`` with
    ``u = (x - lo) / (hi - lo)`` and ``d_a = c.shape[a] - 1``.

    Parameters
    ----------
    c : array_like, shape (d1+1, ..., dN+1, *value_shape)
        Coefficients; the leading N axes index the basis, the rest is the value shape.
    lo, hi : array_like, shape (N,), optional
        The box (``lo < hi`` on every axis); both or neither. Default: the unit box.
    ndim : int, optional
        N when no box is given (default ``w.ndim`` with weights, else ``c.ndim``: scalar
        values).
    backend : {"opencl", "numpy"}
        Default implementation for calls.
    device : optional
        Default OpenCL device (see :func:`clinterp.engine.get_runtime`).
    w : array_like, shape (d1+1, ..., dN+1), optional
        Weights (finite, > 0) of a rational tensor product (a rational Bezier surface or
        volume): ``R(x) = sum w c B / sum w B``. The kernels contract the homogeneous
        coefficients ``[w c, w]`` (one more value component) and divide once per value;
        derivatives by the quotient rule (:meth:`jacobian`) or the generalised Leibniz rule
        (``nu=``, any orders); :meth:`derivative` and :meth:`integrate` are polynomial only.

    Attributes
    ----------
    c : ndarray
        The coefficients (float32 if given as float32, else float64).
    w : ndarray or None
        The weights (None: polynomial).
    lo, hi : ndarray
        The box, float64.
    degrees : tuple of int
        Degree per axis.
    ndim : int
        Number of dimensions N.
    value_shape : tuple of int
        Shape of one value.

    Examples
    --------
    >>> import numpy as np
    >>> from clinterp import TensorBernstein
    >>> p = TensorBernstein(np.ones((6, 6, 6, 3)), lo=[0, 0, 0], hi=[2, 2, 2])
    >>> p(np.array([[1.0, 1.0, 1.0]]), backend="numpy")
    array([[1., 1., 1.]])
    """

    def __init__(
        self,
        c: ArrayLike,
        lo: ArrayLike | None = None,
        hi: ArrayLike | None = None,
        *,
        ndim: int | None = None,
        backend: str = "opencl",
        device: Any = None,
        w: ArrayLike | None = None,
    ) -> None:
        self.backend = check_backend(backend)
        self.device = device
        if (lo is None) != (hi is None):
            raise ValueError("lo and hi must be given together (or neither, for the unit box)")
        carr = as_real_array(c, "c")
        if lo is not None:
            lo_, hi_ = check_box(lo, hi)  # type: ignore[arg-type]
            n = lo_.size
            if ndim is not None and check_int(ndim, "ndim", 1) != n:
                raise ValueError(f"ndim={ndim} contradicts the box of {n} dimension(s)")
        else:
            if ndim is not None:
                n = check_int(ndim, "ndim", 1)
            else:  # scalar values, or as many axes as the weights have
                n = np.ndim(w) if w is not None else carr.ndim
            if n < 1:
                raise ValueError(
                    f"c must have at least 1 dimension, got shape {carr.shape}"
                )
            lo_, hi_ = np.zeros(n), np.ones(n)
        self.c = _check_coefficients(carr, n)
        self.w = None if w is None else check_weights(w, self.c.shape[:n])
        self.lo, self.hi = lo_, hi_
        self.ndim = n
        self.degrees = tuple(int(s) - 1 for s in self.c.shape[:n])
        self.value_shape = tuple(int(s) for s in self.c.shape[n:])

    def __repr__(self) -> str:
        return (
            f"TensorBernstein(degrees={self.degrees}, value_shape={self.value_shape}, "
            f"lo={self.lo.tolist()}, hi={self.hi.tolist()}"
            + (", rational)" if self.w is not None else ")")
        )

    def integrate(self, lo: ArrayLike | None = None, hi: ArrayLike | None = None) -> np.ndarray:
        """The integral of the polynomial over the axis-aligned box ``[lo, hi]``.

        Exact up to rounding (:func:`clinterp.reference.tensor.tensor_bernstein_integrate`):
        per axis the integrals of the Bernstein basis from its antiderivative in Bernstein form
        (one degree higher, a cumulative sum), then one contraction with ``c``, in float64 on
        the host (no kernel: it costs ``O(prod(d_a + 1))``).

        Parameters
        ----------
        lo, hi : array_like, shape (N,), optional
            The integration box, both or neither (default: the polynomial's box, the whole
            domain). Beyond the polynomial's box the polynomial is extended; ``hi_a < lo_a``
            counts that axis negatively (oriented, like
            :meth:`scipy.interpolate.BSpline.integrate`).

        Returns
        -------
        ndarray
            Shape ``value_shape`` (a displacement field gives its "mass" per component);
            float32 for float32 ``c``, else float64 (rounded once).

        Raises
        ------
        NotImplementedError
            For a rational polynomial (``w`` given): its integral is not that of a polynomial.
        """
        if self.w is not None:
            raise NotImplementedError(
                "integrate() of a rational tensor product (w given) is not implemented: "
                "sum w c B / sum w B is not a polynomial; integrate a polynomial "
                "(w=None) or use a quadrature of the values")
        return tensor_bernstein_integrate(self.c, self.lo, self.hi, lo, hi)

    def derivative(self, nu: Any) -> TensorBernstein:
        """The partial derivative ``d^|nu| P / dx_1^nu_1 ... dx_N^nu_N`` as a polynomial.

        Parameters
        ----------
        nu : sequence of N int
            Order per axis (>= 0).

        Returns
        -------
        TensorBernstein
            Degrees ``max(d_a - nu_a, 0)``, the same box, backend and device; coefficients in
            the dtype of ``c`` (formed in float64, rounded once).

        Raises
        ------
        NotImplementedError
            For a rational polynomial: evaluate its derivatives with ``self(x, nu=)``.
        """
        nus = check_nu(nu, self.ndim)
        if self.w is not None:
            raise NotImplementedError(
                "derivative() of a rational tensor product (w given) is not a polynomial of "
                "this form; evaluate the derivatives with self(x, nu=...) or self.jacobian(x)")
        c = bernstein_derivative_coefficients(self.c, self.lo, self.hi, nus)
        return TensorBernstein(c.astype(self.c.dtype), self.lo, self.hi, ndim=self.ndim,
                               backend=self.backend, device=self.device)

    def jacobian(
        self,
        x: ArrayLike,
        *,
        outside: str = "extrapolate",
        return_values: bool = False,
        backend: str | None = None,
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """All first partial derivatives at ``x``, in one kernel pass with the values.

        The basis derivatives come from the same triangle as the basis
        (``d/du B_{k,d} = d (B_{k-1,d-1} - B_{k,d-1})``), and the values and the N partials are
        contracted together: about twice the multiply-adds of the values alone.

        Parameters
        ----------
        x : array_like, shape (..., N)
            Points.
        outside : {"extrapolate", "clamp", "nan", "raise"}
            As in :meth:`__call__`; under ``"clamp"`` the partial along an axis on which the
            point is clamped is 0 (the clamped polynomial is constant along it).
        return_values : bool
            Also return the values (computed in the same pass).
        backend, device, chunk
            As in :meth:`__call__`.

        Returns
        -------
        jacobian : ndarray
            Shape ``x.shape[:-1] + value_shape + (N,)``: ``[..., a] = dP/dx_a``.
        values : ndarray
            Only with ``return_values=True``, first: ``(values, jacobian)``.

        Notes
        -----
        float32 partials are within about ``GROWTH * eps32 * max|c'|`` of the float64 ones,
        ``c'`` the derivative coefficients ``d (c_{k+1} - c_k) / (hi - lo)``, with the growth
        constant of the values (:mod:`clinterp.bounds`, "tensor_bernstein").

        Rational (``w``): the kernel contracts ``(A, W)`` and their partials together and
        writes ``(dA/dx_a - R dW/dx_a) / W``. float32: the homogeneous values and partials
        carry the polynomial bounds ``e(.) = G eps32 S`` (``S``: ``max|w c|``, ``max w`` and
        the maxima of their derivative coefficients), which the quotient propagates to first
        order as ``(e(A_a) + |W_a| e(R) + |R| e(W_a) + |J_a| e(W)) / |W(x)| + 2 eps32 |J_a|``,
        ``e(R)`` the value bound of :meth:`__call__` (tests/test_tensor_nurbs.py holds the
        kernels to it).
        """
        backend = check_backend(backend if backend is not None else self.backend)
        device = device if device is not None else self.device
        outside = check_outside(outside)
        if not isinstance(return_values, (bool, np.bool_)):
            raise TypeError(f"return_values must be a bool, got {return_values!r}")
        chunk = _check_chunk(chunk)
        x = check_points(x, self.ndim)
        if backend == "numpy":
            vals, jac = tensor_bernstein_jacobian(self.c, self.lo, self.hi, x, outside,
                                                  w=self.w)
        else:
            vals, jac = _bernstein_cl(self.c, self.lo, self.hi, x, outside, device, chunk,
                                      None, jac=True, w=self.w)
        return (vals, jac) if return_values else jac

    def __call__(
        self,
        x: ArrayLike,
        *,
        nu: Any = None,
        outside: str = "extrapolate",
        return_outside: bool = False,
        backend: str | None = None,
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray | tuple[np.ndarray, int]:
        """Evaluate at the points ``x`` (or a partial derivative there).

        Parameters
        ----------
        x : array_like, shape (..., N)
            Points (not scaled: the box is applied here).
        nu : sequence of N int, optional
            Orders of a partial derivative per axis, with respect to ``x``
            (like ``scipy.interpolate.NdBSpline(...)(x, nu=)``): the kernels evaluate the
            derivative polynomial (:meth:`derivative`), the reference differentiates the basis.
            Under ``outside="clamp"``, 0 for points clamped on an axis with ``nu_a > 0``.
        outside : {"extrapolate", "clamp", "nan", "raise"}
            Points outside the box: evaluate the polynomial there, clamp ``u`` to ``[0, 1]``, give
            NaN, or raise :class:`~clinterp.errors.OutsideDomainError` before any work.
        return_outside : bool
            Also return the number of points outside the box.
        backend : {"opencl", "numpy"}, optional
            Overrides the object's backend.
        device : optional
            Overrides the object's device.
        chunk : int, optional
            Points per kernel launch (OpenCL); results do not depend on it.

        Returns
        -------
        values : ndarray
            Shape ``x.shape[:-1] + value_shape``.
        n_outside : int
            Only with ``return_outside=True``.

        Notes
        -----
        float32: within ``GROWTH * eps32 * S`` of the float64 evaluation at the same float32
        points and coefficients, ``GROWTH = (dsum (13 + 4R) + N) / 2 + 1`` (``dsum`` the sum of
        the degrees, ``R = max(|lo|, |hi|) / (hi - lo)`` from rounding the box, ``S = max|c|``
        inside the box): derived in :mod:`clinterp.bounds` ("tensor_bernstein") and tested. For a
        correction field at large coordinates use :class:`~clinterp.DistortionModel`, which
        evaluates a displacement in the box's frame and is exact to an ulp.

        Rational (``w``): values by one division ``A / W`` in the kernel; any ``nu`` by the
        generalised Leibniz rule from the homogeneous derivatives ``D^m (A, W)``, ``m <= nu``
        (``prod(nu_a + 1)`` kernel passes, combined in float64 on the host). float32 values
        are within ``eps32 ((G + 1) S_A + |R| G S_W) / |W(x)| + eps32 |R|`` of the float64
        evaluation, ``G`` the growth above, ``S_A = max|w c|``, ``S_W = max w`` (times the
        bases' growth outside the box); inside the box ``W(x) >= min w`` and
        ``|R| <= max|c|``.
        """
        backend = check_backend(backend if backend is not None else self.backend)
        device = device if device is not None else self.device
        outside = check_outside(outside)
        if not isinstance(return_outside, (bool, np.bool_)):
            raise TypeError(f"return_outside must be a bool, got {return_outside!r}")
        chunk = _check_chunk(chunk)
        nus = check_nu(nu, self.ndim)
        x = check_points(x, self.ndim)
        if self.w is not None:
            return self._call_rational(x, nus, outside, bool(return_outside), backend, device,
                                       chunk)
        if backend == "numpy":
            vals = tensor_bernstein_evaluate(self.c, self.lo, self.hi, x, outside, nu=nus)
            if not return_outside:
                return vals
            xd = x.astype(result_dtype(x, self.c), copy=False)
            return vals, int(np.count_nonzero(outside_mask(xd, self.lo, self.hi)))
        c = self.c
        if any(nus):
            c = bernstein_derivative_coefficients(self.c, self.lo, self.hi, nus).astype(
                self.c.dtype)
        stats: dict | None = {} if return_outside else None
        vals = _bernstein_cl(c, self.lo, self.hi, x, outside, device, chunk, stats)
        if outside == "clamp" and any(nus):
            vals = _zero_clamped(vals, x, self.lo, self.hi,
                                 [a for a in range(self.ndim) if nus[a]], self.ndim)
        if not return_outside:
            return vals
        assert stats is not None
        return vals, stats["n_outside"]

    def _call_rational(self, x: np.ndarray, nus: tuple[int, ...], outside: str,
                       return_outside: bool, backend: str, device: Any,
                       chunk: int | None) -> np.ndarray | tuple[np.ndarray, int]:
        """:meth:`__call__` with weights, on validated arguments."""
        assert self.w is not None
        dtype = result_dtype(x, self.c, self.w)
        lo, hi, nd = self.lo, self.hi, self.ndim
        stats: dict | None = None
        if backend == "numpy":
            vals = tensor_bernstein_evaluate(self.c, lo, hi, x, outside, nu=nus, w=self.w)
        elif not any(nus):
            stats = {} if return_outside else None
            vals = _bernstein_cl(self.c, lo, hi, x, outside, device, chunk, stats, w=self.w)
        else:
            if outside == "raise":
                raise_if_outside(x.astype(dtype, copy=False), lo, hi)
                outside = "extrapolate"
            h = homogeneous_coefficients(self.c, self.w, nd)
            rule = outside

            def hm(m: tuple[int, ...]) -> np.ndarray:
                hc = bernstein_derivative_coefficients(h, lo, hi, m) if any(m) else h
                v = _bernstein_cl(hc.astype(dtype), lo, hi, x, rule, device, chunk, None)
                if rule == "clamp" and any(m):
                    v = _zero_clamped(v, x, lo, hi, [a for a in range(nd) if m[a]], nd)
                return np.asarray(v)

            vals = rational_leibniz(hm, nus).reshape(
                (*x.shape[:-1], *self.value_shape)).astype(dtype)
        if not return_outside:
            return vals
        if stats is not None:
            return vals, stats["n_outside"]
        xd = x.astype(dtype, copy=False)
        return vals, int(np.count_nonzero(outside_mask(xd, lo, hi)))


class TensorBSpline:
    """Tensor-product B-spline, like :class:`scipy.interpolate.NdBSpline`.

    Parameters
    ----------
    t : tuple of N array_like
        Knot vectors in the standard convention, ``len(t[a]) == c.shape[a] + k[a] + 1``.
    c : array_like, shape (n1, ..., nN, *value_shape)
        Coefficients.
    k : int or tuple of N int
        Degree per axis.
    extrapolate : bool
        Default for calls: extend the end pieces outside the base intervals (True) or give NaN.
    backend : {"opencl", "numpy"}
        Default implementation for calls.
    device : optional
        Default OpenCL device.
    w : array_like, shape (n1, ..., nN), optional
        Weights (finite, > 0) of a rational tensor B-spline (a NURBS surface or volume):
        ``R(x) = sum w c N / sum w N``, as :class:`geomdl.NURBS.Surface` with
        ``ctrlpts = c.reshape(-1, dim)`` (u-major) and ``weights = w.ravel()``. The kernel
        contracts the homogeneous coefficients ``[w c, w]`` and divides once per value;
        derivatives by the quotient rule (:meth:`jacobian`) or the generalised Leibniz rule
        (``nu=``, any orders); :meth:`derivative` and :meth:`integrate` are polynomial only.

    Attributes
    ----------
    t : tuple of ndarray
        The knots (float64).
    c : ndarray
        The coefficients.
    w : ndarray or None
        The weights (None: polynomial spline).
    k : tuple of int
        Degree per axis.
    ndim : int
        Number of dimensions N.
    value_shape : tuple of int
        Shape of one value.
    """

    def __init__(
        self,
        t: tuple[ArrayLike, ...] | list[ArrayLike],
        c: ArrayLike,
        k: int | tuple[int, ...],
        *,
        extrapolate: bool = True,
        backend: str = "opencl",
        device: Any = None,
        w: ArrayLike | None = None,
    ) -> None:
        self.backend = check_backend(backend)
        self.device = device
        if not isinstance(extrapolate, (bool, np.bool_)):
            raise TypeError(f"extrapolate must be a bool, got {extrapolate!r}")
        self.extrapolate = bool(extrapolate)
        self.t, self.c, self.k = check_bspline_args(t, c, k)
        self.ndim = len(self.t)
        self.w = None if w is None else check_weights(w, self.c.shape[: self.ndim])
        self.value_shape = tuple(int(s) for s in self.c.shape[self.ndim :])

    def __repr__(self) -> str:
        return (
            f"TensorBSpline(k={self.k}, shape={self.c.shape[: self.ndim]}, "
            f"value_shape={self.value_shape}, extrapolate={self.extrapolate}"
            + (", rational)" if self.w is not None else ")")
        )

    def integrate(
        self,
        lo: ArrayLike | None = None,
        hi: ArrayLike | None = None,
        *,
        extrapolate: bool | None = None,
    ) -> np.ndarray:
        """The integral of the spline over the axis-aligned box ``[lo, hi]``.

        Exact up to rounding (:func:`clinterp.reference.tensor.tensor_bspline_integrate`): per
        axis the integrals of the basis functions from the antiderivative spline (degree
        ``k + 1`` on ``[t_0, t, t_end]``, as :func:`scipy.interpolate.splantider`), then one
        contraction with ``c``, in float64 on the host (no kernel).

        Parameters
        ----------
        lo, hi : array_like, shape (N,), optional
            The integration box, both or neither (default: the base intervals
            ``[t_a[k_a], t_a[n_a]]``, the whole domain); ``hi_a < lo_a`` counts that axis
            negatively (as :meth:`scipy.interpolate.BSpline.integrate`).
        extrapolate : bool, optional
            Beyond the base intervals: integrate the extended end pieces (True) or take the
            spline as 0 there (False). Default: the object's.

        Returns
        -------
        ndarray
            Shape ``value_shape``; float32 for float32 ``c``, else float64 (rounded once).

        Raises
        ------
        NotImplementedError
            For a rational spline (``w`` given): its integral is not that of a polynomial.
        """
        if extrapolate is None:
            extrapolate = self.extrapolate
        if not isinstance(extrapolate, (bool, np.bool_)):
            raise TypeError(f"extrapolate must be a bool, got {extrapolate!r}")
        if self.w is not None:
            raise NotImplementedError(
                "integrate() of a rational tensor B-spline (w given) is not implemented: "
                "sum w c N / sum w N is not piecewise polynomial; integrate a polynomial "
                "spline (w=None) or use a quadrature of the values")
        return tensor_bspline_integrate(self.t, self.c, self.k, lo, hi, bool(extrapolate))

    def derivative(self, nu: Any) -> TensorBSpline:
        """The partial derivative ``d^|nu| S / dx_1^nu_1 ... dx_N^nu_N`` as a tensor B-spline.

        Parameters
        ----------
        nu : sequence of N int
            Order per axis (>= 0).

        Returns
        -------
        TensorBSpline
            Degrees ``k_a - nu_a`` on knots ``t_a[nu_a:-nu_a]`` (per axis, as
            :func:`clinterp.reference.bspline.bspline_derivative_coefficients`), the same
            defaults; coefficients in the dtype of ``c``.

        Raises
        ------
        NotImplementedError
            For a rational spline: evaluate its derivatives with ``self(x, nu=)``.
        """
        from .reference.bspline import bspline_derivative_coefficients

        nus = check_nu(nu, self.ndim)
        if self.w is not None:
            raise NotImplementedError(
                "derivative() of a rational tensor B-spline (w given) is not a spline of this "
                "form; evaluate the derivatives with self(x, nu=...) or self.jacobian(x)")
        t = list(self.t)
        k = list(self.k)
        c = self.c.astype(np.float64)
        for a, m in enumerate(nus):
            if m == 0:
                continue
            moved = np.moveaxis(c, a, 0)
            ta, ca, ka = bspline_derivative_coefficients(t[a], moved, k[a], m)
            ta, ca = _drop_null_basis(ta, ca, ka)
            c = np.moveaxis(ca, 0, a)
            t[a], k[a] = ta, ka
        return TensorBSpline(tuple(t), c.astype(self.c.dtype), tuple(k),
                             extrapolate=self.extrapolate, backend=self.backend,
                             device=self.device)

    def jacobian(
        self,
        x: ArrayLike,
        *,
        extrapolate: bool | None = None,
        return_values: bool = False,
        backend: str | None = None,
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """All first partial derivatives at ``x``, in one kernel pass with the values.

        The basis derivatives come from the last step of the Cox-de Boor triangle
        (``N'_{i,k} = k (N_{i,k-1} / (t_{i+k} - t_i) - N_{i+1,k-1} / (t_{i+k+1} - t_{i+1}))``,
        whose quotients that step already forms).

        Parameters
        ----------
        x : array_like, shape (..., N)
            Points.
        extrapolate : bool, optional
            Overrides the object's default (False: NaN outside the base intervals).
        return_values : bool
            Also return the values: ``(values, jacobian)``.
        backend, device, chunk
            As in :meth:`__call__`.

        Returns
        -------
        ndarray
            Shape ``x.shape[:-1] + value_shape + (N,)``: ``[..., a] = dS/dx_a``.
        """
        backend = check_backend(backend if backend is not None else self.backend)
        device = device if device is not None else self.device
        if extrapolate is None:
            extrapolate = self.extrapolate
        if not isinstance(extrapolate, (bool, np.bool_)):
            raise TypeError(f"extrapolate must be a bool, got {extrapolate!r}")
        if not isinstance(return_values, (bool, np.bool_)):
            raise TypeError(f"return_values must be a bool, got {return_values!r}")
        chunk = _check_chunk(chunk)
        x = check_points(x, self.ndim)
        if backend == "numpy":
            vals, jac = tensor_bspline_jacobian(self.t, self.c, self.k, x, bool(extrapolate),
                                                w=self.w)
        else:
            vals, jac = _bspline_cl(self.t, self.c, self.k, x, bool(extrapolate), device,
                                    chunk, None, jac=True, w=self.w)
        return (vals, jac) if return_values else jac

    def __call__(
        self,
        x: ArrayLike,
        *,
        nu: Any = None,
        extrapolate: bool | None = None,
        backend: str | None = None,
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray:
        """Evaluate at the points ``x`` (or a partial derivative there).

        Parameters
        ----------
        x : array_like, shape (..., N)
            Points.
        nu : sequence of N int, optional
            Orders of a partial derivative per axis, as ``NdBSpline(...)(x, nu=)``: the
            kernels evaluate the derivative spline (:meth:`derivative`), the reference
            differentiates the basis.
        extrapolate : bool, optional
            Overrides the object's default.
        backend : {"opencl", "numpy"}, optional
            Overrides the object's backend.
        device : optional
            Overrides the object's device.
        chunk : int, optional
            Points per kernel launch (OpenCL).

        Returns
        -------
        ndarray
            Shape ``x.shape[:-1] + value_shape``.

        Notes
        -----
        float32: within ``GROWTH * eps32 * S`` of the float64 evaluation at the same float32
        knots, coefficients and points, ``GROWTH = (ksum (4 + 4 rho) + N) / 2 + 1`` (``ksum`` the
        sum of the degrees, ``rho = 1 + (distance outside the base interval) / (smallest knot
        span)``, 1 inside), ``S = max|c|`` (times the growth of the bases when extrapolating);
        clinterp.bounds "tensor_bspline". For a derivative, ``S`` is ``max|c|`` of the derivative
        spline (:meth:`derivative`).

        Rational (``w``): values by one division ``A / W`` in the kernel; any ``nu`` by the
        generalised Leibniz rule from the homogeneous derivatives (``prod(nu_a + 1)`` kernel
        passes, combined in float64). float32 values are within
        ``eps32 ((G + 1) S_A + |R| G S_W) / |W(x)| + eps32 |R|`` of the float64 evaluation,
        ``S_A = max|w c|``, ``S_W = max w`` (inside the base intervals ``W(x) >= min w``).
        """
        backend = check_backend(backend if backend is not None else self.backend)
        device = device if device is not None else self.device
        if extrapolate is None:
            extrapolate = self.extrapolate
        if not isinstance(extrapolate, (bool, np.bool_)):
            raise TypeError(f"extrapolate must be a bool, got {extrapolate!r}")
        chunk = _check_chunk(chunk)
        nus = check_nu(nu, self.ndim)
        x = check_points(x, self.ndim)
        if backend == "numpy":
            return tensor_bspline_evaluate(self.t, self.c, self.k, x, bool(extrapolate),
                                           nu=nus, w=self.w)
        if self.w is not None:
            if not any(nus):
                return _bspline_cl(self.t, self.c, self.k, x, bool(extrapolate), device, chunk,
                                   None, w=self.w)
            dtype = result_dtype(x, self.c, self.w)
            hom = TensorBSpline(self.t, homogeneous_coefficients(self.c, self.w, self.ndim)
                                .astype(dtype), self.k)

            def hm(m: tuple[int, ...]) -> np.ndarray:
                spl = hom.derivative(m) if any(m) else hom
                return np.asarray(tensor_bspline_evaluate_cl(
                    spl.t, spl.c, spl.k, x, bool(extrapolate), device=device, chunk=chunk))

            return rational_leibniz(hm, nus).reshape(
                (*x.shape[:-1], *self.value_shape)).astype(dtype)
        spl = self.derivative(nus) if any(nus) else self
        return tensor_bspline_evaluate_cl(
            spl.t, spl.c, spl.k, x, bool(extrapolate), device=device, chunk=chunk
        )
