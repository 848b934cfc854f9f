/* ioext_bench.c -- time per ioext_step call, measured with clock_gettime(CLOCK_MONOTONIC)
 * around every call, over N calls cycling through the valid records of the reference vectors.
 * Prints one JSON line: calls, median_ns, p99_ns, mean_ns (per-call timers included),
 * batch_mean_ns (one timer around a whole loop of N calls without per-call timers, best of 5), timer_ns (cost of one timer read),
 * ctx_bytes (sizeof(ioext_ctx)).
 * Usage: ioext_bench [vectors.bin] [N] */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "ioext.h"
#include "ioext_vectors.h"

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    static ioext_ctx ctx;
    ioext_vectors v;
    double refs[IOEXT_N_REFS], u2[IOEXT_N_U2], sink = 0.0, total = 0.0, t0, timer;
    double *times;
    long *valid, n_valid = 0, k, calls;
    int repeat;
    const char *path = argc > 1 ? argv[1] : "vectors.bin";
    calls = argc > 2 ? atol(argv[2]) : 1000000L;
    if (calls < 1 || ioext_read_vectors(path, &v)) return 2;
    valid = (long *)malloc((size_t)v.n * sizeof(long));
    times = (double *)malloc((size_t)calls * sizeof(double));
    if (valid == NULL || times == NULL) return 2;
    for (k = 0; k < v.n; ++k)
        if (IOEXT_REC_STATUS(v.data + k * IOEXT_RECORD) == IOEXT_OK) valid[n_valid++] = k;
    if (n_valid == 0) return 2;

    ioext_init(&ctx);
    for (k = 0; k < calls; ++k) {
        const double *r = v.data + valid[k % n_valid] * IOEXT_RECORD;
        t0 = now_ns();
        ioext_step(&ctx, IOEXT_REC_T(r), IOEXT_REC_X(r), IOEXT_REC_YD(r), 0.0, refs, u2);
        times[k] = now_ns() - t0;
        sink += refs[0];
    }
    for (repeat = 0; repeat < 5; ++repeat) {
        double elapsed;
        t0 = now_ns();
        for (k = 0; k < calls; ++k) {
            const double *r = v.data + valid[k % n_valid] * IOEXT_RECORD;
            ioext_step(&ctx, IOEXT_REC_T(r), IOEXT_REC_X(r), IOEXT_REC_YD(r), 0.0, refs, u2);
            sink += refs[0];
        }
        elapsed = now_ns() - t0;
        if (repeat == 0 || elapsed < total) total = elapsed;
    }
    t0 = now_ns();
    for (k = 0; k < 1000; ++k) sink += now_ns();
    timer = (now_ns() - t0) / 1000.0;
    {
        double mean = 0.0;
        for (k = 0; k < calls; ++k) mean += times[k];
        mean /= (double)calls;
        qsort(times, (size_t)calls, sizeof(double), by_value);
        printf("{\"calls\": %ld, \"median_ns\": %.1f, \"p99_ns\": %.1f, \"mean_ns\": %.1f, "
               "\"batch_mean_ns\": %.1f, \"timer_ns\": %.1f, \"ctx_bytes\": %lu, \"sink\": %d}\n",
               calls, times[calls / 2], times[(long)(0.99 * (double)(calls - 1))], mean,
               total / (double)calls, timer, (unsigned long)sizeof(ioext_ctx), sink != 0.0);
    }
    free(times);
    free(valid);
    free(v.data);
    return 0;
}
