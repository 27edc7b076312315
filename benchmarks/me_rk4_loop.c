/* The floor for benchmarks/me_kernel.py: a plain C RK4 loop on an FMI 2 or FMI 3 Model Exchange FMU.
 *
 * Loads the FMU's binary, instantiates it, initializes it (event iteration, continuous-time mode),
 * then integrates N_STEPS communication steps of H seconds with SUBSTEPS classical RK4 substeps
 * each: per substep four derivative evaluations (SetTime, SetContinuousStates, GetDerivatives /
 * GetContinuousStateDerivatives) and the RK4 update, nothing else (no inputs, outputs or events).
 * Prints the wall time per communication step in microseconds, the best of REPEAT runs, and the
 * final first state (a check that it integrated).
 *
 * usage: me_rk4_loop FMI_VERSION BINARY.so TOKEN N_STATES N_STEPS H SUBSTEPS REPEAT
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"
#include "fmi3Functions.h"

typedef int (*set_time_t)(void *, double);
typedef int (*set_x_t)(void *, const double *, size_t);
typedef int (*get_x_t)(void *, double *, size_t);

static void *lib;

static void *load(const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "missing %s\n", name);
        exit(2);
    }
    return f;
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...) {
    (void)env; (void)name; (void)category;
    if (status >= fmi2Warning) fprintf(stderr, "FMU: %s\n", message);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    if (status >= fmi3Warning) fprintf(stderr, "FMU: %s\n", message);
}

static fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

/* instantiated, initialized and in continuous-time mode, or NULL */
static void *start(int fmi, const char *token) {
    if (fmi == 2) {
        fmi2EventInfo ei;
        fmi2Component c = ((fmi2InstantiateTYPE *)load("fmi2Instantiate"))("rk4", fmi2ModelExchange, token, "",
                                                                          &callbacks2, fmi2False, fmi2False);
        if (!c || ((fmi2SetupExperimentTYPE *)load("fmi2SetupExperiment"))(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > 1 ||
            ((fmi2EnterInitializationModeTYPE *)load("fmi2EnterInitializationMode"))(c) > 1 ||
            ((fmi2ExitInitializationModeTYPE *)load("fmi2ExitInitializationMode"))(c) > 1) return NULL;
        do {
            if (((fmi2NewDiscreteStatesTYPE *)load("fmi2NewDiscreteStates"))(c, &ei) > 1) return NULL;
        } while (ei.newDiscreteStatesNeeded);
        return ((fmi2EnterContinuousTimeModeTYPE *)load("fmi2EnterContinuousTimeMode"))(c) > 1 ? NULL : c;
    } else {
        fmi3Boolean need = fmi3True, term, nominals, values, defined;
        fmi3Float64 next;
        fmi3Instance c = ((fmi3InstantiateModelExchangeTYPE *)load("fmi3InstantiateModelExchange"))(
            "rk4", token, NULL, fmi3False, fmi3False, NULL, logger3);
        if (!c || ((fmi3EnterInitializationModeTYPE *)load("fmi3EnterInitializationMode"))(c, fmi3False, 0.0, 0.0,
                                                                                             fmi3False, 0.0) > 1 ||
            ((fmi3ExitInitializationModeTYPE *)load("fmi3ExitInitializationMode"))(c) > 1) return NULL;
        while (need) {
            if (((fmi3UpdateDiscreteStatesTYPE *)load("fmi3UpdateDiscreteStates"))(c, &need, &term, &nominals, &values,
                                                                                  &defined, &next) > 1) return NULL;
        }
        return ((fmi3EnterContinuousTimeModeTYPE *)load("fmi3EnterContinuousTimeMode"))(c) > 1 ? NULL : c;
    }
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
    int fmi;
    long n_steps, substeps, repeat, n, s, r, i;
    size_t nx;
    double h, best = 1e300, first = 0.0;
    set_time_t set_time;
    set_x_t set_x;
    get_x_t get_x, get_dx;
    if (argc < 9) { fprintf(stderr, "usage: see source\n"); return 2; }
    fmi = atoi(argv[1]);
    nx = (size_t)atol(argv[4]);
    n_steps = atol(argv[5]);
    h = atof(argv[6]);
    substeps = atol(argv[7]);
    repeat = atol(argv[8]);
    lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    set_time = (set_time_t)load(fmi == 2 ? "fmi2SetTime" : "fmi3SetTime");
    set_x = (set_x_t)load(fmi == 2 ? "fmi2SetContinuousStates" : "fmi3SetContinuousStates");
    get_x = (get_x_t)load(fmi == 2 ? "fmi2GetContinuousStates" : "fmi3GetContinuousStates");
    get_dx = (get_x_t)load(fmi == 2 ? "fmi2GetDerivatives" : "fmi3GetContinuousStateDerivatives");
    for (r = 0; r < repeat; r++) {
        double t0, t = 0.0, dt = h / (double)substeps;
        double *x = calloc(nx, sizeof *x), *xs = calloc(nx, sizeof *xs), *k1 = calloc(nx, sizeof *k1),
               *k2 = calloc(nx, sizeof *k2), *k3 = calloc(nx, sizeof *k3), *k4 = calloc(nx, sizeof *k4);
        int st = 0;
        void *c = start(fmi, argv[3]);
        if (!c || get_x(c, x, nx) > 1) { fprintf(stderr, "initialization failed\n"); return 1; }
        t0 = now();
        for (n = 0; n < n_steps; n++) {
            for (s = 0; s < substeps; s++) {
                double half = 0.5 * dt;
                st |= set_time(c, t); st |= set_x(c, x, nx); st |= get_dx(c, k1, nx);
                for (i = 0; i < (long)nx; i++) xs[i] = x[i] + half * k1[i];
                st |= set_time(c, t + half); st |= set_x(c, xs, nx); st |= get_dx(c, k2, nx);
                for (i = 0; i < (long)nx; i++) xs[i] = x[i] + half * k2[i];
                st |= set_time(c, t + half); st |= set_x(c, xs, nx); st |= get_dx(c, k3, nx);
                for (i = 0; i < (long)nx; i++) xs[i] = x[i] + dt * k3[i];
                st |= set_time(c, t + dt); st |= set_x(c, xs, nx); st |= get_dx(c, k4, nx);
                for (i = 0; i < (long)nx; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                t = h * (double)n + dt * (double)(s + 1);
            }
        }
        t0 = now() - t0;
        if (st > 1) { fprintf(stderr, "an FMI call failed\n"); return 1; }
        if (t0 < best) best = t0;
        first = x[0];
        if (fmi == 2) {
            ((fmi2TerminateTYPE *)load("fmi2Terminate"))(c);
            ((fmi2FreeInstanceTYPE *)load("fmi2FreeInstance"))(c);
        } else {
            ((fmi3TerminateTYPE *)load("fmi3Terminate"))(c);
            ((fmi3FreeInstanceTYPE *)load("fmi3FreeInstance"))(c);
        }
        free(x); free(xs); free(k1); free(k2); free(k3); free(k4);
    }
    printf("%.6f us/step %zu states x[0] %.17g\n", 1e6 * best / (double)n_steps, nx, first);
    return 0;
}
