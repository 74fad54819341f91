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

/* The event indicators at the current point into z (fmu_model_event_indicators: positive
 * while the modes hold, with a hysteresis band), the expected signs of the switching functions
 * into the integrator's scratch array (the direction of a switch); non-zero, logged, if one is
 * not finite: a host must not root-find on NaN. */
int fmu_me_indicators(fmuInstance *c, const char *function, double *z) {
    int i;
    fmu_model_event_indicators(c->work, c->t - c->t0, c->y, c->modes, z);
    fmu_model.expected_signs(c->modes, c->integ.signs);
    for (i = 0; i < fmu_model.n_switches; i++) {
        if (!isfinite(z[i])) {
            LOG_ERROR(c, "%s: event indicator %d (%s) = %g at t = %.17g is not finite", function,
                      i, fmu_model.switch_name ? fmu_model.switch_name(i) : "?", z[i], c->t);
            return 1;
        }
    }
    return 0;
}

/* Mode updates per event before the modes are re-read from the state (initial_modes): a
 * switching function switches once or twice at one event; a state set far away (a pinion
 * angle 100 teeth on) would otherwise take one tooth per update. */
#define ME_MAX_UPDATES (4 * FMU_N_EVENT_INDICATORS + 4)

int fmu_me_update_modes(fmuInstance *c, const char *function) {
    const int ns = fmu_model.n_switches;
    int i, n_switched = 0, reread = 0;
    double *z = c->integ.g;
    if (fmu_refresh(c, function)) return -1;
    /* The host only says that an event happened: apply the mode update of the first indicator
     * that contradicts the modes (z <= 0) and look again, since a mode update changes the
     * other indicators (e.g. the friction indicator of the sliding mode), until none does.
     * Thanks to the bands (fmu_model_event_indicators) an indicator is positive right after
     * its own switch, so a repeated switch is a real one. */
    for (;;) {
        int hit = -1;
        if (fmu_me_indicators(c, function, z)) return -1;
        for (i = 0; i < ns && hit < 0; i++)
            if (z[i] <= 0.0) hit = i;
        if (hit < 0) break;
        if (n_switched >= ME_MAX_UPDATES) {
            if (reread) {
                LOG_ERROR(c, "%s at t = %.17g: no modes consistent with the state (event "
                          "indicator %d, %s, = %g after %d mode updates)", function, c->t, hit,
                          fmu_model.switch_name ? fmu_model.switch_name(hit) : "?", z[hit],
                          n_switched);
                return -1;
            }
            fmu_model.initial_modes(c->work, c->t - c->t0, c->y, c->modes);
            reread = 1;
            fmu_log(c, fmi2OK, FMU_LOG_logEvents, "t = %.17g: modes re-read from the state "
                    "after %d mode updates", c->t, n_switched);
            continue;
        }
        fmu_model.next_modes(c->work, c->t - c->t0, c->y, c->modes, hit, -c->integ.signs[hit]);
        n_switched++;
        c->integ.n_events++;
        if (fmu_category_enabled(c, FMU_LOG_logEvents))
            fmu_event_hook(c, c->t - c->t0, hit, -c->integ.signs[hit], c->modes);
    }
    if (n_switched || reread) c->outputs_valid = 0;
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
    /* one call reaches modes consistent with every indicator (fmu_me_update_modes); no state
     * jumps, no time events */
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
    if (fmu_me_indicators(c, function, c->integ.g)) return 1;
    for (i = 0; i < fmu_model.n_switches; i++)
        if (c->integ.g[i] <= 0.0) *enter_event_mode = 1;
    /* the outputs of the accepted step: a non-finite one is an error, never fmi2OK */
    if (fmu_update_outputs(c, function) || fmu_check_outputs(c, function, fmi2Error)) return 1;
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
#if FMU_N_STATES > 0
            LOG_ERROR(c, "%s: derivative %s = %g at t = %.17g is not finite", function,
                      c->vars[derivative_ix[k]].name, dx[k], c->t);
#endif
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
    return fmu_me_indicators(c, "fmi2GetEventIndicators", eventIndicators) ? fmi2Error : fmi2OK;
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
