/*
 * wmpc_rti.c - real-time iteration driver of the weights-varying NMPC (see wmpc_rti.h).
 *
 * Hand-written because no maintained library offers an RTI loop over HPIPM that CasADi's generated
 * linearisation can feed without acados: CasADi's own `hpipm` conic in HPIPM's fastest mode gave
 * wrong solutions here, and its whole-solver exports take 4-9 ms a step (DESIGN.md).
 *
 * Per step:
 *   1. reference window: from the projection, resampled in time over the horizon (WMPC_WINDOW_TIME), or
 *      the authors' planner emulator: nearest point, then points while their summed time <= Tp, N+1
 *      nodes uniform in point index (WMPC_WINDOW_PLANNER);
 *   2. shift the previous plan by one controller period (linear interpolation between nodes), or reuse it
 *      as it is (options.shift = 0);
 *   3. linearise dynamics (RK4 + Jacobians) and the g-g constraint at the plan;
 *   4. Hessian = W (exact: y is linear in x, u), plus with WMPC_HESSIAN_GGN 2 mu J_phi' J_phi (generalised
 *      Gauss-Newton curvature of the squared terms of the g-g ratio, weighted by its last multiplier mu);
 *   5. solve the OCP-QP with HPIPM in absolute variables; the solution is the new plan.
 */
#include "wmpc_rti.h"
#include "wmpc_model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_sol.h"
#include "hpipm_d_part_cond.h"

#ifndef WMPC_QP_MU0
#define WMPC_QP_MU0 1e2
#endif
#ifndef WMPC_SAFE_STOP_STEER_TAU
/* time constant [s] of the safe stop's steering towards the pure-pursuit angle: a one-period (dead-beat) law
 * on the paper loop's lagging estimate of the angle chattered at the rate limit (measured with
 * python -m wmpc_fmi.sim.faults --k 200: 89 and 113 steps above 0.1 rad/s, peaks 0.322, stopping from top
 * speed and mid-corner on the oval; 0 and 5 steps, peaks 0.074 and 0.249 with 0.1 s) */
#define WMPC_SAFE_STOP_STEER_TAU 0.1
#endif
#ifndef WMPC_QP_COND_N2
#define WMPC_QP_COND_N2 0 /* 0: solve the sparse OCP-QP; > 0: partial condensing to this many stages */
#endif
#ifndef WMPC_QP_X0_ELIM
#define WMPC_QP_X0_ELIM 1 /* 1: x0 eliminated (stage 0 has no state); 0: x0 as NX equality bounds on stage 0 */
#endif
#ifndef WMPC_QP_DROP_FREE_BOUNDS
#define WMPC_QP_DROP_FREE_BOUNDS 1 /* 1: a disabled hard bound is not in the QP; 0: it is moved to +-NO_BOUND */
#endif
#define NX0 (WMPC_QP_X0_ELIM ? 0 : NX) /* states of QP stage 0 */
#ifndef WMPC_REINIT_AFTER
/* failed QPs in a row after which the next step starts again from the measurement (cold_plan, the cold start's
 * iterations): a failed QP leaves the plan it was linearised at, and a plan two QPs in a row fail at is not one
 * to go on from - kept, it was shifted on and failed for good (measured: the SSP 1.0 loop of docs/vecu.md,
 * whose first step sees the master's zero inputs, failed every step to the safe stop) */
#define WMPC_REINIT_AFTER 2
#endif

#define N WMPC_N
#define NX WMPC_NX
#define NU WMPC_NU
#define NY 4 /* reference entries per node: x, y, psi, v */
#define TWO_PI 6.283185307179586
#define NO_BOUND 1e6 /* value of a disabled bound */

struct wmpc_ctx {
    /* HPIPM */
    struct d_ocp_qp_dim dim;
    struct d_ocp_qp qp;
    struct d_ocp_qp_sol sol;
    struct d_ocp_qp_ipm_arg arg;
    struct d_ocp_qp_ipm_ws ws;
    void *mem_dim, *mem_qp, *mem_sol, *mem_arg, *mem_ws;
    /* sizes allocated: the larger of the two QP shapes (hard bounds in it or not), so that a change of
     * options.hard_bounds re-creates the QP in place (no allocation) */
    size_t sz_qp, sz_sol, sz_ws, sz_qp2, sz_sol2, sz_cond_ws, sz_dim, sz_dim2;
    int dual_ok; /* HPIPM's last solution holds converged multipliers and slacks (a dual warm start may use them) */
    int qp_nb; /* hard bounds in the QP's shape (1: jerk and a bounds present, hard or at NO_BOUND) */
    /* partial condensing (WMPC_QP_COND_N2 > 0): the IPM runs on qp2 */
    int cond;
    int block_size[N + 1];
    struct d_ocp_qp_dim dim2;
    struct d_ocp_qp qp2;
    struct d_ocp_qp_sol sol2;
    struct d_part_cond_qp_arg cond_arg;
    struct d_part_cond_qp_ws cond_ws;
    void *mem_dim2, *mem_qp2, *mem_sol2, *mem_cond_arg, *mem_cond_ws;
    /* plan */
    double xbar[(N + 1) * NX];
    double ubar[N * NU];
    double mu[N + 1];
    int have_plan;  /* xbar/ubar hold an iterate to linearise at */
    int fallback_steps;
    int failed_qps; /* steps in a row whose QP failed (WMPC_REINIT_AFTER) */
    double a_prev;
    /* the last converged plan: the only source of commands (a MAX_ITER iterate is linearised at, never driven) */
    double cp_x[(N + 1) * NX];
    double cp_u[N * NU];
    double cp_s[N + 1];  /* distance along the plan's nodes [m] */
    int have_cp;
    long cp_age;         /* controller periods since it was made */
    double cp_dist;      /* distance driven since it was made [m] */
    long cp_ref_seg;     /* reference segment nearest the plan's last node (-1: none, -2: not searched yet) */
    long cp_from_idx;    /* the car's reference segment when the plan was made (the search's start) */
    double cp_ref_t;     /* position on that segment [0, 1] */
    double v_last, delta_last; /* last finite measured speed and steering angle */
    int stop_requested;
    int stop_blind; /* the latched safe stop must not trust x0's pose */
    int inject_fail; /* controller periods left whose QP is taken as failed (wmpc_inject_qp_failures) */
    int cold_mode, cold_iters; /* the first solve after a reset (wmpc_set_cold_start) */
    /* weights and closed-loop options */
    double theta[WMPC_NTHETA];
    wmpc_options opt;
    /* reference path */
    int n_ref;
    double *rs, *rx, *ry, *rpsi, *rv, *rt; /* rt: cumulative time, n_ref + 1 entries */
    double ref_length, lap_time, psi_lap;
    int closed;
    unsigned long ref_gen; /* counts wmpc_set_reference calls (a snapshot is valid for one reference) */
    long last_idx;
    long *win;   /* planner window: point indices, win_cap entries */
    double *wyaw; /* planner window: yaw of those points */
    long win_cap;
    double yref[(N + 1) * NY];
    int use_ext_window;
    /* CasADi work */
    const casadi_real **arg_cs;
    casadi_real **res_cs;
    casadi_int *iw_cs;
    casadi_real *w_cs;
    /* scratch for stage data */
    double A[NX * NX], B[NX * NU], b[NX], Q[NX * NX], R[NU * NU], S[NU * NX], q[NX], r[NU];
    double C[NX], D[NU], h, Jh[NX], Jphi[2 * NX];
};

static double now_ms(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

static int all_finite(const double *v, int n) {
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* ---------------------------------------------------------------- creation */

/* The QP's shape. nb = 1: the jerk and acceleration bounds are in it (hard, or at NO_BOUND without
 * WMPC_QP_DROP_FREE_BOUNDS); nb = 0: only the steering bounds (soft) and the g-g circle. Constraints of a
 * stage are ordered [u bounds, x bounds, g-g]: soft ones are delta_dot (u), delta (x) and the g-g row. */
static void set_dims(struct d_ocp_qp_dim *dim, int nb) {
    const int nbu = nb ? NU : 1, nbx = nb ? 2 : 1;
    for (int k = 0; k <= N; k++) {
        d_ocp_qp_dim_set_nx(k, k == 0 ? NX0 : NX, dim);
        d_ocp_qp_dim_set_nu(k, k < N ? NU : 0, dim);
        if (k == 0) {
            d_ocp_qp_dim_set_nbx(k, NX0, dim);
            d_ocp_qp_dim_set_nbxe(k, NX0, dim); /* x0 as equality bounds, unless eliminated */
            d_ocp_qp_dim_set_nbu(k, nbu, dim);
            d_ocp_qp_dim_set_ng(k, 0, dim);
            d_ocp_qp_dim_set_ns(k, 1, dim); /* delta_dot */
        } else if (k < N) {
            d_ocp_qp_dim_set_nbx(k, nbx, dim); /* delta (soft), a */
            d_ocp_qp_dim_set_nbu(k, nbu, dim);
            d_ocp_qp_dim_set_ng(k, 1, dim); /* g-g circle (soft) */
            d_ocp_qp_dim_set_ns(k, 3, dim);
        } else {
            d_ocp_qp_dim_set_nbx(k, nbx, dim);
            d_ocp_qp_dim_set_nbu(k, 0, dim);
            d_ocp_qp_dim_set_ng(k, 1, dim);
            d_ocp_qp_dim_set_ns(k, 2, dim);
        }
    }
}

/* the shape the options ask for */
static int qp_nb_of(const wmpc_options *opt) { return opt->hard_bounds || !WMPC_QP_DROP_FREE_BOUNDS; }

/* constant parts of the QP: bound indices, slack indices, masks (hard bounds per options) */
static void set_static_qp(wmpc_ctx *c) {
    int idxbx0[NX] = {0, 1, 2, 3, 4, 5, 6, 7};
    const int nb = c->qp_nb, hard = c->opt.hard_bounds;
    /* u bounds [jerk, delta_dot] or [delta_dot]; x bounds [delta, a] or [delta] */
    int idxbu[NU] = {0, 1}, idxbu1[1] = {1}, idxbx[2] = {6, 7};
    /* without WMPC_QP_DROP_FREE_BOUNDS a disabled hard bound is moved far away (NO_BOUND), not masked: with
     * partial condensing, HPIPM's bound masks made the QPs of a whole Monteblanco lap fail (measured: set 7 of
     * the authors' catalog); with it, the bound is not in the QP at all */
    double lbu[NU] = {hard ? WMPC_JERK_MIN : -NO_BOUND, -WMPC_DELTA_DOT_MAX};
    double ubu[NU] = {hard ? WMPC_JERK_MAX : NO_BOUND, WMPC_DELTA_DOT_MAX};
    double lbx[2] = {-WMPC_DELTA_MAX, hard ? WMPC_A_MIN : -NO_BOUND};
    double ubx[2] = {WMPC_DELTA_MAX, hard ? WMPC_A_MAX : NO_BOUND};
    double zero_mask[1] = {0.0};
    const int nbu = nb ? NU : 1, nbx = nb ? 2 : 1, ddot = nb ? 1 : 0; /* ddot: delta_dot among the u bounds */
    for (int k = 0; k <= N; k++) {
        if (k < N) {
            d_ocp_qp_set_idxbu(k, nb ? idxbu : idxbu1, &c->qp);
            d_ocp_qp_set_lbu(k, lbu + (NU - nbu), &c->qp);
            d_ocp_qp_set_ubu(k, ubu + (NU - nbu), &c->qp);
        }
        if (k == 0) {
            int idxs[1] = {ddot};
            if (NX0 > 0) {
                d_ocp_qp_set_idxbx(k, idxbx0, &c->qp);
                d_ocp_qp_set_idxbxe(k, idxbx0, &c->qp);
            }
            d_ocp_qp_set_idxs(k, idxs, &c->qp);
        } else {
            d_ocp_qp_set_idxbx(k, idxbx, &c->qp);
            d_ocp_qp_set_lbx(k, lbx, &c->qp);
            d_ocp_qp_set_ubx(k, ubx, &c->qp);
            d_ocp_qp_set_lg_mask(k, zero_mask, &c->qp);
            if (k < N) {
                int idxs[3] = {ddot, nbu, nbu + nbx}; /* delta_dot, delta, g-g */
                d_ocp_qp_set_idxs(k, idxs, &c->qp);
            } else {
                int idxs[2] = {0, nbx}; /* delta, g-g */
                d_ocp_qp_set_idxs(k, idxs, &c->qp);
            }
        }
    }
}

/* the dimensions of the QP (and of its condensed form) for shape nb */
static void shape_qp(wmpc_ctx *c, int nb) {
    c->qp_nb = nb;
    set_dims(&c->dim, nb);
    if (c->cond) d_part_cond_qp_compute_dim(&c->dim, c->block_size, &c->dim2);
}

static size_t max_sz(size_t a, size_t b) { return a > b ? a : b; }

static void hpipm_setup(wmpc_ctx *c);

const char *wmpc_ocp_digest(void) { return WMPC_OCP_DIGEST; }

wmpc_ctx *wmpc_create(void) {
    wmpc_ctx *c = (wmpc_ctx *)calloc(1, sizeof(wmpc_ctx));
    if (!c) return NULL;
    c->sz_dim = (size_t)d_ocp_qp_dim_memsize(N);
    c->mem_dim = malloc(c->sz_dim);
    d_ocp_qp_dim_create(N, &c->dim, c->mem_dim);
    c->cond = WMPC_QP_COND_N2 > 0 && WMPC_QP_COND_N2 < N;
    if (c->cond) {
        int N2 = WMPC_QP_COND_N2;
        c->sz_dim2 = (size_t)d_ocp_qp_dim_memsize(N2);
        c->mem_dim2 = malloc(c->sz_dim2);
        d_ocp_qp_dim_create(N2, &c->dim2, c->mem_dim2);
        d_part_cond_qp_compute_block_size(N, N2, c->block_size);
        c->mem_cond_arg = malloc(d_part_cond_qp_arg_memsize(N2));
        d_part_cond_qp_arg_create(N2, &c->cond_arg, c->mem_cond_arg);
        d_part_cond_qp_arg_set_default(&c->cond_arg);
        d_part_cond_qp_arg_set_comp_dual_sol_ineq(1, &c->cond_arg);
    }
    shape_qp(c, 1);
    struct d_ocp_qp_dim *sdim = c->cond ? &c->dim2 : &c->dim;
    c->mem_arg = malloc(d_ocp_qp_ipm_arg_memsize(sdim));
    d_ocp_qp_ipm_arg_create(sdim, &c->arg, c->mem_arg);
    d_ocp_qp_ipm_arg_set_default(WMPC_QP_MODE, &c->arg);
    {
        int iter_max = WMPC_QP_ITER_MAX;
        double tol = WMPC_QP_TOL, mu0 = WMPC_QP_MU0;
        int pred_corr = WMPC_QP_PRED_CORR, warm = WMPC_QP_WARM_START;
        d_ocp_qp_ipm_arg_set_warm_start(&warm, &c->arg);
#ifdef WMPC_QP_RIC_ALG
        { int ra = WMPC_QP_RIC_ALG; d_ocp_qp_ipm_arg_set_ric_alg(&ra, &c->arg); }
#endif
        d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &c->arg);
        d_ocp_qp_ipm_arg_set_tol_stat(&tol, &c->arg);
        d_ocp_qp_ipm_arg_set_tol_eq(&tol, &c->arg);
        d_ocp_qp_ipm_arg_set_tol_ineq(&tol, &c->arg);
        d_ocp_qp_ipm_arg_set_tol_comp(&tol, &c->arg);
        d_ocp_qp_ipm_arg_set_mu0(&mu0, &c->arg);
        d_ocp_qp_ipm_arg_set_pred_corr(&pred_corr, &c->arg);
#ifdef WMPC_QP_WARM_MIN
        /* dual warm start (warm start 2): the previous multipliers and slacks, each raised to at least this */
        { double m = WMPC_QP_WARM_MIN; d_ocp_qp_ipm_arg_set_lam0_min(&m, &c->arg); d_ocp_qp_ipm_arg_set_t0_min(&m, &c->arg); }
#endif
    }
    /* memory for the larger of the two shapes */
    for (int nb = 0; nb <= 1; nb++) {
        shape_qp(c, nb);
        c->sz_qp = max_sz(c->sz_qp, (size_t)d_ocp_qp_memsize(&c->dim));
        c->sz_sol = max_sz(c->sz_sol, (size_t)d_ocp_qp_sol_memsize(&c->dim));
        c->sz_ws = max_sz(c->sz_ws, (size_t)d_ocp_qp_ipm_ws_memsize(sdim, &c->arg));
        if (c->cond) {
            c->sz_qp2 = max_sz(c->sz_qp2, (size_t)d_ocp_qp_memsize(&c->dim2));
            c->sz_sol2 = max_sz(c->sz_sol2, (size_t)d_ocp_qp_sol_memsize(&c->dim2));
            c->sz_cond_ws = max_sz(c->sz_cond_ws, (size_t)d_part_cond_qp_ws_memsize(&c->dim, c->block_size,
                                                                                     &c->dim2, &c->cond_arg));
        }
    }
    c->mem_qp = malloc(c->sz_qp);
    c->mem_sol = malloc(c->sz_sol);
    c->mem_ws = malloc(c->sz_ws);
    if (c->cond) {
        c->mem_qp2 = malloc(c->sz_qp2);
        c->mem_sol2 = malloc(c->sz_sol2);
        c->mem_cond_ws = malloc(c->sz_cond_ws);
    }
    c->opt.window = WMPC_OPT_WINDOW;
    c->opt.command = WMPC_OPT_COMMAND;
    c->opt.yaw_mod_2pi = WMPC_OPT_YAW_MOD_2PI;
    c->opt.hessian = WMPC_OPT_HESSIAN;
    c->opt.shift = WMPC_OPT_SHIFT;
    c->opt.hard_bounds = WMPC_OPT_HARD_BOUNDS;
    shape_qp(c, qp_nb_of(&c->opt));
    {
        casadi_int sz_arg = 0, sz_res = 0, sz_iw = 0, sz_w = 0, a, r, i, w;
        wmpc_disc_work(&a, &r, &i, &w);
        sz_arg = a; sz_res = r; sz_iw = i; sz_w = w;
        wmpc_gg_work(&a, &r, &i, &w);
        if (a > sz_arg) sz_arg = a;
        if (r > sz_res) sz_res = r;
        if (i > sz_iw) sz_iw = i;
        if (w > sz_w) sz_w = w;
        c->arg_cs = (const casadi_real **)calloc((size_t)sz_arg + 1, sizeof(casadi_real *));
        c->res_cs = (casadi_real **)calloc((size_t)sz_res + 1, sizeof(casadi_real *));
        c->iw_cs = (casadi_int *)calloc((size_t)sz_iw + 1, sizeof(casadi_int));
        c->w_cs = (casadi_real *)calloc((size_t)sz_w + 1, sizeof(casadi_real));
    }
    if (!c->mem_dim || !c->mem_qp || !c->mem_sol || !c->mem_arg || !c->mem_ws || !c->arg_cs || !c->res_cs ||
        !c->iw_cs || !c->w_cs || (c->cond && (!c->mem_qp2 || !c->mem_sol2 || !c->mem_cond_ws))) {
        wmpc_free(c);
        return NULL;
    }
    {
        double th[WMPC_NTHETA] = WMPC_THETA_DEFAULT;
        memcpy(c->theta, th, sizeof(th));
    }
    wmpc_reset(c);
    return c;
}

static void free_reference(wmpc_ctx *c) {
    free(c->rs); free(c->rx); free(c->ry); free(c->rpsi); free(c->rv); free(c->rt); free(c->win); free(c->wyaw);
    c->rs = c->rx = c->ry = c->rpsi = c->rv = c->rt = c->wyaw = NULL;
    c->win = NULL;
    c->n_ref = 0;
    c->win_cap = 0;
}

void wmpc_free(wmpc_ctx *c) {
    if (!c) return;
    free(c->mem_dim); free(c->mem_qp); free(c->mem_sol); free(c->mem_arg); free(c->mem_ws);
    free(c->mem_dim2); free(c->mem_qp2); free(c->mem_sol2); free(c->mem_cond_arg); free(c->mem_cond_ws);
    free((void *)c->arg_cs); free(c->res_cs); free(c->iw_cs); free(c->w_cs);
    free_reference(c);
    free(c);
}

/* ---------------------------------------------------------------- settings */

int wmpc_set_theta(wmpc_ctx *c, const double theta[WMPC_NTHETA]) {
    if (!c || !theta || !all_finite(theta, WMPC_NTHETA)) return WMPC_BAD_ARGUMENT;
    for (int i = 0; i < WMPC_NTHETA; i++)
        if (theta[i] < 0.0) return WMPC_BAD_ARGUMENT;
    memcpy(c->theta, theta, sizeof(c->theta));
    return WMPC_OK;
}

void wmpc_get_theta(const wmpc_ctx *c, double theta[WMPC_NTHETA]) { memcpy(theta, c->theta, sizeof(c->theta)); }

int wmpc_set_options(wmpc_ctx *c, const wmpc_options *opt) {
    if (!c || !opt) return WMPC_BAD_ARGUMENT;
    if ((opt->window != WMPC_WINDOW_TIME && opt->window != WMPC_WINDOW_PLANNER) ||
        (opt->command != WMPC_COMMAND_INTEGRATE && opt->command != WMPC_COMMAND_NODE1) ||
        (opt->hessian != WMPC_HESSIAN_GGN && opt->hessian != WMPC_HESSIAN_GN) || (opt->yaw_mod_2pi & ~1) ||
        (opt->shift & ~1) || (opt->hard_bounds & ~1))
        return WMPC_BAD_ARGUMENT;
    int bounds_changed = opt->hard_bounds != c->opt.hard_bounds;
    c->opt = *opt;
    if (bounds_changed) {
        if (qp_nb_of(opt) != c->qp_nb) {
            /* the QP's shape changes: its structures are re-created in their memory (sized for either shape)
             * and the IPM starts from zero at the next step; the plan it linearises at stays */
            shape_qp(c, qp_nb_of(opt));
            hpipm_setup(c);
            c->dual_ok = 0;
        } else {
            set_static_qp(c);
        }
    }
    c->last_idx = -1;
    return WMPC_OK;
}

void wmpc_get_options(const wmpc_ctx *c, wmpc_options *opt) { *opt = c->opt; }

int wmpc_set_reference(wmpc_ctx *c, int n, const double *s, const double *x, const double *y, const double *psi,
                       const double *v, double length, int closed) {
    if (!c || n < 2 || !s || !x || !y || !psi || !v) return WMPC_BAD_ARGUMENT;
    if (!all_finite(s, n) || !all_finite(x, n) || !all_finite(y, n) || !all_finite(psi, n) || !all_finite(v, n))
        return WMPC_BAD_ARGUMENT;
    for (int i = 1; i < n; i++)
        if (!(s[i] > s[i - 1])) return WMPC_BAD_ARGUMENT;
    if (closed && !(length > s[n - 1])) return WMPC_BAD_ARGUMENT;
    free_reference(c);
    size_t sz = (size_t)n * sizeof(double);
    c->rs = malloc(sz); c->rx = malloc(sz); c->ry = malloc(sz); c->rpsi = malloc(sz); c->rv = malloc(sz);
    c->rt = malloc(sz + sizeof(double));
    /* the planner window holds at most a few laps of points (more only on a track shorter than the horizon) */
    c->win_cap = 4 * ((long)n + 1) + 64;
    c->win = malloc((size_t)c->win_cap * sizeof(long));
    c->wyaw = malloc((size_t)c->win_cap * sizeof(double));
    if (!c->rs || !c->rx || !c->ry || !c->rpsi || !c->rv || !c->rt || !c->win || !c->wyaw) {
        free_reference(c);
        return WMPC_BAD_ARGUMENT;
    }
    memcpy(c->rs, s, sz); memcpy(c->rx, x, sz); memcpy(c->ry, y, sz); memcpy(c->rpsi, psi, sz);
    memcpy(c->rv, v, sz);
    c->n_ref = n;
    c->ref_gen++;
    c->closed = closed ? 1 : 0;
    c->ref_length = closed ? length : s[n - 1];
    /* cumulative time along the path with the reference speed (guarded against standstill) */
    c->rt[0] = 0.0;
    for (int i = 1; i < n; i++) {
        double vm = 0.5 * (fmax(v[i - 1], 0.5) + fmax(v[i], 0.5));
        c->rt[i] = c->rt[i - 1] + (s[i] - s[i - 1]) / vm;
    }
    if (closed) {
        double vm = 0.5 * (fmax(v[n - 1], 0.5) + fmax(v[0], 0.5));
        c->rt[n] = c->rt[n - 1] + (length - s[n - 1]) / vm;
        c->lap_time = c->rt[n];
        c->psi_lap = TWO_PI * round((psi[n - 1] - psi[0]) / TWO_PI);
    } else {
        c->rt[n] = c->rt[n - 1];
        c->lap_time = c->rt[n - 1];
        c->psi_lap = 0.0;
    }
    c->last_idx = -1;
    c->use_ext_window = 0;
    return WMPC_OK;
}

int wmpc_set_window(wmpc_ctx *c, const double *yref) {
    if (!c || !yref || !all_finite(yref, (N + 1) * NY)) return WMPC_BAD_ARGUMENT;
    memcpy(c->yref, yref, sizeof(c->yref));
    c->use_ext_window = 1;
    return WMPC_OK;
}

/* (Re)create every HPIPM structure that holds data of a solve (QP, condensed QP and its workspace,
 * solutions, IPM workspace) in its own, zeroed memory; a controller after wmpc_reset is then in exactly
 * the state of a fresh one, whatever a failed run left there (no allocation). */
static void hpipm_setup(wmpc_ctx *c) {
    memset(c->mem_qp, 0, c->sz_qp);
    d_ocp_qp_create(&c->dim, &c->qp, c->mem_qp);
    memset(c->mem_sol, 0, c->sz_sol);
    d_ocp_qp_sol_create(&c->dim, &c->sol, c->mem_sol);
    struct d_ocp_qp_dim *sdim = &c->dim;
    if (c->cond) {
        memset(c->mem_qp2, 0, c->sz_qp2);
        d_ocp_qp_create(&c->dim2, &c->qp2, c->mem_qp2);
        memset(c->mem_sol2, 0, c->sz_sol2);
        d_ocp_qp_sol_create(&c->dim2, &c->sol2, c->mem_sol2);
        memset(c->mem_cond_ws, 0, c->sz_cond_ws);
        d_part_cond_qp_ws_create(&c->dim, c->block_size, &c->dim2, &c->cond_arg, &c->cond_ws, c->mem_cond_ws);
        sdim = &c->dim2;
    }
    memset(c->mem_ws, 0, c->sz_ws);
    d_ocp_qp_ipm_ws_create(sdim, &c->arg, &c->ws, c->mem_ws);
    set_static_qp(c);
}

void wmpc_reset(wmpc_ctx *c) {
    c->have_plan = 0;
    c->fallback_steps = 0;
    c->failed_qps = 0;
    c->last_idx = -1;
    c->a_prev = 0.0;
    c->use_ext_window = 0;
    memset(c->mu, 0, sizeof(c->mu));
    memset(c->xbar, 0, sizeof(c->xbar));
    memset(c->ubar, 0, sizeof(c->ubar));
    memset(c->yref, 0, sizeof(c->yref));
    memset(c->cp_x, 0, sizeof(c->cp_x));
    memset(c->cp_u, 0, sizeof(c->cp_u));
    memset(c->cp_s, 0, sizeof(c->cp_s));
    c->have_cp = 0;
    c->cp_age = 0;
    c->cp_dist = 0.0;
    c->v_last = 0.0;
    c->delta_last = 0.0;
    c->stop_requested = 0;
    c->stop_blind = 0;
    c->inject_fail = 0;
    c->cold_mode = WMPC_COLD_MEASURED;
    c->cold_iters = WMPC_N_ITER_COLD;
    c->dual_ok = 0;
    hpipm_setup(c);
}

int wmpc_set_cold_start(wmpc_ctx *c, int mode, int iterations) {
    if (!c || (mode != WMPC_COLD_MEASURED && mode != WMPC_COLD_REFERENCE) || iterations < 0
        || iterations > WMPC_COLD_ITER_MAX)
        return WMPC_BAD_ARGUMENT;
    c->cold_mode = mode;
    c->cold_iters = iterations ? iterations : WMPC_N_ITER_COLD;
    return WMPC_OK;
}

/* ---------------------------------------------------------------- reference window */

/* point i of the path (i may be n for a closed path: the first point one lap on) */
static void ref_point(const wmpc_ctx *c, long i, double *x, double *y, double *psi, double *v, double *s) {
    if (i >= c->n_ref) {
        *x = c->rx[0]; *y = c->ry[0]; *psi = c->rpsi[0] + c->psi_lap; *v = c->rv[0]; *s = c->ref_length;
    } else {
        *x = c->rx[i]; *y = c->ry[i]; *psi = c->rpsi[i]; *v = c->rv[i]; *s = c->rs[i];
    }
}

/* squared distance from (px, py) to segment i -> i+1; returns the segment parameter in t */
static double seg_dist2(const wmpc_ctx *c, long i, double px, double py, double *t) {
    double x0, y0, p0, v0, s0, x1, y1, p1, v1, s1;
    ref_point(c, i, &x0, &y0, &p0, &v0, &s0);
    ref_point(c, i + 1, &x1, &y1, &p1, &v1, &s1);
    double dx = x1 - x0, dy = y1 - y0, l2 = dx * dx + dy * dy;
    double tt = l2 > 0 ? ((px - x0) * dx + (py - y0) * dy) / l2 : 0.0;
    tt = clampd(tt, 0.0, 1.0);
    double ex = x0 + tt * dx - px, ey = y0 + tt * dy - py;
    *t = tt;
    return ex * ex + ey * ey;
}

static long n_segments(const wmpc_ctx *c) { return c->closed ? c->n_ref : c->n_ref - 1; }

static long wrap_seg(const wmpc_ctx *c, long i) {
    long ns = n_segments(c);
    if (c->closed) {
        i %= ns;
        if (i < 0) i += ns;
        return i;
    }
    return i < 0 ? 0 : (i >= ns ? ns - 1 : i);
}

static int window_time(wmpc_ctx *c, const double x0[WMPC_NX], double *yref, wmpc_info *info) {
    double px = x0[0], py = x0[1], t = 0.0, best = INFINITY, tt;
    long ibest = 0, ns = n_segments(c);
    /* 1. nearest segment: global search after a reset, local search (+-60 segments) afterwards */
    if (c->last_idx < 0) {
        for (long i = 0; i < ns; i++) {
            double d = seg_dist2(c, i, px, py, &tt);
            if (d < best) { best = d; ibest = i; t = tt; }
        }
    } else {
        for (long j = -20; j <= 60; j++) {
            long i = wrap_seg(c, c->last_idx + j);
            double d = seg_dist2(c, i, px, py, &tt);
            if (d < best) { best = d; ibest = i; t = tt; }
        }
    }
    c->last_idx = ibest;
    double xa, ya, pa, va, sa, xb, yb, pb, vb, sb;
    ref_point(c, ibest, &xa, &ya, &pa, &va, &sa);
    ref_point(c, ibest + 1, &xb, &yb, &pb, &vb, &sb);
    double dx = xb - xa, dy = yb - ya, l = sqrt(dx * dx + dy * dy);
    double qx = xa + t * dx, qy = ya + t * dy;
    double lat = l > 0 ? (dx * (py - qy) - dy * (px - qx)) / l : 0.0;
    double vref0 = va + t * (vb - va);
    double t0 = c->rt[ibest] + t * (c->rt[ibest + 1] - c->rt[ibest]);
    if (info) {
        info->s = sa + t * (sb - sa);
        info->lat_dev = lat;
        info->v_ref = vref0;
        info->vel_dev = x0[3] - vref0;
        info->ref_index = ibest;
        info->ref_end = 0;
        info->near_index = (t <= 0.5 ? ibest : ibest + 1) % c->n_ref;
    }
    /* 2. resample in time: node k at t0 + k Ts along the reference speed profile */
    long j = ibest;
    int laps = 0; /* completed laps inside the window (closed paths) */
    for (int k = 0; k <= N; k++) {
        double tk = t0 + k * WMPC_TS;
        if (c->closed) {
            tk -= laps * c->lap_time;
            while (tk >= c->rt[j + 1]) {
                j++;
                if (j >= ns) { j = 0; laps++; tk -= c->lap_time; }
            }
        } else {
            if (tk >= c->rt[c->n_ref - 1]) {
                tk = c->rt[c->n_ref - 1];
                if (info) info->ref_end = 1;
            }
            while (j < ns - 1 && tk > c->rt[j + 1]) j++;
        }
        double x1, y1, p1, v1, s1, x2, y2, p2, v2, s2;
        ref_point(c, j, &x1, &y1, &p1, &v1, &s1);
        ref_point(c, j + 1, &x2, &y2, &p2, &v2, &s2);
        double dt = c->rt[j + 1] - c->rt[j];
        double f = dt > 0 ? clampd((tk - c->rt[j]) / dt, 0.0, 1.0) : 0.0;
        double *yr = yref + k * NY;
        yr[0] = x1 + f * (x2 - x1);
        yr[1] = y1 + f * (y2 - y1);
        yr[2] = p1 + f * (p2 - p1) + laps * c->psi_lap;
        yr[3] = v1 + f * (v2 - v1);
    }
    /* 3. align the reference heading with the car's (unwrapped) yaw */
    double shift = TWO_PI * round((x0[2] - yref[2]) / TWO_PI);
    for (int k = 0; k <= N; k++) yref[k * NY + 2] += shift;
    return WMPC_OK;
}

/* points of the planner window: the path's points, on a closed path with its closing point (a repeat of
 * point 0 one lap on) as in the authors' reference files */
static long n_points(const wmpc_ctx *c) { return c->closed ? c->n_ref + 1 : c->n_ref; }

static double mod_2pi(double a) {
    double m = fmod(a, TWO_PI);
    return m < 0 ? m + TWO_PI : m;
}

static double point_dist2(const wmpc_ctx *c, long i, double px, double py) {
    double x, y, p, v, s;
    ref_point(c, i, &x, &y, &p, &v, &s);
    return (x - px) * (x - px) + (y - py) * (y - py);
}

/* linear interpolation of vals[0..m-1] at fractional index pos (np.interp on 0..m-1) */
static double interp_index(const double *vals, long m, double pos) {
    if (m < 2 || pos <= 0.0) return vals[0];
    if (pos >= (double)(m - 1)) return vals[m - 1];
    long i = (long)floor(pos);
    double f = pos - (double)i;
    return vals[i] + f * (vals[i + 1] - vals[i]);
}

/* The authors' planner emulator (DESIGN.md, "The authors' closed loop", item 3). */
static int window_planner(wmpc_ctx *c, const double x0[WMPC_NX], double *yref, wmpc_info *info) {
    const long np = n_points(c);
    const double px = x0[0], py = x0[1], tp = N * WMPC_TS;
    /* 1. nearest point, the first of equals (argmin): global after a reset, local afterwards */
    long ib = 0;
    double best = INFINITY;
    if (c->last_idx < 0 || c->last_idx >= np) {
        for (long i = 0; i < np; i++) {
            double d = point_dist2(c, i, px, py);
            if (d < best) { best = d; ib = i; }
        }
    } else {
        for (long j = -20; j <= 60; j++) {
            long i = c->last_idx + j;
            if (c->closed) { i %= np; if (i < 0) i += np; }
            else if (i < 0 || i >= np) continue;
            double d = point_dist2(c, i, px, py);
            if (d < best || (d == best && i < ib)) { best = d; ib = i; }
        }
    }
    c->last_idx = ib;
    /* 2. the points ahead while the time to reach them, |dp| / v of each next point, stays <= Tp */
    double x, y, p, v, s, xn, yn, pn, vn, sn;
    long m = 1;
    int ended = 0, laps = 0;
    double tsum = 0.0;
    c->win[0] = ib;
    ref_point(c, ib, &x, &y, &p, &v, &s);
    c->wyaw[0] = c->opt.yaw_mod_2pi ? mod_2pi(p) : p;
    while (tsum <= tp && m < c->win_cap) {
        long cur = c->win[m - 1], nxt = cur + 1;
        if (nxt >= np) {
            if (!c->closed) { ended = 1; break; }
            nxt = 0;
            laps++;
        }
        ref_point(c, cur, &x, &y, &p, &v, &s);
        ref_point(c, nxt, &xn, &yn, &pn, &vn, &sn);
        c->win[m] = nxt;
        c->wyaw[m] = c->opt.yaw_mod_2pi ? mod_2pi(pn) : pn + laps * c->psi_lap;
        m++;
        tsum += sqrt((xn - x) * (xn - x) + (yn - y) * (yn - y)) / fmax(vn, 0.1);
    }
    /* yaw in [0, 2pi) jumps by 2pi where it wraps: interpolate it unwrapped when a jump > 250 deg is in
     * the window, then map back (as the authors' emulator does) */
    int unwrap = 0;
    if (c->opt.yaw_mod_2pi)
        for (long j = 1; j < m; j++)
            if (fabs(c->wyaw[j] - c->wyaw[j - 1]) > 250.0 * TWO_PI / 360.0) { unwrap = 1; break; }
    if (unwrap)
        for (long j = 1; j < m; j++)
            c->wyaw[j] -= TWO_PI * round((c->wyaw[j] - c->wyaw[j - 1]) / TWO_PI);
    /* 3. N+1 nodes uniform in point index */
    for (int k = 0; k <= N; k++) {
        double pos = (double)k * (double)(m - 1) / (double)N;
        long i = m < 2 || pos <= 0.0 ? 0 : (pos >= (double)(m - 1) ? m - 2 : (long)floor(pos));
        double f = m < 2 ? 0.0 : pos - (double)i;
        long i1 = m < 2 ? i : i + 1;
        ref_point(c, c->win[i], &x, &y, &p, &v, &s);
        ref_point(c, c->win[i1], &xn, &yn, &pn, &vn, &sn);
        double *yr = yref + k * NY;
        yr[0] = x + f * (xn - x);
        yr[1] = y + f * (yn - y);
        yr[2] = interp_index(c->wyaw, m, pos);
        yr[3] = v + f * (vn - v);
        if (unwrap) yr[2] = mod_2pi(yr[2]);
    }
    if (!c->opt.yaw_mod_2pi) {
        double sh = TWO_PI * round((x0[2] - yref[2]) / TWO_PI);
        for (int k = 0; k <= N; k++) yref[k * NY + 2] += sh;
    }
    if (info) {
        ref_point(c, ib, &x, &y, &p, &v, &s);
        info->s = s;
        info->lat_dev = -sin(p) * (px - x) + cos(p) * (py - y);
        info->v_ref = v;
        info->vel_dev = x0[3] - v;
        info->ref_index = ib % c->n_ref;
        info->near_index = ib % c->n_ref;
        info->ref_end = ended;
    }
    return WMPC_OK;
}

int wmpc_reference_window(wmpc_ctx *c, const double x0[WMPC_NX], double *yref, wmpc_info *info) {
    if (!c || c->n_ref < 2) return WMPC_NO_REFERENCE;
    return c->opt.window == WMPC_WINDOW_PLANNER ? window_planner(c, x0, yref, info) : window_time(c, x0, yref, info);
}

/* ---------------------------------------------------------------- plan handling */

/* shift the plan forward in time by frac of a node (0 < frac <= 1), extrapolating the last node */
static void shift_plan(wmpc_ctx *c, double frac) {
    for (int k = 0; k < N; k++) {
        for (int i = 0; i < NX; i++)
            c->xbar[k * NX + i] += frac * (c->xbar[(k + 1) * NX + i] - c->xbar[k * NX + i]);
        if (k < N - 1)
            for (int i = 0; i < NU; i++)
                c->ubar[k * NU + i] += frac * (c->ubar[(k + 1) * NU + i] - c->ubar[k * NU + i]);
        c->mu[k] += frac * (c->mu[k + 1] - c->mu[k]);
    }
    /* last node: roll the model with the last input held */
    {
        const casadi_real *xin = c->xbar + (N - 1) * NX;
        double xn[NX];
        c->arg_cs[0] = xin;
        c->arg_cs[1] = c->ubar + (N - 1) * NU;
        c->res_cs[0] = xn; c->res_cs[1] = c->A; c->res_cs[2] = c->B;
        wmpc_disc(c->arg_cs, c->res_cs, c->iw_cs, c->w_cs, 0);
        if (all_finite(xn, NX)) memcpy(c->xbar + N * NX, xn, sizeof(xn));
    }
}

/* The linearisation point of the first solve after a reset: the window's poses and speeds, the measured
 * v_lat = yaw rate = 0, steering and acceleration. Its heading is the window's unwrapped from the car's: the
 * window's yaw (in [0, 2pi) under the mod-2pi yaw cost) jumps by 2pi where it wraps and may lie 2pi k from
 * the car's, and the yaw cost's reference follows the 2pi multiple of each node's linearisation point - a
 * jump there asked the first QP for a full turn (measured: the g-g ratio to 1.2-1.5 and the steering rate at
 * its limit in both directions, starting where the heading wraps within the first window). */
static void cold_plan(wmpc_ctx *c, const double x0[NX]) {
    double prev = x0[2];
    for (int k = 0; k <= N; k++) {
        double *xk = c->xbar + k * NX;
        memcpy(xk, x0, NX * sizeof(double));
        xk[0] = c->yref[k * NY + 0];
        xk[1] = c->yref[k * NY + 1];
        xk[2] = c->yref[k * NY + 2] + TWO_PI * round((prev - c->yref[k * NY + 2]) / TWO_PI);
        prev = xk[2];
        xk[3] = c->yref[k * NY + 3];
        xk[4] = 0.0; xk[5] = 0.0;
    }
    if (c->cold_mode == WMPC_COLD_REFERENCE) {
        /* on the reference's own motion: yaw rate v kappa, steering atan(L kappa), acceleration v dv/ds, with
         * kappa and dv/ds from the neighbouring nodes' (unwrapped) headings, speeds and distances */
        for (int k = 1; k <= N; k++) {
            const double *xa = c->xbar + (k - 1) * NX, *xb = c->xbar + (k < N ? k + 1 : k) * NX;
            double ds = 0.0;
            for (int j = k - 1; j < (k < N ? k + 1 : k); j++) {
                const double *p = c->xbar + j * NX, *q = p + NX;
                ds += sqrt((q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1]));
            }
            double *xk = c->xbar + k * NX;
            double kappa = ds > 1e-6 ? (xb[2] - xa[2]) / ds : 0.0, dvds = ds > 1e-6 ? (xb[3] - xa[3]) / ds : 0.0;
            xk[5] = xk[3] * kappa;
            xk[6] = clampd(atan(WMPC_WHEELBASE * kappa), -WMPC_DELTA_MAX, WMPC_DELTA_MAX);
            xk[7] = clampd(xk[3] * dvds, WMPC_A_MIN, WMPC_A_MAX);
        }
    }
    memcpy(c->xbar, x0, NX * sizeof(double));
    memset(c->ubar, 0, sizeof(c->ubar));
    memset(c->mu, 0, sizeof(c->mu));
}

/* ---------------------------------------------------------------- QP */

static void build_qp(wmpc_ctx *c, const double x0[NX]) {
    const double *th = c->theta;
    double wx[4] = {th[0], th[0], th[1], th[2]};
    double wu[2] = {th[3], th[4]};
    const double reg = 1e-8;
    for (int k = 0; k <= N; k++) {
        const double sc = (k < N) ? WMPC_STAGE_SCALE : 1.0;
        double *xk = c->xbar + k * NX;
        const double *yr = c->yref + k * NY;
        /* cost: Q = diag(sc W_x) + GGN curvature; q = -Q_W yref - H_c xbar */
        memset(c->Q, 0, sizeof(c->Q));
        memset(c->q, 0, sizeof(c->q));
        for (int i = 0; i < NX; i++) c->Q[i * NX + i] = reg;
        for (int i = 0; i < 4; i++) {
            double target = yr[i];
            /* yaw cost on psi mod 2pi: linearised at xbar_k, the reference moves by the 2pi multiple of xbar_k */
            if (i == 2 && c->opt.yaw_mod_2pi) target += TWO_PI * floor(xk[2] / TWO_PI);
            c->Q[i * NX + i] += sc * wx[i];
            c->q[i] = -sc * wx[i] * target;
        }
        if (k >= 1) {
            c->arg_cs[0] = xk;
            c->res_cs[0] = &c->h; c->res_cs[1] = c->Jh; c->res_cs[2] = c->Jphi;
            wmpc_gg(c->arg_cs, c->res_cs, c->iw_cs, c->w_cs, 0);
            double m = c->mu[k] > 0 && c->opt.hessian == WMPC_HESSIAN_GGN ? c->mu[k] : 0.0;
            if (m > 0) {
                /* Jphi is 2 x NX column-major: Jphi[j*2 + r] */
                for (int a = 0; a < NX; a++)
                    for (int b2 = 0; b2 < NX; b2++) {
                        double hc = 2.0 * m * (c->Jphi[a * 2] * c->Jphi[b2 * 2] + c->Jphi[a * 2 + 1] * c->Jphi[b2 * 2 + 1]);
                        c->Q[b2 * NX + a] += hc;
                        c->q[a] -= hc * xk[b2];
                    }
            }
            /* linearised g-g constraint: Jh x <= 1 - h + Jh xbar (soft) */
            double ug = 1.0 - c->h;
            for (int i = 0; i < NX; i++) ug += c->Jh[i] * xk[i];
            memset(c->D, 0, sizeof(c->D));
            d_ocp_qp_set_C(k, c->Jh, &c->qp); /* 1 x NX, same layout either way */
            if (k < N) d_ocp_qp_set_D(k, c->D, &c->qp);
            d_ocp_qp_set_ug(k, &ug, &c->qp);
            double lg = -1e9;
            d_ocp_qp_set_lg(k, &lg, &c->qp);
        }
        if (k > 0 || NX0 > 0) { /* x0 eliminated: stage 0's state cost is a constant */
            d_ocp_qp_set_Q(k, c->Q, &c->qp);
            d_ocp_qp_set_q(k, c->q, &c->qp);
        }
        /* slack penalties */
        {
            int ns = (k == 0) ? 1 : (k < N ? 3 : 2);
            double Z[3], z[3];
            for (int i = 0; i < ns; i++) { Z[i] = sc * th[6]; z[i] = sc * th[5]; }
            d_ocp_qp_set_Zl(k, Z, &c->qp); d_ocp_qp_set_Zu(k, Z, &c->qp);
            d_ocp_qp_set_zl(k, z, &c->qp); d_ocp_qp_set_zu(k, z, &c->qp);
        }
        if (k < N) {
            memset(c->R, 0, sizeof(c->R));
            memset(c->S, 0, sizeof(c->S));
            c->R[0] = sc * wu[0] + reg;
            c->R[3] = sc * wu[1] + reg;
            c->r[0] = 0.0; c->r[1] = 0.0;
            d_ocp_qp_set_R(k, c->R, &c->qp);
            if (k > 0 || NX0 > 0) d_ocp_qp_set_S(k, c->S, &c->qp); /* S = 0: r takes no S x0 either */
            d_ocp_qp_set_r(k, c->r, &c->qp);
            /* dynamics: x+ = A x + B u + (f - A xbar - B ubar) */
            double xn[NX];
            c->arg_cs[0] = xk;
            c->arg_cs[1] = c->ubar + k * NU;
            c->res_cs[0] = xn; c->res_cs[1] = c->A; c->res_cs[2] = c->B;
            wmpc_disc(c->arg_cs, c->res_cs, c->iw_cs, c->w_cs, 0);
            for (int i = 0; i < NX; i++) {
                double v = xn[i];
                for (int j = 0; j < NX; j++) v -= c->A[j * NX + i] * xk[j];
                for (int j = 0; j < NU; j++) v -= c->B[j * NX + i] * c->ubar[k * NU + j];
                c->b[i] = v;
            }
            /* x0 eliminated (stage 0 has no state): x1 = B u0 + (f - B ubar0) with xbar_0 = x0, so b above
             * already holds A x0 */
            if (k > 0 || NX0 > 0) d_ocp_qp_set_A(k, c->A, &c->qp);
            else for (int i = 0; i < NX; i++) for (int j = 0; j < NX; j++) c->b[i] += c->A[j * NX + i] * xk[j];
            d_ocp_qp_set_B(k, c->B, &c->qp);
            d_ocp_qp_set_b(k, c->b, &c->qp);
        }
    }
    if (NX0 > 0) {
        d_ocp_qp_set_lbx(0, (double *)x0, &c->qp);
        d_ocp_qp_set_ubx(0, (double *)x0, &c->qp);
    }
}

/* one SQP iteration; returns 0 on a usable solution */
static int sqp_iteration(wmpc_ctx *c, const double x0[NX], wmpc_info *info) {
    memcpy(c->xbar, x0, NX * sizeof(double));
    build_qp(c, x0);
    {
        /* warm start 2 reuses the last solution's multipliers and slacks: only those of a converged QP (a
         * failed one leaves garbage there, and the QPs after it failed too; after a reset there are none) */
        int warm = WMPC_QP_WARM_START > 1 && !c->dual_ok ? 1 : WMPC_QP_WARM_START;
        d_ocp_qp_ipm_arg_set_warm_start(&warm, &c->arg);
    }
    double t = now_ms();
    if (c->cond) {
        d_part_cond_qp_cond(&c->qp, &c->qp2, &c->cond_arg, &c->cond_ws);
        d_ocp_qp_ipm_solve(&c->qp2, &c->sol2, &c->arg, &c->ws);
        d_part_cond_qp_expand_sol(&c->qp, &c->sol2, &c->sol, &c->cond_arg, &c->cond_ws);
    } else {
        d_ocp_qp_ipm_solve(&c->qp, &c->sol, &c->arg, &c->ws);
    }
    info->qp_ms += now_ms() - t;
    int st = 0, it = 0;
    d_ocp_qp_ipm_get_status(&c->ws, &st);
    d_ocp_qp_ipm_get_iter(&c->ws, &it);
    info->qp_status = st;
    info->qp_iter += it;
    c->dual_ok = st == 0;
    if (st != 0 && st != 1) { /* 0 converged, 1 iteration limit */
        /* a failed solve leaves HPIPM's memory such that the QPs after it fail at their first iteration, with any
         * warm start and on any plan (measured: status 3, NaN, every step after a re-initialised plan); re-created
         * in its memory as after wmpc_reset (no allocation) */
        hpipm_setup(c);
        return WMPC_QP_FAILED;
    }
    double xs[(N + 1) * NX], us[N * NU], mus[N + 1];
    memcpy(xs, x0, NX * sizeof(double)); /* stage 0's state: x0 (not in the QP when eliminated) */
    for (int k = 0; k <= N; k++) {
        if (k > 0 || NX0 > 0) d_ocp_qp_sol_get_x(k, &c->sol, xs + k * NX);
        if (k < N) d_ocp_qp_sol_get_u(k, &c->sol, us + k * NU);
        mus[k] = 0.0;
        if (k >= 1) d_ocp_qp_sol_get_lam_ug(k, &c->sol, mus + k);
    }
    if (!all_finite(xs, (N + 1) * NX) || !all_finite(us, N * NU) || !all_finite(mus, N + 1)) {
        c->dual_ok = 0;
        hpipm_setup(c);
        return WMPC_NAN_SOLUTION;
    }
    /* a MAX_ITER iterate is where the next step linearises (the RTI keeps converging), but it never drives
     * the car: wmpc_step commands from the last converged plan then */
    memcpy(c->xbar, xs, sizeof(xs));
    memcpy(c->ubar, us, sizeof(us));
    memcpy(c->mu, mus, sizeof(mus));
    return st == 1 ? WMPC_MAX_ITER : WMPC_OK;
}

/* an injected failure (wmpc_inject_qp_failures): what sqp_iteration leaves behind when HPIPM fails - x0 in
 * the linearisation point, the plan untouched - without building or solving the QP */
static int injected_failure(wmpc_ctx *c, const double x0[NX], wmpc_info *info) {
    memcpy(c->xbar, x0, NX * sizeof(double));
    info->qp_status = WMPC_QP_STATUS_INJECTED;
    return WMPC_QP_FAILED;
}

/* ---------------------------------------------------------------- commands */

static void keep_command_plan(wmpc_ctx *c) {
    memcpy(c->cp_x, c->xbar, sizeof(c->cp_x));
    memcpy(c->cp_u, c->ubar, sizeof(c->cp_u));
    c->cp_s[0] = 0.0;
    for (int k = 1; k <= N; k++) {
        double dx = c->cp_x[k * NX] - c->cp_x[(k - 1) * NX], dy = c->cp_x[k * NX + 1] - c->cp_x[(k - 1) * NX + 1];
        c->cp_s[k] = c->cp_s[k - 1] + sqrt(dx * dx + dy * dy);
    }
    c->have_cp = 1;
    c->cp_age = 0;
    c->cp_dist = 0.0;
    /* where the plan ends on the reference is found only when a blind safe stop outlasts the plan
     * (plan_end_on_reference): here just the car's segment to search from, off the hot path */
    c->cp_ref_seg = -2;
    c->cp_from_idx = c->last_idx;
}

/* the reference segment nearest the command plan's last node, searched forward from the segment the car was
 * on when the plan was made, over 1.5 plan lengths and 20 m (-1: no reference or no segment known) */
static void plan_end_on_reference(wmpc_ctx *c) {
    c->cp_ref_seg = -1;
    if (c->n_ref < 2 || c->cp_from_idx < 0) return;
    double px = c->cp_x[N * NX], py = c->cp_x[N * NX + 1], best = INFINITY, t, tb = 0.0, run = 0.0;
    double reach = 1.5 * c->cp_s[N] + 20.0;
    long ns = n_segments(c), i = wrap_seg(c, c->cp_from_idx);
    for (long j = 0; j < ns && run <= reach; j++, i = wrap_seg(c, i + 1)) {
        double d2 = seg_dist2(c, i, px, py, &t);
        if (d2 < best) { best = d2; c->cp_ref_seg = i; tb = t; }
        run += (i + 1 < c->n_ref ? c->rs[i + 1] : c->ref_length) - c->rs[i];
        if (!c->closed && i + 1 >= ns) break;
    }
    c->cp_ref_t = tb;
}

/* curvature [1/m] of the stored reference at distance ds [m] past segment i, position t (closed paths wrap;
 * an open path keeps its last segment's) */
static double ref_curvature_ahead(const wmpc_ctx *c, long i, double t, double ds) {
    double x0, y0, p0, v0, s0, x1, y1, p1, v1, s1;
    long ns = n_segments(c);
    ref_point(c, i, &x0, &y0, &p0, &v0, &s0);
    ref_point(c, i + 1, &x1, &y1, &p1, &v1, &s1);
    double left = (1.0 - t) * (s1 - s0);
    for (long guard = 0; ds > left && guard < ns; guard++) {
        ds -= left;
        if (!c->closed && i + 1 >= ns) break;
        i = wrap_seg(c, i + 1);
        ref_point(c, i, &x0, &y0, &p0, &v0, &s0);
        ref_point(c, i + 1, &x1, &y1, &p1, &v1, &s1);
        left = s1 - s0;
    }
    /* heading change over the segment and its successor, per metre */
    long j = c->closed ? wrap_seg(c, i + 1) : (i + 1 < ns ? i + 1 : i);
    double xa, ya, pa, va, sa, xb, yb, pb, vb, sb;
    ref_point(c, j, &xa, &ya, &pa, &va, &sa);
    ref_point(c, j + 1, &xb, &yb, &pb, &vb, &sb);
    double h0 = atan2(y1 - y0, x1 - x0), h1 = atan2(yb - ya, xb - xa), dh = atan2(sin(h1 - h0), cos(h1 - h0));
    double len = 0.5 * (hypot(x1 - x0, y1 - y0) + hypot(xb - xa, yb - ya));
    return j == i || len <= 0 ? 0.0 : dh / len;
}

/* component i of the command plan's state (is_u = 0) or input (is_u = 1) at fractional node pos */
static double plan_at(const wmpc_ctx *c, int is_u, int i, double pos) {
    int last = is_u ? N - 1 : N, n = is_u ? NU : NX;
    const double *v = is_u ? c->cp_u : c->cp_x;
    if (pos <= 0.0) return v[i];
    if (pos >= (double)last) return v[last * n + i];
    int k = (int)floor(pos);
    double f = pos - (double)k;
    return v[k * n + i] + f * (v[(k + 1) * n + i] - v[k * n + i]);
}

/* the command of the last converged plan, cp_age controller periods after it was made */
static void command_from_plan(const wmpc_ctx *c, double a0, double cmd[2]) {
    double pos = (double)c->cp_age * WMPC_SIM_DT / WMPC_TS;
    if (c->opt.command == WMPC_COMMAND_NODE1) {
        /* the plan's acceleration one node ahead, as the authors' plant takes it */
        double a = plan_at(c, 0, 7, pos + 1.0);
        cmd[0] = clampd(a, WMPC_A_MIN, WMPC_A_MAX); /* the actuator range, also where the plan has no hard bound */
    } else {
        cmd[0] = clampd(a0 + WMPC_SIM_DT * plan_at(c, 1, 0, pos), WMPC_A_MIN, WMPC_A_MAX);
    }
    cmd[1] = clampd(plan_at(c, 1, 1, pos), -WMPC_DELTA_DOT_MAX, WMPC_DELTA_DOT_MAX);
}

/* the safe stop: braking at the jerk limit to WMPC_A_SAFE_STOP; steering for the reference where the pose is
 * known, else along the last converged plan's path by the distance dead-reckoned since it was made (at the
 * car's lower speed), then along the stored reference's curvature by distance (held where the plan's end is
 * not found on the reference) */
static void safe_stop_command(wmpc_ctx *c, const double *x0, int window_ok, double a0, double cmd[2]) {
    double a = fmax(a0 + WMPC_JERK_MIN * WMPC_SIM_DT, WMPC_A_SAFE_STOP);
    cmd[0] = fmin(a, fmax(a0, WMPC_A_SAFE_STOP));
    cmd[1] = 0.0;
    if (window_ok) {
        /* the pose is known: steer for the reference itself (pure pursuit on this step's window, look-ahead
         * 1 s of the car's speed within 4..25 m) - the last plan covers only its 3 s, not the stop */
        double ld = fmin(fmax(x0[3] * 1.0, 4.0), 25.0), tx = c->yref[N * NY], ty = c->yref[N * NY + 1];
        for (int k = 0; k <= N; k++) {
            double dx = c->yref[k * NY] - x0[0], dy = c->yref[k * NY + 1] - x0[1];
            if (dx * dx + dy * dy >= ld * ld) { tx = c->yref[k * NY]; ty = c->yref[k * NY + 1]; break; }
        }
        double dx = tx - x0[0], dy = ty - x0[1], dist = fmax(sqrt(dx * dx + dy * dy), 1.0);
        double alpha = atan2(dy, dx) - x0[2];
        alpha = atan2(sin(alpha), cos(alpha));
        double target = clampd(atan(2.0 * WMPC_WHEELBASE * sin(alpha) / dist), -WMPC_DELTA_MAX, WMPC_DELTA_MAX);
        cmd[1] = clampd((target - x0[6]) / fmax(WMPC_SAFE_STOP_STEER_TAU, WMPC_SIM_DT), -WMPC_DELTA_DOT_MAX,
                        WMPC_DELTA_DOT_MAX);
        return;
    }
    if (!c->have_cp) return;
    double d = c->cp_dist + fmax(c->v_last, 0.0) * WMPC_SIM_DT; /* where the car will be after this period */
    if (d >= c->cp_s[N]) {
        /* past the plan: the reference's curvature that far along the path from the plan's end (the steering
         * for it at the car's speed, the plan's last understeer share scaled by speed squared); the steering
         * is held where the plan's end was not found on the reference */
        if (c->cp_ref_seg == -2) plan_end_on_reference(c);
        if (c->cp_ref_seg < 0) return;
        double kappa = ref_curvature_ahead(c, c->cp_ref_seg, c->cp_ref_t, d - c->cp_s[N]);
        double vp = fmax(c->cp_x[N * NX + 3], 1.0), kp = c->cp_x[N * NX + 5] / vp;
        double ratio = fmin(fmax(c->v_last, 0.0) / vp, 1.0);
        double target = atan(WMPC_WHEELBASE * kappa) + (c->cp_x[N * NX + 6] - atan(WMPC_WHEELBASE * kp)) * ratio * ratio;
        target = clampd(target, -WMPC_DELTA_MAX, WMPC_DELTA_MAX);
        cmd[1] = clampd((target - c->delta_last) / WMPC_SIM_DT, -WMPC_DELTA_DOT_MAX, WMPC_DELTA_DOT_MAX);
        return;
    }
    int k = 0;
    while (k < N - 1 && c->cp_s[k + 1] <= d) k++;
    double seg = c->cp_s[k + 1] - c->cp_s[k];
    double pos = k + (seg > 0 ? (d - c->cp_s[k]) / seg : 0.0);
    /* the steering angle for the plan's path curvature at the car's lower speed: the plan's angle there less
     * the understeer share, which goes with speed squared (steady state: delta = L kappa + K v^2 kappa) */
    double vp = fmax(plan_at(c, 0, 3, pos), 1.0), kappa = plan_at(c, 0, 5, pos) / vp;
    double dk = atan(WMPC_WHEELBASE * kappa), ratio = fmin(fmax(c->v_last, 0.0) / vp, 1.0);
    double target = dk + (plan_at(c, 0, 6, pos) - dk) * ratio * ratio;
    cmd[1] = clampd((target - c->delta_last) / WMPC_SIM_DT, -WMPC_DELTA_DOT_MAX, WMPC_DELTA_DOT_MAX);
}

int wmpc_step(wmpc_ctx *c, const double x0[WMPC_NX], double cmd[2], wmpc_info *info_out) {
    wmpc_info info;
    double t_start = now_ms();
    memset(&info, 0, sizeof(info));
    int status = WMPC_OK;
    if (!c) return WMPC_BAD_ARGUMENT;
    int window_ok = 0; /* this step's window from this step's (finite) pose */
    if (!x0 || !all_finite(x0, NX)) {
        status = WMPC_NAN_STATE;
    } else if (!c->use_ext_window && wmpc_reference_window(c, x0, c->yref, &info) != WMPC_OK) {
        status = WMPC_NO_REFERENCE;
    } else {
        window_ok = !c->use_ext_window;
    }
    if (c->stop_requested) status = WMPC_SAFE_STOP; /* the window above still reports where the car is */
    const int inject = c->inject_fail > 0; /* this period's QP is taken as failed (test hook) */
    if (inject) c->inject_fail--;
    int shifted = 0, solved = 0; /* solved: a converged QP gave this step's plan */
    if (status == WMPC_OK) {
        int iters = 1;
        if (!c->have_plan) {
            cold_plan(c, x0);
            iters = c->cold_iters;
        } else if (c->opt.shift) {
            shift_plan(c, WMPC_SIM_DT / WMPC_TS);
            shifted = 1;
        }
        for (int i = 0; i < iters; i++) {
            status = inject ? injected_failure(c, x0, &info) : sqp_iteration(c, x0, &info);
            if (status > WMPC_MAX_ITER) break;
            c->have_plan = 1;
            /* the cold start's iterations go no further than a QP that did not converge: from its iterate they
             * diverge (measured: a first solve from a car at rest against the oval's 24 m/s reference, 6 of the
             * 17 shipped sets, the plan's speeds to +-1e3..1e6 m/s and the QP failing within 10 iterations) */
            if (status == WMPC_MAX_ITER) break;
        }
        solved = status == WMPC_OK;
        /* re-initialise the linearisation point from the next step's measurement where this step's is not one
         * to iterate from: a cold start that did not converge (no plan has since the reset: a MAX_ITER iterate
         * of a first solve from a far-off state is no seed - measured: speeds of 600 m/s in the plan after the
         * SSP loop's zero first inputs), or WMPC_REINIT_AFTER failed QPs in a row. A step whose QP converges
         * changes nothing here; the command still comes from the fallback, and the safe stop still latches after
         * WMPC_MAX_FALLBACK steps without a converged plan */
        c->failed_qps = status > WMPC_MAX_ITER ? c->failed_qps + 1 : 0;
        if (!solved && (!c->have_cp || c->failed_qps >= WMPC_REINIT_AFTER)) {
            c->have_plan = 0;
            c->failed_qps = 0;
        }
    }
    /* no iterate this step: the linearisation point moves on with time */
    if (status > WMPC_MAX_ITER && c->have_plan && !shifted) shift_plan(c, WMPC_SIM_DT / WMPC_TS);
    c->use_ext_window = 0;
    int finite = x0 && all_finite(x0, NX);
    double a0 = finite ? x0[7] : c->a_prev;
    if (finite) { c->v_last = x0[3]; c->delta_last = x0[6]; }
    if (solved) {
        keep_command_plan(c);
        c->fallback_steps = 0;
        command_from_plan(c, a0, cmd);
    } else {
        /* fallback: the last converged plan, where it has got to in time, for a while; then the safe stop */
        c->fallback_steps++;
        c->cp_age++;
        c->cp_dist += fmax(c->v_last, 0.0) * WMPC_SIM_DT;
        if (!c->have_cp || c->fallback_steps > WMPC_MAX_FALLBACK || c->stop_requested) {
            /* a run of failures ends in the safe stop: latched (to standstill, until wmpc_reset) as a requested
             * one with the pose known - a plan that converges again mid-stop does not take over (measured: after
             * 200 failed periods mid-corner on the oval the paper loop's NMPC, resuming at 13.5 m/s against a
             * reference of 20.7 m/s, left the path by 3.4 m) */
            if (c->fallback_steps > WMPC_MAX_FALLBACK && !c->stop_requested) {
                c->stop_requested = 1;
                c->stop_blind = 0;
            }
            if (c->stop_requested) status = WMPC_SAFE_STOP;
            safe_stop_command(c, x0, window_ok && !(c->stop_requested && c->stop_blind), a0, cmd);
            goto done;
        }
        command_from_plan(c, a0, cmd);
    }
done:
    if (!finite) { /* no measurement: dead-reckon what the safe stop steers and slows by (the command less the
                    * model's drag and rolling resistance, as wmpc_fmi.vehicle.params.Chassis.resistance_decel) */
        double v = c->v_last;
        c->delta_last += cmd[1] * WMPC_SIM_DT;
        c->v_last = fmax(v + (cmd[0] - WMPC_DRAG_PER_MASS * v * v - WMPC_ROLL_DECEL * tanh(v / 0.5)) * WMPC_SIM_DT, 0.0);
    }
    c->a_prev = cmd[0];
    info.status = status;
    info.fallback_steps = c->fallback_steps;
    info.solve_ms = now_ms() - t_start;
    if (info_out) *info_out = info;
    return status;
}

void wmpc_request_safe_stop(wmpc_ctx *c, int pose_known) {
    if (!c) return;
    c->stop_requested = 1;
    c->stop_blind = !pose_known;
}

int wmpc_inject_qp_failures(wmpc_ctx *c, int n) {
    if (!c || n < 0) return WMPC_BAD_ARGUMENT;
    c->inject_fail = n;
    return WMPC_OK;
}

/* ---------------------------------------------------------------- snapshot and restore */

/* The context is one struct plus HPIPM's memory blocks, whose structs hold pointers into those blocks: a byte
 * copy restored into the same context (same blocks, same reference arrays) is exact. */
#define WMPC_SNAP_MAGIC 0x574d5043534e4150ULL /* "WMPCSNAP" */
typedef struct {
    unsigned long long magic;
    const void *ctx;
    unsigned long ref_gen;
    size_t size;
} snap_header;

enum { SNAP_QP, SNAP_SOL, SNAP_WS, SNAP_QP2, SNAP_SOL2, SNAP_COND_WS, SNAP_WIN, SNAP_WYAW, SNAP_DIM, SNAP_DIM2,
       SNAP_NBLOCKS };

/* HPIPM's blocks at their allocated sizes (the QP's shape may differ between snapshot and restore: the
 * dimension blocks are in the snapshot too) */
static void snap_blocks(const wmpc_ctx *c, void *blk[SNAP_NBLOCKS], size_t len[SNAP_NBLOCKS]) {
    memset(len, 0, SNAP_NBLOCKS * sizeof(size_t));
    blk[SNAP_QP] = c->mem_qp; len[SNAP_QP] = c->sz_qp;
    blk[SNAP_SOL] = c->mem_sol; len[SNAP_SOL] = c->sz_sol;
    blk[SNAP_WS] = c->mem_ws; len[SNAP_WS] = c->sz_ws;
    blk[SNAP_DIM] = c->mem_dim; len[SNAP_DIM] = c->sz_dim;
    blk[SNAP_QP2] = c->mem_qp2; blk[SNAP_SOL2] = c->mem_sol2; blk[SNAP_COND_WS] = c->mem_cond_ws;
    blk[SNAP_DIM2] = c->mem_dim2;
    if (c->cond) {
        len[SNAP_QP2] = c->sz_qp2;
        len[SNAP_SOL2] = c->sz_sol2;
        len[SNAP_COND_WS] = c->sz_cond_ws;
        len[SNAP_DIM2] = c->sz_dim2;
    }
    blk[SNAP_WIN] = c->win; len[SNAP_WIN] = c->win ? (size_t)c->win_cap * sizeof(long) : 0;
    blk[SNAP_WYAW] = c->wyaw; len[SNAP_WYAW] = c->wyaw ? (size_t)c->win_cap * sizeof(double) : 0;
}

size_t wmpc_snapshot_size(const wmpc_ctx *c) {
    if (!c) return 0;
    void *blk[SNAP_NBLOCKS];
    size_t len[SNAP_NBLOCKS], n = sizeof(snap_header) + sizeof(wmpc_ctx);
    snap_blocks(c, blk, len);
    for (int i = 0; i < SNAP_NBLOCKS; i++) n += len[i];
    return n;
}

int wmpc_snapshot(const wmpc_ctx *c, void *buf, size_t size) {
    size_t need = wmpc_snapshot_size(c);
    if (!c || !buf || size < need) return WMPC_BAD_ARGUMENT;
    void *blk[SNAP_NBLOCKS];
    size_t len[SNAP_NBLOCKS];
    snap_blocks(c, blk, len);
    snap_header h = {WMPC_SNAP_MAGIC, (const void *)c, c->ref_gen, need};
    char *p = (char *)buf;
    memcpy(p, &h, sizeof h); p += sizeof h;
    memcpy(p, c, sizeof(wmpc_ctx)); p += sizeof(wmpc_ctx);
    for (int i = 0; i < SNAP_NBLOCKS; i++)
        if (len[i]) { memcpy(p, blk[i], len[i]); p += len[i]; }
    return WMPC_OK;
}

int wmpc_restore(wmpc_ctx *c, const void *buf, size_t size) {
    if (!c || !buf || size < sizeof(snap_header)) return WMPC_BAD_ARGUMENT;
    snap_header h;
    memcpy(&h, buf, sizeof h);
    if (h.magic != WMPC_SNAP_MAGIC || h.ctx != (const void *)c || h.ref_gen != c->ref_gen || h.size != size
        || size != wmpc_snapshot_size(c))
        return WMPC_BAD_ARGUMENT;
    void *blk[SNAP_NBLOCKS];
    size_t len[SNAP_NBLOCKS];
    snap_blocks(c, blk, len);
    const char *p = (const char *)buf + sizeof h;
    memcpy(c, p, sizeof(wmpc_ctx)); p += sizeof(wmpc_ctx); /* same context: every pointer in it is unchanged */
    for (int i = 0; i < SNAP_NBLOCKS; i++)
        if (len[i]) { memcpy(blk[i], p, len[i]); p += len[i]; }
    return WMPC_OK;
}

void wmpc_get_plan(const wmpc_ctx *c, double *x, double *u) {
    if (x) memcpy(x, c->xbar, sizeof(c->xbar));
    if (u) memcpy(u, c->ubar, sizeof(c->ubar));
}
