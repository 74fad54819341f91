/* Load: an inertia with a selectable load law, the C mirror of
 * gearfmu/physics/components.py (load_*), docs/drivetrain.md.
 *
 * State y = (theta, omega, z, E_load, W_shaft):
 *   J domega/dt = T_shaft - T_L   (T_shaft: torque the shaft transmits to the load)
 *   law 0 constant torque: T_L = T_set
 *   law 1 quadratic (fan, pump): T_L = c_q omega |omega|
 *   law 2 dynamometer: T_L = T_set + K_p (omega - omega_set) + K_i z, dz/dt = omega - omega_set
 *   dE_load/dt = T_L omega (work absorbed by the law), dW_shaft/dt = T_shaft omega.
 * No modes, no switching functions (c_q omega |omega| is continuously differentiable). */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"
#include "fmu_smooth.h"
#include "model_variables.h"

enum { S_THETA, S_OMEGA, S_Z, S_E_LOAD, S_W_SHAFT, N_STATES };
enum { LAW_CONSTANT, LAW_QUADRATIC, LAW_DYNAMOMETER };

typedef struct {
    double J, c_q, K_p, K_i, omega_max, theta_start, omega_start, z_start;
    int law;
    double T_shaft, T_set, omega_set; /* inputs, constant over a step */
} LoadWork;

static int check_parameters(const double *v, char *msg, size_t n) {
    if (!(v[IX_J] > 0.0)) {
        snprintf(msg, n, "J = %.17g kg.m2 must be positive", v[IX_J]);
        return 1;
    }
    if (!(fabs(v[IX_omega_start]) <= v[IX_omega_max])) {
        snprintf(msg, n, "omega_start = %.17g rad/s must not exceed the speed bound omega_max = "
                 "%.17g rad/s in magnitude", v[IX_omega_start], v[IX_omega_max]);
        return 1;
    }
    return 0;
}

static void prepare(void *work, const double *v) {
    LoadWork *w = (LoadWork *)work;
    w->J = v[IX_J];
    w->law = (int)v[IX_law];
    w->c_q = v[IX_c_q];
    w->K_p = v[IX_K_p];
    w->K_i = v[IX_K_i];
    w->omega_max = v[IX_omega_max];
    w->theta_start = v[IX_theta_start];
    w->omega_start = v[IX_omega_start];
    w->z_start = v[IX_integrator_start];
}

static int set_inputs(void *work, const double *v, char *msg, size_t n) {
    LoadWork *w = (LoadWork *)work;
    (void)msg;
    (void)n;
    w->T_shaft = v[IX_T_shaft];
    w->T_set = v[IX_T_set];
    w->omega_set = v[IX_omega_set];
    return 0;
}

static void initial_state(const void *work, double t0, double *y) {
    const LoadWork *w = (const LoadWork *)work;
    (void)t0;
    y[S_THETA] = w->theta_start;
    y[S_OMEGA] = w->omega_start;
    y[S_Z] = w->law == LAW_DYNAMOMETER ? w->z_start : 0.0;
    y[S_E_LOAD] = y[S_W_SHAFT] = 0.0;
}

static double law_torque(const LoadWork *w, const double *y) {
    const double omega = y[S_OMEGA];
    switch (w->law) {
        case LAW_QUADRATIC:
            return w->c_q * omega * fabs(omega);
        case LAW_DYNAMOMETER:
            return w->T_set + w->K_p * (omega - w->omega_set) + w->K_i * y[S_Z];
        default:
            return w->T_set;
    }
}

static void rhs(const void *work, double t, const double *y, const int *modes, double *dy) {
    const LoadWork *w = (const LoadWork *)work;
    const double omega = y[S_OMEGA], torque = law_torque(w, y);
    (void)t;
    (void)modes;
    dy[S_THETA] = omega;
    dy[S_OMEGA] = (w->T_shaft - torque) / w->J;
    dy[S_Z] = w->law == LAW_DYNAMOMETER ? omega - w->omega_set : 0.0;
    dy[S_E_LOAD] = torque * omega;
    dy[S_W_SHAFT] = w->T_shaft * omega;
}

static void outputs(const void *work, double t, const double *y, const int *modes, double *v) {
    const LoadWork *w = (const LoadWork *)work;
    const double torque = law_torque(w, y);
    (void)t;
    (void)modes;
    v[IX_theta] = y[S_THETA];
    v[IX_omega] = y[S_OMEGA];
    v[IX_T_L] = torque;
    v[IX_P_L] = torque * y[S_OMEGA];
    v[IX_E_load] = y[S_E_LOAD];
    v[IX_W_shaft] = y[S_W_SHAFT];
    v[IX_E_stored] = 0.5 * w->J * y[S_OMEGA] * y[S_OMEGA];
}

/* Scales: speed 1e-3 of the start speed; energies: one rad of work at the set torque. */
static void absolute_tolerances(const void *work, double rtol, double *atol) {
    const LoadWork *w = (const LoadWork *)work;
    const double omega_scale = fmax(fabs(w->omega_start), 1.0);
    const double energy = fmax(fabs(w->T_set), 1.0);
    atol[S_THETA] = rtol;
    atol[S_OMEGA] = rtol * omega_scale * 1e-3;
    atol[S_Z] = rtol;
    atol[S_E_LOAD] = atol[S_W_SHAFT] = rtol * energy;
}

static int check_bounds(const void *work, double t, const double *y, char *msg, size_t n) {
    const LoadWork *w = (const LoadWork *)work;
    (void)t;
    if (!(fabs(y[S_OMEGA]) <= w->omega_max)) {
        snprintf(msg, n, "omega = %.6g rad/s exceeds the speed bound omega_max = %.6g rad/s",
                 y[S_OMEGA], w->omega_max);
        return 1;
    }
    return 0;
}

/* The exact derivative of rhs and outputs (fmu_model.h); c_q omega |omega| has the derivative
 * 2 c_q |omega|. */
static void directional_derivative(const void *work, double t, const double *y,
                                   const int *modes, const double *dy, const double *dv,
                                   double *ddy, double *dout) {
    const LoadWork *w = (const LoadWork *)work;
    const double omega = y[S_OMEGA], torque = law_torque(w, y), d_omega = dy[S_OMEGA];
    double d_torque;
    (void)t;
    (void)modes;
    switch (w->law) {
        case LAW_QUADRATIC:
            d_torque = 2.0 * w->c_q * fabs(omega) * d_omega;
            break;
        case LAW_DYNAMOMETER:
            d_torque = dv[IX_T_set] + w->K_p * (d_omega - dv[IX_omega_set]) + w->K_i * dy[S_Z];
            break;
        default:
            d_torque = dv[IX_T_set];
            break;
    }
    ddy[S_THETA] = d_omega;
    ddy[S_OMEGA] = (dv[IX_T_shaft] - d_torque) / w->J;
    ddy[S_Z] = w->law == LAW_DYNAMOMETER ? d_omega - dv[IX_omega_set] : 0.0;
    ddy[S_E_LOAD] = d_torque * omega + torque * d_omega;
    ddy[S_W_SHAFT] = dv[IX_T_shaft] * omega + w->T_shaft * d_omega;
    dout[IX_theta] = dy[S_THETA];
    dout[IX_omega] = d_omega;
    dout[IX_T_L] = d_torque;
    dout[IX_P_L] = ddy[S_E_LOAD];
    dout[IX_E_load] = dy[S_E_LOAD];
    dout[IX_W_shaft] = dy[S_W_SHAFT];
    dout[IX_E_stored] = w->J * omega * d_omega;
}

const fmuModel fmu_model = {
    "load",
    N_STATES,
    0,
    0,
    sizeof(LoadWork),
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
    check_bounds,
    NULL,
    NULL,
    NULL, /* integrator: DOPRI5 */
    directional_derivative,
};
