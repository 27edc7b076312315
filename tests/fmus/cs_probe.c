/* Test co-simulation FMU (FMI 2.0 or 3.0, chosen with -DFMI_VERSION=2|3) for the master's algorithm
 * tests: both stepping loops (Python and compiled) run it, so every timing rule can be checked on the
 * same system in both.
 *
 * Outputs: y = gain * u + bias (live during initialization, then the value of the input at the start
 * of the last step: a sample-and-hold), clock = time at the end of the last step, count = steps
 * taken, ramp = rate * clock (declared min -1, max 1: a run-time guard). Parameters make it fail on
 * purpose at the first step that ends after a given time: terminate_at asks to end the simulation
 * (FMI 2: Discard with fmi2Terminated; FMI 3: terminateSimulation), error_at returns Error, nan_at
 * makes y NaN, discard_at returns a plain Discard (not a terminate request). A doStep after a
 * terminate request is an error. sleep_s makes every step take that long (a slow FMU). The
 * modelDescription.xml is written by cs_build.py.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

enum { VR_U = 0, VR_Y, VR_CLOCK, VR_COUNT, VR_RAMP, VR_GAIN, VR_BIAS, VR_RATE, VR_TERMINATE_AT, VR_ERROR_AT,
       VR_NAN_AT, VR_DISCARD_AT, VR_SLEEP_S, N_VR };

typedef struct {
    double r[N_VR];
    int initializing;     /* instantiated or in initialization mode: y follows u */
    int terminated;       /* a terminate request was made */
    void *logger;         /* FMI 2 callbacks or FMI 3 log function */
    void *env;
    char name[64];
} Model;

static void reset(Model *m) {
    memset(m->r, 0, sizeof m->r);
    m->r[VR_GAIN] = 1.0;
    m->r[VR_TERMINATE_AT] = m->r[VR_ERROR_AT] = m->r[VR_NAN_AT] = m->r[VR_DISCARD_AT] = 1e300;
    m->initializing = 1;
    m->terminated = 0;
}

static double get_real(const Model *m, int vr) {
    const double *r = m->r;
    if (vr == VR_Y && m->initializing) return r[VR_GAIN] * r[VR_U] + r[VR_BIAS];
    if (vr == VR_RAMP) return r[VR_RATE] * r[VR_CLOCK];
    return r[vr];
}

static int past(const Model *m, int vr, double t_end) { return t_end >= m->r[vr] - 1e-9; }

/* what a step does; returns 0 ok, 1 error, 2 discard, 3 terminate request */
static int advance(Model *m, double t, double h) {
    double t_end = t + h;
    if (m->terminated) return 1;
    if (m->r[VR_SLEEP_S] > 0) {
        struct timespec ts;
        ts.tv_sec = (time_t) m->r[VR_SLEEP_S];
        ts.tv_nsec = (long) ((m->r[VR_SLEEP_S] - (double) ts.tv_sec) * 1e9);
        nanosleep(&ts, NULL);
    }
    if (past(m, VR_ERROR_AT, t_end)) return 1;
    if (past(m, VR_DISCARD_AT, t_end)) return 2;
    m->r[VR_Y] = past(m, VR_NAN_AT, t_end) ? NAN : m->r[VR_GAIN] * m->r[VR_U] + m->r[VR_BIAS];
    m->r[VR_CLOCK] = t_end;
    m->r[VR_COUNT] += 1.0;
    if (past(m, VR_TERMINATE_AT, t_end)) {
        m->terminated = 1;
        return 3;
    }
    return 0;
}

static const char *why(int what) {
    return what == 3 ? "terminate_at reached" : what == 2 ? "discard_at reached"
         : "error_at reached or a step after terminate";
}

#define EXPORT __attribute__((visibility("default")))

#if FMI_VERSION == 2
/* ------------------------------------------------------------------------------------------ */
#include "fmi2FunctionTypes.h"

static void log_msg(Model *m, fmi2Status status, const char *msg) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *) m->logger;
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, m->name, status, "logStatusError", msg);
}

EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void) c; (void) on; (void) n; (void) cat; return fmi2OK;
}
EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                                     const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void) guid; (void) res; (void) visible; (void) logging;
    if (type != fmi2CoSimulation) return NULL;
    Model *m = calloc(1, sizeof(Model));
    reset(m);
    m->logger = (void *) cb;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "cs_probe");
    return m;
}
EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start, fmi2Boolean sd,
                                      fmi2Real stop) {
    (void) td; (void) tol; (void) sd; (void) stop;
    ((Model *) c)->r[VR_CLOCK] = start;
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void) c; return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = c;
    m->r[VR_Y] = get_real(m, VR_Y);
    m->initializing = 0;
    return fmi2OK;
}
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void) c; return fmi2OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { reset(c); return fmi2OK; }
EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR) { log_msg(c, fmi2Error, "fmi2GetReal: no such variable"); return fmi2Error; }
        v[k] = get_real(c, (int) vr[k]);
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR) { log_msg(c, fmi2Error, "fmi2SetReal: no such variable"); return fmi2Error; }
        ((Model *) c)->r[vr[k]] = v[k];
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    (void) no_prior;
    int what = advance(c, t, h);
    if (what == 0) return fmi2OK;
    log_msg(c, what == 1 ? fmi2Error : fmi2Discard, why(what));
    return what == 1 ? fmi2Error : fmi2Discard;
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (s != fmi2Terminated) return fmi2Discard;
    *value = ((Model *) c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void) c; (void) s; (void) value; return fmi2Discard;
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void) c; (void) s; (void) value; return fmi2Discard;
}

/* everything else fmpy looks up but this model does not use: an error if ever called */
#define STUB(name) EXPORT int name(void) { return fmi2Error; }
STUB(fmi2GetInteger) STUB(fmi2GetBoolean) STUB(fmi2GetString) STUB(fmi2SetInteger) STUB(fmi2SetBoolean)
STUB(fmi2SetString) STUB(fmi2GetFMUstate) STUB(fmi2SetFMUstate) STUB(fmi2FreeFMUstate) STUB(fmi2SerializedFMUstateSize)
STUB(fmi2SerializeFMUstate) STUB(fmi2DeSerializeFMUstate) STUB(fmi2GetDirectionalDerivative)
STUB(fmi2SetRealInputDerivatives) STUB(fmi2GetRealOutputDerivatives) STUB(fmi2CancelStep)
STUB(fmi2GetIntegerStatus) STUB(fmi2GetStringStatus)
STUB(fmi2EnterEventMode) STUB(fmi2NewDiscreteStates) STUB(fmi2EnterContinuousTimeMode) STUB(fmi2CompletedIntegratorStep)
STUB(fmi2SetTime) STUB(fmi2SetContinuousStates) STUB(fmi2GetDerivatives) STUB(fmi2GetEventIndicators)
STUB(fmi2GetContinuousStates) STUB(fmi2GetNominalsOfContinuousStates)

#else
/* ------------------------------------------------------------------------------------------ */
#include "fmi3FunctionTypes.h"

static void log_msg(Model *m, fmi3Status status, const char *msg) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback) m->logger;
    if (log) log(m->env, status, status == fmi3OK ? "logEvents" : "logStatusError", msg);
}

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }
EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void) c; (void) on; (void) n; (void) cat; return fmi3OK;
}
EXPORT fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                                fmi3Boolean logging, fmi3Boolean event_mode, fmi3Boolean early_return,
                                                const fmi3ValueReference required[], size_t n_required,
                                                fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                                fmi3IntermediateUpdateCallback update) {
    (void) token; (void) res; (void) visible; (void) logging; (void) event_mode; (void) early_return;
    (void) required; (void) n_required; (void) update;
    Model *m = calloc(1, sizeof(Model));
    reset(m);
    m->logger = (void *) log;
    m->env = env;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "cs_probe");
    return m;
}
EXPORT void fmi3FreeInstance(fmi3Instance c) { free(c); }
EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 start,
                                              fmi3Boolean sd, fmi3Float64 stop) {
    (void) td; (void) tol; (void) sd; (void) stop;
    ((Model *) c)->r[VR_CLOCK] = start;
    return fmi3OK;
}
EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Model *m = c;
    m->r[VR_Y] = get_real(m, VR_Y);
    m->initializing = 0;
    return fmi3OK;
}
EXPORT fmi3Status fmi3Terminate(fmi3Instance c) { (void) c; return fmi3OK; }
EXPORT fmi3Status fmi3Reset(fmi3Instance c) { reset(c); return fmi3OK; }
EXPORT fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    if (nv != n) { log_msg(c, fmi3Error, "fmi3GetFloat64: nValues != nValueReferences"); return fmi3Error; }
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR) { log_msg(c, fmi3Error, "fmi3GetFloat64: no such variable"); return fmi3Error; }
        v[k] = get_real(c, (int) vr[k]);
    }
    return fmi3OK;
}
EXPORT fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[],
                                 size_t nv) {
    if (nv != n) { log_msg(c, fmi3Error, "fmi3SetFloat64: nValues != nValueReferences"); return fmi3Error; }
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR) { log_msg(c, fmi3Error, "fmi3SetFloat64: no such variable"); return fmi3Error; }
        ((Model *) c)->r[vr[k]] = v[k];
    }
    return fmi3OK;
}
EXPORT fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_set_prior,
                             fmi3Boolean *event_needed, fmi3Boolean *terminate, fmi3Boolean *early_return,
                             fmi3Float64 *last_time) {
    (void) no_set_prior;
    int what = advance(c, t, h);
    *event_needed = fmi3False;
    *early_return = fmi3False;
    *terminate = what == 3 ? fmi3True : fmi3False;
    *last_time = t + h;
    if (what == 3) log_msg(c, fmi3OK, why(what));
    else if (what) log_msg(c, what == 1 ? fmi3Error : fmi3Discard, why(what));
    return what == 1 ? fmi3Error : what == 2 ? fmi3Discard : fmi3OK;
}

/* everything else fmpy looks up but this model does not use: an error if ever called */
#define STUB(name) EXPORT int name(void) { return fmi3Error; }
STUB(fmi3InstantiateModelExchange) STUB(fmi3InstantiateScheduledExecution) STUB(fmi3EnterConfigurationMode)
STUB(fmi3ExitConfigurationMode) STUB(fmi3EnterStepMode) STUB(fmi3EnterEventMode) STUB(fmi3ActivateModelPartition)
STUB(fmi3EvaluateDiscreteStates) STUB(fmi3UpdateDiscreteStates) STUB(fmi3EnterContinuousTimeMode)
STUB(fmi3CompletedIntegratorStep) STUB(fmi3SetTime) STUB(fmi3SetContinuousStates)
STUB(fmi3GetContinuousStateDerivatives) STUB(fmi3GetEventIndicators) STUB(fmi3GetContinuousStates)
STUB(fmi3GetNominalsOfContinuousStates) STUB(fmi3GetNumberOfEventIndicators) STUB(fmi3GetNumberOfContinuousStates)
STUB(fmi3GetFloat32) STUB(fmi3SetFloat32) STUB(fmi3GetInt8) STUB(fmi3SetInt8) STUB(fmi3GetUInt8) STUB(fmi3SetUInt8)
STUB(fmi3GetInt16) STUB(fmi3SetInt16) STUB(fmi3GetUInt16) STUB(fmi3SetUInt16) STUB(fmi3GetInt32) STUB(fmi3SetInt32)
STUB(fmi3GetUInt32) STUB(fmi3SetUInt32) STUB(fmi3GetInt64) STUB(fmi3SetInt64) STUB(fmi3GetUInt64) STUB(fmi3SetUInt64)
STUB(fmi3GetBoolean) STUB(fmi3SetBoolean) STUB(fmi3GetString) STUB(fmi3SetString) STUB(fmi3GetBinary) STUB(fmi3SetBinary)
STUB(fmi3GetClock) STUB(fmi3SetClock) STUB(fmi3GetIntervalDecimal) STUB(fmi3SetIntervalDecimal)
STUB(fmi3GetIntervalFraction) STUB(fmi3SetIntervalFraction) STUB(fmi3GetShiftDecimal) STUB(fmi3SetShiftDecimal)
STUB(fmi3GetShiftFraction) STUB(fmi3SetShiftFraction) STUB(fmi3GetFMUState) STUB(fmi3SetFMUState)
STUB(fmi3FreeFMUState) STUB(fmi3SerializedFMUStateSize) STUB(fmi3SerializeFMUState) STUB(fmi3DeserializeFMUState)
STUB(fmi3GetDirectionalDerivative) STUB(fmi3GetAdjointDerivative) STUB(fmi3GetOutputDerivatives)
STUB(fmi3GetNumberOfVariableDependencies) STUB(fmi3GetVariableDependencies)
#endif
