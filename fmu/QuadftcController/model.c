/* The paper's dual-rate controller (Xu, Suleman & Shi 2023, Section 4) as FMI 2.0 Co-Simulation.
 *
 * All maths is in the generated quadftc_controller.c; this file holds the control flow of
 * quadftc/control/controller.py only: at every step k the outer loop runs if k % N == 0 (the MPC
 * from the shifted warm start, then from the Lemma-1 point, else the fallback to the projected
 * Lemma-1 point; then the adaptive law (17)), and the inner loop always.
 *
 * Direct feedthrough: the outputs at a communication point are the step computed from the inputs
 * set at that point, and fmi2DoStep commits that step. A master that sets the measured state,
 * reads the rotor commands and hands them to the plant before stepping both flies the loop
 * without delay; a master that exchanges only after every step (Jacobi) delays it by one step. */
#include <math.h>
#include <string.h>
#include <time.h>

#include "model.h"

#define V(name) (comp->v[vr_##name])

typedef int (*CasadiFunction)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

/* One call of a generated function. The work arrays hold more than its own arguments: CasADi
 * uses the entries after them as scratch for the functions it calls. */
static int call(ModelData *d, CasadiFunction f, int n_in, const double *const in[], int n_out, double *const out[]) {
    int i;
    for (i = 0; i < n_in; i++) d->arg[i] = in[i];
    for (i = 0; i < n_out; i++) d->res[i] = out[i];
    return f(d->arg, d->res, d->iw, d->w, 0);
}

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

typedef struct {
    double z[CTRL_NZ], lam_g[CTRL_NG], lam_x[CTRL_NZ], f;
} Point;

/* One SQP run from (z0, lam_g0, lam_x0); 1 if it converged to a point that passes our own
 * feasibility check, as LyapunovMPC._attempt. */
static int attempt(ModelInstance *comp, const double *z0, const double *lg0, const double *lx0, const double *pvec,
                   int *iterations, Point *out) {
    ModelData *d = &comp->data;
    double it = 0.0, pr = 0.0, du = 0.0, violation = 0.0;
    const double *in[] = {z0, pvec, lg0, lx0};
    double *res[] = {out->z, out->lam_g, out->lam_x, &it, &pr, &du, &out->f};
    const double *chk_in[] = {out->z, pvec, d->config};
    double *chk_out[] = {&violation, NULL};
    if (call(d, quadftc_mpc_sqp, 4, in, 7, res)) { /* a QP inside failed */
        *iterations += (int)V(mpc_max_iter);
        return 0;
    }
    *iterations += (int)it;
    if (!(pr <= V(mpc_tol) && du <= V(mpc_tol))) return 0;
    call(d, quadftc_mpc_check, 3, chk_in, 2, chk_out);
    return violation <= V(mpc_feas_tol); /* also false for NaN */
}

static void reference_at(ModelInstance *comp, long long k, double pd[3], double pd_dot[3], double pdd[3 * CTRL_NP]) {
    int j, i;
    if (V(reference_spiral) != 0.0) {
        const double t = (double)k * V(Delta);
        const double *in[] = {&t};
        double *out[] = {pd, pd_dot, pdd};
        call(&comp->data, quadftc_spiral_horizon, 1, in, 3, out);
        return;
    }
    /* CHOICE: an external reference gives p_ddot_d at this step only; it is held over the horizon */
    for (i = 0; i < 3; i++) {
        pd[i] = comp->v[vr_pd_x + i];
        pd_dot[i] = comp->v[vr_pd_dot_x + i];
        for (j = 0; j < CTRL_NP; j++) pdd[3 * j + i] = comp->v[vr_pd_ddot_x + i];
    }
}

/* The new outer sample q_r at step k into the history, and Remark 3's differences. */
static void push_reference(ModelData *d, CtrlState *s, long long k) {
    int i;
    double n;
    if (s->n_hist == 3) {
        memmove(s->hist_q[0], s->hist_q[1], 2 * sizeof(s->hist_q[0]));
        memmove(&s->hist_k[0], &s->hist_k[1], 2 * sizeof(s->hist_k[0]));
        s->n_hist = 2;
    }
    for (i = 0; i < 3; i++) s->hist_q[s->n_hist][i] = s->q_r[i];
    s->hist_k[s->n_hist] = (double)k;
    s->n_hist++;
    n = (double)s->n_hist;
    {
        /* newest last: with fewer than 3 samples the oldest slots are not read */
        const int a = s->n_hist >= 3 ? s->n_hist - 3 : 0, b = s->n_hist >= 2 ? s->n_hist - 2 : 0, c = s->n_hist - 1;
        const double *in[] = {s->hist_q[a], s->hist_q[b], s->hist_q[c], &s->hist_k[a], &s->hist_k[b], &s->hist_k[c], &n};
        double *out[] = {s->q_r_dot, s->q_r_ddot};
        call(d, quadftc_qr_derivatives, 7, in, 2, out);
    }
}

/* The outer loop at step k (OuterLoop.step with LyapunovMPC.solve). */
static void outer_step(ModelInstance *comp, CtrlState *s, long long k) {
    ModelData *d = &comp->data;
    double pd[3], pd_dot[3], pdd[3 * CTRL_NP], p[3], v[3];
    double pvec[CTRL_NPAR], z_lemma[CTRL_NZ], relaxed = 0.0, u_p[3], e_p[3], e_v[3], s_p[3];
    double z0[CTRL_NZ], lg0[CTRL_NG], lx0[CTRL_NZ], sigma_p_next = 0.0, sigma_p0_next[3];
    const double *zn;
    Point sol;
    int i, ok = 0, iterations = 0;
    double t0;
    reference_at(comp, k, pd, pd_dot, pdd);
    for (i = 0; i < 3; i++) {
        p[i] = comp->v[vr_p_x + i];
        v[i] = comp->v[vr_v_x + i];
    }
    t0 = now_ms();
    {
        const double *in[] = {p, v, pd, pd_dot, pdd, &s->sigma_p, s->sigma_p0, d->config};
        double *out[] = {pvec, z_lemma, &relaxed, u_p, e_p, e_v, s_p};
        call(d, quadftc_outer_prepare, 8, in, 7, out);
    }
    s->retried = 0;
    if (s->has_warm) { /* attempt 1: the last solution shifted by one interval */
        const double *in[] = {s->z, s->lam_g, s->lam_x};
        double *out[] = {z0, lg0, lx0};
        call(d, quadftc_warm_shift, 3, in, 3, out);
        ok = attempt(comp, z0, lg0, lx0, pvec, &iterations, &sol);
        s->retried = !ok;
    }
    if (!ok) { /* attempt 2: the Lemma-1 point with zero multipliers */
        memset(lg0, 0, sizeof(lg0));
        memset(lx0, 0, sizeof(lx0));
        ok = attempt(comp, z_lemma, lg0, lx0, pvec, &iterations, &sol);
    }
    if (ok) {
        zn = sol.z;
        memcpy(s->z, sol.z, sizeof(s->z));
        memcpy(s->lam_g, sol.lam_g, sizeof(s->lam_g));
        memcpy(s->lam_x, sol.lam_x, sizeof(s->lam_x));
        s->cost = sol.f;
    } else { /* fallback: the projected Lemma-1 point, feasible by construction of (18e)'s rhs */
        const double *in[] = {z_lemma, pvec};
        double *out[] = {&s->cost};
        zn = z_lemma;
        call(d, quadftc_mpc_cost, 2, in, 1, out);
    }
    s->has_warm = ok;
    s->success = ok;
    s->fallback = !ok;
    s->relaxed = relaxed != 0.0;
    s->iterations = iterations;
    s->solve_ms = now_ms() - t0;
    /* the sample applied (19) and the estimates of the next outer step (17) */
    s->sigma_p_used = s->sigma_p;
    memcpy(s->sigma_p0_used, s->sigma_p0, sizeof(s->sigma_p0_used));
    memcpy(s->pd, pd, sizeof(s->pd));
    {
        const double *in[] = {zn, s_p, &s->sigma_p, s->sigma_p0, &relaxed, d->config};
        double *out[] = {s->q_r, &s->u_T, &sigma_p_next, sigma_p0_next};
        call(d, quadftc_outer_finish, 6, in, 4, out);
    }
    s->sigma_p = sigma_p_next;
    memcpy(s->sigma_p0, sigma_p0_next, sizeof(s->sigma_p0));
    push_reference(d, s, k);
}

static void write_outputs(ModelInstance *comp, const CtrlState *used, const double rotors[4], const double u_tau[3],
                          double saturated, int outer) {
    int i;
    for (i = 0; i < 4; i++) comp->v[vr_T1 + i] = rotors[i];
    V(u_T) = used->u_T;
    V(phi_r) = used->q_r[0];
    V(theta_r) = used->q_r[1];
    V(psi_r) = used->q_r[2];
    for (i = 0; i < 3; i++) {
        comp->v[vr_u_tau_x + i] = u_tau[i];
        comp->v[vr_pd_used_x + i] = used->pd[i];
        comp->v[vr_sigma_p0_hat_x + i] = used->sigma_p0_used[i];
        comp->v[vr_sigma_q_hat_x + i] = used->sigma_q[i];
        comp->v[vr_sigma_q0_hat_x + i] = used->sigma_q0[i];
    }
    V(sigma_p_hat) = used->sigma_p_used;
    V(outer_updated) = outer ? 1.0 : 0.0;
    V(saturated) = saturated != 0.0 ? 1.0 : 0.0;
    V(mpc_iterations) = (double)used->iterations;
    V(mpc_success) = used->success ? 1.0 : 0.0;
    V(mpc_fallback) = used->fallback ? 1.0 : 0.0;
    V(mpc_relaxed) = used->relaxed ? 1.0 : 0.0;
    V(mpc_retried) = used->retried ? 1.0 : 0.0;
    V(mpc_cost) = used->cost;
    V(mpc_solve_ms) = used->solve_ms;
}

/* Step k = nSteps from the committed state and the current inputs into `next` and the outputs. */
static void compute(ModelInstance *comp) {
    ModelData *d = &comp->data;
    CtrlState *s = &d->next;
    const long long k = comp->nSteps;
    const int outer = k % (long long)V(N) == 0;
    double q[3], omega[3], rotors[4], u_tau[3], s_q[3], saturated = 0.0, sigma_q_next[3], sigma_q0_next[3];
    int i;
    *s = d->now;
    if (outer) outer_step(comp, s, k);
    for (i = 0; i < 3; i++) {
        q[i] = comp->v[vr_phi + i];
        omega[i] = comp->v[vr_omega_x + i];
    }
    {
        const double *in[] = {q, omega, s->q_r, s->q_r_dot, s->q_r_ddot, &s->u_T, s->sigma_q, s->sigma_q0, d->config};
        double *out[] = {rotors, u_tau, s_q, &saturated, sigma_q_next, sigma_q0_next};
        call(d, quadftc_inner_step, 9, in, 6, out);
    }
    write_outputs(comp, s, rotors, u_tau, saturated, outer); /* the estimates used at k */
    memcpy(s->sigma_q, sigma_q_next, sizeof(s->sigma_q));
    memcpy(s->sigma_q0, sigma_q0_next, sizeof(s->sigma_q0));
    d->computed_step = k;
}

/* The rules of quadftc.control.config for the parameters the master may set (the tables are
 * generated from it into controller_dims.h); 0 and a message if one is broken. */
static int config_valid(ModelInstance *comp) {
    static const int positive_vr[] = CTRL_POSITIVE_VRS, nonnegative_vr[] = CTRL_NONNEGATIVE_VRS;
    static const int unit_vr[] = CTRL_UNIT_INTERVAL_VRS, below_vr[][2] = CTRL_BELOW_VRS;
    static const char *const positive[] = CTRL_POSITIVE_NAMES, *const nonnegative[] = CTRL_NONNEGATIVE_NAMES;
    static const char *const unit[] = CTRL_UNIT_INTERVAL_NAMES, *const below[][2] = CTRL_BELOW_NAMES;
    size_t i;
    for (i = 0; i < sizeof(positive_vr) / sizeof(positive_vr[0]); i++)
        if (!(isfinite(comp->v[positive_vr[i]]) && comp->v[positive_vr[i]] > 0.0)) {
            log_message(comp, fmi2Error, "logStatusError", "%s must be a finite positive number, got %g.", positive[i],
                        comp->v[positive_vr[i]]);
            return 0;
        }
    for (i = 0; i < sizeof(nonnegative_vr) / sizeof(nonnegative_vr[0]); i++)
        if (!(isfinite(comp->v[nonnegative_vr[i]]) && comp->v[nonnegative_vr[i]] >= 0.0)) {
            log_message(comp, fmi2Error, "logStatusError", "%s must be a finite non-negative number, got %g.",
                        nonnegative[i], comp->v[nonnegative_vr[i]]);
            return 0;
        }
    for (i = 0; i < sizeof(unit_vr) / sizeof(unit_vr[0]); i++)
        if (!(comp->v[unit_vr[i]] > 0.0 && comp->v[unit_vr[i]] <= 1.0)) {
            log_message(comp, fmi2Error, "logStatusError", "%s must lie in (0, 1], got %g.", unit[i], comp->v[unit_vr[i]]);
            return 0;
        }
    for (i = 0; i < sizeof(below_vr) / sizeof(below_vr[0]); i++)
        if (!(comp->v[below_vr[i][0]] < comp->v[below_vr[i][1]])) {
            log_message(comp, fmi2Error, "logStatusError",
                        "the tightening (6) must leave a non-empty input set: %s < %s.", below[i][0], below[i][1]);
            return 0;
        }
    return 1;
}

fmi2Status model_initialize(ModelInstance *comp) {
    static const double sigma_p0[3] = CTRL_SIGMA_P0_INIT, sigma_q[3] = CTRL_SIGMA_Q_INIT,
                        sigma_q0[3] = CTRL_SIGMA_Q0_INIT;
    static const int config_vr[CTRL_N_CONFIG] = CTRL_CONFIG_VRS;
    CtrlState *s = &comp->data.now;
    int i;
    if (!config_valid(comp)) return fmi2Error;
    for (i = 0; i < CTRL_N_CONFIG; i++) comp->data.config[i] = comp->v[config_vr[i]];
    if (comp->startTime != 0.0) {
        log_message(comp, fmi2Error, "logStatusError",
                    "startTime %g: the controller's steps k count from t = 0 (k Delta is the time).",
                    comp->startTime);
        return fmi2Error;
    }
    memset(s, 0, sizeof(*s));
    s->sigma_p = CTRL_SIGMA_P_INIT;
    memcpy(s->sigma_p0, sigma_p0, sizeof(s->sigma_p0));
    memcpy(s->sigma_q, sigma_q, sizeof(s->sigma_q));
    memcpy(s->sigma_q0, sigma_q0, sizeof(s->sigma_q0));
    s->sigma_p_used = s->sigma_p;
    s->cost = NAN;
    comp->data.computed_step = -1;
    return fmi2OK;
}

double model_internal_step(const ModelInstance *comp) { return comp->v[vr_Delta]; }

fmi2Status model_step(ModelInstance *comp, double t, double h) {
    (void)t;
    if (fabs(h - V(Delta)) > 1e-6 * V(Delta)) {
        log_message(comp, fmi2Error, "logStatusError",
                    "fmi2DoStep: the communication step must be a multiple of Delta = %g s (a substep of %g s).",
                    V(Delta), h);
        return fmi2Error;
    }
    /* commit the step the outputs show, computed again if an input changed since */
    if (comp->outputsDirty || comp->data.computed_step != comp->nSteps) compute(comp);
    comp->data.now = comp->data.next;
    comp->data.computed_step = -1;
    return fmi2OK;
}

void model_calculate_outputs(ModelInstance *comp) { compute(comp); }
