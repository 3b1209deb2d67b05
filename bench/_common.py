"""What the benchmark scripts share: alternating timed calls, rate formatting, the output options.

The scripts (``bench/field.py``, ``bench/grid.py``, ...) import it as ``bench._common`` (or
``clinterp.bench._common`` in a wheel) when imported as modules, and as ``_common`` when run as
files (``python bench/grid.py``: the script's folder is then first on ``sys.path``).

- :func:`alternate` and :func:`median_rates`: every call built and warmed up once before the
  clock, then ``repeat`` rounds in which the calls alternate, so that machine noise hits them
  alike; medians of the rounds.
- :func:`fmt_rate` and :func:`fmt_m`: points/s as ``"12.3 M"`` / ``"45.6 k"`` in the tables.
- :func:`add_output_args` and :func:`write_outputs`: the ``--markdown FILE`` / ``--json FILE``
  options and what ``main`` does with them at the end.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any


def alternate(calls: Mapping[str, Callable[[], Any]], repeat: int, *, warmup: bool = True,
              after_round: Callable[[], None] | None = None
              ) -> tuple[dict[str, Any], dict[str, list[float]]]:
    """Time ``calls`` in ``repeat`` rounds, one call of each per round, in the mapping's order.

    Parameters
    ----------
    calls : mapping of str to callable
        The timed calls (no arguments), by name.
    repeat : int
        How many rounds.
    warmup : bool, optional
        Call each once before the clock (kernel builds, caches, first touches); the default.
        ``False`` when the caller has warmed them up its own way.
    after_round : callable, optional
        Called after each round, outside the timing (for example to collect the kernel times a
        call left in a ``stats`` dict).

    Returns
    -------
    results : dict of str to object
        What each call returned at the warm-up (empty when ``warmup`` is false), to check
        against the baseline.
    times : dict of str to list of float
        The wall time of each call in each round, in seconds.
    """
    results = {k: f() for k, f in calls.items()} if warmup else {}
    times: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(repeat):
        for k, f in calls.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
        if after_round is not None:
            after_round()
    return results, times


def median_rates(calls: Mapping[str, Callable[[], Any]], n: int | Mapping[str, int],
                 repeat: int) -> dict[str, float]:
    """Points (or calls) per second of each call: ``n`` over its median time.

    The calls are warmed up and alternate as in :func:`alternate`.

    Parameters
    ----------
    calls : mapping of str to callable
        The timed calls (no arguments), by name; each is warmed up once before the clock.
    n : int or mapping of str to int
        How many points one call handles: the same for all, or per name.
    repeat : int
        How many rounds (the calls alternate within each).

    Returns
    -------
    dict of str to float
        ``n / median(times)`` by name.
    """
    _, times = alternate(calls, repeat)
    return {k: (n if isinstance(n, int) else n[k]) / statistics.median(ts)
            for k, ts in times.items()}


def fmt_rate(v: float | None, unit: str | None = None) -> str:
    """A rate for the tables: ``"12.3 M"``, ``"45.6 k"`` or ``"789"`` (3 significant digits).

    Parameters
    ----------
    v : float or None
        The rate (points or calls per second); None (not measured) gives ``"–"``.
    unit : {None, "M", "k"}, optional
        Force millions or thousands; None (the default) picks M from 1e6, k from 1e3.

    Returns
    -------
    str
        The formatted rate.
    """
    if unit not in (None, "M", "k"):
        raise ValueError(f"unit must be None, 'M' or 'k', got {unit!r}")
    if v is None:
        return "–"
    if unit == "M" or (unit is None and v >= 1e6):
        return f"{v / 1e6:.3g} M"
    if unit == "k" or (unit is None and v >= 1e3):
        return f"{v / 1e3:.3g} k"
    return f"{v:.3g}"


def fmt_m(v: float | None) -> str:
    """A rate in millions, ``"12.3 M"`` (``"0.0456 M"`` for small ones); None gives ``"–"``.

    Parameters
    ----------
    v : float or None
        The rate (points per second), or None when not measured.

    Returns
    -------
    str
        The formatted rate.
    """
    return fmt_rate(v, "M")


def add_output_args(parser: argparse.ArgumentParser, *, json_lines: bool = True) -> None:
    """Add the ``--markdown FILE`` and ``--json FILE`` options (both off by default).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The script's parser.
    json_lines : bool, optional
        Whether ``--json`` appends one JSON line per record (the default) or writes the records
        as one JSON document; for the help text, :func:`write_outputs` takes the same flag.
    """
    parser.add_argument("--markdown", default=None, metavar="FILE",
                        help="write the Markdown table(s) to FILE")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="append the records to FILE as JSON lines" if json_lines
                        else "write the records to FILE as JSON")


def write_outputs(args: argparse.Namespace, markdown_text: str,
                  json_obj: Mapping[str, Any] | Sequence[Mapping[str, Any]], *,
                  json_lines: bool = True) -> None:
    """Print the tables, then write them and the records where the options ask.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line, with ``markdown`` and ``json`` (see :func:`add_output_args`).
    markdown_text : str
        The tables; printed, and written to ``args.markdown`` ending in one newline.
    json_obj : mapping or sequence of mappings
        The record, or the records, for ``args.json``.
    json_lines : bool, optional
        Append each record as one JSON line (the default), or write ``json_obj`` as one JSON
        document (``indent=1``), replacing the file.
    """
    print(markdown_text)
    if args.markdown:
        end = "" if markdown_text.endswith("\n") else "\n"
        Path(args.markdown).write_text(markdown_text + end)
    if args.json:
        if not json_lines:
            Path(args.json).write_text(json.dumps(json_obj, indent=1))
            return
        records = [json_obj] if isinstance(json_obj, Mapping) else json_obj
        with open(args.json, "a") as f:
            for r in records:
                f.write(json.dumps(r) + "\n")
