/* Adaptive Dormand-Prince 5(4) integrator with the step control of SciPy's RK45. */
#ifndef ARM6_DOPRI5_H
#define ARM6_DOPRI5_H

#define DOPRI5_MAX_DIM 32

typedef void (*Dopri5Rhs)(const void *context, const double *x, double *dxdt);

/* Optional: where f stops being smooth. Given the states at both ends of a step, returns the
 * fraction of the step (0..1, linear estimate) at which the first non-smooth point is crossed,
 * or 1 if none is. The integrator then lands a step on that point, because the embedded error
 * estimate cannot see a kink in f. */
typedef double (*Dopri5Kink)(const void *context, const double *x_old, const double *x_new);

typedef struct {
    double rel_tol;
    double abs_tol;
    int max_attempts; /* accepted plus rejected steps allowed in one call */
    Dopri5Kink kink;  /* may be NULL */
} Dopri5Settings;

typedef enum {
    DOPRI5_OK = 0,
    DOPRI5_TOO_MANY_STEPS,  /* max_attempts reached before t_end */
    DOPRI5_STEP_TOO_SMALL,  /* the tolerance needs a step below the resolution of t */
    DOPRI5_NOT_FINITE       /* the state or its derivative became NaN or infinite */
} Dopri5Result;

typedef struct {
    int attempts;
    int rejected;
    int kink_landings;
    int evaluations;
    double t_reached;
} Dopri5Stats;

/* Integrates the autonomous system dx/dt = f(x) from t to t_end in place. *h_next is the step-size
 * proposal on entry (<= 0: choose one) and the proposal for the next call on exit. On failure x is
 * left at the last accepted state (stats->t_reached). */
Dopri5Result dopri5_integrate(Dopri5Rhs f, const void *context, int n, double *x, double t, double t_end,
                              double *h_next, const Dopri5Settings *settings, Dopri5Stats *stats);

#endif
