/*
 * wmpc_rti.h - weights-varying NMPC, real-time iteration on HPIPM.
 *
 * One SQP step per call (RTI) with a generalised Gauss-Newton Hessian that keeps the curvature of the
 * combined-acceleration constraint; linearisation from CasADi-generated C (wmpc_model.h), the QP solved
 * by HPIPM's OCP-QP interior point method. All memory is allocated in wmpc_create(); wmpc_step()
 * allocates nothing.
 *
 * State  x = [x, y, psi, v_lon, v_lat, r, delta, a]   (SI, ENU, yaw unwrapped)
 * Input  u = [jerk, delta_dot]
 * Command  = [a, delta_dot] for the plant (a: see wmpc_options.command).
 * Weights theta = [q_xy, q_psi, q_v, r_j, r_w, L1, L2]
 *
 * The closed-loop conditions that belong to the controller (reference window, command timing, yaw cost,
 * Hessian, shifting, hard bounds) are options (wmpc_options); their defaults are compiled in from the
 * loop profile the library was generated for (WMPC_OPT_* in wmpc_dims.h, see wmpc_fmi.sim.profile).
 */
#ifndef WMPC_RTI_H
#define WMPC_RTI_H

#ifdef __cplusplus
extern "C" {
#endif

#include <stddef.h>
#include "wmpc_dims.h"

/* Status of a step (also returned by wmpc_step). Values are part of the CAN interface: keep them. */
enum wmpc_status {
    WMPC_OK = 0,            /* QP solved */
    WMPC_MAX_ITER = 1,      /* QP hit the iteration limit: its iterate is discarded, the last plan serves */
    WMPC_QP_FAILED = 2,     /* QP failed: fallback command from the last valid plan */
    WMPC_NAN_STATE = 3,     /* measured state not finite: fallback command, plan untouched */
    WMPC_NAN_SOLUTION = 4,  /* QP returned non-finite numbers: fallback command */
    WMPC_NO_REFERENCE = 5,  /* no reference set */
    WMPC_SAFE_STOP = 6,     /* no converged plan for WMPC_MAX_FALLBACK steps, or requested: braking to
                               standstill (see wmpc_request_safe_stop), latched until wmpc_reset */
    WMPC_BAD_ARGUMENT = 7   /* invalid argument to an API call (nothing changed) */
};

/* Per-step information. */
typedef struct {
    int status;          /* enum wmpc_status */
    int qp_status;       /* HPIPM status of the last QP */
    int qp_iter;         /* HPIPM iterations */
    int fallback_steps;  /* consecutive steps served from the fallback */
    double solve_ms;     /* wall time of the whole step [ms] */
    double qp_ms;        /* wall time of the QP solve [ms] */
    double s;            /* arc length of the projection on the reference [m] */
    double lat_dev;      /* signed lateral deviation, left positive [m] */
    double vel_dev;      /* v_lon - v_ref at the projection [m/s] */
    double v_ref;        /* reference speed at the projection [m/s] */
    long ref_index;      /* index of the reference point before the projection */
    int ref_end;         /* 1 if the window ran past the end of an open reference */
    long near_index;     /* index of the reference point nearest to the pose (0..n-1) */
} wmpc_info;

/* Reference window: */
#define WMPC_WINDOW_TIME 0    /* from the projection, resampled every Ts along the reference's time */
#define WMPC_WINDOW_PLANNER 1 /* the authors' planner emulator: nearest point, points while their time <= Tp,
                                 N+1 nodes uniform in point index */
/* Plant acceleration command: */
#define WMPC_COMMAND_INTEGRATE 0 /* a0 + sim_dt * jerk_0 */
#define WMPC_COMMAND_NODE1 1     /* the planned acceleration at node 1 (one Ts ahead) */
/* Hessian: */
#define WMPC_HESSIAN_GGN 0 /* Gauss-Newton + multiplier-weighted curvature of the g-g constraint */
#define WMPC_HESSIAN_GN 1  /* plain Gauss-Newton */

typedef struct {
    int window;      /* WMPC_WINDOW_* */
    int command;     /* WMPC_COMMAND_* */
    int yaw_mod_2pi; /* 1: yaw cost on psi mod 2pi against a reference yaw in [0, 2pi) */
    int hessian;     /* WMPC_HESSIAN_* */
    int shift;       /* 1: shift the previous plan by one controller period; 0: reuse it as it is */
    int hard_bounds; /* 1: jerk and acceleration bounds are hard constraints; 0: only the soft g-g circle */
} wmpc_options;

typedef struct wmpc_ctx wmpc_ctx;

wmpc_ctx *wmpc_create(void);
/* Digest of the OCP options this library was generated for (wmpc_fmi.mpc.ocp.OcpSpec.digest). */
const char *wmpc_ocp_digest(void);
void wmpc_free(wmpc_ctx *ctx);

/* Closed-loop options (defaults: WMPC_OPT_* of wmpc_dims.h). Takes effect at the next step; values out of
 * range give WMPC_BAD_ARGUMENT and change nothing. */
int wmpc_set_options(wmpc_ctx *ctx, const wmpc_options *opt);
void wmpc_get_options(const wmpc_ctx *ctx, wmpc_options *opt);

/* Weights; values are checked for finiteness and sign (bounds are the caller's policy). */
int wmpc_set_theta(wmpc_ctx *ctx, const double theta[WMPC_NTHETA]);
void wmpc_get_theta(const wmpc_ctx *ctx, double theta[WMPC_NTHETA]);

/* Reference path: n points of (s, x, y, psi unwrapped, v). closed != 0: lap of length `length`.
 * Copies the data (allocates: call before the loop, not per step). */
int wmpc_set_reference(wmpc_ctx *ctx, int n, const double *s, const double *x, const double *y,
                       const double *psi, const double *v, double length, int closed);

/* Reference window for the horizon from state x0: yref (N+1) x 4 rows of [x, y, psi, v]; psi aligned
 * with x0's yaw, or in [0, 2pi) with yaw_mod_2pi. Fills info's s/lat_dev/vel_dev/v_ref/ref_index. Used by wmpc_step and reference solvers. */
int wmpc_reference_window(wmpc_ctx *ctx, const double x0[WMPC_NX], double *yref, wmpc_info *info);

/* Use an external window instead of the stored path for the next step (yref as above). */
int wmpc_set_window(wmpc_ctx *ctx, const double *yref);

/* Forget the plan; the next step starts cold from x0 along the reference (as wmpc_set_cold_start(ctx,
 * WMPC_COLD_MEASURED, WMPC_N_ITER_COLD) says). */
void wmpc_reset(wmpc_ctx *ctx);

/* The first solve after a reset, until the next wmpc_reset (call it after wmpc_reset). Its linearisation
 * point: node 0 at x0, the other nodes at the window's poses and speeds (heading unwrapped from x0's), with
 * - WMPC_COLD_MEASURED: v_lat = yaw rate = 0, steering and acceleration of x0 (the default);
 * - WMPC_COLD_REFERENCE: on the reference's own motion: yaw rate v kappa, steering atan(L kappa),
 *   acceleration v dv/ds from the window (for a car placed on the reference's motion, mid-track);
 * and `iterations` SQP iterations (1..WMPC_COLD_ITER_MAX; 0: WMPC_N_ITER_COLD) on that first step instead
 * of one RTI step.
 * Bad values: WMPC_BAD_ARGUMENT, nothing changed. */
enum wmpc_cold_start { WMPC_COLD_MEASURED = 0, WMPC_COLD_REFERENCE = 1 };
#define WMPC_COLD_ITER_MAX 100
int wmpc_set_cold_start(wmpc_ctx *ctx, int mode, int iterations);

/* One controller period: from measured state x0 to command [a, delta_dot]. Never fails hard: on a
 * failed QP or non-finite data the command comes from the fallback (see enum wmpc_status). The solver
 * starts again from the measurement (the cold start of wmpc_set_cold_start; fallback and safe-stop state
 * kept) at the step after a cold start that did not converge while no plan has, and after WMPC_REINIT_AFTER
 * (2) failed QPs in a row; the cold start's iterations stop at a QP that hits its iteration limit. */
int wmpc_step(wmpc_ctx *ctx, const double x0[WMPC_NX], double cmd[2], wmpc_info *info);

/* Latch the safe stop (wmpc_step latches it itself after WMPC_MAX_FALLBACK steps without a converged plan,
 * as with pose_known = 1): from the next step on, wmpc_step brakes at the jerk limit to the safe-stop
 * deceleration and steers for the reference from x0's pose (pure pursuit on the window) - or, with
 * pose_known = 0 (e.g. the vehicle state went stale and x0 is extrapolated) or a non-finite x0, along the
 * last converged plan by the distance driven, then holds the steering. wmpc_reset clears it. */
void wmpc_request_safe_stop(wmpc_ctx *ctx, int pose_known);

/* Fault injection (a test and validation hook, like the CAN bus's fault injection; not for driving): the
 * next n calls of wmpc_step take their QP as failed - no QP is built or solved, the plan is not updated,
 * status WMPC_QP_FAILED with qp_status WMPC_QP_STATUS_INJECTED - so the command comes from the fallback
 * exactly as after a real failed QP (the last converged plan for up to WMPC_MAX_FALLBACK steps, then
 * the safe stop). A period that fails anyway (non-finite state, latched safe stop) counts too. n
 * replaces what is left of an earlier injection (0 cancels it); wmpc_reset clears it. n < 0 or no
 * context: WMPC_BAD_ARGUMENT, nothing changed. Costs wmpc_step one integer test. */
#define WMPC_QP_STATUS_INJECTED (-1) /* wmpc_info.qp_status of an injected failure (HPIPM's are >= 0) */
int wmpc_inject_qp_failures(wmpc_ctx *ctx, int n);

/* Snapshot and restore of a context's whole solver state (plan, last converged plan, fallback and safe-stop
 * state, HPIPM's warm start and workspace, weights, options), so that a caller can try several weight sets
 * from one state and carry on from any of them (a learner, what-if runs). A snapshot belongs to the context it
 * was taken from and to that context's current reference: wmpc_restore of a buffer from another context, of
 * one taken before a wmpc_set_reference, or of the wrong size returns WMPC_BAD_ARGUMENT and changes nothing.
 * wmpc_snapshot_size gives the bytes wmpc_snapshot writes (it returns WMPC_BAD_ARGUMENT when size is less). */
size_t wmpc_snapshot_size(const wmpc_ctx *ctx);
int wmpc_snapshot(const wmpc_ctx *ctx, void *buf, size_t size);
int wmpc_restore(wmpc_ctx *ctx, const void *buf, size_t size);

/* Predicted plan of the last step: x (N+1) x NX, u N x NU (row-major). */
void wmpc_get_plan(const wmpc_ctx *ctx, double *x, double *u);

#ifdef __cplusplus
}
#endif
#endif
