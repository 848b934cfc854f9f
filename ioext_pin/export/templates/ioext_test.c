/* ioext_test.c -- the exported library against the reference vectors written by `ioext export`
 * (the in-process Python/CasADi outer loop over a Scenario 1 run, with probe steps where Gamma
 * is undefined). Exit 0 only if every status matches, every output and integral state matches
 * to IOEXT_TEST_TOL relative to its vector (|c_i - p_i| <= tol max_j |p_j| over refs, u2 and
 * zeta of the record: entries that are round-off noise around 0 are judged against the
 * vector's size, not their own), and the error paths keep the safe command: the last valid
 * one (hover = 0 before the first) and an unchanged integral state. Also printed: the largest
 * element-wise relative deviation |c_i - p_i| / |p_i|.
 * Usage: ioext_test [vectors.bin] */
#include <math.h>
#include <stdio.h>

#include "ioext.h"
#include "ioext_vectors.h"

#ifndef IOEXT_TEST_TOL
#define IOEXT_TEST_TOL 1e-12
#endif

#define IOEXT_COMPARE_TOL IOEXT_TEST_TOL
#include "ioext_compare.h"

static int equal(const double *a, const double *b, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (a[i] != b[i]) return 0;
    return 1;
}

int main(int argc, char **argv) {
    static ioext_ctx ctx;
    ioext_vectors v;
    double refs[IOEXT_N_REFS], u2[IOEXT_N_U2];
    double last_refs[IOEXT_N_REFS] = {0.0}, last_u2[IOEXT_N_U2] = {0.0};
    double zeta_before[IOEXT_ALLOC(IOEXT_N_ZETA)];
    long k, errors = 0, safe_failures = 0;
    int i;
    const char *path = argc > 1 ? argv[1] : "vectors.bin";
    if (ioext_read_vectors(path, &v)) return 2;

    ioext_init(&ctx);
    for (k = 0; k < v.n; ++k) {
        const double *r = v.data + k * IOEXT_RECORD;
        int status;
        for (i = 0; i < IOEXT_N_ZETA; ++i) zeta_before[i] = ctx.zeta[i];
        status = ioext_step(&ctx, IOEXT_REC_T(r), IOEXT_REC_X(r), IOEXT_REC_YD(r),
                            IOEXT_REC_DT(r), refs, u2);
        if (status != IOEXT_REC_STATUS(r)) {
            if (mismatches < 10)
                fprintf(stderr, "record %ld: status %d, expected %d\n", k, status,
                        IOEXT_REC_STATUS(r));
            ++mismatches;
        }
        compare("refs", k, refs, IOEXT_REC_REFS(r), IOEXT_N_REFS);
        compare("u2", k, u2, IOEXT_REC_U2(r), IOEXT_N_U2);
        compare("zeta", k, ctx.zeta, IOEXT_REC_ZETA(r), IOEXT_N_ZETA);
        if (status == IOEXT_OK) {
            for (i = 0; i < IOEXT_N_REFS; ++i) last_refs[i] = refs[i];
            for (i = 0; i < IOEXT_N_U2; ++i) last_u2[i] = u2[i];
        } else {
            ++errors;
            if (!equal(refs, last_refs, IOEXT_N_REFS) || !equal(u2, last_u2, IOEXT_N_U2)
                || !equal(ctx.zeta, zeta_before, IOEXT_N_ZETA)) {
                fprintf(stderr, "record %ld: error %d did not keep the safe command\n", k, status);
                ++safe_failures;
            }
        }
    }
    /* NULL arguments: an error code, outputs at the safe command, nothing else touched */
    if (ioext_step(NULL, 0.0, v.data + 2, v.data + 2 + IOEXT_N_X, 0.001, refs, u2) != IOEXT_EARG
        || ioext_step(&ctx, 0.0, NULL, v.data + 2 + IOEXT_N_X, 0.001, refs, u2) != IOEXT_EARG
        || !equal(refs, last_refs, IOEXT_N_REFS)) {
        fprintf(stderr, "NULL arguments were not refused with IOEXT_EARG\n");
        ++safe_failures;
    }
    if (errors == 0) {
        fprintf(stderr, "the vectors exercise no error path\n");
        ++safe_failures;
    }
    printf("ioext_test: %ld records (%ld error steps), worst relative deviation %.3g "
           "(element-wise %.3g), %ld mismatches (tolerance %g), %ld safe-command failures\n",
           v.n, errors, worst_normwise, worst, mismatches, IOEXT_TEST_TOL, safe_failures);
    free(v.data);
    return (mismatches == 0 && safe_failures == 0) ? 0 : 1;
}
