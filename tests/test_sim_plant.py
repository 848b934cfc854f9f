"""True plant: the two back-ends against each other, contact law and actuation mixing."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.sim import fold, simulate
from ioext_pin.sim import simulation as sim
from ioext_pin.sim.contact import Wall
from ioext_pin.sim.plant import PinocchioPlant, PlantParameters, casadi_plant
from ioext_pin.sim.scenario import load_scenario
from ioext_pin.sim.setup import resolve
from ioext_pin.sim.status import status_kind


@pytest.mark.parametrize("name", ["quad_io_tool", "quad_io_tool_tip"])
@pytest.mark.parametrize("saturation", [False, True])
def test_plant_rhs_casadi_matches_pinocchio(name: str, saturation: bool) -> None:
    platform = load_platform(bundled_platform(name)).with_mismatch(0.2, np.diag([0.1, -0.2, 0.3]))
    params = PlantParameters.from_platform(platform, saturation=saturation)
    wall = Wall(offset=0.2)
    fn = casadi_plant(params, wall)
    ref = PinocchioPlant(platform, params, wall)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.normal(size=18)
        x[12] = rng.uniform(5, 40)
        v1, u2, n = rng.normal(size=4), rng.normal(size=2), rng.normal(size=6)
        xdot, force, tip, aux, thrust = (np.asarray(v).ravel()
                                         for v in fn(x, v1, u2, n, params.theta))
        expected = ref.rhs(x, v1, u2, n)
        assert np.allclose(xdot, expected, rtol=1e-12, atol=1e-10)
        assert np.allclose(force, ref.contact_force(x), atol=1e-10)
        assert np.allclose(tip, ref.tip_motion(x)[0], atol=1e-12)
        _, ref_aux, ref_thrust = ref.actuation(x, v1, n)
        assert np.allclose(aux, ref_aux, atol=1e-12)
        assert np.allclose(thrust, ref_thrust, atol=1e-12)


def test_unsaturated_mixing_gives_commanded_wrench() -> None:
    """Without limits the legacy rotors reproduce [0, 0, f3, tau] exactly (independent check:
    Newton-Euler by hand for the lumped tool, CoM at the origin)."""
    platform = load_platform(bundled_platform("quad_io_tool"))
    params = PlantParameters.from_platform(platform)
    fn = casadi_plant(params, None)
    x = np.zeros(18)
    x[12], x[14], x[15] = 30.0, 1.0, -2.0
    tau = np.array([0.1, -0.2, 0.05])
    xdot = np.asarray(fn(x, np.r_[0.0, tau], np.zeros(2), np.zeros(6), params.theta)[0]).ravel()
    m, J = platform.mass, platform.inertia
    assert np.allclose(xdot[3:6], [1.0 / m, -2.0 / m, 30.0 / m - platform.gravity], atol=1e-12)
    assert np.allclose(xdot[9:12], np.linalg.solve(J, tau), atol=1e-12)


def test_saturation_clips_rotor_thrusts() -> None:
    platform = load_platform(bundled_platform("quad_io_tool"))
    params = PlantParameters.from_platform(platform, saturation=True)
    fn = casadi_plant(params, None)
    x = np.zeros(18)
    x[12], x[14] = 1000.0, 50.0                        # far beyond 4 x 12 N and 16 N
    xdot, _, _, aux, thrust = fn(x, np.zeros(4), np.zeros(2), np.zeros(6), params.theta)
    assert float(aux[0]) == pytest.approx(16.0)
    assert np.allclose(np.asarray(thrust).ravel(), [250.0] * 4 + [50.0, 0.0])   # demanded
    acc_z = float(xdot[5]) + platform.gravity
    assert acc_z == pytest.approx(48.0 / platform.mass)


def test_wall_contact_law_signs_and_magnitudes() -> None:
    wall = Wall(normal=(0.0, 2.0, 0.0), offset=1.0, stiffness=1e4, damping=2e3, friction=0.3,
                friction_velocity=0.01)
    assert wall.normal == (0.0, 1.0, 0.0)
    # outside, or touching: no force
    assert np.allclose(wall.force([0, 0.99, 0], [0, 5.0, 0]), 0.0)
    # static penetration of 1 cm: F_n = k d^1.5, pushing the robot back along -n
    f = np.array(wall.force([0, 1.01, 0], [0, 0, 0]))
    assert f == pytest.approx([0.0, -1e4 * 0.01 ** 1.5, 0.0])
    # moving in: damping adds b d^1.5 d_dot; pulling out fast: clipped at zero (no adhesion)
    f_in = np.array(wall.force([0, 1.01, 0], [0, 0.5, 0]))
    assert -f_in[1] == pytest.approx((1e4 + 2e3 * 0.5) * 0.01 ** 1.5)
    assert np.allclose(wall.force([0, 1.01, 0], [0, -10.0, 0]), 0.0)
    # sliding along +x and +z: friction opposes the tangential velocity, ~ mu F_n when fast
    f_slide = np.array(wall.force([0, 1.01, 0], [3.0, 0.0, -4.0]))
    fn = 1e4 * 0.01 ** 1.5
    assert np.linalg.norm(f_slide[[0, 2]]) == pytest.approx(0.3 * fn * 5 / np.sqrt(25 + 1e-4))
    assert f_slide[0] < 0 < f_slide[2]
    # regularisation: at |v_t| = v_reg the friction is 1/sqrt(2) of the Coulomb bound
    f_reg = np.array(wall.force([0, 1.01, 0], [0.01, 0.0, 0.0]))
    assert -f_reg[0] == pytest.approx(0.3 * fn / np.sqrt(2))


def test_wall_casadi_matches_numpy() -> None:
    wall = Wall(normal=(0.3, 1.0, -0.2), offset=0.5)
    p, v = ca.SX.sym("p", 3), ca.SX.sym("v", 3)
    fn = ca.Function("f", [p, v], [ca.vertcat(*wall.force(p, v, ca))])
    rng = np.random.default_rng(0)
    for _ in range(20):
        pp, vv = rng.normal(size=3), rng.normal(size=3)
        assert np.allclose(np.asarray(fn(pp, vv)).ravel(), wall.force(pp, vv), atol=1e-12)


@pytest.mark.parametrize("bad", [{"normal": (0, 0, 0)}, {"stiffness": -1.0},
                                 {"friction_velocity": 0.0}])
def test_wall_rejects_bad_parameters(bad: dict) -> None:
    with pytest.raises(ConfigError):
        Wall(**bad)


@pytest.mark.slow
def test_backends_agree_through_repeated_contact() -> None:
    """Closed loop (Quad-IO, noise, perturbations, tool-tip contact): the compiled plant and
    pinocchio.aba stay within 1e-8 through impacts, releases and new impacts. The wall 2.5 m
    away (as in test_sim_cli's JSON test: the same compiled fold) gives three impacts and
    releases in 4 s (from t = 1.17, 2.46, 3.59 s), the sequence the former 10 s run with the
    wall 14 m away showed from t = 5.1 s, at 40 % of its cost (the pinocchio back-end is a
    Python loop)."""
    scenario = load_scenario("scenario2", ["duration=4", "wall.offset=2.5", "controller=quad-io"])
    fast = simulate(scenario, backend="compiled", seed=3)
    slow = simulate(scenario, backend="pinocchio", seed=3)
    # both fly the whole run; pushing on the wall, Quad-IO asks aux_y for more than +-8 N
    assert len(fast.t) == len(slow.t) == 4001
    assert {status_kind(r.status) for r in (fast, slow)} <= {"completed", "infeasible"}
    changes = np.diff(fast.in_contact.astype(int))
    assert np.count_nonzero(changes == 1) >= 3 and np.count_nonzero(changes == -1) >= 3
    assert np.max(np.abs(fast.x - slow.x)) < 1e-8
    assert np.max(np.abs(fast.contact_force - slow.contact_force)) < 1e-6


def test_backends_agree_for_plain_quad() -> None:
    scenario = load_scenario("scenario1", ["duration=3", "controller=quad", "mass_mismatch=0.1"])
    fast = simulate(scenario, backend="compiled")
    slow = simulate(scenario, backend="pinocchio")
    assert np.max(np.abs(fast.x - slow.x)) < 1e-8


def test_rk4_substeps_are_a_loop_bit_identical_to_unrolled_steps() -> None:
    """With substeps > 1 the step function calls one RK4 function in a loop: its code does not
    grow with the substeps, and it gives the same bits as the substeps unrolled (the slow
    reference: the plant's RK4 inlined ten times into one SX graph)."""
    key = sim._loop_key(resolve(load_scenario("scenario2")), "quad-io")
    law, params = key.controller.law(), key.plant.params
    looped = fold.step_function(law, params, key.wall, key.dt, 10)
    single = fold.step_function(law, params, key.wall, key.dt, 1)
    assert key.substeps == 10 and looped.n_instructions() < single.n_instructions() + 100
    rk4 = fold._rk4_function(casadi_plant(params, key.wall), key.dt / 10)
    X, theta = ca.SX.sym("X", looped.size1_in(0)), ca.SX.sym("theta", looped.size1_in(1))
    t, n, d = (ca.SX.sym(name, looped.size1_in(i)) for i, name in ((2, "t"), (3, "n"), (4, "d")))
    ns = params.n_state
    x = X[:ns]
    contact = casadi_plant(params, key.wall)(x, ca.SX.zeros(4), ca.SX.zeros(params.n_aux), n,
                                             theta)[1]
    v1, u2 = law.function(x, t, X[ns:], d, contact)[:2]
    for _ in range(10):
        x = rk4(x, v1, u2, n, theta)
    unrolled = ca.Function("unrolled", [X, theta, t, n, d], [x])
    rng = np.random.default_rng(2)
    x0 = np.concatenate([rng.normal(0.0, 0.3, ns), np.zeros(looped.size1_in(0) - ns)])
    args = [x0, params.theta, 0.7, rng.normal(0.0, 0.1, looped.size1_in(3)),
            rng.normal(0.0, 0.01, looped.size1_in(4))]
    got = np.array(looped(*args)[0]).ravel()[:ns]
    want = np.array(unrolled(*args)).ravel()
    assert np.all(np.isfinite(want)) and np.array_equal(got, want)


def test_results_do_not_depend_on_the_fold_sizes(monkeypatch) -> None:
    """Blocks of CHUNK steps, a remainder in TAIL blocks and a padded last block: bit-identical
    to other block sizes (301 samples: 6 x 50 + 1 by default, 4 x 64 + 5 x 8 + 5 below)."""
    scenario = load_scenario("scenario1", ["duration=0.3", "mass_mismatch=0.1"])
    reference = simulate(scenario, seed=5)
    monkeypatch.setattr(fold, "CHUNK", 64)
    monkeypatch.setattr(fold, "TAIL", 8)
    other = simulate(scenario, seed=5)
    assert len(reference.t) == 301 and reference.completed
    for name in ("x", "y", "yd", "u", "aux_thrust"):
        assert np.array_equal(getattr(reference, name), getattr(other, name)), name


def test_inputs_are_the_documented_draws(monkeypatch) -> None:
    """The folds are fed rng.normal(0, q) filtered as lfilter does (f1 = f2 = 0 for the Quad)
    and exactly rng.uniform(-eps, eps), drawn after the inertia direction."""
    from scipy.signal import lfilter

    scenario = load_scenario("scenario1", ["duration=4.5", "inertia_mismatch=0.2"])
    seen = {}

    class Seen(Exception):
        pass

    class Spy(fold.Folds):
        def run(self, x0, times, noise, delta, check, sink, ready):
            ready(len(times))
            seen.update(noise=noise.copy(), delta=delta.copy())
            raise Seen

    monkeypatch.setattr(sim, "Folds", Spy)
    for controller in ("quad-io", "quad"):
        with pytest.raises(Seen):
            simulate(scenario, controller=controller, seed=9)
        rng = np.random.default_rng(9)
        sim.random_symmetric_direction(rng)
        mu = rng.normal(0.0, scenario.noise_model.q, size=(4501, 6))
        a, s = scenario.noise_model.coefficients(scenario.dt)
        noise = np.zeros((4501, 6))
        noise[1:] = lfilter([s], [1.0, -a], mu[:-1], axis=0)
        if controller == "quad":
            noise[:, :2] = 0.0
        eps = scenario.perturbation.eps
        delta = rng.uniform(-eps, eps, size=seen["delta"].shape)
        bound = 2.0 * np.finfo(float).eps * np.abs(noise).max() / (1.0 - a)  # an ulp a step
        assert np.abs(seen["noise"] - noise).max() <= bound       # (scipy may fuse mul-adds)
        assert np.array_equal(seen["noise"] == 0.0, noise == 0.0)
        assert np.array_equal(seen["delta"], delta)


def test_background_inputs_change_nothing() -> None:
    """The inputs finished in a helper thread while the fold runs (the speed-up) or all before
    the run (the plain reference): bit-identical runs, for Quad and Quad-IO."""
    scenario = load_scenario("scenario1", ["duration=5", "mass_mismatch=0.1"])
    for controller in ("quad", "quad-io"):
        runner = sim.Simulator.for_scenario(scenario, controller)
        threaded = runner.run(scenario, seed=2, background=True)
        plain = runner.run(scenario, seed=2, background=False)
        for name in ("x", "y", "yd", "u", "aux_thrust", "rotor_thrust"):
            assert np.array_equal(getattr(threaded, name), getattr(plain, name)), name


def test_result_rejects_non_finite_values(tmp_path) -> None:
    """SimResult rejects NaN and inf (also where a plain sum would overflow), and wrong row
    counts; a run file is checked on load."""
    from ioext_pin.errors import SimulationError
    from ioext_pin.sim.result import SimResult

    n = 4
    arrays = dict(t=np.arange(n) * 0.1, x=np.zeros((n, 18)), y=np.zeros((n, 6)),
                  yd=np.zeros((n, 6)), u=np.zeros((n, 6)), contact_force=np.zeros((n, 3)),
                  tip_position=np.zeros((n, 3)), aux_thrust=np.zeros((n, 2)),
                  rotor_thrust=np.zeros((n, 6)))
    names = dict(state_names=tuple(f"s{i}" for i in range(18)),
                 output_names=("vx", "vy", "vz", "psi", "phi", "theta"),
                 rotor_names=tuple("abcdef"), rotor_limits=np.zeros((6, 2)))
    good = SimResult(**arrays, status="completed", **names)
    big = dict(arrays, u=np.full((n, 6), 1e308))          # finite, but the sum overflows
    assert SimResult(**big, status="completed", **names).u.max() == 1e308
    for value in (np.nan, np.inf):
        bad = dict(arrays, y=arrays["y"].copy())
        bad["y"][2, 4] = value
        with pytest.raises(SimulationError, match="y contains non-finite"):
            SimResult(**bad, status="completed", **names)
    path = good.save(tmp_path / "run.npz")
    with np.load(path) as data:
        stored = dict(data)
    stored["x"] = stored["x"].copy()
    stored["x"][1, 3] = np.nan
    np.savez(tmp_path / "bad.npz", **stored)
    with pytest.raises(SimulationError, match="non-finite"):
        SimResult.load(tmp_path / "bad.npz")
    with pytest.raises(SimulationError, match="rows"):
        SimResult(**{**arrays, "u": np.zeros((n - 1, 6))}, status="completed", **names)
    # column views of one record block (as the simulator passes them): a NaN past the rows the
    # result keeps is not the result's business; one inside a view is
    block = np.zeros((n + 2, 12))
    block[n:] = np.nan                                     # rows after a truncated run
    views = dict(arrays, y=block[:n, 0:6], yd=block[:n, 6:12])
    assert SimResult(**views, status="completed", **names).y.shape == (n, 6)
    block[1, 7] = np.inf
    with pytest.raises(SimulationError, match="yd contains non-finite"):
        SimResult(**views, status="completed", **names)


def test_inertia_mismatch_reaches_the_plant() -> None:
    """The run's plant really flies ``J = (I + dJ) J_n``: its recorded inertia, and the angular
    acceleration of the compiled plant under a torque, are those of the mismatched body (the
    run's configuration alone cannot show it)."""
    scenario = resolve(load_scenario("scenario1", ["duration=0.01", "inertia_mismatch=0.3",
                                                   "mass_mismatch=0.1"]))
    run = simulate(scenario, seed=4)
    rng = np.random.default_rng(4)
    platform, delta_J = sim.true_platform(scenario, rng)
    J_n = scenario.plant.inertia
    assert np.linalg.norm(delta_J, 2) == pytest.approx(0.3)
    expected = 0.5 * ((np.eye(3) + delta_J) @ J_n + ((np.eye(3) + delta_J) @ J_n).T)
    assert np.allclose(run.config["true_inertia"], expected, rtol=1e-14)
    assert run.config["true_mass"] == pytest.approx(1.1 * scenario.plant.mass)
    params = PlantParameters.from_platform(platform)
    fn = casadi_plant(params, None)
    x = np.zeros(18)
    x[12] = 20.0
    tau = np.array([0.02, -0.01, 0.03])
    xdot = np.asarray(fn(x, np.r_[0.0, tau], np.zeros(2), np.zeros(6), params.theta)[0]).ravel()
    assert np.allclose(xdot[9:12], np.linalg.solve(expected, tau), rtol=1e-12)
    assert not np.allclose(xdot[9:12], np.linalg.solve(J_n, tau), rtol=1e-3)
