"""Former home of the point-cloud formats; they live in :mod:`clinterp.io` now (one module per
format, one for the pipeline). This module re-exports the public names for old imports."""

from __future__ import annotations

from .io import (
    DEFAULT_FILE_CHUNK,
    FORMATS,
    NEW_LAS_SCALE,
    Chunk,
    CloudReader,
    CoordinateOverflowError,
    CorrectionResult,
    correct_file,
    correct_files,
    file_format,
    open_cloud,
    read_points,
    write_points,
)

__all__ = [
    "DEFAULT_FILE_CHUNK",
    "FORMATS",
    "NEW_LAS_SCALE",
    "Chunk",
    "CloudReader",
    "CoordinateOverflowError",
    "CorrectionResult",
    "correct_file",
    "correct_files",
    "file_format",
    "open_cloud",
    "read_points",
    "write_points",
]
