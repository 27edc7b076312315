/* Test Model Exchange FMU (FMI 2.0 or 3.0, chosen with -DFMI_VERSION=2|3) with every kind of event.
 *
 * States: a bouncing ball (h, v; state event on impact, e = restitution), a first-order lag
 * x' = (u - x)/tau (analytic solution for the convergence tests), and a ramp' = level where
 * level steps from 0 to 1 at the time event t_switch. step_every > 0 asks for event mode after
 * every step_every-th completed integrator step (step events, counted in step_events). The integer
 * input boost adds to u; like a strict FMU it may only be set in initialization or event mode.
 * The modelDescription.xml is written by me_build.py; value references are the VR_ constants.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum {
    VR_H = 0, VR_DER_H, VR_V, VR_DER_V, VR_X, VR_DER_X, VR_RAMP, VR_DER_RAMP, VR_U, VR_G, VR_E, VR_TAU,
    VR_T_SWITCH, VR_LEVEL, VR_T_BOUNCE, VR_T_EVENT, VR_BOUNCES, VR_STEP_EVERY, VR_STEP_EVENTS, VR_Z, VR_BOOST, N_VR
};
#define NX 4
#define NZ 1

typedef struct {
    double time;
    double r[N_VR];
    int i[N_VR];
    long completed_steps;
    int step_event_pending;
    int discrete_mode;  /* initialization or event mode: discrete inputs may change */
    void *logger;       /* FMI 2 callbacks or FMI 3 log function */
    void *env;
    char name[64];
} Model;

static const int STATE_VR[NX] = {VR_H, VR_V, VR_X, VR_RAMP};

static void reset(Model *m) {
    memset(m->r, 0, sizeof m->r);
    memset(m->i, 0, sizeof m->i);
    m->r[VR_H] = 1.0; m->r[VR_V] = 0.0; m->r[VR_X] = 0.0; m->r[VR_RAMP] = 0.0;
    m->r[VR_U] = 1.0; m->r[VR_G] = 9.81; m->r[VR_E] = 0.7; m->r[VR_TAU] = 0.1; m->r[VR_T_SWITCH] = 0.3337;
    m->r[VR_T_BOUNCE] = -1.0; m->r[VR_T_EVENT] = -1.0;
    m->completed_steps = 0; m->step_event_pending = 0;
    m->discrete_mode = 1;   /* instantiated: inputs may be set */
}

static double get_real(Model *m, int vr) {
    const double *r = m->r;
    switch (vr) {
    case VR_DER_H: return r[VR_V];
    case VR_DER_V: return -r[VR_G];
    case VR_DER_X: return (r[VR_U] + m->i[VR_BOOST] - r[VR_X]) / r[VR_TAU];
    case VR_DER_RAMP: return r[VR_LEVEL];
    case VR_Z: return (r[VR_V] < 0 || r[VR_H] < 0) ? r[VR_H] : 1.0;
    default: return r[vr];
    }
}

/* the discrete update at an event; returns whether continuous states changed */
static int update(Model *m, int *next_defined, double *next_time) {
    int changed = 0;
    double *r = m->r;
    if (r[VR_H] <= 0 && r[VR_V] < 0) {
        r[VR_V] = -r[VR_E] * r[VR_V];
        r[VR_H] = 0.0;
        m->i[VR_BOUNCES]++;
        r[VR_T_BOUNCE] = m->time;
        changed = 1;
    }
    if (r[VR_LEVEL] == 0.0 && m->time >= r[VR_T_SWITCH]) {
        r[VR_LEVEL] = 1.0;
        r[VR_T_EVENT] = m->time;
    }
    if (m->step_event_pending) {
        m->i[VR_STEP_EVENTS]++;
        m->step_event_pending = 0;
    }
    *next_defined = r[VR_LEVEL] == 0.0;
    *next_time = r[VR_T_SWITCH];
    return changed;
}

static int completed(Model *m) {
    m->completed_steps++;
    if (m->i[VR_STEP_EVERY] > 0 && m->completed_steps % m->i[VR_STEP_EVERY] == 0) {
        m->step_event_pending = 1;
        return 1;
    }
    return 0;
}

static int is_int(int vr) { return vr == VR_BOUNCES || vr == VR_STEP_EVERY || vr == VR_STEP_EVENTS || vr == VR_BOOST; }
static int is_real(int vr) { return vr >= 0 && vr < N_VR && !is_int(vr); }

#if FMI_VERSION == 2
/* ------------------------------------------------------------------------------------------ */
#include "fmi2FunctionTypes.h"
#define EXPORT __attribute__((visibility("default")))
#define OK fmi2OK
#define ERR fmi2Error

static void log_error(Model *m, const char *msg) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *) m->logger;
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, m->name, fmi2Error, "logStatusError", msg);
}

EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) { return OK; }

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                                     const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2ModelExchange) return NULL;
    Model *m = calloc(1, sizeof(Model));
    reset(m);
    m->logger = (void *) cb;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "me_ball");
    return m;
}
EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }
EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start, fmi2Boolean sd, fmi2Real stop) {
    ((Model *) c)->time = start; return OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { ((Model *) c)->discrete_mode = 1; return OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return OK; }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { reset((Model *) c); return OK; }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) {
        if (!is_real((int) vr[k])) { log_error(c, "fmi2GetReal: not a Real"); return ERR; }
        v[k] = get_real((Model *) c, (int) vr[k]);
    }
    return OK;
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    for (size_t k = 0; k < n; k++) {
        if (!is_int((int) vr[k])) { log_error(c, "fmi2GetInteger: not an Integer"); return ERR; }
        v[k] = ((Model *) c)->i[vr[k]];
    }
    return OK;
}
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return ERR; }
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return ERR; }
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) {
        if (!is_real((int) vr[k])) { log_error(c, "fmi2SetReal: not a Real"); return ERR; }
        ((Model *) c)->r[vr[k]] = v[k];
    }
    return OK;
}
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    for (size_t k = 0; k < n; k++) {
        if (!is_int((int) vr[k])) { log_error(c, "fmi2SetInteger: not an Integer"); return ERR; }
        if (vr[k] == VR_BOOST && !((Model *) c)->discrete_mode) {
            log_error(c, "fmi2SetInteger: boost is a discrete input, set it in event mode"); return ERR;
        }
        ((Model *) c)->i[vr[k]] = v[k];
    }
    return OK;
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return ERR; }
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return ERR; }
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return ERR; }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return ERR; }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return ERR; }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return ERR; }
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return ERR; }
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return ERR; }
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return ERR; }

EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) { ((Model *) c)->discrete_mode = 1; return OK; }
EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *ei) {
    int defined; double next;
    ei->valuesOfContinuousStatesChanged = update((Model *) c, &defined, &next) ? fmi2True : fmi2False;
    ei->newDiscreteStatesNeeded = fmi2False;
    ei->terminateSimulation = fmi2False;
    ei->nominalsOfContinuousStatesChanged = fmi2False;
    ei->nextEventTimeDefined = defined ? fmi2True : fmi2False;
    ei->nextEventTime = next;
    return OK;
}
EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ((Model *) c)->discrete_mode = 0; return OK; }
EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term) {
    *enter = completed((Model *) c) ? fmi2True : fmi2False;
    *term = fmi2False;
    return OK;
}
EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Model *) c)->time = t; return OK; }
EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if (nx != NX) return ERR;
    for (int k = 0; k < NX; k++) ((Model *) c)->r[STATE_VR[k]] = x[k];
    return OK;
}
EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    if (nx != NX) return ERR;
    for (int k = 0; k < NX; k++) dx[k] = get_real((Model *) c, STATE_VR[k] + 1);
    return OK;
}
EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    if (nz != NZ) return ERR;
    z[0] = get_real((Model *) c, VR_Z);
    return OK;
}
EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (nx != NX) return ERR;
    for (int k = 0; k < NX; k++) x[k] = ((Model *) c)->r[STATE_VR[k]];
    return OK;
}
EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    for (size_t k = 0; k < nx; k++) x[k] = 1.0;
    return OK;
}

#else
/* ------------------------------------------------------------------------------------------ */
#include "fmi3FunctionTypes.h"
#define EXPORT __attribute__((visibility("default")))
#define OK fmi3OK
#define ERR fmi3Error

static void log_error(Model *m, const char *msg) {
    fmi3LogMessageCallback log = (fmi3LogMessageCallback) m->logger;
    if (log) log(m->env, fmi3Error, "logStatusError", msg);
}

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }
EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return OK; }
EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                                 fmi3Boolean logging, fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    Model *m = calloc(1, sizeof(Model));
    reset(m);
    m->logger = (void *) log;
    m->env = env;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "me_ball");
    return m;
}
EXPORT void fmi3FreeInstance(fmi3Instance c) { free(c); }
EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 start,
                                              fmi3Boolean sd, fmi3Float64 stop) {
    ((Model *) c)->time = start; ((Model *) c)->discrete_mode = 1; return OK;
}
EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { return OK; }
EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance c) { ((Model *) c)->discrete_mode = 1; return OK; }
EXPORT fmi3Status fmi3Terminate(fmi3Instance c) { return OK; }
EXPORT fmi3Status fmi3Reset(fmi3Instance c) { reset((Model *) c); return OK; }
EXPORT fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    for (size_t k = 0; k < n; k++) {
        if (!is_real((int) vr[k])) { log_error(c, "fmi3GetFloat64: not a Float64"); return ERR; }
        v[k] = get_real((Model *) c, (int) vr[k]);
    }
    return OK;
}
EXPORT fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    for (size_t k = 0; k < n; k++) {
        if (!is_real((int) vr[k])) { log_error(c, "fmi3SetFloat64: not a Float64"); return ERR; }
        ((Model *) c)->r[vr[k]] = v[k];
    }
    return OK;
}
EXPORT fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    for (size_t k = 0; k < n; k++) {
        if (!is_int((int) vr[k])) { log_error(c, "fmi3GetInt32: not an Int32"); return ERR; }
        v[k] = ((Model *) c)->i[vr[k]];
    }
    return OK;
}
EXPORT fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
    for (size_t k = 0; k < n; k++) {
        if (!is_int((int) vr[k])) { log_error(c, "fmi3SetInt32: not an Int32"); return ERR; }
        if (vr[k] == VR_BOOST && !((Model *) c)->discrete_mode) {
            log_error(c, "fmi3SetInt32: boost is a discrete input, set it in event mode"); return ERR;
        }
        ((Model *) c)->i[vr[k]] = v[k];
    }
    return OK;
}
EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *need, fmi3Boolean *term, fmi3Boolean *nominals,
                                           fmi3Boolean *values, fmi3Boolean *defined, fmi3Float64 *next) {
    int d; double t;
    *values = update((Model *) c, &d, &t) ? fmi3True : fmi3False;
    *need = fmi3False; *term = fmi3False; *nominals = fmi3False;
    *defined = d ? fmi3True : fmi3False;
    *next = t;
    return OK;
}
EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { ((Model *) c)->discrete_mode = 0; return OK; }
EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean *enter, fmi3Boolean *term) {
    *enter = completed((Model *) c) ? fmi3True : fmi3False;
    *term = fmi3False;
    return OK;
}
EXPORT fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { ((Model *) c)->time = t; return OK; }
EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    if (nx != NX) return ERR;
    for (int k = 0; k < NX; k++) ((Model *) c)->r[STATE_VR[k]] = x[k];
    return OK;
}
EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    if (nx != NX) return ERR;
    for (int k = 0; k < NX; k++) dx[k] = get_real((Model *) c, STATE_VR[k] + 1);
    return OK;
}
EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) {
    if (nz != NZ) return ERR;
    z[0] = get_real((Model *) c, VR_Z);
    return OK;
}
EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    if (nx != NX) return ERR;
    for (int k = 0; k < NX; k++) x[k] = ((Model *) c)->r[STATE_VR[k]];
    return OK;
}
EXPORT fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    for (size_t k = 0; k < nx; k++) x[k] = 1.0;
    return OK;
}
EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { *n = NZ; return OK; }
EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { *n = NX; return OK; }

/* everything else fmpy looks up but this model does not use: an error if ever called */
#define STUB(name) EXPORT int name(void) { return ERR; }
STUB(fmi3InstantiateCoSimulation) STUB(fmi3InstantiateScheduledExecution) STUB(fmi3EnterConfigurationMode)
STUB(fmi3ExitConfigurationMode) STUB(fmi3EnterStepMode) STUB(fmi3DoStep) STUB(fmi3ActivateModelPartition)
STUB(fmi3EvaluateDiscreteStates) STUB(fmi3GetFloat32) STUB(fmi3SetFloat32) STUB(fmi3GetInt8) STUB(fmi3SetInt8)
STUB(fmi3GetUInt8) STUB(fmi3SetUInt8) STUB(fmi3GetInt16) STUB(fmi3SetInt16) STUB(fmi3GetUInt16) STUB(fmi3SetUInt16)
STUB(fmi3GetUInt32) STUB(fmi3SetUInt32) STUB(fmi3GetInt64) STUB(fmi3SetInt64) STUB(fmi3GetUInt64) STUB(fmi3SetUInt64)
STUB(fmi3GetBoolean) STUB(fmi3SetBoolean) STUB(fmi3GetString) STUB(fmi3SetString) STUB(fmi3GetBinary) STUB(fmi3SetBinary)
STUB(fmi3GetClock) STUB(fmi3SetClock) STUB(fmi3GetIntervalDecimal) STUB(fmi3SetIntervalDecimal)
STUB(fmi3GetIntervalFraction) STUB(fmi3SetIntervalFraction) STUB(fmi3GetShiftDecimal) STUB(fmi3SetShiftDecimal)
STUB(fmi3GetShiftFraction) STUB(fmi3SetShiftFraction) STUB(fmi3GetFMUState) STUB(fmi3SetFMUState)
STUB(fmi3FreeFMUState) STUB(fmi3SerializedFMUStateSize) STUB(fmi3SerializeFMUState) STUB(fmi3DeserializeFMUState)
STUB(fmi3GetDirectionalDerivative) STUB(fmi3GetAdjointDerivative) STUB(fmi3GetOutputDerivatives)
STUB(fmi3GetNumberOfVariableDependencies) STUB(fmi3GetVariableDependencies)
#endif
