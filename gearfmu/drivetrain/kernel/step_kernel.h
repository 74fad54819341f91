/* Step kernel of gearfmu's co-simulation master (docs/cosimulation.md, "Implementation:
 * Python around a compiled step kernel").
 *
 * Runs N communication steps of a system of FMI 2.0 co-simulation FMUs with one of the
 * master's schemes. It knows nothing of the models: the Python master (master.py) fills
 * gk_system with the FMUs' function pointers and component handles, the connection tables
 * as index arrays and the scheme's constants, and formats the failure the kernel reports.
 * The layout of gk_system is mirrored by a ctypes Structure in kernel/__init__.py, checked
 * at load time against gk_system_size(). */
#ifndef GEARFMU_STEP_KERNEL_H
#define GEARFMU_STEP_KERNEL_H

#include <stddef.h>

#include "fmi2FunctionTypes.h"

enum gk_scheme { GK_JACOBI = 0, GK_GAUSS_SEIDEL = 1, GK_IMPLICIT = 2 };

/* What stopped gk_advance (0: the N steps were done). */
enum gk_failure {
    GK_OK = 0,
    GK_DO_STEP = 1,        /* fmi2DoStep returned > fmi2Warning: fail_fmu, fail_status */
    GK_GET_REAL = 2,       /* fmi2GetReal failed: fail_fmu, fail_status */
    GK_SET_REAL = 3,       /* fmi2SetReal failed */
    GK_GET_STATE = 4,      /* fmi2GetFMUstate failed */
    GK_SET_STATE = 5,      /* fmi2SetFMUstate failed */
    GK_GET_INTEGER = 6,    /* fmi2GetInteger failed (recording) */
    GK_NOT_CONVERGED = 7,  /* interface iteration: fail_index = unknown, fail_value = residual */
    GK_RUNAWAY = 8         /* fail_index = connected output (flat), fail_value = its value */
};

/* Slots of call_time: the FMI calls other than doStep, timed when `profile` is set. */
enum gk_call { GK_T_GET_STATE = 0, GK_T_SET_STATE, GK_T_SET_REAL, GK_T_GET_REAL, GK_T_RECORD,
               GK_CALLS };

typedef struct {
    /* ---- the FMUs (arrays of n_fmus) ---- */
    int n_fmus;
    fmi2Component *components;
    fmi2DoStepTYPE **do_step;
    fmi2GetRealTYPE **get_real;
    fmi2SetRealTYPE **set_real;
    fmi2GetIntegerTYPE **get_integer;
    fmi2GetFMUstateTYPE **get_state;
    fmi2SetFMUstateTYPE **set_state;
    fmi2FMUstate *states;      /* saved by the implicit scheme; freed by the caller */
    double *dostep_time;       /* wall time spent in fmi2DoStep per FMU [s], accumulated */
    int profile;               /* clock reads: 0 doStep timed (the default), 1 also the other
                                * FMI calls into call_time[GK_CALLS], -1 none (a loop's wall
                                * time without the cost of timing it) */
    double *call_time;
    const int *order;          /* dependency order: feed-through sources first */
    const int *feedthrough_fmus; /* in dependency order, the FMUs with feed-through outputs */
    int n_feedthrough_fmus;

    /* ---- connected outputs, read after every doStep: FMU f owns [out_start[f],
     * out_start[f+1]) of out_vr / out_values ---- */
    const int *out_start;
    const fmi2ValueReference *out_vr;
    double *out_values;

    /* ---- inputs: FMU f owns [in_start[f], in_start[f+1]); in_source[k] >= 0 is an unknown,
     * < 0 the flat connected output -1 - in_source[k] (a feed-through output) ---- */
    const int *in_start;
    const fmi2ValueReference *in_vr;
    const int *in_source;
    double *in_values;

    /* ---- interface unknowns (connected state outputs) ---- */
    int n_unknowns;
    const int *unknown_output;  /* flat connected output of unknown k */
    int n_pairs;                /* unknown pair_speed[p] is the derivative of pair_angle[p] */
    const int *pair_angle;
    const int *pair_speed;
    double *previous;           /* unknowns at the start of the step */
    double *older;              /* ... one step before */

    /* ---- recording: after every step a row (time, real outputs, integer outputs as
     * doubles), FMU f's real outputs [rec_real_start[f], rec_real_start[f+1]) then its
     * integer outputs, FMU after FMU ---- */
    const int *rec_real_start;
    const fmi2ValueReference *rec_real_vr;
    const int *rec_int_start;
    const fmi2ValueReference *rec_int_vr;
    int *rec_int_buffer;        /* size of the largest integer group */
    int row_length;             /* 1 + real + integer outputs */

    /* ---- scheme ---- */
    int scheme;
    int max_iterations;
    double step;                /* communication step [s] */
    double start_time;          /* [s] */
    double rtol, atol_rel, hermite, runaway;
    long long steps;            /* steps done since start_time */
    long long passes;           /* interface passes done (statistics) */
    long long jacobians;        /* finite-difference Jacobians computed (statistics) */
    int have_jacobian;          /* lu/pivots hold the factors of the kept Jacobian */

    /* ---- workspace, sized by the caller: n_unknowns each, lu n_unknowns^2, frozen the
     * number of connected outputs ---- */
    double *guess, *produced, *residual, *tolerance, *mean, *probe, *column, *frozen;
    double *lu;
    int *pivots;

    /* ---- failure ---- */
    int fail_code, fail_fmu, fail_index, fail_status;
    double fail_value;

    /* ---- input k is given in_factor[k] * source + in_offset[k] (a connection's unit
     * conversion and ssc:LinearTransformation); both NULL when every connection is 1, 0 ---- */
    const double *in_factor;
    const double *in_offset;
} gk_system;

/* Advance `steps` communication steps; with `rows` non-NULL, write one row of row_length
 * doubles per step done. Returns GK_OK or the failure (details in fail_*); `steps` and the
 * rows written count the steps that completed. */
int gk_advance(gk_system *sys, long long steps, double *rows);

size_t gk_system_size(void);

/* Mean cost of one clock read [s], over n reads. */
double gk_clock_cost(long long n);

#endif
