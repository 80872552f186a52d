/* fmu_wrapper.c: FMI 2.0 co-simulation interface around a flexlink model (fmu_model.h).
 *
 * One file for both flexlink FMUs (controller and rig); each supplies the hooks of
 * fmu_model.h. Integers are fmi2Integer, booleans fmi2Boolean; strings are not used.
 * The FMU state is the model's flat struct plus the time, so fmi2GetFMUstate,
 * fmi2SetFMUstate and the (de)serialisation are plain copies.
 */
#include <string.h>
#include "fmi2Functions.h"
#include "fmu_model.h"
#include "fmu_config.h" /* generated: FLEXLINK_FMU_GUID */

#define PHASE_TERMINATED 3
#define PHASE_ERROR 4

typedef struct {
    fmi2CallbackFunctions cb;
    char name[128];
    int phase;
    int logging;
    double time_s;
    void *model;
} Instance;

typedef struct {
    double time_s;
    int phase;
} SavedHead;

static void logf_(Instance *in, fmi2Status status, const char *category, const char *message) {
    if (in->cb.logger && (in->logging || status != fmi2OK))
        in->cb.logger(in->cb.componentEnvironment, in->name, status, category, "%s", message);
}

static fmi2Status fail(Instance *in, const char *message) {
    logf_(in, fmi2Error, "logStatusError", message);
    return fmi2Error;
}

static fmi2Status hook_status(Instance *in, int rc, const char *msg, const char *what) {
    if (rc == FMU_OK) return fmi2OK;
    if (rc == FMU_UNKNOWN) return fail(in, what);
    if (rc == FMU_NOT_NOW) return fail(in, msg ? msg : "variable cannot be set in this phase");
    return fail(in, msg ? msg : "value refused");
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    ((Instance *)c)->logging = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *in;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "this FMU supports co-simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FLEXLINK_FMU_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "GUID does not match this binary: export the FMU again");
        return NULL;
    }
    in = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (!in) return NULL;
    in->model = functions->allocateMemory(1, fmu_model_size());
    if (!in->model) {
        functions->freeMemory(in);
        return NULL;
    }
    in->cb = *functions;
    in->name[0] = '\0';
    if (instanceName) {
        strncpy(in->name, instanceName, sizeof(in->name) - 1);
        in->name[sizeof(in->name) - 1] = '\0';
    }
    in->logging = loggingOn ? 1 : 0;
    in->phase = FMU_PHASE_INSTANTIATED;
    in->time_s = 0.0;
    fmu_model_reset(in->model);
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *in = (Instance *)c;
    if (!in) return;
    in->cb.freeMemory(in->model);
    in->cb.freeMemory(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *in = (Instance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (in->phase != FMU_PHASE_INSTANTIATED) return fail(in, "fmi2SetupExperiment only after fmi2Instantiate");
    in->time_s = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *in = (Instance *)c;
    if (in->phase != FMU_PHASE_INSTANTIATED) return fail(in, "fmi2EnterInitializationMode called twice");
    in->phase = FMU_PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *in = (Instance *)c;
    const char *msg = NULL;
    int rc;
    if (in->phase != FMU_PHASE_INITIALIZATION) return fail(in, "fmi2ExitInitializationMode outside initialization");
    rc = fmu_model_initialize(in->model, in->time_s, &msg);
    if (rc != FMU_OK) {
        in->phase = PHASE_ERROR;
        return fail(in, msg ? msg : "initialization failed");
    }
    in->phase = FMU_PHASE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Instance *)c)->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *in = (Instance *)c;
    in->phase = FMU_PHASE_INSTANTIATED;
    in->time_s = 0.0;
    fmu_model_reset(in->model);
    return fmi2OK;
}

#define GETTER(NAME, TYPE, HOOK)                                                                     \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, TYPE value[]) {       \
        Instance *in = (Instance *)c;                                                                \
        size_t i;                                                                                    \
        for (i = 0; i < nvr; i++)                                                                    \
            if (HOOK(in->model, vr[i], &value[i]) != FMU_OK) return fail(in, "unknown value reference"); \
        return fmi2OK;                                                                               \
    }

#define SETTER(NAME, TYPE, HOOK)                                                                     \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const TYPE value[]) { \
        Instance *in = (Instance *)c;                                                                \
        size_t i;                                                                                    \
        if (in->phase > FMU_PHASE_STEP) return fail(in, "values cannot be set after fmi2Terminate"); \
        for (i = 0; i < nvr; i++) {                                                                  \
            const char *msg = NULL;                                                                  \
            int rc = HOOK(in->model, vr[i], value[i], in->phase, &msg);                              \
            if (rc != FMU_OK) return hook_status(in, rc, msg, "unknown value reference");            \
        }                                                                                            \
        return fmi2OK;                                                                               \
    }

GETTER(fmi2GetReal, fmi2Real, fmu_model_get_real)
GETTER(fmi2GetInteger, fmi2Integer, fmu_model_get_integer)
GETTER(fmi2GetBoolean, fmi2Boolean, fmu_model_get_boolean)
SETTER(fmi2SetReal, fmi2Real, fmu_model_set_real)
SETTER(fmi2SetInteger, fmi2Integer, fmu_model_set_integer)
SETTER(fmi2SetBoolean, fmi2Boolean, fmu_model_set_boolean)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr;
    (void)value;
    return nvr ? fail((Instance *)c, "this FMU has no string variables") : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr;
    (void)value;
    return nvr ? fail((Instance *)c, "this FMU has no string variables") : fmi2OK;
}

/* ---- FMU state: [SavedHead][model bytes] ---- */

static size_t saved_size(void) { return sizeof(SavedHead) + fmu_model_size(); }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *in = (Instance *)c;
    SavedHead head;
    char *buffer = (char *)*FMUstate;
    if (!buffer) buffer = (char *)in->cb.allocateMemory(1, saved_size());
    if (!buffer) return fail(in, "out of memory");
    head.time_s = in->time_s;
    head.phase = in->phase;
    memcpy(buffer, &head, sizeof head);
    memcpy(buffer + sizeof head, in->model, fmu_model_size());
    *FMUstate = buffer;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *in = (Instance *)c;
    SavedHead head;
    if (!FMUstate) return fail(in, "no FMU state given");
    memcpy(&head, FMUstate, sizeof head);
    memcpy(in->model, (const char *)FMUstate + sizeof head, fmu_model_size());
    in->time_s = head.time_s;
    in->phase = head.phase;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *in = (Instance *)c;
    if (FMUstate && *FMUstate) {
        in->cb.freeMemory(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    (void)FMUstate;
    *size = saved_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Instance *in = (Instance *)c;
    if (size < saved_size()) return fail(in, "buffer too small for the FMU state");
    memcpy(serializedState, FMUstate, saved_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *in = (Instance *)c;
    char *buffer;
    if (size != saved_size()) return fail(in, "serialized FMU state has the wrong size for this FMU");
    buffer = (char *)*FMUstate;
    if (!buffer) buffer = (char *)in->cb.allocateMemory(1, saved_size());
    if (!buffer) return fail(in, "out of memory");
    memcpy(buffer, serializedState, size);
    *FMUstate = buffer;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((Instance *)c, "directional derivatives are not provided");
}

/* ---- co-simulation ---- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)order;
    (void)value;
    return nvr ? fail((Instance *)c, "inputs are held over a step (zero-order hold): no derivatives") : fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)order;
    (void)value;
    return nvr ? fail((Instance *)c, "output derivatives are not provided") : fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *in = (Instance *)c;
    const char *msg = NULL;
    int rc;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (in->phase != FMU_PHASE_STEP) return fail(in, "fmi2DoStep outside step mode");
    rc = fmu_model_do_step(in->model, currentCommunicationPoint, communicationStepSize, &msg);
    if (rc != FMU_OK) return fail(in, msg ? msg : "step failed");
    in->time_s = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fail((Instance *)c, "steps are synchronous: nothing to cancel"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)c;
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *in = (Instance *)c;
    if (s != fmi2LastSuccessfulTime) return fail(in, "only fmi2LastSuccessfulTime is a real status");
    *value = in->time_s;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return fail((Instance *)c, "no integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s;
    (void)value;
    return fail((Instance *)c, "no boolean status");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return fail((Instance *)c, "no string status");
}
