/* Adaptive Dormand-Prince 5(4) with error control, dense output of order 4 and location of
 * the zeros of a model's switching functions on the dense output.
 *
 * Coefficients: J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta formulae",
 * J. Comp. Appl. Math. 6 (1980); continuous extension as in E. Hairer, S. P. Norsett,
 * G. Wanner, "Solving Ordinary Differential Equations I", 2nd ed., section II.6. */
#include "fmu_integrator.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define C2 (1.0 / 5.0)
#define C3 (3.0 / 10.0)
#define C4 (4.0 / 5.0)
#define C5 (8.0 / 9.0)
#define A21 (1.0 / 5.0)
#define A31 (3.0 / 40.0)
#define A32 (9.0 / 40.0)
#define A41 (44.0 / 45.0)
#define A42 (-56.0 / 15.0)
#define A43 (32.0 / 9.0)
#define A51 (19372.0 / 6561.0)
#define A52 (-25360.0 / 2187.0)
#define A53 (64448.0 / 6561.0)
#define A54 (-212.0 / 729.0)
#define A61 (9017.0 / 3168.0)
#define A62 (-355.0 / 33.0)
#define A63 (46732.0 / 5247.0)
#define A64 (49.0 / 176.0)
#define A65 (-5103.0 / 18656.0)
#define A71 (35.0 / 384.0)
#define A73 (500.0 / 1113.0)
#define A74 (125.0 / 192.0)
#define A75 (-2187.0 / 6784.0)
#define A76 (11.0 / 84.0)
/* difference of the 5th- and 4th-order weights */
#define E1 (71.0 / 57600.0)
#define E3 (-71.0 / 16695.0)
#define E4 (71.0 / 1920.0)
#define E5 (-17253.0 / 339200.0)
#define E6 (22.0 / 525.0)
#define E7 (-1.0 / 40.0)
/* dense output */
#define D1 (-12715105075.0 / 11282082432.0)
#define D3 (87487479700.0 / 32700410799.0)
#define D4 (-10690763975.0 / 1880347072.0)
#define D5 (701980252875.0 / 199316789632.0)
#define D6 (-1453857185.0 / 822651844.0)
#define D7 (69997945.0 / 29380423.0)

#define SAFETY 0.9
#define FAC_MIN 0.2
#define FAC_MAX 5.0
#define MAX_ZERO_ADVANCE_EVENTS 1000
#define MAX_ROOT_ITERATIONS 200
/* The cost of one call is bounded: a too-stiff setting, a diverging run or a host asking for a
 * very long step ends in a message, not a hang. The budget counts evaluations of the
 * right-hand side and of the switching functions, weighted by the model's evaluation_weight
 * (units of ~170 ns): 4e6 units take ~0.7 s (the gear model's default evaluation is ~170 ns on
 * this project's test machine); a default gear run needs ~1e5 per simulated second, so one
 * doStep may cover up to ~30 s of simulated time. */
#define MAX_EVALUATIONS_PER_CALL 4000000L

static double *alloc_doubles(int n) { return (double *)calloc((size_t)(n > 0 ? n : 1), sizeof(double)); }

int fmu_integrator_init(fmuIntegrator *in, int n, int n_modes, int n_switches) {
    int i, ok = 1;
    memset(in, 0, sizeof(*in));
    in->n = n;
    in->n_modes = n_modes;
    in->n_switches = n_switches;
    in->atol = alloc_doubles(n);
    ok = ok && in->atol;
    for (i = 0; i < 7; i++) {
        in->k[i] = alloc_doubles(n);
        ok = ok && in->k[i];
    }
    for (i = 0; i < 5; i++) {
        in->dense[i] = alloc_doubles(n);
        ok = ok && in->dense[i];
    }
    in->y_new = alloc_doubles(n);
    in->y_stage = alloc_doubles(n);
    in->y_event = alloc_doubles(n);
    in->g = alloc_doubles(n_switches);
    in->g_event = alloc_doubles(n_switches);
    in->signs = (int *)calloc((size_t)(n_switches > 0 ? n_switches : 1), sizeof(int));
    in->modes_scratch = (int *)calloc((size_t)(n_modes > 0 ? n_modes : 1), sizeof(int));
    ok = ok && in->y_new && in->y_stage && in->y_event && in->g && in->g_event && in->signs &&
         in->modes_scratch;
    if (!ok) {
        fmu_integrator_free(in);
        return 1;
    }
    return 0;
}

void fmu_integrator_free(fmuIntegrator *in) {
    int i;
    free(in->atol);
    for (i = 0; i < 7; i++) free(in->k[i]);
    for (i = 0; i < 5; i++) free(in->dense[i]);
    free(in->y_new);
    free(in->y_stage);
    free(in->y_event);
    free(in->g);
    free(in->g_event);
    free(in->signs);
    free(in->modes_scratch);
    memset(in, 0, sizeof(*in));
}

/* Root-mean-square norm of v scaled by atol + rtol max(|a|, |b|). */
static double scaled_norm(const fmuIntegrator *in, const double *v, const double *a,
                          const double *b) {
    double sum = 0.0;
    int i;
    for (i = 0; i < in->n; i++) {
        /* a comparison, not fmax (a library call at -O2): the same for every non-NaN */
        const double fa = fabs(a[i]), fb = fabs(b[i]);
        double scale = in->atol[i] + in->rtol * (fa > fb ? fa : fb);
        double r = v[i] / scale;
        sum += r * r;
    }
    return sqrt(sum / in->n);
}

static int all_finite(const double *v, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* Starting step size (Hairer, Norsett, Wanner I, II.4), limited to the span. */
static double initial_step(fmuIntegrator *in, const fmuModel *m, const void *work, double t,
                           const double *y, const int *modes, double span) {
    double *f0 = in->k[0], *f1 = in->k[1], *y1 = in->y_stage, *diff = in->y_event;
    double d0 = scaled_norm(in, y, y, y), d1 = scaled_norm(in, f0, y, y), d2, h, h1;
    int i;
    h = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h = fmin(h, span);
    for (i = 0; i < in->n; i++) y1[i] = y[i] + h * f0[i];
    m->rhs(work, t + h, y1, modes, f1);
    in->n_rhs++;
    for (i = 0; i < in->n; i++) diff[i] = f1[i] - f0[i];
    d2 = scaled_norm(in, diff, y, y) / h;
    if (!isfinite(d2)) return fmin(h * 1e-3, span);
    h1 = fmax(d1, d2) <= 1e-15 ? fmax(1e-6, h * 1e-3) : pow(0.01 / fmax(d1, d2), 0.2);
    return fmin(fmin(100.0 * h, h1), span);
}

/* The six stages after k1, the 5th-order solution y_new and k7 = f(t_new, y_new). The stages
 * form only the n_coupled leading states rhs reads; the quadratures after them get y_new from
 * the same weights (their stage values would be unread). */
static void dopri_step(fmuIntegrator *in, const fmuModel *m, const void *work, double t,
                       const double *y, const int *modes, double h, double t_new) {
    double **k = in->k, *ys = in->y_stage;
    int i, n = in->n_coupled;
    for (i = 0; i < n; i++) ys[i] = y[i] + h * A21 * k[0][i];
    m->rhs(work, t + C2 * h, ys, modes, k[1]);
    for (i = 0; i < n; i++) ys[i] = y[i] + h * (A31 * k[0][i] + A32 * k[1][i]);
    m->rhs(work, t + C3 * h, ys, modes, k[2]);
    for (i = 0; i < n; i++) ys[i] = y[i] + h * (A41 * k[0][i] + A42 * k[1][i] + A43 * k[2][i]);
    m->rhs(work, t + C4 * h, ys, modes, k[3]);
    for (i = 0; i < n; i++)
        ys[i] = y[i] + h * (A51 * k[0][i] + A52 * k[1][i] + A53 * k[2][i] + A54 * k[3][i]);
    m->rhs(work, t + C5 * h, ys, modes, k[4]);
    for (i = 0; i < n; i++)
        ys[i] = y[i] + h * (A61 * k[0][i] + A62 * k[1][i] + A63 * k[2][i] + A64 * k[3][i] +
                            A65 * k[4][i]);
    m->rhs(work, t + h, ys, modes, k[5]);
    for (i = 0; i < in->n; i++)
        in->y_new[i] = y[i] + h * (A71 * k[0][i] + A73 * k[2][i] + A74 * k[3][i] +
                                   A75 * k[4][i] + A76 * k[5][i]);
    m->rhs(work, t_new, in->y_new, modes, k[6]);
    in->n_rhs += 6;
}

static double error_norm(fmuIntegrator *in, const double *y, double h) {
    double **k = in->k, *e = in->y_stage;
    int i;
    for (i = 0; i < in->n; i++)
        e[i] = h * (E1 * k[0][i] + E3 * k[2][i] + E4 * k[3][i] + E5 * k[4][i] + E6 * k[5][i] +
                    E7 * k[6][i]);
    return scaled_norm(in, e, y, in->y_new);
}

static void dense_coefficients(fmuIntegrator *in, const double *y, double h) {
    double **k = in->k, **r = in->dense;
    int i;
    for (i = 0; i < in->n; i++) {
        r[0][i] = in->y_new[i] - y[i];
        r[1][i] = h * k[0][i] - r[0][i];
        r[2][i] = r[0][i] - h * k[6][i] - r[1][i];
        r[3][i] = h * (D1 * k[0][i] + D3 * k[2][i] + D4 * k[3][i] + D5 * k[4][i] +
                       D6 * k[5][i] + D7 * k[6][i]);
    }
}

/* The dense output at theta into out[0..n-1] (n: in->n, or n_coupled where only the
 * switching functions read it). */
static void dense_eval(const fmuIntegrator *in, const double *y, double theta, double *out,
                       int n) {
    double *const *r = in->dense;
    double t1 = 1.0 - theta;
    int i;
    if (theta >= 1.0) {
        memcpy(out, in->y_new, (size_t)n * sizeof(double));
        return;
    }
    for (i = 0; i < n; i++)
        out[i] = y[i] + theta * (r[0][i] + t1 * (r[1][i] + theta * (r[2][i] + t1 * r[3][i])));
}

/* Switching function `index` on the dense output at fraction theta of the step. */
static double g_at(fmuIntegrator *in, const fmuModel *m, const void *work, double t, double h,
                   double t_new, const double *y, const int *modes, int index, double theta) {
    dense_eval(in, y, theta, in->y_event, in->n_coupled);
    m->switches(work, theta >= 1.0 ? t_new : t + theta * h, in->y_event, modes, in->g_event);
    in->n_switch_evaluations++;
    return in->g_event[index];
}

/* Smallest theta in (0, 1] at which switching function `index` has left its expected sign
 * (sign * g <= 0), by the Illinois variant of regula falsi with bisection safeguards. */
static double locate(fmuIntegrator *in, const fmuModel *m, const void *work, double t, double h,
                     double t_new, const double *y, const int *modes, int index) {
    int sign = in->signs[index], side = 0, it;
    double a = 0.0, b = 1.0, fa, fb, tol;
    fa = sign * g_at(in, m, work, t, h, t_new, y, modes, index, 0.0);
    /* right after a restart the function is zero up to round-off: give it its expected sign */
    if (!(fa > 0.0)) fa = DBL_MIN;
    fb = sign * in->g[index];
    tol = 2.0 * DBL_EPSILON * fmax(fabs(t), fabs(t_new)) / h;
    if (tol < 4.0 * DBL_EPSILON) tol = 4.0 * DBL_EPSILON;
    for (it = 0; it < MAX_ROOT_ITERATIONS && b - a > tol; it++) {
        double c, fc;
        if (it % 4 == 3 || !(fa - fb > 0.0)) {
            c = 0.5 * (a + b);
        } else {
            c = (fa * b - fb * a) / (fa - fb);
            if (!(c > a && c < b)) c = 0.5 * (a + b);
        }
        fc = sign * g_at(in, m, work, t, h, t_new, y, modes, index, c);
        if (fc > 0.0) {
            a = c;
            fa = fc;
            if (side == -1) fb *= 0.5;
            side = -1;
        } else {
            b = c;
            fb = fc;
            if (fc == 0.0) break;
            if (side == +1) fa *= 0.5;
            side = +1;
        }
    }
    return b;
}

int fmu_integrate(fmuIntegrator *in, const fmuModel *m, const void *work, double *t,
                  double *y, int *modes, double t_end, fmuEventHook hook, void *env,
                  char *msg, size_t n_msg) {
    const int n = in->n, ns = in->n_switches;
    int zero_advance = 0, rejected_before = 0, i;
    const long evaluations0 = in->n_rhs + in->n_switch_evaluations;
    const long weight = m->evaluation_weight ? m->evaluation_weight(work) : 1;
    const long budget = MAX_EVALUATIONS_PER_CALL / (weight > 1 ? weight : 1);
    if (!(t_end > *t)) return 0;
    in->n_coupled = m->coupled_states ? m->coupled_states(work) : n;
    if (in->n_coupled < 0 || in->n_coupled > n) in->n_coupled = n;
    m->absolute_tolerances(work, in->rtol, in->atol);
    m->rhs(work, *t, y, modes, in->k[0]);
    in->n_rhs++;
    if (!all_finite(in->k[0], n) || !all_finite(y, n)) {
        snprintf(msg, n_msg, "non-finite state or derivative at t = %.17g",
                 in->t_origin + *t);
        return 1;
    }
    m->expected_signs(modes, in->signs);
    if (!(in->h > 0.0) || !isfinite(in->h)) {
        in->h = initial_step(in, m, work, *t, y, modes, t_end - *t);
    }
    while (*t < t_end) {
        const double t0 = *t, remaining = t_end - t0;
        if (in->n_rhs + in->n_switch_evaluations - evaluations0 > budget) {
            snprintf(msg, n_msg, "more than %ld model evaluations in one step, stopped at t = "
                     "%.17g before %.17g (step size %.3g): make shorter communication steps",
                     budget, in->t_origin + *t, in->t_origin + t_end, in->h);
            return 1;
        }
        double h = in->h, t_new, err, fac, h_proposed;
        int last = 0, hit = -1;
        if (t0 + 1.01 * h >= t_end) {
            h = remaining;
            last = 1;
            if (remaining <= 64.0 * DBL_EPSILON * fmax(fabs(t0), fabs(t_end))) {
                *t = t_end; /* a few ulps short of the end: nothing left to integrate */
                break;
            }
        }
        if (!(h > 16.0 * DBL_EPSILON * fabs(t0)) || !(h > 0.0)) {
            snprintf(msg, n_msg, "step size %.3g too small at t = %.17g (rtol = %g)", h,
                     in->t_origin + t0,
                     in->rtol);
            return 1;
        }
        t_new = last ? t_end : t0 + h;
        dopri_step(in, m, work, t0, y, modes, h, t_new);
        err = error_norm(in, y, h);
        if (!(err <= 1.0)) {
            fac = isfinite(err) ? fmax(FAC_MIN, SAFETY * pow(err, -0.2)) : FAC_MIN;
            in->h = h * fmin(fac, 1.0);
            in->n_rejected++;
            rejected_before = 1;
            continue;
        }
        in->n_steps++;
        fac = err == 0.0 ? FAC_MAX : fmin(FAC_MAX, fmax(FAC_MIN, SAFETY * pow(err, -0.2)));
        if (rejected_before) fac = fmin(fac, 1.0);
        rejected_before = 0;
        h_proposed = h * fac;
        /* a step cut short at a communication point says little about the step size */
        in->h = last ? fmax(in->h, h_proposed) : h_proposed;

        if (ns > 0) {
            m->switches(work, t_new, in->y_new, modes, in->g);
            in->n_switch_evaluations++;
        }
        {
            double theta_hit = 2.0;
            for (i = 0; i < ns; i++) {
                if (in->signs[i] * in->g[i] <= 0.0) {
                    double theta;
                    if (hit < 0) dense_coefficients(in, y, h);
                    theta = locate(in, m, work, t0, h, t_new, y, modes, i);
                    if (hit < 0 || theta < theta_hit) {
                        theta_hit = theta;
                        hit = i;
                    }
                }
            }
            if (hit < 0) {
                memcpy(y, in->y_new, (size_t)n * sizeof(double));
                memcpy(in->k[0], in->k[6], (size_t)n * sizeof(double)); /* FSAL */
                *t = t_new;
                zero_advance = 0;
            } else {
                int direction = -in->signs[hit];
                dense_eval(in, y, theta_hit, in->y_event, n);
                memcpy(y, in->y_event, (size_t)n * sizeof(double));
                *t = theta_hit >= 1.0 ? t_new : t0 + theta_hit * h;
                if (*t > t_end) *t = t_end;
                if (*t <= t0) {
                    if (++zero_advance > MAX_ZERO_ADVANCE_EVENTS) {
                        snprintf(msg, n_msg, "%d mode switches without advancing at t = %.17g"
                                 " (chattering of switching function %d)",
                                 MAX_ZERO_ADVANCE_EVENTS, in->t_origin + t0, hit);
                        return 1;
                    }
                } else {
                    zero_advance = 0;
                }
                m->next_modes(work, *t, y, modes, hit, direction);
                in->n_events++;
                if (hook) hook(env, *t, hit, direction, modes);
                m->expected_signs(modes, in->signs);
                m->rhs(work, *t, y, modes, in->k[0]);
                in->n_rhs++;
                if (!all_finite(in->k[0], n)) {
                    snprintf(msg, n_msg, "non-finite derivative after a mode switch at t = %.17g",
                             in->t_origin + *t);
                    return 1;
                }
            }
        }
        if (m->check_bounds && m->check_bounds(work, *t, y, msg, n_msg)) return 1;
    }
    return 0;
}
