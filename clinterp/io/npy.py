"""``.npy``: an ``(N, 3)`` float32 or float64 array, through memory maps in and out.

Each chunk is a fresh read-only map of just its window of the input, handed to the model as it
is (C-contiguous, so the kernel reads the mapped pages directly; no copy), and dropped after use
so its pages leave the resident set. The output is written with ``write()`` from the corrected
array into the page cache, in order, behind a standard version-1.0 header. float32 stays
float32. A Fortran-ordered input is read through one map of the whole array and copied to C
order one chunk at a time.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ._base import DEFAULT_FILE_CHUNK, Chunk, CloudReader, Writer, open_output

__all__ = ["NpyReader", "NpyWriter"]


_MAGIC = b"\x93NUMPY"


def _check_npy(path: Path) -> None:
    """Check the magic string and, for version 1.0/2.0 headers, that the file holds the data
    its header announces (``np.load`` says ``EOFError`` for an empty file and ``mmap length is
    greater than file size`` for a short one, neither naming the file).

    Raises
    ------
    ValueError
        Empty file, no ``.npy`` magic string, an unreadable header, truncated data.
    """
    size = path.stat().st_size
    if size == 0:
        raise ValueError(f"{path}: empty file (0 bytes), expected a .npy array")
    with open(path, "rb") as f:
        if f.read(len(_MAGIC)) != _MAGIC:
            raise ValueError(f"{path}: not a .npy file (it does not start with the "
                             "\\x93NUMPY magic string)")
        f.seek(0)
        try:
            version = np.lib.format.read_magic(f)
            read = {(1, 0): np.lib.format.read_array_header_1_0,
                    (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            if read is None:  # 3.0 (utf-8 header): np.load checks it
                return
            shape, _, dtype = read(f)
        except Exception as exc:  # numpy's parse of a damaged header: ValueError, EOFError,
            # SyntaxError, tokenize.TokenError, ...
            raise ValueError(f"{path}: not a readable .npy array (bad header: "
                             f"{type(exc).__name__}: {exc})") from None
        offset = f.tell()
    if dtype.hasobject:
        return  # refused by np.load (allow_pickle=False) and then by the dtype check
    need = offset + math.prod(shape) * dtype.itemsize
    if size < need:
        row = math.prod(shape[1:]) * dtype.itemsize
        have = (size - offset) // row if row else 0
        rows = shape[0] if shape else 1
        raise ValueError(
            f"{path}: truncated .npy file: {size} bytes hold {have} of the {rows} rows its "
            f"header announces (shape {tuple(shape)}, {dtype}: {need} bytes needed)"
        )


class NpyReader(CloudReader):
    """Reader of ``.npy`` files (see the module notes)."""

    format = "npy"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        _check_npy(path)
        try:
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
        except (ValueError, EOFError, OSError) as exc:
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
                xyz = np.memmap(
                    self.path, dtype=self.dtype, mode="r",
                    offset=self._offset + start * row, shape=(m, 3),
                )
            yield Chunk(start, xyz)

    def passthrough_writer(self, path: Path, target: Path, **options: Any) -> Writer:
        return NpyWriter(path, self._n, self.dtype)


class NpyWriter(Writer):
    """A C-ordered ``(n, 3)`` array of ``dtype``, written in order."""

    def __init__(self, path: Path, n: int, dtype: np.dtype) -> None:
        self.companions = []
        self.dtype = np.dtype(dtype)
        self.f: BinaryIO = open_output(path)
        np.lib.format.write_array_header_1_0(
            self.f,
            {"descr": np.lib.format.dtype_to_descr(self.dtype), "fortran_order": False,
             "shape": (int(n), 3)},
        )

    def write_encoded(self, item: tuple[Chunk, np.ndarray]) -> None:
        _, xyz = item
        a = np.ascontiguousarray(xyz, dtype=self.dtype)
        self.f.write(a.data)

    def close(self) -> None:
        self.f.close()
