"""Point-cloud files: readers, writers, and bulk distortion correction of files.

Formats (chosen by the file's extension, case-insensitive), one module each:

=================  ==========================================================================
``.npy``           :mod:`clinterp.io.npy`: ``(N, 3)`` float32 or float64, through memory maps
``.csv`` ``.txt``  :mod:`clinterp.io.text`: one point per line, header and delimiter detected,
``.xyz``           extra columns kept verbatim
``.ply``           :mod:`clinterp.io.ply`: binary or ascii; float vertex normals ``nx ny nz``
                   transformed with the points (``normals=`` of :func:`correct_file`), every
                   other property and element kept byte for byte
``.las`` ``.laz``  :mod:`clinterp.io.las`: the output equals the input but for the X/Y/Z fields,
``.copc.laz``      the bounds and (LAZ) the compressed stream; COPC is read, not written
=================  ==========================================================================

When the output format differs from the input's, only the coordinates are carried over.
Coordinates reach the model in their stored precision: float32 ``.npy``/``.ply`` coordinates are
corrected in float32 (float32 in, float32 out, as everywhere in clinterp); everything else in
float64.

:func:`fit_files` fits a distortion model to measured/truth point files larger than memory
(:mod:`clinterp.io.fit`: every pass of the fit re-reads them in chunks).

:func:`correct_file` streams one file through a model in a three-stage pipeline
(:mod:`clinterp.io.pipeline`, with its memory bound); :func:`correct_files` corrects many files
in worker processes (:mod:`clinterp.io.batch`).
"""

from __future__ import annotations

from ._base import (
    DEFAULT_FILE_CHUNK,
    FORMATS,
    Chunk,
    CloudReader,
    CoordinateOverflowError,
    Writer,
    check_output,
    file_format,
)
from .batch import FileOutcome, correct_files
from .fit import fit_files
from .las import NEW_LAS_SCALE
from .pipeline import CorrectionResult, correct_file, open_cloud, read_points, write_points

__all__ = [
    "DEFAULT_FILE_CHUNK",
    "FORMATS",
    "NEW_LAS_SCALE",
    "Chunk",
    "CloudReader",
    "CoordinateOverflowError",
    "CorrectionResult",
    "FileOutcome",
    "Writer",
    "check_output",
    "correct_file",
    "correct_files",
    "file_format",
    "fit_files",
    "open_cloud",
    "read_points",
    "write_points",
]
