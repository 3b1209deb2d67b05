"""File correction benchmark: ``clinterp correct`` end to end against the raw baselines.

``python bench/files.py [--points 1e7] [--repeat 3] [--markdown FILE] [--json FILE]``

It writes, in a temporary folder on the same disk (``--dir``), a LAS 1.4 point-format-6 file
with an EVLR, the LAZ of the same points, and ``.npy`` float32 and float64 files; then reports,
medians of ``--repeat`` runs, each run starting after ``sync`` with no output file present:

- **clinterp**: :func:`clinterp.io.correct_file` inside this process (model loaded, kernel
  built: file opened, read, corrected, written, renamed), serial and pipelined, points/s and
  MB/s (the mean of the input and output sizes);
- **cp** of the file (MB/s), **laspy** ``read()`` + ``write()`` (LAS; LAZ with the
  single-threaded ``Lazrs`` backend and with laspy's default parallel one), and the in-memory
  ``model.correct`` of the same array (npy);
- the start-up beside it: a fresh interpreter that imports clinterp, loads the model and builds
  the kernel (not counted above);
- the peak RSS of a ``clinterp correct`` subprocess on each file (``VmHWM``).

The files live in the page cache (they were just written), so "disk speed" here is the speed of
the page cache and of the kernel's writeback; ``cp`` is measured in the same state.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, fmt_m, write_outputs
else:  # run as a file: python bench/files.py
    from _common import add_output_args, fmt_m, write_outputs

TARGETS = {  # the targets, same run
    "las_vs_laspy": 1.5, "las_vs_cp": 0.25, "laz_vs_laspy1": 1.6, "npy32_vs_memory": 0.5,
}


def _median(fn: Callable[[], Any], repeat: int, before: Callable[[], None]) -> float:
    ts = []
    for _ in range(repeat):
        before()
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def _model_and_points(n: int, seed: int) -> tuple[Any, np.ndarray]:
    import clinterp
    from clinterp.cli import DEMO_BOX, synthetic_warp

    rng = np.random.default_rng(seed)
    truth = rng.uniform(DEMO_BOX[0], DEMO_BOX[1], (3000, 3))
    model = clinterp.fit_distortion(synthetic_warp(truth), truth, degree=5)
    pts = synthetic_warp(rng.uniform(DEMO_BOX[0], DEMO_BOX[1], (n, 3)))
    return model, pts


def make_files(d: Path, pts: np.ndarray, seed: int) -> dict[str, Path]:
    """The benchmark's input files (LAS 1.4 pf 6 with an EVLR, its LAZ, npy f32 and f64)."""
    import laspy
    from laspy.vlrs.vlrlist import VLRList

    n = len(pts)
    rng = np.random.default_rng(seed + 1)
    hdr = laspy.LasHeader(point_format=6, version="1.4")
    hdr.scales = np.full(3, 0.001)
    hdr.offsets = np.zeros(3)
    hdr.evlrs = VLRList([laspy.VLR(user_id="clinterp", record_id=1, description="bench",
                                   record_data=b"evlr " * 200)])
    las = laspy.LasData(hdr)
    las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
    las.intensity = rng.integers(0, 60000, n)
    las.gps_time = np.arange(n) * 1e-5
    las.classification = rng.integers(0, 20, n)
    files = {"las": d / "cloud.las", "laz": d / "cloud.laz", "npy32": d / "cloud32.npy",
             "npy64": d / "cloud64.npy"}
    las.write(str(files["las"]))
    las.write(str(files["laz"]))
    np.save(files["npy32"], pts.astype(np.float32))
    np.save(files["npy64"], pts)
    return files


_RSS = """
import sys, clinterp
from clinterp.io import correct_file
m = clinterp.load_model(sys.argv[1])
correct_file(m, sys.argv[2], sys.argv[3])
with open("/proc/self/status") as f:
    print(next(int(l.split()[1]) for l in f if l.startswith("VmHWM:")))
"""

_START = """
import sys, time, numpy as np
t = time.perf_counter()
import clinterp
m = clinterp.load_model(sys.argv[1])
m.correct(np.zeros((1, 3)))
print(time.perf_counter() - t)
"""


def run(n: int, repeat: int, d: Path, seed: int = 0, rss: bool = True,
        kinds: tuple[str, ...] = ("las", "laz", "npy32", "npy64")) -> list[dict[str, Any]]:
    """Measure every file kind; one row per kind."""
    import laspy

    from clinterp.io import correct_file

    model, pts = _model_and_points(n, seed)
    files = make_files(d, pts, seed)
    model.save(d / "model.npz")
    model.correct(pts[:8])
    model.correct(pts[:8].astype(np.float32))
    out_dir = d / "out"
    out_dir.mkdir(exist_ok=True)

    def clean() -> None:
        for p in out_dir.iterdir():
            p.unlink()
        os.sync()

    startup = statistics.median(
        float(subprocess.run([sys.executable, "-c", _START, str(d / "model.npz")],
                             capture_output=True, text=True, check=True).stdout)
        for _ in range(max(1, min(repeat, 3))))
    rows = []
    for kind, src in files.items():
        if kind not in kinds:
            continue
        size = src.stat().st_size
        row: dict[str, Any] = {"kind": kind, "points": n, "MB": size / 1e6,
                               "startup_s": startup}
        dst = out_dir / src.name
        for label, pipe in (("serial", False), ("pipelined", True)):
            t = _median(lambda: correct_file(model, src, dst, pipeline=pipe), repeat, clean)
            row[f"{label}_pts"] = n / t
            row[f"{label}_MBs"] = (size + dst.stat().st_size) / 2 / 1e6 / t
        row["cp_MBs"] = size / 1e6 / _median(
            lambda: subprocess.run(["cp", str(src), str(dst)], check=True), repeat, clean)
        if kind == "las":
            row["laspy_pts"] = n / _median(
                lambda: laspy.read(str(src)).write(str(dst)), repeat, clean)
        if kind == "laz":
            one = laspy.LazBackend.Lazrs
            row["laspy1_pts"] = n / _median(
                lambda: laspy.read(str(src), laz_backend=one).write(str(dst), laz_backend=one),
                repeat, clean)
            row["laspy_pts"] = n / _median(
                lambda: laspy.read(str(src)).write(str(dst)), repeat, clean)
        if kind.startswith("npy"):
            arr = np.load(src)
            model.correct(arr)
            row["memory_pts"] = n / _median(lambda: model.correct(arr), repeat, lambda: None)
            del arr
        if rss:
            clean()
            out = subprocess.run([sys.executable, "-c", _RSS, str(d / "model.npz"), str(src),
                                  str(dst)], capture_output=True, text=True, check=True)
            row["peak_rss_MB"] = int(out.stdout.split()[-1]) / 1024
        best = max(row["serial_pts"], row["pipelined_pts"])
        if kind == "las":
            row["vs_laspy"] = best / row["laspy_pts"]
            row["vs_cp"] = max(row["serial_MBs"], row["pipelined_MBs"]) / row["cp_MBs"]
        if kind == "laz":
            row["vs_laspy1"] = best / row["laspy1_pts"]
        if kind.startswith("npy"):
            row["vs_memory"] = best / row["memory_pts"]
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                          for k, v in row.items()}), file=sys.stderr, flush=True)
    return rows


def markdown(rows: list[dict[str, Any]]) -> str:
    """The table and the targets."""
    lines = [
        "| file | MB | clinterp serial | pipelined | MB/s (best) | cp MB/s | laspy r+w "
        "| laspy r+w 1 thread | in-memory correct | peak RSS MB |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(
            f"| {r['kind']} | {r['MB']:.0f} | {fmt_m(r['serial_pts'])} "
            f"| {fmt_m(r['pipelined_pts'])} | {max(r['serial_MBs'], r['pipelined_MBs']):.0f} "
            f"| {r['cp_MBs']:.0f} "
            f"| {fmt_m(r.get('laspy_pts'))} | {fmt_m(r.get('laspy1_pts'))} "
            f"| {fmt_m(r.get('memory_pts'))} | {r.get('peak_rss_MB', float('nan')):.0f} |")
    by = {r["kind"]: r for r in rows}
    checks = [
        ("`.las` ≥ 1.5× laspy read+write", by.get("las", {}).get("vs_laspy"),
         TARGETS["las_vs_laspy"]),
        ("`.las` ≥ 25 % of cp's MB/s", by.get("las", {}).get("vs_cp"), TARGETS["las_vs_cp"]),
        ("`.laz` ≥ 1.6× single-threaded laspy", by.get("laz", {}).get("vs_laspy1"),
         TARGETS["laz_vs_laspy1"]),
        ("`.npy` f32 ≥ 50 % of in-memory correct", by.get("npy32", {}).get("vs_memory"),
         TARGETS["npy32_vs_memory"]),
    ]
    lines += ["", "| target | measured | |", "| --- | ---: | --- |"]
    for name, v, want in checks:
        if v is not None:
            lines.append(f"| {name} | {v:.2f} | {'met' if v >= want else 'missed'} |")
    if rows:
        lines.append("")
        lines.append(f"Start-up (interpreter, import, model, kernel build; not counted): "
                     f"{rows[0]['startup_s']:.2f} s.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", type=float, default=1e7)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--dir", default=None, help="folder for the files (default: a temporary one)")
    p.add_argument("--no-rss", action="store_true", help="skip the peak-RSS subprocesses")
    p.add_argument("--kinds", default="las,laz,npy32,npy64", help="which files (comma list)")
    add_output_args(p)
    a = p.parse_args(argv)
    d = Path(tempfile.mkdtemp(prefix="clinterp-bench-files-", dir=a.dir))
    try:
        rows = run(int(a.points), a.repeat, d, rss=not a.no_rss,
                   kinds=tuple(a.kinds.split(",")))
    finally:
        shutil.rmtree(d, ignore_errors=True)
    write_outputs(a, markdown(rows), rows)
    return 0


if __name__ == "__main__":
    if __package__ in (None, ""):
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    raise SystemExit(main())
