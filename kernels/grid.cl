/* N-linear interpolation on a rectilinear grid (owner: clinterp/grid.py, GridInterpolator).
 *
 * Compile-time constants (validated integers from the host):
 *   N        dimensions, 1..4
 *   V        values per node (product of the value shape), >= 1
 *   UNI      bit mask: bit k set when axis k is (nearly) uniform
 *   OUTSIDE  the outside rule, an OUTSIDE_* code of common.h ("raise" runs as extrapolate: the
 *            host has already checked that every point is inside)
 *   BSTEPS   trip count of the binary search, ceil(log2(cells)) of the largest non-uniform axis
 *
 * One work-item per point. Per axis k the cell i satisfies a[i] <= x < a[i+1], clipped to
 * [0, len-2] (so points on the last node, and points outside, use the edge cells). On a uniform
 * axis i is estimated as floor((x - a0) / h) and then corrected by one exact comparison with the
 * real nodes on each side (the host flags an axis uniform only when every node is within 1% of a
 * cell of its uniform position, so the estimate is off by at most one and the cell is exactly the
 * one the binary search finds). Other axes use a branch-free binary search with BSTEPS steps.
 * lambda = (x - a[i]) * rh[i], rh[i] = 1 / (a[i+1] - a[i]) rounded once on the host.
 * Corner c has bit k <-> axis k; the reduction runs over axis 0 first (the cookbook's
 * NlinearInterpolate order), each step (1 - t) * A + t * B, exact at t = 0 and t = 1.
 *
 * Every loop has a compile-time trip count and is unrolled, so the private arrays live in
 * registers and PoCL vectorises the kernel across work-items (gathers for the corner loads).
 */
#ifndef N
#error "grid.cl needs -DN"
#endif
#ifndef V
#error "grid.cl needs -DV"
#endif
#ifndef UNI
#define UNI 0
#endif
#ifndef OUTSIDE
#define OUTSIDE OUTSIDE_EXTRAPOLATE
#endif
#ifndef BSTEPS
#define BSTEPS 0
#endif
#define NC (1 << N)
#define META 5 /* per axis: node offset, cell offset, length, value stride, uniform flag (= UNI bit) */

kernel void grid_eval(const int n,
                      global const real_t *restrict x,      /* (n, N) points */
                      global real_t *restrict out,          /* (n, V) values */
                      global const real_t *restrict axes,   /* concatenated nodes */
                      global const real_t *restrict rh,     /* concatenated 1/cell widths */
                      global const real_t *restrict values, /* (L_0, ..., L_{N-1}, V) */
                      global const int *restrict meta,      /* (N, META) */
                      global const real_t *restrict unif)   /* (N, 2): a0, 1/h per axis */
{
    const int gid = get_global_id(0);
    if (gid >= n)
        return;
    real_t t[N];
    int stride[N];
    int base = 0;
    int outflag = 0;
#pragma unroll
    for (int k = 0; k < N; ++k) {
        const int noff = meta[META * k];
        const int coff = meta[META * k + 1];
        const int len = meta[META * k + 2];
        stride[k] = meta[META * k + 3];
        global const real_t *a = axes + noff;
        real_t xk = x[gid * N + k];
        const real_t lo = a[0];
        const real_t hi = a[len - 1];
        if (OUTSIDE == OUTSIDE_CLAMP) {
            xk = xk < lo ? lo : xk;
            xk = xk > hi ? hi : xk;
        }
        outflag |= (xk < lo) | (xk > hi);
        int i;
        if ((UNI >> k) & 1) {
            real_t s = (xk - unif[2 * k]) * unif[2 * k + 1];
            s = s < REAL(0) ? REAL(0) : s;
            s = s > (real_t)(len - 2) ? (real_t)(len - 2) : s;
            i = (int)s;
            i -= (i > 0 && xk < a[i]) ? 1 : 0;
            i += (i < len - 2 && xk >= a[i + 1]) ? 1 : 0;
        } else {
            int b = 0;
            int m = len - 1; /* the cell is in [b, b + m) */
#pragma unroll
            for (int step = 0; step < BSTEPS; ++step) {
                const int h = m >> 1;
                b = (h > 0 && a[b + h] <= xk) ? b + h : b;
                m -= h;
            }
            i = b;
        }
        t[k] = (xk - a[i]) * rh[coff + i];
        /* the last node exactly despite the rounded rh (every other node gets t = 0 exactly) */
        t[k] = (xk == hi) ? REAL(1) : t[k];
        base += i * stride[k];
    }
    int off[NC];
#pragma unroll
    for (int c = 0; c < NC; ++c) {
        int o = base;
#pragma unroll
        for (int k = 0; k < N; ++k)
            o += ((c >> k) & 1) * stride[k];
        off[c] = o;
    }
    real_t w0[N];
#pragma unroll
    for (int k = 0; k < N; ++k)
        w0[k] = REAL(1) - t[k];
    const int nan_out = (OUTSIDE == OUTSIDE_NAN) && outflag;
#if V <= 16
#pragma unroll
#endif
    for (int v = 0; v < V; ++v) {
        real_t c[NC];
#pragma unroll
        for (int j = 0; j < NC; ++j)
            c[j] = values[off[j] + v];
#pragma unroll
        for (int k = 0; k < N; ++k) {
            const int nh = NC >> (k + 1);
#pragma unroll
            for (int j = 0; j < nh; ++j)
                c[j] = w0[k] * c[2 * j] + t[k] * c[2 * j + 1];
        }
        out[gid * V + v] = nan_out ? REAL_NAN : c[0];
    }
}
