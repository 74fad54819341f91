/* FMI 2.0 Model Exchange functions of the generic framework (the life cycle, get/set and FMU
 * state functions are shared with Co-Simulation in fmu_fmi2.c and fmu_state.c).
 *
 * The host integrates the model's continuous states y with its own solver; the modes stay
 * frozen between events, so the host sees the smooth field rhs(t, y, modes) (fmu_model.h).
 * Event indicator i is signs_i(modes) * g_i(t, y, modes): positive while the modes are
 * consistent with the state, so a host that watches for sign changes (FMI 2.0, section 3.1)
 * stops where a switching function leaves its expected sign, and fmi2NewDiscreteStates
 * applies the mode update (fmu_me_update_modes). The model has no time events and no jumps of
 * the continuous states at events. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_calls.h"

#if FMU_N_STATES > 0
static const int state_ix[FMU_N_STATES] = FMU_STATE_IX_TABLE;
static const int derivative_ix[FMU_N_STATES] = FMU_DERIVATIVE_IX_TABLE;
#endif

#define ME_GETTER_STATES                                                                    \
    (FMU_STATE_INIT_MODE | FMU_ME_ONLY_STATES | FMU_STATE_TERMINATED | FMU_STATE_ERROR)

void fmu_state_outputs(fmuInstance *c) {
#if FMU_N_STATES > 0
    int k;
    fmu_model.rhs(c->work, c->t - c->t0, c->y, c->modes, c->dy);
    for (k = 0; k < FMU_N_STATES; k++) {
        c->v[state_ix[k]] = c->y[k];
        c->v[derivative_ix[k]] = c->dy[k];
    }
#else
    (void)c;
#endif
}

/* Whether c is a Model Exchange instance in one of `states`; logs if not. */
static int me_allowed(fmuInstance *c, const char *function, int states) {
    if (c != NULL && c->magic == FMU_INSTANCE_MAGIC && !c->model_exchange) {
        LOG_ERROR(c, "%s is a Model Exchange function; this instance was instantiated for "
                  "Co-Simulation", function);
        return 0;
    }
    return fmu_allowed(c, function, states);
}

/* The checks of a call passing an array of n values for the n_expected states or indicators;
 * brings the work area (and in initialization mode the initial state) up to date. */
static int me_begin(fmuInstance *c, const char *function, int states, const void *array,
                    size_t n, int n_expected, const char *what) {
    if (!me_allowed(c, function, states)) return 0;
    if (n != (size_t)n_expected) {
        LOG_ERROR(c, "%s: %lu %s passed; the model has %d", function, (unsigned long)n, what,
                  n_expected);
        return 0;
    }
    if (n > 0 && array == NULL) {
        LOG_ERROR(c, "%s: NULL array for %lu %s", function, (unsigned long)n, what);
        return 0;
    }
    if (c->state == FMU_STATE_INIT_MODE) return fmu_ensure_initial_state(c, function) == 0;
    return fmu_refresh(c, function) == 0;
}

/* Event indicators signs * g at the current point into z (and the signs into the
 * integrator's scratch array). */
void fmu_me_indicators(fmuInstance *c, double *z) {
    int i;
    fmu_model.switches(c->work, c->t - c->t0, c->y, c->modes, z);
    fmu_model.expected_signs(c->modes, c->integ.signs);
    for (i = 0; i < fmu_model.n_switches; i++) z[i] *= c->integ.signs[i];
}

/* Whether indicator i (<= 0 at the current point) is still, or turns, negative a moment
 * later along the flow: only then has its switching function crossed. A host reports an event
 * just past a root; the indicator that crossed is then negative and moving away, but a
 * neighbour just switched into (e.g. the previous-tooth indicator after a tooth handover) can
 * be negative by round-off while the flow carries it back within nanoseconds: switching it
 * would undo the handover (the Co-Simulation integrator likewise gives a wrong sign at the
 * start of a step its expected sign and only counts the end of the step). An exact zero that
 * turns negative counts as crossed: CVODE does not report a root that starts at 0 (the
 * initial v_s = 0 of the gear), so it would otherwise switch one host step late. */
static int crossed(fmuInstance *c, int i) {
    const int n = fmu_model.n_states;
    const double tl = c->t - c->t0, dt = 1e-9 * (1.0 + fabs(tl));
    double *y = c->integ.y_stage, *dy = c->integ.k[1], *z = c->integ.g_event;
    int k;
    fmu_model.rhs(c->work, tl, c->y, c->modes, dy);
    for (k = 0; k < n; k++) y[k] = c->y[k] + dt * dy[k];
    fmu_model.switches(c->work, tl + dt, y, c->modes, z);
    return c->integ.signs[i] * z[i] < 0.0;
}

int fmu_me_update_modes(fmuInstance *c, const char *function) {
    const int ns = fmu_model.n_switches;
    int switched[FMU_N_EVENT_INDICATORS > 0 ? FMU_N_EVENT_INDICATORS : 1];
    int i, n_switched = 0;
    double *z = c->integ.g;
    if (fmu_refresh(c, function)) return -1;
    memset(switched, 0, sizeof(switched));
    /* The host only says that an event happened: find the indicators that left their expected
     * sign, apply the mode update of the first and look again, since a mode update changes
     * the other indicators' expected signs and formulas (e.g. the friction indicator of the
     * sliding mode). Each switching function switches at most once per event: just after its
     * own switch an indicator is zero up to round-off, and its sign there says nothing (the
     * Co-Simulation integrator gives it its expected sign for the same reason). */
    for (;;) {
        int hit = -1;
        fmu_me_indicators(c, z);
        for (i = 0; i < ns && hit < 0; i++)
            if (!switched[i] && z[i] <= 0.0 && crossed(c, i)) hit = i;
        if (hit < 0) break;
        fmu_model.next_modes(c->work, c->t - c->t0, c->y, c->modes, hit, -c->integ.signs[hit]);
        switched[hit] = 1;
        n_switched++;
        c->integ.n_events++;
        if (fmu_category_enabled(c, FMU_LOG_logEvents))
            fmu_event_hook(c, c->t - c->t0, hit, -c->integ.signs[hit], c->modes);
    }
    if (n_switched) c->outputs_valid = 0;
    return n_switched;
}

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!me_allowed(c, "fmi2EnterEventMode", FMU_STATE_CONTINUOUS_TIME_MODE)) return fmi2Error;
    c->state = FMU_STATE_EVENT_MODE;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *fmi2eventInfo) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!me_allowed(c, "fmi2NewDiscreteStates", FMU_STATE_EVENT_MODE)) return fmi2Error;
    if (fmi2eventInfo == NULL) {
        LOG_ERROR(c, "fmi2NewDiscreteStates: fmi2eventInfo is NULL");
        return fmi2Error;
    }
    if (fmu_me_update_modes(c, "fmi2NewDiscreteStates") < 0) return fmi2Error;
    /* one call reaches consistent modes; no state jumps, no time events */
    fmi2eventInfo->newDiscreteStatesNeeded = fmi2False;
    fmi2eventInfo->terminateSimulation = fmi2False;
    fmi2eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    fmi2eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    fmi2eventInfo->nextEventTimeDefined = fmi2False;
    fmi2eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!me_allowed(c, "fmi2EnterContinuousTimeMode", FMU_STATE_EVENT_MODE)) return fmi2Error;
    c->state = FMU_STATE_CONTINUOUS_TIME_MODE;
    return fmi2OK;
}

int fmu_me_completed_step(fmuInstance *c, const char *function, int *enter_event_mode) {
    int i;
    *enter_event_mode = 0;
    if (fmu_refresh(c, function)) return 1;
    if (fmu_model.check_bounds &&
        fmu_model.check_bounds(c->work, c->t - c->t0, c->y, c->msg, sizeof(c->msg))) {
        LOG_ERROR(c, "%s at t = %.17g: %s", function, c->t, c->msg);
        return 1;
    }
    /* a host that does not watch the indicators itself is told of an event here */
    fmu_me_indicators(c, c->integ.g);
    for (i = 0; i < fmu_model.n_switches; i++)
        if (c->integ.g[i] < 0.0) *enter_event_mode = 1;
    return 0;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    fmuInstance *c = (fmuInstance *)comp;
    int event;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!me_allowed(c, "fmi2CompletedIntegratorStep", FMU_STATE_CONTINUOUS_TIME_MODE))
        return fmi2Error;
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        LOG_ERROR(c, "fmi2CompletedIntegratorStep: NULL enterEventMode or terminateSimulation");
        return fmi2Error;
    }
    *terminateSimulation = fmi2False;
    if (fmu_me_completed_step(c, "fmi2CompletedIntegratorStep", &event)) {
        *enterEventMode = fmi2False;
        c->state = FMU_STATE_ERROR;
        return fmi2Error;
    }
    *enterEventMode = event ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!me_allowed(c, "fmi2SetTime", FMU_ME_ONLY_STATES)) return fmi2Error;
    if (!(isfinite(time) && time >= c->t0)) {
        LOG_ERROR(c, "fmi2SetTime: time = %.17g rejected: finite and not before the start time "
                  "%.17g required", time, c->t0);
        return fmi2Error;
    }
    c->t = time;
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    if (!me_begin(c, "fmi2SetContinuousStates", FMU_STATE_CONTINUOUS_TIME_MODE, x, nx,
                  fmu_model.n_states, "states"))
        return fmi2Error;
    for (k = 0; k < nx; k++) {
        if (!isfinite(x[k])) {
            LOG_ERROR(c, "fmi2SetContinuousStates: state %lu = %g rejected: it must be finite",
                      (unsigned long)k, x[k]);
            return fmi2Error;
        }
    }
    memcpy(c->y, x, nx * sizeof(double));
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!me_begin(c, "fmi2GetContinuousStates", ME_GETTER_STATES, x, nx, fmu_model.n_states,
                  "states"))
        return fmi2Error;
    memcpy(x, c->y, nx * sizeof(double));
    return fmi2OK;
}

int fmu_me_derivatives(fmuInstance *c, const char *function, double *dx) {
    int k;
    fmu_model.rhs(c->work, c->t - c->t0, c->y, c->modes, dx);
    for (k = 0; k < fmu_model.n_states; k++) {
        if (!isfinite(dx[k])) {
            LOG_ERROR(c, "%s: non-finite derivative of state %d at t = %.17g", function, k, c->t);
            return 1;
        }
    }
    return 0;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!me_begin(c, "fmi2GetDerivatives", ME_GETTER_STATES, derivatives, nx,
                  fmu_model.n_states, "derivatives"))
        return fmi2Error;
    return fmu_me_derivatives(c, "fmi2GetDerivatives", derivatives) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!me_begin(c, "fmi2GetEventIndicators", ME_GETTER_STATES, eventIndicators, ni,
                  fmu_model.n_switches, "event indicators"))
        return fmi2Error;
    fmu_me_indicators(c, eventIndicators);
    return fmi2OK;
}

void fmu_me_nominals(fmuInstance *c, double *x_nominal) {
    /* the scales of the states: the absolute tolerances per unit relative tolerance, so that
     * a host with atol = rtol * nominal (fmpy's CVode) controls the error as the internal
     * integrator does */
    int k;
    const double rtol = c->integ.rtol > 0.0 ? c->integ.rtol : FMU_DEFAULT_TOLERANCE;
    fmu_model.absolute_tolerances(c->work, rtol, x_nominal);
    for (k = 0; k < fmu_model.n_states; k++) {
        x_nominal[k] /= rtol;
        if (!(isfinite(x_nominal[k]) && x_nominal[k] > 0.0)) x_nominal[k] = 1.0;
    }
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[],
                                             size_t nx) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    if (!me_allowed(c, "fmi2GetNominalsOfContinuousStates",
                    FMU_STATE_INSTANTIATED | ME_GETTER_STATES))
        return fmi2Error;
    if (nx != (size_t)fmu_model.n_states || (nx > 0 && x_nominal == NULL)) {
        LOG_ERROR(c, "fmi2GetNominalsOfContinuousStates: %lu nominals requested (array %s); "
                  "the model has %d states", (unsigned long)nx, x_nominal ? "given" : "NULL",
                  fmu_model.n_states);
        return fmi2Error;
    }
    /* before the parameters are valid (e.g. right after fmi2Instantiate): 1 */
    if (fmu_refresh(c, "fmi2GetNominalsOfContinuousStates")) {
        for (k = 0; k < nx; k++) x_nominal[k] = 1.0;
        return fmi2OK;
    }
    fmu_me_nominals(c, x_nominal);
    return fmi2OK;
}
