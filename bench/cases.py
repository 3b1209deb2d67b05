"""The benchmark cases: data, the clinterp evaluator, the external baselines and flop counts.

Every case is a :class:`Case`. :meth:`Case.build` makes the model (knots, coefficients, grid)
deterministically from a seed, :meth:`Case.points` the evaluation points, and
:meth:`Case.clinterp` / :meth:`Case.baselines` the callables that are timed.

Flop counts (per point; a multiply-add counts as 2 flops, a division as 1, comparisons, floor and
index arithmetic as 0). They count the *algorithm's* nominal work, the same for every
implementation, so "fraction of peak" compares implementations against one yardstick;
``tests/test_bench.py`` re-derives each by counting the operations of a scalar implementation
that is checked against scipy.

- B-spline, degree ``k``, ``d`` outputs, de Boor (standard knots, errata 4): ``k(k+1)/2``
  coefficients ``alpha = (x - t_j)/(t_{j+k+1-r} - t_j)`` (3 flops each) and as many
  ``d``-vector updates ``d_{j-1} + alpha (d_j - d_{j-1})`` (3 flops per component):
  ``flops = 3 k(k+1)/2 (1 + d)``; cubic 3-D: **72**. The interval search (binary, ~10 compares
  for 1000 coefficients) is not counted.
- Bezier, degree ``n``, ``d`` dims, de Casteljau: ``n(n+1)/2`` lerps ``a + t (b - a)`` per
  component, 3 flops each: ``flops = 3 d n(n+1)/2``; degree 5: **135**, degree 15: **1080**.
- Tensor Bernstein, degree ``n`` per axis, ``D`` inputs, ``d`` outputs, contracted axis by axis:
  per axis the scaling ``s = (x - lo) * inv_width`` (2), ``u = 1 - s`` (1) and the Bernstein
  triangle (level ``r`` costs ``2 + 3(r - 1)``): ``3 + 2n + 3n(n-1)/2``; the contractions
  ``2 d ((n+1)^D + (n+1)^(D-1) + ... + (n+1))``. Degree 5, 3-D -> 3-D: basis 3 x 43 = 129,
  contraction 6 x (216 + 36 + 6) = 1548, **1677** in all.
- N-linear on a regular grid, ``D`` axes, ``d`` outputs: per axis ``f = (x - x0) * inv_h`` (2)
  and the fraction ``f - floor(f)`` (1); per output ``2^D - 1`` lerps (3 each):
  ``flops = 3 D + 3 d (2^D - 1)``; trilinear 3 -> 3: **72**.

Bytes per point are the streamed minimum: the points read once and the values written once
(coefficient tables and the grid are reused across points and not counted).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "CASES",
    "Case",
    "Model",
    "bezier_flops",
    "bspline_flops",
    "grid_flops",
    "tensor_bernstein_flops",
]

Evaluator = Callable[[np.ndarray], np.ndarray]


def bspline_flops(k: int, d: int) -> int:
    """Flops per point of de Boor's algorithm.

    Parameters
    ----------
    k : int
        Degree.
    d : int
        Number of value components.

    Returns
    -------
    int
        ``3 k(k+1)/2 (1 + d)``.
    """
    return 3 * k * (k + 1) // 2 * (1 + d)


def bezier_flops(n: int, d: int) -> int:
    """Flops per point of de Casteljau's algorithm.

    Parameters
    ----------
    n : int
        Degree.
    d : int
        Number of value components.

    Returns
    -------
    int
        ``3 d n(n+1)/2``.
    """
    return 3 * d * n * (n + 1) // 2


def tensor_bernstein_flops(n: int, dim_in: int, dim_out: int) -> int:
    """Flops per point of a tensor Bernstein polynomial contracted axis by axis.

    Parameters
    ----------
    n : int
        Degree per axis.
    dim_in : int
        Number of input axes ``D``.
    dim_out : int
        Number of value components ``d``.

    Returns
    -------
    int
        ``D (3 + 2n + 3n(n-1)/2) + 2 d sum_{a=1..D} (n+1)^a``.
    """
    basis = dim_in * (3 + 2 * n + 3 * n * (n - 1) // 2)
    contraction = 2 * dim_out * sum((n + 1) ** a for a in range(1, dim_in + 1))
    return basis + contraction


def grid_flops(dim_in: int, dim_out: int) -> int:
    """Flops per point of N-linear interpolation on a regular grid.

    Parameters
    ----------
    dim_in : int
        Number of grid axes ``D``.
    dim_out : int
        Number of value components ``d``.

    Returns
    -------
    int
        ``3 D + 3 d (2^D - 1)``.
    """
    return 3 * dim_in + 3 * dim_out * (2**dim_in - 1)


@dataclass
class Model:
    """The parameters of one case, in float64 (cast per dtype by the case)."""

    params: dict[str, Any]
    lo: np.ndarray
    hi: np.ndarray


def _cast(params: dict[str, Any], dtype: np.dtype) -> dict[str, Any]:
    """Parameters rounded to ``dtype`` (arrays only; ints and tuples of arrays kept)."""
    out: dict[str, Any] = {}
    for key, val in params.items():
        if isinstance(val, np.ndarray):
            out[key] = val.astype(dtype)
        elif isinstance(val, tuple):
            out[key] = tuple(np.asarray(v).astype(dtype) for v in val)
        else:
            out[key] = val
    return out


def _as64(params: dict[str, Any], dtype: np.dtype) -> dict[str, Any]:
    """Parameters rounded to ``dtype`` and stored in float64 (what the baselines evaluate)."""
    return _cast(_cast(params, dtype), np.dtype(np.float64))


def _nthreads() -> int:
    return os.cpu_count() or 1


@dataclass(frozen=True)
class Case:
    """One benchmark case.

    Attributes
    ----------
    name : str
        Short id used on the command line (``--cases``).
    title : str
        Human-readable description.
    kind : str
        Which builder is used: ``"bspline"``, ``"bezier"``, ``"tensor"`` or ``"grid"``.
    degree : int
        Polynomial degree (per axis for tensors; 1 for the grid).
    dim_in, dim_out : int
        Parameter dimension and value dimension.
    flops : int
        Flops per point (see the module docstring).
    clinterp_name : str
        The public ``clinterp`` class that is benchmarked.
    extra : dict
        Case-specific sizes (number of coefficients, grid shape).
    """

    name: str
    title: str
    kind: str
    degree: int
    dim_in: int
    dim_out: int
    flops: int
    clinterp_name: str
    extra: dict[str, int] = field(default_factory=dict)

    def bytes_per_point(self, dtype: np.dtype) -> int:
        """Streamed bytes per point: points in and values out."""
        return (self.dim_in + self.dim_out) * np.dtype(dtype).itemsize

    # -- data -----------------------------------------------------------------------------
    def build(self, seed: int = 0) -> Model:
        """The model parameters (deterministic for a seed)."""
        rng = np.random.default_rng(seed)
        if self.kind == "bspline":
            n, k = self.extra["ncoef"], self.degree
            interior = np.sort(rng.uniform(0.0, 1.0, n - k - 1))
            t = np.concatenate([np.zeros(k + 1), interior, np.ones(k + 1)])
            c = rng.standard_normal((n, self.dim_out))
            return Model({"t": t, "c": c, "k": k}, np.array([0.0]), np.array([1.0]))
        if self.kind == "bezier":
            c = rng.standard_normal((self.degree + 1, self.dim_out))
            return Model({"c": c}, np.array([0.0]), np.array([1.0]))
        if self.kind == "tensor":
            # a distortion correction: the identity plus a smooth perturbation, on a box
            lo = np.array([-120.0, -80.0, 0.0])
            hi = np.array([120.0, 80.0, 40.0])
            m = self.degree + 1
            nodes = [np.linspace(a, b, m) for a, b in zip(lo, hi)]
            # Bernstein coefficients of the identity are the equally spaced nodes
            grid = np.stack(np.meshgrid(*nodes, indexing="ij"), axis=-1)
            c = grid + 0.5 * rng.standard_normal(grid.shape)
            return Model({"c": c, "lo": lo, "hi": hi}, lo, hi)
        if self.kind == "grid":
            g = self.extra["grid"]
            lo = np.array([0.0, -1.0, 2.0])
            hi = np.array([1.0, 1.0, 5.0])
            axes = tuple(np.linspace(a, b, g) for a, b in zip(lo, hi))
            mesh = np.meshgrid(*axes, indexing="ij")
            vals = np.stack(
                [np.sin(3 * mesh[0]) * mesh[1], np.cos(mesh[2]) + mesh[0], mesh[1] * mesh[2]],
                axis=-1,
            )
            vals += 0.01 * rng.standard_normal(vals.shape)
            return Model({"axes": axes, "values": vals}, lo, hi)
        raise ValueError(f"unknown case kind {self.kind!r}")

    def points(self, model: Model, n: int, dtype: np.dtype, seed: int = 1) -> np.ndarray:
        """``n`` evaluation points in ``dtype``, unsorted, strictly inside the domain."""
        rng = np.random.default_rng(seed)
        lo, hi = model.lo, model.hi
        span = hi - lo
        # stay a hair inside the box so no rule for outside points is exercised
        u = rng.uniform(1e-6, 1.0 - 1e-6, (n, self.dim_in))
        x = lo + u * span
        if self.dim_in == 1:
            x = x[:, 0]
        return np.ascontiguousarray(x, dtype=dtype)

    # -- what is timed --------------------------------------------------------------------
    def clinterp(self, model: Model, dtype: np.dtype) -> Any:
        """The clinterp evaluator object, built from parameters in ``dtype``.

        Raises
        ------
        ImportError, AttributeError
            When the evaluator is not available in this checkout (reported as n/a).
        """
        import clinterp

        cls = getattr(clinterp, self.clinterp_name)
        p = _cast(model.params, dtype)
        if self.kind == "bspline":
            return cls(p["t"], p["c"], p["k"])
        if self.kind == "bezier":
            return cls(p["c"])
        if self.kind == "tensor":
            return cls(p["c"], p["lo"], p["hi"])
        return cls(p["axes"], p["values"])

    def baselines(self, model: Model, dtype: np.dtype) -> dict[str, Evaluator | str]:
        """External baselines by name: a callable ``x -> (n, dim_out)``, or why it is n/a.

        Each is built from the parameters rounded to ``dtype`` (so it evaluates the same
        model as clinterp) and computes in float64, as those packages do.
        """
        p = _as64(model.params, dtype)
        out: dict[str, Evaluator | str] = {}
        try:
            import scipy.interpolate as si
        except ImportError as exc:  # pragma: no cover - scipy is a bench dependency
            si = None
            out["scipy"] = f"scipy not importable ({exc})"
        try:
            import splinepy
        except ImportError as exc:
            splinepy = None
            out["splinepy"] = f"splinepy not importable ({exc})"

        if self.kind == "bspline":
            if si is not None:
                spl = si.BSpline(p["t"], p["c"], p["k"])
                out["scipy.BSpline"] = spl
            if splinepy is not None:
                sp = splinepy.BSpline(
                    degrees=[p["k"]], knot_vectors=[p["t"]], control_points=p["c"]
                )
                out["splinepy.BSpline"] = _splinepy_eval(sp, None)
        elif self.kind == "bezier":
            k = self.degree
            if si is not None:
                t = np.concatenate([np.zeros(k + 1), np.ones(k + 1)])
                out["scipy.BSpline(bezier knots)"] = si.BSpline(t, p["c"], k)
            try:
                import bezier
            except ImportError as exc:
                out["bezier"] = f"bezier not importable ({exc})"
            else:
                curve = bezier.Curve(np.asfortranarray(p["c"].T), degree=k, copy=True)
                out["bezier.evaluate_multi"] = _bezier_eval(curve)
            if splinepy is not None:
                sp = splinepy.Bezier(degrees=[k], control_points=p["c"])
                out["splinepy.Bezier"] = _splinepy_eval(sp, None)
        elif self.kind == "tensor":
            k = self.degree
            lo, hi, c = p["lo"], p["hi"], p["c"]
            if si is not None and hasattr(si, "NdBSpline"):
                knots = tuple(np.r_[[a] * (k + 1), [b] * (k + 1)] for a, b in zip(lo, hi))
                out["scipy.NdBSpline(bezier knots)"] = si.NdBSpline(knots, c, k)
            if splinepy is not None:
                # splinepy orders control points with the first parametric axis fastest
                cp = np.ascontiguousarray(np.transpose(c, (2, 1, 0, 3)).reshape(-1, c.shape[-1]))
                sp = splinepy.Bezier(degrees=[k] * self.dim_in, control_points=cp)
                out["splinepy.Bezier"] = _splinepy_eval(sp, (lo, hi))
        elif self.kind == "grid":
            axes, vals = p["axes"], p["values"]
            if si is not None:
                out["scipy.RegularGridInterpolator"] = si.RegularGridInterpolator(
                    axes, vals, method="linear"
                )
            if splinepy is not None:
                # degree-1 B-spline on the grid nodes == N-linear interpolation
                knots = [np.r_[a[0], a, a[-1]] for a in axes]
                cp = np.ascontiguousarray(
                    np.transpose(vals, (2, 1, 0, 3)).reshape(-1, vals.shape[-1])
                )
                sp = splinepy.BSpline(
                    degrees=[1] * self.dim_in, knot_vectors=knots, control_points=cp
                )
                out["splinepy.BSpline(k=1)"] = _splinepy_eval(sp, None)
        return out


def _splinepy_eval(sp: Any, box: tuple[np.ndarray, np.ndarray] | None) -> Evaluator:
    """splinepy evaluation on all cores; ``box`` maps points to the unit parameter cube."""
    nthreads = _nthreads()

    def run(x: np.ndarray) -> np.ndarray:
        q = np.asarray(x, dtype=np.float64)
        q = q.reshape(len(q), -1)
        if box is not None:
            lo, hi = box
            q = (q - lo) / (hi - lo)
        return sp.evaluate(q, nthreads=nthreads)

    return run


def _bezier_eval(curve: Any) -> Evaluator:
    def run(x: np.ndarray) -> np.ndarray:
        return curve.evaluate_multi(np.asarray(x, dtype=np.float64)).T

    return run


#: the suite, in table order
CASES: dict[str, Case] = {
    c.name: c
    for c in (
        Case(
            "bspline3",
            "cubic B-spline 3-D, 1000 coef, non-uniform clamped knots, unsorted x",
            "bspline", 3, 1, 3, bspline_flops(3, 3), "BSpline", {"ncoef": 1000},
        ),
        Case("bezier5", "Bezier degree 5, 3-D", "bezier", 5, 1, 3, bezier_flops(5, 3), "Bezier"),
        Case(
            "bezier15", "Bezier degree 15, 3-D", "bezier", 15, 1, 3, bezier_flops(15, 3), "Bezier"
        ),
        Case(
            "tensor5",
            "tensor Bernstein degree 5 per axis, 3-D -> 3-D (distortion correction)",
            "tensor", 5, 3, 3, tensor_bernstein_flops(5, 3, 3), "TensorBernstein",
        ),
        Case(
            "trilinear",
            "trilinear on a 64^3 grid, 3-D -> 3",
            "grid", 1, 3, 3, grid_flops(3, 3), "GridInterpolator", {"grid": 64},
        ),
    )
}
