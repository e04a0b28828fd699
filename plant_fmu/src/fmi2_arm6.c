/* FMI 2.0 Co-Simulation layer of our plants (arm6, arm26, ...): a thin shell around model.c and dopri5.c.
 *
 * No global state: every instance owns its Arm6Model. Only the fmi2* functions are exported
 * (the build uses -fvisibility=hidden; fmi2Functions.h marks the API with default visibility).
 */
#include <math.h>
#ifdef COSIM_TEST_FAULT_AT
#include <signal.h>
#endif
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "dopri5.h"
#include "model.h"

typedef enum {
    PHASE_INSTANTIATED,
    PHASE_INITIALIZATION,
    PHASE_STEP,
    PHASE_TERMINATED,
    PHASE_ERROR
} Phase;

typedef struct {
    Arm6Model model;
    double backup_x[ARM6_N_STATES]; /* what dopri5_integrate changes, restored when a step fails */
    double backup_h_next;
    fmi2CallbackFunctions callbacks;
    char *instance_name;
    fmi2Boolean logging_on;
    Phase phase;
    int initial_state_stale; /* parameters changed since the initial state was computed */
} Instance;

typedef struct {
    uint32_t magic;
    Arm6Model model;
} StoredState;

#define STATE_MAGIC 0x36415231u /* "1RA6" */
#define SERIAL_MAGIC "ARM6STATE1"
#define SERIAL_MAGIC_LENGTH 10
#define MESSAGE_SIZE 512

/* --- logging --------------------------------------------------------------------------------- */

static void log_message(const Instance *inst, fmi2Status status, const char *category, const char *format, ...) {
    char message[MESSAGE_SIZE];
    char escaped[2 * MESSAGE_SIZE];
    size_t i, j;
    va_list args;
    if (!inst->callbacks.logger) return;
    if (status == fmi2OK && !inst->logging_on) return;
    va_start(args, format);
    vsnprintf(message, sizeof(message), format, args);
    va_end(args);
    /* the logger's message is itself a format string: escape '%' */
    for (i = 0, j = 0; message[i] != '\0' && j + 2 < sizeof(escaped); ++i) {
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->instance_name, status, category, escaped);
}

#define LOG_ERROR(inst, ...) log_message((inst), fmi2Error, "logStatusError", __VA_ARGS__)
#define LOG_DEBUG(inst, ...) log_message((inst), fmi2OK, "logAll", __VA_ARGS__)

static const char *phase_name(Phase p) {
    switch (p) {
    case PHASE_INSTANTIATED: return "instantiated";
    case PHASE_INITIALIZATION: return "initialization mode";
    case PHASE_STEP: return "step mode";
    case PHASE_TERMINATED: return "terminated";
    case PHASE_ERROR: return "error";
    }
    return "unknown";
}

/* Returns 1 if the instance is in one of the allowed phases, else logs and returns 0. */
static int allowed(Instance *inst, const char *function, int mask) {
    if (mask & (1 << inst->phase)) return 1;
    LOG_ERROR(inst, "%s is not allowed in %s", function, phase_name(inst->phase));
    return 0;
}

#define IN_INSTANTIATED (1 << PHASE_INSTANTIATED)
#define IN_INITIALIZATION (1 << PHASE_INITIALIZATION)
#define IN_STEP (1 << PHASE_STEP)
#define IN_TERMINATED (1 << PHASE_TERMINATED)
#define IN_ERROR (1 << PHASE_ERROR)
#define IN_ANY (IN_INSTANTIATED | IN_INITIALIZATION | IN_STEP | IN_TERMINATED | IN_ERROR)

/* Recomputes the initial state when parameters changed before the end of initialisation. */
static fmi2Status refresh_initial_state(Instance *inst) {
    char message[MESSAGE_SIZE];
    if (!inst->initial_state_stale) return fmi2OK;
    if (arm6_check_parameters(&inst->model, message, sizeof(message))) {
        LOG_ERROR(inst, "invalid parameters: %s", message);
        return fmi2Error;
    }
    arm6_initialize(&inst->model);
    inst->initial_state_stale = 0;
    return fmi2OK;
}

/* --- inquiry, logging, instantiation --------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *inst = (Instance *)c;
    (void)nCategories;
    (void)categories;
    if (!inst) return fmi2Error;
    inst->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *inst;
    Instance probe;
    size_t name_length;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    memset(&probe, 0, sizeof(probe));
    probe.callbacks = *functions;
    probe.instance_name = (char *)(instanceName ? instanceName : ARM6_MODEL_IDENTIFIER);
    if (!instanceName || instanceName[0] == '\0') {
        LOG_ERROR(&probe, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        LOG_ERROR(&probe, "fmi2Instantiate: " ARM6_MODEL_IDENTIFIER " supports Co-Simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, ARM6_GUID) != 0) {
        LOG_ERROR(&probe, "fmi2Instantiate: GUID %s does not match the binary's %s", fmuGUID ? fmuGUID : "(null)",
                  ARM6_GUID);
        return NULL;
    }
    inst = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!inst) return NULL;
    name_length = strlen(instanceName);
    inst->instance_name = (char *)functions->allocateMemory(name_length + 1, 1);
    if (!inst->instance_name) {
        functions->freeMemory(inst);
        return NULL;
    }
    memcpy(inst->instance_name, instanceName, name_length + 1);
    inst->callbacks = *functions;
    inst->logging_on = loggingOn;
    inst->phase = PHASE_INSTANTIATED;
    arm6_set_start_values(&inst->model);
    inst->initial_state_stale = 1;
    LOG_DEBUG(inst, "fmi2Instantiate: %s", ARM6_GUID);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    fmi2CallbackFreeMemory free_memory;
    if (!inst) return;
    free_memory = inst->callbacks.freeMemory;
    free_memory(inst->instance_name);
    free_memory(inst);
}

/* --- initialisation, termination ------------------------------------------------------------- */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; /* the integrator's tolerances are the parameters rel_tol and abs_tol */
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!inst || !allowed(inst, "fmi2SetupExperiment", IN_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        LOG_ERROR(inst, "fmi2SetupExperiment: startTime is not finite");
        return fmi2Error;
    }
    inst->model.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst || !allowed(inst, "fmi2EnterInitializationMode", IN_INSTANTIATED)) return fmi2Error;
    inst->phase = PHASE_INITIALIZATION;
    inst->initial_state_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst || !allowed(inst, "fmi2ExitInitializationMode", IN_INITIALIZATION)) return fmi2Error;
    if (refresh_initial_state(inst) != fmi2OK) return fmi2Error;
    inst->phase = PHASE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst || !allowed(inst, "fmi2Terminate", IN_STEP | IN_ERROR)) return fmi2Error;
    inst->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!inst) return fmi2Error;
    arm6_set_start_values(&inst->model);
    inst->initial_state_stale = 1;
    inst->phase = PHASE_INSTANTIATED;
    return fmi2OK;
}

/* --- getting and setting values -------------------------------------------------------------- */

static int check_vr(Instance *inst, const char *function, fmi2ValueReference vr, size_t count) {
    if (vr < count) return 1;
    LOG_ERROR(inst, "%s: unknown value reference %u", function, vr);
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (!inst || !allowed(inst, "fmi2GetReal", IN_ANY)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    if (inst->phase == PHASE_INITIALIZATION && refresh_initial_state(inst) != fmi2OK) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (!check_vr(inst, "fmi2GetReal", vr[i], ARM6_N_REAL)) return fmi2Error;
        value[i] = inst->model.real[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (!inst || !allowed(inst, "fmi2GetInteger", IN_ANY)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (!check_vr(inst, "fmi2GetInteger", vr[i], ARM6_N_INTEGER)) return fmi2Error;
        value[i] = inst->model.integer[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (!inst || !allowed(inst, "fmi2GetBoolean", IN_ANY)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (!check_vr(inst, "fmi2GetBoolean", vr[i], ARM6_N_BOOLEAN)) return fmi2Error;
        value[i] = inst->model.boolean[vr[i]] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *inst = (Instance *)c;
    (void)vr;
    (void)value;
    if (!inst) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(inst, "fmi2GetString: " ARM6_MODEL_IDENTIFIER " has no String variables");
    return fmi2Error;
}

/* Whether a variable of this kind may be set now (FMI 2.0 CS rules). */
static int settable(Instance *inst, const char *function, const char *name, Arm6Kind kind) {
    const int before_step = inst->phase == PHASE_INSTANTIATED || inst->phase == PHASE_INITIALIZATION;
    switch (kind) {
    case ARM6_KIND_INPUT:
        if (before_step || inst->phase == PHASE_STEP) return 1;
        break;
    case ARM6_KIND_TUNABLE:
        if (before_step || inst->phase == PHASE_STEP) return 1;
        break;
    case ARM6_KIND_PARAMETER:
        if (before_step) return 1;
        LOG_ERROR(inst, "%s: %s is a fixed parameter and cannot be set in %s", function, name,
                  phase_name(inst->phase));
        return 0;
    case ARM6_KIND_OUTPUT:
    case ARM6_KIND_CALCULATED:
    default:
        LOG_ERROR(inst, "%s: %s is computed by the FMU and cannot be set", function, name);
        return 0;
    }
    LOG_ERROR(inst, "%s: %s cannot be set in %s", function, name, phase_name(inst->phase));
    return 0;
}

static int constraint_ok(Instance *inst, const char *function, const char *name, Arm6Constraint constraint,
                         double value) {
    if (constraint == ARM6_CONSTRAINT_POSITIVE && !(value > 0.0)) {
        LOG_ERROR(inst, "%s: %s must be positive, got %g", function, name, value);
        return 0;
    }
    if (constraint == ARM6_CONSTRAINT_NONNEGATIVE && !(value >= 0.0)) {
        LOG_ERROR(inst, "%s: %s must not be negative, got %g", function, name, value);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (!inst || !allowed(inst, "fmi2SetReal", IN_INSTANTIATED | IN_INITIALIZATION | IN_STEP)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    /* validate everything first so that a rejected call changes nothing */
    for (i = 0; i < nvr; ++i) {
        const char *name;
        if (!check_vr(inst, "fmi2SetReal", vr[i], ARM6_N_REAL)) return fmi2Error;
        name = arm6_real_names[vr[i]];
        if (!settable(inst, "fmi2SetReal", name, arm6_real_kind[vr[i]])) return fmi2Error;
        if (!isfinite(value[i])) {
            LOG_ERROR(inst, "fmi2SetReal: %s must be finite, got %s", name, isnan(value[i]) ? "NaN" : "infinity");
            return fmi2Error;
        }
        if (!constraint_ok(inst, "fmi2SetReal", name, arm6_real_constraint[vr[i]], value[i])) return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) {
        inst->model.real[vr[i]] = value[i];
        if (arm6_real_kind[vr[i]] != ARM6_KIND_INPUT && inst->phase != PHASE_STEP) inst->initial_state_stale = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (!inst || !allowed(inst, "fmi2SetInteger", IN_INSTANTIATED | IN_INITIALIZATION | IN_STEP)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        const char *name;
        if (!check_vr(inst, "fmi2SetInteger", vr[i], ARM6_N_INTEGER)) return fmi2Error;
        name = arm6_integer_names[vr[i]];
        if (!settable(inst, "fmi2SetInteger", name, arm6_integer_kind[vr[i]])) return fmi2Error;
        if (!constraint_ok(inst, "fmi2SetInteger", name, arm6_integer_constraint[vr[i]], value[i])) return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) inst->model.integer[vr[i]] = value[i];
    if (nvr > 0 && inst->phase != PHASE_STEP) inst->initial_state_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    size_t i;
    if (!inst || !allowed(inst, "fmi2SetBoolean", IN_INSTANTIATED | IN_INITIALIZATION | IN_STEP)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (!check_vr(inst, "fmi2SetBoolean", vr[i], ARM6_N_BOOLEAN)) return fmi2Error;
        if (!settable(inst, "fmi2SetBoolean", arm6_boolean_names[vr[i]], arm6_boolean_kind[vr[i]])) return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) inst->model.boolean[vr[i]] = value[i] ? 1 : 0;
    if (nvr > 0 && inst->phase != PHASE_STEP) inst->initial_state_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *inst = (Instance *)c;
    (void)vr;
    (void)value;
    if (!inst) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(inst, "fmi2SetString: " ARM6_MODEL_IDENTIFIER " has no String variables");
    return fmi2Error;
}

/* --- FMU state ------------------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    StoredState *stored;
    if (!inst || !FMUstate || !allowed(inst, "fmi2GetFMUstate", IN_INITIALIZATION | IN_STEP | IN_TERMINATED | IN_ERROR))
        return fmi2Error;
    if (inst->phase == PHASE_INITIALIZATION && refresh_initial_state(inst) != fmi2OK) return fmi2Error;
    stored = (StoredState *)*FMUstate;
    if (!stored) {
        stored = (StoredState *)inst->callbacks.allocateMemory(1, sizeof(StoredState));
        if (!stored) {
            LOG_ERROR(inst, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
        stored->magic = STATE_MAGIC;
    } else if (stored->magic != STATE_MAGIC) {
        LOG_ERROR(inst, "fmi2GetFMUstate: the state to overwrite was not made by " ARM6_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    stored->model = inst->model;
    *FMUstate = stored;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = (Instance *)c;
    const StoredState *stored = (const StoredState *)FMUstate;
    if (!inst || !allowed(inst, "fmi2SetFMUstate", IN_INITIALIZATION | IN_STEP | IN_TERMINATED | IN_ERROR))
        return fmi2Error;
    if (!stored || stored->magic != STATE_MAGIC) {
        LOG_ERROR(inst, "fmi2SetFMUstate: not an " ARM6_MODEL_IDENTIFIER " state");
        return fmi2Error;
    }
    inst->model = stored->model;
    inst->initial_state_stale = 0;
    if (inst->phase == PHASE_ERROR || inst->phase == PHASE_TERMINATED) inst->phase = PHASE_STEP;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    if (!inst || !FMUstate) return fmi2Error;
    if (*FMUstate) inst->callbacks.freeMemory(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialised layout: SERIAL_MAGIC, the GUID (so a state cannot load into another build), the size of
 * Arm6Model as uint64, then the Arm6Model bytes. */
#define SERIAL_SIZE (SERIAL_MAGIC_LENGTH + sizeof(ARM6_GUID) + sizeof(uint64_t) + sizeof(Arm6Model))

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Instance *inst = (Instance *)c;
    (void)FMUstate;
    if (!inst || !size) return fmi2Error;
    *size = SERIAL_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Instance *inst = (Instance *)c;
    const StoredState *stored = (const StoredState *)FMUstate;
    uint64_t model_size = sizeof(Arm6Model);
    char *p = serializedState;
    if (!inst) return fmi2Error;
    if (!stored || stored->magic != STATE_MAGIC) {
        LOG_ERROR(inst, "fmi2SerializeFMUstate: not an " ARM6_MODEL_IDENTIFIER " state");
        return fmi2Error;
    }
    if (!serializedState || size < SERIAL_SIZE) {
        LOG_ERROR(inst, "fmi2SerializeFMUstate: buffer of %lu bytes, %lu needed", (unsigned long)size,
                  (unsigned long)SERIAL_SIZE);
        return fmi2Error;
    }
    memcpy(p, SERIAL_MAGIC, SERIAL_MAGIC_LENGTH);
    p += SERIAL_MAGIC_LENGTH;
    memcpy(p, ARM6_GUID, sizeof(ARM6_GUID));
    p += sizeof(ARM6_GUID);
    memcpy(p, &model_size, sizeof(model_size));
    p += sizeof(model_size);
    memcpy(p, &stored->model, sizeof(Arm6Model));
    return fmi2OK;
}

/* Whether a deserialised model holds what this FMU could have saved: every number finite, the
 * variables within their constraints, Booleans 0 or 1, the parameters consistent. Serialised bytes
 * come from files (checkpoints): a damaged one is refused instead of stepping from NaN. */
static int valid_model_state(Instance *inst, const Arm6Model *m) {
    char message[MESSAGE_SIZE];
    const double *numbers[] = {m->x, &m->time, &m->h_next, &m->prox_local[0][0], &m->dist_local[0][0], m->l0};
    const size_t counts[] = {ARM6_N_STATES, 1, 1, 2 * ARM6_N_MUSCLES, 2 * ARM6_N_MUSCLES, ARM6_N_MUSCLES};
    size_t i, j;
    for (i = 0; i < ARM6_N_REAL; ++i) {
        if (!isfinite(m->real[i])) {
            LOG_ERROR(inst, "fmi2DeSerializeFMUstate: damaged state: %s is not finite", arm6_real_names[i]);
            return 0;
        }
        if (!constraint_ok(inst, "fmi2DeSerializeFMUstate (damaged state)", arm6_real_names[i],
                           arm6_real_constraint[i], m->real[i]))
            return 0;
    }
    for (i = 0; i < ARM6_N_INTEGER; ++i) {
        if (!constraint_ok(inst, "fmi2DeSerializeFMUstate (damaged state)", arm6_integer_names[i],
                           arm6_integer_constraint[i], m->integer[i]))
            return 0;
    }
    for (i = 0; i < ARM6_N_BOOLEAN; ++i) {
        if (m->boolean[i] != 0 && m->boolean[i] != 1) {
            LOG_ERROR(inst, "fmi2DeSerializeFMUstate: damaged state: %s is %d, not a Boolean", arm6_boolean_names[i],
                      m->boolean[i]);
            return 0;
        }
    }
    for (i = 0; i < sizeof(counts) / sizeof(counts[0]); ++i) {
        for (j = 0; j < counts[i]; ++j) {
            if (!isfinite(numbers[i][j])) {
                LOG_ERROR(inst, "fmi2DeSerializeFMUstate: damaged state: the time, step size, state or geometry "
                          "holds a non-finite number");
                return 0;
            }
        }
    }
    if (!(m->h_next >= 0.0)) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: damaged state: negative step-size proposal");
        return 0;
    }
    if (arm6_check_parameters(m, message, sizeof(message))) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: damaged state: %s", message);
        return 0;
    }
    return 1;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    const char *p = serializedState;
    uint64_t model_size;
    StoredState *stored;
    Arm6Model model;
    if (!inst || !FMUstate) return fmi2Error;
    if (!serializedState || size != SERIAL_SIZE || memcmp(p, SERIAL_MAGIC, SERIAL_MAGIC_LENGTH) != 0) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: not a serialised " ARM6_MODEL_IDENTIFIER " state (%lu bytes)", (unsigned long)size);
        return fmi2Error;
    }
    p += SERIAL_MAGIC_LENGTH;
    if (memcmp(p, ARM6_GUID, sizeof(ARM6_GUID)) != 0) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: the state was serialised by an " ARM6_MODEL_IDENTIFIER
                  " build with another GUID");
        return fmi2Error;
    }
    p += sizeof(ARM6_GUID);
    memcpy(&model_size, p, sizeof(model_size));
    p += sizeof(model_size);
    if (model_size != sizeof(Arm6Model)) {
        LOG_ERROR(inst, "fmi2DeSerializeFMUstate: state size mismatch");
        return fmi2Error;
    }
    memcpy(&model, p, sizeof(Arm6Model));
    if (!valid_model_state(inst, &model)) return fmi2Error;
    stored = (StoredState *)*FMUstate;
    if (!stored) {
        stored = (StoredState *)inst->callbacks.allocateMemory(1, sizeof(StoredState));
        if (!stored) {
            LOG_ERROR(inst, "fmi2DeSerializeFMUstate: out of memory");
            return fmi2Error;
        }
    }
    stored->magic = STATE_MAGIC;
    stored->model = model;
    *FMUstate = stored;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    Instance *inst = (Instance *)c;
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    if (inst) LOG_ERROR(inst, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* --- co-simulation --------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (inst) LOG_ERROR(inst, "fmi2SetRealInputDerivatives: inputs are held constant over a step "
                              "(canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (inst) LOG_ERROR(inst, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

static const char *failure_reason(Dopri5Result result) {
    switch (result) {
    case DOPRI5_TOO_MANY_STEPS: return "max_steps step attempts were not enough to meet the tolerance";
    case DOPRI5_STEP_TOO_SMALL: return "the tolerance requires a step size below the resolution of time";
    case DOPRI5_NOT_FINITE: return "the state became NaN or infinite";
    case DOPRI5_OK: break;
    }
    return "unknown failure";
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    Arm6Model *m;
    Dopri5Settings settings;
    Dopri5Stats stats;
    Dopri5Result result;
    double t_end, t_start;
    size_t i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!inst || !allowed(inst, "fmi2DoStep", IN_STEP)) return fmi2Error;
    m = &inst->model;
    if (!isfinite(communicationStepSize) || !(communicationStepSize > 0.0)) {
        LOG_ERROR(inst, "fmi2DoStep: communicationStepSize must be positive and finite, got %g", communicationStepSize);
        return fmi2Error;
    }
    if (!isfinite(currentCommunicationPoint) ||
        fabs(currentCommunicationPoint - m->time) > 1e-9 * fmax(1.0, fabs(m->time))) {
        LOG_ERROR(inst, "fmi2DoStep: currentCommunicationPoint %.17g differs from the FMU time %.17g",
                  currentCommunicationPoint, m->time);
        return fmi2Error;
    }
#ifdef COSIM_TEST_FAULT_AT
    /* tests only (plant_fmu.build TEST_DEFINES): a plant that crashes or hangs from this time on */
    if (currentCommunicationPoint >= COSIM_TEST_FAULT_AT) {
        volatile int spin = 1;
        if (COSIM_TEST_FAULT_KIND == 1) raise(SIGSEGV);
        while (spin) {
        }
    }
#endif
    t_end = currentCommunicationPoint + communicationStepSize;
    settings.rel_tol = m->real[ARM6_VR_REL_TOL];
    settings.abs_tol = m->real[ARM6_VR_ABS_TOL];
    settings.max_attempts = m->integer[ARM6_VR_MAX_STEPS];
    settings.kink = arm6_tension_kink;
    memcpy(inst->backup_x, m->x, sizeof(m->x));
    inst->backup_h_next = m->h_next;
    result = dopri5_integrate(arm6_derivatives, m, ARM6_N_STATES, m->x, currentCommunicationPoint, t_end,
                              &m->h_next, &settings, &stats);
    if (result != DOPRI5_OK) {
        const double t_failed = stats.t_reached;
        memcpy(m->x, inst->backup_x, sizeof(m->x));
        m->h_next = inst->backup_h_next;
        inst->phase = PHASE_ERROR;
        LOG_ERROR(inst, "fmi2DoStep from t = %.9g to %.9g failed at t = %.9g after %d step attempts "
                  "(rel_tol = %g, abs_tol = %g, max_steps = %d): %s; the state was rolled back to t = %.9g",
                  currentCommunicationPoint, t_end, t_failed, stats.attempts, settings.rel_tol, settings.abs_tol,
                  settings.max_attempts, failure_reason(result), m->time);
        return fmi2Error;
    }
    t_start = m->time;
    m->time = t_end;
    arm6_compute_outputs(m);
    for (i = 0; i < ARM6_N_REAL; ++i) {
        if (!isfinite(m->real[i])) {
            /* a finite state whose outputs are not (never seen with valid parameters): refuse it too */
            memcpy(m->x, inst->backup_x, sizeof(m->x));
            m->h_next = inst->backup_h_next;
            m->time = t_start;
            arm6_compute_outputs(m);
            inst->phase = PHASE_ERROR;
            LOG_ERROR(inst, "fmi2DoStep from t = %.9g to %.9g failed: %s became non-finite; the state was rolled "
                      "back to t = %.9g", currentCommunicationPoint, t_end, arm6_real_names[i], m->time);
            return fmi2Error;
        }
    }
    LOG_DEBUG(inst, "fmi2DoStep to t = %.9g: %d attempts, %d rejected, %d landed on a tension sign change",
              t_end, stats.attempts, stats.rejected, stats.kink_landings);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst) LOG_ERROR(inst, "fmi2CancelStep: doStep is synchronous; nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Instance *inst = (Instance *)c;
    if (!inst || !value) return fmi2Error;
    if (s == fmi2DoStepStatus) {
        *value = fmi2OK;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (!inst || !value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->model.time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = (Instance *)c;
    if (!inst || !value) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}
