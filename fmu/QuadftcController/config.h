/* QuadftcController: per-model data for the shared glue (see model.h).
 *
 * The controller's maths is generated C (quadftc_controller.c, from the CasADi functions of
 * quadftc/control/controller_casadi.py); controller_dims.h carries the sizes and the initial
 * estimates of the configuration it was generated for. Both are generated at build time. */
#ifndef QUADFTC_CONFIG_H
#define QUADFTC_CONFIG_H

#include "controller_dims.h"
#include "quadftc_controller.h"

/* Everything that carries over from one step to the next. */
typedef struct {
    double sigma_p, sigma_p0[3]; /* estimates for the next outer step, (17) */
    double sigma_q[3], sigma_q0[3]; /* estimates for the next inner step, (27) */
    int has_warm; /* the last solve succeeded: its solution is the next one's first start */
    double z[CTRL_NZ], lam_g[CTRL_NG], lam_x[CTRL_NZ];
    /* the held outer sample (zero-order hold between outer steps) */
    double q_r[3], u_T, sigma_p_used, sigma_p0_used[3], pd[3];
    int iterations, success, fallback, relaxed, retried;
    double cost, solve_ms;
    /* the last outer samples of q_r, oldest first, and their differences (Remark 3) */
    int n_hist;
    double hist_q[3][3], hist_k[3], q_r_dot[3], q_r_ddot[3];
} CtrlState;

typedef struct {
    CtrlState now;  /* at the FMU's current step */
    CtrlState next; /* after the step computed at the current communication point */
    long long computed_step; /* the step `next` and the outputs belong to; -1: none */
    double config[CTRL_N_CONFIG]; /* the parameters the generated functions take, read at initialization */
    /* work arrays of the generated functions, sized for the largest of them */
    const casadi_real *arg[CTRL_SZ_ARG];
    casadi_real *res[CTRL_SZ_RES];
    casadi_int iw[CTRL_SZ_IW];
    casadi_real w[CTRL_SZ_W];
} ModelData;

#endif
