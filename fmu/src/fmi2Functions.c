/* FMI 2.0 Co-Simulation glue shared by every model built with quadftc/plant/build.py.
 *
 * Follows the practices of modelica/Reference-FMUs (written independently): errors are statuses,
 * never aborts; every call is guarded by a mask of the states it is allowed in; an unknown or
 * wrongly typed value reference is logged and returns fmi2Error; time comes from an integer step
 * count. The model (model.c) supplies only the physics through the hooks declared in model.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

#define ANY_STATE (StateStartAndEnd | StateInstantiated | StateInitializationMode | StateStepComplete | \
                   StateStepFailed | StateTerminated | StateError)
#define CAN_GET (StateInitializationMode | StateStepComplete | StateStepFailed | StateTerminated | StateError)
#define CAN_SET (StateInstantiated | StateInitializationMode | StateStepComplete)

/* Communication points closer than this fraction of the internal step to a grid point are taken
 * to be on it: absorbs the master's rounding (fmpy, libcosim's integer nanoseconds) without
 * ever producing a sliver substep. */
#define GRID_TOLERANCE 1e-6

static const char *state_name(ModelState s) {
    switch (s) {
    case StateStartAndEnd: return "StartAndEnd";
    case StateInstantiated: return "Instantiated";
    case StateInitializationMode: return "InitializationMode";
    case StateStepComplete: return "StepComplete";
    case StateStepFailed: return "StepFailed";
    case StateTerminated: return "Terminated";
    case StateError: return "Error";
    }
    return "unknown";
}

/* Format here and hand the environment the finished text as the format string with '%' doubled,
 * like Reference-FMUs: right for environments that printf the message (fmpy's proxy, libcosim)
 * and readable for those that print it as is. */
static void emit(const fmi2CallbackFunctions *cb, fmi2String instanceName, fmi2Status status, const char *category,
                 const char *fmt, va_list args) {
    char text[1024], escaped[2 * sizeof(text)];
    size_t i, j = 0;
    if (!cb || !cb->logger) return;
    vsnprintf(text, sizeof(text), fmt, args);
    for (i = 0; text[i] && j + 2 < sizeof(escaped); i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    cb->logger(cb->componentEnvironment, instanceName, status, category, escaped);
}

static void log_early(const fmi2CallbackFunctions *cb, fmi2String instanceName, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    emit(cb, instanceName, fmi2Error, "logStatusError", fmt, args);
    va_end(args);
}

void log_message(const ModelInstance *comp, fmi2Status status, const char *category, const char *fmt, ...) {
    va_list args;
    if (!comp) return;
    if (status < fmi2Error && !comp->loggingOn) return;
    va_start(args, fmt);
    emit(&comp->callbacks, comp->instanceName, status, category, fmt, args);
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

/* ---------------------------------------------------------------- inquire, logging */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (!allowed(comp, "fmi2SetDebugLogging", ANY_STATE)) return fmi2Error;
    for (i = 0; i < nCategories; i++) {
        if (!categories[i] || (strcmp(categories[i], "logStatusError") && strcmp(categories[i], "logAll"))) {
            LOG_ERROR(comp, "fmi2SetDebugLogging: unknown log category \"%s\".", categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    comp->loggingOn = loggingOn;
    return fmi2OK;
}

/* ---------------------------------------------------------------- life cycle */

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    ModelInstance *comp;
    size_t n;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (!instanceName || !instanceName[0]) instanceName = MODEL_IDENTIFIER;
    if (fmuType != fmi2CoSimulation) {
        log_early(functions, instanceName, "fmi2Instantiate: only Co-Simulation is supported.");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_early(functions, instanceName, "fmi2Instantiate: wrong GUID %s, expected %s.",
                  fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    comp = (ModelInstance *)functions->allocateMemory(1, sizeof(ModelInstance));
    if (!comp) return NULL;
    n = strlen(instanceName) + 1;
    comp->instanceName = (fmi2String)functions->allocateMemory(n, 1);
    if (!comp->instanceName) {
        functions->freeMemory(comp);
        return NULL;
    }
    memcpy((char *)comp->instanceName, instanceName, n);
    comp->callbacks = *functions;
    comp->loggingOn = loggingOn;
    set_start_values(comp);
    comp->state = StateInstantiated;
    return comp;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    fmi2CallbackFreeMemory freeMemory;
    if (!comp) return;
    freeMemory = comp->callbacks.freeMemory;
    freeMemory((void *)comp->instanceName);
    freeMemory(comp);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)toleranceDefined; /* fixed-step RK4: the internal step h is the accuracy knob */
    (void)tolerance;
    if (!allowed(comp, "fmi2SetupExperiment", StateInstantiated)) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        LOG_ERROR(comp, "fmi2SetupExperiment: invalid startTime %g / stopTime %g.", startTime, stopTime);
        return fmi2Error;
    }
    comp->startTime = startTime;
    comp->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2EnterInitializationMode", StateInstantiated)) return fmi2Error;
    comp->state = StateInitializationMode;
    comp->outputsDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    fmi2Status status;
    if (!allowed(comp, "fmi2ExitInitializationMode", StateInitializationMode)) return fmi2Error;
    status = model_initialize(comp);
    if (status > fmi2Warning) {
        comp->state = StateError;
        return status;
    }
    model_calculate_outputs(comp);
    comp->outputsDirty = 0;
    comp->nSteps = 0;
    comp->time = comp->startTime;
    comp->state = StateStepComplete;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2Terminate", StateStepComplete | StateStepFailed)) return fmi2Error;
    comp->state = StateTerminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2Reset", ANY_STATE & ~StateStartAndEnd)) return fmi2Error;
    set_start_values(comp);
    comp->state = StateInstantiated;
    return fmi2OK;
}

/* ---------------------------------------------------------------- getting and setting values */

static const char *type_name(int type) {
    return type == TYPE_REAL ? "Real" : type == TYPE_INTEGER ? "Integer" : "Boolean";
}

static fmi2Status refresh_outputs(ModelInstance *comp) {
    if (!comp->outputsDirty) return fmi2OK;
    if (comp->state == StateInitializationMode) {
        /* outputs in initialization mode show the initial state the current parameters imply */
        fmi2Status status = model_initialize(comp);
        if (status > fmi2Warning) return status;
    }
    model_calculate_outputs(comp);
    comp->outputsDirty = 0;
    return fmi2OK;
}

static fmi2Status get_values(ModelInstance *comp, const char *function, int type, const fmi2ValueReference vr[],
                             size_t nvr, double *out_real, fmi2Integer *out_int) {
    size_t i;
    if (!allowed(comp, function, CAN_GET)) return fmi2Error;
    if (nvr > 0 && (!vr || (!out_real && !out_int))) {
        LOG_ERROR(comp, "%s: NULL argument.", function);
        return fmi2Error;
    }
    if (nvr > 0 && refresh_outputs(comp) > fmi2Warning) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARIABLES || VARIABLES[vr[i]].type != type) {
            LOG_ERROR(comp, "Get %s is not allowed for value reference %u.", type_name(type), vr[i]);
            return fmi2Error;
        }
        if (out_real) out_real[i] = comp->v[vr[i]];
        else out_int[i] = (fmi2Integer)comp->v[vr[i]];
    }
    return fmi2OK;
}

static fmi2Status set_values(ModelInstance *comp, const char *function, int type, const fmi2ValueReference vr[],
                             size_t nvr, const fmi2Real *in_real, const fmi2Integer *in_int) {
    size_t i;
    if (!allowed(comp, function, CAN_SET)) return fmi2Error;
    if (nvr > 0 && (!vr || (!in_real && !in_int))) {
        LOG_ERROR(comp, "%s: NULL argument.", function);
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        const VariableInfo *var;
        int ok;
        if (vr[i] >= N_VARIABLES || VARIABLES[vr[i]].type != type) {
            LOG_ERROR(comp, "Set %s is not allowed for value reference %u.", type_name(type), vr[i]);
            return fmi2Error;
        }
        var = &VARIABLES[vr[i]];
        /* FMI 2.0 sec. 2.2.7: inputs any time before termination; fixed parameters only until
         * initialization ends; tunable ones also between steps; outputs never. */
        ok = (var->causality == CAUSALITY_INPUT) ||
             (var->causality == CAUSALITY_PARAMETER && var->variability == VARIABILITY_TUNABLE) ||
             (var->causality == CAUSALITY_PARAMETER && var->variability == VARIABILITY_FIXED &&
              (comp->state & (StateInstantiated | StateInitializationMode)));
        if (!ok) {
            LOG_ERROR(comp, "%s: variable %s (value reference %u) cannot be set in state %s.", function, var->name,
                      vr[i], state_name(comp->state));
            return fmi2Error;
        }
        if (in_real) comp->v[vr[i]] = in_real[i];
        else if (type == TYPE_BOOLEAN) comp->v[vr[i]] = in_int[i] ? 1.0 : 0.0;
        else comp->v[vr[i]] = (double)in_int[i];
    }
    if (nvr > 0) comp->outputsDirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return get_values((ModelInstance *)c, "fmi2GetReal", TYPE_REAL, vr, nvr, value, NULL);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_values((ModelInstance *)c, "fmi2GetInteger", TYPE_INTEGER, vr, nvr, NULL, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return get_values((ModelInstance *)c, "fmi2GetBoolean", TYPE_BOOLEAN, vr, nvr, NULL, value);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (!allowed(comp, "fmi2GetString", CAN_GET)) return fmi2Error;
    if (nvr > 0) { /* the models have no String variables */
        LOG_ERROR(comp, "Get String is not allowed for value reference %u.", vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_values((ModelInstance *)c, "fmi2SetReal", TYPE_REAL, vr, nvr, value, NULL);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_values((ModelInstance *)c, "fmi2SetInteger", TYPE_INTEGER, vr, nvr, NULL, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return set_values((ModelInstance *)c, "fmi2SetBoolean", TYPE_BOOLEAN, vr, nvr, NULL, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (!allowed(comp, "fmi2SetString", CAN_SET)) return fmi2Error;
    if (nvr > 0) {
        LOG_ERROR(comp, "Set String is not allowed for value reference %u.", vr ? vr[0] : 0u);
        return fmi2Error;
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- unsupported capabilities */

static fmi2Status unsupported(fmi2Component c, const char *function) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, function, ANY_STATE)) return fmi2Error;
    LOG_ERROR(comp, "%s is not supported by this FMU (see the capability flags in modelDescription.xml).", function);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n;
    return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)b; (void)n; (void)s;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dz[], fmi2Real dv[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dz; (void)dv;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

/* ---------------------------------------------------------------- stepping */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ModelInstance *comp = (ModelInstance *)c;
    double h, tol, tEnd;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(comp, "fmi2DoStep", StateStepComplete)) return fmi2Error;
    h = model_internal_step(comp);
    tol = GRID_TOLERANCE * h;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        LOG_ERROR(comp, "fmi2DoStep: communicationStepSize %g must be positive.", communicationStepSize);
        return fmi2Error;
    }
    if (fabs(currentCommunicationPoint - comp->time) > tol) {
        LOG_ERROR(comp, "fmi2DoStep: currentCommunicationPoint %.17g does not match the FMU time %.17g "
                  "(going back in time is not supported).", currentCommunicationPoint, comp->time);
        return fmi2Error;
    }
    tEnd = currentCommunicationPoint + communicationStepSize;
    for (;;) {
        /* time = startTime + n h on the grid, never accumulated (Reference-FMUs' rule) */
        double tNext = comp->startTime + (double)(comp->nSteps + 1) * h;
        double dt;
        int onGridEnd = tNext <= tEnd + tol;
        fmi2Status status;
        dt = onGridEnd ? tNext - comp->time : tEnd - comp->time;
        if (!onGridEnd && dt <= tol) break;
        status = model_step(comp, comp->time, dt);
        comp->outputsDirty = 1;
        if (status > fmi2Warning) {
            LOG_ERROR(comp, "fmi2DoStep: the model failed in the substep starting at t = %.17g.", comp->time);
            comp->state = StateError;
            return status;
        }
        if (onGridEnd) {
            comp->nSteps++;
            comp->time = comp->startTime + (double)comp->nSteps * h;
        } else {
            /* partial last substep: a communication step that is not a multiple of h ends off the
             * grid, exactly at the master's point; the next doStep completes the cell first */
            comp->time = tEnd;
            break;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus"); /* no asynchronous doStep: nothing is ever pending */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ModelInstance *comp = (ModelInstance *)c;
    if (s != fmi2LastSuccessfulTime) return unsupported(c, "fmi2GetRealStatus");
    if (!allowed(comp, "fmi2GetRealStatus", CAN_GET)) return fmi2Error;
    *value = comp->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ModelInstance *comp = (ModelInstance *)c;
    if (s != fmi2Terminated) return unsupported(c, "fmi2GetBooleanStatus");
    if (!allowed(comp, "fmi2GetBooleanStatus", CAN_GET)) return fmi2Error;
    *value = fmi2False; /* the model never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
