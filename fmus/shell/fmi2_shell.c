/* The shared FMI 2.0 shell of every ip3d FMU: Model Exchange and Co-Simulation in one
 * binary, around the CasADi-generated functions that ip3d_model.h describes.
 *
 * Values. All model values are doubles (ip3d_model.h, "Storage"); Integer and Boolean
 * variables are read and written through the descriptor's `integers` and `booleans`
 * tables (an Integer must hold an exact integer, a Boolean 0.0 or 1.0). Parameters are
 * settable before initialization, inputs at any time the FMI state allows, states before
 * initialization when their start is exact; calculated parameters, derivatives,
 * algebraics and discrete states never. A value outside the variable's min/max is
 * refused. A rejected call changes nothing.
 *
 * Events. d changes only in an event iteration: passes of `event_update` at one time
 * until d no longer changes (at most MAX_EVENT_PASSES, else fmi2Error). The
 * initialization runs one with initial_flag = 1 (d starting from discrete_start). A time
 * event is due when t_next <= t + TIME_EVENT_TOLERANCE * max(1, |t|); its event_update is
 * then called with the time t_next itself, so that the model's own test t >= t_next holds
 * even when the importer's time differs from t_next in the last bits. After a converged
 * iteration at t with initial_flag = 0, t_next must lie beyond that window (else
 * fmi2Error: the model did not advance its next time event).
 *   Model Exchange: the importer drives events (fmi2NewDiscreteStates = one pass).
 *   Co-Simulation: fmi2ExitInitializationMode also runs a normal iteration at the start
 *   time (as an ME importer's first fmi2NewDiscreteStates does). fmi2DoStep runs one at
 *   its start when a time event is due or an input was set since the last one, never
 *   integrates past t_next, runs one at each time event and at each state event, and
 *   stops exactly at the communication point (events there happen in that fmi2DoStep).
 *   A state event is a change of (z_i > 0) over an accepted integrator step [ta, tb]: its
 *   time is bracketed by bisection, each trial point reached by one step of the same
 *   method from (ta, x(ta)), until the bracket is below EVENT_BRACKET * max(1, |t|); the
 *   event is at the right end of the bracket (where the sign has changed), and the
 *   integration restarts there with a new step size estimate. Two sign changes of one
 *   indicator within one integrator step are not seen (after an event the first step is
 *   small: Hairer's starting step estimate).
 *
 * Co-Simulation integrator (the methods and their constants in integrators.c; this file
 * drives them through events and asserts). Dormand-Prince 5(4) with error control,
 * relative tolerance from fmi2SetupExperiment (else the model's default), absolute
 * tolerance ABS_TOL_FACTOR times the relative one. Its stiffness test (STIFF_H_LAMBDA on
 * STIFF_SUSPECT_STEPS steps) switches the instance to Rodas4 (rosenbrock.c) for the rest of
 * its run, and so does a step size that collapses (STEP_MIN_RELATIVE) or MAX_STEPS_PER_DOSTEP
 * steps: then the communication step is taken again from its start; the events are handled
 * alike for both (a trial point of the bisection is a step of the method in use). The method
 * and the test's counts are part of the FMU state. solver.fixed_step = h > 0 selects
 * classical Runge-Kutta 4 with
 * equal steps of at most about h: each stretch between events of length L takes
 * n = ceil(L/h - FIXED_STEP_SLACK) steps (at least one) of L/n. fmi2DoStep refuses (before
 * any work, changing nothing) an h below FIXED_STEP_MIN_RELATIVE * max(1, |t|) (the time
 * resolution) and an h that would take more than FIXED_STEP_MAX_COUNT steps for its
 * communication step.
 *
 * Errors. Every misuse (a call not allowed in the current state, see ALLOWED; an unknown
 * value reference, a NULL pointer, a wrong size, a non-finite or out-of-range value, a
 * non-positive step) returns fmi2Error with a message through the logger. When fmi2DoStep
 * fails, the FMU keeps the state of the start of that step (it can still be read) and goes
 * to the Error state. */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "integrators.h"
#include "rosenbrock.h"
#include "ip3d_model.h"

#define M (&ip3d_model)

/* ---- constants ---- */
#define MAX_EVENT_PASSES 100          /* passes of one event iteration */
#define MAX_INIT_ROUNDS 10 /* initialization: solve, then the initial event iteration, until d agrees */
#define TIME_EVENT_TOLERANCE 1e-12    /* relative: a time event this close is due now */
#define EVENT_BRACKET 1e-12           /* relative: width to which a state event is located */
#define MAX_BISECTIONS 200            /* safety bound; 60 halvings reach EVENT_BRACKET */
#define MAX_EVENTS_PER_DOSTEP 100000  /* more means chattering (or a Zeno model) */
#define FIXED_STEP_MAX_COUNT 1e6      /* RK4 steps per fmi2DoStep: as MAX_STEPS_PER_DOSTEP, a bound on one
                                         call's work (1e6 steps of the Rig take about 0.6 s), so that an
                                         importer stays responsive (Ctrl-C) whatever solver.fixed_step is */
#define FIXED_STEP_MIN_RELATIVE 1e-12 /* smallest fixed step relative to max(1, |t|) */
#define STEP_MIN_RELATIVE 1e-14       /* smaller adaptive steps are a failure */
#define STOP_SNAP_RELATIVE 1e-12      /* a step ending this close before the stop time goes to it */
#define COMMUNICATION_POINT_TOLERANCE 1e-9 /* relative: currentCommunicationPoint vs the FMU's time */
#define MAX_STEPS_PER_DOSTEP 1000000
#define ROS_START_FRACTION 1e-6       /* Rodas4's first step: at least this fraction of the stretch to the stop */
#define STIFF_H_LAMBDA 3.25           /* Dormand-Prince steps with h |lambda| above this are at the border of its */
#define STIFF_SUSPECT_STEPS 15        /* stability region: this many of them (fewer than NONSTIFF_RUN_STEPS */
#define NONSTIFF_RUN_STEPS 6          /* below it in a row between them) make the model stiff: Rodas4 */
#define NEWTON_MAX_ITERATIONS 100     /* of the initialization system */
#define NEWTON_MAX_HALVINGS 30        /* step halvings while the residual does not decrease */
#define NEWTON_TOLERANCE 1e-10        /* converged when max |r| <= this * (1 + max |r(guess)|) */

/* Shell variables after the model's reals. */
enum { SHELL_FIXED_STEP = 0, N_SHELL_REALS = 1 };

typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_EVENT = 1 << 2,
    S_CONTINUOUS = 1 << 3,
    S_STEP_COMPLETE = 1 << 4,
    S_TERMINATED = 1 << 5,
    S_ERROR = 1 << 6
} shell_state;

#define S_ANY (S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_TERMINATED | S_ERROR)
#define S_BEFORE_INIT (S_INSTANTIATED | S_INIT)

/* ---- where each function may be called (FMI 2.0, sections 3.2.3 and 4.2.4) ---- */
typedef enum {
    F_SET_DEBUG_LOGGING, F_SETUP_EXPERIMENT, F_ENTER_INITIALIZATION, F_EXIT_INITIALIZATION, F_TERMINATE,
    F_RESET, F_GET_REAL, F_GET_INTEGER, F_GET_BOOLEAN, F_GET_STRING, F_SET_REAL, F_SET_INTEGER,
    F_SET_BOOLEAN, F_SET_STRING, F_GET_FMU_STATE, F_SET_FMU_STATE, F_FREE_FMU_STATE, F_SERIALIZED_SIZE,
    F_SERIALIZE, F_DESERIALIZE, F_DIRECTIONAL_DERIVATIVE, F_ENTER_EVENT_MODE, F_NEW_DISCRETE_STATES,
    F_ENTER_CONTINUOUS_TIME_MODE, F_COMPLETED_INTEGRATOR_STEP, F_SET_TIME, F_SET_CONTINUOUS_STATES,
    F_GET_DERIVATIVES, F_GET_EVENT_INDICATORS, F_GET_CONTINUOUS_STATES, F_GET_NOMINALS,
    F_SET_REAL_INPUT_DERIVATIVES, F_GET_REAL_OUTPUT_DERIVATIVES, F_DO_STEP, F_CANCEL_STEP, F_GET_STATUS,
    F_GET_REAL_STATUS, F_GET_INTEGER_STATUS, F_GET_BOOLEAN_STATUS, F_GET_STRING_STATUS, N_FUNCTIONS
} function_id;

#define ME_READ (S_INIT | S_EVENT | S_CONTINUOUS | S_TERMINATED | S_ERROR)
#define CS_READ (S_INIT | S_STEP_COMPLETE | S_TERMINATED | S_ERROR)

/* The states in which each function is allowed, for each interface type; 0: not
 * available for that type. */
static const struct {
    const char *name;
    int me, cs;
} ALLOWED[N_FUNCTIONS] = {
    [F_SET_DEBUG_LOGGING] = {"fmi2SetDebugLogging", S_ANY, S_ANY},
    [F_SETUP_EXPERIMENT] = {"fmi2SetupExperiment", S_INSTANTIATED, S_INSTANTIATED},
    [F_ENTER_INITIALIZATION] = {"fmi2EnterInitializationMode", S_INSTANTIATED, S_INSTANTIATED},
    [F_EXIT_INITIALIZATION] = {"fmi2ExitInitializationMode", S_INIT, S_INIT},
    [F_TERMINATE] = {"fmi2Terminate", S_EVENT | S_CONTINUOUS | S_ERROR, S_STEP_COMPLETE | S_ERROR},
    [F_RESET] = {"fmi2Reset", S_ANY, S_ANY},
    [F_GET_REAL] = {"fmi2GetReal", ME_READ, CS_READ},
    [F_GET_INTEGER] = {"fmi2GetInteger", ME_READ, CS_READ},
    [F_GET_BOOLEAN] = {"fmi2GetBoolean", ME_READ, CS_READ},
    [F_GET_STRING] = {"fmi2GetString", ME_READ, CS_READ},
    [F_SET_REAL] = {"fmi2SetReal", S_BEFORE_INIT | S_EVENT | S_CONTINUOUS, S_BEFORE_INIT | S_STEP_COMPLETE},
    /* discrete inputs change only at events: in Continuous-Time Mode only the value they
     * hold is accepted (set_discrete), as importers set every input at every step */
    [F_SET_INTEGER] = {"fmi2SetInteger", S_BEFORE_INIT | S_EVENT | S_CONTINUOUS, S_BEFORE_INIT | S_STEP_COMPLETE},
    [F_SET_BOOLEAN] = {"fmi2SetBoolean", S_BEFORE_INIT | S_EVENT | S_CONTINUOUS, S_BEFORE_INIT | S_STEP_COMPLETE},
    [F_SET_STRING] = {"fmi2SetString", S_BEFORE_INIT | S_EVENT, S_BEFORE_INIT | S_STEP_COMPLETE},
    [F_GET_FMU_STATE] = {"fmi2GetFMUstate", S_ANY, S_ANY},
    [F_SET_FMU_STATE] = {"fmi2SetFMUstate", S_ANY, S_ANY},
    [F_FREE_FMU_STATE] = {"fmi2FreeFMUstate", S_ANY, S_ANY},
    [F_SERIALIZED_SIZE] = {"fmi2SerializedFMUstateSize", S_ANY, S_ANY},
    [F_SERIALIZE] = {"fmi2SerializeFMUstate", S_ANY, S_ANY},
    [F_DESERIALIZE] = {"fmi2DeSerializeFMUstate", S_ANY, S_ANY},
    [F_DIRECTIONAL_DERIVATIVE] = {"fmi2GetDirectionalDerivative", S_INIT | S_EVENT | S_CONTINUOUS | S_TERMINATED,
                                  S_INIT | S_STEP_COMPLETE | S_TERMINATED},
    [F_ENTER_EVENT_MODE] = {"fmi2EnterEventMode", S_EVENT | S_CONTINUOUS, 0},
    [F_NEW_DISCRETE_STATES] = {"fmi2NewDiscreteStates", S_EVENT, 0},
    [F_ENTER_CONTINUOUS_TIME_MODE] = {"fmi2EnterContinuousTimeMode", S_EVENT, 0},
    [F_COMPLETED_INTEGRATOR_STEP] = {"fmi2CompletedIntegratorStep", S_CONTINUOUS, 0},
    [F_SET_TIME] = {"fmi2SetTime", S_EVENT | S_CONTINUOUS, 0},
    [F_SET_CONTINUOUS_STATES] = {"fmi2SetContinuousStates", S_CONTINUOUS, 0},
    [F_GET_DERIVATIVES] = {"fmi2GetDerivatives", ME_READ, 0},
    [F_GET_EVENT_INDICATORS] = {"fmi2GetEventIndicators", ME_READ, 0},
    [F_GET_CONTINUOUS_STATES] = {"fmi2GetContinuousStates", ME_READ, 0},
    [F_GET_NOMINALS] = {"fmi2GetNominalsOfContinuousStates", S_ANY, 0},
    [F_SET_REAL_INPUT_DERIVATIVES] = {"fmi2SetRealInputDerivatives", 0, S_ANY},
    [F_GET_REAL_OUTPUT_DERIVATIVES] = {"fmi2GetRealOutputDerivatives", 0, S_ANY},
    [F_DO_STEP] = {"fmi2DoStep", 0, S_STEP_COMPLETE},
    [F_CANCEL_STEP] = {"fmi2CancelStep", 0, S_ANY},
    [F_GET_STATUS] = {"fmi2GetStatus", 0, S_STEP_COMPLETE | S_TERMINATED | S_ERROR},
    [F_GET_REAL_STATUS] = {"fmi2GetRealStatus", 0, S_STEP_COMPLETE | S_TERMINATED | S_ERROR},
    [F_GET_INTEGER_STATUS] = {"fmi2GetIntegerStatus", 0, S_STEP_COMPLETE | S_TERMINATED | S_ERROR},
    [F_GET_BOOLEAN_STATUS] = {"fmi2GetBooleanStatus", 0, S_STEP_COMPLETE | S_TERMINATED | S_ERROR},
    [F_GET_STRING_STATUS] = {"fmi2GetStringStatus", 0, S_STEP_COMPLETE | S_TERMINATED | S_ERROR},
};

typedef struct {
    ip3d_int n_arg, n_res, n_iw, n_w;
} work_size;

/* The scalars of an FMU state (with the value block, also the serialized layout after the
 * header). Explicit padding: the bytes are compared and serialized. */
typedef struct {
    double time;
    double step_size; /* last accepted step of the adaptive integrator; 0: estimate anew */
    double t_next;    /* next time event, +inf when none */
    double tolerance;
    int state;
    int initialized_values; /* calculated parameters, x0 and the initial event done */
    int inputs_changed;     /* an input was set since the last event iteration */
    int method;             /* the adaptive integrator: METHOD_DORMAND_PRINCE until stiffness is detected */
    int stiff_suspect;      /* Dormand-Prince steps at its stability border (STIFF_SUSPECT_STEPS) */
    int nonstiff_run;       /* accepted steps inside it since the last such step */
} snapshot_head;

/* The adaptive Co-Simulation integrator of an instance. */
enum { METHOD_DORMAND_PRINCE = 0, METHOD_ROSENBROCK = 1 };

typedef struct instance {
    struct instance *next_live; /* the registry of live instances (fmi2FreeInstance) */
    fmi2String instance_name;
    fmi2Type type;
    fmi2CallbackFunctions callbacks;
    fmi2Boolean logging_on;
    shell_state state;

    double time;
    double tolerance;
    double step_size;
    double t_next;
    int initialized_values;
    int inputs_changed;
    int method, stiff_suspect, nonstiff_run; /* see snapshot_head */
    int values_current; /* dx and alg agree with t, x, u, p, d */
    int jacobian_current;

    /* every value, in one block (see n_values): p | cpar | x | dx | u | alg | d | shell | x_start |
     * loop_guess (the nonlinear loops' last accepted solution, their Newton's next start) */
    double *values;
    double *p, *cpar, *x, *dx, *u, *alg, *d, *shell, *x_start, *loop_guess;
    double *loop_new; /* scratch: the loops' solution at an accepted point */
    double *jacobian; /* dense d[dx; alg]/d[x; u] */
    double *jacobian_nz; /* its structural nonzeros, as the generated function writes them */
    double *assert_values;        /* the asserts' conditions */
    unsigned char *assert_warned; /* a warning-level assert is failing (said once) */
    /* event scratch */
    double *z, *d_new, *x_new;
    unsigned char *sign_a, *sign_b;
    /* integrator scratch: a step's result, the bracket's right end; the methods' own */
    double *xtmp, *xhi;
    ip3d_integrator integrator;
    ip3d_rosenbrock rosenbrock;
    unsigned char *rollback; /* the FMU state at the start of fmi2DoStep */
    /* CasADi work memory, sized for the largest function */
    const double **arg;
    double **res;
    ip3d_int *iw;
    double *w;
} instance;

/* ---- layout ---- */
static int n_values(void) {
    return M->n_parameters_all + M->n_calculated + 2 * M->n_states + M->n_inputs_all + M->n_algebraics_all +
           M->n_discrete + N_SHELL_REALS + M->n_states + M->n_loop_unknowns;
}

/* Real value references: contiguous by kind, in this order. */
typedef enum { K_PARAMETER, K_CALCULATED, K_STATE, K_DERIVATIVE, K_INPUT, K_ALGEBRAIC, K_DISCRETE, K_SHELL, N_KINDS } kind;

static int kind_count(kind k) {
    switch (k) {
    case K_PARAMETER: return M->n_parameters;
    case K_CALCULATED: return M->n_calculated;
    case K_STATE: case K_DERIVATIVE: return M->n_states;
    case K_INPUT: return M->n_inputs;
    case K_ALGEBRAIC: return M->n_algebraics;
    case K_DISCRETE: return M->n_discrete_reals;
    case K_SHELL: return N_SHELL_REALS;
    default: return 0;
    }
}

static int vr_offset(kind k) {
    int i, offset = 0;
    for (i = 0; i < (int)k; i++) offset += kind_count((kind)i);
    return offset;
}

static int n_model_reals(void) { return vr_offset(K_SHELL); }

/* The kind of a Real value reference; N_KINDS when there is no such variable. */
static kind kind_of(fmi2ValueReference vr) {
    int k;
    unsigned offset = 0;
    for (k = 0; k < N_KINDS; k++) {
        offset += (unsigned)kind_count((kind)k);
        if (vr < offset) return (kind)k;
    }
    return N_KINDS;
}

static double *kind_base(instance *c, kind k) {
    switch (k) {
    case K_PARAMETER: return c->p;
    case K_CALCULATED: return c->cpar;
    case K_STATE: return c->x;
    case K_DERIVATIVE: return c->dx;
    case K_INPUT: return c->u;
    case K_ALGEBRAIC: return c->alg;
    case K_DISCRETE: return c->d;
    default: return c->shell;
    }
}

/* The storage of a known Real value reference. */
static double *real_slot(instance *c, fmi2ValueReference vr) {
    kind k = kind_of(vr);
    return kind_base(c, k) + ((int)vr - vr_offset(k));
}

static const char *real_name(fmi2ValueReference vr) {
    if ((int)vr < n_model_reals()) return M->names[vr];
    if ((int)vr == n_model_reals() + SHELL_FIXED_STEP) return "solver.fixed_step";
    return "?";
}

/* ---- logging ---- */
static void log_message(instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    char buffer[1024];
    va_list args;
    if (c == NULL || c->callbacks.logger == NULL) return;
    if (status == fmi2OK && !c->logging_on) return;
    va_start(args, fmt);
    vsnprintf(buffer, sizeof buffer, fmt, args);
    va_end(args);
    {
        /* The message is passed as the (printf-style) format with every '%' doubled and no
         * arguments: a logger that formats prints it right, one that does not still gets
         * the whole text (FMPy's Python loggers without its proxy). */
        char escaped[2 * sizeof buffer];
        size_t i, j = 0;
        for (i = 0; buffer[i] != '\0' && j + 2 < sizeof escaped; i++) {
            if (buffer[i] == '%') escaped[j++] = '%';
            escaped[j++] = buffer[i];
        }
        escaped[j] = '\0';
        c->callbacks.logger(c->callbacks.componentEnvironment, c->instance_name, status, category, escaped);
    }
}

static fmi2Status fail(instance *c, const char *fmt, ...) {
    char buffer[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(buffer, sizeof buffer, fmt, args);
    va_end(args);
    log_message(c, fmi2Error, "logStatusError", "%s", buffer);
    return fmi2Error;
}

static const char *state_name(shell_state s) {
    switch (s) {
    case S_INSTANTIATED: return "Instantiated";
    case S_INIT: return "Initialization Mode";
    case S_EVENT: return "Event Mode";
    case S_CONTINUOUS: return "Continuous-Time Mode";
    case S_STEP_COMPLETE: return "Step Complete";
    case S_TERMINATED: return "Terminated";
    default: return "Error";
    }
}

/* 1 (after a message) when the call is not allowed: a NULL instance, the other interface
 * type, or a state that ALLOWED does not list. */
static int refused(instance *c, function_id f) {
    int mask;
    if (c == NULL) return 1;
    mask = c->type == fmi2ModelExchange ? ALLOWED[f].me : ALLOWED[f].cs;
    if (mask == 0) {
        int me = c->type == fmi2ModelExchange;
        fail(c, "%s: only for %s (instantiated as %s)", ALLOWED[f].name, me ? "Co-Simulation" : "Model Exchange",
             me ? "Model Exchange" : "Co-Simulation");
        return 1;
    }
    if (!(c->state & mask)) {
        fail(c, "%s: not allowed in state %s", ALLOWED[f].name, state_name(c->state));
        return 1;
    }
    return 0;
}

static int null_array(instance *c, function_id f, size_t n, const void *a, const char *what) {
    if (n > 0 && a == NULL) {
        fail(c, "%s: %s is NULL", ALLOWED[f].name, what);
        return 1;
    }
    return 0;
}

static int all_finite(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* ---- memory ---- */
static void *allocate(instance *c, size_t n, size_t size) {
    if (n == 0) n = 1;
    return c->callbacks.allocateMemory ? c->callbacks.allocateMemory(n, size) : calloc(n, size);
}

static void release(instance *c, void *p) {
    if (p == NULL) return;
    if (c->callbacks.freeMemory) c->callbacks.freeMemory(p);
    else free(p);
}

/* ---- evaluation of the generated functions ---- */
static int call(instance *c, const ip3d_function *f, const double **arg, double **res, int n_arg, int n_res) {
    int i;
    for (i = 0; i < n_arg; i++) c->arg[i] = arg[i];
    for (i = 0; i < n_res; i++) c->res[i] = res[i];
    return f->eval(c->arg, c->res, c->iw, c->w, 0);
}

/* The one packing of a model function's arguments: (t, x, u, p, d, g), and initial_flag for
 * event_update (initial_flag NULL for the others). Nonzero when the evaluation failed. */
static int eval_model(instance *c, const ip3d_function *f, double t, const double *x, const double *initial_flag,
                      double **res, int n_res) {
    const double *arg[7];
    arg[0] = &t;
    arg[1] = x;
    arg[2] = c->u;
    arg[3] = c->p;
    arg[4] = c->d;
    arg[5] = c->loop_guess;
    arg[6] = initial_flag;
    return call(c, f, arg, res, initial_flag ? 7 : 6, n_res);
}

/* The loops' solution at an accepted point (t, x) becomes their next guess (a warm start:
 * Newton stays on the branch the loop is on). A failed or non-finite solution leaves the
 * guess (the loops' asserts report a loop that did not converge). */
static void accept_loop_values(instance *c, double t, const double *x) {
    double *res[1];
    int i;
    if (M->n_loop_unknowns == 0) return;
    res[0] = c->loop_new;
    if (eval_model(c, &M->loop_values, t, x, NULL, res, 1)) return;
    for (i = 0; i < M->n_loop_unknowns; i++)
        if (!isfinite(c->loop_new[i])) return;
    memcpy(c->loop_guess, c->loop_new, sizeof(double) * (size_t)M->n_loop_unknowns);
}

static int eval_ode(instance *c, double t, const double *x, double *dx) {
    double *res[1];
    res[0] = dx;
    return eval_model(c, &M->ode, t, x, NULL, res, 1);
}

/* eval_ode as the integrators' derivative callback. */
static int ode_rhs(void *context, double t, const double *x, double *dx) { return eval_ode((instance *)context, t, x, dx); }

/* d der(x) / dx at (t, x) (the current u, p, d) into jac, n x n column-major: the state rows
 * and columns of the generated Jacobian; the Rosenbrock method's callback. */
static int ode_jacobian(void *context, double t, const double *x, double *jac) {
    instance *c = (instance *)context;
    double *res[1];
    int n = M->n_states, k;
    res[0] = c->jacobian_nz;
    if (eval_model(c, &M->jacobian, t, x, NULL, res, 1)) return 1;
    memset(jac, 0, sizeof(double) * (size_t)n * (size_t)n);
    for (k = 0; k < M->jacobian_nnz; k++)
        if (M->jacobian_rows[k] < n && M->jacobian_cols[k] < n)
            jac[(size_t)M->jacobian_cols[k] * (size_t)n + (size_t)M->jacobian_rows[k]] = c->jacobian_nz[k];
    return 0;
}

static void invalidate(instance *c) {
    c->values_current = 0;
    c->jacobian_current = 0;
}

/* The name of d[i] for messages. */
static const char *discrete_name(int i) {
    int j;
    if (i < M->n_discrete_reals) return M->names[vr_offset(K_DISCRETE) + i];
    for (j = 0; j < M->n_integers; j++)
        if (M->integers[j].area == IP3D_IN_D && M->integers[j].index == i) return M->integers[j].name;
    for (j = 0; j < M->n_booleans; j++)
        if (M->booleans[j].area == IP3D_IN_D && M->booleans[j].index == i) return M->booleans[j].name;
    return "an internal discrete state";
}

/* ---- events ---- */
static double time_window(double t) { return TIME_EVENT_TOLERANCE * fmax(1.0, fabs(t)); }

static int time_event_due(const instance *c, double t) { return c->t_next <= t + time_window(t); }

/* The time an event iteration at t runs at: t_next itself when that time event is due. */
static double event_time(const instance *c, double t) {
    return time_event_due(c, t) && c->t_next > t ? c->t_next : t;
}

/* One pass of event_update at time t: d and x take the new values. */
static fmi2Status event_pass(instance *c, function_id f, double t, int initial, int *d_changed, int *x_changed) {
    double flag = initial ? 1.0 : 0.0, t_next = INFINITY;
    double *res[3];
    int i;
    res[0] = c->d_new;
    res[1] = c->x_new;
    res[2] = &t_next;
    if (eval_model(c, &M->event_update, t, c->x, &flag, res, 3))
        return fail(c, "%s: evaluation of the event update failed at t = %.17g", ALLOWED[f].name, t);
    for (i = 0; i < M->n_discrete; i++)
        if (!isfinite(c->d_new[i]))
            return fail(c, "%s: the event update gave %g for %s (d[%d]) at t = %.17g", ALLOWED[f].name, c->d_new[i],
                        discrete_name(i), i, t);
    for (i = 0; i < M->n_states; i++)
        if (!isfinite(c->x_new[i]))
            return fail(c, "%s: the event update gave %g for the state %s at t = %.17g", ALLOWED[f].name,
                        c->x_new[i], M->names[vr_offset(K_STATE) + i], t);
    if (isnan(t_next)) return fail(c, "%s: the event update gave NaN for the next event time at t = %.17g", ALLOWED[f].name, t);
    *d_changed = *x_changed = 0;
    for (i = 0; i < M->n_discrete; i++)
        if (c->d_new[i] != c->d[i]) *d_changed = 1;
    for (i = 0; i < M->n_states; i++)
        if (c->x_new[i] != c->x[i]) *x_changed = 1;
    memcpy(c->d, c->d_new, sizeof(double) * (size_t)M->n_discrete);
    memcpy(c->x, c->x_new, sizeof(double) * (size_t)M->n_states);
    c->t_next = t_next;
    invalidate(c);
    return fmi2OK;
}

/* After a converged iteration at the current time the next time event must be later. */
static fmi2Status check_next_event(instance *c, function_id f) {
    if (time_event_due(c, c->time))
        return fail(c, "%s: after the event iteration at t = %.17g the next time event is still due (t_next = %.17g): "
                       "the model does not advance it", ALLOWED[f].name, c->time, c->t_next);
    return fmi2OK;
}

/* Passes of event_update at the current time until d no longer changes. A change of d or
 * x makes the integrator estimate its step size anew. */
static fmi2Status event_iteration(instance *c, function_id f, int initial) {
    double t = initial ? c->time : event_time(c, c->time);
    int pass, d_changed = 1, x_changed = 0, changed = 0;
    for (pass = 0; pass < MAX_EVENT_PASSES && d_changed; pass++) {
        if (event_pass(c, f, t, initial, &d_changed, &x_changed) != fmi2OK) return fmi2Error;
        changed = changed || d_changed || x_changed;
    }
    if (d_changed)
        return fail(c, "%s: event iteration did not converge at t = %.17g after %d passes", ALLOWED[f].name, t,
                    MAX_EVENT_PASSES);
    if (changed) c->step_size = 0.0;
    c->inputs_changed = 0;
    accept_loop_values(c, t, c->x);
    log_message(c, fmi2OK, "logEvents", "%s: %s event iteration at t = %.17g: %d pass(es), next time event %g",
                ALLOWED[f].name, initial ? "initial" : "an", t, pass, c->t_next);
    return initial ? fmi2OK : check_next_event(c, f);
}

/* ---- assert() ---- */
/* The model's asserts at (t, x) and the current u, p, d: fmi2Error for a failing one,
 * a warning when a warning-level one starts failing. */
static fmi2Status check_asserts(instance *c, function_id f, double t, const double *x) {
    double *res[1];
    int i;
    if (M->n_asserts == 0) return fmi2OK;
    res[0] = c->assert_values;
    if (eval_model(c, &M->asserts, t, x, NULL, res, 1))
        return fail(c, "%s: evaluation of the asserts failed at t = %g", ALLOWED[f].name, t);
    for (i = 0; i < M->n_asserts; i++) {
        int holds = c->assert_values[i] != 0.0 && !isnan(c->assert_values[i]);
        if (holds) {
            c->assert_warned[i] = 0;
            continue;
        }
        if (!M->assert_warning[i]) return fail(c, "%s: assert failed at t = %.17g: %s", ALLOWED[f].name, t, M->assert_messages[i]);
        if (!c->assert_warned[i]) {
            c->assert_warned[i] = 1;
            log_message(c, fmi2Warning, "logStatusWarning", "%s: assert (warning) at t = %.17g: %s", ALLOWED[f].name, t,
                        M->assert_messages[i]);
        }
    }
    return fmi2OK;
}

/* The redundant initial conditions (ip3d_model.h, init_checks) at the solved initialization:
 * fmi2Error naming the first that does not hold. */
static fmi2Status check_initial_conditions(instance *c, function_id f) {
    double *res[1];
    int i;
    fmi2Status status = fmi2OK;
    if (M->n_init_checks <= 0) return fmi2OK;
    res[0] = (double *)allocate(c, (size_t)M->n_init_checks, sizeof(double));
    if (res[0] == NULL) return fail(c, "%s: out of memory for the initial conditions' checks", ALLOWED[f].name);
    if (eval_model(c, &M->init_checks, c->time, c->x, NULL, res, 1))
        status = fail(c, "%s: evaluation of the redundant initial conditions failed", ALLOWED[f].name);
    for (i = 0; status == fmi2OK && i < M->n_init_checks; i++)
        if (!(res[0][i] != 0.0 && !isnan(res[0][i])))
            status = fail(c, "%s: the initial conditions are inconsistent: %s", ALLOWED[f].name, M->init_check_messages[i]);
    release(c, res[0]);
    return status;
}

/* ---- the initialization system: Newton's method with a dense LU ---- */
/* Solves a*x = b in place (a: n x n column-major, overwritten; b becomes x). 0 when singular. */
static int dense_solve(double *a, double *b, int n) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int pivot = k;
        double best = fabs(a[(size_t)k * n + k]);
        for (i = k + 1; i < n; i++)
            if (fabs(a[(size_t)k * n + i]) > best) best = fabs(a[(size_t)k * n + i]), pivot = i;
        if (!(best > 0)) return 0;
        if (pivot != k) {
            double tmp;
            for (j = 0; j < n; j++) tmp = a[(size_t)j * n + k], a[(size_t)j * n + k] = a[(size_t)j * n + pivot], a[(size_t)j * n + pivot] = tmp;
            tmp = b[k], b[k] = b[pivot], b[pivot] = tmp;
        }
        for (i = k + 1; i < n; i++) {
            double factor = a[(size_t)k * n + i] / a[(size_t)k * n + k];
            for (j = k; j < n; j++) a[(size_t)j * n + i] -= factor * a[(size_t)j * n + k];
            b[i] -= factor * b[k];
        }
    }
    for (i = n - 1; i >= 0; i--) {
        double sum = b[i];
        for (j = i + 1; j < n; j++) sum -= a[(size_t)j * n + i] * b[j];
        b[i] = sum / a[(size_t)i * n + i];
    }
    return 1;
}

static double max_abs(const double *v, int n) {
    double m = 0;
    int i;
    for (i = 0; i < n; i++) m = fabs(v[i]) > m || isnan(v[i]) ? (isnan(v[i]) ? INFINITY : fabs(v[i])) : m;
    return m;
}

static int eval_init_residual(instance *c, double *r, double *jac) {
    double *res[2];
    res[0] = r;
    res[1] = jac;
    return eval_model(c, &M->init_residual, c->time, c->x, NULL, res, 2);
}

/* The states without fixed = true from the initial equations (Newton from their starts,
 * halving the step while the residual grows). */
/* The k-th unknown of the initialization system: a state, then a parameter. */
static double *init_unknown(instance *c, int k) {
    return k < M->n_init_unknowns ? &c->x[M->init_unknown_states[k]] : &c->p[M->init_unknown_parameters[k - M->n_init_unknowns]];
}

static const char *init_unknown_name(int k) {
    return k < M->n_init_unknowns ? M->names[vr_offset(K_STATE) + M->init_unknown_states[k]]
                                  : M->names[vr_offset(K_PARAMETER) + M->init_unknown_parameters[k - M->n_init_unknowns]];
}

static fmi2Status solve_initialization(instance *c, function_id f) {
    int n = M->n_init_unknowns + M->n_init_parameters, iteration, halving, i;
    double *r, *jac, *step, *x_old, norm, scale, trial;
    fmi2Status status = fmi2OK;
    if (n == 0) return fmi2OK;
    r = (double *)allocate(c, (size_t)n, sizeof(double));
    jac = (double *)allocate(c, (size_t)n * (size_t)n, sizeof(double));
    step = (double *)allocate(c, (size_t)n, sizeof(double));
    x_old = (double *)allocate(c, (size_t)n, sizeof(double));
    if (!r || !jac || !step || !x_old) {
        status = fail(c, "%s: out of memory for the initialization system", ALLOWED[f].name);
        goto done;
    }
    if (eval_init_residual(c, r, jac)) {
        status = fail(c, "%s: evaluation of the initial equations failed", ALLOWED[f].name);
        goto done;
    }
    norm = max_abs(r, n);
    scale = 1.0 + (isfinite(norm) ? norm : 0.0);
    for (iteration = 0; iteration < NEWTON_MAX_ITERATIONS && !(norm <= NEWTON_TOLERANCE * scale); iteration++) {
        memcpy(step, r, sizeof(double) * (size_t)n);
        if (!dense_solve(jac, step, n)) {
            status = fail(c, "%s: the initial equations have no solution Newton's method finds from the start "
                             "values: their Jacobian is singular after %d iteration(s) (max |residual| = %g; "
                             "unknowns: %d, the first %s)", ALLOWED[f].name, iteration, norm, n,
                          init_unknown_name(0));
            goto done;
        }
        for (i = 0; i < n; i++) x_old[i] = *init_unknown(c, i);
        for (halving = 0, trial = 1.0; halving <= NEWTON_MAX_HALVINGS; halving++, trial *= 0.5) {
            for (i = 0; i < n; i++) *init_unknown(c, i) = x_old[i] - trial * step[i];
            if (eval_init_residual(c, r, jac) == 0 && max_abs(r, n) < norm) break;
        }
        if (halving > NEWTON_MAX_HALVINGS) break;
        norm = max_abs(r, n);
        accept_loop_values(c, c->time, c->x);
        if (M->n_loop_unknowns > 0 && eval_init_residual(c, r, jac)) {
            status = fail(c, "%s: evaluation of the initial equations failed", ALLOWED[f].name);
            goto done;
        }
        norm = max_abs(r, n);
    }
    if (!(norm <= NEWTON_TOLERANCE * scale)) {
        status = fail(c, "%s: the initial equations have no solution Newton's method finds from the start values "
                         "(max |residual| = %g after %d iterations; unknowns: %d, the first %s)",
                      ALLOWED[f].name, norm, iteration, n, init_unknown_name(0));
        goto done;
    }
    log_message(c, fmi2OK, "logEvents", "%s: initialization system solved in %d Newton iteration(s), max |residual| %g",
                ALLOWED[f].name, iteration, norm);
done:
    release(c, r);
    release(c, jac);
    release(c, step);
    release(c, x_old);
    invalidate(c);
    return status;
}

/* ---- initialization and derived values ---- */
/* The initialization system solved, then the calculated parameters of the solved ones. */
static fmi2Status solve_initialization_and_parameters(instance *c, function_id f) {
    const double *arg[2] = {c->p, c->x_start};
    double *res[2] = {c->cpar, c->xtmp};
    if (solve_initialization(c, f) != fmi2OK) return fmi2Error;
    if (M->n_init_parameters > 0 && call(c, &M->initial, arg, res, 2, 2))
        return fail(c, "%s: evaluation of the initial values failed", ALLOWED[f].name);
    return fmi2OK;
}

/* d back at discrete_start, no time event known. */
static void reset_discrete_values(instance *c) {
    if (M->n_discrete > 0) memcpy(c->d, M->discrete_start, sizeof(double) * (size_t)M->n_discrete);
    c->t_next = INFINITY;
    invalidate(c);
}

/* d from discrete_start and the initial event iteration at the current x. */
static fmi2Status initial_discrete_values(instance *c, function_id f) {
    reset_discrete_values(c);
    return event_iteration(c, f, 1);
}

static int same_values(const double *a, const double *b, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (a[i] != b[i] && !(isnan(a[i]) && isnan(b[i]))) return 0;
    return 1;
}

/* Calculated parameters, x0 from (p, x_start), d from discrete_start, then the initial
 * event iteration. With initial equations, the discrete values they see (relations such as
 * a source's time < startTime) are those of the initial event iteration: at the start values
 * first, then at the solution, until the two agree (MSL's InverseModel settled its filters
 * on the sine past its startTime when they saw d's defaults). */
static fmi2Status initialize_values(instance *c, function_id f) {
    const double *arg[2];
    double *res[2], *seen;
    int round;
    fmi2Status status = fmi2OK;
    arg[0] = c->p;
    arg[1] = c->x_start;
    res[0] = c->cpar;
    res[1] = c->x;
    if (call(c, &M->initial, arg, res, 2, 2)) return fail(c, "%s: evaluation of the initial values failed", ALLOWED[f].name);
    if (M->n_init_unknowns + M->n_init_parameters == 0 || M->n_discrete == 0) {
        reset_discrete_values(c);
        if (solve_initialization_and_parameters(c, f) != fmi2OK || event_iteration(c, f, 1) != fmi2OK)
            return fmi2Error;
    } else {
        seen = (double *)allocate(c, (size_t)M->n_discrete, sizeof(double));
        if (seen == NULL) return fail(c, "%s: out of memory for the initialization", ALLOWED[f].name);
        if (initial_discrete_values(c, f) != fmi2OK) status = fmi2Error;
        for (round = 0; status == fmi2OK; round++) {
            memcpy(seen, c->d, sizeof(double) * (size_t)M->n_discrete);
            if (solve_initialization_and_parameters(c, f) != fmi2OK || initial_discrete_values(c, f) != fmi2OK) {
                status = fmi2Error;
                break;
            }
            if (same_values(seen, c->d, M->n_discrete)) break;
            if (round + 1 >= MAX_INIT_ROUNDS) {
                status = fail(c, "%s: the initial equations and the discrete values did not settle after %d rounds "
                                 "(each solution changes a relation or a when clause the equations depend on)",
                              ALLOWED[f].name, MAX_INIT_ROUNDS);
                break;
            }
        }
        release(c, seen);
        if (status != fmi2OK) return status;
    }
    if (check_initial_conditions(c, f) != fmi2OK) return fmi2Error;
    if (check_asserts(c, f, c->time, c->x) == fmi2Error) return fmi2Error;
    c->initialized_values = 1;
    return fmi2OK;
}

static fmi2Status ensure_initialized(instance *c, function_id f) {
    if (c->state == S_INIT && !c->initialized_values) return initialize_values(c, f);
    return fmi2OK;
}

/* Brings derivatives and algebraics up to date with t, x, u, p and d. */
static fmi2Status update(instance *c, function_id f) {
    double *res[1];
    if (ensure_initialized(c, f) != fmi2OK) return fmi2Error;
    if (c->values_current) return fmi2OK;
    if (eval_ode(c, c->time, c->x, c->dx)) return fail(c, "%s: evaluation of the derivatives failed at t = %g", ALLOWED[f].name, c->time);
    res[0] = c->alg;
    if (eval_model(c, &M->outputs, c->time, c->x, NULL, res, 1))
        return fail(c, "%s: evaluation of the outputs failed at t = %g", ALLOWED[f].name, c->time);
    c->values_current = 1;
    return fmi2OK;
}

/* The dense Jacobian from the generated function's structural nonzeros. */
static fmi2Status update_jacobian(instance *c, function_id f) {
    double *res[1];
    size_t rows = (size_t)(M->n_states + M->n_algebraics), k;
    if (ensure_initialized(c, f) != fmi2OK) return fmi2Error;
    if (c->jacobian_current) return fmi2OK;
    res[0] = c->jacobian_nz;
    if (eval_model(c, &M->jacobian, c->time, c->x, NULL, res, 1))
        return fail(c, "%s: evaluation of the Jacobian failed at t = %g", ALLOWED[f].name, c->time);
    memset(c->jacobian, 0, sizeof(double) * rows * (size_t)(M->n_states + M->n_inputs));
    for (k = 0; k < (size_t)M->jacobian_nnz; k++)
        c->jacobian[(size_t)M->jacobian_cols[k] * rows + (size_t)M->jacobian_rows[k]] = c->jacobian_nz[k];
    c->jacobian_current = 1;
    return fmi2OK;
}

/* Event indicators at (t, x) into c->z and their signs (z > 0) into sign. */
static fmi2Status indicator_signs(instance *c, function_id f, double t, const double *x, unsigned char *sign) {
    double *res[1];
    int i;
    res[0] = c->z;
    if (eval_model(c, &M->indicators, t, x, NULL, res, 1))
        return fail(c, "%s: evaluation of the event indicators failed at t = %.17g", ALLOWED[f].name, t);
    for (i = 0; i < M->n_event_indicators; i++) {
        if (!isfinite(c->z[i])) return fail(c, "%s: event indicator %d is %g at t = %.17g", ALLOWED[f].name, i, c->z[i], t);
        if (sign) sign[i] = c->z[i] > 0;
    }
    return fmi2OK;
}

/* ---- instance life cycle ---- */
static void reset_values(instance *c) {
    int i, n_extra_p = M->n_parameters_all - M->n_parameters;
    for (i = 0; i < M->n_parameters_all; i++)
        c->p[i] = i < M->n_parameters ? M->start[i] : M->start_all[i - M->n_parameters];
    for (i = 0; i < M->n_calculated; i++) c->cpar[i] = M->start[vr_offset(K_CALCULATED) + i];
    for (i = 0; i < M->n_states; i++) {
        c->x[i] = c->x_start[i] = M->start[vr_offset(K_STATE) + i];
        c->dx[i] = M->start[vr_offset(K_DERIVATIVE) + i];
    }
    for (i = 0; i < M->n_inputs_all; i++)
        c->u[i] = i < M->n_inputs ? M->start[vr_offset(K_INPUT) + i] : M->start_all[n_extra_p + i - M->n_inputs];
    for (i = 0; i < M->n_algebraics_all; i++) c->alg[i] = i < M->n_algebraics ? M->start[vr_offset(K_ALGEBRAIC) + i] : 0.0;
    for (i = 0; i < M->n_discrete; i++) c->d[i] = M->discrete_start[i];
    for (i = 0; i < M->n_loop_unknowns; i++) c->loop_guess[i] = M->loop_start[i];
    c->shell[SHELL_FIXED_STEP] = 0.0;
    c->time = 0.0;
    c->tolerance = M->default_tolerance;
    c->step_size = 0.0;
    c->t_next = INFINITY;
    c->initialized_values = 0;
    c->inputs_changed = 0;
    c->method = METHOD_DORMAND_PRINCE;
    c->stiff_suspect = c->nonstiff_run = 0;
    invalidate(c);
    c->state = S_INSTANTIATED;
}

/* The first inconsistency of the model descriptor, or NULL. */
static const char *descriptor_error(void) {
    static const struct {
        const ip3d_function *f;
        const char *name;
    } functions[] = {{&ip3d_model.initial, "initial"}, {&ip3d_model.ode, "ode"}, {&ip3d_model.outputs, "outputs"},
                     {&ip3d_model.jacobian, "jacobian"}, {&ip3d_model.indicators, "indicators"},
                     {&ip3d_model.event_update, "event_update"}};
    static char message[200];
    int i, t;
    if (M->n_parameters < 0 || M->n_calculated < 0 || M->n_states < 0 || M->n_inputs < 0 || M->n_algebraics < 0 ||
        M->n_event_indicators < 0 || M->n_integers < 0 || M->n_booleans < 0)
        return "a negative count";
    if (M->n_parameters_all < M->n_parameters) return "n_parameters_all < n_parameters";
    if (M->n_inputs_all < M->n_inputs) return "n_inputs_all < n_inputs";
    if (M->n_algebraics_all < M->n_algebraics) return "n_algebraics_all < n_algebraics";
    if (M->n_discrete_reals < 0 || M->n_discrete < M->n_discrete_reals) return "n_discrete < n_discrete_reals";
    if (M->start == NULL || M->names == NULL || M->minimum == NULL || M->maximum == NULL) return "start, names, minimum or maximum is NULL";
    if (M->n_states > 0 && M->state_start_exact == NULL) return "state_start_exact is NULL";
    if (M->state_nominal)
        for (int i = 0; i < M->n_states; i++)
            if (!(isfinite(M->state_nominal[i]) && M->state_nominal[i] > 0)) return "a state_nominal is not finite and > 0";
    if (M->n_parameters_all + M->n_inputs_all > M->n_parameters + M->n_inputs && M->start_all == NULL) return "start_all is NULL";
    if (M->n_discrete > 0 && M->discrete_start == NULL) return "discrete_start is NULL";
    if ((M->n_integers > 0 && M->integers == NULL) || (M->n_booleans > 0 && M->booleans == NULL)) return "integers or booleans is NULL";
    if (!(M->default_tolerance > 0 && M->default_tolerance < 1)) return "default_tolerance is not in (0, 1)";
    if (M->jacobian_nnz < 0 || M->jacobian_nnz > (M->n_states + M->n_algebraics) * (M->n_states + M->n_inputs) ||
        (M->jacobian_nnz > 0 && (M->jacobian_rows == NULL || M->jacobian_cols == NULL)))
        return "jacobian_nnz is out of range or its pattern is NULL";
    if (M->n_asserts < 0 || (M->n_asserts > 0 && (M->assert_messages == NULL || M->assert_warning == NULL ||
                                                   M->asserts.eval == NULL || M->asserts.work == NULL)))
        return "n_asserts is negative or the asserts are NULL";
    if (M->n_init_checks < 0 || (M->n_init_checks > 0 && (M->init_check_messages == NULL || M->init_checks.eval == NULL ||
                                                           M->init_checks.work == NULL)))
        return "n_init_checks is negative or the initial conditions' checks are NULL";
    if (M->n_init_unknowns < 0 || M->n_init_unknowns > M->n_states ||
        (M->n_init_unknowns > 0 && (M->init_unknown_states == NULL || M->init_residual.eval == NULL || M->init_residual.work == NULL)))
        return "n_init_unknowns is out of range or the initialization system is NULL";
    for (i = 0; i < M->n_init_unknowns; i++)
        if (M->init_unknown_states[i] < 0 || M->init_unknown_states[i] >= M->n_states) return "an unknown of the initialization system is not a state";
    if (M->n_loop_unknowns < 0 || (M->n_loop_unknowns > 0 && (M->loop_start == NULL || M->loop_values.eval == NULL ||
                                                              M->loop_values.work == NULL)))
        return "n_loop_unknowns is negative or loop_start or loop_values is NULL";
    if (M->n_init_parameters < 0 || (M->n_init_parameters > 0 && (M->init_unknown_parameters == NULL || M->init_residual.eval == NULL)))
        return "n_init_parameters is negative or the initialization system is NULL";
    for (i = 0; i < M->n_init_parameters; i++)
        if (M->init_unknown_parameters[i] < 0 || M->init_unknown_parameters[i] >= M->n_parameters)
            return "a parameter of the initialization system is not a Real parameter";
    for (i = 0; i < M->jacobian_nnz; i++)
        if (M->jacobian_rows[i] < 0 || M->jacobian_rows[i] >= M->n_states + M->n_algebraics ||
            M->jacobian_cols[i] < 0 || M->jacobian_cols[i] >= M->n_states + M->n_inputs)
            return "a nonzero of the Jacobian's pattern is outside the matrix";
    for (i = 0; i < (int)(sizeof functions / sizeof functions[0]); i++)
        if (functions[i].f->eval == NULL || functions[i].f->work == NULL) {
            snprintf(message, sizeof message, "function %s is NULL", functions[i].name);
            return message;
        }
    for (t = 0; t < 2; t++) {
        const ip3d_discrete_ref *table = t ? M->booleans : M->integers;
        for (i = 0; i < (t ? M->n_booleans : M->n_integers); i++) {
            const ip3d_discrete_ref *r = &table[i];
            int lo, hi; /* the index range of the non-Real part of its area */
            switch (r->area) {
            case IP3D_IN_P: lo = M->n_parameters; hi = M->n_parameters_all; break;
            case IP3D_IN_U: lo = M->n_inputs; hi = M->n_inputs_all; break;
            case IP3D_IN_ALG: lo = M->n_algebraics; hi = M->n_algebraics_all; break;
            case IP3D_IN_D: lo = M->n_discrete_reals; hi = M->n_discrete; break;
            default: lo = 0; hi = -1;
            }
            if (r->name == NULL || r->index < lo || r->index >= hi) {
                snprintf(message, sizeof message, "%s value reference %d (%s): area %d, index %d out of its range [%d, %d)",
                         t ? "Boolean" : "Integer", i, r->name ? r->name : "no name", (int)r->area, r->index, lo, hi);
                return message;
            }
        }
    }
    return NULL;
}

static void grow(work_size *total, const ip3d_function *f) {
    ip3d_int a = 0, r = 0, iw = 0, w = 0;
    f->work(&a, &r, &iw, &w);
    if (a > total->n_arg) total->n_arg = a;
    if (r > total->n_res) total->n_res = r;
    if (iw > total->n_iw) total->n_iw = iw;
    if (w > total->n_w) total->n_w = w;
}

static size_t snapshot_size(void) { return sizeof(snapshot_head) + sizeof(double) * (size_t)n_values(); }

/* ---- the live instances ----
 * fmi2FreeInstance frees only an instance of this list: a second call for the same pointer,
 * or a pointer that was never an instance, is said on stderr and ignored (the standard leaves
 * it undefined; a double free would abort the whole importer). The list is guarded by a
 * spin lock (instances may be made and freed in threads of their own). */
static instance *live_instances;
static volatile char live_lock;

static void lock_live(void) {
    while (__atomic_test_and_set(&live_lock, __ATOMIC_ACQUIRE)) { /* held for a few pointer moves only */ }
}

static void unlock_live(void) { __atomic_clear(&live_lock, __ATOMIC_RELEASE); }

static void register_live(instance *c) {
    lock_live();
    c->next_live = live_instances;
    live_instances = c;
    unlock_live();
}

/* Take c out of the registry: 1 if it was there (a live instance), else 0. */
static int unregister_live(const instance *c) {
    instance **p;
    int found = 0;
    lock_live();
    for (p = &live_instances; *p != NULL; p = &(*p)->next_live) {
        if (*p == c) {
            *p = c->next_live;
            found = 1;
            break;
        }
    }
    unlock_live();
    return found;
}

static void free_instance(instance *c) {
    int i;
    if (c == NULL) return;
    release(c, c->values);
    release(c, c->jacobian);
    release(c, c->jacobian_nz);
    release(c, c->assert_values);
    release(c, c->assert_warned);
    release(c, c->z);
    release(c, c->d_new);
    release(c, c->x_new);
    release(c, c->sign_a);
    release(c, c->sign_b);
    release(c, c->xtmp);
    release(c, c->xhi);
    release(c, c->loop_new);
    for (i = 0; i < DP_STAGES; i++) release(c, c->integrator.k[i]);
    release(c, c->integrator.x_trial);
    release(c, c->rosenbrock.f0);
    release(c, c->rosenbrock.dfdx);
    release(c, c->rosenbrock.dfdt);
    release(c, c->rosenbrock.lu);
    release(c, c->rosenbrock.pivot);
    for (i = 0; i < ROS_STAGES; i++) release(c, c->rosenbrock.u[i]);
    release(c, c->rosenbrock.y);
    release(c, c->rosenbrock.r);
    release(c, c->rollback);
    release(c, (void *)c->arg);
    release(c, c->res);
    release(c, c->iw);
    release(c, c->w);
    release(c, (void *)c->instance_name);
    release(c, c);
}

/* Points the named vectors into the value block. */
static void place_vectors(instance *c) {
    double *v = c->values;
    c->p = v;
    c->cpar = c->p + M->n_parameters_all;
    c->x = c->cpar + M->n_calculated;
    c->dx = c->x + M->n_states;
    c->u = c->dx + M->n_states;
    c->alg = c->u + M->n_inputs_all;
    c->d = c->alg + M->n_algebraics_all;
    c->shell = c->d + M->n_discrete;
    c->x_start = c->shell + N_SHELL_REALS;
    c->loop_guess = c->x_start + M->n_states;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    instance probe, *c;
    work_size ws = {0, 0, 0, 0};
    int i, n_x = M->n_states, ok;
    const char *inconsistent;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
    memset(&probe, 0, sizeof probe);
    probe.callbacks = *functions;
    probe.instance_name = instanceName ? instanceName : "?";
    probe.logging_on = fmi2True;
    if (instanceName == NULL || instanceName[0] == '\0') {
        fail(&probe, "fmi2Instantiate: instanceName is missing");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, M->guid) != 0) {
        fail(&probe, "fmi2Instantiate: GUID %s does not match this FMU's %s", fmuGUID ? fmuGUID : "(NULL)", M->guid);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        fail(&probe, "fmi2Instantiate: unknown fmuType %d", (int)fmuType);
        return NULL;
    }
    inconsistent = descriptor_error();
    if (inconsistent != NULL) {
        fail(&probe, "fmi2Instantiate: the model descriptor of %s (model.c) is inconsistent: %s", M->model_name, inconsistent);
        return NULL;
    }
    c = (instance *)allocate(&probe, 1, sizeof(instance));
    if (c == NULL) return NULL;
    memset(c, 0, sizeof *c);
    c->callbacks = *functions;
    c->type = fmuType;
    c->logging_on = loggingOn;
    c->instance_name = (fmi2String)allocate(c, strlen(instanceName) + 1, 1);
    if (c->instance_name) strcpy((char *)c->instance_name, instanceName);
    grow(&ws, &M->initial);
    grow(&ws, &M->ode);
    grow(&ws, &M->outputs);
    grow(&ws, &M->jacobian);
    grow(&ws, &M->indicators);
    grow(&ws, &M->event_update);
    if (M->init_residual.work != NULL) grow(&ws, &M->init_residual);
    if (M->asserts.work != NULL) grow(&ws, &M->asserts);
    if (M->init_checks.work != NULL) grow(&ws, &M->init_checks);
    if (M->loop_values.work != NULL) grow(&ws, &M->loop_values);
    if (ws.n_arg < 7) ws.n_arg = 7; /* eval_model fills up to seven */
    if (ws.n_res < 3) ws.n_res = 3;
    c->values = (double *)allocate(c, (size_t)n_values(), sizeof(double));
    c->jacobian = (double *)allocate(c, (size_t)((n_x + M->n_algebraics) * (n_x + M->n_inputs)), sizeof(double));
    c->jacobian_nz = (double *)allocate(c, (size_t)(M->jacobian_nnz > 0 ? M->jacobian_nnz : 1), sizeof(double));
    c->assert_values = (double *)allocate(c, (size_t)(M->n_asserts > 0 ? M->n_asserts : 1), sizeof(double));
    c->assert_warned = (unsigned char *)allocate(c, (size_t)(M->n_asserts > 0 ? M->n_asserts : 1), 1);
    c->z = (double *)allocate(c, (size_t)M->n_event_indicators, sizeof(double));
    c->d_new = (double *)allocate(c, (size_t)M->n_discrete, sizeof(double));
    c->x_new = (double *)allocate(c, (size_t)n_x, sizeof(double));
    c->sign_a = (unsigned char *)allocate(c, (size_t)M->n_event_indicators, 1);
    c->sign_b = (unsigned char *)allocate(c, (size_t)M->n_event_indicators, 1);
    c->xtmp = (double *)allocate(c, (size_t)n_x, sizeof(double));
    c->xhi = (double *)allocate(c, (size_t)n_x, sizeof(double));
    c->loop_new = (double *)allocate(c, (size_t)(M->n_loop_unknowns > 0 ? M->n_loop_unknowns : 1), sizeof(double));
    c->rollback = (unsigned char *)allocate(c, snapshot_size(), 1);
    ok = c->instance_name && c->values && c->jacobian && c->jacobian_nz && c->assert_values && c->assert_warned && c->z && c->d_new && c->x_new && c->sign_a && c->sign_b &&
         c->xtmp && c->xhi && c->loop_new && c->rollback;
    for (i = 0; i < DP_STAGES; i++) {
        c->integrator.k[i] = (double *)allocate(c, (size_t)n_x, sizeof(double));
        ok = ok && c->integrator.k[i];
    }
    c->integrator.x_trial = (double *)allocate(c, (size_t)n_x, sizeof(double));
    ok = ok && c->integrator.x_trial;
    c->integrator.n = n_x;
    c->integrator.rhs = ode_rhs;
    c->integrator.context = c;
    c->integrator.nominal = M->state_nominal;
    {
        ip3d_rosenbrock *r = &c->rosenbrock;
        size_t nn = (size_t)(n_x > 0 ? n_x : 1);
        r->f0 = (double *)allocate(c, nn, sizeof(double));
        r->dfdx = (double *)allocate(c, nn * nn, sizeof(double));
        r->dfdt = (double *)allocate(c, nn, sizeof(double));
        r->lu = (double *)allocate(c, nn * nn, sizeof(double));
        r->pivot = (int *)allocate(c, nn, sizeof(int));
        r->y = (double *)allocate(c, nn, sizeof(double));
        r->r = (double *)allocate(c, nn, sizeof(double));
        ok = ok && r->f0 && r->dfdx && r->dfdt && r->lu && r->pivot && r->y && r->r;
        for (i = 0; i < ROS_STAGES; i++) {
            r->u[i] = (double *)allocate(c, nn, sizeof(double));
            ok = ok && r->u[i];
        }
        r->n = n_x;
        r->rhs = ode_rhs;
        r->jac = ode_jacobian;
        r->context = c;
        r->nominal = M->state_nominal;
    }
    c->arg = (const double **)allocate(c, (size_t)ws.n_arg, sizeof(double *));
    c->res = (double **)allocate(c, (size_t)ws.n_res, sizeof(double *));
    c->iw = (ip3d_int *)allocate(c, (size_t)ws.n_iw, sizeof(ip3d_int));
    c->w = (double *)allocate(c, (size_t)ws.n_w, sizeof(double));
    if (!ok || !c->arg || !c->res || !c->iw || !c->w) {
        fail(&probe, "fmi2Instantiate: out of memory");
        free_instance(c);
        return NULL;
    }
    place_vectors(c);
    reset_values(c);
    register_live(c);
    log_message(c, fmi2OK, "logEvents", "instantiated %s as %s", M->model_name,
                fmuType == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    if (comp == NULL) return;
    if (!unregister_live((instance *)comp)) { /* no instance of ours to log through: stderr */
        fprintf(stderr, "%s FMU: fmi2FreeInstance(%p): not a live instance (freed already, or never made by "
                        "fmi2Instantiate): ignored\n", M->model_name, comp);
        return;
    }
    free_instance((instance *)comp);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    instance *c = (instance *)comp;
    size_t i;
    static const char *known[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
    if (refused(c, F_SET_DEBUG_LOGGING)) return fmi2Error;
    if (null_array(c, F_SET_DEBUG_LOGGING, nCategories, categories, "categories")) return fmi2Error;
    for (i = 0; i < nCategories; i++) {
        size_t j, found = 0;
        for (j = 0; j < sizeof known / sizeof known[0]; j++)
            if (categories[i] && strcmp(categories[i], known[j]) == 0) found = 1;
        if (!found) return fail(c, "fmi2SetDebugLogging: unknown log category %s", categories[i] ? categories[i] : "(NULL)");
    }
    c->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    instance *c = (instance *)comp;
    if (refused(c, F_SETUP_EXPERIMENT)) return fmi2Error;
    if (!isfinite(startTime)) return fail(c, "fmi2SetupExperiment: startTime is not finite");
    if (toleranceDefined && !(tolerance > 0 && tolerance < 1))
        return fail(c, "fmi2SetupExperiment: tolerance %g is not in (0, 1)", tolerance);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(c, "fmi2SetupExperiment: stopTime %g is before startTime %g", stopTime, startTime);
    c->time = startTime;
    c->tolerance = toleranceDefined ? tolerance : M->default_tolerance;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (refused(c, F_ENTER_INITIALIZATION)) return fmi2Error;
    c->state = S_INIT;
    c->initialized_values = 0;
    invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    instance *c = (instance *)comp;
    int n_checked = (int)(c ? c->shell - c->values : 0); /* every model value */
    if (refused(c, F_EXIT_INITIALIZATION)) return fmi2Error;
    if (update(c, F_EXIT_INITIALIZATION) != fmi2OK) {
        c->state = S_ERROR;
        return fmi2Error;
    }
    if (!all_finite(c->values, n_checked)) {
        c->state = S_ERROR;
        return fail(c, "fmi2ExitInitializationMode: the initial values are not finite (check the parameters)");
    }
    if (c->type == fmi2CoSimulation && event_iteration(c, F_EXIT_INITIALIZATION, 0) != fmi2OK) {
        c->state = S_ERROR;
        return fmi2Error;
    }
    c->state = c->type == fmi2CoSimulation ? S_STEP_COMPLETE : S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (refused(c, F_TERMINATE)) return fmi2Error;
    c->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (refused(c, F_RESET)) return fmi2Error;
    reset_values(c);
    return fmi2OK;
}

/* ---- get and set ---- */
/* Whether the initial equations determine p[index] (a parameter with fixed = false). */
static int solved_parameter(int index) {
    int i;
    for (i = 0; i < M->n_init_parameters; i++)
        if (M->init_unknown_parameters[i] == index) return 1;
    return 0;
}

/* The states in which a variable of each kind may be set (FMI 2.0, section 3.2.3; 0:
 * never). A state only when its start is exact, a parameter only when the initial
 * equations do not determine it. */
static const int SETTABLE[N_KINDS] = {
    [K_PARAMETER] = S_BEFORE_INIT, [K_STATE] = S_BEFORE_INIT, [K_INPUT] = S_ANY, [K_SHELL] = S_BEFORE_INIT,
};

/* Whether variable `index` of kind k can be set in the current state (ALLOWED has already
 * admitted the call). */
static int settable(const instance *c, kind k, int index) {
    if (k == N_KINDS || !(c->state & SETTABLE[k])) return 0;
    switch (k) {
    case K_PARAMETER: return !solved_parameter(index);
    case K_STATE: return M->state_start_exact[index];
    default: return 1;
    }
}

/* Checks a value against a min/max pair (NaN: none). */
static fmi2Status check_bounds(instance *c, function_id f, const char *name, double value, double minimum, double maximum) {
    if (!isnan(minimum) && value < minimum)
        return fail(c, "%s: %s = %.17g is below its min %.17g", ALLOWED[f].name, name, value, minimum);
    if (!isnan(maximum) && value > maximum)
        return fail(c, "%s: %s = %.17g is above its max %.17g", ALLOWED[f].name, name, value, maximum);
    return fmi2OK;
}

/* After values were set: what they invalidate (in Initialization Mode the initial values
 * and the initial event iteration, which may depend on inputs too). */
static void values_set(instance *c, int input_set) {
    if (input_set) c->inputs_changed = 1;
    if (c->state == S_INIT) c->initialized_values = 0;
    invalidate(c);
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    instance *c = (instance *)comp;
    size_t i;
    int need_update = 0;
    if (refused(c, F_GET_REAL)) return fmi2Error;
    if (null_array(c, F_GET_REAL, nvr, vr, "vr") || null_array(c, F_GET_REAL, nvr, value, "value")) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        kind k = kind_of(vr[i]);
        if (k == N_KINDS) return fail(c, "fmi2GetReal: unknown value reference %u", vr[i]);
        if (k != K_PARAMETER && k != K_SHELL) need_update = 1;
    }
    if (need_update && update(c, F_GET_REAL) != fmi2OK) return fmi2Error;
    for (i = 0; i < nvr; i++) value[i] = *real_slot(c, vr[i]);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    instance *c = (instance *)comp;
    size_t i;
    int input_set = 0;
    if (refused(c, F_SET_REAL)) return fmi2Error;
    if (null_array(c, F_SET_REAL, nvr, vr, "vr") || null_array(c, F_SET_REAL, nvr, value, "value")) return fmi2Error;
    /* Check everything first so that a rejected call changes nothing. */
    for (i = 0; i < nvr; i++) {
        kind k = kind_of(vr[i]);
        if (k == N_KINDS) return fail(c, "fmi2SetReal: unknown value reference %u", vr[i]);
        if (!isfinite(value[i])) return fail(c, "fmi2SetReal: value %g of %s is not finite", value[i], real_name(vr[i]));
        if (k == K_PARAMETER && solved_parameter((int)vr[i] - vr_offset(K_PARAMETER)))
            return fail(c, "fmi2SetReal: %s is determined by the initial equations (fixed = false): it cannot be set",
                        real_name(vr[i]));
        if (!settable(c, k, (int)vr[i] - vr_offset(k)))
            return fail(c, "fmi2SetReal: %s cannot be set in %s", real_name(vr[i]), state_name(c->state));
        if (k == K_SHELL) {
            if (value[i] < 0)
                return fail(c, "fmi2SetReal: solver.fixed_step must be >= 0 (0 selects the adaptive integrator), got %g", value[i]);
        } else if (check_bounds(c, F_SET_REAL, real_name(vr[i]), value[i], M->minimum[vr[i]], M->maximum[vr[i]]) != fmi2OK) {
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        kind k = kind_of(vr[i]);
        *real_slot(c, vr[i]) = value[i];
        if (k == K_STATE) c->x_start[(int)vr[i] - vr_offset(K_STATE)] = value[i];
        if (k == K_INPUT) input_set = 1;
    }
    if (nvr > 0) values_set(c, input_set);
    return fmi2OK;
}

/* ---- Integer and Boolean variables (both int in FMI 2.0, doubles in the storage) ---- */
typedef enum { T_INTEGER, T_BOOLEAN } discrete_type;

static const ip3d_discrete_ref *discrete_ref(discrete_type type, fmi2ValueReference vr) {
    if (type == T_INTEGER) return vr < (fmi2ValueReference)M->n_integers ? &M->integers[vr] : NULL;
    return vr < (fmi2ValueReference)M->n_booleans ? &M->booleans[vr] : NULL;
}

static double *discrete_slot(instance *c, const ip3d_discrete_ref *r) {
    switch (r->area) {
    case IP3D_IN_P: return c->p + r->index;
    case IP3D_IN_U: return c->u + r->index;
    case IP3D_IN_ALG: return c->alg + r->index;
    default: return c->d + r->index;
    }
}

static kind area_kind(ip3d_area area) {
    switch (area) {
    case IP3D_IN_P: return K_PARAMETER;
    case IP3D_IN_U: return K_INPUT;
    case IP3D_IN_ALG: return K_ALGEBRAIC;
    default: return K_DISCRETE;
    }
}

/* The table entry of an Integer/Boolean value reference, or NULL after saying it is unknown. */
static const ip3d_discrete_ref *known_discrete_ref(instance *c, function_id f, discrete_type type, fmi2ValueReference vr) {
    const ip3d_discrete_ref *r = discrete_ref(type, vr);
    if (r == NULL)
        fail(c, "%s: unknown value reference %u (this FMU has %d %s variables)", ALLOWED[f].name, vr,
             type == T_INTEGER ? M->n_integers : M->n_booleans, type == T_INTEGER ? "Integer" : "Boolean");
    return r;
}

static fmi2Status get_discrete(instance *c, function_id f, discrete_type type, const fmi2ValueReference vr[],
                               size_t nvr, int value[]) {
    size_t i;
    int need_update = 0;
    if (refused(c, f)) return fmi2Error;
    if (null_array(c, f, nvr, vr, "vr") || null_array(c, f, nvr, value, "value")) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        const ip3d_discrete_ref *r = known_discrete_ref(c, f, type, vr[i]);
        if (r == NULL) return fmi2Error;
        if (r->area != IP3D_IN_P) need_update = 1;
    }
    if (need_update && update(c, f) != fmi2OK) return fmi2Error;
    for (i = 0; i < nvr; i++) { /* all checked before any is written */
        const ip3d_discrete_ref *r = discrete_ref(type, vr[i]);
        double v = *discrete_slot(c, r);
        if (type == T_INTEGER && !(v == floor(v) && v >= INT_MIN && v <= INT_MAX))
            return fail(c, "%s: %s holds %.17g, not an Integer value", ALLOWED[f].name, r->name, v);
        if (type == T_BOOLEAN && v != 0.0 && v != 1.0)
            return fail(c, "%s: %s holds %.17g, not a Boolean value (0 or 1)", ALLOWED[f].name, r->name, v);
    }
    for (i = 0; i < nvr; i++) value[i] = (int)*discrete_slot(c, discrete_ref(type, vr[i]));
    return fmi2OK;
}

static fmi2Status set_discrete(instance *c, function_id f, discrete_type type, const fmi2ValueReference vr[],
                               size_t nvr, const int value[]) {
    size_t i;
    int input_set = 0;
    if (refused(c, f)) return fmi2Error;
    if (null_array(c, f, nvr, vr, "vr") || null_array(c, f, nvr, value, "value")) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        const ip3d_discrete_ref *r = known_discrete_ref(c, f, type, vr[i]);
        if (r == NULL) return fmi2Error;
        if (r->constant)
            return fail(c, "%s: %s is a structural parameter: its value shaped the model (sizes, ranges, "
                           "branches) when the FMU was built, so it is a constant of the FMU (rebuild with another "
                           "value)", ALLOWED[f].name, r->name);
        if (!settable(c, area_kind(r->area), r->index))
            return fail(c, "%s: %s cannot be set in %s", ALLOWED[f].name, r->name, state_name(c->state));
        if (type == T_BOOLEAN && value[i] != fmi2True && value[i] != fmi2False)
            return fail(c, "%s: value %d of %s is neither fmi2True (1) nor fmi2False (0)", ALLOWED[f].name, value[i], r->name);
        if (type == T_INTEGER && check_bounds(c, f, r->name, (double)value[i], r->minimum, r->maximum) != fmi2OK)
            return fmi2Error;
        if (c->state == S_CONTINUOUS && *discrete_slot(c, r) != (double)value[i])
            return fail(c, "%s: %s can change only in Event Mode (it holds %g; got %d in Continuous-Time Mode)",
                        ALLOWED[f].name, r->name, *discrete_slot(c, r), value[i]);
    }
    for (i = 0; i < nvr; i++) {
        const ip3d_discrete_ref *r = discrete_ref(type, vr[i]);
        *discrete_slot(c, r) = (double)value[i];
        if (r->area == IP3D_IN_U) input_set = 1;
    }
    if (nvr > 0 && c->state != S_CONTINUOUS) values_set(c, input_set);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_discrete((instance *)c, F_GET_INTEGER, T_INTEGER, vr, nvr, value);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return get_discrete((instance *)c, F_GET_BOOLEAN, T_BOOLEAN, vr, nvr, value);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_discrete((instance *)c, F_SET_INTEGER, T_INTEGER, vr, nvr, value);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return set_discrete((instance *)c, F_SET_BOOLEAN, T_BOOLEAN, vr, nvr, value);
}

static fmi2Status no_strings(instance *c, function_id f, size_t nvr, const fmi2ValueReference vr[], const void *value) {
    if (refused(c, f)) return fmi2Error;
    if (null_array(c, f, nvr, vr, "vr") || null_array(c, f, nvr, value, "value")) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, "%s: unknown value reference %u (this FMU has no String variables)", ALLOWED[f].name, vr[0]);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return no_strings((instance *)c, F_GET_STRING, nvr, vr, value);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return no_strings((instance *)c, F_SET_STRING, nvr, vr, value);
}

/* ---- FMU state ---- */
static void take_snapshot(const instance *c, unsigned char *buffer) {
    snapshot_head head;
    memset(&head, 0, sizeof head);
    head.time = c->time;
    head.step_size = c->step_size;
    head.t_next = c->t_next;
    head.tolerance = c->tolerance;
    head.state = (int)c->state;
    head.initialized_values = c->initialized_values;
    head.inputs_changed = c->inputs_changed;
    head.method = c->method;
    head.stiff_suspect = c->stiff_suspect;
    head.nonstiff_run = c->nonstiff_run;
    memcpy(buffer, &head, sizeof head);
    memcpy(buffer + sizeof head, c->values, sizeof(double) * (size_t)n_values());
}

static void restore_snapshot(instance *c, const unsigned char *buffer) {
    snapshot_head head;
    memcpy(&head, buffer, sizeof head);
    c->time = head.time;
    c->step_size = head.step_size;
    c->t_next = head.t_next;
    c->tolerance = head.tolerance;
    c->state = (shell_state)head.state;
    c->initialized_values = head.initialized_values;
    c->inputs_changed = head.inputs_changed;
    c->method = head.method;
    c->stiff_suspect = head.stiff_suspect;
    c->nonstiff_run = head.nonstiff_run;
    memcpy(c->values, buffer + sizeof head, sizeof(double) * (size_t)n_values());
    invalidate(c);
}

/* A saved state: a magic word, then the snapshot. */
#define STATE_MAGIC 0x49503344u /* "IP3D" */
/* The serialized layout's version: a state of another layout is refused. */
#define SERIALIZATION_VERSION 4u /* 4: the Rodas4 switch and the loops' warm start */
typedef struct {
    unsigned magic;
    unsigned char data[1];
} saved_state;

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    instance *c = (instance *)comp;
    saved_state *s;
    if (refused(c, F_GET_FMU_STATE)) return fmi2Error;
    if (FMUstate == NULL) return fail(c, "fmi2GetFMUstate: FMUstate is NULL");
    s = (saved_state *)*FMUstate;
    if (s == NULL) {
        s = (saved_state *)allocate(c, 1, sizeof(saved_state) + snapshot_size());
        if (s == NULL) return fail(c, "fmi2GetFMUstate: out of memory");
        s->magic = STATE_MAGIC;
    } else if (s->magic != STATE_MAGIC) {
        return fail(c, "fmi2GetFMUstate: FMUstate is not a state of this FMU");
    }
    take_snapshot(c, s->data);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    instance *c = (instance *)comp;
    saved_state *s = (saved_state *)FMUstate;
    if (refused(c, F_SET_FMU_STATE)) return fmi2Error;
    if (s == NULL || s->magic != STATE_MAGIC) return fail(c, "fmi2SetFMUstate: FMUstate is NULL or not a state of this FMU");
    restore_snapshot(c, s->data);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    instance *c = (instance *)comp;
    if (refused(c, F_FREE_FMU_STATE)) return fmi2Error;
    if (FMUstate == NULL) return fail(c, "fmi2FreeFMUstate: FMUstate is NULL");
    if (*FMUstate != NULL) {
        ((saved_state *)*FMUstate)->magic = 0;
        release(c, *FMUstate);
    }
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized layout: magic, layout version, the GUID's length and text, then the snapshot. */
#define SERIAL_HEADER_WORDS 3
static size_t serialized_size(void) { return sizeof(unsigned) * SERIAL_HEADER_WORDS + strlen(M->guid) + snapshot_size(); }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    instance *c = (instance *)comp;
    if (refused(c, F_SERIALIZED_SIZE)) return fmi2Error;
    if (FMUstate == NULL || size == NULL) return fail(c, "fmi2SerializedFMUstateSize: NULL argument");
    *size = serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    instance *c = (instance *)comp;
    saved_state *s = (saved_state *)FMUstate;
    unsigned header[SERIAL_HEADER_WORDS];
    if (refused(c, F_SERIALIZE)) return fmi2Error;
    if (s == NULL || s->magic != STATE_MAGIC || serializedState == NULL)
        return fail(c, "fmi2SerializeFMUstate: NULL or foreign argument");
    if (size < serialized_size()) return fail(c, "fmi2SerializeFMUstate: buffer of %zu bytes, %zu needed", size, serialized_size());
    header[0] = STATE_MAGIC;
    header[1] = SERIALIZATION_VERSION;
    header[2] = (unsigned)strlen(M->guid);
    memcpy(serializedState, header, sizeof header);
    memcpy(serializedState + sizeof header, M->guid, header[2]);
    memcpy(serializedState + sizeof header + header[2], s->data, snapshot_size());
    return fmi2OK;
}

/* Whether a deserialized head could have come from take_snapshot. */
static int plausible_head(const snapshot_head *h) {
    return h->state > 0 && !(h->state & ~S_ANY) && !(h->state & (h->state - 1)) && isfinite(h->time) &&
           isfinite(h->step_size) && h->step_size >= 0 && !isnan(h->t_next) && h->tolerance > 0 && h->tolerance < 1 &&
           (h->initialized_values == 0 || h->initialized_values == 1) && (h->inputs_changed == 0 || h->inputs_changed == 1) &&
           (h->method == METHOD_DORMAND_PRINCE || h->method == METHOD_ROSENBROCK) && h->stiff_suspect >= 0 &&
           h->stiff_suspect <= STIFF_SUSPECT_STEPS && h->nonstiff_run >= 0 && h->nonstiff_run <= NONSTIFF_RUN_STEPS;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate) {
    instance *c = (instance *)comp;
    unsigned header[SERIAL_HEADER_WORDS];
    saved_state *s;
    snapshot_head head;
    if (refused(c, F_DESERIALIZE)) return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL) return fail(c, "fmi2DeSerializeFMUstate: NULL argument");
    if (size != serialized_size()) return fail(c, "fmi2DeSerializeFMUstate: %zu bytes, expected %zu", size, serialized_size());
    memcpy(header, serializedState, sizeof header);
    if (header[0] != STATE_MAGIC || header[2] != strlen(M->guid) ||
        memcmp(serializedState + sizeof header, M->guid, header[2]) != 0)
        return fail(c, "fmi2DeSerializeFMUstate: the data is not a state of this FMU (%s)", M->guid);
    if (header[1] != SERIALIZATION_VERSION)
        return fail(c, "fmi2DeSerializeFMUstate: the state was serialized in layout version %u, this FMU reads version %u",
                    header[1], SERIALIZATION_VERSION);
    memcpy(&head, serializedState + sizeof header + header[2], sizeof head);
    if (!plausible_head(&head)) return fail(c, "fmi2DeSerializeFMUstate: corrupt state data");
    s = (saved_state *)allocate(c, 1, sizeof(saved_state) + snapshot_size());
    if (s == NULL) return fail(c, "fmi2DeSerializeFMUstate: out of memory");
    s->magic = STATE_MAGIC;
    memcpy(s->data, serializedState + sizeof header + header[2], snapshot_size());
    *FMUstate = s;
    return fmi2OK;
}

/* ---- directional derivatives (d held) ---- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    instance *c = (instance *)comp;
    const function_id f = F_DIRECTIONAL_DERIVATIVE;
    size_t i, j;
    int rows = M->n_states + M->n_algebraics;
    if (refused(c, f)) return fmi2Error;
    if (null_array(c, f, nUnknown, vUnknown_ref, "vUnknown_ref") || null_array(c, f, nKnown, vKnown_ref, "vKnown_ref") ||
        null_array(c, f, nKnown, dvKnown, "dvKnown") || null_array(c, f, nUnknown, dvUnknown, "dvUnknown"))
        return fmi2Error;
    for (i = 0; i < nUnknown; i++) {
        kind k = kind_of(vUnknown_ref[i]);
        if (k != K_DERIVATIVE && k != K_ALGEBRAIC && k != K_STATE)
            return fail(c, "fmi2GetDirectionalDerivative: unknown %u is not a derivative, a state or a Real output or local variable",
                        vUnknown_ref[i]);
    }
    for (j = 0; j < nKnown; j++) {
        kind k = kind_of(vKnown_ref[j]);
        if (k != K_STATE && k != K_INPUT)
            return fail(c, "fmi2GetDirectionalDerivative: known %u is not a state or a Real input", vKnown_ref[j]);
        if (!isfinite(dvKnown[j])) return fail(c, "fmi2GetDirectionalDerivative: dvKnown[%zu] is not finite", j);
    }
    if (update_jacobian(c, f) != fmi2OK) return fmi2Error;
    for (i = 0; i < nUnknown; i++) {
        kind k = kind_of(vUnknown_ref[i]);
        int row = k == K_DERIVATIVE ? (int)vUnknown_ref[i] - vr_offset(K_DERIVATIVE)
                                    : M->n_states + (int)vUnknown_ref[i] - vr_offset(K_ALGEBRAIC);
        double sum = 0.0;
        if (k == K_STATE) { /* a state output: d x / d x = I, d x / d u = 0 */
            for (j = 0; j < nKnown; j++)
                if (vKnown_ref[j] == vUnknown_ref[i]) sum += dvKnown[j];
            dvUnknown[i] = sum;
            continue;
        }
        for (j = 0; j < nKnown; j++) {
            int col = kind_of(vKnown_ref[j]) == K_STATE ? (int)vKnown_ref[j] - vr_offset(K_STATE)
                                                        : M->n_states + (int)vKnown_ref[j] - vr_offset(K_INPUT);
            sum += c->jacobian[(size_t)col * (size_t)rows + (size_t)row] * dvKnown[j];
        }
        dvUnknown[i] = sum;
    }
    return fmi2OK;
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (refused(c, F_ENTER_EVENT_MODE)) return fmi2Error;
    c->state = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    instance *c = (instance *)comp;
    int d_changed = 0, x_changed = 0;
    if (refused(c, F_NEW_DISCRETE_STATES)) return fmi2Error;
    if (info == NULL) return fail(c, "fmi2NewDiscreteStates: fmi2EventInfo is NULL");
    if (event_pass(c, F_NEW_DISCRETE_STATES, event_time(c, c->time), 0, &d_changed, &x_changed) != fmi2OK) return fmi2Error;
    if (!d_changed && check_next_event(c, F_NEW_DISCRETE_STATES) != fmi2OK) return fmi2Error;
    c->inputs_changed = 0;
    info->newDiscreteStatesNeeded = d_changed ? fmi2True : fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = x_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = isfinite(c->t_next) ? fmi2True : fmi2False;
    info->nextEventTime = isfinite(c->t_next) ? c->t_next : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (refused(c, F_ENTER_CONTINUOUS_TIME_MODE)) return fmi2Error;
    if (check_asserts(c, F_ENTER_CONTINUOUS_TIME_MODE, c->time, c->x) == fmi2Error) return fmi2Error;
    c->state = S_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    instance *c = (instance *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (refused(c, F_COMPLETED_INTEGRATOR_STEP)) return fmi2Error;
    if (enterEventMode == NULL || terminateSimulation == NULL) return fail(c, "fmi2CompletedIntegratorStep: NULL argument");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    if (check_asserts(c, F_COMPLETED_INTEGRATOR_STEP, c->time, c->x) == fmi2Error) return fmi2Error;
    accept_loop_values(c, c->time, c->x);
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    instance *c = (instance *)comp;
    if (refused(c, F_SET_TIME)) return fmi2Error;
    if (!isfinite(time)) return fail(c, "fmi2SetTime: time is not finite");
    c->time = time;
    invalidate(c);
    return fmi2OK;
}

/* The size argument of a vector function against the model's size. */
static int wrong_size(instance *c, function_id f, const char *what, size_t n, int expected, const char *of) {
    if (n != (size_t)expected) {
        fail(c, "%s: %s = %zu, the model has %d %s", ALLOWED[f].name, what, n, expected, of);
        return 1;
    }
    return 0;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    instance *c = (instance *)comp;
    const function_id f = F_SET_CONTINUOUS_STATES;
    if (refused(c, f) || wrong_size(c, f, "nx", nx, M->n_states, "states") || null_array(c, f, nx, x, "x")) return fmi2Error;
    if (!all_finite(x, (int)nx)) return fail(c, "fmi2SetContinuousStates: a state value is not finite");
    memcpy(c->x, x, sizeof(double) * nx);
    invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    instance *c = (instance *)comp;
    const function_id f = F_GET_DERIVATIVES;
    if (refused(c, f) || wrong_size(c, f, "nx", nx, M->n_states, "states") || null_array(c, f, nx, derivatives, "derivatives"))
        return fmi2Error;
    if (update(c, f) != fmi2OK) return fmi2Error;
    if (!all_finite(c->dx, (int)nx)) return fail(c, "fmi2GetDerivatives: derivatives are not finite at t = %g", c->time);
    memcpy(derivatives, c->dx, sizeof(double) * nx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni) {
    instance *c = (instance *)comp;
    const function_id f = F_GET_EVENT_INDICATORS;
    if (refused(c, f) || wrong_size(c, f, "ni", ni, M->n_event_indicators, "event indicators") ||
        null_array(c, f, ni, eventIndicators, "eventIndicators"))
        return fmi2Error;
    if (ensure_initialized(c, f) != fmi2OK || indicator_signs(c, f, c->time, c->x, NULL) != fmi2OK) return fmi2Error;
    memcpy(eventIndicators, c->z, sizeof(double) * ni);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    instance *c = (instance *)comp;
    const function_id f = F_GET_CONTINUOUS_STATES;
    if (refused(c, f) || wrong_size(c, f, "nx", nx, M->n_states, "states") || null_array(c, f, nx, x, "x")) return fmi2Error;
    if (ensure_initialized(c, f) != fmi2OK) return fmi2Error;
    memcpy(x, c->x, sizeof(double) * nx);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    instance *c = (instance *)comp;
    const function_id f = F_GET_NOMINALS;
    size_t i;
    if (refused(c, f) || wrong_size(c, f, "nx", nx, M->n_states, "states") || null_array(c, f, nx, x_nominal, "x_nominal"))
        return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = M->state_nominal ? M->state_nominal[i] : 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation: driving the integrators (integrators.c, rosenbrock.c) through events ---- */
/* The one-step methods a stretch can be integrated with. */
typedef enum { STEP_RK4, STEP_DORMAND_PRINCE, STEP_ROSENBROCK } step_method;

/* A sign change of the indicators over the step (ta, xa) -> (tb, xb): brackets the first
 * crossing by bisection (each trial reached by one step of the same method from ta; for
 * Dormand-Prince k[0] must still be f(ta, xa), for Rosenbrock its f, df/dx and df/dt those
 * of (ta, xa)), leaves x and time at the bracket's right end. */
static fmi2Status locate_state_event(instance *c, step_method method, double ta, const double *xa, double tb,
                                     const double *xb) {
    int n = M->n_states, i;
    double lo = ta, hi = tb, err;
    memcpy(c->xhi, xb, sizeof(double) * (size_t)n);
    for (i = 0; i < MAX_BISECTIONS && hi - lo > EVENT_BRACKET * fmax(1.0, fabs(hi)); i++) {
        double mid = lo + 0.5 * (hi - lo);
        int failed;
        if (!(mid > lo && mid < hi)) break;
        failed = method == STEP_DORMAND_PRINCE ? ip3d_dp_step(&c->integrator, c->tolerance, ta, xa, mid - ta, c->xtmp, &err)
                 : method == STEP_ROSENBROCK   ? ip3d_ros_step(&c->rosenbrock, c->tolerance, ta, xa, mid - ta, c->xtmp, &err)
                                               : ip3d_rk4_step(&c->integrator, ta, xa, mid - ta, c->xtmp);
        if (failed) return fail(c, "fmi2DoStep: derivative evaluation failed at t = %.17g", mid);
        if (indicator_signs(c, F_DO_STEP, mid, c->xtmp, c->sign_b) != fmi2OK) return fmi2Error;
        if (memcmp(c->sign_a, c->sign_b, (size_t)M->n_event_indicators) != 0) {
            hi = mid;
            memcpy(c->xhi, c->xtmp, sizeof(double) * (size_t)n);
        } else {
            lo = mid;
        }
    }
    memcpy(c->x, c->xhi, sizeof(double) * (size_t)n);
    c->time = hi;
    c->step_size = 0.0; /* restart after the event */
    return fmi2OK;
}

/* Whether the indicators' signs at (tb, xb) differ from sign_a (then sign_b holds them). */
static fmi2Status signs_changed(instance *c, double tb, const double *xb, int *changed) {
    *changed = 0;
    if (M->n_event_indicators == 0) return fmi2OK;
    if (indicator_signs(c, F_DO_STEP, tb, xb, c->sign_b) != fmi2OK) return fmi2Error;
    *changed = memcmp(c->sign_a, c->sign_b, (size_t)M->n_event_indicators) != 0;
    return fmi2OK;
}

/* Dormand-Prince's stiffness detection after an accepted step (h |lambda| from
 * ip3d_dp_stiffness): 1 when the model is stiff from here on. */
/* The end of a trial step from (ta, x) to (tb, c->xtmp) by `method`: a state event in it is
 * located (*state_event = 1, the caller returns the status); else its asserts are checked and
 * it is accepted (x, the loops' warm start and the indicators' signs move to tb). */
static fmi2Status finish_trial_step(instance *c, int method, double ta, double *x, double tb, int *state_event) {
    int changed;
    if (signs_changed(c, tb, c->xtmp, &changed) != fmi2OK) return fmi2Error;
    if (changed) {
        *state_event = 1;
        return locate_state_event(c, method, ta, x, tb, c->xtmp);
    }
    if (check_asserts(c, F_DO_STEP, tb, c->xtmp) == fmi2Error) return fmi2Error;
    accept_loop_values(c, tb, c->xtmp);
    memcpy(x, c->xtmp, sizeof(double) * (size_t)M->n_states);
    memcpy(c->sign_a, c->sign_b, (size_t)M->n_event_indicators);
    return fmi2OK;
}

static int stiffness_detected(instance *c, double h_lambda) {
    if (h_lambda > STIFF_H_LAMBDA) {
        c->nonstiff_run = 0;
        return ++c->stiff_suspect >= STIFF_SUSPECT_STEPS;
    }
    if (c->stiff_suspect > 0 && ++c->nonstiff_run >= NONSTIFF_RUN_STEPS) c->stiff_suspect = c->nonstiff_run = 0;
    return 0;
}

/* Dormand-Prince gave up on a stiff stretch: fmi2DoStep starts the step again with Rodas4. */
#define GAVE_UP fmi2Discard

static fmi2Status integrate_rosenbrock(instance *c, double t_stop, int *state_event);

/* Dormand-Prince from the current time to t_stop, or to the first state event; Rodas4 from
 * where it detects stiffness on. */
static fmi2Status integrate_adaptive(instance *c, double t_stop, int *state_event) {
    int n = M->n_states, steps = 0;
    double *x = c->x, t = c->time, h = c->step_size, err;
    if (eval_ode(c, t, x, c->integrator.k[0])) return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", t);
    if (!all_finite(c->integrator.k[0], n)) return fail(c, "fmi2DoStep: derivatives are not finite at t = %g", t);
    if (!(h > 0)) h = ip3d_dp_starting_step(&c->integrator, c->tolerance, t, x, t_stop - t);
    while (t < t_stop) {
        double h_try = h;
        int last = 0;
        if (t + h_try >= t_stop - STOP_SNAP_RELATIVE * fabs(t_stop)) {
            h_try = t_stop - t;
            last = 1;
        }
        if (ip3d_dp_step(&c->integrator, c->tolerance, t, x, h_try, c->xtmp, &err))
            return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", t);
        if (err <= 1.0) {
            double tb = last ? t_stop : t + h_try;
            double h_lambda = ip3d_dp_stiffness(&c->integrator, x, h_try, c->xtmp); /* before x moves */
            fmi2Status status = finish_trial_step(c, STEP_DORMAND_PRINCE, t, x, tb, state_event);
            int stiff;
            if (status != fmi2OK || *state_event) return status;
            stiff = stiffness_detected(c, h_lambda);
            ip3d_dp_accept(&c->integrator);
            t = tb;
            h = ip3d_dp_next_step(h, h_try, err, last);
            if (stiff) {
                c->method = METHOD_ROSENBROCK;
                log_message(c, fmi2OK, "logEvents", "fmi2DoStep: stiffness detected at t = %.17g (%d Dormand-Prince "
                            "steps at the border of its stability region): Rodas4 from here on", t, STIFF_SUSPECT_STEPS);
                c->time = t;
                c->step_size = h;
                return t < t_stop ? integrate_rosenbrock(c, t_stop, state_event) : (c->time = t_stop, fmi2OK);
            }
        } else {
            h = ip3d_dp_next_step(h, h_try, err, last);
        }
        if (h < STEP_MIN_RELATIVE * fmax(1.0, fabs(t))) {
            log_message(c, fmi2OK, "logEvents", "fmi2DoStep: Dormand-Prince's step size %g too small at t = %.17g "
                        "(tolerance %g): the step again with Rodas4", h, t, c->tolerance);
            return GAVE_UP;
        }
        if (++steps > MAX_STEPS_PER_DOSTEP) {
            log_message(c, fmi2OK, "logEvents", "fmi2DoStep: more than %d Dormand-Prince steps in one communication "
                        "step at t = %g: the step again with Rodas4", MAX_STEPS_PER_DOSTEP, t);
            return GAVE_UP;
        }
    }
    c->step_size = h;
    c->time = t_stop;
    return fmi2OK;
}

/* Rodas4 from the current time to t_stop, or to the first state event. */
static fmi2Status integrate_rosenbrock(instance *c, double t_stop, int *state_event) {
    ip3d_rosenbrock *r = &c->rosenbrock;
    int n = M->n_states, steps = 0, prepared = 0;
    double *x = c->x, t = c->time, h = c->step_size, err;
    if (eval_ode(c, t, x, r->f0)) return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", t);
    if (!all_finite(r->f0, n)) return fail(c, "fmi2DoStep: derivatives are not finite at t = %g", t);
    if (!(h > 0)) { /* Hairer's estimate, which its fast decaying modes make tiny, at least ROS_START_FRACTION of the stretch */
        memcpy(c->integrator.k[0], r->f0, sizeof(double) * (size_t)n);
        h = fmax(ip3d_dp_starting_step(&c->integrator, c->tolerance, t, x, t_stop - t), ROS_START_FRACTION * (t_stop - t));
    }
    while (t < t_stop) {
        double h_try = h;
        int last = 0;
        if (t + h_try >= t_stop - STOP_SNAP_RELATIVE * fabs(t_stop)) {
            h_try = t_stop - t;
            last = 1;
        }
        if (!prepared) {
            if (ip3d_ros_prepare(r, t, x, h_try)) return fail(c, "fmi2DoStep: evaluation of the Jacobian failed at t = %g", t);
            prepared = 1;
        }
        if (ip3d_ros_step(r, c->tolerance, t, x, h_try, c->xtmp, &err))
            return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", t);
        if (err <= 1.0) {
            double tb = last ? t_stop : t + h_try;
            fmi2Status status = finish_trial_step(c, STEP_ROSENBROCK, t, x, tb, state_event);
            if (status != fmi2OK || *state_event) return status;
            t = tb;
            if (eval_ode(c, t, x, r->f0)) return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", t);
            prepared = 0;
        }
        h = ip3d_ros_next_step(h, h_try, err, last);
        if (err > 1.0 && h < STEP_MIN_RELATIVE * fmax(1.0, fabs(t)))
            return fail(c, "fmi2DoStep: step size %g too small at t = %.17g (tolerance %g, Rodas4)", h, t, c->tolerance);
        if (++steps > MAX_STEPS_PER_DOSTEP)
            return fail(c, "fmi2DoStep: more than %d steps in one communication step at t = %g (Rodas4)",
                        MAX_STEPS_PER_DOSTEP, t);
    }
    c->step_size = h;
    c->time = t_stop;
    return fmi2OK;
}

/* Runge-Kutta 4 from the current time to t_stop in equal steps, or to the first state event. */
static fmi2Status integrate_fixed(instance *c, double t_stop, double step, int *state_event) {
    fmi2Status status;
    double *x = c->x, t0 = c->time, h;
    long long k, count = ip3d_rk4_step_count(t_stop - t0, step); /* at most about FIXED_STEP_MAX_COUNT (fmi2DoStep) */
    h = (t_stop - t0) / (double)count;
    for (k = 0; k < count; k++) {
        double ta = t0 + (double)k * h, tb = k + 1 == count ? t_stop : t0 + (double)(k + 1) * h;
        if (ip3d_rk4_step(&c->integrator, ta, x, h, c->xtmp)) return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", ta);
        status = finish_trial_step(c, STEP_RK4, ta, x, tb, state_event);
        if (status != fmi2OK || *state_event) return status;
    }
    c->time = t_stop;
    return fmi2OK;
}

/* From the current time to t_stop (no time event before it), stopping early at a state
 * event (*state_event = 1). */
static fmi2Status integrate(instance *c, double t_stop, int *state_event) {
    double fixed_step = c->shell[SHELL_FIXED_STEP];
    *state_event = 0;
    if (!(c->time < t_stop)) return fmi2OK;
    if (M->n_event_indicators > 0 && indicator_signs(c, F_DO_STEP, c->time, c->x, c->sign_a) != fmi2OK) return fmi2Error;
    if (M->n_states == 0 && M->n_event_indicators == 0) {
        /* no step to take: t_stop is the accepted point (its asserts, the loops' warm start) */
        if (check_asserts(c, F_DO_STEP, t_stop, c->x) == fmi2Error) return fmi2Error;
        c->time = t_stop;
        invalidate(c);
        accept_loop_values(c, t_stop, c->x);
        return fmi2OK;
    }
    if (fixed_step > 0) return integrate_fixed(c, t_stop, fixed_step, state_event);
    return c->method == METHOD_ROSENBROCK ? integrate_rosenbrock(c, t_stop, state_event)
                                          : integrate_adaptive(c, t_stop, state_event);
}

/* One communication step with its events, from the current time to t_end. */
static fmi2Status advance(instance *c, double t_end) {
    int events = 0, state_event;
    if ((c->inputs_changed || time_event_due(c, c->time)) && event_iteration(c, F_DO_STEP, 0) != fmi2OK) return fmi2Error;
    while (c->time < t_end) {
        /* a time event within the window of t_end is taken at t_end */
        double t_stop = c->t_next < t_end - time_window(t_end) ? c->t_next : t_end;
        fmi2Status status = integrate(c, t_stop, &state_event);
        if (status != fmi2OK) return status;
        if (state_event || time_event_due(c, c->time)) {
            if (++events > MAX_EVENTS_PER_DOSTEP)
                return fail(c, "fmi2DoStep: more than %d events in one communication step at t = %.17g (chattering?)",
                            MAX_EVENTS_PER_DOSTEP, c->time);
            if (event_iteration(c, F_DO_STEP, 0) != fmi2OK) return fmi2Error;
            if (check_asserts(c, F_DO_STEP, c->time, c->x) == fmi2Error) return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    instance *c = (instance *)comp;
    double t_end, fixed_step;
    fmi2Status status;
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (refused(c, F_DO_STEP)) return fmi2Error;
    if (!(communicationStepSize > 0) || !isfinite(communicationStepSize))
        return fail(c, "fmi2DoStep: communicationStepSize must be > 0, got %g", communicationStepSize);
    if (!isfinite(currentCommunicationPoint) ||
        fabs(currentCommunicationPoint - c->time) > COMMUNICATION_POINT_TOLERANCE * fmax(1.0, fabs(c->time)))
        return fail(c, "fmi2DoStep: currentCommunicationPoint %.17g differs from the FMU's time %.17g",
                    currentCommunicationPoint, c->time);
    t_end = currentCommunicationPoint + communicationStepSize;
    fixed_step = c->shell[SHELL_FIXED_STEP];
    if (fixed_step > 0 && fixed_step < FIXED_STEP_MIN_RELATIVE * fmax(1.0, fabs(t_end)))
        return fail(c, "fmi2DoStep: solver.fixed_step = %g s is below the smallest fixed step %g s "
                       "(%g * max(1, |t|)) at t = %.17g", fixed_step, FIXED_STEP_MIN_RELATIVE * fmax(1.0, fabs(t_end)),
                    FIXED_STEP_MIN_RELATIVE, t_end);
    if (fixed_step > 0 && !(communicationStepSize / fixed_step <= FIXED_STEP_MAX_COUNT))
        return fail(c, "fmi2DoStep: solver.fixed_step = %g s would take %.3g steps for the communication step %g s "
                       "(at most %.0f per fmi2DoStep)", fixed_step, communicationStepSize / fixed_step,
                    communicationStepSize, FIXED_STEP_MAX_COUNT);
    c->time = currentCommunicationPoint;
    take_snapshot(c, c->rollback);
    status = advance(c, t_end);
    if (status == GAVE_UP) { /* Dormand-Prince could not go on: the whole step again with Rodas4 */
        restore_snapshot(c, c->rollback);
        c->method = METHOD_ROSENBROCK;
        c->step_size = 0.0;
        status = advance(c, t_end);
        if (status == GAVE_UP) status = fmi2Error; /* not returned by Rodas4: a safeguard */
    }
    invalidate(c);
    if (status == fmi2OK && !(all_finite(c->x, M->n_states) && all_finite(c->d, M->n_discrete))) {
        fail(c, "fmi2DoStep: the states became non-finite in [%g, %g]", currentCommunicationPoint, t_end);
        status = fmi2Error;
    }
    if (status != fmi2OK) {
        /* Keep the last good state so the caller can still read it. */
        restore_snapshot(c, c->rollback);
        c->state = S_ERROR;
        return fmi2Error;
    }
    c->time = t_end;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (refused(c, F_CANCEL_STEP)) return fmi2Error;
    return fail(c, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending in this FMU");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    instance *c = (instance *)comp;
    (void)vr; (void)order; (void)value;
    if (refused(c, F_SET_REAL_INPUT_DERIVATIVES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, "fmi2SetRealInputDerivatives: canInterpolateInputs is false for this FMU");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    instance *c = (instance *)comp;
    (void)vr; (void)order; (void)value;
    if (refused(c, F_GET_REAL_OUTPUT_DERIVATIVES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0 for this FMU");
}

static fmi2Status status_query(instance *c, function_id f, const void *value) {
    if (refused(c, f)) return fmi2Error;
    if (value == NULL) return fail(c, "%s: value is NULL", ALLOWED[f].name);
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    instance *c = (instance *)comp;
    if (status_query(c, F_GET_STATUS, value) != fmi2OK) return fmi2Error;
    if (s != fmi2DoStepStatus) return fail(c, "fmi2GetStatus: status kind %d not available", (int)s);
    *value = c->state == S_ERROR ? fmi2Error : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    instance *c = (instance *)comp;
    if (status_query(c, F_GET_REAL_STATUS, value) != fmi2OK) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fail(c, "fmi2GetRealStatus: status kind %d not available", (int)s);
    *value = c->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    instance *c = (instance *)comp;
    if (status_query(c, F_GET_INTEGER_STATUS, value) != fmi2OK) return fmi2Error;
    return fail(c, "fmi2GetIntegerStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    instance *c = (instance *)comp;
    if (status_query(c, F_GET_BOOLEAN_STATUS, value) != fmi2OK) return fmi2Error;
    if (s != fmi2Terminated) return fail(c, "fmi2GetBooleanStatus: status kind %d not available", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    instance *c = (instance *)comp;
    if (status_query(c, F_GET_STRING_STATUS, value) != fmi2OK) return fmi2Error;
    return fail(c, "fmi2GetStringStatus: status kind %d not available", (int)s);
}
