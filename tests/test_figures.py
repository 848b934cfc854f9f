"""Figures of runs and studies: what they draw, and that they leave matplotlib's state alone."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest
from _runs import synthetic_result

from ioext_pin.sim.presentation import (comparison_figure, plot_comparison, plot_robustness,
                                        robustness_figure)
from ioext_pin.sim.studies import RobustnessStudy


@pytest.fixture
def pristine_pyplot(monkeypatch):
    """Fails a test that switches the backend; yields pyplot to count its open figures."""
    import matplotlib.pyplot as plt

    def forbidden(*args, **kwargs):
        raise AssertionError("matplotlib.use called: the caller's backend would switch")

    monkeypatch.setattr(matplotlib, "use", forbidden)
    before = plt.get_fignums()
    yield plt
    assert plt.get_fignums() == before               # no figure left in pyplot's registry


def _lines(ax):
    return [line for line in ax.get_lines() if len(line.get_xdata()) > 2]


def test_run_plot_draws_references_and_units(tmp_path, pristine_pyplot):
    run = synthetic_result(duration=4.0, rate=50.0)
    fig = run.plot(tmp_path / "run.png")
    assert (tmp_path / "run.png").stat().st_size > 0
    velocity, attitude, contact, thrust = fig.axes
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "velocity (m/s)", "attitude (deg)", "|contact force| (N)", "auxiliary thrust (N)"]
    dashed = [line for line in _lines(attitude) if line.get_linestyle() == "--"]
    assert len(dashed) == 3                          # phi, theta, psi references (tracked)
    phi_ref = run.yd[:, run.output_names.index("phi")]
    assert np.allclose(dashed[0].get_ydata(), np.degrees(phi_ref))
    limits = {line.get_ydata()[0] for line in thrust.get_lines() if line.get_linestyle() == "--"}
    assert limits == {-8.0, 8.0}


def test_run_without_wall_has_no_contact_panel(tmp_path, pristine_pyplot):
    run = synthetic_result(duration=4.0, rate=50.0)
    free = dataclasses.replace(run, config={k: v for k, v in run.config.items() if k != "wall"})
    fig = free.plot(tmp_path / "free.png")
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "velocity (m/s)", "attitude (deg)", "auxiliary thrust (N)"]


def test_comparison_shares_rows_and_says_when_aux_rotors_are_idle(tmp_path, pristine_pyplot):
    io = synthetic_result(duration=4.0, rate=50.0)
    quad = dataclasses.replace(io, aux_thrust=np.zeros_like(io.aux_thrust),
                               config={**io.config, "controller": "quad"})
    assert plot_comparison([quad, io], tmp_path / "cmp.png", "test").stat().st_size > 0
    grid = np.array(comparison_figure([quad, io], "test").axes).reshape(5, 2)
    for row in grid:
        assert row[0].get_shared_y_axes().joined(row[0], row[1])
        assert row[0].get_ylim() == row[1].get_ylim()
    texts = [t.get_text() for t in grid[4, 0].texts]
    assert any("idle" in t for t in texts) and not _lines(grid[4, 0])   # no flat-zero f1, f2
    assert len(_lines(grid[4, 1])) == 4                                 # applied + demanded
    for ax in grid[3:].ravel():                                         # thrust limits drawn
        assert any(line.get_linestyle() == "--" for line in ax.get_lines())


def test_scenario1_bands_never_go_below_zero(tmp_path, pristine_pyplot):
    t = np.linspace(0.0, 5.0, 51)
    mean = np.full((51, 6), 0.05)
    std = np.full((51, 6), 0.2)                      # std > mean: mean - std < 0
    cases = {key: {"t": t, "mean": mean, "std": std} for key in (
        "mass/integral", "mass/no integral", "nominal", "inertia/integral", "inertia/no integral")}
    digest = SimpleNamespace(output_names=("vx", "vy", "vz", "psi", "phi", "theta"))
    study = RobustnessStudy(seed=1, runs=2, cases=cases, digests={"nominal": [digest]},
                            bounds={"mass": 0.1, "inertia": 0.3}, platforms={})
    paths = plot_robustness(study, tmp_path)
    assert [p.name for p in paths] == ["scenario1_mass.png", "scenario1_inertia.png"]
    fig = robustness_figure(study, "mass")
    assert "clipped at 0" in fig._suptitle.get_text()
    bands = [band for ax in fig.axes for band in ax.collections]
    assert len(bands) == 12
    for band in bands:
        assert band.get_paths()[0].vertices[:, 1].min() >= 0.0
