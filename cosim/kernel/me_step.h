/* Model Exchange components under rk4 in the compiled loop: cosim/me.py's do_step in C.
 *
 * The same FMI calls and the same floating-point operations in the same order as the Python
 * adapter (_event_loop, _integrate_rk4, _rk4, _crossed, _completed_step; compiled without FMA
 * contraction), on the adapter's own buffers (cosim.me.NativeMe). It stops, with the place in
 * KMe, wherever the Python adapter would do anything but the hot path: a time event due, an event
 * indicator that changed domain in a substep, CompletedIntegratorStep asking for event mode or
 * termination, a status above Warning, a diverged state. Python's resume_step then goes on from
 * exactly there (event location, event mode, error messages), and the master finishes the step.
 * Statuses are looked at one by one, never or-ed (cosim/fmi.py); a Warning is not logged here (as
 * for the co-simulation FMUs of the compiled loop).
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

enum { ME_GO = 0, ME_INPUTS = 1, ME_TIME = 2, ME_CROSSED = 3, ME_COMPLETED = 4, ME_DERIVATIVES = 5, ME_PUT = 6,
       ME_SET_TIME = 7, ME_INDICATORS = 8, ME_DIVERGED = 9 };

typedef struct {
    int fmi;                 /* 2 or 3 */
    void *instance;
    void *set_time, *set_x, *get_dx, *get_z, *completed;
    long nx, nz;
    int needs_completed;
    double dt;               /* the rk4 substep */
    double diverged;         /* a state this large (or NaN) has diverged */
    double *x, *xa, *xs;     /* states, states at the substep's start, the stage state */
    double *k;               /* k1..k4: 4 rows of nx */
    double *z;
    unsigned char *zpos;     /* numpy bool: z > 0 since the last event or input */
    void *enter_flag, *term_flag;
    double next_event;       /* the adapter's next time event (inf: none), set before every chunk */
    long substeps;           /* counted here; Python adds them to the adapter's n_substeps */
    int reason;              /* where a step stopped (ME_*) */
    int status[3];           /* the statuses there (up to three calls) */
    double time, t0, t1;     /* the integration's start, the substep (ME_DERIVATIVES, ME_PUT: t0 the calls' time) */
} KMe;

static int me_stop(KMe *m, int reason, const int *status, double time, double t0, double t1) {
    int j;
    m->reason = reason;
    for (j = 0; j < 3; j++) m->status[j] = status ? status[j] : 0;
    m->time = time;
    m->t0 = t0;
    m->t1 = t1;
    return reason;
}

static int me_stop1(KMe *m, int reason, int status, double time, double t0, double t1) {
    int st[3];
    st[0] = status;
    st[1] = st[2] = 0;
    return me_stop(m, reason, st, time, t0, t1);
}

static int me_set_time(const KMe *m, double t) { return ((me_set_time_t)m->set_time)(m->instance, t); }

static int bad(const int *st, int n) {
    int j;
    for (j = 0; j < n; j++) {
        if (st[j] > 1) return 1;
    }
    return 0;
}

/* _derivatives: the three calls, each made; a stop if one returned worse than Warning */
static int me_derivatives(KMe *m, double t, const double *x, double *k) {
    int st[3];
    st[0] = me_set_time(m, t);
    st[1] = ((me_set_vector_t)m->set_x)(m->instance, x, (size_t)m->nx);
    st[2] = ((me_get_vector_t)m->get_dx)(m->instance, k, (size_t)m->nx);
    return bad(st, 3) ? me_stop(m, ME_DERIVATIVES, st, 0.0, t, 0.0) : ME_GO;
}

/* _rk4: one classical RK4 step from (ta, xin) to xout; with finish the FMU is left at (ta + dt, xout) */
static int me_rk4(KMe *m, double ta, double dt, const double *xin, double *xout, int finish) {
    const long nx = m->nx;
    double *k1 = m->k, *k2 = k1 + nx, *k3 = k2 + nx, *k4 = k3 + nx, *xs = m->xs;
    double half = 0.5 * dt, w6, w3;
    long i;
    if (me_derivatives(m, ta, xin, k1)) return m->reason;
    for (i = 0; i < nx; i++) xs[i] = k1[i] * half + xin[i];
    if (me_derivatives(m, ta + half, xs, k2)) return m->reason;
    for (i = 0; i < nx; i++) xs[i] = k2[i] * half + xin[i];
    if (me_derivatives(m, ta + half, xs, k3)) return m->reason;
    for (i = 0; i < nx; i++) xs[i] = k3[i] * dt + xin[i];
    if (me_derivatives(m, ta + dt, xs, k4)) return m->reason;
    w6 = dt / 6.0;
    w3 = dt / 3.0;
    for (i = 0; i < nx; i++) {
        double s = k1[i] * w6 + k2[i] * w3;
        s = s + k3[i] * w3;
        s = s + k4[i] * w6;
        xout[i] = s + xin[i];
    }
    if (finish) {   /* _put */
        int st[3];
        st[0] = me_set_time(m, ta + dt);
        st[1] = ((me_set_vector_t)m->set_x)(m->instance, xout, (size_t)nx);
        st[2] = 0;
        if (bad(st, 2)) return me_stop(m, ME_PUT, st, 0.0, ta + dt, 0.0);
    }
    return ME_GO;
}

/* _check_states: every state strictly inside (-diverged, diverged) (NaN is not) */
static int me_diverged(const KMe *m) {
    long i;
    for (i = 0; i < m->nx; i++) {
        if (!(m->x[i] > -m->diverged && m->x[i] < m->diverged)) return 1;
    }
    return 0;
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
    if (!(count < 1e15)) return me_stop(m, ME_TIME, NULL, ta, 0.0, 0.0);   /* absurd: Python goes on from ta */
    n = count < 1.0 ? 1 : (long)count;
    for (i = 0; i < n; i++) {
        double t0 = ta + span * (double)i / (double)n;
        int last = i == n - 1;
        double t1 = last ? tb : ta + span * (double)(i + 1) / (double)n;
        if (m->nx) {
            memcpy(m->xa, m->x, (size_t)m->nx * sizeof(double));
            if (me_rk4(m, t0, t1 - t0, m->xa, m->x, every_point || last)) {
                m->time = ta;   /* (the stop's own t0 is the failing calls' time) */
                return m->reason;
            }
        } else if (every_point || last) {
            st = me_set_time(m, t1);
            if (st > 1) return me_stop1(m, ME_SET_TIME, st, ta, t0, t1);
        }
        m->substeps++;
        if (m->nz) {
            st = me_crossed(m, &crossed);
            if (st > 1) return me_stop1(m, ME_INDICATORS, st, ta, t0, t1);
            if (crossed) return me_stop1(m, ME_CROSSED, st, ta, t0, t1);
        }
        if (m->needs_completed && me_completed(m, &st)) return me_stop1(m, ME_COMPLETED, st, ta, t0, t1);
    }
    if (me_diverged(m)) return me_stop(m, ME_DIVERGED, NULL, ta, ta, tb);
    return ME_GO;
}

/* _event_loop from t to t + h without events: ME_GO, or the stop */
static int me_step(KMe *m, double t, double h) {
    double t_end = t + h, a = fabs(t_end), eps = 1e-12 * (a > 1.0 ? a : 1.0), time = t;
    for (;;) {
        double te = m->next_event, target;
        int why;
        if (te <= time + eps) return me_stop(m, ME_TIME, NULL, time, 0.0, 0.0);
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
    if (st > 1) return me_stop1(m, ME_INPUTS, st, 0.0, 0.0, 0.0);
    for (i = 0; i < m->nz; i++) m->zpos[i] = m->z[i] > 0.0;
    return ME_GO;
}
