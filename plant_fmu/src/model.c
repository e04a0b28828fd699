/* The 28-state ODE of the plant, its initial state and its outputs: what every muscle model
 * shares (arm, bag fibres, spindles, Golgi tendon organs); the muscle model's own parts are the
 * plant-model functions of model.h. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

void arm6_set_start_values(Arm6Model *m) {
    memset(m, 0, sizeof(*m));
    memcpy(m->real, arm6_real_start, sizeof(m->real));
    memcpy(m->integer, arm6_integer_start, sizeof(m->integer));
    memcpy(m->boolean, arm6_boolean_start, sizeof(m->boolean));
}

static int in_range(double q, double low, double high) { return q > low && q < high; }

/* Checks that need several parameters at once (single values are checked when set).
 * Returns 0 when the parameters are usable, else writes a message naming the variables. */
int arm6_check_parameters(const Arm6Model *m, char *message, size_t size) {
    const double *r = m->real;
    if (!(r[ARM6_VR_Q_SHOULDER_MIN] < r[ARM6_VR_Q_SHOULDER_MAX])) {
        snprintf(message, size, "q_shoulder_min (%g) must be below q_shoulder_max (%g)", r[ARM6_VR_Q_SHOULDER_MIN],
                 r[ARM6_VR_Q_SHOULDER_MAX]);
        return 1;
    }
    if (!(r[ARM6_VR_Q_ELBOW_MIN] < r[ARM6_VR_Q_ELBOW_MAX])) {
        snprintf(message, size, "q_elbow_min (%g) must be below q_elbow_max (%g)", r[ARM6_VR_Q_ELBOW_MIN],
                 r[ARM6_VR_Q_ELBOW_MAX]);
        return 1;
    }
    if (m->boolean[ARM6_VR_JOINT_LIMITS]) {
        if (!in_range(r[ARM6_VR_Q_SHOULDER_START], r[ARM6_VR_Q_SHOULDER_MIN], r[ARM6_VR_Q_SHOULDER_MAX])) {
            snprintf(message, size, "q_shoulder_start = %g lies outside the joint limits (%g, %g)",
                     r[ARM6_VR_Q_SHOULDER_START], r[ARM6_VR_Q_SHOULDER_MIN], r[ARM6_VR_Q_SHOULDER_MAX]);
            return 1;
        }
        if (!in_range(r[ARM6_VR_Q_ELBOW_START], r[ARM6_VR_Q_ELBOW_MIN], r[ARM6_VR_Q_ELBOW_MAX])) {
            snprintf(message, size, "q_elbow_start = %g lies outside the joint limits (%g, %g)",
                     r[ARM6_VR_Q_ELBOW_START], r[ARM6_VR_Q_ELBOW_MIN], r[ARM6_VR_Q_ELBOW_MAX]);
            return 1;
        }
    }
    return arm6_check_model_parameters(m, message, size);
}

/* Initial state (model-notes 1.1): pose and velocity from the start parameters, the muscle's own
 * state from the muscle model (arm6: tension 0), Ib at 0, bag fibres at their resting steady state
 * for the start pose. Rest lengths come from the reference pose whatever the start pose. */
void arm6_initialize(Arm6Model *m) {
    const double *r = m->real;
    Arm6Kinematics k;
    int i;
    arm6_prepare_geometry(m);
    arm6_kinematics(m, ARM6_REFERENCE_Q_SHOULDER, ARM6_REFERENCE_Q_ELBOW, 0.0, 0.0, &k);
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        m->l0[i] = k.length[i];
        m->real[ARM6_VR_REST_LENGTH(i)] = k.length[i];
    }
    m->x[ARM6_X_Q1] = r[ARM6_VR_Q_SHOULDER_START];
    m->x[ARM6_X_Q2] = r[ARM6_VR_Q_ELBOW_START];
    m->x[ARM6_X_QD1] = r[ARM6_VR_QD_SHOULDER_START];
    m->x[ARM6_X_QD2] = r[ARM6_VR_QD_ELBOW_START];
    arm6_kinematics(m, m->x[ARM6_X_Q1], m->x[ARM6_X_Q2], 0.0, 0.0, &k);
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        m->x[ARM6_X_MUSCLE + i] = arm6_muscle_initial_state(m, i);
        m->x[ARM6_X_IB + i] = 0.0;
        m->x[ARM6_X_TD + i] = arm6_hill_steady_state(r[ARM6_VR_K_SE_DYNAMIC], r[ARM6_VR_K_PE_DYNAMIC], k.length[i],
                                                     r[ARM6_VR_L0_DYNAMIC_FRACTION] * m->l0[i]);
        m->x[ARM6_X_TS + i] = arm6_hill_steady_state(r[ARM6_VR_K_SE_STATIC], r[ARM6_VR_K_PE_STATIC], k.length[i],
                                                     r[ARM6_VR_L0_STATIC_FRACTION] * m->l0[i]);
    }
    m->h_next = 0.0;
    arm6_compute_outputs(m);
}

/* Right-hand side of the 28 ODEs: the muscle model's own states (arm6: eq:hill1 for T), eq:hill2
 * (T^d, T^s), eq:gto1/eq:gto2 (Ib) and the arm dynamics. The inputs alpha are held constant over a
 * communication step. */
void arm6_derivatives(const void *model, const double *x, double *dxdt) {
    const Arm6Model *m = (const Arm6Model *)model;
    const double *r = m->real;
    const double K_SE_d = r[ARM6_VR_K_SE_DYNAMIC], K_PE_d = r[ARM6_VR_K_PE_DYNAMIC], b_d = r[ARM6_VR_B_DYNAMIC];
    const double K_SE_s = r[ARM6_VR_K_SE_STATIC], K_PE_s = r[ARM6_VR_K_PE_STATIC], b_s = r[ARM6_VR_B_STATIC];
    const double frac_d = r[ARM6_VR_L0_DYNAMIC_FRACTION], frac_s = r[ARM6_VR_L0_STATIC_FRACTION];
    const double tau_Ib = r[ARM6_VR_TAU_IB];
    const int torques_on = m->boolean[ARM6_VR_MUSCLE_TORQUES];
    Arm6Kinematics k;
    double tau[2] = {0.0, 0.0};
    double qdd[2];
    int i;
    arm6_kinematics(m, x[ARM6_X_Q1], x[ARM6_X_Q2], x[ARM6_X_QD1], x[ARM6_X_QD2], &k);
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        const double state = x[ARM6_X_MUSCLE + i];
        const double T = arm6_muscle_tension(m, i, &k, state);
        const double l = k.length[i], v = k.velocity[i], l0 = m->l0[i];
        dxdt[ARM6_X_MUSCLE + i] = arm6_muscle_state_rate(m, i, &k, state);
        dxdt[ARM6_X_TD + i] = arm6_hill_derivative(K_SE_d, K_PE_d, b_d, l, frac_d * l0, v, x[ARM6_X_TD + i], 0.0);
        dxdt[ARM6_X_TS + i] = arm6_hill_derivative(K_SE_s, K_PE_s, b_s, l, frac_s * l0, v, x[ARM6_X_TS + i], 0.0);
        dxdt[ARM6_X_IB + i] = (arm6_gto_rate(m, T) - x[ARM6_X_IB + i]) / tau_Ib;
        if (torques_on) {
            /* generalised force of a tension along the muscle line: tau_j = -T dl/dq_j */
            tau[0] -= T * k.dl_dq[i][0];
            tau[1] -= T * k.dl_dq[i][1];
        }
    }
    arm6_accelerations(m, x[ARM6_X_Q1], x[ARM6_X_Q2], x[ARM6_X_QD1], x[ARM6_X_QD2], tau, qdd);
    dxdt[ARM6_X_Q1] = x[ARM6_X_QD1];
    dxdt[ARM6_X_Q2] = x[ARM6_X_QD2];
    dxdt[ARM6_X_QD1] = qdd[0];
    dxdt[ARM6_X_QD2] = qdd[1];
}

/* All outputs at the current state; Ia and II (eq:Ia, eq:II) are algebraic in the state. */
void arm6_compute_outputs(Arm6Model *m) {
    double *r = m->real;
    const double *x = m->x;
    Arm6Kinematics k;
    int i;
    arm6_kinematics(m, x[ARM6_X_Q1], x[ARM6_X_Q2], x[ARM6_X_QD1], x[ARM6_X_QD2], &k);
    r[ARM6_VR_Q_SHOULDER] = x[ARM6_X_Q1];
    r[ARM6_VR_Q_ELBOW] = x[ARM6_X_Q2];
    r[ARM6_VR_QD_SHOULDER] = x[ARM6_X_QD1];
    r[ARM6_VR_QD_ELBOW] = x[ARM6_X_QD2];
    r[ARM6_VR_HAND_X] = k.hand[0];
    r[ARM6_VR_HAND_Y] = k.hand[1];
    r[ARM6_VR_ELBOW_X] = k.elbow[0];
    r[ARM6_VR_ELBOW_Y] = k.elbow[1];
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        const double T_s = x[ARM6_X_TS + i], T_d = x[ARM6_X_TD + i];
        r[ARM6_VR_IB(i)] = x[ARM6_X_IB + i];
        r[ARM6_VR_IA(i)] = arm6_ia(m, i, T_s, T_d);
        r[ARM6_VR_II(i)] = arm6_ii(m, i, T_s, k.velocity[i]);
        r[ARM6_VR_LENGTH(i)] = k.length[i];
        r[ARM6_VR_VELOCITY(i)] = k.velocity[i];
        r[ARM6_VR_TENSION(i)] = arm6_muscle_tension(m, i, &k, x[ARM6_X_MUSCLE + i]);
        r[ARM6_VR_TENSION_STATIC_BAG(i)] = T_s;
        r[ARM6_VR_TENSION_DYNAMIC_BAG(i)] = T_d;
        r[ARM6_VR_MOMENT_ARM_SHOULDER(i)] = -k.dl_dq[i][0];
        r[ARM6_VR_MOMENT_ARM_ELBOW(i)] = -k.dl_dq[i][1];
        r[ARM6_VR_PROX_X(i)] = k.prox[i][0];
        r[ARM6_VR_PROX_Y(i)] = k.prox[i][1];
        r[ARM6_VR_DIST_X(i)] = k.dist[i][0];
        r[ARM6_VR_DIST_Y(i)] = k.dist[i][1];
    }
}
