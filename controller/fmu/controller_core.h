/* Modal cabin controller (Evers et al., ACC 2009): the discrete-time algorithm, free of any FMI code.
 *
 * Same equations as controller/reference.py (the Python reference the tests compare against) and the
 * same matrices as controller/design.py. See controller/README.md for the design and discretisation.
 */
#ifndef CABIN_CONTROLLER_CORE_H
#define CABIN_CONTROLLER_CORE_H

#include <stddef.h>

/* Internal to the FMU's shared library: not exported, so another loaded FMU can never interpose them. */
#if defined(__GNUC__)
#define CTL_INTERNAL __attribute__((visibility("hidden")))
#else
#define CTL_INTERNAL
#endif

/* input order of cabin_ctl_sample's `in` */
enum {
    CTL_IN_STROKE = 0,          /* 4: fl, fr, rl, rr [m, + = extension] */
    CTL_IN_STROKE_RATE = 4,     /* 4: [m/s] */
    CTL_IN_ABS_RATE = 8,        /* 3: cabin heave velocity [m/s], roll rate, pitch rate [rad/s] */
    CTL_IN_ACCEL = 11,          /* 2: chassis a_x, a_y [m/s2] */
    CTL_IN_TEST = 13,           /* 3: test heave force [N], roll, pitch moment [N m] */
    CTL_N_IN = 16
};
/* output order of `out` */
enum {
    CTL_OUT_FORCE = 0,          /* 4: force commands fl, fr, rl, rr [N, + up on the cabin] */
    CTL_OUT_UC = 4,             /* 3: u^C heave, roll, pitch */
    CTL_OUT_UA = 7,             /* 3: u^A heave, roll, pitch (before saturation) */
    CTL_N_OUT = 10
};

typedef struct {
    double l_f, l_r, b_l, b_r, h, m, g;
    double x_sense;     /* sensing origin ahead of S (extension; 0 = the paper) */
    double c_s, d_s;
    double I_z, I_phi, I_theta, c_z, c_phi, c_theta, d_z, d_phi, d_theta;
    double lowpass_cutoff_hz, force_limit, sample_time;
    int skyhook_on, feedforward_on, carry_static_weight, compensate_damping;
} CtlParams;

typedef struct {
    double P[3][4];     /* strokes -> q, least squares: G_s^-1 T */
    double Gt[3][3];    /* G_s with zero diagonal */
    double A[4][3];     /* first three columns of T~^-1 */
    double kI[3], kC[3], kD[3];
    double lp_a, lp_b;  /* pre-warped Tustin low-pass */
} CtlMatrices;

typedef struct {
    int first;
    double xi[3];
    double q_prev[3];
    double acc_in_prev[2];
    double acc_f_prev[2];
} CtlState;

/* Derive the matrices from the parameters. Returns 0 on success, else writes a message into err. */
CTL_INTERNAL int ctl_setup(const CtlParams *p, CtlMatrices *mx, char *err, size_t err_len);

CTL_INTERNAL void ctl_reset(CtlState *s);

/* One sample: in[CTL_N_IN] -> out[CTL_N_OUT]. commit != 0 advances the state, 0 only previews. */
CTL_INTERNAL void ctl_sample(const CtlParams *p, const CtlMatrices *mx, CtlState *s, const double *in, double *out,
                int commit);

#endif
