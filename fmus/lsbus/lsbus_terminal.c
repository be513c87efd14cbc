/*
 * lsbus_terminal.c - one FMI-LS-BUS CAN terminal of a node FMU (see lsbus_terminal.h).
 */
#include "lsbus_terminal.h"

#include <string.h>

void lsbus_terminal_reset(lsbus_terminal *t, fmi3_node *node) {
    t->node = node;
    lsbus_buffer_init(&t->tx, t->tx_mem, sizeof(t->tx_mem));
    t->rx_size = 0;
    t->rx_clock = t->rx_set = false;
    t->tx_clock = t->tx_ticked = false;
    t->tx_read = 0;
    t->n_queue = 0;
    t->format_errors = t->frames_dropped = t->confirms = t->frames_received = 0;
}

static void format_error(lsbus_terminal *t, const lsbus_op *op, const char *why) {
    t->format_errors++;
    fmi3_node_log(t->node, fmi3Warning, "Rx_Data: %s operation 0x%04x of %u bytes: %s; answered with a Format "
                  "Error", lsbus_op_name(op->op_code), (unsigned)op->op_code, (unsigned)op->length, why);
    (void)lsbus_put_format_error(&t->tx, op->op, op->length); /* no room: counted in tx.dropped */
}

static void process_rx(lsbus_terminal *t) {
    size_t pos = 0;
    lsbus_op op;
    int rc;
    while ((rc = lsbus_next(t->rx_mem, t->rx_size, &pos, &op)) != LSBUS_READ_END) {
        if (rc == LSBUS_READ_MALFORMED) {
            format_error(t, &op, "its length does not fit the Binary (header of 8 bytes, length >= 8)");
            break;
        }
        switch (op.op_code) {
        case LSBUS_CAN_OP_CAN_TRANSMIT:
        case LSBUS_CAN_OP_CANFD_TRANSMIT: { /* the secured messages are 12-byte CAN FD frames */
            lsbus_can_frame fr;
            if (lsbus_can_parse_frame(&op, &fr) != 0) {
                format_error(t, &op, "length is not 16 (FD: 17) + dataLength, or dataLength too long (8; FD: 64), or a flag not 0/1");
                break;
            }
            t->frames_received++;
            if (fr.rtr) break; /* a remote frame carries no data for this node */
            if (t->n_queue >= LSBUS_TERMINAL_QUEUE) {
                t->frames_dropped++;
                break;
            }
            lsbus_rx_frame *q = &t->queue[t->n_queue++];
            q->id = fr.id;
            q->size = fr.data_length;
            memcpy(q->data, fr.data, sizeof(q->data));
            break;
        }
        case LSBUS_CAN_OP_CONFIRM: {
            uint32_t id;
            if (lsbus_can_parse_id(&op, &id) != 0)
                format_error(t, &op, "a confirm is 12 bytes");
            else
                t->confirms++;
            break;
        }
        case LSBUS_OP_FORMAT_ERROR:
            fmi3_node_log(t->node, fmi3Warning, "Rx_Data: the bus reports a Format Error for an operation of ours");
            break;
        case LSBUS_CAN_OP_CANXL_TRANSMIT:
        case LSBUS_CAN_OP_ARBITRATION_LOST:
        case LSBUS_CAN_OP_BUS_ERROR:
        case LSBUS_CAN_OP_CONFIGURATION:
        case LSBUS_CAN_OP_STATUS:
        case LSBUS_CAN_OP_WAKEUP:
            fmi3_node_log(t->node, fmi3OK, "Rx_Data: %s ignored (a CAN / CAN FD node without bus configuration)",
                          lsbus_op_name(op.op_code));
            break;
        default:
            format_error(t, &op, "unknown opcode");
            break;
        }
    }
    t->rx_size = 0;
}

fmi3Status lsbus_terminal_set_rx(lsbus_terminal *t, const uint8_t *value, size_t size, const char *name) {
    if (size > sizeof(t->rx_mem) - t->rx_size || (size && !value)) {
        fmi3_node_log(t->node, fmi3Error, "fmi3SetBinary %s: %zu bytes (room for %zu); refused", name, size,
                      sizeof(t->rx_mem) - t->rx_size);
        return fmi3Error;
    }
    if (size) memcpy(t->rx_mem + t->rx_size, value, size);
    t->rx_size += size;
    t->rx_set = true;
    return fmi3OK;
}

void lsbus_terminal_set_rx_clock(lsbus_terminal *t, bool active) { t->rx_clock = t->rx_clock || active; }

fmi3Status lsbus_terminal_get_tx(lsbus_terminal *t, const uint8_t **value, size_t *size, const char *name) {
    if (!t->tx_ticked) {
        fmi3_node_log(t->node, fmi3Error, "fmi3GetBinary %s: Tx_Clock has not ticked in this event", name);
        return fmi3Error;
    }
    *value = t->tx.mem;
    *size = t->tx.size;
    t->tx_read = t->tx.size;
    return fmi3OK;
}

bool lsbus_terminal_get_tx_clock(lsbus_terminal *t) {
    bool active = t->tx_clock;
    t->tx_clock = false;
    return active;
}

void lsbus_terminal_update(lsbus_terminal *t) {
    if (t->rx_set) {
        if (t->rx_clock)
            process_rx(t);
        else
            fmi3_node_log(t->node, fmi3Warning, "Rx_Data was set without Rx_Clock ticking: %zu bytes discarded",
                          t->rx_size);
    }
    t->rx_set = t->rx_clock = false;
    t->rx_size = 0;
}

void lsbus_terminal_enter_step_mode(lsbus_terminal *t) {
    lsbus_buffer_consume(&t->tx, t->tx_read); /* what was written after the read stays */
    t->tx_read = 0;
    t->tx_ticked = t->tx_clock = false;
    if (t->rx_set) lsbus_terminal_update(t);
}

int lsbus_terminal_send(lsbus_terminal *t, uint32_t id, const uint8_t *data, uint16_t n) {
    return lsbus_can_put_frame(&t->tx, id, data, n); /* no room: counted in tx.dropped */
}

bool lsbus_terminal_end_step(lsbus_terminal *t) {
    t->tx_clock = t->tx.size > 0;
    t->tx_ticked = t->tx_clock;
    return t->tx_clock;
}

long lsbus_terminal_dropped(const lsbus_terminal *t) { return t->frames_dropped + (long)t->tx.dropped; }
