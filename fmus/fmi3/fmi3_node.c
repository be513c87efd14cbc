/*
 * fmi3_node.c - FMI 3.0 co-simulation state machine for the project's network FMUs (see fmi3_node.h).
 *
 * Model Exchange and Scheduled Execution are not offered (instantiation returns NULL with a message);
 * derivatives, FMU states and configuration mode answer fmi3Error. A call in the wrong mode answers
 * fmi3Error with a message and changes nothing, so that an importer's mistake never corrupts the node.
 */
#include "fmi3_node.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef FMI3_NODE_CONFIG
#include FMI3_NODE_CONFIG
#endif
#ifndef NODE_MODEL_IDENTIFIER
#error "NODE_MODEL_IDENTIFIER not set (the App's config.h, -DFMI3_NODE_CONFIG=...)"
#endif
#ifndef NODE_INSTANTIATION_TOKEN
#error "NODE_INSTANTIATION_TOKEN not set"
#endif
#ifndef NODE_STEP_SIZE
#error "NODE_STEP_SIZE not set"
#endif

#define RESOURCE_PATH_MAX 4096

typedef enum {
    MODE_INSTANTIATED,
    MODE_INITIALIZATION,
    MODE_EVENT,
    MODE_STEP,
    MODE_TERMINATED
} node_mode;

static const char *mode_name[] = {"Instantiated", "Initialization Mode", "Event Mode", "Step Mode", "Terminated"};

struct fmi3_node {
    App *app;
    node_mode mode;
    bool logging;
    bool event_mode_used;
    double time;
    char name[128];
    char resources[RESOURCE_PATH_MAX];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
};

void fmi3_node_log(const fmi3_node *node, fmi3Status status, const char *fmt, ...) {
    if (!node || !node->log) return;
    if (!node->logging && status < fmi3Warning) return;
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof(msg), fmt, ap);
    va_end(ap);
    const char *category = status >= fmi3Error ? "logStatusError" : status == fmi3Warning ? "logStatusWarning"
                                                                                          : "logEvents";
    node->log(node->env, status, category, msg);
}

const char *fmi3_node_resources(const fmi3_node *node) { return node ? node->resources : ""; }

/* the call is allowed in the node's mode: else logged and false */
static bool allowed(fmi3_node *n, const char *fn, unsigned modes) {
    if (!n) return false;
    if (modes & (1u << n->mode)) return true;
    fmi3_node_log(n, fmi3Error, "%s: not allowed in %s", fn, mode_name[n->mode]);
    return false;
}
#define M(x) (1u << (x))
#define ANY_MODE (M(MODE_INSTANTIATED) | M(MODE_INITIALIZATION) | M(MODE_EVENT) | M(MODE_STEP) | M(MODE_TERMINATED))
#define GET_MODES (M(MODE_INITIALIZATION) | M(MODE_EVENT) | M(MODE_STEP) | M(MODE_TERMINATED))
#define SET_MODES (M(MODE_INSTANTIATED) | M(MODE_INITIALIZATION) | M(MODE_EVENT) | M(MODE_STEP))

static fmi3Status unsupported(fmi3Instance instance, const char *fn) {
    fmi3_node_log((fmi3_node *)instance, fmi3Error, "%s: not supported by %s", fn, NODE_MODEL_IDENTIFIER);
    return fmi3Error;
}

/* ------------------------------------------------------------------ inquire, logging, instantiation */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories;
    (void)categories;
    fmi3_node *n = (fmi3_node *)instance;
    if (!n) return fmi3Error;
    n->logging = loggingOn;
    return fmi3OK;
}

/* resourcePath is a native path in FMI 3.0; a file URI (some importers) is accepted too */
static void set_resources(fmi3_node *n, const char *path) {
    n->resources[0] = '\0';
    if (!path) return;
    if (strncmp(path, "file://", 7) == 0) path += 7;
    size_t len = strlen(path);
    if (len + 2 > sizeof(n->resources)) return;
    memcpy(n->resources, path, len + 1);
    if (len && n->resources[len - 1] != '/') {
        n->resources[len] = '/';
        n->resources[len + 1] = '\0';
    }
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   NODE_MODEL_IDENTIFIER " offers Co-Simulation only, not Model Exchange");
    (void)instanceName;
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, NODE_INSTANTIATION_TOKEN) != 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "instantiationToken does not match the one of " NODE_MODEL_IDENTIFIER
                       " (" NODE_INSTANTIATION_TOKEN ")");
        return NULL;
    }
    fmi3_node *n = (fmi3_node *)calloc(1, sizeof(fmi3_node));
    if (!n) return NULL;
    n->log = logMessage;
    n->env = instanceEnvironment;
    n->logging = loggingOn;
    n->event_mode_used = eventModeUsed;
    snprintf(n->name, sizeof(n->name), "%s", instanceName ? instanceName : NODE_MODEL_IDENTIFIER);
    set_resources(n, resourcePath);
    n->mode = MODE_INSTANTIATED;
    n->app = App_Instantiate(n);
    if (!n->app) {
        fmi3_node_log(n, fmi3Error, "%s: out of memory", NODE_MODEL_IDENTIFIER);
        free(n);
        return NULL;
    }
    return n;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   NODE_MODEL_IDENTIFIER " offers Co-Simulation only, not Scheduled Execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!n) return;
    App_Free(n->app);
    free(n);
}

/* ------------------------------------------------------------------ modes */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3EnterInitializationMode", M(MODE_INSTANTIATED))) return fmi3Error;
    if (!isfinite(startTime)) {
        fmi3_node_log(n, fmi3Error, "fmi3EnterInitializationMode: startTime %g is not finite", startTime);
        return fmi3Error;
    }
    n->time = startTime;
    n->mode = MODE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3ExitInitializationMode", M(MODE_INITIALIZATION))) return fmi3Error;
    fmi3Status st = App_ExitInitializationMode(n->app);
    if (st >= fmi3Error) return st;  /* stays in Initialization Mode: a parameter can still be fixed */
    n->mode = n->event_mode_used ? MODE_EVENT : MODE_STEP;  /* FMI 3.0 section 4.2.3 */
    return st;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3EnterEventMode", M(MODE_STEP))) return fmi3Error;
    if (!n->event_mode_used) {
        fmi3_node_log(n, fmi3Error, "fmi3EnterEventMode: instantiated with eventModeUsed = false");
        return fmi3Error;
    }
    n->mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3EnterStepMode", M(MODE_EVENT))) return fmi3Error;
    App_EnterStepMode(n->app);
    n->mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3UpdateDiscreteStates", M(MODE_EVENT))) return fmi3Error;
    fmi3Status st = App_UpdateDiscreteStates(n->app);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return st;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3Terminate", M(MODE_EVENT) | M(MODE_STEP))) return fmi3Error;
    n->mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3Reset", ANY_MODE)) return fmi3Error;
    fmi3Status st = App_Reset(n->app);
    n->mode = MODE_INSTANTIATED;
    n->time = 0.0;
    return st;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3DoStep", M(MODE_STEP))) return fmi3Error;
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (!isfinite(t) || fabs(t - n->time) > 1e-9 * (1.0 + fabs(t))) {
        fmi3_node_log(n, fmi3Error, "fmi3DoStep: currentCommunicationPoint %.17g is not the FMU's time %.17g", t,
                      n->time);
        return fmi3Error;
    }
    if (!(fabs(h - NODE_STEP_SIZE) <= 1e-9)) {
        fmi3_node_log(n, fmi3Error, "fmi3DoStep: communicationStepSize %.17g; %s runs a fixed step of %g s",
                      h, NODE_MODEL_IDENTIFIER, (double)NODE_STEP_SIZE);
        return fmi3Error;
    }
    bool tx = false;
    fmi3Status st = App_DoStep(n->app, t, h, &tx);
    if (st >= fmi3Error) return st;
    n->time = t + h;
    if (eventHandlingNeeded) *eventHandlingNeeded = tx && n->event_mode_used;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = n->time;
    return st;
}

/* ------------------------------------------------------------------ getters and setters */

#define CHECK_ARRAYS(fn)                                                                            \
    if (nValueReferences && (!valueReferences || !values)) {                                        \
        fmi3_node_log(n, fmi3Error, "%s: NULL array", fn);                                          \
        return fmi3Error;                                                                           \
    }                                                                                               \
    if (nValues != nValueReferences) {                                                              \
        fmi3_node_log(n, fmi3Error, "%s: %zu values for %zu scalar variables", fn, nValues,          \
                      nValueReferences);                                                            \
        return fmi3Error;                                                                           \
    }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3GetFloat64", GET_MODES)) return fmi3Error;
    CHECK_ARRAYS("fmi3GetFloat64")
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_GetFloat64(n->app, valueReferences[i], &values[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3SetFloat64", SET_MODES)) return fmi3Error;
    CHECK_ARRAYS("fmi3SetFloat64")
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_SetFloat64(n->app, valueReferences[i], values[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3GetInt32", GET_MODES)) return fmi3Error;
    CHECK_ARRAYS("fmi3GetInt32")
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_GetInt32(n->app, valueReferences[i], &values[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3SetInt32", SET_MODES)) return fmi3Error;
    CHECK_ARRAYS("fmi3SetInt32")
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_SetInt32(n->app, valueReferences[i], values[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3UInt32 values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3GetUInt32", GET_MODES)) return fmi3Error;
    CHECK_ARRAYS("fmi3GetUInt32")
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_GetUInt32(n->app, valueReferences[i], &values[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3GetBoolean", GET_MODES)) return fmi3Error;
    CHECK_ARRAYS("fmi3GetBoolean")
    for (size_t i = 0; i < nValueReferences; i++) {
        bool v = false;
        if (App_GetBoolean(n->app, valueReferences[i], &v) >= fmi3Error) return fmi3Error;
        values[i] = v;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3String values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3GetString", GET_MODES)) return fmi3Error;
    CHECK_ARRAYS("fmi3GetString")
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_GetString(n->app, valueReferences[i], &values[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3SetString", M(MODE_INSTANTIATED) | M(MODE_INITIALIZATION))) return fmi3Error;
    CHECK_ARRAYS("fmi3SetString")
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_SetString(n->app, valueReferences[i], values[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3GetBinary (clocked: Event Mode only)", M(MODE_EVENT))) return fmi3Error;
    CHECK_ARRAYS("fmi3GetBinary")
    if (nValueReferences && !valueSizes) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_GetBinary(n->app, valueReferences[i], &values[i], &valueSizes[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3SetBinary (clocked: Event Mode only)", M(MODE_EVENT))) return fmi3Error;
    CHECK_ARRAYS("fmi3SetBinary")
    if (nValueReferences && !valueSizes) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_SetBinary(n->app, valueReferences[i], values[i], valueSizes[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3GetClock", M(MODE_EVENT))) return fmi3Error;
    if (nValueReferences && (!valueReferences || !values)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++) {
        bool v = false;
        if (App_GetClock(n->app, valueReferences[i], &v) >= fmi3Error) return fmi3Error;
        values[i] = v;
    }
    return fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    fmi3_node *n = (fmi3_node *)instance;
    if (!allowed(n, "fmi3SetClock", M(MODE_EVENT))) return fmi3Error;
    if (nValueReferences && (!valueReferences || !values)) return fmi3Error;
    for (size_t i = 0; i < nValueReferences; i++)
        if (App_SetClock(n->app, valueReferences[i], values[i]) >= fmi3Error) return fmi3Error;
    return fmi3OK;
}

/* ------------------------------------------------------------------ types the nodes do not have */

#define NO_VARIABLES(TYPE, CTYPE)                                                                              \
    fmi3Status fmi3Get##TYPE(fmi3Instance instance, const fmi3ValueReference valueReferences[],                \
                             size_t nValueReferences, CTYPE values[], size_t nValues) {                        \
        (void)valueReferences; (void)values; (void)nValues;                                                    \
        if (!nValueReferences) return fmi3OK;                                                                  \
        fmi3_node_log((fmi3_node *)instance, fmi3Error, "fmi3Get" #TYPE ": %s has no " #TYPE " variables",     \
                      NODE_MODEL_IDENTIFIER);                                                                  \
        return fmi3Error;                                                                                      \
    }                                                                                                          \
    fmi3Status fmi3Set##TYPE(fmi3Instance instance, const fmi3ValueReference valueReferences[],                \
                             size_t nValueReferences, const CTYPE values[], size_t nValues) {                  \
        (void)valueReferences; (void)values; (void)nValues;                                                    \
        if (!nValueReferences) return fmi3OK;                                                                  \
        fmi3_node_log((fmi3_node *)instance, fmi3Error, "fmi3Set" #TYPE ": %s has no " #TYPE " variables",     \
                      NODE_MODEL_IDENTIFIER);                                                                  \
        return fmi3Error;                                                                                      \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)

fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3UInt32 values[], size_t nValues) {
    (void)valueReferences; (void)values; (void)nValues;
    if (!nValueReferences) return fmi3OK;
    return unsupported(instance, "fmi3SetUInt32 (the UInt32 variables are outputs)");
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    (void)valueReferences; (void)values; (void)nValues;
    if (!nValueReferences) return fmi3OK;
    return unsupported(instance, "fmi3SetBoolean (the Boolean variables are outputs)");
}

/* ------------------------------------------------------------------ not offered */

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
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)FMUState;
    return unsupported(instance, "fmi3GetFMUState");
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    (void)FMUState;
    return unsupported(instance, "fmi3SetFMUState");
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)FMUState;
    return unsupported(instance, "fmi3FreeFMUState");
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)FMUState; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    (void)FMUState; (void)serializedState; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    (void)serializedState; (void)size; (void)FMUState;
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
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode");
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal (the clocks are triggered)");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction (the clocks are triggered)");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates (Model Exchange)");
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterContinuousTimeMode (Model Exchange)");
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep (Model Exchange)");
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return unsupported(instance, "fmi3SetTime (Model Exchange)");
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates (Model Exchange)");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives (Model Exchange)");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators (Model Exchange)");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates (Model Exchange)");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates (Model Exchange)");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    if (nEventIndicators) *nEventIndicators = 0;
    return instance ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    if (nContinuousStates) *nContinuousStates = 0;
    return instance ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition (Scheduled Execution)");
}
