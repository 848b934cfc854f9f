"""PX4 v1.15.2's controller stages against values worked by hand from PX4's source.

Every expected number below is computed in the test from the formula of the PX4 file the
stage transcribes (PositionControl.cpp, ControlMath.cpp, AttitudeControl.cpp, rate_control.cpp,
LowPassFilter2p.hpp, AlphaFilter.hpp, BlockDerivative.cpp, ControlAllocationPseudoInverse.cpp,
ControlAllocationSequentialDesaturation.cpp), written out for the specific case, or from a
property the stage must have (a Butterworth's -3 dB at its cutoff), not by re-running the
stage.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.px4.parameters import DEFAULTS, SOURCES, Px4Parameters
from ioext_pin.px4.stages import (
    ONE_G,
    AlphaFilter,
    Derivative,
    LowPass2p,
    VelocityLimits,
    acceleration_control,
    allocate,
    attitude_control,
    constrain_velocity_setpoint,
    limit_tilt,
    mix_matrix,
    quat_dcm,
    quat_multiply,
    rate_control,
    thrust_to_attitude,
    velocity_control,
)

LIM = VelocityLimits(xy=12.0, up=3.0, down=1.5, tilt=math.radians(45.0), thr_min=0.12,
                     thr_max=1.0, xy_margin=0.3, hover=0.5)
GAINS = np.array([[1.8, 1.8, 4.0], [0.4, 0.4, 2.0], [0.2, 0.2, 0.0]])     # P, I, D defaults


def test_defaults_are_the_release_files_values() -> None:
    """A few defaults as read in the v1.15.2 files (PARAM_DEFINE_FLOAT lines), and the files."""
    assert (DEFAULTS["MPC_XY_VEL_P_ACC"], DEFAULTS["MPC_Z_VEL_I_ACC"], DEFAULTS["MC_ROLLRATE_P"],
            DEFAULTS["MPC_THR_HOVER"], DEFAULTS["MC_YAW_WEIGHT"], DEFAULTS["IMU_GYRO_RATEMAX"],
            DEFAULTS["MC_ROLLRATE_D"], DEFAULTS["MPC_TILTMAX_AIR"]) == (
        1.8, 2.0, 0.15, 0.5, 0.4, 400.0, 0.003, 45.0)
    assert SOURCES["MC_ROLLRATE_P"] == "src/modules/mc_rate_control/mc_rate_control_params.c"


def test_parameters_reject_bad_values() -> None:
    with pytest.raises(ConfigError, match="unknown PX4 parameter"):
        Px4Parameters.from_mapping({"MPC_XY_VEL_P": 1.0}, "test")
    with pytest.raises(ConfigError, match="MPC_THR_HOVER"):
        Px4Parameters.from_mapping({"MPC_THR_HOVER": 1.2}, "test")
    with pytest.raises(ConfigError, match="must be a number"):
        Px4Parameters.from_mapping({"MC_ROLL_P": "6"}, "test")
    with pytest.raises(ConfigError, match="IMU_DGYRO_CUTOFF"):
        Px4Parameters.from_mapping({"IMU_DGYRO_CUTOFF": 250.0}, "test")
    log = Px4Parameters.from_mapping({"MC_ROLL_P": 7.0, "SYS_AUTOSTART": 4001}, "log",
                                     strict=False)
    assert log.changed() == {"MC_ROLL_P": 7.0}


def test_limit_tilt_rotates_to_the_limit() -> None:
    """45 deg tilt limited to 30 deg: ``cos 30 z + sin 30 (rejection unit)``."""
    body = np.array([1.0, 0.0, 1.0]) / math.sqrt(2.0)
    out = limit_tilt(body, np.array([0.0, 0.0, 1.0]), math.radians(30.0))
    assert out == pytest.approx([0.5, 0.0, math.sqrt(3.0) / 2.0], abs=1e-12)
    assert limit_tilt(body, np.array([0.0, 0.0, 1.0]), math.radians(60.0)) == pytest.approx(body)


def test_acceleration_control_hover_and_tilted() -> None:
    """``thrust = body_z (a_z h / g - h) / cos``: zero acceleration -> ``(0, 0, -h)``; one g
    north at the 45 deg limit -> ``(h, 0, -h)``; at a 30 deg limit -> ``h (tan 30, 0, -1)``."""
    assert acceleration_control(np.zeros(3), LIM) == pytest.approx([0.0, 0.0, -0.5])
    north = np.array([ONE_G, 0.0, 0.0])
    assert acceleration_control(north, LIM) == pytest.approx([0.5, 0.0, -0.5])
    tilt30 = VelocityLimits(**{**LIM.__dict__, "tilt": math.radians(30.0)})
    assert acceleration_control(north, tilt30) == pytest.approx(
        [0.5 * math.tan(math.radians(30.0)), 0.0, -0.5])


def test_velocity_pid_unsaturated() -> None:
    """1 m/s north error: ``a = 1.8``, thrust ``(h a / g, 0, -h)``, integral ``+= 1 * 0.4 dt``;
    the acceleration feed-forward adds to the PID; the D term acts on the velocity derivative."""
    thr, acc, integral = velocity_control(np.array([1.0, 0, 0]), np.zeros(3), np.zeros(3),
                                          np.zeros(3), np.zeros(3), 0.01, GAINS, LIM)
    assert acc == pytest.approx([1.8, 0, 0])
    assert thr == pytest.approx([0.5 * 1.8 / ONE_G, 0.0, -0.5])
    assert integral == pytest.approx([0.004, 0.0, 0.0])
    _, acc, _ = velocity_control(np.zeros(3), np.array([0.0, 2.0, -1.0]), np.zeros(3),
                                 np.array([0.0, 1.0, 0.0]), np.array([0.1, 0.0, 0.0]), 0.01,
                                 GAINS, LIM)
    assert acc == pytest.approx([0.1, 2.0 - 0.2, -1.0])


def test_velocity_horizontal_saturation_and_tracking_anti_windup() -> None:
    """20 m/s error: ``a = 36`` tilts beyond 45 deg -> thrust ``(h, 0, -h)``; the produced
    acceleration is ``h g / h = g``: the error fed to the integral is ``20 - (2 / 1.8)
    (36 - g)``."""
    thr, _, integral = velocity_control(np.array([20.0, 0, 0]), np.zeros(3), np.zeros(3),
                                        np.zeros(3), np.zeros(3), 0.01, GAINS, LIM)
    assert thr == pytest.approx([0.5, 0.0, -0.5])
    assert integral[0] == pytest.approx((20.0 - 2.0 / 1.8 * (36.0 - ONE_G)) * 0.4 * 0.01)


def test_velocity_vertical_saturation_freezes_the_integral() -> None:
    """5 m/s up (NED -5): ``a_z = -20``, collective ``-20 h / g - h < -1``: the integrator stops
    (vertical anti-windup) and the thrust is held at MPC_THR_MAX."""
    thr, _, integral = velocity_control(np.array([0.0, 0, -5.0]), np.zeros(3), np.zeros(3),
                                        np.zeros(3), np.array([0.0, 0.0, -0.3]), 0.01, GAINS,
                                        LIM)
    assert thr == pytest.approx([0.0, 0.0, -1.0])
    assert integral == pytest.approx([0.0, 0.0, -0.3])


def test_velocity_setpoint_limits() -> None:
    out = constrain_velocity_setpoint(np.array([9.0, 12.0, -5.0]), LIM)
    assert out == pytest.approx([9.0 * 12.0 / 15.0, 12.0 * 12.0 / 15.0, -3.0])
    assert constrain_velocity_setpoint(np.array([1.0, 1.0, 4.0]), LIM)[2] == 1.5


def test_thrust_to_attitude_pitch_forward() -> None:
    """Thrust ``(0.5, 0, -0.5)`` (north and up) with yaw 0: nose down 45 deg, ``q = (cos 22.5,
    0, -sin 22.5, 0)``; with yaw 90 deg the same tilt turned east: ``q = q_z(90) q_y(-45)``."""
    q, norm = thrust_to_attitude(np.array([0.5, 0.0, -0.5]), 0.0)
    c, s = math.cos(math.radians(22.5)), math.sin(math.radians(22.5))
    assert norm == pytest.approx(math.sqrt(0.5))
    assert q * np.sign(q[0]) == pytest.approx([c, 0.0, -s, 0.0])
    q, _ = thrust_to_attitude(np.array([0.0, 0.5, -0.5]), math.pi / 2)
    expected = quat_multiply(np.array([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)]),
                             np.array([c, 0.0, -s, 0.0]))
    assert q * np.sign(q[0]) == pytest.approx(expected)


def _axis_quat(axis: int, angle: float) -> np.ndarray:
    q = np.zeros(4)
    q[0], q[1 + axis] = math.cos(angle / 2), math.sin(angle / 2)
    return q


def test_attitude_p_roll_and_weighted_yaw() -> None:
    """Roll 0.1 rad: ``2 sin(0.05) MC_ROLL_P``. Yaw 0.2 rad: the yaw rotation is scaled by the
    weight, ``2 sin(0.4 * 0.1) MC_YAW_P / 0.4``. Yaw speed feed-forward about world z at level
    attitude passes through; the roll rate is limited to MC_ROLLRATE_MAX."""
    gains, limit = np.array([6.5, 6.5, 2.8]), np.radians([220.0, 220.0, 200.0])
    one = np.array([1.0, 0, 0, 0])
    rates = attitude_control(one, _axis_quat(0, 0.1), 0.0, gains, 0.4, limit)
    assert rates == pytest.approx([2 * math.sin(0.05) * 6.5, 0.0, 0.0], abs=1e-12)
    rates = attitude_control(one, _axis_quat(2, 0.2), 0.0, gains, 0.4, limit)
    assert rates == pytest.approx([0.0, 0.0, 2 * math.sin(0.04) * 2.8 / 0.4], abs=1e-12)
    assert attitude_control(one, one, 0.5, gains, 0.4, limit) == pytest.approx([0, 0, 0.5])
    big = attitude_control(one, _axis_quat(0, 2.0), 0.0, gains, 0.4, limit)
    assert big[0] == pytest.approx(math.radians(220.0))


def test_attitude_p_yaw_feed_forward_in_body_frame() -> None:
    """Rolled 90 deg, world z is body -y: the yaw speed appears on the body y axis."""
    q = _axis_quat(0, math.pi / 2)
    rates = attitude_control(q, q, 0.3, np.array([6.5, 6.5, 2.8]), 0.4, np.full(3, 10.0))
    assert rates == pytest.approx(quat_dcm(q).T @ np.array([0, 0, 0.3]))
    assert rates == pytest.approx([0.0, 0.3, 0.0], abs=1e-12)


def test_rate_pid_feed_forward_and_integral() -> None:
    """``tau = P e + i - D dw + FF w_sp``; ``i += (1 - (e / 400 deg/s)^2) I e dt``; limited;
    frozen in the saturated direction."""
    gains = np.array([[0.15, 0.15, 0.2], [0.2, 0.2, 0.1], [0.003, 0.003, 0.0],
                      [0.1, 0.0, 0.0]])
    lim, no = np.full(3, 0.3), np.zeros(3, bool)
    torque, integral = rate_control(np.zeros(3), np.array([1.0, 0, 0]), np.array([0.0, 2.0, 0]),
                                    np.zeros(3), 0.0025, gains, lim, no, no)
    assert torque == pytest.approx([0.15 + 0.1, -0.006, 0.0])
    factor = 1.0 - (1.0 / math.radians(400.0)) ** 2
    assert integral == pytest.approx([factor * 0.2 * 0.0025, 0.0, 0.0])
    _, integral = rate_control(np.zeros(3), np.array([1.0, 0, 0]), np.zeros(3),
                               np.array([0.3, 0, 0]), 0.0025, gains, lim, no, no)
    assert integral[0] == 0.3
    _, integral = rate_control(np.zeros(3), np.array([1.0, -1.0, 0]), np.zeros(3), np.zeros(3),
                               0.0025, gains, lim, np.array([True, True, False]), no)
    assert integral[0] == 0.0 and integral[1] < 0.0


def test_gyro_low_pass_is_butterworth() -> None:
    """At 400 Hz / 40 Hz: unit DC gain and ``|H| = 1 / sqrt 2`` at the cutoff (the bilinear
    Butterworth with pre-warping), from the coefficients; a reset filter holds its value."""
    lp = LowPass2p(400.0, 40.0, n=1)
    b0, b1, b2 = lp.b
    a1, a2 = lp.a
    z = np.exp(-1j * 2 * math.pi * 40.0 / 400.0)
    H = (b0 + b1 * z + b2 * z * z) / (1 + a1 * z + a2 * z * z)
    assert abs(H) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    assert (b0 + b1 + b2) / (1 + a1 + a2) == pytest.approx(1.0, rel=1e-12)
    assert lp.reset(np.array([2.0])) == pytest.approx([2.0])
    assert lp.apply(np.array([2.0])) == pytest.approx([2.0])
    off = LowPass2p(400.0, 0.0, n=1)
    assert off.apply(np.array([3.0])) == pytest.approx([3.0])


def test_derivative_filters() -> None:
    """AlphaFilter at 400 Hz / 30 Hz: ``alpha = dt / (dt + 1 / (2 pi 30))``; BlockDerivative
    (5 Hz, dt 0.01): 0 first, then ``a (1 - 0) / dt`` with ``a = b / (1 + b)``, ``b = 2 pi 5
    dt``."""
    f = AlphaFilter(400.0, 30.0, n=1)
    alpha = 0.0025 / (0.0025 + 1 / (2 * math.pi * 30.0))
    assert f.update(np.array([1.0])) == pytest.approx([alpha])
    d = Derivative(5.0, n=1)
    assert d.update(np.array([0.0]), 0.01) == pytest.approx([0.0])
    b = 2 * math.pi * 5.0 * 0.01
    assert d.update(np.array([1.0]), 0.01) == pytest.approx([b / (1 + b) * 100.0])


def _x_quad() -> np.ndarray:
    """A symmetric X quad in PX4's effectiveness form (FRD, per unit command): rotors at
    ``(+-l, +-l)``, thrust ``c`` up (-z), reaction torque ``-+ c k`` about z."""
    c, k, l = 12.0, 0.016, 0.162635
    pos = [(l, l), (-l, -l), (l, -l), (-l, l)]      # FRD x, y
    spin = [1, 1, -1, -1]
    E = np.zeros((6, 4))
    for i, ((x, y), s) in enumerate(zip(pos, spin)):
        axis = np.array([0.0, 0.0, -1.0])
        E[:3, i] = c * np.cross([x, y, 0.0], axis) - c * k * s * axis
        E[3:, i] = c * axis
    return E


def test_mix_normalization_of_an_x_quad() -> None:
    """For a symmetric X quad the normalized roll and pitch columns are ``+-1 / sqrt 2``, yaw
    ``+-1``, thrust ``-1`` (``ControlAllocationPseudoInverse`` scales)."""
    mix, _ = mix_matrix(_x_quad())
    assert np.abs(mix[:, 0]) == pytest.approx(np.full(4, 1 / math.sqrt(2)))
    assert np.abs(mix[:, 1]) == pytest.approx(np.full(4, 1 / math.sqrt(2)))
    assert np.abs(mix[:, 2]) == pytest.approx(np.ones(4))
    assert mix[:, 5] == pytest.approx(-np.ones(4))


def test_allocation_desaturates_by_reducing_thrust() -> None:
    """Hover 0.5 and roll 0.1: ``u = 0.5 +- 0.1 / sqrt 2``. Thrust 1 with roll 0.4: the high
    side exceeds 1 by ``0.4 / sqrt 2``; airmode off lowers every motor by that amount (roll kept,
    thrust given up)."""
    mix, _ = mix_matrix(_x_quad())
    u = allocate(mix, np.array([0.1, 0, 0, 0, 0, -0.5]))
    assert np.sort(u) == pytest.approx([0.5 - 0.1 / math.sqrt(2)] * 2
                                       + [0.5 + 0.1 / math.sqrt(2)] * 2)
    u = allocate(mix, np.array([0.4, 0, 0, 0, 0, -1.0]))
    assert np.sort(u) == pytest.approx([1.0 - 0.8 / math.sqrt(2)] * 2 + [1.0] * 2)
    roll = _x_quad()[0] @ u
    assert roll == pytest.approx(_x_quad()[0] @ (mix[:, 0] * 0.4))


def test_yaw_weight_one_is_the_full_quaternion_error() -> None:
    """With MC_YAW_WEIGHT = 1 the reduced/mixed construction gives back ``q_d`` itself: the
    rate setpoint is ``2 sign(w) imag(q^-1 q_d) K`` (the plain quaternion P law), for a
    combined roll-pitch-yaw error."""
    q = quat_multiply(_axis_quat(2, 0.3), _axis_quat(0, 0.2))
    q_d = quat_multiply(_axis_quat(2, -0.4), quat_multiply(_axis_quat(1, 0.25),
                                                           _axis_quat(0, -0.1)))
    gains = np.array([6.5, 6.5, 2.8])
    qe = quat_multiply(np.array([q[0], -q[1], -q[2], -q[3]]), q_d)
    expected = 2.0 * np.sign(qe[0]) * qe[1:] * gains
    rates = attitude_control(q, q_d, 0.0, gains, 1.0, np.full(3, 100.0))
    assert rates == pytest.approx(expected, abs=1e-12)


def test_airframe_effectiveness_is_pxs_rotor_formula() -> None:
    """The quad_io's legacy rotors as PX4's ``ActuatorEffectivenessRotors`` builds them from
    CA_ROTORn_P* (FRD position about the CoM), axis (0, 0, -1), CT = thrust_max and KM =
    spin * drag ratio (positive counter-clockwise): ``moment = CT p x a - CT KM a``, ``thrust =
    CT a``."""
    from ioext_pin.platforms.model import load_platform
    from ioext_pin.px4.loop import Airframe
    from ioext_pin.sim import load_scenario

    platform = load_platform(load_scenario("scenario1", []).platform_path)
    com = np.array(platform.model.inertias[1].lever)
    E = np.zeros((6, len(platform.legacy_rotors)))
    for i, r in enumerate(platform.legacy_rotors):
        p = (np.asarray(r.position) - com) * [1.0, -1.0, -1.0]
        a = np.asarray(r.axis) * [1.0, -1.0, -1.0]
        ct, km = r.thrust_max, r.spin * r.drag_torque_per_thrust
        E[:3, i] = ct * np.cross(p, a) - ct * km * a
        E[3:, i] = ct * a
    assert Airframe.from_platform(platform).effectiveness == pytest.approx(E, abs=1e-12)


def test_hover_thrust_update_keeps_the_thrust() -> None:
    """``updateHoverThrust`` (PositionControl.cpp): 0.5 -> 0.4 at a zero acceleration set-point
    moves the integral by ``-g 0.5 / 0.4 + g = -g / 4``, and the collective ``a_z h / g - h``
    with the corrected integral is the same -0.5."""
    from ioext_pin.px4.hover_thrust import hover_thrust_update

    h, integral = hover_thrust_update(0.0, 0.0, 0.5, 0.4)
    assert h == 0.4 and integral == pytest.approx(-ONE_G / 4.0)
    assert integral * h / ONE_G - h == pytest.approx(0.0 * 0.5 / ONE_G - 0.5)
    assert hover_thrust_update(0.0, 0.0, 0.5, 0.95)[0] == 0.9


def test_hover_thrust_ekf_one_step_by_hand() -> None:
    """One ``fuseAccZ`` at h = 0.5, P = 0.1^2 (+ predict), R = 5, T = 0.5, a = 0.1 m/s^2:
    ``H = -g T / h^2``, ``S = H P H + R``, ``K = P H / S``, ``h + K (a - (g T / h - g))``."""
    from ioext_pin.px4.hover_thrust import HoverThrustEstimator

    est = HoverThrustEstimator(Px4Parameters.defaults())
    est.update(0.0, 0.01, 0.1, 0.5, (0.0, 0.0, 0.0))
    P = 0.01 + 0.0036 ** 2 * 0.01 ** 2
    H = -ONE_G * 0.5 / 0.25
    K = P * H / (H * P * H + 5.0)
    assert est.h == pytest.approx(0.5 + K * 0.1, rel=1e-12)
    assert est.var == pytest.approx((1 - K * H) * P, rel=1e-12)


def test_hover_thrust_ekf_converges_and_becomes_valid() -> None:
    """Accelerations of a vehicle hovering at 0.46 under a thrust that varies around it: the
    estimate (starting at MPC_THR_HOVER = 0.5) reaches 0.46 and is valid only 2 s after its
    variance fell below 1e-3."""
    from ioext_pin.px4.hover_thrust import HoverThrustEstimator

    est = HoverThrustEstimator(Px4Parameters.defaults())
    first_ok = None
    for k in range(3000):
        t = 0.01 * k
        thrust = 0.46 + 0.03 * math.sin(0.7 * t)
        est.update(t, 0.01, ONE_G * thrust / 0.46 - ONE_G, thrust, (0.0, 0.0, 0.0))
        if first_ok is None and est.var < 1e-3:
            first_ok = t
        if est.valid:
            assert first_ok is not None and t - first_ok >= 2.0 - 1e-9
    assert est.valid and est.h == pytest.approx(0.46, abs=1e-3)


# ---- cases of PX4's own unit tests (v1.15.2), the expected values recomputed by hand here ----

BASIC = VelocityLimits(xy=1.0, up=1.0, down=1.0, tilt=1.0, thr_min=0.1, thr_max=0.9,
                       xy_margin=0.3, hover=0.5)          # PositionControlBasicTest's set-up
BASIC_GAINS = np.full((3, 3), 20.0)


NO_FF = np.full(3, np.nan)


def _basic(vel_sp: np.ndarray, acc_ff: np.ndarray = NO_FF) -> np.ndarray:
    """One ``update(0.1)`` of PositionControlBasicTest with position gains 1 at the origin,
    at rest (velocity mode: the position error times 1 is the velocity set-point)."""
    vel_sp = constrain_velocity_setpoint(vel_sp, BASIC)
    thr, _, _ = velocity_control(vel_sp, acc_ff, np.zeros(3), np.zeros(3), np.zeros(3), 0.1,
                                 BASIC_GAINS, BASIC)
    return thr


def test_px4_case_max_thrust_limit() -> None:
    """PositionControlTest ``PositionControlMaxThrustLimit``: (10, 10, -10) saturates both
    ways; ``|T| = 0.9``, ``T_xy = 0.3 / sqrt 2`` each (the margin), ``T_z = -sqrt(0.9^2 - 0.3^2)``,
    roll ``asin((0.3 / sqrt 2) / 0.9)``."""
    thr = _basic(np.array([10.0, 10.0, -10.0]))
    assert np.linalg.norm(thr) == pytest.approx(0.9)
    assert thr == pytest.approx([0.3 / math.sqrt(2), 0.3 / math.sqrt(2),
                                 -math.sqrt(0.81 - 0.09)])
    q, norm = thrust_to_attitude(thr, 0.0)
    R = quat_dcm(q)
    roll = math.atan2(R[2, 1], R[2, 2])
    assert norm == pytest.approx(0.9) and roll == pytest.approx(math.asin(0.3 / math.sqrt(2) / 0.9))


def test_px4_case_min_thrust_limit() -> None:
    """``PositionControlMinThrustLimit``: (10, 0, 10) (down): ``|T| = MPC_THR_MIN = 0.1`` and
    pitch -1 rad (the tilt limit)."""
    thr = _basic(np.array([10.0, 0.0, 10.0]))
    assert np.linalg.norm(thr) == pytest.approx(0.1)
    q, _ = thrust_to_attitude(thr, 0.0)
    R = quat_dcm(q)
    assert math.asin(-R[2, 0]) == pytest.approx(-1.0)


def test_px4_case_idle_thrust_input() -> None:
    """``IdleThrustInput``: only an acceleration set-point (0, 0, 100): thrust (0, 0, -0.1)."""
    thr = _basic(np.full(3, np.nan), np.array([0.0, 0.0, 100.0]))
    assert thr == pytest.approx([0.0, 0.0, -0.1])


def _axis_angle_quat(v: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(angle / 2)], v / angle * math.sin(angle / 2)])


def test_px4_case_attitude_convergence() -> None:
    """AttitudeControlTest ``AttitudeControlConvergence``: gains (0.5, 0.6, 0.3), yaw weight
    0.4; the state rotated each iteration by the rate set-point (as an axis-angle), negated to
    alternate antipodal quaternions, reaches the goal with a shrinking output within 100
    iterations, for all 64 pairs of PX4's eight attitudes."""
    from ioext_pin.px4.stages import _canonical

    attitudes = [np.array(q, float) for q in (
        (1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1),
        (0.698, 0.024, -0.681, -0.220), (-0.820, -0.313, 0.225, -0.423),
        (0.599, -0.172, 0.755, -0.204), (0.216, -0.662, 0.290, -0.656))]
    attitudes = [q / np.linalg.norm(q) for q in attitudes]
    gains, limit = np.array([0.5, 0.6, 0.3]), np.full(3, 100.0)
    for start in attitudes:
        for goal in attitudes:
            q, previous, left = start.copy(), math.inf, 100
            while left > 0:
                rates = attitude_control(q, goal, 0.0, gains, 0.4, limit)
                q = -quat_multiply(q, _axis_angle_quat(rates))
                if np.linalg.norm(rates) >= previous:
                    break
                previous = float(np.linalg.norm(rates))
                left -= 1
            assert left > 0
            assert _canonical(q) == pytest.approx(_canonical(goal), abs=1e-4)


@pytest.mark.parametrize("hover_true", [0.5, 0.72])
def test_px4_case_hover_thrust_ekf_static(hover_true: float) -> None:
    """zero_order_hover_thrust_ekf_test ``testStaticCase`` / ``testStaticConvergence``: the
    filter's own defaults (h = 0.5, P = 0.01, process 12.5e-6, bounds 0.1 .. 0.9: here
    MPC_THR_HOVER 0.5 with HTE_THR_RANGE 0.4 and HTE_HT_NOISE sqrt(12.5e-6)), 2 s of noiseless
    hover data at 50 Hz: the estimate within 1e-2 (1e-4 when it starts right) of the truth,
    its variance below 1e-3, the learned noise variance within 1 of its floor 1."""
    from ioext_pin.px4.hover_thrust import HoverThrustEstimator

    params = Px4Parameters.from_mapping({"HTE_THR_RANGE": 0.4,
                                         "HTE_HT_NOISE": math.sqrt(12.5e-6)}, "test")
    est = HoverThrustEstimator(params)
    for k in range(101):
        est.update(0.02 * k, 0.02, ONE_G * hover_true / hover_true - ONE_G, hover_true,
                   (0.0, 0.0, 0.0))
    assert est.h == pytest.approx(hover_true, abs=1e-4 if hover_true == 0.5 else 1e-2)
    assert est.var < 1e-3 and abs(est.acc_var - 1.0) <= 1.0


def test_px4_case_limit_tilt() -> None:
    """ControlMathTest ``LimitTilt*``: unchanged below the limit; the opposite vector (the
    corner case) and an almost opposite one end at the limit with unit length; horizontal x and
    y at 45 deg; 10 deg keeps the horizontal direction (x = y, and 2 x = y)."""
    z = np.array([0.0, 0.0, 1.0])
    small = np.array([0.0, 0.1, 1.0]) / np.linalg.norm([0.0, 0.1, 1.0])
    assert limit_tilt(small, z, math.radians(45)) == pytest.approx(small)
    for body in (np.array([0.0, 0.0, -1.0]),
                 np.array([0.001, 0.0, -1.0]) / np.linalg.norm([0.001, 0.0, -1.0])):
        out = limit_tilt(body, z, math.radians(45))
        assert math.degrees(math.acos(out @ z)) == pytest.approx(45.0, abs=1e-4)
        assert np.linalg.norm(out) == pytest.approx(1.0)
    assert limit_tilt(np.array([1.0, 0, 0]), z, math.radians(45)) == pytest.approx(
        [math.sqrt(0.5), 0, math.sqrt(0.5)])
    assert limit_tilt(np.array([0, 1.0, 0]), z, math.radians(45)) == pytest.approx(
        [0, math.sqrt(0.5), math.sqrt(0.5)])
    for body, ratio in ((np.array([1.0, 1.0, 0.1]), 1.0), (np.array([1.0, 2.0, 0.2]), 2.0)):
        out = limit_tilt(body / np.linalg.norm(body), z, math.radians(10))
        assert math.degrees(math.acos(out @ z)) == pytest.approx(10.0, abs=1e-4)
        assert out[1] == pytest.approx(ratio * out[0])


def test_px4_case_throttle_attitude_mapping() -> None:
    """ControlMathTest ``ThrottleAttitudeMapping``: thrust up -> level (yaw 0 and 90 deg);
    thrust down with yaw 90 deg -> roll 180 deg (nose kept to the front), yaw 90 deg."""
    for yaw in (0.0, math.pi / 2):
        q, norm = thrust_to_attitude(np.array([0.0, 0.0, -1.0]), yaw)
        R = quat_dcm(q)
        assert norm == 1.0 and R[:, 2] == pytest.approx([0, 0, 1.0])
        assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(yaw)
    q, _ = thrust_to_attitude(np.array([0.0, 0.0, 1.0]), math.pi / 2)
    R = quat_dcm(q)
    assert abs(math.atan2(R[2, 1], R[2, 2])) == pytest.approx(math.pi)
    assert math.asin(-R[2, 0]) == pytest.approx(0.0, abs=1e-12)
    assert math.atan2(R[1, 0], R[0, 0]) == pytest.approx(math.pi / 2)


def test_px4_case_constrain_xy() -> None:
    """ControlMathTest ``ConstrainXYPriorities``: v0 at the max wins over a perpendicular v1;
    with v0 = 0 the result is v1 at the max; a sum below the max passes; perpendicular v0, v1
    beyond the max keep v0 and fill the rest along v1."""
    from ioext_pin.px4.stages import _constrain_xy

    m = 5.0
    assert _constrain_xy(np.array([m, 0.0]), np.array([0.0, -m]), m) == pytest.approx([m, 0])
    assert _constrain_xy(np.zeros(2), np.array([0.0, -m]), m) == pytest.approx([0, -m])
    v0, v1 = np.array([0.5, 0.5]), np.array([0.5, -0.5])
    assert _constrain_xy(v0, v1, m) == pytest.approx(v0 + v1)
    out = _constrain_xy(np.array([4.0, 0.0]), np.array([0.0, -4.0]), m)
    assert out == pytest.approx([4.0, -math.sqrt(m * m - 16.0)])
