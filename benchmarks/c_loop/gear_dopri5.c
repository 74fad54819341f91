/* A hand-written DOPRI5 loop of the frictionless gear pair (docs/model.md section 4a with
 * mu = 0, the free pair under torques T_p, T_g): the C limit that benchmarks/benchmark_fmu.py
 * holds GearPair.fmu against. Written independently of fmu_src/ (nothing shared), compiled
 * with the FMU's flags into a shared library the benchmark calls once through ctypes.
 *
 * States y = (theta_p, omega_p, q, q_dot), q = r_p theta_p - r_g theta_g; the mesh phase from
 * the pinion angle, phi = z_p theta_p, psi = theta_p - fault_angle:
 *     x = q - e_a sin phi,  x_dot = q_dot - e_a cos phi z_p omega_p,
 *     k = k_av [1 + k11(phi) - alpha (c_0 + pulse(psi))],  F = c_m x_dot + k f(x),
 *     I_p omega_p' = T_p - r_p F,  I_g omega_g' = r_g F - T_g,  q'' = r_p omega_p' - r_g omega_g'.
 * Only the contact is a mode (f(x) = x - b, 0, x + b); its switches x = +-b are located on the
 * dense output (Illinois regula falsi) and the step is cut there, as the FMU does. Without
 * friction nothing else is discontinuous. Step-size control: the FMU's (RMS norm over the
 * states with the model's absolute tolerances, elementary controller, HINIT start). */
#include <float.h>
#include <math.h>
#include <string.h>

#define PI 3.14159265358979323846
#define N 4
#define N_MAX 200

typedef struct {
    double z, r_p, r_g, I_p, I_g, b, e_a, c_m, k_av, alpha, c0, T_p, T_g, omega_p0, omega_e;
    int n_max;
    double sq[N_MAX], pc[N_MAX], ps[N_MAX];
} Gear;

/* Parameters in this order (the benchmark passes them from GearParameters). */
enum {
    P_Z, P_R_P, P_R_G, P_I_P, P_I_G, P_B, P_E_A, P_C_M, P_K_AV, P_K_1, P_K_3, P_N_MAX, P_ALPHA,
    P_C0, P_T_P, P_T_G, P_OMEGA_P0, P_OMEGA_E, N_PARAMETERS
};

static void gear_rhs(const Gear *g, const double *y, int contact, double *dy) {
    const double phi = g->z * y[0], s1 = sin(phi), c1 = cos(phi);
    const double x = y[2] - g->e_a * s1, x_dot = y[3] - g->e_a * c1 * g->z * y[1];
    double k11 = 0.0, pulse = 0.0, cn = c1, sn = s1, tmp, f, force, wp, wg;
    int j;
    for (j = 0; j < g->n_max; j++) { /* sin(n phi) by the angle-addition recurrence */
        k11 += g->sq[j] * sn;
        tmp = cn * c1 - sn * s1;
        sn = sn * c1 + cn * s1;
        cn = tmp;
    }
    if (g->alpha != 0.0) {
        const double c = cos(y[0]), s = sin(y[0]); /* psi = theta_p (fault_angle 0) */
        cn = c;
        sn = s;
        for (j = 0; j < g->n_max; j++) {
            pulse += g->pc[j] * cn + g->ps[j] * sn;
            tmp = cn * c - sn * s;
            sn = sn * c + cn * s;
            cn = tmp;
        }
    }
    f = contact > 0 ? x - g->b : contact < 0 ? x + g->b : 0.0;
    force = g->c_m * x_dot + g->k_av * (1.0 + k11 - g->alpha * (g->c0 + pulse)) * f;
    wp = (g->T_p - g->r_p * force) / g->I_p;
    wg = (g->r_g * force - g->T_g) / g->I_g;
    dy[0] = y[1];
    dy[1] = wp;
    dy[2] = y[3];
    dy[3] = g->r_p * wp - g->r_g * wg;
}

static double gear_x(const Gear *g, const double *y) { return y[2] - g->e_a * sin(g->z * y[0]); }

/* Dormand-Prince 5(4) (Hairer, Norsett, Wanner I, II.5) */
/* (the nodes c_i are not needed: with the phase from the angle the system is autonomous) */
static const double a21 = 1.0 / 5, a31 = 3.0 / 40, a32 = 9.0 / 40, a41 = 44.0 / 45,
                    a42 = -56.0 / 15, a43 = 32.0 / 9, a51 = 19372.0 / 6561,
                    a52 = -25360.0 / 2187, a53 = 64448.0 / 6561, a54 = -212.0 / 729,
                    a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247,
                    a64 = 49.0 / 176, a65 = -5103.0 / 18656, a71 = 35.0 / 384,
                    a73 = 500.0 / 1113, a74 = 125.0 / 192, a75 = -2187.0 / 6784,
                    a76 = 11.0 / 84;
static const double e1 = 71.0 / 57600, e3 = -71.0 / 16695, e4 = 71.0 / 1920,
                    e5 = -17253.0 / 339200, e6 = 22.0 / 525, e7 = -1.0 / 40;
static const double d1 = -12715105075.0 / 11282082432.0, d3 = 87487479700.0 / 32700410799.0,
                    d4 = -10690763975.0 / 1880347072.0, d5 = 701980252875.0 / 199316789632.0,
                    d6 = -1453857185.0 / 822651844.0, d7 = 69997945.0 / 29380423.0;

typedef struct {
    double y[N], k[7][N], y1[N], r[4][N], atol[N], rtol;
    long steps, rejected, rhs, events;
} Solver;

static double norm(const Solver *s, const double *e, const double *a, const double *b) {
    double sum = 0.0;
    int i;
    for (i = 0; i < N; i++) {
        const double r = e[i] / (s->atol[i] + s->rtol * fmax(fabs(a[i]), fabs(b[i])));
        sum += r * r;
    }
    return sqrt(sum / N);
}

static void dense(const Solver *s, double theta, double *out) {
    const double t1 = 1.0 - theta;
    int i;
    for (i = 0; i < N; i++)
        out[i] = s->y[i] + theta * (s->r[0][i] + t1 * (s->r[1][i] + theta * (s->r[2][i] +
                                                                        t1 * s->r[3][i])));
}

/* switch i of the contact mode on the dense output, times its expected sign */
static double switch_at(const Gear *g, const Solver *s, int i, int sign, double theta) {
    double yt[N];
    if (theta >= 1.0) memcpy(yt, s->y1, sizeof(yt));
    else dense(s, theta, yt);
    return sign * (gear_x(g, yt) + (i == 0 ? -g->b : g->b));
}

static double locate(const Gear *g, const Solver *s, int i, int sign, double g1, double tol) {
    double a = 0.0, b = 1.0, fa = sign * (gear_x(g, s->y) + (i == 0 ? -g->b : g->b)), fb = g1;
    int side = 0, it;
    if (!(fa > 0.0)) fa = DBL_MIN;
    for (it = 0; it < 200 && b - a > tol; it++) {
        double c = (it % 4 == 3 || !(fa - fb > 0.0)) ? 0.5 * (a + b) : (fa * b - fb * a) / (fa - fb);
        double fc;
        if (!(c > a && c < b)) c = 0.5 * (a + b);
        fc = switch_at(g, s, i, sign, c);
        if (fc > 0.0) {
            a = c;
            fa = fc;
            if (side == -1) fb *= 0.5;
            side = -1;
        } else {
            b = c;
            fb = fc;
            if (fc == 0.0) break;
            if (side == +1) fa *= 0.5;
            side = +1;
        }
    }
    return b;
}

/* One communication interval [t, t_end]: landing on t_end, contact switches located. */
static int advance(const Gear *g, Solver *s, int *contact, double *t, double t_end, double *h_io) {
    double h = *h_io;
    int rejected_before = 0, i;
    gear_rhs(g, s->y, *contact, s->k[0]);
    s->rhs++;
    while (*t < t_end) {
        double ys[N], err_v[N], err, fac, t_new;
        int last = 0, hit = -1;
        double theta_hit = 2.0, g_end[2];
        const int sign[2] = {*contact > 0 ? 1 : -1, *contact >= 0 ? 1 : -1};
        double step = h;
        if (*t + 1.01 * step >= t_end) {
            step = t_end - *t;
            last = 1;
        }
        if (!(step > 16.0 * DBL_EPSILON * fabs(*t))) return 1;
        t_new = last ? t_end : *t + step;
        for (i = 0; i < N; i++) ys[i] = s->y[i] + step * a21 * s->k[0][i];
        gear_rhs(g, ys, *contact, s->k[1]);
        for (i = 0; i < N; i++) ys[i] = s->y[i] + step * (a31 * s->k[0][i] + a32 * s->k[1][i]);
        gear_rhs(g, ys, *contact, s->k[2]);
        for (i = 0; i < N; i++)
            ys[i] = s->y[i] + step * (a41 * s->k[0][i] + a42 * s->k[1][i] + a43 * s->k[2][i]);
        gear_rhs(g, ys, *contact, s->k[3]);
        for (i = 0; i < N; i++)
            ys[i] = s->y[i] + step * (a51 * s->k[0][i] + a52 * s->k[1][i] + a53 * s->k[2][i] +
                                      a54 * s->k[3][i]);
        gear_rhs(g, ys, *contact, s->k[4]);
        for (i = 0; i < N; i++)
            ys[i] = s->y[i] + step * (a61 * s->k[0][i] + a62 * s->k[1][i] + a63 * s->k[2][i] +
                                      a64 * s->k[3][i] + a65 * s->k[4][i]);
        gear_rhs(g, ys, *contact, s->k[5]);
        for (i = 0; i < N; i++)
            s->y1[i] = s->y[i] + step * (a71 * s->k[0][i] + a73 * s->k[2][i] +
                                         a74 * s->k[3][i] + a75 * s->k[4][i] +
                                         a76 * s->k[5][i]);
        gear_rhs(g, s->y1, *contact, s->k[6]);
        s->rhs += 6;
        for (i = 0; i < N; i++)
            err_v[i] = step * (e1 * s->k[0][i] + e3 * s->k[2][i] + e4 * s->k[3][i] +
                               e5 * s->k[4][i] + e6 * s->k[5][i] + e7 * s->k[6][i]);
        err = norm(s, err_v, s->y, s->y1);
        if (!(err <= 1.0)) {
            fac = isfinite(err) ? fmax(0.2, 0.9 * pow(err, -0.2)) : 0.2;
            h = step * fmin(fac, 1.0);
            s->rejected++;
            rejected_before = 1;
            continue;
        }
        s->steps++;
        fac = err == 0.0 ? 5.0 : fmin(5.0, fmax(0.2, 0.9 * pow(err, -0.2)));
        if (rejected_before) fac = fmin(fac, 1.0);
        rejected_before = 0;
        h = last ? fmax(h, step * fac) : step * fac;
        /* contact switches at the end of the step; located on the dense output if crossed */
        {
            const double x1 = gear_x(g, s->y1);
            g_end[0] = sign[0] * (x1 - g->b);
            g_end[1] = sign[1] * (x1 + g->b);
        }
        for (i = 0; i < 2; i++) {
            if (g_end[i] <= 0.0) {
                double theta, tol = fmax(2.0 * DBL_EPSILON * fmax(fabs(*t), fabs(t_new)) / step,
                                         4.0 * DBL_EPSILON);
                if (hit < 0) {
                    int j;
                    for (j = 0; j < N; j++) {
                        s->r[0][j] = s->y1[j] - s->y[j];
                        s->r[1][j] = step * s->k[0][j] - s->r[0][j];
                        s->r[2][j] = s->r[0][j] - step * s->k[6][j] - s->r[1][j];
                        s->r[3][j] = step * (d1 * s->k[0][j] + d3 * s->k[2][j] + d4 * s->k[3][j] +
                                             d5 * s->k[4][j] + d6 * s->k[5][j] + d7 * s->k[6][j]);
                    }
                }
                theta = locate(g, s, i, sign[i], g_end[i], tol);
                if (hit < 0 || theta < theta_hit) {
                    theta_hit = theta;
                    hit = i;
                }
            }
        }
        if (hit < 0) {
            memcpy(s->y, s->y1, sizeof(s->y));
            memcpy(s->k[0], s->k[6], sizeof(s->k[0]));
            *t = t_new;
        } else {
            const int direction = -sign[hit];
            if (theta_hit >= 1.0) memcpy(s->y, s->y1, sizeof(s->y));
            else dense(s, theta_hit, s->y);
            *t = theta_hit >= 1.0 ? t_new : *t + theta_hit * step;
            if (hit == 0) *contact = direction > 0 ? 1 : 0;
            else *contact = direction > 0 ? 0 : -1;
            s->events++;
            gear_rhs(g, s->y, *contact, s->k[0]);
            s->rhs++;
        }
    }
    *h_io = h;
    return 0;
}

/* HINIT (Hairer, Norsett, Wanner I, II.4) */
static double initial_step(const Gear *g, Solver *s, int contact, double span) {
    double f0[N], f1[N], y1[N], diff[N], d0, d1, d2, h, h1;
    int i;
    gear_rhs(g, s->y, contact, f0);
    d0 = norm(s, s->y, s->y, s->y);
    d1 = norm(s, f0, s->y, s->y);
    h = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h = fmin(h, span);
    for (i = 0; i < N; i++) y1[i] = s->y[i] + h * f0[i];
    gear_rhs(g, y1, contact, f1);
    s->rhs += 2;
    for (i = 0; i < N; i++) diff[i] = f1[i] - f0[i];
    d2 = norm(s, diff, s->y, s->y) / h;
    h1 = fmax(d1, d2) <= 1e-15 ? fmax(1e-6, h * 1e-3) : pow(0.01 / fmax(d1, d2), 0.2);
    return fmin(fmin(100.0 * h, h1), span);
}

/* Runs n_out communication intervals of dt from t = 0, landing on every communication point
 * as a Co-Simulation step does (the step size carries over), and writes x at every point
 * (n_out + 1 values, the start included) into x_out. stats: steps, rejected, rhs, events.
 * Returns 0, or 1 if the step size underflowed or n_max is out of range. */
__attribute__((visibility("default"))) int gear_run(const double *par, double dt, int n_out, double rtol, double *x_out, long *stats) {
    Gear g;
    Solver s;
    double t = 0.0, h, scale;
    int contact, j, k, ok = 0;
    memset(&g, 0, sizeof(g));
    memset(&s, 0, sizeof(s));
    g.z = par[P_Z];
    g.r_p = par[P_R_P];
    g.r_g = par[P_R_G];
    g.I_p = par[P_I_P];
    g.I_g = par[P_I_G];
    g.b = par[P_B];
    g.e_a = par[P_E_A];
    g.c_m = par[P_C_M];
    g.k_av = par[P_K_AV];
    g.n_max = (int)par[P_N_MAX];
    g.alpha = par[P_ALPHA];
    g.c0 = par[P_C0];
    g.T_p = par[P_T_P];
    g.T_g = par[P_T_G];
    g.omega_p0 = par[P_OMEGA_P0];
    g.omega_e = par[P_OMEGA_E];
    if (g.n_max < 1 || g.n_max > N_MAX) return 1;
    for (k = 1; k <= g.n_max; k++) {
        g.sq[k - 1] = (k % 2) ? 2.0 * par[P_K_1] / (PI * k) : 0.0;
        g.pc[k - 1] = par[P_K_3] * sin(2.0 * PI * k / g.z) / (k * PI);
        g.ps[k - 1] = par[P_K_3] * (1.0 - cos(2.0 * PI * k / g.z)) / (k * PI);
    }
    /* initial state: the static deflection of the mean stiffness on the drive flank */
    s.y[0] = 0.0;
    s.y[1] = g.omega_p0;
    s.y[2] = (g.T_p > 0 ? g.b : g.T_p < 0 ? -g.b : 0.0) +
             g.T_p / (g.r_p * g.k_av * (1.0 - g.alpha * g.c0));
    s.y[3] = 0.0;
    {
        const double x = gear_x(&g, s.y);
        const double x_dot = s.y[3] - g.e_a * g.z * s.y[1];
        contact = (x > g.b || (x == g.b && x_dot > 0.0)) ? 1
                  : (x < -g.b || (x == -g.b && x_dot < 0.0)) ? -1 : 0;
    }
    scale = fmax(fmax(g.b, fabs(g.e_a)), fabs(g.T_p) / (g.r_p * g.k_av));
    if (!(scale > 0.0)) scale = 1e-6;
    s.rtol = rtol;
    s.atol[0] = rtol;
    s.atol[1] = rtol * fmax(fabs(g.omega_p0), 1.0) * 1e-3;
    s.atol[2] = rtol * scale;
    s.atol[3] = rtol * scale * g.omega_e;
    x_out[0] = gear_x(&g, s.y);
    h = initial_step(&g, &s, contact, dt);
    for (j = 1; j <= n_out && ok == 0; j++) {
        ok = advance(&g, &s, &contact, &t, j * dt, &h);
        x_out[j] = gear_x(&g, s.y);
    }
    stats[0] = s.steps;
    stats[1] = s.rejected;
    stats[2] = s.rhs;
    stats[3] = s.events;
    return ok;
}
