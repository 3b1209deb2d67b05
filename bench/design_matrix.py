"""B-spline design matrix benchmark: clinterp.interpolate.design_matrix vs scipy (issue 13).

``python bench/design_matrix.py [--sizes 1e5 1e6] [--repeat 5] [--degree 3] [--knots 100]
[--markdown FILE] [--json FILE]``

For each size, uniform random points on a clamped cubic (``--degree``) knot vector with
``--knots`` interior spans; medians of ``--repeat`` runs, the calls alternating within each
repeat so that machine noise hits them alike (the kernels are built and every call warmed up
before timing). Points/s of:

- **scipy**: :meth:`scipy.interpolate.BSpline.design_matrix` (float64 data, the baseline);
- **clinterp f64 / f32**: :func:`clinterp.interpolate.design_matrix`, end to end (validation,
  kernel, the ``csr_array``), float64 and float32 points (float32 data);
- **kernel f64 / f32**: the kernels' device time alone (profiling events).

The ratio is clinterp's end-to-end points/s over scipy's. Each run also checks that the
matrices agree (indices identical, data within 1e-15 for float64).
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, alternate, fmt_m, write_outputs
else:  # run as a file: python bench/design_matrix.py
    from _common import add_output_args, alternate, fmt_m, write_outputs


def run(m: int, repeat: int, degree: int = 3, spans: int = 100, seed: int = 13) -> dict[str, Any]:
    """Measure one size; returns one row (points/s, ratios, agreement)."""
    from scipy.interpolate import BSpline

    from clinterp import engine
    from clinterp.interpolate import design_matrix

    t = np.r_[[0.0] * degree, np.linspace(0.0, 1.0, spans + 1), [1.0] * degree]
    x = np.random.default_rng(seed).uniform(0.0, 1.0, m)
    x32 = x.astype(np.float32)
    stats64: dict[str, Any] = {}
    stats32: dict[str, Any] = {}
    calls: dict[str, Callable[[], Any]] = {
        "scipy": lambda: BSpline.design_matrix(x, t, degree),
        "clinterp_f64": lambda: design_matrix(x, t, degree, stats=stats64),
        "clinterp_f32": lambda: design_matrix(x32, t, degree, stats=stats32),
    }
    kernel: dict[str, list[float]] = {"kernel_f64": [], "kernel_f32": []}

    def kernel_times() -> None:  # the device time the round's calls left in their stats
        kernel["kernel_f64"].append(stats64["kernel_s"])
        kernel["kernel_f32"].append(stats32["kernel_s"])

    _, times = alternate(calls, repeat, after_round=kernel_times)  # built, warmed up first
    a, b = design_matrix(x, t, degree), BSpline.design_matrix(x, t, degree)
    row: dict[str, Any] = {
        "points": m, "degree": degree, "spans": spans, "repeat": repeat,
        "device": engine.get_runtime().name, "variant": engine.get_runtime().variant,
        "indices_identical": bool(np.array_equal(a.indices, b.indices)
                                  and np.array_equal(a.indptr, b.indptr)),
        "max_abs_diff_f64": float(np.abs(a.data - b.data).max()),
    }
    for k, ts in [*times.items(), *kernel.items()]:
        row[f"{k}_s"] = statistics.median(ts)
        row[f"{k}_pts"] = m / statistics.median(ts)
    row["ratio_f64"] = row["clinterp_f64_pts"] / row["scipy_pts"]
    row["ratio_f32"] = row["clinterp_f32_pts"] / row["scipy_pts"]
    return row


def markdown(rows: list[dict[str, Any]]) -> str:
    """The table."""
    r0 = rows[0]
    lines = [
        f"design matrix, degree {r0['degree']}, {r0['spans']} spans, uniform random points; "
        f"{r0['device']} ({r0['variant']}); medians of {r0['repeat']} (calls alternating); "
        "points/s (time):",
        "",
        "| points | scipy | clinterp f64 | clinterp f32 | kernel f64 | kernel f32 "
        "| ratio f64 | ratio f32 | same as scipy |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for r in rows:
        same = "yes" if r["indices_identical"] and r["max_abs_diff_f64"] <= 1e-15 else "NO"
        cells = [f"{fmt_m(r[f'{k}_pts'])} ({1e3 * r[f'{k}_s']:.3g} ms)"
                 for k in ("scipy", "clinterp_f64", "clinterp_f32", "kernel_f64", "kernel_f32")]
        lines.append(f"| {r['points']:.0e} | {' | '.join(cells)} | {r['ratio_f64']:.1f}x "
                     f"| {r['ratio_f32']:.1f}x | {same} (max diff {r['max_abs_diff_f64']:.1e}) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=float, nargs="+", default=[1e5, 1e6])
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--degree", type=int, default=3)
    p.add_argument("--knots", type=int, default=100, help="interior knot spans")
    add_output_args(p)
    a = p.parse_args(argv)
    rows = [run(int(s), a.repeat, a.degree, a.knots) for s in a.sizes]
    write_outputs(a, markdown(rows), [{"type": "design_matrix", **row} for row in rows])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
