/*
 * alloc_check.c - the control period allocates nothing (`make check`, `ctest`; glibc targets).
 *
 *   alloc_check [STEPS [DELAY_S]]      (default 300 steps; the package's delay compensation, 0.1 s where it has none)
 *
 * Linked with alloc_hooks.c, which counts every allocation of the process (driver, HPIPM, BLASFEO).
 * It creates a controller, gives it a circular reference, and runs STEPS steps with a set switch
 * every 20 steps and one rejected index, with the delay compensation (wmpc_delay.c) and the friction estimate
 * (wmpc_friction.c) on; it prints what set-up allocated (the controller's memory:
 * context, HPIPM workspaces, model work arrays, the reference copy) and fails if the steps or the
 * switches allocated or freed anything.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "alloc_hooks.h"
#include "wmpc_controller.h"

#define N_REF 629

int main(int argc, char **argv) {
    static double s[N_REF], x[N_REF], y[N_REF], psi[N_REF], v[N_REF];
    const double radius = 100.0, speed = 15.0, dt = 0.02;
    long n_steps = argc > 1 ? atol(argv[1]) : 300;
    if (n_steps < 1) {
        fprintf(stderr, "usage: alloc_check [STEPS > 0]\n");
        return 1;
    }
    for (int i = 0; i < N_REF; i++) {
        double th = (double)i / N_REF * 6.283185307179586;
        s[i] = radius * th;
        x[i] = radius * cos(th);
        y[i] = radius * sin(th);
        psi[i] = th + 1.5707963267948966;
        v[i] = speed;
    }
    wmpc_alloc_stats t0 = wmpc_alloc_snapshot();
    wmpc_controller *c = wmpc_controller_create();
    if (!c) return 2;
    double delay = argc > 2 ? atof(argv[2]) : wmpc_controller_model_delay(c);
    if (argc <= 2 && delay == 0.0) delay = 0.1;
    if (wmpc_controller_set_model_delay(c, delay) != WMPC_OK) {
        fprintf(stderr, "alloc_check: delay %g s not valid\n", delay);
        return 1;
    }
    wmpc_controller_set_friction_estimate(c, 1); /* the online friction estimate too (wmpc_friction.c) */
    wmpc_alloc_stats t1 = wmpc_alloc_snapshot();
    if (wmpc_controller_set_reference(c, N_REF, s, x, y, psi, v, 6.283185307179586 * radius, 1) != WMPC_OK) return 1;
    wmpc_alloc_stats t2 = wmpc_alloc_snapshot();
    int worst = 0;
    for (long k = 0; k < n_steps; k++) {
        double th = speed * dt * (double)k / radius, cmd[2];
        double x0[WMPC_NX] = {radius * cos(th), radius * sin(th), th + 1.5707963267948966, speed, 0.0,
                              speed / radius, 0.0, 0.0};
        if (k % 20 == 0) wmpc_controller_select(c, (int)(k / 20) % wmpc_catalog_n_sets());
        if (k == 10) wmpc_controller_select(c, -1); /* rejected */
        int st = wmpc_controller_step(c, x0, cmd);
        if (st > worst) worst = st;
    }
    wmpc_alloc_stats t3 = wmpc_alloc_snapshot();
    long mu_samples = wmpc_controller_friction_cost(c, NULL);
    /* the failure paths allocate nothing either: QPs that fail (hard bounds on, no delay compensation, a measured
     * acceleration of 30 m/s^2 that the jerk bound cannot bring inside the limit: HPIPM's memory re-created after
     * each, the plan re-initialised after two in a row), then a reset and a cold start from a car at rest */
    wmpc_options opt;
    wmpc_get_options(wmpc_controller_rti(c), &opt);
    opt.hard_bounds = 1;
    if (wmpc_set_options(wmpc_controller_rti(c), &opt) != WMPC_OK || wmpc_controller_set_model_delay(c, 0.0) != WMPC_OK)
        return 1;
    wmpc_alloc_stats t4 = wmpc_alloc_snapshot();
    int failed = 0;
    for (long k = n_steps; k < n_steps + 20; k++) {
        double th = speed * dt * (double)k / radius, cmd[2];
        double x0[WMPC_NX] = {radius * cos(th), radius * sin(th), th + 1.5707963267948966, speed, 0.0,
                              speed / radius, 0.0, k < n_steps + 6 ? 30.0 : 0.0};
        if (k == n_steps + 10) wmpc_controller_reset(c);
        if (k == n_steps + 10) for (int j = 0; j < WMPC_NX; j++) x0[j] = 0.0; /* at rest, off the path */
        failed += wmpc_controller_step(c, x0, cmd) == WMPC_QP_FAILED;
    }
    wmpc_alloc_stats t5 = wmpc_alloc_snapshot();
    wmpc_controller_free(c);
    wmpc_alloc_stats fail = wmpc_alloc_diff(t4, t5);
    printf("alloc_check: failure paths: %ld allocations, %ld frees in 20 steps (%d failed QPs)\n", fail.n_alloc,
           fail.n_free, failed);
    if (failed < 2 || fail.n_alloc || fail.n_free) return 1;
    wmpc_alloc_stats create = wmpc_alloc_diff(t0, t1), ref = wmpc_alloc_diff(t1, t2), loop = wmpc_alloc_diff(t2, t3);
    printf("alloc_check: %ld allocations while setting up, %ld during %ld steps (worst status %d, delay "
           "compensation %g s, friction estimate on: %ld samples)\n", create.n_alloc + ref.n_alloc, loop.n_alloc,
           n_steps, worst, delay, mu_samples);
    printf("alloc_check: controller %lu bytes in %ld allocations (context, HPIPM workspaces, model work), "
           "reference of %d points %lu bytes in %ld; steps: %ld allocations, %ld frees\n",
           (unsigned long)create.bytes, create.n_alloc, N_REF, (unsigned long)ref.bytes, ref.n_alloc, loop.n_alloc,
           loop.n_free);
    return loop.n_alloc == 0 && loop.n_free == 0 ? 0 : 1;
}
