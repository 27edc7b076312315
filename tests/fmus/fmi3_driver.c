/* Minimal FMI 3 co-simulation driver for memory checks (valgrind); the FMI 3 twin of
 * fmi2_driver.c: simulate with one sinusoidal input, read Float64 outputs each step, exercise
 * FMU-state snapshots, error paths (NaN input, non-contiguous step), a step that is not a multiple of
 * the internal step, free everything.
 *
 * usage: fmi3_driver BINARY.so TOKEN FIRST_VR:N_READ N_STEPS DT SINE_VR AMPLITUDE [VR=VALUE ...]
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)category;
    if (status >= fmi3Discard) fprintf(stderr, "[expected-or-not error] %s\n", message);
}

#define LOAD(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing " #name "\n"); return 2; }

int main(int argc, char **argv) {
    void *lib;
    fmi3Instance c;
    unsigned nvars, first = 0, i, k, nsteps;
    double dt, amp, t = 0.0, *vals, nan_value = NAN;
    fmi3ValueReference sine_vr, *all;
    fmi3FMUState st = NULL, st2 = NULL;
    fmi3Boolean event = fmi3False, term = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    size_t size;
    fmi3Byte *buf;
    if (argc < 8) { fprintf(stderr, "usage: see source\n"); return 2; }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    {
        LOAD(fmi3InstantiateCoSimulationTYPE *, fmi3InstantiateCoSimulation)
        LOAD(fmi3EnterInitializationModeTYPE *, fmi3EnterInitializationMode)
        LOAD(fmi3ExitInitializationModeTYPE *, fmi3ExitInitializationMode)
        LOAD(fmi3SetFloat64TYPE *, fmi3SetFloat64)
        LOAD(fmi3GetFloat64TYPE *, fmi3GetFloat64)
        LOAD(fmi3DoStepTYPE *, fmi3DoStep)
        LOAD(fmi3TerminateTYPE *, fmi3Terminate)
        LOAD(fmi3FreeInstanceTYPE *, fmi3FreeInstance)
        LOAD(fmi3GetFMUStateTYPE *, fmi3GetFMUState)
        LOAD(fmi3SetFMUStateTYPE *, fmi3SetFMUState)
        LOAD(fmi3FreeFMUStateTYPE *, fmi3FreeFMUState)
        LOAD(fmi3SerializedFMUStateSizeTYPE *, fmi3SerializedFMUStateSize)
        LOAD(fmi3SerializeFMUStateTYPE *, fmi3SerializeFMUState)
        LOAD(fmi3DeserializeFMUStateTYPE *, fmi3DeserializeFMUState)
        if (sscanf(argv[3], "%u:%u", &first, &nvars) != 2 || nvars == 0) return 2;
        nsteps = (unsigned)atoi(argv[4]);
        dt = atof(argv[5]);
        sine_vr = (fmi3ValueReference)atoi(argv[6]);
        amp = atof(argv[7]);
        c = fmi3InstantiateCoSimulation("valgrind", argv[2], "", fmi3False, fmi3False, fmi3False, fmi3False,
                                        NULL, 0, NULL, logger, NULL);
        if (!c) return 3;
        for (i = 8; i < (unsigned)argc; i++) {
            fmi3ValueReference vr = (fmi3ValueReference)atoi(argv[i]);
            const char *eq = strchr(argv[i], '=');
            double v = eq ? atof(eq + 1) : 0.0;
            if (fmi3SetFloat64(c, &vr, 1, &v, 1) != fmi3OK) return 5;
        }
        if (fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK) return 6;
        if (fmi3ExitInitializationMode(c) != fmi3OK) return 7;
        all = (fmi3ValueReference *)malloc(nvars * sizeof *all);
        vals = (double *)malloc(nvars * sizeof *vals);
        for (i = 0; i < nvars; i++) all[i] = first + i;
        for (k = 0; k < nsteps; k++) {
            double u = amp * sin(2.0 * 3.141592653589793 * 3.0 * t);
            if (fmi3SetFloat64(c, &sine_vr, 1, &u, 1) != fmi3OK) return 8;
            if (fmi3DoStep(c, t, dt, fmi3True, &event, &term, &early, &last) != fmi3OK) return 9;
            t = (k + 1) * dt;
            if (fmi3GetFloat64(c, all, nvars, vals, nvars) != fmi3OK) return 10;
            if (k == nsteps / 2) {
                if (fmi3GetFMUState(c, &st) != fmi3OK) return 11;
                if (fmi3SerializedFMUStateSize(c, st, &size) != fmi3OK) return 12;
                buf = (fmi3Byte *)malloc(size);
                if (fmi3SerializeFMUState(c, st, buf, size) != fmi3OK) return 13;
                if (fmi3DeserializeFMUState(c, buf, size, &st2) != fmi3OK) return 14;
                if (fmi3SetFMUState(c, st2) != fmi3OK) return 15;
                free(buf);
                fmi3FreeFMUState(c, &st);
                fmi3FreeFMUState(c, &st2);
            }
        }
        if (fmi3SetFloat64(c, &sine_vr, 1, &nan_value, 1) != fmi3Error) return 16;
        if (fmi3DoStep(c, t + 1.0, dt, fmi3True, &event, &term, &early, &last) != fmi3Discard) return 17;
        if (fmi3DoStep(c, t, dt * 0.37, fmi3True, &event, &term, &early, &last) != fmi3OK) return 18;
        t += dt * 0.37;
        printf("final time %.6f last value %.17g\n", t, vals[nvars - 1]);
        fmi3Terminate(c);
        fmi3FreeInstance(c);
        free(all);
        free(vals);
    }
    dlclose(lib);
    return 0;
}
