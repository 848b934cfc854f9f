"""One CLI grammar: the platform named the same way on every command, one parallelism flag,
``--keys`` on every command that reads a file of keys (TOML-ready defaults, a type and a doc for
every key)."""

from __future__ import annotations

import dataclasses
import json
import tomllib

import pytest

from ioext_pin.cli import build_parser, main
from ioext_pin.commands._args import BUNDLED_NAMES, merge_platform
from ioext_pin.errors import ConfigError

#: the commands about a platform (positional PLATFORM or --platform), and those whose
#: positional is something else (--platform only)
POSITIONAL = ("check", "demo", "export", "map", "platform", "verify")
OPTION = ("log", "identify", "simulate")
#: every command with --keys, and the first key it lists
KEYS = {**dict.fromkeys(POSITIONAL + ("log", "identify"), "name"), "simulate": "name"}


def _parsed(argv: list[str]):
    args = build_parser().parse_args(argv)
    merge_platform(args)
    return args


@pytest.mark.parametrize("command", POSITIONAL)
def test_the_platform_positional_or_option_on_every_command(command):
    assert _parsed([command, "hexa_io"]).platform == "hexa_io"
    assert _parsed([command, "--platform", "hexa_io"]).platform == "hexa_io"
    assert _parsed([command, "hexa_io", "--platform", "hexa_io"]).platform == "hexa_io"
    assert _parsed([command]).platform is None
    with pytest.raises(ConfigError, match="two platforms named"):
        _parsed([command, "hexa_io", "--platform", "quad_io"])


@pytest.mark.parametrize("command", OPTION)
def test_the_platform_option_where_the_positional_is_a_file(command):
    first = {"simulate": "scenario1"}.get(command, "f.ulg")
    assert _parsed([command, first, "--platform", "hexa_io"]).platform == "hexa_io"


def test_bundled_names_are_accepted_everywhere(capsys):
    from ioext_pin.platforms.files import BUNDLED_MANIPULATORS, BUNDLED_PLATFORMS

    assert BUNDLED_NAMES == (*BUNDLED_PLATFORMS, *BUNDLED_MANIPULATORS)
    assert main(["platform", "--platform", "hexa_io", "--json"]) == 0
    by_option = json.loads(capsys.readouterr().out)
    assert main(["platform", "hexa_io", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == by_option
    assert by_option["name"] == "Hexa-IO"
    assert main(["platform", "quad_io", "--platform", "hexa_io"]) == 2
    assert "two platforms named" in capsys.readouterr().err
    # the help names every bundled platform
    help_text = build_parser()._subparsers._group_actions[0].choices["check"].format_help()
    assert all(name in " ".join(help_text.split()) for name in BUNDLED_NAMES)


def test_simulate_platform_is_the_scenario_key_and_plant_takes_a_bundled_name():
    from ioext_pin.studies.setup import load_scenario

    args = _parsed(["simulate", "scenario1", "--platform", "hexa_io", "--plant", "quad_io_tool"])
    assert args.platform == "hexa_io" and args.plant == "quad_io_tool"
    assert load_scenario("scenario1", ['platform="hexa_io"']).platform == "hexa_io"


def test_one_parallelism_flag():
    assert _parsed(["simulate", "scenario1", "--jobs", "3"]).jobs == 3
    assert _parsed(["simulate", "scenario1", "-j", "2"]).jobs == 2
    assert _parsed(["simulate", "scenario1", "--workers", "4"]).jobs == 4   # the old spelling
    assert _parsed(["demo", "--jobs", "2"]).jobs == 2
    sim_help = build_parser()._subparsers._group_actions[0].choices["simulate"].format_help()
    assert "--jobs" in sim_help and "--workers" not in sim_help             # hidden alias
    assert main(["simulate", "scenario1", "--jobs", "0"]) == 2


def _keys(command: str, capsys) -> list[dict[str, str]]:
    assert main([command, "--keys", "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("command", sorted(KEYS))
def test_keys_have_a_type_a_doc_and_toml_defaults(command, capsys):
    rows = _keys(command, capsys)
    assert rows[0]["key"] == KEYS[command]
    for row in rows:
        assert row["type"].strip() and row["doc"].strip(), row
        if row["default"] not in ("-", "required"):
            # the default is a TOML literal: `key = default` parses
            assert "v" in tomllib.loads(f"v = {row['default']}"), row
    assert main([command, "--keys"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("# the keys of a ") and all(r["key"] in text for r in rows)


def test_scenario_keys_paste_into_a_scenario_file(capsys, tmp_path):
    """The rows up to the second reference kind, pasted as ``key = default`` lines, are a
    scenario file that loads into the defaults (with the listed wall)."""
    from ioext_pin.sim.contact import Wall
    from ioext_pin.sim.scenario import Scenario, load_scenario

    rows = _keys("simulate", capsys)
    kinds = [i for i, r in enumerate(rows) if r["key"] == "reference.kind"]
    pasted = [f"{r['key']} = {r['default']}" for r in rows[:kinds[1]]
              if r["default"] not in ("-", "required") and not r["key"].startswith("[")]
    path = tmp_path / "pasted.toml"
    path.write_text("\n".join(pasted) + "\n")
    loaded = load_scenario(path)
    default = dataclasses.replace(Scenario(), wall=Wall(), base_dir=loaded.base_dir)
    assert loaded == default
    by_key = {r["key"]: r for r in rows}
    assert by_key["wall.stiffness"]["unit"] == "N/m^1.5"
    assert by_key["wall.damping"]["unit"] == "N s/m^2.5"
    for key in ("integral_outputs", "controller_library", "internal", "internal_model"):
        assert by_key[key]["doc"] and by_key[key]["type"] != "NoneType"


def test_hunt_crossley_units_are_those_of_the_contact_law():
    """F = k d^1.5 + b d^1.5 d': k in N/m^1.5 and b in N s/m^2.5 give newtons; checked on the
    wall's own force at two penetrations (the ratio of forces is (d2/d1)^1.5 without damping)."""
    from ioext_pin.sim.contact import Wall

    wall = Wall(damping=0.0)
    f1, f2 = (wall.normal_force(d, 0.0) for d in (1e-3, 4e-3))
    assert f2 / f1 == pytest.approx(4.0 ** 1.5, rel=1e-12)
    assert f1 == pytest.approx(wall.stiffness * 1e-3 ** 1.5, rel=1e-12)
    damped = Wall(stiffness=0.0, damping=2.0e3)
    assert damped.normal_force(1e-2, 0.5) == pytest.approx(2.0e3 * 1e-2 ** 1.5 * 0.5, rel=1e-12)


@pytest.mark.parametrize("flag, dest", [("-q", "quiet"), ("--quiet", "quiet"),
                                        ("-v", "verbose"), ("--verbose", "verbose")])
def test_quiet_and_verbose_anywhere(flag, dest):
    assert getattr(build_parser().parse_args([flag, "platform"]), dest) is True
    assert getattr(build_parser().parse_args(["platform", flag]), dest) is True
    assert getattr(build_parser().parse_args(["platform"]), dest) is False


def test_quiet_silences_notes_not_errors_verbose_adds_timings(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("IOEXT_RUNS_DIR", str(tmp_path / "runs"))
    argv = ["map", "--x", "phi", "--y", "theta", "--res", "4"]
    assert main(argv) == 0
    normal = capsys.readouterr().err
    assert "writing into" in normal and " s wall" not in normal
    assert main(["-q", *argv]) == 0
    assert capsys.readouterr().err == ""                      # no note, no progress
    assert main([*argv, "-v"]) == 0
    verbose = capsys.readouterr().err
    assert "writing into" in verbose and "ioext map: " in verbose and " s CPU" in verbose
    assert "compile cache" in verbose
    assert main(["platform", str(tmp_path / "nope.toml"), "-q"]) == 2   # errors still print
    assert capsys.readouterr().err.startswith("ioext: error:")
    assert main(["-q", "platform", "-v"]) == 2
    assert "contradict" in capsys.readouterr().err

