"""Reading PX4 ULog files (with pyulog) into the tool's frames: :func:`read_ulog` -> FlightLog.

Topics used (PX4 names): ``vehicle_local_position`` (x, y, z, vx, vy, vz), ``vehicle_attitude``
(q), ``vehicle_angular_velocity`` (xyz) and ``vehicle_thrust_setpoint`` (xyz) are required (a
PX4 <= 1.13 log's ``actuator_controls_0`` stands in for the thrust and torque set-points:
``control[3]`` normalised thrust, ``control[0..2]`` normalised roll / pitch / yaw torque, FRD);
``vehicle_torque_setpoint``, ``trajectory_setpoint``, ``actuator_motors``,
``vehicle_land_detected``, ``vehicle_status`` and the tool's ``ioext_auxiliary_thrust`` /
``ioext_internal_controller`` are used when present. The time base is the
``vehicle_angular_velocity`` timestamps inside the airborne segment (no resampling of that
topic); every other topic is interpolated onto it (linear; attitude by quaternion slerp; flags by
zero-order hold). Normalised set-points are scaled by the log's ``IOX_THR_FS`` /
``IOX_TRQ_FS_*`` parameters when present, else by the platform's legacy rotors
(:func:`ioext_pin.flightlog.record.thrust_full_scales`).

Vehicle type: ``MAV_TYPE`` must be a multirotor (2, 3, 13, 14, 15, 29) or a VTOL (19-25, whose
rotary-wing phases are used); anything else is rejected.
"""

from __future__ import annotations

import contextlib
import io
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ioext_pin.errors import FlightLogError
from ioext_pin.flightlog import frames
from ioext_pin.flightlog.record import FlightRecord, thrust_full_scales
from ioext_pin.flightlog.segments import MIN_DURATION, MIN_HEIGHT, Segment, airborne_segments
from ioext_pin.flightlog.ulog_io import AUX_TOPIC, INTERNAL_TOPIC, SCALE_PARAMETERS
from ioext_pin.inputs import missing_path_problem

if TYPE_CHECKING:
    from ioext_pin.platforms.model import Platform

__all__ = ["FlightLog", "read_ulog", "ulog_parameters", "REQUIRED_TOPICS", "OPTIONAL_TOPICS",
           "LEGACY_CONTROLS", "MAV_TYPES"]

REQUIRED_TOPICS = ("vehicle_local_position", "vehicle_attitude", "vehicle_angular_velocity",
                   "vehicle_thrust_setpoint")
#: PX4 <= 1.13: thrust and torque set-points in one topic (used when the two above are absent).
LEGACY_CONTROLS = "actuator_controls_0"
OPTIONAL_TOPICS = ("vehicle_torque_setpoint", "trajectory_setpoint", "actuator_motors",
                   "vehicle_land_detected", "vehicle_status", AUX_TOPIC, INTERNAL_TOPIC)
#: MAVLink MAV_TYPE values the reader accepts (multirotors, then VTOLs).
MAV_TYPES = {2: "quadrotor", 3: "coaxial", 13: "hexarotor", 14: "octorotor", 15: "tricopter",
             29: "dodecarotor", 19: "VTOL tailsitter duorotor", 20: "VTOL tailsitter quadrotor",
             21: "VTOL tiltrotor", 22: "VTOL fixed-rotor", 23: "VTOL tailsitter",
             24: "VTOL tiltwing", 25: "VTOL reserved"}


@dataclass(frozen=True)
class FlightLog:
    """One airborne segment of a log as a :class:`FlightRecord`, with the log's summary.

    Attributes
    ----------
    record : the segment (tool frames, SI), on the ``vehicle_angular_velocity`` time base.
    segment : the segment used (s since boot).
    segments : every airborne segment at least ``min_duration`` long.
    summary : JSON-ready: ``file``, ``duration_s``, ``vehicle``, ``topics`` (name -> samples,
        rate_hz), ``topics_used``, ``topics_missing``, ``segments``, ``segment_used``,
        ``scales`` (source and values of the set-point normalisation), ``reader_messages``
        (what pyulog printed or warned while parsing, e.g. a corruption it skipped; at most
        20 lines).
    """

    record: FlightRecord
    segment: Segment
    segments: tuple[Segment, ...]
    summary: dict[str, Any] = field(default_factory=dict)


def _dataset(ulog, name: str) -> dict[str, np.ndarray] | None:
    """Topic ``name`` (multi id 0) with its samples in increasing ``timestamp`` order, repeated
    timestamps dropped (a corrupt log's clock may step back or repeat); None when absent."""
    try:
        data = ulog.get_dataset(name).data
    except (KeyError, IndexError, ValueError):
        return None
    stamps = np.asarray(data["timestamp"])
    if len(stamps) > 1 and not np.all(stamps[1:] > stamps[:-1]):
        _, first = np.unique(stamps, return_index=True)         # sorted, first of each time
        data = {key: np.asarray(values)[first] for key, values in data.items()}
    return data


#: Trailing zero bytes from which :func:`_open_ulog` stops reading (a log whose writer died
#: with preallocated space): pyulog resynchronises byte by byte through them, ~3 s per MB.
ZERO_TAIL_BYTES = 4096
_CHUNK = 1 << 20
#: Largest log prefix read into memory (bytes) when a zero tail is cut off; beyond, a view.
_IN_MEMORY = 256 << 20


def _data_end(handle: BinaryIO) -> int:
    """Offset just past the last non-zero byte of the open file (its size when it does not end
    in zeros); reads backwards from the end in chunks."""
    end = handle.seek(0, 2)
    while end > 0:
        start = max(0, end - _CHUNK)
        handle.seek(start)
        chunk = np.frombuffer(handle.read(end - start), np.uint8)
        nonzero = np.flatnonzero(chunk)
        if len(nonzero):
            return start + int(nonzero[-1]) + 1
        end = start
    return 0


class _Prefix(io.RawIOBase):
    """The first ``size`` bytes of a binary file as a read-only seekable file."""

    def __init__(self, handle: BinaryIO, size: int) -> None:
        super().__init__()
        self._handle, self._size = handle, size

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self._handle.tell()

    def seek(self, offset: int, whence: int = 0) -> int:
        base = (0, self._handle.tell(), self._size)[whence]
        return self._handle.seek(min(max(base + offset, 0), self._size))

    def read(self, size: int | None = -1) -> bytes:
        left = max(0, self._size - self._handle.tell())
        return self._handle.read(left if size is None or size < 0 else min(size, left))


def _open_ulog(path: Path) -> tuple[Any, list[str]]:
    """The parsed log and pyulog's messages (its prints and warnings, kept off stdout so that
    ``--json`` prints one document); a zero-filled tail of :data:`ZERO_TAIL_BYTES` or more is
    not parsed (linear time instead of pyulog's byte-by-byte resynchronisation)."""
    from pyulog import ULog

    notes = io.StringIO()
    with open(path, "rb") as handle:
        size = handle.seek(0, 2)
        end = _data_end(handle)
        handle.seek(0)
        source: Any = handle
        if size - end >= ZERO_TAIL_BYTES:       # in memory when small: pyulog reads it faster
            source = io.BytesIO(handle.read(end)) if end <= _IN_MEMORY else _Prefix(handle, end)
        with contextlib.redirect_stdout(notes), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ulog = ULog(source)
    messages = [line.strip() for line in notes.getvalue().splitlines() if line.strip()]
    messages += [str(w.message) for w in caught]
    if size - end >= ZERO_TAIL_BYTES:
        messages.append(f"the last {size - end} bytes are zeros (not read)")
    return ulog, messages


#: ``vehicle_status.arming_state`` of an armed vehicle (PX4's ARMING_STATE_ARMED)
ARMED = 2


def _never_flew(ulog) -> str | None:
    """Why a log was recorded on the ground, or None when it may hold a flight: the vehicle
    was never armed (``vehicle_status.arming_state`` never :data:`ARMED`), or never left the
    ground (``vehicle_land_detected.landed`` throughout; without that topic, the height of
    ``vehicle_local_position`` varying by less than ``MIN_HEIGHT``)."""
    status = _dataset(ulog, "vehicle_status")
    if status is not None and "arming_state" in status and len(status["arming_state"]):
        if not np.any(np.asarray(status["arming_state"]) == ARMED):
            return "the vehicle was never armed (vehicle_status.arming_state never ARMED)"
    land = _dataset(ulog, "vehicle_land_detected")
    if land is not None and "landed" in land and len(land["landed"]):
        if np.all(np.asarray(land["landed"]).astype(bool)):
            return "it never left the ground (vehicle_land_detected.landed throughout)"
        return None
    lpos = _dataset(ulog, "vehicle_local_position")
    if lpos is not None and "z" in lpos and len(lpos["z"]):
        z = np.asarray(lpos["z"], float)
        z = z[np.isfinite(z)]
        if len(z) and np.ptp(z) <= MIN_HEIGHT:
            return (f"it never left the ground (the height of vehicle_local_position varies by "
                    f"{np.ptp(z):.2f} m <= {MIN_HEIGHT:g} m)")
    return None


def _present(data: dict[str, dict[str, np.ndarray] | None], name: str,
             source: str) -> dict[str, np.ndarray]:
    """``data[name]``, a topic :func:`read_ulog` has found (one-line error if it is not)."""
    d = data[name]
    if d is None:
        raise FlightLogError(f"{source}: topic {name} has no readable data")
    return d


def _vector(data: dict[str, np.ndarray], name: str, size: int) -> np.ndarray:
    return np.column_stack([data[f"{name}[{i}]"] for i in range(size)]).astype(float)


def _columns(data: dict[str, np.ndarray], names: tuple[str, ...]) -> np.ndarray:
    return np.column_stack([data[n] for n in names]).astype(float)


def _seconds(data: dict[str, np.ndarray]) -> np.ndarray:
    return np.asarray(data["timestamp"], float) * 1e-6


def _interp(t: np.ndarray, t_msg: np.ndarray, values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, float)
    if values.ndim == 1:
        return np.interp(t, t_msg, values)
    return np.column_stack([np.interp(t, t_msg, values[:, i]) for i in range(values.shape[1])])


def _topic_table(ulog) -> dict[str, dict[str, float | None]]:
    table: dict[str, dict[str, float | None]] = {}
    for d in ulog.data_list:
        if d.multi_id:
            continue
        ts = np.asarray(d.data["timestamp"], float) * 1e-6
        span = ts[-1] - ts[0] if len(ts) > 1 else 0.0
        table[d.name] = {"samples": int(len(ts)),
                         "rate_hz": round((len(ts) - 1) / span, 3) if span > 0 else None}
    return table


def _vehicle(ulog) -> tuple[int | None, str]:
    mav_type = ulog.initial_parameters.get("MAV_TYPE")
    if mav_type is None:
        return None, "unknown (no MAV_TYPE parameter)"
    mav_type = int(mav_type)
    return mav_type, MAV_TYPES.get(mav_type, f"MAV_TYPE {mav_type}")


def _open_checked(path: Path) -> tuple[Any, list[str]]:
    """:func:`_open_ulog` with every failure as a one-line :class:`FlightLogError`."""
    if not path.is_file():
        problem = "not found" if path.exists() or not path.is_symlink() else \
            missing_path_problem(path)
        raise FlightLogError(f"{path}: log file {problem}")
    try:
        return _open_ulog(path)
    except OSError as exc:
        raise FlightLogError(f"{path}: cannot read the log ({exc.strerror or exc})") from None
    except Exception as exc:          # pyulog raises many kinds on a corrupt / foreign file
        raise FlightLogError(f"{path}: not a readable ULog file ({type(exc).__name__}: {exc})") \
            from None


def ulog_parameters(path: str | Path) -> tuple[dict[str, float], str]:
    """The parameters a ULog stored at boot (``ULog.initial_parameters``: every PX4 parameter
    by name, integers as floats) and the firmware it names (``vM.m.p[-dev|alpha|beta|rc] git
    HASH`` from ``ver_sw_release`` and ``ver_sw``, or ``"unknown"``). Raises FlightLogError (one
    line) for a missing or
    unreadable file or a log without parameters."""
    path = Path(path)
    ulog, _ = _open_checked(path)
    # PX4 stores FLOAT parameters as float32: their shortest float32 text (1.8, not
    # 1.7999999523) is the value the user set
    params = {str(k): float(str(np.float32(v))) if isinstance(v, float) else float(v)
              for k, v in ulog.initial_parameters.items()
              if isinstance(v, (int, float)) and not isinstance(v, bool)}
    if not params:
        raise FlightLogError(f"{path}: the log stores no parameters")
    info = ulog.msg_info_dict
    parts = []
    release = info.get("ver_sw_release")
    if isinstance(release, int) and release > 0:     # 0xMMmmppTT, TT: 0 dev .. 255 release
        kind = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: ""}.get(release & 255, "")
        parts.append(f"v{release >> 24}.{(release >> 16) & 255}.{(release >> 8) & 255}"
                     + (f"-{kind}" if kind else ""))
    if "ver_sw" in info:
        parts.append(f"git {str(info['ver_sw'])[:12]}")
    return params, " ".join(parts) if parts else "unknown"


def read_ulog(path: str | Path, platform: Platform, *, min_duration: float = MIN_DURATION,
              segment: int | None = None) -> FlightLog:
    """Read a PX4 log and convert its airborne multirotor segment to the tool's frames.

    Parameters
    ----------
    path : the ``.ulg`` file.
    platform : :class:`ioext_pin.platforms.model.Platform`: set-point scales when the log has
        no ``IOX_*`` parameters.
    min_duration : shortest airborne segment kept (s).
    segment : index into the kept segments; default the longest.

    Raises
    ------
    FlightLogError : one line naming everything that is missing (unreadable file, vehicle type,
        required topics, airborne segment); a log recorded on the ground (never armed, or never
        left the ground: :func:`_never_flew`) says so before any missing topic.
    """
    path = Path(path)
    ulog, notes = _open_checked(path)
    topics = _topic_table(ulog)
    mav_type, vehicle = _vehicle(ulog)
    if mav_type is not None and mav_type not in MAV_TYPES:
        raise FlightLogError(f"{path}: vehicle type {vehicle} is not a multirotor "
                             f"(accepted MAV_TYPE: {sorted(MAV_TYPES)})")
    grounded = _never_flew(ulog)
    if grounded is not None:             # before the topics: a disarmed PX4 logs no set-points
        raise FlightLogError(f"{path}: recorded on the ground: {grounded}; no airborne "
                             "multirotor segment to read (log a flight)")
    missing = [n for n in REQUIRED_TOPICS if n not in topics
               and not (n == "vehicle_thrust_setpoint" and LEGACY_CONTROLS in topics)]
    rates_data = _dataset(ulog, "vehicle_angular_velocity")
    problems = [f"missing topics {', '.join(missing)}"] if missing else []
    kept: list[Segment] = []
    found: list[Segment] = []
    lpos = _dataset(ulog, "vehicle_local_position")
    if rates_data is not None and lpos is not None:
        t_all = _seconds(rates_data)
        land = _dataset(ulog, "vehicle_land_detected")
        status = _dataset(ulog, "vehicle_status")
        kept, found = airborne_segments(
            t_all, landed=None if land is None else (_seconds(land), land["landed"]),
            rotary_wing=None if status is None else (_seconds(status),
                                                     status["vehicle_type"] == 1),
            height=-np.interp(t_all, _seconds(lpos), lpos["z"].astype(float)),
            min_duration=min_duration)
        if not kept:
            longest = max((s.duration for s in found), default=0.0)
            problems.append(f"no airborne multirotor segment of at least {min_duration:g} s "
                            f"({len(found)} shorter, longest {longest:.2f} s; "
                            f"vehicle {vehicle})")
    if problems:
        raise FlightLogError(f"{path}: " + "; ".join(problems))
    if segment is not None and not 0 <= segment < len(kept):
        raise FlightLogError(f"{path}: segment {segment} does not exist ({len(kept)} airborne "
                             "segments)")
    chosen = kept[segment] if segment is not None else max(kept, key=lambda s: s.duration)
    record, used, scale_source = _convert(ulog, platform, chosen, str(path))
    summary = {
        "file": str(path), "vehicle": vehicle,
        "duration_s": (ulog.last_timestamp - ulog.start_timestamp) * 1e-6,
        "topics": topics, "topics_used": used,
        "topics_missing": [n for n in OPTIONAL_TOPICS if n not in topics],
        "segments": [s.to_dict() for s in kept], "segment_used": chosen.to_dict(),
        "samples": int(len(record.t)),
        "scales": {"source": scale_source, "thrust_N": record.thrust_full_scale,
                   "torque_Nm": record.torque_full_scale.tolist()},
        "reader_messages": notes[:20],
    }
    return FlightLog(record, chosen, tuple(kept), summary)


def _convert(ulog, platform: Platform, seg: Segment,
             source: str) -> tuple[FlightRecord, list[str], str]:
    data = {n: _dataset(ulog, n) for n in REQUIRED_TOPICS + OPTIONAL_TOPICS + (LEGACY_CONTROLS,)}
    rates = _present(data, "vehicle_angular_velocity", source)
    t_all = _seconds(rates)
    keep = (t_all >= seg.t0) & (t_all <= seg.t1)
    t = t_all[keep]
    used = list(REQUIRED_TOPICS[:3])
    params = ulog.initial_parameters
    if all(p in params for p in SCALE_PARAMETERS):
        thrust_fs = float(params[SCALE_PARAMETERS[0]])
        torque_fs = np.array([float(params[p]) for p in SCALE_PARAMETERS[1:]])
        scale_source = "log parameters IOX_THR_FS, IOX_TRQ_FS_X/Y/Z"
    else:
        thrust_fs, torque_fs = thrust_full_scales(platform)
        scale_source = f"platform {platform.name} (legacy rotors' thrust_max)"

    lpos = _present(data, "vehicle_local_position", source)
    tp = _seconds(lpos)
    att = _present(data, "vehicle_attitude", source)
    q = _vector(att, "q", 4)
    with np.errstate(invalid="ignore", over="ignore"):
        valid = np.isfinite(q).all(axis=1) & (np.linalg.norm(q, axis=1) > 1e-3)
    if valid.sum() < 2:
        raise FlightLogError(f"{source}: vehicle_attitude has {int(valid.sum())} valid "
                             f"quaternions of {len(q)} (finite, non-zero norm); two are needed")
    t_att = _seconds(att)[valid]
    slerp = Slerp(t_att, Rotation.from_quat(q[valid][:, [1, 2, 3, 0]]))
    q_t = slerp(np.clip(t, t_att[0], t_att[-1])).as_quat()[:, [3, 0, 1, 2]]
    opt: dict[str, Any] = {}
    thr = data["vehicle_thrust_setpoint"]
    if thr is not None:
        thrust = -_interp(t, _seconds(thr), _vector(thr, "xyz", 3)[:, 2]) * thrust_fs
        used.append("vehicle_thrust_setpoint")
    else:                                            # PX4 <= 1.13
        legacy = _present(data, LEGACY_CONTROLS, source)
        control = _vector(legacy, "control", 4)
        thrust = _interp(t, _seconds(legacy), control[:, 3]) * thrust_fs
        if data["vehicle_torque_setpoint"] is None:
            opt["torque"] = frames.body_from_frd(_interp(t, _seconds(legacy), control[:, :3])
                                                 * torque_fs)
        used.append(LEGACY_CONTROLS)
    if (d := data["vehicle_torque_setpoint"]) is not None:
        opt["torque"] = frames.body_from_frd(_interp(t, _seconds(d), _vector(d, "xyz", 3))
                                             * torque_fs)
        used.append("vehicle_torque_setpoint")
    if (d := data["trajectory_setpoint"]) is not None:
        vel, yaw = _vector(d, "velocity", 3), np.asarray(d["yaw"], float)
        ok = np.isfinite(vel).all(axis=1) & np.isfinite(yaw)
        if ok.sum() >= 2:
            td = _seconds(d)[ok]
            opt["velocity_setpoint"] = frames.world_from_ned(_interp(t, td, vel[ok]))
            opt["yaw_setpoint"] = frames.yaw_from_ned(_interp(t, td, np.unwrap(yaw[ok])))
            yawspeed = np.asarray(d["yawspeed"], float)[ok]
            if np.isfinite(yawspeed).all():
                opt["yawspeed_setpoint"] = -_interp(t, td, yawspeed)
            used.append("trajectory_setpoint")
    if (d := data["actuator_motors"]) is not None:
        k = len(platform.legacy_rotors)
        tmax = np.array([r.thrust_max for r in platform.legacy_rotors], float)
        control = _vector(d, "control", k)
        if np.isfinite(control).all():
            opt["motor_thrust"] = _interp(t, _seconds(d), control) * tmax
            opt["motor_thrust_max"] = tmax
            used.append("actuator_motors")
    if (d := data[AUX_TOPIC]) is not None:
        opt["aux_thrust"] = _interp(t, _seconds(d), _vector(d, "thrust", 2))
        used.append(AUX_TOPIC)
    if (d := data[INTERNAL_TOPIC]) is not None:
        ti = _seconds(d)
        thrust = _interp(t, ti, d["thrust"])
        opt["thrust_rate"] = _interp(t, ti, d["thrust_rate"])
        opt["thrust_acceleration"] = _interp(t, ti, d["thrust_acceleration"])
        ref = _vector(d, "reference", 15)
        if np.isfinite(ref).all():
            opt["internal_reference"] = frames.reference_slots_ned(_interp(t, ti, ref))
        used.append(INTERNAL_TOPIC)
    if data["vehicle_land_detected"] is not None:
        used.append("vehicle_land_detected")
    if data["vehicle_status"] is not None:
        used.append("vehicle_status")
    record = FlightRecord(
        t=t, position=frames.world_from_ned(_interp(t, tp, _columns(lpos, ("x", "y", "z")))),
        velocity=frames.world_from_ned(_interp(t, tp, _columns(lpos, ("vx", "vy", "vz")))),
        rpy=frames.rpy_from_px4_quaternion(q_t),
        body_rates=frames.body_from_frd(_vector(rates, "xyz", 3)[keep]),
        thrust=thrust, thrust_full_scale=thrust_fs, torque_full_scale=torque_fs,
        landed=np.zeros(len(t), bool), source=source, **opt)
    return record, used, scale_source
