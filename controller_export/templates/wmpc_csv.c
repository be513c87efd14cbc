/*
 * wmpc_csv.c - reads the CSV tables of the replay tools (see wmpc_csv.h).
 */
#include "wmpc_csv.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_COLS 64 /* the policy package's observation files have 23 */
#define LINE_MAX_LEN 4096

void wmpc_table_free(wmpc_table *t) {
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

int wmpc_table_read(const char *path, wmpc_table *t) {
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
            wmpc_table_free(t);
            return 1;
        }
        if (t->n_rows == 0) t->n_cols = n;
        if (n != t->n_cols) {
            fprintf(stderr, "%s:%ld: %d columns, the first row has %d\n", path, lineno, n, t->n_cols);
            fclose(f);
            wmpc_table_free(t);
            return 1;
        }
        if (t->n_rows == cap) {
            long ncap = cap ? 2 * cap : 1024;
            double *d = (double *)realloc(t->data, (size_t)ncap * (size_t)t->n_cols * sizeof(double));
            if (!d) {
                fclose(f);
                wmpc_table_free(t);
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
