/*
 * App.c - the vehicle (PLANT) as an FMI-LS-BUS CAN node: the plant step of the FMI 2.0 plant FMU (the
 * same CasADi-generated plant_step.c and fmu_config.h variable table, wmpc_fmi.export.fmu) behind one CAN
 * terminal, behaving as wmpc_fmi.can.nodes.PlantNode. fmi3_node.c holds the FMI state machine.
 *
 * Initial event (leaving Initialization Mode): the state starts at the initial-state parameters and the
 * node sends VehPosition, VehMotion, VehDynamics (CAN.Tx_Clock ticks in that first Event Mode).
 * Each 20 ms step (cycle k = t / 20 ms): the newest ActuatorCmd received before the step that passes its
 * E2E check is applied (without one the last command is held, counted in cmd_missing), the plant steps
 * once (RK4 sub-steps, the FMI 2.0 FMU's numerics), and the state estimate - the moving average of the
 * states after each step the loop profile prescribes, or the state itself - goes out in the three state
 * frames at the end of the step.
 *
 * The CAN terminal (Rx/Tx, Format Errors for malformed operations) is lsbus_terminal.c. All buffers are fixed arrays;
 * the generated functions' work arrays are allocated in App_Instantiate; the step allocates nothing.
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3_node.h"
#include "fmu_config.h"
#include "lsbus_can.h"
#include "lsbus_terminal.h"
#include "config.h"
#include "wmpc_messages.h"
#include "wmpc_node_util.h"
#include "wmpc_secoc.h"
#include PLANT_STEP_HEADER
#include "plant_perturb.h"

#define EST_MAX 64

struct App {
    fmi3_node *node;
    double v[FMU_NV];  /* fmu_config.h layout: time | inputs (the received command) | states | derived | parameters
                          | initial states | perturbation parameters | applied command | measured states */
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    double x_next[FMU_NX], derived[FMU_ND];
    pp_actuators act; /* delay and lag of the applied command, noise of the sent state (plant_perturb.h) */
    int initialized;
    /* state estimate (wmpc_fmi.mpc.profile.MovingAverageEstimator over the 7 states) */
    double est[EST_MAX][FMU_NX];
    long est_n;
    double xs[FMU_NX];
    /* bus */
    lsbus_terminal term;
    wmpc_e2e_rx rx_cmd;
    unsigned counter[WMPC_N_MSG];
    long cmd_missing, rejected[WMPC_REJECT_N], tx_errors, steps;
    unsigned saturated;
    char secoc_key[2 * WMPC_SECOC_KEY_BYTES + 1]; /* ActuatorCmd's SecOC key, hex ("" = not verified) */
    wmpc_secoc *sec_cmd;                          /* keyed once at initialization */
};

static const int est_window[FMU_NX] = APP_ESTIMATOR_WINDOWS;

static int all_finite(const double *x, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

static int eval_derived(App *app) {
    app->arg[0] = app->v + FMU_VR_X;
    app->arg[1] = app->v + FMU_VR_U;
    app->arg[2] = app->v + FMU_VR_P;
    app->res[0] = app->v + FMU_VR_D;
    return PLANT_DERIVED(app->arg, app->res, app->iw, app->w, 0);
}

static void estimate(App *app) { /* add the measured state after a step; xs = the average of the last w (fewer at
                                   first) */
    if (!APP_ESTIMATOR) {
        memcpy(app->xs, app->v + FMU_VR_XM, sizeof(app->xs));
        return;
    }
    long cap = 1;
    for (int j = 0; j < FMU_NX; j++)
        if (est_window[j] > cap) cap = est_window[j];
    memcpy(app->est[app->est_n % cap], app->v + FMU_VR_XM, sizeof(app->est[0]));
    app->est_n++;
    for (int j = 0; j < FMU_NX; j++) {
        long k = app->est_n < est_window[j] ? app->est_n : est_window[j];
        double s = 0.0;
        for (long i = app->est_n - k; i < app->est_n; i++) s += app->est[i % cap][j];
        app->xs[j] = s / (double)k;
    }
}

static void node_reset(App *app) {
    lsbus_terminal_reset(&app->term, app->node);
    wmpc_e2e_rx_init(&app->rx_cmd, WMPC_MSG_ACTUATOR_CMD, 1, 16);
    if (app->sec_cmd) { /* SecOC between the CRC and the counter check, as the Python plant node */
        wmpc_secoc_set_freshness(app->sec_cmd, 0);
        app->rx_cmd.verify = wmpc_secoc_verify_hook;
        app->rx_cmd.verify_ctx = app->sec_cmd;
    }
    memset(app->counter, 0, sizeof(app->counter));
    app->cmd_missing = app->tx_errors = app->steps = 0;
    memset(app->rejected, 0, sizeof(app->rejected));
    app->saturated = 0;
    app->est_n = 0;
}

App *App_Instantiate(fmi3_node *node) {
    App *app = (App *)calloc(1, sizeof(App));
    if (!app) return NULL;
    app->node = node;
    casadi_int n_arg, n_res, n_iw, n_w, a2, r2, i2, w2;
    PLANT_STEP_WORK(&n_arg, &n_res, &n_iw, &n_w);
    PLANT_DERIVED_WORK(&a2, &r2, &i2, &w2);
    if (a2 > n_arg) n_arg = a2;
    if (r2 > n_res) n_res = r2;
    if (i2 > n_iw) n_iw = i2;
    if (w2 > n_w) n_w = w2;
    app->arg = (const casadi_real **)calloc((size_t)n_arg + 1, sizeof(casadi_real *));
    app->res = (casadi_real **)calloc((size_t)n_res + 1, sizeof(casadi_real *));
    app->iw = (casadi_int *)calloc((size_t)n_iw + 1, sizeof(casadi_int));
    app->w = (casadi_real *)calloc((size_t)n_w + 1, sizeof(casadi_real));
    if (!app->arg || !app->res || !app->iw || !app->w) {
        App_Free(app);
        return NULL;
    }
    App_Reset(app);
    return app;
}

void App_Free(App *app) {
    if (!app) return;
    wmpc_secoc_free(app->sec_cmd);
    free((void *)app->arg);
    free(app->res);
    free(app->iw);
    free(app->w);
    free(app);
}

fmi3Status App_Reset(App *app) {
    memcpy(app->v, fmu_start, sizeof(app->v));
    app->initialized = 0;
    wmpc_secoc_free(app->sec_cmd);
    app->sec_cmd = NULL;
    app->secoc_key[0] = '\0';
    node_reset(app);
    return fmi3OK;
}

static void send(App *app, int msg, int rc, const uint8_t *frame) {
    if (rc != 0) {
        app->tx_errors++;
        fmi3_node_log(app->node, fmi3Warning, "frame 0x%03x: a value is not finite; not sent",
                      (unsigned)wmpc_msg_frame_id[msg]);
        return;
    }
    app->counter[msg] = (app->counter[msg] + 1) & 0xFu;
    lsbus_terminal_send(&app->term, wmpc_msg_frame_id[msg], frame, wmpc_msg_size[msg]);  /* no room: counted */
}

static void send_state(App *app) { /* PlantNode.send_state: the estimate, a_lat from the plant */
    const double *x = app->xs;
    double a_lat = isfinite(app->v[FMU_VR_D + 1]) ? app->v[FMU_VR_D + 1] : x[3] * x[5];
    uint8_t f[WMPC_MAX_FRAME_SIZE];
    wmpc_veh_position p = {x[0], x[1]};
    send(app, WMPC_MSG_VEH_POSITION,
         wmpc_encode_veh_position(&p, app->counter[WMPC_MSG_VEH_POSITION], f, &app->saturated), f);
    wmpc_veh_motion m = {wmpc_wrap_angle(x[2]), x[3], x[4]};
    send(app, WMPC_MSG_VEH_MOTION, wmpc_encode_veh_motion(&m, app->counter[WMPC_MSG_VEH_MOTION], f, &app->saturated), f);
    wmpc_veh_dynamics d = {x[5], x[6], a_lat};
    send(app, WMPC_MSG_VEH_DYNAMICS,
         wmpc_encode_veh_dynamics(&d, app->counter[WMPC_MSG_VEH_DYNAMICS], f, &app->saturated), f);
}

fmi3Status App_ExitInitializationMode(App *app) {
    wmpc_secoc_free(app->sec_cmd);
    app->sec_cmd = NULL;
    if (app->secoc_key[0]) {
        uint8_t key[WMPC_SECOC_KEY_BYTES];
        int m = WMPC_MSG_ACTUATOR_CMD;
        wmpc_secoc_spec s = {wmpc_msg_secoc_data_id[m], wmpc_msg_secoc_mac_bits[m], wmpc_msg_secoc_fv_tx_bits[m],
                             WMPC_FRAME_SIZE, 64, 1};
        if (!wmpc_msg_secoc_mac_bits[m] || wmpc_secoc_key_from_hex(app->secoc_key, key) != 0 ||
            !(app->sec_cmd = wmpc_secoc_create(&s, key))) {
            fmi3_node_log(app->node, fmi3Error, "secoc_key_actuator_cmd: not a key, or libcrypto failed");
            return fmi3Error;
        }
    } else {
        fmi3_node_log(app->node, fmi3Warning, "SecOC off: ActuatorCmd is not verified (unsafe)");
    }
    node_reset(app);
    memcpy(app->v + FMU_VR_X, app->v + FMU_VR_X0, FMU_NX * sizeof(double));
    app->v[FMU_VR_U] = app->v[FMU_VR_U + 1] = 0.0;
    app->v[0] = 0.0;
    if (eval_derived(app) != 0) return fmi3Error;
    pp_init(&app->act, app->v + FMU_VR_PT, app->v + FMU_VR_UA);
    pp_measure(app->v + FMU_VR_PT, 0, app->v + FMU_VR_X, app->v + FMU_VR_XM);
    /* the estimator's reset: the state itself (PlantNode.reset); without an estimator the measured state */
    memcpy(app->xs, app->v + (APP_ESTIMATOR ? FMU_VR_X : FMU_VR_XM), sizeof(app->xs));
    app->initialized = 1;
    send_state(app);  /* the initial event: the first state frames (Tx_Clock ticks in this Event Mode) */
    lsbus_terminal_end_step(&app->term);
    return fmi3OK;
}

/* ------------------------------------------------------------------ receiving (as the controller node) */

fmi3Status App_DoStep(App *app, double t, double h, bool *tx_pending) {
    if (!app->initialized) {
        fmi3_node_log(app->node, fmi3Error, "fmi3DoStep: not initialised");
        return fmi3Error;
    }
    long k = (long)floor(t / NODE_STEP_SIZE + 0.5);
    /* 1. the newest valid command (PlantNode.step) */
    int got = 0;
    for (int q = 0; q < app->term.n_queue; q++) {
        const lsbus_rx_frame *f = &app->term.queue[q];
        if (wmpc_msg_index(f->id) != WMPC_MSG_ACTUATOR_CMD) continue;
        int st = wmpc_e2e_check(&app->rx_cmd, f->data, f->size, k);
        if (!WMPC_E2E_STATUS_OK(st)) {
            app->rejected[wmpc_e2e_reason(st)]++;
            continue;
        }
        wmpc_actuator_cmd c;
        if (wmpc_decode_actuator_cmd(f->data, f->size, &c) != 0) continue;
        app->v[FMU_VR_U] = c.accel_req;
        app->v[FMU_VR_U + 1] = c.steer_rate_req;
        got = 1;
    }
    app->term.n_queue = 0;
    if (!got) app->cmd_missing++;
    /* 2. one plant step, behind the actuators' delay and lag */
    double *v = app->v;
    pp_actuators act_before = app->act;
    pp_actuate(&app->act, v + FMU_VR_U, v + FMU_VR_UA);
    app->arg[0] = v + FMU_VR_X;
    app->arg[1] = v + FMU_VR_UA;
    app->arg[2] = v + FMU_VR_P;
    app->res[0] = app->x_next;
    app->res[1] = app->derived;
    if (PLANT_STEP(app->arg, app->res, app->iw, app->w, 0) != 0 || !all_finite(app->x_next, FMU_NX) ||
        !all_finite(app->derived, FMU_ND)) {
        app->act = act_before;
        fmi3_node_log(app->node, fmi3Error, "fmi3DoStep: plant step at t = %.6g s gave a non-finite state; state "
                      "not advanced", t);
        return fmi3Error;
    }
    memcpy(v + FMU_VR_X, app->x_next, sizeof(app->x_next));
    memcpy(v + FMU_VR_D, app->derived, sizeof(app->derived));
    app->steps++;
    pp_measure(v + FMU_VR_PT, (uint64_t)app->steps, v + FMU_VR_X, v + FMU_VR_XM);
    v[0] = t + h;
    /* 3. the estimate goes out */
    estimate(app);
    send_state(app);
    *tx_pending = lsbus_terminal_end_step(&app->term);
    return fmi3OK;
}

fmi3Status App_UpdateDiscreteStates(App *app) {
    lsbus_terminal_update(&app->term);
    return fmi3OK;
}

void App_EnterStepMode(App *app) { lsbus_terminal_enter_step_mode(&app->term); }

/* ------------------------------------------------------------------ variables */

#define UNKNOWN_VR(fn, vr)                                                                         \
    do {                                                                                           \
        fmi3_node_log(app->node, fmi3Error, "%s: no variable with valueReference %u of this type", \
                      fn, (unsigned)(vr));                                                         \
        return fmi3Error;                                                                          \
    } while (0)

fmi3Status App_GetFloat64(App *app, fmi3ValueReference vr, double *value) {
    if (vr >= FMU_NV) UNKNOWN_VR("fmi3GetFloat64", vr);
    if (!app->initialized && vr >= FMU_VR_X && vr < FMU_VR_P)  /* before the start: the initial state */
        *value = vr < FMU_VR_D ? app->v[FMU_VR_X0 + (vr - FMU_VR_X)] : app->v[vr];
    else
        *value = app->v[vr];
    return fmi3OK;
}

fmi3Status App_SetFloat64(App *app, fmi3ValueReference vr, double value) {
    if (vr >= FMU_NV || fmu_kind[vr] != 'p') {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetFloat64: valueReference %u is not a parameter (the command "
                      "comes over CAN)", (unsigned)vr);
        return fmi3Error;
    }
    if (app->initialized) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetFloat64 %s: a fixed parameter, set before initialization",
                      fmu_name[vr]);
        return fmi3Error;
    }
    if (!isfinite(value) || value < fmu_min[vr] || value > fmu_max[vr]) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetFloat64 %s = %g: must be finite and in [%g, %g]; kept %g",
                      fmu_name[vr], value, fmu_min[vr], fmu_max[vr], app->v[vr]);
        return fmi3Error;
    }
    if ((int)vr == FMU_VR_SEED && value != floor(value)) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetFloat64 %s = %.17g: must be a whole number; kept %g", fmu_name[vr],
                      value, app->v[vr]);
        return fmi3Error;
    }
    app->v[vr] = value;
    return fmi3OK;
}

fmi3Status App_GetInt32(App *app, fmi3ValueReference vr, int32_t *v) {
    long x;
    switch (vr) {
    case VR_CMD_MISSING: x = app->cmd_missing; break;
    case VR_REJECTED_CRC: x = app->rejected[WMPC_REJECT_CRC]; break;
    case VR_REJECTED_COUNTER: x = app->rejected[WMPC_REJECT_COUNTER]; break;
    case VR_REJECTED_LENGTH: x = app->rejected[WMPC_REJECT_LENGTH]; break;
    case VR_FORMAT_ERRORS: x = app->term.format_errors; break;
    case VR_FRAMES_DROPPED: x = lsbus_terminal_dropped(&app->term); break;
    case VR_SATURATED_SIGNALS: x = (long)app->saturated; break;
    case VR_REJECTED_SECOC_MAC: x = app->rejected[WMPC_REJECT_SECOC_MAC]; break;
    case VR_REJECTED_SECOC_FRESHNESS: x = app->rejected[WMPC_REJECT_SECOC_FRESHNESS]; break;
    default: UNKNOWN_VR("fmi3GetInt32", vr);
    }
    *v = x > 2147483647L ? 2147483647 : (int32_t)x;
    return fmi3OK;
}

fmi3Status App_SetInt32(App *app, fmi3ValueReference vr, int32_t value) {
    (void)value;
    UNKNOWN_VR("fmi3SetInt32", vr);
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
    if (vr != VR_SECOC_KEY_ACTUATOR_CMD) UNKNOWN_VR("fmi3GetString", vr);
    *v = app->secoc_key;
    return fmi3OK;
}

fmi3Status App_SetString(App *app, fmi3ValueReference vr, const char *value) {
    if (vr != VR_SECOC_KEY_ACTUATOR_CMD) UNKNOWN_VR("fmi3SetString", vr);
    uint8_t key[WMPC_SECOC_KEY_BYTES];
    if (app->initialized || !value || (value[0] && wmpc_secoc_key_from_hex(value, key) != 0)) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetString secoc_key_actuator_cmd: 32 hex digits (or empty), "
                      "before initialization");
        return fmi3Error;
    }
    snprintf(app->secoc_key, sizeof(app->secoc_key), "%s", value);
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
    *active = lsbus_terminal_get_tx_clock(&app->term); /* active once per activation */
    return fmi3OK;
}
