/* TickCounter: a hand-written Model Exchange FMU (not the project's C framework), the test of
 * Integer and Boolean connections in `--mode me` (tests/drivetrain/test_strong_discrete.py).
 * Compiled as FMI 2.0, or as FMI 3.0 with -DFMI3 (modelDescription3.xml).
 *
 * Time events at t_k = phase + k period (k = 0, 1, ...): at each, when the Boolean input
 * `enable` is true, the Integer output `count` grows by the Integer input `inc`; the Boolean
 * output `odd` is count's parity. One continuous state, y' = count (the Real output y), so the
 * Real side sees every discrete change. A String output `label` ("even"/"odd") and a String
 * input `tag` (kept, unused) are there for the refusal of String connections. Discrete inputs
 * are taken only in event mode, as FMI allows them to be set. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef FMI3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#endif

#define TOKEN "{6f0c5a4e-tick-counter-0001}"

enum { VR_PERIOD, VR_PHASE, VR_INC, VR_ENABLE, VR_COUNT, VR_ODD, VR_Y, VR_DER_Y, VR_LABEL, VR_TAG,
       VR_TIME = 100 /* FMI 3.0's independent variable */ };

typedef void Logger(void *env, const char *message);

typedef struct {
    Logger *log;
    void *env;
    double time, period, phase, y;
    int inc, enable, count, ticks;
    char tag[64];
} Counter;

static Counter *counter_new(Logger *log, void *env) {
    Counter *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->log = log;
    c->env = env;
    c->period = 0.01;
    c->phase = 0.01;
    c->inc = 1;
    c->enable = 1;
    return c;
}

/* 0 OK, 1 error (logged) */
static int refuse(Counter *c, const char *text) {
    if (c->log) c->log(c->env, text);
    return 1;
}

static double next_tick(const Counter *c) { return c->phase + c->ticks * c->period; }

static int check_start(Counter *c) {
    return c->period > 0.0 ? 0 : refuse(c, "period must be positive");
}

static void skip_past_ticks(Counter *c) { /* ticks before the start are not counted */
    while (next_tick(c) < c->time) c->ticks++;
}

/* The discrete update at the current time: the due tick; the next tick's time. */
static double update(Counter *c) {
    double tick = next_tick(c);
    if (c->time >= tick - 1e-12 * fmax(1.0, fabs(tick))) {
        if (c->enable) c->count += c->inc;
        c->ticks++;
    }
    return next_tick(c);
}

static void reset(Counter *c) {
    c->y = 0.0;
    c->count = c->ticks = 0;
}

static int get_real(Counter *c, unsigned vr, double *v) {
    switch (vr) {
        case VR_PERIOD: *v = c->period; return 0;
        case VR_PHASE: *v = c->phase; return 0;
        case VR_Y: *v = c->y; return 0;
        case VR_DER_Y: *v = c->count; return 0;
        case VR_TIME: *v = c->time; return 0;
        default: return refuse(c, "get Real: unknown value reference");
    }
}
static int set_real(Counter *c, unsigned vr, double v) {
    switch (vr) {
        case VR_PERIOD: c->period = v; return 0;
        case VR_PHASE: c->phase = v; return 0;
        default: return refuse(c, "set Real: not settable");
    }
}
static int get_integer(Counter *c, unsigned vr, int *v) {
    switch (vr) {
        case VR_INC: *v = c->inc; return 0;
        case VR_COUNT: *v = c->count; return 0;
        default: return refuse(c, "get Integer: unknown value reference");
    }
}
static int set_integer(Counter *c, unsigned vr, int v) {
    if (vr != VR_INC || v < 0 || v > 1000) return refuse(c, "set Integer: only inc, in [0, 1000]");
    c->inc = v;
    return 0;
}
static int get_boolean(Counter *c, unsigned vr, int *v) {
    switch (vr) {
        case VR_ENABLE: *v = c->enable; return 0;
        case VR_ODD: *v = (c->count % 2) != 0; return 0;
        default: return refuse(c, "get Boolean: unknown value reference");
    }
}
static int set_boolean(Counter *c, unsigned vr, int v) {
    if (vr != VR_ENABLE) return refuse(c, "set Boolean: only enable");
    c->enable = v != 0;
    return 0;
}
static int get_string(Counter *c, unsigned vr, const char **v) {
    switch (vr) {
        case VR_LABEL: *v = c->count % 2 ? "odd" : "even"; return 0;
        case VR_TAG: *v = c->tag; return 0;
        default: return refuse(c, "get String: unknown value reference");
    }
}
static int set_string(Counter *c, unsigned vr, const char *v) {
    if (vr != VR_TAG || !v) return refuse(c, "set String: only tag");
    snprintf(c->tag, sizeof c->tag, "%s", v);
    return 0;
}
static int one_state(Counter *c, size_t n) {
    return n == 1 ? 0 : refuse(c, "a state vector of other than 1");
}

/* Every array call: each element through its scalar function, the first error returned. */
#define EACH(call) \
    for (size_t i = 0; i < n; i++) \
        if (call) return ERROR; \
    return OK

#ifdef FMI3
/* ---- FMI 3.0 Model Exchange ---- */
#define OK fmi3OK
#define ERROR fmi3Error
typedef struct {
    Counter core; /* first: an fmi3Instance is a Counter too */
    fmi3LogMessageCallback message;
    fmi3InstanceEnvironment environment;
} Instance3;

static void logger3(void *env, const char *text) {
    Instance3 *m = env;
    if (m->message) m->message(m->environment, fmi3Error, "error", text);
}

#define C ((Counter *)instance)
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n,
                               const fmi3String categories[]) {
    (void)instance, (void)on, (void)n, (void)categories;
    return fmi3OK;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token,
                                          fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean logging,
                                          fmi3InstanceEnvironment environment,
                                          fmi3LogMessageCallback message) {
    (void)name, (void)resources, (void)visible, (void)logging;
    if (!token || strcmp(token, TOKEN)) return NULL;
    Instance3 *m = calloc(1, sizeof *m);
    if (!m) return NULL;
    Counter *core = counter_new(logger3, m);
    if (!core) {
        free(m);
        return NULL;
    }
    m->core = *core;
    free(core);
    m->message = message;
    m->environment = environment;
    return m;
}
void fmi3FreeInstance(fmi3Instance instance) { free(instance); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tol_defined,
                                       fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stop_defined, fmi3Float64 stop) {
    (void)tol_defined, (void)tol, (void)stop_defined, (void)stop;
    C->time = start;
    return check_start(C) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    skip_past_ticks(C);
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance instance) {
    reset(C);
    return fmi3OK;
}
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 v[], size_t nv) {
    (void)nv;
    EACH(get_real(C, vr[i], v + i));
}
fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 v[], size_t nv) {
    (void)nv;
    EACH(set_real(C, vr[i], v[i]));
}
fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        fmi3Int32 v[], size_t nv) {
    (void)nv;
    EACH(get_integer(C, vr[i], v + i));
}
fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                        const fmi3Int32 v[], size_t nv) {
    (void)nv;
    EACH(set_integer(C, vr[i], v[i]));
}
fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          fmi3Boolean v[], size_t nv) {
    (void)nv;
    for (size_t i = 0; i < n; i++) {
        int b = 0;
        if (get_boolean(C, vr[i], &b)) return fmi3Error;
        v[i] = b != 0;
    }
    return fmi3OK;
}
fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                          const fmi3Boolean v[], size_t nv) {
    (void)nv;
    EACH(set_boolean(C, vr[i], v[i]));
}
fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                         fmi3String v[], size_t nv) {
    (void)nv;
    EACH(get_string(C, vr[i], v + i));
}
fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                         const fmi3String v[], size_t nv) {
    (void)nv;
    EACH(set_string(C, vr[i], v[i]));
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *again,
                                    fmi3Boolean *terminate, fmi3Boolean *nominals,
                                    fmi3Boolean *values, fmi3Boolean *defined,
                                    fmi3Float64 *next) {
    *next = update(C);
    *again = *terminate = *nominals = *values = fmi3False;
    *defined = fmi3True;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean no_set_prior,
                                       fmi3Boolean *enter, fmi3Boolean *terminate) {
    (void)instance, (void)no_set_prior;
    *enter = *terminate = fmi3False;
    return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 t) {
    C->time = t;
    return fmi3OK;
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t n) {
    if (one_state(C, n)) return fmi3Error;
    C->y = x[0];
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n) {
    if (one_state(C, n)) return fmi3Error;
    x[0] = C->y;
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[],
                                             size_t n) {
    if (one_state(C, n)) return fmi3Error;
    dx[0] = C->count;
    return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n) {
    if (one_state(C, n)) return fmi3Error;
    x[0] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t n) {
    (void)z;
    return n ? (refuse(C, "no event indicators"), fmi3Error) : fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    (void)instance;
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    (void)instance;
    *n = 1;
    return fmi3OK;
}
/* Everything else of FMI 3.0 (every FMU exports every function): refused. */
static fmi3Status unsupported(fmi3Instance instance, const char *what) {
    refuse(C, what);
    return fmi3Error;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    return unsupported(instance, "fmi3ActivateModelPartition");
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t
                                   size, fmi3FMUState* FMUState) {
    return unsupported(instance, "fmi3DeserializeFMUState");
}
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64
                      communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    return unsupported(instance, "fmi3DoStep");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode");
}
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode");
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    return unsupported(instance, "fmi3FreeFMUState");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t
                                    nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64
                                    sensitivity[], size_t nSensitivity) {
    return unsupported(instance, "fmi3GetAdjointDerivative");
}
fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                         nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t
                         nValues) {
    return unsupported(instance, "fmi3GetBinary");
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                        nValueReferences, fmi3Clock values[]) {
    return unsupported(instance, "fmi3GetClock");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t
                                        nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    return unsupported(instance, "fmi3GetFMUState");
}
fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                          nValueReferences, fmi3Float32 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetFloat32");
}
fmi3Status fmi3GetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                        nValueReferences, fmi3Int16 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetInt16");
}
fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                        nValueReferences, fmi3Int64 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetInt64");
}
fmi3Status fmi3GetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                       nValueReferences, fmi3Int8 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetInt8");
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference
                                  valueReferences[], size_t nValueReferences, fmi3Float64
                                  intervals[], fmi3IntervalQualifier qualifiers[]) {
    return unsupported(instance, "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference
                                   valueReferences[], size_t nValueReferences, fmi3UInt64
                                   counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier
                                   qualifiers[]) {
    return unsupported(instance, "fmi3GetIntervalFraction");
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference
                                               valueReference, size_t* nDependencies) {
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference
                                    valueReferences[], size_t nValueReferences, const fmi3Int32
                                    orders[], fmi3Float64 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetOutputDerivatives");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    return unsupported(instance, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64
                                resolutions[]) {
    return unsupported(instance, "fmi3GetShiftFraction");
}
fmi3Status fmi3GetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                         nValueReferences, fmi3UInt16 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetUInt16");
}
fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                         nValueReferences, fmi3UInt32 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetUInt32");
}
fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                         nValueReferences, fmi3UInt64 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetUInt64");
}
fmi3Status fmi3GetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                        nValueReferences, fmi3UInt8 values[], size_t nValues) {
    return unsupported(instance, "fmi3GetUInt8");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t
                                       elementIndicesOfDependent[], fmi3ValueReference
                                       independents[], size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    return unsupported(instance, "fmi3GetVariableDependencies");
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean
                                         loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean
                                         earlyReturnAllowed, const fmi3ValueReference
                                         requiredIntermediateVariables[], size_t
                                         nRequiredIntermediateVariables, fmi3InstanceEnvironment
                                         instanceEnvironment, fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    return NULL;
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String
                                               instantiationToken, fmi3String resourcePath,
                                               fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    return NULL;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte
                                 serializedState[], size_t size) {
    return unsupported(instance, "fmi3SerializeFMUState");
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                         nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues) {
    return unsupported(instance, "fmi3SetBinary");
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                        nValueReferences, const fmi3Clock values[]) {
    return unsupported(instance, "fmi3SetClock");
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return unsupported(instance, "fmi3SetFMUState");
}
fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                          nValueReferences, const fmi3Float32 values[], size_t nValues) {
    return unsupported(instance, "fmi3SetFloat32");
}
fmi3Status fmi3SetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                        nValueReferences, const fmi3Int16 values[], size_t nValues) {
    return unsupported(instance, "fmi3SetInt16");
}
fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                        nValueReferences, const fmi3Int64 values[], size_t nValues) {
    return unsupported(instance, "fmi3SetInt64");
}
fmi3Status fmi3SetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                       nValueReferences, const fmi3Int8 values[], size_t nValues) {
    return unsupported(instance, "fmi3SetInt8");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference
                                  valueReferences[], size_t nValueReferences, const fmi3Float64
                                  intervals[]) {
    return unsupported(instance, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference
                                   valueReferences[], size_t nValueReferences, const fmi3UInt64
                                   counters[], const fmi3UInt64 resolutions[]) {
    return unsupported(instance, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    return unsupported(instance, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const
                                fmi3UInt64 resolutions[]) {
    return unsupported(instance, "fmi3SetShiftFraction");
}
fmi3Status fmi3SetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                         nValueReferences, const fmi3UInt16 values[], size_t nValues) {
    return unsupported(instance, "fmi3SetUInt16");
}
fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                         nValueReferences, const fmi3UInt32 values[], size_t nValues) {
    return unsupported(instance, "fmi3SetUInt32");
}
fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                         nValueReferences, const fmi3UInt64 values[], size_t nValues) {
    return unsupported(instance, "fmi3SetUInt64");
}
fmi3Status fmi3SetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t
                        nValueReferences, const fmi3UInt8 values[], size_t nValues) {
    return unsupported(instance, "fmi3SetUInt8");
}
#undef C

#else
/* ---- FMI 2.0 Model Exchange ---- */
#define OK fmi2OK
#define ERROR fmi2Error
typedef struct {
    Counter core; /* first: an fmi2Component is a Counter too */
    fmi2CallbackFunctions callbacks;
} Instance2;

static void logger2(void *env, const char *text) {
    Instance2 *m = env;
    if (m->callbacks.logger)
        m->callbacks.logger(m->callbacks.componentEnvironment, "TickCounter", fmi2Error,
                            "error", "%s", text);
}

#define C ((Counter *)c)
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c, (void)on, (void)n, (void)cat;
    return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)name, (void)resources, (void)visible, (void)logging;
    if (type != fmi2ModelExchange || !guid || strcmp(guid, TOKEN) || !functions) return NULL;
    Instance2 *m = calloc(1, sizeof *m);
    if (!m) return NULL;
    Counter *core = counter_new(logger2, m);
    if (!core) {
        free(m);
        return NULL;
    }
    m->core = *core;
    free(core);
    m->callbacks = *functions;
    return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined, (void)tol, (void)stop_defined, (void)stop;
    C->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return check_start(C) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    skip_past_ticks(C);
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    reset(C);
    return fmi2OK;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    EACH(get_real(C, vr[i], v + i));
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    EACH(set_real(C, vr[i], v[i]));
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    EACH(get_integer(C, vr[i], v + i));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    EACH(set_integer(C, vr[i], v[i]));
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) {
    EACH(get_boolean(C, vr[i], v + i));
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) {
    EACH(set_boolean(C, vr[i], v[i]));
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    EACH(get_string(C, vr[i], v + i));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    EACH(set_string(C, vr[i], v[i]));
}

#define UNSUPPORTED(what)       \
    do {                        \
        refuse(C, what " is not supported"); \
        return fmi2Error;       \
    } while (0)
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED("FMU state"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; UNSUPPORTED("FMU state"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED("FMU state"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s, (void)n;
    UNSUPPORTED("FMU state");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s, (void)b, (void)n;
    UNSUPPORTED("FMU state");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) {
    (void)s, (void)b, (void)n;
    UNSUPPORTED("FMU state");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    UNSUPPORTED("directional derivatives");
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    memset(info, 0, sizeof *info);
    info->nextEventTime = update(C);
    info->nextEventTimeDefined = fmi2True;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean no_set_prior,
                                       fmi2Boolean *enter, fmi2Boolean *terminate) {
    (void)c, (void)no_set_prior;
    *enter = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    C->time = t;
    return fmi2OK;
}
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    if (one_state(C, n)) return fmi2Error;
    C->y = x[0];
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    if (one_state(C, n)) return fmi2Error;
    dx[0] = C->count;
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    (void)z;
    if (n) UNSUPPORTED("event indicators");
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (one_state(C, n)) return fmi2Error;
    x[0] = C->y;
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (one_state(C, n)) return fmi2Error;
    x[0] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation entry points, which fmpy's loader also looks up: not supported ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)vr, (void)n, (void)order, (void)v;
    UNSUPPORTED("Co-Simulation");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)vr, (void)n, (void)order, (void)v;
    UNSUPPORTED("Co-Simulation");
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    (void)t, (void)h, (void)no_set_prior;
    UNSUPPORTED("Co-Simulation");
}
fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED("Co-Simulation"); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k, (void)v;
    UNSUPPORTED("Co-Simulation");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)k, (void)v;
    UNSUPPORTED("Co-Simulation");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)k, (void)v;
    UNSUPPORTED("Co-Simulation");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)k, (void)v;
    UNSUPPORTED("Co-Simulation");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)k, (void)v;
    UNSUPPORTED("Co-Simulation");
}
#undef C
#endif
