/* Model Exchange components under rk4 in the compiled loop: cosim/me.py's do_step in C.
 *
 * The same FMI calls and the same floating-point operations in the same order as the Python
 * adapter (_event_loop, _integrate_rk4, _rk4, _crossed, _completed_step; compiled without FMA
 * contraction), on the adapter's own buffers (cosim.me.NativeMe). It stops, with the place in
 * KMe, wherever the Python adapter would do anything but the hot path: a time event due, an event
 * indicator that changed domain in a substep, CompletedIntegratorStep asking for event mode or
 * termination, a status above Warning. Python's resume_step then goes on from exactly there
 * (event location, event mode, error messages), and the master finishes the step.
 *
 * Included by kernel.c (one translation unit); the stop numbers are cosim.me.NATIVE_STOPS + 1.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

typedef int (*me_set_time_t)(void *, double);
typedef int (*me_set_vector_t)(void *, const double *, size_t);
typedef int (*me_get_vector_t)(void *, double *, size_t);
typedef int (*me_completed2_t)(void *, int, int *, int *);
typedef int (*me_completed3_t)(void *, bool, bool *, bool *);

enum { ME_GO = 0, ME_INPUTS = 1, ME_TIME = 2, ME_CROSSED = 3, ME_COMPLETED = 4, ME_RK4 = 5, ME_SET_TIME = 6,
       ME_INDICATORS = 7 };

typedef struct {
    int fmi;                 /* 2 or 3 */
    void *instance;
    void *set_time, *set_x, *get_dx, *get_z, *completed;
    long nx, nz;
    int needs_completed;
    double dt;               /* the rk4 substep */
    double *x, *xa, *xs;     /* states, states at the substep's start, the stage state */
    double *k;               /* k1..k4: 4 rows of nx */
    double *z;
    unsigned char *zpos;     /* numpy bool: z > 0 since the last event or input */
    void *enter_flag, *term_flag;
    double next_event;       /* the adapter's next time event (inf: none), set before every chunk */
    long substeps;           /* counted here; Python adds them to the adapter's n_substeps */
    int reason, status;      /* where a step stopped (ME_*) and the status there */
    double time, t0, t1;     /* the integration's start, the substep */
} KMe;

static int me_stop(KMe *m, int reason, int status, double time, double t0, double t1) {
    m->reason = reason;
    m->status = status;
    m->time = time;
    m->t0 = t0;
    m->t1 = t1;
    return reason;
}

static int me_set_time(const KMe *m, double t) { return ((me_set_time_t)m->set_time)(m->instance, t); }

/* _derivatives: three calls, each made, statuses or-ed (in this order: C leaves | unsequenced) */
static int me_derivatives(const KMe *m, double t, const double *x, double *k) {
    int st = me_set_time(m, t);
    st |= ((me_set_vector_t)m->set_x)(m->instance, x, (size_t)m->nx);
    st |= ((me_get_vector_t)m->get_dx)(m->instance, k, (size_t)m->nx);
    return st;
}

/* _rk4: one classical RK4 step from (ta, xin) to xout; with finish the FMU is left at (ta + dt, xout) */
static int me_rk4(const KMe *m, double ta, double dt, const double *xin, double *xout, int finish) {
    const long nx = m->nx;
    double *k1 = m->k, *k2 = k1 + nx, *k3 = k2 + nx, *k4 = k3 + nx, *xs = m->xs;
    double half = 0.5 * dt, w6, w3;
    long i;
    int st = me_derivatives(m, ta, xin, k1);
    for (i = 0; i < nx; i++) xs[i] = k1[i] * half + xin[i];
    st |= me_derivatives(m, ta + half, xs, k2);
    for (i = 0; i < nx; i++) xs[i] = k2[i] * half + xin[i];
    st |= me_derivatives(m, ta + half, xs, k3);
    for (i = 0; i < nx; i++) xs[i] = k3[i] * dt + xin[i];
    st |= me_derivatives(m, ta + dt, xs, k4);
    w6 = dt / 6.0;
    w3 = dt / 3.0;
    for (i = 0; i < nx; i++) {
        double s = k1[i] * w6 + k2[i] * w3;
        s = s + k3[i] * w3;
        s = s + k4[i] * w6;
        xout[i] = s + xin[i];
    }
    if (finish) {
        st |= me_set_time(m, ta + dt);
        st |= ((me_set_vector_t)m->set_x)(m->instance, xout, (size_t)nx);
    }
    return st;
}

/* _crossed: read the indicators; *crossed if any changed domain since zpos */
static int me_crossed(const KMe *m, int *crossed) {
    long i;
    int st = ((me_get_vector_t)m->get_z)(m->instance, m->z, (size_t)m->nz);
    *crossed = 0;
    if (st > 1) return st;
    for (i = 0; i < m->nz; i++) {
        if ((m->z[i] > 0.0) != (m->zpos[i] != 0)) *crossed = 1;
    }
    return st;
}

/* CompletedIntegratorStep into the adapter's own flags; 1 if Python must look (status, event mode, terminate) */
static int me_completed(const KMe *m, int *status) {
    if (m->fmi == 2) {
        int *enter = (int *)m->enter_flag, *term = (int *)m->term_flag;
        *status = ((me_completed2_t)m->completed)(m->instance, 1, enter, term);
        return *status > 1 || *term || *enter;
    } else {
        bool *enter = (bool *)m->enter_flag, *term = (bool *)m->term_flag;
        *status = ((me_completed3_t)m->completed)(m->instance, true, enter, term);
        return *status > 1 || *term || *enter;
    }
}

/* _integrate_rk4: fixed substeps from ta to tb, or a stop */
static int me_integrate(KMe *m, double ta, double tb) {
    double span = tb - ta, count = ceil((tb - ta) / m->dt - 1e-9);
    long n, i;
    int every_point = m->nz > 0 || m->needs_completed, st, crossed;
    if (!(count < 1e15)) return me_stop(m, ME_TIME, 0, ta, 0.0, 0.0);   /* absurd: let Python say so */
    n = count < 1.0 ? 1 : (long)count;
    for (i = 0; i < n; i++) {
        double t0 = ta + span * (double)i / (double)n;
        int last = i == n - 1;
        double t1 = last ? tb : ta + span * (double)(i + 1) / (double)n;
        if (m->nx) {
            memcpy(m->xa, m->x, (size_t)m->nx * sizeof(double));
            st = me_rk4(m, t0, t1 - t0, m->xa, m->x, every_point || last);
            if (st > 1) return me_stop(m, ME_RK4, st, ta, t0, t1);
        } else if (every_point || last) {
            st = me_set_time(m, t1);
            if (st > 1) return me_stop(m, ME_SET_TIME, st, ta, t0, t1);
        }
        m->substeps++;
        if (m->nz) {
            st = me_crossed(m, &crossed);
            if (st > 1) return me_stop(m, ME_INDICATORS, st, ta, t0, t1);
            if (crossed) return me_stop(m, ME_CROSSED, st, ta, t0, t1);
        }
        if (m->needs_completed && me_completed(m, &st)) return me_stop(m, ME_COMPLETED, st, ta, t0, t1);
    }
    return ME_GO;
}

/* _event_loop from t to t + h without events: ME_GO, or the stop */
static int me_step(KMe *m, double t, double h) {
    double t_end = t + h, a = fabs(t_end), eps = 1e-12 * (a > 1.0 ? a : 1.0), time = t;
    for (;;) {
        double te = m->next_event, target;
        int why;
        if (te <= time + eps) return me_stop(m, ME_TIME, 0, time, 0.0, 0.0);
        if (time >= t_end - eps) return ME_GO;
        target = te < t_end - eps ? te : t_end;
        why = me_integrate(m, time, target);
        if (why) return why;
        time = target;
    }
}

/* write_inputs' tail (continuous-time mode): a changed input may move an indicator, not a crossing */
static int me_inputs_set(KMe *m, long n_in) {
    long i;
    int st;
    if (!m->nz || !n_in) return ME_GO;
    st = ((me_get_vector_t)m->get_z)(m->instance, m->z, (size_t)m->nz);
    if (st > 1) return me_stop(m, ME_INPUTS, st, 0.0, 0.0, 0.0);
    for (i = 0; i < m->nz; i++) m->zpos[i] = m->z[i] > 0.0;
    return ME_GO;
}
