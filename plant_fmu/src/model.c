/* The 28-state ODE of the arm6 plant, its initial state and its outputs. */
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
    Arm6Kinematics k;
    int i;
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
    /* Lengths must be positive at the reference and at the start pose (distinct insertion points). */
    {
        Arm6Model local = *m;
        arm6_local_points(&local);
        arm6_kinematics(&local, ARM6_REFERENCE_Q_SHOULDER, ARM6_REFERENCE_Q_ELBOW, 0.0, 0.0, 0, &k);
        for (i = 0; i < ARM6_N_MUSCLES; ++i) {
            if (!(k.length[i] > 1e-9)) {
                snprintf(message, size, "muscle %d has rest length %g: its insertion points coincide "
                         "(insertion_prox_*_%d, insertion_dist_*_%d)", i, k.length[i], i, i);
                return 1;
            }
        }
        arm6_kinematics(&local, r[ARM6_VR_Q_SHOULDER_START], r[ARM6_VR_Q_ELBOW_START], 0.0, 0.0, 0, &k);
        for (i = 0; i < ARM6_N_MUSCLES; ++i) {
            if (!(k.length[i] > 1e-9)) {
                snprintf(message, size, "muscle %d has length %g at the start pose (q_shoulder_start, "
                         "q_elbow_start): its insertion points coincide", i, k.length[i]);
                return 1;
            }
        }
    }
    return 0;
}

/* Initial state (model-notes 1.1): pose and velocity from the start parameters, extrafusal tension
 * and Ib at 0, bag fibres at their resting steady state for the start pose. Rest lengths come from
 * the reference pose whatever the start pose. */
void arm6_initialize(Arm6Model *m) {
    const double *r = m->real;
    Arm6Kinematics k;
    int i;
    arm6_local_points(m);
    arm6_kinematics(m, ARM6_REFERENCE_Q_SHOULDER, ARM6_REFERENCE_Q_ELBOW, 0.0, 0.0, 0, &k);
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        m->l0[i] = k.length[i];
        m->real[ARM6_VR_REST_LENGTH(i)] = k.length[i];
    }
    m->x[ARM6_X_Q1] = r[ARM6_VR_Q_SHOULDER_START];
    m->x[ARM6_X_Q2] = r[ARM6_VR_Q_ELBOW_START];
    m->x[ARM6_X_QD1] = r[ARM6_VR_QD_SHOULDER_START];
    m->x[ARM6_X_QD2] = r[ARM6_VR_QD_ELBOW_START];
    arm6_kinematics(m, m->x[ARM6_X_Q1], m->x[ARM6_X_Q2], 0.0, 0.0, 0, &k);
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        m->x[ARM6_X_T + i] = 0.0;
        m->x[ARM6_X_IB + i] = 0.0;
        m->x[ARM6_X_TD + i] = arm6_hill_steady_state(r[ARM6_VR_K_SE_DYNAMIC], r[ARM6_VR_K_PE_DYNAMIC], k.length[i],
                                                     r[ARM6_VR_L0_DYNAMIC_FRACTION] * m->l0[i]);
        m->x[ARM6_X_TS + i] = arm6_hill_steady_state(r[ARM6_VR_K_SE_STATIC], r[ARM6_VR_K_PE_STATIC], k.length[i],
                                                     r[ARM6_VR_L0_STATIC_FRACTION] * m->l0[i]);
    }
    m->h_next = 0.0;
    arm6_compute_outputs(m);
}

/* Right-hand side of the 28 ODEs: eq:hill1 (T), eq:hill2 (T^d, T^s), eq:gto1/eq:gto2 (Ib) and the
 * arm dynamics. The inputs alpha are held constant over a communication step. */
void arm6_derivatives(const void *model, const double *x, double *dxdt) {
    const Arm6Model *m = (const Arm6Model *)model;
    const double *r = m->real;
    const double K_SE = r[ARM6_VR_K_SE], K_PE = r[ARM6_VR_K_PE], b = r[ARM6_VR_B_MUSCLE];
    const double K_SE_d = r[ARM6_VR_K_SE_DYNAMIC], K_PE_d = r[ARM6_VR_K_PE_DYNAMIC], b_d = r[ARM6_VR_B_DYNAMIC];
    const double K_SE_s = r[ARM6_VR_K_SE_STATIC], K_PE_s = r[ARM6_VR_K_PE_STATIC], b_s = r[ARM6_VR_B_STATIC];
    const double frac_d = r[ARM6_VR_L0_DYNAMIC_FRACTION], frac_s = r[ARM6_VR_L0_STATIC_FRACTION];
    const double tau_Ib = r[ARM6_VR_TAU_IB];
    const int torques_on = m->boolean[ARM6_VR_MUSCLE_TORQUES];
    Arm6Kinematics k;
    double tau[2] = {0.0, 0.0};
    double qdd[2];
    int i;
    arm6_kinematics(m, x[ARM6_X_Q1], x[ARM6_X_Q2], x[ARM6_X_QD1], x[ARM6_X_QD2],
                    m->boolean[ARM6_VR_LEGACY_FOREARM_VELOCITY], &k);
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        const double T = x[ARM6_X_T + i];
        const double l = k.length[i], v = k.velocity[i], l0 = m->l0[i];
        dxdt[ARM6_X_T + i] = arm6_hill_derivative(K_SE, K_PE, b, l, l0, v, T, r[ARM6_VR_MUSCLE_GAIN(i)] *
                                                  r[ARM6_VR_ALPHA(i)]);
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

/* eq:gto1 rectifies T: dIb/dt has a kink where a tension crosses 0. Returns the fraction of the
 * step (linear estimate) at which the first tension changes sign, or 1 if none does. */
double arm6_tension_kink(const void *model, const double *x_old, const double *x_new) {
    double theta = 1.0;
    int i;
    (void)model;
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        const double before = x_old[ARM6_X_T + i], after = x_new[ARM6_X_T + i];
        if ((before > 0.0) != (after > 0.0)) {
            const double fraction = before / (before - after);
            if (fraction < theta) theta = fraction;
        }
    }
    return theta;
}

/* All outputs at the current state; Ia and II (eq:Ia, eq:II) are algebraic in the state. */
void arm6_compute_outputs(Arm6Model *m) {
    double *r = m->real;
    const double *x = m->x;
    Arm6Kinematics k;
    int i;
    arm6_kinematics(m, x[ARM6_X_Q1], x[ARM6_X_Q2], x[ARM6_X_QD1], x[ARM6_X_QD2],
                    m->boolean[ARM6_VR_LEGACY_FOREARM_VELOCITY], &k);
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
        r[ARM6_VR_TENSION(i)] = x[ARM6_X_T + i];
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
