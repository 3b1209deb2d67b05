"""The OpenCL engine: device discovery and selection, program builds, the shared launcher."""

from __future__ import annotations

import numpy as np
import pyopencl as cl
import pytest

from clinterp import engine
from clinterp.errors import DeviceCapabilityError, KernelBuildError, NoOpenCLError

pytestmark = pytest.mark.kernel


def test_devices_lists_a_cpu_device():
    devs = engine.devices()
    assert devs, "PoCL should provide at least one device"
    assert [d.index for d in devs] == list(range(len(devs)))
    info = devs[0]
    assert info.name and info.platform and info.max_alloc_bytes > 0
    assert str(info).startswith("[0] ")


def test_no_platform_gives_install_hint(monkeypatch):
    def boom():
        raise cl.LogicError("clGetPlatformIDs failed: PLATFORM_NOT_FOUND_KHR")

    monkeypatch.setattr(cl, "get_platforms", boom)
    with pytest.raises(NoOpenCLError, match=r"pip install 'clinterp\[pocl\]'"):
        engine.devices()


def test_default_device_honours_environment(monkeypatch):
    monkeypatch.setenv("CLINTERP_DEVICE", "0")
    assert engine.get_runtime().device.int_ptr == engine._all_devices()[0].int_ptr
    name = engine.devices()[0].name
    monkeypatch.setenv("CLINTERP_DEVICE", name[:8].lower())
    assert engine.get_runtime().device.name.strip() == name
    monkeypatch.setenv("CLINTERP_DEVICE", "no-such-device-xyz")
    with pytest.raises(NoOpenCLError, match="no OpenCL device matches 'no-such-device-xyz'"):
        engine.get_runtime()
    monkeypatch.setenv("CLINTERP_DEVICE", "99")
    with pytest.raises(NoOpenCLError, match="device index 99 out of range"):
        engine.get_runtime()


def test_get_runtime_accepts_every_device_form():
    rt = engine.get_runtime(0)
    assert engine.get_runtime(rt) is rt
    assert engine.get_runtime(rt.device) is rt
    assert engine.get_runtime(np.int64(0)) is rt
    q = cl.CommandQueue(rt.context, rt.device)
    rq = engine.get_runtime(q)
    assert rq.queue is q and rq.context == rt.context
    with pytest.raises(TypeError, match="device must be None, an index"):
        engine.get_runtime(1.5)
    with pytest.raises(TypeError, match="device must be"):
        engine.get_runtime(True)


def test_program_is_built_once_and_cached():
    rt = engine.get_runtime()
    p1 = rt.program("engine", np.float32, {"D_IN": 2, "D_OUT": 1})
    p2 = rt.program("engine", np.float32, {"D_OUT": 1, "D_IN": 2})
    p3 = rt.program("engine", np.float64, {"D_IN": 2, "D_OUT": 1})
    assert p1 is p2 and p1 is not p3


def test_compile_time_constants_are_validated():
    rt = engine.get_runtime()
    with pytest.raises(TypeError, match="D_IN must be an integer"):
        rt.program("engine", np.float32, {"D_IN": "3 -DEVIL=1"})
    with pytest.raises(ValueError, match="invalid compile-time constant name"):
        rt.program("engine", np.float32, {"D-IN": 3})


def test_float64_on_device_without_fp64_is_refused_before_build(monkeypatch):
    rt = engine.Runtime(engine.get_runtime().device)
    rt.fp64 = False
    monkeypatch.setattr(engine, "kernel_source", lambda name: pytest.fail("built anyway"))
    with pytest.raises(DeviceCapabilityError, match="cl_khr_fp64") as info:
        rt.program("engine", np.float64)
    assert info.value.capability == "cl_khr_fp64"


def test_build_failure_carries_log_and_options(monkeypatch):
    rt = engine.Runtime(engine.get_runtime().device)
    monkeypatch.setattr(engine, "kernel_source", lambda name: "kernel void f( { syntax error")
    with pytest.raises(KernelBuildError) as info:
        rt.program("broken", np.float32, {"K": 3})
    err = info.value
    assert err.source_name == "broken.cl"
    assert "-DK=3" in err.options and "-DREAL_IS_DOUBLE=0" in err.options
    assert "error" in err.log.lower()


def test_missing_kernel_file():
    with pytest.raises(FileNotFoundError, match="no kernel file"):
        engine.kernel_source("does_not_exist")


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["f32", "f64"])
def test_every_kernel_file_builds_through_the_loader(dtype):
    rt = engine.get_runtime()
    files = sorted(p.stem for p in engine.kernel_dir().glob("*.cl"))
    assert {"engine", "bspline", "bezier", "tensor", "grid", "barycentric"} <= set(files)
    for name in files:
        prog = rt.program(name, dtype)  # every file has defaults for its constants
        assert prog.get_info(cl.program_info.NUM_KERNELS) >= 1, name


def _affine(x, a, b):
    return x @ a.T + b


@pytest.mark.parametrize("zero_copy", [True, False], ids=["zero-copy", "copy"])
@pytest.mark.parametrize("ppi", [1, 4])
@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["f32", "f64"])
@pytest.mark.parametrize("n", [0, 1, 99, 100, 101, 257])
def test_launch_chunks_give_identical_results(n, dtype, ppi, zero_copy):
    rt = engine.Runtime(engine.get_runtime().device)
    rt.zero_copy = zero_copy
    rng = np.random.default_rng(n)
    x = rng.standard_normal((n, 3)).astype(dtype)
    a = rng.standard_normal((2, 3)).astype(dtype)
    b = rng.standard_normal(2).astype(dtype)
    prog = rt.program("engine", dtype, {"D_IN": 3, "D_OUT": 2, "PPI": ppi})
    stats: dict = {}
    (whole,) = engine.launch(
        rt, prog, "affine_rows", n=n, inputs=[x], outputs=[((2,), dtype)], consts=[a, b],
        points_per_item=ppi, stats=stats,
    )
    assert whole.shape == (n, 2) and whole.dtype == dtype
    assert stats["chunks"] == (1 if n else 0)
    (chunked,) = engine.launch(
        rt, prog, "affine_rows", n=n, inputs=[x], outputs=[((2,), dtype)], consts=[a, b],
        points_per_item=ppi, chunk=100, stats=stats,
    )
    assert stats["chunks"] == -(-n // 100)
    if n:
        assert stats["kernel_s"] > 0
    np.testing.assert_array_equal(whole, chunked)
    ref = _affine(x.astype(np.float64), a.astype(np.float64), b.astype(np.float64))
    tol = 1e-5 if dtype == np.float32 else 1e-13
    np.testing.assert_allclose(whole, ref, rtol=tol, atol=tol)


def test_launch_normalises_layouts():
    rt = engine.get_runtime()
    prog = rt.program("engine", np.float64, {"D_IN": 3, "D_OUT": 3})
    base = np.arange(60.0).reshape(20, 3)
    a, b = np.eye(3), np.zeros(3)
    for x in (base, np.asfortranarray(base), np.arange(120.0).reshape(20, 6)[:, ::2]):
        (y,) = engine.launch(
            rt, prog, "affine_rows", n=20, inputs=[x], outputs=[((3,), np.float64)],
            consts=[a, b],
        )
        np.testing.assert_array_equal(y, x)


def test_launch_checks_input_length():
    rt = engine.get_runtime()
    prog = rt.program("engine", np.float64)
    msg = r"launch input 0 has shape \(4, 3\), expected \(5, \.\.\.\)"
    with pytest.raises(ValueError, match=msg):
        engine.launch(rt, prog, "affine_rows", n=5, inputs=[np.zeros((4, 3))],
                      outputs=[((3,), np.float64)], consts=[np.eye(3), np.zeros(3)])


def test_default_chunk_bounded_by_max_allocation(monkeypatch):
    rt = engine.Runtime(engine.get_runtime().device)
    rt.zero_copy = False
    assert engine.default_chunk(rt, 24) == min(engine.DEFAULT_CHUNK, rt.max_alloc // 24)
    assert engine.default_chunk(rt, rt.max_alloc) == 1
    rt.zero_copy = True  # one launch per largest allocation
    assert engine.default_chunk(rt, 24) == min(2**31 - 1, rt.max_alloc // 24)
    monkeypatch.setenv("CLINTERP_CHUNK", "1000")
    assert engine.default_chunk(rt, 24) == 1000


def _addr(a):
    return a.__array_interface__["data"][0]


def test_output_pool_reuses_only_unreferenced_blocks():
    pool = engine.OutputPool(limit=1 << 30, min_bytes=1024)
    a = pool.empty((1000, 3), np.float32)
    first = _addr(a)
    b = pool.empty((1000, 3), np.float32)
    assert _addr(b) != first  # a is alive
    view = a[::2]
    del a
    c = pool.empty((1000, 3), np.float32)
    assert _addr(c) != first  # a view of it is alive
    del view
    d = pool.empty((1000, 3), np.float64)
    assert _addr(d) != first  # another size
    e = pool.empty((1000, 3), np.float32)
    assert _addr(e) == first and e.shape == (1000, 3) and e.dtype == np.float32
    mv = memoryview(e)
    del e
    assert _addr(pool.empty((1000, 3), np.float32)) != first  # the memoryview keeps it
    del mv
    small = pool.empty((10,), np.float64)  # below min_bytes: plain numpy
    assert small.flags.owndata


def test_output_pool_limit_and_release():
    pool = engine.OutputPool(limit=30_000, min_bytes=1024)
    arrays = [pool.empty((1000, 3), np.float32) for _ in range(5)]  # 12 kB each
    assert pool.pooled_bytes == 0
    assert pool.held_bytes == 24_000  # the limit counts blocks in use: 3 of 5 are not pooled
    assert sum(a.flags.owndata for a in arrays) == 3
    del arrays
    assert pool.pooled_bytes == 24_000
    kept = pool.empty((2000, 3), np.float32)  # 24 kB: free blocks trimmed to 30 kB - 24 kB first
    assert pool.pooled_bytes <= 6_000 and kept.size == 6000 and pool.held_bytes <= 30_000
    assert pool.empty((4000, 3), np.float32).flags.owndata  # above the limit: not pooled
    pool.release()
    assert pool.pooled_bytes == 0
    off = engine.OutputPool(limit=0, min_bytes=1024)
    assert off.empty((1000, 3), np.float32).flags.owndata


def test_launch_results_never_share_memory_while_alive():
    rt = engine.get_runtime()
    prog = rt.program("engine", np.float64, {"D_IN": 3, "D_OUT": 3})
    x = np.random.default_rng(1).standard_normal((200_000, 3))
    args = dict(n=len(x), outputs=[((3,), np.float64)], consts=[np.eye(3), np.zeros(3)])
    (y1,) = engine.launch(rt, prog, "affine_rows", inputs=[x], **args)
    (y2,) = engine.launch(rt, prog, "affine_rows", inputs=[2 * x], **args)
    assert not np.shares_memory(y1, y2)
    np.testing.assert_array_equal(y1, x)
    np.testing.assert_array_equal(y2, 2 * x)


def test_kernel_objects_are_cached_per_thread():
    import threading

    rt = engine.get_runtime()
    prog = rt.program("engine", np.float32)
    k1 = rt.kernel(prog, "affine_rows")
    assert rt.kernel(prog, "affine_rows") is k1
    other: list = []
    th = threading.Thread(target=lambda: other.append(rt.kernel(prog, "affine_rows")))
    th.start()
    th.join()
    assert other[0] is not k1
