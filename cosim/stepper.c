/* The co-simulation master's stepping loop in C, for systems of FMU blocks only.
 *
 * It makes the calls cosim.master.simulate makes, in the same order and with the same
 * arguments, from the connection plan the Python master derives (cosim.master.connection_plan):
 * at each communication point t_k = t0 + h * k, per block in evaluation order, set the inputs
 * some output depends on at once, get the outputs into the value row; record the row; set the
 * remaining (feedback) inputs; then fmi2DoStep every block from t_k to t_k + h. So the results
 * are the Python master's, bit for bit. Python blocks (sensors, setpoints, monitors) are
 * called back for their calls, in their place of the order.
 */
#include <stddef.h>

typedef int (*set_real_fn)(void *component, const unsigned int *vr, size_t n, const double *value);
typedef int (*get_real_fn)(void *component, const unsigned int *vr, size_t n, double *value);
typedef int (*do_step_fn)(void *component, double t, double h, int no_set_prior_state);
/* A block of Python called back: phase 0 sets its inputs now and writes its outputs into row k,
 * 1 sets its later inputs, 2 steps it; nonzero: it raised (the caller holds the exception). */
typedef int (*callback_fn)(int block, int phase, long k, double t, double h);

typedef struct {
    callback_fn callback;      /* a Python block: called back for each of its calls; else NULL */
    void *component;
    set_real_fn set_real;
    get_real_fn get_real;
    do_step_fn do_step;
    int n_now;                 /* inputs set before the outputs are read */
    const unsigned int *now_vr;
    const int *now_source;     /* index in the value row of each one's source */
    int n_out;                 /* outputs, the value row's [out_first, out_first + n_out) */
    const unsigned int *out_vr;
    int out_first;
    int n_later;               /* inputs set once the row at t_k is complete */
    const unsigned int *later_vr;
    const int *later_source;
} ip3d_block;

/* Status of the FMI calls: above fmi2Warning (1) is a failure, as FMPy takes it. */
#define FAILED(status) ((status) > 1)
enum { CALL_SET_REAL = 1, CALL_GET_REAL = 2, CALL_DO_STEP = 3, CALL_PYTHON = 4 };

/* Runs `steps` macro steps; rows holds (steps + 1) x n_values doubles, scratch at least the
 * largest input count. Returns 0, or the failing call (CALL_*) with *failed_block, *failed_step
 * (k) and *recorded (the rows written) set. */
__attribute__((visibility("default")))
int ip3d_run(const ip3d_block *blocks, int n_blocks, int n_values, long steps, double t0, double h,
             double *rows, double *scratch, long *recorded, int *failed_block, long *failed_step) {
    double *values = rows;
    long k;
    int b, i;
    *recorded = 0;
    for (k = 0; k <= steps; k++) {
        double t = t0 + h * (double)k;
        double *row = rows + k * (long)n_values;
        if (k > 0)
            for (i = 0; i < n_values; i++) row[i] = values[i]; /* the outputs hold until read again */
        values = row;
        for (b = 0; b < n_blocks; b++) {
            const ip3d_block *x = &blocks[b];
            if (x->callback) {
                if (x->callback(b, 0, k, t, h)) {
                    *failed_block = b;
                    *failed_step = k;
                    *recorded = k;
                    return CALL_PYTHON;
                }
                continue;
            }
            if (x->n_now) {
                for (i = 0; i < x->n_now; i++) scratch[i] = values[x->now_source[i]];
                if (FAILED(x->set_real(x->component, x->now_vr, (size_t)x->n_now, scratch))) {
                    *failed_block = b;
                    *failed_step = k;
                    *recorded = k;
                    return CALL_SET_REAL;
                }
            }
            if (x->n_out && FAILED(x->get_real(x->component, x->out_vr, (size_t)x->n_out, values + x->out_first))) {
                *failed_block = b;
                    *failed_step = k;
                *recorded = k;
                return CALL_GET_REAL;
            }
        }
        *recorded = k + 1;
        for (b = 0; b < n_blocks; b++) {
            const ip3d_block *x = &blocks[b];
            if (!x->n_later) continue;
            if (x->callback) {
                if (x->callback(b, 1, k, t, h)) {
                    *failed_block = b;
                    *failed_step = k;
                    return CALL_PYTHON;
                }
                continue;
            }
            for (i = 0; i < x->n_later; i++) scratch[i] = values[x->later_source[i]];
            if (FAILED(x->set_real(x->component, x->later_vr, (size_t)x->n_later, scratch))) {
                *failed_block = b;
                    *failed_step = k;
                return CALL_SET_REAL;
            }
        }
        if (k == steps) break;
        for (b = 0; b < n_blocks; b++) {
            const ip3d_block *x = &blocks[b];
            if (x->callback ? x->callback(b, 2, k, t, h) != 0 : FAILED(x->do_step(x->component, t, h, 1))) {
                *failed_block = b;
                    *failed_step = k;
                return x->callback ? CALL_PYTHON : CALL_DO_STEP;
            }
        }
    }
    return 0;
}
