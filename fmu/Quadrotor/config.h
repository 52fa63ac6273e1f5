/* Quadrotor: per-model data for the shared glue (see model.h). */
#ifndef QUADFTC_CONFIG_H
#define QUADFTC_CONFIG_H

#define NX 12 /* p(3) [m], v(3) [m/s] inertial, q = (phi, theta, psi) [rad], omega(3) [rad/s]: eq. (1) */

typedef struct {
    double x[NX];
    double motor[4]; /* healthy rotor thrusts after the motor lag [N], before faults */
    double mass;     /* current mass [kg] */
    double M[4][4];  /* allocation matrix of eq. (2), from l */
    double Minv[4][4];
} ModelData;

#endif
