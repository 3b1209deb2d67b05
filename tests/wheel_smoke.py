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
}
for name, (f, x) in cases.items():
    a, b = f(x), f(x, backend="numpy")
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    print(f"{name}: opencl == numpy on {len(x)} points")
simplex = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
np.testing.assert_allclose(clinterp.barycentric_coordinates(simplex, x3),
                           clinterp.barycentric_coordinates(simplex, x3, backend="numpy"),
                           rtol=1e-12, atol=1e-12)
out = subprocess.run([sys.executable, "-m", "clinterp", "demo", "--points", "100000"],
                     check=True, capture_output=True, text=True).stdout
print(out)
print("wheel smoke test passed")
