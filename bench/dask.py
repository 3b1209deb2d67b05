"""Dask scaling benchmark: :mod:`clinterp.dask` on a local cluster against the local modes.

``python bench/dask.py [--tiles 8] [--points 1e6] [--array-points 5e7] [--repeat 3]
[--markdown FILE] [--json FILE]``

In one run, medians of ``--repeat`` runs interleaved across the set-ups (so drift hits them
all alike), each file run starting after ``sync`` with an empty output folder:

- **files**: :func:`clinterp.dask.correct_files` of ``--tiles`` LAZ tiles of ``--points``
  points each on a :func:`clinterp.dask.local_cluster` of 1 and of 2 one-thread workers
  (started, and warmed up on one tile, before the clock), against the many-files mode
  :func:`clinterp.correct_files` with ``jobs=1`` (one process, every core) and ``jobs=2`` (its
  process pool, started by each call as the command does); points/s end to end;
- **per-task overhead**: on the 1-worker cluster the files run one after the other, so the
  job's wall time minus the sum of the files' own ``correct_file`` times, per file, is what a
  task costs beside its work (scheduling, messages, the model cache); and the round trip of an
  empty task;
- **bytes moved**: the pickled size of a file task (model bytes, paths, options) and of its
  result;
- **arrays**: :func:`clinterp.dask.correct_array` of ``--array-points`` float32 points in
  blocks of 1e6 rows, generated on the 2 workers and persisted first: corrected and kept
  there (``persist``), and brought back to this process (``compute``), against
  ``model.correct`` of the same array in this process (one process, every core); the two
  results are compared bit for bit. The same in blocks of 2.5e5 rows gives the per-task cost
  of an array block (the extra wall time over the extra tasks), and in blocks of 5e6 rows
  what larger blocks buy. The first run of each is a warm-up (the memory of the results is
  touched for the first time).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if __name__ == "__main__" and __package__ in (None, ""):
    # run as a file: this folder must not be on the path, or `import dask` finds this script
    _HERE = Path(__file__).resolve().parent
    sys.path[:] = [p for p in sys.path if Path(p or os.curdir).resolve() != _HERE]
    sys.path.insert(0, str(_HERE.parent))

import numpy as np

if __package__ or TYPE_CHECKING:
    from ._common import add_output_args, fmt_m, write_outputs
else:  # run as a file (python bench/dask.py): its folder is off the path, its parent on it
    from bench._common import add_output_args, fmt_m, write_outputs

TARGETS = {"two_vs_one": 1.6, "two_vs_local": 1.0}  # the targets, same run
ARRAY_BLOCK = 1_000_000
SMALL_BLOCK = 250_000
LARGE_BLOCK = 5_000_000


def _rows(n: int, block: int) -> list[int]:
    k = max(1, -(-n // block))
    return [block] * (k - 1) + [n - block * (k - 1)]


def _model() -> Any:
    import clinterp
    from clinterp.cli import DEMO_BOX, synthetic_warp

    rng = np.random.default_rng(0)
    truth = rng.uniform(DEMO_BOX[0], DEMO_BOX[1], (3000, 3))
    return clinterp.fit_distortion(synthetic_warp(truth), truth, degree=5)


def make_tiles(d: Path, tiles: int, points: int, seed: int = 1) -> list[Path]:
    """``tiles`` LAZ files (LAS 1.4, point format 6, 1 mm scale) of distorted points."""
    import laspy

    from clinterp.cli import DEMO_BOX, synthetic_warp

    d.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(tiles):
        rng = np.random.default_rng([seed, i])
        pts = synthetic_warp(rng.uniform(DEMO_BOX[0], DEMO_BOX[1], (points, 3)))
        hdr = laspy.LasHeader(point_format=6, version="1.4")
        hdr.scales = np.full(3, 0.001)
        hdr.offsets = np.zeros(3)
        las = laspy.LasData(hdr)
        las.x, las.y, las.z = pts[:, 0], pts[:, 1], pts[:, 2]
        las.intensity = rng.integers(0, 60000, points)
        las.gps_time = np.arange(points) * 1e-5
        las.classification = rng.integers(0, 20, points)
        path = d / f"tile{i:03d}.laz"
        las.write(str(path))
        out.append(path)
    return out


def _block(seed: int, block_info: Any = None) -> np.ndarray:
    """Block of the array case (float32 points), the same wherever it is made."""
    from clinterp.cli import DEMO_BOX, synthetic_warp

    info = block_info[None]
    i, rows = info["chunk-location"][0], info["chunk-shape"][0]
    rng = np.random.default_rng([seed, i])
    return synthetic_warp(rng.uniform(DEMO_BOX[0], DEMO_BOX[1], (rows, 3))).astype(np.float32)


def _cpu() -> tuple[float, float]:
    """CPU seconds used so far by the whole machine (``/proc/stat``; nan elsewhere) and by this
    process with its reaped children (the workers, once their cluster is closed)."""
    t = os.times()
    ours = t.user + t.system + t.children_user + t.children_system
    try:
        with open("/proc/stat") as f:
            fields = [float(v) for v in f.readline().split()[1:]]
    except OSError:
        return float("nan"), ours
    busy = sum(fields[:3]) + sum(fields[5:8])  # user nice system, irq softirq steal
    return busy / os.sysconf("SC_CLK_TCK"), ours


def _noop() -> None:
    return None


def _clean(out: Path) -> None:
    if out.exists():
        shutil.rmtree(out)
    os.sync()


def run(tiles: int, points: int, repeat: int, d: Path, array_points: int = 50_000_000,
        seed: int = 1) -> dict[str, Any]:
    """Every figure of the module docstring, as one record."""
    import dask.array as da
    import distributed

    import clinterp
    import clinterp.dask as cdask
    from clinterp.io.batch import as_model_bytes

    cpu0, t0 = _cpu(), time.perf_counter()
    model = _model()
    model.correct(np.zeros((8, 3), np.float32))  # this process's kernels, for the array case
    srcs = make_tiles(d / "tiles", tiles, points, seed)
    n_total = tiles * points
    rec: dict[str, Any] = {"tiles": tiles, "points": points, "repeat": repeat,
                           "cores": os.cpu_count(), "MB": sum(p.stat().st_size for p in srcs)
                           / 1e6}
    out = d / "out"
    times: dict[str, list[float]] = {}
    overhead: list[float] = []

    with cdask.local_cluster(1) as c1, distributed.Client(c1) as one, \
            cdask.local_cluster(2) as c2, distributed.Client(c2) as two:
        clients = {"dask1": one, "dask2": two}

        def on(c: Any) -> Callable[[], Any]:
            return lambda: cdask.correct_files(model, srcs, out, c, progress=False)

        setups: dict[str, Callable[[], Any]] = {
            "local_jobs1": lambda: clinterp.correct_files(model, srcs, out, jobs=1,
                                                          progress=False),
            "local_jobs2": lambda: clinterp.correct_files(model, srcs, out, jobs=2,
                                                          progress=False),
            "dask1": on(one), "dask2": on(two),
        }
        for name, c in clients.items():  # warm-up: kernels built in every worker's cache
            for _ in range(2 if name == "dask2" else 1):
                _clean(out)
                cdask.correct_files(model, srcs[:2], out, c, progress=False)
        for j in (1, 2):
            _clean(out)
            clinterp.correct_files(model, srcs[:2], out, jobs=j, progress=False)
        for _ in range(repeat):
            for name, fn in setups.items():
                _clean(out)
                t = time.perf_counter()
                outs = fn()
                dt = time.perf_counter() - t
                assert all(o.ok for o in outs), [o.error for o in outs if not o.ok]
                times.setdefault(name, []).append(dt)
                if name == "dask1":
                    overhead.append((dt - sum(o.result.seconds for o in outs)) / tiles)
                    last = outs[0]
        for name, ts in times.items():
            rec[f"{name}_runs_s"] = ts
            rec[f"{name}_s"] = statistics.median(ts)
            rec[f"{name}_pts"] = n_total / rec[f"{name}_s"]
        rec["overhead_per_file_s"] = statistics.median(overhead)
        rts = []
        for _ in range(50):
            t = time.perf_counter()
            one.submit(_noop, pure=False).result()
            rts.append(time.perf_counter() - t)
        rec["empty_task_s"] = statistics.median(rts)
        task = (as_model_bytes(model), str(srcs[0]), str(out / srcs[0].name),
                {"outside": "extrapolate", "progress": False}, None)
        rec["task_bytes"] = len(pickle.dumps(task))
        rec["result_bytes"] = len(pickle.dumps((last.result, None, last.worker)))

        # arrays, on the 2 workers; small blocks as well, for the per-task overhead
        got = None
        for block in (ARRAY_BLOCK, SMALL_BLOCK, LARGE_BLOCK):
            rows = _rows(array_points, block)
            x = da.map_blocks(_block, chunks=(tuple(rows), (3,)), dtype=np.float32,
                              meta=np.empty((0, 3), np.float32), seed=seed)
            x = two.persist(x)
            distributed.wait(x)
            kept = []
            for _ in range(repeat + 1):  # the first run (memory first touched) is a warm-up
                t = time.perf_counter()
                y = two.persist(cdask.correct_array(model, x))
                distributed.wait(y)
                kept.append(time.perf_counter() - t)
                del y
            rec[f"array_persist_s_{block}"] = statistics.median(kept[1:])
            rec[f"array_tasks_{block}"] = len(rows)
            if block == ARRAY_BLOCK:
                back = []
                for _ in range(repeat):
                    got = None
                    t = time.perf_counter()
                    got = cdask.correct_array(model, x).compute()
                    back.append(time.perf_counter() - t)
            del x
    local = np.concatenate([_block(seed, {None: {"chunk-location": (i,), "chunk-shape": (r, 3)}})
                            for i, r in enumerate(_rows(array_points, ARRAY_BLOCK))])
    mem = []
    ref = None
    for _ in range(repeat + 1):
        ref = None
        t = time.perf_counter()
        ref = model.correct(local)
        mem.append(time.perf_counter() - t)
    big, small = rec[f"array_persist_s_{ARRAY_BLOCK}"], rec[f"array_persist_s_{SMALL_BLOCK}"]
    extra = rec[f"array_tasks_{SMALL_BLOCK}"] - rec[f"array_tasks_{ARRAY_BLOCK}"]
    machine, ours = (b - a for a, b in zip(cpu0, _cpu()))
    rec["wall_s"] = time.perf_counter() - t0
    rec["foreign_cpu_s"] = max(0.0, machine - ours)  # other processes' CPU time meanwhile
    rec["array_points"] = array_points
    rec["array_bitwise_equal"] = bool(np.array_equal(got, ref))
    rec["array_persist_pts"] = array_points / big
    rec["array_small_blocks_pts"] = array_points / small
    rec["array_large_blocks_pts"] = array_points / rec[f"array_persist_s_{LARGE_BLOCK}"]
    # 2 workers run the extra tasks side by side: each costs 2x the wall time it adds
    rec["array_overhead_per_task_s"] = 2 * (small - big) / extra if extra > 0 else float("nan")
    rec["array_compute_pts"] = array_points / statistics.median(back)
    rec["array_memory_pts"] = array_points / statistics.median(mem[1:])
    rec["two_vs_one"] = rec["dask2_pts"] / rec["dask1_pts"]
    rec["two_vs_jobs1"] = rec["dask2_pts"] / rec["local_jobs1_pts"]
    rec["two_vs_jobs2"] = rec["dask2_pts"] / rec["local_jobs2_pts"]
    rec["two_vs_local"] = min(rec["two_vs_jobs1"], rec["two_vs_jobs2"])
    rec["bytes_per_point_files"] = (rec["task_bytes"] + rec["result_bytes"]) / points
    print(json.dumps(rec), file=sys.stderr, flush=True)
    return rec


def markdown(r: dict[str, Any]) -> str:
    """The tables and the targets."""
    lines = [
        f"{r['tiles']} LAZ tiles of {r['points']:.3g} points ({r['MB']:.0f} MB), "
        f"{r['cores']} cores, medians of {r['repeat']} (other processes used "
        f"{r['foreign_cpu_s']:.1f} s of CPU during the {r['wall_s']:.0f} s run):",
        "",
        "| set-up | wall s | points/s |",
        "| --- | ---: | ---: |",
    ]
    labels = {"dask1": "clinterp.dask, 1 one-thread worker",
              "dask2": "clinterp.dask, 2 one-thread workers",
              "local_jobs1": "clinterp.correct_files jobs=1 (one process, every core)",
              "local_jobs2": "clinterp.correct_files jobs=2 (process pool per call)"}
    for k, label in labels.items():
        lines.append(f"| {label} | {r[f'{k}_s']:.2f} | {fmt_m(r[f'{k}_pts'])} |")
    lines += [
        "",
        f"Per file task beside its work: {r['overhead_per_file_s'] * 1e3:.1f} ms; an empty "
        f"task's round trip {r['empty_task_s'] * 1e3:.2f} ms; a file task is "
        f"{r['task_bytes']:,} bytes pickled (the model's bytes, paths, options) and its result "
        f"{r['result_bytes']:,} bytes: {r['bytes_per_point_files']:.4f} bytes per point of "
        f"a {r['points']:.3g}-point tile (the points themselves go through the file system).",
        "",
        f"`correct_array`, {r['array_points']:.3g} float32 points in blocks of "
        f"{ARRAY_BLOCK:.0e}, 2 workers:",
        "",
        "| | points/s |",
        "| --- | ---: |",
        f"| corrected on the workers, kept there (`persist`) | {fmt_m(r['array_persist_pts'])} |",
        f"| the same in blocks of {SMALL_BLOCK:.2g} rows | {fmt_m(r['array_small_blocks_pts'])} |",
        f"| the same in blocks of {LARGE_BLOCK:.2g} rows | {fmt_m(r['array_large_blocks_pts'])} |",
        f"| corrected and brought back (`compute`: 12 bytes/point to this process) "
        f"| {fmt_m(r['array_compute_pts'])} |",
        f"| in-memory `model.correct` in one process | {fmt_m(r['array_memory_pts'])} |",
        "",
        f"`compute` result bitwise equal to `model.correct`: {r['array_bitwise_equal']}. "
        f"Per array task beside its work (from the two block sizes): "
        f"{r['array_overhead_per_task_s'] * 1e3:.1f} ms of a worker's time.",
        "",
        "| target | measured | |",
        "| --- | ---: | --- |",
    ]
    checks = [("2 workers ≥ 1.6× 1 worker (files)", r["two_vs_one"], TARGETS["two_vs_one"]),
              ("2 workers no slower than the local many-files mode (worse of jobs=1, 2)",
               r["two_vs_local"], TARGETS["two_vs_local"])]
    for name, v, want in checks:
        lines.append(f"| {name} | {v:.2f} | {'met' if v >= want else 'missed'} |")
    lines.append(f"| (2 workers / jobs=1, / jobs=2) | {r['two_vs_jobs1']:.2f}, "
                 f"{r['two_vs_jobs2']:.2f} | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--tiles", type=int, default=8)
    p.add_argument("--points", type=float, default=1e6, help="points per tile")
    p.add_argument("--array-points", type=float, default=5e7)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--dir", default=None, help="folder for the files (default: a temporary one)")
    add_output_args(p)
    a = p.parse_args(argv)
    for name in ("tiles", "points", "array_points", "repeat"):
        if getattr(a, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    d = Path(tempfile.mkdtemp(prefix="clinterp-bench-dask-", dir=a.dir))
    try:
        rec = run(a.tiles, int(a.points), a.repeat, d, int(a.array_points))
    finally:
        shutil.rmtree(d, ignore_errors=True)
    write_outputs(a, markdown(rec), rec)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
