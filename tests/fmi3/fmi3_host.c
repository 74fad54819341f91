/*
 * fmi3_host.c: a minimal FMI 3.0 Co-Simulation host, so that a binary of any platform the
 * test machine can run (x86_64 natively, aarch64 under qemu-user) is driven the same way and
 * their records can be compared.
 *
 * Usage: fmi3_host LIBRARY TOKEN STEPS STEP_SIZE VR_OUTPUT [VR=VALUE ...]
 *   sets the Float64 values VR=VALUE in instantiated state, runs STEPS steps of STEP_SIZE [s]
 *   from 0 and prints "t value" of the Float64 output VR_OUTPUT before and after every step,
 *   in %.17g. Exit status 1 on any non-OK status (the FMU's messages go to stderr).
 *   With the environment variable FMI3_HOST_ME=1 the host uses Model Exchange instead: classic
 *   RK4 over each step, an event iteration where an event indicator changed sign or
 *   fmi3CompletedIntegratorStep asks for one (no event location: a memory- and call-sequence
 *   exercise of the ME functions, not an accuracy oracle).
 */
#define _XOPEN_SOURCE 700
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "../../scripts/robustness/c_host/fmu_platform.h"

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message) {
    (void)env;
    fprintf(stderr, "[%d] %s: %s\n", (int)status, category ? category : "", message);
}

#define LOAD(lib, name) ((name##TYPE *)library_symbol(lib, #name))
#define MAX_N 64

/* The instance, freed at exit also when a call failed (so that a leak check sees the FMU's
 * leaks only). */
static fmi3Instance current;

/* One RK4 step of the continuous states of an ME instance from t to t + h; 0 on success. */
static int rk4(Library lib, fmi3Instance inst, size_t n, fmi3Float64 t, fmi3Float64 h,
               fmi3Float64 *x) {
    fmi3Float64 k[4][MAX_N], y[MAX_N];
    static const double c[4] = {0.0, 0.5, 0.5, 1.0};
    size_t i;
    int s;
    for (s = 0; s < 4; s++) {
        for (i = 0; i < n; i++) y[i] = s == 0 ? x[i] : x[i] + c[s] * h * k[s - 1][i];
        if (LOAD(lib, fmi3SetTime)(inst, t + c[s] * h) != fmi3OK ||
            LOAD(lib, fmi3SetContinuousStates)(inst, y, n) != fmi3OK ||
            LOAD(lib, fmi3GetContinuousStateDerivatives)(inst, k[s], n) != fmi3OK)
            return 1;
    }
    for (i = 0; i < n; i++) x[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    return LOAD(lib, fmi3SetTime)(inst, t + h) != fmi3OK ||
           LOAD(lib, fmi3SetContinuousStates)(inst, x, n) != fmi3OK;
}

static int update(Library lib, fmi3Instance inst) {
    fmi3Boolean again = fmi3True, terminate, nominals, values, defined;
    fmi3Float64 next;
    while (again)
        if (LOAD(lib, fmi3UpdateDiscreteStates)(inst, &again, &terminate, &nominals, &values,
                                                &defined, &next) != fmi3OK)
            return 1;
    return 0;
}

static int run_me(Library lib, const char *token, long steps, fmi3Float64 h,
                  fmi3ValueReference out, int argc, char **argv) {
    fmi3Instance inst = current = LOAD(lib, fmi3InstantiateModelExchange)(
        "host", token, "", fmi3False, fmi3False, NULL, log_message);
    size_t n, nz, i;
    fmi3Float64 x[MAX_N], z[MAX_N], z_new[MAX_N], t = 0.0, value;
    fmi3Boolean event, terminate;
    long k;
    int a;
    if (!inst) return 1;
    for (a = 6; a < argc; a++) {
        char *eq = strchr(argv[a], '=');
        fmi3ValueReference vr = (fmi3ValueReference)strtoul(argv[a], NULL, 10);
        value = eq ? strtod(eq + 1, NULL) : 0.0;
        if (!eq || LOAD(lib, fmi3SetFloat64)(inst, &vr, 1, &value, 1) != fmi3OK) return 1;
    }
    if (LOAD(lib, fmi3GetNumberOfContinuousStates)(inst, &n) != fmi3OK ||
        LOAD(lib, fmi3GetNumberOfEventIndicators)(inst, &nz) != fmi3OK || n > MAX_N ||
        nz > MAX_N ||
        LOAD(lib, fmi3EnterInitializationMode)(inst, fmi3False, 0.0, 0.0, fmi3False, 0.0) !=
            fmi3OK ||
        LOAD(lib, fmi3ExitInitializationMode)(inst) != fmi3OK || update(lib, inst) ||
        LOAD(lib, fmi3EnterContinuousTimeMode)(inst) != fmi3OK ||
        LOAD(lib, fmi3GetContinuousStates)(inst, x, n) != fmi3OK ||
        LOAD(lib, fmi3GetNominalsOfContinuousStates)(inst, z_new, n) != fmi3OK ||
        LOAD(lib, fmi3GetEventIndicators)(inst, z, nz) != fmi3OK)
        return 1;
    for (k = 0; k <= steps; k++) {
        if (LOAD(lib, fmi3GetFloat64)(inst, &out, 1, &value, 1) != fmi3OK) return 1;
        printf("%.17g %.17g\n", t, value);
        if (k == steps) break;
        if (rk4(lib, inst, n, t, h, x)) return 1;
        t += h;
        if (LOAD(lib, fmi3CompletedIntegratorStep)(inst, fmi3True, &event, &terminate) !=
                fmi3OK ||
            LOAD(lib, fmi3GetEventIndicators)(inst, z_new, nz) != fmi3OK)
            return 1;
        for (i = 0; i < nz; i++) event = event || ((z[i] > 0.0) != (z_new[i] > 0.0));
        if (event) {
            if (LOAD(lib, fmi3EnterEventMode)(inst) != fmi3OK || update(lib, inst) ||
                LOAD(lib, fmi3EnterContinuousTimeMode)(inst) != fmi3OK ||
                LOAD(lib, fmi3GetEventIndicators)(inst, z_new, nz) != fmi3OK)
                return 1;
        }
        memcpy(z, z_new, nz * sizeof(double));
    }
    LOAD(lib, fmi3Terminate)(inst);
    return 0;
}

static int run_cs(Library lib, fmi3Instance inst, long steps, fmi3Float64 h,
                  fmi3ValueReference out, int argc, char **argv) {
    fmi3Float64 t = 0.0, value;
    fmi3Boolean event, terminate, early;
    long k;
    int i;
    for (i = 6; i < argc; i++) {
        char *eq = strchr(argv[i], '=');
        fmi3ValueReference vr;
        if (!eq) return 2;
        vr = (fmi3ValueReference)strtoul(argv[i], NULL, 10);
        value = strtod(eq + 1, NULL);
        if (LOAD(lib, fmi3SetFloat64)(inst, &vr, 1, &value, 1) != fmi3OK) return 1;
    }
    if (LOAD(lib, fmi3EnterInitializationMode)(inst, fmi3False, 0.0, 0.0, fmi3False, 0.0) !=
            fmi3OK ||
        LOAD(lib, fmi3ExitInitializationMode)(inst) != fmi3OK)
        return 1;
    for (k = 0; k <= steps; k++) {
        if (LOAD(lib, fmi3GetFloat64)(inst, &out, 1, &value, 1) != fmi3OK) return 1;
        printf("%.17g %.17g\n", t, value);
        if (k == steps) break;
        if (LOAD(lib, fmi3DoStep)(inst, t, h, fmi3True, &event, &terminate, &early, &t) !=
            fmi3OK)
            return 1;
    }
    LOAD(lib, fmi3Terminate)(inst);
    return 0;
}

int main(int argc, char **argv) {
    Library lib;
    fmi3Instance inst;
    fmi3ValueReference out;
    fmi3Float64 h;
    long steps;
    int status;
    if (argc < 6) {
        fprintf(stderr, "usage: %s LIBRARY TOKEN STEPS STEP_SIZE VR_OUTPUT [VR=VALUE ...]\n",
                argv[0]);
        return 2;
    }
    lib = library_open(argv[1]);
    if (!lib) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], library_error());
        return 2;
    }
    steps = strtol(argv[3], NULL, 10);
    h = strtod(argv[4], NULL);
    out = (fmi3ValueReference)strtoul(argv[5], NULL, 10);
    if (getenv("FMI3_HOST_ME") && strcmp(getenv("FMI3_HOST_ME"), "1") == 0) {
        status = run_me(lib, argv[2], steps, h, out, argc, argv);
        if (current) LOAD(lib, fmi3FreeInstance)(current);
        library_close(lib);
        return status;
    }
    inst = current = LOAD(lib, fmi3InstantiateCoSimulation)(
        "host", argv[2], "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
        log_message, NULL);
    status = inst ? run_cs(lib, inst, steps, h, out, argc, argv) : 1;
    if (current) LOAD(lib, fmi3FreeInstance)(current);
    library_close(lib);
    return status;
}
