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
