/* N-linear interpolation on a rectilinear grid (owner: clinterp/grid.py, GridInterpolator).
 *
 * Compile-time constants (validated integers from the host):
 *   N        dimensions, 1..4
 *   V        values per node (product of the value shape), >= 1
 *   UNI      bit mask: bit k set when axis k is (nearly) uniform
 *   OUTSIDE  the outside rule, an OUTSIDE_* code of common.h ("raise" runs as extrapolate: the
 *            host has already checked that every point is inside)
 *   BSTEPS   trip count of the binary search, ceil(log2(cells)) of the largest non-uniform axis
 *   FILL_LO, FILL_HI  optional: the bits of the value OUTSIDE_NAN writes (default NaN)
 *   TIE_F64  grid_nearest only: 1 to take the half-way test in double in a float32 program
 *            (the host sets it when the device has fp64)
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
#define N 3 /* default for the loader test; the host always passes -DN */
#endif
#ifndef V
#define V 1 /* default; the host always passes -DV */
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
/* the value written outside under OUTSIDE_NAN: NaN, or the host's fill value (outside="fill")
 * passed bit for bit as FILL_LO (float32; low 32 bits of a float64) and FILL_HI (high 32 bits) */
#if defined(FILL_LO)
#if REAL_IS_DOUBLE
#define FILL_VALUE as_double(((ulong)(FILL_HI) << 32) | (ulong)(FILL_LO))
#else
#define FILL_VALUE as_float((uint)(FILL_LO))
#endif
#else
#define FILL_VALUE REAL_NAN
#endif
#define NC (1 << N)
#define META 5 /* per axis: node offset, cell offset, length, value stride, uniform flag (= UNI bit) */

/* The cell i of x on one axis (a[i] <= x < a[i+1], clipped to [0, len-2]): on a uniform axis
 * (a0, rh0 = 1/h) the estimate floor((x - a0) / h) corrected by one comparison either side,
 * else the BSTEPS-step binary search (grid_eval and grid_nearest; the lane kernels have their
 * own vector copy). `uniform` is a compile-time constant where it is called, so the branch
 * folds away. */
inline int grid_cell(global const real_t *a, const int len, const real_t xk, const int uniform,
                     const real_t a0, const real_t rh0)
{
    int i;
    if (uniform) {
        real_t s = (xk - a0) * rh0;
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
    return i;
}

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
        const int i = grid_cell(a, len, xk, (UNI >> k) & 1, unif[2 * k], unif[2 * k + 1]);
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
        out[gid * V + v] = nan_out ? FILL_VALUE : c[0];
    }
}

/* Nearest node (method="nearest"), exactly scipy's RegularGridInterpolator rule: per axis the
 * cell i of grid_eval (a[i] <= x < a[i+1], clipped to [0, len-2]), y = (x - a[i]) / (a[i+1] -
 * a[i]) in double (scipy converts every input to float64; OpenCL double arithmetic is correctly
 * rounded, so y has scipy's bits), and node i where y <= 0.5, else i + 1. Points outside the box
 * get the edge node (extrapolate and clamp agree) or FILL_VALUE (OUTSIDE_NAN). Same tables as
 * grid_eval but no reciprocal widths. Without TIE_F64 a float32 program tests y in float32. */
#if !REAL_IS_DOUBLE && defined(TIE_F64) && TIE_F64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double tie_t;
#else
typedef real_t tie_t;
#endif
kernel void grid_nearest(const int n,
                         global const real_t *restrict x,      /* (n, N) points */
                         global real_t *restrict out,          /* (n, V) values */
                         global const real_t *restrict axes,   /* concatenated nodes */
                         global const real_t *restrict values, /* (L_0, ..., L_{N-1}, V) */
                         global const int *restrict meta,      /* (N, META) */
                         global const real_t *restrict unif)   /* (N, 2): a0, 1/h per axis */
{
    const int gid = get_global_id(0);
    if (gid >= n)
        return;
    int base = 0;
    int outflag = 0;
#pragma unroll
    for (int k = 0; k < N; ++k) {
        const int noff = meta[META * k];
        const int len = meta[META * k + 2];
        const int stride = meta[META * k + 3];
        global const real_t *a = axes + noff;
        real_t xk = x[gid * N + k];
        const real_t lo = a[0];
        const real_t hi = a[len - 1];
        if (OUTSIDE == OUTSIDE_CLAMP) {
            xk = xk < lo ? lo : xk;
            xk = xk > hi ? hi : xk;
        }
        outflag |= (xk < lo) | (xk > hi);
        int i = grid_cell(a, len, xk, (UNI >> k) & 1, unif[2 * k], unif[2 * k + 1]);
        const tie_t ai = (tie_t)a[i];
        const tie_t y = ((tie_t)xk - ai) / ((tie_t)a[i + 1] - ai);
        i += (y <= (tie_t)0.5) ? 0 : 1;
        base += i * stride;
    }
    const int fill = (OUTSIDE == OUTSIDE_NAN) && outflag;
#if V <= 16
#pragma unroll
#endif
    for (int v = 0; v < V; ++v)
        out[gid * V + v] = fill ? FILL_VALUE : values[base + v];
}

#if defined(__AVX512F__) && defined(LANES16)
/* PoCL on an AVX-512 CPU: LN points per work-item in the lanes of one vector register (float32:
 * grid_eval16, float16/int16; float64: grid_eval8, double8/int8), every table read one hardware
 * gather with 32-bit indices (the auto-vectorised kernel above gathers with 64-bit addresses, 8
 * lanes per instruction, and float64 grid_eval did not vectorise well). Same cell search, lambda
 * and reduction as grid_eval, lane by lane (bitwise identical results). The tail of the last item
 * is masked for the point loads and stores; the table gathers need no mask because every cell
 * index is clamped into its axis for every lane (masked lanes see x = 0). Vector ?: instead of
 * select() (an out-of-line call on PoCL 3.0). Oclgrind has no AVX-512, so it checks grid_eval
 * only.
 * Tried and dropped (A/B at 64^3 x 3, 1e7 points, min of 9, busy 2-core machine): whole-vector
 * point loads / value stores de-interleaved with __builtin_shufflevector (vload16: ~96 -> ~136 ms,
 * an out-of-line call; through an aligned(4) vector typedef: ~96 -> ~96 ms, no gain); value
 * pairs v, v+1 fetched by 64-bit gathers of 8 lanes (~146 -> ~159 ms); work-groups of 256..4096
 * points instead of 64 (within noise). A 4^3 table runs ~1.5x faster than 64^3 (3 MB, L3): the
 * rest is the corner reads' cache misses. */
#if REAL_IS_DOUBLE
#define LN 8
#define GRID_LANES grid_eval8
typedef double8 vreal_t;
typedef int8 vint_t;
typedef uchar lmask_t;
#define GATHER(p, iv, m) __builtin_ia32_gathersiv8df((double8)(0.0), (p), (iv), (m), 8)
#define SCATTER(p, m, iv, v) __builtin_ia32_scattersiv8df((p), (m), (iv), (v), 8)
/* double8 comparisons give long8 masks: narrow them for the int8 index arithmetic */
#define IMASK(c) __builtin_convertvector((c), int8)
#define LANE_IDS ((int8)(0, 1, 2, 3, 4, 5, 6, 7))
#define TO_VINT(s) convert_int8(s)
#else
#define LN 16
#define GRID_LANES grid_eval16
typedef float16 vreal_t;
typedef int16 vint_t;
typedef ushort lmask_t;
#define GATHER(p, iv, m) __builtin_ia32_gathersiv16sf((float16)(0.0f), (p), (iv), (m), 4)
#define SCATTER(p, m, iv, v) __builtin_ia32_scattersiv16sf((p), (m), (iv), (v), 4)
#define IMASK(c) (c)
#define LANE_IDS ((int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15))
#define TO_VINT(s) convert_int16(s)
#endif
kernel void GRID_LANES(const int n,
                       global const real_t *restrict x,
                       global real_t *restrict out,
                       global const real_t *restrict axes,
                       global const real_t *restrict rh,
                       global const real_t *restrict values,
                       global const int *restrict meta,
                       global const real_t *restrict unif)
{
    const int p0 = (int)get_global_id(0) * LN;
    if (p0 >= n)
        return;
    const int cnt = min(LN, n - p0);
    const lmask_t m = (lmask_t)((1u << cnt) - 1u);
    const lmask_t all = (lmask_t)((1u << LN) - 1u);
    const vint_t lane = LANE_IDS;
    vreal_t t[N];
    int stride[N];
    vint_t base = (vint_t)(0);
    vint_t outflag = (vint_t)(0);
#pragma unroll
    for (int k = 0; k < N; ++k) {
        const int noff = meta[META * k];
        const int coff = meta[META * k + 1];
        const int len = meta[META * k + 2];
        stride[k] = meta[META * k + 3];
        global const real_t *a = axes + noff;
        vreal_t xk = GATHER(x + p0 * N + k, lane * N, m);
        const real_t lo = a[0];
        const real_t hi = a[len - 1];
        if (OUTSIDE == OUTSIDE_CLAMP) {
            xk = (xk < lo) ? (vreal_t)(lo) : xk;
            xk = (xk > hi) ? (vreal_t)(hi) : xk;
        }
        outflag |= IMASK((xk < lo) | (xk > hi));
        vint_t i;
        if ((UNI >> k) & 1) {
            vreal_t s = (xk - unif[2 * k]) * unif[2 * k + 1];
            s = (s < REAL(0)) ? (vreal_t)(REAL(0)) : s;
            s = (s > (real_t)(len - 2)) ? (vreal_t)((real_t)(len - 2)) : s;
            i = TO_VINT(s);
            const vreal_t ai0 = GATHER(a, i, all);
            const vreal_t ai1 = GATHER(a, i + 1, all);
            i += (i > 0) & IMASK(xk < ai0);        /* -1 where the estimate is one too high */
            i -= (i < len - 2) & IMASK(xk >= ai1); /* +1 where it is one too low */
        } else {
            vint_t b = (vint_t)(0);
            int mm = len - 1;
#pragma unroll
            for (int step = 0; step < BSTEPS; ++step) {
                const int h = mm >> 1;
                if (h > 0) {
                    const vreal_t ab = GATHER(a, b + h, all);
                    b = IMASK(ab <= xk) ? b + h : b;
                }
                mm -= h;
            }
            i = b;
        }
        const vreal_t ai = GATHER(a, i, all);
        t[k] = (xk - ai) * GATHER(rh + coff, i, all);
        t[k] = (xk == hi) ? (vreal_t)(REAL(1)) : t[k];
        base += i * stride[k];
    }
    vint_t off[NC];
#pragma unroll
    for (int c = 0; c < NC; ++c) {
        int o = 0;
#pragma unroll
        for (int k = 0; k < N; ++k)
            o += ((c >> k) & 1) * stride[k];
        off[c] = base + o;
    }
    vreal_t w0[N];
#pragma unroll
    for (int k = 0; k < N; ++k)
        w0[k] = REAL(1) - t[k];
#if V <= 16
#pragma unroll
#endif
    for (int v = 0; v < V; ++v) {
        vreal_t c[NC];
#pragma unroll
        for (int j = 0; j < NC; ++j)
            c[j] = GATHER(values + v, off[j], all);
#pragma unroll
        for (int k = 0; k < N; ++k) {
            const int nh = NC >> (k + 1);
#pragma unroll
            for (int j = 0; j < nh; ++j)
                c[j] = w0[k] * c[2 * j] + t[k] * c[2 * j + 1];
        }
        vreal_t res = c[0];
        if (OUTSIDE == OUTSIDE_NAN) {
#if REAL_IS_DOUBLE
            res = __builtin_convertvector(outflag, long8) ? (vreal_t)(FILL_VALUE) : res;
#else
            res = outflag ? (vreal_t)(FILL_VALUE) : res;
#endif
        }
        SCATTER(out + p0 * V + v, m, lane * V, res);
    }
}
#endif
