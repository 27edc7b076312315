/* FMU log messages into cosim (compiled on first use by cosim/fmi.py).
 *
 * Every FMU instance gets its own LogEnv as FMI 2 componentEnvironment / FMI 3 instanceEnvironment,
 * so no global state is shared between instances or with other FMI importers in the process.
 * Each message is formatted once into env->last (kept for error reports); only messages whose
 * status is at least env->min_status are passed to Python. A chatty FMU's debug messages thus cost
 * one vsnprintf each, not a call into the interpreter.
 */
#include <stdarg.h>
#include <stdio.h>

typedef void (*cosim_sink)(void *env, int status, const char *category, const char *message);

typedef struct {
    cosim_sink sink;        /* the Python dispatcher (one for the whole process) */
    int min_status;         /* messages below this FMI status are counted, kept as last, not passed */
    int last_status;
    long long n_messages;   /* all messages the FMU sent */
    long long n_passed;     /* of those, passed to Python */
    char last[1024];        /* the last message, formatted */
} LogEnv;

static void deliver(LogEnv *e, int status, const char *category) {
    e->last_status = status;
    e->n_messages++;
    if (status >= e->min_status && e->sink) {
        e->n_passed++;
        e->sink(e, status, category ? category : "", e->last);
    }
}

/* fmi2CallbackLogger: printf-style, the arguments follow the message */
void cosim_fmi2_log(void *env, const char *instance, int status, const char *category, const char *message, ...) {
    LogEnv *e = (LogEnv *)env;
    va_list ap;
    (void)instance;
    if (!e) return;
    va_start(ap, message);
    vsnprintf(e->last, sizeof e->last, message ? message : "", ap);
    va_end(ap);
    deliver(e, status, category);
}

/* fmi3LogMessageCallback: the message is plain text */
void cosim_fmi3_log(void *env, int status, const char *category, const char *message) {
    LogEnv *e = (LogEnv *)env;
    if (!e) return;
    snprintf(e->last, sizeof e->last, "%s", message ? message : "");
    deliver(e, status, category);
}
