/*
 * wmpc_policy_ecu.c - the weight-selection ECU without its bus (see wmpc_policy_ecu.h).
 */
#include "wmpc_policy_ecu.h"

#include <math.h>
#include <string.h>

void wmpc_policy_ecu_init(wmpc_policy_ecu *ecu, const wmpc_obs_reference *ref) {
    memset(ecu, 0, sizeof *ecu);
    ecu->ref = ref;
    wmpc_policy_ecu_reset(ecu);
}

void wmpc_policy_ecu_reset(wmpc_policy_ecu *ecu) {
    const wmpc_obs_reference *ref = ecu->ref;
    memset(ecu, 0, sizeof *ecu);
    ecu->ref = ref;
    ecu->last_set = -1;
}

void wmpc_policy_ecu_motion(wmpc_policy_ecu *ecu, double v_lon) {
    ecu->v_lon = v_lon;
    ecu->have_motion = 1;
}

void wmpc_policy_ecu_position(wmpc_policy_ecu *ecu, double pos_x, double pos_y) {
    ecu->pos_x = pos_x;
    ecu->pos_y = pos_y;
    ecu->have_position = 1;
}

void wmpc_policy_ecu_path_s(wmpc_policy_ecu *ecu, double path_s) {
    ecu->path_s = path_s;
    ecu->have_path_s = 1;
}

void wmpc_policy_ecu_deviation(wmpc_policy_ecu *ecu, double lat_dev, double vel_dev) {
    ecu->sum_lat2 += lat_dev * lat_dev;
    ecu->sum_vel2 += vel_dev * vel_dev;
    ecu->n_dev++;
}

int wmpc_policy_ecu_cycle(wmpc_policy_ecu *ecu, long k, int *set_index) {
    if (k % WMPC_POLICY_SWITCH_CYCLES) return WMPC_POLICY_ECU_NONE;
    if (!ecu->have_motion || !ecu->have_position || !ecu->ref) return WMPC_POLICY_ECU_NONE;
    /* 1. the observation: RMS of the deviations since the last decision (0 when none arrived) */
    double rms_lat = ecu->n_dev ? sqrt(ecu->sum_lat2 / (double)ecu->n_dev) : 0.0;
    double rms_vel = ecu->n_dev ? sqrt(ecu->sum_vel2 / (double)ecu->n_dev) : 0.0;
    wmpc_obs_build(ecu->ref, ecu->pos_x, ecu->pos_y, ecu->v_lon, ecu->have_path_s, ecu->path_s, rms_lat, rms_vel,
                   ecu->obs, &ecu->s);
    ecu->sum_lat2 = ecu->sum_vel2 = 0.0;
    ecu->n_dev = 0;
    /* 2. the network; a refused observation holds the last decision */
    int a = wmpc_policy_step(ecu->obs, ecu->logits);
    if (a == WMPC_POLICY_REFUSED) {
        ecu->refused++;
        if (ecu->last_set < 0) return WMPC_POLICY_ECU_NONE;
        if (set_index) *set_index = ecu->last_set;
        return WMPC_POLICY_ECU_HELD;
    }
    ecu->last_set = a;
    ecu->decisions++;
    if (set_index) *set_index = a;
    return WMPC_POLICY_ECU_DECIDED;
}
