"""The paper's readings of the studies: Scenario 2's internal gains and failure, Scenario 1's
fixed mismatch and integral outputs, the force task without force measurement, study archives."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.errors import ConfigError
from ioext_pin.sim import simulate
from ioext_pin.sim.scenario import load_scenario
from ioext_pin.sim.simulation import build_controller
from ioext_pin.studies.archive import decimated, select_runs, write_index
from ioext_pin.studies.paper import force_task_scenario, monte_carlo_specs
from ioext_pin.studies.statistics import contact_row, contact_table, divergence_cause

# the wall 4.6 m ahead: first contact after about 2.5 s
NEAR_WALL = ["initial.position=[0, 20, 10]"]


def test_outer_reading_gives_the_internal_controller_the_outer_polynomials() -> None:
    scenario = load_scenario("scenario2")
    assert scenario.internal.reading == "outer"
    quad = build_controller("quad", scenario)
    assert quad.internal_gain_rows() == ((30.0, 20.0, 7.5),) * 3 + ((32.0, 15.0),)
    assert quad.law().info["internal_gains"] == [[30.0, 20.0, 7.5]] * 3 + [[32.0, 15.0]]
    soft = build_controller("quad", scenario.replace(
        internal=dataclasses.replace(scenario.internal, reading="default")))
    # the default: every pole at -2 (an independent computation of (s + 2)^r)
    assert soft.internal_gain_rows()[0] == tuple(np.poly([-2.0] * 3)[1:][::-1])
    with pytest.raises(ConfigError, match="internal.gains must be one of"):
        load_scenario("scenario2", ["internal.gains=stiff"])


@pytest.mark.slow
def test_quad_io_trajectory_does_not_depend_on_the_internal_gains() -> None:
    """Theorem 1's reference assignment cancels the internal controller: with the actuation
    noise on (the perturbations of the internal slots off: they pass through its gains),
    through the contact, Quad-IO's trajectory is the same for both readings; the Quad's is not."""
    base = NEAR_WALL + ["duration=4", "ref_perturbation=false"]
    runs = {g: {c: simulate(load_scenario("scenario2", base + [f"internal.gains={g}"]),
                            controller=c) for c in ("quad", "quad-io")}
            for g in ("outer", "default")}
    assert runs["outer"]["quad-io"].in_contact.any()
    assert np.abs(runs["outer"]["quad-io"].x - runs["default"]["quad-io"].x).max() < 1e-9
    assert np.abs(runs["outer"]["quad"].x[:, :3] - runs["default"]["quad"].x[:, :3]).max() > 1e-2


def test_quad_fails_through_the_contact_by_losing_roll() -> None:
    """Noise-free, the plain Quad touches the wall and loses roll/pitch (the scenario's 45 deg
    limit); Quad-IO under identical conditions completes and stays level."""
    scenario = load_scenario("scenario2", NEAR_WALL + ["duration=8", "noise=false",
                                                       "ref_perturbation=false"])
    quad, quad_io = (simulate(scenario, controller=c) for c in ("quad", "quad-io"))
    row = contact_row(quad)
    assert row["t_first_contact"] is not None and not quad.completed
    # the limit that stopped the run is named (not "diverged"), the reading beside it
    assert row["cause"] == "stopped by limits.max_attitude_deg (loss of roll/pitch)"
    assert row["t_failed"] > row["t_first_contact"]
    assert quad.status.startswith("stopped by limits.max_attitude_deg") and "> 45" in quad.status
    good = contact_row(quad_io)
    # Quad-IO flies the whole run level, pushing on the wall within its +-16 N aux_y (the
    # paper's result; with +-8 N the push is infeasible: test_sim_cli)
    assert quad_io.completed and quad_io.t_end == pytest.approx(8.0)
    assert good["max_abs_roll_deg"] < 10.0
    table = contact_table([row, row])
    assert table["causes"] == {row["cause"]: 2} and table["completed"] == 0
    assert table["t_failed"]["min"] == table["t_failed"]["max"] == row["t_failed"]
    # the seed table's text names the limit, never "diverged"
    from ioext_pin.studies.figures import seed_table_lines

    text = "\n".join(seed_table_lines({"seeds": 2, "first_seed": 0, "table": {
        "plain": {"quad": {"noise": table, "noise_free": row}}}}))
    assert "failures: stopped by limits.max_attitude_deg (loss of roll/pitch) x2" in text
    assert "failed runs ended" in text and "diverged" not in text
    # a yaw failure is named as the loss of the contact direction, under the limit that fired
    yawed = dataclasses.replace(
        quad, status="stopped by limits.max_attitude_error_deg at t = 1.000 s: attitude error "
                     "50.0 deg > 45",
        yd=quad.yd - np.where(np.array(quad.output_names) == "psi", 1.2, 0.0))
    assert divergence_cause(yawed) == ("stopped by limits.max_attitude_error_deg (loss of "
                                       "contact direction (yaw))")
    # a physical divergence keeps its cause; a speed limit reads as a runaway
    gone = dataclasses.replace(quad, status="diverged at t = 1.000 s: non-finite state")
    assert divergence_cause(gone) == "diverged: non-finite state"
    fast = dataclasses.replace(quad, status="stopped by limits.max_speed at t = 1.000 s: speed "
                                            "60.0 m/s > 50")
    assert divergence_cause(fast) == "stopped by limits.max_speed (runaway)"


def test_fixed_mismatch_study_and_uniform_option() -> None:
    scenario = load_scenario("scenario1")
    fixed = monte_carlo_specs(scenario, 5, 3, controllers=("quad-io",), mass_bound=0.1,
                              inertia_bound=0.3, draw="fixed")
    assert {s.scenario.mass_mismatch for s in fixed} == {0.1}
    assert {s.scenario.inertia_mismatch for s in fixed} == {0.3}
    assert [s.seed for s in fixed] == [3, 4, 5, 6, 7]
    uniform = monte_carlo_specs(scenario, 50, 3, controllers=("quad-io",), mass_bound=0.1,
                                inertia_bound=0.3, draw="uniform")
    dm = np.array([s.scenario.mass_mismatch for s in uniform])
    assert np.all(np.abs(dm) <= 0.1) and dm.min() < -0.05 and dm.max() > 0.05
    with pytest.raises(ConfigError, match="mismatch draw"):
        monte_carlo_specs(scenario, 2, 0, draw="normal")


def test_integral_outputs_is_a_key() -> None:
    scenario = load_scenario("scenario1", ["integral=true"])
    assert scenario.integral_outputs == "vz"            # the paper's mass study needs vz only
    law = build_controller("quad-io", scenario).law()
    assert law.info["integral_outputs"] == ["vz"] and law.n_integral == 1
    every = build_controller("quad-io", scenario.replace(integral_outputs="all")).law()
    assert len(every.info["integral_outputs"]) == 6
    assert build_controller("quad-io", scenario.replace(integral=False)).law().n_integral == 0
    with pytest.raises(ConfigError, match="no output vw"):
        build_controller("quad-io", scenario.replace(integral_outputs="vz, vw"))


def test_force_task_without_force_measurement_ignores_the_contact_force() -> None:
    task = force_task_scenario(load_scenario("scenario2"))
    blind = task.replace(force_task=dataclasses.replace(task.force_task, force_sensor=False))
    rng = np.random.default_rng(0)
    for setup, same in ((task, False), (blind, True)):
        law = build_controller("quad-io", setup).law()
        x = np.zeros(law.function.size1_in(0))
        x[2], x[12] = 10.0, 22.0                      # altitude, f3 near the weight
        args = [x, 1.0, rng.normal(size=law.n_integral), np.zeros(law.n_slots)]
        a = law.function(*args, np.zeros(3))
        b = law.function(*args, np.array([0.0, -5.0, 0.0]))
        diff = max(float(ca.mmax(ca.fabs(p - q))) for p, q in zip(a, b))
        assert (diff == 0.0) == same, diff
    assert build_controller("quad-io", blind).law().info["force_sensor"] is False


def test_decimated_archive_index_and_selection(tmp_path: Path) -> None:
    run = simulate(load_scenario("scenario1", ["duration=1.01", "noise=false"]))
    small = decimated(run, 25.0)
    assert small.t[1] - small.t[0] == pytest.approx(0.04) and small.t[-1] == run.t[-1]
    np.testing.assert_array_equal(small.x[1], run.x[40])
    assert small.config["archive_rate_hz"] == 25.0
    (tmp_path / "runs").mkdir()
    small.save(tmp_path / "runs" / "run_000.npz")
    small.save(tmp_path / "runs" / "run_001.npz")
    index = write_index(tmp_path, [{"file": "runs/run_000.npz", "status": "completed",
                                    "score": 1.0},
                                   {"file": "runs/run_001.npz", "status": "completed",
                                    "score": 2.0}])
    assert json.loads(index.read_text())["worst"] == 1
    assert select_runs(tmp_path, worst=True) == [tmp_path / "runs" / "run_001.npz"]
    assert select_runs(index, run=0) == [tmp_path / "runs" / "run_000.npz"]
    np.savez(tmp_path / "study_data.npz", mean=np.zeros(3))
    with pytest.raises(ConfigError, match="is a study .2 runs.: pass --run N"):
        select_runs(tmp_path / "study_data.npz")
    with pytest.raises(ConfigError, match="no run 5"):
        select_runs(tmp_path, run=5)
    lone = tmp_path / "lone"
    lone.mkdir()
    np.savez(lone / "data.npz", mean=np.zeros(3))
    with pytest.raises(ConfigError, match="not a run file .no t and state_names arrays. and no"):
        select_runs(lone / "data.npz")


def test_cli_saves_runs_without_out_and_plays_a_monte_carlo_folder(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("IOEXT_RUNS_DIR", str(tmp_path / "base"))
    assert main(["simulate", "scenario1", "--set", "duration=0.5"]) == 0
    out = capsys.readouterr().out
    folder = next((tmp_path / "base").iterdir())
    assert folder.name.startswith("simulate-scenario1-")
    assert f"to {folder}" in out and (folder / "scenario1_quad-io.npz").is_file()
    assert main(["simulate", "scenario1", "--set", "duration=0.5", "--mc", "2", "--workers",
                 "1", "--out", str(tmp_path / "mc")]) == 0
    assert "ioext play" in capsys.readouterr().out
    index = json.loads((tmp_path / "mc" / "index.json").read_text())
    assert [r["file"] for r in index["runs"]] == ["runs/run_000.npz", "runs/run_001.npz"]
    html = tmp_path / "worst.html"
    assert main(["play", str(tmp_path / "mc"), "--worst", "--html", str(html)]) == 0
    assert html.stat().st_size > 10000
    assert main(["play", str(tmp_path / "mc"), "--html", str(html)]) == 2
    assert "pass --run N" in capsys.readouterr().err


def test_metrics_window_longer_than_the_run_is_not_reported() -> None:
    short = simulate(load_scenario("scenario1", ["duration=2", "noise=false"]))
    assert all(e["mean_last_10s"] is None for e in short.error_stats().values())
    assert all(e["mean"] is not None for e in short.error_stats().values())
