/* FMI 2.0 interface (Co-Simulation or Model Exchange, as MODEL_KIND_CS says) over fmu_core. */
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

typedef struct {
    CoreInstance core;                 /* first member: a Fmi2Instance* is a CoreInstance* */
    fmi2CallbackFunctions callbacks;
} Fmi2Instance;

typedef struct {
    unsigned magic;
    CoreState state;
} Fmi2State;

#define FMI2_STATE_MAGIC 0x32535453u

static void emit(CoreInstance* inst, int status, const char* category, const char* message) {
    Fmi2Instance* self = (Fmi2Instance*)inst;
    if (self->callbacks.logger)
        self->callbacks.logger(self->callbacks.componentEnvironment, inst->name, (fmi2Status)status,
                               category, "%s", message);
}

#define INSTANCE(c) CoreInstance* inst = core_lookup(c); if (!inst) return fmi2Error
#define STATUS(expr) return (fmi2Status)(expr)

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    INSTANCE(c);
    STATUS(core_set_logging(inst, loggingOn, nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Fmi2Instance* self;
    const char* problem = NULL;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (!instanceName || !instanceName[0]) problem = "fmi2Instantiate: instanceName is missing";
    else if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0)
        problem = "fmi2Instantiate: fmuGUID does not match the GUID " MODEL_GUID " of this FMU";
    else if (fmuType != (MODEL_KIND_CS ? fmi2CoSimulation : fmi2ModelExchange))
        problem = MODEL_KIND_CS ? "fmi2Instantiate: this FMU supports Co-Simulation only"
                                : "fmi2Instantiate: this FMU supports Model Exchange only";
    if (problem) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                              "logStatusError", "%s", problem);
        return NULL;
    }
    self = (Fmi2Instance*)functions->allocateMemory(1, sizeof(Fmi2Instance));
    if (!self) return NULL;
    self->callbacks = *functions;
    core_init(&self->core, MODEL_KIND_CS ? KIND_CS : KIND_ME, instanceName, loggingOn, emit);
    core_register(&self->core);
    return self;
}

void fmi2FreeInstance(fmi2Component c) {
    Fmi2Instance* self = (Fmi2Instance*)core_lookup(c);
    if (!self || !core_unregister(&self->core)) return;  /* unknown or already freed: ignore */
    self->callbacks.freeMemory(self);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE(c);
    (void)stopTimeDefined;
    (void)stopTime;
    STATUS(core_setup(inst, toleranceDefined, tolerance, startTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { INSTANCE(c); STATUS(core_enter_init(inst)); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { INSTANCE(c); STATUS(core_exit_init(inst)); }
fmi2Status fmi2Terminate(fmi2Component c) { INSTANCE(c); STATUS(core_terminate(inst)); }
fmi2Status fmi2Reset(fmi2Component c) { INSTANCE(c); STATUS(core_reset(inst)); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    INSTANCE(c);
    STATUS(core_get_real(inst, vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    INSTANCE(c);
    STATUS(core_set_real(inst, vr, nvr, value));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    INSTANCE(c); (void)vr; (void)value; STATUS(core_no_variables(inst, "fmi2GetInteger", nvr));
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    INSTANCE(c); (void)vr; (void)value; STATUS(core_no_variables(inst, "fmi2GetBoolean", nvr));
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    INSTANCE(c); (void)vr; (void)value; STATUS(core_no_variables(inst, "fmi2GetString", nvr));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    INSTANCE(c); (void)vr; (void)value; STATUS(core_no_variables(inst, "fmi2SetInteger", nvr));
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    INSTANCE(c); (void)vr; (void)value; STATUS(core_no_variables(inst, "fmi2SetBoolean", nvr));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    INSTANCE(c); (void)vr; (void)value; STATUS(core_no_variables(inst, "fmi2SetString", nvr));
}

/* ------------------------------------------------------------------ FMU state */
static Fmi2State* state_of(fmi2FMUstate s) {
    Fmi2State* state = (Fmi2State*)s;
    return (state && state->magic == FMI2_STATE_MAGIC) ? state : NULL;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    Fmi2Instance* self = (Fmi2Instance*)core_lookup(c);
    Fmi2State* state;
    if (!self) return fmi2Error;
    if (!FMUstate) STATUS(core_null_arg(&self->core, "fmi2GetFMUstate", "FMUstate"));
    state = *FMUstate ? state_of(*FMUstate) : (Fmi2State*)self->callbacks.allocateMemory(1, sizeof(Fmi2State));
    if (!state) STATUS(core_null_arg(&self->core, "fmi2GetFMUstate", "*FMUstate (not a state of this FMU)"));
    state->magic = FMI2_STATE_MAGIC;
    *FMUstate = state;
    STATUS(core_state_save(&self->core, &state->state));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Fmi2State* state = state_of(FMUstate);
    INSTANCE(c);
    if (!state) STATUS(core_null_arg(inst, "fmi2SetFMUstate", "FMUstate (not a state of this FMU)"));
    STATUS(core_state_restore(inst, &state->state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    Fmi2Instance* self = (Fmi2Instance*)core_lookup(c);
    Fmi2State* state;
    if (!self) return fmi2Error;
    if (!FMUstate) STATUS(core_null_arg(&self->core, "fmi2FreeFMUstate", "FMUstate"));
    if (!*FMUstate) return fmi2OK;
    state = state_of(*FMUstate);
    if (!state) STATUS(core_null_arg(&self->core, "fmi2FreeFMUstate", "*FMUstate (not a state of this FMU)"));
    state->magic = 0;
    self->callbacks.freeMemory(state);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
    INSTANCE(c);
    if (!state_of(FMUstate)) STATUS(core_null_arg(inst, "fmi2SerializedFMUstateSize", "FMUstate"));
    if (!size) STATUS(core_null_arg(inst, "fmi2SerializedFMUstateSize", "size"));
    *size = core_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Fmi2State* state = state_of(FMUstate);
    INSTANCE(c);
    if (!state) STATUS(core_null_arg(inst, "fmi2SerializeFMUstate", "FMUstate"));
    STATUS(core_serialize(inst, &state->state, (unsigned char*)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate* FMUstate) {
    Fmi2Instance* self = (Fmi2Instance*)core_lookup(c);
    Fmi2State* state;
    CoreState decoded;
    CoreStatus status;
    if (!self) return fmi2Error;
    if (!FMUstate) STATUS(core_null_arg(&self->core, "fmi2DeSerializeFMUstate", "FMUstate"));
    status = core_deserialize(&self->core, (const unsigned char*)serializedState, size, &decoded);
    if (status != CORE_OK) STATUS(status);
    state = *FMUstate ? state_of(*FMUstate) : (Fmi2State*)self->callbacks.allocateMemory(1, sizeof(Fmi2State));
    if (!state) STATUS(core_null_arg(&self->core, "fmi2DeSerializeFMUstate", "*FMUstate (not a state of this FMU)"));
    state->magic = FMI2_STATE_MAGIC;
    state->state = decoded;
    *FMUstate = state;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    INSTANCE(c);
    if (MODEL_KIND_CS) STATUS(core_unsupported(inst, "fmi2GetDirectionalDerivative (Model Exchange only)"));
    STATUS(core_directional(inst, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown));
}

/* ------------------------------------------------------------------ Model Exchange */
#define ME_ONLY(name) if (MODEL_KIND_CS) STATUS(core_unsupported(inst, name " (Model Exchange only)"))
#define CS_ONLY(name) if (!MODEL_KIND_CS) STATUS(core_unsupported(inst, name " (Co-Simulation only)"))

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    INSTANCE(c); ME_ONLY("fmi2EnterEventMode"); STATUS(core_enter_event_mode(inst));
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* eventInfo) {
    int next_defined;
    double next_time;
    CoreStatus status;
    INSTANCE(c);
    ME_ONLY("fmi2NewDiscreteStates");
    if (!eventInfo) STATUS(core_null_arg(inst, "fmi2NewDiscreteStates", "eventInfo"));
    status = core_new_discrete_states(inst, &next_defined, &next_time);
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = next_defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = next_time;
    STATUS(status);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    INSTANCE(c); ME_ONLY("fmi2EnterContinuousTimeMode"); STATUS(core_enter_cont_mode(inst));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
    INSTANCE(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    ME_ONLY("fmi2CompletedIntegratorStep");
    if (!enterEventMode || !terminateSimulation)
        STATUS(core_null_arg(inst, "fmi2CompletedIntegratorStep", "enterEventMode/terminateSimulation"));
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    STATUS(core_completed_step(inst));
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { INSTANCE(c); ME_ONLY("fmi2SetTime"); STATUS(core_set_time(inst, time)); }

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    INSTANCE(c); ME_ONLY("fmi2SetContinuousStates"); STATUS(core_set_states(inst, x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    INSTANCE(c); ME_ONLY("fmi2GetDerivatives"); STATUS(core_get_derivatives(inst, derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    INSTANCE(c); (void)eventIndicators; ME_ONLY("fmi2GetEventIndicators"); STATUS(core_event_indicators(inst, ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    INSTANCE(c); ME_ONLY("fmi2GetContinuousStates"); STATUS(core_get_states(inst, x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    INSTANCE(c); ME_ONLY("fmi2GetNominalsOfContinuousStates"); STATUS(core_get_nominals(inst, x_nominal, nx));
}

/* ------------------------------------------------------------------ Co-Simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    INSTANCE(c); (void)vr; (void)order; (void)value;
    STATUS(core_no_variables(inst, "fmi2SetRealInputDerivatives (canInterpolateInputs=false)", nvr));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    INSTANCE(c); (void)vr; (void)order; (void)value;
    STATUS(core_no_variables(inst, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder=0)", nvr));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    INSTANCE(c);
    (void)noSetFMUStatePriorToCurrentPoint;
    CS_ONLY("fmi2DoStep");
    STATUS(core_do_step(inst, currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    INSTANCE(c); STATUS(core_unsupported(inst, "fmi2CancelStep (doStep is synchronous)"));
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
    INSTANCE(c); (void)s; (void)value; CS_ONLY("fmi2GetStatus");
    core_log(inst, CORE_WARNING, "logStatusWarning", "fmi2GetStatus: doStep is synchronous, no status to report");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
    INSTANCE(c); CS_ONLY("fmi2GetRealStatus");
    if (!value) STATUS(core_null_arg(inst, "fmi2GetRealStatus", "value"));
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = inst->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
    INSTANCE(c); (void)s; (void)value; CS_ONLY("fmi2GetIntegerStatus"); return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
    INSTANCE(c); CS_ONLY("fmi2GetBooleanStatus");
    if (!value) STATUS(core_null_arg(inst, "fmi2GetBooleanStatus", "value"));
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
    INSTANCE(c); (void)s; (void)value; CS_ONLY("fmi2GetStringStatus"); return fmi2Discard;
}
