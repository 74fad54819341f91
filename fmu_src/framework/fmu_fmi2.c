/* FMI 2.0 Co-Simulation functions of the generic framework: life cycle, call-sequence state
 * machine, logging, table-driven get/set, doStep and the unsupported optional functions.
 * Knows nothing of the model beyond fmu_model.h and the generated model_variables.h. */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_calls.h"
#include "fmu_inputs.h"

static const fmuVariable fmu_variables[] = FMU_VARIABLE_TABLE;
#define N_VARS ((int)(sizeof(fmu_variables) / sizeof(fmu_variables[0])))

#define LOG_CALL(c, ...) fmu_log((c), fmi2OK, FMU_LOG_logCalls, __VA_ARGS__)

/* ---- values ------------------------------------------------------------------------------ */
static char *copy_string(const char *s) {
    size_t n = strlen(s) + 1;
    char *copy = (char *)malloc(n);
    if (copy) memcpy(copy, s, n);
    return copy;
}

/* The lookup index: slot[type * (max_vr + 1) + vr] is the variable's index in vars (the low
 * SLOT_INDEX bits) with what the get and set calls need to know of it (the bits above), or
 * -1. Value references of a generated table are small (checked at instantiation), so a direct
 * table is a few KiB; the set/get calls of a co-simulation master are hot, and one load per
 * value reference gives them the index and the variable's properties without touching its
 * (large) fmuVariable. */
#define FMU_N_TYPES 4
#define FMU_MAX_INDEXED_VR 65535u
#define SLOT_INDEX 0xffff
#define SLOT_COMPUTED (1 << 16)   /* output, local, calculated parameter: outputs needed */
#define SLOT_CHECKED (1 << 17)    /* a Real whose finiteness a get checks ... */
#define SLOT_VERIFIED (1 << 18)   /* ... unless fmu_check_outputs passed (outputs_valid 2) */
#define SLOT_PLAIN_INPUT (1 << 19) /* an input that is not the tolerance: stored plainly */
#define SLOT_SETTABLE_SHIFT 20    /* the machine states (8 bits) in which it may be set */
#define SLOT_CONTINUOUS_INPUT (1 << 28) /* a continuous input: it may be given a slope */

static int settable_in_state(const fmuVariable *var, fmuMachineState state);

static int slot_entry(int i, const fmuVariable *var) {
    int entry = i, s;
    const int given = var->causality == FMU_PARAMETER || var->causality == FMU_INPUT;
    if (var->causality == FMU_OUTPUT || var->causality == FMU_LOCAL ||
        var->causality == FMU_CALCULATEDPARAMETER)
        entry |= SLOT_COMPUTED;
    /* A parameter's or input's value is finite: its start value (tested here) and every value
     * that enters later (fmu_check_value of set calls and foreign states) are. */
    if (var->type == FMU_REAL && !(given && isfinite(var->start))) {
        entry |= SLOT_CHECKED;
        if (var->causality == FMU_OUTPUT || var->causality == FMU_LOCAL) entry |= SLOT_VERIFIED;
    }
    if (var->causality == FMU_INPUT && i != fmu_model.tolerance_index) entry |= SLOT_PLAIN_INPUT;
    if (var->causality == FMU_INPUT && var->variability == FMU_CONTINUOUS)
        entry |= SLOT_CONTINUOUS_INPUT;
    for (s = 0; s < 8; s++)
        if (settable_in_state(var, (fmuMachineState)(1 << s)))
            entry |= 1 << (SLOT_SETTABLE_SHIFT + s);
    return entry;
}

/* Where the value ranges follow the lookup table in its allocation: per variable its min and
 * max (-inf, +inf where none is declared), 16 bytes instead of the fmuVariable a set call
 * would read them from. */
static size_t ranges_offset(unsigned max_vr) {
    size_t bytes = (size_t)FMU_N_TYPES * ((size_t)max_vr + 1) * sizeof(int);
    return (bytes + 15) / 16 * 16;
}

static const double *value_ranges(const fmuInstance *c) {
    return (const double *)(const void *)((const char *)c->slot + ranges_offset(c->max_vr));
}

static int index_references(fmuInstance *c) {
    unsigned max_vr = 0;
    size_t k, n;
    double *range;
    int i;
    if (c->n_vars > SLOT_INDEX) return 0;
    for (i = 0; i < c->n_vars; i++)
        if (c->vars[i].vr > max_vr) max_vr = c->vars[i].vr;
    if (max_vr > FMU_MAX_INDEXED_VR) return 0;
    c->max_vr = max_vr;
    n = (size_t)FMU_N_TYPES * ((size_t)max_vr + 1);
    c->slot = (int *)malloc(ranges_offset(max_vr) + 2 * sizeof(double) * (size_t)c->n_vars);
    if (c->slot == NULL) return 0;
    for (k = 0; k < n; k++) c->slot[k] = -1;
    range = (double *)(void *)((char *)c->slot + ranges_offset(max_vr));
    for (i = 0; i < c->n_vars; i++) {
        const fmuVariable *var = &c->vars[i];
        c->slot[(size_t)var->type * (max_vr + 1) + var->vr] = slot_entry(i, var);
        range[2 * i] = var->has_min ? var->min : -INFINITY;
        range[2 * i + 1] = var->has_max ? var->max : INFINITY;
    }
    return 1;
}

/* The slot entry of (vr, type), or -1. */
static int find_entry(const fmuInstance *c, fmi2ValueReference vr, fmuType type) {
    if (vr > c->max_vr) return -1;
    return c->slot[(size_t)type * (c->max_vr + 1) + vr];
}

static int find_variable(const fmuInstance *c, fmi2ValueReference vr, fmuType type) {
    int entry = find_entry(c, vr, type);
    return entry < 0 ? -1 : entry & SLOT_INDEX;
}

int fmu_resolved(const fmuInstance *c, const int *ix, const fmi2ValueReference vr[],
                    size_t k, fmuType type) {
    return ix ? ix[k] : find_variable(c, vr[k], type);
}

int fmu_continuous_inputs(const fmuInstance *c, const fmi2ValueReference vr[], size_t nvr,
                          int *ix) {
    const unsigned max_vr = c->max_vr;
    const int *slot = c->slot + (size_t)FMU_REAL * (max_vr + 1);
    size_t k;
    for (k = 0; k < nvr; k++) {
        int entry = vr[k] > max_vr ? -1 : slot[vr[k]];
        if (entry < 0 || !(entry & SLOT_CONTINUOUS_INPUT)) return 0;
        ix[k] = entry & SLOT_INDEX;
    }
    return 1;
}

/* A new identity of the parameter values (fmu_instance.h, param_gen). */
static void new_parameters(fmuInstance *c) { c->param_gen = ++c->param_counter; }

static const char *type_name(fmuType type) {
    switch (type) {
        case FMU_REAL: return "Real";
        case FMU_INTEGER: return "Integer";
        case FMU_BOOLEAN: return "Boolean";
        case FMU_STRING: return "String";
    }
    return "?";
}

/* Start values everywhere; time, state and solver back to their initial values. */
static int reset_values(fmuInstance *c) {
    int i, ok = 1;
    for (i = 0; i < c->n_vars; i++) {
        c->v[i] = c->vars[i].start;
        free(c->s[i]);
        c->s[i] = NULL;
        if (c->vars[i].type == FMU_STRING) {
            c->s[i] = copy_string(c->vars[i].start_string ? c->vars[i].start_string : "");
            ok = ok && c->s[i];
        }
    }
    c->t0 = c->t = 0.0;
    c->tolerance_defined = c->tolerance_set = 0;
    c->tolerance = FMU_DEFAULT_TOLERANCE;
    memset(c->y, 0, sizeof(double) * (size_t)fmu_model.n_states);
    memset(c->modes, 0, sizeof(int) * (size_t)(fmu_model.n_modes > 0 ? fmu_model.n_modes : 1));
    memset(c->work, 0, fmu_model.work_size > 0 ? fmu_model.work_size : 1);
    c->integ.h = 0.0;
    memset(c->input_slope, 0, sizeof(double) * (size_t)c->n_vars);
    c->n_sloped = 0;
    c->prepared = c->initialised = c->outputs_valid = c->inputs_applied = 0;
    new_parameters(c);
    return ok;
}

static double relative_tolerance(const fmuInstance *c) {
    const int ix = fmu_model.tolerance_index;
    if (ix >= 0 && (c->tolerance_set || !c->tolerance_defined)) return c->v[ix];
    return c->tolerance_defined ? c->tolerance : FMU_DEFAULT_TOLERANCE;
}

int fmu_refresh(fmuInstance *c, const char *function) {
    if (!c->prepared) {
        if (fmu_model.check_parameters(c->v, c->msg, sizeof(c->msg))) {
            LOG_ERROR(c, "%s: %s", function, c->msg);
            return 1;
        }
        fmu_model.prepare(c->work, c->v);
        if (fmu_model.set_start_time) fmu_model.set_start_time(c->work, c->t0);
        c->prepared = 1;
        c->inputs_applied = 0;
    }
    if (!c->inputs_applied) {
        if (fmu_model.set_inputs(c->work, c->v, c->msg, sizeof(c->msg))) {
            LOG_ERROR(c, "%s: %s", function, c->msg);
            return 1;
        }
        c->inputs_applied = 1;
    }
    c->integ.rtol = relative_tolerance(c);
    c->integ.method = fmu_integrator_method(
        fmu_model.integrator ? fmu_model.integrator(c->v) : FMU_RK_DOPRI5, c->integ.rtol);
    return 0;
}

/* In initialization mode: the initial state from the current parameters and inputs. */
int fmu_ensure_initial_state(fmuInstance *c, const char *function) {
    if (fmu_refresh(c, function)) return 1;
    if (!c->initialised) {
        fmu_model.initial_state(c->work, c->t0, c->y);
        fmu_model.initial_modes(c->work, 0.0, c->y, c->modes);
        c->t = c->t0;
        c->integ.h = 0.0;
        c->initialised = 1;
        c->outputs_valid = 0;
    }
    return 0;
}

int fmu_update_outputs(fmuInstance *c, const char *function) {
    if (c->state == FMU_STATE_INIT_MODE) {
        if (fmu_ensure_initial_state(c, function)) return 1;
    }
    if (!c->outputs_valid) {
        if (fmu_refresh(c, function)) return 1;
        fmu_model.outputs(c->work, c->t - c->t0, c->y, c->modes, c->v);
        fmu_state_outputs(c);
        c->outputs_valid = 1;
    }
    return 0;
}

/* ---- common functions ---------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

static void free_instance(fmuInstance *c) {
    int i;
    if (c == NULL) return;
    fmu_free_all_states(c);
    if (c->s)
        for (i = 0; i < c->n_vars; i++) free(c->s[i]);
    free(c->s);
    free(c->v);
    free(c->y);
    free(c->dy);
    free(c->input_slope);
    free(c->sloped_ix);
    free(c->modes);
    free(c->work);
    free(c->category_on);
    free(c->slot);
    free(c->instance_name);
    fmu_integrator_free(&c->integ);
    c->magic = 0;
    free(c);
}

/* An error of fmi2Instantiate, before there is an instance to log through. The texts hold
 * no '%', so they are passed as the message format with no arguments, as fmu_log does. */
static void instantiate_error(fmi2CallbackLogger logger, fmi2ComponentEnvironment env,
                              const char *name, const char *text) {
    if (logger) logger(env, name, fmi2Error, fmu_log_category_names[FMU_LOG_logStatusError],
                       text);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    fmi2ComponentEnvironment env = functions ? functions->componentEnvironment : NULL;
    const char *name = (instanceName && instanceName[0]) ? instanceName : "?";
    fmuInstance *c;
    int i, ok;
    (void)fmuResourceLocation;
    (void)visible;
    if (instanceName == NULL || instanceName[0] == '\0') {
        instantiate_error(logger, env, name, "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && !(fmuType == fmi2ModelExchange && FMU_N_STATES > 0)) {
        instantiate_error(logger, env, name, FMU_N_STATES > 0
                          ? "fmi2Instantiate: fmuType must be fmi2ModelExchange or fmi2CoSimulation"
                          : "fmi2Instantiate: " FMU_MODEL_IDENTIFIER " supports only "
                            "Co-Simulation (fmi2CoSimulation)");
        return NULL;
    }
    if (FMU_N_STATES > 0 && (FMU_N_STATES != fmu_model.n_states ||
                             FMU_N_EVENT_INDICATORS != fmu_model.n_switches)) {
        instantiate_error(logger, env, name, "fmi2Instantiate: the variable table's states or "
                          "event indicators do not match the model (build error)");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, FMU_GUID) != 0) {
        instantiate_error(logger, env, name,
                          "fmi2Instantiate: GUID does not match this binary's " FMU_GUID);
        return NULL;
    }
    c = (fmuInstance *)calloc(1, sizeof(fmuInstance));
    if (c == NULL) {
        instantiate_error(logger, env, name, "fmi2Instantiate: out of memory");
        return NULL;
    }
    c->magic = FMU_INSTANCE_MAGIC;
    c->model_exchange = fmuType == fmi2ModelExchange;
    c->logger = logger;
    c->env = env;
    c->n_vars = N_VARS;
    c->vars = fmu_variables;
    for (i = 0; i < N_VARS; i++)
        if (fmu_variables[i].type == FMU_STRING) c->has_strings = 1;
    c->instance_name = copy_string(instanceName);
    c->category_on = (int *)calloc((size_t)FMU_N_LOG_CATEGORIES, sizeof(int));
    c->v = (double *)calloc((size_t)N_VARS, sizeof(double));
    c->s = (char **)calloc((size_t)N_VARS, sizeof(char *));
    c->y = (double *)calloc((size_t)fmu_model.n_states, sizeof(double));
    c->modes = (int *)calloc((size_t)(fmu_model.n_modes > 0 ? fmu_model.n_modes : 1), sizeof(int));
    c->work = calloc(1, fmu_model.work_size > 0 ? fmu_model.work_size : 1);
    c->dy = (double *)calloc((size_t)(fmu_model.n_states > 0 ? fmu_model.n_states : 1),
                             sizeof(double));
    c->input_slope = (double *)calloc((size_t)N_VARS, sizeof(double));
    c->sloped_ix = (int *)calloc((size_t)N_VARS, sizeof(int));
    ok = c->instance_name && c->category_on && c->v && c->s && c->y && c->modes && c->work &&
         c->dy && c->input_slope && c->sloped_ix && index_references(c);
    ok = ok && fmu_integrator_init(&c->integ, fmu_model.n_states, fmu_model.n_modes,
                                   fmu_model.n_switches) == 0;
    ok = ok && reset_values(c);
    if (!ok) {
        instantiate_error(logger, env, name, "fmi2Instantiate: out of memory");
        free_instance(c);
        return NULL;
    }
    c->logging_on = loggingOn ? 1 : 0;
    for (i = 0; i < FMU_N_LOG_CATEGORIES; i++) c->category_on[i] = c->logging_on;
    c->state = FMU_STATE_INSTANTIATED;
    LOG_CALL(c, "fmi2Instantiate: %s (" FMU_MODEL_IDENTIFIER ", model %s)", instanceName,
             fmu_model.name);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    fmuInstance *c = (fmuInstance *)comp;
    if (c == NULL || c->magic != FMU_INSTANCE_MAGIC) return;
    LOG_CALL(c, "fmi2FreeInstance");
    free_instance(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int i, any = 0;
    fmi2Status status = fmi2OK;
    if (!fmu_allowed(c, "fmi2SetDebugLogging", FMU_ALL_STATES)) return fmi2Error;
    if (nCategories > 0 && categories == NULL) {
        LOG_ERROR(c, "fmi2SetDebugLogging: categories is NULL but nCategories = %lu",
                  (unsigned long)nCategories);
        return fmi2Error;
    }
    if (nCategories == 0) {
        for (i = 0; i < FMU_N_LOG_CATEGORIES; i++) c->category_on[i] = loggingOn ? 1 : 0;
    }
    for (k = 0; k < nCategories; k++) {
        i = categories[k] ? fmu_category_index(categories[k]) : -1;
        if (i < 0) {
            LOG_ERROR(c, "fmi2SetDebugLogging: unknown log category \"%s\"",
                      categories[k] ? categories[k] : "(null)");
            status = fmi2Error;
            continue;
        }
        c->category_on[i] = loggingOn ? 1 : 0;
    }
    for (i = 0; i < FMU_N_LOG_CATEGORIES; i++) any = any || c->category_on[i];
    c->logging_on = any;
    return status;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    fmuInstance *c = (fmuInstance *)comp;
    const int ix = fmu_model.tolerance_index;
    if (!fmu_allowed(c, "fmi2SetupExperiment", FMU_STATE_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        LOG_ERROR(c, "fmi2SetupExperiment: startTime = %g must be finite", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        LOG_ERROR(c, "fmi2SetupExperiment: stopTime = %g must not be before startTime = %g",
                  stopTime, startTime);
        return fmi2Error;
    }
    if (toleranceDefined) {
        double tol = tolerance;
        if (!(isfinite(tol) && tol > 0.0)) {
            LOG_ERROR(c, "fmi2SetupExperiment: tolerance = %g must be positive and finite", tol);
            return fmi2Error;
        }
        if (ix >= 0) {
            const fmuVariable *var = &c->vars[ix];
            if (var->has_min && tol < var->min) tol = var->min;
            if (var->has_max && tol > var->max) tol = var->max;
            if (tol != tolerance)
                fmu_log(c, fmi2Warning, FMU_LOG_logStatusWarning, "fmi2SetupExperiment: tolerance %g "
                        "limited to %g (range of parameter %s)", tolerance, tol, var->name);
        }
        c->tolerance_defined = 1;
        c->tolerance = tol;
    }
    c->t0 = c->t = startTime;
    c->prepared = 0; /* the work area holds the start time */
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!fmu_allowed(c, "fmi2EnterInitializationMode", FMU_STATE_INSTANTIATED)) return fmi2Error;
    c->state = FMU_STATE_INIT_MODE;
    c->t = c->t0;
    c->initialised = 0;
    c->outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!fmu_allowed(c, "fmi2ExitInitializationMode", FMU_STATE_INIT_MODE)) return fmi2Error;
    /* an invalid parameter set is reported and the FMU stays in initialization mode */
    if (fmu_ensure_initial_state(c, "fmi2ExitInitializationMode")) return fmi2Error;
    c->state = c->model_exchange ? FMU_STATE_EVENT_MODE : FMU_STATE_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!fmu_allowed(c, "fmi2Terminate", FMU_STATE_STEP_COMPLETE | FMU_STATE_STEP_FAILED |
                                         FMU_STATE_EVENT_MODE | FMU_STATE_CONTINUOUS_TIME_MODE))
        return fmi2Error;
    c->state = FMU_STATE_TERMINATED;
    fmu_log(c, fmi2OK, FMU_LOG_logAll, "fmi2Terminate at t = %.17g: %ld steps, %ld rejected, %ld "
            "right-hand sides, %ld mode switches", c->t, c->integ.n_steps, c->integ.n_rejected,
            c->integ.n_rhs, c->integ.n_events);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!fmu_allowed(c, "fmi2Reset", FMU_ALL_STATES)) return fmi2Error;
    if (!reset_values(c)) {
        LOG_ERROR(c, "fmi2Reset: out of memory");
        c->state = FMU_STATE_ERROR;
        return fmi2Error;
    }
    c->state = FMU_STATE_INSTANTIATED;
    return fmi2OK;
}

/* ---- get ------------------------------------------------------------------------------------ */
/* Checks the arguments of a get call and brings the outputs up to date. A Real is checked to
 * be finite unless its value cannot be anything else: a parameter or an input (slot_entry),
 * or an output or local variable after fmu_check_outputs found them all finite. */
static int begin_get(fmuInstance *c, const char *function, fmuType type,
                     const fmi2ValueReference vr[], size_t nvr, const void *value, int *ix) {
    size_t k;
    int any = 0, unverified = 0;
    unsigned max_vr;
    const int *slot;
    if (!fmu_allowed(c, function, FMU_GETTER_STATES)) return 0;
    max_vr = c->max_vr; /* hoisted: a store into ix may alias c */
    slot = c->slot + (size_t)type * (max_vr + 1);
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(c, "%s: NULL array for %lu value references", function, (unsigned long)nvr);
        return 0;
    }
    for (k = 0; k < nvr; k++) {
        int entry = vr[k] > max_vr ? -1 : slot[vr[k]];
        if (entry < 0) {
            LOG_ERROR(c, "%s: unknown value reference %u of type %s", function, vr[k],
                      type_name(type));
            return 0;
        }
        if (ix) ix[k] = entry & SLOT_INDEX;
        any |= entry;
        if ((entry & (SLOT_CHECKED | SLOT_VERIFIED)) == SLOT_CHECKED) unverified = 1;
    }
    if ((any & SLOT_COMPUTED) && fmu_update_outputs(c, function)) return 0;
    if (!(any & SLOT_CHECKED) || (!unverified && c->outputs_valid == 2)) return 1;
    /* a non-finite value is refused, never returned with fmi2OK */
    for (k = 0; k < nvr; k++) {
        int entry = slot[vr[k]], i = entry & SLOT_INDEX;
        if (!(entry & SLOT_CHECKED) || ((entry & SLOT_VERIFIED) && c->outputs_valid == 2))
            continue;
        if (!isfinite(c->v[i])) {
            LOG_ERROR(c, "%s at t = %.17g: %s = %g is not finite", function, c->t,
                      c->vars[i].name, c->v[i]);
            return 0;
        }
    }
    return 1;
}

/* A co-simulation master's usual case in one pass: after a step, every reference known and
 * every value that must be tested finite. 1: done; 0: left (with every message) to the
 * general path; -1: the outputs' evaluation failed (logged). Outputs that are
 * not up to date (inputs set since the step: an algebraic FMU evaluated within a master's
 * iteration) are computed first, as begin_get would after the same reference checks. */
static int get_real_after_step(fmuInstance *c, const fmi2ValueReference vr[], size_t nvr,
                               fmi2Real value[]) {
    unsigned max_vr;
    const int *slot;
    const double *v;
    int verified;
    size_t k;
    if (!(c != NULL && c->magic == FMU_INSTANCE_MAGIC && !c->logging_on &&
          c->state == FMU_STATE_STEP_COMPLETE && vr != NULL && value != NULL))
        return 0;
    max_vr = c->max_vr;
    slot = c->slot + (size_t)FMU_REAL * (max_vr + 1);
    if (!c->outputs_valid) {
        int any = 0;
        for (k = 0; k < nvr; k++) {
            int entry = vr[k] > max_vr ? -1 : slot[vr[k]];
            if (entry < 0) return 0;
            any |= entry;
        }
        if ((any & SLOT_COMPUTED) && fmu_update_outputs(c, "fmi2GetReal")) return -1;
    }
    v = c->v;
    verified = c->outputs_valid == 2 ? SLOT_VERIFIED : 0;
    for (k = 0; k < nvr; k++) {
        int entry = vr[k] > max_vr ? -1 : slot[vr[k]];
        double x;
        if (entry < 0) return 0;
        x = v[entry & SLOT_INDEX];
        if ((entry & SLOT_CHECKED) && !(entry & verified) && !isfinite(x)) return 0;
        value[k] = x;
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL;
    int done = get_real_after_step(c, vr, nvr, value);
    if (done) return done > 0 ? fmi2OK : fmi2Error;
    if (!begin_get(c, "fmi2GetReal", FMU_REAL, vr, nvr, value, ix)) return fmi2Error;
    for (k = 0; k < nvr; k++) value[k] = c->v[fmu_resolved(c, ix, vr, k, FMU_REAL)];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL;
    if (!begin_get(c, "fmi2GetInteger", FMU_INTEGER, vr, nvr, value, ix)) return fmi2Error;
    for (k = 0; k < nvr; k++) value[k] = (fmi2Integer)c->v[fmu_resolved(c, ix, vr, k, FMU_INTEGER)];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL;
    if (!begin_get(c, "fmi2GetBoolean", FMU_BOOLEAN, vr, nvr, value, ix)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        value[k] = c->v[fmu_resolved(c, ix, vr, k, FMU_BOOLEAN)] != 0.0 ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL;
    if (!begin_get(c, "fmi2GetString", FMU_STRING, vr, nvr, value, ix)) return fmi2Error;
    for (k = 0; k < nvr; k++) value[k] = c->s[fmu_resolved(c, ix, vr, k, FMU_STRING)];
    return fmi2OK;
}

/* ---- set ------------------------------------------------------------------------------------ */
static int settable_in_state(const fmuVariable *var, fmuMachineState state) {
    if (var->variability == FMU_CONSTANT) return 0;
    if (var->causality == FMU_INPUT) return 1;
    switch (state) {
        case FMU_STATE_INSTANTIATED:
            return var->initial == FMU_INITIAL_EXACT || var->initial == FMU_INITIAL_APPROX;
        case FMU_STATE_INIT_MODE:
            return var->initial == FMU_INITIAL_EXACT && var->causality != FMU_OUTPUT;
        case FMU_STATE_STEP_COMPLETE:
        case FMU_STATE_EVENT_MODE:
            return var->causality == FMU_PARAMETER && var->variability == FMU_TUNABLE;
        default:
            return 0;
    }
}

static const char *causality_text(const fmuVariable *var) {
    switch (var->causality) {
        case FMU_PARAMETER: return var->variability == FMU_TUNABLE ? "tunable parameter"
                                                                     : "fixed parameter";
        case FMU_CALCULATEDPARAMETER: return "calculated parameter";
        case FMU_INPUT: return "input";
        case FMU_OUTPUT: return "output";
        case FMU_LOCAL: return "local variable";
        case FMU_INDEPENDENT: return "independent variable";
    }
    return "variable";
}

/* First pass of a set call: every value reference known, settable now, and every value
 * valid. Nothing is changed unless all pass (a rejected call leaves the instance as it was).
 * *plain (if not NULL): every one is an input other than the tolerance (store_value's usual
 * case). */
int fmu_begin_set(fmuInstance *c, const char *function, fmuType type,
                     const fmi2ValueReference vr[], size_t nvr, const void *value, int *ix,
                     int *plain) {
    size_t k;
    int all = SLOT_PLAIN_INPUT;
    unsigned max_vr;
    const int *slot;
    if (!fmu_allowed(c, function, FMU_SETTER_STATES)) return 0;
    max_vr = c->max_vr; /* hoisted: a store into ix may alias c */
    slot = c->slot + (size_t)type * (max_vr + 1);
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(c, "%s: NULL array for %lu value references", function, (unsigned long)nvr);
        return 0;
    }
    for (k = 0; k < nvr; k++) {
        int entry = vr[k] > max_vr ? -1 : slot[vr[k]], i = entry & SLOT_INDEX;
        if (entry < 0) {
            LOG_ERROR(c, "%s: unknown value reference %u of type %s", function, vr[k],
                      type_name(type));
            return 0;
        }
        if (ix) ix[k] = i;
        all &= entry;
        if (!((entry >> SLOT_SETTABLE_SHIFT) & (int)c->state)) { /* settable_in_state */
            LOG_ERROR(c, "%s: %s (%s) cannot be set in state %s", function, c->vars[i].name,
                      causality_text(&c->vars[i]), fmu_state_name(c->state));
            return 0;
        }
    }
    if (plain) *plain = all != 0 && nvr > 0;
    return 1;
}

/* A value of a set call passes fmu_check_value: the usual case (a Real, finite, within its
 * range) decided here, anything else (and every message) by fmu_check_value itself. */
static int value_valid(fmuInstance *c, const char *function, int i, double value) {
    const fmuVariable *var = &c->vars[i];
    if (var->type == FMU_REAL && isfinite(value) && !(var->has_min && value < var->min) &&
        !(var->has_max && value > var->max))
        return 1;
    return fmu_check_value(c, function, i, value);
}

/* Second pass: the value is stored; dependent caches are invalidated. */
static void store_value(fmuInstance *c, int i, double value) {
    const fmuVariable *var = &c->vars[i];
    c->v[i] = value;
    c->outputs_valid = 0;
    c->inputs_applied = 0;
    if (var->causality != FMU_INPUT) {
        c->prepared = 0;
        new_parameters(c);
    }
    if (c->state & (FMU_STATE_INSTANTIATED | FMU_STATE_INIT_MODE)) c->initialised = 0;
    if (i == fmu_model.tolerance_index) c->tolerance_set = 1;
}

/* A co-simulation master's usual case in one pass: inputs (not the tolerance) set after a
 * step, every value finite and within its range. Stores them and returns 1; changes nothing
 * and returns 0 for anything else, left (with every message) to the general path. */
static int set_inputs_after_step(fmuInstance *c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Real value[]) {
    const int need = SLOT_PLAIN_INPUT | (FMU_STATE_STEP_COMPLETE << SLOT_SETTABLE_SHIFT);
    int ix[FMU_BATCH];
    unsigned max_vr;
    const int *slot;
    const double *range;
    size_t k;
    if (!(c != NULL && c->magic == FMU_INSTANCE_MAGIC && !c->logging_on &&
          c->state == FMU_STATE_STEP_COMPLETE && nvr > 0 && nvr <= FMU_BATCH && vr != NULL &&
          value != NULL))
        return 0;
    max_vr = c->max_vr;
    slot = c->slot + (size_t)FMU_REAL * (max_vr + 1);
    range = value_ranges(c);
    for (k = 0; k < nvr; k++) {
        int entry = vr[k] > max_vr ? -1 : slot[vr[k]];
        double x = value[k];
        if (entry < 0 || (entry & need) != need) return 0;
        ix[k] = entry & SLOT_INDEX;
        if (!(isfinite(x) && x >= range[2 * ix[k]] && x <= range[2 * ix[k] + 1])) return 0;
    }
    for (k = 0; k < nvr; k++) c->v[ix[k]] = value[k];
    c->outputs_valid = 0; /* store_value's effect on an input after a step */
    c->inputs_applied = 0;
    return 1;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL, plain;
    if (set_inputs_after_step(c, vr, nvr, value)) return fmi2OK;
    if (!fmu_begin_set(c, "fmi2SetReal", FMU_REAL, vr, nvr, value, ix, &plain)) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!value_valid(c, "fmi2SetReal", fmu_resolved(c, ix, vr, k, FMU_REAL), value[k]))
            return fmi2Error;
    if (!plain) {
        for (k = 0; k < nvr; k++) store_value(c, fmu_resolved(c, ix, vr, k, FMU_REAL), value[k]);
        return fmi2OK;
    }
    /* inputs only (a master's every call): store_value's effect, the flags once */
    for (k = 0; k < nvr; k++) c->v[fmu_resolved(c, ix, vr, k, FMU_REAL)] = value[k];
    c->outputs_valid = 0;
    c->inputs_applied = 0;
    if (c->state & (FMU_STATE_INSTANTIATED | FMU_STATE_INIT_MODE)) c->initialised = 0;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL;
    if (!fmu_begin_set(c, "fmi2SetInteger", FMU_INTEGER, vr, nvr, value, ix, NULL))
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (!fmu_check_value(c, "fmi2SetInteger", fmu_resolved(c, ix, vr, k, FMU_INTEGER),
                         (double)value[k]))
            return fmi2Error;
    for (k = 0; k < nvr; k++)
        store_value(c, fmu_resolved(c, ix, vr, k, FMU_INTEGER), (double)value[k]);
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL;
    if (!fmu_begin_set(c, "fmi2SetBoolean", FMU_BOOLEAN, vr, nvr, value, ix, NULL))
        return fmi2Error;
    for (k = 0; k < nvr; k++)
        store_value(c, fmu_resolved(c, ix, vr, k, FMU_BOOLEAN), value[k] ? 1.0 : 0.0);
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    fmuInstance *c = (fmuInstance *)comp;
    size_t k;
    int local[FMU_BATCH], *ix = nvr <= FMU_BATCH ? local : NULL;
    if (!fmu_begin_set(c, "fmi2SetString", FMU_STRING, vr, nvr, value, ix, NULL))
        return fmi2Error;
    for (k = 0; k < nvr; k++) {
        if (value[k] == NULL) {
            LOG_ERROR(c, "fmi2SetString: NULL string for value reference %u", vr[k]);
            return fmi2Error;
        }
    }
    for (k = 0; k < nvr; k++) {
        int i = fmu_resolved(c, ix, vr, k, FMU_STRING);
        char *copy = copy_string(value[k]);
        if (copy == NULL) {
            LOG_ERROR(c, "fmi2SetString: out of memory");
            return fmi2Error;
        }
        free(c->s[i]);
        c->s[i] = copy;
        store_value(c, i, 0.0);
    }
    return fmi2OK;
}

/* ---- unsupported optional functions --------------------------------------------------------- */
static fmi2Status unsupported(fmi2Component comp, const char *function, const char *why) {
    fmuInstance *c = (fmuInstance *)comp;
    if (c == NULL || c->magic != FMU_INSTANCE_MAGIC) return fmi2Error;
    LOG_ERROR(c, "%s is not supported by " FMU_MODEL_IDENTIFIER " (%s)", function, why);
    return fmi2Error;
}

/* fmi2GetDirectionalDerivative: fmu_jacobian.c */

/* fmi2SetRealInputDerivatives: fmu_inputs.c */

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder=0");
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return unsupported(c, "fmi2CancelStep", "canRunAsynchronuously=false: no step is ever "
                       "in progress");
}

/* ---- stepping --------------------------------------------------------------------------------- */
void fmu_event_hook(void *env, double t, int index, int direction, const int *modes) {
    fmuInstance *c = (fmuInstance *)env;
    char text[160];
    int i, used = 0;
    text[0] = '\0';
    for (i = 0; i < fmu_model.n_modes && used < (int)sizeof(text) - 16; i++)
        used += snprintf(text + used, sizeof(text) - (size_t)used, "%s%d", i ? ", " : "",
                         modes[i]);
    fmu_log(c, fmi2OK, FMU_LOG_logEvents, "t = %.17g: %s crossed %s; modes now (%s)",
            c->t0 + t,
            fmu_model.switch_name ? fmu_model.switch_name(index) : "switching function",
            direction > 0 ? "upwards" : "downwards", text);
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    fmuInstance *c = (fmuInstance *)comp;
    double t_end, tol, local;
    fmuSloped sloped;
    int failed;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!fmu_allowed(c, "fmi2DoStep", FMU_STATE_STEP_COMPLETE)) return fmi2Error;
    if (!(isfinite(communicationStepSize) && communicationStepSize > 0.0)) {
        LOG_ERROR(c, "fmi2DoStep: communicationStepSize = %g rejected: it must be positive and "
                  "finite", communicationStepSize);
        return fmi2Error;
    }
    tol = 64.0 * DBL_EPSILON * fmax(fmax(fabs(c->t), fabs(currentCommunicationPoint)),
                                    communicationStepSize);
    if (!isfinite(currentCommunicationPoint) ||
        fabs(currentCommunicationPoint - c->t) > tol) {
        LOG_ERROR(c, "fmi2DoStep: currentCommunicationPoint = %.17g rejected: the FMU is at "
                  "t = %.17g", currentCommunicationPoint, c->t);
        return fmi2Error;
    }
    t_end = currentCommunicationPoint + communicationStepSize;
    if (!(t_end > c->t)) {
        LOG_ERROR(c, "fmi2DoStep: communicationStepSize = %g is below the resolution of the "
                  "time %.17g", communicationStepSize, c->t);
        return fmi2Error;
    }
    if (fmu_refresh(c, "fmi2DoStep")) return fmi2Error;
    if (c->n_sloped > 0 && fmu_sloped_begin(c, &sloped, "fmi2DoStep", t_end - c->t))
        return fmi2Error;
    c->outputs_valid = 0;
    c->integ.t_origin = c->t0;
    local = c->t - c->t0; /* the model's time (fmu_model.h) */
    failed = fmu_integrate(&c->integ, c->n_sloped > 0 ? fmu_sloped_model() : &fmu_model,
                           c->n_sloped > 0 ? (const void *)&sloped : c->work, &local, c->y,
                           c->modes, t_end - c->t0,
                           fmu_category_enabled(c, FMU_LOG_logEvents) ? fmu_event_hook : NULL,
                           c, c->msg, sizeof(c->msg));
    if (c->n_sloped > 0 && sloped.failed && !failed) {  /* the model refused an input */
        snprintf(c->msg, sizeof(c->msg), "%s", sloped.msg);
        failed = 1;
    }
    fmu_sloped_end(c, c->t0 + local);
    if (failed) {
        c->t = c->t0 + local;
        fmu_log(c, fmi2Discard, FMU_LOG_logStatusDiscard, "fmi2DoStep from t = %.17g to %.17g "
                "stopped at t = %.17g: %s", currentCommunicationPoint, t_end, c->t, c->msg);
        c->state = FMU_STATE_STEP_FAILED;
        return fmi2Discard;
    }
    c->t = t_end;
    /* the outputs at the end of the step (kept for the getters): a non-finite one discards it */
    if (fmu_update_outputs(c, "fmi2DoStep") || fmu_check_outputs(c, "fmi2DoStep", fmi2Discard)) {
        c->state = FMU_STATE_STEP_FAILED;
        return fmi2Discard;
    }
    return fmi2OK;
}

/* ---- status ------------------------------------------------------------------------------------ */
static fmi2Status status_unavailable(fmuInstance *c, const char *function, int kind) {
    fmu_log(c, fmi2Discard, FMU_LOG_logStatusDiscard, "%s: status kind %d is not available "
            "(steps are synchronous)", function, kind);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    fmuInstance *c = (fmuInstance *)comp;
    (void)value;
    if (!fmu_allowed(c, "fmi2GetStatus", FMU_STATUS_STATES)) return fmi2Error;
    return status_unavailable(c, "fmi2GetStatus", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!fmu_allowed(c, "fmi2GetRealStatus", FMU_STATUS_STATES)) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = c->t;
        return fmi2OK;
    }
    return status_unavailable(c, "fmi2GetRealStatus", (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    fmuInstance *c = (fmuInstance *)comp;
    (void)value;
    if (!fmu_allowed(c, "fmi2GetIntegerStatus", FMU_STATUS_STATES)) return fmi2Error;
    return status_unavailable(c, "fmi2GetIntegerStatus", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!fmu_allowed(c, "fmi2GetBooleanStatus", FMU_STATUS_STATES)) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False; /* the slave never asks to end the simulation */
        return fmi2OK;
    }
    return status_unavailable(c, "fmi2GetBooleanStatus", (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    fmuInstance *c = (fmuInstance *)comp;
    (void)value;
    if (!fmu_allowed(c, "fmi2GetStringStatus", FMU_STATUS_STATES)) return fmi2Error;
    return status_unavailable(c, "fmi2GetStringStatus", (int)s);
}
