"""The figures' fixed margins (:func:`ioext_pin.figures.axes_grid`, laid out once instead of by
matplotlib's tight layout) leave room for every text: after drawing, each visible title, axis
label, tick label, legend and note lies inside the figure, no two of them overlap, and none lies
on another panel (a tick label is drawn only when its tick is inside its axes, as matplotlib
does)."""

from __future__ import annotations

import dataclasses
import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from _runs import synthetic_result

from ioext_pin.figure_style import save_figure
from ioext_pin.studies.figures import comparison_figure, plot_run, robustness_figure

#: pixels two boxes may share (antialiased edges)
_SLACK = 0.5


def _texts(fig):
    """(owner axes index or None, kind, window extent) of every drawn text and legend."""
    renderer = fig.canvas.get_renderer()
    found = []

    def add(owner, kind, artist):
        if artist is not None and artist.get_visible() and (
                not hasattr(artist, "get_text") or artist.get_text()):
            found.append((owner, kind, artist.get_window_extent(renderer)))

    add(None, "suptitle", fig._suptitle)
    for i, ax in enumerate(fig.axes):
        for artist in (ax.title, ax._left_title, ax._right_title):
            add(i, "title", artist)
        for artist in (ax.xaxis.label, ax.yaxis.label, ax.xaxis.offsetText,
                       ax.yaxis.offsetText, *ax.texts):
            add(i, "label", artist)
        add(i, "legend", ax.get_legend())
        box = ax.get_window_extent(renderer)
        for axis, low, high in ((ax.xaxis, box.x0, box.x1), (ax.yaxis, box.y0, box.y1)):
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                for label in (tick.label1, tick.label2):
                    if not (label.get_visible() and label.get_text()):
                        continue
                    extent = label.get_window_extent(renderer)
                    middle = ((extent.x0 + extent.x1) if axis is ax.xaxis else
                              (extent.y0 + extent.y1)) / 2
                    if low - 1 <= middle <= high + 1:          # drawn: its tick is in view
                        found.append((i, "tick", extent))
    return found


def _overlap(a, b) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > _SLACK
            and min(a.y1, b.y1) - max(a.y0, b.y0) > _SLACK)


def layout_problems(fig) -> list[str]:
    """What does not fit in the drawn ``fig``: texts outside it, overlapping texts, texts on
    another panel (legends and notes may sit on their own)."""
    fig.canvas.draw()
    texts = _texts(fig)
    frame = fig.bbox
    problems = [f"outside the figure: {kind} of axes {owner}" for owner, kind, box in texts
                if box.x0 < frame.x0 - _SLACK or box.y0 < frame.y0 - _SLACK
                or box.x1 > frame.x1 + _SLACK or box.y1 > frame.y1 + _SLACK]
    for (o1, k1, b1), (o2, k2, b2) in itertools.combinations(texts, 2):
        if _overlap(b1, b2):
            problems.append(f"{k1} of axes {o1} overlaps {k2} of axes {o2}")
    renderer = fig.canvas.get_renderer()
    for j, ax in enumerate(fig.axes):
        panel = ax.get_window_extent(renderer)
        problems += [f"{kind} of axes {owner} on axes {j}" for owner, kind, box in texts
                     if _overlap(panel, box) and not (owner == j and kind == "legend")
                     and not (owner == j and ax.texts and kind == "label")]
    return problems


def _long_status(run):
    return dataclasses.replace(run, status="infeasible: rotor aux_y demanded -1.29..13.4 N "
                               "against [-8, 8] N, outside for 14.6 % of the run, by up to "
                               "5.37 N (34 % of the range) (tolerance: limits.x = 0.02)")


def test_the_run_figure_fits_with_and_without_a_wall(tmp_path):
    run = synthetic_result(duration=12.0, rate=100.0)
    free = dataclasses.replace(run, config={k: v for k, v in run.config.items() if k != "wall"})
    for r in (run, _long_status(free)):
        assert layout_problems(plot_run(r, tmp_path / "run.png")) == []


def test_the_comparison_fits_with_two_line_titles_and_an_idle_rotor_note(tmp_path):
    io = synthetic_result(duration=4.0, rate=50.0)
    quad = dataclasses.replace(io, aux_thrust=np.zeros_like(io.aux_thrust),
                               config={**io.config, "controller": "quad"})
    assert layout_problems(comparison_figure([quad, _long_status(io)], "two")) == []
    assert layout_problems(comparison_figure([io, io, io], "three", force=20.0)) == []


def test_the_robustness_figure_fits(tmp_path):
    from ioext_pin.studies.paper import RobustnessStudy

    t = np.linspace(0.0, 30.0, 301)
    cases = {key: {"t": t, "mean": np.abs(np.sin(t))[:, None] * np.full(6, 0.004),
                   "std": np.full((301, 6), 0.001)}
             for key in ("mass/integral", "mass/no integral", "nominal", "inertia/integral",
                         "inertia/no integral")}
    digest = SimpleNamespace(output_names=("vx", "vy", "vz", "psi", "phi", "theta"))
    study = RobustnessStudy(seed=1, runs=2, cases=cases, digests={"nominal": [digest]},
                            bounds={"mass": 0.1, "inertia": 0.3}, platforms={},
                            integral_outputs=("vz",))
    for case in ("mass", "inertia"):
        assert layout_problems(robustness_figure(study, case)) == []


@pytest.mark.parametrize("scale", [1.0, 1e-4], ids=["unit", "small residuals"])
def test_the_identify_fit_figure_fits(tmp_path, scale):
    """Residuals of 1e-4 give the widest linear tick labels (``-0.00015``: matplotlib writes
    them out down to 1e-5)."""
    from ioext_pin.commands.identify import _plot

    t = np.linspace(0.0, 30.0, 3000)
    logged = np.stack([np.sin(t * (k + 1)) for k in range(4)], axis=1)
    model = logged + 1.5 * scale * np.cos(t)[:, None]
    channels = ("d2f3", "tau_x", "tau_y", "tau_z")
    r2 = {c: 0.99 for c in channels}
    assert layout_problems(_plot(tmp_path / "fit.png", t, logged, model, channels, r2)) == []


def test_the_flight_and_wall_force_figures_fit(tmp_path):
    from _flightlog import flight_figure

    from ioext_pin.studies.arm_wall import plot_wall_force

    assert layout_problems(flight_figure(tmp_path / "flight.png")[0]) == []
    run = synthetic_result(duration=4.0, rate=50.0)
    fig = plot_wall_force({"nominal": [("quad", 0, run), ("quad-io", 0, run)],
                           "mass": [("quad-io", 1, run)]}, 20.0, tmp_path / "wall.png")
    assert (tmp_path / "wall.png").stat().st_size > 0
    assert layout_problems(fig) == []


def test_a_figure_that_does_not_fit_is_caught(tmp_path):
    """The check itself: a long label on a cramped grid is reported."""
    from ioext_pin.figures import agg_figure, axes_grid

    fig = agg_figure(figsize=(4, 3))
    axes = axes_grid(fig, 2, 1, left=0.2, hgap=0.05)
    axes[0, 0].plot([0, 1], [0.00012, 0.00015])
    axes[0, 0].set_ylabel("a label far too wide for its margin [-]")
    axes[1, 0].set_title("a title between panels")
    save_figure(fig, tmp_path / "bad.png")
    problems = layout_problems(fig)
    assert any("outside the figure" in p for p in problems)
    assert any("overlaps" in p or "on axes" in p for p in problems)


def test_grid_ticks_stay_in_view_and_log_axes_read_in_unicode(tmp_path):
    """:func:`~ioext_pin.figures.axes_grid`'s axes make only the ticks they draw (at most
    XTICK_BINS / YTICK_BINS + 1 of them); :func:`~ioext_pin.figures.log_scale` labels decades
    and, on a short span only, the ticks between them as matplotlib's mathtext would read."""
    from ioext_pin.figures import XTICK_BINS, YTICK_BINS, agg_figure, axes_grid, log_scale

    fig = agg_figure(figsize=(6, 4))
    (lin,), (log,) = axes_grid(fig, 2, 1)
    lin.plot([0.0, 12.3], [-0.37, 2.9])
    log.plot([1.0, 2.0, 3.0], [1e-12, 3e-3, 1e2])
    log_scale(log)
    short = fig.add_axes((0.7, 0.7, 0.2, 0.2))
    short.plot([0, 1], [0.02, 0.07])
    log_scale(short)
    save_figure(fig, tmp_path / "ticks.png")
    for axis, bins in ((lin.xaxis, XTICK_BINS), (lin.yaxis, YTICK_BINS)):
        low, high = sorted(axis.get_view_interval())
        locs = axis.get_majorticklocs()
        assert 2 <= len(locs) <= bins + 1 and np.all((locs >= low) & (locs <= high))
        assert len(axis.majorTicks) == len(locs)              # none made beyond the view
    assert len(log.yaxis.get_minorticklocs()) == 0               # 14 decades: no minor marks
    labels = {tick.label1.get_text() for tick in log.yaxis.get_major_ticks()}
    assert {"10⁻¹²", "10⁻⁸", "10⁰"} <= labels and not any("$" in s for s in labels)
    minor = {tick.label1.get_text() for tick in short.yaxis.get_minor_ticks()} - {""}
    assert minor and minor <= {f"{k}×10⁻²" for k in range(2, 10)}
