/* ioext_px4_test.c -- the PX4 adapter against px4_vectors.bin (ioext_pin/export/px4_vectors.py):
 * PX4's estimates logged on a simulated PX4 flight (@{source}) and the Python adapter's outputs on them.
 * Exit 0 only if every status matches, every output (setpoint, auxiliary commands, thrust estimate,
 * legacy state) matches to IOEXT_PX4_TEST_TOL relative to the size of its vector, position is NaN,
 * and the hand-worked frame case holds: NED (2, 1, -3) is ENU (1, 2, 3), q = 1 (nose north) is
 * ENU yaw pi/2, FRD rate (1, 2, 3) is FLU (1, -2, -3). Also printed: the motor model's f3 against the
 * simulated motor after the first 0.1 s. Usage: ioext_px4_test [px4_vectors.bin] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ioext_px4.h"
#include "ioext_px4_records.h"

#ifndef IOEXT_PX4_TEST_TOL
#define IOEXT_PX4_TEST_TOL 1e-12
#endif
#define N_EST (14 + 2 * IOEXT_PX4_N_AUX)
#define N_OUT (14 + 2 * IOEXT_PX4_N_AUX + 2 + IOEXT_N_X)
#define RECORD (2 + N_EST + IOEXT_N_YD + 1 + N_OUT + 2)

#define IOEXT_COMPARE_TOL IOEXT_PX4_TEST_TOL
#include "ioext_compare.h"

/* NED (2, 1, -3), level with the nose north (q = 1), FRD rate (1, 2, 3), hover thrust set-point */
static const double hand_estimate[N_EST] = {2, 1, -3, 2, 1, -3, 1, 0, 0, 0, 1, 2, 3,
                                            -IOEXT_PX4_HOVER_THRUST};

static int hand_worked(void) {
    static ioext_px4_ctx c;
    ioext_px4_estimates in;
    ioext_px4_setpoint sp;
    double yd[IOEXT_N_YD] = {0.0}, aux[IOEXT_ALLOC(IOEXT_PX4_N_AUX)], rate[IOEXT_ALLOC(IOEXT_PX4_N_AUX)];
    int i, bad = 0;
    ioext_px4_unflatten(&in, hand_estimate);
    ioext_px4_init(&c);
    ioext_px4_step(&c, 0.0, &in, yd, 0.004, &sp, aux, rate);
    {
        const double want[12] = {1, 2, 3, 1, 2, 3, 0, 0, 1.57079632679489661923, 1, -2, -3};
        const int at[12] = {IOEXT_X_PX, IOEXT_X_PY, IOEXT_X_PZ, IOEXT_X_VX, IOEXT_X_VY, IOEXT_X_VZ,
                            IOEXT_X_PHI, IOEXT_X_THETA, IOEXT_X_PSI, IOEXT_X_WX, IOEXT_X_WY, IOEXT_X_WZ};
        for (i = 0; i < 12; ++i)
            if (!(fabs(c.x[at[i]] - want[i]) <= 1e-15 * 4)) {
                fprintf(stderr, "hand-worked frames: x[%d] = %.17g, expected %.17g\n", at[i],
                        c.x[at[i]], want[i]);
                bad = 1;
            }
        if (!(fabs(c.x[IOEXT_X_F3] - IOEXT_PX4_HOVER_THRUST * IOEXT_PX4_THRUST_SCALE) <= 1e-12 * c.x[IOEXT_X_F3])) {
            fprintf(stderr, "hand-worked thrust: f3 = %.17g\n", c.x[IOEXT_X_F3]);
            bad = 1;
        }
    }
    return bad;
}

int main(int argc, char **argv) {
    static ioext_px4_ctx ctx;
    const char *path = argc > 1 ? argv[1] : "px4_vectors.bin";
    const double sizes[4] = {N_EST, IOEXT_N_YD, IOEXT_PX4_N_AUX, IOEXT_N_X};
    double *data, out[N_OUT], f3_err = 0.0, weight = 0.0;
    long n, k;
    int j;
    data = read_records(path, "IOEXTP01", sizes, 6, RECORD, &n);
    if (data == NULL) return 2;
    ioext_px4_init(&ctx);
    for (k = 0; k < n; ++k) {
        const double *r = data + k * RECORD, *est = r + 2, *yd = r + 2 + N_EST;
        const double *want = r + 3 + N_EST + IOEXT_N_YD, *motor = want + N_OUT;
        int want_status = (int)r[2 + N_EST + IOEXT_N_YD], status;
        ioext_px4_estimates in;
        ioext_px4_setpoint sp;
        ioext_px4_unflatten(&in, est);
        status = ioext_px4_step(&ctx, r[0], &in, yd, r[1], &sp, out + 14, out + 14 + IOEXT_PX4_N_AUX);
        if (status != want_status) {
            if (mismatches < 10)
                fprintf(stderr, "record %ld: status %d, expected %d\n", k, status, want_status);
            ++mismatches;
        }
        for (j = 0; j < 3; ++j) {
            if (!isnan(sp.position[j])) ++mismatches;
            out[3 + j] = sp.velocity[j];
            out[6 + j] = sp.acceleration[j];
            out[9 + j] = sp.jerk[j];
        }
        out[12] = sp.yaw;
        out[13] = sp.yawspeed;
        out[14 + 2 * IOEXT_PX4_N_AUX] = ctx.f3;
        out[15 + 2 * IOEXT_PX4_N_AUX] = ctx.df3;
        compare("setpoint", k, out + 3, want + 3, 11);
        compare("aux", k, out + 14, want + 14, 2 * IOEXT_PX4_N_AUX);
        compare("f3/df3", k, out + 14 + 2 * IOEXT_PX4_N_AUX, want + 14 + 2 * IOEXT_PX4_N_AUX, 2);
        if (status == IOEXT_OK) {
            compare("x", k, ctx.x, want + 16 + 2 * IOEXT_PX4_N_AUX, IOEXT_N_X);
            if (r[0] > 0.1 && !isnan(motor[0]) && fabs(ctx.f3 - motor[0]) > f3_err)
                f3_err = fabs(ctx.f3 - motor[0]);
            if (fabs(motor[0]) > weight) weight = fabs(motor[0]);
        }
    }
    free(data);
    if (hand_worked()) ++mismatches;
    printf("ioext_px4_test: %ld records, %ld mismatches, largest deviation %.3g of the vector's size "
           "(tolerance %g); motor-model f3 within %.3g N of the simulated motor after 0.1 s (%.2g of "
           "its largest %.4g N)\n", n, mismatches, worst_normwise, IOEXT_PX4_TEST_TOL, f3_err,
           weight > 0 ? f3_err / weight : 0.0, weight);
    return mismatches ? 1 : 0;
}
