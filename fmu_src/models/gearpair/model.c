/* Gear pair, torsional form (docs/model.md section 4a): the C mirror of
 * gearfmu/physics/torsional.py (TorsionalModel) for the framework in fmu_src/framework.
 *
 * State y = (theta_p, omega_p, q, q_dot, int e dt, E_damping, E_friction, W_excitation, W_in,
 * W_out), q = r_p theta_p - r_g theta_g, e = omega_g - omega_g,set the dynamometer's speed error
 * (zero rate under load_control = torque); the last five are the energy integrals of the
 * balance of docs/model.md section 9 (they feed nothing back).
 * Modes: [0] contact (+1 drive flank, 0 separated, -1 back flank), [1] friction: lambda = +-1,
 * or 0 = Filippov sliding mode on v_s = 0 with lambda = lambda_eq in [-1, 1], [2] tooth index n
 * (the contact sweeps phi in [2 pi n - pi, 2 pi n + pi)), kept modulo 2^30 (see tooth_phase:
 * n itself is recovered from phi, so no start time or speed overflows an int).
 * Switching functions: x - b, x + b, v_s (in the sliding mode 1 - |lambda_eq|),
 * phi - 2 pi n - pi, phi - 2 pi n + pi. */
#include <float.h>
#include <math.h>
#include <stdio.h>

#include "fmu_model.h"
#include "model_variables.h"

/* N_MAX_LIMIT, DIP_PER_K1 and DIP_PER_K3 come from the generated header (Python physics). */
#define PI 3.14159265358979323846
#define TWO_PI (2.0 * PI)
#define TWO_PI_LOW 2.4492935982947064e-16 /* 2 pi - TWO_PI: the part of 2 pi a double drops */
#define TRIG_RECURRENCE_TEETH 32 /* up to this z_p sin/cos of phi come from theta_p's */

enum { MODE_CONTACT, MODE_FRICTION, MODE_TOOTH, N_MODES };
enum { SW_DRIVE_FLANK, SW_BACK_FLANK, SW_FRICTION, SW_TOOTH_NEXT, SW_TOOTH_PREVIOUS, N_SWITCHES };
enum {
    S_THETA_P, S_OMEGA_P, S_Q, S_Q_DOT, S_SPEED_ERROR_INT,
    S_E_DAMPING, S_E_FRICTION, S_W_EXCITATION, S_W_IN, S_W_OUT, N_STATES
};
#define FRICTION_SLIDING 0

typedef struct {
    /* parameters and derived constants */
    double z, r_p, r_g, I_p, I_g, b, e_a, c_m, s_max, arm0, L, k_av, omega_e;
    double omega_p0, omega_max, fault_angle, pulse_constant;
    double theta_nominal0; /* omega_p0 t0 modulo 2 pi: the nominal pinion angle at the start */
    double cos_fault, sin_fault;   /* of fault_angle */
    int trig_from_angle;   /* phase from the angle with few teeth: see kinematics() */
    double inv_tau;                 /* sliding-surface stabilisation 1/tau = omega_e */
    double K_p, K_i, omega_g_set;   /* dynamometer PI gains and set speed */
    int n_max, nominal_time, dynamometer;
    double sq[N_MAX_LIMIT];                    /* sin coefficients of k11 (odd n only) */
    double sq_n[N_MAX_LIMIT];                  /* n sq: the cos coefficients of dk11/dphi */
    double pc[N_MAX_LIMIT], ps[N_MAX_LIMIT];   /* cos/sin coefficients of the fault pulse */
    double pc_n[N_MAX_LIMIT], ps_n[N_MAX_LIMIT]; /* n pc, n ps: those of its derivative */
    /* inputs, constant over a step */
    double T_p, T_g, alpha, mu;
} GearWork;

static int sgn(double v) { return (v > 0.0) - (v < 0.0); }

/* ---- parameters ------------------------------------------------------------------------- */
static double pulse_constant_of(const double *v) {
    double mean = v[IX_k_3] / v[IX_z_p];
    return v[IX_pulse_mean] == 1.0 ? 2.0 * mean : mean;
}

/* The cross checks of GearParameters.validate (per-variable ranges are the framework's). */
static int check_parameters(const double *v, char *msg, size_t n) {
    const double a = v[IX_a], r_p = v[IX_r_p], r_g = v[IX_r_g], r_ag = v[IX_r_ag];
    const double z_p = v[IX_z_p], z_g = v[IX_z_g], k_1 = v[IX_k_1], k_3 = v[IX_k_3];
    double beta, s_max, arm0, extra_mean, worst;
    /* the framework checked each range; these guard the array sizes and divisions anyway */
    if (!(v[IX_n_max] >= 1.0 && v[IX_n_max] <= N_MAX_LIMIT && z_p >= 1.0 && z_g >= 1.0)) {
        snprintf(msg, n, "n_max = %g must lie in 1..%d and z_p, z_g >= 1", v[IX_n_max],
                 N_MAX_LIMIT);
        return 1;
    }
    if (!(fabs(v[IX_omega_p0]) <= v[IX_omega_max])) {
        snprintf(msg, n, "omega_p0 = %.17g rad/s must not exceed the speed bound omega_max = "
                 "%.17g rad/s in magnitude", v[IX_omega_p0], v[IX_omega_max]);
        return 1;
    }
    if (!(a > r_p + r_g)) {
        snprintf(msg, n, "a = %.17g m must exceed r_p + r_g = %.17g m (the line of action needs "
                 "cos beta = (r_p + r_g)/a < 1)", a, r_p + r_g);
        return 1;
    }
    if (fabs(r_p * z_g - r_g * z_p) > 1e-9 * r_p * z_g) {
        snprintf(msg, n, "r_p/r_g = %.6g must equal z_p/z_g = %.6g (base radii of meshing gears "
                 "are proportional to their teeth)", r_p / r_g, z_p / z_g);
        return 1;
    }
    if (!(r_ag > r_g)) {
        snprintf(msg, n, "r_ag = %.17g m must exceed r_g = %.17g m (tip radius)", r_ag, r_g);
        return 1;
    }
    beta = acos((r_p + r_g) / a);
    s_max = sqrt(r_ag * r_ag - r_g * r_g) - r_g * tan(beta);
    arm0 = r_p * tan(beta);
    if (!(s_max > 0.0 && s_max <= arm0)) {
        snprintf(msg, n, "r_ag = %.17g m gives a half contact path s_max = %.4g m; allowed "
                 "0 < s_max <= r_p tan beta = %.4g m", r_ag, s_max, arm0);
        return 1;
    }
    extra_mean = pulse_constant_of(v) - k_3 / z_p;
    worst = 1.0 - DIP_PER_K1 * k_1 - DIP_PER_K3 * k_3 - extra_mean;
    if (!(worst > 0.0)) {
        snprintf(msg, n, "k_1 = %.17g, k_3 = %.17g: the mesh stiffness could become negative; "
                 "allowed %g k_1 + %g k_3 (+ the paper's extra pulse mean) < 1", k_1, k_3,
                 DIP_PER_K1, DIP_PER_K3);
        return 1;
    }
    return 0;
}

static void prepare(void *work, const double *v) {
    GearWork *w = (GearWork *)work;
    const double a = v[IX_a], r_p = v[IX_r_p], r_g = v[IX_r_g], r_ag = v[IX_r_ag];
    const double m_p = v[IX_I_p] / (r_p * r_p), m_g = v[IX_I_g] / (r_g * r_g);
    const double m_e = m_p * m_g / (m_p + m_g);
    const double beta = acos((r_p + r_g) / a);
    const int z_p = (int)v[IX_z_p];
    int k;
    w->z = (double)z_p;
    w->r_p = r_p;
    w->r_g = r_g;
    w->I_p = v[IX_I_p];
    w->I_g = v[IX_I_g];
    w->b = v[IX_b];
    w->e_a = v[IX_F_e] * v[IX_b];
    w->k_av = v[IX_k_av];
    w->omega_e = sqrt(w->k_av / m_e);
    w->c_m = 2.0 * v[IX_zeta_1] * m_e * w->omega_e;
    w->L = sqrt(a * a - (r_p + r_g) * (r_p + r_g));
    w->s_max = sqrt(r_ag * r_ag - r_g * r_g) - r_g * tan(beta);
    w->arm0 = r_p * tan(beta);
    w->omega_p0 = v[IX_omega_p0];
    w->omega_max = v[IX_omega_max];
    w->fault_angle = v[IX_fault_angle];
    w->cos_fault = cos(w->fault_angle);
    w->sin_fault = sin(w->fault_angle);
    w->nominal_time = v[IX_phase_source] == 1.0;
    w->trig_from_angle = !w->nominal_time && z_p <= TRIG_RECURRENCE_TEETH;
    w->pulse_constant = pulse_constant_of(v);
    w->inv_tau = w->omega_e;
    {   /* critically damped PI on the rigid pair reflected to the gear (TorsionalModel) */
        const double inertia = w->I_g + w->I_p * (r_g / r_p) * (r_g / r_p);
        const double omega_c = TWO_PI * v[IX_dyno_bandwidth];
        w->dynamometer = v[IX_load_control] == 1.0;
        w->K_p = 2.0 * inertia * omega_c;
        w->K_i = inertia * omega_c * omega_c;
        w->omega_g_set = w->omega_p0 * r_p / r_g;
    }
    w->n_max = (int)v[IX_n_max];
    for (k = 1; k <= w->n_max; k++) {
        w->sq[k - 1] = (k % 2) ? 2.0 * v[IX_k_1] / (PI * k) : 0.0;
        w->sq_n[k - 1] = w->sq[k - 1] * (double)k;
        w->pc[k - 1] = v[IX_k_3] * sin(TWO_PI * k / z_p) / (k * PI);
        w->ps[k - 1] = v[IX_k_3] * (1.0 - cos(TWO_PI * k / z_p)) / (k * PI);
        w->pc_n[k - 1] = w->pc[k - 1] * (double)k;
        w->ps_n[k - 1] = w->ps[k - 1] * (double)k;
    }
}

/* omega_p0 t0 reduced modulo 2 pi without the rounding of the product: at a Unix-epoch t0
 * (1.7e9 s) omega_p0 t0 is 3e11 rad, whose double has an ulp of 6e-5 rad. The product is split
 * into its double p and the exact error e (fma), p is reduced exactly by fmod against the
 * double TWO_PI, and the k TWO_PI_LOW that double drops from 2 pi is subtracted. The phase of
 * a run at t0 then equals that of a run at 0 with the same omega_p0 t0 mod 2 pi to ~1e-15 rad;
 * within a run the framework's local time keeps the full resolution. */
static void set_start_time(void *work, double t0) {
    GearWork *w = (GearWork *)work;
    const double p = w->omega_p0 * t0, e = fma(w->omega_p0, t0, -p);
    const double r = fmod(p, TWO_PI), k = nearbyint((p - r) / TWO_PI);
    /* the outer fmod matters only where omega_p0 t0 has no angle resolution left (> 2^53) */
    w->theta_nominal0 = isfinite(p) ? fmod(r + fmod(e - k * TWO_PI_LOW, TWO_PI), TWO_PI) : 0.0;
}

static int set_inputs(void *work, const double *v, char *msg, size_t n) {
    GearWork *w = (GearWork *)work;
    (void)msg;
    (void)n; /* ranges and finiteness are checked by the framework when the inputs are set */
    w->T_p = v[IX_T_p];
    w->T_g = v[IX_T_g];
    w->alpha = v[IX_alpha];
    w->mu = v[IX_mu];
    return 0;
}

/* ---- tooth index ----------------------------------------------------------------------------
 * The tooth index n is an integer of any size: z_p omega_p0 t / 2 pi is 3e10 at a Unix-epoch
 * start time (1.7e9 s) at the case-1 speed. The mode holds n modulo TOOTH_WRAP, centred, which
 * is n itself for |n| < 2^29; n is recovered from the mode and the mesh phase phi, which fixes
 * n to within a few teeth (the contact on tooth n sweeps phi in [2 pi n - pi, 2 pi n + pi)). */
#define TOOTH_WRAP 1073741824.0 /* 2^30 */

/* n modulo TOOTH_WRAP in [-2^29, 2^29) (fmod is exact; below 2^29 it is n itself, the hot
 * case, which skips the fmod) */
static double centred_wrap(double n) {
    double r;
    if (fabs(n) < 0.5 * TOOTH_WRAP) return n;
    r = fmod(n, TOOTH_WRAP);
    if (r >= 0.5 * TOOTH_WRAP) r -= TOOTH_WRAP;
    else if (r < -0.5 * TOOTH_WRAP) r += TOOTH_WRAP;
    return r;
}

/* the mode of tooth index n (a double-valued integer) */
static int tooth_mode(double n) { return isfinite(n) ? (int)centred_wrap(n) : 0; }

/* the tooth whose contact sweeps phase phi */
static double nearest_tooth(double phi) { return floor((phi + PI) / TWO_PI); }

/* the tooth index n of a tooth mode at phase phi */
static double tooth_of(double phi, int mode) {
    const double near = nearest_tooth(phi);
    return near + centred_wrap((double)mode - centred_wrap(near));
}

/* phi - 2 pi n, accurate for any n: 2 pi n is subtracted in two parts, n TWO_PI exactly (fma)
 * and n TWO_PI_LOW. What remains is the rounding of phi itself, half an ulp: 1.2e-4 rad at
 * phi = 1.9e12 rad (a Unix-epoch start time, phase_source = nominal time), see docs/fmu.md. */
static double tooth_phase(double phi, int mode) {
    const double n = tooth_of(phi, mode);
    return fma(-n, TWO_PI, phi) - n * TWO_PI_LOW;
}

/* ---- kinematics and excitations ------------------------------------------------------------ */
typedef struct {
    double phi, phi_dot, s1, c1; /* mesh phase, its rate, sin phi, cos phi */
    double x, x_dot;
    int has_psi;                 /* cos psi, sin psi known (else stiffness forms them) */
    double cpsi, spsi;
} Kinematics;

/* Mesh phase phi: from the actual pinion angle, or from the nominal time omega_p0 (t0 + t)
 * (t is the local time since the start time t0, see fmu_model.h). */
static double mesh_phase(const GearWork *w, double t, const double *y) {
    /* (z omega_p0) t first: the rounding of TorsionalModel.phase for t0 = 0 */
    return w->nominal_time ? w->z * w->omega_p0 * t + w->z * w->theta_nominal0
                           : w->z * y[S_THETA_P];
}

/* With the phase from the angle, phi = z theta_p and psi = theta_p - fault_angle: where the
 * fault pulse is summed (alpha != 0) one sine and cosine of theta_p give both, psi's by the
 * rotation by fault_angle, phi's as (cos theta_p + i sin theta_p)^z by binary powering
 * (for few teeth, z <= TRIG_RECURRENCE_TEETH: the round-off grows with z, ~z ulp, 4e-15 at
 * z = 32 against an extended-precision sin, as with the angle-addition recurrence, whose
 * z - 1 dependent rotations the powering cuts to ~2 log2 z). This
 * halves the calls of sin and cos per evaluation; sin(z theta_p) so formed differs from
 * sin of the rounded product z theta_p in the last bits only (it is the more accurate of the
 * two at large angles, where the product's rounding dominates). */
static void kinematics(const GearWork *w, double t, const double *y, Kinematics *k) {
    k->phi = mesh_phase(w, t, y);
    k->phi_dot = w->nominal_time ? w->z * w->omega_p0 : w->z * y[S_OMEGA_P];
    if (w->trig_from_angle && w->alpha != 0.0) {
        const double c = cos(y[S_THETA_P]), s = sin(y[S_THETA_P]);
        double cn = 1.0, sn = 0.0, cp = c, sp = s, tmp;
        int j;
        /* (c + i s)^z: square (cp, sp), multiply it into (cn, sn) for each set bit of z */
        for (j = (int)w->z;; j >>= 1) {
            if (j & 1) {
                tmp = cn * cp - sn * sp;
                sn = sn * cp + cn * sp;
                cn = tmp;
            }
            if (j <= 1) break;
            tmp = cp * cp - sp * sp;
            sp = 2.0 * sp * cp;
            cp = tmp;
        }
        k->s1 = sn;
        k->c1 = cn;
        k->has_psi = 1;
        k->cpsi = c * w->cos_fault + s * w->sin_fault;
        k->spsi = s * w->cos_fault - c * w->sin_fault;
    } else {
        k->s1 = sin(k->phi);
        k->c1 = cos(k->phi);
        k->has_psi = 0;
        k->cpsi = k->spsi = 0.0;
    }
    k->x = y[S_Q] - w->e_a * k->s1;
    k->x_dot = y[S_Q_DOT] - w->e_a * k->c1 * k->phi_dot;
}

/* stiffness() where kinematics() formed phi's and psi's sine and cosine from theta_p's (the
 * phase from the angle, the FMU's default, with alpha != 0): the same sums in fewer dependent
 * operations, k11's odd orders in steps of 2 phi, the pulse's odd and even orders in two
 * chains in steps of 2 psi, and its derivative from the coefficients n pc, n ps. They differ
 * from stiffness()'s in the last bits (~1e-16 of k_av). The other paths keep stiffness()'s
 * arithmetic, bit-identical to what the paper's checks (run at the nominal-time phase) were
 * validated with. */
static double stiffness_from_angle(const GearWork *w, const Kinematics *k, double *slope) {
    const double c2 = k->c1 * k->c1 - k->s1 * k->s1, s2 = 2.0 * k->s1 * k->c1;
    const double c = k->cpsi, s = k->spsi, cc = c * c - s * s, ss = 2.0 * s * c;
    double sum = 0.0, dsum = 0.0, cn = k->c1, sn = k->s1, tmp;
    double pulse = 0.0, dpulse = 0.0, pulse2 = 0.0, dpulse2 = 0.0, ce = cc, se = ss;
    int j;
    for (j = 0; j < w->n_max; j += 2) { /* sq[j] = 0 for even orders n = j + 1 */
        sum += w->sq[j] * sn;
        dsum += w->sq_n[j] * cn;
        tmp = cn * c2 - sn * s2;
        sn = sn * c2 + cn * s2;
        cn = tmp;
    }
    cn = c;
    sn = s;
    for (j = 0; j + 1 < w->n_max; j += 2) {
        pulse += w->pc[j] * cn + w->ps[j] * sn;
        dpulse += w->ps_n[j] * cn - w->pc_n[j] * sn;
        pulse2 += w->pc[j + 1] * ce + w->ps[j + 1] * se;
        dpulse2 += w->ps_n[j + 1] * ce - w->pc_n[j + 1] * se;
        tmp = cn * cc - sn * ss;
        sn = sn * cc + cn * ss;
        cn = tmp;
        tmp = ce * cc - se * ss;
        se = se * cc + ce * ss;
        ce = tmp;
    }
    if (j < w->n_max) { /* odd n_max: the last order */
        pulse += w->pc[j] * cn + w->ps[j] * sn;
        dpulse += w->ps_n[j] * cn - w->pc_n[j] * sn;
    }
    pulse += pulse2;
    dpulse += dpulse2;
    if (slope) *slope = w->k_av * (dsum - w->alpha * dpulse / w->z);
    return w->k_av * (1.0 + sum - w->alpha * (w->pulse_constant + pulse));
}

/* k(phi, psi) = k_av [1 + k11(phi) - alpha k12(psi)]; Fourier sums by the angle-addition
 * recurrence, one sin/cos of phi (given) and of psi. If slope is not NULL, it receives
 * dk/dphi (psi = phi/z - fault_angle), which the excitation power needs. */
static double stiffness(const GearWork *w, const Kinematics *k, double *slope) {
    double sum = 0.0, dsum = 0.0, cn = k->c1, sn = k->s1, tmp, n;
    int j;
    if (k->has_psi) return stiffness_from_angle(w, k, slope);
    /* k11 has odd orders only (sq[j] = 0 for even n = j + 1): two recurrence steps per term */
    for (j = 0; j < w->n_max; j += 2) {
        sum += w->sq[j] * sn;
        dsum += w->sq_n[j] * cn;
        tmp = cn * k->c1 - sn * k->s1;
        sn = sn * k->c1 + cn * k->s1;
        cn = tmp;
        tmp = cn * k->c1 - sn * k->s1;
        sn = sn * k->c1 + cn * k->s1;
        cn = tmp;
    }
    if (w->alpha != 0.0) {
        const double psi = k->phi / w->z - w->fault_angle;
        const double c = k->has_psi ? k->cpsi : cos(psi), s = k->has_psi ? k->spsi : sin(psi);
        double pulse = 0.0, dpulse = 0.0;
        cn = c;
        sn = s;
        for (j = 0, n = 1.0; j < w->n_max; j++, n += 1.0) {
            pulse += w->pc[j] * cn + w->ps[j] * sn;
            dpulse += n * (w->ps[j] * cn - w->pc[j] * sn);
            tmp = cn * c - sn * s;
            sn = sn * c + cn * s;
            cn = tmp;
        }
        if (slope) *slope = w->k_av * (dsum - w->alpha * dpulse / w->z);
        return w->k_av * (1.0 + sum - w->alpha * (w->pulse_constant + pulse));
    }
    if (slope) *slope = w->k_av * dsum;
    return w->k_av * (1.0 + sum);
}

static double dead_zone(double x, double b, int contact) {
    if (contact > 0) return x - b;
    if (contact < 0) return x + b;
    return 0.0;
}

static int contact_mode(double x, double x_dot, double b) {
    if (x > b || (x == b && x_dot > 0.0)) return 1;
    if (x < -b || (x == -b && x_dot < 0.0)) return -1;
    return 0;
}

/* Mesh force along the line of action F = c_m x_dot + k f(x) for a contact mode. */
static double mesh_force(const GearWork *w, const Kinematics *k, double stiff, int contact) {
    return w->c_m * k->x_dot + stiff * dead_zone(k->x, w->b, contact);
}

static double gear_speed(const GearWork *w, const double *y) {
    return (w->r_p * y[S_OMEGA_P] - y[S_Q_DOT]) / w->r_g;
}

/* Friction arm of the pinion for the contact on tooth pair `tooth` (a tooth mode): r_p tan beta
 * plus the contact position s = s_max (phi - 2 pi n)/pi (excitations.contact_position). */
static double arm_p(const GearWork *w, double phi, int tooth) {
    return w->arm0 + w->s_max * tooth_phase(phi, tooth) / PI;
}

/* T_load: torque the load applies to the gear; the dynamometer's PI on the speed error. */
static double load_torque(const GearWork *w, const double *y, double omega_g) {
    if (!w->dynamometer) return w->T_g;
    return w->T_g + w->K_p * (omega_g - w->omega_g_set) + w->K_i * y[S_SPEED_ERROR_INT];
}

/* Everything lambda enters (TorsionalModel._dynamics): omega_p_dot = a_p + lambda b_p,
 * omega_g_dot = a_g + lambda b_g, and the friction field dv_s/dt = a + lambda b with
 * v_s = omega_p l_p - omega_g l_g, dl_p/dt = -dl_g/dt = s_max phi_dot/pi; `a` includes the
 * stabilisation v_s/tau, so that lambda_eq = -a/b gives dv_s/dt = -v_s/tau. */
typedef struct {
    double force, stiff, stiff_slope, a_p, b_p, a_g, b_g, omega_g, v_s, a, b, T_load;
} Dynamics;

static void dynamics(const GearWork *w, const Kinematics *k, const double *y, int contact,
                     int tooth, Dynamics *d) {
    const double l_p = arm_p(w, k->phi, tooth), l_g = w->L - l_p;
    const double omega_p = y[S_OMEGA_P];
    d->stiff = stiffness(w, k, &d->stiff_slope);
    d->force = mesh_force(w, k, d->stiff, contact);
    d->omega_g = gear_speed(w, y);
    d->T_load = load_torque(w, y, d->omega_g);
    d->a_p = (w->T_p - w->r_p * d->force) / w->I_p;
    d->b_p = -w->mu * l_p * d->force / w->I_p;
    d->a_g = (w->r_g * d->force - d->T_load) / w->I_g;
    d->b_g = w->mu * l_g * d->force / w->I_g;
    d->v_s = omega_p * l_p - d->omega_g * l_g;
    d->a = d->a_p * l_p - d->a_g * l_g + w->s_max * k->phi_dot / PI * (omega_p + d->omega_g) +
           d->v_s * w->inv_tau;
    d->b = d->b_p * l_p - d->b_g * l_g;
}

/* Filippov: both sides' fields point at v_s = 0 (b < 0, |lambda_eq| = |a/b| < 1). */
static int attracts(const Dynamics *d) { return d->b < 0.0 && fabs(d->a) < -d->b; }

/* lambda in the sliding mode: lambda_eq limited to [-1, 1]; sgn a where b >= 0 (left at once) */
static double sliding_lambda(const Dynamics *d) {
    if (d->b < 0.0) return fmin(1.0, fmax(-1.0, -d->a / d->b));
    return (double)sgn(d->a);
}

static double friction_lambda(const Dynamics *d, int friction) {
    return friction == FRICTION_SLIDING ? sliding_lambda(d) : (double)friction;
}

/* Friction mode of a state: sgn v_s; on v_s = 0 the sliding mode if it attracts, else the
 * direction the field pushes, or the contact's sweep if a = 0 (hybrid.friction_mode). */
static int friction_mode(const Dynamics *d, const Kinematics *k) {
    if (d->v_s != 0.0) return sgn(d->v_s);
    if (attracts(d)) return FRICTION_SLIDING;
    if (d->a != 0.0) return sgn(d->a);
    return k->phi_dot >= 0.0 ? 1 : -1;
}

/* ---- hybrid system -------------------------------------------------------------------------- */
static void initial_state(const void *work, double t0, double *y) {
    const GearWork *w = (const GearWork *)work;
    const double k_mean = w->k_av * (1.0 - w->alpha * w->pulse_constant);
    const double x0 = sgn(w->T_p) * w->b + w->T_p / (w->r_p * k_mean);
    const double phi = w->nominal_time ? w->z * w->theta_nominal0 : 0.0; /* theta_p = 0 */
    (void)t0; /* the start phase is in work (set_start_time); local time 0 */
    y[S_THETA_P] = 0.0;
    y[S_OMEGA_P] = w->omega_p0;
    y[S_Q] = x0 + w->e_a * sin(phi);
    y[S_Q_DOT] = 0.0;
    /* under the dynamometer the integral starts at the load that holds the rigid pair
     * (TorsionalModel.holding_load_torque, docs/model.md section 8) */
    y[S_SPEED_ERROR_INT] = 0.0;
    y[S_E_DAMPING] = y[S_E_FRICTION] = y[S_W_EXCITATION] = y[S_W_IN] = y[S_W_OUT] = 0.0;
    if (w->dynamometer) {
        const double half = sgn(w->omega_p0) * w->mu * w->s_max / 2.0;
        const double holding = w->T_p * (w->r_g - half) / (w->r_p + half);
        y[S_SPEED_ERROR_INT] = (holding - w->T_g) / w->K_i;
    }
}

static void initial_modes(const void *work, double t, const double *y, int *modes) {
    const GearWork *w = (const GearWork *)work;
    Kinematics k;
    Dynamics d;
    kinematics(w, t, y, &k);
    modes[MODE_CONTACT] = contact_mode(k.x, k.x_dot, w->b);
    modes[MODE_TOOTH] = tooth_mode(nearest_tooth(k.phi));
    dynamics(w, &k, y, modes[MODE_CONTACT], modes[MODE_TOOTH], &d);
    modes[MODE_FRICTION] = friction_mode(&d, &k);
}

/* The energy balance (docs/model.md section 9): d/dt (kinetic + mesh potential k f(x)^2/2)
 * = T_p omega_p - T_load omega_g - c_m x_dot^2 - mu lambda F v_s + P_exc with the excitation
 * power P_exc = (dk/dt) f^2/2 - F de/dt (k and e vary with the mesh phase; no torque reacts). */
static double excitation_power(const GearWork *w, const Kinematics *k, const Dynamics *d,
                               int contact) {
    const double f = dead_zone(k->x, w->b, contact);
    return 0.5 * d->stiff_slope * k->phi_dot * f * f - d->force * w->e_a * k->c1 * k->phi_dot;
}

static void energy_rates(const GearWork *w, const Kinematics *k, const Dynamics *d,
                         const double *y, int contact, double lambda, double *dy) {
    dy[S_E_DAMPING] = w->c_m * k->x_dot * k->x_dot;
    dy[S_E_FRICTION] = w->mu * lambda * d->force * d->v_s;
    dy[S_W_EXCITATION] = excitation_power(w, k, d, contact);
    dy[S_W_IN] = w->T_p * y[S_OMEGA_P];
    dy[S_W_OUT] = d->T_load * d->omega_g;
}

/* rhs without friction (mu = 0): the arms, the sliding velocity and lambda only ever enter
 * multiplied by mu, so they are not formed (the same values as rhs: the terms it adds are
 * exact zeros). */
static void rhs_frictionless(const GearWork *w, double t, const double *y, const int *modes,
                             double *dy) {
    Kinematics k;
    double stiff, slope, force, omega_g, T_load, omega_p_dot, omega_g_dot, f;
    kinematics(w, t, y, &k);
    stiff = stiffness(w, &k, &slope);
    force = mesh_force(w, &k, stiff, modes[MODE_CONTACT]);
    omega_g = gear_speed(w, y);
    T_load = load_torque(w, y, omega_g);
    omega_p_dot = (w->T_p - w->r_p * force) / w->I_p;
    omega_g_dot = (w->r_g * force - T_load) / w->I_g;
    f = dead_zone(k.x, w->b, modes[MODE_CONTACT]);
    dy[S_THETA_P] = y[S_OMEGA_P];
    dy[S_OMEGA_P] = omega_p_dot;
    dy[S_Q] = y[S_Q_DOT];
    dy[S_Q_DOT] = w->r_p * omega_p_dot - w->r_g * omega_g_dot;
    dy[S_SPEED_ERROR_INT] = w->dynamometer ? omega_g - w->omega_g_set : 0.0;
    dy[S_E_DAMPING] = w->c_m * k.x_dot * k.x_dot;
    dy[S_E_FRICTION] = 0.0;
    dy[S_W_EXCITATION] = 0.5 * slope * k.phi_dot * f * f - force * w->e_a * k.c1 * k.phi_dot;
    dy[S_W_IN] = w->T_p * y[S_OMEGA_P];
    dy[S_W_OUT] = T_load * omega_g;
}

static void rhs(const void *work, double t, const double *y, const int *modes, double *dy) {
    const GearWork *w = (const GearWork *)work;
    Kinematics k;
    Dynamics d;
    double lambda, omega_p_dot, omega_g_dot;
    if (w->mu == 0.0) {
        rhs_frictionless(w, t, y, modes, dy);
        return;
    }
    kinematics(w, t, y, &k);
    dynamics(w, &k, y, modes[MODE_CONTACT], modes[MODE_TOOTH], &d);
    lambda = friction_lambda(&d, modes[MODE_FRICTION]);
    omega_p_dot = d.a_p + lambda * d.b_p;
    omega_g_dot = d.a_g + lambda * d.b_g;
    dy[S_THETA_P] = y[S_OMEGA_P];
    dy[S_OMEGA_P] = omega_p_dot;
    dy[S_Q] = y[S_Q_DOT];
    dy[S_Q_DOT] = w->r_p * omega_p_dot - w->r_g * omega_g_dot;
    dy[S_SPEED_ERROR_INT] = w->dynamometer ? d.omega_g - w->omega_g_set : 0.0;
    energy_rates(w, &k, &d, y, modes[MODE_CONTACT], lambda, dy);
}

static void switches(const void *work, double t, const double *y, const int *modes, double *g) {
    const GearWork *w = (const GearWork *)work;
    Kinematics k;
    Dynamics d;
    double centre;
    kinematics(w, t, y, &k);
    centre = tooth_phase(k.phi, modes[MODE_TOOTH]);
    g[SW_DRIVE_FLANK] = k.x - w->b;
    g[SW_BACK_FLANK] = k.x + w->b;
    if (modes[MODE_FRICTION] != FRICTION_SLIDING) { /* v_s: kinematics only */
        const double l_p = arm_p(w, k.phi, modes[MODE_TOOTH]);
        g[SW_FRICTION] = y[S_OMEGA_P] * l_p - gear_speed(w, y) * (w->L - l_p);
    } else {
        dynamics(w, &k, y, modes[MODE_CONTACT], modes[MODE_TOOTH], &d);
        g[SW_FRICTION] = d.b < 0.0 ? 1.0 - fabs(d.a / d.b) : -1.0;
    }
    g[SW_TOOTH_NEXT] = centre - PI;
    g[SW_TOOTH_PREVIOUS] = centre + PI;
}

static void expected_signs(const int *modes, int *signs) {
    signs[SW_DRIVE_FLANK] = modes[MODE_CONTACT] > 0 ? 1 : -1;
    signs[SW_BACK_FLANK] = modes[MODE_CONTACT] >= 0 ? 1 : -1;
    signs[SW_FRICTION] = modes[MODE_FRICTION] >= 0 ? 1 : -1; /* sliding: 1 - |lambda_eq| > 0 */
    signs[SW_TOOTH_NEXT] = -1;
    signs[SW_TOOTH_PREVIOUS] = 1;
}

/* Model Exchange event indicators (docs/model.md, "Event indicators of Model Exchange"):
 * z_i = s_i g_i + h_i with the expected sign s_i and a hysteresis band h_i > 0, so that an
 * indicator is positive while the modes hold and an event fires once s_i g_i = -h_i. Right
 * after the switch the indicator of that switch is s_new g + h = -s_old g + h = 2 h (> 0, not
 * the zero a root finder refuses to start from), and no indicator is zero at the start (v_s = 0
 * at the pitch point gives z = h). The bands are 1e-9 of each function's scale: far above its
 * round-off, far below what moves the response (the Co-Simulation integrator, which locates
 * the zeros of g itself, agrees to ~1e-9 b). With mu = 0 the friction direction has no effect
 * and its indicator is the constant 1 (in the sliding mode -1: B = 0 cannot hold v_s = 0). */
#define ME_BAND 1e-9
void fmu_model_event_indicators(const void *work, double t, const double *y, const int *modes,
                                double *z) {
    const GearWork *w = (const GearWork *)work;
    double deflection = fmax(fmax(w->b, fabs(w->e_a)), fabs(w->T_p) / (w->r_p * w->k_av));
    const double speed = fmax(fabs(w->omega_p0), 1.0) * w->L; /* v_s ~ omega l */
    const double phi = mesh_phase(w, t, y);
    int s[N_SWITCHES], i;
    double band[N_SWITCHES];
    if (!(deflection > 0.0)) deflection = 1e-6;
    switches(work, t, y, modes, z);
    expected_signs(modes, s);
    band[SW_DRIVE_FLANK] = band[SW_BACK_FLANK] = ME_BAND * deflection;
    band[SW_FRICTION] = modes[MODE_FRICTION] == FRICTION_SLIDING ? ME_BAND : ME_BAND * speed;
    /* the tooth phase carries the rounding of phi (half an ulp, tooth_phase) */
    band[SW_TOOTH_NEXT] = band[SW_TOOTH_PREVIOUS] = fmax(ME_BAND, 8.0 * DBL_EPSILON * fabs(phi));
    for (i = 0; i < N_SWITCHES; i++) z[i] = s[i] * z[i] + band[i];
    if (w->mu == 0.0) z[SW_FRICTION] = modes[MODE_FRICTION] == FRICTION_SLIDING ? -1.0 : 1.0;
}

/* Friction: a zero of v_s enters the sliding mode if it attracts, else lambda = direction;
 * leaving the sliding mode goes to lambda = sgn lambda_eq; at a tooth handover the mode is
 * re-read on the new tooth pair (hybrid.next_modes). */
static void next_modes(const void *work, double t, const double *y, int *modes, int index,
                       int direction) {
    const GearWork *w = (const GearWork *)work;
    Kinematics k;
    Dynamics d;
    switch (index) {
        case SW_DRIVE_FLANK:
            modes[MODE_CONTACT] = direction > 0 ? 1 : 0;
            break;
        case SW_BACK_FLANK:
            modes[MODE_CONTACT] = direction > 0 ? 0 : -1;
            break;
        case SW_FRICTION:
            kinematics(w, t, y, &k);
            dynamics(w, &k, y, modes[MODE_CONTACT], modes[MODE_TOOTH], &d);
            if (modes[MODE_FRICTION] == FRICTION_SLIDING)
                modes[MODE_FRICTION] = d.a != 0.0 ? sgn(d.a) : (k.phi_dot >= 0.0 ? 1 : -1);
            else
                modes[MODE_FRICTION] = attracts(&d) ? FRICTION_SLIDING : direction;
            break;
        case SW_TOOTH_NEXT:
        case SW_TOOTH_PREVIOUS:
            modes[MODE_TOOTH] =
                tooth_mode((double)modes[MODE_TOOTH] + (index == SW_TOOTH_NEXT ? 1.0 : -1.0));
            kinematics(w, t, y, &k);
            dynamics(w, &k, y, modes[MODE_CONTACT], modes[MODE_TOOTH], &d);
            modes[MODE_FRICTION] = friction_mode(&d, &k);
            break;
        default:
            break;
    }
}

static void outputs(const void *work, double t, const double *y, const int *modes, double *v) {
    const GearWork *w = (const GearWork *)work;
    Kinematics k;
    Dynamics d;
    kinematics(w, t, y, &k);
    dynamics(w, &k, y, modes[MODE_CONTACT], modes[MODE_TOOTH], &d);
    v[IX_x] = k.x;
    v[IX_x_dot] = k.x_dot;
    v[IX_F_mesh] = d.force;
    v[IX_theta_p] = y[S_THETA_P];
    v[IX_omega_p] = y[S_OMEGA_P];
    v[IX_theta_g] = (w->r_p * y[S_THETA_P] - y[S_Q]) / w->r_g;
    v[IX_omega_g] = d.omega_g;
    v[IX_k_mesh] = d.stiff;
    v[IX_contact] = (double)modes[MODE_CONTACT];
    v[IX_lambda_friction] = friction_lambda(&d, modes[MODE_FRICTION]);
    v[IX_T_load] = d.T_load;
    {
        const double f = dead_zone(k.x, w->b, modes[MODE_CONTACT]);
        v[IX_E_damping] = y[S_E_DAMPING];
        v[IX_E_friction] = y[S_E_FRICTION];
        v[IX_W_excitation] = y[S_W_EXCITATION];
        v[IX_P_in] = w->T_p * y[S_OMEGA_P];
        v[IX_P_out] = d.T_load * d.omega_g;
        v[IX_W_in] = y[S_W_IN];
        v[IX_W_out] = y[S_W_OUT];
        v[IX_E_stored] = 0.5 * (w->I_p * y[S_OMEGA_P] * y[S_OMEGA_P] +
                                w->I_g * d.omega_g * d.omega_g + d.stiff * f * f);
        v[IX_P_excitation] = excitation_power(w, &k, &d, modes[MODE_CONTACT]);
    }
}

/* Absolute tolerances of angle, speed, deflection and its rate (the scaling of
 * TorsionalModel.absolute_tolerances). */
static void absolute_tolerances(const void *work, double rtol, double *atol) {
    /* Deflection scale: the largest of the backlash, the static error and the static
     * deflection under the drive torque (TorsionalModel.absolute_tolerances), so that a tiny
     * or zero backlash does not demand absurd accuracy. */
    const GearWork *w = (const GearWork *)work;
    double scale = fmax(fmax(w->b, fabs(w->e_a)), fabs(w->T_p) / (w->r_p * w->k_av));
    if (!(scale > 0.0)) scale = 1e-6;
    atol[S_THETA_P] = rtol;
    atol[S_OMEGA_P] = rtol * fmax(fabs(w->omega_p0), 1.0) * 1e-3;
    atol[S_Q] = rtol * scale;
    atol[S_Q_DOT] = rtol * scale * w->omega_e;
    atol[S_SPEED_ERROR_INT] = rtol; /* [rad], scaled like the angle */
    {   /* energies [J]: the mesh energy scale k_av scale^2, the energy error that an error
         * of atol in the deflection makes (so that the integrals are as accurate as x) */
        const double energy = w->k_av * scale * scale;
        int i;
        for (i = S_E_DAMPING; i <= S_W_OUT; i++) atol[i] = rtol * energy;
    }
}

static const char *switch_name(int index) {
    static const char *const names[N_SWITCHES] = {"drive_flank", "back_flank", "friction",
                                                  "tooth_next", "tooth_previous"};
    return index >= 0 && index < N_SWITCHES ? names[index] : "?";
}

/* Modes of a restored state: contact and friction in {-1, 0, 1}, the tooth mode canonical and
 * within one tooth of the tooth of the state's mesh phase. */
static int check_modes(const void *work, double t, const double *y, const int *modes,
                       char *msg, size_t n) {
    const GearWork *w = (const GearWork *)work;
    const double phi = mesh_phase(w, t, y);
    double offset;
    if (modes[MODE_CONTACT] < -1 || modes[MODE_CONTACT] > 1 || modes[MODE_FRICTION] < -1 ||
        modes[MODE_FRICTION] > 1) {
        snprintf(msg, n, "contact mode %d and friction mode %d must lie in {-1, 0, 1}",
                 modes[MODE_CONTACT], modes[MODE_FRICTION]);
        return 1;
    }
    if (!isfinite(phi) || modes[MODE_TOOTH] != tooth_mode((double)modes[MODE_TOOTH])) {
        snprintf(msg, n, "tooth mode %d or mesh phase %g invalid", modes[MODE_TOOTH], phi);
        return 1;
    }
    offset = centred_wrap((double)modes[MODE_TOOTH] - centred_wrap(nearest_tooth(phi)));
    if (fabs(offset) > 1.0) {
        snprintf(msg, n, "tooth mode %d is %.0f teeth away from the mesh phase phi = %.17g rad "
                 "(allowed: within one tooth)", modes[MODE_TOOTH], offset, phi);
        return 1;
    }
    return 0;
}

/* One evaluation sums two Fourier series of n_max terms: ~170 ns at n_max = 10, ~1 us at
 * 200 (measured); the weight is in units of the default. */
static long evaluation_weight(const void *work) {
    return 1 + ((const GearWork *)work)->n_max / 30;
}

/* rhs reads theta_p, omega_p, q, q_dot and, under the dynamometer, its integral; the energy
 * integrals (and the integral under torque control, whose rate is then 0) are quadratures. */
static int coupled_states(const void *work) {
    return ((const GearWork *)work)->dynamometer ? S_SPEED_ERROR_INT + 1 : S_SPEED_ERROR_INT;
}

/* The speed bound: a state beyond it has left the model's physical range. */
static int check_bounds(const void *work, double t, const double *y, char *msg, size_t n) {
    const GearWork *w = (const GearWork *)work;
    const double omega_g = gear_speed(w, y);
    (void)t;
    if (!(fabs(y[S_OMEGA_P]) <= w->omega_max)) {
        snprintf(msg, n, "omega_p = %.6g rad/s exceeds the speed bound omega_max = %.6g rad/s",
                 y[S_OMEGA_P], w->omega_max);
        return 1;
    }
    if (!(fabs(omega_g) <= w->omega_max)) {
        snprintf(msg, n, "omega_g = %.6g rad/s exceeds the speed bound omega_max = %.6g rad/s",
                 omega_g, w->omega_max);
        return 1;
    }
    return 0;
}

/* ---- Jacobian --------------------------------------------------------------------------------
 * The exact derivative of rhs and outputs for frozen modes (fmu_model.h), in forward mode: the
 * tangent of every intermediate of kinematics, stiffness and dynamics, in their order. The
 * frozen modes fix the branch of the dead zone (contact), the tooth pair (the arm is linear in
 * phi on it) and the friction law: lambda = +-1 is constant; in the sliding mode lambda =
 * lambda_eq = -a/b, differentiated as a quotient inside (-1, 1) and constant where it is
 * limited to +-1 (or b >= 0). */

/* The stiffness' derivatives the tangent needs beyond stiffness(): d2k/dphi2, dk/dalpha and
 * d(dk/dphi)/dalpha (psi = phi/z - fault_angle; the pulse is summed also for alpha = 0). */
static void stiffness_partials(const GearWork *w, const Kinematics *k, double *curvature,
                               double *d_alpha, double *slope_d_alpha) {
    const double psi = k->phi / w->z - w->fault_angle;
    const double c = k->has_psi ? k->cpsi : cos(psi), s = k->has_psi ? k->spsi : sin(psi);
    double d2sum = 0.0, pulse = 0.0, dpulse = 0.0, d2pulse = 0.0;
    double cn = k->c1, sn = k->s1, tmp;
    int j;
    for (j = 0; j < w->n_max; j++) {
        const double n = (double)(j + 1);
        d2sum -= w->sq[j] * n * n * sn;
        tmp = cn * k->c1 - sn * k->s1;
        sn = sn * k->c1 + cn * k->s1;
        cn = tmp;
    }
    cn = c;
    sn = s;
    for (j = 0; j < w->n_max; j++) {
        const double n = (double)(j + 1);
        pulse += w->pc[j] * cn + w->ps[j] * sn;
        dpulse += n * (w->ps[j] * cn - w->pc[j] * sn);
        d2pulse -= n * n * (w->pc[j] * cn + w->ps[j] * sn);
        tmp = cn * c - sn * s;
        sn = sn * c + cn * s;
        cn = tmp;
    }
    *curvature = w->k_av * (d2sum - w->alpha * d2pulse / (w->z * w->z));
    *d_alpha = -w->k_av * (w->pulse_constant + pulse);
    *slope_d_alpha = -w->k_av * dpulse / w->z;
}

static void directional_derivative(const void *work, double t, const double *y,
                                   const int *modes, const double *dy, const double *dv,
                                   double *ddy, double *dout) {
    const GearWork *w = (const GearWork *)work;
    const int contact = modes[MODE_CONTACT];
    const double d_T_p = dv[IX_T_p], d_T_g = dv[IX_T_g], d_alpha = dv[IX_alpha];
    const double d_mu = dv[IX_mu];
    const double omega_p = y[S_OMEGA_P], d_omega_p = dy[S_OMEGA_P];
    Kinematics k;
    Dynamics d;
    double curvature, stiff_d_alpha, slope_d_alpha, lambda, d_lambda = 0.0;
    kinematics(w, t, y, &k);
    dynamics(w, &k, y, contact, modes[MODE_TOOTH], &d);
    stiffness_partials(w, &k, &curvature, &stiff_d_alpha, &slope_d_alpha);
    lambda = friction_lambda(&d, modes[MODE_FRICTION]);
    {
        /* kinematics: phi from the angle (not from the nominal time) moves with theta_p */
        const double d_phi = w->nominal_time ? 0.0 : w->z * dy[S_THETA_P];
        const double d_phi_dot = w->nominal_time ? 0.0 : w->z * d_omega_p;
        const double d_c1 = -k.s1 * d_phi;
        const double d_x = dy[S_Q] - w->e_a * k.c1 * d_phi;
        const double d_x_dot = dy[S_Q_DOT] - w->e_a * (d_c1 * k.phi_dot + k.c1 * d_phi_dot);
        /* stiffness, dead zone, force */
        const double f = dead_zone(k.x, w->b, contact), d_f = contact != 0 ? d_x : 0.0;
        const double d_stiff = d.stiff_slope * d_phi + stiff_d_alpha * d_alpha;
        const double d_slope = curvature * d_phi + slope_d_alpha * d_alpha;
        const double d_force = w->c_m * d_x_dot + d_stiff * f + d.stiff * d_f;
        /* speeds, load, arms */
        const double d_omega_g = (w->r_p * d_omega_p - dy[S_Q_DOT]) / w->r_g;
        const double d_T_load = d_T_g + (w->dynamometer ? w->K_p * d_omega_g +
                                                          w->K_i * dy[S_SPEED_ERROR_INT]
                                                        : 0.0);
        const double l_p = arm_p(w, k.phi, modes[MODE_TOOTH]), l_g = w->L - l_p;
        const double d_l_p = w->s_max / PI * d_phi, d_l_g = -d_l_p;
        /* the terms lambda enters (dynamics()) */
        const double d_a_p = (d_T_p - w->r_p * d_force) / w->I_p;
        const double d_b_p = -(d_mu * l_p * d.force + w->mu * d_l_p * d.force +
                               w->mu * l_p * d_force) / w->I_p;
        const double d_a_g = (w->r_g * d_force - d_T_load) / w->I_g;
        const double d_b_g = (d_mu * l_g * d.force + w->mu * d_l_g * d.force +
                              w->mu * l_g * d_force) / w->I_g;
        const double d_v_s = d_omega_p * l_p + omega_p * d_l_p - d_omega_g * l_g -
                             d.omega_g * d_l_g;
        const double d_a = d_a_p * l_p + d.a_p * d_l_p - d_a_g * l_g - d.a_g * d_l_g +
                           w->s_max / PI * (d_phi_dot * (omega_p + d.omega_g) +
                                            k.phi_dot * (d_omega_p + d_omega_g)) +
                           d_v_s * w->inv_tau;
        const double d_b = d_b_p * l_p + d.b_p * d_l_p - d_b_g * l_g - d.b_g * d_l_g;
        double d_omega_p_dot, d_omega_g_dot, d_power;
        if (modes[MODE_FRICTION] == FRICTION_SLIDING && d.b < 0.0 && fabs(d.a) < -d.b)
            d_lambda = -(d_a + lambda * d_b) / d.b; /* lambda = -a/b inside its limits */
        d_omega_p_dot = d_a_p + d_lambda * d.b_p + lambda * d_b_p;
        d_omega_g_dot = d_a_g + d_lambda * d.b_g + lambda * d_b_g;
        /* excitation power 0.5 (dk/dphi) phi_dot f^2 - F e_a cos(phi) phi_dot */
        d_power = 0.5 * (d_slope * k.phi_dot * f * f + d.stiff_slope * d_phi_dot * f * f +
                         2.0 * d.stiff_slope * k.phi_dot * f * d_f) -
                  w->e_a * (d_force * k.c1 * k.phi_dot + d.force * d_c1 * k.phi_dot +
                            d.force * k.c1 * d_phi_dot);
        ddy[S_THETA_P] = d_omega_p;
        ddy[S_OMEGA_P] = d_omega_p_dot;
        ddy[S_Q] = dy[S_Q_DOT];
        ddy[S_Q_DOT] = w->r_p * d_omega_p_dot - w->r_g * d_omega_g_dot;
        ddy[S_SPEED_ERROR_INT] = w->dynamometer ? d_omega_g : 0.0;
        ddy[S_E_DAMPING] = 2.0 * w->c_m * k.x_dot * d_x_dot;
        ddy[S_E_FRICTION] = (d_mu * lambda + w->mu * d_lambda) * d.force * d.v_s +
                            w->mu * lambda * (d_force * d.v_s + d.force * d_v_s);
        ddy[S_W_EXCITATION] = d_power;
        ddy[S_W_IN] = d_T_p * omega_p + w->T_p * d_omega_p;
        ddy[S_W_OUT] = d_T_load * d.omega_g + d.T_load * d_omega_g;
        dout[IX_x] = d_x;
        dout[IX_x_dot] = d_x_dot;
        dout[IX_F_mesh] = d_force;
        dout[IX_theta_p] = dy[S_THETA_P];
        dout[IX_omega_p] = d_omega_p;
        dout[IX_theta_g] = (w->r_p * dy[S_THETA_P] - dy[S_Q]) / w->r_g;
        dout[IX_omega_g] = d_omega_g;
        dout[IX_k_mesh] = d_stiff;
        dout[IX_lambda_friction] = d_lambda;
        dout[IX_T_load] = d_T_load;
        dout[IX_E_damping] = dy[S_E_DAMPING];
        dout[IX_E_friction] = dy[S_E_FRICTION];
        dout[IX_W_excitation] = dy[S_W_EXCITATION];
        dout[IX_P_in] = ddy[S_W_IN];
        dout[IX_P_out] = ddy[S_W_OUT];
        dout[IX_W_in] = dy[S_W_IN];
        dout[IX_W_out] = dy[S_W_OUT];
        dout[IX_E_stored] = w->I_p * omega_p * d_omega_p + w->I_g * d.omega_g * d_omega_g +
                            0.5 * d_stiff * f * f + d.stiff * f * d_f;
        dout[IX_P_excitation] = d_power;
    }
}

/* The parameter integrator (0 auto, 1 dopri5, 2 dop853: the codes of fmu_integrator.h). */
static int integrator(const double *v) { return (int)v[IX_integrator]; }

const fmuModel fmu_model = {
    "gearpair",
    N_STATES,
    N_MODES,
    N_SWITCHES,
    sizeof(GearWork),
    IX_rtol,
    check_parameters,
    prepare,
    set_start_time,
    set_inputs,
    initial_state,
    initial_modes,
    rhs,
    switches,
    expected_signs,
    next_modes,
    outputs,
    absolute_tolerances,
    switch_name,
    check_modes,
    check_bounds,
    evaluation_weight,
    coupled_states,
    integrator,
    directional_derivative,
};
