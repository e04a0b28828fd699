/* arm26's geometry (plant model "hill_rigid_tendon"): elbow and hand of the two-segment arm, and
 * each muscle's musculotendon length as the polynomial of MotorNet's RigidTendonArm26,
 *   l_MT(q) = a0 + sum_j (a1_j + a2_j d_j) d_j,  d_j = q_j - a3_j,
 * so dl_MT/dq_j = a1_j + 2 a2_j d_j (the moment arm is its negative). The tendon is rigid: the
 * fibre length is l_MT - tendon slack length and the fibre velocity is dl_MT/dt.
 *
 * Drawing points (outputs prox_*, dist_*; they take no part in the dynamics): each muscle is a line
 * parallel to the segment it spans, offset from each joint it crosses by its moment arm there, on
 * the side its pull turns the joint. A muscle crossing the shoulder starts beside the shoulder,
 * one crossing only the elbow starts halfway along the upper arm; a muscle crossing the elbow ends
 * a quarter of the forearm beyond the elbow, one crossing only the shoulder halfway along the
 * upper arm.
 */
#include <math.h>

#include "model.h"

void arm6_prepare_geometry(Arm6Model *m) {
    (void)m; /* nothing to derive: lengths are polynomials of q */
}

static int crosses_shoulder(const double *r, int i) {
    return r[ARM6_VR_LENGTH_A1_SHOULDER(i)] != 0.0 || r[ARM6_VR_LENGTH_A2_SHOULDER(i)] != 0.0;
}

static int crosses_elbow(const double *r, int i) {
    return r[ARM6_VR_LENGTH_A1_ELBOW(i)] != 0.0 || r[ARM6_VR_LENGTH_A2_ELBOW(i)] != 0.0;
}

void arm6_kinematics(const Arm6Model *m, double q1, double q2, double qd1, double qd2, Arm6Kinematics *k) {
    const double *r = m->real;
    const double L1 = r[ARM6_VR_L_UPPER], L2 = r[ARM6_VR_L_FORE];
    const double d1 = q1 - r[ARM6_VR_LENGTH_Q_OFFSET_SHOULDER];
    const double d2 = q2 - r[ARM6_VR_LENGTH_Q_OFFSET_ELBOW];
    const double c1 = cos(q1), s1 = sin(q1), c12 = cos(q1 + q2), s12 = sin(q1 + q2);
    /* unit vectors along (u) and normal to (n, towards positive rotation) each segment */
    const double u1[2] = {c1, s1}, n1[2] = {-s1, c1}, u2[2] = {c12, s12}, n2[2] = {-s12, c12};
    int i;
    k->elbow[0] = L1 * c1;
    k->elbow[1] = L1 * s1;
    k->hand[0] = k->elbow[0] + L2 * c12;
    k->hand[1] = k->elbow[1] + L2 * s12;
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        const double a1s = r[ARM6_VR_LENGTH_A1_SHOULDER(i)], a2s = r[ARM6_VR_LENGTH_A2_SHOULDER(i)];
        const double a1e = r[ARM6_VR_LENGTH_A1_ELBOW(i)], a2e = r[ARM6_VR_LENGTH_A2_ELBOW(i)];
        const double musculotendon = r[ARM6_VR_LENGTH_A0(i)] + (a1s + a2s * d1) * d1 + (a1e + a2e * d2) * d2;
        const double arm_shoulder = -(a1s + 2.0 * a2s * d1), arm_elbow = -(a1e + 2.0 * a2e * d2);
        int j;
        k->length[i] = musculotendon - r[ARM6_VR_TENDON_SLACK_LENGTH(i)];
        k->dl_dq[i][0] = -arm_shoulder;
        k->dl_dq[i][1] = -arm_elbow;
        k->velocity[i] = k->dl_dq[i][0] * qd1 + k->dl_dq[i][1] * qd2;
        for (j = 0; j < 2; ++j) {
            k->prox[i][j] = crosses_shoulder(r, i) ? arm_shoulder * n1[j]
                                                   : k->elbow[j] - 0.5 * L1 * u1[j] + arm_elbow * n1[j];
            k->dist[i][j] = crosses_elbow(r, i) ? k->elbow[j] + 0.25 * L2 * u2[j] + arm_elbow * n2[j]
                                                : 0.5 * L1 * u1[j] + arm_shoulder * n1[j];
        }
    }
}
