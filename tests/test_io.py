"""Point-cloud readers/writers and streaming correction (clinterp.io).

Oracles: the files are made and read back with the format libraries themselves (plyfile, laspy,
numpy.save/np.load, plain text), and corrected coordinates are compared with
``DistortionModel.correct`` on the same coordinates (and, for the streaming layer, with an exact
affine map computed in numpy).
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import laspy
import numpy as np
import pytest
from conftest import size
from plyfile import PlyData, PlyElement

import clinterp
from clinterp import io as pc
from clinterp.errors import OutsideDomainError

RNG = np.random.default_rng(20261212)


def _warp(p: np.ndarray) -> np.ndarray:
    """A smooth EM-tracker-like distortion (mm): radial growth and a gentle swirl."""
    r2 = (p**2).sum(axis=1, keepdims=True) / 200.0**2
    swirl = np.stack([-p[:, 1], p[:, 0], np.zeros(len(p))], axis=1) * 0.01
    return p * (1 + 0.02 * r2) + swirl + np.array([0.5, -0.3, 0.2])


@pytest.fixture(scope="module")
def model() -> clinterp.DistortionModel:
    truth = RNG.uniform(-200, 200, (600, 3))
    return clinterp.fit_distortion(_warp(truth), truth, degree=3)


def _points(n: int, dtype: type = np.float64) -> np.ndarray:
    return _warp(RNG.uniform(-190, 190, (n, 3))).astype(dtype)


def _affine(p: np.ndarray) -> np.ndarray:
    """``A p + b`` row by row (elementwise, so the result does not depend on the chunking)."""
    A, b = Affine.A, Affine.b
    return p[:, :1] * A[:, 0] + p[:, 1:2] * A[:, 1] + p[:, 2:3] * A[:, 2] + b


class Affine:
    """Exact stand-in model: ``p -> A p + b`` in float64 numpy (tests only the streaming)."""

    A = np.array([[1.0, 0.01, 0.0], [0.0, 0.99, 0.02], [0.03, 0.0, 1.01]])
    b = np.array([1.5, -2.0, 0.25])

    def __init__(self) -> None:
        self.calls: list[int] = []

    def correct(self, points, *, outside="extrapolate", return_outside=False, backend="opencl",
                device=None, chunk=None):
        self.calls.append(len(points))
        p = np.asarray(points)
        out = _affine(p.astype(np.float64)).astype(p.dtype)
        return (out, 0) if return_outside else out


def _no_leftovers(d: Path) -> None:
    left = [p.name for p in d.iterdir() if ".part" in p.name]
    assert not left, f"temporary files left behind: {left}"


# ---------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("ext", [".npy", ".csv", ".txt", ".xyz", ".ply"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32], ids=["f64", "f32"])
def test_round_trip_exact(tmp_path: Path, ext: str, dtype: type) -> None:
    xyz = _points(257, dtype)
    f = tmp_path / f"a{ext}"
    pc.write_points(f, xyz)
    back = pc.read_points(f)
    assert back.shape == (257, 3)
    # text keeps float32 as 9 significant digits and reads it back as float64
    np.testing.assert_array_equal(back.astype(dtype), xyz)
    if ext in (".npy", ".ply"):
        assert back.dtype == dtype
        with pc.open_cloud(f) as r:
            assert r.n == 257 and r.dtype == dtype
    _no_leftovers(tmp_path)


def test_npy_is_standard_and_ply_is_plyfile_readable(tmp_path: Path) -> None:
    xyz = _points(50, np.float32)
    pc.write_points(tmp_path / "a.npy", xyz)
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), xyz)
    pc.write_points(tmp_path / "a.ply", xyz)
    v = PlyData.read(str(tmp_path / "a.ply"))["vertex"]
    np.testing.assert_array_equal(np.stack([v["x"], v["y"], v["z"]], axis=1), xyz)
    pc.write_points(tmp_path / "a.csv", xyz.astype(np.float64))
    txt = (tmp_path / "a.csv").read_text().splitlines()
    assert txt[0] == "x,y,z"
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "a.csv", delimiter=",", skiprows=1),
                                  xyz.astype(np.float64))


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_las_round_trip_to_scale(tmp_path: Path, ext: str) -> None:
    xyz = _points(300)
    f = tmp_path / f"a{ext}"
    pc.write_points(f, xyz)
    las = laspy.read(str(f))
    assert las.header.point_count == 300
    np.testing.assert_allclose(las.header.scales, pc.NEW_LAS_SCALE)
    back = pc.read_points(f)
    assert np.abs(back - xyz).max() <= pc.NEW_LAS_SCALE / 2 * (1 + 1e-6)
    np.testing.assert_array_equal(back, np.stack([las.x, las.y, las.z], axis=1))


@pytest.mark.parametrize(
    ("text", "cols"),
    [
        ("1,2,3\n4,5,6\n", None),
        ("x,y,z\n1,2,3\n4,5,6\n", None),
        ("1 2 3\n  4   5 6\n", None),
        ("1;2;3\n4;5;6\n", None),
        ("1\t2\t3\n4\t5\t6\n", None),
        ("# a comment\n\nX Y Z\n1 2 3\n\n4 5 6\n", None),
        ("id,z,label,x,y\n7,3,a,1,2\n8,6,b,4,5\n", [3, 4, 1]),
        ("1.0e0, 2 , 3\r\n4,5,6\r\n", None),
    ],
    ids=["comma", "header", "spaces", "semicolon", "tab", "comments", "named-cols", "crlf"],
)
def test_text_reader_variants(tmp_path: Path, text: str, cols: list[int] | None) -> None:
    f = tmp_path / "a.txt"
    f.write_bytes(text.encode())
    np.testing.assert_array_equal(pc.read_points(f), [[1, 2, 3], [4, 5, 6]])
    with pc.open_cloud(f) as r:
        assert r.n == 2
        assert r.cols == (cols or [0, 1, 2])


def test_text_extra_columns_and_header_kept(tmp_path: Path) -> None:
    n = 101
    xyz = _points(n)
    labels = [f"pt{i}" for i in range(n)]
    inten = RNG.integers(0, 1000, n)
    lines = ["# scanner 7", "id;intensity;z;x;y;label"]
    xl = xyz.tolist()
    lines += [f"{i};{inten[i]};{xl[i][2]!r};{xl[i][0]!r};{xl[i][1]!r};{labels[i]}"
              for i in range(n)]
    src = tmp_path / "in.csv"
    src.write_text("\n".join(lines) + "\n")
    m = Affine()
    res = pc.correct_file(m, src, tmp_path / "out.csv", chunk=10)
    assert (res.n_points, res.chunks, res.input_format) == (n, 11, "text")
    out = (tmp_path / "out.csv").read_text().splitlines()
    assert out[:2] == lines[:2]
    rows = [r.split(";") for r in out[2:]]
    assert [r[0] for r in rows] == [str(i) for i in range(n)]
    assert [r[1] for r in rows] == [str(v) for v in inten]
    assert [r[5] for r in rows] == labels
    got = np.array([[float(r[3]), float(r[4]), float(r[2])] for r in rows])
    np.testing.assert_array_equal(got, _affine(xyz))


# ------------------------------------------------------------------- streaming correction


@pytest.mark.parametrize("chunk", [1, 7, 1000])
def test_chunking_does_not_change_results(tmp_path: Path, chunk: int) -> None:
    xyz = _points(123)
    np.save(tmp_path / "a.npy", xyz)
    m = Affine()
    res = pc.correct_file(m, tmp_path / "a.npy", tmp_path / "b.npy", chunk=chunk)
    assert res.chunks == -(-123 // chunk) and max(m.calls) <= chunk
    np.testing.assert_array_equal(np.load(tmp_path / "b.npy"), _affine(xyz))


@pytest.mark.kernel
@pytest.mark.parametrize("dtype", [np.float64, np.float32], ids=["f64", "f32"])
@pytest.mark.parametrize("ext_in", [".npy", ".csv", ".ply", ".las"])
@pytest.mark.parametrize("ext_out", [".npy", ".xyz", ".ply", ".laz"])
def test_correct_file_equals_model_correct(
    tmp_path: Path, model, dtype: type, ext_in: str, ext_out: str
) -> None:
    xyz = _points(size(400), dtype)
    src = tmp_path / f"in{ext_in}"
    pc.write_points(src, xyz)
    stored = pc.read_points(src)  # what the file holds (LAS: rounded to its scale)
    res = pc.correct_file(model, src, tmp_path / f"out{ext_out}", chunk=size(150, 40))
    expect = model.correct(stored)
    got = pc.read_points(tmp_path / f"out{ext_out}")
    assert res.n_points == len(xyz) and res.output_format == pc.file_format(f"x{ext_out}")
    assert got.dtype == (np.float32 if ext_out in (".npy", ".ply") and stored.dtype == np.float32
                         else np.float64)
    if ext_out == ".laz":
        assert np.abs(got - expect).max() <= pc.NEW_LAS_SCALE / 2 * (1 + 1e-6)
    elif ext_out == ".xyz" and expect.dtype == np.float32:
        np.testing.assert_array_equal(got.astype(np.float32), expect)
    else:
        np.testing.assert_array_equal(got, expect)


# ---------------------------------------------------------------------------------- PLY


def _make_ply(path: Path, n: int, *, text: bool, byte_order: str, coord: str = "f4") -> PlyData:
    xyz = _points(n, np.float64)
    v = np.empty(n, dtype=[("x", coord), ("y", coord), ("z", coord), ("red", "u1"),
                           ("green", "u1"), ("blue", "u1"), ("intensity", "f4"),
                           ("label", "i4")])
    for j, c in enumerate("xyz"):
        v[c] = xyz[:, j]
    for c in ("red", "green", "blue"):
        v[c] = RNG.integers(0, 256, n)
    v["intensity"] = RNG.random(n)
    v["label"] = RNG.integers(-5, 5, n)
    faces = np.empty(7, dtype=[("vertex_indices", "O"), ("flag", "u1")])
    for i in range(7):
        faces["vertex_indices"][i] = RNG.integers(0, n, 3 + i % 2).astype(np.int32)
    faces["flag"] = np.arange(7)
    cam = np.array([(1.0, 2.0)], dtype=[("fx", "f8"), ("fy", "f8")])
    ply = PlyData(
        [PlyElement.describe(cam, "camera"), PlyElement.describe(v, "vertex"),
         PlyElement.describe(faces, "face")],
        text=text, byte_order=byte_order, comments=["made by the clinterp tests"],
    )
    ply.write(str(path))
    return PlyData.read(str(path))


@pytest.mark.kernel
@pytest.mark.parametrize(
    ("text", "byte_order", "coord"),
    [(False, "<", "f4"), (False, ">", "f4"), (False, "<", "f8"), (True, "=", "f4")],
    ids=["binary-le-f4", "binary-be-f4", "binary-le-f8", "ascii-f4"],
)
def test_ply_attributes_survive(tmp_path: Path, model, text: bool, byte_order: str,
                                coord: str) -> None:
    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    n = size(200, 30)
    before = _make_ply(src, n, text=text, byte_order=byte_order, coord=coord)
    pc.correct_file(model, src, dst, chunk=size(64, 8))
    after = PlyData.read(str(dst))
    vb, va = before["vertex"].data, after["vertex"].data
    assert va.dtype == vb.dtype and len(va) == n
    xyz = np.stack([vb["x"], vb["y"], vb["z"]], axis=1)
    expect = model.correct(xyz.astype(np.float32 if coord == "f4" else np.float64))
    got = np.stack([va["x"], va["y"], va["z"]], axis=1)
    np.testing.assert_array_equal(got, expect.astype(got.dtype))
    for name in ("red", "green", "blue", "intensity", "label"):
        assert va[name].tobytes() == vb[name].tobytes(), name
    for el in ("camera", "face"):
        for prop in before[el].data.dtype.names:
            a, b = after[el].data[prop], before[el].data[prop]
            assert [np.asarray(x).tolist() for x in a] == [np.asarray(x).tolist() for x in b]
    assert after.comments == before.comments and after.text == before.text
    raw_in, raw_out = src.read_bytes(), dst.read_bytes()
    head = raw_in.index(b"end_header") + len(b"end_header\n")
    assert raw_out[:head] == raw_in[:head]
    if not text:  # everything but the coordinate bytes is identical
        assert len(raw_out) == len(raw_in)
        off = head + 16  # the camera element: 2 doubles
        rec = vb.dtype.itemsize
        mask = np.ones(len(raw_in), bool)
        for c in "xyz":
            o, sz = vb.dtype.fields[c][1], vb.dtype[c].itemsize
            idx = off + np.arange(n)[:, None] * rec + o + np.arange(sz)
            mask[idx.ravel()] = False
        a, b = np.frombuffer(raw_in, np.uint8), np.frombuffer(raw_out, np.uint8)
        assert (a[mask] == b[mask]).all()


def test_ply_bad_files(tmp_path: Path) -> None:
    f = tmp_path / "a.ply"
    v = np.zeros(5, dtype=[("x", "f4"), ("y", "f4")])
    PlyData([PlyElement.describe(v, "vertex")]).write(str(f))
    with pytest.raises(ValueError, match=r"lacks property 'z'"):
        pc.open_cloud(f)
    PlyData([PlyElement.describe(np.zeros(5, dtype=[("a", "f4")]), "other")]).write(str(f))
    with pytest.raises(ValueError, match=r"no 'vertex' element"):
        pc.open_cloud(f)
    pc.write_points(f, _points(10))
    f.write_bytes(f.read_bytes()[:-20])
    with pytest.raises(ValueError, match=r"truncated PLY file"):
        pc.open_cloud(f)
    f.write_bytes(b"not a ply at all\n")
    with pytest.raises(ValueError, match=r"not a PLY file"):
        pc.open_cloud(f)


# ---------------------------------------------------------------------------------- LAS


def _make_las(path: Path, n: int) -> laspy.LasData:
    hdr = laspy.LasHeader(point_format=3, version="1.2")
    hdr.scales = np.array([0.001, 0.001, 0.0005])
    hdr.offsets = np.array([1000.0, -2000.0, 10.0])
    hdr.system_identifier = "clinterp test rig"
    hdr.vlrs.append(laspy.VLR(user_id="clinterp", record_id=42, description="test vlr",
                              record_data=b"hello vlr"))
    las = laspy.LasData(hdr)
    xyz = _points(n) + hdr.offsets
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    las.intensity = RNG.integers(0, 65535, n)
    las.classification = RNG.integers(0, 20, n)
    las.return_number = RNG.integers(1, 4, n)
    las.gps_time = RNG.random(n) * 1e5
    las.red, las.green, las.blue = (RNG.integers(0, 65535, n) for _ in range(3))
    las.point_source_id = RNG.integers(0, 100, n)
    las.write(str(path))
    return laspy.read(str(path))


class OffsetAffine(Affine):
    """The affine map around the LAS offset (keeps corrected points near the data)."""

    c = np.array([1000.0, -2000.0, 10.0])

    def correct(self, points, **kw):
        p = np.asarray(points) - self.c
        r = super().correct(p, **kw)
        return (r[0] + self.c, r[1]) if isinstance(r, tuple) else r + self.c


@pytest.mark.parametrize(("ext_in", "ext_out"), [(".las", ".las"), (".laz", ".laz"),
                                                 (".laz", ".las"), (".las", ".laz")])
def test_las_fields_and_header_survive(tmp_path: Path, ext_in: str, ext_out: str) -> None:
    src, dst = tmp_path / f"in{ext_in}", tmp_path / f"out{ext_out}"
    before = _make_las(src, 500)
    m = OffsetAffine()
    pc.correct_file(m, src, dst, chunk=128)
    after = laspy.read(str(dst))
    hb, ha = before.header, after.header
    assert ha.point_count == 500
    np.testing.assert_array_equal(ha.scales, hb.scales)
    np.testing.assert_array_equal(ha.offsets, hb.offsets)
    assert (ha.version, ha.point_format.id) == (hb.version, hb.point_format.id)
    assert ha.system_identifier == hb.system_identifier
    assert [(v.user_id, v.record_id, v.record_data) for v in ha.vlrs
            if v.user_id == "clinterp"] == [("clinterp", 42, b"hello vlr")]
    # coordinates: the correction of the stored (scaled) values, rounded to the file's scale
    stored = np.stack([before.x, before.y, before.z], axis=1)
    expect = m.correct(stored)
    ints = np.rint((expect - hb.offsets) / hb.scales).astype(np.int64)
    np.testing.assert_array_equal(np.stack([after.X, after.Y, after.Z], axis=1), ints)
    for dim in before.point_format.dimension_names:
        if dim in ("X", "Y", "Z"):
            continue
        np.testing.assert_array_equal(after[dim], before[dim], err_msg=dim)
    np.testing.assert_allclose(ha.mins, ints.min(axis=0) * hb.scales + hb.offsets)
    np.testing.assert_allclose(ha.maxs, ints.max(axis=0) * hb.scales + hb.offsets)


def test_las_overflow_is_clear(tmp_path: Path) -> None:
    src = tmp_path / "in.las"
    _make_las(src, 20)

    class Far(Affine):
        def correct(self, points, **kw):
            return np.asarray(points) + 1e9, 0

    with pytest.raises(ValueError, match=r"do not fit the file's int32"):
        pc.correct_file(Far(), src, tmp_path / "out.las")
    assert not (tmp_path / "out.las").exists()
    _no_leftovers(tmp_path)


# ---------------------------------------------------------------- atomic output, in place


def test_failure_leaves_no_partial_output(tmp_path: Path) -> None:
    xyz = _points(100)
    np.save(tmp_path / "a.npy", xyz)
    (tmp_path / "old.ply").write_bytes(b"previous content")

    class Boom(Affine):
        def correct(self, points, **kw):
            if len(self.calls) == 3:
                raise KeyboardInterrupt
            return super().correct(points, **kw)

    for target in ("new.npy", "old.ply"):
        with pytest.raises(KeyboardInterrupt):
            pc.correct_file(Boom(), tmp_path / "a.npy", tmp_path / target, chunk=10)
    assert not (tmp_path / "new.npy").exists()
    assert (tmp_path / "old.ply").read_bytes() == b"previous content"
    _no_leftovers(tmp_path)


def test_in_place(tmp_path: Path) -> None:
    f = tmp_path / "a.ply"
    xyz = _points(40)
    pc.write_points(f, xyz)
    os.chmod(f, 0o640)
    with pytest.raises(ValueError, match=r"is the input file; pass in_place=True"):
        pc.correct_file(Affine(), f, f)
    with pytest.raises(ValueError, match=r"is the input file"):
        pc.correct_file(Affine(), f, tmp_path / "." / "a.ply")
    np.testing.assert_array_equal(pc.read_points(f), xyz)
    pc.correct_file(Affine(), f, f, in_place=True)
    np.testing.assert_array_equal(pc.read_points(f), _affine(xyz))
    assert f.stat().st_mode & 0o777 == 0o640
    _no_leftovers(tmp_path)


@pytest.mark.kernel
def test_outside_modes(tmp_path: Path, model) -> None:
    lo, hi = model.box
    xyz = _points(50)
    xyz[37] = hi + 10.0
    xyz[41] = lo - 5.0
    np.save(tmp_path / "a.npy", xyz)
    res = pc.correct_file(model, tmp_path / "a.npy", tmp_path / "b.npy", chunk=16)
    assert res.n_outside == 2
    res = pc.correct_file(model, tmp_path / "a.npy", tmp_path / "c.npy", outside="nan")
    got = np.load(tmp_path / "c.npy")
    assert np.isnan(got[[37, 41]]).all() and np.isfinite(np.delete(got, [37, 41], 0)).all()
    with pytest.raises(OutsideDomainError, match=r"the first at row 37") as ei:
        pc.correct_file(model, tmp_path / "a.npy", tmp_path / "d.npy", outside="raise", chunk=16)
    assert ei.value.first_index == 37
    assert not (tmp_path / "d.npy").exists()


# ------------------------------------------------------------------------------ bad input


def test_missing_and_unknown(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"input '.*nope.npy' does not exist"):
        pc.correct_file(Affine(), tmp_path / "nope.npy", tmp_path / "o.npy")
    np.save(tmp_path / "a.npy", _points(5))
    with pytest.raises(ValueError, match=r"output .*unknown point-cloud format '.obj'"):
        pc.correct_file(Affine(), tmp_path / "a.npy", tmp_path / "o.obj")
    (tmp_path / "a.e57").write_bytes(b"x")
    with pytest.raises(ValueError, match=r"input .*unknown point-cloud format '.e57'"):
        pc.correct_file(Affine(), tmp_path / "a.e57", tmp_path / "o.npy")
    with pytest.raises(ValueError, match=r"no extension"):
        pc.read_points(tmp_path / "noext")
    with pytest.raises(FileNotFoundError, match=r"output directory .* does not exist"):
        pc.correct_file(Affine(), tmp_path / "a.npy", tmp_path / "no" / "o.npy")
    with pytest.raises(TypeError, match=r"model must have a correct\(\) method"):
        pc.correct_file(object(), tmp_path / "a.npy", tmp_path / "o.npy")
    with pytest.raises(ValueError, match=r"chunk must be >= 1, got 0"):
        pc.correct_file(Affine(), tmp_path / "a.npy", tmp_path / "o.npy", chunk=0)
    with pytest.raises(TypeError, match=r"chunk must be an int, got float"):
        pc.correct_file(Affine(), tmp_path / "a.npy", tmp_path / "o.npy", chunk=1.5)
    with pytest.raises(ValueError, match=r"outside must be one of .* got 'wrap'"):
        pc.correct_file(Affine(), tmp_path / "a.npy", tmp_path / "o.npy", outside="wrap")
    with pytest.raises(TypeError, match=r"input must be a path .* got int"):
        pc.read_points(3, name="input")
    assert not list(tmp_path.glob("o.*"))


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        ("a.npy", np.zeros((4, 2)), r"expected an \(N, 3\) array of x y z, got shape \(4, 2\)"),
        ("a.npy", np.zeros(4), r"got shape \(4,\)"),
        ("a.npy", np.zeros((4, 3), np.int32), r"float32 or float64 coordinates, got dtype int32"),
        ("a.csv", "1,2\n3,4\n", r"expected at least 3 columns \(x y z\), line 1 has 2"),
        ("a.csv", "x,y,z\n1,2,3\n4,5\n", r"line 3 has 2 columns, expected 3 \(like line 2\)"),
        ("a.txt", "1 2 3\n4 five 6\n", r"line 2, column 2: cannot read 'five' as a number"),
        ("a.csv", "x,y,z,w\n1,2,3\n", r"header row has 4 columns but line 2 has 3"),
        ("a.xyz", "", r"no points found"),
        ("a.csv", "x,y,z\n", r"no points found"),
        ("a.las", b"LASF garbage", r"not a readable LAS/LAZ file"),
    ],
    ids=["npy-2col", "npy-1d", "npy-int", "csv-2col", "csv-ragged", "txt-word", "header",
         "empty", "header-only", "las-garbage"],
)
def test_bad_files(tmp_path: Path, name: str, content, match: str) -> None:
    f = tmp_path / name
    if isinstance(content, np.ndarray):
        np.save(f, content)
    elif isinstance(content, bytes):
        f.write_bytes(content)
    else:
        f.write_text(content)
    with pytest.raises(ValueError, match=match):
        pc.read_points(f)
    with pytest.raises(ValueError, match=match):
        pc.correct_file(Affine(), f, tmp_path / "out.npy")
    assert not (tmp_path / "out.npy").exists()
    _no_leftovers(tmp_path)


@pytest.mark.parametrize("ext", [".npy", ".csv", ".ply"])
def test_nonfinite_coordinates(tmp_path: Path, ext: str) -> None:
    xyz = _points(60)
    xyz[13, 1] = np.nan
    xyz[44, 2] = np.inf
    xyz[59, 0] = -np.inf
    f = tmp_path / f"a{ext}"
    if ext == ".npy":
        np.save(f, xyz)
    elif ext == ".csv":
        f.write_text("x,y,z\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in xyz.tolist()))
    else:
        v = np.empty(60, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
        v["x"], v["y"], v["z"] = xyz.T
        PlyData([PlyElement.describe(v, "vertex")]).write(str(f))
    where = "row 13 (line 15)" if ext == ".csv" else "row 13"
    msg = r"3 point\(s\) with NaN or infinite coordinates, the first at " + re.escape(where) + "$"
    with pytest.raises(ValueError, match=msg):
        pc.read_points(f)
    with pytest.raises(ValueError, match=msg):  # found in the 2nd chunk, counted to the end
        pc.correct_file(Affine(), f, tmp_path / "out.npy", chunk=10)
    assert not (tmp_path / "out.npy").exists()
    _no_leftovers(tmp_path)


@pytest.mark.parametrize("ext", [".npy", ".ply", ".las"])
def test_empty_input(tmp_path: Path, ext: str) -> None:
    f = tmp_path / f"empty{ext}"
    if ext == ".npy":
        np.save(f, np.zeros((0, 3)))
    elif ext == ".ply":
        PlyData([PlyElement.describe(np.zeros(0, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")]),
                                     "vertex")]).write(str(f))
    else:
        laspy.LasData(laspy.LasHeader(point_format=0, version="1.2")).write(str(f))
    with pytest.raises(ValueError, match=r"holds no points"):
        pc.read_points(f)
    with pytest.raises(ValueError, match=r"input '.*empty\.\w+' holds no points"):
        pc.correct_file(Affine(), f, tmp_path / "out.npy")
    assert not (tmp_path / "out.npy").exists()
    _no_leftovers(tmp_path)


def test_write_points_validation(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"xyz must have shape \(N, 3\), got \(3, 2\)"):
        pc.write_points(tmp_path / "a.npy", np.zeros((3, 2)))
    bad = np.zeros((4, 3))
    bad[2, 0] = np.nan
    with pytest.raises(ValueError, match=r"1 row\(s\) with NaN or infinite values, the first at "
                                         r"row 2"):
        pc.write_points(tmp_path / "a.npy", bad)
    with pytest.raises(TypeError, match=r"xyz must hold real numbers, got dtype <U1"):
        pc.write_points(tmp_path / "a.npy", np.array([["a", "b", "c"]]))
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------- memory bound

_RSS_SCRIPT = textwrap.dedent(
    """
    import sys, numpy as np, clinterp
    from clinterp import io as pc

    def status(key):  # this program's own figures (a fresh mm since exec), in KiB
        with open("/proc/self/status") as f:
            return next(int(ln.split()[1]) for ln in f if ln.startswith(key + ":"))

    rng = np.random.default_rng(1)
    truth = rng.uniform(-200, 200, (2000, 3))
    m = clinterp.fit_distortion(truth * 1.01 + 0.5, truth, degree=5)
    m.correct(truth[:10])  # fit and kernel build happen before streaming
    now, hwm0 = status("VmRSS"), status("VmHWM")
    res = pc.correct_file(m, sys.argv[1], sys.argv[2], chunk=int(sys.argv[3]))
    print(res.n_points, res.seconds, res.points_per_second, now, hwm0, status("VmHWM"))
    """
)


@pytest.mark.slow
@pytest.mark.kernel
def test_bounded_memory_on_large_npy(tmp_path: Path) -> None:
    """5e7 float64 points (1.2 GB in, 1.2 GB out): peak RSS stays far below the file size.

    ``getrusage(RUSAGE_CHILDREN).ru_maxrss`` is recorded as well, but on Linux it starts from
    the forking parent's RSS (exec keeps the old address space's high-water mark), i.e. it
    includes this pytest process; the child's own ``VmHWM`` is the figure for the bound.
    """
    n, block = 50_000_000, 5_000_000
    src = tmp_path / "big.npy"
    with open(src, "wb") as f:
        np.lib.format.write_array_header_1_0(
            f, {"descr": "<f8", "fortran_order": False, "shape": (n, 3)})
        for s in range(0, n, block):
            f.write(RNG.uniform(-190, 190, (min(block, n - s), 3)).tobytes())
    script = tmp_path / "run.py"
    script.write_text(_RSS_SCRIPT)
    chunk = 1 << 20
    out = subprocess.run([sys.executable, str(script), str(src), str(tmp_path / "out.npy"),
                          str(chunk)], capture_output=True, text=True, check=True)
    children_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    npts, secs, rate, now, hwm0, hwm = out.stdout.split()
    assert int(npts) == n
    now_mib, hwm0_mib, peak_mib = int(now) / 1024, int(hwm0) / 1024, int(hwm) / 1024
    size_mib = src.stat().st_size / 2**20
    print(f"\n5e7-point npy ({size_mib:.0f} MiB in and out, chunk {chunk}): peak RSS "
          f"{peak_mib:.0f} MiB (VmHWM; {now_mib:.0f} MiB resident and {hwm0_mib:.0f} MiB peak "
          f"before streaming; RUSAGE_CHILDREN {children_mib:.0f} MiB incl. the parent at fork), "
          f"{float(secs):.1f} s, {float(rate) / 1e6:.2f} Mpoints/s")
    assert children_mib >= peak_mib * 0.99
    # the documented bound (clinterp.io.pipeline): what was resident + 5 chunks in flight of
    # about 130 bytes per point (+ 32 MiB slack), and far below the file's size
    bound_mib = max(hwm0_mib, now_mib + 5 * 130 * chunk / 2**20 + 32)
    assert peak_mib < bound_mib, f"peak RSS {peak_mib:.0f} MiB > bound {bound_mib:.0f} MiB"
    assert peak_mib - now_mib < size_mib / 4
    got = np.load(tmp_path / "out.npy", mmap_mode="r")
    assert got.shape == (n, 3)
    assert np.isfinite(got[-1000:]).all()


def test_progress_bar_only_when_asked_or_on_a_terminal(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    np.save(tmp_path / "a.npy", _points(300))
    pc.correct_file(Affine(), tmp_path / "a.npy", tmp_path / "b.npy", chunk=100)
    assert capsys.readouterr().err == ""  # stderr is not a terminal here
    pc.correct_file(Affine(), tmp_path / "a.npy", tmp_path / "b.npy", chunk=100, progress=True)
    err = capsys.readouterr().err
    assert "a.npy" in err and "300/300" in err
