/* Co-simulation test FMU (FMI 2.0 or 3.0, -DFMI_VERSION=2|3): y = u + t, and at the first step that
 * reaches stop_time an outcome chosen by a parameter:
 *
 *   outcome 0  a terminate request: FMI 2 fmi2DoStep returns fmi2Discard with fmi2Terminated = true
 *              (fmi2LastSuccessfulTime = the step's end); FMI 3 fmi3DoStep returns OK with
 *              terminateSimulation = true. The step is completed: y is valid at the step's end.
 *   outcome 1..4  fmi2DoStep/fmi3DoStep returns Warning, Discard (no terminate request), Error, Fatal.
 *
 * Logging: the reason is logged at the outcome's status. chatty = 1 logs one OK message (category
 * logEvents) per FMI call if debug logging is on for that category, as a well-behaved FMU does;
 * chatty = 2 logs it on every call whatever the settings (a careless FMU).
 * Value references: see the VR_ constants; the model description is written by the test (c_fmu.py).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define UNUSED(x) (void)(x)

enum { VR_U = 0, VR_Y, VR_STOP_TIME, VR_OUTCOME, VR_CHATTY, VR_CALLS, N_VR };

typedef struct {
    double r[N_VR];
    int i[N_VR];
    double time;
    int done;           /* the outcome happened */
    int terminated;     /* FMI 2: asked to terminate */
    int logging_on;
    int log_events;     /* the logEvents category is on */
    const void *logger; /* FMI 2 callbacks / FMI 3 log function */
    void *env;
    char name[64];
} Model;

static int is_int(unsigned vr) { return vr == VR_OUTCOME || vr == VR_CHATTY || vr == VR_CALLS; }

static void reset(Model *m) {
    memset(m->r, 0, sizeof m->r);
    memset(m->i, 0, sizeof m->i);
    m->r[VR_STOP_TIME] = 1e9;
    m->time = 0.0;
    m->done = m->terminated = 0;
}

static void emit(Model *m, int status, const char *category, const char *text);

/* one message per FMI call, if the model is chatty */
static void chatter(Model *m, const char *function, double value) {
    m->i[VR_CALLS]++;
    if (m->i[VR_CHATTY] == 2 || (m->i[VR_CHATTY] == 1 && m->logging_on && m->log_events)) {
        char text[160];
        snprintf(text, sizeof text, "%s called (call %d, t = %g, value %g)", function, m->i[VR_CALLS], m->time, value);
        emit(m, 0, "logEvents", text);
    }
}

static void set_categories(Model *m, int on, size_t n, const char *const categories[]) {
    m->logging_on = on;
    m->log_events = on && n == 0;
    for (size_t k = 0; k < n; k++) {
        if (categories[k] && strcmp(categories[k], "logEvents") == 0) m->log_events = on;
    }
}

static Model *new_model(const char *name, int logging_on, const void *logger, void *env) {
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    reset(m);
    m->logging_on = logging_on;
    m->log_events = logging_on;
    m->logger = logger;
    m->env = env;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "stepper");
    return m;
}

/* the step: returns the outcome's FMI status (0 OK) */
static int step(Model *m, double t, double h) {
    chatter(m, "doStep", h);
    m->time = t + h;
    m->r[VR_Y] = m->r[VR_U] + m->time;
    if (m->done || m->time < m->r[VR_STOP_TIME] - 1e-12) return 0;
    m->done = 1;
    switch (m->i[VR_OUTCOME]) {
    case 0:
        m->terminated = 1;
        emit(m, 1, "logStatusWarning", "stop_time reached: asking to end the simulation");
        return -1;   /* the version-specific code turns this into its terminate request */
    case 1: emit(m, 1, "logStatusWarning", "stop_time reached: a warning"); return 1;
    case 2: emit(m, 2, "logStatusDiscard", "stop_time reached: step discarded"); return 2;
    case 3: emit(m, 3, "logStatusError", "stop_time reached: an error"); return 3;
    default: emit(m, 4, "logStatusFatal", "stop_time reached: fatal"); return 4;
    }
}

#if FMI_VERSION == 2
/* ------------------------------------------------------------------------------------------ */
#include "fmi2Functions.h"

static void emit(Model *m, int status, const char *category, const char *text) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)m->logger;
    /* a printf-style message: the master must format it */
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, m->name, (fmi2Status)status, category, "%s", text);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    set_categories((Model *)c, on, n, cat);
    return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    UNUSED(guid); UNUSED(res); UNUSED(visible);
    if (type != fmi2CoSimulation) return NULL;
    return new_model(name, logging, cb, NULL);
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start, fmi2Boolean sd,
                               fmi2Real stop) {
    UNUSED(td); UNUSED(tol); UNUSED(sd); UNUSED(stop);
    ((Model *)c)->time = start;
    chatter((Model *)c, "fmi2SetupExperiment", start);
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { chatter((Model *)c, "fmi2EnterInitializationMode", 0); return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { chatter((Model *)c, "fmi2ExitInitializationMode", 0); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { UNUSED(c); return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { reset((Model *)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || is_int(vr[k])) return fmi2Error;
        v[k] = m->r[vr[k]];
    }
    chatter(m, "fmi2GetReal", n ? v[0] : 0);
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || is_int(vr[k])) return fmi2Error;
        m->r[vr[k]] = v[k];
    }
    chatter(m, "fmi2SetReal", n ? v[0] : 0);
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || !is_int(vr[k])) return fmi2Error;
        v[k] = m->i[vr[k]];
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Model *m = (Model *)c;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || !is_int(vr[k])) return fmi2Error;
        m->i[vr[k]] = v[k];
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(v);
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(v);
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(v);
    return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(v);
    return n ? fmi2Error : fmi2OK;
}

/* not supported (fmpy looks every FMI 2 function up) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { UNUSED(c); UNUSED(s); return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { UNUSED(c); UNUSED(s); return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { UNUSED(c); UNUSED(s); return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    UNUSED(c); UNUSED(s); UNUSED(n);
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    UNUSED(c); UNUSED(s); UNUSED(b); UNUSED(n);
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    UNUSED(c); UNUSED(s); UNUSED(b); UNUSED(n);
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
    UNUSED(c); UNUSED(u); UNUSED(nu); UNUSED(z); UNUSED(nz); UNUSED(du); UNUSED(dz);
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(n); UNUSED(order); UNUSED(v);
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(n); UNUSED(order); UNUSED(v);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    int outcome;
    UNUSED(noSet);
    outcome = step((Model *)c, t, h);
    return outcome < 0 ? fmi2Discard : (fmi2Status)outcome;
}
fmi2Status fmi2CancelStep(fmi2Component c) { UNUSED(c); return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    UNUSED(c); UNUSED(s); UNUSED(v);
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Model *)c)->time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    UNUSED(c); UNUSED(s); UNUSED(v);
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s != fmi2Terminated) return fmi2Discard;
    *v = ((Model *)c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    UNUSED(c); UNUSED(s); UNUSED(v);
    return fmi2Discard;
}

#else
/* ------------------------------------------------------------------------------------------ */
#include "fmi3FunctionTypes.h"   /* (not fmi3Functions.h: the stubs below have no real prototypes) */

static void emit(Model *m, int status, const char *category, const char *text) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback)m->logger;
    if (log) log(m->env, (fmi3Status)status, category, text);
}

const char *fmi3GetVersion(void) { return "3.0"; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    set_categories((Model *)c, on, n, cat);
    return fmi3OK;
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean eventMode, fmi3Boolean earlyReturn,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    UNUSED(token); UNUSED(res); UNUSED(visible); UNUSED(eventMode); UNUSED(earlyReturn); UNUSED(required);
    UNUSED(nRequired); UNUSED(update);
    return new_model(name, logging, (const void *)log, env);
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean sd, fmi3Float64 stop) {
    UNUSED(td); UNUSED(tol); UNUSED(sd); UNUSED(stop);
    ((Model *)c)->time = start;
    chatter((Model *)c, "fmi3EnterInitializationMode", start);
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { chatter((Model *)c, "fmi3ExitInitializationMode", 0); return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { UNUSED(c); return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { UNUSED(c); return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { reset((Model *)c); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Model *m = (Model *)c;
    UNUSED(nv);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == 999) { v[k] = m->time; continue; }
        if (vr[k] >= N_VR || is_int(vr[k])) return fmi3Error;
        v[k] = m->r[vr[k]];
    }
    chatter(m, "fmi3GetFloat64", n ? v[0] : 0);
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Model *m = (Model *)c;
    UNUSED(nv);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || is_int(vr[k])) return fmi3Error;
        m->r[vr[k]] = v[k];
    }
    chatter(m, "fmi3SetFloat64", n ? v[0] : 0);
    return fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    Model *m = (Model *)c;
    UNUSED(nv);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || !is_int(vr[k])) return fmi3Error;
        v[k] = m->i[vr[k]];
    }
    return fmi3OK;
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
    Model *m = (Model *)c;
    UNUSED(nv);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || !is_int(vr[k])) return fmi3Error;
        m->i[vr[k]] = v[k];
    }
    return fmi3OK;
}
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
    UNUSED(c); UNUSED(vr); UNUSED(v); UNUSED(nv);
    return n ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Boolean v[], size_t nv) {
    UNUSED(c); UNUSED(vr); UNUSED(v); UNUSED(nv);
    return n ? fmi3Error : fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet, fmi3Boolean *eventNeeded,
                      fmi3Boolean *terminate, fmi3Boolean *earlyReturn, fmi3Float64 *lastTime) {
    Model *m = (Model *)c;
    int outcome;
    UNUSED(noSet);
    outcome = step(m, t, h);
    *eventNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminate = outcome < 0 ? fmi3True : fmi3False;
    *lastTime = m->time;
    return outcome < 0 ? fmi3OK : (fmi3Status)outcome;
}

/* everything else fmpy looks up but this model does not use: an error if ever called */
#define STUB(name) int name(void) { return fmi3Error; }
STUB(fmi3InstantiateModelExchange) STUB(fmi3InstantiateScheduledExecution) STUB(fmi3EnterConfigurationMode)
STUB(fmi3ExitConfigurationMode) STUB(fmi3ActivateModelPartition) STUB(fmi3EvaluateDiscreteStates)
STUB(fmi3UpdateDiscreteStates) STUB(fmi3EnterEventMode) STUB(fmi3EnterContinuousTimeMode)
STUB(fmi3CompletedIntegratorStep) STUB(fmi3SetTime) STUB(fmi3SetContinuousStates)
STUB(fmi3GetContinuousStateDerivatives) STUB(fmi3GetEventIndicators) STUB(fmi3GetContinuousStates)
STUB(fmi3GetNominalsOfContinuousStates) STUB(fmi3GetNumberOfEventIndicators) STUB(fmi3GetNumberOfContinuousStates)
STUB(fmi3GetFloat32) STUB(fmi3SetFloat32) STUB(fmi3GetInt8) STUB(fmi3SetInt8) STUB(fmi3GetUInt8) STUB(fmi3SetUInt8)
STUB(fmi3GetInt16) STUB(fmi3SetInt16) STUB(fmi3GetUInt16) STUB(fmi3SetUInt16) STUB(fmi3GetUInt32) STUB(fmi3SetUInt32)
STUB(fmi3GetInt64) STUB(fmi3SetInt64) STUB(fmi3GetUInt64) STUB(fmi3SetUInt64) STUB(fmi3GetString) STUB(fmi3SetString)
STUB(fmi3GetBinary) STUB(fmi3SetBinary) STUB(fmi3GetClock) STUB(fmi3SetClock) STUB(fmi3GetIntervalDecimal)
STUB(fmi3SetIntervalDecimal) STUB(fmi3GetIntervalFraction) STUB(fmi3SetIntervalFraction) STUB(fmi3GetShiftDecimal)
STUB(fmi3SetShiftDecimal) STUB(fmi3GetShiftFraction) STUB(fmi3SetShiftFraction) STUB(fmi3GetFMUState)
STUB(fmi3SetFMUState) STUB(fmi3FreeFMUState) STUB(fmi3SerializedFMUStateSize) STUB(fmi3SerializeFMUState)
STUB(fmi3DeserializeFMUState) STUB(fmi3GetDirectionalDerivative) STUB(fmi3GetAdjointDerivative)
STUB(fmi3GetOutputDerivatives) STUB(fmi3GetNumberOfVariableDependencies) STUB(fmi3GetVariableDependencies)
#endif
