/*
 * plant_perturb.h - the plant that is not the model, inside a plant FMU: actuator delay and first-order lag in front
 * of the plant step and seeded measurement noise behind it (docs/fmu.md). Included by the FMI 2.0 plant
 * (vehicle_plant_fmu.c) and the FMI 3.0 CAN plant (plant3/src/App.c), so both do the same arithmetic.
 *
 * Hand-written: the delay and lag are the operations of wmpc_fmi.sim.perturb.Actuator and wmpc_loop.c actuate, in
 * the same order, so the FMU, the Python loop and the C loop give the same numbers. The noise is a function of
 * (seed, step, component) alone (no generator state: an FMU state restores it, any importer gets it); numpy's
 * generator, which the Python loops use, is not reproducible in C, so this stream is the FMU's own.
 *
 * Needs FMU_DT (fmu_config.h), <math.h> and <stdint.h>. Parameters pt[10], in fmus/variables.yaml order:
 * delay_accel, delay_steer, lag_accel, lag_steer, noise_pos, noise_yaw, noise_vel, noise_yaw_rate, noise_seed,
 * a_applied0.
 */
#ifndef PLANT_PERTURB_H
#define PLANT_PERTURB_H

/* the delay ring, in steps (wmpc_fmi.sim.perturb.DELAY_CAP, wmpc_loop.h WMPC_DELAY_CAP) */
#define PP_CAP 128

typedef struct {
    int steps[2];
    double frac[2], alpha[2];
    double buf[2 * PP_CAP];
    int head;
    double y[2];
} pp_actuators;

/* the constants of the delay and lag (perturb.Perturbation.actuator_constants) and the start: every buffered request
 * and the lag output at (a_applied0, 0); applied = that start */
static void pp_init(pp_actuators *a, const double *pt, double applied[2]) {
    int j, i;
    for (j = 0; j < 2; j++) {
        double q = pt[j] / FMU_DT, tau = pt[2 + j], f;
        int n = (int)floor(q + 1e-9);
        f = q - n;
        a->steps[j] = n;
        a->frac[j] = f < 1e-9 ? 0.0 : f;
        a->alpha[j] = tau > 0 ? -expm1(-FMU_DT / tau) : 0.0;
    }
    for (i = 0; i < PP_CAP; i++) {
        a->buf[2 * i] = pt[9];
        a->buf[2 * i + 1] = 0.0;
    }
    a->head = 0;
    a->y[0] = pt[9];
    a->y[1] = 0.0;
    applied[0] = pt[9];
    applied[1] = 0.0;
}

/* push the request cmd; out = what the plant gets in this step (perturb.Actuator.apply, operation by operation) */
static void pp_actuate(pp_actuators *a, const double cmd[2], double out[2]) {
    int j;
    a->buf[2 * a->head] = cmd[0];
    a->buf[2 * a->head + 1] = cmd[1];
    a->head = (a->head + 1) % PP_CAP;
    for (j = 0; j < 2; j++) {
        int n = a->steps[j];
        double f = a->frac[j], u;
        if (n == 0 && f == 0.0) {
            u = cmd[j];
        } else {
            u = a->buf[2 * ((a->head - 1 - n + 2 * PP_CAP) % PP_CAP) + j];
            if (f > 0.0) u = (1.0 - f) * u + f * a->buf[2 * ((a->head - 2 - n + 2 * PP_CAP) % PP_CAP) + j];
        }
        if (a->alpha[j] > 0.0) {
            a->y[j] = a->y[j] + a->alpha[j] * (u - a->y[j]);
            u = a->y[j];
        }
        out[j] = u;
    }
}

/* SplitMix64's output function (Steele, Lea, Flood 2014): a bijective 64-bit mixer */
static uint64_t pp_mix64(uint64_t z) {
    z += 0x9E3779B97F4A7C15ULL;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

/* a standard normal number of (seed, step n, state component j): Box-Muller on two uniforms from the counter */
static double pp_gauss(uint64_t seed, uint64_t n, int j) {
    uint64_t key = pp_mix64(seed), c = 2 * (8 * n + (uint64_t)j);
    double u1 = ((double)(pp_mix64(key + c) >> 11) + 1.0) * 0x1.0p-53; /* (0, 1] */
    double u2 = (double)(pp_mix64(key + c + 1) >> 11) * 0x1.0p-53;     /* [0, 1) */
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2);
}

/* the measured 7 states of step n (0: the initial state): state plus std * N(0, 1) where the std is > 0, none on
 * delta */
static void pp_measure(const double *pt, uint64_t n, const double x[7], double xm[7]) {
    const double sd[7] = {pt[4], pt[4], pt[5], pt[6], pt[6], pt[7], 0.0};
    uint64_t seed = (uint64_t)pt[8];
    int j;
    for (j = 0; j < 7; j++) {
        if (sd[j] > 0.0) {
            double e = pp_gauss(seed, n, j) * sd[j];
            xm[j] = x[j] + e;
        } else {
            xm[j] = x[j];
        }
    }
}

#endif
