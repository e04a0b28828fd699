/* Hill muscle, bag fibres and afferents (model-notes section 2). */
#include <math.h>

#include "model.h"

/* eq:hill1 / eq:hill2: dT/dt = (K_SE/b) [K_PE (l - l0) + b v - (1 + K_PE/K_SE) T + g I], written
 * without dividing by K_SE. `drive` is g I (0 for the bag fibres, which get no gamma input). */
double arm6_hill_derivative(double K_SE, double K_PE, double b, double length, double rest_length,
                            double velocity, double T, double drive) {
    return (K_SE * (K_PE * (length - rest_length) + b * velocity + drive) - (K_SE + K_PE) * T) / b;
}

/* Resting tension of eq:hill1/eq:hill2 at zero velocity and zero drive. */
double arm6_hill_steady_state(double K_SE, double K_PE, double length, double rest_length) {
    return K_SE * K_PE * (length - rest_length) / (K_SE + K_PE);
}

/* eq:Ia: Ia = g_Ia [ f_s T^s / K_SE^s + (1 - f_s) T^d / K_SE^d ]. */
double arm6_ia(const Arm6Model *m, int i, double T_static, double T_dynamic) {
    const double f_s = m->real[ARM6_VR_F_S_IA];
    return m->real[ARM6_VR_G_IA(i)] *
           (f_s * T_static / m->real[ARM6_VR_K_SE_STATIC] + (1.0 - f_s) * T_dynamic / m->real[ARM6_VR_K_SE_DYNAMIC]);
}

/* eq:II: II = g_II [ f_s T^s / K_SE^s + ((1 - f_s) / K_PE^s) (T^s - b^s v) ]. */
double arm6_ii(const Arm6Model *m, int i, double T_static, double velocity) {
    const double f_s = m->real[ARM6_VR_F_S_II];
    return m->real[ARM6_VR_G_II(i)] *
           (f_s * T_static / m->real[ARM6_VR_K_SE_STATIC] +
            (1.0 - f_s) / m->real[ARM6_VR_K_PE_STATIC] * (T_static - m->real[ARM6_VR_B_STATIC] * velocity));
}

/* eq:gto1: r = g_Ib log(T^+ / T_0 + 1), the drive of eq:gto2 (tau_Ib dIb/dt = r - Ib). */
double arm6_gto_rate(const Arm6Model *m, double T) {
    const double T_plus = T > 0.0 ? T : 0.0;
    return m->real[ARM6_VR_G_IB] * log(T_plus / m->real[ARM6_VR_T0_IB] + 1.0);
}

/* --- arm26's Hill muscle (rigid tendon): constants of MotorNet's RigidTendonHillMuscle after
 * Kistemaker, Wong & Gribble (2010); the formulas below are written from those facts. Lengths are
 * normalised by the optimal fibre length l_opt, velocities by fv_velocity_scale l_opt. --------- */

/* Active force-length factor: the parabola f_L = 1 - ((l_n - 1)/w)^2, peak 1 at l_n = 1, floored. */
double arm26_force_length(double normalised_length, double width, double floor) {
    const double d = (normalised_length - 1.0) / width;
    const double f = 1.0 - d * d;
    return f > floor ? f : floor;
}

/* Passive force / F_max: 0 up to the slack length, then ((l_n - slack)/(unit - slack))^2, which is
 * 1 at l_n = unit (MotorNet: slack 1.4, unit 1.66, i.e. k_PE = 1/(1.66 - 1.4)^2). */
double arm26_passive_force(double normalised_length, double slack_length, double unit_force_length) {
    double s;
    if (normalised_length <= slack_length) return 0.0;
    s = (normalised_length - slack_length) / (unit_force_length - slack_length);
    return s * s;
}

/* Active force / F_max at activation a, force-length factor f_L and normalised velocity v_n
 * (negative: shortening).
 *   Shortening, Hill's hyperbola: F = a (f_L b + a_r v_n) / (b - v_n), floored at 0, with
 *   a_r = a_rel (times f_L beyond l_opt) and b = b_rel, reduced at low activation by
 *   (1 - 0.9 (q_crit - a)/(q_crit - 0.005))^2 when a < q_crit (Kistemaker et al. 2010).
 *   Its slope at v_n = 0 is s = a (f_L + a_r)/b.
 *   Lengthening: F = a f_L (1 + (A - 1) v_n/(v_n + c)), rising from the isometric a f_L towards
 *   A a f_L (A: eccentric_asymptote) with slope 2 s at v_n = 0, twice the shortening slope as in
 *   Kistemaker's model, so c = (A - 1) f_L b / (2 (f_L + a_r)). */
double arm26_force_velocity(double activation, double f_L, double normalised_length, double normalised_velocity,
                            double a_rel, double b_rel, double q_crit, double eccentric_asymptote) {
    const double a_r = normalised_length > 1.0 ? a_rel * f_L : a_rel;
    double b = b_rel;
    if (activation < q_crit) {
        const double reduction = 1.0 - 0.9 * (q_crit - activation) / (q_crit - 0.005);
        b *= reduction * reduction;
    }
    if (normalised_velocity <= 0.0) {
        const double force = activation * (f_L * b + a_r * normalised_velocity) / (b - normalised_velocity);
        return force > 0.0 ? force : 0.0;
    } else {
        const double c = (eccentric_asymptote - 1.0) * f_L * b / (2.0 * (f_L + a_r));
        return activation * f_L *
               (1.0 + (eccentric_asymptote - 1.0) * normalised_velocity / (normalised_velocity + c));
    }
}

/* First-order activation dynamics (Thelen 2003, as in MotorNet):
 *   da/dt = (u - a)/(tau_act (0.5 + 1.5 a)) when u > a, else (u - a)(0.5 + 1.5 a)/tau_deact,
 * with the excitation u and, in the time constant, a clipped to [0, 1]. */
double arm26_activation_rate(double excitation, double activation, double tau_activation, double tau_deactivation) {
    const double u = excitation < 0.0 ? 0.0 : (excitation > 1.0 ? 1.0 : excitation);
    const double a = activation < 0.0 ? 0.0 : (activation > 1.0 ? 1.0 : activation);
    const double speed = 0.5 + 1.5 * a;
    if (u > activation) return (u - activation) / (tau_activation * speed);
    return (u - activation) * speed / tau_deactivation;
}
