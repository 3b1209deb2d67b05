/* clinterp: definitions shared by every kernel file.
 *
 * The host prepends this file to each kernel source and selects the scalar type with
 * -DREAL_IS_DOUBLE=0/1. Other compile-time constants (degrees, dimensions) arrive as -D defines
 * validated as integers on the host.
 *
 * Launch convention (see clinterp/engine.py, launch()):
 *   kernel void name(const int n,                       number of points in this chunk
 *                    global const real_t *in0, ...,     per-point inputs,  shape (n, ...)
 *                    global real_t *out0, ...,          per-point outputs, shape (n, ...)
 *                    global const real_t *const0, ...,  small read-only tables (coefficients, knots)
 *                    scalars...)
 * Work-item gid handles points [gid*PPI, gid*PPI + PPI) where PPI is the points-per-item the host
 * launched with; items past n must return without touching memory.
 *
 * Note (PoCL on CPUs): write multiply-adds as a*b + c; the fma()/mad() builtins compile to
 * out-of-line calls there and run about 100x slower.
 */
#ifndef CLINTERP_COMMON_H
#define CLINTERP_COMMON_H

#ifdef CLINTERP_TEST_WARNING /* tests/test_layouts.py: a build with compiler output */
#warning "clinterp test: a compiler warning"
#endif

#if REAL_IS_DOUBLE
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
typedef double real_t;
typedef double2 real2_t;
typedef double4 real4_t;
typedef double8 real8_t;
typedef double16 real16_t;
#define REAL_NAN ((double)NAN)
#define REAL(x) ((double)(x))
#define VLOAD_REAL16 vload16
#else
typedef float real_t;
typedef float2 real2_t;
typedef float4 real4_t;
typedef float8 real8_t;
typedef float16 real16_t;
#define REAL_NAN NAN
#define REAL(x) ((float)(x))
#endif

/* Outside-domain rules, shared with the host (clinterp/engine.py OUTSIDE_CODES). */
#define OUTSIDE_EXTRAPOLATE 0
#define OUTSIDE_CLAMP 1
#define OUTSIDE_NAN 2

#endif
