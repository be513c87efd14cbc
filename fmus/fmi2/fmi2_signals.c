/*
 * fmi2_signals.c - the controller vECU at signal level: an FMI 2.0 co-simulation FMU whose inputs and
 * outputs are the DBC signals as Reals (no frames), for importers without FMI 3.0 or a bus.
 *
 * It runs the same node (fmus/controller/src/App.c, the NMPC package's C) as the FMI 3.0 vECU: each step the
 * input signals are packed into the DBC frames with the frame codec (the same saturation and E2E seal as a
 * sender on the bus; Yaw wrapped to [-pi, pi) as VehMotion carries it), handed to the App as CAN transmit
 * operations of its terminal, the App steps, and the frames it sends are unpacked into the output signals.
 * WeightSelect is sent only while PolicyState is 0 (a policy's output); with PolicyState 1 (the default) the
 * start set drives. This file stands in for fmi3_node.c (it provides fmi3_node_log and fmi3_node_resources).
 *
 * Value references: Real inputs 1..11 (the state and WeightSelect signals), Real outputs 20..33
 * (ActuatorCmd, NmpcStatus, NmpcDiag signals), Real parameters 50..53, Integer parameter 54 (start_set),
 * String parameter 55 (reference_file), Real parameter 56 (model_delay_s, the delay the controller compensates).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"
#include "fmi2Functions.h"
#include "fmi3_node.h"
#include "lsbus_can.h"
#include "wmpc_messages.h"
#include "wmpc_node_util.h"

#define N_IN 11
#define N_OUT 14
#define VR_IN0 1
#define VR_OUT0 20
#define VR_P0 50
#define VR_START_SET_2 54
#define VR_REFERENCE_FILE_2 55
#define VR_MODEL_DELAY_S_2 56

enum { IN_POS_X, IN_POS_Y, IN_YAW, IN_V_LON, IN_V_LAT, IN_YAW_RATE, IN_STEER, IN_ACC_LAT, IN_POLICY_STATE,
       IN_SET_INDEX, IN_CATALOG_HASH };

struct fmi3_node {
    App *app;
    fmi2CallbackFunctions cb;
    char name[128];
    char resources[4096];
    int logging, initialized;
    long k;
    double in[N_IN], out[N_OUT];
    unsigned counter[WMPC_N_MSG];
    uint8_t ops[256];
};

void fmi3_node_log(const fmi3_node *n, fmi3Status status, const char *fmt, ...) {
    if (!n || !n->cb.logger || (!n->logging && status < fmi3Warning)) return;
    char msg[1024], esc[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof(msg), fmt, ap);
    va_end(ap);
    size_t j = 0; /* the logger's message is a printf format: '%' doubled */
    for (size_t i = 0; msg[i] && j + 2 < sizeof(esc); i++) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = '\0';
    fmi2Status st = status >= fmi3Error ? fmi2Error : status == fmi3Warning ? fmi2Warning : fmi2OK;
    n->cb.logger(n->cb.componentEnvironment, n->name, st, st >= fmi2Error ? "logStatusError" : "logAll", esc);
}

const char *fmi3_node_resources(const fmi3_node *n) { return n ? n->resources : ""; }

static fmi2Status to2(fmi3Status s) { return s >= fmi3Error ? fmi2Error : s == fmi3Warning ? fmi2Warning : fmi2OK; }

/* the App's value reference of a signal FMU parameter */
static const fmi3ValueReference param_vr[4] = {VR_SELECT_TIMEOUT_S, VR_SELECT_OVERDUE_S, VR_STALE_MAX_S,
                                               VR_SAFE_STOP_DECEL};

/* the App's value reference of a Real parameter of the signal FMU, or 0 (none: 0 is the App's time) */
static fmi3ValueReference real_param(fmi2ValueReference vr) {
    if (vr >= VR_P0 && vr < VR_P0 + 4) return param_vr[vr - VR_P0];
    return vr == VR_MODEL_DELAY_S_2 ? VR_MODEL_DELAY_S : 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)n;
    (void)cats;
    if (!c) return fmi2Error;
    ((fmi3_node *)c)->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)visible;
    if (!cb || type != fmi2CoSimulation || !guid || strcmp(guid, NODE_INSTANTIATION_TOKEN) != 0) {
        if (cb && cb->logger)
            cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                       "fmi2Instantiate: co-simulation only, with the GUID of this FMU's modelDescription.xml");
        return NULL;
    }
    fmi3_node *n = (fmi3_node *)calloc(1, sizeof(fmi3_node));
    if (!n) return NULL;
    n->cb = *cb;
    n->logging = logging;
    snprintf(n->name, sizeof(n->name), "%s", name ? name : NODE_MODEL_IDENTIFIER);
    if (resources) { /* a file URI in FMI 2.0 */
        const char *p = strncmp(resources, "file://", 7) == 0 ? resources + 7 : resources;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
        snprintf(n->resources, sizeof(n->resources) - 1, "%s", p);
        size_t len = strlen(n->resources);
        if (len && n->resources[len - 1] != '/') strcat(n->resources, "/");
    }
    n->app = App_Instantiate(n);
    if (!n->app) {
        free(n);
        return NULL;
    }
    n->in[IN_POLICY_STATE] = 1.0;
    n->in[IN_SET_INDEX] = (double)APP_DEFAULT_SET;
    n->in[IN_CATALOG_HASH] = (double)APP_CATALOG_HASH32;
    return n;
}

void fmi2FreeInstance(fmi2Component c) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n) return;
    App_Free(n->app);
    free(n);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef,
                               fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    if (!c) return fmi2Error;
    if (start != 0.0) {
        fmi3_node_log((fmi3_node *)c, fmi3Error, "fmi2SetupExperiment: startTime %g; the node starts at 0", start);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n) return fmi2Error;
    fmi2Status st = to2(App_ExitInitializationMode(n->app));
    if (st == fmi2OK) n->initialized = 1;
    return st;
}

fmi2Status fmi2Terminate(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2Reset(fmi2Component c) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n) return fmi2Error;
    n->initialized = 0;
    n->k = 0;
    memset(n->counter, 0, sizeof(n->counter));
    return to2(App_Reset(n->app));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= VR_IN0 && vr[i] < VR_IN0 + N_IN) value[i] = n->in[vr[i] - VR_IN0];
        else if (vr[i] >= VR_OUT0 && vr[i] < VR_OUT0 + N_OUT) value[i] = n->out[vr[i] - VR_OUT0];
        else if (real_param(vr[i])) {
            if (App_GetFloat64(n->app, real_param(vr[i]), &value[i]) != fmi3OK) return fmi2Error;
        } else {
            fmi3_node_log(n, fmi3Error, "fmi2GetReal: no Real with valueReference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= VR_IN0 && vr[i] < VR_IN0 + N_IN) {
            if (!isfinite(value[i])) { /* a NaN signal is refused; the node keeps the last value */
                fmi3_node_log(n, fmi3Error, "fmi2SetReal: input %u = %g is not finite; kept %g", (unsigned)vr[i],
                              value[i], n->in[vr[i] - VR_IN0]);
                return fmi2Error;
            }
            n->in[vr[i] - VR_IN0] = value[i];
        } else if (real_param(vr[i])) {
            if (App_SetFloat64(n->app, real_param(vr[i]), value[i]) != fmi3OK) return fmi2Error;
        } else {
            fmi3_node_log(n, fmi3Error, "fmi2SetReal: valueReference %u is not an input or parameter", (unsigned)vr[i]);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        int32_t v;
        if (vr[i] != VR_START_SET_2 || App_GetInt32(n->app, VR_START_SET, &v) != fmi3OK) return fmi2Error;
        value[i] = v;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] != VR_START_SET_2 || App_SetInt32(n->app, VR_START_SET, value[i]) != fmi3OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value;
    return c && !nvr ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return c && !nvr ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] != VR_REFERENCE_FILE_2 || App_GetString(n->app, VR_REFERENCE_FILE, &value[i]) != fmi3OK)
            return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n || (nvr && (!vr || !value))) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] != VR_REFERENCE_FILE_2 || App_SetString(n->app, VR_REFERENCE_FILE, value[i]) != fmi3OK)
            return fmi2Error;
    return fmi2OK;
}

/* ------------------------------------------------------------------ one step */

static void put(fmi3_node *n, lsbus_buffer *b, int msg, int rc, const uint8_t *frame) {
    if (rc != 0) return;
    n->counter[msg] = (n->counter[msg] + 1) & 0xFu;
    lsbus_can_put_frame(b, wmpc_msg_frame_id[msg], frame, wmpc_msg_size[msg]); /* FD for the secured messages */
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    (void)noPrior;
    fmi3_node *n = (fmi3_node *)c;
    if (!n || !n->initialized) return fmi2Error;
    if (fabs(h - NODE_STEP_SIZE) > 1e-9) {
        fmi3_node_log(n, fmi3Error, "fmi2DoStep: communicationStepSize %g; the node runs a fixed step of %g s", h,
                      (double)NODE_STEP_SIZE);
        return fmi2Error;
    }
    /* 1. the input signals as the frames of the bus */
    lsbus_buffer b;
    lsbus_buffer_init(&b, n->ops, sizeof(n->ops));
    uint8_t f[WMPC_MAX_FRAME_SIZE];
    unsigned sat = 0;
    const double *in = n->in;
    wmpc_veh_position p = {in[IN_POS_X], in[IN_POS_Y]};
    put(n, &b, WMPC_MSG_VEH_POSITION, wmpc_encode_veh_position(&p, n->counter[WMPC_MSG_VEH_POSITION], f, &sat), f);
    wmpc_veh_motion m = {wmpc_wrap_angle(in[IN_YAW]), in[IN_V_LON], in[IN_V_LAT]};
    put(n, &b, WMPC_MSG_VEH_MOTION, wmpc_encode_veh_motion(&m, n->counter[WMPC_MSG_VEH_MOTION], f, &sat), f);
    wmpc_veh_dynamics d = {in[IN_YAW_RATE], in[IN_STEER], in[IN_ACC_LAT]};
    put(n, &b, WMPC_MSG_VEH_DYNAMICS, wmpc_encode_veh_dynamics(&d, n->counter[WMPC_MSG_VEH_DYNAMICS], f, &sat), f);
    if (in[IN_POLICY_STATE] == 0.0) {
        wmpc_weight_select w = {0.0, in[IN_SET_INDEX], in[IN_CATALOG_HASH]};
        put(n, &b, WMPC_MSG_WEIGHT_SELECT, wmpc_encode_weight_select(&w, n->counter[WMPC_MSG_WEIGHT_SELECT], f, &sat), f);
    }
    if (App_SetClock(n->app, VR_CAN_RX_CLOCK, true) != fmi3OK ||
        App_SetBinary(n->app, VR_CAN_RX_DATA, b.mem, b.size) != fmi3OK || App_UpdateDiscreteStates(n->app) != fmi3OK)
        return fmi2Error;
    App_EnterStepMode(n->app);
    /* 2. the node's step */
    bool tx = false;
    if (App_DoStep(n->app, (double)n->k * NODE_STEP_SIZE, NODE_STEP_SIZE, &tx) != fmi3OK) return fmi2Error;
    n->k++;
    (void)t;
    /* 3. its frames as the output signals */
    bool active = false;
    const uint8_t *data = NULL;
    size_t size = 0;
    if (tx && App_GetClock(n->app, VR_CAN_TX_CLOCK, &active) == fmi3OK && active &&
        App_GetBinary(n->app, VR_CAN_TX_DATA, &data, &size) == fmi3OK) {
        size_t pos = 0;
        lsbus_op op;
        while (lsbus_next(data, size, &pos, &op) == LSBUS_READ_OK) {
            lsbus_can_frame fr;
            if ((op.op_code != LSBUS_CAN_OP_CAN_TRANSMIT && op.op_code != LSBUS_CAN_OP_CANFD_TRANSMIT) ||
                lsbus_can_parse_frame(&op, &fr) != 0) /* the secured ActuatorCmd is a CAN FD frame */
                continue;
            int msg = wmpc_msg_index(fr.id);
            double *o = n->out;
            if (msg == WMPC_MSG_ACTUATOR_CMD) {
                wmpc_actuator_cmd a;
                if (wmpc_decode_actuator_cmd(fr.data, fr.data_length, &a) == 0) {
                    o[0] = a.cmd_mode; o[1] = a.accel_req; o[2] = a.steer_rate_req;
                }
            } else if (msg == WMPC_MSG_NMPC_STATUS) {
                wmpc_nmpc_status s;
                if (wmpc_decode_nmpc_status(fr.data, fr.data_length, &s) == 0) {
                    o[3] = s.step_status; o[4] = s.active_set; o[5] = s.solve_time; o[6] = s.lat_dev; o[7] = s.vel_dev;
                }
            } else if (msg == WMPC_MSG_NMPC_DIAG) {
                wmpc_nmpc_diag g;
                if (wmpc_decode_nmpc_diag(fr.data, fr.data_length, &g) == 0) {
                    o[8] = g.select_state; o[9] = g.node_state; o[10] = g.rejected_frames; o[11] = g.fallbacks;
                    o[12] = g.stale_cycles; o[13] = g.path_s;
                }
            }
        }
    }
    App_EnterStepMode(n->app);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return c ? fmi2Error : fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    if (!c || !value) return fmi2Error;
    *value = fmi2OK;
    return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    fmi3_node *n = (fmi3_node *)c;
    if (!n || !value || s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = (double)n->k * NODE_STEP_SIZE;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (!c || !value) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

/* not offered (canGetAndSetFMUstate, providesDirectionalDerivative and maxOutputDerivativeOrder say so) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)b; (void)n; (void)s;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)nvr; (void)order; (void)value;
    return fmi2Error;
}
