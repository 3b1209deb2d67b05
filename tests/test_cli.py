"""The ``clinterp`` command, run for real (``python -m clinterp.cli`` and the console script).

Oracles: the library called in-process on the same files (``fit_distortion``, ``load_model``,
``DistortionModel.correct``, ``clinterp.devices``), the format libraries reading the outputs, and
residuals recomputed here with numpy.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import size
from plyfile import PlyData, PlyElement

import clinterp
from clinterp import cli
from clinterp._calib import fold_of

pytestmark = pytest.mark.kernel  # the commands run the OpenCL kernels (fit: correct() checks)

ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}
ENV.pop("CLINTERP_DEBUG", None)


_OG_RUNS = iter(range(10**9))


def run(*args: str, cwd: Path | None = None, script: bool = False) -> subprocess.CompletedProcess:
    exe = [str(Path(sys.executable).parent / "clinterp")] if script else [
        sys.executable, "-m", "clinterp.cli"]
    env = ENV
    og = os.environ.get("CLINTERP_OCLGRIND_LOG")
    if og:  # under Oclgrind: each command gets its own log (a shared one would be truncated)
        log = Path(f"{og}.cli{next(_OG_RUNS)}")
        env = {**ENV, "OCLGRIND_LOG": str(log)}
    r = subprocess.run([*exe, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                       env=env, timeout=600)
    if og and log.exists():
        text = log.read_text()
        log.unlink()
        assert not text.strip(), f"Oclgrind reported errors in clinterp {args}:\n{text[:4000]}"
    return r


def assert_user_error(r: subprocess.CompletedProcess, pattern: str) -> None:
    """Non-zero exit, one clear line on stderr matching ``pattern``, no traceback."""
    assert r.returncode != 0, r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert re.search(pattern, lines[0]), lines[0]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Calibration files: measured (csv with header) and truth (npy), 400 samples."""
    d = tmp_path_factory.mktemp("cli")
    rng = np.random.default_rng(7)
    truth = rng.uniform(cli.DEMO_BOX[0], cli.DEMO_BOX[1], (400, 3))
    measured = cli.synthetic_warp(truth) + rng.normal(0, 0.05, truth.shape)
    (d / "measured.csv").write_text(
        "x,y,z\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in measured.tolist()))
    np.save(d / "truth.npy", truth)
    return {"dir": d, "measured": d / "measured.csv", "truth": d / "truth.npy"}


@pytest.fixture(scope="module")
def model_file(data: dict[str, Path]) -> Path:
    out = data["dir"] / "model.npz"
    r = run("fit", data["measured"], data["truth"], "-o", out, "--degree", "3", "--folds", "0")
    assert r.returncode == 0, r.stderr
    return out


# ----------------------------------------------------------------------------------- help


@pytest.mark.parametrize("cmd", ["fit", "correct", "devices", "demo", "bench"])
def test_help_for_every_command(cmd: str) -> None:
    r = run(cmd, "--help")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"usage: clinterp {cmd}")
    assert r.stderr == ""


def test_top_level_help_version_and_usage_errors() -> None:
    r = run("--help", script=True)  # the installed console script
    assert r.returncode == 0
    assert all(c in r.stdout for c in ("fit", "correct", "devices", "demo", "bench"))
    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"clinterp {clinterp.__version__}"
    r = run()
    assert r.returncode == 2 and "required: COMMAND" in r.stderr
    r = run("frobnicate")
    assert r.returncode == 2 and "invalid choice: 'frobnicate'" in r.stderr
    r = run("demo", "--points", "-5")
    assert r.returncode == 2 and "expected a positive integer, got '-5'" in r.stderr


# ------------------------------------------------------------------------------------ fit


def test_fit_report_and_model(data: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "m.npz"
    r = run("fit", data["measured"], data["truth"], "-o", out, "--degree", "3", "--folds", "4")
    assert r.returncode == 0, r.stderr
    measured = np.loadtxt(data["measured"], delimiter=",", skiprows=1)
    truth = np.load(data["truth"])
    ref = clinterp.fit_distortion(measured, truth, 3)
    got = clinterp.load_model(out)
    np.testing.assert_allclose(got.coefficients, ref.coefficients, rtol=0, atol=1e-9)
    text = r.stdout
    assert "400 samples" in text and "64 coefficients per axis" in text
    assert f"condition number {ref.stats.condition:.3g}" in text
    # before/after rows: RMS, max and per-axis RMS, recomputed here
    for label, res in (("before", truth - measured), ("after", truth - ref.correct(measured))):
        row = next(ln for ln in text.splitlines() if ln.strip().startswith(label))
        nums = [float(v) for v in row.split(")")[1].split()]
        length = np.linalg.norm(res, axis=1)
        expect = [np.sqrt((length**2).mean()), length.max(), *np.sqrt((res**2).mean(axis=0))]
        np.testing.assert_allclose(nums, expect, rtol=1e-3)
    m = re.search(r"4-fold cross-validated RMS: ([0-9.e+-]+) \(([0-9.]+) x", text)
    assert m, text
    cv = float(m.group(1))
    # the fit's own CV (folds by fold_of, as in fit_distortion), recomputed independently: each
    # fold fitted with the library on the other folds' samples, same box
    assert cv == pytest.approx(clinterp.fit_distortion(measured, truth, 3, folds=4).stats.cv_rms,
                               rel=1e-3)
    fold = fold_of(np.arange(400), 4)
    sq = 0.0
    for j in range(4):
        test, train = fold == j, fold != j
        mm = clinterp.fit_distortion(measured[train], truth[train], 3, box=ref.box)
        sq += ((truth[test] - mm.correct(measured[test])) ** 2).sum()
    assert cv == pytest.approx(np.sqrt(sq / 400), rel=1e-3)
    # the over-fitting warning appears exactly when CV is much worse than training
    ratio = float(m.group(2))
    assert ("over-fits" in r.stderr) == (ratio > cli.OVERFIT_RATIO), r.stderr


def test_fit_warns_about_overfitting(data: dict[str, Path], tmp_path: Path) -> None:
    measured = np.loadtxt(data["measured"], delimiter=",", skiprows=1)[:200]
    truth = np.load(data["truth"])[:200]
    np.save(tmp_path / "m.npy", measured)
    np.save(tmp_path / "t.npy", truth)
    r = run("fit", tmp_path / "m.npy", tmp_path / "t.npy", "-o", tmp_path / "x.npz",
            "--degree", "4")
    assert r.returncode == 0, r.stderr
    assert "over-fits these 200 samples" in r.stderr
    m = re.search(r"--degree (\d) does better \(CV RMS ([0-9.e+-]+) vs ([0-9.e+-]+)", r.stderr)
    assert m, r.stderr
    assert int(m.group(1)) < 4 and float(m.group(2)) < float(m.group(3))
    assert (tmp_path / "x.npz").exists()


def test_fit_plot(data: dict[str, Path], tmp_path: Path) -> None:
    import matplotlib.image as mpimg

    png = tmp_path / "fit.png"
    r = run("fit", data["measured"], data["truth"], "-o", tmp_path / "m.npz", "--degree", "2",
            "--folds", "0", "--plot", png)
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(png)
    assert img.shape[0] >= 800 and img.shape[1] >= 1000
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_missing_optional_packages(data: dict[str, Path], tmp_path: Path) -> None:
    """Without matplotlib / plyfile: one line naming the extra to install, nothing written."""
    fake = tmp_path / "fake"
    for mod in ("matplotlib", "plyfile"):
        (fake / mod).mkdir(parents=True)
        (fake / mod / "__init__.py").write_text(f"raise ImportError('No module named {mod}')\n")
    env = {**ENV, "PYTHONPATH": os.pathsep.join([str(fake), ENV.get("PYTHONPATH", "")])}
    base = [sys.executable, "-m", "clinterp.cli"]
    r = subprocess.run([*base, "fit", data["measured"], data["truth"], "-o", tmp_path / "m.npz",
                        "--plot", tmp_path / "p.png"], capture_output=True, text=True, env=env)
    assert_user_error(r, r"--plot needs matplotlib, which is not installed; install it with "
                         r"`pip install 'clinterp\[plot\]'`")
    (tmp_path / "a.ply").write_bytes(b"ply\n")
    r = subprocess.run([*base, "fit", tmp_path / "a.ply", data["truth"], "-o", tmp_path / "m.npz"],
                       capture_output=True, text=True, env=env)
    assert_user_error(r, r"plyfile is needed for this file format; install it with "
                         r"`pip install 'clinterp\[io\]'`")
    assert not (tmp_path / "m.npz").exists() and not (tmp_path / "p.png").exists()


def test_fit_bspline(data: dict[str, Path], tmp_path: Path) -> None:
    r = run("fit", data["measured"], data["truth"], "-o", tmp_path / "b.npz", "--basis",
            "bspline", "--degree", "2", "--margin", "0.01", "--folds", "0")
    assert r.returncode == 0, r.stderr
    m = clinterp.load_model(tmp_path / "b.npz")
    assert m.basis == "bspline" and m.degree == (2, 2, 2)
    assert "125 coefficients per axis" in r.stdout


def _report_row(text: str, label: str) -> list[float]:
    row = next(ln for ln in text.splitlines() if ln.strip().startswith(label))
    return [float(v) for v in row.split(")")[1].split()]


def test_fit_weights_and_robust(data: dict[str, Path], tmp_path: Path) -> None:
    """--weights (.txt) and --robust huber: the model of fit_distortion with those options, the
    report's numbers from its stats, and the robust line."""
    measured = np.loadtxt(data["measured"], delimiter=",", skiprows=1)
    truth = np.load(data["truth"]).copy()
    truth[::40] += 25.0  # 10 outliers
    np.save(tmp_path / "t.npy", truth)
    w = np.linspace(0.5, 2.0, 400)
    (tmp_path / "w.txt").write_text("".join(f"{v!r}\n" for v in w.tolist()))
    out = tmp_path / "m.npz"
    r = run("fit", data["measured"], tmp_path / "t.npy", "-o", out, "--degree", "2",
            "--weights", tmp_path / "w.txt", "--robust", "huber", "--folds", "0")
    assert r.returncode == 0, r.stderr
    ref = clinterp.fit_distortion(measured, truth, 2, weights=w, robust="huber")
    got = clinterp.load_model(out)
    np.testing.assert_allclose(got.coefficients, ref.coefficients, rtol=0, atol=1e-9)
    st = ref.stats
    assert got.stats.weighted and got.stats.robust == "huber"
    assert st.n_downweighted >= 10 and st.robust_iterations >= 1
    text = r.stdout
    assert f"weights: {tmp_path / 'w.txt'}" in text
    expect = (f"robust (huber): {st.n_downweighted} of 400 samples down-weighted (beyond "
              f"2.5 sigma), scale sigma {st.robust_scale:.4g}, {st.robust_iterations} "
              "reweighted refit")
    assert expect in text, text
    np.testing.assert_allclose(_report_row(text, "after"),
                               [st.rms_after_total, st.max_after_total, *st.rms_after],
                               rtol=1e-3)
    assert "cross-validated" not in text
    # a bad weights file: one line naming it, the row and the value
    (tmp_path / "bad.txt").write_text("1\n" * 7 + "-1\n" + "1\n" * 392)
    assert_user_error(run("fit", data["measured"], data["truth"], "-o", tmp_path / "x.npz",
                          "--weights", tmp_path / "bad.txt"),
                      r"weights file '.*bad.txt': row 7 \(line 8\) has weight -1.0")
    assert_user_error(run("fit", data["measured"], data["truth"], "-o", tmp_path / "x.npz",
                          "--weights", tmp_path / "none.npy"),
                      r"--weights '.*none.npy' does not exist")
    assert not (tmp_path / "x.npz").exists()


def test_fit_degree_auto(data: dict[str, Path], tmp_path: Path) -> None:
    r = run("fit", data["measured"], data["truth"], "-o", tmp_path / "a.npz", "--degree", "auto",
            "--folds", "4", "--progress")
    assert r.returncode == 0, r.stderr
    measured = np.loadtxt(data["measured"], delimiter=",", skiprows=1)
    truth = np.load(data["truth"])
    ref = clinterp.fit_distortion(measured, truth, "auto", folds=4)
    got = clinterp.load_model(tmp_path / "a.npz")
    assert got.degree == ref.degree
    np.testing.assert_allclose(got.coefficients, ref.coefficients, rtol=0, atol=1e-9)
    text = r.stdout
    lines = text.splitlines()
    assert "degree auto: degrees 1..8 by 4-fold cross-validation" in lines[0]
    head = next(i for i, ln in enumerate(lines) if ln.split()[:2] == ["degree", "coefficients"])
    assert lines[head].split() == ["degree", "coefficients", "train", "RMS", "CV", "RMS",
                                   "condition", "note"]
    for row, score in zip(lines[head + 1 : head + 9], ref.selection):
        f = row.split()
        assert int(f[0]) == score.degree and int(f[1]) == score.n_coefficients
        if score.cv_rms is None:
            assert f[2:5] == ["-", "-", "-"] and score.note in row
        else:
            np.testing.assert_allclose([float(v) for v in f[2:5]],
                                       [score.train_rms, score.cv_rms, score.condition],
                                       rtol=2e-3)
        assert row.endswith("<- chosen") == (score.degree == ref.degree[0])
    scored = [s for s in ref.selection if s.cv_rms is not None]
    best = min(scored, key=lambda s: s.cv_rms)
    chosen = lines[head + 9]
    assert chosen.startswith(f"chosen: degree {ref.degree[0]} ")
    if best.degree == ref.degree[0]:
        assert "the best CV RMS" in chosen
    else:
        assert (f"within 5 % of the best ({best.cv_rms:.4g}, degree {best.degree})"
                in chosen), chosen
    assert f"4-fold cross-validated RMS: {ref.stats.cv_rms:.4g}" in text
    assert "over-fits" not in r.stderr
    assert "scan (pass 1)" in r.stderr  # --progress: the bars on stderr
    r = run("fit", data["measured"], data["truth"], "-o", tmp_path / "a.npz", "--degree", "best")
    assert r.returncode == 2 and "expected a positive integer or 'auto', got 'best'" in r.stderr


def test_fit_bad_input(data: dict[str, Path], tmp_path: Path) -> None:
    truth = np.load(data["truth"])
    out = tmp_path / "m.npz"
    np.save(tmp_path / "short.npy", truth[:399])
    assert_user_error(run("fit", data["measured"], tmp_path / "short.npy", "-o", out),
                      r"^clinterp fit: error: measured file '.*measured.csv' has 400 points but "
                      r"truth file '.*short.npy' has 399")
    assert_user_error(run("fit", data["measured"], data["truth"], "-o", out, "--degree", "7"),
                      r"too few samples for degree 7 \(bernstein\): 400 samples, but the model "
                      r"has 512 coefficients per axis")
    assert_user_error(run("fit", tmp_path / "nope.csv", data["truth"], "-o", out),
                      r"MEASURED '.*nope.csv' does not exist")
    bad = truth.copy()
    bad[[5, 9]] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    assert_user_error(run("fit", data["measured"], tmp_path / "nan.npy", "-o", out),
                      r"2 point\(s\) with NaN or infinite coordinates, the first at row 5")
    np.save(tmp_path / "two.npy", truth[:, :2])
    assert_user_error(run("fit", data["measured"], tmp_path / "two.npy", "-o", out),
                      r"expected an \(N, 3\) array of x y z, got shape \(400, 2\)")
    (tmp_path / "pts.obj").write_text("v 1 2 3\n")
    assert_user_error(run("fit", tmp_path / "pts.obj", data["truth"], "-o", out),
                      r"MEASURED .*unknown point-cloud format '.obj'")
    assert_user_error(run("fit", data["measured"], data["truth"], "-o", out, "--folds", "1"),
                      r"--folds must be >= 2")
    assert_user_error(run("fit", data["measured"], data["truth"], "-o", tmp_path / "no" / "m"),
                      r"-o MODEL directory '.*no' does not exist")
    flat = truth.copy()
    flat[:, 2] = 100.0
    np.save(tmp_path / "flat.npy", flat)
    assert_user_error(run("fit", tmp_path / "flat.npy", data["truth"], "-o", out, "--degree",
                          "2"), r"degenerate box")
    tilted = truth.copy()
    tilted[:, 2] = tilted[:, 0] + 300.0  # a tilted plane: the box is 3-D, the samples are not
    np.save(tmp_path / "tilted.npy", tilted)
    r = run("fit", tmp_path / "tilted.npy", data["truth"], "-o", out, "--degree", "2")
    assert_user_error(r, r"^clinterp fit: error: .*(rank|determine)")
    assert not out.exists()


# -------------------------------------------------------------------------------- correct


def _ply_with_colors(path: Path, xyz: np.ndarray) -> None:
    v = np.empty(len(xyz), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("red", "u1"),
                                  ("quality", "f4")])
    v["x"], v["y"], v["z"] = xyz.T
    v["red"] = np.arange(len(xyz)) % 256
    v["quality"] = np.linspace(0, 1, len(xyz))
    PlyData([PlyElement.describe(v, "vertex")]).write(str(path))


def test_correct_ply_and_formats(model_file: Path, tmp_path: Path) -> None:
    n = size(3000, 50)
    rng = np.random.default_rng(3)
    xyz = cli.synthetic_warp(rng.uniform(cli.DEMO_BOX[0], cli.DEMO_BOX[1], (n, 3)))
    xyz[0] = cli.DEMO_BOX[1] + 50.0  # one point outside the box
    src = tmp_path / "scan.ply"
    _ply_with_colors(src, xyz)
    r = run("correct", "-m", model_file, src, tmp_path / "out.ply", "--chunk", size(700, 16))
    assert r.returncode == 0, r.stderr
    model = clinterp.load_model(model_file)
    expect = model.correct(xyz)
    after = PlyData.read(str(tmp_path / "out.ply"))["vertex"].data
    np.testing.assert_array_equal(np.stack([after["x"], after["y"], after["z"]], 1), expect)
    np.testing.assert_array_equal(after["red"], np.arange(n) % 256)
    assert f"corrected {n:,} points" in r.stdout
    lo, hi = model.box
    n_out = int(((xyz < lo) | (xyz > hi)).any(axis=1).sum())  # closed box
    assert n_out >= 1
    assert f"outside the model's box: {n_out:,} (" in r.stdout
    assert re.search(r"[0-9.]+ Mpoints/s end to end", r.stdout)
    # another format, chosen by OUTPUT's extension
    r = run("correct", "-m", model_file, src, tmp_path / "out.csv")
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1),
                                  expect)
    # --outside nan
    r = run("correct", "-m", model_file, src, tmp_path / "nan.npy", "--outside", "nan")
    got = np.load(tmp_path / "nan.npy")
    out = ((xyz < lo) | (xyz > hi)).any(axis=1)
    assert np.isnan(got[out]).all() and np.isfinite(got[~out]).all()


def test_correct_in_place_and_same_file(model_file: Path, tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    xyz = cli.synthetic_warp(rng.uniform([-100, -100, 200], [100, 100, 400], (200, 3)))
    f = tmp_path / "a.npy"
    np.save(f, xyz)
    assert_user_error(run("correct", "-m", model_file, f, f),
                      r"is the input file; pass --in-place to replace it$")
    assert_user_error(run("correct", "-m", model_file, f),
                      r"OUTPUT is required \(or pass --in-place")
    np.testing.assert_array_equal(np.load(f), xyz)
    r = run("correct", "-m", model_file, f, "--in-place")
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(np.load(f), clinterp.load_model(model_file).correct(xyz))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npy"]


def test_interrupted_correct_leaves_nothing(model_file: Path, tmp_path: Path) -> None:
    """SIGINT in the middle of a run: status 130, one line, no OUTPUT, no temporary file."""
    import signal
    import time

    src = tmp_path / "big.npy"
    np.save(src, np.random.default_rng(6).uniform([-200, -200, 100], [200, 200, 500],
                                                   (size(2_000_000, 20_000), 3)))
    out = tmp_path / "out.npy"
    proc = subprocess.Popen([sys.executable, "-m", "clinterp.cli", "correct", "-m", model_file,
                             src, out, "--chunk", "2000"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".out.npy.*.part.npy")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the temporary output never appeared"
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    outs, err = proc.communicate(timeout=60)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert proc.returncode == 130, (proc.returncode, outs, err, left)
    assert err.strip() == "clinterp correct: interrupted"
    assert left == ["big.npy"]


def test_correct_bad_input(model_file: Path, tmp_path: Path) -> None:
    xyz = np.random.default_rng(5).uniform([-100, -100, 200], [100, 100, 400], (30, 3))
    src = tmp_path / "a.csv"
    src.write_text("".join(f"{a},{b},{c}\n" for a, b, c in xyz.tolist()))
    out = tmp_path / "out.ply"
    assert_user_error(run("correct", "-m", tmp_path / "none.npz", src, out),
                      r"model file .*none.npz does not exist")
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 truncated")
    assert_user_error(run("correct", "-m", tmp_path / "bad.npz", src, out),
                      r"cannot load model .*bad.npz")
    assert_user_error(run("correct", "-m", model_file, tmp_path / "missing.ply", out),
                      r"input '.*missing.ply' does not exist")
    assert_user_error(run("correct", "-m", model_file, src, tmp_path / "out.vtk"),
                      r"output .*unknown point-cloud format '.vtk'")
    (tmp_path / "ragged.csv").write_text("1,2,3\n4,5,6\n7,8\n")
    assert_user_error(run("correct", "-m", model_file, tmp_path / "ragged.csv", out),
                      r"line 3 has 2 columns, expected 3")
    (tmp_path / "inf.txt").write_text("1 2 3\n4 inf 6\nnan 1 1\n")
    assert_user_error(run("correct", "-m", model_file, tmp_path / "inf.txt", out),
                      r"2 point\(s\) with NaN or infinite coordinates, the first at row 1 "
                      r"\(line 2\)")
    far = tmp_path / "far.npy"
    np.save(far, np.vstack([xyz, [[1e4, 0, 0]]]))
    assert_user_error(run("correct", "-m", model_file, far, out, "--outside", "raise"),
                      r"1 point\(s\) .* outside the model's box, the first at row 30")
    assert_user_error(run("correct", "-m", model_file, src, out, "--device", "no-such-dev"),
                      r"no OpenCL device matches 'no-such-dev'")
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if ".part" in p.name]


# ----------------------------------------------------------------- devices, demo, bench


def test_devices() -> None:
    r = run("devices")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    devs = [str(d) for d in clinterp.devices()]
    assert lines[:len(devs)] == devs
    assert lines[len(devs)].startswith("default: ")
    # then the layout of every kernel family on the default device
    table = "\n".join(lines[len(devs) + 1:])
    assert "kernel layouts on" in table and "tensor_bernstein" in table
    assert r.stderr == ""


def test_demo_small() -> None:
    r = run("demo", "--points", size(30000, 300), "--degree", "3", "--samples", "500")
    assert r.returncode == 0, r.stderr
    text = r.stdout
    assert re.search(r"corrected 30,000|corrected 300 ", text)
    assert re.search(r"[0-9.]+ Mpoints/s \([0-9.e+]+ points/s\)", text)
    before = float(re.search(r"before \(measured\)\s+([0-9.]+)", text).group(1))
    after = float(re.search(r"after \(corrected\)\s+([0-9.]+)", text).group(1))
    floor = float(re.search(r"noise floor\s+([0-9.]+)", text).group(1))
    assert before > 1.0 and after < before / 10 and after >= floor * 0.8


def test_bench_forwarding_and_missing(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                      capsys: pytest.CaptureFixture) -> None:
    r = run("bench", "--list")
    assert r.returncode == 0, r.stderr
    assert "tensor5" in r.stdout
    monkeypatch.setattr(cli, "_bench_path", lambda: tmp_path / "bench" / "run.py")
    assert cli.main(["bench", "--list"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "the benchmark suite is not available in this installation" in err[0]


# ------------------------------------------------------- hardening: outputs, links, FIFOs


def _bytes(*paths: Path) -> list[bytes]:
    return [p.read_bytes() for p in paths]


def test_fit_refuses_to_overwrite_an_input(data: dict[str, Path], tmp_path: Path) -> None:
    """`fit ... -o MEASURED` (or TRUTH, or --weights, also through a link or a hard link)
    is refused before any work, every input unchanged; so is --plot equal to -o."""
    meas, tru = tmp_path / "meas.csv", tmp_path / "tru.npy"
    meas.write_bytes(data["measured"].read_bytes())
    tru.write_bytes(data["truth"].read_bytes())
    w = tmp_path / "w.txt"
    w.write_text("1\n" * 400)
    (tmp_path / "to_truth.npy").symlink_to(tru)
    os.link(meas, tmp_path / "hard.csv")
    before = _bytes(meas, tru, w)
    for out, what in [(meas, "MEASURED"), (tru, "TRUTH"), (tmp_path / "to_truth.npy", "TRUTH"),
                      (tmp_path / "hard.csv", "MEASURED"), (w, "--weights")]:
        r = run("fit", meas, tru, "-o", out, "--degree", "2", "--weights", w)
        assert_user_error(r, rf"^clinterp fit: error: -o MODEL '.*{out.name}' is the {what} "
                             r"input '.*': writing it would destroy an input")
        assert r.stdout == ""
    assert _bytes(meas, tru, w) == before
    r = run("fit", meas, tru, "-o", tmp_path / "m.npz", "--plot", tmp_path / "m.npz")
    assert_user_error(r, r"--plot '.*m.npz' and -o MODEL '.*m.npz' are the same file")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "hard.csv", "meas.csv", "to_truth.npy", "tru.npy", "w.txt"]


def test_correct_refuses_to_overwrite_the_model(model_file: Path, tmp_path: Path) -> None:
    """The model is an input of `correct`: no OUTPUT, --in-place file or -O DIR/NAME may be it."""
    m = tmp_path / "cal.npy"  # a model saved under a point-cloud name
    m.write_bytes(model_file.read_bytes())
    pts = tmp_path / "in.npy"
    np.save(pts, np.random.default_rng(3).uniform([-100, -100, 200], [100, 100, 400], (50, 3)))
    before = _bytes(m, pts)
    assert_user_error(run("correct", "-m", m, pts, m),
                      r"^clinterp correct: error: OUTPUT '.*cal.npy' is the -m MODEL "
                      r"'.*cal.npy': writing it would destroy an input")
    assert_user_error(run("correct", "-m", m, m, "--in-place"), r"OUTPUT '.*cal.npy' is the")
    sub = tmp_path / "d"
    sub.mkdir()
    (sub / "in.npy").symlink_to(m)  # -O d writes d/in.npy: the model, through a link
    assert_user_error(run("correct", "-m", sub / "in.npy", pts, "-O", sub),
                      r"output '.*d/in.npy' is the -m MODEL")
    assert_user_error(run("correct", "-m", m, pts, m, "--in-place"),
                      r"output '.*cal.npy' is the -m MODEL")
    assert _bytes(m, pts) == before
    assert not [p for p in tmp_path.rglob("*") if ".part" in p.name]


def test_in_place_on_a_link_corrects_its_target(model_file: Path, tmp_path: Path) -> None:
    """--in-place on a symbolic link (and an OUTPUT or -o MODEL that is one) writes the file
    the link points to; the link stays a link; the target keeps its permission bits."""
    model = clinterp.load_model(model_file)
    xyz = np.random.default_rng(8).uniform([-100, -100, 200], [100, 100, 400], (300, 3))
    real = tmp_path / "store"
    real.mkdir()
    target = real / "pts.npy"
    np.save(target, xyz)
    target.chmod(0o640)
    link = tmp_path / "pts.npy"
    link.symlink_to(os.path.relpath(target, tmp_path))
    r = run("correct", "-m", model_file, link, "--in-place")
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and os.readlink(link) == os.path.relpath(target, tmp_path)
    np.testing.assert_array_equal(np.load(target), model.correct(xyz))
    assert target.stat().st_mode & 0o777 == 0o640
    # an OUTPUT that is a link (to a file there or not yet there) is written through
    out_target = real / "out.npy"
    (tmp_path / "out.npy").symlink_to(out_target)
    r = run("correct", "-m", model_file, tmp_path / "pts.npy", tmp_path / "out.npy")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out.npy").is_symlink()
    np.testing.assert_array_equal(np.load(out_target), model.correct(model.correct(xyz)))
    # -o MODEL through a link
    (tmp_path / "m.npz").symlink_to(real / "m.npz")
    np.save(tmp_path / "tru.npy", xyz + 0.5)
    r = run("fit", target, tmp_path / "tru.npy", "-o", tmp_path / "m.npz", "--degree", "1",
            "--folds", "0")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "m.npz").is_symlink()
    assert clinterp.load_model(real / "m.npz").degree == (1, 1, 1)
    assert sorted(p.name for p in real.iterdir()) == ["m.npz", "out.npy", "pts.npy"]


@pytest.mark.parametrize("role", ["model", "input"])
def test_fifo_is_refused_at_once(model_file: Path, tmp_path: Path, role: str) -> None:
    """A FIFO as -m MODEL or as the INPUT would block forever in open(): refused at once."""
    fifo = tmp_path / ("f.npz" if role == "model" else "f.npy")
    os.mkfifo(fifo)
    pts = tmp_path / "in.npy"
    np.save(pts, np.zeros((4, 3)))
    args = (["-m", fifo, pts, tmp_path / "o.npy"] if role == "model"
            else ["-m", model_file, fifo, tmp_path / "o.npy"])
    r = run("correct", *args)  # run() has a timeout: a hang fails the test
    assert_user_error(r, r"cannot load model .*f\.npz: not a regular file \(a FIFO\)"
                      if role == "model" else r"input '.*f\.npy' is not a regular file")
    assert not (tmp_path / "o.npy").exists()


@pytest.mark.parametrize(("message", "cli_text"), [
    ("output 'a.npy' is the input file; pass in_place=True to replace it",
     "output 'a.npy' is the input file; pass --in-place to replace it"),
    ("... offset 0.0 (that holds [-1, 1]); pass new_offset=True to give the output a new offset",
     "... offset 0.0 (that holds [-1, 1]); pass --new-offset to give the output a new offset"),
    ("use outside='clamp', outside='extrapolate' or outside=\"raise\", or write a float format",
     "use --outside clamp, --outside extrapolate or --outside raise, or write a float format"),
    ("has normals but no correct_normals() method; pass normals=False to copy them",
     "has normals but no correct_normals() method; pass --keep-normals to copy them"),
    ("correct(return_outside=True) counts them", "correct(return_outside=True) counts them"),
])
def test_cli_spelling(message: str, cli_text: str) -> None:
    assert cli.cli_spelling(message) == cli_text


def test_cli_errors_name_options_not_parameters(model_file: Path, tmp_path: Path) -> None:
    """Errors raised by the library name its parameters; the command shows its own options,
    in the one-file mode and in the many-files summary."""
    f = tmp_path / "a.npy"
    np.save(f, np.random.default_rng(2).uniform([-100, -100, 200], [100, 100, 400], (20, 3)))
    r = run("correct", "-m", model_file, f, tmp_path / "o.las", "--outside", "nan")
    assert_user_error(r, r"use --outside clamp, --outside extrapolate or --outside raise")
    assert "outside='" not in r.stderr
    far = tmp_path / "far.npy"
    np.save(far, [[1e4, 0, 0]])
    r = run("correct", "-m", model_file, f, far, "-O", tmp_path / "o", "--outside", "raise",
            "--serial", "-j", "1")
    assert r.returncode == 1
    failed = [line for line in r.stdout.splitlines() if line.startswith("FAILED")]
    assert len(failed) == 1 and "far.npy" in failed[0], r.stdout
    assert failed[0].endswith("outside the model's box, the first at row 0 (--outside raise)")
    assert "outside='" not in failed[0]
