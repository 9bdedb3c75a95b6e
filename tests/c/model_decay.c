/* A purely continuous model, as the code generator writes one without a hybrid part:
 * der(x) = -k x + u, y = c x, with x(0) = x0 a calculated start.
 *
 * Real value references: k 0, c 1, x0 2 | x 3 | der(x) 4 | u 5 (input) | y 6 ;
 * solver.fixed_step 7. No Integer, Boolean or discrete variables, no indicators. */
#include "fixture_model.h"

static int initial(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    if (res[1]) res[1][0] = arg[0][2];
    return 0;
}
FIXTURE_WORK(initial, 2, 2)

static int ode(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    res[0][0] = -arg[ARG_P][0] * arg[ARG_X][0] + arg[ARG_U][0];
    return 0;
}
FIXTURE_WORK(ode, 5, 1)

static int outputs(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    SET(res, 0, arg[ARG_P][1] * arg[ARG_X][0]);
    return 0;
}
FIXTURE_WORK(outputs, 5, 1)

/* rows der(x), y; columns x, u */
static int jacobian(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    res[0][0] = -arg[ARG_P][0];
    res[0][1] = arg[ARG_P][1];
    res[0][2] = 1.0;
    res[0][3] = 0.0;
    return 0;
}
FIXTURE_WORK(jacobian, 5, 1)

static int indicators(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)arg; (void)res; (void)iw; (void)w; (void)mem;
    return 0;
}
FIXTURE_WORK(indicators, 5, 1)

static int event_update(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    res[1][0] = arg[ARG_X][0];
    res[2][0] = INFINITY;
    return 0;
}
FIXTURE_WORK(event_update, 6, 3)

static const char *const names[] = {"k", "c", "x0", "x", "der(x)", "u", "y"};
static const double start[] = {1.0, 2.0, 0.5, NAN, NAN, 0.0, NAN};
static const double minimum[] = {NAN, NAN, NAN, NAN, NAN, NAN, NAN};
static const double maximum[] = {NAN, NAN, NAN, NAN, NAN, NAN, NAN};
static const unsigned char state_start_exact[] = {0};

/* the Jacobian written dense: every entry a structural nonzero, column-major */
static const int jacobian_rows[] = {0, 1, 0, 1};
static const int jacobian_cols[] = {0, 0, 1, 1};

const ip3d_model_t ip3d_model = {
    .model_name = "Decay",
    .guid = "{b0a1c2d3-0000-4000-8000-000000000004}",
    .n_parameters = 3,
    .n_calculated = 0,
    .n_states = 1,
    .n_inputs = 1,
    .n_algebraics = 1,
    .start = start,
    .names = names,
    .minimum = minimum,
    .maximum = maximum,
    .state_start_exact = state_start_exact,
    .default_tolerance = 1e-6,
    .n_parameters_all = 3,
    .n_inputs_all = 1,
    .n_algebraics_all = 1,
    .n_discrete_reals = 0,
    .n_discrete = 0,
    .n_event_indicators = 0,
    .start_all = NULL,
    .discrete_start = NULL,
    .n_integers = 0,
    .integers = NULL,
    .n_booleans = 0,
    .booleans = NULL,
    .initial = FIXTURE_FUNCTION(initial),
    .ode = FIXTURE_FUNCTION(ode),
    .outputs = FIXTURE_FUNCTION(outputs),
    .jacobian = FIXTURE_FUNCTION(jacobian),
    .jacobian_nnz = 4,
    .jacobian_rows = jacobian_rows,
    .jacobian_cols = jacobian_cols,
    .indicators = FIXTURE_FUNCTION(indicators),
    .event_update = FIXTURE_FUNCTION(event_update),
};
