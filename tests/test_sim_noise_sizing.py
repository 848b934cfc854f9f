"""Actuation noise sized to the vehicle: per channel, absolute or relative (share of the hover
thrust, of the largest torque the rotors produce), on a 30 g and a 3.5 kg vehicle derived from
the bundled Quad-IO with ``extends``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.sim import load_scenario, simulate
from ioext_pin.sim.noise import ActuationNoise
from ioext_pin.sim.plant import PlantParameters

INERTIAL = ('<mass value="2.25"/>\n'
            '      <inertia ixx="0.0207" ixy="0" ixz="0" iyy="0.0207" iyz="0" izz="0.0207"/>')


def derived_vehicle(folder: Path, name: str, mass: float, thrust_max: float) -> Path:
    """``extends = "quad_io"`` with its own URDF (mass ``mass``, inertia scaled with it) and
    legacy rotors of ``thrust_max`` (N)."""
    urdf = bundled_platform("quad_io").with_suffix(".urdf").read_text()
    inertia = 0.0207 * mass / 2.25
    (folder / f"{name}.urdf").write_text(urdf.replace(INERTIAL, (
        f'<mass value="{mass!r}"/>\n      <inertia ixx="{inertia!r}" ixy="0" ixz="0" '
        f'iyy="{inertia!r}" iyz="0" izz="{inertia!r}"/>')))
    rotors = "".join(
        f'\n[[legacy_rotors]]\nframe = "{frame}"\nspin = "{spin}"\n'
        f'drag_torque_per_thrust = 0.016\nthrust_min = 0.0\nthrust_max = {thrust_max!r}\n'
        for frame, spin in (("rotor_front_left", "ccw"), ("rotor_rear_left", "cw"),
                            ("rotor_rear_right", "ccw"), ("rotor_front_right", "cw")))
    path = folder / f"{name}.toml"
    path.write_text(f'extends = "quad_io"\nname = "{name}"\nurdf = "{name}.urdf"\n{rotors}')
    return path


SHARES = {"f3": 0.02, "torque": 0.01}      # stationary std: q / sqrt(2 k) with k = 50 (exact)
K = 50.0


def realized_noise(run, params: PlantParameters) -> np.ndarray:
    """The noise the plant received, from the run's records: the demanded legacy thrusts
    (recorded with zero torque command) through the allocation, minus the thrust state."""
    nl = len(params.legacy_limits)
    wrench = run.rotor_thrust[:, :nl] @ params.allocation.T          # [f_z, tau] per sample
    return np.column_stack([wrench[:, 0] - run.x[:, 12], wrench[:, 1:4]])


@pytest.fixture(scope="module")
def vehicles(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("vehicles")
    return {"light": derived_vehicle(folder, "light_30g", 0.03, 0.16),
            "heavy": derived_vehicle(folder, "heavy_3500g", 3.5, 18.0)}


def test_relative_noise_same_share_on_30g_and_3_5kg(vehicles: dict[str, Path]) -> None:
    shares = {}
    for name, path in vehicles.items():
        q = {"f3": SHARES["f3"] * math.sqrt(2 * K), "torque": SHARES["torque"] * math.sqrt(2 * K)}
        scenario = load_scenario("scenario1", [
            f"platform={path}", "duration=20", "ref_perturbation=false",
            "noise_model.units=relative", f"noise_model.k={K}", "noise_model.discretisation=exact",
            f"noise_model.channels.f3={q['f3']}", f"noise_model.channels.torque={q['torque']}"])
        run = simulate(scenario)
        assert run.status == "completed", (name, run.status)
        platform = load_platform(path)
        params = PlantParameters.from_platform(platform)
        noise = realized_noise(run, params)[200:]        # past the 1/k = 0.02 s transient
        scale = np.concatenate([[params.mass * params.gravity], params.max_torque])
        relative = noise / scale
        shares[name] = relative
        # the realized standard deviation against the requested share, within 4 sigma of the
        # estimator of an AR(1) sequence of N samples: rel. std of s ~ sqrt((1+a^2)/(1-a^2)/(2N))
        a = math.exp(-K * scenario.dt)
        tolerance = 4.0 * math.sqrt((1 + a * a) / (1 - a * a) / (2 * len(relative)))
        requested = np.array([SHARES["f3"]] + [SHARES["torque"]] * 3)
        np.testing.assert_allclose(relative.std(axis=0), requested, rtol=tolerance)
        assert run.config["noise_channel_q"]["f3"] == pytest.approx(
            q["f3"] * params.mass * params.gravity, rel=1e-12)
    # the same seed draws the same numbers: the two vehicles' relative noise is one sequence
    np.testing.assert_allclose(shares["light"], shares["heavy"], rtol=1e-9, atol=1e-12)


def test_absolute_default_is_the_papers_q_on_every_channel() -> None:
    noise = ActuationNoise()
    q = noise.channel_q(("f1", "f2", "f3", "tau_x", "tau_y", "tau_z"), 22.0, np.ones(3))
    assert q.tolist() == [0.4] * 6
    own = ActuationNoise(channels=(("auxiliary", 0.1), ("f2", 0.3), ("tau_z", 0.05),
                                   ("torque", 0.2)))
    q = own.channel_q(("f1", "f2", "f3", "tau_x", "tau_y", "tau_z"), 22.0, np.ones(3))
    assert q.tolist() == [0.1, 0.3, 0.4, 0.2, 0.2, 0.05]


def test_relative_scales_are_hover_thrust_and_max_rotor_torque() -> None:
    params = PlantParameters.from_platform(load_platform(bundled_platform("quad_io")))
    noise = ActuationNoise(units="relative", q=0.01)
    names = ("f1", "f2", "f3", "tau_x", "tau_y", "tau_z")
    q = noise.channel_q(names, params.mass * params.gravity, params.max_torque)
    weight = params.mass * params.gravity
    # max torque by brute force over the corners of the thrust box
    lo, hi = params.legacy_limits.T
    corners = np.array(np.meshgrid(*zip(lo, hi))).reshape(len(lo), -1).T
    torques = corners @ params.allocation[1:4].T
    brute = np.abs(torques).max(axis=0)
    np.testing.assert_allclose(params.max_torque, brute, rtol=1e-12)
    np.testing.assert_allclose(q, 0.01 * np.array([weight, weight, weight, *brute]), rtol=1e-12)


def test_unknown_channel_did_you_mean() -> None:
    scenario = load_scenario("scenario1", ["duration=0.01", "noise_model.channels.tau_q=0.1"])
    with pytest.raises(ConfigError, match=r"unknown noise channel.*tau_q.*did you mean"):
        simulate(scenario)
    with pytest.raises(ConfigError, match="units must be absolute or relative"):
        load_scenario("scenario1", ["noise_model.units=percent"])
    with pytest.raises(ConfigError, match=r"channels.f3 must be >= 0"):
        load_scenario("scenario1", ["noise_model.channels.f3=-1"])


def test_every_option_at_its_default_gives_the_same_run() -> None:
    """The paper's set-up spelled out (each channel's q given, [realism] all zero) flies the
    run of the bundled scenario bit for bit (the same arithmetic, not a tolerance)."""
    base = ["duration=2"]
    spelled = base + [f"noise_model.channels.{c}=0.4" for c in
                      ("f1", "f2", "f3", "tau_x", "tau_y", "tau_z")] + [
        "noise_model.units=absolute", "realism.motor_time_constant=0", "realism.delay=0",
        "realism.drag_linear=[0, 0, 0]", "realism.rotor_drag=0",
        "realism.estimator_noise=[0, 0, 0, 0]"]
    for controller in ("quad-io", "quad"):
        a = simulate(load_scenario("scenario1", base), controller=controller)
        b = simulate(load_scenario("scenario1", spelled), controller=controller)
        for name in ("x", "y", "u", "rotor_thrust", "aux_thrust", "v1", "internal_reference"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (controller, name)
