/* Quadrotor physics: eq. (1a)/(1b) of Xu, Suleman & Shi (2023), allocation (2), fault model (5).
 *
 * How the garbled equations are read: docs/paper-notes.md, "Model". Application order of faults:
 * quadftc/plant/interface.py::Faults. M comes from the generated allocation.h (quadftc/params.py).
 * All realism options default to off so that the default FMU is exactly the paper's model.
 */
#include <math.h>
#include <string.h>

#include "allocation.h"
#include "model.h"

#define V(name) (comp->v[vr_##name])

static const int VR_CMD[4] = {vr_T1, vr_T2, vr_T3, vr_T4};
static const int VR_EFF[4] = {vr_eff_1, vr_eff_2, vr_eff_3, vr_eff_4};
static const int VR_BIAS[4] = {vr_bias_1, vr_bias_2, vr_bias_3, vr_bias_4};
static const int VR_SIGMA[4] = {vr_sigma_T, vr_sigma_tau_x, vr_sigma_tau_y, vr_sigma_tau_z};
static const int VR_SIGMA0[4] = {vr_sigma_T0, vr_sigma_tau0_x, vr_sigma_tau0_y, vr_sigma_tau0_z};

/* Gauss-Jordan with partial pivoting; returns 0 if singular. Generic on purpose: stays right if
 * the yaw row ever gets a drag coefficient instead of l. */
static int invert4(const double A[4][4], double R[4][4]) {
    double a[4][8];
    int i, j, k;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            a[i][j] = A[i][j];
            a[i][j + 4] = (i == j);
        }
    for (k = 0; k < 4; k++) {
        int p = k;
        double piv;
        for (i = k + 1; i < 4; i++)
            if (fabs(a[i][k]) > fabs(a[p][k])) p = i;
        if (fabs(a[p][k]) < 1e-300) return 0;
        if (p != k)
            for (j = 0; j < 8; j++) {
                double t = a[k][j];
                a[k][j] = a[p][j];
                a[p][j] = t;
            }
        piv = a[k][k];
        for (j = 0; j < 8; j++) a[k][j] /= piv;
        for (i = 0; i < 4; i++)
            if (i != k) {
                double f = a[i][k];
                for (j = 0; j < 8; j++) a[i][j] -= f * a[k][j];
            }
    }
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) R[i][j] = a[i][j + 4];
    return 1;
}

/* Healthy rotor thrust s after the start of a substep [N]. CHOICE: the lag acts on the command
 * and the faults on its output (a damaged rotor loses thrust, its motor still responds), so a
 * fault switched on acts at once. The command is held over the substep, so the first-order lag
 * has an exact solution; it is used at the RK4 stage times instead of integrating the lag,
 * which keeps any time constant (even << h) stable. */
static double motor_at(const ModelInstance *comp, int i, double s) {
    const double cmd = comp->v[VR_CMD[i]], tm = V(tau_motor);
    if (tm <= 0.0) return cmd;
    return cmd + (comp->data.motor[i] - cmd) * exp(-s / tm);
}

/* Mass s after the start of a substep [kg]: linear at mass_rate, clamped to m_min > 0.
 * CHOICE: mass leaves with the vehicle's velocity (no thrust from the mass flow, no m' v term). */
static double mass_at(const ModelInstance *comp, double s) {
    const double m = comp->data.mass + V(mass_rate) * s;
    return m > V(m_min) ? m : V(m_min);
}

/* Faults docstring order: rotor_i = eff_i T_i; [T, tau] = diag(sigma) M rotor + M bias + sigma0 (eq. 5). */
static void applied_wrench(const ModelInstance *comp, const double motor[4], double w[4]) {
    int j, i;
    for (j = 0; j < 4; j++) {
        double u = 0.0, b = 0.0;
        for (i = 0; i < 4; i++) {
            u += comp->data.M[j][i] * comp->v[VR_EFF[i]] * motor[i];
            b += comp->data.M[j][i] * comp->v[VR_BIAS[i]];
        }
        w[j] = comp->v[VR_SIGMA[j]] * u + b + comp->v[VR_SIGMA0[j]];
    }
}

/* eq. (1): dx/dt for wrench w = [T, tau] [N, N m] and current mass [kg]. */
static void derivatives(const ModelInstance *comp, const double x[NX], const double w[4], double mass, double dx[NX]) {
    const double *v = x + 3, *q = x + 6, *om = x + 9;
    const double sphi = sin(q[0]), cphi = cos(q[0]), sth = sin(q[1]), cth = cos(q[1]);
    const double spsi = sin(q[2]), cpsi = cos(q[2]);
    /* CHOICE: inertia scales with mass (same shape, same radii of gyration) */
    const double s = mass / V(m);
    const double I[3] = {V(Ixx) * s, V(Iyy) * s, V(Izz) * s};
    const double Iw[3] = {I[0] * om[0], I[1] * om[1], I[2] * om[2]};
    /* r(q): third column of the ZYX rotation matrix, docs/paper-notes.md */
    const double r[3] = {sth * cpsi * cphi + spsi * sphi, sth * spsi * cphi - cpsi * sphi, cth * cphi};
    const double wind[3] = {V(wind_x), V(wind_y), V(wind_z)};
    int k;
    for (k = 0; k < 3; k++) {
        dx[k] = v[k];                                                        /* (1a) p' = v */
        dx[3 + k] = (r[k] * w[0] + wind[k] - V(drag) * v[k]) / mass; /* (1a) m v' = -m g + r T (+ wind, drag) */
    }
    dx[5] -= V(g);
    if (V(full_kinematics) != 0.0) {
        /* CHOICE (off by default): ZYX Euler rates q' = W(q) omega; singular at theta = +-pi/2 */
        dx[6] = om[0] + (sphi * om[1] + cphi * om[2]) * sth / cth;
        dx[7] = cphi * om[1] - sphi * om[2];
        dx[8] = (sphi * om[1] + cphi * om[2]) / cth;
    } else {
        dx[6] = om[0]; /* (1b) q' = omega, the paper's near-hover model */
        dx[7] = om[1];
        dx[8] = om[2];
    }
    /* (1b) I omega' = -omega x I omega + tau */
    dx[9] = (-(om[1] * Iw[2] - om[2] * Iw[1]) + w[1]) / I[0];
    dx[10] = (-(om[2] * Iw[0] - om[0] * Iw[2]) + w[2]) / I[1];
    dx[11] = (-(om[0] * Iw[1] - om[1] * Iw[0]) + w[3]) / I[2];
}

static void stage(const ModelInstance *comp, const double x[NX], double s, double dx[NX]) {
    double motor[4], w[4];
    int i;
    for (i = 0; i < 4; i++) motor[i] = motor_at(comp, i, s);
    applied_wrench(comp, motor, w);
    derivatives(comp, x, w, mass_at(comp, s), dx);
}

double model_internal_step(const ModelInstance *comp) { return V(h); }

#define REQUIRE(cond, ...)                                \
    do {                                                  \
        if (!(cond)) {                                    \
            log_message(comp, fmi2Error, "logStatusError", __VA_ARGS__); \
            return fmi2Error;                             \
        }                                                 \
    } while (0)

fmi2Status model_initialize(ModelInstance *comp) {
    ModelData *d = &comp->data;
    const double x0[NX] = {V(p0_x), V(p0_y), V(p0_z), V(v0_x), V(v0_y), V(v0_z),
                           V(phi0), V(theta0), V(psi0), V(omega0_x), V(omega0_y), V(omega0_z)};
    int i;
    REQUIRE(V(h) > 0.0 && isfinite(V(h)), "Parameter h = %g must be positive.", V(h));
    REQUIRE(V(m) > 0.0 && isfinite(V(m)), "Parameter m = %g must be positive.", V(m));
    REQUIRE(V(m_min) > 0.0 && V(m_min) <= V(m), "Parameter m_min = %g must be in (0, m = %g].", V(m_min), V(m));
    REQUIRE(V(Ixx) > 0.0 && V(Iyy) > 0.0 && V(Izz) > 0.0, "Inertias Ixx, Iyy, Izz = %g, %g, %g must be positive.",
            V(Ixx), V(Iyy), V(Izz));
    REQUIRE(V(l) > 0.0 && isfinite(V(l)), "Parameter l = %g must be positive.", V(l));
    REQUIRE(isfinite(V(g)), "Parameter g = %g must be finite.", V(g));
    REQUIRE(V(tau_motor) >= 0.0 && isfinite(V(tau_motor)), "Parameter tau_motor = %g must be >= 0.", V(tau_motor));
    REQUIRE(V(drag) >= 0.0 && isfinite(V(drag)), "Parameter drag = %g must be >= 0.", V(drag));
    for (i = 0; i < NX; i++) REQUIRE(isfinite(x0[i]), "Initial state parameter %d is not finite.", i);
    memcpy(d->x, x0, sizeof(x0));
    for (i = 0; i < 4; i++) d->motor[i] = comp->v[VR_CMD[i]]; /* the lag starts settled at the command */
    d->mass = V(m);
    allocation_matrix(V(l), d->M); /* eq. (2), generated from quadftc/params.py */
    REQUIRE(invert4((const double(*)[4])d->M, d->Minv), "The allocation matrix M (l = %g) is singular.", V(l));
    return fmi2OK;
}

fmi2Status model_step(ModelInstance *comp, double t, double h) {
    ModelData *d = &comp->data;
    double k1[NX], k2[NX], k3[NX], k4[NX], xs[NX];
    int i;
    for (i = 0; i < N_VARIABLES; i++)
        REQUIRE(VARIABLES[i].causality != CAUSALITY_INPUT || isfinite(comp->v[i]), "Input %s = %g is not finite.",
                VARIABLES[i].name, comp->v[i]);
    /* classical RK4, inputs held over the substep */
    stage(comp, d->x, 0.0, k1);
    for (i = 0; i < NX; i++) xs[i] = d->x[i] + 0.5 * h * k1[i];
    stage(comp, xs, 0.5 * h, k2);
    for (i = 0; i < NX; i++) xs[i] = d->x[i] + 0.5 * h * k2[i];
    stage(comp, xs, 0.5 * h, k3);
    for (i = 0; i < NX; i++) xs[i] = d->x[i] + h * k3[i];
    stage(comp, xs, h, k4);
    for (i = 0; i < NX; i++) d->x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    for (i = 0; i < 4; i++) d->motor[i] = motor_at(comp, i, h);
    d->mass = mass_at(comp, h);
    for (i = 0; i < NX; i++)
        REQUIRE(isfinite(d->x[i]), "The state became non-finite in the step from t = %g%s.", t,
                V(full_kinematics) != 0.0 ? " (full_kinematics is singular at theta = +-pi/2)" : "");
    return fmi2OK;
}

void model_calculate_outputs(ModelInstance *comp) {
    const ModelData *d = &comp->data;
    static const int VR_X[NX] = {vr_p_x, vr_p_y, vr_p_z, vr_v_x, vr_v_y, vr_v_z,
                                 vr_phi, vr_theta, vr_psi, vr_omega_x, vr_omega_y, vr_omega_z};
    static const int VR_W[4] = {vr_thrust, vr_torque_x, vr_torque_y, vr_torque_z};
    static const int VR_SIGMA_EQ[4] = {vr_sigma_T_eq, vr_sigma_tau_x_eq, vr_sigma_tau_y_eq, vr_sigma_tau_z_eq};
    static const int VR_SIGMA0_EQ[4] = {vr_sigma_T0_eq, vr_sigma_tau0_x_eq, vr_sigma_tau0_y_eq, vr_sigma_tau0_z_eq};
    double motor[4], w[4];
    int i, j;
    for (i = 0; i < NX; i++) comp->v[VR_X[i]] = d->x[i];
    for (i = 0; i < 4; i++) motor[i] = motor_at(comp, i, 0.0);
    applied_wrench(comp, motor, w);
    for (j = 0; j < 4; j++) comp->v[VR_W[j]] = w[j];
    /* Equivalent eq. (5) parameters for u = M T_cmd: wrench = A u + a with
     * A = diag(sigma) M diag(eff) M^-1 (report its diagonal) and a = M bias + sigma0. */
    for (j = 0; j < 4; j++) {
        double Ajj = 0.0, a = comp->v[VR_SIGMA0[j]];
        for (i = 0; i < 4; i++) {
            Ajj += d->M[j][i] * comp->v[VR_EFF[i]] * d->Minv[i][j];
            a += d->M[j][i] * comp->v[VR_BIAS[i]];
        }
        comp->v[VR_SIGMA_EQ[j]] = comp->v[VR_SIGMA[j]] * Ajj;
        comp->v[VR_SIGMA0_EQ[j]] = a;
    }
    comp->v[vr_mass] = d->mass;
}
