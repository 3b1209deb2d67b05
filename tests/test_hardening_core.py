"""Hardening of the core (issue 12): inputs that crashed, exhausted memory or were silently
ignored.

- B-spline value shapes of thousands of components (the value count sized a private array of
  the kernel: SIGSEGV at 8192, a PoCL abort at 20000), run in a subprocess so a crash is a
  failure of this test, not of pytest;
- model files whose members lie about their contents (a header that is no npy array, absurd
  declared shapes, a small file that decompresses to hundreds of MB): checked before their
  data is read;
- saved models honour the umask;
- bad ``CLINTERP_CHUNK`` / ``CLINTERP_POOL_BYTES`` / ``CLINTERP_DEVICE`` settings are errors
  that name the variable and the value;
- ``CLINTERP_POOL_BYTES`` bounds what the output pool holds.
"""

from __future__ import annotations

import io
import json
import os
import struct
import subprocess
import sys
import textwrap
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

import clinterp
from clinterp import engine
from clinterp.errors import ModelFileError, NoOpenCLError

REPO = Path(__file__).resolve().parents[1]
SMALL = os.environ.get("CLINTERP_TEST_SMALL", "") == "1"

# --------------------------------------------------------------------------------------------
# 1. large B-spline value shapes
# --------------------------------------------------------------------------------------------

_LARGE_VALUES = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    import clinterp
    from clinterp import engine

    rt = engine.get_runtime()
    rng = np.random.default_rng(12)
    cases = [((12, 8192), 3, np.float32, "lanes"), ((12, 8192), 3, np.float32, "scalar"),
             ((12, 20000), 3, np.float64, "lanes"), ((12, 20000), 3, np.float64, "scalar"),
             ((12, 8192), 8, np.float32, "lanes"), ((3, 2, 5000), 0, np.float64, "lanes")]
    small = sys.argv[1] == "1"  # under Oclgrind: fewer points and cases
    for shape, k, dt, variant in (cases[::3] if small else cases):
        n = shape[0]
        t = np.r_[[0.0] * k, np.linspace(0.0, 1.0, n - k + 1), [1.0] * k]
        c = rng.standard_normal(shape).astype(dt)
        # a partial lane block, the ends
        x = np.r_[rng.random(5 if small else 61), 0.0, 1.0, 1.5].astype(dt)
        s = clinterp.BSpline(t, c, k, extrapolate=False)
        t0 = time.perf_counter()
        y = s(x, device=rt.with_variant(variant))
        dt_s = time.perf_counter() - t0
        ref = s(x, backend="numpy")
        assert y.shape == x.shape + shape[1:] and y.dtype == dt, (y.shape, y.dtype)
        assert np.isnan(y[-1]).all() and not np.isnan(y[:-1]).any()
        scale = np.abs(c).max()
        err = np.abs(y[:-1] - ref[:-1]).max() / scale
        tol = 30 * np.finfo(dt).eps
        assert err <= tol, (shape, k, dt, variant, err)
        print(f"{shape} k={k} {np.dtype(dt).name} {variant}: {dt_s:.2f} s, err {err:.1e}",
              flush=True)
    """
)


@pytest.mark.kernel
def test_bspline_large_value_shapes_in_a_subprocess():
    env = dict(os.environ, POCL_KERNEL_CACHE="0")  # measure the compile, not the cache
    env.pop("CLINTERP_VARIANT", None)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _LARGE_VALUES, str(int(SMALL))],
                       capture_output=True, text=True, timeout=300, env=env, cwd=REPO)
    wall = time.perf_counter() - t0
    assert r.returncode == 0, (f"exit {r.returncode}\n{r.stdout}\n{r.stderr[-3000:]}")
    times = [float(line.split(": ")[1].split(" s")[0]) for line in r.stdout.splitlines()]
    assert len(times) == (2 if SMALL else 6), r.stdout
    if SMALL:  # Oclgrind interprets the kernels: no timing
        return
    # bounded compile: every program is a few seconds at most (4096 values took 36 s before)
    assert max(times) < 15, r.stdout
    assert wall < 120, r.stdout


@pytest.mark.kernel
@pytest.mark.parametrize("variant", ["lanes", "scalar"])
@pytest.mark.parametrize("dim", [16, 17])
def test_bspline_value_loop_around_the_unroll_limit(variant, dim, dtype):
    rng = np.random.default_rng(dim)
    k = 3
    t = np.r_[[0.0] * (k + 1), np.sort(rng.random(8)), [1.0] * (k + 1)]
    c = rng.standard_normal((12, dim)).astype(dtype)
    x = np.r_[rng.random(37), -0.25, 1.25].astype(dtype)
    rt = engine.get_runtime().with_variant(variant)
    s = clinterp.BSpline(t, c, k)
    for extrapolate in (True, False):
        for nu in (0, 1):
            y = s(x, nu=nu, extrapolate=extrapolate, device=rt)
            ref = s(x, nu=nu, extrapolate=extrapolate, backend="numpy")
            assert y.shape == (x.size, dim)
            inside = (x >= 0) & (x <= 1)
            np.testing.assert_array_equal(np.isnan(y), np.isnan(ref))
            scale = np.abs(ref[inside]).max()
            np.testing.assert_allclose(y[inside], ref[inside], rtol=0,
                                       atol=60 * np.finfo(dtype).eps * scale)


def test_bspline_value_size_limit_is_checked_before_any_build(monkeypatch):
    from clinterp import bspline

    built = []
    monkeypatch.setattr(engine.Runtime, "program", lambda *a, **k: built.append(a))
    monkeypatch.setattr(bspline, "_INT_MAX", 1000)
    t = np.r_[[0.0] * 4, [1.0] * 4]
    x = np.linspace(0, 1, 5)
    with pytest.raises(ValueError, match=r"at most 1000 coefficient numbers .* got value size "
                       r"300 and 1200 numbers \(c has shape \(4, 300\)\); use backend='numpy'"):
        bspline.bspline_evaluate_cl(t, np.ones((4, 300)), 3, x)
    monkeypatch.setattr(bspline, "MAX_KERNEL_VALUE_SIZE", 50)
    with pytest.raises(ValueError, match=r"value sizes up to 50 .* got value size 60"):
        clinterp.BSpline(t, np.ones((4, 3, 20)), 3)(x)
    assert not built
    assert bspline.MAX_KERNEL_VALUE_SIZE * 16 <= 2**31 - 1


#: stated upper limits of the compile-time constants that size private arrays in each kernel
#: (audit of kernels/*.cl; constants not listed size none: bspline DIM, bezier DIM above 8,
#: grid V, barycentric V are strides and loop bounds)
def _array_limits():
    from clinterp import barycentric, bezier, tensor
    from clinterp.reference.bspline import MAX_DEGREE

    deg = {f"{p}{a}": tensor.MAX_KERNEL_DEGREE for p in ("D", "BK") for a in range(4)}
    return {
        "bspline": {"K": MAX_DEGREE, "PPI": 16},
        "bezier": {"N": bezier.MAX_KERNEL_DEGREE, "VW": 16},
        "tensor": {"NV": tensor.MAX_KERNEL_VALUES, "NDIM": tensor.MAX_KERNEL_NDIM,
                   "LANES": 16, **deg},
        "grid": {"N": 4, "BSTEPS": 31},
        "barycentric": {"D": barycentric.MAX_KERNEL_DIM},
    }


@pytest.mark.kernel
def test_every_array_sizing_constant_is_within_a_stated_limit(monkeypatch):
    """Extreme but valid inputs build programs whose array-sizing constants stay within the
    stated limits; inputs beyond a limit are refused before any build."""
    from clinterp import barycentric, bezier, tensor

    limits = _array_limits()
    seen: list[tuple[str, dict]] = []
    real = engine.Runtime.program

    def spy(self, source, dtype, defines=None):
        seen.append((source, dict(defines or {})))
        return real(self, source, dtype, defines)

    monkeypatch.setattr(engine.Runtime, "program", spy)
    rng = np.random.default_rng(3)
    m = 2 if SMALL else 7  # points (Oclgrind interprets the kernels)
    x1 = rng.random(m)
    x2 = rng.random((m, 2))
    big = 40 if SMALL else 3000  # values per point
    clinterp.Bezier(rng.random((bezier.MAX_KERNEL_DEGREE + 1, 2)))(x1)
    clinterp.Bezier(rng.random((4, big)))(x1)
    clinterp.TensorBernstein(rng.random((4, 4, big)), lo=[0, 0], hi=[1, 1])(x2)
    clinterp.TensorBernstein(rng.random((21, 3, 2)), lo=[0, 0], hi=[1, 1]).jacobian(x2)
    t = np.r_[[0.0] * 4, 0.5, [1.0] * 4]
    clinterp.TensorBSpline([t, t], rng.random((5, 5, big)), 3)(x2)
    clinterp.GridInterpolator([np.linspace(0, 1, 3)] * 4, rng.random((3, 3, 3, 3, big)))(
        rng.random((m, 4)))
    clinterp.barycentric_interpolate(np.vstack([np.zeros(32), np.eye(32)]),
                                     rng.random((33, big)), rng.random((m, 32)) / 40)
    clinterp.BSpline(np.r_[[0.0] * 26, [1.0] * 26], rng.random((26, 2)), 25)(x1)
    clinterp.BSpline(np.r_[[0.0] * 4, [1.0] * 4], rng.random((4, big)), 3)(x1)
    assert {s for s, _ in seen} >= set(limits)
    for source, defines in seen:
        for name, value in defines.items():
            lim = limits.get(source, {}).get(name)
            if lim is not None:
                assert value <= lim, (source, name, value, lim)
    seen.clear()
    too_far = [
        lambda: clinterp.Bezier(rng.random((bezier.MAX_KERNEL_DEGREE + 2, 2)))(x1),
        lambda: clinterp.TensorBernstein(rng.random((22, 2, 1)), lo=[0, 0], hi=[1, 1])(x2),
        lambda: clinterp.TensorBernstein(rng.random((2,) * 5 + (1,)), lo=[0] * 5,
                                         hi=[1] * 5)(rng.random((3, 5))),
        lambda: clinterp.TensorBSpline([np.r_[[0.0] * 23, [1.0] * 23]] * 2,
                                       rng.random((22, 22, 1)), 21)(x2),
        lambda: clinterp.GridInterpolator([np.linspace(0, 1, 2)] * 5,
                                          rng.random((2,) * 5))(rng.random((3, 5))),
        lambda: clinterp.barycentric_coordinates(np.vstack([np.zeros(33), np.eye(33)]),
                                                 rng.random((3, 33)) / 40),
        lambda: clinterp.BSpline(np.r_[[0.0] * 27, [1.0] * 27], rng.random((27, 2)), 26)(x1),
    ]
    for f in too_far:
        with pytest.raises(ValueError):
            f()
    assert not seen, seen
    assert tensor.MAX_KERNEL_VALUES == 16 and barycentric.MAX_KERNEL_DIM == 32


# --------------------------------------------------------------------------------------------
# 2. model files that lie about their members
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def model_bytes():
    rng = np.random.default_rng(5)
    m = rng.uniform(-1, 1, (400, 3))
    t = m + 0.01 * np.sin(m)
    return clinterp.fit_distortion(m, t, 2).to_bytes()


def _members(raw: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(raw)) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _header(raw: bytes) -> dict:
    with np.load(io.BytesIO(raw), allow_pickle=False) as z:
        return json.loads(str(z["header"]))


def _zip(members: dict[str, bytes], compress: int = zipfile.ZIP_STORED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compress) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


def _npy(header: dict, data: bytes = b"") -> bytes:
    """An npy v1.0 member with the given header dict (any declared shape) and data."""
    text = repr(header).encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    text += b" " * pad + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text + data


def _header_member(header: dict) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.array(json.dumps(header)))
    return buf.getvalue()


def _load_fails(raw: bytes, tmp_path: Path, match: str) -> ModelFileError:
    p = tmp_path / "evil.npz"
    p.write_bytes(raw)
    with pytest.raises(ModelFileError, match=match) as ei:
        clinterp.load_model(p)
    assert ei.value.path == str(p)
    with pytest.raises(ModelFileError, match=match):
        clinterp.load_model(raw)
    return ei.value


def test_model_loads_from_file_and_bytes(model_bytes, tmp_path):
    p = tmp_path / "m.npz"
    p.write_bytes(model_bytes)
    a, b = clinterp.load_model(p), clinterp.load_model(model_bytes)
    assert np.array_equal(a.coefficients, b.coefficients)
    # a deflate-compressed archive (np.savez_compressed) is a valid model too
    comp = _zip(_members(model_bytes), zipfile.ZIP_DEFLATED)
    assert np.array_equal(clinterp.load_model(comp).coefficients, a.coefficients)
    # a Fortran-ordered coefficient array gives the same model
    mem = _members(model_bytes)
    buf = io.BytesIO()
    np.save(buf, np.asfortranarray(a.coefficients))
    mem["coefficients.npy"] = buf.getvalue()
    assert np.array_equal(clinterp.load_model(_zip(mem)).coefficients, a.coefficients)


@pytest.mark.parametrize("name,payload", [
    ("header.npy", b"this is not an npy array at all"),
    ("header.npy", b""),
    ("header", b'{"format": "clinterp-distortion-model"}'),
])
def test_header_member_that_is_not_an_npy_array(model_bytes, tmp_path, name, payload):
    mem = _members(model_bytes)
    del mem["header.npy"]
    mem[name] = payload
    _load_fails(_zip(mem), tmp_path, r"'header'.*not an npy array|not a clinterp model")


def test_header_member_declaring_a_huge_string(model_bytes, tmp_path):
    mem = _members(model_bytes)
    mem["header.npy"] = _npy({"descr": "<U100000000", "fortran_order": False, "shape": ()})
    _load_fails(_zip(mem), tmp_path, r"header.*(too large|limit)")


def test_coefficients_declaring_an_absurd_shape(model_bytes, tmp_path):
    mem = _members(model_bytes)
    shape = (10**6, 10**6, 10**6, 3)
    mem["coefficients.npy"] = _npy({"descr": "<f8", "fortran_order": False, "shape": shape},
                                   b"\0" * 64)
    _load_fails(_zip(mem), tmp_path, r"coefficients have shape \(1000000, 1000000, 1000000, 3\), "
                r"header says \[3, 3, 3, 3\]")
    # the JSON header says the same absurd shape: above the stated limit
    h = _header(model_bytes)
    h["coefficient_shape"] = list(shape)
    mem["header.npy"] = _header_member(h)
    _load_fails(_zip(mem), tmp_path, r"coefficient_shape .* exceeds|at most")
    # a declared dtype other than float64, before anything is read
    mem = _members(model_bytes)
    mem["coefficients.npy"] = _npy({"descr": "|O", "fortran_order": False, "shape": (3, 3, 3, 3)})
    _load_fails(_zip(mem), tmp_path, r"coefficients must be float64, got object")


def _zip_bomb(members: dict[str, bytes], name: str, prefix: bytes, size: int) -> bytes:
    """A zip of ``members`` plus ``name``: ``prefix`` followed by zeros up to ``size`` bytes,
    deflated (honest sizes and CRC: only the size can tell)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for n, data in members.items():
            zf.writestr(n, data)
        with zf.open(name, "w") as fh:
            fh.write(prefix)
            block = b"\0" * (1 << 20)
            left = size - len(prefix)
            while left > 0:
                fh.write(block[: min(left, len(block))])
                left -= len(block)
    return buf.getvalue()


@pytest.fixture(scope="module")
def bombs(model_bytes):
    """Two models of well under 1 MB whose coefficients decompress to 256 MB."""
    size = 256 << 20
    mem = _members(model_bytes)
    good = mem.pop("coefficients.npy")
    hlen = good.index(b"\n") + 1
    # (a) the npy header matches the JSON header, then 256 MB of trailing bytes
    # (b) the npy header declares the 256 MB array
    big = _npy({"descr": "<f8", "fortran_order": False, "shape": (size // 8 - 16,)})
    return [_zip_bomb(mem, "coefficients.npy", prefix, size) for prefix in (good[:hlen], big)]


@pytest.mark.parametrize("which", [0, 1], ids=["trailing-bytes", "declared-shape"])
def test_small_model_that_decompresses_to_256_mb(bombs, tmp_path, which):
    raw = bombs[which]
    assert len(raw) < 1 << 20
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        err = _load_fails(raw, tmp_path, r"coefficients")
        took = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 << 20, f"{peak / 2**20:.0f} MB allocated before the error: {err}"
    assert took < 2.0


def test_truncated_member_data_is_an_error(model_bytes, tmp_path):
    # the zip says fewer bytes than the npy header needs
    mem = _members(model_bytes)
    mem["coefficients.npy"] = mem["coefficients.npy"][:-80]
    _load_fails(_zip(mem), tmp_path, r"coefficients.*(size|truncated|bytes)")


# --------------------------------------------------------------------------------------------
# 3. saved models honour the umask
# --------------------------------------------------------------------------------------------


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_saved_model_mode_follows_the_umask(model_bytes, tmp_path, umask):
    model = clinterp.load_model(model_bytes)
    old = os.umask(umask)
    try:
        model.save(tmp_path / "m.npz")
        with open(tmp_path / "plain", "wb"):
            pass
    finally:
        os.umask(old)
    mode = (tmp_path / "m.npz").stat().st_mode & 0o777
    assert mode == 0o666 & ~umask == (tmp_path / "plain").stat().st_mode & 0o777
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz", "plain"]  # no temporary
    assert np.array_equal(clinterp.load_model(tmp_path / "m.npz").coefficients,
                          model.coefficients)


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
def test_saving_over_a_model_keeps_its_mode(model_bytes, tmp_path):
    model = clinterp.load_model(model_bytes)
    p = tmp_path / "m.npz"
    p.write_bytes(b"old")
    p.chmod(0o640)
    old = os.umask(0o077)
    try:
        model.save(p)
    finally:
        os.umask(old)
    assert p.stat().st_mode & 0o777 == 0o640  # as open(p, "wb") would leave it
    assert clinterp.load_model(p).degree == model.degree
    assert [q.name for q in tmp_path.iterdir()] == ["m.npz"]


# --------------------------------------------------------------------------------------------
# 4. environment settings
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["0", "-5", "abc", "1.5", "1e-3", "", "  "])
def test_bad_chunk_setting_names_the_variable(monkeypatch, value):
    rt = engine.get_runtime()
    monkeypatch.setenv("CLINTERP_CHUNK", value)
    if not value.strip():  # empty: unset
        assert engine.default_chunk(rt, 24) >= 1
        return
    with pytest.raises(ValueError, match=rf"CLINTERP_CHUNK={value.strip()!r}"):
        engine.default_chunk(rt, 24)


@pytest.mark.parametrize("value,expected", [("1000", 1000), ("1e6", 1_000_000),
                                            ("2E3", 2000), (" 300 ", 300), ("1_000", 1000)])
def test_chunk_setting_forms(monkeypatch, value, expected):
    rt = engine.Runtime(engine.get_runtime().device)
    rt.zero_copy = True
    monkeypatch.setenv("CLINTERP_CHUNK", value)
    assert engine.default_chunk(rt, 24) == expected


@pytest.mark.parametrize("value", ["-1", "abc", "1.5B", "1 GiB x", "1e-3", "GiB", "1PB"])
def test_bad_pool_setting_names_the_variable(monkeypatch, value):
    monkeypatch.setenv("CLINTERP_POOL_BYTES", value)
    pool = engine.OutputPool()
    with pytest.raises(ValueError, match=rf"CLINTERP_POOL_BYTES={value!r}"):
        pool.empty((1 << 20,), np.float64)


@pytest.mark.parametrize("value,expected", [
    ("10000000", 10_000_000), ("0", 0), ("1GiB", 1 << 30), ("512MiB", 512 << 20),
    ("1e9", 10**9), ("1.5 GiB", 3 << 29), ("64kB", 64_000), ("2 MB", 2_000_000),
    ("100B", 100), ("1KiB", 1024), ("1gib", 1 << 30),
])
def test_pool_setting_forms(monkeypatch, value, expected):
    monkeypatch.setenv("CLINTERP_POOL_BYTES", value)
    assert engine.OutputPool().limit == expected


def test_bad_device_setting_names_the_variable(monkeypatch):
    monkeypatch.setenv("CLINTERP_DEVICE", "nonsense")
    with pytest.raises(NoOpenCLError, match=r"CLINTERP_DEVICE='nonsense'.*no OpenCL device "
                       r"matches 'nonsense'"):
        engine.get_runtime()
    monkeypatch.setenv("CLINTERP_DEVICE", "99")
    with pytest.raises(NoOpenCLError, match=r"CLINTERP_DEVICE='99'.*device index 99 out of"):
        engine.get_runtime()


# --------------------------------------------------------------------------------------------
# 5. the output pool's limit bounds what it holds
# --------------------------------------------------------------------------------------------


def test_output_pool_holds_at_most_its_limit(monkeypatch):
    # (host-side logic: not in the Oclgrind pass, where the 500k-point launches take minutes)
    limit = 10_000_000
    pool = engine.OutputPool(limit=limit)
    monkeypatch.setattr(engine, "output_pool", pool)
    rt = engine.get_runtime()
    prog = rt.program("engine", np.float64, {"D_IN": 3, "D_OUT": 3})
    args = dict(outputs=[((3,), np.float64)], consts=[np.eye(3), np.zeros(3)])
    rng = np.random.default_rng(0)
    # outputs above the limit (12 MB) and below it (4.8 MB), several alive at once
    for n in (500_000, 200_000):
        x = rng.standard_normal((n, 3))
        alive = []
        for _ in range(6):
            (y,) = engine.launch(rt, prog, "affine_rows", n=n, inputs=[x], **args)
            assert y[n // 2, 1] == x[n // 2, 1]
            alive.append(y)
            if len(alive) > 4:
                alive.pop(0)
            assert pool.held_bytes <= limit and pool.pooled_bytes <= limit
        del alive, y
        assert pool.pooled_bytes <= limit and pool.held_bytes <= limit
    # the pool still serves: a freed block of the same size is reused
    x = rng.standard_normal((200_000, 3))
    pool.release()
    (a,) = engine.launch(rt, prog, "affine_rows", n=len(x), inputs=[x], **args)
    addr = a.__array_interface__["data"][0]
    del a
    (b,) = engine.launch(rt, prog, "affine_rows", n=len(x), inputs=[x], **args)
    assert b.__array_interface__["data"][0] == addr
    np.testing.assert_array_equal(b, x)


def test_mutated_model_files_give_model_file_errors(model_bytes):
    """Random byte flips, truncations and splices: a ModelFileError or a valid model, never
    another exception."""
    rng = np.random.default_rng(2024)
    raw = np.frombuffer(model_bytes, np.uint8)
    outcomes = {"error": 0, "model": 0}
    for i in range(400):
        b = raw.copy()
        if i % 4 == 3:
            b = b[: rng.integers(0, b.size)]
        else:
            at = rng.integers(0, b.size, rng.integers(1, 4))
            b[at] = rng.integers(0, 256, at.size)
        try:
            clinterp.load_model(b.tobytes())
            outcomes["model"] += 1
        except ModelFileError:
            outcomes["error"] += 1
    assert outcomes["error"] > 300, outcomes


def test_errors_pickle_with_their_attributes():
    """Worker processes send errors back (-j N, Dask): keyword-only constructors must not
    break unpickling (one OutsideDomainError used to fail every file of `-j 2` as
    BrokenProcessPool)."""
    import pickle

    from clinterp import errors

    cases = [
        errors.OutsideDomainError("3 outside", count=3, first_index=7),
        errors.ModelFileError("m.npz", "truncated"),
        errors.FitError("rank deficient", n_samples=10, n_coefficients=27, rank=20,
                        condition=1e9),
        errors.DeviceCapabilityError("no fp64", device="gpu", capability="cl_khr_fp64"),
        errors.NoOpenCLError("none"),
    ]
    for err in cases:
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)
        assert back.__dict__ == err.__dict__


def test_many_files_mode_reports_an_outside_error_per_file(tmp_path):
    import numpy as np

    import clinterp

    model = clinterp.DistortionModel("bernstein", 1, ([0.0] * 3, [1.0] * 3),
                                     np.zeros((2, 2, 2, 3)))
    good, bad = tmp_path / "good.npy", tmp_path / "bad.npy"
    np.save(good, np.full((10, 3), 0.5))
    np.save(bad, np.full((10, 3), 5.0))
    res = clinterp.correct_files(model, [good, bad], tmp_path / "out", jobs=2,
                                 outside="raise")
    by = {r.input.name: r for r in res}
    assert by["good.npy"].ok and not by["bad.npy"].ok
    assert "outside" in str(by["bad.npy"].error)
