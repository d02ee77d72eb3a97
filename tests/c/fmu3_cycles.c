/* The FMI 3.0 binaries' leak and memory-error driver (under valgrind or AddressSanitizer), the
 * counterpart of fmu_cycles.c: instantiate / run / FMU-state / reset / failing-run / free
 * cycles with two instances alive at once, and the refusals of a wrong token and of event
 * mode.  Exits non-zero on any unexpected status.
 * Usage: fmu3_cycles BINARY.so TOKEN PLANT|SCTM INPUT_VR CYCLES [RESOURCES [BAD_RESOURCES]]
 * (RESOURCES: the resourcePath to pass, "" by default; BAD_RESOURCES: one whose
 * start_values.txt instantiation must refuse). */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env; (void)status; (void)category; (void)message;
}

#define LOAD(sym) sym##TYPE *sym = (sym##TYPE *)dlsym(lib, #sym); if (!sym) { fprintf(stderr, "no %s\n", #sym); return 2; }
#define EXPECT(call, want) do { fmi3Status s_ = (call); if (s_ != (want)) { \
    fprintf(stderr, "line %d: %s returned %d, expected %d\n", __LINE__, #call, (int)s_, (int)(want)); return 1; } } while (0)

int main(int argc, char **argv) {
    if (argc < 6 || argc > 8) {
        fprintf(stderr, "usage: %s BINARY TOKEN PLANT|SCTM INPUT_VR CYCLES [RESOURCES [BAD_RESOURCES]]\n", argv[0]);
        return 2;
    }
    const char *resources = argc > 6 ? argv[6] : "";
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    const int sctm = strcmp(argv[3], "SCTM") == 0, cycles = atoi(argv[5]);
    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3FreeInstance) LOAD(fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationMode) LOAD(fmi3DoStep) LOAD(fmi3Reset) LOAD(fmi3SetInt32) LOAD(fmi3SetFloat64)
    LOAD(fmi3GetFMUState) LOAD(fmi3SetFMUState) LOAD(fmi3FreeFMUState) LOAD(fmi3SerializedFMUStateSize)
    LOAD(fmi3SerializeFMUState) LOAD(fmi3DeserializeFMUState) LOAD(fmi3Terminate)
    const fmi3ValueReference vr_in = (fmi3ValueReference)strtoul(argv[4], NULL, 10);
    fmi3Boolean event = fmi3False, stop = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
#define NEW_AT(name, logging, token, events, where) fmi3InstantiateCoSimulation(name, token, where, fmi3False, \
    logging, events, fmi3False, NULL, 0, NULL, log_message, NULL)
#define NEW(name, logging, token, events) NEW_AT(name, logging, token, events, resources)
    for (int c = 0; c < cycles; c++) {
        fmi3Instance a = NEW("a", fmi3False, argv[2], fmi3False), b = NEW("b", fmi3True, argv[2], fmi3False);
        if (!a || !b) { fprintf(stderr, "instantiate failed\n"); return 1; }
        if (NEW("bad", fmi3False, "{not-the-token}", fmi3False) || NEW("ev", fmi3False, argv[2], fmi3True)) return 1;
        if (argc > 7 && NEW_AT("badfile", fmi3False, argv[2], fmi3False, argv[7])) {
            fprintf(stderr, "a bad start_values.txt was accepted\n");
            return 1;
        }
        for (int pass = 0; pass < 2; pass++) {
            fmi3Instance x = pass ? b : a;
            EXPECT(fmi3EnterInitializationMode(x, fmi3False, 0.0, 0.0, fmi3False, 0.0), fmi3OK);
            EXPECT(fmi3ExitInitializationMode(x), fmi3OK);
            double t = 0.0;
            for (int k = 0; k < 40; k++) {
                if (sctm) { fmi3Int32 law = 1 + (k % 3); EXPECT(fmi3SetInt32(x, &vr_in, 1, &law, 1), fmi3OK); }
                else { fmi3Float64 f = (k % 2) ? 1.0 : -1.0; EXPECT(fmi3SetFloat64(x, &vr_in, 1, &f, 1), fmi3OK); }
                EXPECT(fmi3DoStep(x, t, 0.032, fmi3True, &event, &stop, &early, &last), fmi3OK);
                t += 0.032;
            }
            fmi3FMUState st = NULL, st2 = NULL;
            size_t n = 0;
            EXPECT(fmi3GetFMUState(x, &st), fmi3OK);
            EXPECT(fmi3SerializedFMUStateSize(x, st, &n), fmi3OK);
            fmi3Byte *buf = (fmi3Byte *)malloc(n);
            EXPECT(fmi3SerializeFMUState(x, st, buf, n), fmi3OK);
            EXPECT(fmi3DeserializeFMUState(x, buf, n, &st2), fmi3OK);
            EXPECT(fmi3DeserializeFMUState(x, buf, n / 2, &st2), fmi3Error);   /* truncated */
            free(buf);
            EXPECT(fmi3Reset(x), fmi3OK);
            EXPECT(fmi3SetFMUState(x, st2), fmi3OK);
            EXPECT(fmi3FreeFMUState(x, &st), fmi3OK);
            EXPECT(fmi3FreeFMUState(x, &st2), fmi3OK);
            EXPECT(fmi3DoStep(x, t, -1.0, fmi3True, &event, &stop, &early, &last), fmi3Error);   /* error state */
            EXPECT(fmi3Reset(x), fmi3OK);
            EXPECT(fmi3Terminate(x), fmi3Error);                               /* not allowed after reset */
            EXPECT(fmi3Reset(x), fmi3OK);
        }
        fmi3FreeInstance(a);
        fmi3FreeInstance(b);
    }
    dlclose(lib);
    return 0;
}
