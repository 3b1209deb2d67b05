"""Run from outside the checkout against an installed wheel: kernels must come from the wheel."""

import numpy as np

import clinterp
from clinterp import engine

assert "site-packages" in str(engine.kernel_dir()), engine.kernel_dir()
print("kernels from", engine.kernel_dir())
print(clinterp.devices())
