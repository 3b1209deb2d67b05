"""Device probes: multiply-add peak (float32, float64) and copy bandwidth.

The peak kernels (``bench/probe.cl``) run ``NACC`` independent chains of ``a*b + c`` on
``float16``/``double8`` vectors per work-item; the copy kernel streams ``float4`` elements. Each
figure is the best (shortest) of ``repeat`` timed launches (device time from profiling events,
after a warm-up launch): a peak is what the device *can* do, and on a loaded machine the best
launch is the closest to it. The builds happen before any timing.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ProbeResult", "probe"]

_SOURCE = Path(__file__).resolve().parent / "probe.cl"


@dataclass(frozen=True)
class ProbeResult:
    """What :func:`probe` measured.

    Attributes
    ----------
    peak_gflops_f32 : float
        float32 multiply-add throughput, GFLOP/s (a multiply-add counts as 2 flops).
    peak_gflops_f64 : float
        float64 multiply-add throughput, GFLOP/s (``nan`` without fp64 support).
    copy_gbs : float
        Copy bandwidth, GB/s (bytes read + bytes written, 1 GB = 1e9 bytes).
    items : int
        Work-items of each peak launch.
    copy_bytes : int
        Bytes moved by one copy launch.
    """

    peak_gflops_f32: float
    peak_gflops_f64: float
    copy_gbs: float
    items: int
    copy_bytes: int

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for JSON)."""
        return asdict(self)


def _time_kernel(cl: Any, queue: Any, kernel: Any, gsize: int, repeat: int) -> float:
    """Shortest device time (s) of ``repeat`` launches, after one untimed warm-up."""
    cl.enqueue_nd_range_kernel(queue, kernel, (gsize,), None).wait()
    times = []
    for _ in range(repeat):
        queue.finish()
        ev = cl.enqueue_nd_range_kernel(queue, kernel, (gsize,), None)
        ev.wait()
        times.append((ev.profile.end - ev.profile.start) * 1e-9)
    return min(times)


def _expected_sum(gids: np.ndarray, iters: int, nacc: int, b: float, c: float,
                  seed: float) -> np.ndarray:
    """Host (float64) value of the peak kernel's stored sum for work-items ``gids``."""
    a0 = seed + gids.astype(np.float64)
    a1 = a0 + b
    init = [a0, a1, a0 - b, a0 * b, a0 + c, a0 - c, a0 * c, a1 + c][:nacc]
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
            f"peak probe computed wrong values (max relative error {float(rel.max()):.2e}); "
            "the GFLOP/s figure is void"
        )


def probe(
    device: Any = None,
    *,
    items: int = 1 << 14,
    iters: int = 512,
    nacc: int = 8,
    copy_bytes: int = 256 << 20,
    repeat: int = 5,
) -> ProbeResult:
    """Measure the device's multiply-add peak and copy bandwidth.

    Parameters
    ----------
    device : None, int, str, pyopencl.Device, pyopencl.CommandQueue or Runtime
        As for the evaluators (:func:`clinterp.engine.get_runtime`).
    items : int
        Work-items per peak launch (at least 16; the first 16 results are checked).
    iters : int
        Multiply-adds per accumulator chain (compile-time ``ITER``).
    nacc : int
        Independent accumulator chains per work-item, 1..8 (hides FMA latency).
    copy_bytes : int
        Size of the copied buffer in bytes, at least 16 (read once and written once per
        launch; rounded down to whole float4 elements).
    repeat : int
        Timed launches per figure (the best is taken).

    Returns
    -------
    ProbeResult
        The measured figures.
    """
    from clinterp._validate import check_int
    from clinterp.engine import get_runtime

    items = check_int(items, "items", 16)
    iters = check_int(iters, "iters", 1)
    nacc = check_int(nacc, "nacc", 1, 8)
    copy_bytes = check_int(copy_bytes, "copy_bytes", 16)
    repeat = check_int(repeat, "repeat", 1)

    import pyopencl as cl

    rt = get_runtime(device)
    ctx, queue = rt.context, rt.queue
    options = [f"-DITER={iters}", f"-DNACC={nacc}"]
    if rt.fp64:
        options.append("-DHAVE_FP64=1")
    prog = cl.Program(ctx, _SOURCE.read_text()).build(options=options)
    mf = cl.mem_flags

    # float32 peak
    out32 = cl.Buffer(ctx, mf.WRITE_ONLY, items * 16 * 4)
    k32 = cl.Kernel(prog, "peak_f32")
    b16 = np.full(16, 0.999, dtype=np.float32).view(cl.cltypes.float16)[0]
    c16 = np.full(16, 1e-3, dtype=np.float32).view(cl.cltypes.float16)[0]
    k32.set_args(np.int32(items), out32, b16, c16, np.float32(0.5))
    t32 = _time_kernel(cl, queue, k32, items, repeat)
    _check_peak(cl, queue, out32, np.float32, 16, iters, nacc, 0.999, 1e-3, 0.5)
    peak32 = 2.0 * 16 * nacc * iters * items / t32 / 1e9

    peak64 = float("nan")
    if rt.fp64:
        out64 = cl.Buffer(ctx, mf.WRITE_ONLY, items * 8 * 8)
        k64 = cl.Kernel(prog, "peak_f64")
        b8 = np.full(8, 0.999, dtype=np.float64).view(cl.cltypes.double8)[0]
        c8 = np.full(8, 1e-3, dtype=np.float64).view(cl.cltypes.double8)[0]
        k64.set_args(np.int32(items), out64, b8, c8, np.float64(0.5))
        t64 = _time_kernel(cl, queue, k64, items, repeat)
        _check_peak(cl, queue, out64, np.float64, 8, iters, nacc, 0.999, 1e-3, 0.5)
        peak64 = 2.0 * 8 * nacc * iters * items / t64 / 1e9

    # copy bandwidth (float4 elements)
    n4 = copy_bytes // 16
    host = np.arange(4 * n4, dtype=np.float32)
    src = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=host)
    dst = cl.Buffer(ctx, mf.WRITE_ONLY, host.nbytes)
    kc = cl.Kernel(prog, "copy_f4")
    kc.set_args(np.int32(n4), src, dst)
    tc = _time_kernel(cl, queue, kc, n4, repeat)
    check = np.empty(4 * min(n4, 1024), dtype=np.float32)
    cl.enqueue_copy(queue, check, dst, is_blocking=True)
    if not np.array_equal(check, host[: check.size]):
        raise RuntimeError("copy probe produced wrong data; the bandwidth figure is void")
    copy_gbs = 2.0 * host.nbytes / tc / 1e9
    return ProbeResult(peak32, peak64, copy_gbs, items, 2 * host.nbytes)
