/* The co-simulation master's stepping loop in C: FMUs and the scenario's blocks in one loop.
 *
 * It makes the calls cosim.master.simulate makes, in the same order and with the same
 * arguments, from the connection plan the Python master derives (cosim.master.connection_plan):
 * at each communication point t_k = t0 + h * k, per block in evaluation order, set the inputs
 * some output depends on at once, get the outputs into the value row; record the row; set the
 * remaining (feedback) inputs; then fmi2DoStep every block from t_k to t_k + h. So the results
 * are the Python master's, bit for bit.
 *
 * The blocks of cosim/blocks.py that are not FMUs run here as compiled blocks, their state in
 * C and their parameters from Python (cosim/stepper.py): the sample-and-hold sensor with
 * quantization and noise (SampledSensor; the noise drawn by numpy beforehand, the same values
 * in the same order), the setpoint schedule, the pulse disturbance and the limit monitor
 * (FallMonitor). Each computes what its Python twin computes, with the same floating-point
 * operations in the same order (compiled with -ffp-contract=off). A sampled Python block (the
 * vision sensor) is called back only at its own sample instants, which the same schedule gives
 * here; any other Python block is called back for each of its calls, in its place of the order.
 */
#include <math.h>
#include <stddef.h>

typedef int (*set_real_fn)(void *component, const unsigned int *vr, size_t n, const double *value);
typedef int (*get_real_fn)(void *component, const unsigned int *vr, size_t n, double *value);
typedef int (*do_step_fn)(void *component, double t, double h, int no_set_prior_state);
/* A block of Python called back: phase 0 sets its inputs now and writes its outputs into row k,
 * 1 sets its later inputs, 2 steps it; nonzero: it raised (the caller holds the exception). */
typedef int (*callback_fn)(int block, int phase, long k, double t, double h);

enum {
    KIND_FMU = 0,
    KIND_PYTHON = 1,         /* called back for every call */
    KIND_PYTHON_SAMPLED = 2, /* called back (phase 0) at its sample instants and when its timeout is due */
    KIND_SAMPLE_HOLD = 3,    /* SampledSensor */
    KIND_SETPOINTS = 4,      /* SetpointSchedule */
    KIND_PULSE = 5,          /* PulseDisturbance */
    KIND_LIMIT = 6           /* FallMonitor */
};

/* SampleHold's schedule (cosim/blocks.py): sample j at t0 + j * period, released at that + latency. */
typedef struct {
    double t0, period, latency, tick;
    long taken, released;
} ip3d_schedule;

typedef struct {
    int kind;
    callback_fn callback;      /* KIND_PYTHON, KIND_PYTHON_SAMPLED */
    void *component;           /* KIND_FMU */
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
    /* the compiled blocks' parameters and state (see each kind below) */
    ip3d_schedule schedule;
    const double *param;
    int n_param;
    double *state;             /* KIND_SAMPLE_HOLD: a ring of `capacity` samples of n_out values */
    long capacity;
    const double *noise;       /* standard normal draws, used in order */
    long n_noise, used_noise;
    double *shared;            /* KIND_PYTHON_SAMPLED: [0] the newest good sample's time (written by Python) */
    double timeout;            /* KIND_PYTHON_SAMPLED: longest age of it (with the tick), or < 0: none */
} ip3d_block;

/* Status of the FMI calls: above fmi2Warning (1) is a failure, as FMPy takes it. */
#define FAILED(status) ((status) > 1)
enum { CALL_SET_REAL = 1, CALL_GET_REAL = 2, CALL_DO_STEP = 3, CALL_PYTHON = 4, CALL_STOPPED = 5, CALL_REFUSED = 6 };

/* Whether sample `taken` is due at t: SampleHold.update's "t >= T - tick". */
static int take_due(const ip3d_schedule *s, double t) {
    return t >= s->t0 + (double)s->taken * s->period - s->tick;
}

/* Whether the oldest pending sample is released at t (the first one at once). */
static int release_due(const ip3d_schedule *s, double t) {
    if (s->released >= s->taken) return 0;
    if (s->released == 0) return 1;
    return s->t0 + (double)s->released * s->period + s->latency <= t + s->tick;
}

/* SampledSensor at t: take the samples due (noise, quantization), release the due ones, write
 * the newest released one. param: noise standard deviation [n_out], then quantum [n_out].
 * Returns 0, or CALL_REFUSED with shared[0] the value and shared[1] the signal that cannot be
 * quantized (shared[1] = -1: the ring or the noise ran out). */
static int sample_hold(ip3d_block *x, double t, const double *values, double *out) {
    ip3d_schedule *s = &x->schedule;
    const double *sigma = x->param, *quantum = x->param + x->n_out;
    int i;
    while (take_due(s, t)) {
        double *sample;
        if (s->taken - s->released >= x->capacity) {
            x->shared[1] = -1.0; /* no room: cannot happen with the capacity stepper.py gives */
            return CALL_REFUSED;
        }
        sample = x->state + (s->taken % x->capacity) * x->n_out;
        for (i = 0; i < x->n_out; i++) {
            double value = values[x->now_source[i]];
            if (sigma[i] != 0.0) {
                if (x->used_noise >= x->n_noise) {
                    x->shared[1] = -1.0;
                    return CALL_REFUSED;
                }
                value += 0.0 + sigma[i] * x->noise[x->used_noise++]; /* numpy: loc + scale * z */
            }
            if (quantum[i] != 0.0) {
                if (!isfinite(value)) { /* SampledSensor refuses it too: the value and the signal for its error */
                    x->shared[0] = value;
                    x->shared[1] = (double)i;
                    return CALL_REFUSED;
                }
                value = quantum[i] * floor(value / quantum[i] + 0.5);
            }
            sample[i] = value;
        }
        s->taken++;
    }
    if (release_due(s, t)) {
        while (release_due(s, t)) s->released++;
        for (i = 0; i < x->n_out; i++) out[i] = x->state[((s->released - 1) % x->capacity) * x->n_out + i];
    }
    return 0; /* nothing released: the row holds the previous values */
}

/* Whether a sampled Python block has anything to do at t (and the schedule advanced as it will). */
static int sampled_event(ip3d_block *x, double t) {
    ip3d_schedule *s = &x->schedule;
    int event = 0;
    while (take_due(s, t)) {
        s->taken++;
        event = 1;
    }
    while (release_due(s, t)) {
        s->released++;
        event = 1;
    }
    if (x->timeout >= 0.0 && t - x->shared[0] > x->timeout) event = 1;
    return event;
}

/* SetpointSchedule at t. param: n_out initial values, then (threshold, output, value) per change
 * in time order; a change applies from t >= threshold (its time - 1e-12). */
static void setpoints(const ip3d_block *x, double t, double *out) {
    int i;
    for (i = 0; i < x->n_out; i++) out[i] = x->param[i];
    for (i = x->n_out; i + 2 < x->n_param; i += 3)
        if (t >= x->param[i]) out[(int)x->param[i + 1]] = x->param[i + 2];
}

#define FAIL(code)              \
    do {                        \
        *failed_block = b;      \
        *failed_step = k;       \
        return (code);          \
    } while (0)

/* Runs the communication points k_first..k_last (<= steps; the block states carry over from a
 * call for the points before); rows holds (steps + 1) x n_values doubles, scratch at least the
 * largest input count. Returns 0, or the failing call (CALL_*) with *failed_block and
 * *failed_step (k) set; *recorded is the rows written. */
__attribute__((visibility("default")))
int ip3d_run(ip3d_block *blocks, int n_blocks, int n_values, long k_first, long k_last, long steps, double t0,
             double h, double *rows, double *scratch, long *recorded, int *failed_block, long *failed_step) {
    long k;
    int b, i;
    for (k = k_first; k <= k_last; k++) {
        double t = t0 + h * (double)k;
        double *values = rows + k * (long)n_values;
        *recorded = k;
        if (k > 0)
            for (i = 0; i < n_values; i++) values[i] = values[i - n_values]; /* the outputs hold until read again */
        for (b = 0; b < n_blocks; b++) {
            ip3d_block *x = &blocks[b];
            double *out = values + x->out_first;
            switch (x->kind) {
            case KIND_FMU:
                if (x->n_now) {
                    for (i = 0; i < x->n_now; i++) scratch[i] = values[x->now_source[i]];
                    if (FAILED(x->set_real(x->component, x->now_vr, (size_t)x->n_now, scratch))) FAIL(CALL_SET_REAL);
                }
                if (x->n_out && FAILED(x->get_real(x->component, x->out_vr, (size_t)x->n_out, out)))
                    FAIL(CALL_GET_REAL);
                break;
            case KIND_PYTHON:
                if (x->callback(b, 0, k, t, h)) FAIL(CALL_PYTHON);
                break;
            case KIND_PYTHON_SAMPLED:
                if (sampled_event(x, t) && x->callback(b, 0, k, t, h)) FAIL(CALL_PYTHON);
                break;
            case KIND_SAMPLE_HOLD:
                if (sample_hold(x, t, values, out)) FAIL(CALL_REFUSED);
                break;
            case KIND_SETPOINTS:
                setpoints(x, t, out);
                break;
            case KIND_PULSE: /* param: from (start - 1e-12), until (start + duration - 1e-12), amplitude */
                out[0] = values[x->now_source[0]] + ((x->param[0] <= t && t < x->param[1]) ? x->param[2] : 0.0);
                break;
            default: /* KIND_LIMIT: no outputs */
                break;
            }
        }
        *recorded = k + 1;
        for (b = 0; b < n_blocks; b++) {
            ip3d_block *x = &blocks[b];
            if (!x->n_later) continue;
            switch (x->kind) {
            case KIND_FMU:
                for (i = 0; i < x->n_later; i++) scratch[i] = values[x->later_source[i]];
                if (FAILED(x->set_real(x->component, x->later_vr, (size_t)x->n_later, scratch))) FAIL(CALL_SET_REAL);
                break;
            case KIND_LIMIT: /* param[0]: the limit; a value not within it (NaN too) ends the run */
                for (i = 0; i < x->n_later; i++)
                    if (!(fabs(values[x->later_source[i]]) <= x->param[0])) FAIL(CALL_STOPPED);
                break;
            default: /* KIND_PYTHON (the others have no later inputs) */
                if (x->callback(b, 1, k, t, h)) FAIL(CALL_PYTHON);
                break;
            }
        }
        if (k == steps) break;
        for (b = 0; b < n_blocks; b++) {
            ip3d_block *x = &blocks[b];
            if (x->kind == KIND_FMU) {
                if (FAILED(x->do_step(x->component, t, h, 1))) FAIL(CALL_DO_STEP);
            } else if (x->kind == KIND_PYTHON) {
                if (x->callback(b, 2, k, t, h)) FAIL(CALL_PYTHON);
            }
        }
    }
    return 0;
}
