/* TickCounter: a hand-written FMI 2.0 Model Exchange FMU (not the project's C framework), the
 * test of Integer and Boolean connections in `--mode me` (tests/drivetrain/test_strong_discrete.py).
 *
 * Time events at t_k = phase + k period (k = 0, 1, ...): at each, when the Boolean input
 * `enable` is true, the Integer output `count` grows by the Integer input `inc`; the Boolean
 * output `odd` is count's parity. One continuous state, y' = count (the Real output y), so the
 * Real side sees every discrete change. A String output `label` ("even"/"odd") and a String
 * input `tag` (kept, unused) are there for the refusal of String connections. Discrete inputs are taken only in event mode, as FMI
 * 2.0 allows them to be set. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { VR_PERIOD, VR_PHASE, VR_INC, VR_ENABLE, VR_COUNT, VR_ODD, VR_Y, VR_DER_Y, VR_LABEL, VR_TAG };

typedef struct {
    fmi2CallbackFunctions callbacks;
    fmi2String name;
    double time, period, phase, y;
    int inc, enable, count, ticks;
    char tag[64];
} Counter;

static void say(Counter *c, fmi2Status status, const char *text) {
    if (c->callbacks.logger)
        c->callbacks.logger(c->callbacks.componentEnvironment, c->name, status, "error", "%s",
                            text);
}

static double next_tick(const Counter *c) { return c->phase + c->ticks * c->period; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c, (void)on, (void)n, (void)cat;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources, (void)visible, (void)logging;
    if (type != fmi2ModelExchange || !guid || strcmp(guid, "{6f0c5a4e-tick-counter-0001}"))
        return NULL;
    Counter *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->callbacks = *functions;
    c->name = "TickCounter";
    c->period = 0.01;
    c->phase = 0.01;
    c->inc = 1;
    c->enable = 1;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined, (void)tol, (void)stop_defined, (void)stop;
    ((Counter *)c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Counter *m = c;
    if (!(m->period > 0.0)) {
        say(m, fmi2Error, "period must be positive");
        return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Counter *m = c;
    while (next_tick(m) < m->time) m->ticks++; /* ticks before the start are not counted */
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Counter *m = c;
    m->y = 0.0;
    m->count = m->ticks = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Counter *m = c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
            case VR_PERIOD: v[i] = m->period; break;
            case VR_PHASE: v[i] = m->phase; break;
            case VR_Y: v[i] = m->y; break;
            case VR_DER_Y: v[i] = m->count; break;
            default: say(m, fmi2Error, "fmi2GetReal: unknown value reference"); return fmi2Error;
        }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Counter *m = c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
            case VR_INC: v[i] = m->inc; break;
            case VR_COUNT: v[i] = m->count; break;
            default: say(m, fmi2Error, "fmi2GetInteger: unknown value reference"); return fmi2Error;
        }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) {
    Counter *m = c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
            case VR_ENABLE: v[i] = m->enable; break;
            case VR_ODD: v[i] = (m->count % 2) != 0; break;
            default: say(m, fmi2Error, "fmi2GetBoolean: unknown value reference"); return fmi2Error;
        }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    Counter *m = c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
            case VR_LABEL: v[i] = m->count % 2 ? "odd" : "even"; break;
            case VR_TAG: v[i] = m->tag; break;
            default: say(m, fmi2Error, "fmi2GetString: unknown value reference"); return fmi2Error;
        }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Counter *m = c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
            case VR_PERIOD: m->period = v[i]; break;
            case VR_PHASE: m->phase = v[i]; break;
            default: say(m, fmi2Error, "fmi2SetReal: not settable"); return fmi2Error;
        }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    Counter *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_INC || v[i] < 0 || v[i] > 1000) {
            say(m, fmi2Error, "fmi2SetInteger: only inc, in [0, 1000]");
            return fmi2Error;
        }
        m->inc = v[i];
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) {
    Counter *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_ENABLE) {
            say(m, fmi2Error, "fmi2SetBoolean: only enable");
            return fmi2Error;
        }
        m->enable = v[i] != fmi2False;
    }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    Counter *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_TAG || !v[i]) {
            say(m, fmi2Error, "fmi2SetString: only tag");
            return fmi2Error;
        }
        snprintf(m->tag, sizeof m->tag, "%s", v[i]);
    }
    return fmi2OK;
}

#define UNSUPPORTED(what)                               \
    do {                                                \
        say(c, fmi2Error, what " is not supported"); \
        return fmi2Error;                               \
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
    Counter *m = c;
    memset(info, 0, sizeof *info);
    double tick = next_tick(m);
    if (m->time >= tick - 1e-12 * fmax(1.0, fabs(tick))) { /* the time event is due */
        if (m->enable) m->count += m->inc;
        m->ticks++;
    }
    info->nextEventTimeDefined = fmi2True;
    info->nextEventTime = next_tick(m);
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
    ((Counter *)c)->time = t;
    return fmi2OK;
}
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    if (n != 1) UNSUPPORTED("a state vector of other than 1");
    ((Counter *)c)->y = x[0];
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    if (n != 1) UNSUPPORTED("a state vector of other than 1");
    dx[0] = ((Counter *)c)->count;
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    (void)z;
    if (n) UNSUPPORTED("event indicators");
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (n != 1) UNSUPPORTED("a state vector of other than 1");
    x[0] = ((Counter *)c)->y;
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (n != 1) UNSUPPORTED("a state vector of other than 1");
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
