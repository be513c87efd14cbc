/*
 * wmpc_delay.c - delay compensation (see wmpc_delay.h).
 *
 * Hand-written: a ring of the controller's own commands and a loop of the generated plant step; no library
 * offers the compensation, and it must run without allocation inside the control period.
 */
#include "wmpc_delay.h"

#include <string.h>

void wmpc_delay_reset(wmpc_delay_ring *r, double a0) {
    for (int i = 0; i < WMPC_DELAY_CAP; i++) {
        r->buf[2 * i] = a0;
        r->buf[2 * i + 1] = 0.0;
    }
    r->head = 0;
}

void wmpc_delay_push(wmpc_delay_ring *r, const double cmd[2]) {
    r->buf[2 * r->head] = cmd[0];
    r->buf[2 * r->head + 1] = cmd[1];
    r->head = (r->head + 1) % WMPC_DELAY_CAP;
}

int wmpc_delay_predict(const wmpc_delay_ring *r, int steps, const wmpc_plant *plant, const double xs[8],
                       double out[8]) {
    if (steps < 1 || steps > WMPC_DELAY_MAX_STEPS || !plant || !plant->step) return -1;
    double x[7], xn[7], derived[6];
    memcpy(x, xs, 7 * sizeof(double));
    for (int i = 0; i < steps; i++) {
        const double *u = r->buf + 2 * ((r->head - steps + i + 2 * WMPC_DELAY_CAP) % WMPC_DELAY_CAP);
        const double *arg[3] = {x, u, plant->P};
        double *res[2] = {xn, derived};
        if (plant->step(arg, res, plant->iw, plant->w, 0)) return -1;
        memcpy(x, xn, 7 * sizeof(double));
    }
    memcpy(out, x, 7 * sizeof(double));
    out[7] = r->buf[2 * ((r->head - 1 + WMPC_DELAY_CAP) % WMPC_DELAY_CAP)];
    return 0;
}
