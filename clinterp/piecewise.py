"""Piecewise Bezier (Bernstein) polynomials on OpenCL, shaped like
:class:`scipy.interpolate.BPoly`.

:class:`PiecewiseBezier` is the public class; :func:`piecewise_bezier_evaluate_cl` is the kernel
twin of :func:`clinterp.reference.piecewise.bpoly_evaluate` (same signature plus ``device``,
``chunk`` and ``stats``). The kernel is ``bpoly_eval`` in ``kernels/bezier.cl``: a search table of
uniform cells (the one of :class:`clinterp.BSpline`) and a branchless bisection over the few
breakpoints of a cell, then de Casteljau on the interval's coefficients (the algorithm
of :class:`clinterp.Bezier`).

Accuracy (float32), against the float64 value at the same (float32) inputs and breakpoints,
for points inside ``[x_0, x_m]``, with ``k`` the degree of the evaluated polynomial (``k - nu``
for derivatives) and ``M`` the largest ``|coefficient|`` of it (for ``nu > 0``, of the
derivative's float64 coefficients):
``|error| <= (4.5 k + 2) * eps32 * M``. Derivation: ``s = (x - x_i) / (x_{i+1} - x_i)`` takes
three roundings (two differences, one quotient), ``|ds| <= 3 u s`` with ``u = eps/2``; the
polynomial's derivative in ``s`` is at most ``2 k M`` on [0, 1] (its hodograph's control points
``k (c_{a+1} - c_a)``), so ``ds`` costs ``6 k u M = 3 k eps M``; de Casteljau itself adds
``(1.5 k + 1) eps M`` (clinterp.bounds ``"bezier"``); one more ``eps M`` covers the rounding of
the derivative's coefficients and second-order terms. float64: the same formula with eps64
(the tests check ``1e-12 M``). Outside ``[x_0, x_m]`` (extrapolation) multiply by
``(|s| + |1 - s|)**k``. Breakpoints that float32 does not hold exactly are rounded to float32
first (interval choice and ``s`` then follow the rounded breakpoints). ``extrapolate="periodic"``
maps a point into ``[x_0, x_m]`` in float64 and rounds the mapped point to float32, one more
rounding of the input: against BPoly at the unrounded point add ``|P'| * eps32 * |x_mapped| / 2``
(the bound above holds at the rounded mapped point).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import engine
from ._validate import check_backend, check_int, result_dtype
from .bezier import MAX_KERNEL_DEGREE, _check_launch, _frozen
from .bspline import _search_table
from .reference.piecewise import (
    _breaks_in,
    _check_bpoly,
    _points,
    bpoly_antiderivative_coefficients,
    bpoly_derivative_coefficients,
    bpoly_evaluate,
    bpoly_integrate,
    check_extrapolate,
    periodic_map,
)

__all__ = ["PiecewiseBezier", "piecewise_bezier_bound", "piecewise_bezier_evaluate_cl"]

_INT_MAX = 2**31 - 1


def piecewise_bezier_bound(dtype: Any, degree: int, scale: float) -> float:
    """The stated error bound ``(4.5 k + 2) * eps(dtype) * scale`` (see the module docstring)."""
    return (4.5 * degree + 2.0) * float(np.finfo(dtype).eps) * float(scale)


def piecewise_bezier_evaluate_cl(
    c: ArrayLike,
    breaks: ArrayLike,
    x: ArrayLike,
    nu: int = 0,
    extrapolate: bool | str = True,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """Kernel twin of :func:`clinterp.reference.piecewise.bpoly_evaluate`.

    Parameters
    ----------
    c : array_like, shape (k + 1, m, ...)
        Bernstein coefficients per interval; ``k - nu <= MAX_KERNEL_DEGREE``.
    breaks : array_like, shape (m + 1,)
        Breakpoints, strictly increasing or strictly decreasing.
    x : array_like
        Points, any shape; NaN gives NaN; no infinities.
    nu : int
        Derivative order >= 0 (the derivative's coefficients are formed on the host in float64).
    extrapolate : bool or "periodic"
        Rule outside ``[breaks[0], breaks[m]]``, as for :class:`scipy.interpolate.BPoly`.
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts.
    chunk : int, optional
        Points per kernel launch (results do not depend on it).
    stats : dict, optional
        Filled by :func:`clinterp.engine.launch`.

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[2:]``, dtype ``result_dtype(x, c)``.
    """
    c, breaks = _check_bpoly(c, breaks)
    nu = check_int(nu, "nu", 0)
    ext = check_extrapolate(extrapolate)
    x = _points(x)
    chunk = _check_launch(chunk, stats)
    return _evaluate_cl(c, breaks, x, nu, ext, device, chunk, stats)


def _evaluate_cl(
    c: np.ndarray, breaks: np.ndarray, x: np.ndarray, nu: int, ext: bool | str, device: Any,
    chunk: int | None, stats: dict | None,
) -> np.ndarray:
    """:func:`piecewise_bezier_evaluate_cl` on validated arguments."""
    dt = result_dtype(x, c)
    d = bpoly_derivative_coefficients(c.astype(np.float64), breaks, nu)
    k, m = d.shape[0] - 1, d.shape[1]
    if k > MAX_KERNEL_DEGREE:
        raise ValueError(
            f"the OpenCL kernel supports degree <= {MAX_KERNEL_DEGREE}, got degree {k} "
            f"(c has shape {c.shape}); use backend='numpy'"
        )
    vshape = c.shape[2:]
    dim = math.prod(vshape)
    if m * dim * (k + 1) > _INT_MAX:
        raise ValueError(
            f"the OpenCL kernel supports at most {_INT_MAX} coefficient numbers, got "
            f"{m * dim * (k + 1)} (c has shape {c.shape}); use backend='numpy'"
        )
    xs = x.astype(dt, copy=False).reshape(-1)
    if ext == "periodic":
        xs, ext = periodic_map(xs, breaks, dt), False
    xb = np.ascontiguousarray(_breaks_in(breaks, dt))
    if dim == 0 or xs.size == 0:
        if stats is not None:
            stats.update(kernel_s=0.0, chunks=0, chunk=0)
        return np.zeros(x.shape + vshape, dtype=dt)
    rt = engine.get_runtime(device)
    rt.check_dtype(dt)
    # (m, dim, k + 1): each component's coefficients of one interval are contiguous
    cc = np.ascontiguousarray(d.reshape(k + 1, m, dim).transpose(1, 2, 0), dtype=dt)
    prog = rt.program("bezier", dt, {"N": k, "DIM": dim, "VW": 1, "BZ_KERNELS": 4})
    sgn = dt.type(1 if xb[-1] > xb[0] else -1)
    # interval search table over the ascending breakpoints sgn * xb (degree 0: the intervals
    # 0 .. m - 1, the interior breakpoints are the boundaries searched; see bezier.cl)
    asc = (sgn * xb).astype(np.float64)
    tab, win, inv = _search_table(asc, 0, 0, m - 1, dt)
    (out,) = engine.launch(
        rt,
        prog,
        "bpoly_eval",
        n=xs.size,
        inputs=[xs],
        outputs=[((dim,), dt)],
        consts=[xb, cc, tab],
        scalars=[np.int32(m), np.int32(tab.size), np.int32(win), dt.type(asc[0]), inv, sgn,
                 np.int32(bool(ext))],
        chunk=chunk,
        local_size=rt.layout("bpoly", dt).local_size,
        private_bytes=(k + 4) * dt.itemsize,
        stats=stats,
    )
    return out.reshape(x.shape + vshape)


class PiecewiseBezier:
    """A piecewise polynomial in the Bernstein basis, like :class:`scipy.interpolate.BPoly`.

    On ``[x_i, x_{i+1}]`` the value is ``sum_a c[a, i] B_{a,k}((s - x_i) / (x_{i+1} - x_i))``.

    Parameters
    ----------
    c : array_like, shape (k + 1, m, ...)
        Bernstein coefficients of each of the ``m`` intervals; trailing axes form the value
        shape. Finite. float32 stays float32, anything else becomes float64.
    x : array_like, shape (m + 1,)
        Breakpoints, finite, strictly increasing or strictly decreasing (stored as float64).
        Unlike BPoly, repeated breakpoints (zero-width intervals) are rejected: BPoly accepts
        them but divides by their zero width in ``derivative`` and returns NaN at a repeated
        last breakpoint and beyond it.
    extrapolate : bool or "periodic"
        Rule outside ``[x_0, x_m]``: extend the first / last piece (True), NaN (False), or wrap
        with period ``x_m - x_0`` ("periodic").
    backend : {"opencl", "numpy"}
        Default implementation.
    device : optional
        Default OpenCL device (see :func:`clinterp.engine.get_runtime`); chosen lazily.

    Notes
    -----
    A point exactly on a breakpoint is evaluated on the interval to its right, except the last
    breakpoint (last interval), as BPoly does. NaN points give NaN; infinite points raise
    ValueError. The result dtype is ``result_dtype(points, c)`` (float32 only when both are
    float32); float32 evaluation uses the breakpoints rounded to float32. Error bound: see the
    module docstring (float32: ``(4.5 k + 2) eps32 max|c|`` inside ``[x_0, x_m]``).
    :meth:`derivative`, :meth:`antiderivative` return new objects whose coefficients are computed
    in float64 and rounded once to the dtype of ``c``. ``from_derivatives`` is not provided.

    Examples
    --------
    >>> import numpy as np
    >>> from clinterp.piecewise import PiecewiseBezier
    >>> pp = PiecewiseBezier([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0]], [0.0, 1.0, 3.0])
    >>> pp([0.0, 0.5, 1.0, 2.0, 3.0], backend="numpy")
    array([0.  , 0.75, 1.  , 0.75, 0.  ])
    """

    def __init__(
        self,
        c: ArrayLike,
        x: ArrayLike,
        extrapolate: bool | str = True,
        *,
        backend: str = "opencl",
        device: Any = None,
    ) -> None:
        cc, xx = _check_bpoly(c, x)
        self._c, self._x = _frozen(cc, c), _frozen(xx, x)
        self.extrapolate = check_extrapolate(extrapolate)
        self.backend = check_backend(backend)
        if device is not None and isinstance(device, bool):
            raise TypeError("device must be None, an index, a name or a pyopencl object")
        self.device = device

    @property
    def c(self) -> np.ndarray:
        """Coefficients, shape ``(k + 1, m, *value_shape)`` (read-only)."""
        return self._c

    @property
    def x(self) -> np.ndarray:
        """Breakpoints, shape ``(m + 1,)``, float64 (read-only)."""
        return self._x

    @property
    def degree(self) -> int:
        """Polynomial degree ``k``."""
        return int(self._c.shape[0] - 1)

    @property
    def intervals(self) -> int:
        """Number of intervals ``m``."""
        return int(self._c.shape[1])

    @property
    def value_shape(self) -> tuple[int, ...]:
        """Shape of one value, ``c.shape[2:]``."""
        return tuple(self._c.shape[2:])

    def __repr__(self) -> str:
        return (
            f"PiecewiseBezier(degree={self.degree}, intervals={self.intervals}, "
            f"value_shape={self.value_shape}, x=[{self._x[0]}, {self._x[-1]}], "
            f"extrapolate={self.extrapolate!r}, dtype={self._c.dtype}, backend={self.backend!r})"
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
        """Evaluate the piecewise polynomial (or its ``nu``-th derivative) at ``x``.

        Parameters
        ----------
        x : array_like
            Points, any shape; NaN gives NaN; no infinities.
        nu : int
            Derivative order >= 0 (zero beyond the degree).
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
            Shape ``x.shape + value_shape``; float32 if ``x`` and ``c`` are float32, else
            float64.
        """
        be = check_backend(self.backend if backend is None else backend)
        nu = check_int(nu, "nu", 0)
        ext = check_extrapolate(self.extrapolate if extrapolate is None else extrapolate)
        pts = _points(x)
        if chunk is not None:
            chunk = check_int(chunk, "chunk", 1)
        if be == "numpy":
            return bpoly_evaluate(self._c, self._x, pts, nu, ext)
        dev = self.device if device is None else device
        return _evaluate_cl(self._c, self._x, pts, nu, ext, dev, chunk, None)

    def _new(self, c64: np.ndarray, extrapolate: bool | str) -> PiecewiseBezier:
        return PiecewiseBezier(c64.astype(self._c.dtype), self._x, extrapolate,
                               backend=self.backend, device=self.device)

    def derivative(self, nu: int = 1) -> PiecewiseBezier:
        """The ``nu``-th derivative: degree ``max(k - nu, 0)``, same breakpoints and rule.

        Coefficients ``k (c[a+1, i] - c[a, i]) / (x_{i+1} - x_i)`` per step, computed in
        float64 and rounded once to the dtype of ``c`` (beyond the degree: zero, degree 0).
        As BPoly, a negative ``nu`` gives ``antiderivative(-nu)``.
        """
        nu = check_int(nu, "nu")
        if nu < 0:
            return self.antiderivative(-nu)
        d = bpoly_derivative_coefficients(self._c.astype(np.float64), self._x, nu)
        return self._new(d, self.extrapolate)

    def antiderivative(self, nu: int = 1) -> PiecewiseBezier:
        """The ``nu``-th antiderivative: degree ``k + nu``, continuous, 0 at ``x_0``.

        As BPoly: a "periodic" object's antiderivative does not extrapolate (it is not
        periodic in general); the rule is False then, else unchanged. Coefficients computed in
        float64 (:func:`~clinterp.reference.piecewise.bpoly_antiderivative_coefficients`) and
        rounded once to the dtype of ``c``. As BPoly, a negative ``nu`` gives
        ``derivative(-nu)``.
        """
        nu = check_int(nu, "nu")
        if nu < 0:
            return self.derivative(-nu)
        e = bpoly_antiderivative_coefficients(self._c, self._x, nu)
        ext = False if self.extrapolate == "periodic" else self.extrapolate
        return self._new(e, ext)

    def integrate(
        self, a: float, b: float, extrapolate: bool | str | None = None
    ) -> np.ndarray:
        """Definite integral from ``a`` to ``b``.

        Parameters
        ----------
        a, b : float
            Limits, finite; ``a > b`` gives the negated integral.
        extrapolate : bool or "periodic", optional
            Overrides the object's rule: True extends the end pieces, False gives NaN for a
            limit outside ``[x_0, x_m]``, "periodic" counts whole periods and wraps the rest.
            With decreasing breakpoints the period is ``|x_m - x_0|`` (as for evaluation);
            scipy 1.17's BPoly takes the negative ``x_m - x_0`` there and returns other
            numbers, so this deliberately differs from it (tests/test_piecewise.py checks it
            against BPoly on the same polynomial over increasing breakpoints).

        Returns
        -------
        ndarray
            Shape ``value_shape`` (0-d for a scalar polynomial), computed in float64 from the
            antiderivative and rounded once to the dtype of ``c``.
        """
        ext = check_extrapolate(self.extrapolate if extrapolate is None else extrapolate)
        return np.asarray(bpoly_integrate(self._c, self._x, a, b, ext).astype(self._c.dtype))
