/*
 * wmpc_delay.h - delay compensation: the measured state predicted over a known actuator delay.
 *
 * Automotive MPC's compensation of a pure actuator delay of n control periods: before each solve the measured
 * state is advanced n steps through the vehicle model's plant step (CasADi-generated C, RK4) with the commands
 * the controller itself sent during them - the ones still in the actuators' pipe - and the NMPC solves from
 * that predicted state; its acceleration becomes the last command (the one in force when the new command
 * arrives). The commands live in a fixed ring (WMPC_DELAY_CAP); nothing here allocates.
 *
 * One implementation for the closed loop in C (wmpc_fmi/sim/wmpc_loop.c) and the exported controller
 * (wmpc_controller.c); the Python loop's wmpc_fmi.mpc.assumptions.DelayPredictor does the same operations.
 */
#ifndef WMPC_DELAY_H
#define WMPC_DELAY_H

#ifdef __cplusplus
extern "C" {
#endif

#define WMPC_DELAY_CAP 128 /* commands a ring buffers (wmpc_fmi.mpc.assumptions.DELAY_CAP) */
#define WMPC_DELAY_MAX_STEPS (WMPC_DELAY_CAP - 3) /* longest delay predicted over, in steps */

/* CasADi's generated C interface: f(arg, res, iw, w, mem) */
typedef int (*wmpc_casadi_fn)(const double **arg, double **res, long long *iw, double *w, int mem);

/* the plant step f(x7, u2 = [a, delta_dot], P) -> (x_next7, derived6) with its parameters and work arrays */
typedef struct {
    wmpc_casadi_fn step;
    const double *P;
    long long *iw;
    double *w;
} wmpc_plant;

/* the last commands [a, delta_dot] (ring; head: where the next one goes) */
typedef struct {
    double buf[WMPC_DELAY_CAP * 2];
    int head;
} wmpc_delay_ring;

/* Every slot holds acceleration a0 and steering rate 0 (the state a controller starts from). */
void wmpc_delay_reset(wmpc_delay_ring *r, double a0);

/* Append a sent command. */
void wmpc_delay_push(wmpc_delay_ring *r, const double cmd[2]);

/* out[0..6] = xs[0..6] advanced `steps` (1..WMPC_DELAY_MAX_STEPS) plant steps with the ring's last `steps`
 * commands, oldest first; out[7] = the last command's acceleration. Returns 0, or -1 for steps out of range
 * or a plant step error. */
int wmpc_delay_predict(const wmpc_delay_ring *r, int steps, const wmpc_plant *plant, const double xs[8],
                       double out[8]);

#ifdef __cplusplus
}
#endif
#endif
