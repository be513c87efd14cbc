/*
 * wmpc_csv.h - the CSV tables of wmpc_replay and wmpc_compare (tools only: the controller library does
 * no file I/O).
 *
 * A table is rows of comma-separated numbers, all with the column count of the first. Lines starting
 * with '#' are comments; a "closed=C" / "length=L" in a comment (the reference files `wmpc export
 * controller --track` writes) is kept. Lines that are not numbers before the first row are headers.
 */
#ifndef WMPC_CSV_H
#define WMPC_CSV_H

typedef struct {
    long n_rows;
    int n_cols;   /* columns of the first data row; every row has them */
    double *data; /* n_rows x n_cols, row-major */
    int closed;   /* from a "# closed=1 length=L" comment, -1 if none */
    double length;
} wmpc_table;

/* Read `path` into `t`. Returns 0, 1 (unreadable or malformed; message on stderr) or 2 (out of memory). */
int wmpc_table_read(const char *path, wmpc_table *t);
void wmpc_table_free(wmpc_table *t);

#endif
