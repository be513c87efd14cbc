/*
 * wmpc_friction.c - the online friction estimate (see wmpc_friction.h).
 *
 * Hand-written: a least-squares fit over a fixed grid of model frictions, run inside the control period
 * without allocation; the same operations in the same order as wmpc_fmi.mpc.assumptions.FrictionEstimator.
 */
#include "wmpc_friction.h"

#include <math.h>
#include <string.h>

const double wmpc_friction_grid[WMPC_FRICTION_N] = {0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65,
                                                     0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0};

int wmpc_friction_init(wmpc_friction *e, const double *P, int np, int i_mu_f, int i_mu_r, double min_ay,
                       long min_samples) {
    if (!e || !P || np < 1 || np > WMPC_FRICTION_NP || i_mu_f < 0 || i_mu_f >= np || i_mu_r < 0 || i_mu_r >= np)
        return -1;
    memset(e, 0, sizeof(*e));
    for (int i = 0; i < WMPC_FRICTION_N; i++) {
        memcpy(e->P[i], P, (size_t)np * sizeof(double));
        e->P[i][i_mu_f] = P[i_mu_f] * wmpc_friction_grid[i];
        e->P[i][i_mu_r] = P[i_mu_r] * wmpc_friction_grid[i];
    }
    e->min_ay = min_ay;
    e->min_samples = min_samples;
    return 0;
}

void wmpc_friction_reset(wmpc_friction *e) {
    memset(e->cost, 0, sizeof(e->cost));
    e->samples = 0;
}

int wmpc_friction_update(wmpc_friction *e, const wmpc_plant *plant, const double x0[8], const double x1[8],
                         double steer_rate) {
    for (int j = 0; j < 8; j++)
        if (!isfinite(x0[j]) || !isfinite(x1[j])) return 0;
    if (!isfinite(steer_rate) || fabs(x0[3] * x0[5]) < e->min_ay) return 0;
    const double u[2] = {x1[7], steer_rate};
    const double dm0 = x1[4] - x0[4], dm1 = x1[5] - x0[5];
    double xp[7], derived[6];
    for (int i = 0; i < WMPC_FRICTION_N; i++) {
        const double *arg[3] = {x0, u, e->P[i]};
        double *res[2] = {xp, derived};
        if (plant->step(arg, res, plant->iw, plant->w, 0)) return -1;
        const double d0 = (xp[4] - x0[4]) - dm0, d1 = (xp[5] - x0[5]) - dm1;
        e->cost[i] += d0 * d0 + (3.0 * d1) * (3.0 * d1);
    }
    e->samples++;
    return 1;
}

double wmpc_friction_estimate(const wmpc_friction *e) {
    if (e->samples < e->min_samples) return -1.0;
    int best = 0;
    for (int i = 1; i < WMPC_FRICTION_N; i++)
        if (e->cost[i] < e->cost[best]) best = i; /* the first of equal costs, as numpy's argmin */
    return wmpc_friction_grid[best];
}
