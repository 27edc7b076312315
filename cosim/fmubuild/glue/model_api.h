/* The contract between a model (its model.c) and the cabin-cosim FMI glue (fmi_glue.c).
 *
 * A model author writes one variable table (variables.py, which generates model_vars.h/.c with the
 * ModelVars struct and the value-reference enum) and one C file implementing the functions declared
 * at the bottom of this header. The glue provides the FMI 2.0 / 3.0 entry points (co-simulation or
 * Model Exchange, as the table's INTERFACES say), the state machine, range/NaN checks of every set
 * value, integer time counting, FMU-state snapshots and logging through the FMI logger.
 */
#ifndef CABIN_COSIM_MODEL_API_H
#define CABIN_COSIM_MODEL_API_H

#include <stddef.h>
#include "model_vars.h"

typedef struct ModelContext {
    ModelVars v;                /* every variable of the table, by name (generated struct) */
    void *state;                /* model-private, zeroed, model_state_size() bytes, plain data only:
                                 * saved and restored with the FMU state */
    void *data;                 /* model-owned (hook "instantiate"), kept across Reset and FMU states */
    const char *resource_dir;   /* the FMU's resources folder with a trailing '/', or NULL */
    double start_time;          /* t0 from SetupExperiment / EnterInitializationMode */
    double time;                /* current time: t0 + n * internal step (integer counting) */
    unsigned long long n_steps; /* model_step calls since t0 */
    void *glue;                 /* opaque, owned by the glue */
} ModelContext;

/* Model Exchange: what an event update reports (zeroed by the glue before the call). */
typedef struct {
    int values_of_continuous_states_changed;
    int next_event_time_defined;
    double next_event_time;
    int terminate_simulation;
    int discrete_states_need_update; /* ask for another update at the same instant */
} ModelEventInfo;

#if defined(__GNUC__)
#define MODEL_PRINTF_LIKE __attribute__((format(printf, 2, 3)))
#else
#define MODEL_PRINTF_LIKE
#endif

/* Logging helpers (implemented by the glue). Errors are always forwarded to the FMI logger;
 * info messages only when logging is on. Name the offending variable in error messages. */
void model_log_error(ModelContext *ctx, const char *fmt, ...) MODEL_PRINTF_LIKE;
void model_log_info(ModelContext *ctx, const char *fmt, ...) MODEL_PRINTF_LIKE;

/* ---- implemented by every model ---------------------------------------------------------- */

/* Size in bytes of the model-private state (a plain struct without pointers, so the glue can
 * copy and serialize it for Get/SetFMUState). */
size_t model_state_size(void);

/* Check parameters. Return 0 if valid; otherwise log (naming the variable) and return nonzero.
 * Called before every initialization and after a tunable parameter changes. */
int model_validate_parameters(ModelContext *ctx);

/* Compute the initial state from parameters and current inputs (may be called several times
 * during initialization mode). Return 0 on success. */
int model_initialize(ModelContext *ctx);

/* Compute all outputs (and, for Model Exchange, the derivative and event-indicator variables)
 * from the current state, inputs and ctx->time. */
void model_outputs(ModelContext *ctx);

#if MODEL_HAS_CS
/* ---- co-simulation models ---------------------------------------------------------------- */

/* Check inputs beyond what the table's min/max and the NaN check already cover. Called before
 * every step. Return 0 if valid. */
int model_validate_inputs(ModelContext *ctx);

/* Advance the model by one substep h from ctx->time: the internal step (INTERNAL_STEP), a last
 * shorter substep when the communication step is not a multiple of it (COMMUNICATION_STEP "any"),
 * or the communication step (no INTERNAL_STEP). Return 0 on success; log and return nonzero on
 * failure (e.g. non-finite state). */
int model_step(ModelContext *ctx, double h);

/* Pointer to the continuous state vector inside ctx->state and its length (used by the glue
 * to publish the state layout in serialized FMU states; return NULL and 0 if none). */
double *model_continuous_states(ModelContext *ctx, size_t *nx);
#endif

#if MODEL_HAS_ME
/* ---- Model Exchange models: states and derivatives are table variables (derivative=) ----- */

/* The discrete update in event mode (after initialization, at time, state and step events and
 * input events): change discrete variables (and, reporting it, continuous states). Return 0. */
int model_event_update(ModelContext *ctx, ModelEventInfo *info);
#endif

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

#if MODEL_HAS_INSTANTIATE
/* Called at instantiation (ctx->resource_dir set) and again after every Reset (start values
 * restored): load data into ctx->data once, apply per-archive start values. Return 0 on success. */
int model_instantiate(ModelContext *ctx);
/* Release ctx->data. */
void model_free(ModelContext *ctx);
#endif

#if MODEL_HAS_DYNAMIC_OUTPUTS
/* Real outputs whose number is known only at instantiation (e.g. a table's columns): value
 * references MODEL_N_VARIABLES + 1 ... + count, values written by model_outputs. */
size_t model_dynamic_count(const ModelContext *ctx);
double *model_dynamic_values(ModelContext *ctx);
#endif

#if MODEL_HAS_COMPLETED_STEP
/* Model Exchange: after every completed integrator step; return nonzero to ask for event mode. */
int model_completed_step(ModelContext *ctx);
#endif

#endif /* CABIN_COSIM_MODEL_API_H */
