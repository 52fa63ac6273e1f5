/* FMI 3.0 Co-Simulation glue: the same models (model.h hooks, model.c physics) as fmi2Functions.c,
 * built by quadftc/plant/build.py when an FMI 3.0 FMU is asked for (`quadftc fmu build --fmi 3`).
 *
 * The model sees the ModelInstance of model.h, whatever the FMI version; its status type is
 * fmi2Status (the FMI 2.0 and 3.0 status codes are the same numbers). This glue keeps what
 * FMI 3.0 adds (the instance environment and its log callback) in an Instance3 around it, with
 * the ModelInstance first so that either pointer is the other. State masks, value checks and the
 * time grid follow fmi2Functions.c, so both FMUs step the model identically: the same doubles.
 * Float64 <-> Real, Int32 <-> Integer, Boolean <-> Boolean; the models have no other types.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

#define ANY_STATE (StateStartAndEnd | StateInstantiated | StateInitializationMode | StateStepComplete | \
                   StateStepFailed | StateTerminated | StateError)
#define CAN_GET (StateInitializationMode | StateStepComplete | StateStepFailed | StateTerminated | StateError)
#define CAN_SET (StateInstantiated | StateInitializationMode | StateStepComplete)
#define GRID_TOLERANCE 1e-6 /* as in fmi2Functions.c */
/* FMI 3.0's independent variable: the value reference after the table's (fmu_gen.py) */
#define VR_TIME N_VARIABLES

typedef struct {
    ModelInstance m; /* first: a ModelInstance* and an Instance3* are the same address */
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logMessage;
    char *name;
} Instance3;

static const char *state_name(ModelState s) {
    switch (s) {
    case StateStartAndEnd: return "StartAndEnd";
    case StateInstantiated: return "Instantiated";
    case StateInitializationMode: return "InitializationMode";
    case StateStepComplete: return "StepMode";
    case StateStepFailed: return "StepFailed";
    case StateTerminated: return "Terminated";
    case StateError: return "Error";
    }
    return "unknown";
}

/* FMI 3.0 hands the environment finished text (no printf formatting on its side). */
static void emit(fmi3LogMessageCallback cb, fmi3InstanceEnvironment env, fmi3Status status, const char *category,
                 const char *fmt, va_list args) {
    char text[1024];
    if (!cb) return;
    vsnprintf(text, sizeof(text), fmt, args);
    cb(env, status, category, text);
}

static void log_early(fmi3LogMessageCallback cb, fmi3InstanceEnvironment env, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    emit(cb, env, fmi3Error, "logStatusError", fmt, args);
    va_end(args);
}

void log_message(const ModelInstance *comp, fmi2Status status, const char *category, const char *fmt, ...) {
    const Instance3 *inst = (const Instance3 *)comp;
    va_list args;
    if (!comp) return;
    if (status < fmi2Error && !comp->loggingOn) return;
    va_start(args, fmt);
    emit(inst->logMessage, inst->environment, (fmi3Status)status, category, fmt, args);
    va_end(args);
}

#define LOG_ERROR(comp, ...) log_message((comp), fmi2Error, "logStatusError", __VA_ARGS__)

static int allowed(ModelInstance *comp, const char *function, int mask) {
    if (!comp) return 0;
    if (!(comp->state & mask)) {
        LOG_ERROR(comp, "%s is not allowed in state %s.", function, state_name(comp->state));
        return 0;
    }
    return 1;
}

static void set_start_values(ModelInstance *comp) {
    int i;
    for (i = 0; i < N_VARIABLES; i++) comp->v[i] = VARIABLES[i].start;
    memset(&comp->data, 0, sizeof(comp->data));
    comp->startTime = 0.0;
    comp->time = 0.0;
    comp->nSteps = 0;
    comp->outputsDirty = 1;
}

static fmi3Status unsupported(fmi3Instance instance, const char *function) {
    ModelInstance *comp = (ModelInstance *)instance;
    if (!allowed(comp, function, ANY_STATE)) return fmi3Error;
    LOG_ERROR(comp, "%s is not supported by this FMU (see the capability flags in modelDescription.xml).", function);
    return fmi3Error;
}

/* ---------------------------------------------------------------- inquire, logging */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ModelInstance *comp = (ModelInstance *)instance;
    size_t i;
    if (!allowed(comp, "fmi3SetDebugLogging", ANY_STATE)) return fmi3Error;
    for (i = 0; i < nCategories; i++) {
        if (!categories[i] || (strcmp(categories[i], "logStatusError") && strcmp(categories[i], "logAll"))) {
            LOG_ERROR(comp, "fmi3SetDebugLogging: unknown log category \"%s\".", categories[i] ? categories[i] : "(null)");
            return fmi3Error;
        }
    }
    comp->loggingOn = loggingOn;
    return fmi3OK;
}

/* ---------------------------------------------------------------- life cycle */

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance3 *inst;
    size_t n;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* never returns early: it has no events */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instanceName || !instanceName[0]) instanceName = MODEL_IDENTIFIER;
    if (eventModeUsed) {
        log_early(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: the FMU has no event mode.");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        log_early(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: no intermediate updates.");
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        log_early(logMessage, instanceEnvironment, "fmi3InstantiateCoSimulation: wrong instantiation token %s, "
                  "expected %s.", instantiationToken ? instantiationToken : "(null)", MODEL_GUID);
        return NULL;
    }
    inst = (Instance3 *)calloc(1, sizeof(Instance3));
    if (!inst) return NULL;
    n = strlen(instanceName) + 1;
    inst->name = (char *)malloc(n);
    if (!inst->name) {
        free(inst);
        return NULL;
    }
    memcpy(inst->name, instanceName, n);
    inst->m.instanceName = inst->name;
    inst->environment = instanceEnvironment;
    inst->logMessage = logMessage;
    inst->m.loggingOn = loggingOn;
    set_start_values(&inst->m);
    inst->m.state = StateInstantiated;
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    log_early(logMessage, instanceEnvironment, "fmi3InstantiateModelExchange: only Co-Simulation is supported.");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    log_early(logMessage, instanceEnvironment, "fmi3InstantiateScheduledExecution: only Co-Simulation is supported.");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance3 *inst = (Instance3 *)instance;
    if (!inst) return;
    free(inst->name);
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ModelInstance *comp = (ModelInstance *)instance;
    (void)toleranceDefined; /* fixed-step RK4: the internal step h is the accuracy knob */
    (void)tolerance;
    if (!allowed(comp, "fmi3EnterInitializationMode", StateInstantiated)) return fmi3Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        LOG_ERROR(comp, "fmi3EnterInitializationMode: invalid startTime %g / stopTime %g.", startTime, stopTime);
        return fmi3Error;
    }
    comp->startTime = startTime;
    comp->time = startTime;
    comp->state = StateInitializationMode;
    comp->outputsDirty = 1;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ModelInstance *comp = (ModelInstance *)instance;
    fmi2Status status;
    if (!allowed(comp, "fmi3ExitInitializationMode", StateInitializationMode)) return fmi3Error;
    status = model_initialize(comp);
    if (status > fmi2Warning) {
        comp->state = StateError;
        return (fmi3Status)status;
    }
    model_calculate_outputs(comp);
    comp->outputsDirty = 0;
    comp->nSteps = 0;
    comp->time = comp->startTime;
    comp->state = StateStepComplete; /* Step Mode: eventModeUsed is always false here */
    return (fmi3Status)status;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterEventMode"); }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ModelInstance *comp = (ModelInstance *)instance;
    if (!allowed(comp, "fmi3Terminate", StateStepComplete | StateStepFailed)) return fmi3Error;
    comp->state = StateTerminated;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    ModelInstance *comp = (ModelInstance *)instance;
    if (!allowed(comp, "fmi3Reset", ANY_STATE & ~StateStartAndEnd)) return fmi3Error;
    set_start_values(comp);
    comp->state = StateInstantiated;
    return fmi3OK;
}

/* ---------------------------------------------------------------- getting and setting values */

static const char *type_name(int type) {
    return type == TYPE_REAL ? "Float64" : type == TYPE_INTEGER ? "Int32" : "Boolean";
}

static fmi3Status refresh_outputs(ModelInstance *comp) {
    if (!comp->outputsDirty) return fmi3OK;
    if (comp->state == StateInitializationMode) {
        fmi2Status status = model_initialize(comp);
        if (status > fmi2Warning) return (fmi3Status)status;
    }
    model_calculate_outputs(comp);
    comp->outputsDirty = 0;
    return fmi3OK;
}

/* One value per (scalar) variable: nValues must equal nValueReferences. */
static int counts_match(ModelInstance *comp, const char *function, size_t nvr, size_t nValues) {
    if (nValues != nvr) {
        LOG_ERROR(comp, "%s: %u values for %u value references (the variables are scalars).", function,
                  (unsigned)nValues, (unsigned)nvr);
        return 0;
    }
    return 1;
}

static fmi3Status get_values(ModelInstance *comp, const char *function, int type, const fmi3ValueReference vr[],
                             size_t nvr, size_t nValues, double *out_real, fmi3Int32 *out_int, fmi3Boolean *out_bool) {
    size_t i;
    if (!allowed(comp, function, CAN_GET) || !counts_match(comp, function, nvr, nValues)) return fmi3Error;
    if (nvr > 0 && (!vr || (!out_real && !out_int && !out_bool))) {
        LOG_ERROR(comp, "%s: NULL argument.", function);
        return fmi3Error;
    }
    if (nvr > 0 && refresh_outputs(comp) > fmi3Warning) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == VR_TIME && out_real) {
            out_real[i] = comp->time;
            continue;
        }
        if (vr[i] >= N_VARIABLES || VARIABLES[vr[i]].type != type) {
            LOG_ERROR(comp, "Get %s is not allowed for value reference %u.", type_name(type), vr[i]);
            return fmi3Error;
        }
        if (out_real) out_real[i] = comp->v[vr[i]];
        else if (out_int) out_int[i] = (fmi3Int32)comp->v[vr[i]];
        else out_bool[i] = comp->v[vr[i]] != 0.0;
    }
    return fmi3OK;
}

static fmi3Status set_values(ModelInstance *comp, const char *function, int type, const fmi3ValueReference vr[],
                             size_t nvr, size_t nValues, const double *in_real, const fmi3Int32 *in_int,
                             const fmi3Boolean *in_bool) {
    size_t i;
    if (!allowed(comp, function, CAN_SET) || !counts_match(comp, function, nvr, nValues)) return fmi3Error;
    if (nvr > 0 && (!vr || (!in_real && !in_int && !in_bool))) {
        LOG_ERROR(comp, "%s: NULL argument.", function);
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        const VariableInfo *var;
        int ok;
        if (vr[i] >= N_VARIABLES || VARIABLES[vr[i]].type != type) {
            LOG_ERROR(comp, "Set %s is not allowed for value reference %u.", type_name(type), vr[i]);
            return fmi3Error;
        }
        var = &VARIABLES[vr[i]];
        /* inputs any time before termination; fixed parameters only until initialization ends;
         * tunable ones also between steps; outputs never (as the FMI 2.0 glue) */
        ok = (var->causality == CAUSALITY_INPUT) ||
             (var->causality == CAUSALITY_PARAMETER && var->variability == VARIABILITY_TUNABLE) ||
             (var->causality == CAUSALITY_PARAMETER && var->variability == VARIABILITY_FIXED &&
              (comp->state & (StateInstantiated | StateInitializationMode)));
        if (!ok) {
            LOG_ERROR(comp, "%s: variable %s (value reference %u) cannot be set in state %s.", function, var->name,
                      vr[i], state_name(comp->state));
            return fmi3Error;
        }
        if (in_real) comp->v[vr[i]] = in_real[i];
        else if (in_int) comp->v[vr[i]] = (double)in_int[i];
        else comp->v[vr[i]] = in_bool[i] ? 1.0 : 0.0;
    }
    if (nvr > 0) comp->outputsDirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    return get_values((ModelInstance *)instance, "fmi3GetFloat64", TYPE_REAL, vr, nvr, nValues, values, NULL, NULL);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    return get_values((ModelInstance *)instance, "fmi3GetInt32", TYPE_INTEGER, vr, nvr, nValues, NULL, values, NULL);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    return get_values((ModelInstance *)instance, "fmi3GetBoolean", TYPE_BOOLEAN, vr, nvr, nValues, NULL, NULL, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    return set_values((ModelInstance *)instance, "fmi3SetFloat64", TYPE_REAL, vr, nvr, nValues, values, NULL, NULL);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    return set_values((ModelInstance *)instance, "fmi3SetInt32", TYPE_INTEGER, vr, nvr, nValues, NULL, values, NULL);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    return set_values((ModelInstance *)instance, "fmi3SetBoolean", TYPE_BOOLEAN, vr, nvr, nValues, NULL, NULL, values);
}

/* The types the models do not use: any value reference is the wrong type. */
static fmi3Status no_such_type(fmi3Instance instance, const char *function, const char *type, int mask,
                               const fmi3ValueReference vr[], size_t nvr) {
    ModelInstance *comp = (ModelInstance *)instance;
    if (!allowed(comp, function, mask)) return fmi3Error;
    if (nvr > 0) {
        LOG_ERROR(comp, "%s %s is not allowed for value reference %u.", mask == CAN_GET ? "Get" : "Set", type,
                  vr ? vr[0] : 0u);
        return fmi3Error;
    }
    return fmi3OK;
}

#define NO_SUCH_TYPE(Name, T)                                                                                    \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[],      \
                             size_t nValues) {                                                                   \
        (void)values; (void)nValues;                                                                             \
        return no_such_type(instance, "fmi3Get" #Name, #Name, CAN_GET, vr, nvr);                                 \
    }                                                                                                            \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const T values[], \
                             size_t nValues) {                                                                   \
        (void)values; (void)nValues;                                                                             \
        return no_such_type(instance, "fmi3Set" #Name, #Name, CAN_SET, vr, nvr);                                 \
    }

NO_SUCH_TYPE(Float32, fmi3Float32)
NO_SUCH_TYPE(Int8, fmi3Int8)
NO_SUCH_TYPE(UInt8, fmi3UInt8)
NO_SUCH_TYPE(Int16, fmi3Int16)
NO_SUCH_TYPE(UInt16, fmi3UInt16)
NO_SUCH_TYPE(UInt32, fmi3UInt32)
NO_SUCH_TYPE(Int64, fmi3Int64)
NO_SUCH_TYPE(UInt64, fmi3UInt64)
NO_SUCH_TYPE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, "fmi3GetBinary", "Binary", CAN_GET, vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return no_such_type(instance, "fmi3SetBinary", "Binary", CAN_SET, vr, nvr);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)values;
    return no_such_type(instance, "fmi3GetClock", "Clock", CAN_GET, vr, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)values;
    return no_such_type(instance, "fmi3SetClock", "Clock", CAN_SET, vr, nvr);
}

/* ---------------------------------------------------------------- unsupported capabilities */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *s) { (void)s; return unsupported(instance, "fmi3GetFMUState"); }
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState s) { (void)s; return unsupported(instance, "fmi3SetFMUState"); }
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *s) { (void)s; return unsupported(instance, "fmi3FreeFMUState"); }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState s, size_t *size) {
    (void)s; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState s, fmi3Byte b[], size_t size) {
    (void)s; (void)b; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte b[], size_t size, fmi3FMUState *s) {
    (void)b; (void)size; (void)s;
    return unsupported(instance, "fmi3DeserializeFMUState");
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return unsupported(instance, "fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { return unsupported(instance, "fmi3EvaluateDiscreteStates"); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates");
}

/* Model Exchange and Scheduled Execution: not provided (no <ModelExchange>, no <ScheduledExecution>). */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterContinuousTimeMode"); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep");
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { (void)time; return unsupported(instance, "fmi3SetTime"); }
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    (void)x; (void)nx;
    return unsupported(instance, "fmi3SetContinuousStates");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    (void)dx; (void)nx;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    (void)z; (void)nz;
    return unsupported(instance, "fmi3GetEventIndicators");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    (void)x; (void)nx;
    return unsupported(instance, "fmi3GetContinuousStates");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    (void)nominals; (void)nx;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nz) {
    (void)nz;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators");
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nx) {
    (void)nx;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates");
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterStepMode"); }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}

/* ---------------------------------------------------------------- stepping */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    ModelInstance *comp = (ModelInstance *)instance;
    double h, tol, tEnd;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(comp, "fmi3DoStep", StateStepComplete)) return fmi3Error;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    h = model_internal_step(comp);
    tol = GRID_TOLERANCE * h;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        LOG_ERROR(comp, "fmi3DoStep: communicationStepSize %g must be positive.", communicationStepSize);
        return fmi3Error;
    }
    if (fabs(currentCommunicationPoint - comp->time) > tol) {
        LOG_ERROR(comp, "fmi3DoStep: currentCommunicationPoint %.17g does not match the FMU time %.17g "
                  "(going back in time is not supported).", currentCommunicationPoint, comp->time);
        return fmi3Error;
    }
    tEnd = currentCommunicationPoint + communicationStepSize;
    for (;;) {
        /* time = startTime + n h on the grid, never accumulated; a partial last substep ends at the
         * master's point and the next doStep completes the cell (as fmi2DoStep) */
        double tNext = comp->startTime + (double)(comp->nSteps + 1) * h;
        int onGridEnd = tNext <= tEnd + tol;
        double dt = onGridEnd ? tNext - comp->time : tEnd - comp->time;
        fmi2Status status;
        if (!onGridEnd && dt <= tol) break;
        status = model_step(comp, comp->time, dt);
        comp->outputsDirty = 1;
        if (status > fmi2Warning) {
            LOG_ERROR(comp, "fmi3DoStep: the model failed in the substep starting at t = %.17g.", comp->time);
            comp->state = StateError;
            if (lastSuccessfulTime) *lastSuccessfulTime = comp->time;
            return (fmi3Status)status;
        }
        if (onGridEnd) {
            comp->nSteps++;
            comp->time = comp->startTime + (double)comp->nSteps * h;
        } else {
            comp->time = tEnd;
            break;
        }
    }
    if (lastSuccessfulTime) *lastSuccessfulTime = comp->time;
    return fmi3OK;
}
