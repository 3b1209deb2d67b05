"""``.ply``: binary (either byte order) or ascii; the ``vertex`` element needs scalar ``x y z``.

The header is parsed with plyfile. Binary vertex records are read with :class:`numpy.memmap` at
their offset, one window per chunk; every other property and element is copied byte for byte
(ascii: token for token). Coordinates stored as float32 are corrected in float32.

Vertex normals: when the vertex element has float (``float``/``double``) properties ``nx ny nz``,
:attr:`PlyReader.normals_dtype` is set and each chunk can decode them
(:meth:`~clinterp.io.Chunk.decoded_normals`); the pass-through writer then writes the corrected
normals it is given into those same fields (their stored types; ascii: reformatted like the
coordinates) and keeps their bytes when it is given none. Normals of another type (integers) are
never decoded: they are copied like any other property.
"""

from __future__ import annotations

from collections.abc import Iterator
from functools import partial
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from ._base import (
    DEFAULT_FILE_CHUNK,
    Chunk,
    CloudReader,
    Writer,
    copy_range,
    float_dtype,
    open_output,
    optional,
    to_field,
)
from .text import float_formatter

__all__ = ["NORMAL_NAMES", "PlyPassWriter", "PlyReader", "PlyWriter"]

#: the vertex properties holding a normal
NORMAL_NAMES = ("nx", "ny", "nz")


def _is_number(s: bytes) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _ply_header(path: Path) -> tuple[Any, int, bytes]:
    plyfile = optional("plyfile")
    with open(path, "rb") as f:
        head = f.read(1 << 16)
        if not head.startswith(b"ply"):
            raise ValueError(f"{path}: not a PLY file (it does not start with 'ply')")
        end = head.find(b"\nend_header")
        while end < 0 and len(head) < (1 << 24):
            more = f.read(1 << 16)
            if not more:
                break
            head += more
            end = head.find(b"\nend_header")
        if end < 0:
            raise ValueError(f"{path}: PLY header has no end_header line")
        nl = head.find(b"\n", end + 1)
        if nl < 0:
            raise ValueError(f"{path}: PLY header is truncated after end_header")
        offset = nl + 1
        f.seek(0)
        try:
            meta = plyfile.PlyData._parse_header(f)
        except UnicodeDecodeError:
            at = next((i for i, b in enumerate(head[:offset]) if b > 0x7F), None)
            line = 0 if at is None else head[:at].count(b"\n") + 1
            where = "" if at is None else f" (byte 0x{head[at]:02x} on line {line})"
            raise ValueError(f"{path}: bad PLY header: not ASCII text{where}; a PLY header is "
                             "ASCII") from None
        except Exception as exc:  # plyfile's own PlyParseError and whatever else bad text gives
            raise ValueError(f"{path}: bad PLY header ({type(exc).__name__}: {exc})") from None
    for e in meta.elements:
        if e.count < 0:
            raise ValueError(f"{path}: bad PLY header (element {e.name!r} has a negative "
                             f"count, {e.count})")
    return meta, offset, head[:offset]


class PlyReader(CloudReader):
    format = "ply"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        plyfile = optional("plyfile")
        meta, self._data_offset, self._header = _ply_header(path)
        self.text = bool(meta.text)
        self.byte_order = meta.byte_order
        names = [e.name for e in meta.elements]
        if "vertex" not in names:
            raise ValueError(f"{path}: PLY file has no 'vertex' element (elements: {names})")
        self._vi = names.index("vertex")
        self.elements = list(meta.elements)
        vert = self.elements[self._vi]
        props = [p.name for p in vert.properties]
        for c in "xyz":
            if c not in props:
                raise ValueError(
                    f"{path}: PLY vertex element lacks property {c!r} (has {props})"
                )
        if any(isinstance(p, plyfile.PlyListProperty) for p in vert.properties):
            bad = [p.name for p in vert.properties if isinstance(p, plyfile.PlyListProperty)]
            raise ValueError(
                f"{path}: PLY vertex element has list properties {bad}; only scalar vertex "
                "properties can be streamed"
            )
        self.cols = [props.index(c) for c in "xyz"]
        self._n = int(vert.count)
        bo = self.byte_order if self.byte_order in ("<", ">") else "="
        self.record = vert.dtype(bo)
        self.dtype = float_dtype(*(self.record[c] for c in "xyz"))
        #: record columns of nx, ny, nz (float properties only), else None
        self.normal_cols: list[int] | None = None
        if all(c in props for c in NORMAL_NAMES) and all(
            self.record[c].kind == "f" for c in NORMAL_NAMES
        ):
            self.normal_cols = [props.index(c) for c in NORMAL_NAMES]
            self.normals_dtype = float_dtype(*(self.record[c] for c in NORMAL_NAMES))
        if not self.text:
            before = 0
            for e in self.elements[: self._vi]:
                if any(isinstance(p, plyfile.PlyListProperty) for p in e.properties):
                    raise ValueError(
                        f"{path}: binary PLY element {e.name!r} before 'vertex' has list "
                        "properties; the vertex data cannot be located for streaming"
                    )
                before += e.count * e.dtype(bo).itemsize
            self._vertex_offset = self._data_offset + before
            self._vertex_end = self._vertex_offset + self._n * self.record.itemsize
            size = path.stat().st_size
            if size < self._vertex_end:
                raise ValueError(
                    f"{path}: truncated PLY file: {size} bytes, the vertex data alone needs "
                    f"{self._vertex_end}"
                )

    @property
    def n(self) -> int:
        return self._n

    # ascii: every element instance is one line
    def _ascii_lines(self) -> Iterator[tuple[int, bytes]]:
        with open(self.path, "rb") as f:
            f.seek(self._data_offset)
            lineno = self._header.count(b"\n")
            for line in f:
                lineno += 1
                if line.strip():
                    yield lineno, line

    def chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        if not self.text:
            isz = self.record.itemsize
            for start in range(0, self._n, size):
                m = min(size, self._n - start)
                win = np.memmap(
                    self.path, dtype=self.record, mode="r",
                    offset=self._vertex_offset + start * isz, shape=(m,),
                )
                rec = np.array(win)
                del win
                xyz = np.empty((m, 3), dtype=self.dtype)
                for j, c in enumerate("xyz"):
                    xyz[:, j] = rec[c]
                normals = None if self.normal_cols is None else partial(self._rec_normals, rec)
                yield Chunk(start, xyz, rec, decode_normals=normals)
            return
        skip = sum(e.count for e in self.elements[: self._vi])
        lines = self._ascii_lines()
        for _ in range(skip):
            next(lines, None)
        ncols = len(self.record.names)
        start = 0
        while start < self._n:
            m = min(size, self._n - start)
            rows, linenos = [], []
            for lineno, line in islice(lines, m):
                fields = line.split()
                if len(fields) != ncols:
                    raise ValueError(
                        f"{self.path}: line {lineno} has {len(fields)} values, the PLY vertex "
                        f"element has {ncols} properties"
                    )
                rows.append(fields)
                linenos.append(lineno)
            if len(rows) < m:
                raise ValueError(
                    f"{self.path}: truncated PLY file: {start + len(rows)} of {self._n} "
                    "vertices present"
                )
            try:
                xyz = np.array([[r[c] for c in self.cols] for r in rows], dtype=np.float64)
            except ValueError:
                bad = next((ln for r, ln in zip(rows, linenos) if not all(
                    _is_number(r[c]) for c in self.cols)), None)
                where = "" if bad is None else f" on line {bad}"
                raise ValueError(f"{self.path}: non-numeric vertex coordinate{where}") from None
            lines_at = np.asarray(linenos)
            normals = (None if self.normal_cols is None
                       else partial(self._ascii_normals, rows, lines_at))
            yield Chunk(start, xyz.astype(self.dtype, copy=False), rows, lines_at,
                        decode_normals=normals)
            start += m

    def _rec_normals(self, rec: np.ndarray) -> np.ndarray:
        assert self.normals_dtype is not None
        out = np.empty((len(rec), 3), dtype=self.normals_dtype)
        for j, c in enumerate(NORMAL_NAMES):
            out[:, j] = rec[c]
        return out

    def _ascii_normals(self, rows: list[list[bytes]], lines: np.ndarray) -> np.ndarray:
        assert self.normal_cols is not None and self.normals_dtype is not None
        cols = self.normal_cols
        try:
            nrm = np.array([[r[c] for c in cols] for r in rows], dtype=np.float64)
        except ValueError:
            bad = 0
            for i, r in enumerate(rows):
                try:
                    [float(r[c]) for c in cols]
                except ValueError:
                    bad = i
                    break
            raise ValueError(
                f"{self.path}: non-numeric vertex normal on line {int(lines[bad])}"
            ) from None
        return nrm.astype(self.normals_dtype, copy=False)

    def passthrough_writer(self, path: Path, target: Path, **options: Any) -> Writer:
        return PlyPassWriter(self, path)




class PlyPassWriter(Writer):
    """Rewrites the source file with new ``x y z`` (and, when given, ``nx ny nz``) values."""

    def __init__(self, src: PlyReader, path: Path) -> None:
        self.writes_normals = src.normal_cols is not None
        self.companions = []
        self.src = src
        self.f = open_output(path)
        with open(src.path, "rb") as fin:
            if src.text:
                self.f.write(src._header)
                # elements before the vertex, line for line
                skip = sum(e.count for e in src.elements[: src._vi])
                self._lines = src._ascii_lines()
                for _ in range(skip):
                    item = next(self._lines, None)
                    if item is not None:
                        self.f.write(item[1])
            else:
                copy_range(fin, self.f, 0, src._vertex_offset)

    def encode(self, chunk: Chunk, xyz: np.ndarray,
               normals: np.ndarray | None = None) -> tuple[Chunk, np.ndarray, np.ndarray | None]:
        if normals is not None and not self.writes_normals:
            super().encode(chunk, xyz, normals)  # raises
        return (chunk, xyz, normals)

    def write_encoded(self, item: tuple[Chunk, np.ndarray, np.ndarray | None]) -> None:
        chunk, xyz, normals = item
        src = self.src
        if src.text:
            fmt = float_formatter(src.dtype)
            out = []
            a, b, c = src.cols
            rows = np.asarray(xyz).tolist()
            if normals is None:
                for fields, row in zip(chunk.raw, rows):
                    fields = list(fields)
                    fields[a], fields[b], fields[c] = (fmt(v).encode() for v in row)
                    out.append(b" ".join(fields) + b"\n")
            else:
                assert src.normal_cols is not None and src.normals_dtype is not None
                nfmt = float_formatter(src.normals_dtype)
                na, nb, nc = src.normal_cols
                for fields, row, nrow in zip(chunk.raw, rows, np.asarray(normals).tolist()):
                    fields = list(fields)
                    fields[a], fields[b], fields[c] = (fmt(v).encode() for v in row)
                    fields[na], fields[nb], fields[nc] = (nfmt(v).encode() for v in nrow)
                    out.append(b" ".join(fields) + b"\n")
            self.f.write(b"".join(out))
            return
        rec = chunk.raw
        for j, name in enumerate("xyz"):
            rec[name] = to_field(xyz[:, j], rec.dtype[name], "coordinates")
        if normals is not None:
            for j, name in enumerate(NORMAL_NAMES):
                rec[name] = normals[:, j].astype(rec.dtype[name])
        self.f.write(rec.tobytes())

    def close(self) -> None:
        if self.f.closed:
            return
        src = self.src
        try:
            if src.text:
                n_vertex = src._n
                for _ in range(n_vertex):  # the vertex lines were consumed by the reader copy
                    next(self._lines, None)
                for _, line in self._lines:
                    self.f.write(line)
            else:
                with open(src.path, "rb") as fin:
                    copy_range(fin, self.f, src._vertex_end, None)
        finally:
            self.f.close()




class PlyWriter(Writer):
    """Binary little-endian PLY with ``x y z`` vertices only."""

    def __init__(self, path: Path, n: int, dtype: np.dtype) -> None:
        self.dtype = np.dtype(dtype).newbyteorder("<")
        t = "float" if self.dtype.itemsize == 4 else "double"
        self.companions = []
        self.f = open_output(path)
        self.f.write(
            (
                "ply\nformat binary_little_endian 1.0\ncomment written by clinterp\n"
                f"element vertex {int(n)}\nproperty {t} x\nproperty {t} y\nproperty {t} z\n"
                "end_header\n"
            ).encode("ascii")
        )

    def write_encoded(self, item: tuple[Chunk, np.ndarray]) -> None:
        _, xyz = item
        self.f.write(np.ascontiguousarray(xyz, dtype=self.dtype).tobytes())

    def close(self) -> None:
        self.f.close()

