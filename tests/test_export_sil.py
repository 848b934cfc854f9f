"""Software in the loop: the exported library through ctypes against the in-process law, open
loop and flying the simulator (``controller_library``)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.export.controller import InProcessController, Status
from ioext_pin.export.gains import export_gains
from ioext_pin.export.library import export_library
from ioext_pin.export.outer_loop import outer_loop
from ioext_pin.export.sil import LibraryController
from ioext_pin.export.vectors import run_controller, scenario_replay, with_probes
from ioext_pin.export.verify import compare_runs, verify_closed_loop, verify_library
from ioext_pin.platforms.model import bundled_platform
from ioext_pin.platforms.quadrotor import load_problem
from ioext_pin.sim import simulate
from ioext_pin.studies.setup import load_scenario

pytestmark = pytest.mark.skipif(shutil.which("make") is None or
                                (shutil.which("gcc") is None and shutil.which("cc") is None),
                                reason="no C compiler or make")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    problem = load_problem()
    law = outer_loop(problem, export_gains(problem, None, integral=True))
    directory = tmp_path_factory.mktemp("sil")
    export_library(law, directory, "bundled", duration=1.0, bench_calls=0)
    return law, directory


@pytest.mark.xdist_group("sil-export")   # one exported fixture
def test_sil_matches_in_process_over_a_run(exported):
    """Scenario 1 (3 s) with probes: statuses equal, refs, u2 and the integral state to 1e-12."""
    law, directory = exported
    inputs = with_probes(law, scenario_replay(law, "scenario1", 3.0))
    got = run_controller(LibraryController(directory), inputs)
    want = run_controller(InProcessController(law), inputs)
    assert np.array_equal(got.status, want.status) and (want.status != 0).sum() == 9
    for a, b in ((got.refs, want.refs), (got.u2, want.u2), (got.zeta, want.zeta)):
        assert np.all(np.abs(a - b) <= 1e-12 * np.abs(b))          # element-wise, even
    assert np.abs(want.zeta[-1]).max() > 1e-4                  # the integral state did move
    deviation = compare_runs("s1", got, want)
    assert deviation.passed and deviation.max_rel <= 1e-12


@pytest.mark.xdist_group("sil-export")   # one exported fixture
def test_compare_runs_detects_a_deviation(exported):
    law, directory = exported
    inputs = with_probes(law, scenario_replay(law, "scenario1", 0.5))
    want = run_controller(InProcessController(law), inputs)
    got = run_controller(LibraryController(directory), inputs)
    i = int(np.argmax(np.abs(want.u2[10])))
    got.u2[10, i] *= 1.0 + 1e-9
    got.status[3] = Status.OK if got.status[3] else Status.SINGULAR
    d = compare_runs("s1", got, want)
    assert not d.passed and d.status_mismatches == 1 and d.max_rel == pytest.approx(1e-9, rel=1e-3)


@pytest.mark.xdist_group("sil-export")   # one exported fixture
def test_verify_both_scenarios(exported):
    law, directory = exported
    deviations = verify_library(law, str(directory), duration=0.5)
    assert [d.passed for d in deviations] == [True, True]
    assert all(d.error_steps == 9 and d.steps == 510 for d in deviations)


@pytest.mark.xdist_group("sil-export")   # one exported fixture
def test_closed_loop_library_equals_in_process_and_tracks(exported):
    """The simulator flies Scenario 1 (noise and perturbations on) with the library and with
    the in-process law identically; the exported law keeps the loop flying (with the paper's
    noise the largest error over 3.6-4 s is ~0.5 m/s on vy; the equality is the check)."""
    law, directory = exported
    [deviation] = verify_closed_loop(law, str(directory), ("scenario1",), duration=4.0)
    assert deviation.passed and deviation.status_mismatches == 0 and deviation.max_rel <= 1e-9
    assert deviation.steps == 4001 and 0.0 < deviation.tracking_error < 1.0


@pytest.mark.xdist_group("sil-export")   # one exported fixture
def test_binding_errors(exported, tmp_path):
    law, directory = exported
    controller = LibraryController(directory)
    with pytest.raises(ConfigError, match="expected 18 entries"):
        controller.step(0.0, np.zeros(17), np.zeros(21), 0.001)
    with pytest.raises(ConfigError, match="layout.json"):
        LibraryController(tmp_path)
    result = controller.step(0.0, np.full(18, np.nan), np.zeros(21), 0.001)
    assert result.status == Status.SINGULAR and not result.refs.any()


@pytest.mark.parametrize("name, duration", [("scenario1", 1.5), ("scenario2", 0.6)])
@pytest.mark.xdist_group("sil-export")   # one exported fixture
def test_sil_trajectory_equals_in_process(exported, name, duration, monkeypatch):
    """The simulator flying the library (integral action on) against the in-process law: same
    back-end (pinocchio), same seed, states (integral states included), v1 and the received
    slots to 1e-9; the default compiled back-end is switched to pinocchio for the library,
    which is called once per step."""
    library = exported[1]
    from ioext_pin.export.sil import LibraryController

    calls = []
    step = LibraryController.step
    monkeypatch.setattr(LibraryController, "step",
                        lambda self, *a: calls.append(1) or step(self, *a))
    base = load_scenario(name, [f"duration={duration}", "controller=quad-io", "integral=true",
                                       "integral_outputs=all"])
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


@pytest.mark.xdist_group("sil-export")   # one exported fixture
def test_library_for_another_platform_is_refused(exported, tmp_path):
    library = exported[1]
    single = bundled_platform("quad_io_single")
    with pytest.raises(ConfigError, match="another platform or sizes"):
        simulate(load_scenario("scenario1", ["duration=0.01", f"platform={single}",
                                             "integral=true", "integral_outputs=all",
                                             f"controller_library={library}"]))
    with pytest.raises(ConfigError, match="other integral gains"):
        simulate(load_scenario("scenario1", ["duration=0.01", "integral=false",
                                             f"controller_library={library}"]))
    with pytest.raises(ConfigError, match="other tracking gains"):
        simulate(load_scenario("scenario1", ["duration=0.01", "integral=true",
                                             "integral_outputs=all", "gains.velocity=[27, 27, 9]",
                                             f"controller_library={library}"]))
    with pytest.raises(ConfigError, match="not an exported library"):
        simulate(load_scenario("scenario1", ["duration=0.01",
                                             f"controller_library={tmp_path}"]))
    layout = json.loads((library / "layout.json").read_text())
    copy = tmp_path / "lib"
    shutil.copytree(library, copy)
    (copy / "layout.json").write_text(json.dumps(layout | {"function_digest": "0" * 24}))
    with pytest.raises(ConfigError, match="digest"):
        simulate(load_scenario("scenario1", ["duration=0.01", "integral=true",
                                             "integral_outputs=all",
                                             f"controller_library={copy}"]))


@pytest.mark.xdist_group("sil-export")   # one exported fixture
def test_cli_simulate_with_library(exported, tmp_path, capsys):
    from ioext_pin.cli import main

    code = main(["simulate", "scenario1", "--set", "duration=0.3", "--set", "controller=quad-io",
                 "--set", "integral=true", "--set", "integral_outputs=all",
                 "--set", f"controller_library={exported[1]}",
                 "--json"])
    assert code == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["status"] == "completed"
    code = main(["simulate", "scenario1", "--set", "duration=0.3", "--set",
                 f"controller_library={tmp_path}"])
    assert code == 2 and "ioext: error: controller_library" in capsys.readouterr().err


def test_export_for_an_identified_internal_controller(tmp_path, capsys):
    """export --internal FILE: the library inverts the identified controller; the simulator
    flying that controller with the library equals the in-process law built for it, and the
    library refuses a scenario whose outer loop assumes the model's controller."""
    from ioext_pin.cli import main

    model = tmp_path / "ic.toml"
    model.write_text('format = "ioext-internal-controller/1"\n[internal_controller]\nmass = 2.4\n'
                     'inertia = [[0.02,0,0],[0,0.023,0],[0,0,0.03]]\n'
                     '[internal_controller.gains]\nvx = [27,27,9]\nvy = [8,12,6]\n'
                     'vz = [8,12,6]\npsi = [4,4]\n')
    out = tmp_path / "lib"
    assert main(["export", "--internal", str(model), "--out", str(out), "--duration", "0.2",
                 "--bench-calls", "0", "--samples", "50"]) == 0
    capsys.readouterr()
    options = ["duration=0.5", "controller=quad-io", f"internal={model}",
               f"internal_model={model}"]
    want = simulate(load_scenario("scenario1", options), backend="pinocchio")
    got = simulate(load_scenario("scenario1", options + [f"controller_library={out}"]))
    assert np.abs(got.x - want.x).max() <= 1e-9 * np.abs(want.x).max()
    with pytest.raises(ConfigError, match="digest"):
        simulate(load_scenario("scenario1", options[:3] + [f"controller_library={out}"]))
