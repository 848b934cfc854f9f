"""A scenario resolved once (:mod:`ioext_pin.sim.setup`): which files its names and relative
paths mean, and that the walk from the command line to the plant reads each file once."""

from __future__ import annotations

import pickle
import shutil
from collections import Counter
from pathlib import Path

import pytest

from ioext_pin.cli import main
from ioext_pin.platforms import files
from ioext_pin.platforms.model import URDF_DIR, bundled_platform
from ioext_pin.sim import setup as sim_setup
from ioext_pin.sim.setup import Setup
from ioext_pin.studies.setup import load_scenario, load_setup


def _own_quad(folder: Path) -> Path:
    """A copy of the bundled Quad-IO in ``folder`` (``quad_io.toml`` and its URDF)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("quad_io.toml", "quad_io.urdf"):
        shutil.copy(URDF_DIR / name, folder / name)
    return folder / "quad_io.toml"


@pytest.mark.parametrize("stray", ["folder", "file"])
def test_a_stray_quad_io_in_the_current_folder_does_not_replace_the_bundled_platform(
        tmp_path, monkeypatch, stray):
    monkeypatch.chdir(tmp_path)
    if stray == "folder":
        (tmp_path / "quad_io").mkdir()
        (tmp_path / "quad_io" / "quad_io.toml").write_text("not a platform")
    else:
        (tmp_path / "quad_io").write_text("mass = 99  # not a platform file")
    setup = load_setup("scenario1", ["duration=0.01"])
    assert setup.paths["platform"] == setup.paths["plant"] == bundled_platform("quad_io")
    assert load_setup("scenario1", ["platform=quad_io"]).paths["platform"] == \
        bundled_platform("quad_io")
    # written as a path, a file of that name is the user's
    _own_quad(tmp_path)
    mine = load_setup("scenario1", ["platform=./quad_io.toml"])
    assert mine.paths["platform"] == (tmp_path / "quad_io.toml").resolve()
    assert mine.paths["plant"] == (tmp_path / "quad_io.toml").resolve()


def test_relative_paths_resolve_against_the_scenario_files_folder(tmp_path, monkeypatch):
    """``platform`` and ``controller_library`` in a file: against the file's folder; the same
    keys given with ``--set``: against the current folder."""
    folder = tmp_path / "scenarios"
    _own_quad(folder / "vehicle")
    (folder / "s.toml").write_text('platform = "vehicle/quad_io.toml"\n'
                                   'controller_library = "lib"\nduration = 1.0\n')
    elsewhere = tmp_path / "elsewhere"
    _own_quad(elsewhere / "vehicle")
    monkeypatch.chdir(elsewhere)
    scenario = load_scenario(folder / "s.toml")
    assert scenario.platform_path == (folder / "vehicle" / "quad_io.toml").resolve()
    assert scenario.library_path == (folder / "lib").resolve()
    given = load_scenario(folder / "s.toml", ["controller_library=lib",
                                              "platform=vehicle/quad_io.toml"])
    assert given.library_path == (elsewhere / "lib").resolve()
    assert given.platform_path == (elsewhere / "vehicle" / "quad_io.toml").resolve()
    # a bundled scenario: --set paths against the current folder as well
    assert load_scenario("scenario1", ["controller_library=lib"]).library_path == \
        (elsewhere / "lib").resolve()


def test_a_log_reference_file_is_relative_to_the_scenario_file(tmp_path, monkeypatch):
    from ioext_pin.errors import ConfigError

    folder = tmp_path / "scenarios"
    folder.mkdir()
    (folder / "flight.ulg").write_bytes(b"")
    (folder / "s.toml").write_text('[reference]\nkind = "log"\nfile = "flight.ulg"\n')
    monkeypatch.chdir(tmp_path)
    scenario = load_scenario(folder / "s.toml")
    assert Path(scenario.reference.file) == (folder / "flight.ulg").resolve()
    with pytest.raises(ConfigError, match="reference.file not found"):
        load_scenario(folder / "s.toml", ["reference.file=flight.ulg"])   # cwd: no such file


def test_a_setup_keeps_its_objects_and_pickles_as_its_scenario(tmp_path):
    setup = load_setup("scenario1", ["duration=0.01"])
    changed = setup.replace(mass_mismatch=0.1, seed=3)
    assert isinstance(changed, Setup) and changed.model is setup.model
    assert changed.plant is setup.plant and changed.mass_mismatch == 0.1
    saturated = setup.replace(saturation=True)
    assert saturated.plant is setup.plant and saturated.plant_parameters.limits is not None
    other = setup.replace(platform="quad_io_tool_tip")
    assert other.paths["platform"] == bundled_platform("quad_io_tool_tip")
    again = pickle.loads(pickle.dumps(changed))
    assert again.scenario == changed.scenario and again.paths == changed.paths
    assert again.model == changed.model             # equal by value, loaded again


def test_simulate_scenario1_resolves_each_file_once(tmp_path, monkeypatch):
    """The walk ``ioext simulate scenario1``: CLI -> commands.simulate -> studies.setup ->
    sim.setup.resolve -> platforms (read_platform_file) -> sim.simulation -> the plant. Each
    platform file is read once and the scenario resolved once."""
    reads: Counter[str] = Counter()
    resolves: list[str] = []
    read = files.read_platform_file
    resolve_fn = sim_setup.resolve

    def counting_read(path):
        reads[str(Path(path).resolve())] += 1
        return read(path)

    def counting_resolve(scenario):
        resolves.append(scenario.name)
        return resolve_fn(scenario)

    from ioext_pin.platforms import model as platform_model
    from ioext_pin.studies import setup as studies_setup

    monkeypatch.setattr(platform_model, "read_platform_file", counting_read)
    monkeypatch.setattr(sim_setup, "resolve", counting_resolve)
    monkeypatch.setattr(studies_setup, "resolve", counting_resolve)
    code = main(["simulate", "scenario1", "--set", "duration=0.05", "--out",
                 str(tmp_path / "out")])
    assert code == 0
    assert resolves == ["scenario1"]
    assert dict(reads) == {str(bundled_platform("quad_io").resolve()): 1}
