"""NURBS surface benchmark: clinterp ``TensorBSpline(..., w=)`` against geomdl, and the cost of
weights.

``python bench/nurbs.py [--points 1e6] [--geomdl-points 2e4] [--repeat 5] [--degree 3]
[--ctrlpts 10] [--markdown FILE] [--json FILE]``

One NURBS surface (2-D parameter, 3-D control points, degree ``--degree`` in both directions,
``--ctrlpts`` x ``--ctrlpts`` control points, clamped uniform knots, weights in [0.5, 2]) and
``--points`` random parameters in [0, 1]^2. Medians of ``--repeat`` runs, the calls alternating
within each repeat (kernels built and warmed up before timing), points/s end to end (numpy in,
numpy out) of:

- **rational f32 / f64**: ``TensorBSpline(t, c, k, w=w)(x)`` (the RATIONAL kernel build: the
  homogeneous coefficients ``[w c, w]`` contracted, one division per value);
- **plain f32 / f64**: the same spline without weights (the cost of the weights is the ratio);
- **rational Bezier f32**: a degree-``--degree`` ``TensorBernstein(c, w=w)`` patch, against its
  plain twin (the vector-lane kernel of the distortion correction);
- **geomdl** ``NURBS.Surface.evaluate_list`` (pure Python, float64) on the first
  ``--geomdl-points`` parameters (it is slow), the same surface.

Beside the speed, the largest deviation of clinterp float64 and float32 from geomdl on the
geomdl points, relative to ``max|c|``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, fmt_m, median_rates, write_outputs
else:  # run as a file: python bench/nurbs.py
    from _common import add_output_args, fmt_m, median_rates, write_outputs


def build(degree: int, nctrl: int, seed: int = 7) -> dict[str, Any]:
    """Knots, control points (u-major, shape (nctrl, nctrl, 3)) and weights."""
    rng = np.random.default_rng(seed)
    inner = np.linspace(0, 1, nctrl - degree + 1)[1:-1]
    t = np.r_[np.zeros(degree + 1), inner, np.ones(degree + 1)]
    g = np.linspace(0, 1, nctrl)
    c = np.stack([*np.meshgrid(g, g, indexing="ij"), np.zeros((nctrl, nctrl))], axis=-1)
    c[..., 2] = 0.2 * rng.standard_normal((nctrl, nctrl))
    w = rng.uniform(0.5, 2.0, (nctrl, nctrl))
    return {"t": (t, t), "c": c, "w": w, "k": (degree, degree)}


def geomdl_surface(p: dict[str, Any]) -> Any:
    """The same surface in geomdl."""
    from geomdl import NURBS

    s = NURBS.Surface()
    s.degree_u, s.degree_v = p["k"]
    n = p["c"].shape[0]
    s.ctrlpts_size_u, s.ctrlpts_size_v = n, n
    s.ctrlpts = p["c"].reshape(-1, 3).tolist()
    s.weights = p["w"].reshape(-1).tolist()
    s.knotvector_u = p["t"][0].tolist()
    s.knotvector_v = p["t"][1].tolist()
    return s


def run(n: int, ng: int, repeat: int, degree: int = 3, nctrl: int = 10) -> dict[str, Any]:
    """Measure; returns one row (points/s, ratios, accuracy)."""
    from clinterp import TensorBernstein, TensorBSpline

    p = build(degree, nctrl)
    rng = np.random.default_rng(8)
    x64 = rng.uniform(0, 1, (n, 2))
    x32 = x64.astype(np.float32)
    ng = min(ng, n)
    ev = {}
    for dt in (np.float32, np.float64):
        name = np.dtype(dt).name[-2:]
        c, w = p["c"].astype(dt), p["w"].astype(dt)
        ev[f"rational_f{name}"] = TensorBSpline(p["t"], c, p["k"], w=w)
        ev[f"plain_f{name}"] = TensorBSpline(p["t"], c, p["k"])
    rng_b = np.random.default_rng(9)
    cb = rng_b.uniform(-1, 1, (degree + 1, degree + 1, 3)).astype(np.float32)
    wb = rng_b.uniform(0.5, 2.0, (degree + 1, degree + 1)).astype(np.float32)
    ev["bezier_rational_f32"] = TensorBernstein(cb, w=wb)
    ev["bezier_plain_f32"] = TensorBernstein(cb, ndim=2)
    calls: dict[str, Callable[[], Any]] = {}
    for key, e in ev.items():
        xx = x32 if key.endswith("32") else x64
        calls[key] = lambda e=e, xx=xx: e(xx)
    surf = geomdl_surface(p)
    xg = x64[:ng].tolist()
    calls["geomdl"] = lambda: surf.evaluate_list(xg)
    counts = {key: ng if key == "geomdl" else n for key in calls}
    row: dict[str, Any] = {"n": n, "n_geomdl": ng, "degree": degree, "ctrlpts": nctrl,
                           "repeat": repeat}
    row.update({f"{k}_pts": v for k, v in median_rates(calls, counts, repeat).items()})
    row["rational_f64_vs_geomdl"] = row["rational_f64_pts"] / row["geomdl_pts"]
    row["rational_f32_vs_geomdl"] = row["rational_f32_pts"] / row["geomdl_pts"]
    for name in ("f32", "f64"):
        row[f"rational_vs_plain_{name}"] = row[f"rational_{name}_pts"] / row[f"plain_{name}_pts"]
    row["bezier_rational_vs_plain_f32"] = (row["bezier_rational_f32_pts"]
                                           / row["bezier_plain_f32_pts"])
    ref = np.asarray(surf.evaluate_list(xg))
    scale = float(np.abs(p["c"]).max())
    row["dev_f64"] = float(np.abs(ev["rational_f64"](x64[:ng]) - ref).max()) / scale
    # float32: against geomdl on the float32 inputs (the parameters and the rounded weights)
    p32 = dict(p, c=p["c"].astype(np.float32).astype(np.float64),
               w=p["w"].astype(np.float32).astype(np.float64))
    ref32 = np.asarray(geomdl_surface(p32).evaluate_list(x32[:ng].astype(np.float64).tolist()))
    row["dev_f32"] = float(np.abs(ev["rational_f32"](x32[:ng]) - ref32).max()) / scale
    return row


def markdown(row: dict[str, Any]) -> str:
    """The table."""
    lines = [
        f"NURBS surface, degree {row['degree']}, {row['ctrlpts']}x{row['ctrlpts']} control "
        f"points, 3-D values; {row['n']:.0e} points ({row['n_geomdl']:.0e} for geomdl), medians "
        f"of {row['repeat']} (calls alternating); points/s end to end:",
        "",
        "| | float32 | float64 |",
        "| --- | ---: | ---: |",
        f"| clinterp TensorBSpline(w=) | {fmt_m(row['rational_f32_pts'])} "
        f"| {fmt_m(row['rational_f64_pts'])} |",
        f"| clinterp TensorBSpline (no weights) | {fmt_m(row['plain_f32_pts'])} "
        f"| {fmt_m(row['plain_f64_pts'])} |",
        f"| rational / plain | {row['rational_vs_plain_f32']:.2f} "
        f"| {row['rational_vs_plain_f64']:.2f} |",
        f"| geomdl NURBS.Surface.evaluate_list | | {fmt_m(row['geomdl_pts'])} |",
        f"| clinterp rational / geomdl | {row['rational_f32_vs_geomdl']:.0f}x "
        f"| {row['rational_f64_vs_geomdl']:.0f}x |",
        f"| clinterp TensorBernstein(w=) degree {row['degree']} patch "
        f"| {fmt_m(row['bezier_rational_f32_pts'])} | |",
        f"| clinterp TensorBernstein (no weights) | {fmt_m(row['bezier_plain_f32_pts'])} | |",
        f"| rational / plain (Bernstein) | {row['bezier_rational_vs_plain_f32']:.2f} | |",
        "",
        f"Max deviation from geomdl / max|c|: float64 {row['dev_f64']:.2g}, float32 "
        f"{row['dev_f32']:.2g} (geomdl on the float32-rounded inputs).",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", type=float, default=1e6)
    p.add_argument("--geomdl-points", type=float, default=2e4)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--degree", type=int, default=3)
    p.add_argument("--ctrlpts", type=int, default=10)
    add_output_args(p)
    a = p.parse_args(argv)
    if a.ctrlpts <= a.degree:
        p.error(f"--ctrlpts must exceed --degree ({a.degree}), got {a.ctrlpts}")
    row = run(int(a.points), int(a.geomdl_points), a.repeat, a.degree, a.ctrlpts)
    write_outputs(a, markdown(row), {"type": "nurbs", **row})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
