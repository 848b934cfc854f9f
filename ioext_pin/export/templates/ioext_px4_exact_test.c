/* ioext_px4_test.c -- the exact PX4 loop against px4_vectors.bin (ioext_pin/export/px4_exact_vectors.py):
 * PX4's estimates logged on simulated flights of the exact outer loop over PX4 (@{source}) and the
 * Python loop's outputs on them (ioext_pin.px4.outer_loop.Px4OuterLoop).
 * Exit 0 only if every status matches, every output (velocity and acceleration, yaw and yawspeed,
 * auxiliary commands and d2f, composite input u, mirror, thrust estimate) matches to
 * IOEXT_PX4_TEST_TOL relative to the size of its vector, position and jerk are NaN, and the
 * hand-worked cases hold: NED (2, 1, -3) is ENU (1, 2, 3) in the mirror, q = 1 is ENU yaw pi/2, FRD
 * rate (1, 2, 3) is FLU (1, -2, -3); an attitude pitched 90 deg (Gamma singular at the mirror)
 * returns IOEXT_ESINGULAR with the last setpoint, finite outputs and the mirror unchanged.
 * Prints the agreement in digits and the cost of one step. Usage: ioext_px4_test [px4_vectors.bin] */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "ioext_px4.h"
#include "ioext_px4_records.h"

#ifndef IOEXT_PX4_TEST_TOL
#define IOEXT_PX4_TEST_TOL @{px4_test_tol}
#endif
#define N_EST (14 + 2 * IOEXT_PX4_N_AUX)
#define N_OUT (14 + 3 * IOEXT_PX4_N_AUX + IOEXT_PX4_N_U + 2 + IOEXT_PX4_N_MIRROR)
#define RECORD (2 + N_EST + IOEXT_PX4_N_YD + 1 + N_OUT + 2)

#define IOEXT_COMPARE_TOL IOEXT_PX4_TEST_TOL
#include "ioext_compare.h"

static int finite_sp(const ioext_px4_setpoint *sp) {
    int j;
    for (j = 0; j < 3; ++j)
        if (!isfinite(sp->velocity[j]) || !isfinite(sp->acceleration[j])) return 0;
    return isfinite(sp->yaw) && isfinite(sp->yawspeed);
}

/* NED (2, 1, -3), level with the nose north (q = 1), FRD rate (1, 2, 3), hover thrust set-point */
static const double hand_estimate[N_EST] = {2, 1, -3, 2, 1, -3, 1, 0, 0, 0, 1, 2, 3,
                                            -IOEXT_PX4_HOVER_THRUST};

static int hand_worked(void) {
    static ioext_px4_ctx d;
    static double start[IOEXT_PX4_N_MIRROR], before[IOEXT_PX4_N_MIRROR];
    ioext_px4_estimates in;
    ioext_px4_setpoint sp, first;
    double yd[IOEXT_PX4_N_YD] = {0.0}, aux[IOEXT_ALLOC(IOEXT_PX4_N_AUX)];
    double rate[IOEXT_ALLOC(IOEXT_PX4_N_AUX)];
    const double want[12] = {1, 2, 3, 1, 2, 3, 0, 0, 1.57079632679489661923, 1, -2, -3};
    const int at[12] = {IOEXT_PX4_M_PX, IOEXT_PX4_M_PY, IOEXT_PX4_M_PZ, IOEXT_PX4_M_VX,
                        IOEXT_PX4_M_VY, IOEXT_PX4_M_VZ, IOEXT_PX4_M_PHI, IOEXT_PX4_M_THETA,
                        IOEXT_PX4_M_PSI, IOEXT_PX4_M_WX, IOEXT_PX4_M_WY, IOEXT_PX4_M_WZ};
    int i, bad = 0, status;
    ioext_px4_unflatten(&in, hand_estimate);
    ioext_px4_init(&d);
    status = ioext_px4_step(&d, 0.0, &in, yd, IOEXT_PX4_PERIOD, &first, aux, rate);
    d.arg[0] = d.meas;                 /* the mirror the first step started from */
    d.res[0] = start;
    ioext_px4_start(d.arg, d.res, d.iw, d.w, 0);
    for (i = 0; i < 12; ++i)
        if (!(fabs(start[at[i]] - want[i]) <= 1e-15 * 4)) {
            fprintf(stderr, "hand-worked frames: mirror[%d] = %.17g, expected %.17g\n", at[i],
                    start[at[i]], want[i]);
            bad = 1;
        }
    if (status != IOEXT_OK || !(fabs(d.f3 - IOEXT_PX4_HOVER_THRUST * IOEXT_PX4_THRUST_SCALE)
                                <= 1e-12 * d.f3)) {
        fprintf(stderr, "hand-worked first step: status %d, thrust estimate f3 = %.17g\n", status,
                d.f3);
        bad = 1;
    }
    /* Gamma singular at the mirror: pitched 90 deg (the Z-Y-X chart's singularity) */
    memcpy(before, d.mirror, sizeof before);
    in.q[0] = in.q[2] = sqrt(0.5);
    status = ioext_px4_step(&d, IOEXT_PX4_PERIOD, &in, yd, IOEXT_PX4_PERIOD, &sp, aux, rate);
    if (status != IOEXT_ESINGULAR || !finite_sp(&sp)
        || memcmp(sp.velocity, first.velocity, sizeof sp.velocity) != 0
        || memcmp(before, d.mirror, sizeof before) != 0 || !isfinite(aux[0]) || rate[0] != 0.0) {
        fprintf(stderr, "hand-worked singular mirror: status %d (expected %d), setpoint %s, "
                "mirror %s\n", status, IOEXT_ESINGULAR, finite_sp(&sp) ? "finite" : "NOT finite",
                memcmp(before, d.mirror, sizeof before) ? "CHANGED" : "unchanged");
        bad = 1;
    }
    return bad;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
    static ioext_px4_ctx ctx;
    const char *path = argc > 1 ? argv[1] : "px4_vectors.bin";
    const double sizes[5] = {N_EST, IOEXT_PX4_N_YD, IOEXT_PX4_N_AUX, IOEXT_PX4_N_MIRROR, IOEXT_PX4_N_U};
    double *data, out[N_OUT], f3_err = 0.0, weight = 0.0, seconds, digits;
    long n, k, steps = 0;
    int i, j;
    data = read_records(path, "IOEXTX01", sizes, 7, RECORD, &n);
    if (data == NULL) return 2;
    seconds = 0.0;
    for (k = 0; k < n; ++k) {
        const double *r = data + k * RECORD, *est = r + 2, *yd = r + 2 + N_EST;
        const double *want = r + 3 + N_EST + IOEXT_PX4_N_YD, *motor = want + N_OUT;
        int want_status = (int)r[2 + N_EST + IOEXT_PX4_N_YD], status;
        double *aux = out + 14, *u = out + 14 + 3 * IOEXT_PX4_N_AUX;
        double t0;
        ioext_px4_estimates in;
        ioext_px4_setpoint sp;
        if (isnan(r[0])) {            /* a flight's first record: a fresh context */
            ioext_px4_init(&ctx);
            continue;
        }
        ioext_px4_unflatten(&in, est);
        t0 = now_s();
        status = ioext_px4_step(&ctx, r[0], &in, yd, r[1], &sp, aux, aux + IOEXT_PX4_N_AUX);
        seconds += now_s() - t0;
        ++steps;
        if (status != want_status) {
            if (mismatches < 10)
                fprintf(stderr, "record %ld: status %d, expected %d\n", k, status, want_status);
            ++mismatches;
        }
        for (j = 0; j < 3; ++j) {
            if (!isnan(sp.position[j]) || !isnan(sp.jerk[j])) ++mismatches;
            out[3 + j] = sp.velocity[j];
            out[6 + j] = sp.acceleration[j];
        }
        out[12] = sp.yaw;
        out[13] = sp.yawspeed;
        for (i = 0; i < IOEXT_PX4_N_AUX; ++i) aux[2 * IOEXT_PX4_N_AUX + i] = status ? 0.0 : ctx.d2f[i];
        for (i = 0; i < IOEXT_PX4_N_U; ++i) u[i] = status ? 0.0 : ctx.u[i];
        u[IOEXT_PX4_N_U] = ctx.f3;
        u[IOEXT_PX4_N_U + 1] = ctx.df3;
        compare("velocity, acceleration", k, out + 3, want + 3, 6);
        compare("yaw, yawspeed", k, out + 12, want + 12, 2);
        compare("aux", k, aux, want + 14, 2 * IOEXT_PX4_N_AUX);
        compare("d2f", k, aux + 2 * IOEXT_PX4_N_AUX, want + 14 + 2 * IOEXT_PX4_N_AUX, IOEXT_PX4_N_AUX);
        compare("u", k, u, want + 14 + 3 * IOEXT_PX4_N_AUX, IOEXT_PX4_N_U);
        compare("f3/df3", k, u + IOEXT_PX4_N_U, want + 14 + 3 * IOEXT_PX4_N_AUX + IOEXT_PX4_N_U, 2);
        if (status == IOEXT_OK) {
            compare("mirror", k, ctx.mirror, want + 16 + 3 * IOEXT_PX4_N_AUX + IOEXT_PX4_N_U,
                    IOEXT_PX4_N_MIRROR);
            if (!isnan(motor[0]) && r[0] > 0.1 && fabs(ctx.f3 - motor[0]) > f3_err)
                f3_err = fabs(ctx.f3 - motor[0]);
            if (fabs(motor[0]) > weight) weight = fabs(motor[0]);
        }
    }
    free(data);
    if (hand_worked()) ++mismatches;
    digits = worst_normwise > 0 ? -log10(worst_normwise) : 17.0;
    printf("ioext_px4_test: exact loop, %ld records, %ld mismatches, agreement with the Python loop "
           "%.1f digits (largest deviation %.3g of the vector's size, tolerance %g); %.2f us per "
           "ioext_px4_step (mean of %ld); motor-model f3 within %.3g N of the simulated motor after "
           "0.1 s (%.2g of its largest %.4g N)\n", n, mismatches, digits, worst_normwise,
           IOEXT_PX4_TEST_TOL, steps ? 1e6 * seconds / (double)steps : 0.0, steps, f3_err,
           weight > 0 ? f3_err / weight : 0.0, weight);
    return mismatches ? 1 : 0;
}
