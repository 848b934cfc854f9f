"""Scenario files, overrides and their validation."""

from __future__ import annotations

from pathlib import Path

import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import bundled_platform
from ioext_pin.sim.scenario import load_scenario


def test_bundled_scenarios_are_the_papers() -> None:
    s1, s2 = load_scenario("scenario1"), load_scenario("scenario2")
    assert (s1.duration, s1.dt, s1.reference.kind, s1.reference.amplitude,
            s1.reference.frequency) == (40.0, 0.001, "lissajous", 3.0, 0.25)
    assert s1.initial.position == (0.0, 0.0, 10.0) and s1.initial.velocity == (0.0, 1.0, 0.0)
    assert (s1.noise_model.q, s1.noise_model.k, s1.perturbation.eps) == (0.4, 0.1, 0.001)
    assert s1.wall is None and s1.platform_path == bundled_platform("quad_io")
    assert s2.controllers == ("quad", "quad-io")
    assert s2.platform_path == bundled_platform("quad_io")          # the controllers' model
    assert s2.plant_path == bundled_platform("quad_io_tool")        # the true plant
    assert s1.plant_path == s1.platform_path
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
    ("initial.velocity=[nan, 0, 0]", "initial.velocity must be finite"),
    ("duration=inf", "duration must be finite"),
    ("wall.offset=nan", "wall.offset must be finite"),
    ("reference.kind=spiral", "reference.kind"),
    ("reference.kind=force; reference.engage_distance=0.02",
     "unknown key 'reference.engage_distance'"),
    ("reference.kind=force; reference.ramp_factor=0", "reference.ramp_factor must be > 0"),
    ("reference.kind=force; reference.ramp_factor=nan", "reference.ramp_factor must be finite"),
    ("reference.kind=force; reference.thrust_factor=1.0",
     "reference.thrust_factor must be in (0, 1)"),
    ("reference.kind=force; reference.thrust_factor=0",
     "reference.thrust_factor must be in (0, 1)"),
    ("reference.kind=force; reference.contact_damping=-1",
     "reference.contact_damping must be >= 0"),
    ("reference.kind=force; reference.contact_damping=inf",
     "reference.contact_damping must be finite"),
    ("reference.kind=force; reference.force_gain=0", "reference.force_gain must be > 0"),
    ("reference.kind=force; reference.approach_speed=0", "reference.approach_speed must be > 0"),
    ("reference.kind=force; reference.contact_speed=2",
     "reference.contact_speed must be in [0, approach_speed"),
    ("force_task.velocity=[1, 1]", "force_task.velocity must be a list of 3 numbers"),
    ("force_task.velocity=[216, 108, -18]", "force_task.velocity: "),
    ("force_task.attitude=[100, -2]", "force_task.attitude: 1 s^2 + -2 s + 100 is not Hurwitz"),
    ("force_task.nope=1", "unknown key 'force_task.nope'"),
    ("gains.attitude=[-1, 15]", "gains.attitude: "),
    ("nokey", "KEY=VALUE"),
    ("reference.ramp_factor=2", "reference.ramp_factor is a key of kind force, not of kind 'line'"),
    ("reference.amplitude=2", "reference.amplitude is a key of kind lissajous"),
    ("force_task.ramp_factor=0", "ramp_factor must be > 0"),
    ("gains.velocity=[30, 20]", None),
    ("limits.max_velocity_error=0", "limits.max_velocity_error must be > 0"),
])
def test_bad_settings_raise_one_line(override: str, message: str | None) -> None:
    with pytest.raises(ConfigError, match=None) as info:
        load_scenario("scenario2", override.split("; "))
    assert (message or "must be a list of 3 numbers") in str(info.value)
    assert "\n" not in str(info.value)


def test_force_task_needs_a_wall_and_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="needs a \\[wall\\]"):
        load_scenario("scenario1", ["reference.kind=force"])
    with pytest.raises(ConfigError, match="not found"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = [")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_scenario(bad)


def test_force_law_keys_round_trip(tmp_path: Path) -> None:
    """The force law's constants and gains live in ``[force_task]``: bundled defaults, ``--set``
    overrides, a file of their own, a ``[reference]`` of kind force taking them as defaults,
    and the force task running with them."""
    import dataclasses

    from ioext_pin.sim.reference import ForceReference, LineReference
    from ioext_pin.sim.scenario import ForceTask
    from ioext_pin.studies.paper import force_task_scenario

    s2 = load_scenario("scenario2")
    t = s2.force_task
    assert (t.force_gain, t.ramp_factor, t.thrust_factor, t.contact_damping,
            t.contact_speed) == (1.0, 4.0, 0.25, 20.0, 0.005)
    assert isinstance(s2.reference, LineReference) and s2.reference.kind == "line"
    assert s2.force_task.velocity == (216.0, 108.0, 18.0)
    assert s2.gains.velocity == (30.0, 20.0, 7.5)              # the paper's comparison unchanged
    assert "engage_distance" not in {f.name for f in dataclasses.fields(ForceReference)}
    s = load_scenario("scenario2", ["force_task.ramp_factor=2.5", "force_task.thrust_factor=0.4",
                                    "force_task.contact_damping=0", "force_task.attitude=[64, 16]",
                                    "force_task.velocity=[125, 75, 15]"])
    task = force_task_scenario(s)
    assert task.gains.velocity == (125.0, 75.0, 15.0) and task.gains.attitude == (64.0, 16.0)
    assert isinstance(task.reference, ForceReference)
    assert (task.reference.ramp_factor, task.reference.thrust_factor,
            task.reference.contact_damping) == (2.5, 0.4, 0.0)
    assert task.reference.velocity == s.reference.velocity
    assert s.to_dict()["force_task"]["velocity"] == (125.0, 75.0, 15.0)
    # a [reference] of kind force: the [force_task] law as defaults, its own keys on top
    direct = load_scenario("scenario2", ["reference.kind=force", "reference.force=7",
                                         "force_task.ramp_factor=3"])
    assert (direct.reference.force, direct.reference.ramp_factor,
            direct.reference.contact_speed) == (7.0, 3.0, 0.005)
    path = tmp_path / "mine.toml"
    path.write_text('[reference]\nkind = "line"\n'
                    '[force_task]\nvelocity = [27.0, 27.0, 9.0]\nthrust_factor = 0.1\n')
    mine = load_scenario(path)
    assert mine.force_task.thrust_factor == 0.1 and mine.force_task.ramp_factor == 4.0
    # a partial table keeps the force task's own defaults, not the paper's [gains]
    assert mine.force_task.velocity == (27.0, 27.0, 9.0)
    assert mine.force_task.attitude == ForceTask().attitude


def test_gains_are_matched_to_outputs_by_name() -> None:
    """``velocity`` goes to vx, vy, vz and ``attitude`` to psi, phi, theta whatever their order;
    an output's own key overrides its group; other outputs get the engine's default; a row whose
    length is not the output's relative degree is one clear error."""
    from ioext_pin.engine.tracking import default_gains

    s = load_scenario("scenario1", ["gains.vy=[27, 27, 9]", "gains.attitude=[64, 16]"])
    g = s.gains.tracking(("theta", "vy", "psi", "vx", "tip_px"), (2, 3, 2, 3, 4))
    assert g.gains == ((64.0, 16.0), (27.0, 27.0, 9.0), (64.0, 16.0), (30.0, 20.0, 7.5),
                       default_gains(4))
    with pytest.raises(ConfigError, match="gains.attitude has 2 gains but output psi has "
                                          "relative degree 3"):
        load_scenario("scenario1").gains.tracking(("psi",), (3,))
    with pytest.raises(ConfigError, match="gains.vy: the model has no output vy"):
        s.gains.tracking(("vx",), (3,))


def test_old_engage_distance_key_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "old.toml"
    path.write_text('[reference]\nkind = "line"\nengage_distance = 0.02\n')
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert "unknown key 'reference.engage_distance'" in str(info.value)
    assert "\n" not in str(info.value)
