/* arm26's plant model ("hill_rigid_tendon"): MotorNet's RigidTendonArm26 (numbers in
 * plant_fmu/variables.py with their sources). Each muscle's state is its activation a, driven by
 * the excitation alpha through first-order activation dynamics; its force is
 *   F = F_max (a f_L(l/l_opt) f_V(v) + f_PE(l/l_opt))
 * on the fibre length l and velocity v of a rigid tendon (muscles.c: arm26_*). The segments are
 * rigid bodies with centres of mass and inertias. Geometry: arm26_geometry.c. */
#include <math.h>
#include <stdio.h>

#include "model.h"

static const char *const motornet_names[ARM6_N_MUSCLES] = {
    "biceps", "pectoralis", "deltoid", "tricepslong", "brachioradialis", "tricepslat"};

int arm6_check_model_parameters(const Arm6Model *m, char *message, size_t size) {
    const double *r = m->real;
    const double poses[2][2] = {{ARM6_REFERENCE_Q_SHOULDER, ARM6_REFERENCE_Q_ELBOW},
                                {r[ARM6_VR_Q_SHOULDER_START], r[ARM6_VR_Q_ELBOW_START]}};
    const char *const pose_names[2] = {"the reference pose (0, pi/2)",
                                       "the start pose (q_shoulder_start, q_elbow_start)"};
    Arm6Kinematics k;
    int p, i;
    if (!(r[ARM6_VR_PE_UNIT_FORCE_LENGTH] > r[ARM6_VR_PE_SLACK_LENGTH])) {
        snprintf(message, size, "pe_unit_force_length (%g) must exceed pe_slack_length (%g)",
                 r[ARM6_VR_PE_UNIT_FORCE_LENGTH], r[ARM6_VR_PE_SLACK_LENGTH]);
        return 1;
    }
    if (!(r[ARM6_VR_FV_Q_CRIT] > 0.005)) {
        snprintf(message, size, "fv_q_crit (%g) must exceed 0.005, the activation of the slowest muscle",
                 r[ARM6_VR_FV_Q_CRIT]);
        return 1;
    }
    /* the spindles' rest lengths are fibre lengths: a slack fibre at these poses has none */
    for (p = 0; p < 2; ++p) {
        arm6_kinematics(m, poses[p][0], poses[p][1], 0.0, 0.0, &k);
        for (i = 0; i < ARM6_N_MUSCLES; ++i) {
            if (!(k.length[i] > 1e-9)) {
                snprintf(message, size, "muscle %d (%s) has fibre length %g at %s: its musculotendon length "
                         "(length_a*_%d) does not exceed tendon_slack_length_%d", i, motornet_names[i], k.length[i],
                         pose_names[p], i, i);
                return 1;
            }
        }
    }
    return 0;
}

/* Rigid bodies with centres of mass c_j from their proximal joints and inertias m_j k_j^2 about them:
 *   M11 = m1 (c1^2 + k1^2) + m2 (L1^2 + c2^2 + k2^2 + 2 L1 c2 cos q2),
 *   M12 = m2 (c2^2 + k2^2 + L1 c2 cos q2),  M22 = m2 (c2^2 + k2^2),  h = m2 L1 c2 sin q2. */
void arm6_mass_matrix(const Arm6Model *m, double q2, double *M11, double *M12, double *M22, double *h) {
    const double *r = m->real;
    const double L1 = r[ARM6_VR_L_UPPER];
    const double m1 = r[ARM6_VR_M_UPPER], m2 = r[ARM6_VR_M_FORE];
    const double c1 = r[ARM6_VR_COM_UPPER], c2 = r[ARM6_VR_COM_FORE];
    const double k1 = r[ARM6_VR_GYRATION_RADIUS_UPPER], k2 = r[ARM6_VR_GYRATION_RADIUS_FORE];
    const double fore_about_elbow = m2 * (c2 * c2 + k2 * k2);
    const double coupling = m2 * L1 * c2;
    *M11 = m1 * (c1 * c1 + k1 * k1) + m2 * L1 * L1 + fore_about_elbow + 2.0 * coupling * cos(q2);
    *M12 = fore_about_elbow + coupling * cos(q2);
    *M22 = fore_about_elbow;
    *h = coupling * sin(q2);
}

/* Passive joint impedance (variables.py, ARM26_PASSIVE_JOINTS), which MotorNet's arm leaves out:
 * tau_j -= K_j (q_j - q_rest_j) and viscous friction mu_j; none when passive_joints is false. */
void arm6_passive_joint_impedance(const Arm6Model *m, double q1, double q2, double tau[2], double mu[2]) {
    const double *r = m->real;
    if (!m->boolean[ARM6_VR_PASSIVE_JOINTS]) {
        mu[0] = 0.0;
        mu[1] = 0.0;
        return;
    }
    tau[0] -= r[ARM6_VR_PASSIVE_STIFFNESS_SHOULDER] * (q1 - r[ARM6_VR_PASSIVE_REST_SHOULDER]);
    tau[1] -= r[ARM6_VR_PASSIVE_STIFFNESS_ELBOW] * (q2 - r[ARM6_VR_PASSIVE_REST_ELBOW]);
    mu[0] = r[ARM6_VR_FRICTION_SHOULDER];
    mu[1] = r[ARM6_VR_FRICTION_ELBOW];
}

/* The muscle state is the activation, 0 at the start (a relaxed arm). */
double arm6_muscle_initial_state(const Arm6Model *m, int i) {
    (void)m;
    (void)i;
    return 0.0;
}

double arm6_muscle_state_rate(const Arm6Model *m, int i, const Arm6Kinematics *k, double state) {
    const double *r = m->real;
    (void)k;
    return arm26_activation_rate(r[ARM6_VR_ALPHA(i)], state, r[ARM6_VR_TAU_ACTIVATION], r[ARM6_VR_TAU_DEACTIVATION]);
}

double arm6_muscle_tension(const Arm6Model *m, int i, const Arm6Kinematics *k, double state) {
    const double *r = m->real;
    const double l_opt = r[ARM6_VR_OPTIMAL_FIBRE_LENGTH(i)];
    const double activation = state < 0.0 ? 0.0 : (state > 1.0 ? 1.0 : state);
    const double l_n = k->length[i] / l_opt;
    const double v_n = k->velocity[i] / (r[ARM6_VR_FV_VELOCITY_SCALE] * l_opt);
    const double f_L = arm26_force_length(l_n, r[ARM6_VR_FL_WIDTH], r[ARM6_VR_FL_MIN]);
    const double active = arm26_force_velocity(activation, f_L, l_n, v_n, r[ARM6_VR_FV_A_REL], r[ARM6_VR_FV_B_REL],
                                               r[ARM6_VR_FV_Q_CRIT], r[ARM6_VR_FV_ECCENTRIC_ASYMPTOTE]);
    const double passive = arm26_passive_force(l_n, r[ARM6_VR_PE_SLACK_LENGTH], r[ARM6_VR_PE_UNIT_FORCE_LENGTH]);
    return r[ARM6_VR_MAX_ISOMETRIC_FORCE(i)] * (active + passive);
}

/* The force is never negative, so eq:gto1's rectification has no kink; the Hill muscle's own kinks
 * (u = a in the activation dynamics, v = 0 in f_V) are continuous in value and left to the
 * step-size control. */
double arm6_tension_kink(const void *model, const double *x_old, const double *x_new) {
    (void)model;
    (void)x_old;
    (void)x_new;
    return 1.0;
}
