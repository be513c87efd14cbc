/*
 * wmpc_secoc.h - AUTOSAR SecOC for one message stream: AES-128 CMAC (OpenSSL libcrypto's EVP_MAC "CMAC"),
 * profiles P01 (24-bit MAC, 8 bits of freshness on the wire) and P03 / JASPAR (28-bit MAC, 4 bits).
 *
 * The same frame format as the Python side (wmpc_fmi/can/secoc.py, docs/sil.md):
 *
 *     secured frame = authentic PDU | trailer,  trailer = FV low fv_tx_bits | MAC high mac_bits  (big-endian)
 *     MAC input     = data ID (2 bytes BE) | authentic PDU | full freshness value (freshness_bits / 8 bytes BE)
 *
 * The receiver reconstructs the full freshness value as the smallest value above the last accepted one whose low
 * bits are the received ones, and tries `attempts` such candidates m = 2^fv_tx_bits apart; a frame that fails is
 * classified by one more CMAC with the candidate m below (authentic but old: WMPC_SECOC_FRESHNESS) else
 * WMPC_SECOC_MAC. Rejected frames change nothing.
 *
 * Memory: wmpc_secoc_create() allocates the stream and OpenSSL's CMAC context once (with the key schedule);
 * wmpc_secoc_protect(), wmpc_secoc_verify() and wmpc_secoc_cmac() re-initialise that context with the stored key
 * (EVP_MAC_init with a NULL key) and allocate nothing - checked by `make secoc-check` with the allocation hooks.
 * One stream per message and direction; not thread-safe per stream.
 */
#ifndef WMPC_SECOC_H
#define WMPC_SECOC_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define WMPC_SECOC_KEY_BYTES 16
#define WMPC_SECOC_MAX_PDU 56

typedef enum {
    WMPC_SECOC_OK = 0,
    WMPC_SECOC_WRONG_LENGTH = 1, /* not a secured frame of this stream */
    WMPC_SECOC_MAC = 2,          /* no freshness candidate makes the MAC verify */
    WMPC_SECOC_FRESHNESS = 3,    /* authentic but not fresh (replayed, repeated) */
    WMPC_SECOC_EXHAUSTED = 4,    /* sender: the freshness value would pass 2^freshness_bits - 1 (renew the key) */
    WMPC_SECOC_ERROR = 5         /* bad argument or a libcrypto failure */
} wmpc_secoc_status;

typedef struct {
    uint16_t data_id;        /* SecOC data ID of the message */
    uint8_t mac_bits;        /* 24 (P01) or 28 (P03) */
    uint8_t fv_tx_bits;      /* 8 (P01) or 4 (P03) */
    uint8_t authentic_bytes; /* length of the authentic PDU (8: the E2E-protected frame) */
    uint8_t freshness_bits;  /* full freshness value: 8..64, a multiple of 8 */
    uint8_t attempts;        /* receiver: freshness candidates per frame, >= 1 */
} wmpc_secoc_spec;

typedef struct wmpc_secoc wmpc_secoc;

/* The profiles: P01 "24Bit-CMAC-8Bit-FV", P03 "JASPAR" (data ID, lengths: the caller's). */
wmpc_secoc_spec wmpc_secoc_profile1(uint16_t data_id);
wmpc_secoc_spec wmpc_secoc_profile3(uint16_t data_id);
/* authentic_bytes + the trailer's bytes */
size_t wmpc_secoc_frame_bytes(const wmpc_secoc_spec *spec);

/* New stream with the 16-byte AES key; freshness 0. NULL on a bad spec or when libcrypto fails (allocates). */
wmpc_secoc *wmpc_secoc_create(const wmpc_secoc_spec *spec, const uint8_t key[WMPC_SECOC_KEY_BYTES]);
void wmpc_secoc_free(wmpc_secoc *s);

/* AES-128 CMAC (RFC 4493) of data[0..n) under the stream's key: the full 16-byte tag. */
int wmpc_secoc_cmac(wmpc_secoc *s, const uint8_t *data, size_t n, uint8_t tag[16]);
/* Sender: the secured frame of pdu (authentic_bytes) with the next freshness value into frame
 * (wmpc_secoc_frame_bytes bytes). WMPC_SECOC_EXHAUSTED leaves the freshness as it was. */
int wmpc_secoc_protect(wmpc_secoc *s, const uint8_t *pdu, uint8_t *frame);
/* Receiver: verify a received frame of frame_len bytes; WMPC_SECOC_OK advances the freshness value. */
int wmpc_secoc_verify(wmpc_secoc *s, const uint8_t *frame, size_t frame_len);

/* key[16] from 32 hex digits (either case): 0, or -1 when `hex` is anything else (key untouched) */
int wmpc_secoc_key_from_hex(const char *hex, uint8_t key[WMPC_SECOC_KEY_BYTES]);

/* wmpc_secoc_verify with the stream as a void pointer: the verification hook of wmpc_frames.h's receivers */
int wmpc_secoc_verify_hook(void *stream, const uint8_t *frame, size_t frame_len);

/* Sender: the last freshness value used; receiver: the last accepted one. */
uint64_t wmpc_secoc_freshness(const wmpc_secoc *s);
/* Set it (a freshness value manager restoring its counter, e.g. from non-volatile memory). */
void wmpc_secoc_set_freshness(wmpc_secoc *s, uint64_t fv);

#ifdef __cplusplus
}
#endif
#endif
