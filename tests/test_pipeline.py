"""The main job as data: every stage is a valid ``ioext`` command line, ``ioext demo`` runs exactly
those stages in order, and the report's "regenerate" lines are those command lines."""

from __future__ import annotations

import argparse
import html
import json
import shlex

import pytest

from ioext_pin import pipeline, report
from ioext_pin.cli import build_parser
from ioext_pin.commands import demo


def _demo_args(**values: object) -> argparse.Namespace:
    """The demo's arguments as the CLI gives them: with ``ioext_pin.cli.main`` (which runs its
    stages; looked up now, so that a test's monkeypatch of it applies)."""
    from ioext_pin import cli

    return argparse.Namespace(_main=lambda argv: cli.main(argv), **values)


@pytest.mark.parametrize("quick", [False, True])
@pytest.mark.parametrize("stage", pipeline.STAGES, ids=lambda s: s.key)
def test_every_stage_parses_as_a_command(stage, quick, tmp_path):
    args = build_parser().parse_args(stage.arguments(tmp_path, quick))
    assert args.command == stage.argv[0]
    assert "{out}" not in " ".join(stage.arguments(tmp_path, quick))


def test_command_lines_are_literal(tmp_path):
    out = tmp_path / "o"
    assert pipeline.stage("check").command(out) == f"ioext check --json > {out}/check.json"
    assert pipeline.stage("mount").command(out, quick=True) == \
        f"ioext map --mount --out {out}/mount --force --res 25"
    assert shlex.split(pipeline.stage("scenario1").command(out, quick=True)) == [
        "ioext", "simulate", "scenario1", "--study", "--mc", "8", "--out", f"{out}/scenario1",
        "--force", "--mc", "2", "--set", "duration=6"]
    assert pipeline.stage("report").command(out) == f"ioext report {out}"
    with pytest.raises(KeyError):
        pipeline.stage("nope")


def test_demo_runs_every_stage_in_order(tmp_path, monkeypatch, capsys):
    calls: list[list[str]] = []

    def fake_main(argv):
        calls.append(list(argv))
        print(f"ran {argv[0]}")                  # demo sends each stage's stdout to its file
        return 1 if argv[0] == "check" else 0    # a verdict, not a failure

    monkeypatch.setattr("ioext_pin.cli.main", fake_main)
    out = tmp_path / "demo"
    # every stage runs, the report too; a negative verdict makes the demo exit 1
    assert demo.run(_demo_args(out=str(out), quick=True, platform=None)) == 1
    assert calls == [s.arguments(out, quick=True) for s in pipeline.STAGES]
    assert (out / "check.json").read_text() == "ran check\n"
    assert (out / "logs" / "maps.txt").read_text() == "ran map\n"
    log = json.loads((out / "logs" / "stages.json").read_text())      # what the report shows
    assert log["quick"] is True
    assert log["stages"]["scenario1"]["command"] == pipeline.stage("scenario1").command(".", True)
    assert log["stages"]["check"]["exit"] == 1
    assert log["stages"]["check"]["status"] == "failed"
    assert log["stages"]["check"]["reasons"] == ["ran check"]     # its last line, no message
    assert log["stages"]["maps"] == log["stages"]["maps"] | {"status": "passed", "reasons": []}
    # the fake studies wrote no study JSON: what they found is unknown, an error
    assert log["failed"] is True and [(f["stage"], f["status"]) for f in log["failures"]] == [
        ("check", "failed"), ("scenario1", "error"), ("scenario2", "error")]
    printed = capsys.readouterr()
    assert f"report: {(out / 'report.html').resolve()}" in printed.out
    assert "ioext: demo: stage check failed: ran check" in printed.err


def test_demo_seed_reaches_every_sampling_stage(tmp_path, monkeypatch, capsys):
    calls: list[list[str]] = []

    def fake_main(argv):
        calls.append(list(argv))
        return 0

    monkeypatch.setattr("ioext_pin.cli.main", fake_main)
    out = tmp_path / "demo"
    assert demo.run(_demo_args(out=str(out), quick=True, seed=11, json=True,
                                       platform=None)) == 1       # no study JSON: error
    seeded = {s.key for s in pipeline.STAGES if s.seeded}
    assert seeded >= {"check", "maps", "mount", "verify", "scenario1", "scenario2"}
    for stage, argv in zip(pipeline.STAGES, calls):
        assert (argv[-2:] == ["--seed", "11"]) == (stage.key in seeded), stage.key
    printed = json.loads(capsys.readouterr().out)
    assert printed["seed"] == 11 and printed["quick"] is True
    assert printed["stages"]["verify"]["command"].endswith("--quick --seed 11")
    assert sorted(printed["verdicts_to_read"]) == ["scenario1", "scenario2"]


def test_demo_stops_at_a_failed_stage(tmp_path, monkeypatch, capsys):
    calls: list[str] = []

    def fake_main(argv):
        calls.append(argv[0])
        return 2 if argv[0] == "map" else 0

    monkeypatch.setattr("ioext_pin.cli.main", fake_main)
    assert demo.run(_demo_args(out=str(tmp_path), quick=False, platform=None)) == 2
    assert calls == ["platform", "check", "map", "report"]     # the report lists the failure
    assert "demo stage 'maps' failed (exit 2)" in capsys.readouterr().err


def test_report_regenerate_lines_are_the_stage_commands(tmp_path):
    page = report.build_report(tmp_path).read_text()
    expected = ("ioext map --x phi --y theta --out ./maps --force && ioext map --x phi --y f3 "
                "--metric cond --no-worst-case --out ./maps_thrust --force")  # from the folder
    assert f"regenerate (from this folder): <code>{html.escape(expected)}</code>" in page
    check = html.escape("ioext check --json > check.json")
    assert f"regenerate (from this folder): <code>{check}</code>" in page


def test_demo_on_a_users_platform_names_it_in_every_stage(tmp_path, monkeypatch):
    """``ioext demo hexa_io``: the platform is the model of every stage (positional for the
    analyses, ``--set platform=`` and ``--plant`` for the scenarios)."""
    calls: list[list[str]] = []
    monkeypatch.setattr("ioext_pin.cli.main", lambda argv: calls.append(list(argv)) or 0)
    assert demo.run(_demo_args(out=str(tmp_path / "d"), quick=True,
                                       platform="hexa_io")) == 1   # no study JSON: error
    by_command = {argv[0] + (argv[1] if argv[0] == "simulate" else ""): argv for argv in calls}
    for command in ("platform", "check", "verify"):
        assert "hexa_io" in by_command[command]
    assert all("hexa_io" in argv for argv in calls if argv[0] == "map")
    assert "platform=hexa_io" in by_command["simulatescenario1"]
    s2 = by_command["simulatescenario2"]
    assert "platform=hexa_io" in s2 and s2[s2.index("--plant") + 1] == "hexa_io"
    for argv in calls:                                 # every stage line still parses
        build_parser().parse_args(argv)
    log = json.loads((tmp_path / "d" / "logs" / "stages.json").read_text())
    assert log["platform"] == "hexa_io" and "hexa_io" in log["stages"]["verify"]["command"]
    assert "hexa_io" in report.stage_commands(tmp_path / "d")["check"]   # regenerate lines


def test_schedule_waits_for_the_stages_a_stage_reads():
    keys = [s.key for s in pipeline.STAGES]
    assert pipeline.prerequisites("playback") == ("scenario2",)
    assert pipeline.prerequisites("report") == tuple(keys[:-1])
    assert pipeline.prerequisites("maps") == ()
    first = [s.key for s in pipeline.schedule(set(), set())]
    assert first == [k for k in keys if k not in ("playback", "report")]
    started = set(keys) - {"playback", "report"}
    assert [s.key for s in pipeline.schedule(started - {"scenario2"}, started)] == []
    assert [s.key for s in pipeline.schedule(started, started)] == ["playback"]
    assert [s.key for s in pipeline.schedule(started | {"playback"},
                                             started | {"playback"})] == ["report"]


def _meeting_main(folder):
    """A stand-in for ``ioext``: each simulation marks its start in ``folder``, waits (up to
    30 s) until the other one has started too (they cannot meet unless they run at once), holds
    0.3 s and marks its end; the playback fails (exit 3) unless Scenario 2 had ended when it
    started; everything else is instant."""
    def main(argv):
        import sys
        import time

        print(f"ran {argv[0]}")
        print(f"progress of {argv[0]}", file=sys.stderr)
        if argv[0] == "simulate":
            (folder / f"{argv[1]}.started").touch()
            deadline = time.monotonic() + 30.0
            while len(list(folder.glob("*.started"))) < 2:
                if time.monotonic() > deadline:
                    return 3
                time.sleep(0.01)
            time.sleep(0.3)
            (folder / f"{argv[1]}.ended").touch()
        if argv[0] == "play" and not (folder / "scenario2.ended").exists():
            return 3
        return 1 if argv[0] == "check" else 0

    return main


def test_demo_runs_independent_stages_concurrently(tmp_path, monkeypatch, capsys):
    """--jobs 2: each stage in a forked process (stdout to its file, stderr to its log), the
    two studies at once (the heaviest first; they meet while both run), playback after
    Scenario 2, the report last."""
    meeting = tmp_path / "meeting"
    meeting.mkdir()
    monkeypatch.setattr("ioext_pin.cli.main", _meeting_main(meeting))
    out = tmp_path / "demo"
    assert demo.run(_demo_args(out=str(out), quick=True, platform=None, jobs=2)) == 1
    log = json.loads((out / "logs" / "stages.json").read_text())
    assert log["jobs"] == 2 and set(log["stages"]) == {s.key for s in pipeline.STAGES}
    entries = log["stages"]
    assert entries["check"]["exit"] == 1 and (out / "check.json").read_text() == "ran check\n"
    assert (out / "logs" / "maps.txt").read_text() == "ran map\n"
    assert (out / "logs" / "maps.stderr.txt").read_text() == "progress of map\n"
    s1, s2 = entries["scenario1"], entries["scenario2"]
    assert s1["exit"] == s2["exit"] == 0                            # they met: concurrent
    assert all(e["started"] >= s2["started"] for e in entries.values())     # the first
    assert s1["seconds"] >= 0.3 and s2["seconds"] >= 0.3
    assert entries["playback"]["exit"] == 0                       # after Scenario 2 ended
    assert entries["playback"]["started"] >= s2["started"] + 0.2   # (0.1 s rounding)
    assert all(entries["report"]["started"] >= e["started"] for e in entries.values())
    assert all(e["cpu_seconds"] >= 0.0 for e in entries.values())
    assert entries["check"]["status"] == "failed" and entries["maps"]["status"] == "passed"
    assert "ioext: demo: stage check failed" in capsys.readouterr().err


def test_a_failed_concurrent_stage_stops_the_demo_with_its_message(tmp_path, monkeypatch, capsys):
    def failing_main(argv):
        import sys

        print("ioext: error: the map is broken", file=sys.stderr)
        return 2 if argv[0] == "map" else 0

    monkeypatch.setattr("ioext_pin.cli.main", failing_main)
    out = tmp_path / "demo"
    assert demo.run(_demo_args(out=str(out), quick=True, platform=None, jobs=2)) == 2
    err = capsys.readouterr().err
    assert "ioext: error: the map is broken" in err and "failed (exit 2)" in err
    stages = json.loads((out / "logs" / "stages.json").read_text())["stages"]
    assert "report" in stages and "playback" not in stages     # the report still written


def test_each_stage_declares_the_folder_and_files_it_writes(tmp_path):
    """A stage's ``--out`` is its declared folder, its ``--html`` or standard output its main
    file; playback reads the runs Scenario 2 declares; the report's sections need only files
    their stage declares, and a name a stage does not declare is refused."""
    for s in pipeline.STAGES:
        args = s.arguments(tmp_path)
        if "--out" in args and s.key != "report":
            assert args[args.index("--out") + 1] == f"{tmp_path}/{s.folder}" and s.folder
        if "--html" in args:
            assert args[args.index("--html") + 1] == str(s.path(tmp_path))
        if s.stdout:
            assert s.output_file(tmp_path) == tmp_path / s.files[0] and not s.folder
    played = pipeline.stage("playback").arguments(tmp_path)[1:3]
    assert played == [str(pipeline.stage("scenario2").path(tmp_path, n)) for n in pipeline.PLAYED]
    assert pipeline.stage("mount").path(tmp_path) == tmp_path / "mount" / "mount.json"
    assert pipeline.stage("scenario1").declares("runs/run_000.npz")
    with pytest.raises(KeyError, match="writes no file 'verify.json'"):
        pipeline.stage("mount").path(tmp_path, "verify.json")
    for section in report.SECTIONS:
        assert section.files and all(pipeline.stage(section.stages[0]).declares(name)
                                     for name in section.files)
    assert report.REPORT_NAME == pipeline.stage("report").files[0] == "report.html"
