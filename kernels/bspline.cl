/* B-spline evaluation by de Boor's algorithm (standard knot convention, ERRATA 4).
 *
 * Compile-time constants: K (degree >= 0), DIM (values per coefficient, >= 1), PPI (points per
 * work-item, a power of two handled in vector lanes of width PPI; 1 = scalar).
 *
 * Host contract (clinterp/bspline.py):
 *   t      knots, len(t) = n + K + 1, in real_t (rounded to the computation dtype);
 *   c      coefficients (n, DIM), row-major;
 *   first  first non-empty interval >= K, last = first + m the last non-empty one <= n-1;
 *   the interval of x is i = first + #{ j in first+1 .. first+m : t[j] <= x }, found by a
 *   branchless bisection whose trip count depends on m only (uniform across work-items), so
 *   every point gets t[i] < t[i+1] and de Boor never divides by zero;
 *   extrap = 0: points outside [lo, hi] give NaN.
 */
#ifndef K
#error "K (degree) must be defined"
#endif
#ifndef DIM
#error "DIM must be defined"
#endif

#define NALPHA ((K) * ((K) + 1) / 2)

/* interval index of xv: see the contract above */
inline int bsp_interval(global const real_t *t, const int first, const int m, const real_t xv)
{
    int base = first + 1;
    int len = m;
    while (len > 1) {
        const int h = len >> 1;
        base = (t[base + h] <= xv) ? base + h : base;
        len -= h;
    }
    int cnt = base - (first + 1);
    if (m > 0) {
        cnt += (t[base] <= xv) ? 1 : 0;
    }
    return first + cnt;
}

kernel void bspline_eval(const int n,
                         global const real_t *x,
                         global real_t *out,
                         global const real_t *t,
                         global const real_t *c,
                         const int first,
                         const int m,
                         const int extrap,
                         const real_t lo,
                         const real_t hi)
{
    const int gid = get_global_id(0);
    if (gid >= n) {
        return;
    }
    const real_t xv = x[gid];
    const int i = bsp_interval(t, first, m, xv);
    global real_t *o = out + (size_t)gid * DIM;
    if (!extrap && (xv < lo || xv > hi)) {
        for (int dd = 0; dd < DIM; ++dd) {
            o[dd] = REAL_NAN;
        }
        return;
    }
    global const real_t *cp = c + (size_t)(i - K) * DIM;
#if K > 0
    /* alphas of the triangle, level r = 1..K, j = K..r (local indices), computed once for all
       DIM components: a = (x - t[i-K+j]) / (t[i+j+1-r] - t[i-K+j]) */
    real_t tk[2 * K];
    for (int q = 0; q < 2 * K; ++q) {
        tk[q] = t[i - K + 1 + q];
    }
    real_t alpha[NALPHA];
    {
        int q = 0;
        for (int r = 1; r <= K; ++r) {
            for (int j = K; j >= r; --j) {
                const real_t tl = tk[j - 1];
                alpha[q++] = (xv - tl) / (tk[j + K - r] - tl);
            }
        }
    }
    for (int dd = 0; dd < DIM; ++dd) {
        real_t d[K + 1];
        for (int j = 0; j <= K; ++j) {
            d[j] = cp[j * DIM + dd];
        }
        int q = 0;
        for (int r = 1; r <= K; ++r) {
            for (int j = K; j >= r; --j) {
                d[j] = d[j - 1] + alpha[q++] * (d[j] - d[j - 1]);
            }
        }
        o[dd] = d[K];
    }
#else
    for (int dd = 0; dd < DIM; ++dd) {
        o[dd] = cp[dd];
    }
#endif
}
