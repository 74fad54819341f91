/*
 * sequence_host.c: drives an FMU's library through FMI 2.0 calls in and out of sequence and
 * prints the status of every call, one scenario per line ("name: s s s ..."), so that the
 * same scenarios can be compared between platforms (the linux64 .so natively, the win64 DLL
 * under Wine). What the statuses must be is tested elsewhere (tests/fmu, tests/robustness);
 * here only that every platform's binary answers alike.
 *
 * Usage: sequence_host LIBRARY GUID VR_PARAMETER VR_INPUT VR_OUTPUT
 *   (Real variables: a fixed parameter, a continuous input, an output). Log messages go to
 *   stderr as "[status] category".
 */
#define _XOPEN_SOURCE 700
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "../../scripts/robustness/c_host/fmi2_api.h"

static Api api;

static const char *guid;
static fmi2ValueReference vr_parameter, vr_input, vr_output;

static void log_message(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)instance;
    (void)message;
    fprintf(stderr, "[%d] %s\n", (int)status, category ? category : "");
}

static const fmi2CallbackFunctions callbacks = {log_message, calloc, free, NULL, NULL};

static fmi2Component make(const char *id) {
    return api.instantiate("sequence", fmi2CoSimulation, id, "", &callbacks, fmi2False,
                           fmi2False);
}

/* An instance in step mode: set up for [0, stop], initialised. */
static fmi2Component ready(double stop) {
    fmi2Component c = make(guid);
    if (!c) return NULL;
    printf(" %d", (int)api.setupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    printf(" %d", (int)api.enterInitializationMode(c));
    printf(" %d", (int)api.exitInitializationMode(c));
    return c;
}

#define S(call) printf(" %d", (int)(call))

int main(int argc, char **argv) {
    if (argc != 6) {
        fprintf(stderr, "usage: sequence_host LIBRARY GUID VR_PARAMETER VR_INPUT VR_OUTPUT\n");
        return 1;
    }
    Library lib = library_open(argv[1]);
    if (!lib) {
        fprintf(stderr, "sequence_host: cannot load %s: %s\n", argv[1], library_error());
        return 1;
    }
    guid = argv[2];
    vr_parameter = (fmi2ValueReference)strtoul(argv[3], NULL, 10);
    vr_input = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    vr_output = (fmi2ValueReference)strtoul(argv[5], NULL, 10);
    char missing[1024];
    if (!load_api(lib, &api, missing, sizeof missing)) {
        fprintf(stderr, "sequence_host: missing functions: %s\n", missing);
        library_close(lib);
        return 1;
    }

    fmi2Component c;
    fmi2Real value = 0.0, half = 0.5;
    const fmi2Real h = 1e-4;

    printf("foreign-guid: %s\n", (c = make("{not-this-fmu}")) ? "instance" : "NULL");
    if (c) api.freeInstance(c);
    api.freeInstance(NULL);
    printf("free-null: survived\n");

    printf("step-before-initialisation:");
    if ((c = make(guid))) { S(api.doStep(c, 0.0, h, fmi2True)); api.freeInstance(c); }
    printf("\nexit-without-enter:");
    if ((c = make(guid))) {
        S(api.setupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        S(api.exitInitializationMode(c));
        api.freeInstance(c);
    }
    printf("\nunknown-log-category:");
    if ((c = make(guid))) {
        const fmi2String categories[] = {"noSuchCategory"};
        S(api.setDebugLogging(c, fmi2True, 1, categories));
        api.freeInstance(c);
    }
    printf("\nparameter-after-initialisation:");
    if ((c = ready(1.0))) { S(api.setReal(c, &vr_parameter, 1, &half)); api.freeInstance(c); }
    printf("\ninput-and-output-after-initialisation:");
    if ((c = ready(1.0))) {
        S(api.setReal(c, &vr_input, 1, &half));
        S(api.doStep(c, 0.0, h, fmi2True));
        S(api.getReal(c, &vr_output, 1, &value));
        api.freeInstance(c);
    }
    printf("\nnegative-step:");
    if ((c = ready(1.0))) { S(api.doStep(c, 0.0, -h, fmi2True)); api.freeInstance(c); }
    printf("\nwrong-communication-point:");
    if ((c = ready(1.0))) { S(api.doStep(c, 0.5, h, fmi2True)); api.freeInstance(c); }
    printf("\nstep-past-stop-time:");
    if ((c = ready(1e-3))) { S(api.doStep(c, 0.0, 1.0, fmi2True)); api.freeInstance(c); }
    printf("\nstep-after-terminate:");
    if ((c = ready(1.0))) {
        S(api.terminate(c));
        S(api.doStep(c, 0.0, h, fmi2True));
        api.freeInstance(c);
    }
    printf("\nreset-then-step:");
    if ((c = ready(1.0))) {
        S(api.reset(c));
        S(api.doStep(c, 0.0, h, fmi2True));
        api.freeInstance(c);
    }
    printf("\nunsupported-functions:");
    if ((c = ready(1.0))) {
        S(api.cancelStep(c));
        S(api.getRealStatus(c, fmi2LastSuccessfulTime, &value));
        api.freeInstance(c);
    }
    printf("\ngarbage-state-bytes:");
    if ((c = ready(1.0))) {
        const fmi2Byte garbage[] = "not an FMU state";
        fmi2FMUstate state = NULL;
        S(api.deSerializeFMUstate(c, garbage, sizeof garbage, &state));
        if (state) api.freeFMUstate(c, &state);
        api.freeInstance(c);
    }
    printf("\nstate-round-trip:");
    if ((c = ready(1.0))) {
        fmi2FMUstate taken = NULL, copy = NULL;
        size_t size = 0;
        S(api.doStep(c, 0.0, h, fmi2True));
        S(api.getFMUstate(c, &taken));
        S(api.serializedFMUstateSize(c, taken, &size));
        fmi2Byte *bytes = malloc(size ? size : 1);
        if (bytes) {
            S(api.serializeFMUstate(c, taken, bytes, size));
            S(api.deSerializeFMUstate(c, bytes, size, &copy));
            S(api.doStep(c, h, h, fmi2True));
            S(api.setFMUstate(c, copy));
            S(api.doStep(c, h, h, fmi2True));
            free(bytes);
        }
        printf(" size=%u", (unsigned)size);
        S(api.freeFMUstate(c, &taken));
        if (copy) S(api.freeFMUstate(c, &copy));
        api.freeInstance(c);
    }
    printf("\n");
    library_close(lib);
    return 0;
}
