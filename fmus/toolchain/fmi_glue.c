/* cabin-cosim FMI glue: FMI 2.0 and FMI 3.0 co-simulation entry points for one model.
 *
 * Compiled once per FMU with FMI_VERSION = 2 or 3 (from fmi_config.h, written by the build, or
 * -DFMI_VERSION). The model provides the functions of model_api.h; the generated model_vars.c
 * provides the variable table. This file owns the FMI state machine, the per-variable access
 * rules, range and NaN checks, integer time counting and FMU-state snapshots.
 */
#ifndef FMI_VERSION
#include "fmi_config.h"
#endif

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

/* Status codes: FMI 2 and FMI 3 use the same numbering (OK, Warning, Discard, Error, Fatal). */
enum { GS_OK = 0, GS_WARNING = 1, GS_DISCARD = 2, GS_ERROR = 3, GS_FATAL = 4 };

typedef enum {
    ST_INSTANTIATED = 1,
    ST_INIT = 2,
    ST_STEP = 4,
    ST_TERMINATED = 8,
    ST_ERROR = 16
} GlueState;

#define ST_ANY (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define ST_CAN_GET (ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

typedef struct Instance {
    ModelContext ctx;
    char *name;
    int logging_on;
    GlueState st;
    int dirty; /* inputs/parameters changed since outputs were last computed */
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
#define SNAP_MAGIC "CCOSIMS1"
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
    int64_t reserved;
} SnapHeader;

/* ------------------------------------------------------------------------------------------ */
/* logging */

static const char *state_name(GlueState st) {
    switch (st) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_STEP: return "StepMode";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    }
    return "?";
}

static void glue_vlog(Instance *inst, int status, const char *category, const char *fmt, va_list ap) {
    char buf[1024];
    char *p;
    if (!inst || !inst->logger) return;
    if (status < GS_ERROR && !inst->logging_on) return;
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

static int check_state(Instance *inst, const char *fname, int mask) {
    if (!inst) return 0;
    if (!((int)inst->st & mask)) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s must not be called in state %s", fname,
                 state_name(inst->st));
        return 0;
    }
    return 1;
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
    inst->st = ST_INSTANTIATED;
    inst->dirty = 1;
}

static Instance *new_instance(const char *name, int logging_on) {
    Instance *inst = (Instance *)calloc(1, sizeof(Instance));
    size_t n;
    if (!inst) return NULL;
    n = strlen(name ? name : "") + 1;
    inst->name = (char *)malloc(n);
    inst->ctx.state = calloc(1, model_state_size() > 0 ? model_state_size() : 1);
    if (!inst->name || !inst->ctx.state) {
        free(inst->name);
        free(inst->ctx.state);
        free(inst);
        return NULL;
    }
    memcpy(inst->name, name ? name : "", n);
    inst->ctx.glue = inst;
    inst->logging_on = logging_on;
    reset_instance(inst);
    return inst;
}

static void free_instance(Instance *inst) {
    if (!inst) return;
    free(inst->ctx.state);
    free(inst->name);
    free(inst);
}

/* (Re)compute outputs when inputs or parameters changed. In initialization mode this runs the
 * model's initialization so that initial outputs reflect the current parameters and inputs. */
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
    double h;
    inst->ctx.start_time = start_time;
    inst->ctx.time = start_time;
    inst->ctx.n_steps = 0;
    h = model_internal_step(&inst->ctx);
    if (!(h > 0.0) || !isfinite(h)) {
        return ERR(inst, "internal step %g s is not positive; check the model's step parameter", h);
    }
    inst->st = ST_INIT;
    inst->dirty = 1;
    return GS_OK;
}

static int exit_init(Instance *inst) {
    if (model_validate_parameters(&inst->ctx) != 0) { inst->st = ST_ERROR; return GS_ERROR; }
    if (model_validate_inputs(&inst->ctx) != 0) { inst->st = ST_ERROR; return GS_ERROR; }
    if (model_initialize(&inst->ctx) != 0) { inst->st = ST_ERROR; return GS_ERROR; }
#if MODEL_HAS_EXIT_INIT
    if (model_exit_init(&inst->ctx) != 0) { inst->st = ST_ERROR; return GS_ERROR; }
#endif
    model_outputs(&inst->ctx);
    inst->dirty = 0;
    inst->st = ST_STEP;
    return GS_OK;
}

static int do_step(Instance *inst, double t, double dt) {
    double h = model_internal_step(&inst->ctx);
    double tol_t;
    long long n, i;
    if (!(dt > 0.0) || !isfinite(dt)) {
        return ERR(inst, "communication step size %.17g s must be positive and finite", dt);
    }
    n = (long long)(dt / h + 0.5);
    if (n < 1 || fabs((double)n * h - dt) > 1e-9 * dt) {
        return ERR(inst,
                   "communication step %.17g s is not an integer multiple of the internal step "
                   "%.17g s; use a step of k * %.17g s",
                   dt, h, h);
    }
    tol_t = 1e-9 * (fabs(inst->ctx.time) > 1.0 ? fabs(inst->ctx.time) : 1.0) + 1e-6 * h;
    if (fabs(t - inst->ctx.time) > tol_t) {
        return ERR(inst,
                   "currentCommunicationPoint %.17g s does not match the FMU time %.17g s "
                   "(steps must be contiguous)",
                   t, inst->ctx.time);
    }
    if (model_validate_inputs(&inst->ctx) != 0) return GS_ERROR;
#if MODEL_HAS_BEGIN_STEP
    if (model_begin_step(&inst->ctx, dt) != 0) {
        inst->st = ST_ERROR;
        return GS_ERROR;
    }
#endif
    for (i = 0; i < n; i++) {
        if (model_step(&inst->ctx, h) != 0) {
            inst->st = ST_ERROR;
            return GS_ERROR;
        }
        inst->ctx.n_steps++;
        inst->ctx.time = inst->ctx.start_time + (double)inst->ctx.n_steps * h;
    }
    model_outputs(&inst->ctx);
    inst->dirty = 0;
    return GS_OK;
}

/* ------------------------------------------------------------------------------------------ */
/* variable access */

static const ModelVarInfo *find_var(Instance *inst, unsigned vr, int type, const char *fname) {
    const ModelVarInfo *vi;
    if (vr < 1 || vr > MODEL_N_VARIABLES) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: unknown value reference %u", fname, vr);
        return NULL;
    }
    vi = &model_var_info[vr - 1];
    if (vi->type != type) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' (vr %u) has another type",
                 fname, vi->name, vr);
        return NULL;
    }
    return vi;
}

static int can_set(const Instance *inst, const ModelVarInfo *vi) {
    switch (inst->st) {
    case ST_INSTANTIATED:
    case ST_INIT:
        return vi->causality == MV_PARAMETER || vi->causality == MV_INPUT;
    case ST_STEP:
        return vi->causality == MV_INPUT ||
               (vi->causality == MV_PARAMETER && vi->variability == MV_TUNABLE);
    default:
        return 0;
    }
}

static int check_settable(Instance *inst, const ModelVarInfo *vi, const char *fname) {
    if (!can_set(inst, vi)) {
        glue_log(inst, GS_ERROR, "logStatusError",
                 "%s: variable '%s' (%s) cannot be set in state %s", fname, vi->name,
                 vi->causality == MV_PARAMETER ? "parameter" :
                 vi->causality == MV_INPUT ? "input" : "output or calculated",
                 state_name(inst->st));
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
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' set to a non-finite value",
                 fname, vi->name);
        return 0;
    }
    if (vi->has_min && value < vi->min) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' = %.17g is below its minimum %.17g",
                 fname, vi->name, value, vi->min);
        return 0;
    }
    if (vi->has_max && value > vi->max) {
        glue_log(inst, GS_ERROR, "logStatusError", "%s: variable '%s' = %.17g is above its maximum %.17g",
                 fname, vi->name, value, vi->max);
        return 0;
    }
    return 1;
}

static void *var_ptr(Instance *inst, const ModelVarInfo *vi) {
    return (char *)&inst->ctx.v + vi->offset;
}

static int after_set(Instance *inst, int tunable_changed) {
    inst->dirty = 1;
    if (tunable_changed && inst->st == ST_STEP) {
        if (model_validate_parameters(&inst->ctx) != 0) return GS_ERROR;
    }
    return GS_OK;
}

static int get_reals(Instance *inst, const unsigned *vr, size_t n, double *value, const char *fname) {
    size_t i;
    if (!check_state(inst, fname, ST_CAN_GET)) return GS_ERROR;
    if (n > 0 && (!vr || !value)) return ERR(inst, "%s: NULL argument", fname);
    if (refresh(inst) != GS_OK) return GS_ERROR;
    for (i = 0; i < n; i++) {
        const ModelVarInfo *vi;
        if (vr[i] == 0) { value[i] = inst->ctx.time; continue; }
        vi = find_var(inst, vr[i], MV_REAL, fname);
        if (!vi) return GS_ERROR;
        value[i] = *(const double *)var_ptr(inst, vi);
    }
    return GS_OK;
}

static int set_reals(Instance *inst, const unsigned *vr, size_t n, const double *value, const char *fname) {
    size_t i;
    int tunable = 0;
    if (!check_state(inst, fname, ST_INSTANTIATED | ST_INIT | ST_STEP)) return GS_ERROR;
    if (n > 0 && (!vr || !value)) return ERR(inst, "%s: NULL argument", fname);
    for (i = 0; i < n; i++) {
        const ModelVarInfo *vi = find_var(inst, vr[i], MV_REAL, fname);
        if (!vi || !check_settable(inst, vi, fname) || !check_range(inst, vi, value[i], fname)) {
            if (i > 0) after_set(inst, 0);
            return GS_ERROR;
        }
        *(double *)var_ptr(inst, vi) = value[i];
        tunable |= vi->causality == MV_PARAMETER;
    }
    return after_set(inst, tunable);
}

static int get_ints(Instance *inst, const unsigned *vr, size_t n, int32_t *value, const char *fname) {
    size_t i;
    if (!check_state(inst, fname, ST_CAN_GET)) return GS_ERROR;
    if (n > 0 && (!vr || !value)) return ERR(inst, "%s: NULL argument", fname);
    if (refresh(inst) != GS_OK) return GS_ERROR;
    for (i = 0; i < n; i++) {
        const ModelVarInfo *vi = find_var(inst, vr[i], MV_INTEGER, fname);
        if (!vi) return GS_ERROR;
        value[i] = *(const int32_t *)var_ptr(inst, vi);
    }
    return GS_OK;
}

static int set_ints(Instance *inst, const unsigned *vr, size_t n, const int32_t *value, const char *fname) {
    size_t i;
    int tunable = 0;
    if (!check_state(inst, fname, ST_INSTANTIATED | ST_INIT | ST_STEP)) return GS_ERROR;
    if (n > 0 && (!vr || !value)) return ERR(inst, "%s: NULL argument", fname);
    for (i = 0; i < n; i++) {
        const ModelVarInfo *vi = find_var(inst, vr[i], MV_INTEGER, fname);
        if (!vi || !check_settable(inst, vi, fname) || !check_range(inst, vi, (double)value[i], fname)) {
            if (i > 0) after_set(inst, 0);
            return GS_ERROR;
        }
        *(int32_t *)var_ptr(inst, vi) = value[i];
        tunable |= vi->causality == MV_PARAMETER;
    }
    return after_set(inst, tunable);
}

#if FMI_VERSION == 2
static int get_bools(Instance *inst, const unsigned *vr, size_t n, int *value, size_t stride_bytes,
                     const char *fname) {
    size_t i;
    if (!check_state(inst, fname, ST_CAN_GET)) return GS_ERROR;
    if (n > 0 && (!vr || !value)) return ERR(inst, "%s: NULL argument", fname);
    if (refresh(inst) != GS_OK) return GS_ERROR;
    UNUSED(stride_bytes);
    for (i = 0; i < n; i++) {
        const ModelVarInfo *vi = find_var(inst, vr[i], MV_BOOLEAN, fname);
        if (!vi) return GS_ERROR;
        value[i] = *(const int *)var_ptr(inst, vi) ? 1 : 0;
    }
    return GS_OK;
}
#endif

static int set_bool_one(Instance *inst, unsigned vr, int value, int *tunable, const char *fname) {
    const ModelVarInfo *vi = find_var(inst, vr, MV_BOOLEAN, fname);
    if (!vi || !check_settable(inst, vi, fname)) return GS_ERROR;
    *(int *)var_ptr(inst, vi) = value ? 1 : 0;
    *tunable |= vi->causality == MV_PARAMETER;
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
    double *x = model_continuous_states(&inst->ctx, &nx);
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
    memcpy(blob, &hd, sizeof hd);
    memcpy(blob + sizeof hd, &inst->ctx.v, sizeof(ModelVars));
    memcpy(blob + sizeof hd + sizeof(ModelVars), inst->ctx.state, model_state_size());
}

static int snap_check(Instance *inst, const unsigned char *blob, size_t size, const char *fname) {
    SnapHeader hd;
    if (!blob || size < sizeof hd) return ERR(inst, "%s: FMU state is missing or too small", fname);
    memcpy(&hd, blob, sizeof hd);
    if (memcmp(hd.magic, SNAP_MAGIC, 8) != 0 || hd.total_size != snap_size() ||
        hd.vars_size != sizeof(ModelVars) || hd.state_size != model_state_size() ||
        size != snap_size()) {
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
    inst->st = (GlueState)hd.glue_state;
    inst->dirty = inst->st == ST_INIT;
    if (inst->st == ST_STEP) model_outputs(&inst->ctx);
    return GS_OK;
}

static int snap_serialize(Instance *inst, const void *state, unsigned char *out, size_t size,
                          const char *fname) {
    if (!check_state(inst, fname, ST_ANY)) return GS_ERROR;
    if (!out || size != snap_size()) return ERR(inst, "%s: buffer size must be %lu bytes", fname,
                                                (unsigned long)snap_size());
    if (snap_check(inst, (const unsigned char *)state, snap_size(), fname) != GS_OK) return GS_ERROR;
    memcpy(out, state, snap_size());
    return GS_OK;
}

static int snap_deserialize(Instance *inst, const unsigned char *in, size_t size, void **state,
                            const char *fname) {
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

static int unsupported(Instance *inst, const char *fname) {
    return ERR(inst, "%s is not supported by this co-simulation FMU", fname);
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
    UNUSED(fmuResourceLocation);
    UNUSED(visible);
    if (!functions || !functions->logger) return NULL;
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: " MODEL_IDENTIFIER_STR " supports co-simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_TOKEN) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: GUID does not match this binary (rebuild the FMU)");
        return NULL;
    }
    inst = new_instance(instanceName, loggingOn ? 1 : 0);
    if (!inst) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: out of memory");
        return NULL;
    }
    inst->logger = functions->logger;
    inst->env = functions->componentEnvironment;
    return (fmi2Component)inst;
}

void fmi2FreeInstance(fmi2Component c) { free_instance((Instance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    UNUSED(toleranceDefined);
    UNUSED(tolerance);
    UNUSED(stopTimeDefined);
    UNUSED(stopTime);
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
    Instance *inst = (Instance *)c;
    if (!check_state(inst, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    return (fmi2Status)exit_init(inst);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!check_state(inst, "fmi2Terminate", ST_STEP | ST_ERROR)) return fmi2Error;
    inst->st = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!check_state(inst, "fmi2Reset", ST_ANY)) return fmi2Error;
    reset_instance(inst);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return (fmi2Status)get_reals((Instance *)c, vr, nvr, value, "fmi2GetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return (fmi2Status)get_ints((Instance *)c, vr, nvr, (int32_t *)value, "fmi2GetInteger");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    return (fmi2Status)get_bools((Instance *)c, vr, nvr, value, sizeof(fmi2Boolean), "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Instance *inst = (Instance *)c;
    UNUSED(vr);
    UNUSED(value);
    if (!check_state(inst, "fmi2GetString", ST_CAN_GET)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)ERR(inst, "fmi2GetString: this model has no String variables");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return (fmi2Status)set_reals((Instance *)c, vr, nvr, value, "fmi2SetReal");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return (fmi2Status)set_ints((Instance *)c, vr, nvr, (const int32_t *)value, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    int tunable = 0;
    if (!check_state(inst, "fmi2SetBoolean", ST_INSTANTIATED | ST_INIT | ST_STEP)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return (fmi2Status)ERR(inst, "fmi2SetBoolean: NULL argument");
    for (i = 0; i < nvr; i++) {
        if (set_bool_one(inst, vr[i], value[i], &tunable, "fmi2SetBoolean") != GS_OK) return fmi2Error;
    }
    return (fmi2Status)after_set(inst, tunable);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Instance *inst = (Instance *)c;
    UNUSED(vr);
    UNUSED(value);
    if (!check_state(inst, "fmi2SetString", ST_INSTANTIATED | ST_INIT | ST_STEP)) return fmi2Error;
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

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    return (fmi2Status)snap_serialize((Instance *)c, FMUstate, (unsigned char *)serializedState, size,
                                      "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    return (fmi2Status)snap_deserialize((Instance *)c, (const unsigned char *)serializedState, size,
                                        FMUstate, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    UNUSED(vUnknown_ref); UNUSED(nUnknown); UNUSED(vKnown_ref); UNUSED(nKnown);
    UNUSED(dvKnown); UNUSED(dvUnknown);
    return (fmi2Status)unsupported((Instance *)c, "fmi2GetDirectionalDerivative");
}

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

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    if (!check_state(inst, "fmi2DoStep", ST_STEP)) return fmi2Error;
    return (fmi2Status)do_step(inst, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return (fmi2Status)unsupported((Instance *)c, "fmi2CancelStep");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    UNUSED(s); UNUSED(value);
    return (fmi2Status)unsupported((Instance *)c, "fmi2GetStatus");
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
    if (inst && value && s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return (fmi2Status)unsupported(inst, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    UNUSED(s); UNUSED(value);
    return (fmi2Status)unsupported((Instance *)c, "fmi2GetStringStatus");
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
        if (!check_state((Instance *)instance, #fname, ST_INSTANTIATED | ST_INIT | ST_STEP))      \
            return fmi3Error;                                                                      \
        if (nvr == 0) return fmi3OK;                                                               \
        return (fmi3Status)ERR((Instance *)instance, #fname ": this model has no such variables"); \
    }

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

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    UNUSED(instanceName); UNUSED(instantiationToken); UNUSED(resourcePath); UNUSED(visible);
    UNUSED(loggingOn);
    if (logMessage) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: " MODEL_IDENTIFIER_STR " supports co-simulation only");
    }
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *inst;
    UNUSED(resourcePath); UNUSED(visible); UNUSED(earlyReturnAllowed);
    UNUSED(requiredIntermediateVariables); UNUSED(nRequiredIntermediateVariables);
    UNUSED(intermediateUpdate);
    if (!instantiationToken || strcmp(instantiationToken, MODEL_TOKEN) != 0) {
        if (logMessage) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: instantiationToken does not match this binary "
                       "(rebuild the FMU)");
        }
        return NULL;
    }
    if (eventModeUsed) {
        if (logMessage) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode=false)");
        }
        return NULL;
    }
    inst = new_instance(instanceName, loggingOn ? 1 : 0);
    if (!inst) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "out of memory");
        return NULL;
    }
    inst->logger = logMessage;
    inst->env = instanceEnvironment;
    return (fmi3Instance)inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    UNUSED(instanceName); UNUSED(instantiationToken); UNUSED(resourcePath); UNUSED(visible);
    UNUSED(loggingOn); UNUSED(clockUpdate); UNUSED(lockPreemption); UNUSED(unlockPreemption);
    if (logMessage) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: " MODEL_IDENTIFIER_STR
                   " supports co-simulation only");
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free_instance((Instance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *inst = (Instance *)instance;
    UNUSED(toleranceDefined); UNUSED(tolerance); UNUSED(stopTimeDefined); UNUSED(stopTime);
    if (!check_state(inst, "fmi3EnterInitializationMode", ST_INSTANTIATED)) return fmi3Error;
    return (fmi3Status)enter_init(inst, startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!check_state(inst, "fmi3ExitInitializationMode", ST_INIT)) return fmi3Error;
    return (fmi3Status)exit_init(inst);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return (fmi3Status)unsupported((Instance *)instance, "fmi3EnterEventMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!check_state(inst, "fmi3Terminate", ST_STEP | ST_ERROR)) return fmi3Error;
    inst->st = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *inst = (Instance *)instance;
    if (!check_state(inst, "fmi3Reset", ST_ANY)) return fmi3Error;
    reset_instance(inst);
    return fmi3OK;
}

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

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (inst && nValues != nvr) return (fmi3Status)ERR(inst, "fmi3GetFloat64: nValues must equal nValueReferences");
    return (fmi3Status)get_reals(inst, vr, nvr, values, "fmi3GetFloat64");
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (inst && nValues != nvr) return (fmi3Status)ERR(inst, "fmi3SetFloat64: nValues must equal nValueReferences");
    return (fmi3Status)set_reals(inst, vr, nvr, values, "fmi3SetFloat64");
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (inst && nValues != nvr) return (fmi3Status)ERR(inst, "fmi3GetInt32: nValues must equal nValueReferences");
    return (fmi3Status)get_ints(inst, vr, nvr, values, "fmi3GetInt32");
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    if (inst && nValues != nvr) return (fmi3Status)ERR(inst, "fmi3SetInt32: nValues must equal nValueReferences");
    return (fmi3Status)set_ints(inst, vr, nvr, values, "fmi3SetInt32");
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t i;
    if (!check_state(inst, "fmi3GetBoolean", ST_CAN_GET)) return fmi3Error;
    if (nValues != nvr) return (fmi3Status)ERR(inst, "fmi3GetBoolean: nValues must equal nValueReferences");
    if (nvr > 0 && (!vr || !values)) return (fmi3Status)ERR(inst, "fmi3GetBoolean: NULL argument");
    if (refresh(inst) != GS_OK) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        const ModelVarInfo *vi = find_var(inst, vr[i], MV_BOOLEAN, "fmi3GetBoolean");
        if (!vi) return fmi3Error;
        values[i] = *(const int *)var_ptr(inst, vi) ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Instance *inst = (Instance *)instance;
    size_t i;
    int tunable = 0;
    if (!check_state(inst, "fmi3SetBoolean", ST_INSTANTIATED | ST_INIT | ST_STEP)) return fmi3Error;
    if (nValues != nvr) return (fmi3Status)ERR(inst, "fmi3SetBoolean: nValues must equal nValueReferences");
    if (nvr > 0 && (!vr || !values)) return (fmi3Status)ERR(inst, "fmi3SetBoolean: NULL argument");
    for (i = 0; i < nvr; i++) {
        if (set_bool_one(inst, vr[i], values[i] ? 1 : 0, &tunable, "fmi3SetBoolean") != GS_OK)
            return fmi3Error;
    }
    return (fmi3Status)after_set(inst, tunable);
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    UNUSED(vr); UNUSED(valueSizes); UNUSED(values); UNUSED(nValues);
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    UNUSED(vr); UNUSED(valueSizes); UNUSED(values); UNUSED(nValues);
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)unsupported((Instance *)instance, "fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    UNUSED(vr); UNUSED(values);
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    UNUSED(vr); UNUSED(values);
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)unsupported((Instance *)instance, "fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    UNUSED(valueReference); UNUSED(nDependencies);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    UNUSED(dependent); UNUSED(elementIndicesOfDependent); UNUSED(independents);
    UNUSED(elementIndicesOfIndependents); UNUSED(dependencyKinds); UNUSED(nDependencies);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetVariableDependencies");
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

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    return (fmi3Status)snap_serialize((Instance *)instance, FMUState, (unsigned char *)serializedState,
                                      size, "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    return (fmi3Status)snap_deserialize((Instance *)instance, (const unsigned char *)serializedState,
                                        size, FMUState, "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    UNUSED(unknowns); UNUSED(nUnknowns); UNUSED(knowns); UNUSED(nKnowns); UNUSED(seed);
    UNUSED(nSeed); UNUSED(sensitivity); UNUSED(nSensitivity);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity) {
    UNUSED(unknowns); UNUSED(nUnknowns); UNUSED(knowns); UNUSED(nKnowns); UNUSED(seed);
    UNUSED(nSeed); UNUSED(sensitivity); UNUSED(nSensitivity);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return (fmi3Status)unsupported((Instance *)instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return (fmi3Status)unsupported((Instance *)instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(intervals); UNUSED(qualifiers);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions); UNUSED(qualifiers);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(shifts);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(intervals);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(shifts);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return (fmi3Status)unsupported((Instance *)instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    UNUSED(discreteStatesNeedUpdate); UNUSED(terminateSimulation);
    UNUSED(nominalsOfContinuousStatesChanged); UNUSED(valuesOfContinuousStatesChanged);
    UNUSED(nextEventTimeDefined); UNUSED(nextEventTime);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return (fmi3Status)unsupported((Instance *)instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    UNUSED(noSetFMUStatePriorToCurrentPoint); UNUSED(enterEventMode); UNUSED(terminateSimulation);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    UNUSED(time);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    UNUSED(continuousStates); UNUSED(nContinuousStates);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    UNUSED(derivatives); UNUSED(nContinuousStates);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    UNUSED(eventIndicators); UNUSED(nEventIndicators);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    UNUSED(continuousStates); UNUSED(nContinuousStates);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    UNUSED(nominals); UNUSED(nContinuousStates);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    UNUSED(nEventIndicators);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    UNUSED(nContinuousStates);
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return (fmi3Status)unsupported((Instance *)instance, "fmi3EnterStepMode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    UNUSED(vr); UNUSED(orders); UNUSED(values); UNUSED(nValues);
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)unsupported((Instance *)instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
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
    return (fmi3Status)unsupported((Instance *)instance, "fmi3ActivateModelPartition");
}

#endif /* FMI_VERSION */
