/* Two-segment planar arm without gravity (model-notes 1.1):
 *   M(q) qdd + C(q, qd) = tau - mu qd,  C1 = -h (2 qd1 qd2 + qd2^2),  C2 = h qd1^2,
 * with M(q2) and h(q2) from the plant model (arm6_mass_matrix: uniform rods for arm6, rigid bodies
 * with centres of mass for arm26), plus the repulsive joint-limit torques and viscosity of the
 * original's "bouncy" arm, and the plant model's passive joint impedance (arm6_passive_joint_impedance).
 */
#include <math.h>

#include "model.h"

/* Repulsive torque (l_torque / |distance to the limit|)^2 of one limit; 1e-10 as in the original. */
static double limit_torque(double gain, double distance) {
    const double r = gain / (fabs(distance) + 1e-10);
    return r * r;
}

void arm6_joint_limits(const Arm6Model *m, double q1, double q2, double tau_limit[2], double mu_limit[2]) {
    const double gain = m->real[ARM6_VR_LIMIT_TORQUE_GAIN];
    const double visco = m->real[ARM6_VR_LIMIT_VISCOSITY_GAIN];
    const double s_low = limit_torque(gain, q1 - m->real[ARM6_VR_Q_SHOULDER_MIN]);
    const double s_high = limit_torque(gain, m->real[ARM6_VR_Q_SHOULDER_MAX] - q1);
    const double e_low = limit_torque(gain, q2 - m->real[ARM6_VR_Q_ELBOW_MIN]);
    const double e_high = limit_torque(gain, m->real[ARM6_VR_Q_ELBOW_MAX] - q2);
    tau_limit[0] = s_low - s_high;
    tau_limit[1] = e_low - e_high;
    mu_limit[0] = visco * (s_low + s_high);
    mu_limit[1] = visco * (e_low + e_high);
}

void arm6_accelerations(const Arm6Model *m, double q1, double q2, double qd1, double qd2,
                        const double tau[2], double qdd[2]) {
    double M11, M12, M22, h;
    double passive[2] = {tau[0], tau[1]};
    double mu[2];
    double mu1, mu2, tau1, tau2;
    double r1, r2, det;
    arm6_passive_joint_impedance(m, q1, q2, passive, mu);
    tau1 = passive[0];
    tau2 = passive[1];
    mu1 = mu[0];
    mu2 = mu[1];
    arm6_mass_matrix(m, q2, &M11, &M12, &M22, &h);
    if (m->boolean[ARM6_VR_JOINT_LIMITS]) {
        double tau_limit[2], mu_limit[2];
        arm6_joint_limits(m, q1, q2, tau_limit, mu_limit);
        tau1 += tau_limit[0];
        tau2 += tau_limit[1];
        mu1 += mu_limit[0];
        mu2 += mu_limit[1];
    }
    r1 = tau1 - mu1 * qd1 + h * (2.0 * qd1 * qd2 + qd2 * qd2);
    r2 = tau2 - mu2 * qd2 - h * qd1 * qd1;
    det = M11 * M22 - M12 * M12;
    qdd[0] = (M22 * r1 - M12 * r2) / det;
    qdd[1] = (M11 * r2 - M12 * r1) / det;
}
