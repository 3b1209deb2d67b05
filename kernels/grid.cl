/* N-linear interpolation on a rectilinear grid (clinterp/grid.py, GridInterpolator).
 *
 * Compile-time constants: N (dimensions, 1..4), V (values per node, >= 1).
 * One work-item per point. Per axis k the cell i is found either arithmetically (axis flagged
 * nearly uniform by the host: estimate floor((x - a0) / h), then one exact correction step against
 * the real nodes, so the cell is exactly the one a binary search finds) or by a branch-free binary
 * search with a trip count fixed by the axis length. The cell satisfies a[i] <= x < a[i+1], clipped
 * to [0, len-2]; lambda = (x - a[i]) * rh[i] with rh[i] = 1 / (a[i+1] - a[i]) precomputed on the host.
 * Corner c carries bit k <-> axis k; the recursion reduces axis 0 first (cookbook's NlinearInterpolate
 * order), each step (1 - t) * A + t * B (exact at t = 0 and t = 1).
 */
#ifndef N
#error "grid.cl needs -DN"
#endif
#ifndef V
#error "grid.cl needs -DV"
#endif
#define NC (1 << N)
#define META 5 /* per axis: node offset, cell offset, length, value stride, uniform flag */

kernel void grid_eval(const int n,
                      global const real_t *x,      /* (n, N) points */
                      global real_t *out,          /* (n, V) values */
                      global const real_t *axes,   /* concatenated nodes */
                      global const real_t *rh,     /* concatenated reciprocal cell widths */
                      global const real_t *values, /* (L_0, ..., L_{N-1}, V) */
                      global const int *meta,      /* (N, META) */
                      global const real_t *unif,   /* (N, 2): a0, 1/h of the uniform estimate */
                      const int outside)
{
    const int gid = get_global_id(0);
    if (gid >= n)
        return;
    real_t t[N];
    int stride[N];
    int base = 0;
    int outflag = 0;
    for (int k = 0; k < N; ++k) {
        const int noff = meta[META * k];
        const int coff = meta[META * k + 1];
        const int len = meta[META * k + 2];
        const int uni = meta[META * k + 4];
        global const real_t *a = axes + noff;
        stride[k] = meta[META * k + 3];
        real_t xk = x[gid * N + k];
        const real_t lo = a[0];
        const real_t hi = a[len - 1];
        if (outside == OUTSIDE_CLAMP) {
            xk = xk < lo ? lo : xk;
            xk = xk > hi ? hi : xk;
        }
        outflag |= (xk < lo) | (xk > hi);
        int i;
        if (uni) {
            real_t s = (xk - unif[2 * k]) * unif[2 * k + 1];
            s = s < REAL(0) ? REAL(0) : s;
            s = s > (real_t)(len - 2) ? (real_t)(len - 2) : s;
            i = (int)s;
            i -= (i > 0 && xk < a[i]) ? 1 : 0;
            i += (i < len - 2 && xk >= a[i + 1]) ? 1 : 0;
        } else {
            int b = 0;
            int m = len - 1; /* candidate cells [b, b + m) */
            while (m > 1) {
                const int h = m >> 1;
                b = (a[b + h] <= xk) ? b + h : b;
                m -= h;
            }
            i = b;
        }
        t[k] = (xk - a[i]) * rh[coff + i];
        base += i * stride[k];
    }
    int off[NC];
    for (int c = 0; c < NC; ++c) {
        int o = base;
        for (int k = 0; k < N; ++k)
            o += ((c >> k) & 1) * stride[k];
        off[c] = o;
    }
    real_t w0[N];
    for (int k = 0; k < N; ++k)
        w0[k] = REAL(1) - t[k];
    const int isnan_out = (outside == OUTSIDE_NAN) && outflag;
    for (int v = 0; v < V; ++v) {
        real_t c[NC];
        for (int j = 0; j < NC; ++j)
            c[j] = values[off[j] + v];
        for (int k = 0; k < N; ++k) {
            const int nh = NC >> (k + 1);
            for (int j = 0; j < nh; ++j)
                c[j] = w0[k] * c[2 * j] + t[k] * c[2 * j + 1];
        }
        out[gid * V + v] = isnan_out ? REAL_NAN : c[0];
    }
}
