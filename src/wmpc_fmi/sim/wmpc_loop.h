/*
 * wmpc_loop.h - the closed loop in C: n steps of plant, state estimate, NMPC and metrics in one call.
 *
 * The same loop as wmpc_fmi.sim.lap.ClosedLoop.run (its Python step loop stays for plants that are FMUs
 * or user code): per step the controller sees the state estimate (the loop profile's moving average, or
 * the exact state), wmpc_step gives the command, the plant (the vehicle model's generated C step, the
 * one the FMU wraps) advances 0.02 s, the estimate takes the new sample, and the deviation is the
 * profile's metric. Compiled into the RTI library; the plant step comes as a function pointer.
 *
 * The loop state (plant state, applied acceleration, estimator buffer) lives in a caller-owned struct,
 * so a caller can snapshot and restore it with a plain copy.
 */
#ifndef WMPC_LOOP_H
#define WMPC_LOOP_H

#include "wmpc_delay.h"
#include "wmpc_rti.h"

#ifdef __cplusplus
extern "C" {
#endif

#define WMPC_EST_CAP 16    /* longest moving-average window */

/* the plant (wmpc_plant, wmpc_delay.h): plant_step(x7, u2, P) -> (x_next7, derived6), work arrays sized by
 * plant_step_work; WMPC_DELAY_CAP (wmpc_delay.h) also sizes the actuators' ring */

typedef struct {
    int use_estimator;         /* 1: the controller sees the moving average of windows[] samples */
    int windows[WMPC_NX];      /* 1..WMPC_EST_CAP */
    int metric_nearest;        /* 1: the authors' nearest-point metric; 0: the projection (the driver's info) */
    double max_lat_dev;        /* stop when |lateral deviation| exceeds it (<= 0: off) */
    double max_gg_ratio;       /* stop when the g-g ratio after a step exceeds it (<= 0: off) */
    /* reference points for the nearest-point metric */
    int n_ref;
    const double *ref_x, *ref_y, *ref_v;
    /* actuators (wmpc_fmi.sim.perturb.Actuator), per command [a, delta_dot]: pure delay of act_steps whole
     * steps and act_frac of one more (the step's mean of the two held commands), then a first-order lag
     * y += act_alpha (u - y) (act_alpha 0: none); use_actuator 0: the plant gets the command as it is */
    int use_actuator;
    int act_steps[2];
    double act_frac[2];
    double act_alpha[2];
    /* the controller's delay compensation (wmpc_fmi.mpc.assumptions.DelayPredictor): before each solve the state it
     * sees is predicted comp_steps steps ahead with the commands it sent during them, through the plant step
     * at the model's parameters P_model (0: none); wmpc_delay_predict, the exported controller's own */
    int comp_steps;
    const double *P_model;
} wmpc_loop_options;

typedef struct {
    double x[7];                        /* plant state */
    double a;                           /* applied acceleration */
    double xc[WMPC_NX];                 /* the state the controller sees at the next step */
    double buf[WMPC_EST_CAP * WMPC_NX]; /* estimator samples (ring) */
    long n_samples;
    double act_buf[WMPC_DELAY_CAP * 2]; /* the last commands (ring) */
    int act_head;                       /* where the next command goes */
    double act_y[2];                    /* lag outputs */
    wmpc_delay_ring comp;               /* the controller's last commands */
} wmpc_loop_state;

/* Start: plant at x8[0..6], acceleration x8[7]; the estimator forgets its samples (the first step sees
 * x8 as it is); the actuators hold acceleration x8[7] and steering rate 0. Does not reset the controller. */
void wmpc_loop_reset(wmpc_loop_state *st, const double x8[WMPC_NX]);

/* Up to n steps. Per step k writes X[7k..] (plant state before the step), XS[8k..] (state seen by the
 * controller), U[2k..] (command), UA[2k..] (the command the plant got, after the actuators), DER[6k..] (the
 * plant's derived signals after the step), REC[6k..] (s, lateral, velocity deviation, v_ref, solve_ms,
 * qp_iter) and STATUS[k]. NOISE (n x 8, or NULL) is added to what the controller measures at step k (the
 * state before the step without an estimator, else the estimator's sample after it). Stops after a step
 * that crosses a limit (*stopped = 1) or whose window ran past the end of an open reference (*ref_end = 1).
 * Returns the number of steps done, or -1 on a plant error. */
int wmpc_loop_run(wmpc_ctx *ctx, const wmpc_plant *plant, const wmpc_loop_options *opt, wmpc_loop_state *st,
                  int n, const double *NOISE, double *X, double *XS, double *U, double *UA, double *DER, double *REC,
                  int *STATUS, int *stopped, int *ref_end);

#ifdef __cplusplus
}
#endif
#endif
