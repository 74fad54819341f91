/*
 * fmi3_host.c: a minimal FMI 3.0 Co-Simulation host, so that a binary of any platform the
 * test machine can run (x86_64 natively, aarch64 under qemu-user) is driven the same way and
 * their records can be compared.
 *
 * Usage: fmi3_host LIBRARY TOKEN STEPS STEP_SIZE VR_OUTPUT [VR=VALUE ...]
 *   sets the Float64 values VR=VALUE in instantiated state, runs STEPS steps of STEP_SIZE [s]
 *   from 0 and prints "t value" of the Float64 output VR_OUTPUT before and after every step,
 *   in %.17g. Exit status 1 on any non-OK status (the FMU's messages go to stderr).
 */
#define _XOPEN_SOURCE 700
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "../robustness/c_host/fmu_platform.h"

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message) {
    (void)env;
    fprintf(stderr, "[%d] %s: %s\n", (int)status, category ? category : "", message);
}

#define LOAD(lib, name) ((name##TYPE *)library_symbol(lib, #name))

int main(int argc, char **argv) {
    Library lib;
    fmi3Instance inst;
    fmi3ValueReference out;
    fmi3Float64 t = 0.0, h, value;
    fmi3Boolean event, terminate, early;
    long steps, k;
    int i;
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
    inst = LOAD(lib, fmi3InstantiateCoSimulation)("host", argv[2], "", fmi3False, fmi3False,
                                                  fmi3False, fmi3False, NULL, 0, NULL,
                                                  log_message, NULL);
    if (!inst) return 1;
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
    LOAD(lib, fmi3FreeInstance)(inst);
    library_close(lib);
    return 0;
}
