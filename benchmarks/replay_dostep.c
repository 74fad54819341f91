/* The doStep time of a co-simulation run without a clock read per call
 * (benchmarks/benchmark_overhead.py): a recording run's doStep pointers are rp_record_do_step,
 * which saves each FMU's state (fmi2GetFMUstate) just before the doStep, after its inputs were
 * set, and the connected outputs after it; rp_replay then makes the same doSteps again from
 * those states, in the same order, in a loop that reads the clock twice in all: restore and
 * doStep, and restore alone. The difference is the FMUs' doStep time of the run. The
 * recording run's own figures are not used (it is not timed). */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */

#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef int (*do_step_fn)(void *, double, double, int);
typedef int (*get_state_fn)(void *, void **);
typedef int (*set_state_fn)(void *, void *);
typedef int (*get_real_fn)(void *, const unsigned *, size_t, double *);

#define RP_EXPORT __attribute__((visibility("default"))) /* built -fvisibility=hidden */
#define RP_MAX_FMUS 32

typedef struct {
    int fmu, flag;
    double t, h;
    void *state;   /* the FMU's state before the doStep (owned by the FMU instance) */
    size_t out;    /* offset of its connected outputs after the doStep in rp_outputs */
} rp_call;

static int rp_n;
static void *rp_component[RP_MAX_FMUS];
static do_step_fn rp_do_step[RP_MAX_FMUS];
static get_state_fn rp_get_state[RP_MAX_FMUS];
static set_state_fn rp_set_state[RP_MAX_FMUS];
static get_real_fn rp_get_real[RP_MAX_FMUS];
static const int *rp_out_start;
static const unsigned *rp_out_vr;
static void **rp_pool[RP_MAX_FMUS]; /* per FMU: its saved states, reused chunk after chunk */
static size_t rp_pool_used[RP_MAX_FMUS];
static rp_call *rp_calls;
static double *rp_outputs, *rp_scratch;
static size_t rp_n_calls, rp_capacity, rp_out_used, rp_out_capacity;
static int rp_overflow, rp_failed;
static void *rp_home[RP_MAX_FMUS]; /* where the recording run is, kept across a replay */

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void release(void) {
    for (int f = 0; f < RP_MAX_FMUS; f++) {
        free(rp_pool[f]); /* the states themselves are freed with their instances */
        rp_pool[f] = NULL;
        rp_home[f] = NULL;
    }
    free(rp_calls);
    free(rp_outputs);
    free(rp_scratch);
    rp_calls = NULL;
    rp_outputs = rp_scratch = NULL;
}

/* The run's FMUs (the kernel's tables) and room for `capacity` doSteps per chunk; 0 on
 * success. */
RP_EXPORT int rp_setup(int n, void *const *component, void *const *do_step, void *const *get_state,
             void *const *set_state, void *const *get_real, const int *out_start,
             const unsigned *out_vr, size_t capacity) {
    release();
    if (n > RP_MAX_FMUS) return 1;
    rp_n = n;
    rp_out_start = out_start;
    rp_out_vr = out_vr;
    for (int f = 0; f < n; f++) {
        rp_component[f] = component[f];
        rp_do_step[f] = (do_step_fn)do_step[f];
        rp_get_state[f] = (get_state_fn)get_state[f];
        rp_set_state[f] = (set_state_fn)set_state[f];
        rp_get_real[f] = (get_real_fn)get_real[f];
        rp_pool[f] = (void **)calloc(capacity, sizeof(void *));
        if (rp_pool[f] == NULL) return 1;
    }
    rp_capacity = capacity;
    rp_out_capacity = capacity * (size_t)(out_start[n] > 0 ? out_start[n] : 1);
    rp_calls = (rp_call *)calloc(capacity, sizeof(rp_call));
    rp_outputs = (double *)calloc(rp_out_capacity, sizeof(double));
    rp_scratch = (double *)calloc((size_t)(out_start[n] > 0 ? out_start[n] : 1), sizeof(double));
    rp_n_calls = rp_out_used = 0;
    rp_overflow = rp_failed = 0;
    return rp_calls && rp_outputs && rp_scratch ? 0 : 1;
}

/* Forget the recorded calls (their state objects are kept for the next chunk). */
RP_EXPORT void rp_clear(void) {
    rp_n_calls = rp_out_used = 0;
    for (int f = 0; f < rp_n; f++) rp_pool_used[f] = 0;
}

RP_EXPORT size_t rp_calls_recorded(void) { return rp_n_calls; }

/* 1 if a chunk held more doSteps than the capacity, 2 if saving a state failed. */
RP_EXPORT int rp_status(void) { return rp_overflow ? 1 : rp_failed ? 2 : 0; }

/* The recording run's doStep (the signature of fmi2DoStep). */
RP_EXPORT int rp_record_do_step(void *component, double t, double h, int flag) {
    int f = 0;
    while (f < rp_n && rp_component[f] != component) f++;
    if (f == rp_n) return 3; /* fmi2Error: not one of the run's FMUs */
    int count = rp_out_start[f + 1] - rp_out_start[f];
    if (rp_n_calls >= rp_capacity || rp_out_used + (size_t)count > rp_out_capacity) {
        rp_overflow = 1;
        return rp_do_step[f](component, t, h, flag);
    }
    rp_call *call = &rp_calls[rp_n_calls];
    void **slot = &rp_pool[f][rp_pool_used[f]];
    if (rp_get_state[f](component, slot) > 1) rp_failed = 1;
    rp_pool_used[f]++;
    call->fmu = f;
    call->flag = flag;
    call->t = t;
    call->h = h;
    call->state = *slot;
    call->out = rp_out_used;
    rp_n_calls++;
    int status = rp_do_step[f](component, t, h, flag);
    if (status <= 1 && count > 0 &&
        rp_get_real[f](component, rp_out_vr + rp_out_start[f], (size_t)count,
                       rp_outputs + rp_out_used) > 1)
        rp_failed = 1;
    rp_out_used += (size_t)count;
    return status;
}

/* The recorded calls first .. first + count - 1 again, in order: mode 0 restores each state
 * only, mode 1 restores it and makes the doStep, mode 2 also compares the connected outputs
 * after it with the recording's, bit for bit. The loop's wall time [s] into *elapsed (two
 * clock reads). Returns 0, or 1 + the index of the first call whose FMI status was not OK or
 * whose outputs differed. */
RP_EXPORT long rp_replay(int mode, size_t first, size_t count, double *elapsed) {
    long bad = 0;
    size_t end = first + count < rp_n_calls ? first + count : rp_n_calls;
    double began = now();
    for (size_t i = first; i < end; i++) {
        const rp_call *call = &rp_calls[i];
        void *c = rp_component[call->fmu];
        int status = rp_set_state[call->fmu](c, call->state);
        if (mode >= 1) {
            int stepped = rp_do_step[call->fmu](c, call->t, call->h, call->flag);
            if (stepped > status) status = stepped;
        }
        if (status > 1 && !bad) bad = (long)i + 1;
        if (mode == 2 && !bad) {
            int first = rp_out_start[call->fmu], count = rp_out_start[call->fmu + 1] - first;
            if (count > 0 &&
                (rp_get_real[call->fmu](c, rp_out_vr + first, (size_t)count, rp_scratch) > 1 ||
                 memcmp(rp_scratch, rp_outputs + call->out, (size_t)count * sizeof(double))))
                bad = (long)i + 1;
        }
    }
    *elapsed = now() - began;
    return bad;
}

/* Save (mode 0) or restore (mode 1) every FMU's state where the recording run is, around the
 * replays, which leave each FMU at the end of its last recorded doStep. 0 on success. */
RP_EXPORT int rp_home_state(int mode) {
    for (int f = 0; f < rp_n; f++) {
        int status = mode == 0 ? rp_get_state[f](rp_component[f], &rp_home[f])
                               : rp_set_state[f](rp_component[f], rp_home[f]);
        if (status > 1) return 1;
    }
    return 0;
}

/* gk_advance(system, steps, rows) called from C, for callgrind (benchmark_overhead.py
 * --instructions): entered through libffi's jump, a function is not seen as called, so
 * --toggle-collect=gk_advance would collect nothing. */
typedef int (*advance_fn)(void *, long long, double *);
RP_EXPORT int rp_advance(void *advance, void *system, long long steps, double *rows) {
    return ((advance_fn)advance)(system, steps, rows);
}
