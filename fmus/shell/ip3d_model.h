/* Interface between the shared FMI 2.0 shell (fmi2_shell.c) and the code generated for
 * one model (model.c, written by fmus/codegen.py). The shell knows nothing of a model but
 * this descriptor.
 *
 * Storage. Every model value is a double in one of seven vectors (and g, the loops' guess,
 * below):
 *   p    parameters: the n_parameters Real ones first, then the Integer/Boolean/enumeration
 *        ones (n_parameters_all in total); settable before initialization
 *   cpar calculated parameters (Real), computed by `initial`
 *   x    continuous states, dx their derivatives
 *   u    inputs: the n_inputs Real ones first, then Integer/Boolean (n_inputs_all)
 *   alg  algebraic variables: the n_algebraics Real ones first, then Integer/Boolean ones
 *        (n_algebraics_all), computed by `outputs`
 *   d    discrete states, held between events: the n_discrete_reals user-visible discrete
 *        Reals first, then the user-visible Integer/Boolean/enumeration ones, then internal
 *        slots (held relation values, when-condition values, sample tick counters) up to
 *        n_discrete; changed only by `event_update`
 *
 * Real value references are contiguous by category, in this order:
 *   Real parameters | calculated parameters | states | state derivatives | Real inputs |
 *   Real algebraics | discrete Reals (d[0 .. n_discrete_reals-1])
 * and the shell appends its own solver parameters after them (see fmi2_shell.c).
 * Integer and Boolean value references (enumerations are Integer in FMI 2.0) index the
 * tables `integers` and `booleans`, which say where each lives. */
#ifndef IP3D_MODEL_H
#define IP3D_MODEL_H

typedef long long int ip3d_int; /* CasADi's casadi_int */

/* A function written by CasADi's code generator and the query of its work sizes. */
typedef struct {
    int (*eval)(const double **arg, double **res, ip3d_int *iw, double *w, int mem);
    int (*work)(ip3d_int *sz_arg, ip3d_int *sz_res, ip3d_int *sz_iw, ip3d_int *sz_w);
} ip3d_function;

/* Where a non-Real FMI variable lives. */
typedef enum { IP3D_IN_P = 0, IP3D_IN_U = 1, IP3D_IN_ALG = 2, IP3D_IN_D = 3 } ip3d_area;

typedef struct {
    ip3d_area area;
    int index;          /* into p, u, alg or d */
    const char *name;
    double minimum;     /* NaN: none */
    double maximum;     /* NaN: none */
    int constant;       /* 1: a parameter evaluated into the model's structure, not settable */
} ip3d_discrete_ref;

typedef struct {
    const char *model_name;
    const char *guid;
    int n_parameters;   /* Real, independent, settable before initialization */
    int n_calculated;   /* calculated parameters */
    int n_states;
    int n_inputs;       /* Real inputs */
    int n_algebraics;   /* Real outputs and local variables */
    const double *start;            /* start of every model real (by value reference); NaN where calculated */
    const char *const *names;       /* name of every model real (by value reference) */
    const double *minimum;          /* per model real: its min attribute, NaN when none */
    const double *maximum;          /* per model real: its max attribute, NaN when none */
    const unsigned char *state_start_exact; /* per state: 1 if its start value is settable */
    const double *state_nominal;    /* per state: its nominal (finite, > 0), the scale of its
                                     * absolute tolerance; NULL: 1 for every state */
    double default_tolerance;

    /* Hybrid part. A purely continuous model has n_*_all = n_* and the rest zero / NULL
     * (indicators and event_update still exist: no outputs; d, x unchanged, t_next = +inf).
     * fmi2Instantiate refuses a descriptor that breaks these rules, naming the field. */
    int n_parameters_all;   /* >= n_parameters */
    int n_inputs_all;       /* >= n_inputs */
    int n_algebraics_all;   /* >= n_algebraics */
    int n_discrete_reals;   /* user-visible discrete Reals at the start of d */
    int n_discrete;         /* size of d */
    int n_event_indicators;
    const double *start_all;        /* start of p[n_parameters..], u[n_inputs..] (in that order) */
    const double *discrete_start;   /* d at the start of initialization (n_discrete values) */
    int n_integers;
    const ip3d_discrete_ref *integers; /* Integer value reference i -> integers[i] */
    int n_booleans;
    const ip3d_discrete_ref *booleans; /* Boolean value reference i -> booleans[i] */

    /* initial(p, x_start) -> (calculated parameters, x0) */
    ip3d_function initial;
    /* ode(t, x, u, p, d) -> der(x) */
    ip3d_function ode;
    /* outputs(t, x, u, p, d) -> alg (all n_algebraics_all) */
    ip3d_function outputs;
    /* jacobian(t, x, u, p, d) -> the structural nonzeros of
     * d[der(x); alg[0..n_algebraics-1]]/d[x; u[0..n_inputs-1]] in CasADi's column-major
     * order; nonzero k sits at row jacobian_rows[k], column jacobian_cols[k] (the rest of
     * the matrix is zero). Sparse so that a large model's C stays small. */
    ip3d_function jacobian;
    int jacobian_nnz;
    const int *jacobian_rows;
    const int *jacobian_cols;
    /* The initialization system (initial equations; NULL function when there are none):
     * n_init_unknowns states and n_init_parameters parameters (fixed = false: not
     * settable), by index into x and p, their starts the first guess, solved by Newton's
     * method at initialization: init_residual(t, x, u, p, d) -> (r, dr/d[x[states]; p[params]]
     * dense, column-major); the calculated parameters are computed again after it. */
    int n_init_unknowns;
    const int *init_unknown_states;
    int n_init_parameters;
    const int *init_unknown_parameters;
    ip3d_function init_residual;
    /* indicators(t, x, u, p, d) -> z (n_event_indicators); a state event is a change of
     * (z_i > 0) between two points of the integration */
    ip3d_function indicators;
    /* event_update(t, x, u, p, d, initial_flag) -> (d_new, x_new, t_next):
     * one pass of the event iteration at time t; d is pre(d). initial_flag is 1.0 during
     * the initialization event, else 0.0. x_new holds the reinit'd states (x where none),
     * t_next the next time event after t (+inf when none). The iteration has converged
     * when d_new == d element by element. At a time event the shell passes t = t_next
     * exactly (the value the previous pass returned), so a test t >= t_next holds. */
    ip3d_function event_update;
    /* assert(): asserts(t, x, u, p, d) -> n_asserts conditions (1.0: it holds), checked at
     * every accepted point; a failing one is fmi2Error with its message, or, where
     * assert_warning is 1 (AssertionLevel.warning), a warning each time it starts failing.
     * NULL function when there are none. */
    int n_asserts;
    const char *const *assert_messages;
    const unsigned char *assert_warning;
    ip3d_function asserts;
    /* Redundant initial conditions: the fixed = true starts of states that index reduction
     * made algebraic which the other initial conditions determine already (two heat
     * capacitors held at one temperature, both fixed). init_checks(t, x, u, p, d) ->
     * n_init_checks conditions (1.0: the start agrees with the value the others give), checked
     * once the initialization is solved; a failing one is fmi2Error with its message. NULL
     * function when there are none. */
    int n_init_checks;
    const char *const *init_check_messages;
    ip3d_function init_checks;
    /* The nonlinear algebraic loops' warm start. Every function but `initial` takes one more
     * argument after d, g (n_loop_unknowns values): the guess each loop's Newton's method
     * starts from (event_update: (t, x, u, p, d, g, initial_flag)). The shell keeps g in the
     * FMU state, loop_start at first, and after every accepted point (the initialization,
     * an event iteration, an accepted integrator step) sets it to
     * loop_values(t, x, u, p, d, g) -> the loops' solutions there (NULL function when
     * n_loop_unknowns is 0). */
    int n_loop_unknowns;
    const double *loop_start;
    ip3d_function loop_values;
} ip3d_model_t;

extern const ip3d_model_t ip3d_model;

#endif
