"""The distortion fit of point files larger than memory: measured/truth pairs streamed in chunks.

:func:`fit_files` reads a file of measured points and a file of their true positions (any
formats :func:`~clinterp.io.open_cloud` reads, not necessarily the same) in lockstep, chunk by
chunk, and hands the pairs to the fit's engine (:func:`clinterp.distortion.fit_source`), which
re-reads them for every pass. Readers' chunks need not line up row for row (text chunks count
lines, blank and comment lines included; LAZ chunks follow the compressed chunks), so the rows
are re-blocked: every block handed to the fit holds ``chunk`` pairs (the last one fewer).

Memory: per stream the reader's current chunk (for LAZ, at least one compressed chunk, 50 000
points by the LASzip default) and one block of ``chunk`` pairs (float64, copied only where the
chunks do not line up or the file is not float64), the engine's block of design rows (about
64 MiB) and its factors, and for a robust fit one float32 per sample; never the whole files.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Iterator
from itertools import islice
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._base import DEFAULT_FILE_CHUNK, CloudReader, check_readable
from .pipeline import _check_chunk_finite, open_cloud

if TYPE_CHECKING:  # pragma: no cover
    from ..distortion import DistortionModel

__all__ = ["fit_files"]

Block = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]


# ------------------------------------------------------------------------------- re-blocking


class _Rows:
    """The rows of a stream of arrays, handed out in blocks of any size (re-blocking).

    Holds the stream's current array; a block that spans two of them is a copy, one that lies
    inside one is a view."""

    def __init__(self, arrays: Iterator[np.ndarray]) -> None:
        self._it = arrays
        self._buf: np.ndarray | None = None
        self._pos = 0
        self._done = False

    def take(self, k: int) -> np.ndarray | None:
        """The next ``k`` rows (fewer at the end), or None when there are none left."""
        parts = []
        while k > 0 and not self._done:
            if self._buf is None or self._pos >= len(self._buf):
                self._buf = next(self._it, None)
                self._pos = 0
                if self._buf is None:
                    self._done = True
                continue
            piece = self._buf[self._pos : self._pos + k]
            parts.append(piece)
            self._pos += len(piece)
            k -= len(piece)
        if not parts:
            return None
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def close(self) -> None:
        self._buf = None
        close = getattr(self._it, "close", None)
        if close is not None:
            close()


def _coordinates(reader: CloudReader, chunk: int, check: bool) -> Iterator[np.ndarray]:
    """The reader's coordinates chunk by chunk, as float64 (``check``: NaN/inf are an error
    naming the file, the count and the first row)."""
    it = reader.chunks(chunk)
    try:
        for c in it:
            if check:
                _check_chunk_finite(reader, c, it)
            yield np.asarray(c.xyz, dtype=np.float64)
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()


# ---------------------------------------------------------------------------------- weights


def _bad_weight(path: Path, w: np.ndarray, start: int, lines: np.ndarray | None) -> None:
    """Raise for the first weight of ``w`` (rows ``start...``) that is not finite and >= 0."""
    bad = ~(np.isfinite(w) & (w >= 0))
    if bad.any():
        i = int(np.argmax(bad))
        where = f"row {start + i}" + ("" if lines is None else f" (line {int(lines[i])})")
        raise ValueError(f"weights file {str(path)!r}: {where} has weight {float(w[i])!r}; "
                         "weights must be finite and >= 0")


class _NpyWeights:
    """Weights from an ``.npy`` array of shape (n,), one fresh map per block."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
        except ValueError as exc:
            if "empty" not in str(exc):
                raise ValueError(f"weights file {str(path)!r}: not a readable .npy array "
                                 f"({exc})") from None
            arr = np.load(path, allow_pickle=False)  # an empty array cannot be mapped
        if not isinstance(arr, np.ndarray):
            raise ValueError(f"weights file {str(path)!r}: expected one .npy array, got "
                             f"{type(arr).__name__}")
        if arr.ndim != 1:
            raise ValueError(f"weights file {str(path)!r}: expected one weight per sample, "
                             f"shape (n,), got shape {arr.shape}")
        if arr.dtype.kind not in "fiu":
            raise ValueError(f"weights file {str(path)!r}: expected real numbers, got dtype "
                             f"{arr.dtype}")
        self.dtype = arr.dtype
        self.n = int(arr.shape[0])
        self._offset = int(arr.offset) if isinstance(arr, np.memmap) else 0
        del arr

    def blocks(self, size: int, check: bool) -> Iterator[np.ndarray]:
        for start in range(0, self.n, size):
            m = min(size, self.n - start)
            win = np.memmap(self.path, dtype=self.dtype, mode="r",
                            offset=self._offset + start * self.dtype.itemsize, shape=(m,))
            w = np.array(win, dtype=np.float64)
            del win
            if check:
                _bad_weight(self.path, w, start, None)
            yield w


class _TextWeights:
    """Weights from a text file: one number per line (blank and ``#`` lines skipped)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._n: int | None = None

    def _open(self) -> Any:
        return open(self.path, encoding="utf-8", newline=None)

    @property
    def n(self) -> int:
        if self._n is None:
            with self._open() as f:
                self._n = sum(1 for line in f if (t := line.strip()) and t[0] != "#")
        return self._n

    def blocks(self, size: int, check: bool) -> Iterator[np.ndarray]:
        start = 0
        with self._open() as f:
            numbered = enumerate(f, 1)
            while True:
                got = list(islice(numbered, size))
                data = [(ln, t) for ln, line in got if (t := line.strip()) and t[0] != "#"]
                if data:
                    lines = np.fromiter((d[0] for d in data), dtype=np.int64, count=len(data))
                    w = self._parse([d[1] for d in data], lines)
                    if check:
                        _bad_weight(self.path, w, start, lines)
                    yield w
                    start += len(data)
                if len(got) < size:
                    return

    def _parse(self, texts: list[str], lines: np.ndarray) -> np.ndarray:
        try:
            return np.array(texts, dtype=np.float64)
        except ValueError:
            pass
        for t, ln in zip(texts, lines):
            try:
                float(t)
            except ValueError:
                raise ValueError(f"weights file {str(self.path)!r}, line {int(ln)}: cannot read "
                                 f"{t!r} as a number (one weight per line)") from None
        raise ValueError(f"weights file {str(self.path)!r}: cannot read the weights")


def _open_weights(path: Any) -> _NpyWeights | _TextWeights:
    p = check_readable(path, "weights file")
    return _NpyWeights(p) if p.suffix.lower() == ".npy" else _TextWeights(p)


# ---------------------------------------------------------------------------------- passes


class _Files:
    """The open files of a fit: a source of blocks ``(measured, truth, weights)``."""

    def __init__(self, measured: CloudReader, truth: CloudReader,
                 weights: _NpyWeights | _TextWeights | None, chunk: int) -> None:
        self.m, self.t, self.w, self.chunk = measured, truth, weights, chunk
        self.n: int | None = None  # known after the first pass

    def count_error(self) -> ValueError:
        nm, nt = self.m.n, self.t.n
        return ValueError(
            f"measured file {str(self.m.path)!r} has {nm} points but truth file "
            f"{str(self.t.path)!r} has {nt}; they must hold the same points in the same order")

    def weights_error(self) -> ValueError:
        assert self.w is not None
        n = self.m.n if self.n is None else self.n
        return ValueError(f"weights file {str(self.w.path)!r} holds {self.w.n} weights but the "
                          f"point files hold {n} points (one weight per sample)")

    def blocks(self, check: bool = False) -> Iterator[Block]:
        """One pass over the files in lockstep, in blocks of ``chunk`` pairs."""
        size = self.chunk
        ms = _Rows(_coordinates(self.m, size, check))
        ts = _Rows(_coordinates(self.t, size, check))
        ws = None if self.w is None else _Rows(self.w.blocks(size, check))
        rows = 0
        try:
            while True:
                mb, tb = ms.take(size), ts.take(size)
                if mb is None and tb is None:
                    break
                if mb is None or tb is None or len(mb) != len(tb):
                    raise self.count_error()
                wb = None
                if ws is not None:
                    wb = ws.take(len(mb))
                    if wb is None or len(wb) != len(mb):
                        raise self.weights_error()
                rows += len(mb)
                yield mb, tb, wb
            if ws is not None and ws.take(1) is not None:
                raise self.weights_error()
            if self.n is not None and rows != self.n:
                raise ValueError(f"{self.m.path} now holds {rows} points, {self.n} when the fit "
                                 "started: the files changed during the fit")
        finally:
            for s in (ms, ts, ws):
                if s is not None:
                    s.close()


class _Bars:
    """``progress(stage, rows)`` as one tqdm bar per pass over the files (on stderr)."""

    def __init__(self) -> None:
        try:
            from tqdm import tqdm
        except ImportError:
            raise ImportError("progress=True needs tqdm, which is not installed; install it "
                              "with `pip install 'clinterp[io]'`") from None
        self.tqdm = tqdm
        self.bar: Any = None
        self.total: int | None = None
        self.done = 0
        self.passes = 0

    def __call__(self, stage: str, rows: int) -> None:
        if self.bar is None:
            self.passes += 1
            self.bar = self.tqdm(total=self.total, desc=f"{stage} (pass {self.passes})",
                                 unit="pt", unit_scale=True, file=sys.stderr, leave=False)
        self.bar.update(rows)
        self.done += rows
        if self.total is not None and self.done >= self.total:
            self.end()

    def end(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.bar = None
        self.done = 0


# ------------------------------------------------------------------------------- fit_files


def fit_files(
    measured: str | os.PathLike[str],
    truth: str | os.PathLike[str],
    degree: int | tuple[int, int, int] | str = 5,
    *,
    weights: str | os.PathLike[str] | None = None,
    basis: str = "bernstein",
    margin: float = 0.0,
    box: tuple[Any, Any] | None = None,
    n_knots: int | tuple[int, int, int] | None = None,
    robust: str | None = None,
    folds: int = 0,
    chunk: int = DEFAULT_FILE_CHUNK,
    progress: bool | Callable[[str, int], None] | None = False,
) -> DistortionModel:
    """:func:`~clinterp.fit_distortion` on point files, streamed: files larger than memory.

    The measured points and their true positions are read from two files in lockstep, chunk by
    chunk; the first pass counts them, checks them and finds the measured bounding box, then
    every pass of the fit re-reads the files. The model equals ``fit_distortion`` on the same
    points (to rounding: the sums run over other blocks), stats included.

    Parameters
    ----------
    measured, truth : str or os.PathLike
        Point files of any format :func:`~clinterp.io.open_cloud` reads (each its own), the
        same number of points in the same order. Coordinates are fitted in float64 (LAS/LAZ:
        the scaled integers, as :func:`~clinterp.io.read_points` gives them).
    degree : int, tuple of 3 int, or "auto"
        As for :func:`~clinterp.fit_distortion` (``"auto"``: degrees 1..8 by k-fold CV, every
        degree's passes over the files).
    weights : str or os.PathLike, optional
        A file of one weight per sample: an ``.npy`` array of shape (n,) (memory-mapped), or
        any other name: text, one number per line (blank and ``#`` lines skipped). Finite,
        >= 0, not all zero.
    basis, margin, box, n_knots, robust, folds
        As for :func:`~clinterp.fit_distortion`.
    chunk : int
        Points per block read from each file (and handed to the fit); bounds the memory.
    progress : bool or callable
        ``True``: a tqdm bar on stderr per pass over the files (the ``io`` extra), described by
        its stage: ``"scan"`` (the first pass), ``"fit"``, ``"robust"``, ``"stats"``. A
        callable is called as ``progress(stage, rows)`` after every block of every pass.

    Returns
    -------
    DistortionModel
        With its :class:`~clinterp.FitStats` (and, for ``degree="auto"``, ``selection``).

    Raises
    ------
    FitError
        As for :func:`~clinterp.fit_distortion`.
    ValueError
        Files with different numbers of points (both counts named), a file without points,
        NaN or infinite coordinates (the file, their count and the first row), a weights file
        with a bad value (the file, the row, the value), the wrong number of weights, or only
        zeros; a degenerate box; bad arguments.
    FileNotFoundError, PermissionError, TypeError
    """
    from .._calib import ROBUST
    from ..distortion import _BASES, _box_pair, _degree3, _n_knots3, fit_source, padded_box

    if basis not in _BASES:
        raise ValueError(f"basis must be one of {_BASES}, got {basis!r}")
    auto = isinstance(degree, str)
    if auto and degree != "auto":
        raise ValueError(f"degree must be an int, 3 ints or 'auto', got {degree!r}")
    deg = None if auto else _degree3(degree)
    if isinstance(margin, bool) or not isinstance(margin, (int, float, np.floating, np.integer)):
        raise TypeError(f"margin must be a number, got {type(margin).__name__}")
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a finite number >= 0, got {margin!r}")
    given_box = None
    if box is not None:
        if margin != 0:
            raise ValueError("give either box or margin, not both")
        given_box = _box_pair(box)
    if robust is not None and robust not in ROBUST:
        raise ValueError(f"robust must be one of {ROBUST} or None, got {robust!r}")
    if isinstance(folds, bool) or not isinstance(folds, (int, np.integer)):
        raise TypeError(f"folds must be an int, got {type(folds).__name__}")
    if folds < 0 or folds == 1:
        raise ValueError(f"folds must be 0 (no cross-validation) or >= 2, got {folds}")
    if n_knots is not None:
        if basis != "bspline":
            raise ValueError("n_knots is only used with basis='bspline'")
        _n_knots3(n_knots)
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)):
        raise TypeError(f"chunk must be an int, got {type(chunk).__name__}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    if progress is not None and not isinstance(progress, bool) and not callable(progress):
        raise TypeError(f"progress must be a bool or a callable, got {type(progress).__name__}")

    bars = _Bars() if progress is True else None
    callback = bars if bars is not None else (progress if callable(progress) else None)
    readers: list[Any] = []
    try:
        for path, name in ((measured, "measured file"), (truth, "truth file")):
            readers.append(open_cloud(path, name=name))
        mr, tr = readers
        for r, name in ((mr, "measured"), (tr, "truth")):
            if r.format != "text" and r.n == 0:  # text files without points fail when opened
                raise ValueError(f"{name} file {str(r.path)!r} holds no points")
        files = _Files(mr, tr, None if weights is None else _open_weights(weights), int(chunk))
        known = mr.format != "text" and tr.format != "text"
        if known and mr.n != tr.n:
            raise files.count_error()
        if (known and isinstance(files.w, _NpyWeights) and files.w.n != mr.n):
            raise files.weights_error()
        # the first pass: count, check, bound
        n = 0
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        positive = False
        if bars is not None:
            bars.total = mr.n if known else None
        for mb, _, wb in files.blocks(check=True):
            n += len(mb)
            if len(mb):
                lo = np.minimum(lo, mb.min(axis=0))
                hi = np.maximum(hi, mb.max(axis=0))
            if wb is not None:
                positive = positive or bool((wb > 0).any())
            if callback is not None:
                callback("scan", len(mb))
        if bars is not None:
            bars.end()
            bars.total = n
        files.n = n
        if files.w is not None and not positive:
            raise ValueError(f"weights file {str(files.w.path)!r}: all {n} weights are zero: "
                             "no sample would be fitted")
        if given_box is not None:
            lo, hi = given_box
        else:
            lo, hi = padded_box(lo, hi, margin)
        if folds > n:
            raise ValueError(f"folds must be 0 (no cross-validation) or in [2, {n}], got "
                             f"{folds}")
        return fit_source(files.blocks, n, "auto" if auto else deg, basis=basis, lo=lo, hi=hi,
                          n_knots=n_knots, weighted=files.w is not None, robust=robust,
                          folds=int(folds), progress=callback)
    finally:
        if bars is not None:
            bars.end()
        for r in readers:
            r.close()
