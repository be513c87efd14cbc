/*
 * lsbus_can.h - the FMI-LS-BUS 1.0.0 CAN wire format: operations packed back to back in a Binary.
 *
 * Written from the standard's published layout (FMI Layered Standard for Network Communication, CAN part
 * 1.0.0; no package registry carries its headers). Every operation starts with the header
 *
 *     opCode  UInt32   (LSBUS_OP_*)
 *     length  UInt32   the whole operation in bytes, header included
 *
 * and is followed by its fields, packed (no padding), little-endian (the byte order of every platform the
 * FMUs are built for; the fields are written byte by byte, so no unaligned access happens):
 *
 *     CAN transmit      id UInt32, ide UInt8, rtr UInt8, dataLength UInt16, data[dataLength]  16 + n bytes
 *     CAN FD transmit   id UInt32, ide UInt8, brs UInt8, esi UInt8, dataLength UInt16, data   17 + n
 *     confirm           id UInt32                                                            12
 *     arbitration lost  id UInt32                                                            12
 *     bus error         id UInt32, errorCode UInt8, errorFlag UInt8, isSender UInt8          15
 *     configuration     parameterType UInt8, then baudrate UInt32 or behaviour UInt8         >= 10
 *     status            status UInt8                                                         9
 *     wakeup            (nothing)                                                            8
 *     format error      dataLength UInt16, data[dataLength] (the operation that was wrong)    10 + n
 *
 * Writing goes into an lsbus_buffer the caller owns (fixed size, created once); reading walks a received
 * Binary with lsbus_next() and never reads past its end. Nothing here allocates.
 */
#ifndef LSBUS_CAN_H
#define LSBUS_CAN_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* operation codes (FMI-LS-BUS 1.0.0: common part and CAN part) */
#define LSBUS_OP_FORMAT_ERROR 0x0001u
#define LSBUS_CAN_OP_CAN_TRANSMIT 0x0010u
#define LSBUS_CAN_OP_CANFD_TRANSMIT 0x0011u
#define LSBUS_CAN_OP_CANXL_TRANSMIT 0x0012u
#define LSBUS_CAN_OP_CONFIRM 0x0020u
#define LSBUS_CAN_OP_ARBITRATION_LOST 0x0030u
#define LSBUS_CAN_OP_BUS_ERROR 0x0031u
#define LSBUS_CAN_OP_CONFIGURATION 0x0040u
#define LSBUS_CAN_OP_STATUS 0x0041u
#define LSBUS_CAN_OP_WAKEUP 0x0042u

/* sizes of the fixed parts [bytes] */
#define LSBUS_HEADER_SIZE 8u
#define LSBUS_CAN_TRANSMIT_SIZE 16u      /* + dataLength */
#define LSBUS_CAN_CONFIRM_SIZE 12u
#define LSBUS_CAN_ARBITRATION_LOST_SIZE 12u
#define LSBUS_CAN_BUS_ERROR_SIZE 15u
#define LSBUS_CAN_STATUS_SIZE 9u
#define LSBUS_CAN_WAKEUP_SIZE 8u
#define LSBUS_FORMAT_ERROR_SIZE 10u      /* + dataLength */
#define LSBUS_CAN_MAX_DATA 8u            /* classic CAN */
#define LSBUS_CANFD_TRANSMIT_SIZE 17u    /* + dataLength: id, ide, brs, esi, dataLength */
#define LSBUS_CANFD_MAX_DATA 64u

/* the MIME type of the terminal's Binaries (both ends of a connection carry the same string) */
#define LSBUS_CAN_MIME_TYPE "application/org.fmi-standard.fmi-ls-bus.can; version=\"1.0.0\""

/* A write buffer: `mem` of `capacity` bytes, `size` used. A write that does not fit changes nothing,
 * returns -1 and counts in `dropped`. */
typedef struct {
    uint8_t *mem;
    size_t capacity;
    size_t size;
    unsigned long dropped;
} lsbus_buffer;

void lsbus_buffer_init(lsbus_buffer *b, uint8_t *mem, size_t capacity);
void lsbus_buffer_clear(lsbus_buffer *b);
/* Drop the first n bytes (what the importer has read), keeping what was written after them. */
void lsbus_buffer_consume(lsbus_buffer *b, size_t n);

/* CAN transmit of `n` <= 8 data bytes (none when rtr). 0 or -1 (no room, or n > 8). */
int lsbus_can_put_transmit(lsbus_buffer *b, uint32_t id, uint8_t ide, uint8_t rtr, const uint8_t *data, uint16_t n);
/* CAN FD transmit of `n` data bytes (a CAN FD length: 0..8, 12, 16, 20, 24, 32, 48, 64). 0 or -1. */
int lsbus_can_put_fd_transmit(lsbus_buffer *b, uint32_t id, uint8_t ide, uint8_t brs, uint8_t esi, const uint8_t *data,
                              uint16_t n);
/* A frame of a standard-ID message: CAN FD (bit-rate switch) when it is longer than 8 bytes, else classic. */
int lsbus_can_put_frame(lsbus_buffer *b, uint32_t id, const uint8_t *data, uint16_t n);
int lsbus_can_put_confirm(lsbus_buffer *b, uint32_t id);
/* Format error carrying (up to what fits in 65535 bytes of) the faulty operation's bytes. */
int lsbus_put_format_error(lsbus_buffer *b, const uint8_t *op, size_t n);

/* One operation found in a received Binary. */
typedef struct {
    uint32_t op_code;
    uint32_t length;    /* as its header says (for a truncated header: the bytes that were left) */
    const uint8_t *op;  /* its first byte (the header) */
} lsbus_op;

enum lsbus_read {
    LSBUS_READ_OK = 0,        /* *op is an operation whose length fits what is left */
    LSBUS_READ_END = 1,       /* nothing left */
    LSBUS_READ_MALFORMED = 2  /* fewer than 8 bytes left, a length < 8 or past the end: *op holds the
                                 rest of the Binary (its length = what was left), and reading stops */
};

/* Next operation of buf[0..size) from *pos; advances *pos past it. */
int lsbus_next(const uint8_t *buf, size_t size, size_t *pos, lsbus_op *op);

/* The frame of a CAN or CAN FD transmit operation. */
typedef struct {
    uint32_t id;
    uint8_t ide;
    uint8_t rtr;
    uint8_t fd, brs, esi; /* CAN FD transmit, its bit-rate switch and error state indicator */
    uint16_t data_length;
    uint8_t data[LSBUS_CANFD_MAX_DATA];
} lsbus_can_frame;

/* Fields of a CAN transmit operation: 0, or -1 when its length is not 16 + dataLength, dataLength > 8,
 * an rtr frame carries data, or ide/rtr are not 0/1 (frame untouched). */
int lsbus_can_parse_transmit(const lsbus_op *op, lsbus_can_frame *frame);
/* Fields of a CAN FD transmit operation: 0, or -1 when its length is not 17 + dataLength, dataLength is no CAN FD
 * length, or ide/brs/esi are not 0/1. */
int lsbus_can_parse_fd_transmit(const lsbus_op *op, lsbus_can_frame *frame);
/* lsbus_can_parse_transmit or lsbus_can_parse_fd_transmit by the operation's code. */
int lsbus_can_parse_frame(const lsbus_op *op, lsbus_can_frame *frame);
/* id of a confirm or arbitration-lost operation: 0, or -1 when its length is not 12. */
int lsbus_can_parse_id(const lsbus_op *op, uint32_t *id);

/* Name of an operation code ("CAN_TRANSMIT", ...; "UNKNOWN" otherwise), for logs. */
const char *lsbus_op_name(uint32_t op_code);

/* little-endian field access (used by the writers and readers above) */
static inline uint32_t lsbus_get_u32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline uint16_t lsbus_get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static inline void lsbus_set_u32(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}
static inline void lsbus_set_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

#ifdef __cplusplus
}
#endif
#endif
