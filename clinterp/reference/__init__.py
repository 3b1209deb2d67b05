"""Pure-numpy reference implementation of every clinterp algorithm.

Written for clarity and vectorised over points; it is the oracle the OpenCL kernels are tested
against, and each kernel has a function here with the same signature. Modules:

- :mod:`clinterp.reference.linear`: linear, bilinear, N-linear and rectilinear-grid interpolation.
- :mod:`clinterp.reference.barycentric`: barycentric coordinates and interpolation on simplices.
- :mod:`clinterp.reference.bernstein`: Bernstein bases, power-basis conversion, de Casteljau,
  rational Bezier curves, Bezier antiderivatives and integrals.
- :mod:`clinterp.reference.bspline`: Cox-de Boor bases, de Boor (two forms), uniform cubic,
  NURBS, periodic evaluation, antiderivatives, integrals, knot insertion (Boehm).
- :mod:`clinterp.reference.tensor`: tensor-product Bernstein / B-spline polynomials, rational
  ones (NURBS surfaces and volumes), integrals over a box.
- :mod:`clinterp.reference.interpolate`: B-spline design matrices (scipy's BSPLVB form).
- :mod:`clinterp.reference.piecewise`: piecewise Bernstein polynomials (BPoly layout).
"""

from __future__ import annotations

import importlib
from typing import Any

_MODULES = ("linear", "barycentric", "bernstein", "bspline", "tensor", "interpolate", "piecewise")


def __getattr__(name: str) -> Any:
    if name in _MODULES:
        return importlib.import_module(f".{name}", __name__)
    for mod in _MODULES:
        m = importlib.import_module(f".{mod}", __name__)
        if name in getattr(m, "__all__", ()):
            value = getattr(m, name)
            globals()[name] = value
            return value
    raise AttributeError(f"module 'clinterp.reference' has no attribute {name!r}")


def __dir__() -> list[str]:
    names = list(_MODULES)
    for mod in _MODULES:
        names += list(getattr(importlib.import_module(f".{mod}", __name__), "__all__", ()))
    return sorted(set(names))
