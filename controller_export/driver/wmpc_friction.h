/*
 * wmpc_friction.h - an online friction estimate from the measured states (for when the friction is not given).
 *
 * The operations of wmpc_fmi.mpc.assumptions.FrictionEstimator: each sample where the car corners (|v_lon r| >=
 * min_ay) is predicted one step ahead from the measured state, with the measured acceleration that followed and
 * the steering rate sent, by the vehicle model's plant step at each friction factor 0.30, 0.35, ..., 1.00 (both
 * axles' Pacejka peak factors scaled); the factor whose predicted change of lateral velocity and yaw rate best
 * matches the measured change over all samples so far (sum of dv_lat^2 + (3 dr)^2) is the estimate. Fixed-size
 * state, no allocation.
 */
#ifndef WMPC_FRICTION_H
#define WMPC_FRICTION_H

#include "wmpc_delay.h"

#ifdef __cplusplus
extern "C" {
#endif

#define WMPC_FRICTION_N 15   /* factors of the grid (wmpc_fmi.mpc.assumptions.FRICTION_GRID) */
#define WMPC_FRICTION_NP 32  /* longest plant parameter vector */

typedef struct {
    double P[WMPC_FRICTION_N][WMPC_FRICTION_NP]; /* the model's parameters at each factor */
    double cost[WMPC_FRICTION_N];
    long samples;
    double min_ay;     /* cornering threshold on |v_lon r| [m/s^2] */
    long min_samples;  /* cornering samples before an estimate */
} wmpc_friction;

/* The grid's factors. */
extern const double wmpc_friction_grid[WMPC_FRICTION_N];

/* Set up from the model's np parameters P (mu_f at index i_mu_f, mu_r at i_mu_r); no samples yet.
 * Returns 0, or -1 for np or an index out of range. */
int wmpc_friction_init(wmpc_friction *e, const double *P, int np, int i_mu_f, int i_mu_r, double min_ay,
                       long min_samples);
/* Forget the samples. */
void wmpc_friction_reset(wmpc_friction *e);
/* Add the sample from measured state x0 [8] to the next one x1 [8] under steering rate `steer_rate` sent at x0
 * (a cornering sample only; a non-finite state is skipped). plant->P is not used. Returns 1 if the sample
 * counted, 0 if not, -1 on a plant step error. */
int wmpc_friction_update(wmpc_friction *e, const wmpc_plant *plant, const double x0[8], const double x1[8],
                         double steer_rate);
/* The factor of the best fit, or -1 before min_samples cornering samples. */
double wmpc_friction_estimate(const wmpc_friction *e);

#ifdef __cplusplus
}
#endif
#endif
