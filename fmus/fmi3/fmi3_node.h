/*
 * fmi3_node.h - the FMI 3.0 co-simulation glue shared by the project's network (FMI-LS-BUS) FMUs.
 *
 * fmi3_node.c holds the FMI state machine (instantiated, initialization, step and event mode, terminated),
 * checks every call against it and against the fixed communication step, and forwards to the node's
 * behaviour, the App_* functions below, which each FMU implements in its own App.c (the controller vECU,
 * the plant, the policy vECU). The App never sees an FMI call it is not allowed to get in the current mode:
 * Binary and Clock variables are only passed on in Event Mode (outside it the glue refuses them with a
 * logged fmi3Error), values are passed one scalar at a time, and every refusal names the function, the
 * variable and the value.
 *
 * The App's build sets (e.g. in its config.h, included through FMI3_NODE_CONFIG):
 *   NODE_MODEL_IDENTIFIER      string, for messages
 *   NODE_INSTANTIATION_TOKEN   the instantiationToken of its modelDescription.xml
 *   NODE_STEP_SIZE             the fixed communication step [s] (fmi3DoStep refuses any other)
 */
#ifndef FMI3_NODE_H
#define FMI3_NODE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fmi3Functions.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct fmi3_node fmi3_node; /* the glue's instance (owns the App) */
typedef struct App App;             /* the node's behaviour, defined in its App.c */

/* ---- services of the glue for the App */
/* Log through the importer's callback (when logging is on, or always for warnings and errors). */
void fmi3_node_log(const fmi3_node *node, fmi3Status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
/* The resource folder of the FMU (native path ending in '/'; "" when the importer gave none). */
const char *fmi3_node_resources(const fmi3_node *node);

/* ---- the App's part (App.c) */
/* Create the App with its start values; every buffer it will use is allocated here (NULL: out of memory). */
App *App_Instantiate(fmi3_node *node);
void App_Free(App *app);
/* Back to the state after App_Instantiate. */
fmi3Status App_Reset(App *app);
/* Parameters are fixed from here on: check them, load resources, set up. */
fmi3Status App_ExitInitializationMode(App *app);
/* One communication step [t, t + h); *tx_pending = the Tx clock ticks at its end. No allocation. */
fmi3Status App_DoStep(App *app, double t, double h, bool *tx_pending);
/* Event Mode: process what was received (an active Rx clock). */
fmi3Status App_UpdateDiscreteStates(App *app);
/* Leaving Event Mode for Step Mode (what was sent has been read). */
void App_EnterStepMode(App *app);

/* Scalars by value reference: fmi3OK, or fmi3Error after logging why (unknown reference, wrong causality,
 * a value out of range or not finite: nothing changed). */
fmi3Status App_GetFloat64(App *app, fmi3ValueReference vr, double *value);
fmi3Status App_SetFloat64(App *app, fmi3ValueReference vr, double value);
fmi3Status App_GetInt32(App *app, fmi3ValueReference vr, int32_t *value);
fmi3Status App_SetInt32(App *app, fmi3ValueReference vr, int32_t value);
fmi3Status App_GetUInt32(App *app, fmi3ValueReference vr, uint32_t *value);
fmi3Status App_GetBoolean(App *app, fmi3ValueReference vr, bool *value);
fmi3Status App_GetString(App *app, fmi3ValueReference vr, const char **value);
fmi3Status App_SetString(App *app, fmi3ValueReference vr, const char *value);
/* Event Mode only (the glue checks that). A clocked Binary whose clock is not active is refused by the App. */
fmi3Status App_SetBinary(App *app, fmi3ValueReference vr, const uint8_t *value, size_t size);
fmi3Status App_GetBinary(App *app, fmi3ValueReference vr, const uint8_t **value, size_t *size);
fmi3Status App_SetClock(App *app, fmi3ValueReference vr, bool active);
/* Reading an output clock resets it (it is active once per activation). */
fmi3Status App_GetClock(App *app, fmi3ValueReference vr, bool *active);

#ifdef __cplusplus
}
#endif
#endif
