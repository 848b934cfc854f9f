"""Issue 29's "Done when" from the installed wheel: the chain of
``tests/test_px4_outer.py::test_done_when_chain_from_the_cli`` run by the installed ``ioext``
console script alone, in a temporary folder outside the source tree (conftest's ``wheel_venv``).

The test holds the command grammar and the outcomes (exit codes, verdict and status words, the
parameters carried from the log to the run file and to the export), not what the exported C
computes (``tests/test_export_px4.py`` does)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from _wheel import REPO, run_clean, strict_json

from ioext_pin.px4.parameters import DEFAULTS

pytestmark = pytest.mark.slow

# four of PX4 v1.15.2's defaults changed (ioext_pin.px4.parameters.DEFAULTS: hover-thrust
# estimator on, horizontal velocity P 1.8, roll-rate P 0.15, hover thrust 0.5)
CHANGED = {"MPC_USE_HTE": 0.0, "MPC_XY_VEL_P_ACC": 2.0, "MC_ROLLRATE_P": 0.17,
           "MPC_THR_HOVER": 0.46}
VERDICTS = ("proven", "violated", "undecided")


def test_done_when_chain_from_the_installed_wheel(wheel_venv: Path, tmp_path: Path) -> None:
    """From a temporary folder, only the installed ``ioext``: ``simulate scenario1 --set
    controller=quad`` over PX4 with four defaults changed, ``--ulog``; ``log that.ulg`` shows
    the four; ``check --internal that.ulg`` gives rho = (4, 4, 4, 3, 3, 3) and a verdict, the
    exit code the verdict's; ``simulate`` with ``controller = "quad-io-px4"`` and ``[internal]
    parameters = "that.ulg"`` completes and its run file (strict NPZ and JSON) records the four;
    ``export --target px4 --ulog that.ulg`` exports and ``make -C DIR test`` passes. The
    configured compile cache serves (30 s here, the proof cached; ~85 s from an empty one)."""
    assert not tmp_path.resolve().is_relative_to(REPO)
    assert all(DEFAULTS[k] != v for k, v in CHANGED.items())
    ioext = str(wheel_venv / "bin" / "ioext")

    def ioext_run(*args: str) -> subprocess.CompletedProcess:
        return run_clean([ioext, *args], cwd=tmp_path)

    table = ", ".join(f"{k}={v:g}" for k, v in CHANGED.items())
    flight = ioext_run("simulate", "scenario1", "--set", "controller=quad", "--set",
                       f'internal={{kind="px4", parameters={{{table}}}}}',
                       "--set", "duration=3", "--ulog", "--out", "flight")
    assert flight.returncode == 0, flight.stderr
    ulog = "flight/scenario1_quad.ulg"                 # relative to the temporary folder
    assert (tmp_path / ulog).stat().st_size > 0

    shown = ioext_run("log", ulog, "--out", "log")
    assert shown.returncode == 0, shown.stderr
    px4_line = next(line for line in shown.stdout.splitlines() if line.startswith("px4 "))
    assert "4 differ from the defaults" in px4_line
    assert all(name in px4_line for name in CHANGED)
    logged = ioext_run("log", ulog, "--json", "--out", "log-json")
    assert logged.returncode == 0, logged.stderr
    controller = strict_json(logged.stdout)["px4_controller"]
    assert controller["kind"] == "px4" and controller["missing_from_log"] == []
    assert controller["changed"] == pytest.approx(CHANGED)

    checked = ioext_run("check", "--internal", ulog, "--json")
    report = strict_json(checked.stdout)
    verdict = report["verdict"]
    assert verdict in VERDICTS, checked.stderr
    assert report["relative_degree"]["theorem"] == [4, 4, 4, 3, 3, 3]
    assert report["px4"]["parameters_changed"] == pytest.approx(CHANGED)
    shown_ok = verdict == "proven" and report["feasibility"]["status"] == "feasible"
    assert checked.returncode == (0 if shown_ok else 1), checked.stderr
    text = ioext_run("check", "--internal", ulog)       # the proof is cached by the first
    assert text.returncode == checked.returncode, text.stderr
    assert f"verdict: {verdict}" in text.stdout
    assert "rho = (4, 4, 4, 3, 3, 3)" in text.stdout

    flown = ioext_run("simulate", "scenario1", "--set", "controller=quad-io-px4", "--set",
                      f'internal={{kind="px4", parameters="{ulog}"}}', "--set", "duration=6",
                      "--json", "--out", "outer")
    assert flown.returncode == 0, flown.stderr
    runs = strict_json(flown.stdout)["runs"]
    assert [(r["controller"], r["status"]) for r in runs] == [("quad-io-px4", "completed")]
    with np.load(tmp_path / "outer" / "scenario1_quad-io-px4.npz", allow_pickle=False) as npz:
        assert str(npz["status"]) == "completed"
        config = strict_json(str(npz["config"]))
    internal = config["controller_info"]["internal"]
    assert internal["kind"] == "px4"
    assert Path(internal["source"]).resolve() == (tmp_path / ulog).resolve()
    assert {k: internal["changed"][k] for k in CHANGED} == pytest.approx(CHANGED)
    summary = strict_json((tmp_path / "outer" / "summary.json").read_text())
    assert [r["status"] for r in summary["runs"]] == ["completed"]

    exported = ioext_run("export", "--target", "px4", "--ulog", ulog, "--out", "export")
    assert exported.returncode == 0, exported.stderr
    assert (tmp_path / "export" / "README_PX4.md").is_file()
    done = run_clean(["make", "-C", "export", "test"], cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
