/*
 * status_shim.c: a generic FMI 2.0 Co-Simulation "status shim" in front of another FMI 2.0
 * library. It knows nothing of the model and nothing of Python.
 *
 * Why: an FMU whose library cannot return fmi2Error for a rejected call, but can log a
 * message with status fmi2Error (a pythonfmu 0.7 slave: a Python exception becomes fmi2Fatal
 * and corrupts the interpreter's reference counts, so the slave logs instead of raising),
 * whose library forwards no message unless loggingOn was true at instantiation, and whose
 * library crashes its host on misuse it does not check (a NULL or wrong resource location,
 * NULL arrays, garbage state bytes, calls out of sequence).
 *
 * How: this library is binaries/<platform>/<id>.so of the FMU. When it is loaded it opens
 * <id>_pythonfmu.so from its own directory (RTLD_LOCAL, so the two sets of fmi2 symbols do
 * not clash) and resolves all the fmi2 functions of that inner library; every FMI call that
 * passes the shim's checks is forwarded to it. The shim
 *  - refuses at fmi2Instantiate (NULL, with a message) a missing instance name, a type other
 *    than fmi2CoSimulation and a GUID other than SHIM_GUID (given at build time: the GUID of
 *    the modelDescription.xml the FMU ships);
 *  - hands the inner library a resource folder that exists (and holds SHIM_RESOURCE_FILE if
 *    the build names one): the host's fmuResourceLocation (a file URI or a path) if it is
 *    usable, else, with a warning, the FMU's own resources/ folder beside binaries/;
 *  - enforces the FMI 2.0 Co-Simulation call sequence (shim_sequence.h: the table of the
 *    gear-agnostic framework of the native FMUs, checked against it value by value when the
 *    shim is built): a call out of sequence returns fmi2Error with a message and changes
 *    nothing;
 *  - refuses NULL pointers (components, arrays with nvr > 0, strings, state pointers),
 *    non-finite times and step sizes, and a currentCommunicationPoint that is not the FMU's
 *    time;
 *  - wraps FMU states (so that a foreign pointer is recognised, and a state brings back the
 *    phase and time it was taken in) and their serialised bytes: a header with a CRC-32 over
 *    header and payload (the framework's fmu_crc32.h), checked before the inner library sees
 *    a byte;
 *  - answers fmi2Get*Status itself, as the native framework does.
 * The inner instance is created with loggingOn = fmi2True and with the shim's own callbacks,
 * so every message of the model reaches the shim; the shim passes it on to the host's logger
 * if the host asked for it (loggingOn, fmi2SetDebugLogging and its categories: SHIM_LOG_CATEGORIES,
 * the FMU's, given at build time), and always if
 * its status is fmi2Discard, fmi2Error or fmi2Fatal. If the model logged an fmi2Error (or
 * fmi2Fatal) during a call whose status is better than fmi2Error, the call returns fmi2Error
 * instead. After an fmi2Fatal of the inner library only fmi2FreeInstance is forwarded.
 *
 * The inner library stays loaded as long as this one is: it is closed in this library's
 * destructor (when the host unloads the FMU), as it would be without the shim.
 */
#define _GNU_SOURCE /* dladdr */
#include <dlfcn.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "fmi2Functions.h"
#include "fmu_crc32.h" /* fmu_src/framework: the CRC-32 of the native FMUs' states */
#include "shim_sequence.h"

#ifndef SHIM_GUID
#error "SHIM_GUID (the GUID of the FMU's modelDescription.xml) must be defined at build time"
#endif
#ifndef SHIM_LOG_CATEGORIES
#error "SHIM_LOG_CATEGORIES (the FMU's log categories, string literals) must be defined"
#endif

static const char *const log_categories[] = {SHIM_LOG_CATEGORIES};
#define N_CATEGORIES (sizeof(log_categories) / sizeof(log_categories[0]))

#define SHIM_MAGIC 0x5348494du  /* "SHIM" */
#define STATE_MAGIC 0x53535441u /* "SSTA" */
#define INNER_SUFFIX "_pythonfmu"
#define LOG_BUFFER 1024
#define PATH_SIZE 4096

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
static char load_error[1024];           /* why the inner library is not available ("" if it is) */
static char own_resources[PATH_SIZE];   /* <FMU>/resources, from this library's path */

static void set_load_error(const char *what, const char *detail) {
    snprintf(load_error, sizeof(load_error), "status shim: %s%s%s", what,
             detail ? ": " : "", detail ? detail : "");
}

/* The inner library's path: this library's path with INNER_SUFFIX before the extension; and
 * the FMU's resources folder: binaries/<platform>/<id>.so → ../../resources. */
static int inner_path(char *path, size_t size) {
    Dl_info info;
    const char *slash, *dot;
    size_t stem, k;
    int up = 0;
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
    /* strip three path components (<id>.so, <platform>, binaries) */
    for (k = strlen(info.dli_fname); k > 0 && up < 3; k--)
        if (info.dli_fname[k - 1] == '/') up++;
    if (up == 3 && (size_t)snprintf(own_resources, sizeof(own_resources), "%.*s/resources",
                                    (int)k, info.dli_fname) >= sizeof(own_resources))
        own_resources[0] = '\0';
    return 1;
}

__attribute__((constructor)) static void load_inner(void) {
    char path[PATH_SIZE];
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

/* ---- the FMI 2.0 Co-Simulation call sequence (shim_sequence.h: the framework's, checked) - */

static const char *machine_name(int m) {
    switch (m) {
        case INSTANTIATED: return "instantiated";
        case INIT_MODE: return "initializationMode";
        case STEP_COMPLETE: return "stepComplete";
        case STEP_FAILED: return "stepFailed";
        case TERMINATED: return "terminated";
        case FATAL: return "fatal (after an fmi2Fatal of the inner library)";
    }
    return "unknown";
}

/* ---- instances and FMU states ------------------------------------------------------------- */
typedef struct ShimState ShimState;

typedef struct {
    unsigned magic;
    fmi2Component inner;
    fmi2CallbackFunctions host;  /* the host's callbacks */
    fmi2CallbackFunctions given; /* the callbacks the inner instance uses (must outlive it) */
    char *name;
    int logging_on;      /* the host's choice */
    int category_on[N_CATEGORIES];
    int error_logged;    /* the model logged fmi2Error/fmi2Fatal during the current call */
    int machine;         /* one of the call-sequence states */
    double time;         /* the FMU's time: start time, then the end of the last step */
    ShimState *states;   /* the FMU states of this instance (freed with it) */
} Shim;

struct ShimState {
    unsigned magic;
    Shim *owner;
    fmi2FMUstate inner;
    int machine;
    double time;
    ShimState *prev, *next;
};

/* The instance being created on this thread: a library may log with a NULL environment
 * while fmi2Instantiate runs (before its instance exists). */
static __thread Shim *instantiating;

static Shim *shim_of(fmi2Component c) {
    Shim *s = (Shim *)c;
    return (s != NULL && s->magic == SHIM_MAGIC && s->inner != NULL) ? s : NULL;
}

static int category_index(fmi2String name) {
    size_t i;
    for (i = 0; name != NULL && i < N_CATEGORIES; i++)
        if (strcmp(log_categories[i], name) == 0) return (int)i;
    return -1;
}

/* As in the native framework: logging on, and the category (or logAll) selected; a message
 * of a category the FMU does not declare follows loggingOn alone. */
static int category_selected(const Shim *s, fmi2String category) {
    int i = category_index(category), all = category_index("logAll");
    if (!s->logging_on) return 0;
    if (all >= 0 && s->category_on[all]) return 1;
    return i < 0 ? 1 : s->category_on[i];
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

/* A message of the shim itself (printf-style; '%' in the result is passed on as text). */
static void shim_log(Shim *s, fmi2Status status, const char *format, ...) {
    char text[LOG_BUFFER];
    va_list ap;
    va_start(ap, format);
    vsnprintf(text, sizeof(text), format, ap);
    va_end(ap);
    if (status >= fmi2Error) s->error_logged = 1;
    forward(s, s->name, status,
            status >= fmi2Error ? "logStatusError"
                                : (status == fmi2Warning ? "logStatusWarning" : "logAll"),
            text);
}

/* Before a call: the instance exists and the call is allowed in its state (else logged). */
static Shim *begin(fmi2Component c, const char *function, int states) {
    Shim *s = shim_of(c);
    if (s == NULL) return NULL;
    s->error_logged = 0;
    if (!(s->machine & states)) {
        shim_log(s, fmi2Error, "%s: not allowed in state %s (FMI 2.0 call sequence)", function,
                 machine_name(s->machine));
        return NULL;
    }
    return s;
}

/* The status of a forwarded call: at least fmi2Error if the model logged an error; an error
 * always comes with a message; after fmi2Fatal the instance accepts nothing more. */
static fmi2Status checked(Shim *s, const char *function, fmi2Status status) {
    if (s->error_logged && status < fmi2Error) status = fmi2Error;
    if (status >= fmi2Error && !s->error_logged)
        shim_log(s, status, "%s failed (status %d) without a message", function, (int)status);
    if (status == fmi2Fatal) s->machine = FATAL;
    s->error_logged = 0;
    return status;
}

static char *copy_string(const char *text) {
    size_t n = strlen(text) + 1;
    char *copy = (char *)malloc(n);
    if (copy != NULL) memcpy(copy, text, n);
    return copy;
}


static ShimState *new_state(Shim *s, fmi2FMUstate inner_state) {
    ShimState *st = (ShimState *)calloc(1, sizeof(ShimState));
    if (st == NULL) return NULL;
    st->magic = STATE_MAGIC;
    st->owner = s;
    st->inner = inner_state;
    st->machine = s->machine;
    st->time = s->time;
    st->next = s->states;
    if (st->next) st->next->prev = st;
    s->states = st;
    return st;
}

static void free_state(ShimState *st) {
    Shim *owner = st->owner;
    if (st->prev) st->prev->next = st->next;
    else owner->states = st->next;
    if (st->next) st->next->prev = st->prev;
    if (st->inner != NULL && owner->machine != FATAL) {
        fmi2FMUstate inner_state = st->inner;
        inner.FreeFMUstate(owner->inner, &inner_state);
    }
    st->magic = 0;
    free(st);
}

/* A state of an instance of this FMU (any instance: states move between instances). */
static ShimState *state_of(fmi2FMUstate state) {
    ShimState *st = (ShimState *)state;
    return (st != NULL && st->magic == STATE_MAGIC && shim_of(st->owner) != NULL) ? st : NULL;
}

/* ---- resources ----------------------------------------------------------------------------- */
static int hex_digit(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* The local path of a resource location: a file URI (file:///p, file://localhost/p, file:/p,
 * percent-decoded) or an absolute path. 0 if it is none of these. */
static int local_path(const char *location, char *path, size_t size) {
    const char *p = location;
    size_t n = 0;
    if (location == NULL || location[0] == '\0') return 0;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "///", 3) == 0) p += 2;
        else if (strncmp(p, "//localhost/", 12) == 0) p += 11;
        else if (p[0] != '/' || p[1] == '/') return 0; /* another host */
        for (; *p != '\0' && n + 1 < size; p++) {
            int hi, lo;
            if (*p == '%' && (hi = hex_digit(p[1])) >= 0 && (lo = hex_digit(p[2])) >= 0) {
                path[n++] = (char)(hi * 16 + lo);
                p += 2;
            } else {
                path[n++] = *p;
            }
        }
        if (*p != '\0') return 0;
        path[n] = '\0';
    } else if (location[0] == '/') {
        n = strlen(location);
        if (n >= size) return 0;
        memcpy(path, location, n + 1);
    } else {
        return 0;
    }
    if (strlen(path) != n) return 0; /* a decoded NUL */
    while (n > 1 && path[n - 1] == '/') path[--n] = '\0';
    return path[0] == '/';
}

/* A folder the inner library can use: it exists, and holds SHIM_RESOURCE_FILE if named. */
static int usable_resources(const char *path) {
    struct stat info;
    if (stat(path, &info) != 0 || !S_ISDIR(info.st_mode)) return 0;
#ifdef SHIM_RESOURCE_FILE
    {
        char file[PATH_SIZE];
        if ((size_t)snprintf(file, sizeof(file), "%s/%s", path, SHIM_RESOURCE_FILE) >=
            sizeof(file))
            return 0;
        if (stat(file, &info) != 0 || !S_ISREG(info.st_mode)) return 0;
    }
#endif
    return 1;
}

/* ---- FMI functions ------------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) {
    return inner_handle != NULL ? inner.GetTypesPlatform() : fmi2TypesPlatform;
}

const char *fmi2GetVersion(void) {
    return inner_handle != NULL ? inner.GetVersion() : fmi2Version;
}

static void host_error(const fmi2CallbackFunctions *functions, const char *name,
                       fmi2Status status, const char *text) {
    if (functions != NULL && functions->logger != NULL)
        functions->logger(functions->componentEnvironment, name, status,
                          status >= fmi2Error ? "logStatusError" : "logStatusWarning", "%s",
                          text);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Shim *s;
    const char *name = (instanceName && instanceName[0]) ? instanceName : "?";
    char resources[PATH_SIZE], text[3 * PATH_SIZE];
    int fallback = 0;
    size_t k;
    if (instanceName == NULL || instanceName[0] == '\0') {
        host_error(functions, name, fmi2Error, "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        host_error(functions, name, fmi2Error, "fmi2Instantiate: this FMU supports only "
                   "Co-Simulation (fmi2CoSimulation)");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, SHIM_GUID) != 0) {
        host_error(functions, name, fmi2Error,
                   "fmi2Instantiate: GUID does not match this binary's " SHIM_GUID);
        return NULL;
    }
    if (inner_handle == NULL) {
        host_error(functions, name, fmi2Error, load_error);
        return NULL;
    }
    if (!local_path(fmuResourceLocation, resources, sizeof(resources)) ||
        !usable_resources(resources)) {
        if (own_resources[0] == '\0' || !usable_resources(own_resources)) {
            snprintf(text, sizeof(text), "fmi2Instantiate: fmuResourceLocation \"%s\" is not "
                     "a usable resources folder, nor is \"%s\" beside the binary",
                     fmuResourceLocation ? fmuResourceLocation : "(null)", own_resources);
            host_error(functions, name, fmi2Error, text);
            return NULL;
        }
        snprintf(resources, sizeof(resources), "%s", own_resources);
        fallback = 1;
    }
    s = (Shim *)calloc(1, sizeof(Shim));
    if (s == NULL || (s->name = copy_string(name)) == NULL) {
        host_error(functions, name, fmi2Error, "fmi2Instantiate: out of memory");
        free(s);
        return NULL;
    }
    s->magic = SHIM_MAGIC;
    if (functions != NULL) s->host = *functions;
    s->logging_on = loggingOn == fmi2True;
    for (k = 0; k < N_CATEGORIES; k++) s->category_on[k] = s->logging_on;
    s->given.logger = shim_logger;
    s->given.allocateMemory = s->host.allocateMemory ? s->host.allocateMemory : calloc;
    s->given.freeMemory = s->host.freeMemory ? s->host.freeMemory : free;
    s->given.stepFinished = s->host.stepFinished ? shim_step_finished : NULL;
    s->given.componentEnvironment = s;
    s->machine = INSTANTIATED;
    if (fallback) {
        snprintf(text, sizeof(text), "fmi2Instantiate: fmuResourceLocation \"%s\" is not a "
                 "usable resources folder; using the FMU's own \"%s\"",
                 fmuResourceLocation ? fmuResourceLocation : "(null)", resources);
        host_error(loggingOn == fmi2True ? functions : NULL, name, fmi2Warning, text);
    }
    instantiating = s;
    s->inner = inner.Instantiate(instanceName, fmuType, fmuGUID, resources, &s->given, visible,
                                 fmi2True);
    instantiating = NULL;
    if (s->inner == NULL) {
        if (!s->error_logged)
            host_error(functions, name, fmi2Error, "fmi2Instantiate: the inner library "
                       "returned no instance");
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
    while (s->states != NULL) free_state(s->states);
    inner.FreeInstance(s->inner);
    s->magic = 0;
    free(s->name);
    free(s);
}

/* Handled here, as in the native framework (the inner instance keeps logging everything; the
 * host's choice filters): no categories: all on or off; else each one named on or off, an
 * unknown one refused (fmi2Error) while the others are applied. */
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Shim *s = begin(c, "fmi2SetDebugLogging", ALLOWED_fmi2SetDebugLogging);
    fmi2Status status = fmi2OK;
    size_t k;
    int i, any = 0;
    if (s == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL) {
        shim_log(s, fmi2Error, "fmi2SetDebugLogging: categories is NULL but nCategories = %lu",
                 (unsigned long)nCategories);
        return fmi2Error;
    }
    if (nCategories == 0)
        for (k = 0; k < N_CATEGORIES; k++) s->category_on[k] = loggingOn ? 1 : 0;
    for (k = 0; k < nCategories; k++) {
        i = category_index(categories[k]);
        if (i < 0) {
            shim_log(s, fmi2Error, "fmi2SetDebugLogging: unknown log category \"%s\"",
                     categories[k] ? categories[k] : "(null)");
            status = fmi2Error;
            continue;
        }
        s->category_on[i] = loggingOn ? 1 : 0;
    }
    for (k = 0; k < N_CATEGORIES; k++) any = any || s->category_on[k];
    s->logging_on = any;
    return status;
}

/* ---- life cycle ------------------------------------------------------------------------------ */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Shim *s = begin(c, "fmi2SetupExperiment", ALLOWED_fmi2SetupExperiment);
    fmi2Status status;
    if (s == NULL) return fmi2Error;
    if (!isfinite(startTime)) {
        shim_log(s, fmi2Error, "fmi2SetupExperiment: startTime = %g must be finite", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        shim_log(s, fmi2Error, "fmi2SetupExperiment: stopTime = %g must not be before "
                 "startTime = %g", stopTime, startTime);
        return fmi2Error;
    }
    status = checked(s, "fmi2SetupExperiment",
                     inner.SetupExperiment(s->inner, toleranceDefined, tolerance, startTime,
                                           stopTimeDefined, stopTime));
    if (status <= fmi2Warning) s->time = startTime;
    return status;
}

/* A transition of the call sequence: forwarded, and on success the machine moves to `to`. */
static fmi2Status transition(fmi2Component c, const char *function, int from, int to,
                             fmi2Status (*call)(fmi2Component)) {
    Shim *s = begin(c, function, from);
    fmi2Status status;
    if (s == NULL) return fmi2Error;
    status = checked(s, function, call(s->inner));
    if (status <= fmi2Warning) s->machine = to;
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return transition(c, "fmi2EnterInitializationMode", ALLOWED_fmi2EnterInitializationMode,
                      INIT_MODE, inner.EnterInitializationMode);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    /* an invalid parameter set is reported and the FMU stays in initialization mode */
    return transition(c, "fmi2ExitInitializationMode", ALLOWED_fmi2ExitInitializationMode,
                      STEP_COMPLETE, inner.ExitInitializationMode);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    return transition(c, "fmi2Terminate", ALLOWED_fmi2Terminate, TERMINATED, inner.Terminate);
}

fmi2Status fmi2Reset(fmi2Component c) {
    Shim *s = shim_of(c);
    fmi2Status status = transition(c, "fmi2Reset", ALLOWED_fmi2Reset, INSTANTIATED, inner.Reset);
    if (s != NULL && status <= fmi2Warning) s->time = 0.0;
    return status;
}

/* ---- get and set --------------------------------------------------------------------------- */
static Shim *begin_values(fmi2Component c, const char *function, int states,
                          const fmi2ValueReference vr[], size_t nvr, const void *value) {
    Shim *s = begin(c, function, states);
    if (s != NULL && nvr > 0 && (vr == NULL || value == NULL)) {
        shim_log(s, fmi2Error, "%s: NULL array for %lu value references", function,
                 (unsigned long)nvr);
        return NULL;
    }
    return s;
}

#define GET_OR_SET(function, vr, nvr, value)                                                 \
    Shim *s = begin_values(c, "fmi2" #function, ALLOWED_fmi2##function, vr, nvr, value);    \
    if (s == NULL) return fmi2Error;                                                         \
    return checked(s, "fmi2" #function, inner.function(s->inner, vr, nvr, value))

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    GET_OR_SET(GetReal, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    GET_OR_SET(GetInteger, vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    GET_OR_SET(GetBoolean, vr, nvr, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    GET_OR_SET(GetString, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    GET_OR_SET(SetReal, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    GET_OR_SET(SetInteger, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    GET_OR_SET(SetBoolean, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    size_t k;
    Shim *s = begin_values(c, "fmi2SetString", ALLOWED_fmi2SetString, vr, nvr, value);
    if (s == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        if (value[k] == NULL) {
            shim_log(s, fmi2Error, "fmi2SetString: NULL string for value reference %u", vr[k]);
            return fmi2Error;
        }
    }
    return checked(s, "fmi2SetString", inner.SetString(s->inner, vr, nvr, value));
}

/* ---- FMU states ---------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Shim *s = begin(c, "fmi2GetFMUstate", ALLOWED_fmi2GetFMUstate);
    ShimState *st;
    fmi2FMUstate inner_state = NULL;
    fmi2Status status;
    if (s == NULL) return fmi2Error;
    if (FMUstate == NULL) {
        shim_log(s, fmi2Error, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    st = (ShimState *)*FMUstate;
    if (st != NULL && (st = state_of(st)) == NULL) {
        shim_log(s, fmi2Error, "fmi2GetFMUstate: *FMUstate is not an FMU state of this FMU");
        return fmi2Error;
    }
    status = checked(s, "fmi2GetFMUstate", inner.GetFMUstate(s->inner, &inner_state));
    if (status > fmi2Warning) return status;
    if (st == NULL) {
        st = new_state(s, inner_state);
        if (st == NULL) {
            inner.FreeFMUstate(s->inner, &inner_state);
            shim_log(s, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
        *FMUstate = st;
    } else { /* overwrite the given state */
        fmi2FMUstate old = st->inner;
        if (old != NULL && st->owner->machine != FATAL) inner.FreeFMUstate(st->owner->inner, &old);
        st->inner = inner_state;
        st->machine = s->machine;
        st->time = s->time;
    }
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Shim *s = begin(c, "fmi2SetFMUstate", ALLOWED_fmi2SetFMUstate);
    ShimState *st = state_of(FMUstate);
    fmi2Status status;
    if (s == NULL) return fmi2Error;
    if (st == NULL) {
        shim_log(s, fmi2Error, "fmi2SetFMUstate: not an FMU state of this FMU");
        return fmi2Error;
    }
    status = checked(s, "fmi2SetFMUstate", inner.SetFMUstate(s->inner, st->inner));
    if (status <= fmi2Warning) {
        s->machine = st->machine;
        s->time = st->time;
    }
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Shim *s = begin(c, "fmi2FreeFMUstate", ALLOWED_fmi2FreeFMUstate);
    ShimState *st;
    if (s == NULL) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    st = state_of(*FMUstate);
    if (st == NULL) {
        shim_log(s, fmi2Error, "fmi2FreeFMUstate: not an FMU state of this FMU");
        return fmi2Error;
    }
    free_state(st);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialised bytes: a header (magic, format version, call-sequence state, time, payload size,
 * CRC-32 of header and payload) and the inner library's bytes as payload. */
#define BYTES_MAGIC "SHIMSTA1"
#define HEADER_SIZE (8 + 4 + 4 + 8 + 8 + 4)

static uint32_t bytes_crc(const unsigned char *header, const unsigned char *payload, size_t n) {
    return fmu_crc32(fmu_crc32(0u, header, HEADER_SIZE - 4), payload, n);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Shim *s = begin(c, "fmi2SerializedFMUstateSize", ALLOWED_fmi2SerializedFMUstateSize);
    ShimState *st = state_of(FMUstate);
    size_t payload = 0;
    fmi2Status status;
    if (s == NULL) return fmi2Error;
    if (st == NULL || size == NULL) {
        shim_log(s, fmi2Error, "fmi2SerializedFMUstateSize: not an FMU state of this FMU or "
                 "size is NULL");
        return fmi2Error;
    }
    status = checked(s, "fmi2SerializedFMUstateSize",
                     inner.SerializedFMUstateSize(s->inner, st->inner, &payload));
    if (status <= fmi2Warning) *size = HEADER_SIZE + payload;
    return status;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte bytes[],
                                 size_t size) {
    Shim *s = begin(c, "fmi2SerializeFMUstate", ALLOWED_fmi2SerializeFMUstate);
    ShimState *st = state_of(FMUstate);
    unsigned char *header = (unsigned char *)bytes;
    size_t payload = 0;
    uint32_t u32;
    uint64_t u64;
    fmi2Status status;
    if (s == NULL) return fmi2Error;
    if (st == NULL || bytes == NULL) {
        shim_log(s, fmi2Error, "fmi2SerializeFMUstate: not an FMU state of this FMU or bytes "
                 "is NULL");
        return fmi2Error;
    }
    status = checked(s, "fmi2SerializeFMUstate",
                     inner.SerializedFMUstateSize(s->inner, st->inner, &payload));
    if (status > fmi2Warning) return status;
    if (size < HEADER_SIZE || size - HEADER_SIZE < payload) {
        shim_log(s, fmi2Error, "fmi2SerializeFMUstate: buffer of %lu bytes too small, %lu "
                 "needed", (unsigned long)size, (unsigned long)(HEADER_SIZE + payload));
        return fmi2Error;
    }
    status = checked(s, "fmi2SerializeFMUstate",
                     inner.SerializeFMUstate(s->inner, st->inner, bytes + HEADER_SIZE, payload));
    if (status > fmi2Warning) return status;
    memcpy(header, BYTES_MAGIC, 8);
    u32 = 1u; /* format version */
    memcpy(header + 8, &u32, 4);
    u32 = (uint32_t)st->machine;
    memcpy(header + 12, &u32, 4);
    memcpy(header + 16, &st->time, 8);
    u64 = (uint64_t)payload;
    memcpy(header + 24, &u64, 8);
    u32 = bytes_crc(header, header + HEADER_SIZE, payload);
    memcpy(header + 32, &u32, 4);
    return status;
}

/* Whether the inner library restores a deserialised state: a library that decodes without
 * validating (pythonfmu decodes in a static method, with no logger) validates when the state
 * is set. The state is tried on the instance, which then goes back to the state it had. */
static int inner_accepts(Shim *s, fmi2FMUstate candidate) {
    fmi2FMUstate current = NULL;
    fmi2Status trial, back;
    int refused;
    s->error_logged = 0;
    if (inner.GetFMUstate(s->inner, &current) > fmi2Warning || s->error_logged) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: cannot keep the instance's state "
                 "while the new one is checked");
        return 0;
    }
    trial = inner.SetFMUstate(s->inner, candidate);
    refused = trial > fmi2Warning || s->error_logged;
    s->error_logged = 0;
    back = inner.SetFMUstate(s->inner, current);
    inner.FreeFMUstate(s->inner, &current);
    if (back > fmi2Warning || s->error_logged) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: the instance's state could not be "
                 "restored after the check");
        return 0;
    }
    if (trial == fmi2Fatal) s->machine = FATAL;
    if (refused)
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: the bytes hold no state this FMU "
                 "can restore");
    return !refused;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Shim *s = begin(c, "fmi2DeSerializeFMUstate", ALLOWED_fmi2DeSerializeFMUstate);
    const unsigned char *header = (const unsigned char *)bytes;
    fmi2FMUstate inner_state = NULL;
    ShimState *st;
    uint32_t version, machine, crc;
    uint64_t payload;
    double time;
    fmi2Status status;
    if (s == NULL) return fmi2Error;
    if (bytes == NULL || FMUstate == NULL) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: NULL argument");
        return fmi2Error;
    }
    if (*FMUstate != NULL && state_of(*FMUstate) == NULL) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: *FMUstate is not an FMU state of "
                 "this FMU");
        return fmi2Error;
    }
    if (size < HEADER_SIZE || memcmp(header, BYTES_MAGIC, 8) != 0) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: not a serialised FMU state of this "
                 "FMU (bad header)");
        return fmi2Error;
    }
    memcpy(&version, header + 8, 4);
    memcpy(&machine, header + 12, 4);
    memcpy(&time, header + 16, 8);
    memcpy(&payload, header + 24, 8);
    memcpy(&crc, header + 32, 4);
    if (version != 1u || payload != (uint64_t)(size - HEADER_SIZE)) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: format version %u or payload size "
                 "%llu does not match (version 1, %lu bytes)", (unsigned)version,
                 (unsigned long long)payload, (unsigned long)(size - HEADER_SIZE));
        return fmi2Error;
    }
    if (bytes_crc(header, header + HEADER_SIZE, (size_t)payload) != crc) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: the bytes are corrupt (CRC-32 "
                 "mismatch)");
        return fmi2Error;
    }
    if (!(machine & ALL_STATES) || (machine & (machine - 1u)) != 0 || !isfinite(time)) {
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: invalid call-sequence state %u or "
                 "time %g", (unsigned)machine, time);
        return fmi2Error;
    }
    status = checked(s, "fmi2DeSerializeFMUstate",
                     inner.DeSerializeFMUstate(s->inner, bytes + HEADER_SIZE, (size_t)payload,
                                               &inner_state));
    if (status <= fmi2Warning && !inner_accepts(s, inner_state)) status = fmi2Error;
    if (status > fmi2Warning) {
        if (inner_state != NULL && s->machine != FATAL) inner.FreeFMUstate(s->inner, &inner_state);
        return status;
    }
    st = (ShimState *)*FMUstate;
    if (st != NULL) {
        fmi2FMUstate old = st->inner;
        if (old != NULL) inner.FreeFMUstate(st->owner->inner, &old);
        st->inner = inner_state;
    } else if ((st = new_state(s, inner_state)) == NULL) {
        inner.FreeFMUstate(s->inner, &inner_state);
        shim_log(s, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    st->machine = (int)machine;
    st->time = time;
    *FMUstate = st;
    return status;
}

/* ---- stepping ------------------------------------------------------------------------------ */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Shim *s = begin(c, "fmi2DoStep", ALLOWED_fmi2DoStep);
    double tol, t_end;
    fmi2Status status;
    if (s == NULL) return fmi2Error;
    if (!(isfinite(communicationStepSize) && communicationStepSize > 0.0)) {
        shim_log(s, fmi2Error, "fmi2DoStep: communicationStepSize = %g rejected: it must be "
                 "positive and finite", communicationStepSize);
        return fmi2Error;
    }
    tol = 64.0 * DBL_EPSILON * fmax(fmax(fabs(s->time), fabs(currentCommunicationPoint)),
                                    communicationStepSize);
    if (!isfinite(currentCommunicationPoint) ||
        fabs(currentCommunicationPoint - s->time) > tol) {
        shim_log(s, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %.17g rejected: the "
                 "FMU is at t = %.17g", currentCommunicationPoint, s->time);
        return fmi2Error;
    }
    t_end = currentCommunicationPoint + communicationStepSize;
    if (!(t_end > s->time)) {
        shim_log(s, fmi2Error, "fmi2DoStep: communicationStepSize = %g is below the resolution "
                 "of the time %.17g", communicationStepSize, s->time);
        return fmi2Error;
    }
    /* the inner library steps from its own time, which equals s->time within tol */
    status = checked(s, "fmi2DoStep",
                     inner.DoStep(s->inner, s->time, t_end - s->time,
                                  noSetFMUStatePriorToCurrentPoint));
    if (status <= fmi2Warning) s->time = t_end;
    else if (status == fmi2Discard) s->machine = STEP_FAILED;
    return status;
}

/* ---- unsupported optional functions: forwarded (the inner library refuses them) ------------ */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[],
                                        size_t nUnknown, const fmi2ValueReference known[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Shim *s = begin(c, "fmi2GetDirectionalDerivative", FORWARDED_fmi2GetDirectionalDerivative);
    if (s == NULL) return fmi2Error;
    if ((nUnknown > 0 && (unknown == NULL || dvUnknown == NULL)) ||
        (nKnown > 0 && (known == NULL || dvKnown == NULL))) {
        shim_log(s, fmi2Error, "fmi2GetDirectionalDerivative: NULL array");
        return fmi2Error;
    }
    return checked(s, "fmi2GetDirectionalDerivative",
                   inner.GetDirectionalDerivative(s->inner, unknown, nUnknown, known, nKnown,
                                                  dvKnown, dvUnknown));
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Shim *s = begin_values(c, "fmi2SetRealInputDerivatives",
                           FORWARDED_fmi2SetRealInputDerivatives, vr, nvr, value);
    if (s == NULL) return fmi2Error;
    if (nvr > 0 && order == NULL) {
        shim_log(s, fmi2Error, "fmi2SetRealInputDerivatives: order is NULL");
        return fmi2Error;
    }
    return checked(s, "fmi2SetRealInputDerivatives",
                   inner.SetRealInputDerivatives(s->inner, vr, nvr, order, value));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    Shim *s = begin_values(c, "fmi2GetRealOutputDerivatives",
                           FORWARDED_fmi2GetRealOutputDerivatives, vr, nvr, value);
    if (s == NULL) return fmi2Error;
    if (nvr > 0 && order == NULL) {
        shim_log(s, fmi2Error, "fmi2GetRealOutputDerivatives: order is NULL");
        return fmi2Error;
    }
    return checked(s, "fmi2GetRealOutputDerivatives",
                   inner.GetRealOutputDerivatives(s->inner, vr, nvr, order, value));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Shim *s = shim_of(c);
    if (s == NULL) return fmi2Error;
    s->error_logged = 0;
    shim_log(s, fmi2Error, "fmi2CancelStep: no step is ever in progress (steps are "
             "synchronous)");
    return fmi2Error;
}

/* ---- status: answered here, as the native framework does ------------------------------------ */
static fmi2Status status_unavailable(Shim *s, const char *function, int kind) {
    shim_log(s, fmi2Discard, "%s: status kind %d is not available (steps are synchronous)",
             function, kind);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Status *value) {
    Shim *s = begin(c, "fmi2GetStatus", ALLOWED_fmi2GetStatus);
    (void)value;
    if (s == NULL) return fmi2Error;
    return status_unavailable(s, "fmi2GetStatus", (int)kind);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind kind, fmi2Real *value) {
    Shim *s = begin(c, "fmi2GetRealStatus", ALLOWED_fmi2GetRealStatus);
    if (s == NULL) return fmi2Error;
    if (kind == fmi2LastSuccessfulTime && value != NULL) {
        *value = s->time;
        return fmi2OK;
    }
    return status_unavailable(s, "fmi2GetRealStatus", (int)kind);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind kind,
                                fmi2Integer *value) {
    Shim *s = begin(c, "fmi2GetIntegerStatus", ALLOWED_fmi2GetIntegerStatus);
    (void)value;
    if (s == NULL) return fmi2Error;
    return status_unavailable(s, "fmi2GetIntegerStatus", (int)kind);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind kind,
                                fmi2Boolean *value) {
    Shim *s = begin(c, "fmi2GetBooleanStatus", ALLOWED_fmi2GetBooleanStatus);
    if (s == NULL) return fmi2Error;
    if (kind == fmi2Terminated && value != NULL) {
        *value = fmi2False; /* the slave never asks to end the simulation */
        return fmi2OK;
    }
    return status_unavailable(s, "fmi2GetBooleanStatus", (int)kind);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind kind, fmi2String *value) {
    Shim *s = begin(c, "fmi2GetStringStatus", ALLOWED_fmi2GetStringStatus);
    (void)value;
    if (s == NULL) return fmi2Error;
    return status_unavailable(s, "fmi2GetStringStatus", (int)kind);
}
