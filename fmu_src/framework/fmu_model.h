/* The interface between the generic FMI 2.0 Co-Simulation framework and one model.
 *
 * A model is a hybrid ODE system: n_states continuous states y, n_modes integer modes that
 * are frozen between events, and n_switches switching functions g(t, y, modes) whose sign
 * changes mark mode boundaries. Within a step the modes are frozen and rhs() is smooth; the
 * framework locates the earliest zero of any g that left its expected sign (root finding on
 * the integrator's dense output), cuts the step there, calls next_modes() and continues.
 *
 * To add a model: write fmu_src/models/<name>/model.c defining
 *     const fmuModel fmu_model = { ... };
 * plus its variable table (a gearfmu.fmi.variables.ModelTable); the build generates
 * model_variables.h (value references, IX_<name> indices into the value array `v`, start
 * values, ranges) and compiles the framework with the model.
 *
 * All values of all variables live in one array `v` indexed by table position (IX_<name>):
 * Reals as is, Integers and Booleans as exactly representable doubles. The framework writes
 * parameters and inputs into v (after checking type, causality, variability, range, finiteness)
 * and the model writes its outputs into v.
 *
 * Every value and mode that enters an instance passes the same checks, whether it comes
 * from a set call or from a restored FMU state: the per-variable range (framework), then
 * check_parameters, set_inputs and, for a restored state, check_modes.
 *
 * Time: the model functions receive the local time t - t0, the time since the start time t0
 * of the experiment (the framework integrates in it, so that a large t0, e.g. a Unix-epoch
 * time stamp, costs no time resolution within a run); set_start_time gives the model t0.
 *
 * `work` is a block of work_size bytes owned by the framework (zeroed, copied with the
 * instance, never serialised): the model keeps derived constants and the current inputs
 * there. It must be a pure function of v and t0, so prepare() + set_start_time() +
 * set_inputs() rebuild it completely.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stddef.h>

typedef struct {
    const char *name;
    int n_states;
    int n_modes;
    int n_switches;
    size_t work_size;
    int tolerance_index;  /* IX_ of the relative-tolerance parameter, or -1: default experiment */

    /* Cross checks of the parameters beyond the per-variable ranges the framework enforces.
     * Return 0 if valid; otherwise write a message naming the parameter and its allowed range
     * into msg (size n) and return non-zero. */
    int (*check_parameters)(const double *v, char *msg, size_t n);
    /* Derived constants from the (valid) parameters into work. */
    void (*prepare)(void *work, const double *v);
    /* The start time t0 into work (after prepare); may be NULL for a model that does not
     * depend on absolute time. */
    void (*set_start_time)(void *work, double t0);
    /* Copy the inputs from v into work (called before every step and output evaluation).
     * Return 0, or non-zero with a message if the combination of inputs is invalid. */
    int (*set_inputs)(void *work, const double *v, char *msg, size_t n);
    /* Initial state at the start time t0, local time 0 (uses the inputs' current values). */
    void (*initial_state)(const void *work, double t0, double *y);
    /* Modes consistent with a state. */
    void (*initial_modes)(const void *work, double t, const double *y, int *modes);
    /* dy/dt for frozen modes; must be smooth in (t, y). */
    void (*rhs)(const void *work, double t, const double *y, const int *modes, double *dy);
    /* The switching functions g[0..n_switches-1]. */
    void (*switches)(const void *work, double t, const double *y, const int *modes, double *g);
    /* Sign (+1/-1) each switching function has while the modes are consistent. */
    void (*expected_signs)(const int *modes, int *signs);
    /* Modes after switching function `index` crossed zero in `direction` (+1 up, -1 down). */
    void (*next_modes)(const void *work, double t, const double *y, int *modes, int index,
                       int direction);
    /* Write the outputs into v. */
    void (*outputs)(const void *work, double t, const double *y, const int *modes, double *v);
    /* Absolute tolerances of the states for a relative tolerance rtol. */
    void (*absolute_tolerances)(const void *work, double rtol, double *atol);
    /* Name of a switching function (for the logEvents category). */
    const char *(*switch_name)(int index);
    /* Whether modes are valid for the state (t, y) of a restored FMU state (values, inputs
     * and work already checked and prepared): 0 if so, else a message into msg. */
    int (*check_modes)(const void *work, double t, const double *y, const int *modes,
                       char *msg, size_t n);
    /* Whether an accepted state lies in the physically meaningful range (e.g. a speed
     * bound), checked after every accepted step: 0 if so, else a message naming the
     * variable, its value and the bound (the step ends in fmi2Discard). May be NULL. */
    int (*check_bounds)(const void *work, double t, const double *y, char *msg, size_t n);
    /* Cost of one evaluation of rhs or switches relative to ~170 ns (>= 1): the framework
     * bounds the evaluations of one doStep by a budget of this weight. May be NULL (1). */
    long (*evaluation_weight)(const void *work);
    /* Optional (may be NULL: all states): how many leading states rhs and switches read for
     * the current parameters. The states after them are quadratures (e.g. energy integrals,
     * or an integrator that feeds nothing back under these parameters): rhs writes their
     * rates but never reads them, so the Co-Simulation integrator forms only the leading
     * states at the Runge-Kutta stages and on the dense output of the root finding, and the
     * quadratures from the stage rates at the step's end (same weights, same error norm:
     * the result is bit-identical to forming all). Must be a function of work alone. */
    int (*coupled_states)(const void *work);
    /* Optional (may be NULL: FMU_RK_DOPRI5): the Co-Simulation integrator's Runge-Kutta pair
     * the parameters in v ask for (FMU_RK_AUTO, _DOPRI5 or _DOP853 of fmu_integrator.h; auto
     * is resolved against the relative tolerance by fmu_integrator_method). */
    int (*integrator)(const double *v);
    /* Optional (may be NULL): the directional derivative of rhs and outputs for frozen modes,
     * the Jacobian of (dy/dt, outputs) with respect to (y, inputs) times a seed. Seeds: dy
     * for the states [n_states], dv for the inputs, indexed like v (only the inputs' entries
     * are read; the others are 0). Results: ddy [n_states] the derivative of dy/dt, dout
     * indexed like v, where the model writes the derivative of every Real output that
     * outputs() writes (dout is zeroed by the framework). It must be the exact derivative of
     * the smooth field of the frozen modes (what a Model Exchange host integrates). Without
     * it the framework uses central differences of rhs and outputs (fmu_jacobian.c). */
    void (*directional_derivative)(const void *work, double t, const double *y,
                                   const int *modes, const double *dy, const double *dv,
                                   double *ddy, double *dout);
} fmuModel;

/* Defined by the model (one per FMU). */
extern const fmuModel fmu_model;

/* Model Exchange event indicators z[0..n_switches-1] (defined by the model, beside fmu_model):
 * positive while the modes are consistent with (t, y), crossing zero where switching function
 * i leaves its expected sign, with a hysteresis band so that no indicator rests on zero at the
 * start or right after the switch it triggered (docs/model.md). Co-Simulation locates the
 * zeros of switches() itself and does not use them. */
void fmu_model_event_indicators(const void *work, double t, const double *y, const int *modes,
                                double *z);

#endif /* FMU_MODEL_H */
