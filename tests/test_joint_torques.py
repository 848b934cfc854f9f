"""Issue 26 item 5: joint-torque limits accounted as for the rotors
(:mod:`ioext_pin.platforms.joint_torques`, ``ioext check``, ``ioext simulate``).

- the hover torque of every joint (subtrees' weights) equals the joint entries of
  ``pin.computeGeneralizedGravity`` at home (an independent computation), on Borinot, on a
  variant of Hextilt whose five joints (three parallel axes, two others) are torque-driven and
  on the bundled Hextilt (five servos);
- a Borinot whose elbow's effort is below its hover torque is infeasible at ``check`` (exit 1,
  the joint named) and in ``simulate`` (the run's demanded torque, the rotors' thresholds); the
  bundled one is feasible in both;
- so is a Hextilt whose elbow *servo* is too weak: the torque judged in a run is its motor's,
  the inverse dynamics of the motion (``pin.rnea`` stepped, the CasADi multibody compiled: the
  two back-ends agree to 9 digits; ``tests/test_multibody.py`` checks the CasADi torques against
  ``pin.rnea`` at random states).
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.cli import main
from ioext_pin.platforms.joint_torques import hover_joint_torques
from ioext_pin.platforms.manipulator import load_manipulator
from ioext_pin.sim.manipulator import ArmSimulation
from ioext_pin.sim.scenario import load_scenario

BORINOT_JOINTS = """
[[joints]]
name = "flying_arm_2__j_bl_link1"
alias = "j1"
actuator = "torque"
home = {home1}

[[joints]]
name = "flying_arm_2__j_link1_link2"
alias = "j2"
actuator = "torque"
home = 0.8
limits = [0.3, 1.6707963267948966]
{effort}
"""


def _borinot(tmp_path, effort: str = "", home1: float = 0.0):
    path = tmp_path / "borinot_weak.toml"
    path.write_text('extends = "borinot_fa2_com"\nname = "Borinot weak elbow"\n'
                    + BORINOT_JOINTS.format(effort=effort, home1=home1))
    return path


HEXTILT_SERVOS = [("flying_arm_5__j_base_link_link_1", 0.0, ""),
                  ("flying_arm_5__j_link_1_link_2", 0.8, "limits = [0.3, 1.6707963267948966]"),
                  ("flying_arm_5__j_link_2_link_3", -0.8, ""),
                  ("flying_arm_5__j_link_3_link_4", 0.0, ""),
                  ("flying_arm_5__j_link_4_link_5", 0.0, "")]


def _hextilt_weak_servo(tmp_path, effort: float):
    """The bundled Hextilt (CoM velocity) with the elbow servo j2's effort set to ``effort``."""
    joints = "".join(
        f'\n[[joints]]\nname = "{name}"\nalias = "j{k + 1}"\nactuator = "servo"\n'
        f"bandwidth = 20.0\ndamping_ratio = 1.0\nhome = {home}\n{extra}\n"
        + (f"effort = {effort}\n" if k == 1 else "")
        for k, (name, home, extra) in enumerate(HEXTILT_SERVOS))
    path = tmp_path / "hextilt_weak.toml"
    path.write_text('extends = "hextilt_fa5_com"\nname = "Hextilt weak elbow servo"\n' + joints)
    return path


def _hextilt_torque(tmp_path):
    joints = "".join(
        f'\n[[joints]]\nname = "{name}"\nalias = "j{k + 1}"\nactuator = "torque"\n'
        f"home = {home}\n"
        for k, (name, home) in enumerate([
            ("flying_arm_5__j_base_link_link_1", 0.4),
            ("flying_arm_5__j_link_1_link_2", 0.8),
            ("flying_arm_5__j_link_2_link_3", -0.8),
            ("flying_arm_5__j_link_3_link_4", 0.5),
            ("flying_arm_5__j_link_4_link_5", -0.3)]))
    path = tmp_path / "hextilt_torque.toml"
    path.write_text('extends = "hextilt_fa5_com"\nname = "Hextilt torque arm"\n' + joints)
    return path


@pytest.mark.parametrize("which", ["borinot", "borinot_bent", "hextilt", "hextilt_servo"])
def test_hover_torques_are_pinocchios_generalized_gravity(tmp_path, which):
    path = {"hextilt": lambda: _hextilt_torque(tmp_path),
            "hextilt_servo": lambda: "hextilt_fa5_com",
            "borinot_bent": lambda: _borinot(tmp_path, home1=0.6)}.get(
                which, lambda: _borinot(tmp_path))()
    manip = load_manipulator(path)
    torques = hover_joint_torques(manip)
    assert [t.name for t in torques] == [j.alias for j in manip.joints]
    gravity = pin.computeGeneralizedGravity(manip.model, manip.model.createData(),
                                            manip.home_configuration())
    got = np.array([t.torque for t in torques])
    expected = gravity[6:]
    assert np.abs(expected).max() > 1e-2           # the arm is loaded: not a trivial zero
    assert np.allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_weak_servo_is_infeasible_at_check(tmp_path, capsys):
    """The bundled Hextilt's servos hold the arm (0.11 N m of 1 N m at the elbow); with the
    elbow's effort at 0.05 N m the platform is infeasible, the servo named."""
    manip = load_manipulator("hextilt_fa5_com")
    assert {t.actuator for t in hover_joint_torques(manip)} == {"servo"}
    weak = _hextilt_weak_servo(tmp_path, 0.05)
    assert main(["check", str(weak), "--no-prove", "--samples", "50", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["feasibility"]["status"] == "infeasible"
    assert [p for p in data["feasibility"]["problems"] if p.startswith("joint")] == [
        "joint j2: hover torque 0.1109 N m beyond its effort 0.05 N m"]
    joints = {j["name"]: j for j in data["hover_trim"]["joints"]}
    assert joints["j2"]["actuator"] == "servo" and not joints["j2"]["within_limits"]
    # feasible: exit 1 only for the sampled look's undecided Theorem 1 verdict
    assert main(["check", str(_hextilt_weak_servo(tmp_path, 1.0)), "--no-prove",
                 "--samples", "50"]) == 1
    assert "hover joint torques within their efforts" in capsys.readouterr().out


def test_weak_servo_is_infeasible_in_simulate(tmp_path):
    """A completed run of the weak-elbow Hextilt is infeasible on both back-ends: the elbow
    servo's motor gave ~0.11 N m against its 0.05; the two back-ends' torque rows agree to 9
    digits; the bundled servos' (1 N m) are within."""
    sets = ["noise=false", "ref_perturbation=false", "duration=0.3", "reference.amplitude=0.5",
            "initial.velocity=[0, 0.125, 0]"]
    rows = {}
    for backend in ("compiled", "pinocchio"):
        weak = ArmSimulation(load_scenario("scenario1", [
            f"platform={_hextilt_weak_servo(tmp_path, 0.05)}", *sets,
            f"backend={backend}"])).run()
        assert weak.status.startswith("infeasible: joint j2 demanded 0.1"), weak.status
        assert "N m against [-0.05, 0.05] N m, outside for 100.0 % of the run" in weak.status
        rows[backend] = {r["name"]: r for r in weak.config["joint_torques"]}
        assert len(rows[backend]) == 5 and rows[backend]["j2"]["excess"] > 0.05
    for name, row in rows["compiled"].items():
        ref = rows["pinocchio"][name]
        for key in ("min_thrust", "max_thrust"):
            assert abs(row[key] - ref[key]) <= 1e-9 * max(abs(ref[key]), 1e-3)
    nominal = ArmSimulation(load_scenario("scenario1", ["platform=hextilt_fa5_com",
                                                        *sets])).run()
    assert nominal.status == "completed"
    assert all(r["fraction_outside"] == 0.0 for r in nominal.config["joint_torques"])


def test_small_effort_is_infeasible_at_check(tmp_path, capsys):
    weak = _borinot(tmp_path, effort="effort = 0.05")
    assert main(["check", str(weak), "--no-prove", "--samples", "100", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["feasibility"]["status"] == "infeasible"
    assert any(p.startswith("joint j2: hover torque 0.09") and "effort 0.05 N m" in p
               for p in data["feasibility"]["problems"])
    joints = {j["name"]: j for j in data["hover_trim"]["joints"]}
    assert not joints["j2"]["within_limits"] and joints["j1"]["within_limits"]
    # feasible: exit 1 only for the sampled look's undecided Theorem 1 verdict
    assert main(["check", str(_borinot(tmp_path)), "--no-prove", "--samples", "100"]) == 1
    out = capsys.readouterr().out
    assert "verdict: undecided" in out and "feasibility: feasible" in out
    assert "hover joint torques within their efforts" in out


@pytest.mark.parametrize("backend", ["compiled", "pinocchio"])
def test_small_effort_is_infeasible_in_simulate(tmp_path, backend):
    sets = ["noise=false", "ref_perturbation=false", "duration=0.5", f"backend={backend}"]
    weak_file = _borinot(tmp_path, "effort = 0.05")
    weak = ArmSimulation(load_scenario("scenario1", [f"platform={weak_file}", *sets])).run()
    assert weak.status.startswith("infeasible: joint j2 demanded 0.0")
    assert "N m against [-0.05, 0.05] N m, outside for 100.0 % of the run" in weak.status
    assert "limits.max_thrust_outside_fraction" in weak.status
    row = {r["name"]: r for r in weak.config["joint_torques"]}["j2"]
    assert row["fraction_outside"] == 1.0 and row["excess"] > 0.03
    nominal = ArmSimulation(load_scenario("scenario1", [f"platform={_borinot(tmp_path)}",
                                                        *sets])).run()
    assert nominal.status == "completed"
    assert all(r["fraction_outside"] == 0.0 for r in nominal.config["joint_torques"])


def test_cli_simulate_weak_joint_is_exit_1(tmp_path, capsys):
    weak = _borinot(tmp_path, effort="effort = 0.05")
    args = ["simulate", "scenario1", "--set", f"platform={weak}", "--set", "noise=false",
            "--set", "ref_perturbation=false", "--set", "duration=0.3",
            "--out", str(tmp_path / "run")]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "warning: quad-io: joint j2 demanded 0.09 N m, outside [-0.05, 0.05] N m" in err
    assert "run quad-io (seed 0) infeasible: joint j2 demanded" in err
