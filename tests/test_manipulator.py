"""Issue 26: aerial manipulators from example-robot-data's URDFs as they are installed.

- platform files with [[joints]]: the vehicle at home (the flight controller's m_c, J_c) against
  Pinocchio's composite inertia of the free model at home; limits from the URDF; one-line errors
  with did-you-mean;
- the composite problem: relative degrees, Conditions 1 and 2 as ``ioext check`` reports them
  (the base-velocity reading violates Condition 1, the CoM reading satisfies it exactly; an output
  set that makes Gamma singular is reported violated);
- ``y^(rho) = w``: at 20 random states per robot the compensator's ``u`` is applied to the *true*
  dynamics written with Pinocchio alone (``crba``/``nonLinearEffects``, ``centerOfMass``, frame
  placements; the certified controller as the black box it is, with gains of its own) and each
  output's derivatives along that flow (central differences, Richardson-extrapolated) are
  compared with the engine's ``y^(k)`` and with ``w``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.cli import main
from ioext_pin.engine.systems import InternalController
from ioext_pin.errors import PlatformError
from ioext_pin.platforms.manipulator import load_manipulator
from ioext_pin.platforms.manipulator_plant import ManipulatorPlant
from ioext_pin.platforms.manipulator_problem import ManipulatorProblem, load_any_problem
from ioext_pin.platforms.model import load_platform

URDF = Path(__file__).resolve().parents[1] / "urdf"


def _file(name: str) -> Path:
    return URDF / f"{name}.toml"


@pytest.fixture(scope="module")
def problems() -> dict[str, ManipulatorProblem]:
    return {name: ManipulatorProblem(load_manipulator(_file(name)))
            for name in ("borinot_fa2", "borinot_fa2_com", "hextilt_fa5_com")}


# --- platform files ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["borinot_fa2", "hextilt_fa5"])
def test_vehicle_at_home_is_pinocchios_composite_body(name):
    """m_c, J_c (the vehicle with the arm locked at home) = the composite rigid-body inertia of
    the free multibody model at its home configuration (pin.crba's base block)."""
    manip = load_manipulator(_file(name))
    model = manip.model
    M = pin.crba(model, model.createData(), manip.home_configuration())
    mass = M[0, 0]
    cross = -M[0:3, 3:6] / mass                        # [c]x, c the CoM in the base frame
    com = np.array([cross[2, 1], cross[0, 2], cross[1, 0]])
    inertia_com = M[3:6, 3:6] + mass * cross @ cross
    vehicle = manip.vehicle
    assert vehicle.mass == pytest.approx(mass, rel=1e-12)
    assert np.allclose(vehicle.com, com, rtol=0, atol=1e-12 * np.linalg.norm(com) + 1e-15)
    assert np.max(np.abs(vehicle.inertia - inertia_com)) < 1e-12 * np.max(np.abs(inertia_com))


def test_joints_take_the_urdf_limits_and_the_srdf_end_effector():
    manip = load_manipulator(_file("borinot_fa2"))
    assert [j.alias for j in manip.joints] == ["j1", "j2"]
    assert manip.end_effector == "flying_arm_2__ee"
    j1 = manip.joints[0]
    assert (j1.lower, j1.upper, j1.effort) == pytest.approx((-1.6707963267948966,
                                                             1.6707963267948966, 2.5))
    assert manip.joints[1].home == 0.8 and j1.home == 0.0
    assert manip.model.nv == 6 + 2
    hextilt = load_manipulator(_file("hextilt_fa5"))
    assert hextilt.end_effector == "flying_arm_5__gripper"
    assert [j.actuator for j in hextilt.joints] == ["servo"] * 5
    assert [j.effort for j in hextilt.joints] == [1.0, 1.0, 0.3, 0.3, 0.3]
    assert hextilt.joints[1].lower == 0.3


def _variant(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "arm.toml"
    path.write_text(f'extends = "{_file("borinot_fa2")}"\n{body}')
    return path


@pytest.mark.parametrize("body, message", [
    ('[[joints]]\nname = "flying_arm_2__j_bl_link1"\nactuatr = "torque"\n',
     "unknown key 'actuatr' (did you mean 'actuator'?)"),
    ('[[joints]]\nname = "flying_arm_2__j_bl_lnk1"\nactuator = "torque"\n',
     "did you mean 'flying_arm_2__j_bl_link1'?"),
    ('[[joints]]\nname = "flying_arm_2__j_bl_link1"\nactuator = "servo"\n',
     "a servo needs 'bandwidth'"),
    ('[[joints]]\nname = "flying_arm_2__j_bl_link1"\nactuator = "torque"\nlimits = [-2.0, 1.0]\n',
     "inside the URDF's"),
    ('[[joints]]\nname = "flying_arm_2__j_bl_link1"\nactuator = "torque"\neffort = 3.0\n',
     "must be at most the URDF's 2.5"),
    ('[[joints]]\nname = "flying_arm_2__j_bl_link1"\nactuator = "magic"\n', "must be one of"),
    ('[outputs]\nauxiliary = ["ee_pzz"]\n', "did you mean 'ee_pz'?"),
    ('[manipulator]\nend_effector = "flying_arm_2__e"\n', "did you mean 'flying_arm_2__ee'?"),
])
def test_bad_joint_entries_are_one_line(tmp_path, body, message):
    path = _variant(tmp_path, body)
    with pytest.raises(PlatformError) as exc:
        load_manipulator(path)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_arm_joint_left_free_without_joints_is_refused(tmp_path):
    """Only the declared joint stays free: the other arm joint, neither locked nor declared, is
    refused (the rigid-platform rule), and the rigid loader refuses a manipulator's file."""
    path = _variant(tmp_path, "")
    text = path.read_text().replace("[[joints]]", "")
    path.write_text(text + '[[joints]]\nname = "flying_arm_2__j_bl_link1"\nactuator = "torque"\n'
                           '[outputs]\nauxiliary = ["q_flying_arm_2__j_bl_link1"]\n')
    with pytest.raises(PlatformError, match="movable joints stay free: flying_arm_2__j_link1"):
        load_manipulator(path)
    with pytest.raises(PlatformError, match=r"declares \[\[joints\]\]"):
        load_platform(_file("borinot_fa2"))


def test_cli_bad_manipulator_file_exit_2(tmp_path, capsys):
    path = _variant(tmp_path, '[outputs]\nauxiliary = ["ee_pzz"]\n')
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ee_pzz" in err


# --- Theorem 1 on the two robots ----------------------------------------------------------------

def test_relative_degrees(problems):
    assert problems["borinot_fa2_com"].relative_degree == (3, 3, 3, 2, 2, 2)
    assert problems["hextilt_fa5_com"].relative_degree == (3, 3, 3, 2, 2, 2, 2, 2, 2)


@pytest.mark.parametrize("name, verdict, condition1, primary", [
    ("borinot_fa2", "violated", "violated", [1, 1, 1, 2]),
    ("borinot_fa2_com", "undecided", "holds", [3, 3, 3, 2]),
    ("hextilt_fa5_com", "undecided", "holds", [3, 3, 3, 2]),
])
def test_check_verdicts(name, verdict, condition1, primary, capsys):
    """The base's velocity is reached by the controller's own torques at once (the arm puts
    the CoM off the base origin): relative degree 1, not the design's 3, Condition 1 fails on
    ``L_snap_x vx``; the CoM's velocity keeps the design's relative degree, exactly. Sampled
    (``--no-prove``: Condition 1 and the relative degrees are exact either way): no failure on
    the samples is undecided, exit 1; the proof is
    :func:`test_the_proof_finds_the_manipulators_singular_states`'."""
    assert main(["check", str(_file(name)), "--samples", "300", "--no-prove", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["verdict"] == verdict
    assert data["relative_degree"]["primary"] == primary
    c1 = data["condition1"]
    assert (c1["holds"] if condition1 == "holds" else not c1["holds"])
    if condition1 == "violated":
        failing = [t for t in c1["terms"] if t["status"] == "nonzero"]
        assert {"output": "vx", "input": "snap_x", "order": 0} in [
            {k: t[k] for k in ("output", "input", "order")} for t in failing]
    else:
        assert all(t["structural_zero"] for t in c1["terms"])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["borinot_fa2_com", "hextilt_fa5_com"])
def test_the_proof_finds_the_manipulators_singular_states(name, capsys):
    """``check`` (the proof by default) on the CoM-output manipulators: Γ is singular at states
    inside the default envelope (on this machine found at the arm's joint limit q_j2 = 0.3 rad,
    raw sigma_min 5e-12 against sigma_max 890 on borinot), which the 2000 samples miss. The
    counterexample is checked independently: inside the envelope, and numpy's SVD of Γ there,
    equilibrated with the printed scales, below the threshold."""
    problem = load_any_problem(_file(name))
    assert main(["check", str(_file(name)), "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    c2 = data["condition2"]
    assert data["verdict"] == "violated" and c2["status"] == "violated"
    assert c2["holds"] is False
    cex = c2["proof"]["counterexample"]
    x = np.array([cex["state"][n] for n in problem.state_names])
    lo, hi = problem.default_envelope.bounds(problem)
    assert np.all(lo <= x) and np.all(x <= hi)
    scale = c2["equilibration"]
    G = (np.array(scale["row_scale"])[:, None] * problem.Gamma(x)
         * np.array(scale["col_scale"])[None, :])
    assert np.linalg.svd(G, compute_uv=False)[-1] <= scale["singular_sigma"]
    assert c2["sigma_min_equilibrated"] > scale["singular_sigma"]   # the samples miss it


def test_singular_output_set_is_reported_violated(capsys, tmp_path):
    """Hextilt's joints 1-3 turn about parallel axes: the gripper's position with q_j4 and q_j5
    leaves one direction to nothing, Gamma has rank 8 of 9 everywhere."""
    path = tmp_path / "hextilt_bad.toml"
    path.write_text(f'extends = "{_file("hextilt_fa5_com")}"\n'
                    '[outputs]\nauxiliary = ["ee_px", "ee_py", "ee_pz", "q_j4", "q_j5"]\n')
    assert main(["check", str(path), "--samples", "100", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["verdict"] == "violated"
    assert data["condition2"]["rank_min"] == 8


# --- y^(rho) = w on the true dynamics --------------------------------------------------------

def _closed_loop(problem: ManipulatorProblem, plant: ManipulatorPlant,
                 controller: InternalController, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``x'`` of the compact state under the outer loop's ``u = [u1, u2]`` (static joint
    commands): the certified controller as a black box, the plant Pinocchio's."""
    assert all(j.integrators == 0 for j in problem.manipulator.joints)
    names, n1 = problem.state_names, problem.system.n1
    v1 = controller(x[:n1], problem.reference_assignment(x, u[:4]))
    f3, df3 = x[names.index("f3")], x[names.index("df3")]
    zdot = plant.derivative(x[:n1 - 2], np.r_[f3, v1[1:4]], u[4:])
    xdot = np.r_[zdot, df3, v1[0]]
    assert xdot.size == problem.n
    return xdot


def _flow_derivative(g, x: np.ndarray, F: np.ndarray, h: float) -> np.ndarray:
    """d/dt g(x(t)) at t = 0 for x' = F: central differences, Richardson-extrapolated."""
    def central(step: float) -> np.ndarray:
        return (g(x + step * F) - g(x - step * F)) / (2 * step)
    return (4 * central(h / 2) - central(h)) / 3


@pytest.mark.parametrize("name", ["borinot_fa2_com", "hextilt_fa5_com"])
def test_output_derivatives_are_w_on_the_true_dynamics(problems, name):
    problem = problems[name]
    rng = np.random.default_rng(2026)
    gains = [np.poly(-rng.uniform(1.0, 4.0, size=r))[1:][::-1] for r in problem.rho1]
    controller = InternalController(problem.system, gains)
    plant = ManipulatorPlant(problem.manipulator)
    rho = problem.relative_degree
    offsets = np.r_[0, np.cumsum(rho)]
    lo, hi = problem.default_envelope.bounds(problem)
    worst = 0.0
    for _ in range(20):
        x = lo + (hi - lo) * rng.uniform(0.2, 0.8, size=problem.n)
        w = rng.normal(size=problem.p)
        u = problem.compensator(x, w)
        F = _closed_loop(problem, plant, controller, x, u)
        derivs = problem.output_derivatives(x)
        y0 = plant.outputs(x[:problem.system.n1 - 2], problem.output_names)
        for i, r in enumerate(rho):
            assert abs(derivs[offsets[i]] - y0[i]) <= 1e-12 * max(1.0, abs(y0[i]))
        h = 3e-2 / max(1.0, float(np.max(np.abs(F))))   # O(h^4) error ~1e-11, round-off below
        dd = _flow_derivative(problem.output_derivatives, x, F, h)
        for i, r in enumerate(rho):
            chain = derivs[offsets[i]:offsets[i] + r]
            expected = np.r_[chain[1:], w[i]]
            got = dd[offsets[i]:offsets[i] + r]
            scale = max(1.0, float(np.max(np.abs(expected))))
            worst = max(worst, float(np.max(np.abs(got - expected))) / scale)
    print(f"{name}: worst relative error of y^(k+1) and w along the true flow {worst:.3g}")
    assert worst < 1e-9, worst


def _reference(problem: ManipulatorProblem, y0: np.ndarray):
    """Desired output slots (orders 0..r_i): sinusoids about the hover values, small enough for
    the arms' reach (a velocity integrates to a 5 mm displacement), offset from hover so that
    every output starts with an error."""
    rho = problem.relative_degree
    omega = np.linspace(0.5, 1.0, problem.p)
    kinds = ["v" if n in ("vx", "vy", "vz") else "p" if n.startswith("ee_p") else "angle"
             for n in problem.output_names]
    amp = np.array([{"v": 0.005 * w, "angle": 0.05, "p": 0.005}[k] for k, w in zip(kinds, omega)])
    offset = np.array([{"v": 0.0, "angle": 0.02, "p": 0.003}[k] for k in kinds])
    phase = np.array([np.pi / 2 if k == "v" else 0.0 for k in kinds])

    def yd(t: float) -> np.ndarray:
        return np.array([(y0[i] + offset[i] if k == 0 else 0.0)
                         + amp[i] * omega[i] ** k * np.sin(omega[i] * t + phase[i] + k * np.pi / 2)
                         for i, r in enumerate(rho) for k in range(r + 1)])
    return yd


@pytest.mark.slow
@pytest.mark.parametrize("name", ["borinot_fa2_com", "hextilt_fa5_com"])
def test_noise_free_tracking_on_the_true_dynamics(problems, name):
    """The outer loop (tracking law with the default gains, the compensator, the reference
    assignment into the certified controller with gains of its own) flies Pinocchio's dynamics
    from the hover trim for 10 s: every declared output tracks to below 1e-4 after 8 s."""
    from scipy.integrate import solve_ivp

    from ioext_pin.engine.tracking import TrackingGains, tracking_law

    problem = problems[name]
    rng = np.random.default_rng(8)
    controller = InternalController(problem.system, [np.poly(-rng.uniform(1.0, 4.0, size=r))
                                                     [1:][::-1] for r in problem.rho1])
    plant = ManipulatorPlant(problem.manipulator)
    rho = problem.relative_degree
    first = np.r_[0, np.cumsum(rho)][:-1]
    first_d = np.r_[0, np.cumsum(np.array(rho) + 1)][:-1]
    gains = TrackingGains.defaults(problem.output_names, rho)
    x0 = problem.hover_trim_state()
    yd = _reference(problem, problem.output_derivatives(x0)[first])

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        w = tracking_law(gains, yd(t), problem.output_derivatives(x))
        return _closed_loop(problem, plant, controller, x, problem.compensator(x, w))

    sol = solve_ivp(rhs, (0.0, 10.0), x0, rtol=1e-9, atol=1e-10,
                    t_eval=np.linspace(8.0, 10.0, 41))
    assert sol.status == 0, sol.message
    errors = np.array([yd(t)[first_d] - plant.outputs(x[:problem.system.n1 - 2],
                                                      problem.output_names)
                       for t, x in zip(sol.t, sol.y.T)])
    late = np.abs(errors).max(axis=0)
    assert late.max() < 1e-4, dict(zip(problem.output_names, late))
