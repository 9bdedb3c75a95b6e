/* Times FMI 2.0 calls of an FMU binary from C, without any wrapper in between.
 *
 * Usage:
 *   dostep_bench LIB GUID cs STEPS H REPEATS [VR=VALUE ...] [@VR ...]
 *       STEPS calls of fmi2DoStep with communication step H (Co-Simulation)
 *   dostep_bench LIB GUID me EVALS REPEATS NX [VR=VALUE ...]
 *       EVALS pairs fmi2SetContinuousStates + fmi2GetDerivatives (Model Exchange) on
 *       the NX states reached by initialization
 *
 * VR=VALUE arguments are fmi2SetReal calls made before initialization (parameters, and
 * solver.fixed_step); the tolerance is left undefined, so the FMU's default applies.
 * @VR arguments name reals read with fmi2GetReal after the timed loop. Each repeat works
 * on a fresh instance, so every repeat does the same work; only the loop is timed.
 *
 * Output on stdout, one line each:
 *   ns_per_call R1 R2 ...    nanoseconds per call (DoStep, or Set+Get pair), per repeat
 *   value VR X               (cs) each @VR after the last repeat, %.17g
 *   derivatives D1 D2 ...    (me) the derivatives of the last evaluation, %.17g
 * Exit status 0 on success, 1 on a usage or FMI error (message on stderr). */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"

#define MAX_SETS 64
#define MAX_STATES 256
#define MAX_REPEATS 100

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2NewDiscreteStatesTYPE *new_discrete_states;
    fmi2EnterContinuousTimeModeTYPE *enter_continuous;
    fmi2GetContinuousStatesTYPE *get_states;
    fmi2SetContinuousStatesTYPE *set_states;
    fmi2GetDerivativesTYPE *get_derivatives;
} fmi2_api;

typedef struct {
    int n;
    fmi2ValueReference vr[MAX_SETS];
    fmi2Real value[MAX_SETS];
    int n_read;
    fmi2ValueReference read[MAX_SETS];
} real_sets;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", name ? name : "?", (int)status, category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int die(const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    vfprintf(stderr, fmt, args);
    va_end(args);
    fputc('\n', stderr);
    return 1;
}

static void *symbol(void *lib, const char *name, int *missing) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "missing symbol %s\n", name);
        *missing = 1;
    }
    return f;
}

static int load_api(void *lib, fmi2_api *api) {
    int missing = 0;
    api->instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate", &missing);
    api->free_instance = (fmi2FreeInstanceTYPE *)symbol(lib, "fmi2FreeInstance", &missing);
    api->setup_experiment = (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment", &missing);
    api->enter_init = (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode", &missing);
    api->exit_init = (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode", &missing);
    api->set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal", &missing);
    api->get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal", &missing);
    api->do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep", &missing);
    api->new_discrete_states = (fmi2NewDiscreteStatesTYPE *)symbol(lib, "fmi2NewDiscreteStates", &missing);
    api->enter_continuous = (fmi2EnterContinuousTimeModeTYPE *)symbol(lib, "fmi2EnterContinuousTimeMode", &missing);
    api->get_states = (fmi2GetContinuousStatesTYPE *)symbol(lib, "fmi2GetContinuousStates", &missing);
    api->set_states = (fmi2SetContinuousStatesTYPE *)symbol(lib, "fmi2SetContinuousStates", &missing);
    api->get_derivatives = (fmi2GetDerivativesTYPE *)symbol(lib, "fmi2GetDerivatives", &missing);
    return missing;
}

static int parse_sets(int argc, char **argv, real_sets *sets) {
    int i;
    sets->n = 0;
    sets->n_read = 0;
    for (i = 0; i < argc; i++) {
        char *eq = strchr(argv[i], '=');
        if (argv[i][0] == '@' && sets->n_read < MAX_SETS) {
            sets->read[sets->n_read++] = (fmi2ValueReference)strtoul(argv[i] + 1, NULL, 10);
            continue;
        }
        if (eq == NULL || sets->n >= MAX_SETS) return die("bad VR=VALUE or @VR argument: %s", argv[i]);
        sets->vr[sets->n] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        sets->value[sets->n] = strtod(eq + 1, NULL);
        sets->n++;
    }
    return 0;
}

/* Instantiates, sets the parameters and initializes (ME: up to continuous-time mode).
 * The tolerance is left undefined so that the FMU's default applies. */
static fmi2Component start(const fmi2_api *api, fmi2Type type, const char *guid,
                           const fmi2CallbackFunctions *callbacks, const real_sets *sets) {
    fmi2Component c = api->instantiate("bench", type, guid, "file:///tmp", callbacks, fmi2False, fmi2False);
    if (c == NULL) return NULL;
    if (api->setup_experiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
        (sets->n > 0 && api->set_real(c, sets->vr, (size_t)sets->n, sets->value) > fmi2Warning) ||
        api->enter_init(c) > fmi2Warning || api->exit_init(c) > fmi2Warning) {
        api->free_instance(c);
        return NULL;
    }
    if (type == fmi2ModelExchange) {
        fmi2EventInfo info;
        memset(&info, 0, sizeof info);
        info.newDiscreteStatesNeeded = fmi2True;
        while (info.newDiscreteStatesNeeded) {
            if (api->new_discrete_states(c, &info) > fmi2Warning) {
                api->free_instance(c);
                return NULL;
            }
        }
        if (api->enter_continuous(c) > fmi2Warning) {
            api->free_instance(c);
            return NULL;
        }
    }
    return c;
}

/* N DoSteps of size h from t = 0; returns ns per step, or a negative value on error. */
static double time_do_steps(const fmi2_api *api, fmi2Component c, long n, double h) {
    double t = 0.0, started;
    long i;
    started = now_ns();
    for (i = 0; i < n; i++) {
        if (api->do_step(c, t, h, fmi2True) > fmi2Warning) return -1.0;
        t += h;
    }
    return (now_ns() - started) / (double)n;
}

/* N pairs SetContinuousStates(x) + GetDerivatives; returns ns per pair, or < 0 on error. */
static double time_derivatives(const fmi2_api *api, fmi2Component c, long n, const double *x, size_t nx) {
    double dx[MAX_STATES], started;
    long i;
    started = now_ns();
    for (i = 0; i < n; i++) {
        if (api->set_states(c, x, nx) > fmi2Warning || api->get_derivatives(c, dx, nx) > fmi2Warning)
            return -1.0;
    }
    return (now_ns() - started) / (double)n;
}

/* Prints what the last repeat left, for a check against the Python run. */
static int print_check(const fmi2_api *api, fmi2Component c, int is_cs, const real_sets *sets,
                       const double *x, size_t nx) {
    double values[MAX_SETS > MAX_STATES ? MAX_SETS : MAX_STATES];
    size_t i;
    if (is_cs) {
        if (sets->n_read > 0 && api->get_real(c, sets->read, (size_t)sets->n_read, values) > fmi2Warning) return 1;
        for (i = 0; i < (size_t)sets->n_read; i++) printf("value %u %.17g\n", (unsigned)sets->read[i], values[i]);
    } else {
        if (api->set_states(c, x, nx) > fmi2Warning || api->get_derivatives(c, values, nx) > fmi2Warning) return 1;
        printf("derivatives");
        for (i = 0; i < nx; i++) printf(" %.17g", values[i]);
        printf("\n");
    }
    return 0;
}

int main(int argc, char **argv) {
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2_api api;
    real_sets sets;
    double ns[MAX_REPEATS], x[MAX_STATES], h = 0.0;
    const char *lib_path, *guid;
    long n;
    int repeats, first_set, r, is_cs;
    size_t nx = 0;
    void *lib;

    if (argc < 6) return die("usage: %s LIB GUID cs STEPS H REPEATS [VR=VALUE ...] [@VR ...]\n"
                             "       %s LIB GUID me EVALS REPEATS NX [VR=VALUE ...]", argv[0], argv[0]);
    lib_path = argv[1];
    guid = argv[2];
    is_cs = strcmp(argv[3], "cs") == 0;
    if (!is_cs && strcmp(argv[3], "me") != 0) return die("mode must be cs or me, got %s", argv[3]);
    if (argc < 7) return die("%s needs three numbers after the mode", argv[3]);
    n = strtol(argv[4], NULL, 10);
    if (is_cs) {
        h = strtod(argv[5], NULL);
        repeats = atoi(argv[6]);
    } else {
        repeats = atoi(argv[5]);
        nx = (size_t)strtoul(argv[6], NULL, 10);
    }
    first_set = 7;
    if (n < 1 || repeats < 1 || repeats > MAX_REPEATS || (is_cs && !(h > 0)) || (!is_cs && (nx < 1 || nx > MAX_STATES)))
        return die("need N >= 1, 1 <= REPEATS <= %d, H > 0 (cs) and 1 <= NX <= %d (me)", MAX_REPEATS, MAX_STATES);
    if (parse_sets(argc - first_set, argv + first_set, &sets)) return 1;

    lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) return die("dlopen: %s", dlerror());
    if (load_api(lib, &api)) return 1;

    for (r = 0; r < repeats; r++) {
        fmi2Component c = start(&api, is_cs ? fmi2CoSimulation : fmi2ModelExchange, guid, &callbacks, &sets);
        if (c == NULL) return die("could not instantiate and initialize %s", lib_path);
        if (!is_cs && api.get_states(c, x, nx) > fmi2Warning) return die("could not read %zu continuous states", nx);
        ns[r] = is_cs ? time_do_steps(&api, c, n, h) : time_derivatives(&api, c, n, x, nx);
        if (ns[r] < 0) return die("an FMI call failed in repeat %d", r + 1);
        if (r == repeats - 1 && print_check(&api, c, is_cs, &sets, x, nx)) return die("could not read the check values");
        api.free_instance(c);
    }
    printf("ns_per_call");
    for (r = 0; r < repeats; r++) printf(" %.3f", ns[r]);
    printf("\n");
    dlclose(lib);
    return 0;
}
