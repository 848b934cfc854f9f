"""Issue 26: ``ioext simulate`` of an aerial manipulator (:mod:`ioext_pin.sim.manipulator`).

- the true plant (``ManipulatorPlant``, the problem's chart: RPY, world velocity of the
  regulated point) integrated by the simulator's RK4 against Pinocchio's ``aba`` integrated
  independently (free-flyer quaternion chart, local velocity, SciPy's DOP853);
- the arm's reference: every slot the time derivative of the one below it;
- closed loop, noise free: every declared output tracks its reference on the nominal plant;
- the CLI: files, JSON, the status vocabulary and exit codes, one-line refusals.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from ioext_pin.cli import main
from ioext_pin.platforms.manipulator_plant import rpy_rates
from ioext_pin.platforms.manipulator_problem import load_manipulator_problem
from ioext_pin.sim.arm_reference import ArmMotion, ArmReference
from ioext_pin.sim.manipulator import ArmSimulation
from ioext_pin.sim.reference import LissajousReference
from ioext_pin.sim.result import SimResult
from ioext_pin.sim.scenario import load_scenario

STEPS = 2400   # RK4 steps over 0.6 s (the arm swings fast: O(h^4) below 1e-9)
QUIET = ["noise=false", "ref_perturbation=false"]


@pytest.fixture(scope="module")
def borinot():
    return load_manipulator_problem("borinot_fa2_com")


def _scenario(platform: str, *sets: str):
    return load_scenario("scenario1", [f"platform={platform}", *QUIET, *sets])


@pytest.mark.parametrize("name", ["borinot_fa2", "borinot_fa2_com"])
def test_plant_integration_against_pinocchio_aba(name):
    """Constant thrust, body torque and joint torques for 0.6 s from a tilted, moving state:
    the simulator's RK4 on the problem's chart lands where Pinocchio's aba, integrated in its
    own free-flyer chart, lands (base position, attitude, joints)."""
    problem = load_manipulator_problem(name)
    sim = ArmSimulation(_scenario(name), problem)
    model = problem.manipulator.model
    data = model.createData()
    x = sim.initial_state()
    names = problem.state_names
    for key, value in {"vx": 0.3, "vy": -0.2, "vz": 0.1, "phi": 0.1, "theta": -0.15,
                       "psi": 0.4, "wx": 0.2, "wy": -0.1, "wz": 0.3, "dq_j1": 0.5,
                       "dq_j2": -0.4}.items():
        x[names.index(key)] = value
    v1 = np.array([0.0, 0.02, -0.03, 0.01])           # d2f3 = 0: f3 stays constant
    u2 = np.array([0.05, -0.08])
    T, steps = 0.6, STEPS
    xs = x.copy()
    for _ in range(steps):
        xs = sim._step(xs, v1, u2, T / steps, 1)
    nz = sim.nz
    q0, v0 = sim.plant.configuration(x[:nz])
    tau = np.r_[0.0, 0.0, x[names.index("f3")], v1[1:4], u2]

    def rhs(_t, s):
        q, v = s[:model.nq].copy(), s[model.nq:]
        q[3:7] /= np.linalg.norm(q[3:7])
        qx, qy, qz, qw = q[3:7]                         # Pinocchio's order: x y z w
        wx, wy, wz = v[3:6]
        dquat = 0.5 * np.array([qw * wx + qy * wz - qz * wy, qw * wy + qz * wx - qx * wz,
                                qw * wz + qx * wy - qy * wx, -(qx * wx + qy * wy + qz * wz)])
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        return np.r_[R @ v[:3], dquat, v[6:], pin.aba(model, data, q, v, tau)]

    sol = solve_ivp(rhs, (0.0, T), np.r_[q0, v0], method="DOP853", rtol=1e-12, atol=1e-13)
    assert sol.status == 0
    qT = sol.y[:model.nq, -1]
    qT[3:7] /= np.linalg.norm(qT[3:7])
    q_sim, _ = sim.plant.configuration(xs[:nz])
    assert np.max(np.abs(q_sim[:3] - qT[:3])) < 1e-8
    R_sim = pin.Quaternion(q_sim[3:7]).toRotationMatrix()
    R_aba = pin.Quaternion(qT[3:7]).toRotationMatrix()
    assert np.max(np.abs(R_sim - R_aba)) < 1e-8
    assert np.max(np.abs(q_sim[7:] - qT[7:])) < 1e-8
    assert np.max(np.abs(q_sim[:3] - q0[:3])) > 1e-2     # it moved


def test_rpy_rates_invert_the_papers_T():
    """``rpy_rates`` (Pinocchio's closed-form inverse) is ``dPhi/dt`` with
    ``Omega = T(Phi) dPhi/dt``, ``T`` written out as in the paper (the forward product, no
    inverse), to a few ulps of ``Omega`` times ``T``'s condition number."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        phi, theta, psi = rng.uniform(-1.4, 1.4, 3)
        omega = rng.normal(size=3)
        T = np.array([[1.0, 0.0, -np.sin(theta)],
                      [0.0, np.cos(phi), np.cos(theta) * np.sin(phi)],
                      [0.0, -np.sin(phi), np.cos(theta) * np.cos(phi)]])
        back = T @ rpy_rates(np.array([phi, theta, psi]), omega)
        bound = 16 * np.finfo(float).eps * np.linalg.cond(T) * np.max(np.abs(omega))
        assert np.max(np.abs(back - omega)) <= bound


def test_arm_reference_slots_are_derivatives():
    """Each slot is the time derivative of the one below it (central differences), for the
    followed path with a line move, across the move's start and middle."""
    outputs = ("vx", "vy", "vz", "psi", "ee_px", "ee_vz", "q_j1")
    rho = (3, 3, 3, 2, 2, 1, 2)
    ref = ArmReference(LissajousReference(amplitude=2.0, frequency=0.4),
                       ArmMotion(line=(0.1, -0.05, 0.2), line_start=0.2, line_duration=1.0),
                       outputs, rho, np.array([0, 0, 0, 0.3, 1.5, -0.1, 0.7]))
    dt, slots = 1e-3, []
    for _ in range(900):
        slots.append(ref.slots())
        ref.advance(dt)
    slots = np.array(slots)
    offsets = np.r_[0, np.cumsum(np.array(rho) + 1)]
    for i, r in enumerate(rho):
        block = slots[:, offsets[i]:offsets[i + 1]]
        derivative = (block[2:, :-1] - block[:-2, :-1]) / (2 * dt)
        scale = max(1.0, float(np.abs(block[:, 1:]).max()))
        assert np.max(np.abs(derivative - block[1:-1, 1:])) < 1e-4 * scale, outputs[i]
    first = offsets[:-1]
    assert slots[0, first[4]] == 1.5 and slots[0, first[6]] == 0.7
    # ee_px in closed form: the Lissajous' x displacement A (cos(w t) - 1) plus the line's
    # 0.1 s(tau), s = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7
    t = 899 * dt
    tau = (t - 0.2) / 1.0
    s_tau = 35 * tau ** 4 - 84 * tau ** 5 + 70 * tau ** 6 - 20 * tau ** 7
    expected = 1.5 + 2.0 * (np.cos(0.4 * t) - 1.0) + 0.1 * s_tau
    assert slots[-1, first[4]] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_closed_loop_tracks_the_nominal_plant(borinot):
    """Noise free, from the reference's initial state: the base flies a straight line at
    0.3 m/s while the end effector moves 5 cm forward and 3 cm up. Every output stays within
    5e-4 of its reference (m/s, rad, m) on Pinocchio's plant, the joints move, and the residual
    is the controller's sample-and-hold: halving dt halves it (first order), so it is no model
    error."""
    worst = {}
    for dt in (0.002, 0.001):
        scenario = _scenario("borinot_fa2_com", "duration=2", f"dt={dt}",
                             "reference={kind='line', velocity=[0.3, 0, 0]}",
                             "initial.velocity=[0.3, 0, 0]", "arm.line=[0.05, 0, 0.03]",
                             "arm.line_start=0.3", "arm.line_duration=1.2")
        result = ArmSimulation(scenario, borinot).run()
        assert result.status == "completed"
        errors = np.abs(result.errors).max(axis=0)
        worst[dt] = errors.max()
        assert errors.max() < 5e-4, dict(zip(result.output_names, errors))
        q = result.x[:, [result.state_names.index(n) for n in ("q_j1", "q_j2")]]
        assert np.ptp(q, axis=0).min() > 0.05
    assert 1.6 < worst[0.002] / worst[0.001] < 2.5, worst


def test_arm_out_of_reach_stops_at_the_joint_limits(borinot):
    """The end effector asked 20 cm forward while the base hovers: the elbow stretches until it
    leaves its limits (0.3 rad, off the stretched singularity): ``stopped by the joint
    limits``, the arrays truncated before that sample, the last joint value inside."""
    scenario = _scenario("borinot_fa2_com", "duration=2", "reference={kind='line', "
                         "velocity=[0, 0, 0]}", "initial.velocity=[0, 0, 0]",
                         "arm.line=[0.2, 0, 0]", "arm.line_start=0.1", "arm.line_duration=1")
    result = ArmSimulation(scenario, borinot).run()
    assert result.status.startswith("stopped by the joint limits at t = ")
    assert "q_j2 = " in result.status and "outside [0.3, 1.671]" in result.status
    q2 = result.x[:, result.state_names.index("q_j2")]
    assert q2.min() >= 0.3 and q2[-1] < 0.31 and result.t_end < 2.0


@pytest.mark.slow
@pytest.mark.parametrize("name, sets", [
    # Scenario 1's Lissajous from its 0.25 m/s initial error, the end effector moving 3 cm
    ("borinot_fa2_com", ("arm.line=[0.03, 0.02, -0.02]",)),
    # a smaller Lissajous started on its velocity, the arm holding (Hextilt's end-effector
    # moves are an open problem: README, aerial manipulators)
    ("hextilt_fa5_com", ("reference.amplitude=0.5", "initial.velocity=[0, 0.125, 0]")),
])
def test_noise_free_tracking_after_8_s(name, sets):
    """Below 1e-4 after 8 s for every declared output (m/s, rad, m), noise free, 1 kHz."""
    result = ArmSimulation(_scenario(name, "duration=10", *sets)).run()
    assert result.status == "completed"
    late = np.abs(result.errors[result.t >= 8.0]).max(axis=0)
    assert late.max() < 1e-4, dict(zip(result.output_names, late))


def test_cli_simulate_manipulator(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["simulate", "scenario1", "--set", "platform=borinot_fa2_com", "--set", "duration=0.5",
            *sum((["--set", s] for s in QUIET), []), "--out", str(out), "--json"]
    assert main(args) == 0
    payload = json.loads(capsys.readouterr().out)
    run = payload["runs"][0]
    assert run["status"] == "completed" and run["t_end"] == pytest.approx(0.5)
    assert set(run["errors"]) == {"vx", "vy", "vz", "psi", "ee_px", "ee_pz"}
    for suffix in (".npz", ".png", "_arm.png"):
        assert (out / f"scenario1_quad-io{suffix}").stat().st_size > 0
    loaded = SimResult.load(out / "scenario1_quad-io.npz")
    assert "q_j2" in loaded.state_names and loaded.x.shape == (501, 18)
    assert json.loads((out / "summary.json").read_text())["runs"][0]["status"] == "completed"


def test_cli_manipulator_singular_is_exit_1(tmp_path, capsys):
    """A condition-number limit below Gamma's: ``singular at t = 0.000 s`` (the vocabulary),
    exit 1, the run saved truncated before the bad sample."""
    args = ["simulate", "scenario1", "--set", "platform=borinot_fa2_com", "--set", "duration=0.2",
            "--set", "limits.max_condition=1.0", *sum((["--set", s] for s in QUIET), []),
            "--out", str(tmp_path / "run"), "--json"]
    assert main(args) == 1
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["status"].startswith("singular at t = 0.000 s: cond(Gamma)")


@pytest.mark.parametrize("setting, word", [("noise=true", "noise = True"),
                                           ("mass_mismatch=0.1", "mass_mismatch = 0.1"),
                                           ("controller=both", "controller = 'both'"),
                                           ("duration=100000", "steps of an aerial manipulator")])
def test_cli_manipulator_refuses_unmodelled_settings(tmp_path, capsys, setting, word):
    args = ["simulate", "scenario1", "--set", "platform=borinot_fa2_com",
            *sum((["--set", s] for s in QUIET), []), "--set", setting,
            "--out", str(tmp_path / "run")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err
    assert not (tmp_path / "run").exists()
