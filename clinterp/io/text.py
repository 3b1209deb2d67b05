"""Text point clouds: ``.csv``, ``.txt``, ``.xyz``, one point per line.

UTF-8 (or ASCII) text, with or without a byte-order mark (kept in a same-format output); with
or without a header row; the delimiter is detected (semicolon, tab, comma, else
whitespace); columns named ``x y z`` in the header are the coordinates, else the first three;
extra columns are kept (as text, verbatim). Blank lines and ``#`` comment lines are skipped.
Coordinates are read as float64; float32 values are written with 9 significant digits (they read
back exactly), float64 with ``repr`` (shortest round-trip).
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from ._base import DEFAULT_FILE_CHUNK, Chunk, CloudReader, Writer, open_output

__all__ = ["TextReader", "TextWriter"]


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


_BOM = b"\xef\xbb\xbf"


class TextReader(CloudReader):
    format = "text"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.preamble: list[str] = []  # comment and header lines before the first point
        header_line: str | None = None
        first: str | None = None
        self._first_line = 0
        with open(path, "rb") as fb:
            #: the file starts with a UTF-8 byte-order mark (read past, written back)
            self.bom = fb.read(len(_BOM)) == _BOM
        try:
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
        except UnicodeDecodeError:
            raise self._not_utf8() from None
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
        # utf-8-sig: a byte-order mark is not part of the first line
        return open(self.path, encoding="utf-8-sig", newline=None)

    def _not_utf8(self) -> ValueError:
        """The error for a file that is not UTF-8: the first line that does not decode (found
        by reading the file again, as bytes, up to it)."""
        lineno = 0
        with open(self.path, "rb") as f:
            for raw in f:
                if lineno == 0 and raw.startswith(_BOM):
                    raw = raw[len(_BOM):]
                # the text reader's universal newlines: a lone \r ends a line too
                for part in raw.splitlines() or [raw]:
                    lineno += 1
                    try:
                        part.decode("utf-8")
                    except UnicodeDecodeError as exc:
                        return ValueError(
                            f"{self.path}: line {lineno} is not UTF-8 text (byte "
                            f"0x{part[exc.start]:02x} at column {exc.start + 1}); expected "
                            "UTF-8 or ASCII text, one point per line"
                        )
        return ValueError(f"{self.path}: not UTF-8 text; expected UTF-8 or ASCII text, one "
                          "point per line")

    @property
    def n(self) -> int:
        if self._n is None:
            n = 0
            try:
                with self._open() as f:
                    for line in islice(f, self._first_line - 1, None):
                        s = line.strip()
                        if s and not s.startswith("#"):
                            n += 1
            except UnicodeDecodeError:
                raise self._not_utf8() from None
            self._n = n
        return self._n

    def chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        try:
            yield from self._chunks(size)
        except UnicodeDecodeError:
            raise self._not_utf8() from None

    def _chunks(self, size: int) -> Iterator[Chunk]:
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

    def passthrough_writer(self, path: Path, target: Path, **options: Any) -> Writer:
        return TextWriter(path, self.delimiter, self.cols, self.preamble, bom=self.bom)


def float_formatter(dtype: np.dtype) -> Any:
    if np.dtype(dtype) == np.float32:
        return lambda v: f"{v:.9g}"
    return repr


class TextWriter(Writer):
    """Text writer; with ``cols`` it rewrites the source's rows, else writes ``x y z`` rows."""

    def __init__(
        self,
        path: Path,
        delimiter: str | None,
        cols: list[int] | None = None,
        preamble: list[str] | None = None,
        dtype: Any = np.float64,
        *,
        bom: bool = False,
    ) -> None:
        self.companions = []
        self.f = open_output(path, "t", encoding="utf-8-sig" if bom else "utf-8",
                             newline="\n")
        self.sep = " " if delimiter is None else delimiter
        self.cols = cols
        self.fmt = float_formatter(dtype)
        self.spec = "%.9g" if np.dtype(dtype) == np.float32 else "%r"
        for line in preamble or ():
            self.f.write(line + "\n")

    def write_encoded(self, item: tuple[Chunk, np.ndarray]) -> None:
        chunk, xyz = item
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

