"""Rectilinear-grid benchmark: GridInterpolator linear / nearest / cubic vs scipy (issue 13).

``python bench/grid.py [--grid 30] [--points 1e6] [--scipy-points 1e6]
[--scipy-cubic-points 1e5] [--repeat 5] [--markdown FILE] [--json FILE]``

A 3-D grid of ``--grid`` nodes per axis (the first axis non-uniform, so the kernels take both
cell searches) with scalar values; ``--points`` random points inside it. For each method and
dtype (float64, float32) the points/s of :class:`clinterp.GridInterpolator` (OpenCL, end to end:
validation, range check, kernel, result) and of ``scipy.interpolate.RegularGridInterpolator``
with the same method on the same points (float64, as scipy computes; cubic with the exact
solver ``scipy.sparse.linalg.spsolve`` and on ``--scipy-cubic-points`` points, it is slow),
medians of ``--repeat`` runs, the two alternating within each repeat. The cubic coefficients
(clinterp: solved on the host on first use; scipy: at construction) are built before timing,
and the first call's time (kernel build, coefficients) is reported apart. Also the largest
deviation from scipy on the timed scipy points (for float32: from scipy on the float32 grid,
values and points, converted to float64).
"""

from __future__ import annotations

import argparse
import statistics
import time
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, alternate, fmt_m, write_outputs
else:  # run as a file: python bench/grid.py
    from _common import add_output_args, alternate, fmt_m, write_outputs

METHODS = ("linear", "nearest", "cubic")


def build(g: int, n: int, seed: int = 13) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Axes (axis 0 non-uniform), values and ``n`` float64 points inside the grid."""
    rng = np.random.default_rng(seed)
    a0 = np.cumsum(rng.uniform(0.5, 1.5, g))
    a0 = (a0 - a0[0]) / (a0[-1] - a0[0])
    axes = [a0, np.linspace(0.0, 1.0, g), np.linspace(-1.0, 2.0, g)]
    mesh = np.meshgrid(*axes, indexing="ij")
    values = np.sin(3 * mesh[0]) * np.cos(2 * mesh[1]) + mesh[2] ** 2
    lo = np.array([a[0] for a in axes])
    hi = np.array([a[-1] for a in axes])
    x = lo + (hi - lo) * rng.random((n, 3))
    return axes, values, x


def run(g: int, n: int, n_scipy: int, n_scipy_cubic: int, repeat: int) -> list[dict[str, Any]]:
    """Measure every method and dtype; one row each."""
    from scipy.interpolate import RegularGridInterpolator
    from scipy.sparse.linalg import spsolve

    from clinterp import GridInterpolator

    axes, values, x = build(g, n)
    rows = []
    for method in METHODS:
        kw = {"solver": spsolve} if method == "cubic" else {}
        t = time.perf_counter()
        sp = RegularGridInterpolator(axes, values, method=method, **kw)
        scipy_build = time.perf_counter() - t
        ns = min(n, n_scipy_cubic if method == "cubic" else n_scipy)
        xs = x[:ns]
        sp(xs[:100])
        for dt in (np.float64, np.float32):
            f = GridInterpolator([a.astype(dt) for a in axes], values.astype(dt), method)
            xx = x.astype(dt)
            t = time.perf_counter()
            f(xx[:100])  # kernel build and, for cubic, the coefficient solve
            first = time.perf_counter() - t
            f(xx)  # warm-up at full size
            _, times = alternate({"clinterp": partial(f, xx), "scipy": partial(sp, xs)}, repeat,
                                 warmup=False)  # warmed up above
            got = f(xx[:ns]).astype(np.float64)
            if dt == np.float32:  # scipy on the float32 inputs (grid, values, points)
                sp32 = RegularGridInterpolator([a.astype(dt).astype(np.float64) for a in axes],
                                               values.astype(dt).astype(np.float64),
                                               method=method, **kw)
                ref = sp32(xx[:ns].astype(np.float64))
            else:
                ref = sp(xs)
            row = {
                "method": method, "dtype": np.dtype(dt).name, "grid": g, "n": n,
                "n_scipy": ns, "repeat": repeat,
                "clinterp_pts": n / statistics.median(times["clinterp"]),
                "scipy_pts": ns / statistics.median(times["scipy"]),
                "first_call_s": first, "scipy_build_s": scipy_build,
                "max_dev": float(np.max(np.abs(got - ref))),
            }
            row["ratio"] = row["clinterp_pts"] / row["scipy_pts"]
            rows.append(row)
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    """The table."""
    r0 = rows[0]
    lines = [
        f"3-D grid {r0['grid']}^3 (axis 0 non-uniform), scalar values, {r0['n']:.0e} points for "
        f"clinterp, medians of {r0['repeat']} (calls alternating); points/s. scipy computes in "
        "float64 (cubic: exact spsolve solver); max dev: largest |clinterp - scipy| on the "
        "scipy points (float32: scipy at the float32 inputs).",
        "",
        "| method | dtype | clinterp | scipy RGI | scipy points | ratio | max dev "
        "| first call (build) s |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['dtype']} | {fmt_m(r['clinterp_pts'])} "
            f"| {fmt_m(r['scipy_pts'])} | {r['n_scipy']:.0e} | {r['ratio']:.1f}x "
            f"| {r['max_dev']:.2g} | {r['first_call_s']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--grid", type=int, default=30, help="nodes per axis (default 30)")
    p.add_argument("--points", type=float, default=1e6, help="clinterp points (default 1e6)")
    p.add_argument("--scipy-points", type=float, default=1e6,
                   help="scipy points for linear / nearest (default 1e6)")
    p.add_argument("--scipy-cubic-points", type=float, default=1e5,
                   help="scipy points for cubic (default 1e5)")
    p.add_argument("--repeat", type=int, default=5)
    add_output_args(p, json_lines=False)
    a = p.parse_args(argv)
    rows = run(a.grid, int(a.points), int(a.scipy_points), int(a.scipy_cubic_points), a.repeat)
    write_outputs(a, markdown(rows), rows, json_lines=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
