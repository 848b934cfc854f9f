"""Scenario files, overrides and their validation."""

from __future__ import annotations

from pathlib import Path

import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.model import bundled_platform
from ioext_pin.sim.scenario import load_scenario


def test_bundled_scenarios_are_the_papers() -> None:
    s1, s2 = load_scenario("scenario1"), load_scenario("scenario2")
    assert (s1.duration, s1.dt, s1.reference.kind, s1.reference.amplitude,
            s1.reference.frequency) == (40.0, 0.001, "lissajous", 3.0, 0.25)
    assert s1.initial.position == (0.0, 0.0, 10.0) and s1.initial.velocity == (0.0, 1.0, 0.0)
    assert (s1.noise_model.q, s1.noise_model.k, s1.perturbation.eps) == (0.4, 0.1, 0.001)
    assert s1.wall is None and s1.platform_path == bundled_platform("quad_io")
    assert s2.controllers == ("quad", "quad-io")
    assert s2.platform_path == bundled_platform("quad_io_tool")
    assert (s2.wall.offset, s2.wall.stiffness, s2.wall.damping, s2.wall.friction,
            s2.wall.friction_velocity) == (24.6, 1e4, 2e3, 0.3, 0.01)
    assert s2.reference.velocity == (0.0, 3.0, 0.0) and s2.duration == 20.0


def test_overrides_and_custom_file(tmp_path: Path) -> None:
    s = load_scenario("scenario2", ["controller=quad-io", "wall.offset=10", "noise=false",
                                    "reference.kind=force", "initial.position=[0, 1, 2]",
                                    "platform=quad_io_tool_tip"])
    assert s.controllers == ("quad-io",) and s.wall.offset == 10.0 and not s.noise
    assert s.initial.position == (0.0, 1.0, 2.0)
    assert s.platform_path == bundled_platform("quad_io_tool_tip")
    path = tmp_path / "mine.toml"
    path.write_text('name = "mine"\nduration = 2.0\nplatform = "plat.toml"\n[reference]\n'
                    'kind = "line"\nvelocity = [1.0, 0.0, 0.0]\n')
    mine = load_scenario(path)
    assert mine.name == "mine" and mine.duration == 2.0 and mine.reference.kind == "line"
    assert mine.platform_path == tmp_path / "plat.toml"
    assert mine.to_dict()["scenario"] == "mine"


@pytest.mark.parametrize("override, message", [
    ("nope=1", "unknown key 'nope'"),
    ("wall.nope=1", "unknown key 'wall.nope'"),
    ("dt=fast", "dt must be a number"),
    ("noise=1", "noise must be true or false"),
    ("mass_mismatch=1.0", "|dm| < 1"),
    ("inertia_mismatch=-0.1", "inertia_mismatch"),
    ("controller=drone", "controller must be"),
    ("backend=gpu", "backend must be"),
    ("duration=0", "duration"),
    ("initial.rpy=[1, 2]", "list of 3 numbers"),
    ("reference.kind=spiral", "reference.kind"),
    ("nokey", "KEY=VALUE"),
])
def test_bad_settings_raise_one_line(override: str, message: str) -> None:
    with pytest.raises(ConfigError, match=None) as info:
        load_scenario("scenario2", [override])
    assert message in str(info.value) and "\n" not in str(info.value)


def test_force_task_needs_a_wall_and_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="needs a \\[wall\\]"):
        load_scenario("scenario1", ["reference.kind=force"])
    with pytest.raises(ConfigError, match="not found"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = [")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_scenario(bad)
