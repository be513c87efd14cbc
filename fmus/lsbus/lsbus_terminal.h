/*
 * lsbus_terminal.h - one FMI-LS-BUS CAN terminal of a node FMU (Rx_Data/Rx_Clock in, Tx_Data/Tx_Clock out),
 * the bus half of an App.c: what fmi3SetBinary/GetBinary/SetClock/GetClock, fmi3UpdateDiscreteStates and
 * fmi3EnterStepMode do with the terminal, and the walk over a received Binary (lsbus_can.h).
 *
 * Received CAN transmit operations are queued (FRAME_QUEUE frames between two steps; more are dropped and
 * counted) for the App's next step. A malformed operation (a length that does not fit, an unknown opcode,
 * a transmit whose length is not 16 + dataLength) is answered with a Format Error operation on Tx and
 * counted; confirms are counted; the other CAN operations a classic node without bus configuration does not
 * use are logged and ignored by name. Frames the App sends during a step go into the Tx buffer (and the
 * Format Errors of an update in Event Mode, sent with the next step's); the Tx clock ticks at the end of a
 * step that sent something, reading it resets it, and what the importer has read is dropped when Step Mode
 * starts (what was written after the read, a Format Error of the next update, stays).
 *
 * Everything is a fixed array in the struct: nothing here allocates.
 */
#ifndef LSBUS_TERMINAL_H
#define LSBUS_TERMINAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "fmi3_node.h"
#include "lsbus_can.h"

#ifdef __cplusplus
extern "C" {
#endif

#define LSBUS_TERMINAL_RX_MAX 4096 /* bytes of Rx_Data between two updates (the modelDescription's maxSize is smaller) */
#define LSBUS_TERMINAL_TX_MAX 2048
#define LSBUS_TERMINAL_QUEUE 64    /* frames received between two steps */

typedef struct {
    uint32_t id;
    uint16_t size;
    uint8_t data[LSBUS_CANFD_MAX_DATA];
} lsbus_rx_frame;

typedef struct {
    fmi3_node *node;
    uint8_t rx_mem[LSBUS_TERMINAL_RX_MAX];
    size_t rx_size;
    bool rx_clock, rx_set;
    uint8_t tx_mem[LSBUS_TERMINAL_TX_MAX];
    lsbus_buffer tx;
    bool tx_clock, tx_ticked;
    size_t tx_read; /* bytes of Tx_Data the importer has read (dropped when Step Mode starts) */
    lsbus_rx_frame queue[LSBUS_TERMINAL_QUEUE];
    int n_queue;
    long format_errors, frames_dropped, confirms, frames_received;
} lsbus_terminal;

/* Empty terminal (buffers cleared, counters 0). */
void lsbus_terminal_reset(lsbus_terminal *t, fmi3_node *node);

/* fmi3SetBinary on Rx_Data: appended until the next update; fmi3Error (logged) when it does not fit. */
fmi3Status lsbus_terminal_set_rx(lsbus_terminal *t, const uint8_t *value, size_t size, const char *name);
/* fmi3SetClock on Rx_Clock. */
void lsbus_terminal_set_rx_clock(lsbus_terminal *t, bool active);
/* fmi3GetBinary on Tx_Data: fmi3Error (logged) when the Tx clock has not ticked in this event. */
fmi3Status lsbus_terminal_get_tx(lsbus_terminal *t, const uint8_t **value, size_t *size, const char *name);
/* fmi3GetClock on Tx_Clock: active once per activation (reading resets it). */
bool lsbus_terminal_get_tx_clock(lsbus_terminal *t);
/* fmi3UpdateDiscreteStates: the Rx operations set with an active Rx clock are walked (frames queued). */
void lsbus_terminal_update(lsbus_terminal *t);
/* fmi3EnterStepMode: the Tx bytes read are dropped; Rx set without an update is still delivered. */
void lsbus_terminal_enter_step_mode(lsbus_terminal *t);

/* A CAN transmit of one frame into the Tx buffer: 0, or -1 (no room: counted in tx.dropped). */
int lsbus_terminal_send(lsbus_terminal *t, uint32_t id, const uint8_t *data, uint16_t n);
/* End of a step: the Tx clock ticks when something was sent; returns whether it does. */
bool lsbus_terminal_end_step(lsbus_terminal *t);
/* Frames dropped (Rx queue full, Tx buffer full). */
long lsbus_terminal_dropped(const lsbus_terminal *t);

#ifdef __cplusplus
}
#endif
#endif
