"""``clinterp tune``: time the candidate kernel layouts on a device and keep the winners.

For every kernel family (:data:`clinterp.engine.FAMILIES`) and dtype, a representative workload
(:data:`WORKLOADS`) is timed in the family's default layout (the device's native vector width
and the family's work-group size) and in candidate layouts: first every lane width with the
default work-group size, then, at the best width, work-group sizes around the default. A
candidate's figure is the median device time (profiling events) of ``repeat`` calls after an
untimed warm-up (the build and PoCL's work-group compilation happen there). The winner replaces
the default only when it is at least :data:`MIN_GAIN` faster, so that noise does not move the
choice; the winners are written to the device's tuning file (:mod:`clinterp._tuning`), which
:class:`clinterp.engine.Runtime` then uses. Anchors: CLBlast's tuning database, FFTW's wisdom,
pyvkfft's plans.

Every candidate's result is compared with the default layout's (the lane width changes only
which points share a work-item, so the values agree to rounding): a layout that computes
something else is never chosen.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from . import _tuning, engine

__all__ = ["MIN_GAIN", "WORKLOADS", "TuneRow", "build_families", "format_table", "tune"]

#: a candidate replaces the default layout only when it is at least this much faster
MIN_GAIN = 1.03

Workload = Callable[[engine.Runtime, np.dtype, int], Callable[[dict], np.ndarray]]


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def _bezier(degree: int) -> Workload:
    def make(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
        from .bezier import bezier_evaluate_cl

        c = _rng(degree).standard_normal((degree + 1, 3)).astype(dt)
        x = _rng(1).random(n).astype(dt)
        return lambda st: bezier_evaluate_cl(c, x, device=rt, stats=st)
    return make


def _bezier_rational(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .bezier import rational_bezier_evaluate_cl

    c = _rng(2).standard_normal((4, 3)).astype(dt)
    w = (0.5 + _rng(3).random(4)).astype(dt)
    x = _rng(1).random(n).astype(dt)
    return lambda st: rational_bezier_evaluate_cl(c, w, x, device=rt, stats=st)


def _bpoly(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .piecewise import piecewise_bezier_evaluate_cl

    c = _rng(4).standard_normal((4, 100, 3)).astype(dt)
    breaks = np.linspace(0.0, 1.0, 101).astype(dt)
    x = _rng(1).random(n).astype(dt)
    return lambda st: piecewise_bezier_evaluate_cl(c, breaks, x, device=rt, stats=st)


def _knots(m: int) -> np.ndarray:
    return np.concatenate([np.zeros(3), np.linspace(0.0, 1.0, m - 2), np.ones(3)])


def _bspline(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .bspline import bspline_evaluate_cl

    t = _knots(1000)
    c = _rng(5).standard_normal((t.size - 4, 3)).astype(dt)
    x = _rng(1).random(n).astype(dt)
    return lambda st: bspline_evaluate_cl(t, c, 3, x, device=rt, stats=st)


def _design_rows(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .interpolate import design_matrix

    t = _knots(1000).astype(dt)
    x = _rng(1).random(n).astype(dt)
    return lambda st: design_matrix(x, t, 3, device=rt, stats=st).data


def _tensor_bernstein(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .tensor import tensor_bernstein_evaluate_cl

    c = _rng(6).standard_normal((6, 6, 6, 3)).astype(dt)
    lo, hi = np.zeros(3), np.ones(3)
    x = _rng(1).random((n, 3)).astype(dt)
    return lambda st: tensor_bernstein_evaluate_cl(c, lo, hi, x, device=rt, stats=st)


def _tensor_records(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .tensor import tensor_bernstein_records_cl

    c = 1e-3 * _rng(7).standard_normal((6, 6, 6, 3))
    lo, hi = np.zeros(3), np.full(3, 100.0)
    xyz = (_rng(1).random((n, 3)) * 1e5).astype("<i4")
    rec = np.zeros((n, 20), np.uint8)
    rec[:, :12] = xyz.view(np.uint8).reshape(n, 12)
    scales, offsets = np.full(3, 1e-3), np.zeros(3)

    def run(st: dict) -> np.ndarray:
        r = rec.copy()
        tensor_bernstein_records_cl(c, lo, hi, r, 20, scales, offsets, scales, offsets,
                                    displacement=True, device=rt, stats=st)
        return r

    return run


def _tensor_bspline(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .tensor import tensor_bspline_evaluate_cl

    t = (_knots(10),) * 3
    c = _rng(8).standard_normal((10, 10, 10, 3)).astype(dt)
    x = _rng(1).random((n, 3)).astype(dt)
    return lambda st: tensor_bspline_evaluate_cl(t, c, 3, x, device=rt, stats=st)


def _grid(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .grid import grid_interpolate_cl

    axes = [np.linspace(0.0, 1.0, 33)] * 3
    v = _rng(9).standard_normal((33, 33, 33, 3)).astype(dt)
    x = _rng(1).random((n, 3)).astype(dt)
    return lambda st: grid_interpolate_cl(axes, v, x, device=rt, stats=st)


def _grid_nearest(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .grid import grid_nearest_cl

    axes = [np.linspace(0.0, 1.0, 33)] * 3
    v = _rng(9).standard_normal((33, 33, 33, 3)).astype(dt)
    x = _rng(1).random((n, 3)).astype(dt)
    return lambda st: grid_nearest_cl(axes, v, x, device=rt, stats=st)


def _barycentric(rt: engine.Runtime, dt: np.dtype, n: int) -> Callable[[dict], np.ndarray]:
    from .barycentric import barycentric_interpolate_cl

    verts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=dt)
    vals = _rng(10).standard_normal((4, 3)).astype(dt)
    x = (_rng(1).random((n, 3)) / 3).astype(dt)
    return lambda st: barycentric_interpolate_cl(verts, vals, x, device=rt, stats=st)


#: the timed workload(s) of each family: ``make(rt, dtype, n)`` returns ``run(stats)``; a
#: family with several is scored by the geometric mean of their throughputs
WORKLOADS: dict[str, tuple[tuple[str, Workload], ...]] = {
    "bezier": (("degree 5, 3-D", _bezier(5)), ("degree 15, 3-D", _bezier(15))),
    "bezier_rational": (("degree 3, 3-D", _bezier_rational),),
    "bpoly": (("100 cubic pieces, 3-D", _bpoly),),
    "bspline": (("cubic, 996 coefficients, 3-D", _bspline),),
    "design_rows": (("cubic, 1000 knots", _design_rows),),
    "tensor_bernstein": (("degree 5, 3-D -> 3-D", _tensor_bernstein),),
    "tensor_records": (("degree 5 displacement, LAS records", _tensor_records),),
    "tensor_bspline": (("cubic, 10^3 coefficients, 3-D -> 3-D", _tensor_bspline),),
    "grid": (("trilinear, 33^3 nodes, 3 values", _grid),),
    "grid_nearest": (("nearest, 33^3 nodes, 3 values", _grid_nearest),),
    "barycentric": (("tetrahedron, 3 values", _barycentric),),
}

#: families computed in float64 only
_FLOAT64_ONLY = {"tensor_records"}


@dataclass
class TuneRow:
    """One family and dtype of :func:`tune`.

    Attributes
    ----------
    family, dtype : str
        What was tuned.
    default_lanes, default_local : int
        The layout without a tuning file.
    default_mpts : float
        Its throughput, million points per second (median of the calls; geometric mean over
        the family's workloads).
    lanes, local_size : int
        The chosen layout.
    mpts : float
        Its throughput.
    candidates : list of dict
        Every layout timed: ``lanes``, ``local_size``, ``mpts``.
    """

    family: str
    dtype: str
    default_lanes: int
    default_local: int
    default_mpts: float
    lanes: int
    local_size: int
    mpts: float
    candidates: list[dict[str, Any]]

    @property
    def speedup(self) -> float:
        """Chosen over default throughput."""
        return self.mpts / self.default_mpts if self.default_mpts > 0 else math.nan


def _agree(a: np.ndarray, b: np.ndarray, dt: np.dtype) -> bool:
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape:
        return False
    scale = max(1.0, float(np.max(np.abs(b))) if b.size else 1.0)
    tol = (1e-4 if dt == np.float32 else 1e-10) * scale
    return bool(np.all(np.abs(a - b) <= tol))


def _measure(rt: engine.Runtime, family: str, dt: np.dtype, n: int, repeat: int,
             want: list[np.ndarray] | None) -> tuple[float, list[np.ndarray]]:
    """Throughput (M points/s, geometric mean over the family's workloads) and the outputs."""
    rates, outs = [], []
    for i, (_, make) in enumerate(WORKLOADS[family]):
        run = make(rt, dt, n)
        out = run({})  # build, PoCL's work-group compile, first-touch of the pages
        if want is not None and not _agree(out, want[i], dt):
            return 0.0, []
        times = []
        for _ in range(repeat):
            st: dict = {}
            run(st)
            times.append(st.get("kernel_s") or math.nan)
        med = statistics.median(times)
        rates.append(n / med / 1e6 if med > 0 else math.nan)
        outs.append(out)
    return float(math.exp(sum(math.log(r) for r in rates) / len(rates))), outs


def _local_candidates(rt: engine.Runtime, default: int, lanes: int) -> list[int]:
    if rt.is_cpu:
        base = [4, 8, 16, 32, 64, 128]
    else:
        base = [32, 64, 128, 256, 512]
    return sorted({v for v in [*base, default] if v <= rt.max_work_group})


def tune(
    device: Any = None,
    *,
    families: Sequence[str] | None = None,
    dtypes: Sequence[Any] = (np.float32, np.float64),
    points: int | None = None,
    repeat: int = 5,
    save: bool = True,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[TuneRow], Any]:
    """Time the candidate layouts of every kernel family on a device and keep the winners.

    Parameters
    ----------
    device : optional
        Anything :func:`clinterp.engine.get_runtime` accepts.
    families : sequence of str, optional
        Keys of :data:`clinterp.engine.FAMILIES` (default: all).
    dtypes : sequence of dtype
        float32 and/or float64 (float64 is skipped on a device without fp64).
    points : int, optional
        Points per call (default 1e6 on CPUs, 4e6 on other devices).
    repeat : int
        Timed calls per candidate (the median counts).
    save : bool
        Write the tuning file (default); False only reports.
    progress : callable, optional
        Called with one line per family and dtype as it is done.

    Returns
    -------
    rows : list of TuneRow
    path : pathlib.Path or None
        The tuning file written (None with ``save=False``).
    """
    base = engine.get_runtime(device)
    if base.forced_variant:
        raise ValueError("clinterp tune measures the device's own layouts: unset "
                         "CLINTERP_VARIANT (it forces one)")
    if engine._env_lanes() is not None:
        raise ValueError("clinterp tune chooses the lane widths itself: unset CLINTERP_LANES")
    fams = list(FAMILIES_ORDER if families is None else families)
    for f in fams:
        if f not in engine.FAMILIES:
            raise ValueError(f"unknown kernel family {f!r}; known: {', '.join(FAMILIES_ORDER)}")
    dts = [np.dtype(d) for d in dtypes]
    for d in dts:
        if d not in (np.float32, np.float64):
            raise ValueError(f"dtypes must be float32 or float64, got {d}")
    n = (1_000_000 if base.is_cpu else 4_000_000) if points is None else int(points)
    if n < 1:
        raise ValueError(f"points must be >= 1, got {points}")
    # the defaults are those of a runtime without a tuning file
    plain = engine.Runtime(base.device, base.context, base.queue)
    plain._tuned = None
    old = base.tuned() or {}
    rows: list[TuneRow] = []
    for fam in fams:
        info = engine.FAMILIES[fam]
        for dt in dts:
            if (dt == np.float64 and not base.fp64) or (fam in _FLOAT64_ONLY
                                                        and dt != np.float64):
                continue
            t0 = time.perf_counter()
            d = plain.layout(fam, dt)
            d_rate, want = _measure(plain, fam, dt, n, repeat, None)
            cands = [{"lanes": d.lanes, "local_size": d.local_size, "mpts": d_rate}]
            best = (d_rate, d.lanes, d.local_size)

            def trial(lanes: int, local: int, fam: str = fam, dt: np.dtype = dt,
                      want: list[np.ndarray] = want,
                      cands: list[dict[str, Any]] = cands) -> float:
                rate, _ = _measure(plain.with_layout(fam, dt, lanes, local), fam, dt, n,
                                   repeat, want)
                cands.append({"lanes": lanes, "local_size": local, "mpts": rate})
                return rate

            lane_set: tuple[int, ...] = engine.LANE_WIDTHS if info.lanes else (1,)
            if not base.is_cpu:
                lane_set = tuple(v for v in lane_set if v <= 4)
            for lanes in lane_set:
                if lanes != d.lanes:
                    r = trial(lanes, d.local_size)
                    if r > best[0]:
                        best = (r, lanes, d.local_size)
            for local in _local_candidates(base, d.local_size, best[1]):
                if local != best[2]:
                    r = trial(best[1], local)
                    if r > best[0]:
                        best = (r, best[1], local)
            # the default once more, last: the better of its two figures counts (a busy moment
            # only ever lowers a figure, and the first one of a family was measured first)
            again, _ = _measure(plain, fam, dt, n, repeat, want)
            d_rate = max(d_rate, again)
            cands[0]["mpts"] = d_rate
            if best[1:] == (d.lanes, d.local_size):
                best = (d_rate, d.lanes, d.local_size)
            if best[0] < MIN_GAIN * d_rate:
                best = (d_rate, d.lanes, d.local_size)
            row = TuneRow(fam, dt.name, d.lanes, d.local_size, d_rate, best[1], best[2],
                          best[0], cands)
            rows.append(row)
            if progress is not None:
                progress(f"{fam:17s} {dt.name}: "
                         f"{_layout_text(row.default_lanes, row.default_local)}"
                         f" {row.default_mpts:8.1f} -> {_layout_text(row.lanes, row.local_size)}"
                         f" {row.mpts:8.1f} M points/s ({row.speedup:.2f}x, "
                         f"{time.perf_counter() - t0:.1f} s)")
    path = None
    if save:
        entries: dict[str, dict[str, dict[str, int]]] = {
            f: {dn: dict(rec) for dn, rec in per.items()} for f, per in old.items()
        }
        for done in rows:
            entries.setdefault(done.family, {})[done.dtype] = {"lanes": done.lanes,
                                                               "local_size": done.local_size}
        table = [{**asdict(done), "points": n, "repeat": repeat} for done in rows]
        path = _tuning.save(base.tuning_key(), entries, table)
        base._tuned = False  # read again on the next layout()
    return rows, path


def build_families(rt: engine.Runtime) -> None:
    """Build (and run on a few points) every family's workloads in its current layout, so
    that :attr:`clinterp.engine.Runtime.build_logs` holds their compiler output."""
    for fam, loads in WORKLOADS.items():
        for dt in (np.dtype(np.float32), np.dtype(np.float64)):
            if (dt == np.float64 and not rt.fp64) or (fam in _FLOAT64_ONLY
                                                      and dt != np.float64):
                continue
            for _, make in loads:
                make(rt, dt, 64)({})


#: families in the order of the table
FAMILIES_ORDER = tuple(engine.FAMILIES)


def _layout_text(lanes: int, local: int) -> str:
    return f"{lanes:2d} lanes x {local:3d}"


def format_table(rows: Sequence[TuneRow], device: str, path: Any = None) -> str:
    """The table ``clinterp tune`` prints: default and chosen layout per family and dtype."""
    lines = [f"device: {device}", "",
             f"{'family':17s} {'dtype':8s} {'default layout':>16s} {'M pts/s':>9s}  "
             f"{'chosen layout':>16s} {'M pts/s':>9s} {'speed-up':>8s}"]
    for r in rows:
        lines.append(
            f"{r.family:17s} {r.dtype:8s} {_layout_text(r.default_lanes, r.default_local):>16s}"
            f" {r.default_mpts:9.1f}  {_layout_text(r.lanes, r.local_size):>16s}"
            f" {r.mpts:9.1f} {r.speedup:7.2f}x"
        )
    lines.append("")
    lines.append("layout: points per work-item (vector lanes) x work-items per work-group; "
                 f"a candidate must be {MIN_GAIN:.2f}x faster to replace the default")
    if path is not None:
        lines.append(f"saved: {path} (CLINTERP_TUNING=0 ignores it)")
    return "\n".join(lines)
