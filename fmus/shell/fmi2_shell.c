/* The shared FMI 2.0 shell of every ip3d FMU: Model Exchange and Co-Simulation in one
 * binary, around the CasADi-generated equations that ip3d_model.h describes.
 *
 * - Co-Simulation integrates with an embedded Dormand-Prince 5(4) method, error
 *   controlled with the tolerance of fmi2SetupExperiment; the parameter
 *   solver.fixed_step > 0 switches to classical Runge-Kutta 4 with that step.
 * - Every misuse (call out of order, bad value reference, NULL pointer, NaN value,
 *   non-positive step) returns fmi2Error with a message through the logger. */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "ip3d_model.h"

#define M (&ip3d_model)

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
#define S_RUNNING (S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_TERMINATED | S_ERROR)

typedef struct {
    ip3d_int n_arg, n_res, n_iw, n_w;
} work_size;

/* What a saved FMU state holds (also the serialized layout after the header). */
typedef struct {
    double time;
    double step_size; /* last accepted step of the adaptive integrator */
    int state;
    int initialized_values;
} snapshot_head;

typedef struct {
    fmi2String instance_name;
    fmi2Type type;
    fmi2CallbackFunctions callbacks;
    fmi2Boolean logging_on;
    shell_state state;

    double time;
    double tolerance;
    double step_size;
    int values_current; /* derivatives and algebraics agree with t, x, u, p */
    int jacobian_current;
    int initialized_values; /* calculated parameters and start states computed */

    double *real;     /* all reals, indexed by value reference */
    double *jacobian; /* dense d[xdot; z]/d[x; u] */
    /* integrator scratch */
    double *x0, *xtmp, *k[7], *err;
    /* CasADi work memory, sized for the largest function */
    const double **arg;
    double **res;
    ip3d_int *iw;
    double *w;
} instance;

/* ---- layout ---- */
static int off_par(void) { return 0; }
static int off_cpar(void) { return M->n_parameters; }
static int off_x(void) { return off_cpar() + M->n_calculated; }
static int off_dx(void) { return off_x() + M->n_states; }
static int off_u(void) { return off_dx() + M->n_states; }
static int off_z(void) { return off_u() + M->n_inputs; }
static int n_model_reals(void) { return off_z() + M->n_algebraics; }
static int n_reals(void) { return n_model_reals() + N_SHELL_REALS; }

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

/* Checks the instance pointer and that the call is allowed in its current state. */
static int not_allowed(instance *c, const char *function, int allowed) {
    if (c == NULL) return 1;
    if (!(c->state & allowed)) {
        fail(c, "%s: not allowed in state %s", function, state_name(c->state));
        return 1;
    }
    return 0;
}

static int null_array(instance *c, const char *function, size_t n, const void *a, const char *what) {
    if (n > 0 && a == NULL) {
        fail(c, "%s: %s is NULL", function, what);
        return 1;
    }
    return 0;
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

static int eval_ode(instance *c, double t, const double *x, double *dx) {
    const double *arg[4];
    double *res[1];
    arg[0] = &t;
    arg[1] = x;
    arg[2] = c->real + off_u();
    arg[3] = c->real + off_par();
    res[0] = dx;
    return call(c, &M->ode, arg, res, 4, 1);
}

static int all_finite(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static fmi2Status compute_initial(instance *c) {
    const double *arg[2];
    double *res[2];
    arg[0] = c->real + off_par();
    arg[1] = c->real + off_x();
    res[0] = c->real + off_cpar();
    res[1] = c->xtmp;
    if (call(c, &M->initial, arg, res, 2, 2)) return fail(c, "evaluation of the initial values failed");
    memcpy(c->real + off_x(), c->xtmp, sizeof(double) * M->n_states);
    c->initialized_values = 1;
    c->values_current = 0;
    c->jacobian_current = 0;
    return fmi2OK;
}

/* Brings derivatives and algebraics up to date with t, x, u and p. */
static fmi2Status update(instance *c) {
    const double *arg[4];
    double *res[1];
    if (c->state == S_INIT && !c->initialized_values && compute_initial(c) != fmi2OK) return fmi2Error;
    if (c->values_current) return fmi2OK;
    if (eval_ode(c, c->time, c->real + off_x(), c->real + off_dx()))
        return fail(c, "evaluation of the derivatives failed at t = %g", c->time);
    arg[0] = &c->time;
    arg[1] = c->real + off_x();
    arg[2] = c->real + off_u();
    arg[3] = c->real + off_par();
    res[0] = c->real + off_z();
    if (call(c, &M->outputs, arg, res, 4, 1)) return fail(c, "evaluation of the outputs failed at t = %g", c->time);
    c->values_current = 1;
    return fmi2OK;
}

static fmi2Status update_jacobian(instance *c) {
    const double *arg[4];
    double *res[1];
    if (c->jacobian_current) return fmi2OK;
    if (c->state == S_INIT && !c->initialized_values && compute_initial(c) != fmi2OK) return fmi2Error;
    arg[0] = &c->time;
    arg[1] = c->real + off_x();
    arg[2] = c->real + off_u();
    arg[3] = c->real + off_par();
    res[0] = c->jacobian;
    if (call(c, &M->jacobian, arg, res, 4, 1)) return fail(c, "evaluation of the Jacobian failed at t = %g", c->time);
    c->jacobian_current = 1;
    return fmi2OK;
}

static void invalidate(instance *c) {
    c->values_current = 0;
    c->jacobian_current = 0;
}

/* ---- instance life cycle ---- */
static void reset_values(instance *c) {
    int i;
    for (i = 0; i < n_model_reals(); i++) c->real[i] = M->start[i];
    c->real[n_model_reals() + SHELL_FIXED_STEP] = 0.0;
    c->time = 0.0;
    c->tolerance = M->default_tolerance;
    c->step_size = 0.0;
    c->initialized_values = 0;
    invalidate(c);
    c->state = S_INSTANTIATED;
}

static void grow(work_size *total, const ip3d_function *f) {
    ip3d_int a = 0, r = 0, iw = 0, w = 0;
    f->work(&a, &r, &iw, &w);
    if (a > total->n_arg) total->n_arg = a;
    if (r > total->n_res) total->n_res = r;
    if (iw > total->n_iw) total->n_iw = iw;
    if (w > total->n_w) total->n_w = w;
}

static void free_instance(instance *c) {
    int i;
    if (c == NULL) return;
    release(c, c->real);
    release(c, c->jacobian);
    release(c, c->x0);
    release(c, c->xtmp);
    release(c, c->err);
    for (i = 0; i < 7; i++) release(c, c->k[i]);
    release(c, (void *)c->arg);
    release(c, c->res);
    release(c, c->iw);
    release(c, c->w);
    release(c, (void *)c->instance_name);
    release(c, c);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    instance probe, *c;
    work_size ws = {0, 0, 0, 0};
    int i, n_x = M->n_states, ok;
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
    c->real = (double *)allocate(c, (size_t)n_reals(), sizeof(double));
    c->jacobian = (double *)allocate(c, (size_t)((n_x + M->n_algebraics) * (n_x + M->n_inputs)), sizeof(double));
    c->x0 = (double *)allocate(c, (size_t)n_x, sizeof(double));
    c->xtmp = (double *)allocate(c, (size_t)n_x, sizeof(double));
    c->err = (double *)allocate(c, (size_t)n_x, sizeof(double));
    ok = c->instance_name && c->real && c->jacobian && c->x0 && c->xtmp && c->err;
    for (i = 0; i < 7; i++) {
        c->k[i] = (double *)allocate(c, (size_t)n_x, sizeof(double));
        ok = ok && c->k[i];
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
    reset_values(c);
    log_message(c, fmi2OK, "logEvents", "instantiated %s as %s", M->model_name,
                fmuType == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
    return c;
}

void fmi2FreeInstance(fmi2Component comp) { free_instance((instance *)comp); }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    instance *c = (instance *)comp;
    size_t i;
    static const char *known[] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
    if (not_allowed(c, "fmi2SetDebugLogging", S_ANY)) return fmi2Error;
    if (null_array(c, "fmi2SetDebugLogging", nCategories, categories, "categories")) return fmi2Error;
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
    if (not_allowed(c, "fmi2SetupExperiment", S_INSTANTIATED)) return fmi2Error;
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
    if (not_allowed(c, "fmi2EnterInitializationMode", S_INSTANTIATED)) return fmi2Error;
    c->state = S_INIT;
    c->initialized_values = 0;
    invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (not_allowed(c, "fmi2ExitInitializationMode", S_INIT)) return fmi2Error;
    if (update(c) != fmi2OK) return fmi2Error;
    if (!all_finite(c->real, n_model_reals())) {
        c->state = S_ERROR;
        return fail(c, "fmi2ExitInitializationMode: the initial values are not finite (check the parameters)");
    }
    c->state = c->type == fmi2CoSimulation ? S_STEP_COMPLETE : S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (not_allowed(c, "fmi2Terminate", S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_ERROR)) return fmi2Error;
    c->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (not_allowed(c, "fmi2Reset", S_ANY)) return fmi2Error;
    reset_values(c);
    return fmi2OK;
}

/* ---- get and set ---- */
typedef enum { K_PARAMETER, K_CALCULATED, K_STATE, K_DERIVATIVE, K_INPUT, K_ALGEBRAIC, K_SHELL } kind;

static kind kind_of(fmi2ValueReference vr) {
    int v = (int)vr;
    if (v < off_cpar()) return K_PARAMETER;
    if (v < off_x()) return K_CALCULATED;
    if (v < off_dx()) return K_STATE;
    if (v < off_u()) return K_DERIVATIVE;
    if (v < off_z()) return K_INPUT;
    if (v < n_model_reals()) return K_ALGEBRAIC;
    return K_SHELL;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    instance *c = (instance *)comp;
    size_t i;
    int need_update = 0;
    if (not_allowed(c, "fmi2GetReal", S_RUNNING)) return fmi2Error;
    if (null_array(c, "fmi2GetReal", nvr, vr, "vr") || null_array(c, "fmi2GetReal", nvr, value, "value")) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)n_reals()) return fail(c, "fmi2GetReal: unknown value reference %u", vr[i]);
        if (kind_of(vr[i]) != K_PARAMETER && kind_of(vr[i]) != K_SHELL) need_update = 1;
    }
    if (need_update && update(c) != fmi2OK) return fmi2Error;
    for (i = 0; i < nvr; i++) value[i] = c->real[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    instance *c = (instance *)comp;
    size_t i;
    if (not_allowed(c, "fmi2SetReal", S_INSTANTIATED | S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE)) return fmi2Error;
    if (null_array(c, "fmi2SetReal", nvr, vr, "vr") || null_array(c, "fmi2SetReal", nvr, value, "value")) return fmi2Error;
    /* Check everything first so that a rejected call changes nothing. */
    for (i = 0; i < nvr; i++) {
        kind k;
        int before_init = c->state & (S_INSTANTIATED | S_INIT);
        if (vr[i] >= (fmi2ValueReference)n_reals()) return fail(c, "fmi2SetReal: unknown value reference %u", vr[i]);
        k = kind_of(vr[i]);
        if (!isfinite(value[i]))
            return fail(c, "fmi2SetReal: value %g of %s is not finite", value[i], real_name(vr[i]));
        if (k == K_INPUT) continue;
        if ((k == K_PARAMETER || k == K_SHELL) && before_init) {
            if (k == K_SHELL && value[i] < 0)
                return fail(c, "fmi2SetReal: solver.fixed_step must be >= 0 (0 selects the adaptive integrator), got %g", value[i]);
            continue;
        }
        if (k == K_STATE && before_init && M->state_start_exact[vr[i] - off_x()]) continue;
        return fail(c, "fmi2SetReal: %s cannot be set in %s", real_name(vr[i]), state_name(c->state));
    }
    for (i = 0; i < nvr; i++) c->real[vr[i]] = value[i];
    if (nvr > 0) {
        if (c->state == S_INIT) {
            int j;
            for (j = 0; j < (int)nvr; j++)
                if (kind_of(vr[j]) != K_INPUT) c->initialized_values = 0;
        }
        invalidate(c);
    }
    return fmi2OK;
}

static fmi2Status no_variables(instance *c, const char *function, size_t nvr, const fmi2ValueReference vr[]) {
    if (not_allowed(c, function, S_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL) return fail(c, "%s: vr is NULL", function);
    return fail(c, "%s: unknown value reference %u (this FMU has only Real variables)", function, vr[0]);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)value;
    return no_variables((instance *)c, "fmi2GetInteger", nvr, vr);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)value;
    return no_variables((instance *)c, "fmi2GetBoolean", nvr, vr);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)value;
    return no_variables((instance *)c, "fmi2GetString", nvr, vr);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)value;
    return no_variables((instance *)c, "fmi2SetInteger", nvr, vr);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)value;
    return no_variables((instance *)c, "fmi2SetBoolean", nvr, vr);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)value;
    return no_variables((instance *)c, "fmi2SetString", nvr, vr);
}

/* ---- FMU state ---- */
static size_t snapshot_size(void) { return sizeof(snapshot_head) + sizeof(double) * (size_t)n_reals(); }

static void take_snapshot(instance *c, unsigned char *buffer) {
    snapshot_head head;
    head.time = c->time;
    head.step_size = c->step_size;
    head.state = (int)c->state;
    head.initialized_values = c->initialized_values;
    memcpy(buffer, &head, sizeof head);
    memcpy(buffer + sizeof head, c->real, sizeof(double) * (size_t)n_reals());
}

static void restore_snapshot(instance *c, const unsigned char *buffer) {
    snapshot_head head;
    memcpy(&head, buffer, sizeof head);
    c->time = head.time;
    c->step_size = head.step_size;
    c->state = (shell_state)head.state;
    c->initialized_values = head.initialized_values;
    memcpy(c->real, buffer + sizeof head, sizeof(double) * (size_t)n_reals());
    invalidate(c);
}

/* A saved state: a magic word, then the snapshot. */
#define STATE_MAGIC 0x49503344u /* "IP3D" */
typedef struct {
    unsigned magic;
    unsigned char data[1];
} saved_state;

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    instance *c = (instance *)comp;
    saved_state *s;
    if (not_allowed(c, "fmi2GetFMUstate", S_ANY)) return fmi2Error;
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
    if (not_allowed(c, "fmi2SetFMUstate", S_ANY)) return fmi2Error;
    if (s == NULL || s->magic != STATE_MAGIC) return fail(c, "fmi2SetFMUstate: FMUstate is NULL or not a state of this FMU");
    restore_snapshot(c, s->data);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    instance *c = (instance *)comp;
    if (not_allowed(c, "fmi2FreeFMUstate", S_ANY)) return fmi2Error;
    if (FMUstate == NULL) return fail(c, "fmi2FreeFMUstate: FMUstate is NULL");
    if (*FMUstate != NULL) {
        ((saved_state *)*FMUstate)->magic = 0;
        release(c, *FMUstate);
    }
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized layout: magic, the GUID's length and text, then the snapshot. */
static size_t serialized_size(void) { return sizeof(unsigned) * 2 + strlen(M->guid) + snapshot_size(); }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    instance *c = (instance *)comp;
    if (not_allowed(c, "fmi2SerializedFMUstateSize", S_ANY)) return fmi2Error;
    if (FMUstate == NULL || size == NULL) return fail(c, "fmi2SerializedFMUstateSize: NULL argument");
    *size = serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    instance *c = (instance *)comp;
    saved_state *s = (saved_state *)FMUstate;
    unsigned header[2];
    if (not_allowed(c, "fmi2SerializeFMUstate", S_ANY)) return fmi2Error;
    if (s == NULL || s->magic != STATE_MAGIC || serializedState == NULL)
        return fail(c, "fmi2SerializeFMUstate: NULL or foreign argument");
    if (size < serialized_size()) return fail(c, "fmi2SerializeFMUstate: buffer of %zu bytes, %zu needed", size, serialized_size());
    header[0] = STATE_MAGIC;
    header[1] = (unsigned)strlen(M->guid);
    memcpy(serializedState, header, sizeof header);
    memcpy(serializedState + sizeof header, M->guid, header[1]);
    memcpy(serializedState + sizeof header + header[1], s->data, snapshot_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate) {
    instance *c = (instance *)comp;
    unsigned header[2];
    saved_state *s;
    snapshot_head head;
    if (not_allowed(c, "fmi2DeSerializeFMUstate", S_ANY)) return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL) return fail(c, "fmi2DeSerializeFMUstate: NULL argument");
    if (size != serialized_size()) return fail(c, "fmi2DeSerializeFMUstate: %zu bytes, expected %zu", size, serialized_size());
    memcpy(header, serializedState, sizeof header);
    if (header[0] != STATE_MAGIC || header[1] != strlen(M->guid) ||
        memcmp(serializedState + sizeof header, M->guid, header[1]) != 0)
        return fail(c, "fmi2DeSerializeFMUstate: the data is not a state of this FMU (%s)", M->guid);
    memcpy(&head, serializedState + sizeof header + header[1], sizeof head);
    if (head.state <= 0 || (head.state & ~S_ANY) || (head.state & (head.state - 1)) || !isfinite(head.time))
        return fail(c, "fmi2DeSerializeFMUstate: corrupt state data");
    s = (saved_state *)allocate(c, 1, sizeof(saved_state) + snapshot_size());
    if (s == NULL) return fail(c, "fmi2DeSerializeFMUstate: out of memory");
    s->magic = STATE_MAGIC;
    memcpy(s->data, serializedState + sizeof header + header[1], snapshot_size());
    *FMUstate = s;
    return fmi2OK;
}

/* ---- directional derivatives ---- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    instance *c = (instance *)comp;
    size_t i, j;
    int rows = M->n_states + M->n_algebraics;
    if (not_allowed(c, "fmi2GetDirectionalDerivative", S_INIT | S_EVENT | S_CONTINUOUS | S_STEP_COMPLETE | S_TERMINATED)) return fmi2Error;
    if (null_array(c, "fmi2GetDirectionalDerivative", nUnknown, vUnknown_ref, "vUnknown_ref") ||
        null_array(c, "fmi2GetDirectionalDerivative", nKnown, vKnown_ref, "vKnown_ref") ||
        null_array(c, "fmi2GetDirectionalDerivative", nKnown, dvKnown, "dvKnown") ||
        null_array(c, "fmi2GetDirectionalDerivative", nUnknown, dvUnknown, "dvUnknown"))
        return fmi2Error;
    for (i = 0; i < nUnknown; i++) {
        kind k = vUnknown_ref[i] < (fmi2ValueReference)n_reals() ? kind_of(vUnknown_ref[i]) : K_SHELL;
        if (k != K_DERIVATIVE && k != K_ALGEBRAIC && k != K_STATE)
            return fail(c, "fmi2GetDirectionalDerivative: unknown %u is not a derivative, output or local variable", vUnknown_ref[i]);
    }
    for (j = 0; j < nKnown; j++) {
        kind k = vKnown_ref[j] < (fmi2ValueReference)n_reals() ? kind_of(vKnown_ref[j]) : K_SHELL;
        if (k != K_STATE && k != K_INPUT)
            return fail(c, "fmi2GetDirectionalDerivative: known %u is not a state or an input", vKnown_ref[j]);
        if (!isfinite(dvKnown[j])) return fail(c, "fmi2GetDirectionalDerivative: dvKnown[%zu] is not finite", j);
    }
    if (update_jacobian(c) != fmi2OK) return fmi2Error;
    for (i = 0; i < nUnknown; i++) {
        int row = kind_of(vUnknown_ref[i]) == K_DERIVATIVE ? (int)vUnknown_ref[i] - off_dx()
                                                            : M->n_states + (int)vUnknown_ref[i] - off_z();
        double sum = 0.0;
        if (kind_of(vUnknown_ref[i]) == K_STATE) { /* a state output: d x / d x = I, d x / d u = 0 */
            for (j = 0; j < nKnown; j++)
                if (vKnown_ref[j] == vUnknown_ref[i]) sum += dvKnown[j];
            dvUnknown[i] = sum;
            continue;
        }
        for (j = 0; j < nKnown; j++) {
            int col = kind_of(vKnown_ref[j]) == K_STATE ? (int)vKnown_ref[j] - off_x()
                                                         : M->n_states + (int)vKnown_ref[j] - off_u();
            sum += c->jacobian[(size_t)col * (size_t)rows + (size_t)row] * dvKnown[j];
        }
        dvUnknown[i] = sum;
    }
    return fmi2OK;
}

/* ---- Model Exchange ---- */
static int me_only(instance *c, const char *function) {
    if (c != NULL && c->type != fmi2ModelExchange) {
        fail(c, "%s: only for Model Exchange (instantiated as Co-Simulation)", function);
        return 1;
    }
    return 0;
}

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (me_only(c, "fmi2EnterEventMode") || not_allowed(c, "fmi2EnterEventMode", S_EVENT | S_CONTINUOUS)) return fmi2Error;
    c->state = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    instance *c = (instance *)comp;
    if (me_only(c, "fmi2NewDiscreteStates") || not_allowed(c, "fmi2NewDiscreteStates", S_EVENT)) return fmi2Error;
    if (info == NULL) return fail(c, "fmi2NewDiscreteStates: fmi2EventInfo is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (me_only(c, "fmi2EnterContinuousTimeMode") || not_allowed(c, "fmi2EnterContinuousTimeMode", S_EVENT)) return fmi2Error;
    c->state = S_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    instance *c = (instance *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (me_only(c, "fmi2CompletedIntegratorStep") || not_allowed(c, "fmi2CompletedIntegratorStep", S_CONTINUOUS)) return fmi2Error;
    if (enterEventMode == NULL || terminateSimulation == NULL) return fail(c, "fmi2CompletedIntegratorStep: NULL argument");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    instance *c = (instance *)comp;
    if (me_only(c, "fmi2SetTime") || not_allowed(c, "fmi2SetTime", S_EVENT | S_CONTINUOUS)) return fmi2Error;
    if (!isfinite(time)) return fail(c, "fmi2SetTime: time is not finite");
    c->time = time;
    invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    instance *c = (instance *)comp;
    if (me_only(c, "fmi2SetContinuousStates") || not_allowed(c, "fmi2SetContinuousStates", S_CONTINUOUS)) return fmi2Error;
    if (nx != (size_t)M->n_states) return fail(c, "fmi2SetContinuousStates: nx = %zu, the model has %d states", nx, M->n_states);
    if (null_array(c, "fmi2SetContinuousStates", nx, x, "x")) return fmi2Error;
    if (!all_finite(x, (int)nx)) return fail(c, "fmi2SetContinuousStates: a state value is not finite");
    memcpy(c->real + off_x(), x, sizeof(double) * nx);
    invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    instance *c = (instance *)comp;
    if (me_only(c, "fmi2GetDerivatives") || not_allowed(c, "fmi2GetDerivatives", S_INIT | S_EVENT | S_CONTINUOUS | S_TERMINATED | S_ERROR)) return fmi2Error;
    if (nx != (size_t)M->n_states) return fail(c, "fmi2GetDerivatives: nx = %zu, the model has %d states", nx, M->n_states);
    if (null_array(c, "fmi2GetDerivatives", nx, derivatives, "derivatives")) return fmi2Error;
    if (update(c) != fmi2OK) return fmi2Error;
    memcpy(derivatives, c->real + off_dx(), sizeof(double) * nx);
    if (!all_finite(derivatives, (int)nx)) return fail(c, "fmi2GetDerivatives: derivatives are not finite at t = %g", c->time);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni) {
    instance *c = (instance *)comp;
    (void)eventIndicators;
    if (me_only(c, "fmi2GetEventIndicators") || not_allowed(c, "fmi2GetEventIndicators", S_INIT | S_EVENT | S_CONTINUOUS | S_TERMINATED | S_ERROR)) return fmi2Error;
    if (ni != 0) return fail(c, "fmi2GetEventIndicators: ni = %zu, the model has no event indicators", ni);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    instance *c = (instance *)comp;
    if (me_only(c, "fmi2GetContinuousStates") || not_allowed(c, "fmi2GetContinuousStates", S_INIT | S_EVENT | S_CONTINUOUS | S_TERMINATED | S_ERROR)) return fmi2Error;
    if (nx != (size_t)M->n_states) return fail(c, "fmi2GetContinuousStates: nx = %zu, the model has %d states", nx, M->n_states);
    if (null_array(c, "fmi2GetContinuousStates", nx, x, "x")) return fmi2Error;
    if (c->state == S_INIT && !c->initialized_values && compute_initial(c) != fmi2OK) return fmi2Error;
    memcpy(x, c->real + off_x(), sizeof(double) * nx);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    instance *c = (instance *)comp;
    size_t i;
    if (me_only(c, "fmi2GetNominalsOfContinuousStates") || not_allowed(c, "fmi2GetNominalsOfContinuousStates", S_ANY)) return fmi2Error;
    if (nx != (size_t)M->n_states) return fail(c, "fmi2GetNominalsOfContinuousStates: nx = %zu, the model has %d states", nx, M->n_states);
    if (null_array(c, "fmi2GetNominalsOfContinuousStates", nx, x_nominal, "x_nominal")) return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation ---- */
static int cs_only(instance *c, const char *function) {
    if (c != NULL && c->type != fmi2CoSimulation) {
        fail(c, "%s: only for Co-Simulation (instantiated as Model Exchange)", function);
        return 1;
    }
    return 0;
}

/* Dormand-Prince 5(4) tableau. */
static const double DP_C[7] = {0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1, 1};
static const double DP_A[7][6] = {
    {0, 0, 0, 0, 0, 0},
    {1.0 / 5, 0, 0, 0, 0, 0},
    {3.0 / 40, 9.0 / 40, 0, 0, 0, 0},
    {44.0 / 45, -56.0 / 15, 32.0 / 9, 0, 0, 0},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729, 0, 0},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656, 0},
    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
/* fifth-order weights minus the embedded fourth-order ones */
static const double DP_E[7] = {71.0 / 57600, 0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200, 22.0 / 525, -1.0 / 40};

/* Absolute tolerance relative to the relative one: states are of order 0.01 to 1. */
#define ABS_TOL_FACTOR 1e-2

static fmi2Status integrate_adaptive(instance *c, double t_end) {
    int n = M->n_states, i, s, j, steps = 0;
    double *x = c->real + off_x();
    double t = c->time, h = c->step_size;
    double rtol = c->tolerance, atol = rtol * ABS_TOL_FACTOR;
    double span = t_end - t;
    if (n == 0) {
        c->time = t_end;
        return fmi2OK;
    }
    if (eval_ode(c, t, x, c->k[0])) return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", t);
    if (!all_finite(c->k[0], n)) return fail(c, "fmi2DoStep: derivatives are not finite at t = %g", t);
    if (!(h > 0)) h = span;
    while (t < t_end) {
        double err = 0.0, h_try = h;
        int last = 0;
        if (t + h_try >= t_end - 1e-12 * fabs(t_end)) {
            h_try = t_end - t;
            last = 1;
        }
        for (s = 1; s < 7; s++) {
            for (i = 0; i < n; i++) {
                double acc = x[i];
                for (j = 0; j < s; j++) acc += h_try * DP_A[s][j] * c->k[j][i];
                c->xtmp[i] = acc;
            }
            if (eval_ode(c, t + DP_C[s] * h_try, c->xtmp, c->k[s]))
                return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", t);
        }
        /* xtmp now holds the fifth-order solution (stage 7 is evaluated there: FSAL). */
        for (i = 0; i < n; i++) {
            double e = 0.0, scale;
            for (s = 0; s < 7; s++) e += DP_E[s] * c->k[s][i];
            e *= h_try;
            scale = atol + rtol * fmax(fabs(x[i]), fabs(c->xtmp[i]));
            err = fmax(err, fabs(e) / scale);
        }
        if (!isfinite(err)) err = 1e10;
        if (err <= 1.0) {
            memcpy(x, c->xtmp, sizeof(double) * n);
            memcpy(c->k[0], c->k[6], sizeof(double) * n);
            t = last ? t_end : t + h_try;
        }
        {
            double factor = err > 0 ? 0.9 * pow(err, -0.2) : 5.0;
            factor = fmin(5.0, fmax(0.2, factor));
            if (!last || err > 1.0) h = h_try * factor;
            else h = fmax(h, h_try * factor); /* a step shortened to hit t_end says little */
        }
        if (h < 1e-14 * fmax(1.0, fabs(t)))
            return fail(c, "fmi2DoStep: step size %g too small at t = %.17g (tolerance %g)", h, t, rtol);
        if (++steps > 1000000) return fail(c, "fmi2DoStep: more than 10^6 steps in one communication step at t = %g", t);
    }
    c->step_size = h;
    c->time = t_end;
    return fmi2OK;
}

static fmi2Status integrate_fixed(instance *c, double t_end, double step) {
    int n = M->n_states, i, k, count;
    double *x = c->real + off_x(), t0 = c->time, h;
    count = (int)ceil((t_end - t0) / step - 1e-9);
    if (count < 1) count = 1;
    h = (t_end - t0) / count;
    for (k = 0; k < count && n > 0; k++) {
        double t = t0 + k * h;
        int ok = !eval_ode(c, t, x, c->k[0]);
        for (i = 0; i < n; i++) c->xtmp[i] = x[i] + 0.5 * h * c->k[0][i];
        ok = ok && !eval_ode(c, t + 0.5 * h, c->xtmp, c->k[1]);
        for (i = 0; i < n; i++) c->xtmp[i] = x[i] + 0.5 * h * c->k[1][i];
        ok = ok && !eval_ode(c, t + 0.5 * h, c->xtmp, c->k[2]);
        for (i = 0; i < n; i++) c->xtmp[i] = x[i] + h * c->k[2][i];
        ok = ok && !eval_ode(c, t + h, c->xtmp, c->k[3]);
        if (!ok) return fail(c, "fmi2DoStep: derivative evaluation failed at t = %g", t);
        for (i = 0; i < n; i++) x[i] += h / 6.0 * (c->k[0][i] + 2 * c->k[1][i] + 2 * c->k[2][i] + c->k[3][i]);
    }
    c->time = t_end;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    instance *c = (instance *)comp;
    double t_end, fixed_step;
    fmi2Status status;
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (cs_only(c, "fmi2DoStep") || not_allowed(c, "fmi2DoStep", S_STEP_COMPLETE)) return fmi2Error;
    if (!(communicationStepSize > 0) || !isfinite(communicationStepSize))
        return fail(c, "fmi2DoStep: communicationStepSize must be > 0, got %g", communicationStepSize);
    if (!isfinite(currentCommunicationPoint) ||
        fabs(currentCommunicationPoint - c->time) > 1e-9 * fmax(1.0, fabs(c->time)))
        return fail(c, "fmi2DoStep: currentCommunicationPoint %.17g differs from the FMU's time %.17g",
                    currentCommunicationPoint, c->time);
    c->time = currentCommunicationPoint;
    t_end = currentCommunicationPoint + communicationStepSize;
    fixed_step = c->real[n_model_reals() + SHELL_FIXED_STEP];
    memcpy(c->x0, c->real + off_x(), sizeof(double) * M->n_states);
    status = fixed_step > 0 ? integrate_fixed(c, t_end, fixed_step) : integrate_adaptive(c, t_end);
    invalidate(c);
    if (status != fmi2OK || !all_finite(c->real + off_x(), M->n_states)) {
        /* Keep the last good state so the caller can still read it. */
        memcpy(c->real + off_x(), c->x0, sizeof(double) * M->n_states);
        c->time = currentCommunicationPoint;
        c->state = S_ERROR;
        if (status == fmi2OK) fail(c, "fmi2DoStep: the states became non-finite in [%g, %g]", currentCommunicationPoint, t_end);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    instance *c = (instance *)comp;
    if (cs_only(c, "fmi2CancelStep") || not_allowed(c, "fmi2CancelStep", S_ANY)) return fmi2Error;
    return fail(c, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending in this FMU");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    instance *c = (instance *)comp;
    (void)vr; (void)order; (void)value;
    if (cs_only(c, "fmi2SetRealInputDerivatives") || not_allowed(c, "fmi2SetRealInputDerivatives", S_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, "fmi2SetRealInputDerivatives: canInterpolateInputs is false for this FMU");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    instance *c = (instance *)comp;
    (void)vr; (void)order; (void)value;
    if (cs_only(c, "fmi2GetRealOutputDerivatives") || not_allowed(c, "fmi2GetRealOutputDerivatives", S_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail(c, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0 for this FMU");
}

static fmi2Status status_query(instance *c, const char *function, const void *value) {
    if (cs_only(c, function) || not_allowed(c, function, S_STEP_COMPLETE | S_ERROR | S_TERMINATED)) return fmi2Error;
    if (value == NULL) return fail(c, "%s: value is NULL", function);
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    instance *c = (instance *)comp;
    if (status_query(c, "fmi2GetStatus", value) != fmi2OK) return fmi2Error;
    if (s != fmi2DoStepStatus) return fail(c, "fmi2GetStatus: status kind %d not available", (int)s);
    *value = c->state == S_ERROR ? fmi2Error : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    instance *c = (instance *)comp;
    if (status_query(c, "fmi2GetRealStatus", value) != fmi2OK) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fail(c, "fmi2GetRealStatus: status kind %d not available", (int)s);
    *value = c->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    instance *c = (instance *)comp;
    if (status_query(c, "fmi2GetIntegerStatus", value) != fmi2OK) return fmi2Error;
    return fail(c, "fmi2GetIntegerStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    instance *c = (instance *)comp;
    if (status_query(c, "fmi2GetBooleanStatus", value) != fmi2OK) return fmi2Error;
    if (s != fmi2Terminated) return fail(c, "fmi2GetBooleanStatus: status kind %d not available", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    instance *c = (instance *)comp;
    if (status_query(c, "fmi2GetStringStatus", value) != fmi2OK) return fmi2Error;
    return fail(c, "fmi2GetStringStatus: status kind %d not available", (int)s);
}
