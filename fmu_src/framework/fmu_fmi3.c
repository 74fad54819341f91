/* FMI 3.0 Co-Simulation and Model Exchange on the FMI 2.0 framework.
 *
 * FMI 3.0 asks nothing of the gear models that FMI 2.0 does not, so every fmi3 function
 * translates its arguments and calls the FMI 2.0 function of the same meaning (fmu_fmi2.c,
 * fmu_me2.c, fmu_state.c), which does the call-sequence and value checks: one implementation
 * of the state machine, two interfaces. What FMI 3.0 adds:
 * - fmi3EnterInitializationMode carries the experiment (fmi2SetupExperiment);
 * - the independent variable `time` and the event indicators are variables (value references
 *   FMU_FMI3_TIME_VR and FMU_FMI3_INDICATOR_VR0 + i, reserved above 2^31; read-only);
 * - Co-Simulation without event mode and without early return (hasEventMode = false,
 *   canReturnEarlyAfterIntermediateUpdate = false): the internal integrator locates and handles
 *   every contact event inside fmi3DoStep, and a switch changes no variable discontinuously
 *   that an importer would need to see at the event itself (the continuous states do not jump;
 *   only `contact` and the friction direction change), so event mode would only cost calls;
 * - the log callback has no instance name and takes the message as plain text.
 * The types, the statuses and the numbering of fmi3Status and fmi2Status agree (OK, Warning,
 * Discard, Error, Fatal), so statuses pass through unchanged. */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_calls.h"

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    const char *caller; /* the FMI 3.0 function being called (names it in the log) */
} Fmi3Bridge;

#define S(status) ((fmi3Status)(status))

/* FMI 3.0 names of the FMI 2.0 types, constants and machine states that messages name. */
static const char *const fmi3_names[][2] = {
    {"fmi2Real", "fmi3Float64"}, {"fmi2Integer", "fmi3Int32"}, {"fmi2Boolean", "fmi3Boolean"},
    {"fmi2String", "fmi3String"}, {"fmi2Byte", "fmi3Byte"}, {"fmi2Status", "fmi3Status"},
    {"fmi2OK", "fmi3OK"}, {"fmi2Warning", "fmi3Warning"}, {"fmi2Discard", "fmi3Discard"},
    {"fmi2Error", "fmi3Error"}, {"fmi2Fatal", "fmi3Fatal"}, {"fmi2True", "fmi3True"},
    {"fmi2False", "fmi3False"}, {"fmi2ValueReference", "fmi3ValueReference"},
    {"fmi2FMUstate", "fmi3FMUState"}, {"fmi2ModelExchange", "Model Exchange"},
    {"fmi2CoSimulation", "Co-Simulation"}, {"fmi2eventInfo", "an output argument"},
    /* the machine states FMI 2.0 names in camel case (instantiated, terminated: as they are) */
    {"initializationMode", "Initialization Mode"}, {"stepComplete", "Step Mode"},
    {"stepFailed", "Step Mode (after a discarded step)"}, {"eventMode", "Event Mode"},
    {"continuousTimeMode", "Continuous-Time Mode"},
};

static int identifier_char(char ch) {
    return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') ||
           ch == '_';
}

/* The FMI 2.0 logger of an FMI 3.0 instance: the message is a printf format with '%' doubled
 * and no arguments (fmu_log), FMI 3.0 wants the text. The shared implementation names FMI 2.0
 * functions, types and machine states; an FMI 3.0 log speaks FMI 3.0: an FMI 2.0 function is
 * replaced by the FMI 3.0 function that was called (b->caller), the rest by fmi3_names. */
static void bridge_logger(fmi2ComponentEnvironment env, fmi2String instanceName,
                          fmi2Status status, fmi2String category, fmi2String message, ...) {
    const Fmi3Bridge *b = (const Fmi3Bridge *)env;
    char text[2048];
    size_t i, j = 0, k, n;
    (void)instanceName;
    if (b == NULL || b->log == NULL || message == NULL) return;
    for (i = 0; message[i] != '\0' && j + 1 < sizeof(text);) {
        const char *word = NULL;
        if (message[i] == '%' && message[i + 1] == '%') i++;
        if (identifier_char(message[i]) && (i == 0 || !identifier_char(message[i - 1]))) {
            for (n = 0; identifier_char(message[i + n]); n++) continue;
            for (k = 0; k < sizeof(fmi3_names) / sizeof(fmi3_names[0]) && !word; k++)
                if (strlen(fmi3_names[k][0]) == n && strncmp(message + i, fmi3_names[k][0], n) == 0)
                    word = fmi3_names[k][1];
            if (!word && n > 4 && strncmp(message + i, "fmi2", 4) == 0 && message[i + 4] >= 'A' &&
                message[i + 4] <= 'Z')
                word = b->caller ? b->caller : "fmi3 function";
            if (word) {
                for (k = 0; word[k] != '\0' && j + 1 < sizeof(text); k++) text[j++] = word[k];
                i += n;
                continue;
            }
            for (k = 0; k < n && j + 1 < sizeof(text); k++) text[j++] = message[i + k];
            i += n;
            continue;
        }
        text[j++] = message[i++];
    }
    text[j] = '\0';
    b->log(b->env, (fmi3Status)status, category, text);
}

static fmi3Instance instantiate(const char *caller, fmi3String instanceName, fmi2Type type,
                                fmi3String instantiationToken, fmi3String resourcePath,
                                fmi3Boolean visible, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment instanceEnvironment,
                                fmi3LogMessageCallback logMessage) {
    Fmi3Bridge *b = (Fmi3Bridge *)calloc(1, sizeof(Fmi3Bridge));
    fmi2CallbackFunctions functions;
    fmuInstance *c;
    if (b == NULL) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, fmu_log_category_names[FMU_LOG_logStatusError],
                       "fmi3Instantiate: out of memory");
        return NULL;
    }
    b->env = instanceEnvironment;
    b->log = logMessage;
    b->caller = caller;
    memset(&functions, 0, sizeof(functions));
    functions.logger = bridge_logger;
    functions.componentEnvironment = b;
    c = (fmuInstance *)fmi2Instantiate(instanceName, type, instantiationToken, resourcePath,
                                       &functions, visible, loggingOn);
    if (c == NULL) {
        free(b);
        return NULL;
    }
    c->fmi3 = 1;
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    return instantiate("fmi3InstantiateModelExchange", instanceName, fmi2ModelExchange,
                       instantiationToken, resourcePath,
                       visible, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)earlyReturnAllowed; /* allowed, never used: the FMU does not return early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, fmu_log_category_names[FMU_LOG_logStatusError],
                       eventModeUsed ? "fmi3InstantiateCoSimulation: eventModeUsed = true "
                                       "rejected: " FMU_MODEL_IDENTIFIER " has hasEventMode = false"
                                     : "fmi3InstantiateCoSimulation: no intermediate variables "
                                       "(intermediate update is not supported)");
        return NULL;
    }
    return instantiate("fmi3InstantiateCoSimulation", instanceName, fmi2CoSimulation,
                       instantiationToken, resourcePath,
                       visible, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, fmu_log_category_names[FMU_LOG_logStatusError],
                   "fmi3InstantiateScheduledExecution: " FMU_MODEL_IDENTIFIER " offers Model "
                   "Exchange and Co-Simulation only");
    return NULL;
}

static fmuInstance *as_instance(fmi3Instance instance) {
    fmuInstance *c = (fmuInstance *)instance;
    return c != NULL && c->magic == FMU_INSTANCE_MAGIC && c->fmi3 ? c : NULL;
}

/* The instance of a call of the FMI 3.0 function `caller`, which its log lines name. */
static fmuInstance *enter(fmi3Instance instance, const char *caller) {
    fmuInstance *c = as_instance(instance);
    if (c != NULL) ((Fmi3Bridge *)c->env)->caller = caller;
    return c;
}

void fmi3FreeInstance(fmi3Instance instance) {
    fmuInstance *c = enter(instance, "fmi3FreeInstance");
    void *bridge;
    if (c == NULL) return;
    bridge = c->env;
    fmi2FreeInstance(c);
    free(bridge);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    return S(fmi2SetDebugLogging(enter(instance, "fmi3SetDebugLogging"), loggingOn, nCategories,
                                 categories));
}

/* ---- life cycle ------------------------------------------------------------------------- */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    fmuInstance *c = enter(instance, "fmi3EnterInitializationMode");
    fmi2Status status = fmi2SetupExperiment(c, toleranceDefined, tolerance, startTime,
                                            stopTimeDefined, stopTime);
    if (status > fmi2Warning) return S(status);
    return S(fmi2EnterInitializationMode(c));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    /* Co-Simulation goes to step mode (stepComplete), Model Exchange to event mode */
    return S(fmi2ExitInitializationMode(enter(instance, "fmi3ExitInitializationMode")));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    fmuInstance *c = enter(instance, "fmi3EnterEventMode");
    if (c != NULL && !c->model_exchange) {
        LOG_ERROR(c, "fmi3EnterEventMode: Co-Simulation without event mode (hasEventMode = "
                  "false): events are handled inside fmi3DoStep");
        return fmi3Error;
    }
    return S(fmi2EnterEventMode(c));
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return S(fmi2Terminate(enter(instance, "fmi3Terminate")));
}

fmi3Status fmi3Reset(fmi3Instance instance) { return S(fmi2Reset(enter(instance, "fmi3Reset"))); }

/* ---- get and set ------------------------------------------------------------------------- */
static int is_reserved(fmi3ValueReference vr) {
    return vr == FMU_FMI3_TIME_VR ||
           (vr >= FMU_FMI3_INDICATOR_VR0 && vr < FMU_FMI3_INDICATOR_VR0 + FMU_N_EVENT_INDICATORS);
}

/* The checks of a get or set of scalars: nValues must equal nValueReferences. */
static int scalars(fmuInstance *c, const char *function, size_t nvr, size_t nValues) {
    if (c == NULL) return 0;
    if (nvr != nValues) {
        LOG_ERROR(c, "%s: nValues = %lu must equal nValueReferences = %lu (all variables are "
                  "scalars)", function, (unsigned long)nValues, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

/* time or event indicator i (reserved value references) */
static int get_reserved(fmuInstance *c, fmi3ValueReference vr, double *value) {
    double z[FMU_N_EVENT_INDICATORS > 0 ? FMU_N_EVENT_INDICATORS : 1];
    if (!fmu_allowed(c, "fmi3GetFloat64", FMU_GETTER_STATES)) return 0;
    if (vr == FMU_FMI3_TIME_VR) {
        *value = c->t;
        return 1;
    }
    if (c->state == FMU_STATE_INIT_MODE ? fmu_ensure_initial_state(c, "fmi3GetFloat64")
                                        : fmu_refresh(c, "fmi3GetFloat64"))
        return 0;
    if (fmu_me_indicators(c, "fmi3GetFloat64", z)) return 0;
    *value = z[vr - FMU_FMI3_INDICATOR_VR0];
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    fmuInstance *c = enter(instance, "fmi3GetFloat64");
    size_t k;
    int reserved = 0;
    if (!scalars(c, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (k = 0; k < nValueReferences && valueReferences && values; k++)
        reserved = reserved || is_reserved(valueReferences[k]);
    if (!reserved) return S(fmi2GetReal(c, valueReferences, nValueReferences, values));
    for (k = 0; k < nValueReferences; k++) {
        if (is_reserved(valueReferences[k])) {
            if (!get_reserved(c, valueReferences[k], &values[k])) return fmi3Error;
        } else if (fmi2GetReal(c, &valueReferences[k], 1, &values[k]) != fmi2OK) {
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    fmuInstance *c = enter(instance, "fmi3SetFloat64");
    size_t k;
    if (!scalars(c, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    for (k = 0; k < nValueReferences && valueReferences; k++) {
        if (is_reserved(valueReferences[k])) {
            LOG_ERROR(c, "fmi3SetFloat64: value reference %u (%s) cannot be set",
                      valueReferences[k], valueReferences[k] == FMU_FMI3_TIME_VR
                      ? "time, the independent variable" : "an event indicator");
            return fmi3Error;
        }
    }
    return S(fmi2SetReal(c, valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues) {
    fmuInstance *c = enter(instance, "fmi3GetInt32");
    if (!scalars(c, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    return S(fmi2GetInteger(c, valueReferences, nValueReferences, (fmi2Integer *)values));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues) {
    fmuInstance *c = enter(instance, "fmi3SetInt32");
    if (!scalars(c, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    return S(fmi2SetInteger(c, valueReferences, nValueReferences, (const fmi2Integer *)values));
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
    fmuInstance *c = enter(instance, "fmi3GetBoolean");
    fmi2Boolean *b;
    fmi2Status status;
    size_t k;
    if (!scalars(c, "fmi3GetBoolean", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences == 0 || values == NULL)
        return S(fmi2GetBoolean(c, valueReferences, nValueReferences, NULL));
    b = (fmi2Boolean *)calloc(nValueReferences, sizeof(fmi2Boolean));
    if (b == NULL) {
        LOG_ERROR(c, "fmi3GetBoolean: out of memory");
        return fmi3Error;
    }
    status = fmi2GetBoolean(c, valueReferences, nValueReferences, b);
    for (k = 0; status == fmi2OK && k < nValueReferences; k++) values[k] = b[k] != fmi2False;
    free(b);
    return S(status);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues) {
    fmuInstance *c = enter(instance, "fmi3SetBoolean");
    fmi2Boolean *b;
    fmi2Status status;
    size_t k;
    if (!scalars(c, "fmi3SetBoolean", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences == 0 || values == NULL)
        return S(fmi2SetBoolean(c, valueReferences, nValueReferences, NULL));
    b = (fmi2Boolean *)calloc(nValueReferences, sizeof(fmi2Boolean));
    if (b == NULL) {
        LOG_ERROR(c, "fmi3SetBoolean: out of memory");
        return fmi3Error;
    }
    for (k = 0; k < nValueReferences; k++) b[k] = values[k] ? fmi2True : fmi2False;
    status = fmi2SetBoolean(c, valueReferences, nValueReferences, b);
    free(b);
    return S(status);
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, fmi3String values[], size_t nValues) {
    fmuInstance *c = enter(instance, "fmi3GetString");
    if (!scalars(c, "fmi3GetString", nValueReferences, nValues)) return fmi3Error;
    return S(fmi2GetString(c, valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const fmi3String values[], size_t nValues) {
    fmuInstance *c = enter(instance, "fmi3SetString");
    if (!scalars(c, "fmi3SetString", nValueReferences, nValues)) return fmi3Error;
    return S(fmi2SetString(c, valueReferences, nValueReferences, values));
}

/* Types the variable tables do not use: only the empty call succeeds. */
static fmi3Status no_variables(fmi3Instance instance, const char *function, const char *type,
                               const fmi3ValueReference valueReferences[], size_t nvr) {
    fmuInstance *c = as_instance(instance);
    if (!fmu_allowed(c, function, FMU_ALL_STATES)) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    LOG_ERROR(c, "%s: unknown value reference %u: " FMU_MODEL_IDENTIFIER " has no %s variables",
              function, valueReferences ? valueReferences[0] : 0u, type);
    return fmi3Error;
}

#define NO_VARIABLES(Name, Type, CType)                                                     \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                             CType values[], size_t nValues) {                              \
        (void)values; (void)nValues;                                                        \
        return no_variables(instance, "fmi3Get" #Name, Type, vr, nvr);                      \
    }                                                                                       \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                             const CType values[], size_t nValues) {                        \
        (void)values; (void)nValues;                                                        \
        return no_variables(instance, "fmi3Set" #Name, Type, vr, nvr);                      \
    }
NO_VARIABLES(Float32, "Float32", fmi3Float32)
NO_VARIABLES(Int8, "Int8", fmi3Int8)
NO_VARIABLES(UInt8, "UInt8", fmi3UInt8)
NO_VARIABLES(Int16, "Int16", fmi3Int16)
NO_VARIABLES(UInt16, "UInt16", fmi3UInt16)
NO_VARIABLES(UInt32, "UInt32", fmi3UInt32)
NO_VARIABLES(Int64, "Int64", fmi3Int64)
NO_VARIABLES(UInt64, "UInt64", fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[]) {
    (void)values;
    return no_variables(instance, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[]) {
    (void)values;
    return no_variables(instance, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}

/* ---- unsupported optional functions --------------------------------------------------------- */
static fmi3Status unsupported(fmi3Instance instance, const char *function, const char *why) {
    fmuInstance *c = as_instance(instance);
    if (c == NULL) return fmi3Error;
    LOG_ERROR(c, "%s is not supported by " FMU_MODEL_IDENTIFIER " (%s)", function, why);
    return fmi3Error;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "the dependencies are in modelDescription.xml");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "the dependencies are in modelDescription.xml");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative",
                       "providesDirectionalDerivatives = false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode", "no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", "no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", "no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", "no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", "no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", "no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", "no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", "no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", "no clocks");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", "no Scheduled Execution");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode", "hasEventMode = false: the instance is in "
                       "step mode from fmi3ExitInitializationMode on");
}

/* ---- FMU state --------------------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return S(fmi2GetFMUstate(enter(instance, "fmi3GetFMUState"), FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return S(fmi2SetFMUstate(enter(instance, "fmi3SetFMUState"), FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return S(fmi2FreeFMUstate(enter(instance, "fmi3FreeFMUState"), FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    return S(fmi2SerializedFMUstateSize(enter(instance, "fmi3SerializedFMUStateSize"), FMUState,
                                        size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    return S(fmi2SerializeFMUstate(enter(instance, "fmi3SerializeFMUState"), FMUState,
                                   (fmi2Byte *)serializedState,
                                   size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    return S(fmi2DeSerializeFMUstate(enter(instance, "fmi3DeserializeFMUState"),
                                     (const fmi2Byte *)serializedState,
                                     size, FMUState));
}

/* ---- Model Exchange -------------------------------------------------------------------------- */
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    fmuInstance *c = enter(instance, "fmi3EvaluateDiscreteStates");
    /* no clocked or discrete-time partitions: nothing to evaluate */
    return fmu_allowed(c, "fmi3EvaluateDiscreteStates", FMU_STATE_EVENT_MODE) ? fmi3OK
                                                                              : fmi3Error;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    fmuInstance *c = enter(instance, "fmi3UpdateDiscreteStates");
    fmi2EventInfo info;
    fmi2Status status;
    if (c != NULL && (!discreteStatesNeedUpdate || !terminateSimulation ||
                      !nominalsOfContinuousStatesChanged || !valuesOfContinuousStatesChanged ||
                      !nextEventTimeDefined || !nextEventTime)) {
        LOG_ERROR(c, "fmi3UpdateDiscreteStates: NULL output argument");
        return fmi3Error;
    }
    status = fmi2NewDiscreteStates(c, &info);
    if (status > fmi2Warning) return S(status);
    *discreteStatesNeedUpdate = info.newDiscreteStatesNeeded != fmi2False;
    *terminateSimulation = info.terminateSimulation != fmi2False;
    *nominalsOfContinuousStatesChanged = info.nominalsOfContinuousStatesChanged != fmi2False;
    *valuesOfContinuousStatesChanged = info.valuesOfContinuousStatesChanged != fmi2False;
    *nextEventTimeDefined = info.nextEventTimeDefined != fmi2False;
    *nextEventTime = info.nextEventTime;
    return S(status);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return S(fmi2EnterContinuousTimeMode(enter(instance, "fmi3EnterContinuousTimeMode")));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    fmi2Boolean event = fmi2False, terminate = fmi2False;
    fmi2Status status;
    fmuInstance *c = enter(instance, "fmi3CompletedIntegratorStep");
    if (c != NULL && (enterEventMode == NULL || terminateSimulation == NULL)) {
        LOG_ERROR(c, "fmi3CompletedIntegratorStep: NULL enterEventMode or terminateSimulation");
        return fmi3Error;
    }
    status = fmi2CompletedIntegratorStep(c, noSetFMUStatePriorToCurrentPoint, &event, &terminate);
    if (enterEventMode) *enterEventMode = event != fmi2False;
    if (terminateSimulation) *terminateSimulation = terminate != fmi2False;
    return S(status);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    return S(fmi2SetTime(enter(instance, "fmi3SetTime"), time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    return S(fmi2SetContinuousStates(enter(instance, "fmi3SetContinuousStates"), continuousStates,
                                     nContinuousStates));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    return S(fmi2GetDerivatives(enter(instance, "fmi3GetContinuousStateDerivatives"), derivatives,
                                nContinuousStates));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    return S(fmi2GetEventIndicators(enter(instance, "fmi3GetEventIndicators"), eventIndicators,
                                    nEventIndicators));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    return S(fmi2GetContinuousStates(enter(instance, "fmi3GetContinuousStates"), continuousStates,
                                     nContinuousStates));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    return S(fmi2GetNominalsOfContinuousStates(enter(instance, "fmi3GetNominalsOfContinuousStates"),
                                               nominals,
                                               nContinuousStates));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    fmuInstance *c = enter(instance, "fmi3GetNumberOfEventIndicators");
    if (!fmu_allowed(c, "fmi3GetNumberOfEventIndicators", FMU_ALL_STATES)) return fmi3Error;
    if (nEventIndicators == NULL) {
        LOG_ERROR(c, "fmi3GetNumberOfEventIndicators: NULL nEventIndicators");
        return fmi3Error;
    }
    *nEventIndicators = (size_t)fmu_model.n_switches;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    fmuInstance *c = enter(instance, "fmi3GetNumberOfContinuousStates");
    if (!fmu_allowed(c, "fmi3GetNumberOfContinuousStates", FMU_ALL_STATES)) return fmi3Error;
    if (nContinuousStates == NULL) {
        LOG_ERROR(c, "fmi3GetNumberOfContinuousStates: NULL nContinuousStates");
        return fmi3Error;
    }
    *nContinuousStates = (size_t)fmu_model.n_states;
    return fmi3OK;
}

/* ---- Co-Simulation ---------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    fmuInstance *c = enter(instance, "fmi3DoStep");
    fmi2Status status;
    if (c != NULL && (!eventHandlingNeeded || !terminateSimulation || !earlyReturn ||
                      !lastSuccessfulTime)) {
        LOG_ERROR(c, "fmi3DoStep: NULL output argument");
        return fmi3Error;
    }
    status = fmi2DoStep(c, currentCommunicationPoint, communicationStepSize,
                        noSetFMUStatePriorToCurrentPoint);
    if (c != NULL) {
        /* events are handled inside the step; a discarded step ends at the last accepted point */
        *eventHandlingNeeded = fmi3False;
        *terminateSimulation = fmi3False;
        *earlyReturn = fmi3False;
        *lastSuccessfulTime = c->t;
    }
    return S(status);
}
