/* The floor for benchmarks/me_kernel.py: a plain C RK4 loop on an FMI 2 Model Exchange FMU.
 *
 * Loads the FMU's binary, instantiates it, initializes it (event iteration, continuous-time mode),
 * then integrates N_STEPS communication steps of H seconds with SUBSTEPS classical RK4 substeps
 * each: per substep four derivative evaluations (fmi2SetTime, fmi2SetContinuousStates,
 * fmi2GetDerivatives) and the RK4 combination, nothing else (no inputs, outputs or events). Prints
 * the wall time per communication step in microseconds, the best of REPEAT runs, and the final
 * first state (a check that it integrated).
 *
 * usage: me_rk4_loop BINARY.so GUID N_STATES N_STEPS H SUBSTEPS REPEAT
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)category;
    if (status >= fmi2Warning) fprintf(stderr, "FMU: %s\n", message);
}

#define LOAD(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing " #name "\n"); return 2; }

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2EventInfo ei;
    long n_steps, substeps, repeat, n, s, r, i;
    size_t nx;
    double h, best = 1e300, *x, *xs, *k1, *k2, *k3, *k4, first = 0.0;
    if (argc < 8) { fprintf(stderr, "usage: see source\n"); return 2; }
    nx = (size_t)atol(argv[3]);
    n_steps = atol(argv[4]);
    h = atof(argv[5]);
    substeps = atol(argv[6]);
    repeat = atol(argv[7]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    {
        LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
        LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
        LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
        LOAD(fmi2NewDiscreteStatesTYPE *, fmi2NewDiscreteStates)
        LOAD(fmi2EnterContinuousTimeModeTYPE *, fmi2EnterContinuousTimeMode)
        LOAD(fmi2GetContinuousStatesTYPE *, fmi2GetContinuousStates)
        LOAD(fmi2SetContinuousStatesTYPE *, fmi2SetContinuousStates)
        LOAD(fmi2GetDerivativesTYPE *, fmi2GetDerivatives)
        LOAD(fmi2SetTimeTYPE *, fmi2SetTime)
        LOAD(fmi2TerminateTYPE *, fmi2Terminate)
        LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
        for (r = 0; r < repeat; r++) {
            double t0, t = 0.0, dt = h / (double)substeps;
            int st = 0;
            c = fmi2Instantiate("rk4", fmi2ModelExchange, argv[2], "", &cb, fmi2False, fmi2False);
            if (!c) { fprintf(stderr, "instantiate failed\n"); return 1; }
            if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
                fmi2EnterInitializationMode(c) > fmi2Warning || fmi2ExitInitializationMode(c) > fmi2Warning) return 1;
            do {
                if (fmi2NewDiscreteStates(c, &ei) > fmi2Warning) return 1;
            } while (ei.newDiscreteStatesNeeded);
            if (fmi2EnterContinuousTimeMode(c) > fmi2Warning) return 1;
            x = calloc(nx, sizeof *x); xs = calloc(nx, sizeof *xs);
            k1 = calloc(nx, sizeof *k1); k2 = calloc(nx, sizeof *k2); k3 = calloc(nx, sizeof *k3); k4 = calloc(nx, sizeof *k4);
            if (fmi2GetContinuousStates(c, x, nx) > fmi2Warning) return 1;
            t0 = now();
            for (n = 0; n < n_steps; n++) {
                for (s = 0; s < substeps; s++) {
                    double half = 0.5 * dt;
                    st |= fmi2SetTime(c, t); st |= fmi2SetContinuousStates(c, x, nx); st |= fmi2GetDerivatives(c, k1, nx);
                    for (i = 0; i < (long)nx; i++) xs[i] = x[i] + half * k1[i];
                    st |= fmi2SetTime(c, t + half); st |= fmi2SetContinuousStates(c, xs, nx);
                    st |= fmi2GetDerivatives(c, k2, nx);
                    for (i = 0; i < (long)nx; i++) xs[i] = x[i] + half * k2[i];
                    st |= fmi2SetTime(c, t + half); st |= fmi2SetContinuousStates(c, xs, nx);
                    st |= fmi2GetDerivatives(c, k3, nx);
                    for (i = 0; i < (long)nx; i++) xs[i] = x[i] + dt * k3[i];
                    st |= fmi2SetTime(c, t + dt); st |= fmi2SetContinuousStates(c, xs, nx);
                    st |= fmi2GetDerivatives(c, k4, nx);
                    for (i = 0; i < (long)nx; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                    t = h * (double)n + dt * (double)(s + 1);
                }
            }
            t0 = now() - t0;
            if (st > fmi2Warning) { fprintf(stderr, "an FMI call failed\n"); return 1; }
            if (t0 < best) best = t0;
            first = x[0];
            fmi2Terminate(c);
            fmi2FreeInstance(c);
            free(x); free(xs); free(k1); free(k2); free(k3); free(k4);
        }
    }
    printf("%.6f us/step %zu states x[0] %.17g\n", 1e6 * best / (double)n_steps, nx, first);
    return 0;
}
