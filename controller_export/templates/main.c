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
 * summary goes to stderr. Exit status: 0 done, 1 bad input, 2 out of memory.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wmpc_controller.h"

#define MAX_COLS 16
#define LINE_MAX_LEN 4096

typedef struct {
    long n_rows;
    int n_cols; /* columns of the first data row; every row must have them */
    double *data; /* n_rows x n_cols */
    int closed;   /* from a "# closed=1 length=L" comment, -1 if none */
    double length;
} table;

static void table_free(table *t) {
    free(t->data);
    t->data = NULL;
}

/* parse up to MAX_COLS comma-separated numbers; returns the count, -1 if the line is not numeric */
static int parse_row(char *line, double *out) {
    int n = 0;
    char *p = line;
    while (*p == ' ' || *p == '\t') p++;
    if (*p == '\0' || *p == '\n' || *p == '\r') return 0;
    for (;;) {
        char *end;
        errno = 0;
        double v = strtod(p, &end);
        if (end == p || errno == ERANGE) return -1;
        if (n == MAX_COLS) return -1;
        out[n++] = v;
        p = end;
        while (*p == ' ' || *p == '\t') p++;
        if (*p == ',') {
            p++;
            continue;
        }
        if (*p == '\0' || *p == '\n' || *p == '\r') return n;
        return -1;
    }
}

static int read_table(const char *path, table *t) {
    FILE *f = fopen(path, "r");
    char line[LINE_MAX_LEN];
    long cap = 0, lineno = 0;
    memset(t, 0, sizeof(*t));
    t->closed = -1;
    if (!f) {
        fprintf(stderr, "%s: cannot open: %s\n", path, strerror(errno));
        return 1;
    }
    while (fgets(line, sizeof(line), f)) {
        double row[MAX_COLS];
        lineno++;
        if (line[0] == '#') {
            const char *cl = strstr(line, "closed="), *ln = strstr(line, "length=");
            if (cl) t->closed = atoi(cl + 7);
            if (ln) t->length = strtod(ln + 7, NULL);
            continue;
        }
        int n = parse_row(line, row);
        if (n == 0) continue;
        if (n < 0) {
            if (t->n_rows == 0) continue; /* a header line */
            fprintf(stderr, "%s:%ld: not a row of numbers\n", path, lineno);
            fclose(f);
            table_free(t);
            return 1;
        }
        if (t->n_rows == 0) t->n_cols = n;
        if (n != t->n_cols) {
            fprintf(stderr, "%s:%ld: %d columns, the first row has %d\n", path, lineno, n, t->n_cols);
            fclose(f);
            table_free(t);
            return 1;
        }
        if (t->n_rows == cap) {
            long ncap = cap ? 2 * cap : 1024;
            double *d = (double *)realloc(t->data, (size_t)ncap * (size_t)t->n_cols * sizeof(double));
            if (!d) {
                fclose(f);
                table_free(t);
                return 2;
            }
            t->data = d;
            cap = ncap;
        }
        memcpy(t->data + t->n_rows * t->n_cols, row, (size_t)n * sizeof(double));
        t->n_rows++;
    }
    fclose(f);
    return 0;
}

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

    table ref, st;
    int rc = read_table(ref_path, &ref);
    if (rc) return rc;
    if (ref.n_cols != 5 || ref.n_rows < 2) {
        fprintf(stderr, "%s: need at least 2 rows of s,x,y,psi,v (got %ld rows of %d)\n", ref_path, ref.n_rows,
                ref.n_cols);
        table_free(&ref);
        return 1;
    }
    rc = read_table(states_path, &st);
    if (rc) {
        table_free(&ref);
        return rc;
    }
    if (st.n_cols != WMPC_NX && st.n_cols != WMPC_NX + 1) {
        fprintf(stderr, "%s: need rows of %d state values (+ optional set index), got %d columns\n", states_path,
                WMPC_NX, st.n_cols);
        table_free(&ref);
        table_free(&st);
        return 1;
    }
    int closed = closed_opt >= 0 ? closed_opt : (ref.closed > 0);
    double length = closed_opt == 1 ? length_opt : ref.length;

    /* columns to arrays (set_reference copies them) */
    long n = ref.n_rows;
    double *cols = (double *)malloc((size_t)(5 * n) * sizeof(double));
    double *times = (double *)malloc((size_t)(st.n_rows > 0 ? st.n_rows : 1) * sizeof(double));
    wmpc_controller *c = wmpc_controller_create();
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
            if (want != wmpc_controller_active_set(c) && wmpc_controller_select(c, want) != WMPC_OK)
                fprintf(stderr, "%s: row %ld: no set %d, keeping set %d\n", states_path, k + 1, want,
                        wmpc_controller_active_set(c));
        }
        int status = wmpc_controller_step(c, x, cmd);
        wmpc_controller_get_info(c, &info);
        times[k] = info.solve_ms;
        fprintf(out, "%.17g,%.17g,%d,%d,%.6f,%d\n", cmd[0], cmd[1], status, info.qp_iter, info.solve_ms,
                wmpc_controller_active_set(c));
    }
    if (st.n_rows > 0) {
        wmpc_timing tm;
        wmpc_controller_get_timing(c, &tm);
        qsort(times, (size_t)st.n_rows, sizeof(double), cmp_double);
        fprintf(stderr, "wmpc_replay: %ld steps, catalog %.12s (%d sets), step ms: median %.3f p99 %.3f max %.3f mean %.3f\n",
                st.n_rows, wmpc_catalog_hash(), wmpc_catalog_n_sets(), times[st.n_rows / 2],
                times[(long)(0.99 * (double)(st.n_rows - 1))], tm.max_ms, tm.total_ms / (double)tm.n_steps);
    }
    rc = 0;
cleanup:
    if (out && fclose(out) != 0) rc = 1;
    wmpc_controller_free(c);
    free(cols);
    free(times);
    table_free(&ref);
    table_free(&st);
    return rc;
}
