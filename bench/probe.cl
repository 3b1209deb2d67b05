/* clinterp bench: device probes (multiply-add peak and copy bandwidth).
 *
 * Built by bench/probe.py on its own (it is not an evaluator kernel, so kernels/common.h is not
 * prepended), once per vector width it measures. Multiply-adds are written as a*b + c, never
 * fma()/mad(): PoCL contracts the expression into hardware FMA, while the builtins become
 * out-of-line calls on CPUs.
 *
 * Compile-time constants:
 *   WIDTH      vector width of the chains: 1 (scalar), 2, 4, 8 or 16;
 *   NACC_MASK  which chain counts NACC to compile: bit k (1 <= k <= 16) gives the kernels
 *              peak_f32_n<k> and peak_f64_n<k> with k independent accumulator chains per
 *              work-item (they hide the FMA latency: a CPU needs pipes x latency chains of one
 *              register each in flight, e.g. Zen 3: 2 x 4-5 = 8-10; a chain wider than a
 *              register counts as several);
 *   ITER       loop trip count;
 *   HAVE_FP64  compile the float64 kernels too.
 * Every work-item with gid >= n returns without touching memory.
 */

#ifndef ITER
#define ITER 256
#endif
#ifndef NACC_MASK
#define NACC_MASK (1 << 8)
#endif
#ifndef WIDTH
#define WIDTH 16
#endif

#if (NACC_MASK & 0x1FFFE) == 0 || (NACC_MASK & ~0x1FFFE) != 0
#error "NACC_MASK must select chain counts in 1..16 (bits 1..16)"
#endif
#if WIDTH != 1 && WIDTH != 2 && WIDTH != 4 && WIDTH != 8 && WIDTH != 16
#error "WIDTH must be 1, 2, 4, 8 or 16"
#endif

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#if WIDTH == 1
#define VEC(T) T
#else
#define VEC(T) CAT(T, WIDTH)
#endif

/* X(0) .. X(15); the nacc_ guards below are compile-time constants, so the unused chains are
 * dead code and vanish. */
#define EACH_ACC(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7)                                     \
                    X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15)
/* chain k starts at seed + gid + k/8 (exact in float32 for the checked work-items) */
#define ACC_INIT(k) vt_ x##k = x + (vt_)((st_)(k) * (st_)0.125);
#define ACC_STEP(k) if (nacc_ > (k)) x##k = x##k * b + c;
#define ACC_SUM(k) if ((k) > 0 && nacc_ > (k)) s += x##k;

/* Each work-item runs NACC independent chains of ITER multiply-adds on WIDTH-wide vectors:
 * flops per item = 2 * WIDTH * NACC * ITER. The sum is stored so the work is not dead code. */
#define PEAK_BODY(VT, ST, NACC)                                                                 \
    const int gid = get_global_id(0);                                                          \
    if (gid >= n) return;                                                                      \
    typedef VT vt_;                                                                            \
    typedef ST st_;                                                                            \
    const int nacc_ = NACC;                                                                    \
    const vt_ x = (vt_)(seed + (st_)gid);                                                      \
    EACH_ACC(ACC_INIT)                                                                         \
    for (int it = 0; it < ITER; ++it) {                                                        \
        EACH_ACC(ACC_STEP)                                                                     \
    }                                                                                          \
    vt_ s = x0;                                                                                \
    EACH_ACC(ACC_SUM)                                                                          \
    out[gid] = s;

#ifdef HAVE_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define PEAK_F64(NACC)                                                                          \
    kernel void peak_f64_n##NACC(const int n, global VEC(double) *out, const VEC(double) b,    \
                                 const VEC(double) c, const double seed)                       \
    {                                                                                          \
        PEAK_BODY(VEC(double), double, NACC)                                                   \
    }
#else
#define PEAK_F64(NACC)
#endif

/* peak_f32_n<NACC> and peak_f64_n<NACC> (with HAVE_FP64) */
#define PEAK_KERNELS(NACC)                                                                      \
    kernel void peak_f32_n##NACC(const int n, global VEC(float) *out, const VEC(float) b,      \
                                 const VEC(float) c, const float seed)                         \
    {                                                                                          \
        PEAK_BODY(VEC(float), float, NACC)                                                     \
    }                                                                                          \
    PEAK_F64(NACC)

#if NACC_MASK & (1 << 1)
PEAK_KERNELS(1)
#endif
#if NACC_MASK & (1 << 2)
PEAK_KERNELS(2)
#endif
#if NACC_MASK & (1 << 3)
PEAK_KERNELS(3)
#endif
#if NACC_MASK & (1 << 4)
PEAK_KERNELS(4)
#endif
#if NACC_MASK & (1 << 5)
PEAK_KERNELS(5)
#endif
#if NACC_MASK & (1 << 6)
PEAK_KERNELS(6)
#endif
#if NACC_MASK & (1 << 7)
PEAK_KERNELS(7)
#endif
#if NACC_MASK & (1 << 8)
PEAK_KERNELS(8)
#endif
#if NACC_MASK & (1 << 9)
PEAK_KERNELS(9)
#endif
#if NACC_MASK & (1 << 10)
PEAK_KERNELS(10)
#endif
#if NACC_MASK & (1 << 11)
PEAK_KERNELS(11)
#endif
#if NACC_MASK & (1 << 12)
PEAK_KERNELS(12)
#endif
#if NACC_MASK & (1 << 13)
PEAK_KERNELS(13)
#endif
#if NACC_MASK & (1 << 14)
PEAK_KERNELS(14)
#endif
#if NACC_MASK & (1 << 15)
PEAK_KERNELS(15)
#endif
#if NACC_MASK & (1 << 16)
PEAK_KERNELS(16)
#endif

/* Streaming copy of n float4 elements: moves 2 * 16 * n bytes (read + write). */
kernel void copy_f4(const int n, global const float4 *src, global float4 *dst)
{
    const int gid = get_global_id(0);
    if (gid >= n) return;
    dst[gid] = src[gid];
}
