/*
 * wmpc_policy_ecu.h - the weight-selection ECU without its bus: what the SIL's PolicyNode
 * (wmpc_fmi.can.nodes) does with the signals it decodes.
 *
 * Feed it the decoded, E2E-checked signals as they arrive (VehMotion.VLon, VehPosition.PosX/PosY,
 * NmpcDiag.PathS, every NmpcStatus's LatDev/VelDev), then call wmpc_policy_ecu_cycle() once per 20 ms
 * control cycle k. Every WMPC_POLICY_SWITCH_CYCLES cycles (k a multiple of it) it builds the observation
 * (wmpc_policy_obs.h: speed, the RMS of the deviations received since its last decision, the reference
 * preview at the car's projection near PathS) and runs the network (wmpc_policy_net.h); the caller then
 * sends WeightSelect with the set index and WMPC_POLICY_CATALOG_HASH32.
 *
 * Before the first VehMotion and VehPosition there is no observation and nothing is sent. A refused
 * observation (not finite) holds: the last decision is sent again, or nothing before the first one; it
 * is counted in `refused`.
 *
 * No allocation: the struct holds everything; the reference is the caller's (wmpc_obs_reference_create).
 */
#ifndef WMPC_POLICY_ECU_H
#define WMPC_POLICY_ECU_H

#include "wmpc_policy_net.h"
#include "wmpc_policy_obs.h"

#ifdef __cplusplus
extern "C" {
#endif

#if WMPC_OBS_DIM != WMPC_POLICY_OBS_DIM
#error "wmpc_policy_config.h and wmpc_policy_net.h were generated for different observation sizes"
#endif

typedef struct {
    const wmpc_obs_reference *ref;
    int have_motion, have_position, have_path_s;
    double v_lon, pos_x, pos_y, path_s;
    double sum_lat2, sum_vel2; /* squared deviations since the last decision */
    long n_dev;
    long decisions, refused;
    int last_set;              /* -1 before the first decision */
    double s;                  /* the last projection [m] */
    float obs[WMPC_POLICY_OBS_DIM];
    float logits[WMPC_POLICY_N_ACTIONS];
} wmpc_policy_ecu;

/* what a cycle asks the caller to do */
enum wmpc_policy_ecu_event {
    WMPC_POLICY_ECU_NONE = 0,    /* nothing to send */
    WMPC_POLICY_ECU_DECIDED = 1, /* send WeightSelect with *set_index (a new decision) */
    WMPC_POLICY_ECU_HELD = 2     /* the observation was refused: send the last decision (*set_index) again */
};

void wmpc_policy_ecu_init(wmpc_policy_ecu *ecu, const wmpc_obs_reference *ref);
/* Forget what was received and decided (keeps the reference). */
void wmpc_policy_ecu_reset(wmpc_policy_ecu *ecu);

void wmpc_policy_ecu_motion(wmpc_policy_ecu *ecu, double v_lon);
void wmpc_policy_ecu_position(wmpc_policy_ecu *ecu, double pos_x, double pos_y);
void wmpc_policy_ecu_path_s(wmpc_policy_ecu *ecu, double path_s);
void wmpc_policy_ecu_deviation(wmpc_policy_ecu *ecu, double lat_dev, double vel_dev);

/* Cycle k (after this cycle's signals were fed). Returns an enum wmpc_policy_ecu_event; *set_index is
 * written for DECIDED and HELD. */
int wmpc_policy_ecu_cycle(wmpc_policy_ecu *ecu, long k, int *set_index);

#ifdef __cplusplus
}
#endif

#endif
