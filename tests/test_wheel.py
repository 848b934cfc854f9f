"""The wheel works on its own: built from the source tree, installed into a fresh venv (not
editable), run from a temporary folder with no source tree on the path (``tests/_wheel.py``: how
the venv finds the dependencies; conftest's ``wheel_venv``: built once per session)."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
from _wheel import REPO
from _wheel import run_clean as _run
from _wheel import strict_json as _strict_json

pytestmark = pytest.mark.slow


def test_the_wheel_holds_every_file_of_the_package(wheel):
    """Every module and data file of ``ioext_pin/`` (templates, C sources, scenarios, PX4's
    files) and of the top-level ``urdf/`` (as ``ioext_pin/urdf/``) is in the wheel."""
    names = set(zipfile.ZipFile(wheel).namelist())
    wanted = {f"ioext_pin/{p.relative_to(REPO / 'ioext_pin').as_posix()}"
              for p in (REPO / "ioext_pin").rglob("*")
              if p.is_file() and "__pycache__" not in p.parts}
    wanted |= {f"ioext_pin/urdf/{p.relative_to(REPO / 'urdf').as_posix()}"
               for p in (REPO / "urdf").rglob("*")
               if p.is_file() and "__pycache__" not in p.parts}
    assert any(n.startswith("ioext_pin/export/templates/") for n in wanted)
    assert sorted(wanted - names) == []


def test_the_wheel_alone_checks_and_simulates_from_a_temporary_folder(wheel_venv, tmp_path):
    """The package is the wheel, not the source tree, and ships ``py.typed``; `ioext check
    --json` and a 2 s `ioext simulate scenario1 --json` exit 0."""
    venv = wheel_venv
    probe = ("import json, sys, ioext_pin, ioext_pin.urdf, ioext_pin.data; "
             "print(json.dumps([ioext_pin.__file__, list(ioext_pin.urdf.__path__), sys.path]))")
    out = _run([str(venv / "bin" / "python"), "-c", probe], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    package, urdf, path = json.loads(out.stdout)
    assert package.startswith(str(venv)) and urdf[0].startswith(str(venv))
    assert (Path(package).parent / "py.typed").is_file()     # PEP 561: the wheel is typed
    assert not [p for p in path if p and Path(p).resolve().is_relative_to(REPO)
                and not Path(p).resolve().is_relative_to(REPO / ".venv")]
    ioext = str(venv / "bin" / "ioext")
    check = _run([ioext, "check", "--json", "--samples", "200"], cwd=tmp_path)
    assert check.returncode == 0, check.stderr
    data = json.loads(check.stdout)
    assert data["verdict"] == "proven"
    assert data["envelope"]["source"].startswith(str(venv))
    bundled = next(venv.glob("lib/python*/site-packages/ioext_pin/urdf"))
    single = _run([ioext, "check", "--json", "--samples", "100",
                   str(bundled / "quad_io_single.toml")], cwd=tmp_path)
    assert single.returncode == 0, single.stderr
    sim = _run([ioext, "simulate", "scenario1", "--set", "duration=2", "--json",
                "--out", str(tmp_path / "runs")], cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr
    json.loads(sim.stdout)
    # public descriptions as they are: the Iris of example-robot-data (bundled iris_io) and a
    # xacro package with arguments, from the installed wheel
    assert (bundled / "iris_io.toml").is_file()
    iris = _run([ioext, "check", "--json", "--samples", "100", "iris_io"], cwd=tmp_path)
    assert iris.returncode == 0, iris.stderr
    assert json.loads(iris.stdout)["verdict"] == "proven"
    from test_xacro import _package, _platform_text

    _package(tmp_path)
    (tmp_path / "hexa.toml").write_text(_platform_text("{ arm_length = 0.4 }"))
    hexa = _run([ioext, "platform", "--json", "hexa.toml"], cwd=tmp_path)
    assert hexa.returncode == 0, hexa.stderr
    assert len(json.loads(hexa.stdout)["locked_joints"]) == 6


def test_the_wheel_runs_example_robot_datas_aerial_manipulators(wheel_venv, tmp_path):
    """Issue 26: the two example-robot-data robots, bundled as platform files, from the
    installed wheel in a temporary folder: `ioext platform borinot_fa2_com` (the file and the
    URDF resolved, the arm's joints listed), `ioext check hextilt_fa5_com --no-prove --json`
    (strict JSON: a sampled look, so undecided at best, exit 1; feasible, the five servos' hover
    torques within their efforts) and a 2 s
    `ioext simulate` of Borinot (completed, its run files written)."""
    venv = wheel_venv
    ioext = str(venv / "bin" / "ioext")
    bundled = next(venv.glob("lib/python*/site-packages/ioext_pin/urdf"))
    platform = _run([ioext, "platform", "borinot_fa2_com"], cwd=tmp_path)
    assert platform.returncode == 0, platform.stderr
    head = platform.stdout.splitlines()[0]
    assert head.startswith("platform  Borinot-FA2 (CoM velocity)")
    assert str(bundled / "borinot_fa2_com.toml") in head
    assert "borinot_description/urdf/borinot_flying_arm_2.urdf" in platform.stdout
    assert [line.split()[:3] for line in platform.stdout.splitlines()
            if line.startswith("flying_arm_2__j_")] == [
        ["flying_arm_2__j_bl_link1", "j1", "torque"],
        ["flying_arm_2__j_link1_link2", "j2", "torque"]]
    check = _run([ioext, "check", "hextilt_fa5_com", "--no-prove", "--json"], cwd=tmp_path)
    assert check.returncode == 1, check.stderr
    data = _strict_json(check.stdout)
    assert (data["verdict"], data["method"]) == ("undecided", "samples")
    assert data["feasibility"] == {"status": "feasible", "problems": []}
    assert data["outputs"]["auxiliary"] == ["ee_px", "ee_py", "ee_pz", "q_j3", "q_j5"]
    joints = data["hover_trim"]["joints"]
    assert [(j["name"], j["actuator"], j["within_limits"]) for j in joints] == [
        (f"j{k}", "servo", True) for k in range(1, 6)]
    assert 0.1 < joints[1]["torque"] < joints[1]["effort"]      # the elbow holds the arm
    runs = tmp_path / "runs"
    sim = _run([ioext, "simulate", "scenario1", "--set", "platform=borinot_fa2_com", "--set",
                "duration=2", "--set", "noise=false", "--set", "ref_perturbation=false",
                "--json", "--out", str(runs)], cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr
    run = _strict_json(sim.stdout)["runs"][0]
    assert run["status"] == "completed" and run["t_end"] == pytest.approx(2.0)
    assert set(run["errors"]) == {"vx", "vy", "vz", "psi", "ee_px", "ee_pz"}
    for name in ("scenario1_quad-io.npz", "scenario1_quad-io.png", "summary.json"):
        assert (runs / name).stat().st_size > 0
