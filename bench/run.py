"""clinterp throughput benchmark: kernel-only, end-to-end, numpy reference and external baselines.

Run ``python bench/run.py`` (or ``clinterp bench``) from a checkout; ``--help`` lists the options.
For every selected case, size and dtype it reports points/s of

- **kernel**: device time of the clinterp kernels (profiling events, summed over the launches of
  one call), the median over ``--repeat`` calls;
- **e2e**: wall time of ``obj(x, backend="opencl")`` -- numpy in, numpy out, validation,
  allocation and transfers included -- over the same calls;
- **numpy**: ``obj(x, backend="numpy")`` (the :mod:`clinterp.reference` code) in chunks of
  ``--ref-chunk`` points;
- **baseline**: every external package that implements the case (scipy, bezier, splinepy); the
  fastest is shown, all are in the JSON.

Program builds and a full-size warm-up call happen before the timed region; ``queue.finish()``
brackets every timed call. A probe (``bench/probe.cl``) measures the multiply-add peak and the copy
bandwidth in the same run, and the table shows the fraction of each the kernels reach, from the
flop counts documented in ``bench/cases.py``. Cases whose evaluator is not available are reported
as ``n/a`` with the reason. Exit status: 0, or 1 when a case raised or its values disagree with the
baseline.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: python bench/run.py
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    __package__ = "bench"

import numpy as np

from .cases import CASES, Case, Model

__all__ = ["KernelClock", "add_fractions", "environment", "main", "run_case", "targets"]

#: values must agree with the float64 baseline to this relative error (a sanity check; accuracy
#: is proven by the evaluators' own tests)
AGREE = {"float32": 1e-4, "float64": 1e-9}

#: the targets of the issue (float32, 1e7 points, end-to-end)
TARGET_N = 10_000_000
#: below this size a run measures start-up costs, not throughput: targets are not judged there
JUDGE_MIN_N = 1_000_000

NA_ERRORS = (ImportError, AttributeError, NotImplementedError)


# --------------------------------------------------------------------------------------------
# kernel time capture
# --------------------------------------------------------------------------------------------
class KernelClock:
    """Collects the device time of every :func:`clinterp.engine.launch` while active.

    Every evaluator moves its data through ``engine.launch``, which fills ``stats["kernel_s"]``
    from the kernels' profiling events. While the context is active, ``engine.launch`` (and any
    module-level alias of it in loaded ``clinterp`` modules) is wrapped to always pass a stats
    dict and add its ``kernel_s`` here; a caller's own ``stats=`` is still filled.

    Attributes
    ----------
    kernel_s : float
        Device seconds since the last :meth:`reset`.
    launches : int
        Number of launches since the last :meth:`reset`.
    chunks : int
        Number of kernel enqueues (chunks) since the last :meth:`reset`.
    """

    def __init__(self) -> None:
        self.kernel_s = 0.0
        self.launches = 0
        self.chunks = 0
        self._patched: list[tuple[Any, Any]] = []

    def reset(self) -> None:
        """Zero the counters (between timed calls)."""
        self.kernel_s, self.launches, self.chunks = 0.0, 0, 0

    def __enter__(self) -> KernelClock:
        from clinterp import engine

        orig = engine.launch

        def launch(*args: Any, stats: dict | None = None, **kwargs: Any) -> Any:
            st: dict = {}
            out = orig(*args, stats=st, **kwargs)
            self.kernel_s += float(st.get("kernel_s", math.nan))
            self.chunks += int(st.get("chunks", 0))
            self.launches += 1
            if stats is not None:
                stats.update(st)
            return out

        launch.__wrapped__ = orig  # type: ignore[attr-defined]
        for name, mod in list(sys.modules.items()):
            if (name == "clinterp" or name.startswith("clinterp.")) and mod is not None:
                if getattr(mod, "launch", None) is orig:
                    self._patched.append((mod, orig))
                    mod.launch = launch
        return self

    def __exit__(self, *exc: object) -> None:
        for mod, orig in self._patched:
            mod.launch = orig
        self._patched.clear()


# --------------------------------------------------------------------------------------------
# environment
# --------------------------------------------------------------------------------------------
def _version(mod: str) -> str:
    try:
        from importlib.metadata import version

        return version(mod)
    except Exception:
        return "not installed"


def _loadavg() -> str:
    try:
        return "/".join(f"{v:.1f}" for v in os.getloadavg())
    except OSError:  # pragma: no cover - not on every platform
        return "unknown"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True, text=True, timeout=5, check=False,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _cpu_flags() -> str:
    """The SIMD flags of /proc/cpuinfo that decide the kernels' layouts (avx2, fma, avx512f...)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.machine()
    for line in text.splitlines():
        if line.startswith(("flags", "Features")):
            have = set(line.split(":", 1)[1].split())
            keep = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512bw",
                    "avx512vl", "asimd", "sve")
            return " ".join(f for f in keep if f in have) or "(none of the SIMD flags)"
    return platform.machine()


def environment(rt: Any) -> dict[str, Any]:
    """Machine, device, driver and package versions of this run.

    Parameters
    ----------
    rt : clinterp.engine.Runtime
        The device the benchmark runs on.

    Returns
    -------
    dict
        JSON-serialisable description.
    """
    import clinterp

    dev = rt.device
    return {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "host": platform.node(),
        "os": platform.platform(),
        "cpu": _cpu_model(),
        "cpu_flags": _cpu_flags(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "clinterp": f"{clinterp.__version__} ({_git_commit()})",
        "numpy": np.__version__,
        "scipy": _version("scipy"),
        "pyopencl": _version("pyopencl"),
        "bezier": _version("bezier"),
        "splinepy": _version("splinepy"),
        "device": rt.name,
        "device_type": "CPU" if rt.is_cpu else "GPU/other",
        "device_version": dev.version.strip(),
        "driver": dev.driver_version.strip(),
        "platform_version": dev.platform.version.strip(),
        "compute_units": int(dev.max_compute_units),
        "fp64": bool(rt.fp64),
        "native_vector_width": (f"float {rt.native_lanes[np.dtype(np.float32)]}, "
                                f"double {rt.native_lanes[np.dtype(np.float64)]}"),
        "layouts": "; ".join(
            f"{fam} " + "/".join(f"{lay.lanes}x{lay.local_size}" for lay in
                                 (rt.layout(fam, np.float32), rt.layout(fam, np.float64)))
            for fam in ("bspline", "bezier", "tensor_bernstein", "grid")
        ) + " (float32/float64: lanes x work-group; origin "
        + rt.layout("tensor_bernstein", np.float32).origin + ")",
        "env": {
            k: v for k, v in sorted(os.environ.items()) if k.startswith(("CLINTERP_", "POCL_"))
        },
    }


# --------------------------------------------------------------------------------------------
# measuring
# --------------------------------------------------------------------------------------------
def _median_time(fn: Callable[[], Any], repeat: int, sync: Callable[[], None]) -> tuple[
    float, list[float], Any
]:
    times, out = [], None
    for _ in range(repeat):
        sync()
        t0 = time.perf_counter()
        out = fn()
        sync()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def _chunked(fn: Callable[[np.ndarray], Any], x: np.ndarray, chunk: int) -> np.ndarray:
    """``fn`` over ``x`` in chunks of ``chunk`` points, results stacked as ``(n, -1)``."""
    n = len(x)
    out: np.ndarray | None = None
    for start in range(0, n, chunk):
        part = np.asarray(fn(x[start:start + chunk]))
        part = part.reshape(len(part), -1)
        if out is None:
            out = np.empty((n, part.shape[1]), dtype=part.dtype)
        out[start:start + len(part)] = part
    assert out is not None
    return out


def _rel_err(a: np.ndarray, e: np.ndarray) -> float:
    a = np.asarray(a, dtype=np.float64).reshape(len(e), -1)
    e = np.asarray(e, dtype=np.float64).reshape(len(e), -1)
    scale = float(np.max(np.abs(e))) if e.size else 1.0
    return float(np.max(np.abs(a - e))) / max(scale, np.finfo(np.float64).tiny) if e.size else 0.0


def add_fractions(row: dict[str, Any], peak: dict[str, float]) -> None:
    """Set ``frac_peak`` and ``frac_copy`` of a measured row from probe figures.

    Parameters
    ----------
    row : dict
        From :func:`run_case` (rows without kernel figures are left alone).
    peak : dict
        ``peak_gflops_f32``, ``peak_gflops_f64`` and ``copy_gbs``.
    """
    if "kernel_gflops" not in row:
        return
    key = "peak_gflops_f32" if row["dtype"] == "float32" else "peak_gflops_f64"
    p, c = peak.get(key), peak.get("copy_gbs")
    row["frac_peak"] = row["kernel_gflops"] / p if p and math.isfinite(p) else math.nan
    row["frac_copy"] = row["kernel_gbs"] / c if c and math.isfinite(c) else math.nan


def _finite(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None (strict JSON has no NaN/Infinity)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}"[:200]


def run_case(
    case: Case,
    model: Model,
    n: int,
    dtype: np.dtype,
    *,
    repeat: int = 5,
    ref_repeat: int | None = None,
    ref_points: int | None = None,
    ref_chunk: int = 1 << 16,
    device: Any = None,
    chunk: int | None = None,
    peak: dict[str, float] | None = None,
    seed: int = 1,
    skip_numpy: bool = False,
    skip_baselines: bool = False,
) -> dict[str, Any]:
    """Measure one case at one size and dtype.

    Parameters
    ----------
    case : Case
        What to run.
    model : Model
        ``case.build(seed)``.
    n : int
        Number of points.
    dtype : dtype
        float32 or float64 (points and parameters).
    repeat : int
        Timed clinterp calls (median reported).
    ref_repeat : int, optional
        Timed runs of the numpy reference and of each baseline (default ``repeat``).
    ref_points : int, optional
        Run the numpy reference and the baselines on the first ``ref_points`` points only
        (points/s are reported for the points actually used).
    ref_chunk : int
        Points per call of the numpy reference.
    device : optional
        Passed to the evaluator (``device=``) and used for ``queue.finish()``.
    chunk : int, optional
        Passed to the evaluator (``chunk=``).
    peak : dict, optional
        Probe figures (``peak_gflops_f32``, ``peak_gflops_f64``, ``copy_gbs``) for the fractions.
    seed : int
        Seed of the points.
    skip_numpy, skip_baselines : bool
        Leave those columns out (reported as ``n/a``).

    Returns
    -------
    dict
        One JSON-serialisable result row (see ``bench/RESULTS.md`` for the fields).
    """
    dtype = np.dtype(dtype)
    ref_repeat = repeat if ref_repeat is None else ref_repeat
    row: dict[str, Any] = {
        "type": "result", "case": case.name, "title": case.title, "n": int(n),
        "dtype": dtype.name, "flops_per_point": case.flops,
        "bytes_per_point": case.bytes_per_point(dtype), "repeat": repeat,
        "status": "ok", "reason": "",
    }
    x = case.points(model, n, dtype, seed=seed)
    m = n if ref_points is None else min(n, ref_points)
    xr = x[:m]

    # ---- external baselines (first: they give the oracle) ----
    baselines: dict[str, Any] = {}
    oracle: np.ndarray | None = None
    if skip_baselines:
        row["baselines"] = {}
    else:
        try:
            found = case.baselines(model, dtype)
        except Exception as exc:
            found = {"baselines": _reason(exc)}
        for name, fn in found.items():
            if not callable(fn):
                baselines[name] = {"status": "n/a", "reason": str(fn)}
                continue
            try:
                fn(xr[: min(m, 1000)])  # warm-up (imports, first-call setup)
                t, times, out = _median_time(
                    lambda fn=fn: _chunked(fn, xr, 1 << 20), ref_repeat, lambda: None
                )
            except Exception as exc:
                baselines[name] = {"status": "error", "reason": _reason(exc)}
                continue
            if oracle is None:
                oracle = out
                err = 0.0
            else:
                err = _rel_err(out, oracle)
            baselines[name] = {
                "status": "ok", "s": t, "times": times, "n": m, "pts_s": m / t, "rel_err": err,
            }
        row["baselines"] = baselines
    ok_base = {k: v for k, v in baselines.items() if v["status"] == "ok"}
    if ok_base:
        best = max(ok_base, key=lambda k: ok_base[k]["pts_s"])
        row["best_baseline"] = best
        row["best_baseline_pts_s"] = ok_base[best]["pts_s"]

    # ---- clinterp ----
    try:
        obj = case.clinterp(model, dtype)
    except NA_ERRORS as exc:
        row.update(status="n/a", reason=f"clinterp.{case.clinterp_name}: {_reason(exc)}")
        obj = None
    except Exception as exc:
        row.update(status="error", reason=f"constructing {case.clinterp_name}: {_reason(exc)}")
        obj = None

    if obj is not None:
        try:
            from clinterp.engine import get_runtime

            queue = get_runtime(device).queue
            kw: dict[str, Any] = {"backend": "opencl", "device": device}
            if chunk is not None:
                kw["chunk"] = chunk
            with KernelClock() as clock:
                obj(x[: min(n, 256)], **kw)  # builds the program
                obj(x, **kw)  # full-size warm-up (first touch, caches)
                ktimes: list[float] = []

                def call() -> Any:
                    clock.reset()
                    out = obj(x, **kw)
                    queue.finish()
                    ktimes.append(clock.kernel_s)
                    return out

                t, times, out = _median_time(call, repeat, queue.finish)
                launches, chunks = clock.launches, clock.chunks
            kt = statistics.median(ktimes)
            out = np.asarray(out)
            expected_shape = (n, case.dim_out)
            if out.reshape(n, -1).shape != expected_shape:
                raise ValueError(f"result shape {out.shape}, expected {expected_shape}")
            row.update(
                e2e_s=t, e2e_times=times, e2e_pts_s=n / t, kernel_s=kt, kernel_times=ktimes,
                kernel_pts_s=(n / kt) if kt > 0 else math.nan, launches=launches, chunks=chunks,
            )
            if launches == 0:
                row["reason"] = "no engine.launch seen: kernel-only time unavailable"
            row["e2e_over_kernel"] = row["e2e_pts_s"] / row["kernel_pts_s"]
            if oracle is not None:
                row["rel_err"] = _rel_err(out[:m], oracle)
                if not row["rel_err"] <= AGREE[dtype.name]:  # NaN is a mismatch too
                    row.update(
                        status="mismatch",
                        reason=f"relative error {row['rel_err']:.2e} against "
                        f"{next(iter(ok_base))} exceeds {AGREE[dtype.name]:.0e}",
                    )
            row["kernel_gflops"] = case.flops * row["kernel_pts_s"] / 1e9
            row["kernel_gbs"] = case.bytes_per_point(dtype) * row["kernel_pts_s"] / 1e9
            if peak:
                add_fractions(row, peak)
        except NA_ERRORS as exc:
            row.update(status="n/a", reason=f"{case.clinterp_name} opencl: {_reason(exc)}")
        except Exception as exc:
            if type(exc).__name__ == "DeviceCapabilityError":
                row.update(status="n/a", reason=_reason(exc))
            else:
                row.update(status="error", reason=f"{case.clinterp_name} opencl: {_reason(exc)}")

    # ---- numpy reference ----
    if obj is None or skip_numpy:
        row["numpy"] = {"status": "n/a", "reason": "skipped" if skip_numpy else row["reason"]}
    else:
        try:
            def ref(part: np.ndarray) -> Any:
                return obj(part, backend="numpy")

            ref(xr[: min(m, 256)])
            t, times, out = _median_time(
                lambda: _chunked(ref, xr, ref_chunk), ref_repeat, lambda: None
            )
            num = {"status": "ok", "s": t, "times": times, "n": m, "pts_s": m / t}
            if oracle is not None:
                num["rel_err"] = _rel_err(out, oracle)
            row["numpy"] = num
        except NA_ERRORS as exc:
            row["numpy"] = {"status": "n/a", "reason": _reason(exc)}
        except Exception as exc:
            row["numpy"] = {"status": "error", "reason": _reason(exc)}
            if row["status"] == "ok":
                row.update(status="error", reason=f"numpy reference: {_reason(exc)}")
    if "e2e_pts_s" in row:
        if row["numpy"].get("status") == "ok":
            row["e2e_over_numpy"] = row["e2e_pts_s"] / row["numpy"]["pts_s"]
        if "best_baseline_pts_s" in row:
            row["e2e_over_baseline"] = row["e2e_pts_s"] / row["best_baseline_pts_s"]
    return row


# --------------------------------------------------------------------------------------------
# targets
# --------------------------------------------------------------------------------------------
def targets(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Check the issue's targets against measured rows.

    Each target is judged at n = 1e7 when that size was run, else at the largest size run
    (then ``note`` says so: small sizes are not representative). Below ``JUDGE_MIN_N`` points
    (``--tiny``) the value is shown but not judged (``ok`` None, mark ``[----]``). Cases absent
    from ``rows`` get no target lines.

    Returns
    -------
    list of dict
        ``{"type": "target", "target", "value", "want", "ok", "note"}``; ``ok`` is None when the
        rows needed were not measured.
    """
    ok_rows = [r for r in rows if "e2e_pts_s" in r]

    def pick(case: str, dtype: str) -> dict[str, Any] | None:
        cand = [r for r in ok_rows if r["case"] == case and r["dtype"] == dtype]
        if not cand:
            return None
        exact = [r for r in cand if r["n"] == TARGET_N]
        return exact[0] if exact else max(cand, key=lambda r: r["n"])

    out: list[dict[str, Any]] = []

    run_cases = {r["case"] for r in rows}

    def add(name: str, want: float, value: float | None, r: dict[str, Any] | None,
            unit: str) -> None:
        if name.split(" ", 1)[0] not in run_cases:  # case not selected: no target line
            return
        ok = None if value is None or not math.isfinite(value) else bool(value >= want)
        note = "" if r is None or r["n"] == TARGET_N else f"at n={r['n']}, not 1e7"
        if r is not None and r["n"] < JUDGE_MIN_N:
            ok = None
            note = f"not judged: n={r['n']} < {JUDGE_MIN_N:.0e}, targets are for 1e7"
        out.append({"type": "target", "target": name, "value": value, "want": want,
                    "unit": unit, "ok": ok, "note": note})

    for case, want in (("tensor5", 100e6), ("bspline3", 100e6), ("bezier5", 500e6)):
        r = pick(case, "float32")
        add(f"{case} f32 e2e", want, r["e2e_pts_s"] if r else None, r, "pts/s")
    r = pick("trilinear", "float32")
    v = None
    if r is not None:
        b = r.get("baselines", {}).get("scipy.RegularGridInterpolator", {})
        if b.get("status") == "ok":
            v = r["e2e_pts_s"] / b["pts_s"]
    add("trilinear f32 e2e / scipy RGI", 50.0, v, r, "x")
    for case in CASES:
        r32, r64 = pick(case, "float32"), pick(case, "float64")
        v = None
        if r32 and r64 and r32["n"] == r64["n"]:
            v = r64["e2e_pts_s"] / r32["e2e_pts_s"]
        add(f"{case} f64/f32 e2e", 0.4, v, r64, "ratio")
    for case in CASES:
        r = pick(case, "float32")
        add(f"{case} f32 e2e/kernel", 0.8, r.get("e2e_over_kernel") if r else None, r, "ratio")
    return out


# --------------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------------
COLUMNS = ("case", "dtype", "n", "kernel Mpt/s", "e2e Mpt/s", "e2e/kern", "numpy Mpt/s",
           "baseline", "base Mpt/s", "e2e/numpy", "e2e/base", "GFLOP/s", "%peak", "GB/s",
           "%copy", "rel err")


def _f(v: Any, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt)


def _sig(v: Any) -> str:
    """A rate with about 3 significant digits (no exponent above 1)."""
    if v is None or not math.isfinite(v):
        return "-"
    a = abs(v)
    if a >= 100:
        return f"{v:.0f}"
    if a >= 10:
        return f"{v:.1f}"
    if a >= 1:
        return f"{v:.2f}"
    return f"{v:.3g}"


def _n(n: int) -> str:
    if n >= 1000 and n % 1000 == 0:
        e = int(math.log10(n))
        if 10**e == n:
            return f"1e{e}"
    return str(n)


def table_rows(rows: Sequence[dict[str, Any]]) -> list[list[str]]:
    """The result table as lists of cells.

    Parameters
    ----------
    rows : sequence of dict
        Result rows from :func:`run_case`.

    Returns
    -------
    list of list of str
        The header (:data:`COLUMNS`) first, then one list per row.
    """
    out = [list(COLUMNS)]
    for r in rows:
        num = r.get("numpy", {})
        cells = [r["case"], r["dtype"], _n(r["n"])]
        if "e2e_pts_s" in r:
            cells += [
                _sig(r["kernel_pts_s"] / 1e6), _sig(r["e2e_pts_s"] / 1e6),
                _f(r.get("e2e_over_kernel"), ".2f"),
            ]
        else:
            cells += [r["status"], "-", "-"]
        cells.append(_sig(num["pts_s"] / 1e6) if num.get("status") == "ok" else "n/a")
        best = r.get("best_baseline")
        cells += [best or "n/a", _sig(r["best_baseline_pts_s"] / 1e6) if best else "-"]
        cells += [_sig(r.get("e2e_over_numpy")), _sig(r.get("e2e_over_baseline"))]
        cells += [_sig(r.get("kernel_gflops")), _sig(100 * r.get("frac_peak", math.nan)),
                  _sig(r.get("kernel_gbs")), _sig(100 * r.get("frac_copy", math.nan)),
                  _f(r.get("rel_err"), ".1e")]
        if r["status"] == "mismatch":
            cells[-1] += " MISMATCH"
        out.append(cells)
    return out


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """Plain-text table (fixed-width columns) followed by the n/a and error reasons.

    Parameters
    ----------
    rows : sequence of dict
        Result rows from :func:`run_case`.

    Returns
    -------
    str
        The table.
    """
    cells = table_rows(rows)
    widths = [max(len(c[i]) for c in cells) for i in range(len(COLUMNS))]
    lines = ["  ".join(c.rjust(w) if i > 1 else c.ljust(w) for i, (c, w) in
                       enumerate(zip(row, widths))) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    notes = _notes(rows)
    return "\n".join(lines + (["", *notes] if notes else []))


def _notes(rows: Sequence[dict[str, Any]]) -> list[str]:
    seen, notes = set(), []
    for r in rows:
        items = []
        if r["reason"]:
            items.append(f"{r['case']} {r['dtype']} n={_n(r['n'])}: {r['status']}: {r['reason']}")
        num = r.get("numpy", {})
        if num.get("status") not in (None, "ok") and num.get("reason") != r["reason"]:
            items.append(f"{r['case']} numpy reference: {num['status']}: {num.get('reason')}")
        for name, b in r.get("baselines", {}).items():
            if b["status"] != "ok":
                items.append(f"{r['case']} baseline {name}: {b['status']}: {b['reason']}")
        for it in items:
            key = it.split(": ", 1)[-1] + it.split(" ")[0]
            if key not in seen:
                seen.add(key)
                notes.append("  * " + it)
    return notes


def format_targets(tg: Sequence[dict[str, Any]]) -> str:
    """The targets as text lines.

    Parameters
    ----------
    tg : sequence of dict
        From :func:`targets`.

    Returns
    -------
    str
        One ``[PASS]``/``[FAIL]``/``[n/a ]`` line per target (``[----]``: measured at a size
        too small to judge).
    """
    lines = []
    for t in tg:
        if t["value"] is None:
            val, mark = "n/a", "n/a "
        else:
            v = t["value"]
            val = f"{v / 1e6:.1f} M" if t["unit"] == "pts/s" else f"{v:.2f}"
            mark = "----" if t["ok"] is None else "PASS" if t["ok"] else "FAIL"
        want = f"{t['want'] / 1e6:.0f} M" if t["unit"] == "pts/s" else f"{t['want']:g}"
        note = f"  ({t['note']})" if t["note"] else ""
        lines.append(f"  [{mark}] {t['target']}: {val} (want >= {want} {t['unit']}){note}")
    return "\n".join(lines)


def format_env(env: dict[str, Any], probe: dict[str, Any] | None) -> str:
    """Environment and probe as ``key: value`` lines.

    Parameters
    ----------
    env : dict
        From :func:`environment`.
    probe : dict or None
        :meth:`bench.probe.ProbeResult.as_dict`, or None when the probe was skipped.

    Returns
    -------
    str
        The lines.
    """
    lines = [f"{k}: {v}" for k, v in env.items() if k != "env"]
    if env.get("env"):
        lines.append("env: " + " ".join(f"{k}={v}" for k, v in env["env"].items()))
    if probe:
        lines.append(
            f"probe: multiply-add peak {probe['peak_gflops_f32']:.1f} GFLOP/s float32, "
            f"{probe['peak_gflops_f64']:.1f} GFLOP/s float64; copy {probe['copy_gbs']:.1f} GB/s"
            + (f" (peak at width {probe['peak_width_f32']} float32, "
               f"{probe['peak_width_f64']} float64: the best of widths 1-16)"
               if probe.get("peak_width_f32") else "")
            + (" (best of the runs before and after the cases)" if "runs" in probe else "")
        )
    return "\n".join(lines)


def write_markdown(path: Path, env: dict[str, Any], probe: dict[str, Any] | None,
                   rows: Sequence[dict[str, Any]], tg: Sequence[dict[str, Any]],
                   argv: Sequence[str]) -> None:
    """Write the results as Markdown (the format of ``bench/RESULTS.md``).

    Parameters
    ----------
    path : Path
        File to (over)write.
    env, probe, rows, tg
        As for :func:`format_env`, :func:`format_table` and :func:`format_targets`.
    argv : sequence of str
        The command-line arguments, quoted in the header.
    """
    cells = table_rows(rows)
    md = [
        "# clinterp benchmark results", "",
        "Generated by `python bench/run.py " + " ".join(argv) + "`; do not edit by hand.", "",
        "## Machine", "", "```", format_env(env, probe), "```", "",
        "## Throughput", "",
        "Mpt/s = million points per second; *kernel*: device time from profiling events; *e2e*: "
        "numpy in -> numpy out; GFLOP/s and %peak from the kernel time and the flop counts in "
        "`bench/cases.py`; GB/s and %copy: streamed bytes (points in + values out) against the "
        "copy probe.", "",
        "| " + " | ".join(cells[0]) + " |",
        "|" + "|".join("---" if i < 3 or i == 7 else "---:" for i in range(len(COLUMNS))) + "|",
    ]
    md += ["| " + " | ".join(c) + " |" for c in cells[1:]]
    notes = _notes(rows)
    if notes:
        md += ["", "Notes:", ""] + [n.replace("  * ", "- ", 1) for n in notes]
    md += ["", "## Targets", "", "```", format_targets(tg), "```", ""]
    path.write_text("\n".join(md))


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------
def _parse_list(text: str, allowed: Sequence[str], what: str,
                parser: argparse.ArgumentParser) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if text.strip() == "all":
        return list(allowed)
    bad = [s for s in items if s not in allowed]
    if bad or not items:
        parser.error(f"--{what}: unknown {bad or text!r}; choose from {', '.join(allowed)} or all")
    return items


def _parse_sizes(text: str, parser: argparse.ArgumentParser) -> list[int]:
    sizes = []
    for s in text.split(","):
        try:
            v = float(s)
        except ValueError:
            parser.error(f"--sizes: {s!r} is not a number (e.g. --sizes 1e6,1e7)")
        if not v.is_integer() or v < 1:
            parser.error(f"--sizes: {s!r} must be a positive integer number of points")
        sizes.append(int(v))
    return sizes


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`main`.

    Returns
    -------
    argparse.ArgumentParser
        With every option of the suite.
    """
    p = argparse.ArgumentParser(
        prog="clinterp bench", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--cases", default="all", help="comma-separated: " + ",".join(CASES))
    p.add_argument("--sizes", default=None,
                   help="numbers of points, comma-separated (default 1e6,1e7; --tiny: 300)")
    p.add_argument("--dtypes", default="float32,float64", help="float32 and/or float64")
    p.add_argument("--repeat", type=int, default=5, help="timed clinterp calls (median)")
    p.add_argument("--ref-repeat", type=int, default=None,
                   help="timed runs of the numpy reference and baselines (default: --repeat)")
    p.add_argument("--ref-points", type=float, default=None,
                   help="run the numpy reference and baselines on this many points only")
    p.add_argument("--ref-chunk", type=int, default=1 << 16,
                   help="points per call of the numpy reference")
    p.add_argument("--no-numpy", action="store_true", help="skip the numpy reference")
    p.add_argument("--no-baselines", action="store_true", help="skip the external baselines")
    p.add_argument("--device", default=None, help="device index or name substring")
    p.add_argument("--chunk", type=int, default=None, help="points per kernel launch")
    p.add_argument("--seed", type=int, default=0, help="seed of models and points")
    p.add_argument("--no-probe", action="store_true", help="skip the peak/bandwidth probe")
    p.add_argument("--tiny", action="store_true",
                   help="every case at 300 points (unless --sizes), 1 repeat, small probe "
                   "(CI smoke run)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write JSON lines: env, probe, one per result, targets")
    p.add_argument("--markdown", metavar="FILE", default=None,
                   help="write the results as Markdown (bench/RESULTS.md)")
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark suite.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success; 1 when a case raised or disagreed with its baseline. Bad arguments exit
        with status 2 and a usage message (argparse).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.list:
        for c in CASES.values():
            print(f"{c.name:10s} {c.title}  [{c.flops} flops/point]")
        return 0
    cases = _parse_list(args.cases, list(CASES), "cases", parser)
    dtypes = _parse_list(args.dtypes, ["float32", "float64"], "dtypes", parser)
    if args.sizes is None:
        sizes = [300] if args.tiny else [1_000_000, 10_000_000]
    else:
        sizes = _parse_sizes(args.sizes, parser)
    repeat = 1 if args.tiny else args.repeat
    ref_repeat = 1 if args.tiny else args.ref_repeat
    for name in ("repeat", "ref_repeat", "ref_chunk", "chunk"):
        v = {"repeat": repeat, "ref_repeat": ref_repeat}.get(name, getattr(args, name))
        if v is not None and v < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {v}")
    ref_points = None
    if args.ref_points is not None:
        if not float(args.ref_points).is_integer() or args.ref_points < 1:
            parser.error(f"--ref-points must be a positive integer, got {args.ref_points}")
        ref_points = int(args.ref_points)

    def progress(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    from clinterp.engine import get_runtime

    device = args.device
    if device is not None and device.strip().isdigit():
        device = int(device)
    rt = get_runtime(device)
    env = environment(rt)
    env["argv"] = " ".join(argv)
    env["repeat"] = f"{repeat} clinterp, {ref_repeat or repeat} numpy/baselines (median)"
    probe_d: dict[str, Any] | None = None
    probe_kw: dict[str, int] = (
        {"items": 256, "iters": 32, "copy_bytes": 1 << 18, "repeat": 1} if args.tiny else {}
    )
    if not args.no_probe:
        from .probe import probe

        progress("probe: multiply-add peak and copy bandwidth ...")
        probe_d = probe(rt, **probe_kw).as_dict()

    rows: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    load = [_loadavg()]
    for name in cases:
        case = CASES[name]
        model = case.build(args.seed)
        for dt in dtypes:
            for n in sizes:
                progress(f"{name} {dt} n={_n(n)} ...")
                row = run_case(
                    case, model, n, np.dtype(dt), repeat=repeat, ref_repeat=ref_repeat,
                    ref_points=ref_points, ref_chunk=args.ref_chunk, device=device,
                    chunk=args.chunk, peak=probe_d, seed=args.seed + 1,
                    skip_numpy=args.no_numpy, skip_baselines=args.no_baselines,
                )
                rows.append(row)
                if "e2e_pts_s" in row:
                    progress(f"  kernel {row['kernel_pts_s'] / 1e6:.3g} Mpt/s, e2e "
                             f"{row['e2e_pts_s'] / 1e6:.3g} Mpt/s, {row['status']}")
                else:
                    progress(f"  {row['status']}: {row['reason']}")
    load.append(_loadavg())
    env["load_average"] = f"{load[0]} at start, {load[1]} at end ({os.cpu_count()} CPUs)"
    if probe_d is not None:
        # probe again after the cases; the peak is the better of the two runs (a loaded machine
        # only ever lowers it), and every fraction uses that figure
        from .probe import probe

        progress("probe again ...")
        runs = [probe_d, probe(rt, **probe_kw).as_dict()]
        probe_d = {
            k: max((r[k] for r in runs if math.isfinite(r[k])), default=math.nan)
            for k in ("peak_gflops_f32", "peak_gflops_f64", "copy_gbs")
        }
        for tag in ("f32", "f64"):  # the width and chains of the run that gave the peak
            best = max(runs, key=lambda r, t=tag: r.get(f"peak_gflops_{t}", -1.0)
                       if math.isfinite(r.get(f"peak_gflops_{t}", math.nan)) else -1.0)
            for k in (f"peak_width_{tag}", f"peak_nacc_{tag}"):
                if k in best:
                    probe_d[k] = best[k]
        probe_d["runs"] = runs
        for r in rows:
            add_fractions(r, probe_d)
    tg = targets(rows)
    print(format_env(env, probe_d))
    print()
    print(format_table(rows))
    print()
    print("targets (float32, n=1e7, end-to-end):")
    print(format_targets(tg))
    progress(f"done in {time.perf_counter() - t_start:.1f} s")
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(json.dumps({"type": "env", **env}) + "\n")
            if probe_d:
                fh.write(json.dumps(_finite({"type": "probe", **probe_d})) + "\n")
            for r in [*rows, *tg]:
                fh.write(json.dumps(_finite(r), allow_nan=False) + "\n")
    if args.markdown:
        write_markdown(Path(args.markdown), env, probe_d, rows, tg, argv)
    return 1 if any(r["status"] in ("error", "mismatch") for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
