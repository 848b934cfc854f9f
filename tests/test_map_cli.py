"""``ioext map``: exit codes, files written, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ioext_pin.cli import main


def test_state_map_writes_outputs(tmp_path, capsys):
    code = main(["map", "--x", "phi", "--y", "theta", "--res", "30", "--metric", "cond",
                 "--fix", "f3=15", "--out", str(tmp_path), "--no-worst-case"])
    assert code == 0
    out = capsys.readouterr().out
    assert "det Gamma = 1/(f3**2*cos(phi))" in out
    for name in ("gamma_phi_theta.png", "gamma_phi_theta.npz", "gamma_phi_theta.html",
                 "closed_form.json"):
        assert (tmp_path / name).is_file()
    with np.load(tmp_path / "gamma_phi_theta.npz") as data:
        assert data["gamma"].shape == (30, 30) and data["base_state"][12] == 15.0
    assert "--fix f3=15" in (tmp_path / "gamma_phi_theta.html").read_text()


def test_worst_case_is_written_with_its_seed(tmp_path, capsys):
    assert main(["map", "--x", "psi", "--y", "f3", "--res", "8", "--seed", "5",
                 "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "worst_case.json").read_text())
    assert data["seed"] == 5 and data["improves_on_sampling"]
    assert "worst case over the envelope" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--x", "roll", "--y", "theta"], "--x: unknown state 'roll'"),
    (["--x", "phi", "--y", "theta", "--range-x", "2:1"], "--range-x"),
    (["--x", "phi", "--y", "theta", "--range-y", "a:b"], "--range-y"),
    (["--x", "phi"], "--x and --y are required"),
    (["--x", "phi", "--y", "theta", "--fix", "nope=1"], "--fix: unknown state 'nope'"),
    (["--x", "phi", "--y", "theta", "--res", "1"], "--res"),
    (["--mount", "--x", "aux_q.azimuth"], "unknown mount parameter"),
])
def test_bad_input_exits_2_with_one_line(argv, message, tmp_path, capsys):
    assert main(["map", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ioext: error: ") and message in err and err.count("\n") == 1


def test_missing_platform_file_exits_2(tmp_path, capsys):
    assert main(["map", str(tmp_path / "none.toml"), "--x", "phi", "--y", "theta"]) == 2
    assert "ioext: error:" in capsys.readouterr().err


def test_mount_mode_via_subprocess(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ioext_pin", "map", "--mount", "--res", "9",
                           "--samples", "8", "--no-worst-case", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "collinear): Condition 2 FAILS" in proc.stdout
    assert "best mounting" in proc.stdout
    for name in ("mount.png", "mount.npz", "mount.json", "mount.html"):
        assert (tmp_path / name).is_file()
