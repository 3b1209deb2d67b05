"""float32 / float64 error bounds of every clinterp evaluator, with their derivations.

A result ``a`` is accepted against the oracle ``e`` (computed in float64 from the same, already
rounded, inputs) when ``|a - e| <= growth * eps(dtype) * scale``, where ``scale`` is the
magnitude that bounds the intermediate values (for convex-combination algorithms: ``max |c|``)
and ``growth`` is the error-growth constant derived for the algorithm (documented beside each
entry). float64 must stay within about 1e-12 relative, i.e. growth * 2.2e-16 <= 1e-12.

The tests hold every kernel and the numpy reference to these bounds (``tests/_tol.py``), and
:mod:`clinterp.selfcheck` holds a device to them; the README's "Precision" table summarises
them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["EPS", "GROWTH", "bound"]

EPS = {np.dtype(np.float32): float(np.finfo(np.float32).eps),
       np.dtype(np.float64): float(np.finfo(np.float64).eps)}

#: growth(**params) per algorithm; each entry says where its bound comes from
GROWTH: dict[str, Callable[..., float]] = {}

# de Casteljau (reference and kernels/bezier.cl), degree N, u = fl(1 - x), b_j <- u b_j + x b_{j+1}
# (one FMA or a product and a sum). The value is sum_k c_k * (product of N factors u or x along
# each path of the triangle); each factor brings at most 3 roundings (u itself, the product, the
# sum), so |error| <= gamma_{3N} sum_k |c_k| |B_k|(|u|, |x|) <= 3N (eps/2) max|c| (|x| + |1-x|)^N,
# to first order, plus the final rounding of hodograph coefficients (eps/2 each). Scale: max|c| on
# [0, 1] (times (|x| + |1-x|)^N outside).
GROWTH["bezier"] = lambda degree: 1.5 * degree + 1.0
# explicit sum over the basis (reference.bernstein_evaluate): each basis value is built with at
# most 3N roundings as above, then the (N+1)-term dot product adds at most N: gamma_{4N}.
GROWTH["bernstein_sum"] = lambda degree: 2.0 * degree + 1.0
# de Boor (reference and kernels/bspline.cl), degree k, on the base interval. Each level is
# d' = d0 + a (d1 - d0) with a = (x - t_j) / (t_{j+k+1-r} - t_j) in [0, 1] (t_j <= x <= the upper
# knot), so all d stay within M = max|c| and earlier errors propagate with weight (1-a) + a = 1.
# Local error of a level: a carries <= 3 roundings (two differences, one quotient), d1 - d0 and the
# product one each (weighted by a|d1 - d0| <= 2M), the sum one (weighted by |d'| <= M):
# <= (5 * 2 + 1) u M = 11 u M. k levels: 11 k u M; a derivative's coefficients (formed in float64
# from the same inputs, rounded once) add u M. With u = eps/2: 5.5 k + 0.5 (+ 1 slack for the
# second-order terms). Scale: max|c| of the evaluated (derivative) spline.
GROWTH["bspline"] = lambda k: 5.5 * k + 1.5
# de Boor in float32 with the knots as compensated pairs (kernels/bspline.cl, BSP_PAIRS=1; knots
# that float32 does not hold exactly), against float64 with the float64 knots, u = eps/2, T =
# max|t|, h = the shortest non-empty span of the base interval, ``ratio`` R = T / h. A pair
# (hi, lo) = (fl32(t), fl32(t - hi)) has |lo| <= u T and hi + lo = t + delta, |delta| <= u|lo| <=
# u^2 T. The interval search compares ((x - hi) - lo) >= 0, exact for the pair, and no float32 x
# lies strictly between t and hi + lo: every point gets its float64 interval. For a = num / den,
# num = (x - hi_j) - lo_j, den = (hi_a - hi_j) + (lo_a - lo_j), with den >= h (it spans the
# point's non-empty interval) and a in [0, 1]: delta moves num by <= u^2 T and den by <= 2 u^2 T:
# |da| <= 3 u^2 T / den; num's two roundings <= u|x - hi_j| + u|num| <= 2u|num| + u^2 T; den's
# three <= u(den + 2uT) + 2 u^2 T + u den = 2u den + 4 u^2 T; the quotient u a. So
# |da| <= 5u a + 8 u^2 R. Per level (as for "bspline", the d-differences weigh
# 2M): 2M (5u + 8 u^2 R) + 2 * 2M u + M u = (15 + 16 u R) u M; k levels plus the derivative's
# rounded coefficients (u M) and 1 slack: k (7.5 + 4 eps R) + 1.5 in units of eps M. With lo = 0
# (knots exact in float32: the host compiles the plain path) "bspline" applies. Scale: max|c| of
# the evaluated (derivative) spline.
GROWTH["bspline_knot_pairs"] = lambda k, ratio: (
    k * (7.5 + 4 * EPS[np.dtype(np.float32)] * ratio) + 1.5
)
# N-linear on a rectilinear grid (reference.linear.grid_interpolate and kernels/grid.cl), N axes.
# Per axis t = (x - a_i) / (a_{i+1} - a_i) (kernel: (x - a_i) * rh_i, rh_i rounded once): <= 3
# roundings, |dt| <= 3u|t|. Level k: v = fl(1 - t) A + t B. With T = max(|t| + |1-t|) (1 inside
# the grid), |A|, |B| <= T^(k-1) M, M = max|values|: earlier errors propagate with weight
# |1-t| + |t| <= T; dt costs |dt| |B - A| <= 6u T^k M; fl(1-t), the two products and the sum cost
# <= (2 + 1 + 1) u T^k M. Local 10 u T^k M, summed over N levels: 10 N u T^N M = 5 N eps T^N M
# (+ 1 slack for second-order terms). Scale: max|values|; T from the evaluated points.
GROWTH["grid_linear"] = lambda ndim, T=1.0: (5.0 * ndim + 1.0) * T**ndim
# Barycentric coordinates (kernels/barycentric.cl), n-simplex: lambda_r = sum_j W_rj q_j with
# q = (fl(p - c), 1), W the float64 inverse of the centred system rounded once. W: u, q: u, the
# (n+1)-term dot product: (n+1) u, each relative to S_r = sum_j |W_rj| |q_j|: (n+3) u S_r
# = (n+3)/2 eps S_r (+ 1 slack). Scale: max_r S_r.
GROWTH["barycentric_coords"] = lambda n: 0.5 * (n + 3) + 1.0
# Barycentric interpolation sum_r lambda_r A_r: the coordinate errors (n+3) u S_r weighted by
# |A_r|, plus the (n+1)-term dot product (n+1) u sum |lambda_r| |A_r| <= (n+1) u sum S_r |A_r|:
# (2n+4) u sum_r S_r |A_r| = (n+2) eps (+ 1 slack). Scale: max over points and components of
# sum_r S_r |A_r|.
GROWTH["barycentric_interp"] = lambda n: n + 3.0
# Distortion correction in float32 (DistortionModel.correct -> kernels/tensor.cl), x + D(x) with
# the local coordinate x - lo taken from lo split into two float32 numbers (exact to an ulp of
# x - lo), D evaluated in float32 (error <= GROWTH["tensor_bernstein"] * eps * max|c| by the
# derivation below, in practice a few eps * max|D|), then one float32 addition. Against the
# float64 correction c of the same float32 points, the result is fl32(c + dD) with |dD| far
# below an ulp of c wherever |c| >> |D|, so it is within one ulp of fl32(c); where a
# coordinate is near 0, within ulp/2 + 8 eps32 max|D| of c (issue 9's target, see
# assert_float32_correction).
# Tensor-product Bernstein (reference.tensor / kernels/tensor.cl), N axes, degrees d_a, dsum = sum
# d_a, u = eps/2. Scale S = max|c| * max over points of prod_a sum_k |B_{d_a,k}(u_a)| (= max|c|
# in the box; (|u|+|1-u|)^d_a per axis outside). (1) u = (x - lo)/(hi - lo): 3 roundings, plus
# 2R if lo, hi are rounded to the dtype (R = max(|lo|,|hi|)/(hi-lo), ``ratio``); |u| <= 1.5 for
# the points tested: |du| <= (4.5 + 2R) u; |dP/du_a| <= 2 d_a S. (2) the triangle
# b_k = w b_k + u b_{k-1}: w = 1-u (1) and product + FMA (2) per level, d_a levels: 3 d_a u on the
# sums of |path products|, i.e. relative to S. (3) the axis-by-axis contraction, K_a = d_a + 1
# FMAs per level: sum_a K_a u relative to sum_I |c_I| prod|B| <= S. Sum:
# sum_a (2 d_a (4.5 + 2R) + 3 d_a + d_a + 1) u = (dsum (13 + 4R) + N) eps/2 (+1 slack).
GROWTH["tensor_bernstein"] = lambda ndim, dsum, ratio: 0.5 * (dsum * (13 + 4 * ratio) + ndim) + 1
# Tensor-product B-spline with knots float32 cannot hold (kernels/tensor.cl TBS_PAIRS: knots as
# pairs hi + lo, as in "bspline_knot_pairs"), against float64 with the float64 knots. As for
# "tensor_bspline" below, but each x - t is (x - t_hi) - t_lo: two roundings instead of one
# (relative to |x - t| <= rho den) and the pair's own error u^2 T, T = max|t|; per level
# (5 + 6 rho) u + 8 u^2 R with R = T / (smallest knot span). Sum over the axes' levels, plus the
# contraction: (ksum (6 + 6 rho) + N) u + 8 ksum u^2 R = 0.5 (ksum (6 + 6 rho) + N) eps
# + 2 ksum eps^2 R (+1 slack). Scale: max|c| (times the bases' growth outside).
GROWTH["tensor_bspline_pairs"] = lambda ndim, ksum, ratio, R: (
    0.5 * (ksum * (6 + 6 * ratio) + ndim) + 2 * ksum * EPS[np.dtype(np.float32)] * R + 1
)
# Tensor-product B-spline (reference.tensor / kernels/tensor.cl), degrees k_a, ksum = sum k_a,
# exact float32 knots. Scale S = max|c| * max over points of prod_a sum_j |N_{j,k_a}(x_a)|. Per
# axis, de Boor's BSPLVB triangle, k_a levels; per level left/right = x - t (1 each, relative to
# |x - t| <= rho * den, rho = ``ratio`` = 1 + (distance outside the base interval) / (smallest
# knot span), 1 inside), den = right + left (1 + 2 rho), the division (1), the FMA (1) and
# left * tmp (1): (3 + 4 rho) u per level relative to the path sums. Contraction: K_a FMAs per
# axis. Sum: sum_a (k_a (3 + 4 rho) + k_a + 1) u = (ksum (4 + 4 rho) + N) eps/2 (+1 slack).
GROWTH["tensor_bspline"] = lambda ndim, ksum, ratio: 0.5 * (ksum * (4 + 4 * ratio) + ndim) + 1


def bound(kind: str, dtype: Any, scale: float, **params: float) -> float:
    """Absolute error bound for algorithm ``kind`` in ``dtype`` at magnitude ``scale``.

    Parameters
    ----------
    kind : str
        A key of :data:`GROWTH`.
    dtype : dtype
        float32 or float64.
    scale : float
        The magnitude the entry's derivation names (for most, ``max|c|``).
    **params
        The growth constant's parameters (degree, dimensions, ratios).
    """
    g = GROWTH[kind](**params)
    return g * EPS[np.dtype(dtype)] * max(float(scale), np.finfo(np.float64).tiny)
