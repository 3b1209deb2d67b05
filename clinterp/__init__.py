"""clinterp: OpenCL batch evaluation of interpolation and deformation.

B-splines (de Boor), Bezier curves (de Casteljau), Bernstein and tensor-product polynomials,
linear / N-linear / barycentric interpolation, least-squares fitting of all of them, and 3-D
distortion correction of point clouds.

Public names are loaded lazily, so ``import clinterp`` is cheap and touches no OpenCL device.
The pure-numpy reference implementation of every algorithm is :mod:`clinterp.reference`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.2.0"

# public name -> submodule that defines it
_EXPORTS: dict[str, str] = {
    # evaluators
    "BSpline": "bspline",
    "farin_to_standard_knots": "bspline",
    "Bezier": "bezier",
    "TensorBernstein": "tensor",
    "TensorBSpline": "tensor",
    "GridInterpolator": "grid",
    "PiecewiseBezier": "piecewise",
    "design_matrix": "interpolate",
    "make_interp_spline": "interpolate",
    "barycentric_coordinates": "barycentric",
    "barycentric_interpolate": "barycentric",
    "inside_simplex": "barycentric",
    # fitting
    "fit_polynomial_1d": "fitting",
    "fit_tensor": "fitting",
    "fit_tensor_grid": "fitting",
    "PowerPolynomial": "fitting",
    "scale_to_box": "distortion",
    "fit_distortion": "distortion",
    "DistortionModel": "distortion",
    "FitStats": "distortion",
    "load_model": "distortion",
    # frames under a warp (normals, orientations)
    "transform_normals": "frames",
    "polar_rotation": "frames",
    "correct_rotations": "frames",
    "quaternion_to_matrix": "frames",
    "matrix_to_quaternion": "frames",
    # point-cloud files
    "open_cloud": "io",
    "read_points": "io",
    "write_points": "io",
    "correct_file": "io",
    "correct_files": "io",
    "fit_files": "io",
    # engine
    "devices": "engine",
    "DeviceInfo": "engine",
    # errors
    "ClinterpError": "errors",
    "DeviceCapabilityError": "errors",
    "FitError": "errors",
    "KernelBuildError": "errors",
    "ModelFileError": "errors",
    "NoOpenCLError": "errors",
    "OutsideDomainError": "errors",
}

__all__ = [*sorted(_EXPORTS), "__version__", "reference"]

if TYPE_CHECKING:  # pragma: no cover
    from . import reference
    from .barycentric import barycentric_coordinates, barycentric_interpolate, inside_simplex
    from .bezier import Bezier
    from .bspline import BSpline, farin_to_standard_knots
    from .distortion import DistortionModel, FitStats, fit_distortion, load_model, scale_to_box
    from .engine import DeviceInfo, devices
    from .errors import (
        ClinterpError,
        DeviceCapabilityError,
        FitError,
        KernelBuildError,
        ModelFileError,
        NoOpenCLError,
        OutsideDomainError,
    )
    from .fitting import PowerPolynomial, fit_polynomial_1d, fit_tensor, fit_tensor_grid
    from .grid import GridInterpolator
    from .interpolate import design_matrix, make_interp_spline
    from .io import (
        correct_file,
        correct_files,
        fit_files,
        open_cloud,
        read_points,
        write_points,
    )
    from .piecewise import PiecewiseBezier
    from .tensor import TensorBernstein, TensorBSpline


def __getattr__(name: str) -> Any:
    if name == "reference":
        return importlib.import_module(".reference", __name__)
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'clinterp' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
