"""``ioext demo``: one compile notice per compiling stage, naming it (issue 28, item 4), and
``--plant`` beside the platform (issue 27, one CLI grammar)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
from _platform_files import URDF_DIR

from ioext_pin import pipeline, terminal
from ioext_pin.commands import demo
from ioext_pin.errors import ConfigError

NOTICE = "ioext: compiling 3 kernels (first run, ~5 s)"


def _demo_args(**values: object) -> argparse.Namespace:
    """The demo's arguments as the CLI gives them, its stages run by ``ioext_pin.cli.main``
    (looked up when called, so that a test's monkeypatch of it applies)."""
    from ioext_pin import cli

    defaults: dict[str, object] = {"quick": True, "platform": None, "plant": None, "jobs": 2}
    return argparse.Namespace(_main=lambda argv: cli.main(argv), **(defaults | values))


def _notices(err: str) -> list[str]:
    return [line for line in err.splitlines() if " compiling " in line]


@pytest.fixture
def progress(monkeypatch: pytest.MonkeyPatch) -> None:
    """Standard error counts as a terminal (``IOEXT_PROGRESS=1``)."""
    monkeypatch.setenv("IOEXT_PROGRESS", "1")
    monkeypatch.delenv("IOEXT_NO_PROGRESS", raising=False)
    monkeypatch.delenv("NO_COLOR", raising=False)


def test_a_relayed_notice_goes_to_the_relay_once_per_command_whatever_the_terminal(
        monkeypatch, capsys):
    monkeypatch.delenv("IOEXT_PROGRESS", raising=False)       # no terminal: nothing printed
    relayed: list[tuple[int, float]] = []
    terminal.reset_compile_notice()
    with terminal.relayed_compile_notices(lambda k, s: relayed.append((k, s))):
        assert terminal.compile_notice(3, 0.5) is False        # too short to announce
        assert terminal.compile_notice(3, 4.2) and not terminal.compile_notice(2, 9.0)
        terminal.reset_compile_notice()                         # the next command
        assert terminal.compile_notice(1, 2.0)
    assert relayed == [(3, 4.2), (1, 2.0)] and capsys.readouterr().err == ""
    assert terminal.compile_notice_line(3, 4.2) == NOTICE
    terminal.reset_compile_notice()
    assert terminal.compile_notice(3, 4.2) is False            # no relay, no terminal


def _compiling_stages(monkeypatch: pytest.MonkeyPatch, calls: list[list[str]]) -> None:
    """Every stage is a command that announces a cold compile (as the CLI does: its own
    notice flag reset first)."""
    def fake_main(argv: list[str]) -> int:
        calls.append(list(argv))
        terminal.reset_compile_notice()
        terminal.compile_notice(3, 4.2)
        terminal.compile_notice(2, 9.0)                  # the same command: not announced
        print(f"ran {argv[0]}")
        return 0

    monkeypatch.setattr("ioext_pin.cli.main", fake_main)


@pytest.mark.parametrize("jobs", [1, 2], ids=["in-process", "forked"])
def test_a_cold_demo_prints_one_notice_for_all_its_stages(jobs, tmp_path, monkeypatch, capsys,
                                                          progress):
    """Each stage announces its compile (twice: only the first counts); the demo prints one
    line per stage with the stage's name (forked stages send theirs through the
    stage-status pipe), none in the stages' own logs; nothing with -q."""
    calls: list[list[str]] = []
    _compiling_stages(monkeypatch, calls)
    terminal.reset_compile_notice()
    demo.run(_demo_args(out=str(tmp_path / "d"), jobs=jobs))
    err = capsys.readouterr().err
    keys = [stage.key for stage in pipeline.STAGES]
    notices = _notices(err)
    assert sorted(notices) == sorted(f"ioext: {key}: compiling 3 kernels (first run, ~5 s)"
                                     for key in keys)
    if jobs == 1:                                       # in order, one per stage
        assert notices == [f"ioext: {key}: compiling 3 kernels (first run, ~5 s)" for key in keys]
    assert len(calls) == (len(pipeline.STAGES) if jobs == 1 else 0)   # forked: not here
    logs = (tmp_path / "d" / "logs").glob("*.stderr.txt")
    assert not any("compiling" in p.read_text() for p in logs if jobs > 1)
    terminal.reset_compile_notice()
    with terminal.verbosity_level(terminal.QUIET):
        demo.run(_demo_args(out=str(tmp_path / "q"), jobs=jobs))
    assert _notices(capsys.readouterr().err) == []


def test_no_demo_notice_off_a_terminal(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("IOEXT_PROGRESS", raising=False)
    _compiling_stages(monkeypatch, [])
    terminal.reset_compile_notice()
    demo.run(_demo_args(out=str(tmp_path / "d")))
    assert _notices(capsys.readouterr().err) == []


def heavy_plant(folder: Path) -> Path:
    """The bundled Quad-IO with a 3.0 kg body instead of 2.25 kg (same rotors)."""
    urdf = (URDF_DIR / "quad_io.urdf").read_text()
    assert urdf.count('<mass value="2.25"/>') == 1
    (folder / "heavy_io.urdf").write_text(urdf.replace('<mass value="2.25"/>',
                                                       '<mass value="3.0"/>'))
    text = (URDF_DIR / "quad_io.toml").read_text().replace('urdf = "quad_io.urdf"',
                                                           'urdf = "heavy_io.urdf"')
    assert 'urdf = "heavy_io.urdf"' in text
    path = folder / "heavy_io.toml"
    path.write_text(text)
    return path


def test_plant_is_passed_to_the_stages_that_fly_and_only_once():
    out, plant = Path("/o"), "heavy.toml"
    for key in ("verify", "scenario1", "scenario2"):
        for platform in (None, "hexa_io"):
            argv = pipeline.stage(key).arguments(out, True, None, platform, plant)
            assert argv.count("--plant") == 1 and argv[argv.index("--plant") + 1] == plant
    for key in ("platform", "check", "maps", "mount", "playback", "report"):
        assert "--plant" not in pipeline.stage(key).arguments(out, True, None, "hexa_io", plant)
    s2 = pipeline.stage("scenario2").arguments(out, platform="hexa_io")   # no --plant: itself
    assert s2[s2.index("--plant") + 1] == "hexa_io"
    assert "--plant" not in pipeline.stage("scenario1").arguments(out, platform="hexa_io")


def test_demo_plant_flies_in_verify_and_the_scenarios_and_the_page_says_so(tmp_path,
                                                                           monkeypatch):
    from ioext_pin.cli import build_parser
    from ioext_pin.report.stages import first_screen, stage_commands

    plant = str(heavy_plant(tmp_path))
    calls: list[list[str]] = []
    monkeypatch.setattr("ioext_pin.cli.main", lambda argv: calls.append(list(argv)) or 0)
    args = build_parser().parse_args(["demo", "hexa_io", "--plant", plant, "--quick"])
    assert args.plant == plant
    demo.run(_demo_args(out=str(tmp_path / "d"), platform="hexa_io", plant=plant, jobs=1))
    flown = {argv[0] + (argv[1] if argv[0] == "simulate" else "") for argv in calls
             if plant in argv}
    assert flown == {"verify", "simulatescenario1", "simulatescenario2"}
    log = json.loads((tmp_path / "d" / "logs" / "stages.json").read_text())
    assert log["plant"] == plant and log["platform"] == "hexa_io"
    assert f"--plant {plant}" in stage_commands(tmp_path / "d")["verify"]
    assert first_screen(tmp_path / "d", [])["plant"] == (
        "Model: hexa_io; plant flown by verify, Scenario 1 and Scenario 2: heavy_io.toml "
        "(--plant)")


def test_demo_refuses_a_missing_plant_before_making_a_folder(tmp_path):
    with pytest.raises(ConfigError, match="plant file not found: nope.toml"):
        demo.run(_demo_args(out=str(tmp_path / "d"), plant="nope.toml"))
    assert not (tmp_path / "d").exists()


@pytest.mark.slow
def test_cold_demo_notice_per_stage_and_the_heavier_plant_flies(tmp_path, monkeypatch, capsys,
                                                           progress):
    """A real quick demo of two stages on an empty cache, forked: one notice per compiling
    stage, naming it; the Scenario 1
    study records the heavier plant; the warm re-run compiles nothing and says nothing."""
    from ioext_pin import codegen
    from ioext_pin.cli import main

    monkeypatch.setenv("IOEXT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(codegen, "_private_cache", None)
    monkeypatch.setattr(pipeline, "schedule", lambda done, started, *plan: [
        s for s in _schedule(done | _SKIPPED, started | _SKIPPED, *plan)
        if s.key in ("verify", "scenario1", "report")])
    plant = str(heavy_plant(tmp_path))
    for run in ("cold", "warm"):
        main(["demo", "--plant", plant, "--quick", "--jobs", "2", "--out",
              str(tmp_path / run)])
        named = [line.split(":")[1].strip() for line in _notices(capsys.readouterr().err)]
        if run == "cold":
            assert named and len(set(named)) == len(named), named
            assert set(named) <= {"verify", "scenario1"}, named
        else:
            assert named == []
    study = json.loads(next((tmp_path / "cold" / "scenario1").glob("*.json")).read_text())
    assert Path(study["plant_platform"]["file"]).name == "heavy_io.toml"
    assert "plant flown by verify, Scenario 1 and Scenario 2: heavy_io.toml" in (
        tmp_path / "cold" / "report.html").read_text()


_schedule = pipeline.schedule
_SKIPPED = {s.key for s in pipeline.STAGES} - {"verify", "scenario1", "report"}
