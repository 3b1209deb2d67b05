/* Barycentric coordinates / interpolation on one n-simplex (clinterp/barycentric.py).
 *
 * Compile-time constants: D (dimension n of the simplex, >= 1), V (values per vertex; 0 when only
 * coordinates are wanted).
 * The host inverts the centred (n+1)x(n+1) system [[a_k - c], [1]] once (float64, rounded to real_t):
 * lambda = W [p - c, 1]. One work-item per point.
 */
#ifndef D
#define D 3 /* default for the loader test; the host always passes -DD */
#endif
#ifndef V
#define V 0
#endif
#define D1 (D + 1)

inline void bary_lambda(global const real_t *p, global const real_t *W, global const real_t *c,
                        real_t *lam)
{
    real_t q[D];
    for (int k = 0; k < D; ++k)
        q[k] = p[k] - c[k];
    for (int r = 0; r < D1; ++r) {
        real_t s = W[r * D1 + D];
        for (int k = 0; k < D; ++k)
            s = W[r * D1 + k] * q[k] + s;
        lam[r] = s;
    }
}

kernel void bary_coords(const int n,
                        global const real_t *p,   /* (n, D) */
                        global real_t *out,       /* (n, D+1) */
                        global const real_t *W,   /* (D+1, D+1) */
                        global const real_t *c)   /* (D,) centroid */
{
    const int gid = get_global_id(0);
    if (gid >= n)
        return;
    real_t lam[D1];
    bary_lambda(p + gid * D, W, c, lam);
    for (int r = 0; r < D1; ++r)
        out[gid * D1 + r] = lam[r];
}

#if V > 0
kernel void bary_interp(const int n,
                        global const real_t *p,   /* (n, D) */
                        global real_t *out,       /* (n, V) */
                        global const real_t *W,   /* (D+1, D+1) */
                        global const real_t *c,   /* (D,) */
                        global const real_t *A)   /* (D+1, V) vertex values */
{
    const int gid = get_global_id(0);
    if (gid >= n)
        return;
    real_t lam[D1];
    bary_lambda(p + gid * D, W, c, lam);
    for (int v = 0; v < V; ++v) {
        real_t s = REAL(0);
        for (int r = 0; r < D1; ++r)
            s = lam[r] * A[r * V + v] + s;
        out[gid * V + v] = s;
    }
}
#endif
