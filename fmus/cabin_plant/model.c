/* Chassis/cabin plant: tractor chassis with axles and tyres carrying a truck cabin on four
 * active/passive corners. Equations: fmus/README.md; cabin part is the paper's eq. 3 with T
 * including the h*phi and h*theta terms and the disturbance vector w of eq. 4.
 *
 * Generalised coordinates (deviations from static equilibrium, x forward, y left, z up,
 * roll > 0 left up, pitch > 0 nose down):
 *   0 chassis heave at CG      1 chassis pitch           2 front frame section roll
 *   3 rear frame section roll  4 frame bending modal     5 front axle heave
 *   6 front axle roll          7 rear axle heave         8 rear axle roll
 *   9 cabin CG heave          10 cabin roll             11 cabin pitch
 *  12 middle frame section roll (carries the rear cab mounts)
 *  13 cabin warp (twist of the cab structure, front minus rear cross-member roll; parameter cab_warp,
 *     frozen at 0 when it is off so the rigid cab of the paper's Assumption 1 is unchanged)
 * State x = [q(14), dq/dt(14), actuator forces(4)], integrated with classical RK4.
 */
#include <math.h>
#include <string.h>
#include "model_api.h"

#define NQ 14
#define PI 3.14159265358979323846
#define NX (2 * NQ + 4)

enum { FL = 0, FR = 1, RL = 2, RR = 3 };
enum { Q_ZC = 0, Q_THC, Q_PHF, Q_PHR, Q_BEND, Q_ZAF, Q_PHAF, Q_ZAR, Q_PHAR, Q_ZS, Q_PHS, Q_THS, Q_PHM, Q_W };

typedef struct {
    double x[NX];
    /* first-order hold of the road inputs over the current communication step */
    double road_start[4];
    double road_rate[4];
    double t_step_start;
    /* derived from parameters at initialisation */
    int active;
    double cs, ds, kstab;
    double f_pre[4];      /* spring preload per corner (passive) */
    double f_static[4];   /* static corner load (m g split) */
    double xc[4], yc[4];  /* corner position relative to S */
    int warp;             /* cab warp degree of freedom on */
    double ew[4];         /* corner displacement per unit cab warp (m/rad) */
    double kw, cw;        /* cab warp stiffness and damping */
    double xm[4];         /* mount x relative to the chassis CG */
    double psi_m[4];      /* bending mode shape at the mounts */
    int sec_m[4];         /* frame section (roll coordinate) of each mount */
    double x_fa, x_ra;    /* axle x relative to the chassis CG */
    double kb, cb;        /* bending modal stiffness and damping */
    double tau;           /* actuator time constant */
    double mass[NQ];
} State;

typedef struct {
    double stroke[4], stroke_rate[4], corner_force[4], bump[4], mount[4], mount_rate[4];
    double qdd[NQ];
} Aux;

size_t model_state_size(void) { return sizeof(State); }

double *model_continuous_states(ModelContext *ctx, size_t *nx) {
    *nx = NX;
    return ((State *)ctx->state)->x;
}

#define REQUIRE_POSITIVE(name)                                                                   \
    if (!(v->name > 0.0)) {                                                                      \
        model_log_error(ctx, "parameter '" #name "' must be > 0 (got %g)", v->name);           \
        return 1;                                                                                \
    }

int model_validate_parameters(ModelContext *ctx) {
    const ModelVars *v = &ctx->v;
    REQUIRE_POSITIVE(h_internal);
    REQUIRE_POSITIVE(cab_mass);
    REQUIRE_POSITIVE(cab_Jx);
    REQUIRE_POSITIVE(cab_Jy);
    REQUIRE_POSITIVE(chassis_mass);
    REQUIRE_POSITIVE(chassis_Jy);
    REQUIRE_POSITIVE(chassis_Jx_front);
    REQUIRE_POSITIVE(chassis_Jx_middle);
    REQUIRE_POSITIVE(chassis_Jx_rear);
    REQUIRE_POSITIVE(front_axle_mass);
    REQUIRE_POSITIVE(rear_axle_mass);
    REQUIRE_POSITIVE(front_axle_Jx);
    REQUIRE_POSITIVE(rear_axle_Jx);
    REQUIRE_POSITIVE(frame_bending_modal_mass);
    REQUIRE_POSITIVE(actuator_bandwidth);
    REQUIRE_POSITIVE(wheelbase);
    REQUIRE_POSITIVE(bumpstop_progressive_range);
    if (!(v->cab_lf + v->cab_lr > 0.0)) {
        model_log_error(ctx, "parameters 'cab_lf' + 'cab_lr' must be > 0 (corner spacing)");
        return 1;
    }
    if (!(v->cab_bl + v->cab_br > 0.0)) {
        model_log_error(ctx, "parameters 'cab_bl' + 'cab_br' must be > 0 (corner track)");
        return 1;
    }
    if (v->cab_warp && !(v->cab_warp_inertia > 0.0)) {
        model_log_error(ctx, "parameter 'cab_warp_inertia' must be > 0 when 'cab_warp' is on (got %g)",
                        v->cab_warp_inertia);
        return 1;
    }
    return 0;
}

int model_validate_inputs(ModelContext *ctx) {
    (void)ctx; /* NaN/Inf inputs are rejected by the glue when they are set */
    return 0;
}

/* Static corner loads: solve [T; no-warp] F = [m g, 0, 0, 0] at zero angles (paper eq. 9/10). */
static void static_loads(const ModelVars *v, double f[4]) {
    double a[4][5];
    const double xc[4] = {v->cab_lf, v->cab_lf, -v->cab_lr, -v->cab_lr};
    const double yc[4] = {v->cab_bl, -v->cab_br, v->cab_bl, -v->cab_br};
    const double warp[4] = {-1.0, 1.0, 1.0, -1.0};
    int i, j, k;
    for (j = 0; j < 4; j++) {
        a[0][j] = 1.0;
        a[1][j] = yc[j];
        a[2][j] = -xc[j];
        a[3][j] = warp[j];
    }
    a[0][4] = v->cab_mass * v->gravity;
    a[1][4] = a[2][4] = a[3][4] = 0.0;
    for (k = 0; k < 4; k++) { /* Gauss-Jordan with partial pivoting */
        int p = k;
        for (i = k + 1; i < 4; i++)
            if (fabs(a[i][k]) > fabs(a[p][k])) p = i;
        if (p != k)
            for (j = 0; j < 5; j++) {
                double t = a[k][j];
                a[k][j] = a[p][j];
                a[p][j] = t;
            }
        for (i = 0; i < 4; i++) {
            double r;
            if (i == k) continue;
            r = a[i][k] / a[k][k];
            for (j = k; j < 5; j++) a[i][j] -= r * a[k][j];
        }
    }
    for (i = 0; i < 4; i++) f[i] = a[i][4] / a[i][i];
}

static void derive(ModelContext *ctx) {
    const ModelVars *v = &ctx->v;
    State *s = (State *)ctx->state;
    int i;
    double x_s = v->chassis_cg_behind_front_axle - v->cab_S_behind_front_axle; /* S ahead of chassis CG */
    double wb = 2.0 * PI * v->frame_bending_frequency;
    s->active = v->configuration == 3;
    switch (v->configuration) {
    case 1: s->cs = v->steel_spring_rate; s->ds = v->steel_damper_rate; s->kstab = v->cab_stabiliser_rate; break;
    case 2: s->cs = v->air_spring_rate; s->ds = v->air_damper_rate; s->kstab = v->cab_stabiliser_rate; break;
    default: s->cs = v->active_spring_rate; s->ds = v->active_damper_rate; s->kstab = 0.0; break;
    }
    static_loads(v, s->f_static);
    for (i = 0; i < 4; i++) s->f_pre[i] = s->active ? 0.0 : s->f_static[i];
    s->xc[FL] = s->xc[FR] = v->cab_lf;
    s->xc[RL] = s->xc[RR] = -v->cab_lr;
    s->yc[FL] = s->yc[RL] = v->cab_bl;
    s->yc[FR] = s->yc[RR] = -v->cab_br;
    for (i = 0; i < 4; i++) s->xm[i] = x_s + s->xc[i];
    s->psi_m[FL] = s->psi_m[FR] = v->bending_shape_cab_front;
    s->psi_m[RL] = s->psi_m[RR] = v->bending_shape_cab_rear;
    s->sec_m[FL] = s->sec_m[FR] = Q_PHF;
    s->sec_m[RL] = s->sec_m[RR] = Q_PHM;
    s->x_fa = v->chassis_cg_behind_front_axle;
    s->x_ra = v->chassis_cg_behind_front_axle - v->wheelbase;
    s->kb = v->frame_bending_modal_mass * wb * wb;
    s->cb = 2.0 * v->frame_bending_damping_ratio * v->frame_bending_modal_mass * wb;
    s->tau = 1.0 / (2.0 * PI * v->actuator_bandwidth);
    s->mass[Q_ZC] = v->chassis_mass;
    s->mass[Q_THC] = v->chassis_Jy;
    s->mass[Q_PHF] = v->chassis_Jx_front;
    s->mass[Q_PHR] = v->chassis_Jx_rear;
    s->mass[Q_BEND] = v->frame_bending_modal_mass;
    s->mass[Q_ZAF] = v->front_axle_mass;
    s->mass[Q_PHAF] = v->front_axle_Jx;
    s->mass[Q_ZAR] = v->rear_axle_mass;
    s->mass[Q_PHAR] = v->rear_axle_Jx;
    s->mass[Q_ZS] = v->cab_mass;
    s->mass[Q_PHS] = v->cab_Jx;
    s->mass[Q_THS] = v->cab_Jy;
    s->mass[Q_PHM] = v->chassis_Jx_middle;
    /* cab warp: the corners move by +-(b_l + b_r)/4 per radian of twist in the no-warp pattern of
     * paper eq. 9 (fl, rr up; fr, rl down), which is orthogonal to heave, roll and pitch */
    s->warp = v->cab_warp != 0;
    for (i = 0; i < 4; i++) s->ew[i] = (i == FL || i == RR ? 0.25 : -0.25) * (v->cab_bl + v->cab_br);
    s->mass[Q_W] = s->warp ? v->cab_warp_inertia : 1.0;
    s->kw = v->cab_warp_stiffness;
    s->cw = 2.0 * v->cab_warp_damping_ratio * sqrt(v->cab_warp_stiffness * v->cab_warp_inertia);
}

/* Progressive bump stop: zero inside +-free travel; beyond it the stiffness rises linearly from
 * k0 to k1 over the progressive range, then stays k1. Returns the force on the cabin (+ up). */
static double bumpstop_force(const ModelVars *v, double stroke) {
    double free_travel = v->bumpstop_free_travel, k0 = v->bumpstop_rate_initial, k1 = v->bumpstop_rate_final;
    double r = v->bumpstop_progressive_range;
    double d = fabs(stroke) - free_travel, f;
    if (d <= 0.0) return 0.0;
    if (d <= r) f = k0 * d + 0.5 * (k1 - k0) * d * d / r;
    else f = k0 * r + 0.5 * (k1 - k0) * r + k1 * (d - r);
    return stroke > 0.0 ? -f : f;
}

static double bumpstop_energy(const ModelVars *v, double stroke) {
    double free_travel = v->bumpstop_free_travel, k0 = v->bumpstop_rate_initial, k1 = v->bumpstop_rate_final;
    double r = v->bumpstop_progressive_range;
    double d = fabs(stroke) - free_travel;
    if (d <= 0.0) return 0.0;
    if (d <= r) return 0.5 * k0 * d * d + (k1 - k0) * d * d * d / (6.0 * r);
    return 0.5 * k0 * r * r + (k1 - k0) * r * r / 6.0 + (k0 * r + 0.5 * (k1 - k0) * r) * (d - r) +
           0.5 * k1 * (d - r) * (d - r);
}

/* frame vertical displacement (or velocity, with qq = dq/dt) at station xp, lateral y */
static double frame_at(const double *qq, double xp, double y, int section_roll, double psi) {
    return qq[Q_ZC] - xp * qq[Q_THC] + y * qq[section_roll] + psi * qq[Q_BEND];
}

static void frame_force(double *Q, double xp, double y, int section_roll, double psi, double f) {
    Q[Q_ZC] += f;
    Q[Q_THC] += -xp * f;
    Q[section_roll] += y * f;
    Q[Q_BEND] += psi * f;
}

static double clamp(double x, double lim) { return x > lim ? lim : (x < -lim ? -lim : x); }

static void road_at(const State *s, double t, double r[4], double rd[4]) {
    int i;
    for (i = 0; i < 4; i++) {
        rd[i] = s->road_rate[i];
        r[i] = s->road_start[i] + s->road_rate[i] * (t - s->t_step_start);
    }
}

/* Right-hand side dx/dt at time t; fills aux (strokes, forces, accelerations) if non-NULL. */
static void deriv(const ModelContext *ctx, double t, const double *x, double *dx, Aux *aux) {
    const ModelVars *v = &ctx->v;
    const State *s = (const State *)ctx->state;
    const double *q = x, *qd = x + NQ, *fa = x + 2 * NQ;
    double Q[NQ], F[4], st[4], sr[4], bump[4], mnt[4], mntd[4];
    double r[4], rd[4];
    double m = v->cab_mass, h = v->cab_h, lf = v->cab_lf, lr = v->cab_lr;
    double ax = v->manoeuvre_ax, ay = v->manoeuvre_ay;
    double fyf = m * ay * lr / (lf + lr), fyr = m * ay * lf / (lf + lr), fx = m * ax;
    double sumF = 0.0, mx = 0.0, my = 0.0, wm, tors;
    int i, side;
    memset(Q, 0, sizeof Q);
    road_at(s, t, r, rd);

    /* cabin corners */
    for (i = 0; i < 4; i++) {
        double cab = q[Q_ZS] + s->yc[i] * q[Q_PHS] - s->xc[i] * q[Q_THS];
        double cabd = qd[Q_ZS] + s->yc[i] * qd[Q_PHS] - s->xc[i] * qd[Q_THS];
        if (s->warp) {
            cab += s->ew[i] * q[Q_W];
            cabd += s->ew[i] * qd[Q_W];
        }
        mnt[i] = frame_at(q, s->xm[i], s->yc[i], s->sec_m[i], s->psi_m[i]);
        mntd[i] = frame_at(qd, s->xm[i], s->yc[i], s->sec_m[i], s->psi_m[i]);
        st[i] = cab - mnt[i];
        sr[i] = cabd - mntd[i];
        bump[i] = bumpstop_force(v, st[i]);
        F[i] = s->f_pre[i] - s->cs * st[i] - s->ds * sr[i] + bump[i] + fa[i];
    }
    if (s->kstab > 0.0) { /* front roll stabiliser between the front corners */
        double track = v->cab_bl + v->cab_br;
        double rho = (st[FL] - st[FR]) / track;
        F[FL] += -s->kstab * rho / track;
        F[FR] += s->kstab * rho / track;
    }
    for (i = 0; i < 4; i++) {
        sumF += F[i];
        mx += (h * q[Q_PHS] + s->yc[i]) * F[i];
        my += (h * q[Q_THS] - s->xc[i]) * F[i];
        frame_force(Q, s->xm[i], s->yc[i], s->sec_m[i], s->psi_m[i], -(F[i] - s->f_static[i]));
    }
    /* paper eq. 3 with w of eq. 4 (F_x = m a_x forward force, F_yf/F_yr split by yaw balance) */
    Q[Q_ZS] = sumF - m * v->gravity;
    Q[Q_PHS] = mx + h * (fyf + fyr) + q[Q_THS] * (lf * fyf - lr * fyr);
    Q[Q_THS] = my - (h + lf * q[Q_THS]) * fx + q[Q_PHS] * (lf * fyf - lr * fyr);
    if (s->warp) { /* the corner forces twist the cab against its structural stiffness */
        Q[Q_W] = -s->kw * q[Q_W] - s->cw * qd[Q_W];
        for (i = 0; i < 4; i++) Q[Q_W] += s->ew[i] * F[i];
    }

    /* axles: suspension (spring + damper per side), anti-roll bar, tyres */
    for (side = 0; side < 2; side++) {
        int front = side == 0;
        double xa = front ? s->x_fa : s->x_ra;
        int sec = front ? Q_PHF : Q_PHR, za = front ? Q_ZAF : Q_ZAR, pa = front ? Q_PHAF : Q_PHAR;
        double psi = front ? v->bending_shape_front_axle : v->bending_shape_rear_axle;
        double half_s = 0.5 * (front ? v->front_spring_spacing : v->rear_spring_spacing);
        double half_t = 0.5 * (front ? v->front_track : v->rear_track);
        double ks = front ? v->front_spring_rate : v->rear_spring_rate;
        double cs = front ? v->front_damper_rate : v->rear_damper_rate;
        double karb = front ? v->front_antiroll_rate : v->rear_antiroll_rate;
        double kt = front ? v->front_tyre_rate : v->rear_tyre_rate;
        double ct = front ? v->front_tyre_damping : v->rear_tyre_damping;
        int lr_;
        for (lr_ = 0; lr_ < 2; lr_++) {
            double sign = lr_ == 0 ? 1.0 : -1.0; /* left, right */
            double y = sign * half_s, yt = sign * half_t;
            double d = frame_at(q, xa, y, sec, psi) - (q[za] + y * q[pa]);
            double dd = frame_at(qd, xa, y, sec, psi) - (qd[za] + y * qd[pa]);
            double f = -ks * d - cs * dd; /* on the frame, + up */
            int w = (front ? 0 : 2) + lr_;
            double dt_ = q[za] + yt * q[pa] - r[w];
            double dtd = qd[za] + yt * qd[pa] - rd[w];
            double ft = -kt * dt_ - ct * dtd;
            frame_force(Q, xa, y, sec, psi, f);
            Q[za] += -f + ft;
            Q[pa] += -f * y + ft * yt;
        }
        wm = -karb * (q[sec] - q[pa]);
        Q[sec] += wm;
        Q[pa] -= wm;
    }
    /* frame torsion between the sections (front - middle - rear), bending mode */
    tors = -v->frame_torsion_stiffness_front * (q[Q_PHF] - q[Q_PHM]) - v->frame_torsion_damping * (qd[Q_PHF] - qd[Q_PHM]);
    Q[Q_PHF] += tors;
    Q[Q_PHM] -= tors;
    tors = -v->frame_torsion_stiffness_rear * (q[Q_PHM] - q[Q_PHR]) - v->frame_torsion_damping * (qd[Q_PHM] - qd[Q_PHR]);
    Q[Q_PHM] += tors;
    Q[Q_PHR] -= tors;
    Q[Q_BEND] += -s->kb * q[Q_BEND] - s->cb * qd[Q_BEND];
    /* manoeuvre: inertial loads of the chassis and of the cab's horizontal mount forces */
    {
        double L = v->wheelbase, lcf = v->chassis_cg_behind_front_axle, lcr = L - lcf;
        double mc = v->chassis_mass, hcg = v->chassis_cg_height, zm = v->cab_mount_height;
        Q[Q_THC] += -ax * (mc * (hcg - v->pitch_centre_height) + m * (zm - v->pitch_centre_height));
        /* the cab's lateral mount forces F_yf (front mounts) and F_yr (rear mounts) at mount height */
        Q[Q_PHF] += ay * mc * lcr / L * (hcg - v->roll_axis_height) + fyf * (zm - v->roll_axis_height);
        Q[Q_PHM] += fyr * (zm - v->roll_axis_height);
        Q[Q_PHR] += ay * (mc * lcf / L * (hcg - v->roll_axis_height));
    }
    for (i = 0; i < NQ; i++) {
        dx[i] = qd[i];
        dx[NQ + i] = Q[i] / s->mass[i];
    }
    for (i = 0; i < 4; i++) {
        const double cmd[4] = {v->force_cmd_fl, v->force_cmd_fr, v->force_cmd_rl, v->force_cmd_rr};
        double target = s->active ? clamp(cmd[i], v->actuator_force_limit) : 0.0;
        dx[2 * NQ + i] = (target - fa[i]) / s->tau;
    }
    if (aux) {
        for (i = 0; i < 4; i++) {
            aux->stroke[i] = st[i];
            aux->stroke_rate[i] = sr[i];
            aux->corner_force[i] = F[i];
            aux->bump[i] = bump[i];
            aux->mount[i] = mnt[i];
            aux->mount_rate[i] = mntd[i];
        }
        for (i = 0; i < NQ; i++) aux->qdd[i] = dx[NQ + i];
    }
}

int model_initialize(ModelContext *ctx) {
    State *s = (State *)ctx->state;
    const ModelVars *v = &ctx->v;
    const double cmd[4] = {v->force_cmd_fl, v->force_cmd_fr, v->force_cmd_rl, v->force_cmd_rr};
    const double road[4] = {v->road_front_left, v->road_front_right, v->road_rear_left, v->road_rear_right};
    int i;
    derive(ctx);
    memset(s->x, 0, sizeof s->x);
    s->x[Q_ZS] = v->initial_cabin_heave;
    s->x[Q_PHS] = v->initial_cabin_roll;
    s->x[Q_THS] = v->initial_cabin_pitch;
    for (i = 0; i < 4; i++) {
        /* actuator lag starts at the (propagated) command, so a run starts at rest */
        s->x[2 * NQ + i] = s->active ? clamp(cmd[i], v->actuator_force_limit) : 0.0;
        s->road_start[i] = road[i];
        s->road_rate[i] = 0.0;
    }
    /* a uniform initial road height lifts the whole vehicle rigidly (still at rest) */
    {
        double r0 = 0.25 * (road[0] + road[1] + road[2] + road[3]);
        s->x[Q_ZC] += r0;
        s->x[Q_ZAF] += r0;
        s->x[Q_ZAR] += r0;
        s->x[Q_ZS] += r0;
    }
    s->t_step_start = ctx->time;
    return 0;
}

int model_begin_step(ModelContext *ctx, double dt) {
    State *s = (State *)ctx->state;
    const ModelVars *v = &ctx->v;
    const double road[4] = {v->road_front_left, v->road_front_right, v->road_rear_left, v->road_rear_right};
    int i;
    for (i = 0; i < 4; i++) {
        double now = s->road_start[i] + s->road_rate[i] * (ctx->time - s->t_step_start);
        s->road_start[i] = now;
        s->road_rate[i] = (road[i] - now) / dt;
    }
    s->t_step_start = ctx->time;
    return 0;
}

int model_step(ModelContext *ctx, double h) {
    State *s = (State *)ctx->state;
    double k1[NX], k2[NX], k3[NX], k4[NX], y[NX];
    double t = ctx->time;
    int i;
    deriv(ctx, t, s->x, k1, NULL);
    for (i = 0; i < NX; i++) y[i] = s->x[i] + 0.5 * h * k1[i];
    deriv(ctx, t + 0.5 * h, y, k2, NULL);
    for (i = 0; i < NX; i++) y[i] = s->x[i] + 0.5 * h * k2[i];
    deriv(ctx, t + 0.5 * h, y, k3, NULL);
    for (i = 0; i < NX; i++) y[i] = s->x[i] + h * k3[i];
    deriv(ctx, t + h, y, k4, NULL);
    for (i = 0; i < NX; i++) {
        s->x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        if (!isfinite(s->x[i])) {
            model_log_error(ctx, "state %d became non-finite at t = %g s (check parameters and inputs)", i, t);
            return 1;
        }
    }
    return 0;
}

static double energy(const ModelContext *ctx, const Aux *a) {
    const ModelVars *v = &ctx->v;
    const State *s = (const State *)ctx->state;
    const double *q = s->x, *qd = s->x + NQ;
    double e = 0.0, r[4], rd[4];
    int i, side;
    road_at(s, ctx->time, r, rd);
    for (i = 0; i < NQ; i++) e += 0.5 * s->mass[i] * qd[i] * qd[i];
    for (i = 0; i < 4; i++) e += 0.5 * s->cs * a->stroke[i] * a->stroke[i] + bumpstop_energy(v, a->stroke[i]);
    if (s->kstab > 0.0) {
        double rho = (a->stroke[FL] - a->stroke[FR]) / (v->cab_bl + v->cab_br);
        e += 0.5 * s->kstab * rho * rho;
    }
    /* inverted-pendulum term of T (h*phi, h*theta times the static load m g) */
    e -= 0.5 * v->cab_mass * v->gravity * v->cab_h * (q[Q_PHS] * q[Q_PHS] + q[Q_THS] * q[Q_THS]);
    for (side = 0; side < 2; side++) {
        int front = side == 0, lr_;
        double xa = front ? s->x_fa : s->x_ra;
        int sec = front ? Q_PHF : Q_PHR, za = front ? Q_ZAF : Q_ZAR, pa = front ? Q_PHAF : Q_PHAR;
        double psi = front ? v->bending_shape_front_axle : v->bending_shape_rear_axle;
        double half_s = 0.5 * (front ? v->front_spring_spacing : v->rear_spring_spacing);
        double half_t = 0.5 * (front ? v->front_track : v->rear_track);
        double ks = front ? v->front_spring_rate : v->rear_spring_rate;
        double karb = front ? v->front_antiroll_rate : v->rear_antiroll_rate;
        double kt = front ? v->front_tyre_rate : v->rear_tyre_rate;
        for (lr_ = 0; lr_ < 2; lr_++) {
            double sign = lr_ == 0 ? 1.0 : -1.0;
            double d = frame_at(q, xa, sign * half_s, sec, psi) - (q[za] + sign * half_s * q[pa]);
            double dt_ = q[za] + sign * half_t * q[pa] - r[(front ? 0 : 2) + lr_];
            e += 0.5 * ks * d * d + 0.5 * kt * dt_ * dt_;
        }
        e += 0.5 * karb * (q[sec] - q[pa]) * (q[sec] - q[pa]);
    }
    e += 0.5 * v->frame_torsion_stiffness_front * (q[Q_PHF] - q[Q_PHM]) * (q[Q_PHF] - q[Q_PHM]);
    e += 0.5 * v->frame_torsion_stiffness_rear * (q[Q_PHM] - q[Q_PHR]) * (q[Q_PHM] - q[Q_PHR]);
    e += 0.5 * s->kb * q[Q_BEND] * q[Q_BEND];
    if (s->warp) e += 0.5 * s->kw * q[Q_W] * q[Q_W];
    return e;
}

void model_outputs(ModelContext *ctx) {
    ModelVars *v = &ctx->v;
    State *s = (State *)ctx->state;
    const double *q = s->x, *qd = s->x + NQ, *fa = s->x + 2 * NQ;
    double dx[NX];
    Aux a;
    double lf = v->cab_lf, lr = v->cab_lr, h = v->cab_h;
    double d_mount = v->cab_mount_height - v->chassis_cg_height;
    double front, rear, ax_v, ay_v, acg_x, acg_y, power = 0.0;
    int i;
    deriv(ctx, ctx->time, s->x, dx, &a);
    v->stroke_fl = a.stroke[FL]; v->stroke_fr = a.stroke[FR]; v->stroke_rl = a.stroke[RL]; v->stroke_rr = a.stroke[RR];
    v->stroke_rate_fl = a.stroke_rate[FL]; v->stroke_rate_fr = a.stroke_rate[FR];
    v->stroke_rate_rl = a.stroke_rate[RL]; v->stroke_rate_rr = a.stroke_rate[RR];
    v->cabin_heave_velocity = qd[Q_ZS];
    v->cabin_roll_rate = qd[Q_PHS];
    v->cabin_pitch_rate = qd[Q_THS];
    /* chassis at the mounts: manoeuvre plus the rotation of the frame below the mount plane */
    ax_v = v->manoeuvre_ax + d_mount * a.qdd[Q_THC];
    ay_v = v->manoeuvre_ay - d_mount * 0.5 * (a.qdd[Q_PHF] + a.qdd[Q_PHM]);
    v->chassis_accel_x = ax_v;
    v->chassis_accel_y = ay_v;
    /* cabin CG (held in x/y at S, Assumption 3) and driver point P: a_P = a_CG + alpha x r_P */
    acg_x = ax_v + h * a.qdd[Q_THS];
    acg_y = ay_v - h * a.qdd[Q_PHS];
    v->driver_accel_x = acg_x + a.qdd[Q_THS] * v->driver_z;
    v->driver_accel_y = acg_y - a.qdd[Q_PHS] * v->driver_z;
    v->driver_accel_z = a.qdd[Q_ZS] + a.qdd[Q_PHS] * v->driver_y - a.qdd[Q_THS] * v->driver_x;
    if (v->driver_accel_gravity) {
        v->driver_accel_x += -v->gravity * q[Q_THS];
        v->driver_accel_y += v->gravity * q[Q_PHS];
    }
    if (s->warp) { /* the twisted cab: sections roll by warp * (x - x_c) / L about the mount plane */
        double xr = (v->driver_x - 0.5 * (lf - lr)) / (lf + lr), yr = v->driver_y - 0.5 * (v->cab_bl - v->cab_br);
        v->driver_accel_z += a.qdd[Q_W] * xr * yr;
        v->driver_accel_y += -(h + v->driver_z) * a.qdd[Q_W] * xr;
        if (v->driver_accel_gravity) {
            v->driver_accel_x += v->gravity * q[Q_W] * yr / (lf + lr);
            v->driver_accel_y += v->gravity * q[Q_W] * xr;
        }
    }
    v->cabin_warp = q[Q_W];
    v->cabin_warp_rate = qd[Q_W];
    v->cabin_accel_z = a.qdd[Q_ZS];
    v->cabin_roll_accel = a.qdd[Q_PHS];
    v->cabin_pitch_accel = a.qdd[Q_THS];
    v->cabin_heave = q[Q_ZS];
    v->cabin_roll = q[Q_PHS];
    v->cabin_pitch = q[Q_THS];
    front = 0.5 * (a.mount[FL] + a.mount[FR]);
    rear = 0.5 * (a.mount[RL] + a.mount[RR]);
    v->chassis_heave = (lr * front + lf * rear) / (lf + lr);
    v->chassis_pitch = (rear - front) / (lf + lr);
    v->chassis_roll = 0.5 * ((a.mount[FL] - a.mount[FR]) + (a.mount[RL] - a.mount[RR])) / (v->cab_bl + v->cab_br);
    v->actuator_force_fl = fa[FL]; v->actuator_force_fr = fa[FR];
    v->actuator_force_rl = fa[RL]; v->actuator_force_rr = fa[RR];
    v->bumpstop_force_fl = a.bump[FL]; v->bumpstop_force_fr = a.bump[FR];
    v->bumpstop_force_rl = a.bump[RL]; v->bumpstop_force_rr = a.bump[RR];
    for (i = 0; i < 4; i++) power += fa[i] * a.stroke_rate[i];
    v->actuator_power = power;
    v->corner_force_fl = a.corner_force[FL]; v->corner_force_fr = a.corner_force[FR];
    v->corner_force_rl = a.corner_force[RL]; v->corner_force_rr = a.corner_force[RR];
    v->mount_heave_fl = a.mount[FL]; v->mount_heave_fr = a.mount[FR];
    v->mount_heave_rl = a.mount[RL]; v->mount_heave_rr = a.mount[RR];
    v->mount_heave_rate_fl = a.mount_rate[FL]; v->mount_heave_rate_fr = a.mount_rate[FR];
    v->mount_heave_rate_rl = a.mount_rate[RL]; v->mount_heave_rate_rr = a.mount_rate[RR];
    v->front_axle_heave = q[Q_ZAF];
    v->rear_axle_heave = q[Q_ZAR];
    v->total_energy = energy(ctx, &a);
    v->static_load_front = 0.5 * (s->f_static[FL] + s->f_static[FR]);
    v->static_load_rear = 0.5 * (s->f_static[RL] + s->f_static[RR]);
}
