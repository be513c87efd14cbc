/*
 * wmpc_controller.h - public API of the exported weights-varying NMPC.
 *
 * A thin layer over the RTI driver (wmpc_rti.h) that adds the compiled-in catalog of weight sets
 * (wmpc_catalog.h): the caller selects a set by index and never handles raw weights. All memory is
 * allocated by wmpc_controller_create() and wmpc_controller_set_reference(); wmpc_controller_step()
 * and wmpc_controller_select() allocate nothing.
 *
 * Typical loop (one call per 20 ms control period):
 *
 *     wmpc_controller *c = wmpc_controller_create();
 *     wmpc_controller_set_reference(c, n, s, x, y, psi, v, length, 1);
 *     for (;;) {
 *         if (new_index_from_policy) wmpc_controller_select(c, index);   // error keeps the set
 *         wmpc_controller_step(c, state, cmd);                           // cmd = [a, delta_dot]
 *     }
 *     wmpc_controller_free(c);
 *
 * State  x0  = [x, y, psi, v_lon, v_lat, r, delta, a]   (SI, ENU, psi unwrapped; a = last command)
 *
 * What the controller assumes beyond its model (wmpc_fmi.mpc.assumptions.ControllerAssumptions, recorded in the
 * package's manifest.json "assumptions"): a known pure actuator delay, compensated in every step (the measured
 * state predicted over it with the commands sent during it, wmpc_delay.h; default WMPC_MODEL_DELAY_S of
 * wmpc_catalog.h, a runtime setting), and the friction the model and its g-g constraint were generated for
 * (compile-time: wmpc_model_mu_scale()).
 * Command cmd = [a, delta_dot]                          (m/s^2, rad/s)
 * Return codes are the values of enum wmpc_status (wmpc_rti.h).
 */
#ifndef WMPC_CONTROLLER_H
#define WMPC_CONTROLLER_H

#include <stdint.h>

#include "wmpc_rti.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Step-time statistics since create or reset (wall time of wmpc_step, CLOCK_MONOTONIC). */
typedef struct {
    long n_steps;    /* steps counted */
    double last_ms;  /* last step [ms] */
    double max_ms;   /* slowest step [ms] */
    double total_ms; /* sum over the steps [ms] (mean = total_ms / n_steps) */
    double last_qp_ms; /* QP part of the last step [ms] */
} wmpc_timing;

typedef struct wmpc_controller wmpc_controller;

/* ---- the compiled-in catalog (no controller needed) */
int wmpc_catalog_n_sets(void);
int wmpc_catalog_default_set(void);
const char *wmpc_catalog_hash(void);       /* SHA-256 hex of the theta table */
uint32_t wmpc_catalog_hash32(void);        /* its first 32 bits */
/* Copy set `index` into theta; WMPC_BAD_ARGUMENT (theta untouched) if index is not in the table. */
int wmpc_catalog_theta(int index, double theta[WMPC_NTHETA]);

/* ---- lifecycle */
/* New controller with the default set active and no reference; NULL when out of memory. */
wmpc_controller *wmpc_controller_create(void);
void wmpc_controller_free(wmpc_controller *c);
/* Forget the plan and the step statistics; keeps the reference and the active set. */
void wmpc_controller_reset(wmpc_controller *c);

/* ---- inputs */
/* Path of n points (s, x, y, psi unwrapped, v); closed != 0: a lap of `length` metres.
 * Copies the data (allocates: call before the loop). WMPC_OK or WMPC_BAD_ARGUMENT. */
int wmpc_controller_set_reference(wmpc_controller *c, int n, const double *s, const double *x,
                                  const double *y, const double *psi, const double *v, double length,
                                  int closed);
/* Use an external reference window for the next step only: (N+1) x 4 rows [x, y, psi, v]. */
int wmpc_controller_set_window(wmpc_controller *c, const double *yref);
/* Make catalog set `index` active from the next step on. Out of range (or c NULL): returns
 * WMPC_BAD_ARGUMENT and the active set stays as it was. */
int wmpc_controller_select(wmpc_controller *c, int index);

/* Compensate a pure actuator delay of `seconds` (rounded to whole WMPC_SIM_DT steps; 0: none) from the next
 * step on. Not in [0, WMPC_DELAY_MAX_STEPS * WMPC_SIM_DT] or NaN: WMPC_BAD_ARGUMENT, the delay stays. */
int wmpc_controller_set_model_delay(wmpc_controller *c, double seconds);
/* The delay compensated [s] (whole steps; -1 without a controller). */
double wmpc_controller_model_delay(const wmpc_controller *c);
/* The friction factor the model and its g-g-v constraint were generated for (1: the vehicle's own). */
double wmpc_model_mu_scale(void);
/* Online friction estimate (wmpc_friction.h) from the measured states of consecutive steps, on (1) or off (0);
 * either forgets the samples so far, as does wmpc_controller_reset. It is an output: the controller's model and
 * reference stay as they are. */
int wmpc_controller_set_friction_estimate(wmpc_controller *c, int on);
/* The estimated friction factor (0.30..1.00), or -1 while off or before 20 cornering samples. */
double wmpc_controller_friction_estimate(const wmpc_controller *c);
/* The fit's cost per factor of wmpc_friction_grid into cost[WMPC_FRICTION_N] (if not NULL); returns the
 * cornering samples so far (-1 without a controller). */
long wmpc_controller_friction_cost(const wmpc_controller *c, double *cost);

/* ---- the control period */
/* From the measured state to the command; returns the step status (enum wmpc_status). Never fails
 * hard: on a failed QP or non-finite data the command comes from the driver's fallback. With a delay set, the
 * NMPC solves from x0 predicted over it (the first step after create/reset fills the ring of sent commands
 * with x0's acceleration and steering rate 0). */
int wmpc_controller_step(wmpc_controller *c, const double x0[WMPC_NX], double cmd[2]);

/* ---- outputs */
int wmpc_controller_active_set(const wmpc_controller *c);
void wmpc_controller_get_info(const wmpc_controller *c, wmpc_info *info);    /* last step */
void wmpc_controller_get_timing(const wmpc_controller *c, wmpc_timing *timing);
/* The RTI driver underneath (plan, reference window); owned by c. */
wmpc_ctx *wmpc_controller_rti(wmpc_controller *c);

#ifdef __cplusplus
}
#endif
#endif
