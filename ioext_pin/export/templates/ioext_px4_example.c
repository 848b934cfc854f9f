#include <math.h>
#include "ioext_px4.h"

static ioext_px4_ctx ctx;                 /* once: ioext_px4_init(&ctx); */

/* every @{example_period} (@{rate} Hz), t in s, with the newest uORB copies lpos, att, rate, thr;
 * yd: the desired slots @{yd_macro}* (ENU/FLU) */
int offboard_step(double t, const struct vehicle_local_position_s *lpos,
                  const struct vehicle_attitude_s *att,
                  const struct vehicle_angular_velocity_s *rate,
                  const struct vehicle_thrust_setpoint_s *thr,
                  const double yd[@{n_yd_macro}], struct trajectory_setpoint_s *out) {
    static double aux_thrust[IOEXT_ALLOC(IOEXT_PX4_N_AUX)], aux_rate[IOEXT_ALLOC(IOEXT_PX4_N_AUX)];
    ioext_px4_estimates in;
    ioext_px4_setpoint sp;
    int i, status;
    in.position[0] = lpos->x;  in.position[1] = lpos->y;  in.position[2] = lpos->z;
    in.velocity[0] = lpos->vx; in.velocity[1] = lpos->vy; in.velocity[2] = lpos->vz;
    for (i = 0; i < 4; ++i) in.q[i] = att->q[i];
    for (i = 0; i < 3; ++i) in.angular_velocity[i] = rate->xyz[i];
    in.thrust_z = thr->xyz[2];
    for (i = 0; i < IOEXT_PX4_N_AUX; ++i) {      /* the commands sent last time */
        in.aux_thrust[i] = aux_thrust[i];
        in.aux_rate[i] = aux_rate[i];
    }
    status = ioext_px4_step(&ctx, t, &in, yd, @{example_dt}, &sp, aux_thrust, aux_rate);
    for (i = 0; i < 3; ++i) {
        out->position[i] = NAN;
        out->velocity[i] = (float)sp.velocity[i];
        out->acceleration[i] = (float)sp.acceleration[i];
        out->jerk[i] = (float)sp.jerk[i];  /* @{jerk_note} */
    }
    out->yaw = (float)sp.yaw;
    out->yawspeed = (float)sp.yawspeed;
    /* publish out on trajectory_setpoint (OffboardControlMode: velocity = acceleration = true)
     * and aux_thrust[i] (N) to auxiliary rotor i; @{status_note} */
    return status;
}
