/*
 * lsbus_can.c - FMI-LS-BUS 1.0.0 CAN operations (see lsbus_can.h for the layout).
 */
#include "lsbus_can.h"

#include <string.h>

void lsbus_buffer_init(lsbus_buffer *b, uint8_t *mem, size_t capacity) {
    b->mem = mem;
    b->capacity = capacity;
    b->size = 0;
    b->dropped = 0;
}

void lsbus_buffer_clear(lsbus_buffer *b) { b->size = 0; }

void lsbus_buffer_consume(lsbus_buffer *b, size_t n) {
    if (n >= b->size) {
        b->size = 0;
        return;
    }
    memmove(b->mem, b->mem + n, b->size - n);
    b->size -= n;
}

/* room for n more bytes: the start of them, or NULL (counted as dropped) */
static uint8_t *reserve(lsbus_buffer *b, size_t n) {
    if (!b->mem || n > b->capacity - b->size) {
        b->dropped++;
        return NULL;
    }
    uint8_t *p = b->mem + b->size;
    b->size += n;
    return p;
}

static void put_header(uint8_t *p, uint32_t op_code, uint32_t length) {
    lsbus_set_u32(p, op_code);
    lsbus_set_u32(p + 4, length);
}

int lsbus_can_put_transmit(lsbus_buffer *b, uint32_t id, uint8_t ide, uint8_t rtr, const uint8_t *data, uint16_t n) {
    if (rtr) n = 0;
    if (n > LSBUS_CAN_MAX_DATA || (n && !data)) return -1;
    uint8_t *p = reserve(b, LSBUS_CAN_TRANSMIT_SIZE + n);
    if (!p) return -1;
    put_header(p, LSBUS_CAN_OP_CAN_TRANSMIT, LSBUS_CAN_TRANSMIT_SIZE + n);
    lsbus_set_u32(p + 8, id);
    p[12] = ide;
    p[13] = rtr;
    lsbus_set_u16(p + 14, n);
    if (n) memcpy(p + 16, data, n);
    return 0;
}

static int fd_length(uint16_t n) { return n <= 8 || n == 12 || n == 16 || n == 20 || n == 24 || n == 32 || n == 48 || n == 64; }

int lsbus_can_put_fd_transmit(lsbus_buffer *b, uint32_t id, uint8_t ide, uint8_t brs, uint8_t esi, const uint8_t *data,
                              uint16_t n) {
    if (!fd_length(n) || (n && !data)) return -1;
    uint8_t *p = reserve(b, LSBUS_CANFD_TRANSMIT_SIZE + n);
    if (!p) return -1;
    put_header(p, LSBUS_CAN_OP_CANFD_TRANSMIT, LSBUS_CANFD_TRANSMIT_SIZE + n);
    lsbus_set_u32(p + 8, id);
    p[12] = ide;
    p[13] = brs;
    p[14] = esi;
    lsbus_set_u16(p + 15, n);
    if (n) memcpy(p + 17, data, n);
    return 0;
}

int lsbus_can_put_frame(lsbus_buffer *b, uint32_t id, const uint8_t *data, uint16_t n) {
    return n > LSBUS_CAN_MAX_DATA ? lsbus_can_put_fd_transmit(b, id, 0, 1, 0, data, n)
                                  : lsbus_can_put_transmit(b, id, 0, 0, data, n);
}

int lsbus_can_put_confirm(lsbus_buffer *b, uint32_t id) {
    uint8_t *p = reserve(b, LSBUS_CAN_CONFIRM_SIZE);
    if (!p) return -1;
    put_header(p, LSBUS_CAN_OP_CONFIRM, LSBUS_CAN_CONFIRM_SIZE);
    lsbus_set_u32(p + 8, id);
    return 0;
}

int lsbus_put_format_error(lsbus_buffer *b, const uint8_t *op, size_t n) {
    if (n > 0xFFFFu) n = 0xFFFFu;
    if (!op) n = 0;
    uint8_t *p = reserve(b, LSBUS_FORMAT_ERROR_SIZE + n);
    if (!p) return -1;
    put_header(p, LSBUS_OP_FORMAT_ERROR, (uint32_t)(LSBUS_FORMAT_ERROR_SIZE + n));
    lsbus_set_u16(p + 8, (uint16_t)n);
    if (n) memcpy(p + 10, op, n);
    return 0;
}

int lsbus_next(const uint8_t *buf, size_t size, size_t *pos, lsbus_op *op) {
    if (*pos >= size) return LSBUS_READ_END;
    size_t left = size - *pos;
    const uint8_t *p = buf + *pos;
    op->op = p;
    if (left < LSBUS_HEADER_SIZE) {
        op->op_code = 0;
        op->length = (uint32_t)left;
        *pos = size;
        return LSBUS_READ_MALFORMED;
    }
    op->op_code = lsbus_get_u32(p);
    uint32_t length = lsbus_get_u32(p + 4);
    if (length < LSBUS_HEADER_SIZE || length > left) {
        op->length = (uint32_t)left;
        *pos = size;
        return LSBUS_READ_MALFORMED;
    }
    op->length = length;
    *pos += length;
    return LSBUS_READ_OK;
}

int lsbus_can_parse_transmit(const lsbus_op *op, lsbus_can_frame *frame) {
    if (op->op_code != LSBUS_CAN_OP_CAN_TRANSMIT || op->length < LSBUS_CAN_TRANSMIT_SIZE) return -1;
    const uint8_t *p = op->op;
    uint16_t n = lsbus_get_u16(p + 14);
    uint8_t ide = p[12], rtr = p[13];
    if (op->length != LSBUS_CAN_TRANSMIT_SIZE + (uint32_t)n || n > LSBUS_CAN_MAX_DATA || ide > 1 || rtr > 1 ||
        (rtr && n))
        return -1;
    frame->id = lsbus_get_u32(p + 8);
    frame->ide = ide;
    frame->rtr = rtr;
    frame->fd = frame->brs = frame->esi = 0;
    frame->data_length = n;
    memset(frame->data, 0, sizeof(frame->data));
    if (n) memcpy(frame->data, p + 16, n);
    return 0;
}

int lsbus_can_parse_fd_transmit(const lsbus_op *op, lsbus_can_frame *frame) {
    if (op->op_code != LSBUS_CAN_OP_CANFD_TRANSMIT || op->length < LSBUS_CANFD_TRANSMIT_SIZE) return -1;
    const uint8_t *p = op->op;
    uint16_t n = lsbus_get_u16(p + 15);
    uint8_t ide = p[12], brs = p[13], esi = p[14];
    if (op->length != LSBUS_CANFD_TRANSMIT_SIZE + (uint32_t)n || !fd_length(n) || ide > 1 || brs > 1 || esi > 1)
        return -1;
    frame->id = lsbus_get_u32(p + 8);
    frame->ide = ide;
    frame->rtr = 0;
    frame->fd = 1;
    frame->brs = brs;
    frame->esi = esi;
    frame->data_length = n;
    memset(frame->data, 0, sizeof(frame->data));
    if (n) memcpy(frame->data, p + 17, n);
    return 0;
}

int lsbus_can_parse_frame(const lsbus_op *op, lsbus_can_frame *frame) {
    return op->op_code == LSBUS_CAN_OP_CANFD_TRANSMIT ? lsbus_can_parse_fd_transmit(op, frame)
                                                      : lsbus_can_parse_transmit(op, frame);
}

int lsbus_can_parse_id(const lsbus_op *op, uint32_t *id) {
    if (op->length != LSBUS_CAN_CONFIRM_SIZE) return -1;
    *id = lsbus_get_u32(op->op + 8);
    return 0;
}

const char *lsbus_op_name(uint32_t op_code) {
    switch (op_code) {
    case LSBUS_OP_FORMAT_ERROR: return "FORMAT_ERROR";
    case LSBUS_CAN_OP_CAN_TRANSMIT: return "CAN_TRANSMIT";
    case LSBUS_CAN_OP_CANFD_TRANSMIT: return "CANFD_TRANSMIT";
    case LSBUS_CAN_OP_CANXL_TRANSMIT: return "CANXL_TRANSMIT";
    case LSBUS_CAN_OP_CONFIRM: return "CONFIRM";
    case LSBUS_CAN_OP_ARBITRATION_LOST: return "ARBITRATION_LOST";
    case LSBUS_CAN_OP_BUS_ERROR: return "BUS_ERROR";
    case LSBUS_CAN_OP_CONFIGURATION: return "CONFIGURATION";
    case LSBUS_CAN_OP_STATUS: return "STATUS";
    case LSBUS_CAN_OP_WAKEUP: return "WAKEUP";
    default: return "UNKNOWN";
    }
}
