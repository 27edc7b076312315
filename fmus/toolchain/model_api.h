/* The contract between a model (its model.c) and the cabin-cosim FMI glue (fmi_glue.c).
 *
 * A model author writes one variable table (variables.py, which generates model_vars.h/.c
 * with the ModelVars struct and the value-reference enum) and one C file implementing the
 * functions declared at the bottom of this header. The glue provides the FMI 2.0 / 3.0
 * co-simulation entry points, the state machine, range/NaN checks of every set value,
 * integer time counting (t = t0 + n*h_internal) and logging through the FMI logger.
 */
#ifndef CABIN_COSIM_MODEL_API_H
#define CABIN_COSIM_MODEL_API_H

#include <stddef.h>
#include "model_vars.h"

typedef struct ModelContext {
    ModelVars v;                /* every variable of the table, by name (generated struct) */
    void *state;                /* model-private, zeroed, model_state_size() bytes, plain data only */
    double start_time;          /* t0 from SetupExperiment / EnterInitializationMode */
    double time;                /* t0 + n_steps * h_internal */
    unsigned long long n_steps; /* internal substeps taken since t0 */
    void *glue;                 /* opaque, owned by the glue */
} ModelContext;

#if defined(__GNUC__)
#define MODEL_PRINTF_LIKE __attribute__((format(printf, 2, 3)))
#else
#define MODEL_PRINTF_LIKE
#endif

/* Logging helpers (implemented by the glue). Errors are always forwarded to the FMI logger;
 * info messages only when logging is on. Name the offending variable in error messages. */
void model_log_error(ModelContext *ctx, const char *fmt, ...) MODEL_PRINTF_LIKE;
void model_log_info(ModelContext *ctx, const char *fmt, ...) MODEL_PRINTF_LIKE;

/* ---- implemented by the model ------------------------------------------------------------ */

/* Size in bytes of the model-private state (a plain struct without pointers, so the glue can
 * copy and serialize it for Get/SetFMUState). */
size_t model_state_size(void);

/* Fixed internal substep in seconds (may depend on a parameter). Must be > 0. */
double model_internal_step(const ModelContext *ctx);

/* Check parameters. Return 0 if valid; otherwise log (naming the variable) and return nonzero.
 * Called before every initialization and after a tunable parameter changes. */
int model_validate_parameters(ModelContext *ctx);

/* Check inputs beyond what the table's min/max and the NaN check already cover. Called before
 * every step. Return 0 if valid. */
int model_validate_inputs(ModelContext *ctx);

/* Compute the initial state from parameters and current inputs (may be called several times
 * during initialization mode). Return 0 on success. */
int model_initialize(ModelContext *ctx);

#if MODEL_HAS_EXIT_INIT
/* Called once in ExitInitializationMode after model_initialize with the final inputs
 * (e.g. to set lag states to the commanded values). Return 0 on success. */
int model_exit_init(ModelContext *ctx);
#endif

#if MODEL_HAS_BEGIN_STEP
/* Called at the start of every communication step (before its substeps) with the step size,
 * e.g. to interpolate inputs over the step (first-order hold). Return 0 on success. */
int model_begin_step(ModelContext *ctx, double communication_step);
#endif

/* Advance the model by one internal substep h (= model_internal_step) from ctx->time.
 * Return 0 on success; log and return nonzero on failure (e.g. non-finite state). */
int model_step(ModelContext *ctx, double h);

/* Compute all outputs from the current state and inputs. */
void model_outputs(ModelContext *ctx);

/* Pointer to the continuous state vector inside ctx->state and its length (used by the glue
 * to publish the state layout in serialized FMU states; return NULL and 0 if none). */
double *model_continuous_states(ModelContext *ctx, size_t *nx);

#endif /* CABIN_COSIM_MODEL_API_H */
