"""What the outer loop must know about the internal controller: linearized against simulated."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.linear.internal_knowledge import (
    InternalMismatch,
    internal_spec,
    linearized,
    parse_mismatch,
)
from ioext_pin.sim import load_scenario, simulate


def test_mass_mismatch_steady_state_matches_a_long_hover_simulation():
    """The linearized (relative-equilibrium) steady-state vz error against the nonlinear
    simulator hovering 30 s with the same flying controller."""
    scenario = load_scenario("scenario1", [])
    mismatch = InternalMismatch(mass=0.1)
    predicted = linearized(scenario, mismatch)["steady_state_error"]["vz"]
    hover = load_scenario("scenario1", ["reference.kind=line", "reference.velocity=[0,0,0]",
                                        "noise=false", "ref_perturbation=false", "duration=30",
                                        "initial.velocity=[0,0,0]"])
    run = simulate(hover.replace(internal=internal_spec(scenario, mismatch)))
    tail = run.t > 25.0
    simulated = float((run.yd - run.y)[tail, 2].mean())
    assert predicted == pytest.approx(simulated, rel=1e-3) and predicted < -0.3


@pytest.mark.slow
def test_internal_gains_are_cancelled_exactly():
    """With the right model the flying controller's gains do not change the trajectory (actuation
    noise on); the reference perturbations (errors in the slots) go through them; with a wrong
    mass they matter."""
    base = load_scenario("scenario1", ["duration=2", "ref_perturbation=false"])
    exact = simulate(base)
    other = simulate(base.replace(internal=internal_spec(base, InternalMismatch(gains=0.7))))
    assert np.abs(other.x - exact.x).max() < 1e-9 * np.abs(exact.x).max()
    perturbed = base.replace(ref_perturbation=True)
    runs = [simulate(perturbed.replace(internal=internal_spec(base, InternalMismatch(gains=g))))
            for g in (0.0, 0.7)]
    assert np.abs(runs[0].x - runs[1].x).max() > 1e-4
    wrong = [simulate(base.replace(internal=internal_spec(base, InternalMismatch(mass=0.1,
                                                                                gains=g))))
             for g in (0.0, 0.7)]
    assert np.abs(wrong[0].x - wrong[1].x).max() > 1e-3


def test_parse_and_cli(tmp_path, capsys):
    from ioext_pin.cli import main

    assert parse_mismatch("mass=0.1, gains=-0.5") == InternalMismatch(mass=0.1, gains=-0.5)
    for bad in ("mass", "mass=x", "size=1", "mass=-1"):
        with pytest.raises(ConfigError):
            parse_mismatch(bad)
    assert main(["verify", "--internal-mismatch", "mass=-0.1", "--duration", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["linearized"]["steady_state_error"]["vz"] == pytest.approx(0.436, abs=1e-3)
    assert report["simulated"]["noise_on"]["status"] == "completed" and report["passed"]
    model = tmp_path / "ic.toml"
    model.write_text('format = "ioext-internal-controller/1"\n[internal_controller]\n'
                     'mass = 2.475\ninertia = [[0.0207,0,0],[0,0.0207,0],[0,0,0.0207]]\n'
                     '[internal_controller.gains]\nvx = [8,12,6]\nvy = [8,12,6]\n'
                     'vz = [8,12,6]\npsi = [4,4]\n')
    assert main(["check", "--samples", "50", "--internal", str(model), "--json"]) == 0
    ic = json.loads(capsys.readouterr().out)["internal_controller"]
    assert ic["mass_relative_difference"] == pytest.approx(0.1)
    assert ic["hover"]["steady_state_error"]["vz"] == pytest.approx(-0.3567, abs=1e-3)
    assert main(["check", "--internal", str(tmp_path / "none.toml")]) == 2


def test_a_known_internal_model_makes_the_loop_nominal_again():
    """An outer loop built for the flying controller (internal_model = its numbers) flies the
    nominal trajectory (actuation noise on, no reference perturbation); unknown, it does not."""
    options = ["duration=3", "ref_perturbation=false"]
    nominal = simulate(load_scenario("scenario1", options))
    flying = load_scenario("scenario1", options + [
        "internal.mass=2.55", "internal.inertia=[0.0182,0.0236,0.0262]",
        "internal.gains.vx=[27,27,9]"])
    unknown = simulate(flying)
    known = simulate(flying.replace(internal_model=flying.internal))
    assert np.abs(unknown.x - nominal.x).max() > 0.5
    assert np.abs(known.x - nominal.x).max() < 1e-9 * np.abs(nominal.x).max()
    assert np.abs(known.v1 - nominal.v1).max() < 1e-9 * np.abs(nominal.v1).max()
