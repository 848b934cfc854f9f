"""Every bundled platform, as the controllers' model and as the true plant: Scenario 1 tracks
without noise, the linearized closed loop has the designed poles, and the commands take the
platform by name (issue: the user's platform is the model everywhere)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.linear import modes as M
from ioext_pin.linear.loop import ClosedLoop, hover_reference
from ioext_pin.platforms.model import BUNDLED_PLATFORMS, load_platform, platform_path
from ioext_pin.sim import load_scenario, simulate

#: the tilted auxiliary rotors of hexa_io make the zero-order hold of the compensator visible
#: at 1 kHz (error ~1e-4, halving with dt): that platform runs at 4 kHz
DT = {"hexa_io": 0.00025}


@pytest.mark.parametrize("name", sorted(BUNDLED_PLATFORMS))
def test_noise_free_scenario1_tracks_on_every_bundled_platform(name):
    scenario = load_scenario("scenario1", [f"platform={name}", "noise=false",
                                           "ref_perturbation=false", "duration=10",
                                           f"dt={DT.get(name, 0.001)}"])
    assert scenario.plant_path == scenario.platform_path == platform_path(name)
    run = simulate(scenario)
    assert run.completed, run.status
    platform = load_platform(name)
    assert run.output_names[4:] == platform.auxiliary_outputs
    assert run.x.shape[1] == 14 + 2 * len(platform.auxiliary_rotors)
    late = np.abs(run.errors[run.t >= 8.0]).max(axis=0)
    assert late.max() < 1e-4, dict(zip(run.output_names, late))
    assert run.config["model_platform"]["file"].endswith(BUNDLED_PLATFORMS[name])


@pytest.mark.parametrize("name", sorted(BUNDLED_PLATFORMS))
def test_linearized_loop_has_the_designed_poles_on_every_bundled_platform(name):
    scenario = load_scenario("scenario1", [f"platform={name}"])
    loop = ClosedLoop("quad-io", scenario.replace(reference=hover_reference()))
    lin = loop.linearize(loop.hover_state(), 0.0)
    match = M.match_poles(loop.designed.poles, np.linalg.eigvals(lin.A))
    assert match.error < 1e-6


def test_commands_take_a_bundled_platform_by_name(tmp_path, capsys):
    assert main(["check", "quad_io_single", "--samples", "50", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["outputs"]["auxiliary"] == ["theta"]
    assert main(["platform", "hexa_io", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["rotors"]) == 8
    (tmp_path / "hexa_io").write_text("not a platform")        # a file of that name wins
    assert main(["platform", str(tmp_path / "hexa_io")]) == 2
