/* Step kernel of gearfmu's co-simulation master: the schemes of docs/cosimulation.md
 * ("Co-simulation master") over FMI 2.0 function pointers; see step_kernel.h for the data it
 * is given. */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */

#include "step_kernel.h"

#include <math.h>
#include <string.h>
#include <time.h>

#define GK_EXPORT __attribute__((visibility("default")))

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Start and end of a timed FMI call other than doStep (no clock read unless profiling). */
static double tic(const gk_system *s) { return s->profile > 0 ? now() : 0.0; }

static void toc(gk_system *s, int slot, double began) {
    if (s->profile > 0) s->call_time[slot] += now() - began;
}

static int fail(gk_system *s, int code, int fmu, int status) {
    s->fail_code = code;
    s->fail_fmu = fmu;
    s->fail_status = status;
    return code;
}

static double current_time(const gk_system *s) {
    /* from the step count, so that no round-off accumulates over a run */
    return s->start_time + (double)s->steps * s->step;
}

/* Set the inputs of FMU f: one driven by unknown k takes unknowns[k] (or, with unknowns
 * NULL, the output the unknown stands for), one driven by a feed-through output takes
 * outputs[...] (the connected outputs, current or frozen at the start of the step). */
static int set_inputs(gk_system *s, int f, const double *unknowns, const double *outputs) {
    int first = s->in_start[f], count = s->in_start[f + 1] - first;
    if (count == 0) return GK_OK;
    for (int k = first; k < first + count; k++) {
        int source = s->in_source[k];
        double value = source < 0 ? outputs[-1 - source]
                       : unknowns ? unknowns[source]
                                  : outputs[s->unknown_output[source]];
        /* a connection's unit conversion / ssc:LinearTransformation (NULL: none at all) */
        s->in_values[k] = s->in_factor ? s->in_factor[k] * value + s->in_offset[k] : value;
    }
    double began = tic(s);
    fmi2Status status = s->set_real[f](s->components[f], s->in_vr + first, (size_t)count,
                                       s->in_values + first);
    toc(s, GK_T_SET_REAL, began);
    return status > fmi2Warning ? fail(s, GK_SET_REAL, f, status) : GK_OK;
}

static int read_outputs(gk_system *s, int f) {
    int first = s->out_start[f], count = s->out_start[f + 1] - first;
    if (count == 0) return GK_OK;
    double began = tic(s);
    fmi2Status status = s->get_real[f](s->components[f], s->out_vr + first, (size_t)count,
                                       s->out_values + first);
    toc(s, GK_T_GET_REAL, began);
    return status > fmi2Warning ? fail(s, GK_GET_REAL, f, status) : GK_OK;
}

static int do_step(gk_system *s, int f) {
    double began = s->profile >= 0 ? now() : 0.0;
    fmi2Status status = s->do_step[f](s->components[f], current_time(s), s->step, fmi2True);
    if (s->profile >= 0) s->dostep_time[f] += now() - began;
    if (status > fmi2Warning) return fail(s, GK_DO_STEP, f, status);
    return read_outputs(s, f);
}

static void gather_unknowns(const gk_system *s, double *into) {
    for (int k = 0; k < s->n_unknowns; k++) into[k] = s->out_values[s->unknown_output[k]];
}

/* ---- lockstep -------------------------------------------------------------------------- */
static int jacobi_step(gk_system *s) {
    int n_out = s->out_start[s->n_fmus];
    memcpy(s->frozen, s->out_values, (size_t)n_out * sizeof(double));
    for (int f = 0; f < s->n_fmus; f++) {
        int rc = set_inputs(s, f, NULL, s->frozen);
        if (rc == GK_OK) rc = do_step(s, f);
        if (rc != GK_OK) return rc;
    }
    return GK_OK;
}

static int gauss_seidel_step(gk_system *s) {
    for (int i = 0; i < s->n_fmus; i++) {
        int f = s->order[i];
        int rc = set_inputs(s, f, NULL, s->out_values);
        if (rc == GK_OK) rc = do_step(s, f);
        if (rc != GK_OK) return rc;
    }
    return GK_OK;
}

/* ---- implicit -------------------------------------------------------------------------- */
/* One sweep over the step from the saved states (with rollback) holding every input driven
 * by a state output at the Hermite-corrected mean of the step for the end values `guess`;
 * the end values it produces go to `out`. */
static int interface_pass(gk_system *s, const double *guess, int rollback, double *out) {
    s->passes++;
    for (int k = 0; k < s->n_unknowns; k++) s->mean[k] = 0.5 * (s->previous[k] + guess[k]);
    for (int p = 0; p < s->n_pairs; p++) {
        int i = s->pair_angle[p], j = s->pair_speed[p];
        s->mean[i] += s->hermite * s->step * (s->previous[j] - guess[j]);
    }
    for (int i = 0; i < s->n_fmus; i++) {
        int f = s->order[i];
        if (rollback) {
            double began = tic(s);
            fmi2Status status = s->set_state[f](s->components[f], s->states[f]);
            toc(s, GK_T_SET_STATE, began);
            if (status > fmi2Warning) return fail(s, GK_SET_STATE, f, status);
        }
        int rc = set_inputs(s, f, s->mean, s->out_values);
        if (rc == GK_OK) rc = do_step(s, f);
        if (rc != GK_OK) return rc;
    }
    gather_unknowns(s, out);
    return GK_OK;
}

/* LU factorisation with partial pivoting of the n x n row-major matrix a, in place;
 * returns 0 if a pivot is zero or not finite (singular). */
static int lu_factor(double *a, int *pivots, int n) {
    for (int c = 0; c < n; c++) {
        int p = c;
        for (int r = c + 1; r < n; r++)
            if (fabs(a[r * n + c]) > fabs(a[p * n + c])) p = r;
        pivots[c] = p;
        if (!(isfinite(a[p * n + c]) && a[p * n + c] != 0.0)) return 0;
        if (p != c)
            for (int k = 0; k < n; k++) {
                double t = a[c * n + k];
                a[c * n + k] = a[p * n + k];
                a[p * n + k] = t;
            }
        for (int r = c + 1; r < n; r++) {
            double factor = a[r * n + c] /= a[c * n + c];
            for (int k = c + 1; k < n; k++) a[r * n + k] -= factor * a[c * n + k];
        }
    }
    return 1;
}

static void lu_solve(const double *lu, const int *pivots, int n, double *b) {
    for (int c = 0; c < n; c++) {
        double t = b[c];
        b[c] = b[pivots[c]];
        b[pivots[c]] = t;
    }
    for (int r = 1; r < n; r++)
        for (int k = 0; k < r; k++) b[r] -= lu[r * n + k] * b[k];
    for (int r = n - 1; r >= 0; r--) {
        for (int k = r + 1; k < n; k++) b[r] -= lu[r * n + k] * b[k];
        b[r] /= lu[r * n + r];
    }
}

/* d(G(g) - g)/dg by forward differences, one rolled-back pass per unknown, factorised. */
static int refresh_jacobian(gk_system *s, int *singular) {
    int n = s->n_unknowns;
    s->jacobians++;
    for (int j = 0; j < n; j++) {
        double scale = fabs(s->guess[j] - s->previous[j]) + 1e-6 * fabs(s->guess[j]) + 1e-9;
        double delta = 1e-4 * scale;
        memcpy(s->probe, s->guess, (size_t)n * sizeof(double));
        s->probe[j] += delta;
        int rc = interface_pass(s, s->probe, 1, s->column);
        if (rc != GK_OK) return rc;
        for (int i = 0; i < n; i++)
            s->lu[i * n + j] = (i == j ? -1.0 : 0.0) + (s->column[i] - s->produced[i]) / delta;
    }
    s->have_jacobian = lu_factor(s->lu, s->pivots, n);
    *singular = !s->have_jacobian;
    return GK_OK;
}

static int implicit_step(gk_system *s) {
    int n = s->n_unknowns;
    for (int f = 0; f < s->n_fmus; f++) {
        double began = tic(s);
        fmi2Status status = s->get_state[f](s->components[f], &s->states[f]);
        toc(s, GK_T_GET_STATE, began);
        if (status > fmi2Warning) return fail(s, GK_GET_STATE, f, status);
    }
    if (n == 0) return interface_pass(s, s->guess, 0, s->produced);
    for (int k = 0; k < n; k++) s->guess[k] = 2.0 * s->previous[k] - s->older[k];
    int rollback = 0;
    for (int iteration = 0; iteration < s->max_iterations; iteration++) {
        int rc = interface_pass(s, s->guess, rollback, s->produced);
        if (rc != GK_OK) return rc;
        rollback = 1;
        int finite = 1, converged = 1;
        for (int k = 0; k < n; k++) {
            s->residual[k] = s->produced[k] - s->guess[k];
            s->tolerance[k] = s->rtol * fabs(s->produced[k] - s->previous[k])
                              + s->atol_rel * (1.0 + fabs(s->produced[k]));
            finite &= isfinite(s->residual[k]) != 0;
            converged &= fabs(s->residual[k]) <= s->tolerance[k];
        }
        if (!finite) break;
        if (converged) {
            memcpy(s->older, s->previous, (size_t)n * sizeof(double));
            memcpy(s->previous, s->produced, (size_t)n * sizeof(double));
            /* a feed-through output was the mean over the step; report it at the end of
             * the step (its inputs are set again before the next step's doStep) */
            for (int i = 0; i < s->n_feedthrough_fmus; i++) {
                int f = s->feedthrough_fmus[i];
                rc = set_inputs(s, f, s->produced, s->out_values);
                if (rc == GK_OK) rc = read_outputs(s, f);
                if (rc != GK_OK) return rc;
            }
            return GK_OK;
        }
        if (!s->have_jacobian || iteration >= 2) {
            int singular = 0;
            rc = refresh_jacobian(s, &singular);
            if (rc != GK_OK) return rc;
            if (singular) break;
        }
        memcpy(s->column, s->residual, (size_t)n * sizeof(double));
        lu_solve(s->lu, s->pivots, n, s->column);
        for (int k = 0; k < n; k++) s->guess[k] -= s->column[k];
    }
    /* the unknown furthest beyond its tolerance (NaN ratios skipped unless all are NaN) */
    int worst = 0;
    double worst_ratio = NAN;
    for (int k = 0; k < n; k++) {
        double t = s->tolerance[k];
        double ratio = fabs(s->residual[k]) / (isnan(t) || t > 1e-300 ? t : 1e-300);
        if (!isnan(ratio) && (isnan(worst_ratio) || ratio > worst_ratio)) {
            worst_ratio = ratio;
            worst = k;
        }
    }
    s->fail_index = worst;
    s->fail_value = s->residual[worst];
    return fail(s, GK_NOT_CONVERGED, -1, 0);
}

/* ---- the loop -------------------------------------------------------------------------- */
static int check_runaway(gk_system *s) {
    for (int f = 0; f < s->n_fmus; f++)
        for (int k = s->out_start[f]; k < s->out_start[f + 1]; k++) {
            double v = s->out_values[k];
            if (!isfinite(v) || fabs(v) > s->runaway) {
                s->fail_index = k;
                s->fail_value = v;
                return fail(s, GK_RUNAWAY, f, 0);
            }
        }
    return GK_OK;
}

static int record(gk_system *s, double *row) {
    double began = tic(s);
    int rc = GK_OK;
    *row++ = current_time(s);
    for (int f = 0; f < s->n_fmus; f++) {
        int first = s->rec_real_start[f], count = s->rec_real_start[f + 1] - first;
        if (count > 0) {
            fmi2Status status = s->get_real[f](s->components[f], s->rec_real_vr + first,
                                               (size_t)count, row);
            if (status > fmi2Warning) {
                rc = fail(s, GK_GET_REAL, f, status);
                break;
            }
            row += count;
        }
        first = s->rec_int_start[f];
        count = s->rec_int_start[f + 1] - first;
        if (count > 0) {
            fmi2Status status = s->get_integer[f](s->components[f], s->rec_int_vr + first,
                                                  (size_t)count, s->rec_int_buffer);
            if (status > fmi2Warning) {
                rc = fail(s, GK_GET_INTEGER, f, status);
                break;
            }
            for (int k = 0; k < count; k++) *row++ = (double)s->rec_int_buffer[k];
        }
    }
    toc(s, GK_T_RECORD, began);
    return rc;
}

GK_EXPORT int gk_advance(gk_system *s, long long steps, double *rows) {
    s->fail_code = GK_OK;
    s->fail_fmu = s->fail_index = -1;
    s->fail_status = 0;
    s->fail_value = 0.0;
    for (long long done = 0; done < steps; done++) {
        int rc = s->scheme == GK_JACOBI         ? jacobi_step(s)
                 : s->scheme == GK_GAUSS_SEIDEL ? gauss_seidel_step(s)
                                                : implicit_step(s);
        if (rc != GK_OK) return rc;
        s->steps++;
        rc = check_runaway(s);
        if (rc == GK_OK && rows) rc = record(s, rows + done * s->row_length);
        if (rc != GK_OK) return rc;
    }
    return GK_OK;
}

GK_EXPORT size_t gk_system_size(void) { return sizeof(gk_system); }

/* The mean cost of one clock read [s] over n back-to-back reads: a timed interval holds about
 * one read, which a measurement of doStep time subtracts (the benchmark). */
GK_EXPORT double gk_clock_cost(long long n) {
    double first = now(), last = first;
    for (long long k = 1; k < n; k++) last = now();
    return n > 1 ? (last - first) / (double)(n - 1) : 0.0;
}
