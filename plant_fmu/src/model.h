/* The arm6 plant: state, parameters and equations, apart from the FMI layer.
 *
 * Everything an FMU state must hold lives in Arm6Model, a plain struct without pointers, so
 * fmi2GetFMUstate and serialisation are plain copies.
 */
#ifndef ARM6_MODEL_H
#define ARM6_MODEL_H

#include <stddef.h>

#include "arm6_variables.h"

#define ARM6_N_STATES 28

/* Layout of the 28 integrated states. */
enum {
    ARM6_X_Q1 = 0,   /* shoulder angle q1 [rad] */
    ARM6_X_Q2 = 1,   /* elbow angle q2 [rad] */
    ARM6_X_QD1 = 2,  /* dq1/dt [rad/s] */
    ARM6_X_QD2 = 3,  /* dq2/dt [rad/s] */
    ARM6_X_T = 4,    /* 6 extrafusal tensions T (eq:hill1) */
    ARM6_X_TD = 10,  /* 6 dynamic bag tensions T^d (eq:hill2) */
    ARM6_X_TS = 16,  /* 6 static bag tensions T^s (eq:hill2) */
    ARM6_X_IB = 22   /* 6 Golgi tendon organ outputs Ib (eq:gto2) */
};

typedef struct {
    double real[ARM6_N_REAL];       /* every Real variable, indexed by value reference */
    int integer[ARM6_N_INTEGER];
    int boolean[ARM6_N_BOOLEAN];
    double x[ARM6_N_STATES];
    double time;
    double h_next;                  /* step-size proposal carried to the next doStep (0: choose anew) */
    /* Derived at initialisation from the fixed parameters. */
    double prox_local[ARM6_N_MUSCLES][2];  /* insertion points in their segment's frame */
    double dist_local[ARM6_N_MUSCLES][2];
    double l0[ARM6_N_MUSCLES];              /* rest lengths at the reference pose */
} Arm6Model;

/* Geometry at one configuration (arm_geometry.c). */
typedef struct {
    double elbow[2];
    double hand[2];
    double prox[ARM6_N_MUSCLES][2];
    double dist[ARM6_N_MUSCLES][2];
    double length[ARM6_N_MUSCLES];
    double dl_dq[ARM6_N_MUSCLES][2];   /* true partial derivatives dl_i/dq_j */
    double velocity[ARM6_N_MUSCLES];   /* true dl/dt, or the legacy forearm quirk */
} Arm6Kinematics;

/* arm_geometry.c */
void arm6_local_points(Arm6Model *m);
void arm6_kinematics(const Arm6Model *m, double q1, double q2, double qd1, double qd2, int legacy_velocity,
                     Arm6Kinematics *k);

/* arm_dynamics.c */
void arm6_joint_limits(const Arm6Model *m, double q1, double q2, double tau_limit[2], double mu_limit[2]);
void arm6_accelerations(const Arm6Model *m, double q1, double q2, double qd1, double qd2,
                        const double tau[2], double qdd[2]);

/* muscles.c */
double arm6_hill_derivative(double K_SE, double K_PE, double b, double length, double rest_length,
                            double velocity, double T, double drive);
double arm6_hill_steady_state(double K_SE, double K_PE, double length, double rest_length);
double arm6_ia(const Arm6Model *m, int i, double T_static, double T_dynamic);
double arm6_ii(const Arm6Model *m, int i, double T_static, double velocity);
double arm6_gto_rate(const Arm6Model *m, double T);

/* model.c */
void arm6_set_start_values(Arm6Model *m);
int arm6_check_parameters(const Arm6Model *m, char *message, size_t size);
void arm6_initialize(Arm6Model *m);
void arm6_derivatives(const void *model, const double *x, double *dxdt);
double arm6_tension_kink(const void *model, const double *x_old, const double *x_new);
void arm6_compute_outputs(Arm6Model *m);

#endif
