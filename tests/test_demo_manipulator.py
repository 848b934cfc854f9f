"""Issue 26 (demo PLATFORM): ``ioext demo`` on an aerial manipulator runs the arm's stages
(:data:`ioext_pin.pipeline.ARM_STAGES`), writes its report and quotes ``ioext check``'s verdict:
green only when proven, never for a sampled check, an undecided or a violated proof."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest
from _runs import page_commands

from ioext_pin import pipeline
from ioext_pin.cli import build_parser, main
from ioext_pin.commands import demo
from ioext_pin.report import report_data
from ioext_pin.report.summary import GOOD

ARM = "borinot_fa2_com"


@pytest.mark.parametrize("quick", [False, True])
@pytest.mark.parametrize("stage", pipeline.ARM_STAGES, ids=lambda s: s.key)
def test_every_arm_stage_parses_as_a_command(stage, quick, tmp_path):
    argv = stage.arguments(tmp_path, quick, platform=ARM)
    assert build_parser().parse_args(argv).command == stage.argv[0]
    assert "{" not in " ".join(argv)


def test_arm_stages_are_the_manipulator_job():
    assert pipeline.stages_for(ARM) is pipeline.ARM_STAGES
    assert pipeline.stages_for(None) is pipeline.STAGES
    assert pipeline.stages_for("quad_io") is pipeline.STAGES
    keys = [s.key for s in pipeline.ARM_STAGES]
    assert keys == ["platform", "check", "arm_maps", "verify", "arm_run", "arm_playback",
                    "export", "report"]
    assert pipeline.joint_axes(ARM) == ("q_j1", "q_j2")
    assert pipeline.stage("arm_maps").arguments(".", platform=ARM)[:5] == [
        "map", "--x", "q_j1", "--y", "q_j2"]
    assert pipeline.prerequisites("arm_playback", pipeline.ARM_STAGES) == ("arm_run",)
    assert pipeline.prerequisites("report", pipeline.ARM_STAGES) == tuple(keys[:-1])
    first = [s.key for s in pipeline.schedule(set(), set(), pipeline.ARM_STAGES)]
    assert "arm_playback" not in first and "report" not in first


def test_demo_runs_the_arm_stages_in_order(tmp_path, monkeypatch):
    calls: list[list[str]] = []

    def fake_main(argv):
        calls.append(list(argv))
        return 0

    monkeypatch.setattr("ioext_pin.cli.main", fake_main)
    out = tmp_path / "demo"
    from ioext_pin import cli

    args = argparse.Namespace(_main=lambda argv: cli.main(argv), out=str(out), quick=True,
                              platform=ARM, seed=None, jobs=1)
    assert demo.run(args) == 0
    assert calls == [s.arguments(out, quick=True, platform=ARM) for s in pipeline.ARM_STAGES]
    log = json.loads((out / pipeline.STAGE_LOG).read_text())
    assert log["arm"] is True and list(log["stages"]) == [s.key for s in pipeline.ARM_STAGES]


def _arm_folder(tmp_path: Path, check: dict) -> Path:
    """A demo folder of an aerial manipulator with ``check`` as its check.json."""
    out = tmp_path / "arm"
    (out / "logs").mkdir(parents=True)
    (out / "check.json").write_text(json.dumps(check))
    stages = {s.key: {"command": s.command(".", True, None, ARM), "exit": 0, "status": "passed",
                      "reasons": []} for s in pipeline.ARM_STAGES}
    (out / pipeline.STAGE_LOG).write_text(json.dumps(
        {"quick": True, "platform": ARM, "arm": True, "stages": stages, "failures": []}))
    return out


def test_a_sampled_check_of_a_manipulator_is_not_green(tmp_path, capsys):
    """``ioext check --no-prove`` on Borinot's joint outputs finds no failure on its samples,
    which is undecided (exit 1), never more: the report quotes that verdict, not green, and
    lists the arm's sections."""
    platform = tmp_path / "joints.toml"
    platform.write_text('extends = "borinot_fa2_com"\n\n[outputs]\nauxiliary = ["q_j1", "q_j2"]\n')
    assert main(["check", str(platform), "--json", "--no-prove", "--samples", "200"]) == 1
    check = json.loads(capsys.readouterr().out)
    assert (check["verdict"], check["method"]) == ("undecided", "samples")
    out = _arm_folder(tmp_path, check)
    data = report_data(out, out)
    summary = data["summary"]
    assert summary["theorem"].startswith("Theorem 1: undecided")
    assert summary["theorem_cls"] != GOOD and summary["cls"] != GOOD
    assert [s["key"] for s in data["sections"]] == ["check", "arm_maps", "verify", "arm_run",
                                                    "arm_playback", "export"]
    assert data["sections"][1]["command"].startswith("ioext map --x q_j1 --y q_j2")


@pytest.mark.slow
def test_quick_demo_of_borinot(tmp_path, capsys):
    """The whole quick demo of the bundled Borinot (CoM velocity): every stage runs; the proof
    finds Γ singular inside the envelope, so check fails, the export is refused with that
    verdict, the demo exits 1 and its report's first screen is red, quoting check.json's
    verdict; the playback draws the arm's links."""
    out = tmp_path / "demo"
    code = main(["demo", ARM, "--quick", "--out", str(out), "--jobs", "2"])
    err = capsys.readouterr().err
    check = json.loads((out / "check.json").read_text())
    log = json.loads((out / pipeline.STAGE_LOG).read_text())
    assert set(log["stages"]) == {s.key for s in pipeline.ARM_STAGES}
    statuses = {k: v["status"] for k, v in log["stages"].items()}
    assert all(statuses[k] == "passed" for k in ("platform", "arm_maps", "verify", "arm_run",
                                                 "arm_playback", "report")), statuses
    # Γ singular at a state of the envelope the proof evaluates exactly (its first box)
    assert check["verdict"] == "violated"
    assert code == 1 and statuses["check"] == "failed" and statuses["export"] == "failed"
    assert "refusing to export, Theorem 1 does not hold" in err
    assert json.loads((out / "export.json").read_text())["exported"] is False
    data = report_data(out, out)
    assert data["summary"]["theorem"].startswith("Theorem 1: violated")
    assert data["summary"]["theorem_cls"] != GOOD and data["summary"]["cls"] != GOOD
    links = {c["path"] for c in page_commands((out / "playback.html").read_text())
             if c["type"] == "set_object" and "/visuals/" in c["path"]}
    assert any("flying_arm_2__link2" in path for path in links)
    assert (out / "report.html").is_file()
