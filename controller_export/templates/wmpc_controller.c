/*
 * wmpc_controller.c - catalog selection and bookkeeping around the RTI driver (see wmpc_controller.h).
 *
 * The driver (wmpc_rti.c) is the same file the in-process Python controller runs; this layer only maps
 * a catalog index to wmpc_set_theta(), keeps the last step's info and timing statistics, and compensates a
 * known actuator delay (wmpc_delay.c, the closed loop's own compensation) before each solve.
 */
#include "wmpc_controller.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "wmpc_catalog.h"
#include "wmpc_delay.h"
#include "wmpc_friction.h"
#include "wmpc_model.h"

#if WMPC_CATALOG_N_SETS < 1
#error "the catalog has no sets"
#endif
#if WMPC_CATALOG_DEFAULT_SET < 0 || WMPC_CATALOG_DEFAULT_SET >= WMPC_CATALOG_N_SETS
#error "the catalog's default set is not in the table"
#endif

struct wmpc_controller {
    wmpc_ctx *rti;
    int active;
    wmpc_info info;
    wmpc_timing timing;
    /* delay compensation: the sent commands, the delay in steps, the model's plant step */
    wmpc_delay_ring sent;
    int delay_steps;
    int fresh; /* no step since create/reset: the ring starts from the first measured acceleration */
    double model_P[WMPC_MODEL_NP];
    wmpc_plant model;
    /* online friction estimate: the previous measured state and the steering rate sent at it */
    wmpc_friction friction;
    int estimate_friction, have_prev;
    double prev_x[WMPC_NX], prev_steer;
};

static const double model_P_default[WMPC_MODEL_NP] = WMPC_MODEL_P;

/* whole steps of `seconds`, rounded half to even as Python's round() (ControllerAssumptions.delay_steps); -1 out of
 * range or NaN */
static int delay_steps_of(double seconds) {
    if (!(seconds >= 0.0 && seconds <= WMPC_DELAY_MAX_STEPS * WMPC_SIM_DT)) return -1;
    double q = seconds / WMPC_SIM_DT;
    int n = (int)q;
    double r = q - (double)n;
    if (r > 0.5 || (r == 0.5 && (n & 1))) n++;
    return n;
}

int wmpc_catalog_n_sets(void) { return WMPC_CATALOG_N_SETS; }

int wmpc_catalog_default_set(void) { return WMPC_CATALOG_DEFAULT_SET; }

const char *wmpc_catalog_hash(void) { return WMPC_CATALOG_HASH; }

uint32_t wmpc_catalog_hash32(void) { return (uint32_t)WMPC_CATALOG_HASH32; }

int wmpc_catalog_theta(int index, double theta[WMPC_NTHETA]) {
    if (index < 0 || index >= WMPC_CATALOG_N_SETS || !theta) return WMPC_BAD_ARGUMENT;
    memcpy(theta, wmpc_catalog_table[index], sizeof(wmpc_catalog_table[index]));
    return WMPC_OK;
}

/* the table was validated at export time; this re-checks it against the compiled-in bounds */
static int theta_in_bounds(const double *theta) {
    for (int i = 0; i < WMPC_NTHETA; i++)
        if (!(theta[i] >= wmpc_catalog_bounds[i][0] && theta[i] <= wmpc_catalog_bounds[i][1])) return 0;
    return 1;
}

wmpc_controller *wmpc_controller_create(void) {
    wmpc_controller *c = (wmpc_controller *)calloc(1, sizeof(wmpc_controller));
    if (!c) return NULL;
    c->rti = wmpc_create();
    if (!c->rti) {
        free(c);
        return NULL;
    }
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    if (wmpc_pred_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w) || sz_arg > 3 || sz_res > 2) {
        wmpc_controller_free(c);
        return NULL;
    }
    memcpy(c->model_P, model_P_default, sizeof(c->model_P));
    c->model.step = (wmpc_casadi_fn)wmpc_pred_step;
    c->model.P = c->model_P;
    c->model.iw = (long long *)calloc(sz_iw > 0 ? (size_t)sz_iw : 1, sizeof(long long));
    c->model.w = (double *)calloc(sz_w > 0 ? (size_t)sz_w : 1, sizeof(double));
    c->delay_steps = delay_steps_of(WMPC_MODEL_DELAY_S);
    c->fresh = 1;
    int fr = wmpc_friction_init(&c->friction, c->model_P, WMPC_MODEL_NP, WMPC_MODEL_I_MU_F, WMPC_MODEL_I_MU_R, 1.0, 10);
    if (!c->model.iw || !c->model.w || c->delay_steps < 0 || fr != 0) {
        wmpc_controller_free(c);
        return NULL;
    }
    c->active = -1;
    if (wmpc_controller_select(c, WMPC_CATALOG_DEFAULT_SET) != WMPC_OK) {
        wmpc_controller_free(c);
        return NULL;
    }
    c->info.status = WMPC_NO_REFERENCE;
    return c;
}

void wmpc_controller_free(wmpc_controller *c) {
    if (!c) return;
    wmpc_free(c->rti);
    free(c->model.iw);
    free(c->model.w);
    free(c);
}

void wmpc_controller_reset(wmpc_controller *c) {
    if (!c) return;
    wmpc_reset(c->rti);
    memset(&c->timing, 0, sizeof(c->timing));
    c->fresh = 1;
    c->have_prev = 0;
    wmpc_friction_reset(&c->friction);
}

int wmpc_controller_set_friction_estimate(wmpc_controller *c, int on) {
    if (!c) return WMPC_BAD_ARGUMENT;
    c->estimate_friction = on != 0;
    wmpc_friction_reset(&c->friction);
    return WMPC_OK;
}

double wmpc_controller_friction_estimate(const wmpc_controller *c) {
    return c && c->estimate_friction ? wmpc_friction_estimate(&c->friction) : -1.0;
}

long wmpc_controller_friction_cost(const wmpc_controller *c, double *cost) {
    if (!c) return -1;
    if (cost) memcpy(cost, c->friction.cost, sizeof(c->friction.cost));
    return c->friction.samples;
}

int wmpc_controller_set_model_delay(wmpc_controller *c, double seconds) {
    int steps = delay_steps_of(seconds);
    if (!c || steps < 0) return WMPC_BAD_ARGUMENT;
    c->delay_steps = steps;
    return WMPC_OK;
}

double wmpc_controller_model_delay(const wmpc_controller *c) { return c ? c->delay_steps * WMPC_SIM_DT : -1.0; }

double wmpc_model_mu_scale(void) { return WMPC_MODEL_MU_SCALE; }

int wmpc_controller_set_reference(wmpc_controller *c, int n, const double *s, const double *x,
                                  const double *y, const double *psi, const double *v, double length,
                                  int closed) {
    if (!c) return WMPC_BAD_ARGUMENT;
    return wmpc_set_reference(c->rti, n, s, x, y, psi, v, length, closed);
}

int wmpc_controller_set_window(wmpc_controller *c, const double *yref) {
    if (!c) return WMPC_BAD_ARGUMENT;
    return wmpc_set_window(c->rti, yref);
}

int wmpc_controller_select(wmpc_controller *c, int index) {
    if (!c || index < 0 || index >= WMPC_CATALOG_N_SETS) return WMPC_BAD_ARGUMENT;
    if (!theta_in_bounds(wmpc_catalog_table[index])) return WMPC_BAD_ARGUMENT;
    int rc = wmpc_set_theta(c->rti, wmpc_catalog_table[index]);
    if (rc == WMPC_OK) c->active = index;
    return rc;
}

int wmpc_controller_step(wmpc_controller *c, const double x0[WMPC_NX], double cmd[2]) {
    if (!c || !cmd || !x0) return WMPC_BAD_ARGUMENT;
    if (c->fresh) {
        wmpc_delay_reset(&c->sent, isfinite(x0[7]) ? x0[7] : 0.0);
        c->fresh = 0;
    }
    double xp[WMPC_NX];
    const double *xs = x0;
    if (c->delay_steps > 0) {
        /* a plant step error leaves xp to the NaN check of wmpc_step (fallback command) */
        if (wmpc_delay_predict(&c->sent, c->delay_steps, &c->model, x0, xp))
            for (int j = 0; j < WMPC_NX; j++) xp[j] = NAN;
        xs = xp;
    }
    if (c->estimate_friction && c->have_prev) /* a plant step error: the sample is left out */
        (void)wmpc_friction_update(&c->friction, &c->model, c->prev_x, x0, c->prev_steer);
    int status = wmpc_step(c->rti, xs, cmd, &c->info);
    wmpc_delay_push(&c->sent, cmd);
    memcpy(c->prev_x, x0, sizeof(c->prev_x));
    c->prev_steer = cmd[1];
    c->have_prev = 1;
    wmpc_timing *t = &c->timing;
    t->n_steps++;
    t->last_ms = c->info.solve_ms;
    t->last_qp_ms = c->info.qp_ms;
    t->total_ms += c->info.solve_ms;
    if (c->info.solve_ms > t->max_ms) t->max_ms = c->info.solve_ms;
    return status;
}

int wmpc_controller_active_set(const wmpc_controller *c) { return c ? c->active : -1; }

void wmpc_controller_get_info(const wmpc_controller *c, wmpc_info *info) {
    if (c && info) *info = c->info;
}

void wmpc_controller_get_timing(const wmpc_controller *c, wmpc_timing *timing) {
    if (c && timing) *timing = c->timing;
}

wmpc_ctx *wmpc_controller_rti(wmpc_controller *c) { return c ? c->rti : NULL; }
