"""The simulator's internal-controller records, ULog output, the log and ident reference kinds,
and the flying internal controller ([internal])."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.flightlog.excitation import identification_excitation
from ioext_pin.sim import build_controller, simulate
from ioext_pin.sim.internal import InternalSpec, internal_controller_function
from ioext_pin.sim.result import SimResult
from ioext_pin.studies.setup import load_scenario


def test_records_v1_and_slots_on_both_backends():
    """v1 and the received slots: the compiled and pinocchio back-ends agree, and v1 is the
    model's internal controller evaluated on the recorded state and slots (independently)."""
    scenario = load_scenario("scenario1", ["duration=0.5"])
    runs = [simulate(scenario, backend=b) for b in ("compiled", "pinocchio")]
    for a in ("v1", "internal_reference"):
        assert np.abs(getattr(runs[0], a) - getattr(runs[1], a)).max() < 1e-7
    run = runs[0]
    controller = build_controller("quad-io", scenario)
    internal = controller.model.problem.internal_controller
    for k in (0, 137, 499):
        v1 = internal(run.x[k, :14], run.internal_reference[k])
        assert np.allclose(v1, run.v1[k], rtol=1e-10, atol=1e-10)
    # the perturbation is in the received slots: they differ from the noise-free assignment
    clean = simulate(scenario.replace(ref_perturbation=False))
    assert 1e-5 < np.abs(clean.internal_reference[0] - run.internal_reference[0]).max() < 0.01


def test_old_run_files_load_without_records(tmp_path):
    run = simulate(load_scenario("scenario1", ["duration=0.05"]))
    path = run.save(tmp_path / "new.npz")
    assert SimResult.load(path).v1.shape == (51, 4)
    with np.load(path) as data:
        old = {k: data[k] for k in data.files if k not in ("v1", "internal_reference")}
    np.savez(tmp_path / "old.npz", **old)
    loaded = SimResult.load(tmp_path / "old.npz")
    assert loaded.v1 is None and loaded.internal_reference is None
    from ioext_pin.flightlog.simulated import run_record
    with pytest.raises(ConfigError, match="no internal-controller records"):
        run_record(loaded, None)


def test_internal_spec_at_the_model_values_is_the_model_controller():
    """The parametric controller at the model's own mass, inertia and default gains equals the
    engine's internal controller (two derivations); another spec changes v1."""
    scenario = load_scenario("scenario1", [])
    model = build_controller("quad", scenario).model
    own = model.problem.internal_controller
    J = tuple(tuple(r) for r in np.asarray(model.platform.inertia, float))
    same = InternalSpec(float(model.platform.mass), J, tuple(tuple(g) for g in own.gains))
    fn = internal_controller_function(model, same)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x1 = np.concatenate([rng.normal(size=12) * 0.3, [22.0, 0.5]])
        refs = rng.normal(size=15)
        assert np.allclose(np.asarray(fn(x1, refs)).ravel(), own(x1, refs), rtol=1e-9,
                           atol=1e-9)
    other = internal_controller_function(model, InternalSpec(mass=2.5))
    assert not np.allclose(np.asarray(other(x1, refs)).ravel(), own(x1, refs))


def test_internal_table_and_file(tmp_path):
    scenario = load_scenario("ident", ["internal.mass=2.0", "internal.inertia=[0.02,0.02,0.03]"])
    assert scenario.internal.mass == 2.0 and scenario.internal.inertia[2][2] == 0.03
    assert scenario.internal.gains[0] == (15.625, 18.75, 7.5)      # from the file's table
    model = tmp_path / "ic.toml"
    model.write_text('format = "ioext-internal-controller/1"\n[internal_controller]\nmass = 2.4\n'
                     'inertia = [[0.02,0,0],[0,0.021,0],[0,0,0.03]]\n'
                     '[internal_controller.gains]\nvx = [8,12,6]\nvy = [8,12,6]\n'
                     'vz = [8,12,6]\npsi = [4,4]\n')
    spec = load_scenario("scenario1", [f"internal={model}"]).internal
    assert spec.mass == 2.4 and spec.gains[3] == (4.0, 4.0) and spec.source == str(model)
    for bad, match in (("internal.mass=-1", "internal.mass must be > 0"),
                       ("internal.inertia=[1,2]", "internal.inertia"),
                       ("internal.gain=1", "unknown key 'internal.gain'"),
                       (f"internal={tmp_path / 'none.toml'}", "not found")):
        with pytest.raises(ConfigError, match=match):
            load_scenario("scenario1", [bad])
    with pytest.raises(Exception, match="Hurwitz|hurwitz"):
        simulate(load_scenario("ident", ["duration=0.01", "internal.gains.psi=[-1, 1]"]))


def test_ident_reference_is_the_excitation():
    """The CasADi ident reference against the NumPy Excitation (analytic derivatives)."""
    scenario = load_scenario("ident", ["reference.duration=12", "reference.seed=4"])
    fn = build_controller("quad", scenario).desired_slots_function()
    t = np.linspace(-0.5, 12.5, 1301)
    n = len(t)
    yd = np.asarray(fn.map(n)(t[None, :], ca.DM.zeros(18, n), ca.DM.zeros(3, n),
                              ca.DM.zeros(0, n))[0]).T
    want = identification_excitation(12, 4).slots(t)
    assert np.abs(yd[:, :15] - want).max() < 1e-10 * np.abs(want).max()
    assert np.abs(want).max() > 1.0 and not yd[:, 15:].any()


@pytest.mark.slow
def test_ulog_of_a_run_and_the_log_reference_end_to_end(tmp_path, capsys):
    """simulate ident --ulog writes a .ulg pyulog opens with PX4's topics; identify recovers the
    hidden controller from it; a Quad-IO run flies the log's set-points (reference.kind=log)."""
    from pyulog import ULog

    from ioext_pin.cli import main

    out = tmp_path / "ident"
    assert main(["simulate", "ident", "--set", "duration=14", "--set", "reference.duration=14",
                 "--ulog", "sysid", "--out", str(out)]) == 0
    ulg = out / "ident_quad.ulg"
    log = ULog(str(ulg))
    names = {d.name for d in log.data_list}
    assert {"vehicle_local_position", "vehicle_attitude", "vehicle_angular_velocity",
            "trajectory_setpoint", "vehicle_thrust_setpoint", "vehicle_torque_setpoint",
            "actuator_motors", "ioext_internal_controller"} <= names
    rate = log.get_dataset("vehicle_torque_setpoint")
    assert len(rate.data["timestamp"]) == pytest.approx(14 * 250, abs=2)
    capsys.readouterr()
    assert main(["identify", str(ulg), "--json"]) == 0
    params = json.loads(capsys.readouterr().out)["parameters"]
    assert params["m_c"]["value"] == pytest.approx(2.55, rel=1e-4)
    assert params["Jzz"]["value"] == pytest.approx(0.0262, rel=1e-4)
    assert params["K_vz_0"]["value"] == pytest.approx(32.768, rel=1e-4)

    run = simulate(load_scenario("scenario1", ["reference.kind=log", f"reference.file={ulg}",
                                               "duration=10", "noise=false",
                                               "ref_perturbation=false",
                                               "initial.velocity=[0,0,0]"]))
    want = identification_excitation(14, 0).slots(run.t)
    assert run.completed
    assert np.abs(run.yd[:, :3] - want[:, [0, 4, 8]]).max() < 1e-3      # the log's set-points
    assert np.abs(run.yd[:, 3] - want[:, 12]).max() < 1e-3               # yaw too
    assert np.abs(run.errors[:, :4]).max() < 0.01                         # tracked


def test_ulog_and_log_reference_errors(tmp_path, capsys):
    from ioext_pin.cli import main

    assert main(["simulate", "scenario1", "--set", "duration=0.1", "--ulog", "--mc", "2"]) == 2
    assert "--ulog" in capsys.readouterr().err
    assert main(["simulate", "scenario1", "--set", "duration=0.1", "--set",
                 "reference.kind=log"]) == 2
    assert "reference.file" in capsys.readouterr().err
    junk = tmp_path / "junk.ulg"
    junk.write_bytes(b"not a log")
    assert main(["simulate", "scenario1", "--set", "duration=0.1", "--set",
                 "reference.kind=log", "--set", f"reference.file={junk}"]) == 2
    assert "not a readable ULog" in capsys.readouterr().err
