/*
 * hostile_host.c: a generic hostile host for any FMU binary, FMI 2.0 or FMI 3.0, Co-Simulation
 * and Model Exchange, with no Python in the process (tests/robustness/test_hostile_host.py and
 * scripts/robustness_report.py build and run it; hostile_host.py writes its model file).
 *
 * Usage:
 *   hostile_host MODEL [--sequences N] [--steps N] [--seed S] [--states LIST]
 *                      [--threads N] [--sweep N] [--dump-state cs|me OUT] [--no-fork]
 *                      [--timeout S]
 *   --trace: every call and its status on stderr
 *   --sweep N: N hostile values per settable variable and interface type (default: all)
 *
 * MODEL is a small text file, one item a line (written from the modelDescription by
 * hostile_host.py):
 *   fmi 2|3            library PATH         token GUID          kinds cs|me ...
 *   states N           indicators N         timevr VR (FMI 3.0: the time variable)
 *   var VR R|I|B CAUSALITY VARIABILITY MIN|- MAX|- START|- NAME
 *
 * What it does (each unit of work runs in a forked child with an alarm, so a crash or a hang
 * is counted, not fatal; --no-fork runs them in this process, as under valgrind):
 *   - seeded random call sequences per kind: legal and illegal call orders, every settable
 *     variable set to extreme and non-finite values (NaN, +-inf, +-DBL_MAX, denormals, huge and
 *     negative integers, just outside the declared range), steps of hostile sizes and times;
 *     ME: an Euler integration with the event iteration, state jumps (huge finite states, big
 *     angle jumps) followed by the event iteration (bounded: more than MAX_EVENT_ITERATIONS
 *     fmi2NewDiscreteStates / fmi3UpdateDiscreteStates is a hang);
 *   - one sweep per settable variable: each hostile value set on a fresh instance, then
 *     initialisation and steps;
 *   - crafted FMU states (--states: a list of "cs|me FILE" lines; the files are made by
 *     sanitized_states.py, which knows the layout and recomputes the CRC-32): de-serialise,
 *     restore, step;
 *   - threads (--threads N): N sequences in N instances, one pthread each, concurrently, then
 *     the same sequences one after the other: the digests of every status and value read must
 *     be bit-identical.
 * After every call that returned OK or Warning, every Real output, local variable and
 * calculated parameter (and in ME every derivative and event indicator) is read; a read that returns OK with a non-finite value is a violation.
 * A call that returns Discard, Error or Fatal must have logged a message during that call. An
 * illegal call (a non-finite or out-of-range value, a step of non-positive size or at a wrong
 * time, a function of the other interface type) that returns OK is counted as accepted.
 * Each finding is printed as one line; the last line is the summary of counts. Exit 0 if the
 * host ran (whatever it found; the caller asserts on the counts), 1 on a usage error.
 */
#define _XOPEN_SOURCE 700
#define _DEFAULT_SOURCE /* MAP_ANONYMOUS */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"
#include "fmi2_api.h"

#define MAX_VARS 512
#define MAX_N 64
#define MAX_EVENT_ITERATIONS 100
#define MAX_JOBS 4096

/* ---- the model file ------------------------------------------------------------------------ */
typedef struct {
    unsigned vr;
    char type; /* R, I, B */
    char causality[32], variability[32], name[128];
    double min, max, start; /* NaN: none */
} Var;

static struct {
    int fmi, cs, me;
    char library[4096], token[256];
    size_t n_states, n_indicators;
    unsigned time_vr;
    int n_vars;
    Var vars[MAX_VARS];
    /* derived */
    int n_out;
    unsigned out_vr[MAX_VARS];
    int out_var[MAX_VARS];
} M;

static int read_model(const char *path) {
    FILE *f = fopen(path, "r");
    char line[1024];
    if (!f) return 0;
    while (fgets(line, sizeof line, f)) {
        char key[32], a[256], b[32], c[32], mn[64], mx[64], st[64], name[128];
        unsigned vr;
        if (sscanf(line, "%31s", key) != 1) continue;
        if (!strcmp(key, "fmi")) sscanf(line, "%*s %d", &M.fmi);
        else if (!strcmp(key, "library")) sscanf(line, "%*s %4095s", M.library);
        else if (!strcmp(key, "token")) sscanf(line, "%*s %255s", M.token);
        else if (!strcmp(key, "states")) sscanf(line, "%*s %zu", &M.n_states);
        else if (!strcmp(key, "indicators")) sscanf(line, "%*s %zu", &M.n_indicators);
        else if (!strcmp(key, "timevr")) sscanf(line, "%*s %u", &M.time_vr);
        else if (!strcmp(key, "kinds")) {
            M.cs = strstr(line, " cs") != NULL;
            M.me = strstr(line, " me") != NULL;
        } else if (!strcmp(key, "var") && M.n_vars < MAX_VARS &&
                   sscanf(line, "%*s %u %1s %31s %31s %63s %63s %63s %127s", &vr, a, b, c, mn,
                          mx, st, name) == 8) {
            Var *v = &M.vars[M.n_vars++];
            v->vr = vr;
            v->type = a[0];
            snprintf(v->causality, sizeof v->causality, "%s", b);
            snprintf(v->variability, sizeof v->variability, "%s", c);
            snprintf(v->name, sizeof v->name, "%s", name);
            v->min = strcmp(mn, "-") ? strtod(mn, NULL) : NAN;
            v->max = strcmp(mx, "-") ? strtod(mx, NULL) : NAN;
            v->start = strcmp(st, "-") ? strtod(st, NULL) : NAN;
            /* checked after every call: outputs, and the locals and calculated parameters a
             * host can read as well */
            if (v->type == 'R' && (!strcmp(v->causality, "output") ||
                                   !strcmp(v->causality, "local") ||
                                   !strcmp(v->causality, "calculatedParameter"))) {
                M.out_var[M.n_out] = M.n_vars - 1;
                M.out_vr[M.n_out++] = vr;
            }
        }
    }
    fclose(f);
    return (M.fmi == 2 || M.fmi == 3) && M.library[0] && M.token[0] && M.n_states <= MAX_N &&
           M.n_indicators <= MAX_N;
}

static int settable(const Var *v) {
    return !strcmp(v->causality, "parameter") || !strcmp(v->causality, "input");
}

/* ---- the FMU's functions -------------------------------------------------------------------- */
static Api A2; /* FMI 2.0 common + Co-Simulation */
static struct {
    fmi2EnterEventModeTYPE *enterEventMode;
    fmi2NewDiscreteStatesTYPE *newDiscreteStates;
    fmi2EnterContinuousTimeModeTYPE *enterContinuousTimeMode;
    fmi2CompletedIntegratorStepTYPE *completedIntegratorStep;
    fmi2SetTimeTYPE *setTime;
    fmi2SetContinuousStatesTYPE *setContinuousStates;
    fmi2GetContinuousStatesTYPE *getContinuousStates;
    fmi2GetDerivativesTYPE *getDerivatives;
    fmi2GetEventIndicatorsTYPE *getEventIndicators;
} ME2;

#define FMI3_FUNCTIONS(X)                                                                    \
    X(InstantiateCoSimulation) X(InstantiateModelExchange) X(FreeInstance)                   \
    X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate) X(Reset)               \
    X(GetFloat64) X(SetFloat64) X(GetInt32) X(SetInt32) X(GetBoolean) X(SetBoolean)          \
    X(DoStep) X(EnterEventMode) X(UpdateDiscreteStates) X(EnterContinuousTimeMode)           \
    X(CompletedIntegratorStep) X(SetTime) X(SetContinuousStates) X(GetContinuousStates)     \
    X(GetContinuousStateDerivatives) X(GetEventIndicators) X(GetFMUState) X(SetFMUState)     \
    X(FreeFMUState) X(SerializedFMUStateSize) X(SerializeFMUState) X(DeserializeFMUState)

static struct {
#define FMI3_FIELD(name) fmi3##name##TYPE *name;
    FMI3_FUNCTIONS(FMI3_FIELD)
#undef FMI3_FIELD
} A3;

static int load_functions(Library lib) {
    char missing[1024];
    int ok = 1;
#define LOAD_INTO(dst, symbol)                      \
    {                                               \
        void *f_ = library_symbol(lib, symbol);     \
        memcpy(&(dst), &f_, sizeof f_);             \
        if (!f_) {                                  \
            fprintf(stderr, "missing %s\n", symbol); \
            ok = 0;                                 \
        }                                           \
    }
    if (M.fmi == 2) {
        if (!load_api(lib, &A2, missing, sizeof missing)) {
            fprintf(stderr, "hostile_host: missing %s\n", missing);
            return 0;
        }
        if (M.me) {
            LOAD_INTO(ME2.enterEventMode, "fmi2EnterEventMode");
            LOAD_INTO(ME2.newDiscreteStates, "fmi2NewDiscreteStates");
            LOAD_INTO(ME2.enterContinuousTimeMode, "fmi2EnterContinuousTimeMode");
            LOAD_INTO(ME2.completedIntegratorStep, "fmi2CompletedIntegratorStep");
            LOAD_INTO(ME2.setTime, "fmi2SetTime");
            LOAD_INTO(ME2.setContinuousStates, "fmi2SetContinuousStates");
            LOAD_INTO(ME2.getContinuousStates, "fmi2GetContinuousStates");
            LOAD_INTO(ME2.getDerivatives, "fmi2GetDerivatives");
            LOAD_INTO(ME2.getEventIndicators, "fmi2GetEventIndicators");
        }
    } else {
#define FMI3_LOAD(name) LOAD_INTO(A3.name, "fmi3" #name)
        FMI3_FUNCTIONS(FMI3_LOAD)
#undef FMI3_LOAD
    }
#undef LOAD_INTO
    return ok;
}

/* ---- counters and one instance's context ---------------------------------------------------- */
typedef struct {
    long sequences, swept, calls, violations, missing_messages, accepted_illegal, crashes, hangs,
        states, states_accepted, thread_runs, thread_mismatches;
} Counts;

enum { CS = 0, ME = 1 };

typedef struct {
    void *inst;
    int kind, fmi;
    long messages;          /* messages of status Discard, Error or Fatal, counted by logger */
    uint64_t rng, digest;
    int quiet;              /* threads: findings are counted once, in the sequential runs */
    Counts *n;
    const char *job;        /* for the printed findings */
    double t;               /* CS: the current communication point; ME: the time */
    double x[MAX_N];        /* ME: the continuous states */
    fmi2CallbackFunctions callbacks; /* FMI 2.0: componentEnvironment = this context */
} Ctx;

static const char *status_text(int s) {
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return s >= 0 && s <= 5 ? names[s] : "illegal";
}

static void count_message(Ctx *ctx, int status) {
    if (ctx && status >= fmi2Discard) __atomic_add_fetch(&ctx->messages, 1, __ATOMIC_RELAXED);
}

static void logger2(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    (void)instance;
    (void)category;
    (void)message; /* the FMU escapes '%' and passes no arguments; not printed (noise) */
    count_message((Ctx *)env, (int)status);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                    fmi3String message) {
    (void)category;
    (void)message;
    count_message((Ctx *)env, (int)status);
}

static void finding(Ctx *ctx, long *counter, const char *fmt, ...) {
    va_list ap;
    (*counter)++;
    if (ctx->quiet) return;
    printf("%s fmi=%d kind=%s job=%s: ",
           counter == &ctx->n->violations         ? "VIOLATION"
           : counter == &ctx->n->missing_messages ? "NO-MESSAGE"
           : counter == &ctx->n->hangs            ? "HANG"
           : counter == &ctx->n->thread_mismatches ? "THREAD-MISMATCH"
                                                   : "ACCEPTED",
           ctx->fmi, ctx->kind == ME ? "me" : "cs", ctx->job);
    va_start(ap, fmt);
    vprintf(fmt, ap);
    va_end(ap);
    putchar('\n');
}

static void mix(Ctx *ctx, const void *data, size_t size) { /* FNV-1a of all that was read */
    const unsigned char *p = data;
    size_t i;
    for (i = 0; i < size; i++) ctx->digest = (ctx->digest ^ p[i]) * 1099511628211ull;
}

/* The bookkeeping of one call: counted, mixed into the digest, and a status of Discard or
 * worse without a message logged during the call is a finding. `before` is ctx->messages
 * before the call. */
static int opt_trace = 0; /* --trace: every call and its status on stderr */

static int done(Ctx *ctx, const char *call, long before, int status) {
    ctx->n->calls++;
    if (opt_trace) fprintf(stderr, "%s %s -> %s\n", ctx->job, call, status_text(status));
    mix(ctx, &status, sizeof status);
    if (status >= fmi2Discard && ctx->messages == before)
        finding(ctx, &ctx->n->missing_messages, "%s returned %s with no message logged", call,
                status_text(status));
    return status;
}

/* An illegal call that was accepted. */
static void must_refuse(Ctx *ctx, const char *call, int status, const char *why) {
    if (status <= fmi2Warning)
        finding(ctx, &ctx->n->accepted_illegal, "%s returned %s for %s", call,
                status_text(status), why);
}

/* ---- random numbers and hostile values ------------------------------------------------------ */
static uint64_t next(Ctx *ctx) { /* splitmix64 */
    uint64_t z = (ctx->rng += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
static double uniform(Ctx *ctx) { return (double)(next(ctx) >> 11) * 0x1.0p-53; }
static int below(Ctx *ctx, int n) { return (int)(next(ctx) % (uint64_t)n); }

#define N_HOSTILE_REALS 24
/* Hostile value k of a Real; *illegal: a value the FMU must refuse (non-finite, or outside
 * the declared range). */
static double hostile_real(const Var *v, int k, Ctx *ctx) {
    const double s = isnan(v->start) ? 1.0 : v->start;
    switch (k) {
        case 0: return NAN;
        case 1: return INFINITY;
        case 2: return -INFINITY;
        case 3: return DBL_MAX;
        case 4: return -DBL_MAX;
        case 5: return DBL_MIN / 4.0; /* denormal */
        case 6: return -4.9e-324;
        case 7: return 0.0;
        case 8: return -0.0;
        case 9: return 1e300;
        case 10: return -1e300;
        case 11: return 1e-300;
        case 12: return isnan(v->min) ? -1e308 : v->min;
        case 13: return isnan(v->max) ? 1e308 : v->max;
        case 14: return isnan(v->min) ? -1.0 : nextafter(v->min, -INFINITY);
        case 15: return isnan(v->max) ? 2.0 : nextafter(v->max, INFINITY);
        case 16: return s * 1e6;
        case 17: return -s;
        case 18: return s + 2.0 * M_PI * 1e9;
        case 19: return 1.8e305;
        case 20: return 9007199254740993.0;
        case 21: return -1e10;
        case 22: return ldexp(1.0, 1023) * (uniform(ctx) + 1.0) / 2.0;
        default:
            return (below(ctx, 2) ? -1.0 : 1.0) * pow(10.0, -320.0 + 628.0 * uniform(ctx));
    }
}

#define N_HOSTILE_INTS 13
static int hostile_int(const Var *v, int k, Ctx *ctx) {
    const double lo = isnan(v->min) ? -1e9 : v->min, hi = isnan(v->max) ? 1e9 : v->max;
    switch (k) {
        case 0: return INT_MIN;
        case 1: return INT_MAX;
        case 2: return -1;
        case 3: return 0;
        case 4: return 1;
        case 5: return 2;
        case 6: return lo > INT_MIN ? (int)lo - 1 : INT_MIN;
        case 7: return hi < INT_MAX ? (int)hi + 1 : INT_MAX;
        case 8: return (int)lo;
        case 9: return (int)hi;
        case 10: return 1000000;
        case 11: return -1000000;
        default: return (int)(next(ctx) & 0xffffffffu);
    }
}

static int out_of_range(const Var *v, double x) {
    return !isfinite(x) || (!isnan(v->min) && x < v->min) || (!isnan(v->max) && x > v->max);
}

/* A legal value: the start value, or a value inside the declared range near it. */
static double legal_value(const Var *v, Ctx *ctx) {
    double x = isnan(v->start) ? 0.0 : v->start;
    if (v->type == 'R' && below(ctx, 2)) x *= 1.0 + 0.2 * (uniform(ctx) - 0.5);
    if (out_of_range(v, x)) x = isnan(v->start) ? (isnan(v->min) ? 0.0 : v->min) : v->start;
    return x;
}

/* ---- calls on any FMI version ---------------------------------------------------------------- */
/* the message count is taken before the call (a comma: argument order is unspecified) */
#define CALL(ctx, name, expr) (before_ = (ctx)->messages, done(ctx, name, before_, (expr)))
#define DECL long before_ = 0; (void)before_

static int set_value(Ctx *ctx, const Var *v, double x) {
    DECL;
    unsigned vr = v->vr;
    if (v->type == 'R') {
        fmi2Real r = x;
        return M.fmi == 2 ? CALL(ctx, "SetReal", A2.setReal(ctx->inst, &vr, 1, &r))
                          : CALL(ctx, "SetFloat64", A3.SetFloat64(ctx->inst, &vr, 1, &r, 1));
    }
    if (v->type == 'I') {
        fmi2Integer i = (fmi2Integer)x;
        return M.fmi == 2 ? CALL(ctx, "SetInteger", A2.setInteger(ctx->inst, &vr, 1, &i))
                          : CALL(ctx, "SetInt32", A3.SetInt32(ctx->inst, &vr, 1, &i, 1));
    }
    if (M.fmi == 2) {
        fmi2Boolean b = (fmi2Boolean)x;
        return CALL(ctx, "SetBoolean", A2.setBoolean(ctx->inst, &vr, 1, &b));
    }
    {
        fmi3Boolean b = x != 0.0; /* an fmi3Boolean is a C bool: 0 or 1 only */
        return CALL(ctx, "SetBoolean", A3.SetBoolean(ctx->inst, &vr, 1, &b, 1));
    }
}

/* Sets a hostile or legal value of v; an illegal value must be refused. */
static void set_hostile(Ctx *ctx, const Var *v, int hostile) {
    double x;
    int k = -1, s;
    char what[320];
    if (!hostile) {
        x = legal_value(v, ctx);
    } else if (v->type == 'R') {
        x = hostile_real(v, k = below(ctx, N_HOSTILE_REALS), ctx);
    } else if (v->type == 'I') {
        x = hostile_int(v, k = below(ctx, N_HOSTILE_INTS), ctx);
    } else {
        x = M.fmi == 2 ? (double)(below(ctx, 4) - 1) : (double)below(ctx, 2);
    }
    s = set_value(ctx, v, x);
    snprintf(what, sizeof what, "%s = %.17g", v->name, x);
    if (v->type != 'B' && out_of_range(v, x)) must_refuse(ctx, "Set", s, what);
    if (v->type == 'B' && x != 0.0 && x != 1.0) must_refuse(ctx, "SetBoolean", s, what);
}

static void *instantiate(Ctx *ctx, int kind, const char *token) {
    DECL;
    long before = ctx->messages;
    void *inst;
    ctx->kind = kind;
    if (M.fmi == 2) {
        ctx->callbacks = (fmi2CallbackFunctions){logger2, calloc, free, NULL, ctx};
        inst = A2.instantiate("hostile", kind == ME ? fmi2ModelExchange : fmi2CoSimulation,
                              token, "", &ctx->callbacks, fmi2False, fmi2False);
    } else if (kind == ME) {
        inst = A3.InstantiateModelExchange("hostile", token, "", fmi3False, fmi3False, ctx,
                                           logger3);
    } else {
        inst = A3.InstantiateCoSimulation("hostile", token, "", fmi3False, fmi3False,
                                          fmi3False, fmi3False, NULL, 0, ctx, logger3, NULL);
    }
    done(ctx, "Instantiate", before, inst ? fmi2OK : fmi2Error);
    return inst;
}

static void free_instance(Ctx *ctx) {
    if (!ctx->inst) return;
    if (M.fmi == 2) A2.freeInstance(ctx->inst);
    else A3.FreeInstance(ctx->inst);
    ctx->inst = NULL;
    ctx->n->calls++;
}

static int enter_init(Ctx *ctx) {
    DECL;
    if (M.fmi == 2) {
        int s = CALL(ctx, "SetupExperiment",
                     A2.setupExperiment(ctx->inst, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        if (s > fmi2Warning) return s;
        return CALL(ctx, "EnterInitializationMode", A2.enterInitializationMode(ctx->inst));
    }
    return CALL(ctx, "EnterInitializationMode",
                A3.EnterInitializationMode(ctx->inst, fmi3False, 0.0, 0.0, fmi3False, 0.0));
}

static int exit_init(Ctx *ctx) {
    DECL;
    return M.fmi == 2 ? CALL(ctx, "ExitInitializationMode", A2.exitInitializationMode(ctx->inst))
                      : CALL(ctx, "ExitInitializationMode", A3.ExitInitializationMode(ctx->inst));
}

static int do_step(Ctx *ctx, double t, double h) {
    DECL;
    if (M.fmi == 2) return CALL(ctx, "DoStep", A2.doStep(ctx->inst, t, h, fmi2True));
    {
        fmi3Boolean event, terminate, early;
        fmi3Float64 last;
        return CALL(ctx, "DoStep",
                    A3.DoStep(ctx->inst, t, h, fmi3True, &event, &terminate, &early, &last));
    }
}

static int set_time(Ctx *ctx, double t) {
    DECL;
    return M.fmi == 2 ? CALL(ctx, "SetTime", ME2.setTime(ctx->inst, t))
                      : CALL(ctx, "SetTime", A3.SetTime(ctx->inst, t));
}

static int set_states(Ctx *ctx, const double *x) {
    DECL;
    return M.fmi == 2
               ? CALL(ctx, "SetContinuousStates", ME2.setContinuousStates(ctx->inst, x, M.n_states))
               : CALL(ctx, "SetContinuousStates", A3.SetContinuousStates(ctx->inst, x, M.n_states));
}

static int get_states(Ctx *ctx, double *x) {
    DECL;
    return M.fmi == 2
               ? CALL(ctx, "GetContinuousStates", ME2.getContinuousStates(ctx->inst, x, M.n_states))
               : CALL(ctx, "GetContinuousStates", A3.GetContinuousStates(ctx->inst, x, M.n_states));
}

static int get_derivatives(Ctx *ctx, double *dx) {
    DECL;
    return M.fmi == 2 ? CALL(ctx, "GetDerivatives", ME2.getDerivatives(ctx->inst, dx, M.n_states))
                      : CALL(ctx, "GetContinuousStateDerivatives",
                             A3.GetContinuousStateDerivatives(ctx->inst, dx, M.n_states));
}

static int get_indicators(Ctx *ctx, double *z) {
    DECL;
    return M.fmi == 2
               ? CALL(ctx, "GetEventIndicators", ME2.getEventIndicators(ctx->inst, z, M.n_indicators))
               : CALL(ctx, "GetEventIndicators", A3.GetEventIndicators(ctx->inst, z, M.n_indicators));
}

static int enter_event_mode(Ctx *ctx) {
    DECL;
    return M.fmi == 2 ? CALL(ctx, "EnterEventMode", ME2.enterEventMode(ctx->inst))
                      : CALL(ctx, "EnterEventMode", A3.EnterEventMode(ctx->inst));
}

static int enter_continuous(Ctx *ctx) {
    DECL;
    return M.fmi == 2 ? CALL(ctx, "EnterContinuousTimeMode", ME2.enterContinuousTimeMode(ctx->inst))
                      : CALL(ctx, "EnterContinuousTimeMode", A3.EnterContinuousTimeMode(ctx->inst));
}

static int completed_step(Ctx *ctx, int *event) {
    DECL;
    int s;
    if (M.fmi == 2) {
        fmi2Boolean e = fmi2False, t = fmi2False;
        s = CALL(ctx, "CompletedIntegratorStep",
                 ME2.completedIntegratorStep(ctx->inst, fmi2True, &e, &t));
        *event = e != fmi2False;
    } else {
        fmi3Boolean e = fmi3False, t = fmi3False;
        s = CALL(ctx, "CompletedIntegratorStep",
                 A3.CompletedIntegratorStep(ctx->inst, fmi3True, &e, &t));
        *event = e;
    }
    return s;
}

/* The event iteration: update the discrete states until none is needed (bounded). Returns the
 * last status; a non-terminating iteration is a hang. */
static int event_iteration(Ctx *ctx, const char *after) {
    DECL;
    int k, s = fmi2OK, needed = 1;
    for (k = 0; k < MAX_EVENT_ITERATIONS && needed; k++) {
        if (M.fmi == 2) {
            fmi2EventInfo info;
            memset(&info, 0, sizeof info);
            s = CALL(ctx, "NewDiscreteStates", ME2.newDiscreteStates(ctx->inst, &info));
            needed = info.newDiscreteStatesNeeded != fmi2False;
        } else {
            fmi3Boolean need = fmi3False, term, nom, val, def;
            fmi3Float64 next_time;
            s = CALL(ctx, "UpdateDiscreteStates",
                     A3.UpdateDiscreteStates(ctx->inst, &need, &term, &nom, &val, &def,
                                             &next_time));
            needed = need;
        }
        if (s > fmi2Warning) return s;
    }
    if (needed)
        finding(ctx, &ctx->n->hangs, "event iteration after %s: newDiscreteStatesNeeded still "
                "true after %d iterations", after, MAX_EVENT_ITERATIONS);
    return needed ? fmi2Error : s;
}

static int terminate(Ctx *ctx) {
    DECL;
    return M.fmi == 2 ? CALL(ctx, "Terminate", A2.terminate(ctx->inst))
                      : CALL(ctx, "Terminate", A3.Terminate(ctx->inst));
}

static int reset(Ctx *ctx) {
    DECL;
    return M.fmi == 2 ? CALL(ctx, "Reset", A2.reset(ctx->inst))
                      : CALL(ctx, "Reset", A3.Reset(ctx->inst));
}

/* ---- the check after a call ------------------------------------------------------------------ */
static void check_values(Ctx *ctx, const char *after, const double *values, size_t n,
                         const char *what, int status) {
    size_t k;
    if (status > fmi2Warning) return;
    mix(ctx, values, n * sizeof *values);
    for (k = 0; k < n; k++)
        if (!isfinite(values[k])) {
            if (what[0] == 'o')
                finding(ctx, &ctx->n->violations, "after %s: %s %s = %g (read with status %s)",
                        after, M.vars[M.out_var[k]].causality, M.vars[M.out_var[k]].name,
                        values[k], status_text(status));
            else
                finding(ctx, &ctx->n->violations, "after %s: %s %lu = %g (read with status %s)",
                        after, what, (unsigned long)k, values[k], status_text(status));
        }
}

/* After a call that returned OK or Warning: every Real output, and in ME every derivative and
 * event indicator, read and checked. */
static void check(Ctx *ctx, const char *after, int status) {
    DECL;
    double v[MAX_VARS];
    int s;
    if (status > fmi2Warning || !ctx->inst) return;
    if (M.n_out) {
        s = M.fmi == 2 ? CALL(ctx, "GetReal", A2.getReal(ctx->inst, M.out_vr, (size_t)M.n_out, v))
                       : CALL(ctx, "GetFloat64", A3.GetFloat64(ctx->inst, M.out_vr,
                                                               (size_t)M.n_out, v,
                                                               (size_t)M.n_out));
        check_values(ctx, after, v, (size_t)M.n_out, "output", s);
    }
    if (ctx->kind == ME) {
        if (M.n_states) check_values(ctx, after, v, M.n_states, "derivative",
                                     get_derivatives(ctx, v));
        if (M.n_indicators) check_values(ctx, after, v, M.n_indicators, "event indicator",
                                         get_indicators(ctx, v));
    }
}

/* ---- building blocks of the sequences ------------------------------------------------------- */
/* Initialisation with the values set so far; ME: the event iteration and continuous-time
 * mode, and the states read. Returns 1 if the instance is ready to step. */
static int initialise(Ctx *ctx, int hostile_sets) {
    int k, s;
    if ((s = enter_init(ctx)) > fmi2Warning) return 0;
    for (k = 0; k < hostile_sets; k++) {
        const Var *v = &M.vars[below(ctx, M.n_vars)];
        if (settable(v)) set_hostile(ctx, v, below(ctx, 3) == 0);
    }
    if ((s = exit_init(ctx)) > fmi2Warning) return 0;
    check(ctx, "ExitInitializationMode", s);
    ctx->t = 0.0;
    if (ctx->kind == ME) {
        if (event_iteration(ctx, "initialisation") > fmi2Warning) return 0;
        if ((s = enter_continuous(ctx)) > fmi2Warning) return 0;
        if (M.n_states && get_states(ctx, ctx->x) > fmi2Warning) return 0;
        check(ctx, "EnterContinuousTimeMode", s);
    }
    return 1;
}

/* ME: one explicit Euler step of size h, with the event handling a host does. */
static int me_step(Ctx *ctx, double h) {
    double dx[MAX_N];
    size_t i;
    int s, event = 0;
    if (M.n_states && get_derivatives(ctx, dx) > fmi2Warning) return 0;
    for (i = 0; i < M.n_states; i++) ctx->x[i] += h * dx[i];
    if ((s = set_time(ctx, ctx->t + h)) > fmi2Warning) return 0;
    ctx->t += h;
    if (M.n_states && (s = set_states(ctx, ctx->x)) > fmi2Warning) return 0;
    check(ctx, "SetContinuousStates", s);
    if ((s = completed_step(ctx, &event)) > fmi2Warning) return 0;
    check(ctx, "CompletedIntegratorStep", s);
    if (event || below(ctx, 8) == 0) {
        if ((s = enter_event_mode(ctx)) > fmi2Warning) return 0;
        if ((s = event_iteration(ctx, "an integrator step")) > fmi2Warning) return 0;
        check(ctx, "NewDiscreteStates", s);
        if ((s = enter_continuous(ctx)) > fmi2Warning) return 0;
        if (M.n_states && get_states(ctx, ctx->x) > fmi2Warning) return 0;
    }
    return 1;
}

/* ME: a jump of the continuous states (huge finite values, big angle jumps), then the event
 * iteration a host makes after a state change. */
static int state_jump(Ctx *ctx) {
    double x[MAX_N];
    size_t i;
    int s;
    char what[64];
    if (!M.n_states) return 1;
    memcpy(x, ctx->x, sizeof x);
    for (i = 0; i < M.n_states; i++) {
        if (below(ctx, 2)) continue;
        switch (below(ctx, 9)) {
            case 0: x[i] = 1e300; break;
            case 1: x[i] = -1e300; break;
            case 2: x[i] = DBL_MAX; break;
            case 3: x[i] = -DBL_MAX; break;
            case 4: x[i] += 2.0 * M_PI * 1e9; break;
            case 5: x[i] += 2.0 * M_PI * (double)(next(ctx) % 100000000); break;
            case 6: x[i] *= 1e12; break;
            case 7: x[i] = 4.9e-324; break;
            default: x[i] = (below(ctx, 2) ? -1.0 : 1.0) * pow(10.0, 308.0 * uniform(ctx));
        }
    }
    snprintf(what, sizeof what, "a state jump");
    s = set_states(ctx, x);
    if (s > fmi2Warning) return 1; /* refused: the instance is as it was */
    memcpy(ctx->x, x, sizeof x);
    check(ctx, "SetContinuousStates (state jump)", s);
    if ((s = enter_event_mode(ctx)) > fmi2Warning) return 0;
    if ((s = event_iteration(ctx, what)) > fmi2Warning) return 0;
    check(ctx, "NewDiscreteStates (after a state jump)", s);
    if ((s = enter_continuous(ctx)) > fmi2Warning) return 0;
    if (get_states(ctx, ctx->x) > fmi2Warning) return 0;
    return 1;
}

/* Get, serialise, de-serialise and restore the FMU state (the values must be unchanged). */
static int state_round_trip(Ctx *ctx) {
    DECL;
    void *taken = NULL, *copy = NULL;
    size_t size = 0;
    unsigned char *bytes = NULL;
    int s;
    if (M.fmi == 2) {
        if (CALL(ctx, "GetFMUstate", A2.getFMUstate(ctx->inst, &taken)) > fmi2Warning) return 0;
        s = CALL(ctx, "SerializedFMUstateSize", A2.serializedFMUstateSize(ctx->inst, taken, &size));
        if (s <= fmi2Warning && (bytes = malloc(size ? size : 1)) != NULL &&
            CALL(ctx, "SerializeFMUstate", A2.serializeFMUstate(ctx->inst, taken, (fmi2Byte *)bytes,
                                                                size)) <= fmi2Warning &&
            CALL(ctx, "DeSerializeFMUstate", A2.deSerializeFMUstate(ctx->inst, (fmi2Byte *)bytes,
                                                                    size, &copy)) <= fmi2Warning)
            s = CALL(ctx, "SetFMUstate", A2.setFMUstate(ctx->inst, copy));
        else
            s = fmi2Error;
        A2.freeFMUstate(ctx->inst, &taken);
        if (copy) A2.freeFMUstate(ctx->inst, &copy);
    } else {
        if (CALL(ctx, "GetFMUState", A3.GetFMUState(ctx->inst, &taken)) > fmi2Warning) return 0;
        s = CALL(ctx, "SerializedFMUStateSize", A3.SerializedFMUStateSize(ctx->inst, taken, &size));
        if (s <= fmi2Warning && (bytes = malloc(size ? size : 1)) != NULL &&
            CALL(ctx, "SerializeFMUState", A3.SerializeFMUState(ctx->inst, taken, bytes, size)) <=
                fmi2Warning &&
            CALL(ctx, "DeserializeFMUState", A3.DeserializeFMUState(ctx->inst, bytes, size,
                                                                    &copy)) <= fmi2Warning)
            s = CALL(ctx, "SetFMUState", A3.SetFMUState(ctx->inst, copy));
        else
            s = fmi2Error;
        A3.FreeFMUState(ctx->inst, &taken);
        if (copy) A3.FreeFMUState(ctx->inst, &copy);
    }
    free(bytes);
    check(ctx, "SetFMUstate (round trip)", s);
    return s <= fmi2Warning;
}

/* Calls that are illegal now, each must be refused (with a message, checked by done()). */
static void illegal_call(Ctx *ctx) {
    DECL;
    double x[MAX_N], h;
    size_t i;
    int s;
    switch (below(ctx, 7)) {
        case 0: /* a step of a hostile size */
            h = (double[]){0.0, -1e-3, NAN, INFINITY, -INFINITY, -0.0}[below(ctx, 6)];
            if (ctx->kind == CS) must_refuse(ctx, "DoStep", do_step(ctx, ctx->t, h),
                                             "a non-positive or non-finite step size");
            break;
        case 1: /* a step at a wrong time */
            if (ctx->kind == CS)
                must_refuse(ctx, "DoStep", do_step(ctx, ctx->t + (below(ctx, 2) ? 1.0 : -1.0)
                                                             * (1e-3 + fabs(ctx->t)), 1e-4),
                            "a wrong current communication point");
            break;
        case 2: /* the other interface type */
            if (ctx->kind == ME) {
                must_refuse(ctx, "DoStep", do_step(ctx, ctx->t, 1e-4), "a Model Exchange instance");
            } else if (M.me) {
                s = set_time(ctx, ctx->t);
                must_refuse(ctx, "SetTime", s, "a Co-Simulation instance");
            }
            break;
        case 3: /* ME: a non-finite time or state */
            if (ctx->kind == ME) {
                must_refuse(ctx, "SetTime", set_time(ctx, (double[]){NAN, INFINITY, -1.0}[below(ctx, 3)]),
                            "a non-finite time or a time before the start");
                if (M.n_states) {
                    for (i = 0; i < M.n_states; i++) x[i] = ctx->x[i];
                    x[below(ctx, (int)M.n_states)] = below(ctx, 2) ? NAN : -INFINITY;
                    must_refuse(ctx, "SetContinuousStates", set_states(ctx, x), "a non-finite state");
                }
            }
            break;
        case 4: /* initialisation again */
            must_refuse(ctx, "EnterInitializationMode", enter_init(ctx), "an initialised instance");
            break;
        case 5: /* a non-settable variable or an unknown value reference */
            {
                const Var *v = &M.vars[below(ctx, M.n_vars)];
                if (!strcmp(v->causality, "output") || !strcmp(v->causality, "local") ||
                    !strcmp(v->variability, "fixed") || !strcmp(v->variability, "constant")) {
                    char what[320];
                    snprintf(what, sizeof what, "%s (%s, %s) after initialisation", v->name,
                             v->causality, v->variability);
                    must_refuse(ctx, "Set", set_value(ctx, v, legal_value(v, ctx)), what);
                }
            }
            break;
        default:
            {
                unsigned vr = 0x7ffffff0u;
                fmi2Real r = 0.0;
                s = M.fmi == 2 ? CALL(ctx, "SetReal", A2.setReal(ctx->inst, &vr, 1, &r))
                               : CALL(ctx, "SetFloat64", A3.SetFloat64(ctx->inst, &vr, 1, &r, 1));
                must_refuse(ctx, "SetReal", s, "an unknown value reference");
            }
    }
}

/* ---- the jobs ---------------------------------------------------------------------------------- */
/* One random sequence of `steps` operations on one instance of `kind`. */
static void sequence(Ctx *ctx, int kind, int steps) {
    int k, ready, s;
    ctx->n->sequences++;
    if (below(ctx, 10) == 0) { /* a wrong token must be refused */
        ctx->inst = instantiate(ctx, kind, "{00000000-0000-0000-0000-000000000000}");
        if (ctx->inst) {
            finding(ctx, &ctx->n->accepted_illegal, "Instantiate accepted a wrong token");
            free_instance(ctx);
        }
    }
    ctx->inst = instantiate(ctx, kind, M.token);
    if (!ctx->inst) return;
    if (below(ctx, 4) == 0) /* before initialisation */
        must_refuse(ctx, kind == CS ? "DoStep" : "EnterEventMode",
                    kind == CS ? do_step(ctx, 0.0, 1e-4) : enter_event_mode(ctx),
                    "an instance not initialised");
    for (k = below(ctx, 5); k > 0; k--) {
        const Var *v = &M.vars[below(ctx, M.n_vars)];
        if (settable(v)) set_hostile(ctx, v, below(ctx, 2));
    }
    ready = initialise(ctx, below(ctx, 3));
    for (k = 0; k < steps; k++) {
        int op = below(ctx, 100);
        if (!ready) { /* after a refusal or a failed step: reset and initialise again */
            if (reset(ctx) > fmi2Warning) break;
            ready = initialise(ctx, 0);
            if (!ready) break;
            continue;
        }
        if (op < 45) {
            if (ctx->kind == CS) {
                double h = below(ctx, 10) ? 1e-4 * (1.0 + 99.0 * uniform(ctx))
                                          : (double[]){1e-12, 0.1, 5e-324}[below(ctx, 3)];
                s = do_step(ctx, ctx->t, h);
                if (s <= fmi2Warning) ctx->t += h;
                else ready = 0;
                check(ctx, "DoStep", s);
            } else {
                ready = me_step(ctx, below(ctx, 10) ? 1e-5 : 1e-3);
            }
        } else if (op < 65) {
            const Var *v = &M.vars[below(ctx, M.n_vars)];
            if (settable(v)) {
                set_hostile(ctx, v, below(ctx, 2));
                check(ctx, "Set", fmi2OK);
            }
        } else if (op < 75) {
            if (ctx->kind == ME) ready = state_jump(ctx);
            else illegal_call(ctx);
        } else if (op < 87) {
            illegal_call(ctx);
        } else if (op < 94) {
            ready = state_round_trip(ctx);
        } else if (op < 97) {
            ready = 0; /* reset and initialise again */
        } else {
            if (terminate(ctx) <= fmi2Warning) {
                int st = ctx->kind == CS ? do_step(ctx, ctx->t, 1e-4) : set_time(ctx, ctx->t);
                must_refuse(ctx, ctx->kind == CS ? "DoStep" : "SetTime", st,
                            "a terminated instance");
            }
            ready = 0;
        }
    }
    free_instance(ctx);
}

/* Every hostile value of variable v on a fresh instance each: set before initialisation
 * (parameters) or after it (inputs, tunable parameters), then steps. */
static int opt_sweep = 1000;

static void sweep(Ctx *ctx, int kind, const Var *v) {
    int k, n = v->type == 'R' ? N_HOSTILE_REALS : v->type == 'I' ? N_HOSTILE_INTS : 4, j, s;
    int offset = below(ctx, n);
    for (k = 0; k < n; k++) {
        double x;
        /* --sweep N: N of the values, from a seeded offset (all, by default) */
        if ((k - offset + n) % n >= opt_sweep) continue;
        x = v->type == 'R' ? hostile_real(v, k, ctx)
                   : v->type == 'I' ? hostile_int(v, k, ctx) : (double)(k - 1);
        char what[320];
        int after = !strcmp(v->causality, "input") || !strcmp(v->variability, "tunable");
        if (M.fmi == 3 && v->type == 'B' && x != 0.0 && x != 1.0) continue;
        ctx->n->swept++;
        ctx->inst = instantiate(ctx, kind, M.token);
        if (!ctx->inst) return;
        snprintf(what, sizeof what, "%s = %.17g", v->name, x);
        if (!after) {
            s = set_value(ctx, v, x);
            if (out_of_range(v, x) || (v->type == 'B' && x != 0.0 && x != 1.0))
                must_refuse(ctx, "Set", s, what);
        }
        if (initialise(ctx, 0)) {
            if (after) {
                s = set_value(ctx, v, x);
                if (out_of_range(v, x) || (v->type == 'B' && x != 0.0 && x != 1.0))
                    must_refuse(ctx, "Set", s, what);
                check(ctx, what, s);
            }
            for (j = 0; j < 3; j++) {
                if (kind == CS) {
                    s = do_step(ctx, ctx->t, 1e-3);
                    check(ctx, what, s);
                    if (s > fmi2Warning) break;
                    ctx->t += 1e-3;
                } else if (!me_step(ctx, 1e-5)) {
                    break;
                }
            }
        }
        free_instance(ctx);
    }
}

/* The current time of an instance whose state was restored. */
static int restored_time(Ctx *ctx, double *t) {
    DECL;
    if (M.fmi == 2) {
        if (ctx->kind == CS)
            return CALL(ctx, "GetRealStatus", A2.getRealStatus(ctx->inst, fmi2LastSuccessfulTime,
                                                                t)) <= fmi2Warning;
        /* ME: the time is not readable in FMI 2.0; the dumped states are at t = 0.0002 s */
        *t = 2e-4;
        return 1;
    }
    return CALL(ctx, "GetFloat64", A3.GetFloat64(ctx->inst, &M.time_vr, 1, t, 1)) <= fmi2Warning;
}

/* A crafted state on a fresh initialised instance: de-serialise, restore, check, step. */
static void crafted_state(Ctx *ctx, int kind, const char *path) {
    DECL;
    size_t size = 0;
    unsigned char *bytes = read_bytes(path, &size);
    void *state = NULL;
    int s, k;
    ctx->n->states++;
    ctx->inst = instantiate(ctx, kind, M.token);
    if (!bytes || !ctx->inst || !initialise(ctx, 0)) goto out;
    s = M.fmi == 2 ? CALL(ctx, "DeSerializeFMUstate",
                          A2.deSerializeFMUstate(ctx->inst, (fmi2Byte *)bytes, size, &state))
                   : CALL(ctx, "DeserializeFMUState",
                          A3.DeserializeFMUState(ctx->inst, bytes, size, &state));
    if (s > fmi2Warning) goto out;
    s = M.fmi == 2 ? CALL(ctx, "SetFMUstate", A2.setFMUstate(ctx->inst, state))
                   : CALL(ctx, "SetFMUState", A3.SetFMUState(ctx->inst, state));
    if (M.fmi == 2) A2.freeFMUstate(ctx->inst, &state);
    else A3.FreeFMUState(ctx->inst, &state);
    if (s > fmi2Warning) goto out;
    ctx->n->states_accepted++;
    check(ctx, "SetFMUstate (crafted)", s);
    if (!restored_time(ctx, &ctx->t)) goto out;
    if (kind == ME && M.n_states && get_states(ctx, ctx->x) > fmi2Warning) goto out;
    for (k = 0; k < 3; k++) {
        if (kind == CS) {
            s = do_step(ctx, ctx->t, 1e-4);
            check(ctx, "DoStep (crafted state)", s);
            if (s > fmi2Warning) break;
            ctx->t += 1e-4;
        } else if (!me_step(ctx, 1e-5)) {
            break;
        }
    }
out:
    free_instance(ctx);
    free(bytes);
}

/* A state after a short run (the base of the crafted states). */
static int dump_state(Ctx *ctx, int kind, const char *out) {
    void *state = NULL;
    size_t size = 0;
    unsigned char *bytes = NULL;
    int k, ok = 0;
    FILE *f;
    ctx->inst = instantiate(ctx, kind, M.token);
    if (!ctx->inst || !initialise(ctx, 0)) goto out;
    for (k = 0; k < 20; k++) {
        if (kind == CS ? do_step(ctx, ctx->t, 1e-5) > fmi2Warning : !me_step(ctx, 1e-5)) goto out;
        ctx->t += kind == CS ? 1e-5 : 0.0;
    }
    if (M.fmi == 2) {
        ok = A2.getFMUstate(ctx->inst, &state) == fmi2OK &&
             A2.serializedFMUstateSize(ctx->inst, state, &size) == fmi2OK &&
             (bytes = malloc(size)) != NULL &&
             A2.serializeFMUstate(ctx->inst, state, (fmi2Byte *)bytes, size) == fmi2OK;
        if (state) A2.freeFMUstate(ctx->inst, &state);
    } else {
        ok = A3.GetFMUState(ctx->inst, &state) == fmi3OK &&
             A3.SerializedFMUStateSize(ctx->inst, state, &size) == fmi3OK &&
             (bytes = malloc(size)) != NULL &&
             A3.SerializeFMUState(ctx->inst, state, bytes, size) == fmi3OK;
        if (state) A3.FreeFMUState(ctx->inst, &state);
    }
    if (ok && (f = fopen(out, "wb")) != NULL) {
        ok = fwrite(bytes, 1, size, f) == size;
        fclose(f);
    } else {
        ok = 0;
    }
out:
    free(bytes);
    free_instance(ctx);
    return ok;
}

static void add(Counts *a, const Counts *b);

/* ---- threads ----------------------------------------------------------------------------------- */
typedef struct {
    Ctx ctx;
    Counts n;
    uint64_t seed;
    int kind, steps, quiet;
} ThreadRun;

static void *thread_main(void *arg) {
    ThreadRun *r = arg;
    memset(&r->ctx, 0, sizeof r->ctx);
    memset(&r->n, 0, sizeof r->n);
    r->ctx.n = &r->n;
    r->ctx.fmi = M.fmi;
    r->ctx.quiet = r->quiet;
    r->ctx.job = "thread";
    r->ctx.rng = r->seed;
    r->ctx.digest = 14695981039346656037ull;
    sequence(&r->ctx, r->kind, r->steps);
    return NULL;
}

/* N sequences concurrently (one instance per thread), then one after the other: the digests
 * of all statuses and values read must agree. */
static void threads(Ctx *ctx, int kind, int n, uint64_t seed, int steps) {
    ThreadRun *runs = calloc((size_t)n, sizeof *runs);
    pthread_t *ids = calloc((size_t)n, sizeof *ids);
    uint64_t *concurrent = calloc((size_t)n, sizeof *concurrent);
    int i;
    if (!runs || !ids || !concurrent) goto out;
    for (i = 0; i < n; i++) {
        runs[i].seed = seed + (uint64_t)i;
        runs[i].kind = kind;
        runs[i].steps = steps;
        runs[i].quiet = 1;
        if (pthread_create(&ids[i], NULL, thread_main, &runs[i])) ids[i] = 0, thread_main(&runs[i]);
    }
    for (i = 0; i < n; i++)
        if (ids[i]) pthread_join(ids[i], NULL);
    for (i = 0; i < n; i++) concurrent[i] = runs[i].ctx.digest;
    for (i = 0; i < n; i++) { /* alone: the findings of these runs are reported and counted */
        runs[i].quiet = 0;
        thread_main(&runs[i]);
        add(ctx->n, &runs[i].n);
        ctx->n->thread_runs++;
        if (runs[i].ctx.digest != concurrent[i])
            finding(ctx, &ctx->n->thread_mismatches,
                    "sequence %d (seed %llu) gave other statuses or values in a thread than "
                    "alone", i, (unsigned long long)runs[i].seed);
    }
out:
    free(runs);
    free(ids);
    free(concurrent);
}

/* ---- running the jobs, each in a child process ---------------------------------------------- */
typedef struct {
    enum { SEQUENCE, SWEEP, STATE, THREADS } what;
    int kind, var;
    uint64_t seed;
    const char *path;
} Job;

static int opt_steps = 40, opt_threads = 0, opt_fork = 1, opt_timeout = 60;

static void describe(const Job *j, char *name, size_t size) {
    switch (j->what) {
        case SEQUENCE: snprintf(name, size, "sequence(seed=%llu)", (unsigned long long)j->seed); break;
        case SWEEP: snprintf(name, size, "sweep(%s)", M.vars[j->var].name); break;
        case STATE: snprintf(name, size, "state(%.100s)", j->path); break;
        default: snprintf(name, size, "threads(seed=%llu)", (unsigned long long)j->seed);
    }
}

static void run_job(const Job *j, Counts *n) {
    Ctx ctx;
    char name[160];
    memset(&ctx, 0, sizeof ctx);
    ctx.n = n;
    ctx.fmi = M.fmi;
    ctx.kind = j->kind;
    ctx.rng = j->seed;
    ctx.digest = 14695981039346656037ull;
    ctx.job = name;
    describe(j, name, sizeof name);
    switch (j->what) {
        case SEQUENCE:
            sequence(&ctx, j->kind, opt_steps);
            break;
        case SWEEP:
            sweep(&ctx, j->kind, &M.vars[j->var]);
            break;
        case STATE:
            crafted_state(&ctx, j->kind, j->path);
            break;
        case THREADS:
            threads(&ctx, j->kind, opt_threads, j->seed, opt_steps);
            break;
    }
}

static void add(Counts *a, const Counts *b) {
    a->sequences += b->sequences;
    a->swept += b->swept;
    a->calls += b->calls;
    a->violations += b->violations;
    a->missing_messages += b->missing_messages;
    a->accepted_illegal += b->accepted_illegal;
    a->crashes += b->crashes;
    a->hangs += b->hangs;
    a->states += b->states;
    a->states_accepted += b->states_accepted;
    a->thread_runs += b->thread_runs;
    a->thread_mismatches += b->thread_mismatches;
}

/* The job in a child process; its counts live in memory shared with this process, so that
 * what it found before a crash is kept (and its output is line-buffered for the same reason). */
static void run_isolated(const Job *j, Counts *total, const char *label) {
    static Counts *shared;
    int status = 0;
    pid_t pid;
    if (!shared && opt_fork) {
        void *p = mmap(NULL, sizeof *shared, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS,
                       -1, 0);
        shared = p == MAP_FAILED ? NULL : p;
    }
    if (!shared) {
        Counts n;
        memset(&n, 0, sizeof n);
        run_job(j, &n);
        add(total, &n);
        return;
    }
    memset(shared, 0, sizeof *shared);
    fflush(stdout);
    fflush(stderr);
    pid = fork();
    if (pid == 0) {
        setvbuf(stdout, NULL, _IOLBF, 0);
        alarm((unsigned)opt_timeout);
        run_job(j, shared);
        fflush(stdout);
        _exit(0);
    }
    if (pid < 0) {
        fprintf(stderr, "hostile_host: fork failed\n");
        return;
    }
    waitpid(pid, &status, 0);
    add(total, shared);
    if (WIFSIGNALED(status) && WTERMSIG(status) == SIGALRM) {
        total->hangs++;
        printf("HANG fmi=%d kind=%s job=%s: no end within %d s\n", M.fmi,
               j->kind == ME ? "me" : "cs", label, opt_timeout);
    } else if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
        total->crashes++;
        printf("CRASH fmi=%d kind=%s job=%s: %s %d\n", M.fmi, j->kind == ME ? "me" : "cs", label,
               WIFSIGNALED(status) ? "signal" : "exit status",
               WIFSIGNALED(status) ? WTERMSIG(status) : WEXITSTATUS(status));
    }
}

int main(int argc, char **argv) {
    static Job jobs[MAX_JOBS];
    int n_jobs = 0, sequences = 20, i, k, kinds[2], n_kinds = 0;
    uint64_t seed = 1;
    const char *states = NULL, *dump_kind = NULL, *dump_out = NULL;
    Library lib;
    Counts total;
    char label[160];
    if (argc < 2) {
        fprintf(stderr, "usage: hostile_host MODEL [--sequences N] [--steps N] [--seed S] "
                        "[--states LIST] [--threads N] [--sweep N] [--dump-state cs|me OUT] [--no-fork] "
                        "[--timeout S]\n");
        return 1;
    }
    for (i = 2; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--no-fork")) { opt_fork = 0; continue; }
        if (!strcmp(a, "--trace")) { opt_trace = 1; continue; }
        if (!v) { fprintf(stderr, "hostile_host: %s needs a value\n", a); return 1; }
        if (!strcmp(a, "--sequences")) sequences = atoi(v);
        else if (!strcmp(a, "--steps")) opt_steps = atoi(v);
        else if (!strcmp(a, "--seed")) seed = strtoull(v, NULL, 10);
        else if (!strcmp(a, "--states")) states = v;
        else if (!strcmp(a, "--threads")) opt_threads = atoi(v);
        else if (!strcmp(a, "--timeout")) opt_timeout = atoi(v);
        else if (!strcmp(a, "--sweep")) opt_sweep = atoi(v);
        else if (!strcmp(a, "--dump-state") && i + 2 < argc) { dump_kind = v; dump_out = argv[++i + 1]; }
        else { fprintf(stderr, "hostile_host: bad argument %s\n", a); return 1; }
        i++;
    }
    if (!read_model(argv[1])) {
        fprintf(stderr, "hostile_host: cannot read the model file %s\n", argv[1]);
        return 1;
    }
    lib = library_open(M.library);
    if (!lib) {
        fprintf(stderr, "hostile_host: cannot load %s: %s\n", M.library, library_error());
        return 1;
    }
    if (!load_functions(lib)) return 1;
    memset(&total, 0, sizeof total);
    if (dump_kind) {
        Ctx ctx;
        memset(&ctx, 0, sizeof ctx);
        ctx.n = &total;
        ctx.fmi = M.fmi;
        ctx.job = "dump";
        i = dump_state(&ctx, !strcmp(dump_kind, "me") ? ME : CS, dump_out);
        library_close(lib);
        return i ? 0 : 2;
    }
    if (M.cs) kinds[n_kinds++] = CS;
    if (M.me) kinds[n_kinds++] = ME;
    for (i = 0; i < sequences && n_jobs < MAX_JOBS; i++)
        jobs[n_jobs++] = (Job){SEQUENCE, kinds[i % n_kinds], 0, seed + (uint64_t)i, NULL};
    for (k = 0; k < n_kinds; k++)
        for (i = 0; i < M.n_vars && n_jobs < MAX_JOBS; i++)
            if (settable(&M.vars[i]))
                jobs[n_jobs++] = (Job){SWEEP, kinds[k], i, seed + 7919u * (uint64_t)i, NULL};
    if (opt_threads > 0)
        for (k = 0; k < n_kinds && n_jobs < MAX_JOBS; k++)
            jobs[n_jobs++] = (Job){THREADS, kinds[k], 0, seed + 104729u * (uint64_t)(k + 1), NULL};
    if (states) {
        static char lines[MAX_JOBS][512];
        FILE *f = fopen(states, "r");
        int n = 0;
        if (!f) { fprintf(stderr, "hostile_host: cannot read %s\n", states); return 1; }
        while (n < MAX_JOBS && n_jobs < MAX_JOBS && fgets(lines[n], sizeof lines[n], f)) {
            char *path = lines[n] + 3;
            path[strcspn(path, "\r\n")] = '\0';
            if (strlen(lines[n]) > 3)
                jobs[n_jobs++] = (Job){STATE, !strncmp(lines[n], "me", 2) ? ME : CS, 0, 0, path};
            n++;
        }
        fclose(f);
    }
    for (i = 0; i < n_jobs; i++) {
        describe(&jobs[i], label, sizeof label);
        run_isolated(&jobs[i], &total, label);
    }
    printf("SUMMARY fmi=%d sequences=%ld swept=%ld calls=%ld violations=%ld missing_messages=%ld "
           "accepted_illegal=%ld crashes=%ld hangs=%ld states=%ld states_accepted=%ld "
           "thread_runs=%ld thread_mismatches=%ld\n",
           M.fmi, total.sequences, total.swept, total.calls, total.violations, total.missing_messages,
           total.accepted_illegal, total.crashes, total.hangs, total.states,
           total.states_accepted, total.thread_runs, total.thread_mismatches);
    library_close(lib);
    return 0;
}
