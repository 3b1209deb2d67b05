"""Least-squares fitting of 1-D polynomials/splines and N-D tensor-product polynomials.

Host-side numpy. Every fit builds a dense design matrix whose basis is scaled to its box
(Bernstein polynomials on ``[lo, hi]`` mapped to ``[0, 1]``, power polynomials on ``[lo, hi]``
mapped to ``[-1, 1]``, B-splines on their knots), scales the columns to unit 2-norm and solves by
a QR factorisation followed by an SVD of the triangular factor. The numerical rank (singular
values above ``max(n, m) * eps * s_max``, numpy's ``matrix_rank`` rule) and the 2-norm condition
number of the column-scaled design are computed for every fit; a design with fewer samples than
coefficients or with rank below the number of coefficients raises :class:`~clinterp.errors.FitError`
instead of returning a model that is not determined by the data.

The scattered N-D design is the cookbook's: row ``s`` holds
``F_{i_1...i_N}(u_s) = A^1_{i_1}(u_{s,1}) ... A^N_{i_N}(u_{s,N})`` with the multi-index in C order
(the first axis varies slowest), so the solution reshapes to coefficients of shape
``(m_1, ..., m_N) + value_shape``. On a full grid the design is a Kronecker product and
:func:`fit_tensor_grid` applies each axis's pseudo-inverse along that axis instead (ERRATA 6).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._validate import as_real_array, check_int, check_knots
from .errors import FitError
from .reference.bernstein import bernstein_basis
from .reference.bspline import bspline_basis

__all__ = ["PowerPolynomial", "fit_polynomial_1d", "fit_tensor", "fit_tensor_grid"]

_EPS = float(np.finfo(np.float64).eps)


# --------------------------------------------------------------------------------------------
# the solver
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SolveInfo:
    """Diagnostics of one least-squares solve (internal; surfaced by the distortion model)."""

    n_samples: int
    n_coefficients: int
    rank: int
    condition: float


#: design rows per block: blocks of about this many bytes (float64) are formed at a time
_BLOCK_BYTES = 64 << 20


def _solve(a: np.ndarray, y: np.ndarray, what: str = "fit",
           weights: np.ndarray | None = None) -> tuple[np.ndarray, SolveInfo]:
    """Least-squares solution of ``a @ c ≈ y`` (``y`` of shape (n, p)) with rank checks."""
    if y.shape[1] > a.shape[1]:  # many right-hand sides (a pseudo-inverse): factor a alone
        return _solve_dense(a, y, what)
    return _solve_rows(lambda sl: a[sl], a.shape[0], a.shape[1], y, what, weights)


class LeastSquares:
    """Streaming least squares: the triangular factor of the weighted ``[A | Y]``, row block by
    row block (a tall-skinny QR that never forms ``Q``).

    ``add(a, y, w)`` stacks a block under the current factor and re-triangularises it with
    LAPACK's Householder QR (``mode='r'``), so memory is one block plus an ``(m+p)^2`` factor,
    whatever the number of samples, and the residual norms come with the factor: the column
    norms of its ``Y`` corner. Householder QR is backward stable column by column, so the
    solution is as accurate as a dense QR solve (no normal equations: their squared condition
    number would lose the answer for the degree 8-10 designs, cond 4e6-3e8).

    Parameters
    ----------
    m : int
        Columns of the design (coefficients per component).
    p : int
        Right-hand sides (value components).
    block_bytes : int
        Rows are gathered into a buffer of about this size (at least ``4 (m + p)`` rows) and
        reduced when it is full: larger blocks run LAPACK faster, smaller ones hold less.
    """

    def __init__(self, m: int, p: int, block_bytes: int = _BLOCK_BYTES) -> None:
        self.m, self.p = m, p
        self.n = 0
        self.weight_sum = 0.0
        width = m + p
        self._flush_rows = max(4 * width, block_bytes // (8 * width))
        self._buf: np.ndarray | None = None  # [R; new rows], allocated on first use
        self._r_rows = 0  # rows of R at the top of the buffer
        self._fill = 0  # rows in the buffer (R and new rows)

    def _buffer(self) -> np.ndarray:
        if self._buf is None:
            self._buf = np.empty((self._flush_rows + self.m + self.p, self.m + self.p))
        return self._buf

    def add(self, a: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> None:
        """Add rows ``a`` (k, m) with values ``y`` (k, p) and residual weights ``w`` (k,)."""
        k = a.shape[0]
        if k == 0:
            return
        if w is not None:
            self.weight_sum += float(np.sum(w))
            self.n += int(np.count_nonzero(w))  # samples that count
        else:
            self.weight_sum += k
            self.n += k
        done = 0
        while done < k:
            buf = self._buffer()
            room = buf.shape[0] - self._fill
            take = min(room, k - done)
            dst = buf[self._fill : self._fill + take]
            dst[:, : self.m] = a[done : done + take]
            dst[:, self.m :] = y[done : done + take]
            if w is not None:
                dst *= w[done : done + take, None]
            self._fill += take
            done += take
            if self._fill == buf.shape[0]:
                self._flush()

    def _flush(self) -> None:
        if self._buf is None or self._fill == self._r_rows:
            return
        r: np.ndarray = np.linalg.qr(self._buf[: self._fill], mode="r")  # type: ignore[assignment]
        self._r_rows = self._fill = r.shape[0]
        self._buf[: r.shape[0]] = r

    @property
    def _r(self) -> np.ndarray:
        self._flush()
        if self._buf is None:
            return np.zeros((0, self.m + self.p))
        return self._buf[: self._r_rows]

    @_r.setter
    def _r(self, value: np.ndarray) -> None:
        buf = self._buffer()
        self._buf = buf if value.shape[0] <= buf.shape[0] else np.empty(
            (value.shape[0] + self._flush_rows, self.m + self.p))
        self._buf[: value.shape[0]] = value
        self._r_rows = self._fill = value.shape[0]

    def merge(self, other: LeastSquares) -> None:
        """Add the rows of another accumulator (through its factor: k-fold cross-validation)."""
        r = other._r
        n, ws = self.n + other.n, self.weight_sum + other.weight_sum
        self.add(r[:, : self.m], r[:, self.m :])
        self.n, self.weight_sum = n, ws
        self._flush()

    def copy(self) -> LeastSquares:
        """An independent accumulator with the same rows."""
        out = LeastSquares(self.m, self.p, block_bytes=0)
        out._r = self._r.copy()
        out.n, out.weight_sum = self.n, self.weight_sum
        return out

    def factor(self) -> np.ndarray:
        """The upper-triangular factor ``R`` of ``[A | Y]`` (zero rows appended to ``m + p``)."""
        self._flush()
        r = self._r
        if r.shape[0] < self.m + self.p:
            r = np.vstack([r, np.zeros((self.m + self.p - r.shape[0], self.m + self.p))])
        return r

    def residual_norms(self) -> np.ndarray:
        """The 2-norm of the (weighted) least-squares residual of each component (p,)."""
        r = self.factor()
        return np.sqrt(np.einsum("ij,ij->j", r[self.m :, self.m :], r[self.m :, self.m :]))

    def solve(self, what: str = "fit") -> tuple[np.ndarray, SolveInfo]:
        """The least-squares solution ``c`` (m, p) and its diagnostics.

        Columns are scaled to unit norm (their norms are those of ``R``'s columns), the scaled
        triangle is decomposed by an SVD for the rank and the condition number, and the solution
        is ``V S^-1 U^T (Q^T Y)`` unscaled. Raises FitError when underdetermined or rank
        deficient.
        """
        n, m = self.n, self.m
        if n < m:
            raise FitError(
                f"{what} is underdetermined: {n} samples for {m} coefficients (need at least "
                f"{m}, and well-spread samples)",
                n_samples=n,
                n_coefficients=m,
            )
        r = self.factor()
        raa, ray = r[:m, :m], r[:m, m:]
        norms = np.sqrt(np.einsum("ij,ij->j", raa, raa))
        safe = np.where(norms > 0, norms, 1.0)
        u, s, vt = np.linalg.svd(raa / safe)
        tol = s[0] * max(n, m) * _EPS if s.size else 0.0
        rank = int(np.count_nonzero(s > tol))
        cond = float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")
        if rank < m:
            empty = np.flatnonzero(norms == 0)
            hint = (
                f"; basis function(s) {empty[:5].tolist()} vanish at every sample"
                if empty.size
                else "; the samples do not determine every coefficient (for example all points "
                "on a plane or a curve, or too few distinct values along an axis)"
            )
            raise FitError(
                f"{what} is rank deficient: design matrix of {n} samples x {m} coefficients "
                f"has numerical rank {rank} < {m} (condition number {cond:.3e}){hint}",
                n_samples=n,
                n_coefficients=m,
                rank=rank,
                condition=cond,
            )
        c = vt.T @ ((u.T @ ray) / s[:, None])
        c /= safe[:, None]
        return c, SolveInfo(n, m, rank, cond)


def _solve_rows(
    rows: Callable[[slice], np.ndarray], n: int, m: int, y: np.ndarray, what: str,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, SolveInfo]:
    """Least squares for a design given by blocks of rows, ``rows(slice) -> (len, m)``, with
    optional residual weights: :class:`LeastSquares` over blocks of about ``_BLOCK_BYTES``."""
    if n < m:
        raise FitError(
            f"{what} is underdetermined: {n} samples for {m} coefficients (need at least {m}, "
            "and well-spread samples)",
            n_samples=n,
            n_coefficients=m,
        )
    acc = LeastSquares(m, y.shape[1])
    step = max(m, _BLOCK_BYTES // (8 * max(m + y.shape[1], 1)))
    for i in range(0, n, step):
        sl = slice(i, min(i + step, n))
        acc.add(rows(sl), y[sl], None if weights is None else weights[sl])
    return acc.solve(what)


def _solve_dense(a: np.ndarray, y: np.ndarray, what: str) -> tuple[np.ndarray, SolveInfo]:
    """One-block solve for many right-hand sides (``y`` wider than ``a``): QR of the scaled
    ``a``, then the SVD of its triangle, as :meth:`LeastSquares.solve`."""
    n, m = a.shape
    if n < m:
        raise FitError(
            f"{what} is underdetermined: {n} samples for {m} coefficients (need at least {m}, "
            "and well-spread samples)",
            n_samples=n,
            n_coefficients=m,
        )
    norms = np.sqrt(np.einsum("ij,ij->j", a, a))
    safe = np.where(norms > 0, norms, 1.0)
    q, r = np.linalg.qr(a / safe)
    acc = LeastSquares(m, y.shape[1])
    acc._r = np.hstack([r * safe, q.T @ y])  # R of [A | Y] up to the Y corner (unused here)
    acc.n = n
    return acc.solve(what)


def _pinv_info(b: np.ndarray, what: str, w: np.ndarray | None = None
               ) -> tuple[np.ndarray, SolveInfo, np.ndarray]:
    """Pseudo-inverse of one axis's basis matrix (via :func:`_solve` on the identity); with
    residual weights ``w``, the weighted one, ``pinv(W B) W``."""
    n = b.shape[0]
    if w is None:
        pinv, info = _solve(b, np.eye(n), what)
    else:
        keep = w > 0
        pinv_k, info = _solve(b[keep] * w[keep, None], np.diag(w[keep]), what)
        pinv = np.zeros((b.shape[1], n))
        pinv[:, keep] = pinv_k
    return pinv, info, np.sqrt(np.einsum("ij,ij->j", b, b))


def _grid_weights(weights: Any, grid_shape: tuple[int, ...]) -> list[np.ndarray] | None:
    """Per-axis weights of a grid fit: a sequence of N vectors, or a full array of the grid's
    shape that is their outer product (anything else breaks the separable solve)."""
    if weights is None:
        return None
    ndim = len(grid_shape)
    if isinstance(weights, (list, tuple)):
        if len(weights) != ndim:
            raise ValueError(f"weights must be {ndim} per-axis vectors (or an array of the grid "
                             f"shape {grid_shape}), got {len(weights)} vectors")
        return [check_weights(wa, grid_shape[a], f"weights[{a}]", f"axes[{a}]")  # type: ignore
                for a, wa in enumerate(weights)]
    w = as_real_array(weights, "weights", dtype=np.float64)
    if w.shape != grid_shape:
        raise ValueError(f"weights must have the grid's shape {grid_shape} (or be {ndim} "
                         f"per-axis vectors), got shape {w.shape}")
    if (w < 0).any() or not (w > 0).any():
        raise ValueError("weights must be non-negative with some positive")
    # a positive rank-1 tensor is the outer product of its fibres through its largest entry
    peak = np.unravel_index(int(np.argmax(w)), w.shape)
    parts = []
    for a in range(ndim):
        idx = list(peak)
        idx[a] = slice(None)  # type: ignore[call-overload]
        parts.append(w[tuple(idx)] / (w[peak] ** ((ndim - 1) / ndim)))
    outer = parts[0]
    for v in parts[1:]:
        outer = np.multiply.outer(outer, v)
    if not np.allclose(outer, w, rtol=1e-12, atol=1e-300):
        raise ValueError(
            "weights on a grid must be separable (an outer product of per-axis weights) to keep "
            "the separable solve; pass per-axis vectors, or use fit_tensor on the flattened grid "
            "for general weights")
    return parts


def _rank_cond(b: np.ndarray) -> tuple[int, float]:
    """Numerical rank and condition number of ``b`` with unit-norm columns (as :func:`_solve`)."""
    norms = np.sqrt(np.einsum("ij,ij->j", b, b))
    s = np.linalg.svd(b / np.where(norms > 0, norms, 1.0), compute_uv=False)
    if b.shape[0] < b.shape[1]:  # a wide matrix: the missing singular values are zero
        s = np.r_[s, np.zeros(b.shape[1] - b.shape[0])]
    rank = int(np.count_nonzero(s > s[0] * max(b.shape) * _EPS))
    return rank, float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def _kron_rows(mats: Sequence[np.ndarray], out: np.ndarray | None = None) -> np.ndarray:
    """Row-wise Kronecker product: ``out[s, (i1, ..., iN)] = prod_a mats[a][s, i_a]`` (C order).

    The last product is written straight into ``out`` (shape ``(n, prod m_a)``, any row stride
    with contiguous columns, e.g. the first columns of a wider block) when given.
    """
    n = mats[0].shape[0]
    if len(mats) == 1:
        if out is None:
            return mats[0]
        out[...] = mats[0]
        return out
    acc = mats[0]
    for b in mats[1:-1]:
        acc = (acc[:, :, None] * b[:, None, :]).reshape(n, -1)
    last = mats[-1]
    if out is None:
        return (acc[:, :, None] * last[:, None, :]).reshape(n, -1)
    np.multiply(acc[:, :, None], last[:, None, :],
                out=out.reshape(n, acc.shape[1], last.shape[1]))
    return out


# --------------------------------------------------------------------------------------------
# argument handling
# --------------------------------------------------------------------------------------------


def _per_axis_int(value: Any, ndim: int, name: str, lo: int = 0) -> tuple[int, ...]:
    if isinstance(value, (list, tuple, np.ndarray)):
        vals = list(value)
        if len(vals) != ndim:
            raise ValueError(
                f"{name} must be an int or a sequence of {ndim} ints (one per axis), "
                f"got {len(vals)} values"
            )
        return tuple(check_int(v, f"{name}[{i}]", lo) for i, v in enumerate(vals))
    return (check_int(value, name, lo),) * ndim


def _box(
    lo: ArrayLike | None, hi: ArrayLike | None, data_lo: np.ndarray, data_hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis box; defaults to the data's bounds. Validated: finite, ``lo < hi``."""
    ndim = data_lo.size
    out = []
    for name, v, default in (("lo", lo, data_lo), ("hi", hi, data_hi)):
        if v is None:
            out.append(np.array(default, dtype=np.float64))
            continue
        arr = as_real_array(v, name, dtype=np.float64, ndim=(0, 1))
        if arr.ndim == 0:
            arr = np.full(ndim, float(arr))
        if arr.shape != (ndim,):
            raise ValueError(
                f"{name} must be a scalar or have shape ({ndim},) (one bound per axis), "
                f"got shape {arr.shape}"
            )
        out.append(arr)
    blo, bhi = out
    bad = ~(blo < bhi)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"degenerate box on axis {i}: need lo < hi, got lo={float(blo[i])}, "
            f"hi={float(bhi[i])}"
            + (" (all samples have the same coordinate there)" if lo is None and hi is None
               else "")
        )
    return blo, bhi


def uniform_clamped_knots(lo: float, hi: float, k: int, n_interior: int) -> np.ndarray:
    """Uniform clamped knot vector on ``[lo, hi]``.

    Parameters
    ----------
    lo, hi : float
        The base interval, ``lo < hi``.
    k : int
        Spline degree.
    n_interior : int
        Number of uniformly spaced interior knots.

    Returns
    -------
    ndarray, shape (n_interior + 2k + 2,)
        ``k+1`` copies of each end and the interior knots: ``n_interior + k + 1`` basis
        functions.
    """
    inner = np.linspace(lo, hi, n_interior + 2)[1:-1]
    return np.concatenate([np.full(k + 1, lo), inner, np.full(k + 1, hi)])


def _knots(
    t: Any, ks: tuple[int, ...], blo: np.ndarray, bhi: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Knot vectors per axis from ``t``: an int (interior-knot count for every axis) or a
    sequence with one entry per axis, each a knot vector or an interior-knot count. With one
    axis, a bare knot vector is accepted too.
    """
    ndim = len(ks)
    if t is None:
        raise ValueError(
            "basis='bspline' needs t: a knot vector per axis, or a number of interior knots "
            "(int, or one per axis) for uniform clamped knots on [lo, hi]"
        )
    if _is_count(t):
        items: list[Any] = [t] * ndim
    elif ndim == 1 and np.ndim(t) == 1 and not any(_is_count(v) for v in t):
        items = [t]
    else:
        items = list(t)
        if len(items) != ndim:
            raise ValueError(
                f"t must give one knot vector (or interior-knot count) per axis: expected "
                f"{ndim}, got {len(items)}"
            )
    out = []
    for a, (item, k) in enumerate(zip(items, ks)):
        name = "t" if ndim == 1 else f"t[{a}]"
        if _is_count(item):
            n_int = check_int(item, f"{name} (number of interior knots)", 0)
            out.append(uniform_clamped_knots(float(blo[a]), float(bhi[a]), k, n_int))
        else:
            out.append(check_knots(item, k, name=name))
    return tuple(out)


def _is_count(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def check_weights(weights: ArrayLike | None, n: int, name: str = "weights",
                  like: str = "x") -> np.ndarray | None:
    """Validate residual weights: None, or shape (n,), finite, >= 0, some positive."""
    if weights is None:
        return None
    w = as_real_array(weights, name, dtype=np.float64, ndim=1)
    if w.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (one per sample of {like}), got shape "
                         f"{w.shape}")
    if (w < 0).any():
        i = int(np.argmax(w < 0))
        raise ValueError(f"{name} must be non-negative, got {name}[{i}]={w[i]}")
    if not (w > 0).any():
        raise ValueError(f"{name} are all zero: no sample would be fitted")
    return w


def _values(y: ArrayLike, n: int, name: str = "y") -> tuple[np.ndarray, tuple[int, ...]]:
    yy = as_real_array(y, name, dtype=np.float64, min_ndim=1)
    if yy.shape[0] != n:
        raise ValueError(
            f"x and {name} have mismatched lengths: {n} samples in x, {yy.shape[0]} in {name} "
            f"(shape {yy.shape})"
        )
    return yy.reshape(n, -1), yy.shape[1:]


# --------------------------------------------------------------------------------------------
# evaluator construction (the classes of other modules, imported lazily)
# --------------------------------------------------------------------------------------------


def _make_bernstein(c: np.ndarray, blo: np.ndarray, bhi: np.ndarray, ndim: int) -> Any:
    from .tensor import TensorBernstein

    return TensorBernstein(c, lo=blo, hi=bhi, ndim=ndim)


def _make_tensor_bspline(t: tuple[np.ndarray, ...], c: np.ndarray, ks: tuple[int, ...]) -> Any:
    from .tensor import TensorBSpline

    return TensorBSpline(t, c, ks)


def _make_bspline(t: np.ndarray, c: np.ndarray, k: int) -> Any:
    from .bspline import BSpline

    return BSpline(t, c, k)


# --------------------------------------------------------------------------------------------
# 1-D
# --------------------------------------------------------------------------------------------


class PowerPolynomial:
    """A (vector-valued) polynomial in the power basis of the variable scaled to its domain.

    ``p(x) = sum_j coef[j] * s**j`` with ``s = (2 x - lo - hi) / (hi - lo)``, so ``s`` runs over
    ``[-1, 1]`` on the domain: numpy's ``Polynomial(coef, domain=[lo, hi], window=[-1, 1])``,
    but with array-valued coefficients.

    Parameters
    ----------
    coef : array_like, shape (degree + 1,) + value_shape
        Coefficients in the scaled variable, lowest degree first.
    domain : (float, float)
        ``(lo, hi)`` with ``lo < hi``.
    """

    def __init__(self, coef: ArrayLike, domain: tuple[float, float]) -> None:
        self.coef = as_real_array(coef, "coef", dtype=np.float64, min_ndim=1, allow_empty=False)
        d = as_real_array(domain, "domain", dtype=np.float64, ndim=1)
        if d.shape != (2,) or not d[0] < d[1]:
            raise ValueError(f"domain must be (lo, hi) with lo < hi, got {d.tolist()}")
        self.domain = (float(d[0]), float(d[1]))

    @property
    def degree(self) -> int:
        """Polynomial degree."""
        return self.coef.shape[0] - 1

    @property
    def value_shape(self) -> tuple[int, ...]:
        """Shape of one value."""
        return self.coef.shape[1:]

    def __call__(self, x: ArrayLike) -> np.ndarray:
        """Evaluate at ``x`` (any shape); returns ``x.shape + value_shape``, float64 (Horner)."""
        xx = as_real_array(x, "x", dtype=np.float64)
        lo, hi = self.domain
        s = ((2.0 * xx - lo - hi) / (hi - lo))[(...,) + (None,) * len(self.value_shape)]
        out = np.broadcast_to(self.coef[-1], xx.shape + self.value_shape).copy()
        for cj in self.coef[-2::-1]:
            out = out * s + cj
        return out

    def to_numpy(self) -> Any:
        """As :class:`numpy.polynomial.Polynomial` (scalar values) or an array of them."""
        from numpy.polynomial import Polynomial

        flat = self.coef.reshape(self.coef.shape[0], -1)
        polys = [Polynomial(flat[:, j], domain=list(self.domain), window=[-1, 1])
                 for j in range(flat.shape[1])]
        if not self.value_shape:
            return polys[0]
        arr = np.empty(len(polys), dtype=object)
        arr[:] = polys
        return arr.reshape(self.value_shape)

    def __repr__(self) -> str:
        return (f"PowerPolynomial(degree={self.degree}, domain={self.domain}, "
                f"value_shape={self.value_shape})")


def fit_polynomial_1d(
    x: ArrayLike,
    y: ArrayLike,
    degree: int,
    *,
    basis: str = "power",
    t: ArrayLike | int | None = None,
    lo: float | None = None,
    hi: float | None = None,
    weights: ArrayLike | None = None,
) -> Any:
    """Least-squares fit of a 1-D polynomial or spline to samples ``(x, y)``.

    Minimises ``sum_s (w_s * (f(x_s) - y_s))**2`` (the weights multiply the residuals, as in
    :func:`numpy.polynomial.polynomial.polyfit` and :func:`scipy.interpolate.make_lsq_spline`).

    Parameters
    ----------
    x : array_like, shape (n,)
        Sample abscissas (finite).
    y : array_like, shape (n,) + value_shape
        Sample values; vector (or array) valued is allowed.
    degree : int
        Polynomial degree (``power``, ``bernstein``) or spline degree ``k`` (``bspline``).
    basis : {"power", "bernstein", "bspline"}
        Basis of the model.
    t : array_like or int, optional
        ``bspline`` only, required: the knot vector (standard convention, ``n + k + 1`` knots for
        ``n`` coefficients), or an int ``m``: uniform clamped knots on ``[lo, hi]`` with ``m``
        interior knots (``k + 1`` copies of each end; ``m + k + 1`` coefficients).
    lo, hi : float, optional
        The box: the interval mapped to ``[-1, 1]`` (power) or ``[0, 1]`` (Bernstein), or that
        carries the uniform knots (bspline). Default: ``min(x)``, ``max(x)``.
    weights : array_like, shape (n,), optional
        Non-negative residual weights.

    Returns
    -------
    PowerPolynomial or TensorBernstein or BSpline
        ``power``: a :class:`PowerPolynomial` on ``(lo, hi)``, called as ``p(x)``;
        ``bernstein``: a :class:`~clinterp.TensorBernstein` with one axis on ``[lo, hi]``, called
        with points of shape ``(..., 1)`` (``p(x[:, None])``); ``bspline``: a
        :class:`~clinterp.BSpline` with knots ``t``, called as ``s(x)``. Coefficients are
        float64 (the fit is computed in float64 whatever the input dtype).

    Raises
    ------
    FitError
        Fewer samples than coefficients, or a rank-deficient design (for example fewer distinct
        ``x`` than coefficients, or a knot interval no sample reaches).
    ValueError, TypeError
        Bad arguments (shapes, NaN, degenerate box, unknown basis).
    """
    if basis not in ("power", "bernstein", "bspline"):
        raise ValueError(f"basis must be 'power', 'bernstein' or 'bspline', got {basis!r}")
    xx = as_real_array(x, "x", dtype=np.float64, ndim=1, allow_empty=False)
    n = xx.size
    yy, vshape = _values(y, n)
    deg = check_int(degree, "degree", 0)
    if t is not None and basis != "bspline":
        raise ValueError(f"t (knots) is only used with basis='bspline', got basis={basis!r}")
    w = check_weights(weights, n)
    blo, bhi = _box(lo, hi, np.array([xx.min()]), np.array([xx.max()]))
    if basis == "power":
        s = (2.0 * xx - blo[0] - bhi[0]) / (bhi[0] - blo[0])
        a = np.polynomial.polynomial.polyvander(s, deg)
    elif basis == "bernstein":
        a = bernstein_basis(deg, (xx - blo[0]) / (bhi[0] - blo[0]))
    else:
        (knots,) = _knots(t if t is None or _is_count(t) else [t], (deg,), blo, bhi)
        a = bspline_basis(knots, deg, xx)
    if w is not None:
        a = a * w[:, None]
        yy = yy * w[:, None]
    c, _ = _solve(a, yy, f"{basis} fit of degree {deg}")
    c = c.reshape((a.shape[1], *vshape))
    if basis == "power":
        return PowerPolynomial(c, (float(blo[0]), float(bhi[0])))
    if basis == "bernstein":
        return _make_bernstein(c, blo, bhi, 1)
    return _make_bspline(knots, c, deg)


# --------------------------------------------------------------------------------------------
# N-D scattered
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TensorFit:
    """Result of a tensor fit before it is wrapped in an evaluator (internal)."""

    basis: str
    coefficients: np.ndarray  # (m_1, ..., m_N) + value_shape
    lo: np.ndarray
    hi: np.ndarray
    degrees: tuple[int, ...]
    knots: tuple[np.ndarray, ...] | None
    info: SolveInfo
    fitted: np.ndarray | None = None  # design @ coefficients, (n,) + value_shape

    def evaluator(self) -> Any:
        """The TensorBernstein / TensorBSpline of this fit."""
        if self.basis == "bernstein":
            return _make_bernstein(self.coefficients, self.lo, self.hi, len(self.degrees))
        assert self.knots is not None
        return _make_tensor_bspline(self.knots, self.coefficients, self.degrees)


def _basis_args(
    ndim: int, degrees: Any, basis: str, t: Any, k: Any
) -> tuple[tuple[int, ...], bool]:
    if basis not in ("bernstein", "bspline"):
        raise ValueError(f"basis must be 'bernstein' or 'bspline', got {basis!r}")
    if basis == "bernstein":
        if t is not None or k is not None:
            raise ValueError("t and k are only used with basis='bspline'")
        if degrees is None:
            raise ValueError("degrees is required for basis='bernstein'")
        return _per_axis_int(degrees, ndim, "degrees"), False
    if k is None and degrees is None:
        raise ValueError("basis='bspline' needs the spline degree: degrees (or k)")
    ks = _per_axis_int(k if k is not None else degrees, ndim, "k" if k is not None else "degrees")
    if k is not None and degrees is not None:
        ds = _per_axis_int(degrees, ndim, "degrees")
        if ds != ks:
            raise ValueError(f"degrees {ds} and k {ks} disagree; give one of them")
    return ks, True


def _axis_basis(
    basis: str, a: int, deg: int, u: np.ndarray, blo: np.ndarray, bhi: np.ndarray,
    knots: tuple[np.ndarray, ...] | None,
) -> np.ndarray:
    if basis == "bernstein":
        return bernstein_basis(deg, (u - blo[a]) / (bhi[a] - blo[a]))
    assert knots is not None
    return bspline_basis(knots[a], deg, u)


def tensor_fit(
    x: ArrayLike,
    y: ArrayLike,
    degrees: Any,
    *,
    basis: str = "bernstein",
    lo: ArrayLike | None = None,
    hi: ArrayLike | None = None,
    t: Any = None,
    k: Any = None,
    what: str = "tensor fit",
    weights: ArrayLike | None = None,
) -> TensorFit:
    """:func:`fit_tensor` without building the evaluator (returns coefficients and diagnostics)."""
    xx = as_real_array(x, "x", dtype=np.float64, ndim=2, allow_empty=False)
    n, ndim = xx.shape
    if ndim < 1:
        raise ValueError(f"x must have shape (n, ndim) with ndim >= 1, got {xx.shape}")
    yy, vshape = _values(y, n)
    w = check_weights(weights, n)
    ks, is_spline = _basis_args(ndim, degrees, basis, t, k)
    blo, bhi = _box(lo, hi, xx.min(axis=0), xx.max(axis=0))
    knots = _knots(t, ks, blo, bhi) if is_spline else None
    shape = tuple(
        (d + 1) if basis == "bernstein" else knots[a].size - d - 1  # type: ignore[index]
        for a, d in enumerate(ks)
    )
    from . import _calib

    design = _calib.Design(basis, ks, blo, bhi, knots)
    res = _calib.fit(_calib.array_source(xx, yy, w), n, design, yy.shape[1], what=what)
    c, info = res.coefficients, res.info
    fitted = np.concatenate([design.rows_t(xx[i : i + design.step]).T @ c
                             for i in range(0, n, design.step)])
    fitted = fitted.reshape((n, *vshape))
    return TensorFit(basis, c.reshape(shape + vshape), blo, bhi, ks, knots, info, fitted)


def fit_tensor(
    x: ArrayLike,
    y: ArrayLike,
    degrees: int | Sequence[int] | None,
    *,
    basis: str = "bernstein",
    lo: ArrayLike | None = None,
    hi: ArrayLike | None = None,
    t: Any = None,
    k: int | Sequence[int] | None = None,
    weights: ArrayLike | None = None,
) -> Any:
    """Least-squares fit of an N-D tensor-product polynomial to scattered samples.

    Solves the cookbook's design ``[F_{i_1...i_N}(u_s)] c ≈ y_s`` with
    ``F = A^1_{i_1}(u_1) ... A^N_{i_N}(u_N)`` for every output component at once.

    Parameters
    ----------
    x : array_like, shape (n, ndim)
        Sample points.
    y : array_like, shape (n,) + value_shape
        Sample values.
    degrees : int or sequence of int
        Degree per axis (one int for all axes). For ``bspline`` this is the spline degree;
        ``k`` is an alias (give either, or both equal).
    basis : {"bernstein", "bspline"}
        Bernstein polynomials on the box, or B-splines on knots ``t``.
    lo, hi : array_like, shape (ndim,) or scalar, optional
        The box (default: the samples' bounding box). Bernstein: mapped to the unit cube;
        bspline: carries the uniform knots when ``t`` gives counts.
    t : sequence of array_like, or int, or sequence of int
        ``bspline`` only, required: a knot vector per axis (standard convention), or numbers of
        interior knots (one int for all axes or one per axis) for uniform clamped knots on the
        box.
    k : int or sequence of int, optional
        ``bspline`` only: the spline degree per axis (alias of ``degrees``).
    weights : array_like, shape (n,), optional
        Non-negative residual weights: minimises ``sum_s (w_s * (f(x_s) - y_s))**2`` (they
        multiply the residuals, as in :func:`fit_polynomial_1d`, ``numpy.polyfit`` and
        ``scipy.interpolate.make_lsq_spline``; ``1 / sigma_s`` for samples of known standard
        deviation). Samples of weight 0 do not count.

    Returns
    -------
    TensorBernstein or TensorBSpline
        The model, coefficients of shape ``(m_1, ..., m_ndim) + value_shape`` in float64.

    Notes
    -----
    The design rows are built block by block and reduced into the triangular factor of the
    weighted ``[A | y]`` (:class:`LeastSquares`: Householder QR, no ``Q``, no normal
    equations), so memory is one block (about 64 MiB) plus the factor, whatever ``n``.

    Raises
    ------
    FitError
        Fewer samples than ``prod(m_a)`` coefficients, or a rank-deficient design (for example
        points on a plane or too few distinct coordinates along an axis).
    ValueError, TypeError
        Bad arguments.
    """
    return tensor_fit(x, y, degrees, basis=basis, lo=lo, hi=hi, t=t, k=k,
                      weights=weights).evaluator()


# --------------------------------------------------------------------------------------------
# N-D regular grid (ERRATA 6)
# --------------------------------------------------------------------------------------------


def tensor_fit_grid(
    axes: Sequence[ArrayLike],
    values: ArrayLike,
    degrees: Any,
    *,
    basis: str = "bernstein",
    lo: ArrayLike | None = None,
    hi: ArrayLike | None = None,
    t: Any = None,
    k: Any = None,
    weights: Any = None,
) -> TensorFit:
    """:func:`fit_tensor_grid` without building the evaluator."""
    if isinstance(axes, np.ndarray) and axes.ndim == 1:
        axes = [axes]
    if not isinstance(axes, (list, tuple)) and not (
        isinstance(axes, np.ndarray) and axes.ndim == 2
    ):
        raise TypeError(f"axes must be a sequence of 1-D arrays, got {type(axes).__name__}")
    ax = [as_real_array(a, f"axes[{i}]", dtype=np.float64, ndim=1, allow_empty=False)
          for i, a in enumerate(axes)]
    ndim = len(ax)
    if ndim == 0:
        raise ValueError("axes must hold at least one axis")
    vals = as_real_array(values, "values", dtype=np.float64)
    grid_shape = tuple(a.size for a in ax)
    if vals.shape[:ndim] != grid_shape:
        raise ValueError(
            f"values must have shape {grid_shape} + value_shape (one entry per grid point of "
            f"axes of lengths {list(grid_shape)}), got shape {vals.shape}"
        )
    ks, is_spline = _basis_args(ndim, degrees, basis, t, k)
    wa = _grid_weights(weights, grid_shape)
    blo, bhi = _box(lo, hi, np.array([a.min() for a in ax]), np.array([a.max() for a in ax]))
    knots = _knots(t, ks, blo, bhi) if is_spline else None
    n_total = int(np.prod(grid_shape))
    mats = [_axis_basis(basis, a, ks[a], ax[a], blo, bhi, knots) for a in range(ndim)]
    m_total = int(np.prod([m.shape[1] for m in mats]))
    rank, cond = 1, 1.0
    c = vals
    for a, b in enumerate(mats):
        try:
            pinv, info, _ = _pinv_info(b, f"grid fit along axis {a}",
                                       None if wa is None else wa[a])
        except FitError as exc:
            # the full design B_1 ⊗ ... ⊗ B_N has rank prod(rank_a), condition prod(cond_a)
            rc = [_rank_cond(bb) for bb in mats]
            raise FitError(
                f"{exc} (grid of shape {grid_shape}: {n_total} samples for {m_total} "
                "coefficients)",
                n_samples=n_total,
                n_coefficients=m_total,
                rank=int(np.prod([r for r, _ in rc])),
                condition=float(np.prod([cnd for _, cnd in rc])),
            ) from None
        rank *= info.rank
        cond *= info.condition
        # mode-a product: contract axis a of c with the pseudo-inverse (m_a, n_a)
        c = np.moveaxis(np.tensordot(pinv, c, axes=([1], [a])), 0, a)
    info = SolveInfo(n_total, m_total, rank, cond)
    return TensorFit(basis, np.ascontiguousarray(c), blo, bhi, ks, knots, info)


def fit_tensor_grid(
    axes: Sequence[ArrayLike],
    values: ArrayLike,
    degrees: int | Sequence[int] | None,
    *,
    basis: str = "bernstein",
    lo: ArrayLike | None = None,
    hi: ArrayLike | None = None,
    t: Any = None,
    k: int | Sequence[int] | None = None,
    weights: Any = None,
) -> Any:
    """Least-squares tensor-product fit to samples on a full rectilinear grid.

    With per-axis basis matrices ``B_a[s, i] = A^a_i(u_{a,s})`` the full design is
    ``B_1 ⊗ ... ⊗ B_N``, whose pseudo-inverse is ``B_1⁺ ⊗ ... ⊗ B_N⁺``; so the coefficients are
    ``values ×_1 B_1⁺ ×_2 ... ×_N B_N⁺`` (a mode-n product per axis, ERRATA 6). The result equals
    :func:`fit_tensor` on the same points, at a cost of N small solves instead of one large one.

    Parameters
    ----------
    axes : sequence of array_like
        The grid coordinates of each axis, ``axes[a]`` of shape ``(n_a,)``.
    values : array_like, shape (n_1, ..., n_N) + value_shape
        Samples at the grid points (``values[i_1, ..., i_N]`` at
        ``(axes[0][i_1], ..., axes[N-1][i_N])``).
    degrees, basis, lo, hi, t, k
        As in :func:`fit_tensor`; the default box is the grid's bounding box.
    weights : sequence of N array_like, or array_like of the grid's shape, optional
        Residual weights (as in :func:`fit_tensor`) that keep the solve separable: one vector
        per axis, ``w[i_1, ..., i_N] = w_1[i_1] ... w_N[i_N]``, or the full array of such a
        product (checked; any other array raises ValueError: use :func:`fit_tensor` on the
        flattened grid). Each axis then uses the weighted pseudo-inverse ``pinv(W_a B_a) W_a``.

    Returns
    -------
    TensorBernstein or TensorBSpline
        The model.

    Raises
    ------
    FitError
        When an axis has fewer grid points than coefficients or its basis matrix is rank
        deficient (the full design's rank is the product of the axes' ranks).
    ValueError, TypeError
        Bad arguments.
    """
    return tensor_fit_grid(axes, values, degrees, basis=basis, lo=lo, hi=hi, t=t,
                           k=k, weights=weights).evaluator()
