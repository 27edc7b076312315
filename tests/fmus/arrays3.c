/* FMI 3.0 co-simulation test FMU with array variables (the model description: tests/fmus/typed_fmu.py):
 *
 *   vr 1  n        UInt64 structural parameter (start 4): the size of z. This binary holds at most 8
 *                  elements: n = 9..16 is silently clamped to 8 (a careless binary, caught only by
 *                  reading n back), n > 16 is refused with an Error.
 *   vr 2  overrun  Int32 parameter: the binary writes this many values past nValues in every
 *                  fmi3GetFloat64 (and reads as many past nValues in fmi3SetFloat64): a binary whose
 *                  arrays are larger than its model description says ...
 *   vr 12 overrun_after  Int32 parameter: ... once it has done this many steps (0: from the start).
 *   vr 13 words    String[2] input (start "a" "b")
 *   vr 14 echo     String[2] output, echo[i] = words[i] + "#" + steps done (a word set is cut at 63 bytes)
 *   vr 3  u        Float64[3] input (start 1 2 3)
 *   vr 4  y        Float64[3] output, y[i] = (i + 1) u[i] + t
 *   vr 5  offset2  Float64[2,3] parameter (start 0)
 *   vr 6  m        Float64[2,3] output, m[i,j] = offset2[i,j] + 10 (i + 1) + (j + 1) + t   (row-major)
 *   vr 7  k        Int32[2] input (start 0 0)
 *   vr 8  ki       Int32[2] output, ki[j] = k[j] + steps done
 *   vr 9  z        Float64[n] output, z[i] = i + n t
 *   vr 10 s        Float64 output, the sum of u and z
 *   vr 11 flags    Boolean[2] output: (steps done is odd, s > 10)
 *
 * Every get/set checks that nValues is the number of values of the variables asked for (Error otherwise,
 * as a careful FMU does).
 */
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3FunctionTypes.h"   /* (not fmi3Functions.h: the stubs below have no real prototypes) */

#define UNUSED(x) (void)(x)
#define Z_CAP 8

enum { VR_N = 1, VR_OVERRUN, VR_U, VR_Y, VR_OFFSET2, VR_M, VR_K, VR_KI, VR_Z, VR_S, VR_FLAGS, VR_OVERRUN_AFTER,
       VR_WORDS, VR_ECHO };
#define TEXT_CAP 64

typedef struct {
    uint64_t n;
    int32_t overrun, overrun_after;
    double u[3], y[3], offset2[6], m[6], z[Z_CAP], s;
    int32_t k[2], ki[2];
    bool flags[2];
    char words[2][TEXT_CAP], echo[2][TEXT_CAP + 24];
    const char *echo_ptr[2];
    long steps;
    double time;
    int configuring;
    fmi3LogMessageCallback log;
    void *env;
} Model;

static int fail(Model *m, const char *fmt, ...) {
    char text[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    if (m->log) m->log(m->env, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

static void outputs(Model *m) {
    double t = m->time;
    m->s = 0.0;
    for (int i = 0; i < 3; i++) {
        m->y[i] = (double)(i + 1) * m->u[i] + t;
        m->s += m->u[i];
    }
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 3; j++) m->m[3 * i + j] = m->offset2[3 * i + j] + 10.0 * (i + 1) + (j + 1) + t;
    for (int j = 0; j < 2; j++) m->ki[j] = m->k[j] + (int32_t)m->steps;
    for (uint64_t i = 0; i < m->n; i++) {
        m->z[i] = (double)i + (double)m->n * t;
        m->s += m->z[i];
    }
    m->flags[0] = (m->steps & 1) != 0;
    m->flags[1] = m->s > 10.0;
    for (int i = 0; i < 2; i++) {
        char *e = m->echo[i];
        snprintf(e, sizeof m->echo[i], "%s#%ld", m->words[i], m->steps);
        m->echo_ptr[i] = e;
    }
}

/* where the values of a Float64 variable live, and how many there are */
static double *f64(Model *m, unsigned vr, size_t *count) {
    switch (vr) {
    case VR_U: *count = 3; return m->u;
    case VR_Y: *count = 3; return m->y;
    case VR_OFFSET2: *count = 6; return m->offset2;
    case VR_M: *count = 6; return m->m;
    case VR_Z: *count = (size_t)m->n; return m->z;
    case VR_S: *count = 1; return &m->s;
    default: return NULL;
    }
}

static int32_t *i32(Model *m, unsigned vr, size_t *count) {
    switch (vr) {
    case VR_OVERRUN: *count = 1; return &m->overrun;
    case VR_OVERRUN_AFTER: *count = 1; return &m->overrun_after;
    case VR_K: *count = 2; return m->k;
    case VR_KI: *count = 2; return m->ki;
    default: return NULL;
    }
}

static int settable(unsigned vr) {
    return vr == VR_U || vr == VR_OFFSET2 || vr == VR_K || vr == VR_OVERRUN || vr == VR_OVERRUN_AFTER;
}

static int32_t overrun(const Model *m) { return m->steps >= m->overrun_after ? m->overrun : 0; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv) {
    Model *m = (Model *)c;
    size_t pos = 0, count = 0;
    for (size_t j = 0; j < nvr; j++) {
        double *src = f64(m, vr[j], &count);
        if (!src) return (fmi3Status)fail(m, "fmi3GetFloat64: value reference %u is not a Float64", vr[j]);
        if (pos + count > nv)
            return (fmi3Status)fail(m, "fmi3GetFloat64: nValues = %zu is too small for the variables asked for", nv);
        memcpy(v + pos, src, count * sizeof(double));
        pos += count;
    }
    if (pos != nv) return (fmi3Status)fail(m, "fmi3GetFloat64: nValues = %zu, the variables hold %zu", nv, pos);
    for (int32_t e = 0; e < overrun(m); e++) v[nv + (size_t)e] = -12345.0;   /* the careless part */
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[],
                          size_t nv) {
    Model *m = (Model *)c;
    size_t pos = 0, count = 0;
    volatile double sink = 0.0;
    for (size_t j = 0; j < nvr; j++) {
        double *dst = f64(m, vr[j], &count);
        if (!dst || !settable(vr[j])) return (fmi3Status)fail(m, "fmi3SetFloat64: value reference %u cannot be set", vr[j]);
        if (pos + count > nv)
            return (fmi3Status)fail(m, "fmi3SetFloat64: nValues = %zu is too small for the variables given", nv);
        memcpy(dst, v + pos, count * sizeof(double));
        pos += count;
    }
    if (pos != nv) return (fmi3Status)fail(m, "fmi3SetFloat64: nValues = %zu, the variables hold %zu", nv, pos);
    for (int32_t e = 0; e < overrun(m); e++) sink += v[nv + (size_t)e];       /* reads past the end */
    UNUSED(sink);
    outputs(m);
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[], size_t nv) {
    Model *m = (Model *)c;
    size_t pos = 0, count = 0;
    for (size_t j = 0; j < nvr; j++) {
        int32_t *src = i32(m, vr[j], &count);
        if (!src) return (fmi3Status)fail(m, "fmi3GetInt32: value reference %u is not an Int32", vr[j]);
        if (pos + count > nv) return (fmi3Status)fail(m, "fmi3GetInt32: nValues = %zu is too small", nv);
        memcpy(v + pos, src, count * sizeof(int32_t));
        pos += count;
    }
    if (pos != nv) return (fmi3Status)fail(m, "fmi3GetInt32: nValues = %zu, the variables hold %zu", nv, pos);
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 v[], size_t nv) {
    Model *m = (Model *)c;
    size_t pos = 0, count = 0;
    for (size_t j = 0; j < nvr; j++) {
        int32_t *dst = i32(m, vr[j], &count);
        if (!dst || !settable(vr[j])) return (fmi3Status)fail(m, "fmi3SetInt32: value reference %u cannot be set", vr[j]);
        if (pos + count > nv) return (fmi3Status)fail(m, "fmi3SetInt32: nValues = %zu is too small", nv);
        memcpy(dst, v + pos, count * sizeof(int32_t));
        pos += count;
    }
    if (pos != nv) return (fmi3Status)fail(m, "fmi3SetInt32: nValues = %zu, the variables hold %zu", nv, pos);
    outputs(m);
    return fmi3OK;
}

fmi3Status fmi3GetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 v[], size_t nv) {
    Model *m = (Model *)c;
    if (nvr != nv) return (fmi3Status)fail(m, "fmi3GetUInt64: nValues = %zu for %zu scalars", nv, nvr);
    for (size_t j = 0; j < nvr; j++) {
        if (vr[j] != VR_N) return (fmi3Status)fail(m, "fmi3GetUInt64: value reference %u is not a UInt64", vr[j]);
        v[j] = m->n;
    }
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 v[],
                         size_t nv) {
    Model *m = (Model *)c;
    if (nvr != nv) return (fmi3Status)fail(m, "fmi3SetUInt64: nValues = %zu for %zu scalars", nv, nvr);
    for (size_t j = 0; j < nvr; j++) {
        if (vr[j] != VR_N) return (fmi3Status)fail(m, "fmi3SetUInt64: value reference %u is not a UInt64", vr[j]);
        if (v[j] > 2 * Z_CAP)
            return (fmi3Status)fail(m, "n = %llu: this binary holds at most %d elements", (unsigned long long)v[j], Z_CAP);
        m->n = v[j] > Z_CAP ? Z_CAP : v[j];   /* 9..16: clamped without a word */
    }
    outputs(m);
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean v[], size_t nv) {
    Model *m = (Model *)c;
    size_t pos = 0;
    for (size_t j = 0; j < nvr; j++) {
        if (vr[j] != VR_FLAGS) return (fmi3Status)fail(m, "fmi3GetBoolean: value reference %u is not a Boolean", vr[j]);
        if (pos + 2 > nv) return (fmi3Status)fail(m, "fmi3GetBoolean: nValues = %zu is too small", nv);
        v[pos++] = m->flags[0];
        v[pos++] = m->flags[1];
    }
    if (pos != nv) return (fmi3Status)fail(m, "fmi3GetBoolean: nValues = %zu, the variables hold %zu", nv, pos);
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean v[], size_t nv) {
    UNUSED(vr); UNUSED(v); UNUSED(nv);
    return nvr ? (fmi3Status)fail((Model *)c, "fmi3SetBoolean: nothing to set") : fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3String v[], size_t nv) {
    Model *m = (Model *)c;
    size_t pos = 0;
    for (size_t j = 0; j < nvr; j++) {
        if (vr[j] != VR_WORDS && vr[j] != VR_ECHO)
            return (fmi3Status)fail(m, "fmi3GetString: value reference %u is not a String", vr[j]);
        if (pos + 2 > nv) return (fmi3Status)fail(m, "fmi3GetString: nValues = %zu is too small", nv);
        for (int i = 0; i < 2; i++) v[pos++] = vr[j] == VR_ECHO ? m->echo_ptr[i] : m->words[i];
    }
    if (pos != nv) return (fmi3Status)fail(m, "fmi3GetString: nValues = %zu, the variables hold %zu", nv, pos);
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3String v[], size_t nv) {
    Model *m = (Model *)c;
    size_t pos = 0;
    for (size_t j = 0; j < nvr; j++) {
        if (vr[j] != VR_WORDS) return (fmi3Status)fail(m, "fmi3SetString: value reference %u cannot be set", vr[j]);
        if (pos + 2 > nv) return (fmi3Status)fail(m, "fmi3SetString: nValues = %zu is too small", nv);
        for (int i = 0; i < 2; i++, pos++) {
            if (!v[pos]) return (fmi3Status)fail(m, "fmi3SetString: NULL string");
            snprintf(m->words[i], TEXT_CAP, "%s", v[pos]);
        }
    }
    if (pos != nv) return (fmi3Status)fail(m, "fmi3SetString: nValues = %zu, the variables hold %zu", nv, pos);
    outputs(m);
    return fmi3OK;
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
    Model *m = calloc(1, sizeof(Model));
    UNUSED(name); UNUSED(token); UNUSED(res); UNUSED(visible); UNUSED(logging); UNUSED(eventMode);
    UNUSED(earlyReturn); UNUSED(required); UNUSED(nRequired); UNUSED(update);
    if (!m) return NULL;
    m->n = 4;
    m->u[0] = 1.0; m->u[1] = 2.0; m->u[2] = 3.0;
    strcpy(m->words[0], "a");
    strcpy(m->words[1], "b");
    m->log = log;
    m->env = env;
    outputs(m);
    return m;
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { ((Model *)c)->configuring = 1; return fmi3OK; }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { ((Model *)c)->configuring = 0; return fmi3OK; }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean sd, fmi3Float64 stop) {
    UNUSED(td); UNUSED(tol); UNUSED(sd); UNUSED(stop);
    ((Model *)c)->time = start;
    outputs((Model *)c);
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { UNUSED(c); return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { UNUSED(c); return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { UNUSED(c); return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { UNUSED(c); return fmi3Error; }

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet, fmi3Boolean *eventNeeded,
                      fmi3Boolean *terminate, fmi3Boolean *earlyReturn, fmi3Float64 *lastTime) {
    Model *m = (Model *)c;
    UNUSED(noSet);
    m->steps++;
    m->time = t + h;
    outputs(m);
    *eventNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminate = fmi3False;
    *lastTime = m->time;
    return fmi3OK;
}

/* everything else fmpy looks up but this model does not use: an error if ever called */
#define STUB(name) int name(void) { return fmi3Error; }
STUB(fmi3InstantiateModelExchange) STUB(fmi3InstantiateScheduledExecution) STUB(fmi3ActivateModelPartition)
STUB(fmi3EvaluateDiscreteStates) STUB(fmi3UpdateDiscreteStates) STUB(fmi3EnterEventMode)
STUB(fmi3EnterContinuousTimeMode) STUB(fmi3CompletedIntegratorStep) STUB(fmi3SetTime) STUB(fmi3SetContinuousStates)
STUB(fmi3GetContinuousStateDerivatives) STUB(fmi3GetEventIndicators) STUB(fmi3GetContinuousStates)
STUB(fmi3GetNominalsOfContinuousStates) STUB(fmi3GetNumberOfEventIndicators) STUB(fmi3GetNumberOfContinuousStates)
STUB(fmi3GetFloat32) STUB(fmi3SetFloat32) STUB(fmi3GetInt8) STUB(fmi3SetInt8) STUB(fmi3GetUInt8) STUB(fmi3SetUInt8)
STUB(fmi3GetInt16) STUB(fmi3SetInt16) STUB(fmi3GetUInt16) STUB(fmi3SetUInt16) STUB(fmi3GetUInt32) STUB(fmi3SetUInt32)
STUB(fmi3GetInt64) STUB(fmi3SetInt64)
STUB(fmi3GetBinary) STUB(fmi3SetBinary) STUB(fmi3GetClock) STUB(fmi3SetClock) STUB(fmi3GetIntervalDecimal)
STUB(fmi3SetIntervalDecimal) STUB(fmi3GetIntervalFraction) STUB(fmi3SetIntervalFraction) STUB(fmi3GetShiftDecimal)
STUB(fmi3SetShiftDecimal) STUB(fmi3GetShiftFraction) STUB(fmi3SetShiftFraction) STUB(fmi3GetFMUState)
STUB(fmi3SetFMUState) STUB(fmi3FreeFMUState) STUB(fmi3SerializedFMUStateSize) STUB(fmi3SerializeFMUState)
STUB(fmi3DeserializeFMUState) STUB(fmi3GetDirectionalDerivative) STUB(fmi3GetAdjointDerivative)
STUB(fmi3GetOutputDerivatives) STUB(fmi3GetNumberOfVariableDependencies) STUB(fmi3GetVariableDependencies)
