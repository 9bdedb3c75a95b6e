/* The one-step methods of the Co-Simulation interface: see integrators.h. */
#include <math.h>
#include <string.h>

#include "integrators.h"

/* ---- Dormand-Prince 5(4) ---- */
#define ABS_TOL_FACTOR 1e-2 /* absolute tolerance / relative: states of order 0.01 to 1 */
#define DP_ERROR_ORDER 5    /* the error estimate is O(h^5): step factor err^(-1/5) */
#define STEP_SAFETY 0.9     /* step size controller: h * STEP_SAFETY * err^(-1/5) */
#define STEP_GROWTH_MAX 5.0 /* at most this factor from one step to the next */
#define STEP_SHRINK_MIN 0.2 /* at least this factor */
#define ERR_NOT_FINITE 1e10 /* the error norm of a step whose error is not finite: rejected,
                               the step shrunk by STEP_SHRINK_MIN */

/* The starting step's choices (Hairer, Norsett and Wanner, Solving ODEs I, section II.4). */
#define START_NORM_SMALL 1e-5        /* a scaled norm of x or f below this: h0 = START_STEP_SMALL */
#define START_STEP_SMALL 1e-6        /* [s] */
#define START_FRACTION 0.01          /* h0 = this * |x| / |f|; h1 = (this / max(|f|, |f'|))^(1/5) */
#define START_DERIVATIVES_ZERO 1e-15 /* max(|f|, |f'|) below this: h1 = max(START_STEP_SMALL, h0 * START_H0_SHRINK) */
#define START_H0_SHRINK 1e-3
#define START_GROWTH_MAX 100         /* the starting step is at most this times h0 */

/* The tableau: nodes c, stage coefficients a (row s for stage s; the last row holds the
 * fifth-order weights, so that the last stage is f at the step's end) and the fifth-order
 * weights minus the embedded fourth-order ones (the error estimate). */
static const double DP_C[DP_STAGES] = {0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1, 1};
static const double DP_A[DP_STAGES][DP_STAGES - 1] = {
    {0, 0, 0, 0, 0, 0},
    {1.0 / 5, 0, 0, 0, 0, 0},
    {3.0 / 40, 9.0 / 40, 0, 0, 0, 0},
    {44.0 / 45, -56.0 / 15, 32.0 / 9, 0, 0, 0},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729, 0, 0},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656, 0},
    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
static const double DP_E[DP_STAGES] = {71.0 / 57600, 0, -71.0 / 16695, 71.0 / 1920,
                                       -17253.0 / 339200, 22.0 / 525, -1.0 / 40};

/* The absolute tolerance of state i. */
static double absolute_tolerance(const ip3d_integrator *g, double rtol, int i) {
    return rtol * ABS_TOL_FACTOR * (g->nominal ? g->nominal[i] : 1.0);
}

int ip3d_dp_step(ip3d_integrator *g, double rtol, double t, const double *x, double h, double *out, double *err) {
    int n = g->n, i, s, j;
    for (s = 1; s < DP_STAGES; s++) {
        for (i = 0; i < n; i++) {
            double acc = x[i];
            for (j = 0; j < s; j++) acc += h * DP_A[s][j] * g->k[j][i];
            out[i] = acc;
        }
        if (g->rhs(g->context, t + DP_C[s] * h, out, g->k[s])) return 1;
    }
    *err = 0.0;
    for (i = 0; i < n; i++) {
        double e = 0.0, scale;
        for (s = 0; s < DP_STAGES; s++) e += DP_E[s] * g->k[s][i];
        scale = absolute_tolerance(g, rtol, i) + rtol * fmax(fabs(x[i]), fabs(out[i]));
        *err = fmax(*err, fabs(h * e) / scale);
    }
    if (!isfinite(*err)) *err = ERR_NOT_FINITE;
    return 0;
}

double ip3d_absolute_tolerance(const double *nominal, double rtol, int i) {
    return rtol * ABS_TOL_FACTOR * (nominal ? nominal[i] : 1.0);
}

double ip3d_dp_stiffness(const ip3d_integrator *g, const double *x, double h, const double *out) {
    int n = g->n, i, j;
    double num = 0.0, den = 0.0;
    for (i = 0; i < n; i++) {
        double y6 = x[i], df, dy;
        for (j = 0; j < DP_STAGES - 2; j++) y6 += h * DP_A[DP_STAGES - 2][j] * g->k[j][i];
        df = g->k[DP_STAGES - 1][i] - g->k[DP_STAGES - 2][i];
        dy = out[i] - y6;
        num += df * df;
        den += dy * dy;
    }
    return den > 0 && isfinite(num) ? h * sqrt(num / den) : 0.0;
}

void ip3d_dp_accept(ip3d_integrator *g) { memcpy(g->k[0], g->k[DP_STAGES - 1], sizeof(double) * (size_t)g->n); }

double ip3d_dp_next_step(double h, double h_try, double err, int last) {
    double factor = err > 0 ? STEP_SAFETY * pow(err, -1.0 / DP_ERROR_ORDER) : STEP_GROWTH_MAX;
    factor = fmin(STEP_GROWTH_MAX, fmax(STEP_SHRINK_MIN, factor));
    if (!last || err > 1.0) return h_try * factor;
    return fmax(h, h_try * factor);
}

double ip3d_dp_starting_step(ip3d_integrator *g, double rtol, double t, const double *x, double span) {
    int n = g->n, i;
    double d0 = 0, d1 = 0, d2 = 0, h0, h1;
    if (n == 0) return span;
    for (i = 0; i < n; i++) {
        double scale = absolute_tolerance(g, rtol, i) + rtol * fabs(x[i]);
        d0 += (x[i] / scale) * (x[i] / scale);
        d1 += (g->k[0][i] / scale) * (g->k[0][i] / scale);
    }
    d0 = sqrt(d0 / n);
    d1 = sqrt(d1 / n);
    h0 = fmin(span, d0 < START_NORM_SMALL || d1 < START_NORM_SMALL ? START_STEP_SMALL : START_FRACTION * d0 / d1);
    for (i = 0; i < n; i++) g->x_trial[i] = x[i] + h0 * g->k[0][i];
    if (g->rhs(g->context, t + h0, g->x_trial, g->k[1])) return h0;
    for (i = 0; i < n; i++) {
        double scale = absolute_tolerance(g, rtol, i) + rtol * fabs(x[i]), diff = (g->k[1][i] - g->k[0][i]) / scale;
        d2 += diff * diff;
    }
    d2 = sqrt(d2 / n) / h0;
    if (!isfinite(d2)) return h0;
    h1 = fmax(d1, d2) <= START_DERIVATIVES_ZERO ? fmax(START_STEP_SMALL, h0 * START_H0_SHRINK)
                                                : pow(START_FRACTION / fmax(d1, d2), 1.0 / DP_ERROR_ORDER);
    return fmin(fmin(START_GROWTH_MAX * h0, h1), span);
}

/* ---- classical Runge-Kutta 4 ---- */
#define RK4_STAGES 4
#define FIXED_STEP_SLACK 1e-9 /* span / step = 10 + 1e-10 is 10 steps, not 11 */

/* Nodes (each stage point is x + RK4_C[s] * h * k[s - 1]: the tableau's only nonzero a is
 * a[s][s - 1] = c[s]) and the weights times RK4_WEIGHT_SCALE. */
static const double RK4_C[RK4_STAGES] = {0, 0.5, 0.5, 1};
static const double RK4_WEIGHTS[RK4_STAGES] = {1, 2, 2, 1};
#define RK4_WEIGHT_SCALE 6.0

int ip3d_rk4_step(ip3d_integrator *g, double t, const double *x, double h, double *out) {
    int n = g->n, i, s;
    int failed = g->rhs(g->context, t, x, g->k[0]);
    for (s = 1; s < RK4_STAGES; s++) {
        for (i = 0; i < n; i++) out[i] = x[i] + RK4_C[s] * h * g->k[s - 1][i];
        failed = failed || g->rhs(g->context, t + RK4_C[s] * h, out, g->k[s]);
    }
    for (i = 0; i < n; i++) {
        double weighted = RK4_WEIGHTS[0] * g->k[0][i];
        for (s = 1; s < RK4_STAGES; s++) weighted += RK4_WEIGHTS[s] * g->k[s][i];
        out[i] = x[i] + h / RK4_WEIGHT_SCALE * weighted;
    }
    return failed;
}

long long ip3d_rk4_step_count(double span, double step) {
    double count = ceil(span / step - FIXED_STEP_SLACK);
    return count < 1 ? 1 : (long long)count;
}
