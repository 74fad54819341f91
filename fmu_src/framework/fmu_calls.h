/* What every FMI function of the framework shares: logging, the call-sequence check and the
 * validation of one value (internal header). fmu_fmi2.c and fmu_state.c both build on it; it
 * depends on neither. */
#ifndef FMU_CALLS_H
#define FMU_CALLS_H

#include "fmu_instance.h"
#include "model_variables.h"

/* Sets of machine states in which a call is allowed (FMI 2.0 CS section 4.2.4, ME 3.2.3). */
#define FMU_ALL_STATES                                                                      \
    (FMU_STATE_INSTANTIATED | FMU_STATE_INIT_MODE | FMU_STATE_STEP_COMPLETE |               \
     FMU_STATE_STEP_FAILED | FMU_STATE_TERMINATED | FMU_STATE_ERROR | FMU_ME_ONLY_STATES)
#define FMU_GETTER_STATES                                                                   \
    (FMU_STATE_INIT_MODE | FMU_STATE_STEP_COMPLETE | FMU_STATE_STEP_FAILED |                \
     FMU_STATE_TERMINATED | FMU_STATE_ERROR | FMU_ME_ONLY_STATES)
#define FMU_SETTER_STATES                                                                   \
    (FMU_STATE_INSTANTIATED | FMU_STATE_INIT_MODE | FMU_STATE_STEP_COMPLETE |               \
     FMU_ME_ONLY_STATES)
#define FMU_STATUS_STATES                                                                   \
    (FMU_STATE_STEP_COMPLETE | FMU_STATE_STEP_FAILED | FMU_STATE_TERMINATED | FMU_STATE_ERROR)

/* The indices of a call's value references, looked up once by its first pass and reused by
 * the others: kept for up to FMU_BATCH references (every call of the co-simulation master),
 * looked up again beyond. */
#define FMU_BATCH 64

/* The variable of value reference vr[k] of a set or get call: ix[k] from its first pass, or
 * looked up again (ix NULL). */
int fmu_resolved(const fmuInstance *c, const int *ix, const fmi2ValueReference vr[], size_t k,
                 fmuType type);
/* Whether every vr[k] is a continuous Real input of c (one look-up each in the table of
 * fmu_fmi2.c, without reading the variables' descriptions); their indices into ix. */
int fmu_continuous_inputs(const fmuInstance *c, const fmi2ValueReference vr[], size_t nvr,
                          int *ix);
/* First pass of a set call (fmu_fmi2.c): every value reference known, settable now, the
 * arrays not NULL; their indices into ix (unless NULL); *plain (unless NULL) whether every
 * one is an input other than the tolerance. Logs with `function`; 0 if refused. */
int fmu_begin_set(fmuInstance *c, const char *function, fmuType type,
                  const fmi2ValueReference vr[], size_t nvr, const void *value, int *ix,
                  int *plain);

/* Log categories by index (FMU_LOG_<name>, generated from the variable table). */
extern const char *const fmu_log_category_names[FMU_N_LOG_CATEGORIES];

/* Logging: errors and discards always reach the logger; other messages when logging is on
 * and the category (or logAll) is enabled. */
void fmu_log(fmuInstance *c, fmi2Status status, int category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
#define LOG_ERROR(c, ...) fmu_log((c), fmi2Error, FMU_LOG_logStatusError, __VA_ARGS__)

/* Whether messages of a category reach the logger (inline: tested on every doStep). */
static inline int fmu_category_enabled(const fmuInstance *c, int category) {
    if (!c->logging_on) return 0;
    if (c->category_on[FMU_LOG_logAll]) return 1;
    return category >= 0 && category < FMU_N_LOG_CATEGORIES && c->category_on[category];
}

/* Index of a log category by name, or -1. */
int fmu_category_index(const char *name);

/* Checks that c is an instance and that the call is allowed in its current state (a bit
 * set of fmuMachineState); logs and returns 0 if not. The usual case (an instance, logging
 * off, the call allowed) is decided inline: it precedes every FMI call. */
int fmu_allowed_logged(fmuInstance *c, const char *function, int states);
static inline int fmu_allowed(fmuInstance *c, const char *function, int states) {
    if (c != NULL && c->magic == FMU_INSTANCE_MAGIC && !c->logging_on && (c->state & states))
        return 1;
    return fmu_allowed_logged(c, function, states);
}

/* Name of a machine state, for messages. */
const char *fmu_state_name(fmuMachineState s);

/* Whether s is one of the machine states. */
int fmu_is_machine_state(int s);

/* Validates one numeric value of variable i (finite, in its declared range, integral for
 * Integers, 0 or 1 for Booleans): the single check of every value that enters an instance,
 * by a set call or by a restored state. Logs (prefixed with function) and returns 0 if the
 * value is refused. */
int fmu_check_value(fmuInstance *c, const char *function, int i, double value);

/* Whether every Real output and local variable in v is finite (call after
 * fmu_update_outputs): 0 if so, else non-zero with a message naming the first that is not,
 * logged with `status` (fmi2Error in Model Exchange, fmi2Discard after a Co-Simulation step). */
int fmu_check_outputs(fmuInstance *c, const char *function, fmi2Status status);

#endif /* FMU_CALLS_H */
