/* Bezier curves by de Casteljau's algorithm (host side: clinterp/bezier.py).
 *
 * Compile-time constants (validated integers from the host):
 *   N    degree of the polynomial that is evaluated (for derivatives: the hodograph's degree;
 *        the host forms the hodograph control points)
 *   DIM  number of scalar values per control point (the flattened value shape), >= 1
 *   VW   points per work-item: 1, 2, 4, 8 or 16 (a vector width)
 *
 * Inputs:  x   (n,)             parameter values
 * Outputs: out (n, DIM)         P(x), row-major
 * Consts:  ct  (DIM, N+1, VW)   control points laid out in "output-slot" order:
 *                               ct[k, j, i] = c[j, (k*VW + i) % DIM]
 *
 * Layout. A work-item owns VW consecutive points, i.e. VW*DIM consecutive output values, which
 * it computes as DIM vectors of VW lanes: lane i of vector k is output slot s = k*VW + i, i.e.
 * component s % DIM of point s / DIM; its parameters are lanes (k*VW + iota) / DIM of the
 * block's x, one permutation of it. Each lane runs de Casteljau on its own component, so no
 * lane is wasted for any DIM, and the results are written with plain contiguous vector stores
 * (no interleaving of per-component vectors, which was the bottleneck for DIM = 3).
 *
 * The permutation is a swizzle with constant indices (XS0..XS3 below) for DIM 1..4 and VW 4, 8,
 * 16: PoCL 3.0 compiles those to single in-register permutes, whereas shuffle() becomes an
 * out-of-line call per vector. Other DIM / VW gather the lanes through a private union
 * (lanes_t); for VW 2 (DIM 2..4) that measured the same as swizzles (A/B, 2e6 points, degrees 5
 * and 15, both dtypes, PoCL 3.0 on AVX2: no gain beyond noise, same bits), so VW 2 has none.
 * Memory access: see GLOAD / GSTORE / CLOAD (no vloadN / vstoreN calls either).
 *
 * Measured (degree 5, 3-D, float32, 1e7 points, kernel time, output pages already present,
 * best of 5-9 interleaved A/B runs in one process; the shared machine moves absolute figures by
 * up to 2x): shuffle() ~260-280, swizzles ~330-570, swizzles without vloadN/vstoreN ~610-680
 * M points/s (~16 GB/s counting the write-allocate reads, i.e. near the memory bound). Into a
 * freshly allocated output the OS zeroes each page on first touch inside the kernel: ~340.
 *
 * Each level of the triangle is  b_j <- u*b_j + v*b_{j+1}  with u = 1 - v, written as a*b + c
 * so that PoCL contracts it to a hardware FMA (the fma() builtin is far slower there). With N,
 * DIM and VW known at compile time the loops unroll and the triangle lives in registers.
 */

/* defaults so that the file builds on its own (the loader test); the host always passes all */
#ifndef N
#define N 3
#endif
#ifndef DIM
#define DIM 3
#endif
#ifndef VW
#define VW 1
#endif

/* which kernels to compile (a bit mask; the host builds only the one it launches, so the
 * programs of one kernel do not pay for compiling the others): 1 bezier_eval, 2 bezier_rational,
 * 4 bpoly_eval. Default: all (the loader test). */
#ifndef BZ_KERNELS
#define BZ_KERNELS 7
#endif

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)

#if VW == 1
typedef real_t vec_t;
#elif REAL_IS_DOUBLE
typedef CAT(double, VW) vec_t;
#else
typedef CAT(float, VW) vec_t;
#endif

/* A vector and its lanes (type punning through a union is defined in OpenCL C); with constant
 * lane indices the compiler keeps it in registers. */
typedef union {
    vec_t v;
    real_t s[VW];
} lanes_t;

#if VW == 1
#define GLOAD(p) (*(p))
#define GSTORE(val, p) (*(p) = (val))
#define CLOAD(p) (*(p))
#else
/* PoCL 3.0 compiles vloadN/vstoreN to out-of-line calls (vstore16: three partial stores and a
 * vzeroupper, so every live vector is spilled around each call). Global memory of the user's
 * arrays is only element-aligned: a packed struct gives an unaligned vector access (one
 * vmovups); the control-point table is a buffer of its own, aligned to the vector size at every
 * (k, j) offset, so it is read as vectors directly. The private lanes_t union replaces the
 * private vloadN/vstoreN of the tail block and of the generic permutation. */
typedef struct __attribute__((packed)) {
    vec_t v;
} vec_packed_t;
#define GLOAD(p) (((global const vec_packed_t *)(p))->v)
#define GSTORE(val, p) (((global vec_packed_t *)(p))->v = (val))
#define CLOAD(p) (*(global const vec_t *)(p))
#endif

/* Constant-index swizzles: XSk(v) = lanes (k*VW + i) / DIM, i = 0..VW-1, of v (see Layout). */
#if VW > 1 && DIM == 1
#define HAVE_SWZ 1
#define XS0(v) (v)
#elif VW == 16 && DIM == 2
#define HAVE_SWZ 1
#define XS0(v) (v).s0011223344556677
#define XS1(v) (v).s8899aabbccddeeff
#elif VW == 16 && DIM == 3
#define HAVE_SWZ 1
#define XS0(v) (v).s0001112223334445
#define XS1(v) (v).s55666777888999aa
#define XS2(v) (v).sabbbcccdddeeefff
#elif VW == 16 && DIM == 4
#define HAVE_SWZ 1
#define XS0(v) (v).s0000111122223333
#define XS1(v) (v).s4444555566667777
#define XS2(v) (v).s88889999aaaabbbb
#define XS3(v) (v).sccccddddeeeeffff
#elif VW == 8 && DIM == 2
#define HAVE_SWZ 1
#define XS0(v) (v).s00112233
#define XS1(v) (v).s44556677
#elif VW == 8 && DIM == 3
#define HAVE_SWZ 1
#define XS0(v) (v).s00011122
#define XS1(v) (v).s23334445
#define XS2(v) (v).s55666777
#elif VW == 8 && DIM == 4
#define HAVE_SWZ 1
#define XS0(v) (v).s00001111
#define XS1(v) (v).s22223333
#define XS2(v) (v).s44445555
#define XS3(v) (v).s66667777
#elif VW == 4 && DIM == 2
#define HAVE_SWZ 1
#define XS0(v) (v).s0011
#define XS1(v) (v).s2233
#elif VW == 4 && DIM == 3
#define HAVE_SWZ 1
#define XS0(v) (v).s0001
#define XS1(v) (v).s1122
#define XS2(v) (v).s2333
#elif VW == 4 && DIM == 4
#define HAVE_SWZ 1
#define XS0(v) (v).s0000
#define XS1(v) (v).s1111
#define XS2(v) (v).s2222
#define XS3(v) (v).s3333
#else
#define HAVE_SWZ 0
#endif
#if HAVE_SWZ
#if DIM == 1
#define XSEL(v, k) XS0(v)
#elif DIM == 2
#define XSEL(v, k) ((k) == 0 ? XS0(v) : XS1(v))
#elif DIM == 3
#define XSEL(v, k) ((k) == 0 ? XS0(v) : (k) == 1 ? XS1(v) : XS2(v))
#else
#define XSEL(v, k) ((k) == 0 ? XS0(v) : (k) == 1 ? XS1(v) : (k) == 2 ? XS2(v) : XS3(v))
#endif
#endif

/* The parameters of output vector k (k a constant once the loops are unrolled): lanes
 * (k*VW + i) / DIM of the block's x (xv; its lanes xb for the generic gather). */
#if VW == 1
#define XK(k) xv
#elif HAVE_SWZ
#define XK(k) XSEL(xv, k)
#else
#define XK(k) gather_lanes(xb, (k))
static inline vec_t gather_lanes(const lanes_t xb, const int k)
{
    lanes_t xk;
#pragma unroll
    for (int l = 0; l < VW; ++l) {
        xk.s[l] = xb.s[(k * VW + l) / DIM];
    }
    return xk.v;
}
#endif

/* Store output vector k of a block with m valid points (contiguous; a tail block stores its
 * valid slots one by one). */
#define STORE_K(k, val)                                                                    \
    do {                                                                                    \
        if (m == VW) {                                                                      \
            GSTORE((val), o + (k) * VW);                                                    \
        } else {                                                                            \
            lanes_t res_;                                                                   \
            res_.v = (val);                                                                 \
            for (int i_ = 0; i_ < VW; ++i_) {                                               \
                if ((k) * VW + i_ < m * DIM) {                                              \
                    o[(k) * VW + i_] = res_.s[i_];                                          \
                }                                                                           \
            }                                                                               \
        }                                                                                   \
    } while (0)

/* The parameters of the block of m valid points at x + i0 (m == VW: one vector load); in a
 * tail block the unused lanes repeat the last valid point, and only valid slots are stored, so
 * no out-of-range address is read or written. */
#define LOAD_BLOCK(xv, x, i0, m)                                                           \
    do {                                                                                    \
        if ((m) == VW) {                                                                    \
            (xv) = GLOAD((x) + (i0));                                                       \
        } else {                                                                            \
            lanes_t xs_;                                                                    \
            _Pragma("unroll") for (int l_ = 0; l_ < VW; ++l_) {                             \
                xs_.s[l_] = (x)[(i0) + (l_ < (m) ? l_ : (m) - 1)];                          \
            }                                                                               \
            (xv) = xs_.v;                                                                   \
        }                                                                                   \
    } while (0)

/* DIM <= 8: the DIM triangles advance together, level by level (the component loop innermost),
 * so the out-of-order core overlaps DIM independent dependency chains instead of waiting on one
 * chain of N dependent levels (A/B, float32, 1e6 points: degree 15 ~59 -> ~127, degree 30
 * ~15 -> ~36 M points/s; degree 5 is memory-bound and unchanged). Larger DIM: one component at
 * a time, not unrolled, so that the code stays small. */
#if DIM <= 8
#define INTERLEAVE 1
#else
#define INTERLEAVE 0
#endif

#if BZ_KERNELS & 1
kernel void bezier_eval(const int n,
                        global const real_t *restrict x,
                        global real_t *restrict out,
                        global const real_t *restrict ct)
{
    const long i0 = (long)get_global_id(0) * VW;
    if (i0 >= n) {
        return;
    }
    const int m = (i0 + VW <= n) ? VW : (int)(n - i0); /* valid points in this block */
    vec_t xv;
    LOAD_BLOCK(xv, x, i0, m);
#if VW > 1 && !HAVE_SWZ
    lanes_t xb;
    xb.v = xv;
#endif

    global real_t *o = out + i0 * DIM;
#if INTERLEAVE
    vec_t vk[DIM], uk[DIM], bk[DIM][N + 1];
#pragma unroll
    for (int k = 0; k < DIM; ++k) {
        vk[k] = XK(k);
        uk[k] = (real_t)1 - vk[k];
#pragma unroll
        for (int j = 0; j <= N; ++j) {
            bk[k][j] = CLOAD(ct + ((long)k * (N + 1) + j) * VW);
        }
    }
#pragma unroll
    for (int r = 1; r <= N; ++r) {
#pragma unroll
        for (int j = 0; j <= N - r; ++j) {
#pragma unroll
            for (int k = 0; k < DIM; ++k) {
                bk[k][j] = uk[k] * bk[k][j] + vk[k] * bk[k][j + 1];
            }
        }
    }
#pragma unroll
    for (int k = 0; k < DIM; ++k) {
        STORE_K(k, bk[k][0]);
    }
#else
#pragma unroll 1
    for (int k = 0; k < DIM; ++k) {
        const vec_t v = XK(k);
        const vec_t u = (real_t)1 - v;
        global const real_t *ck = ct + (long)k * (N + 1) * VW;
        vec_t b[N + 1];
#pragma unroll
        for (int j = 0; j <= N; ++j) {
            b[j] = CLOAD(ck + j * VW);
        }
#pragma unroll
        for (int r = 1; r <= N; ++r) {
#pragma unroll
            for (int j = 0; j <= N - r; ++j) {
                b[j] = u * b[j] + v * b[j + 1];
            }
        }
        STORE_K(k, b[0]);
    }
#endif
}
#endif /* BZ_KERNELS & 1 */

/* ------------------------------------------------------------------------------------------
 * Rational Bezier curves (host side: clinterp/bezier.py, _rational_cl).
 *
 * Extra compile-time constant: NU, the derivative order (>= 0). DIM is the number of Cartesian
 * components; the homogeneous curve has DIM + 1 (the last one the weight polynomial W).
 *
 * Inputs:  x   (n,)    parameter values
 * Outputs: out (n, DIM) P^(NU)(x), row-major
 * Consts:  hc  the hodographs q = 0..NU of the homogeneous control points [w c, w] (formed in
 *              float64 on the host and rounded once), one after the other: order q has degree
 *              DEG(q) = max(N - q, 0) and is stored as (DIM + 1, DEG(q) + 1), component-major.
 *
 * Layout: a work-item owns VW consecutive points, one per lane (no permutation: the division
 * and the Leibniz rule need the weight of the same point, which lives in the same lane). Each
 * homogeneous component is evaluated by de Casteljau (as bezier_eval) and
 *   P^(m) = (A^(m) - sum_{j=1..m} binom(m, j) W^(j) P^(m-j)) / W      (m = 0..NU)
 * with one division per component and order (for NU = 0: P = A / W). Components are
 * independent given W, W', ..., so the private arrays are sized by N and NU only.
 * ------------------------------------------------------------------------------------------ */
#ifndef NU
#define NU 0
#endif
#define RB_DEG(q) ((N) - (q) > 0 ? (N) - (q) : 0)

/* de Casteljau of one homogeneous component: deg + 1 coefficients at p (broadcast to lanes) */
#define RB_CASTELJAU(res, p, deg)                                                          \
    do {                                                                                    \
        vec_t b_[N + 1];                                                                    \
        _Pragma("unroll") for (int j_ = 0; j_ <= (deg); ++j_) {                             \
            b_[j_] = (vec_t)((p)[j_]);                                                      \
        }                                                                                   \
        _Pragma("unroll") for (int r_ = 1; r_ <= (deg); ++r_) {                             \
            _Pragma("unroll") for (int j_ = 0; j_ <= (deg) - r_; ++j_) {                    \
                b_[j_] = u * b_[j_] + xv * b_[j_ + 1];                                      \
            }                                                                               \
        }                                                                                   \
        (res) = b_[0];                                                                      \
    } while (0)

#if BZ_KERNELS & 2
kernel void bezier_rational(const int n,
                            global const real_t *restrict x,
                            global real_t *restrict out,
                            global const real_t *restrict hc)
{
    const long i0 = (long)get_global_id(0) * VW;
    if (i0 >= n) {
        return;
    }
    const int m = (i0 + VW <= n) ? VW : (int)(n - i0); /* valid points in this block */
    vec_t xv;
    LOAD_BLOCK(xv, x, i0, m);
    const vec_t u = (real_t)1 - xv;

    /* W^(q), q = 0..NU */
    vec_t wq[NU + 1];
    {
        int off = 0;
#pragma unroll
        for (int q = 0; q <= NU; ++q) {
            global const real_t *p = hc + off + DIM * (RB_DEG(q) + 1);
            RB_CASTELJAU(wq[q], p, RB_DEG(q));
            off += (DIM + 1) * (RB_DEG(q) + 1);
        }
    }
    global real_t *o = out + i0 * DIM;
#pragma unroll 1
    for (int k = 0; k < DIM; ++k) {
        vec_t pq[NU + 1];
        int off = 0;
#pragma unroll
        for (int q = 0; q <= NU; ++q) {
            vec_t a;
            global const real_t *p = hc + off + k * (RB_DEG(q) + 1);
            RB_CASTELJAU(a, p, RB_DEG(q));
            real_t cb = (real_t)1;
#pragma unroll
            for (int j = 1; j <= q; ++j) {
                cb = cb * (real_t)(q - j + 1) / (real_t)j; /* binom(q, j), exact */
                a = a - (cb * wq[j]) * pq[q - j];
            }
            pq[q] = a / wq[0];
            off += (DIM + 1) * (RB_DEG(q) + 1);
        }
        lanes_t r;
        r.v = pq[NU];
        for (int l = 0; l < m; ++l) {
            o[(long)l * DIM + k] = r.s[l];
        }
    }
}
#endif /* BZ_KERNELS & 2 */

/* ------------------------------------------------------------------------------------------
 * Piecewise Bezier (Bernstein) polynomials, scipy.interpolate.BPoly's layout (host side:
 * clinterp/piecewise.py). One point per work-item.
 *
 * Inputs:  x   (n,)                 points
 * Outputs: out (n, DIM)             values, row-major
 * Consts:  xb  (nint + 1,)          breakpoints, strictly monotone
 *          cc  (nint, DIM, N + 1)   Bernstein coefficients of each interval, component-major
 *          tab (nc,)                interval search table (clinterp.bspline._search_table on
 *                                   the ascending breakpoints sgn * xb, degree 0)
 * Scalars: nint  number of intervals (>= 1); nc, win, lo, inv: the search table's cells, window,
 *          origin (sgn * xb[0]) and cells per unit; sgn  +1 (increasing xb) or -1 (decreasing);
 *          extrap  0: points outside [xb[0], xb[nint]] give NaN.
 *
 * Interval of a point (BPoly's rule, on y = sgn * x, which is exact): the largest i in
 * 0..nint-1 with sgn * xb[i] <= y, 0 below the first breakpoint; a point exactly on a
 * breakpoint takes the interval to its right except the last breakpoint, which belongs to the
 * last interval. The table gives s = tab[q] for the cell q = clamp(floor((y - lo) * inv), 0,
 * nc - 1) of y, and the interval lies in s .. s + win (the host widens each cell by its
 * neighbours, so rounding of q cannot miss it, and keeps s + win <= nint - 1); a branchless
 * bisection over that window, whose trip count depends on win only, finds it (every probe
 * index is in s + 1 .. s + win). Then s = (x - xb[i]) / (xb[i+1] - xb[i]) and de Casteljau on
 * the interval's coefficients (outside [0, 1] for extrapolated points). NaN points give NaN
 * (also for N = 0, where the polynomial would not use s).
 * ------------------------------------------------------------------------------------------ */
#if BZ_KERNELS & 4
kernel void bpoly_eval(const int n,
                       global const real_t *restrict x,
                       global real_t *restrict out,
                       global const real_t *restrict xb,
                       global const real_t *restrict cc,
                       global const int *restrict tab,
                       const int nint,
                       const int nc,
                       const int win,
                       const real_t lo,
                       const real_t inv,
                       const real_t sgn,
                       const int extrap)
{
    const long gid = get_global_id(0);
    if (gid >= n) {
        return;
    }
    const real_t xv = x[gid];
    const real_t y = sgn * xv;
    global real_t *o = out + gid * DIM;
    if (isnan(xv) || (!extrap && (y < sgn * xb[0] || y > sgn * xb[nint]))) {
        for (int k = 0; k < DIM; ++k) {
            o[k] = REAL_NAN;
        }
        return;
    }
    const real_t cell = clamp((y - lo) * inv, (real_t)0, (real_t)(nc - 1));
    int base = tab[(int)cell];
    int len = win + 1;
    while (len > 1) {
        const int h = len >> 1;
        base = (sgn * xb[base + h] <= y) ? base + h : base;
        len -= h;
    }
    const real_t x0 = xb[base];
    const real_t s = (xv - x0) / (xb[base + 1] - x0);
    const real_t t = (real_t)1 - s;
    global const real_t *cp = cc + (long)base * DIM * (N + 1);
#pragma unroll 1
    for (int k = 0; k < DIM; ++k) {
        real_t b[N + 1];
#pragma unroll
        for (int j = 0; j <= N; ++j) {
            b[j] = cp[k * (N + 1) + j];
        }
#pragma unroll
        for (int r = 1; r <= N; ++r) {
#pragma unroll
            for (int j = 0; j <= N - r; ++j) {
                b[j] = t * b[j] + s * b[j + 1];
            }
        }
        o[k] = b[0];
    }
}
#endif /* BZ_KERNELS & 4 */
