"""LAS/LAZ/COPC correction keeps the file byte for byte but the coordinates (clinterp.io.las).

Oracles: the raw bytes of the input (compared with the output's outside the ranges allowed to
differ: the X/Y/Z fields of every record, the header's bounds and, for LAZ, the compressed
stream and the offsets that locate what follows it), laspy's own decompression of the records,
and the model's correction of the stored coordinates rounded to the file's scale in numpy.
Files: made here with laspy (LAS 1.2/1.3/1.4, point formats 0-10, VLRs, EVLRs, extra bytes, a
WKT CRS, waveform packets inside the file and in an external ``.wdp``) and real ones from
laspy's test data (``tests/data/las``, see its README).
"""

from __future__ import annotations

import struct
from pathlib import Path

import laspy
import numpy as np
import pytest
from laspy.vlrs.vlrlist import VLRList

from clinterp import io as cio
from clinterp.io.las import parse_layout

DATA = Path(__file__).parent / "data" / "las"
REAL = sorted(p.name for p in DATA.glob("*.la[sz]"))
RNG = np.random.default_rng(8)


class Shift:
    """A smooth correction around ``centre`` (exact elementwise numpy, chunking-independent)."""

    def __init__(self, centre: np.ndarray) -> None:
        self.c = np.asarray(centre, np.float64)

    def correct(self, points, *, outside="extrapolate", return_outside=False, backend="opencl",
                device=None, chunk=None):
        p = np.asarray(points, np.float64)
        d = p - self.c
        out = p + 0.001 * d[:, [1, 2, 0]] + np.array([0.3, -0.2, 0.1])
        return (out, 0) if return_outside else out


class Identity(Shift):
    def correct(self, points, *, return_outside=False, **kw):
        p = np.asarray(points, np.float64)
        return (p, 0) if return_outside else p


def _records(path: Path) -> np.ndarray:
    """Every point record's raw bytes, ``(n, record_length)`` uint8, decompressed by laspy."""
    las = laspy.read(str(path))
    arr = np.ascontiguousarray(las.points.array)
    return arr.view(np.uint8).reshape(len(arr), -1)


def _centre(path: Path) -> np.ndarray:
    lay = parse_layout(path)
    ints = _records(path)[:, :12].copy().view("<i4")
    return (ints.min(axis=0) + ints.max(axis=0)) / 2 * lay.scales + lay.offsets


def check_fidelity(src: Path, dst: Path, model: Shift) -> None:
    """The output equals the input outside what a correction must change (see the module)."""
    a, b = parse_layout(src), parse_layout(dst)
    ra, rb = src.read_bytes(), dst.read_bytes()
    ca, cb = _records(src), _records(dst)
    assert ca.shape == cb.shape
    # every record byte but X, Y, Z
    assert (ca[:, 12:] == cb[:, 12:]).all()
    # X, Y, Z: the correction of the stored coordinates, rounded to the file's scale
    stored = ca[:, :12].copy().view("<i4") * a.scales + a.offsets
    expect = np.rint((model.correct(stored) - a.offsets) / a.scales)
    got = cb[:, :12].copy().view("<i4")
    np.testing.assert_array_equal(got, expect)
    # the header's bounds are those of the corrected points
    maxx, minx, maxy, miny, maxz, minz = struct.unpack_from("<6d", rb, 179)
    np.testing.assert_array_equal([minx, miny, minz], got.min(axis=0) * a.scales + a.offsets)
    np.testing.assert_array_equal([maxx, maxy, maxz], got.max(axis=0) * a.scales + a.offsets)
    codec = (b"laszip encoded", 22204)
    if a.copc:  # the octree index is left out (it described the uncorrected points)
        assert not b.copc
        assert [v.key for v in b.vlrs if v.key != codec] == \
            [v.key for v in a.vlrs if v.key not in ((b"copc", 1), codec)]
        assert [e.key for e in b.evlrs] == [e.key for e in a.evlrs if e.key != (b"copc", 1000)]
        return
    same_codec = a.compressed == b.compressed
    # header: only the bounds (and, when the compressed size changes, the offsets of what
    # follows the points; between LAS and LAZ, the format byte and the VLR fields) may differ
    allowed = set(range(179, 227))
    if a.compressed or b.compressed:
        allowed |= set(range(227, 247))  # waveform start, first EVLR start
    if not same_codec:
        allowed |= {96, 97, 98, 99, 100, 101, 102, 103, 104}
    head = [i for i in range(a.header_size) if i not in allowed]
    assert bytes(ra[i] for i in head) == bytes(rb[i] for i in head)
    # VLRs: every one kept byte for byte (the LASzip VLR is the codec's own)
    def vlr_bytes(raw: bytes, lay) -> list[bytes]:
        return [raw[v.start : v.start + v.size] for v in lay.vlrs if v.key != codec]
    assert vlr_bytes(ra, a) == vlr_bytes(rb, b)
    assert ra[a.vlr_end : a.offset_to_points] == rb[b.vlr_end : b.offset_to_points]
    # EVLRs and whatever follows the points, byte for byte, where the header says they are
    assert [ra[e.start : e.start + e.size] for e in a.evlrs] == \
        [rb[e.start : e.start + e.size] for e in b.evlrs]
    if a.waveform_start and not a.external_waveform:
        wa = ra[a.waveform_start :]
        wb = rb[b.waveform_start :]
        assert wa == wb
    if not a.compressed and not b.compressed:
        assert len(ra) == len(rb)
        mask = np.ones(len(ra), bool)
        mask[179:227] = False
        idx = a.offset_to_points + np.arange(a.n_points)[:, None] * a.record_length
        mask[(idx + np.arange(12)).ravel()] = False
        va, vb = np.frombuffer(ra, np.uint8), np.frombuffer(rb, np.uint8)
        assert (va[mask] == vb[mask]).all()


# ------------------------------------------------------------------------ files made here

_FORMATS = [("1.2", pf) for pf in range(4)] + [("1.3", pf) for pf in range(6)] + \
    [("1.4", pf) for pf in range(11)]


def make_las(path: Path, version: str, pf: int, n: int = 700, *, waveform: str = "",
             offsets: tuple[float, float, float] = (431000.0, 5402000.0, 300.0)) -> Path:
    """A file with random record bytes (every field, extra bytes), a user VLR, a WKT CRS and
    (1.4) EVLRs; ``waveform`` "internal" appends a waveform data packet record, "external"
    writes ``.wdp`` beside the file."""
    hdr = laspy.LasHeader(point_format=pf, version=version)
    hdr.add_extra_dims([laspy.ExtraBytesParams("temperature", "f4", description="deg C"),
                        laspy.ExtraBytesParams("flags2", "u1")])
    hdr.scales = np.array([0.001, 0.001, 0.0005])
    hdr.offsets = np.array(offsets)
    hdr.system_identifier = "clinterp test rig"
    hdr.vlrs.append(laspy.VLR(user_id="clinterp", record_id=42, description="test vlr",
                              record_data=b"hello vlr \x00\x01\x02"))
    wkt = laspy.vlrs.known.WktCoordinateSystemVlr('PROJCS["WGS 84 / UTM zone 32N"]')
    if version == "1.4":
        hdr.global_encoding.wkt = True
        hdr.evlrs = VLRList([laspy.VLR(user_id="clinterp", record_id=7,
                                       description="an evlr", record_data=bytes(range(256)) * 3),
                             wkt])
    else:
        hdr.vlrs.append(wkt)
    dt = hdr.point_format.dtype()
    raw = np.frombuffer(RNG.bytes(n * dt.itemsize), dtype=dt).copy()
    ints = RNG.integers(-150_000, 150_000, (n, 3))
    raw["X"], raw["Y"], raw["Z"] = ints[:, 0], ints[:, 1], ints[:, 2]
    if "wavepacket_index" in dt.names:
        # lazrs 0.8's layered (point formats 9, 10) wave-packet codec does not round-trip when
        # the scanner channel changes from point to point (measured: bytes 32-58 of pf 9 records
        # change, in lazrs alone: compress_points + decompress_points), so those files keep one
        # channel; with real packet descriptors
        if pf >= 9:
            raw["classification_flags"] &= 0xCF
        raw["wavepacket_index"] = 1
        raw["wavepacket_offset"] = 60 + np.arange(n) * 512
        raw["wavepacket_size"] = 512
        for c in ("return_point_wave_location", "x_t", "y_t", "z_t"):
            raw[c] = RNG.standard_normal(n).astype("f4")
    las = laspy.LasData(hdr, points=laspy.PackedPointRecord(raw, hdr.point_format))
    las.write(str(path))
    if waveform:
        data = bytearray(path.read_bytes())
        packets = RNG.bytes(500)
        genc = struct.unpack_from("<H", data, 6)[0]
        if waveform == "internal":
            struct.pack_into("<H", data, 6, genc | 0x2)
            struct.pack_into("<Q", data, 227, len(data))
            data += struct.pack("<H16sHQ32s", 0, b"LASF_Spec", 65535, len(packets),
                                b"waveform packets") + packets
        else:
            struct.pack_into("<H", data, 6, genc | 0x4)
            path.with_suffix(".wdp").write_bytes(packets)
        path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize(("version", "pf"), _FORMATS, ids=[f"{v}-pf{p}" for v, p in _FORMATS])
@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_every_version_and_format_kept(tmp_path: Path, version: str, pf: int, ext: str) -> None:
    src = make_las(tmp_path / f"in{ext}", version, pf, waveform=(
        "internal" if (version, pf) in (("1.3", 4), ("1.3", 5)) else
        "external" if (version, pf) in (("1.4", 4), ("1.4", 9)) else ""))
    dst = tmp_path / f"out{ext}"
    m = Shift(_centre(src))
    cio.correct_file(m, src, dst, chunk=256)
    check_fidelity(src, dst, m)
    if parse_layout(src).external_waveform:
        assert dst.with_suffix(".wdp").read_bytes() == src.with_suffix(".wdp").read_bytes()


@pytest.mark.parametrize("name", REAL)
@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_real_files_kept(tmp_path: Path, name: str, ext: str) -> None:
    src = DATA / name
    dst = tmp_path / f"out{ext}"
    m = Shift(_centre(src))
    cio.correct_file(m, src, dst, chunk=300)
    check_fidelity(src, dst, m)
    assert laspy.read(str(dst)).header.point_count == parse_layout(src).n_points


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_identity_reproduces_the_file(tmp_path: Path, ext: str) -> None:
    """Correcting by the identity gives back the very same bytes, LAZ stream included (lazrs
    wrote the input; the same chunks compress to the same bytes)."""
    src = make_las(tmp_path / f"in{ext}", "1.4", 6, n=120_001)
    dst = tmp_path / f"out{ext}"
    cio.correct_file(Identity(np.zeros(3)), src, dst, chunk=50_000)
    assert dst.read_bytes() == src.read_bytes()


def test_copc_reads_and_becomes_plain_laz(tmp_path: Path) -> None:
    src = DATA / "simple.copc.laz"
    assert parse_layout(src).copc
    xyz = cio.read_points(src)
    las = laspy.read(str(src))
    np.testing.assert_array_equal(xyz, np.stack([las.x, las.y, las.z], axis=1))
    dst = tmp_path / "fixed.laz"
    m = Shift(_centre(src))
    cio.correct_file(m, src, dst, chunk=100)
    check_fidelity(src, dst, m)
    out = laspy.read(str(dst))
    assert [v.user_id for v in out.header.vlrs] == ["LASF_Projection"]
    with pytest.raises(ValueError, match=r"writing COPC \(\.copc\.laz\) is not supported.*"
                                         r"write \.laz instead"):
        cio.correct_file(m, src, tmp_path / "fixed.copc.laz")
    assert not (tmp_path / "fixed.copc.laz").exists()


def test_variable_chunks_kept(tmp_path: Path) -> None:
    """COPC's variable-sized LAZ chunks keep their point counts."""
    lazrs = pytest.importorskip("lazrs")
    src = DATA / "simple.copc.laz"
    dst = tmp_path / "fixed.laz"
    cio.correct_file(Shift(_centre(src)), src, dst, chunk=64)

    def table(p: Path) -> list[int]:
        lay = parse_layout(p)
        with open(p, "rb") as f:
            f.seek(lay.offset_to_points)
            return [c[0] for c in lazrs.read_chunk_table(f, lazrs.LazVlr(lay.laszip))]

    assert table(dst) == table(src) and len(table(src)) > 10


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_overflow_fails_or_gets_a_new_offset(tmp_path: Path, ext: str) -> None:
    src = make_las(tmp_path / f"in{ext}", "1.4", 1, n=3000)

    class Far(Shift):  # 1000-3000 km away: beyond int32 at scale 0.001 (+-2147 km) from the offset
        def correct(self, points, *, return_outside=False, **kw):
            p = np.asarray(points, np.float64)
            p = p + np.array([1.0e6, 0.0, 0.0]) * (1 + np.floor(p[:, 1:2]) % 3)
            return (p, 0) if return_outside else p

    dst = tmp_path / f"out{ext}"
    with pytest.raises(cio.CoordinateOverflowError, match=r"do not fit the file's int32 .*"
                                                          r"new_offset=True"):
        cio.correct_file(Far(np.zeros(3)), src, dst, chunk=1000)
    assert not dst.exists() and not list(tmp_path.glob(".*part*"))
    res = cio.correct_file(Far(np.zeros(3)), src, dst, chunk=1000, new_offset=True)
    assert res.offsets_changed
    a, b = laspy.read(str(src)), laspy.read(str(dst))
    assert not np.array_equal(a.header.offsets, b.header.offsets)
    expect = Far(np.zeros(3)).correct(np.stack([a.x, a.y, a.z], axis=1))
    got = np.stack([b.x, b.y, b.z], axis=1)
    assert np.abs(got - expect).max() <= 0.0005 * (1 + 1e-9)
    for dim in a.point_format.dimension_names:
        if dim not in ("X", "Y", "Z"):
            np.testing.assert_array_equal(np.asarray(b[dim]), np.asarray(a[dim]), err_msg=dim)


def test_nan_outside_refused_for_integer_output(tmp_path: Path) -> None:
    src = make_las(tmp_path / "in.las", "1.2", 0, n=10)
    with pytest.raises(ValueError, match=r"outside='nan' cannot be stored in LAS/LAZ"):
        cio.correct_file(Identity(np.zeros(3)), src, tmp_path / "o.las", outside="nan")


@pytest.mark.parametrize("ext", [".las", ".laz"])
def test_in_place_keeps_evlrs(tmp_path: Path, ext: str) -> None:
    src = make_las(tmp_path / f"a{ext}", "1.4", 6, n=900)
    before = tmp_path / f"before{ext}"
    before.write_bytes(src.read_bytes())
    m = Shift(_centre(src))
    cio.correct_file(m, src, src, in_place=True, chunk=200)
    check_fidelity(before, src, m)


@pytest.mark.parametrize(
    ("cut", "match"),
    [(100, r"shorter than a LAS header"), (2000, r"truncated LAS file: .* hold \d+ of the 700"),
     (-10, r"EVLR 1 \(b'LASF_Projection', 2112\) runs past the end of the file")],
    ids=["header", "records", "evlr"],
)
def test_truncated_files_are_clear(tmp_path: Path, cut: int, match: str) -> None:
    src = make_las(tmp_path / "in.las", "1.4", 6)
    raw = src.read_bytes()
    (tmp_path / "t.las").write_bytes(raw[:cut])
    with pytest.raises(ValueError, match=match):
        cio.correct_file(Identity(np.zeros(3)), tmp_path / "t.las", tmp_path / "o.las")
    assert not (tmp_path / "o.las").exists()
