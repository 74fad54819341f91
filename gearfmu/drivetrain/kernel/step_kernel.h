/* Step kernel of gearfmu's co-simulation master (docs/cosimulation.md, "Implementation:
 * Python around a compiled step kernel").
 *
 * Runs N communication steps of a system of FMI 2.0 co-simulation FMUs (FMI 3.0 ones through
 * the gk3_* adapters below) with one of the master's schemes. It knows nothing of the models: the Python master (master.py) fills
 * gk_system with the FMUs' function pointers and component handles, the connection tables
 * as index arrays and the scheme's constants, and formats the failure the kernel reports.
 * The layout of gk_system is mirrored by a ctypes Structure in kernel/__init__.py, checked
 * at load time against gk_system_size(). */
#ifndef GEARFMU_STEP_KERNEL_H
#define GEARFMU_STEP_KERNEL_H

#include <stddef.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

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
    GK_RUNAWAY = 8,        /* fail_index = connected output (flat), fail_value = its value */
    GK_DIRECTIONAL = 9,    /* fmi2GetDirectionalDerivative failed: fail_fmu, fail_status */
    GK_NOT_ALGEBRAIC = 10, /* an algebraic FMU's output after its step differs from its value
                            * at the same inputs before it: fail_fmu, fail_index = connected
                            * output (flat), fail_value = its value after the step */
    GK_SET_DERIVATIVES = 11 /* fmi2SetRealInputDerivatives failed: fail_fmu, fail_status */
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

    /* ---- implicit scheme, a loop of feed-through outputs broken at an FMU: unknown k with
     * unknown_direct[k] set is such an output, its inputs take the iterate itself (not a mean
     * over the step: a feed-through output is one already) ---- */
    const int *unknown_direct;

    /* ---- the implicit scheme's interface Jacobian (docs/cosimulation.md, "Interface
     * Jacobian"): jacobian_mode 0 by differences through whole passes (one rolled-back pass
     * per unknown); 1 chained from each FMU's step sensitivity S_f = d(its connected outputs
     * after the step)/d(its inputs held over it), which is the FMU's directional derivative
     * where exact_fmu[f] (the FMU provides it and none of its connected outputs depends on a
     * state, so the output after the step is the same function of the held inputs as at any
     * instant), else differences of one rolled-back doStep of that FMU alone per input ---- */
    int jacobian_mode;
    fmi2GetDirectionalDerivativeTYPE **get_directional;
    const int *exact_fmu;       /* [n_fmus] */
    const int *sens_start;      /* FMU f's S_f, n_out_f x n_in_f row-major, in sens from here */
    double *sens;
    double *d_in;               /* d(input k)/d(unknown j): n_inputs x n_unknowns */
    double *d_out;              /* d(connected output o)/d(unknown j): n_outputs x n_unknowns */
    double *base_in;            /* n_inputs: the inputs of the pass the Jacobian is taken at */
    double *base_out;           /* n_outputs */
    long long directional_calls;  /* fmi2GetDirectionalDerivative calls (statistics) */
    long long sensitivity_steps;  /* single-FMU doSteps of the differences (statistics) */

    /* ---- input k is given in_factor[k] * source + in_offset[k] (a connection's unit
     * conversion and ssc:LinearTransformation); both NULL when every connection is 1, 0 ---- */
    const double *in_factor;
    const double *in_offset;

    /* ---- implicit scheme: algebraic_fmu[f] set (NULL: none) when every connected output of
     * FMU f is a function of its inputs only (ModelStructure: no state, not time) and none
     * is an unknown, e.g. a massless shaft. Within the iteration such an FMU is not stepped:
     * a pass sets its inputs and reads its outputs (FMI 2.0 CS computes a feed-through output
     * from the inputs set); after convergence it does its one doStep with the converged
     * pass's inputs, checked to give the same outputs bit for bit (GK_NOT_ALGEBRAIC
     * otherwise). Its state is never saved or restored. ---- */
    const int *algebraic_fmu;

    /* ---- implicit scheme, interpolated inputs (docs/cosimulation.md, "Interpolated
     * inputs"): set_input_derivatives[f] non-NULL (the array NULL: none) for a stepped FMU
     * given its inputs as lines over the step (canInterpolateInputs): an input driven by an
     * unknown or by an algebraic FMU's output takes the line whose mean over the step is the
     * value it is otherwise held at and whose slope is its source's change over the step / h
     * (the source at the step's end values less at its start); any other input a slope of 0.
     * Within a pass each algebraic FMU is first evaluated at the end values (end_out; one
     * declared linear, linear_fmu below, from its evaluation at the means). ---- */
    fmi2SetRealInputDerivativesTYPE **set_input_derivatives;
    const fmi2Integer *slope_order;  /* [n_inputs], all 1 */
    double *in_slope;                /* [n_inputs] */
    double *start_out;               /* [n_outputs]: connected outputs at the step's start */
    double *end_out;                 /* [n_outputs]: algebraic FMUs' at the end values */

    /* ---- implicit scheme, curvature of the held means (docs/cosimulation.md): an input
     * driven by an unknown other than an angle of a pair (whose mean has the derivative
     * correction) is held at (previous + g)/2 - curvature (g - 2 previous + older), the mean
     * over the step of the parabola through the last two values and g, once `history` >= 1
     * (older is a value of this run's: 0 at the start and after a discontinuity, which the
     * caller signals by setting it to 0); curvature 0: the trapezoidal mean. ---- */
    double curvature;
    int history;

    /* ---- interpolated inputs in the chained Jacobian (jacobian_mode 1): sens_slope, laid
     * out like sens, is d(connected outputs after the step)/d(slope of each input), by
     * differences of one rolled-back doStep per input of an interpolating FMU; d_slope
     * (n_inputs x n_unknowns) the slopes' dependence on g, d_end_in / d_end_out (n_inputs /
     * n_outputs x n_unknowns) the algebraic FMUs' inputs and outputs at the end values'. ---- */
    double *sens_slope, *d_slope, *d_end_in, *d_end_out;
    double *probe_slope;  /* [n_inputs] workspace */

    /* ---- broyden set: the kept interface Jacobian is updated after every pass by Broyden's
     * rank-one rule from the change of the iterate and of the residual since the pass before,
     * so it follows the system between refreshes (last_guess, last_residual: n_unknowns
     * each); jac (n_unknowns^2, row-major) holds its inverse, updated by Sherman-Morrison and
     * used for the Newton step (lu: the factors of the last refresh, inverted into jac) ---- */
    int broyden;
    double *jac, *last_guess, *last_residual;

    /* ---- interpolated inputs, linear_fmu[f] set (NULL: none) for an algebraic FMU whose
     * connected outputs the ModelStructure declares affine in its inputs with fixed factors
     * (every dependency of kind "constant" or "fixed") and that provides directional
     * derivatives (get_linear_directional[f]): instead of a second evaluation at the step's
     * end values, its end_out are its outputs at the means plus gain times the inputs'
     * difference, the gains (laid out like sens) its directional derivatives, taken once
     * (gain_known[f]); end_in [n_inputs] workspace. ---- */
    const int *linear_fmu;
    fmi2GetDirectionalDerivativeTYPE **get_linear_directional;
    double *gain, *end_in;
    int *gain_known;
} gk_system;

/* Advance `steps` communication steps; with `rows` non-NULL, write one row of row_length
 * doubles per step done. Returns GK_OK or the failure (details in fail_*); `steps` and the
 * rows written count the steps that completed. */
int gk_advance(gk_system *sys, long long steps, double *rows);

size_t gk_system_size(void);

/* Dense LU with partial pivoting (n x n, row-major, in place; 0: singular) and its solve. */
int gk_lu_factor(double *a, int *pivots, int n);
void gk_lu_solve(const double *lu, const int *pivots, int n, double *b);

/* Mean cost of one clock read [s], over n reads. */
double gk_clock_cost(long long n);

/* ---- FMI 3.0 adapter (docs/cosimulation.md, "FMUs from other exporters") ----
 * An FMI 3.0 Co-Simulation FMU enters gk_system like an FMI 2.0 one: its component handle is
 * a gk_fmi3 (the instance and its FMI 3.0 functions) and its function pointers are the gk3_*
 * functions below, which have the FMI 2.0 signatures and call the FMI 3.0 ones (Real is
 * Float64, Integer is Int32; the status codes 0..4 are the same). */
typedef struct {
    fmi3Instance instance;
    fmi3DoStepTYPE *do_step;
    fmi3GetFloat64TYPE *get_float64;
    fmi3SetFloat64TYPE *set_float64;
    fmi3GetInt32TYPE *get_int32;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3GetDirectionalDerivativeTYPE *get_directional;  /* NULL: the FMU provides none */
    int terminated;  /* 2: the FMU asked to terminate (terminateSimulation); 1: it returned
                      * early */
} gk_fmi3;

fmi2Status gk3_do_step(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior);
fmi2Status gk3_get_directional(fmi2Component c, const fmi2ValueReference unknown[],
                               size_t n_unknown, const fmi2ValueReference known[],
                               size_t n_known, const fmi2Real seed[], fmi2Real sensitivity[]);
fmi2Status gk3_get_real(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                        fmi2Real values[]);
fmi2Status gk3_set_real(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                        const fmi2Real values[]);
fmi2Status gk3_get_integer(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                           fmi2Integer values[]);
fmi2Status gk3_get_state(fmi2Component c, fmi2FMUstate *state);
fmi2Status gk3_set_state(fmi2Component c, fmi2FMUstate state);
size_t gk_fmi3_size(void);

#endif
