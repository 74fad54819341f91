/* One FMU instance of the generic FMI 2.0 Co-Simulation framework (internal header). */
#ifndef FMU_INSTANCE_H
#define FMU_INSTANCE_H

#include "fmi2Functions.h"
#include "fmu_integrator.h"
#include "fmu_model.h"
#include "fmu_types.h"

/* States of the FMI 2.0 call sequences (Co-Simulation section 4.2.4, Model Exchange 3.2.3). */
typedef enum {
    FMU_STATE_INSTANTIATED = 1 << 0,
    FMU_STATE_INIT_MODE = 1 << 1,
    FMU_STATE_STEP_COMPLETE = 1 << 2,
    FMU_STATE_STEP_FAILED = 1 << 3,
    FMU_STATE_TERMINATED = 1 << 4,
    FMU_STATE_ERROR = 1 << 5,
    /* Model Exchange (FMI 2.0, section 3.2.3): after initialization the instance alternates
     * between these two instead of stepComplete/stepFailed */
    FMU_STATE_EVENT_MODE = 1 << 6,
    FMU_STATE_CONTINUOUS_TIME_MODE = 1 << 7
} fmuMachineState;

#define FMU_ME_ONLY_STATES (FMU_STATE_EVENT_MODE | FMU_STATE_CONTINUOUS_TIME_MODE)
#define FMU_CS_ONLY_STATES (FMU_STATE_STEP_COMPLETE | FMU_STATE_STEP_FAILED)

#define FMU_MSG_SIZE 512

#define FMU_INSTANCE_MAGIC 0x464d5532u /* "FMU2" */

typedef struct fmuInstance {
    unsigned magic;
    char *instance_name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    int logging_on;
    int *category_on;        /* [n_categories] */

    fmuMachineState state;
    int model_exchange;      /* instantiated as fmi2ModelExchange (else Co-Simulation) */
    int fmi3;                /* instantiated through the FMI 3.0 interface (fmu_fmi3.c) */
    int n_vars;
    const fmuVariable *vars; /* the generated table */
    int *slot;               /* lookup index by (type, value reference) (fmu_fmi2.c) */
    unsigned max_vr;         /* largest value reference of the table */
    double *v;               /* [n_vars] values */
    char **s;                /* [n_vars] String values (NULL for other types) */
    int has_strings;         /* the table has a String variable (fixed at instantiation) */

    double t0;               /* start time (fmi2SetupExperiment) */
    int tolerance_defined;   /* fmi2SetupExperiment gave a tolerance ... */
    double tolerance;        /* ... this one; used unless the tolerance parameter was set */
    int tolerance_set;       /* the model's tolerance parameter was set by fmi2SetReal */
    double t;                /* current time */
    double *y;               /* [n_states] */
    double *dy;              /* [n_states] scratch for derivatives */
    int *modes;              /* [n_modes] */
    void *work;              /* [work_size] model work area */
    int prepared;            /* work is up to date with v's parameters */
    /* Identifies the parameter values in v: a fresh number from param_counter whenever a
     * parameter may have changed, never reused, so equal numbers mean equal parameters
     * (an FMU state records it; fmu_state.c keeps the work area on restore if it matches). */
    unsigned long long param_gen, param_counter;
    int inputs_applied;      /* ... and with its inputs (set_inputs passed since v changed) */
    int initialised;         /* initial state computed from the current values */
    int outputs_valid;       /* outputs in v are up to date */
    /* Co-Simulation interpolated inputs (fmu_inputs.c): input_slope[i] is d(input i)/dt at
     * the current time t (0: held), sloped_ix[0..n_sloped) the inputs with a non-zero one. */
    double *input_slope;     /* [n_vars] */
    int *sloped_ix;          /* [n_vars] */
    int n_sloped;
    fmuIntegrator integ;
    void *saved_states;      /* FMU states handed out and not yet freed (fmu_state.c) */
    char msg[FMU_MSG_SIZE];
} fmuInstance;

/* Shared by the FMI 2.0 CS and ME functions (fmu_fmi2.c): parameters prepared and inputs
 * copied into work; the initial state (initialization mode); outputs in v up to date. Each
 * logs with `function` and returns non-zero on failure. */
int fmu_refresh(fmuInstance *c, const char *function);
int fmu_ensure_initial_state(fmuInstance *c, const char *function);
int fmu_update_outputs(fmuInstance *c, const char *function);
/* The continuous states and their derivatives into their variables in v (Model Exchange
 * tables; fmu_me2.c); nothing for a table without states. */
void fmu_state_outputs(fmuInstance *c);
/* Model Exchange building blocks (fmu_me2.c), shared by the FMI 2.0 and 3.0 interfaces.
 * Event indicators (positive while the modes are consistent) into z; non-zero, logged with
 * `function`, if one is not finite. */
int fmu_me_indicators(fmuInstance *c, const char *function, double *z);
/* The event iteration: mode updates until no indicator contradicts the modes; returns the
 * number of switches, or -1 (logged) on failure. */
int fmu_me_update_modes(fmuInstance *c, const char *function);
/* After an accepted host step: the model's bounds (non-zero, logged, if violated) and whether
 * an indicator has left its sign. */
int fmu_me_completed_step(fmuInstance *c, const char *function, int *enter_event_mode);
/* Derivatives into dx (non-zero, logged, if one is not finite). */
int fmu_me_derivatives(fmuInstance *c, const char *function, double *dx);
/* Nominal values of the states (absolute tolerance per unit relative tolerance). */
void fmu_me_nominals(fmuInstance *c, double *x_nominal);
/* Logs a mode switch under logEvents (an fmuEventHook; env is the instance). */
void fmu_event_hook(void *env, double t, int index, int direction, const int *modes);

/* Release every FMU state of c the host did not free (fmu_state.c; called by
 * fmi2FreeInstance). */
void fmu_free_all_states(fmuInstance *c);

#endif /* FMU_INSTANCE_H */
