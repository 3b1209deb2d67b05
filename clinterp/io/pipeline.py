"""Streaming correction of a file: read chunk i+1, correct chunk i and write chunk i-1 at once.

:func:`correct_file` runs three stages joined by bounded queues (one chunk waiting between two
stages): a reader thread (file reads, LAZ decompression, integer-to-float conversion), the
calling thread (the model's ``correct``: the OpenCL kernel) and a writer thread (float-to-integer
conversion, LAZ compression, file writes). Every stage spends its time in code that releases the
GIL (the kernel, numpy's loops, lazrs, ``read``/``write``), so they overlap on separate cores.
The serial path (``pipeline=False``) runs the same three steps one after the other in the
calling thread; both give the same bytes.

Normals: a PLY file whose vertices have float ``nx ny nz`` (``reader.normals_dtype``), written
to PLY (the pass-through writer, ``writer.writes_normals``), has its normals decoded from each
chunk's records in the calling thread (:meth:`~clinterp.io.Chunk.decoded_normals`), carried
through the model's ``correct_normals`` (the corrected points and the normals from one kernel
pass, ``n' = normalize(J^-T n)``) and handed to the writer with the corrected points, which
patches both into the chunk's records. With ``normals=False``, or an output of another format,
the normals are never decoded (copied as stored, or dropped with every other property).

Memory bound
------------
At most five chunks are alive at once (one being read, one queued, one being corrected, one
queued, one being written). Per point of a chunk that is the input's own record (LAS: its record
length, 20-67 bytes; npy: a mapped window, whose pages leave the resident set with it), the
coordinates (24 bytes float64), the corrected coordinates (24) and the writer's temporaries
(about 48). With ``chunk`` points per chunk the streaming state is therefore about
``5 * 130 * chunk`` bytes, 650 MiB for the default ``chunk = 2**20``, independent of the file's
size; on top of it come the interpreter, numpy, pyopencl and the OpenCL runtime (about
90-130 MiB with PoCL). LAZ adds the compressed bytes of the chunks in flight. Transforming PLY
normals adds up to 48 bytes per point to a chunk once it is decoded (its normals and the
corrected ones, float64) and, while it is corrected, the Jacobians (72). Measured peaks are in
``bench/RESULTS.md`` and the slow tests.

Output goes to a temporary file next to the target (``.NAME.XXXX.partEXT``), renamed over it at
the end; a failure or an interrupt (``KeyboardInterrupt``; the command turns SIGTERM into one)
deletes it, so no partial output ever appears under the final name.
"""

from __future__ import annotations

import errno
import math
import queue
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import check_finite, check_outside
from ..errors import OutsideDomainError
from ._base import (
    DEFAULT_FILE_CHUNK,
    AtomicOutput,
    Chunk,
    CloudReader,
    CoordinateOverflowError,
    Writer,
    check_output,
    check_readable,
    file_format,
    optional,
    same_file,
)
from .las import LasReader, LasWriter, choose_offsets, has_record_kernel
from .npy import NpyReader, NpyWriter
from .ply import PlyReader, PlyWriter
from .text import TextReader, TextWriter

__all__ = [
    "CorrectionResult",
    "correct_file",
    "open_cloud",
    "read_points",
    "write_points",
]

_READERS: dict[str, type[CloudReader]] = {
    "npy": NpyReader, "text": TextReader, "ply": PlyReader, "las": LasReader,
}

#: chunks waiting between two stages
QUEUE_DEPTH = 1


def open_cloud(path: Any, *, name: str = "path") -> CloudReader:
    """Open a point-cloud file for chunked reading.

    Parameters
    ----------
    path : str or os.PathLike
        The file; its extension selects the format (see :data:`~clinterp.io.FORMATS`).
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
    p = check_readable(path, name)
    return _READERS[fmt](p)


def _nonfinite_error(reader: CloudReader, chunk: Chunk, rest: Iterator[Chunk]) -> ValueError:
    bad = ~np.isfinite(chunk.xyz).all(axis=1)
    first = chunk.where(int(np.argmax(bad)))
    count = int(bad.sum())
    for c in rest:  # count them all, so the message says how many
        count += int((~np.isfinite(c.xyz).all(axis=1)).sum())
    return ValueError(
        f"{reader.path}: {count} point(s) with NaN or infinite coordinates, the first at {first}"
    )


def _check_chunk_finite(reader: CloudReader, chunk: Chunk, rest: Iterator[Chunk]) -> None:
    if reader.always_finite:
        return
    try:
        check_finite(np.asarray(chunk.xyz), "xyz")  # one BLAS pass when all is well
    except ValueError:
        raise _nonfinite_error(reader, chunk, rest) from None


def read_points(path: Any, *, dtype: Any = None, name: str = "path") -> np.ndarray:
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
            _check_chunk_finite(r, c, it)
            parts.append(np.array(c.xyz))
        out_dt = np.dtype(dtype) if dtype is not None else r.dtype
        if not parts:
            raise ValueError(f"{name} {str(path)!r} holds no points")
        return np.concatenate(parts).astype(out_dt, copy=False)


def _new_writer(fmt: str, path: Path, n: int, dtype: np.dtype, target: Path,
                **options: Any) -> Writer:
    """A writer of format ``fmt`` that writes only coordinates (no source to keep)."""
    if fmt == "npy":
        return NpyWriter(path, n, dtype)
    if fmt == "ply":
        optional("plyfile")
        return PlyWriter(path, n, dtype)
    if fmt == "las":
        optional("laspy")
        return LasWriter(path, **options)
    ext = target.suffix.lower()
    w = TextWriter(path, "," if ext == ".csv" else None, dtype=dtype)
    if ext == ".csv":
        w.f.write("x,y,z\n")
    return w


def write_points(path: Any, xyz: Any) -> None:
    """Write an ``(N, 3)`` array of coordinates to a point-cloud file (atomically).

    Parameters
    ----------
    path : str or os.PathLike
        Target; its extension selects the format. ``.csv`` gets an ``x,y,z`` header row; a new
        ``.las``/``.laz`` gets scale :data:`~clinterp.io.las.NEW_LAS_SCALE` and an integer offset
        at the minimum.
    xyz : array_like, shape (N, 3)
        Finite coordinates. float32 is kept as float32 in ``.npy``/``.ply``; else float64.

    Raises
    ------
    ValueError
        Wrong shape, non-finite values, unknown extension.
    """
    out, fmt = check_output(path, "path")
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
    options: dict[str, Any] = {}
    if fmt == "las" and len(a):
        options["offsets"] = np.floor(a.min(axis=0).astype(np.float64))
    atom = AtomicOutput(out)
    w: Writer | None = None
    try:
        atom.create()
        w = _new_writer(fmt, atom.tmp, len(a), dt, out, **options)
        for start in range(0, len(a), DEFAULT_FILE_CHUNK):
            part = a[start : start + DEFAULT_FILE_CHUNK]
            w.write(Chunk(start, part), part)
        w.close()
        atom.commit(w.companions)
    except BaseException:
        if w is not None:
            w.abort()
        atom.discard(w.companions if w is not None else [])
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
        Wall time of the whole run (opening, reading, correcting, writing, renaming).
    correct_seconds : float
        Time spent in the model's ``correct`` calls (``correct_normals`` for normals).
    input_format, output_format : str
        Format families.
    chunks : int
        Number of chunks streamed.
    input, output : Path or None
        The files.
    bytes_in, bytes_out : int
        Sizes of the input and of the written output.
    offsets_changed : bool
        A LAS/LAZ output got a new coordinate offset (``new_offset=True`` and the corrected
        points did not fit the input's).
    n_normals : int
        Normals transformed through the correction (PLY ``nx ny nz``); 0 when the input has
        none, with ``normals=False``, or when the output format does not keep them.
    """

    n_points: int
    n_outside: int
    seconds: float
    correct_seconds: float
    input_format: str
    output_format: str
    chunks: int
    input: Path | None = None
    output: Path | None = None
    bytes_in: int = 0
    bytes_out: int = 0
    offsets_changed: bool = False
    n_normals: int = 0

    @property
    def points_per_second(self) -> float:
        """End-to-end throughput (``nan`` for an empty file)."""
        return self.n_points / self.seconds if self.seconds > 0 else math.nan


# ---------------------------------------------------------------------------------- threads


class _End:
    """The end of a stream (or, with ``error``, its failure)."""

    def __init__(self, error: BaseException | None = None) -> None:
        self.error = error


def _put(q: queue.Queue, item: Any, stop: threading.Event) -> bool:
    """Put ``item`` unless the pipeline stops first; False when it stopped."""
    while not stop.is_set():
        try:
            q.put(item, timeout=0.05)
            return True
        except queue.Full:
            continue
    return False


def _get(q: queue.Queue) -> Any:
    # a timeout keeps the wait interruptible by signals on every platform
    while True:
        try:
            return q.get(timeout=0.1)
        except queue.Empty:
            continue


class _Background:
    """Runs ``iterator`` in a thread, handing its items over through a bounded queue."""

    def __init__(self, iterator: Iterator[Any], stop: threading.Event, name: str) -> None:
        self.q: queue.Queue = queue.Queue(maxsize=QUEUE_DEPTH)
        self.stop = stop
        self.it = iterator
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for item in self.it:
                if not _put(self.q, item, self.stop):
                    return
            _put(self.q, _End(), self.stop)
        except BaseException as exc:  # handed to the consumer, which raises it
            _put(self.q, _End(exc), self.stop)
        finally:
            close = getattr(self.it, "close", None)
            if close is not None:
                close()

    def __iter__(self) -> Iterator[Any]:
        while True:
            item = _get(self.q)
            if isinstance(item, _End):
                if item.error is not None:
                    raise item.error
                return
            yield item


class _WriterThread:
    """Calls ``writer.write`` for queued ``(chunk, xyz)`` pairs in a thread."""

    def __init__(self, writer: Writer, stop: threading.Event) -> None:
        self.writer = writer
        self.stop = stop
        self.q: queue.Queue = queue.Queue(maxsize=QUEUE_DEPTH)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="clinterp-writer", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            while not self.stop.is_set():
                try:
                    item = self.q.get(timeout=0.05)
                except queue.Empty:
                    continue
                if isinstance(item, _End):
                    return
                self.writer.write_encoded(item)
        except BaseException as exc:
            self.error = exc
            self.stop.set()

    def write(self, chunk: Chunk, xyz: np.ndarray, normals: np.ndarray | None = None) -> None:
        # CPU work here, the I/O in the thread
        self.put(self.writer.encode(chunk, xyz, normals))

    def put(self, item: Any) -> None:
        """Queue an encoded chunk for ``writer.write_encoded``."""
        if self.error is not None or not _put(self.q, item, self.stop):
            self._raise()

    def finish(self) -> None:
        if self.error is None:
            _put(self.q, _End(), self.stop)
        while self.thread.is_alive():
            self.thread.join(0.1)
        self._raise()

    def _raise(self) -> None:
        if self.error is not None:
            raise self.error
        if self.stop.is_set():  # stopped by the consumer's own failure, raised there
            raise RuntimeError("the writer was stopped")


class _SerialWriter:
    def __init__(self, writer: Writer) -> None:
        self.writer = writer

    def write(self, chunk: Chunk, xyz: np.ndarray, normals: np.ndarray | None = None) -> None:
        self.writer.write(chunk, xyz, normals)

    def put(self, item: Any) -> None:
        self.writer.write_encoded(item)

    def finish(self) -> None:
        pass


# ---------------------------------------------------------------------------- correct_file


def _check_args(model: Any, chunk: Any, outside: str, progress: Any, normals: Any) -> None:
    if not callable(getattr(model, "correct", None)):
        raise TypeError(f"model must have a correct() method, got {type(model).__name__}")
    if not isinstance(normals, (bool, np.bool_)):
        raise TypeError(f"normals must be a bool, got {normals!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)):
        raise TypeError(f"chunk must be an int, got {type(chunk).__name__}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    check_outside(outside)
    if progress is not None and not isinstance(progress, bool) and not callable(progress):
        raise TypeError(f"progress must be a bool or a callable, got {type(progress).__name__}")


def correct_file(
    model: Any,
    input: Any,
    output: Any,
    *,
    chunk: int = DEFAULT_FILE_CHUNK,
    outside: str = "extrapolate",
    device: Any = None,
    backend: str = "opencl",
    in_place: bool = False,
    progress: bool | Callable[[int], None] | None = None,
    pipeline: bool = True,
    parallel: bool = True,
    new_offset: bool = False,
    normals: bool = True,
) -> CorrectionResult:
    """Correct every point of a file with a distortion model, streaming in chunks.

    Parameters
    ----------
    model : DistortionModel
        Anything with ``correct(points, *, outside, return_outside, backend, device)`` (and, for
        an input with normals, ``correct_normals(points, normals, *, outside, return_points,
        backend, device)``).
    input : str or os.PathLike
        Source file (any supported format; ``.copc.laz`` reads as LAZ).
    output : str or os.PathLike
        Target file; its extension selects the format. Written to a temporary file in the same
        directory and renamed at the end, so a failed or interrupted run leaves no partial
        output. Writing ``.copc.laz`` is refused (write ``.laz``).
    chunk : int
        Points per chunk; memory use is bounded by it (see the module notes), not by the file.
    outside : {"extrapolate", "clamp", "nan", "raise"}
        Rule for points outside the model's box (``"raise"`` fails with nothing written;
        ``"nan"`` needs a float output format).
    device : optional
        OpenCL device (index, name substring, pyopencl Device or queue).
    backend : {"opencl", "numpy"}
        Implementation used by the model.
    in_place : bool
        Allow ``output`` to be the same file as ``input`` (still replaced atomically).
    progress : bool or callable, optional
        ``True`` shows a tqdm progress bar (default: only when stderr is a terminal); a callable
        is called with the number of points of each chunk written.
    pipeline : bool
        Read, correct and write in three overlapping threads (default); ``False`` runs them one
        after the other in this thread (the same output, byte for byte). Measured on 2 cores
        (``bench/RESULTS.md``): npy float32 2.5x faster pipelined, LAS and LAZ the same.
    parallel : bool
        LAZ: decompress and compress on every core (lazrs's parallel codec); ``False`` uses one
        core per direction. The output is the same either way.
    new_offset : bool
        LAS/LAZ output: when the corrected coordinates do not fit the file's 32-bit integers at
        its scale and offset, give the output a new offset (the centre of the corrected points,
        found by one more pass over the file) instead of failing.
    normals : bool
        PLY input whose vertex element has float properties ``nx ny nz``, written to PLY:
        transform the normals through the correction, ``n' = normalize(J^-T n)`` with ``J``
        the Jacobian of the correction at the point (:meth:`DistortionModel.correct_normals
        <clinterp.DistortionModel.correct_normals>`; the corrected points and ``J`` from one
        kernel pass, the points the same as with ``correct``), written in the normals' stored
        types. Zero normals stay zero; under ``outside="nan"`` the normals of points outside
        the box become NaN too. ``False`` copies the normals unchanged, byte for byte (like
        every other property). Files without normals, and other formats, are unaffected.

    Returns
    -------
    CorrectionResult

    Raises
    ------
    ValueError
        Bad arguments or file contents (NaN/inf coordinates with their count and first row,
        wrong column count, unknown format), output equal to input without ``in_place``;
        :class:`~clinterp.io.CoordinateOverflowError` when corrected coordinates do not fit an
        integer output (and ``new_offset`` is off or cannot help).
    """
    _check_args(model, chunk, outside, progress, normals)
    src_fmt = file_format(input, "input")
    out, out_fmt = check_output(output, "output")
    src = check_readable(input, "input")
    same = same_file(src, out)
    if same and not in_place:
        raise ValueError(
            f"output {str(out)!r} is the input file; pass in_place=True to replace it"
        )
    if outside == "nan" and out_fmt == "las":
        raise ValueError(
            f"output {str(out)!r}: outside='nan' cannot be stored in LAS/LAZ integer "
            f"coordinates (int32 X, Y, Z); {_NAN_HINT}"
        )
    t0 = time.perf_counter()
    options: dict[str, Any] = {"parallel": bool(parallel)}
    try:
        res = _run(model, src, src_fmt, out, out_fmt, same, chunk, outside, device, backend,
                   progress, pipeline, options, bool(normals))
    except CoordinateOverflowError:
        if not (new_offset and out_fmt == "las"):
            raise
        lo, hi = _corrected_bounds(model, src, src_fmt, chunk, outside, device, backend)
        options["offsets"] = choose_offsets(lo, hi, _output_scales(src, src_fmt), out)
        res = _run(model, src, src_fmt, out, out_fmt, same, chunk, outside, device, backend,
                   progress, pipeline, options, bool(normals))
        res.offsets_changed = True
    res.seconds = time.perf_counter() - t0
    return res


def _output_scales(src: Path, src_fmt: str) -> np.ndarray | None:
    if src_fmt != "las":
        return None
    reader = LasReader(src)
    reader.close()
    return np.array(reader.scales)


def _corrected_bounds(model: Any, src: Path, src_fmt: str, chunk: int, outside: str,
                      device: Any, backend: str) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the corrected points (one read-and-correct pass, nothing written)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    with _READERS[src_fmt](src) as reader:
        for c in reader.chunks(int(chunk)):
            fixed = np.asarray(model.correct(c.xyz, outside=outside, backend=backend,
                                             device=device))
            if len(fixed):
                lo = np.minimum(lo, fixed.min(axis=0))
                hi = np.maximum(hi, fixed.max(axis=0))
    return lo, hi


#: what to do instead of outside="nan" into integer coordinates
_NAN_HINT = ("use outside='clamp', outside='extrapolate' or outside='raise', or write a "
             "float format (.npy, .csv/.txt/.xyz, or .ply from a non-PLY input)")


def _check_nan_storable(reader: CloudReader, src_fmt: str, out: Path, out_fmt: str) -> None:
    """``outside="nan"`` into a PLY pass-through output whose coordinates are integers (it keeps
    the input's property types) is refused before the output exists; LAS/LAZ outputs are
    refused by :func:`correct_file` itself, and every other output stores floats."""
    if out_fmt != "ply" or src_fmt != "ply":
        return
    record = getattr(reader, "record", None)
    if record is None:
        return
    ints = [c for c in "xyz" if record[c].kind in "iu"]
    if ints:
        types = ", ".join(f"{c} {record[c]}" for c in ints)
        raise ValueError(
            f"output {str(out)!r}: outside='nan' cannot be stored in this PLY file's integer "
            f"coordinates ({types}; the output keeps the input's property types); {_NAN_HINT}"
        )


def _run(model: Any, src: Path, src_fmt: str, out: Path, out_fmt: str, same: bool, chunk: int,
         outside: str, device: Any, backend: str, progress: Any, pipeline: bool,
         options: dict[str, Any], normals: bool = True) -> CorrectionResult:
    reader = _READERS[src_fmt](src)
    if src_fmt != "text" and reader.n == 0:  # text files with no points fail when opened
        reader.close()
        raise ValueError(f"input {str(src)!r} holds no points")
    if outside == "nan":
        try:
            _check_nan_storable(reader, src_fmt, out, out_fmt)
        except ValueError:
            reader.close()
            raise
    atom = AtomicOutput(out, like=src if same else None)
    writer: Writer | None = None
    bar = None
    stop = threading.Event()
    stages: list[Any] = []
    n_done = n_out = n_chunks = n_normals = 0
    t_corr = 0.0
    try:
        atom.create()
        if src_fmt == out_fmt:
            extra = {"mapped": True} if src_fmt == "las" and has_record_kernel(model) else {}
            writer = reader.passthrough_writer(atom.tmp, out, **options, **extra)
        else:
            writer = _new_writer(out_fmt, atom.tmp, reader.n, reader.dtype, out,
                                 **{k: v for k, v in options.items() if k == "offsets"})
        callback = progress if callable(progress) else None
        if progress is None:
            progress = sys.stderr.isatty()
        if progress is True:
            tqdm = optional("tqdm").tqdm
            total = reader.n if src_fmt != "text" else None
            bar = tqdm(total=total, unit="pt", unit_scale=True, desc=src.name, file=sys.stderr)
        fused_ok = getattr(writer, "fused", None)
        fused = bool(fused_ok is not None and fused_ok(model, outside))
        with_normals = (normals and not fused and reader.normals_dtype is not None
                        and writer.writes_normals)
        box = None
        if with_normals:
            if not callable(getattr(model, "correct_normals", None)):
                raise TypeError(
                    f"{src} has normals (nx, ny, nz) but the model ({type(model).__name__}) "
                    "has no correct_normals() method; pass normals=False to "
                    "copy them unchanged")
            box = getattr(model, "box", None)
        chunks: Iterator[Chunk]
        if fused and getattr(writer, "mapped", False):
            chunks = writer.mapped_chunks(int(chunk))  # type: ignore[attr-defined]
        else:
            chunks = reader.raw_chunks(int(chunk))
        sink: _WriterThread | _SerialWriter
        if pipeline:
            bg = _Background(chunks, stop, "clinterp-reader")
            stages.append(bg)
            chunks = iter(bg)
            sink = _WriterThread(writer, stop)
            stages.append(sink)
        else:
            sink = _SerialWriter(writer)
        for c in chunks:
            t1 = time.perf_counter()
            try:
                if fused:  # LAS -> LAS: the kernel works on the records themselves
                    encoded, k = writer.correct_in_place(  # type: ignore[attr-defined]
                        model, c, outside, backend, device)
                else:
                    c.decoded()
                    _check_chunk_finite(reader, c, (x.decoded() for x in chunks))
                    if with_normals:
                        nrm = c.decoded_normals()
                        t1 = time.perf_counter()
                        corrected, new_normals = model.correct_normals(
                            c.xyz, nrm, outside=outside, return_points=True, backend=backend,
                            device=device
                        )
                        k = _count_outside(c.xyz, box)
                    else:
                        t1 = time.perf_counter()
                        corrected, k = model.correct(
                            c.xyz, outside=outside, return_outside=True, backend=backend,
                            device=device
                        )
            except OutsideDomainError as exc:
                raise OutsideDomainError(
                    f"{src}: {exc.count} point(s) of the chunk starting at row {c.start} lie "
                    f"outside the model's box, the first at row {c.start + exc.first_index}"
                    " (outside='raise')",
                    count=exc.count, first_index=c.start + exc.first_index,
                ) from None
            t_corr += time.perf_counter() - t1
            n_out += int(k)
            if fused:
                m = c.raw.records.size // reader.layout.record_length  # type: ignore
                sink.put(encoded)
                del c, encoded
            elif with_normals:
                m = len(c.xyz)
                sink.write(c, np.asarray(corrected), np.asarray(new_normals))
                n_normals += m
                del c, corrected, new_normals, nrm
            else:
                m = len(c.xyz)
                sink.write(c, np.asarray(corrected))
                del c, corrected
            n_done += m
            n_chunks += 1
            if bar is not None:
                bar.update(m)
            if callback is not None:
                callback(m)
        sink.finish()
        writer.close()
        companions = writer.companions
        writer = None
        _join(stages)
        reader.close()
        atom.commit(companions)
    except BaseException as exc:
        stop.set()
        _join(stages)
        companions = writer.companions if writer is not None else []
        if writer is not None:
            writer.abort()
        reader.close()
        atom.discard(companions)
        _name_output(exc, out)
        raise
    finally:
        if bar is not None:
            bar.close()
    return CorrectionResult(
        n_points=n_done,
        n_outside=n_out,
        seconds=0.0,
        correct_seconds=t_corr,
        input_format=src_fmt,
        output_format=out_fmt,
        chunks=n_chunks,
        input=src,
        output=out,
        bytes_in=src.stat().st_size,
        bytes_out=out.stat().st_size,
        n_normals=n_normals,
    )


#: errors of a write that cannot succeed (full disk, quota, file-size limit, read-only file system)
_WRITE_ERRNOS = frozenset(getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG", "EROFS")
                          if hasattr(errno, n))


def _name_output(exc: BaseException, out: Path) -> None:
    """Name the output in a write error that names no file (``f.write`` errors do not)."""
    if isinstance(exc, OSError) and exc.filename is None and exc.errno in _WRITE_ERRNOS:
        exc.filename = str(out)


def _count_outside(xyz: np.ndarray, box: Any) -> int:
    """Points of ``xyz`` outside the model's closed box, compared in the points' dtype (as the
    kernels count them for ``correct(return_outside=True)``)."""
    if box is None:
        return 0
    from ..reference.tensor import outside_mask

    lo, hi = (np.asarray(b, dtype=np.float64) for b in box)
    return int(np.count_nonzero(outside_mask(np.asarray(xyz), lo, hi)))


def _join(stages: list[Any]) -> None:
    """Wait for the stage threads (they stop at their next queue operation once told to)."""
    for s in stages:
        while s.thread.is_alive():
            s.thread.join(0.1)
