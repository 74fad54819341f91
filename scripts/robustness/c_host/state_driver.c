/*
 * state_driver.c: drives an FMU's shared library (built from its sources/ with
 * AddressSanitizer/UBSan by tests/robustness/test_state_integrity.py) with serialised FMU
 * states, with no Python in the process.
 *
 * Usage:
 *   state_driver LIB GUID dump OUT       run 0.01 s of the default experiment, write the
 *                                        serialised state to OUT
 *   state_driver LIB GUID flip IN        every single-bit flip of the bytes of IN, one after
 *                                        the other in this process: de-serialise; if accepted,
 *                                        restore it and make a 1e-4 s step
 *   state_driver LIB GUID load IN...     each file, on a fresh instance at t = 0: de-serialise;
 *                                        if accepted, restore it and make a 1e-4 s step; if
 *                                        refused, make the 1e-4 s step from t = 0 (the
 *                                        instance must be as it was) and give its status
 *
 * Output: one line per file (load) or one summary line (flip) of "key=value" words; the last
 * error message logged by the FMU is given as message="...". Exit 0 unless the driver itself
 * failed (a sanitizer report aborts the process with a non-zero status).
 */
#define _XOPEN_SOURCE 700
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_api.h"

#define STEP 1e-4

static char last_error[1024];

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)instance;
    (void)category;
    if (status == fmi2Error || status == fmi2Fatal) {
        /* the FMU escapes '%' and passes no arguments: the message is printed as is */
        snprintf(last_error, sizeof last_error, "%s", message ? message : "");
        for (char *p = last_error; *p; p++)
            if (*p == '"' || *p == '\n') *p = '\'';
    }
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

/* An instance run through initialisation at t = 0 with its start values; NULL on failure. */
static fmi2Component initialised(const Api *api, const char *guid) {
    fmi2Component c = api->instantiate("driver", fmi2CoSimulation, guid, "", &callbacks,
                                       fmi2False, fmi2False);
    if (!c) return NULL;
    if (api->setupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        api->enterInitializationMode(c) != fmi2OK || api->exitInitializationMode(c) != fmi2OK) {
        api->freeInstance(c);
        return NULL;
    }
    return c;
}

typedef struct {
    int deserialize, set, step, after;  /* statuses; -1: not called */
} Outcome;

/* De-serialise bytes into a new state; if accepted, restore it and step once from its time. */
static Outcome try_state(const Api *api, fmi2Component c, const fmi2Byte *bytes,
                         size_t size) {
    Outcome o = {-1, -1, -1, -1};
    fmi2FMUstate state = NULL;
    last_error[0] = '\0';
    o.deserialize = api->deSerializeFMUstate(c, bytes, size, &state);
    if (o.deserialize != fmi2OK) return o;
    o.set = api->setFMUstate(c, state);
    api->freeFMUstate(c, &state);
    if (o.set == fmi2OK) {
        fmi2Real t = 0.0;
        /* the restored time is the state's own; fmi2LastSuccessfulTime needs a step first,
         * so the step is made from the time the FMU reports, or refused */
        if (api->getRealStatus(c, fmi2LastSuccessfulTime, &t) == fmi2OK)
            o.step = api->doStep(c, t, STEP, fmi2True);
    }
    return o;
}

static int dump(const Api *api, const char *guid, const char *out) {
    fmi2Component c = initialised(api, guid);
    fmi2FMUstate state = NULL;
    size_t size = 0;
    fmi2Byte *bytes;
    int k, rc = 1;
    FILE *f;
    if (!c) return 1;
    for (k = 0; k < 100; k++)
        if (api->doStep(c, k * STEP, STEP, fmi2True) != fmi2OK) goto done;
    if (api->getFMUstate(c, &state) != fmi2OK ||
        api->serializedFMUstateSize(c, state, &size) != fmi2OK)
        goto done;
    bytes = malloc(size);
    if (bytes && api->serializeFMUstate(c, state, bytes, size) == fmi2OK &&
        (f = fopen(out, "wb")) != NULL) {
        rc = fwrite(bytes, 1, size, f) == size ? 0 : 1;
        fclose(f);
    }
    free(bytes);
done:
    if (state) api->freeFMUstate(c, &state);
    api->freeInstance(c);
    return rc;
}

static int flip(const Api *api, const char *guid, const char *in) {
    size_t size = 0, bit, refused = 0, by_checksum = 0, accepted = 0, stepped = 0;
    unsigned char *bytes = read_bytes(in, &size);
    fmi2Component c = initialised(api, guid);
    if (!bytes || !c) return 1;
    for (bit = 0; bit < 8 * size; bit++) {
        Outcome o;
        bytes[bit / 8] ^= (unsigned char)(1u << (bit % 8));
        o = try_state(api, c, (const fmi2Byte *)bytes, size);
        bytes[bit / 8] ^= (unsigned char)(1u << (bit % 8));
        if (o.deserialize != fmi2OK) {
            refused++;
            if (strstr(last_error, "checksum")) by_checksum++;
        } else {
            accepted++;
            if (o.step == fmi2OK) stepped++;
        }
    }
    printf("bits=%lu refused=%lu refused_by_checksum=%lu accepted=%lu accepted_step_ok=%lu\n",
           (unsigned long)(8 * size), (unsigned long)refused, (unsigned long)by_checksum,
           (unsigned long)accepted, (unsigned long)stepped);
    api->freeInstance(c);
    free(bytes);
    return 0;
}

static int load(const Api *api, const char *guid, int n, char **files) {
    int i;
    for (i = 0; i < n; i++) {
        size_t size = 0;
        unsigned char *bytes = read_bytes(files[i], &size);
        fmi2Component c = initialised(api, guid);
        Outcome o;
        if (!bytes || !c) return 1;
        o = try_state(api, c, (const fmi2Byte *)bytes, size);
        if (o.deserialize != fmi2OK) o.after = api->doStep(c, 0.0, STEP, fmi2True);
        printf("file=%s deserialize=%d set=%d step=%d after=%d message=\"%s\"\n", files[i],
               o.deserialize, o.set, o.step, o.after, last_error);
        fflush(stdout);
        api->freeInstance(c);
        free(bytes);
    }
    return 0;
}

int main(int argc, char **argv) {
    Library lib;
    Api api;
    char missing[1024];
    int rc;
    if (argc < 5) {
        fprintf(stderr, "usage: state_driver LIB GUID dump OUT | flip IN | load IN...\n");
        return 1;
    }
    lib = library_open(argv[1]);
    if (!lib) {
        fprintf(stderr, "state_driver: %s\n", library_error());
        return 1;
    }
    if (!load_api(lib, &api, missing, sizeof missing)) {
        fprintf(stderr, "state_driver: missing functions: %s\n", missing);
        library_close(lib);
        return 1;
    }
    if (!strcmp(argv[3], "dump")) rc = dump(&api, argv[2], argv[4]);
    else if (!strcmp(argv[3], "flip")) rc = flip(&api, argv[2], argv[4]);
    else if (!strcmp(argv[3], "load")) rc = load(&api, argv[2], argc - 4, argv + 4);
    else rc = 1;
    library_close(lib);
    return rc;
}
