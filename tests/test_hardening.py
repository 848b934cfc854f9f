"""Issue 13's probes, each kept fixed: strict files, URDF structure, output folders, strict JSON,
limits refused up front, Ctrl-C during a Monte-Carlo study."""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _processes import busy_children

from ioext_pin.cli import main
from ioext_pin.outputs import OUTPUT_MARKER, strict_json_loads
from ioext_pin.platforms.model import PLATFORM_SCHEMA, URDF_DIR

QUAD_TOML = (URDF_DIR / "quad_io.toml").read_text()
QUAD_URDF = (URDF_DIR / "quad_io.urdf").read_text()


def _demo_args(**values: object) -> argparse.Namespace:
    """The demo's arguments as the CLI gives them: with ``ioext_pin.cli.main`` (which runs its
    stages; looked up now, so that a test's monkeypatch of it applies)."""
    from ioext_pin import cli

    return argparse.Namespace(_main=lambda argv: cli.main(argv), **values)


def _platform(tmp_path: Path, toml: str = QUAD_TOML, urdf: str = QUAD_URDF) -> Path:
    (tmp_path / "quad_io.urdf").write_text(urdf)
    path = tmp_path / "quad_io.toml"
    path.write_text(toml)
    return path


def _one_line(capsys, argv: list[str], code: int = 2) -> str:
    assert main(argv) == code
    err = capsys.readouterr().err
    assert err.startswith("ioext: error:") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


FIRST_ROTOR = 'frame = "rotor_front_left"'
DRAG = "drag_torque_per_thrust = 0.016"
#: case -> (text of quad_io.toml, its replacement (first occurrence), expected in the message)
PLATFORM_PROBES = {
    "drag_torque_per_thrus": (DRAG, "drag_torque_per_thrus = 0.016",
                              "unknown key 'drag_torque_per_thrus' (did you mean "
                              "'drag_torque_per_thrust'?)"),
    "gravityy": ("gravity =", "gravityy =", "did you mean 'gravity'?"),
    "thrust_maxx": ("thrust_max = 12.0", "thrust_maxx = 12.0", "did you mean 'thrust_max'?"),
    "auxilliary_rotors": ("[[auxiliary_rotors]]", "[[auxilliary_rotors]]",
                          "did you mean 'auxiliary_rotors'?"),
    "tip_fram": ("[mount_study]", '[tool]\ntip_fram = "aux_x"\n[mount_study]',
                 "[tool] unknown key 'tip_fram' (did you mean 'tip_frame'?)"),
    "axes": (FIRST_ROTOR, FIRST_ROTOR + "\naxes = [0, 0, 1]", "did you mean 'axis'?"),
    "axis string": (FIRST_ROTOR, FIRST_ROTOR + '\naxis = "z"',
                    "'axis' must be a list of three numbers, got 'z'"),
    "drag nan": (DRAG, "drag_torque_per_thrust = nan", "'drag_torque_per_thrust' must be finite"),
    "gravity inf": ("gravity = 9.81", "gravity = inf", "'gravity' must be finite"),
    "thrust_max inf": ("thrust_max = 12.0", "thrust_max = inf", "'thrust_max' must be finite"),
    "gravity string": ("gravity = 9.81", 'gravity = "9.81"',
                       "'gravity' must be a number, got '9.81'"),
    "tool string": ("gravity = 9.81", 'gravity = 9.81\ntool = "tip"',
                    "[tool] must be a table, got 'tip'"),
    "negative drag": (DRAG, "drag_torque_per_thrust = -0.016", "must be >= 0"),
}


@pytest.mark.parametrize("case", sorted(PLATFORM_PROBES))
def test_platform_file_probes(case, tmp_path, capsys):
    old, new, needle = PLATFORM_PROBES[case]
    path = _platform(tmp_path, QUAD_TOML.replace(old, new, 1))
    err = _one_line(capsys, ["platform", str(path)])
    assert needle in err and str(path) in err


def test_every_bundled_platform_passes_its_schema(capsys):
    for name in ("quad_io", "quad_io_tool", "quad_io_tool_tip", "hexa_io", "quad_io_single"):
        assert main(["platform", str(URDF_DIR / f"{name}.toml"), "--json"]) == 0
        strict_json_loads(capsys.readouterr().out)


def test_keys_list_every_settable_key(capsys):
    assert main(["platform", "--keys"]) == 0
    out = capsys.readouterr().out
    for key, kind, unit, default, _ in PLATFORM_SCHEMA.rows():
        assert key in out
    assert "legacy_rotors[].drag_torque_per_thrust" in out and "m/s^2" in out
    assert main(["simulate", "--keys", "--json"]) == 0
    rows = strict_json_loads(capsys.readouterr().out)
    by_key = {r["key"]: r for r in rows}
    assert by_key["duration"]["unit"] == "s" and by_key["duration"]["default"] == "40.0"
    assert by_key["limits.max_speed"]["type"] == "number"
    assert {"wall.stiffness", "reference.amplitude", "noise_model.q"} <= set(by_key)


URDF_PROBES = {
    "two parents": (QUAD_URDF.replace("</robot>", (
        '<link name="extra"/><joint name="j2" type="fixed"><parent link="extra"/>'
        '<child link="rotor_front_left"/></joint><joint name="j3" type="fixed">'
        '<parent link="base_link"/><child link="extra"/></joint></robot>')),
        "link 'rotor_front_left' has two parent joints"),
    "nan child mass": (QUAD_URDF.replace('<link name="rotor_front_left">', (
        '<link name="rotor_front_left"><inertial><mass value="nan"/><inertia ixx="1e-4" '
        'ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>')),
        "link 'rotor_front_left' has mass nan"),
    "inf base mass": (QUAD_URDF.replace('<mass value="2.25"/>', '<mass value="inf"/>'),
                      "link 'base_link' has mass inf"),
    "nan base mass": (QUAD_URDF.replace('<mass value="2.25"/>', '<mass value="nan"/>'),
                      "link 'base_link' has mass nan"),
}


@pytest.mark.parametrize("case", sorted(URDF_PROBES))
def test_urdf_structure_probes(case, tmp_path, capsys):
    urdf, needle = URDF_PROBES[case]
    _platform(tmp_path, urdf=urdf)
    err = _one_line(capsys, ["platform", str(tmp_path / "quad_io.toml")])
    assert needle in err and "quad_io.urdf" in err


def test_play_draws_a_box_for_a_missing_mesh(tmp_path, capsys):
    urdf = QUAD_URDF.replace(
        "package://example-robot-data/robots/hector_description/meshes/quadrotor/"
        "quadrotor_base.dae", "meshes/absent.dae")
    platform = _platform(tmp_path, urdf=urdf)
    assert main(["platform", str(platform)]) == 0         # meshes never stop loading
    assert main(["simulate", "scenario1", "--set", f"platform={platform}", "--set",
                 "duration=0.2", "--set", "backend=pinocchio", "--out",
                 str(tmp_path / "run")]) == 0
    capsys.readouterr()
    page = tmp_path / "play.html"
    assert main(["play", str(tmp_path / "run" / "scenario1_quad-io.npz"), "--html",
                 str(page)]) == 0
    err = capsys.readouterr().err
    assert err.count("ioext: warning:") == 1 and "absent.dae" in err and "box" in err
    assert page.stat().st_size > 10_000


def test_scenario_files_and_settings(tmp_path, capsys):
    err = _one_line(capsys, ["simulate", "scenario1", "--set", "limits.max_sped=1"])
    assert "did you mean 'max_speed'?" in err
    err = _one_line(capsys, ["simulate", "scenario1", "--set", "limits.max_speed=-1"])
    assert "limits.max_speed must be > 0" in err
    binary = tmp_path / "s.toml"
    binary.write_bytes(bytes(range(256)))
    assert "binary data" in _one_line(capsys, ["simulate", str(binary)])
    assert "not a scenario file" in _one_line(capsys, ["simulate", "/dev/zero"])
    err = _one_line(capsys, ["check", "--envelope", "/dev/zero"])
    assert "envelope file" in err


def test_json_is_strict_when_a_run_stops_at_once(capsys):
    # the speed limit trips at t = 0 (initial speed 1 m/s): statistics are missing, not NaN
    assert main(["simulate", "scenario1", "--set", "limits.max_speed=0.5", "--set",
                 "duration=1", "--json"]) == 1
    out = capsys.readouterr().out
    assert "NaN" not in out and "Infinity" not in out
    data = strict_json_loads(out)
    assert data["runs"][0]["status"].startswith("stopped by limits.max_speed at t = 0.000 s")


def test_output_folder_policy(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    start = time.perf_counter()
    for out, needle in ((blocker, "exists and is not a folder"),
                        (blocker / "sub", "is a file, not a folder")):
        err = _one_line(capsys, ["simulate", "scenario1", "--set", "duration=1000", "--out",
                                 str(out)])
        assert needle in err
    assert time.perf_counter() - start < 10.0          # refused before the 1000 s run
    run = ["simulate", "scenario1", "--set", "duration=0.2", "--set", "backend=pinocchio"]
    out = tmp_path / "R"
    assert main([*run, "--out", str(out)]) == 0
    assert "--force" in _one_line(capsys, [*run, "--mc", "2", "--out", str(out)])
    assert main([*run, "--seed", "2", "--force", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [OUTPUT_MARKER, "summary.json", "scenario1_quad-io.npz", "scenario1_quad-io.png"])
    assert strict_json_loads((out / "summary.json").read_text())["seed"] == 2
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "mine.txt").write_text("keep")
    assert "not written by ioext" in _one_line(capsys, [*run, "--force", "--out", str(foreign)])
    assert (foreign / "mine.txt").read_text() == "keep"


def test_names_from_files_stay_inside_out(tmp_path, capsys):
    scenario = tmp_path / "deep" / "er" / "s.toml"
    scenario.parent.mkdir(parents=True)
    scenario.write_text('name = "../../escaped"\nduration = 0.2\nbackend = "pinocchio"\n')
    out = tmp_path / "deep" / "er" / "out"
    assert main(["simulate", str(scenario), "--out", str(out)]) == 0
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert all(out in (tmp_path / p).parents or tmp_path / p == scenario for p in written)
    assert (out / "escaped_quad-io.npz").is_file()


def test_verify_creates_no_folder_on_failure(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("IOEXT_RUNS_DIR", str(tmp_path / "runs"))
    _one_line(capsys, ["verify", str(tmp_path / "absent.toml")])
    broken = _platform(tmp_path, QUAD_TOML.replace("gravity =", "gravityy ="))
    _one_line(capsys, ["verify", str(broken)])
    _one_line(capsys, ["verify", str(broken), "--out", str(tmp_path / "v")])
    assert not (tmp_path / "runs").exists() and not (tmp_path / "v").exists()


LIMIT_PROBES = {
    "map res": (["map", "--x", "phi", "--y", "theta", "--res", "100000"], "needs about"),
    "map mount res": (["map", "--mount", "--res", "100000"], "needs about"),
    "check samples": (["check", "--samples", "1000000000000"], "check --samples"),
    "mc huge": (["simulate", "scenario1", "--mc", "1000000000000"], "needs about"),
    "mc long": (["simulate", "scenario1", "--mc", "100000000"], "simulate --mc 100000000"),
    "range overflow": (["map", "--x", "phi", "--y", "theta", "--range-x", "1e308:1.7e308"],
                       "--range-x"),
}


@pytest.mark.parametrize("case", sorted(LIMIT_PROBES))
def test_limits_refused_up_front(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv, needle = LIMIT_PROBES[case]
    start = time.perf_counter()
    assert needle in _one_line(capsys, argv)
    assert time.perf_counter() - start < 10.0
    assert list(tmp_path.iterdir()) == []


def test_map_where_every_point_is_undefined(tmp_path, capsys):
    code = main(["map", "--x", "phi", "--y", "theta", "--fix", "f3=0", "--res", "20",
                 "--no-worst-case", "--out", str(tmp_path / "m")])
    out = capsys.readouterr().out
    assert code in (0, 1) and "undefined at every point" in out


def test_workers_capped_at_runs_and_cores(monkeypatch):
    from ioext_pin.limits import usable_cores
    from ioext_pin.studies import montecarlo

    seen = []

    class Pool(montecarlo.ProcessPoolExecutor):
        def __init__(self, workers, **kwargs):
            seen.append(workers)
            super().__init__(workers, **kwargs)

    monkeypatch.setattr(montecarlo, "ProcessPoolExecutor", Pool)
    if usable_cores() < 2:
        pytest.skip("one usable core: every map runs in-process")
    assert montecarlo.LocalExecutor(40).map(abs, [-1, -2]) == [1, 2]
    assert seen == [2]


def test_demo_twice_into_one_folder(tmp_path, monkeypatch, capsys):
    from ioext_pin.commands import demo

    monkeypatch.setattr("ioext_pin.cli.main", lambda argv: 0)
    out = tmp_path / "demo"
    for _ in range(2):       # exit 1: the fake studies write no study JSON (stage "error")
        assert demo.run(_demo_args(out=str(out), quick=True, platform=None)) == 1
        (out / "maps").mkdir(exist_ok=True)
        (out / "maps" / "old.png").write_bytes(b"x")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x").write_text("x")
    with pytest.raises(Exception, match="not written by ioext"):
        demo.run(_demo_args(out=str(tmp_path / "other"), quick=True, platform=None))


def test_sigint_stops_a_monte_carlo_study_and_keeps_its_index(tmp_path):
    out = tmp_path / "D"
    # Ctrl-C's default action for the child even when this suite runs with SIGINT ignored (a
    # background job of a non-interactive shell inherits SIG_IGN, and Python then keeps it)
    proc = subprocess.Popen(
        [sys.executable, "-m", "ioext_pin", "simulate", "scenario1", "--mc", "20", "--set",
         "duration=2000", "--workers", "2", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "IOEXT_PROGRESS": "1"},      # the bar on a pipe: the runs started
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    started = ""                  # the progress bar: the runs are submitted to the two workers
    while "runs:" not in started and proc.poll() is None:
        started += proc.stderr.read(1)
    busy_children(proc.pid, 2)    # the two workers are busy flying (each used 0.3 s of CPU)
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    err = started + err
    stopped = time.perf_counter() - sent
    assert proc.returncode == 130, err
    assert stopped < 5.0, stopped
    assert "Traceback" not in err and "interrupted after" in err
    index = strict_json_loads((out / "summary.json").read_text())
    assert index["partial"] is True and index["runs_requested"] == 20
    assert len(index["runs"]) == index["runs_finished"] < 20
    shutil.rmtree(out)
