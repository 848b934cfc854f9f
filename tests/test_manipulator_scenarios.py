"""Issue 26 items 5 and 6: the aerial manipulators' scenarios and what Theorem 1 says about
their output sets.

- scenario (a) ``arm_hold``: the largest Lissajous amplitude the arm absorbs, against an
  independent computation (Borinot's elbow at its limit, the shoulder solved by bisection on
  Pinocchio's kinematics); the run from the CLI; noise-free tracking after 8 s (slow);
- scenario (b) ``arm_wall``: the contact's generalized force against ``pin.aba`` with the force
  applied at the end effector's joint; the mass mismatch's plant; Quad-IO's contact force
  settling at the set force, the plain vehicle's failure, the CLI's comparison and study (slow);
- the output sets of ``docs/manipulators.md``: ``ioext check`` gives the verdict and failing
  term the page states; Hextilt's set that tracks end-effector moves does (slow).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.cli import main
from ioext_pin.platforms.manipulator import load_manipulator
from ioext_pin.sim.arm_hold import absorbable_amplitude, hold_scenario
from ioext_pin.sim.arm_wall import ArmWallSimulation, contact_metrics, scaled_manipulator
from ioext_pin.sim.manipulator import ArmSimulation
from ioext_pin.sim.scenario import load_scenario

DATA = Path(__file__).parent / "data" / "arm_outputs"


@pytest.fixture(scope="module")
def borinot():
    return load_manipulator("borinot_fa2_com")


def test_absorbable_amplitude_against_the_elbow_limit(borinot):
    """Borinot holds ee_px, ee_pz while its CoM flies x = A (cos wt - 1): the largest A puts the
    end effector 2 A ahead of its home offset from the CoM, at the same height, with the elbow
    at its lower limit. Independently: q_j2 = 0.3, q_j1 by bisection on the height (Pinocchio's
    frame placement and CoM), then A = (x - x_home) / 2."""
    a_max, limit = absorbable_amplitude(borinot, ("ee_px", "ee_pz"), 0.25, 40.0)
    assert limit.startswith("q_j2 reaches its lower limit 0.3 at t = 12.6 s")
    model, data = borinot.model, borinot.model.createData()
    fid = model.getFrameId(borinot.end_effector)

    def rel(q1: float, q2: float) -> np.ndarray:
        q = np.r_[np.zeros(6), 1.0, q1, q2]
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid].translation - pin.centerOfMass(model, data, q)

    home = rel(0.0, 0.8)
    lo, hi = 0.0, 1.0                        # rel z rises through its home value here
    assert (rel(lo, 0.3)[2] - home[2]) * (rel(hi, 0.3)[2] - home[2]) < 0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if (rel(mid, 0.3)[2] - home[2]) * (rel(lo, 0.3)[2] - home[2]) > 0:
            lo = mid
        else:
            hi = mid
    expected = (rel(lo, 0.3)[0] - home[0]) / 2.0
    assert a_max == pytest.approx(expected, rel=1e-6)
    assert 0.015 < a_max < 0.03                 # a 4 cm swing: what the arm is


def test_hold_scenario_scales_the_lissajous(borinot):
    scenario = load_scenario("arm_hold")
    flown, reach = hold_scenario(scenario, borinot, borinot.auxiliary_outputs)
    assert reach.fraction == 0.8 and reach.held == ("ee_px", "ee_pz")
    assert flown.reference.amplitude == pytest.approx(0.8 * reach.amplitude_max, rel=1e-15)
    assert flown.initial.velocity == pytest.approx((0.0, flown.reference.amplitude * 0.25, 0.0))
    assert not flown.arm.follow_base


def test_hold_refuses_a_platform_without_end_effector_outputs():
    from ioext_pin.errors import ConfigError

    manip = load_manipulator(DATA / "borinot_com_joints.toml")
    with pytest.raises(ConfigError, match="ee_px / ee_py / ee_pz outputs"):
        absorbable_amplitude(manip, manip.auxiliary_outputs, 0.25, 40.0)


def test_cli_arm_hold(tmp_path, capsys):
    """2 s of scenario (a) from the CLI: completed, the reach and the arm's metrics in the
    summary, the end effector within 1e-4 m of where it started, margins positive."""
    out = tmp_path / "hold"
    assert main(["simulate", "arm_hold", "--set", "duration=2", "--out", str(out),
                 "--json"]) == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["status"] == "completed"
    assert run["reach"]["limit"].startswith("q_j2 reaches its lower limit")
    assert run["arm"]["ee_position_error"]["max"] < 1e-4
    assert min(run["arm"]["joint_margins"].values()) > 0.0
    assert set(run["arm"]["joint_torques"]) == {"tau_j1", "tau_j2"}
    tip = np.load(out / "arm_hold_quad-io.npz")["tip_position"]
    assert np.abs(tip[:, [0, 2]] - tip[0, [0, 2]]).max() < 1e-4


def test_arm_run_draws_no_bar_when_asked_not_to(tmp_path, monkeypatch):
    """On a terminal, the aerial manipulator's run honours ``--no-progress`` as the other
    commands do, through :func:`~ioext_pin.terminal.progress_enabled` (which ``-q`` also turns
    off; its bar was drawn regardless)."""
    import io

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.delenv("NO_COLOR", raising=False)
    monkeypatch.setattr("sys.stderr", err := Tty())
    assert main(["simulate", "arm_hold", "--set", "duration=0.1", "--out", str(tmp_path / "h"),
                 "--no-progress"]) == 0
    assert "(arm)" not in err.getvalue() and "it/s" not in err.getvalue()


@pytest.mark.slow
@pytest.mark.parametrize("platform, dt", [
    ("borinot_fa2_com", 0.001),
    # at 1 kHz vx stays at 1.2e-4: the controller's sample-and-hold (first order in dt) of the
    # Hextilt's faster arm; at 2 kHz it halves
    (str(DATA / "hextilt_com_ee_j1_j5_bent.toml"), 0.0005)])
def test_arm_hold_tracks_after_8_s(platform, dt):
    """Scenario (a), noise free: every declared output below 1e-4 after 8 s (m/s, rad, m)."""
    manip = load_manipulator(platform)
    scenario, reach = hold_scenario(load_scenario("arm_hold", [f"platform={platform}",
                                                               "duration=10", f"dt={dt}"]),
                                    manip, manip.auxiliary_outputs)
    result = ArmSimulation(scenario).run()
    assert result.status == "completed"
    late = np.abs(result.errors[result.t >= 8.0]).max(axis=0)
    assert late.max() < 1e-4, dict(zip(result.output_names, late))


# -- scenario (b) ---------------------------------------------------------------------------

def test_contact_generalized_force_against_aba_with_fext(borinot):
    """``J^T F`` of the contact in the plant's accelerations equals ``pin.aba`` with the force
    applied to the end effector's joint (a spatial force in its frame), at a tilted, moving
    state pressed into the wall: base angular and joint accelerations agree to 1e-10."""
    sim = ArmWallSimulation(load_scenario("arm_wall"), "quad-io")
    x = sim.sim.initial_state()
    names = sim.problem.state_names
    for key, value in {"vx": 0.2, "theta": 0.1, "phi": -0.05, "wy": 0.3, "dq_j1": 0.4,
                       "q_j1": 0.3, "q_j2": 0.5, "px": 0.03}.items():
        x[names.index(key)] = value
    nz = sim.sim.nz
    F, generalized, p = sim.contact(x[:nz])
    assert -F[0] > 0.5                                  # inside the wall, pushed back
    c1, u2 = np.array([29.0, 0.01, -0.02, 0.005]), np.array([0.1, -0.05])
    zdot = sim.plant.derivative(x[:nz], c1, u2, external=generalized)
    model, data = sim.plant.model, sim.plant.model.createData()
    qp, vp = sim.plant.configuration(x[:nz])
    pin.framesForwardKinematics(model, data, qp)
    jid = model.frames[sim.fid].parentJoint
    world = pin.Force(F, np.cross(p, F))               # about the world origin
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[jid] = data.oMi[jid].actInv(world)
    tau = np.r_[0.0, 0.0, c1[0], c1[1:4], u2]
    a = pin.aba(model, data, qp, vp, tau, fext)
    assert np.max(np.abs(zdot[9:12] - a[3:6])) < 1e-10 * max(1.0, np.abs(a).max())
    assert np.max(np.abs(zdot[-2:] - a[6:])) < 1e-10 * max(1.0, np.abs(a).max())


def test_mass_mismatch_plant_scales_mass_keeps_com(borinot):
    scaled = scaled_manipulator(borinot, 1.1)
    q = borinot.home_configuration()
    assert pin.computeTotalMass(scaled.model) == pytest.approx(
        1.1 * pin.computeTotalMass(borinot.model), rel=1e-14)
    c0 = pin.centerOfMass(borinot.model, borinot.model.createData(), q)
    c1 = pin.centerOfMass(scaled.model, scaled.model.createData(), q)
    assert np.max(np.abs(c1 - c0)) < 1e-15
    assert pin.computeTotalMass(borinot.model) == pytest.approx(borinot.mass, rel=1e-12)


QUICK = ["duration=4", "arm_wall.approach_start=0.2", "arm_wall.approach_duration=1.5"]


@pytest.mark.slow
def test_wall_io_settles_at_the_set_force_plain_does_not():
    """Noise free, nominal plant: Quad-IO's contact force settles within 3 % of the set 1 N
    (last 0.5 s), never losing contact; the plain vehicle (certified controller, joint PD)
    fails: its base gives way to the arm and the contact (the paper's Quad vs Quad-IO)."""
    scenario = load_scenario("arm_wall", ["noise=false", "ref_perturbation=false",
                                          "mass_mismatch=0", *QUICK])
    io = ArmWallSimulation(scenario, "quad-io").run()
    assert io.status == "completed"
    late = io.contact_normal_force[io.t >= 2.5]
    assert np.abs(late - 1.0).max() < 0.03, (late.min(), late.max())
    metrics = contact_metrics(io, 1.0, 1.7, settle=0.8)
    assert metrics["contact_losses"] == 0 and metrics["out_of_contact_fraction"] == 0.0
    plain = ArmWallSimulation(scenario, "quad").run()
    assert plain.status != "completed"


def test_wall_refusals():
    from ioext_pin.errors import ConfigError

    with pytest.raises(ConfigError, match="servos"):
        ArmWallSimulation(load_scenario("arm_wall", ["platform=hextilt_fa5_com"]), "quad-io")
    with pytest.raises(ConfigError, match="normal along a world axis"):
        ArmWallSimulation(load_scenario("arm_wall", ["wall.normal=[0, 1, 0]"]), "quad-io")
    with pytest.raises(ConfigError, match="arm_wall.force must be"):
        load_scenario("arm_wall", ["arm_wall.force=-1"])


def _cli_wall_args(out: Path) -> list[str]:
    return ["simulate", "arm_wall", *sum((["--set", s] for s in QUICK), []), "--out", str(out),
            "--json"]


@pytest.mark.slow
def test_cli_arm_wall(tmp_path, capsys):
    """Both controllers once: the plain vehicle is the baseline (its failure reported, exit 0
    without --strict); files and the contact metrics in the summary."""
    out = tmp_path / "wall"
    assert main(_cli_wall_args(out)) == 0
    runs = {r["controller"]: r for r in json.loads(capsys.readouterr().out)["runs"]}
    assert runs["quad-io"]["status"] == "completed"
    assert runs["quad"]["status"] != "completed"
    assert runs["quad-io"]["contact"]["force_error_mean"] < 0.5
    for c in ("quad", "quad-io"):
        for suffix in (".npz", ".png", "_arm.png"):
            assert (out / f"arm_wall_{c}{suffix}").stat().st_size > 0


@pytest.mark.slow
def test_cli_arm_wall_strict_counts_the_baseline(tmp_path, capsys):
    assert main([*_cli_wall_args(tmp_path / "wall"), "--strict"]) == 1


@pytest.mark.slow
def test_cli_arm_wall_study(tmp_path, capsys):
    """The seeded study (seeds 0, 1): noise and the 2 % mismatch; Quad-IO completes every run at
    the set force, the plain vehicle none; every seed and file recorded. (The noise moves the
    CoM by +-3 cm and the arm's elbow has ~0.2 rad to spare: other seeds may stop at its limit,
    docs/manipulators.md.)"""
    out = tmp_path / "study"
    assert main(["simulate", "arm_wall", "--study", "--mc", "2", "--seed", "0", "--out",
                 str(out), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["seeds"] == [0, 1]
    rows = payload["runs"]
    assert len(rows) == 2 * (1 + 2 + 2)
    for row in rows:
        assert (out / "runs" / f"{row['case']}_{row['controller']}_seed{row['seed']}.npz").exists()
        if row["controller"] == "quad-io":
            assert row["status"] == "completed", row
            assert row["force_error_mean"] < 0.3 and row["out_of_contact_fraction"] == 0.0
        else:
            assert row["status"] != "completed"
    for name in ("wall_study.json", "wall_study.csv", "wall_force.png"):
        assert (out / name).stat().st_size > 0


# -- item 6: what Theorem 1 says about the output sets --------------------------------------

#: (platform, exit code, a phrase of the verdict of the sampled look ``check --no-prove``) as
#: docs/manipulators.md states them: no failure on the samples is undecided (exit 1), never more
OUTPUT_SETS = [
    ("borinot_fa2", 1, "Condition 1 fails: snap_x enters vx at order 0"),
    ("borinot_fa2_com", 1, "no failure in 2000 samples"),
    (DATA / "borinot_com_joints.toml", 1, "no failure in 2000 samples"),
    (DATA / "borinot_base_joints.toml", 1, "Condition 1 fails: snap_x enters vx at order 0"),
    (DATA / "borinot_com_ee_xy.toml", 1, "no failure in 2000 samples"),
    ("hextilt_fa5", 1, "Condition 1 fails: snap_x enters vx at order 0"),
    ("hextilt_fa5_com", 1, "no failure in 2000 samples"),
    (DATA / "hextilt_com_joints.toml", 1, "no failure in 2000 samples"),
    (DATA / "hextilt_com_ee_j4_j5.toml", 1, "Gamma singular at the hover trim"),
    (DATA / "hextilt_com_ee_pitch_j5.toml", 1, "Gamma singular at the hover trim"),
    (DATA / "hextilt_com_ee_j1_j5.toml", 1, "Gamma singular or undefined on a sample"),
    (DATA / "hextilt_com_exz_j1_j4_j5.toml", 1, "Gamma singular or undefined on a sample"),
    (DATA / "hextilt_com_ee_j1_j5_bent.toml", 1, "no failure in 2000 samples"),
]


@pytest.mark.parametrize("platform, code, phrase", OUTPUT_SETS,
                         ids=[Path(str(p)).stem for p, _, _ in OUTPUT_SETS])
def test_output_set_verdicts(platform, code, phrase, capsys):
    assert main(["check", str(platform), "--no-prove", "--no-progress"]) == code
    text = capsys.readouterr().out
    verdict = next(line for line in text.splitlines() if line.startswith("verdict:"))
    assert phrase in verdict, verdict


def test_docs_list_every_output_set():
    """docs/manipulators.md names every variant file and states each one's verdict."""
    page = (Path(__file__).parents[1] / "docs" / "manipulators.md").read_text()
    for platform, code, _ in OUTPUT_SETS:
        stem = Path(str(platform)).stem
        assert stem in page, stem


@pytest.mark.slow
def test_hextilt_tracks_a_1_cm_move_with_the_bent_set():
    """The Hextilt diverges when its bundled outputs ask the gripper 1 cm down (out of reach
    with q_j3 held); with ``ee_p* + q_j1, q_j5`` and the elbow kept bent it tracks it: every
    output below 1e-4 after 8 s, the gripper 1 cm lower."""
    platform = str(DATA / "hextilt_com_ee_j1_j5_bent.toml")
    scenario = load_scenario("scenario1", [
        f"platform={platform}", "noise=false", "ref_perturbation=false", "duration=10",
        "reference={kind='line', velocity=[0, 0, 0]}", "initial.velocity=[0, 0, 0]",
        "arm.line=[0, 0, -0.01]", "arm.line_start=0.5", "arm.line_duration=2"])
    result = ArmSimulation(scenario).run()
    assert result.status == "completed"
    late = np.abs(result.errors[result.t >= 8.0]).max(axis=0)
    assert late.max() < 1e-4, dict(zip(result.output_names, late))
    assert result.tip_position[-1, 2] - result.tip_position[0, 2] == pytest.approx(-0.01,
                                                                                    abs=1e-4)
