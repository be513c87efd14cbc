/*
 * wmpc_policy_check.c - replays recorded inputs through the compiled policy and compares with what the
 * exporting machine recorded (`make check`; a tool: the policy library itself does no file I/O).
 *
 *   wmpc_policy_check net OBSERVATIONS.csv EXPECTED.csv [TOL]
 *       rows of WMPC_POLICY_OBS_DIM SI observations; EXPECTED rows: action, logits (onnxruntime's).
 *       Passes when every action is the same and every logit within TOL (default 1e-5).
 *   wmpc_policy_check ecu REFERENCE.csv SIGNALS.csv EXPECTED.csv
 *       REFERENCE rows s,x,y,v,yaw_rate with "# closed=C length=L"; SIGNALS one row per cycle:
 *       k, v_lon, pos_x, pos_y, has_path_s, path_s, has_status, lat_dev, vel_dev; EXPECTED rows: k, set
 *       (the Python policy node's WeightSelect decisions). Passes when the same sets are sent at the
 *       same cycles.
 *
 * Exit status 0: passed; 1: a difference or bad input (message on stderr).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wmpc_csv.h"
#include "wmpc_policy_ecu.h"

static int read_table(const char *path, wmpc_table *t, int cols) {
    if (wmpc_table_read(path, t) != 0) return 0;
    if (cols > 0 && t->n_cols != cols) {
        fprintf(stderr, "%s: %d columns, expected %d\n", path, t->n_cols, cols);
        return 0;
    }
    return 1;
}

static int check_net(int argc, char **argv) {
    wmpc_table obs = {0}, exp = {0};
    double tol = argc > 4 ? strtod(argv[4], NULL) : 1e-5;
    if (!read_table(argv[2], &obs, WMPC_POLICY_OBS_DIM) || !read_table(argv[3], &exp, 1 + WMPC_POLICY_N_ACTIONS)) return 1;
    if (obs.n_rows != exp.n_rows) {
        fprintf(stderr, "%s has %ld rows, %s %ld\n", argv[2], obs.n_rows, argv[3], exp.n_rows);
        return 1;
    }
    long bad_actions = 0;
    double worst = 0.0;
    for (long r = 0; r < obs.n_rows; r++) {
        float o[WMPC_POLICY_OBS_DIM], logits[WMPC_POLICY_N_ACTIONS];
        for (int i = 0; i < WMPC_POLICY_OBS_DIM; i++) o[i] = (float)obs.data[r * WMPC_POLICY_OBS_DIM + i];
        int a = wmpc_policy_step(o, logits);
        const double *e = exp.data + r * (1 + WMPC_POLICY_N_ACTIONS);
        if (a != (int)e[0]) bad_actions++;
        for (int i = 0; i < WMPC_POLICY_N_ACTIONS; i++) {
            double d = fabs((double)logits[i] - e[1 + i]);
            if (d > worst) worst = d;
        }
    }
    int ok = bad_actions == 0 && worst <= tol;
    printf("check: %ld observations: %ld different actions, largest logit difference %.3g (tolerance %.3g): %s\n",
           obs.n_rows, bad_actions, worst, tol, ok ? "passed" : "FAILED");
    wmpc_table_free(&obs);
    wmpc_table_free(&exp);
    return ok ? 0 : 1;
}

static int check_ecu(char **argv) {
    wmpc_table ref = {0}, sig = {0}, exp = {0};
    if (!read_table(argv[2], &ref, 5) || !read_table(argv[3], &sig, 9) || !read_table(argv[4], &exp, 2)) return 1;
    long n = ref.n_rows;
    double *cols = malloc(sizeof(double) * (size_t)(5 * n));
    if (!cols) return 1;
    for (long i = 0; i < n; i++)
        for (int c = 0; c < 5; c++) cols[c * n + i] = ref.data[i * 5 + c];
    wmpc_obs_reference *r = NULL;
    int closed = ref.closed > 0;
    if (wmpc_obs_reference_create((int)n, cols, cols + n, cols + 2 * n, cols + 3 * n, cols + 4 * n,
                                  closed ? ref.length : cols[n - 1], closed, &r) != WMPC_OBS_OK) {
        fprintf(stderr, "%s: reference rejected (non-finite values, s not increasing, or length <= last s)\n", argv[2]);
        return 1;
    }
    wmpc_policy_ecu ecu;
    wmpc_policy_ecu_init(&ecu, r);
    long next = 0, mismatches = 0, sent = 0;
    for (long row = 0; row < sig.n_rows; row++) {
        const double *q = sig.data + row * 9;
        long k = (long)q[0];
        wmpc_policy_ecu_motion(&ecu, q[1]);
        wmpc_policy_ecu_position(&ecu, q[2], q[3]);
        if (q[4] != 0.0) wmpc_policy_ecu_path_s(&ecu, q[5]);
        if (q[6] != 0.0) wmpc_policy_ecu_deviation(&ecu, q[7], q[8]);
        int set = -1, ev = wmpc_policy_ecu_cycle(&ecu, k, &set);
        if (ev == WMPC_POLICY_ECU_NONE) continue;
        sent++;
        if (next >= exp.n_rows || (long)exp.data[next * 2] != k || (int)exp.data[next * 2 + 1] != set) {
            if (mismatches++ < 5)
                fprintf(stderr, "cycle %ld: sent set %d, expected %s\n", k, set,
                        next < exp.n_rows ? "another cycle or set" : "nothing");
        }
        next++;
    }
    int ok = mismatches == 0 && sent == exp.n_rows;
    printf("check: %ld cycles, %ld WeightSelect decisions (%ld expected), %ld different: %s\n", sig.n_rows, sent,
           exp.n_rows, mismatches, ok ? "passed" : "FAILED");
    wmpc_obs_reference_free(r);
    free(cols);
    wmpc_table_free(&ref);
    wmpc_table_free(&sig);
    wmpc_table_free(&exp);
    return ok ? 0 : 1;
}

int main(int argc, char **argv) {
    if (argc >= 4 && strcmp(argv[1], "net") == 0) return check_net(argc, argv);
    if (argc == 5 && strcmp(argv[1], "ecu") == 0) return check_ecu(argv);
    fprintf(stderr, "usage: wmpc_policy_check net OBSERVATIONS.csv EXPECTED.csv [TOL]\n"
                    "       wmpc_policy_check ecu REFERENCE.csv SIGNALS.csv EXPECTED.csv\n");
    return 1;
}
