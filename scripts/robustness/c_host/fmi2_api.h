/*
 * fmi2_api.h: the FMI 2.0 Co-Simulation function table of the C test hosts (fmu_host.c,
 * state_driver.c, tests/platforms/sequence_host.c), resolved from the FMU's library through
 * fmu_platform.h. Include fmi2Functions.h (from fmpy's c-code folder) first.
 */
#ifndef FMI2_API_H
#define FMI2_API_H

#include <stdio.h>
#include <string.h>

#include "fmu_platform.h"

/* X(field, function): every function of the common and the Co-Simulation interface. */
#define FMI2_API_FUNCTIONS(X)                                          \
    X(getTypesPlatform, fmi2GetTypesPlatform)                          \
    X(getVersion, fmi2GetVersion)                                      \
    X(setDebugLogging, fmi2SetDebugLogging)                            \
    X(instantiate, fmi2Instantiate)                                    \
    X(freeInstance, fmi2FreeInstance)                                  \
    X(setupExperiment, fmi2SetupExperiment)                            \
    X(enterInitializationMode, fmi2EnterInitializationMode)            \
    X(exitInitializationMode, fmi2ExitInitializationMode)              \
    X(terminate, fmi2Terminate)                                        \
    X(reset, fmi2Reset)                                                \
    X(getReal, fmi2GetReal)                                            \
    X(getInteger, fmi2GetInteger)                                      \
    X(getBoolean, fmi2GetBoolean)                                      \
    X(getString, fmi2GetString)                                        \
    X(setReal, fmi2SetReal)                                            \
    X(setInteger, fmi2SetInteger)                                      \
    X(setBoolean, fmi2SetBoolean)                                      \
    X(setString, fmi2SetString)                                        \
    X(getFMUstate, fmi2GetFMUstate)                                    \
    X(setFMUstate, fmi2SetFMUstate)                                    \
    X(freeFMUstate, fmi2FreeFMUstate)                                  \
    X(serializedFMUstateSize, fmi2SerializedFMUstateSize)              \
    X(serializeFMUstate, fmi2SerializeFMUstate)                        \
    X(deSerializeFMUstate, fmi2DeSerializeFMUstate)                    \
    X(getDirectionalDerivative, fmi2GetDirectionalDerivative)          \
    X(setRealInputDerivatives, fmi2SetRealInputDerivatives)            \
    X(getRealOutputDerivatives, fmi2GetRealOutputDerivatives)          \
    X(doStep, fmi2DoStep)                                              \
    X(cancelStep, fmi2CancelStep)                                      \
    X(getStatus, fmi2GetStatus)                                        \
    X(getRealStatus, fmi2GetRealStatus)                                \
    X(getIntegerStatus, fmi2GetIntegerStatus)                          \
    X(getBooleanStatus, fmi2GetBooleanStatus)                          \
    X(getStringStatus, fmi2GetStringStatus)

typedef struct {
#define FMI2_API_FIELD(field, function) function##TYPE *field;
    FMI2_API_FUNCTIONS(FMI2_API_FIELD)
#undef FMI2_API_FIELD
} Api;

/* Resolves every function of the table from lib. Returns 1 if all were found; else 0, with
 * the names of the missing ones, separated by spaces, in missing (truncated to size). */
static inline int load_api(Library lib, Api *api, char *missing, size_t size) {
    int ok = 1;
    size_t used = 0;
    if (size) missing[0] = '\0';
    /* memcpy: ISO C has no conversion from the object pointer dlsym returns to a function
     * pointer; POSIX and Windows give both the same representation. */
#define FMI2_API_LOAD(field, function)                                               \
    {                                                                                \
        void *f_ = library_symbol(lib, #function);                                   \
        memcpy(&api->field, &f_, sizeof f_);                                         \
        if (!f_) {                                                                   \
            ok = 0;                                                                  \
            if (used < size)                                                         \
                used += (size_t)snprintf(missing + used, size - used, "%s" #function, \
                                         used ? " " : "");                           \
        }                                                                            \
    }
    FMI2_API_FUNCTIONS(FMI2_API_LOAD)
#undef FMI2_API_LOAD
    return ok;
}

#endif /* FMI2_API_H */
