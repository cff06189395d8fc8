/* Drives FMI 2.0 Co-Simulation binaries through a full simulation and a misuse sequence, to
 * run under valgrind (tests/test_reliability_valgrind.py).
 *
 * Usage: fmu_misuse_driver CONFIG, one FMU per line:
 *   <library.so> <guid> <step> <steps> <n_in> <vr:start>... <n_out> <vr>...
 * Each misuse call must return fmi2Error (or NULL for fmi2Instantiate) and never crash;
 * prints "BEGIN <library>" / "END <library> <unexpected>" and exits with the number of
 * unexpected results (valgrind's own errors make it exit with --error-exitcode).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env; (void)name; (void)status; (void)category; (void)message;  /* messages are expected */
}
static void* alloc(size_t n, size_t size) { return calloc(n, size); }

typedef struct {
    fmi2InstantiateTYPE* instantiate;
    fmi2FreeInstanceTYPE* free_instance;
    fmi2SetDebugLoggingTYPE* set_logging;
    fmi2SetupExperimentTYPE* setup;
    fmi2EnterInitializationModeTYPE* enter_init;
    fmi2ExitInitializationModeTYPE* exit_init;
    fmi2TerminateTYPE* terminate;
    fmi2ResetTYPE* reset;
    fmi2GetRealTYPE* get_real;
    fmi2SetRealTYPE* set_real;
    fmi2GetIntegerTYPE* get_integer;
    fmi2DoStepTYPE* do_step;
    fmi2GetFMUstateTYPE* get_state;
    fmi2SetFMUstateTYPE* set_state;
    fmi2FreeFMUstateTYPE* free_state;
    fmi2SerializedFMUstateSizeTYPE* serial_size;
    fmi2SerializeFMUstateTYPE* serialize;
    fmi2DeSerializeFMUstateTYPE* deserialize;
    fmi2GetRealStatusTYPE* real_status;
} Api;

static int unexpected = 0;

static void expect(int ok, const char* what) {
    if (!ok) { unexpected++; fprintf(stderr, "UNEXPECTED: %s\n", what); }
}
#define EXPECT_ERROR(call) expect((call) == fmi2Error, #call)
#define EXPECT_OK(call) expect((call) == fmi2OK, #call)

static void* sym(void* lib, const char* name) {
    void* f = dlsym(lib, name);
    if (!f) { fprintf(stderr, "missing symbol %s\n", name); exit(100); }
    return f;
}

static void run(const char* so, const char* guid, double h, int steps, int n_in,
                const fmi2ValueReference* in_vr, const double* in_start, int n_out,
                const fmi2ValueReference* out_vr) {
    fmi2CallbackFunctions cb = {logger, alloc, free, NULL, NULL};
    fmi2CallbackFunctions no_alloc = {logger, NULL, free, NULL, NULL};
    void* lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    Api f;
    fmi2Component c, c2;
    fmi2FMUstate state = NULL, copy = NULL;
    double* y = calloc((size_t)n_out + 1, sizeof(double));
    double u[64], bad[3] = {NAN, INFINITY, -INFINITY};
    size_t size = 0;
    fmi2Byte* bytes;
    fmi2ValueReference far_vr = 1000000u;
    const char* bad_category[1] = {NULL};
    if (!lib) { fprintf(stderr, "dlopen %s: %s\n", so, dlerror()); exit(101); }
    f.instantiate = sym(lib, "fmi2Instantiate");
    f.free_instance = sym(lib, "fmi2FreeInstance");
    f.set_logging = sym(lib, "fmi2SetDebugLogging");
    f.setup = sym(lib, "fmi2SetupExperiment");
    f.enter_init = sym(lib, "fmi2EnterInitializationMode");
    f.exit_init = sym(lib, "fmi2ExitInitializationMode");
    f.terminate = sym(lib, "fmi2Terminate");
    f.reset = sym(lib, "fmi2Reset");
    f.get_real = sym(lib, "fmi2GetReal");
    f.set_real = sym(lib, "fmi2SetReal");
    f.get_integer = sym(lib, "fmi2GetInteger");
    f.do_step = sym(lib, "fmi2DoStep");
    f.get_state = sym(lib, "fmi2GetFMUstate");
    f.set_state = sym(lib, "fmi2SetFMUstate");
    f.free_state = sym(lib, "fmi2FreeFMUstate");
    f.serial_size = sym(lib, "fmi2SerializedFMUstateSize");
    f.serialize = sym(lib, "fmi2SerializeFMUstate");
    f.deserialize = sym(lib, "fmi2DeSerializeFMUstate");
    f.real_status = sym(lib, "fmi2GetRealStatus");
    printf("BEGIN %s\n", so);
    fflush(stdout);

    /* ---- bad instantiation: NULL, never a crash */
    expect(f.instantiate("x", fmi2CoSimulation, "{not-the-guid}", "", &cb, 0, 1) == NULL, "wrong GUID");
    expect(f.instantiate("x", fmi2ModelExchange, guid, "", &cb, 0, 1) == NULL, "wrong kind");
    expect(f.instantiate(NULL, fmi2CoSimulation, guid, "", &cb, 0, 1) == NULL, "no name");
    expect(f.instantiate("x", fmi2CoSimulation, NULL, "", &cb, 0, 1) == NULL, "no GUID");
    expect(f.instantiate("x", fmi2CoSimulation, guid, "", NULL, 0, 1) == NULL, "no callbacks");
    expect(f.instantiate("x", fmi2CoSimulation, guid, "", &no_alloc, 0, 1) == NULL, "no allocator");

    /* ---- null and unknown instances */
    EXPECT_ERROR(f.do_step(NULL, 0.0, h, fmi2True));
    EXPECT_ERROR(f.get_real(NULL, out_vr, (size_t)n_out, y));
    EXPECT_ERROR(f.terminate(NULL));
    EXPECT_ERROR(f.setup(NULL, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    f.free_instance(NULL);
    EXPECT_ERROR(f.do_step((fmi2Component)&cb, 0.0, h, fmi2True));  /* not an instance */
    f.free_instance((fmi2Component)&cb);

    /* ---- a full simulation, with state save/restore/serialize on the way */
    c = f.instantiate("sim", fmi2CoSimulation, guid, "", &cb, 0, 1);
    expect(c != NULL, "instantiate");
    if (!c) return;
    /* wrong call order before initialization */
    EXPECT_ERROR(f.do_step(c, 0.0, h, fmi2True));
    EXPECT_ERROR(f.exit_init(c));
    EXPECT_ERROR(f.terminate(c));
    EXPECT_ERROR(f.get_real(c, out_vr, (size_t)n_out, y));
    /* null pointers and out-of-range value references */
    EXPECT_ERROR(f.set_logging(c, fmi2True, 1, bad_category));
    EXPECT_ERROR(f.set_real(c, NULL, 1, in_start));
    EXPECT_ERROR(f.set_real(c, &far_vr, 1, in_start));
    EXPECT_ERROR(f.setup(c, fmi2True, -1.0, 0.0, fmi2False, 0.0));
    EXPECT_ERROR(f.setup(c, fmi2False, 0.0, NAN, fmi2False, 0.0));
    EXPECT_OK(f.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    EXPECT_OK(f.enter_init(c));
    EXPECT_ERROR(f.enter_init(c));
    EXPECT_OK(f.exit_init(c));
    for (int i = 0; i < n_in; i++) u[i] = in_start[i];
    for (int k = 0; k < steps; k++) {
        if (n_in) EXPECT_OK(f.set_real(c, in_vr, (size_t)n_in, u));
        if (n_out) EXPECT_OK(f.get_real(c, out_vr, (size_t)n_out, y));
        if (k == steps / 2) {
            EXPECT_OK(f.get_state(c, &state));
            EXPECT_OK(f.serial_size(c, state, &size));
            bytes = malloc(size);
            EXPECT_OK(f.serialize(c, state, bytes, size));
            EXPECT_ERROR(f.serialize(c, state, bytes, size - 1));
            EXPECT_ERROR(f.deserialize(c, bytes, size - 1, &copy));
            EXPECT_OK(f.deserialize(c, bytes, size, &copy));
            free(bytes);
            EXPECT_OK(f.set_state(c, copy));
            EXPECT_OK(f.free_state(c, &copy));
            EXPECT_OK(f.free_state(c, &copy));  /* NULL after freeing: nothing to do */
        }
        EXPECT_OK(f.do_step(c, k * h, h, fmi2True));
    }
    /* misuse while running */
    EXPECT_ERROR(f.get_real(c, out_vr, (size_t)n_out, NULL));
    EXPECT_ERROR(f.get_real(c, &far_vr, 1, y));
    for (int j = 0; j < 3 && n_in; j++) {
        double v = bad[j];
        EXPECT_ERROR(f.set_real(c, in_vr, 1, &v));
    }
    EXPECT_ERROR(f.do_step(c, steps * h, NAN, fmi2True));
    EXPECT_ERROR(f.do_step(c, steps * h, -h, fmi2True));
    EXPECT_ERROR(f.do_step(c, steps * h + 1.0, h, fmi2True));  /* not the FMU's time */
    EXPECT_ERROR(f.get_integer(c, &far_vr, 1, (fmi2Integer*)u));
    EXPECT_ERROR(f.get_state(c, NULL));
    EXPECT_ERROR(f.set_state(c, NULL));
    EXPECT_ERROR(f.serial_size(c, state, NULL));
    EXPECT_ERROR(f.real_status(c, fmi2LastSuccessfulTime, NULL));
    EXPECT_OK(f.set_state(c, state));  /* back to the middle of the run */
    EXPECT_OK(f.free_state(c, &state));
    EXPECT_OK(f.terminate(c));
    EXPECT_ERROR(f.terminate(c));          /* repeated terminate */
    EXPECT_ERROR(f.do_step(c, 0.0, h, fmi2True));
    f.free_instance(c);
    f.free_instance(c);                    /* repeated free: ignored */
    EXPECT_ERROR(f.do_step(c, 0.0, h, fmi2True));  /* use after free */
    EXPECT_ERROR(f.terminate(c));

    /* ---- an instance freed without terminate, with a live state: no definite leak is ours
       to prevent there (the importer owns the state), so free it first */
    c2 = f.instantiate("again", fmi2CoSimulation, guid, "", &cb, 0, 0);
    expect(c2 != NULL, "instantiate again");
    if (c2) {
        EXPECT_OK(f.reset(c2));
        EXPECT_OK(f.get_state(c2, &state));
        EXPECT_OK(f.free_state(c2, &state));
        f.free_instance(c2);
    }
    free(y);
    dlclose(lib);
    printf("END %s %d\n", so, unexpected);
    fflush(stdout);
}

int main(int argc, char** argv) {
    FILE* config;
    char so[4096], guid[256];
    double h;
    int steps, n_in, n_out;
    if (argc != 2 || !(config = fopen(argv[1], "r"))) { fprintf(stderr, "usage: %s CONFIG\n", argv[0]); return 102; }
    while (fscanf(config, "%4095s %255s %lf %d %d", so, guid, &h, &steps, &n_in) == 5) {
        fmi2ValueReference in_vr[64], out_vr[64];
        double in_start[64];
        for (int i = 0; i < n_in; i++)
            if (fscanf(config, "%u:%lf", &in_vr[i], &in_start[i]) != 2) return 103;
        if (fscanf(config, "%d", &n_out) != 1) return 104;
        for (int i = 0; i < n_out; i++)
            if (fscanf(config, "%u", &out_vr[i]) != 1) return 105;
        run(so, guid, h, steps, n_in, in_vr, in_start, n_out, out_vr);
    }
    fclose(config);
    return unexpected;
}
