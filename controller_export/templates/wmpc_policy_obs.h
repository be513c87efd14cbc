/*
 * wmpc_policy_obs.h - the policy's observation built in C (paper, section V-C), the same computation as
 * wmpc_fmi.rl.observation: ego speed, the RMS lateral and velocity deviations of the interval just
 * driven, and the reference speed and yaw-rate preview at WMPC_OBS_N_PREVIEW instants over the
 * look-ahead, sampled in time along the policy's own copy of the reference from the car's projection.
 *
 * The tunables (preview count and instants, the speed floor of the time table, the projection window,
 * the values a non-finite deviation is reported as) are generated from the Python configuration into
 * wmpc_policy_config.h; nothing here repeats them.
 *
 * Memory: wmpc_obs_reference_create() allocates the reference copy once; every other call allocates
 * nothing and does no I/O.
 */
#ifndef WMPC_POLICY_OBS_H
#define WMPC_POLICY_OBS_H

#include "wmpc_policy_config.h"

#ifdef __cplusplus
extern "C" {
#endif

enum wmpc_obs_status {
    WMPC_OBS_OK = 0,
    WMPC_OBS_BAD_ARGUMENT = -1, /* n < 2, a NULL array, non-finite values, s not increasing, length <= last s */
    WMPC_OBS_NO_MEMORY = -2
};

typedef struct wmpc_obs_reference wmpc_obs_reference;

/* Copy a reference of n points: arc length s [m] (increasing from its first point), position x, y [m],
 * speed v [m/s] and yaw rate [rad/s] (kappa v); a closed lap's last point connects back to the first
 * (not repeated) and length [m] includes that closing piece (for an open path, length is s[n-1]). */
int wmpc_obs_reference_create(int n, const double *s, const double *x, const double *y, const double *v,
                              const double *yaw_rate, double length, int closed, wmpc_obs_reference **out);
void wmpc_obs_reference_free(wmpc_obs_reference *ref);
int wmpc_obs_reference_points(const wmpc_obs_reference *ref);
double wmpc_obs_reference_length(const wmpc_obs_reference *ref);
int wmpc_obs_reference_closed(const wmpc_obs_reference *ref);
/* Time a car on the speed profile takes for the whole reference [s] (closing piece included). */
double wmpc_obs_reference_period(const wmpc_obs_reference *ref);

/* Arc length [m] of the projection of (x, y) on the reference, searched among the points within
 * `window` metres along the path of s_hint (all points where none is); rl.observation.project. */
double wmpc_obs_project(const wmpc_obs_reference *ref, double x, double y, double s_hint, double window);

/* Reference speed [m/s] and yaw rate [rad/s] at the preview instants from arc length s0;
 * rl.observation.ReferencePreview.sample. */
void wmpc_obs_preview(const wmpc_obs_reference *ref, double s0, double v_ref[WMPC_OBS_N_PREVIEW],
                      double r_ref[WMPC_OBS_N_PREVIEW]);

/* The SI observation [v, rms_lat, rms_vel, v_ref..., r_ref...] in float (rl.observation.raw_observation):
 * a non-finite deviation is reported as WMPC_OBS_LAT_FALLBACK / WMPC_OBS_VEL_FALLBACK. */
void wmpc_obs_raw(double v, double rms_lat, double rms_vel, const double v_ref[WMPC_OBS_N_PREVIEW],
                  const double r_ref[WMPC_OBS_N_PREVIEW], float obs[WMPC_OBS_DIM]);

/* The whole observation from the car's position and speed and the interval's RMS deviations: projection
 * near s_hint (has_hint 0: over the whole path, as before the controller has reported its path
 * position), preview, assembly. Writes the projection's arc length to *s_out when s_out is not NULL. */
void wmpc_obs_build(const wmpc_obs_reference *ref, double x, double y, double v, int has_hint, double s_hint,
                    double rms_lat, double rms_vel, float obs[WMPC_OBS_DIM], double *s_out);

#ifdef __cplusplus
}
#endif

#endif
