/* Rodas4 (Rosenbrock, order 4(3)): see rosenbrock.h. */
#include <float.h>
#include <math.h>
#include <string.h>

#include "rosenbrock.h"

#define ROS_ERROR_ORDER 4    /* the embedded estimate is O(h^4): step factor err^(-1/4) */
#define ROS_STEP_SAFETY 0.9
#define ROS_GROWTH_MAX 5.0   /* as Dormand-Prince's controller */
#define ROS_SHRINK_MIN 0.2
#define ROS_ERR_REJECT 1e10  /* error norm of a step that could not be taken (singular, not finite) */

/* The method in the transformed variables U_i (Hairer and Wanner, IV.7, (7.25)):
 *   (I / (h gamma) - J) U_i = f(t + alpha_i h, x + sum_j A_ij U_j) + sum_j (C_ij / h) U_j + gamma_i h f_t
 *   x_new = x + sum_j M_j U_j,   error = sum_j E_j U_j
 * with J = df/dx and f_t = df/dt at the step's start: the coefficients of Hairer and
 * Wanner's RODAS (Solving ODEs II, 2nd ed., section VI.4), checked here by its orders (4 and
 * 3: tests/test_rosenbrock.py). Stiffly accurate: M is the last row of A with M_6 = 1, so
 * x_new is the sixth stage point plus U_6, and the error estimate is U_6 itself. */
static const double ROS_GAMMA = 0.25;
static const double ROS_ALPHA[ROS_STAGES] = {0.0, 0.386, 0.21, 0.63, 1.0, 1.0};
static const double ROS_GAMMA_SUM[ROS_STAGES] = {0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0};
static const double ROS_A[ROS_STAGES][ROS_STAGES - 1] = {
    {0, 0, 0, 0, 0},
    {1.544, 0, 0, 0, 0},
    {0.9466785280815826, 0.2557011698983284, 0, 0, 0},
    {3.314825187068521, 2.896124015972201, 0.9986419139977817, 0, 0},
    {1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895, 0},
    {1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895, 1.0}};
static const double ROS_C[ROS_STAGES][ROS_STAGES - 1] = {
    {0, 0, 0, 0, 0},
    {-5.6688, 0, 0, 0, 0},
    {-2.430093356833875, -0.2063599157091915, 0, 0, 0},
    {-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0, 0},
    {7.496443313967647, -10.24680431464352, -33.99990352819905, 11.7089089320616, 0},
    {8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136, -6.058818238834054}};

/* LU with partial pivoting of a (n x n, column-major) in place; 0 when singular. *sign is
 * the sign of the determinant of a. */
static int lu_factor(double *a, int *pivot, int n, int *sign) {
    int i, j, k;
    *sign = 1;
    for (k = 0; k < n; k++) {
        int p = k;
        double best = fabs(a[(size_t)k * n + k]);
        for (i = k + 1; i < n; i++)
            if (fabs(a[(size_t)k * n + i]) > best) best = fabs(a[(size_t)k * n + i]), p = i;
        if (!(best > 0) || !isfinite(best)) return 0;
        pivot[k] = p;
        if (p != k) *sign = -*sign;
        if (a[(size_t)k * n + p] < 0) *sign = -*sign;
        if (p != k)
            for (j = 0; j < n; j++) {
                double tmp = a[(size_t)j * n + k];
                a[(size_t)j * n + k] = a[(size_t)j * n + p];
                a[(size_t)j * n + p] = tmp;
            }
        for (i = k + 1; i < n; i++) a[(size_t)k * n + i] /= a[(size_t)k * n + k];
        for (j = k + 1; j < n; j++) {
            double akj = a[(size_t)j * n + k];
            if (akj != 0.0)
                for (i = k + 1; i < n; i++) a[(size_t)j * n + i] -= a[(size_t)k * n + i] * akj;
        }
    }
    return 1;
}

/* Solves (LU) x = b in place with the factors of lu_factor. */
static void lu_solve(const double *a, const int *pivot, int n, double *b) {
    int i, j;
    for (i = 0; i < n; i++) {
        int p = pivot[i];
        if (p != i) {
            double tmp = b[i];
            b[i] = b[p];
            b[p] = tmp;
        }
    }
    for (j = 0; j < n; j++) /* L: unit lower triangle */
        if (b[j] != 0.0)
            for (i = j + 1; i < n; i++) b[i] -= a[(size_t)j * n + i] * b[j];
    for (j = n - 1; j >= 0; j--) { /* U */
        b[j] /= a[(size_t)j * n + j];
        if (b[j] != 0.0)
            for (i = 0; i < j; i++) b[i] -= a[(size_t)j * n + i] * b[j];
    }
}

int ip3d_ros_prepare(ip3d_rosenbrock *g, double t, const double *x, double h) {
    int n = g->n, i;
    /* forward difference in time: the increment's rounding error enters the step as
     * sqrt(eps) of its change (it is multiplied by (gamma h)^2) */
    double dt = sqrt(DBL_EPSILON) * fmax(fabs(t), fabs(h)), t1;
    if (!(dt > 0)) dt = sqrt(DBL_EPSILON);
    t1 = t + dt;
    dt = t1 - t; /* the increment as represented */
    if (g->jac(g->context, t, x, g->dfdx)) return 1;
    if (g->rhs(g->context, t1, x, g->dfdt)) return 1;
    for (i = 0; i < n; i++) g->dfdt[i] = (g->dfdt[i] - g->f0[i]) / dt;
    return 0;
}

int ip3d_ros_step(ip3d_rosenbrock *g, double rtol, double t, const double *x, double h, double *out, double *err) {
    int n = g->n, i, j, s, sign;
    double inv = 1.0 / (h * ROS_GAMMA);
    size_t nn = (size_t)n * (size_t)n;
    for (i = 0; i < (int)nn; i++) g->lu[i] = -g->dfdx[i];
    for (i = 0; i < n; i++) g->lu[(size_t)i * n + i] += inv;
    /* det(I/(h gamma) - J) < 0: J has a real eigenvalue above 1/(h gamma), a mode that grows
     * faster than the step resolves. An L-stable method damps it (R(z) -> 0 for any large z):
     * a growing solution would come out decaying, silently wrong. The step is rejected, so h
     * shrinks until the growth is resolved (or the step size is too small: an error). */
    if (!lu_factor(g->lu, g->pivot, n, &sign) || sign < 0) {
        *err = ROS_ERR_REJECT;
        return 0;
    }
    for (s = 0; s < ROS_STAGES; s++) {
        const double *f = g->f0;
        if (s > 0) {
            for (i = 0; i < n; i++) {
                double acc = x[i];
                for (j = 0; j < s; j++) acc += ROS_A[s][j] * g->u[j][i];
                g->y[i] = acc;
            }
            if (g->rhs(g->context, t + ROS_ALPHA[s] * h, g->y, g->r)) return 1;
            f = g->r;
        }
        for (i = 0; i < n; i++) {
            double acc = f[i] + ROS_GAMMA_SUM[s] * h * g->dfdt[i];
            for (j = 0; j < s; j++) acc += ROS_C[s][j] / h * g->u[j][i];
            g->u[s][i] = acc;
        }
        lu_solve(g->lu, g->pivot, n, g->u[s]);
    }
    *err = 0.0;
    for (i = 0; i < n; i++) {
        double scale;
        out[i] = g->y[i] + g->u[ROS_STAGES - 1][i]; /* stiffly accurate: the last stage point plus U_6 */
        scale = ip3d_absolute_tolerance(g->nominal, rtol, i) + rtol * fmax(fabs(x[i]), fabs(out[i]));
        *err = fmax(*err, fabs(g->u[ROS_STAGES - 1][i]) / scale);
    }
    if (!isfinite(*err)) *err = ROS_ERR_REJECT;
    return 0;
}

double ip3d_ros_next_step(double h, double h_try, double err, int last) {
    double factor = err > 0 ? ROS_STEP_SAFETY * pow(err, -1.0 / ROS_ERROR_ORDER) : ROS_GROWTH_MAX;
    factor = fmin(ROS_GROWTH_MAX, fmax(ROS_SHRINK_MIN, factor));
    if (!last || err > 1.0) return h_try * factor;
    return fmax(h, h_try * factor);
}
