/* Interpolated inputs of Co-Simulation (fmu_inputs.c; internal header). */
#ifndef FMU_INPUTS_H
#define FMU_INPUTS_H

#include "fmu_instance.h"

/* The work area the integrator is given for a step with interpolated inputs: the instance,
 * the step's start (local time) and the time whose inputs are in the model's work area. */
typedef struct {
    fmuInstance *c;
    double t_start, t_applied;
    int applied, failed;
    char msg[FMU_MSG_SIZE];  /* the model's message if it refused the inputs at some time */
} fmuSloped;

/* Whether `slope` may be the derivative of variable i of c: a finite number, for a continuous
 * input of a Co-Simulation instance (the one rule of fmi2SetRealInputDerivatives and of a
 * restored state); logged with `function` if not. */
int fmu_check_slope(fmuInstance *c, const char *function, int i, double slope);
/* c->sloped_ix / n_sloped from c->input_slope (after the slopes change). */
void fmu_count_slopes(fmuInstance *c);
/* The model as the integrator sees it with interpolated inputs (work: an fmuSloped). */
const fmuModel *fmu_sloped_model(void);
/* Before a step of size h from c->t: s set up, every input's line checked to stay within its
 * range; non-zero (logged with `function`) if one leaves it. */
int fmu_sloped_begin(fmuInstance *c, fmuSloped *s, const char *function, double h);
/* After the step reached t_reached: each interpolated input's value advanced along its line. */
void fmu_sloped_end(fmuInstance *c, double t_reached);

#endif /* FMU_INPUTS_H */
