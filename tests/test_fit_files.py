"""``clinterp.io.fit_files``: the distortion fit streamed from point files.

Oracle: :func:`clinterp.fit_distortion` on the same points in memory (read back with
``read_points``, so LAS's scaled integers are compared as stored): the same coefficients to
1e-12 relative and the same stats (counts exactly, sums to rounding, since the blocks differ).
Memory: spies on the readers and on the blocks handed to the fit's engine.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from plyfile import PlyData, PlyElement

import clinterp
import clinterp.distortion
from clinterp import cli
from clinterp.io import fit_files, read_points, write_points
from clinterp.io.npy import NpyReader
from clinterp.io.text import TextReader

N = 1000


@pytest.fixture(scope="module")
def pairs() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(11)
    truth = rng.uniform(cli.DEMO_BOX[0], cli.DEMO_BOX[1], (N, 3))
    measured = cli.synthetic_warp(truth) + rng.normal(0, 0.05, truth.shape)
    bad = rng.choice(N, 30, replace=False)  # outliers for the robust fits
    outliers = truth.copy()
    outliers[bad] += rng.normal(0, 15.0, (30, 3))
    weights = rng.uniform(0.2, 3.0, N)
    weights[::50] = 0.0  # some samples left out
    return {"measured": measured, "truth": truth, "outliers": outliers, "weights": weights}


def _csv(path: Path, xyz: np.ndarray, noise: bool = True) -> None:
    """A csv with a header and, with ``noise``, comment and blank lines among the points (so a
    text reader's chunks do not line up with another file's)."""
    lines = ["x,y,z"]
    for i, (a, b, c) in enumerate(xyz.tolist()):
        if noise and i % 37 == 5:
            lines.append("# a comment")
        if noise and i % 53 == 7:
            lines.append("")
        lines.append(f"{a!r},{b!r},{c!r}")
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def files(pairs: dict[str, np.ndarray], tmp_path_factory: pytest.TempPathFactory
          ) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fitfiles")
    out: dict[str, Path] = {}
    for role in ("measured", "truth", "outliers"):
        xyz = pairs[role]
        for ext in ("npy", "ply", "las", "laz"):
            out[f"{role}.{ext}"] = p = d / f"{role}.{ext}"
            write_points(p, xyz)
        out[f"{role}.csv"] = p = d / f"{role}.csv"
        _csv(p, xyz)
    out["truth.ascii.ply"] = d / "truth.ascii.ply"
    v = np.empty(N, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("i", "u1")])
    v["x"], v["y"], v["z"] = pairs["truth"].T
    v["i"] = np.arange(N) % 256
    PlyData([PlyElement.describe(v, "vertex")], text=True).write(str(out["truth.ascii.ply"]))
    out["measured32.npy"] = d / "measured32.npy"
    np.save(out["measured32.npy"], pairs["measured"].astype(np.float32))
    w = pairs["weights"]
    out["w.npy"] = d / "w.npy"
    np.save(out["w.npy"], w)
    out["w.txt"] = d / "w.txt"
    out["w.txt"].write_text("# weights\n" + "".join(f"{v!r}\n" for v in w.tolist()))
    out["dir"] = d
    return out


def _ref(m: Path, t: Path, degree: Any = 3, weights: np.ndarray | None = None,
         **kw: Any) -> clinterp.DistortionModel:
    """fit_distortion on the points as the io layer reads them."""
    return clinterp.fit_distortion(read_points(m, dtype=np.float64),
                                   read_points(t, dtype=np.float64), degree, weights=weights,
                                   **kw)


def assert_same_stats(a: Any, b: Any) -> None:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, float) or (isinstance(x, tuple) and isinstance(x[0], float)):
            # the condition number comes from the extreme eigenvalues: a little less exact
            rel = 1e-9 if f.name == "condition" else 1e-12
            np.testing.assert_allclose(y, x, rtol=rel, atol=0, err_msg=f.name)
        else:
            assert x == y, (f.name, x, y)


def assert_same_model(got: Any, ref: Any) -> None:
    assert got.basis == ref.basis and got.degree == ref.degree
    np.testing.assert_array_equal(got.box[0], ref.box[0])
    np.testing.assert_array_equal(got.box[1], ref.box[1])
    scale = np.abs(ref.coefficients).max()
    np.testing.assert_allclose(got.coefficients, ref.coefficients, rtol=0, atol=1e-12 * scale)
    assert_same_stats(got.stats, ref.stats)


# --------------------------------------------------------------------------- equal results


@pytest.mark.parametrize("mfmt, tfmt", [("npy", "npy"), ("csv", "npy"), ("ply", "csv"),
                                        ("las", "ply"), ("laz", "las"),
                                        ("npy", "ascii.ply")])
def test_equals_fit_distortion(files: dict[str, Path], mfmt: str, tfmt: str) -> None:
    m, t = files[f"measured.{mfmt}"], files[f"truth.{tfmt}"]
    ref = _ref(m, t)
    assert_same_model(fit_files(m, t, 3), ref)
    assert ref.stats.n_samples == N and not ref.stats.weighted


def test_las_is_compared_as_stored(files: dict[str, Path], pairs: dict[str, np.ndarray]) -> None:
    """LAS holds scaled integers: the fit sees them (not the float64 points written)."""
    stored = read_points(files["measured.las"])
    assert not np.array_equal(stored, pairs["measured"])
    np.testing.assert_allclose(stored, pairs["measured"], rtol=0, atol=1e-4)
    got = fit_files(files["measured.las"], files["truth.npy"], 2)
    assert_same_model(got, clinterp.fit_distortion(stored, pairs["truth"], 2))


def test_float32_file(files: dict[str, Path]) -> None:
    got = fit_files(files["measured32.npy"], files["truth.npy"], 2, margin=0.01)
    ref = _ref(files["measured32.npy"], files["truth.npy"], 2, margin=0.01)
    assert_same_model(got, ref)


@pytest.mark.parametrize("wfile", ["w.npy", "w.txt"])
def test_weights(files: dict[str, Path], pairs: dict[str, np.ndarray], wfile: str) -> None:
    got = fit_files(files["measured.csv"], files["truth.npy"], 3, weights=files[wfile])
    ref = _ref(files["measured.csv"], files["truth.npy"], 3, weights=pairs["weights"])
    assert_same_model(got, ref)
    assert got.stats.weighted
    # and they matter
    plain = fit_files(files["measured.csv"], files["truth.npy"], 3)
    assert not np.allclose(plain.coefficients, got.coefficients, rtol=1e-6, atol=0)


@pytest.mark.parametrize("rule", ["huber", "tukey"])
def test_robust(files: dict[str, Path], rule: str) -> None:
    got = fit_files(files["measured.npy"], files["outliers.csv"], 3, robust=rule, folds=4,
                    chunk=300)
    ref = _ref(files["measured.npy"], files["outliers.csv"], 3, robust=rule, folds=4)
    assert_same_model(got, ref)
    st = got.stats
    # (what the robust fit achieves is test_distortion's business; here: it ran, the same)
    assert st.robust == rule and st.robust_iterations >= 1 and st.robust_scale > 0
    assert st.cv_rms is not None


def test_folds_margin_box_bspline(files: dict[str, Path]) -> None:
    m, t = files["measured.ply"], files["truth.npy"]
    got = fit_files(m, t, 3, folds=5, margin=0.05)
    ref = _ref(m, t, 3, folds=5, margin=0.05)
    assert_same_model(got, ref)
    assert got.stats.folds == 5 and got.stats.cv_rms is not None
    box = (np.array([-300.0, -300.0, 0.0]), np.array([300.0, 300.0, 600.0]))
    assert_same_model(fit_files(m, t, 2, box=box), _ref(m, t, 2, box=box))
    got = fit_files(m, t, 2, basis="bspline", n_knots=(1, 2, 1), folds=3, chunk=128)
    assert_same_model(got, _ref(m, t, 2, basis="bspline", n_knots=(1, 2, 1), folds=3))


def test_degree_auto(files: dict[str, Path], pairs: dict[str, np.ndarray]) -> None:
    d = files["dir"]
    write_points(d / "m300.npy", pairs["measured"][:300])
    _csv(d / "t300.csv", pairs["truth"][:300])
    got = fit_files(d / "m300.npy", d / "t300.csv", "auto", chunk=64)
    ref = _ref(d / "m300.npy", d / "t300.csv", "auto")
    assert_same_model(got, ref)
    assert got.selection is not None and ref.selection is not None
    assert len(got.selection) == len(ref.selection)
    for a, b in zip(got.selection, ref.selection):
        assert (a.degree, a.n_coefficients, a.note) == (b.degree, b.n_coefficients, b.note)
        for name in ("train_rms", "cv_rms", "condition"):
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None) == (y is None)
            if x is not None:
                assert x == pytest.approx(y, rel=1e-9)


def test_chunk_smaller_than_file(files: dict[str, Path]) -> None:
    m, t = files["measured.csv"], files["truth.ascii.ply"]
    one = fit_files(m, t, 3, folds=4)
    for chunk in (100, 7, 999):
        assert_same_model(fit_files(m, t, 3, folds=4, chunk=chunk), one)


# ------------------------------------------------------------------------------ streaming


def _spy_blocks(monkeypatch: pytest.MonkeyPatch) -> list[list[int]]:
    """Record the sizes of the blocks each pass hands to the engine."""
    passes: list[list[int]] = []
    real = clinterp.distortion.fit_source

    def spy(source: Any, n: int, degree: Any, **kw: Any) -> Any:
        def watched() -> Any:
            sizes: list[int] = []
            passes.append(sizes)
            for mb, tb, wb in source():
                assert mb.dtype == tb.dtype == np.float64
                assert len(mb) == len(tb) and (wb is None or len(wb) == len(mb))
                sizes.append(len(mb))
                yield mb, tb, wb
        return real(watched, n, degree, **kw)

    monkeypatch.setattr(clinterp.distortion, "fit_source", spy)
    return passes


def test_blocks_line_up_and_stay_small(files: dict[str, Path], monkeypatch: pytest.MonkeyPatch
                                       ) -> None:
    """Text chunks (comment lines count) and LAZ chunks (compressed chunks) do not line up
    with others: the blocks are re-cut to exactly ``chunk`` pairs."""
    passes = _spy_blocks(monkeypatch)
    for m, t in (("measured.csv", "truth.npy"), ("measured.laz", "truth.csv")):
        passes.clear()
        fit_files(files[m], files[t], 2, chunk=100, weights=files["w.txt"])
        assert len(passes) >= 2
        for sizes in passes:
            assert sizes == [100] * (N // 100), (m, t, sizes)


def test_never_reads_a_file_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A file 40 times the chunk: every read, and every block of the fit, is at most a chunk."""
    n, chunk = 20_000, 500
    rng = np.random.default_rng(3)
    truth = rng.uniform(-1.0, 1.0, (n, 3))
    measured = truth + 0.01 * np.sin(3 * truth) + rng.normal(0, 1e-3, truth.shape)
    np.save(tmp_path / "m.npy", measured)
    _csv(tmp_path / "t.csv", truth, noise=False)
    np.save(tmp_path / "w.npy", np.ones(n))
    seen: list[int] = []
    for cls in (NpyReader, TextReader):
        real = cls.chunks

        def chunks(self: Any, size: int = 1 << 20, _real: Any = real) -> Any:
            for c in _real(self, size):
                seen.append(len(c.xyz))
                yield c
        monkeypatch.setattr(cls, "chunks", chunks)
    loads: list[Any] = []
    real_load = np.load

    def load(*args: Any, **kw: Any) -> Any:
        loads.append(kw.get("mmap_mode"))
        return real_load(*args, **kw)
    monkeypatch.setattr(np, "load", load)
    passes = _spy_blocks(monkeypatch)
    model = fit_files(tmp_path / "m.npy", tmp_path / "t.csv", 2, chunk=chunk, robust="huber",
                      weights=tmp_path / "w.npy")
    assert model.stats.n_samples == n
    assert seen and max(seen) <= chunk
    assert len(passes) >= 4 and all(max(p) <= chunk and sum(p) == n for p in passes)
    assert loads and all(mode == "r" for mode in loads)  # npy files are mapped, never loaded


def test_progress(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    calls: list[tuple[str, int]] = []
    fit_files(files["measured.npy"], files["truth.csv"], 2, chunk=250,
              progress=lambda stage, rows: calls.append((stage, rows)))
    assert calls[0][0] == "scan"
    scan = [r for s, r in calls if s == "scan"]
    assert scan == [250] * 4
    rest = [r for s, r in calls if s != "scan"]
    assert sum(rest) % N == 0 and sum(rest) >= 2 * N
    fit_files(files["measured.npy"], files["truth.csv"], 2, chunk=250, progress=True)
    err = capsys.readouterr().err
    assert "scan (pass 1)" in err and "(pass 2)" in err  # a bar per pass, named by its stage


# --------------------------------------------------------------------------------- errors


def test_mismatched_counts(files: dict[str, Path], tmp_path: Path,
                           pairs: dict[str, np.ndarray]) -> None:
    np.save(tmp_path / "short.npy", pairs["truth"][:-1])
    _csv(tmp_path / "short.csv", pairs["truth"][:-3])
    for m, t, nt in ((files["measured.npy"], tmp_path / "short.npy", N - 1),
                     (files["measured.csv"], tmp_path / "short.csv", N - 3),
                     (tmp_path / "short.csv", files["measured.ply"], N)):
        nm = N if nt != N else N - 3
        with pytest.raises(ValueError, match=rf"measured file '.*{m.name}' has {nm} points but "
                           rf"truth file '.*{t.name}' has {nt}"):
            fit_files(m, t, 2, chunk=100)


def test_nonfinite_rows(files: dict[str, Path], tmp_path: Path,
                        pairs: dict[str, np.ndarray]) -> None:
    bad = pairs["measured"].copy()
    bad[[17, 600]] = np.nan
    _csv(tmp_path / "nan.csv", bad, noise=False)
    with pytest.raises(ValueError, match=r"nan.csv: 2 point\(s\) with NaN or infinite "
                       r"coordinates, the first at row 17 \(line 19\)"):
        fit_files(tmp_path / "nan.csv", files["truth.npy"], 2, chunk=100)
    bad = pairs["truth"].copy()
    bad[901, 2] = np.inf
    np.save(tmp_path / "inf.npy", bad)
    with pytest.raises(ValueError, match=r"inf.npy: 1 point\(s\) with NaN or infinite "
                       r"coordinates, the first at row 901"):
        fit_files(files["measured.npy"], tmp_path / "inf.npy", 2, chunk=100)


def test_bad_weights(files: dict[str, Path], tmp_path: Path) -> None:
    m, t = files["measured.npy"], files["truth.csv"]

    def fails(w: Any, pattern: str) -> None:
        with pytest.raises((ValueError, FileNotFoundError), match=pattern):
            fit_files(m, t, 2, weights=w, chunk=128)

    w = np.ones(N)
    w[333] = -2.5
    (tmp_path / "neg.txt").write_text("".join(f"{v!r}\n" for v in w.tolist()))
    fails(tmp_path / "neg.txt", r"weights file '.*neg.txt': row 333 \(line 334\) has weight "
          r"-2.5; weights must be finite and >= 0")
    w[333] = np.nan
    np.save(tmp_path / "nan.npy", w)
    fails(tmp_path / "nan.npy", r"weights file '.*nan.npy': row 333 has weight nan")
    np.save(tmp_path / "short.npy", np.ones(N - 1))
    fails(tmp_path / "short.npy", rf"weights file '.*short.npy' holds {N - 1} weights but the "
          rf"point files hold {N} points")
    (tmp_path / "long.txt").write_text("1\n" * (N + 2))
    fails(tmp_path / "long.txt", rf"weights file '.*long.txt' holds {N + 2} weights but the "
          rf"point files hold {N} points")
    (tmp_path / "short.txt").write_text("1\n" * 10)
    fails(tmp_path / "short.txt", r"weights file '.*short.txt' holds 10 weights")
    np.save(tmp_path / "zero.npy", np.zeros(N))
    fails(tmp_path / "zero.npy", rf"weights file '.*zero.npy': all {N} weights are zero")
    np.save(tmp_path / "col.npy", np.ones((N, 1)))
    fails(tmp_path / "col.npy", r"weights file '.*col.npy': expected one weight per sample, "
          r"shape \(n,\), got shape \(1000, 1\)")
    (tmp_path / "word.txt").write_text("1\n2\nheavy\n")
    fails(tmp_path / "word.txt", r"weights file '.*word.txt', line 3: cannot read 'heavy' as a "
          r"number")
    fails(tmp_path / "missing.npy", r"weights file '.*missing.npy' does not exist")


def test_bad_files_and_arguments(files: dict[str, Path], tmp_path: Path,
                                 pairs: dict[str, np.ndarray]) -> None:
    m, t = files["measured.npy"], files["truth.npy"]
    np.save(tmp_path / "empty.npy", np.zeros((0, 3)))
    with pytest.raises(ValueError, match=r"measured file '.*empty.npy' holds no points"):
        fit_files(tmp_path / "empty.npy", t)
    flat = pairs["measured"].copy()
    flat[:, 2] = 7.0
    np.save(tmp_path / "flat.npy", flat)
    with pytest.raises(ValueError, match=r"degenerate box: all measured points have z = 7.0"):
        fit_files(tmp_path / "flat.npy", t, 2)
    with pytest.raises(FileNotFoundError, match=r"truth file '.*nope.las' does not exist"):
        fit_files(m, tmp_path / "nope.las")
    with pytest.raises(ValueError, match=r"unknown point-cloud format '.obj'"):
        fit_files(m, tmp_path / "x.obj")
    for kw, err, pattern in (
        (dict(margin=0.1, box=(np.zeros(3), np.ones(3))), ValueError, "either box or margin"),
        (dict(folds=1), ValueError, "folds must be 0"),
        (dict(folds=N + 1), ValueError, rf"folds must be 0 .* in \[2, {N}\]"),
        (dict(robust="cauchy"), ValueError, "robust must be one of"),
        (dict(chunk=0), ValueError, "chunk must be >= 1"),
        (dict(n_knots=2), ValueError, "n_knots is only used with basis='bspline'"),
        (dict(progress="yes"), TypeError, "progress must be a bool or a callable"),
        (dict(degree="best"), ValueError, "degree must be an int, 3 ints or 'auto'"),
    ):
        kw = {"degree": 2, **kw}
        with pytest.raises(err, match=pattern):
            fit_files(m, t, **kw)
    # too few samples: the engine's FitError, as fit_distortion's
    np.save(tmp_path / "m12.npy", pairs["measured"][:12])
    np.save(tmp_path / "t12.npy", pairs["truth"][:12])
    with pytest.raises(clinterp.FitError, match="underdetermined: 12 samples for 64"):
        fit_files(tmp_path / "m12.npy", tmp_path / "t12.npy", 3)


def test_exported() -> None:
    assert clinterp.fit_files is fit_files
    assert "fit_files" in clinterp.__all__ and "fit_files" in clinterp.io.__all__
