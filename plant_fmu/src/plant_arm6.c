/* arm6's plant model ("viscoelastic", model-notes 1 and 2): linear Hill muscles (eq:hill1) whose
 * state is the extrafusal tension T, between insertion points on two uniform rods. Geometry:
 * arm_geometry.c. */
#include <math.h>
#include <stdio.h>

#include "model.h"

/* Muscle lengths must be positive at the reference and at the start pose (distinct insertion points). */
int arm6_check_model_parameters(const Arm6Model *m, char *message, size_t size) {
    const double *r = m->real;
    Arm6Model local = *m;
    Arm6Kinematics k;
    int i;
    arm6_prepare_geometry(&local);
    arm6_kinematics(&local, ARM6_REFERENCE_Q_SHOULDER, ARM6_REFERENCE_Q_ELBOW, 0.0, 0.0, &k);
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        if (!(k.length[i] > 1e-9)) {
            snprintf(message, size, "muscle %d has rest length %g: its insertion points coincide "
                     "(insertion_prox_*_%d, insertion_dist_*_%d)", i, k.length[i], i, i);
            return 1;
        }
    }
    arm6_kinematics(&local, r[ARM6_VR_Q_SHOULDER_START], r[ARM6_VR_Q_ELBOW_START], 0.0, 0.0, &k);
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        if (!(k.length[i] > 1e-9)) {
            snprintf(message, size, "muscle %d has length %g at the start pose (q_shoulder_start, "
                     "q_elbow_start): its insertion points coincide", i, k.length[i]);
            return 1;
        }
    }
    return 0;
}

/* Uniform rods (I = m L^2/12 about the middle):
 *   M11 = m1 L1^2/3 + m2 (L1^2 + L2^2/3 + L1 L2 cos q2),  M12 = m2 (L2^2/3 + L1 L2 cos q2 / 2),
 *   M22 = m2 L2^2/3,  h = m2 L1 L2 sin q2 / 2. */
void arm6_mass_matrix(const Arm6Model *m, double q2, double *M11, double *M12, double *M22, double *h) {
    const double L1 = m->real[ARM6_VR_L_UPPER];
    const double L2 = m->real[ARM6_VR_L_FORE];
    const double m1 = m->real[ARM6_VR_M_UPPER];
    const double m2 = m->real[ARM6_VR_M_FORE];
    const double c2 = cos(q2);
    *M11 = m1 * L1 * L1 / 3.0 + m2 * (L1 * L1 + L2 * L2 / 3.0 + L1 * L2 * c2);
    *M12 = m2 * (L2 * L2 / 3.0 + 0.5 * L1 * L2 * c2);
    *M22 = m2 * L2 * L2 / 3.0;
    *h = 0.5 * m2 * L1 * L2 * sin(q2);
}

/* arm6's joints have viscous friction and no spring: the muscles' parallel springs K_PE give its stiffness. */
void arm6_passive_joint_impedance(const Arm6Model *m, double q1, double q2, double tau[2], double mu[2]) {
    (void)q1;
    (void)q2;
    (void)tau;
    mu[0] = m->real[ARM6_VR_FRICTION_SHOULDER];
    mu[1] = m->real[ARM6_VR_FRICTION_ELBOW];
}

/* The muscle state is the extrafusal tension T, 0 at the start (model-notes 1.1). */
double arm6_muscle_initial_state(const Arm6Model *m, int i) {
    (void)m;
    (void)i;
    return 0.0;
}

/* eq:hill1 driven by g I, I = alpha_i. */
double arm6_muscle_state_rate(const Arm6Model *m, int i, const Arm6Kinematics *k, double state) {
    const double *r = m->real;
    return arm6_hill_derivative(r[ARM6_VR_K_SE], r[ARM6_VR_K_PE], r[ARM6_VR_B_MUSCLE], k->length[i], m->l0[i],
                                k->velocity[i], state, r[ARM6_VR_MUSCLE_GAIN(i)] * r[ARM6_VR_ALPHA(i)]);
}

double arm6_muscle_tension(const Arm6Model *m, int i, const Arm6Kinematics *k, double state) {
    (void)m;
    (void)i;
    (void)k;
    return state;
}

/* eq:gto1 rectifies T: dIb/dt has a kink where a tension crosses 0. Returns the fraction of the
 * step (linear estimate) at which the first tension changes sign, or 1 if none does. */
double arm6_tension_kink(const void *model, const double *x_old, const double *x_new) {
    double theta = 1.0;
    int i;
    (void)model;
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        const double before = x_old[ARM6_X_MUSCLE + i], after = x_new[ARM6_X_MUSCLE + i];
        if ((before > 0.0) != (after > 0.0)) {
            const double fraction = before / (before - after);
            if (fraction < theta) theta = fraction;
        }
    }
    return theta;
}
