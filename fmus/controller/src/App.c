/*
 * App.c - the motion-control ECU (NMPC_ECU) as an FMI-LS-BUS CAN node: the behaviour of
 * wmpc_fmi.can.nodes.ControllerNode in C around the exported controller package (wmpc_controller.h, the
 * same C and catalog table as `wmpc export controller`). fmi3_node.c holds the FMI state machine.
 *
 * Each 20 ms step (cycle k = t / 20 ms):
 *   1. the frames received in Event Mode before the step (LS-BUS CAN transmit operations) are checked in
 *      arrival order: E2E profile 2 (length, CRC, counter), then WeightSelect's catalog hash and set index;
 *      rejected frames are counted by reason; a valid WeightSelect selects its set;
 *   2. a selection older than select_overdue_s is HOLD, older than select_timeout_s falls back to the
 *      start set (counted);
 *   3. the vehicle state: assembled once from the three state frames, then extrapolated on the kinematics
 *      of the single-track model and overwritten by each fresh frame (heading unwrapped against the last);
 *      a state whose newest fresh frame is older than stale_max_s latches the driver's blind safe stop;
 *   4. the NMPC steps on [state, a_seen] (a_seen: the commanded acceleration averaged as the loop profile
 *      says) and the node sends ActuatorCmd, NmpcStatus and NmpcDiag (Tx clock at the end of the step).
 *
 * The CAN terminal (Rx/Tx Binaries and clocks, Format Errors for malformed operations) is lsbus_terminal.c,
 * shared with the other node FMUs. All buffers are fixed arrays in the App; the step allocates nothing (the reference and the solver are allocated in
 * App_Instantiate / App_ExitInitializationMode).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"
#include "fmi3_node.h"
#include "lsbus_can.h"
#include "lsbus_terminal.h"
#include "wmpc_controller.h"
#include "wmpc_csv.h"
#include "wmpc_delay.h"
#include "wmpc_messages.h"
#include "wmpc_node_util.h"
#include "wmpc_secoc.h"

#define PATH_MAX_LEN 4096

enum node_state { NODE_NORMAL = 0, NODE_EXTRAPOLATING = 1, NODE_SAFE_STOP = 2, NODE_NO_STATE = 3 };
enum select_state { SELECT_DEFAULT = 0, SELECT_VALID = 1, SELECT_HOLD = 2, SELECT_FALLBACK = 3 };
enum cmd_mode { CMD_NMPC = 0, CMD_FALLBACK_PLAN = 1, CMD_SAFE_STOP = 2 };
#define N_STATE_MSG 3

struct App {
    fmi3_node *node;
    wmpc_controller *ctrl;
    /* parameters */
    double select_timeout_s, select_overdue_s, stale_max_s, safe_stop_decel, model_delay_s;
    int32_t start_set;
    char reference_file[PATH_MAX_LEN];
    char secoc_key_cmd[2 * WMPC_SECOC_KEY_BYTES + 1], secoc_key_select[2 * WMPC_SECOC_KEY_BYTES + 1]; /* "" = off */
    wmpc_secoc *sec_cmd, *sec_select; /* SecOC streams (keyed once at initialization; NULL: off) */
    int initialized;
    /* derived */
    long stale_max, timeout, overdue;
    /* bus */
    lsbus_terminal term;
    wmpc_e2e_rx rx_state[N_STATE_MSG], rx_select;
    unsigned counter[WMPC_N_MSG];
    /* node state (ControllerNode) */
    int has_state, have_part[N_STATE_MSG];
    wmpc_veh_position part_pos;
    wmpc_veh_motion part_motion;
    wmpc_veh_dynamics part_dyn;
    double xhat[7], x_seen[8];
    long age[N_STATE_MSG];
    double a, a_seen, cmd[2];
    double a_hist[APP_A_WINDOW > 0 ? APP_A_WINDOW : 1];
    long a_n;
    long rejected[WMPC_REJECT_N];
    long fallbacks, selections, extrapolated, safe_stop_cycle, last_select;
    int safe_stop, select_state, node_state, cmd_mode, has_record, status;
    wmpc_info info;
    /* diagnostics */
    long tx_errors;
    unsigned saturated;
    long cycle;
    double time;
};

/* ------------------------------------------------------------------ helpers (as in wmpc_fmi.can.nodes) */

#define wrap_angle wmpc_wrap_angle

static double resistance_decel(double v) { return APP_DRAG_PER_MASS * v * v + APP_ROLL_DECEL * tanh(v / 0.5); }

static void extrapolate(const double x[7], double a, double delta_dot, double dt, double resistance, double out[7]) {
    double px = x[0], py = x[1], psi = x[2], v = x[3], vy = x[4], r = x[5], d = x[6];
    double c = cos(psi), s = sin(psi);
    out[0] = px + (v * c - vy * s) * dt;
    out[1] = py + (v * s + vy * c) * dt;
    out[2] = psi + r * dt;
    double vn = v + (a - resistance) * dt;
    out[3] = vn > 0.0 ? vn : 0.0;
    out[4] = vy;
    out[5] = r;
    double dn = d + delta_dot * dt;
    if (dn < -APP_DELTA_MAX) dn = -APP_DELTA_MAX;
    out[6] = dn < APP_DELTA_MAX ? dn : APP_DELTA_MAX;
}

static double a_estimate(App *app, double a) { /* MovingAverageEstimator of one channel, oldest first */
    if (APP_A_WINDOW <= 0) return a;
    app->a_hist[app->a_n % APP_A_WINDOW] = a;
    app->a_n++;
    long k = app->a_n < APP_A_WINDOW ? app->a_n : APP_A_WINDOW;
    double s = 0.0;
    for (long i = app->a_n - k; i < app->a_n; i++) s += app->a_hist[i % APP_A_WINDOW];
    return s / (double)k;
}

static long rounded(double x) { return (long)floor(x + 0.5); } /* round() of non-negative Python floats */

/* ------------------------------------------------------------------ lifecycle */

static void node_reset(App *app) {
    lsbus_terminal_reset(&app->term, app->node);
    wmpc_e2e_rx_init(&app->rx_state[0], WMPC_MSG_VEH_POSITION, 1, 16);
    wmpc_e2e_rx_init(&app->rx_state[1], WMPC_MSG_VEH_MOTION, 1, 16);
    wmpc_e2e_rx_init(&app->rx_state[2], WMPC_MSG_VEH_DYNAMICS, 1, 16);
    wmpc_e2e_rx_init(&app->rx_select, WMPC_MSG_WEIGHT_SELECT, 0, 1000000000L);
    if (app->sec_select) { /* SecOC between the CRC and the counter check, as the Python receiver */
        wmpc_secoc_set_freshness(app->sec_select, 0);
        app->rx_select.verify = wmpc_secoc_verify_hook;
        app->rx_select.verify_ctx = app->sec_select;
    }
    if (app->sec_cmd) wmpc_secoc_set_freshness(app->sec_cmd, 0);
    memset(app->counter, 0, sizeof(app->counter));
    app->has_state = 0;
    memset(app->have_part, 0, sizeof(app->have_part));
    memset(app->xhat, 0, sizeof(app->xhat));
    memset(app->x_seen, 0, sizeof(app->x_seen));
    memset(app->age, 0, sizeof(app->age));
    app->a = app->a_seen = 0.0;
    app->cmd[0] = app->cmd[1] = 0.0;
    app->a_n = 0;
    memset(app->rejected, 0, sizeof(app->rejected));
    app->fallbacks = app->selections = app->extrapolated = 0;
    app->safe_stop_cycle = -1;
    app->last_select = -1;
    app->safe_stop = 0;
    app->select_state = SELECT_DEFAULT;
    app->node_state = NODE_NO_STATE;
    app->cmd_mode = CMD_NMPC;
    app->has_record = 0;
    app->status = WMPC_NAN_STATE;
    memset(&app->info, 0, sizeof(app->info));
    app->tx_errors = 0;
    app->saturated = 0;
    app->cycle = 0;
    app->time = 0.0;
}

static void set_defaults(App *app) {
    app->select_timeout_s = APP_SELECT_TIMEOUT_S;
    app->select_overdue_s = APP_SELECT_OVERDUE_S;
    app->stale_max_s = APP_STALE_MAX_S;
    app->safe_stop_decel = APP_SAFE_STOP_DECEL;
    app->model_delay_s = wmpc_controller_model_delay(app->ctrl); /* the package's (the catalog's assumption) */
    app->start_set = wmpc_catalog_default_set();
    snprintf(app->reference_file, sizeof(app->reference_file), "%s", APP_REFERENCE_FILE);
    app->secoc_key_cmd[0] = app->secoc_key_select[0] = '\0';
    app->initialized = 0;
}

static void secoc_close(App *app) {
    wmpc_secoc_free(app->sec_cmd);
    wmpc_secoc_free(app->sec_select);
    app->sec_cmd = app->sec_select = NULL;
}

/* the stream of message msg with the hex key (NULL for ""); *ok = 0 on a bad key */
static wmpc_secoc *secoc_open_one(App *app, int msg, const char *hex, const char *name, int *ok) {
    if (!hex[0]) return NULL;
    uint8_t key[WMPC_SECOC_KEY_BYTES];
    if (wmpc_secoc_key_from_hex(hex, key) != 0 || !wmpc_msg_secoc_mac_bits[msg]) {
        fmi3_node_log(app->node, fmi3Error, "%s: not 32 hex digits, or the message is not secured in the DBC", name);
        *ok = 0;
        return NULL;
    }
    wmpc_secoc_spec s = {wmpc_msg_secoc_data_id[msg], wmpc_msg_secoc_mac_bits[msg], wmpc_msg_secoc_fv_tx_bits[msg],
                         WMPC_FRAME_SIZE, 64, 1};
    wmpc_secoc *st = wmpc_secoc_create(&s, key);
    if (!st) {
        fmi3_node_log(app->node, fmi3Error, "%s: libcrypto could not key the CMAC", name);
        *ok = 0;
    }
    return st;
}

static int secoc_open(App *app) {
    int ok = 1;
    secoc_close(app);
    app->sec_cmd = secoc_open_one(app, WMPC_MSG_ACTUATOR_CMD, app->secoc_key_cmd, "secoc_key_actuator_cmd", &ok);
    app->sec_select = secoc_open_one(app, WMPC_MSG_WEIGHT_SELECT, app->secoc_key_select, "secoc_key_weight_select", &ok);
    if (!app->sec_cmd || !app->sec_select)
        fmi3_node_log(app->node, fmi3Warning, "SecOC off for %s%s (no key): unsafe", app->sec_cmd ? "" : "ActuatorCmd ",
                      app->sec_select ? "" : "WeightSelect");
    return ok;
}

App *App_Instantiate(fmi3_node *node) {
    App *app = (App *)calloc(1, sizeof(App));
    if (!app) return NULL;
    app->node = node;
    app->ctrl = wmpc_controller_create();
    if (!app->ctrl) {
        free(app);
        return NULL;
    }
    set_defaults(app);
    node_reset(app);
    return app;
}

void App_Free(App *app) {
    if (!app) return;
    secoc_close(app);
    wmpc_controller_free(app->ctrl);
    free(app);
}

fmi3Status App_Reset(App *app) {
    wmpc_controller *c = wmpc_controller_create();  /* a fresh solver: no reference, default set */
    if (!c) {
        fmi3_node_log(app->node, fmi3Error, "fmi3Reset: out of memory");
        return fmi3Error;
    }
    wmpc_controller_free(app->ctrl);
    app->ctrl = c;
    secoc_close(app);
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
                      rc == 2 ? "out of memory" : "not readable or not a table of s,x,y,psi,v rows");
        return fmi3Error;
    }
    if (t.n_cols != 5 || t.n_rows < 2) {
        fmi3_node_log(app->node, fmi3Error, "reference_file '%s': %ld rows of %d columns; expected >= 2 rows of "
                      "s,x,y,psi,v", path, t.n_rows, t.n_cols);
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
    double length = closed ? t.length : cols[n - 1];
    rc = wmpc_controller_set_reference(app->ctrl, (int)n, cols, cols + n, cols + 2 * n, cols + 3 * n, cols + 4 * n,
                                       length, closed);
    free(cols);
    wmpc_table_free(&t);
    if (rc != WMPC_OK) {
        fmi3_node_log(app->node, fmi3Error, "reference_file '%s': rejected by the controller (non-finite values "
                      "or s not increasing)", path);
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status App_ExitInitializationMode(App *app) {
    if (app->select_overdue_s > app->select_timeout_s) {
        fmi3_node_log(app->node, fmi3Error, "select_overdue_s = %g must be <= select_timeout_s = %g",
                      app->select_overdue_s, app->select_timeout_s);
        return fmi3Error;
    }
    if (load_reference(app) != fmi3OK) return fmi3Error;
    if (wmpc_controller_set_model_delay(app->ctrl, app->model_delay_s) != WMPC_OK) return fmi3Error;
    const double dt = NODE_STEP_SIZE;
    app->stale_max = rounded(app->stale_max_s / dt);
    if (app->stale_max < 1) app->stale_max = 1;
    app->timeout = rounded(app->select_timeout_s / dt);
    app->overdue = rounded(app->select_overdue_s / dt);
    /* as ControllerNode.reset: forget the plan, the start set drives */
    wmpc_controller_reset(app->ctrl);
    if (wmpc_controller_select(app->ctrl, app->start_set) != WMPC_OK) return fmi3Error;
    if (!secoc_open(app)) return fmi3Error;
    node_reset(app);
    app->initialized = 1;
    return fmi3OK;
}

/* ------------------------------------------------------------------ receiving */

static int state_index(int msg) {
    return msg == WMPC_MSG_VEH_POSITION ? 0 : msg == WMPC_MSG_VEH_MOTION ? 1 : msg == WMPC_MSG_VEH_DYNAMICS ? 2 : -1;
}

static void on_select(App *app, const wmpc_weight_select *ws, long k) {
    if ((uint32_t)ws->catalog_hash != wmpc_catalog_hash32()) {
        app->rejected[WMPC_REJECT_HASH]++;
        return;
    }
    int idx = (int)ws->set_index;
    if (idx < 0 || idx >= wmpc_catalog_n_sets() || wmpc_controller_select(app->ctrl, idx) != WMPC_OK) {
        app->rejected[WMPC_REJECT_RANGE]++;
        return;
    }
    app->selections++;
    app->last_select = k;
    app->select_state = SELECT_VALID;
}

/* step 1: the frames of this cycle; fresh[i] = the newest valid state frame i */
static void receive(App *app, long k, int fresh[N_STATE_MSG], wmpc_veh_position *pos, wmpc_veh_motion *mot,
                    wmpc_veh_dynamics *dyn) {
    for (int i = 0; i < N_STATE_MSG; i++) fresh[i] = 0;
    for (int q = 0; q < app->term.n_queue; q++) {
        const lsbus_rx_frame *f = &app->term.queue[q];
        int msg = wmpc_msg_index(f->id);
        int si = state_index(msg);
        wmpc_e2e_rx *rx = si >= 0 ? &app->rx_state[si] : msg == WMPC_MSG_WEIGHT_SELECT ? &app->rx_select : NULL;
        if (!rx) continue;  /* not a frame this node listens to */
        int st = wmpc_e2e_check(rx, f->data, f->size, k);
        if (!WMPC_E2E_STATUS_OK(st)) {
            app->rejected[wmpc_e2e_reason(st)]++;
            continue;
        }
        if (msg == WMPC_MSG_WEIGHT_SELECT) {
            wmpc_weight_select ws;
            if (wmpc_decode_weight_select(f->data, f->size, &ws) == 0) on_select(app, &ws, k);
        } else if (si == 0) {
            if (wmpc_decode_veh_position(f->data, f->size, pos) == 0) fresh[0] = 1;
        } else if (si == 1) {
            if (wmpc_decode_veh_motion(f->data, f->size, mot) == 0) fresh[1] = 1;
        } else {
            if (wmpc_decode_veh_dynamics(f->data, f->size, dyn) == 0) fresh[2] = 1;
        }
    }
    app->term.n_queue = 0;
}

/* step 2 */
static void update_selection(App *app, long k) {
    if (app->last_select < 0 || app->select_state == SELECT_FALLBACK) return;
    long age = k - app->last_select;
    if (age > app->timeout) {
        wmpc_controller_select(app->ctrl, app->start_set);
        app->select_state = SELECT_FALLBACK;
        app->fallbacks++;
        fmi3_node_log(app->node, fmi3OK, "cycle %ld: no valid weight selection for %.2f s; start set %d", k,
                      (double)age * NODE_STEP_SIZE, (int)app->start_set);
    } else if (age > app->overdue) {
        app->select_state = SELECT_HOLD;
    }
}

/* step 3 */
static void update_state(App *app, const int fresh[N_STATE_MSG], const wmpc_veh_position *p,
                         const wmpc_veh_motion *m, const wmpc_veh_dynamics *d) {
    if (!app->has_state) {
        if (fresh[0]) { app->part_pos = *p; app->have_part[0] = 1; }
        if (fresh[1]) { app->part_motion = *m; app->have_part[1] = 1; }
        if (fresh[2]) { app->part_dyn = *d; app->have_part[2] = 1; }
        if (!(app->have_part[0] && app->have_part[1] && app->have_part[2])) return;
        double *x = app->xhat;
        x[0] = app->part_pos.pos_x;
        x[1] = app->part_pos.pos_y;
        x[2] = app->part_motion.yaw;
        x[3] = app->part_motion.v_lon;
        x[4] = app->part_motion.v_lat;
        x[5] = app->part_dyn.yaw_rate;
        x[6] = app->part_dyn.steer_angle;
        app->has_state = 1;
        memset(app->age, 0, sizeof(app->age));
        return;
    }
    double x[7];
    extrapolate(app->xhat, app->a, app->cmd[1], NODE_STEP_SIZE, resistance_decel(app->xhat[3]), x);
    for (int i = 0; i < N_STATE_MSG; i++) {
        if (!fresh[i]) {
            app->age[i]++;
            continue;
        }
        app->age[i] = 0;
        if (i == 0) {
            x[0] = p->pos_x;
            x[1] = p->pos_y;
        } else if (i == 1) {
            x[2] = app->xhat[2] + wrap_angle(m->yaw - app->xhat[2]);
            x[3] = m->v_lon;
            x[4] = m->v_lat;
        } else {
            x[5] = d->yaw_rate;
            x[6] = d->steer_angle;
        }
    }
    memcpy(app->xhat, x, sizeof(x));
}

static long stale_cycles(const App *app) {
    if (!app->has_state) return 255;
    long m = 0;
    for (int i = 0; i < N_STATE_MSG; i++)
        if (app->age[i] > m) m = app->age[i];
    return m;
}

static long sat(long v, long hi) { return v < hi ? v : hi; }

static int32_t i32(long v) { return v > 2147483647L ? 2147483647 : (int32_t)v; }

static void send(App *app, int msg, int rc, const uint8_t *frame) {
    if (rc != 0) {
        app->tx_errors++;
        fmi3_node_log(app->node, fmi3Warning, "frame 0x%03x: a value is not finite; not sent",
                      (unsigned)wmpc_msg_frame_id[msg]);
        return;
    }
    app->counter[msg] = (app->counter[msg] + 1) & 0xFu;
    uint8_t secured[WMPC_MAX_FRAME_SIZE];
    if (msg == WMPC_MSG_ACTUATOR_CMD && app->sec_cmd) { /* authenticate with the next freshness value */
        if (wmpc_secoc_protect(app->sec_cmd, frame, secured) != WMPC_SECOC_OK) {
            app->tx_errors++;
            fmi3_node_log(app->node, fmi3Error, "ActuatorCmd: SecOC freshness exhausted or libcrypto failed; not sent");
            return;
        }
        frame = secured;
    }
    lsbus_terminal_send(&app->term, wmpc_msg_frame_id[msg], frame, wmpc_msg_size[msg]);  /* no room: counted */
}

/* step 4's outputs, lowest CAN ID first */
static void send_outputs(App *app) {
    uint8_t frame[WMPC_MAX_FRAME_SIZE];
    long stale = stale_cycles(app);
    int st = app->safe_stop ? WMPC_SAFE_STOP : app->has_record ? app->status : WMPC_NAN_STATE;
    long rejected = 0;
    for (int i = 0; i < WMPC_REJECT_N; i++) rejected += app->rejected[i];
    wmpc_actuator_cmd ac = {(double)app->cmd_mode, app->cmd[0], app->cmd[1]};
    send(app, WMPC_MSG_ACTUATOR_CMD,
         wmpc_encode_actuator_cmd(&ac, app->counter[WMPC_MSG_ACTUATOR_CMD], frame, &app->saturated), frame);
    wmpc_nmpc_status ns = {(double)st, (double)wmpc_controller_active_set(app->ctrl),
                           app->has_record ? app->info.solve_ms : 0.0, app->has_record ? app->info.lat_dev : 0.0,
                           app->has_record ? app->info.vel_dev : 0.0};
    send(app, WMPC_MSG_NMPC_STATUS,
         wmpc_encode_nmpc_status(&ns, app->counter[WMPC_MSG_NMPC_STATUS], frame, &app->saturated), frame);
    wmpc_nmpc_diag nd = {(double)app->select_state, (double)app->node_state, (double)sat(rejected, 65535),
                         (double)sat(app->fallbacks, 255), (double)sat(stale, 255),
                         app->has_record ? app->info.s : 0.0};
    send(app, WMPC_MSG_NMPC_DIAG,
         wmpc_encode_nmpc_diag(&nd, app->counter[WMPC_MSG_NMPC_DIAG], frame, &app->saturated), frame);
}

fmi3Status App_DoStep(App *app, double t, double h, bool *tx_pending) {
    if (!app->initialized) {
        fmi3_node_log(app->node, fmi3Error, "fmi3DoStep: not initialised");
        return fmi3Error;
    }
    long k = rounded(t / NODE_STEP_SIZE);
    app->cycle = k;
    int fresh[N_STATE_MSG];
    wmpc_veh_position pos;
    wmpc_veh_motion mot;
    wmpc_veh_dynamics dyn;
    receive(app, k, fresh, &pos, &mot, &dyn);
    update_selection(app, k);
    update_state(app, fresh, &pos, &mot, &dyn);
    if (!app->has_state) {
        app->node_state = NODE_NO_STATE;
        app->cmd[0] = app->cmd[1] = 0.0;
        app->has_record = 0;
        app->cmd_mode = CMD_SAFE_STOP;
    } else {
        long stale = stale_cycles(app);
        if (stale > app->stale_max && !app->safe_stop) {
            app->safe_stop = 1;
            app->safe_stop_cycle = k;
            fmi3_node_log(app->node, fmi3Warning, "cycle %ld: vehicle state stale for %ld cycles (bound %ld); safe "
                          "stop", k, stale, app->stale_max);
            wmpc_request_safe_stop(wmpc_controller_rti(app->ctrl), 0);  /* blind: the pose is extrapolated */
        }
        if (stale > 0) app->extrapolated++;
        memcpy(app->x_seen, app->xhat, sizeof(app->xhat));
        app->x_seen[7] = app->a_seen;
        double cmd[2];
        app->status = wmpc_controller_step(app->ctrl, app->x_seen, cmd);
        wmpc_controller_get_info(app->ctrl, &app->info);
        app->has_record = 1;
        if (app->safe_stop) {
            app->node_state = NODE_SAFE_STOP;
            app->cmd_mode = CMD_SAFE_STOP;
            double a, steer;
            if (app->status == WMPC_SAFE_STOP) {
                a = cmd[0];
                steer = cmd[1];
            } else {
                a = app->a + APP_JERK_MIN * NODE_STEP_SIZE;
                if (a < -app->safe_stop_decel) a = -app->safe_stop_decel;
                steer = 0.0;
            }
            if (app->xhat[3] <= 0.1) a = steer = 0.0;  /* standing: hold */
            app->cmd[0] = a;
            app->cmd[1] = steer;
        } else {
            app->node_state = stale > 0 ? NODE_EXTRAPOLATING : NODE_NORMAL;
            app->cmd_mode = app->status <= WMPC_MAX_ITER ? CMD_NMPC
                            : app->status == WMPC_SAFE_STOP ? CMD_SAFE_STOP : CMD_FALLBACK_PLAN;
            app->cmd[0] = cmd[0];
            app->cmd[1] = cmd[1];
        }
    }
    app->a = app->cmd[0];
    app->a_seen = a_estimate(app, app->a);
    send_outputs(app);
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

static fmi3Status set_option(App *app, const char *name, double *field, double value, double lo, double hi) {
    if (app->initialized) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetFloat64 %s: a fixed parameter, set before initialization", name);
        return fmi3Error;
    }
    if (!isfinite(value) || value < lo || value > hi) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetFloat64 %s = %g: must be finite and in [%g, %g]; kept %g", name,
                      value, lo, hi, *field);
        return fmi3Error;
    }
    *field = value;
    return fmi3OK;
}

fmi3Status App_SetFloat64(App *app, fmi3ValueReference vr, double value) {
    switch (vr) {
    case VR_SELECT_TIMEOUT_S: return set_option(app, "select_timeout_s", &app->select_timeout_s, value, 0.02, 600.0);
    case VR_SELECT_OVERDUE_S: return set_option(app, "select_overdue_s", &app->select_overdue_s, value, 0.02, 600.0);
    case VR_STALE_MAX_S: return set_option(app, "stale_max_s", &app->stale_max_s, value, 0.02, 60.0);
    case VR_SAFE_STOP_DECEL: return set_option(app, "safe_stop_decel", &app->safe_stop_decel, value, 0.1, 15.0);
    case VR_MODEL_DELAY_S:
        return set_option(app, "model_delay_s", &app->model_delay_s, value, 0.0, WMPC_DELAY_MAX_STEPS * WMPC_SIM_DT);
    default: UNKNOWN_VR("fmi3SetFloat64", vr);
    }
}

fmi3Status App_GetFloat64(App *app, fmi3ValueReference vr, double *v) {
    const wmpc_info *i = &app->info;
    switch (vr) {
    case VR_TIME: *v = app->time; break;
    case VR_SELECT_TIMEOUT_S: *v = app->select_timeout_s; break;
    case VR_SELECT_OVERDUE_S: *v = app->select_overdue_s; break;
    case VR_STALE_MAX_S: *v = app->stale_max_s; break;
    case VR_SAFE_STOP_DECEL: *v = app->safe_stop_decel; break;
    case VR_MODEL_DELAY_S: *v = app->model_delay_s; break;
    case VR_ACCEL_CMD: *v = app->cmd[0]; break;
    case VR_STEER_RATE_CMD: *v = app->cmd[1]; break;
    case VR_SOLVE_TIME_MS: *v = app->has_record ? i->solve_ms : 0.0; break;
    case VR_QP_TIME_MS: *v = app->has_record ? i->qp_ms : 0.0; break;
    case VR_LAT_DEV: *v = app->has_record ? i->lat_dev : 0.0; break;
    case VR_VEL_DEV: *v = app->has_record ? i->vel_dev : 0.0; break;
    case VR_V_REF: *v = app->has_record ? i->v_ref : 0.0; break;
    case VR_PATH_S: *v = app->has_record ? i->s : 0.0; break;
    case VR_SOLVE_TIME_MAX_MS: {
        wmpc_timing tm;
        wmpc_controller_get_timing(app->ctrl, &tm);
        *v = tm.max_ms;
        break;
    }
    case VR_SOLVE_TIME_TOTAL_MS: {
        wmpc_timing tm;
        wmpc_controller_get_timing(app->ctrl, &tm);
        *v = tm.total_ms;
        break;
    }
    default:
        if (vr >= VR_X_SEEN_0 && vr < VR_X_SEEN_0 + 8) {
            *v = app->x_seen[vr - VR_X_SEEN_0];
            break;
        }
        UNKNOWN_VR("fmi3GetFloat64", vr);
    }
    return fmi3OK;
}

fmi3Status App_SetInt32(App *app, fmi3ValueReference vr, int32_t value) {
    if (vr != VR_START_SET) UNKNOWN_VR("fmi3SetInt32", vr);
    if (app->initialized) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetInt32 start_set: a fixed parameter, set before initialization");
        return fmi3Error;
    }
    if (value < 0 || value >= wmpc_catalog_n_sets()) {
        fmi3_node_log(app->node, fmi3Error, "fmi3SetInt32 start_set = %d: the catalog has sets 0..%d; kept %d",
                      (int)value, wmpc_catalog_n_sets() - 1, (int)app->start_set);
        return fmi3Error;
    }
    app->start_set = value;
    return fmi3OK;
}

fmi3Status App_GetInt32(App *app, fmi3ValueReference vr, int32_t *v) {
    long rej = 0;
    switch (vr) {
    case VR_START_SET: *v = app->start_set; break;
    case VR_SOLVER_STATUS: *v = app->safe_stop ? WMPC_SAFE_STOP : app->has_record ? app->status : WMPC_NAN_STATE; break;
    case VR_STEP_STATUS: *v = app->has_record ? app->status : -1; break;
    case VR_QP_ITER: *v = app->has_record ? i32(app->info.qp_iter) : 0; break;
    case VR_ACTIVE_SET: *v = wmpc_controller_active_set(app->ctrl); break;
    case VR_NODE_STATE: *v = app->node_state; break;
    case VR_SELECT_STATE: *v = app->select_state; break;
    case VR_CMD_MODE: *v = app->cmd_mode; break;
    case VR_REJECTED_FRAMES:
        for (int r = 0; r < WMPC_REJECT_N; r++) rej += app->rejected[r];
        *v = i32(rej);
        break;
    case VR_REJECTED_CRC: *v = i32(app->rejected[WMPC_REJECT_CRC]); break;
    case VR_REJECTED_COUNTER: *v = i32(app->rejected[WMPC_REJECT_COUNTER]); break;
    case VR_REJECTED_LENGTH: *v = i32(app->rejected[WMPC_REJECT_LENGTH]); break;
    case VR_REJECTED_HASH: *v = i32(app->rejected[WMPC_REJECT_HASH]); break;
    case VR_REJECTED_RANGE: *v = i32(app->rejected[WMPC_REJECT_RANGE]); break;
    case VR_REJECTED_SECOC_MAC: *v = i32(app->rejected[WMPC_REJECT_SECOC_MAC]); break;
    case VR_REJECTED_SECOC_FRESHNESS: *v = i32(app->rejected[WMPC_REJECT_SECOC_FRESHNESS]); break;
    case VR_FALLBACKS: *v = i32(app->fallbacks); break;
    case VR_SELECTIONS: *v = i32(app->selections); break;
    case VR_EXTRAPOLATED_CYCLES: *v = i32(app->extrapolated); break;
    case VR_STALE_CYCLES: *v = i32(stale_cycles(app)); break;
    case VR_SAFE_STOP_CYCLE: *v = i32(app->safe_stop_cycle); break;
    case VR_FORMAT_ERRORS: *v = i32(app->term.format_errors); break;
    case VR_FRAMES_DROPPED: *v = i32(lsbus_terminal_dropped(&app->term)); break;
    case VR_FRAMES_RECEIVED: *v = i32(app->term.frames_received); break;
    case VR_SATURATED_SIGNALS: *v = i32((long)app->saturated); break;
    case VR_NEAR_INDEX: *v = app->has_record ? i32(app->info.near_index) : -1; break;
    case VR_N_SETS: *v = wmpc_catalog_n_sets(); break;
    default: UNKNOWN_VR("fmi3GetInt32", vr);
    }
    return fmi3OK;
}

fmi3Status App_GetUInt32(App *app, fmi3ValueReference vr, uint32_t *v) {
    if (vr != VR_CATALOG_HASH32) UNKNOWN_VR("fmi3GetUInt32", vr);
    *v = wmpc_catalog_hash32();
    return fmi3OK;
}

fmi3Status App_GetBoolean(App *app, fmi3ValueReference vr, bool *v) {
    switch (vr) {
    case VR_SAFE_STOP: *v = app->safe_stop; break;
    case VR_REF_END: *v = app->has_record && app->info.ref_end; break;
    default: UNKNOWN_VR("fmi3GetBoolean", vr);
    }
    return fmi3OK;
}

fmi3Status App_GetString(App *app, fmi3ValueReference vr, const char **v) {
    switch (vr) {
    case VR_REFERENCE_FILE: *v = app->reference_file; break;
    case VR_CATALOG_HASH: *v = wmpc_catalog_hash(); break;
    case VR_SECOC_KEY_ACTUATOR_CMD: *v = app->secoc_key_cmd; break;
    case VR_SECOC_KEY_WEIGHT_SELECT: *v = app->secoc_key_select; break;
    default: UNKNOWN_VR("fmi3GetString", vr);
    }
    return fmi3OK;
}

fmi3Status App_SetString(App *app, fmi3ValueReference vr, const char *value) {
    if (vr == VR_SECOC_KEY_ACTUATOR_CMD || vr == VR_SECOC_KEY_WEIGHT_SELECT) {
        char *dst = vr == VR_SECOC_KEY_ACTUATOR_CMD ? app->secoc_key_cmd : app->secoc_key_select;
        uint8_t key[WMPC_SECOC_KEY_BYTES];
        if (app->initialized || !value || (value[0] && wmpc_secoc_key_from_hex(value, key) != 0)) {
            fmi3_node_log(app->node, fmi3Error, "fmi3SetString %s: 32 hex digits (or empty), before initialization",
                          vr == VR_SECOC_KEY_ACTUATOR_CMD ? "secoc_key_actuator_cmd" : "secoc_key_weight_select");
            return fmi3Error;
        }
        snprintf(dst, 2 * WMPC_SECOC_KEY_BYTES + 1, "%s", value);
        return fmi3OK;
    }
    if (vr != VR_REFERENCE_FILE) UNKNOWN_VR("fmi3SetString", vr);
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
    *active = lsbus_terminal_get_tx_clock(&app->term); /* active once per activation */
    return fmi3OK;
}
