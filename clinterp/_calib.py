"""The least-squares engine of every tensor fit: passes over blocks of samples, two solvers,
robust reweighting, k-fold cross-validation.

A *source* is a callable returning a fresh iterator of blocks ``(x, y, w)`` (float64
``(k, N)`` points, ``(k, p)`` values, ``(k,)`` weights or None), so the same code fits arrays
in memory and point files larger than memory (:func:`clinterp.io.fit_files`): every pass
re-reads the source, and nothing but one cache-sized block of design rows, the ``m x m``
products or ``(m+p)^2`` triangular factors and, for the robust fit, one float32 residual length
per sample is held.

**Solvers.** The first pass accumulates the weighted Gram matrix ``G = A^T W^2 A`` and
``A^T W^2 y`` (per cross-validation fold), block by block (BLAS ``syrk``-like products, about
ten times faster than a Householder QR of the same rows). With the columns scaled to unit norm,
the eigenvalues of ``G`` give the condition number of the design, ``sqrt(l_max / l_min)``:

- up to :data:`NE_MAX_COND`, the normal equations are solved and then **refined**: each further
  pass computes the residual ``r = y - A c`` and the correction ``G^-1 A^T W^2 r``, until the
  correction is below ``max(1e-14, 10 cond eps)`` of the solution (two or three passes).
  Refinement in working precision converges when ``cond(A)^2 eps < 1`` and then gives the
  accuracy of a backward-stable QR solve (Björck 1967; the tests check it against
  ``numpy.linalg.lstsq``);
- above it (or when refinement stalls), a second pass reduces the weighted ``[A | y]`` into its
  triangular factor by Householder QR (:class:`~clinterp.fitting.LeastSquares`, ``mode='r'``, no
  ``Q``), which is backward stable at any condition and reports the numerical rank.

The last pass also gives the residual statistics, the robust weights' residual lengths and
the CV residuals of the fold models (each solved from the other folds' sums, same box and
weights).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import FitError
from .fitting import LeastSquares, SolveInfo, _axis_basis

Block = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]
Source = Callable[[], Iterator[Block]]
Progress = Callable[[str, int], None]

#: robust rules: Huber's (weight ``K / u`` beyond ``u = |e| / sigma > K``) and Tukey's
#: bisquare (weight ``(1 - (u / C)^2)^2``, 0 beyond ``C``), on the residual vector's length
ROBUST = ("huber", "tukey")
#: 90 % of the clean samples of isotropic Gaussian 3-D residuals have ``|e| <= 2.50 sigma``
#: (chi distribution, 3 degrees of freedom): Huber's threshold
HUBER_K = 2.5
#: Tukey's cut-off: a clean 3-D sample has ``|e| > 7 sigma`` with probability 2e-10; a smaller
#: cut-off weighs down the bulk of clean samples too (measured on 2 % outliers of 5-50 mm: the
#: corrected error 1.15x the clean fit's at 5 sigma, 1.05x at 7, 1.03x at 8)
TUKEY_C = 7.0
#: median of the chi distribution with 3 degrees of freedom: ``sigma = median|e| / this`` (the
#: MAD of the residual lengths about 0, scaled for isotropic Gaussian residuals)
MEDIAN_CHI3 = 1.5381722544550522
#: IRLS refit cap, and the largest change of any weight that counts as converged
ROBUST_MAX_ITER = 20
ROBUST_TOL = 1e-3
#: largest condition number (column-scaled design) solved by refined normal equations
NE_MAX_COND = 1e5
#: refinement passes before falling back to QR, and the relative correction that ends them
#: (or ``10 cond eps``, the accuracy of a backward-stable solve, when larger)
REFINE_MAX = 6
REFINE_TOL = 1e-14
_EPS = float(np.finfo(np.float64).eps)
_BLOCK_BYTES = 64 << 20


def fold_of(index: np.ndarray, folds: int) -> np.ndarray:
    """The cross-validation fold of each global sample index: a fixed pseudo-random
    assignment (Knuth's multiplicative hash), the same for arrays and files."""
    h = (index.astype(np.uint64) * np.uint64(2654435761)) % np.uint64(2**32)
    return (h % np.uint64(folds)).astype(np.int64)


def robust_weights(u: np.ndarray, rule: str) -> np.ndarray:
    """IRLS weights of standardized residual lengths ``u = |e| / sigma``."""
    u = np.asarray(u, dtype=np.float64)
    if rule == "huber":
        return np.where(u <= HUBER_K, 1.0, HUBER_K / np.maximum(u, 1e-300))
    if rule == "tukey":
        t = np.clip(u / TUKEY_C, 0.0, 1.0)
        return (1.0 - t * t) ** 2
    raise ValueError(f"robust must be one of {ROBUST} or None, got {rule!r}")


class Design:
    """Tensor-product design rows at coordinates relative to the box corner, transposed:
    ``rows_t(x)`` is ``(m, k)`` (column-major rows, what LAPACK and the Gram product want).

    Parameters
    ----------
    basis : {"bernstein", "bspline"}
    degrees : tuple of N int
    lo, hi : ndarray (N,)
        The box; points are taken relative to ``lo`` (float64) before the bases.
    knots : tuple of N ndarray, optional
        B-spline knots in the points' coordinates.
    """

    def __init__(self, basis: str, degrees: tuple[int, ...], lo: np.ndarray, hi: np.ndarray,
                 knots: tuple[np.ndarray, ...] | None) -> None:
        self.basis, self.degrees, self.lo = basis, degrees, lo
        self.ndim = len(degrees)
        self.w = hi - lo
        self.zero = np.zeros(self.ndim)
        self.knots = None if knots is None else tuple(t - lo[a] for a, t in enumerate(knots))
        if basis == "bernstein":
            self.shape = tuple(d + 1 for d in degrees)
        else:
            assert self.knots is not None
            self.shape = tuple(t.size - d - 1 for t, d in zip(self.knots, degrees))
        self.m = int(np.prod(self.shape))
        #: rows built at a time: a few MiB, so the Kronecker products stay in cache
        self.step = max(256, (4 << 20) // (8 * (self.m + 3)))

    def rows_t(self, x: np.ndarray) -> np.ndarray:
        xl = x - self.lo
        k = x.shape[0]
        bases = [_axis_basis(self.basis, a, self.degrees[a], xl[:, a], self.zero, self.w,
                             self.knots).T for a in range(self.ndim)]
        acc = bases[0]
        for b in bases[1:]:
            acc = (acc[:, None, :] * b[None, :, :]).reshape(-1, k)
        return acc


@dataclass
class FitResult:
    """What :func:`fit` returns (internal)."""

    coefficients: np.ndarray  # (m, p)
    info: SolveInfo
    n: int
    before: tuple[tuple[float, ...], tuple[float, ...], float, float]
    after: tuple[tuple[float, ...], tuple[float, ...], float, float]
    cv_rms: float | None
    robust: str | None
    n_downweighted: int
    iterations: int
    scale: float
    solver: str
    passes: int


def _pieces(source: Source, step: int) -> Iterator[tuple[int, np.ndarray, np.ndarray,
                                                        np.ndarray | None]]:
    """``(start, x, y, w)`` in pieces of at most ``step`` rows."""
    start = 0
    for xb, yb, wb in source():
        k = len(xb)
        for i in range(0, k, step):
            j = min(i + step, k)
            yield start + i, xb[i:j], yb[i:j], None if wb is None else wb[i:j]
        start += k


class _Run:
    """One fit's state across passes."""

    def __init__(self, design: Design, source: Source, p: int, folds: int, what: str,
                 progress: Progress | None) -> None:
        self.d, self.source, self.p, self.folds, self.what = design, source, p, folds, what
        self.progress = progress
        self.passes = 0

    def weights(self, start: int, k: int, wb: np.ndarray | None,
                rw: np.ndarray | None) -> np.ndarray | None:
        if rw is None:
            return wb
        r = rw[start : start + k]
        return r if wb is None else wb * r

    # -- pass 1: the normal equations, per fold ------------------------------------------
    def gram_pass(self, rw: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                         np.ndarray]:
        m, p, nf = self.d.m, self.p, max(self.folds, 1)
        g = np.zeros((nf, m, m))
        h = np.zeros((nf, m, p))
        cnt = np.zeros(nf, dtype=np.int64)
        for start, xb, yb, wb in _pieces(self.source, self.d.step):
            at = self.d.rows_t(xb)
            w = self.weights(start, len(xb), wb, rw)
            if w is not None:
                at = at * w
                yb = yb * w[:, None]
            if self.folds:
                f = fold_of(np.arange(start, start + len(xb)), self.folds)
                for j in range(self.folds):
                    sel = f == j
                    if sel.any():
                        aj = at[:, sel]
                        g[j] += aj @ aj.T
                        h[j] += aj @ yb[sel]
                        cnt[j] += int(np.count_nonzero(sel if w is None else w[sel]))
            else:
                g[0] += at @ at.T
                h[0] += at @ yb
                cnt[0] += len(xb) if w is None else int(np.count_nonzero(w))
            if self.progress is not None:
                self.progress("fit", len(xb))
        self.passes += 1
        return g, h, cnt, g.sum(axis=0)

    # -- a residual pass: correction, statistics, lengths, CV -------------------------------
    def residual_pass(self, c: np.ndarray, rw: np.ndarray | None, fold_c: list[np.ndarray],
                      lengths: np.ndarray | None, stage: str) -> dict[str, Any]:
        m, p = self.d.m, self.p
        st: dict[str, Any] = {k: np.zeros(p) for k in ("sq_b", "mx_b", "sq_a", "mx_a")}
        st.update(len_b=0.0, len_a=0.0, lmax_b=0.0, lmax_a=0.0, cv_sq=0.0)
        s = np.zeros((m, p))
        cmat = np.hstack([c, *fold_c])
        nf = len(fold_c)
        for start, xb, yb, wb in _pieces(self.source, self.d.step):
            k = len(xb)
            at = self.d.rows_t(xb)
            pred = at.T @ cmat
            e = yb - pred[:, :p]
            w = self.weights(start, k, wb, rw)
            ew = e if w is None else e * (w * w)[:, None]
            s += at @ ew
            for key, r in (("b", yb), ("a", e)):
                st[f"sq_{key}"] += np.einsum("ij,ij->j", r, r)
                st[f"mx_{key}"] = np.maximum(st[f"mx_{key}"], np.abs(r).max(axis=0))
                l2 = np.einsum("ij,ij->i", r, r)
                st[f"len_{key}"] += float(l2.sum())
                st[f"lmax_{key}"] = max(st[f"lmax_{key}"], float(l2.max()))
                if key == "a" and lengths is not None:
                    lengths[start : start + k] = np.sqrt(l2)
            if nf:
                f = fold_of(np.arange(start, start + k), nf)
                held = pred[:, p:].reshape(k, nf, p)[np.arange(k), f]
                st["cv_sq"] += float(((yb - held) ** 2).sum())
            if self.progress is not None:
                self.progress(stage, k)
        self.passes += 1
        st["s"] = s
        return st

    # -- the QR pass (ill-conditioned designs) -----------------------------------------------
    def qr_pass(self, rw: np.ndarray | None) -> tuple[np.ndarray, SolveInfo, list[np.ndarray]]:
        m, p, nf = self.d.m, self.p, max(self.folds, 1)
        accs = [LeastSquares(m, p, block_bytes=_BLOCK_BYTES // nf) for _ in range(nf)]
        for start, xb, yb, wb in _pieces(self.source, self.d.step):
            a = self.d.rows_t(xb).T
            w = self.weights(start, len(xb), wb, rw)
            if self.folds:
                f = fold_of(np.arange(start, start + len(xb)), self.folds)
                for j in range(self.folds):
                    sel = f == j
                    if sel.any():
                        accs[j].add(a[sel], yb[sel], None if w is None else w[sel])
            else:
                accs[0].add(a, yb, w)
            if self.progress is not None:
                self.progress("fit (QR)", len(xb))
        self.passes += 1
        full = accs[0].copy()
        for acc in accs[1:]:
            full.merge(acc)
        c, info = full.solve(self.what)
        fold_c = []
        if self.folds:
            for j in range(self.folds):
                rest = LeastSquares(m, p, block_bytes=0)
                for i, acc in enumerate(accs):
                    if i != j:
                        rest.merge(acc)
                try:
                    fold_c.append(rest.solve(self.what)[0])
                except FitError:
                    return c, info, []  # a fold's training set does not determine the model
        return c, info, fold_c

    # -- one weighted fit ------------------------------------------------------------------
    def solve(self, rw: np.ndarray | None, lengths: np.ndarray | None
              ) -> tuple[np.ndarray, SolveInfo, dict[str, Any], str]:
        """The weighted fit (either solver), and the statistics of its last residual pass."""
        m, n_min = self.d.m, self.d.m
        g, h, cnt, gf = self.gram_pass(rw)
        n = int(cnt.sum())
        if n < n_min:
            raise FitError(
                f"{self.what} is underdetermined: {n} samples for {m} coefficients (need at "
                f"least {m}, and well-spread samples)", n_samples=n, n_coefficients=m)
        hf = h.sum(axis=0)
        diag = np.diag(gf).copy()
        norms = np.sqrt(diag)
        cond = _cond(gf, norms)
        if cond <= NE_MAX_COND:
            safe = norms
            gs = gf / np.outer(safe, safe)
            c = np.linalg.solve(gs, hf / safe[:, None]) / safe[:, None]
            fold_c = _fold_solutions(g, h, gf, hf, safe) if self.folds else []
            prev = math.inf
            for it in range(REFINE_MAX):
                st = self.residual_pass(c, rw, fold_c if it == 0 else [], lengths,
                                        "refine" if it else "residuals")
                if it == 0:
                    cv = st["cv_sq"]
                delta = np.linalg.solve(gs, st["s"] / safe[:, None]) / safe[:, None]
                size = float(np.max(np.abs(delta)))
                scale = float(np.max(np.abs(c))) or 1.0
                c = c + delta
                # converged: a correction at the accuracy a backward-stable solve reaches
                # (cond * eps, with room), where the corrections stop shrinking
                if size <= max(REFINE_TOL, 10 * cond * _EPS) * scale:
                    st["cv_sq"] = cv
                    st["cv_ok"] = bool(fold_c)
                    info = SolveInfo(n, m, m, cond)
                    return c, info, st, "normal equations, refined"
                if size > 0.5 * prev:  # stalled: leave it to QR
                    break
                prev = size
        c, info, fold_c = self.qr_pass(rw)
        st = self.residual_pass(c, rw, fold_c, lengths, "residuals")
        st["cv_ok"] = bool(fold_c)
        return c, info, st, "QR"


def _cond(g: np.ndarray, norms: np.ndarray) -> float:
    """2-norm condition number of the column-scaled design from its Gram matrix."""
    if not (norms > 0).all():
        return math.inf
    lam = np.linalg.eigvalsh(g / np.outer(norms, norms))
    if not lam[0] > lam[-1] * 1e3 * _EPS:  # beyond what the Gram matrix resolves
        return math.inf
    return float(math.sqrt(lam[-1] / lam[0]))


def _fold_solutions(g: np.ndarray, h: np.ndarray, gf: np.ndarray, hf: np.ndarray,
                    norms: np.ndarray) -> list[np.ndarray]:
    """Each fold's model from the other folds' normal equations (unrefined: its error,
    ``cond^2 eps <= 2e-6`` relative at most, does not show in a CV RMS)."""
    out = []
    for j in range(g.shape[0]):
        gj = gf - g[j]
        nj = np.sqrt(np.clip(np.diag(gj), 0, None))
        if not (nj > 0).all() or _cond(gj, nj) > 10 * NE_MAX_COND:
            return []
        gs = gj / np.outer(nj, nj)
        out.append(np.linalg.solve(gs, (hf - h[j]) / nj[:, None]) / nj[:, None])
    return out


def _summary(st: dict[str, Any], key: str, n: int
             ) -> tuple[tuple[float, ...], tuple[float, ...], float, float]:
    rms = tuple(float(v) for v in np.sqrt(st[f"sq_{key}"] / n))
    mx = tuple(float(v) for v in st[f"mx_{key}"])
    return rms, mx, math.sqrt(st[f"len_{key}"] / n), math.sqrt(st[f"lmax_{key}"])


def fit(source: Source, n: int, design: Design, p: int, *, robust: str | None = None,
        folds: int = 0, what: str = "fit", progress: Progress | None = None) -> FitResult:
    """Fit ``y ≈ A(x) c`` over the ``n`` samples of ``source``.

    Robust (IRLS): after the plain fit, each iteration takes the residual lengths ``|e_i|`` of
    the current fit, the scale ``sigma = median|e| / MEDIAN_CHI3``, the weights
    :func:`robust_weights` of ``|e_i| / sigma`` (times the samples' own weights), and refits; it
    stops when no weight moves by more than :data:`ROBUST_TOL` or after
    :data:`ROBUST_MAX_ITER` refits.
    """
    if robust is not None and robust not in ROBUST:
        raise ValueError(f"robust must be one of {ROBUST} or None, got {robust!r}")
    run = _Run(design, source, p, folds, what, progress)
    lengths = np.empty(n, dtype=np.float32) if robust is not None else None
    c, info, st, solver = run.solve(None, lengths)
    rw: np.ndarray | None = None
    iterations, scale, n_down = 0, 0.0, 0
    if robust is not None:
        assert lengths is not None
        # a redescending rule (Tukey) needs a good start: Huber's fit first, then its own
        stages = ["huber"] if robust == "huber" else ["huber", "tukey"]
        for rule in stages:
            prev: np.ndarray | None = None
            while True:
                scale = float(np.median(lengths)) / MEDIAN_CHI3
                if not scale > 0:  # more than half the samples fitted exactly: nothing to weigh
                    break
                new = robust_weights(lengths / scale, rule)
                if prev is not None and float(np.max(np.abs(new - prev))) <= ROBUST_TOL:
                    break
                if iterations == ROBUST_MAX_ITER:
                    break
                rw = new
                c, info, st, solver = run.solve(rw, lengths)
                iterations += 1
                prev = rw
        if rw is not None:
            # beyond the rule's threshold: Huber's weight below 1, Tukey's 0 (rejected)
            n_down = int(np.count_nonzero(rw < 1.0 - 1e-12) if robust == "huber"
                         else np.count_nonzero(rw == 0.0))
    cv = math.sqrt(st["cv_sq"] / n) if st.get("cv_ok") else None
    return FitResult(
        coefficients=c, info=info, n=n, before=_summary(st, "b", n),
        after=_summary(st, "a", n), cv_rms=cv, robust=robust, n_downweighted=n_down,
        iterations=iterations, scale=scale, solver=solver, passes=run.passes,
    )


def array_source(x: np.ndarray, y: np.ndarray, weights: np.ndarray | None) -> Source:
    """A source over arrays already in memory (one block: the engine slices it)."""
    def src() -> Iterator[Block]:
        yield x, y, weights
    return src
