/* Logging, the call-sequence check and the check of one value (see fmu_calls.h). */
#include "fmu_calls.h"

#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *const fmu_log_category_names[FMU_N_LOG_CATEGORIES] = FMU_LOG_CATEGORY_TABLE;

int fmu_category_index(const char *name) {
    int i;
    for (i = 0; i < FMU_N_LOG_CATEGORIES; i++)
        if (strcmp(fmu_log_category_names[i], name) == 0) return i;
    return -1;
}

void fmu_log(fmuInstance *c, fmi2Status status, int category, const char *fmt, ...) {
    char text[1024], escaped[2 * sizeof(text)];
    size_t i, j = 0;
    va_list ap;
    if (c == NULL || c->logger == NULL) return;
    if (status != fmi2Error && status != fmi2Fatal && status != fmi2Discard &&
        !fmu_category_enabled(c, category))
        return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof(text), fmt, ap);
    va_end(ap);
    /* the logger's message is a printf format: pass the text with '%' escaped, no varargs */
    for (i = 0; text[i] != '\0' && j + 2 < sizeof(escaped); i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    c->logger(c->env, c->instance_name, status,
              category >= 0 && category < FMU_N_LOG_CATEGORIES ? fmu_log_category_names[category]
                                                                : "",
              escaped);
}

const char *fmu_state_name(fmuMachineState s) {
    switch (s) {
        case FMU_STATE_INSTANTIATED: return "instantiated";
        case FMU_STATE_INIT_MODE: return "initializationMode";
        case FMU_STATE_STEP_COMPLETE: return "stepComplete";
        case FMU_STATE_STEP_FAILED: return "stepFailed";
        case FMU_STATE_TERMINATED: return "terminated";
        case FMU_STATE_ERROR: return "error";
        case FMU_STATE_EVENT_MODE: return "eventMode";
        case FMU_STATE_CONTINUOUS_TIME_MODE: return "continuousTimeMode";
    }
    return "unknown";
}

int fmu_is_machine_state(int s) {
    return s == FMU_STATE_INSTANTIATED || s == FMU_STATE_INIT_MODE ||
           s == FMU_STATE_STEP_COMPLETE || s == FMU_STATE_STEP_FAILED ||
           s == FMU_STATE_TERMINATED || s == FMU_STATE_ERROR || s == FMU_STATE_EVENT_MODE ||
           s == FMU_STATE_CONTINUOUS_TIME_MODE;
}

int fmu_allowed_logged(fmuInstance *c, const char *function, int states) {
    if (c == NULL || c->magic != FMU_INSTANCE_MAGIC) return 0;
    fmu_log(c, fmi2OK, FMU_LOG_logCalls, "%s", function);
    if (!(c->state & states)) {
        LOG_ERROR(c, "%s: not allowed in state %s (FMI %s %s call sequence)", function,
                  fmu_state_name(c->state), c->fmi3 ? "3.0" : "2.0", c->model_exchange ? "Model Exchange" : "Co-Simulation");
        return 0;
    }
    return 1;
}

/* x as the shortest of %.15g / %.17g that reads back as x (1e-12, not 9.9999999999999998e-13) */
static const char *number(char *buf, size_t n, double x) {
    snprintf(buf, n, "%.15g", x);
    if (strtod(buf, NULL) != x) snprintf(buf, n, "%.17g", x);
    return buf;
}

int fmu_check_value(fmuInstance *c, const char *function, int i, double value) {
    const fmuVariable *var = &c->vars[i];
    char range[128], lo[32], hi[32], v[32];
    if (!isfinite(value)) {
        LOG_ERROR(c, "%s: %s = %g rejected: the value must be finite", function, var->name,
                  value);
        return 0;
    }
    if (var->type == FMU_INTEGER &&
        !(value == floor(value) && value >= (double)INT_MIN && value <= (double)INT_MAX)) {
        LOG_ERROR(c, "%s: %s = %s rejected: an Integer must be a whole number in the range "
                  "of fmi2Integer", function, var->name, number(v, sizeof(v), value));
        return 0;
    }
    if (var->type == FMU_BOOLEAN && !(value == 0.0 || value == 1.0)) {
        LOG_ERROR(c, "%s: %s = %.17g rejected: a Boolean is 0 or 1", function, var->name, value);
        return 0;
    }
    if ((var->has_min && value < var->min) || (var->has_max && value > var->max)) {
        number(lo, sizeof(lo), var->min);
        number(hi, sizeof(hi), var->max);
        if (var->has_min && var->has_max)
            snprintf(range, sizeof(range), "%s <= value <= %s", lo, hi);
        else if (var->has_min)
            snprintf(range, sizeof(range), "%s <= value", lo);
        else
            snprintf(range, sizeof(range), "value <= %s", hi);
        LOG_ERROR(c, "%s: %s = %s is out of range: allowed %s", function, var->name,
                  number(v, sizeof(v), value), range);
        return 0;
    }
    return 1;
}

int fmu_check_outputs(fmuInstance *c, const char *function, fmi2Status status) {
    int i;
    for (i = 0; i < c->n_vars; i++) {
        const fmuVariable *var = &c->vars[i];
        if (var->type != FMU_REAL || (var->causality != FMU_OUTPUT && var->causality != FMU_LOCAL))
            continue;
        if (!isfinite(c->v[i])) {
            fmu_log(c, status, status == fmi2Discard ? FMU_LOG_logStatusDiscard
                                                     : FMU_LOG_logStatusError,
                    "%s at t = %.17g: %s = %g is not finite (the state or an input has left "
                    "the model's range)", function, c->t, var->name, c->v[i]);
            return 1;
        }
    }
    /* outputs up to date and all finite: the getters need not test them again (fmu_fmi2.c) */
    if (c->outputs_valid) c->outputs_valid = 2;
    return 0;
}
