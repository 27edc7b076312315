/* Co-simulation test FMU with one input and one output of every FMI type (FMI 3.0: Float32, Float64,
 * Int8..UInt64, Boolean, Enumeration, String, Binary; FMI 2.0, -DFMI_VERSION=2: Real, Integer, Boolean,
 * Enumeration, String). After step number k (k = 0 during initialization) each output is its input
 * moved on by k, computed in the output's own type:
 *
 *   floats     y = u + 0.5 k         (Float32 in float arithmetic)
 *   integers   y = u + k             (wrapping in the type, as C does: the master must never see that)
 *   Boolean    y = u xor (k odd)
 *   Enumeration (items 1, 2, 3)  y = 1 + (u - 1 + k) mod 3; setting a value that is not an item is an Error
 *   String     y = u + "#" + k       ("hi" -> "hi#3")
 *   Binary     y = u followed by the byte k mod 256
 *
 * Value references: input of type t = 1 + 2t, its output 2 + 2t (t in the order of the enum below);
 * the model description is written by tests/fmus/typed_fmu.py. Every get/set checks that each value
 * reference has the function's type and (FMI 3) that nValues equals the number of values asked for.
 */
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define UNUSED(x) (void)(x)

enum { T_F32, T_F64, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL, T_ENUM, T_STR, T_BIN, N_T };
#define N_VR (2 + 2 * N_T)
#define STR_CAP 128
#define BIN_CAP 64

typedef struct {
    double f;          /* Float32 (rounded to float), Float64 */
    int64_t i;         /* Int8..UInt32, Int64, Boolean, Enumeration */
    uint64_t u;        /* UInt64 */
    char s[STR_CAP];
    uint8_t b[BIN_CAP];
    size_t blen;
} Value;

typedef struct {
    Value v[N_VR];
    long k;            /* steps done */
    double time;
    const void *logger;
    void *env;
    char name[64];
} Model;

static int type_of(unsigned vr) { return vr >= 1 && vr < N_VR ? (int)((vr - 1) / 2) : -1; }
static int is_input(unsigned vr) { return vr % 2 == 1; }

static void emit(Model *m, int status, const char *text);

static int fail(Model *m, const char *fmt, ...) {
    char text[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(m, 3, text);
    return 3;
}

static void outputs(Model *m) {
    long k = m->k;
    for (int t = 0; t < N_T; t++) {
        const Value *u = &m->v[1 + 2 * t];
        Value *y = &m->v[2 + 2 * t];
        switch (t) {
        case T_F32: y->f = (double)((float)u->f + 0.5f * (float)k); break;
        case T_F64: y->f = u->f + 0.5 * (double)k; break;
        case T_I8: y->i = (int8_t)(uint8_t)((uint64_t)u->i + (uint64_t)k); break;
        case T_U8: y->i = (uint8_t)((uint64_t)u->i + (uint64_t)k); break;
        case T_I16: y->i = (int16_t)(uint16_t)((uint64_t)u->i + (uint64_t)k); break;
        case T_U16: y->i = (uint16_t)((uint64_t)u->i + (uint64_t)k); break;
        case T_I32: y->i = (int32_t)(uint32_t)((uint64_t)u->i + (uint64_t)k); break;
        case T_U32: y->i = (uint32_t)((uint64_t)u->i + (uint64_t)k); break;
        case T_I64: y->i = (int64_t)((uint64_t)u->i + (uint64_t)k); break;
        case T_U64: y->u = u->u + (uint64_t)k; break;
        case T_BOOL: y->i = (u->i != 0) ^ (k & 1); break;
        case T_ENUM: y->i = 1 + ((u->i - 1 + k) % 3); break;
        case T_STR: {
            char text[STR_CAP];
            snprintf(text, sizeof text, "%s#%ld", u->s, k);
            memcpy(y->s, text, STR_CAP);
            break;
        }
        case T_BIN:
            y->blen = u->blen < BIN_CAP - 1 ? u->blen : BIN_CAP - 1;
            memcpy(y->b, u->b, y->blen);
            y->b[y->blen++] = (uint8_t)(k & 0xff);
            break;
        }
    }
}

static Model *new_model(const char *name, const void *logger, void *env) {
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->logger = logger;
    m->env = env;
    m->v[1 + 2 * T_ENUM].i = 1;
    snprintf(m->v[1 + 2 * T_STR].s, STR_CAP, "hi");
    snprintf(m->name, sizeof m->name, "%s", name ? name : "typed");
    outputs(m);
    return m;
}

static int check_vr(Model *m, const char *function, unsigned vr, int t1, int t2) {
    int t = type_of(vr);
    if (t < 0 || (t != t1 && t != t2)) return fail(m, "%s: value reference %u is not of this type", function, vr);
    return 0;
}

static int set_checked(Model *m, const char *function, unsigned vr) {
    if (!is_input(vr)) return fail(m, "%s: value reference %u is an output", function, vr);
    return 0;
}

/* the getters and setters of the numeric types, for both versions: FIELD holds the value */
#define NUMERIC_GET(FN, CT, T1, T2, FIELD)                                                  \
    static int __attribute__((unused)) FN(Model *m, const char *function, const unsigned vr[], size_t n, CT v[]) { \
        for (size_t j = 0; j < n; j++) {                                                   \
            if (check_vr(m, function, vr[j], T1, T2)) return 3;                            \
            v[j] = (CT)m->v[vr[j]].FIELD;                                                  \
        }                                                                                  \
        return 0;                                                                          \
    }
#define NUMERIC_SET(FN, CT, T1, T2, FIELD, CAST)                                                 \
    static int __attribute__((unused)) FN(Model *m, const char *function, const unsigned vr[], size_t n,       \
                                          const CT v[]) {                                               \
        for (size_t j = 0; j < n; j++) {                                                         \
            if (check_vr(m, function, vr[j], T1, T2) || set_checked(m, function, vr[j])) return 3; \
            if (type_of(vr[j]) == T_ENUM && (v[j] < 1 || v[j] > 3))                              \
                return fail(m, "%s: %lld is not a value of the enumeration (1, 2, 3)", function,  \
                            (long long)v[j]);                                                    \
            m->v[vr[j]].FIELD = CAST v[j];                                                       \
        }                                                                                        \
        outputs(m);                                                                              \
        return 0;                                                                                \
    }

NUMERIC_GET(get_f32, float, T_F32, T_F32, f)
NUMERIC_SET(set_f32, float, T_F32, T_F32, f, (double))
NUMERIC_GET(get_f64, double, T_F64, T_F64, f)
NUMERIC_SET(set_f64, double, T_F64, T_F64, f, (double))
NUMERIC_GET(get_i8, int8_t, T_I8, T_I8, i)
NUMERIC_SET(set_i8, int8_t, T_I8, T_I8, i, (int64_t))
NUMERIC_GET(get_u8, uint8_t, T_U8, T_U8, i)
NUMERIC_SET(set_u8, uint8_t, T_U8, T_U8, i, (int64_t))
NUMERIC_GET(get_i16, int16_t, T_I16, T_I16, i)
NUMERIC_SET(set_i16, int16_t, T_I16, T_I16, i, (int64_t))
NUMERIC_GET(get_u16, uint16_t, T_U16, T_U16, i)
NUMERIC_SET(set_u16, uint16_t, T_U16, T_U16, i, (int64_t))
NUMERIC_GET(get_i32, int32_t, T_I32, T_ENUM, i)       /* FMI 2: Integer and Enumeration */
NUMERIC_SET(set_i32, int32_t, T_I32, T_ENUM, i, (int64_t))
NUMERIC_GET(get_u32, uint32_t, T_U32, T_U32, i)
NUMERIC_SET(set_u32, uint32_t, T_U32, T_U32, i, (int64_t))
NUMERIC_GET(get_i64, int64_t, T_I64, T_ENUM, i)       /* FMI 3: Enumerations travel as Int64 */
NUMERIC_SET(set_i64, int64_t, T_I64, T_ENUM, i, (int64_t))
NUMERIC_GET(get_u64, uint64_t, T_U64, T_U64, u)
NUMERIC_SET(set_u64, uint64_t, T_U64, T_U64, u, (uint64_t))

static int get_str(Model *m, const char *function, const unsigned vr[], size_t n, const char *v[]) {
    for (size_t j = 0; j < n; j++) {
        if (check_vr(m, function, vr[j], T_STR, T_STR)) return 3;
        v[j] = m->v[vr[j]].s;
    }
    return 0;
}

static int set_str(Model *m, const char *function, const unsigned vr[], size_t n, const char *const v[]) {
    for (size_t j = 0; j < n; j++) {
        if (check_vr(m, function, vr[j], T_STR, T_STR) || set_checked(m, function, vr[j])) return 3;
        if (!v[j]) return fail(m, "%s: NULL string", function);
        snprintf(m->v[vr[j]].s, STR_CAP, "%s", v[j]);
    }
    outputs(m);
    return 0;
}

static void step(Model *m, double t, double h) {
    m->k++;
    m->time = t + h;
    outputs(m);
}

#if FMI_VERSION == 2
/* ------------------------------------------------------------------------------------------ */
#include "fmi2FunctionTypes.h"   /* (not fmi2Functions.h: the stubs below have no real prototypes) */

static void emit(Model *m, int status, const char *text) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)m->logger;
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, m->name, (fmi2Status)status, "logStatusError", "%s", text);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return "2.0"; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    UNUSED(c); UNUSED(on); UNUSED(n); UNUSED(cat);
    return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    UNUSED(guid); UNUSED(res); UNUSED(visible); UNUSED(logging);
    if (type != fmi2CoSimulation) return NULL;
    return new_model(name, cb, NULL);
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start, fmi2Boolean sd,
                               fmi2Real stop) {
    UNUSED(td); UNUSED(tol); UNUSED(sd); UNUSED(stop);
    ((Model *)c)->time = start;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { UNUSED(c); return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { UNUSED(c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { UNUSED(c); return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { UNUSED(c); return fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    return (fmi2Status)get_f64((Model *)c, "fmi2GetReal", vr, n, v);
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    return (fmi2Status)set_f64((Model *)c, "fmi2SetReal", vr, n, v);
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    return (fmi2Status)get_i32((Model *)c, "fmi2GetInteger", vr, n, v);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    return (fmi2Status)set_i32((Model *)c, "fmi2SetInteger", vr, n, v);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    Model *m = (Model *)c;
    for (size_t j = 0; j < n; j++) {
        if (check_vr(m, "fmi2GetBoolean", vr[j], T_BOOL, T_BOOL)) return fmi2Error;
        v[j] = m->v[vr[j]].i ? fmi2True : fmi2False;
    }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    Model *m = (Model *)c;
    for (size_t j = 0; j < n; j++) {
        if (check_vr(m, "fmi2SetBoolean", vr[j], T_BOOL, T_BOOL) || set_checked(m, "fmi2SetBoolean", vr[j]))
            return fmi2Error;
        m->v[vr[j]].i = v[j] != 0;
    }
    outputs(m);
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    return (fmi2Status)get_str((Model *)c, "fmi2GetString", vr, n, v);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    return (fmi2Status)set_str((Model *)c, "fmi2SetString", vr, n, v);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    UNUSED(noSet);
    step((Model *)c, t, h);
    return fmi2OK;
}

/* not supported (fmpy looks every FMI 2 function up) */
#define STUB(name) int name(void) { return fmi2Error; }
STUB(fmi2GetFMUstate) STUB(fmi2SetFMUstate) STUB(fmi2FreeFMUstate) STUB(fmi2SerializedFMUstateSize)
STUB(fmi2SerializeFMUstate) STUB(fmi2DeSerializeFMUstate) STUB(fmi2GetDirectionalDerivative)
STUB(fmi2SetRealInputDerivatives) STUB(fmi2GetRealOutputDerivatives) STUB(fmi2CancelStep) STUB(fmi2GetStatus)
STUB(fmi2GetRealStatus) STUB(fmi2GetIntegerStatus) STUB(fmi2GetBooleanStatus) STUB(fmi2GetStringStatus)

#else
/* ------------------------------------------------------------------------------------------ */
#include "fmi3FunctionTypes.h"   /* (not fmi3Functions.h: the stubs below have no real prototypes) */

static void emit(Model *m, int status, const char *text) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)m->logger;
    if (log) log(m->env, (fmi3Status)status, "logStatusError", text);
}

static int count_check(Model *m, const char *function, size_t n, size_t nv) {
    if (n != nv) return fail(m, "%s: nValues = %zu for %zu scalar variables", function, nv, n);
    return 0;
}

const char *fmi3GetVersion(void) { return "3.0"; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    UNUSED(c); UNUSED(on); UNUSED(n); UNUSED(cat);
    return fmi3OK;
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean eventMode, fmi3Boolean earlyReturn,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    UNUSED(token); UNUSED(res); UNUSED(visible); UNUSED(logging); UNUSED(eventMode); UNUSED(earlyReturn);
    UNUSED(required); UNUSED(nRequired); UNUSED(update);
    return new_model(name, (const void *)log, env);
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean sd, fmi3Float64 stop) {
    UNUSED(td); UNUSED(tol); UNUSED(sd); UNUSED(stop);
    ((Model *)c)->time = start;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { UNUSED(c); return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { UNUSED(c); return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { UNUSED(c); return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { UNUSED(c); return fmi3Error; }

#define FMI3_GETSET(TYPE, CT, GET, SET)                                                                     \
    fmi3Status fmi3Get##TYPE(fmi3Instance c, const fmi3ValueReference vr[], size_t n, CT v[], size_t nv) { \
        Model *m = (Model *)c;                                                                              \
        if (count_check(m, "fmi3Get" #TYPE, n, nv)) return fmi3Error;                                      \
        return (fmi3Status)GET(m, "fmi3Get" #TYPE, vr, n, v);                                               \
    }                                                                                                       \
    fmi3Status fmi3Set##TYPE(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const CT v[],         \
                             size_t nv) {                                                                   \
        Model *m = (Model *)c;                                                                              \
        if (count_check(m, "fmi3Set" #TYPE, n, nv)) return fmi3Error;                                      \
        return (fmi3Status)SET(m, "fmi3Set" #TYPE, vr, n, v);                                               \
    }

FMI3_GETSET(Float32, fmi3Float32, get_f32, set_f32)
FMI3_GETSET(Float64, fmi3Float64, get_f64, set_f64)
FMI3_GETSET(Int8, fmi3Int8, get_i8, set_i8)
FMI3_GETSET(UInt8, fmi3UInt8, get_u8, set_u8)
FMI3_GETSET(Int16, fmi3Int16, get_i16, set_i16)
FMI3_GETSET(UInt16, fmi3UInt16, get_u16, set_u16)
FMI3_GETSET(Int32, fmi3Int32, get_i32, set_i32)
FMI3_GETSET(UInt32, fmi3UInt32, get_u32, set_u32)
FMI3_GETSET(Int64, fmi3Int64, get_i64, set_i64)
FMI3_GETSET(UInt64, fmi3UInt64, get_u64, set_u64)

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
    Model *m = (Model *)c;
    if (count_check(m, "fmi3GetBoolean", n, nv)) return fmi3Error;
    for (size_t j = 0; j < n; j++) {
        if (check_vr(m, "fmi3GetBoolean", vr[j], T_BOOL, T_BOOL)) return fmi3Error;
        v[j] = m->v[vr[j]].i != 0;
    }
    return fmi3OK;
}
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Boolean v[],
                          size_t nv) {
    Model *m = (Model *)c;
    if (count_check(m, "fmi3SetBoolean", n, nv)) return fmi3Error;
    for (size_t j = 0; j < n; j++) {
        if (check_vr(m, "fmi3SetBoolean", vr[j], T_BOOL, T_BOOL) || set_checked(m, "fmi3SetBoolean", vr[j]))
            return fmi3Error;
        m->v[vr[j]].i = v[j] ? 1 : 0;
    }
    outputs(m);
    return fmi3OK;
}
fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3String v[], size_t nv) {
    Model *m = (Model *)c;
    if (count_check(m, "fmi3GetString", n, nv)) return fmi3Error;
    return (fmi3Status)get_str(m, "fmi3GetString", vr, n, v);
}
fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3String v[], size_t nv) {
    Model *m = (Model *)c;
    if (count_check(m, "fmi3SetString", n, nv)) return fmi3Error;
    return (fmi3Status)set_str(m, "fmi3SetString", vr, n, v);
}
fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, size_t sizes[], fmi3Binary v[],
                         size_t nv) {
    Model *m = (Model *)c;
    if (count_check(m, "fmi3GetBinary", n, nv)) return fmi3Error;
    for (size_t j = 0; j < n; j++) {
        if (check_vr(m, "fmi3GetBinary", vr[j], T_BIN, T_BIN)) return fmi3Error;
        v[j] = m->v[vr[j]].b;
        sizes[j] = m->v[vr[j]].blen;
    }
    return fmi3OK;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const size_t sizes[],
                         const fmi3Binary v[], size_t nv) {
    Model *m = (Model *)c;
    if (count_check(m, "fmi3SetBinary", n, nv)) return fmi3Error;
    for (size_t j = 0; j < n; j++) {
        Value *x = &m->v[vr[j]];
        if (check_vr(m, "fmi3SetBinary", vr[j], T_BIN, T_BIN) || set_checked(m, "fmi3SetBinary", vr[j]))
            return fmi3Error;
        if (sizes[j] && !v[j]) return (fmi3Status)fail(m, "fmi3SetBinary: NULL value of size %zu", sizes[j]);
        x->blen = sizes[j] < BIN_CAP - 1 ? sizes[j] : BIN_CAP - 1;
        if (x->blen) memcpy(x->b, v[j], x->blen);
    }
    outputs(m);
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet, fmi3Boolean *eventNeeded,
                      fmi3Boolean *terminate, fmi3Boolean *earlyReturn, fmi3Float64 *lastTime) {
    Model *m = (Model *)c;
    UNUSED(noSet);
    step(m, t, h);
    *eventNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminate = fmi3False;
    *lastTime = m->time;
    return fmi3OK;
}

/* everything else fmpy looks up but this model does not use: an error if ever called */
#define STUB(name) int name(void) { return fmi3Error; }
STUB(fmi3InstantiateModelExchange) STUB(fmi3InstantiateScheduledExecution) STUB(fmi3EnterConfigurationMode)
STUB(fmi3ExitConfigurationMode) STUB(fmi3ActivateModelPartition) STUB(fmi3EvaluateDiscreteStates)
STUB(fmi3UpdateDiscreteStates) STUB(fmi3EnterEventMode) STUB(fmi3EnterContinuousTimeMode)
STUB(fmi3CompletedIntegratorStep) STUB(fmi3SetTime) STUB(fmi3SetContinuousStates)
STUB(fmi3GetContinuousStateDerivatives) STUB(fmi3GetEventIndicators) STUB(fmi3GetContinuousStates)
STUB(fmi3GetNominalsOfContinuousStates) STUB(fmi3GetNumberOfEventIndicators) STUB(fmi3GetNumberOfContinuousStates)
STUB(fmi3GetClock) STUB(fmi3SetClock) STUB(fmi3GetIntervalDecimal)
STUB(fmi3SetIntervalDecimal) STUB(fmi3GetIntervalFraction) STUB(fmi3SetIntervalFraction) STUB(fmi3GetShiftDecimal)
STUB(fmi3SetShiftDecimal) STUB(fmi3GetShiftFraction) STUB(fmi3SetShiftFraction) STUB(fmi3GetFMUState)
STUB(fmi3SetFMUState) STUB(fmi3FreeFMUState) STUB(fmi3SerializedFMUStateSize) STUB(fmi3SerializeFMUState)
STUB(fmi3DeserializeFMUState) STUB(fmi3GetDirectionalDerivative) STUB(fmi3GetAdjointDerivative)
STUB(fmi3GetOutputDerivatives) STUB(fmi3GetNumberOfVariableDependencies) STUB(fmi3GetVariableDependencies)
#endif
