"""PX4 ULog files <-> :class:`~ioext_pin.flightlog.record.FlightRecord`.

Written topics (PX4's names and fields; a subset of each message's fields, which is how every
ULog reader selects them), frames NED / FRD as PX4 (see :mod:`ioext_pin.flightlog.frames`):

========================== ================================================== ======= =======
topic                      fields                                             default sysid
========================== ================================================== ======= =======
vehicle_local_position     timestamp_sample, x, y, z, vx, vy, vz, heading,     10 Hz  250 Hz
                           xy_valid, z_valid, v_xy_valid, v_z_valid
vehicle_attitude           timestamp_sample, q[4] (w, x, y, z; FRD -> NED)     20 Hz  250 Hz
vehicle_angular_velocity   timestamp_sample, xyz[3] (rad/s, FRD)               50 Hz  250 Hz
trajectory_setpoint        position[3] (NaN: velocity control), velocity[3],    5 Hz  250 Hz
                           acceleration[3], jerk[3] (NaN when unknown), yaw,
                           yawspeed
vehicle_thrust_setpoint    timestamp_sample, xyz[3] (normalised, FRD: z < 0)   50 Hz  250 Hz
vehicle_torque_setpoint    timestamp_sample, xyz[3] (normalised, FRD)          50 Hz  250 Hz
actuator_motors            timestamp_sample, reversible_flags, control[12]     10 Hz  250 Hz
                           (legacy rotors' thrust / thrust_max, NaN unused)
vehicle_land_detected      landed, maybe_landed, ground_contact (also on change) 1 Hz   1 Hz
vehicle_status             vehicle_type (1 = rotary wing), is_vtol,             1 Hz    1 Hz
                           arming_state (2 = armed), nav_state (14 = offboard)
ioext_auxiliary_thrust     thrust[2] (N, along each auxiliary rotor's axis)    50 Hz  250 Hz
ioext_internal_controller  reference[15] (the internal controller's reference  50 Hz  250 Hz
                           slots, NED), thrust (N), thrust_rate (N/s),
                           thrust_acceleration (N/s^2)
========================== ================================================== ======= =======

``default`` is PX4's default logging profile (``SDLOG_PROFILE`` bit 0: intervals 100, 50, 20,
200, 20, 20, 100 ms); ``sysid`` is the tool's identification profile: everything at 250 Hz
(PX4's controller rate; PX4's own system-identification profile logs rates, torque set-points
and motors at full rate but leaves positions at 10 Hz). A topic never exceeds the record's rate.
Parameters written: ``MAV_TYPE`` = 2 (quadrotor) and the normalisation of the set-points,
``IOX_THR_FS`` (N) and ``IOX_TRQ_FS_X/Y/Z`` (N m); info ``sys_name`` = "ioext-pin".
Unset channels of the record are not logged (e.g. no ``vehicle_torque_setpoint`` without torque).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ioext_pin.flightlog import frames
from ioext_pin.flightlog.record import FlightRecord
from ioext_pin.flightlog.ulog_format import Topic, write_ulog_file

__all__ = ["write_ulog", "PROFILES", "AUX_TOPIC", "INTERNAL_TOPIC", "MOTOR_SLOTS",
           "SCALE_PARAMETERS"]

AUX_TOPIC = "ioext_auxiliary_thrust"
INTERNAL_TOPIC = "ioext_internal_controller"
MOTOR_SLOTS = 12
SCALE_PARAMETERS = ("IOX_THR_FS", "IOX_TRQ_FS_X", "IOX_TRQ_FS_Y", "IOX_TRQ_FS_Z")
#: Logging rates (Hz) per topic and profile.
PROFILES: Mapping[str, Mapping[str, float]] = {
    "default": {"vehicle_local_position": 10, "vehicle_attitude": 20,
                "vehicle_angular_velocity": 50, "trajectory_setpoint": 5,
                "vehicle_thrust_setpoint": 50, "vehicle_torque_setpoint": 50,
                "actuator_motors": 10, "vehicle_land_detected": 1, "vehicle_status": 1,
                AUX_TOPIC: 50, INTERNAL_TOPIC: 50},
    "sysid": {"vehicle_local_position": 250, "vehicle_attitude": 250,
              "vehicle_angular_velocity": 250, "trajectory_setpoint": 250,
              "vehicle_thrust_setpoint": 250, "vehicle_torque_setpoint": 250,
              "actuator_motors": 250, "vehicle_land_detected": 1, "vehicle_status": 1,
              AUX_TOPIC: 250, INTERNAL_TOPIC: 250},
}
BOOT_US = 1_000_000          # the log starts 1 s after "boot", as a real autopilot's does
F, B, U16, U8, U64 = "float", "bool", "uint16_t", "uint8_t", "uint64_t"


def _subsample(t: np.ndarray, rate: float) -> np.ndarray:
    """Indices of the record samples that a logger at ``rate`` Hz keeps."""
    ticks = np.arange(t[0], t[-1] + 1e-9, 1.0 / rate)
    return np.unique(np.clip(np.searchsorted(t, ticks - 1e-9), 0, len(t) - 1))


def _nan(n: int, width: int = 0) -> np.ndarray:
    return np.full((n, width) if width else n, np.nan)


def _topics(r: FlightRecord) -> dict[str, tuple[tuple[tuple[str, str, int], ...],
                                                 dict[str, np.ndarray]]]:
    """Every topic's fields and full-rate values (PX4 frames)."""
    n = len(r.t)
    stamp = np.round((r.t - r.t[0]) * 1e6).astype(np.uint64) + BOOT_US
    pos, vel = frames.world_to_ned(r.position), frames.world_to_ned(r.velocity)
    q = frames.rpy_to_px4_quaternion(r.rpy)
    heading = frames.yaw_to_ned(r.rpy[:, 2])
    out = {
        "vehicle_local_position": (
            ((U64, "timestamp_sample", 0), (F, "x", 0), (F, "y", 0), (F, "z", 0), (F, "vx", 0),
             (F, "vy", 0), (F, "vz", 0), (F, "heading", 0), (B, "xy_valid", 0),
             (B, "z_valid", 0), (B, "v_xy_valid", 0), (B, "v_z_valid", 0)),
            {"timestamp_sample": stamp, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
             "vx": vel[:, 0], "vy": vel[:, 1], "vz": vel[:, 2], "heading": heading,
             **dict.fromkeys(("xy_valid", "z_valid", "v_xy_valid", "v_z_valid"), np.ones(n))}),
        "vehicle_attitude": (((U64, "timestamp_sample", 0), (F, "q", 4)),
                             {"timestamp_sample": stamp, "q": q}),
        "vehicle_angular_velocity": (
            ((U64, "timestamp_sample", 0), (F, "xyz", 3)),
            {"timestamp_sample": stamp, "xyz": frames.body_to_frd(r.body_rates)}),
        "vehicle_thrust_setpoint": (
            ((U64, "timestamp_sample", 0), (F, "xyz", 3)),
            {"timestamp_sample": stamp, "xyz": np.column_stack(
                [np.zeros(n), np.zeros(n), -r.thrust / r.thrust_full_scale])}),
        "vehicle_land_detected": (
            ((B, "landed", 0), (B, "maybe_landed", 0), (B, "ground_contact", 0)),
            dict.fromkeys(("landed", "maybe_landed", "ground_contact"),
                          np.zeros(n) if r.landed is None else r.landed)),
        "vehicle_status": (
            ((U8, "vehicle_type", 0), (B, "is_vtol", 0), (U8, "arming_state", 0),
             (U8, "nav_state", 0)),
            {"vehicle_type": np.ones(n), "is_vtol": np.zeros(n), "arming_state": np.full(n, 2),
             "nav_state": np.full(n, 14)}),
    }
    if r.velocity_setpoint is not None and r.yaw_setpoint is not None:
        acc = jerk = _nan(n, 3)
        if r.internal_reference is not None:
            slots = frames.reference_slots_ned(r.internal_reference)[:, :12].reshape(n, 3, 4)
            acc, jerk = slots[:, :, 1], slots[:, :, 2]
        yawspeed = _nan(n) if r.yawspeed_setpoint is None else -r.yawspeed_setpoint
        out["trajectory_setpoint"] = (
            ((F, "position", 3), (F, "velocity", 3), (F, "acceleration", 3), (F, "jerk", 3),
             (F, "yaw", 0), (F, "yawspeed", 0)),
            {"position": _nan(n, 3), "velocity": frames.world_to_ned(r.velocity_setpoint),
             "acceleration": acc, "jerk": jerk, "yaw": frames.yaw_to_ned(r.yaw_setpoint),
             "yawspeed": yawspeed})
    if r.torque is not None:
        out["vehicle_torque_setpoint"] = (
            ((U64, "timestamp_sample", 0), (F, "xyz", 3)),
            {"timestamp_sample": stamp,
             "xyz": frames.body_to_frd(r.torque) / r.torque_full_scale})
    if r.motor_thrust is not None and r.motor_thrust_max is not None:
        control = _nan(n, MOTOR_SLOTS)
        control[:, :r.motor_thrust.shape[1]] = r.motor_thrust / r.motor_thrust_max
        out["actuator_motors"] = (
            ((U64, "timestamp_sample", 0), (U16, "reversible_flags", 0), (F, "control", 12)),
            {"timestamp_sample": stamp, "reversible_flags": np.zeros(n), "control": control})
    if r.aux_thrust is not None:
        out[AUX_TOPIC] = (((F, "thrust", 2),), {"thrust": r.aux_thrust})
    if r.thrust_rate is not None and r.thrust_acceleration is not None:
        ref = (_nan(n, 15) if r.internal_reference is None
               else frames.reference_slots_ned(r.internal_reference))
        out[INTERNAL_TOPIC] = (
            ((F, "reference", 15), (F, "thrust", 0), (F, "thrust_rate", 0),
             (F, "thrust_acceleration", 0)),
            {"reference": ref, "thrust": r.thrust, "thrust_rate": r.thrust_rate,
             "thrust_acceleration": r.thrust_acceleration})
    return {name: (fields, {"timestamp": stamp, **values})
            for name, (fields, values) in out.items()}


def write_ulog(record: FlightRecord, path: str | Path, *, profile: str = "default",
               parameters: Mapping[str, float] | None = None) -> Path:
    """Write a flight record as a PX4 ULog file (topics and rates in the module docstring).

    Parameters
    ----------
    record : the flight (tool frames; converted to NED / FRD here).
    path : output ``.ulg`` file.
    profile : ``"default"`` (PX4's default logging rates) or ``"sysid"`` (250 Hz).
    parameters : more PX4 parameters to store (e.g. the flying PX4 controller's, written as
        ``float``; the tool's scales and ``MAV_TYPE`` win on a clash).
    """
    from ioext_pin.errors import ConfigError

    if profile not in PROFILES:
        raise ConfigError(f"unknown ULog profile {profile!r} (one of {', '.join(PROFILES)})")
    rates = PROFILES[profile]
    topics = []
    for name, (fields, values) in _topics(record).items():
        keep = _subsample(record.t, rates[name])
        if name == "vehicle_land_detected" and record.landed is not None:   # and on change
            changed = np.flatnonzero(np.diff(record.landed.astype(int))) + 1
            keep = np.union1d(keep, changed)
        topics.append(Topic(name, fields, values["timestamp"][keep],
                            {k: np.asarray(v)[keep] for k, v in values.items()}))
    tau = record.torque_full_scale
    return write_ulog_file(
        path, topics, info={"sys_name": "ioext-pin", "ver_hw": "SIMULATION",
                            "ioext_source": record.source},
        parameters={**(parameters or {}), "MAV_TYPE": 2,
                    SCALE_PARAMETERS[0]: float(record.thrust_full_scale),
                    SCALE_PARAMETERS[1]: float(tau[0]), SCALE_PARAMETERS[2]: float(tau[1]),
                    SCALE_PARAMETERS[3]: float(tau[2])},
        start_us=BOOT_US)
