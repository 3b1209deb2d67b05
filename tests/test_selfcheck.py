"""clinterp selfcheck and the two kernel layouts (lanes, scalar) on the same device."""

from __future__ import annotations

import os

import numpy as np
import pytest
from conftest import size

from clinterp import engine, selfcheck

pytestmark = pytest.mark.kernel


def test_selfcheck_passes_in_both_layouts():
    rows = selfcheck.selfcheck(points=size(3000, 64), repeat=1)
    cases = {r.case for r in rows}
    assert {"BSpline k=3", "Bezier N=5", "TensorBernstein d=5 jacobian", "TensorBSpline k=3",
            "GridInterpolator trilinear", "barycentric_coordinates 3-D"} <= cases
    assert {r.variant for r in rows} == {"lanes", "scalar"}
    assert {r.dtype for r in rows} == {"float32", "float64"}
    bad = [r for r in rows if not r.ok]
    assert not bad, selfcheck.format_rows(bad)
    text = selfcheck.format_rows(rows, "dev")
    assert text.startswith("device: dev") and f"{len(rows)} of {len(rows)} cases" in text


def test_selfcheck_reports_a_wrong_kernel(monkeypatch):
    real = selfcheck._cases

    def broken(n, dt, rng):
        out = real(n, dt, rng)
        name, run, ref, bnd = out[0]
        return [(name, lambda rt: run(rt) * (1 + 1e-3), ref, bnd)]

    monkeypatch.setattr(selfcheck, "_cases", broken)
    rows = selfcheck.selfcheck(points=200, repeat=1, variants=["scalar"], dtypes=[np.float32])
    assert len(rows) == 1 and not rows[0].ok and rows[0].max_error > rows[0].bound
    assert "FAIL" in selfcheck.format_rows(rows)


def test_variants_share_the_device_and_pick_the_layout():
    rt = engine.get_runtime()
    other = rt.with_variant("scalar" if rt.variant == "lanes" else "lanes")
    assert other.device == rt.device and other.context is rt.context
    scalar = rt.with_variant("scalar")
    assert scalar.lanes(np.float32) == 1 and scalar.local_size(16) <= 64
    lanes = rt.with_variant("lanes")
    # the device's native widths (AVX2 8/4, AVX-512 16/8), unless CLINTERP_LANES forces one
    want = os.environ.get("CLINTERP_LANES", "").strip()
    for dt in (np.float32, np.float64):
        assert lanes.lanes(dt) == (int(want) if want else lanes.native_lanes[np.dtype(dt)])
    assert lanes.local_size(16) == 16
    with pytest.raises(ValueError, match="variant must be one of"):
        rt.with_variant("simd")


def test_variant_environment_variable(monkeypatch):
    monkeypatch.setenv("CLINTERP_VARIANT", "scalar")
    assert engine._variant_for(True) == "scalar"
    monkeypatch.setenv("CLINTERP_VARIANT", "auto")
    assert engine._variant_for(True) == "lanes" and engine._variant_for(False) == "scalar"
    monkeypatch.setenv("CLINTERP_VARIANT", "wide")
    with pytest.raises(ValueError, match=r"CLINTERP_VARIANT must be one of \('lanes', "
                                         r"'scalar'\) or 'auto', got 'wide'"):
        engine._variant_for(True)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_both_layouts_agree_on_the_tensor_kernels(dtype):
    """The scalar (GPU) layout of tensor.cl against the lanes layout: the same polynomial,
    Jacobian and displacement to rounding, on point counts that leave partial items."""
    import clinterp

    rt = engine.get_runtime()
    rng = np.random.default_rng(3)
    c = rng.standard_normal((4, 3, 5, 3))
    lo, hi = np.array([0.0, -1.0, 2.0]), np.array([1.0, 1.0, 3.0])
    p = clinterp.TensorBernstein(c.astype(dtype), lo, hi)
    model = clinterp.DistortionModel("bernstein", (3, 2, 4), (lo, hi), c * 0.01)
    tol = 1e-5 if dtype == np.float32 else 1e-13
    for n in (1, 15, 17, size(1001)):
        x = (lo + (hi - lo) * rng.uniform(-0.1, 1.1, (n, 3))).astype(dtype)
        a = rt.with_variant("lanes")
        b = rt.with_variant("scalar")
        for f in (lambda d, x=x: p(x, device=d), lambda d, x=x: p.jacobian(x, device=d),
                  lambda d, x=x: model.correct(x, device=d, outside="clamp"),
                  lambda d, x=x: model.jacobian(x, device=d, outside="nan")):
            np.testing.assert_allclose(f(b), f(a), rtol=tol, atol=tol)


def test_selfcheck_command():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "clinterp", "selfcheck", "--points", "500",
                        "--variant", "scalar"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "cases within their bounds" in r.stdout and "FAIL" not in r.stdout
    assert " lanes " not in r.stdout and " scalar " in r.stdout
    bad = subprocess.run([sys.executable, "-m", "clinterp", "selfcheck", "--device",
                          "no-such-device"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and bad.stderr.count("\n") == 1, bad.stderr
    assert "clinterp selfcheck: error:" in bad.stderr
