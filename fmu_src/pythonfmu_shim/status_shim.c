/*
 * status_shim.c: a generic FMI 2.0 Co-Simulation "status shim" in front of another FMI 2.0
 * library. It knows nothing of the model and nothing of Python.
 *
 * Why: an FMU whose library cannot return fmi2Error for a rejected call, but can log a
 * message with status fmi2Error (a pythonfmu 0.7 slave: a Python exception becomes fmi2Fatal
 * and corrupts the interpreter's reference counts, so the slave logs instead of raising),
 * and whose library forwards no message unless loggingOn was true at instantiation.
 *
 * How: this library is binaries/<platform>/<id>.so of the FMU. When it is loaded it opens
 * <id>_pythonfmu.so from its own directory (RTLD_LOCAL, so the two sets of fmi2 symbols do
 * not clash) and resolves all the fmi2 functions of that inner library; every FMI call is
 * forwarded to it. The inner instance is created with loggingOn = fmi2True and with the
 * shim's own callbacks, so every message of the model reaches the shim; the shim passes it on
 * to the host's logger if the host asked for it (loggingOn, fmi2SetDebugLogging and its
 * categories), and always if its status is fmi2Discard, fmi2Error or fmi2Fatal. If the model
 * logged an fmi2Error (or fmi2Fatal) during a call whose status is better than fmi2Error,
 * the call returns fmi2Error instead.
 *
 * The inner library stays loaded as long as this one is: it is closed in this library's
 * destructor (when the host unloads the FMU), as it would be without the shim.
 */
#define _GNU_SOURCE /* dladdr */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define SHIM_MAGIC 0x5348494du /* "SHIM" */
#define INNER_SUFFIX "_pythonfmu"
#define LOG_BUFFER 1024

/* ---- the inner library ------------------------------------------------------------------- */
#define INNER_FUNCTIONS(X)                                                                   \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance)     \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate)   \
    X(Reset) X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger)  \
    X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate)                \
    X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate)                   \
    X(GetDirectionalDerivative) X(SetRealInputDerivatives) X(GetRealOutputDerivatives)      \
    X(DoStep) X(CancelStep) X(GetStatus) X(GetRealStatus) X(GetIntegerStatus)              \
    X(GetBooleanStatus) X(GetStringStatus)

typedef struct {
#define MEMBER(name) fmi2##name##TYPE *name;
    INNER_FUNCTIONS(MEMBER)
#undef MEMBER
} InnerFunctions;

static void *inner_handle;
static InnerFunctions inner;
static char load_error[1024]; /* why the inner library is not available ("" if it is) */

static void set_load_error(const char *what, const char *detail) {
    snprintf(load_error, sizeof(load_error), "status shim: %s%s%s", what,
             detail ? ": " : "", detail ? detail : "");
}

/* The inner library's path: this library's path with INNER_SUFFIX before the extension. */
static int inner_path(char *path, size_t size) {
    Dl_info info;
    const char *slash, *dot;
    size_t stem;
    if (!dladdr((void *)&inner_path, &info) || info.dli_fname == NULL) {
        set_load_error("cannot find the path of the shim library", NULL);
        return 0;
    }
    slash = strrchr(info.dli_fname, '/');
    dot = strrchr(info.dli_fname, '.');
    stem = (dot != NULL && (slash == NULL || dot > slash)) ? (size_t)(dot - info.dli_fname)
                                                           : strlen(info.dli_fname);
    if ((size_t)snprintf(path, size, "%.*s%s%s", (int)stem, info.dli_fname, INNER_SUFFIX,
                         info.dli_fname + stem) >= size) {
        set_load_error("path of the inner library too long", info.dli_fname);
        return 0;
    }
    return 1;
}

__attribute__((constructor)) static void load_inner(void) {
    char path[4096];
    void *symbol;
    if (!inner_path(path, sizeof(path))) return;
    inner_handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (inner_handle == NULL) {
        set_load_error("cannot load the inner library", dlerror());
        return;
    }
#define RESOLVE(name)                                                                        \
    symbol = dlsym(inner_handle, "fmi2" #name);                                             \
    memcpy(&inner.name, &symbol, sizeof(symbol)); /* object to function pointer (POSIX) */  \
    if (symbol == NULL) {                                                                    \
        set_load_error("the inner library lacks fmi2" #name, path);                         \
        dlclose(inner_handle);                                                               \
        inner_handle = NULL;                                                                 \
        return;                                                                              \
    }
    INNER_FUNCTIONS(RESOLVE)
#undef RESOLVE
}

__attribute__((destructor)) static void unload_inner(void) {
    if (inner_handle != NULL) dlclose(inner_handle);
    inner_handle = NULL;
}

/* ---- instances ----------------------------------------------------------------------------- */
typedef struct {
    unsigned magic;
    fmi2Component inner;
    fmi2CallbackFunctions host;  /* the host's callbacks */
    fmi2CallbackFunctions given; /* the callbacks the inner instance uses (must outlive it) */
    char *name;
    int logging_on;     /* the host's choice */
    size_t n_categories; /* 0: all categories */
    char **categories;
    int error_logged;   /* the model logged fmi2Error/fmi2Fatal during the current call */
} Shim;

/* The instance being created on this thread: a library may log with a NULL environment
 * while fmi2Instantiate runs (before its instance exists). */
static __thread Shim *instantiating;

static Shim *shim_of(fmi2Component c) {
    Shim *s = (Shim *)c;
    return (s != NULL && s->magic == SHIM_MAGIC && s->inner != NULL) ? s : NULL;
}

static int category_selected(const Shim *s, fmi2String category) {
    size_t k;
    if (!s->logging_on) return 0;
    if (s->n_categories == 0) return 1;
    for (k = 0; k < s->n_categories; k++)
        if (strcmp(s->categories[k], "logAll") == 0 ||
            (category != NULL && strcmp(s->categories[k], category) == 0))
            return 1;
    return 0;
}

static void forward(const Shim *s, fmi2String name, fmi2Status status, fmi2String category,
                    const char *text) {
    int always = status == fmi2Discard || status == fmi2Error || status == fmi2Fatal;
    if (s->host.logger == NULL || !(always || category_selected(s, category))) return;
    s->host.logger(s->host.componentEnvironment, name ? name : s->name, status,
                   category ? category : "", "%s", text);
}

/* The logger the inner instance calls. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Shim *s = env != NULL ? (Shim *)env : instantiating;
    char buffer[LOG_BUFFER], *text = buffer;
    va_list ap, again;
    int n;
    if (s == NULL || s->magic != SHIM_MAGIC) return;
    if (status == fmi2Error || status == fmi2Fatal) s->error_logged = 1;
    if (message == NULL) message = "";
    va_start(ap, message);
    va_copy(again, ap);
    n = vsnprintf(buffer, sizeof(buffer), message, ap);
    if (n >= (int)sizeof(buffer)) {
        text = (char *)malloc((size_t)n + 1);
        if (text != NULL)
            vsnprintf(text, (size_t)n + 1, message, again);
        else
            text = buffer; /* truncated */
    } else if (n < 0) {
        snprintf(buffer, sizeof(buffer), "%s", message);
    }
    va_end(again);
    va_end(ap);
    forward(s, name, status, category, text);
    if (text != buffer) free(text);
}

static void shim_step_finished(fmi2ComponentEnvironment env, fmi2Status status) {
    Shim *s = (Shim *)env;
    if (s != NULL && s->magic == SHIM_MAGIC && s->host.stepFinished != NULL)
        s->host.stepFinished(s->host.componentEnvironment, status);
}

static void shim_log(const Shim *s, fmi2Status status, const char *text) {
    forward(s, s->name, status, status >= fmi2Error ? "logStatusError" : "logAll", text);
}

static char *copy_string(const char *text) {
    size_t n = strlen(text) + 1;
    char *copy = (char *)malloc(n);
    if (copy != NULL) memcpy(copy, text, n);
    return copy;
}

static void free_categories(Shim *s) {
    size_t k;
    for (k = 0; k < s->n_categories; k++) free(s->categories[k]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

/* The status of a forwarded call: at least fmi2Error if the model logged an error. */
static fmi2Status checked(Shim *s, fmi2Status status) {
    if (s->error_logged && status < fmi2Error) status = fmi2Error;
    s->error_logged = 0;
    return status;
}

/* ---- FMI functions ------------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) {
    return inner_handle != NULL ? inner.GetTypesPlatform() : fmi2TypesPlatform;
}

const char *fmi2GetVersion(void) {
    return inner_handle != NULL ? inner.GetVersion() : fmi2Version;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Shim *s;
    const char *name = instanceName ? instanceName : "";
    if (functions == NULL) return NULL;
    if (inner_handle == NULL) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error,
                              "logStatusError", "%s", load_error);
        return NULL;
    }
    s = (Shim *)calloc(1, sizeof(Shim));
    if (s == NULL || (s->name = copy_string(name)) == NULL) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error,
                              "logStatusError", "fmi2Instantiate: out of memory");
        free(s);
        return NULL;
    }
    s->magic = SHIM_MAGIC;
    s->host = *functions;
    s->logging_on = loggingOn == fmi2True;
    s->given.logger = shim_logger;
    s->given.allocateMemory = functions->allocateMemory ? functions->allocateMemory : calloc;
    s->given.freeMemory = functions->freeMemory ? functions->freeMemory : free;
    s->given.stepFinished = functions->stepFinished ? shim_step_finished : NULL;
    s->given.componentEnvironment = s;
    instantiating = s;
    s->inner = inner.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                 &s->given, visible, fmi2True);
    instantiating = NULL;
    if (s->inner == NULL) {
        s->magic = 0;
        free(s->name);
        free(s);
        return NULL;
    }
    s->error_logged = 0;
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    Shim *s = shim_of(c);
    if (s == NULL) return;
    inner.FreeInstance(s->inner);
    s->magic = 0;
    free_categories(s);
    free(s->name);
    free(s);
}

/* Handled here: the inner instance keeps logging everything; the host's choice filters. */
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Shim *s = shim_of(c);
    size_t k;
    char **copy;
    if (s == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL) {
        shim_log(s, fmi2Error, "fmi2SetDebugLogging: categories is NULL but nCategories > 0");
        return fmi2Error;
    }
    copy = nCategories > 0 ? (char **)calloc(nCategories, sizeof(char *)) : NULL;
    if (nCategories > 0 && copy == NULL) {
        shim_log(s, fmi2Error, "fmi2SetDebugLogging: out of memory");
        return fmi2Error;
    }
    for (k = 0; k < nCategories; k++) {
        copy[k] = copy_string(categories[k] ? categories[k] : "");
        if (copy[k] == NULL) {
            while (k > 0) free(copy[--k]);
            free(copy);
            shim_log(s, fmi2Error, "fmi2SetDebugLogging: out of memory");
            return fmi2Error;
        }
    }
    free_categories(s);
    s->categories = copy;
    s->n_categories = nCategories;
    s->logging_on = loggingOn == fmi2True;
    return fmi2OK;
}

/* Forwarding: FORWARD(function, arguments after the component). */
#define FORWARD(function, ...)                                                               \
    Shim *s = shim_of(c);                                                                    \
    if (s == NULL) return fmi2Error;                                                         \
    s->error_logged = 0;                                                                     \
    return checked(s, inner.function(s->inner, __VA_ARGS__))

#define FORWARD0(function)                                                                   \
    Shim *s = shim_of(c);                                                                    \
    if (s == NULL) return fmi2Error;                                                         \
    s->error_logged = 0;                                                                     \
    return checked(s, inner.function(s->inner))

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    FORWARD(SetupExperiment, toleranceDefined, tolerance, startTime, stopTimeDefined,
            stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD0(EnterInitializationMode); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD0(ExitInitializationMode); }
fmi2Status fmi2Terminate(fmi2Component c) { FORWARD0(Terminate); }
fmi2Status fmi2Reset(fmi2Component c) { FORWARD0(Reset); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    FORWARD(GetReal, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    FORWARD(GetInteger, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    FORWARD(GetBoolean, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    FORWARD(GetString, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    FORWARD(SetReal, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    FORWARD(SetInteger, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    FORWARD(SetBoolean, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    FORWARD(SetString, vr, nvr, value);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    FORWARD(GetFMUstate, state);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    FORWARD(SetFMUstate, state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    FORWARD(FreeFMUstate, state);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    FORWARD(SerializedFMUstateSize, state, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    FORWARD(SerializeFMUstate, state, bytes, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    FORWARD(DeSerializeFMUstate, bytes, size, state);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[],
                                        size_t nUnknown, const fmi2ValueReference known[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    FORWARD(GetDirectionalDerivative, unknown, nUnknown, known, nKnown, dvKnown, dvUnknown);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    FORWARD(SetRealInputDerivatives, vr, nvr, order, value);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    FORWARD(GetRealOutputDerivatives, vr, nvr, order, value);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    FORWARD(DoStep, currentCommunicationPoint, communicationStepSize,
            noSetFMUStatePriorToCurrentPoint);
}

fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD0(CancelStep); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value) {
    FORWARD(GetStatus, kind, value);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value) {
    FORWARD(GetRealStatus, kind, value);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind,
                                fmi2Integer *value) {
    FORWARD(GetIntegerStatus, kind, value);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind,
                                fmi2Boolean *value) {
    FORWARD(GetBooleanStatus, kind, value);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value) {
    FORWARD(GetStringStatus, kind, value);
}
