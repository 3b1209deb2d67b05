"""Piecewise Bezier and rational Bezier benchmark (issue 13).

``python bench/piecewise.py [--points 1e6] [--degrees 1 3 5] [--intervals 10 1000]
[--rational-points 2000] [--repeat 5] [--markdown FILE] [--json FILE]``

1. :class:`clinterp.piecewise.PiecewiseBezier` (OpenCL kernel) against
   :class:`scipy.interpolate.BPoly` on the same coefficients and breakpoints, ``--points``
   uniformly random float64 points (and float32 for clinterp alone), 1-D values, every degree
   and interval count given.
2. Rational :class:`clinterp.Bezier` (``w=``) against geomdl's ``NURBS.Curve`` (a pure-Python
   library: ``evaluate_list`` of the same curve written with Bezier knots) on
   ``--rational-points`` parameters, 3-D, for the same degrees.

Medians of ``--repeat`` runs, the calls alternating within each repeat; everything is built
and called once before timing. Each row checks that the two results agree (max abs deviation
relative to the largest value) and reports points/s of both and their ratio.
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, alternate, fmt_rate, write_outputs
else:  # run as a file: python bench/piecewise.py
    from _common import add_output_args, alternate, fmt_rate, write_outputs


def _median_rate(calls: dict[str, Callable[[], Any]], n: int, repeat: int
                 ) -> tuple[dict[str, float], dict[str, Any]]:
    """Points/s of each call (warmed up, alternating) and what its warm-up call returned."""
    results, times = alternate(calls, repeat)
    return {k: n / statistics.median(ts) for k, ts in times.items()}, results


def _rel_dev(a: np.ndarray, b: np.ndarray) -> float:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def piecewise_rows(n: int, degrees: list[int], intervals: list[int], repeat: int,
                   seed: int = 13) -> list[dict[str, Any]]:
    """PiecewiseBezier vs BPoly rows."""
    from scipy.interpolate import BPoly

    from clinterp.piecewise import PiecewiseBezier

    rng = np.random.default_rng(seed)
    rows = []
    for m in intervals:
        # breakpoints and points that float32 holds exactly: both dtypes see the same data
        xb = np.sort(rng.uniform(0, 1, m + 1)).astype(np.float32).astype(np.float64)
        xb[0], xb[-1] = 0.0, 1.0
        x32 = rng.uniform(0, 1, n).astype(np.float32)
        x64 = x32.astype(np.float64)
        for k in degrees:
            c = rng.standard_normal((k + 1, m))
            bp = BPoly(c, xb)
            pp = PiecewiseBezier(c, xb)
            pp32 = PiecewiseBezier(c.astype(np.float32), xb.astype(np.float32))
            r, res = _median_rate({"scipy": lambda bp=bp, x=x64: bp(x),
                                   "clinterp_f64": lambda pp=pp, x=x64: pp(x),
                                   "clinterp_f32": lambda pp32=pp32, x=x32: pp32(x)},
                                  n, repeat)
            rows.append({
                "kind": "piecewise", "n": n, "degree": k, "intervals": m,
                "scipy_pts": r["scipy"], "clinterp_f64_pts": r["clinterp_f64"],
                "clinterp_f32_pts": r["clinterp_f32"],
                "ratio_f64": r["clinterp_f64"] / r["scipy"],
                "ratio_f32": r["clinterp_f32"] / r["scipy"],
                "dev_f64": _rel_dev(res["clinterp_f64"], res["scipy"]),
                "dev_f32": _rel_dev(res["clinterp_f32"], res["scipy"]),
            })
    return rows


def rational_rows(n: int, degrees: list[int], repeat: int, seed: int = 14) -> list[dict[str, Any]]:
    """Rational Bezier vs geomdl rows (3-D)."""
    from geomdl import NURBS

    from clinterp import Bezier

    rng = np.random.default_rng(seed)
    rows = []
    for k in degrees:
        c = rng.uniform(-1, 1, (k + 1, 3))
        w = rng.uniform(0.5, 2.0, k + 1)
        s = rng.uniform(0, 1, n)
        crv = NURBS.Curve()
        crv.degree = k
        crv.ctrlptsw = [[*(ci * wi).tolist(), float(wi)] for ci, wi in zip(c, w)]
        crv.knotvector = [0.0] * (k + 1) + [1.0] * (k + 1)
        params = s.tolist()
        bz = Bezier(c, w=w)
        bz32 = Bezier(c.astype(np.float32), w=w.astype(np.float32))
        s32 = s.astype(np.float32)
        r, res = _median_rate({
            "geomdl": lambda crv=crv, params=params: crv.evaluate_list(params),
            "clinterp_f64": lambda bz=bz, s=s: bz(s),
            "clinterp_f32": lambda bz32=bz32, s32=s32: bz32(s32)}, n, repeat)
        rows.append({
            "kind": "rational", "n": n, "degree": k, "intervals": 1,
            "scipy_pts": r["geomdl"], "clinterp_f64_pts": r["clinterp_f64"],
            "clinterp_f32_pts": r["clinterp_f32"],
            "ratio_f64": r["clinterp_f64"] / r["geomdl"],
            "ratio_f32": r["clinterp_f32"] / r["geomdl"],
            "dev_f64": _rel_dev(res["clinterp_f64"], np.array(res["geomdl"])),
            "dev_f32": _rel_dev(res["clinterp_f32"], np.array(res["geomdl"])),
        })
    return rows


def _m(v: float) -> str:
    return fmt_rate(v, "M" if v >= 1e5 else "k")


def markdown(rows: list[dict[str, Any]], repeat: int) -> str:
    """The two tables."""
    out = []
    pw = [r for r in rows if r["kind"] == "piecewise"]
    if pw:
        out += [f"PiecewiseBezier (OpenCL) vs scipy BPoly, {pw[0]['n']:.0e} random points in "
                f"[0, 1], scalar values, medians of {repeat}; points/s:", "",
                "| degree | intervals | scipy BPoly f64 | clinterp f64 | clinterp f32 "
                "| ratio f64 | ratio f32 | max rel dev f64 / f32 |",
                "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        out += [f"| {r['degree']} | {r['intervals']} | {_m(r['scipy_pts'])} "
                f"| {_m(r['clinterp_f64_pts'])} | {_m(r['clinterp_f32_pts'])} "
                f"| {r['ratio_f64']:.1f}x | {r['ratio_f32']:.1f}x "
                f"| {r['dev_f64']:.1e} / {r['dev_f32']:.1e} |" for r in pw]
    rat = [r for r in rows if r["kind"] == "rational"]
    if rat:
        out += ["", f"Rational Bezier (OpenCL) vs geomdl NURBS.Curve.evaluate_list (pure "
                f"Python), {rat[0]['n']} parameters, 3-D, medians of {repeat}; points/s:", "",
                "| degree | geomdl f64 | clinterp f64 | clinterp f32 | ratio f64 | ratio f32 "
                "| max rel dev f64 / f32 |",
                "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        out += [f"| {r['degree']} | {_m(r['scipy_pts'])} | {_m(r['clinterp_f64_pts'])} "
                f"| {_m(r['clinterp_f32_pts'])} | {r['ratio_f64']:.0f}x | {r['ratio_f32']:.0f}x "
                f"| {r['dev_f64']:.1e} / {r['dev_f32']:.1e} |" for r in rat]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", type=float, default=1e6)
    p.add_argument("--degrees", type=int, nargs="+", default=[1, 3, 5])
    p.add_argument("--intervals", type=int, nargs="+", default=[10, 1000])
    p.add_argument("--rational-points", type=float, default=2000)
    p.add_argument("--repeat", type=int, default=5)
    add_output_args(p)
    a = p.parse_args(argv)
    if a.points < 1 or a.rational_points < 1 or a.repeat < 1:
        p.error("--points, --rational-points and --repeat must be >= 1")
    rows = piecewise_rows(int(a.points), a.degrees, a.intervals, a.repeat)
    rows += rational_rows(int(a.rational_points), a.degrees, a.repeat)
    write_outputs(a, markdown(rows, a.repeat), [{"type": "piecewise", **r} for r in rows])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
