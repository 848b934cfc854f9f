"""``ioext export``: a platform that is not ours end to end, --verify, --json, bad input."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ioext_pin.cli import main

URDF_DIR = Path(__file__).resolve().parents[1] / "urdf"
FAST = ["--samples", "200", "--duration", "1", "--bench-calls", "1000"]
needs_cc = pytest.mark.skipif(shutil.which("make") is None or
                              (shutil.which("gcc") is None and shutil.which("cc") is None),
                              reason="no C compiler or make")


@pytest.fixture(scope="module")
def foreign_platform(tmp_path_factory) -> Path:
    """Quad-IO re-built: 3.1 kg, first auxiliary rotor tilted, second offset and tilted, both
    +-8 N."""
    folder = tmp_path_factory.mktemp("foreign")
    urdf = (URDF_DIR / "quad_io.urdf").read_text().replace('<mass value="2.25"/>',
                                                          '<mass value="3.1"/>')
    urdf = urdf.replace('<origin xyz="0 -0.25 0" rpy="-1.5707963267948966 0 0"/>',
                        '<origin xyz="0.04 -0.3 0.05" rpy="-1.5707963267948966 0 0"/>')
    assert "3.1" in urdf and "0.04 -0.3 0.05" in urdf
    (folder / "robot.urdf").write_text(urdf)
    toml = (URDF_DIR / "quad_io.toml").read_text().replace('urdf = "quad_io.urdf"',
                                                           'urdf = "robot.urdf"')
    toml = toml.replace('frame = "aux_x"', 'frame = "aux_x"\naxis = [0.3, 0.0, 1.0]')
    toml = toml.replace('frame = "aux_y"', 'frame = "aux_y"\naxis = [0.0, 0.2, 1.0]')
    toml = toml.replace("thrust_min = -16.0\nthrust_max = 16.0",
                        "thrust_min = -8.0\nthrust_max = 8.0")
    assert toml.count("thrust_max = 8.0") == 2
    path = folder / "robot.toml"
    path.write_text(toml)
    return path


@pytest.mark.slow
@needs_cc
def test_foreign_platform_exports_builds_passes_and_verifies(foreign_platform, tmp_path,
                                                            capsys):
    out = tmp_path / "lib"
    code = main(["export", str(foreign_platform), "--out", str(out), "--integral", *FAST])
    text = capsys.readouterr().out
    assert code == 0 and "0 mismatches" in text and "cost per ioext_step" in text
    layout = json.loads((out / "layout.json").read_text())
    assert layout["platform"] == str(foreign_platform) and layout["n_zeta"] == 6
    proc = subprocess.run(["make", "-s", "-C", str(out), "test"], capture_output=True, text=True)
    assert proc.returncode == 0 and "0 mismatches" in proc.stdout
    # the foreign law differs from the bundled one (mass and rotor geometry reach the C code)
    bundled = tmp_path / "bundled"
    assert main(["export", "--out", str(bundled), "--integral", *FAST]) == 0
    capsys.readouterr()
    assert (out / "ioext_outer_loop.c").read_text() != (bundled / "ioext_outer_loop.c").read_text()
    # --verify on the existing folder: no re-export, both scenarios within 1e-12
    code = main(["export", str(foreign_platform), "--out", str(out), "--integral", "--verify",
                 "--json", *FAST])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["exported"] is False
    assert [(v["kind"], v["passed"]) for v in data["verify"]] == [("open loop", True)] * 2 + [
        ("closed loop", True)] * 2
    # Scenario 2's wall push asks aux_y for more than its range: noted, not a failure
    assert [v["run_status"].split()[0].rstrip(":") for v in data["verify"][2:]] == [
        "completed", "infeasible"]
    assert all(v["max_rel_deviation"] <= v["tolerance"] for v in data["verify"])
    # --verify with other settings than the folder's: one line, exit 2
    code = main(["export", str(foreign_platform), "--out", str(out), "--verify", *FAST])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("ioext: error:") and "other settings" in err


def test_failing_check_is_refused_with_its_verdict(tmp_path, capsys):
    code = main(["export", "--aux", "static", "--out", str(tmp_path / "x"), *FAST])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and err.startswith("ioext: error:")
    assert "refusing to export" in err and "Condition 1 fails" in err
    assert not (tmp_path / "x").exists()


def _one_line_error(args: list[str]) -> tuple[int, str]:
    proc = subprocess.run([sys.executable, "-m", "ioext_pin", "export", *args],
                          capture_output=True, text=True, env={**os.environ})
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith("ioext: error:")
    return proc.returncode, proc.stderr


def test_bad_input_one_line_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, err = _one_line_error(["--out", str(blocker / "sub"), *FAST])
    assert code == 2 and "is a file, not a folder" in err
    gains = tmp_path / "g.toml"
    gains.write_text("[gains]\nvx = [1.0, -2.0, 3.0]\n")
    code, err = _one_line_error(["--gains", str(gains), "--out", str(tmp_path / "o"), *FAST])
    assert code == 2 and "not Hurwitz" in err
    gains.write_text("[gains]\nvq = [1.0]\n")
    code, err = _one_line_error(["--gains", str(gains), "--out", str(tmp_path / "o"), *FAST])
    assert code == 2 and "unknown outputs" in err
    code, err = _one_line_error(["--max-condition", "-3", "--out", str(tmp_path / "o")])
    assert code == 2 and re.search(r"must be a finite number > 0", err)
    assert not (tmp_path / "o").exists()


@needs_cc
def test_export_without_integral_action(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("IOEXT_RUNS_DIR", str(tmp_path / "runs"))   # without --out: fresh folder
    assert main(["export", "--json", *FAST]) == 0
    data = json.loads(capsys.readouterr().out)
    (out,) = (tmp_path / "runs").iterdir()
    assert out.name.startswith("export-quad_io-") and data["directory"] == str(out)
    assert data["exported"] is True and data["layout"]["n_zeta"] == 0
    assert "0 mismatches" in data["test"] and data["cost"]["bench"]["calls"] == 1000
    assert "#define IOEXT_N_ZETA 0" in (out / "ioext.h").read_text()
    assert "none (exported without integral action)" in (out / "README.md").read_text()


def test_the_export_proves_condition_2_and_says_when_it_could_not(tmp_path, capsys,
                                                                   monkeypatch):
    """The export's check proves Condition 2 over the envelope (the bundled Quad-IO: proven, no
    note); when the proof's budget runs out the export still goes ahead on the sampled check and
    says so in one note on standard error (never a silent green)."""
    from ioext_pin.commands import export as export_command
    from ioext_pin.engine import theorem

    verdicts: list[str] = []
    real_check = theorem.check

    def recording_check(*args, **kwargs):
        report = real_check(*args, **kwargs)
        verdicts.append(report.status)
        return report

    monkeypatch.setattr(theorem, "check", recording_check)
    assert main(["export", "--json", "--out", str(tmp_path / "a"), *FAST]) == 0
    assert verdicts == ["proven"] and "not proven" not in capsys.readouterr().err
    monkeypatch.setattr(export_command, "EXPORT_PROOF_SECONDS", 1e-4)
    assert main(["export", "--json", "--out", str(tmp_path / "b"), *FAST]) == 0
    err = capsys.readouterr().err
    assert verdicts[-1] == "undecided"
    assert "ioext: note:" in err and "Condition 2 not proven over the envelope" in err
