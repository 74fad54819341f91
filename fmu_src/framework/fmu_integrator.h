/* Adaptive Dormand-Prince 5(4) integrator with dense output and event location for the
 * hybrid models of fmu_model.h. Knows nothing of FMI. */
#ifndef FMU_INTEGRATOR_H
#define FMU_INTEGRATOR_H

#include "fmu_model.h"

/* Called for every located mode switch (t, index of the switching function, direction). */
typedef void (*fmuEventHook)(void *env, double t, int index, int direction, const int *modes);

typedef struct {
    int n, n_modes, n_switches;
    int n_coupled;      /* leading states rhs reads (fmuModel.coupled_states), set per call */
    double rtol;
    double h;           /* proposed next step size (0: choose one); part of the FMU state */
    double t_origin;    /* added to the (local) times in messages: the start time */
    double *atol;       /* [n] */
    double *k[7];       /* [n] each: Runge-Kutta stages */
    double *y_new, *y_stage, *dense[5], *y_event;  /* [n] each */
    double *g, *g_event;   /* [n_switches] */
    int *signs;            /* [n_switches] */
    int *modes_scratch;    /* [n_modes] */
    /* statistics (not part of the state) */
    long n_steps, n_rejected, n_rhs, n_switch_evaluations, n_events;
} fmuIntegrator;

/* Allocate the work arrays; returns 0 on success. */
int fmu_integrator_init(fmuIntegrator *in, int n, int n_modes, int n_switches);
void fmu_integrator_free(fmuIntegrator *in);

/* Integrate from *t to t_end (> *t; local times, see fmu_model.h) with frozen inputs, updating y and modes in place and
 * landing exactly on t_end. Returns 0 on success; otherwise writes a message into msg and
 * returns non-zero, with *t, y and modes at the last accepted point (consistent). */
int fmu_integrate(fmuIntegrator *in, const fmuModel *m, const void *work, double *t,
                  double *y, int *modes, double t_end, fmuEventHook hook, void *env,
                  char *msg, size_t n_msg);

#endif /* FMU_INTEGRATOR_H */
