/*
 * wmpc_secoc.c - AUTOSAR SecOC for one message stream (see wmpc_secoc.h). The CMAC is OpenSSL's (EVP_MAC
 * "CMAC" with AES-128-CBC); only the trailer packing and the freshness bookkeeping are written here.
 */
#include "wmpc_secoc.h"

#include <stdlib.h>
#include <string.h>

#include <openssl/core_names.h>
#include <openssl/evp.h>
#include <openssl/params.h>

struct wmpc_secoc {
    wmpc_secoc_spec spec;
    EVP_MAC *mac;
    EVP_MAC_CTX *ctx; /* keyed once in create; re-initialised per frame with the stored key */
    uint64_t fv;      /* sender: last used; receiver: last accepted */
    uint64_t max_fv;
    uint8_t buf[2 + WMPC_SECOC_MAX_PDU + 8]; /* MAC input, built in place */
};

wmpc_secoc_spec wmpc_secoc_profile1(uint16_t data_id) {
    wmpc_secoc_spec s = {data_id, 24, 8, 8, 64, 1};
    return s;
}

wmpc_secoc_spec wmpc_secoc_profile3(uint16_t data_id) {
    wmpc_secoc_spec s = {data_id, 28, 4, 8, 64, 1};
    return s;
}

static size_t trailer_bytes(const wmpc_secoc_spec *spec) {
    return ((size_t)spec->mac_bits + spec->fv_tx_bits + 7) / 8;
}

size_t wmpc_secoc_frame_bytes(const wmpc_secoc_spec *spec) { return spec->authentic_bytes + trailer_bytes(spec); }

static int spec_ok(const wmpc_secoc_spec *s) {
    return s && s->mac_bits >= 8 && s->fv_tx_bits >= 1 && s->mac_bits + s->fv_tx_bits <= 64 &&
           s->mac_bits <= 128 && s->authentic_bytes >= 1 && s->authentic_bytes <= WMPC_SECOC_MAX_PDU &&
           s->freshness_bits >= 8 && s->freshness_bits <= 64 && s->freshness_bits % 8 == 0 &&
           s->freshness_bits >= s->fv_tx_bits && s->attempts >= 1;
}

wmpc_secoc *wmpc_secoc_create(const wmpc_secoc_spec *spec, const uint8_t key[WMPC_SECOC_KEY_BYTES]) {
    if (!spec_ok(spec) || !key) return NULL;
    wmpc_secoc *s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->spec = *spec;
    s->max_fv = spec->freshness_bits == 64 ? UINT64_MAX : (((uint64_t)1 << spec->freshness_bits) - 1);
    char cipher[] = "AES-128-CBC";
    OSSL_PARAM params[] = {OSSL_PARAM_construct_utf8_string(OSSL_MAC_PARAM_CIPHER, cipher, 0), OSSL_PARAM_construct_end()};
    s->mac = EVP_MAC_fetch(NULL, "CMAC", NULL);
    s->ctx = s->mac ? EVP_MAC_CTX_new(s->mac) : NULL;
    if (!s->ctx || !EVP_MAC_init(s->ctx, key, WMPC_SECOC_KEY_BYTES, params)) {
        wmpc_secoc_free(s);
        return NULL;
    }
    return s;
}

void wmpc_secoc_free(wmpc_secoc *s) {
    if (!s) return;
    EVP_MAC_CTX_free(s->ctx);
    EVP_MAC_free(s->mac);
    free(s);
}

int wmpc_secoc_cmac(wmpc_secoc *s, const uint8_t *data, size_t n, uint8_t tag[16]) {
    size_t len = 0;
    if (!s || (!data && n) || !tag) return WMPC_SECOC_ERROR;
    /* a NULL key re-initialises the context with the key it holds: no allocation */
    if (!EVP_MAC_init(s->ctx, NULL, 0, NULL) || !EVP_MAC_update(s->ctx, data, n) ||
        !EVP_MAC_final(s->ctx, tag, &len, 16) || len != 16)
        return WMPC_SECOC_ERROR;
    return WMPC_SECOC_OK;
}

/* the mac_bits most significant bits of the CMAC over data ID | pdu | fv; -1 on a libcrypto failure */
static int64_t truncated_mac(wmpc_secoc *s, const uint8_t *pdu, uint64_t fv) {
    const wmpc_secoc_spec *sp = &s->spec;
    size_t n = 0, fb = sp->freshness_bits / 8;
    uint8_t tag[16];
    s->buf[n++] = (uint8_t)(sp->data_id >> 8);
    s->buf[n++] = (uint8_t)sp->data_id;
    memcpy(s->buf + n, pdu, sp->authentic_bytes);
    n += sp->authentic_bytes;
    for (size_t i = 0; i < fb; i++) s->buf[n++] = (uint8_t)(fv >> (8 * (fb - 1 - i)));
    if (wmpc_secoc_cmac(s, s->buf, n, tag) != WMPC_SECOC_OK) return -1;
    uint64_t head = 0;
    for (int i = 0; i < 8; i++) head = (head << 8) | tag[i];
    return (int64_t)(head >> (64 - sp->mac_bits));
}

int wmpc_secoc_protect(wmpc_secoc *s, const uint8_t *pdu, uint8_t *frame) {
    if (!s || !pdu || !frame) return WMPC_SECOC_ERROR;
    const wmpc_secoc_spec *sp = &s->spec;
    if (s->fv >= s->max_fv) return WMPC_SECOC_EXHAUSTED;
    uint64_t fv = s->fv + 1;
    int64_t mac = truncated_mac(s, pdu, fv);
    if (mac < 0) return WMPC_SECOC_ERROR;
    size_t tb = trailer_bytes(sp);
    uint64_t fv_tx = fv & (((uint64_t)1 << sp->fv_tx_bits) - 1);
    uint64_t value = ((fv_tx << sp->mac_bits) | (uint64_t)mac) << (8 * tb - sp->mac_bits - sp->fv_tx_bits);
    memmove(frame, pdu, sp->authentic_bytes);
    for (size_t i = 0; i < tb; i++) frame[sp->authentic_bytes + i] = (uint8_t)(value >> (8 * (tb - 1 - i)));
    s->fv = fv;
    return WMPC_SECOC_OK;
}

int wmpc_secoc_verify(wmpc_secoc *s, const uint8_t *frame, size_t frame_len) {
    if (!s || !frame) return WMPC_SECOC_ERROR;
    const wmpc_secoc_spec *sp = &s->spec;
    size_t tb = trailer_bytes(sp);
    if (frame_len != sp->authentic_bytes + tb) return WMPC_SECOC_WRONG_LENGTH;
    uint64_t value = 0;
    for (size_t i = 0; i < tb; i++) value = (value << 8) | frame[sp->authentic_bytes + i];
    value >>= 8 * tb - sp->mac_bits - sp->fv_tx_bits;
    uint64_t mac = value & (((uint64_t)1 << sp->mac_bits) - 1), fv_tx = value >> sp->mac_bits;
    uint64_t m = (uint64_t)1 << sp->fv_tx_bits, low = s->fv % m, base = s->fv - low;
    uint64_t cand = fv_tx > low ? base + fv_tx : base + m + fv_tx; /* in (latest, latest + m] */
    for (unsigned j = 0; j < sp->attempts; j++) {
        uint64_t fv = cand + j * m;
        if (fv < cand || fv > s->max_fv || (j == 0 && cand < s->fv)) break; /* no wrap past the maximum */
        int64_t t = truncated_mac(s, frame, fv);
        if (t < 0) return WMPC_SECOC_ERROR;
        if ((uint64_t)t == mac) {
            s->fv = fv;
            return WMPC_SECOC_OK;
        }
    }
    if (cand > m) { /* was it authentic once, with the value m below? */
        int64_t t = truncated_mac(s, frame, cand - m);
        if (t < 0) return WMPC_SECOC_ERROR;
        if ((uint64_t)t == mac) return WMPC_SECOC_FRESHNESS;
    }
    return WMPC_SECOC_MAC;
}

static int nibble(char c) {
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

int wmpc_secoc_key_from_hex(const char *hex, uint8_t key[WMPC_SECOC_KEY_BYTES]) {
    uint8_t k[WMPC_SECOC_KEY_BYTES];
    if (!hex || !key || strlen(hex) != 2 * WMPC_SECOC_KEY_BYTES) return -1;
    for (int i = 0; i < WMPC_SECOC_KEY_BYTES; i++) {
        int hi = nibble(hex[2 * i]), lo = nibble(hex[2 * i + 1]);
        if (hi < 0 || lo < 0) return -1;
        k[i] = (uint8_t)(hi << 4 | lo);
    }
    memcpy(key, k, sizeof k);
    return 0;
}

int wmpc_secoc_verify_hook(void *stream, const uint8_t *frame, size_t frame_len) {
    return wmpc_secoc_verify((wmpc_secoc *)stream, frame, frame_len);
}

uint64_t wmpc_secoc_freshness(const wmpc_secoc *s) { return s ? s->fv : 0; }

void wmpc_secoc_set_freshness(wmpc_secoc *s, uint64_t fv) {
    if (s) s->fv = fv;
}
