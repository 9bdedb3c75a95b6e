/* A sampled model: der(x) = 1; when sample(0, T) then xs = x, ticks = pre(ticks) + 1.
 *
 * Real value references: T 0 | x 1 | der(x) 2 | y = 2 x 3 | xs 4 (discrete) ;
 * solver.fixed_step 5. Integer 0: ticks. d = [xs, ticks, k (samples taken: the next is at
 * k T)]. No event indicators. */
#include "fixture_model.h"

enum { D_XS, D_TICKS, D_K, N_D };

static int initial(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    if (res[1]) res[1][0] = arg[1][0];
    return 0;
}
FIXTURE_WORK(initial, 2, 2)

static int ode(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)arg; (void)iw; (void)w; (void)mem;
    res[0][0] = 1.0;
    return 0;
}
FIXTURE_WORK(ode, 5, 1)

static int outputs(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    SET(res, 0, 2 * arg[ARG_X][0]);
    return 0;
}
FIXTURE_WORK(outputs, 5, 1)

static int jacobian(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)arg; (void)iw; (void)w; (void)mem;
    res[0][0] = 0; /* d der(x) / dx */
    res[0][1] = 2; /* d y / dx */
    return 0;
}
FIXTURE_WORK(jacobian, 5, 1)

static int indicators(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)arg; (void)res; (void)iw; (void)w; (void)mem;
    return 0;
}
FIXTURE_WORK(indicators, 5, 1)

/* Faulty variants for the error tests, chosen at compile time:
 *   FIXTURE_NEVER_CONVERGES      d changes in every pass (from t = 0.25 on)
 *   FIXTURE_STUCK_TIME_EVENT     the tick at 0.3 never fires but stays the next event
 *   FIXTURE_NAN_AT_TICK          xs becomes NaN at the tick at 0.3 */
static int event_update(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    double t = arg[ARG_T][0], period = arg[ARG_P][0];
    const double *d = arg[ARG_D];
    int fire = arg[ARG_INITIAL][0] == 0.0 && t >= d[D_K] * period;
    (void)iw; (void)w; (void)mem;
#ifdef FIXTURE_STUCK_TIME_EVENT
    if (d[D_K] == 3) fire = 0;
#endif
    res[0][D_XS] = fire ? arg[ARG_X][0] : d[D_XS];
#ifdef FIXTURE_NAN_AT_TICK
    if (fire && d[D_K] == 3) res[0][D_XS] = NAN;
#endif
    res[0][D_TICKS] = d[D_TICKS] + fire;
    res[0][D_K] = d[D_K] + fire;
#ifdef FIXTURE_NEVER_CONVERGES
    if (t >= 0.25) res[0][D_TICKS] = d[D_TICKS] + 1;
#endif
    res[1][0] = arg[ARG_X][0];
    res[2][0] = res[0][D_K] * period;
    return 0;
}
FIXTURE_WORK(event_update, 6, 3)

static const char *const names[] = {"T", "x", "der(x)", "y", "xs"};
static const double start[] = {0.1, 0.0, NAN, NAN, 0.0};
static const double minimum[] = {1e-6, NAN, NAN, NAN, NAN};
static const double maximum[] = {NAN, NAN, NAN, NAN, NAN};
static const unsigned char state_start_exact[] = {1};
static const double discrete_start[N_D] = {-1.0, 0.0, 0.0};
static const ip3d_discrete_ref integers[] = {{IP3D_IN_D, D_TICKS, "ticks", NAN, NAN, 0}};

/* the Jacobian written dense: every entry a structural nonzero, column-major */
static const int jacobian_rows[] = {0, 1};
static const int jacobian_cols[] = {0, 0};

const ip3d_model_t ip3d_model = {
    .model_name = "Sampled",
    .guid = "{b0a1c2d3-0000-4000-8000-000000000002}",
    .n_parameters = 1,
    .n_calculated = 0,
    .n_states = 1,
    .n_inputs = 0,
    .n_algebraics = 1,
    .start = start,
    .names = names,
    .minimum = minimum,
    .maximum = maximum,
    .state_start_exact = state_start_exact,
    .default_tolerance = 1e-6,
    .n_parameters_all = 1,
    .n_inputs_all = 0,
    .n_algebraics_all = 1,
    .n_discrete_reals = 1,
    .n_discrete = N_D,
    .n_event_indicators = 0,
    .start_all = NULL,
    .discrete_start = discrete_start,
    .n_integers = 1,
    .integers = integers,
    .n_booleans = 0,
    .booleans = NULL,
    .initial = FIXTURE_FUNCTION(initial),
    .ode = FIXTURE_FUNCTION(ode),
    .outputs = FIXTURE_FUNCTION(outputs),
    .jacobian = FIXTURE_FUNCTION(jacobian),
    .jacobian_nnz = 2,
    .jacobian_rows = jacobian_rows,
    .jacobian_cols = jacobian_cols,
    .indicators = FIXTURE_FUNCTION(indicators),
    .event_update = FIXTURE_FUNCTION(event_update),
};
