"""The pipelined correct_file, the many-files mode, interrupts (clinterp.io.pipeline, .batch).

Oracles: the serial path's output bytes (the pipelined and parallel paths must give the very same
file), the single-file output of each file (the many-files mode), the file system after a signal
(no output, no temporary file), and weak references to the chunks (the memory bound).

None of these carries the ``kernel`` mark: they test the streaming around the model, and their
subprocesses would inherit Oclgrind's interposer in the Oclgrind pass.
"""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import time
import weakref
from pathlib import Path

import laspy
import numpy as np
import pytest
from test_las import Shift, make_las

import clinterp
from clinterp import io as cio

RNG = np.random.default_rng(99)
BOX = (np.array([-200.0, -200.0, -200.0]), np.array([200.0, 200.0, 200.0]))


@pytest.fixture(scope="module")
def model() -> clinterp.DistortionModel:
    truth = RNG.uniform(-200, 200, (800, 3))
    measured = truth * 1.01 + 0.02 * np.sin(truth / 50) + 0.5
    return clinterp.fit_distortion(measured, truth, degree=3, box=BOX)


def _write_inputs(d: Path, n: int, n_laz: int) -> dict[str, Path]:
    xyz = RNG.uniform(-190, 190, (n, 3))
    files = {}
    for name, arr in (("f64.npy", xyz), ("f32.npy", xyz.astype(np.float32))):
        np.save(d / name, arr)
        files[name] = d / name
    cio.write_points(d / "a.ply", xyz.astype(np.float32))
    files["a.ply"] = d / "a.ply"
    cio.write_points(d / "a.csv", xyz)
    files["a.csv"] = d / "a.csv"
    for ext in (".las", ".laz"):
        # LAZ is read in whole compressed chunks (50000 points here): several of them
        files[f"a{ext}"] = make_las(d / f"a{ext}", "1.4", 6, n=n_laz if ext == ".laz" else n)
    return files


@pytest.mark.parametrize(("name", "out_ext"), [
    ("f64.npy", ".npy"), ("f32.npy", ".npy"), ("a.ply", ".ply"), ("a.csv", ".csv"),
    ("a.las", ".las"), ("a.laz", ".laz"), ("a.laz", ".las"), ("a.las", ".laz"),
    ("f64.npy", ".laz"),
])
def test_pipelined_and_parallel_equal_serial(tmp_path: Path, model, name: str,
                                             out_ext: str) -> None:
    files = _write_inputs(tmp_path, 5003, 120_001)
    src = files[name]
    m: object = model if not name.startswith("a.la") else Shift(np.zeros(3))
    outs = []
    for k, kw in enumerate([dict(pipeline=False, parallel=False), dict(pipeline=True),
                            dict(pipeline=True, parallel=False), dict(pipeline=False)]):
        dst = tmp_path / f"out{k}{out_ext}"
        res = cio.correct_file(m, src, dst, chunk=700, **kw)
        assert res.chunks >= (3 if name == "a.laz" else 7)
        outs.append(dst.read_bytes())
    assert all(o == outs[0] for o in outs[1:])


def test_at_most_five_chunks_alive(tmp_path: Path) -> None:
    """The reader runs at most two chunks ahead of the model, the writer at most two behind."""
    np.save(tmp_path / "a.npy", RNG.uniform(-1, 1, (40_000, 3)))
    seen: list[weakref.ref] = []
    peak = [0]

    class Slow:
        def correct(self, points, *, return_outside=False, **kw):
            gc.collect()
            alive = sum(r() is not None for r in seen)
            peak[0] = max(peak[0], alive)
            seen.append(weakref.ref(points))
            time.sleep(0.002)
            out = np.asarray(points) * 2.0
            return (out, 0) if return_outside else out

    res = cio.correct_file(Slow(), tmp_path / "a.npy", tmp_path / "b.npy", chunk=1000)
    assert res.chunks == 40
    # chunks the model has seen and that are still referenced: the writer's queue and the one
    # being written (+ the one the reader holds while handing it over)
    assert peak[0] <= 3, peak[0]
    np.testing.assert_array_equal(np.load(tmp_path / "b.npy"), np.load(tmp_path / "a.npy") * 2)


def test_writer_failure_stops_everything(tmp_path: Path) -> None:
    """An error in the writer thread (here: an overflow) surfaces in the caller, nothing left."""
    src = make_las(tmp_path / "a.las", "1.2", 1, n=5000)

    class Jump(Shift):
        def correct(self, points, *, return_outside=False, **kw):
            p = np.asarray(points, np.float64)
            p = p + (p[:, :1] > 431100) * 1e7  # some points of some chunks leave int32
            return (p, 0) if return_outside else p

    with pytest.raises(cio.CoordinateOverflowError, match=r"corrected x coordinates"):
        cio.correct_file(Jump(np.zeros(3)), src, tmp_path / "b.las", chunk=300)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.las"]


# ------------------------------------------------------------------------------- signals


def _run_cli(*args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "clinterp", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143),
                                           (signal.SIGHUP, 129), (signal.SIGQUIT, 131)],
                         ids=["SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT"])
def test_signal_leaves_nothing(tmp_path: Path, model, sig: int, code: int) -> None:
    model.save(tmp_path / "m.npz")
    np.save(tmp_path / "a.npy", RNG.uniform(-190, 190, (1_500_000, 3)))
    out = tmp_path / "out"
    out.mkdir()
    def default_action() -> None:  # a background shell starts its jobs with SIGQUIT ignored
        signal.signal(sig, signal.SIG_DFL)

    # text output is slow (~1 M points/s): the signal arrives mid-stream
    p = _run_cli("correct", "-m", str(tmp_path / "m.npz"), str(tmp_path / "a.npy"),
                 str(out / "b.xyz"), "--chunk", "50000", preexec_fn=default_action)
    deadline = time.monotonic() + 60
    while not list(out.glob(".*part*")):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    time.sleep(0.3)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    if sig == signal.SIGINT:
        assert err.strip() == "clinterp correct: interrupted"
    else:
        assert err.strip() == f"clinterp correct: terminated ({signal.Signals(sig).name})"
    assert list(out.iterdir()) == []


def test_nohup_keeps_running(tmp_path: Path, model) -> None:
    """Under ``nohup`` (SIGHUP ignored by the parent) a hang-up does not stop the run."""
    model.save(tmp_path / "m.npz")
    x = RNG.uniform(-190, 190, (300_000, 3))
    np.save(tmp_path / "a.npy", x)
    out = tmp_path / "b.xyz"

    def ignore_hup() -> None:
        signal.signal(signal.SIGHUP, signal.SIG_IGN)

    p = _run_cli("correct", "-m", str(tmp_path / "m.npz"), str(tmp_path / "a.npy"), str(out),
                 "--chunk", "20000", preexec_fn=ignore_hup)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".*part*")):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    p.send_signal(signal.SIGHUP)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert len(cio.read_points(out)) == len(x)


@pytest.mark.parametrize("how", ["SIGTERM to the command", "SIGHUP to the process group",
                                 "SIGINT to the process group"])
def test_signal_stops_the_workers_and_leaves_nothing(tmp_path: Path, model, how: str) -> None:
    """SIGTERM to the many-files command while its workers write, or a hang-up or Ctrl-C of the
    whole process group (the workers get the signal too, then the parent's SIGTERM while they
    clean up): each worker deletes its temporary file; no partial output appears (a file
    finished before the signal is whole)."""
    model.save(tmp_path / "m.npz")
    names = []
    for i in range(2):  # text is slow to read and write: the signal arrives mid-file
        cio.write_points(tmp_path / f"t{i}.xyz", RNG.uniform(-190, 190, (400_000, 3)))
        names.append(str(tmp_path / f"t{i}.xyz"))
    out = tmp_path / "out"
    p = _run_cli("correct", "-m", str(tmp_path / "m.npz"), *names, "-O", str(out), "-j", "2",
                 "--chunk", "20000", start_new_session=True)
    deadline = time.monotonic() + 120
    # both workers writing (a non-empty temporary file: past the kernel build, during which a
    # signal waits for the compiler to return)
    while not (out.exists() and len([q for q in out.glob(".*part*")
                                     if q.stat().st_size > 0]) >= 2):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    if how.startswith("SIGTERM"):
        p.send_signal(signal.SIGTERM)
        code = 143
    else:
        sig = signal.SIGHUP if "SIGHUP" in how else signal.SIGINT
        os.killpg(p.pid, sig)
        code = 128 + sig
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    deadline = time.monotonic() + 60  # the workers' own clean-up (slow on a loaded machine)
    while [q for q in out.iterdir() if ".part" in q.name] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [q.name for q in out.iterdir() if ".part" in q.name]
    for q in out.iterdir():  # anything there was finished before the signal
        assert len(cio.read_points(q)) == 400_000


# ---------------------------------------------------------------------------- many files


@pytest.mark.parametrize("jobs", [1, 2])
def test_many_files_one_bad(tmp_path: Path, model, jobs: int) -> None:
    model.save(tmp_path / "m.npz")
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    names = []
    for i in range(3):
        make_las(tiles / f"t{i}.laz", "1.4", 6, n=2000 + i, offsets=(0.0, 0.0, 0.0))
        names.append(f"t{i}.laz")
    np.save(tiles / "t3.npy", RNG.uniform(-190, 190, (1000, 3)))
    names.append("t3.npy")
    bad = tiles / "bad.laz"
    bad.write_bytes((tiles / "t0.laz").read_bytes()[:3000])  # truncated compressed stream
    names.insert(2, "bad.laz")
    fixed = tmp_path / "fixed"
    p = subprocess.run(
        [sys.executable, "-m", "clinterp", "correct", "-m", str(tmp_path / "m.npz"),
         *[str(tiles / n) for n in names], "-O", str(fixed), "-j", str(jobs),
         "--outside", "clamp"],
        capture_output=True, text=True, timeout=300,
    )
    assert p.returncode == 1, p.stderr
    assert f"1 of 5 files failed: {bad}" in p.stderr
    assert f"FAILED  {bad}" in p.stdout
    assert p.stdout.count("ok      ") == 4 and "4 of 5 files corrected" in p.stdout
    assert sorted(x.name for x in fixed.iterdir()) == sorted(n for n in names if n != "bad.laz")
    for n in names:
        if n == "bad.laz":
            continue
        single = tmp_path / f"single-{n}"
        cio.correct_file(model, tiles / n, single, outside="clamp")
        assert (fixed / n).read_bytes() == single.read_bytes(), n
    assert laspy.read(str(fixed / "t1.laz")).header.point_count == 2001


def test_many_files_api_validation(tmp_path: Path, model) -> None:
    np.save(tmp_path / "a.npy", np.zeros((3, 3)))
    (tmp_path / "sub").mkdir()
    np.save(tmp_path / "sub" / "a.npy", np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"would both be written to"):
        cio.correct_files(model, [tmp_path / "a.npy", tmp_path / "sub" / "a.npy"],
                          tmp_path / "o")
    with pytest.raises(ValueError, match=r"is the input file; pass in_place=True"):
        cio.correct_files(model, [tmp_path / "a.npy"], tmp_path)
    with pytest.raises(ValueError, match=r"jobs must be a positive int, got 0"):
        cio.correct_files(model, [tmp_path / "a.npy"], tmp_path / "o", jobs=0)
    with pytest.raises(TypeError, match=r"model must be a DistortionModel"):
        cio.correct_files(object(), [tmp_path / "a.npy"], tmp_path / "o")
    with pytest.raises(FileNotFoundError, match=r"input '.*nope.las' does not exist"):
        cio.correct_files(model, [tmp_path / "nope.las"], tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_cli_copc_output_is_one_line(tmp_path: Path, model) -> None:
    model.save(tmp_path / "m.npz")
    src = Path(__file__).parent / "data" / "las" / "simple.copc.laz"
    p = subprocess.run([sys.executable, "-m", "clinterp", "correct", "-m",
                        str(tmp_path / "m.npz"), str(src), str(tmp_path / "o.copc.laz")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 1
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "writing COPC (.copc.laz) is not supported" in lines[0]
    assert "write .laz instead" in lines[0] and "Traceback" not in p.stderr
    assert list(tmp_path.iterdir()) == [tmp_path / "m.npz"]


# ------------------------------------------------------------------------ a full disk


class _FullDisk:
    """An output file on a device with ``room[0]`` bytes left: a write past it fails with
    ENOSPC (so does ``os.copy_file_range``, which the LAS writer uses: see the test)."""

    def __init__(self, f, room: list[int]) -> None:
        self._f, self._room = f, room

    def write(self, data) -> int:
        n = len(data) if isinstance(data, (bytes, str)) else memoryview(data).nbytes
        _take(self._room, n)
        return self._f.write(data)

    def __getattr__(self, name: str):
        return getattr(self._f, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._f.close()


def _take(room: list[int], n: int) -> None:
    import errno

    if n > room[0]:
        raise OSError(errno.ENOSPC, "No space left on device")
    room[0] -= n


@pytest.mark.parametrize("ext", [".npy", ".xyz", ".ply", ".las"])
def test_full_disk_is_one_line_and_leaves_nothing(tmp_path: Path, model, monkeypatch, capsys,
                                                  ext: str) -> None:
    """The disk fills up mid-file: the command says so in one line (exit 1), and neither the
    output nor its temporary file is left; the input is untouched."""
    from clinterp import cli
    from clinterp.io import _base, las, npy, ply, text

    real, real_copy = _base.open_output, os.copy_file_range
    room = [200_000]

    def small(path, mode="b", **kw):
        return _FullDisk(real(path, mode, **kw), room)

    def copy(src: int, dst: int, count: int, *args) -> int:  # the LAS writer's record copy
        _take(room, count)
        return real_copy(src, dst, count, *args)

    for mod in (_base, las, npy, ply, text):
        monkeypatch.setattr(mod, "open_output", small)
    monkeypatch.setattr(os, "copy_file_range", copy)
    x = RNG.uniform(-190, 190, (100_000, 3))
    src = tmp_path / f"in{'.las' if ext == '.las' else '.npy'}"
    if ext == ".las":
        make_las(src, "1.2", 1, n=100_000, offsets=(0.0, 0.0, 0.0))
    else:
        np.save(src, x)
    before = src.read_bytes()
    model_path = tmp_path / "m.npz"
    model.save(model_path)
    rc = cli.main(["correct", "-m", str(model_path), str(src), str(tmp_path / f"out{ext}"),
                   "--chunk", "10000", "--outside", "clamp"])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert err.strip().splitlines() == [
        f"clinterp correct: error: [Errno 28] No space left on device: '{tmp_path}/out{ext}'"
    ], err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([src.name, "m.npz"])
    assert src.read_bytes() == before
