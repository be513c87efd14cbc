/*
 * wmpc_controller.c - catalog selection and bookkeeping around the RTI driver (see wmpc_controller.h).
 *
 * The driver (wmpc_rti.c) is the same file the in-process Python controller runs; this layer only maps
 * a catalog index to wmpc_set_theta() and keeps the last step's info and timing statistics.
 */
#include "wmpc_controller.h"

#include <stdlib.h>
#include <string.h>

#include "wmpc_catalog.h"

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
};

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
    free(c);
}

void wmpc_controller_reset(wmpc_controller *c) {
    if (!c) return;
    wmpc_reset(c->rti);
    memset(&c->timing, 0, sizeof(c->timing));
}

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
    if (!c || !cmd) return WMPC_BAD_ARGUMENT;
    int status = wmpc_step(c->rti, x0, cmd, &c->info);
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
