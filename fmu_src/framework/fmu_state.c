/* FMU states (fmi2GetFMUstate / SetFMUstate / FreeFMUstate) and their serialisation.
 *
 * An FMU state holds everything the future of a simulation depends on: the call-sequence
 * state, times, the continuous state, the modes, the integrator's proposed step size and the
 * values of all variables. The model's work area is not stored: it is a pure function of the
 * values and is rebuilt on restore.
 *
 * Data from outside is never trusted: de-serialised bytes, and a state restored into an
 * instance other than the one that made it, pass check_contents(), the same checks as the set
 * calls (fmu_check_value for every parameter and input, the model's check_parameters and
 * set_inputs) plus the validity of the machine state, flags, times and modes (the model's
 * check_modes). Array sizes come from the model, never from the bytes. A refused state leaves
 * the instance as it was. A state restored into its owner — captured from it by
 * fmi2GetFMUstate, or already checked by fmi2DeSerializeFMUstate into it — holds only values
 * that passed those checks on their way in; it lives in memory only this FMU writes, so it is
 * restored without the (costly: a scratch work area is prepared) second check. That is the
 * hot path of a co-simulation master that rolls back every communication step.
 *
 * Serialised layout (version 3), all numbers in the byte order of the platform, which is
 * identified by the byte-order mark; no pointers, so a byte string is valid in another process:
 *   char[8]   magic "FMU2STAT"
 *   uint32    format version (3)
 *   uint32    byte-order mark 0x01020304
 *   char[64]  GUID of the model, NUL padded
 *   uint32    number of variables, states, modes
 *   int32     machine state, tolerance_defined, tolerance_set, initialised
 *   double    t0, t, tolerance, step size proposal
 *   double    y[n_states]
 *   int32     modes[n_modes]
 *   double    v[n_variables]
 *   double    input slope[n_variables] (fmi2SetRealInputDerivatives; 0 but for inputs)
 *   per String variable: uint32 length, then the bytes (no NUL)
 *   uint32    CRC-32 (IEEE 802.3, as zlib.crc32) of all bytes before it
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_calls.h"
#include "fmu_crc32.h"
#include "fmu_inputs.h"

#define STATE_MAGIC "FMU2STAT"
#define STATE_VERSION 3u
#define HEADER_SIZE (8 + 4 + 4 + GUID_FIELD)
#define CRC_SIZE 4
#define BYTE_ORDER_MARK 0x01020304u
#define GUID_FIELD 64
#define STATE_OBJECT_MAGIC 0x53544154u

/* Every FMU state an instance handed out is on that instance's list, so that
 * fmi2FreeInstance can release the ones the host never freed. */
typedef struct fmuSavedState {
    unsigned magic;
    fmuInstance *owner;
    struct fmuSavedState *prev, *next;
    fmuMachineState state;
    int tolerance_defined, tolerance_set, initialised;
    double t0, t, tolerance, h;
    int n_vars, n_states, n_modes;
    double *y;
    int *modes;
    double *v;
    double *slope; /* the inputs' derivatives (fmu_inputs.c) */
    /* the inputs with a non-zero slope, as the instance listed them (fmuInstance sloped_ix)
     * when captured, so that a restore need not scan every variable; -1: not known (a
     * de-serialised state), recounted on restore */
    int *sloped_ix;
    int n_sloped;
    char **s;
    int trusted; /* captured from its owner, or checked when de-serialised into it */
    unsigned long long param_gen; /* the owner's param_gen when captured from it, else 0 */
} fmuSavedState;

static void unlink_saved(fmuSavedState *st) {
    if (st->owner == NULL) return;
    if (st->prev) st->prev->next = st->next;
    else st->owner->saved_states = st->next;
    if (st->next) st->next->prev = st->prev;
    st->owner = NULL;
    st->prev = st->next = NULL;
}


static void free_saved(fmuSavedState *st) {
    int i;
    if (st == NULL) return;
    unlink_saved(st);
    if (st->s)
        for (i = 0; i < st->n_vars; i++) free(st->s[i]);
    free(st->s);
    free(st->y);
    free(st->modes);
    free(st->v);
    free(st->slope);
    free(st->sloped_ix);
    st->magic = 0;
    free(st);
}

static fmuSavedState *new_saved(fmuInstance *c, int n_vars, int n_states, int n_modes) {
    fmuSavedState *st = (fmuSavedState *)calloc(1, sizeof(fmuSavedState));
    if (st == NULL) return NULL;
    st->magic = STATE_OBJECT_MAGIC;
    st->n_vars = n_vars;
    st->n_states = n_states;
    st->n_modes = n_modes;
    st->y = (double *)calloc((size_t)(n_states > 0 ? n_states : 1), sizeof(double));
    st->modes = (int *)calloc((size_t)(n_modes > 0 ? n_modes : 1), sizeof(int));
    st->v = (double *)calloc((size_t)n_vars, sizeof(double));
    st->slope = (double *)calloc((size_t)n_vars, sizeof(double));
    st->sloped_ix = (int *)calloc((size_t)n_vars, sizeof(int));
    st->n_sloped = -1;
    st->s = (char **)calloc((size_t)n_vars, sizeof(char *));
    if (!st->y || !st->modes || !st->v || !st->slope || !st->sloped_ix || !st->s) {
        free_saved(st);
        return NULL;
    }
    st->owner = c;
    st->next = (fmuSavedState *)c->saved_states;
    if (st->next) st->next->prev = st;
    c->saved_states = st;
    return st;
}

void fmu_free_all_states(fmuInstance *c) {
    while (c->saved_states != NULL) free_saved((fmuSavedState *)c->saved_states);
}

static int is_flag(int x) { return x == 0 || x == 1; }

/* The checks every value and mode of a state passes before it may enter an instance (see
 * the top of this file). Logs with `function` and returns 0 if the state is refused. */
static int check_contents(fmuInstance *c, const fmuSavedState *st, const char *function) {
    const int ix_tol = fmu_model.tolerance_index;
    int i, ok = 1;
    void *work;
    if (!fmu_is_machine_state((int)st->state) || !is_flag(st->tolerance_defined) ||
        !is_flag(st->tolerance_set) || !is_flag(st->initialised)) {
        LOG_ERROR(c, "%s: invalid machine state %d or flags (%d, %d, %d)", function,
                  (int)st->state, st->tolerance_defined, st->tolerance_set, st->initialised);
        return 0;
    }
    if (!isfinite(st->t0) || !isfinite(st->t) || !(st->t >= st->t0) ||
        !(st->tolerance > 0.0 && isfinite(st->tolerance)) || !(st->h >= 0.0 && isfinite(st->h))) {
        LOG_ERROR(c, "%s: invalid times or solver settings (t0 = %g, t = %g, tolerance = %g, "
                  "step size = %g): finite, t >= t0, tolerance > 0, step size >= 0 required",
                  function, st->t0, st->t, st->tolerance, st->h);
        return 0;
    }
    if (st->tolerance_defined && ix_tol >= 0) { /* fmi2SetupExperiment limits it to the range */
        const fmuVariable *var = &c->vars[ix_tol];
        if ((var->has_min && st->tolerance < var->min) ||
            (var->has_max && st->tolerance > var->max)) {
            LOG_ERROR(c, "%s: tolerance = %g outside the range of %s", function, st->tolerance,
                      var->name);
            return 0;
        }
    }
    if (((st->state & FMU_ME_ONLY_STATES) && !c->model_exchange) ||
        ((st->state & FMU_CS_ONLY_STATES) && c->model_exchange)) {
        LOG_ERROR(c, "%s: machine state %s belongs to the other interface type (Model Exchange "
                  "/ Co-Simulation) than this instance's", function,
                  fmu_state_name((fmuMachineState)st->state));
        return 0;
    }
    if ((st->state & (FMU_STATE_STEP_COMPLETE | FMU_STATE_STEP_FAILED | FMU_STATE_TERMINATED |
                      FMU_ME_ONLY_STATES)) &&
        !st->initialised) {
        LOG_ERROR(c, "%s: a state after initialisation must hold an initial state", function);
        return 0;
    }
    for (i = 0; i < st->n_states; i++) {
        if (!isfinite(st->y[i])) {
            LOG_ERROR(c, "%s: continuous state %d = %g must be finite", function, i, st->y[i]);
            return 0;
        }
    }
    for (i = 0; i < st->n_vars; i++) {
        const fmuCausality causality = c->vars[i].causality;
        if (causality == FMU_PARAMETER || causality == FMU_INPUT) {
            if (!fmu_check_value(c, function, i, st->v[i])) return 0;
        } else if (!isfinite(st->v[i])) { /* outputs are recomputed; finite all the same */
            LOG_ERROR(c, "%s: %s = %g must be finite", function, c->vars[i].name, st->v[i]);
            return 0;
        }
        /* as fmi2SetRealInputDerivatives accepts them */
        if (st->slope[i] != 0.0 && !fmu_check_slope(c, function, i, st->slope[i])) return 0;
    }
    /* Before initialisation the cross checks wait for fmi2ExitInitializationMode (as for set
     * calls); an initialised state must pass them, and its modes must fit its state. */
    if (!st->initialised) return 1;
    if (fmu_model.check_parameters(st->v, c->msg, sizeof(c->msg))) {
        LOG_ERROR(c, "%s: %s", function, c->msg);
        return 0;
    }
    work = calloc(1, fmu_model.work_size > 0 ? fmu_model.work_size : 1);
    if (work == NULL) {
        LOG_ERROR(c, "%s: out of memory", function);
        return 0;
    }
    fmu_model.prepare(work, st->v);
    if (fmu_model.set_start_time) fmu_model.set_start_time(work, st->t0);
    if (fmu_model.set_inputs(work, st->v, c->msg, sizeof(c->msg)) ||
        fmu_model.check_modes(work, st->t - st->t0, st->y, st->modes, c->msg,
                              sizeof(c->msg))) {
        LOG_ERROR(c, "%s: %s", function, c->msg);
        ok = 0;
    }
    free(work);
    return ok;
}

static int valid_saved(const fmuSavedState *st) {
    return st != NULL && st->magic == STATE_OBJECT_MAGIC && st->n_vars == FMU_N_VARIABLES &&
           st->n_states == fmu_model.n_states && st->n_modes == fmu_model.n_modes;
}

static char *copy_bytes(const char *s, size_t n) {
    char *copy = (char *)malloc(n + 1);
    if (copy == NULL) return NULL;
    memcpy(copy, s, n);
    copy[n] = '\0';
    return copy;
}

/* Copy the strings of src[] into dst[] (replacing what is there), all or nothing; 0 on
 * success. Called only if the table has String variables (has_strings): the usual case,
 * none, costs no call on every state copy. */
static int copy_strings(const fmuInstance *c, char **dst, char *const *src) {
    const fmuVariable *vars = c->vars;
    const int n = c->n_vars;
    char **fresh;
    int i;
    fresh = (char **)calloc((size_t)n, sizeof(char *));
    if (fresh == NULL) return 1;
    for (i = 0; i < n; i++) {
        const char *text;
        if (vars[i].type != FMU_STRING) continue;
        text = src[i] ? src[i] : "";
        fresh[i] = copy_bytes(text, strlen(text));
        if (fresh[i] == NULL) {
            while (i-- > 0) free(fresh[i]);
            free(fresh);
            return 1;
        }
    }
    for (i = 0; i < n; i++) {
        if (vars[i].type != FMU_STRING) continue;
        free(dst[i]);
        dst[i] = fresh[i];
    }
    free(fresh);
    return 0;
}

/* Whether st holds the instance's parameter values, bit for bit: known without comparing
 * them when st was captured from c under the identity c's parameters have now (param_gen,
 * fmu_instance.h: a rollback), else compared. */
static int same_parameters(const fmuInstance *c, const fmuSavedState *st) {
    const double *v = st->v;
    int i;
    if (st->owner == c && st->param_gen != 0 && st->param_gen == c->param_gen) return 1;
    for (i = 0; i < c->n_vars; i++)
        if (c->vars[i].causality == FMU_PARAMETER && memcmp(&c->v[i], &v[i], sizeof(double)))
            return 0;
    return 1;
}

static void capture(const fmuInstance *c, fmuSavedState *st) {
    int i;
    st->state = c->state;
    st->tolerance_defined = c->tolerance_defined;
    st->tolerance_set = c->tolerance_set;
    st->initialised = c->initialised;
    st->t0 = c->t0;
    st->t = c->t;
    st->tolerance = c->tolerance;
    st->h = c->integ.h;
    memcpy(st->y, c->y, sizeof(double) * (size_t)st->n_states);
    for (i = 0; i < st->n_modes; i++) st->modes[i] = c->modes[i]; /* a few: no memcpy call */
    memcpy(st->v, c->v, sizeof(double) * (size_t)st->n_vars);
    memcpy(st->slope, c->input_slope, sizeof(double) * (size_t)st->n_vars);
    for (i = 0; i < c->n_sloped; i++) st->sloped_ix[i] = c->sloped_ix[i];
    st->n_sloped = c->n_sloped;
    st->param_gen = st->owner == c ? c->param_gen : 0; /* another instance's means nothing */
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    fmuInstance *c = (fmuInstance *)comp;
    fmuSavedState *st;
    if (!fmu_allowed(c, "fmi2GetFMUstate", FMU_ALL_STATES)) return fmi2Error;
    if (FMUstate == NULL) {
        LOG_ERROR(c, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    st = (fmuSavedState *)*FMUstate;
    if (st != NULL && !valid_saved(st)) {
        LOG_ERROR(c, "fmi2GetFMUstate: *FMUstate is not an FMU state of " FMU_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (st == NULL) {
        st = new_saved(c, c->n_vars, fmu_model.n_states, fmu_model.n_modes);
        if (st == NULL) {
            LOG_ERROR(c, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
        *FMUstate = st;
    }
    capture(c, st);
    if (c->has_strings && copy_strings(c, st->s, c->s)) {
        LOG_ERROR(c, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    st->trusted = st->owner == c;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    fmuInstance *c = (fmuInstance *)comp;
    const fmuSavedState *st = (const fmuSavedState *)FMUstate;
    int i;
    if (!fmu_allowed(c, "fmi2SetFMUstate", FMU_ALL_STATES)) return fmi2Error;
    if (!valid_saved(st)) {
        LOG_ERROR(c, "fmi2SetFMUstate: not an FMU state of " FMU_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (!(st->trusted && st->owner == c) && !check_contents(c, st, "fmi2SetFMUstate"))
        return fmi2Error;
    if (c->has_strings && copy_strings(c, c->s, st->s)) {
        LOG_ERROR(c, "fmi2SetFMUstate: out of memory");
        return fmi2Error;
    }
    /* The work area is a function of the parameters and the start time: kept if they are
     * the same (a rollback), else rebuilt from the values on the next call. The parameters
     * are then st's: under its identity if it has one (captured from c), else a new one. */
    if (c->t0 != st->t0 || !same_parameters(c, st)) c->prepared = 0;
    if (st->param_gen != 0 && st->owner == c) c->param_gen = st->param_gen;
    else c->param_gen = ++c->param_counter;
    c->state = st->state;
    c->tolerance_defined = st->tolerance_defined;
    c->tolerance_set = st->tolerance_set;
    c->initialised = st->initialised;
    c->t0 = st->t0;
    c->t = st->t;
    c->tolerance = st->tolerance;
    c->integ.h = st->h;
    memcpy(c->y, st->y, sizeof(double) * (size_t)st->n_states);
    for (i = 0; i < st->n_modes; i++) c->modes[i] = st->modes[i];
    memcpy(c->v, st->v, sizeof(double) * (size_t)st->n_vars);
    memcpy(c->input_slope, st->slope, sizeof(double) * (size_t)st->n_vars);
    if (st->n_sloped >= 0) { /* the list of the instance the slopes were captured from */
        for (i = 0; i < st->n_sloped; i++) c->sloped_ix[i] = st->sloped_ix[i];
        c->n_sloped = st->n_sloped;
    } else {
        fmu_count_slopes(c);
    }
    c->outputs_valid = c->inputs_applied = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!fmu_allowed(c, "fmi2FreeFMUstate", FMU_ALL_STATES)) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    if (!valid_saved((fmuSavedState *)*FMUstate)) {
        LOG_ERROR(c, "fmi2FreeFMUstate: not an FMU state of " FMU_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    free_saved((fmuSavedState *)*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* ---- serialisation ------------------------------------------------------------------------ */
/* CRC-32 of IEEE 802.3 (zlib's): fmu_crc32.h, shared with the pythonfmu status shim. */
static uint32_t crc32_of(const fmi2Byte *data, size_t n) {
    return fmu_crc32(0u, (const unsigned char *)data, n);
}

static size_t serialized_size(const fmuInstance *c, const fmuSavedState *st) {
    size_t size = HEADER_SIZE + 3 * 4 + 4 * 4 + 4 * 8 + CRC_SIZE;
    int i;
    size += sizeof(double) * (size_t)st->n_states + 4 * (size_t)st->n_modes +
            2 * sizeof(double) * (size_t)st->n_vars;
    for (i = 0; i < st->n_vars; i++)
        if (c->vars[i].type == FMU_STRING) size += 4 + (st->s[i] ? strlen(st->s[i]) : 0);
    return size;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    fmuInstance *c = (fmuInstance *)comp;
    if (!fmu_allowed(c, "fmi2SerializedFMUstateSize", FMU_ALL_STATES)) return fmi2Error;
    if (!valid_saved((const fmuSavedState *)FMUstate) || size == NULL) {
        LOG_ERROR(c, "fmi2SerializedFMUstateSize: not an FMU state of " FMU_MODEL_IDENTIFIER
                  " or size is NULL");
        return fmi2Error;
    }
    *size = serialized_size(c, (const fmuSavedState *)FMUstate);
    return fmi2OK;
}

static void put(fmi2Byte **p, const void *data, size_t n) {
    memcpy(*p, data, n);
    *p += n;
}

static void put_u32(fmi2Byte **p, uint32_t value) { put(p, &value, 4); }

static void put_i32(fmi2Byte **p, int value) {
    int32_t v = (int32_t)value;
    put(p, &v, 4);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    fmuInstance *c = (fmuInstance *)comp;
    const fmuSavedState *st = (const fmuSavedState *)FMUstate;
    char guid[GUID_FIELD];
    fmi2Byte *p = serializedState;
    int i;
    if (!fmu_allowed(c, "fmi2SerializeFMUstate", FMU_ALL_STATES)) return fmi2Error;
    if (!valid_saved(st) || serializedState == NULL) {
        LOG_ERROR(c, "fmi2SerializeFMUstate: not an FMU state of " FMU_MODEL_IDENTIFIER
                  " or buffer is NULL");
        return fmi2Error;
    }
    if (size < serialized_size(c, st)) {
        LOG_ERROR(c, "fmi2SerializeFMUstate: buffer of %lu bytes too small, %lu needed",
                  (unsigned long)size, (unsigned long)serialized_size(c, st));
        return fmi2Error;
    }
    memset(guid, 0, sizeof(guid));
    strncpy(guid, FMU_GUID, sizeof(guid) - 1);
    put(&p, STATE_MAGIC, 8);
    put_u32(&p, STATE_VERSION);
    put_u32(&p, BYTE_ORDER_MARK);
    put(&p, guid, GUID_FIELD);
    put_u32(&p, (uint32_t)st->n_vars);
    put_u32(&p, (uint32_t)st->n_states);
    put_u32(&p, (uint32_t)st->n_modes);
    put_i32(&p, (int)st->state);
    put_i32(&p, st->tolerance_defined);
    put_i32(&p, st->tolerance_set);
    put_i32(&p, st->initialised);
    put(&p, &st->t0, 8);
    put(&p, &st->t, 8);
    put(&p, &st->tolerance, 8);
    put(&p, &st->h, 8);
    put(&p, st->y, sizeof(double) * (size_t)st->n_states);
    for (i = 0; i < st->n_modes; i++) put_i32(&p, st->modes[i]);
    put(&p, st->v, sizeof(double) * (size_t)st->n_vars);
    put(&p, st->slope, sizeof(double) * (size_t)st->n_vars);
    for (i = 0; i < st->n_vars; i++) {
        if (c->vars[i].type != FMU_STRING) continue;
        {
            size_t n = st->s[i] ? strlen(st->s[i]) : 0;
            put_u32(&p, (uint32_t)n);
            if (n) put(&p, st->s[i], n);
        }
    }
    put_u32(&p, crc32_of(serializedState, (size_t)(p - serializedState)));
    return fmi2OK;
}

typedef struct {
    const fmi2Byte *p, *end;
    int ok;
} reader;

static void get(reader *r, void *out, size_t n) {
    if (!r->ok || (size_t)(r->end - r->p) < n) {
        r->ok = 0;
        memset(out, 0, n);
        return;
    }
    memcpy(out, r->p, n);
    r->p += n;
}

static uint32_t get_u32(reader *r) {
    uint32_t v;
    get(r, &v, 4);
    return v;
}

static int get_i32(reader *r) {
    int32_t v;
    get(r, &v, 4);
    return (int)v;
}

/* The fields after the header into st (sized by the model); 0 if the bytes do not end
 * exactly where they should. */
static int read_payload(const fmuInstance *c, reader *r, fmuSavedState *st) {
    int i;
    st->state = (fmuMachineState)get_i32(r);
    st->tolerance_defined = get_i32(r);
    st->tolerance_set = get_i32(r);
    st->initialised = get_i32(r);
    get(r, &st->t0, 8);
    get(r, &st->t, 8);
    get(r, &st->tolerance, 8);
    get(r, &st->h, 8);
    get(r, st->y, sizeof(double) * (size_t)st->n_states);
    for (i = 0; i < st->n_modes; i++) st->modes[i] = get_i32(r);
    get(r, st->v, sizeof(double) * (size_t)st->n_vars);
    get(r, st->slope, sizeof(double) * (size_t)st->n_vars);
    for (i = 0; i < st->n_vars && r->ok; i++) {
        uint32_t n;
        if (c->vars[i].type != FMU_STRING) continue;
        n = get_u32(r);
        if (!r->ok || (size_t)(r->end - r->p) < n) return 0; /* never allocate beyond the bytes */
        st->s[i] = copy_bytes((const char *)r->p, n);
        r->p += n;
        if (st->s[i] == NULL) return 0;
    }
    return r->ok && r->p == r->end;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    fmuInstance *c = (fmuInstance *)comp;
    reader r;
    char magic[8], guid[GUID_FIELD];
    uint32_t version, bom, n_vars, n_states, n_modes, stored_crc, crc;
    fmuSavedState *st;
    int i;
    if (!fmu_allowed(c, "fmi2DeSerializeFMUstate", FMU_ALL_STATES)) return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: NULL argument");
        return fmi2Error;
    }
    if (*FMUstate != NULL && !valid_saved((const fmuSavedState *)*FMUstate)) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: *FMUstate is not an FMU state of "
                  FMU_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    if (size < HEADER_SIZE + CRC_SIZE) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: %lu bytes are too few for a serialised state",
                  (unsigned long)size);
        return fmi2Error;
    }
    r.p = serializedState;
    r.end = serializedState + size - CRC_SIZE;
    r.ok = 1;
    get(&r, magic, 8);
    version = get_u32(&r);
    bom = get_u32(&r);
    get(&r, guid, GUID_FIELD);
    if (memcmp(magic, STATE_MAGIC, 8) != 0) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: not a serialised FMU state (bad magic)");
        return fmi2Error;
    }
    if (version != STATE_VERSION || bom != BYTE_ORDER_MARK) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: format version %u / byte order %#x not supported "
                  "(expected %u / %#x)", (unsigned)version, (unsigned)bom, STATE_VERSION,
                  BYTE_ORDER_MARK);
        return fmi2Error;
    }
    memcpy(&stored_crc, serializedState + size - CRC_SIZE, CRC_SIZE);
    crc = crc32_of(serializedState, size - CRC_SIZE);
    if (crc != stored_crc) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: checksum mismatch (CRC-32 %#010x, stored "
                  "%#010x): the bytes were altered", (unsigned)crc, (unsigned)stored_crc);
        return fmi2Error;
    }
    guid[GUID_FIELD - 1] = '\0';
    for (i = 0; guid[i] != '\0'; i++)
        if (guid[i] < 32 || guid[i] > 126) guid[i] = '?'; /* printable in messages */
    if (strcmp(guid, FMU_GUID) != 0) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: state of a different model (GUID %s, expected "
                  FMU_GUID ")", guid);
        return fmi2Error;
    }
    n_vars = get_u32(&r);
    n_states = get_u32(&r);
    n_modes = get_u32(&r);
    if (!r.ok || n_vars != (uint32_t)FMU_N_VARIABLES ||
        n_states != (uint32_t)fmu_model.n_states || n_modes != (uint32_t)fmu_model.n_modes) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: sizes (%u variables, %u states, %u modes) do not "
                  "match this model's (%d, %d, %d)", (unsigned)n_vars, (unsigned)n_states,
                  (unsigned)n_modes, FMU_N_VARIABLES, fmu_model.n_states, fmu_model.n_modes);
        return fmi2Error;
    }
    /* sized by the model, not by the bytes */
    st = new_saved(c, FMU_N_VARIABLES, fmu_model.n_states, fmu_model.n_modes);
    if (st == NULL) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    if (!read_payload(c, &r, st)) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: truncated or over-long serialised state");
        free_saved(st);
        return fmi2Error;
    }
    if (!check_contents(c, st, "fmi2DeSerializeFMUstate")) {
        free_saved(st);
        return fmi2Error;
    }
    st->trusted = 1;
    if (*FMUstate != NULL) free_saved((fmuSavedState *)*FMUstate);
    *FMUstate = st;
    return fmi2OK;
}
