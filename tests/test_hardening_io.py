"""Hostile input to the io layer: corrupt, truncated and foreign files (issue 12).

Oracles: the original file's points (read before it was damaged), the byte ranges a damage can
reach (a flipped byte of a fixed-size record changes that record only), and the error contract
of the io layer: a damaged file ends, within seconds, in a ``ValueError`` or ``OSError`` whose
message names the file (never a bare ``IndexError``/``KeyError``/``struct.error``/``EOFError``/
``UnicodeDecodeError``, a hang or a crash), or in a correct result; the command exits 1 with one
line on stderr.

The fuzz test reads in a worker process (``_Worker``), so that a hang (the deadline) or a crash
of the interpreter is a failure of the example rather than of the test session.

None of these carries the ``kernel`` mark: the models in this process are numpy classes, and
the command's subprocesses (the only kernels run here: its warm-up before a refusal) would
inherit Oclgrind's interposer in the Oclgrind pass. ``CLINTERP_FUZZ_EXAMPLES`` sets the
examples per format (100; thousands find rarer damage, at a few ms each).
"""

from __future__ import annotations

import json
import os
import re
import select
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plyfile import PlyData, PlyElement
from test_las import Identity, make_las

import clinterp
from clinterp import io as cio
from clinterp.io.las import parse_layout

RNG = np.random.default_rng(1212)
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}
ENV.pop("CLINTERP_DEBUG", None)
#: seconds a damaged file may take to end in an error or a result
DEADLINE = 10.0


class Counting(Identity):
    """The identity, counting the points it is given (0 proves a refusal came before any
    work)."""

    def __init__(self) -> None:
        super().__init__(np.zeros(3))
        self.seen = 0

    def correct(self, points, *, return_outside=False, **kw):
        self.seen += len(points)
        return super().correct(points, return_outside=return_outside, **kw)


def _assert_clean(exc: BaseException, path: Path) -> None:
    """``exc`` is an io-layer error that names ``path``."""
    assert isinstance(exc, (ValueError, OSError)), repr(exc)
    assert not isinstance(exc, UnicodeError), repr(exc)
    assert str(path) in str(exc), str(exc)


def _no_output(d: Path, name: str) -> None:
    assert not (d / name).exists()
    assert not list(d.glob(".*part*")), list(d.glob(".*part*"))


def _patched(src: Path, dst: Path, offset: int, fmt: str, value: float) -> Path:
    data = bytearray(src.read_bytes())
    struct.pack_into(fmt, data, offset, value)
    dst.write_bytes(bytes(data))
    return dst


def _refused(tmp_path: Path, f: Path, match: str, *, first: bool = True,
             **kw: Any) -> ValueError:
    """``f`` fails to read and to correct, at once, with a clean error naming it; no output
    appears and (``first``) the model never sees a point."""
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=match) as ei:
        cio.read_points(f)
    _assert_clean(ei.value, f)
    m = Counting()
    with pytest.raises(ValueError, match=match) as ei:
        cio.correct_file(m, f, tmp_path / ("out" + f.suffix), **kw)
    _assert_clean(ei.value, f)
    assert m.seen == 0 or not first
    assert time.monotonic() - t0 < 5
    _no_output(tmp_path, "out" + f.suffix)
    return ei.value


# ----------------------------------------------------------------------- LAS header counts


@pytest.mark.parametrize(("version", "offset", "fmt", "value", "match"), [
    ("1.2", 100, "<I", 0xFFFFFFFF, r"number of VLRs 4294967295: the \d+ bytes between the "
                                   r"header and the point data .* hold at most \d+"),
    ("1.4", 100, "<I", 0xFFFFFFFF, r"number of VLRs 4294967295"),
    ("1.4", 243, "<I", 0xFFFFFFFF, r"number of EVLRs 4294967295: the \d+ bytes from the first "
                                   r"EVLR .* hold at most \d+"),
    ("1.2", 96, "<I", 0xFFFFFFF0, r"offset to point data 4294967280 outside \[227, \d+\]"),
    ("1.4", 247, "<Q", 2**40, r"truncated LAS file: \d+ bytes hold 300 of the 1099511627776 "
                              r"point records"),
    ("1.4", 235, "<Q", 2**62, r"truncated LAS file: \d+ bytes, the header puts its first EVLR "
                              r"at byte 4611686018427387904"),
    # found by the fuzz test: X * scale overflowed to -inf, read as a coordinate
    ("1.2", 147, "<d", 1e300, r"scales \[0\.001, 0\.001, 1e\+300\] / offsets .* take int32 "
                              r"coordinates beyond the range of float64"),
], ids=["vlrs-1.2", "vlrs-1.4", "evlrs", "offset-to-points", "point-count", "evlr-offset",
        "scale"])
@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_las_header_counts_checked_against_the_size(tmp_path: Path, version: str, offset: int,
                                                    fmt: str, value: float, match: str,
                                                    ext: str) -> None:
    """Counts and offsets in the header are checked against the file's size before anything
    reads by them: a clear error naming the file and the field, at once."""
    src = make_las(tmp_path / f"ok{ext}", version, 6 if version == "1.4" else 1, n=300)
    if ext == ".laz" and "point records" in match:
        match = r"truncated LAZ file: the header announces 1099511627776 points"
    _refused(tmp_path, _patched(src, tmp_path / f"bad{ext}", offset, fmt, value), match)


def test_random_bytes_after_lasf_end_in_errors(tmp_path: Path) -> None:
    """``LASF`` and random bytes (with a known version, so that parsing goes on): a clean error
    for each, all within seconds."""
    rng = np.random.default_rng(5)
    t0 = time.monotonic()
    for i in range(60):
        data = bytearray(b"LASF" + rng.bytes(int(rng.integers(300, 4000))))
        data[24], data[25] = 1, i % 5
        struct.pack_into("<H", data, 94, (227, 227, 227, 235, 375)[i % 5])
        data[104] = i % 11 | (0x80 if i % 2 else 0)
        f = tmp_path / f"r{i}{'.laz' if i % 2 else '.las'}"
        f.write_bytes(bytes(data))
        with pytest.raises(ValueError) as ei:
            cio.read_points(f)
        _assert_clean(ei.value, f)
    assert time.monotonic() - t0 < 20


# ------------------------------------------------------------ more points than the file holds


@pytest.mark.parametrize(("version", "pf", "waveform", "what"), [
    ("1.4", 6, "", "the first EVLR"),
    ("1.3", 4, "internal", "the waveform data packets"),
], ids=["evlrs-follow", "waveform-follows"])
def test_las_claiming_more_points_is_truncated(tmp_path: Path, version: str, pf: int,
                                               waveform: str, what: str) -> None:
    """More point records than fit before what follows them (EVLRs, waveform packets) were
    read from those bytes and corrected without a word."""
    src = make_las(tmp_path / "ok.las", version, pf, n=300, waveform=waveform)
    offset, fmt = (247, "<Q") if version == "1.4" else (107, "<I")
    bad = _patched(src, tmp_path / "bad.las", offset, fmt, 305)
    _refused(tmp_path, bad, rf"truncated LAS file: the header announces 305 point records of "
                            rf"\d+ bytes from byte \d+, but {what} starts at byte \d+: room for "
                            r"300$")


@pytest.mark.parametrize("version", ["1.2", "1.4"])
def test_laz_claiming_more_points_is_truncated(tmp_path: Path, version: str) -> None:
    src = make_las(tmp_path / "ok.laz", version, 6 if version == "1.4" else 1, n=300)
    offset, fmt = (247, "<Q") if version == "1.4" else (107, "<I")
    # more than the chunk table's chunks hold: said before decoding
    _refused(tmp_path, _patched(src, tmp_path / "bad.laz", offset, fmt, 60_000),
             r"truncated LAZ file: the header announces 60000 points, its chunk table lists 1 "
             r"chunk\(s\) of 50000, which hold at most 50000")
    # within the last chunk: found when its data runs out
    _refused(tmp_path, _patched(src, tmp_path / "bad.laz", offset, fmt, 600),
             r"truncated or corrupted LAZ file: decoding its points 0\.\.599 of the 600 the "
             r"header announces failed")


# ----------------------------------------------------------------------- truncated records


@pytest.mark.parametrize("ext", [".las", ".laz"])
@pytest.mark.parametrize("version", ["1.2", "1.4"])
def test_truncated_point_data_is_named(tmp_path: Path, version: str, ext: str) -> None:
    """Cut anywhere in (or after) the point data: "truncated" and the file's name, and for the
    uncompressed records both counts."""
    src = make_las(tmp_path / f"ok{ext}", version, 6 if version == "1.4" else 1, n=300)
    lay = parse_layout(src)
    raw = src.read_bytes()
    for cut in np.unique(np.linspace(lay.offset_to_points, len(raw) - 1, 9).astype(int)):
        f = tmp_path / f"cut{ext}"
        f.write_bytes(raw[:cut])
        err = _refused(tmp_path, f, r"truncated")
        if ext == ".las" and cut < lay.points_end:
            assert re.search(r"truncated LAS file: \d+ bytes hold \d+ of the 300 point records",
                             str(err)), str(err)


# ------------------------------------------------------------------------------------ text


@pytest.mark.parametrize("header", [False, True], ids=["no-header", "header"])
def test_csv_byte_order_mark(tmp_path: Path, header: bool) -> None:
    """A UTF-8 byte-order mark is not part of the first line: a headerless file's first point
    is a point (it was taken as the header and copied uncorrected)."""
    xyz = RNG.uniform(-10, 10, (20, 3))
    f = tmp_path / "bom.csv"
    body = "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in xyz.tolist())
    f.write_bytes(b"\xef\xbb\xbf" + (("x,y,z\n" if header else "") + body).encode())
    np.testing.assert_array_equal(cio.read_points(f), xyz)

    class Plus(Identity):
        def correct(self, points, *, return_outside=False, **kw):
            p = np.asarray(points, np.float64) + 1.0
            return (p, 0) if return_outside else p

    res = cio.correct_file(Plus(np.zeros(3)), f, tmp_path / "out.csv")
    assert res.n_points == 20
    out = (tmp_path / "out.csv").read_bytes()
    assert out.startswith(b"\xef\xbb\xbf" + (b"x,y,z\n" if header else b""))  # kept
    np.testing.assert_array_equal(cio.read_points(tmp_path / "out.csv"), xyz + 1.0)


@pytest.mark.parametrize("line", [3, 5000], ids=["first-block", "later-chunk"])
def test_csv_undecodable_byte_names_the_line(tmp_path: Path, line: int) -> None:
    lines = [f"{i}.5,{i}.25,{i}.125\n".encode() for i in range(6000)]
    lines[line - 1] = b"7,\xff8,9\n"
    f = tmp_path / "bad.csv"
    f.write_bytes(b"".join(lines))
    # found where the stream reaches it (points before it may have been corrected)
    _refused(tmp_path, f, rf"bad\.csv: line {line} is not UTF-8 text \(byte 0xff at column "
                          r"3\); expected UTF-8 or ASCII text", chunk=100, first=line < 100)


# ------------------------------------------------------------------------------------- npy


@pytest.mark.parametrize(("content", "match"), [
    (b"", r"empty file \(0 bytes\), expected a \.npy array"),
    (b"PK\x03\x04 a zip", r"not a \.npy file \(it does not start with the \\x93NUMPY magic"),
    ("cut", r"truncated \.npy file: \d+ bytes hold 7 of the 10 rows its header announces "
            r"\(shape \(10, 3\), float64: \d+ bytes needed\)"),
    ("header", r"not a readable \.npy array \(bad header: "),
], ids=["empty", "foreign", "truncated", "header-cut"])
def test_npy_damage_is_named(tmp_path: Path, content: Any, match: str) -> None:
    f = tmp_path / "a.npy"
    np.save(f, RNG.uniform(-1, 1, (10, 3)))
    raw = f.read_bytes()
    f.write_bytes(raw[:-60] if content == "cut" else raw[:30] if content == "header"
                  else content)
    _refused(tmp_path, f, match)


# ------------------------------------------------------------------------------------- PLY


@pytest.mark.parametrize("text", [False, True], ids=["binary", "ascii"])
def test_ply_damage_is_named(tmp_path: Path, text: bool) -> None:
    """A byte that is not ASCII in the header (plyfile's bare UnicodeDecodeError), and in ascii
    data a coordinate that is not a number, with its line."""
    f = tmp_path / "a.ply"
    v = np.zeros(5, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    PlyData([PlyElement.describe(v, "vertex")], text=text).write(str(f))
    raw = f.read_bytes()
    at = raw.index(b"element vertex")
    f.write_bytes(raw[:at] + b"\xe9" + raw[at + 1:])
    _refused(tmp_path, f, r"a\.ply: bad PLY header: not ASCII text \(byte 0xe9 on line 3\)")
    f.write_bytes(raw.replace(b"element vertex 5", b"element vertex -5"))  # plyfile takes it
    _refused(tmp_path, f, r"bad PLY header \(element 'vertex' has a negative count, -5\)")
    if text:
        lines = raw.split(b"\n")
        end = lines.index(b"end_header")
        lines[end + 3] = b"0 zero 0"
        f.write_bytes(b"\n".join(lines))
        _refused(tmp_path, f, rf"a\.ply: non-numeric vertex coordinate on line {end + 4}$")


# ------------------------------------------------------------------ outside="nan" outputs


class NanOutside(Identity):
    """The identity, with NaN for the points whose x > 50 under ``outside="nan"``."""

    def correct(self, points, *, outside="extrapolate", return_outside=False, **kw):
        p = np.array(points, dtype=np.result_type(points, np.float32))
        out = p[:, 0] > 50
        if outside == "nan":
            p[out] = np.nan
        return (p, int(out.sum())) if return_outside else p


def _int_ply(path: Path, xyz: np.ndarray, kind: str = "i4") -> Path:
    v = np.empty(len(xyz), dtype=[("x", kind), ("y", kind), ("z", kind)])
    v["x"], v["y"], v["z"] = np.rint(xyz).T
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))
    return path


@pytest.mark.parametrize(("src_ext", "out_ext", "match"), [
    (".npy", ".las", r"outside='nan' cannot be stored in LAS/LAZ integer coordinates"),
    (".npy", ".laz", r"outside='nan' cannot be stored in LAS/LAZ integer coordinates"),
    (".las", ".las", r"outside='nan' cannot be stored in LAS/LAZ integer coordinates"),
    (".laz", ".las", r"outside='nan' cannot be stored in LAS/LAZ integer coordinates"),
    ("int.ply", ".ply", r"outside='nan' cannot be stored in this PLY file's integer coordinates "
                        r"\(x int32, y int32, z int32; "),
    ("short.ply", ".ply", r"integer coordinates \(x int16, y int16, z int16; "),
], ids=["npy-las", "npy-laz", "las-las", "laz-las", "int-ply", "short-ply"])
def test_nan_into_integer_coordinates_is_refused_first(tmp_path: Path, src_ext: str,
                                                       out_ext: str, match: str) -> None:
    """NaN has no integer encoding: refused before the output is created or a point is
    corrected, naming the format and the alternatives (it wrote NaN offsets, INT32_MIN and
    -2147483648 coordinates)."""
    xyz = RNG.uniform(0, 100, (200, 3))
    if src_ext.endswith(".ply"):
        src = _int_ply(tmp_path / src_ext, xyz, "i4" if src_ext == "int.ply" else "i2")
    elif src_ext == ".npy":
        src = tmp_path / "in.npy"
        np.save(src, xyz)
    else:
        src = make_las(tmp_path / f"in{src_ext}", "1.2", 1, n=200, offsets=(0.0, 0.0, 0.0))
    m = Counting()
    with pytest.raises(ValueError, match=match + r".*outside='clamp', outside='extrapolate' or "
                                                 r"outside='raise', or "
                                                 r"write a float format") as ei:
        cio.correct_file(m, src, tmp_path / f"out{out_ext}", outside="nan")
    assert str(tmp_path / f"out{out_ext}") in str(ei.value)
    assert m.seen == 0
    _no_output(tmp_path, f"out{out_ext}")


@pytest.mark.parametrize(("src_ext", "out_ext"), [
    (".npy", ".npy"), (".npy", ".ply"), (".npy", ".csv"), (".ply", ".ply"), ("int.ply", ".npy"),
    (".las", ".npy"), (".las", ".xyz"),
])
def test_nan_into_float_coordinates_is_kept(tmp_path: Path, src_ext: str, out_ext: str) -> None:
    xyz = np.rint(RNG.uniform(0, 100, (200, 3)))
    if src_ext == "int.ply":
        src = _int_ply(tmp_path / "int.ply", xyz)
    elif src_ext == ".ply":
        src = tmp_path / "in.ply"
        cio.write_points(src, xyz.astype(np.float32))
    elif src_ext == ".npy":
        src = tmp_path / "in.npy"
        np.save(src, xyz)
    else:
        src = make_las(tmp_path / "in.las", "1.2", 1, n=200, offsets=(0.0, 0.0, 0.0))
        xyz = cio.read_points(src)
    dst = tmp_path / f"out{out_ext}"
    res = cio.correct_file(NanOutside(np.zeros(3)), src, dst, outside="nan")
    out = xyz[:, 0] > 50
    assert res.n_outside == out.sum() > 0
    if out_ext == ".npy":
        got = np.load(dst)
    elif out_ext == ".ply":
        v = PlyData.read(str(dst))["vertex"].data
        got = np.stack([v["x"], v["y"], v["z"]], axis=1)
    else:
        lines = dst.read_text().splitlines()[1 if out_ext == ".csv" else 0:]  # x,y,z header
        rows = [ln.replace(",", " ").split() for ln in lines]
        got = np.array(rows, dtype=np.float64)
    assert np.isnan(got[out]).all()
    np.testing.assert_array_equal(got[~out], xyz[~out].astype(got.dtype))


# ----------------------------------------------------------------------------- the command


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("model")
    lo, hi = np.array([-200.0, -200.0, -200.0]), np.array([200.0, 200.0, 200.0])
    truth = RNG.uniform(lo, hi, (400, 3))
    measured = truth + 0.01 * np.sin(truth / 50)
    f = d / "cal.npz"
    clinterp.fit_distortion(measured, truth, 2, box=(lo, hi)).save(f)
    return f


def _cli_case(d: Path, case: str) -> tuple[list[str], str]:
    """Arguments of ``clinterp correct`` after the model, and what the one line says."""
    if case == "vlrs":
        src = _patched(make_las(d / "ok.las", "1.2", 1, n=50), d / "in.las", 100, "<I",
                       0xFFFFFFFF)
        return [str(src), str(d / "out.las")], r"in\.las: .*number of VLRs 4294967295"
    if case == "random":
        rng = np.random.default_rng(0)
        data = bytearray(b"LASF" + rng.bytes(3000))
        data[24], data[25] = 1, 4
        struct.pack_into("<H", data, 94, 375)
        (d / "in.las").write_bytes(bytes(data))
        return [str(d / "in.las"), str(d / "out.las")], r"in\.las: not a readable LAS/LAZ file"
    if case == "more-points":
        src = _patched(make_las(d / "ok.las", "1.4", 6, n=50), d / "in.las", 247, "<Q", 52)
        return [str(src), str(d / "out.las")], r"in\.las: truncated LAS file: .* announces 52 "
    if case == "truncated":
        raw = make_las(d / "ok.las", "1.2", 1, n=50).read_bytes()
        (d / "in.las").write_bytes(raw[:-7])
        return [str(d / "in.las"), str(d / "out.las")], \
            r"in\.las: truncated LAS file: \d+ bytes hold 49 of the 50 point records"
    if case == "csv-utf8":
        (d / "in.csv").write_bytes(b"1,2,3\n4,5\xe96\n")
        return [str(d / "in.csv"), str(d / "out.csv")], r"in\.csv: line 2 is not UTF-8 text"
    if case == "empty-npy":
        (d / "in.npy").write_bytes(b"")
        return [str(d / "in.npy"), str(d / "out.npy")], r"in\.npy: empty file \(0 bytes\)"
    if case == "nan-las":
        np.save(d / "in.npy", RNG.uniform(-100, 100, (30, 3)))
        return [str(d / "in.npy"), str(d / "out.las"), "--outside", "nan"], \
            r"out\.las': --outside nan cannot be stored in LAS/LAZ .*--outside clamp"
    assert case == "nan-ply"
    _int_ply(d / "in.ply", RNG.uniform(-100, 100, (30, 3)))
    return [str(d / "in.ply"), str(d / "out.ply"), "--outside", "nan"], \
        r"out\.ply': --outside nan cannot be stored in this PLY file's integer coordinates"


@pytest.mark.parametrize("case", ["vlrs", "random", "more-points", "truncated", "csv-utf8",
                                  "empty-npy", "nan-las", "nan-ply"])
def test_command_says_one_line(tmp_path: Path, model_file: Path, case: str) -> None:
    args, pattern = _cli_case(tmp_path, case)
    r = subprocess.run([sys.executable, "-m", "clinterp", "correct", "-m", str(model_file),
                        *args], capture_output=True, text=True, env=ENV, timeout=120)
    assert r.returncode == 1, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert re.search(r"^clinterp correct: error: .*" + pattern, lines[0]), lines[0]
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(("out", ".out"))]


# ------------------------------------------------------------------------------ fuzzing

_WORKER = r'''
import json, sys, traceback
import numpy as np
from clinterp import io as cio


class Identity:
    def correct(self, points, *, outside="extrapolate", return_outside=False, **kw):
        p = np.array(points)
        return (p, 0) if return_outside else p


def attempt(fn, *names):
    try:
        return {"ok": True, "value": fn()}
    except BaseException as exc:  # noqa: BLE001 - everything is reported to the test
        msg = str(exc)
        return {"ok": False, "type": f"{type(exc).__module__}.{type(exc).__qualname__}",
                "message": msg, "clean": isinstance(exc, (ValueError, OSError))
                and not isinstance(exc, UnicodeError) and any(n in msg for n in names),
                "traceback": traceback.format_exc()}


def read(path, dump):
    xyz = cio.read_points(path)
    np.save(dump, xyz)
    return len(xyz)


print(json.dumps({"ready": True}), flush=True)  # after the imports
for line in sys.stdin:
    req = json.loads(line)
    src, out, dump = req["src"], req["out"], req["dump"]
    res = {"read": attempt(lambda: read(src, dump), src)}
    if res["read"]["ok"]:
        res["correct"] = attempt(lambda: cio.correct_file(
            Identity(), src, out, chunk=64, backend="numpy", progress=False,
            normals=False).n_points, src, out)
        if res["correct"]["ok"]:
            res["reread"] = attempt(lambda: len(cio.read_points(out)), out)
    print(json.dumps(res), flush=True)
'''


class _Worker:
    """A Python process that reads the files it is sent, one at a time, each with a deadline."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None

    def _start(self) -> subprocess.Popen:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = proc = subprocess.Popen(
                [sys.executable, "-c", _WORKER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL, env=ENV, text=True, bufsize=1)
            assert proc.stdout is not None
            ready, _, _ = select.select([proc.stdout], [], [], 120)  # the imports
            assert ready and json.loads(proc.stdout.readline()) == {"ready": True}
        return self.proc

    def run(self, src: Path, out: Path, dump: Path) -> dict[str, Any]:
        proc = self._start()
        assert proc.stdin is not None and proc.stdout is not None
        proc.stdin.write(json.dumps({"src": str(src), "out": str(out), "dump": str(dump)})
                         + "\n")
        proc.stdin.flush()
        t0 = time.monotonic()
        ready, _, _ = select.select([proc.stdout], [], [], DEADLINE)
        if not ready:
            self.stop()
            pytest.fail(f"reading {src.name} did not end within {DEADLINE:.0f} s (a hang)")
        line = proc.stdout.readline()
        if not line:
            rc = proc.wait()
            self.proc = None
            pytest.fail(f"the reader crashed on {src.name} (exit status {rc})")
        assert time.monotonic() - t0 < DEADLINE
        return json.loads(line)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.proc = None


@pytest.fixture(scope="module")
def worker() -> Any:
    w = _Worker()
    yield w
    w.stop()


@pytest.mark.parametrize("chunk_size", [167_822_160, 738_197_584])
def test_laz_huge_chunk_size(tmp_path: Path, worker: _Worker, chunk_size: int) -> None:
    """Found by the fuzz test: a chunk size of 1.7e8 in the LASzip VLR (one flipped byte) over
    150 points made lazrs's parallel decompressor allocate 5 GB and take 3.5 s per read; one of
    7.4e8 made lazrs abort the process (26 GB); with the point count damaged to match, the
    reader asked numpy for 24 GB. Read in the worker process: an abort fails the test, not the
    session."""
    src = make_las(tmp_path / "ok.laz", "1.4", 6, n=150)
    laszip = next(v for v in parse_layout(src).vlrs if v.user_id == b"laszip encoded")
    bad = _patched(src, tmp_path / "big.laz", laszip.data_start + 12, "<I", chunk_size)
    t0 = time.monotonic()
    res = worker.run(bad, tmp_path / "o.laz", tmp_path / "dump.npy")
    assert time.monotonic() - t0 < 3
    assert res["read"]["ok"] and res["correct"]["ok"] and res["reread"]["ok"], res
    np.testing.assert_array_equal(np.load(tmp_path / "dump.npy"), cio.read_points(src))
    np.testing.assert_array_equal(cio.read_points(tmp_path / "o.laz"), cio.read_points(src))
    assert parse_layout(tmp_path / "o.laz").laszip == parse_layout(bad).laszip  # kept
    # and a header that claims that many points: the data runs out, not the memory
    worse = _patched(bad, tmp_path / "worse.laz", 247, "<Q", chunk_size)
    r = worker.run(worse, tmp_path / "o2.laz", tmp_path / "dump.npy")["read"]
    assert not r["ok"] and r["clean"], r
    assert re.search(rf"truncated or corrupted LAZ file: decoding its points 0\.\.\d+ of the "
                     rf"{chunk_size} the header announces failed", r["message"]), r["message"]


class Specimen:
    """A valid file and what a damage to each of its bytes may change.

    ``count_from``: damage at or after this offset leaves the number of points as it is (the
    count lives in the header before it; None: any damage may change it, as in text).
    ``records``: ``(start, size, n)`` of fixed-size point records (a damaged byte changes its
    record's point only; outside them and after ``count_from``, no point changes), or None.
    ``lines``: a text format (a cut may shorten the last line's number and still be valid).
    ``hot``: ``[start, stop)`` byte ranges of the structure (header fields, record headers),
    where a third of the flips go.
    """

    def __init__(self, name: str, data: bytes, xyz: np.ndarray, *, count_from: int | None,
                 records: tuple[int, int, int] | None = None, lines: bool = False,
                 hot: list[tuple[int, int]] | None = None) -> None:
        self.name, self.data, self.xyz = name, data, xyz
        self.count_from, self.records, self.lines = count_from, records, lines
        self.hot = [(a, b) for a, b in hot or [(0, 400)] if a < min(b, len(data))]


def _ply(path: Path, n: int, *, text: bool) -> None:
    xyz = RNG.uniform(-100, 100, (n, 3))
    v = np.empty(n, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("nx", "f4"), ("ny", "f4"),
                           ("nz", "f4"), ("red", "u1"), ("label", "i4")])
    v["x"], v["y"], v["z"] = xyz.T
    for c in ("nx", "ny", "nz"):
        v[c] = RNG.standard_normal(n)
    v["red"] = RNG.integers(0, 256, n)
    v["label"] = RNG.integers(-5, 5, n)
    faces = np.empty(5, dtype=[("vertex_indices", "O"), ("flag", "u1")])
    for i in range(5):
        faces["vertex_indices"][i] = RNG.integers(0, n, 3).astype(np.int32)
    faces["flag"] = np.arange(5)
    cam = np.array([(1.0, 2.0)], dtype=[("fx", "f8"), ("fy", "f8")])
    PlyData([PlyElement.describe(cam, "camera"), PlyElement.describe(v, "vertex"),
             PlyElement.describe(faces, "face")], text=text, byte_order="<").write(str(path))


def _build(kind: str, d: Path) -> Specimen:
    n = 150
    xyz = RNG.uniform(-100, 100, (n, 3))
    if kind == "npy":
        p = d / "a.npy"
        cio.write_points(p, xyz)
        raw = p.read_bytes()
        start = len(raw) - 24 * n
        return Specimen(p.name, raw, xyz, count_from=start, records=(start, 24, n))
    if kind == "csv":
        p = d / "a.csv"
        cio.write_points(p, xyz)  # with an x,y,z header row
    elif kind == "xyz":  # whitespace, no header, a comment and an extra column
        p = d / "a.xyz"
        p.write_text("# scan 7\n" + "".join(f"{a!r} {b!r} {c!r} {i}\n"
                                            for i, (a, b, c) in enumerate(xyz.tolist())))
    elif kind in ("ply-binary", "ply-ascii"):
        p = d / "a.ply"
        _ply(p, n, text=kind == "ply-ascii")
    elif kind in ("las", "las12", "laz"):
        p = d / ("a.laz" if kind == "laz" else "a.las")
        make_las(p, "1.2" if kind == "las12" else "1.4", 1 if kind == "las12" else 6, n=n)
    else:  # pragma: no cover
        raise AssertionError(kind)
    raw = p.read_bytes()
    xyz = cio.read_points(p)
    if kind in ("csv", "xyz"):
        return Specimen(p.name, raw, xyz, count_from=None, lines=True)
    if kind.startswith("ply"):
        head = raw.index(b"end_header\n") + len(b"end_header\n")
        if kind == "ply-ascii":
            return Specimen(p.name, raw, xyz, count_from=head, lines=True)
        rec = 8 * 3 + 4 * 3 + 1 + 4
        return Specimen(p.name, raw, xyz, count_from=head, records=(head + 16, rec, n))
    lay = parse_layout(p)
    # the header's counts, offsets, format and record length, the VLR and EVLR headers, the
    # LASzip VLR, the start of the compressed stream (the chunk table's offset) and the table
    hot = [(94, 131), (227, lay.header_size)] + [(r.start, r.data_start) for r in lay.vlrs] + \
        [(r.start, r.data_start) for r in lay.evlrs]
    if kind == "laz":
        laszip = next(r for r in lay.vlrs if r.user_id == b"laszip encoded")
        (table,) = struct.unpack_from("<q", raw, lay.offset_to_points)
        hot += [(laszip.data_start, laszip.start + laszip.size),
                (lay.offset_to_points, lay.offset_to_points + 8), (table, lay.points_end)]
        return Specimen(p.name, raw, xyz, count_from=lay.header_size, hot=hot)
    return Specimen(p.name, raw, xyz, count_from=lay.header_size,
                    records=(lay.offset_to_points, lay.record_length, n), hot=hot)


_KINDS = ["npy", "csv", "xyz", "ply-binary", "ply-ascii", "las", "las12", "laz"]


@st.composite
def _damage(draw: Any, spec: Specimen) -> tuple[int | None, list[tuple[int, int]]]:
    """A cut offset (or None) and ``(offset, xor mask)`` byte flips: a third anywhere, a third
    in the first 400 bytes (headers, VLRs), a third in the specimen's structure fields."""
    size = len(spec.data)
    cut = draw(st.one_of(st.none(), st.integers(0, size - 1)))
    hot = st.sampled_from(spec.hot).flatmap(lambda r: st.integers(r[0], min(r[1], size) - 1))
    pos = st.one_of(st.integers(0, min(size, 400) - 1), st.integers(0, size - 1), hot)
    flips = draw(st.lists(st.tuples(pos, st.integers(1, 255)), max_size=4,
                          min_size=0 if cut is not None else 1))
    return cut, flips


def _check_result(spec: Specimen, cut: int | None, flips: list[tuple[int, int]],
                  got: np.ndarray) -> None:
    """A damaged file that read without an error gave the points it holds."""
    n = len(spec.xyz)
    assert got.ndim == 2 and got.shape[1] == 3 and np.isfinite(got).all()
    if cut is not None and not flips:
        if spec.lines:  # whole lines may be gone; a number on the last may be shorter
            k = len(got)
            assert 1 <= k <= n
            np.testing.assert_array_equal(got[: k - 1], spec.xyz[: k - 1])
        else:  # a cut binary file reads only when the cut took nothing the points need
            np.testing.assert_array_equal(got, spec.xyz)
        return
    if cut is not None or spec.count_from is None:
        return
    if any(p < spec.count_from for p, _ in flips):
        return
    assert len(got) == n, f"{len(got)} points read, the file holds {n}"
    if spec.records is None:
        return
    start, size, m = spec.records
    hit = {(p - start) // size for p, _ in flips if start <= p < start + size * m}
    keep = np.setdiff1d(np.arange(n), sorted(hit))
    np.testing.assert_array_equal(got[keep], spec.xyz[keep])


@pytest.mark.parametrize("kind", _KINDS)
def test_damaged_files_end_cleanly(tmp_path: Path, worker: _Worker, kind: str) -> None:
    """Every format, cut at random offsets and with random bytes flipped: a clean error naming
    the file, or the points it holds; never a hang, a crash or a bare low-level exception."""
    spec = _build(kind, tmp_path)
    examples = int(os.environ.get("CLINTERP_FUZZ_EXAMPLES", "100"))

    @settings(max_examples=examples, deadline=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(damage=_damage(spec))
    def check(damage: tuple[int | None, list[tuple[int, int]]]) -> None:
        cut, flips = damage
        data = bytearray(spec.data if cut is None else spec.data[:cut])
        for p, mask in flips:
            if p < len(data):
                data[p] ^= mask
        d = tmp_path / "case"
        d.mkdir(exist_ok=True)
        for f in d.iterdir():
            f.unlink()
        src = d / spec.name
        src.write_bytes(bytes(data))
        out = d / ("out" + Path(spec.name).suffix)
        res = worker.run(src, out, d / "dump.npy")
        r = res["read"]
        if not r["ok"]:
            assert r["clean"], f"{r['type']}: {r['message']}\n{r['traceback']}"
            return
        _check_result(spec, cut, flips, np.load(d / "dump.npy"))
        c = res["correct"]
        if not c["ok"]:
            assert c["clean"], f"{c['type']}: {c['message']}\n{c['traceback']}"
            return
        assert c["value"] == r["value"]
        rr = res["reread"]
        assert rr["ok"] and rr["value"] == r["value"], rr

    check()
