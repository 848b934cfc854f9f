"""The vehicle with PX4 inside (issue 29 item 3): the continuous composite against PX4's stages,
its equilibrium, relative degrees, Condition 1, Γ's factorization, and ``y^(rho) = l + Γ u``
by finite differences along the composite's own flow."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ioext_pin.engine.theorem import check
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.platforms.quadrotor import build_problem
from ioext_pin.px4 import stages
from ioext_pin.px4.composite import build_composite
from ioext_pin.px4.loop import ENU_TO_NED, Airframe, Px4Loop, ned_attitude
from ioext_pin.px4.parameters import Px4Parameters

CHANGED = {"MC_ROLLRATE_P": 0.18, "MPC_XY_VEL_P_ACC": 2.2, "MC_YAW_WEIGHT": 0.6,
           "MC_PITCHRATE_FF": 0.02, "MPC_THR_HOVER": 0.47}


@pytest.fixture(scope="module")
def platform():
    return load_platform(None)


@pytest.fixture(scope="module")
def composite(platform):
    return build_composite(platform, Px4Parameters.from_mapping(CHANGED, "test"))


def _inside(problem, n: int, seed: int) -> np.ndarray:
    """Envelope states at which PX4's limits are all inactive (the model's domain)."""
    X = problem.default_envelope.sample(problem, 200 * n, seed)
    X = X[problem.limits_inactive(X)]
    assert len(X) >= n
    return X[:n]


def test_signals_match_px4_stages(composite, platform) -> None:
    """At states where no limit is active, the composite's thrust, rate setpoint, torque and
    commanded wrench equal :mod:`ioext_pin.px4.stages` (PX4's code transcribed, with its
    quaternion branches and limits) to round-off."""
    loop = Px4Loop(composite.params, Airframe.from_platform(platform), (0, 4, 8, 12), 0.02)
    names = composite.state_names
    for x in _inside(composite, 40, 1):
        s = dict(zip(names, x))
        acc = ENU_TO_NED @ np.array([s["asp_x"], s["asp_y"], s["asp_z"]])
        q_d, thrust = stages.thrust_to_attitude(stages.acceleration_control(acc, loop.limits),
                                                math.pi / 2 - s["psi_sp"])
        rate_sp = stages.attitude_control(ned_attitude([s["phi"], s["theta"], s["psi"]]), q_d,
                                          -s["dpsi_sp"], loop.att_gains, loop.yaw_weight,
                                          loop.rate_limit)
        gyro, dterm, rint = (np.array([s[f"{k}_{a}"] for a in "xyz"])
                             for k in ("gyro", "dterm", "rint"))
        torque, _ = stages.rate_control(gyro, rate_sp, dterm, rint, 0.0025, loop.rate_gains,
                                        loop.int_limit, np.zeros(3, bool), np.zeros(3, bool))
        loop.actuators = stages.allocate(loop.mix, np.concatenate([torque, [0, 0, -thrust]]))
        f3_c, tau_c = loop.command()
        out = [np.asarray(v, float).ravel() for v in composite.signals_fn(x)]
        got = np.concatenate([out[1], out[2], out[3], out[4], out[5]])
        want = np.concatenate([[thrust], rate_sp, torque, [f3_c], tau_c])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_hover_trim_is_an_equilibrium(composite) -> None:
    """With MPC_THR_HOVER (0.47) off the true hover thrust, the trim holds the difference in
    PX4's vertical integral: the drift vanishes there."""
    x = composite.hover_trim_state()
    assert x[composite.state_names.index("vint_d")] != 0.0
    f = np.asarray(composite.f_fn(x), float).ravel()
    assert np.abs(f).max() <= 1e-12 * composite.weight


def test_relative_degrees_and_condition1(composite, platform) -> None:
    """The setpoints' rates reach the velocities at order 4 and psi, phi, theta at 3; with a
    third integrator on each auxiliary thrust Condition 1 holds exactly; with the Quad-IO's
    double integrators the auxiliary rotors reach v at order 3 < 4 and the engine says so."""
    assert composite.relative_degree == (4, 4, 4, 3, 3, 3)
    report = check(composite, samples=100, seed=0, prove=False)
    # Condition 1 exact; Γ without failure on the samples: a sample, so undecided, never more
    assert report.condition1_holds and report.status == "undecided"
    double = build_composite(platform, composite.params, aux_order=2)
    report2 = check(double, samples=50, seed=0)
    assert report2.status == "violated"
    assert {(t.input, t.output, t.order) for t in report2.violations} >= {("d2f1", "vx", 2)}
    assert "add 1 integrator on d2f1" in report2.verdict_line()


def test_gamma_factors_through_the_vehicle(composite, platform) -> None:
    """Γ = M(x) blockdiag(C(x), I): M the vehicle's own decoupling matrix from
    ``[d2f3, tau, aux]`` (the certified Quad-IO's open-loop factor, built independently by
    the engine), C the Jacobian of PX4's commanded ``[w_m^2 f3_c, tau_c]`` w.r.t. the
    setpoint states ``[asp, dpsi_sp]`` (finite differences of ``signals_fn``)."""
    import casadi as ca

    quad = build_problem(platform)
    M_fn = ca.Function("M", [quad.system.x], [quad.open_loop_M])
    names = composite.state_names
    cols = [names.index(n) for n in ("asp_x", "asp_y", "asp_z", "dpsi_sp")]
    w_m2 = 1.0 / composite.motor_time_constant ** 2
    for x in _inside(composite, 10, 2):
        xq = np.array([x[names.index(n)] for n in quad.state_names])
        C = np.zeros((4, 4))
        for j, c in enumerate(cols):
            h = 1e-6 * max(1.0, abs(x[c]))
            lo, hi = x.copy(), x.copy()
            lo[c] -= h
            hi[c] += h
            d = [(np.asarray(composite.signals_fn(a)[4], float).ravel()[0],
                  np.asarray(composite.signals_fn(a)[5], float).ravel()) for a in (hi, lo)]
            C[0, j] = w_m2 * (d[0][0] - d[1][0]) / (2 * h)
            C[1:, j] = (d[0][1] - d[1][1]) / (2 * h)
        B = np.zeros((6, 6))
        B[:4, :4], B[4:, 4:] = C, np.eye(2)
        want = np.asarray(M_fn(xq), float) @ B
        np.testing.assert_allclose(composite.Gamma(x), want, rtol=1e-5,
                                   atol=1e-6 * np.abs(want).max())


def test_output_derivative_is_w_under_the_compensator(composite) -> None:
    """Theorem 1's claim on the composite, checked on its outputs alone: under ``u = Γ^-1 (w -
    l)`` with a constant ``w`` every output is a polynomial of degree ``rho_i`` in time whose
    top coefficient is ``w_i / rho_i!`` (a least-squares fit of degree ``rho_i + 2`` to 81
    samples of ``y`` over 0.1 s of DOP853 flight; no Lie derivative is evaluated), from states
    near the hover trim (PX4's limits inactive there)."""
    import casadi as ca

    x, w = composite.system.x, ca.SX.sym("w", 6)
    u = composite.compensator_fn(x, w)
    closed = ca.Function("closed", [x, w], [composite.open_loop_fn(x, u[:4], u[4:])])
    lo, hi = composite.default_envelope.bounds(composite)
    rng = np.random.default_rng(5)
    T, ts = 0.1, np.linspace(0.0, 0.1, 81)
    near = composite.hover_trim_state() + 0.2 * (hi - lo) / 2 * rng.uniform(-1, 1, (50, lo.size))
    starts = near[composite.limits_inactive(near)][:3]
    assert len(starts) == 3
    for x0 in starts:
        wv = rng.normal(size=6) * np.array([2, 2, 2, 1, 1, 1])
        sol = solve_ivp(lambda _t, s, wv=wv: np.asarray(closed(s, wv), float).ravel(), (0, T),
                        x0, method="DOP853", t_eval=ts, rtol=1e-12, atol=1e-12)
        Y = np.array([np.asarray(composite.h_fn(sol.y[:, i]), float).ravel()
                      for i in range(ts.size)])
        for i, r in enumerate(composite.relative_degree):
            coef = np.linalg.lstsq(np.vander(ts / T, r + 3, increasing=True), Y[:, i],
                                   rcond=None)[0] * math.factorial(r) / T ** r
            assert coef[r] == pytest.approx(wv[i], rel=1e-5, abs=1e-5 * np.abs(wv).max())
            assert np.abs(coef[r + 1:]).max() <= 1e-5 * np.abs(wv).max()


def test_not_a_composite_without_the_gyro_filter(platform) -> None:
    with pytest.raises(ConfigError, match="IMU_GYRO_CUTOFF"):
        build_composite(platform, Px4Parameters.from_mapping({"IMU_GYRO_CUTOFF": 0.0}, "t"))


def test_other_platforms() -> None:
    """The one-rotor variant and a platform that is not ours (the Firefly hexarotor of
    rotors_description with auxiliary rotors, tests/data): the composite builds, its trim is
    an equilibrium and Γ is nonsingular there."""
    from pathlib import Path

    for path in (bundled_platform("quad_io_single"),
                 Path(__file__).parent / "data" / "firefly_io.toml"):
        problem = build_composite(load_platform(path))
        x = problem.hover_trim_state()
        assert np.abs(np.asarray(problem.f_fn(x), float)).max() <= 1e-12 * problem.weight
        assert problem.relative_degree[:4] == (4, 4, 4, 3)
        assert np.linalg.matrix_rank(problem.Gamma(x)) == problem.p


def test_check_cli_px4(capsys) -> None:
    """``ioext check --internal px4``: the composite's verdict (the proof, here with a 1 s
    budget, and the sampled look both leave Condition 2 undecided: exit 1, never green), its
    relative degrees and the PX4 section; a PX4 ULog's parameters likewise (the public pyulog
    sample: a VTOL on v1.11 whose MPC_THR_HOVER is 0.45)."""
    import json
    from pathlib import Path

    from ioext_pin.cli import main

    assert main(["check", "--internal", "px4", "--samples", "200", "--budget", "1",
                 "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert (data["verdict"], data["method"]) == ("undecided", "proof")
    assert data["relative_degree"]["theorem"] == [4, 4, 4, 3, 3, 3]
    assert data["condition1"]["holds"] is True
    assert data["px4"]["setpoint_inputs"] == ["dasp_x", "dasp_y", "dasp_z", "d2psi_sp"]
    assert 0.0 < data["px4"]["limits_inactive_fraction"] < 1.0
    log = Path(__file__).parent / "data" / "sample_log_small.ulg"
    assert main(["check", "--internal", str(log), "--samples", "100", "--no-prove"]) == 1
    out = capsys.readouterr().out
    assert "MPC_THR_HOVER 0.45" in out and "verdict: undecided" in out
    for bad, words in ((["borinot_fa2", "--internal", "px4"], "rigid platforms only"),
                       (["--internal", "px4", "--aux", "static"], "does not apply"),
                       (["--internal", "/no/such.ulg"], "not found")):
        assert main(["check", *bad]) == 2
        err = capsys.readouterr().err
        assert words in err and len(err.strip().splitlines()) == 1
