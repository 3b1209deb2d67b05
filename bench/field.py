"""Correction-field benchmark: the float32 displacement correction and its Jacobian (issue 9).

``python bench/field.py [--points 1e7] [--repeat 5] [--degree 5] [--markdown FILE] [--json FILE]``

One model (degree 5 by default, 3-D -> 3-D) fitted on a 500 x 500 x 50 m box at UTM-like
coordinates (x ~ 5e5, y ~ 5.2e6); ``--points`` float32 points inside it. Medians of
``--repeat`` runs, the calls alternating within each repeat so that machine noise hits them
alike (the kernels are built and warmed up before timing), points/s of:

- **former f32 correction**: the evaluation clinterp 0.1 used for float32, the corrected
  position as one float32 tensor polynomial (``TensorBernstein`` with the absolute coefficients
  rounded to float32) — the baseline of "within 10 % of today's";
- **correct f32**: :meth:`DistortionModel.correct` (the displacement kernel);
- **jacobian f32**: :meth:`DistortionModel.jacobian` (corrected points and ``J`` in one pass);
- **correct f64 / jacobian f64** for reference;
- **scipy NdBSpline** (the same polynomial with Bezier knots, float64): the 9 partials by
  ``nu=`` (3 calls of 3 components), on at most 2e5 points (it is slow), for scale.

Beside the speed, the accuracy on 2e5 of the points: the largest deviation from the float64
correction per axis in millimetres and in float32 ulps, for the new and the former path.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, fmt_m, median_rates, write_outputs
else:  # run as a file: python bench/field.py
    from _common import add_output_args, fmt_m, median_rates, write_outputs

TARGETS = {"correct_vs_former": 0.9, "jacobian_vs_correct": 0.3}


def build(n: int, degree: int, seed: int = 95) -> tuple[Any, Any, np.ndarray]:
    """The model, the former float32 evaluator, and ``n`` float32 points."""
    import clinterp

    rng = np.random.default_rng(seed)
    lo = np.array([5.0e5, 5.2e6, 20.0])
    ext = np.array([500.0, 500.0, 50.0])
    m = lo + ext * rng.uniform(size=(4000, 3))
    s = 2 * (m - lo) / ext - 1
    d = 0.05 * np.stack([s[:, 0] * s[:, 1], s[:, 2] ** 2 - s[:, 0] ** 3, s[:, 1] * s[:, 2]], -1)
    model = clinterp.fit_distortion(m, m + d + rng.normal(scale=1e-3, size=m.shape), degree)
    absolute = model.coefficients.copy()
    blo, bhi = model.box
    for a in range(3):
        shape = [1, 1, 1]
        shape[a] = degree + 1
        absolute[..., a] += (blo[a] + (bhi[a] - blo[a]) * np.arange(degree + 1) / degree
                             ).reshape(shape)
    former = clinterp.TensorBernstein(absolute.astype(np.float32), blo, bhi)
    x = (lo + ext * rng.uniform(size=(n, 3))).astype(np.float32)
    return model, former, x


def _accuracy(got: np.ndarray, ref: np.ndarray) -> dict[str, list[float]]:
    g = got.astype(np.float64)
    dev = np.abs(g - ref)
    ulp = np.spacing(np.abs(ref).astype(np.float32)).astype(np.float64)
    return {"max_mm": (dev.max(axis=0) * 1e3).tolist(), "max_ulp": (dev / ulp).max(axis=0).tolist()}


def run(n: int, repeat: int, degree: int = 5) -> dict[str, Any]:
    """Measure; returns one row (points/s, ratios, accuracy)."""
    from scipy.interpolate import NdBSpline

    model, former, x = build(n, degree)
    x64 = x.astype(np.float64)
    calls: dict[str, Callable[[], Any]] = {
        "former_f32": lambda: former(x),
        "correct_f32": lambda: model.correct(x),
        "jacobian_f32": lambda: model.jacobian(x),
        "correct_f64": lambda: model.correct(x64),
        "jacobian_f64": lambda: model.jacobian(x64),
    }
    row: dict[str, Any] = {"n": n, "degree": degree, "repeat": repeat}
    row.update({f"{k}_pts": v for k, v in median_rates(calls, n, repeat).items()})
    # scipy, for scale: 9 partials of the same polynomial in float64
    ns = min(n, 200_000)
    blo, bhi = model.box
    knots = tuple(np.r_[[blo[a]] * (degree + 1), [bhi[a]] * (degree + 1)] for a in range(3))
    spl = NdBSpline(knots, model.coefficients, degree)
    xs = x64[:ns]
    ts = []
    for _ in range(max(1, min(repeat, 3))):
        t = time.perf_counter()
        for a in range(3):
            spl(xs, nu=tuple(int(b == a) for b in range(3)))
        ts.append(time.perf_counter() - t)
    row["scipy_jacobian_f64_pts"] = ns / statistics.median(ts)
    row["correct_vs_former"] = row["correct_f32_pts"] / row["former_f32_pts"]
    row["jacobian_vs_correct"] = row["jacobian_f32_pts"] / row["correct_f32_pts"]
    row["jacobian_vs_scipy"] = row["jacobian_f64_pts"] / row["scipy_jacobian_f64_pts"]
    m = min(n, 200_000)
    ref = model.correct(x64[:m], backend="numpy")
    row["accuracy_new"] = _accuracy(model.correct(x[:m]), ref)
    row["accuracy_former"] = _accuracy(former(x[:m]), ref)
    floor = np.abs(ref.astype(np.float32).astype(np.float64) - ref)
    row["floor_mm"] = (floor.max(axis=0) * 1e3).tolist()
    return row


def markdown(row: dict[str, Any]) -> str:
    """The table, the accuracy and the targets."""
    lines = [
        f"{row['n']:.0e} float32 points, degree {row['degree']}, medians of {row['repeat']} "
        "(calls alternating); points/s:",
        "",
        "| former f32 | correct f32 | jacobian f32 | correct f64 | jacobian f64 "
        "| scipy NdBSpline 9 partials f64 |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
        f"| {fmt_m(row['former_f32_pts'])} | {fmt_m(row['correct_f32_pts'])} "
        f"| {fmt_m(row['jacobian_f32_pts'])} | {fmt_m(row['correct_f64_pts'])} "
        f"| {fmt_m(row['jacobian_f64_pts'])} | {fmt_m(row['scipy_jacobian_f64_pts'])} |",
        "",
        "Deviation from the float64 correction, per axis x, y, z (2e5 points at x ~ 5e5, "
        "y ~ 5.2e6):",
        "",
        "| | max mm | max ulp |",
        "| --- | --- | --- |",
    ]
    for name, key in (("correct f32 (displacement)", "accuracy_new"),
                      ("former f32", "accuracy_former")):
        acc = row[key]
        lines.append(f"| {name} | {', '.join(f'{v:.3g}' for v in acc['max_mm'])} "
                     f"| {', '.join(f'{v:.2f}' for v in acc['max_ulp'])} |")
    lines.append(f"| float32 storage of the float64 answer (the floor) "
                 f"| {', '.join(f'{v:.3g}' for v in row['floor_mm'])} | 0.5 |")
    lines += ["", "| target | measured | |", "| --- | ---: | --- |"]
    for name, key in (("correct f32 ≥ 90 % of the former f32 evaluation", "correct_vs_former"),
                      ("jacobian f32 ≥ 30 % of correct f32", "jacobian_vs_correct")):
        v = row[key]
        lines.append(f"| {name} | {v:.2f} | {'met' if v >= TARGETS[key] else 'missed'} |")
    lines.append(f"| (jacobian f64 / scipy NdBSpline, for scale) | {row['jacobian_vs_scipy']:.0f}x "
                 "| |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", type=float, default=1e7)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--degree", type=int, default=5)
    add_output_args(p)
    a = p.parse_args(argv)
    row = run(int(a.points), a.repeat, a.degree)
    write_outputs(a, markdown(row), {"type": "field", **row})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
