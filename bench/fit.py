"""Fitting benchmark: ``fit_distortion`` at scale against ``numpy.linalg.lstsq`` (issue 10).

``python bench/fit.py [--samples 1e6] [--big 1e7] [--degree 5] [--repeat 3] [--markdown FILE]
[--json FILE]``

Each measurement runs in a fresh subprocess, so its memory is its own: the process makes the
samples (a smooth warp plus noise on a 500 x 500 x 500 mm box, deterministic), resets its peak
resident set (``/proc/self/clear_refs``), then times one fit and reports the wall time and the
peak RSS above the inputs (``VmHWM`` after the fit minus ``VmRSS`` before it):

- **clinterp**: :func:`clinterp.fit_distortion` (coefficients, stats);
- **lstsq**: the dense Bernstein design built by numpy (the same basis) and
  ``numpy.linalg.lstsq`` on it, timed together (the design is part of its cost) and, separately,
  lstsq alone.

The two alternate, ``--repeat`` times each, and the medians are reported with their ratio; the
``--big`` run (clinterp only) gives the time and memory at 1e7 samples. The coefficients of the
two are compared (largest difference relative to the largest coefficient).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, write_outputs
else:  # run as a file: python bench/fit.py
    from _common import add_output_args, write_outputs

TARGETS = {"speed_vs_lstsq": 1.0, "memory_vs_lstsq": 1 / 8, "big_rss_gb": 1.0}


def _rss_kb(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def samples(n: int, seed: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Measured points and their truth (mm)."""
    rng = np.random.default_rng(seed)
    m = rng.uniform(-250.0, 250.0, size=(n, 3))
    s = m / 250.0
    d = np.stack([1.5 * s[:, 0] * s[:, 1] + 0.8 * s[:, 2] ** 2 - 0.4 * s[:, 0] ** 3,
                  -1.2 * s[:, 0] ** 2 + 0.6 * s[:, 1] * s[:, 2] ** 3,
                  2.0 * s[:, 2] ** 2 * s[:, 0] - 0.3 * s[:, 1] ** 4], axis=-1)
    return m, m + d + rng.normal(scale=0.05, size=m.shape)


def child(kind: str, n: int, degree: int, out: str | None) -> dict[str, Any]:
    """One measurement in this process (see the module docstring)."""
    import clinterp
    from clinterp.fitting import _kron_rows
    from clinterp.reference.bernstein import bernstein_basis

    m, t = samples(n)
    lo, hi = m.min(axis=0), m.max(axis=0)
    clinterp.fit_distortion(m[:2000], t[:2000], 2)  # imports and first calls outside the timing
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")
    base = _rss_kb("VmRSS")
    row: dict[str, Any] = {"kind": kind, "n": n, "degree": degree}
    t0 = time.perf_counter()
    if kind == "clinterp":
        model = clinterp.fit_distortion(m, t, degree)
        coef = model.coefficients.reshape(-1, 3)
        row["solver"] = model.solver
        row["condition"] = model.stats.condition if model.stats else None
    else:
        u = (m - lo) / (hi - lo)
        a = _kron_rows([bernstein_basis(degree, u[:, k]) for k in range(3)])
        t1 = time.perf_counter()
        coef, *_ = np.linalg.lstsq(a, t - m, rcond=None)
        row["lstsq_only_s"] = time.perf_counter() - t1
    row["seconds"] = time.perf_counter() - t0
    row["peak_above_inputs_MB"] = (_rss_kb("VmHWM") - base) / 1024
    if out:
        np.save(out, coef)
    return row


def _run_child(kind: str, n: int, degree: int, out: str | None = None) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--child", kind, "--samples", str(n), "--degree",
           str(degree)] + (["--out", out] if out else [])
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def run(n: int, big: int, degree: int, repeat: int, tmp: Path) -> dict[str, Any]:
    """All measurements; one summary row."""
    rows: dict[str, list[dict[str, Any]]] = {"clinterp": [], "lstsq": []}
    for r in range(repeat):
        for kind in ("clinterp", "lstsq"):
            out = str(tmp / f"{kind}.npy") if r == 0 else None
            rows[kind].append(_run_child(kind, n, degree, out))
    c1, c2 = np.load(tmp / "clinterp.npy"), np.load(tmp / "lstsq.npy")
    summary: dict[str, Any] = {"n": n, "degree": degree, "repeat": repeat,
                               "solver": rows["clinterp"][0].get("solver"),
                               "condition": rows["clinterp"][0].get("condition")}
    for kind, rs in rows.items():
        summary[f"{kind}_s"] = statistics.median(r["seconds"] for r in rs)
        summary[f"{kind}_MB"] = statistics.median(r["peak_above_inputs_MB"] for r in rs)
    summary["lstsq_only_s"] = statistics.median(r["lstsq_only_s"] for r in rows["lstsq"])
    summary["speed_vs_lstsq"] = summary["lstsq_s"] / summary["clinterp_s"]
    summary["speed_vs_lstsq_only"] = summary["lstsq_only_s"] / summary["clinterp_s"]
    summary["memory_vs_lstsq"] = summary["clinterp_MB"] / summary["lstsq_MB"]
    summary["coef_rel_diff"] = float(np.abs(c1 - c2).max() / np.abs(c2).max())
    if big:
        b = _run_child("clinterp", big, degree)
        summary.update(big_n=big, big_s=b["seconds"], big_MB=b["peak_above_inputs_MB"],
                       big_input_MB=big * 6 * 8 / 2**20)
    return summary


def markdown(s: dict[str, Any]) -> str:
    """The table and the targets."""
    lines = [
        f"{s['n']:.0e} samples, degree {s['degree']} ({(s['degree'] + 1) ** 3} coefficients x 3), "
        f"medians of {s['repeat']} fresh processes each, alternating; clinterp's solver: "
        f"{s['solver']} (condition {s['condition']:.3g}).",
        "",
        "| | seconds | peak RSS above the inputs |",
        "| --- | ---: | ---: |",
        f"| clinterp `fit_distortion` | {s['clinterp_s']:.2f} | {s['clinterp_MB']:.0f} MB |",
        f"| numpy dense design + `lstsq` | {s['lstsq_s']:.2f} | {s['lstsq_MB']:.0f} MB |",
        f"| (`lstsq` alone) | {s['lstsq_only_s']:.2f} | |",
    ]
    if "big_n" in s:
        lines.append(f"| clinterp, {s['big_n']:.0e} samples | {s['big_s']:.1f} "
                     f"| {s['big_MB']:.0f} MB (inputs {s['big_input_MB']:.0f} MB) |")
    lines += ["", f"Coefficients: largest difference {s['coef_rel_diff']:.1e} of the largest.",
              "", "| target | measured | |", "| --- | ---: | --- |"]
    checks = [
        ("1e6: faster than dense design + lstsq", s["speed_vs_lstsq"], ">=", 1.0),
        ("1e6: faster than lstsq alone", s["speed_vs_lstsq_only"], ">=", 1.0),
        ("1e6: ≤ 1/8 of lstsq's peak memory", s["memory_vs_lstsq"], "<=", 1 / 8),
    ]
    if "big_n" in s:
        checks.append(("1e7: peak RSS ≤ 1 GB above the inputs (GB)", s["big_MB"] / 1024, "<=",
                       1.0))
        checks.append(("1e7: ≤ 60 s (aim)", s["big_s"], "<=", 60.0))
    for name, v, op, want in checks:
        ok = v >= want if op == ">=" else v <= want
        lines.append(f"| {name} | {v:.3g} | {'met' if ok else 'missed'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=float, default=1e6)
    p.add_argument("--big", type=float, default=1e7, help="0 skips the large run")
    p.add_argument("--degree", type=int, default=5)
    p.add_argument("--repeat", type=int, default=3)
    add_output_args(p)
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    p.add_argument("--out", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        print(json.dumps(child(a.child, int(a.samples), a.degree, a.out)))
        return 0
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        s = run(int(a.samples), int(a.big), a.degree, a.repeat, Path(d))
    write_outputs(a, markdown(s), {"type": "fit", **s})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
