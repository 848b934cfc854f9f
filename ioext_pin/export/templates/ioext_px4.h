/* ioext_px4.h -- PX4 offboard adapter of the outer loop for @{problem} (`ioext export --target
 * px4`, ioext-pin @{version}, from @{platform}). Plain C99 over ioext.h; the reference is
 * ioext_pin/export/px4_adapter.py, checked by `make test` on a simulated PX4 flight.
 *
 * Inputs, PX4 v1.15.2 uORB (NED world, FRD body): vehicle_local_position x,y,z / vx,vy,vz,
 * vehicle_attitude.q (w,x,y,z; FRD body to NED), vehicle_angular_velocity.xyz, the last
 * vehicle_thrust_setpoint.xyz[2] (normalised, negative up), the auxiliary rotors' last
 * commands. Output: trajectory_setpoint (position NaN, velocity, acceleration, jerk, yaw,
 * yawspeed) and the auxiliary rotors' next commands.
 * Collective thrust f3 and its rate, which PX4 does not estimate: a critically damped
 * second-order motor model, time constant IOEXT_PX4_TAU, of f3_c = -thrust_z IOEXT_PX4_THRUST_SCALE
 * (= m g / MPC_THR_HOVER), the command held at the mean of the last two set-points.
 */
#ifndef IOEXT_PX4_H
#define IOEXT_PX4_H

#include "ioext.h"

#ifdef __cplusplus
extern "C" {
#endif

#define IOEXT_PX4_N_AUX @{n_aux}              /* auxiliary rotors */
#define IOEXT_PX4_TAU @{tau}                  /* motor time constant (s) */
#define IOEXT_PX4_THRUST_SCALE @{thrust_scale} /* N per unit normalised thrust */
#define IOEXT_PX4_HOVER_THRUST @{hover_thrust} /* MPC_THR_HOVER used for the scale */

/* auxiliary rotors (index in aux_thrust / aux_rate) */
@{aux_layout}
/* legacy state built by the adapter: positions in x[IOEXT_N_X] (ioext.h's IOEXT_X_*) */
@{state_map}

#include "ioext_px4_io.h"  /* ioext_px4_estimates, ioext_px4_setpoint */

typedef struct {
    ioext_ctx law;              /* the outer loop's context */
    double f3, df3;             /* motor-model estimate (N, N/s) */
    double thrust_z;            /* set-point of the previous step */
    double t_last;              /* time of the previous step (s) */
    int started;                /* 1 after the first valid estimate */
    double x[IOEXT_N_X];        /* state of the last step (layout IOEXT_X_*) */
    double refs[IOEXT_N_REFS];  /* the law's reference slots of the last step (ENU) */
    double u2[IOEXT_N_U2];      /* the law's auxiliary inputs d2f (N/s^2) */
} ioext_px4_ctx;

/* Reset c (ioext_init of the law, no motor-model state). */
void ioext_px4_init(ioext_px4_ctx *c);

/* One offboard step at time t (s): estimates in, yd the law's desired slots (IOEXT_YD_*, ENU/FLU),
 * dt (s) the time until the next step. Writes sp and the auxiliary rotors' commands for the
 * next step (aux_thrust N, aux_rate N/s). Returns IOEXT_OK or an error code (ioext.h): EARG
 * (t or dt not finite, dt < 0, t before the previous step, NULL), ENONFINITE (an estimate not
 * finite; the motor model untouched), ESINGULAR; on an error sp is the law's safe command and
 * the auxiliary thrusts are held (rates 0; 0 when the inputs are not finite). */
int ioext_px4_step(ioext_px4_ctx *c, double t, const ioext_px4_estimates *in,
                   const double yd[IOEXT_N_YD], double dt, ioext_px4_setpoint *sp,
                   double aux_thrust[IOEXT_ALLOC(IOEXT_PX4_N_AUX)],
                   double aux_rate[IOEXT_ALLOC(IOEXT_PX4_N_AUX)]);

#ifdef __cplusplus
}
#endif
#endif /* IOEXT_PX4_H */
