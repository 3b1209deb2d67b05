"""``.las`` / ``.laz`` (and ``.copc.laz`` input): the file kept byte for byte but the coordinates.

A LAS file is a public header, variable-length records (VLRs), the point records, and after them
(LAS 1.3+) an internal waveform data packet record and (LAS 1.4) extended VLRs (EVLRs). Every
point format (0-10) starts its record with the X, Y, Z int32 fields, the stored coordinates in
units of the header's scale around its offset (``x = X * scale + offset``).

Correcting a LAS/LAZ file into a LAS/LAZ file does not go through a LAS library's object model,
which rewrites what it parses (VLR reserved fields, Extra Bytes min/max, EVLRs it does not know):
the writer copies the input's bytes and replaces only

* the X, Y, Z fields of each point record (the corrected coordinates rounded to the file's scale
  and offset; values that do not fit int32 raise :class:`~clinterp.io.CoordinateOverflowError`
  before the output appears, or with ``new_offset=True`` get a new offset),
* the header's min/max bounds (and, with a new offset, its offsets),
* for LAZ, the compressed point stream itself (lazrs, the same chunk boundaries as the input, so
  the same chunk size and, for variable-sized chunks, the same point counts per chunk), and the
  header fields that locate what follows it (start of the first EVLR, start of the internal
  waveform data), which move when the compressed size changes,
* between LAS and LAZ, the point format's compression bit, the LASzip VLR (added or removed) and
  the offsets that move with it.

Every other byte (all VLRs and EVLRs with their reserved fields, the gap before the points, the
waveform packets, extra bytes, creation date, legacy counts, GUID) is copied. An external
waveform file (``NAME.wdp`` beside a file whose global encoding says so) is copied beside the
output. A COPC input (``.copc.laz``) is read as the LAZ file it is; its COPC info VLR and
hierarchy EVLR describe an octree of the uncorrected points and byte offsets of the input's
compressed chunks, both wrong after correction, so they are left out of the output, which is a
plain LAZ 1.4 file; writing ``.copc.laz`` is refused (see :func:`~clinterp.io.check_output`).

Reading: uncompressed records are read with ``readinto`` into one buffer per chunk; LAZ is
decompressed with lazrs, on every core with ``parallel=True``. Coordinates are float64.

A file from another format becomes a new LAS 1.2 point-format-0 file (laspy), with scale
:data:`NEW_LAS_SCALE` and an integer offset at the first chunk's minimum.
"""

from __future__ import annotations

import copy
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ._base import (
    DEFAULT_FILE_CHUNK,
    AtomicOutput,
    Chunk,
    CloudReader,
    CoordinateOverflowError,
    Writer,
    copy_range,
    open_output,
    optional,
)

__all__ = ["NEW_LAS_SCALE", "LasLayout", "LasPassWriter", "LasReader", "LasWriter",
           "choose_offsets", "parse_layout"]

#: scale of the integer coordinates of a LAS file written from another format
NEW_LAS_SCALE = 1e-4

_LASZIP = (b"laszip encoded", 22204)
_COPC_INFO = (b"copc", 1)
_COPC_HIERARCHY = (b"copc", 1000)
#: standard record length of each point format (extra bytes come on top)
_RECORD_LENGTH = {0: 20, 1: 28, 2: 26, 3: 34, 4: 57, 5: 63, 6: 30, 7: 36, 8: 38, 9: 59, 10: 67}
_INT32 = np.dtype("<i4")


@dataclass
class Record:
    """One VLR or EVLR: where its bytes are and what it is."""

    start: int
    size: int  # header + data
    user_id: bytes
    record_id: int
    data_start: int

    @property
    def key(self) -> tuple[bytes, int]:
        return (self.user_id, self.record_id)


@dataclass
class LasLayout:
    """Where everything is in a LAS/LAZ file (parsed from its raw bytes)."""

    path: Path
    file_size: int
    version: tuple[int, int]
    header_size: int
    offset_to_points: int
    point_format: int
    compressed: bool
    record_length: int
    n_points: int
    scales: np.ndarray
    offsets: np.ndarray
    global_encoding: int
    waveform_start: int
    evlr_start: int
    vlrs: list[Record] = field(default_factory=list)
    evlrs: list[Record] = field(default_factory=list)
    vlr_end: int = 0
    #: end of the point records (uncompressed) or of the region the compressed stream may use
    points_end: int = 0
    laszip: bytes | None = None
    copc: bool = False

    @property
    def extra_bytes(self) -> int:
        return self.record_length - _RECORD_LENGTH[self.point_format]

    @property
    def external_waveform(self) -> bool:
        return bool(self.global_encoding & 0x4) and self.point_format in (4, 5, 9, 10)


def _fail(path: Path, why: str) -> ValueError:
    return ValueError(f"{path}: not a readable LAS/LAZ file ({why})")


def parse_layout(path: Path) -> LasLayout:
    """Parse the header, VLRs and EVLRs of a LAS/LAZ file, checking every offset and size.

    Every count and offset in the header is checked against the file's size before anything is
    read by it (the number of VLRs against the room before the point data, the number of EVLRs
    against the room after the first, the point records against the file and against what the
    header places after them, a LAZ file's chunk table against its compressed data), so a
    damaged header fails at once with the field it got wrong.

    Raises
    ------
    ValueError
        Not a LAS file, a header or record running past the end of the file, counts that
        cannot fit it, an unknown point format, a record length too short for it, scales that
        overflow float64, a LAZ file without its LASzip VLR or whose LASzip VLR or chunk table
        disagree with the header, truncated point records ("truncated LAS file", with the
        counts).
    """
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(375)
        if len(head) < 227 or head[:4] != b"LASF":
            raise _fail(path, "no LASF signature" if head[:4] != b"LASF"
                        else f"{size} bytes, shorter than a LAS header")
        major, minor = head[24], head[25]
        (hsize,) = struct.unpack_from("<H", head, 94)
        opd, nvlr = struct.unpack_from("<II", head, 96)
        pfb = head[104]
        (rlen,) = struct.unpack_from("<H", head, 105)
        (legacy_n,) = struct.unpack_from("<I", head, 107)
        scales = np.array(struct.unpack_from("<3d", head, 131))
        offsets = np.array(struct.unpack_from("<3d", head, 155))
        (genc,) = struct.unpack_from("<H", head, 6)
        if major != 1 or minor > 4:
            raise _fail(path, f"LAS version {major}.{minor}")
        need = 375 if minor >= 4 else 235 if minor == 3 else 227
        if hsize < need or hsize > size:
            raise _fail(path, f"header size {hsize} for LAS {major}.{minor} (expected >= {need} "
                        f"within the file's {size} bytes)")
        wf = struct.unpack_from("<Q", head, 227)[0] if minor >= 3 else 0
        evlr_start, nevlr, n = 0, 0, legacy_n
        if minor >= 4:
            evlr_start, nevlr, n = struct.unpack_from("<QIQ", head, 235)
        pf = pfb & 0x3F
        compressed = bool(pfb & 0xC0)
        if pf not in _RECORD_LENGTH:
            raise _fail(path, f"point format {pf}")
        if rlen < _RECORD_LENGTH[pf]:
            raise _fail(path, f"record length {rlen} is shorter than point format {pf}'s "
                        f"{_RECORD_LENGTH[pf]} bytes")
        if not (np.isfinite(scales).all() and (scales != 0).all() and np.isfinite(offsets).all()):
            raise _fail(path, f"scales {scales.tolist()} / offsets {offsets.tolist()} must be "
                        "finite and the scales non-zero")
        with np.errstate(over="ignore"):
            reach = np.abs(scales) * 2.0**31 + np.abs(offsets)
        if not np.isfinite(reach).all():  # X * scale + offset would overflow to infinity
            raise _fail(path, f"scales {scales.tolist()} / offsets {offsets.tolist()} take "
                        "int32 coordinates beyond the range of float64")
        if opd < hsize or opd > size:
            raise _fail(path, f"offset to point data {opd} outside [{hsize}, {size}]")
        if nvlr * 54 > opd - hsize:  # every VLR has a 54-byte header
            raise _fail(path, f"number of VLRs {nvlr}: the {opd - hsize} bytes between the "
                        f"header and the point data (offset to point data {opd}) hold at most "
                        f"{(opd - hsize) // 54}")
        vlrs, pos = _read_records(f, path, hsize, nvlr, "VLR", opd,
                                  "the start of the point data")
        layout = LasLayout(path, size, (major, minor), hsize, opd, pf, compressed, rlen, int(n),
                           scales, offsets, genc, int(wf), int(evlr_start), vlrs, [], pos)
        laz = [v for v in vlrs if v.key == _LASZIP]
        if compressed:
            if not laz:
                raise _fail(path, "compressed point format without a LASzip VLR")
            f.seek(laz[0].data_start)
            layout.laszip = f.read(laz[0].size - 54)
        layout.copc = any(v.key == _COPC_INFO for v in vlrs)
        # what the header places after the point records (EVLRs, waveform data packets)
        follows = []
        if minor >= 4 and nevlr and opd <= evlr_start <= size:
            follows.append((int(evlr_start), "the first EVLR"))
        if minor >= 3 and genc & 0x2 and opd <= wf <= size and not layout.external_waveform:
            follows.append((int(wf), "the waveform data packets"))
        follows.sort()
        if not compressed:
            layout.points_end = opd + layout.n_points * rlen
            if layout.points_end > size:
                have = (min([size] + [a for a, _ in follows]) - opd) // rlen
                raise ValueError(
                    f"{path}: truncated LAS file: {size} bytes hold {have} of the "
                    f"{layout.n_points} point records the header announces"
                )
        if minor >= 4 and nevlr:
            if evlr_start > size:
                raise ValueError(f"{path}: truncated LAS file: {size} bytes, the header puts "
                                 f"its first EVLR at byte {evlr_start}")
            if evlr_start < opd:
                raise _fail(path, f"first EVLR at {evlr_start}, before the point data at {opd}")
            if nevlr * 60 > size - evlr_start:  # every EVLR has a 60-byte header
                raise _fail(path, f"number of EVLRs {nevlr}: the {size - evlr_start} bytes "
                            f"from the first EVLR (at byte {evlr_start}) to the end of the file "
                            f"hold at most {(size - evlr_start) // 60}")
        if not compressed:
            # the records end where the first thing the header places after them starts: more
            # records than fit there are the header's error, not EVLR or waveform bytes to read
            # as points
            for start, what in follows[:1]:
                if layout.points_end > start:
                    raise ValueError(
                        f"{path}: truncated LAS file: the header announces "
                        f"{layout.n_points} point records of {rlen} bytes from byte {opd}, "
                        f"but {what} starts at byte {start}: room for {(start - opd) // rlen}"
                    )
        if compressed:
            # the compressed stream ends where the first thing the header places after it starts
            ends = [size]
            if minor >= 3 and wf and not layout.external_waveform and wf >= opd:
                ends.append(int(wf))
            if minor >= 4 and nevlr:
                ends.append(int(evlr_start))
            layout.points_end = min(ends)
            _check_laz(f, layout)
        if minor >= 4:
            layout.evlrs, _ = _read_records(f, path, int(evlr_start), nevlr, "EVLR", size,
                                            "the end of the file")
    return layout


def _check_laz(f: BinaryIO, lay: LasLayout) -> None:
    """Check a LAZ file's LASzip VLR and chunk table against its header and size, before lazrs
    sees them (lazrs panics on a record length its items do not match, and sizes its chunk
    table by the count it reads).

    Raises
    ------
    ValueError
        Items of another size than the point records, a chunk size of 0, a chunk table outside
        the compressed data or listing more chunks than it can hold, fewer points in the chunks
        than the header announces ("truncated").
    """
    path, vlr = lay.path, lay.laszip
    assert vlr is not None
    if len(vlr) < 34:
        raise _fail(path, f"LASzip VLR of {len(vlr)} bytes, shorter than its 34-byte header")
    compressor = struct.unpack_from("<H", vlr, 0)[0]
    (chunk_size,) = struct.unpack_from("<I", vlr, 12)
    (n_items,) = struct.unpack_from("<H", vlr, 32)
    if 34 + 6 * n_items > len(vlr):
        raise _fail(path, f"LASzip VLR lists {n_items} items in {len(vlr)} bytes")
    item_bytes = sum(struct.unpack_from("<H", vlr, 34 + 6 * i + 2)[0] for i in range(n_items))
    if item_bytes != lay.record_length:
        raise _fail(path, f"the LASzip VLR's items hold {item_bytes} bytes per point, the "
                    f"header's point record length is {lay.record_length}")
    if chunk_size == 0:
        raise _fail(path, "LASzip VLR chunk size 0")
    if compressor not in (2, 3) or lay.n_points == 0:  # 1: no chunks, no chunk table
        return
    opd, end = lay.offset_to_points, lay.points_end
    if opd + 8 > end:
        raise ValueError(f"{path}: truncated LAZ file: {end - opd} bytes of compressed data, "
                         f"the header announces {lay.n_points} points")
    f.seek(opd)
    (table,) = struct.unpack("<q", f.read(8))
    if table == -1:  # written by a writer that could not seek back: in the file's last 8 bytes
        f.seek(lay.file_size - 8)
        (table,) = struct.unpack("<q", f.read(8))
    if not opd + 8 <= table <= lay.file_size - 8:
        raise ValueError(f"{path}: truncated or corrupted LAZ file: its chunk table is at byte "
                         f"{table}, outside the compressed data (bytes {opd + 8} to "
                         f"{lay.file_size} of the file)")
    f.seek(table)
    _, n_chunks = struct.unpack("<II", f.read(8))
    room = max(table - opd - 8, 0)  # every chunk takes at least a byte
    if n_chunks == 0 or n_chunks > lay.n_points or n_chunks > room:
        raise _fail(path, f"the LAZ chunk table lists {n_chunks} chunks for "
                    f"{lay.n_points} points in {room} bytes of compressed data")
    if chunk_size != 0xFFFFFFFF and lay.n_points > n_chunks * chunk_size:
        raise ValueError(f"{path}: truncated LAZ file: the header announces {lay.n_points} "
                         f"points, its chunk table lists {n_chunks} chunk(s) of {chunk_size}, "
                         f"which hold at most {n_chunks * chunk_size}")


def _variable_chunks(lay: LasLayout) -> bool:
    """Whether a LAZ file's chunks are variable-sized (chunk size 0xFFFFFFFF, as in COPC)."""
    assert lay.laszip is not None
    return struct.unpack_from("<I", lay.laszip, 12)[0] == 0xFFFFFFFF


def _lazrs(path: Path, what: str, fn: Any, *args: Any) -> Any:
    """``fn(*args)``, a lazrs call on a file's data, with whatever damaged data makes lazrs
    raise (its ``LazrsError``, ``OSError``, and the ``PanicException`` of a Rust panic, which
    derives from ``BaseException``) as a ValueError naming the file."""
    try:
        return fn(*args)
    except (KeyboardInterrupt, SystemExit, GeneratorExit):
        raise
    except BaseException as exc:
        raise ValueError(f"{path}: {what} ({type(exc).__name__}: {exc})") from None


def _read_records(f: BinaryIO, path: Path, pos: int, count: int, kind: str, limit: int,
                  limit_name: str) -> tuple[list[Record], int]:
    """Parse ``count`` VLRs (54-byte headers, u16 length) or EVLRs (60 bytes, u64) from ``pos``,
    each ending by ``limit``; the records and the position after the last."""
    head, fmt = (54, "<H") if kind == "VLR" else (60, "<Q")
    out: list[Record] = []
    for i in range(count):
        f.seek(pos)
        h = f.read(head)
        if len(h) < head or pos + head > limit:
            raise _fail(path, f"{kind} {i} of {count} runs past {limit_name}")
        (rl,) = struct.unpack_from(fmt, h, 20)
        rec = Record(pos, head + rl, h[2:18].split(b"\0", 1)[0],
                     struct.unpack_from("<H", h, 18)[0], pos + head)
        if pos + rec.size > limit:
            raise _fail(path, f"{kind} {i} ({rec.user_id!r}, {rec.record_id}) runs past "
                        f"{limit_name}")
        out.append(rec)
        pos += rec.size
    return out, pos


def _xyz_view(buf: np.ndarray, record_length: int) -> np.ndarray:
    """The ``(m, 3)`` int32 X, Y, Z fields of ``m`` packed records (a strided view)."""
    m = len(buf) // record_length if buf.ndim == 1 else buf.shape[0]
    return np.ndarray((m, 3), dtype=_INT32, buffer=buf, strides=(record_length, 4))


@dataclass
class LasRaw:
    """The records of one chunk, and (LAZ) the points of each compressed chunk in it."""

    records: np.ndarray  # uint8, (m * record_length,)
    laz_chunks: list[int] | None = None
    #: ``records`` is a map of the output file itself: nothing to write
    mapped: bool = False


class LasReader(CloudReader):
    """Reader of ``.las``/``.laz``/``.copc.laz`` (see the module notes)."""

    format = "las"
    always_finite = True

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.layout = parse_layout(path)
        self.dtype = np.dtype(np.float64)
        self.scales = self.layout.scales
        self.offsets = self.layout.offsets
        self.parallel = True

    @property
    def n(self) -> int:
        return self.layout.n_points

    def raw_chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        lay = self.layout
        if lay.n_points == 0:
            return
        if lay.compressed:
            yield from self._laz_chunks(size)
            return
        L = lay.record_length
        with open(self.path, "rb", buffering=0) as f:
            f.seek(lay.offset_to_points)
            for start in range(0, lay.n_points, size):
                m = min(size, lay.n_points - start)
                buf = np.empty(m * L, np.uint8)
                got = f.readinto(buf.data)
                if got != buf.nbytes:
                    raise ValueError(f"{self.path}: truncated LAS file: point records end "
                                     f"after {start + (got or 0) // L} of {lay.n_points}")
                yield Chunk(start, None, LasRaw(buf), decode=partial(self._decode, buf))

    def _decode(self, buf: np.ndarray) -> np.ndarray:
        ints = _xyz_view(buf, self.layout.record_length)
        xyz = np.empty(ints.shape)
        for j in range(3):  # column by column: 2.5x faster than broadcasting over (m, 3)
            col = xyz[:, j]
            np.multiply(ints[:, j], self.scales[j], out=col)
            col += self.offsets[j]
        return xyz

    def laz_chunk_counts(self, f: BinaryIO) -> list[int]:
        """Points in each compressed chunk (from the chunk table for variable-sized chunks)."""
        lazrs = optional("lazrs")
        lay = self.layout
        assert lay.laszip is not None
        vlr = _lazrs(self.path, "unreadable LASzip VLR", lazrs.LazVlr, lay.laszip)
        cs = vlr.chunk_size()
        if not vlr.uses_variable_size_chunks():
            full, rest = divmod(lay.n_points, cs)
            return [cs] * full + ([rest] if rest else [])
        f.seek(lay.offset_to_points)
        table = _lazrs(self.path, "unreadable LAZ chunk table", lazrs.read_chunk_table, f, vlr)
        if table is None:
            raise _fail(self.path, "variable-sized LAZ chunks without a chunk table")
        counts = [int(c[0]) for c in table]
        if sum(counts) != lay.n_points:
            raise _fail(self.path, f"the LAZ chunk table holds {sum(counts)} points, the header "
                        f"{lay.n_points}")
        return counts

    def _laz_chunks(self, size: int) -> Iterator[Chunk]:
        lazrs = optional("lazrs")
        lay = self.layout
        L = lay.record_length
        with open(self.path, "rb") as f:
            counts = self.laz_chunk_counts(f)
            f.seek(lay.offset_to_points)
            # one chunk has nothing to share among cores, and lazrs's parallel decompressor
            # allocates a whole chunk size of records per chunk: 5 GB for a (damaged) chunk
            # size of 1.7e8 over 150 points, 3.5 s, where the serial one takes 2 ms
            par = self.parallel and len(counts) > 1
            cls = lazrs.ParLasZipDecompressor if par else lazrs.LasZipDecompressor
            dec = _lazrs(self.path, "unreadable LAZ point stream", cls, f, lay.laszip)
            if not par and not _variable_chunks(lay):
                # the serial decoder takes any number of points per call: pieces of at most
                # `size`, so a chunk that claims more points than memory holds runs out of data
                # rather than of memory (the writer cuts fixed-size chunks where they were)
                full, rest = divmod(lay.n_points, size)
                counts = [size] * full + ([rest] if rest else [])
            start = i = 0
            while i < len(counts):
                group = [counts[i]]
                i += 1
                while i < len(counts) and sum(group) + counts[i] <= max(size, group[0]):
                    group.append(counts[i])
                    i += 1
                m = sum(group)
                buf = np.empty(m * L, np.uint8)
                _lazrs(self.path, f"truncated or corrupted LAZ file: decoding its points "
                       f"{start}..{start + m - 1} of the {lay.n_points} the header announces "
                       "failed", dec.decompress_many, buf.data)
                yield Chunk(start, None, LasRaw(buf, group), decode=partial(self._decode, buf))
                start += m

    def passthrough_writer(self, path: Path, target: Path, **options: Any) -> Writer:
        self.parallel = bool(options.get("parallel", True))
        return LasPassWriter(self.layout, path, target, **options)


def has_record_kernel(model: Any) -> bool:
    """Whether ``model`` corrects LAS records in place (a Bernstein DistortionModel)."""
    return callable(getattr(model, "correct_records", None)) and \
        getattr(model, "basis", None) == "bernstein"


def choose_offsets(lo: np.ndarray, hi: np.ndarray, scales: np.ndarray | None,
                   target: Path) -> np.ndarray:
    """A coordinate offset that holds ``[lo, hi]`` in int32 at ``scales``: the centre, rounded
    to whole units (to thousands where that still fits).

    Raises
    ------
    CoordinateOverflowError
        The span is wider than 32-bit integers hold at that scale.
    """
    sc = np.full(3, NEW_LAS_SCALE) if scales is None else np.asarray(scales, float)
    centre = (np.asarray(lo, float) + np.asarray(hi, float)) / 2
    lim = 2**31 - 2
    for j in range(3):
        if (hi[j] - lo[j]) / 2 / abs(sc[j]) > lim:
            raise CoordinateOverflowError(
                f"output {str(target)!r}: the corrected {'xyz'[j]} coordinates span "
                f"[{lo[j]}, {hi[j]}], wider than 32-bit integers hold at scale {sc[j]} "
                "whatever the offset",
                axis=j, lo=float(lo[j]), hi=float(hi[j]),
            )
    out = np.round(centre / 1000) * 1000
    ok = np.maximum(np.abs(hi - out), np.abs(lo - out)) / np.abs(sc) <= lim
    return np.where(ok, out, np.round(centre))


def _encode(xyz: np.ndarray, ints: np.ndarray, scales: np.ndarray, offsets: np.ndarray,
            target: Path) -> tuple[np.ndarray, np.ndarray]:
    """Round corrected coordinates into the int32 fields ``ints``; their min and max.

    ``rint((x - offset) / scale)``, as laspy computes it, column by column (contiguous
    temporaries: about 3x faster than broadcasting over ``(m, 3)``).
    """
    xyz = np.asarray(xyz, np.float64)
    lo, hi = np.empty(3), np.empty(3)
    t = np.empty(len(xyz))
    for j in range(3):
        np.subtract(xyz[:, j], offsets[j], out=t)
        t /= scales[j]
        np.rint(t, out=t)
        lo[j], hi[j] = (t.min(), t.max()) if len(t) else (0.0, -1.0)
        if not (-(2**31) <= lo[j] and hi[j] <= 2**31 - 1):
            c = "xyz"[j]
            if np.isnan(lo[j]) or np.isnan(hi[j]):
                raise CoordinateOverflowError(
                    f"output {str(target)!r}: corrected {c} coordinates include NaN, which "
                    "LAS integer coordinates cannot hold", axis=j, lo=float(lo[j]),
                    hi=float(hi[j]))
            vals = (lo[j] * scales[j] + offsets[j], hi[j] * scales[j] + offsets[j])
            raise CoordinateOverflowError(
                f"output {str(target)!r}: corrected {c} coordinates (range "
                f"[{vals[0]:.6g}, {vals[1]:.6g}]) do not fit the file's int32 coordinates at "
                f"scale {scales[j]}, offset {offsets[j]} (that holds "
                f"[{-(2**31) * scales[j] + offsets[j]:.6g}, "
                f"{(2**31 - 1) * scales[j] + offsets[j]:.6g}]); pass new_offset=True "
                "to give the output a new offset",
                axis=j, lo=float(vals[0]), hi=float(vals[1]),
            )
        np.copyto(ints[:, j], t, casting="unsafe")
    return lo, hi


class LasPassWriter(Writer):
    """Writes a corrected copy of a LAS/LAZ file (see the module notes).

    Parameters
    ----------
    src : LasLayout
        The input's layout.
    path : Path
        The temporary file to write.
    target : Path
        The final name (its extension chooses LAS or LAZ; the ``.wdp`` companion is named
        after it).
    parallel : bool
        Compress on every core.
    offsets : array_like, optional
        New coordinate offsets (default: the input's).
    """

    def __init__(self, src: LasLayout, path: Path, target: Path, *, parallel: bool = True,
                 offsets: Any = None, mapped: bool = False) -> None:
        self.src = src
        self.target = target
        self.companions: list[tuple[Path, Path]] = []
        self.compress = target.suffix.lower() == ".laz"
        self.offsets = src.offsets if offsets is None else np.asarray(offsets, np.float64)
        self.scales = src.scales
        self.lo = np.full(3, np.inf)
        self.hi = np.full(3, -np.inf)
        self.compressor: Any = None
        self.variable = False
        # LAS -> LAS with the record kernel: copy the whole file in the kernel (as cp does) and
        # correct the copy's records where they lie, through memory-mapped windows
        self.mapped = bool(mapped and not src.compressed and not self.compress and not src.copc)
        self.f: BinaryIO = open_output(path)
        try:
            self._start(parallel)
        except BaseException:
            self.f.close()
            raise

    def _start(self, parallel: bool) -> None:
        src = self.src
        drop = {_COPC_INFO} if src.copc else set()
        self.vlr_blocks: list[tuple[int, int] | bytes] = []  # (start, size) in src, or bytes
        lazrs = optional("lazrs") if self.compress else None
        laszip = src.laszip
        for v in src.vlrs:
            if v.key in drop or (v.key == _LASZIP and not self.compress):
                continue
            self.vlr_blocks.append((v.start, v.size))
        if self.compress and laszip is None:
            assert lazrs is not None
            laszip = bytes(lazrs.LazVlr.new_for_compression(src.point_format,
                                                            src.extra_bytes).record_data())
            self.vlr_blocks.append(
                struct.pack("<H16sHH32s", 0, _LASZIP[0], _LASZIP[1], len(laszip),
                            b"by clinterp (lazrs)") + laszip)
        self.laszip = laszip
        gap = src.offset_to_points - src.vlr_end
        with open(src.path, "rb") as fin:
            copy_range(fin, self.f, 0, src.header_size)
            for b in self.vlr_blocks:
                if isinstance(b, bytes):
                    self.f.write(b)
                else:
                    copy_range(fin, self.f, b[0], b[0] + b[1])
            copy_range(fin, self.f, src.vlr_end, src.vlr_end + gap)
        self.f.seek(0, 2)
        self.offset_to_points = self.f.tell()
        if self.mapped:
            assert self.offset_to_points == src.offset_to_points
        if self.compress:
            assert lazrs is not None
            vlr = lazrs.LazVlr(laszip)
            # fixed-size chunks: compress_many cuts them where the input had them (every
            # chunk_size points); variable-sized ones keep the input's counts per chunk
            self.variable = bool(vlr.uses_variable_size_chunks())
            # lazrs's parallel compressor reserves a chunk size of records up front (it aborted
            # the process on a damaged chunk size of 7.4e8, 26 GB); one chunk has nothing to
            # share among cores anyway, and the serial codec writes the same bytes
            one_chunk = not self.variable and vlr.chunk_size() >= src.n_points
            par = parallel and not one_chunk
            cls = lazrs.ParLasZipCompressor if par else lazrs.LasZipCompressor
            self.compressor = cls(self.f, vlr)
        if src.external_waveform:
            wdp = src.path.with_suffix(".wdp")
            if wdp.exists():
                final = self.target.with_suffix(".wdp")
                if not (final.exists() and final.samefile(wdp)):
                    tmp = AtomicOutput.name_for(final)
                    self.companions.append((tmp, final))
                    with open(wdp, "rb") as fi, open_output(tmp) as fo:
                        copy_range(fi, fo, 0, None)

    def encode(self, chunk: Chunk, xyz: np.ndarray, normals: np.ndarray | None = None) -> LasRaw:
        if normals is not None:
            super().encode(chunk, xyz, normals)  # raises: LAS has no normal fields
        raw: LasRaw = chunk.raw
        lo, hi = _encode(xyz, _xyz_view(raw.records, self.src.record_length), self.scales,
                         self.offsets, self.target)
        self.lo = np.minimum(self.lo, lo)
        self.hi = np.maximum(self.hi, hi)
        return raw

    def mapped_chunks(self, size: int) -> Iterator[Chunk]:
        """Chunks whose records are read-write memory maps of the output's own records (only
        when the writer was made with ``mapped=True`` and the output is uncompressed LAS);
        :meth:`correct_in_place` corrects them where they lie, :meth:`write_encoded` takes
        their bounds, and dropping a chunk unmaps it."""
        assert self.mapped
        L = self.src.record_length
        n = self.src.n_points
        opd = self.offset_to_points
        with open(self.src.path, "rb") as fin:
            for start in range(0, n, size):
                m = min(size, n - start)
                # the chunk's records, copied in the kernel (in the reader thread, beside the
                # previous chunk's correction), then mapped
                copy_range(fin, self.f, opd + start * L, opd + (start + m) * L)
                yield Chunk(start, None, LasRaw(self._map(opd + start * L, m * L), mapped=True))

    def _map(self, offset: int, length: int) -> np.ndarray:
        """A writeable view of bytes ``[offset, offset + length)`` of the output, mapped with its
        pages populated here (in the reader thread) rather than faulted in by the kernel."""
        import mmap

        start = offset - offset % mmap.ALLOCATIONGRANULARITY
        flags = mmap.MAP_SHARED | getattr(mmap, "MAP_POPULATE", 0)
        mm = mmap.mmap(self.f.fileno(), offset + length - start, flags=flags,
                       prot=mmap.PROT_READ | mmap.PROT_WRITE, offset=start)
        return np.frombuffer(mm, np.uint8, count=length, offset=offset - start)

    def fused(self, model: Any, outside: str) -> bool:
        """Whether :meth:`correct_in_place` can serve ``model`` (a Bernstein
        :class:`~clinterp.DistortionModel`; not the ``"nan"`` rule, which integers cannot
        hold)."""
        return has_record_kernel(model) and outside in ("extrapolate", "clamp", "raise")

    def correct_in_place(self, model: Any, chunk: Chunk, outside: str, backend: str,
                         device: Any) -> tuple[LasRaw, int]:
        """Correct the chunk's records in place with the model's record kernel (no float
        coordinates on the host): the encoded chunk for :meth:`write_encoded` and the number of
        points outside the box.

        Raises
        ------
        OutsideDomainError
            ``outside="raise"`` and points outside the box (``first_index`` within the chunk).
        CoordinateOverflowError
            A corrected point leaves the int32 fields (the message gives the range).
        """
        from ..errors import OutsideDomainError

        raw: LasRaw = chunk.raw
        src = self.src
        L = src.record_length
        flags, lo, hi = model.correct_records(
            raw.records, L, src.scales, src.offsets, self.offsets,
            outside="extrapolate" if outside == "raise" else outside, backend=backend,
            device=device)
        out = flags & 1
        n_out = int(np.count_nonzero(out))
        if outside == "raise" and n_out:
            raise OutsideDomainError(
                f"{n_out} point(s) outside the model's box, the first at row "
                f"{int(np.argmax(out))}", count=n_out, first_index=int(np.argmax(out)))
        bad = flags & 2
        ints = _xyz_view(raw.records, L)
        if bad.any():  # those records kept their input fields: say what they became
            sel = np.nonzero(bad)[0]
            xyz = ints[sel] * src.scales + src.offsets
            fixed = np.asarray(model.correct(xyz, outside=outside if outside != "raise"
                                             else "extrapolate", backend=backend,
                                             device=device))
            _encode(fixed, np.empty((len(sel), 3), _INT32), self.scales, self.offsets,
                    self.target)
        self.lo = np.minimum(self.lo, lo)
        self.hi = np.maximum(self.hi, hi)
        return raw, n_out

    def write_encoded(self, raw: LasRaw) -> None:
        L = self.src.record_length
        if raw.mapped:
            return
        if self.compressor is None:
            self.f.write(raw.records.data)
        elif self.variable:
            assert raw.laz_chunks is not None, "variable-sized LAZ chunks need their counts"
            parts, pos = [], 0
            for c in raw.laz_chunks:
                parts.append(raw.records[pos : pos + c * L])
                pos += c * L
            self.compressor.compress_chunks(parts)
        else:
            self.compressor.compress_many(raw.records)

    def close(self) -> None:
        if self.f.closed:
            return
        try:
            self._finish()
        finally:
            self.f.close()

    def abort(self) -> None:
        self.f.close()

    def _finish(self) -> None:
        src, f = self.src, self.f
        if self.mapped:  # the records are in place: what follows them, bounds (and offsets)
            f.seek(0, 2)
            with open(src.path, "rb") as fin:
                copy_range(fin, f, src.points_end, None)
            self._patch_coordinates()
            return
        if self.compressor is not None:
            self.compressor.done()
        f.seek(0, 2)
        points_end = f.tell()
        src_points_end = src.points_end
        drop_evlr = {_COPC_HIERARCHY} if src.copc else set()
        evlr_at = src.evlrs[0].start if src.evlrs else src.file_size
        with open(src.path, "rb") as fin:
            # between the points and the EVLRs (LAS 1.3 waveform data packets, ...)
            copy_range(fin, f, src_points_end, max(src_points_end, evlr_at))
            new_evlr_start = f.tell()
            kept = [e for e in src.evlrs if e.key not in drop_evlr]
            for e in kept:
                copy_range(fin, f, e.start, e.start + e.size)
            last = src.evlrs[-1].start + src.evlrs[-1].size if src.evlrs else src.file_size
            copy_range(fin, f, max(last, src_points_end), None)  # anything trailing
        shift = points_end - src_points_end
        p = self._patch
        pfb = src.point_format | (0x80 if self.compress else 0)
        p(104, "<B", pfb)
        p(96, "<I", self.offset_to_points)
        p(100, "<I", len(self.vlr_blocks))
        self._patch_coordinates()
        if src.version[1] >= 3 and src.waveform_start >= src.offset_to_points and \
                not src.external_waveform and src.waveform_start:
            p(227, "<Q", src.waveform_start + shift)
        if src.version[1] >= 4:
            p(235, "<Q", new_evlr_start if kept else 0)
            p(243, "<I", len(kept))

    def _patch_coordinates(self) -> None:
        """The header's bounds (of the written integers) and, when new, its offsets."""
        if self.lo[0] <= self.hi[0]:
            mins = self.lo * self.scales + self.offsets
            maxs = self.hi * self.scales + self.offsets
            self._patch(179, "<6d", maxs[0], mins[0], maxs[1], mins[1], maxs[2], mins[2])
        if self.offsets is not self.src.offsets:
            self._patch(155, "<3d", *self.offsets)

    def _patch(self, offset: int, fmt: str, *values: Any) -> None:
        self.f.seek(offset)
        self.f.write(struct.pack(fmt, *values))


class LasWriter(Writer):
    """A new LAS 1.2 point-format-0 file (laspy) from another format's coordinates."""

    def __init__(self, path: Path, *, offsets: Any = None, **_: Any) -> None:
        self.path = path
        self.companions = []
        self.offsets = None if offsets is None else np.asarray(offsets, np.float64)
        self.w: Any = None
        self.compress = path.suffix.lower() == ".laz"

    def _open(self, header: Any) -> None:
        laspy = optional("laspy")
        self.w = laspy.open(open_output(self.path), mode="w", header=header,
                            do_compress=self.compress, closefd=True)

    def _header(self, xyz: np.ndarray | None) -> Any:
        laspy = optional("laspy")
        hdr = laspy.LasHeader(point_format=0, version="1.2")
        if self.offsets is not None:
            hdr.offsets = self.offsets
        elif xyz is not None and len(xyz):
            hdr.offsets = np.floor(np.min(xyz, axis=0))
        hdr.scales = np.full(3, NEW_LAS_SCALE)
        return copy.deepcopy(hdr)

    def write_encoded(self, item: tuple[Chunk, np.ndarray]) -> None:
        laspy = optional("laspy")
        xyz = np.asarray(item[1], dtype=np.float64)
        if self.w is None:
            self._open(self._header(xyz))
        pts = laspy.ScaleAwarePointRecord.zeros(len(xyz), header=self.w.header)
        hdr = self.w.header
        ints = np.empty((len(xyz), 3), _INT32)
        _encode(xyz, ints, np.asarray(hdr.scales), np.asarray(hdr.offsets), self.path)
        pts.X, pts.Y, pts.Z = ints[:, 0], ints[:, 1], ints[:, 2]
        self.w.write_points(pts)

    def close(self) -> None:
        if self.w is None:
            self._open(self._header(None))
        self.w.close()

