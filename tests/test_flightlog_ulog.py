"""ULog writer and reader: pyulog opens what we write (topics, fields, rates), values survive the
round trip, real PX4 logs that cannot be used are one line, exit 2."""

import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from ioext_pin.cli import main
from ioext_pin.errors import FlightLogError
from ioext_pin.flightlog.reader import read_ulog
from ioext_pin.flightlog.record import FlightRecord, thrust_full_scales
from ioext_pin.flightlog.ulog_io import PROFILES, write_ulog
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.quadrotor import state_names
from ioext_pin.sim.result import SimResult

SAMPLE = Path(__file__).parent / "data" / "sample_log_small.ulg"


@pytest.fixture(scope="module")
def platform():
    return load_platform()


def _record(platform, seconds=12.0, dt=0.001, landed_until=1.0):
    t = np.arange(0, seconds, dt)
    rng = np.random.default_rng(0)

    def wave(a, w, k=3):
        return a * np.sin(w * t[:, None] * (1 + np.arange(k)) / k + rng.random(k) * 6)
    F, T = thrust_full_scales(platform)
    return FlightRecord(
        t=t, position=wave(2, 0.5) + [0, 0, 10], velocity=wave(1, 0.5), rpy=wave(0.4, 0.7),
        body_rates=wave(1, 1.1), thrust=22 + np.sin(t), thrust_rate=np.cos(t),
        thrust_acceleration=-np.sin(t), torque=wave(0.1, 2), velocity_setpoint=wave(1, 0.3),
        yaw_setpoint=2.5 * np.sin(0.4 * t), yawspeed_setpoint=np.cos(0.4 * t),
        internal_reference=wave(1, 1, 15), aux_thrust=wave(1, 1, 2), landed=t < landed_until,
        motor_thrust=6 + wave(3, 1, 4), motor_thrust_max=np.full(4, 12.0),
        thrust_full_scale=F, torque_full_scale=T, source="test")


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_pyulog_opens_topics_fields_rates(tmp_path, platform, profile):
    path = write_ulog(_record(platform), tmp_path / "f.ulg", profile=profile)
    assert path.read_bytes()[:7] == b"ULog\x01\x12\x35"
    log = ULog(str(path))
    data = {d.name: d.data for d in log.data_list}
    expected = {"vehicle_local_position": ["x", "y", "z", "vx", "vy", "vz", "heading"],
                "vehicle_attitude": [f"q[{i}]" for i in range(4)],
                "vehicle_angular_velocity": ["xyz[0]", "xyz[1]", "xyz[2]"],
                "trajectory_setpoint": ["velocity[0]", "acceleration[2]", "jerk[1]", "yaw",
                                        "yawspeed"],
                "vehicle_thrust_setpoint": ["xyz[2]"], "vehicle_torque_setpoint": ["xyz[0]"],
                "actuator_motors": ["control[0]", "control[11]", "reversible_flags"],
                "vehicle_land_detected": ["landed"], "vehicle_status": ["vehicle_type"],
                "ioext_auxiliary_thrust": ["thrust[0]", "thrust[1]"],
                "ioext_internal_controller": ["reference[14]", "thrust_acceleration"]}
    for topic, fields in expected.items():
        assert topic in data, topic
        assert all(f in data[topic] for f in fields), (topic, fields)
    for topic, rate in PROFILES[profile].items():
        ts = data[topic]["timestamp"] * 1e-6
        measured = (len(ts) - 1) / (ts[-1] - ts[0])
        assert abs(measured - rate) < 0.05 * rate + 0.2, (topic, measured, rate)
        assert np.all(np.diff(data[topic]["timestamp"].astype(np.int64)) > 0)
    assert log.initial_parameters["MAV_TYPE"] == 2
    assert log.msg_info_dict["sys_name"] == "ioext-pin"
    # pyulog's own writer re-serialises our file into one it reads identically
    buffer = io.BytesIO()
    log.write_ulog(buffer)
    again = ULog(io.BytesIO(buffer.getvalue()))
    for d in again.data_list:
        for k, v in d.data.items():
            assert np.array_equal(v, data[d.name][k], equal_nan=True)


def test_round_trip_through_the_reader(tmp_path, platform):
    rec = _record(platform)
    flight = read_ulog(write_ulog(rec, tmp_path / "f.ulg", profile="sysid"), platform)
    r = flight.record
    idx = np.round((r.t - 1.0) * 1000).astype(int)          # log time = record time + 1 s
    assert flight.segment.t0 == pytest.approx(2.0, abs=1e-3)     # first not-landed message
    for name in ("position", "velocity", "rpy", "body_rates", "thrust", "torque", "thrust_rate",
                 "thrust_acceleration", "velocity_setpoint", "internal_reference", "aux_thrust",
                 "motor_thrust"):
        a, b = getattr(r, name), getattr(rec, name)[idx]
        assert np.allclose(a, b, atol=2e-5 * max(1.0, np.abs(b).max())), name
    assert np.allclose(np.cos(r.yaw_setpoint - rec.yaw_setpoint[idx]), 1.0)
    assert flight.summary["scales"]["source"].startswith("log parameters")
    assert flight.summary["topics_missing"] == []


def test_default_profile_is_interpolated_onto_the_rate_time_base(tmp_path, platform):
    rec = _record(platform)
    r = read_ulog(write_ulog(rec, tmp_path / "f.ulg"), platform).record
    assert np.median(np.diff(r.t)) == pytest.approx(0.02)          # 50 Hz angular velocity
    idx = np.round((r.t - 1.0) * 1000).astype(int)
    inner = r.t < r.t[-1] - 0.1                    # the last 10 Hz sample ends the interpolation
    assert np.abs(r.velocity - rec.velocity[idx])[inner].max() < 0.01   # (0.1 s)^2 / 8 * |a|


def test_airborne_rules():
    from ioext_pin.flightlog.segments import airborne_segments

    t = np.arange(0, 20, 0.01)
    z = np.where((t > 3) & (t < 9), 5.0, 0.0) + 100.0          # height above an arbitrary datum
    kept, found = airborne_segments(t, landed=None, rotary_wing=None, height=z)
    assert (len(kept) == 1 and kept[0].t0 == pytest.approx(3.01)
            and kept[0].t1 == pytest.approx(8.99))
    landed = (np.array([0.0, 2.0, 10.0, 10.5, 11.0]), np.array([1, 0, 1, 0, 1]))
    kept, found = airborne_segments(t, landed=landed, rotary_wing=None, height=z)
    assert [round(s.t0, 2) for s in found] == [2.0, 10.5] and len(kept) == 1
    fixed_wing_from_5 = (np.array([0.0, 5.0]), np.array([True, False]))
    kept, _ = airborne_segments(t, landed=landed, rotary_wing=fixed_wing_from_5, height=z)
    assert len(kept) == 1 and kept[0].t1 == pytest.approx(4.99)


def test_real_sample_log_is_one_line_exit_2(capsys, platform):
    with pytest.raises(FlightLogError) as info:
        read_ulog(SAMPLE, platform)
    message = str(info.value)
    assert "no airborne multirotor segment of at least 2 s" in message and "VTOL" in message
    assert "longest 1.14 s" in message
    assert main(["log", str(SAMPLE)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ioext: error:")


def test_real_sample_log_hop_with_pre_1_14_controls(capsys, platform):
    """Its 1.1 s hop, read with PX4 1.11's actuator_controls_0 as the set-points."""
    flight = read_ulog(SAMPLE, platform, min_duration=1.0)
    assert flight.segment.duration == pytest.approx(1.14, abs=0.01)
    assert "actuator_controls_0" in flight.summary["topics_used"]
    assert flight.record.thrust.max() > 0 and flight.record.torque is not None
    assert np.abs(flight.record.rpy[:, :2]).max() < 0.3          # a level hop
    assert main(["identify", str(SAMPLE), "--min-duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "needs the references (trajectory_setpoint" in err and err.count("\n") == 1


def test_bad_files_are_one_line(tmp_path, capsys):
    junk = tmp_path / "junk.ulg"
    junk.write_bytes(b"not a log at all" * 10)
    assert main(["log", str(junk)]) == 2
    assert main(["identify", str(tmp_path / "absent.ulg")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("ioext: error:") for e in err)


def test_from_sim_result(platform):
    n = 500
    t = np.arange(n) * 0.001
    rng = np.random.default_rng(1)
    x = rng.normal(size=(n, 18))
    yd = rng.normal(size=(n, 6))
    result = SimResult(t=t, x=x, y=x[:, [3, 4, 5, 8, 6, 7]], yd=yd, u=np.zeros((n, 6)),
                       contact_force=np.zeros((n, 3)), tip_position=np.zeros((n, 3)),
                       aux_thrust=x[:, 14:16], rotor_thrust=np.zeros((n, 0)), status="completed",
                       state_names=state_names(2),
                       output_names=("vx", "vy", "vz", "psi", "phi", "theta"), rotor_names=(),
                       rotor_limits=np.zeros((0, 2)), config={"scenario": "s"})
    torque = rng.normal(size=(n, 3))
    rec = FlightRecord.from_sim_result(result, platform, torque=torque)
    assert np.array_equal(rec.velocity, x[:, 3:6]) and np.array_equal(rec.rpy, x[:, 6:9])
    assert np.array_equal(rec.thrust, x[:, 12]) and np.array_equal(rec.thrust_rate, x[:, 13])
    assert np.array_equal(rec.velocity_setpoint, yd[:, :3])
    W = np.asarray(platform.legacy_wrench)[2:]
    assert np.allclose(rec.motor_thrust @ W.T, np.column_stack([x[:, 12], torque]))


def test_a_run_file_through_ulog_and_ioext_log(tmp_path, platform, capsys):
    import dataclasses

    from _runs import synthetic_result

    result = synthetic_result(duration=12.0, rate=200.0)        # its f3 state is 0 throughout
    x = result.x.copy()
    x[:, 12] = platform.weight
    for run, undefined in ((result, True), (dataclasses.replace(result, x=x), False)):
        path = write_ulog(FlightRecord.from_sim_result(run, platform), tmp_path / "run.ulg")
        assert main(["log", str(path), "--json", "--min-duration", "5"]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["segment_used"]["duration"] == pytest.approx(12.0, abs=0.05)
        assert "ioext_auxiliary_thrust" in summary["topics_used"]
        assert "vehicle_torque_setpoint" in summary["topics_missing"]   # not in a run file
        gamma = summary["gamma"]
        if undefined:            # Gamma is undefined at f3 = 0: counted, no statistics
            assert gamma["undefined_samples"] == gamma["samples"]
            assert gamma["sigma_min"]["min"] is None
        else:
            assert gamma["undefined_samples"] == 0 and gamma["sigma_min"]["min"] > 0


def _write_raw(path, record, parameters):
    """A log with our topics but chosen parameters (another vehicle, no IOX scales)."""
    from ioext_pin.flightlog.ulog_format import Topic, write_ulog_file
    from ioext_pin.flightlog.ulog_io import _topics

    topics = [Topic(name, fields, values["timestamp"], values)
              for name, (fields, values) in _topics(record).items()]
    return write_ulog_file(path, topics, info={"sys_name": "PX4"}, parameters=parameters)


def test_another_vehicle_type_is_one_line(tmp_path, platform, capsys):
    path = _write_raw(tmp_path / "plane.ulg", _record(platform, seconds=4.0), {"MAV_TYPE": 1})
    with pytest.raises(FlightLogError, match="MAV_TYPE 1 is not a multirotor"):
        read_ulog(path, platform)
    assert main(["identify", str(path)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_a_flight_that_never_takes_off(tmp_path, platform):
    path = write_ulog(_record(platform, seconds=6.0, landed_until=99.0), tmp_path / "g.ulg")
    with pytest.raises(FlightLogError, match="recorded on the ground: it never left the ground "
                                             r"\(vehicle_land_detected.landed throughout\)"):
        read_ulog(path, platform)


def _ground_log(path, record, *, armed: bool, land_topic: bool):
    """A log of a vehicle on the ground as PX4 writes one (the project's own ULog writer): the
    estimator's topics, no thrust set-point (a disarmed PX4 publishes none), the vehicle
    status disarmed (or armed) and, with ``land_topic``, landed throughout."""
    from ioext_pin.flightlog.ulog_format import Topic, write_ulog_file
    from ioext_pin.flightlog.ulog_io import _topics

    topics = []
    for name, (fields, values) in _topics(record).items():
        if name in ("vehicle_thrust_setpoint", "vehicle_torque_setpoint", "actuator_motors",
                    "trajectory_setpoint") or (name == "vehicle_land_detected"
                                                and not land_topic):
            continue
        if name == "vehicle_status":
            values = {**values, "arming_state": np.full(len(record.t), 2 if armed else 1)}
        topics.append(Topic(name, fields, values["timestamp"], values))
    return write_ulog_file(path, topics, info={"sys_name": "PX4"}, parameters={"MAV_TYPE": 2})


@pytest.mark.parametrize("armed, land_topic, reason", [
    (False, True, r"the vehicle was never armed \(vehicle_status.arming_state never ARMED\)"),
    (True, True, r"it never left the ground \(vehicle_land_detected.landed throughout\)"),
    (True, False, r"it never left the ground \(the height of vehicle_local_position varies by "
                  r"0.00 m <= 0.3 m\)"),
])
def test_a_log_recorded_on_the_ground_says_so(tmp_path, platform, capsys, armed, land_topic,
                                              reason):
    """Not "missing topics vehicle_thrust_setpoint": the user's file is a ground log (exit 2)."""
    still = dataclasses.replace(_record(platform, seconds=6.0, landed_until=99.0),
                                position=np.tile([1.0, 2.0, 0.0], (6000, 1)),
                                velocity=np.zeros((6000, 3)))
    path = _ground_log(tmp_path / "ground.ulg", still, armed=armed, land_topic=land_topic)
    with pytest.raises(FlightLogError, match="recorded on the ground: " + reason) as info:
        read_ulog(path, platform)
    assert "missing topics" not in str(info.value)
    for command in ("log", "identify"):
        assert main([command, str(path), "--out", str(tmp_path / command)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "recorded on the ground" in err
        assert not (tmp_path / command).exists()


def test_scales_from_a_users_platform_when_the_log_has_none(tmp_path, platform):
    """A PX4 log has no IOX_* parameters: normalised set-points are scaled by the user's
    platform file (here: legacy rotors limited to 9 N instead of 12 N)."""
    urdf = Path(__file__).resolve().parent.parent / "urdf"
    rotors = "".join(f'[[legacy_rotors]]\nframe = "{f}"\nspin = "{s}"\n'
                     "drag_torque_per_thrust = 0.016\nthrust_min = 0.0\nthrust_max = 9.0\n"
                     for f, s in (("rotor_front_left", "ccw"), ("rotor_rear_left", "cw"),
                                  ("rotor_rear_right", "ccw"), ("rotor_front_right", "cw")))
    (tmp_path / "mine.toml").write_text(f'extends = "{urdf / "quad_io.toml"}"\nname = "mine"\n'
                                        f'urdf = "{urdf / "quad_io.urdf"}"\n' + rotors)
    mine = load_platform(tmp_path / "mine.toml")
    rec = _record(platform)
    flight = read_ulog(_write_raw(tmp_path / "px4.ulg", rec, {"MAV_TYPE": 2}), mine)
    assert flight.summary["scales"]["source"].startswith("platform mine")
    assert flight.record.thrust_full_scale == pytest.approx(36.0)
    idx = np.round((flight.record.t - 1.0) * 1000).astype(int)
    # torque written normalised by the bundled platform's scale, read back with the user's
    assert np.allclose(flight.record.torque, rec.torque[idx] *
                       (thrust_full_scales(mine)[1] / rec.torque_full_scale), rtol=1e-5,
                       atol=1e-7)
    # the thrust comes from the tool's own topic, in newtons: no scale involved
    assert np.allclose(flight.record.thrust, rec.thrust[idx], rtol=1e-6)


@pytest.mark.parametrize("argv", [["log", "f.ulg", "--cutoff", "-3"],
                                  ["identify", "f.ulg", "--min-duration", "nan"],
                                  ["identify", "f.ulg", "--inertia", "tensor"]])
def test_bad_options_are_one_line(argv, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_ioext_log_builds_px4s_controller_from_the_logs_parameters(tmp_path, platform, capsys):
    """A log the tool wrote with PX4 parameters changed from v1.15.2's defaults: ``ioext log``
    reports the controller they build (the changed values, the names the log lacks)."""
    from _runs import synthetic_result

    result = synthetic_result(duration=12.0, rate=200.0)
    result.x[:, 12] = platform.weight
    params = {"MAV_TYPE": 2, "MPC_THR_HOVER": 0.41, "MC_ROLLRATE_P": 0.12,
              "MPC_XY_VEL_P_ACC": 1.8}
    path = _write_raw(tmp_path / "px4.ulg", FlightRecord.from_sim_result(result, platform),
                      params)
    assert main(["log", str(path), "--json", "--min-duration", "5",
                 "--out", str(tmp_path / "out")]) == 0
    px4 = json.loads(capsys.readouterr().out)["px4_controller"]
    assert px4["release"] == "v1.15.2"
    assert px4["changed"] == {"MPC_THR_HOVER": 0.41, "MC_ROLLRATE_P": 0.12}
    assert "MC_ROLL_P" in px4["missing_from_log"] and "MPC_XY_VEL_P_ACC" not in \
        px4["missing_from_log"]
    bad = _write_raw(tmp_path / "bad.ulg", FlightRecord.from_sim_result(result, platform),
                     {"MAV_TYPE": 2, "MPC_THR_HOVER": 1.5})
    assert main(["log", str(bad), "--min-duration", "5", "--out", str(tmp_path / "o2")]) == 0
    assert "cannot build PX4's controller: " in capsys.readouterr().out
