/* cosim stepping kernel: the master's fixed-step loop in C, for systems of FMI 2 / FMI 3
 * co-simulation FMUs exchanging real values. It does exactly what cosim/master.py's Python loop
 * does, in the same order and with the same floating-point operations (compiled without FMA
 * contraction), so results are bit-identical; Python keeps everything else (initialization,
 * CSV formatting, error messages) and calls this for chunks of steps.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>

typedef int (*set_real2_t)(void *, const unsigned *, size_t, const double *);
typedef int (*get_real2_t)(void *, const unsigned *, size_t, double *);
typedef int (*do_step2_t)(void *, double, double, int);
typedef int (*set_real3_t)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*get_real3_t)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*do_step3_t)(void *, double, double, bool, bool *, bool *, bool *, double *);

typedef struct {
    int fmi;                 /* 2 or 3 */
    int k;                   /* step multiple */
    void *instance;
    void *set_real, *get_real, *do_step;
    long n_in;
    const unsigned *in_vr;
    double *in_buf;
    const long *in_src;      /* bus index of each input's source */
    const double *in_scale, *in_offset;
    int in_affine;
    long n_out;
    const unsigned *out_vr;
    double *out_buf;         /* a view into the bus */
} KComp;

enum { OK = 0, FAIL_SET = 1, FAIL_STEP = 2, FAIL_GET = 3, FAIL_TERMINATE = 4, FAIL_NONFINITE = 5 };

typedef struct {
    int what;       /* one of the FAIL_* codes, or OK */
    int comp;       /* index into comps */
    int status;     /* the FMI status returned */
    long step;      /* the step index n of the failing step (t = t0 + n h) */
    long steps_done;
    long rows;      /* rows written into rec_rows */
} KResult;

static void apply_external(double *bus, long n_ext, const long *ext_idx, const double *ext_values, long row) {
    long j;
    for (j = 0; j < n_ext; j++) bus[ext_idx[j]] = ext_values[row * n_ext + j];
}

static void gather(const KComp *c, const double *bus) {
    long j;
    if (c->in_affine) {
        for (j = 0; j < c->n_in; j++) c->in_buf[j] = bus[c->in_src[j]] * c->in_scale[j] + c->in_offset[j];
    } else {
        for (j = 0; j < c->n_in; j++) c->in_buf[j] = bus[c->in_src[j]];
    }
}

static int set_inputs(const KComp *c) {
    if (c->n_in == 0) return 0;
    if (c->fmi == 2) return ((set_real2_t)c->set_real)(c->instance, c->in_vr, (size_t)c->n_in, c->in_buf);
    return ((set_real3_t)c->set_real)(c->instance, c->in_vr, (size_t)c->n_in, c->in_buf, (size_t)c->n_in);
}

static int get_outputs(const KComp *c) {
    if (c->n_out == 0) return 0;
    if (c->fmi == 2) return ((get_real2_t)c->get_real)(c->instance, c->out_vr, (size_t)c->n_out, c->out_buf);
    return ((get_real3_t)c->get_real)(c->instance, c->out_vr, (size_t)c->n_out, c->out_buf, (size_t)c->n_out);
}

static int step(const KComp *c, double t, double h, int *terminate) {
    *terminate = 0;
    if (c->fmi == 2) return ((do_step2_t)c->do_step)(c->instance, t, h, 1);
    {
        bool event = false, term = false, early = false;
        double last = 0.0;
        int status = ((do_step3_t)c->do_step)(c->instance, t, h, true, &event, &term, &early, &last);
        *terminate = term ? 1 : 0;
        return status;
    }
}

static void record(double *rows, long *filled, long n_cols, double time, const double *bus,
                   const long *rec_src, const double *rec_scale, const double *rec_offset, const int *rec_affine) {
    double *row = rows + (*filled) * (n_cols + 1);
    long j;
    row[0] = time;
    for (j = 0; j < n_cols; j++) {
        if (rec_affine[j] == 2) {          /* a constant column (undriven input, parameter) */
            row[j + 1] = rec_offset[j];
        } else {
            double x = bus[rec_src[j]];
            row[j + 1] = rec_affine[j] ? x * rec_scale[j] + rec_offset[j] : x;
        }
    }
    (*filled)++;
}

/* Steps n_first .. n_first + n_count - 1. ext_values holds n_count + 1 rows (steps n_first ..
 * n_first + n_count); rec_rows room for every row recorded in the chunk. */
int cosim_kernel_run(const KComp *comps, const int *order, long n_order, int jacobi, double *bus, long n_check,
                     double t0, double h, long n_first, long n_count,
                     long n_ext, const long *ext_idx, const double *ext_values,
                     long record_every, long n_cols, const long *rec_src, const double *rec_scale,
                     const double *rec_offset, const int *rec_affine, double *rec_rows, KResult *res) {
    long n, i, j;
    int multirate = 0;
    res->what = OK;
    res->rows = 0;
    res->steps_done = n_first;
    for (i = 0; i < n_order; i++) if (comps[order[i]].k != 1) multirate = 1;
    for (n = n_first; n < n_first + n_count; n++) {
        double t = t0 + (double)n * h;
        long done;
        if (n_ext) apply_external(bus, n_ext, ext_idx, ext_values, n - n_first);
        if (jacobi) {
            for (i = 0; i < n_order; i++) {
                const KComp *c = &comps[order[i]];
                int status;
                if (multirate && n % c->k) continue;
                gather(c, bus);
                status = set_inputs(c);
                if (status > 1) { res->what = FAIL_SET; res->comp = order[i]; res->status = status; res->step = n; return 1; }
            }
            for (i = 0; i < n_order; i++) {
                const KComp *c = &comps[order[i]];
                int status, term;
                if (multirate && n % c->k) continue;
                status = step(c, t, (double)c->k * h, &term);
                if (status > 1) { res->what = FAIL_STEP; res->comp = order[i]; res->status = status; res->step = n; return 1; }
                if (term) { res->what = FAIL_TERMINATE; res->comp = order[i]; res->status = status; res->step = n; return 1; }
                status = get_outputs(c);
                if (status > 1) { res->what = FAIL_GET; res->comp = order[i]; res->status = status; res->step = n; return 1; }
            }
        } else {
            for (i = 0; i < n_order; i++) {
                const KComp *c = &comps[order[i]];
                int status, term;
                if (multirate && n % c->k) continue;
                gather(c, bus);
                status = set_inputs(c);
                if (status > 1) { res->what = FAIL_SET; res->comp = order[i]; res->status = status; res->step = n; return 1; }
                status = step(c, t, (double)c->k * h, &term);
                if (status > 1) { res->what = FAIL_STEP; res->comp = order[i]; res->status = status; res->step = n; return 1; }
                if (term) { res->what = FAIL_TERMINATE; res->comp = order[i]; res->status = status; res->step = n; return 1; }
                status = get_outputs(c);
                if (status > 1) { res->what = FAIL_GET; res->comp = order[i]; res->status = status; res->step = n; return 1; }
            }
        }
        done = n + 1;
        res->steps_done = done;
        for (j = 0; j < n_check; j++) {
            if (!isfinite(bus[j])) {
                if (n_ext) apply_external(bus, n_ext, ext_idx, ext_values, done - n_first);
                record(rec_rows, &res->rows, n_cols, t0 + (double)done * h, bus, rec_src, rec_scale, rec_offset,
                       rec_affine);
                res->what = FAIL_NONFINITE;
                res->comp = -1;
                res->step = n;
                return 1;
            }
        }
        if (done % record_every == 0) {
            if (n_ext) apply_external(bus, n_ext, ext_idx, ext_values, done - n_first);
            record(rec_rows, &res->rows, n_cols, t0 + (double)done * h, bus, rec_src, rec_scale, rec_offset,
                   rec_affine);
        }
    }
    return 0;
}
