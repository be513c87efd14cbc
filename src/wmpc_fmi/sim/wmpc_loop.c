/*
 * wmpc_loop.c - the closed loop in C (see wmpc_loop.h).
 *
 * Hand-written: it is the project's own loop (wmpc_fmi.sim.lap.ClosedLoop.run) moved below the ctypes
 * boundary, where per-step Python work cost as much as the NMPC step; no library offers it. Every
 * operation mirrors the Python loop in the same order, so both give the same numbers (tested to 1e-12).
 */
#include "wmpc_loop.h"
#include "wmpc_model.h"

#include <math.h>
#include <string.h>

#define GG_WORK 1024

void wmpc_loop_reset(wmpc_loop_state *st, const double x8[WMPC_NX]) {
    memcpy(st->x, x8, 7 * sizeof(double));
    st->a = x8[7];
    memcpy(st->xc, x8, WMPC_NX * sizeof(double));
    st->n_samples = 0;
    for (int i = 0; i < WMPC_DELAY_CAP; i++) {
        st->act_buf[2 * i] = x8[7];
        st->act_buf[2 * i + 1] = 0.0;
    }
    st->act_head = 0;
    st->act_y[0] = x8[7];
    st->act_y[1] = 0.0;
    wmpc_delay_reset(&st->comp, x8[7]);
}

/* push cmd; out = what the plant gets now (the same operations as wmpc_fmi.sim.perturb.Actuator.apply) */
static void actuate(const wmpc_loop_options *opt, wmpc_loop_state *st, const double cmd[2], double out[2]) {
    st->act_buf[2 * st->act_head] = cmd[0];
    st->act_buf[2 * st->act_head + 1] = cmd[1];
    st->act_head = (st->act_head + 1) % WMPC_DELAY_CAP;
    for (int j = 0; j < 2; j++) {
        int n = opt->act_steps[j];
        double f = opt->act_frac[j], u;
        if (n == 0 && f == 0.0) {
            u = cmd[j];
        } else {
            u = st->act_buf[2 * ((st->act_head - 1 - n + 2 * WMPC_DELAY_CAP) % WMPC_DELAY_CAP) + j];
            if (f > 0.0) u = (1.0 - f) * u + f * st->act_buf[2 * ((st->act_head - 2 - n + 2 * WMPC_DELAY_CAP) % WMPC_DELAY_CAP) + j];
        }
        if (opt->act_alpha[j] > 0.0) {
            st->act_y[j] = st->act_y[j] + opt->act_alpha[j] * (u - st->act_y[j]);
            u = st->act_y[j];
        }
        out[j] = u;
    }
}

/* add a sample; the estimate is each component's mean over its last min(w, n) samples, oldest first */
static void estimate(const wmpc_loop_options *opt, wmpc_loop_state *st, const double sample[WMPC_NX]) {
    memcpy(st->buf + (st->n_samples % WMPC_EST_CAP) * WMPC_NX, sample, WMPC_NX * sizeof(double));
    st->n_samples++;
    for (int j = 0; j < WMPC_NX; j++) {
        long k = opt->windows[j] < st->n_samples ? opt->windows[j] : st->n_samples;
        double s = 0.0;
        for (long i = st->n_samples - k; i < st->n_samples; i++) s += st->buf[(i % WMPC_EST_CAP) * WMPC_NX + j];
        st->xc[j] = s / (double)k;
    }
}

static double gg_ratio_after(const wmpc_loop_state *st) {
    double x8[WMPC_NX], h = 0.0, jh[WMPC_NX], jphi[2 * WMPC_NX], w[GG_WORK];
    casadi_int iw[64];
    const casadi_real *arg[8] = {x8};
    casadi_real *res[8] = {&h, jh, jphi};
    memcpy(x8, st->x, 7 * sizeof(double));
    x8[7] = st->a;
    if (wmpc_gg(arg, res, iw, w, 0)) return NAN;
    return h;
}

int wmpc_loop_run(wmpc_ctx *ctx, const wmpc_plant *plant, const wmpc_loop_options *opt, wmpc_loop_state *st,
                  int n, const double *NOISE, double *X, double *XS, double *U, double *UA, double *DER, double *REC,
                  int *STATUS, int *stopped, int *ref_end) {
    if (opt->comp_steps < 0 || opt->comp_steps > WMPC_DELAY_CAP - 3 || (opt->comp_steps > 0 && !opt->P_model)) return -1;
    if (opt->use_actuator && (opt->act_steps[0] < 0 || opt->act_steps[1] < 0 || opt->act_steps[0] > WMPC_DELAY_CAP - 3
                              || opt->act_steps[1] > WMPC_DELAY_CAP - 3)) return -1;
    {
        casadi_int sz_arg, sz_res, sz_iw, sz_w;
        wmpc_gg_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
        if (sz_w > GG_WORK || sz_iw > 64 || sz_arg > 8 || sz_res > 8) return -1;
    }
    *stopped = 0;
    *ref_end = 0;
    double x8[WMPC_NX], xm[WMPC_NX], xp[WMPC_NX], cmd[2], applied[2], xn[7], derived[6];
    wmpc_info info;
    int k;
    for (k = 0; k < n; k++) {
        memcpy(x8, st->x, 7 * sizeof(double));
        x8[7] = st->a;
        const double *xs = opt->use_estimator ? st->xc : x8;
        if (!opt->use_estimator && NOISE) {
            for (int j = 0; j < WMPC_NX; j++) xm[j] = x8[j] + NOISE[(long)k * WMPC_NX + j];
            xs = xm;
        }
        if (opt->comp_steps > 0) {
            wmpc_plant model = {plant->step, opt->P_model, plant->iw, plant->w};
            if (wmpc_delay_predict(&st->comp, opt->comp_steps, &model, xs, xp)) return -1;
            xs = xp;
        }
        memcpy(XS + (long)k * WMPC_NX, xs, WMPC_NX * sizeof(double));
        int status = wmpc_step(ctx, xs, cmd, &info);
        memcpy(X + (long)k * 7, st->x, 7 * sizeof(double));
        U[2L * k] = cmd[0];
        U[2L * k + 1] = cmd[1];
        if (opt->comp_steps > 0) wmpc_delay_push(&st->comp, cmd);
        if (opt->use_actuator) {
            actuate(opt, st, cmd, applied);
        } else {
            applied[0] = cmd[0];
            applied[1] = cmd[1];
        }
        UA[2L * k] = applied[0];
        UA[2L * k + 1] = applied[1];
        st->a = applied[0];
        {
            const double *arg[3] = {st->x, applied, plant->P};
            double *res[2] = {xn, derived};
            if (plant->step(arg, res, plant->iw, plant->w, 0)) return -1;
        }
        memcpy(st->x, xn, 7 * sizeof(double));
        memcpy(DER + 6L * k, derived, 6 * sizeof(double));
        if (opt->use_estimator) {
            double sample[WMPC_NX];
            memcpy(sample, st->x, 7 * sizeof(double));
            sample[7] = st->a;
            if (NOISE)
                for (int j = 0; j < WMPC_NX; j++) sample[j] = sample[j] + NOISE[(long)k * WMPC_NX + j];
            estimate(opt, st, sample);
        }
        double lat = info.lat_dev, vel = info.vel_dev;
        if (opt->metric_nearest && info.near_index >= 0 && info.near_index < opt->n_ref) {
            long i = info.near_index;
            double dx = st->x[0] - opt->ref_x[i], dy = st->x[1] - opt->ref_y[i];
            lat = sin(-st->x[2]) * dx + cos(-st->x[2]) * dy;
            vel = fabs(st->x[3] - opt->ref_v[i]);
        }
        double *r = REC + 6L * k;
        r[0] = info.s; r[1] = lat; r[2] = vel; r[3] = info.v_ref; r[4] = info.solve_ms; r[5] = info.qp_iter;
        STATUS[k] = status;
        if (opt->max_lat_dev > 0 && fabs(lat) > opt->max_lat_dev) {
            *stopped = 1;
        } else if (opt->max_gg_ratio > 0 && gg_ratio_after(st) > opt->max_gg_ratio) {
            *stopped = 1;
        }
        if (*stopped || info.ref_end) {
            *ref_end = info.ref_end;
            return k + 1;
        }
    }
    return k;
}
