"""``ioext verify``: report keys, files, exit codes; and the analysis script's short run."""

from __future__ import annotations

import json
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from ioext_pin.cli import main
from ioext_pin.linear.plots import FIGURES
from ioext_pin.platforms.model import bundled_platform

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def verified(tmp_path_factory):
    out = tmp_path_factory.mktemp("verify")
    return out, main(["verify", "--json", "--quick", "--out", str(out)])


def test_json_report_and_files(verified, capsys):
    out, code = verified
    assert code == 0
    report = json.loads((out / "verify.json").read_text())
    for key in ("designed_poles", "linearization_poles", "match_error", "unobservable_modes",
                "robustness", "zeros"):
        assert key in report
    assert all(len(p) == 2 for p in report["designed_poles"] + report["linearization_poles"])
    assert len(report["linearization_poles"]) == 18 and len(report["designed_poles"]) == 15
    assert report["match_error"] < 1e-6 and report["crosscheck_error"] < 1e-5
    assert "mass_mismatch_boundary" in report["robustness"]
    assert set(report["zeros"]) == {"quad", "quad-io"}
    assert [set(m["states"]) for m in report["unobservable_modes"]] == [{"px", "py", "pz"}]
    for name in list(FIGURES) + ["verify.npz"]:
        assert (out / name).stat().st_size > 0
    assert set(report["files"]) == set(FIGURES) | {"verify.json", "verify.npz"}


def test_mismatched_true_plant_fails_the_pole_match(tmp_path, capsys):
    # the lumped tool adds 50 g the controllers do not know about: poles move, exit 1
    code = main(["verify", str(bundled_platform("quad_io_tool")), "--quick",
                 "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert code == 1
    assert "verdict: FAILED" in text and "match error" in text
    assert json.loads((tmp_path / "verify.json").read_text())["match_error"] > 1e-6


def test_bad_platform_is_a_one_line_error():
    proc = subprocess.run([sys.executable, "-m", "ioext_pin", "verify", "no/such/file.toml"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("ioext: error: platform file not found")


def test_analysis_script_short_run(tmp_path):
    script = runpy.run_path(str(ROOT / "analysis" / "verify_linear.py"))
    assert script["main"](["--quick", "--out", str(tmp_path)]) == 0
    for name in ("poles.csv", "steady_state.csv", "zeros.csv", "verify.json", *FIGURES):
        assert (tmp_path / name).stat().st_size > 0
