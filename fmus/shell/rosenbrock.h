/* The linearly implicit one-step method of the Co-Simulation interface for stiff models
 * (fmi2_shell.c switches to it from Dormand-Prince when it detects stiffness): Rodas4 of
 * Hairer and Wanner (Solving ODEs II, section IV.7), a Rosenbrock method of order 4 with an
 * embedded one of order 3, six stages, L-stable and stiffly accurate, on the Jacobian df/dx
 * that the generated code gives and df/dt by a forward difference. Like integrators.c it
 * knows nothing of FMI: f and df/dx are callbacks, the vectors are allocated by the caller.
 * Event location (bisection) and the asserts stay in the shell, which calls these steps for
 * its trial points, each from the step's start, whose f, df/dx and df/dt are prepared once. */
#ifndef IP3D_ROSENBROCK_H
#define IP3D_ROSENBROCK_H

#include "integrators.h"

#define ROS_STAGES 6

/* df/dx at (t, x) into jac (n x n, column-major); nonzero when the evaluation failed. */
typedef int (*ip3d_jac)(void *context, double t, const double *x, double *jac);

typedef struct {
    int n; /* states */
    ip3d_rhs rhs;
    ip3d_jac jac;
    void *context; /* passed to rhs and jac */
    const double *nominal; /* n: each state's scale (absolute tolerance as Dormand-Prince's); NULL: 1 */
    /* at the step's start (ip3d_ros_prepare): f, df/dx and df/dt */
    double *f0, *dfdx, *dfdt;
    /* scratch: the iteration matrix I/(h gamma) - df/dx and its LU factors (n x n), the row
     * permutation, the stage vectors U_i, a stage point and a right-hand side (n each) */
    double *lu;
    int *pivot;
    double *u[ROS_STAGES];
    double *y, *r;
} ip3d_rosenbrock;

/* f0 = f(t, x) must be set by the caller; computes df/dx and df/dt at (t, x) (the time
 * increment of the difference relative to max(|t|, h)). Nonzero when an evaluation failed. */
int ip3d_ros_prepare(ip3d_rosenbrock *g, double t, const double *x, double h);

/* One Rodas4 step of size h from the prepared (t, x): the fourth-order result into out and
 * the error norm of the embedded third-order one (max over the states of |error| /
 * (atol + rtol * max(|x|, |out|)), atol as Dormand-Prince's; <= 1 accepts the step) into
 * *err; a singular iteration matrix or a non-finite error gives a large err (the step is
 * rejected and shrunk). Nonzero when an evaluation of f failed. */
int ip3d_ros_step(ip3d_rosenbrock *g, double rtol, double t, const double *x, double h, double *out, double *err);

/* The step size after a trial of size h_try with error norm err; as ip3d_dp_next_step, for
 * an error estimate of order 4. */
double ip3d_ros_next_step(double h, double h_try, double err, int last);

#endif
