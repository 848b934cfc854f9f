"""``ioext simulate``: exit codes, JSON keys, files, Monte-Carlo through both executors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.platforms.quadrotor import OUTPUT_NAMES
from ioext_pin.sim.result import SimResult

SHORT = ["--set", "duration=2"]


@pytest.mark.slow
def test_json_shape_for_both_controllers(capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path, aux8: list[str]) -> None:
    code = main(["simulate", "scenario2", *SHORT, *aux8, "--set", "wall.offset=2.5", "--seed",
                 "4", "--json", "--out", str(tmp_path / "out")])
    # pushing on the wall at 3 m/s, Quad-IO asks aux_y for up to 12.4 N (here +-8 N) for a
    # fifth of the run: infeasible, exit 1, whatever saturation says
    assert code == 1
    data = json.loads(capsys.readouterr().out)
    assert [r["controller"] for r in data["runs"]] == ["quad", "quad-io"]
    quad_io = data["runs"][1]
    assert quad_io["status"].startswith("infeasible: rotor aux_y demanded")
    aux_y = next(a for a in quad_io["actuators"] if a["name"] == "aux_y")
    assert aux_y["fraction_outside"] > 0.02 and aux_y["excess"] == pytest.approx(
        aux_y["max_thrust"] - 8.0, rel=1e-12)
    for run in data["runs"]:
        assert run["status"].startswith(("completed", "infeasible"))
        assert run["t_end"] == pytest.approx(2.0)
        assert set(run["errors"]) == set(OUTPUT_NAMES)
        for stats in run["errors"].values():
            assert set(stats) == {"mean", "std", "mean_last_10s"}
        assert run["peak_contact_force"] > 0.0 and run["seed"] == 4
    saved = SimResult.load(tmp_path / "out" / "scenario2_quad-io.npz")
    assert saved.config["seed"] == 4 and saved.config["wall"]["offset"] == 2.5
    assert (tmp_path / "out" / "scenario2_quad.png").stat().st_size > 10_000
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["runs"] == data["runs"]
    assert summary["model_platform"]["file"].endswith("quad_io_aux8.toml")
    assert summary["plant_platform"]["file"].endswith("quad_io_tool_aux8.toml")


def test_one_screen_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "scenario1", *SHORT, "--set", "controller=quad"]) == 0
    out = capsys.readouterr().out
    assert "scenario1" in out and "quad " in out and "completed" in out
    assert len(out.splitlines()) < 25


@pytest.mark.parametrize("argv, message", [
    (["simulate", "scenario1", "--set", "nope=1"], "unknown key 'nope'"),
    (["simulate", "scenario1", "--set", "mass_mismatch=2"], "|dm| < 1"),
    (["simulate", "missing.toml"], "scenario file not found"),
    (["simulate", "scenario1", "--set", "duration"], "KEY=VALUE"),
])
def test_bad_input_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str],
                          message: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ioext: error:") and message in err and "\n" not in err


def test_monte_carlo_local_processes(capsys: pytest.CaptureFixture[str],
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("IOEXT_PROGRESS", "1")               # the bar, though stderr is no tty
    code = main(["simulate", "scenario1", "--set", "duration=1", "--set", "mass_mismatch=0.2",
                 "--set", "inertia_mismatch=0.2", "--mc", "4", "--workers", "2", "--seed", "7",
                 "--json"])
    assert code == 0
    captured = capsys.readouterr()
    runs = json.loads(captured.out)["runs"]
    assert [r["seed"] for r in runs] == [7, 8, 9, 10]
    dm = np.array([r["mass_mismatch"] for r in runs])
    assert np.all(np.abs(dm) <= 0.2) and len(set(dm)) == 4
    assert all(np.linalg.norm(r["delta_J"], 2) <= 0.2 + 1e-12 for r in runs)
    assert "scenario1 runs:" in captured.err        # the progress bar went to stderr


def test_study_scenario1_smoke(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("IOEXT_PROGRESS", "1")               # the bar, though stderr is no tty
    code = main(["simulate", "scenario1", "--study", "--mc", "1", "--seed", "3", "--workers", "1",
                 "--set", "duration=1", "--out", str(tmp_path), "--json"])
    assert code == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["seed"] == 3 and report["runs"] == 1
    assert set(report["table"]) == {"nominal", "mass/integral", "mass/no integral",
                                    "inertia/integral", "inertia/no integral"}
    for rows in report["table"].values():
        assert set(rows) == set(OUTPUT_NAMES)
        assert all(set(r) == {"mean", "std", "mean_last_10s"} for r in rows.values())
    for name in ("scenario1_mass.png", "scenario1_inertia.png", "scenario1_robustness.npz"):
        assert (tmp_path / name).stat().st_size > 1000
    meta = json.loads((tmp_path / "scenario1_robustness.json").read_text())
    assert [d["seed"] for d in meta["runs_detail"]["mass/integral"]] == [3]
    assert "Monte-Carlo" in captured.err                     # progress bar on stderr
    monkeypatch.delenv("IOEXT_PROGRESS")                     # by default: none off a terminal
    assert main(["simulate", "scenario1", "--study", "--mc", "1", "--workers", "1", "--set",
                 "duration=0.5", "--out", str(tmp_path / "b"), "--json"]) == 0
    assert "Monte-Carlo" not in capsys.readouterr().err


@pytest.mark.slow
def test_study_scenario2_smoke(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("IOEXT_PROGRESS", "1")               # the bar, though stderr is no tty
    code = main(["simulate", "scenario2", "--study", "--set", "duration=1", "--mc", "1",
                 "--workers", "1", "--out", str(tmp_path)])
    assert code == 0
    captured = capsys.readouterr()
    assert "force task quad-io" in captured.out and len(captured.out.splitlines()) < 40
    assert "scenario 2 seeds" in captured.err
    for name in ("scenario2_comparison.png", "force_task.png", "scenario2.csv", "scenario2.json",
                 "scenario2_quad.npz", "scenario2_quad-io.npz", "force_task_quad.npz",
                 "force_task_quad-io.npz"):
        assert (tmp_path / name).is_file()
    rows = (tmp_path / "scenario2.csv").read_text().splitlines()
    # wall, saturated, force task, force task without sensor: two controllers each
    assert rows[0].startswith("task,controller") and len(rows) == 9


def test_study_with_a_wall_and_a_curved_reference_is_bad_input(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # a [wall] selects the contact study, which flies a straight line (it crashed with exit 3)
    code = main(["simulate", "scenario2", "--study", "--set", "reference.kind=lissajous",
                 "--set", "duration=1", "--mc", "1", "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ioext: error: the contact study") and "'lissajous'" in err
    assert len(err.splitlines()) == 1


def test_monte_carlo_on_a_local_dask_cluster() -> None:
    distributed = pytest.importorskip("distributed")
    from ioext_pin.sim.scenario import load_scenario
    from ioext_pin.studies.montecarlo import DaskExecutor, LocalExecutor, run_study
    from ioext_pin.studies.paper import monte_carlo_specs

    specs = monte_carlo_specs(load_scenario("scenario1", ["duration=0.5", "mass_mismatch=0.1"]),
                              3, seed=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        on_dask = run_study(specs, DaskExecutor(client))
    local = run_study(specs, LocalExecutor(1))
    assert [d.seed for d in on_dask] == [2, 3, 4]
    for a, b in zip(on_dask, local):
        assert a.status == b.status == "completed"
        assert np.array_equal(a.abs_error, b.abs_error)


def test_unreachable_scheduler_is_a_config_error() -> None:
    """Nothing listens on port 9: the connection attempt ends at the bound given (0.2 s: the
    refusal is the same at any bound) with a one-line ConfigError naming the address."""
    pytest.importorskip("distributed")
    from ioext_pin.errors import ConfigError
    from ioext_pin.studies.montecarlo import DaskExecutor

    with pytest.raises(ConfigError, match="cannot reach Dask scheduler tcp://127.0.0.1:9"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=0.2)


def test_console_script_subprocess(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "ioext_pin", "simulate", "scenario1",
                           "--set", "duration=0.5", "--json"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["runs"][0]["controller"] == "quad-io"
    bad = subprocess.run([sys.executable, "-m", "ioext_pin", "simulate", "scenario1", "--set",
                          "dt=-1"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("ioext: error: dt must be")


def test_run_that_does_not_complete_exits_1_with_one_line(capsys: pytest.CaptureFixture[str],
                                                          tmp_path: Path) -> None:
    # a user bound below the initial speed (1 m/s): the run stops at once, is saved, exit 1
    code = main(["simulate", "scenario1", *SHORT, "--set", "limits.max_speed=0.5",
                 "--out", str(tmp_path)])
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "ioext: run quad-io (seed 0) stopped by limits.max_speed at t = ")
    saved = SimResult.load(tmp_path / "scenario1_quad-io.npz")
    assert saved.status.startswith("stopped by limits.max_speed") and np.all(np.isfinite(saved.x))


KICK = ["--set", "duration=1", "--set", "initial.velocity=[6, 0, 0]",
        "--set", "limits.max_velocity_error=20", "--set", "noise=false"]


@pytest.mark.parametrize("saturation", [False, True])
def test_actuator_limits_in_every_result(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                         saturation: bool, aux8: list[str]) -> None:
    """A 6 m/s initial velocity error makes aux_x demand more than 8 N: the JSON reports
    per rotor the peak and the fraction of samples outside the range (recomputed here from
    the saved demanded thrusts), one warning line per rotor that left its range goes to
    stderr, and ``saturation = true`` clips the applied thrust."""
    code = main(["simulate", "scenario1", *KICK, *aux8, "--set",
                 f"saturation={str(saturation).lower()}", "--json", "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    run = json.loads(captured.out)["runs"][0]
    assert code in (0, 1)
    rows = {a["name"]: a for a in run["actuators"]}
    assert set(rows) == {"rotor_front_left", "rotor_rear_left", "rotor_rear_right",
                         "rotor_front_right", "aux_x", "aux_y"}
    saved = SimResult.load(tmp_path / "out" / "scenario1_quad-io.npz")
    for i, name in enumerate(saved.rotor_names):
        f, (lo, hi) = saved.rotor_thrust[:, i], saved.rotor_limits[i]
        assert rows[name]["range"] == [lo, hi]
        assert rows[name]["fraction_outside"] == pytest.approx(np.mean((f < lo) | (f > hi)))
        assert rows[name]["peak_thrust"] == f[np.argmax(np.abs(f))]
    assert rows["aux_x"]["fraction_outside"] > 0.0 and abs(rows["aux_x"]["peak_thrust"]) > 8.0
    warnings = [line for line in captured.err.splitlines() if "warning" in line]
    outside = [n for n, a in rows.items() if a["fraction_outside"] > 0.0]
    assert len(warnings) == len(outside) and all(any(n in w for w in warnings) for n in outside)
    applied = np.abs(saved.aux_thrust[:, 0]).max()
    assert (applied <= 8.0 + 1e-12) if saturation else (applied > 8.0)


def test_plant_option_flies_another_plant(capsys: pytest.CaptureFixture[str],
                                          tmp_path: Path) -> None:
    """``--plant FILE``: the controllers keep the scenario's model, the plant is the file;
    both are recorded; a missing file is a one-line error."""
    from ioext_pin.platforms.model import bundled_platform

    plant = bundled_platform("quad_io_tool")
    assert main(["simulate", "scenario1", *SHORT, "--plant", str(plant), "--json"]) == 0
    config = json.loads(capsys.readouterr().out)["config"]
    assert config["plant"] == str(plant) and config["platform"].endswith("quad_io.toml")
    assert main(["simulate", "scenario1", "--plant", str(tmp_path / "none.toml")]) == 2
    assert "plant file not found" in capsys.readouterr().err


def test_the_baseline_that_loses_the_wall_is_reported_not_counted(capsys, tmp_path) -> None:
    """Scenario 2's plain Quad is the paper's comparison (``baseline = "quad"``): its stop by the
    attitude limit is printed with the note, the command exits 0 while Quad-IO completes;
    ``--strict`` counts it (exit 1); a baseline that is not a controller is one line, exit 2."""
    argv = ["simulate", "scenario2", "--set", "duration=12", "--set", "noise=false",
            "--set", "ref_perturbation=false"]
    assert main([*argv, "--json", "--out", str(tmp_path / "a")]) == 0
    captured = capsys.readouterr()
    runs = {r["controller"]: r["status"] for r in json.loads(captured.out)["runs"]}
    assert runs["quad-io"] == "completed"
    assert runs["quad"].startswith("stopped by limits.max_attitude_deg")
    assert "the scenario's baseline: expected" in captured.err
    assert main([*argv, "--strict", "--out", str(tmp_path / "b")]) == 1
    assert "baseline: expected" not in capsys.readouterr().err
    assert main([*argv, "--set", "baseline=quad-io", "--out", str(tmp_path / "c")]) == 1
    capsys.readouterr()
    assert main([*argv, "--set", "baseline=plain", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "baseline must be" in err
