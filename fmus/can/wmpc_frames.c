/*
 * wmpc_frames.c - AUTOSAR E2E profile 2 of the vehicle DBC's frames (see wmpc_frames.h).
 *
 * The CRC is written here: profile 2's CRC8 (SAE J1850-like, polynomial 0x2F, AUTOSAR "CRC8H2F") is ten
 * lines, and no C library in a package registry carries AUTOSAR's E2E library. cantools'
 * compute_profile2_crc is the reference it is tested against.
 */
#include "wmpc_frames.h"

int wmpc_e2e_reason(int status) {
    switch (status) {
    case WMPC_E2E_REPEATED:
    case WMPC_E2E_WRONG_SEQUENCE: return WMPC_REJECT_COUNTER;
    case WMPC_E2E_WRONG_CRC: return WMPC_REJECT_CRC;
    case WMPC_E2E_WRONG_LENGTH: return WMPC_REJECT_LENGTH;
    case WMPC_E2E_SECOC_MAC: return WMPC_REJECT_SECOC_MAC;
    case WMPC_E2E_SECOC_FRESHNESS: return WMPC_REJECT_SECOC_FRESHNESS;
    default: return -1;
    }
}

int wmpc_msg_index(uint32_t frame_id) {
    for (int i = 0; i < WMPC_N_MSG; i++)
        if (wmpc_msg_frame_id[i] == frame_id) return i;
    return -1;
}

static uint8_t crc8h2f(uint8_t crc, uint8_t byte) {
    crc ^= byte;
    for (int b = 0; b < 8; b++) crc = (uint8_t)((crc & 0x80u) ? ((unsigned)crc << 1) ^ 0x2Fu : (unsigned)crc << 1);
    return crc;
}

uint8_t wmpc_e2e_crc(int msg, const uint8_t data[WMPC_FRAME_SIZE]) {
    uint8_t crc = 0xFFu;
    for (int i = 1; i < WMPC_FRAME_SIZE; i++) crc = crc8h2f(crc, data[i]);
    crc = crc8h2f(crc, wmpc_msg_data_ids[msg][data[1] & 0xFu]);
    return (uint8_t)(crc ^ 0xFFu);
}

void wmpc_e2e_seal(int msg, uint8_t data[WMPC_FRAME_SIZE], unsigned counter) {
    data[1] = (uint8_t)((data[1] & 0xF0u) | (counter & 0xFu));
    data[0] = wmpc_e2e_crc(msg, data);
}

void wmpc_e2e_rx_init(wmpc_e2e_rx *rx, int msg, int cyclic, long resync_cycles) {
    rx->msg = msg;
    rx->cyclic = cyclic;
    rx->resync_cycles = resync_cycles;
    rx->verify = NULL;
    rx->verify_ctx = NULL;
    wmpc_e2e_rx_reset(rx);
}

void wmpc_e2e_rx_reset(wmpc_e2e_rx *rx) {
    rx->last_counter = -1;
    rx->last_cycle = 0;
}

int wmpc_e2e_check(wmpc_e2e_rx *rx, const uint8_t *data, size_t size, long cycle) {
    if (size != wmpc_msg_size[rx->msg]) return WMPC_E2E_WRONG_LENGTH;
    if (wmpc_e2e_crc(rx->msg, data) != data[0]) return WMPC_E2E_WRONG_CRC;
    if (rx->verify) {
        int v = rx->verify(rx->verify_ctx, data, size);
        if (v == 1) return WMPC_E2E_WRONG_LENGTH;
        if (v == 3) return WMPC_E2E_SECOC_FRESHNESS;
        if (v != 0) return WMPC_E2E_SECOC_MAC;
    }
    int c = data[1] & 0xF;
    int st;
    if (rx->last_counter >= 0 && c == rx->last_counter) {
        st = WMPC_E2E_REPEATED;  /* however long ago: a frozen sender repeats its last frame */
    } else if (rx->last_counter < 0 || cycle - rx->last_cycle > rx->resync_cycles) {
        st = WMPC_E2E_INITIAL;
    } else {
        int d = (c - rx->last_counter + 16) % 16;
        long elapsed = cycle - rx->last_cycle;
        if (d == 1)
            st = WMPC_E2E_OK;
        else if (d <= wmpc_msg_max_delta[rx->msg] || (rx->cyclic && d <= elapsed))
            st = WMPC_E2E_OK_SOME_LOST;
        else
            st = WMPC_E2E_WRONG_SEQUENCE;
    }
    if (WMPC_E2E_STATUS_OK(st)) {
        rx->last_counter = c;
        rx->last_cycle = cycle;
    }
    return st;
}
