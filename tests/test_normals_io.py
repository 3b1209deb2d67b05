"""Vertex normals through ``correct_file`` and ``clinterp correct`` (PLY ``nx ny nz``).

Oracles: ``DistortionModel.correct`` (positions) and ``DistortionModel.correct_normals``
(normals) called here on the file's own values with the same backend, written into a copy of the
input's records with numpy, must give the output file byte for byte (so every byte outside the
x/y/z/nx/ny/nz fields is the input's); geometry: on a planar patch with a known normal, the
corrected normal is orthogonal to the corrected tangent directions (central differences of the
correction in float64); plyfile reads every output back.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData, PlyElement
from test_cli import run

import clinterp
from clinterp import cli
from clinterp import io as cio
from clinterp.errors import OutsideDomainError

pytestmark = pytest.mark.kernel

RNG = np.random.default_rng(2027)
N = 300
CHUNK = 64  # several chunks, the last one short
XYZ = ("x", "y", "z")
NRM = ("nx", "ny", "nz")
# a planar patch: centre, unit normal, two unit tangents
C0 = np.array([0.1, -0.2, 0.25])
N0 = np.array([1.0, 2.0, 2.0]) / 3.0
T1 = np.array([2.0, -1.0, 0.0]) / np.sqrt(5.0)
T2 = np.cross(N0, T1)
N_PATCH = 100  # the first rows of every file


def _warp(p: np.ndarray) -> np.ndarray:
    """A smooth warp with shear (it turns normals by about a degree)."""
    x, y, z = p.T
    return p + np.stack([0.04 * np.sin(1.3 * y) + 0.02 * x * z,
                         0.03 * np.sin(1.1 * z) - 0.02 * x * x,
                         0.03 * np.sin(0.9 * x) + 0.02 * y], axis=1)


@pytest.fixture(scope="module")
def model() -> clinterp.DistortionModel:
    truth = RNG.uniform(-1.0, 1.0, (800, 3))
    return clinterp.fit_distortion(_warp(truth), truth, 2)


@pytest.fixture(scope="module")
def model_file(model: clinterp.DistortionModel, tmp_path_factory: pytest.TempPathFactory) -> Path:
    f = tmp_path_factory.mktemp("normals") / "model.npz"
    model.save(f)
    return f


def _cloud() -> tuple[np.ndarray, np.ndarray]:
    """Points (the patch first, then some outside the model's box) and normals (not unit
    length; a few zero)."""
    u, v = np.meshgrid(np.linspace(-0.3, 0.3, 10), np.linspace(-0.3, 0.3, 10))
    patch = C0 + u.reshape(-1, 1) * T1 + v.reshape(-1, 1) * T2
    rest = RNG.uniform(-1.25, 1.25, (N - N_PATCH, 3))  # about a third outside the box
    pts = np.concatenate([patch, rest])
    nrm = np.concatenate([np.tile(N0, (N_PATCH, 1)), RNG.standard_normal((N - N_PATCH, 3))])
    nrm *= RNG.uniform(0.5, 2.0, (N, 1))
    nrm[[N_PATCH + 3, N_PATCH + 50]] = 0.0
    return pts, nrm


def _make_ply(path: Path, *, text: bool = False, byte_order: str = "<", coord: str = "f4",
              normal: str | None = "f4") -> np.ndarray:
    """A PLY file: vertex (x y z [nx ny nz] red), then a face element with lists."""
    pts, nrm = _cloud()
    names = [*XYZ, "red"] if normal is None else [*XYZ, "red", *NRM]
    dt = [(c, coord) for c in XYZ] + [("red", "u1")]
    if normal is not None:
        dt += [(c, normal) for c in NRM]
    v = np.empty(N, dtype=dt)
    for j in range(3):
        v[XYZ[j]] = pts[:, j]
        if normal is not None:
            v[NRM[j]] = nrm[:, j]
    v["red"] = np.arange(N) % 256
    assert list(v.dtype.names) == names
    faces = np.empty(5, dtype=[("vertex_indices", "O"), ("flag", "u1")])
    for i in range(5):
        faces["vertex_indices"][i] = np.arange(i, i + 3 + i % 2, dtype=np.int32)
    faces["flag"] = np.arange(5)
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(faces, "face")], text=text,
            byte_order=byte_order, comments=["clinterp normals test"]).write(str(path))
    return PlyData.read(str(path))["vertex"].data


def _stack(rec: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    return np.stack([rec[c] for c in names], axis=1)


def _vertex_block(raw: bytes, rec_dtype: np.dtype) -> tuple[int, np.ndarray]:
    head = raw.index(b"end_header\n") + len(b"end_header\n")
    return head, np.frombuffer(raw, dtype=rec_dtype, count=N, offset=head).copy()


def _expected(src: Path, v: np.ndarray, model: clinterp.DistortionModel, *, outside: str,
              normals: bool, backend: str = "opencl") -> bytes:
    """The input file with x/y/z (and nx/ny/nz) replaced by the oracle's values."""
    raw = src.read_bytes()
    head, rec = _vertex_block(raw, v.dtype)
    pts = _stack(rec, XYZ)
    if normals:
        fixed, nrm = model.correct_normals(pts, _stack(rec, NRM), outside=outside,
                                           return_points=True, backend=backend)
        for j, c in enumerate(NRM):
            rec[c] = nrm[:, j]
    else:
        fixed = model.correct(pts, outside=outside, backend=backend)
    np.testing.assert_array_equal(fixed, model.correct(pts, outside=outside, backend=backend))
    for j, c in enumerate(XYZ):
        rec[c] = fixed[:, j]
    return raw[:head] + rec.tobytes() + raw[head + N * v.dtype.itemsize:]


def _same_outside(a: bytes, b: bytes, rec_dtype: np.dtype, fields: tuple[str, ...]) -> bool:
    """Whether ``a`` and ``b`` agree on every byte outside ``fields`` of the vertex records."""
    head = a.index(b"end_header\n") + len(b"end_header\n")
    if len(a) != len(b):
        return False
    mask = np.ones(len(a), bool)
    for c in fields:
        o, sz = rec_dtype.fields[c][1], rec_dtype[c].itemsize
        mask[(head + np.arange(N)[:, None] * rec_dtype.itemsize + o + np.arange(sz)).ravel()] = 0
    x, y = np.frombuffer(a, np.uint8), np.frombuffer(b, np.uint8)
    return bool((x[mask] == y[mask]).all())


# ------------------------------------------------------------------------------- binary


@pytest.mark.parametrize(("byte_order", "coord", "normal"), [
    ("<", "f4", "f4"), (">", "f4", "f4"), ("<", "f8", "f8"), ("<", "f8", "f4"),
], ids=["le-f4", "be-f4", "le-f8", "le-f8-normals-f4"])
def test_binary_normals_transformed(tmp_path: Path, model, byte_order, coord, normal) -> None:
    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    v = _make_ply(src, byte_order=byte_order, coord=coord, normal=normal)
    res = cio.correct_file(model, src, dst, chunk=CHUNK, progress=False)
    out = dst.read_bytes()
    assert out == _expected(src, v, model, outside="extrapolate", normals=True)
    assert res.n_normals == N and res.n_points == N and res.chunks == -(-N // CHUNK)
    lo, hi = model.box
    pts = _stack(v, XYZ)
    assert res.n_outside == int(((pts < lo) | (pts > hi)).any(axis=1).sum()) > 0
    assert _same_outside(src.read_bytes(), out, v.dtype, XYZ + NRM)
    after = PlyData.read(str(dst))
    a = after["vertex"].data
    assert a.dtype == v.dtype
    got = _stack(a, NRM)
    ln = np.linalg.norm(got.astype(np.float64), axis=1)
    zero = ~_stack(v, NRM).any(axis=1)
    assert zero.sum() == 2 and (got[zero] == 0).all()
    np.testing.assert_allclose(ln[~zero], 1.0, atol=1e-6 if normal == "f4" else 1e-14)
    assert [list(f) for f in after["face"].data["vertex_indices"]] == [
        list(range(i, i + 3 + i % 2)) for i in range(5)]
    # the serial path: the same bytes
    res2 = cio.correct_file(model, src, dst, chunk=CHUNK, progress=False, pipeline=False)
    assert dst.read_bytes() == out and res2.n_normals == N


def test_normals_geometry_planar_patch(tmp_path: Path, model) -> None:
    """Corrected normals of a plane are orthogonal to the corrected plane's tangents."""
    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    v = _make_ply(src)
    cio.correct_file(model, src, dst, chunk=CHUNK, progress=False)
    got = _stack(PlyData.read(str(dst))["vertex"].data, NRM)[:N_PATCH].astype(np.float64)
    p = _stack(v, XYZ)[:N_PATCH].astype(np.float64)
    h = 1e-4
    worst = turned = 0.0
    for t in (T1, T2, (T1 + T2) / np.sqrt(2)):
        d = (model.correct(p + h * t) - model.correct(p - h * t)) / (2 * h)  # ~ J t
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        worst = max(worst, float(np.abs((got * d).sum(axis=1)).max()))
        turned = max(turned, float(np.abs(d @ N0).max()))
    assert worst < 1e-6, worst
    assert turned > 1e-3, turned  # the uncorrected normal is not orthogonal: the test bites


@pytest.mark.parametrize("outside", ["extrapolate", "clamp", "nan"])
@pytest.mark.parametrize("backend", ["numpy", "opencl"])
def test_outside_rules_and_backends(tmp_path: Path, model, outside: str, backend: str) -> None:
    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    v = _make_ply(src)
    res = cio.correct_file(model, src, dst, chunk=CHUNK, outside=outside, backend=backend,
                           progress=False)
    assert dst.read_bytes() == _expected(src, v, model, outside=outside, normals=True,
                                         backend=backend)
    assert res.n_outside == model.correct(_stack(v, XYZ), outside=outside, backend=backend,
                                          return_outside=True)[1]
    a = PlyData.read(str(dst))["vertex"].data
    lo, hi = model.box
    off = ((_stack(v, XYZ) < lo) | (_stack(v, XYZ) > hi)).any(axis=1)
    nan_rows = np.isnan(_stack(a, NRM)).any(axis=1)
    if outside == "nan":
        assert (nan_rows == off).all() and np.isnan(_stack(a, XYZ)[off]).all()
    else:
        assert not nan_rows.any()


def test_outside_raise_writes_nothing(tmp_path: Path, model) -> None:
    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    _make_ply(src)
    with pytest.raises(OutsideDomainError, match=r"outside the model's box"):
        cio.correct_file(model, src, dst, chunk=CHUNK, outside="raise", progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.ply"]


def test_keep_normals_and_files_without_normals(tmp_path: Path, model) -> None:
    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    v = _make_ply(src)
    raw = src.read_bytes()
    res = cio.correct_file(model, src, dst, chunk=CHUNK, normals=False, progress=False)
    out = dst.read_bytes()
    assert res.n_normals == 0
    assert out == _expected(src, v, model, outside="extrapolate", normals=False)
    assert _same_outside(raw, out, v.dtype, XYZ)  # the normal bytes are the input's
    cio.correct_file(model, src, dst, chunk=CHUNK, normals=False, pipeline=False,
                     progress=False)
    assert dst.read_bytes() == out
    # no normals in the file: the same output whatever `normals` says, as before the feature
    plain = tmp_path / "plain.ply"
    vp = _make_ply(plain, normal=None)
    want = _expected(plain, vp, model, outside="extrapolate", normals=False)
    for flag in (True, False):
        r = cio.correct_file(model, plain, dst, chunk=CHUNK, normals=flag, progress=False)
        assert dst.read_bytes() == want and r.n_normals == 0
    # integer "normals" are not normals: copied like any other property
    ints = tmp_path / "ints.ply"
    vi = _make_ply(ints, normal="i2")
    assert cio.open_cloud(ints).normals_dtype is None
    r = cio.correct_file(model, ints, dst, chunk=CHUNK, progress=False)
    assert dst.read_bytes() == _expected(ints, vi, model, outside="extrapolate", normals=False)
    assert r.n_normals == 0
    # another output format keeps only the coordinates
    r = cio.correct_file(model, src, tmp_path / "out.npy", chunk=CHUNK, progress=False)
    assert r.n_normals == 0
    np.testing.assert_array_equal(np.load(tmp_path / "out.npy"), model.correct(_stack(v, XYZ)))


def test_normals_argument_and_models_without_correct_normals(tmp_path: Path, model) -> None:
    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    _make_ply(src)
    with pytest.raises(TypeError, match=r"normals must be a bool"):
        cio.correct_file(model, src, dst, normals="yes")

    class ValuesOnly:
        box = model.box

        def correct(self, points, **kw):
            return model.correct(points, **kw)

    with pytest.raises(TypeError, match=r"no correct_normals\(\).*normals=False"):
        cio.correct_file(ValuesOnly(), src, dst, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.ply"]
    cio.correct_file(ValuesOnly(), src, dst, normals=False, progress=False)
    assert dst.exists()


# -------------------------------------------------------------------------------- ascii


def test_ascii_normals(tmp_path: Path, model) -> None:
    src, dst = tmp_path / "in.ply", tmp_path / "out.ply"
    v = _make_ply(src, text=True)
    res = cio.correct_file(model, src, dst, chunk=CHUNK, progress=False)
    assert res.n_normals == N
    a = PlyData.read(str(dst))["vertex"].data
    fixed, nrm = model.correct_normals(_stack(v, XYZ), _stack(v, NRM), return_points=True)
    np.testing.assert_array_equal(_stack(a, XYZ), fixed)  # float32 printed with 9 digits
    np.testing.assert_array_equal(_stack(a, NRM), nrm)
    lin, lout = src.read_bytes().splitlines(), dst.read_bytes().splitlines()
    head = lin.index(b"end_header") + 1
    assert len(lin) == len(lout) and lin[:head] == lout[:head]
    assert lin[head + N:] == lout[head + N:]  # the faces
    cols = [v.dtype.names.index(c) for c in XYZ + NRM]
    for a_line, b_line in zip(lin[head:head + N], lout[head:head + N]):
        ta, tb = a_line.split(), b_line.split()
        assert [t for i, t in enumerate(ta) if i not in cols] == [
            t for i, t in enumerate(tb) if i not in cols]
    cio.correct_file(model, src, tmp_path / "serial.ply", chunk=CHUNK, pipeline=False,
                     progress=False)
    assert (tmp_path / "serial.ply").read_bytes() == dst.read_bytes()
    # --keep-normals: the normal tokens are the input's
    cio.correct_file(model, src, dst, chunk=CHUNK, normals=False, progress=False)
    for a_line, b_line in zip(lin[head:head + N], dst.read_bytes().splitlines()[head:head + N]):
        assert a_line.split()[-3:] == b_line.split()[-3:]


# ---------------------------------------------------------------------------------- CLI


def test_cli_correct_normals(tmp_path: Path, model, model_file: Path) -> None:
    src = tmp_path / "scan.ply"
    v = _make_ply(src)
    want = _expected(src, v, model, outside="extrapolate", normals=True)
    keep = _expected(src, v, model, outside="extrapolate", normals=False)
    r = run("correct", "-m", model_file, src, tmp_path / "out.ply", "--chunk", CHUNK)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out.ply").read_bytes() == want
    assert f"normals (nx ny nz) transformed by J^-T: {N:,}" in r.stdout
    r = run("correct", "-m", model_file, src, tmp_path / "keep.ply", "--keep-normals",
            "--serial")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "keep.ply").read_bytes() == keep
    assert "normals (nx ny nz) copied unchanged (--keep-normals)" in r.stdout
    # many-files mode passes the choice on
    plain = tmp_path / "plain.ply"
    vp = _make_ply(plain, normal=None)
    for flag, expect in (([], want), (["--keep-normals"], keep)):
        out_dir = tmp_path / f"dir{len(flag)}"
        r = run("correct", "-m", model_file, src, plain, "-O", out_dir, "-j", "1",
                "--chunk", CHUNK, *flag)
        assert r.returncode == 0, r.stderr
        assert (out_dir / "scan.ply").read_bytes() == expect
        assert (out_dir / "plain.ply").read_bytes() == _expected(
            plain, vp, model, outside="extrapolate", normals=False)
        line = next(ln for ln in r.stdout.splitlines() if "scan.ply" in ln)
        assert (f"{N:,} normals" in line) == (not flag), line
    parser = cli.build_parser()
    assert parser.parse_args(["correct", "-m", "m", "a.ply", "b.ply"]).keep_normals is False
    assert parser.parse_args(["correct", "-m", "m", "a.ply", "--keep-normals"]).keep_normals
