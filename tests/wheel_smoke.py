"""Run from outside the checkout against an installed wheel (``.ci/run``).

The kernels must come from the wheel, every evaluator must build and run its kernel there and agree
with the numpy reference, and the command must run.
"""

import subprocess
import sys

import numpy as np

import clinterp
from clinterp import engine

kdir = engine.kernel_dir()
assert "site-packages" in str(kdir), kdir
print("kernels from", kdir)
print("\n".join(map(str, clinterp.devices())))

rng = np.random.default_rng(0)
x1 = rng.random(1000)
x3 = rng.random((1000, 3))
t = np.r_[[0.0] * 4, np.sort(rng.random(6)), [1.0] * 4]
cases = {
    "BSpline": (clinterp.BSpline(t, rng.standard_normal((10, 3)), 3), x1),
    "Bezier": (clinterp.Bezier(rng.standard_normal((6, 3))), x1),
    "TensorBernstein": (clinterp.TensorBernstein(rng.standard_normal((6, 6, 6, 3)), ndim=3), x3),
    "TensorBSpline": (clinterp.TensorBSpline((t, t, t), rng.standard_normal((10, 10, 10)), 3), x3),
    "GridInterpolator": (
        clinterp.GridInterpolator([np.linspace(0, 1, 5)] * 3, rng.random((5, 5, 5, 2))), x3),
    "GridInterpolator(nearest)": (clinterp.GridInterpolator(
        [np.linspace(0, 1, 5)] * 3, rng.random((5, 5, 5)), method="nearest"), x3),
    "NURBS curve": (clinterp.BSpline(t, rng.standard_normal((10, 3)), 3,
                                     w=rng.uniform(0.5, 2, 10)), x1),
    "periodic BSpline": (clinterp.BSpline(t, rng.standard_normal(10), 3,
                                          extrapolate="periodic"), 3 * x1 - 1),
    "rational Bezier": (clinterp.Bezier(rng.standard_normal((6, 3)), w=rng.uniform(0.5, 2, 6)),
                        x1),
    "NURBS surface": (clinterp.TensorBSpline((t, t), rng.standard_normal((10, 10, 3)), 3,
                                             w=rng.uniform(0.5, 2, (10, 10))), x3[:, :2]),
    "PiecewiseBezier": (clinterp.PiecewiseBezier(rng.standard_normal((4, 5, 2)),
                                                 np.linspace(0, 1, 6)), x1),
}
for name, (f, x) in cases.items():
    a, b = f(x), f(x, backend="numpy")
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    print(f"{name}: opencl == numpy on {len(x)} points")
try:  # scipy is optional: design_matrix needs it for its scipy.sparse result
    import scipy  # noqa: F401
except ImportError:
    try:
        clinterp.design_matrix(x1, t, 3)
    except ImportError as exc:
        assert "needs scipy" in str(exc) and "clinterp[bench]" in str(exc), exc
        print("design_matrix without scipy: a clear ImportError")
    else:
        raise AssertionError("design_matrix without scipy did not raise")
else:
    dm = clinterp.design_matrix(x1, t, 3)  # scipy.sparse CSR from the kernel
    dm_ref = clinterp.design_matrix(x1, t, 3, backend="numpy")
    np.testing.assert_allclose(dm.toarray(), dm_ref.toarray(), rtol=1e-12, atol=1e-15)
    print("design_matrix: opencl == numpy")
simplex = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
np.testing.assert_allclose(clinterp.barycentric_coordinates(simplex, x3),
                           clinterp.barycentric_coordinates(simplex, x3, backend="numpy"),
                           rtol=1e-12, atol=1e-12)
# the LAS record kernel, in place on packed records
model = clinterp.DistortionModel("bernstein", 2, ([0.0] * 3, [1.0] * 3),
                                 rng.standard_normal((3, 3, 3, 3)) * 0.01 + 0.5)
recs = rng.integers(0, 256, (1000, 34), dtype=np.uint8)
recs[:, :12] = rng.integers(0, 1000, (1000, 3)).astype("<i4").view(np.uint8)
a, b = recs.copy(), recs.copy()
sc = np.full(3, 0.001)
fa = model.correct_records(a, 34, sc, np.zeros(3))
fb = model.correct_records(b, 34, sc, np.zeros(3), backend="numpy")
assert (a == b).all() and all((u == v).all() for u, v in zip(fa, fb))
print("DistortionModel.correct_records: opencl == numpy on 1000 records")
# the displacement kernel in float32 and the Jacobian kernels (tensor Bernstein and B-spline)
x32 = x3.astype(np.float32)
np.testing.assert_allclose(model.correct(x32), model.correct(x32, backend="numpy"), rtol=1e-6)
np.testing.assert_allclose(model.jacobian(x3), model.jacobian(x3, backend="numpy"), rtol=1e-12,
                           atol=1e-12)
for name in ("TensorBernstein", "TensorBSpline"):
    f = cases[name][0]
    np.testing.assert_allclose(f.jacobian(x3), f.jacobian(x3, backend="numpy"), rtol=1e-12,
                               atol=1e-12)
print("correct (float32), jacobian: opencl == numpy")
out = subprocess.run([sys.executable, "-m", "clinterp", "demo", "--points", "100000"],
                     check=True, capture_output=True, text=True).stdout
print(out)
print("wheel smoke test passed")
