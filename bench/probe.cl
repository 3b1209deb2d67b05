/* clinterp bench: device probes (multiply-add peak and copy bandwidth).
 *
 * Built by bench/probe.py on its own (it is not an evaluator kernel, so kernels/common.h is not
 * prepended). Multiply-adds are written as a*b + c, never fma()/mad(): PoCL contracts the
 * expression into hardware FMA, while the builtins become out-of-line calls on CPUs.
 *
 * Compile-time constants: ITER (loop trip count), NACC (independent accumulators, 1..8).
 * Every work-item with gid >= n returns without touching memory.
 */

#ifndef ITER
#define ITER 256
#endif
#ifndef NACC
#define NACC 8
#endif

/* Each work-item runs NACC independent chains of ITER multiply-adds on 16-wide vectors:
 * flops per item = 2 * 16 * NACC * ITER. The sum is stored so the work is not dead code. */
#define PEAK_BODY(VT)                                                                           \
    const int gid = get_global_id(0);                                                          \
    if (gid >= n) return;                                                                      \
    VT a0 = (VT)(seed) + (VT)(gid), a1 = a0 + b, a2 = a0 - b, a3 = a0 * b;                     \
    VT a4 = a0 + c, a5 = a0 - c, a6 = a0 * c, a7 = a1 + c;                                     \
    for (int it = 0; it < ITER; ++it) {                                                        \
        a0 = a0 * b + c;                                                                       \
        if (NACC > 1) a1 = a1 * b + c;                                                         \
        if (NACC > 2) a2 = a2 * b + c;                                                         \
        if (NACC > 3) a3 = a3 * b + c;                                                         \
        if (NACC > 4) a4 = a4 * b + c;                                                         \
        if (NACC > 5) a5 = a5 * b + c;                                                         \
        if (NACC > 6) a6 = a6 * b + c;                                                         \
        if (NACC > 7) a7 = a7 * b + c;                                                         \
    }                                                                                          \
    VT s = a0;                                                                                 \
    if (NACC > 1) s += a1;                                                                     \
    if (NACC > 2) s += a2;                                                                     \
    if (NACC > 3) s += a3;                                                                     \
    if (NACC > 4) s += a4;                                                                     \
    if (NACC > 5) s += a5;                                                                     \
    if (NACC > 6) s += a6;                                                                     \
    if (NACC > 7) s += a7;                                                                     \
    out[gid] = s;

kernel void peak_f32(const int n, global float16 *out, const float16 b, const float16 c,
                     const float seed)
{
    PEAK_BODY(float16)
}

#ifdef HAVE_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
/* double8 chains: flops per item = 2 * 8 * NACC * ITER. */
kernel void peak_f64(const int n, global double8 *out, const double8 b, const double8 c,
                     const double seed)
{
    PEAK_BODY(double8)
}
#endif

/* Streaming copy of n float4 elements: moves 2 * 16 * n bytes (read + write). */
kernel void copy_f4(const int n, global const float4 *src, global float4 *dst)
{
    const int gid = get_global_id(0);
    if (gid >= n) return;
    dst[gid] = src[gid];
}
