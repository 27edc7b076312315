/* cosim stepping kernel: the master's fixed-step loop in C, for systems of FMI 2 / FMI 3
 * co-simulation FMUs and Model Exchange FMUs under rk4 (me_step.h) exchanging real values (Model
 * Exchange FMUs may also have integer and boolean outputs). It executes cosim.plan.StepPlan exactly as
 * cosim/master.py's Python loop does, in the same order and with the same floating-point
 * operations (compiled without FMA contraction), so results are bit-identical; Python keeps
 * everything else (initialization, observers, error messages) and calls this for chunks of steps.
 *
 * A chunk ends early, with the step index in the result, on an FMI error status (FAIL_SET/STEP/GET:
 * the component, right after the failing call), an FMI 2 Discard (FAIL_STEP: Python asks the
 * component whether it means a terminate request), an FMI 3 terminateSimulation (FAIL_TERMINATE,
 * right after that component's doStep: Python completes the step), a non-finite output
 * (FAIL_NONFINITE) or an output outside its bounds (FAIL_BOUNDS); for the last two the step is
 * complete and its row recorded. A Model Exchange component stops a chunk with FAIL_ME, right where
 * it stopped (its KMe says where: an event or a status for Python to act on): Python resumes that
 * component's step, finishes the step and calls this again for the next one.
 *
 * FMI 3 arrays: nValues is the number of values (n_in / n_out), the value references are fewer
 * (n_in_vr / n_out_vr). An FMI 3 FMU reads its inputs from, and writes its real outputs into, buffers
 * that Python allocated with canary slack and a guard page after them (cosim.transfer.GuardedBuffer);
 * outputs are copied into the bus only after the slack was found intact (else FAIL_OVERRUN): a binary
 * that writes more values than its model description declares never touches the bus. Integer outputs
 * (Model Exchange, scalar Int32 / FMI 2 Integer) are widened onto the int64 integer bus.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include "me_step.h"

typedef int (*set_real2_t)(void *, const unsigned *, size_t, const double *);
typedef int (*get_real2_t)(void *, const unsigned *, size_t, double *);
typedef int (*do_step2_t)(void *, double, double, int);
typedef int (*set_real3_t)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*get_real3_t)(void *, const unsigned *, size_t, double *, size_t);
typedef int (*do_step3_t)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*get_int2_t)(void *, const unsigned *, size_t, int *);
typedef int (*get_int3_t)(void *, const unsigned *, size_t, int *, size_t);
typedef int (*get_bool3_t)(void *, const unsigned *, size_t, bool *, size_t);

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
    void *get_int, *get_bool;
    long n_out_int, n_out_bool;
    const unsigned *out_vr_int, *out_vr_bool;
    long long *out_buf_int;  /* a view into the (int64) integer bus */
    int *out_buf_bool;       /* a view into the (int32) boolean bus */
    bool *bool_tmp;          /* FMI 3: fmi3Boolean values before they go onto the (int) boolean bus */
    KMe *me;                 /* Model Exchange (no do_step), else NULL */
    long n_in_vr, n_out_vr;  /* value references (FMI 3 arrays: fewer than values) */
    double *out_stage;       /* FMI 3: the guarded buffer the FMU writes into (NULL: straight into the bus) */
    const unsigned char *out_check;   /* FMI 3: the slack after out_stage's n_out values */
    long check_len;
    int *int_tmp;            /* Int32 / Integer values before they are widened onto the integer bus */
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
    const int *rec_kind;     /* the bus a column is read from: 0 real, 1 integer, 2 boolean */
    const long long *bus_int;   /* int64 */
    const int *bus_bool;
    long n_bounded;          /* outputs with a finite bound */
    const long *bound_idx;
    const double *bound_lo, *bound_hi;
} KPlan;

enum { OK = 0, FAIL_SET = 1, FAIL_STEP = 2, FAIL_GET = 3, FAIL_TERMINATE = 4, FAIL_NONFINITE = 5, FAIL_BOUNDS = 6,
       FAIL_ME = 7, FAIL_GET_INT = 8, FAIL_GET_BOOL = 9, FAIL_OVERRUN = 10 };
#define CANARY 0xa5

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
    return ((set_real3_t)c->set_real)(c->instance, c->in_vr, (size_t)c->n_in_vr, c->in_buf, (size_t)c->n_in);
}

/* The FMI status; *overrun = 1 if an FMI 3 FMU wrote past its n_out values (then the bus is unchanged). */
static int get_outputs(const KComp *c, int *overrun) {
    long j;
    int status;
    *overrun = 0;
    if (c->n_out == 0) return 0;
    if (c->fmi == 2) return ((get_real2_t)c->get_real)(c->instance, c->out_vr, (size_t)c->n_out, c->out_buf);
    status = ((get_real3_t)c->get_real)(c->instance, c->out_vr, (size_t)c->n_out_vr, c->out_stage, (size_t)c->n_out);
    for (j = 0; j < c->check_len; j++) {
        if (c->out_check[j] != CANARY) {
            *overrun = 1;
            return status;
        }
    }
    memcpy(c->out_buf, c->out_stage, (size_t)c->n_out * sizeof(double));
    return status;
}

static int get_integers(const KComp *c) {
    size_t n = (size_t)c->n_out_int, j;
    int status = c->fmi == 2 ? ((get_int2_t)c->get_int)(c->instance, c->out_vr_int, n, c->int_tmp)
                             : ((get_int3_t)c->get_int)(c->instance, c->out_vr_int, n, c->int_tmp, n);
    if (status <= 1) {
        for (j = 0; j < n; j++) c->out_buf_int[j] = c->int_tmp[j];
    }
    return status;
}

static int get_booleans(const KComp *c) {
    size_t n = (size_t)c->n_out_bool, j;
    int status;
    if (c->fmi == 2) return ((get_int2_t)c->get_bool)(c->instance, c->out_vr_bool, n, c->out_buf_bool);
    status = ((get_bool3_t)c->get_bool)(c->instance, c->out_vr_bool, n, c->bool_tmp, n);
    if (status <= 1) {
        for (j = 0; j < n; j++) c->out_buf_bool[j] = c->bool_tmp[j] ? 1 : 0;
    }
    return status;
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
            long i = p->rec_src[j];
            double x = p->rec_kind[j] == 0 ? p->bus[i] : (double)(p->rec_kind[j] == 1 ? p->bus_int[i] : p->bus_bool[i]);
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

/* write_inputs of component i (CS: its real inputs; ME: also its event indicators' domains) */
static int write_inputs(const KPlan *p, int i, long n, KResult *res) {
    const KComp *c = &p->comps[i];
    int status;
    gather(c, p->bus);
    status = set_inputs(c);
    if (status > 1) return fail(res, FAIL_SET, i, status, n);
    if (c->me && me_inputs_set(c->me, c->n_in)) return fail(res, FAIL_ME, i, c->me->status[0], n);
    return 0;
}

/* do_step and read_outputs of component i from t */
static int step_and_read(const KPlan *p, int i, double t, long n, KResult *res) {
    const KComp *c = &p->comps[i];
    int status, term, overrun;
    if (c->me) {
        if (me_step(c->me, t, (double)c->k * p->h)) return fail(res, FAIL_ME, i, c->me->status[0], n);
    } else {
        status = step(c, t, (double)c->k * p->h, &term);
        if (status > 1) return fail(res, FAIL_STEP, i, status, n);
        if (term) return fail(res, FAIL_TERMINATE, i, status, n);
    }
    status = get_outputs(c, &overrun);
    if (overrun) return fail(res, FAIL_OVERRUN, i, status, n);
    if (status > 1) return fail(res, FAIL_GET, i, status, n);
    if (c->n_out_int && (status = get_integers(c)) > 1) return fail(res, FAIL_GET_INT, i, status, n);
    if (c->n_out_bool && (status = get_booleans(c)) > 1) return fail(res, FAIL_GET_BOOL, i, status, n);
    return 0;
}

/* One base step from t_n: 0, or 1 with res filled in. */
static int one_step(const KPlan *p, long n, int multirate, KResult *res) {
    double t = p->t0 + (double)n * p->h;
    long i;
    for (i = 0; i < p->n_order; i++) {
        int c = p->order[i];
        if (multirate && n % p->comps[c].k) continue;
        if (write_inputs(p, c, n, res)) return 1;
        /* Jacobi: every input from the bus at t_n first, then every step */
        if (!p->jacobi && step_and_read(p, c, t, n, res)) return 1;
    }
    if (!p->jacobi) return 0;
    for (i = 0; i < p->n_order; i++) {
        int c = p->order[i];
        if (multirate && n % p->comps[c].k) continue;
        if (step_and_read(p, c, t, n, res)) return 1;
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
