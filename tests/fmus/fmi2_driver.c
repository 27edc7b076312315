/* Minimal FMI 2 co-simulation driver for memory checks (valgrind): loads a binary, runs a
 * simulation with one sinusoidal input, reads every Real variable each step, exercises FMU-state
 * snapshots, the error paths (NaN input, non-contiguous step) and a step that is not a multiple of the
 * internal step, then frees everything.
 *
 * usage: fmi2_driver BINARY.so GUID FIRST_VR:N_READ N_STEPS DT SINE_VR AMPLITUDE [VR=VALUE ...]
 * (reads the N_READ Real variables FIRST_VR, FIRST_VR+1, ... after every step)
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)category;
    if (status >= fmi2Discard) fprintf(stderr, "[expected-or-not error] %s\n", message);
}

#define LOAD(T, name) T name = (T)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing " #name "\n"); return 2; }

int main(int argc, char **argv) {
    void *lib;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    unsigned nvars, first = 0, i, k, nsteps;
    double dt, amp, t = 0.0, *vals, nan_value = NAN;
    fmi2ValueReference sine_vr, *all;
    fmi2FMUstate st = NULL, st2 = NULL;
    size_t size;
    fmi2Byte *buf;
    if (argc < 8) { fprintf(stderr, "usage: see source\n"); return 2; }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    {
        LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
        LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
        LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
        LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
        LOAD(fmi2SetRealTYPE *, fmi2SetReal)
        LOAD(fmi2GetRealTYPE *, fmi2GetReal)
        LOAD(fmi2DoStepTYPE *, fmi2DoStep)
        LOAD(fmi2TerminateTYPE *, fmi2Terminate)
        LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
        LOAD(fmi2GetFMUstateTYPE *, fmi2GetFMUstate)
        LOAD(fmi2SetFMUstateTYPE *, fmi2SetFMUstate)
        LOAD(fmi2FreeFMUstateTYPE *, fmi2FreeFMUstate)
        LOAD(fmi2SerializedFMUstateSizeTYPE *, fmi2SerializedFMUstateSize)
        LOAD(fmi2SerializeFMUstateTYPE *, fmi2SerializeFMUstate)
        LOAD(fmi2DeSerializeFMUstateTYPE *, fmi2DeSerializeFMUstate)
        if (sscanf(argv[3], "%u:%u", &first, &nvars) != 2 || nvars == 0) return 2;
        nsteps = (unsigned)atoi(argv[4]);
        dt = atof(argv[5]);
        sine_vr = (fmi2ValueReference)atoi(argv[6]);
        amp = atof(argv[7]);
        c = fmi2Instantiate("valgrind", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
        if (!c) return 3;
        if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK) return 4;
        for (i = 8; i < (unsigned)argc; i++) {
            fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[i]);
            const char *eq = strchr(argv[i], '=');
            double v = eq ? atof(eq + 1) : 0.0;
            if (fmi2SetReal(c, &vr, 1, &v) != fmi2OK) return 5;
        }
        if (fmi2EnterInitializationMode(c) != fmi2OK) return 6;
        if (fmi2ExitInitializationMode(c) != fmi2OK) return 7;
        all = (fmi2ValueReference *)malloc(nvars * sizeof *all);
        vals = (double *)malloc(nvars * sizeof *vals);
        for (i = 0; i < nvars; i++) all[i] = first + i;
        for (k = 0; k < nsteps; k++) {
            double u = amp * sin(2.0 * 3.141592653589793 * 3.0 * t);
            if (fmi2SetReal(c, &sine_vr, 1, &u) != fmi2OK) return 8;
            if (fmi2DoStep(c, t, dt, fmi2True) != fmi2OK) return 9;
            t = (k + 1) * dt;
            if (fmi2GetReal(c, all, nvars, vals) != fmi2OK) return 10;
            if (k == nsteps / 2) {
                if (fmi2GetFMUstate(c, &st) != fmi2OK) return 11;
                if (fmi2SerializedFMUstateSize(c, st, &size) != fmi2OK) return 12;
                buf = (fmi2Byte *)malloc(size);
                if (fmi2SerializeFMUstate(c, st, buf, size) != fmi2OK) return 13;
                if (fmi2DeSerializeFMUstate(c, buf, size, &st2) != fmi2OK) return 14;
                if (fmi2SetFMUstate(c, st2) != fmi2OK) return 15;
                free(buf);
                fmi2FreeFMUstate(c, &st);
                fmi2FreeFMUstate(c, &st2);
            }
        }
        /* error paths must report, not crash */
        if (fmi2SetReal(c, &sine_vr, 1, &nan_value) != fmi2Error) return 16;
        if (fmi2DoStep(c, t + 1.0, dt, fmi2True) != fmi2Discard) return 17; /* not contiguous: refused */
        if (fmi2DoStep(c, t, dt * 0.37, fmi2True) != fmi2OK) return 18;     /* not a multiple: taken */
        t += dt * 0.37;
        printf("final time %.6f last value %.17g\n", t, vals[nvars - 1]);
        fmi2Terminate(c);
        fmi2FreeInstance(c);
        free(all);
        free(vals);
    }
    dlclose(lib);
    return 0;
}
