"""Former home of the point-cloud formats; they live in :mod:`clinterp.io` now (one module per
format, one for the pipeline). This module re-exports the public names for old imports."""

from __future__ import annotations

from .io import *  # noqa: F403
from .io import __all__  # noqa: F401
