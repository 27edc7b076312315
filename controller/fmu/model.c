/* Controller FMU model: binds the variable table to the algorithm in controller_core.c.
 *
 * One internal step = one controller sample = the communication step (the glue refuses any other
 * step before it calls model_step: variables.py, COMMUNICATION_STEP = "internal"). model_step computes
 * sample k from the inputs at t_k and stores the command; model_outputs publishes the stored command
 * (so setting new inputs between steps does not change the outputs: no direct feedthrough within a
 * step). Before the first step, model_outputs previews sample 0 from the current inputs.
 */
#include <math.h>
#include "model_api.h"
#include "controller_core.h"

typedef struct {
    CtlMatrices mx;
    CtlState cs;
    double out[CTL_N_OUT];
} State;

size_t model_state_size(void) { return sizeof(State); }

double *model_continuous_states(ModelContext *ctx, size_t *nx) {
    (void)ctx;
    *nx = 0;
    return NULL;
}

static CtlParams params_of(const ModelContext *ctx) {
    const ModelVars *v = &ctx->v;
    CtlParams p;
    p.l_f = v->l_f;
    p.l_r = v->l_r;
    p.b_l = v->b_l;
    p.b_r = v->b_r;
    p.h = v->h;
    p.x_sense = v->x_sense;
    p.m = v->m;
    p.g = v->g;
    p.c_s = v->c_s;
    p.d_s = v->d_s;
    p.I_z = v->I_z;
    p.I_phi = v->I_phi;
    p.I_theta = v->I_theta;
    p.c_z = v->c_z;
    p.c_phi = v->c_phi;
    p.c_theta = v->c_theta;
    p.d_z = v->d_z;
    p.d_phi = v->d_phi;
    p.d_theta = v->d_theta;
    p.lowpass_cutoff_hz = v->lowpass_cutoff;
    p.force_limit = v->force_limit;
    p.sample_time = v->sample_time;
    p.skyhook_on = v->skyhook_on ? 1 : 0;
    p.feedforward_on = v->feedforward_on ? 1 : 0;
    p.carry_static_weight = v->carry_static_weight ? 1 : 0;
    p.compensate_damping = v->compensate_damping ? 1 : 0;
    return p;
}

static void gather_inputs(const ModelVars *v, double *in) {
    in[CTL_IN_STROKE + 0] = v->stroke_fl;
    in[CTL_IN_STROKE + 1] = v->stroke_fr;
    in[CTL_IN_STROKE + 2] = v->stroke_rl;
    in[CTL_IN_STROKE + 3] = v->stroke_rr;
    in[CTL_IN_STROKE_RATE + 0] = v->stroke_rate_fl;
    in[CTL_IN_STROKE_RATE + 1] = v->stroke_rate_fr;
    in[CTL_IN_STROKE_RATE + 2] = v->stroke_rate_rl;
    in[CTL_IN_STROKE_RATE + 3] = v->stroke_rate_rr;
    in[CTL_IN_ABS_RATE + 0] = v->cabin_heave_velocity;
    in[CTL_IN_ABS_RATE + 1] = v->cabin_roll_rate;
    in[CTL_IN_ABS_RATE + 2] = v->cabin_pitch_rate;
    in[CTL_IN_ACCEL + 0] = v->chassis_accel_x;
    in[CTL_IN_ACCEL + 1] = v->chassis_accel_y;
    in[CTL_IN_TEST + 0] = v->test_force_heave;
    in[CTL_IN_TEST + 1] = v->test_moment_roll;
    in[CTL_IN_TEST + 2] = v->test_moment_pitch;
}

int model_validate_parameters(ModelContext *ctx) {
    const ModelVars *v = &ctx->v;
    CtlParams p = params_of(ctx);
    CtlMatrices mx;
    char err[256];
    if (!(v->m > 0.0)) {
        model_log_error(ctx, "parameter 'm' must be > 0 (got %g)", v->m);
        return 1;
    }
    if (ctl_setup(&p, &mx, err, sizeof err) != 0) {
        model_log_error(ctx, "invalid parameters: %s", err);
        return 1;
    }
    return 0;
}

int model_validate_inputs(ModelContext *ctx) {
    (void)ctx; /* NaN/Inf inputs are rejected by the glue when they are set */
    return 0;
}

int model_initialize(ModelContext *ctx) {
    State *s = (State *)ctx->state;
    CtlParams p = params_of(ctx);
    char err[256];
    if (ctl_setup(&p, &s->mx, err, sizeof err) != 0) {
        model_log_error(ctx, "invalid parameters: %s", err);
        return 1;
    }
    ctl_reset(&s->cs);
    return 0;
}

int model_step(ModelContext *ctx, double h) {
    State *s = (State *)ctx->state;
    CtlParams p = params_of(ctx);
    double in[CTL_N_IN];
    int i;
    (void)h;
    gather_inputs(&ctx->v, in);
    ctl_sample(&p, &s->mx, &s->cs, in, s->out, 1);
    for (i = 0; i < CTL_N_OUT; i++) {
        if (!isfinite(s->out[i])) {
            model_log_error(ctx, "non-finite controller output at t = %g s (check the inputs)", ctx->time);
            return 1;
        }
    }
    return 0;
}

void model_outputs(ModelContext *ctx) {
    State *s = (State *)ctx->state;
    ModelVars *v = &ctx->v;
    const double *o = s->out;
    double preview[CTL_N_OUT];
    if (s->cs.first) {
        /* before the first sample: what sample 0 will command for the current inputs */
        CtlParams p = params_of(ctx);
        double in[CTL_N_IN];
        CtlState tmp = s->cs;
        gather_inputs(v, in);
        ctl_sample(&p, &s->mx, &tmp, in, preview, 0);
        o = preview;
    }
    v->force_cmd_fl = o[CTL_OUT_FORCE + 0];
    v->force_cmd_fr = o[CTL_OUT_FORCE + 1];
    v->force_cmd_rl = o[CTL_OUT_FORCE + 2];
    v->force_cmd_rr = o[CTL_OUT_FORCE + 3];
    v->uC_heave = o[CTL_OUT_UC + 0];
    v->uC_roll = o[CTL_OUT_UC + 1];
    v->uC_pitch = o[CTL_OUT_UC + 2];
    v->uA_heave = o[CTL_OUT_UA + 0];
    v->uA_roll = o[CTL_OUT_UA + 1];
    v->uA_pitch = o[CTL_OUT_UA + 2];
}
