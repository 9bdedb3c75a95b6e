/* Bouncing ball: der(h) = v, der(v) = -g + a; when h <= 0 then reinit(v, -e*pre(v)),
 * n = pre(n) + 1, v_impact = pre(v) (the velocity just before the impact), t_last = time.
 *
 * Real value references: g 0, e 1, h0 2 | v1 = sqrt(2 g h0) 3 | h 4, v 5 | der(h) 6,
 * der(v) 7 | a 8 (input) | energy 9 | v_impact 10, t_last 11 (discrete) ;
 * solver.fixed_step 12. Integer 0: n.
 * d = [v_impact, t_last, n, held relation (h <= 0), when-condition value].
 * Indicator: z = h. */
#include "fixture_model.h"

enum { P_G, P_E, P_H0 };
enum { D_V_IMPACT, D_T_LAST, D_N, D_RELATION, D_WHEN, N_D };

static int initial(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    const double *p = arg[0], *x_start = arg[1];
    (void)iw; (void)w; (void)mem;
    if (res[0]) res[0][0] = sqrt(2 * p[P_G] * p[P_H0]);
    if (res[1]) {
        res[1][0] = p[P_H0];
        res[1][1] = x_start[1];
    }
    return 0;
}
FIXTURE_WORK(initial, 2, 2)

static int ode(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    const double *x = arg[ARG_X], *u = arg[ARG_U], *p = arg[ARG_P];
    (void)iw; (void)w; (void)mem;
    res[0][0] = x[1];
    res[0][1] = -p[P_G] + u[0];
    return 0;
}
FIXTURE_WORK(ode, 5, 1)

static int outputs(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    const double *x = arg[ARG_X], *p = arg[ARG_P];
    (void)iw; (void)w; (void)mem;
    SET(res, 0, 0.5 * x[1] * x[1] + p[P_G] * x[0]);
    return 0;
}
FIXTURE_WORK(outputs, 5, 1)

/* rows der(h), der(v), energy; columns h, v, a; column-major */
static int jacobian(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    const double *x = arg[ARG_X], *p = arg[ARG_P];
    double *j = res[0];
    (void)iw; (void)w; (void)mem;
    j[0] = 0; j[1] = 0; j[2] = p[P_G];
    j[3] = 1; j[4] = 0; j[5] = x[1];
    j[6] = 0; j[7] = 1; j[8] = 0;
    return 0;
}
FIXTURE_WORK(jacobian, 5, 1)

static int indicators(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    (void)iw; (void)w; (void)mem;
    res[0][0] = arg[ARG_X][0];
    return 0;
}
FIXTURE_WORK(indicators, 5, 1)

static int event_update(const double **arg, double **res, ip3d_int *iw, double *w, int mem) {
    const double *x = arg[ARG_X], *p = arg[ARG_P], *d = arg[ARG_D];
    double relation = x[0] <= 0 ? 1.0 : 0.0;
    int fire = relation == 1.0 && d[D_WHEN] == 0.0 && arg[ARG_INITIAL][0] == 0.0;
    (void)iw; (void)w; (void)mem;
    res[0][D_V_IMPACT] = fire ? x[1] : d[D_V_IMPACT];
    res[0][D_T_LAST] = fire ? arg[ARG_T][0] : d[D_T_LAST];
    res[0][D_N] = d[D_N] + fire;
    res[0][D_RELATION] = relation;
    res[0][D_WHEN] = relation;
    res[1][0] = x[0];
    res[1][1] = fire ? -p[P_E] * x[1] : x[1];
    res[2][0] = INFINITY;
    return 0;
}
FIXTURE_WORK(event_update, 6, 3)

static const char *const names[] = {"g", "e", "h0", "v1", "h", "v", "der(h)", "der(v)", "a", "energy", "v_impact", "t_last"};
static const double start[] = {9.81, 0.8, 1.0, NAN, NAN, 0.0, NAN, NAN, 0.0, NAN, 0.0, 0.0};
static const double minimum[] = {0.0, 0.0, 0.0, NAN, NAN, NAN, NAN, NAN, -20.0, NAN, NAN, NAN};
static const double maximum[] = {NAN, 1.0, NAN, NAN, NAN, NAN, NAN, NAN, 20.0, NAN, NAN, NAN};
static const unsigned char state_start_exact[] = {0, 1};
static const double discrete_start[N_D] = {0.0, 0.0, 0.0, 0.0, 0.0};
static const ip3d_discrete_ref integers[] = {{IP3D_IN_D, D_N, "n", NAN, NAN, 0}};

/* the Jacobian written dense: every entry a structural nonzero, column-major */
static const int jacobian_rows[] = {0, 1, 2, 0, 1, 2, 0, 1, 2};
static const int jacobian_cols[] = {0, 0, 0, 1, 1, 1, 2, 2, 2};

const ip3d_model_t ip3d_model = {
    .model_name = "BouncingBall",
    .guid = "{b0a1c2d3-0000-4000-8000-000000000001}",
    .n_parameters = 3,
    .n_calculated = 1,
    .n_states = 2,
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
    .n_discrete_reals = 2,
    .n_discrete = N_D,
    .n_event_indicators = 1,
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
    .jacobian_nnz = 9,
    .jacobian_rows = jacobian_rows,
    .jacobian_cols = jacobian_cols,
    .indicators = FIXTURE_FUNCTION(indicators),
    .event_update = FIXTURE_FUNCTION(event_update),
};
