/*
 * App.c - the weight-selection ECU (POLICY_ECU) as an FMI-LS-BUS CAN node: the behaviour of
 * wmpc_fmi.can.nodes.PolicyNode in C around the exported policy package (wmpc_policy_ecu.h: the network
 * compiled from policy.onnx, the observation builder, the policy's copy of the reference). fmi3_node.c holds
 * the FMI state machine, lsbus_terminal.c the bus terminal.
 *
 * Each 20 ms step (cycle k = t / 20 ms):
 *   1. the frames received in Event Mode before the step are checked in arrival order (E2E profile 2:
 *      length, CRC, counter; rejected frames counted by reason); of the valid ones VehMotion gives the
 *      speed, VehPosition the position, NmpcDiag the controller's path position (the projection's hint) and
 *      every NmpcStatus its lateral and velocity deviation;
 *   2. every switching time (k a multiple of WMPC_POLICY_SWITCH_CYCLES) the policy decides from the
 *      observation and the node sends WeightSelect with the set and the catalog hash it was trained for
 *      (Tx clock at the end of the step); a refused observation sends the last decision again.
 *
 * All buffers are fixed arrays in the App; the step allocates nothing (the reference copy is allocated in
 * App_ExitInitializationMode).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"
#include "fmi3_node.h"
#include "lsbus_terminal.h"
#include "wmpc_secoc.h"
#include "wmpc_csv.h"
#include "wmpc_messages.h"
#include "wmpc_policy_ecu.h"

#define PATH_MAX_LEN 4096
#define RESYNC_CYCLES 16 /* wmpc_fmi.can.codec.E2eReceiver's default */

/* the messages the policy node listens to (PolicyNode.rx) */
enum { RX_POSITION = 0, RX_MOTION = 1, RX_STATUS = 2, RX_DIAG = 3, N_RX = 4 };
static const int rx_msg[N_RX] = {WMPC_MSG_VEH_POSITION, WMPC_MSG_VEH_MOTION, WMPC_MSG_NMPC_STATUS, WMPC_MSG_NMPC_DIAG};

struct App {
    fmi3_node *node;
    char reference_file[PATH_MAX_LEN];
    char secoc_key[2 * WMPC_SECOC_KEY_BYTES + 1]; /* WeightSelect's SecOC key, hex ("" = not authenticated) */
    wmpc_secoc *sec_select;                       /* keyed once at initialization */
    int initialized;
    wmpc_obs_reference *ref;
    wmpc_policy_ecu ecu;
    lsbus_terminal term;
    wmpc_e2e_rx rx[N_RX];
    unsigned counter;  /* WeightSelect's alive counter */
    unsigned saturated;
    int set_index;
    long rejected[WMPC_REJECT_N];
    long tx_errors, cycle;
    double time;
};

static long rounded(double x) { return (long)floor(x + 0.5); } /* round() of non-negative Python floats */

static int32_t i32(long v) { return v > 2147483647L ? 2147483647 : (int32_t)v; }

/* ------------------------------------------------------------------ lifecycle */

static void node_reset(App *app) {
    lsbus_terminal_reset(&app->term, app->node);
    for (int i = 0; i < N_RX; i++) wmpc_e2e_rx_init(&app->rx[i], rx_msg[i], 1, RESYNC_CYCLES);
    wmpc_policy_ecu_init(&app->ecu, app->ref);
    app->counter = 0;
    app->saturated = 0;
    app->set_index = -1;
    memset(app->rejected, 0, sizeof(app->rejected));
    app->tx_errors = 0;
    app->cycle = 0;
    app->time = 0.0;
}

static void set_defaults(App *app) {
    snprintf(app->reference_file, sizeof(app->reference_file), "%s", APP_REFERENCE_FILE);
    app->initialized = 0;
}

App *App_Instantiate(fmi3_node *node) {
    App *app = (App *)calloc(1, sizeof(App));
    if (!app) return NULL;
    app->node = node;
    set_defaults(app);
    node_reset(app);
    return app;
}

static void secoc_close(App *app); /* SecOC, below */

void App_Free(App *app) {
    if (!app) return;
    secoc_close(app);
    wmpc_obs_reference_free(app->ref);
    free(app);
}

fmi3Status App_Reset(App *app) {
    wmpc_obs_reference_free(app->ref);
    app->ref = NULL;
    secoc_close(app);
    app->secoc_key[0] = '\0';
    set_defaults(app);
    node_reset(app);
    return fmi3OK;
}

static fmi3Status load_reference(App *app) {
    char path[2 * PATH_MAX_LEN];
    const char *f = app->reference_file;
    if (f[0] == '/')
        snprintf(path, sizeof(path), "%s", f);
    else
        snprintf(path, sizeof(path), "%s%s", fmi3_node_resources(app->node), f);
    wmpc_table t;
    int rc = wmpc_table_read(path, &t);
    if (rc != 0) {
        fmi3_node_log(app->node, fmi3Error, "reference_file '%s': %s", path,
                      rc == 2 ? "out of memory" : "not readable or not a table of s,x,y,v,yaw_rate rows");
        return fmi3Error;
    }
    if (t.n_cols != 5 || t.n_rows < 2) {
        fmi3_node_log(app->node, fmi3Error, "reference_file '%s': %ld rows of %d columns; expected >= 2 rows of "
                      "s,x,y,v,yaw_rate", path, t.n_rows, t.n_cols);
        wmpc_table_free(&t);
        return fmi3Error;
    }
    long n = t.n_rows;
    double *cols = (double *)malloc(sizeof(double) * 5 * (size_t)n);
    if (!cols) {
        wmpc_table_free(&t);
        return fmi3Error;
    }
    for (long i = 0; i < n; i++)
        for (int j = 0; j < 5; j++) cols[j * n + i] = t.data[i * 5 + j];
    int closed = t.closed > 0;
    wmpc_obs_reference *ref = NULL;
    rc = wmpc_obs_reference_create((int)n, cols, cols + n, cols + 2 * n, cols + 3 * n, cols + 4 * n,
                                   closed ? t.length : cols[n - 1], closed, &ref);
    free(cols);
    wmpc_table_free(&t);
    if (rc != WMPC_OBS_OK) {
        fmi3_node_log(app->node, fmi3Error, "reference_file '%s': %s", path,
                      rc == WMPC_OBS_NO_MEMORY ? "out of memory"
                                               : "rejected (non-finite values, s not increasing, or length <= last s)");
        return fmi3Error;
    }
    wmpc_obs_reference_free(app->ref);
    app->ref = ref;
    return fmi3OK;
}

/* SecOC (wmpc_secoc.c on OpenSSL libcrypto) where the binary is built with WMPC_SECOC; a rebuild from the
 * sources alone (fmpy's, which links no external library) has none and refuses a key */
#ifdef WMPC_SECOC
static void secoc_close(App *app) {
    wmpc_secoc_free(app->sec_select);
    app->sec_select = NULL;
}

static int secoc_open(App *app) {
    secoc_close(app);
    if (!app->secoc_key[0]) {
        fmi3_node_log(app->node, fmi3Warning, "SecOC off: WeightSelect is not authenticated (unsafe)");
        return 1;
    }
    uint8_t key[WMPC_SECOC_KEY_BYTES];
    int m = WMPC_MSG_WEIGHT_SELECT;
    wmpc_secoc_spec s = {wmpc_msg_secoc_data_id[m], wmpc_msg_secoc_mac_bits[m], wmpc_msg_secoc_fv_tx_bits[m],
                         WMPC_FRAME_SIZE, 64, 1};
    if (!wmpc_msg_secoc_mac_bits[m] || wmpc_secoc_key_from_hex(app->secoc_key, key) != 0 ||
        !(app->sec_select = wmpc_secoc_create(&s, key))) {
        fmi3_node_log(app->node, fmi3Error, "secoc_key_weight_select: not a key, or libcrypto failed");
        return 0;
    }
    return 1;
}

static int secoc_protect(App *app, uint8_t *frame) {
    return app->sec_select ? wmpc_secoc_protect(app->sec_select, frame, frame) : WMPC_SECOC_OK;
}

static int key_ok(const char *hex) {
    uint8_t key[WMPC_SECOC_KEY_BYTES];
    return wmpc_secoc_key_from_hex(hex, key) == 0;
}
#else
static void secoc_close(App *app) { (void)app; }

static int secoc_open(App *app) {
    if (app->secoc_key[0]) {
        fmi3_node_log(app->node, fmi3Error, "secoc_key_weight_select: this binary has no SecOC (build it with "
                      "wmpc_secoc.c, -DWMPC_SECOC and libcrypto)");
        return 0;
    }
    fmi3_node_log(app->node, fmi3Warning, "SecOC off: WeightSelect is not authenticated (unsafe)");
    return 1;
}

static int secoc_protect(App *app, uint8_t *frame) {
    (void)app;
    (void)frame;
    return WMPC_SECOC_OK;
}

static int key_ok(const char *hex) { return strlen(hex) == 2 * WMPC_SECOC_KEY_BYTES && strspn(hex, "0123456789abcdefABCDEF") == strlen(hex); }
#endif

fmi3Status App_ExitInitializationMode(App *app) {
    if (load_reference(app) != fmi3OK) return fmi3Error;
    if (!secoc_open(app)) return fmi3Error;
    node_reset(app);
    app->initialized = 1;
    return fmi3OK;
}

/* ------------------------------------------------------------------ a step */

static int rx_index(int msg) {
    for (int i = 0; i < N_RX; i++)
        if (rx_msg[i] == msg) return i;
    return -1;
}

/* step 1: the frames of this cycle, in arrival order (PolicyNode.valid_frames) */
static void receive(App *app, long k) {
    lsbus_terminal *t = &app->term;
    for (int q = 0; q < t->n_queue; q++) {
        const lsbus_rx_frame *f = &t->queue[q];
        int ri = rx_index(wmpc_msg_index(f->id));
        if (ri < 0) continue; /* not a frame this node listens to */
        int st = wmpc_e2e_check(&app->rx[ri], f->data, f->size, k);
        if (!WMPC_E2E_STATUS_OK(st)) {
            app->rejected[wmpc_e2e_reason(st)]++;
            continue;
        }
        switch (ri) {
        case RX_POSITION: {
            wmpc_veh_position p;
            if (wmpc_decode_veh_position(f->data, f->size, &p) == 0) wmpc_policy_ecu_position(&app->ecu, p.pos_x, p.pos_y);
            break;
        }
        case RX_MOTION: {
            wmpc_veh_motion m;
            if (wmpc_decode_veh_motion(f->data, f->size, &m) == 0) wmpc_policy_ecu_motion(&app->ecu, m.v_lon);
            break;
        }
        case RX_STATUS: {
            wmpc_nmpc_status s;
            if (wmpc_decode_nmpc_status(f->data, f->size, &s) == 0)
                wmpc_policy_ecu_deviation(&app->ecu, s.lat_dev, s.vel_dev);
            break;
        }
        default: {
            wmpc_nmpc_diag d;
            if (wmpc_decode_nmpc_diag(f->data, f->size, &d) == 0) wmpc_policy_ecu_path_s(&app->ecu, d.path_s);
            break;
        }
        }
    }
    t->n_queue = 0;
}

static void send_select(App *app, int set) {
    uint8_t frame[WMPC_MAX_FRAME_SIZE];
    wmpc_weight_select ws = {(double)APP_POLICY_STATE, (double)set, (double)WMPC_POLICY_CATALOG_HASH32};
    if (wmpc_encode_weight_select(&ws, app->counter, frame, &app->saturated) != 0) {
        app->tx_errors++;
        fmi3_node_log(app->node, fmi3Warning, "WeightSelect: not encodable; not sent");
        return;
    }
    app->counter = (app->counter + 1) & 0xFu;
    if (secoc_protect(app, frame) != WMPC_SECOC_OK) {
        app->tx_errors++;
        fmi3_node_log(app->node, fmi3Error, "WeightSelect: SecOC freshness exhausted or libcrypto failed; not sent");
        return;
    }
    lsbus_terminal_send(&app->term, wmpc_msg_frame_id[WMPC_MSG_WEIGHT_SELECT], frame,
                        wmpc_msg_size[WMPC_MSG_WEIGHT_SELECT]);
}

fmi3Status App_DoStep(App *app, double t, double h, bool *tx_pending) {
    if (!app->initialized) {
        fmi3_node_log(app->node, fmi3Error, "fmi3DoStep: not initialised");
        return fmi3Error;
    }
    long k = rounded(t / NODE_STEP_SIZE);
    app->cycle = k;
    receive(app, k);
    int set = -1;
    long refused = app->ecu.refused;
    int ev = wmpc_policy_ecu_cycle(&app->ecu, k, &set);
    if (app->ecu.refused > refused) {
        if (ev == WMPC_POLICY_ECU_HELD)
            fmi3_node_log(app->node, fmi3Warning, "cycle %ld: the policy refused the observation (not finite); "
                          "holding set %d", k, set);
        else
            fmi3_node_log(app->node, fmi3Warning, "cycle %ld: the policy refused the observation (not finite); no "
                          "decision to hold yet (the controller keeps its default set)", k);
    }
    if (ev != WMPC_POLICY_ECU_NONE) {
        app->set_index = set;
        send_select(app, set);
    }
    *tx_pending = lsbus_terminal_end_step(&app->term);
    app->time = t + h;
    return fmi3OK;
}

fmi3Status App_UpdateDiscreteStates(App *app) {
    lsbus_terminal_update(&app->term);
    return fmi3OK;
}

void App_EnterStepMode(App *app) { lsbus_terminal_enter_step_mode(&app->term); }

/* ------------------------------------------------------------------ variables */

#define UNKNOWN_VR(fn, vr)                                                                       \
    do {                                                                                         \
        fmi3_node_log(app->node, fmi3Error, "%s: no variable with valueReference %u of this type", \
                      fn, (unsigned)(vr));                                                       \
        return fmi3Error;                                                                        \
    } while (0)

fmi3Status App_SetFloat64(App *app, fmi3ValueReference vr, double value) {
    (void)value;
    UNKNOWN_VR("fmi3SetFloat64 (the policy node has no Float64 inputs or parameters)", vr);
}

fmi3Status App_GetFloat64(App *app, fmi3ValueReference vr, double *v) {
    const int decided = app->ecu.decisions > 0 || app->ecu.refused > 0;
    switch (vr) {
    case VR_TIME: *v = app->time; break;
    case VR_PATH_S: *v = decided ? app->ecu.s : 0.0; break;
    case VR_OBS_V: *v = decided ? (double)app->ecu.obs[0] : 0.0; break;
    case VR_OBS_RMS_LAT: *v = decided ? (double)app->ecu.obs[1] : 0.0; break;
    case VR_OBS_RMS_VEL: *v = decided ? (double)app->ecu.obs[2] : 0.0; break;
    default: UNKNOWN_VR("fmi3GetFloat64", vr);
    }
    return fmi3OK;
}

fmi3Status App_SetInt32(App *app, fmi3ValueReference vr, int32_t value) {
    (void)value;
    UNKNOWN_VR("fmi3SetInt32 (the policy node has no Int32 inputs or parameters)", vr);
}

fmi3Status App_GetInt32(App *app, fmi3ValueReference vr, int32_t *v) {
    long rej = 0;
    switch (vr) {
    case VR_SET_INDEX: *v = app->set_index; break;
    case VR_DECISIONS: *v = i32(app->ecu.decisions); break;
    case VR_REFUSED: *v = i32(app->ecu.refused); break;
    case VR_REJECTED_FRAMES:
        for (int r = 0; r < WMPC_REJECT_N; r++) rej += app->rejected[r];
        *v = i32(rej);
        break;
    case VR_REJECTED_CRC: *v = i32(app->rejected[WMPC_REJECT_CRC]); break;
    case VR_REJECTED_COUNTER: *v = i32(app->rejected[WMPC_REJECT_COUNTER]); break;
    case VR_REJECTED_LENGTH: *v = i32(app->rejected[WMPC_REJECT_LENGTH]); break;
    case VR_FORMAT_ERRORS: *v = i32(app->term.format_errors); break;
    case VR_FRAMES_RECEIVED: *v = i32(app->term.frames_received); break;
    case VR_FRAMES_DROPPED: *v = i32(lsbus_terminal_dropped(&app->term)); break;
    case VR_N_SETS: *v = WMPC_POLICY_N_ACTIONS; break;
    default: UNKNOWN_VR("fmi3GetInt32", vr);
    }
    return fmi3OK;
}

fmi3Status App_GetUInt32(App *app, fmi3ValueReference vr, uint32_t *v) {
    if (vr != VR_CATALOG_HASH32) UNKNOWN_VR("fmi3GetUInt32", vr);
    *v = wmpc_policy_catalog_hash32();
    return fmi3OK;
}

fmi3Status App_GetBoolean(App *app, fmi3ValueReference vr, bool *v) {
    (void)v;
    UNKNOWN_VR("fmi3GetBoolean (the policy node has no Boolean variables)", vr);
}

fmi3Status App_GetString(App *app, fmi3ValueReference vr, const char **v) {
    switch (vr) {
    case VR_REFERENCE_FILE: *v = app->reference_file; break;
    case VR_CATALOG_HASH: *v = wmpc_policy_catalog_hash(); break;
    case VR_ONNX_SHA256: *v = wmpc_policy_onnx_sha256(); break;
    case VR_SECOC_KEY_WEIGHT_SELECT: *v = app->secoc_key; break;
    default: UNKNOWN_VR("fmi3GetString", vr);
    }
    return fmi3OK;
}

fmi3Status App_SetString(App *app, fmi3ValueReference vr, const char *value) {
    if (vr == VR_SECOC_KEY_WEIGHT_SELECT) {
        if (app->initialized || !value || (value[0] && !key_ok(value))) {
            fmi3_node_log(app->node, fmi3Error, "fmi3SetString secoc_key_weight_select: 32 hex digits (or empty), "
                          "before initialization");
            return fmi3Error;
        }
        snprintf(app->secoc_key, sizeof(app->secoc_key), "%s", value);
        return fmi3OK;
    }
    if (vr != VR_REFERENCE_FILE) UNKNOWN_VR("fmi3SetString", vr);
    if (app->initialized) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetString reference_file: a fixed parameter, set before "
                      "initialization");
        return fmi3Error;
    }
    if (!value || !value[0] || strlen(value) >= sizeof(app->reference_file)) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetString reference_file: empty or longer than %zu characters; kept "
                      "'%s'", sizeof(app->reference_file) - 1, app->reference_file);
        return fmi3Error;
    }
    snprintf(app->reference_file, sizeof(app->reference_file), "%s", value);
    return fmi3OK;
}

fmi3Status App_SetBinary(App *app, fmi3ValueReference vr, const uint8_t *value, size_t size) {
    if (vr != VR_CAN_RX_DATA) UNKNOWN_VR("fmi3SetBinary", vr);
    return lsbus_terminal_set_rx(&app->term, value, size, "CAN.Rx_Data");
}

fmi3Status App_GetBinary(App *app, fmi3ValueReference vr, const uint8_t **value, size_t *size) {
    if (vr != VR_CAN_TX_DATA) UNKNOWN_VR("fmi3GetBinary", vr);
    return lsbus_terminal_get_tx(&app->term, value, size, "CAN.Tx_Data");
}

fmi3Status App_SetClock(App *app, fmi3ValueReference vr, bool active) {
    if (vr != VR_CAN_RX_CLOCK) UNKNOWN_VR("fmi3SetClock (the input clock is CAN.Rx_Clock)", vr);
    lsbus_terminal_set_rx_clock(&app->term, active);
    return fmi3OK;
}

fmi3Status App_GetClock(App *app, fmi3ValueReference vr, bool *active) {
    if (vr != VR_CAN_TX_CLOCK) UNKNOWN_VR("fmi3GetClock (the output clock is CAN.Tx_Clock)", vr);
    *active = lsbus_terminal_get_tx_clock(&app->term);
    return fmi3OK;
}
