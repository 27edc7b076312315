/* Benchmark model: x' = u with one explicit Euler substep (the cheapest possible stateful FMU). */
#include "model_api.h"

typedef struct { double x[1]; } State;

size_t model_state_size(void) { return sizeof(State); }
double *model_continuous_states(ModelContext *ctx, size_t *nx) { *nx = 1; return ((State *)ctx->state)->x; }
int model_validate_parameters(ModelContext *ctx) { (void)ctx; return 0; }
int model_validate_inputs(ModelContext *ctx) { (void)ctx; return 0; }
int model_initialize(ModelContext *ctx) { ((State *)ctx->state)->x[0] = 1.0; return 0; }
int model_step(ModelContext *ctx, double h) { ((State *)ctx->state)->x[0] += h * ctx->v.u; return 0; }
void model_outputs(ModelContext *ctx) { ctx->v.x = ((const State *)ctx->state)->x[0]; }
