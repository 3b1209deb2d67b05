"""The least-squares engine at scale (clinterp._calib, clinterp.fitting.LeastSquares): accuracy of
both solvers against numpy.linalg.lstsq on the dense design, weights, robust fits, k-fold
cross-validation against brute-force refits, degree selection, and the memory bound.

Oracles: ``numpy.linalg.lstsq`` on a dense design built independently (explicit binomial
Bernstein formula), weighted least squares as ``lstsq(W A, W y)``, and refits of
:func:`fit_distortion` on each fold's training samples.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from clinterp import _calib
from clinterp.distortion import FitStats, fit_distortion
from clinterp.errors import FitError
from clinterp.fitting import LeastSquares, fit_tensor, fit_tensor_grid, tensor_fit


def bern_dense(deg: int, u: np.ndarray) -> np.ndarray:
    u = np.asarray(u, dtype=np.float64)[..., None]
    i = np.arange(deg + 1)
    binom = np.array([math.comb(deg, j) for j in i], dtype=np.float64)
    return binom * (1 - u) ** (deg - i) * u**i


def dense(model, q: np.ndarray) -> np.ndarray:
    lo, hi = model.box
    u = (q - lo) / (hi - lo)
    out = bern_dense(model.degree[0], u[:, 0])
    for a in (1, 2):
        out = np.einsum("si,sj->sij", out, bern_dense(model.degree[a], u[:, a])).reshape(
            len(q), -1)
    return out


def warp_data(n: int, seed: int = 0, noise: float = 0.01):
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.0, 100.0, size=(n, 3))
    s = m / 50 - 1
    d = np.stack([0.3 * s[:, 0] * s[:, 1] + 0.1 * np.sin(2 * s[:, 2]),
                  0.2 * s[:, 1] ** 3 - 0.1 * s[:, 0],
                  0.25 * np.cos(s[:, 0] + s[:, 1]) * s[:, 2]], axis=-1)
    return m, m + d + rng.normal(scale=noise, size=m.shape)


# --------------------------------------------------------------------------------------------
# accuracy of the two solvers


@pytest.mark.parametrize("degree,n,want", [(5, 3000, "normal equations, refined"),
                                            (6, 4000, "normal equations, refined"),
                                            (8, 4000, "QR"), (8, 2000, "QR"), (8, 1100, "QR")])
def test_coefficients_match_lstsq(degree, n, want):
    """Against lstsq on the dense design: within 1e-9 relative up to condition 1e7 (degree 8 on
    4000 and 2000 random samples: 5e6, 1e7); at 7.7e7 (1100 samples for 729 coefficients)
    within the perturbation bound of either backward-stable solve, 10 cond eps, with a residual
    as small as lstsq's to 1e-9 (evaluating it at coefficients of 1e5 costs that much). The
    same residual statistics."""
    m, t = warp_data(n, seed=degree + n)
    model = fit_distortion(m, t, degree)
    st = model.stats
    assert model.solver == want
    if want == "QR":
        assert 1e6 < st.condition <= 1e8, st.condition
    a = dense(model, m)
    ref, *_ = np.linalg.lstsq(a, t - m, rcond=None)
    got = model.coefficients.reshape(-1, 3)
    rel = np.linalg.norm(got - ref) / np.linalg.norm(ref)
    if st.condition <= 1.5e7:
        assert rel <= 1e-9, rel
    else:
        assert rel <= 10 * st.condition * np.finfo(float).eps, rel
    r_ref = (t - m) - a @ ref
    r_got = (t - m) - a @ got
    assert np.linalg.norm(r_got) <= np.linalg.norm(r_ref) * (1 + 1e-9)
    np.testing.assert_allclose(st.rms_after, np.sqrt((r_ref**2).mean(axis=0)), rtol=1e-9)
    np.testing.assert_allclose(st.condition, np.linalg.cond(a / np.linalg.norm(a, axis=0)),
                               rtol=1e-5)


def test_both_solvers_agree(monkeypatch):
    m, t = warp_data(2000, seed=3)
    ne = fit_distortion(m, t, 4)
    monkeypatch.setattr(_calib, "NE_MAX_COND", 0.0)
    qr = fit_distortion(m, t, 4)
    assert (ne.solver, qr.solver) == ("normal equations, refined", "QR")
    assert np.abs(ne.coefficients - qr.coefficients).max() <= 1e-10 * np.abs(qr.coefficients).max()
    assert ne.stats.rms_after == pytest.approx(qr.stats.rms_after, rel=1e-10)


def test_rank_deficient_goes_to_qr_and_raises():
    rng = np.random.default_rng(0)
    m = rng.uniform(size=(500, 3))
    m[:, 2] = 0.3 * m[:, 0] + 0.7 * m[:, 1]  # a tilted plane
    with pytest.raises(FitError, match="rank deficient") as ei:
        fit_distortion(m, m + 0.01, 2, box=([0, 0, 0], [1, 1, 1]))
    assert ei.value.rank < 27


def test_least_squares_accumulator_blocks_and_merge():
    rng = np.random.default_rng(1)
    a = rng.standard_normal((5000, 20))
    y = rng.standard_normal((5000, 2))
    ref, res, *_ = np.linalg.lstsq(a, y, rcond=None)
    acc = LeastSquares(20, 2, block_bytes=20_000)  # many flushes
    for i in range(0, 5000, 333):
        acc.add(a[i:i + 333], y[i:i + 333])
    c, info = acc.solve()
    np.testing.assert_allclose(c, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(acc.residual_norms() ** 2, res, rtol=1e-10)
    left, right = LeastSquares(20, 2), LeastSquares(20, 2)
    left.add(a[:2500], y[:2500])
    right.add(a[2500:], y[2500:])
    left.merge(right)
    np.testing.assert_allclose(left.solve()[0], ref, rtol=0, atol=1e-12)
    assert left.n == 5000 and info.n_samples == 5000


# --------------------------------------------------------------------------------------------
# weights


def test_weights_match_weighted_lstsq():
    rng = np.random.default_rng(2)
    x = rng.uniform(size=(800, 2))
    y = np.c_[np.sin(3 * x[:, 0]) * x[:, 1], x[:, 0] ** 2]
    w = rng.uniform(0.2, 3.0, size=800)
    w[:50] = 0.0  # left out
    fit = tensor_fit(x, y, (3, 4), weights=w)
    u = (x - x.min(axis=0)) / (x.max(axis=0) - x.min(axis=0))
    a = np.einsum("si,sj->sij", bern_dense(3, u[:, 0]), bern_dense(4, u[:, 1])).reshape(800, -1)
    ref, *_ = np.linalg.lstsq(a * w[:, None], y * w[:, None], rcond=None)
    np.testing.assert_allclose(fit.coefficients.reshape(-1, 2), ref, rtol=0, atol=1e-10)
    assert fit.info.n_samples == 750
    # weight 0 is the same as leaving the sample out
    keep = fit_tensor(x[50:], y[50:], (3, 4), weights=w[50:], lo=x.min(axis=0),
                      hi=x.max(axis=0))
    np.testing.assert_allclose(keep.c, fit.coefficients, rtol=0, atol=1e-10)


def test_fit_distortion_weights():
    m, t = warp_data(2000, seed=4)
    w = np.random.default_rng(4).uniform(0.5, 2.0, size=2000)
    model = fit_distortion(m, t, 3, weights=w)
    a = dense(model, m)
    ref, *_ = np.linalg.lstsq(a * w[:, None], (t - m) * w[:, None], rcond=None)
    np.testing.assert_allclose(model.coefficients.reshape(-1, 3), ref, rtol=0, atol=1e-10)
    assert model.stats.weighted
    assert not fit_distortion(m, t, 3).stats.weighted


@pytest.mark.parametrize("form", ["vectors", "array"])
def test_grid_weights_keep_the_separable_solve(form):
    rng = np.random.default_rng(5)
    axes = [np.sort(rng.uniform(0, 1, 9)), np.sort(rng.uniform(-1, 2, 7))]
    vals = rng.standard_normal((9, 7, 2))
    wa = [rng.uniform(0.5, 2, 9), rng.uniform(0.5, 2, 7)]
    weights = wa if form == "vectors" else np.multiply.outer(*wa)
    grid = fit_tensor_grid(axes, vals, (3, 2), weights=weights)
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    full = fit_tensor(mesh, vals.reshape(-1, 2), (3, 2),
                      weights=np.multiply.outer(*wa).reshape(-1))
    np.testing.assert_allclose(grid.c, full.c, rtol=0, atol=1e-10)


def test_weight_errors():
    m, t = warp_data(300)
    with pytest.raises(ValueError, match=r"weights must have shape \(300,\)"):
        fit_distortion(m, t, 2, weights=np.ones(299))
    with pytest.raises(ValueError, match=r"weights must be non-negative, got weights\[3\]=-1"):
        fit_distortion(m, t, 2, weights=np.r_[1, 1, 1, -1, np.ones(296)])
    with pytest.raises(ValueError, match="weights are all zero"):
        fit_distortion(m, t, 2, weights=np.zeros(300))
    with pytest.raises(ValueError, match="weights must be finite"):
        fit_distortion(m, t, 2, weights=np.r_[np.nan, np.ones(299)])
    with pytest.raises(ValueError, match="must be separable"):
        fit_tensor_grid([np.linspace(0, 1, 5), np.linspace(0, 1, 4)], np.ones((5, 4)), 1,
                        weights=np.random.default_rng(0).uniform(1, 2, (5, 4)))
    with pytest.raises(ValueError, match="robust must be one of"):
        fit_distortion(m, t, 2, robust="cauchy")


# --------------------------------------------------------------------------------------------
# robust


@pytest.mark.parametrize("rule", ["huber", "tukey"])
def test_robust_fit_resists_outliers(rule):
    """2 % of the samples displaced by 5-50 mm: the robust fit's correction error at clean
    points is within 10 % of the clean fit's; the plain fit's is visibly worse."""
    n = 6000
    m, t = warp_data(n, seed=11, noise=0.05)
    rng = np.random.default_rng(12)
    bad = rng.choice(n, size=n // 50, replace=False)
    direction = rng.standard_normal((bad.size, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    t_bad = t.copy()
    t_bad[bad] += direction * rng.uniform(5.0, 50.0, size=(bad.size, 1))
    q, truth_q = warp_data(4000, seed=13, noise=0.0)

    def err(model):
        return float(np.sqrt(np.mean(np.sum((model.correct(q, backend="numpy") - truth_q) ** 2,
                                             axis=1))))

    clean = err(fit_distortion(m, t, 4))
    plain = err(fit_distortion(m, t_bad, 4))
    robust = fit_distortion(m, t_bad, 4, robust=rule)
    assert plain > 3 * clean
    assert err(robust) <= 1.1 * clean
    st = robust.stats
    assert st.robust == rule and st.robust_iterations >= 1
    assert bad.size <= st.n_downweighted < 0.2 * n
    assert st.robust_scale == pytest.approx(0.05, rel=0.3)  # the noise per axis


def test_robust_without_outliers_changes_little():
    m, t = warp_data(3000, seed=14, noise=0.05)
    plain = fit_distortion(m, t, 3)
    robust = fit_distortion(m, t, 3, robust="huber")
    assert robust.stats.rms_after_total <= 1.01 * plain.stats.rms_after_total
    assert robust.stats.n_downweighted < 0.2 * 3000


# --------------------------------------------------------------------------------------------
# cross-validation and degree selection


@pytest.mark.parametrize("basis", ["bernstein", "bspline"])
def test_cv_rms_equals_brute_force_refits(basis):
    m, t = warp_data(1500, seed=15, noise=0.05)
    kw = {"n_knots": 1} if basis == "bspline" else {}
    model = fit_distortion(m, t, 2, basis=basis, folds=4, **kw)
    f = _calib.fold_of(np.arange(1500), 4)
    sq = 0.0
    for j in range(4):
        train = f != j
        mj = fit_distortion(m[train], t[train], 2, basis=basis, box=model.box, **kw)
        sq += float(((t[~train] - mj.correct(m[~train], backend="numpy")) ** 2).sum())
    assert model.stats.cv_rms == pytest.approx(math.sqrt(sq / 1500), rel=1e-6)
    assert model.stats.folds == 4
    # the full model is the same as without CV
    np.testing.assert_allclose(model.coefficients,
                               fit_distortion(m, t, 2, basis=basis, **kw).coefficients,
                               rtol=0, atol=1e-12)


def test_degree_auto_picks_the_smallest_within_5_percent():
    rng = np.random.default_rng(16)
    m = rng.uniform(0, 100, size=(2500, 3))
    s = m / 50 - 1
    d = np.stack([s[:, 0] ** 3 * s[:, 1], s[:, 1] ** 2 - s[:, 2] ** 3, s[:, 0] * s[:, 2] ** 2],
                 -1)  # degree 3 per axis (4 in x for the first)
    t = m + 0.5 * d + rng.normal(scale=0.01, size=m.shape)
    model = fit_distortion(m, t, "auto")
    table = model.selection
    assert [r.degree for r in table] == list(range(1, 9))
    scored = [r for r in table if r.cv_rms is not None]
    best = min(r.cv_rms for r in scored)
    chosen = min(r.degree for r in scored if r.cv_rms <= 1.05 * best)
    assert model.degree == (chosen,) * 3 and chosen in (3, 4)
    assert model.stats.folds == 5 and model.stats.cv_rms is not None
    # degree 8 has 729 coefficients: 5-fold training sets of 2000 samples still fit it
    assert table[-1].n_coefficients == 729
    with pytest.raises(ValueError, match="degree must be an int, 3 ints or 'auto'"):
        fit_distortion(m, t, "best")


# --------------------------------------------------------------------------------------------
# memory and stats


def test_memory_is_bounded_by_a_block():
    """2e5 samples, degree 5: the design alone would be 346 MB; the fit holds a few MB."""
    m, t = warp_data(200_000, seed=17)
    tracemalloc.start()
    fit_distortion(m, t, 5)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 40e6, peak


def test_stats_round_trip_and_old_stats_load():
    m, t = warp_data(1000, seed=18)
    model = fit_distortion(m, t, 2, robust="huber", folds=3)
    d = model.stats.to_dict()
    assert FitStats.from_dict(d) == model.stats
    old = {k: v for k, v in d.items() if k not in _FIELDS_ADDED}
    back = FitStats.from_dict(old)
    assert back.robust is None and back.cv_rms is None and back.folds == 0


_FIELDS_ADDED = ("weighted", "robust", "n_downweighted", "robust_iterations", "robust_scale",
                 "folds", "cv_rms")
