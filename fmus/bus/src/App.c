/*
 * App.c - the CAN bus-simulation FMU (FMI-LS-BUS, isBusSimulationFMU="true"): one CAN terminal per node,
 * for FMI tools that connect node FMUs but do not route a bus themselves (an SSP, a container FMU).
 *
 * The bus is the co-simulation master's (src/wmpc_fmi/can/vecu.py) as an FMU: an ideal CAN bus with no
 * transmission delay; classic frames and CAN FD frames (the 12-byte SecOC-secured messages; sent on as CAN FD
 * transmits with bit-rate switch by lsbus_terminal_send) alike. In Event Mode, the operations each node sent (the importer copies the node's
 * CAN.Tx_Data into the port's Rx_Data and ticks its Rx_Clock) are read by the port's lsbus_terminal (the walk,
 * the Format Error answer and the Rx queue of every node FMU); at fmi3UpdateDiscreteStates the frames of all
 * ports are arbitrated together (lower CAN ID first, a stable order within one ID: port order, then arrival)
 * and each port's Tx_Data gets, in that order, a CAN transmit of every frame another node sent and a CAN
 * confirm of each frame its own node sent; its Tx_Clock (a triggered output clock) ticks. What a node's
 * importer did not read before Step Mode stays and ticks again at the end of the next step.
 *
 * Nothing allocates after App_Instantiate.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"
#include "fmi3_node.h"
#include "lsbus_can.h"
#include "lsbus_terminal.h"

#define BUS_PENDING (LSBUS_TERMINAL_QUEUE * BUS_N_PORTS)

enum { M_RX_DATA = 0, M_RX_CLOCK = 1, M_TX_DATA = 2, M_TX_CLOCK = 3 };

typedef struct {
    int src; /* port of the node that sent it */
    lsbus_rx_frame f;
} bus_frame;

struct App {
    fmi3_node *node;
    lsbus_terminal port[BUS_N_PORTS];
    bus_frame pending[BUS_PENDING];
    double time;
    long routed, confirms;
};

static const char *const port_names[BUS_N_PORTS] = BUS_PORT_NAMES;

static void reset(App *app) {
    for (int p = 0; p < BUS_N_PORTS; p++) lsbus_terminal_reset(&app->port[p], app->node);
    app->time = 0.0;
    app->routed = app->confirms = 0;
}

App *App_Instantiate(fmi3_node *node) {
    App *app = (App *)calloc(1, sizeof(App));
    if (!app) return NULL;
    app->node = node;
    reset(app);
    return app;
}

void App_Free(App *app) { free(app); }

fmi3Status App_Reset(App *app) {
    reset(app);
    return fmi3OK;
}

fmi3Status App_ExitInitializationMode(App *app) {
    (void)app;
    return fmi3OK;
}

/* ------------------------------------------------------------------ routing */

/* a port about to get more operations: what its importer has read already goes first (as at Step Mode) */
static void drop_read(lsbus_terminal *t) {
    lsbus_buffer_consume(&t->tx, t->tx_read);
    t->tx_read = 0;
}

static void route(App *app) {
    int n = 0;
    for (int p = 0; p < BUS_N_PORTS; p++) {
        lsbus_terminal *t = &app->port[p];
        for (int q = 0; q < t->n_queue && n < BUS_PENDING; q++) {
            app->pending[n].src = p;
            app->pending[n].f = t->queue[q];
            n++;
        }
        t->n_queue = 0;
    }
    /* arbitration: insertion sort by CAN ID, stable (port order, then arrival, within one ID) */
    for (int i = 1; i < n; i++) {
        bus_frame x = app->pending[i];
        int j = i - 1;
        while (j >= 0 && app->pending[j].f.id > x.f.id) {
            app->pending[j + 1] = app->pending[j];
            j--;
        }
        app->pending[j + 1] = x;
    }
    for (int d = 0; d < BUS_N_PORTS; d++) {
        lsbus_terminal *t = &app->port[d];
        drop_read(t);
        for (int i = 0; i < n; i++) {
            const bus_frame *b = &app->pending[i];
            if (b->src == d) {
                if (lsbus_can_put_confirm(&t->tx, b->f.id) == 0) app->confirms++;
            } else if (lsbus_terminal_send(t, b->f.id, b->f.data, b->f.size) == 0) {
                app->routed++;
            }
        }
        /* a Format Error this update answered, or frames routed: the port's Tx_Clock ticks */
        t->tx_clock = t->tx_ticked = t->tx.size > 0;
    }
}

fmi3Status App_DoStep(App *app, double t, double h, bool *tx_pending) {
    /* the ideal bus has no delay: everything is routed in Event Mode; what no importer read ticks again */
    bool any = false;
    for (int p = 0; p < BUS_N_PORTS; p++) any = lsbus_terminal_end_step(&app->port[p]) || any;
    *tx_pending = any;
    app->time = t + h;
    return fmi3OK;
}

fmi3Status App_UpdateDiscreteStates(App *app) {
    for (int p = 0; p < BUS_N_PORTS; p++) {
        lsbus_terminal *t = &app->port[p];
        drop_read(t); /* a Format Error of this update goes after what the importer has read */
        lsbus_terminal_update(t);
    }
    route(app);
    return fmi3OK;
}

void App_EnterStepMode(App *app) {
    for (int p = 0; p < BUS_N_PORTS; p++) lsbus_terminal_enter_step_mode(&app->port[p]);
    int queued = 0;
    for (int p = 0; p < BUS_N_PORTS; p++) queued += app->port[p].n_queue;
    if (queued) route(app); /* Rx set without an update: delivered with the next step's tick */
    for (int p = 0; p < BUS_N_PORTS; p++) app->port[p].tx_clock = app->port[p].tx_ticked = false;
}

/* ------------------------------------------------------------------ variables */

#define UNKNOWN_VR(fn, vr)                                                                       \
    do {                                                                                         \
        fmi3_node_log(app->node, fmi3Error, "%s: no variable with valueReference %u of this type", \
                      fn, (unsigned)(vr));                                                       \
        return fmi3Error;                                                                        \
    } while (0)

/* port and member of a terminal variable; -1 when vr is not one */
static int port_of(fmi3ValueReference vr, int *member) {
    if (vr < VR_PORT0 || vr >= VR_PORT0 + 4 * BUS_N_PORTS) return -1;
    *member = (int)((vr - VR_PORT0) % 4);
    return (int)((vr - VR_PORT0) / 4);
}

static int32_t i32(long v) { return v > INT32_MAX ? INT32_MAX : (int32_t)v; }

fmi3Status App_GetFloat64(App *app, fmi3ValueReference vr, double *v) {
    if (vr != 0) UNKNOWN_VR("fmi3GetFloat64", vr);
    *v = app->time;
    return fmi3OK;
}

fmi3Status App_SetFloat64(App *app, fmi3ValueReference vr, double value) {
    (void)value;
    UNKNOWN_VR("fmi3SetFloat64 (the bus has no Float64 inputs or parameters)", vr);
}

fmi3Status App_GetInt32(App *app, fmi3ValueReference vr, int32_t *v) {
    long fe = 0, dropped = 0;
    for (int p = 0; p < BUS_N_PORTS; p++) {
        fe += app->port[p].format_errors;
        dropped += lsbus_terminal_dropped(&app->port[p]);
    }
    switch (vr) {
    case VR_FRAMES_ROUTED: *v = i32(app->routed); break;
    case VR_CONFIRMS: *v = i32(app->confirms); break;
    case VR_FORMAT_ERRORS: *v = i32(fe); break;
    case VR_FRAMES_DROPPED: *v = i32(dropped); break;
    default: UNKNOWN_VR("fmi3GetInt32", vr);
    }
    return fmi3OK;
}

fmi3Status App_SetInt32(App *app, fmi3ValueReference vr, int32_t value) {
    (void)value;
    UNKNOWN_VR("fmi3SetInt32 (the bus has no Int32 inputs or parameters)", vr);
}

fmi3Status App_GetUInt32(App *app, fmi3ValueReference vr, uint32_t *v) {
    (void)v;
    UNKNOWN_VR("fmi3GetUInt32", vr);
}

fmi3Status App_GetBoolean(App *app, fmi3ValueReference vr, bool *v) {
    (void)v;
    UNKNOWN_VR("fmi3GetBoolean", vr);
}

fmi3Status App_GetString(App *app, fmi3ValueReference vr, const char **v) {
    (void)v;
    UNKNOWN_VR("fmi3GetString", vr);
}

fmi3Status App_SetString(App *app, fmi3ValueReference vr, const char *value) {
    (void)value;
    UNKNOWN_VR("fmi3SetString", vr);
}

fmi3Status App_SetBinary(App *app, fmi3ValueReference vr, const uint8_t *value, size_t size) {
    int m, p = port_of(vr, &m);
    if (p < 0 || m != M_RX_DATA) UNKNOWN_VR("fmi3SetBinary (inputs: <port>.Rx_Data)", vr);
    char name[64];
    snprintf(name, sizeof(name), "%s.Rx_Data", port_names[p]);
    return lsbus_terminal_set_rx(&app->port[p], value, size, name);
}

fmi3Status App_GetBinary(App *app, fmi3ValueReference vr, const uint8_t **value, size_t *size) {
    int m, p = port_of(vr, &m);
    if (p < 0 || m != M_TX_DATA) UNKNOWN_VR("fmi3GetBinary (outputs: <port>.Tx_Data)", vr);
    char name[64];
    snprintf(name, sizeof(name), "%s.Tx_Data", port_names[p]);
    return lsbus_terminal_get_tx(&app->port[p], value, size, name);
}

fmi3Status App_SetClock(App *app, fmi3ValueReference vr, bool active) {
    int m, p = port_of(vr, &m);
    if (p < 0 || m != M_RX_CLOCK) UNKNOWN_VR("fmi3SetClock (input clocks: <port>.Rx_Clock)", vr);
    lsbus_terminal_set_rx_clock(&app->port[p], active);
    return fmi3OK;
}

fmi3Status App_GetClock(App *app, fmi3ValueReference vr, bool *active) {
    int m, p = port_of(vr, &m);
    if (p < 0 || m != M_TX_CLOCK) UNKNOWN_VR("fmi3GetClock (output clocks: <port>.Tx_Clock)", vr);
    *active = lsbus_terminal_get_tx_clock(&app->port[p]);
    return fmi3OK;
}
