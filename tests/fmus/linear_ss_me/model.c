/* Linear state-space test model x' = A x + B u, y = C x + D u, Model Exchange (the importer integrates). */
#include "model_api.h"

size_t model_state_size(void) { return 0; }

int model_validate_parameters(ModelContext *ctx) {
    (void)ctx;
    return 0;
}

int model_initialize(ModelContext *ctx) {
    (void)ctx;
    return 0;
}

void model_outputs(ModelContext *ctx) {
    ModelVars *v = &ctx->v;
    const double x1 = v->x1, x2 = v->x2, x3 = v->x3, u1 = v->u1, u2 = v->u2;
    v->der_x1 = v->a11 * x1 + v->a12 * x2 + v->a13 * x3 + v->b11 * u1 + v->b12 * u2;
    v->der_x2 = v->a21 * x1 + v->a22 * x2 + v->a23 * x3 + v->b21 * u1 + v->b22 * u2;
    v->der_x3 = v->a31 * x1 + v->a32 * x2 + v->a33 * x3 + v->b31 * u1 + v->b32 * u2;
    v->y1 = v->c11 * x1 + v->c12 * x2 + v->c13 * x3 + v->d11 * u1 + v->d12 * u2;
    v->y2 = v->c21 * x1 + v->c22 * x2 + v->c23 * x3 + v->d21 * u1 + v->d22 * u2;
}

int model_event_update(ModelContext *ctx, ModelEventInfo *info) {
    (void)ctx;
    info->next_event_time_defined = 0;
    return 0;
}
