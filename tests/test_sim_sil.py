"""The simulator flying the exported library (software in the loop) against the in-process law."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.export.gains import export_gains
from ioext_pin.export.library import export_library
from ioext_pin.export.outer_loop import outer_loop
from ioext_pin.platforms.model import bundled_platform
from ioext_pin.platforms.quadrotor import load_problem
from ioext_pin.sim import load_scenario, simulate

pytestmark = pytest.mark.skipif(shutil.which("make") is None or
                                (shutil.which("gcc") is None and shutil.which("cc") is None),
                                reason="no C compiler or make")


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    problem = load_problem()
    law = outer_loop(problem, export_gains(problem, None, integral=False))
    directory = tmp_path_factory.mktemp("sil_sim")
    export_library(law, directory, "bundled", duration=0.2, bench_calls=0)
    return directory


@pytest.mark.parametrize("name, duration", [("scenario1", 1.5), ("scenario2", 0.6)])
def test_sil_trajectory_equals_in_process(library, name, duration, monkeypatch):
    """Same back-end (pinocchio), same seed: states, v1 and the received slots to 1e-9; the
    default compiled back-end is switched to pinocchio for the library, which is called once
    per step."""
    from ioext_pin.export.sil import LibraryController

    calls = []
    step = LibraryController.step
    monkeypatch.setattr(LibraryController, "step",
                        lambda self, *a: calls.append(1) or step(self, *a))
    base = load_scenario(name, [f"duration={duration}", "controller=quad-io"])
    want = simulate(base, backend="pinocchio")
    assert not calls
    got = simulate(base.replace(controller_library=str(library)))
    assert len(calls) == len(got.t)
    assert got.config["backend"] == "pinocchio" and got.status == want.status == "completed"
    assert len(got.t) == len(want.t)
    scale = np.abs(want.x).max(axis=1, keepdims=True)
    assert np.abs(got.x - want.x).max() <= 1e-9 * scale.max()
    assert np.abs(got.v1 - want.v1).max() <= 1e-9 * np.abs(want.v1).max()
    assert np.abs(got.internal_reference - want.internal_reference).max() <= 1e-9


def test_library_for_another_platform_is_refused(library, tmp_path):
    single = bundled_platform("quad_io_single")
    with pytest.raises(ConfigError, match="another platform or sizes"):
        simulate(load_scenario("scenario1", ["duration=0.01", f"platform={single}",
                                             f"controller_library={library}"]))
    with pytest.raises(ConfigError, match="other tracking gains"):
        simulate(load_scenario("scenario1", ["duration=0.01", "gains.velocity=[27, 27, 9]",
                                             f"controller_library={library}"]))
    with pytest.raises(ConfigError, match="not an exported library"):
        simulate(load_scenario("scenario1", ["duration=0.01",
                                             f"controller_library={tmp_path}"]))
    layout = json.loads((library / "layout.json").read_text())
    copy = tmp_path / "lib"
    shutil.copytree(library, copy)
    (copy / "layout.json").write_text(json.dumps(layout | {"function_digest": "0" * 24}))
    with pytest.raises(ConfigError, match="digest"):
        simulate(load_scenario("scenario1", ["duration=0.01", f"controller_library={copy}"]))


def test_cli_simulate_with_library(library, tmp_path, capsys):
    from ioext_pin.cli import main

    code = main(["simulate", "scenario1", "--set", "duration=0.3", "--set", "controller=quad-io",
                 "--set", f"controller_library={library}", "--json"])
    assert code == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["status"] == "completed"
    code = main(["simulate", "scenario1", "--set", "duration=0.3", "--set",
                 f"controller_library={tmp_path}"])
    assert code == 2 and "ioext: error: controller_library" in capsys.readouterr().err
