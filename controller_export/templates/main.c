/*
 * main.c - replay a CSV of measured states through the exported NMPC and write the commands.
 *
 *   wmpc_replay [-s SET] [-c LENGTH | -o] REFERENCE.csv STATES.csv COMMANDS.csv
 *
 * REFERENCE.csv  rows s,x,y,psi,v (psi unwrapped). A comment line "# closed=1 length=L" (as
 *                `wmpc export controller --track` writes it) marks a lap of L metres; -c LENGTH
 *                does the same on the command line, -o forces an open path.
 * STATES.csv     rows x,y,psi,v_lon,v_lat,r,delta,a, one per 20 ms control period; an optional 9th
 *                column selects the catalog set from that row on.
 * COMMANDS.csv   written: a,delta_dot,status,qp_iter,solve_ms,active_set per row.
 *
 * Lines starting with '#' and lines that do not start with a number (headers) are skipped. A step-time
 * summary goes to stderr; built with -DWMPC_ALLOC_HOOKS and alloc_hooks.c (glibc; the Makefile's
 * default there) also the heap the controller took at set-up and what the steps allocated.
 * Exit status: 0 done, 1 bad input, 2 out of memory, 3 a step or set switch allocated (with the hooks).
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wmpc_controller.h"
#include "wmpc_csv.h"
#ifdef WMPC_ALLOC_HOOKS
#include "alloc_hooks.h"
#endif

#if defined(__aarch64__)
#define WMPC_ARCH "aarch64"
#elif defined(__x86_64__)
#define WMPC_ARCH "x86_64"
#elif defined(__arm__)
#define WMPC_ARCH "arm"
#else
#define WMPC_ARCH "this machine"
#endif

#ifdef WMPC_ALLOC_HOOKS
/* what the statement allocated goes into in_loop */
#define MEASURED(stmt)                                                     \
    wmpc_alloc_stats before_ = wmpc_alloc_snapshot();                      \
    stmt;                                                                  \
    accumulate(&in_loop, wmpc_alloc_diff(before_, wmpc_alloc_snapshot()))

static void accumulate(wmpc_alloc_stats *sum, wmpc_alloc_stats d) {
    sum->n_alloc += d.n_alloc;
    sum->n_free += d.n_free;
    sum->bytes += d.bytes;
}
#else
#define MEASURED(stmt) stmt
#endif

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static int usage(void) {
    fprintf(stderr, "usage: wmpc_replay [-s SET] [-c LENGTH | -o] REFERENCE.csv STATES.csv COMMANDS.csv\n");
    return 1;
}

int main(int argc, char **argv) {
    int set = -1, closed_opt = -1, argi = 1;
    double length_opt = 0.0;
    while (argi < argc && argv[argi][0] == '-' && argv[argi][1] != '\0') {
        if (!strcmp(argv[argi], "-s") && argi + 1 < argc) {
            set = atoi(argv[argi + 1]);
            argi += 2;
        } else if (!strcmp(argv[argi], "-c") && argi + 1 < argc) {
            closed_opt = 1;
            length_opt = strtod(argv[argi + 1], NULL);
            argi += 2;
        } else if (!strcmp(argv[argi], "-o")) {
            closed_opt = 0;
            argi += 1;
        } else {
            return usage();
        }
    }
    if (argc - argi != 3) return usage();
    const char *ref_path = argv[argi], *states_path = argv[argi + 1], *out_path = argv[argi + 2];

    wmpc_table ref, st;
    int rc = wmpc_table_read(ref_path, &ref);
    if (rc) return rc;
    if (ref.n_cols != 5 || ref.n_rows < 2) {
        fprintf(stderr, "%s: need at least 2 rows of s,x,y,psi,v (got %ld rows of %d)\n", ref_path, ref.n_rows,
                ref.n_cols);
        wmpc_table_free(&ref);
        return 1;
    }
    rc = wmpc_table_read(states_path, &st);
    if (rc) {
        wmpc_table_free(&ref);
        return rc;
    }
    if (st.n_cols != WMPC_NX && st.n_cols != WMPC_NX + 1) {
        fprintf(stderr, "%s: need rows of %d state values (+ optional set index), got %d columns\n", states_path,
                WMPC_NX, st.n_cols);
        wmpc_table_free(&ref);
        wmpc_table_free(&st);
        return 1;
    }
    int closed = closed_opt >= 0 ? closed_opt : (ref.closed > 0);
    double length = closed_opt == 1 ? length_opt : ref.length;

    /* columns to arrays (set_reference copies them) */
    long n = ref.n_rows;
    double *cols = (double *)malloc((size_t)(5 * n) * sizeof(double));
    double *times = (double *)malloc((size_t)(st.n_rows > 0 ? st.n_rows : 1) * sizeof(double));
#ifdef WMPC_ALLOC_HOOKS
    wmpc_alloc_stats mem0 = wmpc_alloc_snapshot(), mem1, mem2, in_loop = {0, 0, 0};
#endif
    wmpc_controller *c = wmpc_controller_create();
#ifdef WMPC_ALLOC_HOOKS
    mem1 = wmpc_alloc_snapshot();
#endif
    FILE *out = NULL;
    if (!cols || !times || !c) {
        fprintf(stderr, "out of memory\n");
        rc = 2;
        goto cleanup;
    }
    for (long i = 0; i < n; i++)
        for (int j = 0; j < 5; j++) cols[j * n + i] = ref.data[i * 5 + j];
    if (wmpc_controller_set_reference(c, (int)n, cols, cols + n, cols + 2 * n, cols + 3 * n, cols + 4 * n, length,
                                      closed) != WMPC_OK) {
        fprintf(stderr, "%s: reference rejected (non-finite values, s not increasing, or length <= last s)\n",
                ref_path);
        rc = 1;
        goto cleanup;
    }
#ifdef WMPC_ALLOC_HOOKS
    mem2 = wmpc_alloc_snapshot();
#endif
    if (set >= 0 && wmpc_controller_select(c, set) != WMPC_OK) {
        fprintf(stderr, "-s %d: no such set; valid 0..%d\n", set, wmpc_catalog_n_sets() - 1);
        rc = 1;
        goto cleanup;
    }
    out = fopen(out_path, "w");
    if (!out) {
        fprintf(stderr, "%s: cannot write: %s\n", out_path, strerror(errno));
        rc = 1;
        goto cleanup;
    }
    fprintf(out, "a,delta_dot,status,qp_iter,solve_ms,active_set\n");
    for (long k = 0; k < st.n_rows; k++) {
        const double *x = st.data + k * st.n_cols;
        double cmd[2];
        wmpc_info info;
        if (st.n_cols == WMPC_NX + 1) {
            int want = (int)x[WMPC_NX];
            if (want != wmpc_controller_active_set(c)) {
                MEASURED(int sel = wmpc_controller_select(c, want));
                if (sel != WMPC_OK)
                    fprintf(stderr, "%s: row %ld: no set %d, keeping set %d\n", states_path, k + 1, want,
                            wmpc_controller_active_set(c));
            }
        }
        MEASURED(int status = wmpc_controller_step(c, x, cmd));
        wmpc_controller_get_info(c, &info);
        times[k] = info.solve_ms;
        fprintf(out, "%.17g,%.17g,%d,%d,%.6f,%d\n", cmd[0], cmd[1], status, info.qp_iter, info.solve_ms,
                wmpc_controller_active_set(c));
    }
    if (st.n_rows > 0) {
        wmpc_timing tm;
        wmpc_controller_get_timing(c, &tm);
        qsort(times, (size_t)st.n_rows, sizeof(double), cmp_double);
        fprintf(stderr,
                "wmpc_replay (" WMPC_ARCH "): %ld steps, catalog %.12s (%d sets), step ms: median %.3f p99 %.3f max %.3f "
                "mean %.3f\n",
                st.n_rows, wmpc_catalog_hash(), wmpc_catalog_n_sets(), times[st.n_rows / 2],
                times[(long)(0.99 * (double)(st.n_rows - 1))], tm.max_ms, tm.total_ms / (double)tm.n_steps);
    }
    rc = 0;
#ifdef WMPC_ALLOC_HOOKS
    {
        wmpc_alloc_stats ctl = wmpc_alloc_diff(mem0, mem1), refm = wmpc_alloc_diff(mem1, mem2);
        fprintf(stderr,
                "wmpc_replay: heap: controller %lu bytes in %ld allocations (context, HPIPM workspaces, model work), "
                "reference of %ld points %lu bytes in %ld; steps: %ld allocations, %ld frees\n",
                (unsigned long)ctl.bytes, ctl.n_alloc, n, (unsigned long)refm.bytes, refm.n_alloc, in_loop.n_alloc,
                in_loop.n_free);
        if (in_loop.n_alloc || in_loop.n_free) rc = 3;
    }
#endif
cleanup:
    if (out && fclose(out) != 0) rc = 1;
    wmpc_controller_free(c);
    free(cols);
    free(times);
    wmpc_table_free(&ref);
    wmpc_table_free(&st);
    return rc;
}
