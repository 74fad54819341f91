/* The FMU's own cost without a Python host: benchmarks/benchmark_fmu.py calls fmu_drive once
 * through ctypes, which instantiates the FMI 2.0 Co-Simulation binary given by its path and
 * runs the same loop as the benchmark's bare fmpy row (set the start values, initialise, then
 * n times doStep and getReal(x)) in C. The difference to that row is what fmpy's calls cost
 * (ctypes argument conversion, status checks: a few microseconds a call), which the FMU has
 * no say in. Compiled with the FMU's flags, like gear_dopri5.c. */
#define _POSIX_C_SOURCE 200809L /* dlopen */

#include <dlfcn.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static void quiet_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    (void)env, (void)name, (void)status, (void)category, (void)message;
}

/* Returns 0 on success, 1 if the library or a function is missing, 2 if instantiation failed,
 * 3 if a call returned other than fmi2OK. x_out receives n + 1 values (the start included). */
__attribute__((visibility("default"))) int fmu_drive(
    const char *library, const char *guid, const char *resource_uri,
    const unsigned *real_vr, const double *real_value, int n_real,
    const unsigned *int_vr, const int *int_value, int n_int,
    unsigned x_vr, double step, int n, double *x_out) {
    void *lib = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *leave;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2CallbackFunctions callbacks = {quiet_logger, calloc, free, NULL, NULL};
    fmi2Component c;
    int i, failed = 0;
    if (lib == NULL) return 1;
    /* POSIX: a function pointer converts from dlsym's void * (C99 leaves it undefined) */
    *(void **)&instantiate = dlsym(lib, "fmi2Instantiate");
    *(void **)&setup = dlsym(lib, "fmi2SetupExperiment");
    *(void **)&set_real = dlsym(lib, "fmi2SetReal");
    *(void **)&set_integer = dlsym(lib, "fmi2SetInteger");
    *(void **)&enter = dlsym(lib, "fmi2EnterInitializationMode");
    *(void **)&leave = dlsym(lib, "fmi2ExitInitializationMode");
    *(void **)&do_step = dlsym(lib, "fmi2DoStep");
    *(void **)&get_real = dlsym(lib, "fmi2GetReal");
    *(void **)&terminate = dlsym(lib, "fmi2Terminate");
    *(void **)&free_instance = dlsym(lib, "fmi2FreeInstance");
    if (!(instantiate && setup && set_real && set_integer && enter && leave && do_step &&
          get_real && terminate && free_instance)) {
        dlclose(lib);
        return 1;
    }
    c = instantiate("bench", fmi2CoSimulation, guid, resource_uri, &callbacks, fmi2False,
                    fmi2False);
    if (c == NULL) {
        dlclose(lib);
        return 2;
    }
    failed = setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
             (n_real > 0 && set_real(c, real_vr, (size_t)n_real, real_value) != fmi2OK) ||
             (n_int > 0 && set_integer(c, int_vr, (size_t)n_int, int_value) != fmi2OK) ||
             enter(c) != fmi2OK || leave(c) != fmi2OK || get_real(c, &x_vr, 1, x_out) != fmi2OK;
    for (i = 0; i < n && !failed; i++)
        failed = do_step(c, i * step, step, fmi2True) != fmi2OK ||
                 get_real(c, &x_vr, 1, x_out + i + 1) != fmi2OK;
    if (!failed) failed = terminate(c) != fmi2OK;
    free_instance(c);
    dlclose(lib);
    return failed ? 3 : 0;
}
