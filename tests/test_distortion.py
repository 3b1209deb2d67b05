"""3-D distortion correction: fitting a known warp, statistics, correction, model files.

Oracles: a smooth EM-tracker-like warp that is itself a polynomial of degree <= 5 per axis of the
measured coordinates (so the fit must reproduce it), dense design matrices built here from the
explicit binomial Bernstein formula and scipy's BSpline.design_matrix, statistics recomputed
directly with numpy, and noise statistics against their expected values.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.interpolate as si
from conftest import size

import clinterp
from clinterp.distortion import (
    DistortionModel,
    FitStats,
    fit_distortion,
    load_model,
    scale_to_box,
)
from clinterp.errors import FitError, ModelFileError, OutsideDomainError

LO = np.array([-250.0, -250.0, 50.0])
HI = np.array([250.0, 250.0, 550.0])


def warp(q: np.ndarray) -> np.ndarray:
    """Truth as a function of the measured point: identity plus a smooth polynomial field (mm)
    of degree <= 5 in each coordinate, like the field distortion of an EM tracker."""
    s = (q - (LO + HI) / 2) / ((HI - LO) / 2)
    x, y, z = s[..., 0], s[..., 1], s[..., 2]
    d = np.stack([
        1.5 * x * y + 0.8 * z**2 - 0.4 * x**3 * z**2 + 0.3,
        -1.2 * x**2 + 0.6 * y * z**3 + 0.2 * x**5,
        2.0 * z**2 * x + 0.5 * x * y * z - 0.3 * y**4 * z - 0.7,
    ], axis=-1)
    return q + d


def sample(rng: np.random.Generator, n: int, lo=LO, hi=HI) -> np.ndarray:
    return lo + (hi - lo) * rng.uniform(size=(n, 3))


def bern_dense(deg: int, u: np.ndarray) -> np.ndarray:
    u = np.asarray(u, dtype=np.float64)[..., None]
    i = np.arange(deg + 1)
    binom = np.array([math.comb(deg, j) for j in i], dtype=np.float64)
    return binom * (1 - u) ** (deg - i) * u**i


def row_kron(mats):
    out = mats[0]
    for m in mats[1:]:
        out = np.einsum("si,sj->sij", out, m).reshape(out.shape[0], -1)
    return out


def dense_design(model: DistortionModel, q: np.ndarray) -> np.ndarray:
    """The model's design matrix at q, built independently."""
    if model.basis == "bernstein":
        u = (q - model.box[0]) / (model.box[1] - model.box[0])
        return row_kron([bern_dense(model.degree[a], u[:, a]) for a in range(3)])
    return row_kron([si.BSpline.design_matrix(q[:, a], model.knots[a], model.degree[a],
                                              extrapolate=True).toarray() for a in range(3)])


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(7)
    m = sample(rng, 3000)
    return m, warp(m)


@pytest.fixture(scope="module", params=["bernstein", "bspline"])
def model(request, data):
    m, t = data
    kw = {"n_knots": 1} if request.param == "bspline" else {}
    return fit_distortion(m, t, 5, basis=request.param, **kw)


# --------------------------------------------------------------------------------------------
# scale_to_box
# --------------------------------------------------------------------------------------------


def test_scale_to_box_maps_box_to_unit_cube():
    pts = np.array([LO, HI, (LO + HI) / 2, LO + np.array([50.0, 100.0, 250.0])])
    u = scale_to_box(pts, LO, HI)
    assert np.allclose(u, [[0, 0, 0], [1, 1, 1], [0.5, 0.5, 0.5], [0.1, 0.2, 0.5]],
                       rtol=0, atol=1e-15)
    assert scale_to_box(pts.astype(np.float32), LO, HI).dtype == np.float32
    assert np.allclose(scale_to_box([2.0, 3.0], 1.0, 5.0), [0.25, 0.5])


@pytest.mark.parametrize(
    "args,match",
    [
        ((np.zeros((4, 3)), [0, 0, 0], [1, 0, 1]), r"degenerate box on axis 1: need lo < hi"),
        ((np.zeros((4, 3)), [0, 0], [1, 1]), r"lo must be a scalar or have shape \(3,\)"),
        ((np.zeros((4, 3)), [0, 0, 0], [[1, 1, 1]]), r"hi must have 0 or 1 dimension"),
        ((np.full((4, 3), np.nan), 0, 1), r"x must be finite"),
        ((np.zeros((4, 3)), [0, np.nan, 0], 1), r"lo must be finite"),
    ],
)
def test_scale_to_box_bad_arguments(args, match):
    with pytest.raises(ValueError, match=match):
        scale_to_box(*args)


# --------------------------------------------------------------------------------------------
# fitting a known warp
# --------------------------------------------------------------------------------------------


@pytest.mark.kernel
def test_recovers_polynomial_distortion(model, backend):
    rng = np.random.default_rng(11)
    q = sample(rng, size(2000))
    got = model.correct(q, backend=backend)
    assert got.shape == q.shape and got.dtype == np.float64
    assert np.max(np.abs(got - warp(q))) < 1e-9
    assert model.stats.max_after_total < 1e-9
    # batch shape is kept
    q3 = q[:12].reshape(3, 4, 3)
    assert np.array_equal(model(q3, backend=backend).reshape(12, 3),
                          model.correct(q[:12], backend=backend))


def test_model_contents(model, data):
    m, _ = data
    assert np.array_equal(model.box[0], m.min(axis=0))
    assert np.array_equal(model.box[1], m.max(axis=0))
    assert model.degree == (5, 5, 5)
    if model.basis == "bernstein":
        assert model.knots is None and model.coefficients.shape == (6, 6, 6, 3)
    else:
        assert model.coefficients.shape == (7, 7, 7, 3)
        for a in range(3):
            t = model.knots[a]
            lo, hi = model.box[0][a], model.box[1][a]
            assert np.allclose(t, np.r_[[lo] * 6, (lo + hi) / 2, [hi] * 6], rtol=0, atol=1e-12)
    assert not model.coefficients.flags.writeable


def test_correction_is_the_tensor_polynomial_on_the_stored_box(model):
    """ERRATA 7: the stored box scales the points; c is the tensor coefficient array."""
    q = sample(np.random.default_rng(3), 200, LO - 20, HI + 20)  # some outside: extrapolated
    a = dense_design(model, q)
    expect = q + a @ model.coefficients.reshape(-1, 3)  # x + D(x)
    assert np.max(np.abs(model.correct(q, backend="numpy") - expect)) < 1e-9
    assert np.max(np.abs(model.displacement(q, backend="numpy") - (expect - q))) < 1e-9


def test_lower_degree_per_axis(data):
    m, _ = data
    rng = np.random.default_rng(5)

    def f(q):  # degree (3, 1, 2)
        return np.c_[q[:, 0] ** 3 * 1e-5 + q[:, 1], q[:, 2] ** 2 * 1e-3 * q[:, 1] * 1e-2,
                     q[:, 0] * q[:, 1] * q[:, 2] * 1e-4]

    mod = fit_distortion(m, f(m), (3, 1, 2))
    assert mod.coefficients.shape == (4, 2, 3, 3) and mod.stats.n_coefficients == 24
    q = sample(rng, 300)
    assert np.max(np.abs(mod.correct(q, backend="numpy") - f(q))) < 1e-9
    # one degree short on x: the cubic term is not representable any more
    short = fit_distortion(m, f(m), (2, 1, 2))
    assert short.stats.rms_after[0] > 1e-3


def test_noise_statistics_are_consistent_with_the_noise():
    rng = np.random.default_rng(2026)
    n, sigma, deg = 5000, 0.05, 4
    m = sample(rng, n)
    noise = rng.normal(scale=sigma, size=(n, 3))
    mod = fit_distortion(m, warp(m) + noise, deg)
    p = (deg + 1) ** 3
    # residual variance of least squares: sigma^2 (n - p) / n per axis (chi-square, n-p dof);
    # the RMS estimate has relative std ~ 1 / sqrt(2 (n - p)) ~ 1 %: allow 5 %
    expect = sigma * math.sqrt((n - p) / n)
    assert np.allclose(mod.stats.rms_after, expect, rtol=0.05)
    assert mod.stats.rms_after_total == pytest.approx(expect * math.sqrt(3), rel=0.05)
    # the model's error against the noiseless truth at new points: ~ sigma sqrt(p / n)
    q = sample(rng, 4000)
    err = mod.correct(q, backend="numpy") - warp(q)
    rms = float(np.sqrt(np.mean(err**2)))
    assert 0.5 * sigma * math.sqrt(p / n) < rms < 2.5 * sigma * math.sqrt(p / n)
    # before: the distortion itself plus the noise
    direct = np.sqrt(np.mean((warp(m) + noise - m) ** 2, axis=0))
    assert np.allclose(mod.stats.rms_before, direct, rtol=1e-12)


def test_fit_stats_match_a_direct_computation():
    rng = np.random.default_rng(9)
    m = sample(rng, 1500)
    t = warp(m) + rng.normal(scale=0.2, size=m.shape)
    mod = fit_distortion(m, t, 3, margin=0.05)
    st = mod.stats
    r_before = t - m
    r_after = t - mod.correct(m, backend="numpy")
    assert (st.n_samples, st.n_coefficients, st.rank) == (1500, 64, 64)
    assert np.allclose(st.rms_before, np.sqrt((r_before**2).mean(axis=0)), rtol=1e-12)
    assert np.allclose(st.max_before, np.abs(r_before).max(axis=0), rtol=1e-12)
    assert st.rms_before_total == pytest.approx(
        np.sqrt((np.linalg.norm(r_before, axis=1) ** 2).mean()), rel=1e-12)
    assert st.max_before_total == pytest.approx(np.linalg.norm(r_before, axis=1).max(), rel=1e-12)
    assert np.allclose(st.rms_after, np.sqrt((r_after**2).mean(axis=0)), rtol=1e-9)
    assert np.allclose(st.max_after, np.abs(r_after).max(axis=0), rtol=1e-9)
    assert st.rms_after_total == pytest.approx(
        np.sqrt((np.linalg.norm(r_after, axis=1) ** 2).mean()), rel=1e-9)
    assert st.max_after_total == pytest.approx(np.linalg.norm(r_after, axis=1).max(), rel=1e-9)
    # condition number of the column-scaled design, computed independently
    a = dense_design(mod, m)
    assert st.condition == pytest.approx(np.linalg.cond(a / np.linalg.norm(a, axis=0)), rel=1e-6)
    # the margin grew the box by 5 % of its extent on each side
    ext = m.max(axis=0) - m.min(axis=0)
    assert np.allclose(mod.box[0], m.min(axis=0) - 0.05 * ext)
    assert np.allclose(mod.box[1], m.max(axis=0) + 0.05 * ext)
    # and the fitted coefficients are the dense least-squares solution
    ref, *_ = np.linalg.lstsq(a, t - m, rcond=None)  # the displacement
    assert np.allclose(mod.coefficients.reshape(-1, 3), ref, rtol=0, atol=1e-8)


def test_explicit_box_is_used_and_stored(data):
    m, t = data
    mod = fit_distortion(m, t, 5, box=(LO - 10, HI + 10))
    assert np.array_equal(mod.box[0], LO - 10) and np.array_equal(mod.box[1], HI + 10)
    q = sample(np.random.default_rng(1), 100)
    assert np.max(np.abs(mod.correct(q, backend="numpy") - warp(q))) < 1e-9


# --------------------------------------------------------------------------------------------
# outside the box, float32
# --------------------------------------------------------------------------------------------


@pytest.mark.kernel
def test_outside_modes(model, backend):
    lo, hi = model.box
    inside = sample(np.random.default_rng(4), 10, lo, hi)
    out = np.array([lo - np.array([5.0, 0, 0]), hi + np.array([0, 0, 7.0])])
    q = np.r_[inside[:4], out[:1], inside[4:], out[1:]]
    is_out = np.zeros(len(q), bool)
    is_out[[4, len(q) - 1]] = True
    ext, n_out = model.correct(q, return_outside=True, backend=backend)
    assert n_out == 2
    assert np.max(np.abs(ext - warp(q))) < 1e-9  # the polynomial continues outside
    nan = model.correct(q, outside="nan", backend=backend)
    assert np.isnan(nan[is_out]).all() and np.array_equal(nan[~is_out], ext[~is_out])
    # clamp holds the displacement at the nearest point of the box: x + D(clip(x))
    clamp = model.correct(q, outside="clamp", backend=backend)
    qc = np.clip(q, lo, hi)
    assert np.allclose(clamp, q + (model.correct(qc, backend=backend) - qc), rtol=0, atol=1e-9)
    assert np.array_equal(clamp[~is_out], ext[~is_out])
    # clamp_rule="point" (format 1): the corrected position of the clamped point
    pm = DistortionModel(model.basis, model.degree, model.box, model.coefficients,
                         model.knots, clamp_rule="point")
    assert np.allclose(pm.correct(q, outside="clamp", backend=backend),
                       model.correct(qc, backend=backend), rtol=0, atol=1e-9)
    with pytest.raises(OutsideDomainError, match=r"2 of 12 points are outside") as ei:
        model.correct(q, outside="raise", backend=backend)
    assert ei.value.count == 2 and ei.value.first_index == 4
    _, n_in = model.correct(inside, outside="raise", return_outside=True, backend=backend)
    assert n_in == 0


def _utm_case(offset: float, size_m: float, basis: str, seed: int = 0):
    """A model fitted on a box of extent ~size_m at a UTM-like offset (y = 1.04 offset; at
    offset 0 the box straddles the origin), with a smooth displacement of ~1e-3 size_m."""
    rng = np.random.default_rng(seed)
    ext = size_m * np.array([1.0, 0.8, 0.2])
    lo = offset * np.array([1.0, 1.04, 0.0]) - ext * np.array([0.5, 0.3, 0.6])
    m = lo + ext * rng.uniform(size=(1500, 3))
    s = 2 * (m - lo) / ext - 1
    x, y, z = s.T
    d = 1e-3 * size_m * np.stack([1.5 * x * y + 0.8 * z**2 - 0.4 * x**3 + 0.3,
                                  -1.2 * x**2 + 0.6 * y * z - 0.7 * y**3,
                                  2.0 * z * x + 0.5 * x * y * z - 0.3 * y**2], axis=-1)
    kw = {"basis": "bspline", "n_knots": 1} if basis == "bspline" else {}
    model = fit_distortion(m, m + d, 3, **kw)
    q = lo + ext * rng.uniform(-0.05, 1.05, size=(size(20000), 3))
    return model, q.astype(np.float32)


@pytest.mark.kernel
@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
@pytest.mark.parametrize("size_m", [1.0, 30.0, 1000.0], ids=["1m", "30m", "1km"])
@pytest.mark.parametrize("offset", [0.0, 5e5, 5e6], ids=["0", "5e5", "5e6"])
def test_float32_exact_at_any_offset(offset, size_m, basis, backend):
    """Issue 9: float32 in -> float32 out within an ulp of the float64 correction."""
    from _tol import assert_float32_correction

    model, q32 = _utm_case(offset, size_m, basis)
    got = model.correct(q32, backend=backend)
    c64 = model.correct(q32.astype(np.float64), backend="numpy")
    max_d = float(np.abs(c64 - q32.astype(np.float64)).max())
    assert_float32_correction(got, c64, max_d)
    # not vacuous: the former kernel evaluation (the corrected position as one float32
    # polynomial, coefficients of size |x|) misses the target by far at large offsets
    if offset >= 5e5 and basis == "bernstein" and backend == "opencl":
        absolute = model.coefficients.copy()
        lo, hi = model.box
        for a in range(3):
            g = lo[a] + (hi[a] - lo[a]) * np.arange(4) / 3
            shape = [1, 1, 1]
            shape[a] = 4
            absolute[..., a] += g.reshape(shape)
        old = clinterp.TensorBernstein(absolute.astype(np.float32), lo, hi)(q32,
                                                                            backend=backend)
        with pytest.raises(AssertionError, match="miss the float32 target"):
            assert_float32_correction(old, c64, max_d)


@pytest.mark.kernel
def test_float32_issue_example_utm_degree5(backend):
    """The issue's case: degree 5 on a 500 x 500 x 50 m box at x ~ 5e5, y ~ 5.2e6."""
    from _tol import assert_float32_correction

    rng = np.random.default_rng(95)
    lo = np.array([5.0e5, 5.2e6, 20.0])
    ext = np.array([500.0, 500.0, 50.0])
    m = lo + ext * rng.uniform(size=(4000, 3))
    s = 2 * (m - lo) / ext - 1
    d = 0.05 * np.stack([s[:, 0] * s[:, 1], s[:, 2] ** 2 - s[:, 0] ** 3, s[:, 1] * s[:, 2]], -1)
    model = fit_distortion(m, m + d + rng.normal(scale=1e-3, size=m.shape), 5)
    q = (lo + ext * rng.uniform(size=(size(200000), 3))).astype(np.float32)
    got = model.correct(q, backend=backend)
    c64 = model.correct(q.astype(np.float64), backend="numpy")
    assert_float32_correction(got, c64, float(np.abs(c64 - q).max()))
    # per axis at most one ulp: 1/32 m at x ~ 5e5, 1/2 m at y ~ 5.2e6 (the floor), not metres
    dev = np.abs(got.astype(np.float64) - c64).max(axis=0)
    assert (dev <= np.spacing(np.abs(c64).max(axis=0).astype(np.float32))).all(), dev


@pytest.mark.kernel
def test_constant_absolute_model_at_5e5(backend):
    """The issue's other example: every coefficient 5e5 (format-1 meaning) came back 0.34 m
    off in float32; converted to a displacement it is exact."""
    from _tol import assert_float32_correction

    lo, hi = np.full(3, 4.9e5), np.full(3, 5.1e5)
    model = DistortionModel("bernstein", 5, (lo, hi), np.full((6, 6, 6, 3), 5e5),
                            field="absolute")
    q = (lo + (hi - lo) * np.random.default_rng(1).uniform(size=(size(5000), 3))).astype(
        np.float32)
    got = model.correct(q, backend=backend)
    assert_float32_correction(got, np.full(q.shape, 5e5), 1e4)
    assert np.array_equal(got, np.full(q.shape, 5e5, np.float32))


# --------------------------------------------------------------------------------------------
# model files
# --------------------------------------------------------------------------------------------


@pytest.mark.kernel
def test_save_load_round_trip_is_bit_identical(model, tmp_path, backend):
    path = tmp_path / "model.clinterp"  # the name is kept as given
    model.save(path)
    assert path.exists() and not Path(str(path) + ".npz").exists()
    loaded = load_model(path)
    assert loaded.basis == model.basis and loaded.degree == model.degree
    assert np.array_equal(loaded.box[0], model.box[0])
    assert np.array_equal(loaded.box[1], model.box[1])
    assert np.array_equal(loaded.coefficients, model.coefficients)
    assert loaded.stats == model.stats
    if model.knots is not None:
        assert all(np.array_equal(a, b) for a, b in zip(loaded.knots, model.knots))
    q = sample(np.random.default_rng(12), size(1000), LO - 30, HI + 30)
    assert np.array_equal(loaded.correct(q, backend=backend), model.correct(q, backend=backend))
    q32 = q.astype(np.float32)
    assert np.array_equal(loaded.correct(q32, backend=backend),
                          model.correct(q32, backend=backend))


def test_model_file_layout(model, tmp_path):
    path = tmp_path / "m.npz"
    model.save(path)
    with np.load(path, allow_pickle=False) as z:
        assert sorted(z.files) == ["coefficients", "header"]
        header = json.loads(str(z["header"]))
        coef = z["coefficients"]
    assert header["format"] == "clinterp-distortion-model"
    assert header["format_version"] == 2
    assert header["field"] == "displacement" and header["clamp_rule"] == "displacement"
    assert header["clinterp_version"] == clinterp.__version__
    assert header["basis"] == model.basis and header["degree"] == [5, 5, 5]
    assert header["box"] == {"lo": model.box[0].tolist(), "hi": model.box[1].tolist()}
    assert header["coefficient_shape"] == list(model.coefficients.shape)
    assert header["stats"]["n_coefficients"] == model.stats.n_coefficients
    assert (header["knots"] is None) == (model.basis == "bernstein")
    assert np.array_equal(coef, model.coefficients)


def _rewrite(src: Path, dst: Path, edit_header=None, edit_coef=None, extra=None) -> Path:
    with np.load(src, allow_pickle=False) as z:
        header = json.loads(str(z["header"]))
        coef = z["coefficients"]
    if edit_header:
        edit_header(header)
    if edit_coef:
        coef = edit_coef(coef)
    arrays = {"header": np.array(json.dumps(header)), "coefficients": coef, **(extra or {})}
    with open(dst, "wb") as fh:
        np.savez(fh, **arrays)
    return dst


@pytest.fixture(scope="module")
def saved(tmp_path_factory, data):
    m, t = data
    path = tmp_path_factory.mktemp("models") / "good.npz"
    fit_distortion(m, t, 2, basis="bspline", n_knots=1).save(path)
    return path


def _set(key, value):
    def f(h):
        h[key] = value
    return f


def _drop(key):
    def f(h):
        del h[key]
    return f


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda p, d: _rewrite(p, d, _set("format_version", 3)),
         r"format version 3 is newer than this clinterp supports \(2\)"),
        (lambda p, d: _rewrite(p, d, _set("field", "absolute")),
         r"field must be 'displacement' in format 2, got 'absolute'"),
        (lambda p, d: _rewrite(p, d, _set("clamp_rule", "wrap")),
         r"clamp_rule must be one of \('displacement', 'point'\), got 'wrap'"),
        (lambda p, d: _rewrite(p, d, _drop("field")), r"header lacks \['field'\]"),
        (lambda p, d: _rewrite(p, d, _set("format_version", 0)), r"invalid format_version 0"),
        (lambda p, d: _rewrite(p, d, _set("format", "other-model")),
         r"not a clinterp distortion model \(format 'other-model'"),
        (lambda p, d: _rewrite(p, d, _drop("box")), r"header lacks \['box'\]"),
        (lambda p, d: _rewrite(p, d, _set("coefficient_shape", [3, 3, 3, 3])),
         r"coefficients have shape \(4, 4, 4, 3\), header says \[3, 3, 3, 3\]"),
        (lambda p, d: _rewrite(p, d, edit_coef=lambda c: c[:3].copy()),
         r"coefficients have shape \(3, 4, 4, 3\), header says \[4, 4, 4, 3\]"),
        (lambda p, d: _rewrite(p, d, edit_coef=lambda c: c + 1e-9),
         r"do not match their checksum"),
        (lambda p, d: _rewrite(p, d, edit_coef=lambda c: c.astype(np.float32)),
         r"coefficients must be float64, got float32"),
        (lambda p, d: _rewrite(p, d, _set("box", {"lo": [0, 0, 0], "hi": [1, 0, 1]})),
         r"degenerate box on axis 1"),
        (lambda p, d: _rewrite(p, d, _set("basis", "chebyshev")), r"basis must be one of"),
        (lambda p, d: _rewrite(p, d, _set("knots", None)), r"needs knots"),
        (lambda p, d: _rewrite(p, d, _set("knots", [[0, 1], [0, 1], [0, 1]])),
         r"needs at least 2k\+2 = 6 knots"),
        (lambda p, d: _rewrite(p, d, _set("stats", {"rank": 3})), r"stats fields: missing"),
        (lambda p, d: _rewrite(p, d, extra={"evil": np.zeros(2)}),
         r"unexpected members \['evil'\]"),
    ],
    ids=["newer-version", "field", "clamp-rule", "no-field", "bad-version", "foreign-format",
         "missing-field", "shape-header",
         "shape-array", "checksum", "dtype", "degenerate-box", "basis",
         "missing-knots", "bad-knots", "bad-stats", "extra-member"],
)
def test_bad_model_files(saved, tmp_path, make, match):
    path = make(saved, tmp_path / "bad.npz")
    with pytest.raises(ModelFileError, match=match) as ei:
        load_model(path)
    assert ei.value.path == str(path) and ei.value.reason


def test_degree_inconsistent_with_coefficients(data, tmp_path):
    m, t = data
    good = tmp_path / "bern.npz"
    fit_distortion(m, t, 3).save(good)
    bad = _rewrite(good, tmp_path / "bad.npz", _set("degree", [3, 2, 3]))
    with pytest.raises(ModelFileError, match=r"inconsistent or invalid contents: coefficients "
                       r"must have shape \(4, 3, 4, 3\) for basis='bernstein'"):
        load_model(bad)
    bad = _rewrite(good, tmp_path / "bad2.npz", _set("degree", [3, 3]))
    with pytest.raises(ModelFileError, match=r"degree must be a list of 3 ints"):
        load_model(bad)


def test_truncated_and_corrupted_files(saved, tmp_path):
    raw = saved.read_bytes()
    for cut in (10, len(raw) // 2, len(raw) - 30):
        p = tmp_path / f"trunc{cut}.npz"
        p.write_bytes(raw[:cut])
        with pytest.raises(ModelFileError, match=r"truncated or corrupted|not a clinterp"):
            load_model(p)
    # flip bytes inside the stored coefficient data: the zip CRC catches it
    with zipfile.ZipFile(saved) as zf:
        info = zf.getinfo("coefficients.npy")
    off = info.header_offset + 30 + len(info.filename) + len(info.extra) + 200
    bad = bytearray(raw)
    bad[off] ^= 0xFF
    p = tmp_path / "flipped.npz"
    p.write_bytes(bytes(bad))
    with pytest.raises(ModelFileError, match=r"member 'coefficients' is corrupted"):
        load_model(p)


def test_foreign_files(tmp_path):
    txt = tmp_path / "notes.txt"
    txt.write_text("this is not a model\n")
    with pytest.raises(ModelFileError, match=r"not an npz archive"):
        load_model(txt)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.arange(3))
    with pytest.raises(ModelFileError, match=r"no 'header' member \(members: \['a'\]\)"):
        load_model(other)
    npy = tmp_path / "arr.npy"
    np.save(npy, np.arange(3))
    with pytest.raises(ModelFileError, match=r"a single .npy array"):
        load_model(npy)
    hdr = tmp_path / "hdr.npz"
    np.savez(hdr, header=np.array("{not json"))
    with pytest.raises(ModelFileError, match=r"header is not valid JSON"):
        load_model(hdr)
    hdr2 = tmp_path / "hdr2.npz"
    np.savez(hdr2, header=np.arange(3))
    with pytest.raises(ModelFileError, match=r"header must be a string"):
        load_model(hdr2)
    with pytest.raises(FileNotFoundError, match=r"does not exist"):
        load_model(tmp_path / "missing.npz")


# --------------------------------------------------------------------------------------------
# bad arguments
# --------------------------------------------------------------------------------------------


def test_too_few_samples_for_the_degree():
    m = sample(np.random.default_rng(0), 150)
    with pytest.raises(FitError, match=r"underdetermined: 150 samples for 216 coefficients") as e:
        fit_distortion(m, warp(m), 5)
    assert e.value.n_samples == 150 and e.value.n_coefficients == 216


def test_points_on_a_tilted_plane_are_rank_deficient():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-100, 100, (2000, 2))
    m = np.c_[xy, 0.3 * xy[:, 0] - 0.2 * xy[:, 1] + 300]
    with pytest.raises(FitError, match=r"rank deficient.*rank \d+ < 216") as e:
        fit_distortion(m, warp(m), 5)
    assert e.value.rank < 216 and e.value.condition > 1e10


def test_points_on_an_axis_plane_give_a_degenerate_box():
    m = sample(np.random.default_rng(0), 500)
    m[:, 2] = 120.0
    with pytest.raises(ValueError, match=r"degenerate box: all measured points have z = 120.0"):
        fit_distortion(m, m, 2)


M = sample(np.random.default_rng(1), 400)


@pytest.mark.parametrize(
    "call,exc,match",
    [
        (lambda: fit_distortion(M[:, :2], M[:, :2]), ValueError,
         r"measured must have shape \(n, 3\), got shape \(400, 2\)"),
        (lambda: fit_distortion(M, M[:399]), ValueError,
         r"truth must have the shape of measured \(400, 3\).*got shape \(399, 3\)"),
        (lambda: fit_distortion(M, np.where(M > 500, np.nan, M)), ValueError,
         r"truth must be finite"),
        (lambda: fit_distortion(np.r_[M[:-1], [[np.inf, 0, 0]]], M), ValueError,
         r"measured must be finite"),
        (lambda: fit_distortion(M, M, -1), ValueError, r"degree must be >= 0, got -1"),
        (lambda: fit_distortion(M, M, (2, 2)), ValueError, r"degree must be an int or 3 ints"),
        (lambda: fit_distortion(M, M, 2, basis="power"), ValueError, r"basis must be one of"),
        (lambda: fit_distortion(M, M, 2, margin=-0.1), ValueError, r"margin must be a finite"),
        (lambda: fit_distortion(M, M, 2, margin="a"), TypeError, r"margin must be a number"),
        (lambda: fit_distortion(M, M, 2, margin=0.1, box=(LO, HI)), ValueError,
         r"either box or margin"),
        (lambda: fit_distortion(M, M, 2, box=(HI, LO)), ValueError, r"degenerate box on axis 0"),
        (lambda: fit_distortion(M, M, 2, box=(LO[:2], HI[:2])), ValueError,
         r"box lo and hi must have shape \(3,\)"),
        (lambda: fit_distortion(M, M, 2, box=LO), ValueError, r"box must be a pair"),
        (lambda: fit_distortion(M, M, 2, n_knots=2), ValueError,
         r"n_knots is only used with basis='bspline'"),
        (lambda: fit_distortion(M, M, 2, basis="bspline", n_knots=(1, 2)), ValueError,
         r"n_knots must be an int or 3 ints"),
        (lambda: fit_distortion(M, M, 2, basis="bspline", n_knots=-1), ValueError,
         r"n_knots must be >= 0, got -1"),
    ],
)
def test_fit_distortion_bad_arguments(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


def test_correct_bad_arguments(model):
    with pytest.raises(ValueError,
                       match=r"points must have shape \(\.\.\., 3\), got shape \(5, 2\)"):
        model.correct(np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"outside must be one of"):
        model.correct(np.zeros((5, 3)), outside="wrap")
    with pytest.raises(ValueError, match=r"backend must be one of"):
        model.correct(np.zeros((5, 3)), backend="cuda")
    with pytest.raises(ValueError, match=r"points must be finite"):
        model.correct(np.full((5, 3), np.nan))
    with pytest.raises(TypeError, match=r"return_outside must be a bool"):
        model.correct(np.zeros((5, 3)), return_outside="yes")


def test_model_constructor_validates():
    c = np.zeros((3, 3, 3, 3))
    with pytest.raises(ValueError, match=r"coefficients must have shape \(3, 3, 2, 3\)"):
        DistortionModel("bernstein", (2, 2, 1), (LO, HI), c)
    with pytest.raises(ValueError, match=r"knots are only used with basis='bspline'"):
        DistortionModel("bernstein", 2, (LO, HI), c, knots=(np.zeros(6),) * 3)
    with pytest.raises(TypeError, match=r"stats must be a FitStats"):
        DistortionModel("bernstein", 2, (LO, HI), c, stats={"rank": 1})
    ok = DistortionModel("bernstein", 2, (LO, HI), c)
    assert ok.stats is None and "DistortionModel(basis='bernstein'" in repr(ok)


def test_fit_stats_dict_round_trip(model):
    d = model.stats.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert FitStats.from_dict(d) == model.stats
    d["rms_after"] = [1.0, 2.0]
    with pytest.raises(ValueError, match=r"stats.rms_after must be a list of 3 numbers"):
        FitStats.from_dict(d)


@pytest.mark.slow
@pytest.mark.kernel
def test_million_points(model):
    """1e6 points through the kernels (chunked): the known warp is recovered everywhere."""
    rng = np.random.default_rng(99)
    q = sample(rng, size(10**6))
    got, n_out = model.correct(q, return_outside=True, chunk=size(1 << 18, 16))
    assert got.shape == q.shape and n_out == int(
        np.count_nonzero(((q < model.box[0]) | (q > model.box[1])).any(axis=1)))
    assert np.max(np.abs(got - warp(q))) < 1e-9


def test_big_endian_coefficients_load(saved, tmp_path):
    """A file written on a big-endian machine (>f8 coefficients) loads to the same model."""
    be = _rewrite(saved, tmp_path / "be.npz", edit_coef=lambda c: c.astype(">f8"))
    a, b = load_model(saved), load_model(be)
    assert b.coefficients.dtype == np.float64 and np.array_equal(a.coefficients, b.coefficients)


# --------------------------------------------------------------------------------------------
# format 1 files (the corrected position as the polynomial) still load and give the same answers
# --------------------------------------------------------------------------------------------

V1 = Path(__file__).parent / "data" / "models"


@pytest.mark.kernel
@pytest.mark.parametrize("name", ["bernstein", "bernstein_deg0", "bspline", "bspline_deg0"])
def test_format1_files_load_and_give_the_same_answers(name, backend, tmp_path):
    with np.load(V1 / f"v1_{name}.npz", allow_pickle=False) as z:
        assert json.loads(str(z["header"]))["format_version"] == 1
    model = load_model(V1 / f"v1_{name}.npz")
    assert model.clamp_rule == "point"
    if name.endswith("deg0"):
        assert model.degree[0] == 1  # raised from 0 to hold the identity
    with np.load(V1 / "v1_expected.npz", allow_pickle=False) as z:
        q = z["q"]
        expected = {rule: z[f"{name}_{rule}"] for rule in ("extrapolate", "clamp", "nan")}
    for rule, want in expected.items():
        got = model.correct(q, outside=rule, backend=backend)
        assert (np.isnan(got) == np.isnan(want)).all()
        ok = ~np.isnan(want)
        # float64: the same answers to rounding (coordinates ~5e6: 1e-12 relative is 5 um)
        assert np.max(np.abs(got[ok] - want[ok]) / np.abs(want[ok])) < 1e-12, rule
    # saved again it is a format-2 file with the same meaning
    model.save(tmp_path / "v2.npz")
    again = load_model(tmp_path / "v2.npz")
    assert again.clamp_rule == "point"
    assert np.array_equal(again.correct(q, outside="clamp", backend=backend),
                          model.correct(q, outside="clamp", backend=backend))


def test_absolute_field_conversion_is_exact_in_rationals():
    """P - x in the same basis, checked in exact arithmetic at rational points: a Bernstein
    polynomial with integer coefficients and its converted displacement."""
    from fractions import Fraction as F

    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([4.0, 2.0, 8.0])
    rng = np.random.default_rng(3)
    c = rng.integers(-5, 6, size=(3, 1, 2, 3)).astype(float)  # degrees (2, 0, 1)
    model = DistortionModel("bernstein", (2, 0, 1), (lo, hi), c, field="absolute")
    assert model.degree == (2, 1, 1)

    def bern(cc, deg, u):
        tot = F(0)
        for idx in np.ndindex(*(d + 1 for d in deg)):
            w = F(1)
            for a, i in enumerate(idx):
                w *= math.comb(deg[a], i) * u[a] ** i * (1 - u[a]) ** (deg[a] - i)
            tot += F(cc[idx]) * w
        return tot

    for p in [(F(1), F(1, 2), F(3)), (F(3, 2), F(7, 4), F(1, 8)), (F(4), F(0), F(8))]:
        u = [p[a] / F(hi[a]) for a in range(3)]
        for comp in range(3):
            absolute = bern(c[..., comp], (2, 0, 1), u)
            disp = bern(model.coefficients[..., comp], model.degree, u)
            assert disp == absolute - p[comp]  # the coefficients are exact binary fractions
