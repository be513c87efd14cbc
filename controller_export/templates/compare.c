/*
 * compare.c - wmpc_compare: how far two command files are apart (`make check`).
 *
 *   wmpc_compare [-t TOL] [-l LABEL] A.csv B.csv
 *
 * A and B are command files: wmpc_replay's (a,delta_dot,status,qp_iter,solve_ms,active_set) or
 * demo/commands_expected.csv (a,delta_dot). Prints the largest |A - B| over the a and delta_dot
 * columns with its row, the median over the rows of the row-wise largest difference, and, when both
 * files have the step status, how many rows differ in status or QP iterations.
 * Exit status: 0 within TOL (default 1e-6), 1 not within TOL or unequal statuses, 2 bad input.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wmpc_csv.h"

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    double tol = 1e-6;
    const char *label = "commands";
    int argi = 1;
    while (argi + 1 < argc && argv[argi][0] == '-') {
        if (!strcmp(argv[argi], "-t")) tol = strtod(argv[argi + 1], NULL);
        else if (!strcmp(argv[argi], "-l")) label = argv[argi + 1];
        else break;
        argi += 2;
    }
    if (argc - argi != 2 || !(tol >= 0.0)) {
        fprintf(stderr, "usage: wmpc_compare [-t TOL >= 0] [-l LABEL] A.csv B.csv\n");
        return 2;
    }
    wmpc_table a, b;
    if (wmpc_table_read(argv[argi], &a)) return 2;
    if (wmpc_table_read(argv[argi + 1], &b)) {
        wmpc_table_free(&a);
        return 2;
    }
    int rc = 2;
    double *row_max = NULL;
    if (a.n_rows != b.n_rows || a.n_rows == 0 || a.n_cols < 2 || b.n_cols < 2) {
        fprintf(stderr, "%s: %s has %ld rows of %d columns, %s %ld of %d: not the same replay\n", label, argv[argi],
                a.n_rows, a.n_cols, argv[argi + 1], b.n_rows, b.n_cols);
        goto done;
    }
    row_max = (double *)malloc((size_t)a.n_rows * sizeof(double));
    if (!row_max) goto done;
    double worst = 0.0;
    long worst_row = 0, status_diff = 0, iter_diff = 0;
    int worst_col = 0, with_status = a.n_cols >= 4 && b.n_cols >= 4;
    for (long k = 0; k < a.n_rows; k++) {
        const double *ra = a.data + k * a.n_cols, *rb = b.data + k * b.n_cols;
        row_max[k] = 0.0;
        for (int j = 0; j < 2; j++) {
            double d = fabs(ra[j] - rb[j]);
            if (!(d <= row_max[k])) row_max[k] = d; /* a NaN wins */
            if (!(d <= worst)) {
                worst = d;
                worst_row = k;
                worst_col = j;
            }
        }
        if (with_status) {
            status_diff += ra[2] != rb[2];
            iter_diff += ra[3] != rb[3];
        }
    }
    qsort(row_max, (size_t)a.n_rows, sizeof(double), cmp_double);
    int ok = worst <= tol && status_diff == 0;
    printf("%s: largest difference %.3g (%s, row %ld of %ld), median %.3g; ", label, worst,
           worst_col ? "delta_dot [rad/s]" : "a [m/s^2]", worst_row + 1, a.n_rows, row_max[a.n_rows / 2]);
    if (with_status)
        printf("status differs in %ld rows, QP iterations in %ld; ", status_diff, iter_diff);
    printf("bound %.3g: %s\n", tol, ok ? "ok" : "FAILED");
    rc = ok ? 0 : 1;
done:
    free(row_max);
    wmpc_table_free(&a);
    wmpc_table_free(&b);
    return rc;
}
