/* Mass chain (variables.py): x_i' = v_i, m v_i' = spring and damper forces of both neighbours
 * (mass 1 tied to a wall at 0, the force input on the last); time events: ticks and t_stop. */
#include "model_api.h"

#define N 10

typedef struct {
    double next_tick;   /* start + (ticks + 1) * t_tick (counted, never accumulated) */
} State;

size_t model_state_size(void) { return sizeof(State); }

int model_validate_parameters(ModelContext *ctx) {
    (void)ctx; /* ranges by min/max */
    return 0;
}

int model_initialize(ModelContext *ctx) {
    State *s = (State *)ctx->state;
    ctx->v.ticks = 0;
    ctx->v.phase = 0;
    s->next_tick = ctx->v.t_tick > 0.0 ? ctx->start_time + ctx->v.t_tick : 1e300;
    return 0;
}

void model_outputs(ModelContext *ctx) {
    ModelVars *v = &ctx->v;
    const double *x[N] = {&v->x1, &v->x2, &v->x3, &v->x4, &v->x5, &v->x6, &v->x7, &v->x8, &v->x9, &v->x10};
    const double *u[N] = {&v->v1, &v->v2, &v->v3, &v->v4, &v->v5, &v->v6, &v->v7, &v->v8, &v->v9, &v->v10};
    double *dx[N] = {&v->der_x1, &v->der_x2, &v->der_x3, &v->der_x4, &v->der_x5,
                     &v->der_x6, &v->der_x7, &v->der_x8, &v->der_x9, &v->der_x10};
    double *dv[N] = {&v->der_v1, &v->der_v2, &v->der_v3, &v->der_v4, &v->der_v5,
                     &v->der_v6, &v->der_v7, &v->der_v8, &v->der_v9, &v->der_v10};
    int i;
    for (i = 0; i < N; i++) {
        double left_x = i ? *x[i - 1] : 0.0, left_v = i ? *u[i - 1] : 0.0;
        double f = v->stiffness * (left_x - *x[i]) + v->damping * (left_v - *u[i]);
        if (i < N - 1) f -= v->stiffness * (*x[i] - *x[i + 1]) + v->damping * (*u[i] - *u[i + 1]);
        else f += v->force;
        *dx[i] = *u[i];
        *dv[i] = f / v->mass;
    }
}

int model_event_update(ModelContext *ctx, ModelEventInfo *info) {
    State *s = (State *)ctx->state;
    ModelVars *v = &ctx->v;
    if (ctx->time >= s->next_tick - 1e-9 * v->t_tick) {   /* the importer may stop a rounding short of it */
        v->ticks++;
        v->phase = !v->phase;
        s->next_tick = ctx->start_time + (double)(v->ticks + 1) * v->t_tick;
    }
    if (ctx->time >= v->t_stop) info->terminate_simulation = 1;
    info->next_event_time_defined = s->next_tick < 1e300 || v->t_stop < 1e300;
    info->next_event_time = s->next_tick < v->t_stop ? s->next_tick : v->t_stop;
    return 0;
}
