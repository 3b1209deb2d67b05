/* Tensor-product Bernstein and B-spline polynomials (owner: clinterp/tensor.py).
 *
 * P(u) = sum_{i0..i(N-1)} c[i0, .., i(N-1), v] A_i0(u_0) ... A_i(N-1)(u_(N-1)),  N = NDIM in 1..4,
 * NV value components, coefficients row-major (K0, .., K(N-1), NV).
 *
 * tensor_bernstein: LANES points per work-item, held in the lanes of real vectors (float16 /
 * double8 by default), so every arithmetic statement below is one SIMD instruction over LANES
 * points. The per-axis Bernstein values come from the triangular recurrence (no powers, no
 * binomials); the sum is contracted axis by axis, innermost (last) axis first, with compile-time
 * loop bounds; each coefficient is a scalar uniform across the lanes (read from global memory).
 *
 * Compile-time constants: NDIM, D0..D3 (degree per axis; unused axes 0), NV, LANES (points per
 * work-item: 1, 2, 4, 8 or 16). Scalars (uniform branches, so one build serves every rule):
 * outside (a code of common.h; "raise" is checked on the host) and count (write flags[i] = point
 * i is outside).
 *
 * Points arrive as x of shape (n, NDIM) (AoS): a full item loads its LANES*NDIM contiguous values
 * with NDIM vector loads and de-interleaves them with swizzles. Measured on 2 cores (PoCL 3,
 * AVX-512), 3-D degree 5, 3 outputs: kernel-only float32 ~185 M points/s for this layout and
 * the same for separate x/y/z arrays transposed on the host, whose transposition then costs
 * more end-to-end than it saves, so the host passes x as it comes.
 *
 * tensor_bspline: one point per work-item (coefficients are gathered per point, so lanes would
 * not share them): the interval by binary search in each knot vector, the k+1 non-zero basis
 * values by the Cox-de Boor triangle (de Boor's BSPLVB), then the same axis-by-axis contraction
 * over the (k0+1)x..x(k(N-1)+1) block of coefficients.
 *
 * Variants by compile-time switch:
 * - DISP=1 (tensor_bernstein, the LAS record kernel): the polynomial is a displacement field D
 *   and the result is x + D(x), with the local coordinate x - lo taken from the box corner split
 *   into two reals (float32 points at UTM coordinates lose nothing before D is evaluated).
 * - JAC=1 (tensor_bernstein, tensor_bspline): also the N first partials of every component, in
 *   the same pass: the basis derivatives come from the same triangle (Bernstein: from the
 *   degree d-1 row; B-spline: from the quotients of BSPLVB's last step), and the values and
 *   partials are contracted together (LEVEL/INNER), about twice the multiply-adds of the values.
 *   Measured, 3-D degree 5 float32 with DISP: 40 % of the value-only points/s.
 * - RATIONAL=1 (tensor_bernstein without DISP, tensor_bspline): a rational tensor product
 *   (NURBS). The host passes the homogeneous coefficients (w c_0, .., w c_(NV-2), w): the last
 *   of the NV components is the weight polynomial W, contracted like the others; the kernel
 *   writes the NVO = NV - 1 values A_v / W (one division each) and, with JAC, the partials by
 *   the quotient rule (dA_v/dx_a - R_v dW/dx_a) / W. RATIONAL=0 compiles the plain kernels.
 */

#ifndef KIND
#define KIND 0 /* 0: tensor_bernstein, 1: tensor_bspline */
#endif

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)

#ifndef NDIM
#define NDIM 1
#endif
#ifndef D0
#define D0 0
#endif
#ifndef D1
#define D1 0
#endif
#ifndef D2
#define D2 0
#endif
#ifndef D3
#define D3 0
#endif
#ifndef NV
#define NV 1
#endif

#ifndef RATIONAL
#define RATIONAL 0
#endif
/* value components written per point: the weight component of a rational build is not
 * (NVO is NV itself in a plain build, so its preprocessed source is that of the plain kernels) */
#if RATIONAL
#if NV < 2
#error "RATIONAL needs NV >= 2 (the values, then the weight)"
#endif
#define NVO (NV - 1)
#else
#define NVO NV
#endif

#define K0 (D0 + 1)
#define K1 (D1 + 1)
#define K2 (D2 + 1)
#define K3 (D3 + 1)

#ifndef LANES
#if REAL_IS_DOUBLE
#define LANES 8
#else
#define LANES 16
#endif
#endif

#if LANES == 1
/* one point per work-item (GPUs: no vector lanes, fewer registers): scalars throughout;
 * comparisons give int 0/1, which the masks below use the same way */
typedef real_t vec_t;
typedef int mask_t;
#define VLOAD(i, p) ((p)[i])
#define VSTORE(v, i, p) ((p)[i] = (v))
#elif REAL_IS_DOUBLE
typedef CAT(double, LANES) vec_t;
typedef CAT(long, LANES) mask_t;
#else
typedef CAT(float, LANES) vec_t;
typedef CAT(int, LANES) mask_t;
#endif
#if LANES != 1
#define VLOAD CAT(vload, LANES)
#define VSTORE CAT(vstore, LANES)
#endif
/* PoCL 3.0 compiles vloadN/vstoreN to out-of-line calls; the user's arrays are only element-
 * aligned, and a packed struct gives one unaligned vector access instead (see bezier.cl). */
typedef struct __attribute__((packed)) {
    vec_t v;
} vec_packed_t;
#define GLOAD(i, p) (((global const vec_packed_t *)(p))[i].v)
#if LANES == 1
#define CONVERT_FLAG(m) ((uchar)(m))
#else
#define CONVERT_FLAG CAT(convert_uchar, LANES)
#endif
#define UNROLL _Pragma("unroll")
/* acc = a*b for the first term (i == 0, a constant after unrolling), else acc + a*b (FMA) */
#define ACC(acc, i, a, b) acc = (i) == 0 ? (a) * (b) : (acc) + (a) * (b)

/* De-interleave NDIM consecutive vectors r0..r3 of LANES rows (x_0..x_{NDIM-1}) into one vector
 * per coordinate, with compile-time swizzles (standard OpenCL C; the shuffle()/shuffle2()
 * builtins are out-of-line calls on PoCL). */
#if LANES == 16
#define P0(r) r.s0369, r.scf
#define P1(r) r.s147, r.sad
#define P2(r) r.s258, r.sbe
#define DEINTERLEAVE3(r0, r1, r2, X, Y, Z)   \
    X = (vec_t)(P0(r0), P2(r1), P1(r2));     \
    Y = (vec_t)(P1(r0), P0(r1), P2(r2));     \
    Z = (vec_t)(P2(r0), P1(r1), P0(r2))
#define DEINTERLEAVE4(r0, r1, r2, r3, X, Y, Z, W)              \
    X = (vec_t)(r0.s048c, r1.s048c, r2.s048c, r3.s048c);       \
    Y = (vec_t)(r0.s159d, r1.s159d, r2.s159d, r3.s159d);       \
    Z = (vec_t)(r0.s26ae, r1.s26ae, r2.s26ae, r3.s26ae);       \
    W = (vec_t)(r0.s37bf, r1.s37bf, r2.s37bf, r3.s37bf)
/* lane l of v for a compile-time l (folds to one extract after unrolling) */
#define LANE(v, l)                                                                          \
    ((l) < 8 ? ((l) < 4 ? ((l) < 2 ? ((l) == 0 ? (v).s0 : (v).s1)                            \
                                   : ((l) == 2 ? (v).s2 : (v).s3))                           \
                        : ((l) < 6 ? ((l) == 4 ? (v).s4 : (v).s5)                            \
                                   : ((l) == 6 ? (v).s6 : (v).s7)))                          \
             : ((l) < 12 ? ((l) < 10 ? ((l) == 8 ? (v).s8 : (v).s9)                          \
                                     : ((l) == 10 ? (v).sa : (v).sb))                        \
                         : ((l) < 14 ? ((l) == 12 ? (v).sc : (v).sd)                         \
                                     : ((l) == 14 ? (v).se : (v).sf))))
#elif LANES == 1
#define LANE(v, l) (v)
#elif LANES == 8
#define DEINTERLEAVE3(r0, r1, r2, X, Y, Z)   \
    X = (vec_t)(r0.s036, r1.s147, r2.s25);   \
    Y = (vec_t)(r0.s147, r1.s25, r2.s036);   \
    Z = (vec_t)(r0.s25, r1.s036, r2.s147)
#define DEINTERLEAVE4(r0, r1, r2, r3, X, Y, Z, W)      \
    X = (vec_t)(r0.s04, r1.s04, r2.s04, r3.s04);       \
    Y = (vec_t)(r0.s15, r1.s15, r2.s15, r3.s15);       \
    Z = (vec_t)(r0.s26, r1.s26, r2.s26, r3.s26);       \
    W = (vec_t)(r0.s37, r1.s37, r2.s37, r3.s37)
#define LANE(v, l)                                                                          \
    ((l) < 4 ? ((l) < 2 ? ((l) == 0 ? (v).s0 : (v).s1) : ((l) == 2 ? (v).s2 : (v).s3))      \
             : ((l) < 6 ? ((l) == 4 ? (v).s4 : (v).s5) : ((l) == 6 ? (v).s6 : (v).s7)))
#elif LANES == 4
/* r0 = x0 y0 z0 x1, r1 = y1 z1 x2 y2, r2 = z2 x3 y3 z3 */
#define DEINTERLEAVE3(r0, r1, r2, X, Y, Z)   \
    X = (vec_t)(r0.s03, r1.s2, r2.s1);       \
    Y = (vec_t)(r0.s1, r1.s03, r2.s2);       \
    Z = (vec_t)(r0.s2, r1.s1, r2.s03)
/* r_k = x_k y_k z_k w_k */
#define DEINTERLEAVE4(r0, r1, r2, r3, X, Y, Z, W)      \
    X = (vec_t)(r0.s0, r1.s0, r2.s0, r3.s0);           \
    Y = (vec_t)(r0.s1, r1.s1, r2.s1, r3.s1);           \
    Z = (vec_t)(r0.s2, r1.s2, r2.s2, r3.s2);           \
    W = (vec_t)(r0.s3, r1.s3, r2.s3, r3.s3)
#define LANE(v, l) ((l) < 2 ? ((l) == 0 ? (v).s0 : (v).s1) : ((l) == 2 ? (v).s2 : (v).s3))
#elif LANES == 2
/* r0 = x0 y0, r1 = z0 x1, r2 = y1 z1 */
#define DEINTERLEAVE3(r0, r1, r2, X, Y, Z)   \
    X = (vec_t)(r0.s0, r1.s1);               \
    Y = (vec_t)(r0.s1, r2.s0);               \
    Z = (vec_t)(r1.s0, r2.s1)
/* r0 = x0 y0, r1 = z0 w0, r2 = x1 y1, r3 = z1 w1 */
#define DEINTERLEAVE4(r0, r1, r2, r3, X, Y, Z, W)      \
    X = (vec_t)(r0.s0, r2.s0);                         \
    Y = (vec_t)(r0.s1, r2.s1);                         \
    Z = (vec_t)(r1.s0, r3.s0);                         \
    W = (vec_t)(r1.s1, r3.s1)
#define LANE(v, l) ((l) == 0 ? (v).s0 : (v).s1)
#else
#error "LANES must be 1, 2, 4, 8 or 16"
#endif

/* b[0..D] = Bernstein basis of degree D at u (vector lanes), triangular recurrence
 * B_{j,k} = (1-u) B_{j-1,k} + u B_{j-1,k-1}, updated in place from the top. */
#define BERNSTEIN(b, D, u)                                   \
    do {                                                     \
        const vec_t u_ = (u);                                \
        const vec_t w_ = (vec_t)(REAL(1)) - u_;              \
        b[0] = (vec_t)(REAL(1));                             \
        UNROLL for (int j_ = 1; j_ <= (D); ++j_) {           \
            b[j_] = u_ * b[j_ - 1];                          \
            UNROLL for (int k_ = j_ - 1; k_ > 0; --k_)       \
                b[k_] = w_ * b[k_] + u_ * b[k_ - 1];         \
            b[0] = w_ * b[0];                                \
        }                                                    \
    } while (0)

/* b[0..D] as BERNSTEIN, and db[0..D] = scale * d/du b (scale = D / (hi - lo): d/dx), from the
 * degree D-1 values of the same triangle: d/du B_{k,D} = D (B_{k-1,D-1} - B_{k,D-1}). */
#define BERNSTEIN_D(b, db, D, u, scale)                             \
    do {                                                            \
        const vec_t u_ = (u);                                       \
        const vec_t w_ = (vec_t)(REAL(1)) - u_;                     \
        const vec_t s_ = (vec_t)(scale);                            \
        b[0] = (vec_t)(REAL(1));                                    \
        db[0] = (vec_t)(REAL(0));                                   \
        UNROLL for (int j_ = 1; j_ <= (D); ++j_) {                  \
            if (j_ == (D)) {                                        \
                db[0] = -(b[0] * s_);                               \
                UNROLL for (int k_ = 1; k_ < (D); ++k_)             \
                    db[k_] = (b[k_ - 1] - b[k_]) * s_;              \
                db[D] = b[(D) > 0 ? (D) - 1 : 0] * s_;              \
            }                                                       \
            b[j_] = u_ * b[j_ - 1];                                 \
            UNROLL for (int k_ = j_ - 1; k_ > 0; --k_)              \
                b[k_] = w_ * b[k_] + u_ * b[k_ - 1];                \
            b[0] = w_ * b[0];                                       \
        }                                                           \
    } while (0)

#ifndef JAC
#define JAC 0 /* 1: tensor_bernstein also writes the first partial derivatives (KIND 0) */
#endif
#if JAC
/* per axis: lanes clamped on that axis (outside == OUTSIDE_CLAMP), whose partials vanish */
#define CLAMPED(a, m) clm_[a] = (outside == OUTSIDE_CLAMP) ? (m) : (mask_t)(0)
#else
#define CLAMPED(a, m)
#endif

/* Values and first partials together (JAC builds), contracted last axis first: at the level of
 * axes L..N-1 the sums are indexed by pattern p (0: no derivative; 1 + a - L: d/dx_a), and one
 * more axis L-1 maps old -> new as new[0] += old[0] b, new[1] += old[0] db,
 * new[p + 1] += old[p] b (p >= 1). Innermost, the coefficient is old[0]. The types are those of
 * the arguments (vectors in tensor_bernstein, scalars in tensor_bspline). */
#define LEVEL(nw, od, NOLD, i, b, db)                                                      \
    UNROLL for (int v = 0; v < NV; ++v) {                                                  \
        ACC(nw[0][v], i, od[0][v], b[i]);                                                  \
        ACC(nw[1][v], i, od[0][v], db[i]);                                                 \
        UNROLL for (int p = 1; p < (NOLD); ++p) ACC(nw[p + 1][v], i, od[p][v], b[i]);      \
    }
#define INNER(nw, i, cexpr, b, db)                                                         \
    UNROLL for (int v = 0; v < NV; ++v) {                                                  \
        const real_t c_ = cexpr;                                                           \
        ACC(nw[0][v], i, c_, b[i]);                                                        \
        ACC(nw[1][v], i, c_, db[i]);                                                       \
    }

#define X_ARGS global const real_t *restrict x


#ifndef DISP
#define DISP 0 /* 1: the polynomial is a displacement D, the result is x + D (NV == NDIM) */
#endif

#if DISP
#if NV != NDIM
#error "DISP needs NV == NDIM"
#endif
/* one axis of a displacement field: the local coordinate xl = x - origin, computed as
 * (x - o_hi) - o_lo from the origin split into two reals (o_lo = 0 in double), so that it is
 * accurate to an ulp of xl (not of x) before any other arithmetic; u = xl / w, the outside
 * flag (xl < 0 or xl > w), the clamp rule. The result adds D to base = x, or, under
 * clamp_point (models of format 1), to the point clamped to the box (lo_d, hi_d).
 * box: o_hi[NDIM], o_lo[NDIM], w[NDIM], lo_d[NDIM], hi_d[NDIM]. */
#define AXIS(a, xv)                                                                 \
    {                                                                               \
        const vec_t xa_ = (xv);                                                     \
        const vec_t xl_ = (xa_ - (vec_t)box[a]) - (vec_t)box[NDIM + a];             \
        const real_t w_ = box[2 * NDIM + a];                                        \
        const mask_t below_ = xl_ < (vec_t)(REAL(0)), above_ = xl_ > (vec_t)w_;     \
        out_m = out_m | below_ | above_;                                            \
        CLAMPED(a, below_ | above_);                                                \
        u[a] = xl_ / (vec_t)w_;                                                     \
        xb_[a] = xa_;                                                              \
        if (outside == OUTSIDE_CLAMP) {                                             \
            u[a] = below_ ? (vec_t)(REAL(0)) : (above_ ? (vec_t)(REAL(1)) : u[a]);  \
            if (clamp_point)                                                        \
                xb_[a] = below_ ? (vec_t)box[3 * NDIM + a]                         \
                        : (above_ ? (vec_t)box[4 * NDIM + a] : xa_);                \
        }                                                                           \
    }
#else
/* one axis: u = (x - lo) / (hi - lo), the outside flag (x < lo or x > hi), the clamp rule */
#define AXIS(a, xv)                                                                 \
    {                                                                               \
        const vec_t xa_ = (xv);                                                     \
        const real_t lo_ = box[a], hi_ = box[NDIM + a];                             \
        const mask_t o_ = (xa_ < (vec_t)lo_) | (xa_ > (vec_t)hi_);                  \
        out_m = out_m | o_;                                                         \
        CLAMPED(a, o_);                                                             \
        u[a] = (xa_ - (vec_t)lo_) / (vec_t)(hi_ - lo_);                             \
        if (outside == OUTSIDE_CLAMP)                                               \
            u[a] = u[a] < (vec_t)(REAL(0)) ? (vec_t)(REAL(0))                       \
                 : (u[a] > (vec_t)(REAL(1)) ? (vec_t)(REAL(1)) : u[a]);            \
    }
#endif

#if KIND == 2
#if NDIM != 3 || NV != 3 || !REAL_IS_DOUBLE
#error "tensor_bernstein_records: NDIM 3, NV 3, double"
#endif
/* X, Y, Z of a LAS point record: int32 at bytes 0, 4, 8 (any record alignment) */
typedef struct __attribute__((packed)) {
    int c[3];
} xyz_rec_t;
#define REC(p) ((global xyz_rec_t *)(rec + (size_t)(p) * (size_t)reclen))
/* round to nearest, ties to even, for |q| < 2^51 (exact: the sum is rounded once) */
#define RINT_MAGIC 6755399441055744.0
#endif

#if KIND == 0 || KIND == 2
#if KIND == 0
kernel void tensor_bernstein(const int n, X_ARGS, global real_t *restrict out,
#if JAC
                             global real_t *restrict jac,
#endif
                             global uchar *restrict flags, global const real_t *restrict coef,
                             global const real_t *restrict box, const int outside,
                             const int count, const int clamp_point)
#else
/* tensor_bernstein_records: the same polynomial on the X/Y/Z fields of packed LAS records,
 * updated in place. x = X * scale + offset (xf[0..2], xf[3..5]); the result y is stored as
 * rint((y - out_offset) / out_scale) (xf[6..8], xf[9..11]), each operation rounded on its own
 * (FP_CONTRACT OFF: the same bits as numpy's separate multiply, add, subtract, divide). A point
 * whose rounded result leaves int32 (or is NaN) keeps its fields and gets flag value 2; value
 * 1 is "outside the box" (written when count is set). bounds[6*item ..]: min x, y, z and max
 * x, y, z of the integers the item stored (one row per LANES points). */
kernel void tensor_bernstein_records(const int n, global uchar *restrict rec,
                                     global uchar *restrict flags,
                                     global int *restrict bounds,
                                     global const real_t *restrict coef,
                                     global const real_t *restrict box,
                                     global const real_t *restrict xf, const int outside,
                                     const int count, const int clamp_point, const int reclen)
#endif
{
    const int base = (int)get_global_id(0) * LANES;
    if (base >= n) return;
    const bool full = base + LANES <= n;

    /* ---- load LANES points; the tail item pads with lo (a point inside the box) ---- */
    vec_t xs[NDIM];
#if KIND == 2
    {
#pragma OPENCL FP_CONTRACT OFF
        real_t t_[NDIM][LANES];
        for (int l = 0; l < LANES; ++l) {
            const int p = base + l < n ? base + l : base;
            const xyz_rec_t r_ = *REC(p);
            for (int a = 0; a < NDIM; ++a) t_[a][l] = (real_t)r_.c[a] * xf[a] + xf[3 + a];
        }
        for (int a = 0; a < NDIM; ++a) xs[a] = VLOAD(0, t_[a]);
    }
#else
    if (full) {
        /* LANES consecutive rows (x_0..x_{N-1}) are LANES*NDIM contiguous values */
        global const real_t *xb = x + base * NDIM;
#if LANES == 1
        for (int a = 0; a < NDIM; ++a) xs[a] = xb[a];
#elif NDIM == 1
        xs[0] = GLOAD(0, xb);
#elif NDIM == 2
        const vec_t r0 = GLOAD(0, xb), r1 = GLOAD(1, xb);
        xs[0] = (vec_t)(r0.even, r1.even);
        xs[1] = (vec_t)(r0.odd, r1.odd);
#elif NDIM == 3
        const vec_t r0 = GLOAD(0, xb), r1 = GLOAD(1, xb), r2 = GLOAD(2, xb);
        DEINTERLEAVE3(r0, r1, r2, xs[0], xs[1], xs[2]);
#else
        const vec_t r0 = GLOAD(0, xb), r1 = GLOAD(1, xb), r2 = GLOAD(2, xb), r3 = GLOAD(3, xb);
        DEINTERLEAVE4(r0, r1, r2, r3, xs[0], xs[1], xs[2], xs[3]);
#endif
    } else {
        real_t t_[NDIM][LANES];
        for (int l = 0; l < LANES; ++l) {
            const bool ok = base + l < n;
            const int p = ok ? base + l : base;
            for (int a = 0; a < NDIM; ++a) t_[a][l] = ok ? x[p * NDIM + a] : box[a];
        }
        for (int a = 0; a < NDIM; ++a) xs[a] = VLOAD(0, t_[a]);
    }
#endif

    /* ---- scale to the box, outside rule, 1-D bases ---- */
    mask_t out_m = (mask_t)(0);
    vec_t u[NDIM];
#if DISP
    vec_t xb_[NDIM];
#endif
#if JAC
    /* d/dx = (D_a / w_a) d/du: the width is box[NDIM + a] - box[a] (plain) or box[2 NDIM + a] */
#if DISP
#define WIDTH(a) box[2 * NDIM + (a)]
#else
#define WIDTH(a) (box[NDIM + (a)] - box[a])
#endif
    mask_t clm_[NDIM];
#define BASIS(a, b, db, D) \
    vec_t b[(D) + 1], db[(D) + 1]; \
    BERNSTEIN_D(b, db, D, u[a], (REAL(D) / WIDTH(a))); \
    UNROLL for (int k_ = 0; k_ <= (D); ++k_) db[k_] = clm_[a] ? (vec_t)(REAL(0)) : db[k_]
#else
#define BASIS(a, b, db, D) vec_t b[(D) + 1]; BERNSTEIN(b, D, u[a])
#endif
    AXIS(0, xs[0]);
    BASIS(0, b0, e0, D0);
#if NDIM > 1
    AXIS(1, xs[1]);
    BASIS(1, b1, e1, D1);
#endif
#if NDIM > 2
    AXIS(2, xs[2]);
    BASIS(2, b2, e2, D2);
#endif
#if NDIM > 3
    AXIS(3, xs[3]);
    BASIS(3, b3, e3, D3);
#endif

#if JAC
    /* ---- values and first partials together (LEVEL, INNER) ---- */
    vec_t acc[NDIM + 1][NV];
#if NDIM == 1
    UNROLL for (int i0 = 0; i0 < K0; ++i0) INNER(acc, i0, coef[i0 * NV + v], b0, e0);
#else
    UNROLL for (int i0 = 0; i0 < K0; ++i0) {
        vec_t a1[NDIM][NV];
#if NDIM == 2
        UNROLL for (int i1 = 0; i1 < K1; ++i1) INNER(a1, i1, coef[(i0 * K1 + i1) * NV + v], b1, e1);
#else
        UNROLL for (int i1 = 0; i1 < K1; ++i1) {
            vec_t a2[NDIM - 1][NV];
#if NDIM == 3
            UNROLL for (int i2 = 0; i2 < K2; ++i2)
                INNER(a2, i2, coef[((i0 * K1 + i1) * K2 + i2) * NV + v], b2, e2);
#else
            UNROLL for (int i2 = 0; i2 < K2; ++i2) {
                vec_t a3[2][NV];
                UNROLL for (int i3 = 0; i3 < K3; ++i3)
                    INNER(a3, i3, coef[(((i0 * K1 + i1) * K2 + i2) * K3 + i3) * NV + v], b3, e3);
                LEVEL(a2, a3, 2, i2, b2, e2);
            }
#endif
            LEVEL(a1, a2, NDIM - 1, i1, b1, e1);
        }
#endif
        LEVEL(acc, a1, NDIM, i0, b0, e0);
    }
#endif
    vec_t acc0[NV];
    UNROLL for (int v = 0; v < NV; ++v) acc0[v] = acc[0][v];
    if (outside == OUTSIDE_NAN)
        UNROLL for (int p = 1; p <= NDIM; ++p)
            UNROLL for (int v = 0; v < NV; ++v)
                acc[p][v] = out_m ? (vec_t)(REAL_NAN) : acc[p][v];
#if DISP
    /* J = I + dD/dx; under clamp_point the clamped axes of the point itself are constant */
    UNROLL for (int a = 0; a < NDIM; ++a)
        acc[1 + a][a] = acc[1 + a][a]
            + ((clamp_point && outside == OUTSIDE_CLAMP) ? (clm_[a] ? (vec_t)(REAL(0))
                                                                     : (vec_t)(REAL(1)))
                                                          : (vec_t)(REAL(1)));
#endif
#else
    /* ---- contraction, last axis first (fully unrolled: coefficient offsets are constants; the
     * first term of each sum is a plain product, which saves a broadcast per sum) ---- */
    vec_t acc0[NV];
    UNROLL for (int v = 0; v < NV; ++v) acc0[v] = (vec_t)(REAL(0));
    UNROLL for (int i0 = 0; i0 < K0; ++i0) {
#if NDIM == 1
        UNROLL for (int v = 0; v < NV; ++v) ACC(acc0[v], i0, coef[i0 * NV + v], b0[i0]);
#else
        vec_t acc1[NV];
        UNROLL for (int v = 0; v < NV; ++v) acc1[v] = (vec_t)(REAL(0));
        UNROLL for (int i1 = 0; i1 < K1; ++i1) {
#if NDIM == 2
            UNROLL for (int v = 0; v < NV; ++v)
                ACC(acc1[v], i1, coef[(i0 * K1 + i1) * NV + v], b1[i1]);
#else
            vec_t acc2[NV];
            UNROLL for (int v = 0; v < NV; ++v) acc2[v] = (vec_t)(REAL(0));
            UNROLL for (int i2 = 0; i2 < K2; ++i2) {
#if NDIM == 3
                UNROLL for (int v = 0; v < NV; ++v)
                    ACC(acc2[v], i2, coef[((i0 * K1 + i1) * K2 + i2) * NV + v], b2[i2]);
#else
                vec_t acc3[NV];
                UNROLL for (int v = 0; v < NV; ++v) acc3[v] = (vec_t)(REAL(0));
                UNROLL for (int i3 = 0; i3 < K3; ++i3)
                    UNROLL for (int v = 0; v < NV; ++v)
                        ACC(acc3[v], i3, coef[(((i0 * K1 + i1) * K2 + i2) * K3 + i3) * NV + v],
                            b3[i3]);
                UNROLL for (int v = 0; v < NV; ++v) ACC(acc2[v], i2, acc3[v], b2[i2]);
#endif
            }
            UNROLL for (int v = 0; v < NV; ++v) ACC(acc1[v], i1, acc2[v], b1[i1]);
#endif
        }
        UNROLL for (int v = 0; v < NV; ++v) ACC(acc0[v], i0, acc1[v], b0[i0]);
#endif
    }

#endif /* JAC */

    if (outside == OUTSIDE_NAN)
        UNROLL for (int v = 0; v < NV; ++v) acc0[v] = out_m ? (vec_t)(REAL_NAN) : acc0[v];
#if RATIONAL
#if DISP || KIND == 2
#error "RATIONAL: tensor_bernstein without DISP only"
#endif
    /* homogeneous (A, W) -> A / W; partials (dA/dx_a - R dW/dx_a) / W */
    {
        const vec_t wv_ = acc0[NV - 1];
        UNROLL for (int v = 0; v < NVO; ++v) {
            acc0[v] = acc0[v] / wv_;
#if JAC
            UNROLL for (int a = 0; a < NDIM; ++a)
                acc[1 + a][v] = (acc[1 + a][v] - acc0[v] * acc[1 + a][NV - 1]) / wv_;
#endif
        }
    }
#endif
#if DISP
    UNROLL for (int v = 0; v < NV; ++v) acc0[v] = xb_[v] + acc0[v];
#endif

#if KIND == 2
    {
        const int m = full ? LANES : n - base;
        real_t q_[NV][LANES];
        uchar f_[LANES];
        mask_t bad = (mask_t)(0);
        UNROLL for (int v = 0; v < NV; ++v) {
            const vec_t q = (acc0[v] - (vec_t)xf[9 + v]) / (vec_t)xf[6 + v];
            const vec_t r = (q + (vec_t)RINT_MAGIC) - (vec_t)RINT_MAGIC;
            bad = bad | !(q > (vec_t)(-2251799813685248.0) && q < (vec_t)2251799813685248.0)
                | (r < (vec_t)(-2147483648.0)) | (r > (vec_t)2147483647.0);
            VSTORE(r, 0, q_[v]);
        }
        /* the masks converted apart and normalised per lane (Oclgrind gives 255 for
         * convert_uchar(mask & 1) of a true lane) */
        uchar fb_[LANES];
        VSTORE(CONVERT_FLAG(out_m & (mask_t)(1)), 0, f_);
        VSTORE(CONVERT_FLAG(bad & (mask_t)(1)), 0, fb_);
        for (int l = 0; l < LANES; ++l) f_[l] = (uchar)((f_[l] ? 1 : 0) | (fb_[l] ? 2 : 0));
        int mn[NV], mx[NV];
        for (int v = 0; v < NV; ++v) { mn[v] = INT_MAX; mx[v] = INT_MIN; }
        for (int l = 0; l < m; ++l) {
            if (!(f_[l] & 2)) {
                global xyz_rec_t *w_ = REC(base + l);
                xyz_rec_t r_;
                for (int v = 0; v < NV; ++v) {
                    const int iv = (int)q_[v][l];
                    r_.c[v] = iv;
                    mn[v] = iv < mn[v] ? iv : mn[v];
                    mx[v] = iv > mx[v] ? iv : mx[v];
                }
                *w_ = r_;
            }
            flags[base + l] = count ? f_[l] : (f_[l] & 2);
        }
        /* the item's bounds of the stored integers (INT_MAX/INT_MIN when none is stored) */
        global int *bb = bounds + (size_t)(base / LANES) * (2 * NV);
        for (int v = 0; v < NV; ++v) { bb[v] = mn[v]; bb[NV + v] = mx[v]; }
    }
#else
    /* ---- store: the LANES*NVO values of the item are contiguous in out ---- */
    global real_t *ob = out + base * NVO;
#if JAC
    /* and its LANES*NVO*NDIM partials in jac, jac[(point * NVO + v) * NDIM + a] */
    global real_t *oj = jac + base * (NVO * NDIM);
    if (full) {
        UNROLL for (int l = 0; l < LANES; ++l)
            UNROLL for (int v = 0; v < NVO; ++v)
                UNROLL for (int a = 0; a < NDIM; ++a)
                    oj[(l * NVO + v) * NDIM + a] = LANE(acc[1 + a][v], l);
    } else {
        const int m = n - base;
        real_t j_[NDIM][LANES];
        for (int v = 0; v < NVO; ++v) {
            for (int a = 0; a < NDIM; ++a) VSTORE(acc[1 + a][v], 0, j_[a]);
            for (int l = 0; l < m; ++l)
                for (int a = 0; a < NDIM; ++a) oj[(l * NVO + v) * NDIM + a] = j_[a][l];
        }
    }
#endif
    if (full) {
        UNROLL for (int l = 0; l < LANES; ++l)
            UNROLL for (int v = 0; v < NVO; ++v) ob[l * NVO + v] = LANE(acc0[v], l);
        if (count) VSTORE(CONVERT_FLAG(out_m & (mask_t)(1)), 0, flags + base);
    } else {
        const int m = n - base;
        real_t c_[NVO][LANES];
        for (int v = 0; v < NVO; ++v) VSTORE(acc0[v], 0, c_[v]);
        for (int l = 0; l < m; ++l)
            for (int v = 0; v < NVO; ++v) ob[l * NVO + v] = c_[v][l];
        if (count) {
            uchar f_[LANES];
            VSTORE(CONVERT_FLAG(out_m & (mask_t)(1)), 0, f_);
            for (int l = 0; l < m; ++l) flags[base + l] = f_[l];
        }
    }
#endif /* KIND == 2 */
}
#endif /* KIND == 0 || KIND == 2 */

/* ======================================================================================== */
/* Tensor-product B-spline: one point per work-item.                                        */
/* Compile-time: NDIM, BK0..BK3 (degree per axis), NV. Table meta (int) per axis a:         */
/* meta[3a] = n_a (coefficients), meta[3a+1] = last non-empty interval, meta[3a+2] = offset */
/* of t_a in the concatenated knots. Scalar extrap: 1 extends the end pieces, 0 gives NaN.  */
/* ======================================================================================== */

#ifndef BK0
#define BK0 0
#endif
#ifndef BK1
#define BK1 0
#endif
#ifndef BK2
#define BK2 0
#endif
#ifndef BK3
#define BK3 0
#endif

/* i in [k, last] with t[i] <= x < t[i+1] (clipped at both ends), then the k+1 basis values
 * N_{i-k..i, k}(x) into bb[a] (BSPLVB; the denominators are >= t[i+1] - t[i] > 0). */
/* float32 knots that float32 cannot hold (TBS_PAIRS=1, chosen by the host): every knot is the
 * pair knots[j] + knots_lo[j] (hi = fl32(t), lo = fl32(t - hi), formed in float64), and every
 * knot difference is compensated, x - t = (x - t_hi) - t_lo, whose sign is exact for the pair
 * (as in bspline.cl). Otherwise the plain expressions are compiled (float64: bit for bit). */
#ifndef TBS_PAIRS
#define TBS_PAIRS 0
#endif
#if TBS_PAIRS
#define KNOTS_LO_PARAM global const real_t *restrict knots_lo,
#define XMT(j) ((xa_ - t_[j]) - tl_[j])
#define TMX(j) ((t_[j] - xa_) + tl_[j])
#define X_LT_T(j) (XMT(j) < REAL(0))
#define X_GT_T(j) (XMT(j) > REAL(0))
#define T_LE_X(j) (XMT(j) >= REAL(0))
#define TL_POINTER(a) global const real_t *tl_ = knots_lo + meta[3 * (a) + 2]
#else
#define KNOTS_LO_PARAM
#define XMT(j) (xa_ - t_[j])
#define TMX(j) (t_[j] - xa_)
#define X_LT_T(j) (xa_ < t_[j])
#define X_GT_T(j) (xa_ > t_[j])
#define T_LE_X(j) (t_[j] <= xa_)
#define TL_POINTER(a)
#endif

#define BSPL_AXIS(a, BK)                                                              \
    {                                                                               \
        const int na_ = meta[3 * (a)], la_ = meta[3 * (a) + 1];                     \
        global const real_t *t_ = knots + meta[3 * (a) + 2];                        \
        TL_POINTER(a);                                                              \
        const real_t xa_ = xp[a];                                                   \
        if (!extrap && (X_LT_T(BK) || X_GT_T(na_))) outside = true;                 \
        int lo_ = BK, hi_ = la_;                                                    \
        if (X_LT_T(BK + 1)) hi_ = BK;                                               \
        else if (T_LE_X(la_)) lo_ = la_;                                            \
        while (lo_ < hi_) { /* largest i in [lo_, hi_] with t[i] <= x */            \
            const int mid_ = (lo_ + hi_ + 1) / 2;                                   \
            if (T_LE_X(mid_)) lo_ = mid_; else hi_ = mid_ - 1;                      \
        }                                                                           \
        start[a] = lo_ - BK;                                                        \
        stride[a] = na_;                                                            \
        real_t left_[BK + 1], right_[BK + 1];                                       \
        bb[a][0] = REAL(1);                                                         \
        for (int j = 1; j <= BK; ++j) {                                             \
            left_[j] = XMT(lo_ + 1 - j);                                            \
            right_[j] = TMX(lo_ + j);                                               \
            real_t saved = REAL(0);                                                 \
            for (int r = 0; r < j; ++r) {                                           \
                const real_t tmp = bb[a][r] / (right_[r + 1] + left_[j - r]);       \
                BSPL_DERIV_KEEP(a, j, BK, r, tmp);                                  \
                bb[a][r] = saved + right_[r + 1] * tmp;                             \
                saved = left_[j - r] * tmp;                                         \
            }                                                                       \
            bb[a][j] = saved;                                                       \
        }                                                                           \
        BSPL_DERIV(a, BK);                                                          \
    }

#if JAC
/* The derivative from the last step of the same triangle: with tmp_r = N_{i-k+1+r,k-1} /
 * (t_{i+1+r} - t_{i-k+1+r}) (the quotients of step j = k),
 * d/dx N_{i-k+r,k} = k (tmp_{r-1} - tmp_r), tmp_{-1} = tmp_k = 0. */
#define BSPL_DERIV_KEEP(a, j, BK, r, tmp) if ((j) == (BK)) dq_[r] = (tmp)
#define BSPL_DERIV(a, BK)                                                           \
    {                                                                               \
        real_t prev_ = REAL(0);                                                     \
        for (int r = 0; r < (BK); ++r) {                                            \
            db[a][r] = (BK) * (prev_ - dq_[r]);                                     \
            prev_ = dq_[r];                                                         \
        }                                                                           \
        db[a][BK] = (BK) * prev_;                                                   \
    }
#else
#define BSPL_DERIV_KEEP(a, j, BK, r, tmp)
#define BSPL_DERIV(a, BK)
#endif

#define BKM (BK0 > BK1 ? (BK0 > BK2 ? (BK0 > BK3 ? BK0 : BK3) : (BK2 > BK3 ? BK2 : BK3)) \
                       : (BK1 > BK2 ? (BK1 > BK3 ? BK1 : BK3) : (BK2 > BK3 ? BK2 : BK3)))

#if KIND == 1
kernel void tensor_bspline(const int n, global const real_t *restrict x,
                           global real_t *restrict out,
#if JAC
                           global real_t *restrict jac,
#endif
                           global const real_t *restrict coef,
                           global const real_t *restrict knots, KNOTS_LO_PARAM
                           global const int *restrict meta,
                           const int extrap)
{
    const int p = (int)get_global_id(0);
    if (p >= n) return;
    real_t xp[NDIM];
    for (int a = 0; a < NDIM; ++a) xp[a] = x[p * NDIM + a];
    real_t bb[NDIM][BKM + 1];
#if JAC
    real_t db[NDIM][BKM + 1], dq_[BKM + 1];
#endif
    int start[NDIM], stride[NDIM];
    bool outside = false;
    BSPL_AXIS(0, BK0);
#if NDIM > 1
    BSPL_AXIS(1, BK1);
#endif
#if NDIM > 2
    BSPL_AXIS(2, BK2);
#endif
#if NDIM > 3
    BSPL_AXIS(3, BK3);
#endif

#if JAC
    real_t acc[NDIM + 1][NV];
    UNROLL for (int j0 = 0; j0 <= BK0; ++j0) {
        const int r0 = start[0] + j0;
#if NDIM == 1
        INNER(acc, j0, coef[r0 * NV + v], bb[0], db[0]);
#else
        real_t a1[NDIM][NV];
        UNROLL for (int j1 = 0; j1 <= BK1; ++j1) {
            const int r1 = r0 * stride[1] + start[1] + j1;
#if NDIM == 2
            INNER(a1, j1, coef[r1 * NV + v], bb[1], db[1]);
#else
            real_t a2[NDIM - 1][NV];
            UNROLL for (int j2 = 0; j2 <= BK2; ++j2) {
                const int r2 = r1 * stride[2] + start[2] + j2;
#if NDIM == 3
                INNER(a2, j2, coef[r2 * NV + v], bb[2], db[2]);
#else
                real_t a3[2][NV];
                UNROLL for (int j3 = 0; j3 <= BK3; ++j3) {
                    const int r3 = r2 * stride[3] + start[3] + j3;
                    INNER(a3, j3, coef[r3 * NV + v], bb[3], db[3]);
                }
                LEVEL(a2, a3, 2, j2, bb[2], db[2]);
#endif
            }
            LEVEL(a1, a2, NDIM - 1, j1, bb[1], db[1]);
#endif
        }
        LEVEL(acc, a1, NDIM, j0, bb[0], db[0]);
#endif
    }
    real_t acc0[NV];
    for (int v = 0; v < NV; ++v) acc0[v] = acc[0][v];
#if RATIONAL
    for (int v = 0; v < NVO; ++v) {
        acc0[v] = acc0[v] / acc0[NV - 1];
        for (int a = 0; a < NDIM; ++a)
            acc[1 + a][v] = (acc[1 + a][v] - acc0[v] * acc[1 + a][NV - 1]) / acc0[NV - 1];
    }
#endif
    for (int v = 0; v < NVO; ++v)
        for (int a = 0; a < NDIM; ++a)
            jac[(p * NVO + v) * NDIM + a] = outside ? REAL_NAN : acc[1 + a][v];
#else
    real_t acc0[NV];
    for (int v = 0; v < NV; ++v) acc0[v] = REAL(0);
    for (int j0 = 0; j0 <= BK0; ++j0) {
        const int r0 = start[0] + j0;
#if NDIM == 1
        for (int v = 0; v < NV; ++v) acc0[v] += coef[r0 * NV + v] * bb[0][j0];
#else
        real_t acc1[NV];
        for (int v = 0; v < NV; ++v) acc1[v] = REAL(0);
        for (int j1 = 0; j1 <= BK1; ++j1) {
            const int r1 = r0 * stride[1] + start[1] + j1;
#if NDIM == 2
            for (int v = 0; v < NV; ++v) acc1[v] += coef[r1 * NV + v] * bb[1][j1];
#else
            real_t acc2[NV];
            for (int v = 0; v < NV; ++v) acc2[v] = REAL(0);
            for (int j2 = 0; j2 <= BK2; ++j2) {
                const int r2 = r1 * stride[2] + start[2] + j2;
#if NDIM == 3
                for (int v = 0; v < NV; ++v) acc2[v] += coef[r2 * NV + v] * bb[2][j2];
#else
                real_t acc3[NV];
                for (int v = 0; v < NV; ++v) acc3[v] = REAL(0);
                for (int j3 = 0; j3 <= BK3; ++j3) {
                    const int r3 = r2 * stride[3] + start[3] + j3;
                    for (int v = 0; v < NV; ++v) acc3[v] += coef[r3 * NV + v] * bb[3][j3];
                }
                for (int v = 0; v < NV; ++v) acc2[v] += acc3[v] * bb[2][j2];
#endif
            }
            for (int v = 0; v < NV; ++v) acc1[v] += acc2[v] * bb[1][j1];
#endif
        }
        for (int v = 0; v < NV; ++v) acc0[v] += acc1[v] * bb[0][j0];
#endif
    }
#if RATIONAL
    for (int v = 0; v < NVO; ++v) acc0[v] = acc0[v] / acc0[NV - 1];
#endif
#endif /* JAC */
    for (int v = 0; v < NVO; ++v) out[p * NVO + v] = outside ? REAL_NAN : acc0[v];
}
#endif /* KIND == 1 */
