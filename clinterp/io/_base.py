"""The reader/writer interface every format implements, and what the formats share.

A format module defines a :class:`CloudReader` subclass (``n``, ``dtype``, ``chunks(size)``,
``passthrough_writer``) and :class:`Writer` subclasses; :mod:`clinterp.io.pipeline` knows the
formats only through these.
"""

from __future__ import annotations

import importlib
import os
import secrets
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from .._validate import write_through

__all__ = [
    "DEFAULT_FILE_CHUNK",
    "FORMATS",
    "Chunk",
    "CloudReader",
    "CoordinateOverflowError",
    "Writer",
    "file_format",
]

#: extension -> format family (``.copc.laz`` is LAZ; see :func:`file_format`)
FORMATS: dict[str, str] = {
    ".npy": "npy",
    ".csv": "text",
    ".txt": "text",
    ".xyz": "text",
    ".ply": "ply",
    ".las": "las",
    ".laz": "las",
}

#: points per chunk when streaming a file through :func:`~clinterp.io.correct_file`
DEFAULT_FILE_CHUNK = 1 << 20


class CoordinateOverflowError(ValueError):
    """Corrected coordinates do not fit a file's integer coordinate fields.

    Attributes
    ----------
    axis : int
        0, 1 or 2 (x, y, z).
    lo, hi : float
        Range of the corrected values of the chunk that overflowed, in stored units.
    """

    def __init__(self, message: str, *, axis: int, lo: float, hi: float) -> None:
        super().__init__(message)
        self.axis, self.lo, self.hi = axis, lo, hi


def is_copc(path: str | os.PathLike) -> bool:
    """Whether ``path``'s name ends in ``.copc.laz`` (case-insensitive)."""
    return str(path).lower().endswith(".copc.laz")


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


def optional(module: str, extra: str = "io") -> Any:
    """Import an optional dependency, or say which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"{module} is needed for this file format; install it with "
            f"`pip install 'clinterp[{extra}]'`"
        ) from None


def float_dtype(*dts: np.dtype) -> np.dtype:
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
    normals : ndarray, shape (m, 3), or None
        The points' stored normals (dtype :attr:`CloudReader.normals_dtype`) once
        :meth:`decoded_normals` has run; None before, and for files without normals.
    """

    start: int
    xyz: Any  # ndarray; None until decoded() for a chunk from raw_chunks()
    raw: Any = None
    lines: np.ndarray | None = None
    #: computes ``xyz`` from ``raw`` when the reader left that to the consumer (the pipeline
    #: does it in the correcting thread; see :meth:`CloudReader.raw_chunks`)
    decode: Any = None
    normals: Any = None
    #: computes ``normals`` from ``raw`` (set by readers of files with normals; only called
    #: when the normals are wanted, so that copying them costs nothing)
    decode_normals: Any = None

    def decoded(self) -> Chunk:
        """This chunk with ``xyz`` computed."""
        if self.xyz is None:
            self.xyz = self.decode()
            self.decode = None
        return self

    def decoded_normals(self) -> np.ndarray | None:
        """The chunk's normals, ``(m, 3)`` (decoded on the first call), or None when the file
        has none."""
        if self.normals is None and self.decode_normals is not None:
            self.normals = self.decode_normals()
            self.decode_normals = None
        return self.normals

    def where(self, i: int) -> str:
        """Human description of the chunk's ``i``-th point (``row 12`` / ``row 12, line 14``)."""
        s = f"row {self.start + i}"
        if self.lines is not None:
            s += f" (line {int(self.lines[i])})"
        return s


class CloudReader:
    """A point-cloud file open for chunked reading; use :func:`~clinterp.io.open_cloud`.

    Attributes
    ----------
    path : Path
        The file.
    format : str
        ``"npy"``, ``"text"``, ``"ply"`` or ``"las"``.
    dtype : numpy.dtype
        dtype of the coordinates handed out (float32 or float64).
    normals_dtype : numpy.dtype or None
        dtype of the surface normals the file stores per point (PLY ``nx ny nz`` float
        properties: float32 when all three are float32, else float64), handed out by
        :meth:`Chunk.decoded_normals`; None when it stores none.
    """

    format = ""
    #: coordinates cannot be NaN or infinite (integers times a finite scale)
    always_finite = False

    def __init__(self, path: Path) -> None:
        self.path = path
        self.dtype = np.dtype(np.float64)
        self.normals_dtype: np.dtype | None = None

    @property
    def n(self) -> int:
        """Number of points."""
        raise NotImplementedError

    def chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        """Yield the points in chunks of at most ``size``, in file order."""
        return (c.decoded() for c in self.raw_chunks(size))

    def raw_chunks(self, size: int = DEFAULT_FILE_CHUNK) -> Iterator[Chunk]:
        """Like :meth:`chunks`, but a chunk's ``xyz`` may be left to :meth:`Chunk.decoded`: the
        file reading (I/O, run in the pipeline's reader thread) apart from the conversion to
        coordinates (CPU work, run beside the kernel's in the correcting thread)."""
        return self.chunks(size)

    def passthrough_writer(self, path: Path, target: Path, **options: Any) -> Writer:
        """A writer of this reader's format into ``path`` (to be renamed to ``target``) that
        keeps every non-coordinate byte."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the file."""

    def __enter__(self) -> CloudReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.path)!r}, format={self.format!r})"


class Writer:
    """Receives ``(chunk, corrected xyz)`` pairs in file order; :meth:`close` finishes the file.

    ``companions`` lists ``(temporary, final)`` paths of files that belong with the output (an
    external waveform ``.wdp``); the pipeline renames them with the output.

    A writer with ``writes_normals`` (the PLY pass-through writer of a file with normals) also
    takes corrected normals; given none, it keeps the stored ones.
    """

    companions: list[tuple[Path, Path]]
    #: :meth:`write` accepts ``normals`` (it writes them into the file's normal fields)
    writes_normals: bool = False

    def write(self, chunk: Chunk, xyz: np.ndarray, normals: np.ndarray | None = None) -> None:
        """Write the corrected coordinates (and, where the writer stores them, the corrected
        normals) of ``chunk`` (the next in file order)."""
        self.write_encoded(self.encode(chunk, xyz, normals))

    def encode(self, chunk: Chunk, xyz: np.ndarray, normals: np.ndarray | None = None) -> Any:
        """The CPU part of :meth:`write` (conversion to the stored form), run in the correcting
        thread; its result goes to :meth:`write_encoded` (in the writer thread)."""
        if normals is not None:
            raise ValueError(f"{type(self).__name__} does not store normals")
        return (chunk, xyz)

    def write_encoded(self, item: Any) -> None:
        """The I/O part of :meth:`write`."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def abort(self) -> None:
        """Stop after a failure (the pipeline deletes the files)."""
        try:
            self.close()
        except Exception:  # the file is deleted anyway
            pass


def to_field(values: np.ndarray, dtype: np.dtype, what: str, axis: int = 0) -> np.ndarray:
    """Cast corrected coordinates to a stored field type (integers rounded and range-checked).

    Raises
    ------
    CoordinateOverflowError
        A rounded value outside the integer type's range, or a NaN.
    """
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return values.astype(dtype)
    r = np.rint(values)
    info = np.iinfo(dtype)
    if r.size:
        lo, hi = float(r.min()), float(r.max())
        if not (info.min <= lo and hi <= info.max):  # NaN fails both comparisons
            if np.isnan(lo) or np.isnan(hi):
                raise CoordinateOverflowError(
                    f"corrected {what} include NaN, which the file's {dtype} coordinates cannot "
                    "hold (outside='nan' needs a float format: .npy, .ply or text)",
                    axis=axis, lo=lo, hi=hi,
                )
            raise CoordinateOverflowError(
                f"corrected {what} do not fit the file's {dtype} coordinates "
                f"(range [{info.min}, {info.max}], got [{lo:.0f}, {hi:.0f}])",
                axis=axis, lo=lo, hi=hi,
            )
    return r.astype(dtype)


def copy_range(fin: BinaryIO, fout: BinaryIO, start: int, stop: int | None) -> None:
    """Copy bytes ``[start, stop)`` of ``fin`` (to its end when ``stop`` is None) to ``fout``'s
    position, in the kernel where it can (``os.copy_file_range``)."""
    left = (os.fstat(fin.fileno()).st_size if stop is None else stop) - start
    if left <= 0:
        return
    fout.flush()
    fdi, fdo = fin.fileno(), fout.fileno()
    pos = start
    copy = getattr(os, "copy_file_range", None)
    if copy is not None:
        try:
            while left > 0:
                done = copy(fdi, fdo, min(left, 1 << 30), pos)
                if done == 0:
                    break
                pos += done
                left -= done
            if left == 0:
                return
        except OSError:  # another filesystem, or a kernel without it: plain reads and writes
            pass
        fout.seek(os.lseek(fdo, 0, os.SEEK_CUR))
    fin.seek(pos)
    while left > 0:
        block = fin.read(min(1 << 22, left))
        if not block:
            break
        fout.write(block)
        left -= len(block)


def open_output(path: Path, mode: str = "b", **kw: Any) -> Any:
    """Open the (new, empty) temporary output ``path`` for writing, without ``O_TRUNC``.

    On ext4 a file truncated on open is flushed to disk when it is closed (``auto_da_alloc``):
    measured 80-130 ms for 300 MB, as long as the rest of a LAS correction. The temporary file
    is empty already, so there is nothing to truncate. ``mode`` is ``"b"`` (binary, read-write)
    or ``"t"`` (text; ``kw`` as for :func:`open`).
    """
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        if os.fstat(fd).st_size:
            os.ftruncate(fd, 0)
        return os.fdopen(fd, "r+b" if mode == "b" else "r+", **kw)
    except BaseException:
        os.close(fd)
        raise


def check_readable(path: str | os.PathLike, name: str) -> Path:
    """``path`` as a Path, after checking it is an existing readable regular file."""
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


def check_output(output: str | os.PathLike, name: str = "output") -> tuple[Path, str]:
    """``output`` as a Path and its format, after checking its folder is writable."""
    if not isinstance(output, (str, os.PathLike)):
        raise TypeError(f"{name} must be a path (str or os.PathLike), got {type(output).__name__}")
    out = Path(output)
    fmt = file_format(out, name)
    if is_copc(out):
        raise ValueError(
            f"{name} {str(out)!r}: writing COPC (.copc.laz) is not supported, since corrected "
            "points leave their octree cells; write .laz instead (it keeps every point and "
            "field) and build a COPC index from it with a COPC writer such as PDAL's "
            "writers.copc"
        )
    return check_writable(out, name), fmt


def check_writable(path: str | os.PathLike, name: str) -> Path:
    """``path`` as a Path, after checking that its folder exists and is writable and that it is
    not a folder itself."""
    out = Path(path)
    real = write_through(out)
    parent = real.parent if str(real.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"{name} directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise PermissionError(f"{name} directory {str(parent)!r} is not writable")
    if out.is_dir():
        raise ValueError(f"{name} {str(out)!r} is a directory")
    return out


def same_file(a: Path, b: Path) -> bool:
    """Whether ``b`` exists and is the same file as ``a``."""
    try:
        return b.exists() and os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


class AtomicOutput:
    """A temporary file next to ``target``, renamed over it by :meth:`commit`.

    The constructor only chooses the name; :meth:`create` makes the file. Call :meth:`create`
    inside the ``try`` whose handler calls :meth:`discard`, so that an interrupt arriving at any
    point (even right after the file appears) leaves nothing behind. Temporary names start with
    ``.`` and contain ``.part``.
    """

    def __init__(self, target: Path, like: Path | None = None) -> None:
        self.target = write_through(target)  # a link: its target is replaced, the link stays
        self.like = like
        self.tmp = self.name_for(target)
        self.mode = 0o644

    @staticmethod
    def name_for(target: Path) -> Path:
        """A fresh temporary name beside ``target``."""
        return target.parent / f".{target.name}.{secrets.token_hex(6)}.part{target.suffix}"

    def create(self) -> None:
        """Make the (empty) temporary file, and choose the final permission bits."""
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
                self.tmp = self.name_for(self.target)
                continue
            os.close(fd)
            return

    def commit(self, companions: Sequence[tuple[Path, Path]] = ()) -> None:
        """Rename the companions, then the file, to their final names."""
        for tmp, final in companions:
            os.chmod(tmp, self.mode)
            os.replace(tmp, final)
        os.chmod(self.tmp, self.mode)
        os.replace(self.tmp, self.target)

    def discard(self, companions: Sequence[tuple[Path, Path]] = ()) -> None:
        """Delete the temporary file (and temporary companions); never raises."""
        for p in [self.tmp, *(t for t, _ in companions)]:
            try:
                p.unlink()
            except FileNotFoundError:
                pass
            except OSError:  # pragma: no cover - nothing better to do while failing
                pass
