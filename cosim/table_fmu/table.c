/* The generic table FMU's model: plays back resources/table.csv on its outputs (cosim.table_fmu).
 *
 * Built with the one glue of cosim.fmubuild (variables.py: co-simulation without an internal step,
 * hooks "instantiate" and "dynamic_outputs", the instantiation token in the resources), so one
 * binary serves every table: the columns are dynamic outputs (value references 2 .. N+1, after the
 * parameter "interpolation"), named by the model description generated per table.
 *
 * The CSV has a header row "time,<col1>,...,<colN>" and one row per time stamp (non-decreasing).
 * resources/table.cfg holds the start value of "interpolation" ("interpolation = 1": hold).
 *
 * Timing: after doStep(t, h) the outputs hold the table's value at t + h, the communication point
 * the step ends at (during initialization: the value at the start time). The glue counts time as
 * start + n h while h stays the same, so a master that accumulates t += h (round-off grows with the
 * step count) still samples start + n h.
 *
 * Values: linear interpolation between rows, or hold (the last row with time <= t, within 1e-12
 * relative); before the first row and after the last the end values are held; at a repeated time
 * stamp (an event) the later row wins.
 */

#include <errno.h>
#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model_api.h"

typedef struct {
    size_t nrows, ncols;
    double *time;       /* nrows */
    double *values;     /* nrows x ncols, row-major */
    double *out;        /* ncols: the outputs at ctx->time */
    int interpolation;  /* the start value from table.cfg */
} Table;

typedef struct {
    int unused; /* the table has no state beyond time (kept by the glue) */
} State;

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
static void evaluate(Table *tb, int interpolation, double x) {
    size_t k, n = tb->nrows, m = tb->ncols;
    long j;
    if (interpolation == 1) {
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
    free(tb->time);
    free(tb->values);
    free(tb->out);
    free(tb);
}

static char *resource(const ModelContext *ctx, const char *file) {
    char *path;
    if (!ctx->resource_dir) return NULL;
    path = (char *)malloc(strlen(ctx->resource_dir) + strlen(file) + 1);
    if (!path) return NULL;
    strcpy(path, ctx->resource_dir);
    strcat(path, file);
    return path;
}

static Table *load_table(ModelContext *ctx) {
    Table *tb = (Table *)calloc(1, sizeof(Table));
    char *path = resource(ctx, "table.csv"), *text = NULL;
    size_t size = 0;
    const char *err = NULL;
    if (!tb || !path) {
        model_log_error(ctx, ctx->resource_dir ? "out of memory" : "no resource location: cannot find resources/table.csv");
        free(path);
        free_table(tb);
        return NULL;
    }
    text = read_file(path, &size);
    if (!text) {
        model_log_error(ctx, "cannot read %s", path);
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
        model_log_error(ctx, "%s: %s", path, err);
        free(path);
        free_table(tb);
        return NULL;
    }
    model_log_info(ctx, "%s: %lu rows, %lu columns", path, (unsigned long)tb->nrows, (unsigned long)tb->ncols);
    free(path);
    /* the start value of "interpolation" (the model description's, kept beside the table) */
    path = resource(ctx, "table.cfg");
    text = path ? read_file(path, &size) : NULL;
    if (text) {
        const char *key = strstr(text, "interpolation");
        const char *eq = key ? strchr(key, '=') : NULL;
        if (eq) tb->interpolation = atoi(eq + 1) == 1 ? 1 : 0;
        free(text);
    }
    free(path);
    return tb;
}

/* ---------------------------------------------------------------------------------------------
 * the model API
 * ------------------------------------------------------------------------------------------ */

size_t model_state_size(void) { return sizeof(State); }

int model_instantiate(ModelContext *ctx) {
    if (!ctx->data) ctx->data = load_table(ctx);
    if (!ctx->data) return 1;
    ctx->v.interpolation = ((Table *)ctx->data)->interpolation;
    return 0;
}

void model_free(ModelContext *ctx) {
    free_table((Table *)ctx->data);
    ctx->data = NULL;
}

size_t model_dynamic_count(const ModelContext *ctx) { return ((const Table *)ctx->data)->ncols; }

double *model_dynamic_values(ModelContext *ctx) { return ((Table *)ctx->data)->out; }

int model_validate_parameters(ModelContext *ctx) {
    (void)ctx; /* interpolation: 0 or 1 by its min/max, checked by the glue on every set */
    return 0;
}

int model_validate_inputs(ModelContext *ctx) {
    (void)ctx;
    return 0;
}

int model_initialize(ModelContext *ctx) {
    (void)ctx;
    return 0;
}

int model_step(ModelContext *ctx, double h) {
    (void)ctx; (void)h; /* the outputs are a function of time: model_outputs evaluates them */
    return 0;
}

double *model_continuous_states(ModelContext *ctx, size_t *nx) {
    (void)ctx;
    *nx = 0;
    return NULL;
}

void model_outputs(ModelContext *ctx) { evaluate((Table *)ctx->data, ctx->v.interpolation, ctx->time); }
