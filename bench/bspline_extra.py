"""B-spline extras benchmark: NURBS evaluation vs geomdl, periodic evaluation vs scipy, integrate.

``python bench/bspline_extra.py [--nurbs-points 1e4] [--periodic-points 1e6] [--repeat 5]
[--markdown FILE] [--json FILE]``

Rows (points/s, medians of ``--repeat`` runs, the calls alternating within each repeat; every
evaluator is built and warmed up before timing, and its result checked against the baseline):

- **NURBS**: a cubic rational 3-D curve with 40 control points and random weights; clinterp
  ``BSpline(..., w=)`` (the OpenCL kernel, float64 and float32, and the numpy reference) vs
  geomdl ``NURBS.Curve.evaluate_list`` (pure Python: ``--nurbs-points``, small). Also the
  first derivative: clinterp ``s(x, 1)`` vs geomdl ``derivatives(u, 1)`` per point.
- **periodic**: a cubic periodic interpolant (``make_interp_spline(bc_type="periodic")``, 200
  points), ``--periodic-points`` parameters over 100 periods; clinterp ``extrapolate="periodic"``
  (kernel, float64 and float32) vs scipy ``BSpline(..., extrapolate="periodic")`` (float64).
- **integrate**: ``s.integrate(a, b)`` calls per second, clinterp vs scipy, vector-valued ``c``.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, fmt_rate, median_rates, write_outputs
else:  # run as a file: python bench/bspline_extra.py
    from _common import add_output_args, fmt_rate, median_rates, write_outputs


def run(nurbs_points: int, periodic_points: int, repeat: int) -> dict[str, Any]:
    """Measure; returns one row (points/s, ratios, the largest deviations from the baselines)."""
    from geomdl import NURBS
    from scipy.interpolate import BSpline as SciBSpline
    from scipy.interpolate import make_interp_spline

    from clinterp.bspline import BSpline

    rng = np.random.default_rng(2026)
    row: dict[str, Any] = {"nurbs_points": nurbs_points, "periodic_points": periodic_points,
                           "repeat": repeat}
    # ---------------------------------------------------------------- NURBS vs geomdl
    k, n = 3, 40
    t = np.r_[[0.0] * (k + 1), np.sort(rng.uniform(0.02, 0.98, n - k - 1)), [1.0] * (k + 1)]
    c = rng.normal(size=(n, 3))
    w = rng.uniform(0.5, 2.0, n)
    g = NURBS.Curve(normalize_kv=False)
    g.degree = k
    g.ctrlptsw = np.column_stack([c * w[:, None], w]).tolist()
    g.knotvector = t.tolist()
    x = rng.uniform(0, 1, nurbs_points)
    xl = x.tolist()
    s64 = BSpline(t, c, k, w=w)
    s32 = BSpline(t, c.astype(np.float32), k, w=w)
    x32 = x.astype(np.float32)
    want = np.array(g.evaluate_list(xl))
    row["nurbs_max_dev_f64"] = float(np.abs(s64(x) - want).max())
    row["nurbs_max_dev_f32"] = float(np.abs(s32(x32).astype(np.float64) - want).max())
    rates = median_rates({
        "geomdl": lambda: g.evaluate_list(xl),
        "clinterp_f64": lambda: s64(x),
        "clinterp_f32": lambda: s32(x32),
        "numpy_ref_f64": lambda: s64(x, backend="numpy"),
    }, nurbs_points, repeat)
    row.update({f"nurbs_{key}_pts": v for key, v in rates.items()})
    nd = max(1, nurbs_points // 10)  # geomdl's derivatives are per point and slow
    xd = x[:nd]
    wantd = np.array([g.derivatives(float(u), order=1)[1] for u in xd])
    row["nurbs_d1_max_dev_f64"] = float(np.abs(s64(xd, 1) - wantd).max())
    rates = median_rates({
        "geomdl": lambda: [g.derivatives(float(u), order=1) for u in xd],
        "clinterp_f64": lambda: s64(xd, 1),
    }, nd, repeat)
    row["nurbs_d1_points"] = nd
    row.update({f"nurbs_d1_{key}_pts": v for key, v in rates.items()})
    # ---------------------------------------------------------- periodic vs scipy
    xs = np.linspace(0, 2 * np.pi, 201)
    ys = np.sin(xs) + 0.2 * np.cos(3 * xs)
    ys[-1] = ys[0]
    spl = make_interp_spline(xs, ys, 3, bc_type="periodic")
    sci = SciBSpline(spl.t, spl.c, 3, extrapolate="periodic")
    p64 = BSpline(spl.t, spl.c, 3, "periodic")
    p32 = BSpline(spl.t, spl.c.astype(np.float32), 3, "periodic")
    xp = rng.uniform(-50 * 2 * np.pi, 50 * 2 * np.pi, periodic_points)
    xp32 = xp.astype(np.float32)
    ref = sci(xp)
    row["periodic_max_dev_f64"] = float(np.abs(p64(xp) - ref).max())
    row["periodic_max_dev_f32"] = float(np.abs(p32(xp32) - sci(xp32.astype(np.float64))).max())
    rates = median_rates({
        "scipy": lambda: sci(xp),
        "clinterp_f64": lambda: p64(xp),
        "clinterp_f32": lambda: p32(xp32),
    }, periodic_points, repeat)
    row.update({f"periodic_{key}_pts": v for key, v in rates.items()})
    # ----------------------------------------------------------------- integrate
    ci = rng.normal(size=(n, 3))
    si = SciBSpline(t, ci, k)
    bi = BSpline(t, ci, k)
    lims = rng.uniform(-0.2, 1.2, (200, 2))
    got = np.array([bi.integrate(a, b) for a, b in lims])
    ref_i = np.array([si.integrate(a, b) for a, b in lims])
    row["integrate_max_dev"] = float(np.abs(got - ref_i).max())
    rates = median_rates({
        "scipy": lambda: [si.integrate(a, b) for a, b in lims],
        "clinterp": lambda: [bi.integrate(a, b) for a, b in lims],
    }, len(lims), repeat)
    row.update({f"integrate_{key}_calls": v for key, v in rates.items()})
    return row


def markdown(row: dict[str, Any]) -> str:
    """The tables."""
    g = row["nurbs_geomdl_pts"]
    gd = row["nurbs_d1_geomdl_pts"]
    s = row["periodic_scipy_pts"]
    lines = [
        f"NURBS: cubic 3-D curve, 40 weighted control points, {row['nurbs_points']:.0e} points "
        f"(derivative: {row['nurbs_d1_points']:.0e}), medians of {row['repeat']}; points/s "
        "(ratio to geomdl):",
        "",
        "| | geomdl (pure Python) | clinterp opencl f64 | clinterp opencl f32 "
        "| clinterp numpy f64 |",
        "| --- | ---: | ---: | ---: | ---: |",
        f"| values | {fmt_rate(g)} | {fmt_rate(row['nurbs_clinterp_f64_pts'])} "
        f"({row['nurbs_clinterp_f64_pts'] / g:.0f}x) | {fmt_rate(row['nurbs_clinterp_f32_pts'])} "
        f"({row['nurbs_clinterp_f32_pts'] / g:.0f}x) | {fmt_rate(row['nurbs_numpy_ref_f64_pts'])} "
        f"({row['nurbs_numpy_ref_f64_pts'] / g:.0f}x) |",
        f"| first derivative | {fmt_rate(gd)} | {fmt_rate(row['nurbs_d1_clinterp_f64_pts'])} "
        f"({row['nurbs_d1_clinterp_f64_pts'] / gd:.0f}x) | | |",
        "",
        f"Largest deviation from geomdl: values f64 {row['nurbs_max_dev_f64']:.2g}, "
        f"f32 {row['nurbs_max_dev_f32']:.2g}; derivative f64 {row['nurbs_d1_max_dev_f64']:.2g}.",
        "",
        f"Periodic: cubic periodic interpolant (200 knots), {row['periodic_points']:.0e} points "
        "over 100 periods; points/s (ratio to scipy):",
        "",
        "| scipy BSpline periodic f64 | clinterp opencl f64 | clinterp opencl f32 |",
        "| ---: | ---: | ---: |",
        f"| {fmt_rate(s)} | {fmt_rate(row['periodic_clinterp_f64_pts'])} "
        f"({row['periodic_clinterp_f64_pts'] / s:.1f}x) "
        f"| {fmt_rate(row['periodic_clinterp_f32_pts'])} "
        f"({row['periodic_clinterp_f32_pts'] / s:.1f}x) |",
        "",
        f"Largest deviation from scipy: f64 {row['periodic_max_dev_f64']:.2g}, f32 "
        f"{row['periodic_max_dev_f32']:.2g} (the float32 periodic map, see bspline_evaluate_cl).",
        "",
        "integrate(a, b), vector-valued c (3), calls/s: "
        f"scipy {fmt_rate(row['integrate_scipy_calls'])}, "
        f"clinterp {fmt_rate(row['integrate_clinterp_calls'])} "
        f"({row['integrate_clinterp_calls'] / row['integrate_scipy_calls']:.2f}x); largest "
        f"deviation {row['integrate_max_dev']:.2g}.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--nurbs-points", type=float, default=1e4)
    p.add_argument("--periodic-points", type=float, default=1e6)
    p.add_argument("--repeat", type=int, default=5)
    add_output_args(p)
    a = p.parse_args(argv)
    if a.nurbs_points < 1 or a.periodic_points < 1 or a.repeat < 1:
        p.error("--nurbs-points, --periodic-points and --repeat must be >= 1")
    row = run(int(a.nurbs_points), int(a.periodic_points), a.repeat)
    write_outputs(a, markdown(row), {"type": "bspline_extra", **row})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
