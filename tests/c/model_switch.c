/* Integer and Boolean inputs, parameters and outputs, no discrete states:
 *   der(x) = if enabled and on then k * (mode * u - x) else 0,  y = N * x,
 *   positive = x > 0 (a Boolean output, no event).
 *
 * Real value references: k 0 | x 1 | der(x) 2 | u 3 (input) | y 4 ; solver.fixed_step 5.
 * p = [k, N (Integer), enabled (Boolean)], u = [u, mode (Integer), on (Boolean)],
 * alg = [y, positive (Boolean)]. Integers: 0 N (1..10), 1 mode (0..2).
 * Booleans: 0 enabled, 1 on, 2 positive. */
#include "fixture_model.h"

enum { P_K, P_N, P_ENABLED };
enum { U_U, U_MODE, U_ON };

static int initial(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    if (res[1]) res[1][0] = arg[1][0];
    return 0;
}
FIXTURE_WORK(initial, 2, 2)

static int active(const double *u, const double *p) { return p[P_ENABLED] != 0.0 && u[U_ON] != 0.0; }

static int ode(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    const double *x = arg[ARG_X], *u = arg[ARG_U], *p = arg[ARG_P];
    (void)iw; (void)w; (void)mem;
    res[0][0] = active(u, p) ? p[P_K] * (u[U_MODE] * u[U_U] - x[0]) : 0.0;
    return 0;
}
FIXTURE_WORK(ode, 5, 1)

static int outputs(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    const double *x = arg[ARG_X], *p = arg[ARG_P];
    (void)iw; (void)w; (void)mem;
    res[0][0] = p[P_N] * x[0];
    res[0][1] = x[0] > 0 ? 1.0 : 0.0;
    return 0;
}
FIXTURE_WORK(outputs, 5, 1)

/* rows der(x), y; columns x, u */
static int jacobian(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    const double *u = arg[ARG_U], *p = arg[ARG_P];
    int on = active(u, p);
    (void)iw; (void)w; (void)mem;
    res[0][0] = on ? -p[P_K] : 0.0;
    res[0][1] = p[P_N];
    res[0][2] = on ? p[P_K] * u[U_MODE] : 0.0;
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

static const char *const names[] = {"k", "x", "der(x)", "u", "y"};
static const double start[] = {2.0, 0.0, NAN, 1.0, NAN};
static const double minimum[] = {0.0, NAN, NAN, -10.0, NAN};
static const double maximum[] = {100.0, NAN, NAN, 10.0, NAN};
static const unsigned char state_start_exact[] = {1};
/* start of p[1..2] (N, enabled), then u[1..2] (mode, on) */
static const double start_all[] = {3.0, 1.0, 1.0, 1.0};
static const ip3d_discrete_ref integers[] = {{IP3D_IN_P, P_N, "N", 1.0, 10.0, 0}, {IP3D_IN_U, U_MODE, "mode", 0.0, 2.0, 0}};
static const ip3d_discrete_ref booleans[] = {
    {IP3D_IN_P, P_ENABLED, "enabled", NAN, NAN, 0}, {IP3D_IN_U, U_ON, "on", NAN, NAN, 0}, {IP3D_IN_ALG, 1, "positive", NAN, NAN, 0}};

/* the Jacobian written dense: every entry a structural nonzero, column-major */
static const int jacobian_rows[] = {0, 1, 0, 1};
static const int jacobian_cols[] = {0, 0, 1, 1};

const ip3d_model_t ip3d_model = {
    .model_name = "Switch",
    .guid = "{b0a1c2d3-0000-4000-8000-000000000003}",
    .n_parameters = 1,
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
    .n_inputs_all = 3,
    .n_algebraics_all = 2,
    .n_discrete_reals = 0,
    .n_discrete = 0,
    .n_event_indicators = 0,
    .start_all = start_all,
    .discrete_start = NULL,
    .n_integers = 2,
    .integers = integers,
    .n_booleans = 3,
    .booleans = booleans,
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
