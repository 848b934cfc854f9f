"""PX4's cascade on the plant: frames, loop rates, trim, and flights with ``kind = "px4"``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import load_platform
from ioext_pin.px4.loop import Airframe, Px4Loop, ned_attitude
from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.sim import simulate
from ioext_pin.sim.px4_step import slot_offsets
from ioext_pin.studies.setup import load_scenario

SLOTS = (0, 4, 8, 12)            # vx, vy, vz (orders 0..3), psi (orders 0..2)
PX4 = ['internal.kind="px4"']


@pytest.fixture(scope="module")
def airframe() -> tuple[Airframe, float]:
    """The bundled quad_io's legacy rotors and its weight (N)."""
    scenario = load_scenario("scenario1", [])
    platform = load_platform(scenario.platform_path)
    return Airframe.from_platform(platform), float(platform.mass * platform.gravity)


def _loop(airframe: Airframe, weight: float, **params: float) -> Px4Loop:
    hover = weight / airframe.thrust_max.sum()
    return Px4Loop(Px4Parameters.from_mapping({"MPC_THR_HOVER": hover, **params}, "test"),
                   airframe, SLOTS, 0.02)


def _hover_state(weight: float, psi: float = 0.0) -> np.ndarray:
    x = np.zeros(18)
    x[2], x[8], x[12] = 10.0, psi, weight
    return x


def test_slot_offsets_of_the_quadrotor() -> None:
    assert slot_offsets(("vx", "vy", "vz", "psi", "phi", "theta"), (3, 3, 3, 2)) == SLOTS
    with pytest.raises(ConfigError, match="primary outputs"):
        slot_offsets(("vx", "vy", "psi", "vz"), (3, 3, 2, 3))


def test_ned_attitude_of_enu_heading() -> None:
    """ENU yaw 0 (nose east) is NED yaw 90 deg: ``q = (cos 45, 0, 0, sin 45)``."""
    q = ned_attitude([0.0, 0.0, 0.0])
    assert q * np.sign(q[0]) == pytest.approx([math.cos(math.pi / 4), 0, 0,
                                               math.sin(math.pi / 4)])


def test_trim_at_hover_east_heading(airframe: tuple[Airframe, float]) -> None:
    """MPC_THR_HOVER at the true hover thrust, level, at rest, yaw reference = heading: every
    motor at hover, ``f3_c = m g`` (no thrust acceleration) and no torque, for two headings
    (a wrong ENU/NED yaw conversion would command a yaw torque)."""
    frame, weight = airframe
    for psi in (0.0, 1.0):
        loop = _loop(frame, weight)
        refs = np.zeros(15)
        refs[12] = psi
        v1 = loop.step(0.0, _hover_state(weight, psi), refs)
        assert np.abs(v1) == pytest.approx(np.zeros(4), abs=1e-9 * weight)


def test_torque_opposes_body_rates(airframe: tuple[Airframe, float]) -> None:
    """A body rate (FLU) about each axis with a zero rate setpoint gives a torque (FLU) of the
    opposite sign on that axis: the FLU<->FRD conversion and the allocation agree."""
    frame, weight = airframe
    for axis in range(3):
        loop = _loop(frame, weight)
        x = _hover_state(weight)
        x[9 + axis] = 0.5
        v1 = loop.step(0.0, x, np.zeros(15))
        assert v1[1 + axis] < 0.0
        assert np.abs(np.delete(v1[1:], axis)).max() < 0.05 * abs(v1[1 + axis])


def test_loops_run_at_px4_rates(airframe: tuple[Airframe, float]) -> None:
    """Over 1 s at a 1 ms simulator step: 100 velocity, 200 attitude, 400 rate-loop runs
    (EKF2_PREDICT_US, IMU_INTEG_RATE, IMU_GYRO_RATEMAX defaults)."""
    frame, weight = airframe
    loop = _loop(frame, weight)
    counts = [0, 0, 0]
    for k in range(1000):
        t = k * 1e-3
        counts = [c + (t + 1e-9 >= loop.next[i]) for i, c in enumerate(counts)]
        loop.step(t, _hover_state(weight), np.zeros(15))
    assert counts == [100, 200, 400]


def test_thrust_command_is_hover_plus_vertical_p(airframe: tuple[Airframe, float]) -> None:
    """0.5 m/s up commanded at rest: ``a_z = 4 * 0.5`` up, collective ``h (1 + 2 / g)``, so
    ``f3_c = m g (1 + 2 / g)``; the motor model gives ``d2f3 = (f3_c - m g) / tau^2``."""
    frame, weight = airframe
    loop = _loop(frame, weight)
    refs = np.zeros(15)
    refs[8] = 0.5
    v1 = loop.step(0.0, _hover_state(weight), refs)
    f3_c = weight * (1.0 + 4.0 * 0.5 / 9.80665)
    assert v1[0] == pytest.approx((f3_c - weight) / 0.02 ** 2, rel=1e-9)


def test_scenario_rejects_unknown_px4_keys() -> None:
    with pytest.raises(ConfigError, match="unknown PX4 parameter"):
        load_scenario("scenario1", PX4 + ["internal.parameters.MPC_FOO=1"])
    with pytest.raises(ConfigError, match="for kind"):
        load_scenario("scenario1", PX4 + ["internal.mass=2.0"])
    with pytest.raises(ConfigError, match="internal_model.kind"):
        load_scenario("scenario1", ['internal_model.kind="px4"'])


def test_px4_alone_tracks_scenario1_velocity() -> None:
    """The commercial platform with PX4 inside flies Scenario 1's Lissajous velocity (PX4's
    velocity setpoint and acceleration feed-forward from the reference) within 0.1 m/s after
    the start, on the step-by-step back-end."""
    scenario = load_scenario("scenario1", PX4 + [
        "controller=quad", "duration=6", "noise=false", "ref_perturbation=false",
        "internal.parameters.MPC_THR_HOVER=0.46"])
    run = simulate(scenario)
    assert run.status == "completed" and run.config["backend"] == "pinocchio"
    assert run.config["controller_info"]["internal"]["release"] == "v1.15.2"
    error = np.linalg.norm((run.y - run.yd)[run.t > 2.0, :3], axis=1)
    assert error.max() < 0.1


def test_quad_io_over_px4_is_not_claimed() -> None:
    """The Theorem 1 outer loop on top of PX4 is not valid: the run does not end ``completed``
    (it is stopped by a limit or reported ``undefined``)."""
    scenario = load_scenario("scenario1", PX4 + ["duration=1", "noise=false",
                                                 "ref_perturbation=false"])
    status = simulate(scenario).status
    assert status.startswith(("undefined", "stopped", "diverged"))


def test_compiled_backend_is_refused_for_px4() -> None:
    from ioext_pin.sim.plant import PlantParameters
    from ioext_pin.sim.simulation import Simulator, build_controller

    scenario = load_scenario("scenario1", PX4 + ["controller=quad"])
    controller = build_controller("quad", scenario)
    assert controller.step_by_step
    params = PlantParameters.from_platform(load_platform(scenario.plant_path))
    with pytest.raises(ConfigError, match="step by step"):
        Simulator(controller, params, None, 0.001, 1, "compiled")


SAMPLE = "/work/shared/data/px4/sample_log_small.ulg"


def test_parameters_from_the_sample_ulog() -> None:
    """The public pyulog sample (a VTOL's multicopter parameters): the values it stored (read
    here as PX4 prints them: float32 shortest text) where they differ from v1.15.2's defaults,
    and the names its older firmware lacks keep the release's defaults."""
    from ioext_pin.flightlog.px4_log import px4_parameters_from_ulog

    logged = px4_parameters_from_ulog(SAMPLE)
    changed = logged.parameters.changed()
    assert changed["MPC_TILTMAX_AIR"] == 25.0 and changed["MPC_THR_HOVER"] == 0.45
    assert changed["MC_YAWRATE_P"] == 0.3 and changed["IMU_DGYRO_CUTOFF"] == 15.0
    assert "MPC_XY_VEL_P_ACC" not in changed            # 1.8 (float32) is the default
    assert changed["HTE_HT_NOISE"] == 0.0005
    assert set(logged.missing) == {"MPC_ACC_DECOUPLE", "MPC_THR_XY_MARG", "EKF2_PREDICT_US",
                                   "HTE_VXY_THR", "HTE_VZ_THR", "HTE_THR_RANGE"}
    assert logged.parameters.get("EKF2_PREDICT_US") == 10000.0
    assert logged.firmware == "v1.11.2-dev git 8583f1da30b6"


def test_scenario_flies_the_logged_controller(tmp_path) -> None:
    """``parameters = "FILE.ulg"`` builds PX4's controller from the log; its tilt limit of 25
    deg (vs the default 45) bounds the attitude of a fast start."""
    from ioext_pin.errors import FlightLogError

    overrides = ["controller=quad", "duration=3", "noise=false", "ref_perturbation=false",
                 "reference.kind=line", "reference.velocity=[6,0,0]",
                 "initial.velocity=[0,0,0]", "limits.max_velocity_error=10"]
    logged = load_scenario("scenario1", PX4 + overrides + [
        f'internal.parameters="{SAMPLE}"'])
    assert logged.internal is not None and logged.internal.px4 is not None
    assert logged.internal.px4.get("MPC_TILTMAX_AIR") == 25.0
    tilt = {}
    default = load_scenario("scenario1", PX4 + overrides)
    for name, scenario in (("log", logged), ("default", default)):
        run = simulate(scenario)
        assert run.status == "completed"
        rpy = run.x[:, 6:8]
        tilt[name] = float(np.degrees(np.arccos(np.cos(rpy[:, 0]) * np.cos(rpy[:, 1]))).max())
    assert tilt["log"] < 25.5 < tilt["default"]
    with pytest.raises(FlightLogError, match="not found"):
        load_scenario("scenario1", PX4 + [f'internal.parameters="{tmp_path}/none.ulg"'])


@pytest.fixture(scope="module")
def px4_flight_log(tmp_path_factory) -> tuple[str, object]:
    """A simulated PX4 flight (Scenario 1, 14 s, noise and perturbations on, three PX4 defaults
    changed) written as a ULog with its PX4 parameters, as ``ioext simulate --ulog sysid``
    writes it."""
    from ioext_pin.flightlog.simulated import write_run_ulog

    scenario = load_scenario("scenario1", PX4 + [
        "controller=quad", "duration=14", "internal.parameters.MC_ROLLRATE_P=0.12",
        "internal.parameters.MPC_XY_VEL_P_ACC=2.2", "internal.parameters.MPC_THR_HOVER=0.47"])
    run = simulate(scenario)
    assert run.status == "completed"
    path = tmp_path_factory.mktemp("px4log") / "px4.ulg"
    assert scenario.internal is not None and scenario.internal.px4 is not None
    write_run_ulog(run, load_platform(scenario.platform_path), path, "sysid",
                   dict(scenario.internal.px4.values))
    return str(path), scenario


@pytest.mark.xdist_group("px4-flight-log")   # one px4_flight_log fixture
def test_identify_px4_recovers_mass_and_hover_and_explains_the_setpoints(px4_flight_log,
                                                                          capsys, tmp_path):
    """``ioext identify --internal px4`` on that log: the changed parameters come back, the
    replayed thrust and torque explain the logged ones (R^2 > 0.9: the logged thrust lags the
    command by the motor model; scales within 5 % of 1),
    the mass is the platform's 2.25 kg to 0.5 % and the hover thrust ``m g / F`` its 0.4598
    (not the logged MPC_THR_HOVER 0.47). The inertia is only within a factor 2 of the
    platform's 0.0207: the closed loop correlates the unlogged actuation noise with the logged
    torque (the documented bias of :mod:`ioext_pin.flightlog.px4_identify`)."""
    import json

    from ioext_pin.cli import main

    path, _ = px4_flight_log
    assert main(["identify", path, "--internal", "px4", "--min-duration", "5", "--json",
                 "--out", str(tmp_path / "id")]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["internal"]["changed"] == {"MC_ROLLRATE_P": 0.12, "MPC_XY_VEL_P_ACC": 2.2,
                                             "MPC_THR_HOVER": 0.47}
    for channel, q in result["fit"].items():
        assert q["r2"] > 0.9 and abs(q["scale"] - 1.0) < 0.05, channel
    assert result["mass"]["value"] == pytest.approx(2.25, rel=5e-3)
    assert result["hover_thrust"]["value"] == pytest.approx(2.25 * 9.81 / 48.0, rel=5e-3)
    for name in ("Jxx", "Jyy", "Jzz"):
        J = result["inertia"][name]
        assert 0.5 * 0.0207 < J["value"] < 2.0 * 0.0207, name
    assert (tmp_path / "id" / "fit.png").is_file()


@pytest.mark.xdist_group("px4-flight-log")   # one px4_flight_log fixture
def test_identify_px4_says_when_the_parameters_do_not_explain_the_log(px4_flight_log,
                                                                      tmp_path, capsys):
    """The same flight logged with other attitude and velocity gains than it flew: the replay
    no longer explains the torque set-points: exit 1 and a NO FIT line naming the channels."""
    from ioext_pin.cli import main
    from ioext_pin.flightlog.reader import read_ulog
    from ioext_pin.flightlog.ulog_io import write_ulog

    path, scenario = px4_flight_log
    record = read_ulog(path, load_platform(scenario.platform_path), min_duration=5).record
    wrong = dict(scenario.internal.px4.values, MC_ROLL_P=2.0, MC_PITCH_P=2.0,
                 MPC_XY_VEL_P_ACC=0.6)
    other = write_ulog(record, tmp_path / "wrong.ulg", profile="sysid", parameters=wrong)
    assert main(["identify", str(other), "--internal", "px4", "--min-duration", "5",
                 "--out", str(tmp_path / "id")]) == 1
    out = capsys.readouterr().out
    assert "NO FIT" in out and "tau_" in out


def test_hover_thrust_estimator_takes_over_the_integrator(monkeypatch) -> None:
    """Scenario 1 with PX4's defaults (MPC_THR_HOVER 0.5, MPC_USE_HTE 1) on the quad_io (true
    hover thrust m g / F = 2.25 * 9.81 / 48 = 0.4598): after 10 s the position controller uses
    the estimator's valid 0.46 and the vertical integrator is back near 0; without the estimator
    the integrator holds the difference: level hover needs ``a_z h / g - h = -h_true``, so
    ``i_z = g (1 - 0.4598 / 0.5)`` = 0.79 m/s^2 (NED)."""
    from ioext_pin.sim.px4_step import Px4Step

    loops = []
    init = Px4Step.__init__

    def keep(self, controller, law):
        init(self, controller, law)
        loops.append(self.loop)

    monkeypatch.setattr(Px4Step, "__init__", keep)
    for hte in (1, 0):
        run = simulate(load_scenario("scenario1", PX4 + [
            "controller=quad", "duration=10", f"internal.parameters.MPC_USE_HTE={hte}"]))
        assert run.status == "completed"
    with_hte, without = loops[-2], loops[-1]
    assert with_hte.hte.valid and with_hte.limits.hover == pytest.approx(0.4598, abs=2e-3)
    assert abs(with_hte.vel_int[2]) < 0.1
    assert without.limits.hover == 0.5
    assert without.vel_int[2] == pytest.approx(9.80665 * (1.0 - 0.4598 / 0.5), rel=0.05)


def test_exported_library_over_px4_is_refused(tmp_path) -> None:
    from ioext_pin.sim.simulation import build_controller

    scenario = load_scenario("scenario1", PX4 + [f'controller_library="{tmp_path}"'])
    with pytest.raises(ConfigError, match="controller_library"):
        build_controller("quad-io", scenario)


def test_loops_faster_than_the_simulator_step_are_refused() -> None:
    scenario = load_scenario("scenario1", PX4 + ["controller=quad", "dt=0.004", "duration=0.1"])
    with pytest.raises(ConfigError, match="faster than the simulator step"):
        simulate(scenario)


def test_identify_px4_on_the_public_sample_is_one_line_exit_2(capsys) -> None:
    """The pyulog sample has no airborne multirotor segment: ``identify --internal px4`` says
    so in one line, exit 2 (its parameters alone are read by ``ioext log`` / the scenario)."""
    from ioext_pin.cli import main

    assert main(["identify", SAMPLE, "--internal", "px4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ioext: error:")
