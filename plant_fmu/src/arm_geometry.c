/* arm6's geometry (plant model "viscoelastic"): elbow, hand, muscle insertion points, lengths,
 * dl/dq and muscle velocities (model-notes 1.1 and 1.2).
 *
 * Frames: the upper arm rotates by q1 about the shoulder (origin); the forearm rotates by q1 + q2
 * about the elbow. Insertion points are given in the reference pose q = (0, pi/2), where the upper
 * arm lies along +x and the forearm points along +y from the elbow at (L1, 0). Which segment
 * carries each point comes from the generated tables (arm6_proximal_segment, arm6_distal_segment).
 */
#include <math.h>

#include "model.h"

/* Reference-pose point -> coordinates in its segment's frame. The points are given for an arm with
 * segments L1_ref, L2_ref (insertion_L_upper, insertion_L_fore): in the reference pose the upper arm
 * lies along +x, the forearm along +y from the elbow at (L1_ref, 0). On an arm with other lengths the
 * points move with their segments: along the upper arm by along_upper = L1 / L1_ref, along the
 * forearm by along_fore = L2 / L2_ref, keeping their offsets across the segment (at L = L_ref both
 * factors are exactly 1 and the points are the given ones). */
static void to_local(Arm6Segment segment, double L1_ref, double along_upper, double along_fore, const double p[2],
                     double out[2]) {
    switch (segment) {
    case ARM6_SEGMENT_FORE:
        out[0] = p[1] * along_fore;
        out[1] = -(p[0] - L1_ref);
        break;
    case ARM6_SEGMENT_UPPER:
        out[0] = p[0] * along_upper;
        out[1] = p[1];
        break;
    case ARM6_SEGMENT_TRUNK:
    default:
        out[0] = p[0];
        out[1] = p[1];
        break;
    }
}

/* Insertion points in their segment's frame, from the reference-pose parameters. */
void arm6_prepare_geometry(Arm6Model *m) {
    const double L1_ref = m->real[ARM6_VR_INSERTION_L_UPPER];
    const double along_upper = m->real[ARM6_VR_L_UPPER] / L1_ref;
    const double along_fore = m->real[ARM6_VR_L_FORE] / m->real[ARM6_VR_INSERTION_L_FORE];
    int i;
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        const double prox[2] = {m->real[ARM6_VR_INSERTION_PROX_X(i)], m->real[ARM6_VR_INSERTION_PROX_Y(i)]};
        const double dist[2] = {m->real[ARM6_VR_INSERTION_DIST_X(i)], m->real[ARM6_VR_INSERTION_DIST_Y(i)]};
        to_local(arm6_proximal_segment[i], L1_ref, along_upper, along_fore, prox, m->prox_local[i]);
        to_local(arm6_distal_segment[i], L1_ref, along_upper, along_fore, dist, m->dist_local[i]);
    }
}

/* World position of a point, and its partial derivatives d/dq1, d/dq2, plus the derivative with
 * respect to q1 that the original code used for forearm points (rotation of the elbow only). */
typedef struct {
    double c1, s1, c12, s12;
    double elbow[2];
} Frames;

static void place(const Frames *f, Arm6Segment segment, const double local[2], double p[2], double dp_dq1[2],
                  double dp_dq2[2], double legacy_dp_dq1[2]) {
    switch (segment) {
    case ARM6_SEGMENT_UPPER:
        p[0] = f->c1 * local[0] - f->s1 * local[1];
        p[1] = f->s1 * local[0] + f->c1 * local[1];
        dp_dq1[0] = -p[1];
        dp_dq1[1] = p[0];
        dp_dq2[0] = dp_dq2[1] = 0.0;
        legacy_dp_dq1[0] = dp_dq1[0];
        legacy_dp_dq1[1] = dp_dq1[1];
        break;
    case ARM6_SEGMENT_FORE: {
        const double rx = f->c12 * local[0] - f->s12 * local[1];
        const double ry = f->s12 * local[0] + f->c12 * local[1];
        p[0] = f->elbow[0] + rx;
        p[1] = f->elbow[1] + ry;
        dp_dq1[0] = -p[1];
        dp_dq1[1] = p[0];
        dp_dq2[0] = -ry;
        dp_dq2[1] = rx;
        /* notes 1.2: the original omitted the forearm's rotation by dq1 about the elbow */
        legacy_dp_dq1[0] = -f->elbow[1];
        legacy_dp_dq1[1] = f->elbow[0];
        break;
    }
    case ARM6_SEGMENT_TRUNK:
    default:
        p[0] = local[0];
        p[1] = local[1];
        dp_dq1[0] = dp_dq1[1] = dp_dq2[0] = dp_dq2[1] = 0.0;
        legacy_dp_dq1[0] = legacy_dp_dq1[1] = 0.0;
        break;
    }
}

void arm6_kinematics(const Arm6Model *m, double q1, double q2, double qd1, double qd2, Arm6Kinematics *k) {
    const int legacy_velocity = m->boolean[ARM6_VR_LEGACY_FOREARM_VELOCITY];
    const double L1 = m->real[ARM6_VR_L_UPPER];
    const double L2 = m->real[ARM6_VR_L_FORE];
    Frames f;
    int i;
    f.c1 = cos(q1);
    f.s1 = sin(q1);
    f.c12 = cos(q1 + q2);
    f.s12 = sin(q1 + q2);
    f.elbow[0] = L1 * f.c1;
    f.elbow[1] = L1 * f.s1;
    k->elbow[0] = f.elbow[0];
    k->elbow[1] = f.elbow[1];
    k->hand[0] = f.elbow[0] + L2 * f.c12;
    k->hand[1] = f.elbow[1] + L2 * f.s12;
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        double pp1[2], pp2[2], ppl[2], pd1[2], pd2[2], pdl[2];
        double dx, dy, length, ux, uy;
        place(&f, arm6_proximal_segment[i], m->prox_local[i], k->prox[i], pp1, pp2, ppl);
        place(&f, arm6_distal_segment[i], m->dist_local[i], k->dist[i], pd1, pd2, pdl);
        dx = k->dist[i][0] - k->prox[i][0];
        dy = k->dist[i][1] - k->prox[i][1];
        length = sqrt(dx * dx + dy * dy);
        ux = dx / length;
        uy = dy / length;
        k->length[i] = length;
        k->dl_dq[i][0] = ux * (pd1[0] - pp1[0]) + uy * (pd1[1] - pp1[1]);
        k->dl_dq[i][1] = ux * (pd2[0] - pp2[0]) + uy * (pd2[1] - pp2[1]);
        if (legacy_velocity) {
            const double dl_dq1 = ux * (pdl[0] - ppl[0]) + uy * (pdl[1] - ppl[1]);
            k->velocity[i] = dl_dq1 * qd1 + k->dl_dq[i][1] * qd2;
        } else {
            k->velocity[i] = k->dl_dq[i][0] * qd1 + k->dl_dq[i][1] * qd2;
        }
    }
}
