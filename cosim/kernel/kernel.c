/* cosim stepping kernel: the master's fixed-step loop in C, for systems of FMI 2 / FMI 3
 * co-simulation FMUs exchanging real values. It executes cosim.plan.StepPlan exactly as
 * cosim/master.py's Python loop does, in the same order and with the same floating-point
 * operations (compiled without FMA contraction), so results are bit-identical; Python keeps
 * everything else (initialization, observers, error messages) and calls this for chunks of steps.
 *
 * A chunk ends early, with the step index in the result, on an FMI error status (FAIL_SET/STEP/GET:
 * the component, right after the failing call), an FMI 2 Discard (FAIL_STEP: Python asks the
 * component whether it means a terminate request), an FMI 3 terminateSimulation (FAIL_TERMINATE,
 * right after that component's doStep: Python completes the step), a non-finite output
 * (FAIL_NONFINITE) or an output outside its bounds (FAIL_BOUNDS); for the last two the step is
 * complete and its row recorded.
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

typedef struct {
    const KComp *comps;
    const int *order;        /* stepping order, indices into comps */
    long n_order;
    int jacobi;
    double *bus;             /* the real bus */
    long n_check;            /* its first n_check entries are component outputs (checked after each step) */
    double t0, h;
    long n_ext;              /* external input columns written at every step */
    const long *ext_idx;
    long record_every;
    long n_cols;             /* recorded columns after time */
    const long *rec_src;
    const double *rec_scale, *rec_offset;
    const int *rec_affine;   /* 0 copy, 1 x * scale + offset, 2 constant (offset) */
    long n_bounded;          /* outputs with a finite bound */
    const long *bound_idx;
    const double *bound_lo, *bound_hi;
} KPlan;

enum { OK = 0, FAIL_SET = 1, FAIL_STEP = 2, FAIL_GET = 3, FAIL_TERMINATE = 4, FAIL_NONFINITE = 5, FAIL_BOUNDS = 6 };

typedef struct {
    int what;       /* one of the FAIL_* codes, or OK */
    int comp;       /* index into comps */
    int status;     /* the FMI status returned */
    long step;      /* the step index n of the failing step (t = t0 + n h) */
    long steps_done;
    long rows;      /* rows written into rec_rows */
} KResult;

static void apply_external(const KPlan *p, const double *ext_values, long row) {
    long j;
    for (j = 0; j < p->n_ext; j++) p->bus[p->ext_idx[j]] = ext_values[row * p->n_ext + j];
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

static void record(const KPlan *p, double *rows, long *filled, double time) {
    double *row = rows + (*filled) * (p->n_cols + 1);
    long j;
    row[0] = time;
    for (j = 0; j < p->n_cols; j++) {
        if (p->rec_affine[j] == 2) {          /* a constant column (undriven input, parameter) */
            row[j + 1] = p->rec_offset[j];
        } else {
            double x = p->bus[p->rec_src[j]];
            row[j + 1] = p->rec_affine[j] ? x * p->rec_scale[j] + p->rec_offset[j] : x;
        }
    }
    (*filled)++;
}

static int fail(KResult *res, int what, int comp, int status, long n) {
    res->what = what;
    res->comp = comp;
    res->status = status;
    res->step = n;
    return 1;
}

/* One base step from t_n: 0, or 1 with res filled in. */
static int one_step(const KPlan *p, long n, int multirate, KResult *res) {
    double t = p->t0 + (double)n * p->h;
    long i;
    int status, term;
    for (i = 0; i < p->n_order; i++) {
        const KComp *c = &p->comps[p->order[i]];
        if (multirate && n % c->k) continue;
        gather(c, p->bus);
        status = set_inputs(c);
        if (status > 1) return fail(res, FAIL_SET, p->order[i], status, n);
        if (p->jacobi) continue;      /* Jacobi: every input from the bus at t_n first, then every step */
        status = step(c, t, (double)c->k * p->h, &term);
        if (status > 1) return fail(res, FAIL_STEP, p->order[i], status, n);
        if (term) return fail(res, FAIL_TERMINATE, p->order[i], status, n);
        status = get_outputs(c);
        if (status > 1) return fail(res, FAIL_GET, p->order[i], status, n);
    }
    if (!p->jacobi) return 0;
    for (i = 0; i < p->n_order; i++) {
        const KComp *c = &p->comps[p->order[i]];
        if (multirate && n % c->k) continue;
        status = step(c, t, (double)c->k * p->h, &term);
        if (status > 1) return fail(res, FAIL_STEP, p->order[i], status, n);
        if (term) return fail(res, FAIL_TERMINATE, p->order[i], status, n);
        status = get_outputs(c);
        if (status > 1) return fail(res, FAIL_GET, p->order[i], status, n);
    }
    return 0;
}

/* FAIL_NONFINITE or FAIL_BOUNDS if an output is not finite or outside its bounds, else OK. */
static int check_outputs(const KPlan *p) {
    long j;
    for (j = 0; j < p->n_check; j++) {
        if (!isfinite(p->bus[j])) return FAIL_NONFINITE;
    }
    for (j = 0; j < p->n_bounded; j++) {
        double x = p->bus[p->bound_idx[j]];
        if (x < p->bound_lo[j] || x > p->bound_hi[j]) return FAIL_BOUNDS;
    }
    return OK;
}

/* Steps n_first .. n_first + n_count - 1. ext_values holds n_count + 1 rows (steps n_first ..
 * n_first + n_count); rec_rows room for every row recorded in the chunk. */
int cosim_kernel_run(const KPlan *p, long n_first, long n_count, const double *ext_values, double *rec_rows,
                     KResult *res) {
    long n, i;
    int multirate = 0;
    res->what = OK;
    res->rows = 0;
    res->steps_done = n_first;
    for (i = 0; i < p->n_order; i++) if (p->comps[p->order[i]].k != 1) multirate = 1;
    for (n = n_first; n < n_first + n_count; n++) {
        long done = n + 1;
        int bad;
        if (p->n_ext) apply_external(p, ext_values, n - n_first);
        if (one_step(p, n, multirate, res)) return 1;
        res->steps_done = done;
        bad = check_outputs(p);
        if (bad || done % p->record_every == 0) {
            if (p->n_ext) apply_external(p, ext_values, done - n_first);
            record(p, rec_rows, &res->rows, p->t0 + (double)done * p->h);
        }
        if (bad) return fail(res, bad, -1, 0, n);
    }
    return 0;
}
