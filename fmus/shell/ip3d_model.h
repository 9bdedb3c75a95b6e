/* Interface between the shared FMI 2.0 shell (fmi2_shell.c) and the code generated for
 * one model (model.c, written by fmus/codegen.py). The shell knows nothing of a model but
 * this descriptor.
 *
 * Value references of the model's reals are contiguous by category, in this order:
 *   parameters | calculated parameters | states | state derivatives | inputs | algebraics
 * and the shell appends its own solver parameters after them (see fmi2_shell.c). */
#ifndef IP3D_MODEL_H
#define IP3D_MODEL_H

typedef long long int ip3d_int; /* CasADi's casadi_int */

/* A function written by CasADi's code generator and the query of its work sizes. */
typedef struct {
    int (*eval)(const double **arg, double **res, ip3d_int *iw, double *w, int mem);
    int (*work)(ip3d_int *sz_arg, ip3d_int *sz_res, ip3d_int *sz_iw, ip3d_int *sz_w);
} ip3d_function;

typedef struct {
    const char *model_name;
    const char *guid;
    int n_parameters;   /* independent, settable before initialization */
    int n_calculated;   /* calculated parameters */
    int n_states;
    int n_inputs;
    int n_algebraics;   /* outputs and local variables */
    const double *start;            /* start of every model real; NaN where calculated */
    const char *const *names;       /* name of every model real */
    const unsigned char *state_start_exact; /* per state: 1 if its start value is settable */
    double default_tolerance;
    /* initial(p, x_start) -> (calculated parameters, x0) */
    ip3d_function initial;
    /* ode(t, x, u, p) -> der(x) */
    ip3d_function ode;
    /* outputs(t, x, u, p) -> algebraics */
    ip3d_function outputs;
    /* jacobian(t, x, u, p) -> d[der(x); algebraics]/d[x; u], dense, column-major */
    ip3d_function jacobian;
} ip3d_model_t;

extern const ip3d_model_t ip3d_model;

#endif
