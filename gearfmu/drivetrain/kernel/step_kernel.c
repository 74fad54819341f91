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
static inline double tic(const gk_system *s) { return s->profile > 0 ? now() : 0.0; }

static inline void toc(gk_system *s, int slot, double began) {
    if (s->profile > 0) s->call_time[slot] += now() - began;
}

static int fail(gk_system *s, int code, int fmu, int status) {
    s->fail_code = code;
    s->fail_fmu = fmu;
    s->fail_status = status;
    return code;
}

static inline double current_time(const gk_system *s) {
    /* from the step count, so that no round-off accumulates over a run */
    return s->start_time + (double)s->steps * s->step;
}

/* The inputs of FMU f into `into` (indexed like in_values): one driven by unknown k takes
 * unknowns[k] (or, with unknowns NULL, the output the unknown stands for), one driven by a
 * feed-through output takes outputs[...] (the connected outputs, current or frozen at the
 * start of the step). */
static inline void fill_inputs_into(gk_system *s, int f, const double *unknowns,
                                    const double *outputs, double *restrict into) {
    /* the tables in locals: a store into `into` could otherwise be a store into *s */
    const int first = s->in_start[f], end = s->in_start[f + 1];
    const int *restrict in_source = s->in_source, *restrict unknown_output = s->unknown_output;
    const double *restrict factor = s->in_factor, *restrict offset = s->in_offset;
    for (int k = first; k < end; k++) {
        int source = in_source[k];
        into[k] = source < 0 ? outputs[-1 - source]
                  : unknowns ? unknowns[source]
                             : outputs[unknown_output[source]];
    }
    /* a connection's unit conversion / ssc:LinearTransformation (NULL: none at all) */
    if (factor)
        for (int k = first; k < end; k++) into[k] = factor[k] * into[k] + offset[k];
}

static inline void fill_inputs(gk_system *s, int f, const double *unknowns, const double *outputs) {
    fill_inputs_into(s, f, unknowns, outputs, s->in_values);
}

static inline int set_inputs(gk_system *s, int f, const double *unknowns, const double *outputs) {
    int first = s->in_start[f], count = s->in_start[f + 1] - first;
    if (count == 0) return GK_OK;
    fill_inputs(s, f, unknowns, outputs);
    double began = tic(s);
    fmi2Status status = s->set_real[f](s->components[f], s->in_vr + first, (size_t)count,
                                       s->in_values + first);
    toc(s, GK_T_SET_REAL, began);
    return status > fmi2Warning ? fail(s, GK_SET_REAL, f, status) : GK_OK;
}

/* FMU f's connected outputs into `into` (indexed like out_values). */
static inline int read_outputs_into(gk_system *s, int f, double *into) {
    int first = s->out_start[f], count = s->out_start[f + 1] - first;
    if (count == 0) return GK_OK;
    double began = tic(s);
    fmi2Status status = s->get_real[f](s->components[f], s->out_vr + first, (size_t)count,
                                       into + first);
    toc(s, GK_T_GET_REAL, began);
    return status > fmi2Warning ? fail(s, GK_GET_REAL, f, status) : GK_OK;
}

static inline int read_outputs(gk_system *s, int f) { return read_outputs_into(s, f, s->out_values); }

/* Whether FMU f takes its inputs as lines over the step (step_kernel.h). */
static inline int interpolates(const gk_system *s, int f) {
    return s->set_input_derivatives != NULL && s->set_input_derivatives[f] != NULL;
}

static inline int do_step(gk_system *s, int f) {
    double began = s->profile >= 0 ? now() : 0.0;
    fmi2Status status = s->do_step[f](s->components[f], current_time(s), s->step, fmi2True);
    if (s->profile >= 0) s->dostep_time[f] += now() - began;
    if (status > fmi2Warning) return fail(s, GK_DO_STEP, f, status);
    return read_outputs(s, f);
}

/* FMU f is evaluated without a step within the implicit scheme's iteration (step_kernel.h) */
static inline int algebraic(const gk_system *s, int f) {
    return s->algebraic_fmu != NULL && s->algebraic_fmu[f];
}

/* FMU f's connected outputs are affine in its inputs with fixed factors (step_kernel.h,
 * linear_fmu): its outputs at the end values follow from those at the means. */
static inline int linear(const gk_system *s, int f) {
    return s->linear_fmu != NULL && s->linear_fmu[f];
}

/* The FMU owning connected output o. */
static inline int owner_of(const gk_system *s, int o) {
    int f = 0;
    while (s->out_start[f + 1] <= o) f++;
    return f;
}

/* Whether input k gets a slope (step_kernel.h, set_input_derivatives): driven by an unknown
 * that is not a loop's iterate, or by an algebraic FMU's output; the one rule of set_slopes
 * and of the slopes' chain in the Jacobian (slope_chain). */
static inline int slope_source(const gk_system *s, int k) {
    int source = s->in_source[k];
    return source >= 0 ? !s->unknown_direct[source] : algebraic(s, owner_of(s, -1 - source));
}

/* FMU f's inputs as lines over the step for the end values `guess` (step_kernel.h): the held
 * values (in_values, from fill_inputs) moved to the lines' starts, set with the slopes. */
static inline int set_slopes(gk_system *s, int f, const double *guess) {
    int first = s->in_start[f], count = s->in_start[f + 1] - first;
    if (count == 0) return GK_OK;
    for (int k = first; k < first + count; k++) {
        int source = s->in_source[k];
        double change = !slope_source(s, k) ? 0.0
                        : source >= 0 ? guess[source] - s->previous[source]
                                      : s->end_out[-1 - source] - s->start_out[-1 - source];
        if (s->in_factor) change *= s->in_factor[k];
        s->in_slope[k] = change / s->step;
        s->in_values[k] -= 0.5 * change;
    }
    double began = tic(s);
    fmi2Status status = s->set_real[f](s->components[f], s->in_vr + first, (size_t)count,
                                       s->in_values + first);
    toc(s, GK_T_SET_REAL, began);
    if (status > fmi2Warning) return fail(s, GK_SET_REAL, f, status);
    status = s->set_input_derivatives[f](s->components[f], s->in_vr + first, (size_t)count,
                                         s->slope_order + first, s->in_slope + first);
    return status > fmi2Warning ? fail(s, GK_SET_DERIVATIVES, f, status) : GK_OK;
}

static inline void gather_unknowns(const gk_system *s, double *restrict into) {
    const int n = s->n_unknowns, *restrict unknown_output = s->unknown_output;
    const double *restrict out_values = s->out_values;
    for (int k = 0; k < n; k++) into[k] = out_values[unknown_output[k]];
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
/* The weight of the held means' curvature term (step_kernel.h): 0 without a history. */
static inline double curved(const gk_system *s) { return s->history >= 1 ? s->curvature : 0.0; }

/* A linear FMU's outputs at the end values (step_kernel.h, linear_fmu) from those just read
 * at the means: end_out = out + gain (inputs at the end values - inputs set), the gains
 * (d outputs / d inputs, laid out like sens) from its directional derivatives, once. */
static inline int linear_end(gk_system *s, int f, const double *guess) {
    int o0 = s->out_start[f], n_out = s->out_start[f + 1] - o0;
    int i0 = s->in_start[f], n_in = s->in_start[f + 1] - i0;
    double *gain = s->gain + s->sens_start[f];
    if (!s->gain_known[f]) {
        const fmi2Real one = 1.0;
        for (int l = 0; l < n_in; l++) {
            fmi2Status status = s->get_linear_directional[f](
                s->components[f], s->out_vr + o0, (size_t)n_out, s->in_vr + i0 + l, 1, &one,
                s->frozen);
            if (status > fmi2Warning) return fail(s, GK_DIRECTIONAL, f, status);
            for (int r = 0; r < n_out; r++) gain[r * n_in + l] = s->frozen[r];
        }
        s->gain_known[f] = 1;
    }
    fill_inputs_into(s, f, guess, s->end_out, s->end_in);
    for (int r = 0; r < n_out; r++) {
        double y = s->out_values[o0 + r];
        for (int l = 0; l < n_in; l++)
            y += gain[r * n_in + l] * (s->end_in[i0 + l] - s->in_values[i0 + l]);
        s->end_out[o0 + r] = y;
    }
    return GK_OK;
}

/* One sweep over the step from the saved states (with rollback) holding every input driven
 * by a state output at the Hermite-corrected mean of the step for the end values `guess`;
 * the end values it produces go to `out`. */
static int interface_pass(gk_system *s, const double *guess, int rollback, double *out) {
    s->passes++;
    const double curvature = curved(s), hermite_step = s->hermite * s->step;
    const int n = s->n_unknowns;
    const double *restrict previous = s->previous, *restrict older = s->older;
    double *restrict mean = s->mean;
    for (int k = 0; k < n; k++)
        mean[k] = 0.5 * (previous[k] + guess[k])
                  - curvature * (guess[k] - 2.0 * previous[k] + older[k]);
    for (int p = 0; p < s->n_pairs; p++) {
        int i = s->pair_angle[p], j = s->pair_speed[p];
        mean[i] = 0.5 * (previous[i] + guess[i]) + hermite_step * (previous[j] - guess[j]);
    }
    for (int k = 0; k < n; k++)
        if (s->unknown_direct[k]) mean[k] = guess[k];
    for (int i = 0; i < s->n_fmus; i++) {
        int f = s->order[i];
        if (algebraic(s, f)) {  /* its outputs at these inputs, no step (step_kernel.h) */
            int rc = GK_OK, sloped = s->set_input_derivatives != NULL;
            if (sloped && !linear(s, f)) {  /* first at the step's end values */
                rc = set_inputs(s, f, guess, s->end_out);
                if (rc == GK_OK) rc = read_outputs_into(s, f, s->end_out);
            }
            if (rc == GK_OK) rc = set_inputs(s, f, s->mean, s->out_values);
            if (rc == GK_OK) rc = read_outputs(s, f);
            if (rc == GK_OK && sloped && linear(s, f)) rc = linear_end(s, f, guess);
            if (rc != GK_OK) return rc;
            continue;
        }
        if (rollback) {
            double began = tic(s);
            fmi2Status status = s->set_state[f](s->components[f], s->states[f]);
            toc(s, GK_T_SET_STATE, began);
            if (status > fmi2Warning) return fail(s, GK_SET_STATE, f, status);
        }
        int rc;
        if (interpolates(s, f)) {
            fill_inputs(s, f, s->mean, s->out_values);
            rc = set_slopes(s, f, guess);
        } else {
            rc = set_inputs(s, f, s->mean, s->out_values);
        }
        if (rc == GK_OK) rc = do_step(s, f);
        if (rc != GK_OK) return rc;
    }
    gather_unknowns(s, out);
    return GK_OK;
}

/* LU factorisation with partial pivoting of the n x n row-major matrix a, in place (whole
 * rows swapped); returns 0 if a pivot is zero or not finite (singular). Also the strong
 * coupling's Newton solver (strong_kernel.c). */
int gk_lu_factor(double *a, int *pivots, int n) {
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
        const double *restrict pivot_row = a + c * n;
        for (int r = c + 1; r < n; r++) {
            double *restrict row = a + r * n;  /* another row than pivot_row: no alias */
            double factor = row[c] /= pivot_row[c];
            for (int k = c + 1; k < n; k++) row[k] -= factor * pivot_row[k];
        }
    }
    return 1;
}

/* Solve a x = b with gk_lu_factor's factors: every row swap first, then the triangles. */
void gk_lu_solve(const double *lu, const int *pivots, int n, double *b) {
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

/* S_f of FMU f (step_kernel.h): its directional derivative, or differences of one
 * rolled-back doStep per input, from the inputs and outputs of the last pass. */
static int step_sensitivity(gk_system *s, int f) {
    int o0 = s->out_start[f], n_out = s->out_start[f + 1] - o0;
    int i0 = s->in_start[f], n_in = s->in_start[f + 1] - i0;
    double *sens = s->sens + s->sens_start[f];
    if (n_out == 0 || n_in == 0) return GK_OK;
    if (s->exact_fmu[f]) {
        const fmi2Real one = 1.0;
        for (int l = 0; l < n_in; l++) {
            s->directional_calls++;
            fmi2Status status = s->get_directional[f](s->components[f], s->out_vr + o0,
                                                      (size_t)n_out, s->in_vr + i0 + l, 1,
                                                      &one, s->frozen);
            if (status > fmi2Warning) return fail(s, GK_DIRECTIONAL, f, status);
            for (int r = 0; r < n_out; r++) sens[r * n_in + l] = s->frozen[r];
        }
        return GK_OK;
    }
    for (int l = 0; l < n_in; l++) {
        double u = s->base_in[i0 + l], delta = 1e-6 * fabs(u) + 1e-9;
        double began;
        fmi2Status status;
        if (!algebraic(s, f)) {  /* an algebraic FMU: its outputs at the inputs, no step */
            began = tic(s);
            status = s->set_state[f](s->components[f], s->states[f]);
            toc(s, GK_T_SET_STATE, began);
            if (status > fmi2Warning) return fail(s, GK_SET_STATE, f, status);
        }
        memcpy(s->in_values + i0, s->base_in + i0, (size_t)n_in * sizeof(double));
        s->in_values[i0 + l] = u + delta;
        delta = s->in_values[i0 + l] - u; /* the step as represented */
        began = tic(s);
        status = s->set_real[f](s->components[f], s->in_vr + i0, (size_t)n_in, s->in_values + i0);
        toc(s, GK_T_SET_REAL, began);
        if (status > fmi2Warning) return fail(s, GK_SET_REAL, f, status);
        if (interpolates(s, f)) {  /* the restored state holds the previous step's slopes */
            status = s->set_input_derivatives[f](s->components[f], s->in_vr + i0, (size_t)n_in,
                                                 s->slope_order + i0, s->in_slope + i0);
            if (status > fmi2Warning) return fail(s, GK_SET_DERIVATIVES, f, status);
        }
        int rc;
        if (algebraic(s, f)) {
            rc = read_outputs(s, f);
        } else {
            s->sensitivity_steps++;
            rc = do_step(s, f);
        }
        if (rc != GK_OK) return rc;
        for (int r = 0; r < n_out; r++)
            sens[r * n_in + l] = (s->out_values[o0 + r] - s->base_out[o0 + r]) / delta;
    }
    if (interpolates(s, f)) {  /* and of each input's slope, its line's start kept */
        double *sens_slope = s->sens_slope + s->sens_start[f];
        double *slope = s->probe_slope;
        for (int l = 0; l < n_in; l++) {
            double began = tic(s);
            fmi2Status status = s->set_state[f](s->components[f], s->states[f]);
            toc(s, GK_T_SET_STATE, began);
            if (status > fmi2Warning) return fail(s, GK_SET_STATE, f, status);
            status = s->set_real[f](s->components[f], s->in_vr + i0, (size_t)n_in,
                                    s->base_in + i0);
            if (status > fmi2Warning) return fail(s, GK_SET_REAL, f, status);
            memcpy(slope, s->in_slope + i0, (size_t)n_in * sizeof(double));
            double v = slope[l], delta = 1e-6 * (fabs(v) + fabs(s->base_in[i0 + l]) / s->step)
                                         + 1e-9;
            slope[l] = v + delta;
            delta = slope[l] - v;
            status = s->set_input_derivatives[f](s->components[f], s->in_vr + i0, (size_t)n_in,
                                                 s->slope_order + i0, slope);
            if (status > fmi2Warning) return fail(s, GK_SET_DERIVATIVES, f, status);
            s->sensitivity_steps++;
            int rc = do_step(s, f);
            if (rc != GK_OK) return rc;
            for (int r = 0; r < n_out; r++)
                sens_slope[r * n_in + l] = (s->out_values[o0 + r] - s->base_out[o0 + r]) / delta;
        }
    }
    /* the pass's values back (the next pass rolls every FMU back and sets its inputs) */
    memcpy(s->in_values + i0, s->base_in + i0, (size_t)n_in * sizeof(double));
    memcpy(s->out_values + o0, s->base_out + o0, (size_t)n_out * sizeof(double));
    return GK_OK;
}

/* With interpolated inputs, the chain of the slopes (set_slopes): d_end_out, the algebraic
 * FMUs' outputs at the end values, chained through them in dependency order (their inputs:
 * g itself, or an upstream algebraic FMU's end outputs); then d_slope of every input. */
static void slope_chain(gk_system *s) {
    int n = s->n_unknowns;
    for (int i = 0; i < s->n_fmus; i++) {
        int f = s->order[i];
        if (!algebraic(s, f)) continue;
        int i0 = s->in_start[f], ni = s->in_start[f + 1] - i0;
        int o0 = s->out_start[f], no = s->out_start[f + 1] - o0;
        for (int k = i0; k < i0 + ni; k++) {
            double *row = s->d_end_in + (size_t)k * n;
            int source = s->in_source[k];
            memset(row, 0, (size_t)n * sizeof(double));
            if (source >= 0) row[source] = 1.0;
            else if (algebraic(s, owner_of(s, -1 - source)))
                memcpy(row, s->d_end_out + (size_t)(-1 - source) * n, (size_t)n * sizeof(double));
            if (s->in_factor)
                for (int j = 0; j < n; j++) row[j] *= s->in_factor[k];
        }
        const double *sens = s->sens + s->sens_start[f];
        for (int r = 0; r < no; r++) {
            double *row = s->d_end_out + (size_t)(o0 + r) * n;
            memset(row, 0, (size_t)n * sizeof(double));
            for (int l = 0; l < ni; l++)
                for (int j = 0; j < n; j++)
                    row[j] += sens[r * ni + l] * s->d_end_in[(size_t)(i0 + l) * n + j];
        }
    }
    for (int k = 0; k < s->in_start[s->n_fmus]; k++) {  /* as set_slopes forms them */
        double *row = s->d_slope + (size_t)k * n;
        int source = s->in_source[k];
        memset(row, 0, (size_t)n * sizeof(double));
        if (!slope_source(s, k)) continue;
        if (source >= 0) {
            row[source] = 1.0 / s->step;
        } else {
            const double *end = s->d_end_out + (size_t)(-1 - source) * n;
            for (int j = 0; j < n; j++) row[j] = end[j] / s->step;
        }
        if (s->in_factor)
            for (int j = 0; j < n; j++) row[j] *= s->in_factor[k];
    }
}

/* d G/dg chained over the connections (jacobian_mode 1): an input driven by unknown k is held
 * at the Hermite-corrected mean of interface_pass, one driven by a feed-through output follows
 * that output; the FMUs in dependency order, each output o of FMU f: d_out[o] = S_f d_in[f]. */
static int chained_jacobian(gk_system *s) {
    int n = s->n_unknowns, n_in = s->in_start[s->n_fmus], n_out = s->out_start[s->n_fmus];
    memcpy(s->base_in, s->in_values, (size_t)n_in * sizeof(double));
    memcpy(s->base_out, s->out_values, (size_t)n_out * sizeof(double));
    for (int f = 0; f < s->n_fmus; f++) {
        int rc = step_sensitivity(s, f);
        if (rc != GK_OK) return rc;
    }
    if (s->set_input_derivatives != NULL) slope_chain(s);
    for (int i = 0; i < s->n_fmus; i++) {
        int f = s->order[i], i0 = s->in_start[f], ni = s->in_start[f + 1] - i0;
        int o0 = s->out_start[f], no = s->out_start[f + 1] - o0;
        for (int k = i0; k < i0 + ni; k++) {
            double *row = s->d_in + (size_t)k * n;
            int source = s->in_source[k];
            if (source < 0) {
                memcpy(row, s->d_out + (size_t)(-1 - source) * n, (size_t)n * sizeof(double));
            } else {
                memset(row, 0, (size_t)n * sizeof(double));
                if (s->unknown_direct[source]) {  /* held as it is (interface_pass) */
                    row[source] = 1.0;
                } else {
                    int angle = 0;
                    for (int p = 0; p < s->n_pairs; p++)
                        if (s->pair_angle[p] == source) {
                            row[s->pair_speed[p]] -= s->hermite * s->step;
                            angle = 1;
                        }
                    row[source] = angle ? 0.5 : 0.5 - curved(s);
                }
            }
            if (s->in_factor)  /* the input is factor * source + offset (set_inputs) */
                for (int j = 0; j < n; j++) row[j] *= s->in_factor[k];
        }
        const double *sens = s->sens + s->sens_start[f];
        const double *sens_slope = interpolates(s, f) ? s->sens_slope + s->sens_start[f] : NULL;
        for (int r = 0; r < no; r++) {
            double *row = s->d_out + (size_t)(o0 + r) * n;
            memset(row, 0, (size_t)n * sizeof(double));
            for (int l = 0; l < ni; l++) {
                double factor = sens[r * ni + l];
                const double *d = s->d_in + (size_t)(i0 + l) * n;
                if (factor != 0.0)
                    for (int j = 0; j < n; j++) row[j] += factor * d[j];
                if (sens_slope == NULL) continue;
                /* the line starts at the mean - slope h/2: y = S mean + (S^ - S h/2) slope */
                double by_slope = sens_slope[r * ni + l] - 0.5 * s->step * factor;
                const double *ds = s->d_slope + (size_t)(i0 + l) * n;
                if (by_slope != 0.0)
                    for (int j = 0; j < n; j++) row[j] += by_slope * ds[j];
            }
        }
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            s->lu[i * n + j] = (i == j ? -1.0 : 0.0) +
                               s->d_out[(size_t)s->unknown_output[i] * n + j];
    return GK_OK;
}

/* With broyden: the inverse of the Jacobian just factorised, into jac (step_kernel.h),
 * column by column from the factors. */
static void invert_jacobian(gk_system *s) {
    int n = s->n_unknowns;
    for (int j = 0; j < n; j++) {
        double *e = s->column;  /* free until the Newton step's solve */
        for (int i = 0; i < n; i++) e[i] = i == j ? 1.0 : 0.0;
        gk_lu_solve(s->lu, s->pivots, n, e);
        for (int i = 0; i < n; i++) s->jac[i * n + j] = e[i];
    }
}

/* d(G(g) - g)/dg, factorised: by forward differences, one rolled-back pass per unknown, or
 * chained from the FMUs' step sensitivities (jacobian_mode). */
static int refresh_jacobian(gk_system *s, int *singular) {
    int n = s->n_unknowns;
    s->jacobians++;
    if (s->jacobian_mode == 1) {
        int rc = chained_jacobian(s);
        if (rc != GK_OK) return rc;
        s->have_jacobian = gk_lu_factor(s->lu, s->pivots, n);
        if (s->have_jacobian && s->broyden) invert_jacobian(s);
        *singular = !s->have_jacobian;
        return GK_OK;
    }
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
    s->have_jacobian = gk_lu_factor(s->lu, s->pivots, n);
    if (s->have_jacobian && s->broyden) invert_jacobian(s);
    *singular = !s->have_jacobian;
    return GK_OK;
}

/* After convergence: each algebraic FMU's one doStep, with the inputs of the converged pass
 * (still set), which must leave its connected outputs as that pass read them. */
static int step_algebraic(gk_system *s) {
    if (s->algebraic_fmu == NULL) return GK_OK;
    for (int f = 0; f < s->n_fmus; f++) {
        if (!s->algebraic_fmu[f]) continue;
        int o0 = s->out_start[f], count = s->out_start[f + 1] - o0;
        memcpy(s->frozen + o0, s->out_values + o0, (size_t)count * sizeof(double));
        int rc = do_step(s, f);
        if (rc != GK_OK) return rc;
        for (int o = o0; o < o0 + count; o++)
            if (memcmp(s->frozen + o, s->out_values + o, sizeof(double)) != 0) {
                s->fail_index = o;
                s->fail_value = s->out_values[o];
                return fail(s, GK_NOT_ALGEBRAIC, f, 0);
            }
    }
    return GK_OK;
}

/* Broyden's update of the kept Jacobian (step_kernel.h, broyden) with the pass just made,
 * J += (dr - J dg) dg^T / (dg^T dg), applied to its inverse H (jac) by Sherman-Morrison:
 * H += (dg - H dr) (dg^T H) / (dg^T H dr), 3 n^2 products instead of a refactorisation
 * (a singular result, a zero denominator, drops it). */
static void broyden_update(gk_system *s) {
    int n = s->n_unknowns;
    /* the changes overwrite last_guess and last_residual (the caller sets them afterwards);
     * workspace: column is free until the Newton step's solve, mean until the next pass */
    double *restrict dg = s->last_guess, *restrict dr = s->last_residual;
    double *restrict h_dr = s->column, *restrict dg_h = s->mean;
    double norm = 0.0, denominator = 0.0;
    for (int k = 0; k < n; k++) {
        dg[k] = s->guess[k] - dg[k];
        dr[k] = s->residual[k] - dr[k];
        norm += dg[k] * dg[k];
        dg_h[k] = 0.0;
    }
    if (!(norm > 0.0 && isfinite(norm))) return;
    /* H dr and dg^T H in one sweep, two rows at a time (each sum still in the order of its
     * index, so the bits are those of one row at a time) */
    double *restrict jac = s->jac;
    int i = 0;
    for (; i + 1 < n; i += 2) {
        const double *restrict r0 = jac + i * n, *restrict r1 = r0 + n;
        const double g0 = dg[i], g1 = dg[i + 1];
        double v0 = 0.0, v1 = 0.0;
        for (int j = 0; j < n; j++) {
            const double d = dr[j];
            v0 += r0[j] * d;
            v1 += r1[j] * d;
            dg_h[j] = (dg_h[j] + g0 * r0[j]) + g1 * r1[j];
        }
        h_dr[i] = v0;
        h_dr[i + 1] = v1;
        denominator += g0 * v0;
        denominator += g1 * v1;
    }
    if (i < n) {
        const double *restrict row = jac + i * n;
        double v = 0.0;
        for (int j = 0; j < n; j++) {
            v += row[j] * dr[j];
            dg_h[j] += dg[i] * row[j];
        }
        h_dr[i] = v;
        denominator += dg[i] * v;
    }
    if (!(denominator != 0.0 && isfinite(denominator))) {
        s->have_jacobian = 0;
        return;
    }
    for (i = 0; i < n; i++) {  /* element by element: pairs of columns, for the vector unit */
        double *restrict row = jac + i * n;
        const double v = (dg[i] - h_dr[i]) / denominator;
        int j = 0;
        for (; j + 1 < n; j += 2) {
            row[j] += v * dg_h[j];
            row[j + 1] += v * dg_h[j + 1];
        }
        if (j < n) row[j] += v * dg_h[j];
    }
}

/* column = H residual (H: jac, the kept inverse), two rows at a time (each sum in the order
 * of its index, as one row at a time). */
static void newton_product(gk_system *s) {
    const int n = s->n_unknowns;
    const double *restrict jac = s->jac, *restrict x = s->residual;
    double *restrict column = s->column;
    int i = 0;
    for (; i + 1 < n; i += 2) {
        const double *restrict r0 = jac + i * n, *restrict r1 = r0 + n;
        double v0 = 0.0, v1 = 0.0;
        for (int j = 0; j < n; j++) {
            v0 += r0[j] * x[j];
            v1 += r1[j] * x[j];
        }
        column[i] = v0;
        column[i + 1] = v1;
    }
    if (i < n) {
        double v = 0.0;
        for (int j = 0; j < n; j++) v += jac[i * n + j] * x[j];
        column[i] = v;
    }
}

/* The convergence test's share of what the step changes (s->rtol) is scaled by
 * min(1, PREDICTOR_GAIN rho), rho = max_k |r0_k| / |g_k - g_n,k| the first pass's residual
 * relative to the step's change: where the extrapolated first guess was already close (small
 * steps of a smooth run, rho ~ h) the iteration goes on until the residual is rtol
 * PREDICTOR_GAIN (1e-2) of the first one, so what it leaves per step shrinks like h^2 and
 * not like h; where rho >= 1/PREDICTOR_GAIN the test is as before. Without it the
 * leftover rtol |dg| per step added up to an error floor that no smaller step removed (the
 * stiff rig with friction: 1e-5 of x from 5e-5 s down, docs/cosimulation.md). */
#define PREDICTOR_GAIN 10.0

static int implicit_step(gk_system *s) {
    int n = s->n_unknowns;
    double share = 1.0;  /* min(1, PREDICTOR_GAIN rho), set by the first pass */
    if (s->set_input_derivatives != NULL)  /* the sources' values at the step's start */
        memcpy(s->start_out, s->out_values, (size_t)s->out_start[s->n_fmus] * sizeof(double));
    for (int f = 0; f < s->n_fmus; f++) {
        if (algebraic(s, f)) continue;  /* never rolled back: nothing to save */
        double began = tic(s);
        fmi2Status status = s->get_state[f](s->components[f], &s->states[f]);
        toc(s, GK_T_GET_STATE, began);
        if (status > fmi2Warning) return fail(s, GK_GET_STATE, f, status);
    }
    if (n == 0) {
        int rc = interface_pass(s, s->guess, 0, s->produced);
        return rc == GK_OK ? step_algebraic(s) : rc;
    }
    for (int k = 0; k < n; k++) s->guess[k] = 2.0 * s->previous[k] - s->older[k];
    int rollback = 0;
    for (int iteration = 0; iteration < s->max_iterations; iteration++) {
        int rc = interface_pass(s, s->guess, rollback, s->produced);
        if (rc != GK_OK) return rc;
        rollback = 1;
        int finite = 1, converged = 1;
        if (iteration == 0) {
            double rho = 0.0;
            for (int k = 0; k < n; k++) {
                double change = fabs(s->produced[k] - s->previous[k]);
                double first = fabs(s->produced[k] - s->guess[k]);
                double q = change > 0.0 ? first / change : (first > 0.0 ? 1.0 : 0.0);
                if (q > rho) rho = q;  /* a NaN is skipped here and fails the test below */
            }
            share = fmin(1.0, PREDICTOR_GAIN * rho);
        }
        {
            const double rtol = s->rtol * share, atol_rel = s->atol_rel;
            const double *restrict produced = s->produced, *restrict guess = s->guess;
            const double *restrict previous = s->previous;
            double *restrict residual = s->residual, *restrict tolerance = s->tolerance;
            for (int k = 0; k < n; k++) {
                const double r = produced[k] - guess[k];
                const double tol = rtol * fabs(produced[k] - previous[k])
                                   + atol_rel * (1.0 + fabs(produced[k]));
                residual[k] = r;
                tolerance[k] = tol;
                finite &= isfinite(r) != 0;
                converged &= fabs(r) <= tol;
            }
        }
        if (!finite) break;
        if (s->broyden) {
            if (iteration > 0 && s->have_jacobian) broyden_update(s);
            memcpy(s->last_guess, s->guess, (size_t)n * sizeof(double));
            memcpy(s->last_residual, s->residual, (size_t)n * sizeof(double));
        }
        if (converged) {
            rc = step_algebraic(s);
            if (rc != GK_OK) return rc;
            memcpy(s->older, s->previous, (size_t)n * sizeof(double));
            memcpy(s->previous, s->produced, (size_t)n * sizeof(double));
            if (s->history < 1) s->history++;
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
        if (s->broyden) {  /* the kept inverse (broyden_update) */
            newton_product(s);
        } else {
            memcpy(s->column, s->residual, (size_t)n * sizeof(double));
            gk_lu_solve(s->lu, s->pivots, n, s->column);
        }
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

/* ---- FMI 3.0 adapter (step_kernel.h) ----------------------------------------------------- */
GK_EXPORT fmi2Status gk3_do_step(fmi2Component c, fmi2Real t, fmi2Real h,
                                 fmi2Boolean no_set_prior) {
    gk_fmi3 *a = (gk_fmi3 *)c;
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 reached = t;
    fmi3Status status = a->do_step(a->instance, t, h, no_set_prior ? fmi3True : fmi3False,
                                   &event, &terminate, &early, &reached);
    /* the master's steps are whole: an FMU that stops short or asks to end the run has not
     * done the step (reported as fmi2Discard) */
    if (status <= fmi3Warning && (terminate || early)) {
        a->terminated = terminate ? 2 : 1;
        return fmi2Discard;
    }
    return (fmi2Status)status;
}

GK_EXPORT fmi2Status gk3_get_real(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                  fmi2Real values[]) {
    gk_fmi3 *a = (gk_fmi3 *)c;
    return (fmi2Status)a->get_float64(a->instance, vr, n, values, n);
}

GK_EXPORT fmi2Status gk3_set_real(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                  const fmi2Real values[]) {
    gk_fmi3 *a = (gk_fmi3 *)c;
    return (fmi2Status)a->set_float64(a->instance, vr, n, values, n);
}

GK_EXPORT fmi2Status gk3_get_integer(fmi2Component c, const fmi2ValueReference vr[],
                                     size_t n, fmi2Integer values[]) {
    gk_fmi3 *a = (gk_fmi3 *)c;
    return (fmi2Status)a->get_int32(a->instance, vr, n, values, n);
}

GK_EXPORT fmi2Status gk3_get_state(fmi2Component c, fmi2FMUstate *state) {
    gk_fmi3 *a = (gk_fmi3 *)c;
    return (fmi2Status)a->get_state(a->instance, state);
}

GK_EXPORT fmi2Status gk3_set_state(fmi2Component c, fmi2FMUstate state) {
    gk_fmi3 *a = (gk_fmi3 *)c;
    return (fmi2Status)a->set_state(a->instance, state);
}

GK_EXPORT fmi2Status gk3_get_directional(fmi2Component c, const fmi2ValueReference unknown[],
                                         size_t n_unknown, const fmi2ValueReference known[],
                                         size_t n_known, const fmi2Real seed[],
                                         fmi2Real sensitivity[]) {
    gk_fmi3 *a = (gk_fmi3 *)c;
    if (a->get_directional == NULL) return fmi2Error;
    return (fmi2Status)a->get_directional(a->instance, unknown, n_unknown, known, n_known, seed,
                                          n_known, sensitivity, n_unknown);
}

GK_EXPORT size_t gk_fmi3_size(void) { return sizeof(gk_fmi3); }
