/* cabin-cosim FMI glue: the FMI 2.0 and FMI 3.0 entry points for one model (co-simulation or
 * Model Exchange, as its variable table says).
 *
 * Compiled once per FMU with FMI_VERSION = 2 or 3 (from fmi_config.h, written by the build, or
 * -DFMI_VERSION). The model provides the functions of model_api.h; the generated model_vars.c
 * provides the variable table. This file owns the FMI state machine, the per-variable access
 * rules, range and NaN checks, integer time counting, the communication-step policy, resources,
 * the instantiation-token check and FMU-state snapshots.
 *
 * Statuses: a call that is refused before it changes anything (a communication step the FMU does
 * not take, a non-contiguous communication point) returns Discard and leaves the FMU as it was,
 * still in step mode (FMI 3.0 §2.2.3: "the FMU is in the same state as before the call, the
 * computation can continue"; FMI 2.0 fmi2DoStep: lastSuccessfulTime = the communication point,
 * and a new fmi2DoStep from it is accepted as after restoring the FMU state). Invalid values
 * (NaN, out of range, wrong causality) return Error without applying them. A model failure
 * inside a step (non-finite state) returns Error and only Reset, SetFMUState, Terminate and
 * FreeInstance remain.
 */
#ifndef FMI_VERSION
#include "fmi_config.h"
#endif

#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if FMI_VERSION == 2
#include "fmi2Functions.h"
#elif FMI_VERSION == 3
#include "fmi3Functions.h"
#else
#error "FMI_VERSION must be 2 or 3"
#endif

#include "model_api.h"

#define UNUSED(x) ((void)(x))
#define TOKEN_FILE "instantiationToken.txt"

/* Status codes: FMI 2 and FMI 3 use the same numbering (OK, Warning, Discard, Error, Fatal). */
enum { GS_OK = 0, GS_WARNING = 1, GS_DISCARD = 2, GS_ERROR = 3, GS_FATAL = 4 };

typedef enum {
    ST_INSTANTIATED = 1,
    ST_INIT = 2,
    ST_STEP = 4,   /* co-simulation step mode */
    ST_EVENT = 8,  /* Model Exchange event mode */
    ST_CONT = 16,  /* Model Exchange continuous-time mode */
    ST_TERMINATED = 32,
    ST_ERROR = 64
} GlueState;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
#define ST_CAN_GET (ST_INIT | ST_STEP | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
#define ST_CAN_SET (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_EVENT | ST_CONT)
#define ST_RUNNING (ST_STEP | ST_EVENT | ST_CONT)

typedef struct Instance {
    ModelContext ctx;
    char *name;
    char *resources;
    int logging_on;
    int model_ready; /* model_instantiate succeeded: model_free is due */
    GlueState st;
    int dirty;       /* inputs/parameters/states changed since outputs were last computed */
    /* integer time counting: time = base_time + n_base * h_sub */
    double base_time;
    unsigned long long n_base;
    double h_sub;
#if FMI_VERSION == 2
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
#else
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
#endif
} Instance;

/* Snapshot layout (also the serialized form): header, then ModelVars, then the model state.
 * The header publishes where the continuous state vector lives, so tools (and our tests) can
 * read and perturb states through Serialize/DeserializeFMUState. */
#define SNAP_MAGIC "CCOSIMS2"
typedef struct {
    char magic[8];
    uint64_t total_size;
    uint64_t vars_size;
    uint64_t state_size;
    uint64_t n_steps;
    double start_time;
    double time;
    uint64_t nx;
    uint64_t x_offset; /* byte offset of the continuous states from the start of the snapshot */
    int64_t glue_state;
    double base_time;
    uint64_t n_base;
    double h_sub;
} SnapHeader;

/* ------------------------------------------------------------------------------------------ */
/* logging */

static const char *state_name(GlueState st) {
    switch (st) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_STEP: return "StepMode";
    case ST_EVENT: return "EventMode";
    case ST_CONT: return "ContinuousTimeMode";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    }
    return "?";
}

static void glue_vlog(Instance *inst, int status, const char *category, const char *fmt, va_list ap) {
    char buf[1024];
    char *p;
    if (!inst || !inst->logger) return;
    if (status < GS_DISCARD && !inst->logging_on) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    /* FMI 2 loggers treat the message as a format string and '#' as a reference escape */
    for (p = buf; *p; p++) {
        if (*p == '%' || *p == '#') *p = '_';
    }
#if FMI_VERSION == 2
    inst->logger(inst->env, inst->name, (fmi2Status)status, category, buf);
#else
    inst->logger(inst->env, (fmi3Status)status, category, buf);
#endif
}

static void glue_log(Instance *inst, int status, const char *category, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    glue_vlog(inst, status, category, fmt, ap);
    va_end(ap);
}

void model_log_error(ModelContext *ctx, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    glue_vlog((Instance *)ctx->glue, GS_ERROR, "logStatusError", fmt, ap);
    va_end(ap);
}

void model_log_info(ModelContext *ctx, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    glue_vlog((Instance *)ctx->glue, GS_OK, "logEvents", fmt, ap);
    va_end(ap);
}

#define ERR(inst, ...) (glue_log((inst), GS_ERROR, "logStatusError", __VA_ARGS__), GS_ERROR)
/* a call refused before it changed anything */
#define REFUSE(inst, ...) (glue_log((inst), GS_DISCARD, "logStatusDiscard", __VA_ARGS__), GS_DISCARD)

static int check_state(Instance *inst, const char *fname, int mask) {
    if (!inst) return 0;
    if (!((int)inst->st & mask)) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s must not be called in state %s", fname,
                 state_name(inst->st));
        return 0;
    }
    return 1;
}

static int unsupported(Instance *inst, const char *fname) {
    return ERR(inst, "%s is not supported by this FMU (" MODEL_IDENTIFIER_STR ")", fname);
}

/* a failure of the model inside a step: only Reset, SetFMUState, Terminate and FreeInstance remain */
static int fail(Instance *inst) {
    inst->st = ST_ERROR;
    return GS_ERROR;
}

/* ------------------------------------------------------------------------------------------ */
/* resources and the instantiation token */

static int hexval(int c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* FMI 2 resource URI (file:///a/b, file:/a/b, file://localhost/a/b) or FMI 3 path -> "dir/" */
static char *resource_dir_of(const char *location, int is_uri) {
    const char *p = location;
    char *path, *q;
    if (!p || !*p) return NULL;
    if (is_uri) {
        if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
        else if (strncmp(p, "file:///", 8) == 0) p += 7;
        else if (strncmp(p, "file:/", 6) == 0) p += 5;
        if (p[0] == '/' && isalpha((unsigned char)p[1]) && p[2] == ':') p += 1; /* /C:/dir -> C:/dir */
    }
    path = (char *)malloc(strlen(p) + 2);
    if (!path) return NULL;
    for (q = path; *p; p++) {
        if (is_uri && *p == '%' && hexval(p[1]) >= 0 && hexval(p[2]) >= 0) {
            *q++ = (char)(hexval(p[1]) * 16 + hexval(p[2]));
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    *q = '\0';
    if (q > path && q[-1] != '/' && q[-1] != '\\') *q++ = '/', *q = '\0';
    return path;
}

/* 1 if the token is this FMU's (the build's, or the one in resources/instantiationToken.txt) */
static int token_matches(Instance *inst, const char *token, const char *fname) {
#if MODEL_TOKEN_IN_RESOURCES
    char expected[256] = "", *path;
    FILE *f;
    size_t n;
    if (!inst->resources) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: no resource location: cannot read " TOKEN_FILE, fname);
        return 0;
    }
    path = (char *)malloc(strlen(inst->resources) + sizeof TOKEN_FILE);
    if (!path) return 0;
    strcpy(path, inst->resources);
    strcat(path, TOKEN_FILE);
    f = fopen(path, "rb");
    if (f) {
        n = fread(expected, 1, sizeof expected - 1, f);
        expected[n] = '\0';
        fclose(f);
        while (n > 0 && isspace((unsigned char)expected[n - 1])) expected[--n] = '\0';
    }
    if (!f || !token || strcmp(token, expected) != 0) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: the instantiation token (GUID) %s does not match %s%s",
                 fname, token ? token : "(null)", path, f ? "" : " (not readable)");
        free(path);
        return 0;
    }
    free(path);
    return 1;
#else
    if (!token || strcmp(token, MODEL_TOKEN) != 0) {
        glue_log(inst, GS_ERROR, "logStatusError",
                 "%s: the instantiation token (GUID) %s does not match this binary's %s (rebuild the FMU)", fname,
                 token ? token : "(null)", MODEL_TOKEN);
        return 0;
    }
    return 1;
#endif
}

/* ------------------------------------------------------------------------------------------ */
/* instance lifecycle */

static void reset_instance(Instance *inst) {
    memset(&inst->ctx.v, 0, sizeof inst->ctx.v);
    model_vars_set_start(&inst->ctx.v);
    if (inst->ctx.state) memset(inst->ctx.state, 0, model_state_size());
    inst->ctx.start_time = 0.0;
    inst->ctx.time = 0.0;
    inst->ctx.n_steps = 0;
    inst->base_time = 0.0;
    inst->n_base = 0;
    inst->h_sub = 0.0;
    inst->st = ST_INSTANTIATED;
    inst->dirty = 1;
}

static int apply_model_data(Instance *inst) {
#if MODEL_HAS_INSTANTIATE
    if (model_instantiate(&inst->ctx) != 0) return GS_ERROR;
    inst->model_ready = 1;
#else
    UNUSED(inst);
#endif
    return GS_OK;
}

static void free_instance(Instance *inst) {
    if (!inst) return;
#if MODEL_HAS_INSTANTIATE
    if (inst->model_ready) model_free(&inst->ctx);
#endif
    free(inst->ctx.state);
    free(inst->resources);
    free(inst->name);
    free(inst);
}

/* A new instance with its logger; NULL (after logging why, when a logger exists) on failure. */
static Instance *new_instance(const char *name, int logging_on, const char *resource_location, int is_uri) {
    Instance *inst = (Instance *)calloc(1, sizeof(Instance));
    size_t n = strlen(name ? name : "") + 1;
    if (!inst) return NULL;
    inst->name = (char *)malloc(n);
    inst->ctx.state = calloc(1, model_state_size() > 0 ? model_state_size() : 1);
    if (!inst->name || !inst->ctx.state) {
        free_instance(inst);
        return NULL;
    }
    memcpy(inst->name, name ? name : "", n);
    inst->ctx.glue = inst;
    inst->logging_on = logging_on;
    inst->resources = resource_dir_of(resource_location, is_uri);
    inst->ctx.resource_dir = inst->resources;
    reset_instance(inst);
    return inst;
}

/* The checks of every Instantiate, once the logger is in place; frees and returns NULL on failure. */
static Instance *accept_instance(Instance *inst, int interface_ok, const char *token, const char *fname) {
    if (!inst) return NULL;
    if (!interface_ok) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: " MODEL_IDENTIFIER_STR " supports %s only", fname,
                 MODEL_HAS_CS ? "co-simulation" : "Model Exchange");
    } else if (token_matches(inst, token, fname) && apply_model_data(inst) == GS_OK) {
        return inst;
    }
    free_instance(inst);
    return NULL;
}

/* (Re)compute outputs when inputs, parameters or states changed. In initialization mode this runs
 * the model's initialization so that initial outputs reflect the current parameters and inputs. */
static int refresh(Instance *inst) {
    if (!inst->dirty) return GS_OK;
    if (inst->st == ST_INIT) {
        if (model_validate_parameters(&inst->ctx) != 0) return GS_ERROR;
        if (model_initialize(&inst->ctx) != 0) return GS_ERROR;
    }
    model_outputs(&inst->ctx);
    inst->dirty = 0;
    return GS_OK;
}

static int enter_init(Instance *inst, double start_time) {
    inst->ctx.start_time = start_time;
    inst->ctx.time = start_time;
    inst->ctx.n_steps = 0;
    inst->base_time = start_time;
    inst->n_base = 0;
    inst->h_sub = 0.0;
#if MODEL_HAS_INTERNAL_STEP
    {
        double h = MODEL_INTERNAL_STEP(&inst->ctx.v);
        if (!(h > 0.0) || !isfinite(h)) {
            return ERR(inst, "internal step '" MODEL_INTERNAL_STEP_NAME "' = %g s is not positive", h);
        }
    }
#endif
    inst->st = ST_INIT;
    inst->dirty = 1;
    return GS_OK;
}

static int exit_init(Instance *inst) {
    if (model_validate_parameters(&inst->ctx) != 0) return fail(inst);
#if MODEL_HAS_CS
    if (model_validate_inputs(&inst->ctx) != 0) return fail(inst);
#endif
    if (model_initialize(&inst->ctx) != 0) return fail(inst);
#if MODEL_HAS_EXIT_INIT
    if (model_exit_init(&inst->ctx) != 0) return fail(inst);
#endif
    model_outputs(&inst->ctx);
    inst->dirty = 0;
    inst->st = MODEL_HAS_CS ? ST_STEP : ST_EVENT; /* FMI 2/3 ME: exiting initialization enters event mode */
    return GS_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* co-simulation: one communication step */

#if MODEL_HAS_CS && MODEL_HAS_INTERNAL_STEP
/* n whole internal steps h and a last shorter substep `rest` (0 when dt is a multiple of h) */
static int split_step(Instance *inst, double dt, double h, long long *n, double *rest) {
    double k = floor(dt / h + 0.5);
    if (k >= 1.0 && fabs(k * h - dt) <= 1e-9 * dt) {
        *n = (long long)k;
        *rest = 0.0;
    } else {
        *n = (long long)floor(dt / h);
        *rest = dt - (double)*n * h;
        if (*rest <= 0.0) *rest = 0.0;
    }
#if MODEL_STEP_FIXED
    if (*n != 1 || *rest != 0.0) {
        return REFUSE(inst,
                      "communication step %.17g s refused: this FMU takes one sample per communication step "
                      "and accepts only steps equal to its parameter '" MODEL_INTERNAL_STEP_NAME "' = %.17g s "
                      "(canHandleVariableCommunicationStepSize = false; FMI 3 fixedInternalStepSize); "
                      "nothing was computed, step again with %.17g s",
                      dt, h, h);
    }
#else
    UNUSED(inst);
#endif
    return GS_OK;
}
#endif

static int do_step(Instance *inst, double t, double dt) {
#if MODEL_HAS_CS
    double h, rest = 0.0, tol_t;
    long long n, i;
    if (!(dt > 0.0) || !isfinite(dt)) {
        return REFUSE(inst, "communication step size %.17g s must be positive and finite", dt);
    }
#if MODEL_HAS_INTERNAL_STEP
    h = MODEL_INTERNAL_STEP(&inst->ctx.v);
    if (split_step(inst, dt, h, &n, &rest) != GS_OK) return GS_DISCARD;
#else
    h = dt;
    n = 1;
#endif
    tol_t = 1e-9 * (fabs(inst->ctx.time) > 1.0 ? fabs(inst->ctx.time) : 1.0) + 1e-6 * h;
    if (fabs(t - inst->ctx.time) > tol_t) {
        return REFUSE(inst,
                      "currentCommunicationPoint %.17g s does not match the FMU time %.17g s "
                      "(steps must be contiguous); nothing was computed",
                      t, inst->ctx.time);
    }
    if (model_validate_inputs(&inst->ctx) != 0) return GS_ERROR;
#if MODEL_HAS_BEGIN_STEP
    if (model_begin_step(&inst->ctx, dt) != 0) return fail(inst);
#endif
    if (h != inst->h_sub) { /* a new substep length: count from here */
        inst->base_time = inst->ctx.time;
        inst->n_base = 0;
        inst->h_sub = h;
    }
    for (i = 0; i < n; i++) {
        if (model_step(&inst->ctx, h) != 0) return fail(inst);
        inst->ctx.n_steps++;
        inst->n_base++;
        inst->ctx.time = inst->base_time + (double)inst->n_base * h;
    }
    if (rest > 0.0) { /* the last, shorter substep ends on the communication point */
        if (model_step(&inst->ctx, rest) != 0) return fail(inst);
        inst->ctx.n_steps++;
        inst->ctx.time = t + dt;
        inst->base_time = inst->ctx.time;
        inst->n_base = 0;
    }
    model_outputs(&inst->ctx);
    inst->dirty = 0;
    return GS_OK;
#else
    UNUSED(t); UNUSED(dt);
    return unsupported(inst, "doStep (Model Exchange FMU)");
#endif
}

/* ------------------------------------------------------------------------------------------ */
/* variable access */

/* The table row of vr (a dynamic output's is synthesized in *scratch) and where its value lives. */
static const ModelVarInfo *find_var(Instance *inst, unsigned vr, int type, const char *fname, ModelVarInfo *scratch,
                                    void **ptr) {
    const ModelVarInfo *info;
    if (vr >= 1 && vr <= MODEL_N_VARIABLES) {
        info = &model_var_info[vr - 1];
        *ptr = (char *)&inst->ctx.v + info->offset;
#if MODEL_HAS_DYNAMIC_OUTPUTS
    } else if (vr > MODEL_N_VARIABLES && vr - MODEL_N_VARIABLES <= model_dynamic_count(&inst->ctx)) {
        memset(scratch, 0, sizeof *scratch);
        scratch->vr = vr;
        scratch->name = "(an output)";
        scratch->type = MV_REAL;
        scratch->causality = MV_OUTPUT;
        scratch->variability = MV_CONTINUOUS;
        info = scratch;
        *ptr = model_dynamic_values(&inst->ctx) + (vr - MODEL_N_VARIABLES - 1);
#endif
    } else {
        UNUSED(scratch);
        glue_log(inst, GS_ERROR, "logStatusError", "%s: unknown value reference %u", fname, vr);
        return NULL;
    }
    if (info->type != type) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' (vr %u) has another type", fname,
                 info->name, vr);
        return NULL;
    }
    return info;
}

static int can_set(const Instance *inst, const ModelVarInfo *vi) {
    switch (inst->st) {
    case ST_INSTANTIATED:
    case ST_INIT: /* start values: parameters, inputs, states with initial exact */
        return vi->has_start && vi->variability != MV_CONSTANT;
    case ST_STEP:
    case ST_EVENT:
        return vi->causality == MV_INPUT || (vi->causality == MV_PARAMETER && vi->variability == MV_TUNABLE);
    case ST_CONT: /* discrete inputs change only in event mode */
        return vi->causality == MV_INPUT && vi->variability == MV_CONTINUOUS;
    default:
        return 0;
    }
}

static int check_settable(Instance *inst, const ModelVarInfo *vi, const char *fname) {
    if (!can_set(inst, vi)) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' (%s%s) cannot be set in state %s%s", fname,
                 vi->name, vi->variability == MV_DISCRETE ? "discrete " : "",
                 vi->causality == MV_PARAMETER ? "parameter" : vi->causality == MV_INPUT ? "input" : "calculated",
                 state_name(inst->st), inst->st == ST_CONT ? " (set discrete inputs in event mode)" : "");
        return 0;
    }
    return 1;
}

static int check_range(Instance *inst, const ModelVarInfo *vi, double value, const char *fname) {
    if (isnan(value)) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' set to NaN", fname, vi->name);
        return 0;
    }
    if (!isfinite(value)) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' set to a non-finite value", fname, vi->name);
        return 0;
    }
    if (vi->has_min && value < vi->min) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' = %.17g is below its minimum %.17g", fname,
                 vi->name, value, vi->min);
        return 0;
    }
    if (vi->has_max && value > vi->max) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' = %.17g is above its maximum %.17g", fname,
                 vi->name, value, vi->max);
        return 0;
    }
    return 1;
}

static int after_set(Instance *inst, int tunable_changed) {
    inst->dirty = 1;
    if (tunable_changed && (inst->st & ST_RUNNING)) {
        if (model_validate_parameters(&inst->ctx) != 0) return GS_ERROR;
    }
    return GS_OK;
}

static int get_begin(Instance *inst, size_t n, const void *vr, const void *value, const char *fname) {
    if (!check_state(inst, fname, ST_CAN_GET)) return GS_ERROR;
    if (n > 0 && (!vr || !value)) return ERR(inst, "%s: NULL argument", fname);
    return refresh(inst);
}

static int set_begin(Instance *inst, size_t n, const void *vr, const void *value, const char *fname) {
    if (!check_state(inst, fname, ST_CAN_SET)) return GS_ERROR;
    if (n > 0 && (!vr || !value)) return ERR(inst, "%s: NULL argument", fname);
    return GS_OK;
}

static int get_reals(Instance *inst, const unsigned *vr, size_t n, double *value, const char *fname) {
    size_t i;
    ModelVarInfo scratch;
    void *p;
    if (get_begin(inst, n, vr, value, fname) != GS_OK) return GS_ERROR;
    for (i = 0; i < n; i++) {
        if (vr[i] == 0) { value[i] = inst->ctx.time; continue; }
        if (!find_var(inst, vr[i], MV_REAL, fname, &scratch, &p)) return GS_ERROR;
        value[i] = *(const double *)p;
    }
    return GS_OK;
}

static int set_reals(Instance *inst, const unsigned *vr, size_t n, const double *value, const char *fname) {
    size_t i;
    int tunable = 0;
    ModelVarInfo scratch;
    const ModelVarInfo *vi;
    void *p;
    if (set_begin(inst, n, vr, value, fname) != GS_OK) return GS_ERROR;
    for (i = 0; i < n; i++) {
        vi = find_var(inst, vr[i], MV_REAL, fname, &scratch, &p);
        if (!vi || !check_settable(inst, vi, fname) || !check_range(inst, vi, value[i], fname)) {
            if (i > 0) after_set(inst, 0);
            return GS_ERROR;
        }
        *(double *)p = value[i];
        tunable |= vi->causality == MV_PARAMETER;
    }
    return after_set(inst, tunable);
}

static int get_ints(Instance *inst, const unsigned *vr, size_t n, int32_t *value, const char *fname) {
    size_t i;
    ModelVarInfo scratch;
    void *p;
    if (get_begin(inst, n, vr, value, fname) != GS_OK) return GS_ERROR;
    for (i = 0; i < n; i++) {
        if (!find_var(inst, vr[i], MV_INTEGER, fname, &scratch, &p)) return GS_ERROR;
        value[i] = *(const int32_t *)p;
    }
    return GS_OK;
}

static int set_ints(Instance *inst, const unsigned *vr, size_t n, const int32_t *value, const char *fname) {
    size_t i;
    int tunable = 0;
    ModelVarInfo scratch;
    const ModelVarInfo *vi;
    void *p;
    if (set_begin(inst, n, vr, value, fname) != GS_OK) return GS_ERROR;
    for (i = 0; i < n; i++) {
        vi = find_var(inst, vr[i], MV_INTEGER, fname, &scratch, &p);
        if (!vi || !check_settable(inst, vi, fname) || !check_range(inst, vi, (double)value[i], fname)) {
            if (i > 0) after_set(inst, 0);
            return GS_ERROR;
        }
        *(int32_t *)p = value[i];
        tunable |= vi->causality == MV_PARAMETER;
    }
    return after_set(inst, tunable);
}

static int get_bool_one(Instance *inst, unsigned vr, int *value, const char *fname) {
    ModelVarInfo scratch;
    void *p;
    if (!find_var(inst, vr, MV_BOOLEAN, fname, &scratch, &p)) return GS_ERROR;
    *value = *(const int *)p ? 1 : 0;
    return GS_OK;
}

static int set_bool_one(Instance *inst, unsigned vr, int value, int *tunable, const char *fname) {
    ModelVarInfo scratch;
    const ModelVarInfo *vi;
    void *p;
    vi = find_var(inst, vr, MV_BOOLEAN, fname, &scratch, &p);
    if (!vi || !check_settable(inst, vi, fname)) return GS_ERROR;
    *(int *)p = value ? 1 : 0;
    *tunable |= vi->causality == MV_PARAMETER;
    return GS_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* Model Exchange */

static int me_only(Instance *inst, const char *fname, int mask) {
    if (!MODEL_HAS_ME) return unsupported(inst, fname) == GS_OK;
    return check_state(inst, fname, mask);
}

static int me_set_time(Instance *inst, double t, const char *fname) {
    if (!me_only(inst, fname, ST_EVENT | ST_CONT)) return GS_ERROR;
    if (!isfinite(t)) return ERR(inst, "%s: time %g is not finite", fname, t);
    inst->ctx.time = t;
    inst->dirty = 1;
    return GS_OK;
}

/* which = 0: states, 1: derivatives, 2: event indicators; direction 0 get, 1 set */
static int me_vector(Instance *inst, int which, double *x, size_t n, int set, const char *fname) {
    const unsigned *vrs = NULL;
    size_t expected = which == 2 ? MODEL_N_EVENT_INDICATORS : MODEL_N_STATES, k;
    if (!me_only(inst, fname, set ? ST_CONT : ST_CAN_GET)) return GS_ERROR;
    if (n != expected) return ERR(inst, "%s: %lu values given, the FMU has %lu", fname, (unsigned long)n,
                                  (unsigned long)expected);
    if (n > 0 && !x) return ERR(inst, "%s: NULL argument", fname);
#if MODEL_N_STATES > 0
    if (which == 0) vrs = model_state_vrs;
    if (which == 1) vrs = model_derivative_vrs;
#endif
#if MODEL_N_EVENT_INDICATORS > 0
    if (which == 2) vrs = model_event_indicator_vrs;
#endif
    if (!set && refresh(inst) != GS_OK) return GS_ERROR;
    for (k = 0; k < n; k++) {
        double *p = (double *)((char *)&inst->ctx.v + model_var_info[vrs[k] - 1].offset);
        if (set) *p = x[k];
        else x[k] = *p;
    }
    if (set) inst->dirty = 1;
    return GS_OK;
}

static int me_nominals(Instance *inst, double *x, size_t n, const char *fname) {
    size_t k;
    if (!me_only(inst, fname, ST_CAN_GET)) return GS_ERROR;
    if (n != MODEL_N_STATES || (n > 0 && !x)) return ERR(inst, "%s: expected %d values", fname, MODEL_N_STATES);
    for (k = 0; k < n; k++) x[k] = 1.0;
    return GS_OK;
}

static int me_switch(Instance *inst, GlueState from, GlueState to, const char *fname) {
    if (!me_only(inst, fname, from)) return GS_ERROR;
    inst->st = to;
    return GS_OK;
}

static int me_event_update(Instance *inst, ModelEventInfo *ei, const char *fname) {
    memset(ei, 0, sizeof *ei);
    if (!me_only(inst, fname, ST_EVENT)) return GS_ERROR;
    if (refresh(inst) != GS_OK) return GS_ERROR;
#if MODEL_HAS_ME
    if (model_event_update(&inst->ctx, ei) != 0) return fail(inst);
#endif
    inst->dirty = 1;
    return GS_OK;
}

static int me_completed(Instance *inst, int *enter_event_mode, const char *fname) {
    *enter_event_mode = 0;
    if (!me_only(inst, fname, ST_CONT)) return GS_ERROR;
#if MODEL_HAS_COMPLETED_STEP
    if (refresh(inst) != GS_OK) return GS_ERROR;
    *enter_event_mode = model_completed_step(&inst->ctx) != 0;
    inst->dirty = 1;
#endif
    return GS_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* FMU state snapshots */

static size_t snap_size(void) {
    return sizeof(SnapHeader) + sizeof(ModelVars) + model_state_size();
}

static void snap_fill(Instance *inst, unsigned char *blob) {
    SnapHeader hd;
    size_t nx = 0;
    double *x = NULL;
#if MODEL_HAS_CS
    x = model_continuous_states(&inst->ctx, &nx);
#endif
    memset(&hd, 0, sizeof hd);
    memcpy(hd.magic, SNAP_MAGIC, 8);
    hd.total_size = snap_size();
    hd.vars_size = sizeof(ModelVars);
    hd.state_size = model_state_size();
    hd.n_steps = inst->ctx.n_steps;
    hd.start_time = inst->ctx.start_time;
    hd.time = inst->ctx.time;
    hd.nx = x ? nx : 0;
    hd.x_offset = x ? sizeof(SnapHeader) + sizeof(ModelVars) +
                          (uint64_t)((unsigned char *)x - (unsigned char *)inst->ctx.state)
                    : 0;
    hd.glue_state = (int64_t)inst->st;
    hd.base_time = inst->base_time;
    hd.n_base = inst->n_base;
    hd.h_sub = inst->h_sub;
    memcpy(blob, &hd, sizeof hd);
    memcpy(blob + sizeof hd, &inst->ctx.v, sizeof(ModelVars));
    memcpy(blob + sizeof hd + sizeof(ModelVars), inst->ctx.state, model_state_size());
}

static int snap_check(Instance *inst, const unsigned char *blob, size_t size, const char *fname) {
    SnapHeader hd;
    if (!blob || size < sizeof hd) return ERR(inst, "%s: FMU state is missing or too small", fname);
    memcpy(&hd, blob, sizeof hd);
    if (memcmp(hd.magic, SNAP_MAGIC, 8) != 0 || hd.total_size != snap_size() ||
        hd.vars_size != sizeof(ModelVars) || hd.state_size != model_state_size() || size != snap_size() ||
        !(hd.glue_state & ST_ANY)) {
        return ERR(inst, "%s: FMU state does not belong to this model build", fname);
    }
    return GS_OK;
}

static int snap_get(Instance *inst, void **state, const char *fname) {
    if (!check_state(inst, fname, ST_ANY)) return GS_ERROR;
    if (!state) return ERR(inst, "%s: NULL argument", fname);
    if (!*state) {
        *state = calloc(1, snap_size());
        if (!*state) return ERR(inst, "%s: out of memory", fname);
    }
    snap_fill(inst, (unsigned char *)*state);
    return GS_OK;
}

static int snap_set(Instance *inst, const void *state, const char *fname) {
    SnapHeader hd;
    const unsigned char *blob = (const unsigned char *)state;
    if (!check_state(inst, fname, ST_ANY)) return GS_ERROR;
    if (snap_check(inst, blob, state ? snap_size() : 0, fname) != GS_OK) return GS_ERROR;
    memcpy(&hd, blob, sizeof hd);
    memcpy(&inst->ctx.v, blob + sizeof hd, sizeof(ModelVars));
    memcpy(inst->ctx.state, blob + sizeof hd + sizeof(ModelVars), model_state_size());
    inst->ctx.n_steps = hd.n_steps;
    inst->ctx.start_time = hd.start_time;
    inst->ctx.time = hd.time;
    inst->base_time = hd.base_time;
    inst->n_base = hd.n_base;
    inst->h_sub = hd.h_sub;
    inst->st = (GlueState)hd.glue_state;
    inst->dirty = 1;
    if (inst->st & ST_RUNNING) {
        model_outputs(&inst->ctx);
        inst->dirty = 0;
    }
    return GS_OK;
}

static int snap_serialize(Instance *inst, const void *state, unsigned char *out, size_t size, const char *fname) {
    if (!check_state(inst, fname, ST_ANY)) return GS_ERROR;
    if (!out || size != snap_size()) return ERR(inst, "%s: buffer size must be %lu bytes", fname,
                                                (unsigned long)snap_size());
    if (snap_check(inst, (const unsigned char *)state, snap_size(), fname) != GS_OK) return GS_ERROR;
    memcpy(out, state, snap_size());
    return GS_OK;
}

static int snap_deserialize(Instance *inst, const unsigned char *in, size_t size, void **state, const char *fname) {
    if (!check_state(inst, fname, ST_ANY)) return GS_ERROR;
    if (!state) return ERR(inst, "%s: NULL argument", fname);
    if (snap_check(inst, in, size, fname) != GS_OK) return GS_ERROR;
    if (!*state) {
        *state = calloc(1, snap_size());
        if (!*state) return ERR(inst, "%s: out of memory", fname);
    }
    memcpy(*state, in, snap_size());
    return GS_OK;
}

static int do_reset(Instance *inst, const char *fname) {
    if (!check_state(inst, fname, ST_ANY)) return GS_ERROR;
    reset_instance(inst);
    if (apply_model_data(inst) != GS_OK) return fail(inst);
    return GS_OK;
}

static int do_terminate(Instance *inst, const char *fname) {
    if (!check_state(inst, fname, ST_RUNNING | ST_ERROR)) return GS_ERROR;
    inst->st = ST_TERMINATED;
    return GS_OK;
}

static int do_exit_init(Instance *inst, const char *fname) {
    if (!check_state(inst, fname, ST_INIT)) return GS_ERROR;
    return exit_init(inst);
}

/* ========================================================================================== */
#if FMI_VERSION == 2

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *inst = (Instance *)c;
    UNUSED(nCategories);
    UNUSED(categories);
    if (!inst) return fmi2Error;
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst;
    int interface_ok = fmuType == fmi2CoSimulation ? MODEL_HAS_CS : MODEL_HAS_ME;
    UNUSED(visible);
    if (!functions || !functions->logger) return NULL;
    inst = new_instance(instanceName, loggingOn ? 1 : 0, fmuResourceLocation, 1);
    if (!inst) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: out of memory");
        return NULL;
    }
    inst->logger = functions->logger;
    inst->env = functions->componentEnvironment;
    return (fmi2Component)accept_instance(inst, interface_ok, fmuGUID, "fmi2Instantiate");
}

void fmi2FreeInstance(fmi2Component c) { free_instance((Instance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    UNUSED(toleranceDefined); UNUSED(tolerance); UNUSED(stopTimeDefined); UNUSED(stopTime);
    if (!check_state(inst, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    inst->ctx.start_time = startTime;
    inst->ctx.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!check_state(inst, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    return (fmi2Status)enter_init(inst, inst->ctx.start_time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return (fmi2Status)do_exit_init((Instance *)c, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) { return (fmi2Status)do_terminate((Instance *)c, "fmi2Terminate"); }

fmi2Status fmi2Reset(fmi2Component c) { return (fmi2Status)do_reset((Instance *)c, "fmi2Reset"); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return (fmi2Status)get_reals((Instance *)c, vr, nvr, value, "fmi2GetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return (fmi2Status)get_ints((Instance *)c, vr, nvr, (int32_t *)value, "fmi2GetInteger");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (get_begin(inst, nvr, vr, value, "fmi2GetBoolean") != GS_OK) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        int b;
        if (get_bool_one(inst, vr[i], &b, "fmi2GetBoolean") != GS_OK) return fmi2Error;
        value[i] = b ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *inst = (Instance *)c;
    UNUSED(vr); UNUSED(value);
    if (!check_state(inst, "fmi2GetString", ST_CAN_GET)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)ERR(inst, "fmi2GetString: this model has no String variables");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return (fmi2Status)set_reals((Instance *)c, vr, nvr, value, "fmi2SetReal");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return (fmi2Status)set_ints((Instance *)c, vr, nvr, (const int32_t *)value, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    int tunable = 0;
    if (set_begin(inst, nvr, vr, value, "fmi2SetBoolean") != GS_OK) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (set_bool_one(inst, vr[i], value[i], &tunable, "fmi2SetBoolean") != GS_OK) return fmi2Error;
    }
    return (fmi2Status)after_set(inst, tunable);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *inst = (Instance *)c;
    UNUSED(vr); UNUSED(value);
    if (!check_state(inst, "fmi2SetString", ST_CAN_SET)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)ERR(inst, "fmi2SetString: this model has no String variables");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return (fmi2Status)snap_get((Instance *)c, FMUstate, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return (fmi2Status)snap_set((Instance *)c, FMUstate, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    UNUSED(c);
    if (FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    UNUSED(FMUstate);
    if (!c || !size) return fmi2Error;
    *size = snap_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    return (fmi2Status)snap_serialize((Instance *)c, FMUstate, (unsigned char *)serializedState, size,
                                      "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    return (fmi2Status)snap_deserialize((Instance *)c, (const unsigned char *)serializedState, size, FMUstate,
                                        "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    UNUSED(vUnknown_ref); UNUSED(nUnknown); UNUSED(vKnown_ref); UNUSED(nKnown); UNUSED(dvKnown); UNUSED(dvUnknown);
    return (fmi2Status)unsupported((Instance *)c, "fmi2GetDirectionalDerivative");
}

/* -- co-simulation -- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    UNUSED(vr); UNUSED(order); UNUSED(value);
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)unsupported((Instance *)c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    UNUSED(vr); UNUSED(order); UNUSED(value);
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)unsupported((Instance *)c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    if (!check_state(inst, "fmi2DoStep", ST_STEP)) return fmi2Error;
    return (fmi2Status)do_step(inst, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return (fmi2Status)unsupported((Instance *)c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Instance *inst = (Instance *)c;
    if (inst && value && s == fmi2DoStepStatus) { /* never asynchronous: the last step is done */
        *value = fmi2OK;
        return fmi2OK;
    }
    return (fmi2Status)unsupported(inst, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (inst && value && s == fmi2LastSuccessfulTime) {
        *value = inst->ctx.time;
        return fmi2OK;
    }
    return (fmi2Status)unsupported(inst, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    UNUSED(s); UNUSED(value);
    return (fmi2Status)unsupported((Instance *)c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = (Instance *)c;
    if (inst && value && s == fmi2Terminated) { /* a Discard from fmi2DoStep is never a request to end */
        *value = fmi2False;
        return fmi2OK;
    }
    return (fmi2Status)unsupported(inst, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    UNUSED(s); UNUSED(value);
    return (fmi2Status)unsupported((Instance *)c, "fmi2GetStringStatus");
}

/* -- Model Exchange -- */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    return (fmi2Status)me_switch((Instance *)c, ST_CONT, ST_EVENT, "fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    ModelEventInfo ei;
    int status;
    if (!eventInfo) return (fmi2Status)ERR((Instance *)c, "fmi2NewDiscreteStates: NULL argument");
    status = me_event_update((Instance *)c, &ei, "fmi2NewDiscreteStates");
    eventInfo->newDiscreteStatesNeeded = ei.discrete_states_need_update ? fmi2True : fmi2False;
    eventInfo->terminateSimulation = ei.terminate_simulation ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = ei.values_of_continuous_states_changed ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = ei.next_event_time_defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = ei.next_event_time;
    return (fmi2Status)status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return (fmi2Status)me_switch((Instance *)c, ST_EVENT, ST_CONT, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    int enter = 0, status;
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    if (!enterEventMode || !terminateSimulation)
        return (fmi2Status)ERR((Instance *)c, "fmi2CompletedIntegratorStep: NULL argument");
    status = me_completed((Instance *)c, &enter, "fmi2CompletedIntegratorStep");
    *enterEventMode = enter ? fmi2True : fmi2False;
    *terminateSimulation = fmi2False;
    return (fmi2Status)status;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    return (fmi2Status)me_set_time((Instance *)c, time, "fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    return (fmi2Status)me_vector((Instance *)c, 0, (double *)x, nx, 1, "fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    return (fmi2Status)me_vector((Instance *)c, 1, derivatives, nx, 0, "fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    return (fmi2Status)me_vector((Instance *)c, 2, eventIndicators, ni, 0, "fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    return (fmi2Status)me_vector((Instance *)c, 0, x, nx, 0, "fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    return (fmi2Status)me_nominals((Instance *)c, x_nominal, nx, "fmi2GetNominalsOfContinuousStates");
}

/* ========================================================================================== */
#else /* FMI_VERSION == 3 */

#define NO_TYPE_GET(fname, T)                                                                      \
    fmi3Status fname(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[],  \
                     size_t nValues) {                                                             \
        UNUSED(vr); UNUSED(values); UNUSED(nValues);                                               \
        if (!check_state((Instance *)instance, #fname, ST_CAN_GET)) return fmi3Error;             \
        if (nvr == 0) return fmi3OK;                                                               \
        return (fmi3Status)ERR((Instance *)instance, #fname ": this model has no such variables"); \
    }
#define NO_TYPE_SET(fname, T)                                                                      \
    fmi3Status fname(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,             \
                     const T values[], size_t nValues) {                                           \
        UNUSED(vr); UNUSED(values); UNUSED(nValues);                                               \
        if (!check_state((Instance *)instance, #fname, ST_CAN_SET)) return fmi3Error;             \
        if (nvr == 0) return fmi3OK;                                                               \
        return (fmi3Status)ERR((Instance *)instance, #fname ": this model has no such variables"); \
    }
#define UNSUPPORTED3(call) return (fmi3Status)unsupported((Instance *)instance, call)

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Instance *inst = (Instance *)instance;
    UNUSED(nCategories);
    UNUSED(categories);
    if (!inst) return fmi3Error;
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

static fmi3Instance instantiate3(fmi3String name, fmi3String token, fmi3String resourcePath, fmi3Boolean loggingOn,
                                 fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage, int interface_ok,
                                 const char *fname) {
    Instance *inst = new_instance(name, loggingOn ? 1 : 0, resourcePath, 0);
    if (!inst) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "out of memory");
        return NULL;
    }
    inst->logger = logMessage;
    inst->env = env;
    return (fmi3Instance)accept_instance(inst, interface_ok, token, fname);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    UNUSED(visible);
    return instantiate3(instanceName, instantiationToken, resourcePath, loggingOn, instanceEnvironment, logMessage,
                        MODEL_HAS_ME, "fmi3InstantiateModelExchange");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    UNUSED(visible); UNUSED(earlyReturnAllowed); UNUSED(requiredIntermediateVariables);
    UNUSED(nRequiredIntermediateVariables); UNUSED(intermediateUpdate);
    if (eventModeUsed && MODEL_HAS_CS) {
        if (logMessage) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode=false)");
        }
        return NULL;
    }
    return instantiate3(instanceName, instantiationToken, resourcePath, loggingOn, instanceEnvironment, logMessage,
                        MODEL_HAS_CS, "fmi3InstantiateCoSimulation");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    UNUSED(instanceName); UNUSED(instantiationToken); UNUSED(resourcePath); UNUSED(visible);
    UNUSED(loggingOn); UNUSED(clockUpdate); UNUSED(lockPreemption); UNUSED(unlockPreemption);
    if (logMessage) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: " MODEL_IDENTIFIER_STR " does not support scheduled execution");
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free_instance((Instance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *inst = (Instance *)instance;
    UNUSED(toleranceDefined); UNUSED(tolerance); UNUSED(stopTimeDefined); UNUSED(stopTime);
    if (!check_state(inst, "fmi3EnterInitializationMode", ST_INSTANTIATED)) return fmi3Error;
    return (fmi3Status)enter_init(inst, startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return (fmi3Status)do_exit_init((Instance *)instance, "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return (fmi3Status)me_switch((Instance *)instance, ST_CONT, ST_EVENT, "fmi3EnterEventMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return (fmi3Status)do_terminate((Instance *)instance, "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance instance) { return (fmi3Status)do_reset((Instance *)instance, "fmi3Reset"); }

NO_TYPE_GET(fmi3GetFloat32, fmi3Float32)
NO_TYPE_GET(fmi3GetInt8, fmi3Int8)
NO_TYPE_GET(fmi3GetUInt8, fmi3UInt8)
NO_TYPE_GET(fmi3GetInt16, fmi3Int16)
NO_TYPE_GET(fmi3GetUInt16, fmi3UInt16)
NO_TYPE_GET(fmi3GetUInt32, fmi3UInt32)
NO_TYPE_GET(fmi3GetInt64, fmi3Int64)
NO_TYPE_GET(fmi3GetUInt64, fmi3UInt64)
NO_TYPE_GET(fmi3GetString, fmi3String)
NO_TYPE_SET(fmi3SetFloat32, fmi3Float32)
NO_TYPE_SET(fmi3SetInt8, fmi3Int8)
NO_TYPE_SET(fmi3SetUInt8, fmi3UInt8)
NO_TYPE_SET(fmi3SetInt16, fmi3Int16)
NO_TYPE_SET(fmi3SetUInt16, fmi3UInt16)
NO_TYPE_SET(fmi3SetUInt32, fmi3UInt32)
NO_TYPE_SET(fmi3SetInt64, fmi3Int64)
NO_TYPE_SET(fmi3SetUInt64, fmi3UInt64)
NO_TYPE_SET(fmi3SetString, fmi3String)

static int counts_match(Instance *inst, size_t nvr, size_t nValues, const char *fname) {
    if (inst && nValues != nvr) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: nValues (%lu) must equal nValueReferences (%lu): this "
                 "model has no array variables", fname, (unsigned long)nValues, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    if (!counts_match((Instance *)instance, nvr, nValues, "fmi3GetFloat64")) return fmi3Error;
    return (fmi3Status)get_reals((Instance *)instance, vr, nvr, values, "fmi3GetFloat64");
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    if (!counts_match((Instance *)instance, nvr, nValues, "fmi3SetFloat64")) return fmi3Error;
    return (fmi3Status)set_reals((Instance *)instance, vr, nvr, values, "fmi3SetFloat64");
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    if (!counts_match((Instance *)instance, nvr, nValues, "fmi3GetInt32")) return fmi3Error;
    return (fmi3Status)get_ints((Instance *)instance, vr, nvr, values, "fmi3GetInt32");
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    if (!counts_match((Instance *)instance, nvr, nValues, "fmi3SetInt32")) return fmi3Error;
    return (fmi3Status)set_ints((Instance *)instance, vr, nvr, values, "fmi3SetInt32");
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t i;
    if (!counts_match(inst, nvr, nValues, "fmi3GetBoolean")) return fmi3Error;
    if (get_begin(inst, nvr, vr, values, "fmi3GetBoolean") != GS_OK) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        int b;
        if (get_bool_one(inst, vr[i], &b, "fmi3GetBoolean") != GS_OK) return fmi3Error;
        values[i] = b ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t i;
    int tunable = 0;
    if (!counts_match(inst, nvr, nValues, "fmi3SetBoolean")) return fmi3Error;
    if (set_begin(inst, nvr, vr, values, "fmi3SetBoolean") != GS_OK) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (set_bool_one(inst, vr[i], values[i] ? 1 : 0, &tunable, "fmi3SetBoolean") != GS_OK) return fmi3Error;
    }
    return (fmi3Status)after_set(inst, tunable);
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    UNUSED(vr); UNUSED(valueSizes); UNUSED(values); UNUSED(nValues);
    if (nvr == 0) return fmi3OK;
    UNSUPPORTED3("fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    UNUSED(vr); UNUSED(valueSizes); UNUSED(values); UNUSED(nValues);
    if (nvr == 0) return fmi3OK;
    UNSUPPORTED3("fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    UNUSED(vr); UNUSED(values);
    if (nvr == 0) return fmi3OK;
    UNSUPPORTED3("fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    UNUSED(vr); UNUSED(values);
    if (nvr == 0) return fmi3OK;
    UNSUPPORTED3("fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    UNUSED(valueReference); UNUSED(nDependencies);
    UNSUPPORTED3("fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    UNUSED(dependent); UNUSED(elementIndicesOfDependent); UNUSED(independents);
    UNUSED(elementIndicesOfIndependents); UNUSED(dependencyKinds); UNUSED(nDependencies);
    UNSUPPORTED3("fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)snap_get((Instance *)instance, FMUState, "fmi3GetFMUState");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return (fmi3Status)snap_set((Instance *)instance, FMUState, "fmi3SetFMUState");
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    UNUSED(instance);
    if (FMUState) {
        free(*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    UNUSED(FMUState);
    if (!instance || !size) return fmi3Error;
    *size = snap_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    return (fmi3Status)snap_serialize((Instance *)instance, FMUState, (unsigned char *)serializedState, size,
                                      "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    return (fmi3Status)snap_deserialize((Instance *)instance, (const unsigned char *)serializedState, size, FMUState,
                                        "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    UNUSED(unknowns); UNUSED(nUnknowns); UNUSED(knowns); UNUSED(nKnowns); UNUSED(seed);
    UNUSED(nSeed); UNUSED(sensitivity); UNUSED(nSensitivity);
    UNSUPPORTED3("fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    UNUSED(unknowns); UNUSED(nUnknowns); UNUSED(knowns); UNUSED(nKnowns); UNUSED(seed);
    UNUSED(nSeed); UNUSED(sensitivity); UNUSED(nSensitivity);
    UNSUPPORTED3("fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { UNSUPPORTED3("fmi3EnterConfigurationMode"); }

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { UNSUPPORTED3("fmi3ExitConfigurationMode"); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(intervals); UNUSED(qualifiers);
    UNSUPPORTED3("fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions); UNUSED(qualifiers);
    UNSUPPORTED3("fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(shifts);
    UNSUPPORTED3("fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    UNSUPPORTED3("fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(intervals);
    UNSUPPORTED3("fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    UNSUPPORTED3("fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(shifts);
    UNSUPPORTED3("fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    UNSUPPORTED3("fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { UNSUPPORTED3("fmi3EvaluateDiscreteStates"); }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    ModelEventInfo ei;
    int status;
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return (fmi3Status)ERR((Instance *)instance, "fmi3UpdateDiscreteStates: NULL argument");
    status = me_event_update((Instance *)instance, &ei, "fmi3UpdateDiscreteStates");
    *discreteStatesNeedUpdate = ei.discrete_states_need_update ? fmi3True : fmi3False;
    *terminateSimulation = ei.terminate_simulation ? fmi3True : fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = ei.values_of_continuous_states_changed ? fmi3True : fmi3False;
    *nextEventTimeDefined = ei.next_event_time_defined ? fmi3True : fmi3False;
    *nextEventTime = ei.next_event_time;
    return (fmi3Status)status;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return (fmi3Status)me_switch((Instance *)instance, ST_EVENT, ST_CONT, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    int enter = 0, status;
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    if (!enterEventMode || !terminateSimulation)
        return (fmi3Status)ERR((Instance *)instance, "fmi3CompletedIntegratorStep: NULL argument");
    status = me_completed((Instance *)instance, &enter, "fmi3CompletedIntegratorStep");
    *enterEventMode = enter ? fmi3True : fmi3False;
    *terminateSimulation = fmi3False;
    return (fmi3Status)status;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    return (fmi3Status)me_set_time((Instance *)instance, time, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    return (fmi3Status)me_vector((Instance *)instance, 0, (double *)continuousStates, nContinuousStates, 1,
                                 "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    return (fmi3Status)me_vector((Instance *)instance, 1, derivatives, nContinuousStates, 0,
                                 "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    return (fmi3Status)me_vector((Instance *)instance, 2, eventIndicators, nEventIndicators, 0,
                                 "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    return (fmi3Status)me_vector((Instance *)instance, 0, continuousStates, nContinuousStates, 0,
                                 "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    return (fmi3Status)me_nominals((Instance *)instance, nominals, nContinuousStates,
                                   "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    if (!instance || !nEventIndicators) return fmi3Error;
    *nEventIndicators = MODEL_N_EVENT_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    if (!instance || !nContinuousStates) return fmi3Error;
    *nContinuousStates = MODEL_N_STATES;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { UNSUPPORTED3("fmi3EnterStepMode"); }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    UNUSED(vr); UNUSED(orders); UNUSED(values); UNUSED(nValues);
    if (nvr == 0) return fmi3OK;
    UNSUPPORTED3("fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *inst = (Instance *)instance;
    int status;
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (!check_state(inst, "fmi3DoStep", ST_STEP)) return fmi3Error;
    status = do_step(inst, currentCommunicationPoint, communicationStepSize);
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->ctx.time;
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    UNUSED(clockReference); UNUSED(activationTime);
    UNSUPPORTED3("fmi3ActivateModelPartition");
}

#endif /* FMI_VERSION */
