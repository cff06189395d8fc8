/* FMI 3.0 interface (Co-Simulation or Model Exchange, as MODEL_KIND_CS says) over fmu_core. */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

typedef struct {
    CoreInstance core;                 /* first member: a Fmi3Instance* is a CoreInstance* */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
} Fmi3Instance;

typedef struct {
    unsigned magic;
    CoreState state;
} Fmi3State;

#define FMI3_STATE_MAGIC 0x33535453u

static void emit(CoreInstance* inst, int status, const char* category, const char* message) {
    Fmi3Instance* self = (Fmi3Instance*)inst;
    if (self->log_message) self->log_message(self->environment, (fmi3Status)status, category, message);
}

#define INSTANCE(c) CoreInstance* inst = core_lookup(c); if (!inst) return fmi3Error
#define STATUS(expr) return (fmi3Status)(expr)
#define ME_ONLY(name) if (MODEL_KIND_CS) STATUS(core_unsupported(inst, name " (Model Exchange only)"))
#define CS_ONLY(name) if (!MODEL_KIND_CS) STATUS(core_unsupported(inst, name " (Co-Simulation only)"))

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    INSTANCE(instance);
    STATUS(core_set_logging(inst, loggingOn, nCategories, categories));
}

static fmi3Instance instantiate(CoreKind kind, fmi3String instanceName, fmi3String instantiationToken,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment environment,
                                fmi3LogMessageCallback logMessage) {
    Fmi3Instance* self;
    const char* problem = NULL;
    if (!instanceName || !instanceName[0]) problem = "fmi3Instantiate: instanceName is missing";
    else if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0)
        problem = "fmi3Instantiate: instantiationToken does not match the token " MODEL_GUID " of this FMU";
    else if (kind != (MODEL_KIND_CS ? KIND_CS : KIND_ME))
        problem = MODEL_KIND_CS ? "fmi3Instantiate: this FMU supports Co-Simulation only"
                                : "fmi3Instantiate: this FMU supports Model Exchange only";
    if (problem) {
        if (logMessage) logMessage(environment, fmi3Error, "logStatusError", problem);
        return NULL;
    }
    self = (Fmi3Instance*)calloc(1, sizeof(Fmi3Instance));
    if (!self) return NULL;
    self->environment = environment;
    self->log_message = logMessage;
    core_init(&self->core, kind, instanceName, loggingOn, emit);
    core_register(&self->core);
    return self;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return instantiate(KIND_ME, instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: this FMU has no event mode (hasEventMode=false)");
        return NULL;
    }
    return instantiate(KIND_CS, instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateScheduledExecution: Scheduled Execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    CoreInstance* inst = core_lookup(instance);
    if (!inst || !core_unregister(inst)) return;  /* unknown or already freed: ignore */
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    CoreStatus status;
    INSTANCE(instance);
    (void)stopTimeDefined;
    (void)stopTime;
    status = core_setup(inst, toleranceDefined, tolerance, startTime);
    if (status != CORE_OK) STATUS(status);
    STATUS(core_enter_init(inst));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { INSTANCE(instance); STATUS(core_exit_init(inst)); }
fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    INSTANCE(instance); ME_ONLY("fmi3EnterEventMode"); STATUS(core_enter_event_mode(inst));
}
fmi3Status fmi3Terminate(fmi3Instance instance) { INSTANCE(instance); STATUS(core_terminate(inst)); }
fmi3Status fmi3Reset(fmi3Instance instance) { INSTANCE(instance); STATUS(core_reset(inst)); }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    INSTANCE(instance);
    if (nValues != nValueReferences)
        STATUS(core_unsupported(inst, "fmi3GetFloat64 with nValues != nValueReferences (all variables are scalars)"));
    STATUS(core_get_real(inst, valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    INSTANCE(instance);
    if (nValues != nValueReferences)
        STATUS(core_unsupported(inst, "fmi3SetFloat64 with nValues != nValueReferences (all variables are scalars)"));
    STATUS(core_set_real(inst, valueReferences, nValueReferences, values));
}

/* this FMU has Float64 variables only */
#define NO_VARIABLES(NAME, TYPE, CONST)                                                              \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                    size_t nValueReferences, CONST TYPE values[], size_t nValues) {                  \
        INSTANCE(instance); (void)valueReferences; (void)values; (void)nValues;                      \
        STATUS(core_no_variables(inst, #NAME, nValueReferences));                                    \
    }
NO_VARIABLES(fmi3GetFloat32, fmi3Float32, )
NO_VARIABLES(fmi3GetInt8, fmi3Int8, )
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8, )
NO_VARIABLES(fmi3GetInt16, fmi3Int16, )
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16, )
NO_VARIABLES(fmi3GetInt32, fmi3Int32, )
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32, )
NO_VARIABLES(fmi3GetInt64, fmi3Int64, )
NO_VARIABLES(fmi3GetUInt64, fmi3UInt64, )
NO_VARIABLES(fmi3GetBoolean, fmi3Boolean, )
NO_VARIABLES(fmi3GetString, fmi3String, )
NO_VARIABLES(fmi3SetFloat32, fmi3Float32, const)
NO_VARIABLES(fmi3SetInt8, fmi3Int8, const)
NO_VARIABLES(fmi3SetUInt8, fmi3UInt8, const)
NO_VARIABLES(fmi3SetInt16, fmi3Int16, const)
NO_VARIABLES(fmi3SetUInt16, fmi3UInt16, const)
NO_VARIABLES(fmi3SetInt32, fmi3Int32, const)
NO_VARIABLES(fmi3SetUInt32, fmi3UInt32, const)
NO_VARIABLES(fmi3SetInt64, fmi3Int64, const)
NO_VARIABLES(fmi3SetUInt64, fmi3UInt64, const)
NO_VARIABLES(fmi3SetBoolean, fmi3Boolean, const)
NO_VARIABLES(fmi3SetString, fmi3String, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    INSTANCE(instance); (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    STATUS(core_no_variables(inst, "fmi3GetBinary", nValueReferences));
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    INSTANCE(instance); (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    STATUS(core_no_variables(inst, "fmi3SetBinary", nValueReferences));
}

/* clocks: none (sampled blocks are sampled inside the FMU) */
#define NO_CLOCKS(NAME, ...)                                                                         \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                    size_t nValueReferences, __VA_ARGS__) {                                          \
        INSTANCE(instance); (void)valueReferences;                                                   \
        STATUS(core_no_variables(inst, #NAME " (this FMU has no clocks)", nValueReferences));        \
    }
NO_CLOCKS(fmi3GetClock, fmi3Clock values[])
NO_CLOCKS(fmi3SetClock, const fmi3Clock values[])
NO_CLOCKS(fmi3GetIntervalDecimal, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(fmi3GetIntervalFraction, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(fmi3GetShiftDecimal, fmi3Float64 shifts[])
NO_CLOCKS(fmi3GetShiftFraction, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
NO_CLOCKS(fmi3SetIntervalDecimal, const fmi3Float64 intervals[])
NO_CLOCKS(fmi3SetIntervalFraction, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
NO_CLOCKS(fmi3SetShiftDecimal, const fmi3Float64 shifts[])
NO_CLOCKS(fmi3SetShiftFraction, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    INSTANCE(instance); STATUS(core_unsupported(inst, "fmi3EvaluateDiscreteStates (no clocks)"));
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    INSTANCE(instance); (void)clockReference; (void)activationTime;
    STATUS(core_unsupported(inst, "fmi3ActivateModelPartition (Scheduled Execution)"));
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    INSTANCE(instance); STATUS(core_unsupported(inst, "fmi3EnterConfigurationMode (no structural parameters)"));
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    INSTANCE(instance); STATUS(core_unsupported(inst, "fmi3ExitConfigurationMode (no structural parameters)"));
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t* nDependencies) {
    INSTANCE(instance); (void)valueReference; (void)nDependencies;
    STATUS(core_unsupported(inst, "fmi3GetNumberOfVariableDependencies (see ModelStructure)"));
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    INSTANCE(instance); (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    STATUS(core_unsupported(inst, "fmi3GetVariableDependencies (see ModelStructure)"));
}

/* ------------------------------------------------------------------ FMU state */
static Fmi3State* state_of(fmi3FMUState s) {
    Fmi3State* state = (Fmi3State*)s;
    return (state && state->magic == FMI3_STATE_MAGIC) ? state : NULL;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    Fmi3State* state;
    INSTANCE(instance);
    if (!FMUState) STATUS(core_null_arg(inst, "fmi3GetFMUState", "FMUState"));
    state = *FMUState ? state_of(*FMUState) : (Fmi3State*)calloc(1, sizeof(Fmi3State));
    if (!state) STATUS(core_null_arg(inst, "fmi3GetFMUState", "*FMUState (not a state of this FMU)"));
    state->magic = FMI3_STATE_MAGIC;
    *FMUState = state;
    STATUS(core_state_save(inst, &state->state));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    Fmi3State* state = state_of(FMUState);
    INSTANCE(instance);
    if (!state) STATUS(core_null_arg(inst, "fmi3SetFMUState", "FMUState (not a state of this FMU)"));
    STATUS(core_state_restore(inst, &state->state));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    Fmi3State* state;
    INSTANCE(instance);
    if (!FMUState) STATUS(core_null_arg(inst, "fmi3FreeFMUState", "FMUState"));
    if (!*FMUState) return fmi3OK;
    state = state_of(*FMUState);
    if (!state) STATUS(core_null_arg(inst, "fmi3FreeFMUState", "*FMUState (not a state of this FMU)"));
    state->magic = 0;
    free(state);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
    INSTANCE(instance);
    if (!state_of(FMUState)) STATUS(core_null_arg(inst, "fmi3SerializedFMUStateSize", "FMUState"));
    if (!size) STATUS(core_null_arg(inst, "fmi3SerializedFMUStateSize", "size"));
    *size = core_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    Fmi3State* state = state_of(FMUState);
    INSTANCE(instance);
    if (!state) STATUS(core_null_arg(inst, "fmi3SerializeFMUState", "FMUState"));
    STATUS(core_serialize(inst, &state->state, (unsigned char*)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState* FMUState) {
    Fmi3State* state;
    CoreState decoded;
    CoreStatus status;
    INSTANCE(instance);
    if (!FMUState) STATUS(core_null_arg(inst, "fmi3DeserializeFMUState", "FMUState"));
    status = core_deserialize(inst, (const unsigned char*)serializedState, size, &decoded);
    if (status != CORE_OK) STATUS(status);
    state = *FMUState ? state_of(*FMUState) : (Fmi3State*)calloc(1, sizeof(Fmi3State));
    if (!state) STATUS(core_null_arg(inst, "fmi3DeserializeFMUState", "*FMUState (not a state of this FMU)"));
    state->magic = FMI3_STATE_MAGIC;
    state->state = decoded;
    *FMUState = state;
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    INSTANCE(instance);
    ME_ONLY("fmi3GetDirectionalDerivative");
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        STATUS(core_unsupported(inst, "fmi3GetDirectionalDerivative with array variables (nSeed != nKnowns)"));
    STATUS(core_directional(inst, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    INSTANCE(instance); (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    STATUS(core_unsupported(inst, "fmi3GetAdjointDerivative (providesAdjointDerivatives=false)"));
}

/* ------------------------------------------------------------------ Model Exchange */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined,
                                    fmi3Float64* nextEventTime) {
    int next_defined;
    double next_time;
    CoreStatus status;
    INSTANCE(instance);
    ME_ONLY("fmi3UpdateDiscreteStates");
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        STATUS(core_null_arg(inst, "fmi3UpdateDiscreteStates", "an output flag"));
    status = core_new_discrete_states(inst, &next_defined, &next_time);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = next_defined ? fmi3True : fmi3False;
    *nextEventTime = next_time;
    STATUS(status);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    INSTANCE(instance); ME_ONLY("fmi3EnterContinuousTimeMode"); STATUS(core_enter_cont_mode(inst));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    INSTANCE(instance);
    (void)noSetFMUStatePriorToCurrentPoint;
    ME_ONLY("fmi3CompletedIntegratorStep");
    if (!enterEventMode || !terminateSimulation)
        STATUS(core_null_arg(inst, "fmi3CompletedIntegratorStep", "enterEventMode/terminateSimulation"));
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    STATUS(core_completed_step(inst));
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    INSTANCE(instance); ME_ONLY("fmi3SetTime"); STATUS(core_set_time(inst, time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) {
    INSTANCE(instance); ME_ONLY("fmi3SetContinuousStates"); STATUS(core_set_states(inst, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) {
    INSTANCE(instance); ME_ONLY("fmi3GetContinuousStateDerivatives");
    STATUS(core_get_derivatives(inst, derivatives, nContinuousStates));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    INSTANCE(instance); (void)eventIndicators; ME_ONLY("fmi3GetEventIndicators");
    STATUS(core_event_indicators(inst, nEventIndicators));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    INSTANCE(instance); ME_ONLY("fmi3GetContinuousStates"); STATUS(core_get_states(inst, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    INSTANCE(instance); ME_ONLY("fmi3GetNominalsOfContinuousStates");
    STATUS(core_get_nominals(inst, nominals, nContinuousStates));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    INSTANCE(instance);
    if (!nEventIndicators) STATUS(core_null_arg(inst, "fmi3GetNumberOfEventIndicators", "nEventIndicators"));
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    INSTANCE(instance);
    if (!nContinuousStates) STATUS(core_null_arg(inst, "fmi3GetNumberOfContinuousStates", "nContinuousStates"));
    *nContinuousStates = MODEL_NX;
    return fmi3OK;
}

/* ------------------------------------------------------------------ Co-Simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    INSTANCE(instance); STATUS(core_unsupported(inst, "fmi3EnterStepMode (hasEventMode=false)"));
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    INSTANCE(instance); (void)valueReferences; (void)orders; (void)values; (void)nValues;
    STATUS(core_no_variables(inst, "fmi3GetOutputDerivatives (maxOutputDerivativeOrder=0)", nValueReferences));
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* eventHandlingNeeded,
                      fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    CoreStatus status;
    INSTANCE(instance);
    (void)noSetFMUStatePriorToCurrentPoint;
    CS_ONLY("fmi3DoStep");
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        STATUS(core_null_arg(inst, "fmi3DoStep", "an output flag"));
    status = core_do_step(inst, currentCommunicationPoint, communicationStepSize);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->d.time;
    STATUS(status);
}
