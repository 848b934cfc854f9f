"""The exact outer loop over PX4 as a scenario controller (``controller = "quad-io-px4"``, issue 29
item 4): the in-package run reproduces the standalone script's flight (an independent plant
integration: the script's CasADi RK4 on the rigid body, the simulator's Pinocchio plant),
Scenario 2's contact with it, what it refuses, and the issue's "Done when" chain from the CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _analysis import analysis_module

from ioext_pin.cli import main
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import load_platform
from ioext_pin.px4.composite import build_composite
from ioext_pin.px4.parameters import Px4Parameters
from ioext_pin.sim import simulate
from ioext_pin.sim.result import SimResult
from ioext_pin.sim.simulation import build_controller
from ioext_pin.studies.setup import load_scenario
from ioext_pin.studies.statistics import force_task_metrics

PX4 = ['internal={kind="px4", parameters={MPC_USE_HTE=0}}']


def test_in_package_loop_reproduces_the_script() -> None:
    """6 s of Scenario 1 without noise or perturbations: the RMS and max velocity error after
    5 s of ``ioext simulate``'s run equal the script's to 1 % (the script samples at the ticks,
    the simulator every step; the plants are integrated by different code)."""
    script = analysis_module("px4_outer_loop")
    model = load_platform(None)
    params = Px4Parameters.from_mapping({"MPC_USE_HTE": 0.0}, "test")
    expected = script.fly(model, model, params, "exact", 0, 6.0, build_composite(model, params),
                          4, 6.0, q=0.0)
    run = simulate(load_scenario("scenario1", [*PX4, "controller=quad-io-px4", "duration=6",
                                               "noise=false", "ref_perturbation=false"]))
    assert run.status == "completed" and run.config["backend"] == "pinocchio"
    info = run.config["controller_info"]
    assert info["kind"] == "quad-io-px4" and info["composite_relative_degree"] == [4, 4, 4, 3, 3, 3]
    idx = [run.output_names.index(n) for n in ("vx", "vy", "vz")]
    got = script._metrics({"t": list(run.t), "v": list(run.y[:, idx]),
                           "vd": list(run.yd[:, idx]), "rpy": list(run.x[:, 6:9]),
                           "inside": []}, run.status)
    for key in ("rms_velocity_error", "max_velocity_error", "rms_roll_pitch_deg"):
        assert got[key] == pytest.approx(expected[key], rel=1e-2), key
    assert got["rms_velocity_error"] < 0.01          # tracking, not a hover


def test_slow_poles_stop_the_run_singular() -> None:
    """With the engine's default poles -3 (``px4_outer.pole = 3``) the loop's Γ goes singular
    at the mirror's state (the script's failure, docs/flightlogs-px4.md): the run stops
    ``singular`` there, its arrays truncated before the step, exit code 1; the poles are
    recorded with the run."""
    from ioext_pin.sim.status import exit_code

    run = simulate(load_scenario("scenario1", [*PX4, "controller=quad-io-px4", "duration=7",
                                               "ref_perturbation=false", "px4_outer.pole=3",
                                               "limits.max_attitude_deg=89",
                                               "limits.max_velocity_error=50",
                                               "limits.max_attitude_error_deg=180"]))
    assert run.status.startswith("singular at t = ") and "PX4 composite" in run.status
    stop = float(run.status.split("t = ")[1].split(" s")[0])
    assert 0.5 < stop < 7.0 and run.t_end < stop and len(run.t) == len(run.x)
    assert exit_code([run.status]) == 1
    info = run.config["controller_info"]
    assert (info["pole"], info["rate_hz"], info["substeps"]) == (3.0, 250.0, 4)
    assert run.config["px4_outer"] == {"pole": 3.0, "rate_hz": 250.0, "substeps": 4,
                                        "contact_rate": True}


def test_the_loop_ticks_at_its_rate() -> None:
    """``px4_outer.rate_hz = 125`` with ``dt = 1 ms``: the setpoints PX4 receives (recorded,
    no perturbation) change only every 8th step, on the ticks, and do change there; the rate
    and substeps are recorded with the run."""
    run = simulate(load_scenario("scenario1", [*PX4, "controller=quad-io-px4", "duration=0.5",
                                               "noise=false", "ref_perturbation=false",
                                               "px4_outer.rate_hz=125", "px4_outer.substeps=2"]))
    assert run.status == "completed"
    refs = run.internal_reference
    steps = np.flatnonzero(np.any(np.diff(refs, axis=0) != 0.0, axis=1)) + 1
    assert len(steps) > 10 and np.all(steps % 8 == 0)
    info = run.config["controller_info"]
    assert (info["rate_hz"], info["substeps"], info["pole"]) == (125.0, 2, 6.0)


@pytest.mark.parametrize("setting, problem", [
    ("px4_outer.pole=0", "px4_outer.pole must be in (0, 1000]"),
    ("px4_outer.pole=-6", "px4_outer.pole must be in (0, 1000]"),
    ("px4_outer.rate_hz=300", "px4_outer.rate_hz = 300 Hz is not 1 / (dt"),
    ("px4_outer.rate_hz=2000", "px4_outer.rate_hz = 2000 Hz is not 1 / (dt"),
    ("px4_outer.substeps=0", "px4_outer.substeps must be in [1, 100]"),
    ("px4_outer.substeps=2.5", "px4_outer.substeps must be an integer"),
    ("px4_outer.poles=6", "unknown key 'px4_outer.poles' (did you mean 'pole'?)"),
    ("px4_outer.rate_hz=nan", "px4_outer.rate_hz must be finite"),
])
def test_bad_loop_settings_are_one_line_exit_2(setting: str, problem: str, capsys) -> None:
    code = main(["simulate", "scenario1", "--set", "controller=quad-io-px4", "--set", PX4[0],
                 "--set", setting])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and problem in err, err


def test_refused_without_px4_inside() -> None:
    with pytest.raises(ConfigError, match="kind = \"px4\""):
        build_controller("quad-io-px4", load_scenario("scenario1", []))
    with pytest.raises(ConfigError, match="whole number"):
        simulate(load_scenario("scenario1", [*PX4, "controller=quad-io-px4", "duration=0.1",
                                             "dt=0.0015"]))
    # the rate is checked against dt when the run is built from another scenario's controller
    with pytest.raises(ConfigError, match="whole number"):
        simulate(load_scenario("scenario1", [*PX4, "controller=quad", "duration=0.1",
                                             "px4_outer.rate_hz=300"]), controller="quad-io-px4")


@pytest.mark.slow                 # 9 s of Scenario 2 on the Python Pinocchio plant: ~11 s CPU
def test_scenario2_contact_force_from_the_wall_model() -> None:
    """Scenario 2 with the exact outer loop over PX4 (noise off, 9 s): the vehicle flies the
    line at 3 m/s (within 0.05 m/s from 2 to 7 s) and reaches the wall; the recorded normal
    force is the wall's Hunt-Crossley law at the recorded tip depth and its finite-difference
    rate (an independent evaluation, 2 %). (It does not settle: the loop bounces on the wall
    and later loses the attitude, docs/flightlogs-px4.md.)"""
    from ioext_pin.sim.scenario import load_scenario as raw

    run = simulate(load_scenario("scenario2", [*PX4, "controller=quad-io-px4", "duration=9",
                                               "noise=false", "ref_perturbation=false"]))
    wall = raw("scenario2").wall
    assert wall is not None and run.in_contact.any()
    n = np.asarray(wall.normal)
    depth = run.tip_position @ n - wall.offset
    rate = np.gradient(depth, run.t)
    fn = -(run.contact_force @ n)
    assert np.all(fn[depth < 0.0] == 0.0)
    inside = depth > 1e-4
    law = wall.stiffness * depth[inside] ** 1.5 + wall.damping * depth[inside] ** 1.5 * rate[
        inside]
    assert np.clip(law, 0.0, None) == pytest.approx(fn[inside], rel=2e-2, abs=1e-2)
    free = (run.t > 2.0) & (run.t < 7.0)
    assert not run.in_contact[free].any()
    assert np.abs(run.y[free, run.output_names.index("vy")] - 3.0).max() < 0.05


FORCE = [*PX4, "controller=quad-io-px4", 'reference.kind="force"', "initial.position=[0,18,10]"]


def test_force_task_controller() -> None:
    """The force task over PX4 builds on the composite with the tool tip's contact states, its
    slots at the composite's degrees (the order-4 slot the command's), and the thrust
    integral's gain ``thrust_factor (L3 L2 - L1) / L3^2`` of ``(s + 6)^4``."""
    controller = build_controller("quad-io-px4", load_scenario("scenario2", FORCE))
    problem = controller.composite()
    assert problem.contact_tip == pytest.approx((0.0, 0.5, 0.0))
    assert {"fc_y", "dfc_y"} <= set(problem.state_names)
    assert controller.slot_degrees() == (4, 4, 4, 3, 3, 3)
    assert controller.thrust_gain() == pytest.approx(0.25 * (24 * 216 - 864) / 24 ** 2)
    assert build_controller("quad-io-px4", load_scenario("scenario2", PX4)).composite() \
        .contact_tip is None


@pytest.mark.slow
def test_force_task_over_px4_holds_the_wall() -> None:
    """Scenario 2's force task over PX4, noise off, 30 s: the approach slows to the wall, the
    tool touches it after 11-13 s, and from 3 s later to the end holds the normal force within
    10 % of 5 N (``force_task_metrics``' ``held``) while roll stays below 2 deg (the contact
    moment fed forward with its rate; with ``px4_outer.contact_rate = false`` roll passes 4
    deg within 16 s). Without the damping's share of the contact rate in the order-3 slot the
    23 rad/s contact mode grew and the wall was lost at 20 s (docs/flightlogs-px4.md)."""
    quiet = ["noise=false", "ref_perturbation=false"]
    run = simulate(load_scenario("scenario2", [*FORCE, *quiet, "duration=30"]))
    assert run.status == "completed"
    metrics = force_task_metrics(run, 5.0, hold_delay=3.0)
    assert 11.0 < metrics["t_first_contact"] < 13.0
    assert metrics["held"] and run.in_contact[run.t >= metrics["t_first_contact"] + 3.0].all()
    assert metrics["mean_force"] == pytest.approx(5.0, rel=1e-3)
    held = simulate(load_scenario("scenario2", [*FORCE, *quiet, "duration=16",
                                                "px4_outer.contact_rate=false"]))
    assert np.degrees(np.abs(held.x[:, 6])).max() > 4.0


needs_cc = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                              reason="no C compiler or make")


@pytest.mark.slow
@needs_cc
def test_done_when_chain_from_the_cli(tmp_path: Path, capsys) -> None:
    """Issue 29's "Done when": a simulated PX4 flight with PX4's defaults changed, written as a
    ULog by ``ioext simulate --ulog``; ``ioext check --internal that.ulg`` analyses it (a
    verdict, exit 0 or 1); ``ioext simulate`` flies the outer loop over PX4 with those
    parameters (completed); ``ioext export --target px4 --ulog that.ulg`` exports it (the exact
    loop over PX4) and ``make -C DIR test`` passes."""
    changed = {"MPC_USE_HTE": 0, "MPC_XY_VEL_P_ACC": 2.0, "MC_ROLLRATE_P": 0.17,
               "MPC_THR_HOVER": 0.46}
    table = ", ".join(f"{k}={v}" for k, v in changed.items())
    first = tmp_path / "flight"
    assert main(["simulate", "scenario1", "--set", "controller=quad", "--set",
                 f'internal={{kind="px4", parameters={{{table}}}}}', "--set", "duration=3",
                 "--ulog", "--out", str(first)]) == 0
    log = first / "scenario1_quad.ulg"
    assert log.is_file()
    capsys.readouterr()
    code = main(["check", "--internal", str(log), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code in (0, 1) and report["verdict"]      # a verdict, not bad input or a crash
    assert report["relative_degree"]["theorem"] == [4, 4, 4, 3, 3, 3]
    assert report["px4"]["parameters_changed"] == pytest.approx(changed)
    flown = tmp_path / "outer"
    assert main(["simulate", "scenario1", "--set", "controller=quad-io-px4", "--set",
                 f'internal={{kind="px4", parameters="{log}"}}', "--set", "duration=6",
                 "--json", "--out", str(flown)]) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert [r["status"] for r in runs] == ["completed"]
    saved = SimResult.load(flown / "scenario1_quad-io-px4.npz").config["controller_info"]
    flew = saved["internal"]["changed"]
    assert {k: flew[k] for k in changed} == pytest.approx(changed)
    export = tmp_path / "export"
    assert main(["export", "--target", "px4", "--ulog", str(log), "--out", str(export)]) == 0
    done = subprocess.run(["make", "-C", str(export), "test"], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "ioext_px4_test: exact loop" in done.stdout     # the exact loop over PX4 exported
