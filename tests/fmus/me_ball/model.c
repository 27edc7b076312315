/* Model Exchange test FMU (variables.py): a bouncing ball, a first-order lag and a ramp with a
 * time event, with optional step events. States and derivatives are table variables; the glue
 * integrates nothing, the importer does. */
#include "model_api.h"

typedef struct {
    long completed_steps;
    int step_event_pending;
} State;

size_t model_state_size(void) { return sizeof(State); }

int model_validate_parameters(ModelContext *ctx) {
    (void)ctx; /* tau > 0 by its min */
    return 0;
}

int model_initialize(ModelContext *ctx) {
    State *s = (State *)ctx->state;
    ModelVars *v = &ctx->v;
    s->completed_steps = 0;
    s->step_event_pending = 0;
    v->level = 0.0;
    v->t_bounce = -1.0;
    v->t_event = -1.0;
    v->bounces = 0;
    v->step_events = 0;
    return 0;
}

void model_outputs(ModelContext *ctx) {
    ModelVars *v = &ctx->v;
    v->der_h = v->v;
    v->der_v = -v->g;
    v->der_x = (v->u + v->boost - v->x) / v->tau;
    v->der_ramp = v->level;
    v->z = (v->v < 0 || v->h < 0) ? v->h : 1.0;
}

int model_event_update(ModelContext *ctx, ModelEventInfo *info) {
    State *s = (State *)ctx->state;
    ModelVars *v = &ctx->v;
    if (v->h <= 0 && v->v < 0) {
        v->v = -v->e * v->v;
        v->h = 0.0;
        v->bounces++;
        v->t_bounce = ctx->time;
        info->values_of_continuous_states_changed = 1;
    }
    if (v->level == 0.0 && ctx->time >= v->t_switch) {
        v->level = 1.0;
        v->t_event = ctx->time;
    }
    if (s->step_event_pending) {
        v->step_events++;
        s->step_event_pending = 0;
    }
    info->next_event_time_defined = v->level == 0.0;
    info->next_event_time = v->t_switch;
    return 0;
}

int model_completed_step(ModelContext *ctx) {
    State *s = (State *)ctx->state;
    s->completed_steps++;
    if (ctx->v.step_every > 0 && s->completed_steps % ctx->v.step_every == 0) {
        s->step_event_pending = 1;
        return 1;
    }
    return 0;
}
