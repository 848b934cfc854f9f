"""The truer plant of ``[realism]`` against independent computations: the motor lag's step
response (the analytic exponential), body drag (the closed-form terminal velocity), rotor drag
(the force by hand), the command delay (the shifted command of the same run), the estimator
(its recursion on the recorded states, the noise's statistics); both back-ends agree."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.sim import load_scenario, simulate
from ioext_pin.sim.plant import PinocchioPlant, PlantParameters, casadi_plant, plant_size
from ioext_pin.sim.realism import PlantDynamics

PLATFORM = load_platform(bundled_platform("quad_io"))
PARAMS = PlantParameters.from_platform(PLATFORM)


def hover_state(params: PlantParameters, thrust: float) -> np.ndarray:
    x = np.zeros(params.n_state)
    x[2] = 10.0
    x[12] = thrust
    return x


def integrate(dynamics: PlantDynamics, x0: np.ndarray, t_end: float,
              held: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The plant alone (zero torque command and inputs) by SciPy's adaptive RK45."""
    plant = casadi_plant(PARAMS, None, dynamics)
    k = PARAMS.n_aux
    held = np.zeros(0) if held is None else held

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return np.asarray(plant(x, np.zeros(4), np.zeros(k), np.zeros(PARAMS.n_noise),
                                PARAMS.theta, held)[0]).ravel()

    sol = solve_ivp(rhs, (0.0, t_end), x0, rtol=1e-11, atol=1e-12, dense_output=True)
    return sol.t, sol.y.T


def test_motor_lag_step_response_is_the_exponential() -> None:
    tau = 0.03
    dyn = PlantDynamics(motor_time_constant=tau)
    weight = PARAMS.mass * PARAMS.gravity
    x0 = np.concatenate([hover_state(PARAMS, weight), np.zeros(PARAMS.n_rotors)])  # motors off
    assert x0.size == plant_size(PARAMS, dyn)
    t, xs = integrate(dyn, x0, 0.15)
    setpoint = np.concatenate([PARAMS.mixer @ [weight, 0, 0, 0], np.zeros(PARAMS.n_aux)])
    expected = setpoint[None, :] * -np.expm1(-t[:, None] / tau)
    np.testing.assert_allclose(xs[:, PARAMS.n_state:], expected, rtol=1e-7, atol=1e-9)


def test_per_rotor_time_constants() -> None:
    names = PARAMS.rotor_names
    taus = np.linspace(0.01, 0.06, len(names))
    dyn = PlantDynamics(motor_time_constant=0.5,
                        motor_time_constants=tuple(zip(names[1:], taus[1:].tolist())))
    assert dyn.time_constants(names).tolist() == [0.5] + taus[1:].tolist()
    weight = PARAMS.mass * PARAMS.gravity
    x0 = np.concatenate([hover_state(PARAMS, weight), np.zeros(PARAMS.n_rotors)])
    t, xs = integrate(dyn, x0, 0.1)
    setpoint = np.concatenate([PARAMS.mixer @ [weight, 0, 0, 0], np.zeros(PARAMS.n_aux)])
    tau = dyn.time_constants(names)
    np.testing.assert_allclose(xs[:, PARAMS.n_state:], setpoint * -np.expm1(-t[:, None] / tau),
                               rtol=1e-7, atol=1e-9)
    scenario = load_scenario("scenario1", [
        "duration=0.01", f"realism.motor_time_constants.{names[0]}x=0.02"])
    with pytest.raises(ConfigError, match=f"did you mean '{names[0]}'"):
        simulate(scenario)
    with pytest.raises(ConfigError, match="has no motor time constant"):
        PlantDynamics(motor_time_constants=((names[0], 0.02),)).time_constants(names)


def test_body_drag_reaches_the_closed_form_terminal_velocity() -> None:
    d1, d2 = (0.1, 0.2, 0.4), (0.02, 0.03, 0.05)
    dyn = PlantDynamics(drag_linear=d1, drag_quadratic=d2)
    _, xs = integrate(dyn, hover_state(PARAMS, 0.0), 40.0)            # no thrust: a fall
    weight = PARAMS.mass * PARAMS.gravity
    terminal = (-d1[2] + math.sqrt(d1[2] ** 2 + 4 * d2[2] * weight)) / (2 * d2[2])
    assert xs[-1, 5] == pytest.approx(-terminal, rel=1e-7)
    assert np.abs(xs[-1, [3, 4, 6, 7, 8, 9, 10, 11]]).max() < 1e-9   # straight down, no spin


def test_rotor_drag_force_by_hand() -> None:
    c = 0.02
    dyn = PlantDynamics(rotor_drag=c)
    plant = casadi_plant(PARAMS, None, dyn)
    weight = PARAMS.mass * PARAMS.gravity
    x = hover_state(PARAMS, weight)
    x[3:6] = (1.5, -0.7, 0.4)
    xdot = np.asarray(plant(x, np.zeros(4), np.zeros(2), np.zeros(6), PARAMS.theta,
                            np.zeros(0))[0]).ravel()
    # level, no rotation, vertical legacy rotors carrying m g, idle auxiliary rotors: the drag
    # is -c (sum |T|) v in the rotor plane, i.e. horizontal
    expected = np.array([-c * weight * 1.5, -c * weight * -0.7, 0.0]) / PARAMS.mass
    np.testing.assert_allclose(xdot[3:6], expected, rtol=1e-12, atol=1e-14)


def test_backends_agree_on_the_truer_plant_rhs() -> None:
    dyn = PlantDynamics(motor_time_constant=0.02, delay=0.002, drag_linear=(0.1, 0.2, 0.3),
                        drag_quadratic=(0.05, 0.04, 0.1), rotor_drag=0.01)
    plant = casadi_plant(PARAMS, None, dyn)
    reference = PinocchioPlant(PLATFORM, PARAMS, None, dyn)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.concatenate([rng.normal(size=PARAMS.n_state) * 0.5,
                            rng.uniform(0, 8, PARAMS.n_rotors)])
        x[12] += 20.0
        v1, u2, n = rng.normal(size=4), rng.normal(size=2), rng.normal(size=6) * 0.1
        held = rng.normal(size=6) + np.array([20, 0, 0, 0, 0, 0])
        a = np.asarray(plant(x, v1, u2, n, PARAMS.theta, held)[0]).ravel()
        b = reference.rhs(x, v1, u2, n, held)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * np.abs(b).max())


def test_delay_is_the_shifted_command() -> None:
    d = 7
    scenario = load_scenario("scenario1", ["duration=0.5", "noise=false",
                                           "ref_perturbation=false", f"realism.delay={d}e-3"])
    run = simulate(scenario)
    assert run.status == "completed"
    nl = len(PARAMS.legacy_limits)
    command = np.column_stack([run.x[:, 12], run.v1[:, 1:4]])        # f3, tau of each step
    shifted = np.vstack([np.tile([run.x[0, 12], 0, 0, 0], (d, 1)), command[:-d]])
    np.testing.assert_allclose(run.rotor_thrust[:, :nl], shifted @ PARAMS.mixer.T, rtol=1e-12,
                               atol=1e-12)
    aux = np.vstack([np.tile(run.x[0, 14:16], (d, 1)), run.x[:-d, 14:16]])
    np.testing.assert_allclose(run.rotor_thrust[:, nl:], aux, rtol=1e-12, atol=1e-12)
    undelayed = simulate(scenario.replace(realism=PlantDynamics()))
    assert np.abs(undelayed.x[-1] - run.x[-1]).max() > 1e-6           # the delay acts


def test_estimator_lag_is_the_recursion_and_noise_its_std() -> None:
    tau = 0.02
    base = ["duration=1", "noise=false", "ref_perturbation=false"]
    run = simulate(load_scenario("scenario1", base + [f"realism.estimator_time_constant={tau}"]))
    alpha = -math.expm1(-1e-3 / tau)
    xh = np.empty((len(run.t), 12))
    xh_prev = run.x[0, :12]
    for k in range(len(run.t)):
        xh_prev = xh_prev + alpha * (run.x[k, :12] - xh_prev)
        xh[k] = xh_prev
    # the Quad-IO outputs vx, vy, vz, psi, phi, theta are the received states
    np.testing.assert_allclose(run.y, xh[:, [3, 4, 5, 8, 6, 7]], rtol=1e-9, atol=1e-12)
    sigma = (0.0, 0.02, 0.001, 0.0)
    noisy = simulate(load_scenario("scenario1", base + [
        f"realism.estimator_noise={list(sigma)}"]))
    error = noisy.y - noisy.x[:, [3, 4, 5, 8, 6, 7]]
    tolerance = 4.0 / math.sqrt(2 * len(error))
    np.testing.assert_allclose(error.std(axis=0), [0.02] * 3 + [0.001] * 3, rtol=tolerance)


@pytest.mark.slow
def test_backends_agree_on_a_realistic_run() -> None:
    scenario = load_scenario("scenario1", [
        "duration=0.4", "realism.motor_time_constant=0.02", "realism.delay=0.003",
        "realism.drag_linear=[0.1, 0.2, 0.3]", "realism.rotor_drag=0.01",
        "realism.estimator_time_constant=0.005",
        "realism.estimator_noise=[1e-3, 1e-3, 5e-4, 1e-3]"])
    a, b = simulate(scenario), simulate(scenario, backend="pinocchio")
    assert a.status == b.status == "completed"
    for name in ("x", "u", "rotor_thrust", "aux_thrust", "v1"):
        ref = getattr(b, name)
        np.testing.assert_allclose(getattr(a, name), ref, rtol=1e-9,
                                   atol=1e-9 * np.abs(ref).max())
    assert a.config["realism"]["motor_time_constant"] == 0.02


def test_realism_keys_validated() -> None:
    with pytest.raises(ConfigError, match="did you mean 'motor_time_constant'"):
        load_scenario("scenario1", ["realism.motor_time_constnt=0.1"])
    with pytest.raises(ConfigError, match="must be >= 0"):
        load_scenario("scenario1", ["realism.delay=-0.01"])
    with pytest.raises(ConfigError, match="whole number of control steps"):
        load_scenario("scenario1", ["realism.delay=0.0015"])
    with pytest.raises(ConfigError, match="list of 4 numbers"):
        load_scenario("scenario1", ["realism.estimator_noise=[1, 2]"])


def test_default_realism_leaves_the_plant_as_it_was() -> None:
    assert not PlantDynamics().active
    plain = casadi_plant(PARAMS, None)
    x = hover_state(PARAMS, 20.0)
    x[3:6] = (1.0, 2.0, -0.5)
    with_defaults = casadi_plant(PARAMS, None, PlantDynamics())
    a = plain(x, np.ones(4), np.ones(2), np.ones(6), PARAMS.theta)[0]
    b = with_defaults(x, np.ones(4), np.ones(2), np.ones(6), PARAMS.theta, ca.DM.zeros(0))[0]
    assert np.array_equal(np.asarray(a), np.asarray(b))
