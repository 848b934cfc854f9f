"""Studies and the analysis scripts (short versions), result helpers."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from ioext_pin.engine.angles import wrap_angle
from ioext_pin.sim.scenario import load_scenario
from ioext_pin.studies.montecarlo import LocalExecutor, RunDigest
from ioext_pin.studies.paper import force_task_scenario, monte_carlo_specs
from ioext_pin.studies.statistics import aggregate

ROOT = Path(__file__).resolve().parent.parent


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "analysis" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_wrap_angle_matches_atan2() -> None:
    a = np.random.default_rng(0).uniform(-30, 30, 10_000)
    assert np.allclose(wrap_angle(a), np.arctan2(np.sin(a), np.cos(a)), atol=1e-12)


def test_specs_seeds_and_bounds() -> None:
    s = load_scenario("scenario2", ["mass_mismatch=0.1", "inertia_mismatch=0.3"])
    specs = monte_carlo_specs(s, 5, seed=3)
    assert [(sp.controller, sp.seed) for sp in specs[:4]] == [("quad", 3), ("quad-io", 3),
                                                              ("quad", 4), ("quad-io", 4)]
    assert all(abs(sp.scenario.mass_mismatch) <= 0.1 for sp in specs)
    assert all(0 <= sp.scenario.inertia_mismatch <= 0.3 for sp in specs)
    assert specs[0].scenario == specs[1].scenario           # identical conditions per pair
    again = monte_carlo_specs(s, 5, seed=3)
    assert [sp.scenario for sp in again] == [sp.scenario for sp in specs]


def test_aggregate_ignores_runs_after_divergence() -> None:
    t = np.arange(3.0)
    a = RunDigest("x", "quad-io", 0, "completed", t, np.ones((3, 6)))
    b_err = np.full((3, 6), 3.0)
    b_err[2] = np.nan
    b = RunDigest("x", "quad-io", 1, "diverged at t = 2.000 s: x", t, b_err)
    agg = aggregate([a, b])
    assert np.allclose(agg["mean"][:2], 2.0) and np.allclose(agg["std"][:2], 1.0)
    assert np.allclose(agg["mean"][2], 1.0) and list(agg["count"]) == [2, 2, 1]


def test_scenario1_robustness_script_short(tmp_path: Path) -> None:
    table = _script("scenario1_robustness").main(
        ["--runs", "2", "--duration", "12", "--workers", "2", "--out", str(tmp_path)])
    for name in ("scenario1_mass.png", "scenario1_inertia.png", "scenario1_robustness.npz"):
        assert (tmp_path / name).stat().st_size > 1000
    meta = json.loads((tmp_path / "scenario1_robustness.json").read_text())
    assert meta["seed"] == 0 and len(meta["runs_detail"]["mass/integral"]) == 2
    assert meta["model_platform"]["file"].endswith("quad_io.toml")
    assert len(meta["plant_platform"]["urdf_sha256"]) == 64
    # the fixed 10 % mismatch's vz bias: the linear final-value prediction is the closed form
    # L1 g dm / L0 of the z chain at rest, and the simulation (noise on) is within 10 % of it
    L0, L1 = 30.0, 20.0
    bias = meta["vz_bias"]
    assert bias["linear_prediction"] == pytest.approx(L1 * 9.81 * 0.1 / L0, rel=1e-3)
    assert bias["simulated_mean_last_10s"] == pytest.approx(bias["linear_prediction"], rel=0.1)
    assert max(abs(v) for v in meta["impact"]["inertia/no integral"].values()) < 0.01
    assert meta["impact"]["mass/no integral"]["vz"] > 0.4
    assert len(json.loads((tmp_path / "index.json").read_text())["runs"]) == 10
    # mass mismatch: integral action removes the steady vz error; inertia barely matters
    assert (table["mass/integral"]["vz"]["mean_last_10s"]
            < 0.5 * table["mass/no integral"]["vz"]["mean_last_10s"])
    assert (abs(table["inertia/integral"]["vz"]["mean_last_10s"]
                - table["inertia/no integral"]["vz"]["mean_last_10s"]) < 0.05)


def test_force_task_holds_with_noise_quad_fails() -> None:
    """Shortened force task with the paper's actuation noise and perturbations ON: Quad-IO
    touches at ~5 mm/s, settles into the 10 % band quickly and holds F_des through f2 while
    staying level; the plain Quad (same reference, seed and noise) does not hold the force."""
    from ioext_pin.sim import simulate
    from ioext_pin.studies.statistics import force_task_metrics

    task = force_task_scenario(load_scenario("scenario2"), duration=11.0, start_y=22.0)
    assert task.noise and task.ref_perturbation and task.integral
    quad_io = simulate(task, controller="quad-io", seed=1)
    quad = simulate(task, controller="quad", seed=1)
    f = task.reference.force
    m = force_task_metrics(quad_io, f)
    assert m["held"], m
    assert m["hold_window_s"][1] - m["hold_window_s"][0] > 1.5       # >= 1.5 s of holding
    assert m["worst_relative_error"] < 0.1 and abs(m["mean_force"] - f) < 0.02 * f
    assert m["settling_time"] < 2.5 and m["peak_contact_force"] < 1.2 * f    # well damped
    assert m["max_roll_deg"] < 2.0 and m["max_pitch_deg"] < 2.0
    # the measured force is the one the platform applies: f2 carries it (level flight)
    late = quad_io.t > m["hold_window_s"][0]
    assert quad_io.aux_thrust[late, 1].mean() == pytest.approx(f, rel=0.05)
    q = force_task_metrics(quad, f)
    assert not q["held"] and q["max_roll_deg"] > 2.0


def test_force_task_metrics_on_a_synthetic_run() -> None:
    """Settling time and hold window read off a known force history."""
    from ioext_pin.sim.result import SimResult

    t = np.arange(0.0, 10.0, 0.01)
    force = np.where(t < 2.0, 0.0, 5.0 + 2.0 * np.exp(-(t - 2.0)))   # 7 N at contact, decays
    n = len(t)
    fc = np.zeros((n, 3))
    fc[:, 1] = -force
    run = SimResult(t=t, x=np.zeros((n, 18)), y=np.zeros((n, 6)), yd=np.zeros((n, 6)),
                    u=np.zeros((n, 6)), contact_force=fc, tip_position=np.zeros((n, 3)),
                    aux_thrust=np.zeros((n, 2)), rotor_thrust=np.zeros((n, 6)),
                    status="completed", state_names=tuple(f"s{i}" for i in range(18)),
                    output_names=("vx", "vy", "vz", "psi", "phi", "theta"),
                    rotor_names=tuple("abcdef"), rotor_limits=np.zeros((6, 2)),
                    config={"controller": "quad-io", "wall": {"normal": [0.0, 1.0, 0.0]}})
    from ioext_pin.studies.statistics import force_task_metrics

    m = force_task_metrics(run, 5.0, hold_delay=3.0)
    assert m["t_first_contact"] == pytest.approx(2.0)
    assert m["settling_time"] == pytest.approx(np.log(2.0 / 0.5), abs=0.011)   # 2 e^-s = 0.5
    assert m["hold_window_s"][0] == pytest.approx(5.0)
    assert m["worst_relative_error"] == pytest.approx(2.0 * np.exp(-3.0) / 5.0, rel=1e-2)
    assert m["held"]


@pytest.mark.slow
def test_scenario2_script_writes_everything(tmp_path: Path) -> None:
    summary = _script("scenario2_contact").main(
        ["--duration", "3", "--task-duration", "3", "--seeds", "1", "--workers", "2", "--out",
         str(tmp_path)])
    assert {r["controller"] for r in summary["wall"]} == {"quad", "quad-io"}
    for name in ("scenario2_comparison.png", "scenario2_saturated.png", "force_task.png",
                 "force_task_no_sensor.png", "scenario2.csv", "scenario2_quad.npz",
                 "force_task_quad-io.npz", "index.json"):
        assert (tmp_path / name).is_file()
    saved = json.loads((tmp_path / "scenario2.json").read_text())
    assert [m["controller"] for m in saved["force_task"]] == ["quad", "quad-io"]
    assert [m["controller"] for m in saved["force_task_no_sensor"]] == ["quad", "quad-io"]
    assert saved["seed"] == 0
    # one seed + the noise-free run, two variants, two controllers: 8 archived runs
    study = saved["seed_study"]
    assert len(study["rows"]) == 8 and study["table"]["saturated"]["quad"]["noise"]["runs"] == 1
    assert all(r["saturation"] == (r["label"].startswith("saturated")) for r in study["rows"])
    index = json.loads((tmp_path / "index.json").read_text())
    assert len(index["runs"]) == 8 and (tmp_path / index["runs"][7]["file"]).is_file()
    # the files hold the runs the study made: each saved run is the direct simulation of its
    # set-up, and the JSON rows and metrics are those of the saved runs
    from ioext_pin.sim import SimResult, simulate
    from ioext_pin.studies.statistics import force_task_metrics

    setup = load_scenario("scenario2", ["duration=3"])
    for row in saved["wall"]:
        run = SimResult.load(tmp_path / f"scenario2_{row['controller']}.npz")
        direct = simulate(setup, controller=row["controller"], seed=0)
        assert np.array_equal(run.x, direct.x) and run.status == row["status"]
        assert row["peak_contact_force"] == run.peak_contact_force
        assert row["actuators"] == direct.summary()["actuators"]
    for m in saved["force_task"]:
        run = SimResult.load(tmp_path / f"force_task_{m['controller']}.npz")
        assert run.config["controller"] == m["controller"]
        again = force_task_metrics(run, run.config["reference"]["force"])
        assert json.loads(json.dumps(again)) == m


def test_local_executor_rejects_zero_workers() -> None:
    from ioext_pin.errors import ConfigError

    with pytest.raises(ConfigError):
        LocalExecutor(0)
