/* Interpolated inputs of Co-Simulation (FMI 2.0 fmi2SetRealInputDerivatives; the FMU declares
 * canInterpolateInputs="true"). docs/fmu.md, "Interpolated inputs".
 *
 * A host may give a continuous Real input a first time derivative (a slope) besides its
 * value. Within the next doStep the input then follows the line
 *     u(t) = u(t_c) + slope * (t - t_c)
 * from the communication point t_c, at every Runge-Kutta stage, in the root finding and at
 * the step's end, instead of being held. The slope refers to the instance's current time (a
 * communication point), so after the step the input's value is advanced to the line's value
 * at the step's end and the slope is kept: an input the host leaves alone continues along its
 * line, one it sets again starts from the new value. A slope of 0 holds the input (the FMI
 * default); only order 1 is interpolated.
 *
 * The integrator is given a view of the model whose functions evaluate the inputs at their
 * time argument before calling the model's own (the model knows nothing of this). Since the
 * line is monotonic, the input's range is checked at the step's two ends before the step. */
#include <math.h>
#include <string.h>

#include "fmu_calls.h"
#include "fmu_inputs.h"

static const char ME_REFUSAL[] = "input derivatives belong to Co-Simulation; a Model Exchange "
                                 "host sets the inputs at every evaluation";

/* ---- fmi2SetRealInputDerivatives ------------------------------------------------------------- */
/* A co-simulation master's usual call in one pass (once per stepped FMU and interface pass):
 * after a step, logging off, continuous inputs, order 1, finite slopes. Stores them and
 * returns 1; changes nothing and returns 0 for anything else, left (with every message) to
 * the general path. The list of sloped inputs is recounted only if one became or stopped
 * being 0 (a scan of every variable otherwise). */
static int slopes_after_step(fmuInstance *c, const fmi2ValueReference vr[], size_t nvr,
                             const fmi2Integer order[], const fmi2Real value[]) {
    int ix[FMU_BATCH], recount = 0;
    size_t k;
    if (!(c != NULL && c->magic == FMU_INSTANCE_MAGIC && !c->logging_on &&
          c->state == FMU_STATE_STEP_COMPLETE && !c->model_exchange && nvr > 0 &&
          nvr <= FMU_BATCH && vr != NULL && order != NULL && value != NULL &&
          fmu_continuous_inputs(c, vr, nvr, ix)))
        return 0;
    for (k = 0; k < nvr; k++)
        if (order[k] != 1 || !isfinite(value[k])) return 0;
    for (k = 0; k < nvr; k++) {
        recount |= (c->input_slope[ix[k]] != 0.0) != (value[k] != 0.0);
        c->input_slope[ix[k]] = value[k];
    }
    if (recount) fmu_count_slopes(c);
    return 1;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    static const char function[] = "fmi2SetRealInputDerivatives";
    fmuInstance *c = (fmuInstance *)comp;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL;
    size_t k;
    if (slopes_after_step(c, vr, nvr, order, value)) return fmi2OK;
    if (!fmu_begin_set(c, "fmi2SetRealInputDerivatives", FMU_REAL, vr, nvr, value, ix, NULL))
        return fmi2Error;
    if (c->model_exchange) {
        LOG_ERROR(c, "%s: %s", function, ME_REFUSAL);
        return fmi2Error;
    }
    if (nvr > 0 && order == NULL) {
        LOG_ERROR(c, "%s: order is NULL", function);
        return fmi2Error;
    }
    for (k = 0; k < nvr; k++) {
        const int i = fmu_resolved(c, ix, vr, k, FMU_REAL);
        if (!fmu_check_slope(c, function, i, value[k])) return fmi2Error;
        if (order[k] != 1) {
            LOG_ERROR(c, "%s: order %d of %s: only the first derivative (order 1) is "
                      "interpolated", function, (int)order[k], c->vars[i].name);
            return fmi2Error;
        }
    }
    for (k = 0; k < nvr; k++) c->input_slope[fmu_resolved(c, ix, vr, k, FMU_REAL)] = value[k];
    fmu_count_slopes(c);
    return fmi2OK;
}

int fmu_check_slope(fmuInstance *c, const char *function, int i, double slope) {
    const fmuVariable *var = &c->vars[i];
    if (c->model_exchange) {
        LOG_ERROR(c, "%s: %s", function, ME_REFUSAL);
        return 0;
    }
    if (var->causality != FMU_INPUT || var->variability != FMU_CONTINUOUS) {
        LOG_ERROR(c, "%s: %s is not a continuous input: only those are interpolated",
                  function, var->name);
        return 0;
    }
    if (!isfinite(slope)) {
        LOG_ERROR(c, "%s: d%s/dt = %g must be finite", function, var->name, slope);
        return 0;
    }
    return 1;
}

void fmu_count_slopes(fmuInstance *c) {
    int i;
    c->n_sloped = 0;
    for (i = 0; i < c->n_vars; i++)
        if (c->input_slope[i] != 0.0) c->sloped_ix[c->n_sloped++] = i;
}

/* ---- the inputs along their lines within a step --------------------------------------------- */
/* The inputs at local time t into the model's work area (the values in v stay those of the
 * communication point). A combination the model refuses is kept in c->msg and reported after
 * the step; cannot happen for inputs checked at both ends unless the model's own input check
 * is not convex. */
static void inputs_at(fmuSloped *s, double t) {
    fmuInstance *c = s->c;
    double held[FMU_BATCH];
    int k, n = c->n_sloped < FMU_BATCH ? c->n_sloped : FMU_BATCH;
    if (s->applied && t == s->t_applied) return;
    for (k = 0; k < n; k++) {
        const int i = c->sloped_ix[k];
        held[k] = c->v[i];
        c->v[i] = held[k] + c->input_slope[i] * (t - s->t_start);
    }
    if (fmu_model.set_inputs(c->work, c->v, s->msg, sizeof(s->msg)) && !s->failed)
        s->failed = 1;
    for (k = 0; k < n; k++) c->v[c->sloped_ix[k]] = held[k];
    s->applied = 1;
    s->t_applied = t;
}

/* The model's functions, given an fmuSloped as their work area. */
static const fmuSloped *sloped(const void *work) { return (const fmuSloped *)work; }

static void sloped_rhs(const void *work, double t, const double *y, const int *modes,
                       double *dy) {
    fmuSloped *s = (fmuSloped *)work;
    inputs_at(s, t);
    fmu_model.rhs(s->c->work, t, y, modes, dy);
}

static void sloped_switches(const void *work, double t, const double *y, const int *modes,
                            double *g) {
    fmuSloped *s = (fmuSloped *)work;
    inputs_at(s, t);
    fmu_model.switches(s->c->work, t, y, modes, g);
}

static void sloped_next_modes(const void *work, double t, const double *y, int *modes,
                              int index, int direction) {
    fmuSloped *s = (fmuSloped *)work;
    inputs_at(s, t);
    fmu_model.next_modes(s->c->work, t, y, modes, index, direction);
}

static int sloped_check_bounds(const void *work, double t, const double *y, char *msg,
                               size_t n) {
    fmuSloped *s = (fmuSloped *)work;
    inputs_at(s, t);
    return fmu_model.check_bounds(s->c->work, t, y, msg, n);
}

static void sloped_absolute_tolerances(const void *work, double rtol, double *atol) {
    fmu_model.absolute_tolerances(sloped(work)->c->work, rtol, atol);
}

static long sloped_evaluation_weight(const void *work) {
    return fmu_model.evaluation_weight(sloped(work)->c->work);
}

static int sloped_coupled_states(const void *work) {
    return fmu_model.coupled_states(sloped(work)->c->work);
}

const fmuModel *fmu_sloped_model(void) {
    static fmuModel view;
    static int made = 0;
    if (!made) {
        view = fmu_model;
        view.rhs = sloped_rhs;
        view.switches = sloped_switches;
        view.next_modes = sloped_next_modes;
        view.check_bounds = fmu_model.check_bounds ? sloped_check_bounds : NULL;
        view.absolute_tolerances = sloped_absolute_tolerances;
        view.evaluation_weight = fmu_model.evaluation_weight ? sloped_evaluation_weight : NULL;
        view.coupled_states = fmu_model.coupled_states ? sloped_coupled_states : NULL;
        made = 1;
    }
    return &view;
}

int fmu_sloped_begin(fmuInstance *c, fmuSloped *s, const char *function, double h) {
    int k;
    memset(s, 0, sizeof(*s));
    s->c = c;
    s->t_start = c->t - c->t0;
    if (c->n_sloped > FMU_BATCH) {  /* never: a model has fewer inputs than FMU_BATCH */
        LOG_ERROR(c, "%s: %d interpolated inputs, at most %d", function, c->n_sloped,
                  FMU_BATCH);
        return 1;
    }
    for (k = 0; k < c->n_sloped; k++) {  /* the line's far end within the input's range */
        const int i = c->sloped_ix[k];
        const double end = c->v[i] + c->input_slope[i] * h;
        if (!fmu_check_value(c, function, i, end)) {
            LOG_ERROR(c, "%s: %s along its derivative %g reaches %g at the step's end "
                      "t = %.17g", function, c->vars[i].name, c->input_slope[i], end,
                      c->t + h);
            return 1;
        }
    }
    return 0;
}

void fmu_sloped_end(fmuInstance *c, double t_reached) {
    const double dt = t_reached - c->t;
    int k;
    for (k = 0; k < c->n_sloped; k++) {
        const int i = c->sloped_ix[k];
        c->v[i] += c->input_slope[i] * dt;
    }
    if (c->n_sloped > 0) c->inputs_applied = 0;  /* v holds the values at the new time */
}
