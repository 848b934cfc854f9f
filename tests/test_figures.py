"""Figures of runs and studies: what they draw, and that they leave matplotlib's state alone."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest
from _runs import synthetic_result

from ioext_pin.figures import column_extrema
from ioext_pin.studies.figures import (
    comparison_figure,
    plot_comparison,
    plot_robustness,
    plot_run,
    robustness_figure,
)
from ioext_pin.studies.paper import RobustnessStudy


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
    fig = plot_run(run, tmp_path / "run.png")
    assert (tmp_path / "run.png").stat().st_size > 0
    velocity, attitude, contact, thrust = fig.axes
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "velocity [m/s]", "attitude [deg]", "|contact force| [N]", "auxiliary thrust [N]"]
    dashed = [line for line in _lines(attitude) if line.get_linestyle() == "--"]
    assert len(dashed) == 3                          # phi, theta, psi references (tracked)
    phi_ref = run.yd[:, run.output_names.index("phi")]
    assert np.allclose(dashed[0].get_ydata(), np.degrees(phi_ref))
    limits = {line.get_ydata()[0] for line in thrust.get_lines() if line.get_linestyle() == "--"}
    assert limits == {-8.0, 8.0}


def _local_extrema(y: np.ndarray) -> np.ndarray:
    """Indices of the strict local minima and maxima of ``y`` (plateaus: their first sample)."""
    d = np.sign(np.diff(y))
    return np.flatnonzero(d[:-1] * d[1:] < 0) + 1


def test_column_extrema_keep_every_local_extremum_and_each_column_envelope():
    """A 100 s signal at 2 kHz (two tones, a one-sample spike, a NaN) on 1320 pixel columns:
    at most 4 samples per column, every local extremum of the signal kept (the tones' peaks
    are more than a column apart; the spike's column also holds the dip beside it and the
    tone's peak, which a column of pixels cannot show apart), and each column's minimum and
    maximum those of the full signal."""
    t = np.linspace(0.0, 100.0, 200_001)
    y = np.sin(2 * np.pi * 0.37 * t) + 0.5 * np.sin(2 * np.pi * 1.3 * t + 0.4)
    column = np.minimum((t / 100.0 * 1320).astype(int), 1319)
    alone = _local_extrema(y)
    assert len(alone) > 200 and len(set(column[alone])) == len(alone)
    y[123_457] += 3.0                                   # a spike of one sample
    y[5000] = np.nan
    keep = column_extrema(t, y, 1320)
    assert len(keep) <= 4 * 1320 and np.all(np.diff(keep) > 0)
    spiked = np.isin(column[alone], column[[123_457, 5000]])
    assert np.isin(alone[~spiked], keep).all() and spiked.sum() <= 2
    assert 123_457 in keep and keep[0] == 0 and keep[-1] == len(t) - 1
    for c in np.random.default_rng(0).choice(1320, 50, replace=False):
        full, kept = y[column == c], y[keep][column[keep] == c]
        assert np.nanmax(full) == np.nanmax(kept) and np.nanmin(full) == np.nanmin(kept)
    short = np.arange(100.0)
    assert np.array_equal(column_extrema(short, short, 1320), np.arange(100))


def test_a_long_run_is_drawn_at_pixel_width_with_a_fixed_legend(tmp_path, pristine_pyplot):
    """A 100 s run at 200 Hz (15 samples per pixel column): every line of the saved figure
    holds at most 4 samples per column and keeps the run's peaks; the legends sit upper right
    (no "best" search over the samples)."""
    run = synthetic_result(duration=100.0, rate=200.0)
    fig = plot_run(run, tmp_path / "long.png")
    columns = int(fig.get_figwidth() * 120)
    assert len(run.t) > 10 * columns
    for ax in fig.axes:
        for line in _lines(ax):
            assert len(line.get_xdata()) <= 4 * columns
        legend = ax.get_legend()
        assert legend is None or legend._loc == 1                   # "upper right"
    phi = np.degrees(run.y[:, run.output_names.index("phi")])
    drawn = _lines(fig.axes[1])[0].get_ydata()
    assert drawn.max() == phi.max() and drawn.min() == phi.min()


def test_run_without_wall_has_no_contact_panel(tmp_path, pristine_pyplot):
    run = synthetic_result(duration=4.0, rate=50.0)
    free = dataclasses.replace(run, config={k: v for k, v in run.config.items() if k != "wall"})
    fig = plot_run(free, tmp_path / "free.png")
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "velocity [m/s]", "attitude [deg]", "auxiliary thrust [N]"]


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


def _signals(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Times of a 100 s run of ``n`` samples and three series: two tones with a one-sample
    spike and a NaN, noise, and a signal of plateaus (ties: the first sample must win)."""
    t = np.linspace(0.0, 100.0, n)
    y = np.column_stack([np.sin(2 * np.pi * 0.37 * t) + 0.5 * np.sin(2 * np.pi * 1.3 * t + 0.4),
                         np.random.default_rng(3).standard_normal(n), np.round(np.sin(t), 1)])
    y[n // 2 + 7, 0] += 3.0
    y[5000, 0] = np.nan
    return t, y


def _streamed(t: np.ndarray, y: np.ndarray, stop: int, columns: int):
    """:class:`StreamedColumns` fed the first ``stop`` samples in blocks of random sizes."""
    from ioext_pin.figures import StreamedColumns

    streamed = StreamedColumns(t, columns, y.shape[1])
    sizes = np.random.default_rng(stop).integers(1, 3000, size=stop)
    offset = 0
    for size in sizes:
        streamed.add(offset, y[offset:min(offset + size, stop)].T)
        offset = min(offset + size, stop)
        if offset == stop:
            break
    return streamed.picks()


def _plain_picks(column: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per column (one loop each) its first and last sample and those of its first minimum
    and maximum (NaN ignored): the reference decimation, sorted."""
    keep = set()
    for c in np.unique(column):
        where = np.flatnonzero(column == c)
        keep |= {where[0], where[-1]}
        if not np.isnan(y[where]).all():
            keep |= {where[np.nanargmin(y[where])], where[np.nanargmax(y[where])]}
    return np.array(sorted(keep))


def test_streamed_columns_are_the_post_run_columns_of_a_completed_run():
    """Blocks of random sizes through the streamed accumulator give a completed series the
    post-run decimation's picks exactly (PixelColumns over the same times), with its values."""
    t, y = _signals(200_001)
    for s, (index, value) in enumerate(_streamed(t, y, len(t), 1320)):
        assert np.array_equal(index, column_extrema(t, y[:, s], 1320))
        assert np.array_equal(value, y[index, s], equal_nan=True)


def test_streamed_columns_of_a_run_stopped_early_keep_every_local_extremum():
    """A series stopped at 60 % of its span: between W and 2W columns over the span it covers
    (dyadic widths of span / 4W: ``(t - t0) * 4W / span * 2**e``, the finest such grid with
    fewer than 2W columns), each column's picks those of a plain per-column loop, so every
    local extremum one column apart survives; a series stopped after a few samples keeps
    them all."""
    t, y = _signals(200_001)
    stop, width = 120_013, 1320
    scale = 4 * width / (t[-1] - t[0])
    e = max(e for e in range(-4, 8)
            if ((t[stop - 1] - t[0]) * scale * 2.0 ** e).astype(int) + 1 < 2 * width)
    column = ((t[:stop] - t[0]) * scale * 2.0 ** e).astype(int)
    assert width <= column[-1] + 1 < 2 * width
    picks = _streamed(t, y, stop, width)
    for s, (index, value) in enumerate(picks):
        assert np.array_equal(index, _plain_picks(column, y[:stop, s]))
        assert np.array_equal(value, y[index, s], equal_nan=True)
    tone = np.sin(2 * np.pi * 0.37 * t[:stop]) + 0.5 * np.sin(2 * np.pi * 1.3 * t[:stop] + 0.4)
    alone = _local_extrema(tone)                   # more than a column apart
    assert len(alone) > 100 and len(set(column[alone])) == len(alone)
    spiked = np.isin(column[alone], column[[len(t) // 2 + 7, 5000]])
    assert np.isin(alone[~spiked], picks[0][0]).all() and spiked.sum() <= 2
    for index, _ in _streamed(t, y, 700, width):
        assert np.array_equal(index, np.arange(700))


@pytest.mark.parametrize("settings", [["duration=12"],
                                      ["duration=12", "limits.max_attitude_deg=3"]],
                         ids=["completed", "stopped early"])
def test_a_run_figure_gathered_while_the_run_flies_draws_the_post_run_lines(
        tmp_path, pristine_pyplot, settings):
    """Scenario 2 (12 001 samples into the wall) with its figure gathered block by block: the
    saved figure's lines and contact shading are those decimated after the run (completed),
    or between W and 2W columns of the span flown with the same peaks (stopped by a limit:
    the block past the bad sample left out)."""
    from ioext_pin.sim import load_scenario, simulate
    from ioext_pin.sim.run_figure import RunFigureStream, phase_edges

    figure = RunFigureStream()
    run = simulate(load_scenario("scenario2", settings), controller="quad-io", figure=figure)
    assert run.completed == (len(settings) == 1) and figure.rows == len(run.t) > 4 * 1210
    assert all(np.array_equal(a, b) for a, b in zip(figure.phases(),
                                                    phase_edges(run.in_contact)))
    streamed = plot_run(run, tmp_path / "streamed.png", streamed=figure)
    after = plot_run(run, tmp_path / "after.png")
    for a, b in zip(streamed.axes, after.axes):
        assert len(a.patches) == len(b.patches) and len(_lines(a)) == len(_lines(b))
        for mine, theirs in zip(_lines(a), _lines(b)):
            x, y = mine.get_xdata(), mine.get_ydata()
            if run.completed:
                assert np.array_equal(x, theirs.get_xdata())
                assert np.array_equal(y, theirs.get_ydata())
            else:
                assert x[0] == 0.0 and x[-1] == run.t[-1] and np.isin(x, run.t).all()
                assert y.max() == theirs.get_ydata().max() and y.min() == theirs.get_ydata().min()
