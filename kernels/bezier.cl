/* Bezier curves by de Casteljau's algorithm (host side: clinterp/bezier.py).
 *
 * Compile-time constants (validated integers from the host):
 *   N    degree of the polynomial that is evaluated (for derivatives: the hodograph's degree;
 *        the host forms the hodograph control points)
 *   DIM  number of scalar values per control point (the flattened value shape), >= 1
 *   VW   points per work-item, evaluated together in the lanes of one vector: 1, 2, 4, 8 or 16
 *
 * Inputs:  x   (n,)        parameter values
 * Outputs: out (n, DIM)    P(x), row-major
 * Consts:  c   (N+1, DIM)  control points, row-major
 *
 * Each level of the triangle is  b_j <- u*b_j + v*b_{j+1}  with u = 1 - v, written as a*b + c
 * so that PoCL contracts it to a hardware FMA (the fma() builtin is far slower there). With N and
 * DIM known at compile time the loops unroll and the triangle lives in registers.
 */

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)

#if VW == 1
typedef real_t vec_t;
#define VLOAD(p) (*(p))
#define VSTORE(val, p) (*(p) = (val))
#define LANE(vec, l) (vec)
#else
#if REAL_IS_DOUBLE
typedef CAT(double, VW) vec_t;
#else
typedef CAT(float, VW) vec_t;
#endif
#define VLOAD(p) CAT(vload, VW)(0, (p))
#define VSTORE(val, p) CAT(vstore, VW)((val), 0, (p))
#endif

/* Write lane l of every value of the point block: out[(i0 + l) * DIM + d] = r[d][l]. */

kernel void bezier_eval(const int n,
                        global const real_t *restrict x,
                        global real_t *restrict out,
                        global const real_t *restrict c)
{
    const long i0 = (long)get_global_id(0) * VW;
    if (i0 >= n) {
        return;
    }
    const int m = (i0 + VW <= n) ? VW : (int)(n - i0); /* valid points in this block */

    vec_t v;
    if (m == VW) {
        v = VLOAD(x + i0);
    } else {
        /* tail block: repeat the last valid point in the unused lanes; only valid lanes are
         * stored below, so no out-of-range address is ever read or written */
        real_t tmp[VW];
        for (int l = 0; l < VW; ++l) {
            tmp[l] = x[i0 + (l < m ? l : m - 1)];
        }
        v = VLOAD(tmp);
    }
    const vec_t u = (real_t)1 - v;

    global real_t *o = out + i0 * DIM;
#if DIM <= 4
    /* small value dimension: finish every component, then write the block contiguously */
    real_t res[DIM * VW];
#endif
    for (int d = 0; d < DIM; ++d) {
        vec_t b[N + 1];
        for (int j = 0; j <= N; ++j) {
            b[j] = (vec_t)(c[j * DIM + d]);
        }
        for (int k = 1; k <= N; ++k) {
            for (int j = 0; j <= N - k; ++j) {
                b[j] = u * b[j] + v * b[j + 1];
            }
        }
        real_t lane[VW];
        VSTORE(b[0], lane);
#if DIM <= 4
        for (int l = 0; l < VW; ++l) {
            res[l * DIM + d] = lane[l];
        }
#else
        for (int l = 0; l < m; ++l) {
            o[(long)l * DIM + d] = lane[l];
        }
#endif
    }
#if DIM <= 4
    if (m == VW) {
        for (int i = 0; i < DIM * VW; ++i) {
            o[i] = res[i];
        }
    } else {
        for (int i = 0; i < m * DIM; ++i) {
            o[i] = res[i];
        }
    }
#endif
}
