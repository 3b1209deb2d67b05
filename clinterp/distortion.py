"""3-D distortion correction: fit a tensor-product displacement field measured → truth, apply it.

The cookbook's calibration example, as a displacement field: the measured points are scaled to
a box (:func:`scale_to_box`), ``D(x) = truth - measured`` is fitted by least squares as
``D = sum_{ijk} c_{ijk} B_i(u_x) B_j(u_y) B_k(u_z)`` (Bernstein or B-spline bases), and a new
measurement is corrected to ``x + D(x)``. Both the fit and the correction take coordinates
relative to the box (in float64, or in float32 from the box corner split into two float32
numbers), so float32 point clouds at georeferenced coordinates (UTM: 5e5, 5e6 m) are corrected
to within an ulp of the float64 answer: the rounding error of float32 arithmetic lands on the
displacement (millimetres), not on the coordinates (kilometres).

The box is part of the model (ERRATA 7) and is saved with the coefficients in a versioned,
pickle-free model file (:meth:`DistortionModel.save`, :func:`load_model`). Format 1 files (whose
coefficients were the corrected positions themselves) still load: they are converted to the
equivalent displacement field (the identity is a polynomial of degree 1 in either basis) and
give the same answers.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import secrets
import stat
import struct
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._calib import ROBUST, array_source
from ._validate import (
    as_real_array,
    check_backend,
    check_int,
    check_knots,
    check_outside,
    result_dtype,
    write_through,
)
from .errors import ModelFileError
from .fitting import check_weights, uniform_clamped_knots
from .reference.tensor import outside_mask, raise_if_outside

__all__ = ["DegreeScore", "DistortionModel", "FitStats", "fit_distortion", "load_model",
           "scale_to_box"]

FORMAT_NAME = "clinterp-distortion-model"
FORMAT_VERSION = 2
#: format versions :func:`load_model` reads (1: absolute coefficients, converted on load)
READABLE_VERSIONS = (1, 2)
_CLAMP_RULES = ("displacement", "point")
_BASES = ("bernstein", "bspline")
#: default number of interior knots per axis for ``basis="bspline"``
DEFAULT_N_KNOTS = 2


def scale_to_box(x: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> np.ndarray:
    """The cookbook's ScaleToBox: ``(x - lo) / (hi - lo)`` per coordinate.

    Parameters
    ----------
    x : array_like, shape (..., d)
        Points.
    lo, hi : array_like, shape (d,) or scalar
        The box; ``lo < hi`` on every axis.

    Returns
    -------
    ndarray
        Shape of ``x``; the box maps to ``[0, 1]^d``. float32 for float32 input, else float64.
    """
    xx = as_real_array(x, "x", min_ndim=1)
    d = xx.shape[-1]
    dt = result_dtype(xx)
    bounds = []
    for name, v in (("lo", lo), ("hi", hi)):
        arr = as_real_array(v, name, dtype=np.float64, ndim=(0, 1))
        if arr.ndim == 0:
            arr = np.full(d, float(arr))
        if arr.shape != (d,):
            raise ValueError(
                f"{name} must be a scalar or have shape ({d},) to match x of shape {xx.shape}, "
                f"got shape {arr.shape}"
            )
        bounds.append(arr)
    blo, bhi = bounds
    _check_box(blo, bhi)
    return ((xx - blo) / (bhi - blo)).astype(dt, copy=False)


def _check_box(lo: np.ndarray, hi: np.ndarray, what: str = "box") -> None:
    bad = ~(lo < hi)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"degenerate {what} on axis {i}: need lo < hi, got lo={float(lo[i])}, "
            f"hi={float(hi[i])}"
        )


# --------------------------------------------------------------------------------------------
# statistics
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FitStats:
    """Diagnostics of a distortion fit.

    Residuals are ``truth - measured`` (before) and ``truth - model(measured)`` (after, the
    fitted values in float64). Per axis: RMS ``sqrt(mean(r_a**2))`` and max ``max|r_a|``;
    overall: RMS of the 3-D residual length ``sqrt(mean(|r|**2))`` and its maximum ``max |r|``.

    Attributes
    ----------
    n_samples : int
        Number of point pairs fitted.
    n_coefficients : int
        Basis functions per output component.
    rank : int
        Numerical rank of the design matrix.
    condition : float
        2-norm condition number of the column-scaled design matrix.
    rms_before, max_before : tuple of 3 float
        Per-axis RMS and max residual of the uncorrected measurements.
    rms_before_total, max_before_total : float
        Overall RMS and max 3-D error of the uncorrected measurements.
    rms_after, max_after : tuple of 3 float
        Per-axis RMS and max residual after correction.
    rms_after_total, max_after_total : float
        Overall RMS and max 3-D error after correction.
    weighted : bool
        The fit used the samples' own weights (the statistics above are unweighted, over all
        samples).
    robust : {"huber", "tukey"} or None
        The robust rule of the fit (iteratively reweighted least squares).
    n_downweighted : int
        Samples beyond the robust rule's threshold at the end: Huber, weight below 1; Tukey,
        weight 0 (rejected).
    robust_iterations : int
        Reweighted refits done (at most ``clinterp._calib.ROBUST_MAX_ITER``).
    robust_scale : float
        The final robust scale ``sigma = median|e| / 1.538`` of the residual lengths.
    folds : int
        k of the k-fold cross-validation (0: not done).
    cv_rms : float or None
        Cross-validated RMS of the 3-D residual length (each fold's samples corrected by the
        model fitted on the other folds, same box and weights); None when not done or when a
        fold's training samples do not determine the model.
    """

    n_samples: int
    n_coefficients: int
    rank: int
    condition: float
    rms_before: tuple[float, float, float]
    max_before: tuple[float, float, float]
    rms_before_total: float
    max_before_total: float
    rms_after: tuple[float, float, float]
    max_after: tuple[float, float, float]
    rms_after_total: float
    max_after_total: float
    weighted: bool = False
    robust: str | None = None
    n_downweighted: int = 0
    robust_iterations: int = 0
    robust_scale: float = 0.0
    folds: int = 0
    cv_rms: float | None = None

    @staticmethod
    def residual_summary(residual: np.ndarray) -> tuple[tuple[float, ...], tuple[float, ...],
                                                        float, float]:
        """``(rms per axis, max per axis, overall rms, overall max)`` of ``(n, 3)`` residuals."""
        r = np.asarray(residual, dtype=np.float64)
        rms = tuple(float(v) for v in np.sqrt(np.mean(r * r, axis=0)))
        mx = tuple(float(v) for v in np.max(np.abs(r), axis=0))
        length2 = np.sum(r * r, axis=1)
        return rms, mx, float(np.sqrt(np.mean(length2))), float(np.sqrt(np.max(length2)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict (tuples become lists)."""
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: Any) -> FitStats:
        """Inverse of :meth:`to_dict`, validating every field (ValueError on a bad one)."""
        if not isinstance(d, dict):
            raise ValueError(f"stats must be an object, got {type(d).__name__}")
        names = [f.name for f in fields(cls)]
        optional = set(_OPTIONAL_STATS)  # added in format 2: absent from older files
        missing = [n for n in names if n not in d and n not in optional]
        extra = [n for n in d if n not in names]
        if missing or extra:
            raise ValueError(f"stats fields: missing {missing}, unexpected {extra}")
        out: dict[str, Any] = {}
        for f in fields(cls):
            if f.name not in d:
                continue
            v = d[f.name]
            if f.name == "weighted":
                if not isinstance(v, bool):
                    raise ValueError(f"stats.weighted must be a bool, got {v!r}")
                out[f.name] = v
            elif f.name == "robust":
                if v is not None and v not in ("huber", "tukey"):
                    raise ValueError(f"stats.robust must be null, 'huber' or 'tukey', got {v!r}")
                out[f.name] = v
            elif f.name == "cv_rms":
                if v is not None and not (_is_num(v) and v >= 0):
                    raise ValueError(f"stats.cv_rms must be null or a number >= 0, got {v!r}")
                out[f.name] = None if v is None else float(v)
            elif f.name in ("n_samples", "n_coefficients", "rank", "n_downweighted",
                            "robust_iterations", "folds"):
                if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                    raise ValueError(f"stats.{f.name} must be a non-negative int, got {v!r}")
                out[f.name] = v
            elif f.name.endswith("_total") or f.name in ("condition", "robust_scale"):
                if not _is_num(v) or v < 0:
                    raise ValueError(f"stats.{f.name} must be a non-negative number, got {v!r}")
                out[f.name] = float(v)
            else:
                if not (isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v)):
                    raise ValueError(f"stats.{f.name} must be a list of 3 numbers, got {v!r}")
                out[f.name] = tuple(float(x) for x in v)
        return cls(**out)


_OPTIONAL_STATS = ("weighted", "robust", "n_downweighted", "robust_iterations", "robust_scale",
                   "folds", "cv_rms")


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v)


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------


def _expected_coef_shape(
    basis: str, degree: tuple[int, ...], knots: tuple[np.ndarray, ...] | None
) -> tuple[int, ...]:
    if basis == "bernstein":
        return (*(d + 1 for d in degree), 3)
    assert knots is not None
    return (*(t.size - d - 1 for t, d in zip(knots, degree)), 3)


class DistortionModel:
    """A fitted 3-D distortion correction ``measured -> truth``: ``x + D(x)``.

    Usually made by :func:`fit_distortion` or :func:`load_model`; the constructor validates a
    complete description.

    Parameters
    ----------
    basis : {"bernstein", "bspline"}
        The tensor basis.
    degree : int or tuple of 3 int
        Degree per axis (polynomial degree, or spline degree).
    box : (array_like, array_like)
        ``(lo, hi)``, each of shape (3,), ``lo < hi``: the box the measured points are scaled
        to (ERRATA 7: stored with the coefficients).
    coefficients : array_like, shape (m_x, m_y, m_z, 3)
        Coefficients of the displacement ``D = truth - measured`` (or, with
        ``field="absolute"``, of the corrected position itself); ``m_a = degree_a + 1``
        (Bernstein) or ``len(knots[a]) - degree_a - 1``.
    knots : tuple of 3 array_like, optional
        ``bspline`` only: knot vectors per axis in measured coordinates (standard convention).
    stats : FitStats, optional
        Diagnostics of the fit.
    field : {"displacement", "absolute"}
        What ``coefficients`` describe. ``"absolute"`` (the meaning in format-1 model files)
        is converted here to the equivalent displacement, exactly up to rounding: the identity
        is subtracted as the degree-1 polynomial it is (an axis of degree 0 is first raised
        to degree 1, which changes ``degree``).
    clamp_rule : {"displacement", "point"}, optional
        What ``outside="clamp"`` means: hold the displacement at its value on the nearest
        point of the box, ``x + D(clamp(x))`` (default), or correct the clamped point,
        ``clamp(x) + D(clamp(x))`` (the rule of format-1 files, the default for
        ``field="absolute"``).

    Attributes
    ----------
    basis, degree, box, knots, coefficients, stats, clamp_rule
        As given (``box`` as a pair of float64 arrays, ``coefficients`` the displacement's,
        float64, read-only).

    Notes
    -----
    **Precision.** float64 points are corrected in float64. float32 points are corrected in
    float32 with the local coordinate taken from the box corner in two float32 parts (exact to
    an ulp of ``x - lo``), so the result is within one ulp of the float64 correction rounded to
    float32, at any offset of the box from the origin; where a coordinate is so close to 0 that
    its ulp is below the float32 error of ``D`` itself, within ``ulp/2 + 8 * eps32 * max|D|``
    (``eps32 = 2**-23``; tested at offsets 0, 5e5 and 5e6 m, boxes of 1 m to 1 km).
    """

    def __init__(
        self,
        basis: str,
        degree: int | tuple[int, int, int],
        box: tuple[ArrayLike, ArrayLike],
        coefficients: ArrayLike,
        knots: Sequence[ArrayLike] | None = None,
        stats: FitStats | None = None,
        *,
        field: str = "displacement",
        clamp_rule: str | None = None,
    ) -> None:
        if basis not in _BASES:
            raise ValueError(f"basis must be one of {_BASES}, got {basis!r}")
        if field not in ("displacement", "absolute"):
            raise ValueError(f"field must be 'displacement' or 'absolute', got {field!r}")
        if clamp_rule is None:
            clamp_rule = "point" if field == "absolute" else "displacement"
        if clamp_rule not in _CLAMP_RULES:
            raise ValueError(f"clamp_rule must be one of {_CLAMP_RULES}, got {clamp_rule!r}")
        self.basis = basis
        self.degree = _degree3(degree)
        self.box = _box_pair(box)
        if basis == "bspline":
            if knots is None or len(knots) != 3:
                raise ValueError("basis='bspline' needs knots: a knot vector per axis (3)")
            self.knots: tuple[np.ndarray, ...] | None = tuple(
                check_knots(t, d, name=f"knots[{a}]") for a, (t, d) in
                enumerate(zip(knots, self.degree))
            )
        elif knots is not None:
            raise ValueError("knots are only used with basis='bspline'")
        else:
            self.knots = None
        c = as_real_array(coefficients, "coefficients", dtype=np.float64)
        want = _expected_coef_shape(basis, self.degree, self.knots)
        if c.shape != want:
            raise ValueError(
                f"coefficients must have shape {want} for basis={basis!r}, degree "
                f"{self.degree}, got shape {c.shape}"
            )
        if field == "absolute":
            self.degree, c, self.knots = _absolute_to_displacement(
                basis, self.degree, self.box, c, self.knots)
        self.coefficients = np.array(c, dtype=np.float64, order="C")
        self.coefficients.flags.writeable = False
        if stats is not None and not isinstance(stats, FitStats):
            raise TypeError(f"stats must be a FitStats, got {type(stats).__name__}")
        self.stats = stats
        self.clamp_rule = clamp_rule
        #: ``degree="auto"``'s table of :class:`DegreeScore` (None otherwise; not saved)
        self.selection: tuple[DegreeScore, ...] | None = None
        #: the least-squares solver of the fit ("normal equations, refined" or "QR"), if fitted
        self.solver: str | None = None
        self._splines: dict[str, Any] = {}

    def integrate(self, lo: ArrayLike | None = None, hi: ArrayLike | None = None) -> np.ndarray:
        """The integral of the displacement ``D = correct(x) - x`` over the box ``[lo, hi]``
        (default: the model's box), per component: the "mass" of the correction field.

        Exact up to rounding (the antiderivative of each basis function, then one contraction
        with the coefficients; :meth:`TensorBernstein.integrate` / :meth:`TensorBSpline.integrate`
        of :attr:`displacement`), float64.

        Parameters
        ----------
        lo, hi : array_like of shape (3,), optional
            Corners of a box inside the model's box (where the field is defined: outside it,
            what ``correct`` does depends on its ``outside=`` rule). ``hi < lo`` on an axis
            counts that axis negatively.

        Returns
        -------
        ndarray of shape (3,)
            ``∫ D(x) dx`` in the points' units to the fourth power (length × volume).
        """
        blo, bhi = self.box
        a = blo if lo is None else as_real_array(lo, "lo", dtype=np.float64)
        b = bhi if hi is None else as_real_array(hi, "hi", dtype=np.float64)
        for name, v in (("lo", a), ("hi", b)):
            if v.shape != (3,):
                raise ValueError(f"{name} must have shape (3,), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be finite, got {v.tolist()}")
            if np.any(v < blo) or np.any(v > bhi):
                raise ValueError(f"{name} {v.tolist()} lies outside the model's box "
                                 f"[{blo.tolist()}, {bhi.tolist()}]")
        return np.asarray(self.displacement.integrate(a, b), dtype=np.float64)

    @property
    def displacement(self) -> Any:
        """The displacement field ``D`` in measured coordinates, float64: a
        :class:`~clinterp.TensorBernstein` on the box, or a :class:`~clinterp.TensorBSpline`
        on the knots (``correct(x) == x + displacement(x)`` inside the box)."""
        if self.basis == "bernstein":
            from .tensor import TensorBernstein

            return TensorBernstein(self.coefficients, lo=self.box[0], hi=self.box[1], ndim=3)
        from .tensor import TensorBSpline

        assert self.knots is not None
        return TensorBSpline(self.knots, self.coefficients, self.degree)

    def _local_spline(self, dtype: np.dtype) -> Any:
        """The B-spline displacement on knots relative to the box corner (``t - lo``, taken
        in float64), coefficients in ``dtype``, built once per dtype."""
        key = np.dtype(dtype).name
        ev = self._splines.get(key)
        if ev is None:
            from .tensor import TensorBSpline

            assert self.knots is not None
            local = tuple(t - self.box[0][a] for a, t in enumerate(self.knots))
            ev = TensorBSpline(local, self.coefficients.astype(dtype), self.degree)
            self._splines[key] = ev
        return ev

    def correct(
        self,
        points: ArrayLike,
        *,
        outside: str = "extrapolate",
        return_outside: bool = False,
        backend: str = "opencl",
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray | tuple[np.ndarray, int]:
        """Correct measured points: ``x + D(x)``.

        Parameters
        ----------
        points : array_like, shape (..., 3)
            Measured points.
        outside : {"extrapolate", "clamp", "nan", "raise"}
            Points outside the model's (closed) box: extend the polynomial / end spline pieces,
            hold the displacement at its value on the nearest point of the box (or, for
            ``clamp_rule="point"``, correct the clamped point), give NaN, or raise
            :class:`~clinterp.errors.OutsideDomainError` before any work.
        return_outside : bool
            Also return the number of points outside the box.
        backend : {"opencl", "numpy"}
            The OpenCL kernels or the numpy reference.
        device : optional
            OpenCL device (index, name or ``pyopencl.Device``).
        chunk : int, optional
            Points per kernel launch.

        Returns
        -------
        ndarray, shape (..., 3)
            Corrected points, in the points' dtype: float32 for float32 input (within one ulp
            of the float64 correction rounded to float32, see the class notes), else float64.
            With ``return_outside``, ``(points, n_outside)``.
        """
        lead, flat = _flat_points(points, outside, backend)
        if not isinstance(return_outside, (bool, np.bool_)):
            raise TypeError(f"return_outside must be a bool, got {return_outside!r}")
        lo, hi = self.box
        point_rule = self.clamp_rule == "point"
        if self.basis == "bernstein":
            if backend == "numpy":
                from .reference.tensor import tensor_bernstein_correct

                vals = tensor_bernstein_correct(self.coefficients, lo, hi, flat, outside,
                                                point_rule)
                n_out = (int(np.count_nonzero(outside_mask(flat.astype(np.float64), lo, hi)))
                         if return_outside else 0)
            else:
                from .tensor import _bernstein_cl, _check_chunk

                stats: dict | None = {} if return_outside else None
                vals = _bernstein_cl(self.coefficients, lo, hi, flat, outside, device,
                                     _check_chunk(chunk), stats, disp=True,
                                     clamp_point=point_rule)
                n_out = stats["n_outside"] if stats is not None else 0
        else:
            vals, n_out = self._correct_bspline(flat, outside, backend, device, chunk)
        vals = np.asarray(vals).reshape((*lead, 3))
        if return_outside:
            return vals, int(n_out)
        return vals

    __call__ = correct

    def _correct_bspline(self, flat: np.ndarray, outside: str, backend: str, device: Any,
                         chunk: int | None) -> tuple[np.ndarray, int]:
        """``x + D(x)`` for the B-spline basis: the local coordinate and the sum in float64 on
        the host, ``D`` in the points' dtype (kernel or reference)."""
        dt = result_dtype(flat)
        lo, hi = self.box
        x64 = flat.astype(np.float64)
        if outside == "raise":
            raise_if_outside(x64, lo, hi)
        xl = x64 - lo
        w = hi - lo
        mask = ((xl < 0) | (xl > w)).any(axis=1)
        n_out = int(np.count_nonzero(mask))
        base = x64
        if outside == "clamp" and n_out:
            xl = np.clip(xl, 0.0, w)
            if self.clamp_rule == "point":
                base = np.clip(x64, lo, hi)
        d = self._local_spline(dt)(xl.astype(dt), extrapolate=True, backend=backend,
                                   device=device, chunk=chunk)
        vals = (base + d).astype(dt)
        if outside == "nan" and n_out:
            vals[mask] = np.nan
        return vals, n_out

    def jacobian(
        self,
        points: ArrayLike,
        *,
        outside: str = "extrapolate",
        return_points: bool = False,
        backend: str = "opencl",
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Jacobian of the correction, ``J = I + dD/dx``, at measured points.

        One kernel pass gives the corrected points and ``J`` together (the basis derivatives
        come from the same recurrence as the basis).

        Parameters
        ----------
        points : array_like, shape (..., 3)
            Measured points.
        outside : {"extrapolate", "clamp", "nan", "raise"}
            As in :meth:`correct`. Under ``"clamp"`` the displacement is constant along an axis
            on which the point is clamped, so that column of ``dD/dx`` is 0 (and, for
            ``clamp_rule="point"``, the identity's too: the point itself is held).
        return_points : bool
            Also return the corrected points: ``(corrected, J)``.
        backend, device, chunk
            As in :meth:`correct`.

        Returns
        -------
        ndarray, shape (..., 3, 3)
            ``J[..., i, a] = d corrected_i / d x_a``, in the points' dtype.
        """
        corrected, jac = self._with_jacobian(points, outside, backend, device, chunk)
        if not isinstance(return_points, (bool, np.bool_)):
            raise TypeError(f"return_points must be a bool, got {return_points!r}")
        return (corrected, jac) if return_points else jac

    def _with_jacobian(self, points: ArrayLike, outside: str, backend: str, device: Any,
                       chunk: int | None) -> tuple[np.ndarray, np.ndarray]:
        lead, flat = _flat_points(points, outside, backend)
        lo, hi = self.box
        point_rule = self.clamp_rule == "point"
        if self.basis == "bernstein":
            if backend == "numpy":
                from .reference.tensor import tensor_bernstein_correct_jacobian

                vals, jac = tensor_bernstein_correct_jacobian(self.coefficients, lo, hi, flat,
                                                              outside, point_rule)
            else:
                from .tensor import _bernstein_cl, _check_chunk

                vals, jac = _bernstein_cl(self.coefficients, lo, hi, flat, outside, device,
                                          _check_chunk(chunk), None, disp=True,
                                          clamp_point=point_rule, jac=True)
        else:
            vals, jac = self._bspline_jacobian(flat, outside, backend, device, chunk)
        return vals.reshape((*lead, 3)), jac.reshape((*lead, 3, 3))

    def _bspline_jacobian(self, flat: np.ndarray, outside: str, backend: str, device: Any,
                          chunk: int | None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_correct_bspline` with the Jacobian (the local frame on the host)."""
        dt = result_dtype(flat)
        lo, hi = self.box
        x64 = flat.astype(np.float64)
        if outside == "raise":
            raise_if_outside(x64, lo, hi)
        xl = x64 - lo
        w = hi - lo
        off = (xl < 0) | (xl > w)  # (n, 3) per axis
        base = x64
        eye = np.broadcast_to(np.eye(3), (flat.shape[0], 3, 3)).copy()
        if outside == "clamp":
            xl = np.clip(xl, 0.0, w)
            if self.clamp_rule == "point":
                base = np.clip(x64, lo, hi)
                eye[off[:, None, :] & np.eye(3, dtype=bool)] = 0.0
        d, jd = self._local_spline(dt).jacobian(xl.astype(dt), extrapolate=True,
                                                return_values=True, backend=backend,
                                                device=device, chunk=chunk)
        jd = jd.astype(np.float64)
        if outside == "clamp":
            jd[np.broadcast_to(off[:, None, :], jd.shape)] = 0.0
        vals = (base + d).astype(dt)
        jac = (eye + jd).astype(dt)
        if outside == "nan":
            bad = off.any(axis=1)
            vals[bad] = np.nan
            jac[bad] = np.nan
        return vals, jac

    def correct_normals(
        self,
        points: ArrayLike,
        normals: ArrayLike,
        *,
        outside: str = "extrapolate",
        return_points: bool = False,
        backend: str = "opencl",
        device: Any = None,
        chunk: int | None = None,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Surface normals carried through the correction: ``n' = normalize(J^-T n)``.

        A normal must stay orthogonal to the surface's tangents, which move with ``J``; so it
        moves with the inverse transpose (computed from the cofactors, see
        :func:`clinterp.frames.transform_normals`), renormalised.

        Parameters
        ----------
        points : array_like, shape (..., 3)
            Measured points the normals belong to.
        normals : array_like, shape (..., 3)
            Their normals (any length; zero normals stay zero).
        outside : str
            As in :meth:`jacobian`.
        return_points : bool
            Also return the corrected points (same pass): ``(corrected, normals)``.
        backend, device, chunk
            As in :meth:`correct`.

        Returns
        -------
        ndarray, shape (..., 3)
            Unit normals, in the dtype of ``normals``.
        """
        from .frames import transform_normals

        nn = as_real_array(normals, "normals", min_ndim=1, finite=False)
        pp = np.shape(points)
        if nn.shape != pp:
            raise ValueError(f"normals must have the shape of points {pp}, got {nn.shape}")
        if not isinstance(return_points, (bool, np.bool_)):
            raise TypeError(f"return_points must be a bool, got {return_points!r}")
        corrected, jac = self._with_jacobian(points, outside, backend, device, chunk)
        out = transform_normals(jac, nn)
        return (corrected, out) if return_points else out

    def correct_poses(
        self,
        positions: ArrayLike,
        rotations: ArrayLike,
        *,
        outside: str = "extrapolate",
        backend: str = "opencl",
        device: Any = None,
        chunk: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Correct 6-DoF poses: positions through the field, orientations by its local rotation.

        The orientation ``R`` becomes ``Q R``, ``Q`` the rotation factor of the polar
        decomposition ``J = Q S`` of the correction's Jacobian at the position (the rotation
        closest to ``J``; the stretch ``S`` has no meaning for a frame).

        This is right when the distortion is a **spatial warp** that carries everything at a
        point with it: a scanner's or camera's reconstruction error, photogrammetric
        deformation, a sensor mounted on a deformed structure. It is **not** right for an
        electromagnetic tracker, whose orientation error is a field of its own (the sensor's
        coils see a distorted magnetic field, which rotates the reported frame independently of
        how positions are displaced): calibrate such a tracker's orientation with its own model.

        Parameters
        ----------
        positions : array_like, shape (..., 3)
            Measured positions.
        rotations : array_like, shape (..., 3, 3) or (..., 4)
            Measured orientations: rotation matrices, or unit quaternions ``(x, y, z, w)``
            (scalar last, like :class:`scipy.spatial.transform.Rotation`).
        outside, backend, device, chunk
            As in :meth:`jacobian`.

        Returns
        -------
        positions, rotations : ndarray
            Corrected positions (dtype of ``positions``) and orientations in the representation
            and dtype given (quaternions canonical, ``w >= 0``).

        Raises
        ------
        ValueError
            Bad shapes, rotations that are not rotations, or a Jacobian that is not orientation
            preserving (``det J <= 0``: the field folds there).
        """
        from .frames import correct_rotations

        rr = as_real_array(rotations, "rotations", min_ndim=1, finite=False)
        lead = np.shape(positions)[:-1]
        if rr.shape not in ((*lead, 3, 3), (*lead, 4)):
            raise ValueError(
                f"rotations must have shape {(*lead, 3, 3)} (matrices) or {(*lead, 4)} "
                f"(quaternions x, y, z, w) to match positions {np.shape(positions)}, got "
                f"{rr.shape}")
        corrected, jac = self._with_jacobian(positions, outside, backend, device, chunk)
        return corrected, correct_rotations(jac, rr)

    def correct_records(
        self,
        records: np.ndarray,
        record_length: int,
        scales: ArrayLike,
        offsets: ArrayLike,
        out_offsets: ArrayLike | None = None,
        *,
        outside: str = "extrapolate",
        backend: str = "opencl",
        device: Any = None,
        chunk: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Correct packed LAS point records in place (their int32 X/Y/Z fields).

        The kernel converts, corrects and rounds in one pass (float64; the same bits as
        :meth:`correct` on ``X * scale + offset`` rounded with ``rint((y - offset) / scale)``),
        see :func:`clinterp.reference.tensor.tensor_bernstein_records`. Only for
        ``basis="bernstein"``.

        Parameters
        ----------
        records : ndarray of uint8
            ``n * record_length`` bytes, C-contiguous, writeable; updated in place.
        record_length : int
            Bytes per record.
        scales, offsets : array_like, shape (3,)
            The file's coordinate scale and offset.
        out_offsets : array_like, shape (3,), optional
            Offset of the stored results (default ``offsets``).
        outside : {"extrapolate", "clamp"}
            Rule outside the box.
        backend, device, chunk
            As in :meth:`correct`.

        Returns
        -------
        flags : ndarray of uint8, shape (n,)
            Per point: 1 outside the box, 2 result outside int32 or NaN (that record is kept).
        lo, hi : ndarray of int64, shape (3,)
            Bounds of the integers stored.

        Raises
        ------
        NotImplementedError
            For ``basis="bspline"`` (use :meth:`correct`).
        """
        if self.basis != "bernstein":
            raise NotImplementedError("correct_records needs basis='bernstein'")
        check_backend(backend)
        oo = offsets if out_offsets is None else out_offsets
        args = (self.coefficients, self.box[0], self.box[1], records, record_length, scales,
                offsets, scales, oo, outside)
        point = self.clamp_rule == "point"
        if backend == "numpy":
            from .reference.tensor import tensor_bernstein_records

            return tensor_bernstein_records(*args, displacement=True, clamp_point=point)
        from .tensor import tensor_bernstein_records_cl

        return tensor_bernstein_records_cl(*args, displacement=True, clamp_point=point,
                                           device=device, chunk=chunk)

    def header(self) -> dict[str, Any]:
        """The JSON header written by :meth:`save`."""
        from . import __version__

        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "clinterp_version": __version__,
            "field": "displacement",
            "clamp_rule": self.clamp_rule,
            "basis": self.basis,
            "degree": list(self.degree),
            "box": {"lo": self.box[0].tolist(), "hi": self.box[1].tolist()},
            "knots": None if self.knots is None else [t.tolist() for t in self.knots],
            "coefficient_shape": list(self.coefficients.shape),
            "coefficient_dtype": "float64",
            "coefficients_sha256": _sha(self.coefficients),
            "stats": None if self.stats is None else self.stats.to_dict(),
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model to ``path`` (an ``.npz`` archive, no pickle; written atomically).

        The archive holds ``header`` (a JSON string: format name and version, clinterp version,
        ``field`` ("displacement": the coefficients are those of ``D``), ``clamp_rule``, basis,
        degree, box, knots, coefficient shape and checksum, fit stats) and ``coefficients``.
        The name is used as given (no extension is appended). The file is created with the
        permissions a plain ``open(path, "wb")`` gives: those of the file it replaces, else
        ``0o666`` less the umask (the bytes go to a temporary file beside it, renamed over
        ``path`` once complete).
        """
        path = write_through(path)  # a symbolic link: replace its target, keep the link
        data = self.to_bytes()
        fd, tmp = _create_temporary(path)
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.replace(tmp, path)
        except BaseException:
            if os.path.lexists(tmp):
                os.unlink(tmp)
            raise

    def to_bytes(self) -> bytes:
        """The bytes :meth:`save` writes (what a worker process receives; no pickle).

        :func:`load_model` reads them back (pass the ``bytes``).
        """
        header = json.dumps(self.header(), allow_nan=True)
        buf = io.BytesIO()
        np.savez(buf, header=np.array(header), coefficients=self.coefficients)
        return buf.getvalue()

    def __repr__(self) -> str:
        lo, hi = self.box
        return (f"DistortionModel(basis={self.basis!r}, degree={self.degree}, "
                f"box=({lo.tolist()}, {hi.tolist()}), displacement coefficients"
                f"{self.coefficients.shape})")


def _create_temporary(path: Path) -> tuple[int, str]:
    """Create, exclusively, a hidden temporary file beside ``path`` for an atomic replace:
    ``(fd, name)``. Its mode is that of an existing regular file at ``path``, else what
    ``open()`` would give a new file (``0o666`` less the umask, applied by the kernel: no
    process-wide ``os.umask`` round trip, which would race with other threads)."""
    flags = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
             | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0))
    directory = path.parent
    for _ in range(100):
        tmp = str(directory / f".tmp-{secrets.token_hex(8)}.npz")
        try:
            fd = os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
        try:
            st = os.stat(path)
        except OSError:
            return fd, tmp
        if stat.S_ISREG(st.st_mode) and hasattr(os, "fchmod"):
            try:
                os.fchmod(fd, stat.S_IMODE(st.st_mode) & 0o777)
            except BaseException:
                os.close(fd)
                os.unlink(tmp)
                raise
        return fd, tmp
    raise FileExistsError(f"could not create a temporary file in {directory}")


def _flat_points(points: ArrayLike, outside: str, backend: str
                 ) -> tuple[tuple[int, ...], np.ndarray]:
    """Validated ``(..., 3)`` points and rules: the leading shape and the ``(n, 3)`` view."""
    p = as_real_array(points, "points", min_ndim=1)
    if p.shape[-1] != 3:
        raise ValueError(f"points must have shape (..., 3), got shape {p.shape}")
    check_outside(outside)
    check_backend(backend)
    return p.shape[:-1], p.reshape(-1, 3)


def padded_box(lo: np.ndarray, hi: np.ndarray, margin: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """The measured points' bounding box ``lo, hi`` grown by ``margin * (hi - lo)`` on each
    side; a flat axis is an error (shared by :func:`fit_distortion` and
    :func:`clinterp.io.fit_files`)."""
    bad = ~(lo < hi)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(
            f"degenerate box: all measured points have {'xyz'[i]} = {float(lo[i])}; the "
            "bounding box is flat on that axis (give a box, or points spread in 3-D)"
        )
    pad = margin * (hi - lo)
    return lo - pad, hi + pad


def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype="<f8").tobytes()).hexdigest()


def _degree3(degree: Any) -> tuple[int, int, int]:
    if isinstance(degree, (tuple, list, np.ndarray)):
        if len(degree) != 3:
            raise ValueError(f"degree must be an int or 3 ints (x, y, z), got {len(degree)} values")
        d = tuple(check_int(v, f"degree[{i}]", 0) for i, v in enumerate(degree))
        return d  # type: ignore[return-value]
    v = check_int(degree, "degree", 0)
    return (v, v, v)


def _box_pair(box: Any) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(box, (tuple, list)) or len(box) != 2:
        raise ValueError(f"box must be a pair (lo, hi) of 3-vectors, got {box!r}")
    lo = as_real_array(box[0], "box lo", dtype=np.float64, ndim=1)
    hi = as_real_array(box[1], "box hi", dtype=np.float64, ndim=1)
    if lo.shape != (3,) or hi.shape != (3,):
        raise ValueError(
            f"box lo and hi must have shape (3,), got shapes {lo.shape} and {hi.shape}"
        )
    _check_box(lo, hi)
    return lo.copy(), hi.copy()


def _absolute_to_displacement(
    basis: str, degree: tuple[int, int, int], box: tuple[np.ndarray, np.ndarray],
    c: np.ndarray, knots: tuple[np.ndarray, ...] | None,
) -> tuple[tuple[int, int, int], np.ndarray, tuple[np.ndarray, ...] | None]:
    """Coefficients of ``P(x) - x`` from those of ``P``, in the same basis.

    The identity's coefficients on axis ``a`` are the Greville abscissae: ``lo + (hi - lo) i/d``
    for Bernstein (degree elevation and the linear precision of the basis), the knot averages
    ``(t[i+1] + ... + t[i+k]) / k`` for B-splines. An axis of degree 0 cannot hold ``x``: it
    is raised to degree 1 first (Bernstein: the constant repeated; B-spline: every knot
    doubled, each piece's constant on its two hat functions), which leaves ``P`` unchanged.
    """
    deg = list(degree)
    c = np.array(c, dtype=np.float64)
    kn = None if knots is None else list(knots)
    for a in range(3):
        if deg[a] == 0:
            c = np.repeat(c, 2, axis=a)
            if kn is not None:
                kn[a] = np.repeat(kn[a], 2)
            deg[a] = 1
    lo, hi = box
    for a in range(3):
        if basis == "bernstein":
            g = lo[a] + (hi[a] - lo[a]) * (np.arange(deg[a] + 1) / deg[a])
        else:
            assert kn is not None
            t, k = kn[a], deg[a]
            g = np.array([t[i + 1 : i + k + 1].sum() / k for i in range(t.size - k - 1)])
        shape = [1, 1, 1]
        shape[a] = g.size
        c[..., a] -= g.reshape(shape)
    d3 = (deg[0], deg[1], deg[2])
    return d3, c, None if kn is None else tuple(kn)


# --------------------------------------------------------------------------------------------
# fitting
# --------------------------------------------------------------------------------------------


def fit_distortion(
    measured: ArrayLike,
    truth: ArrayLike,
    degree: int | tuple[int, int, int] = 5,
    *,
    basis: str = "bernstein",
    margin: float = 0.0,
    box: tuple[ArrayLike, ArrayLike] | None = None,
    n_knots: int | tuple[int, int, int] | None = None,
    weights: ArrayLike | None = None,
    robust: str | None = None,
    folds: int = 0,
    progress: Any = None,
) -> DistortionModel:
    """Fit a distortion correction mapping measured points to their known truth.

    The model is the displacement ``D(x) = truth - measured`` as a tensor polynomial of the
    measured point, fitted on coordinates relative to the box corner (subtracted in float64,
    so a box at UTM coordinates is fitted as well as one at the origin); it corrects a point
    to ``x + D(x)``.

    Parameters
    ----------
    measured : array_like, shape (n, 3)
        What the sensor reported.
    truth : array_like, shape (n, 3)
        The known positions.
    degree : int, tuple of 3 int, or "auto"
        Degree per axis (Bernstein polynomial degree, or spline degree). Degree 5 has
        ``6**3 = 216`` coefficients per output, so needs well over 216 well-spread samples.
        ``"auto"``: fit degrees 1..8 with k-fold cross-validation (``folds``, default 5) and
        keep the smallest whose CV RMS is within 5 % of the best; the table is in
        :attr:`DistortionModel.selection`.
    basis : {"bernstein", "bspline"}
        Tensor Bernstein polynomials on the box, or tensor B-splines with uniform clamped knots
        on the box.
    margin : float
        Relative margin: the measured bounding box grows by ``margin * (hi - lo)`` on each side
        (>= 0). Not combinable with ``box``.
    box : (array_like, array_like), optional
        Explicit box ``(lo, hi)``, each of shape (3,).
    n_knots : int or tuple of 3 int, optional
        ``bspline`` only: interior knots per axis (default 2); ``n_knots + degree + 1``
        coefficients per axis.
    weights : array_like, shape (n,), optional
        Non-negative residual weights (``1 / sigma`` of each sample; they multiply its
        residual, as in :func:`~clinterp.fit_tensor`); weight 0 leaves a sample out.
    robust : {"huber", "tukey"}, optional
        Resist outliers (metal near an EM tracker, a dropped sample) by iteratively reweighted
        least squares on the 3-D residual length ``|e|``: scale ``sigma = median|e| / 1.538``
        (the MAD of the residual lengths, for isotropic Gaussian noise), Huber weights
        ``min(1, 2.5 sigma / |e|)`` or Tukey's bisquare ``(1 - (|e| / 7 sigma)^2)^2`` (0
        beyond; started from Huber's fit), times ``weights``; at most 20 refits in all, until
        no weight moves by more than 1e-3. ``stats.n_downweighted`` counts the samples beyond
        the rule's threshold (Huber: weight below 1; Tukey: rejected).
    folds : int
        k-fold cross-validation of the fit (0: none): ``stats.cv_rms``.
    progress : callable, optional
        Called as ``progress(stage, rows)`` after each block of every pass.

    Returns
    -------
    DistortionModel
        With its :class:`FitStats` in ``stats``.

    Notes
    -----
    The samples are reduced block by block into the triangular factor of the weighted
    ``[A | truth - measured]`` (:class:`clinterp.fitting.LeastSquares`: Householder QR, no
    ``Q``, no normal equations); memory is one block of design rows (about 64 MiB) and the
    factors, whatever the number of samples. :func:`clinterp.io.fit_files` runs the same passes
    over point files larger than memory.

    Raises
    ------
    FitError
        Too few samples for the degree, or samples that do not determine the model (for example
        all on a tilted plane).
    ValueError, TypeError
        Bad shapes, NaN, mismatched lengths, a degenerate box (for example all points with the
        same z), a negative margin.
    """
    m = as_real_array(measured, "measured", dtype=np.float64, ndim=2, allow_empty=False)
    if m.shape[1] != 3:
        raise ValueError(f"measured must have shape (n, 3), got shape {m.shape}")
    tr = as_real_array(truth, "truth", dtype=np.float64, ndim=2)
    if tr.shape != m.shape:
        raise ValueError(
            f"truth must have the shape of measured {m.shape} (one true point per measured "
            f"point), got shape {tr.shape}"
        )
    if basis not in _BASES:
        raise ValueError(f"basis must be one of {_BASES}, got {basis!r}")
    auto = isinstance(degree, str)
    if auto and degree != "auto":
        raise ValueError(f"degree must be an int, 3 ints or 'auto', got {degree!r}")
    deg = (1, 1, 1) if auto else _degree3(degree)
    if isinstance(margin, bool) or not isinstance(margin, (int, float, np.floating, np.integer)):
        raise TypeError(f"margin must be a number, got {type(margin).__name__}")
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a finite number >= 0, got {margin!r}")
    if box is not None:
        if margin != 0:
            raise ValueError("give either box or margin, not both")
        lo, hi = _box_pair(box)
    else:
        lo, hi = padded_box(m.min(axis=0), m.max(axis=0), margin)
    w = check_weights(weights, len(m), like="measured")
    if robust is not None and robust not in ROBUST:
        raise ValueError(f"robust must be one of {ROBUST} or None, got {robust!r}")
    if isinstance(folds, bool) or not isinstance(folds, (int, np.integer)):
        raise TypeError(f"folds must be an int, got {type(folds).__name__}")
    if folds < 0 or folds == 1 or folds > len(m):
        raise ValueError(f"folds must be 0 (no cross-validation) or in [2, {len(m)}], got "
                         f"{folds}")
    if n_knots is not None and basis != "bspline":
        raise ValueError("n_knots is only used with basis='bspline'")
    return fit_source(array_source(m, tr, w), len(m), "auto" if auto else deg, basis=basis,
                      lo=lo, hi=hi, n_knots=n_knots, weighted=w is not None, robust=robust,
                      folds=folds, progress=progress)


def fit_source(source: Any, n: int, degree: Any, *, basis: str, lo: np.ndarray, hi: np.ndarray,
               n_knots: Any = None, weighted: bool = False, robust: str | None = None,
               folds: int = 0, progress: Any = None) -> DistortionModel:
    """:func:`fit_distortion` on a source of sample blocks (validated arguments).

    ``source()`` returns a fresh iterator of ``(measured, truth, weights)`` blocks (float64
    ``(k, 3)``, ``(k, 3)``, ``(k,)`` or None; finite, weights >= 0) holding ``n`` samples in
    all, inside or around the box ``lo, hi``; every pass of the fit calls it again, so files
    larger than memory can be fitted (:func:`clinterp.io.fit_files`). ``degree`` is a
    3-tuple or ``"auto"``.
    """
    if isinstance(degree, str):
        return _select_degree(source, n, basis, lo, hi, n_knots, weighted, robust, folds or 5,
                              progress)
    return _fit_model(source, n, basis, _degree3(degree), lo, hi, n_knots, weighted, robust,
                      folds, progress)


#: the degrees ``degree="auto"`` tries, and how close to the best CV RMS the chosen one must be
AUTO_DEGREES = tuple(range(1, 9))
AUTO_TOLERANCE = 1.05


def _fit_model(source: Any, n: int, basis: str, deg: tuple[int, int, int], lo: np.ndarray,
               hi: np.ndarray, n_knots: Any, weighted: bool, robust: str | None, folds: int,
               progress: Any) -> DistortionModel:
    """One fit of the engine (:mod:`clinterp._calib`) wrapped as a model with its stats."""
    from . import _calib

    knots = None
    if basis == "bspline":
        nk = (DEFAULT_N_KNOTS,) * 3 if n_knots is None else _n_knots3(n_knots)
        knots = tuple(uniform_clamped_knots(float(lo[a]), float(hi[a]), deg[a], nk[a])
                      for a in range(3))
    def displacement() -> Any:
        # in pieces: truth - measured of a whole array would be a copy of its size
        for mb, tb, wb in source():
            for i in range(0, len(mb), 1 << 16):
                j = i + (1 << 16)
                yield mb[i:j], tb[i:j] - mb[i:j], None if wb is None else wb[i:j]

    res = _calib.fit(displacement, n, _calib.Design(basis, deg, lo, hi, knots), 3,
                     robust=robust, folds=folds, what=f"distortion fit ({basis}, degree {deg})",
                     progress=progress)
    before, after = res.before, res.after
    stats = FitStats(
        n_samples=n,
        n_coefficients=res.info.n_coefficients,
        rank=res.info.rank,
        condition=res.info.condition,
        rms_before=before[0],  # type: ignore[arg-type]
        max_before=before[1],  # type: ignore[arg-type]
        rms_before_total=before[2],
        max_before_total=before[3],
        rms_after=after[0],  # type: ignore[arg-type]
        max_after=after[1],  # type: ignore[arg-type]
        rms_after_total=after[2],
        max_after_total=after[3],
        weighted=weighted,
        robust=robust,
        n_downweighted=res.n_downweighted,
        robust_iterations=res.iterations,
        robust_scale=res.scale,
        folds=folds,
        cv_rms=res.cv_rms,
    )
    model = DistortionModel(basis, deg, (lo, hi), res.coefficients.reshape(
        (*_calib.Design(basis, deg, lo, hi, knots).shape, 3)), knots, stats)
    model.solver = res.solver
    return model


@dataclass(frozen=True)
class DegreeScore:
    """One row of ``degree="auto"``'s table (:attr:`DistortionModel.selection`)."""

    degree: int
    n_coefficients: int
    train_rms: float | None
    cv_rms: float | None
    condition: float | None
    note: str = ""


def _select_degree(source: Any, n: int, basis: str, lo: np.ndarray, hi: np.ndarray,
                   n_knots: Any, weighted: bool, robust: str | None, folds: int,
                   progress: Any) -> DistortionModel:
    """Fit every degree of :data:`AUTO_DEGREES` with k-fold CV; keep the smallest degree whose
    CV RMS is within :data:`AUTO_TOLERANCE` of the best."""
    from .errors import FitError

    rows: list[DegreeScore] = []
    models: dict[int, DistortionModel] = {}
    for d in AUTO_DEGREES:
        deg = (d, d, d)
        nk = (DEFAULT_N_KNOTS,) * 3 if n_knots is None else _n_knots3(n_knots)
        m_coef = (d + 1) ** 3 if basis == "bernstein" else int(np.prod([k + d + 1 for k in nk]))
        if n - math.ceil(n / folds) < m_coef:
            rows.append(DegreeScore(d, m_coef, None, None, None,
                                    f"{folds}-fold training sets too small"))
            continue
        try:
            mod = _fit_model(source, n, basis, deg, lo, hi, n_knots, weighted, robust, folds,
                             progress)
        except FitError as exc:
            rows.append(DegreeScore(d, m_coef, None, None, None,
                                    f"rank deficient ({exc.rank} of {m_coef})"))
            continue
        st = mod.stats
        assert st is not None
        rows.append(DegreeScore(d, m_coef, st.rms_after_total, st.cv_rms, st.condition,
                                "" if st.cv_rms is not None else "a fold is rank deficient"))
        models[d] = mod
    scored = [r for r in rows if r.cv_rms is not None]
    if not scored:
        raise FitError(
            f"degree='auto': no degree in {AUTO_DEGREES[0]}..{AUTO_DEGREES[-1]} could be "
            f"cross-validated with {folds} folds on {n} samples",
            n_samples=n, n_coefficients=0)
    best = min(r.cv_rms for r in scored)  # type: ignore[type-var]
    chosen = next(r for r in scored if r.cv_rms <= AUTO_TOLERANCE * best)  # type: ignore
    model = models[chosen.degree]
    model.selection = tuple(rows)
    return model


def _n_knots3(n_knots: Any) -> tuple[int, int, int]:
    if isinstance(n_knots, (tuple, list)):
        if len(n_knots) != 3:
            raise ValueError(f"n_knots must be an int or 3 ints, got {len(n_knots)} values")
        return tuple(check_int(v, f"n_knots[{i}]", 0) for i, v in enumerate(n_knots))  # type: ignore[return-value]
    v = check_int(n_knots, "n_knots", 0)
    return (v, v, v)


# --------------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------------


#: largest ``header`` member of a model file (the JSON text as an npy string, 4 bytes a
#: character): a degree-8 B-spline model with 100 knots per axis needs about 20 kB
MAX_HEADER_BYTES = 16 << 20
#: most coefficients (float64 numbers, 128 MiB) a model file may declare; a fitted model holds
#: far fewer (degree 20 Bernstein: 27,783; the fit's normal equations grow with the square)
MAX_COEFFICIENTS = 1 << 24
#: largest npy header (the dict text) accepted in a member, as numpy's own default
_MAX_NPY_HEADER = 10000


def load_model(path: str | os.PathLike[str] | bytes) -> DistortionModel:
    """Read a model written by :meth:`DistortionModel.save`, validating everything.

    Parameters
    ----------
    path : str, path-like or bytes
        The model file (a regular file), or its contents (:meth:`DistortionModel.to_bytes`).

    Returns
    -------
    DistortionModel

    Raises
    ------
    ModelFileError
        The file is not a clinterp model (another npz, a text file, not a regular file), is
        truncated or corrupted, was written by a newer format version, or its header and
        arrays are inconsistent; ``reason`` says which. Each member's declared type, shape
        and (compressed and uncompressed) size are checked against the header before its data
        is read, so a hostile file costs no more memory than its declared, limited contents:
        the header member at most :data:`MAX_HEADER_BYTES`, the coefficients at most
        :data:`MAX_COEFFICIENTS` float64 numbers.
    FileNotFoundError
        The file does not exist.

    Notes
    -----
    Format 2 (written since clinterp 0.2) stores the displacement field ``D``. Format 1 stored
    the corrected position ``P(x) = x + D(x)``; such a file is converted on load
    (``field="absolute"`` of :class:`DistortionModel`, with ``clamp_rule="point"``, its
    meaning of ``outside="clamp"``) and corrects points as before: float64 results agree with
    format-1 evaluation to rounding (about 1e-16 relative), float32 results are now exact.
    """
    fh: Any
    if isinstance(path, (bytes, bytearray, memoryview)):
        data = bytes(path)
        fh, total = io.BytesIO(data), len(data)
        path = Path("<model bytes>")
    else:
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"model file {path} does not exist")
        fh, total = _open_regular(path)

    def fail(reason: str) -> ModelFileError:
        return ModelFileError(path, reason)

    with fh:
        header, coef = _read_archive(fh, total, fail)
    return _model_from(header, coef, fail)


def _open_regular(path: Path) -> tuple[Any, int]:
    """Open ``path`` for reading if it is a regular file (a FIFO would block, a directory or
    device is no model): ``(file, size)``."""
    try:
        # O_NONBLOCK: opening a FIFO returns at once instead of waiting for a writer
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except IsADirectoryError:
        raise ModelFileError(path, "not a regular file (a directory)") from None
    except OSError as exc:
        raise ModelFileError(path, f"cannot open it ({type(exc).__name__}: {exc})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else
                    "a FIFO" if stat.S_ISFIFO(st.st_mode) else
                    "a socket" if stat.S_ISSOCK(st.st_mode) else "a device or special file")
            raise ModelFileError(path, f"not a regular file ({kind})")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb"), st.st_size
    except BaseException:
        os.close(fd)
        raise


#: what reading a hostile zip or npy member can raise, besides ModelFileError
_READ_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError,
                NotImplementedError, KeyError, struct.error, zlib.error)


def _read_archive(fh: Any, total: int, fail: Any) -> tuple[dict[str, Any], np.ndarray]:
    """The JSON header (validated up to the keys :func:`_model_from` needs) and the
    coefficients of an open model file of ``total`` bytes."""
    magic = fh.read(6)
    fh.seek(0)
    if not magic:
        raise fail("not a clinterp model: the file is empty")
    if magic == b"\x93NUMPY":
        raise fail("not a clinterp model: a single .npy array, not an npz archive")
    if not magic.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        raise fail("not a clinterp model: not an npz archive (foreign or text file)")
    try:
        zf = zipfile.ZipFile(fh)
    except _READ_ERRORS as exc:
        raise fail(f"truncated or corrupted archive ({type(exc).__name__}: {exc})") from None
    with zf:
        infos: dict[str, zipfile.ZipInfo] = {}
        for info in zf.infolist():
            key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            if key in infos:
                raise fail(f"member {key!r} appears more than once")
            infos[key] = info
        names = sorted(infos)
        shown = names if len(names) <= 10 else [*names[:10], f"... {len(names) - 10} more"]
        if "header" not in infos:
            raise fail(f"not a clinterp model: no 'header' member (members: {shown})")
        unexpected = set(names) - {"header", "coefficients"}
        if unexpected:
            extra = sorted(unexpected)
            raise fail(f"unexpected members {extra if len(extra) <= 10 else extra[:10]}")
        for info in infos.values():
            if info.compress_size > total or info.header_offset + info.compress_size > total:
                raise fail(f"member {info.filename!r} claims {info.compress_size} compressed "
                           f"bytes, more than the file holds (truncated or corrupted)")
        raw = _read_member(zf, infos["header"], "header", fail, _check_header_member)
        try:
            header = json.loads(str(raw))
        except (ValueError, RecursionError) as exc:  # JSONDecodeError, int digits, nesting
            raise fail(f"header is not valid JSON ({type(exc).__name__}: {exc})") from None
        header = _check_header(header, fail)
        if "coefficients" not in infos:
            raise fail("no 'coefficients' member")
        shape = header["coefficient_shape"]

        def check_coefficients(got: tuple[int, ...], dtype: np.dtype) -> None:
            if list(got) != shape:
                raise fail(f"coefficients have shape {got}, header says {shape}")
            if (dtype.kind != "f" or dtype.itemsize != 8 or dtype.shape
                    or header["coefficient_dtype"] != "float64"):
                raise fail(f"coefficients must be float64, got {dtype} "
                           f"(header: {header['coefficient_dtype']!r})")

        coef = _read_member(zf, infos["coefficients"], "coefficients", fail,
                            check_coefficients)
    return header, coef


def _check_header_member(shape: tuple[int, ...], dtype: np.dtype) -> None:
    """The ``header`` member: a 0-d unicode string of at most MAX_HEADER_BYTES."""
    if dtype.kind != "U" or shape != ():
        raise ValueError(f"header must be a string, got an array of dtype {dtype}, shape "
                         f"{shape}")
    if dtype.itemsize > MAX_HEADER_BYTES:
        raise ValueError(f"header member declares a string of {dtype.itemsize} bytes: too "
                         f"large (the limit is {MAX_HEADER_BYTES} bytes)")


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, name: str, fail: Any,
                 check: Any) -> np.ndarray:
    """Read the npy member ``info``: its header first, ``check(shape, dtype)`` (raising
    ModelFileError or ValueError) and the member's size against what the header declares,
    then the data, exactly."""
    if not info.filename.endswith(".npy"):
        raise fail(f"member {name!r} is not an npy array (stored as {info.filename!r})")
    if info.is_dir():
        raise fail(f"member {name!r} is a directory entry, not an npy array")

    def corrupted(exc: BaseException) -> ModelFileError:
        return fail(f"member {name!r} is corrupted, truncated or not a plain array "
                    f"({type(exc).__name__}: {exc})")

    try:
        with zf.open(info) as f:
            shape, fortran, dtype, hlen = _npy_header(f, name, fail)
            try:
                check(shape, dtype)
            except ValueError as exc:
                if isinstance(exc, ModelFileError):
                    raise
                raise fail(str(exc)) from None
            count = math.prod(shape)
            nbytes = count * dtype.itemsize
            if info.file_size != hlen + nbytes:
                raise fail(f"member {name!r} holds {info.file_size} bytes, its npy header "
                           f"declares {hlen + nbytes} ({hlen} of header, {nbytes} of data): "
                           "truncated or corrupted")
            data = f.read(nbytes)
            if len(data) != nbytes or f.read(1):  # the last read checks the CRC
                raise fail(f"member {name!r} is truncated ({len(data)} of {nbytes} bytes)")
    except ModelFileError:
        raise
    except _READ_ERRORS as exc:
        raise corrupted(exc) from None
    arr = np.frombuffer(data, dtype=dtype, count=count)
    return arr.reshape(shape, order="F" if fortran else "C")


def _npy_header(f: Any, name: str, fail: Any) -> tuple[tuple[int, ...], bool, np.dtype, int]:
    """Parse the npy header at the start of stream ``f`` without reading any data:
    ``(shape, fortran_order, dtype, header bytes)``."""
    lead = f.read(8)
    if len(lead) < 8 or lead[:6] != b"\x93NUMPY":
        raise fail(f"member {name!r} is not an npy array (no npy magic string)")
    major, minor = lead[6], lead[7]
    if (major, minor) == (1, 0):
        field = f.read(2)
        size = struct.unpack("<H", field)[0] if len(field) == 2 else -1
    elif (major, minor) == (2, 0):
        field = f.read(4)
        size = struct.unpack("<I", field)[0] if len(field) == 4 else -1
    else:
        raise fail(f"member {name!r}: unsupported npy format version {major}.{minor}")
    if not 0 <= size <= _MAX_NPY_HEADER:
        raise fail(f"member {name!r} is not an npy array (header length {size})")
    text = f.read(size)
    if len(text) != size:
        raise fail(f"member {name!r} is truncated (in its npy header)")
    buf = io.BytesIO(lead + field + text)
    fmt = np.lib.format
    try:
        fmt.read_magic(buf)
        reader = fmt.read_array_header_1_0 if major == 1 else fmt.read_array_header_2_0
        shape, fortran, dtype = reader(buf, max_header_size=_MAX_NPY_HEADER)
    except Exception as exc:  # numpy's parser on hostile text: ValueError, TokenError, ...
        raise fail(f"member {name!r} is not an npy array ({type(exc).__name__}: {exc})") \
            from None
    if any(not isinstance(d, int) or d < 0 for d in shape):
        raise fail(f"member {name!r} declares an invalid shape {shape}")
    return tuple(shape), bool(fortran), np.dtype(dtype), len(lead) + len(field) + size


def _check_header(header: Any, fail: Any) -> dict[str, Any]:
    """Checks of the parsed JSON header that come before the coefficients are read."""
    if not isinstance(header, dict):
        raise fail("header is not a JSON object")
    if header.get("format") != FORMAT_NAME:
        raise fail(f"not a clinterp distortion model (format {header.get('format')!r}, "
                   f"expected {FORMAT_NAME!r})")
    version = header.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise fail(f"invalid format_version {version!r}")
    if version > FORMAT_VERSION:
        raise fail(f"format version {version} is newer than this clinterp supports "
                   f"({FORMAT_VERSION}); upgrade clinterp (file written by clinterp "
                   f"{header.get('clinterp_version')!r})")
    required = ["basis", "degree", "box", "knots", "coefficient_shape", "coefficient_dtype",
                "coefficients_sha256", "stats", "clinterp_version"]
    if version >= 2:
        required += ["field", "clamp_rule"]
    missing = [k for k in required if k not in header]
    if missing:
        raise fail(f"header lacks {missing}")
    shape = header["coefficient_shape"]
    if not (isinstance(shape, list) and len(shape) == 4
            and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in shape)):
        raise fail(f"coefficient_shape must be a list of 4 non-negative ints, got {shape!r}")
    if math.prod(shape) > MAX_COEFFICIENTS:
        raise fail(f"coefficient_shape {shape} declares {math.prod(shape)} coefficients, which "
                   f"exceeds the limit of a model file ({MAX_COEFFICIENTS})")
    return header


def _model_from(header: dict[str, Any], coef: np.ndarray, fail: Any) -> DistortionModel:
    """The model of a header checked by :func:`_check_header` and its coefficients."""
    version = header["format_version"]
    coef = coef.astype(np.float64)  # native byte order (files from big-endian machines)
    if _sha(coef) != header["coefficients_sha256"]:
        raise fail("coefficients do not match their checksum (corrupted)")
    box = header["box"]
    if not isinstance(box, dict) or set(box) != {"lo", "hi"}:
        raise fail(f"box must be an object with lo and hi, got {box!r}")
    if version == 1:
        field, clamp_rule = "absolute", "point"
    else:
        field, clamp_rule = header["field"], header["clamp_rule"]
        if field != "displacement":
            raise fail(f"field must be 'displacement' in format {version}, got {field!r}")
        if clamp_rule not in _CLAMP_RULES:
            raise fail(f"clamp_rule must be one of {_CLAMP_RULES}, got {clamp_rule!r}")
    try:
        stats = None if header["stats"] is None else FitStats.from_dict(header["stats"])
        knots = header["knots"]
        if knots is not None and not (isinstance(knots, list) and len(knots) == 3):
            raise ValueError(f"knots must be null or a list of 3 knot vectors, got {knots!r}")
        model = DistortionModel(
            header["basis"], _json_degree(header["degree"]), (box["lo"], box["hi"]), coef,
            knots=None if knots is None else tuple(knots), stats=stats, field=field,
            clamp_rule=clamp_rule,
        )
    except (ValueError, TypeError) as exc:
        raise fail(f"inconsistent or invalid contents: {exc}") from None
    return model


def _json_degree(d: Any) -> tuple[int, int, int]:
    if not (isinstance(d, list) and len(d) == 3
            and all(isinstance(v, int) and not isinstance(v, bool) for v in d)):
        raise ValueError(f"degree must be a list of 3 ints, got {d!r}")
    return (d[0], d[1], d[2])
