/* Helpers for the hand-written test models (tests/c/model_*.c): each implements the
 * ip3d_model descriptor of fmus/shell/ip3d_model.h with functions of CasADi's signature,
 * to test the shell without the code generator. A test fixture, not an FMU of the project. */
#ifndef FIXTURE_MODEL_H
#define FIXTURE_MODEL_H

#include <math.h>
#include <stddef.h>

#include "ip3d_model.h"

/* A function of n_arg inputs and n_res outputs, without work memory. */
#define FIXTURE_WORK(name, n_arg, n_res)                                                      \
    static int name##_work(ip3d_int *sz_arg, ip3d_int *sz_res, ip3d_int *sz_iw, ip3d_int *sz_w) { \
        *sz_arg = (n_arg);                                                                    \
        *sz_res = (n_res);                                                                    \
        *sz_iw = 0;                                                                           \
        *sz_w = 0;                                                                            \
        return 0;                                                                             \
    }

#define FIXTURE_FUNCTION(name) {name, name##_work}

/* Argument positions of (t, x, u, p, d[, initial_flag]) */
enum { ARG_T, ARG_X, ARG_U, ARG_P, ARG_D, ARG_LOOP_GUESS, ARG_INITIAL }; /* ip3d_model.h: g before initial_flag */

/* A result that CasADi may skip (NULL). */
#define SET(res, i, value) do { if ((res)[i]) (res)[i][0] = (value); } while (0)

#endif
