/* Motor: DC motor with a PI speed controller, back-calculation anti-windup and a voltage
 * limit, the C mirror of gearfmu/physics/components.py (motor_*), docs/drivetrain.md.
 *
 * State y = (theta, omega, i, z, E_el, E_R, E_visc, W_shaft):
 *   u_cmd = K_p (omega_set - omega) + K_i z,  u = min(U_max, max(-U_max, u_cmd))
 *   L di/dt = u - R i - k_t omega
 *   J domega/dt = k_t i + T_r - c_v omega - T_shaft   (T_shaft: torque the driven shaft transmits)
 *   dz/dt = (omega_set - omega) + (u - u_cmd)/(K_i T_t)   (back-calculation anti-windup)
 *   dE_el/dt = u i, dE_R/dt = R i^2, dE_visc/dt = c_v omega^2, dW_shaft/dt = T_shaft omega.
 * Torque ripple T_r = A sin(n theta + phi), conservative: its potential U (ripple()) is part
 * of E_stored, and T_airgap = k_t i + T_r.
 * The limit makes the right-hand side continuous with a kink, which the step-size control
 * resolves; no modes, no switching functions. */
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"
#include "fmu_smooth.h"
#include "model_variables.h"

enum { S_THETA, S_OMEGA, S_I, S_Z, S_E_EL, S_E_R, S_E_VISC, S_W_SHAFT, N_STATES };

typedef struct {
    double R, L, k_t, J, c_v, K_p, K_i, U_max, T_t, omega_max;
    double ripple_A, ripple_n, ripple_phi;
    double theta_start, omega_start, i_start, z_start;
    double omega_set, T_shaft; /* inputs, constant over a step */
} MotorWork;

static int check_parameters(const double *v, char *msg, size_t n) {
    static const int positive[] = {IX_R, IX_L, IX_k_t, IX_J, IX_K_i, IX_U_max, IX_T_t};
    static const char *const names[] = {"R", "L", "k_t", "J", "K_i", "U_max", "T_t"};
    size_t j;
    for (j = 0; j < sizeof(positive) / sizeof(positive[0]); j++) {
        if (!(v[positive[j]] > 0.0)) {
            snprintf(msg, n, "%s = %.17g must be positive", names[j], v[positive[j]]);
            return 1;
        }
    }
    if (!(fabs(v[IX_omega_start]) <= v[IX_omega_max])) {
        snprintf(msg, n, "omega_start = %.17g rad/s must not exceed the speed bound omega_max = "
                 "%.17g rad/s in magnitude", v[IX_omega_start], v[IX_omega_max]);
        return 1;
    }
    return 0;
}

static void prepare(void *work, const double *v) {
    MotorWork *w = (MotorWork *)work;
    w->R = v[IX_R];
    w->L = v[IX_L];
    w->k_t = v[IX_k_t];
    w->J = v[IX_J];
    w->c_v = v[IX_c_v];
    w->K_p = v[IX_K_p];
    w->K_i = v[IX_K_i];
    w->U_max = v[IX_U_max];
    w->T_t = v[IX_T_t];
    w->omega_max = v[IX_omega_max];
    w->ripple_A = v[IX_ripple_amplitude];
    w->ripple_n = v[IX_ripple_order];
    w->ripple_phi = v[IX_ripple_phase];
    w->theta_start = v[IX_theta_start];
    w->omega_start = v[IX_omega_start];
    w->i_start = v[IX_i_start];
    w->z_start = v[IX_integrator_start];
}

static int set_inputs(void *work, const double *v, char *msg, size_t n) {
    MotorWork *w = (MotorWork *)work;
    (void)msg;
    (void)n;
    w->omega_set = v[IX_omega_set];
    w->T_shaft = v[IX_T_shaft];
    return 0;
}

static void initial_state(const void *work, double t0, double *y) {
    const MotorWork *w = (const MotorWork *)work;
    (void)t0;
    y[S_THETA] = w->theta_start;
    y[S_OMEGA] = w->omega_start;
    y[S_I] = w->i_start;
    y[S_Z] = w->z_start;
    y[S_E_EL] = y[S_E_R] = y[S_E_VISC] = y[S_W_SHAFT] = 0.0;
}

/* the PI command and the limited voltage */
static double voltage(const MotorWork *w, const double *y, double *u_cmd) {
    *u_cmd = w->K_p * (w->omega_set - y[S_OMEGA]) + w->K_i * y[S_Z];
    return fmin(w->U_max, fmax(-w->U_max, *u_cmd));
}

/* The ripple torque A sin(n theta + phi) and its potential U = (A/n)(cos(n theta + phi) -
 * cos phi) = -A theta sin(phi + n theta/2) sinc(n theta/2): T_r = -dU/dtheta, U(0) = 0, and
 * n = 0 (a constant torque A sin phi) is the limit (components.motor_ripple). */
static double ripple(const MotorWork *w, double theta, double *potential) {
    const double half = 0.5 * w->ripple_n * theta;
    const double sinc = half != 0.0 ? sin(half) / half : 1.0;
    *potential = -w->ripple_A * theta * sin(w->ripple_phi + half) * sinc;
    return w->ripple_A * sin(w->ripple_n * theta + w->ripple_phi);
}

/* T_airgap = k_t i + the ripple; the ripple's potential into *potential. */
static double airgap_torque(const MotorWork *w, const double *y, double *potential) {
    return w->k_t * y[S_I] + ripple(w, y[S_THETA], potential);
}

static void rhs(const void *work, double t, const double *y, const int *modes, double *dy) {
    const MotorWork *w = (const MotorWork *)work;
    const double omega = y[S_OMEGA], i = y[S_I];
    double u_cmd;
    const double u = voltage(w, y, &u_cmd);
    double potential;
    const double torque = airgap_torque(w, y, &potential);
    (void)t;
    (void)modes;
    dy[S_THETA] = omega;
    dy[S_OMEGA] = (torque - w->c_v * omega - w->T_shaft) / w->J;
    dy[S_I] = (u - w->R * i - w->k_t * omega) / w->L;
    dy[S_Z] = (w->omega_set - omega) + (u - u_cmd) / (w->K_i * w->T_t);
    dy[S_E_EL] = u * i;
    dy[S_E_R] = w->R * i * i;
    dy[S_E_VISC] = w->c_v * omega * omega;
    dy[S_W_SHAFT] = w->T_shaft * omega;
}

static void outputs(const void *work, double t, const double *y, const int *modes, double *v) {
    const MotorWork *w = (const MotorWork *)work;
    const double omega = y[S_OMEGA], i = y[S_I];
    double u_cmd;
    const double u = voltage(w, y, &u_cmd);
    double potential;
    const double torque = airgap_torque(w, y, &potential);
    (void)t;
    (void)modes;
    v[IX_theta] = y[S_THETA];
    v[IX_omega] = omega;
    v[IX_i] = i;
    v[IX_u] = u;
    v[IX_T_airgap] = torque;
    v[IX_P_el] = u * i;
    v[IX_E_el] = y[S_E_EL];
    v[IX_E_R] = y[S_E_R];
    v[IX_E_visc] = y[S_E_VISC];
    v[IX_W_shaft] = y[S_W_SHAFT];
    v[IX_E_stored] = 0.5 * (w->J * omega * omega + w->L * i * i) + potential;
}

/* Scales: speed 1e-3 of the operating speed, current at the voltage limit over 1e3 R,
 * energies: one rad of work at the stall torque k_t U_max/R. */
static void absolute_tolerances(const void *work, double rtol, double *atol) {
    const MotorWork *w = (const MotorWork *)work;
    const double omega_scale = fmax(fabs(w->omega_start), 1.0);
    const double i_scale = w->U_max / w->R;
    const double energy = fmax(w->k_t * i_scale, 1.0);
    atol[S_THETA] = rtol;
    atol[S_OMEGA] = rtol * omega_scale * 1e-3;
    atol[S_I] = rtol * i_scale * 1e-3;
    atol[S_Z] = rtol;
    atol[S_E_EL] = atol[S_E_R] = atol[S_E_VISC] = atol[S_W_SHAFT] = rtol * energy;
}

static int check_bounds(const void *work, double t, const double *y, char *msg, size_t n) {
    const MotorWork *w = (const MotorWork *)work;
    (void)t;
    if (!(fabs(y[S_OMEGA]) <= w->omega_max)) {
        snprintf(msg, n, "omega = %.6g rad/s exceeds the speed bound omega_max = %.6g rad/s",
                 y[S_OMEGA], w->omega_max);
        return 1;
    }
    return 0;
}

/* The exact derivative of rhs and outputs (fmu_model.h). The voltage limit is a kink: inside
 * it (|u_cmd| <= U_max, the branch voltage() takes) u follows u_cmd, beyond it u is constant. */
static void directional_derivative(const void *work, double t, const double *y,
                                   const int *modes, const double *dy, const double *dv,
                                   double *ddy, double *dout) {
    const MotorWork *w = (const MotorWork *)work;
    const double omega = y[S_OMEGA], i = y[S_I], d_omega = dy[S_OMEGA], d_i = dy[S_I];
    double u_cmd;
    const double u = voltage(w, y, &u_cmd);
    const double angle = w->ripple_n * y[S_THETA] + w->ripple_phi;
    const double ripple_torque = w->ripple_A * sin(angle);
    const double d_ripple = w->ripple_A * w->ripple_n * cos(angle) * dy[S_THETA];
    const double d_u_cmd = w->K_p * (dv[IX_omega_set] - d_omega) + w->K_i * dy[S_Z];
    const double d_u = fabs(u_cmd) <= w->U_max ? d_u_cmd : 0.0;
    const double d_torque = w->k_t * d_i + d_ripple;
    (void)t;
    (void)modes;
    ddy[S_THETA] = d_omega;
    ddy[S_OMEGA] = (d_torque - w->c_v * d_omega - dv[IX_T_shaft]) / w->J;
    ddy[S_I] = (d_u - w->R * d_i - w->k_t * d_omega) / w->L;
    ddy[S_Z] = (dv[IX_omega_set] - d_omega) + (d_u - d_u_cmd) / (w->K_i * w->T_t);
    ddy[S_E_EL] = d_u * i + u * d_i;
    ddy[S_E_R] = 2.0 * w->R * i * d_i;
    ddy[S_E_VISC] = 2.0 * w->c_v * omega * d_omega;
    ddy[S_W_SHAFT] = dv[IX_T_shaft] * omega + w->T_shaft * d_omega;
    dout[IX_theta] = dy[S_THETA];
    dout[IX_omega] = d_omega;
    dout[IX_i] = d_i;
    dout[IX_u] = d_u;
    dout[IX_T_airgap] = d_torque;
    dout[IX_P_el] = ddy[S_E_EL];
    dout[IX_E_el] = dy[S_E_EL];
    dout[IX_E_R] = dy[S_E_R];
    dout[IX_E_visc] = dy[S_E_VISC];
    dout[IX_W_shaft] = dy[S_W_SHAFT];
    /* the ripple's potential has the derivative -T_r d theta */
    dout[IX_E_stored] = w->J * omega * d_omega + w->L * i * d_i - ripple_torque * dy[S_THETA];
}

const fmuModel fmu_model = {
    "motor",
    N_STATES,
    0,
    0,
    sizeof(MotorWork),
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
