/* Modal cabin controller: matrices from geometry, and one discrete sample (see controller_core.h). */
#include "controller_core.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* Invert an n x n matrix (n <= 4) by Gauss-Jordan elimination with partial pivoting. */
static int invert(int n, const double *a, double *inv)
{
    double w[4][8];
    int i, j, k;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            w[i][j] = a[i * n + j];
            w[i][n + j] = (i == j) ? 1.0 : 0.0;
        }
    }
    for (k = 0; k < n; k++) {
        int piv = k;
        double best = fabs(w[k][k]);
        for (i = k + 1; i < n; i++) {
            if (fabs(w[i][k]) > best) {
                best = fabs(w[i][k]);
                piv = i;
            }
        }
        if (best < 1e-12) return -1;
        if (piv != k) {
            for (j = 0; j < 2 * n; j++) {
                double t = w[k][j];
                w[k][j] = w[piv][j];
                w[piv][j] = t;
            }
        }
        {
            double d = w[k][k];
            for (j = 0; j < 2 * n; j++) w[k][j] /= d;
        }
        for (i = 0; i < n; i++) {
            if (i != k) {
                double f = w[i][k];
                for (j = 0; j < 2 * n; j++) w[i][j] -= f * w[k][j];
            }
        }
    }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) inv[i * n + j] = w[i][n + j];
    return 0;
}

int ctl_setup(const CtlParams *p, CtlMatrices *mx, char *err, size_t err_len)
{
    /* corner rows r_i = [1, y_i, -x_i], order fl, fr, rl, rr (x forward, y left) */
    const double R[4][3] = {
        {1.0, p->b_l, -p->l_f}, {1.0, -p->b_r, -p->l_f}, {1.0, p->b_l, p->l_r}, {1.0, -p->b_r, p->l_r}};
    /* the same rows about the sensing origin x_sense ahead of S (equal to R for x_sense = 0) */
    const double xf = p->l_f - p->x_sense, xr = p->l_r + p->x_sense;
    const double Rs[4][3] = {{1.0, p->b_l, -xf}, {1.0, -p->b_r, -xf}, {1.0, p->b_l, xr}, {1.0, -p->b_r, xr}};
    double G[9], Ginv[9], Gs[9], Gsinv[9], Tt[16], Ttinv[16];
    int i, j, k;

    if (!(p->l_f > 0 && p->l_r > 0 && p->b_l > 0 && p->b_r > 0)) {
        snprintf(err, err_len, "parameters 'l_f', 'l_r', 'b_l', 'b_r' must all be > 0");
        return -1;
    }
    if (!(p->sample_time > 0)) {
        snprintf(err, err_len, "parameter 'sample_time' must be > 0 (got %g)", p->sample_time);
        return -1;
    }
    if (p->lowpass_cutoff_hz > 0 && !(p->lowpass_cutoff_hz * p->sample_time < 0.5)) {
        snprintf(err, err_len, "parameter 'lowpass_cutoff' = %g Hz must be below the Nyquist frequency "
                 "0.5/sample_time = %g Hz",
                 p->lowpass_cutoff_hz, 0.5 / p->sample_time);
        return -1;
    }
    /* G_s = sum r_i r_i^T (eq. 7 with its (1,3) typo fixed: 2(l_r - l_f)) */
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            double s = 0.0;
            for (k = 0; k < 4; k++) s += R[k][i] * R[k][j];
            G[i * 3 + j] = s;
        }
    if (invert(3, G, Ginv) != 0) {
        snprintf(err, err_len, "corner geometry is singular (G_s not invertible)");
        return -1;
    }
    /* sensing: Rs^T Rs, and the spring load about S per sensed q, R^T Rs (both G_s for x_sense = 0) */
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            double s = 0.0, sm = 0.0;
            for (k = 0; k < 4; k++) {
                s += Rs[k][i] * Rs[k][j];
                sm += R[k][i] * Rs[k][j];
            }
            Gs[i * 3 + j] = s;
            G[i * 3 + j] = sm;
        }
    if (invert(3, Gs, Gsinv) != 0) {
        snprintf(err, err_len, "sensing geometry is singular (parameter 'x_sense')");
        return -1;
    }
    /* P = pinv(Rs) = (Rs^T Rs)^-1 Rs^T: least-squares strokes -> q (heave at the sensing origin) */
    for (i = 0; i < 3; i++)
        for (k = 0; k < 4; k++) {
            double s = 0.0;
            for (j = 0; j < 3; j++) s += Gsinv[i * 3 + j] * Rs[k][j];
            mx->P[i][k] = s;
        }
    /* G~_s: off-diagonal part only (eq. 14) */
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) mx->Gt[i][j] = (i == j) ? 0.0 : G[i * 3 + j];
    /* T~ = [T; anti-twist row -1 1 1 -1] (eqs. 9, 10), zero angles (Assumption 7) */
    for (k = 0; k < 4; k++) {
        for (i = 0; i < 3; i++) Tt[i * 4 + k] = R[k][i];
    }
    Tt[12] = -1.0;
    Tt[13] = 1.0;
    Tt[14] = 1.0;
    Tt[15] = -1.0;
    if (invert(4, Tt, Ttinv) != 0) {
        snprintf(err, err_len, "allocation matrix T~ is singular");
        return -1;
    }
    for (k = 0; k < 4; k++)
        for (i = 0; i < 3; i++) mx->A[k][i] = Ttinv[k * 4 + i];
    /* eq. 18 gains; roll stiffness typo fixed: 2 c_s (b_l^2 + b_r^2) = c_s G_s(2,2) */
    mx->kI[0] = p->I_z;
    mx->kI[1] = p->I_phi;
    mx->kI[2] = p->I_theta;
    mx->kC[0] = p->c_z - p->c_s * G[0];
    mx->kC[1] = p->c_phi - p->c_s * G[4];
    mx->kC[2] = p->c_theta - p->c_s * G[8];
    mx->kD[0] = p->d_z;
    mx->kD[1] = p->d_phi;
    mx->kD[2] = p->d_theta;
    if (p->lowpass_cutoff_hz > 0) {
        double t = tan(M_PI * p->lowpass_cutoff_hz * p->sample_time);
        mx->lp_a = (1.0 - t) / (1.0 + t);
        mx->lp_b = t / (1.0 + t);
    } else {
        mx->lp_a = 0.0;
        mx->lp_b = 0.5;
    }
    return 0;
}

void ctl_reset(CtlState *s)
{
    memset(s, 0, sizeof(*s));
    s->first = 1;
}

static void modal_forces(const CtlParams *p, const CtlMatrices *mx, const double *xi, const double *q,
                         const double *sky, const double *test, const double *comp, const double *w,
                         double *uC, double *uA, double *F)
{
    int i, j;
    (void)p;
    for (j = 0; j < 3; j++) {
        uC[j] = -mx->kI[j] * xi[j] - mx->kC[j] * q[j] - sky[j] + test[j];
        uA[j] = comp[j] - w[j] + uC[j];
    }
    for (i = 0; i < 4; i++) F[i] = mx->A[i][0] * uA[0] + mx->A[i][1] * uA[1] + mx->A[i][2] * uA[2];
}

void ctl_sample(const CtlParams *p, const CtlMatrices *mx, CtlState *s, const double *in, double *out,
                int commit)
{
    const double h = p->sample_time;
    const double *strokes = in + CTL_IN_STROKE, *rates = in + CTL_IN_STROKE_RATE;
    const double *v = in + CTL_IN_ABS_RATE, *acc = in + CTL_IN_ACCEL, *test = in + CTL_IN_TEST;
    double q[3], qd[3], acc_f[2], xi[3], sky[3], w[3], comp[3], uC[3], uA[3], F[4];
    int i, j;

    /* 1. modal relative displacement and rate (least squares through the corners) */
    for (j = 0; j < 3; j++) {
        q[j] = mx->P[j][0] * strokes[0] + mx->P[j][1] * strokes[1] + mx->P[j][2] * strokes[2] +
               mx->P[j][3] * strokes[3];
        qd[j] = mx->P[j][0] * rates[0] + mx->P[j][1] * rates[1] + mx->P[j][2] * rates[2] +
                mx->P[j][3] * rates[3];
    }
    /* 2./3. low-pass (Tustin, pre-warped) and trapezoidal integral; sample 0 starts in steady state */
    if (s->first) {
        acc_f[0] = acc[0];
        acc_f[1] = acc[1];
        for (j = 0; j < 3; j++) xi[j] = s->xi[j];
    } else {
        for (i = 0; i < 2; i++) acc_f[i] = mx->lp_a * s->acc_f_prev[i] + mx->lp_b * (acc[i] + s->acc_in_prev[i]);
        for (j = 0; j < 3; j++) xi[j] = s->xi[j] + 0.5 * h * (q[j] + s->q_prev[j]);
    }
    /* 4. eq. 18 skyhook, eq. 15 feed-forward (pitch sign fixed: -h m a_x), eq. 13 spring compensation */
    for (j = 0; j < 3; j++) sky[j] = p->skyhook_on ? mx->kD[j] * v[j] : 0.0;
    w[0] = p->carry_static_weight ? -p->m * p->g : 0.0;
    w[1] = p->feedforward_on ? p->h * p->m * acc_f[1] : 0.0;
    w[2] = p->feedforward_on ? -p->h * p->m * acc_f[0] : 0.0;
    for (j = 0; j < 3; j++) {
        comp[j] = p->c_s * (mx->Gt[j][0] * q[0] + mx->Gt[j][1] * q[1] + mx->Gt[j][2] * q[2]);
        if (p->compensate_damping)
            comp[j] = comp[j] + p->d_s * (mx->Gt[j][0] * qd[0] + mx->Gt[j][1] * qd[1] + mx->Gt[j][2] * qd[2]);
    }
    modal_forces(p, mx, xi, q, sky, test, comp, w, uC, uA, F);
    /* 5. anti-windup: conditional integration per mode, then clip */
    if (p->force_limit > 0) {
        int any_sat = 0;
        for (i = 0; i < 4; i++) any_sat |= fabs(F[i]) > p->force_limit;
        if (any_sat) {
            int any_reject = 0;
            for (j = 0; j < 3; j++) {
                double du = -mx->kI[j] * (xi[j] - s->xi[j]);
                int reject = 0;
                for (i = 0; i < 4; i++)
                    if (fabs(F[i]) > p->force_limit && mx->A[i][j] * du * F[i] > 0.0) reject = 1;
                if (reject) {
                    xi[j] = s->xi[j];
                    any_reject = 1;
                }
            }
            if (any_reject) modal_forces(p, mx, xi, q, sky, test, comp, w, uC, uA, F);
            for (i = 0; i < 4; i++) {
                if (F[i] > p->force_limit) F[i] = p->force_limit;
                if (F[i] < -p->force_limit) F[i] = -p->force_limit;
            }
        }
    }
    for (i = 0; i < 4; i++) out[CTL_OUT_FORCE + i] = F[i];
    for (j = 0; j < 3; j++) {
        out[CTL_OUT_UC + j] = uC[j];
        out[CTL_OUT_UA + j] = uA[j];
    }
    if (commit) {
        for (j = 0; j < 3; j++) {
            s->xi[j] = xi[j];
            s->q_prev[j] = q[j];
        }
        for (i = 0; i < 2; i++) {
            s->acc_in_prev[i] = acc[i];
            s->acc_f_prev[i] = acc_f[i];
        }
        s->first = 0;
    }
}
