/* Directional and adjoint derivatives of the generic framework: FMI 2.0
 * fmi2GetDirectionalDerivative, and the shared implementation of FMI 3.0
 * fmi3GetDirectionalDerivative / fmi3GetAdjointDerivative (fmu_fmi3.c calls
 * fmu_directional_derivative).
 *
 * What is differentiated (docs/fmu.md, "Directional derivatives"): the smooth field of the
 * frozen modes, at the instance's current time, states and inputs, with the parameters fixed.
 * - Model Exchange: unknowns are state derivatives (der_<state>) and Real outputs, knowns are
 *   continuous states and Real inputs: the partial derivatives a host's implicit integrator
 *   needs (FMI 2.0 section 3.2.1).
 * - Co-Simulation: unknowns are Real outputs, knowns are Real inputs: the direct feed-through
 *   of the inputs into the outputs at the current communication point, the internal states held
 *   (FMI 2.0 section 4.2.1). It is not the sensitivity of the outputs after a doStep to the
 *   inputs during it (that one includes the states' response over the step).
 * Parameters are not knowns (also in initialization mode, where the derivatives are those at
 * the initial state); a known or unknown outside these sets is refused with a message.
 *
 * The model's directional_derivative hook (fmu_model.h) gives the exact derivative; a model
 * without it gets central differences of rhs and outputs along the seed, with the step
 * h = cbrt(DBL_EPSILON) (1 + max |value|) / max |seed| over the seeded knowns (truncation and
 * round-off balanced for a second-order difference; about 1e-10 relative error on smooth
 * fields of unit scale). The adjoint (FMI 3.0) is assembled from one forward derivative per
 * known: sensitivity_j = sum_i seed_i dUnknown_i/dKnown_j. */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_calls.h"

#if FMU_N_STATES > 0
static const int jac_state_ix[FMU_N_STATES] = FMU_STATE_IX_TABLE;
static const int jac_derivative_ix[FMU_N_STATES] = FMU_DERIVATIVE_IX_TABLE;
#endif

/* Machine states in which the derivatives may be asked for (FMI 2.0 CS 4.2.4, ME 3.2.3). */
#define JAC_STATES (FMU_STATE_INIT_MODE | FMU_STATE_STEP_COMPLETE | FMU_STATE_TERMINATED | \
                    FMU_ME_ONLY_STATES)

/* A known (state k or input ix) or an unknown (derivative k or output ix). */
typedef struct {
    int state; /* index into y, or -1 */
    int ix;    /* index into v (an input or output), or -1 */
} JacRole;

/* Table index of the Real variable with value reference vr, or -1. */
static int real_index(const fmuInstance *c, fmi2ValueReference vr) {
    int entry;
    if (vr > c->max_vr) return -1;
    entry = c->slot[(size_t)FMU_REAL * (c->max_vr + 1) + vr];
    return entry < 0 ? -1 : entry & 0xffff; /* the index bits (fmu_fmi2.c, SLOT_INDEX) */
}

static int state_of(int ix, int derivative) {
#if FMU_N_STATES > 0
    int k;
    for (k = 0; k < FMU_N_STATES; k++)
        if ((derivative ? jac_derivative_ix[k] : jac_state_ix[k]) == ix) return k;
#else
    (void)ix, (void)derivative;
#endif
    return -1;
}

static int resolve(fmuInstance *c, const char *function, const fmi2ValueReference *vr,
                   size_t n, int known, JacRole *roles) {
    size_t j;
    for (j = 0; j < n; j++) {
        const int ix = real_index(c, vr[j]);
        const int k = ix >= 0 && c->model_exchange ? state_of(ix, !known) : -1;
        roles[j].state = k;
        roles[j].ix = -1;
        if (ix >= 0 && k < 0 && c->vars[ix].causality == (known ? FMU_INPUT : FMU_OUTPUT))
            roles[j].ix = ix;
        if (roles[j].state < 0 && roles[j].ix < 0) {
            if (known)
                LOG_ERROR(c, "%s: value reference %u is not a known: the knowns are the Real "
                          "inputs%s (parameters are not)", function, vr[j],
                          c->model_exchange ? " and the continuous states" : "");
            else
                LOG_ERROR(c, "%s: value reference %u is not an unknown: the unknowns are the "
                          "Real outputs%s", function, vr[j],
                          c->model_exchange ? " and the state derivatives" : "");
            return 0;
        }
    }
    return 1;
}

/* Central differences of rhs and outputs along (dy, dv) (a model without the hook). */
static int finite_difference(fmuInstance *c, const char *function, const double *dy,
                             const double *dv, double *ddy, double *dout) {
    const int ns = fmu_model.n_states, nv = c->n_vars;
    const double tl = c->t - c->t0;
    double magnitude = 0.0, seed = 0.0, h;
    double *y = (double *)malloc(sizeof(double) * (size_t)(2 * (ns > 0 ? ns : 1)));
    double *v = (double *)malloc(sizeof(double) * (size_t)(2 * nv));
    void *work = malloc(fmu_model.work_size > 0 ? fmu_model.work_size : 1);
    int i, side, ok = y && v && work;
    for (i = 0; ok && i < ns; i++)
        if (dy[i] != 0.0) {
            magnitude = fmax(magnitude, fabs(c->y[i]));
            seed = fmax(seed, fabs(dy[i]));
        }
    for (i = 0; ok && i < nv; i++)
        if (dv[i] != 0.0) {
            magnitude = fmax(magnitude, fabs(c->v[i]));
            seed = fmax(seed, fabs(dv[i]));
        }
    if (ok && seed == 0.0) { /* a zero seed: a zero derivative */
        memset(ddy, 0, sizeof(double) * (size_t)ns);
        memset(dout, 0, sizeof(double) * (size_t)nv);
    } else if (ok) {
        h = cbrt(DBL_EPSILON) * (1.0 + magnitude) / seed;
        for (side = 0; side < 2 && ok; side++) {
            const double s = side ? -h : h;
            double *ys = y + side * ns, *vs = v + side * nv;
            for (i = 0; i < ns; i++) ys[i] = c->y[i] + s * dy[i];
            for (i = 0; i < nv; i++) vs[i] = c->v[i] + s * dv[i];
            memcpy(work, c->work, fmu_model.work_size);
            ok = fmu_model.set_inputs(work, vs, c->msg, sizeof(c->msg)) == 0;
            if (!ok) LOG_ERROR(c, "%s: the perturbed inputs of the difference quotient: %s",
                               function, c->msg);
            if (ok) {
                fmu_model.rhs(work, tl, ys, c->modes, side ? ddy : c->dy);
                fmu_model.outputs(work, tl, ys, c->modes, vs);
            }
        }
        if (ok) {
            for (i = 0; i < ns; i++) ddy[i] = (c->dy[i] - ddy[i]) / (2.0 * h);
            for (i = 0; i < nv; i++) dout[i] = (v[i] - v[nv + i]) / (2.0 * h);
            c->outputs_valid = 0; /* c->dy held the scratch */
        }
    }
    if (!(y && v && work)) LOG_ERROR(c, "%s: out of memory", function);
    free(y);
    free(v);
    free(work);
    return ok;
}

/* The forward derivative along the seeds (dy, dv) into (ddy, dout). */
static int forward(fmuInstance *c, const char *function, const double *dy, const double *dv,
                   double *ddy, double *dout) {
    memset(dout, 0, sizeof(double) * (size_t)c->n_vars);
    if (fmu_model.directional_derivative == NULL)
        return finite_difference(c, function, dy, dv, ddy, dout);
    fmu_model.directional_derivative(c->work, c->t - c->t0, c->y, c->modes, dy, dv, ddy, dout);
    return 1;
}

static double value_of(const JacRole *r, const double *ddy, const double *dout) {
    return r->state >= 0 ? ddy[r->state] : dout[r->ix];
}

int fmu_directional_derivative(fmuInstance *c, const char *function,
                               const fmi2ValueReference unknowns[], size_t n_unknowns,
                               const fmi2ValueReference knowns[], size_t n_knowns,
                               const double seed[], double sensitivity[], int adjoint) {
    const int ns = fmu_model.n_states > 0 ? fmu_model.n_states : 1;
    JacRole *ru = NULL, *rk = NULL;
    double *dy = NULL, *dv = NULL, *ddy = NULL, *dout = NULL;
    size_t i, j;
    int ok;
    if (!fmu_allowed(c, function, JAC_STATES)) return 0;
    if ((n_unknowns > 0 && unknowns == NULL) || (n_knowns > 0 && knowns == NULL) ||
        ((adjoint ? n_unknowns : n_knowns) > 0 && seed == NULL) ||
        ((adjoint ? n_knowns : n_unknowns) > 0 && sensitivity == NULL)) {
        LOG_ERROR(c, "%s: NULL array for %lu unknowns and %lu knowns", function,
                  (unsigned long)n_unknowns, (unsigned long)n_knowns);
        return 0;
    }
    if (c->state == FMU_STATE_INIT_MODE ? fmu_ensure_initial_state(c, function)
                                        : fmu_refresh(c, function))
        return 0;
    ru = (JacRole *)malloc(sizeof(JacRole) * (n_unknowns + 1));
    rk = (JacRole *)malloc(sizeof(JacRole) * (n_knowns + 1));
    dy = (double *)calloc((size_t)ns, sizeof(double));
    ddy = (double *)calloc((size_t)ns, sizeof(double));
    dv = (double *)calloc((size_t)c->n_vars, sizeof(double));
    dout = (double *)calloc((size_t)c->n_vars, sizeof(double));
    ok = ru && rk && dy && ddy && dv && dout;
    if (!ok) LOG_ERROR(c, "%s: out of memory", function);
    ok = ok && resolve(c, function, unknowns, n_unknowns, 0, ru) &&
         resolve(c, function, knowns, n_knowns, 1, rk);
    if (ok && !adjoint) {
        for (j = 0; j < n_knowns; j++) { /* a known listed twice: the seeds add */
            if (rk[j].state >= 0) dy[rk[j].state] += seed[j];
            else dv[rk[j].ix] += seed[j];
        }
        ok = forward(c, function, dy, dv, ddy, dout);
        for (i = 0; ok && i < n_unknowns; i++) sensitivity[i] = value_of(&ru[i], ddy, dout);
    } else if (ok) {
        for (j = 0; ok && j < n_knowns; j++) {
            double sum = 0.0;
            if (rk[j].state >= 0) dy[rk[j].state] = 1.0;
            else dv[rk[j].ix] = 1.0;
            ok = forward(c, function, dy, dv, ddy, dout);
            for (i = 0; ok && i < n_unknowns; i++) sum += seed[i] * value_of(&ru[i], ddy, dout);
            if (rk[j].state >= 0) dy[rk[j].state] = 0.0;
            else dv[rk[j].ix] = 0.0;
            sensitivity[j] = sum;
        }
    }
    for (i = 0; ok && i < (adjoint ? n_knowns : n_unknowns); i++) {
        if (!isfinite(sensitivity[i])) {
            LOG_ERROR(c, "%s: non-finite derivative (entry %lu) at t = %.17g", function,
                      (unsigned long)i, c->t);
            ok = 0;
        }
    }
    free(ru);
    free(rk);
    free(dy);
    free(ddy);
    free(dv);
    free(dout);
    return ok;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    return fmu_directional_derivative((fmuInstance *)c, "fmi2GetDirectionalDerivative",
                                      vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown,
                                      dvUnknown, 0)
               ? fmi2OK
               : fmi2Error;
}
