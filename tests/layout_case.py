"""One case of the lane-width sweep (tests/test_layouts.py), run in a subprocess of its own.

``python tests/layout_case.py FAMILY DTYPE N [N ...]`` evaluates FAMILY's kernel at its largest
compile-time size in DTYPE at each N points, in the layout that ``CLINTERP_LANES`` (set by the
caller) forces, and compares the result with the numpy reference on a sample of the points (the
first and last 2000 and 4000 in between: the reference is pointwise, so a sample checks the
same values at a fraction of the cost) against the bound of :mod:`clinterp.bounds`. It prints
one line per case and size (the first case, the family's largest, at every size, the others
below 10^6 points; ``CLINTERP_CASE_FIRST=1``: the first case only) and exits 0, 1 when a value
is outside its bound, or dies with the signal that killed it (the crash this sweep is for).

"Largest" is what sizes the private arrays: Bezier degree 64 (``MAX_KERNEL_DEGREE``; 3-D and the
largest interleaved value size, 8-D), the rational kernel at degree 64 and at its highest
derivative order, the B-spline at degree 25 and a large value shape, the tensor kernels at the
per-axis degree limit 20 (on two axes: the basis arrays are per axis, while a third axis at
degree 20 would only lengthen the unrolled contraction, which costs a minute of compiling per
width and no private memory), the records kernel at the production degree 5 for the same
reason, and a 4-D grid with 16 values.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

import clinterp
import clinterp.bezier
import clinterp.interpolate
import clinterp.tensor
from clinterp import engine
from clinterp.bounds import bound
from clinterp.reference import bernstein as rbern
from clinterp.reference import bspline as rbsp
from clinterp.reference import interpolate as rint
from clinterp.reference import linear as rlin
from clinterp.reference import tensor as rten

Case = tuple[str, Callable[[int], tuple[np.ndarray, np.ndarray, Callable[[np.ndarray], Any]]]]


def sample(n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices checked against the reference."""
    head = np.arange(min(n, 2000))
    tail = np.arange(max(0, n - 2000), n)
    mid = rng.integers(0, n, size=min(n, 4000))
    return np.unique(np.concatenate([head, tail, mid]))


def f64(a: Any, dt: np.dtype) -> np.ndarray:
    return np.asarray(a, dtype=dt).astype(np.float64)


def cases(dt: np.dtype, rng: np.random.Generator) -> dict[str, list[tuple[str, Any]]]:
    """family -> [(label, run(n) -> (got, want, tol))]."""
    out: dict[str, list[tuple[str, Any]]] = {}
    deg = clinterp.bezier.MAX_KERNEL_DEGREE

    def bezier(dim: int) -> Any:
        c = f64(rng.standard_normal((deg + 1, dim)), dt)
        bez = clinterp.Bezier(c.astype(dt))

        def run(n: int) -> Any:
            x = rng.random(n).astype(dt)
            i = sample(n, rng)
            return (bez(x)[i], rbern.bezier_evaluate(c, f64(x[i], dt)),
                    bound("bezier", dt, np.abs(c).max(), degree=deg))
        return run

    out["bezier"] = [(f"degree {deg}, 3-D", bezier(3)), (f"degree {deg}, 8-D", bezier(8))]

    def rational(nu: int, d: int) -> Any:
        c = f64(rng.standard_normal((d + 1, 3)), dt)
        w = f64(0.5 + rng.random(d + 1), dt)
        bez = clinterp.Bezier(c.astype(dt), w=w.astype(dt))

        def run(n: int) -> Any:
            x = rng.random(n).astype(dt)
            i = sample(n, rng)
            want = rbern.rational_bezier_evaluate(c, w, f64(x[i], dt), nu)
            if nu == 0:  # the bound of rational_bezier_evaluate_cl's docstring
                tol = ((1.5 * d + 1.5) * float(np.finfo(dt).eps)
                       * (np.abs(w[:, None] * c).max() + w.max() * np.abs(want).max()) / w.min())
            else:  # derivatives: relative to the largest value (a smoke check of the layout)
                tol = (1e-2 if dt == np.float32 else 1e-9) * np.abs(want).max()
            return bez(x, nu=nu)[i], want, tol
        return run

    nu_max = clinterp.bezier.MAX_KERNEL_RATIONAL_NU
    out["bezier_rational"] = [(f"degree {deg}", rational(0, deg)),
                              (f"degree 20, nu {nu_max}", rational(nu_max, 20))]

    def bspline(k: int, vshape: tuple[int, ...]) -> Any:
        t = f64(np.r_[[0.0] * (k + 1), np.sort(rng.random(40)), [1.0] * (k + 1)], dt)
        c = f64(rng.standard_normal((t.size - k - 1, *vshape)), dt)
        spl = clinterp.BSpline(t.astype(dt), c.astype(dt), k)

        def run(n: int) -> Any:
            x = rng.random(n).astype(dt)
            i = sample(n, rng)
            return (spl(x)[i], rbsp.bspline_evaluate(t, c, k, f64(x[i], dt)),
                    bound("bspline", dt, np.abs(c).max(), k=k))
        return run

    out["bspline"] = [("degree 25, 3 values", bspline(25, (3,))),
                      ("degree 5, (12, 40) values", bspline(5, (12, 40)))]

    def design(k: int) -> Any:
        t = f64(np.r_[[0.0] * (k + 1), np.linspace(0, 1, 60)[1:-1], [1.0] * (k + 1)], dt)

        def run(n: int) -> Any:
            x = rng.random(n).astype(dt)
            i = sample(n, rng)
            got = clinterp.design_matrix(x, t.astype(dt), k)
            data, _ = rint.design_rows(t, k, f64(x[i], dt))
            rows = got.data.reshape(n, k + 1)[i]
            ratio = 1.0 / (t[k + 2] - t[k + 1])
            tol = clinterp.interpolate.design_matrix_bound(k, ratio) * float(np.finfo(dt).eps)
            return rows, data, max(tol, 1e3 * float(np.finfo(dt).eps) if dt == np.float64
                                   else tol)
        return run

    out["design_rows"] = [("degree 25", design(25))]

    def tensor(degrees: tuple[int, ...], nv: int) -> Any:
        ndim = len(degrees)
        lo, hi = -np.arange(1.0, ndim + 1), np.arange(1.0, ndim + 1) * 2
        c = f64(rng.standard_normal((*(d + 1 for d in degrees), nv)), dt)
        tb = clinterp.TensorBernstein(c.astype(dt), lo, hi)
        r = float(np.max(np.maximum(np.abs(lo), np.abs(hi)) / (hi - lo)))

        def run(n: int) -> Any:
            x = (lo + (hi - lo) * rng.random((n, ndim))).astype(dt)
            i = sample(n, rng)
            return (tb(x)[i], rten.tensor_bernstein_evaluate(c, lo, hi, f64(x[i], dt)),
                    bound("tensor_bernstein", dt, np.abs(c).max(), ndim=ndim,
                          dsum=sum(degrees), ratio=r))
        return run

    def correct(d: int) -> Any:
        blo, ext = np.array([5.0e5, 5.2e6, 20.0]), np.array([500.0, 500.0, 50.0])
        model = clinterp.DistortionModel("bernstein", d, (blo, blo + ext),
                                         rng.standard_normal((d + 1,) * 3 + (3,)) * 0.05)

        def run(n: int) -> Any:
            x = (blo + ext * rng.random((n, 3))).astype(dt)
            i = sample(n, rng)
            want = np.asarray(model.correct(f64(x[i], dt), backend="numpy"))
            got = np.asarray(model.correct(x), dtype=np.float64)[i]
            if dt == np.float32:  # within an ulp of the float64 correction rounded to float32
                w32 = want.astype(np.float32).astype(np.float64)
                return got / np.spacing(np.abs(w32).astype(np.float32)), \
                    w32 / np.spacing(np.abs(w32).astype(np.float32)), 1.0
            return got, want, 1e-12 * np.abs(want).max()
        return run

    out["tensor_bernstein"] = [("3-D degrees (20, 20, 4) -> 3", tensor((20, 20, 4), 3)),
                               ("DistortionModel degree 8 at UTM", correct(8))]

    def records() -> Any:
        blo, ext = np.array([5.0e5, 5.2e6, 20.0]), np.array([500.0, 500.0, 50.0])
        c = rng.standard_normal((6, 6, 6, 3)) * 0.05
        scales, offsets = np.full(3, 1e-3), blo.copy()

        def run(n: int) -> Any:
            xyz = np.round(ext * rng.random((n, 3)) / 1e-3).astype("<i4")
            rec = np.zeros((n, 20), np.uint8)
            rec[:, :12] = xyz.view(np.uint8).reshape(n, 12)
            want = rec.copy()
            args = (c, blo, blo + ext)
            conv = (scales, offsets, scales, offsets)
            clinterp.tensor.tensor_bernstein_records_cl(*args, rec, 20, *conv, displacement=True)
            rten.tensor_bernstein_records(*args, want, 20, *conv, displacement=True)
            i = sample(n, rng)
            return rec[i].astype(np.float64), want[i].astype(np.float64), 0.0
        return run

    if dt == np.float64:
        out["tensor_records"] = [("degree 5 displacement, LAS records", records())]

    def grid(ndim: int, nodes: int, nv: int) -> Any:
        axes = [np.sort(rng.random(nodes)) for _ in range(ndim)]
        for a in axes:
            a[0], a[-1] = 0.0, 1.0
        axes = [f64(a, dt) for a in axes]
        v = f64(rng.standard_normal((nodes,) * ndim + (nv,)), dt)
        gi = clinterp.GridInterpolator([a.astype(dt) for a in axes], v.astype(dt))

        def run(n: int) -> Any:
            x = rng.random((n, ndim)).astype(dt)
            i = sample(n, rng)
            return (gi(x)[i], rlin.grid_interpolate(axes, v, f64(x[i], dt), "raise"),
                    bound("grid_linear", dt, np.abs(v).max(), ndim=ndim))
        return run

    out["grid"] = [("4-D, 9^4 nodes, 16 values", grid(4, 9, 16))]
    return out


def main(argv: list[str]) -> int:
    family, dtype, sizes = argv[0], np.dtype(argv[1]), [int(s) for s in argv[2:]]
    rng = np.random.default_rng(20261222)
    rt = engine.get_runtime()
    lay = rt.layout(family, dtype)
    status = 0
    todo = cases(dtype, rng)[family]
    if os.environ.get("CLINTERP_CASE_FIRST"):  # the quick run: the family's first case only
        todo = todo[:1]
    for k, (label, run) in enumerate(todo):
        # the family's first case (its largest compile-time size) at every size; the others at
        # the sizes below 10^6 (the work-group no longer depends on n: the launcher fixes it)
        for n in (sizes if k == 0 else [m for m in sizes if m < 1_000_000]):
            got, want, tol = run(n)
            err = float(np.max(np.abs(np.asarray(got, np.float64) - want)))
            ok = bool(np.isfinite(err) and err <= tol)
            print(f"{family} {label} {dtype.name} n={n} lanes={lay.lanes} "
                  f"local={lay.local_size}: max error {err:.3g} (bound {tol:.3g}) "
                  f"{'ok' if ok else 'FAIL'}", flush=True)
            status |= not ok
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
