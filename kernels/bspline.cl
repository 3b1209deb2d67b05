/* B-spline evaluation by de Boor's algorithm (standard knot convention, ERRATA 4).
 *
 * Compile-time constants: K (degree >= 0), DIM (values per coefficient, >= 1), PPI (points per
 * work-item, 1, 2, 4, 8 or 16, handled in vector lanes of width PPI; 1 = scalar).
 * Private arrays are sized by K only (0 <= K <= 25, clinterp.reference.bspline.MAX_DEGREE: at
 * most 2K + K(K+1)/2 + K + 1 reals or vectors); DIM is a stride and a loop bound, never an
 * array size, and the value loop is unrolled only for DIM <= BSP_UNROLL_VALUES (with K <= 8),
 * so any value count compiles to the same small code (the host keeps n * DIM and 16 * DIM
 * below 2**31: int indices).
 *
 * Host contract (clinterp/bspline.py):
 *   t      knots, len(t) = n + K + 1, in real_t; float64: the knots themselves;
 *   tl     float32 with BSP_PAIRS=1 only: the knots as compensated pairs t[j] + tl[j], t[j] =
 *          fl32(knot), tl[j] = fl32(knot - t[j]) (formed in float64 on the host), so knots that
 *          float32 cannot separate (1e6 + 0.01 j, clusters 1 + 1e-7 j) stay distinct. Every knot
 *          difference is then compensated: x - knot = (x - t) - tl, knot_a - knot_b =
 *          (t_a - t_b) + (tl_a - tl_b), and knot <= x is ((x - t) - tl) >= 0, whose sign is
 *          exact for the pair (x - t is exact when x, t are within a factor 2, and otherwise
 *          |x - t| >> |tl|);
 *   c      coefficients (n, DIM), row-major;
 *   tab    search table over nc uniform cells of the base interval [lo, hi]: the cell of x is
 *          q = clamp(floor((x - lo) * inv), 0, nc-1) and its interval lies in
 *          s .. s + win with s = tab[q] (the host widens every cell by its neighbours, so the
 *          rounding of q cannot miss it, and keeps s >= first, s + win <= last, the first and
 *          last non-empty intervals);
 *   the interval of x is i = s + #{ j in s+1 .. s+win : knot[j] <= x }, found by a branchless
 *   bisection whose trip count depends on win only (uniform across work-items), so every point
 *   gets t[i] < t[i+1] and de Boor never divides by zero;
 *   extrap = 0: points outside [lo, hi] give NaN (lo, hi: the end knots in real_t; for float32
 *          the host re-applies the exact rule).
 * float64 builds (and float32 builds with BSP_PAIRS=0) compile exactly the plain expressions
 * (x - t, t_a - t_b, t <= x) and take no tl argument. No fma()/mad() builtins (slow on PoCL,
 * see common.h).
 * With PPI > 1 on an AVX-512 CPU (PoCL defines __AVX512F__) the lanes are loaded with hardware
 * gathers; -DBSP_GENERIC=1 forces the portable lane-by-lane form that other devices use.
 *
 * Optional features (the host passes these defines only when it needs them, so the plain build is
 * the same program as before they existed):
 *   BSP_RATIONAL=1  NURBS: c holds the homogeneous rows (w_j c_j, w_j), shape (n, DIM + 1); the
 *          kernel runs de Boor on the weight column first, then on each value column, and writes
 *          DIM values A / W (one division per value, the rational curve itself).
 *   BSP_PERIODIC=1  extrapolate='periodic' (scipy's rule): each x is first mapped to
 *          lo + r, r = fmod(x - lo, per) (+ per when r < 0: numpy's remainder, the sign of the
 *          divisor), per = the period t[n] - t[k] rounded once by the host (an extra trailing
 *          scalar argument); the host passes extrap = 1. In float64 this is scipy's own
 *          computation (fmod is exact); in float32 x - lo and per are rounded (see
 *          clinterp/bspline.py for the bound).
 */
#ifndef K
#define K 3 /* default for the loader test; the host always passes -DK */
#endif
#ifndef DIM
#define DIM 3 /* default; the host always passes -DDIM */
#endif

#define NALPHA ((K) * ((K) + 1) / 2)

#ifndef BSP_RATIONAL
#define BSP_RATIONAL 0
#endif
#ifndef BSP_PERIODIC
#define BSP_PERIODIC 0
#endif
/* row stride of c: DIM values, plus the weight column of a rational spline */
#define CS ((DIM) + (BSP_RATIONAL))
#if BSP_PERIODIC
#define PER_PARAM , const real_t per
#define PER_ARG , per
#else
#define PER_PARAM
#define PER_ARG
#endif

/* knots as compensated pairs (float32 only, see the contract). The host passes -DBSP_PAIRS=1
   for float32 knots that float32 does not hold exactly and 0 otherwise (all tl = 0: the pair
   expressions would give the same bits, so the plain ones are compiled). */
#ifndef BSP_PAIRS
#if REAL_IS_DOUBLE
#define BSP_PAIRS 0
#else
#define BSP_PAIRS 1
#endif
#endif
#if BSP_PAIRS && REAL_IS_DOUBLE
#error "BSP_PAIRS is for float32 builds only"
#endif

#if BSP_PAIRS
#define TL_PARAM global const real_t *tl,
#define TL_ARG tl,
/* knot[j] <= xv, exactly for the pair */
#define KNOT_LE(j, xv) ((((xv) - t[j]) - tl[j]) >= REAL(0))
#else
#define TL_PARAM
#define TL_ARG
#define KNOT_LE(j, xv) (t[j] <= (xv))
#endif

/* full unrolling of the vector path keeps the triangle in registers; above degree 8 the code
   grows as K^2 * DIM and compiling it takes seconds, so high degrees keep their loops */
#if K <= 8
#define UNROLL _Pragma("unroll")
#else
#define UNROLL _Pragma("unroll 1")
#endif
/* the loop over the DIM values of a point: unrolled for a few values (a 3-D curve), a loop for
   more (the code would grow as DIM: 8192 values crashed the compiler's stack) */
#define BSP_UNROLL_VALUES 16
#if K <= 8 && DIM <= BSP_UNROLL_VALUES
#define UNROLL_V _Pragma("unroll")
#else
#define UNROLL_V _Pragma("unroll 1")
#endif

/* interval index of xv: see the contract above */
inline int bsp_interval(global const real_t *t, TL_PARAM global const int *tab, const int nc,
                        const int win, const real_t lo, const real_t inv, const real_t xv)
{
    const real_t u = clamp((xv - lo) * inv, REAL(0), (real_t)(nc - 1));
    const int s = tab[(int)u];
    int base = s + 1;
    int len = win;
    while (len > 1) {
        const int h = len >> 1;
        base = KNOT_LE(base + h, xv) ? base + h : base;
        len -= h;
    }
    int cnt = base - (s + 1);
    if (win > 0) {
        cnt += KNOT_LE(base, xv) ? 1 : 0;
    }
    return s + cnt;
}

/* one point, scalar: the reference path of the kernel (also the tail of a vector item) */
inline void bsp_point(const int gid,
                      global const real_t *x,
                      global real_t *out,
                      global const real_t *t,
                      TL_PARAM
                      global const real_t *c,
                      global const int *tab,
                      const int nc,
                      const int win,
                      const int extrap,
                      const real_t lo,
                      const real_t hi,
                      const real_t inv PER_PARAM)
{
#if BSP_PERIODIC
    real_t xv;
    {
        real_t r = fmod(x[gid] - lo, per);
        r = r < REAL(0) ? r + per : r;
        xv = lo + r;
    }
#else
    const real_t xv = x[gid];
#endif
    const int i = bsp_interval(t, TL_ARG tab, nc, win, lo, inv, xv);
    global real_t *o = out + (size_t)gid * DIM;
    if (!extrap && (xv < lo || xv > hi)) {
        for (int dd = 0; dd < DIM; ++dd) {
            o[dd] = REAL_NAN;
        }
        return;
    }
    global const real_t *cp = c + (size_t)(i - K) * CS;
#if K > 0
    /* alphas of the triangle, level r = 1..K, j = K..r (local indices), computed once for all
       DIM components: a = (x - t[i-K+j]) / (t[i+j+1-r] - t[i-K+j]) */
    real_t tk[2 * K];
    for (int q = 0; q < 2 * K; ++q) {
        tk[q] = t[i - K + 1 + q];
    }
#if BSP_PAIRS
    real_t tkl[2 * K];
    for (int q = 0; q < 2 * K; ++q) {
        tkl[q] = tl[i - K + 1 + q];
    }
#endif
    real_t alpha[NALPHA];
    {
        int q = 0;
        for (int r = 1; r <= K; ++r) {
            for (int j = K; j >= r; --j) {
#if BSP_PAIRS
                const real_t th = tk[j - 1], tlo = tkl[j - 1];
                alpha[q++] = ((xv - th) - tlo) / ((tk[j + K - r] - th) + (tkl[j + K - r] - tlo));
#else
                const real_t tl = tk[j - 1];
                alpha[q++] = (xv - tl) / (tk[j + K - r] - tl);
#endif
            }
        }
    }
#if BSP_RATIONAL
    /* the weight column first (e = 0 is column DIM), then each value divided by it */
    real_t wsum = REAL(1);
    for (int e = 0; e <= DIM; ++e) {
        const int dd = e == 0 ? DIM : e - 1;
#else
    for (int dd = 0; dd < DIM; ++dd) {
#endif
        real_t d[K + 1];
        for (int j = 0; j <= K; ++j) {
            d[j] = cp[j * CS + dd];
        }
        int q = 0;
        for (int r = 1; r <= K; ++r) {
            for (int j = K; j >= r; --j) {
                d[j] = d[j - 1] + alpha[q++] * (d[j] - d[j - 1]);
            }
        }
#if BSP_RATIONAL
        if (e == 0) {
            wsum = d[K];
        } else {
            o[dd] = d[K] / wsum;
        }
#else
        o[dd] = d[K];
#endif
    }
#else
    for (int dd = 0; dd < DIM; ++dd) {
#if BSP_RATIONAL
        o[dd] = cp[dd] / cp[DIM];
#else
        o[dd] = cp[dd];
#endif
    }
#endif
}

#ifndef PPI
#define PPI 1
#endif

#if PPI == 1
kernel void bspline_eval(const int n,
                         global const real_t *x,
                         global real_t *out,
                         global const real_t *t,
                         TL_PARAM
                         global const real_t *c,
                         global const int *tab,
                         const int nc,
                         const int win,
                         const int extrap,
                         const real_t lo,
                         const real_t hi,
                         const real_t inv PER_PARAM)
{
    const int gid = get_global_id(0);
    if (gid >= n) {
        return;
    }
    bsp_point(gid, x, out, t, TL_ARG c, tab, nc, win, extrap, lo, hi, inv PER_ARG);
}
#else
/* PPI points per work-item in the lanes of explicit vectors (PoCL does not vectorise the
   data-dependent gathers of the scalar path across work-items). */
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#if REAL_IS_DOUBLE
#define RV CAT(double, PPI)
#define MASKI(v) CAT(convert_int, PPI)(v)
#define CONVI(v) CAT(convert_int, PPI)(v)
#else
#define RV CAT(float, PPI)
#define MASKI(v) (v)
#define CONVI(v) CAT(convert_int, PPI)(v)
#endif
#define IV CAT(int, PPI)
#define VLOADR CAT(vload, PPI)
#if defined(__AVX512F__) && !REAL_IS_DOUBLE && PPI == 16 && !defined(BSP_GENERIC)
/* PoCL on an AVX-512 CPU: hardware gathers/scatters (the generic lane-by-lane form below
   compiles to scalar loads and inserts). Other devices, and Oclgrind, take the generic path. */
#define GATHER(p, iv) __builtin_ia32_gathersiv16sf((float16)(0.0f), (p), (iv), (ushort)0xffff, 4)
#define SCATTER_AVX(p, iv, v) __builtin_ia32_scattersiv16sf((p), (ushort)0xffff, (iv), (v), 4)
#define GATHERI(p, iv) __builtin_ia32_gathersiv16si((int16)(0), (p), (iv), (ushort)0xffff, 4)
#elif defined(__AVX512F__) && REAL_IS_DOUBLE && PPI == 8 && !defined(BSP_GENERIC)
#define GATHER(p, iv) __builtin_ia32_gathersiv8df((double8)(0.0), (p), (iv), (uchar)0xff, 8)
#define SCATTER_AVX(p, iv, v) __builtin_ia32_scattersiv8df((p), (uchar)0xff, (iv), (v), 8)
#define GATHERI(p, iv) ((int8)(GATHER8_(p, iv)))
#elif PPI == 2
#define GATHER(p, iv) ((RV)(GATHER2_(p, iv)))
#define GATHERI(p, iv) ((IV)(GATHER2_(p, iv)))
#elif PPI == 4
#define GATHER(p, iv) ((RV)(GATHER4_(p, iv)))
#define GATHERI(p, iv) ((IV)(GATHER4_(p, iv)))
#elif PPI == 8
#define GATHER(p, iv) ((RV)(GATHER8_(p, iv)))
#define GATHERI(p, iv) ((IV)(GATHER8_(p, iv)))
#elif PPI == 16
#define GATHER(p, iv) ((RV)(GATHER16_(p, iv)))
#define GATHERI(p, iv) ((IV)(GATHER16_(p, iv)))
#else
#error "PPI must be 1, 2, 4, 8 or 16"
#endif

#define GATHER2_(p, iv) (p)[(iv).s0], (p)[(iv).s1]
#define GATHER4_(p, iv) (p)[(iv).s0], (p)[(iv).s1], (p)[(iv).s2], (p)[(iv).s3]
#define GATHER8_(p, iv) (p)[(iv).s0], (p)[(iv).s1], (p)[(iv).s2], (p)[(iv).s3], (p)[(iv).s4], (p)[(iv).s5], (p)[(iv).s6], (p)[(iv).s7]
#define GATHER16_(p, iv) (p)[(iv).s0], (p)[(iv).s1], (p)[(iv).s2], (p)[(iv).s3], (p)[(iv).s4], (p)[(iv).s5], (p)[(iv).s6], (p)[(iv).s7], (p)[(iv).s8], (p)[(iv).s9], (p)[(iv).sa], (p)[(iv).sb], (p)[(iv).sc], (p)[(iv).sd], (p)[(iv).se], (p)[(iv).sf]
#if PPI == 2
#define SCATTER_(o, v, dd) do { (o)[0*DIM + (dd)] = (v).s0; (o)[1*DIM + (dd)] = (v).s1; } while (0)
#elif PPI == 4
#define SCATTER_(o, v, dd) do { (o)[0*DIM + (dd)] = (v).s0; (o)[1*DIM + (dd)] = (v).s1; (o)[2*DIM + (dd)] = (v).s2; (o)[3*DIM + (dd)] = (v).s3; } while (0)
#elif PPI == 8
#define SCATTER_(o, v, dd) do { (o)[0*DIM + (dd)] = (v).s0; (o)[1*DIM + (dd)] = (v).s1; (o)[2*DIM + (dd)] = (v).s2; (o)[3*DIM + (dd)] = (v).s3; (o)[4*DIM + (dd)] = (v).s4; (o)[5*DIM + (dd)] = (v).s5; (o)[6*DIM + (dd)] = (v).s6; (o)[7*DIM + (dd)] = (v).s7; } while (0)
#elif PPI == 16
#define SCATTER_(o, v, dd) do { (o)[0*DIM + (dd)] = (v).s0; (o)[1*DIM + (dd)] = (v).s1; (o)[2*DIM + (dd)] = (v).s2; (o)[3*DIM + (dd)] = (v).s3; (o)[4*DIM + (dd)] = (v).s4; (o)[5*DIM + (dd)] = (v).s5; (o)[6*DIM + (dd)] = (v).s6; (o)[7*DIM + (dd)] = (v).s7; (o)[8*DIM + (dd)] = (v).s8; (o)[9*DIM + (dd)] = (v).s9; (o)[10*DIM + (dd)] = (v).sa; (o)[11*DIM + (dd)] = (v).sb; (o)[12*DIM + (dd)] = (v).sc; (o)[13*DIM + (dd)] = (v).sd; (o)[14*DIM + (dd)] = (v).se; (o)[15*DIM + (dd)] = (v).sf; } while (0)
#endif

kernel void bspline_eval(const int n,
                         global const real_t *x,
                         global real_t *out,
                         global const real_t *t,
                         TL_PARAM
                         global const real_t *c,
                         global const int *tab,
                         const int nc,
                         const int win,
                         const int extrap,
                         const real_t lo,
                         const real_t hi,
                         const real_t inv PER_PARAM)
{
    const int p0 = get_global_id(0) * PPI;
    if (p0 >= n) {
        return;
    }
    if (p0 + PPI > n) { /* partial last item: scalar */
        for (int p = p0; p < n; ++p) {
            bsp_point(p, x, out, t, TL_ARG c, tab, nc, win, extrap, lo, hi, inv PER_ARG);
        }
        return;
    }
#if BSP_PERIODIC
    RV xv;
    {
        RV r = fmod(VLOADR(0, x + p0) - lo, (RV)(per));
        r = select(r, r + per, r < (RV)(REAL(0)));
        xv = lo + r;
    }
#else
    const RV xv = VLOADR(0, x + p0);
#endif
    /* table cell, then a branchless bisection with a uniform trip count */
    const RV u = clamp((xv - lo) * inv, (RV)(REAL(0)), (RV)((real_t)(nc - 1)));
    const IV q = CONVI(u);
    const IV s = GATHERI(tab, q);
    IV base = s + 1;
    int len = win;
    while (len > 1) {
        const int h = len >> 1;
        const IV cand = base + h;
        const RV tv = GATHER(t, cand);
#if BSP_PAIRS
        const RV tlv = GATHER(tl, cand);
        base = select(base, cand, MASKI(((xv - tv) - tlv) >= (RV)(REAL(0))));
#else
        base = select(base, cand, MASKI(tv <= xv));
#endif
        len -= h;
    }
    IV cnt = base - (s + 1);
    if (win > 0) {
        const RV tv = GATHER(t, base);
#if BSP_PAIRS
        const RV tlv = GATHER(tl, base);
        /* (no arithmetic on masks: Oclgrind) */
        cnt = select(cnt, cnt + 1, MASKI(((xv - tv) - tlv) >= (RV)(REAL(0))));
#else
        cnt = select(cnt, cnt + 1, MASKI(tv <= xv)); /* (no arithmetic on masks: Oclgrind) */
#endif
    }
    const IV i = s + cnt;
    const IV ci = (i - K) * CS;
#if K > 0
    RV tk[2 * K];
#if BSP_PAIRS
    RV tkl[2 * K];
#endif
    UNROLL for (int q = 0; q < 2 * K; ++q) {
        const IV ti = i + (1 - K + q);
        tk[q] = GATHER(t, ti);
#if BSP_PAIRS
        tkl[q] = GATHER(tl, ti);
#endif
    }
    RV alpha[NALPHA];
    {
        int q = 0;
        UNROLL for (int r = 1; r <= K; ++r) {
            UNROLL for (int j = K; j >= r; --j) {
#if BSP_PAIRS
                const RV th = tk[j - 1], tlo = tkl[j - 1];
                alpha[q++] = ((xv - th) - tlo) / ((tk[j + K - r] - th) + (tkl[j + K - r] - tlo));
#else
                const RV tl = tk[j - 1];
                alpha[q++] = (xv - tl) / (tk[j + K - r] - tl);
#endif
            }
        }
    }
#endif
    const RV nanv = (RV)(REAL_NAN);
    global real_t *o = out + (size_t)p0 * DIM;
#ifdef SCATTER_AVX
    const IV lane = (IV)(0, 1, 2, 3, 4, 5, 6, 7
#if PPI == 16
                         , 8, 9, 10, 11, 12, 13, 14, 15
#endif
                         ) * DIM;
#endif
#if BSP_RATIONAL
    /* the weight W (column DIM) of the rational spline, divided into every value below */
    RV wv;
    {
#if K > 0
        RV d[K + 1];
        UNROLL for (int j = 0; j <= K; ++j) {
            const IV cj = ci + (j * CS + DIM);
            d[j] = GATHER(c, cj);
        }
        int q = 0;
        UNROLL for (int r = 1; r <= K; ++r) {
            UNROLL for (int j = K; j >= r; --j) {
                d[j] = d[j - 1] + alpha[q++] * (d[j] - d[j - 1]);
            }
        }
        wv = d[K];
#else
        const IV cj = ci + DIM;
        wv = GATHER(c, cj);
#endif
    }
#endif
    /* each value of the point is computed and stored in turn (no array of DIM results) */
    UNROLL_V for (int dd = 0; dd < DIM; ++dd) {
#if K > 0
        RV d[K + 1];
        UNROLL for (int j = 0; j <= K; ++j) {
            const IV cj = ci + (j * CS + dd);
            d[j] = GATHER(c, cj);
        }
        int q = 0;
        UNROLL for (int r = 1; r <= K; ++r) {
            UNROLL for (int j = K; j >= r; --j) {
                d[j] = d[j - 1] + alpha[q++] * (d[j] - d[j - 1]);
            }
        }
        RV res = d[K];
#else
        const IV cj = ci + dd;
        RV res = GATHER(c, cj);
#endif
#if BSP_RATIONAL
        res = res / wv;
#endif
        if (!extrap) {
            res = select(res, nanv, (xv < lo) | (xv > hi));
        }
#ifdef SCATTER_AVX
        SCATTER_AVX(o, lane + dd, res);
#else
        SCATTER_(o, res, dd);
#endif
    }
}
#endif
