"""The ``CLINTERP_*`` settings: parsed and checked without importing the engine or pyopencl.

:mod:`clinterp.engine` reads them when first needed; :func:`check_environment` checks them all
at once (the command does, before any work: also in modes that never open a device here, such
as the Dask front end).
"""

from __future__ import annotations

import os
import re
from fractions import Fraction

from . import _tuning

__all__ = ["LANE_WIDTHS", "VARIANTS", "check_environment"]

#: points per work-item that every vector kernel compiles for
LANE_WIDTHS = (1, 2, 4, 8, 16)

def _env(name: str) -> str | None:
    """The value of environment variable ``name``, or None when unset or blank."""
    raw = os.environ.get(name)
    return raw if raw is not None and raw.strip() else None


_NUMBER = re.compile(r"[0-9][0-9_]*(\.[0-9_]*)?([eE][+]?[0-9]{1,2})?")


def _parse_count(name: str, raw: str) -> int:
    """A positive whole number: ``4096``, ``1_000_000``, ``1e6``, ``2.5e5``."""
    text = raw.strip()
    value = None
    if _NUMBER.fullmatch(text):
        try:
            exact = Fraction(text.replace("_", ""))
        except ValueError:
            exact = None
        if exact is not None and exact.denominator == 1:
            value = int(exact)
    if value is None or value < 1:
        raise ValueError(
            f"{name}={raw!r} is not a positive whole number of points (accepted: 4096, "
            "1_000_000, 1e6)"
        )
    return value


#: units of CLINTERP_POOL_BYTES (case-insensitive)
_SIZE_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "m": 10**6, "mb": 10**6, "g": 10**9,
               "gb": 10**9, "t": 10**12, "tb": 10**12, "kib": 2**10, "mib": 2**20,
               "gib": 2**30, "tib": 2**40}
_SIZE = re.compile(r"([0-9][0-9_]*(?:\.[0-9_]*)?(?:[eE][+]?[0-9]{1,2})?)\s*([A-Za-z]*)")


def _parse_size(name: str, raw: str) -> int:
    """A byte count >= 0: ``10000000``, ``1e9``, ``512MiB``, ``1.5 GiB``, ``64kB`` (k, M, G, T
    powers of 1000; KiB, MiB, GiB, TiB powers of 1024; case-insensitive)."""
    m = _SIZE.fullmatch(raw.strip())
    value = None
    if m and m.group(2).lower() in _SIZE_UNITS:
        try:
            exact = Fraction(m.group(1).replace("_", "")) * _SIZE_UNITS[m.group(2).lower()]
        except ValueError:
            exact = None
        if exact is not None and exact.denominator == 1:
            value = int(exact)
    if value is None or value < 0:
        raise ValueError(
            f"{name}={raw!r} is not a size in bytes (accepted: a whole number of bytes >= 0 "
            "such as 10000000 or 1e9, or one with a unit: 64kB, 512MiB, 1.5GiB; "
            "k/M/G/T = 1000^n, KiB/MiB/GiB/TiB = 1024^n; 0 turns the pool off)"
        )
    return value


#: kernel layouts (:attr:`Runtime.variant`)
VARIANTS = ("lanes", "scalar")


def _variant_env() -> str:
    return os.environ.get("CLINTERP_VARIANT", "").strip().lower()


def _variant_for(is_cpu: bool) -> str:
    env = _variant_env()
    if env in ("", "auto"):
        return "lanes" if is_cpu else "scalar"
    if env not in VARIANTS:
        raise ValueError(f"CLINTERP_VARIANT must be one of {VARIANTS} or 'auto', got {env!r}")
    return env


def _env_lanes() -> int | None:
    """``CLINTERP_LANES`` as a lane width, or None when unset (ValueError naming the variable
    when it is not one of :data:`LANE_WIDTHS`)."""
    raw = _env("CLINTERP_LANES")
    if raw is None:
        return None
    text = raw.strip()
    if not (text.isdigit() and int(text) in LANE_WIDTHS):
        raise ValueError(
            f"CLINTERP_LANES={raw!r} must be one of {', '.join(map(str, LANE_WIDTHS))} "
            "(points per work-item of the vector kernels)"
        )
    return int(text)


def check_environment() -> None:
    """Check every ``CLINTERP_*`` setting that is cheap to check, before any work: ValueError
    naming the variable and its value for the first one outside its accepted forms
    (``CLINTERP_DEVICE`` is checked when the device is opened)."""
    for name, parse in (("CLINTERP_CHUNK", _parse_count), ("CLINTERP_POOL_BYTES", _parse_size)):
        raw = _env(name)
        if raw is not None:
            parse(name, raw)
    _variant_for(True)
    _env_lanes()

    _tuning.enabled()
