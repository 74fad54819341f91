/* Strong coupling of Model Exchange FMUs, FMI 2.0 (3.0 through the sk3_* adapters at the end)
 * (`gearfmu system run --mode me`,
 * docs/cosimulation.md, "Strong coupling of Model Exchange FMUs"): the continuous states of
 * every FMU in one ODE, integrated by an embedded Runge-Kutta pair (Dormand-Prince 5(4) with
 * its fourth-order dense output, or Dormand-Prince 8(5,3) with its seventh-order one for tight
 * tolerances: sk_system.method, the table `methods`), the connections solved at every
 * evaluation (in dependency order; a loop through feed-through outputs by Newton's method on
 * its torn inputs), the event indicators of all FMUs watched after every step and their
 * crossings located on the dense output, the FMUs' event iteration at every event.
 *
 * Like step_kernel.c it knows only FMI calls and index tables: strong.py fills sk_system
 * (its ctypes mirror, checked field by field against sk_offsets() at load time) and formats
 * the failure reported in fail_*. Compiled into the step kernel's library by the same cache
 * machinery (kernel/__init__.py). */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"
#include "step_kernel.h" /* gk_lu_factor, gk_lu_solve */

#define SK_EXPORT __attribute__((visibility("default")))

/* What stopped sk_advance (strong.py's FAILURES, in this order). */
enum sk_failure {
    SK_OK = 0,
    SK_CALL = 1,          /* an FMI call returned > fmi2Warning: fail_fmu, fail_call, fail_status */
    SK_STEP_SIZE = 2,     /* the step fell below h_min (fail_value: the step) */
    SK_MAX_STEPS = 3,     /* max_steps integrator steps taken */
    SK_LOOP = 4,          /* Newton on an algebraic loop did not converge (fail_value: residual) */
    SK_EVENTS = 5,        /* the event iteration did not settle (fail_fmu) */
    SK_TERMINATE = 6,     /* an FMU asked to terminate (fail_fmu) */
    SK_NOT_FINITE = 7,    /* a state or derivative not finite (fail_index: global state) */
    SK_RANGE = 8          /* an Integer/Boolean connection's value outside its target's range
                           * (fail_index: the connection, fail_value: the value) */
};

/* Which FMI call failed (fail_call; strong.py's CALLS, in this order). */
enum sk_call {
    SK_SET_TIME, SK_SET_STATES, SK_GET_STATES, SK_GET_DERIVATIVES, SK_GET_INDICATORS,
    SK_SET_REAL, SK_GET_REAL, SK_GET_INTEGER, SK_GET_BOOLEAN, SK_ENTER_EVENT,
    SK_NEW_DISCRETE, SK_ENTER_CONTINUOUS, SK_COMPLETED_STEP, SK_SET_INTEGER, SK_SET_BOOLEAN
};

typedef struct {
    /* ---- the FMUs (function tables of n_fmus entries) ---- */
    int n_fmus;
    fmi2Component *components;
    fmi2SetTimeTYPE **set_time;
    fmi2SetContinuousStatesTYPE **set_states;
    fmi2GetContinuousStatesTYPE **get_states;
    fmi2GetDerivativesTYPE **get_derivatives;
    fmi2GetEventIndicatorsTYPE **get_indicators;
    fmi2SetRealTYPE **set_real;
    fmi2GetRealTYPE **get_real;
    fmi2GetIntegerTYPE **get_integer;
    fmi2GetBooleanTYPE **get_boolean;
    fmi2EnterEventModeTYPE **enter_event;
    fmi2NewDiscreteStatesTYPE **new_discrete;
    fmi2EnterContinuousTimeModeTYPE **enter_continuous;
    fmi2CompletedIntegratorStepTYPE **completed_step;
    fmi2SetIntegerTYPE **set_integer;
    fmi2SetBooleanTYPE **set_boolean;
    int *x_start; /* n_fmus + 1: FMU f's states are x[x_start[f] .. x_start[f+1]) */
    int *z_start; /* n_fmus + 1: its event indicators */
    int n_x, n_z;
    /* ---- connections ---- */
    int *order; /* the FMUs in dependency order (a feed-through source before its targets) */
    /* connected outputs, FMU after FMU: [out_start, out_split) do not depend on inputs (read
     * once the states are set), [out_split, out_start[f+1]) are feed-through (read after the
     * FMU's inputs are set) */
    int *out_start, *out_split;
    fmi2ValueReference *out_vr;
    double *out_values;
    /* inputs, FMU after FMU: each from flat output in_source[k], factor * value + offset */
    int *in_start;
    fmi2ValueReference *in_vr;
    int *in_source;
    double *in_factor, *in_offset, *in_values;
    /* algebraic loops: input in_torn[k] >= 0 takes tear[in_torn[k]] instead of its source */
    int n_tear;
    int *in_torn, *tear_output;
    double *tear, *tear_residual, *tear_jacobian, *tear_work;
    int *tear_pivots;
    int max_newton;
    double newton_tol;
    /* ---- recording: per FMU its Real, then Integer outputs; then every Boolean output ---- */
    int *rec_real_start, *rec_int_start, *rec_bool_start;
    fmi2ValueReference *rec_real_vr, *rec_int_vr, *rec_bool_vr;
    int *rec_buffer;
    int row_length;
    /* ---- integrator ---- */
    double rtol;
    double *atol; /* n_x */
    double h_max, h_min, h, event_tol;
    double t, t_start, interval;
    long long next_row; /* the next row is at t_start + next_row * interval */
    long long max_steps;
    double *x, *x_new, *x_probe, *stage, *k; /* k: 7 (dopri5) or 16 (dop853) * n_x */
    double *z, *z_new, *z_probe, *z_low, *z_mid; /* n_z */
    double *out_before; /* as many as the connected outputs */
    int method;      /* SK_DOPRI5 or SK_DOP853 (the table `methods`) */
    int dense_ready; /* dop853: the dense output of the last step computed (3 more stages) */
    double *dense;   /* dop853: its 7 coefficient vectors (7 * n_x) */
    double cut;      /* dop853: > 0 when the step is rejected for a crossing seen only at a
                      * stage, the factor of the next try (0: none) */
    int restart;
    double next_time_event; /* INFINITY: none */
    /* ---- statistics ---- */
    long long n_rhs, n_steps, n_rejected, n_state_events, n_time_events, n_step_events,
        n_external_events, n_passes, n_newton;
    /* ---- event log: every crossing indicator of every state event ---- */
    long long log_capacity, n_log;
    double *log_time;
    int *log_fmu, *log_indicator;
    /* ---- scheduled inputs (set-point steps and ramps): value v0 + slope (t - t0), set at
     * every evaluation; strong.py changes the segments at their ends ---- */
    int n_sched;
    int *sched_fmu;
    fmi2ValueReference *sched_vr;
    double *sched_t0, *sched_v0, *sched_slope;
    /* ---- Integer (and Enumeration) and Boolean connections: discrete variables, which FMI
     * lets change only at events and be set only in event mode, so they are passed in every
     * round of the event iteration. Connection k: the source's value v, mapped through
     * disc_map_from/to[disc_map_start[k] .. disc_map_start[k + 1]) (a value not listed
     * passes), into the target when it differs from disc_value[k] (what the target holds);
     * outside [disc_min[k], disc_max[k]] it is refused (SK_RANGE) ---- */
    int n_disc;
    int *disc_source_fmu, *disc_target_fmu, *disc_boolean;
    fmi2ValueReference *disc_source_vr, *disc_target_vr;
    int *disc_map_start, *disc_map_from, *disc_map_to, *disc_min, *disc_max, *disc_value;
    /* ---- failure ---- */
    int fail_code, fail_fmu, fail_call, fail_status, fail_index;
    double fail_time, fail_value;
} sk_system;

static int fail(sk_system *s, int code, int fmu, int call, int status) {
    s->fail_code = code;
    s->fail_fmu = fmu;
    s->fail_call = call;
    s->fail_status = status;
    s->fail_time = s->t;
    return code;
}

#define CALL(s, f, which, expr)                                                     \
    do {                                                                            \
        fmi2Status status_ = (expr);                                                \
        if (status_ > fmi2Warning) return fail((s), SK_CALL, (f), (which), status_); \
    } while (0)

static int n_states(const sk_system *s, int f) { return s->x_start[f + 1] - s->x_start[f]; }

/* Set FMU f's inputs from the flat outputs (or the loop's tear values). */
static int set_inputs(sk_system *s, int f) {
    int first = s->in_start[f], count = s->in_start[f + 1] - first;
    if (count == 0) return SK_OK;
    for (int k = first; k < first + count; k++) {
        int torn = s->n_tear ? s->in_torn[k] : -1;
        double value = torn >= 0 ? s->tear[torn] : s->out_values[s->in_source[k]];
        s->in_values[k] = s->in_factor[k] * value + s->in_offset[k];
    }
    CALL(s, f, SK_SET_REAL,
         s->set_real[f](s->components[f], s->in_vr + first, (size_t)count, s->in_values + first));
    return SK_OK;
}

static int read_outputs(sk_system *s, int f, int from, int to) {
    if (to > from)
        CALL(s, f, SK_GET_REAL,
             s->get_real[f](s->components[f], s->out_vr + from, (size_t)(to - from),
                            s->out_values + from));
    return SK_OK;
}

/* Every Integer and Boolean connection passed (event mode); *changed: how many targets took
 * a new value (then their discrete states need another update). */
static int pass_discrete(sk_system *s, int *changed) {
    *changed = 0;
    for (int k = 0; k < s->n_disc; k++) {
        int f = s->disc_source_fmu[k], g = s->disc_target_fmu[k];
        fmi2Integer value = 0;
        if (s->disc_boolean[k]) {
            fmi2Boolean b = fmi2False;
            CALL(s, f, SK_GET_BOOLEAN,
                 s->get_boolean[f](s->components[f], s->disc_source_vr + k, 1, &b));
            value = b != fmi2False;
        } else {
            CALL(s, f, SK_GET_INTEGER,
                 s->get_integer[f](s->components[f], s->disc_source_vr + k, 1, &value));
        }
        for (int m = s->disc_map_start[k]; m < s->disc_map_start[k + 1]; m++)
            if (s->disc_map_from[m] == value) {
                value = s->disc_map_to[m];
                break;
            }
        if (value == s->disc_value[k]) continue;
        if (value < s->disc_min[k] || value > s->disc_max[k]) {
            s->fail_index = k;
            s->fail_value = value;
            return fail(s, SK_RANGE, -1, 0, 0);
        }
        if (s->disc_boolean[k]) {
            fmi2Boolean b = value ? fmi2True : fmi2False;
            CALL(s, g, SK_SET_BOOLEAN,
                 s->set_boolean[g](s->components[g], s->disc_target_vr + k, 1, &b));
        } else {
            CALL(s, g, SK_SET_INTEGER,
                 s->set_integer[g](s->components[g], s->disc_target_vr + k, 1, &value));
        }
        s->disc_value[k] = value;
        ++*changed;
    }
    return SK_OK;
}

/* One pass in dependency order: every FMU's inputs set, its feed-through outputs read. */
static int pass(sk_system *s) {
    int code;
    s->n_passes++;
    for (int i = 0; i < s->n_fmus; i++) {
        int f = s->order[i];
        if ((code = set_inputs(s, f))) return code;
        if ((code = read_outputs(s, f, s->out_split[f], s->out_start[f + 1]))) return code;
    }
    return SK_OK;
}

/* residual r = G(tear) - tear of one pass; its max-norm relative to the values' size */
static int loop_residual(sk_system *s, double *r, double *norm) {
    int code = pass(s);
    if (code) return code;
    *norm = 0.0;
    for (int j = 0; j < s->n_tear; j++) {
        r[j] = s->out_values[s->tear_output[j]] - s->tear[j];
        double scaled = fabs(r[j]) / (1.0 + fabs(s->tear[j]));
        if (scaled > *norm) *norm = scaled;
    }
    return SK_OK;
}

/* The connections: one pass, or Newton's method on the torn inputs of a loop through
 * feed-through outputs (the Jacobian by forward differences, one pass per tear value). */
static int solve_connections(sk_system *s) {
    if (s->n_tear == 0) return pass(s);
    int n = s->n_tear, code;
    double norm;
    for (int j = 0; j < n; j++) s->tear[j] = s->out_values[s->tear_output[j]]; /* last values */
    for (int it = 0; it < s->max_newton; it++) {
        if ((code = loop_residual(s, s->tear_residual, &norm))) return code;
        if (norm <= s->newton_tol) return SK_OK;
        s->n_newton++;
        for (int j = 0; j < n; j++) {
            double keep = s->tear[j], delta = 1e-7 * (1.0 + fabs(keep)), col_norm;
            s->tear[j] = keep + delta;
            if ((code = loop_residual(s, s->tear_work, &col_norm))) return code;
            s->tear[j] = keep;
            for (int i = 0; i < n; i++)
                s->tear_jacobian[i * n + j] = (s->tear_work[i] - s->tear_residual[i]) / delta;
        }
        if (!gk_lu_factor(s->tear_jacobian, s->tear_pivots, n)) break;
        for (int i = 0; i < n; i++) s->tear_residual[i] = -s->tear_residual[i];
        gk_lu_solve(s->tear_jacobian, s->tear_pivots, n, s->tear_residual);
        for (int j = 0; j < n; j++) s->tear[j] += s->tear_residual[j];
    }
    if ((code = loop_residual(s, s->tear_residual, &norm))) return code;
    if (norm <= s->newton_tol) return SK_OK;
    s->fail_value = norm;
    return fail(s, SK_LOOP, -1, 0, 0);
}

/* Time and states of every FMU set, the connections solved; then (when not NULL) the
 * derivatives and the event indicators read. */
static int evaluate(sk_system *s, double t, const double *x, double *dx, double *z) {
    int code;
    for (int f = 0; f < s->n_fmus; f++) {
        int n = n_states(s, f);
        CALL(s, f, SK_SET_TIME, s->set_time[f](s->components[f], t));
        if (n) CALL(s, f, SK_SET_STATES,
                    s->set_states[f](s->components[f], x + s->x_start[f], (size_t)n));
        if ((code = read_outputs(s, f, s->out_start[f], s->out_split[f]))) return code;
    }
    for (int j = 0; j < s->n_sched; j++) {
        int f = s->sched_fmu[j];
        double value = s->sched_v0[j] + s->sched_slope[j] * (t - s->sched_t0[j]);
        CALL(s, f, SK_SET_REAL, s->set_real[f](s->components[f], s->sched_vr + j, 1, &value));
    }
    if ((code = solve_connections(s))) return code;
    if (dx) {
        s->n_rhs++;
        for (int f = 0; f < s->n_fmus; f++) {
            int n = n_states(s, f);
            if (n) CALL(s, f, SK_GET_DERIVATIVES,
                        s->get_derivatives[f](s->components[f], dx + s->x_start[f], (size_t)n));
        }
        for (int i = 0; i < s->n_x; i++)
            if (!isfinite(dx[i])) {
                s->fail_index = i;
                s->fail_value = dx[i];
                return fail(s, SK_NOT_FINITE, -1, 0, 0);
            }
    }
    if (z)
        for (int f = 0; f < s->n_fmus; f++) {
            int n = s->z_start[f + 1] - s->z_start[f];
            if (n) CALL(s, f, SK_GET_INDICATORS,
                        s->get_indicators[f](s->components[f], z + s->z_start[f], (size_t)n));
        }
    return SK_OK;
}

/* The event iteration of every FMU at the current time and states (set by the caller):
 * enter event mode (unless `entered`: after initialisation the FMUs are in it already),
 * update the discrete states of every FMU, pass the Integer and Boolean connections and
 * solve the Real ones again, until no FMU needs another update, no discrete input changed
 * and no connected output changed; continuous-time mode again, the states read back where
 * an FMU changed them, the next time event. */
static int event_iteration(sk_system *s, int entered) {
    int code;
    fmi2EventInfo info;
    if (!entered)
        for (int f = 0; f < s->n_fmus; f++)
            CALL(s, f, SK_ENTER_EVENT, s->enter_event[f](s->components[f]));
    int n_out = s->out_start[s->n_fmus];
    double next = INFINITY;
    int settled = 0;
    for (int round = 0; round < 32 && !settled; round++) {
        if ((code = solve_connections(s))) return code;
        int needed = 0;
        next = INFINITY;
        for (int f = 0; f < s->n_fmus; f++) {
            int updates = 0;
            do {
                memset(&info, 0, sizeof info);
                CALL(s, f, SK_NEW_DISCRETE, s->new_discrete[f](s->components[f], &info));
                if (info.terminateSimulation) return fail(s, SK_TERMINATE, f, 0, 0);
                if (info.valuesOfContinuousStatesChanged && n_states(s, f))
                    CALL(s, f, SK_GET_STATES,
                         s->get_states[f](s->components[f], s->x + s->x_start[f],
                                          (size_t)n_states(s, f)));
                if (info.nextEventTimeDefined && info.nextEventTime < next)
                    next = info.nextEventTime;
                if (++updates > 100) return fail(s, SK_EVENTS, f, 0, 0);
            } while (info.newDiscreteStatesNeeded);
            needed |= updates > 1;
        }
        int changed; /* a discrete input changed: its FMU updates again in the next round */
        if ((code = pass_discrete(s, &changed))) return code;
        needed |= changed > 0;
        /* the discrete update may change outputs another FMU reads: settled when one more
         * solution of the connections changes none of them */
        double *before = s->out_before;
        memcpy(before, s->out_values, sizeof(double) * (size_t)n_out);
        for (int f = 0; f < s->n_fmus; f++)
            if ((code = read_outputs(s, f, s->out_start[f], s->out_split[f]))) return code;
        if ((code = solve_connections(s))) return code;
        settled = !needed;
        for (int j = 0; j < n_out && settled; j++) /* (a loop's Newton: to its tolerance) */
            settled = fabs(s->out_values[j] - before[j]) <=
                      s->newton_tol * (fabs(before[j]) + fabs(s->out_values[j]));
    }
    if (!settled) return fail(s, SK_EVENTS, -1, 0, 0);
    for (int f = 0; f < s->n_fmus; f++)
        CALL(s, f, SK_ENTER_CONTINUOUS, s->enter_continuous[f](s->components[f]));
    s->next_time_event = next;
    s->restart = 1;
    return SK_OK;
}

/* ---- Dormand-Prince 5(4) (Hairer, Norsett & Wanner, Solving ODEs I, 2nd ed., Sec. II.5) ---- */
static const double C2 = 1.0 / 5, C3 = 3.0 / 10, C4 = 4.0 / 5, C5 = 8.0 / 9;
static const double A21 = 1.0 / 5;
static const double A31 = 3.0 / 40, A32 = 9.0 / 40;
static const double A41 = 44.0 / 45, A42 = -56.0 / 15, A43 = 32.0 / 9;
static const double A51 = 19372.0 / 6561, A52 = -25360.0 / 2187, A53 = 64448.0 / 6561,
                    A54 = -212.0 / 729;
static const double A61 = 9017.0 / 3168, A62 = -355.0 / 33, A63 = 46732.0 / 5247,
                    A64 = 49.0 / 176, A65 = -5103.0 / 18656;
static const double B1 = 35.0 / 384, B3 = 500.0 / 1113, B4 = 125.0 / 192, B5 = -2187.0 / 6784,
                    B6 = 11.0 / 84;
/* the fifth-order weights minus the embedded fourth-order ones */
static const double E1 = 71.0 / 57600, E3 = -71.0 / 16695, E4 = 71.0 / 1920,
                    E5 = -17253.0 / 339200, E6 = 22.0 / 525, E7 = -1.0 / 40;
/* the continuous extension of order 4 (Hairer, Norsett & Wanner, Solving ODE I, II.6) */
static const double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0,
                    D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0,
                    D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;

#define K(i) (s->k + (size_t)(i) * (size_t)s->n_x)

/* x_probe = x(t + theta h) on the accepted step from x to x_new (k1..k7 of that step) */
static int dopri5_interpolate(sk_system *s, double h, double theta) {
    double u = 1.0 - theta;
    for (int i = 0; i < s->n_x; i++) {
        double y0 = s->x[i], dy = s->x_new[i] - y0;
        double b = h * K(0)[i] - dy;
        double r4 = dy - h * K(6)[i] - b;
        double r5 = h * (D1 * K(0)[i] + D3 * K(2)[i] + D4 * K(3)[i] + D5 * K(4)[i] +
                         D6 * K(5)[i] + D7 * K(6)[i]);
        s->x_probe[i] = y0 + theta * (dy + u * (b + theta * (r4 + u * r5)));
    }
    return SK_OK;
}

/* One Dormand-Prince step of h from (t, x) with K(0) = f(t, x): x_new, K(6) = f(t+h, x_new),
 * z_new = the indicators there; the error norm in *err. */
static int dopri5_step(sk_system *s, double h, double *err) {
    int n = s->n_x, code;
    double t = s->t, *y = s->x, *w = s->stage;
    for (int i = 0; i < n; i++) w[i] = y[i] + h * A21 * K(0)[i];
    if ((code = evaluate(s, t + C2 * h, w, K(1), NULL))) return code;
    for (int i = 0; i < n; i++) w[i] = y[i] + h * (A31 * K(0)[i] + A32 * K(1)[i]);
    if ((code = evaluate(s, t + C3 * h, w, K(2), NULL))) return code;
    for (int i = 0; i < n; i++)
        w[i] = y[i] + h * (A41 * K(0)[i] + A42 * K(1)[i] + A43 * K(2)[i]);
    if ((code = evaluate(s, t + C4 * h, w, K(3), NULL))) return code;
    for (int i = 0; i < n; i++)
        w[i] = y[i] + h * (A51 * K(0)[i] + A52 * K(1)[i] + A53 * K(2)[i] + A54 * K(3)[i]);
    if ((code = evaluate(s, t + C5 * h, w, K(4), NULL))) return code;
    for (int i = 0; i < n; i++)
        w[i] = y[i] + h * (A61 * K(0)[i] + A62 * K(1)[i] + A63 * K(2)[i] + A64 * K(3)[i] +
                           A65 * K(4)[i]);
    if ((code = evaluate(s, t + h, w, K(5), NULL))) return code;
    for (int i = 0; i < n; i++)
        s->x_new[i] = y[i] + h * (B1 * K(0)[i] + B3 * K(2)[i] + B4 * K(3)[i] + B5 * K(4)[i] +
                                  B6 * K(5)[i]);
    if ((code = evaluate(s, t + h, s->x_new, K(6), s->z_new))) return code;
    double sum = 0.0;
    for (int i = 0; i < n; i++) {
        double e = h * (E1 * K(0)[i] + E3 * K(2)[i] + E4 * K(3)[i] + E5 * K(4)[i] +
                        E6 * K(5)[i] + E7 * K(6)[i]);
        double scale = s->atol[i] + s->rtol * fmax(fabs(y[i]), fabs(s->x_new[i]));
        sum += (e / scale) * (e / scale);
    }
    *err = n ? sqrt(sum / n) : 0.0;
    return SK_OK;
}

/* An indicator crosses between a and b: FMI's event is a change from > 0 to <= 0 or back. */
static int crossed(double a, double b) { return (a > 0.0) != (b > 0.0); }

/* ---- Dormand-Prince 8(5,3) (Hairer, Norsett & Wanner, Solving ODEs I, 2nd ed., Sec. II.10,
 * and their code DOP853): twelve stages of order 8, an error estimate combining the embedded
 * fifth- and third-order solutions, a dense output of order 7 from three more stages, computed
 * only when the step is interpolated (a crossing located in it, an output row inside it). The
 * stages K(0) .. K(11), K(12) = f(t+h, x_new), the dense output's stages K(13) .. K(15). ---- */
#include "rk_dop853.h" /* the table, shared with the FMUs' integrator (fmu_src/framework) */

/* w = x + h * sum_j a_ij K(j) for stage i, then K(i) = f(t + c_i h, w) */
static int dop853_stage(sk_system *s, double h, int i, double *z) {
    const double *a = DOP853_A[i];
    double *w = s->stage;
    for (int r = 0; r < s->n_x; r++) {
        double sum = 0.0;
        for (int j = 0; j < i; j++)
            if (a[j] != 0.0) sum += a[j] * K(j)[r];
        w[r] = s->x[r] + h * sum;
    }
    return evaluate(s, s->t + DOP853_C[i] * h, w, K(i), z);
}

/* One DOP853 step of h from (t, x) with K(0) = f(t, x): x_new, K(12) = f(t+h, x_new), z_new;
 * the error norm in *err: Hairer's err5^2 / sqrt(err5^2 + 0.01 err3^2), which is of order 8
 * in h (the fifth-order estimate, damped where the third-order one is large). */
static int dop853_step(sk_system *s, double h, double *err) {
    int n = s->n_x, code;
    s->dense_ready = 0;
    s->cut = 0.0;
    /* the indicators at every stage too (one fmi2GetEventIndicators per FMU, no right-hand
     * side more): an indicator that crosses and recrosses within a long step is not seen at
     * its ends; z_mid[i]: the earliest c of a stage where indicator i had crossed */
    double *first = s->z_mid;
    for (int i = 0; i < s->n_z; i++) first[i] = 2.0;
    for (int i = 1; i < 12; i++) {
        if ((code = dop853_stage(s, h, i, s->z_probe))) return code;
        for (int j = 0; j < s->n_z; j++)
            if (crossed(s->z[j], s->z_probe[j]) && DOP853_C[i] < first[j])
                first[j] = DOP853_C[i];
    }
    /* the solution: the stage of row 12 (c = 1), its value x_new */
    const double *b = DOP853_A[12];
    for (int r = 0; r < n; r++) {
        double sum = 0.0;
        for (int j = 0; j < 12; j++)
            if (b[j] != 0.0) sum += b[j] * K(j)[r];
        s->x_new[r] = s->x[r] + h * sum;
    }
    if ((code = evaluate(s, s->t + h, s->x_new, K(12), s->z_new))) return code;
    /* a crossing at a stage but not at the end (there, it recrossed): the step retried to end
     * near that stage, where the crossing is seen and located (unless the step is already
     * within 1e3 event tolerances: then it is taken as the ends say) */
    for (int j = 0; j < s->n_z; j++)
        if (first[j] < 1.0 && !crossed(s->z[j], s->z_new[j]) && h > 1e3 * s->event_tol) {
            double c = fmax(first[j], 0.05);
            if (s->cut == 0.0 || c < s->cut) s->cut = c;
        }
    double err5 = 0.0, err3 = 0.0;
    for (int r = 0; r < n; r++) {
        double e5 = 0.0, e3 = 0.0;
        for (int j = 0; j < 12; j++) {
            e5 += DOP853_E5[j] * K(j)[r];
            e3 += b[j] * K(j)[r];
        }
        e3 -= DOP853_BHH[0] * K(0)[r] + DOP853_BHH[1] * K(8)[r] + DOP853_BHH[2] * K(11)[r];
        double scale = s->atol[r] + s->rtol * fmax(fabs(s->x[r]), fabs(s->x_new[r]));
        err5 += (e5 / scale) * (e5 / scale);
        err3 += (e3 / scale) * (e3 / scale);
    }
    double denominator = err5 + 0.01 * err3;
    if (!(denominator > 0.0)) denominator = 1.0;
    *err = n ? fabs(h) * err5 / sqrt(n * denominator) : 0.0;
    return SK_OK;
}

/* x_probe = x(t + theta h) on the accepted step by the seventh-order dense output (its three
 * stages evaluated on the first call for the step); at the step's end x_new itself. */
static int dop853_interpolate(sk_system *s, double h, double theta) {
    int n = s->n_x, code;
    if (theta >= 1.0 - 1e-12) { /* the end (within round-off of a row time): no extra stages */
        memcpy(s->x_probe, s->x_new, sizeof(double) * (size_t)n);
        return SK_OK;
    }
    double *d = s->dense; /* d[q * n + r]: coefficient q + 2 of Hairer's contd8 */
    if (!s->dense_ready) {
        for (int i = 13; i < DOP853_STAGES; i++)
            if ((code = dop853_stage(s, h, i, NULL))) return code;
        for (int r = 0; r < n; r++) {
            double dy = s->x_new[r] - s->x[r], bspl = h * K(0)[r] - dy;
            d[r] = dy;
            d[n + r] = bspl;
            d[2 * n + r] = dy - h * K(12)[r] - bspl;
            for (int q = 0; q < 4; q++) {
                double sum = 0.0;
                for (int j = 0; j < DOP853_STAGES; j++)
                    if (DOP853_D[q][j] != 0.0) sum += DOP853_D[q][j] * K(j)[r];
                d[(3 + q) * n + r] = h * sum;
            }
        }
        s->dense_ready = 1;
    }
    double u = 1.0 - theta;
    for (int r = 0; r < n; r++) {
        double inner = d[3 * n + r] + theta * (d[4 * n + r] + u * (d[5 * n + r] + theta *
                                                                   d[6 * n + r]));
        s->x_probe[r] = s->x[r] + theta * (d[r] + u * (d[n + r] + theta * (d[2 * n + r] +
                                                                          u * inner)));
    }
    return SK_OK;
}

/* The integrators: a step, its dense output, where it keeps f(t+h, x_new), and its step-size
 * control h_new = h * clamp(0.9 err^exponent, fac_min, fac_max) (Hairer's: 1/5 and [0.2, 5]
 * for dopri5 as before, 1/8 and [1/3, 6] for DOP853). */
enum sk_method_id { SK_DOPRI5 = 0, SK_DOP853 = 1 };
typedef struct {
    int (*step)(sk_system *s, double h, double *err);
    int (*interpolate)(sk_system *s, double h, double theta);
    int last;
    double exponent, fac_min, fac_max;
} sk_method;
static const sk_method methods[] = {
    {dopri5_step, dopri5_interpolate, 6, -0.2, 0.2, 5.0},
    {dop853_step, dop853_interpolate, 12, -0.125, 1.0 / 3.0, 6.0}};

static int interpolate(sk_system *s, double h, double theta) {
    return methods[s->method].interpolate(s, h, theta);
}


/* Record one row at time t_row of the states in x_probe: the connections solved there and
 * every recorded output read. */
static int record(sk_system *s, double t_row, double *row) {
    int code = evaluate(s, t_row, s->x_probe, NULL, NULL);
    if (code) return code;
    int at = 0;
    row[at++] = t_row;
    for (int f = 0; f < s->n_fmus; f++) {
        int first = s->rec_real_start[f], n = s->rec_real_start[f + 1] - first;
        if (n) CALL(s, f, SK_GET_REAL,
                    s->get_real[f](s->components[f], s->rec_real_vr + first, (size_t)n, row + at));
        at += n;
        first = s->rec_int_start[f];
        n = s->rec_int_start[f + 1] - first;
        if (n) {
            CALL(s, f, SK_GET_INTEGER,
                 s->get_integer[f](s->components[f], s->rec_int_vr + first, (size_t)n,
                                   s->rec_buffer));
            for (int j = 0; j < n; j++) row[at++] = (double)s->rec_buffer[j];
        }
    }
    for (int f = 0; f < s->n_fmus; f++) {
        int first = s->rec_bool_start[f], n = s->rec_bool_start[f + 1] - first;
        if (n) {
            CALL(s, f, SK_GET_BOOLEAN,
                 s->get_boolean[f](s->components[f], s->rec_bool_vr + first, (size_t)n,
                                   s->rec_buffer));
            for (int j = 0; j < n; j++) row[at++] = s->rec_buffer[j] ? 1.0 : 0.0;
        }
    }
    return SK_OK;
}

static double row_time(const sk_system *s, long long k) {
    return s->t_start + (double)k * s->interval;
}

/* Rows of the output grid in (t, t_end] of the accepted step (h <= interval: at most two;
 * sk_advance leaves room for them). */
static int record_rows(sk_system *s, double h, double t_end, double *rows, long long max_rows,
                       long long *written) {
    int code;
    while (*written < max_rows) {
        double tr = row_time(s, s->next_row);
        /* a row within round-off after the step's end is taken from this step */
        if (tr > t_end + 1e-12 * fmax(1.0, fabs(t_end))) break;
        if ((code = interpolate(s, h, (tr - s->t) / h))) return code;
        if ((code = record(s, tr, rows + (size_t)(*written) * (size_t)s->row_length)))
            return code;
        (*written)++;
        s->next_row++;
    }
    return SK_OK;
}

static int completed_step(sk_system *s, int *enter) {
    fmi2Boolean event, terminate;
    *enter = 0;
    for (int f = 0; f < s->n_fmus; f++) {
        event = fmi2False;
        terminate = fmi2False;
        CALL(s, f, SK_COMPLETED_STEP,
             s->completed_step[f](s->components[f], fmi2True, &event, &terminate));
        if (terminate) return fail(s, SK_TERMINATE, f, 0, 0);
        if (event) *enter = 1;
    }
    return SK_OK;
}

static void log_crossings(sk_system *s, double t, const double *before, const double *after) {
    for (int f = 0; f < s->n_fmus; f++)
        for (int i = s->z_start[f]; i < s->z_start[f + 1]; i++)
            if (crossed(before[i], after[i]) && s->n_log < s->log_capacity) {
                s->log_time[s->n_log] = t;
                s->log_fmu[s->n_log] = f;
                s->log_indicator[s->n_log] = i - s->z_start[f];
                s->n_log++;
            }
}

static int any_crossed(const sk_system *s, const double *a, const double *b) {
    for (int i = 0; i < s->n_z; i++)
        if (crossed(a[i], b[i])) return 1;
    return 0;
}

/* The first crossing in (t, t+h] on the dense output, bracketed to event_tol by the Illinois
 * variant of regula falsi on the earliest crossing indicator; returns theta of the bracket's
 * right end (where the crossing has happened) with x_probe and z_probe there. */
static int locate(sk_system *s, double h, double *theta_event) {
    int code, n_z = s->n_z, side = 0;
    double lo = 0.0, hi = 1.0;
    double *z_lo = s->z_low, *z_hi = s->z_probe;
    memcpy(z_lo, s->z, sizeof(double) * (size_t)n_z);
    memcpy(z_hi, s->z_new, sizeof(double) * (size_t)n_z); /* the values at hi */
    double weight_lo = 1.0, weight_hi = 1.0, *zm = s->z_mid;
    for (int it = 0; it < 200 && (hi - lo) * h > s->event_tol; it++) {
        /* the earliest secant estimate among the crossing indicators */
        double theta = hi;
        for (int i = 0; i < n_z; i++)
            if (crossed(z_lo[i], z_hi[i])) {
                double a = weight_lo * z_lo[i], b = weight_hi * z_hi[i];
                double th = lo + (hi - lo) * a / (a - b);
                if (th < theta) theta = th;
            }
        double margin = 0.01 * (hi - lo);
        if (theta <= lo + margin) theta = lo + margin;
        if (theta >= hi - margin) theta = hi - margin;
        if ((code = interpolate(s, h, theta))) return code;
        if ((code = evaluate(s, s->t + theta * h, s->x_probe, NULL, zm))) return code;
        if (any_crossed(s, z_lo, zm)) {
            hi = theta;
            memcpy(z_hi, zm, sizeof(double) * (size_t)n_z);
            if (side == 1) weight_lo *= 0.5; /* the Illinois step: the stale end halved */
            side = 1;
            weight_hi = 1.0;
        } else {
            lo = theta;
            memcpy(z_lo, zm, sizeof(double) * (size_t)n_z);
            if (side == -1) weight_hi *= 0.5;
            side = -1;
            weight_lo = 1.0;
        }
    }
    *theta_event = hi;
    return interpolate(s, h, hi);
}

/* Integrate to t_stop (exactly) or until max_rows rows are written (*written). */
SK_EXPORT int sk_advance(sk_system *s, double t_stop, double *rows, long long max_rows,
                         long long *written) {
    int code, enter;
    const sk_method *m = &methods[s->method];
    *written = 0;
    s->fail_code = SK_OK;
    /* h_max <= interval: a step writes at most two rows */
    while (s->t < t_stop && *written + 2 <= max_rows) {
        if (s->restart) { /* after an event (or at the start): a fresh first stage */
            if ((code = evaluate(s, s->t, s->x, K(0), s->z))) return code;
            s->restart = 0;
        }
        if (s->n_steps >= s->max_steps) return fail(s, SK_MAX_STEPS, -1, 0, 0);
        double h = fmin(s->h, s->h_max), end = fmin(t_stop, s->next_time_event);
        int lands = 0;
        if (s->t + h >= end - 1e-13 * fmax(1.0, fabs(end)) || s->t + h >= end) {
            h = end - s->t;
            lands = 1;
        }
        if (!(h > 0.0)) { /* a time event at the current time */
            if ((code = evaluate(s, s->t, s->x, NULL, NULL))) return code;
            s->n_time_events++;
            if ((code = event_iteration(s, 0))) return code;
            if (!(s->next_time_event > s->t)) s->next_time_event = INFINITY;
            continue;
        }
        double err;
        if ((code = m->step(s, h, &err))) return code;
        if (!(err <= 1.0) || s->cut > 0.0) { /* rejected (also a NaN error) */
            s->n_rejected++;
            double fac = isfinite(err) ? fmax(m->fac_min, 0.9 * pow(err, m->exponent))
                                       : m->fac_min;
            if (s->cut > 0.0) fac = err <= 1.0 ? s->cut : fmin(s->cut, fac);
            s->h = h * fac;
            if (s->h < s->h_min) {
                s->fail_value = s->h;
                return fail(s, SK_STEP_SIZE, -1, 0, 0);
            }
            continue;
        }
        s->n_steps++;
        double grow = err > 0.0 ? fmin(m->fac_max, fmax(m->fac_min, 0.9 * pow(err, m->exponent)))
                                : m->fac_max;
        if (any_crossed(s, s->z, s->z_new)) {
            double theta;
            if ((code = locate(s, h, &theta))) return code;
            double t_event = s->t + theta * h;
            /* rows before the event: the modes before it */
            if ((code = record_rows(s, h, t_event, rows, max_rows, written))) return code;
            if ((code = interpolate(s, h, theta))) return code;
            memcpy(s->x_new, s->x_probe, sizeof(double) * (size_t)s->n_x);
            if ((code = evaluate(s, t_event, s->x_new, NULL, s->z_new))) return code;
            if ((code = completed_step(s, &enter))) return code;
            log_crossings(s, t_event, s->z, s->z_new);
            s->t = t_event;
            memcpy(s->x, s->x_new, sizeof(double) * (size_t)s->n_x);
            s->n_state_events++;
            if ((code = event_iteration(s, 0))) return code;
            if (theta >= 0.5) s->h = h * grow; /* a short remainder says nothing of h */
            continue;
        }
        double t_new = lands ? end : s->t + h;
        if ((code = completed_step(s, &enter))) return code;
        if ((code = record_rows(s, h, t_new, rows, max_rows, written))) return code;
        s->t = t_new;
        memcpy(s->x, s->x_new, sizeof(double) * (size_t)s->n_x);
        memcpy(K(0), K(m->last), sizeof(double) * (size_t)s->n_x); /* first same as last */
        memcpy(s->z, s->z_new, sizeof(double) * (size_t)s->n_z);
        if (!lands || !(h < s->h)) s->h = h * grow; /* a step cut to land keeps s->h */
        if (enter || (lands && end == s->next_time_event)) {
            if ((code = evaluate(s, s->t, s->x, NULL, NULL))) return code; /* states at t */
            if (enter) s->n_step_events++;
            else s->n_time_events++;
            if (!enter) s->next_time_event = INFINITY;
            if ((code = event_iteration(s, 0))) return code;
        }
    }
    return SK_OK;
}

/* After fmi2ExitInitializationMode (every FMU in event mode): the event iteration, the
 * states read, the first row (at t_start) into row. */
SK_EXPORT int sk_start(sk_system *s, double *row) {
    int code;
    s->fail_code = SK_OK;
    for (int f = 0; f < s->n_fmus; f++)
        if ((code = read_outputs(s, f, s->out_start[f], s->out_split[f]))) return code;
    if ((code = event_iteration(s, 1))) return code;
    for (int f = 0; f < s->n_fmus; f++)
        if (n_states(s, f))
            CALL(s, f, SK_GET_STATES,
                 s->get_states[f](s->components[f], s->x + s->x_start[f], (size_t)n_states(s, f)));
    memcpy(s->x_probe, s->x, sizeof(double) * (size_t)s->n_x);
    if ((code = record(s, s->t, row))) return code;
    s->next_row = 1;
    s->restart = 1;
    return SK_OK;
}

/* One row at the current time and states (the stop time, when it is not on the grid). */
SK_EXPORT int sk_sample(sk_system *s, double *row) {
    s->fail_code = SK_OK;
    memcpy(s->x_probe, s->x, sizeof(double) * (size_t)s->n_x);
    return record(s, s->t, row);
}

/* An input changed from outside (a set-point step): an event at the current time. */
SK_EXPORT int sk_external_event(sk_system *s) {
    int code;
    s->fail_code = SK_OK;
    if ((code = evaluate(s, s->t, s->x, NULL, NULL))) return code;
    s->n_external_events++;
    return event_iteration(s, 0);
}

SK_EXPORT size_t sk_system_size(void) { return sizeof(sk_system); }

/* The offset of every field, in declaration order (strong.py compares its ctypes mirror). */
SK_EXPORT int sk_offsets(size_t *out) {
    int n = 0;
#define OFF(field) out[n++] = offsetof(sk_system, field)
    OFF(n_fmus); OFF(components); OFF(set_time); OFF(set_states); OFF(get_states);
    OFF(get_derivatives); OFF(get_indicators); OFF(set_real); OFF(get_real); OFF(get_integer);
    OFF(get_boolean); OFF(enter_event); OFF(new_discrete); OFF(enter_continuous);
    OFF(completed_step); OFF(set_integer); OFF(set_boolean); OFF(x_start); OFF(z_start); OFF(n_x); OFF(n_z); OFF(order);
    OFF(out_start); OFF(out_split); OFF(out_vr); OFF(out_values); OFF(in_start); OFF(in_vr);
    OFF(in_source); OFF(in_factor); OFF(in_offset); OFF(in_values); OFF(n_tear); OFF(in_torn);
    OFF(tear_output); OFF(tear); OFF(tear_residual); OFF(tear_jacobian); OFF(tear_work);
    OFF(tear_pivots); OFF(max_newton); OFF(newton_tol); OFF(rec_real_start); OFF(rec_int_start);
    OFF(rec_bool_start); OFF(rec_real_vr); OFF(rec_int_vr); OFF(rec_bool_vr); OFF(rec_buffer);
    OFF(row_length); OFF(rtol); OFF(atol); OFF(h_max); OFF(h_min); OFF(h); OFF(event_tol);
    OFF(t); OFF(t_start); OFF(interval); OFF(next_row); OFF(max_steps); OFF(x); OFF(x_new);
    OFF(x_probe); OFF(stage); OFF(k); OFF(z); OFF(z_new); OFF(z_probe); OFF(z_low);
    OFF(z_mid); OFF(out_before); OFF(method); OFF(dense_ready); OFF(dense); OFF(cut);
    OFF(restart); OFF(next_time_event); OFF(n_rhs); OFF(n_steps); OFF(n_rejected);
    OFF(n_state_events); OFF(n_time_events); OFF(n_step_events); OFF(n_external_events);
    OFF(n_passes); OFF(n_newton); OFF(log_capacity); OFF(n_log); OFF(log_time); OFF(log_fmu);
    OFF(log_indicator); OFF(n_sched); OFF(sched_fmu); OFF(sched_vr); OFF(sched_t0);
    OFF(sched_v0); OFF(sched_slope); OFF(n_disc); OFF(disc_source_fmu); OFF(disc_target_fmu);
    OFF(disc_boolean); OFF(disc_source_vr); OFF(disc_target_vr); OFF(disc_map_start);
    OFF(disc_map_from); OFF(disc_map_to); OFF(disc_min); OFF(disc_max); OFF(disc_value);
    OFF(fail_code); OFF(fail_fmu); OFF(fail_call); OFF(fail_status);
    OFF(fail_index); OFF(fail_time); OFF(fail_value);
#undef OFF
    return n;
}

/* ---- FMI 3.0 Model Exchange behind the FMI 2.0 signatures the loop calls: the component
 * handle of an FMI 3.0 FMU is an sk_fmi3 (strong.py's Fmi3Functions), its table entries
 * these adapters. fmi3Status and fmi2Status share their codes. ---- */
typedef struct {
    fmi3Instance instance;
    fmi3SetTimeTYPE *set_time;
    fmi3SetContinuousStatesTYPE *set_states;
    fmi3GetContinuousStatesTYPE *get_states;
    fmi3GetContinuousStateDerivativesTYPE *get_derivatives;
    fmi3GetEventIndicatorsTYPE *get_indicators;
    fmi3SetFloat64TYPE *set_float64;
    fmi3GetFloat64TYPE *get_float64;
    fmi3GetInt32TYPE *get_int32;
    fmi3GetBooleanTYPE *get_boolean;
    fmi3EnterEventModeTYPE *enter_event;
    fmi3UpdateDiscreteStatesTYPE *update_discrete;
    fmi3EnterContinuousTimeModeTYPE *enter_continuous;
    fmi3CompletedIntegratorStepTYPE *completed_step;
    fmi3SetInt32TYPE *set_int32;
    fmi3SetBooleanTYPE *set_boolean;
} sk_fmi3;

#define A3 const sk_fmi3 *a = (const sk_fmi3 *)c
SK_EXPORT size_t sk_fmi3_size(void) { return sizeof(sk_fmi3); }
SK_EXPORT fmi2Status sk3_set_time(fmi2Component c, fmi2Real t) {
    A3;
    return (fmi2Status)a->set_time(a->instance, t);
}
SK_EXPORT fmi2Status sk3_set_states(fmi2Component c, const fmi2Real x[], size_t n) {
    A3;
    return (fmi2Status)a->set_states(a->instance, x, n);
}
SK_EXPORT fmi2Status sk3_get_states(fmi2Component c, fmi2Real x[], size_t n) {
    A3;
    return (fmi2Status)a->get_states(a->instance, x, n);
}
SK_EXPORT fmi2Status sk3_get_derivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    A3;
    return (fmi2Status)a->get_derivatives(a->instance, dx, n);
}
SK_EXPORT fmi2Status sk3_get_indicators(fmi2Component c, fmi2Real z[], size_t n) {
    A3;
    return (fmi2Status)a->get_indicators(a->instance, z, n);
}
SK_EXPORT fmi2Status sk3_set_real(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                  const fmi2Real v[]) {
    A3;
    return (fmi2Status)a->set_float64(a->instance, vr, n, v, n);
}
SK_EXPORT fmi2Status sk3_get_real(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                  fmi2Real v[]) {
    A3;
    return (fmi2Status)a->get_float64(a->instance, vr, n, v, n);
}
SK_EXPORT fmi2Status sk3_get_integer(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     fmi2Integer v[]) {
    A3;
    return (fmi2Status)a->get_int32(a->instance, vr, n, (fmi3Int32 *)v, n);
}
SK_EXPORT fmi2Status sk3_get_boolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     fmi2Boolean v[]) {
    A3; /* one at a time: an fmi3Boolean is a C bool, an fmi2Boolean an int */
    for (size_t i = 0; i < n; i++) {
        fmi3Boolean b = false;
        fmi3Status status = a->get_boolean(a->instance, vr + i, 1, &b, 1);
        if (status > fmi3Warning) return (fmi2Status)status;
        v[i] = b ? fmi2True : fmi2False;
    }
    return fmi2OK;
}
SK_EXPORT fmi2Status sk3_enter_event(fmi2Component c) {
    A3;
    return (fmi2Status)a->enter_event(a->instance);
}
SK_EXPORT fmi2Status sk3_new_discrete(fmi2Component c, fmi2EventInfo *info) {
    A3;
    fmi3Boolean needed = false, terminate = false, nominals = false, values = false,
                defined = false;
    fmi3Float64 next = 0.0;
    fmi3Status status = a->update_discrete(a->instance, &needed, &terminate, &nominals, &values,
                                           &defined, &next);
    info->newDiscreteStatesNeeded = needed;
    info->terminateSimulation = terminate;
    info->nominalsOfContinuousStatesChanged = nominals;
    info->valuesOfContinuousStatesChanged = values;
    info->nextEventTimeDefined = defined;
    info->nextEventTime = next;
    return (fmi2Status)status;
}
SK_EXPORT fmi2Status sk3_enter_continuous(fmi2Component c) {
    A3;
    return (fmi2Status)a->enter_continuous(a->instance);
}
SK_EXPORT fmi2Status sk3_completed_step(fmi2Component c, fmi2Boolean no_set_prior,
                                        fmi2Boolean *enter, fmi2Boolean *terminate) {
    A3;
    fmi3Boolean e = false, t = false;
    fmi3Status status = a->completed_step(a->instance, no_set_prior != fmi2False, &e, &t);
    *enter = e;
    *terminate = t;
    return (fmi2Status)status;
}
SK_EXPORT fmi2Status sk3_set_integer(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     const fmi2Integer v[]) {
    A3;
    return (fmi2Status)a->set_int32(a->instance, vr, n, (const fmi3Int32 *)v, n);
}
SK_EXPORT fmi2Status sk3_set_boolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                     const fmi2Boolean v[]) {
    A3; /* one at a time, as sk3_get_boolean */
    for (size_t i = 0; i < n; i++) {
        fmi3Boolean b = v[i] != fmi2False;
        fmi3Status status = a->set_boolean(a->instance, vr + i, 1, &b, 1);
        if (status > fmi3Warning) return (fmi2Status)status;
    }
    return fmi2OK;
}
