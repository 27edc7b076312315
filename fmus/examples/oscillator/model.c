/* Example model for the cabin-cosim toolchain: m x'' + d x' + k x = F, RK4 with fixed substep. */
#include <math.h>
#include "model_api.h"

typedef struct {
    double x[2]; /* position, velocity */
} State;

size_t model_state_size(void) { return sizeof(State); }

double *model_continuous_states(ModelContext *ctx, size_t *nx) {
    *nx = 2;
    return ((State *)ctx->state)->x;
}

int model_validate_parameters(ModelContext *ctx) {
    if (!(ctx->v.mass > 0.0)) {
        model_log_error(ctx, "parameter 'mass' must be > 0 (got %g)", ctx->v.mass);
        return 1;
    }
    return 0;
}

int model_validate_inputs(ModelContext *ctx) {
    (void)ctx;
    return 0;
}

int model_initialize(ModelContext *ctx) {
    State *s = (State *)ctx->state;
    s->x[0] = ctx->v.x0;
    s->x[1] = 0.0;
    return 0;
}

static void deriv(const ModelContext *ctx, const double *x, double *dx) {
    double f = ctx->v.enable_force ? ctx->v.force : 0.0;
    dx[0] = x[1];
    dx[1] = (f - ctx->v.stiffness * x[0] - ctx->v.damping * x[1]) / ctx->v.mass;
}

int model_step(ModelContext *ctx, double h) {
    State *s = (State *)ctx->state;
    double k1[2], k2[2], k3[2], k4[2], y[2];
    int i;
    deriv(ctx, s->x, k1);
    for (i = 0; i < 2; i++) y[i] = s->x[i] + 0.5 * h * k1[i];
    deriv(ctx, y, k2);
    for (i = 0; i < 2; i++) y[i] = s->x[i] + 0.5 * h * k2[i];
    deriv(ctx, y, k3);
    for (i = 0; i < 2; i++) y[i] = s->x[i] + h * k3[i];
    deriv(ctx, y, k4);
    for (i = 0; i < 2; i++) s->x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    if (!isfinite(s->x[0]) || !isfinite(s->x[1])) {
        model_log_error(ctx, "state became non-finite at t = %g s", ctx->time);
        return 1;
    }
    return 0;
}

void model_outputs(ModelContext *ctx) {
    const State *s = (const State *)ctx->state;
    ctx->v.x = s->x[0];
    ctx->v.v = s->x[1];
    ctx->v.energy = 0.5 * ctx->v.mass * s->x[1] * s->x[1] + 0.5 * ctx->v.stiffness * s->x[0] * s->x[0];
    ctx->v.steps_taken = (int32_t)ctx->n_steps;
    ctx->v.moving_right = s->x[1] > 0.0;
}
