/* Linear state-space test model x' = A x + B u, y = C x + D u, co-simulation with RK4 substeps. */
#include <math.h>
#include "model_api.h"

typedef struct {
    double x[3];
} State;

size_t model_state_size(void) { return sizeof(State); }

double *model_continuous_states(ModelContext *ctx, size_t *nx) {
    *nx = 3;
    return ((State *)ctx->state)->x;
}

int model_validate_parameters(ModelContext *ctx) {
    (void)ctx;
    return 0;
}

int model_validate_inputs(ModelContext *ctx) {
    (void)ctx;
    return 0;
}

int model_initialize(ModelContext *ctx) {
    State *s = (State *)ctx->state;
    s->x[0] = s->x[1] = s->x[2] = 0.0;
    return 0;
}

static void deriv(const ModelVars *v, const double *x, double *dx) {
    const double u1 = v->u1, u2 = v->u2;
    dx[0] = v->a11 * x[0] + v->a12 * x[1] + v->a13 * x[2] + v->b11 * u1 + v->b12 * u2;
    dx[1] = v->a21 * x[0] + v->a22 * x[1] + v->a23 * x[2] + v->b21 * u1 + v->b22 * u2;
    dx[2] = v->a31 * x[0] + v->a32 * x[1] + v->a33 * x[2] + v->b31 * u1 + v->b32 * u2;
}

void model_outputs(ModelContext *ctx) {
    ModelVars *v = &ctx->v;
    const double *x = ((State *)ctx->state)->x;
    v->y1 = v->c11 * x[0] + v->c12 * x[1] + v->c13 * x[2] + v->d11 * v->u1 + v->d12 * v->u2;
    v->y2 = v->c21 * x[0] + v->c22 * x[1] + v->c23 * x[2] + v->d21 * v->u1 + v->d22 * v->u2;
}

int model_step(ModelContext *ctx, double h) {
    State *s = (State *)ctx->state;
    double k1[3], k2[3], k3[3], k4[3], y[3];
    int i;
    deriv(&ctx->v, s->x, k1);
    for (i = 0; i < 3; i++) y[i] = s->x[i] + 0.5 * h * k1[i];
    deriv(&ctx->v, y, k2);
    for (i = 0; i < 3; i++) y[i] = s->x[i] + 0.5 * h * k2[i];
    deriv(&ctx->v, y, k3);
    for (i = 0; i < 3; i++) y[i] = s->x[i] + h * k3[i];
    deriv(&ctx->v, y, k4);
    for (i = 0; i < 3; i++) s->x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    for (i = 0; i < 3; i++) {
        if (!isfinite(s->x[i])) {
            model_log_error(ctx, "state %d became non-finite at t = %g s", i, ctx->time);
            return 1;
        }
    }
    return 0;
}
