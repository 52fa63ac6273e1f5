/* The contract between the shared FMI 2.0 Co-Simulation glue (fmi2Functions.c) and one model.
 *
 * Layout after Reference-FMUs: the glue owns the FMI state machine, logging, value storage and
 * the fixed-step time grid; a model (Quadrotor/model.c) writes physics only. The variable table
 * (value references, start values, causality) is generated from quadftc/plant/fmu_vars.py into
 * variables.h at build time, so the C code and modelDescription.xml cannot disagree.
 *
 * All sources are flattened into the FMU's sources/ folder; include by bare file name.
 */
#ifndef QUADFTC_MODEL_H
#define QUADFTC_MODEL_H

#include "fmi2Functions.h"
#include "variables.h" /* generated: MODEL_IDENTIFIER, MODEL_GUID, N_VARIABLES, vr_* enum, VARIABLES[] */
#include "config.h"    /* per model: ModelData */

typedef enum {
    StateStartAndEnd = 1 << 0,
    StateInstantiated = 1 << 1,
    StateInitializationMode = 1 << 2,
    StateStepComplete = 1 << 3,
    StateStepFailed = 1 << 4,
    StateTerminated = 1 << 5,
    StateError = 1 << 6
} ModelState;

typedef struct {
    fmi2String instanceName;
    fmi2CallbackFunctions callbacks; /* a copy: the environment's struct may not outlive us */
    fmi2Boolean loggingOn;
    ModelState state;

    /* Every variable's value, indexed by value reference. Integer and Boolean variables are held
     * as doubles too (exact for the small values used) so get/set and reset stay generic. */
    double v[N_VARIABLES];

    /* Time grid: time = startTime + nSteps * h exactly while on the grid; after a partial last
     * substep (communication step not a multiple of h) time is the master's end point and the
     * next doStep first completes the grid cell, so the grid never drifts. */
    double startTime;
    double time;
    long long nSteps;
    int onGrid;

    int outputsDirty; /* an input or parameter changed since the outputs were last computed */
    ModelData data;
} ModelInstance;

/* ---- implemented by the model (model.c) ---- */

/* Validate parameters and set the initial state from them (called at fmi2ExitInitializationMode). */
fmi2Status model_initialize(ModelInstance *comp);

/* The model's fixed internal step [s] (read from its parameter). */
double model_internal_step(const ModelInstance *comp);

/* Advance the state by one (sub)step of length h [s] from time t [s], inputs held. */
fmi2Status model_step(ModelInstance *comp, double t, double h);

/* Compute the outputs from the state and the current inputs (outputs may feed through). */
void model_calculate_outputs(ModelInstance *comp);

/* ---- provided by the glue ---- */

/* printf-style; Error and Fatal are always logged, other statuses only with logging on. */
void log_message(const ModelInstance *comp, fmi2Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

#endif
