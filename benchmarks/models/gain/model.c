/* Benchmark model: a static gain y = -k u (no state). */
#include "model_api.h"

typedef struct { double unused[1]; } State;

size_t model_state_size(void) { return sizeof(State); }
double *model_continuous_states(ModelContext *ctx, size_t *nx) { *nx = 0; return ((State *)ctx->state)->unused; }
int model_validate_parameters(ModelContext *ctx) { (void)ctx; return 0; }
int model_validate_inputs(ModelContext *ctx) { (void)ctx; return 0; }
int model_initialize(ModelContext *ctx) { (void)ctx; return 0; }
int model_step(ModelContext *ctx, double h) { (void)ctx; (void)h; return 0; }
void model_outputs(ModelContext *ctx) { ctx->v.y = -ctx->v.k * ctx->v.u; }
