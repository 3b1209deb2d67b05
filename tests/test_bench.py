"""The benchmark suite (bench/): a tiny smoke run so it cannot rot, and its pieces.

- The documented flop counts are re-derived by counting the operations of scalar implementations
  (checked against scipy) run on a float wrapper that counts ``+ - * /``.
- The harness reports unavailable evaluators as n/a, values that disagree with the baseline as a
  mismatch, and exceptions as errors (exit status 1).
- The probe's figures come from kernels whose results are checked; the command line rejects bad
  arguments with a usage message.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.interpolate as si

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from conftest import size  # noqa: E402

from bench import cases as bench_cases  # noqa: E402
from bench import run as bench_run  # noqa: E402
from bench.probe import probe  # noqa: E402

CASES = bench_cases.CASES


# --------------------------------------------------------------------------------------------
# flop counts: a counting float and scalar algorithms
# --------------------------------------------------------------------------------------------
class Counter:
    """How many arithmetic operations the :class:`F` values performed."""

    n = 0


class F:
    """A float that counts its ``+ - * /`` (floor, comparisons and indexing are free)."""

    __slots__ = ("v",)

    def __init__(self, v: float) -> None:
        self.v = float(v)

    @staticmethod
    def _v(o: Any) -> float:
        return o.v if isinstance(o, F) else float(o)

    def _op(self, r: float) -> F:
        Counter.n += 1
        return F(r)

    def __add__(self, o: Any) -> F:
        return self._op(self.v + self._v(o))

    __radd__ = __add__

    def __sub__(self, o: Any) -> F:
        return self._op(self.v - self._v(o))

    def __rsub__(self, o: Any) -> F:
        return self._op(self._v(o) - self.v)

    def __mul__(self, o: Any) -> F:
        return self._op(self.v * self._v(o))

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> F:
        return self._op(self.v / self._v(o))

    def __float__(self) -> float:
        return self.v


def counted(fn: Any, *args: Any) -> tuple[Any, int]:
    Counter.n = 0
    out = fn(*args)
    return out, Counter.n


def de_boor(t: list[F], c: list[list[float]], k: int, x: F) -> list[F]:
    """de Boor, standard knots (errata 4): d_j <- d_{j-1} + alpha (d_j - d_{j-1})."""
    n = len(c)
    i = k
    while i < n - 1 and t[i + 1].v <= x.v:
        i += 1
    d = {j: [F(v) for v in c[j]] for j in range(i - k, i + 1)}
    for r in range(1, k + 1):
        for j in range(i, i - k + r - 1, -1):
            alpha = (x - t[j]) / (t[j + k + 1 - r] - t[j])
            d[j] = [a + alpha * (b - a) for a, b in zip(d[j - 1], d[j])]
    return d[i]


def de_casteljau(c: list[list[float]], x: F) -> list[F]:
    b = [[F(v) for v in p] for p in c]
    n = len(b) - 1
    for r in range(1, n + 1):
        for i in range(n - r + 1):
            b[i] = [a + x * (q - a) for a, q in zip(b[i], b[i + 1])]
    return b[0]


def bernstein_triangle(n: int, s: F) -> list[F]:
    u = 1 - s
    b = [F(1.0)]
    for r in range(1, n + 1):
        b = [u * b[0], *(u * b[i] + s * b[i - 1] for i in range(1, r)), s * b[r - 1]]
    return b


def tensor_axis_by_axis(c: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: list[F]) -> list[F]:
    """Tensor Bernstein: basis per axis, then contract axis 0, 1, ... (object arrays of F)."""
    n = c.shape[0] - 1
    dim = len(x)
    bases = []
    for a in range(dim):
        s = (x[a] - lo[a]) * (1.0 / (hi[a] - lo[a]))
        bases.append(bernstein_triangle(n, s))
    cur: Any = c.astype(object)
    for a in range(dim):
        rest = cur.shape[1:]
        nxt = np.empty(rest, dtype=object)
        for idx in itertools.product(*(range(m) for m in rest)):
            acc: Any = F(0.0)
            for i in range(n + 1):
                acc = acc + bases[a][i] * cur[(i, *idx)]
            nxt[idx] = acc
        cur = nxt
    return list(cur)


def nlinear(axes: list[np.ndarray], values: np.ndarray, x: list[F]) -> list[F]:
    dim = len(axes)
    fr, lo_idx = [], []
    for a in range(dim):
        g = axes[a]
        f = (x[a] - g[0]) * (1.0 / (g[1] - g[0]))
        i = min(max(math.floor(f.v), 0), len(g) - 2)
        fr.append(f - i)
        lo_idx.append(i)
    corners = values[tuple(slice(i, i + 2) for i in lo_idx)]
    cur: Any = np.frompyfunc(F, 1, 1)(corners)
    for a in range(dim):
        lo_s = cur[0]
        hi_s = cur[1]
        flat_lo, flat_hi = lo_s.ravel(), hi_s.ravel()
        cur = np.array([p + fr[a] * (q - p) for p, q in zip(flat_lo, flat_hi)],
                       dtype=object).reshape(lo_s.shape)
    return list(cur)


@pytest.mark.parametrize(("k", "d"), [(1, 1), (2, 2), (3, 3), (4, 2)])
def test_bspline_flops_counted(k: int, d: int) -> None:
    rng = np.random.default_rng(k * 10 + d)
    ncoef = 12
    t = np.r_[[0.0] * (k + 1), np.sort(rng.uniform(0, 1, ncoef - k - 1)), [1.0] * (k + 1)]
    c = rng.standard_normal((ncoef, d))
    spl = si.BSpline(t, c, k)
    tf = [F(v) for v in t]
    for xv in rng.uniform(0, 1, 5):
        val, ops = counted(de_boor, tf, c.tolist(), k, F(xv))
        np.testing.assert_allclose([float(v) for v in val], spl(xv), rtol=1e-12, atol=1e-12)
        assert ops == bench_cases.bspline_flops(k, d)


@pytest.mark.parametrize("n", [1, 2, 5, 15])
@pytest.mark.parametrize("d", [1, 3])
def test_bezier_flops_counted(n: int, d: int) -> None:
    rng = np.random.default_rng(n + d)
    c = rng.standard_normal((n + 1, d))
    spl = si.BSpline(np.r_[[0.0] * (n + 1), [1.0] * (n + 1)], c, n)
    for xv in rng.uniform(0, 1, 3):
        val, ops = counted(de_casteljau, c.tolist(), F(xv))
        np.testing.assert_allclose([float(v) for v in val], spl(xv), rtol=1e-12, atol=1e-12)
        assert ops == bench_cases.bezier_flops(n, d)


@pytest.mark.parametrize(("n", "dim", "d"), [(1, 1, 1), (2, 2, 3), (3, 3, 1), (5, 3, 3)])
def test_tensor_flops_counted(n: int, dim: int, d: int) -> None:
    rng = np.random.default_rng(n * 100 + dim * 10 + d)
    c = rng.standard_normal((n + 1,) * dim + (d,))
    lo = rng.uniform(-2, 0, dim)
    hi = lo + rng.uniform(1, 3, dim)
    knots = tuple(np.r_[[a] * (n + 1), [b] * (n + 1)] for a, b in zip(lo, hi))
    spl = si.NdBSpline(knots, c, n)
    x = lo + rng.uniform(0, 1, dim) * (hi - lo)
    val, ops = counted(tensor_axis_by_axis, c, lo, hi, [F(v) for v in x])
    np.testing.assert_allclose([float(v) for v in val], spl(x[None])[0], rtol=1e-11, atol=1e-12)
    assert ops == bench_cases.tensor_bernstein_flops(n, dim, d)


@pytest.mark.parametrize(("dim", "d"), [(1, 1), (2, 3), (3, 3)])
def test_grid_flops_counted(dim: int, d: int) -> None:
    rng = np.random.default_rng(dim * 10 + d)
    axes = [np.linspace(rng.uniform(-1, 0), rng.uniform(1, 2), 7) for _ in range(dim)]
    values = rng.standard_normal((7,) * dim + (d,))
    rgi = si.RegularGridInterpolator(axes, values)
    for _ in range(3):
        x = np.array([rng.uniform(a[0], a[-1]) for a in axes])
        val, ops = counted(nlinear, axes, values, [F(v) for v in x])
        np.testing.assert_allclose([float(v) for v in val], rgi(x[None])[0], rtol=1e-12,
                                   atol=1e-12)
        assert ops == bench_cases.grid_flops(dim, d)


def test_case_flop_figures() -> None:
    # the headline figures quoted in bench/cases.py and RESULTS.md, each counted above
    got = {name: c.flops for name, c in CASES.items()}
    assert got == {"bspline3": 72, "bezier5": 135, "bezier15": 1080, "tensor5": 1677,
                   "trilinear": 72}


def test_baselines_agree_with_each_other() -> None:
    # every external baseline evaluates the same model: they must agree in float64
    for case in CASES.values():
        model = case.build(3)
        x = case.points(model, 200, np.dtype(np.float64))
        outs = {name: np.asarray(fn(x)).reshape(200, -1)
                for name, fn in case.baselines(model, np.dtype(np.float64)).items()
                if callable(fn)}
        assert len(outs) >= 2, (case.name, list(outs))
        first = next(iter(outs.values()))
        assert first.shape == (200, case.dim_out)
        for name, o in outs.items():
            np.testing.assert_allclose(o, first, rtol=0, atol=1e-11 * np.abs(first).max(),
                                       err_msg=f"{case.name}: {name}")


def test_points_inside_domain_and_unsorted() -> None:
    for case in CASES.values():
        model = case.build(0)
        x = case.points(model, 1000, np.dtype(np.float32))
        assert x.dtype == np.float32
        xx = x.reshape(1000, -1)
        assert (xx >= model.lo).all() and (xx <= model.hi).all()
        assert not (np.diff(xx[:, 0]) >= 0).all()


# --------------------------------------------------------------------------------------------
# targets and formatting (no OpenCL)
# --------------------------------------------------------------------------------------------
def _row(case: str, dtype: str, n: int, e2e: float, kern: float, **extra: Any) -> dict[str, Any]:
    return {"type": "result", "case": case, "dtype": dtype, "n": n, "status": "ok",
            "reason": "", "e2e_pts_s": e2e, "kernel_pts_s": kern,
            "e2e_over_kernel": e2e / kern, **extra}


def test_targets_judge_measured_rows() -> None:
    rgi = {"scipy.RegularGridInterpolator": {"status": "ok", "pts_s": 1e6}}
    rows = [
        _row("tensor5", "float32", 10_000_000, 150e6, 160e6),
        _row("tensor5", "float32", 1_000_000, 10e6, 11e6),  # not the 1e7 row: ignored
        _row("tensor5", "float64", 10_000_000, 50e6, 60e6),
        _row("bezier5", "float32", 1_000_000, 400e6, 600e6),
        _row("trilinear", "float32", 10_000_000, 60e6, 61e6, baselines=rgi),
        {"type": "result", "case": "bspline3", "dtype": "float32", "n": 10_000_000,
         "status": "n/a", "reason": "not built"},
    ]
    tg = {t["target"]: t for t in bench_run.targets(rows)}
    assert tg["tensor5 f32 e2e"]["ok"] is True and tg["tensor5 f32 e2e"]["note"] == ""
    assert tg["tensor5 f32 e2e"]["value"] == 150e6
    assert tg["tensor5 f64/f32 e2e"]["value"] == pytest.approx(1 / 3)
    assert tg["tensor5 f64/f32 e2e"]["ok"] is False
    assert tg["bezier5 f32 e2e"]["ok"] is False
    assert "n=1000000" in tg["bezier5 f32 e2e"]["note"]
    assert tg["bezier5 f32 e2e/kernel"]["value"] == pytest.approx(400 / 600)
    assert tg["trilinear f32 e2e / scipy RGI"]["value"] == pytest.approx(60.0)
    assert tg["trilinear f32 e2e / scipy RGI"]["ok"] is True
    assert tg["bspline3 f32 e2e"]["ok"] is None and tg["bspline3 f32 e2e"]["value"] is None
    assert not any(k.startswith("bezier15") for k in tg)  # not run: no target lines
    text = bench_run.format_targets(list(tg.values()))
    assert "[PASS] tensor5 f32 e2e: 150.0 M" in text
    assert "[n/a ] bspline3 f32 e2e" in text


def test_targets_not_judged_at_tiny_sizes() -> None:
    """A --tiny run (300 points) measures start-up, not throughput: its values are shown but
    no target is marked PASS or FAIL."""
    rows = [_row("tensor5", "float32", 300, 0.6e6, 40e6), _row("tensor5", "float64", 300,
                                                                0.7e6, 35e6)]
    tg = {t["target"]: t for t in bench_run.targets(rows)}
    assert tg and all(t["ok"] is None for t in tg.values())
    assert tg["tensor5 f32 e2e"]["value"] == 0.6e6
    assert "not judged: n=300" in tg["tensor5 f32 e2e"]["note"]
    text = bench_run.format_targets(list(tg.values()))
    assert "[FAIL]" not in text and "[PASS]" not in text
    assert "[----] tensor5 f32 e2e: 0.6 M" in text


def test_cli_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    bad = [
        (["--cases", "nope"], r"--cases: unknown \['nope'\]; choose from bspline3"),
        (["--dtypes", "float16"], r"--dtypes: unknown \['float16'\]"),
        (["--sizes", "abc"], r"--sizes: 'abc' is not a number"),
        (["--sizes", "1.5"], r"--sizes: '1.5' must be a positive integer"),
        (["--sizes", "0"], r"--sizes: '0' must be a positive integer"),
        (["--repeat", "0"], r"--repeat must be >= 1, got 0"),
        (["--ref-points", "2.5"], r"--ref-points must be a positive integer, got 2.5"),
    ]
    import re

    for argv, msg in bad:
        with pytest.raises(SystemExit) as exc:
            bench_run.main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert re.search(msg, err), (argv, err)


def test_list_cases_as_a_script() -> None:
    # runs bench/run.py as a file (not a package import): the path fix-up must work
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--list"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    for name, case in CASES.items():
        assert f"{name:10s} {case.title}  [{case.flops} flops/point]" in out.stdout


# --------------------------------------------------------------------------------------------
# OpenCL: probe, kernel clock, the harness and the tiny run
# --------------------------------------------------------------------------------------------
@pytest.mark.kernel
def test_probe_small() -> None:
    res = probe(items=64, iters=8, nacc=4, copy_bytes=1 << 14, repeat=1)
    assert res.peak_gflops_f32 > 0 and math.isfinite(res.peak_gflops_f32)
    assert res.copy_gbs > 0 and res.copy_bytes == 2 * (1 << 14)
    assert res.as_dict()["items"] == 64
    assert res.nacc_tried == (4,) and res.local_size >= 1
    tags = ["f32"] + (["f64"] if math.isfinite(res.peak_gflops_f64) else [])
    for tag in tags:
        per = getattr(res, f"per_width_{tag}")
        native = getattr(res, f"native_width_{tag}")
        # every width, the native one among them; the peak is the best of them, and says where
        assert set(per) == {1, 2, 4, 8, 16} | ({native} if native in (1, 2, 4, 8, 16) else set())
        assert all(g > 0 and math.isfinite(g) for g in per.values())
        peak, width = getattr(res, f"peak_gflops_{tag}"), getattr(res, f"peak_width_{tag}")
        assert peak == max(per.values()) == per[width]
        assert getattr(res, f"peak_nacc_{tag}") == getattr(res, f"per_width_nacc_{tag}")[width]
        # 4 registers in flight: 4 chains up to the native width, fewer for wider vectors
        for w, k in getattr(res, f"per_width_nacc_{tag}").items():
            assert k == -(-4 // -(-w // max(1, native)))
    assert f"float32: {res.peak_gflops_f32:.1f} GFLOP/s at width" in res.summary()
    json.dumps(res.as_dict())


@pytest.mark.kernel
def test_probe_chains_and_local_size(monkeypatch: pytest.MonkeyPatch,
                                     capfd: pytest.CaptureFixture[str]) -> None:
    import pyopencl as cl

    launches: list[Any] = []
    orig = cl.enqueue_nd_range_kernel

    def spy(queue: Any, kernel: Any, gsize: Any, lsize: Any, *args: Any, **kwargs: Any) -> Any:
        launches.append((kernel.function_name, tuple(gsize), lsize))
        return orig(queue, kernel, gsize, lsize, *args, **kwargs)

    monkeypatch.setattr(cl, "enqueue_nd_range_kernel", spy)
    # 1 and 16 chains (the results of every chain are checked), at a global size that is not
    # a multiple of the work-group
    res = probe(items=40, iters=4, nacc=(1, 16), widths=(1, 16), copy_bytes=1 << 12, repeat=1,
                local_size=16)
    assert res.local_size == 16 and launches
    assert all(lsize == (16,) and gsize[0] % 16 == 0 for _, gsize, lsize in launches)
    assert {name for name, _, _ in launches} >= {"peak_f32_n1", "peak_f32_n16", "copy_f4"}
    assert set(res.per_width_f32) >= {1, 16}
    # nothing of the builds reaches the terminal
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_probe_captures_compiler_output(capfd: pytest.CaptureFixture[str]) -> None:
    import os

    from bench.probe import _captured_fd2

    sink: list[str] = []
    with _captured_fd2(sink):
        os.write(2, b"3 warnings generated.\n")
    assert sink == ["3 warnings generated.\n"]
    assert capfd.readouterr().err == ""
    # when the body fails, what it wrote goes to the real stderr (it may explain the failure)
    with pytest.raises(RuntimeError, match="boom"), _captured_fd2(sink):
        os.write(2, b"error: bad kernel\n")
        raise RuntimeError("boom")
    assert "error: bad kernel" in capfd.readouterr().err and len(sink) == 1


@pytest.mark.kernel
def test_probe_builds_are_quiet(capfd: pytest.CaptureFixture[str]) -> None:
    import warnings

    import pyopencl as cl

    from bench.probe import _build
    from clinterp.engine import get_runtime

    rt = get_runtime(None)
    src = "#warning clinterp probe test\nkernel void k(global float *o) { o[0] = 1.0f; }\n"
    logs: dict[str, list[str]] = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _build(cl, rt.context, rt.device, src, [], logs, "test")
    assert not [w for w in caught if issubclass(w.category, cl.CompilerWarning)]
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    # what the compiler said is kept (PoCL: "1 warning generated." on fd 2, the build log)
    assert all(whats == ["test"] for whats in logs.values())
    assert "warning" in "\n".join(logs) or not logs


def test_probe_expected_sum_matches_the_chains() -> None:
    from bench.probe import _expected_sum

    gids = np.arange(3)
    for nacc in (1, 8, 16):
        want = np.zeros(3)
        for k in range(nacc):
            a = 0.5 + gids + 0.125 * k
            for _ in range(20):
                a = a * 0.9 + 0.1
            want += a
        np.testing.assert_allclose(_expected_sum(gids, 20, nacc, 0.9, 0.1, 0.5), want,
                                   rtol=1e-13)


def test_probe_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match=r"nacc must be in \[1, 16\], got 17"):
        probe(nacc=17)
    with pytest.raises(ValueError, match=r"nacc must be in \[1, 16\], got 0"):
        probe(nacc=(8, 0))
    with pytest.raises(ValueError, match=r"nacc must not be empty"):
        probe(nacc=())
    with pytest.raises(ValueError, match=r"widths must be among \(1, 2, 4, 8, 16\), got 3"):
        probe(widths=(3, 8))
    with pytest.raises(ValueError, match=r"local_size must be >= 1, got 0"):
        probe(local_size=0)
    with pytest.raises(ValueError, match=r"items must be >= 16, got 4"):
        probe(items=4)
    with pytest.raises(TypeError, match=r"iters must be an integer, got 'x'"):
        probe(iters="x")
    with pytest.raises(ValueError, match=r"copy_bytes must be"):
        probe(copy_bytes=8)


@pytest.mark.kernel
def test_kernel_clock_captures_and_restores() -> None:
    import clinterp
    from clinterp import engine

    orig = engine.launch
    c = np.random.default_rng(0).standard_normal((6, 3))
    x = np.linspace(0, 1, size(1000))
    bez = clinterp.Bezier(c)
    plain = bez(x)
    with bench_run.KernelClock() as clock:
        assert engine.launch is not orig
        out = bez(x)
        assert clock.launches >= 1 and clock.chunks >= 1
        assert clock.kernel_s > 0
        clock.reset()
        assert (clock.kernel_s, clock.launches, clock.chunks) == (0.0, 0, 0)
    assert engine.launch is orig
    np.testing.assert_array_equal(out, plain)


def _tiny(case: bench_cases.Case, dtype: type = np.float32, **kw: Any) -> dict[str, Any]:
    model = case.build(0)
    peak = {"peak_gflops_f32": 100.0, "peak_gflops_f64": 50.0, "copy_gbs": 10.0}
    return bench_run.run_case(case, model, size(300, 48), np.dtype(dtype), repeat=1, peak=peak,
                              **kw)


@pytest.mark.kernel
def test_unavailable_evaluator_is_na() -> None:
    case = dataclasses.replace(CASES["bezier5"], clinterp_name="NoSuchEvaluator")
    row = _tiny(case)
    assert row["status"] == "n/a"
    assert "clinterp.NoSuchEvaluator: AttributeError" in row["reason"]
    assert row["numpy"]["status"] == "n/a"
    assert row["baselines"]["bezier.evaluate_multi"]["status"] == "ok"  # still measured
    table = bench_run.format_table([row])
    assert "n/a" in table and "NoSuchEvaluator" in table


@dataclasses.dataclass(frozen=True)
class _Shifted(bench_cases.Case):
    """The real evaluator with every value shifted: the agreement check must catch it."""

    shift: float = 1e-2

    def clinterp(self, model: bench_cases.Model, dtype: np.dtype) -> Any:
        real = super().clinterp(model, dtype)
        return lambda x, **kw: real(x, **kw) + self.shift


@dataclasses.dataclass(frozen=True)
class _Broken(bench_cases.Case):
    def clinterp(self, model: bench_cases.Model, dtype: np.dtype) -> Any:
        def fail(x: Any, **kw: Any) -> Any:
            raise RuntimeError("kernel exploded")

        return fail


def _derive(cls: type, name: str, **kw: Any) -> bench_cases.Case:
    base = CASES[name]
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    return cls(**fields, **kw)


@pytest.mark.kernel
@pytest.mark.parametrize("shift", [1e-2, math.nan], ids=["shifted", "nan"])
def test_wrong_values_are_a_mismatch(shift: float) -> None:
    row = _tiny(_derive(_Shifted, "bezier5", shift=shift))
    assert row["status"] == "mismatch"
    assert not row["rel_err"] <= 1e-3
    assert "exceeds 1e-04" in row["reason"]


@pytest.mark.kernel
def test_errors_fail_the_run(monkeypatch: pytest.MonkeyPatch,
                             capsys: pytest.CaptureFixture[str]) -> None:
    broken = dataclasses.replace(_derive(_Broken, "bezier5"), name="broken")
    monkeypatch.setitem(bench_run.CASES, "broken", broken)
    rc = bench_run.main(["--cases", "broken", "--tiny", "--no-probe", "--dtypes", "float32",
                         "-q", "--sizes", str(size(300, 48))])
    assert rc == 1
    out = capsys.readouterr().out
    assert "broken float32" in out and "RuntimeError: kernel exploded" in out


@pytest.mark.kernel
def test_tiny_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    js, md = tmp_path / "b.jsonl", tmp_path / "RESULTS.md"
    argv = ["--tiny", "-q", "--json", str(js), "--markdown", str(md)]
    if size(300, 48) != 300:
        argv += ["--sizes", str(size(300, 48))]
    assert bench_run.main(argv) == 0
    out = capsys.readouterr().out
    assert "probe: multiply-add peak" in out and "targets (float32, n=1e7" in out
    assert "[FAIL]" not in out and "[PASS]" not in out and "[----] tensor5 f32 e2e" in out
    recs = [json.loads(line) for line in js.read_text().splitlines()]
    kinds = [r["type"] for r in recs]
    assert kinds[0] == "env" and kinds[1] == "probe"
    assert recs[0]["device"] and recs[0]["driver"] and recs[0]["numpy"] == np.__version__
    probe_rec = recs[1]
    assert len(probe_rec["runs"]) == 2  # before and after the cases; the better one counts
    assert probe_rec["peak_gflops_f32"] == max(r["peak_gflops_f32"] for r in probe_rec["runs"])
    results = [r for r in recs if r["type"] == "result"]
    assert {(r["case"], r["dtype"]) for r in results} == {
        (c, d) for c in CASES for d in ("float32", "float64")
    }
    for r in results:
        assert r["status"] in ("ok", "n/a"), r
        if r["status"] == "n/a":
            assert r["reason"]
            continue
        assert r["rel_err"] <= bench_run.AGREE[r["dtype"]]
        assert r["numpy"]["status"] == "ok" and r["numpy"]["rel_err"] <= 1e-4
        assert r["launches"] >= 1
        # device time of the kernels lies inside the wall time of the same calls
        assert 0 < r["kernel_s"] <= r["e2e_s"]
        assert r["e2e_pts_s"] == pytest.approx(r["n"] / r["e2e_s"])
        assert r["kernel_gflops"] == pytest.approx(r["flops_per_point"] * r["n"] / r["kernel_s"]
                                                   / 1e9)
        assert r["best_baseline"] in r["baselines"]
        peak = probe_rec["peak_gflops_f32" if r["dtype"] == "float32" else "peak_gflops_f64"]
        assert r["frac_peak"] == pytest.approx(r["kernel_gflops"] / peak)
        assert r["frac_copy"] == pytest.approx(r["kernel_gbs"] / probe_rec["copy_gbs"])
    assert sum(r["type"] == "target" for r in recs) >= 4
    text = md.read_text()
    assert "| case | dtype | n | kernel Mpt/s |" in text
    for c in CASES:
        assert f"| {c} | float32 |" in text


@pytest.mark.kernel
def test_ref_points_and_skips() -> None:
    case = CASES["trilinear"]
    row = _tiny(case, np.float64, ref_points=20, ref_chunk=7)
    assert row["status"] == "ok"
    assert row["numpy"]["n"] == 20 and row["numpy"]["rel_err"] <= 1e-12
    assert all(b["n"] == 20 for b in row["baselines"].values() if b["status"] == "ok")
    assert row["rel_err"] <= 1e-9  # clinterp's first 20 values against the baseline's
    row = _tiny(case, skip_numpy=True, skip_baselines=True)
    assert row["status"] == "ok" and row["baselines"] == {}
    assert row["numpy"] == {"status": "n/a", "reason": "skipped"}
    assert "rel_err" not in row and "best_baseline" not in row
    assert "-" in bench_run.format_table([row])


def test_json_has_no_nan() -> None:
    rec = bench_run._finite({"a": math.nan, "b": [1.0, math.inf, np.float32(2)], "c": np.int64(3)})
    assert rec == {"a": None, "b": [1.0, None, 2.0], "c": 3}
    assert json.dumps(rec, allow_nan=False)


def test_add_fractions() -> None:
    peak = {"peak_gflops_f32": 200.0, "peak_gflops_f64": math.nan, "copy_gbs": 20.0}
    row = {"dtype": "float32", "kernel_gflops": 50.0, "kernel_gbs": 5.0}
    bench_run.add_fractions(row, peak)
    assert row["frac_peak"] == 0.25 and row["frac_copy"] == 0.25
    row64 = {"dtype": "float64", "kernel_gflops": 50.0, "kernel_gbs": 5.0}
    bench_run.add_fractions(row64, peak)
    assert math.isnan(row64["frac_peak"]) and row64["frac_copy"] == 0.25
    na = {"dtype": "float32", "status": "n/a"}
    bench_run.add_fractions(na, peak)
    assert "frac_peak" not in na


def test_file_benchmark_tiny(tmp_path: Path) -> None:
    """bench/files.py runs end to end at a tiny size and reports every baseline and target."""
    from bench import files as bench_files

    rows = bench_files.run(3000, 1, tmp_path, rss=False)
    assert [r["kind"] for r in rows] == ["las", "laz", "npy32", "npy64"]
    for r in rows:
        assert r["serial_pts"] > 0 and r["pipelined_pts"] > 0 and r["cp_MBs"] > 0
    by = {r["kind"]: r for r in rows}
    assert by["las"]["laspy_pts"] > 0 and by["laz"]["laspy1_pts"] > 0
    assert by["npy32"]["memory_pts"] > 0
    text = bench_files.markdown(rows)
    assert "`.laz` ≥ 1.6× single-threaded laspy" in text and "| las |" in text


def test_field_benchmark_tiny() -> None:
    """bench/field.py runs at a tiny size, reports every figure, and its accuracy columns show
    the float32 correction at the floor (half an ulp) and the former path far above it."""
    from bench import field as bench_field

    row = bench_field.run(3000, 1, degree=3)
    for k in ("former_f32", "correct_f32", "jacobian_f32", "correct_f64", "jacobian_f64",
              "scipy_jacobian_f64"):
        assert row[f"{k}_pts"] > 0
    assert max(row["accuracy_new"]["max_ulp"]) <= 1.0
    assert max(row["accuracy_former"]["max_ulp"][:2]) > 2.0
    text = bench_field.markdown(row)
    assert "jacobian f32 ≥ 30 % of correct f32" in text and "the floor" in text


def test_fit_benchmark_tiny(tmp_path: Path) -> None:
    """bench/fit.py runs its subprocesses at a tiny size and reports both sides and targets."""
    from bench import fit as bench_fit

    s = bench_fit.run(3000, 4000, 3, 1, tmp_path)
    assert s["clinterp_s"] > 0 and s["lstsq_s"] > 0 and s["lstsq_MB"] >= 0
    assert s["coef_rel_diff"] < 1e-9 and s["big_n"] == 4000
    text = bench_fit.markdown(s)
    assert "≤ 1/8 of lstsq's peak memory" in text and "1e7: ≤ 60 s (aim)" in text


def test_dask_benchmark_tiny(tmp_path: Path) -> None:
    """bench/dask.py runs at a tiny size (2 tiles, local clusters of 1 and 2 workers) and
    reports every figure, the array result bitwise equal to the in-memory correction."""
    pytest.importorskip("distributed", reason="bench/dask.py needs clinterp[dask]")
    from bench import dask as bench_dask

    r = bench_dask.run(2, 2000, 1, tmp_path, array_points=30_000)
    for k in ("dask1", "dask2", "local_jobs1", "local_jobs2"):
        assert r[f"{k}_pts"] > 0
    assert r["array_bitwise_equal"] is True and r["array_persist_pts"] > 0
    assert r["empty_task_s"] > 0 and r["task_bytes"] > len(b"PK") and r["result_bytes"] > 0
    text = bench_dask.markdown(r)
    assert "2 workers ≥ 1.6× 1 worker (files)" in text and "| clinterp.dask, 2 one-thread" in text


# ------------------------------------------------- issue 13: the peers' features, tiny runs


@pytest.mark.kernel
def test_bspline_extra_benchmark_tiny() -> None:
    """bench/bspline_extra.py: NURBS curves vs geomdl, periodic vs scipy, at a tiny size."""
    from bench import bspline_extra

    row = bspline_extra.run(200, 2000, 1)
    assert row["nurbs_max_dev_f64"] < 1e-13 and row["periodic_max_dev_f64"] < 1e-13
    assert "geomdl" in bspline_extra.markdown(row)


@pytest.mark.kernel
def test_design_matrix_benchmark_tiny() -> None:
    from bench import design_matrix as bench_dm

    row = bench_dm.run(2000, 1)
    assert row["scipy_pts"] > 0 and row["ratio_f64"] > 0 and row["ratio_f32"] > 0
    assert "| 2e+03 |" in bench_dm.markdown([row]) or "2000" in bench_dm.markdown([row])


@pytest.mark.kernel
def test_grid_benchmark_tiny() -> None:
    from bench import grid as bench_grid

    rows = bench_grid.run(6, 300, 300, 100, 1)
    assert {r["method"] for r in rows} == {"linear", "nearest", "cubic"}
    assert all(r["clinterp_pts"] > 0 and r["scipy_pts"] > 0 and r["ratio"] > 0 for r in rows)
    assert "| cubic | float32 |" in bench_grid.markdown(rows)


@pytest.mark.kernel
def test_nurbs_benchmark_tiny() -> None:
    from bench import nurbs as bench_nurbs

    row = bench_nurbs.run(2000, 200, 1)
    assert row["rational_f64_vs_geomdl"] > 0 and row["dev_f64"] < 1e-13
    assert "geomdl" in bench_nurbs.markdown(row)


@pytest.mark.kernel
def test_piecewise_benchmark_tiny() -> None:
    from bench import piecewise as bench_pw

    rows = bench_pw.piecewise_rows(2000, [3], [10], 1) + bench_pw.rational_rows(200, [2], 1)
    assert {r["kind"] for r in rows} >= {"rational"} and len(rows) == 2
    assert all(r["ratio_f64"] > 0 and r["ratio_f32"] > 0 for r in rows)
    assert "geomdl" in bench_pw.markdown(rows, 1)
