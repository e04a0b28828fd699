/* Dormand-Prince 5(4) (Dormand & Prince 1980) with the error norm and step-size control of SciPy's
 * RK45: RMS norm of err / (abs_tol + rel_tol max(|x|, |x_new|)), safety 0.9, factor in [0.2, 10],
 * no growth right after a rejection; first step by Hairer's heuristic. */
#include <float.h>
#include <math.h>
#include <string.h>

#include "dopri5.h"

#define SAFETY 0.9
#define MIN_FACTOR 0.2
#define MAX_FACTOR 10.0
#define ERROR_EXPONENT (-0.2)
/* A kink closer than this fraction of the step to either end costs O((fraction h)^3) accuracy only. */
#define KINK_MARGIN 1e-3
#define MAX_KINK_LANDINGS 4

static const double A21 = 1.0 / 5.0;
static const double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
static const double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
static const double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0, A53 = 64448.0 / 6561.0, A54 = -212.0 / 729.0;
static const double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0, A64 = 49.0 / 176.0,
                    A65 = -5103.0 / 18656.0;
static const double B1 = 35.0 / 384.0, B3 = 500.0 / 1113.0, B4 = 125.0 / 192.0, B5 = -2187.0 / 6784.0,
                    B6 = 11.0 / 84.0;
/* fifth-order minus embedded fourth-order weights */
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0, E5 = -17253.0 / 339200.0,
                    E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;

static double rms_scaled(int n, const double *v, const double *x, const double *settings_scale_ref,
                         const Dopri5Settings *s) {
    double sum = 0.0;
    int i;
    for (i = 0; i < n; ++i) {
        const double ref = settings_scale_ref ? fmax(fabs(x[i]), fabs(settings_scale_ref[i])) : fabs(x[i]);
        const double scaled = v[i] / (s->abs_tol + s->rel_tol * ref);
        sum += scaled * scaled;
    }
    return sqrt(sum / n);
}

static int all_finite(int n, const double *v) {
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(v[i])) return 0;
    }
    return 1;
}

/* Hairer, Norsett & Wanner (1993), II.4: initial step from the sizes of x, f(x) and f's change. */
static double initial_step(Dopri5Rhs f, const void *ctx, int n, const double *x, const double *f0,
                           const Dopri5Settings *s, double span, Dopri5Stats *stats) {
    double x1[DOPRI5_MAX_DIM], f1[DOPRI5_MAX_DIM], df[DOPRI5_MAX_DIM];
    const double d0 = rms_scaled(n, x, x, 0, s);
    const double d1 = rms_scaled(n, f0, x, 0, s);
    double h0, h1, d2;
    int i;
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (!isfinite(h0) || !(h0 > 0.0)) h0 = 1e-6; /* scales overflowed (absurdly small tolerances) */
    if (h0 > span) h0 = span;
    for (i = 0; i < n; ++i) x1[i] = x[i] + h0 * f0[i];
    f(ctx, x1, f1);
    stats->evaluations++;
    for (i = 0; i < n; ++i) df[i] = f1[i] - f0[i];
    d2 = rms_scaled(n, df, x, 0, s) / h0;
    if (!isfinite(d2)) return h0;
    if (d1 <= 1e-15 && d2 <= 1e-15) {
        h1 = fmax(1e-6, h0 * 1e-3);
    } else {
        h1 = pow(0.01 / fmax(d1, d2), 0.2);
    }
    if (!isfinite(h1) || !(h1 > 0.0)) return h0;
    return fmin(100.0 * h0, h1);
}

Dopri5Result dopri5_integrate(Dopri5Rhs f, const void *ctx, int n, double *x, double t, double t_end,
                              double *h_next, const Dopri5Settings *s, Dopri5Stats *stats) {
    double k1[DOPRI5_MAX_DIM], k2[DOPRI5_MAX_DIM], k3[DOPRI5_MAX_DIM], k4[DOPRI5_MAX_DIM];
    double k5[DOPRI5_MAX_DIM], k6[DOPRI5_MAX_DIM], k7[DOPRI5_MAX_DIM];
    double y[DOPRI5_MAX_DIM], x_new[DOPRI5_MAX_DIM], err[DOPRI5_MAX_DIM];
    double h;
    int i;
    memset(stats, 0, sizeof(*stats));
    stats->t_reached = t;
    f(ctx, x, k1);
    stats->evaluations++;
    if (!all_finite(n, k1)) return DOPRI5_NOT_FINITE;
    h = *h_next > 0.0 ? *h_next : initial_step(f, ctx, n, x, k1, s, t_end - t, stats);
    while (t < t_end) {
        const double h_min = fmax(10.0 * (nextafter(t, INFINITY) - t), 1e-14);
        int rejected_here = 0;
        int landings = 0;
        double h_before_landing = 0.0;
        for (;;) {
            double h_try = h, error_norm, t_new;
            int clipped = 0;
            if (stats->attempts >= s->max_attempts) return DOPRI5_TOO_MANY_STEPS;
            if (!(h >= h_min)) return DOPRI5_STEP_TOO_SMALL; /* also catches a NaN step size */
            if (t + h_try >= t_end) {
                h_try = t_end - t;
                clipped = 1;
            }
            t_new = clipped ? t_end : t + h_try;
            stats->attempts++;
            for (i = 0; i < n; ++i) y[i] = x[i] + h_try * A21 * k1[i];
            f(ctx, y, k2);
            for (i = 0; i < n; ++i) y[i] = x[i] + h_try * (A31 * k1[i] + A32 * k2[i]);
            f(ctx, y, k3);
            for (i = 0; i < n; ++i) y[i] = x[i] + h_try * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
            f(ctx, y, k4);
            for (i = 0; i < n; ++i) y[i] = x[i] + h_try * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
            f(ctx, y, k5);
            for (i = 0; i < n; ++i)
                y[i] = x[i] + h_try * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
            f(ctx, y, k6);
            for (i = 0; i < n; ++i)
                x_new[i] = x[i] + h_try * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
            f(ctx, x_new, k7);
            stats->evaluations += 6;
            for (i = 0; i < n; ++i)
                err[i] = h_try * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            error_norm = rms_scaled(n, err, x, x_new, s);
            if (!isfinite(error_norm) || !all_finite(n, x_new) || !all_finite(n, k7)) {
                /* a NaN or overflow inside the step: retry smaller, as for a large error */
                error_norm = INFINITY;
            }
            if (error_norm <= 1.0 && s->kink && landings < MAX_KINK_LANDINGS) {
                const double theta = s->kink(ctx, x, x_new);
                if (theta > KINK_MARGIN && theta < 1.0 - KINK_MARGIN && h_try * theta >= h_min) {
                    if (landings == 0) h_before_landing = clipped ? fmax(h, h_try) : h_try;
                    h = h_try * theta;
                    landings++;
                    stats->kink_landings++;
                    continue;
                }
            }
            if (error_norm <= 1.0) {
                double factor = error_norm == 0.0 ? MAX_FACTOR : fmin(MAX_FACTOR, SAFETY * pow(error_norm, ERROR_EXPONENT));
                double h_proposed;
                if (rejected_here) factor = fmin(1.0, factor);
                h_proposed = h_try * factor;
                /* a step shortened to hit t_end says little about the step size the solution allows */
                h = clipped ? fmax(h, h_proposed) : h_proposed;
                /* a step shortened to land on a kink, likewise */
                if (landings > 0) h = fmax(h, h_before_landing);
                memcpy(x, x_new, (size_t)n * sizeof(double));
                memcpy(k1, k7, (size_t)n * sizeof(double));
                t = t_new;
                stats->t_reached = t;
                break;
            }
            h = h_try * (isfinite(error_norm) ? fmax(MIN_FACTOR, SAFETY * pow(error_norm, ERROR_EXPONENT)) : MIN_FACTOR);
            rejected_here = 1;
            stats->rejected++;
        }
    }
    *h_next = h;
    if (!all_finite(n, x)) return DOPRI5_NOT_FINITE;
    return DOPRI5_OK;
}
