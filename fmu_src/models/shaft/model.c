/* Shaft: a torsional spring-damper between end a (driving side) and end b (driven side),
 * the C mirror of gearfmu/physics/components.py (shaft_*), docs/drivetrain.md.
 *
 * T = k (theta_a - theta_b - theta_offset) + c (omega_a - omega_b): the torque the shaft
 * transmits (it acts on the part at end a as -T and on the part at end b as +T).
 * State y = (E_d), the energy dissipated by the damper, dE_d/dt = c (omega_a - omega_b)^2.
 * No modes, no switching functions. */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"
#include "fmu_smooth.h"
#include "model_variables.h"

enum { S_E_D, N_STATES };

typedef struct {
    double k, c, theta_offset;
    double theta_a, omega_a, theta_b, omega_b; /* inputs, constant over a step */
} ShaftWork;

static int check_parameters(const double *v, char *msg, size_t n) {
    if (!(v[IX_k] > 0.0)) {
        snprintf(msg, n, "k = %.17g N.m/rad must be positive", v[IX_k]);
        return 1;
    }
    return 0;
}

static void prepare(void *work, const double *v) {
    ShaftWork *w = (ShaftWork *)work;
    w->k = v[IX_k];
    w->c = v[IX_c];
    w->theta_offset = v[IX_theta_offset];
}

static int set_inputs(void *work, const double *v, char *msg, size_t n) {
    ShaftWork *w = (ShaftWork *)work;
    (void)msg;
    (void)n;
    w->theta_a = v[IX_theta_a];
    w->omega_a = v[IX_omega_a];
    w->theta_b = v[IX_theta_b];
    w->omega_b = v[IX_omega_b];
    return 0;
}

static void initial_state(const void *work, double t0, double *y) {
    (void)work;
    (void)t0;
    y[S_E_D] = 0.0;
}

static void rhs(const void *work, double t, const double *y, const int *modes, double *dy) {
    const ShaftWork *w = (const ShaftWork *)work;
    const double rate = w->omega_a - w->omega_b;
    (void)t;
    (void)y;
    (void)modes;
    dy[S_E_D] = w->c * rate * rate;
}

static void outputs(const void *work, double t, const double *y, const int *modes, double *v) {
    const ShaftWork *w = (const ShaftWork *)work;
    const double twist = w->theta_a - w->theta_b - w->theta_offset;
    const double torque = w->k * twist + w->c * (w->omega_a - w->omega_b);
    (void)t;
    (void)modes;
    v[IX_T] = torque;
    v[IX_E_d] = y[S_E_D];
    v[IX_E_spring] = 0.5 * w->k * twist * twist;
    v[IX_P_a] = torque * w->omega_a;
    v[IX_P_b] = torque * w->omega_b;
}

/* The dissipated energy scaled by the spring energy of a one-milliradian twist. */
static void absolute_tolerances(const void *work, double rtol, double *atol) {
    const ShaftWork *w = (const ShaftWork *)work;
    atol[S_E_D] = rtol * fmax(0.5 * w->k * 1e-6, 1e-6);
}

/* The exact derivative of rhs and outputs (fmu_model.h): the shaft's equations are polynomial
 * in its inputs; its state E_d feeds nothing back. */
static void directional_derivative(const void *work, double t, const double *y,
                                   const int *modes, const double *dy, const double *dv,
                                   double *ddy, double *dout) {
    const ShaftWork *w = (const ShaftWork *)work;
    const double twist = w->theta_a - w->theta_b - w->theta_offset;
    const double rate = w->omega_a - w->omega_b;
    const double torque = w->k * twist + w->c * rate;
    const double d_twist = dv[IX_theta_a] - dv[IX_theta_b];
    const double d_rate = dv[IX_omega_a] - dv[IX_omega_b];
    const double d_torque = w->k * d_twist + w->c * d_rate;
    (void)t;
    (void)y;
    (void)modes;
    ddy[S_E_D] = 2.0 * w->c * rate * d_rate;
    dout[IX_T] = d_torque;
    dout[IX_E_d] = dy[S_E_D];
    dout[IX_E_spring] = w->k * twist * d_twist;
    dout[IX_P_a] = d_torque * w->omega_a + torque * dv[IX_omega_a];
    dout[IX_P_b] = d_torque * w->omega_b + torque * dv[IX_omega_b];
}

const fmuModel fmu_model = {
    "shaft",
    N_STATES,
    0,
    0,
    sizeof(ShaftWork),
    IX_rtol,
    check_parameters,
    prepare,
    NULL,
    set_inputs,
    initial_state,
    fmu_smooth_initial_modes,
    rhs,
    fmu_smooth_switches,
    fmu_smooth_expected_signs,
    fmu_smooth_next_modes,
    outputs,
    absolute_tolerances,
    fmu_smooth_switch_name,
    fmu_smooth_check_modes,
    NULL,
    NULL,
    NULL,
    NULL, /* integrator: DOPRI5 */
    directional_derivative,
};
