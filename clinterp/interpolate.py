"""B-spline construction utilities in the manner of :mod:`scipy.interpolate` (issue 13).

- :func:`design_matrix`: the sparse B-spline design (collocation) matrix, exactly as
  :meth:`scipy.interpolate.BSpline.design_matrix`, with its rows computed by the OpenCL kernel
  ``kernels/interpolate.cl`` (``backend="opencl"``, the default) or by the numpy reference
  :func:`clinterp.reference.interpolate.design_matrix_reference` (``backend="numpy"``).
- :func:`make_interp_spline`: the interpolating B-spline of
  :func:`scipy.interpolate.make_interp_spline` (the same knots, boundary conditions and
  coefficients), returned as a :class:`clinterp.BSpline`.

scipy is optional: :func:`design_matrix` returns a ``scipy.sparse.csr_array`` and needs it;
:func:`make_interp_spline` uses ``scipy.linalg.solve_banded`` / ``scipy.sparse.linalg.spsolve``
when scipy is installed and a dense numpy solve otherwise.
"""

from __future__ import annotations

import operator
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from . import engine
from ._validate import as_real_array, check_backend, check_int, result_dtype
from .reference.bspline import MAX_DEGREE, _local_basis
from .reference.interpolate import (
    _check_design,
    _csr_from_rows,
    _periodic_points,
    _scipy_sparse,
    design_matrix_reference,
    design_rows,
    scipy_interval,
)

if TYPE_CHECKING:  # clinterp.bspline imports this module for BSpline.design_matrix
    from .bspline import BSpline

__all__ = ["design_matrix", "design_matrix_bound", "make_interp_spline"]

#: largest system make_interp_spline solves as a dense matrix when scipy is missing
DENSE_LIMIT = 4000
#: on zero-copy (CPU) devices the kernel writes into fresh arrays of the result (False: into
#: engine.output_pool blocks, which scipy's csr_array then copies)
_OWN_ROWS = True
#: force the numpy solvers even when scipy is installed (tests use it)
_FORCE_NUMPY_SOLVE = False


def design_matrix_bound(k: int, ratio: float = 0.0, pairs: bool = True) -> float:
    """Growth constant ``N`` of the float32 design-matrix kernel: ``|error| <= N * eps32``.

    Derivation (BSPLVB in scipy's form, ``x`` in the base interval, ``u = eps32 / 2``): at
    level ``j`` each value is ``h_m = w_m (x - xa) + w_{m+1} (xb - x)`` with ``w = hh / (xb -
    xa)``; the weights ``(x - xa) / (xb - xa)`` are in ``[0, 1]`` and each previous value
    ``hh`` feeds two terms whose weights sum to 1, so the sum ``S_j`` of the absolute errors of
    level ``j`` obeys ``S_j <= S_{j-1} + (local errors)``, and every value's error is at most
    ``S_k``. Plain float32 knots: each term carries 4 roundings (difference, span, quotient,
    product) and each sum 1, and the values sum to 1: ``S_j <= S_{j-1} + 5u``, so
    ``N = 2.5 k`` (+1 slack). Compensated pairs (knots float32 does not hold): the differences
    carry 2 and the span 3 roundings plus the pairs' own ``u^2 max|t|`` (as in
    ``clinterp.bounds`` ``"bspline_knot_pairs"``): ``S_j <= S_{j-1} + 7u + 16 u^2 R`` with
    ``R = max|t| / h``, ``h`` the shortest non-empty span: ``N = k (3.5 + 4 eps32 R)`` (+1).
    Both assume correctly rounded float32 division (PoCL); OpenCL lets other devices round it
    to 2.5 ulp, which adds up to ``2 k`` to ``N``.

    Parameters
    ----------
    k : int
        Degree.
    ratio : float
        ``R = max|t| / h`` (used with ``pairs``).
    pairs : bool
        The bound of the compensated-pair path (covers the plain one).

    Returns
    -------
    float
        ``N``.
    """
    eps = float(np.finfo(np.float32).eps)
    if pairs:
        return k * (3.5 + 4.0 * eps * ratio) + 1.0
    return 2.5 * k + 1.0


def design_matrix(
    x: ArrayLike,
    t: ArrayLike,
    k: int,
    extrapolate: bool | str = False,
    *,
    backend: str = "opencl",
    device: Any = None,
    chunk: int | None = None,
    stats: dict | None = None,
) -> Any:
    """B-spline design matrix as a CSR sparse array, like
    :meth:`scipy.interpolate.BSpline.design_matrix`.

    Row ``s`` holds the ``k + 1`` basis functions ``N_{i-k..i, k}(x_s)`` that do not vanish on
    the point's knot interval ``i`` (scipy's rule: the largest ``i <= n - 1`` with ``t[i] <= x``,
    at least ``k``), in columns ``i - k .. i``; ``indptr = arange(0, (k+1) m + 1, k+1)``.

    Parameters
    ----------
    x : array_like, shape (m,) or scalar
        Points, finite, in any order (a scalar is one point, one row, as in scipy).
    t : array_like, shape (n + k + 1,)
        Knots, non-decreasing; checked like :class:`clinterp.BSpline`'s (finite, at least
        ``2k + 2``, multiplicity at most ``k + 1``, ``t[k] < t[n]``), a little stricter than
        scipy, which accepts higher multiplicities.
    k : int
        Degree, ``0 <= k <= 25``.
    extrapolate : bool or "periodic"
        False (scipy's default): a point outside the base interval ``[t[k], t[n]]`` raises
        ValueError; True: the end pieces extend; "periodic": points are mapped into the base
        interval first (``t[k] + (x - t[k]) mod (t[n] - t[k])``, in float64), as scipy.
    backend : {"opencl", "numpy"}
        The kernel or the numpy reference.
    device : optional
        OpenCL device (see :func:`clinterp.engine.get_runtime`).
    chunk : int, optional
        Points per kernel launch (results do not depend on it).
    stats : dict, optional
        Filled by :func:`clinterp.engine.launch` (``kernel_s``, ``chunks``, ``chunk``).

    Returns
    -------
    scipy.sparse.csr_array
        Shape ``(m, n)``, ``n = len(t) - k - 1``; data float64, or float32 for float32 ``x``
        (scipy always returns float64); indices and indptr int32 (int64 from ``2**31 - 1``
        non-zeros on), as scipy.

    Raises
    ------
    ImportError
        scipy is not installed (``pip install 'clinterp[bench]'``).
    ValueError, TypeError
        Bad arguments, before any work.

    Notes
    -----
    Accuracy against scipy on the same inputs (float32 ``x`` promoted to float64): float64
    data within a few ulp of 1 (identical algorithm; the tests hold it to ``1e-15``), the
    indices identical. float32 on the base interval: ``|error| <= N eps32`` with ``N`` from
    :func:`design_matrix_bound` (``2.5 k + 1`` for knots float32 holds exactly, else
    ``k (3.5 + 4 eps32 R) + 1`` with the knots as compensated float32 pairs, ``R = max|t| / h``);
    the intervals, hence the indices, are scipy's exactly. Outside the base interval
    (``extrapolate=True``) the weights leave ``[0, 1]`` and no such bound holds.

    Where the rule above lands a point on an empty interval (``x >= t[n]`` with
    ``t[n-1] == t[n]``, ``x < t[k]`` with ``t[k] == t[k+1]``), its row is zero, as in scipy.

    Examples
    --------
    >>> from clinterp.interpolate import design_matrix
    >>> design_matrix([1, 2, 3, 4], [-1, 0, 1, 2, 3, 4, 5, 6], 2, backend="numpy").toarray()
    array([[0.5, 0.5, 0. , 0. , 0. ],
           [0. , 0.5, 0.5, 0. , 0. ],
           [0. , 0. , 0.5, 0.5, 0. ],
           [0. , 0. , 0. , 0.5, 0.5]])
    """
    be = check_backend(backend)
    x, t, k, ext = _check_design(x, t, k, extrapolate)
    if chunk is not None:
        chunk = check_int(chunk, "chunk", 1)
    _scipy_sparse()
    if be == "numpy":
        return design_matrix_reference(x, t, k, ext)
    from .bspline import _knot_pairs, _search_table

    dt = x.dtype
    rt = engine.get_runtime(device)
    rt.check_dtype(dt)
    n = t.size - k - 1
    xs = _periodic_points(x, t, k).astype(dt) if ext == "periodic" else x
    if xs.size == 0:
        if stats is not None:
            stats.update(kernel_s=0.0, chunks=0, chunk=0)
        return _csr_from_rows(np.zeros((0, k + 1), dt), np.zeros(0, np.int64), n)
    lay = rt.layout("design_rows", dt)
    defines = {"K": k, "PPI": lay.lanes}
    if dt == np.float64:
        tr = np.ascontiguousarray(t)
        tv, knots = tr, [tr]
    else:  # compensated pairs (kernels/interpolate.cl), as clinterp.bspline
        thi, tlo, tv = _knot_pairs(t)
        tr = np.ascontiguousarray(thi)
        pairs = bool(tlo.any())
        defines["DM_PAIRS"] = int(pairs)
        knots = [tr, np.ascontiguousarray(tlo)] if pairs else [tr]
    # scipy's interval rule: boundaries t[k+1 .. n-1], no skipping of empty intervals
    tab, win, inv = _search_table(tv, k, k, n - 1, dt, origin=float(tr[k]))
    prog = rt.program("interpolate", dt, defines)
    m = xs.size
    own = rt.zero_copy and _OWN_ROWS
    if own:
        # the kernel writes into arrays of our own: scipy's csr_array copies arrays that are
        # views of a larger block (scipy._lib._util._prune_array), as engine.output_pool's are
        rows = [np.empty((m, k + 1), dt), np.empty((m, k + 1), np.int32)]
        inouts, outputs = rows, []
    else:
        inouts, outputs = [], [((k + 1,), dt), ((k + 1,), np.int32)]
    out = engine.launch(
        rt,
        prog,
        "design_rows",
        n=m,
        inputs=[np.ascontiguousarray(xs)],
        inouts=inouts,
        outputs=outputs,
        consts=[*knots, tab],
        scalars=[np.int32(tab.size), np.int32(win), dt.type(tr[k]), inv],
        chunk=chunk,
        points_per_item=defines["PPI"],
        local_size=lay.local_size,
        private_bytes=2 * (k + 2) * lay.lanes * dt.itemsize,  # h and hh
        stats=stats,
    )
    data, cols = inouts if own else out
    return _csr_from_rows(data, cols, n)


# --------------------------------------------------------------------------- make_interp_spline


def _not_a_knot(x: np.ndarray, k: int) -> np.ndarray:
    """scipy's knots for not-a-knot interpolation (de Boor XIII(12)): the data sites less the
    ``(k+1)/2`` next to each end for odd ``k``; for even ``k`` the midpoints less ``k/2`` at
    each end; the ends repeated ``k + 1`` times."""
    if k % 2 == 1:
        k2 = (k + 1) // 2
        inner = x.copy()
    else:
        k2 = k // 2
        inner = (x[1:] + x[:-1]) / 2
    inner = inner[k2:-k2]
    return np.r_[(x[0],) * (k + 1), inner, (x[-1],) * (k + 1)]


def _augknt(x: np.ndarray, k: int) -> np.ndarray:
    """The data sites with both ends repeated ``k`` more times (scipy's knots when boundary
    derivatives are given)."""
    return np.r_[(x[0],) * k, x, (x[-1],) * k]


def _periodic_knots(x: np.ndarray, k: int) -> np.ndarray:
    """scipy's periodic knots: the data sites (for even ``k`` the interior ones moved back by
    half a step) continued by ``k`` periodic steps on each side."""
    xc = np.copy(x)
    n = len(xc)
    if k % 2 == 0:
        dx = np.diff(xc)
        xc[1:-1] -= dx[:-1] / 2
    dx = np.diff(xc)
    t = np.zeros(n + 2 * k)
    t[k:-k] = xc
    for i in range(k):
        t[k - i - 1] = t[k - i] - dx[-(i % (n - 1)) - 1]
        t[-k + i] = t[-k + i - 1] + dx[i % (n - 1)]
    return t


def _parse_bc(bc_type: Any) -> tuple[Any, Any, bool]:
    """(left spec, right spec, periodic) from ``bc_type``."""
    if bc_type is None:
        return None, None, False
    if isinstance(bc_type, str):
        if bc_type == "not-a-knot":
            return None, None, False
        if bc_type == "periodic":
            return None, None, True
        if bc_type in ("clamped", "natural"):
            return bc_type, bc_type, False
        raise ValueError(
            "bc_type must be None, 'not-a-knot', 'clamped', 'natural', 'periodic' or a pair "
            f"(left, right) of such strings or lists of (order, value), got {bc_type!r}"
        )
    try:
        left, right = bc_type
    except (TypeError, ValueError):
        raise ValueError(
            "bc_type must be None, a string or a pair (left, right) of boundary conditions, "
            f"got {bc_type!r}"
        ) from None
    return left, right, False


def _deriv_spec(
    spec: Any, vshape: tuple[int, ...], k: int, side: str
) -> tuple[list[int], list[np.ndarray]]:
    """Orders and values of one end's conditions (values broadcast to the value shape)."""
    if spec is None:
        return [], []
    if isinstance(spec, str):
        if spec == "clamped":
            return [1], [np.zeros(vshape)]
        if spec == "natural":
            return [2], [np.zeros(vshape)]
        raise ValueError(
            f"unknown {side} boundary condition {spec!r}: expected 'clamped', 'natural', None "
            "or a list of (order, value) pairs"
        )
    try:
        pairs = [tuple(p) for p in spec]
        if any(len(p) != 2 for p in pairs):
            raise ValueError
    except (TypeError, ValueError):
        raise ValueError(
            f"the {side} boundary condition must be a list of (order, value) pairs, got {spec!r}"
        ) from None
    ords, vals = [], []
    for nu, val in pairs:
        nu = check_int(nu, f"derivative order of the {side} boundary condition", 0, k)
        v = np.asarray(val, dtype=np.float64)
        try:
            v = np.broadcast_to(v, vshape)
        except ValueError:
            raise ValueError(
                f"the {side} boundary value of order {nu} has shape {v.shape}, which does not "
                f"broadcast to the value shape {vshape} of y"
            ) from None
        ords.append(nu)
        vals.append(v)
    return ords, vals


def _scipy_linalg() -> Any:
    if _FORCE_NUMPY_SOLVE:
        return None
    try:
        import scipy.linalg
        import scipy.sparse.linalg
    except ImportError:
        return None
    return scipy


def _dense_limit_check(size: int) -> None:
    if size > DENSE_LIMIT:
        raise ImportError(
            f"make_interp_spline solves a system of {size} unknowns; without scipy it uses a "
            f"dense solve, limited to {DENSE_LIMIT}. Install scipy (`pip install "
            "'clinterp[bench]'`) for the banded solver"
        )


def _solve_rows(vals: np.ndarray, first: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve ``A c = rhs`` where row ``r`` of ``A`` holds ``vals[r]`` in columns
    ``first[r] .. first[r] + k`` (a banded matrix): LAPACK ``gbsv`` through
    ``scipy.linalg.solve_banded`` (partial pivoting), or a dense ``numpy.linalg.solve``."""
    size, k1 = vals.shape
    rows = np.arange(size)[:, None]
    cols = first[:, None] + np.arange(k1)[None, :]
    sp = _scipy_linalg()
    if sp is not None:
        kl = max(int((rows - cols).max()), 0)
        ku = max(int((cols - rows).max()), 0)
        ab = np.zeros((kl + ku + 1, size))
        np.add.at(ab, (ku + rows - cols, np.broadcast_to(cols, vals.shape)), vals)
        try:
            return sp.linalg.solve_banded((kl, ku), ab, rhs, check_finite=False)
        except np.linalg.LinAlgError:
            raise np.linalg.LinAlgError("the collocation matrix is singular") from None
    _dense_limit_check(size)
    a = np.zeros((size, size))
    np.add.at(a, (np.broadcast_to(rows, vals.shape), cols), vals)
    try:
        return np.linalg.solve(a, rhs)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError("the collocation matrix is singular") from None


def _periodic_coefficients(x: np.ndarray, y2: np.ndarray, t: np.ndarray, k: int) -> np.ndarray:
    """Coefficients of scipy's periodic interpolant: with the periodic knots, ``c[j + n-1] =
    c[j]`` (scipy's ``_make_periodic_spline``), so the ``n - 1`` distinct coefficients solve the
    cyclic collocation system at ``x[:-1]`` (rows with ``k + 1`` entries, columns mod ``n - 1``);
    scipy.sparse.linalg.spsolve (SuperLU) or a dense numpy solve."""
    n = x.size
    p = n - 1
    nt = n + k - 1
    vals, first = design_rows(t, k, x[:-1])
    cols = (first[:, None] + np.arange(k + 1)[None, :]) % p
    rows = np.broadcast_to(np.arange(p)[:, None], cols.shape)
    sp = _scipy_linalg()
    if sp is not None:
        a = sp.sparse.csr_array(
            (vals.reshape(-1), (rows.reshape(-1), cols.reshape(-1))), shape=(p, p)
        )
        with warnings.catch_warnings():
            warnings.simplefilter("error", sp.sparse.linalg.MatrixRankWarning)
            try:
                sol = sp.sparse.linalg.spsolve(a.tocsc(), y2[:-1])
            except sp.sparse.linalg.MatrixRankWarning:
                raise np.linalg.LinAlgError("the periodic collocation matrix is singular") from None
        sol = np.asarray(sol).reshape(p, -1)
    else:
        _dense_limit_check(p)
        a = np.zeros((p, p))
        np.add.at(a, (rows, cols), vals)
        try:
            sol = np.linalg.solve(a, y2[:-1])
        except np.linalg.LinAlgError:
            raise np.linalg.LinAlgError("the periodic collocation matrix is singular") from None
    return sol[np.arange(nt) % p]


def _spline(
    t: np.ndarray, c: np.ndarray, k: int, extrapolate: bool | str, backend: str, device: Any
) -> BSpline:
    from .bspline import BSpline

    return BSpline(t, c, k, extrapolate, backend=backend, device=device)


def make_interp_spline(
    x: ArrayLike,
    y: ArrayLike,
    k: int = 3,
    t: ArrayLike | None = None,
    bc_type: Any = None,
    axis: int = 0,
    check_finite: bool = True,
    *,
    backend: str = "opencl",
    device: Any = None,
) -> BSpline:
    """Interpolating B-spline of degree ``k``, like :func:`scipy.interpolate.make_interp_spline`.

    The knots and boundary conditions are scipy's, and the coefficients solve the same
    collocation system (in float64), so ``t`` is identical to scipy's and ``c`` agrees to
    rounding (about 1e-15 relative for well-conditioned systems).

    Parameters
    ----------
    x : array_like, shape (n,)
        Abscissas, finite, strictly increasing, ``n >= 2``.
    y : array_like, shape (..., n, ...)
        Ordinates; axis ``axis`` runs along ``x``.
    k : int
        Degree, ``0 <= k <= 25`` (default cubic).
    t : array_like, shape (nt + k + 1,), optional
        Knots; default: not-a-knot knots (scipy's ``_not_a_knot``: for even ``k`` the
        midpoints rule) without boundary derivatives, the data sites with ends of multiplicity
        ``k + 1`` with them, scipy's periodic knots for ``bc_type="periodic"``. With given knots,
        ``nt - n`` must equal the number of boundary derivatives.
    bc_type : None, str or (left, right)
        None or "not-a-knot": no boundary derivatives; "clamped": first derivatives 0 at both
        ends; "natural": second derivatives 0; "periodic": a periodic interpolant (``y[0]`` must
        equal ``y[-1]``; the spline has ``extrapolate="periodic"``); a pair ``(left, right)``,
        each None, "clamped", "natural" or a list of ``(order, value)`` such as ``[(1, 0.0)]``
        or ``[(2, 0.0)]`` (values broadcast to the value shape ``y.shape`` less ``axis``).
    axis : int
        Interpolation axis of ``y``.
    check_finite : bool
        Reject NaN and infinities in ``x``, ``y`` and ``t``.
    backend, device
        Default backend and device of the returned :class:`clinterp.BSpline`.

    Returns
    -------
    clinterp.BSpline
        Knots ``t`` (float64), coefficients of shape ``(nt,) + value shape`` with the value
        shape ``y.shape`` less ``axis`` (scipy keeps the axis in ``BSpline.axis`` and puts the
        points there on evaluation; this spline's results are ``x.shape + value shape``, i.e.
        scipy's moved to axis 0). ``c`` is float32 for float32 ``y`` (solved in float64,
        rounded once), else float64.

    Raises
    ------
    ValueError, TypeError
        Bad arguments (before the solve), naming the argument and the shapes or values.
    numpy.linalg.LinAlgError
        The collocation matrix is singular (Schoenberg-Whitney fails for the given ``t``).

    Notes
    -----
    The banded system is solved with ``scipy.linalg.solve_banded`` (LAPACK ``gbsv``, the
    solver scipy's own function calls) when scipy is installed, else densely with
    ``numpy.linalg.solve`` (up to :data:`DENSE_LIMIT` unknowns). The periodic system is
    reduced to its ``n - 1`` distinct coefficients (cyclic rows) and solved with
    ``scipy.sparse.linalg.spsolve`` (or densely); scipy solves the same interpolant with the
    Woodbury formula.

    ``k = 0``: scipy's knots ``x`` plus a repeated last site give an empty last interval, which
    :class:`clinterp.BSpline` rejects (a knot of multiplicity above ``k + 1``); the spline
    returned has knots ``x`` and coefficients ``y[:-1]``: scipy's function on
    ``[x[0], x[-1])``, while at ``x[-1]`` and beyond it gives ``y[-2]`` (scipy: ``y[-1]``).
    ``k = 1`` (without ``t``): knots ``x`` with doubled ends, ``c = y``, as scipy (for
    ``bc_type="periodic"`` too, with ``extrapolate=True``, as scipy).

    Examples
    --------
    >>> import numpy as np
    >>> from clinterp.interpolate import make_interp_spline
    >>> x = np.linspace(0, 3, 7)
    >>> s = make_interp_spline(x, x**3, bc_type="natural", backend="numpy")
    >>> bool(np.allclose(s(x), x**3))
    True
    """
    deriv_l, deriv_r, periodic = _parse_bc(bc_type)
    be = check_backend(backend)
    if not isinstance(check_finite, (bool, np.bool_)):
        raise TypeError(f"check_finite must be True or False, got {check_finite!r}")
    k = check_int(k, "k", 0, MAX_DEGREE)
    x = as_real_array(x, "x", dtype=np.float64, ndim=1, finite=bool(check_finite))
    y = as_real_array(y, "y", min_ndim=1, finite=bool(check_finite))
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)):
        raise TypeError(f"axis must be an integer, got {axis!r} ({type(axis).__name__})")
    axis = operator.index(axis)
    if not -y.ndim <= axis < y.ndim:
        raise ValueError(f"axis {axis} is out of bounds for y of shape {y.shape} ({y.ndim}-D)")
    cdt = result_dtype(y)
    y = np.moveaxis(y, axis, 0)
    vshape = y.shape[1:]
    if x.size != y.shape[0]:
        raise ValueError(
            f"shapes of x {x.shape} and y {y.shape} (interpolation axis moved first) are "
            f"incompatible: y needs {x.size} entries along axis {axis}"
        )
    if x.size < 2:
        raise ValueError(f"x must have at least 2 points, got {x.size}")
    d = np.diff(x)
    if (d <= 0).any():
        i = int(np.argmax(d <= 0))
        raise ValueError(
            f"x must be strictly increasing: x[{i}]={x[i]} >= x[{i + 1}]={x[i + 1]}"
        )
    y64 = y.astype(np.float64)
    if periodic and not np.allclose(y64[0], y64[-1], atol=1e-15):
        raise ValueError(
            "bc_type='periodic' needs y[0] == y[-1] along the axis (to 1e-15), got "
            f"{y64[0]!r} and {y64[-1]!r}"
        )

    if k == 0:
        if t is not None or deriv_l is not None or deriv_r is not None:
            raise ValueError("k=0 takes no t and no boundary conditions (t and bc_type None)")
        return _spline(x.copy(), y[:-1].astype(cdt), 0, True, be, device)
    if k == 1 and t is None:
        if deriv_l is not None or deriv_r is not None:
            raise ValueError("k=1 takes no boundary derivatives (bc_type None)")
        return _spline(np.r_[x[0], x, x[-1]], np.array(y, dtype=cdt), 1, True, be, device)
    if periodic and t is not None:
        raise ValueError("t cannot be given with bc_type='periodic' (the knots are periodic)")
    if t is None:
        if periodic:
            t = _periodic_knots(x, k)
        elif deriv_l is None and deriv_r is None:
            if x.size < k + 1:
                raise ValueError(
                    f"not-a-knot interpolation of degree k={k} needs at least k+1 = {k + 1} "
                    f"points, got len(x)={x.size}"
                )
            t = _not_a_knot(x, k)
        else:
            t = _augknt(x, k)
    t = as_real_array(t, "t", dtype=np.float64, ndim=1, finite=bool(check_finite))
    dt_ = np.diff(t)
    if (dt_ < 0).any():
        i = int(np.argmax(dt_ < 0))
        raise ValueError(f"knots t must be non-decreasing: t[{i}]={t[i]} > t[{i + 1}]={t[i + 1]}")
    if t.size < x.size + k + 1:
        raise ValueError(
            f"got {t.size} knots, need at least len(x) + k + 1 = {x.size + k + 1}"
        )
    nt = t.size - k - 1
    if x[0] < t[k] or x[-1] > t[nt]:
        raise ValueError(
            f"x must lie in the base interval [t[k], t[n]] = [{t[k]}, {t[nt]}] of the knots, "
            f"got x in [{x[0]}, {x[-1]}]"
        )
    if periodic:
        c = _periodic_coefficients(x, y64.reshape(x.size, -1), t, k)
        return _spline(t, c.reshape((nt, *vshape)).astype(cdt), k, "periodic", be, device)

    ords_l, vals_l = _deriv_spec(deriv_l, vshape, k, "left")
    ords_r, vals_r = _deriv_spec(deriv_r, vshape, k, "right")
    nl, nr = len(ords_l), len(ords_r)
    if nt - x.size != nl + nr:
        raise ValueError(
            f"the number of boundary derivatives does not match: {nt} coefficients for "
            f"{x.size} points need {nt - x.size}, got {nl} (left) + {nr} (right)"
        )
    dim = int(np.prod(vshape, dtype=np.int64))
    if y.size == 0:
        return _spline(t, np.zeros((nt, *vshape), dtype=cdt), k, True, be, device)
    vals, first = design_rows(t, k, x)
    blocks_v, blocks_f = [], []
    for ords, xe in ((ords_l, x[0]), (ords_r, x[-1])):
        ie = scipy_interval(t, k, np.array([xe]))
        rows = [_local_basis(t, k, np.array([xe]), ie, nu)[0] for nu in ords]
        blocks_v.append(np.array(rows).reshape(len(ords), k + 1))
        blocks_f.append(np.full(len(ords), int(ie[0]) - k))
    a_vals = np.concatenate([blocks_v[0], vals, blocks_v[1]])
    a_first = np.concatenate([blocks_f[0], first, blocks_f[1]])
    rhs = np.empty((nt, dim))
    if nl:
        rhs[:nl] = np.array(vals_l).reshape(nl, dim)
    rhs[nl : nt - nr] = y64.reshape(x.size, dim)
    if nr:
        rhs[nt - nr :] = np.array(vals_r).reshape(nr, dim)
    c = _solve_rows(a_vals, a_first, rhs)
    return _spline(t, c.reshape((nt, *vshape)).astype(cdt), k, True, be, device)
