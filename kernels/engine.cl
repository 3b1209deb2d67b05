/* Engine self-test and utility kernels (owned by clinterp/engine.py).
 *
 * affine_rows: y[i, :] = A x[i, :] + b for D_IN -> D_OUT, PPI points per work-item. Used by the
 * launcher tests (chunking, layouts, zero-copy and copy paths) and as the copy-bandwidth probe.
 */
#ifndef D_IN
#define D_IN 3
#endif
#ifndef D_OUT
#define D_OUT 3
#endif
#ifndef PPI
#define PPI 1
#endif

kernel void affine_rows(const int n, global const real_t *x, global real_t *y,
                        global const real_t *A, global const real_t *b)
{
    const int first = (int)get_global_id(0) * PPI;
    for (int p = 0; p < PPI; ++p) {
        const int i = first + p;
        if (i >= n)
            return;
        for (int o = 0; o < D_OUT; ++o) {
            real_t acc = b[o];
            for (int d = 0; d < D_IN; ++d)
                acc = A[o * D_IN + d] * x[i * D_IN + d] + acc;
            y[i * D_OUT + o] = acc;
        }
    }
}
