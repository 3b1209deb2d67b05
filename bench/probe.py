"""Device probes: multiply-add peak (float32, float64) and copy bandwidth.

The peak kernels (``bench/probe.cl``) run ``NACC`` independent chains of ``a*b + c`` on
``float16``/``double8`` vectors per work-item; the copy kernel streams ``float4`` elements. Each
figure is the median over ``repeat`` timed launches (device time from profiling events, after a
warm-up launch); the builds happen before any timing.
"""

from __future__ import annotations

import statistics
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
    """Median device time (s) of ``repeat`` launches, after one untimed warm-up."""
    cl.enqueue_nd_range_kernel(queue, kernel, (gsize,), None).wait()
    times = []
    for _ in range(repeat):
        queue.finish()
        ev = cl.enqueue_nd_range_kernel(queue, kernel, (gsize,), None)
        ev.wait()
        times.append((ev.profile.end - ev.profile.start) * 1e-9)
    return statistics.median(times)


def probe(
    device: Any = None,
    *,
    items: int = 1 << 14,
    iters: int = 512,
    nacc: int = 8,
    copy_mib: int = 256,
    repeat: int = 5,
) -> ProbeResult:
    """Measure the device's multiply-add peak and copy bandwidth.

    Parameters
    ----------
    device : None, int, str, pyopencl.Device, pyopencl.CommandQueue or Runtime
        As for the evaluators (:func:`clinterp.engine.get_runtime`).
    items : int
        Work-items per peak launch.
    iters : int
        Multiply-adds per accumulator chain (compile-time ``ITER``).
    nacc : int
        Independent accumulator chains per work-item, 1..8 (hides FMA latency).
    copy_mib : int
        Size of the copied buffer in MiB (read once and written once per launch).
    repeat : int
        Timed launches per figure (median taken).

    Returns
    -------
    ProbeResult
        The measured figures.
    """
    from clinterp._validate import check_int
    from clinterp.engine import get_runtime

    items = check_int(items, "items", 1)
    iters = check_int(iters, "iters", 1)
    nacc = check_int(nacc, "nacc", 1)
    if nacc > 8:
        raise ValueError(f"nacc must be in 1..8, got {nacc}")
    copy_mib = check_int(copy_mib, "copy_mib", 1)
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
    peak32 = 2.0 * 16 * nacc * iters * items / t32 / 1e9

    peak64 = float("nan")
    if rt.fp64:
        out64 = cl.Buffer(ctx, mf.WRITE_ONLY, items * 8 * 8)
        k64 = cl.Kernel(prog, "peak_f64")
        b8 = np.full(8, 0.999, dtype=np.float64).view(cl.cltypes.double8)[0]
        c8 = np.full(8, 1e-3, dtype=np.float64).view(cl.cltypes.double8)[0]
        k64.set_args(np.int32(items), out64, b8, c8, np.float64(0.5))
        t64 = _time_kernel(cl, queue, k64, items, repeat)
        peak64 = 2.0 * 8 * nacc * iters * items / t64 / 1e9

    # copy bandwidth (float4 elements)
    n4 = copy_mib * (1 << 20) // 16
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
