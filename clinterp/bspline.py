"""B-spline evaluation on OpenCL devices: :class:`BSpline` and its kernel twin.

The public class behaves like :class:`scipy.interpolate.BSpline` (standard knot convention,
``len(t) == n + k + 1``, results shaped ``x.shape + c.shape[1:]``, ``extrapolate=``); evaluation
runs de Boor's algorithm in ``kernels/bspline.cl`` (``backend="opencl"``, the default) or the
pure-numpy reference :func:`clinterp.reference.bspline.bspline_evaluate` (``backend="numpy"``).

Rational splines (NURBS, ``w=``) are evaluated homogeneously in the same kernel (one more value
column, one division per value at the end); ``extrapolate="periodic"`` maps the points in the
kernel. Antiderivatives, definite integrals and knot insertion are float64 host computations
(:mod:`clinterp.reference.bspline`).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from . import engine
from ._validate import as_real_array, check_backend, check_int, check_knots, result_dtype
from .reference.bspline import (
    MAX_DEGREE,
    _check_limit,
    _check_spline,
    _integrate,
    bspline_antiderivative_coefficients,
    bspline_derivative_coefficients,
    bspline_evaluate,
    bspline_insert_knot,
    check_extrapolate,
    check_weights,
    farin_to_standard_knots,
    homogeneous_rows,
    rational_quotient_rule,
)

if TYPE_CHECKING:
    import scipy.sparse

__all__ = ["MAX_DEGREE", "MAX_KERNEL_VALUE_SIZE", "BSpline", "bspline_evaluate_cl",
           "farin_to_standard_knots"]


_INT_MAX = 2**31 - 1
#: largest value size ``prod(c.shape[1:])`` of the OpenCL kernel (the numpy backend has no
#: limit). The kernel sizes no array by it (its private arrays are sized by the degree, at most
#: MAX_DEGREE = 25): it loops over the values, unrolled up to 16 of them, so every size compiles
#: to a small program (measured on PoCL: 0.3-1.5 s at any size, degree <= 8). The bound keeps
#: the kernel's int indices in range (16 lanes of values); ``n * size < 2**31`` too, for ``n``
#: coefficients.
MAX_KERNEL_VALUE_SIZE = _INT_MAX // 16

#: compile the portable vector path even where AVX-512 gathers exist (tests use it to check the
#: path that GPUs and Oclgrind take, on PoCL)
_FORCE_GENERIC = False
#: compile the float32 compensated-pair path even for knots that float32 holds exactly (tests use
#: it to check that the pair path then gives the plain path's bits)
_FORCE_PAIRS = False


def _nonempty_range(t: np.ndarray, k: int) -> tuple[int, int] | None:
    """(first, last) non-empty intervals of the base interval, or None if it is empty."""
    n = t.size - k - 1
    ne = np.flatnonzero(t[k:n] < t[k + 1 : n + 1])
    if ne.size == 0:
        return None
    return k + int(ne[0]), k + int(ne[-1])


def _search_table(
    t: np.ndarray, k: int, first: int, last: int, dt: np.dtype, origin: float | None = None
) -> tuple[np.ndarray, int, Any]:
    """Interval search table of the kernel (see the contract in kernels/bspline.cl).

    The base interval ``[lo, hi]`` is cut into ``nc`` uniform cells; cell ``q`` stores the first
    interval ``s`` that a point of cells ``q-1 .. q+1`` can fall in, and ``win`` is the widest
    such range over all cells, so the kernel finds the interval of any ``x`` whose (rounded)
    cell is ``q`` by bisecting ``t[s+1 .. s+win]``. Rounding of ``(x - lo) * inv`` in the kernel
    is far below one cell (``nc <= 2**16``), hence the one-cell margin. ``t`` holds the knots the
    kernel compares against (float32: the values of the compensated pairs) and ``origin`` the
    ``lo`` the kernel subtracts (float32: ``fl32(t[k])``; default ``t[k]``).
    """
    lo, hi = float(t[k]), float(t[t.size - k - 1])
    m = last - first  # number of interval boundaries to search
    nc = int(min(max(4 * m, 1), 1 << 16))
    with np.errstate(over="ignore"):
        inv = dt.type(nc / (hi - lo))
    if origin is not None:
        lo = float(origin)
    if not (np.isfinite(inv) and inv > 0) or nc == 1:
        # a base interval too short for the cells in dt: one cell, bisect everything
        return np.array([first], dtype=np.int32), m, dt.type(0)
    inv64 = float(inv)
    # cell q covers u in [q, q+1) with u = (x - lo) * inv; its neighbours widen it to [q-1, q+2)
    q = np.arange(nc, dtype=np.float64)
    ts = t[first + 1 : last + 1].astype(np.float64)  # the boundaries searched
    # interval of a point y: first + #{boundaries <= y}
    left = lo + (q - 1) / inv64
    right = lo + (q + 2) / inv64
    s = first + np.searchsorted(ts, left, side="right")
    e = first + np.searchsorted(ts, right, side="right")
    s[0] = first
    e[-1] = last
    win = int((e - s).max())
    s = np.minimum(s, last - win)
    return np.ascontiguousarray(s, dtype=np.int32), win, inv


#: relative error of a knot span, as float32 pairs, above which a warning names the knots
_PAIR_WARN = 2.0**-12


def _knot_pairs(t: np.ndarray, offset: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """float32 knots as compensated pairs: ``hi = fl32(t)``, ``lo = fl32(t - hi)`` (in float64).

    Returns ``hi``, ``lo`` and the value of each pair ``hi + lo`` (float64, exact: it spans at
    most 48 bits). The pair holds a knot to about ``2**-48`` relative, so spans far below float32
    resolution stay distinct (1e6 + 0.01 j, 1 + 1e-7 j). Spans between the knots the kernel reads
    (``t[1] .. t[-2]``) whose pair length is off by more than ``_PAIR_WARN`` relative (two distinct
    knots with one pair value, tiny knots that underflow float32) are named in a RuntimeWarning;
    ``offset`` is added to the indices it reports (the derivative's knots are ``t[nu:-nu]``).
    Knots beyond the float32 range raise ValueError.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        hi = t.astype(np.float32)
        if not np.isfinite(hi).all():
            j = int(np.argmax(~np.isfinite(hi)))
            raise ValueError(
                f"knot t[{j + offset}]={t[j]} is beyond the float32 range; use float64 data"
            )
        rest = t - hi.astype(np.float64)  # exact: hi is the float32 nearest to t
        lo = rest.astype(np.float32)
    val = hi.astype(np.float64) + lo.astype(np.float64)
    err = rest - lo.astype(np.float64)  # t - (hi + lo), exact
    span = np.diff(t)[1:-1]  # spans t[j]..t[j+1] for j = 1 .. size-3
    if span.size:
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.abs(np.diff(err)[1:-1]) / span
        bad = np.flatnonzero((span > 0) & ~(rel <= _PAIR_WARN))
        if bad.size:
            pairs = ", ".join(f"t[{j + 1 + offset}]..t[{j + 2 + offset}]" for j in bad[:8])
            more = f" and {bad.size - 8} more" if bad.size > 8 else ""
            warnings.warn(
                f"float32 B-spline: knot spans {pairs}{more} are not resolved even by "
                f"compensated float32 pairs (relative error up to {float(np.nanmax(rel[bad])):.2g}"
                "); results near them may be inaccurate: use float64 data",
                RuntimeWarning,
                stacklevel=3,
            )
    return hi, lo, val


def _check_kernel_values(n: int, dim: int, shape: tuple[int, ...]) -> None:
    """The value size (and the coefficient table) must fit the kernel's int indices."""
    if dim > MAX_KERNEL_VALUE_SIZE or n * dim > _INT_MAX:
        raise ValueError(
            f"the opencl backend supports value sizes up to {MAX_KERNEL_VALUE_SIZE} and at most "
            f"{_INT_MAX} coefficient numbers (n * value size), got value size {dim} and "
            f"{n * dim} numbers (c has shape {shape}); use backend='numpy'"
        )


def bspline_evaluate_cl(
    t: ArrayLike,
    c: ArrayLike,
    k: int,
    x: ArrayLike,
    nu: int = 0,
    extrapolate: bool | str = True,
    *,
    w: ArrayLike | None = None,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """Evaluate a B-spline (or its ``nu``-th derivative) with the OpenCL de Boor kernel.

    Same signature and results as :func:`clinterp.reference.bspline.bspline_evaluate`. The
    derivative's knots and coefficients are formed on the host in float64
    (:func:`~clinterp.reference.bspline.bspline_derivative_coefficients`), then the degree
    ``k - nu`` spline is evaluated, as scipy does. The computation dtype is
    ``result_dtype(x, c)``: float32 when both are float32, else float64. In float32 the
    coefficients are rounded to float32 once and the knots are passed as compensated float32
    pairs ``(fl32(t), fl32(t - fl32(t)))`` (about 48 bits), so knots that float32 cannot
    separate (``1e6 + 0.01 j``, clusters ``1 + 1e-7 j``) still give the right spline; a knot span
    that even the pairs do not resolve is named in a :class:`RuntimeWarning`.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Knots, non-decreasing.
    c : array_like, shape (n, ...)
        Coefficients; trailing axes are the value shape, of any size up to
        :data:`MAX_KERNEL_VALUE_SIZE` values (with ``n * size < 2**31``; one less for a
        rational spline).
    k : int
        Degree, ``0 <= k <= MAX_DEGREE`` (a compile-time constant of the kernel).
    x : array_like
        Points, any shape, finite, in any order.
    nu : int
        Derivative order, ``>= 0``.
    extrapolate : bool or "periodic"
        Extend the end pieces outside ``[t_k, t_n]`` (True), return NaN there (False), or map
        ``x`` to ``t_k + (x - t_k) % (t_n - t_k)`` first (``"periodic"``, in the kernel).
    w : array_like, shape (n,), optional
        Weights of a rational spline (NURBS), finite, ``> 0``, used in float64: the homogeneous
        coefficients ``(w_j c_j, w_j)`` are formed in float64 and rounded once to the
        computation dtype, with the weights scaled by a power of two that centres their
        exponents on 0 (:func:`~clinterp.reference.bspline.homogeneous_rows`: exact, the curve
        unchanged; weights beyond the float32 range, such as all near 1e-50, then work in
        float32 too).
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts.
    chunk : int, optional
        Points per kernel launch (results do not depend on it).
    stats : dict, optional
        Filled by :func:`clinterp.engine.launch` (``kernel_s``, ``chunks``, ``chunk``; for a
        rational derivative, of its last launch).

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``, dtype ``result_dtype(x, c)``.

    Notes
    -----
    Accuracy (clinterp.bounds ``"bspline"`` and ``"bspline_knot_pairs"``), for ``x`` in the base
    interval ``[t_k, t_n]``, against the float64 value at the same (float32) inputs, with
    ``kd = k - nu`` and ``M`` the largest ``|coefficient|`` of the evaluated spline (for
    ``nu > 0``, of the derivative's float64 coefficients):

    - float32: ``|error| <= N * eps32 * max|c|`` (``max|c|`` meaning ``M``) with
      ``N = kd * (7.5 + 4 * eps32 * R) + 1.5``, ``R = max|t| / h`` and ``h`` the shortest
      non-empty knot span of the base interval; when every knot is a float32 number (the pairs'
      low parts are 0) ``N = 5.5 * kd + 1.5``. E.g. cubic on knots in [0, 1]: ``N = 18``;
      cubic on knots ``1e6 + 0.01 j`` (``R = 1e8``): ``N = 167`` (measured: about 0.5).
    - float64: ``|error| <= (5.5 * kd + 1.5) * eps64 * M``.

    Outside the base interval (``extrapolate=True``) the de Boor weights leave [0, 1] and no
    such bound holds.

    Rational (``w`` given), ``nu = 0``: the kernel evaluates the numerator ``A`` and the weight
    ``W = sum w_j N_j >= min w`` with the bound above each and divides, so
    ``|error| <= N eps (max|w c| + |C| max w) / W + eps/2 |C|``. ``nu > 0``: the homogeneous
    spline's derivatives ``0..nu`` are evaluated by the kernel (one launch each, ``DIM + 1``
    values) and combined on the host in float64 by the quotient rule
    (:func:`~clinterp.reference.bspline.rational_quotient_rule`); each term's error propagates
    through ``C^(j) = (A^(j) - sum binom(j, i) W^(i) C^(j-i)) / W``.

    Periodic: float64 maps exactly as scipy does (``fmod`` is exact; the same three roundings).
    float32 maps ``x`` with ``lo = fl32(t_k)`` and ``per = fl32(t_n - t_k)``: the mapped point is
    off by at most ``|dx| <= eps32 * (|x - t_k| + |t_k| + per)`` (the rounding of ``x - lo``,
    the period's rounding times the ``|x - t_k| / per`` periods, the final addition), so the
    value error grows by ``max|S'| * |dx|``: far outside (``|x| = 1000 per``) the float32 map
    alone costs about ``1e-4 per * max|S'|``, and beyond ``|x - t_k| ~ per / eps32`` the
    float32 points themselves are coarser than the period (use float64 there). Near the ends
    of the period a non-periodic spline jumps between its end values, so a ``dx`` there can
    pick the other end.
    """
    t, c, k = _check_spline(t, c, k)
    nu = check_int(nu, "nu", 0)
    extrapolate = check_extrapolate(extrapolate)
    n = t.size - k - 1
    if w is not None:
        w = check_weights(w, n)
    x = as_real_array(x, "x")
    if chunk is not None:
        chunk = check_int(chunk, "chunk", 1)
    dt = result_dtype(x, c)
    rt = engine.get_runtime(device)
    rt.check_dtype(dt)
    vshape = c.shape[1:]
    dim = int(np.prod(vshape, dtype=np.int64))
    flat = np.ascontiguousarray(x.reshape(-1), dtype=dt)
    if dim == 0 or flat.size == 0:
        if stats is not None:
            stats.update(kernel_s=0.0, chunks=0, chunk=0)
        return np.zeros(x.shape + vshape, dtype=dt)
    rows = n if w is not None else (n - nu if nu <= k else 1)  # of the evaluated spline
    _check_kernel_values(rows, dim + (w is not None), c.shape)
    if w is None:
        out = _launch(rt, dt, t, c.reshape(n, dim), k, nu, flat, extrapolate, False, chunk,
                      stats)
    else:
        ch = homogeneous_rows(c.reshape(n, dim).astype(np.float64), w)
        if nu == 0:  # homogeneous de Boor and the division, in one kernel
            out = _launch(rt, dt, t, ch, k, 0, flat, extrapolate, True, chunk, stats)
        else:  # derivatives 0..nu of (A, W) from the kernel, the quotient rule on the host
            hs = []
            for j in range(nu + 1):
                if j > k:
                    hs.append(np.zeros((flat.size, dim + 1)))
                    continue
                hs.append(_launch(rt, dt, t, ch, k, j, flat, extrapolate, False, chunk,
                                  stats).astype(np.float64))
            out = rational_quotient_rule([h[:, :-1] for h in hs], [h[:, -1] for h in hs])
            out = out.astype(dt)
    if extrapolate is False and dt != np.float64:
        # the kernel compares against lo/hi rounded to dt; apply the exact float64 rule
        outside = (flat < t[k]) | (flat > t[n])
        out[outside] = np.nan
    return out.reshape(x.shape + vshape)


def _launch(
    rt: engine.Runtime,
    dt: np.dtype,
    t: np.ndarray,
    c: np.ndarray,
    k: int,
    nu: int,
    flat: np.ndarray,
    extrapolate: bool | str,
    rational: bool,
    chunk: int | None,
    stats: dict | None,
) -> np.ndarray:
    """One launch of ``bspline_eval`` on validated inputs: the ``nu``-th derivative of the spline
    ``(t, c, k)``, ``c`` of shape (n, cols), at ``flat``; ``rational``: the last column of ``c``
    is the weight and the kernel returns ``cols - 1`` values divided by it."""
    n = t.size - k - 1
    lo, hi = t[k], t[n]
    periodic = extrapolate == "periodic"
    td, cd, kd = bspline_derivative_coefficients(t, c, k, nu)
    cols = cd.shape[1]
    dim = cols - int(rational)
    lay = rt.layout("bspline", dt)
    defines = {"K": kd, "DIM": dim, "PPI": lay.lanes}
    if rational:
        defines["BSP_RATIONAL"] = 1
    if periodic:
        defines["BSP_PERIODIC"] = 1
    if dt == np.float64:
        tr = np.ascontiguousarray(td)
        tv, knots = tr, [tr]
    else:  # compensated pairs, see kernels/bspline.cl
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            thi, tlo, tv = _knot_pairs(td, nu if nu <= k else 0)
        for wm in caught:  # named at the caller of bspline_evaluate_cl, as before _launch
            warnings.warn(wm.message, wm.category, stacklevel=3)
        tr = np.ascontiguousarray(thi)
        # knots exact in float32 (all tlo = 0): the plain kernel gives the same bits, faster
        pairs = bool(tlo.any()) or _FORCE_PAIRS
        defines["BSP_PAIRS"] = int(pairs)
        knots = [tr, np.ascontiguousarray(tlo)] if pairs else [tr]
    rng = _nonempty_range(tv, kd)
    if rng is None:
        raise ValueError(
            f"the knots' base interval [{lo}, {hi}] is empty once rounded to {dt}; "
            "use float64 data"
        )
    first, last = rng
    tab, win, inv = _search_table(tv, kd, first, last, dt, origin=float(tr[kd]))
    cr = np.ascontiguousarray(cd, dtype=dt)
    ppi = defines["PPI"]
    if _FORCE_GENERIC:
        defines["BSP_GENERIC"] = 1
    prog = rt.program("bspline", dt, defines)
    scalars = [
        np.int32(tab.size),
        np.int32(win),
        np.int32(True if periodic else extrapolate),
        dt.type(tr[kd]),
        dt.type(tr[tr.size - kd - 1]),
        inv,
    ]
    if periodic:  # the period, rounded once (float64: scipy's t[n] - t[k])
        scalars.append(dt.type(hi - lo))
    (out,) = engine.launch(
        rt,
        prog,
        "bspline_eval",
        n=flat.size,
        inputs=[flat],
        outputs=[((dim,), dt)],
        consts=[*knots, cr, tab],
        scalars=scalars,
        chunk=chunk,
        points_per_item=ppi,
        local_size=lay.local_size,
        # knots (and their low parts), alphas and one coefficient column per work-item
        private_bytes=(5 * kd + kd * (kd + 1) // 2 + 8) * ppi * dt.itemsize,
        stats=stats,
    )
    return out


class BSpline:
    """A B-spline curve ``S(x) = sum_j c_j N_{j,k}(x)``, evaluated on an OpenCL device.

    Mirrors :class:`scipy.interpolate.BSpline` in the standard knot convention (ERRATA 2):
    ``n`` coefficients, ``n + k + 1`` knots, base interval ``[t_k, t_n]``. With weights ``w``
    it is the rational spline (NURBS) ``C(x) = sum w_j c_j N_j(x) / sum w_j N_j(x)``.

    Parameters
    ----------
    t : array_like, shape (n + k + 1,)
        Knots, non-decreasing, no knot repeated more than ``k + 1`` times, ``t[k] < t[n]``.
    c : array_like, shape (n, ...)
        Coefficients; trailing axes are the value shape (a 3-D curve has ``c.shape == (n, 3)``).
        For a NURBS curve, the control points themselves (not ``w c``).
    k : int
        Degree, ``0 <= k <= MAX_DEGREE`` (25).
    extrapolate : bool or "periodic"
        Default rule outside the base interval: extend the end pieces (True), NaN (False), or
        scipy's periodic map ``t_k + (x - t_k) % (t_n - t_k)`` (``"periodic"``, also for
        derivatives).
    w : array_like, shape (n,), optional
        Weights of a rational spline (NURBS), finite and ``> 0``; stored as float64 (like the
        knots). Evaluation is homogeneous in the same kernel (rows ``(w_j c_j, w_j)``, one
        division per value); ``s(x, nu)`` gives rational derivatives by the quotient rule.
        :meth:`derivative`, :meth:`antiderivative` and :meth:`integrate` raise
        :class:`NotImplementedError` for a rational spline (its derivative or integral is not a
        spline); :meth:`insert_knot` works in homogeneous space.
    backend : {"opencl", "numpy"}
        Default implementation: the OpenCL kernel or the numpy reference.
    device : optional
        Default OpenCL device (see :func:`clinterp.engine.get_runtime`); chosen lazily.

    Attributes
    ----------
    t : ndarray
        Knots, float64.
    c : ndarray
        Coefficients (float32 stays float32, anything else is float64).
    k : int
        Degree.
    w : ndarray or None
        Weights (float64), None for a non-rational spline.
    extrapolate : bool or str
        Default out-of-range rule.
    backend : str
        Default backend.
    device : object
        Default device.

    Examples
    --------
    >>> import numpy as np
    >>> from clinterp import BSpline
    >>> t = [0, 0, 0, 0, 1, 2, 2, 2, 2]
    >>> s = BSpline(t, np.arange(5.0), 3)
    >>> s([0.0, 1.0, 2.0], backend="numpy")
    array([0., 2., 4.])

    A quarter of the unit circle as a degree-2 NURBS curve:

    >>> q = BSpline([0, 0, 0, 1, 1, 1], [[1, 0], [1, 1], [0, 1]], 2,
    ...             w=[1, np.sqrt(0.5), 1], backend="numpy")
    >>> p = q(np.linspace(0, 1, 5))
    >>> bool(np.allclose(np.hypot(p[:, 0], p[:, 1]), 1))
    True
    """

    def __init__(
        self,
        t: ArrayLike,
        c: ArrayLike,
        k: int,
        extrapolate: bool | str = True,
        *,
        w: ArrayLike | None = None,
        backend: str = "opencl",
        device: Any = None,
    ) -> None:
        self.t, self.c, self.k = _check_spline(t, c, k)
        self.extrapolate: bool | str = check_extrapolate(extrapolate)
        self.w: np.ndarray | None = (
            None if w is None else check_weights(w, self.t.size - self.k - 1)
        )
        self.backend = check_backend(backend)
        self.device = device
        # (t, c, k, nu) of the spline this one is the nu-th derivative of, else None
        self._parent: tuple[np.ndarray, np.ndarray, int, int] | None = None
        # the antiderivative's (t, c, k), cached by integrate()
        self._anti: tuple[np.ndarray, np.ndarray, int] | None = None

    @classmethod
    def _new(
        cls,
        t: np.ndarray,
        c: np.ndarray,
        k: int,
        like: BSpline,
        extrapolate: bool | str | None = None,
        w: np.ndarray | None = None,
    ) -> BSpline:
        """A spline from already valid (t, c, k), with ``like``'s backend and device."""
        obj = cls.__new__(cls)
        obj.t, obj.c, obj.k, obj.w = t, c, k, w
        obj.extrapolate = like.extrapolate if extrapolate is None else extrapolate
        obj.backend, obj.device = like.backend, like.device
        obj._parent = None
        obj._anti = None
        return obj

    @classmethod
    def from_farin(
        cls,
        u: ArrayLike,
        c: ArrayLike,
        D: int,
        extrapolate: bool = True,
        *,
        backend: str = "opencl",
        device: Any = None,
    ) -> BSpline:
        """Build a spline from Farin's convention (the cookbook's; ERRATA 2).

        Parameters
        ----------
        u : array_like, shape (L + 2D - 1,)
            Farin's knots (converted with :func:`farin_to_standard_knots`).
        c : array_like, shape (L + D, ...)
            Coefficients.
        D : int
            Degree, ``>= 1``.
        extrapolate, backend, device
            As for :class:`BSpline`.

        Returns
        -------
        BSpline
        """
        t = farin_to_standard_knots(u, D)
        return cls(t, c, D, extrapolate, backend=backend, device=device)

    @classmethod
    def design_matrix(
        cls, x: ArrayLike, t: ArrayLike, k: int, extrapolate: bool = False
    ) -> scipy.sparse.csr_array:
        """The sparse B-spline design matrix ``B[i, j] = N_{j,k}(x_i)`` (scipy's classmethod).

        Delegates to :func:`clinterp.interpolate.design_matrix` (a CSR matrix built by a
        kernel); see there for the arguments, the result's format and the accuracy.

        Parameters
        ----------
        x : array_like, shape (m,) or scalar
            Points.
        t : array_like, shape (n + k + 1,)
            Knots.
        k : int
            Degree.
        extrapolate : bool
            Allow points outside the base interval (extending the end pieces).

        Returns
        -------
        scipy.sparse.csr_array
            Shape ``(m, n)``, ``k + 1`` stored values per row.
        """
        from .interpolate import design_matrix

        return design_matrix(x, t, k, extrapolate=extrapolate)

    def __repr__(self) -> str:
        rational = ", rational" if self.w is not None else ""
        return (
            f"BSpline(n={self.c.shape[0]}, k={self.k}, value_shape={self.c.shape[1:]}, "
            f"base=[{self.t[self.k]}, {self.t[self.t.size - self.k - 1]}], "
            f"extrapolate={self.extrapolate!r}, backend={self.backend!r}{rational})"
        )

    def __call__(
        self,
        x: ArrayLike,
        nu: int = 0,
        extrapolate: bool | str | None = None,
        *,
        backend: str | None = None,
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray:
        """Evaluate the spline (or its ``nu``-th derivative) at ``x``.

        Parameters
        ----------
        x : array_like
            Points, any shape, finite, in any order.
        nu : int
            Derivative order, ``>= 0`` (above ``k`` the result is 0 for a non-rational spline;
            a rational one has derivatives of every order, by the quotient rule).
        extrapolate : bool or "periodic", optional
            Overrides the object's rule.
        backend : {"opencl", "numpy"}, optional
            Overrides the object's backend.
        device : optional
            Overrides the object's device.
        chunk : int, optional
            Points per kernel launch (OpenCL only; results do not depend on it).

        Returns
        -------
        ndarray
            Shape ``x.shape + c.shape[1:]``; float32 if ``x`` and ``c`` are float32, else float64.

        Notes
        -----
        Accuracy on the base interval ``[t_k, t_n]``, against the float64 value at the same
        float32 inputs (clinterp.bounds ``"bspline_knot_pairs"``; ``kd = k - nu``, ``max|c|`` of
        the evaluated spline, i.e. of the derivative's coefficients for ``nu > 0``):

        float32: ``|error| <= N * eps32 * max|c|``, ``N = kd * (7.5 + 4 * eps32 * R) + 1.5``
        with ``R = max|t| / h``, ``h`` the shortest non-empty knot span of the base interval
        (``N = 5.5 * kd + 1.5`` when every knot is a float32 number). The OpenCL kernel passes
        the knots as compensated float32 pairs, so knots float32 cannot separate are still
        honoured (see :func:`bspline_evaluate_cl`); the numpy backend computes in float64 and
        rounds once. float64: ``|error| <= (5.5 * kd + 1.5) * eps64 * max|c|``.

        Rational splines and ``extrapolate="periodic"``: see :func:`bspline_evaluate_cl` (the
        rational bound divides by ``W(x) >= min w``; the float32 periodic map adds
        ``max|S'| * eps32 * (|x - t_k| + |t_k| + period)``).
        """
        x = as_real_array(x, "x")
        nu = check_int(nu, "nu", 0)
        ext = self.extrapolate if extrapolate is None else check_extrapolate(extrapolate)
        be = self.backend if backend is None else check_backend(backend)
        dev = self.device if device is None else device
        if chunk is not None:
            chunk = check_int(chunk, "chunk", 1)
        t, c, k = self.t, self.c, self.k
        if self._parent is not None:  # a derivative: evaluate the original, as scipy does
            t, c, k, nu0 = self._parent
            nu += nu0
        if be == "numpy":
            return bspline_evaluate(t, c, k, x, nu, ext, w=self.w)
        return bspline_evaluate_cl(t, c, k, x, nu, ext, w=self.w, device=dev, chunk=chunk)

    @staticmethod
    def _check_derivative_knots(t: np.ndarray, k: int, what: str) -> None:
        """Raise ValueError (naming ``what``) unless ``t`` is a valid knot vector of degree ``k``.

        A derivative object keeps the knots ``t[nu:-nu]`` of its spline, where an interior knot
        of multiplicity ``k + 1`` (a jump) exceeds the derivative's ``k - nu + 1``; it is
        evaluated through the original spline, but a new spline built from these knots would
        be refused by every evaluator.
        """
        try:
            check_knots(t, k)
        except ValueError as exc:
            raise ValueError(
                f"{what} of this derivative: the result would have degree {k} on "
                f"knots that are no valid knot vector ({exc}; the spline has an interior knot "
                "of multiplicity k+1, a jump, and its derivative repeats it more than its "
                "degree + 1 times)"
            ) from None

    def _no_rational(self, what: str, hint: str) -> None:
        if self.w is not None:
            raise NotImplementedError(
                f"the {what} of a rational B-spline (NURBS, w given) is not a B-spline; {hint}"
            )

    def derivative(self, nu: int = 1) -> BSpline:
        """The ``nu``-th derivative as a new :class:`BSpline` of degree ``k - nu``.

        Parameters
        ----------
        nu : int
            Derivative order, ``0 <= nu <= k``.

        Returns
        -------
        BSpline
            Knots ``t[nu:-nu]``, coefficients of
            :func:`~clinterp.reference.bspline.bspline_derivative_coefficients` (computed in
            float64 and rounded once to the dtype of ``c``: float32 stays float32, as for every
            method that returns a new curve), same extrapolation rule, backend and device.

        Raises
        ------
        NotImplementedError
            For a rational spline: evaluate its derivatives with ``s(x, nu)`` instead.
        """
        self._no_rational("derivative",
                          "evaluate it with s(x, nu) (quotient rule, any order) instead")
        nu = check_int(nu, "nu", 0, self.k)
        td, cd, kd = bspline_derivative_coefficients(self.t, self.c, self.k, nu)
        cd = cd.astype(result_dtype(self.c), copy=False)
        # an interior knot of multiplicity k+1 gives multiplicity kd+2 here, which check_knots
        # rejects: build without re-validation and evaluate through the original spline
        obj = BSpline._new(td, cd, kd, self)
        if self._parent is None:
            obj._parent = (self.t, self.c, self.k, nu)
        else:
            t, c, k, nu0 = self._parent
            obj._parent = (t, c, k, nu0 + nu)
        return obj

    def antiderivative(self, nu: int = 1) -> BSpline:
        """The ``nu``-th antiderivative, a :class:`BSpline` of degree ``k + nu``.

        As :meth:`scipy.interpolate.BSpline.antiderivative`: knots ``t`` with ``t[0]`` and
        ``t[-1]`` repeated once more per order, the antiderivative that is 0 at ``t[0]`` (so
        ``s.antiderivative().derivative()`` is ``s``), an ``extrapolate="periodic"`` rule
        becomes False (the antiderivative of a periodic spline is not periodic). Coefficients
        from :func:`~clinterp.reference.bspline.bspline_antiderivative_coefficients` in float64,
        rounded once to the dtype of ``c`` (scipy keeps ``len(t)`` rows, padding with copies of
        the last; these are its first ``n + nu``).

        Parameters
        ----------
        nu : int
            Order, ``>= 0``, with ``k + nu <= MAX_DEGREE``.

        Returns
        -------
        BSpline

        Raises
        ------
        NotImplementedError
            For a rational spline (its antiderivative is not a rational spline).
        ValueError
            For a derivative object ``s.derivative(m)`` whose antiderivative's knots are no
            valid knot vector: ``s`` has an interior knot of multiplicity ``k + 1`` and
            ``0 < nu < m`` (the knot would repeat more than ``k - m + nu + 1`` times).
        """
        self._no_rational("antiderivative", "integrate it numerically")
        nu = check_int(nu, "nu", 0, MAX_DEGREE - self.k)
        ta, ca, ka = bspline_antiderivative_coefficients(self.t, self.c, self.k, nu)
        if self._parent is not None and nu > 0:
            # a derivative's knots may repeat a knot k+2 times, or more after several orders
            self._check_derivative_knots(ta, ka, "antiderivative")
        ext = False if self.extrapolate == "periodic" else self.extrapolate
        obj = BSpline._new(ta, ca.astype(result_dtype(self.c), copy=False), ka, self, ext)
        if nu == 0:  # the same spline: a derivative object is still evaluated via its original
            obj._parent = self._parent
        return obj

    def integrate(self, a: float, b: float, extrapolate: bool | str | None = None) -> np.ndarray:
        """Definite integral from ``a`` to ``b`` (:meth:`scipy.interpolate.BSpline.integrate`).

        Parameters
        ----------
        a, b : float
            Limits, finite; ``b < a`` gives the negated integral from ``b`` to ``a``.
        extrapolate : bool or "periodic", optional
            Default: the object's rule. True integrates the extended end pieces too; False
            integrates over the intersection of ``[a, b]`` with the base interval (0 when it
            is empty: scipy gives 0 for scalar ``c`` but NaN for vector-valued ``c`` there);
            ``"periodic"`` counts whole periods plus the mapped remainder.

        Returns
        -------
        ndarray
            Shape ``c.shape[1:]`` (0-d for scalar ``c``), the dtype of ``c`` (float32 stays
            float32); computed in float64 on the host from the antiderivative (exact up to the
            rounding of its coefficients and of two evaluations, about ``(k + 2) eps64``
            relative to ``max|antiderivative|``).

        Raises
        ------
        NotImplementedError
            For a rational spline (no closed form; integrate ``s(x)`` numerically).
        """
        self._no_rational("integral", "integrate s(x) numerically (e.g. Gauss-Legendre per "
                          "knot span)")
        ext = self.extrapolate if extrapolate is None else check_extrapolate(extrapolate)
        a = _check_limit(a, "a")
        b = _check_limit(b, "b")
        anti = self._anti
        if anti is None:  # computed once per object (t, c, k are not meant to change)
            anti = self._anti = bspline_antiderivative_coefficients(
                self.t, self.c.reshape(self.c.shape[0], -1), self.k, 1)
        return _integrate(self.t, self.c, self.k, a, b, ext, anti)

    def insert_knot(self, x: float, m: int = 1) -> BSpline:
        """A new :class:`BSpline` with the knot ``x`` inserted ``m`` times (Boehm's algorithm).

        The same curve (to rounding: about ``k`` eps relative) on a refined knot vector, as
        :meth:`scipy.interpolate.BSpline.insert_knot` (scipy >= 1.13) with the same knots and
        coefficients, periodic boundary conditions kept for ``extrapolate="periodic"``; a
        rational spline is refined in homogeneous space and gets new weights. Computed in
        float64 (:func:`~clinterp.reference.bspline.bspline_insert_knot`), the coefficients
        rounded once to the dtype of ``c``.

        Parameters
        ----------
        x : float
            The new knot, in the base interval ``[t_k, t_n]`` (scipy's rule).
        m : int
            Multiplicity to add, ``>= 1``; the resulting multiplicity of ``x`` must be at most
            ``k + 1`` (scipy would build the invalid knot vector).

        Returns
        -------
        BSpline
            Same degree, extrapolation rule, backend and device. For a derivative object
            (``s.derivative(nu)``) the refined derivative spline, as scipy's; it raises
            ValueError where the derivative's knots are no valid knot vector (an interior
            knot of multiplicity ``k + 1`` in ``s``).
        """
        if self._parent is not None:
            self._check_derivative_knots(self.t, self.k, "insert_knot")
        tt, cc, ww = bspline_insert_knot(self.t, self.c, self.k, x, m,
                                         self.extrapolate == "periodic", w=self.w)
        return BSpline._new(tt, cc.astype(result_dtype(self.c), copy=False), self.k, self,
                            w=ww)
