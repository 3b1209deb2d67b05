"""clinterp.dask on a real cluster: a ``distributed.LocalCluster`` of two worker processes.

Oracles: ``DistortionModel.correct`` of the whole array in this process (bitwise), and
``clinterp.io.correct_file`` of each file in this process (byte for byte). A worker is killed
with SIGKILL while it is inside a task (checked, not hoped for: a gate the task waits on, or
the worker stopped with SIGSTOP while its temporary output is on disk). These are integration
tests, not kernel tests: they stay out of the Oclgrind pass.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REASON = "clinterp.dask needs dask[array] and distributed: pip install 'clinterp[dask]'"
da = pytest.importorskip("dask.array", reason=REASON)
distributed = pytest.importorskip("distributed", reason=REASON)

from conftest import size  # noqa: E402
from test_las import make_las  # noqa: E402

import clinterp  # noqa: E402
import clinterp.dask as cdask  # noqa: E402
from clinterp import io as cio  # noqa: E402
from clinterp.cli import DEMO_BOX, synthetic_warp  # noqa: E402

ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}
ENV.pop("CLINTERP_DEBUG", None)
BOX = (np.array([-200.0, -200.0, -200.0]), np.array([200.0, 200.0, 200.0]))


@pytest.fixture(scope="module")
def client() -> Any:
    """Two one-thread worker processes, as a user would start them (no clinterp set-up: the
    tasks and the plugin must do it)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def model() -> clinterp.DistortionModel:
    rng = np.random.default_rng(11)
    truth = rng.uniform(DEMO_BOX[0], DEMO_BOX[1], (3000, 3))
    return clinterp.fit_distortion(synthetic_warp(truth), truth, degree=5)


@pytest.fixture(scope="module")
def file_model() -> clinterp.DistortionModel:
    """A model over the files' box (make_las coordinates lie within +-150)."""
    rng = np.random.default_rng(12)
    truth = rng.uniform(-200, 200, (800, 3))
    return clinterp.fit_distortion(truth * 1.01 + 0.02 * np.sin(truth / 50) + 0.5, truth,
                                   degree=3, box=BOX)


# ------------------------------------------------------------------------------ helpers


def _block_points(i: int, rows: int, kind: str, seed: int) -> np.ndarray:
    """Block ``i`` of the test cloud (some points outside the model's box)."""
    rng = np.random.default_rng([seed, i])
    p = synthetic_warp(rng.uniform(DEMO_BOX[0] - 20, DEMO_BOX[1] + 20, (rows, 3)))
    return p.astype(kind)


def _generate(kind: str, seed: int, block_info: Any = None) -> np.ndarray:
    info = block_info[None]
    return _block_points(info["chunk-location"][0], info["chunk-shape"][0], kind, seed)


def cloud(n: int, blocks: int, dtype: Any, seed: int = 0) -> tuple[Any, np.ndarray]:
    """The same cloud as a dask array generated on the workers and as numpy here."""
    kind = np.dtype(dtype).str
    rows = n // blocks
    x = da.map_blocks(_generate, chunks=((rows,) * blocks, (3,)), dtype=np.dtype(dtype),
                      meta=np.empty((0, 3), dtype), kind=kind, seed=seed)
    ref = np.concatenate([_block_points(i, rows, kind, seed) for i in range(blocks)])
    return x, ref


def _gated(block: np.ndarray, gate: str, first_free: int, block_info: Any = None) -> np.ndarray:
    """Pass blocks before ``first_free`` at once; hold the others until ``gate/open`` exists,
    leaving ``gate/started-<block>-<pid>`` behind."""
    i = block_info[0]["chunk-location"][0]
    if i >= first_free:
        Path(gate, f"started-{i}-{os.getpid()}").touch()
        while not Path(gate, "open").exists():
            time.sleep(0.005)
    return block


def _executing(dask_worker: Any) -> list[str]:
    return [str(ts.key) for ts in dask_worker.state.executing]


def _worker_env() -> dict[str, str | None]:
    return {v: os.environ.get(v) for v in (*cdask.THREAD_VARS, "POCL_CACHE_DIR")}


def _wait(cond: Any, what: str, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


def _hidden(d: Path) -> list[str]:
    return sorted(p.name for p in d.iterdir() if p.name.startswith(".") or ".part" in p.name)


# -------------------------------------------------------------------------------- arrays


@pytest.mark.parametrize("dtype", [np.float64, np.float32], ids=["f64", "f32"])
def test_correct_array_is_bitwise_the_whole_correct(client: Any, model: Any, dtype: Any) -> None:
    x, ref = cloud(size(2_000_000), 20, dtype)
    y = cdask.correct_array(model, x)
    assert y.dtype == dtype and y.numblocks == (20, 1) and y.chunks == x.chunks
    got = y.compute()
    expect = model.correct(ref)
    assert got.dtype == dtype
    assert np.array_equal(got, expect)
    assert ((ref < model.box[0]) | (ref > model.box[1])).any()  # extrapolated points too


def test_correct_array_inputs_and_errors(client: Any, model: Any) -> None:
    ref = _block_points(0, 10_001, "<f4", 5)
    # a numpy array, rows in uneven chunks, the last axis split: rechunked to one
    got = cdask.correct_array(model.to_bytes(), da.from_array(ref, chunks=(997, 2)),
                              outside="nan").compute()
    assert np.array_equal(got, model.correct(ref, outside="nan"), equal_nan=True)
    ints = np.rint(ref[:500]).astype(np.int32)
    got = cdask.correct_array(model, ints).compute()
    assert got.dtype == np.float64 and np.array_equal(got, model.correct(ints))
    assert cdask.correct_array(model, np.empty((0, 3), np.float32)).compute().shape == (0, 3)
    # outside="raise": the row in the whole array
    rng = np.random.default_rng(6)
    far = synthetic_warp(rng.uniform(DEMO_BOX[0] + 30, DEMO_BOX[1] - 30, (10_001, 3)))
    far[[7_000, 7_001]] = DEMO_BOX[1] + 1000  # one block (which fails first is not defined)
    with pytest.raises(clinterp.OutsideDomainError,
                       match=r"points of rows 6979:7976 are outside the model's box, the "
                       r"first at row 7000") as info:
        cdask.correct_array(model, da.from_array(far, chunks=997), outside="raise").compute()
    assert info.value.first_index == 7000 and info.value.count == 2
    # bad arguments fail before any work
    with pytest.raises(ValueError, match=r"points must have shape \(n, 3\), got shape \(4, 2\)"):
        cdask.correct_array(model, np.zeros((4, 2)))
    with pytest.raises(TypeError, match=r"points must be real numbers, got dtype complex128"):
        cdask.correct_array(model, np.zeros((4, 3), complex))
    with pytest.raises(ValueError, match=r"outside must be one of"):
        cdask.correct_array(model, np.zeros((4, 3)), outside="wrap")
    with pytest.raises(TypeError, match=r"model must be a DistortionModel, its bytes or"):
        cdask.correct_array(object(), np.zeros((4, 3)))
    with pytest.raises(clinterp.ModelFileError):
        cdask.correct_array(b"not a model", np.zeros((4, 3)))


def test_killed_worker_array_job_completes(client: Any, model: Any, tmp_path: Path) -> None:
    """SIGKILL of a worker that holds finished blocks and is inside a task: the job ends with
    the identical result."""
    blocks = 20
    x, ref = cloud(size(2_000_000), blocks, np.float32, seed=3)
    gate = tmp_path / "gate"
    gate.mkdir()
    held = x.map_blocks(_gated, str(gate), blocks // 2, dtype=x.dtype,
                        meta=np.empty((0, 3), np.float32))
    fut = client.compute(cdask.correct_array(model, held))
    pids = client.run(os.getpid)

    def victim() -> tuple[str, int] | None:
        has = client.has_what()
        for addr, pid in pids.items():
            if has.get(addr) and list(gate.glob(f"started-*-{pid}")):
                return addr, pid
        return None

    _wait(lambda: victim() is not None, "a worker inside a held task, with results")
    addr, pid = victim()  # type: ignore[misc]
    os.kill(pid, signal.SIGKILL)
    assert not fut.done()  # the gate is closed: the job cannot have finished
    _wait(lambda: addr not in client.scheduler_info()["workers"], "the worker's removal")
    (gate / "open").touch()
    got = fut.result(timeout=120)
    assert np.array_equal(got, model.correct(ref))
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it
    assert pid not in client.run(os.getpid).values()


# --------------------------------------------------------------------------------- files


def _tiles(d: Path, n: int, count: int) -> list[Path]:
    d.mkdir()
    return [make_las(d / f"t{i}.laz", "1.4", 6, n=n + i, offsets=(0.0, 0.0, 0.0))
            for i in range(count)]


def _reference(model: Any, srcs: list[Path], d: Path, **kw: Any) -> dict[str, bytes]:
    d.mkdir()
    out = {}
    for s in srcs:
        cio.correct_file(model, s, d / s.name, **kw)
        out[s.name] = (d / s.name).read_bytes()
    return out


def test_killed_worker_files_complete(client: Any, file_model: Any, tmp_path: Path) -> None:
    """SIGKILL of a worker in the middle of writing a file: every file ends up corrected (that
    one by another worker), byte for byte, and no partial or temporary file is left."""
    srcs = _tiles(tmp_path / "tiles", 300_000, 8)  # slow enough to catch a worker mid-file
    expect = _reference(file_model, srcs, tmp_path / "ref")
    out = tmp_path / "out"
    pids = client.run(os.getpid)
    done: list[Any] = []
    job = threading.Thread(target=lambda: done.append(cdask.correct_files(
        file_model, srcs, out, client, chunk=20_000, pipeline=False)))
    job.start()
    killed: tuple[str, int, list[str]] | None = None
    try:
        while killed is None:
            assert job.is_alive(), "the job ended before a worker was caught mid-file"
            for addr, keys in client.run(_executing).items():
                files = [int(k[len(cdask.TASK_PREFIX):].split("-")[0]) for k in keys
                         if k.startswith(cdask.TASK_PREFIX)]
                if not files:
                    continue
                i, pid = files[0], pids[addr]
                os.kill(pid, signal.SIGSTOP)  # frozen: what is on disk stays as it is
                temps = [p.name for p in out.glob(f".{srcs[i].name}.*.part*")]
                if temps and not (out / srcs[i].name).exists():
                    os.kill(pid, signal.SIGKILL)
                    killed = (addr, i, temps)
                    break
                os.kill(pid, signal.SIGCONT)
            time.sleep(0.01)
    finally:
        job.join(180)
    assert killed is not None
    addr, i, temps = killed
    outs = done[0]
    assert [o.input for o in outs] == srcs
    assert all(o.ok for o in outs), [o.error for o in outs if not o.ok]
    assert outs[i].worker != addr  # the killed file was corrected again elsewhere
    assert sorted(p.name for p in out.iterdir()) == sorted(expect)  # no temporaries
    assert not set(temps) & set(os.listdir(out))
    for o in outs:
        assert o.output.read_bytes() == expect[o.input.name], o.input.name
    client.wait_for_workers(2, timeout=60)


def test_files_one_corrupt(client: Any, file_model: Any, tmp_path: Path,
                           capsys: pytest.CaptureFixture[str]) -> None:
    srcs = _tiles(tmp_path / "tiles", size(3000, 500), 3)
    bad = tmp_path / "tiles" / "bad.laz"
    bad.write_bytes(srcs[0].read_bytes()[:3000])  # truncated compressed stream
    npy = tmp_path / "tiles" / "c.npy"
    np.save(npy, np.random.default_rng(2).uniform(-190, 190, (1000, 3)).astype(np.float32))
    inputs = [srcs[0], bad, *srcs[1:], npy]
    expect = _reference(file_model, [*srcs, npy], tmp_path / "ref", outside="clamp")
    seen: list[Any] = []
    outs = cdask.correct_files(file_model, inputs, tmp_path / "out", client, outside="clamp",
                               on_done=seen.append, progress=True)
    assert [o.input for o in outs] == inputs and len(seen) == len(inputs)
    bar = capsys.readouterr().err  # one bar over the points, advanced per file
    assert "5 files: 100%" in bar and "pt/s" in bar
    bad_o = outs[1]
    assert not bad_o.ok and bad_o.result is None
    assert re.match(r"ValueError: .*bad\.laz: truncated LAS file", bad_o.error), bad_o.error
    assert bad_o.worker in client.scheduler_info()["workers"]
    for o in outs:
        if o is not bad_o:
            assert o.ok and o.result.n_points == len(cio.read_points(o.input))
            assert o.output.read_bytes() == expect[o.input.name], o.input.name
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(expect)
    # arguments are checked before any work
    with pytest.raises(TypeError, match=r"unexpected keyword argument\(s\) \['colour'\]"):
        cdask.correct_files(file_model, inputs, tmp_path / "o2", client, colour=1)
    with pytest.raises(ValueError, match=r"retries must be an int >= 0, got -1"):
        cdask.correct_files(file_model, inputs, tmp_path / "o2", client, retries=-1)
    with pytest.raises(ValueError, match=r"no worker of the cluster has the resources "
                                         r"\{'GPU': 1\}"):
        cdask.correct_files(file_model, inputs, tmp_path / "o2", client, resources={"GPU": 1})
    with pytest.raises(ValueError, match=r"scheduler must be 'local:N' or a scheduler address"):
        cdask.correct_files(file_model, inputs, tmp_path / "o3", "no such host")
    with pytest.raises(FileNotFoundError, match=r"input '.*nope.laz' does not exist"):
        cdask.correct_files(file_model, [tmp_path / "nope.laz"], tmp_path / "o4", client)
    assert not (tmp_path / "o4").exists()


def test_worker_environment(client: Any) -> None:
    """Every worker (the restarted one too) has its thread share and its own PoCL cache."""
    client.register_plugin(cdask.WorkerSetup(), name=cdask.WorkerSetup.name)
    envs = client.run(_worker_env)
    nthreads = client.nthreads()
    assert len(envs) == 2
    for addr, env in envs.items():
        for var in cdask.THREAD_VARS:
            assert env[var] == str(nthreads[addr]) == "1", (addr, var, env)
    dirs = [env["POCL_CACHE_DIR"] for env in envs.values()]
    assert len(set(dirs)) == 2 and all(Path(d, ".lock").is_file() for d in dirs)  # type: ignore
    assert os.environ.get("POCL_CACHE_DIR") not in dirs
    assert cdask.worker_env(3) == {v: "3" for v in cdask.THREAD_VARS}


# ------------------------------------------------------------------------------- command


def test_cli_scheduler_address(client: Any, file_model: Any, tmp_path: Path) -> None:
    """``--scheduler tcp://...``: the summary lines, exit status 1 naming the bad file, and
    no OpenCL in the command's own process."""
    srcs = _tiles(tmp_path / "tiles", size(2000, 300), 2)
    bad = tmp_path / "tiles" / "bad.laz"
    bad.write_bytes(b"LASF" + bytes(300))
    file_model.save(tmp_path / "m.npz")
    expect = _reference(file_model, srcs, tmp_path / "ref")
    code = ("import sys\nfrom clinterp.cli import main\nrc = main(sys.argv[1:])\n"
            "print('opencl here:', 'clinterp.engine' in sys.modules, 'pyopencl' in sys.modules)\n"
            "sys.exit(rc)")
    r = subprocess.run([sys.executable, "-c", code, "correct", "-m", str(tmp_path / "m.npz"),
                        str(srcs[0]), str(bad), str(srcs[1]), "-O", str(tmp_path / "out"),
                        "--scheduler", client.scheduler.address, "--device", "0"],
                       capture_output=True, text=True, env=ENV, timeout=300)
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        f"clinterp correct: error: 1 of 3 files failed: {bad}")
    assert f"FAILED  {bad}: " in r.stdout and r.stdout.count("ok      ") == 2
    assert "2 of 3 files corrected" in r.stdout
    assert "opencl here: False False" in r.stdout
    for s in srcs:
        assert (tmp_path / "out" / s.name).read_bytes() == expect[s.name]
    assert _hidden(tmp_path / "out") == []


def test_cli_scheduler_local(file_model: Any, tmp_path: Path) -> None:
    srcs = _tiles(tmp_path / "tiles", size(2000, 300), 3)
    file_model.save(tmp_path / "m.npz")
    expect = _reference(file_model, srcs, tmp_path / "ref", outside="clamp")
    r = subprocess.run([sys.executable, "-m", "clinterp", "correct", "-m",
                        str(tmp_path / "m.npz"), *map(str, srcs), "-O", str(tmp_path / "out"),
                        "--scheduler", "local:2", "--outside", "clamp"],
                       capture_output=True, text=True, env=ENV, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "3 of 3 files corrected" in r.stdout and r.stdout.count("ok      ") == 3
    for s in srcs:
        assert (tmp_path / "out" / s.name).read_bytes() == expect[s.name]


def test_cli_scheduler_local_terminated(file_model: Any, tmp_path: Path) -> None:
    """SIGTERM while the workers write: status 143, the workers stop at once, no temporary
    file is left, and whatever is in the folder was finished."""
    srcs = _tiles(tmp_path / "tiles", 600_000, 2)
    file_model.save(tmp_path / "m.npz")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "clinterp", "correct", "-m",
                             str(tmp_path / "m.npz"), *map(str, srcs), "-O", str(out),
                             "--scheduler", "local:2", "--chunk", "20000", "--serial"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    def writing() -> bool:
        assert proc.poll() is None, proc.communicate()
        return out.exists() and bool(list(out.glob(".*.part*")))

    try:
        _wait(writing, "a temporary output")
    finally:
        proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "clinterp correct: terminated (SIGTERM)"
    assert _hidden(out) == []
    for q in out.iterdir():
        assert len(cio.read_points(q)) == 600_000


@pytest.mark.parametrize(("extra", "single", "message"), [
    (["--scheduler", "local:0"], False, r"scheduler 'local:0': local:N needs N >= 1"),
    (["--scheduler", "two words"], False, r"scheduler must be 'local:N' or a scheduler address"),
    (["--scheduler", "local:2", "-j", "2"], False, r"-j is for local worker processes"),
    (["--scheduler", "local:2"], True, r"--scheduler runs the many-files mode"),
], ids=["zero", "bad-address", "with-jobs", "one-file"])
def test_cli_scheduler_errors(tmp_path: Path, file_model: Any, extra: list[str], single: bool,
                              message: str) -> None:
    np.save(tmp_path / "a.npy", np.zeros((3, 3)))
    np.save(tmp_path / "b.npy", np.zeros((3, 3)))
    file_model.save(tmp_path / "m.npz")
    files = [str(tmp_path / "a.npy")]
    files += [str(tmp_path / "out.npy")] if single else [
        str(tmp_path / "b.npy"), "-O", str(tmp_path / "out")]
    r = subprocess.run([sys.executable, "-m", "clinterp", "correct", "-m",
                        str(tmp_path / "m.npz"), *files, *extra],
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert re.search(message, lines[0]), lines[0]
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.npy").exists()
