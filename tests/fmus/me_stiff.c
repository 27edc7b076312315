/* Stiff Model Exchange test FMU (FMI 2.0 or 3.0, -DFMI_VERSION=2|3): x' = -lambda (x - u), x(0) = 1.
 *
 * With lambda = 1e4 explicit RK4 is stable only for substeps below about 2.8 / lambda = 0.28 ms:
 * the default substep of a 10 ms communication step (1 ms) makes x grow by a factor of about 290
 * per substep until it overflows. The exact solution is u + (1 - u) exp(-lambda t).
 * At the time event t_stop (default never) the model asks to end the simulation
 * (terminateSimulation from fmi2NewDiscreteStates / fmi3UpdateDiscreteStates).
 * Value references: x 0, der(x) 1, u 2, lambda 3, t_stop 4 (the model description is written by c_fmu.py).
 */
#include <stdlib.h>
#include <string.h>

#define UNUSED(x) (void)(x)

enum { VR_X = 0, VR_DX, VR_U, VR_LAMBDA, VR_T_STOP, N_VR };

typedef struct {
    double r[N_VR];
    double time;
} Model;

static Model *new_model(void) {
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->r[VR_X] = 1.0;
    m->r[VR_LAMBDA] = 1e4;
    m->r[VR_T_STOP] = 1e9;
    return m;
}

/* the event update: a time event at t_stop, where the model asks to end the simulation */
static int update(const Model *m, int *next_defined, double *next_time) {
    int stop = m->time >= m->r[VR_T_STOP] - 1e-12;
    *next_defined = !stop;
    *next_time = m->r[VR_T_STOP];
    return stop;
}

static double value(const Model *m, unsigned vr) {
    return vr == VR_DX ? -m->r[VR_LAMBDA] * (m->r[VR_X] - m->r[VR_U]) : m->r[vr];
}

/* (the FunctionTypes headers, not fmi?Functions.h: the stubs at the end have no real prototypes) */
#if FMI_VERSION == 2
/* ------------------------------------------------------------------------------------------ */
#include "fmi2FunctionTypes.h"
#define S fmi2Status
#define OK fmi2OK
#define ERR fmi2Error

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return "2.0"; }
S fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    UNUSED(c); UNUSED(on); UNUSED(n); UNUSED(cat);
    return OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    UNUSED(name); UNUSED(guid); UNUSED(res); UNUSED(cb); UNUSED(visible); UNUSED(logging);
    return type == fmi2ModelExchange ? new_model() : NULL;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
S fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start, fmi2Boolean sd, fmi2Real stop) {
    UNUSED(td); UNUSED(tol); UNUSED(sd); UNUSED(stop);
    ((Model *)c)->time = start;
    return OK;
}
S fmi2EnterInitializationMode(fmi2Component c) { UNUSED(c); return OK; }
S fmi2ExitInitializationMode(fmi2Component c) { UNUSED(c); return OK; }
S fmi2Terminate(fmi2Component c) { UNUSED(c); return OK; }
S fmi2Reset(fmi2Component c) { UNUSED(c); return ERR; }
S fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR) return ERR;
        v[k] = value((Model *)c, vr[k]);
    }
    return OK;
}
S fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || vr[k] == VR_DX) return ERR;
        ((Model *)c)->r[vr[k]] = v[k];
    }
    return OK;
}
S fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(v);
    return n ? ERR : OK;
}
S fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(v);
    return n ? ERR : OK;
}
S fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(v);
    return n ? ERR : OK;
}
S fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    UNUSED(c); UNUSED(vr); UNUSED(v);
    return n ? ERR : OK;
}
S fmi2EnterEventMode(fmi2Component c) { UNUSED(c); return OK; }
S fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *ei) {
    int defined;
    double next;
    memset(ei, 0, sizeof *ei);
    ei->terminateSimulation = update((Model *)c, &defined, &next) ? fmi2True : fmi2False;
    ei->nextEventTimeDefined = defined ? fmi2True : fmi2False;
    ei->nextEventTime = next;
    return OK;
}
S fmi2EnterContinuousTimeMode(fmi2Component c) { UNUSED(c); return OK; }
S fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term) {
    UNUSED(c); UNUSED(noSet);
    *enter = *term = fmi2False;
    return OK;
}
S fmi2SetTime(fmi2Component c, fmi2Real t) { ((Model *)c)->time = t; return OK; }
S fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if (nx != 1) return ERR;
    ((Model *)c)->r[VR_X] = x[0];
    return OK;
}
S fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (nx != 1) return ERR;
    x[0] = ((Model *)c)->r[VR_X];
    return OK;
}
S fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    if (nx != 1) return ERR;
    dx[0] = value((Model *)c, VR_DX);
    return OK;
}
S fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) { UNUSED(c); UNUSED(z); return nz ? ERR : OK; }
S fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    UNUSED(c);
    for (size_t k = 0; k < nx; k++) x[k] = 1.0;
    return OK;
}

/* everything else fmpy looks up but this model does not use: an error if ever called */
#define STUB(name) int name(void) { return fmi2Error; }
STUB(fmi2GetString) STUB(fmi2SetString) STUB(fmi2GetFMUstate) STUB(fmi2SetFMUstate) STUB(fmi2FreeFMUstate)
STUB(fmi2SerializedFMUstateSize) STUB(fmi2SerializeFMUstate) STUB(fmi2DeSerializeFMUstate)
STUB(fmi2GetDirectionalDerivative)

#else
/* ------------------------------------------------------------------------------------------ */
#include "fmi3FunctionTypes.h"
#define S fmi3Status
#define OK fmi3OK
#define ERR fmi3Error

const char *fmi3GetVersion(void) { return "3.0"; }
S fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    UNUSED(c); UNUSED(on); UNUSED(n); UNUSED(cat);
    return OK;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
                                          fmi3Boolean logging, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback log) {
    UNUSED(name); UNUSED(token); UNUSED(res); UNUSED(visible); UNUSED(logging); UNUSED(env); UNUSED(log);
    return new_model();
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
S fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 start, fmi3Boolean sd,
                              fmi3Float64 stop) {
    UNUSED(td); UNUSED(tol); UNUSED(sd); UNUSED(stop);
    ((Model *)c)->time = start;
    return OK;
}
S fmi3ExitInitializationMode(fmi3Instance c) { UNUSED(c); return OK; }
S fmi3EnterEventMode(fmi3Instance c) { UNUSED(c); return OK; }
S fmi3Terminate(fmi3Instance c) { UNUSED(c); return OK; }
S fmi3Reset(fmi3Instance c) { UNUSED(c); return ERR; }
S fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    UNUSED(nv);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == 999) { v[k] = ((Model *)c)->time; continue; }
        if (vr[k] >= N_VR) return ERR;
        v[k] = value((Model *)c, vr[k]);
    }
    return OK;
}
S fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    UNUSED(nv);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= N_VR || vr[k] == VR_DX) return ERR;
        ((Model *)c)->r[vr[k]] = v[k];
    }
    return OK;
}
S fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    UNUSED(c); UNUSED(vr); UNUSED(v); UNUSED(nv);
    return n ? ERR : OK;
}
S fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
    UNUSED(c); UNUSED(vr); UNUSED(v); UNUSED(nv);
    return n ? ERR : OK;
}
S fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
    UNUSED(c); UNUSED(vr); UNUSED(v); UNUSED(nv);
    return n ? ERR : OK;
}
S fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Boolean v[], size_t nv) {
    UNUSED(c); UNUSED(vr); UNUSED(v); UNUSED(nv);
    return n ? ERR : OK;
}
S fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *need, fmi3Boolean *term, fmi3Boolean *nominals,
                           fmi3Boolean *values, fmi3Boolean *defined, fmi3Float64 *next) {
    int d;
    *need = *nominals = *values = fmi3False;
    *term = update((Model *)c, &d, next) ? fmi3True : fmi3False;
    *defined = d ? fmi3True : fmi3False;
    return OK;
}
S fmi3EnterContinuousTimeMode(fmi3Instance c) { UNUSED(c); return OK; }
S fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean *enter, fmi3Boolean *term) {
    UNUSED(c); UNUSED(noSet);
    *enter = *term = fmi3False;
    return OK;
}
S fmi3SetTime(fmi3Instance c, fmi3Float64 t) { ((Model *)c)->time = t; return OK; }
S fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    if (nx != 1) return ERR;
    ((Model *)c)->r[VR_X] = x[0];
    return OK;
}
S fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    if (nx != 1) return ERR;
    x[0] = ((Model *)c)->r[VR_X];
    return OK;
}
S fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx) {
    if (nx != 1) return ERR;
    dx[0] = value((Model *)c, VR_DX);
    return OK;
}
S fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz) { UNUSED(c); UNUSED(z); return nz ? ERR : OK; }
S fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    UNUSED(c);
    for (size_t k = 0; k < nx; k++) x[k] = 1.0;
    return OK;
}
S fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { UNUSED(c); *n = 1; return OK; }
S fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { UNUSED(c); *n = 0; return OK; }

#define STUB(name) int name(void) { return fmi3Error; }
STUB(fmi3InstantiateCoSimulation) STUB(fmi3InstantiateScheduledExecution) STUB(fmi3EnterConfigurationMode)
STUB(fmi3ExitConfigurationMode) STUB(fmi3EnterStepMode) STUB(fmi3DoStep) STUB(fmi3ActivateModelPartition)
STUB(fmi3EvaluateDiscreteStates) STUB(fmi3GetFloat32) STUB(fmi3SetFloat32) STUB(fmi3GetInt8) STUB(fmi3SetInt8)
STUB(fmi3GetUInt8) STUB(fmi3SetUInt8) STUB(fmi3GetInt16) STUB(fmi3SetInt16) STUB(fmi3GetUInt16) STUB(fmi3SetUInt16)
STUB(fmi3GetUInt32) STUB(fmi3SetUInt32) STUB(fmi3GetInt64) STUB(fmi3SetInt64) STUB(fmi3GetUInt64) STUB(fmi3SetUInt64)
STUB(fmi3GetString) STUB(fmi3SetString) STUB(fmi3GetBinary) STUB(fmi3SetBinary)
STUB(fmi3GetClock) STUB(fmi3SetClock) STUB(fmi3GetIntervalDecimal) STUB(fmi3SetIntervalDecimal)
STUB(fmi3GetIntervalFraction) STUB(fmi3SetIntervalFraction) STUB(fmi3GetShiftDecimal) STUB(fmi3SetShiftDecimal)
STUB(fmi3GetShiftFraction) STUB(fmi3SetShiftFraction) STUB(fmi3GetFMUState) STUB(fmi3SetFMUState)
STUB(fmi3FreeFMUState) STUB(fmi3SerializedFMUStateSize) STUB(fmi3SerializeFMUState) STUB(fmi3DeserializeFMUState)
STUB(fmi3GetDirectionalDerivative) STUB(fmi3GetAdjointDerivative) STUB(fmi3GetOutputDerivatives)
STUB(fmi3GetNumberOfVariableDependencies) STUB(fmi3GetVariableDependencies)
#endif
