/* Leak and memory-error driver for the FMUs (run under valgrind or with
 * AddressSanitizer): loads an FMU binary with dlopen and goes through many
 * instantiate / run / FMU-state / reset / failing-run / free cycles, with
 * several instances alive at once.  Exits non-zero on any unexpected status.
 * Usage: fmu_cycles BINARY.so GUID PLANT|SCTM INPUT_VR CYCLES [RESOURCES [BAD_RESOURCES]]
 * (INPUT_VR: the value reference of `controller` or `fx`, from the
 * modelDescription.xml; RESOURCES: the fmuResourceLocation to pass, "" by default;
 * BAD_RESOURCES: one whose start_values.txt instantiation must refuse). */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;
}

#define LOAD(sym) sym##TYPE *sym = (sym##TYPE *)dlsym(lib, #sym); if (!sym) { fprintf(stderr, "no %s\n", #sym); return 2; }
#define EXPECT(call, want) do { fmi2Status s_ = (call); if (s_ != (want)) { \
    fprintf(stderr, "line %d: %s returned %d, expected %d\n", __LINE__, #call, (int)s_, (int)(want)); return 1; } } while (0)

int main(int argc, char **argv) {
    if (argc < 6 || argc > 8) {
        fprintf(stderr, "usage: %s BINARY GUID PLANT|SCTM INPUT_VR CYCLES [RESOURCES [BAD_RESOURCES]]\n", argv[0]);
        return 2;
    }
    const char *resources = argc > 6 ? argv[6] : "";
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    const int sctm = strcmp(argv[3], "SCTM") == 0, cycles = atoi(argv[5]);
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2Reset) LOAD(fmi2SetInteger) LOAD(fmi2SetReal)
    LOAD(fmi2GetReal) LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate)
    LOAD(fmi2SerializedFMUstateSize) LOAD(fmi2SerializeFMUstate) LOAD(fmi2DeSerializeFMUstate) LOAD(fmi2Terminate)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    const fmi2ValueReference vr_in = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    for (int c = 0; c < cycles; c++) {
        fmi2Component a = fmi2Instantiate("a", fmi2CoSimulation, argv[2], resources, &cb, fmi2False, fmi2False);
        fmi2Component b = fmi2Instantiate("b", fmi2CoSimulation, argv[2], resources, &cb, fmi2False, fmi2True);
        if (!a || !b) { fprintf(stderr, "instantiate failed\n"); return 1; }
        if (fmi2Instantiate("bad", fmi2CoSimulation, "{not-the-guid}", "", &cb, fmi2False, fmi2False)) return 1;
        if (argc > 7 && fmi2Instantiate("badfile", fmi2CoSimulation, argv[2], argv[7], &cb, fmi2False, fmi2False)) {
            fprintf(stderr, "a bad start_values.txt was accepted\n");
            return 1;
        }
        for (int pass = 0; pass < 2; pass++) {
            fmi2Component x = pass ? b : a;
            EXPECT(fmi2SetupExperiment(x, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK);
            EXPECT(fmi2EnterInitializationMode(x), fmi2OK);
            EXPECT(fmi2ExitInitializationMode(x), fmi2OK);
            double t = 0.0;
            for (int k = 0; k < 40; k++) {
                if (sctm) { fmi2Integer law = 1 + (k % 3); EXPECT(fmi2SetInteger(x, &vr_in, 1, &law), fmi2OK); }
                else { fmi2Real f = (k % 2) ? 1.0 : -1.0; EXPECT(fmi2SetReal(x, &vr_in, 1, &f), fmi2OK); }
                EXPECT(fmi2DoStep(x, t, 0.032, fmi2True), fmi2OK);
                t += 0.032;
            }
            fmi2FMUstate st = NULL, st2 = NULL;
            size_t n = 0;
            EXPECT(fmi2GetFMUstate(x, &st), fmi2OK);
            EXPECT(fmi2SerializedFMUstateSize(x, st, &n), fmi2OK);
            fmi2Byte *buf = (fmi2Byte *)malloc(n);
            EXPECT(fmi2SerializeFMUstate(x, st, buf, n), fmi2OK);
            EXPECT(fmi2DeSerializeFMUstate(x, buf, n, &st2), fmi2OK);
            EXPECT(fmi2DeSerializeFMUstate(x, buf, n / 2, &st2), fmi2Error);   /* truncated */
            free(buf);
            EXPECT(fmi2Reset(x), fmi2OK);
            EXPECT(fmi2SetFMUstate(x, st2), fmi2OK);
            EXPECT(fmi2FreeFMUstate(x, &st), fmi2OK);
            EXPECT(fmi2FreeFMUstate(x, &st2), fmi2OK);
            EXPECT(fmi2DoStep(x, t, -1.0, fmi2True), fmi2Error);               /* refused: error state */
            EXPECT(fmi2Reset(x), fmi2OK);
            EXPECT(fmi2Terminate(x), fmi2Error);                               /* not allowed after reset */
            EXPECT(fmi2Reset(x), fmi2OK);
        }
        fmi2FreeInstance(a);
        fmi2FreeInstance(b);
    }
    dlclose(lib);
    return 0;
}
