"""Bezier curves evaluated by de Casteljau's algorithm on OpenCL (kernel: ``kernels/bezier.cl``).

:class:`Bezier` is the public evaluator; :func:`bezier_evaluate_cl` is the kernel twin of
:func:`clinterp.reference.bernstein.bezier_evaluate` (same signature plus ``device``, ``chunk``
and ``stats``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import engine
from ._validate import as_real_array, check_backend, check_int, result_dtype
from .reference.bernstein import (
    _coefficients,
    bezier_derivative_coefficients,
    bezier_evaluate,
    bezier_split,
    degree_elevate,
)

__all__ = ["MAX_KERNEL_DEGREE", "Bezier", "bezier_evaluate_cl"]

#: highest degree the OpenCL kernel accepts (the numpy backend has no limit)
MAX_KERNEL_DEGREE = 64


def _lanes(dtype: np.dtype) -> int:
    """Points per work-item: the vector width (measured on PoCL, AVX-512, 2 cores).

    float32: 16 lanes at every degree (degree 64, 3-D: ~5 M points/s against ~3 with 8 lanes).
    float64: 8 lanes at every degree since the triangles of the components advance together in
    bezier.cl (3-D, 1e6 points, A/B: degree 20 ~27-43 against ~17-24, degree 30 ~17-22 against
    ~9-10 M points/s with 4 lanes).
    """
    if dtype == np.float32:
        return 16
    return 8


def _slot_table(d: np.ndarray, vw: int) -> np.ndarray:
    """Control points in the kernel's output-slot order: ``t[k, j, i] = d[j, (k*vw + i) % dim]``.

    A work-item computes ``vw`` points as ``dim`` vectors of ``vw`` lanes, lane ``i`` of vector
    ``k`` being component ``(k*vw + i) % dim`` of point ``(k*vw + i) // dim`` (see bezier.cl).
    """
    dim = d.shape[1]
    comp = (np.arange(dim)[:, None] * vw + np.arange(vw)[None, :]) % dim  # (dim, vw)
    return np.ascontiguousarray(d[:, comp].transpose(1, 0, 2))  # (dim, N+1, vw)


def bezier_evaluate_cl(
    c: ArrayLike,
    x: ArrayLike,
    nu: int = 0,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """Kernel twin of :func:`clinterp.reference.bernstein.bezier_evaluate`.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points; trailing axes form the value shape. ``N <= MAX_KERNEL_DEGREE`` (after
        differentiation).
    x : array_like
        Parameter values, any shape (outside [0, 1] the polynomial is extrapolated).
    nu : int
        Derivative order >= 0; the hodograph control points are formed on the host in float64.
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts.
    chunk : int, optional
        Points per kernel launch (results do not depend on it).
    stats : dict, optional
        Filled by :func:`clinterp.engine.launch` (``kernel_s``, ``chunks``, ``chunk``).

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``, dtype ``result_dtype(x, c)``.

    Notes
    -----
    Accuracy (clinterp.bounds ``"bezier"``), against the float64 value at the same inputs, with
    ``N`` the degree of the evaluated polynomial (``degree - nu``) and ``max|c|`` the largest
    ``|control point|`` of it (for ``nu > 0``, of the hodograph):
    float32: ``|error| <= (1.5 * N + 1) * eps32 * max|c|`` for ``x`` in [0, 1], times
    ``(|x| + |1 - x|)**N`` outside. float64: the tests check ``1e-12 * max|c|``.
    """
    c = _coefficients(c)
    nu = check_int(nu, "nu", 0)
    x = as_real_array(x, "x")
    if chunk is not None:
        chunk = check_int(chunk, "chunk", 1)
    if stats is not None and not isinstance(stats, dict):
        raise TypeError(f"stats must be a dict or None, got {type(stats).__name__}")
    return _evaluate_cl(c, x, nu, device, chunk, stats)


def _evaluate_cl(
    c: np.ndarray, x: np.ndarray, nu: int, device: Any, chunk: int | None, stats: dict | None
) -> np.ndarray:
    """:func:`bezier_evaluate_cl` on arguments that are already validated."""
    dt = result_dtype(x, c)
    d = bezier_derivative_coefficients(c.astype(np.float64), nu)
    degree = d.shape[0] - 1
    if degree > MAX_KERNEL_DEGREE:
        raise ValueError(
            f"the OpenCL kernel supports degree <= {MAX_KERNEL_DEGREE}, got degree {degree} "
            f"(c has shape {c.shape}); use backend='numpy'"
        )
    vshape = c.shape[1:]
    dim = math.prod(vshape)
    if dim == 0:
        return np.zeros((*x.shape, *vshape), dtype=dt)
    rt = engine.get_runtime(device)
    rt.check_dtype(dt)
    vw = _lanes(dt) if rt.variant == "lanes" else 1
    prog = rt.program("bezier", dt, {"N": degree, "DIM": dim, "VW": vw})
    (out,) = engine.launch(
        rt,
        prog,
        "bezier_eval",
        n=x.size,
        inputs=[x.astype(dt, copy=False).reshape(-1)],
        outputs=[((dim,), dt)],
        consts=[_slot_table(d.astype(dt).reshape(degree + 1, dim), vw)],
        chunk=chunk,
        points_per_item=vw,
        stats=stats,
    )
    return out.reshape(x.shape + vshape)


class Bezier:
    """A Bezier polynomial (curve) ``P(x) = sum_k c_k B_{N,k}(x)`` on the domain [0, 1].

    Parameters
    ----------
    c : array_like, shape (degree + 1,) or (degree + 1, *value_shape)
        Control points; e.g. ``(degree + 1, 3)`` for a space curve. Any trailing value shape is
        accepted. Must be finite.
    backend : {"opencl", "numpy"}
        Default implementation: the OpenCL kernel or the numpy reference.
    device : optional
        Default OpenCL device (see :func:`clinterp.engine.get_runtime`).

    Notes
    -----
    Parameters outside [0, 1] evaluate the same polynomial (extrapolation); there, de Casteljau
    steps are no longer convex combinations and rounding errors grow like ``(|x| + |1-x|)^N``.
    The result dtype follows numpy promotion of ``x`` and ``c``: float32 only when both are
    float32, float64 otherwise. Methods that return new curves (:meth:`derivative`,
    :meth:`split`, :meth:`elevate`) keep the dtype of ``c``: their control points are computed in
    float64 and rounded once. For the float32 error bound see :meth:`__call__`.

    Examples
    --------
    >>> import numpy as np, clinterp
    >>> curve = clinterp.Bezier([[0.0, 0.0], [1.0, 2.0], [2.0, 0.0]])
    >>> curve([0.0, 0.5, 1.0], backend="numpy")
    array([[0., 0.],
           [1., 1.],
           [2., 0.]])
    """

    def __init__(self, c: ArrayLike, *, backend: str = "opencl", device: Any = None) -> None:
        self._c = _coefficients(c)
        self._c.setflags(write=False)
        self.backend = check_backend(backend)
        if device is not None and isinstance(device, bool):
            raise TypeError("device must be None, an index, a name or a pyopencl object")
        self.device = device

    @property
    def c(self) -> np.ndarray:
        """Control points, shape ``(degree + 1, *value_shape)`` (read-only)."""
        return self._c

    @property
    def degree(self) -> int:
        """Polynomial degree N."""
        return int(self._c.shape[0] - 1)

    @property
    def value_shape(self) -> tuple[int, ...]:
        """Shape of one value, ``c.shape[1:]``."""
        return tuple(self._c.shape[1:])

    @property
    def dim(self) -> int:
        """Number of scalar components of a value (1 for a scalar polynomial)."""
        return int(math.prod(self.value_shape))

    def __repr__(self) -> str:
        return (
            f"Bezier(degree={self.degree}, value_shape={self.value_shape}, "
            f"dtype={self._c.dtype}, backend={self.backend!r})"
        )

    def __call__(
        self,
        x: ArrayLike,
        nu: int = 0,
        *,
        backend: str | None = None,
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray:
        """Evaluate the polynomial (or its ``nu``-th derivative) at ``x``.

        Parameters
        ----------
        x : array_like
            Parameter values, any shape; finite.
        nu : int
            Derivative order >= 0.
        backend : {"opencl", "numpy"}, optional
            Overrides the object's backend.
        device : optional
            Overrides the object's device (OpenCL only).
        chunk : int, optional
            Points per kernel launch (OpenCL only; results do not depend on it).

        Returns
        -------
        ndarray
            Shape ``x.shape + value_shape``; float32 if ``x`` and ``c`` are float32, else
            float64.

        Notes
        -----
        Accuracy (clinterp.bounds ``"bezier"``), against the float64 value at the same inputs,
        with ``N = max(degree - nu, 0)`` and ``max|c|`` over the evaluated control points (the
        hodograph's for ``nu > 0``): float32: ``|error| <= (1.5 * N + 1) * eps32 * max|c|``
        for ``x`` in [0, 1] (a cubic: ``5.5 * eps32 * max|c|``), times ``(|x| + |1 - x|)**N``
        outside (extrapolation). float64: the tests check ``1e-12 * max|c|``.
        """
        backend = check_backend(self.backend if backend is None else backend)
        nu = check_int(nu, "nu", 0)
        x = as_real_array(x, "x")
        if chunk is not None:
            chunk = check_int(chunk, "chunk", 1)
        dt = result_dtype(x, self._c)
        x = x.astype(dt, copy=False)
        if backend == "numpy":
            return bezier_evaluate(self._c, x, nu)
        dev = self.device if device is None else device
        return _evaluate_cl(self._c, x, nu, dev, chunk, None)

    def _new(self, c64: np.ndarray) -> Bezier:
        """A curve with control points ``c64`` (computed in float64), in the dtype of ``c``.

        The one rule of every method that returns a new curve: the control points are computed
        in float64 from ``c`` and rounded once to ``c.dtype`` (float32 stays float32, each point
        within half an ulp of the float64 result); backend and device are kept.
        """
        return Bezier(c64.astype(self._c.dtype), backend=self.backend, device=self.device)

    def derivative(self, nu: int = 1) -> Bezier:
        """The ``nu``-th derivative as a :class:`Bezier` of degree ``max(N - nu, 0)``.

        Its control points (the hodograph's) are computed in float64 and rounded once to the
        dtype of ``c``.
        """
        nu = check_int(nu, "nu", 0)
        return self._new(bezier_derivative_coefficients(self._c.astype(np.float64), nu))

    def split(self, s: float = 0.5) -> tuple[Bezier, Bezier]:
        """Subdivide at parameter ``s`` (de Casteljau subdivision).

        Parameters
        ----------
        s : float
            Split parameter, usually in (0, 1).

        Returns
        -------
        left, right : Bezier
            Same degree, with ``left(t) == self(s t)`` and ``right(t) == self(s + (1 - s) t)``;
            control points computed in float64 (with ``s`` as given) and rounded once to the
            dtype of ``c``.
        """
        left, right = bezier_split(self._c.astype(np.float64), s)
        return self._new(left), self._new(right)

    def elevate(self) -> Bezier:
        """The same polynomial written with degree ``N + 1`` (degree elevation).

        The control points are computed in float64 and rounded once to the dtype of ``c``.
        """
        return self._new(degree_elevate(self._c.astype(np.float64)))
