/* The one-step methods of the Co-Simulation interface (fmi2_shell.c drives them): the
 * adaptive Dormand-Prince 5(4) pair with its step-size controller and starting step, and
 * classical Runge-Kutta 4 with equal steps. They know nothing of FMI: the derivative is a
 * callback, the scratch vectors are the caller's. Event location (bisection of a step) and
 * the asserts stay in the shell, which calls these steps for its trial points. */
#ifndef IP3D_INTEGRATORS_H
#define IP3D_INTEGRATORS_H

/* Stages of Dormand-Prince 5(4); the last one is f at the step's end (first same as last). */
#define DP_STAGES 7

/* f(t, x) into dx; nonzero when the evaluation failed. */
typedef int (*ip3d_rhs)(void *context, double t, const double *x, double *dx);

typedef struct {
    int n; /* states */
    ip3d_rhs rhs;
    void *context; /* passed to rhs */
    /* stage derivatives, n each: Dormand-Prince uses all, RK4 the first four; k[0] holds
     * f(t, x) at the start of a Dormand-Prince step */
    double *k[DP_STAGES];
    double *x_trial; /* n: the starting step's trial point */
    const double *nominal; /* n: each state's scale (its absolute tolerance is
                              ABS_TOL_FACTOR * rtol * nominal); NULL: 1 for every state */
} ip3d_integrator;

/* One Dormand-Prince step of size h from (t, x) with k[0] = f(t, x) given: the
 * fifth-order result into out, f there into k[DP_STAGES - 1], the error norm (max over the
 * states of |error| / (atol + rtol * max(|x|, |out|)), atol = ABS_TOL_FACTOR * rtol * nominal; <= 1
 * accepts the step) into *err.
 * Nonzero when an evaluation failed. */
int ip3d_dp_step(ip3d_integrator *g, double rtol, double t, const double *x, double h, double *out, double *err);

/* After an accepted Dormand-Prince step: f at its end becomes k[0] of the next. */
void ip3d_dp_accept(ip3d_integrator *g);

/* The step size after a Dormand-Prince trial of size h_try with error norm err (accepted
 * or not). last: h_try was shortened to reach the stop time, then an accepted step keeps
 * at least h (such a step says little about the step size). */
double ip3d_dp_next_step(double h, double h_try, double err, int last);

/* The first step from (t, x) with k[0] = f(t, x), at most span: Hairer, Norsett and
 * Wanner, Solving ODEs I, section II.4, for order 5. Uses k[1] and x_trial. */
double ip3d_dp_starting_step(ip3d_integrator *g, double rtol, double t, const double *x, double span);

/* The absolute tolerance of state i: ABS_TOL_FACTOR * rtol * nominal[i] (nominal NULL: 1). */
double ip3d_absolute_tolerance(const double *nominal, double rtol, int i);

/* After an accepted Dormand-Prince step of size h from x to out (the k still those of the
 * step): h times an estimate of the Jacobian's spectral radius, |f(out) - f(y6)| / |out - y6|
 * over the last two stages, both at t + h (Hairer, Norsett and Wanner, Solving ODEs I,
 * section II.10, and Solving ODEs II, section IV.2): above about 3.3 the step is at the
 * border of the method's stability region. 0 when the two points coincide. */
double ip3d_dp_stiffness(const ip3d_integrator *g, const double *x, double h, const double *out);

/* One classical Runge-Kutta 4 step of size h from (t, x) into out (k[0..3] as scratch).
 * Nonzero when an evaluation failed. */
int ip3d_rk4_step(ip3d_integrator *g, double t, const double *x, double h, double *out);

/* The number of equal RK4 steps of at most about `step` for a stretch of length span:
 * ceil(span / step - FIXED_STEP_SLACK), at least one. */
long long ip3d_rk4_step_count(double span, double step);

#endif
