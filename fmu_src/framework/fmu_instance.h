/* One FMU instance of the generic FMI 2.0 Co-Simulation framework (internal header). */
#ifndef FMU_INSTANCE_H
#define FMU_INSTANCE_H

#include "fmi2Functions.h"
#include "fmu_integrator.h"
#include "fmu_model.h"
#include "fmu_types.h"

/* States of the FMI 2.0 Co-Simulation call sequence (standard, section 4.2.4). */
typedef enum {
    FMU_STATE_INSTANTIATED = 1 << 0,
    FMU_STATE_INIT_MODE = 1 << 1,
    FMU_STATE_STEP_COMPLETE = 1 << 2,
    FMU_STATE_STEP_FAILED = 1 << 3,
    FMU_STATE_TERMINATED = 1 << 4,
    FMU_STATE_ERROR = 1 << 5
} fmuMachineState;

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
    int n_vars;
    const fmuVariable *vars; /* the generated table */
    double *v;               /* [n_vars] values */
    char **s;                /* [n_vars] String values (NULL for other types) */

    double t0;               /* start time (fmi2SetupExperiment) */
    int tolerance_defined;   /* fmi2SetupExperiment gave a tolerance ... */
    double tolerance;        /* ... this one; used unless the tolerance parameter was set */
    int tolerance_set;       /* the model's tolerance parameter was set by fmi2SetReal */
    double t;                /* current time */
    double *y;               /* [n_states] */
    int *modes;              /* [n_modes] */
    void *work;              /* [work_size] model work area */
    int prepared;            /* work is up to date with v's parameters */
    int initialised;         /* initial state computed from the current values */
    int outputs_valid;       /* outputs in v are up to date */
    fmuIntegrator integ;
    void *saved_states;      /* FMU states handed out and not yet freed (fmu_state.c) */
    char msg[FMU_MSG_SIZE];
} fmuInstance;

/* Release every FMU state of c the host did not free (fmu_state.c; called by
 * fmi2FreeInstance). */
void fmu_free_all_states(fmuInstance *c);

#endif /* FMU_INSTANCE_H */
