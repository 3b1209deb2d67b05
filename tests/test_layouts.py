"""Kernel layouts chosen by the device: lane widths, CLINTERP_LANES, the private-memory bound of
the work-group size, tuning files, quiet builds.

The sweep runs every kernel family at its largest compile-time size (tests/layout_case.py) in a
subprocess of its own per family, dtype and lane width, so that a crash (PoCL's work-group
function overflowing its thread's stack was one) fails that case instead of the run. The
default run checks the widest layout (16 lanes: above the native width on AVX2 and NEON, which
is how this class of failure shows on a CPU that would not crash at its own width) and the
native one at two sizes; ``-m sweep`` runs every width at 49,999, 50,016 and 1,000,003 points
(.ci/run does, as a separate step).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import size

import clinterp
import clinterp.bezier
import clinterp.errors
from clinterp import _tuning, engine

CASE = Path(__file__).with_name("layout_case.py")
FAMILIES = ["bezier", "bezier_rational", "bspline", "design_rows", "tensor_bernstein",
            "tensor_records", "grid"]
DTYPES = ["float32", "float64"]


def _run_case(family: str, dtype: str, lanes: int, sizes: list[int], first_only: bool,
              timeout: float) -> None:
    if os.environ.get("CLINTERP_OCLGRIND_LOG"):
        pytest.skip("the subprocess would run on the simulator: far too slow at these sizes")
    if family == "tensor_records" and dtype == "float32":
        pytest.skip("the records kernel computes in float64 only")
    env = {**os.environ, "CLINTERP_LANES": str(lanes), "CLINTERP_TUNING": "0"}
    env.pop("CLINTERP_VARIANT", None)
    args = [sys.executable, str(CASE), family, dtype, *map(str, sizes)]
    if first_only:
        env["CLINTERP_CASE_FIRST"] = "1"
    proc = subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)
    report = proc.stdout + proc.stderr[-3000:]
    if proc.returncode < 0:
        name = signal.Signals(-proc.returncode).name
        pytest.fail(f"{family} {dtype} at {lanes} lanes was killed by {name}:\n{report}")
    assert proc.returncode == 0, report
    assert proc.stdout.count(" ok") >= len(sizes), report


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("lanes", ["native", 16])
def test_widest_and_native_layouts(family: str, dtype: str, lanes: int | str) -> None:
    rt = engine.get_runtime()
    if lanes == "native":
        lanes = rt.native_lanes[np.dtype(dtype)]
        if lanes == 16:
            pytest.skip("the native width is 16: the other case runs it")
    _run_case(family, dtype, int(lanes), [49_999, 50_016], first_only=True, timeout=600)


@pytest.mark.sweep
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("lanes", engine.LANE_WIDTHS)
def test_sweep_every_width(family: str, dtype: str, lanes: int) -> None:
    _run_case(family, dtype, lanes, [49_999, 50_016, 1_000_003], first_only=False, timeout=900)


# ------------------------------------------------------------------------------ layouts


def test_default_layout_is_the_native_width(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CLINTERP_LANES", raising=False)
    monkeypatch.setenv("CLINTERP_TUNING", "0")
    base = engine.get_runtime()
    rt = engine.Runtime(base.device, base.context, base.queue)
    dev = base.device
    for dt, native in ((np.float32, dev.native_vector_width_float),
                       (np.float64, dev.native_vector_width_double)):
        want = max(w for w in engine.LANE_WIDTHS if w <= max(int(native), 1))
        lay = rt.layout("tensor_bernstein", dt)
        if rt.variant == "lanes":
            assert (lay.lanes, lay.origin) == (want, "native")
        else:
            assert (lay.lanes, lay.origin) == (1, "scalar")
        assert rt.layout("grid", dt).lanes == 1  # a family without lanes
    info = engine.devices()[0]
    assert info.native_float >= 1 and f"native vector width float {info.native_float}" in str(info)


def test_family_minimum_and_streaming_rule(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CLINTERP_LANES", raising=False)
    base = engine.get_runtime()
    rt = engine.Runtime(base.device, base.context, base.queue).with_variant("lanes")
    for dt in (np.float32, np.float64):
        native = rt.native_lanes[np.dtype(dt)]
        # the B-spline family takes at least 8 points per work-item
        assert rt.layout("bspline", dt).lanes == min(16, max(native, 8))
        # a streaming launch fills a 64-byte cache line per vector
        lay = rt.layout("bezier", dt, streaming=True)
        assert lay.lanes == min(16, max(native, 64 // np.dtype(dt).itemsize))
        assert rt.layout("bezier", dt).lanes == native
    assert clinterp.bezier._streaming(5, 3) and not clinterp.bezier._streaming(15, 3)
    assert not clinterp.bezier._streaming(5, 8)
    monkeypatch.setenv("CLINTERP_LANES", "2")  # the override wins over both rules
    assert rt.layout("bezier", np.float32, streaming=True).lanes == 2
    assert rt.layout("bspline", np.float32).lanes == 2


@pytest.mark.parametrize("value", ["3", "32", "0", "eight", "-4", "8.0"])
def test_clinterp_lanes_is_validated(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv("CLINTERP_LANES", value)
    with pytest.raises(ValueError, match=r"CLINTERP_LANES='.*' must be one of 1, 2, 4, 8, 16"):
        engine.check_environment()
    rt = engine.get_runtime().with_variant("lanes")
    with pytest.raises(ValueError, match="CLINTERP_LANES"):
        rt.layout("bezier", np.float32)


@pytest.mark.kernel
def test_clinterp_lanes_forces_every_vector_family(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CLINTERP_LANES", "2")
    rt = engine.get_runtime().with_variant("lanes")
    for fam, info in engine.FAMILIES.items():
        lay = rt.layout(fam, np.float64)
        assert lay.lanes == (2 if info.lanes else 1), fam
    scalar = engine.get_runtime().with_variant("scalar")
    assert scalar.layout("bezier", np.float32).lanes == 1  # the forced GPU layout stays scalar
    c = np.random.default_rng(0).standard_normal((6, 3))
    x = np.linspace(0, 1, 1001)
    st: dict = {}
    got = clinterp.bezier.bezier_evaluate_cl(c, x, device=rt, stats=st)
    np.testing.assert_allclose(got, clinterp.reference.bernstein.bezier_evaluate(c, x),
                               rtol=0, atol=1e-13)


def test_unknown_family_is_refused() -> None:
    rt = engine.get_runtime()
    with pytest.raises(ValueError, match="unknown kernel family 'bezir'"):
        rt.layout("bezir", np.float32)
    with pytest.raises(ValueError, match="lanes must be one of"):
        rt.with_layout("grid", np.float32, 8, 16)


def test_group_size_is_bounded_by_private_memory() -> None:
    rt = engine.get_runtime()
    big = engine.PRIVATE_BUDGET // 10  # ten work-items fit
    if rt.is_cpu:
        assert engine.group_size(rt, 64, big) == 10
        assert engine.group_size(rt, 64, engine.PRIVATE_BUDGET * 4) == 1
    assert engine.group_size(rt, 64, 0) == min(64, rt.max_work_group)
    assert engine.group_size(rt, None) >= 1


@pytest.mark.kernel
def test_every_launch_has_an_explicit_bounded_group(monkeypatch: pytest.MonkeyPatch) -> None:
    # the crash of the issue: degree 15, 3-D, float32, 50,000 points; PoCL chose one work-group
    # of 3125 work-items when no local size was given
    cl = engine._cl()
    seen = []
    real = cl.enqueue_nd_range_kernel

    def spy(queue, kernel, gsize, lsize, *a, **k):  # type: ignore[no-untyped-def]
        seen.append((kernel.function_name, gsize, lsize))
        return real(queue, kernel, gsize, lsize, *a, **k)

    monkeypatch.setattr(cl, "enqueue_nd_range_kernel", spy)
    c = np.random.default_rng(1).standard_normal((16, 3)).astype(np.float32)
    x = np.random.default_rng(2).random(size(50_000, 4096)).astype(np.float32)
    st: dict = {}
    got = clinterp.bezier.bezier_evaluate_cl(c, x, stats=st)
    np.testing.assert_allclose(got, clinterp.reference.bernstein.bezier_evaluate(
        c.astype(np.float64), x.astype(np.float64)), atol=1e-4)
    assert seen and all(ls is not None for _, _, ls in seen)
    rt = engine.get_runtime()
    lanes = rt.layout("bezier", np.float32).lanes
    private = clinterp.bezier._private_bytes(15, 3, lanes, 4)
    if rt.is_cpu:
        assert st["local_size"] * private <= engine.PRIVATE_BUDGET


# ------------------------------------------------------------------------------ tuning files


def _key(rt: engine.Runtime) -> _tuning.TuningKey:
    return rt.tuning_key()


def _fresh(rt: engine.Runtime) -> engine.Runtime:
    return engine.Runtime(rt.device, rt.context, rt.queue)


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("CLINTERP_TUNING", "1")
    monkeypatch.delenv("CLINTERP_LANES", raising=False)
    monkeypatch.delenv("CLINTERP_VARIANT", raising=False)
    return tmp_path


def test_tuning_file_is_used_and_can_be_ignored(cache_dir: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    base = engine.get_runtime()
    entries = {"bspline": {"float32": {"lanes": 2, "local_size": 8}},
               "grid": {"float64": {"lanes": 1, "local_size": 32}}}
    path = _tuning.save(_key(base), entries)
    assert path.parent == cache_dir / "clinterp" / "tuning"
    rt = _fresh(base)
    assert rt.layout("bspline", np.float32) == engine.Layout(2, 8, "tuned")
    assert rt.layout("grid", np.float64) == engine.Layout(1, 32, "tuned")
    assert rt.layout("bspline", np.float64).origin in ("native", "scalar")
    monkeypatch.setenv("CLINTERP_LANES", "4")  # the override beats the file
    assert rt.layout("bspline", np.float32).lanes == 4
    monkeypatch.delenv("CLINTERP_LANES")
    monkeypatch.setenv("CLINTERP_TUNING", "0")
    assert _fresh(base).layout("bspline", np.float32).origin in ("native", "scalar")
    monkeypatch.setenv("CLINTERP_TUNING", "maybe")
    with pytest.raises(ValueError, match="CLINTERP_TUNING='maybe'"):
        engine.check_environment()


@pytest.mark.parametrize("mutate", ["garbage", "format", "foreign", "lanes", "local", "family"])
def test_corrupt_or_foreign_tuning_file_is_ignored_with_one_warning(
        cache_dir: Path, mutate: str) -> None:
    base = engine.get_runtime()
    path = _tuning.save(_key(base), {"bspline": {"float32": {"lanes": 2, "local_size": 8}}})
    doc = json.loads(path.read_text())
    if mutate == "garbage":
        path.write_bytes(b"\x00{not json")
    else:
        if mutate == "format":
            doc["format"] = "clinterp-tuning/99"
        elif mutate == "foreign":
            doc["key"]["driver"] = "some other driver"
        elif mutate == "lanes":
            doc["entries"]["bspline"]["float32"]["lanes"] = 3
        elif mutate == "local":
            doc["entries"]["bspline"]["float32"]["local_size"] = 10**9
        elif mutate == "family":
            doc["entries"]["nosuch"] = {}
        path.write_text(json.dumps(doc))
    rt = _fresh(base)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lay = rt.layout("bspline", np.float32)
        rt.layout("bezier", np.float64)  # read once: one warning
    assert lay.origin in ("native", "scalar")
    msgs = [str(w.message) for w in caught]
    assert len(msgs) == 1 and msgs[0].startswith("clinterp: ignoring the tuning file ")
    assert "\n" not in msgs[0] and str(path) in msgs[0]


def test_forced_variant_ignores_the_tuning_file(cache_dir: Path) -> None:
    base = engine.get_runtime()
    _tuning.save(_key(base), {"bezier": {"float32": {"lanes": 2, "local_size": 8}}})
    forced = _fresh(base).with_variant(base.variant)
    assert forced.layout("bezier", np.float32).origin != "tuned"


def test_tune_writes_a_file_the_runtime_uses(cache_dir: Path) -> None:
    from clinterp import tune

    base = _fresh(engine.get_runtime())
    rows, path = tune.tune(base, families=["bezier", "grid"], dtypes=["float32"],
                           points=20_000, repeat=2)
    assert path is not None and path.is_file()
    assert {(r.family, r.dtype) for r in rows} == {("bezier", "float32"), ("grid", "float32")}
    for r in rows:
        assert r.mpts > 0 and r.mpts >= r.default_mpts
        assert len(r.candidates) >= 2
    bez = next(r for r in rows if r.family == "bezier")
    assert len({c["lanes"] for c in bez.candidates}) == len(engine.LANE_WIDTHS)
    table = tune.format_table(rows, base.name, path)
    assert "speed-up" in table and "bezier" in table and str(path) in table
    fresh = _fresh(base)
    lay = fresh.layout("bezier", np.float32)
    assert lay.origin == "tuned" and (lay.lanes, lay.local_size) == (bez.lanes, bez.local_size)


def test_every_tuning_workload_runs() -> None:
    # what `clinterp devices -v` builds, and what `clinterp tune` times, family by family
    from clinterp import tune

    rt = engine.get_runtime()
    assert set(tune.WORKLOADS) == set(engine.FAMILIES)
    tune.build_families(rt)


def test_tune_command(cache_dir: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "clinterp", "tune", "--families", "grid_nearest",
         "--dtypes", "float64", "--points", "5000", "--repeat", "1", "--dry-run"],
        capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    assert "grid_nearest" in proc.stdout and "speed-up" in proc.stdout
    assert "saved" not in proc.stdout
    assert not (cache_dir / "clinterp" / "tuning").exists()
    bad = subprocess.run([sys.executable, "-m", "clinterp", "tune", "--families", "nosuch"],
                         capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert bad.returncode == 1 and "unknown kernel family 'nosuch'" in bad.stderr


# ------------------------------------------------------------------------------ quiet builds


def test_compiler_output_never_reaches_the_user(tmp_path: Path) -> None:
    # a build whose compiler output is not empty (an unused variable warns), in a fresh process
    # with a cold pyopencl cache: nothing on stderr, the log kept on the runtime
    code = (
        "import numpy as np, clinterp.engine as e\n"
        "rt = e.get_runtime()\n"
        "rt.program('bezier', np.float32, {'N': 3, 'DIM': 3, 'VW': 4, 'BZ_KERNELS': 1,"
        " 'CLINTERP_TEST_WARNING': 1})\n"
        "print(len(rt.build_logs))\n"
        "print('\\n'.join(rt.build_logs.values()))\n"
    )
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path), "POCL_CACHE_DIR": str(tmp_path / "p")}
    env.pop("CLINTERP_DEBUG", None)
    env.pop("PYOPENCL_COMPILER_OUTPUT", None)
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert int(proc.stdout.splitlines()[0]) == 1 and "warning" in proc.stdout
    env["CLINTERP_DEBUG"] = "1"
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=300, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0 and "clinterp: build log of bezier.cl" in proc.stderr


def test_a_failed_build_carries_the_log() -> None:
    rt = engine.get_runtime()
    with pytest.raises(clinterp.errors.KernelBuildError) as info:
        rt.program("tensor", np.float32, {"KIND": 0, "NDIM": 3, "NV": 2, "DISP": 1,
                                          "D0": 1, "D1": 1, "D2": 1})
    assert "DISP needs NV == NDIM" in str(info.value)


def test_devices_shows_widths_and_layouts() -> None:
    proc = subprocess.run([sys.executable, "-m", "clinterp", "devices"], capture_output=True,
                          text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    assert "native vector width float" in proc.stdout
    for fam in engine.FAMILIES:
        assert fam in proc.stdout
    assert proc.stderr == ""


def test_cheap_checks_come_before_any_build(monkeypatch: pytest.MonkeyPatch) -> None:
    for var, value in (("CLINTERP_LANES", "5"), ("CLINTERP_CHUNK", "many"),
                       ("CLINTERP_TUNING", "2"), ("CLINTERP_VARIANT", "wide")):
        env = {**os.environ, var: value}
        proc = subprocess.run([sys.executable, "-m", "clinterp", "devices"], env=env,
                              capture_output=True, text=True, timeout=120,
                              stdin=subprocess.DEVNULL)
        assert proc.returncode == 1, (var, proc.stderr)
        assert var in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
