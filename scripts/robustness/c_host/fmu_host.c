/*
 * fmu_host.c: a minimal FMI 2.0 Co-Simulation host with no Python in the process.
 *
 * It loads <dir>/binaries/linux64/<modelIdentifier>.so (binaries/win64/<id>.dll when compiled
 * for Windows, e.g. with MinGW-w64, and run there or under Wine) from an unzipped FMU, reads the GUID
 * and the model identifier from <dir>/modelDescription.xml (a tiny attribute scan, not an XML
 * parser), sets start values given on the command line, initialises, runs a fixed-step loop of
 * fmi2DoStep with the same communication points as fmpy's simulate_fmu
 * (t_{n+1} = t_start + (n + 1) h, step = t_{n+1} − t_n) and writes one CSV row per
 * communication point (reals with 17 significant digits, so that they round-trip exactly).
 *
 * Usage:
 *   fmu_host DIR --stop T --step H [--start T0] [--set VR=REAL]... [--seti VR=INT]...
 *            [--out VR,VR,...] [--outi VR,VR,...] [--csv FILE] [--logging]
 *            [--states] [--runs N]
 *
 * --states: before every step, take the FMU state, serialise it, de-serialise it into a new
 *   state, restore that one and free both (the trajectory must not change: a check of the
 *   state functions, and an exercise of their memory handling under valgrind).
 * --runs N: after fmi2Terminate, fmi2Reset and run the same scenario again, N runs in all
 *   (every run writes its rows; the CSV then holds N blocks).
 *
 * Exit status: 0 on success; 1 on a usage or loading error; 2 if any FMI call returned a
 * status other than fmi2OK (the call and the status are printed to stderr; the FMU's log
 * messages go to stderr as they arrive).
 */
#define _XOPEN_SOURCE 700
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VARS 256

#include "fmi2_api.h" /* the FMI function table; the library and paths: POSIX or Windows */

typedef struct {
    size_t n;
    fmi2ValueReference vr[MAX_VARS];
    fmi2Real real[MAX_VARS];
    fmi2Integer integer[MAX_VARS];
} VarList;

static const char *status_name(fmi2Status s) {
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};
    return (s >= 0 && s <= fmi2Pending) ? names[s] : "illegal status";
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] %s (%s): ", status_name(status), instance ? instance : "?",
            category ? category : "");
    vfprintf(stderr, message ? message : "", args);
    fputc('\n', stderr);
    va_end(args);
}

/* Value of attribute `name` in the first element starting with `element` (or anywhere if NULL). */
static int xml_attribute(const char *xml, const char *element, const char *name, char *out,
                         size_t size) {
    const char *from = xml;
    if (element) {
        from = strstr(xml, element);
        if (!from) return 0;
    }
    char key[128];
    snprintf(key, sizeof key, " %s=\"", name);
    const char *p = strstr(from, key);
    if (!p) {
        snprintf(key, sizeof key, "\n%s=\"", name);
        p = strstr(from, key);
    }
    if (!p) return 0;
    p += strlen(key);
    const char *end = strchr(p, '"');
    if (!end || (size_t)(end - p) >= size) return 0;
    memcpy(out, p, (size_t)(end - p));
    out[end - p] = '\0';
    return 1;
}

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    if (fseek(f, 0, SEEK_END) != 0) { fclose(f); return NULL; }
    long size = ftell(f);
    if (size < 0 || fseek(f, 0, SEEK_SET) != 0) { fclose(f); return NULL; }
    char *text = malloc((size_t)size + 1);
    if (text && fread(text, 1, (size_t)size, f) != (size_t)size) { free(text); text = NULL; }
    if (text) text[size] = '\0';
    fclose(f);
    return text;
}

static int parse_double(const char *s, double *out) {
    char *end;
    errno = 0;
    *out = strtod(s, &end);
    return errno == 0 && end != s && *end == '\0';
}

static int parse_long(const char *s, long *out) {
    char *end;
    errno = 0;
    *out = strtol(s, &end, 10);
    return errno == 0 && end != s && *end == '\0';
}

/* "VR=VALUE" into a list; integer or real value. */
static int parse_assignment(const char *arg, VarList *list, int integer) {
    if (list->n >= MAX_VARS) return 0;
    const char *eq = strchr(arg, '=');
    if (!eq) return 0;
    char vr_text[32];
    if ((size_t)(eq - arg) >= sizeof vr_text) return 0;
    memcpy(vr_text, arg, (size_t)(eq - arg));
    vr_text[eq - arg] = '\0';
    long vr;
    if (!parse_long(vr_text, &vr) || vr < 0) return 0;
    if (integer) {
        long value;
        if (!parse_long(eq + 1, &value)) return 0;
        list->integer[list->n] = (fmi2Integer)value;
    } else {
        double value;
        if (!parse_double(eq + 1, &value)) return 0;
        list->real[list->n] = value;
    }
    list->vr[list->n++] = (fmi2ValueReference)vr;
    return 1;
}

/* "VR,VR,..." into a list of value references. */
static int parse_vr_list(const char *arg, VarList *list) {
    char *copy = duplicate(arg);
    if (!copy) return 0;
    int ok = 1;
    char *save = NULL;
    for (char *tok = tokenize(copy, ",", &save); tok; tok = tokenize(NULL, ",", &save)) {
        long vr;
        if (list->n >= MAX_VARS || !parse_long(tok, &vr) || vr < 0) { ok = 0; break; }
        list->vr[list->n++] = (fmi2ValueReference)vr;
    }
    free(copy);
    return ok;
}

#define CHECK(call, name)                                                              \
    do {                                                                               \
        fmi2Status s_ = (call);                                                        \
        if (s_ != fmi2OK) {                                                            \
            fprintf(stderr, "fmu_host: %s returned %s (%d)\n", name, status_name(s_), \
                    (int)s_);                                                          \
            rc = 2;                                                                    \
            goto cleanup;                                                              \
        }                                                                              \
    } while (0)

static int usage(void) {
    fprintf(stderr,
            "usage: fmu_host DIR --stop T --step H [--start T0] [--set VR=REAL]... "
            "[--seti VR=INT]... [--out VR,...] [--outi VR,...] [--csv FILE] [--logging]\n");
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 2) return usage();
    char dir[4096];
    if (!absolute_path(argv[1], dir, sizeof dir)) {
        fprintf(stderr, "fmu_host: no directory %s\n", argv[1]);
        return 1;
    }
    double t_start = 0.0, t_stop = NAN, h = NAN;
    const char *csv_path = NULL;
    int logging = 0, states = 0;
    long runs = 1;
    static VarList set_real, set_int, out_real, out_int;

    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        const char *v = (i + 1 < argc) ? argv[i + 1] : NULL;
        if (!strcmp(a, "--logging")) { logging = 1; continue; }
        if (!strcmp(a, "--states")) { states = 1; continue; }
        if (!v) return usage();
        int ok;
        if (!strcmp(a, "--start")) ok = parse_double(v, &t_start);
        else if (!strcmp(a, "--stop")) ok = parse_double(v, &t_stop);
        else if (!strcmp(a, "--step")) ok = parse_double(v, &h);
        else if (!strcmp(a, "--set")) ok = parse_assignment(v, &set_real, 0);
        else if (!strcmp(a, "--seti")) ok = parse_assignment(v, &set_int, 1);
        else if (!strcmp(a, "--out")) ok = parse_vr_list(v, &out_real);
        else if (!strcmp(a, "--outi")) ok = parse_vr_list(v, &out_int);
        else if (!strcmp(a, "--csv")) { csv_path = v; ok = 1; }
        else if (!strcmp(a, "--runs")) ok = parse_long(v, &runs) && runs >= 1;
        else ok = 0;
        if (!ok) {
            fprintf(stderr, "fmu_host: bad argument %s %s\n", a, v);
            return usage();
        }
        i++;
    }
    if (!(h > 0.0) || !isfinite(t_stop) || !(t_stop > t_start)) return usage();

    char path[8192];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    if (!xml) { fprintf(stderr, "fmu_host: cannot read %s\n", path); return 1; }
    char guid[256], model_id[256];
    int found = xml_attribute(xml, "<fmiModelDescription", "guid", guid, sizeof guid) &&
                xml_attribute(xml, "<CoSimulation", "modelIdentifier", model_id, sizeof model_id);
    free(xml);
    if (!found) { fprintf(stderr, "fmu_host: no guid/CoSimulation modelIdentifier\n"); return 1; }

    snprintf(path, sizeof path, "%s/binaries/" FMI2_PLATFORM "/%s" LIBRARY_SUFFIX, dir, model_id);
    Library lib = library_open(path);
    if (!lib) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", path, library_error());
        return 1;
    }

    Api api;
    char missing[1024];
    if (!load_api(lib, &api, missing, sizeof missing)) {
        fprintf(stderr, "fmu_host: missing functions in %s: %s\n", path, missing);
        library_close(lib);
        return 1;
    }

    int rc = 0;
    FILE *csv = NULL;
    char uri[8192];
    resource_uri(dir, uri, sizeof uri);
    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = api.instantiate("fmu_host", fmi2CoSimulation, guid, uri, &callbacks,
                                      fmi2False, logging ? fmi2True : fmi2False);
    if (!c) {
        fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL\n");
        library_close(lib);
        return 2;
    }

    csv = csv_path ? fopen(csv_path, "w") : stdout;
    if (!csv) { fprintf(stderr, "fmu_host: cannot write %s\n", csv_path); rc = 1; goto cleanup; }
    fprintf(csv, "time");
    for (size_t k = 0; k < out_real.n; k++) fprintf(csv, ",%u", (unsigned)out_real.vr[k]);
    for (size_t k = 0; k < out_int.n; k++) fprintf(csv, ",%u", (unsigned)out_int.vr[k]);
    fputc('\n', csv);

    for (long run = 0; run < runs; run++) {
        if (run > 0) CHECK(api.reset(c), "fmi2Reset");
        CHECK(api.setupExperiment(c, fmi2False, 0.0, t_start, fmi2True, t_stop),
              "fmi2SetupExperiment");
        if (set_real.n)
            CHECK(api.setReal(c, set_real.vr, set_real.n, set_real.real), "fmi2SetReal");
        if (set_int.n)
            CHECK(api.setInteger(c, set_int.vr, set_int.n, set_int.integer), "fmi2SetInteger");
        CHECK(api.enterInitializationMode(c), "fmi2EnterInitializationMode");
        CHECK(api.exitInitializationMode(c), "fmi2ExitInitializationMode");

        double t = t_start;
        for (long n = 0;; n++) {
            if (out_real.n)
                CHECK(api.getReal(c, out_real.vr, out_real.n, out_real.real), "fmi2GetReal");
            if (out_int.n)
                CHECK(api.getInteger(c, out_int.vr, out_int.n, out_int.integer),
                      "fmi2GetInteger");
            fprintf(csv, "%.17g", t);
            for (size_t k = 0; k < out_real.n; k++) fprintf(csv, ",%.17g", out_real.real[k]);
            for (size_t k = 0; k < out_int.n; k++) fprintf(csv, ",%d", (int)out_int.integer[k]);
            fputc('\n', csv);
            /* Stop like fmpy: at t > t_stop or t within a relative 1e-9 of it. */
            if (t > t_stop || fabs(t - t_stop) <= 1e-9 * fmax(fabs(t), fabs(t_stop))) break;
            double t_next = t_start + (double)(n + 1) * h;
            if (t_next > t_stop &&
                !(fabs(t_next - t_stop) <= 1e-9 * fmax(fabs(t_next), fabs(t_stop))))
                t_next = t_stop;
            if (states) {
                fmi2FMUstate taken = NULL, copy = NULL;
                size_t size = 0;
                CHECK(api.getFMUstate(c, &taken), "fmi2GetFMUstate");
                CHECK(api.serializedFMUstateSize(c, taken, &size), "fmi2SerializedFMUstateSize");
                fmi2Byte *bytes = malloc(size ? size : 1);
                if (!bytes) { fprintf(stderr, "fmu_host: out of memory\n"); rc = 1; goto cleanup; }
                fmi2Status s1 = api.serializeFMUstate(c, taken, bytes, size);
                fmi2Status s2 = s1 == fmi2OK ? api.deSerializeFMUstate(c, bytes, size, &copy)
                                             : s1;
                free(bytes);
                fmi2Status s3 = s2 == fmi2OK ? api.setFMUstate(c, copy) : s2;
                fmi2Status s4 = api.freeFMUstate(c, &taken);
                fmi2Status s5 = copy ? api.freeFMUstate(c, &copy) : fmi2OK;
                CHECK(s1, "fmi2SerializeFMUstate");
                CHECK(s2, "fmi2DeSerializeFMUstate");
                CHECK(s3, "fmi2SetFMUstate");
                CHECK(s4, "fmi2FreeFMUstate");
                CHECK(s5, "fmi2FreeFMUstate");
            }
            CHECK(api.doStep(c, t, t_next - t, fmi2True), "fmi2DoStep");
            t = t_next;
        }
        CHECK(api.terminate(c), "fmi2Terminate");
    }

cleanup:
    if (csv && csv != stdout) fclose(csv);
    api.freeInstance(c);
    library_close(lib);
    return rc;
}
