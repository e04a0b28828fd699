/* Stand-alone driver of our plant FMUs (arm6, arm26, ...) for valgrind memcheck (python -m plant_fmu.memcheck).
 *
 * usage: fmu_driver <path/to/binary.so> [steps] [cycles]
 * Loads the library with dlopen, then
 *   1. steps one instance `steps` times (default 1000) by 10 ms with changing inputs, reading every
 *      output, capturing, serialising and restoring FMU states, changing a tunable mass, and
 *      checking that bad values are refused;
 *   2. runs `cycles` (default 2000) instantiate / initialise / step / free cycles.
 * Exits 0 on success, 1 with a message on the first unexpected status.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "arm6_variables.h"

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2TerminateTYPE *terminate;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *serialized_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
} Api;

static int quiet_errors = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    va_list args;
    (void)env;
    (void)category;
    if (quiet_errors && status == fmi2Error) return;
    va_start(args, message);
    fprintf(stderr, "[%s:%d] ", name, (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static void fail(const char *what) {
    fprintf(stderr, "fmu_driver: %s\n", what);
    exit(1);
}

static void *symbol(void *library, const char *name) {
    void *p = dlsym(library, name);
    if (!p) {
        fprintf(stderr, "fmu_driver: %s not exported\n", name);
        exit(1);
    }
    return p;
}

/* ISO C has no cast from object to function pointer; POSIX guarantees this copy works. */
#define LOAD(field, name)                                   \
    do {                                                    \
        void *address = symbol(library, name);              \
        memcpy(&api->field, &address, sizeof(api->field));  \
    } while (0)

static void load(void *library, Api *api) {
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(free_instance, "fmi2FreeInstance");
    LOAD(setup_experiment, "fmi2SetupExperiment");
    LOAD(enter_initialization, "fmi2EnterInitializationMode");
    LOAD(exit_initialization, "fmi2ExitInitializationMode");
    LOAD(terminate, "fmi2Terminate");
    LOAD(get_real, "fmi2GetReal");
    LOAD(set_real, "fmi2SetReal");
    LOAD(do_step, "fmi2DoStep");
    LOAD(get_state, "fmi2GetFMUstate");
    LOAD(set_state, "fmi2SetFMUstate");
    LOAD(free_state, "fmi2FreeFMUstate");
    LOAD(serialized_size, "fmi2SerializedFMUstateSize");
    LOAD(serialize, "fmi2SerializeFMUstate");
    LOAD(deserialize, "fmi2DeSerializeFMUstate");
}

static void expect(fmi2Status status, fmi2Status wanted, const char *what) {
    if (status != wanted) {
        fprintf(stderr, "fmu_driver: %s returned %d, expected %d\n", what, (int)status, (int)wanted);
        exit(1);
    }
}

static fmi2Component start(const Api *api, const fmi2CallbackFunctions *callbacks, const char *name) {
    fmi2Component c = api->instantiate(name, fmi2CoSimulation, ARM6_GUID, "", callbacks, fmi2False, fmi2False);
    if (!c) fail("fmi2Instantiate returned NULL");
    expect(api->setup_experiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK, "fmi2SetupExperiment");
    expect(api->enter_initialization(c), fmi2OK, "fmi2EnterInitializationMode");
    expect(api->exit_initialization(c), fmi2OK, "fmi2ExitInitializationMode");
    return c;
}

static void set_inputs(const Api *api, fmi2Component c, double t) {
    fmi2ValueReference vr[ARM6_N_MUSCLES];
    double alpha[ARM6_N_MUSCLES];
    int i;
    for (i = 0; i < ARM6_N_MUSCLES; ++i) {
        vr[i] = ARM6_VR_ALPHA(i);
        alpha[i] = 0.2 * (1.0 + sin(2.0 * 3.141592653589793 * (0.5 + 0.2 * i) * t + i));
    }
    expect(api->set_real(c, vr, ARM6_N_MUSCLES, alpha), fmi2OK, "fmi2SetReal(alpha)");
}

static void read_all(const Api *api, fmi2Component c, double *values) {
    fmi2ValueReference vr[ARM6_N_REAL];
    size_t i;
    for (i = 0; i < ARM6_N_REAL; ++i) vr[i] = (fmi2ValueReference)i;
    expect(api->get_real(c, vr, ARM6_N_REAL, values), fmi2OK, "fmi2GetReal(all)");
    for (i = 0; i < ARM6_N_REAL; ++i) {
        if (!isfinite(values[i])) fail("an output is not finite");
    }
}

static void long_run(const Api *api, const fmi2CallbackFunctions *callbacks, int steps) {
    double values[ARM6_N_REAL], replay[ARM6_N_REAL];
    const double dt = 0.01;
    fmi2Component c = start(api, callbacks, "long");
    fmi2Component other = start(api, callbacks, "other");
    fmi2FMUstate state = NULL, copy = NULL;
    fmi2Byte *buffer;
    size_t size = 0;
    double t = 0.0, t_saved = 0.0;
    int k;
    for (k = 0; k < steps; ++k) {
        set_inputs(api, c, t);
        expect(api->do_step(c, t, dt, fmi2True), fmi2OK, "fmi2DoStep");
        t += dt;
        read_all(api, c, values);
        if (k == steps / 2) {
            const fmi2ValueReference mass = ARM6_VR_M_FORE;
            const double heavier = 1.2;
            expect(api->set_real(c, &mass, 1, &heavier), fmi2OK, "fmi2SetReal(m_fore)");
        }
        if (k % 100 == 0) {
            expect(api->get_state(c, &state), fmi2OK, "fmi2GetFMUstate");
            t_saved = t;
        }
    }
    /* serialise the last captured state, load it into the other instance and replay one step in both */
    expect(api->serialized_size(c, state, &size), fmi2OK, "fmi2SerializedFMUstateSize");
    buffer = (fmi2Byte *)malloc(size);
    if (!buffer) fail("out of memory");
    expect(api->serialize(c, state, buffer, size), fmi2OK, "fmi2SerializeFMUstate");
    expect(api->deserialize(other, buffer, size, &copy), fmi2OK, "fmi2DeSerializeFMUstate");
    expect(api->set_state(other, copy), fmi2OK, "fmi2SetFMUstate(other)");
    expect(api->set_state(c, state), fmi2OK, "fmi2SetFMUstate");
    set_inputs(api, c, t_saved);
    set_inputs(api, other, t_saved);
    expect(api->do_step(c, t_saved, dt, fmi2True), fmi2OK, "fmi2DoStep after restore");
    expect(api->do_step(other, t_saved, dt, fmi2True), fmi2OK, "fmi2DoStep after deserialise");
    read_all(api, c, values);
    read_all(api, other, replay);
    if (memcmp(values, replay, sizeof(values)) != 0) fail("a deserialised state did not replay bit for bit");
    free(buffer);
    expect(api->free_state(c, &state), fmi2OK, "fmi2FreeFMUstate");
    expect(api->free_state(other, &copy), fmi2OK, "fmi2FreeFMUstate(other)");
    /* bad values are refused with fmi2Error, never a crash */
    {
        const fmi2ValueReference alpha0 = ARM6_VR_ALPHA(0), mass = ARM6_VR_M_UPPER;
        const double not_a_number = NAN, negative = -1.0;
        quiet_errors = 1;
        expect(api->set_real(c, &alpha0, 1, &not_a_number), fmi2Error, "fmi2SetReal(alpha_0 = NaN)");
        expect(api->set_real(c, &mass, 1, &negative), fmi2Error, "fmi2SetReal(m_upper = -1)");
        expect(api->do_step(c, t_saved + 1.0, dt, fmi2True), fmi2Error, "fmi2DoStep at a wrong time");
        quiet_errors = 0;
    }
    expect(api->terminate(c), fmi2OK, "fmi2Terminate");
    api->free_instance(c);
    api->free_instance(other);
}

static void cycles(const Api *api, const fmi2CallbackFunctions *callbacks, int n) {
    double values[ARM6_N_REAL];
    int k;
    for (k = 0; k < n; ++k) {
        fmi2Component c = start(api, callbacks, "cycle");
        if (k % 2 == 0) {
            set_inputs(api, c, 0.0);
            expect(api->do_step(c, 0.0, 0.01, fmi2True), fmi2OK, "fmi2DoStep(cycle)");
        }
        read_all(api, c, values);
        api->free_instance(c);
    }
}

int main(int argc, char **argv) {
    fmi2CallbackFunctions callbacks;
    Api api;
    void *library;
    int steps = argc > 2 ? atoi(argv[2]) : 1000;
    int n_cycles = argc > 3 ? atoi(argv[3]) : 2000;
    if (argc < 2) {
        fprintf(stderr, "usage: %s <arm6.so> [steps] [cycles]\n", argv[0]);
        return 2;
    }
    library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "fmu_driver: dlopen failed: %s\n", dlerror());
        return 1;
    }
    load(library, &api);
    memset(&callbacks, 0, sizeof(callbacks));
    callbacks.logger = logger;
    callbacks.allocateMemory = calloc;
    callbacks.freeMemory = free;
    long_run(&api, &callbacks, steps);
    cycles(&api, &callbacks, n_cycles);
    dlclose(library);
    printf("fmu_driver: %d steps and %d instantiate/free cycles completed\n", steps, n_cycles);
    return 0;
}
