"""Point-cloud files: streaming readers and writers, and bulk distortion correction of a file.

Formats (chosen by the file's extension, case-insensitive):

=================  ==========================================================================
``.npy``           ``(N, 3)`` float32 or float64, C order; read through memory maps, one chunk
                   window at a time.
``.csv`` ``.txt``  text, one point per line, with or without a header row; the delimiter is
``.xyz``           detected (semicolon, tab, comma, else whitespace); columns named ``x y z``
                   in the header are the coordinates, else the first three; extra columns are
                   kept (as text, verbatim). Blank lines and ``#`` comment lines are skipped.
``.ply``           binary (either byte order) or ascii; the header is parsed with plyfile; the
                   ``vertex`` element must have scalar ``x``, ``y``, ``z`` properties. Binary
                   vertex records are read with :class:`numpy.memmap` at their offset; every
                   other property and element is copied byte for byte (ascii: token for token).
``.las`` ``.laz``  laspy, chunked reader and writer; coordinates are the file's scaled integers
                   and are written back with the file's own scale and offset, so the only change
                   is the correction rounded to that scale; every other point field, the VLRs
                   and the header (bounds and counts updated) are kept.
=================  ==========================================================================

When the output format differs from the input's, only the coordinates are carried over.

Coordinates reach the model in their stored precision: float32 ``.npy``/``.ply`` coordinates are
corrected in float32 (float32 in, float32 out, as everywhere in clinterp); everything else in
float64.

Memory bound
------------
:func:`correct_file` holds one chunk at a time: the input window, a copy of its coordinates, the
corrected coordinates, the model's working arrays and the output records. With ``chunk`` points
per chunk that is at most about ``192 * chunk`` bytes for float64 points (``3 * 8`` bytes per
array, up to 8 such arrays; 192 MiB for the default ``chunk = 2**20``) on top of the
interpreter, numpy, pyopencl and the OpenCL runtime (about 90-130 MiB with PoCL), independent of
the file size. Measured (tests/test_pointcloud.py, slow): a 5e7-point float64 ``.npy``
(1144 MiB in, 1144 MiB out) is corrected with a peak RSS of 212 MiB at the default chunk, 92 MiB
of which was resident before streaming began (about 120 bytes per chunk point). Text
formats add the parsed lines of one chunk (about 0.5 kB per point). Output is written to a
temporary file next to the target and renamed over it at the end, so an interrupted or failed
run leaves no partial output.
"""

from __future__ import annotations

import copy
import math
import os
import secrets
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from .errors import OutsideDomainError

__all__ = [
    "DEFAULT_FILE_CHUNK",
    "FORMATS",
    "Chunk",
    "CloudReader",
    "CorrectionResult",
    "correct_file",
    "file_format",
    "open_cloud",
    "read_points",
    "write_points",
]

#: extension -> format family
FORMATS: dict[str, str] = {
    ".npy": "npy",
    ".csv": "text",
    ".txt": "text",
    ".xyz": "text",
    ".ply": "ply",
    ".las": "las",
    ".laz": "las",
}

#: points per chunk when streaming a file through :func:`correct_file`
DEFAULT_FILE_CHUNK = 1 << 20

#: scale of the integer coordinates of a LAS file written from another format
NEW_LAS_SCALE = 1e-4


def file_format(path: str | os.PathLike, name: str = "path") -> str:
    """Format family (``"npy"``, ``"text"``, ``"ply"`` or ``"las"``) of ``path``'s extension.

    Raises
    ------
    ValueError
        For an extension that is not one of :data:`FORMATS`.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(path).__name__}")
    ext = Path(path).suffix.lower()
    fmt = FORMATS.get(ext)
    if fmt is None:
        raise ValueError(
            f"{name} {str(path)!r}: unknown point-cloud format {ext or '(no extension)'!r}; "
            f"expected one of {', '.join(FORMATS)}"
        )
    return fmt


def _optional(module: str, extra: str = "io") -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"{module} is needed for this file format; install it with "
            f"`pip install 'clinterp[{extra}]'`"
        ) from None


def _float_dtype(*dts: np.dtype) -> np.dtype:
    """float32 when every coordinate is stored as float32, else float64."""
    if all(np.dtype(d).kind == "f" and np.dtype(d).itemsize == 4 for d in dts):
        return np.dtype(np.float32)
    return np.dtype(np.float64)


@dataclass
class Chunk:
    """One chunk of points read from a file.

    Attributes
    ----------
    start : int
        Index of the chunk's first point in the file.
    xyz : ndarray, shape (m, 3)
        Coordinates (float32 or float64, see :attr:`CloudReader.dtype`).
    raw : object
        The format's own records of these points (kept for writing them back).
    lines : ndarray of int or None
        For text formats, the 1-based line number of each point.
    """

    start: int
    xyz: np.ndarray
    raw: Any = None
    lines: np.ndarray | None = None

    def where(self, i: int) -> str:
        """Human description of the chunk's ``i``-th point (``row 12`` / ``row 12, line 14``)."""
        s = f"row {self.start + i}"
        if self.lines is not None:
            s += f" (line {int(self.lines[i])})"
        return s


class CloudReader:
    """A point-cloud file open for chunked reading; use :func:`open_cloud`.

    Attributes
    ----------
    path : Path
        The file.
    format : str
        ``"npy"``, ``"text"``, ``"ply"`` or ``"las"``.
    dtype : numpy.dtype
        dtype of the coordinates handed out (float32 or float64).
    """

    format = ""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.dtype = np.dtype(np.float64)

    @property
    def n(self) -> int:
        """Number of points."""
        raise NotImplementedError

    def chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        """Yield the points in chunks of at most ``size``, in file order."""
        raise NotImplementedError

    def passthrough_writer(self, path: Path) -> _Writer:
        """A writer of this reader's format that keeps every non-coordinate byte."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the file."""

    def __enter__(self) -> CloudReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.path)!r}, format={self.format!r})"


class _Writer:
    """Receives ``(chunk, corrected xyz)`` pairs in order; :meth:`close` finishes the file."""

    def write(self, chunk: Chunk, xyz: np.ndarray) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def abort(self) -> None:
        try:
            self.close()
        except Exception:  # the file is deleted anyway
            pass


# --------------------------------------------------------------------------------------- npy


class _NpyReader(CloudReader):
    format = "npy"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        try:
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
        except ValueError as exc:
            raise ValueError(f"{path}: not a readable .npy array ({exc})") from None
        if not isinstance(arr, np.ndarray):
            raise ValueError(f"{path}: expected one .npy array, got {type(arr).__name__}")
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ValueError(
                f"{path}: expected an (N, 3) array of x y z, got shape {arr.shape}"
            )
        if arr.dtype not in (np.float32, np.float64):
            raise ValueError(
                f"{path}: expected float32 or float64 coordinates, got dtype {arr.dtype}"
            )
        self.dtype = arr.dtype
        self._n = int(arr.shape[0])
        self._fortran = bool(arr.flags.f_contiguous and not arr.flags.c_contiguous)
        self._offset = int(arr.offset) if isinstance(arr, np.memmap) else 0
        self._arr = arr if (self._fortran or not isinstance(arr, np.memmap)) else None
        del arr

    @property
    def n(self) -> int:
        return self._n

    def chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        row = 3 * self.dtype.itemsize
        for start in range(0, self._n, size):
            m = min(size, self._n - start)
            if self._arr is not None:
                xyz = np.ascontiguousarray(self._arr[start : start + m])
            else:
                # a fresh map of just this window: its pages leave the RSS when it is dropped
                win = np.memmap(
                    self.path, dtype=self.dtype, mode="r",
                    offset=self._offset + start * row, shape=(m, 3),
                )
                xyz = np.array(win)
                del win
            yield Chunk(start, xyz)

    def passthrough_writer(self, path: Path) -> _Writer:
        return _NpyWriter(path, self._n, self.dtype)


class _NpyWriter(_Writer):
    def __init__(self, path: Path, n: int, dtype: np.dtype) -> None:
        self.dtype = np.dtype(dtype)
        self.f: BinaryIO = open(path, "wb")
        np.lib.format.write_array_header_1_0(
            self.f,
            {"descr": np.lib.format.dtype_to_descr(self.dtype), "fortran_order": False,
             "shape": (int(n), 3)},
        )

    def write(self, chunk: Chunk, xyz: np.ndarray) -> None:
        self.f.write(np.ascontiguousarray(xyz, dtype=self.dtype).tobytes())

    def close(self) -> None:
        self.f.close()


# -------------------------------------------------------------------------------------- text


def _detect_delimiter(line: str) -> str | None:
    for d in (";", "\t", ","):
        if d in line:
            return d
    return None


def _split(line: str, delim: str | None) -> list[str]:
    return line.split() if delim is None else [f.strip() for f in line.split(delim)]


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


class _TextReader(CloudReader):
    format = "text"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.preamble: list[str] = []  # comment and header lines before the first point
        header_line: str | None = None
        first: str | None = None
        self._first_line = 0
        with self._open() as f:
            for lineno, line in enumerate(f, 1):
                s = line.strip()
                if not s or s.startswith("#"):
                    self.preamble.append(line.rstrip("\r\n"))
                    continue
                if header_line is None:
                    fields = _split(s, _detect_delimiter(s))
                    if not all(_is_number(x) for x in fields[:3]):
                        header_line = s
                        self.preamble.append(line.rstrip("\r\n"))
                        continue
                first = s
                self._first_line = lineno
                break
        if first is None:
            raise ValueError(f"{path}: no points found (empty file or only a header)")
        self.delimiter = _detect_delimiter(first)
        self.ncols = len(_split(first, self.delimiter))
        self.header = None
        if header_line is not None:
            self.header = [x.strip("\"'") for x in _split(header_line, self.delimiter)]
            if len(self.header) != self.ncols:
                raise ValueError(
                    f"{path}: the header row has {len(self.header)} columns but line "
                    f"{self._first_line} has {self.ncols}"
                )
        if self.ncols < 3:
            raise ValueError(
                f"{path}: expected at least 3 columns (x y z), line {self._first_line} has "
                f"{self.ncols}"
            )
        self.cols = [0, 1, 2]
        if self.header is not None:
            low = [h.lower() for h in self.header]
            if all(low.count(c) == 1 for c in "xyz"):
                self.cols = [low.index(c) for c in "xyz"]
        self._n: int | None = None

    def _open(self) -> Any:
        return open(self.path, encoding="utf-8", newline=None)

    @property
    def n(self) -> int:
        if self._n is None:
            n = 0
            with self._open() as f:
                for line in islice(f, self._first_line - 1, None):
                    s = line.strip()
                    if s and not s.startswith("#"):
                        n += 1
            self._n = n
        return self._n

    def chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        start = 0
        with self._open() as f:
            numbered = enumerate(islice(f, self._first_line - 1, None), self._first_line)
            while True:
                got = list(islice(numbered, size))
                data = [(ln, t) for ln, line in got if (t := line.strip()) and t[0] != "#"]
                if data:
                    linenos = np.fromiter((d[0] for d in data), dtype=np.int64, count=len(data))
                    xyz, rows = self._parse([d[1] for d in data], linenos)
                    yield Chunk(start, xyz, rows, linenos)
                    start += len(data)
                if len(got) < size:
                    return

    def _parse(self, lines: list[str], linenos: np.ndarray) -> tuple[np.ndarray, Any]:
        """Coordinates of stripped data lines, and their fields when there are extra columns."""
        delim, ncols, cols = self.delimiter, self.ncols, self.cols
        if ncols == 3:  # fast path: numpy's C parser; any problem -> the diagnosing path
            try:
                xyz = np.loadtxt(lines, delimiter=delim, dtype=np.float64, comments=None,
                                 ndmin=2)
            except ValueError:
                pass
            else:
                if xyz.shape == (len(lines), 3):
                    return xyz[:, cols], None
        rows = [t.split() if delim is None else t.split(delim) for t in lines]
        for i, r in enumerate(rows):
            if len(r) != ncols:
                raise ValueError(
                    f"{self.path}: line {int(linenos[i])} has {len(r)} columns, expected "
                    f"{ncols} (like line {self._first_line})"
                )
        try:
            xyz = np.array([[r[c] for c in cols] for r in rows], dtype=np.float64)
        except ValueError:
            for r, ln in zip(rows, linenos):
                for c in cols:
                    if not _is_number(r[c]):
                        raise ValueError(
                            f"{self.path}: line {int(ln)}, column {c + 1}: cannot read "
                            f"{r[c].strip()!r} as a number"
                        ) from None
            raise
        return xyz, (rows if ncols > 3 else None)

    def passthrough_writer(self, path: Path) -> _Writer:
        return _TextWriter(path, self.delimiter, self.cols, self.preamble)


def _fmt(dtype: np.dtype) -> Any:
    if np.dtype(dtype) == np.float32:
        return lambda v: f"{v:.9g}"
    return repr


class _TextWriter(_Writer):
    """Text writer; with ``cols`` it rewrites the source's rows, else writes ``x y z`` rows."""

    def __init__(
        self,
        path: Path,
        delimiter: str | None,
        cols: list[int] | None = None,
        preamble: list[str] | None = None,
        dtype: Any = np.float64,
    ) -> None:
        self.f = open(path, "w", encoding="utf-8", newline="\n")
        self.sep = " " if delimiter is None else delimiter
        self.cols = cols
        self.fmt = _fmt(dtype)
        self.spec = "%.9g" if np.dtype(dtype) == np.float32 else "%r"
        for line in preamble or ():
            self.f.write(line + "\n")

    def write(self, chunk: Chunk, xyz: np.ndarray) -> None:
        rows = np.asarray(xyz).tolist()
        if self.cols is None or chunk.raw is None:
            line = self.sep.join([self.spec] * 3) + "\n"
            self.f.write("".join(map(line.__mod__, map(tuple, rows))))
            return
        fmt, sep = self.fmt, self.sep
        a, b, c = self.cols
        out = []
        for fields, (vx, vy, vz) in zip(chunk.raw, rows):
            fields = list(fields)
            fields[a], fields[b], fields[c] = fmt(vx), fmt(vy), fmt(vz)
            out.append(sep.join(fields) + "\n")
        self.f.write("".join(out))

    def close(self) -> None:
        self.f.close()


# --------------------------------------------------------------------------------------- ply


def _ply_header(path: Path) -> tuple[Any, int, bytes]:
    plyfile = _optional("plyfile")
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
        except plyfile.PlyParseError as exc:
            raise ValueError(f"{path}: bad PLY header ({exc})") from None
    return meta, offset, head[:offset]


class _PlyReader(CloudReader):
    format = "ply"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        plyfile = _optional("plyfile")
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
        self.dtype = _float_dtype(*(self.record[c] for c in "xyz"))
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
                yield Chunk(start, xyz, rec)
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
                raise ValueError(f"{self.path}: non-numeric vertex coordinate") from None
            yield Chunk(start, xyz.astype(self.dtype, copy=False), rows, np.asarray(linenos))
            start += m

    def passthrough_writer(self, path: Path) -> _Writer:
        return _PlyPassWriter(self, path)


def _to_field(values: np.ndarray, dtype: np.dtype, what: str) -> np.ndarray:
    """Cast corrected coordinates to a stored field type (integers are rounded, range-checked)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return values.astype(dtype)
    r = np.rint(values)
    info = np.iinfo(dtype)
    if r.size and (r.min() < info.min or r.max() > info.max):
        raise ValueError(
            f"corrected {what} do not fit the file's {dtype} coordinates "
            f"(range [{info.min}, {info.max}])"
        )
    return r.astype(dtype)


class _PlyPassWriter(_Writer):
    def __init__(self, src: _PlyReader, path: Path) -> None:
        self.src = src
        self.f = open(path, "wb")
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
                _copy_range(fin, self.f, 0, src._vertex_offset)

    def write(self, chunk: Chunk, xyz: np.ndarray) -> None:
        if self.src.text:
            fmt = _fmt(self.src.dtype)
            out = []
            a, b, c = self.src.cols
            for fields, row in zip(chunk.raw, np.asarray(xyz).tolist()):
                fields = list(fields)
                fields[a], fields[b], fields[c] = (fmt(v).encode() for v in row)
                out.append(b" ".join(fields) + b"\n")
            self.f.write(b"".join(out))
            return
        rec = chunk.raw
        for j, name in enumerate("xyz"):
            rec[name] = _to_field(xyz[:, j], rec.dtype[name], "coordinates")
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
                    _copy_range(fin, self.f, src._vertex_end, None)
        finally:
            self.f.close()


def _copy_range(fin: BinaryIO, fout: BinaryIO, start: int, stop: int | None) -> None:
    fin.seek(start)
    left = None if stop is None else stop - start
    while left is None or left > 0:
        block = fin.read(1 << 22 if left is None else min(1 << 22, left))
        if not block:
            break
        fout.write(block)
        if left is not None:
            left -= len(block)


class _PlyWriter(_Writer):
    """Binary little-endian PLY with ``x y z`` vertices only."""

    def __init__(self, path: Path, n: int, dtype: np.dtype) -> None:
        self.dtype = np.dtype(dtype).newbyteorder("<")
        t = "float" if self.dtype.itemsize == 4 else "double"
        self.f = open(path, "wb")
        self.f.write(
            (
                "ply\nformat binary_little_endian 1.0\ncomment written by clinterp\n"
                f"element vertex {int(n)}\nproperty {t} x\nproperty {t} y\nproperty {t} z\n"
                "end_header\n"
            ).encode("ascii")
        )

    def write(self, chunk: Chunk, xyz: np.ndarray) -> None:
        self.f.write(np.ascontiguousarray(xyz, dtype=self.dtype).tobytes())

    def close(self) -> None:
        self.f.close()


# --------------------------------------------------------------------------------------- las


class _LasReader(CloudReader):
    format = "las"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        laspy = _optional("laspy")
        try:
            self._reader = laspy.open(str(path))
        except Exception as exc:  # laspy raises its own LaspyException and others
            raise ValueError(f"{path}: not a readable LAS/LAZ file ({exc})") from None
        self.header = self._reader.header
        self.dtype = np.dtype(np.float64)

    @property
    def n(self) -> int:
        return int(self.header.point_count)

    def chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        start = 0
        if self.n == 0:
            return
        self._reader.seek(0)
        for pts in self._reader.chunk_iterator(size):
            m = len(pts)
            if m == 0:
                break
            xyz = np.empty((m, 3))
            xyz[:, 0] = pts.x
            xyz[:, 1] = pts.y
            xyz[:, 2] = pts.z
            yield Chunk(start, xyz, pts)
            start += m

    def passthrough_writer(self, path: Path) -> _Writer:
        return _LasWriter(path, header=self.header)

    def close(self) -> None:
        self._reader.close()


class _LasWriter(_Writer):
    def __init__(self, path: Path, header: Any = None) -> None:
        self.path = path
        self.src_header = header
        self.w: Any = None
        self.compress = path.suffix.lower() == ".laz"
        self._tail = Path(str(path))

    def _open(self, header: Any) -> None:
        laspy = _optional("laspy")
        self.w = laspy.open(str(self.path), mode="w", header=header, do_compress=self.compress)

    def write(self, chunk: Chunk, xyz: np.ndarray) -> None:
        laspy = _optional("laspy")
        xyz = np.asarray(xyz, dtype=np.float64)
        if self.src_header is not None and chunk.raw is not None and hasattr(chunk.raw, "X"):
            pts = chunk.raw
            if self.w is None:
                self._open(copy.deepcopy(self.src_header))
        else:
            if self.w is None:
                hdr = laspy.LasHeader(point_format=0, version="1.2")
                lo = np.floor(np.min(xyz, axis=0)) if len(xyz) else np.zeros(3)
                hdr.offsets = lo
                hdr.scales = np.full(3, NEW_LAS_SCALE)
                self._open(hdr)
            pts = laspy.ScaleAwarePointRecord.zeros(
                len(xyz), header=self.w.header
            )
        hdr = self.w.header
        for j, (c, C) in enumerate((("x", "X"), ("y", "Y"), ("z", "Z"))):
            scale, offset = float(hdr.scales[j]), float(hdr.offsets[j])
            ints = _to_field((xyz[:, j] - offset) / scale, np.dtype(np.int32),
                             f"{c} coordinates (at scale {scale}, offset {offset})")
            setattr(pts, C, ints)
        self.w.write_points(pts)

    def close(self) -> None:
        if self.w is None:
            laspy = _optional("laspy")
            hdr = (copy.deepcopy(self.src_header) if self.src_header is not None
                   else laspy.LasHeader(point_format=0, version="1.2"))
            self._open(hdr)
        self.w.close()


# ---------------------------------------------------------------------------------- public


_READERS = {"npy": _NpyReader, "text": _TextReader, "ply": _PlyReader, "las": _LasReader}


def _check_readable(path: str | os.PathLike, name: str) -> Path:
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(path).__name__}")
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{name} {str(p)!r} does not exist")
    if not p.is_file():
        raise ValueError(f"{name} {str(p)!r} is not a regular file")
    if not os.access(p, os.R_OK):
        raise PermissionError(f"{name} {str(p)!r} is not readable")
    return p


def open_cloud(path: str | os.PathLike, *, name: str = "path") -> CloudReader:
    """Open a point-cloud file for chunked reading.

    Parameters
    ----------
    path : str or os.PathLike
        The file; its extension selects the format (see :data:`FORMATS`).
    name : str
        How to call the file in error messages.

    Returns
    -------
    CloudReader
        With ``n``, ``dtype``, ``format`` and ``chunks(size)``; a context manager.

    Raises
    ------
    FileNotFoundError, PermissionError
        Missing or unreadable file.
    ValueError
        Unknown extension, malformed file, fewer than 3 coordinate columns.
    """
    fmt = file_format(path, name)
    p = _check_readable(path, name)
    return _READERS[fmt](p)


def _finite_or_raise(reader: CloudReader, chunk: Chunk, rest: Iterator[Chunk]) -> None:
    bad = ~np.isfinite(chunk.xyz).all(axis=1)
    if not bad.any():
        return
    first = chunk.where(int(np.argmax(bad)))
    count = int(bad.sum())
    for c in rest:  # count them all, so the message says how many
        count += int((~np.isfinite(c.xyz).all(axis=1)).sum())
    raise ValueError(
        f"{reader.path}: {count} point(s) with NaN or infinite coordinates, the first at {first}"
    )


def read_points(
    path: str | os.PathLike, *, dtype: Any = None, name: str = "path"
) -> np.ndarray:
    """Read all the coordinates of a point-cloud file.

    Parameters
    ----------
    path : str or os.PathLike
        Any supported format.
    dtype : dtype, optional
        Result dtype; default the file's coordinate dtype (float32 or float64).
    name : str
        How to call the file in error messages.

    Returns
    -------
    ndarray, shape (N, 3)

    Raises
    ------
    ValueError
        Bad format, no points, NaN or infinite coordinates (with their count and first row).
    """
    with open_cloud(path, name=name) as r:
        parts = []
        it = r.chunks()
        for c in it:
            _finite_or_raise(r, c, it)
            parts.append(c.xyz)
        out_dt = np.dtype(dtype) if dtype is not None else r.dtype
        if not parts:
            raise ValueError(f"{name} {str(path)!r} holds no points")
        return np.concatenate(parts).astype(out_dt, copy=False)


def _new_writer(fmt: str, path: Path, n: int, dtype: np.dtype, target: Path) -> _Writer:
    if fmt == "npy":
        return _NpyWriter(path, n, dtype)
    if fmt == "ply":
        _optional("plyfile")
        return _PlyWriter(path, n, dtype)
    if fmt == "las":
        _optional("laspy")
        return _LasWriter(path)
    ext = target.suffix.lower()
    w = _TextWriter(path, "," if ext == ".csv" else None, dtype=dtype)
    if ext == ".csv":
        w.f.write("x,y,z\n")
    return w


class _AtomicOutput:
    """A temporary file next to ``target``, renamed over it by :meth:`commit`.

    The constructor only chooses the name; :meth:`create` makes the file. Call :meth:`create`
    inside the ``try`` whose handler calls :meth:`discard`, so that an interrupt arriving at any
    point (even right after the file appears) leaves nothing behind.
    """

    def __init__(self, target: Path, like: Path | None = None) -> None:
        self.target = target
        self.like = like
        self.tmp = self._name()

    def _name(self) -> Path:
        t = self.target
        return t.parent / f".{t.name}.{secrets.token_hex(6)}.part{t.suffix}"

    def create(self) -> None:
        try:
            mode = self.like.stat().st_mode & 0o777 if self.like is not None else None
        except OSError:
            mode = None
        if mode is None:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        self.mode = mode
        while True:
            try:
                fd = os.open(self.tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:
                self.tmp = self._name()
                continue
            os.close(fd)
            return

    def commit(self) -> None:
        os.chmod(self.tmp, self.mode)
        os.replace(self.tmp, self.target)

    def discard(self) -> None:
        try:
            self.tmp.unlink()
        except FileNotFoundError:
            pass


def _same_file(a: Path, b: Path) -> bool:
    try:
        return b.exists() and os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


def _check_output(output: str | os.PathLike, name: str = "output") -> tuple[Path, str]:
    if not isinstance(output, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(output).__name__}")
    out = Path(output)
    fmt = file_format(out, name)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"{name} directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise PermissionError(f"{name} directory {str(parent)!r} is not writable")
    if out.is_dir():
        raise ValueError(f"{name} {str(out)!r} is a directory")
    return out, fmt


def write_points(path: str | os.PathLike, xyz: Any) -> None:
    """Write an ``(N, 3)`` array of coordinates to a point-cloud file (atomically).

    Parameters
    ----------
    path : str or os.PathLike
        Target; its extension selects the format. ``.csv`` gets an ``x,y,z`` header row; a new
        ``.las``/``.laz`` gets scale :data:`NEW_LAS_SCALE` and an integer offset at the minimum.
    xyz : array_like, shape (N, 3)
        Finite coordinates. float32 is kept as float32 in ``.npy``/``.ply``; else float64.

    Raises
    ------
    ValueError
        Wrong shape, non-finite values, unknown extension.
    """
    out, fmt = _check_output(path, "path")
    a = np.asarray(xyz)
    if a.dtype.kind not in "fiu":
        raise TypeError(f"xyz must hold real numbers, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"xyz must have shape (N, 3), got {a.shape}")
    bad = ~np.isfinite(a).all(axis=1)
    if bad.any():
        raise ValueError(
            f"xyz has {int(bad.sum())} row(s) with NaN or infinite values, the first at row "
            f"{int(np.argmax(bad))}"
        )
    dt = np.dtype(np.float32) if a.dtype == np.float32 else np.dtype(np.float64)
    a = a.astype(dt, copy=False)
    atom = _AtomicOutput(out)
    try:
        atom.create()
        w = _new_writer(fmt, atom.tmp, len(a), dt, out)
        try:
            for start in range(0, len(a), DEFAULT_FILE_CHUNK):
                part = a[start : start + DEFAULT_FILE_CHUNK]
                w.write(Chunk(start, part), part)
        finally:
            w.close()
        atom.commit()
    except BaseException:
        atom.discard()
        raise


@dataclass
class CorrectionResult:
    """What :func:`correct_file` did.

    Attributes
    ----------
    n_points : int
        Points corrected.
    n_outside : int
        Points outside the model's box.
    seconds : float
        Wall time of the whole run (reading, correcting, writing).
    correct_seconds : float
        Time spent in the model's ``correct`` calls.
    input_format, output_format : str
        Format families.
    chunks : int
        Number of chunks streamed.
    """

    n_points: int
    n_outside: int
    seconds: float
    correct_seconds: float
    input_format: str
    output_format: str
    chunks: int

    @property
    def points_per_second(self) -> float:
        """End-to-end throughput (``nan`` for an empty file)."""
        return self.n_points / self.seconds if self.seconds > 0 else math.nan


def correct_file(
    model: Any,
    input: str | os.PathLike,
    output: str | os.PathLike,
    *,
    chunk: int = DEFAULT_FILE_CHUNK,
    outside: str = "extrapolate",
    device: Any = None,
    backend: str = "opencl",
    in_place: bool = False,
    progress: bool | None = None,
) -> CorrectionResult:
    """Correct every point of a file with a distortion model, streaming in chunks.

    Parameters
    ----------
    model : DistortionModel
        Anything with ``correct(points, *, outside, return_outside, backend, device)``.
    input : str or os.PathLike
        Source file (any supported format).
    output : str or os.PathLike
        Target file; its extension selects the format. Written to a temporary file in the same
        directory and renamed at the end, so a failed run leaves no partial output.
    chunk : int
        Points per chunk; memory use is bounded by it (see the module notes), not by the file.
    outside : {"extrapolate", "clamp", "nan", "raise"}
        Rule for points outside the model's box (``"raise"`` fails before writing anything).
    device : optional
        OpenCL device (index, name substring, pyopencl Device or queue).
    backend : {"opencl", "numpy"}
        Implementation used by the model.
    in_place : bool
        Allow ``output`` to be the same file as ``input`` (still replaced atomically).
    progress : bool, optional
        Show a tqdm progress bar; default only when stderr is a terminal.

    Returns
    -------
    CorrectionResult

    Raises
    ------
    ValueError
        Bad arguments or file contents (NaN/inf coordinates with their count and first row,
        wrong column count, unknown format), output equal to input without ``in_place``.
    """
    if not callable(getattr(model, "correct", None)):
        raise TypeError(f"model must have a correct() method, got {type(model).__name__}")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)):
        raise TypeError(f"chunk must be an int, got {type(chunk).__name__}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    modes = ("extrapolate", "clamp", "nan", "raise")
    if outside not in modes:
        raise ValueError(f"outside must be one of {modes}, got {outside!r}")
    src_fmt = file_format(input, "input")
    out, out_fmt = _check_output(output, "output")
    src = _check_readable(input, "input")
    if _same_file(src, out) and not in_place:
        raise ValueError(
            f"output {str(out)!r} is the input file; pass in_place=True (--in-place) to replace it"
        )
    t0 = time.perf_counter()
    reader = _READERS[src_fmt](src)
    if src_fmt != "text" and reader.n == 0:  # text files with no points fail when opened
        reader.close()
        raise ValueError(f"input {str(src)!r} holds no points")
    atom = _AtomicOutput(out, like=src if _same_file(src, out) else None)
    writer: _Writer | None = None
    bar = None
    n_done = n_out = n_chunks = 0
    t_corr = 0.0
    try:
        atom.create()
        same = src_fmt == out_fmt
        if same:
            writer = reader.passthrough_writer(atom.tmp)
        else:
            writer = _new_writer(out_fmt, atom.tmp, reader.n, reader.dtype, out)
        if progress is None:
            progress = sys.stderr.isatty()
        if progress:
            tqdm = _optional("tqdm").tqdm
            total = reader.n if src_fmt != "text" else None
            bar = tqdm(total=total, unit="pt", unit_scale=True, desc=src.name, file=sys.stderr)
        it = reader.chunks(int(chunk))
        for c in it:
            _finite_or_raise(reader, c, it)
            t1 = time.perf_counter()
            try:
                res = model.correct(
                    c.xyz, outside=outside, return_outside=True, backend=backend, device=device
                )
            except OutsideDomainError as exc:
                raise OutsideDomainError(
                    f"{src}: {exc.count} point(s) of the chunk starting at row {c.start} lie "
                    f"outside the model's box, the first at row {c.start + exc.first_index}"
                    " (outside='raise')",
                    count=exc.count, first_index=c.start + exc.first_index,
                ) from None
            t_corr += time.perf_counter() - t1
            corrected, k = res
            n_out += int(k)
            writer.write(c, np.asarray(corrected))
            n_done += len(c.xyz)
            n_chunks += 1
            if bar is not None:
                bar.update(len(c.xyz))
        writer.close()
        writer = None
        reader.close()
        atom.commit()
    except BaseException:
        if writer is not None:
            writer.abort()
        reader.close()
        atom.discard()
        raise
    finally:
        if bar is not None:
            bar.close()
    return CorrectionResult(
        n_points=n_done,
        n_outside=n_out,
        seconds=time.perf_counter() - t0,
        correct_seconds=t_corr,
        input_format=src_fmt,
        output_format=out_fmt,
        chunks=n_chunks,
    )
