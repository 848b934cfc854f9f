/* ioext_example.c -- the outer loop in a 1 kHz loop (the example of README.md).
 * Build and run: make example (or cc -std=c99 -O2 ioext_example.c libioext.a -lm). */
#define _POSIX_C_SOURCE 200112L
#include <stdio.h>
#include <time.h>

#include "ioext.h"

#define PERIOD_NS 1000000L /* 1 kHz */
#define STEPS 200

/* Replace with your state estimate (layout IOEXT_X_*); here a fixed state of Scenario 1. */
static void read_state(double x[IOEXT_N_X]) {
    static const double x0[IOEXT_N_X] = {@{example_state}};
    int i;
    for (i = 0; i < IOEXT_N_X; ++i) x[i] = x0[i];
}

/* Replace with your reference generator (layout IOEXT_YD_*): here hover (every slot 0). */
static void read_desired(double t, double yd[IOEXT_N_YD]) {
    int i;
    (void)t;
    for (i = 0; i < IOEXT_N_YD; ++i) yd[i] = 0.0;
}

int main(void) {
    static ioext_ctx ctx; /* static or on the stack: no heap */
    double x[IOEXT_N_X], yd[IOEXT_N_YD], refs[IOEXT_N_REFS], u2[IOEXT_N_U2];
    struct timespec next;
    int k, failures = 0;
    ioext_init(&ctx);
    clock_gettime(CLOCK_MONOTONIC, &next);
    for (k = 0; k < STEPS; ++k) {
        double t = k * 1e-3;
        read_state(x);
        read_desired(t, yd);
        if (ioext_step(&ctx, t, x, yd, 1e-3, refs, u2) != IOEXT_OK)
            ++failures; /* refs/u2 hold the safe command: still send them */
        /* send refs to the internal controller's reference slots, u2 to the auxiliary rotors */
        next.tv_nsec += PERIOD_NS;
        if (next.tv_nsec >= 1000000000L) { next.tv_nsec -= 1000000000L; ++next.tv_sec; }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
    }
    printf("%d steps, %d invalid; last refs[0] = %g, u2[0] = %g, cond = %g\n", STEPS, failures,
           refs[0], u2[0], ctx.cond);
    return failures == 0 ? 0 : 1;
}
