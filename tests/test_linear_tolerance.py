"""Motor-lag and delay boundaries of the I/O-extended hover loop: bisection on the linearized
loop against independent computations (the exact delay margin, a loop built at the boundary's
lag instead of scaled), and simulation on both sides, for the bundled vehicles and a user's
file; the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _platforms import heavy_platform

from ioext_pin.errors import ConfigError
from ioext_pin.linear.tolerance import (
    HoverRealismLoop,
    exact_delay_margin,
    simulation_check,
    tolerance_boundary,
    tolerance_report,
)
from ioext_pin.sim import load_scenario
from ioext_pin.sim.realism import PlantDynamics

SCENARIO = load_scenario("scenario1", ["duration=20"])


@pytest.fixture(scope="module")
def loop() -> HoverRealismLoop:
    return HoverRealismLoop(SCENARIO)


def test_delay_boundary_matches_the_exact_delay_margin(loop: HoverRealismLoop) -> None:
    pade = tolerance_boundary(lambda T: loop.max_real_part(delay=T))
    exact = exact_delay_margin(loop)
    assert pade["boundary"] is not None and exact is not None
    assert pade["stable_below"] < pade["unstable_at"]
    assert pade["boundary"] == pytest.approx(exact, rel=2e-4)
    # with motor lag the delay tolerated shrinks, and both computations still agree
    lagged = tolerance_boundary(lambda T: loop.max_real_part(motor_time_constant=0.03, delay=T))
    assert lagged["boundary"] == pytest.approx(exact_delay_margin(loop, 0.03), rel=2e-4)
    assert lagged["boundary"] < pade["boundary"]


def test_lag_boundary_against_a_loop_built_with_that_lag(loop: HoverRealismLoop) -> None:
    lag = tolerance_boundary(lambda tau: loop.max_real_part(motor_time_constant=tau))
    tau = lag["boundary"]
    assert tau is not None and 0.0 < tau < 2.0
    # linearized afresh with the lag in the plant (not the tau = 1 rows scaled)
    n = len([s for s in loop.loop.state_names if s not in ("px", "py", "pz")])
    keep = [i for i, s in enumerate(loop.loop.state_names) if s not in ("px", "py", "pz")]
    for factor, stable in ((1 - 1e-3, True), (1 + 1e-3, False)):
        A, B, C = loop._linearize(PlantDynamics(motor_time_constant=tau * factor, delay=1.0),
                                  keep + list(range(loop.loop.n,
                                                    loop.loop.n + loop.params.n_rotors)))
        assert A.shape[0] == n + loop.params.n_rotors
        worst = np.linalg.eigvals(A + B @ C).real.max()
        assert (worst < 0.0) == stable, (factor, worst)


def test_boundaries_confirmed_in_simulation_on_both_sides(loop: HoverRealismLoop) -> None:
    lag = tolerance_boundary(lambda tau: loop.max_real_part(motor_time_constant=tau))
    delay = tolerance_boundary(lambda T: loop.max_real_part(delay=T))
    for what, entry in (("motor_time_constant", lag), ("delay", delay)):
        check = simulation_check(SCENARIO, what, entry["boundary"])
        assert check["below"]["verdict"] == "stable", (what, check)
        assert check["above"]["verdict"] == "unstable", (what, check)


def test_unstable_without_lag_gives_boundary_zero_and_stable_scan_none() -> None:
    assert tolerance_boundary(lambda v: 1.0)["boundary"] == 0.0
    assert tolerance_boundary(lambda v: -1.0)["boundary"] is None
    found = tolerance_boundary(lambda v: v - 0.0123)
    assert found["boundary"] == pytest.approx(0.0123, rel=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("platform", ["hexa_io", "iris_io", "user"])
def test_bundled_vehicles_and_a_users_file(platform: str, tmp_path: Path) -> None:
    name = str(heavy_platform(tmp_path)) if platform == "user" else platform
    report, curves = tolerance_report(load_scenario("scenario1", [f"platform={name}"]))
    assert report["passed"], report["reasons"]
    assert report["delay"]["boundary"] == pytest.approx(report["delay"]["exact_delay_margin"],
                                                        rel=2e-4)
    assert curves["lag"].shape == curves["values"].shape


def test_a_mismatched_plant_without_hover_equilibrium_is_refused(tmp_path: Path) -> None:
    scenario = load_scenario("scenario1", [f"plant={heavy_platform(tmp_path)}"])
    with pytest.raises(ConfigError, match="hover is no equilibrium"):
        HoverRealismLoop(scenario)


@pytest.mark.slow
def test_cli_verify_tolerance(tmp_path: Path) -> None:
    out = tmp_path / "tol"
    run = subprocess.run([sys.executable, "-m", "ioext_pin", "verify", "--tolerance", "--json",
                          "--out", str(out)], capture_output=True, text=True, timeout=600,
                         check=False)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["passed"] and report["files"] == ["tolerance.json", "tolerance.npz",
                                                    "tolerance.png"]
    assert all((out / f).is_file() for f in report["files"])
    bad = subprocess.run([sys.executable, "-m", "ioext_pin", "verify", "--tolerance",
                          "--internal-mismatch", "mass=0.1"], capture_output=True, text=True,
                         check=False, timeout=600)
    assert bad.returncode == 2 and "two different studies" in bad.stderr
    assert "Traceback" not in bad.stderr
