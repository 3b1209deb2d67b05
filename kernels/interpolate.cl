/* B-spline design matrix rows (clinterp/interpolate.py, design_matrix): for each point x the
 * knot interval i and the K+1 non-zero basis values N_{i-K..i, K}(x), as
 * scipy.interpolate.BSpline.design_matrix computes them.
 *
 * Compile-time constants: K (degree, 0 <= K <= 25), PPI (points per work-item in vector lanes,
 * 1 = scalar, else 2, 4, 8 or 16), DM_PAIRS (float32 only: knots as compensated pairs, see below).
 *
 * Host contract:
 *   x      the points, real_t (already checked against the base interval by the host when
 *          extrapolate=False: the kernel always extends the end pieces);
 *   data   (n, K+1) real_t: row p holds N_{i-K+r, K}(x_p), r = 0..K;
 *   cols   (n, K+1) int:    row p holds the column indices i-K+r (CSR indices);
 *   t      knots, len(t) = nb + K + 1 (nb basis functions), in real_t; float32 with DM_PAIRS=1:
 *          t[j] = fl32(knot_j) and tl[j] = fl32(knot_j - t[j]) (formed in float64 on the host),
 *          every knot difference is then compensated (x - knot = (x - t) - tl, knot_b - knot_a =
 *          (t_b - t_a) + (tl_b - tl_a)) and knot <= x is ((x - t) - tl) >= 0, exact for the pair;
 *   tab    the interval search table of clinterp.bspline._search_table over the boundaries
 *          t[K+1 .. nb-1]: q = clamp(floor((x - lo) * inv), 0, nc-1), s = tab[q] and the
 *          interval is i = s + #{ j in s+1 .. s+win : knot_j <= x } with K <= s, s + win <=
 *          nb - 1. That is scipy's rule: the largest i <= nb-1 with knot_i <= x, at least K
 *          (no skipping of empty intervals: an empty interval's row is computed as scipy does).
 * The triangle is de Boor's BSPLVB in the form of scipy's _deBoor_D (__fitpack.h):
 *   h[0] = 1; for j = 1..K: hh = h; h[0] = 0; for m = 1..j: xb = t[i+m], xa = t[i+m-j];
 *   if xb == xa: h[m] = 0 else { w = hh[m-1] / (xb - xa); h[m-1] += w (xb - x); h[m] = w (x - xa) }
 * No fma()/mad() builtins (slow on PoCL, see common.h).
 */
#ifndef K
#define K 3 /* default for the loader test; the host always passes -DK */
#endif
#ifndef PPI
#define PPI 1
#endif
#ifndef DM_PAIRS
#define DM_PAIRS 0
#endif
#if DM_PAIRS && REAL_IS_DOUBLE
#error "DM_PAIRS is for float32 builds only"
#endif

/* no contraction of a*b + c into an FMA: the rows are then bit-identical to scipy's (its C++
   _deBoor_D is compiled without FMA on x86-64), at no measurable cost on PoCL */
#pragma OPENCL FP_CONTRACT OFF

#define K1 ((K) + 1)

#if DM_PAIRS
#define TL_PARAM global const real_t *tl,
#define TL_ARG tl,
#define KNOT_LE(j, xv) ((((xv) - t[j]) - tl[j]) >= REAL(0))
#else
#define TL_PARAM
#define TL_ARG
#define KNOT_LE(j, xv) (t[j] <= (xv))
#endif

#if K <= 8
#define UNROLL _Pragma("unroll")
#else
#define UNROLL _Pragma("unroll 1")
#endif

/* interval index of xv: see the contract above */
inline int dm_interval(global const real_t *t, TL_PARAM global const int *tab, const int nc,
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

/* one point, scalar (the reference path of the kernel, and the tail of a vector item) */
inline void dm_point(const int p, global const real_t *x, global real_t *data, global int *cols,
                     global const real_t *t, TL_PARAM global const int *tab, const int nc,
                     const int win, const real_t lo, const real_t inv)
{
    const real_t xv = x[p];
    const int i = dm_interval(t, TL_ARG tab, nc, win, lo, inv, xv);
    real_t h[K1];
    h[0] = REAL(1);
#if K > 0
    real_t hh[K1];
    for (int j = 1; j <= K; ++j) {
        for (int m = 0; m < j; ++m) {
            hh[m] = h[m];
        }
        h[0] = REAL(0);
        for (int m = 1; m <= j; ++m) {
            const int b = i + m, a = i + m - j;
#if DM_PAIRS
            const real_t span = (t[b] - t[a]) + (tl[b] - tl[a]);
            const real_t right = (t[b] - xv) + tl[b];
            const real_t left = (xv - t[a]) - tl[a];
#else
            const real_t span = t[b] - t[a];
            const real_t right = t[b] - xv;
            const real_t left = xv - t[a];
#endif
            if (span == REAL(0)) {
                h[m] = REAL(0);
                continue;
            }
            const real_t w = hh[m - 1] / span;
            h[m - 1] = h[m - 1] + w * right;
            h[m] = w * left;
        }
    }
#endif
    global real_t *o = data + (size_t)p * K1;
    global int *oc = cols + (size_t)p * K1;
    for (int r = 0; r <= K; ++r) {
        o[r] = h[r];
        oc[r] = i - K + r;
    }
}

#if PPI == 1
kernel void design_rows(const int n, global const real_t *x, global real_t *data,
                        global int *cols, global const real_t *t, TL_PARAM
                        global const int *tab, const int nc, const int win, const real_t lo,
                        const real_t inv)
{
    const int gid = get_global_id(0);
    if (gid >= n) {
        return;
    }
    dm_point(gid, x, data, cols, t, TL_ARG tab, nc, win, lo, inv);
}
#else
/* PPI points per work-item in the lanes of explicit vectors, gathered lane by lane (the
   portable form; PoCL does not vectorise the data-dependent loads across work-items). */
#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#if REAL_IS_DOUBLE
#define RV CAT(double, PPI)
#define MASKI(v) CAT(convert_int, PPI)(v)
#else
#define RV CAT(float, PPI)
#define MASKI(v) (v)
#endif
#define IV CAT(int, PPI)
#define CONVI(v) CAT(convert_int, PPI)(v)
#define VLOADR CAT(vload, PPI)

#define G2_(p, iv) (p)[(iv).s0], (p)[(iv).s1]
#define G4_(p, iv) (p)[(iv).s0], (p)[(iv).s1], (p)[(iv).s2], (p)[(iv).s3]
#define G8_(p, iv) G4_(p, iv), (p)[(iv).s4], (p)[(iv).s5], (p)[(iv).s6], (p)[(iv).s7]
#define G16_(p, iv) G8_(p, iv), (p)[(iv).s8], (p)[(iv).s9], (p)[(iv).sa], (p)[(iv).sb], \
    (p)[(iv).sc], (p)[(iv).sd], (p)[(iv).se], (p)[(iv).sf]
#if PPI == 2
#define GATHER(p, iv) ((RV)(G2_(p, iv)))
#define GATHERI(p, iv) ((IV)(G2_(p, iv)))
#define SCATTER(o, v, r) do { (o)[0 * K1 + (r)] = (v).s0; (o)[1 * K1 + (r)] = (v).s1; } while (0)
#elif PPI == 4
#define GATHER(p, iv) ((RV)(G4_(p, iv)))
#define GATHERI(p, iv) ((IV)(G4_(p, iv)))
#define SC4_(o, v, r) (o)[0 * K1 + (r)] = (v).s0; (o)[1 * K1 + (r)] = (v).s1; \
    (o)[2 * K1 + (r)] = (v).s2; (o)[3 * K1 + (r)] = (v).s3
#define SCATTER(o, v, r) do { SC4_(o, v, r); } while (0)
#elif PPI == 8
#define GATHER(p, iv) ((RV)(G8_(p, iv)))
#define GATHERI(p, iv) ((IV)(G8_(p, iv)))
#define SC8_(o, v, r) (o)[0 * K1 + (r)] = (v).s0; (o)[1 * K1 + (r)] = (v).s1; \
    (o)[2 * K1 + (r)] = (v).s2; (o)[3 * K1 + (r)] = (v).s3; (o)[4 * K1 + (r)] = (v).s4; \
    (o)[5 * K1 + (r)] = (v).s5; (o)[6 * K1 + (r)] = (v).s6; (o)[7 * K1 + (r)] = (v).s7
#define SCATTER(o, v, r) do { SC8_(o, v, r); } while (0)
#elif PPI == 16
#define GATHER(p, iv) ((RV)(G16_(p, iv)))
#define GATHERI(p, iv) ((IV)(G16_(p, iv)))
#define SC16_(o, v, r) (o)[0 * K1 + (r)] = (v).s0; (o)[1 * K1 + (r)] = (v).s1; \
    (o)[2 * K1 + (r)] = (v).s2; (o)[3 * K1 + (r)] = (v).s3; (o)[4 * K1 + (r)] = (v).s4; \
    (o)[5 * K1 + (r)] = (v).s5; (o)[6 * K1 + (r)] = (v).s6; (o)[7 * K1 + (r)] = (v).s7; \
    (o)[8 * K1 + (r)] = (v).s8; (o)[9 * K1 + (r)] = (v).s9; (o)[10 * K1 + (r)] = (v).sa; \
    (o)[11 * K1 + (r)] = (v).sb; (o)[12 * K1 + (r)] = (v).sc; (o)[13 * K1 + (r)] = (v).sd; \
    (o)[14 * K1 + (r)] = (v).se; (o)[15 * K1 + (r)] = (v).sf
#define SCATTER(o, v, r) do { SC16_(o, v, r); } while (0)
#else
#error "PPI must be 1, 2, 4, 8 or 16"
#endif

kernel void design_rows(const int n, global const real_t *x, global real_t *data,
                        global int *cols, global const real_t *t, TL_PARAM
                        global const int *tab, const int nc, const int win, const real_t lo,
                        const real_t inv)
{
    const int p0 = get_global_id(0) * PPI;
    if (p0 >= n) {
        return;
    }
    if (p0 + PPI > n) { /* partial last item: scalar */
        for (int p = p0; p < n; ++p) {
            dm_point(p, x, data, cols, t, TL_ARG tab, nc, win, lo, inv);
        }
        return;
    }
    const RV xv = VLOADR(0, x + p0);
    const RV u = clamp((xv - lo) * inv, (RV)(REAL(0)), (RV)((real_t)(nc - 1)));
    const IV s = GATHERI(tab, CONVI(u));
    IV base = s + 1;
    int len = win;
    while (len > 1) {
        const int hlf = len >> 1;
        const IV cand = base + hlf;
        const RV tv = GATHER(t, cand);
#if DM_PAIRS
        const RV tlv = GATHER(tl, cand);
        base = select(base, cand, MASKI(((xv - tv) - tlv) >= (RV)(REAL(0))));
#else
        base = select(base, cand, MASKI(tv <= xv));
#endif
        len -= hlf;
    }
    IV cnt = base - (s + 1);
    if (win > 0) {
        const RV tv = GATHER(t, base);
#if DM_PAIRS
        const RV tlv = GATHER(tl, base);
        cnt = select(cnt, cnt + 1, MASKI(((xv - tv) - tlv) >= (RV)(REAL(0))));
#else
        cnt = select(cnt, cnt + 1, MASKI(tv <= xv)); /* (no arithmetic on masks: Oclgrind) */
#endif
    }
    const IV i = s + cnt;
    RV h[K1];
    h[0] = (RV)(REAL(1));
#if K > 0
    /* knots t[i-K+1 .. i+K] (local q = index - (i - K + 1)) */
    RV tk[2 * K];
#if DM_PAIRS
    RV tkl[2 * K];
#endif
    UNROLL for (int q = 0; q < 2 * K; ++q) {
        const IV ti = i + (1 - K + q);
        tk[q] = GATHER(t, ti);
#if DM_PAIRS
        tkl[q] = GATHER(tl, ti);
#endif
    }
    const RV zero = (RV)(REAL(0)), one = (RV)(REAL(1));
    RV hh[K1];
    UNROLL for (int j = 1; j <= K; ++j) {
        UNROLL for (int m = 0; m < j; ++m) {
            hh[m] = h[m];
        }
        h[0] = zero;
        UNROLL for (int m = 1; m <= j; ++m) {
            const int b = m + K - 1, a = m - j + K - 1; /* local indices of t[i+m], t[i+m-j] */
#if DM_PAIRS
            const RV span = (tk[b] - tk[a]) + (tkl[b] - tkl[a]);
            const RV right = (tk[b] - xv) + tkl[b];
            const RV left = (xv - tk[a]) - tkl[a];
#else
            const RV span = tk[b] - tk[a];
            const RV right = tk[b] - xv;
            const RV left = xv - tk[a];
#endif
            /* span == 0: h[m] = 0 and h[m-1] unchanged (w = 0; right, left are finite) */
            const RV w = select(hh[m - 1] / select(span, one, span == zero), zero, span == zero);
            h[m - 1] = h[m - 1] + w * right;
            h[m] = w * left;
        }
    }
#endif
    global real_t *o = data + (size_t)p0 * K1;
    global int *oc = cols + (size_t)p0 * K1;
    UNROLL for (int r = 0; r <= K; ++r) {
        SCATTER(o, h[r], r);
        const IV col = i + (r - K);
        SCATTER(oc, col, r);
    }
}
#endif
