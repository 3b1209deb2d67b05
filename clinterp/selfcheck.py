"""Check every kernel on a device against the numpy reference: ``clinterp selfcheck``.

What a user runs on a new GPU (or any OpenCL device): every kernel family x dtype x kernel
layout ("lanes": several points per work-item in vector lanes, the CPU layout; "scalar": one
point per work-item, the GPU layout; both run on any device) on a few hundred thousand points,
each result compared with the float64 numpy reference at the same (rounded) inputs against the
bound of :mod:`clinterp.bounds`, with the kernel's throughput.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import engine
from .bounds import bound

__all__ = ["CheckRow", "format_rows", "selfcheck"]


@dataclass(frozen=True)
class CheckRow:
    """One case of :func:`selfcheck`."""

    case: str
    variant: str
    dtype: str
    n: int
    max_error: float
    bound: float
    points_per_s: float
    ok: bool
    note: str = ""


def _timed(fn: Callable[[], Any], repeat: int) -> tuple[Any, float]:
    out = fn()  # build and warm up
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return out, best


def _err(got: Any, want: Any) -> float:
    a = np.asarray(got, dtype=np.float64)
    e = np.asarray(want, dtype=np.float64)
    if a.shape != e.shape or not (np.isnan(a) == np.isnan(e)).all():
        return float("inf")
    ok = ~np.isnan(e)
    return float(np.max(np.abs(a[ok] - e[ok]))) if ok.any() else 0.0


def _cases(n: int, dt: np.dtype, rng: np.random.Generator
           ) -> list[tuple[str, Callable[[Any], Any], Any, float]]:
    """(name, run(rt) -> result, reference, bound) per kernel family."""
    import clinterp

    from .barycentric import barycentric_coordinates_cl
    from .reference import barycentric as rbar
    from .reference import bernstein as rbern
    from .reference import bspline as rbsp
    from .reference import linear as rlin
    from .reference import tensor as rten

    def f(a: Any) -> np.ndarray:  # the inputs as the dtype holds them, back in float64
        return np.asarray(a, dtype=dt).astype(np.float64)

    out: list[tuple[str, Callable[[Any], Any], Any, float]] = []
    # B-spline, cubic, 60 coefficients, 3 values; and its derivative
    t = f(np.r_[[0.0] * 4, np.sort(rng.uniform(0, 1, 56)), [1.0] * 4])
    c = f(rng.standard_normal((60, 3)))
    x1 = f(rng.uniform(0, 1, n))
    spl = clinterp.BSpline(t, c.astype(dt), 3)
    out.append(("BSpline k=3", lambda rt: spl(x1.astype(dt), device=rt),
                rbsp.bspline_evaluate(t, c, 3, x1), bound("bspline", dt, np.abs(c).max(), k=3)))
    _, cd, _ = rbsp.bspline_derivative_coefficients(t, c, 3, 1)
    out.append(("BSpline k=3 nu=1", lambda rt: spl(x1.astype(dt), nu=1, device=rt),
                rbsp.bspline_evaluate(t, c, 3, x1, nu=1),
                bound("bspline", dt, np.abs(f(cd)).max(), k=2)))
    # Bezier degree 5
    cb = f(rng.standard_normal((6, 3)))
    bez = clinterp.Bezier(cb.astype(dt))
    out.append(("Bezier N=5", lambda rt: bez(x1.astype(dt), device=rt),
                rbern.bezier_evaluate(cb, x1), bound("bezier", dt, np.abs(cb).max(), degree=5)))
    # tensor Bernstein degree 5, 3-D -> 3: values, Jacobian
    lo, hi = np.array([-1.0, -2.0, 0.0]), np.array([1.0, 2.0, 3.0])
    ct = f(rng.standard_normal((6, 6, 6, 3)))
    x3 = f(lo + (hi - lo) * rng.uniform(size=(n, 3)))
    tb = clinterp.TensorBernstein(ct.astype(dt), lo, hi)
    r = float(np.max(np.maximum(np.abs(lo), np.abs(hi)) / (hi - lo)))
    tkw = {"ndim": 3, "dsum": 15, "ratio": r}
    out.append(("TensorBernstein d=5", lambda rt: tb(x3.astype(dt), device=rt),
                rten.tensor_bernstein_evaluate(ct, lo, hi, x3),
                bound("tensor_bernstein", dt, np.abs(ct).max(), **tkw)))
    out.append(("TensorBernstein d=5 jacobian", lambda rt: tb.jacobian(x3.astype(dt), device=rt),
                rten.tensor_bernstein_jacobian(ct, lo, hi, x3)[1],
                bound("tensor_bernstein", dt, np.abs(ct).max() * 10 / (hi - lo).min(), **tkw)))
    # tensor B-spline, cubic, 7 coefficients per axis
    tk = tuple(np.r_[[lo[a]] * 4, np.linspace(lo[a], hi[a], 5)[1:-1], [hi[a]] * 4]
               for a in range(3))
    cs = f(rng.standard_normal((7, 7, 7, 3)))
    ts = clinterp.TensorBSpline(tk, cs.astype(dt), 3)
    out.append(("TensorBSpline k=3", lambda rt: ts(x3.astype(dt), device=rt),
                rten.tensor_bspline_evaluate(tk, cs, 3, x3),
                bound("tensor_bspline", dt, np.abs(cs).max(), ndim=3, ksum=9, ratio=1.0)))
    # trilinear on a 32^3 grid
    axes = [np.linspace(lo[a], hi[a], 32) for a in range(3)]
    vals = f(rng.standard_normal((32, 32, 32, 3)))
    gi = clinterp.GridInterpolator([a.astype(dt) for a in axes], vals.astype(dt))
    out.append(("GridInterpolator trilinear", lambda rt: gi(x3.astype(dt), device=rt),
                rlin.grid_interpolate([f(a) for a in axes], vals, x3, "raise"),
                bound("grid_linear", dt, np.abs(vals).max(), ndim=3)))
    # barycentric coordinates in a tetrahedron
    simplex = f(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]) * 2 - 0.5)
    ref_l = rbar.barycentric_coordinates(simplex, x3)
    out.append(("barycentric_coordinates 3-D",
                lambda rt: barycentric_coordinates_cl(simplex.astype(dt), x3.astype(dt),
                                                      device=rt),
                ref_l, bound("barycentric_coords", dt, 2 * float(np.abs(ref_l).max()) + 2, n=3)))
    # the distortion correction at UTM coordinates (a displacement field): within an ulp of
    # the float64 correction rounded to the dtype (float64: 1e-12 relative)
    blo = np.array([5.0e5, 5.2e6, 20.0])
    bext = np.array([500.0, 500.0, 50.0])
    model = clinterp.DistortionModel("bernstein", 5, (blo, blo + bext),
                                     rng.standard_normal((6, 6, 6, 3)) * 0.05)
    xu = f(blo + bext * rng.uniform(size=(n, 3)))
    want = np.asarray(model.correct(xu, backend="numpy"))
    if dt == np.float32:
        w32 = want.astype(np.float32)
        ulp = np.spacing(np.abs(w32)).astype(np.float64)
        out.append(("DistortionModel.correct (ulps)",
                    lambda rt: (np.asarray(model.correct(xu.astype(dt), device=rt),
                                           dtype=np.float64) - w32) / ulp,
                    np.zeros_like(want), 1.0))
    else:
        out.append(("DistortionModel.correct", lambda rt: model.correct(xu, device=rt), want,
                    1e-12 * float(np.abs(want).max())))
    return out


def selfcheck(device: Any = None, *, points: int = 200_000,
              variants: Sequence[str] = engine.VARIANTS,
              dtypes: Sequence[Any] = (np.float32, np.float64), repeat: int = 3,
              seed: int = 0) -> list[CheckRow]:
    """Run every kernel family on ``device`` in each layout and dtype against the reference.

    Parameters
    ----------
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts (default: the default device).
    points : int
        Points per case.
    variants : sequence of {"lanes", "scalar"}
        Kernel layouts to check.
    dtypes : sequence of dtype
        float32 and/or float64 (float64 is skipped, with a note, on a device without fp64).
    repeat : int
        Timed runs per case (the best is reported; one untimed warm-up first).
    seed : int
        Seed of the data.

    Returns
    -------
    list of CheckRow
        One row per case; ``ok`` when the largest error is within the bound.
    """
    base = engine.get_runtime(device)
    rows: list[CheckRow] = []
    for variant in variants:
        rt = base.with_variant(variant)
        for dtype in dtypes:
            dt = np.dtype(dtype)
            if dt == np.float64 and not rt.fp64:
                rows.append(CheckRow("(all)", variant, dt.name, 0, 0.0, 0.0, 0.0, True,
                                     "device has no fp64: skipped"))
                continue
            rng = np.random.default_rng(seed)
            for name, run, ref, bnd in _cases(points, dt, rng):
                try:
                    got, secs = _timed(lambda run=run, rt=rt: run(rt), repeat)  # type: ignore[misc]
                    err = _err(got, ref)
                    rows.append(CheckRow(name, variant, dt.name, points, err, bnd,
                                         points / secs if secs > 0 else float("inf"),
                                         bool(err <= bnd)))
                except Exception as exc:  # a build or launch failure is a failed case
                    rows.append(CheckRow(name, variant, dt.name, points, float("inf"), bnd,
                                         0.0, False, f"{type(exc).__name__}: {exc}"[:200]))
    return rows


def format_rows(rows: Sequence[CheckRow], device_name: str = "") -> str:
    """The table ``clinterp selfcheck`` prints."""
    head = f"{'case':<30}{'layout':>8}{'dtype':>9}{'max error':>12}{'bound':>11}" \
           f"{'err/bound':>10}{'Mpt/s':>9}  result"
    lines = [f"device: {device_name}" if device_name else "", head, "-" * len(head)]
    for r in rows:
        ratio = r.max_error / r.bound if r.bound > 0 else 0.0
        lines.append(f"{r.case:<30}{r.variant:>8}{r.dtype:>9}{r.max_error:>12.3g}"
                     f"{r.bound:>11.3g}{ratio:>10.3f}{r.points_per_s / 1e6:>9.1f}  "
                     f"{'ok' if r.ok else 'FAIL'}{'  ' + r.note if r.note else ''}")
    n_bad = sum(not r.ok for r in rows)
    lines.append(f"{len(rows) - n_bad} of {len(rows)} cases within their bounds"
                 + (f"; {n_bad} FAILED" if n_bad else ""))
    return "\n".join(line for line in lines if line)

