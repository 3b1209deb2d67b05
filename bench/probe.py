"""Device probes: multiply-add peak (float32, float64) and copy bandwidth.

The peak kernels (``bench/probe.cl``) run ``NACC`` independent chains of ``a*b + c`` on
``WIDTH``-wide vectors per work-item. Neither the best width nor the number of chains that hides
the FMA latency is the same on every device (an AVX2 CPU splits a ``float16`` chain over two
registers and runs ``float16``/``double8`` code at about half its peak with 8 chains), so the
probe measures every width of ``widths`` (1, 2, 4, 8, 16, plus the device's native vector width)
with several chain counts and reports the best: a peak is what the device *can* do, so a real
kernel should never read above 100 % of it. The chain counts are given in native registers in
flight (``nacc``: 8, 12, 16 cover Zen 3's 2 FMA pipes x 4-5 cycles latency); a vector of
``r`` native registers gets ``nacc / r`` chains (rounded up). One program is built per width
(``-DWIDTH``, with the chain counts selected by ``-DNACC_MASK``). The per-width figures and the
(width, chains) pair that gave the peak are kept in :class:`ProbeResult` (:meth:`summary`).

Each figure is the best (shortest) of ``repeat`` timed launches (device time from profiling
events, after a warm-up launch whose results are checked, as are those of the last timed
launch): on a loaded machine the best launch is the closest to the peak, and short launches
(``iters`` = 128) give it more chances. Every launch has an explicit work-group size
(``local_size``). The builds and warm-ups happen before any timing; the compiler's output
(pyopencl's ``CompilerWarning``, and whatever the OpenCL compiler writes on file descriptor 2)
is kept in :attr:`ProbeResult.build_log` instead of printed.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ProbeResult", "probe"]

_SOURCE = Path(__file__).resolve().parent / "probe.cl"

#: vector widths ``probe.cl`` compiles (``-DWIDTH``)
WIDTHS = (1, 2, 4, 8, 16)
#: default register chains in flight: enough for 2 FMA pipes x 4-5 cycles latency (Zen 3), with
#: margin; at widths up to the native one they are the chain counts ``NACC`` of ``probe.cl``
NACC = (8, 12, 16)
#: most chains ``probe.cl`` has
MAX_NACC = 16

# the multiply-add chains: a <- a*b + c, every element of b and c the same
_B, _C, _SEED = 0.999, 1e-3, 0.5


@dataclass(frozen=True)
class ProbeResult:
    """What :func:`probe` measured.

    Attributes
    ----------
    peak_gflops_f32 : float
        float32 multiply-add throughput, GFLOP/s (a multiply-add counts as 2 flops): the best
        over the widths and chain counts tried.
    peak_gflops_f64 : float
        The same for float64 (``nan`` without fp64 support).
    copy_gbs : float
        Copy bandwidth, GB/s (bytes read + bytes written, 1 GB = 1e9 bytes).
    items : int
        Work-items of each peak launch.
    copy_bytes : int
        Bytes moved by one copy launch.
    peak_width_f32, peak_width_f64 : int
        Vector width of the kernel that gave the peak (0: not measured).
    peak_nacc_f32, peak_nacc_f64 : int
        Its number of accumulator chains (0: not measured).
    native_width_f32, native_width_f64 : int
        The device's ``native_vector_width_float`` / ``native_vector_width_double``.
    per_width_f32, per_width_f64 : dict of int to float
        GFLOP/s at each width tried, the best over the chain counts.
    per_width_nacc_f32, per_width_nacc_f64 : dict of int to int
        The chain count that gave each of those figures.
    nacc_tried : tuple of int
        The register chains in flight tried at every width (the ``nacc`` argument).
    local_size : int
        Work-items per work-group of every launch.
    probe_s : float
        Wall time of the whole probe, seconds (builds included).
    build_log : str
        What the compiler said (build logs, and what reached file descriptor 2 during the
        builds and first launches: another thread writing to stderr then lands here too),
        each text headed by the builds that gave it; empty when it said nothing.
    """

    peak_gflops_f32: float
    peak_gflops_f64: float
    copy_gbs: float
    items: int
    copy_bytes: int
    peak_width_f32: int = 0
    peak_nacc_f32: int = 0
    peak_width_f64: int = 0
    peak_nacc_f64: int = 0
    native_width_f32: int = 0
    native_width_f64: int = 0
    per_width_f32: dict[int, float] = field(default_factory=dict)
    per_width_f64: dict[int, float] = field(default_factory=dict)
    per_width_nacc_f32: dict[int, int] = field(default_factory=dict)
    per_width_nacc_f64: dict[int, int] = field(default_factory=dict)
    nacc_tried: tuple[int, ...] = ()
    local_size: int = 0
    probe_s: float = float("nan")
    build_log: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for JSON; the per-width dicts keep their int keys)."""
        return asdict(self)

    def summary(self) -> str:
        """The peaks with the width and chains that gave them, and the per-width figures.

        Returns
        -------
        str
            One line per precision measured, e.g. ``float32: 201.2 GFLOP/s at width 8 x 12
            chains (native 8); by width: 1: 56.0, 2: 50.8, 4: 101.8, 8: 201.2, 16: 199.9``.
        """
        lines = []
        for tag, name in (("f32", "float32"), ("f64", "float64")):
            per = getattr(self, f"per_width_{tag}")
            if not per:
                continue
            by = ", ".join(f"{w}: {g:.1f}" for w, g in sorted(per.items()))
            lines.append(
                f"{name}: {getattr(self, f'peak_gflops_{tag}'):.1f} GFLOP/s at width "
                f"{getattr(self, f'peak_width_{tag}')} x {getattr(self, f'peak_nacc_{tag}')} "
                f"chains (native {getattr(self, f'native_width_{tag}')}); by width: {by}"
            )
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# quiet builds
# --------------------------------------------------------------------------------------------
@contextlib.contextmanager
def _captured_fd2(sink: list[str]) -> Iterator[None]:
    """Send file descriptor 2 to a temporary file while active; append its text to ``sink``.

    The compiler inside the OpenCL driver writes its diagnostics ("N warnings generated.")
    straight to fd 2, past Python's ``sys.stderr``. When the body raises, the captured text goes
    back to the real fd 2 (it may explain the error) before the exception propagates.
    """
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2 to capture
        yield
        return
    ok = False
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            sys.stderr.flush()
            os.dup2(tmp.fileno(), 2)
            try:
                yield
                ok = True
            finally:
                with contextlib.suppress(Exception):
                    sys.stderr.flush()
                os.dup2(saved, 2)
        finally:
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode("utf-8", "replace")
            if text.strip():
                if ok:
                    sink.append(text)
                else:
                    with contextlib.suppress(OSError):
                        os.write(2, text.encode())


@contextlib.contextmanager
def _quiet(cl: Any, sink: list[str]) -> Iterator[None]:
    """Suppress pyopencl's ``CompilerWarning`` and capture fd 2 (see :func:`_captured_fd2`)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cl.CompilerWarning)
        with _captured_fd2(sink):
            yield


def _build(cl: Any, ctx: Any, device: Any, source: str, options: list[str],
           logs: dict[str, list[str]], what: str) -> Any:
    """Build ``source``; the build log and fd-2 output go to ``logs`` (text -> builds)."""
    sink: list[str] = []
    with _quiet(cl, sink):
        prog = cl.Program(ctx, source).build(options=options)
    with contextlib.suppress(Exception):
        sink.append(str(prog.get_build_info(device, cl.program_build_info.LOG)))
    for text in sink:
        if text.strip():
            logs.setdefault(text.strip(), []).append(what)
    return prog


def _format_logs(logs: dict[str, list[str]]) -> str:
    return "\n".join(f"[{', '.join(whats)}]\n{text}" for text, whats in logs.items())


# --------------------------------------------------------------------------------------------
# timing and checks
# --------------------------------------------------------------------------------------------
def _local_for(cl: Any, kernel: Any, device: Any, want: int) -> int:
    """``want`` bounded by the device's and the kernel's largest work-group."""
    lim = int(device.max_work_group_size)
    with contextlib.suppress(Exception):
        lim = min(lim, int(kernel.get_work_group_info(
            cl.kernel_work_group_info.WORK_GROUP_SIZE, device)))
    return max(1, min(want, lim))


def _launch(cl: Any, queue: Any, kernel: Any, n: int, local: int) -> Any:
    """Enqueue ``n`` work-items (rounded up to whole work-groups of ``local``)."""
    gsize = -(-n // local) * local
    return cl.enqueue_nd_range_kernel(queue, kernel, (gsize,), (local,))


def _time_kernel(cl: Any, queue: Any, kernel: Any, n: int, local: int, repeat: int) -> float:
    """Shortest device time (s) of ``repeat`` launches (the caller has warmed the kernel up)."""
    times = []
    for _ in range(repeat):
        queue.finish()
        ev = _launch(cl, queue, kernel, n, local)
        ev.wait()
        times.append((ev.profile.end - ev.profile.start) * 1e-9)
    return min(times)


def _expected_sum(gids: np.ndarray, iters: int, nacc: int, b: float, c: float,
                  seed: float) -> np.ndarray:
    """Host (float64) value of the peak kernel's stored sum for work-items ``gids``."""
    a0 = seed + gids.astype(np.float64)
    init = [a0 + 0.125 * k for k in range(nacc)]  # probe.cl's ACC_INIT
    # a_{i+1} = b a_i + c  =>  a_N = b^N (a_0 - c/(1-b)) + c/(1-b)
    fix = c / (1.0 - b)
    return sum(b**iters * (a - fix) + fix for a in init)


def _check_peak(cl: Any, queue: Any, buf: Any, dtype: type, width: int, iters: int, nacc: int,
                b: float, c: float, seed: float) -> None:
    """Raise if the peak kernel's results are not what ``iters`` multiply-adds give."""
    got = np.empty((16, width), dtype=dtype)
    cl.enqueue_copy(queue, got, buf, is_blocking=True)
    want = _expected_sum(np.arange(16), iters, nacc, b, c, seed)
    rel = np.abs(got.astype(np.float64) - want[:, None]) / np.abs(want[:, None])
    if not np.all(rel < 1e-3):
        raise RuntimeError(
            f"peak probe (width {width}, {nacc} chains, {np.dtype(dtype).name}) computed wrong "
            f"values (max relative error {float(rel.max()):.2e}); the GFLOP/s figure is void"
        )


def _vec(cl: Any, dtype: type, width: int, value: float) -> Any:
    """``value`` in every lane of an OpenCL ``dtype`` vector of ``width`` (a scalar for 1)."""
    if width == 1:
        return dtype(value)
    name = ("float" if dtype is np.float32 else "double") + str(width)
    return np.full(width, value, dtype=dtype).view(getattr(cl.cltypes, name))[0]


def _chains(naccs: Sequence[int], width: int, native: int) -> list[int]:
    """Chain counts at ``width`` for the register chains ``naccs`` (at least one chain each).

    A ``width`` vector spans ``ceil(width / native)`` native registers (``native`` < 1 counts
    as 1), so ``r`` registers in flight take ``ceil(r / that)`` chains of it.
    """
    regs = -(-width // max(1, native))
    return sorted({min(MAX_NACC, max(1, -(-r // regs))) for r in naccs})


def _as_tuple(value: Any, name: str, lo: int, hi: int) -> tuple[int, ...]:
    from clinterp._validate import check_int

    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence | np.ndarray):
        value = (value,)
    if len(value) == 0:
        raise ValueError(f"{name} must not be empty")
    return tuple(sorted({check_int(v, name, lo, hi) for v in value}))


# --------------------------------------------------------------------------------------------
# the probe
# --------------------------------------------------------------------------------------------
def probe(
    device: Any = None,
    *,
    items: int = 1 << 14,
    iters: int = 128,
    nacc: int | Sequence[int] = NACC,
    widths: int | Sequence[int] = WIDTHS,
    copy_bytes: int = 256 << 20,
    repeat: int = 5,
    local_size: int = 64,
) -> ProbeResult:
    """Measure the device's multiply-add peak and copy bandwidth.

    Parameters
    ----------
    device : None, int, str, pyopencl.Device, pyopencl.CommandQueue or Runtime
        As for the evaluators (:func:`clinterp.engine.get_runtime`).
    items : int
        Work-items per peak launch (at least 16; the first 16 results are checked).
    iters : int
        Multiply-adds per accumulator chain (compile-time ``ITER``); the default keeps each
        launch at a few milliseconds on a CPU.
    nacc : int or sequence of int
        Native registers in flight to try, each 1..16 (independent accumulator chains hide the
        FMA latency). At widths up to the native one each is the number of chains per
        work-item; a wider vector spans ``r = ceil(width / native)`` registers and gets
        ``ceil(nacc / r)`` chains. The best count is kept per width.
    widths : int or sequence of int
        Vector widths to try, each of 1, 2, 4, 8, 16; the device's native vector width (float
        and double separately) is always added.
    copy_bytes : int
        Size of the copied buffer in bytes, at least 16 (read once and written once per
        launch; rounded down to whole float4 elements).
    repeat : int
        Timed launches per figure (the best is taken).
    local_size : int
        Work-items per work-group (bounded by the device's and the kernel's largest); the
        global size is rounded up to whole work-groups, the extra work-items do nothing.

    Returns
    -------
    ProbeResult
        The measured figures: the peaks are the best over the widths and chain counts.
    """
    from clinterp._validate import check_int
    from clinterp.engine import get_runtime

    t_start = time.perf_counter()
    items = check_int(items, "items", 16)
    iters = check_int(iters, "iters", 1)
    naccs = _as_tuple(nacc, "nacc", 1, MAX_NACC)
    widths_t = _as_tuple(widths, "widths", 1, 16)
    bad = [w for w in widths_t if w not in WIDTHS]
    if bad:
        raise ValueError(f"widths must be among {WIDTHS}, got {bad[0]}")
    copy_bytes = check_int(copy_bytes, "copy_bytes", 16)
    repeat = check_int(repeat, "repeat", 1)
    local_size = check_int(local_size, "local_size", 1)

    import pyopencl as cl

    rt = get_runtime(device)
    ctx, queue, dev = rt.context, rt.queue, rt.device
    source = _SOURCE.read_text()
    mf = cl.mem_flags
    logs: dict[str, list[str]] = {}

    native = {"f32": int(dev.native_vector_width_float),
              "f64": int(dev.native_vector_width_double) if rt.fp64 else 0}
    kinds = [("f32", np.float32)] + ([("f64", np.float64)] if rt.fp64 else [])
    todo = {tag: sorted(set(widths_t) | ({native[tag]} if native[tag] in WIDTHS else set()))
            for tag, _ in kinds}

    # ---- build, set up and warm up every kernel before timing anything ----
    # (width, chains) pairs per precision: a vector wider than the native one spans several
    # registers, so it needs proportionally fewer chains for the same registers in flight
    plan = {tag: [(w, k) for w in todo[tag] for k in _chains(naccs, w, native[tag])]
            for tag, _ in kinds}
    runs: list[tuple[str, Any, int, int, Any, Any]] = []
    copy_prog = None
    local = local_size
    for w in sorted({w for pairs in plan.values() for w, _ in pairs}):
        mask = sum(1 << k for k in {k for pairs in plan.values() for ww, k in pairs if ww == w})
        options = [f"-DITER={iters}", f"-DNACC_MASK={mask}", f"-DWIDTH={w}"]
        if rt.fp64:
            options.append("-DHAVE_FP64=1")
        prog = _build(cl, ctx, dev, source, options, logs, f"WIDTH={w}")
        copy_prog = copy_prog or prog
        for tag, dt in kinds:
            for k in (k for ww, k in plan[tag] if ww == w):
                kern = cl.Kernel(prog, f"peak_{tag}_n{k}")
                out = cl.Buffer(ctx, mf.WRITE_ONLY, items * w * np.dtype(dt).itemsize)
                kern.set_args(np.int32(items), out, _vec(cl, dt, w, _B), _vec(cl, dt, w, _C),
                              dt(_SEED))
                local = min(local, _local_for(cl, kern, dev, local_size))
                runs.append((tag, dt, w, k, kern, out))
    assert copy_prog is not None
    sink: list[str] = []
    with _quiet(cl, sink):  # PoCL compiles each kernel for its work-group size at first launch
        for _, dt, w, k, kern, out in runs:
            _launch(cl, queue, kern, items, local).wait()
            _check_peak(cl, queue, out, dt, w, iters, k, _B, _C, _SEED)
    for text in sink:
        logs.setdefault(text.strip(), []).append("first launches")

    # ---- peaks ----
    gflops: dict[str, dict[int, float]] = {tag: {} for tag, _ in kinds}
    best_nacc: dict[str, dict[int, int]] = {tag: {} for tag, _ in kinds}
    # the timed launches go round the kernels `repeat` times: a burst of load elsewhere on the
    # machine then costs each kernel one launch, not all of one kernel's launches
    best = [float("inf")] * len(runs)
    for _ in range(repeat):
        for i, run in enumerate(runs):
            best[i] = min(best[i], _time_kernel(cl, queue, run[4], items, local, 1))
    for (tag, dt, w, k, _, out), t in zip(runs, best):
        _check_peak(cl, queue, out, dt, w, iters, k, _B, _C, _SEED)
        g = 2.0 * w * k * iters * items / t / 1e9
        if g > gflops[tag].get(w, -1.0):
            gflops[tag][w], best_nacc[tag][w] = g, k
    peak: dict[str, tuple[float, int, int]] = {}
    for tag, _ in kinds:
        w = max(gflops[tag], key=gflops[tag].__getitem__)
        peak[tag] = (gflops[tag][w], w, best_nacc[tag][w])
    nan = (float("nan"), 0, 0)

    # ---- copy bandwidth (float4 elements) ----
    n4 = copy_bytes // 16
    nbytes = 16 * n4
    src = cl.Buffer(ctx, mf.READ_ONLY, nbytes)
    dst = cl.Buffer(ctx, mf.WRITE_ONLY, nbytes)
    # a constant fill with distinct values at the start (cheaper than a host array of the size)
    head = np.arange(4 * min(n4, 1024), dtype=np.float32)
    cl.enqueue_fill_buffer(queue, src, np.float32(-1.0), 0, nbytes)
    cl.enqueue_copy(queue, src, head)
    kc = cl.Kernel(copy_prog, "copy_f4")
    kc.set_args(np.int32(n4), src, dst)
    local_c = _local_for(cl, kc, dev, local_size)
    sink = []
    with _quiet(cl, sink):
        _launch(cl, queue, kc, n4, local_c).wait()
    for text in sink:
        logs.setdefault(text.strip(), []).append("copy launch")
    tc = _time_kernel(cl, queue, kc, n4, local_c, repeat)
    check = np.empty_like(head)
    tail = np.empty(4, dtype=np.float32)
    cl.enqueue_copy(queue, check, dst)
    cl.enqueue_copy(queue, tail, dst, src_offset=nbytes - 16, is_blocking=True)
    if not (np.array_equal(check, head) and (n4 <= 1024 or np.all(tail == -1.0))):
        raise RuntimeError("copy probe produced wrong data; the bandwidth figure is void")
    copy_gbs = 2.0 * nbytes / tc / 1e9

    p32, p64 = peak["f32"], peak.get("f64", nan)
    return ProbeResult(
        peak_gflops_f32=p32[0], peak_gflops_f64=p64[0], copy_gbs=copy_gbs, items=items,
        copy_bytes=2 * nbytes,
        peak_width_f32=p32[1], peak_nacc_f32=p32[2], peak_width_f64=p64[1],
        peak_nacc_f64=p64[2], native_width_f32=native["f32"], native_width_f64=native["f64"],
        per_width_f32=gflops["f32"], per_width_f64=gflops.get("f64", {}),
        per_width_nacc_f32=best_nacc["f32"], per_width_nacc_f64=best_nacc.get("f64", {}),
        nacc_tried=naccs, local_size=local, probe_s=time.perf_counter() - t_start,
        build_log=_format_logs(logs),
    )
