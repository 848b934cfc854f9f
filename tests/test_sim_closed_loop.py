"""Closed-loop behaviour, status reporting and the run file."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from _platforms import heavy_platform, offset_com_platform, tilted_platform

from ioext_pin.engine.angles import wrap_angle
from ioext_pin.engine.tracking import PAPER_GAINS
from ioext_pin.sim import run_scenario, simulate
from ioext_pin.sim.result import SimResult
from ioext_pin.sim.scenario import load_scenario
from ioext_pin.sim.setup import resolve

QUIET = ["noise=false", "ref_perturbation=false"]


def test_quad_io_tracks_lissajous_with_exact_model() -> None:
    r = simulate(load_scenario("scenario1", QUIET + ["duration=12"]))
    assert r.completed and r.t_end == pytest.approx(12.0)
    late = r.t > 8.0
    assert np.abs(r.errors[late]).max() < 1e-4
    # the initial velocity error (vy(0) = 1 vs 0.75 m/s) really was there
    assert abs(r.errors[0, 1]) == pytest.approx(0.25)


def test_mass_mismatch_bias_and_integral_action() -> None:
    """10 % mass mismatch: steady vz error = L1 g dm / L0 (analysis of the z chain at rest:
    the model acceleration f3/m_n - g = g dm must be balanced by L0 e), removed by integral."""
    dm = 0.1
    base = QUIET + ["duration=15", f"mass_mismatch={dm}"]
    plain = simulate(load_scenario("scenario1", base))
    with_i = simulate(load_scenario("scenario1", base + ["integral=true"]))
    L0, L1, _ = PAPER_GAINS[3]
    predicted = L1 * 9.81 * dm / L0
    tail = plain.t > 12.0
    assert plain.errors[tail, 2].mean() == pytest.approx(-predicted, rel=1e-3)   # y - yd: sinks
    assert np.abs(with_i.errors[tail, 2]).max() < 0.02 * predicted
    assert with_i.config["controller_info"]["integral_outputs"] == ["vz"]   # scenario1.toml


def test_inertia_mismatch_barely_matters() -> None:
    """The paper's "negligible impact" of ||dJ|| = 0.3, measured with its noise on (noise-free,
    Quad-IO keeps the attitude exactly level, so the inertia cannot matter): the runs differ
    (the plant's inertia really changed) and the mean |e| of every output changes by < 1 %
    (measured, seed 0: 0.03 % (vx) .. 0.75 % (psi))."""
    exact = simulate(load_scenario("scenario1", ["duration=10"]))
    off = simulate(load_scenario("scenario1", ["duration=10", "inertia_mismatch=0.3"]))
    assert np.linalg.norm(off.config["delta_J"], 2) == pytest.approx(0.3)
    change = np.abs(off.errors - exact.errors).max(axis=0)
    assert np.all(change > 1e-5)                          # a missing mismatch gives exactly 0
    mean_exact, mean_off = np.abs(exact.errors).mean(axis=0), np.abs(off.errors).mean(axis=0)
    assert np.all(np.abs(mean_off - mean_exact) < 0.01 * mean_exact)


def test_seed_reproducible_and_recorded() -> None:
    s = load_scenario("scenario1", ["duration=1"])
    a, b, c = simulate(s, seed=5), simulate(s, seed=5), simulate(s, seed=6)
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)
    assert a.config["seed"] == 5


@pytest.mark.parametrize("overrides, kind, reason", [
    (["limits.max_speed=1.0"], "stopped by limits.max_speed", "speed"),
    (["limits.max_condition=5"], "singular", "cond(Gamma)"),
    (["initial.omega=[30, 0, 0]"], "stopped by limits.max_attitude_deg", "|phi|"),
    (["mass_mismatch=-0.5"], "stopped by limits.max_velocity_error", "velocity error"),
    (["limits.max_attitude_deg=1e300", "limits.max_speed=1e300", "limits.max_condition=1e300",
      "limits.max_velocity_error=1e300",
      "initial.omega=[1, 1, 1]",
      "initial.rpy=[0, 1.5707963267948966, 0]"], "diverged", "non-finite state"),
])
@pytest.mark.parametrize("backend", ["compiled", "pinocchio"])
def test_status_and_truncation(tmp_path: Path, overrides: list[str], kind: str, reason: str,
                               backend: str) -> None:
    r = simulate(load_scenario("scenario1", QUIET + ["duration=6"] + overrides), backend=backend)
    assert r.status.startswith(f"{kind} at t = ") and reason in r.status
    t_bad = float(r.status.split("t = ")[1].split(" s")[0])
    assert len(r.t) == round(t_bad / 0.001) and (len(r.t) == 0 or r.t_end < t_bad)
    loaded = SimResult.load(r.save(tmp_path / "run.npz"))
    for name in ("x", "y", "yd", "u", "contact_force", "tip_position", "aux_thrust",
                 "rotor_thrust"):
        assert np.all(np.isfinite(getattr(loaded, name)))


def test_condition_limit_found_between_stride_samples() -> None:
    """cond(Gamma) rises during the run; the run stops at the first sample beyond the limit,
    found by refining the coarse stride (computed here independently with numpy's SVD of the
    model's Gamma on every sample of an unlimited run)."""
    from ioext_pin.sim.status import COND_STRIDE

    setup = QUIET + ["duration=6", "controller=quad-io"]
    free = simulate(load_scenario("scenario1", setup))
    problem = resolve(load_scenario("scenario1")).platform
    from ioext_pin.platforms.quadrotor import build_problem

    Gamma = build_problem(problem).Gamma
    cond = np.array([np.linalg.cond(Gamma(x)) for x in free.x])
    threshold = 0.5 * (cond[:50].max() + cond.max())
    first = int(np.argmax(cond > threshold))
    assert 50 < first and first % COND_STRIDE != 0
    r = simulate(load_scenario("scenario1", setup + [f"limits.max_condition={float(threshold)!r}"]))
    assert r.status.startswith("singular at t = ") and "cond(Gamma)" in r.status
    assert len(r.t) == first


def test_attitude_error_limit_stops_the_tilting_quad() -> None:
    """The plain Quad tilts to accelerate (roll and pitch are not its outputs): with
    limits.max_attitude_error_deg = 1 the run stops at the first sample whose wrapped attitude
    error exceeds 1 deg (computed here from an unlimited run)."""
    setup = QUIET + ["duration=6", "controller=quad"]
    free = simulate(load_scenario("scenario1", setup))
    angles = [free.output_names.index(n) for n in ("psi", "phi", "theta")]
    err = np.degrees(np.abs(wrap_angle(free.y[:, angles] - free.yd[:, angles])).max(axis=1))
    first = int(np.argmax(err > 1.0))
    assert first > 100
    r = simulate(load_scenario("scenario1", setup + ["limits.max_attitude_error_deg=1"]))
    assert r.status.startswith("stopped by limits.max_attitude_error_deg at t = ")
    assert "attitude error" in r.status and len(r.t) == first


def test_wrap_angle_is_atan2_at_the_edges() -> None:
    a = np.array([3 * np.pi, -3 * np.pi, np.pi, -np.pi, 7.0, -7.0, 1e-3, 2 * np.pi])
    assert np.array_equal(wrap_angle(a), np.arctan2(np.sin(a), np.cos(a)))
    assert abs(wrap_angle(np.array([3 * np.pi]))[0]) == pytest.approx(np.pi)


@pytest.mark.parametrize("make", [tilted_platform, heavy_platform, offset_com_platform])
def test_users_platform_is_the_controllers_model(tmp_path: Path, make) -> None:
    """A platform that is not ours (tilted and offset auxiliary rotors; a 3.5 kg airframe with
    another inertia; a CoM off the base-link origin) as model and plant: noise-free Scenario 1
    tracks, every output's error below 1e-4 after 8 s. The tilted mounting's error is a sampling
    effect (it halves with dt: 3.4e-4 at 1 kHz, 1.7e-4 at 2 kHz), so it flies at 4 kHz."""
    path = make(tmp_path)
    dt = 0.00025 if make is tilted_platform else 0.001
    r = simulate(load_scenario("scenario1", QUIET + ["duration=10", f"dt={dt}",
                                                     f'platform="{path}"']))
    assert r.completed
    assert np.abs(r.errors[r.t > 8.0]).max() < 1e-4
    assert r.config["model_platform"]["file"] == str(path)
    assert r.config["plant_platform"]["file"] == str(path)


def test_heavy_plant_under_the_nominal_model_diverges(tmp_path: Path) -> None:
    """The 3.5 kg airframe flown with the bundled 2.25 kg model sinks (vz error ~3.6 m/s): the
    run is stopped by the velocity-error limit with the reason, not "completed" while falling."""
    path = heavy_platform(tmp_path)
    r = simulate(load_scenario("scenario1", [f'plant="{path}"']))
    assert r.status.startswith("stopped by limits.max_velocity_error")
    assert "velocity error" in r.status
    assert r.config["plant_platform"]["file"] == str(path)
    assert r.config["model_platform"]["file"].endswith("quad_io.toml")


def test_run_file_round_trip(tmp_path: Path) -> None:
    r = simulate(load_scenario("scenario2", ["duration=1", "controller=quad-io"]), seed=11)
    path = r.save(tmp_path / "run.npz")
    raw = np.load(path)
    assert set(raw.files) >= {"t", "x", "state_names", "y", "yd", "u", "contact_force",
                              "tip_position", "aux_thrust", "rotor_thrust", "rotor_names",
                              "rotor_limits", "output_names", "status", "config"}
    config = json.loads(str(raw["config"]))
    assert config["seed"] == 11 and config["controller"] == "quad-io"
    assert config["scenario"] == "scenario2" and config["platform"].endswith("quad_io.toml")
    assert config["plant"].endswith("quad_io_tool.toml")
    import hashlib

    for key, name in (("model_platform", "quad_io"), ("plant_platform", "quad_io_tool")):
        record = config[key]
        assert record["file"].endswith(f"{name}.toml") and record["urdf"].endswith(f"{name}.urdf")
        assert record["sha256"] == hashlib.sha256(Path(record["file"]).read_bytes()).hexdigest()
        assert record["urdf_sha256"] == hashlib.sha256(
            Path(record["urdf"]).read_bytes()).hexdigest()
    assert config["wall"]["normal"] == [0.0, 1.0, 0.0] and config["wall"]["offset"] == 24.6
    back = SimResult.load(path)
    assert back.status == r.status and back.state_names == r.state_names
    for name in ("t", "x", "y", "yd", "u", "contact_force", "tip_position", "aux_thrust",
                 "rotor_thrust", "rotor_limits"):
        assert np.array_equal(getattr(back, name), getattr(r, name))
    assert back.config == json.loads(json.dumps(r.config))


def test_plain_quad_commands_no_auxiliary_thrust() -> None:
    r = simulate(load_scenario("scenario1", QUIET + ["duration=3", "controller=quad"]))
    assert r.completed
    assert np.abs(r.aux_thrust).max() == 0.0 and np.abs(r.u[:, 4:]).max() == 0.0
    assert np.abs(r.errors[r.t > 2.5, :4]).max() < 0.05        # the platform does fly


@pytest.mark.slow
def test_wall_contact_quad_io_stays_level_quad_tilts() -> None:
    """Short Scenario 2 (wall moved to y = 12 m): both hit the wall at 3 m/s; Quad-IO pushes
    with its auxiliary rotor and stays level, the plain Quad has to roll to push."""
    quad, quad_io = run_scenario(load_scenario("scenario2", QUIET + ["duration=10",
                                                                     "wall.offset=12"]))
    for r in (quad, quad_io):
        assert r.in_contact.any() and r.peak_contact_force > 50.0
    contact = quad_io.t > quad_io.t[quad_io.in_contact][0]
    assert np.degrees(np.abs(quad_io.x[contact, 6:8])).max() < 5.0
    assert quad_io.aux_thrust[-1000:, 1].mean() > 5.0          # f2 presses against the wall
    assert np.degrees(np.abs(quad.x[:, 6])).max() > 10.0
    assert quad.config["seed"] == quad_io.config["seed"]


def test_contact_feedforward_matches_rigid_body_terms() -> None:
    """The fed-forward contact wrench equals, for the angles, ``T^-1 J^-1 (r x R^T F)`` reordered
    to (psi, phi, theta), and for the velocities ``R ((J^-1 tau) x f) / m`` (its effect on the
    model jerk), computed here independently with NumPy."""
    import casadi as ca
    from scipy.spatial.transform import Rotation

    from ioext_pin.platforms.model import load_platform
    from ioext_pin.sim.controllers import contact_feedforward
    from ioext_pin.sim.model import Model

    nominal = load_platform()
    model = Model.from_platform(nominal)
    rng = np.random.default_rng(3)
    x = rng.normal(scale=0.3, size=18)
    x[12], x[14:16] = 21.0, (1.5, -2.0)
    force, tip = rng.normal(size=3) * 4.0, np.array([0.0, 0.5, 0.0])
    xs, fs = ca.SX.sym("x", 18), ca.SX.sym("f", 3)
    ff = ca.Function("ff", [xs, fs], [contact_feedforward(model, xs, fs, tip)])
    got = np.asarray(ff(x, force)).ravel()
    phi, theta, psi = x[6:9]
    R = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
    tau = np.cross(tip, R.T @ force)
    alpha = np.linalg.solve(nominal.inertia, tau)
    rates = np.array([alpha[0] + (alpha[1] * np.sin(phi) + alpha[2] * np.cos(phi)) * np.tan(theta),
                      alpha[1] * np.cos(phi) - alpha[2] * np.sin(phi),
                      (alpha[1] * np.sin(phi) + alpha[2] * np.cos(phi)) / np.cos(theta)])
    assert np.allclose(got[3:6], rates[[2, 0, 1]], rtol=1e-9, atol=1e-12)
    thrust = np.array([x[14], x[15], x[12]])
    assert np.allclose(got[0:3], R @ np.cross(alpha, thrust) / nominal.mass, rtol=1e-9)


def test_force_task_gains_are_hurwitz() -> None:
    """The bundled force task's tracking gains with integral action, and the thrust-integral loop
    ``s^3 + L2 s^2 + L1 s + L1 k_T``, are Hurwitz (checked by the engine)."""
    from ioext_pin.engine.tracking import TrackingGains, hurwitz_roots_check
    from ioext_pin.studies.paper import force_task_scenario

    task = force_task_scenario(load_scenario("scenario2"))
    names = ("vx", "vy", "vz", "psi", "phi", "theta")
    rows = (task.gains.velocity,) * 3 + (task.gains.attitude,) * 3
    gains = TrackingGains(names, rows).with_integral(names)
    assert all(g > 0 for g in gains.integral)
    L0, L1, L2 = task.gains.velocity
    roots = hurwitz_roots_check("thrust integral", (L1, L2),
                                L1 * task.reference.thrust_factor * L2)
    assert np.max(roots.real) < -1.0


def test_force_law_constants_come_from_the_scenario() -> None:
    """``force_gain``, ``ramp_factor``, ``contact_damping`` and ``thrust_factor`` reach the law.
    In contact the normal acceleration slot is ``(F_cmd + k_i zeta_F) / m + k_T zeta_T - D v_n /
    m`` and the command jerk ``b^3 (F_des - F_cmd) - 3 b^2 F_cmd' - 3 b F_cmd''`` with ``b =
    ramp_factor k_i`` (written out here); the Quad's internal references use ``k_T =
    thrust_factor L2`` of the run's gains."""
    import casadi as ca

    from ioext_pin.sim.reference import ReferenceContext
    from ioext_pin.sim.simulation import build_controller

    run = resolve(load_scenario("scenario2", ["reference.kind=force", "controller=quad",
                                              "force_task.ramp_factor=3",
                                              "force_task.contact_damping=7",
                                              "force_task.thrust_factor=0.5",
                                              "force_task.force_gain=2", "wall.offset=10.5"]))
    ref, wall, tip = run.reference, run.wall, run.plant.tip
    model = build_controller("quad", run).model
    problem, mass = model.problem, model.mass
    x = np.zeros(18)
    x[1], x[4], x[12] = 10.0 - tip[1], 0.03, 22.0      # tip on the wall y = 10.5, v_n = 3 cm/s
    fc = np.array([0.0, -4.0, 0.0])                     # pushing: F_n = 4 N
    zeta = np.array([0.3, 4.5, 0.2, -0.1, 0.05])        # zeta_F, F_cmd, F_cmd', F_cmd'', zeta_T
    t, xs, fs, zs = ca.SX.sym("t"), ca.SX.sym("x", 18), ca.SX.sym("f", 3), ca.SX.sym("z", 5)
    ctx = ReferenceContext(t=t, x=xs, contact_force=fs, states=zs, degrees=(3, 3, 3),
                           index={n: i for i, n in enumerate(problem.state_names)}, mass=mass,
                           tip=np.array(tip), wall=wall, model_derivatives=ca.SX.zeros(6),
                           thrust_gain=1.7)
    slots, zdot = ref.velocity_slots(ctx)
    fn = ca.Function("f", [t, xs, fs, zs], [ca.vertcat(*slots[1]), zdot])
    vy, zdot = (np.asarray(v).ravel() for v in fn(0.0, x, fc, zeta))
    assert vy[1] == pytest.approx((zeta[1] + 2.0 * zeta[0]) / mass + 1.7 * zeta[4]
                                  - 7.0 * 0.03 / mass, rel=1e-12)
    b = 3.0 * 2.0
    assert zdot[3] == pytest.approx(b ** 3 * (ref.force - zeta[1]) - 3 * b ** 2 * zeta[2]
                                    - 3 * b * zeta[3], rel=1e-12)
    for factor in (0.5, 0.8):
        setup = run.replace(force_task=dataclasses.replace(run.force_task, thrust_factor=factor))
        setup = setup.replace(reference=dataclasses.replace(ref, thrust_factor=factor))
        controller = build_controller("quad", setup)
        assert controller.thrust_gain() == pytest.approx(factor * setup.gains.velocity[-1])


def test_package_exports_simulate_and_its_example_runs() -> None:
    """``from ioext_pin.sim import simulate`` is the function (no module shadows it), listed by
    ``dir``; the docstring example of :func:`simulate` runs as a doctest."""
    import doctest

    import ioext_pin.sim
    import ioext_pin.sim.simulation as simulation

    assert ioext_pin.sim.simulate is simulation.simulate and callable(ioext_pin.sim.simulate)
    assert {"simulate", "Simulator", "Workspace", "QuadIOController"} <= set(dir(ioext_pin.sim))
    finder = doctest.DocTestFinder()
    (test,) = [t for t in finder.find(simulation.simulate, "simulate") if t.examples]
    result = doctest.DocTestRunner().run(test, out=lambda text: None)
    assert result.failed == 0 and result.attempted == 3


def test_equal_controllers_share_one_compiled_fold() -> None:
    """Controllers are values: two builds from equal scenarios are equal, hash alike and get the
    same compiled fold; a different reference is a different controller."""
    from ioext_pin.sim.fold import compiled_fold
    from ioext_pin.sim.simulation import build_controller

    a = build_controller("quad-io", load_scenario("scenario1", ["mass_mismatch=0.1"]))
    b = build_controller("quad-io", load_scenario("scenario1", ["seed=7"]))
    assert a == b and hash(a) == hash(b) and a is not b
    key = resolve(load_scenario("scenario1")).plant_parameters.key
    assert compiled_fold(a, key, None, 0.001, 1, 50) is compiled_fold(b, key, None, 0.001, 1, 50)
    c = build_controller("quad-io", load_scenario("scenario1", ["reference.amplitude=2"]))
    assert c != a
