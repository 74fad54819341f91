/* Adaptive Dormand-Prince 5(4) with error control, dense output of order 4 and location of
 * the zeros of a model's switching functions on the dense output; or, chosen per call
 * (fmuIntegrator.method), Dormand-Prince 8(5,3) with its dense output of order 7 and the same
 * location.
 *
 * Coefficients: J. R. Dormand, P. J. Prince, "A family of embedded Runge-Kutta formulae",
 * J. Comp. Appl. Math. 6 (1980); continuous extension as in E. Hairer, S. P. Norsett,
 * G. Wanner, "Solving Ordinary Differential Equations I", 2nd ed., section II.6; DOP853's
 * (section II.10) in rk_dop853.h. */
#include "fmu_integrator.h"
#include "rk_dop853.h"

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
/* DOP853's step-size control: h 0.9 err^(-1/8), not below h/3 (Hairer's code) and, unlike
 * his 6, not above 1.2 h (5 h after a step with err < 1e-4, see fmu_integrate). At the benchmark's rtol 1e-8 its step (~2e-4 s) resolves the mesh
 * stiffness' highest harmonics (~1e4 rad/s) with only ~2 steps a period, where the error
 * estimate jumps from step to step with the mesh phase (0.06 .. 6 at the same h): a large
 * growth is a bet on a lucky phase that loses a quarter of the time (docs/model.md §5). */
#define FAC_MIN_853 (1.0 / 3.0)
#define FAC_MAX_853 1.2
/* A crossing seen at a DOP853 stage but not at the step's end (a switch and its return inside
 * one step): the step is retried to end near that stage, unless it is already this many
 * time resolutions short (then it is taken as its ends say). */
#define STAGE_CUT_RESOLUTIONS 1000.0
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

int fmu_integrator_method(int choice, double rtol) {
    if (choice == FMU_RK_DOPRI5 || choice == FMU_RK_DOP853) return choice;
    return rtol < 1e-7 ? FMU_RK_DOP853 : FMU_RK_DOPRI5;
}

int fmu_integrator_init(fmuIntegrator *in, int n, int n_modes, int n_switches) {
    int i, ok = 1;
    memset(in, 0, sizeof(*in));
    in->n = n;
    in->n_modes = n_modes;
    in->n_switches = n_switches;
    in->atol = alloc_doubles(n);
    ok = ok && in->atol;
    for (i = 0; i < 16; i++) {
        in->k[i] = alloc_doubles(n);
        ok = ok && in->k[i];
    }
    for (i = 0; i < 7; i++) {
        in->dense[i] = alloc_doubles(n);
        ok = ok && in->dense[i];
    }
    in->y_new = alloc_doubles(n);
    in->y_stage = alloc_doubles(n);
    in->y_event = alloc_doubles(n);
    in->g = alloc_doubles(n_switches);
    in->g_event = alloc_doubles(n_switches);
    in->g_first = alloc_doubles(n_switches);
    in->signs = (int *)calloc((size_t)(n_switches > 0 ? n_switches : 1), sizeof(int));
    in->modes_scratch = (int *)calloc((size_t)(n_modes > 0 ? n_modes : 1), sizeof(int));
    ok = ok && in->y_new && in->y_stage && in->y_event && in->g && in->g_event && in->g_first &&
         in->signs &&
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
    for (i = 0; i < 16; i++) free(in->k[i]);
    for (i = 0; i < 7; i++) free(in->dense[i]);
    free(in->y_new);
    free(in->y_stage);
    free(in->y_event);
    free(in->g);
    free(in->g_event);
    free(in->g_first);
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
    h1 = fmax(d1, d2) <= 1e-15 ? fmax(1e-6, h * 1e-3)
                               : pow(0.01 / fmax(d1, d2),
                                     in->method == FMU_RK_DOP853 ? 0.125 : 0.2);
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

/* ---- DOP853 (rk_dop853.h): stages K(0) .. K(11), K(12) = f(t_new, y_new) (FSAL), the dense
 * output's K(13) .. K(15) only when a step is interpolated. ---- */

/* Stage i: y_stage = y + h sum_j a_ij k_j over the coupled states (the sum written out over
 * the tableau's non-zero a_ij: constants the compiler folds, no loop over zeros), then
 * k_i = f(t + c_i h, y_stage); where `probe` (and the model has switching functions) also the
 * switching functions there (see dop853_step). */
#define A_(i, j) (DOP853_A[i][j] * k[j][r])
#define DOP853_STAGE(i, probe, sum)                                                           \
    do {                                                                                      \
        for (r = 0; r < n; r++) ys[r] = y[r] + h * (sum);                                     \
        m->rhs(work, t + DOP853_C[i] * h, ys, modes, k[i]);                                   \
        if ((probe) && in->n_switches > 0)                                                    \
            stage_switches(in, m, work, t + DOP853_C[i] * h, modes, DOP853_C[i]);            \
    } while (0)

/* The switching functions at a stage (y_stage): the earliest c at which each had left its
 * expected sign (signs * g <= 0) into g_first. */
static void stage_switches(fmuIntegrator *in, const fmuModel *m, const void *work, double t,
                           const int *modes, double c) {
    int j;
    m->switches(work, t, in->y_stage, modes, in->g_event);
    in->n_switch_evaluations++;
    for (j = 0; j < in->n_switches; j++)
        if (in->signs[j] * in->g_event[j] <= 0.0 && c < in->g_first[j]) in->g_first[j] = c;
}

/* One DOP853 step: stages 1 .. 11, y_new (all states, row 12's weights b_j), k_12. A switch
 * and its return inside one step leave both ends on the same side: the switching functions
 * are also evaluated at stages 5 and 8 (c = 1/3 and 127/195; g_first: the earliest c at which
 * each had left its sign, 2: never), so that they are sampled at most 0.35 h apart, finer
 * than DOPRI5's steps (h_dopri5 ~ h / 2.5 here at rtol 1e-8), which sample them only at
 * their ends. Every stage (as the master's kernel does) would cost ~30 % of the step
 * (docs/model.md §5). */
static void dop853_step(fmuIntegrator *in, const fmuModel *m, const void *work, double t,
                        const double *y, const int *modes, double h, double t_new) {
    double *const *k = in->k, *ys = in->y_stage;
    const int n = in->n_coupled;
    int r;
    for (r = 0; r < in->n_switches; r++) in->g_first[r] = 2.0;
    DOP853_STAGE(1, 0, A_(1, 0));
    DOP853_STAGE(2, 0, A_(2, 0) + A_(2, 1));
    DOP853_STAGE(3, 0, A_(3, 0) + A_(3, 2));
    DOP853_STAGE(4, 0, A_(4, 0) + A_(4, 2) + A_(4, 3));
    DOP853_STAGE(5, 1, A_(5, 0) + A_(5, 3) + A_(5, 4));
    DOP853_STAGE(6, 0, A_(6, 0) + A_(6, 3) + A_(6, 4) + A_(6, 5));
    DOP853_STAGE(7, 0, A_(7, 0) + A_(7, 3) + A_(7, 4) + A_(7, 5) + A_(7, 6));
    DOP853_STAGE(8, 1, A_(8, 0) + A_(8, 3) + A_(8, 4) + A_(8, 5) + A_(8, 6) + A_(8, 7));
    DOP853_STAGE(9, 0, A_(9, 0) + A_(9, 3) + A_(9, 4) + A_(9, 5) + A_(9, 6) + A_(9, 7) +
                        A_(9, 8));
    DOP853_STAGE(10, 0, A_(10, 0) + A_(10, 3) + A_(10, 4) + A_(10, 5) + A_(10, 6) + A_(10, 7) +
                         A_(10, 8) + A_(10, 9));
    DOP853_STAGE(11, 0, A_(11, 0) + A_(11, 3) + A_(11, 4) + A_(11, 5) + A_(11, 6) + A_(11, 7) +
                         A_(11, 8) + A_(11, 9) + A_(11, 10));
    for (r = 0; r < in->n; r++)
        in->y_new[r] = y[r] + h * (A_(12, 0) + A_(12, 5) + A_(12, 6) + A_(12, 7) + A_(12, 8) +
                                   A_(12, 9) + A_(12, 10) + A_(12, 11));
    m->rhs(work, t_new, in->y_new, modes, k[12]);
    in->n_rhs += 12;
}

/* Hairer's error norm of DOP853: err5^2 / sqrt(err5^2 + 0.01 err3^2) of the embedded fifth-
 * and third-order estimates (RMS, scaled as scaled_norm), of order 8 in h. */
#define E5_(j) (DOP853_E5[j] * k[j][r])
static double dop853_error(const fmuIntegrator *in, const double *y, double h) {
    double *const *k = in->k;
    double err5 = 0.0, err3 = 0.0, denominator;
    int r;
    for (r = 0; r < in->n; r++) {
        const double fa = fabs(y[r]), fb = fabs(in->y_new[r]);
        const double scale = in->atol[r] + in->rtol * (fa > fb ? fa : fb);
        const double e5 = E5_(0) + E5_(5) + E5_(6) + E5_(7) + E5_(8) + E5_(9) + E5_(10) +
                          E5_(11);
        /* sum_j b_j k_j minus the third-order weights (at k_0, k_8, k_11) */
        const double e3 = A_(12, 0) + A_(12, 5) + A_(12, 6) + A_(12, 7) + A_(12, 8) +
                          A_(12, 9) + A_(12, 10) + A_(12, 11) -
                          (DOP853_BHH[0] * k[0][r] + DOP853_BHH[1] * k[8][r] +
                           DOP853_BHH[2] * k[11][r]);
        err5 += (e5 / scale) * (e5 / scale);
        err3 += (e3 / scale) * (e3 / scale);
    }
    denominator = err5 + 0.01 * err3;
    if (!(denominator > 0.0)) denominator = 1.0;
    return fabs(h) * err5 / sqrt(in->n * denominator);
}

/* The seventh-order dense output's seven coefficient vectors (Hairer's contd8), after the
 * three extra stages 13 .. 15. */
#define D_(q, j) (DOP853_D[q][j] * k[j][r])
#define DENSE_ROW(q)                                                                           \
    (D_(q, 0) + D_(q, 5) + D_(q, 6) + D_(q, 7) + D_(q, 8) + D_(q, 9) + D_(q, 10) + D_(q, 11) + \
     D_(q, 12) + D_(q, 13) + D_(q, 14) + D_(q, 15))
static void dop853_dense_coefficients(fmuIntegrator *in, const fmuModel *m, const void *work,
                                      double t, const double *y, const int *modes, double h) {
    double *const *k = in->k, *const *d = in->dense, *ys = in->y_stage;
    const int n = in->n_coupled;
    int r;
    DOP853_STAGE(13, 0, A_(13, 0) + A_(13, 6) + A_(13, 7) + A_(13, 8) + A_(13, 9) + A_(13, 10) +
                         A_(13, 11) + A_(13, 12));
    DOP853_STAGE(14, 0, A_(14, 0) + A_(14, 5) + A_(14, 6) + A_(14, 7) + A_(14, 10) + A_(14, 11) +
                         A_(14, 12) + A_(14, 13));
    DOP853_STAGE(15, 0, A_(15, 0) + A_(15, 5) + A_(15, 6) + A_(15, 7) + A_(15, 8) + A_(15, 12) +
                         A_(15, 13) + A_(15, 14));
    in->n_rhs += 3;
    for (r = 0; r < in->n; r++) {
        const double dy = in->y_new[r] - y[r], bspl = h * k[0][r] - dy;
        d[0][r] = dy;
        d[1][r] = bspl;
        d[2][r] = dy - h * k[12][r] - bspl;
        d[3][r] = h * DENSE_ROW(0);
        d[4][r] = h * DENSE_ROW(1);
        d[5][r] = h * DENSE_ROW(2);
        d[6][r] = h * DENSE_ROW(3);
    }
}

static void dop853_dense_eval(const fmuIntegrator *in, const double *y, double theta,
                              double *out, int n) {
    double *const *d = in->dense;
    const double u = 1.0 - theta;
    int r;
    if (theta >= 1.0) {
        memcpy(out, in->y_new, (size_t)n * sizeof(double));
        return;
    }
    for (r = 0; r < n; r++) {
        const double inner = d[3][r] + theta * (d[4][r] + u * (d[5][r] + theta * d[6][r]));
        out[r] = y[r] + theta * (d[0][r] + u * (d[1][r] + theta * (d[2][r] + u * inner)));
    }
}

/* The step's dense output at theta, by the method of the step. */
static void dense_at(const fmuIntegrator *in, const double *y, double theta, double *out,
                     int n) {
    if (in->method == FMU_RK_DOP853) dop853_dense_eval(in, y, theta, out, n);
    else dense_eval(in, y, theta, out, n);
}

/* Switching function `index` on the dense output at fraction theta of the step. */
static double g_at(fmuIntegrator *in, const fmuModel *m, const void *work, double t, double h,
                   double t_new, const double *y, const int *modes, int index, double theta) {
    dense_at(in, y, theta, in->y_event, in->n_coupled);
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
    const int dop853 = in->method == FMU_RK_DOP853;
    const double exponent = dop853 ? -0.125 : -0.2;
    const double fac_min = dop853 ? FAC_MIN_853 : FAC_MIN, fac_max = dop853 ? FAC_MAX_853 : FAC_MAX;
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
        if (dop853 && t0 + 1.01 * h < t_end) {
            /* the rest of the interval in equal steps no longer than h, not full steps and a
             * short last one: the same number of steps, each further from the error bound */
            h = remaining / ceil(remaining / h - 0.01);
        }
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
        if (dop853) {
            dop853_step(in, m, work, t0, y, modes, h, t_new);
            err = dop853_error(in, y, h);
        } else {
            dopri_step(in, m, work, t0, y, modes, h, t_new);
            err = error_norm(in, y, h);
        }
        if (!(err <= 1.0)) {
            fac = isfinite(err) ? fmax(fac_min, SAFETY * pow(err, exponent)) : fac_min;
            in->h = h * fmin(fac, 1.0);
            in->n_rejected++;
            rejected_before = 1;
            continue;
        }
        if (ns > 0) {
            m->switches(work, t_new, in->y_new, modes, in->g);
            in->n_switch_evaluations++;
        }
        if (dop853 && ns > 0) { /* a crossing at a stage that the end does not show */
            double cut = 2.0;
            for (i = 0; i < ns; i++)
                if (in->g_first[i] < 1.0 && in->signs[i] * in->g[i] > 0.0 &&
                    in->g_first[i] < cut)
                    cut = in->g_first[i];
            if (cut < 1.0 && h > STAGE_CUT_RESOLUTIONS * 64.0 * DBL_EPSILON *
                                     fmax(fmax(fabs(t0), fabs(t_new)), 1.0)) {
                in->h = h * fmax(cut, 0.05);
                in->n_rejected++;
                rejected_before = 1;
                continue;
            }
        }
        in->n_steps++;
        /* DOP853's bound 1.2 only where the estimate may be erratic (within four decades
         * below 1: it spans two at equal h); a far smaller error is a step kept short by
         * something else (an event, the start), which regrows as DOPRI5's does */
        fac = err == 0.0 ? FAC_MAX
                         : fmin(dop853 && err < 1e-4 ? FAC_MAX : fac_max,
                                fmax(fac_min, SAFETY * pow(err, exponent)));
        if (rejected_before) fac = fmin(fac, 1.0);
        rejected_before = 0;
        h_proposed = h * fac;
        /* a step cut short at a communication point says little about the step size */
        in->h = last ? fmax(in->h, h_proposed) : h_proposed;

        {
            double theta_hit = 2.0;
            for (i = 0; i < ns; i++) {
                if (in->signs[i] * in->g[i] <= 0.0) {
                    double theta;
                    if (hit < 0 && dop853) dop853_dense_coefficients(in, m, work, t0, y, modes, h);
                    else if (hit < 0) dense_coefficients(in, y, h);
                    theta = locate(in, m, work, t0, h, t_new, y, modes, i);
                    if (hit < 0 || theta < theta_hit) {
                        theta_hit = theta;
                        hit = i;
                    }
                }
            }
            if (hit < 0) {
                memcpy(y, in->y_new, (size_t)n * sizeof(double));
                memcpy(in->k[0], in->k[dop853 ? 12 : 6], (size_t)n * sizeof(double)); /* FSAL */
                *t = t_new;
                zero_advance = 0;
            } else {
                int direction = -in->signs[hit];
                dense_at(in, y, theta_hit, in->y_event, n);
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
