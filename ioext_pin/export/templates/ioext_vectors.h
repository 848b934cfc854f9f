/* ioext_vectors.h -- reader of vectors.bin (format in ioext_pin/export/vectors.py): magic
 * "IOEXTV01", 7 doubles [1.0, n_records, n_x, n_yd, n_refs, n_u2, n_zeta], then the records
 * t, dt, x, yd, status, refs, u2, zeta_after (little-endian binary64). For the test and bench
 * programs only (they allocate; the library never does). */
#ifndef IOEXT_VECTORS_H
#define IOEXT_VECTORS_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ioext.h"

#define IOEXT_RECORD (2 + IOEXT_N_X + IOEXT_N_YD + 1 + IOEXT_N_REFS + IOEXT_N_U2 + IOEXT_N_ZETA)

typedef struct {
    long n;
    double *data; /* n * IOEXT_RECORD doubles */
} ioext_vectors;

#define IOEXT_REC_T(r)      ((r)[0])
#define IOEXT_REC_DT(r)     ((r)[1])
#define IOEXT_REC_X(r)      ((r) + 2)
#define IOEXT_REC_YD(r)     ((r) + 2 + IOEXT_N_X)
#define IOEXT_REC_STATUS(r) ((int)(r)[2 + IOEXT_N_X + IOEXT_N_YD])
#define IOEXT_REC_REFS(r)   ((r) + 3 + IOEXT_N_X + IOEXT_N_YD)
#define IOEXT_REC_U2(r)     ((r) + 3 + IOEXT_N_X + IOEXT_N_YD + IOEXT_N_REFS)
#define IOEXT_REC_ZETA(r)   ((r) + 3 + IOEXT_N_X + IOEXT_N_YD + IOEXT_N_REFS + IOEXT_N_U2)

/* Read path into v; 0 on success, else prints why and returns 1. */
static int ioext_read_vectors(const char *path, ioext_vectors *v) {
    char magic[8];
    double header[7];
    size_t count;
    FILE *fh = fopen(path, "rb");
    if (fh == NULL) { fprintf(stderr, "ioext: cannot open %s\n", path); return 1; }
    if (fread(magic, 1, 8, fh) != 8 || memcmp(magic, "IOEXTV01", 8) != 0
        || fread(header, sizeof(double), 7, fh) != 7) {
        fprintf(stderr, "ioext: %s is not a vector file\n", path); fclose(fh); return 1;
    }
    if (header[0] != 1.0) {
        fprintf(stderr, "ioext: %s: byte order differs from this machine's\n", path);
        fclose(fh); return 1;
    }
    if ((int)header[2] != IOEXT_N_X || (int)header[3] != IOEXT_N_YD || (int)header[4] != IOEXT_N_REFS
        || (int)header[5] != IOEXT_N_U2 || (int)header[6] != IOEXT_N_ZETA) {
        fprintf(stderr, "ioext: %s was written for other sizes than this library's\n", path);
        fclose(fh); return 1;
    }
    v->n = (long)header[1];
    count = (size_t)v->n * IOEXT_RECORD;
    v->data = (double *)malloc(count * sizeof(double));
    if (v->data == NULL || fread(v->data, sizeof(double), count, fh) != count) {
        fprintf(stderr, "ioext: %s is truncated\n", path); fclose(fh); free(v->data); return 1;
    }
    fclose(fh);
    return 0;
}

#endif
