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
    _weights,
    bernstein_product,
    bezier_antiderivative_coefficients,
    bezier_derivative_coefficients,
    bezier_evaluate,
    bezier_integrate,
    bezier_split,
    degree_elevate,
    rational_bezier_evaluate,
    rational_from_homogeneous,
    rational_to_homogeneous,
)

__all__ = ["MAX_KERNEL_DEGREE", "MAX_KERNEL_RATIONAL_NU", "Bezier", "bezier_evaluate_cl",
           "rational_bezier_evaluate_cl"]

#: highest degree the OpenCL kernel accepts (the numpy backend has no limit)
MAX_KERNEL_DEGREE = 64
#: highest derivative order of the rational kernel (its private arrays are sized by it; the
#: numpy backend has no limit)
MAX_KERNEL_RATIONAL_NU = 16


def _streaming(degree: int, dim: int) -> bool:
    """Whether a curve is cheap enough per point that memory traffic bounds the kernel (see
    :meth:`clinterp.engine.Runtime.layout`; measured at 3-D, degrees 1-15)."""
    return degree <= 7 and dim <= 4


def _private_bytes(degree: int, dim: int, vw: int, itemsize: int, nu: int = -1) -> int:
    """Upper bound of one work-item's private arrays in bezier.cl (``nu >= 0``: the rational
    kernel): ``DIM <= 8`` triangles of ``N + 1`` vectors advance together, with the
    parameters of each output vector; a larger ``DIM`` keeps one triangle."""
    vec = vw * itemsize
    if nu >= 0:
        return (degree + 1 + 2 * (nu + 1) + 4) * vec
    return ((dim if dim <= 8 else 1) * (degree + 3) + 4) * vec


def _slot_table(d: np.ndarray, vw: int) -> np.ndarray:
    """Control points in the kernel's output-slot order: ``t[k, j, i] = d[j, (k*vw + i) % dim]``.

    A work-item computes ``vw`` points as ``dim`` vectors of ``vw`` lanes, lane ``i`` of vector
    ``k`` being component ``(k*vw + i) % dim`` of point ``(k*vw + i) // dim`` (see bezier.cl).
    """
    dim = d.shape[1]
    comp = (np.arange(dim)[:, None] * vw + np.arange(vw)[None, :]) % dim  # (dim, vw)
    return np.ascontiguousarray(d[:, comp].transpose(1, 0, 2))  # (dim, N+1, vw)


def _check_launch(chunk: Any, stats: Any) -> int | None:
    """Validate the launch options of a kernel twin: ``chunk`` (int >= 1 or None) and
    ``stats`` (dict or None); returns the chunk."""
    if chunk is not None:
        chunk = check_int(chunk, "chunk", 1)
    if stats is not None and not isinstance(stats, dict):
        raise TypeError(f"stats must be a dict or None, got {type(stats).__name__}")
    return chunk


def _frozen(a: np.ndarray, given: Any) -> np.ndarray:
    """``a`` (validated from the caller's ``given``) as a read-only array of the object's own:
    copied when it may share memory with ``given``, so the caller's array stays writable and
    later writes to it do not reach the object."""
    if isinstance(given, np.ndarray) and np.may_share_memory(a, given):
        a = a.copy()
    a.setflags(write=False)
    return a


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
    chunk = _check_launch(chunk, stats)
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
    lay = rt.layout("bezier", dt, streaming=_streaming(degree, dim))
    vw = lay.lanes
    prog = rt.program("bezier", dt, {"N": degree, "DIM": dim, "VW": vw, "BZ_KERNELS": 1})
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
        local_size=lay.local_size,
        private_bytes=_private_bytes(degree, dim, vw, dt.itemsize),
        stats=stats,
    )
    return out.reshape(x.shape + vshape)


def rational_bezier_evaluate_cl(
    c: ArrayLike,
    w: ArrayLike,
    x: ArrayLike,
    nu: int = 0,
    *,
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> np.ndarray:
    """Kernel twin of :func:`clinterp.reference.bernstein.rational_bezier_evaluate`.

    The homogeneous control points ``[w c, w]`` and their hodographs up to order ``nu`` are
    formed on the host in float64 and rounded once; the kernel (``bezier_rational`` in
    bezier.cl) evaluates them by de Casteljau, one point per vector lane, and applies the
    division and the Leibniz rule in the same work-item.

    Parameters
    ----------
    c : array_like, shape (N + 1, ...)
        Control points; ``N <= MAX_KERNEL_DEGREE``.
    w : array_like, shape (N + 1,)
        Weights, > 0.
    x : array_like
        Parameter values, any shape, finite.
    nu : int
        Derivative order, ``0 <= nu <= MAX_KERNEL_RATIONAL_NU``.
    device, chunk, stats
        As for :func:`bezier_evaluate_cl`.

    Returns
    -------
    ndarray
        Shape ``x.shape + c.shape[1:]``, dtype ``result_dtype(x, c)``.

    Notes
    -----
    Accuracy (float32, ``nu = 0``, ``x`` in [0, 1]): ``A`` and ``W`` each carry the de Casteljau
    bound ``(1.5 N + 1) eps max|h|`` of their homogeneous control points ``h``; the quotient
    ``A / W`` then has relative error at most ``(1.5 N + 1) eps (max|w c| / (W |P|) + max w /
    W) + eps/2`` per component, i.e. ``|error| <= (1.5 N + 1.5) eps (max|w c| + max(w) |P|) /
    min_[0,1] W``. With ``min W >= min(w)``: ``(1.5 N + 1.5) eps (max|w c| + max(w) |P|) /
    min(w)``. The quarter circle (``N = 2``) measures within a few ulp of radius 1 in both
    dtypes (tests/test_bezier_rational.py).
    """
    c = _coefficients(c)
    w = _weights(w, c.shape[0])
    nu = check_int(nu, "nu", 0)
    x = as_real_array(x, "x")
    chunk = _check_launch(chunk, stats)
    return _rational_cl(c, w, x, nu, device, chunk, stats)


def _rational_cl(
    c: np.ndarray, w: np.ndarray, x: np.ndarray, nu: int, device: Any, chunk: int | None,
    stats: dict | None,
) -> np.ndarray:
    """:func:`rational_bezier_evaluate_cl` on arguments that are already validated."""
    dt = result_dtype(x, c)
    degree = c.shape[0] - 1
    if degree > MAX_KERNEL_DEGREE:
        raise ValueError(
            f"the OpenCL kernel supports degree <= {MAX_KERNEL_DEGREE}, got degree {degree} "
            f"(c has shape {c.shape}); use backend='numpy'"
        )
    if nu > MAX_KERNEL_RATIONAL_NU:
        raise ValueError(
            f"the OpenCL rational kernel supports nu <= {MAX_KERNEL_RATIONAL_NU}, got nu {nu}; "
            "use backend='numpy'"
        )
    vshape = c.shape[1:]
    dim = math.prod(vshape)
    if dim == 0:
        return np.zeros((*x.shape, *vshape), dtype=dt)
    h = rational_to_homogeneous(c, w)
    # hodographs q = 0..nu, each (dim + 1, deg_q + 1), one after the other
    table = np.concatenate(
        [bezier_derivative_coefficients(h, q).T.reshape(-1) for q in range(nu + 1)]
    ).astype(dt)
    rt = engine.get_runtime(device)
    rt.check_dtype(dt)
    lay = rt.layout("bezier_rational", dt)
    vw = lay.lanes
    prog = rt.program("bezier", dt, {"N": degree, "DIM": dim, "VW": vw, "NU": nu,
                                     "BZ_KERNELS": 2})
    (out,) = engine.launch(
        rt,
        prog,
        "bezier_rational",
        n=x.size,
        inputs=[x.astype(dt, copy=False).reshape(-1)],
        outputs=[((dim,), dt)],
        consts=[table],
        chunk=chunk,
        points_per_item=vw,
        local_size=lay.local_size,
        private_bytes=_private_bytes(degree, dim, vw, dt.itemsize, nu),
        stats=stats,
    )
    return out.reshape(x.shape + vshape)


class Bezier:
    """A Bezier polynomial (curve) ``P(x) = sum_k c_k B_{N,k}(x)`` on the domain [0, 1], or a
    rational Bezier curve ``P(x) = sum_k w_k c_k B_{N,k}(x) / sum_k w_k B_{N,k}(x)``.

    Parameters
    ----------
    c : array_like, shape (degree + 1,) or (degree + 1, *value_shape)
        Control points; e.g. ``(degree + 1, 3)`` for a space curve. Any trailing value shape is
        accepted. Must be finite.
    w : array_like, shape (degree + 1,), optional
        Weights (finite, > 0) of a rational curve; ``None`` (the default): a polynomial.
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
    :meth:`antiderivative`, :meth:`split`, :meth:`elevate`) keep the dtype of ``c``: their
    control points are computed in float64 and rounded once. For the float32 error bound see
    :meth:`__call__`.

    A rational curve is evaluated in homogeneous coordinates ``[w c, w]`` (one more component)
    by the same de Casteljau algorithm and divided at the end, in the kernel; its derivatives
    follow from the generalised Leibniz rule (see
    :func:`clinterp.reference.bernstein.rational_bezier_evaluate`). :meth:`split` and
    :meth:`elevate` work in homogeneous space; :meth:`derivative` returns the rational Bezier of
    degree ``2 N`` of ``P' = (A' W - A W') / W^2`` (order ``nu``: degree ``(nu + 1) N``, over
    ``W^(nu + 1)``); :meth:`antiderivative` and
    :meth:`integrate` are for polynomials only (NotImplementedError for rational curves).

    Examples
    --------
    >>> import numpy as np, clinterp
    >>> curve = clinterp.Bezier([[0.0, 0.0], [1.0, 2.0], [2.0, 0.0]])
    >>> curve([0.0, 0.5, 1.0], backend="numpy")
    array([[0., 0.],
           [1., 1.],
           [2., 0.]])
    >>> arc = clinterp.Bezier([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], w=[1, np.sqrt(0.5), 1])
    >>> p = arc(np.linspace(0, 1, 5), backend="numpy")
    >>> bool(np.allclose(np.hypot(p[:, 0], p[:, 1]), 1.0))
    True
    """

    def __init__(
        self, c: ArrayLike, *, w: ArrayLike | None = None, backend: str = "opencl",
        device: Any = None,
    ) -> None:
        self._c = _frozen(_coefficients(c), c)
        self._w: np.ndarray | None = None
        if w is not None:
            self._w = _frozen(_weights(w, self._c.shape[0]), w)
        self.backend = check_backend(backend)
        if device is not None and isinstance(device, bool):
            raise TypeError("device must be None, an index, a name or a pyopencl object")
        self.device = device

    @property
    def c(self) -> np.ndarray:
        """Control points, shape ``(degree + 1, *value_shape)`` (read-only)."""
        return self._c

    @property
    def w(self) -> np.ndarray | None:
        """Weights, shape ``(degree + 1,)`` (read-only), or None for a polynomial."""
        return self._w

    @property
    def rational(self) -> bool:
        """True for a rational curve (weights given)."""
        return self._w is not None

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
        rat = ", rational=True" if self._w is not None else ""
        return (
            f"Bezier(degree={self.degree}, value_shape={self.value_shape}, "
            f"dtype={self._c.dtype}{rat}, backend={self.backend!r})"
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
        """Evaluate the curve (or its ``nu``-th derivative) at ``x``.

        Parameters
        ----------
        x : array_like
            Parameter values, any shape; finite.
        nu : int
            Derivative order >= 0 (rational curves on the OpenCL backend: at most
            ``MAX_KERNEL_RATIONAL_NU``).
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
        outside (extrapolation). float64: the tests check ``1e-12 * max|c|``. Rational curves:
        see :func:`rational_bezier_evaluate_cl` (``nu = 0``: ``(1.5 N + 1.5) eps32 (max|w c| +
        max(w) |P|) / min(w)``).
        """
        backend = check_backend(self.backend if backend is None else backend)
        nu = check_int(nu, "nu", 0)
        x = as_real_array(x, "x")
        if chunk is not None:
            chunk = check_int(chunk, "chunk", 1)
        dt = result_dtype(x, self._c)
        x = x.astype(dt, copy=False)
        dev = self.device if device is None else device
        if self._w is not None:
            if backend == "numpy":
                return rational_bezier_evaluate(self._c, self._w, x, nu)
            return _rational_cl(self._c, self._w, x, nu, dev, chunk, None)
        if backend == "numpy":
            return bezier_evaluate(self._c, x, nu)
        return _evaluate_cl(self._c, x, nu, dev, chunk, None)

    def _new(self, c64: np.ndarray, w64: np.ndarray | None = None) -> Bezier:
        """A curve with control points ``c64`` (computed in float64), in the dtype of ``c``.

        The one rule of every method that returns a new curve: the control points (and weights)
        are computed in float64 from ``c`` and rounded once to ``c.dtype`` (float32 stays
        float32, each point within half an ulp of the float64 result); backend and device are
        kept.
        """
        w = None if w64 is None else w64.astype(self._c.dtype)
        return Bezier(c64.astype(self._c.dtype), w=w, backend=self.backend, device=self.device)

    def _homogeneous(self) -> np.ndarray:
        """``[w c, w]`` in float64, shape ``(N + 1, dim + 1)`` (rational curves only)."""
        assert self._w is not None
        return rational_to_homogeneous(self._c.astype(np.float64), self._w.astype(np.float64))

    def _from_homogeneous(self, h: np.ndarray) -> Bezier:
        c, w = rational_from_homogeneous(h, self.value_shape)
        return self._new(c, w)

    def derivative(self, nu: int = 1) -> Bezier:
        """The ``nu``-th derivative as a :class:`Bezier`.

        Polynomial: degree ``max(N - nu, 0)``, the hodograph's control points, computed in
        float64 and rounded once to the dtype of ``c``.

        Rational (``P = A / W``): ``P^(m) = D_m / W^(m + 1)`` with ``D_0 = A`` and
        ``D_{m+1} = D_m' W - (m + 1) D_m W'`` (quotient rule; the common factor ``W^m``
        cancels), so the ``nu``-th derivative is a rational Bezier curve of degree
        ``(nu + 1) N``: its weights are the Bernstein coefficients of ``W^(nu + 1)`` (all
        > 0), its homogeneous points those of ``D_nu`` (degree ``(nu + 1) N - nu``, elevated
        ``nu`` times). They are formed exactly that way in float64, after scaling the weights
        by a power of two (exact, the curve is unchanged) so that the largest is in
        [0.5, 1): the powers of ``W`` then neither overflow nor (unless the weights span more
        than the dtype holds to the power ``nu + 1``) underflow. For evaluation alone
        ``curve(x, nu)`` is cheaper and more accurate (no degree growth).

        Raises
        ------
        ValueError
            For a rational curve whose derivative's weights (``W^(nu + 1)``) or control points
            do not fit the dtype of ``c`` (weights spanning about ``1e38^(1/(nu+1))`` in
            float32).
        """
        nu = check_int(nu, "nu", 0)
        if self._w is None:
            return self._new(bezier_derivative_coefficients(self._c.astype(np.float64), nu))
        h = self._homogeneous()
        if nu == 0:
            return self._from_homogeneous(h)
        if h.shape[0] == 1:  # a constant: its derivative is 0 (weight 1)
            return self._new(np.zeros(self._c.shape), np.ones(1))
        h = h * 2.0 ** -np.frexp(h[:, -1].max())[1]  # exact: max weight in [0.5, 1)
        d, wp = h[:, :-1], h[:, -1]
        dw = bezier_derivative_coefficients(wp[:, None], 1)
        den = wp
        for m in range(nu):
            dd = bezier_derivative_coefficients(d, 1)
            d = bernstein_product(dd, wp[:, None]) - (m + 1) * bernstein_product(d, dw)
            d = degree_elevate(d)  # to the degree of W^(m + 2)
            den = bernstein_product(den, wp)
        with np.errstate(over="ignore", under="ignore", invalid="ignore", divide="ignore"):
            c64, w64 = rational_from_homogeneous(np.concatenate([d, den[:, None]], axis=1),
                                                 self.value_shape)
            c_dt, w_dt = c64.astype(self._c.dtype), w64.astype(self._c.dtype)
        if not ((w_dt > 0).all() and np.isfinite(w_dt).all() and np.isfinite(c_dt).all()):
            raise ValueError(
                f"derivative({nu}) of this rational curve needs weights W^{nu + 1} spanning "
                f"{float(w64.min())!r} .. {float(w64.max())!r} (and control points up to "
                f"{float(np.abs(c64).max())!r}), which {self._c.dtype} does not hold (w spans "
                f"{float(self._w.min())!r} .. {float(self._w.max())!r}); evaluate curve(x, nu) "
                "instead"
            )
        return Bezier(c_dt, w=w_dt, backend=self.backend, device=self.device)

    def antiderivative(self, nu: int = 1) -> Bezier:
        """The ``nu``-th antiderivative as a :class:`Bezier` of degree ``N + nu``, zero at 0.

        One integration: ``e_0 = 0``, ``e_j = (c_0 + ... + c_{j-1}) / (N + 1)``
        (:func:`~clinterp.reference.bernstein.bezier_antiderivative_coefficients`), computed in
        float64 and rounded once to the dtype of ``c``. Like the curve itself it is defined for
        every ``x`` (outside [0, 1] the polynomial is extended).

        Raises
        ------
        NotImplementedError
            For a rational curve: its antiderivative is not a (rational) polynomial in general
            (logarithms, arctangents); integrate ``curve(x)`` numerically instead, e.g. with
            :func:`scipy.integrate.quad` or Gauss-Legendre points.
        """
        nu = check_int(nu, "nu", 0)
        self._polynomial_only("antiderivative")
        return self._new(bezier_antiderivative_coefficients(self._c.astype(np.float64), nu))

    def integrate(self, a: float = 0.0, b: float = 1.0) -> np.ndarray:
        """Definite integral ``int_a^b P(x) dx``.

        Parameters
        ----------
        a, b : float
            Limits, finite. Outside [0, 1] the polynomial is extended (as
            :class:`scipy.interpolate.BPoly` does with ``extrapolate=True``); ``a > b`` gives
            the negated integral.

        Returns
        -------
        ndarray
            Shape ``value_shape`` (0-d for a scalar polynomial), in the dtype of ``c``: computed
            in float64 as ``E(b) - E(a)`` with ``E`` the antiderivative, rounded once.

        Raises
        ------
        NotImplementedError
            For a rational curve (see :meth:`antiderivative`).
        """
        self._polynomial_only("integrate")
        return np.asarray(bezier_integrate(self._c, a, b).astype(self._c.dtype))

    def _polynomial_only(self, what: str) -> None:
        if self._w is not None:
            raise NotImplementedError(
                f"{what}() is defined for polynomial Bezier curves only (this one is rational, "
                "w is set): the integral of a rational curve is not a rational Bezier curve in "
                "general; integrate curve(x) numerically (e.g. scipy.integrate.quad)"
            )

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
            dtype of ``c``. A rational curve is split in homogeneous space (the pieces are
            rational with the split weights; for ``s`` in [0, 1] they stay > 0).
        """
        if self._w is None:
            left, right = bezier_split(self._c.astype(np.float64), s)
            return self._new(left), self._new(right)
        hl, hr = bezier_split(self._homogeneous(), s)
        for h, side in ((hl, "left"), (hr, "right")):
            if not (h[:, -1] > 0).all():
                raise ValueError(
                    f"split at s={s!r} gives the {side} piece non-positive weights "
                    f"{h[:, -1].tolist()}; split a rational curve at s in [0, 1]"
                )
        return self._from_homogeneous(hl), self._from_homogeneous(hr)

    def elevate(self) -> Bezier:
        """The same curve written with degree ``N + 1`` (degree elevation).

        The control points are computed in float64 and rounded once to the dtype of ``c``; a
        rational curve is elevated in homogeneous space.
        """
        if self._w is None:
            return self._new(degree_elevate(self._c.astype(np.float64)))
        return self._from_homogeneous(degree_elevate(self._homogeneous()))
