/*
 * wmpc_policy_alloc_check.c - the policy's control cycle allocates nothing (`make check`; glibc targets).
 *
 *   wmpc_policy_alloc_check [CYCLES]      (default 20000)
 *
 * Linked with alloc_hooks.c, which counts every allocation of the process. It creates a circular
 * reference (the one allocation, reported), feeds the ECU a car driving round it with deviations, runs
 * CYCLES cycles (a decision every WMPC_POLICY_SWITCH_CYCLES) and as many network steps on varying
 * observations, one of them refused, and fails if any of that allocated or freed anything.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "alloc_hooks.h"
#include "wmpc_policy_ecu.h"

#define N_REF 629

int main(int argc, char **argv) {
    static double s[N_REF], x[N_REF], y[N_REF], v[N_REF], r[N_REF];
    const double radius = 100.0, speed = 15.0, dt = WMPC_POLICY_CYCLE_S;
    long n = argc > 1 ? atol(argv[1]) : 20000;
    if (n < 1) {
        fprintf(stderr, "usage: wmpc_policy_alloc_check [CYCLES > 0]\n");
        return 1;
    }
    for (int i = 0; i < N_REF; i++) {
        double th = (double)i / N_REF * 6.283185307179586;
        s[i] = radius * th;
        x[i] = radius * cos(th);
        y[i] = radius * sin(th);
        v[i] = speed + 5.0 * sin(3.0 * th);
        r[i] = v[i] / radius;
    }
    wmpc_alloc_stats t0 = wmpc_alloc_snapshot();
    wmpc_obs_reference *ref = NULL;
    if (wmpc_obs_reference_create(N_REF, s, x, y, v, r, 6.283185307179586 * radius, 1, &ref) != WMPC_OBS_OK) return 2;
    wmpc_alloc_stats t1 = wmpc_alloc_snapshot();
    wmpc_policy_ecu ecu;
    wmpc_policy_ecu_init(&ecu, ref);
    long sent = 0, refused = 0;
    int seen[WMPC_POLICY_N_ACTIONS] = {0};
    for (long k = 0; k < n; k++) {
        double th = speed * dt * (double)k / radius;
        wmpc_policy_ecu_motion(&ecu, speed + sin(0.01 * (double)k));
        wmpc_policy_ecu_position(&ecu, (radius + 0.3 * sin(0.05 * (double)k)) * cos(th), radius * sin(th));
        wmpc_policy_ecu_path_s(&ecu, fmod(radius * th, 6.283185307179586 * radius));
        wmpc_policy_ecu_deviation(&ecu, 0.2 * sin(0.02 * (double)k), 0.5 * cos(0.03 * (double)k));
        int set = -1;
        if (wmpc_policy_ecu_cycle(&ecu, k, &set) != WMPC_POLICY_ECU_NONE) {
            sent++;
            seen[set]++;
        }
        float obs[WMPC_POLICY_OBS_DIM], logits[WMPC_POLICY_N_ACTIONS];
        for (int i = 0; i < WMPC_POLICY_OBS_DIM; i++) obs[i] = (float)(0.5 + 0.5 * sin(0.001 * (double)(k * (i + 1))));
        if (k == 7) obs[3] = NAN;
        if (wmpc_policy_step(obs, logits) == WMPC_POLICY_REFUSED) refused++;
    }
    wmpc_alloc_stats t2 = wmpc_alloc_snapshot();
    wmpc_obs_reference_free(ref);
    wmpc_alloc_stats setup = wmpc_alloc_diff(t0, t1), loop = wmpc_alloc_diff(t1, t2);
    int distinct = 0;
    for (int i = 0; i < WMPC_POLICY_N_ACTIONS; i++) distinct += seen[i] > 0;
    printf("alloc_check: reference of %d points: %lu bytes in %ld allocations; %ld cycles (%ld WeightSelect, "
           "%d distinct sets) and %ld network steps (%ld refused): %ld allocations, %ld frees\n",
           N_REF, (unsigned long)setup.bytes, setup.n_alloc, n, sent, distinct, n, refused, loop.n_alloc, loop.n_free);
    return loop.n_alloc == 0 && loop.n_free == 0 && refused == 1 && sent > 0 ? 0 : 1;
}
