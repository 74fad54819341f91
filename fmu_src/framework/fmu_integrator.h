/* Adaptive Dormand-Prince 5(4) or 8(5,3) integrator with dense output and event location for
 * the hybrid models of fmu_model.h. Knows nothing of FMI. */
#ifndef FMU_INTEGRATOR_H
#define FMU_INTEGRATOR_H

#include "fmu_model.h"

/* Called for every located mode switch (t, index of the switching function, direction). */
typedef void (*fmuEventHook)(void *env, double t, int index, int direction, const int *modes);

/* The Runge-Kutta pair (fmuIntegrator.method; FMU_RK_AUTO only as a model's choice, see
 * fmu_integrator_method). */
enum { FMU_RK_AUTO = 0, FMU_RK_DOPRI5 = 1, FMU_RK_DOP853 = 2 };

typedef struct {
    int n, n_modes, n_switches;
    int method;         /* FMU_RK_DOPRI5 (also for 0) or FMU_RK_DOP853; set per call */
    int n_coupled;      /* leading states rhs reads (fmuModel.coupled_states), set per call */
    double rtol;
    double h;           /* proposed next step size (0: choose one); part of the FMU state */
    double t_origin;    /* added to the (local) times in messages: the start time */
    double *atol;       /* [n] */
    double *k[16];      /* [n] each: Runge-Kutta stages (dopri5: 7, DOP853: 16) */
    double *y_new, *y_stage, *dense[7], *y_event;  /* [n] each */
    double *g, *g_event;   /* [n_switches] */
    double *g_first;       /* [n_switches] DOP853: earliest stage c at which g left its sign */
    int *signs;            /* [n_switches] */
    int *modes_scratch;    /* [n_modes] */
    /* statistics (not part of the state) */
    long n_steps, n_rejected, n_rhs, n_switch_evaluations, n_events;
} fmuIntegrator;

/* The pair for a model's choice (FMU_RK_AUTO, _DOPRI5, _DOP853) at relative tolerance rtol:
 * auto is DOP853 below rtol 1e-7 (where its order 8 needs fewer stages), else DOPRI5. */
int fmu_integrator_method(int choice, double rtol);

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
