"""The per-device tuning file: which kernel layout (lanes, work-group size) won on a device.

``clinterp tune`` (:mod:`clinterp.tune`) times the candidate layouts of every kernel family and
writes the winners here; :class:`clinterp.engine.Runtime` reads them when it first chooses a
layout. Like CLBlast's tuning database or FFTW's wisdom, a file holds the measurements of one
device under one driver and one clinterp version: the file name carries a hash of that key and
its contents repeat the key, so a file tuned elsewhere (a copied cache directory, another
driver, an older clinterp) is never applied. A file that cannot be read, does not parse, or
holds a value outside what the kernels accept is ignored with a one-line warning; the runtime
then uses its defaults.

Location: ``$XDG_CACHE_HOME/clinterp/tuning`` when ``XDG_CACHE_HOME`` is set, else the user
cache directory of ``platformdirs`` (``~/.cache/clinterp/tuning`` on Linux). ``CLINTERP_TUNING``:
``1`` or unset: use the file when present; ``0``: ignore it. Only the standard library is used
(no pickle): the file is JSON.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["FORMAT", "TuningKey", "enabled", "load", "path_for", "save", "tuning_dir"]

#: the ``format`` member of every tuning file; a change of meaning needs a new version
FORMAT = "clinterp-tuning/1"

#: lane widths the vector kernels compile for (engine.LANE_WIDTHS; repeated to stay below it)
_LANES = (1, 2, 4, 8, 16)
_DTYPES = ("float32", "float64")
#: largest file accepted (a real one is a few kB)
_MAX_BYTES = 1 << 20


@dataclass(frozen=True)
class TuningKey:
    """What a tuning file was measured on: it applies to that device, driver and clinterp only.

    Attributes
    ----------
    platform, device, driver, device_version : str
        As the OpenCL runtime reports them.
    clinterp : str
        The clinterp version that measured it (kernels change between versions).
    """

    platform: str
    device: str
    driver: str
    device_version: str
    clinterp: str

    def as_dict(self) -> dict[str, str]:
        return {"platform": self.platform, "device": self.device, "driver": self.driver,
                "device_version": self.device_version, "clinterp": self.clinterp}

    def digest(self) -> str:
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def enabled() -> bool:
    """Whether ``CLINTERP_TUNING`` lets the runtime use tuning files (unset, ``1``: yes;
    ``0``: no; anything else: ValueError naming the variable)."""
    raw = os.environ.get("CLINTERP_TUNING")
    if raw is None or not raw.strip():
        return True
    value = raw.strip().lower()
    if value in ("1", "yes", "on", "true"):
        return True
    if value in ("0", "no", "off", "false"):
        return False
    raise ValueError(f"CLINTERP_TUNING={raw!r} must be 1 (use the tuning file) or 0 (ignore it)")


def tuning_dir() -> Path:
    """The directory of the tuning files (see the module docstring)."""
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    if xdg:
        return Path(xdg) / "clinterp" / "tuning"
    try:
        import platformdirs
    except ImportError:
        return Path.home() / ".cache" / "clinterp" / "tuning"
    return Path(platformdirs.user_cache_dir("clinterp", appauthor=False)) / "tuning"


def path_for(key: TuningKey) -> Path:
    """The tuning file of ``key``: ``<device name>-<hash of the key>.json``."""
    slug = re.sub(r"[^A-Za-z0-9]+", "-", key.device).strip("-")[:48] or "device"
    return tuning_dir() / f"{slug}-{key.digest()}.json"


def _check_entries(entries: Any, families: dict[str, bool], max_local: int) -> dict:
    """The validated ``entries`` member: {family: {dtype: {"lanes": L, "local_size": S}}}."""
    if not isinstance(entries, dict):
        raise ValueError("'entries' is not an object")
    out: dict[str, dict[str, dict[str, int]]] = {}
    for fam, per_dtype in entries.items():
        if fam not in families:
            raise ValueError(f"unknown kernel family {fam!r}")
        if not isinstance(per_dtype, dict):
            raise ValueError(f"entry {fam!r} is not an object")
        for dt, rec in per_dtype.items():
            if dt not in _DTYPES:
                raise ValueError(f"entry {fam}/{dt}: dtype must be one of {_DTYPES}")
            if not isinstance(rec, dict):
                raise ValueError(f"entry {fam}/{dt} is not an object")
            lanes, local = rec.get("lanes"), rec.get("local_size")
            if type(lanes) is not int or lanes not in _LANES:
                raise ValueError(f"entry {fam}/{dt}: lanes {lanes!r} is not one of {_LANES}")
            if not families[fam] and lanes != 1:
                raise ValueError(f"entry {fam}/{dt}: the family has no vector lanes")
            if type(local) is not int or not 1 <= local <= max_local:
                raise ValueError(
                    f"entry {fam}/{dt}: local_size {local!r} is not in 1..{max_local}"
                )
            out.setdefault(fam, {})[dt] = {"lanes": lanes, "local_size": local}
    return out


def load(key: TuningKey, families: dict[str, bool], max_local: int) -> dict | None:
    """The entries of the tuning file of ``key``, or None (no file, or one that is ignored
    with a one-line :class:`UserWarning`: unreadable, not JSON, of another format, measured
    on another device, driver or clinterp version, or holding values the kernels do not take).

    Parameters
    ----------
    key : TuningKey
        The runtime's device, driver and clinterp version.
    families : dict of str to bool
        The known kernel families and whether each has vector lanes.
    max_local : int
        The device's largest work-group size.
    """
    path = path_for(key)
    try:
        if not path.is_file():
            return None
        if path.stat().st_size > _MAX_BYTES:
            raise ValueError(f"larger than {_MAX_BYTES} bytes")
        doc = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} file")
        if doc.get("key") != key.as_dict():
            raise ValueError("measured on another device, driver or clinterp version")
        return _check_entries(doc.get("entries"), families, max_local)
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        warnings.warn(f"clinterp: ignoring the tuning file {path}: {reason}", UserWarning,
                      stacklevel=4)
        return None


def save(key: TuningKey, entries: dict, table: list[dict[str, Any]] | None = None) -> Path:
    """Write the tuning file of ``key`` atomically (a temporary file renamed over it).

    Parameters
    ----------
    key : TuningKey
        Device, driver and clinterp version it was measured on.
    entries : dict
        {family: {dtype: {"lanes": L, "local_size": S}}}.
    table : list of dict, optional
        The measurements behind the choice (kept for people; not read back).

    Returns
    -------
    Path
        The file written.
    """
    path = path_for(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"format": FORMAT, "key": key.as_dict(), "entries": entries,
           "measurements": table or []}
    fd, tmp = tempfile.mkstemp(prefix=".tuning-", suffix=".json", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1, sort_keys=True)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path
