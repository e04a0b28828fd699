/* The arm6 plant family: state, parameters and equations, apart from the FMI layer.
 *
 * Everything an FMU state must hold lives in Arm6Model, a plain struct without pointers, so
 * fmi2GetFMUstate and serialisation are plain copies. The common files (model.c, muscles.c,
 * arm_dynamics.c, fmi2_arm6.c) hold what every plant shares: the two-joint arm, the bag fibres,
 * spindles and Golgi tendon organs. What differs between muscle models is the "plant model"
 * interface at the end, implemented once per model: arm6 (plant_arm6.c, arm_geometry.c) and
 * arm26 (plant_arm26.c, arm26_geometry.c); the build links the one its variant names
 * (plant_fmu/variables.py, MUSCLE_MODELS).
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
    ARM6_X_MUSCLE = 4, /* 6 muscle states: extrafusal tension T (arm6, eq:hill1) or activation a (arm26) */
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
    double prox_local[ARM6_N_MUSCLES][2];  /* arm6: insertion points in their segment's frame */
    double dist_local[ARM6_N_MUSCLES][2];
    double l0[ARM6_N_MUSCLES];              /* rest lengths at the reference pose (arm26: fibre lengths) */
} Arm6Model;

/* Geometry at one configuration (arm_geometry.c). */
typedef struct {
    double elbow[2];
    double hand[2];
    double prox[ARM6_N_MUSCLES][2];
    double dist[ARM6_N_MUSCLES][2];
    double length[ARM6_N_MUSCLES];     /* the length the muscle and its spindles see (arm26: fibre length) */
    double dl_dq[ARM6_N_MUSCLES][2];   /* true partial derivatives dl_i/dq_j */
    double velocity[ARM6_N_MUSCLES];   /* true dl/dt, or arm6's legacy forearm quirk */
} Arm6Kinematics;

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
double arm26_force_length(double normalised_length, double width, double floor);
double arm26_passive_force(double normalised_length, double slack_length, double unit_force_length);
double arm26_force_velocity(double activation, double f_L, double normalised_length, double normalised_velocity,
                            double a_rel, double b_rel, double q_crit, double eccentric_asymptote);
double arm26_activation_rate(double excitation, double activation, double tau_activation, double tau_deactivation);

/* model.c */
void arm6_set_start_values(Arm6Model *m);
int arm6_check_parameters(const Arm6Model *m, char *message, size_t size);
void arm6_initialize(Arm6Model *m);
void arm6_derivatives(const void *model, const double *x, double *dxdt);
void arm6_compute_outputs(Arm6Model *m);

/* --- The plant model (plant_arm6.c + arm_geometry.c, or plant_arm26.c + arm26_geometry.c) ----- */

/* Checks of the model's own parameters that need several values at once; 0 when usable, else a
 * message naming the variables. */
int arm6_check_model_parameters(const Arm6Model *m, char *message, size_t size);
/* Geometry derived from fixed parameters, before any arm6_kinematics call (arm6: local points). */
void arm6_prepare_geometry(Arm6Model *m);
/* Elbow, hand, muscle lengths, dl/dq, velocities and drawing points at one configuration. */
void arm6_kinematics(const Arm6Model *m, double q1, double q2, double qd1, double qd2, Arm6Kinematics *k);
/* Mass matrix M(q2) = [[M11, M12], [M12, M22]] and Coriolis factor h of arm_dynamics.c. */
void arm6_mass_matrix(const Arm6Model *m, double q2, double *M11, double *M12, double *M22, double *h);
/* The joints' passive impedance at (q1, q2): adds the elastic torque to tau and sets the viscous
 * friction mu of each joint (arm6: friction_* and no spring; arm26: a linear spring about each
 * joint's rest angle and friction_*, both off when passive_joints is false, MotorNet's arm). */
void arm6_passive_joint_impedance(const Arm6Model *m, double q1, double q2, double tau[2], double mu[2]);
/* Muscle i's own state (x[ARM6_X_MUSCLE + i]): its initial value, its time derivative, and the
 * tension it gives at kinematics k. */
double arm6_muscle_initial_state(const Arm6Model *m, int i);
double arm6_muscle_state_rate(const Arm6Model *m, int i, const Arm6Kinematics *k, double state);
double arm6_muscle_tension(const Arm6Model *m, int i, const Arm6Kinematics *k, double state);
/* Dopri5Settings.kink: fraction of a step at which the right-hand side has its first kink, else 1. */
double arm6_tension_kink(const void *model, const double *x_old, const double *x_new);

#endif
