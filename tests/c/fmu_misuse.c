/* API-misuse harness for an ip3d FMU (the Rig FMU, and the shell's test models
 * tests/c/model_*.c).
 *
 *   fmu_misuse <binary.so> <guid> <n_model_reals> [key=value ...]
 *
 * n_model_reals is the number of the model's Real variables; the shell's own
 * solver.fixed_step follows them at value reference n_model_reals. The keys:
 *   param, input, output   value references of a Real parameter, a Real input and a Real
 *                          output that is not a state (an algebraic)
 *   states, indicators     numbers of continuous states and event indicators
 *   step                   the communication step of the correct runs (s)
 *   integers, booleans     numbers of Integer and Boolean variables; with them (-1: none)
 *   integer_param, integer_param_max, integer_input, integer_output,
 *   boolean_input, boolean_output   one of each kind (an output cannot be set)
 * Defaults are the Rig's (l = 0, Vx = 38, psi = 40, 8 states, no events, no Integer or
 * Boolean variables, step 1 ms).
 *
 * Every misuse must return fmi2Error and report a message with status fmi2Error through
 * the logger (except where no logger can exist: a NULL instance or NULL callbacks). The
 * correct path (Co-Simulation run, FMU state and serialization round trips, reset and
 * re-run, a short Model Exchange run) is exercised too, so that valgrind sees it.
 *
 * Prints `ok <name>` or `FAIL <name>: <why>` per check; exits 1 on any failure. */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

/* ---- the FMU's functions ---- */
#define FMI2_API(X)                                                                                \
    X(fmi2GetTypesPlatform) X(fmi2GetVersion) X(fmi2SetDebugLogging) X(fmi2Instantiate)            \
    X(fmi2FreeInstance) X(fmi2SetupExperiment) X(fmi2EnterInitializationMode)                      \
    X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) X(fmi2GetReal) X(fmi2GetInteger)  \
    X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean)          \
    X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate)                     \
    X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate)              \
    X(fmi2GetDirectionalDerivative) X(fmi2EnterEventMode) X(fmi2NewDiscreteStates)                 \
    X(fmi2EnterContinuousTimeMode) X(fmi2CompletedIntegratorStep) X(fmi2SetTime)                   \
    X(fmi2SetContinuousStates) X(fmi2GetDerivatives) X(fmi2GetEventIndicators)                     \
    X(fmi2GetContinuousStates) X(fmi2GetNominalsOfContinuousStates) X(fmi2SetRealInputDerivatives) \
    X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) X(fmi2GetStatus)               \
    X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)

#define DECLARE(name) name##TYPE *name;
static struct { FMI2_API(DECLARE) } F;

/* ---- what the FMU is ---- */
static const char *GUID;
static int N_REALS;      /* model reals; solver.fixed_step is at N_REALS */
static fmi2ValueReference VR_PARAM = 0, VR_INPUT = 38, VR_OUTPUT = 40;
static int N_STATES = 8, N_INDICATORS = 0;
static double STEP = 1e-3;
static int N_INTEGERS = 0, N_BOOLEANS = 0;
static long INT_PARAM = -1, INT_PARAM_MAX = 0, INT_INPUT = -1, INT_OUTPUT = -1, BOOL_INPUT = -1, BOOL_OUTPUT = -1;
static fmi2ValueReference VR_FIXED_STEP, VR_UNKNOWN, VR_HUGE = 0xFFFFFFFFu;
/* A fixed step so large that one RK4 step of a long communication step overflows. */
#define DIVERGING_FIXED_STEP 1e300

/* ---- results ---- */
static int n_checks, n_failures;

static void report(const char *name, int ok, const char *fmt, ...) {
    n_checks++;
    if (ok) {
        printf("ok %s\n", name);
    } else {
        va_list args;
        n_failures++;
        printf("FAIL %s: ", name);
        va_start(args, fmt);
        vprintf(fmt, args);
        va_end(args);
        printf("\n");
    }
    fflush(stdout);
}

static const char *status_text(fmi2Status s) {
    switch (s) {
    case fmi2OK: return "fmi2OK";
    case fmi2Warning: return "fmi2Warning";
    case fmi2Discard: return "fmi2Discard";
    case fmi2Error: return "fmi2Error";
    case fmi2Fatal: return "fmi2Fatal";
    case fmi2Pending: return "fmi2Pending";
    default: return "(not a status)";
    }
}

/* ---- callbacks: a counting logger and counting allocators ---- */
static int ENVIRONMENT_TOKEN; /* its address is the componentEnvironment */
static int n_log_error, n_log_calls, n_log_bad_env, n_log_bad_args;
static char last_message[1100];
static long live_blocks;

static void logger(fmi2ComponentEnvironment env, fmi2String instance_name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    n_log_calls++;
    if (env != (fmi2ComponentEnvironment)&ENVIRONMENT_TOKEN) n_log_bad_env++;
    if (instance_name == NULL || category == NULL || message == NULL) {
        n_log_bad_args++;
        return;
    }
    if (status == fmi2Error) n_log_error++;
    va_start(args, message);
    vsnprintf(last_message, sizeof last_message, message, args);
    va_end(args);
    if (getenv("FMU_MISUSE_VERBOSE")) printf("  [log %s %s] %s\n", status_text(status), category, last_message);
}

static void *allocate_block(size_t n, size_t size) {
    void *p = calloc(n, size);
    if (p) live_blocks++;
    return p;
}

static void free_block(void *p) {
    if (p == NULL) return;
    live_blocks--;
    free(p);
}

static fmi2CallbackFunctions callbacks(void) {
    fmi2CallbackFunctions cb;
    cb.logger = logger;
    cb.allocateMemory = allocate_block;
    cb.freeMemory = free_block;
    cb.stepFinished = NULL;
    cb.componentEnvironment = (fmi2ComponentEnvironment)&ENVIRONMENT_TOKEN;
    return cb;
}

static fmi2CallbackFunctions CALLBACKS;

static int finite_all(const double *v, size_t n);

/* ---- check helpers ---- */
/* A misuse: fmi2Error and at least one logged fmi2Error message. */
static void misuse(const char *name, fmi2Status status, int errors_before) {
    int logged = n_log_error - errors_before;
    report(name, status == fmi2Error && logged > 0, "returned %s with %d fmi2Error log message(s)",
           status_text(status), logged);
}
/* A misuse without an instance to log through: fmi2Error (and no crash). */
static void misuse_unlogged(const char *name, fmi2Status status) {
    report(name, status == fmi2Error, "returned %s", status_text(status));
}
/* A correct call: fmi2OK and no fmi2Error message. */
static void correct(const char *name, fmi2Status status, int errors_before) {
    int logged = n_log_error - errors_before;
    report(name, status == fmi2OK && logged == 0, "returned %s with %d fmi2Error log message(s) (last: %s)",
           status_text(status), logged, logged ? last_message : "-");
}

#define MISUSE(name, call) do { int before_ = n_log_error; misuse(name, (call), before_); } while (0)
#define CORRECT(name, call) do { int before_ = n_log_error; correct(name, (call), before_); } while (0)
#define UNLOGGED(name, call) misuse_unlogged(name, (call))

static fmi2Component instantiate(const char *name, fmi2Type type, fmi2Boolean logging) {
    return F.fmi2Instantiate(name, type, GUID, "file:///tmp", &CALLBACKS, fmi2False, logging);
}

/* An instance in Step Complete (CS) or Event Mode (ME), or NULL with a FAIL line. */
static fmi2Component initialized(const char *name, fmi2Type type) {
    fmi2Component c = instantiate(name, type, fmi2False);
    int before = n_log_error;
    if (c == NULL) {
        report(name, 0, "fmi2Instantiate returned NULL");
        return NULL;
    }
    if (F.fmi2SetupExperiment(c, fmi2True, 1e-6, 0.0, fmi2False, 0.0) != fmi2OK ||
        F.fmi2EnterInitializationMode(c) != fmi2OK || F.fmi2ExitInitializationMode(c) != fmi2OK ||
        n_log_error != before) {
        report(name, 0, "could not initialize (%s)", last_message);
        F.fmi2FreeInstance(c);
        return NULL;
    }
    return c;
}

/* ---- instantiation ---- */
static void check_instantiate(void) {
    fmi2CallbackFunctions no_logger = CALLBACKS;
    fmi2Component c;
    int before;

    before = n_log_error;
    c = F.fmi2Instantiate("wrong_guid", fmi2CoSimulation, "{00000000-0000-0000-0000-000000000000}",
                          "file:///tmp", &CALLBACKS, fmi2False, fmi2False);
    report("instantiate_wrong_guid", c == NULL && n_log_error > before, "returned %p, %d error log(s)",
           (void *)c, n_log_error - before);
    if (c) F.fmi2FreeInstance(c);

    before = n_log_error;
    c = F.fmi2Instantiate("null_guid", fmi2CoSimulation, NULL, "file:///tmp", &CALLBACKS, fmi2False, fmi2False);
    report("instantiate_null_guid", c == NULL && n_log_error > before, "returned %p, %d error log(s)",
           (void *)c, n_log_error - before);
    if (c) F.fmi2FreeInstance(c);

    c = F.fmi2Instantiate("null_callbacks", fmi2CoSimulation, GUID, "file:///tmp", NULL, fmi2False, fmi2False);
    report("instantiate_null_callbacks", c == NULL, "returned %p", (void *)c);
    if (c) F.fmi2FreeInstance(c);

    before = n_log_error;
    c = F.fmi2Instantiate(NULL, fmi2CoSimulation, GUID, "file:///tmp", &CALLBACKS, fmi2False, fmi2False);
    report("instantiate_null_name", c == NULL && n_log_error > before, "returned %p, %d error log(s)",
           (void *)c, n_log_error - before);
    if (c) F.fmi2FreeInstance(c);

    before = n_log_error;
    c = F.fmi2Instantiate("", fmi2CoSimulation, GUID, "file:///tmp", &CALLBACKS, fmi2False, fmi2False);
    report("instantiate_empty_name", c == NULL && n_log_error > before, "returned %p, %d error log(s)",
           (void *)c, n_log_error - before);
    if (c) F.fmi2FreeInstance(c);

    before = n_log_error;
    c = F.fmi2Instantiate("bad_type", (fmi2Type)7, GUID, "file:///tmp", &CALLBACKS, fmi2False, fmi2False);
    report("instantiate_unknown_type", c == NULL && n_log_error > before, "returned %p, %d error log(s)",
           (void *)c, n_log_error - before);
    if (c) F.fmi2FreeInstance(c);

    /* Without a logger, errors must still be returned and nothing may crash. */
    no_logger.logger = NULL;
    c = F.fmi2Instantiate("no_logger", fmi2CoSimulation, "{wrong}", "file:///tmp", &no_logger, fmi2False, fmi2True);
    report("instantiate_wrong_guid_no_logger", c == NULL, "returned %p", (void *)c);
    if (c) F.fmi2FreeInstance(c);
    c = F.fmi2Instantiate("no_logger", fmi2CoSimulation, GUID, "file:///tmp", &no_logger, fmi2False, fmi2True);
    report("instantiate_no_logger", c != NULL, "returned NULL");
    if (c) {
        UNLOGGED("no_logger_dostep_before_init", F.fmi2DoStep(c, 0.0, 1e-3, fmi2True));
        F.fmi2FreeInstance(c);
    }
}

/* ---- every function with a NULL instance ---- */
static void check_null_component(void) {
    fmi2ValueReference vr = 0;
    fmi2Real r = 0.0, x[64];
    fmi2Integer i = 0;
    fmi2Boolean b = fmi2False, b2 = fmi2False;
    fmi2String s = "";
    fmi2FMUstate state = NULL;
    fmi2Byte bytes[16];
    size_t size = 0;
    fmi2EventInfo info;
    fmi2Status st;
    fmi2String category = "logAll";
    memset(x, 0, sizeof x);

    F.fmi2FreeInstance(NULL);
    report("null_component_free_instance", 1, "");
    {   /* issue 19: a second fmi2FreeInstance, or a pointer never instantiated, is said and ignored */
        fmi2Component twice = F.fmi2Instantiate("twice", fmi2CoSimulation, GUID, "", &CALLBACKS, fmi2False, fmi2False);
        double not_an_instance[64];
        F.fmi2FreeInstance(twice);
        F.fmi2FreeInstance(twice);
        report("free_instance_twice_ignored", twice != NULL, "fmi2Instantiate returned NULL");
        memset(not_an_instance, 0, sizeof not_an_instance);
        F.fmi2FreeInstance((fmi2Component)not_an_instance);
        report("free_instance_unknown_pointer_ignored", 1, "");
    }
    UNLOGGED("null_component_set_debug_logging", F.fmi2SetDebugLogging(NULL, fmi2True, 1, &category));
    UNLOGGED("null_component_setup_experiment", F.fmi2SetupExperiment(NULL, fmi2False, 0, 0, fmi2False, 0));
    UNLOGGED("null_component_enter_initialization", F.fmi2EnterInitializationMode(NULL));
    UNLOGGED("null_component_exit_initialization", F.fmi2ExitInitializationMode(NULL));
    UNLOGGED("null_component_terminate", F.fmi2Terminate(NULL));
    UNLOGGED("null_component_reset", F.fmi2Reset(NULL));
    UNLOGGED("null_component_get_real", F.fmi2GetReal(NULL, &vr, 1, &r));
    UNLOGGED("null_component_get_integer", F.fmi2GetInteger(NULL, &vr, 1, &i));
    UNLOGGED("null_component_get_boolean", F.fmi2GetBoolean(NULL, &vr, 1, &b));
    UNLOGGED("null_component_get_string", F.fmi2GetString(NULL, &vr, 1, &s));
    UNLOGGED("null_component_set_real", F.fmi2SetReal(NULL, &vr, 1, &r));
    UNLOGGED("null_component_set_integer", F.fmi2SetInteger(NULL, &vr, 1, &i));
    UNLOGGED("null_component_set_boolean", F.fmi2SetBoolean(NULL, &vr, 1, &b));
    UNLOGGED("null_component_set_string", F.fmi2SetString(NULL, &vr, 1, &s));
    UNLOGGED("null_component_get_fmu_state", F.fmi2GetFMUstate(NULL, &state));
    UNLOGGED("null_component_set_fmu_state", F.fmi2SetFMUstate(NULL, state));
    UNLOGGED("null_component_free_fmu_state", F.fmi2FreeFMUstate(NULL, &state));
    UNLOGGED("null_component_serialized_size", F.fmi2SerializedFMUstateSize(NULL, state, &size));
    UNLOGGED("null_component_serialize", F.fmi2SerializeFMUstate(NULL, state, bytes, sizeof bytes));
    UNLOGGED("null_component_deserialize", F.fmi2DeSerializeFMUstate(NULL, bytes, sizeof bytes, &state));
    report("null_component_no_state_created", state == NULL, "an FMU state was returned");
    UNLOGGED("null_component_directional_derivative",
             F.fmi2GetDirectionalDerivative(NULL, &vr, 1, &vr, 1, &r, x));
    UNLOGGED("null_component_enter_event_mode", F.fmi2EnterEventMode(NULL));
    UNLOGGED("null_component_new_discrete_states", F.fmi2NewDiscreteStates(NULL, &info));
    UNLOGGED("null_component_enter_continuous_time_mode", F.fmi2EnterContinuousTimeMode(NULL));
    UNLOGGED("null_component_completed_integrator_step", F.fmi2CompletedIntegratorStep(NULL, fmi2True, &b, &b2));
    UNLOGGED("null_component_set_time", F.fmi2SetTime(NULL, 0.0));
    UNLOGGED("null_component_set_continuous_states", F.fmi2SetContinuousStates(NULL, x, (size_t)N_STATES));
    UNLOGGED("null_component_get_derivatives", F.fmi2GetDerivatives(NULL, x, (size_t)N_STATES));
    UNLOGGED("null_component_get_event_indicators", F.fmi2GetEventIndicators(NULL, x, 0));
    UNLOGGED("null_component_get_continuous_states", F.fmi2GetContinuousStates(NULL, x, (size_t)N_STATES));
    UNLOGGED("null_component_get_nominals", F.fmi2GetNominalsOfContinuousStates(NULL, x, (size_t)N_STATES));
    UNLOGGED("null_component_set_real_input_derivatives", F.fmi2SetRealInputDerivatives(NULL, &vr, 1, &i, &r));
    UNLOGGED("null_component_get_real_output_derivatives", F.fmi2GetRealOutputDerivatives(NULL, &vr, 1, &i, &r));
    UNLOGGED("null_component_do_step", F.fmi2DoStep(NULL, 0.0, 1e-3, fmi2True));
    UNLOGGED("null_component_cancel_step", F.fmi2CancelStep(NULL));
    {
        fmi2Status value = fmi2OK;
        UNLOGGED("null_component_get_status", F.fmi2GetStatus(NULL, fmi2DoStepStatus, &value));
    }
    UNLOGGED("null_component_get_real_status", F.fmi2GetRealStatus(NULL, fmi2LastSuccessfulTime, &r));
    UNLOGGED("null_component_get_integer_status", F.fmi2GetIntegerStatus(NULL, fmi2DoStepStatus, &i));
    UNLOGGED("null_component_get_boolean_status", F.fmi2GetBooleanStatus(NULL, fmi2Terminated, &b));
    st = F.fmi2GetStringStatus(NULL, fmi2PendingStatus, &s);
    UNLOGGED("null_component_get_string_status", st);
}

/* ---- misuse of a Co-Simulation instance through its life cycle ---- */
static void check_cs_misuse(void) {
    fmi2Component c = instantiate("cs_misuse", fmi2CoSimulation, fmi2False);
    fmi2ValueReference vr[2];
    fmi2Real value[2], p0 = 0.0, nan = NAN, inf = INFINITY;
    fmi2Integer ivalue = 0;
    fmi2Boolean bvalue = fmi2False, b2 = fmi2False;
    fmi2String svalue = "text";
    fmi2String categories[2];
    fmi2Real x[64];
    fmi2EventInfo info;
    fmi2Status st_value = fmi2OK;
    int before;
    memset(x, 0, sizeof x);
    if (c == NULL) {
        report("cs_misuse_instantiate", 0, "fmi2Instantiate returned NULL");
        return;
    }

    /* -- Instantiated -- */
    MISUSE("dostep_before_initialization", F.fmi2DoStep(c, 0.0, 1e-3, fmi2True));
    vr[0] = VR_OUTPUT;
    MISUSE("get_real_in_instantiated", F.fmi2GetReal(c, vr, 1, value));
    vr[0] = VR_PARAM;
    MISUSE("get_real_parameter_in_instantiated", F.fmi2GetReal(c, vr, 1, value));
    MISUSE("exit_initialization_without_enter", F.fmi2ExitInitializationMode(c));
    MISUSE("terminate_in_instantiated", F.fmi2Terminate(c));
    MISUSE("get_status_in_instantiated", F.fmi2GetStatus(c, fmi2DoStepStatus, &st_value));
    vr[0] = VR_OUTPUT;
    vr[1] = VR_INPUT;
    value[0] = 1.0;
    MISUSE("directional_derivative_in_instantiated", F.fmi2GetDirectionalDerivative(c, vr, 1, vr + 1, 1, value, x));

    categories[0] = "logEvents";
    categories[1] = "logNoSuchCategory";
    MISUSE("set_debug_logging_unknown_category", F.fmi2SetDebugLogging(c, fmi2True, 2, categories));
    MISUSE("set_debug_logging_null_categories", F.fmi2SetDebugLogging(c, fmi2True, 1, NULL));
    categories[1] = NULL;
    MISUSE("set_debug_logging_null_category", F.fmi2SetDebugLogging(c, fmi2True, 2, categories));
    CORRECT("set_debug_logging_known_category", F.fmi2SetDebugLogging(c, fmi2False, 1, categories));
    CORRECT("set_debug_logging_no_category", F.fmi2SetDebugLogging(c, fmi2False, 0, NULL));

    MISUSE("setup_experiment_tolerance_zero", F.fmi2SetupExperiment(c, fmi2True, 0.0, 0.0, fmi2False, 0.0));
    MISUSE("setup_experiment_tolerance_nan", F.fmi2SetupExperiment(c, fmi2True, nan, 0.0, fmi2False, 0.0));
    MISUSE("setup_experiment_start_nan", F.fmi2SetupExperiment(c, fmi2False, 0.0, nan, fmi2False, 0.0));
    MISUSE("setup_experiment_stop_before_start", F.fmi2SetupExperiment(c, fmi2False, 0.0, 1.0, fmi2True, 0.5));

    vr[0] = VR_PARAM;
    MISUSE("set_real_nan_parameter_instantiated", F.fmi2SetReal(c, vr, 1, &nan));
    MISUSE("set_real_inf_parameter_instantiated", F.fmi2SetReal(c, vr, 1, &inf));
    vr[0] = VR_INPUT;
    MISUSE("set_real_nan_input_instantiated", F.fmi2SetReal(c, vr, 1, &nan));
    vr[0] = VR_OUTPUT;
    value[0] = 1.0;
    MISUSE("set_real_output_instantiated", F.fmi2SetReal(c, vr, 1, value));
    vr[0] = VR_FIXED_STEP;
    value[0] = -1e-3;
    MISUSE("set_real_negative_fixed_step", F.fmi2SetReal(c, vr, 1, value));
    vr[0] = VR_UNKNOWN;
    value[0] = 1.0;
    MISUSE("set_real_unknown_vr", F.fmi2SetReal(c, vr, 1, value));
    vr[0] = VR_HUGE;
    MISUSE("set_real_unknown_vr_max", F.fmi2SetReal(c, vr, 1, value));
    MISUSE("set_real_null_vr", F.fmi2SetReal(c, NULL, 1, value));
    vr[0] = VR_INPUT;
    MISUSE("set_real_null_value", F.fmi2SetReal(c, vr, 1, NULL));
    CORRECT("set_real_zero_count_null_arrays", F.fmi2SetReal(c, NULL, 0, NULL));

    /* -- Initialization Mode -- */
    CORRECT("setup_experiment", F.fmi2SetupExperiment(c, fmi2True, 1e-6, 0.0, fmi2True, 1.0));
    CORRECT("enter_initialization", F.fmi2EnterInitializationMode(c));
    MISUSE("enter_initialization_twice", F.fmi2EnterInitializationMode(c));
    MISUSE("setup_experiment_in_initialization", F.fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    vr[0] = VR_PARAM;
    CORRECT("get_real_parameter_in_initialization", F.fmi2GetReal(c, vr, 1, &p0));
    MISUSE("set_real_nan_parameter_initialization", F.fmi2SetReal(c, vr, 1, &nan));
    vr[1] = VR_INPUT;
    value[0] = p0;
    value[1] = nan;
    MISUSE("set_real_batch_with_nan_input", F.fmi2SetReal(c, vr, 2, value));
    value[0] = p0 + 12345.0;
    value[1] = 0.0;
    vr[1] = VR_UNKNOWN;
    MISUSE("set_real_batch_with_unknown_vr", F.fmi2SetReal(c, vr, 2, value));
    value[0] = -1.0;
    before = n_log_error;
    if (F.fmi2GetReal(c, vr, 1, value) == fmi2OK && n_log_error == before)
        report("rejected_set_changes_nothing", value[0] == p0, "parameter is %.17g, was %.17g", value[0], p0);
    else
        report("rejected_set_changes_nothing", 0, "fmi2GetReal failed");
    vr[0] = VR_OUTPUT;
    value[0] = 1.0;
    MISUSE("set_real_output_initialization", F.fmi2SetReal(c, vr, 1, value));
    vr[0] = VR_UNKNOWN;
    MISUSE("get_real_unknown_vr", F.fmi2GetReal(c, vr, 1, value));
    vr[0] = VR_HUGE;
    MISUSE("get_real_unknown_vr_max", F.fmi2GetReal(c, vr, 1, value));
    vr[0] = VR_OUTPUT;
    vr[1] = VR_UNKNOWN;
    MISUSE("get_real_batch_with_unknown_vr", F.fmi2GetReal(c, vr, 2, value));
    MISUSE("get_real_null_vr", F.fmi2GetReal(c, NULL, 1, value));
    MISUSE("get_real_null_value", F.fmi2GetReal(c, vr, 1, NULL));
    CORRECT("get_real_zero_count_null_arrays", F.fmi2GetReal(c, NULL, 0, NULL));
    vr[0] = (fmi2ValueReference)N_INTEGERS;
    MISUSE("get_integer_unknown_vr", F.fmi2GetInteger(c, vr, 1, &ivalue));
    MISUSE("set_integer_unknown_vr", F.fmi2SetInteger(c, vr, 1, &ivalue));
    vr[0] = (fmi2ValueReference)N_BOOLEANS;
    MISUSE("get_boolean_unknown_vr", F.fmi2GetBoolean(c, vr, 1, &bvalue));
    MISUSE("set_boolean_unknown_vr", F.fmi2SetBoolean(c, vr, 1, &bvalue));
    vr[0] = VR_HUGE;
    MISUSE("get_integer_unknown_vr_max", F.fmi2GetInteger(c, vr, 1, &ivalue));
    MISUSE("set_boolean_unknown_vr_max", F.fmi2SetBoolean(c, vr, 1, &bvalue));
    vr[0] = 0;
    MISUSE("get_string_unknown_vr", F.fmi2GetString(c, vr, 1, &svalue));
    MISUSE("set_string_unknown_vr", F.fmi2SetString(c, vr, 1, &svalue));
    MISUSE("get_integer_null_vr", F.fmi2GetInteger(c, NULL, 1, &ivalue));
    MISUSE("set_boolean_null_vr", F.fmi2SetBoolean(c, NULL, 1, &bvalue));
    MISUSE("get_string_null_vr", F.fmi2GetString(c, NULL, 1, &svalue));
    MISUSE("get_integer_null_value", F.fmi2GetInteger(c, vr, 1, NULL));
    MISUSE("set_string_null_value", F.fmi2SetString(c, vr, 1, NULL));
    CORRECT("get_integer_zero_count", F.fmi2GetInteger(c, NULL, 0, NULL));
    vr[0] = VR_INPUT;
    value[0] = 0.5;
    CORRECT("set_real_input_initialization", F.fmi2SetReal(c, vr, 1, value));
    CORRECT("exit_initialization", F.fmi2ExitInitializationMode(c));

    /* -- Step Complete -- */
    MISUSE("exit_initialization_twice", F.fmi2ExitInitializationMode(c));
    MISUSE("enter_initialization_after_exit", F.fmi2EnterInitializationMode(c));
    vr[0] = VR_PARAM;
    value[0] = p0;
    MISUSE("set_real_parameter_after_initialization", F.fmi2SetReal(c, vr, 1, value));
    vr[0] = VR_INPUT;
    MISUSE("set_real_nan_input", F.fmi2SetReal(c, vr, 1, &nan));
    MISUSE("set_real_inf_input", F.fmi2SetReal(c, vr, 1, &inf));
    vr[0] = VR_OUTPUT;
    value[0] = 1.0;
    MISUSE("set_real_output", F.fmi2SetReal(c, vr, 1, value));
    vr[0] = VR_FIXED_STEP;
    value[0] = 1e-3;
    MISUSE("set_real_fixed_step_after_initialization", F.fmi2SetReal(c, vr, 1, value));
    vr[0] = VR_INPUT;
    value[0] = 1.0;
    CORRECT("set_real_input", F.fmi2SetReal(c, vr, 1, value));

    /* Model Exchange functions on a Co-Simulation instance */
    MISUSE("cs_enter_event_mode", F.fmi2EnterEventMode(c));
    MISUSE("cs_new_discrete_states", F.fmi2NewDiscreteStates(c, &info));
    MISUSE("cs_enter_continuous_time_mode", F.fmi2EnterContinuousTimeMode(c));
    MISUSE("cs_completed_integrator_step", F.fmi2CompletedIntegratorStep(c, fmi2True, &bvalue, &b2));
    MISUSE("cs_set_time", F.fmi2SetTime(c, 0.0));
    MISUSE("cs_set_continuous_states", F.fmi2SetContinuousStates(c, x, (size_t)N_STATES));
    MISUSE("cs_get_derivatives", F.fmi2GetDerivatives(c, x, (size_t)N_STATES));
    MISUSE("cs_get_event_indicators", F.fmi2GetEventIndicators(c, x, (size_t)N_INDICATORS));
    MISUSE("cs_get_continuous_states", F.fmi2GetContinuousStates(c, x, (size_t)N_STATES));
    MISUSE("cs_get_nominals", F.fmi2GetNominalsOfContinuousStates(c, x, (size_t)N_STATES));

    /* communication steps */
    MISUSE("dostep_zero_step", F.fmi2DoStep(c, 0.0, 0.0, fmi2True));
    MISUSE("dostep_negative_step", F.fmi2DoStep(c, 0.0, -1e-3, fmi2True));
    MISUSE("dostep_nan_step", F.fmi2DoStep(c, 0.0, nan, fmi2True));
    MISUSE("dostep_inf_step", F.fmi2DoStep(c, 0.0, inf, fmi2True));
    MISUSE("dostep_wrong_communication_point", F.fmi2DoStep(c, 0.5, 1e-3, fmi2True));
    MISUSE("dostep_communication_point_in_past", F.fmi2DoStep(c, -1e-3, 1e-3, fmi2True));
    MISUSE("dostep_nan_communication_point", F.fmi2DoStep(c, nan, 1e-3, fmi2True));
    CORRECT("dostep_after_rejected_steps", F.fmi2DoStep(c, 0.0, 1e-3, fmi2True));
    value[0] = -1.0;
    CORRECT("get_real_status_last_successful_time", F.fmi2GetRealStatus(c, fmi2LastSuccessfulTime, value));
    report("rejected_steps_keep_time", fabs(value[0] - 1e-3) < 1e-15, "time is %.17g, expected 1e-3", value[0]);
    MISUSE("dostep_stale_communication_point", F.fmi2DoStep(c, 0.0, 1e-3, fmi2True));
    CORRECT("get_status", F.fmi2GetStatus(c, fmi2DoStepStatus, &st_value));
    report("get_status_value", st_value == fmi2OK, "status is %s", status_text(st_value));
    MISUSE("get_status_unknown_kind", F.fmi2GetStatus(c, fmi2PendingStatus, &st_value));
    MISUSE("get_status_null_value", F.fmi2GetStatus(c, fmi2DoStepStatus, NULL));
    MISUSE("get_real_status_null_value", F.fmi2GetRealStatus(c, fmi2LastSuccessfulTime, NULL));
    MISUSE("get_integer_status", F.fmi2GetIntegerStatus(c, fmi2DoStepStatus, &ivalue));
    MISUSE("get_string_status", F.fmi2GetStringStatus(c, fmi2PendingStatus, &svalue));
    MISUSE("cancel_step", F.fmi2CancelStep(c));
    vr[0] = VR_INPUT;
    ivalue = 1;
    value[0] = 0.0;
    MISUSE("set_real_input_derivatives", F.fmi2SetRealInputDerivatives(c, vr, 1, &ivalue, value));
    vr[0] = VR_OUTPUT;
    MISUSE("get_real_output_derivatives", F.fmi2GetRealOutputDerivatives(c, vr, 1, &ivalue, value));

    /* directional derivatives */
    vr[0] = VR_OUTPUT;
    vr[1] = VR_INPUT;
    value[0] = 1.0;
    CORRECT("directional_derivative", F.fmi2GetDirectionalDerivative(c, vr, 1, vr + 1, 1, value, x));
    vr[0] = VR_HUGE;
    MISUSE("directional_derivative_unknown_vr", F.fmi2GetDirectionalDerivative(c, vr, 1, vr + 1, 1, value, x));
    vr[0] = VR_OUTPUT;
    vr[1] = VR_OUTPUT;
    MISUSE("directional_derivative_algebraic_as_known", F.fmi2GetDirectionalDerivative(c, vr, 1, vr + 1, 1, value, x));
    vr[1] = VR_INPUT;
    MISUSE("directional_derivative_nan_seed", F.fmi2GetDirectionalDerivative(c, vr, 1, vr + 1, 1, &nan, x));
    MISUSE("directional_derivative_null_result", F.fmi2GetDirectionalDerivative(c, vr, 1, vr + 1, 1, value, NULL));

    /* -- Terminated -- */
    CORRECT("terminate", F.fmi2Terminate(c));
    MISUSE("terminate_twice", F.fmi2Terminate(c));
    MISUSE("dostep_after_terminate", F.fmi2DoStep(c, 1e-3, 1e-3, fmi2True));
    vr[0] = VR_INPUT;
    value[0] = 0.0;
    MISUSE("set_real_input_after_terminate", F.fmi2SetReal(c, vr, 1, value));
    vr[0] = VR_OUTPUT;
    CORRECT("get_real_after_terminate", F.fmi2GetReal(c, vr, 1, value));
    report("output_finite_after_terminate", isfinite(value[0]), "output is %g", value[0]);
    F.fmi2FreeInstance(c);
}

/* The serialized layout (fmi2_shell.c): magic, version and GUID length (unsigned), the
 * GUID, then the snapshot head and the values. */
#define SERIAL_HEADER (3 * sizeof(unsigned))
#define HEAD_T_NEXT 16
#define HEAD_TOLERANCE 24
#define HEAD_STATE 32

/* A rejected deserialization: fmi2Error, logged, and no FMU state handed out. */
static void deserialize_misuse(const char *name, fmi2Component c, const fmi2Byte *bytes, size_t size) {
    fmi2FMUstate out = NULL;
    int before = n_log_error;
    fmi2Status st = F.fmi2DeSerializeFMUstate(c, bytes, size, &out);
    int logged = n_log_error - before;
    report(name, st == fmi2Error && logged > 0 && out == NULL, "returned %s with %d fmi2Error log message(s)%s",
           status_text(st), logged, out ? ", and an FMU state" : "");
    if (out) F.fmi2FreeFMUstate(c, &out);
}

/* ---- FMU state misuse ---- */
static void check_state_misuse(void) {
    fmi2Component c = initialized("state_misuse", fmi2CoSimulation);
    fmi2FMUstate state = NULL, out = NULL;
    unsigned foreign[64];
    fmi2Byte *buffer = NULL, *garbage = NULL;
    size_t size = 0, i;
    unsigned seed = 12345u;
    if (c == NULL) return;
    memset(foreign, 0xA5, sizeof foreign);

    MISUSE("get_fmu_state_null", F.fmi2GetFMUstate(c, NULL));
    MISUSE("set_fmu_state_null", F.fmi2SetFMUstate(c, NULL));
    MISUSE("free_fmu_state_null", F.fmi2FreeFMUstate(c, NULL));
    CORRECT("free_fmu_state_pointing_to_null", F.fmi2FreeFMUstate(c, &state));
    MISUSE("set_fmu_state_foreign", F.fmi2SetFMUstate(c, (fmi2FMUstate)foreign));
    out = (fmi2FMUstate)foreign;
    MISUSE("get_fmu_state_into_foreign", F.fmi2GetFMUstate(c, &out));
    report("get_fmu_state_foreign_untouched", out == (fmi2FMUstate)foreign && foreign[0] == 0xA5A5A5A5u,
           "the foreign state was changed");
    MISUSE("serialized_size_null_state", F.fmi2SerializedFMUstateSize(c, NULL, &size));
    MISUSE("serialize_null_state", F.fmi2SerializeFMUstate(c, NULL, (fmi2Byte *)foreign, sizeof foreign));
    MISUSE("serialize_foreign_state", F.fmi2SerializeFMUstate(c, (fmi2FMUstate)foreign, (fmi2Byte *)foreign, sizeof foreign));

    CORRECT("get_fmu_state", F.fmi2GetFMUstate(c, &state));
    MISUSE("serialized_size_null_size", F.fmi2SerializedFMUstateSize(c, state, NULL));
    CORRECT("serialized_size", F.fmi2SerializedFMUstateSize(c, state, &size));
    if (state == NULL || size < 16 || size > (1u << 20)) {
        report("serialized_size_value", 0, "size %zu", size);
        F.fmi2FreeFMUstate(c, &state);
        F.fmi2FreeInstance(c);
        return;
    }
    buffer = (fmi2Byte *)malloc(size);
    garbage = (fmi2Byte *)malloc(size + 1);
    MISUSE("serialize_null_buffer", F.fmi2SerializeFMUstate(c, state, NULL, size));
    MISUSE("serialize_short_buffer", F.fmi2SerializeFMUstate(c, state, buffer, size - 1));
    CORRECT("serialize", F.fmi2SerializeFMUstate(c, state, buffer, size));

    MISUSE("deserialize_null_bytes", F.fmi2DeSerializeFMUstate(c, NULL, size, &out));
    MISUSE("deserialize_null_state", F.fmi2DeSerializeFMUstate(c, buffer, size, NULL));
    out = NULL;
    for (i = 0; i < size + 1; i++) {
        seed = seed * 1103515245u + 12345u;
        garbage[i] = (fmi2Byte)(seed >> 16);
    }
    deserialize_misuse("deserialize_garbage", c, garbage, size);
    deserialize_misuse("deserialize_garbage_wrong_size", c, garbage, size + 1);
    deserialize_misuse("deserialize_garbage_short", c, garbage, 7);
    deserialize_misuse("deserialize_empty", c, garbage, 0);
    deserialize_misuse("deserialize_truncated", c, buffer, size - 1);
    /* the right header (magic, version and GUID) followed by garbage */
    memcpy(garbage, buffer, size);
    for (i = SERIAL_HEADER + strlen(GUID); i < size; i++) garbage[i] = 0xFF;
    deserialize_misuse("deserialize_corrupt_body", c, garbage, size);
    memcpy(garbage, buffer, size);
    garbage[4] ^= 0x01; /* the layout version */
    deserialize_misuse("deserialize_other_version", c, garbage, size);
    memcpy(garbage, buffer, size);
    garbage[3] ^= 0x10; /* the magic word */
    deserialize_misuse("deserialize_bad_magic", c, garbage, size);
    memcpy(garbage, buffer, size);
    garbage[SERIAL_HEADER + 1] ^= 0x01; /* inside the GUID text */
    deserialize_misuse("deserialize_other_guid", c, garbage, size);
    {
        /* The snapshot head, after the header and the GUID: time, step size, t_next,
         * tolerance (doubles), state, flags (ints). */
        size_t head = SERIAL_HEADER + strlen(GUID);
        double nan_value = NAN, bad_tolerance = 2.0;
        int bad_state;
        memcpy(garbage, buffer, size);
        memcpy(garbage + head, &nan_value, sizeof nan_value);
        deserialize_misuse("deserialize_nan_time", c, garbage, size);
        memcpy(garbage, buffer, size);
        memcpy(garbage + head + HEAD_T_NEXT, &nan_value, sizeof nan_value);
        deserialize_misuse("deserialize_nan_t_next", c, garbage, size);
        memcpy(garbage, buffer, size);
        memcpy(garbage + head + HEAD_TOLERANCE, &bad_tolerance, sizeof bad_tolerance);
        deserialize_misuse("deserialize_bad_tolerance", c, garbage, size);
        memcpy(garbage, buffer, size);
        bad_state = 0;
        memcpy(garbage + head + HEAD_STATE, &bad_state, sizeof bad_state);
        deserialize_misuse("deserialize_state_zero", c, garbage, size);
        memcpy(garbage, buffer, size);
        bad_state = 0x7F; /* every state at once */
        memcpy(garbage + head + HEAD_STATE, &bad_state, sizeof bad_state);
        deserialize_misuse("deserialize_state_mixture", c, garbage, size);
        memcpy(garbage, buffer, size);
        bad_state = -1;
        memcpy(garbage + head + HEAD_STATE, &bad_state, sizeof bad_state);
        deserialize_misuse("deserialize_state_negative", c, garbage, size);
        memcpy(garbage, buffer, size);
        bad_state = 1 << 7; /* beyond the last state */
        memcpy(garbage + head + HEAD_STATE, &bad_state, sizeof bad_state);
        deserialize_misuse("deserialize_state_unknown_bit", c, garbage, size);
    }
    out = NULL;
    CORRECT("deserialize_valid", F.fmi2DeSerializeFMUstate(c, buffer, size, &out));
    CORRECT("set_deserialized_state", F.fmi2SetFMUstate(c, out));
    CORRECT("dostep_after_set_state", F.fmi2DoStep(c, 0.0, 1e-3, fmi2True));
    CORRECT("free_deserialized_state", F.fmi2FreeFMUstate(c, &out));
    report("free_fmu_state_clears_pointer", out == NULL, "pointer not cleared");
    CORRECT("free_fmu_state", F.fmi2FreeFMUstate(c, &state));
    free(buffer);
    free(garbage);
    F.fmi2FreeInstance(c);
}

/* ---- Model Exchange: CS functions refused, argument checks, a short correct run ---- */
static void check_me(void) {
    fmi2Component c = instantiate("me", fmi2ModelExchange, fmi2False);
    fmi2ValueReference vr = VR_INPUT;
    fmi2Real x[64], dx[64], r = 0.0, nan = NAN;
    fmi2Integer order = 1;
    fmi2Status st = fmi2OK;
    fmi2Integer ivalue = 0;
    fmi2Boolean bvalue = fmi2False, terminate = fmi2False;
    fmi2String svalue = NULL;
    fmi2EventInfo info;
    int k;
    if (c == NULL) {
        report("me_instantiate", 0, "fmi2Instantiate returned NULL");
        return;
    }
    MISUSE("me_enter_continuous_time_mode_in_instantiated", F.fmi2EnterContinuousTimeMode(c));
    MISUSE("me_get_derivatives_in_instantiated", F.fmi2GetDerivatives(c, dx, (size_t)N_STATES));
    MISUSE("me_new_discrete_states_in_instantiated", F.fmi2NewDiscreteStates(c, &info));
    MISUSE("me_enter_event_mode_in_instantiated", F.fmi2EnterEventMode(c));
    MISUSE("me_set_time_in_instantiated", F.fmi2SetTime(c, 0.0));
    MISUSE("me_get_event_indicators_in_instantiated", F.fmi2GetEventIndicators(c, x, (size_t)N_INDICATORS));
    MISUSE("me_completed_integrator_step_in_instantiated", F.fmi2CompletedIntegratorStep(c, fmi2True, &bvalue, &terminate));
    CORRECT("me_setup_experiment", F.fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CORRECT("me_enter_initialization", F.fmi2EnterInitializationMode(c));
    MISUSE("me_new_discrete_states_in_initialization", F.fmi2NewDiscreteStates(c, &info));
    MISUSE("me_enter_event_mode_in_initialization", F.fmi2EnterEventMode(c));
    CORRECT("me_get_event_indicators_in_initialization", F.fmi2GetEventIndicators(c, x, (size_t)N_INDICATORS));
    CORRECT("me_exit_initialization", F.fmi2ExitInitializationMode(c));
    MISUSE("me_completed_integrator_step_in_event_mode", F.fmi2CompletedIntegratorStep(c, fmi2True, &bvalue, &terminate));
    CORRECT("me_enter_event_mode_in_event_mode", F.fmi2EnterEventMode(c));

    /* Co-Simulation functions on a Model Exchange instance */
    MISUSE("me_do_step", F.fmi2DoStep(c, 0.0, 1e-3, fmi2True));
    MISUSE("me_cancel_step", F.fmi2CancelStep(c));
    MISUSE("me_get_status", F.fmi2GetStatus(c, fmi2DoStepStatus, &st));
    MISUSE("me_get_real_status", F.fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &r));
    MISUSE("me_get_integer_status", F.fmi2GetIntegerStatus(c, fmi2DoStepStatus, &ivalue));
    MISUSE("me_get_boolean_status", F.fmi2GetBooleanStatus(c, fmi2Terminated, &bvalue));
    MISUSE("me_get_string_status", F.fmi2GetStringStatus(c, fmi2PendingStatus, &svalue));
    MISUSE("me_set_real_input_derivatives", F.fmi2SetRealInputDerivatives(c, &vr, 1, &order, &r));
    MISUSE("me_get_real_output_derivatives", F.fmi2GetRealOutputDerivatives(c, &vr, 1, &order, &r));

    MISUSE("me_new_discrete_states_null", F.fmi2NewDiscreteStates(c, NULL));
    {
        int passes = 0, ok = 1, before = n_log_error;
        info.newDiscreteStatesNeeded = fmi2True;
        while (ok && info.newDiscreteStatesNeeded && passes++ < 100)
            ok = F.fmi2NewDiscreteStates(c, &info) == fmi2OK;
        report("me_new_discrete_states", ok && !info.newDiscreteStatesNeeded && n_log_error == before,
               "%d passes, still needed %d (%s)", passes, info.newDiscreteStatesNeeded, last_message);
    }
    MISUSE("me_set_continuous_states_in_event_mode", F.fmi2SetContinuousStates(c, x, (size_t)N_STATES));
    CORRECT("me_enter_continuous_time_mode", F.fmi2EnterContinuousTimeMode(c));
    MISUSE("me_enter_continuous_time_mode_twice", F.fmi2EnterContinuousTimeMode(c));
    MISUSE("me_get_continuous_states_wrong_nx", F.fmi2GetContinuousStates(c, x, (size_t)N_STATES + 1));
    MISUSE("me_get_continuous_states_null", F.fmi2GetContinuousStates(c, NULL, (size_t)N_STATES));
    CORRECT("me_get_continuous_states", F.fmi2GetContinuousStates(c, x, (size_t)N_STATES));
    MISUSE("me_set_continuous_states_wrong_nx", F.fmi2SetContinuousStates(c, x, (size_t)N_STATES - 1));
    MISUSE("me_set_continuous_states_null", F.fmi2SetContinuousStates(c, NULL, (size_t)N_STATES));
    dx[0] = x[0];
    x[0] = nan;
    MISUSE("me_set_continuous_states_nan", F.fmi2SetContinuousStates(c, x, (size_t)N_STATES));
    x[0] = dx[0];
    MISUSE("me_get_derivatives_wrong_nx", F.fmi2GetDerivatives(c, dx, 0));
    MISUSE("me_get_derivatives_null", F.fmi2GetDerivatives(c, NULL, (size_t)N_STATES));
    MISUSE("me_get_event_indicators_wrong_ni", F.fmi2GetEventIndicators(c, dx, (size_t)N_INDICATORS + 1));
    if (N_INDICATORS > 0) MISUSE("me_get_event_indicators_null", F.fmi2GetEventIndicators(c, NULL, (size_t)N_INDICATORS));
    CORRECT("me_get_event_indicators", F.fmi2GetEventIndicators(c, dx, (size_t)N_INDICATORS));
    MISUSE("me_new_discrete_states_in_continuous_time_mode", F.fmi2NewDiscreteStates(c, &info));
    MISUSE("me_set_real_fixed_step_in_continuous_time_mode", F.fmi2SetReal(c, &VR_FIXED_STEP, 1, &r));
    MISUSE("me_get_nominals_wrong_nx", F.fmi2GetNominalsOfContinuousStates(c, dx, 3 * (size_t)N_STATES));
    MISUSE("me_set_time_nan", F.fmi2SetTime(c, nan));
    MISUSE("me_completed_integrator_step_null", F.fmi2CompletedIntegratorStep(c, fmi2True, NULL, &terminate));
    r = 1.0;
    CORRECT("me_set_input", F.fmi2SetReal(c, &vr, 1, &r));
    {
        /* explicit Euler, 20 steps of 1 ms */
        int before = n_log_error, ok = 1;
        for (k = 0; k < 20 && ok; k++) {
            int j;
            ok = F.fmi2SetTime(c, k * 1e-3) == fmi2OK && F.fmi2GetDerivatives(c, dx, (size_t)N_STATES) == fmi2OK;
            for (j = 0; j < N_STATES; j++) x[j] += 1e-3 * dx[j];
            ok = ok && F.fmi2SetContinuousStates(c, x, (size_t)N_STATES) == fmi2OK &&
                 F.fmi2CompletedIntegratorStep(c, fmi2True, &bvalue, &terminate) == fmi2OK;
        }
        report("me_euler_run", ok && n_log_error == before && finite_all(x, (size_t)N_STATES), "failed at step %d (%s)", k, last_message);
    }
    {
        /* an event at the end: Event Mode, the iteration, back to Continuous-Time Mode */
        int passes = 0, ok, before = n_log_error;
        ok = F.fmi2EnterEventMode(c) == fmi2OK;
        info.newDiscreteStatesNeeded = fmi2True;
        while (ok && info.newDiscreteStatesNeeded && passes++ < 100) ok = F.fmi2NewDiscreteStates(c, &info) == fmi2OK;
        ok = ok && F.fmi2EnterContinuousTimeMode(c) == fmi2OK;
        report("me_event_iteration", ok && n_log_error == before, "(%s)", last_message);
    }
    CORRECT("me_terminate", F.fmi2Terminate(c));
    MISUSE("me_enter_event_mode_after_terminate", F.fmi2EnterEventMode(c));
    MISUSE("me_new_discrete_states_after_terminate", F.fmi2NewDiscreteStates(c, &info));
    CORRECT("me_get_event_indicators_after_terminate", F.fmi2GetEventIndicators(c, dx, (size_t)N_INDICATORS));
    F.fmi2FreeInstance(c);
}

/* ---- the correct path ---- */
#define N_STEPS 100

static fmi2ValueReference *ALL_VRS; /* 0 .. max(N_REALS, N_INTEGERS, N_BOOLEANS) - 1 */
static int N_ROW; /* values in a row of a trajectory: the reals, Integers and Booleans */

/* Every Real, Integer and Boolean variable into out (N_ROW values). */
static int read_all(fmi2Component c, double *out) {
    int i, ok = F.fmi2GetReal(c, ALL_VRS, (size_t)N_REALS, out) == fmi2OK;
    fmi2Integer *ints = (fmi2Integer *)calloc((size_t)(N_INTEGERS + N_BOOLEANS + 1), sizeof(fmi2Integer));
    ok = ok && F.fmi2GetInteger(c, ALL_VRS, (size_t)N_INTEGERS, ints) == fmi2OK;
    ok = ok && F.fmi2GetBoolean(c, ALL_VRS, (size_t)N_BOOLEANS, ints + N_INTEGERS) == fmi2OK;
    for (i = 0; i < N_INTEGERS + N_BOOLEANS; i++) out[N_REALS + i] = ints[i];
    free(ints);
    return ok;
}

static int finite_all(const double *v, size_t n) {
    size_t i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* Setup, initialization with the inputs driven, exit: 1 on success. */
static int start_run(fmi2Component c, double fixed_step) {
    fmi2ValueReference vr;
    fmi2Real value;
    int ok;
    vr = VR_FIXED_STEP;
    value = fixed_step;
    ok = F.fmi2SetReal(c, &vr, 1, &value) == fmi2OK;
    ok = ok && F.fmi2SetupExperiment(c, fmi2True, 1e-6, 0.0, fmi2True, 1.0) == fmi2OK;
    ok = ok && F.fmi2EnterInitializationMode(c) == fmi2OK;
    vr = VR_INPUT;
    value = 1.0;
    ok = ok && F.fmi2SetReal(c, &vr, 1, &value) == fmi2OK;
    ok = ok && F.fmi2ExitInitializationMode(c) == fmi2OK;
    return ok;
}

/* n steps from *t, every real read after each into traj (n rows): the steps done. */
static int run_steps(fmi2Component c, double *t, int n, double *traj) {
    int k;
    for (k = 0; k < n; k++) {
        if (F.fmi2DoStep(c, *t, STEP, fmi2True) != fmi2OK) return k;
        *t += STEP;
        if (!read_all(c, traj + (size_t)k * (size_t)N_ROW)) return k;
    }
    return n;
}

static void check_same(const char *name, const double *a, const double *b, size_t n) {
    size_t i;
    for (i = 0; i < n; i++)
        if (memcmp(&a[i], &b[i], sizeof(double)) != 0) break;
    report(name, i == n, "entry %zu (column %zu, row %zu) differs: %.17g vs %.17g", i, i % (size_t)N_ROW,
           i / (size_t)N_ROW, i < n ? a[i] : 0.0, i < n ? b[i] : 0.0);
}

static void check_correct_path(void) {
    const int half = N_STEPS / 2;
    size_t row = (size_t)N_ROW, total = (size_t)N_STEPS * row;
    double *traj1 = (double *)calloc(total, sizeof(double));
    double *traj2 = (double *)calloc(total, sizeof(double));
    double *traj3 = (double *)calloc(total, sizeof(double));
    fmi2Byte *bytes = NULL, *bytes2 = NULL;
    fmi2FMUstate state = NULL, copy = NULL;
    fmi2String categories[4] = {"logEvents", "logStatusWarning", "logStatusError", "logAll"};
    fmi2Component c, c2;
    size_t size = 0, size2 = 0;
    double t = 0.0, t_saved, t_status = -1.0;
    int before, done, ok;

    c = instantiate("correct", fmi2CoSimulation, fmi2True);
    report("correct_instantiate", c != NULL, "fmi2Instantiate returned NULL");
    if (c == NULL) goto out;
    CORRECT("correct_set_debug_logging", F.fmi2SetDebugLogging(c, fmi2True, 4, categories));
    before = n_log_error;
    report("correct_initialize", start_run(c, 0.0) && n_log_error == before, "(%s)", last_message);

    before = n_log_error;
    done = run_steps(c, &t, half, traj1);
    report("correct_first_half_dosteps", done == half && n_log_error == before, "%d of %d steps (%s)", done, half, last_message);
    t_saved = t;
    CORRECT("correct_get_fmu_state", F.fmi2GetFMUstate(c, &state));
    CORRECT("correct_get_fmu_state_overwrite", F.fmi2GetFMUstate(c, &state));
    before = n_log_error;
    done = run_steps(c, &t, N_STEPS - half, traj1 + half * row);
    report("correct_100_dosteps", done == N_STEPS - half && n_log_error == before, "%d of %d steps (%s)",
           half + done, N_STEPS, last_message);
    report("correct_outputs_finite", finite_all(traj1, total), "a value is not finite");
    {
        double first = traj1[VR_OUTPUT], last = traj1[(N_STEPS - 1) * row + VR_OUTPUT];
        report("correct_output_moves", first != last, "output vr %u stayed at %.17g", VR_OUTPUT, first);
    }

    /* get/set FMU state: replaying the second half gives identical values */
    CORRECT("correct_set_fmu_state", F.fmi2SetFMUstate(c, state));
    CORRECT("correct_time_after_set_state", F.fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &t_status));
    report("correct_restored_time", t_status == t_saved, "time %.17g, saved at %.17g", t_status, t_saved);
    t = t_saved;
    done = run_steps(c, &t, N_STEPS - half, traj2);
    report("correct_replay_dosteps", done == N_STEPS - half, "%d steps", done);
    check_same("fmu_state_roundtrip_identical", traj1 + half * row, traj2, (size_t)(N_STEPS - half) * row);

    /* serialize / deserialize: the same again, in this and in another instance */
    CORRECT("correct_serialized_size", F.fmi2SerializedFMUstateSize(c, state, &size));
    bytes = (fmi2Byte *)malloc(size ? size : 1);
    CORRECT("correct_serialize", F.fmi2SerializeFMUstate(c, state, bytes, size));
    CORRECT("correct_deserialize", F.fmi2DeSerializeFMUstate(c, bytes, size, &copy));
    CORRECT("correct_serialized_size_copy", F.fmi2SerializedFMUstateSize(c, copy, &size2));
    report("serialized_size_stable", size == size2, "%zu vs %zu", size, size2);
    bytes2 = (fmi2Byte *)malloc(size2 ? size2 : 1);
    CORRECT("correct_serialize_copy", F.fmi2SerializeFMUstate(c, copy, bytes2, size2));
    report("serialize_roundtrip_bytes_identical", size == size2 && memcmp(bytes, bytes2, size) == 0, "bytes differ");
    CORRECT("correct_set_deserialized_state", F.fmi2SetFMUstate(c, copy));
    t = t_saved;
    memset(traj2, 0, total * sizeof(double));
    done = run_steps(c, &t, N_STEPS - half, traj2);
    report("correct_deserialized_dosteps", done == N_STEPS - half, "%d steps", done);
    check_same("serialize_roundtrip_identical", traj1 + half * row, traj2, (size_t)(N_STEPS - half) * row);

    c2 = instantiate("correct_second", fmi2CoSimulation, fmi2False);
    if (c2 != NULL) {
        fmi2FMUstate other = NULL;
        CORRECT("second_instance_deserialize", F.fmi2DeSerializeFMUstate(c2, bytes, size, &other));
        CORRECT("second_instance_set_state", F.fmi2SetFMUstate(c2, other));
        t = t_saved;
        memset(traj2, 0, total * sizeof(double));
        done = run_steps(c2, &t, N_STEPS - half, traj2);
        report("second_instance_dosteps", done == N_STEPS - half, "%d steps", done);
        check_same("second_instance_identical", traj1 + half * row, traj2, (size_t)(N_STEPS - half) * row);
        CORRECT("second_instance_free_state", F.fmi2FreeFMUstate(c2, &other));
        CORRECT("second_instance_terminate", F.fmi2Terminate(c2));
        F.fmi2FreeInstance(c2);
    } else {
        report("second_instance_instantiate", 0, "fmi2Instantiate returned NULL");
    }
    CORRECT("correct_free_fmu_state", F.fmi2FreeFMUstate(c, &state));
    CORRECT("correct_free_fmu_state_copy", F.fmi2FreeFMUstate(c, &copy));

    /* reset and re-run: the whole trajectory again */
    CORRECT("correct_reset", F.fmi2Reset(c));
    MISUSE("get_real_after_reset", F.fmi2GetReal(c, ALL_VRS, 1, traj3));
    MISUSE("dostep_after_reset", F.fmi2DoStep(c, t, STEP, fmi2True));
    before = n_log_error;
    report("correct_reinitialize", start_run(c, 0.0) && n_log_error == before, "(%s)", last_message);
    t = 0.0;
    done = run_steps(c, &t, N_STEPS, traj3);
    report("correct_rerun_dosteps", done == N_STEPS, "%d steps", done);
    check_same("reset_rerun_identical", traj1, traj3, total);
    CORRECT("correct_terminate", F.fmi2Terminate(c));
    CORRECT("correct_reset_after_terminate", F.fmi2Reset(c));
    F.fmi2FreeInstance(c);

    /* fixed-step Runge-Kutta 4 agrees with the adaptive integrator */
    c = instantiate("fixed_step", fmi2CoSimulation, fmi2False);
    if (c != NULL) {
        before = n_log_error;
        ok = start_run(c, 2.5e-4);
        t = 0.0;
        done = ok ? run_steps(c, &t, 10, traj3) : 0;
        report("fixed_step_run", ok && done == 10 && n_log_error == before, "%d steps (%s)", done, last_message);
        {
            double a = traj3[9 * row + VR_OUTPUT], b = traj1[9 * row + VR_OUTPUT];
            report("fixed_step_matches_adaptive", fabs(a - b) <= 1e-6 * fmax(1.0, fabs(b)), "%.17g vs %.17g", a, b);
        }
        F.fmi2FreeInstance(c);
    }
out:
    free(bytes);
    free(bytes2);
    free(traj1);
    free(traj2);
    free(traj3);
}

/* Values read after fmi2Terminate must be those at the final time, even when nothing
 * was read after the last step. */
static void check_terminate_values(void) {
    size_t row = (size_t)N_ROW;
    double *a = (double *)calloc(10 * row, sizeof(double));
    double *b = (double *)calloc(10 * row, sizeof(double));
    fmi2Component ca = instantiate("terminate_a", fmi2CoSimulation, fmi2False);
    fmi2Component cb = instantiate("terminate_b", fmi2CoSimulation, fmi2False);
    double ta = 0.0, tb = 0.0;
    int ok = ca && cb && start_run(ca, 0.0) && start_run(cb, 0.0);
    ok = ok && run_steps(ca, &ta, 10, a) == 10 && run_steps(cb, &tb, 9, b) == 9;
    ok = ok && F.fmi2DoStep(cb, tb, STEP, fmi2True) == fmi2OK; /* not read */
    ok = ok && F.fmi2Terminate(ca) == fmi2OK && F.fmi2Terminate(cb) == fmi2OK;
    ok = ok && read_all(cb, b + 9 * row);
    report("terminate_runs", ok, "a call failed (%s)", last_message);
    if (ok) check_same("get_real_after_terminate_current", a + 9 * row, b + 9 * row, row);
    if (ca) F.fmi2FreeInstance(ca);
    if (cb) F.fmi2FreeInstance(cb);
    free(a);
    free(b);
}

/* A diverging step (one fixed-step RK4 step over 1e300 s) ends in the Error state: the
 * values read there are those at the last good time, and only reads, fmi2Terminate,
 * fmi2Reset and fmi2FreeInstance remain. */
static void check_error_state(void) {
    size_t row = (size_t)N_ROW;
    double *a = (double *)calloc(5 * row, sizeof(double));
    double *b = (double *)calloc(5 * row, sizeof(double));
    fmi2Component ca = instantiate("error_a", fmi2CoSimulation, fmi2False);
    fmi2Component cb = instantiate("error_b", fmi2CoSimulation, fmi2False);
    fmi2ValueReference vr = VR_INPUT;
    fmi2Status status = fmi2OK;
    double ta = 0.0, tb = 0.0, value = 0.0;
    int ok = ca && cb && start_run(ca, DIVERGING_FIXED_STEP) && start_run(cb, DIVERGING_FIXED_STEP);
    ok = ok && run_steps(ca, &ta, 5, a) == 5 && run_steps(cb, &tb, 4, b) == 4;
    ok = ok && F.fmi2DoStep(cb, tb, STEP, fmi2True) == fmi2OK; /* not read */
    tb += STEP;
    report("error_state_setup", ok, "a call failed (%s)", last_message);
    if (!ok) goto out;
    MISUSE("dostep_diverging", F.fmi2DoStep(cb, tb, 1e300, fmi2True));
    CORRECT("get_status_in_error", F.fmi2GetStatus(cb, fmi2DoStepStatus, &status));
    report("get_status_reports_error", status == fmi2Error, "status is %s", status_text(status));
    CORRECT("get_real_status_in_error", F.fmi2GetRealStatus(cb, fmi2LastSuccessfulTime, &value));
    report("error_keeps_last_good_time", value == tb, "time %.17g, expected %.17g", value, tb);
    report("get_values_in_error", read_all(cb, b + 4 * row), "a read failed (%s)", last_message);
    check_same("get_real_in_error_is_last_good", a + 4 * row, b + 4 * row, row);
    MISUSE("dostep_in_error", F.fmi2DoStep(cb, tb, STEP, fmi2True));
    MISUSE("set_real_in_error", F.fmi2SetReal(cb, &vr, 1, &value));
    CORRECT("terminate_in_error", F.fmi2Terminate(cb));
    CORRECT("reset_after_error", F.fmi2Reset(cb));
    tb = 0.0;
    ok = start_run(cb, DIVERGING_FIXED_STEP) && run_steps(cb, &tb, 5, b) == 5;
    report("rerun_after_error", ok, "(%s)", last_message);
    if (ok) check_same("rerun_after_error_identical", a, b, 5 * row);
out:
    if (ca) F.fmi2FreeInstance(ca);
    if (cb) F.fmi2FreeInstance(cb);
    free(a);
    free(b);
}

/* ---- Integer and Boolean variables: setting rules, bounds, sizes ---- */
static void check_discrete(void) {
    fmi2Component c;
    fmi2ValueReference vr[2];
    fmi2Integer ivalue[2] = {0, 0}, before_value = 0;
    fmi2Boolean bvalue[2] = {fmi2False, fmi2False};
    fmi2EventInfo info;
    int before;
    if (N_INTEGERS == 0 && N_BOOLEANS == 0) return;
    c = instantiate("discrete", fmi2CoSimulation, fmi2False);
    if (c == NULL) {
        report("discrete_instantiate", 0, "fmi2Instantiate returned NULL");
        return;
    }
    if (N_INTEGERS > 0) {
        vr[0] = 0;
        MISUSE("get_integer_in_instantiated", F.fmi2GetInteger(c, vr, 1, ivalue));
        MISUSE("get_integer_null_value_instantiated", F.fmi2GetInteger(c, vr, 1, NULL));
        MISUSE("set_integer_null_value", F.fmi2SetInteger(c, vr, 1, NULL));
        MISUSE("set_integer_null_vr", F.fmi2SetInteger(c, NULL, 1, ivalue));
        CORRECT("set_integer_zero_count_null_arrays", F.fmi2SetInteger(c, NULL, 0, NULL));
    }
    if (N_BOOLEANS > 0) {
        vr[0] = 0;
        MISUSE("get_boolean_in_instantiated", F.fmi2GetBoolean(c, vr, 1, bvalue));
        MISUSE("set_boolean_null_value", F.fmi2SetBoolean(c, vr, 1, NULL));
        MISUSE("get_boolean_null_vr", F.fmi2GetBoolean(c, NULL, 1, bvalue));
    }
    if (INT_PARAM >= 0) {
        vr[0] = (fmi2ValueReference)INT_PARAM;
        ivalue[0] = (fmi2Integer)INT_PARAM_MAX + 1;
        MISUSE("set_integer_above_max", F.fmi2SetInteger(c, vr, 1, ivalue));
        ivalue[0] = (fmi2Integer)INT_PARAM_MAX;
        CORRECT("set_integer_parameter_instantiated", F.fmi2SetInteger(c, vr, 1, ivalue));
    }
    if (INT_OUTPUT >= 0) {
        vr[0] = (fmi2ValueReference)INT_OUTPUT;
        MISUSE("set_integer_output_instantiated", F.fmi2SetInteger(c, vr, 1, ivalue));
    }
    if (BOOL_OUTPUT >= 0) {
        vr[0] = (fmi2ValueReference)BOOL_OUTPUT;
        bvalue[0] = fmi2True;
        MISUSE("set_boolean_output_instantiated", F.fmi2SetBoolean(c, vr, 1, bvalue));
    }
    if (BOOL_INPUT >= 0) {
        vr[0] = (fmi2ValueReference)BOOL_INPUT;
        bvalue[0] = 2;
        MISUSE("set_boolean_not_true_or_false", F.fmi2SetBoolean(c, vr, 1, bvalue));
        bvalue[0] = -1;
        MISUSE("set_boolean_negative", F.fmi2SetBoolean(c, vr, 1, bvalue));
    }
    CORRECT("discrete_setup_experiment", F.fmi2SetupExperiment(c, fmi2True, 1e-6, 0.0, fmi2False, 0.0));
    CORRECT("discrete_enter_initialization", F.fmi2EnterInitializationMode(c));
    if (INT_PARAM >= 0) {
        vr[0] = (fmi2ValueReference)INT_PARAM;
        CORRECT("get_integer_parameter_initialization", F.fmi2GetInteger(c, vr, 1, &before_value));
        report("integer_parameter_value", before_value == (fmi2Integer)INT_PARAM_MAX, "%d, set %ld", before_value, INT_PARAM_MAX);
        vr[1] = (fmi2ValueReference)N_INTEGERS;
        ivalue[0] = 1;
        MISUSE("set_integer_batch_with_unknown_vr", F.fmi2SetInteger(c, vr, 2, ivalue));
        if (INT_INPUT >= 0) {
            vr[1] = (fmi2ValueReference)INT_INPUT;
            ivalue[1] = 1 << 30; /* beyond any max of the test models */
            MISUSE("set_integer_batch_out_of_bounds", F.fmi2SetInteger(c, vr, 2, ivalue));
        }
        before = n_log_error;
        ivalue[0] = -12345;
        if (F.fmi2GetInteger(c, vr, 1, ivalue) == fmi2OK && n_log_error == before)
            report("rejected_integer_set_changes_nothing", ivalue[0] == before_value, "%d, was %d", ivalue[0], before_value);
        else
            report("rejected_integer_set_changes_nothing", 0, "fmi2GetInteger failed");
    }
    CORRECT("discrete_exit_initialization", F.fmi2ExitInitializationMode(c));
    if (INT_PARAM >= 0) {
        vr[0] = (fmi2ValueReference)INT_PARAM;
        MISUSE("set_integer_parameter_after_initialization", F.fmi2SetInteger(c, vr, 1, &before_value));
    }
    if (INT_INPUT >= 0) {
        vr[0] = (fmi2ValueReference)INT_INPUT;
        ivalue[0] = 0;
        CORRECT("set_integer_input", F.fmi2SetInteger(c, vr, 1, ivalue));
        CORRECT("discrete_dostep_after_integer_input", F.fmi2DoStep(c, 0.0, STEP, fmi2True));
    }
    if (INT_OUTPUT >= 0) {
        vr[0] = (fmi2ValueReference)INT_OUTPUT;
        CORRECT("get_integer_output", F.fmi2GetInteger(c, vr, 1, ivalue));
        MISUSE("set_integer_output", F.fmi2SetInteger(c, vr, 1, ivalue));
    }
    if (BOOL_INPUT >= 0) {
        vr[0] = (fmi2ValueReference)BOOL_INPUT;
        bvalue[0] = fmi2False;
        CORRECT("set_boolean_input", F.fmi2SetBoolean(c, vr, 1, bvalue));
        CORRECT("get_boolean_input", F.fmi2GetBoolean(c, vr, 1, bvalue));
        report("boolean_input_value", bvalue[0] == fmi2False, "%d", bvalue[0]);
    }
    if (BOOL_OUTPUT >= 0) {
        vr[0] = (fmi2ValueReference)BOOL_OUTPUT;
        CORRECT("get_boolean_output", F.fmi2GetBoolean(c, vr, 1, bvalue));
        MISUSE("set_boolean_output", F.fmi2SetBoolean(c, vr, 1, bvalue));
    }
    CORRECT("discrete_terminate", F.fmi2Terminate(c));
    vr[0] = 0;
    if (N_INTEGERS > 0) MISUSE("set_integer_after_terminate", F.fmi2SetInteger(c, vr, 1, ivalue));
    if (N_INTEGERS > 0) CORRECT("get_integer_after_terminate", F.fmi2GetInteger(c, vr, 1, ivalue));
    F.fmi2FreeInstance(c);

    /* Model Exchange: discrete inputs only outside Continuous-Time Mode */
    if (INT_INPUT < 0 && BOOL_INPUT < 0) return;
    c = initialized("discrete_me", fmi2ModelExchange);
    if (c == NULL) return;
    vr[0] = (fmi2ValueReference)(INT_INPUT >= 0 ? INT_INPUT : BOOL_INPUT);
    ivalue[0] = 0;
    CORRECT("me_set_discrete_input_in_event_mode", INT_INPUT >= 0 ? F.fmi2SetInteger(c, vr, 1, ivalue)
                                                                  : F.fmi2SetBoolean(c, vr, 1, ivalue));
    CORRECT("me_discrete_new_discrete_states", F.fmi2NewDiscreteStates(c, &info));
    CORRECT("me_discrete_enter_continuous_time_mode", F.fmi2EnterContinuousTimeMode(c));
    /* the value it holds is accepted (importers such as FMPy set every input at every step) */
    CORRECT("me_set_same_discrete_input_in_continuous_time_mode", INT_INPUT >= 0 ? F.fmi2SetInteger(c, vr, 1, ivalue)
                                                                                 : F.fmi2SetBoolean(c, vr, 1, ivalue));
    ivalue[0] = 1;
    MISUSE("me_change_discrete_input_in_continuous_time_mode", INT_INPUT >= 0 ? F.fmi2SetInteger(c, vr, 1, ivalue)
                                                                              : F.fmi2SetBoolean(c, vr, 1, ivalue));
    F.fmi2FreeInstance(c);
}

/* ---- solver.fixed_step refusals: before any work, changing nothing ---- */
static void check_fixed_step_refusal(void) {
    fmi2Component c = instantiate("fixed_step_refusal", fmi2CoSimulation, fmi2False);
    fmi2ValueReference vr = VR_FIXED_STEP;
    fmi2Real step = 1e-11, t = -1.0;
    fmi2Status status = fmi2Error;
    int before = n_log_error;
    if (c == NULL) {
        report("fixed_step_refusal_instantiate", 0, "fmi2Instantiate returned NULL");
        return;
    }
    if (F.fmi2SetReal(c, &vr, 1, &step) != fmi2OK || F.fmi2SetupExperiment(c, fmi2False, 0, 0.0, fmi2False, 0) != fmi2OK ||
        F.fmi2EnterInitializationMode(c) != fmi2OK || F.fmi2ExitInitializationMode(c) != fmi2OK || n_log_error != before) {
        report("fixed_step_refusal_setup", 0, "(%s)", last_message);
        F.fmi2FreeInstance(c);
        return;
    }
    MISUSE("dostep_fixed_step_too_many_steps", F.fmi2DoStep(c, 0.0, 0.1, fmi2True));
    report("fixed_step_refusal_names_variable", strstr(last_message, "solver.fixed_step") != NULL, "message: %s", last_message);
    CORRECT("fixed_step_refusal_status", F.fmi2GetStatus(c, fmi2DoStepStatus, &status));
    CORRECT("fixed_step_refusal_time", F.fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &t));
    report("fixed_step_refusal_changes_nothing", status == fmi2OK && t == 0.0, "status %s, time %g", status_text(status), t);
    /* issue 19: 1e-4 s took 1e7 steps (6 s in one call, Ctrl-C unheard); now over the bound of 1e6 */
    MISUSE("dostep_fixed_step_over_the_work_bound", F.fmi2DoStep(c, 0.0, 1e-4, fmi2True));
    report("fixed_step_bound_named", strstr(last_message, "solver.fixed_step") != NULL
           && strstr(last_message, "at most 1000000 per fmi2DoStep") != NULL, "message: %s", last_message);
    CORRECT("dostep_fixed_step_short_step", F.fmi2DoStep(c, 0.0, 1e-8, fmi2True)); /* 1000 steps */
    F.fmi2FreeInstance(c);
}

int main(int argc, char **argv) {
    void *library;
    int i;
    if (argc < 4) {
        fprintf(stderr, "usage: %s <binary.so> <guid> <n_model_reals> [key=value ...]\n", argv[0]);
        return 2;
    }
    GUID = argv[2];
    N_REALS = atoi(argv[3]);
    for (i = 4; i < argc; i++) {
        char *eq = strchr(argv[i], '=');
        const char *value = eq ? eq + 1 : "";
        size_t key = eq ? (size_t)(eq - argv[i]) : strlen(argv[i]);
#define KEY(name) (key == strlen(name) && strncmp(argv[i], name, key) == 0)
        if (KEY("param")) VR_PARAM = (fmi2ValueReference)strtoul(value, NULL, 10);
        else if (KEY("input")) VR_INPUT = (fmi2ValueReference)strtoul(value, NULL, 10);
        else if (KEY("output")) VR_OUTPUT = (fmi2ValueReference)strtoul(value, NULL, 10);
        else if (KEY("states")) N_STATES = atoi(value);
        else if (KEY("indicators")) N_INDICATORS = atoi(value);
        else if (KEY("step")) STEP = strtod(value, NULL);
        else if (KEY("integers")) N_INTEGERS = atoi(value);
        else if (KEY("booleans")) N_BOOLEANS = atoi(value);
        else if (KEY("integer_param")) INT_PARAM = strtol(value, NULL, 10);
        else if (KEY("integer_param_max")) INT_PARAM_MAX = strtol(value, NULL, 10);
        else if (KEY("integer_input")) INT_INPUT = strtol(value, NULL, 10);
        else if (KEY("integer_output")) INT_OUTPUT = strtol(value, NULL, 10);
        else if (KEY("boolean_input")) BOOL_INPUT = strtol(value, NULL, 10);
        else if (KEY("boolean_output")) BOOL_OUTPUT = strtol(value, NULL, 10);
        else {
            fprintf(stderr, "unknown argument %s\n", argv[i]);
            return 2;
        }
#undef KEY
    }
    if (N_REALS <= 0 || (int)VR_PARAM >= N_REALS || (int)VR_INPUT >= N_REALS || (int)VR_OUTPUT >= N_REALS ||
        N_STATES <= 0 || N_STATES > 64 || N_INDICATORS < 0 || N_INDICATORS > 64 || !(STEP > 0) || N_INTEGERS < 0 ||
        N_BOOLEANS < 0 || INT_PARAM >= N_INTEGERS || INT_INPUT >= N_INTEGERS || INT_OUTPUT >= N_INTEGERS ||
        BOOL_INPUT >= N_BOOLEANS || BOOL_OUTPUT >= N_BOOLEANS) {
        fprintf(stderr, "bad arguments\n");
        return 2;
    }
    VR_FIXED_STEP = (fmi2ValueReference)N_REALS;
    VR_UNKNOWN = (fmi2ValueReference)N_REALS + 1;
    CALLBACKS = callbacks();

    library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        printf("FAIL dlopen: %s\n", dlerror());
        return 1;
    }
#define LOAD(name)                                                    \
    F.name = (name##TYPE *)dlsym(library, #name);                     \
    if (F.name == NULL) report("dlsym_" #name, 0, "symbol not exported");
    FMI2_API(LOAD)
#undef LOAD
    if (n_failures) {
        dlclose(library);
        return 1;
    }
    report("version", strcmp(F.fmi2GetVersion(), "2.0") == 0, "fmi2GetVersion is %s", F.fmi2GetVersion());
    report("types_platform", strcmp(F.fmi2GetTypesPlatform(), "default") == 0, "fmi2GetTypesPlatform is %s",
           F.fmi2GetTypesPlatform());

    N_ROW = N_REALS + N_INTEGERS + N_BOOLEANS;
    ALL_VRS = (fmi2ValueReference *)malloc(sizeof(fmi2ValueReference) * (size_t)N_ROW);
    for (i = 0; i < N_ROW; i++) ALL_VRS[i] = (fmi2ValueReference)i;

    check_instantiate();
    check_null_component();
    check_cs_misuse();
    check_state_misuse();
    check_me();
    check_discrete();
    check_fixed_step_refusal();
    check_correct_path();
    check_terminate_values();
    check_error_state();

    report("allocations_balanced", live_blocks == 0, "%ld blocks from allocateMemory not freed", live_blocks);
    report("logger_environment", n_log_bad_env == 0, "%d logger calls with a foreign componentEnvironment", n_log_bad_env);
    report("logger_arguments", n_log_bad_args == 0, "%d logger calls with a NULL argument", n_log_bad_args);
    free(ALL_VRS);
    dlclose(library);
    printf("# %d checks, %d failed, %d logger calls (%d fmi2Error)\n", n_checks, n_failures, n_log_calls, n_log_error);
    return n_failures ? 1 : 0;
}
