/* A generic table FMU (FMI 2.0 co-simulation): plays back resources/table.csv on its outputs.
 *
 * The CSV has a header row "time,<col1>,...,<colN>" and one row per time stamp (non-decreasing).
 * Real value reference k (1..N) is column k, an output; Real VR 0 is the table time the outputs
 * belong to (a local). Integer VR N+1 is the parameter "interpolation": 0 linear, 1 hold; its
 * start value is read from resources/table.cfg ("interpolation = 1"), default 0.
 *
 * Timing: after fmi2DoStep(t, h) the outputs hold the table's value at t + h, the communication
 * point the step ends at (during initialization: the value at the start time). A master that
 * exchanges values at communication points (Jacobi, or this component stepping after its
 * consumers) therefore gives a consumer stepping from t_n the table's value at t_n.
 *
 * Values: linear interpolation between rows, or hold (the last row with time <= t, within
 * 1e-12 relative); before the first row and after the last the end values are held; at a
 * repeated time stamp (an event) the later row wins. Times t + h within 1e-4 h of the grid
 * start + n h are snapped onto it, so masters that accumulate t += h (round-off grows with the
 * step count: ~5e-12 s after 5000 steps of 1 ms) sample the same instants as start + n h.
 *
 * No model-specific code: the model description (generated per table) names the columns.
 */

#include <ctype.h>
#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MODEL_IDENTIFIER "cosim_table"

typedef enum { ST_INSTANTIATED, ST_INIT, ST_STEPPING, ST_TERMINATED, ST_ERROR } State;

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char *name;
    int debug;
    State state;
    size_t nrows, ncols;
    double *time;       /* nrows */
    double *values;     /* nrows x ncols, row-major */
    double *out;        /* ncols: the outputs at t_out */
    int interpolation;  /* 0 linear, 1 hold */
    double t_start, t_out;
} Table;

static void logmsg(const Table *tb, fmi2Status status, const char *category, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    if (!tb || !tb->logger) return;
    if (status == fmi2OK && !tb->debug) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    tb->logger(tb->env, tb->name ? tb->name : MODEL_IDENTIFIER, status, category, "%s", buf);
}

/* ---------------------------------------------------------------------------------------------
 * the table
 * ------------------------------------------------------------------------------------------ */

/* index of the last row with time <= x, or -1 when x is before the first row */
static long last_row_at_or_before(const Table *tb, double x) {
    size_t lo = 0, hi = tb->nrows;   /* answer in [lo - 1, hi - 1] */
    if (tb->nrows == 0 || x < tb->time[0]) return -1;
    while (hi - lo > 1) {
        size_t mid = lo + (hi - lo) / 2;
        if (tb->time[mid] <= x) lo = mid; else hi = mid;
    }
    return (long)lo;
}

/* the outputs at table time x (same arithmetic as numpy.interp, so results match bit for bit) */
static void evaluate(Table *tb, double x) {
    size_t k, n = tb->nrows, m = tb->ncols;
    long j;
    tb->t_out = x;
    if (tb->interpolation == 1) {
        j = last_row_at_or_before(tb, x + 1e-12 * (fabs(x) > 1.0 ? fabs(x) : 1.0));
        if (j < 0) j = 0;
        memcpy(tb->out, tb->values + (size_t)j * m, m * sizeof(double));
        return;
    }
    j = last_row_at_or_before(tb, x);
    if (j < 0) {
        memcpy(tb->out, tb->values, m * sizeof(double));
        return;
    }
    if ((size_t)j == n - 1 || tb->time[j] == x) {
        memcpy(tb->out, tb->values + (size_t)j * m, m * sizeof(double));
        return;
    }
    for (k = 0; k < m; k++) {
        double y0 = tb->values[(size_t)j * m + k], y1 = tb->values[(size_t)(j + 1) * m + k];
        double slope = (y1 - y0) / (tb->time[j + 1] - tb->time[j]);
        double y = slope * (x - tb->time[j]) + y0;
        if (isnan(y)) {
            y = slope * (x - tb->time[j + 1]) + y1;
            if (isnan(y) && y0 == y1) y = y0;
        }
        tb->out[k] = y;
    }
}

static int hexval(int c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* resources URI (file:///a/b, file:/a/b, file://localhost/a/b, or a plain path) -> path of a resource */
static char *resource_path(const char *uri, const char *file) {
    const char *p = uri;
    size_t len;
    char *path, *q;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    /* Windows: /C:/dir -> C:/dir */
    if (p[0] == '/' && isalpha((unsigned char)p[1]) && p[2] == ':') p += 1;
    len = strlen(p);
    path = (char *)malloc(len + strlen(file) + 2);
    if (!path) return NULL;
    for (q = path; *p; p++) {
        if (*p == '%' && hexval(p[1]) >= 0 && hexval(p[2]) >= 0) {
            *q++ = (char)(hexval(p[1]) * 16 + hexval(p[2]));
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    *q = '\0';
    if (q > path && q[-1] != '/' && q[-1] != '\\') *q++ = '/', *q = '\0';
    strcat(path, file);
    return path;
}

static char *read_file(const char *path, size_t *size) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    size_t cap = 0, len = 0, got;
    if (!f) return NULL;
    do {
        if (len + 4096 + 1 > cap) {
            char *nb;
            cap = cap ? 2 * cap : 65536;
            nb = (char *)realloc(buf, cap);
            if (!nb) { free(buf); fclose(f); return NULL; }
            buf = nb;
        }
        got = fread(buf + len, 1, cap - len - 1, f);
        len += got;
    } while (got > 0);
    fclose(f);
    buf[len] = '\0';
    *size = len;
    return buf;
}

/* parse the CSV into tb; returns NULL on success, else a message (static buffer) */
static const char *parse_csv(Table *tb, char *text) {
    static char msg[256];
    char *line = text, *next;
    size_t ncols = 0, cap = 0, row, lineno = 1;
    char sep = ',';
    /* header */
    next = strpbrk(line, "\r\n");
    if (next) *next = '\0';
    {
        const char *c;
        for (c = line; *c; c++) if (*c == ',') ncols++;
    }
    if (ncols < 1) return "the header needs a time column and at least one value column";
    tb->ncols = ncols;
    tb->nrows = 0;
    line = next ? next + 1 : line + strlen(line);
    {
        /* strtod follows LC_NUMERIC: in a host with a decimal-comma locale "0.5" must still read as 0.5 */
        const char dp = localeconv()->decimal_point[0];
        char *c;
        if (dp != '.' && dp != '\0') {
            for (c = line; *c; c++) {
                if (*c == ',') *c = ';';
                else if (*c == '.') *c = dp;
            }
            sep = ';';
        }
    }
    for (;;) {
        char *p, *end;
        size_t k;
        while (*line == '\r' || *line == '\n') { if (*line == '\n') lineno++; line++; }
        if (*line == '\0') break;
        lineno++;
        next = strpbrk(line, "\r\n");
        if (next) *next = '\0';
        if (tb->nrows == cap) {
            double *nt, *nv;
            cap = cap ? 2 * cap : 256;
            nt = (double *)realloc(tb->time, cap * sizeof(double));
            if (!nt) return "out of memory";
            tb->time = nt;
            nv = (double *)realloc(tb->values, cap * ncols * sizeof(double));
            if (!nv) return "out of memory";
            tb->values = nv;
        }
        row = tb->nrows;
        p = line;
        for (k = 0; k <= ncols; k++) {
            double v;
            errno = 0;
            v = strtod(p, &end);
            if (end == p || !isfinite(v)) {
                snprintf(msg, sizeof msg, "line %lu, field %lu: not a finite number", (unsigned long)lineno,
                         (unsigned long)(k + 1));
                return msg;
            }
            while (*end == ' ' || *end == '\t') end++;
            if (k < ncols) {
                if (*end != sep) {
                    snprintf(msg, sizeof msg, "line %lu has %lu fields, the header %lu", (unsigned long)lineno,
                             (unsigned long)(k + 1), (unsigned long)(ncols + 1));
                    return msg;
                }
                end++;
            } else if (*end != '\0') {
                snprintf(msg, sizeof msg, "line %lu has more fields than the header", (unsigned long)lineno);
                return msg;
            }
            if (k == 0) tb->time[row] = v; else tb->values[row * ncols + k - 1] = v;
            p = end;
        }
        if (row > 0 && tb->time[row] < tb->time[row - 1]) {
            snprintf(msg, sizeof msg, "line %lu: time decreases", (unsigned long)lineno);
            return msg;
        }
        tb->nrows++;
        if (!next) break;
        line = next + 1;
    }
    if (tb->nrows == 0) return "no data rows";
    return NULL;
}

static void free_table(Table *tb) {
    if (!tb) return;
    free(tb->name);
    free(tb->time);
    free(tb->values);
    free(tb->out);
    free(tb);
}

/* ---------------------------------------------------------------------------------------------
 * FMI 2.0 entry points
 * ------------------------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    ((Table *)c)->debug = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Table *tb;
    char *path, *text;
    size_t size = 0;
    const char *err;
    (void)fmuGUID; (void)visible;
    tb = (Table *)calloc(1, sizeof(Table));
    if (!tb) return NULL;
    if (functions) { tb->logger = functions->logger; tb->env = functions->componentEnvironment; }
    tb->debug = loggingOn ? 1 : 0;
    tb->name = (char *)malloc(strlen(instanceName ? instanceName : MODEL_IDENTIFIER) + 1);
    if (tb->name) strcpy(tb->name, instanceName ? instanceName : MODEL_IDENTIFIER);
    if (fmuType != fmi2CoSimulation) {
        logmsg(tb, fmi2Error, "logStatusError", "only co-simulation is supported");
        free_table(tb);
        return NULL;
    }
    if (!fmuResourceLocation) {
        logmsg(tb, fmi2Error, "logStatusError", "no resource location: cannot find resources/table.csv");
        free_table(tb);
        return NULL;
    }
    path = resource_path(fmuResourceLocation, "table.csv");
    text = path ? read_file(path, &size) : NULL;
    if (!text) {
        logmsg(tb, fmi2Error, "logStatusError", "cannot read %s (from resource location %s)",
               path ? path : "table.csv", fmuResourceLocation);
        free(path);
        free_table(tb);
        return NULL;
    }
    err = parse_csv(tb, text);
    free(text);
    if (!err) {
        tb->out = (double *)calloc(tb->ncols, sizeof(double));
        if (!tb->out) err = "out of memory";
    }
    if (err) {
        logmsg(tb, fmi2Error, "logStatusError", "%s: %s", path, err);
        free(path);
        free_table(tb);
        return NULL;
    }
    logmsg(tb, fmi2OK, "logAll", "%s: %lu rows, %lu columns", path, (unsigned long)tb->nrows,
           (unsigned long)tb->ncols);
    free(path);
    /* the start value of "interpolation" (the model description's, kept beside the table) */
    path = resource_path(fmuResourceLocation, "table.cfg");
    text = path ? read_file(path, &size) : NULL;
    if (text) {
        const char *key = strstr(text, "interpolation");
        const char *eq = key ? strchr(key, '=') : NULL;
        if (eq) tb->interpolation = atoi(eq + 1) == 1 ? 1 : 0;
        free(text);
    }
    free(path);
    tb->state = ST_INSTANTIATED;
    evaluate(tb, 0.0);
    return tb;
}

void fmi2FreeInstance(fmi2Component c) { free_table((Table *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Table *tb = (Table *)c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!tb) return fmi2Error;
    if (tb->state != ST_INSTANTIATED) {
        logmsg(tb, fmi2Error, "logStatusError", "fmi2SetupExperiment is only allowed after instantiation");
        return fmi2Error;
    }
    tb->t_start = startTime;
    evaluate(tb, startTime);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Table *tb = (Table *)c;
    if (!tb) return fmi2Error;
    if (tb->state != ST_INSTANTIATED) {
        logmsg(tb, fmi2Error, "logStatusError", "fmi2EnterInitializationMode is only allowed after instantiation");
        return fmi2Error;
    }
    tb->state = ST_INIT;
    evaluate(tb, tb->t_start);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Table *tb = (Table *)c;
    if (!tb) return fmi2Error;
    if (tb->state != ST_INIT) {
        logmsg(tb, fmi2Error, "logStatusError", "fmi2ExitInitializationMode outside initialization mode");
        return fmi2Error;
    }
    tb->state = ST_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Table *tb = (Table *)c;
    if (!tb) return fmi2Error;
    tb->state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Table *tb = (Table *)c;
    if (!tb) return fmi2Error;
    tb->state = ST_INSTANTIATED;
    tb->t_start = 0.0;
    evaluate(tb, 0.0);
    return fmi2OK;
}

static fmi2Status bad_vr(Table *tb, const char *what, fmi2ValueReference vr) {
    logmsg(tb, fmi2Error, "logStatusError", "%s: unknown value reference %u", what, (unsigned)vr);
    return fmi2Error;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Table *tb = (Table *)c;
    size_t i;
    if (!tb) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == 0) value[i] = tb->t_out;
        else if (vr[i] <= tb->ncols) value[i] = tb->out[vr[i] - 1];
        else return bad_vr(tb, "fmi2GetReal", vr[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Table *tb = (Table *)c;
    size_t i;
    if (!tb) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == tb->ncols + 1) value[i] = tb->interpolation;
        else return bad_vr(tb, "fmi2GetInteger", vr[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)value;
    return nvr ? bad_vr((Table *)c, "fmi2GetBoolean", vr[0]) : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)value;
    return nvr ? bad_vr((Table *)c, "fmi2GetString", vr[0]) : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    (void)value;
    return nvr ? bad_vr((Table *)c, "fmi2SetReal (the table has no real inputs)", vr[0]) : fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Table *tb = (Table *)c;
    size_t i;
    if (!tb) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != tb->ncols + 1) return bad_vr(tb, "fmi2SetInteger", vr[i]);
        if (tb->state != ST_INSTANTIATED && tb->state != ST_INIT) {
            logmsg(tb, fmi2Error, "logStatusError", "interpolation is fixed: set it before initialization ends");
            return fmi2Error;
        }
        if (value[i] != 0 && value[i] != 1) {
            logmsg(tb, fmi2Error, "logStatusError", "interpolation must be 0 (linear) or 1 (hold), got %d",
                   (int)value[i]);
            return fmi2Error;
        }
        tb->interpolation = value[i];
        evaluate(tb, tb->t_out);
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)value;
    return nvr ? bad_vr((Table *)c, "fmi2SetBoolean", vr[0]) : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)value;
    return nvr ? bad_vr((Table *)c, "fmi2SetString", vr[0]) : fmi2OK;
}

static fmi2Status unsupported(fmi2Component c, const char *what) {
    logmsg((Table *)c, fmi2Error, "logStatusError", "%s is not supported", what);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    (void)s; (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) {
    (void)s; (void)b; (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) {
    (void)s; (void)b; (void)size;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* Model Exchange entry points: not provided (the model description offers co-simulation only) */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return nvr ? unsupported(c, "fmi2SetRealInputDerivatives") : fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return nvr ? unsupported(c, "fmi2GetRealOutputDerivatives") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Table *tb = (Table *)c;
    double t, n, on_grid;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!tb) return fmi2Error;
    if (tb->state != ST_STEPPING) {
        logmsg(tb, fmi2Error, "logStatusError", "fmi2DoStep outside step mode (after initialization)");
        return fmi2Error;
    }
    if (!(communicationStepSize > 0.0)) {
        logmsg(tb, fmi2Error, "logStatusError", "communication step size must be > 0, got %g",
               communicationStepSize);
        return fmi2Error;
    }
    t = currentCommunicationPoint + communicationStepSize;
    n = floor((t - tb->t_start) / communicationStepSize + 0.5);
    on_grid = tb->t_start + n * communicationStepSize;
    if (fabs(on_grid - t) <= 1e-4 * communicationStepSize) t = on_grid;
    evaluate(tb, t);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
