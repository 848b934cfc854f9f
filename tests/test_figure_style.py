"""One style and one unit convention for every figure: each axis label ends in ``[unit]``,
each PNG is written at the one dpi, ``--format svg|pdf`` adds parseable copies, and the report
puts a caption (what the figure shows) under each figure."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import numpy as np
import pytest
from _runs import synthetic_result
from PIL import Image

from ioext_pin import report
from ioext_pin.cli import main
from ioext_pin.figure_style import DPI, axis_label, extra_formats, save_figure, state_label
from ioext_pin.figures import agg_figure
from ioext_pin.gamma import pages
from ioext_pin.gamma.maps import compute_map
from ioext_pin.studies.figures import comparison_figure, plot_run

_UNIT = re.compile(r"\[[^\]]+\]")


def _labelled_axes(fig):
    """(axes, xlabel, ylabel) of every plotting axes that shows a label."""
    return [(ax, ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes
            if ax.get_label() != "<colorbar>" and (ax.get_xlabel() or ax.get_ylabel())]


def test_the_unit_convention():
    assert axis_label("t", "s") == "t [s]" and axis_label("cond", "") == "cond [-]"
    assert state_label("f3") == "f3 [N]" and state_label("phi") == "phi [rad]"
    assert state_label("d2f1") == "d2f1 [N/s^2]" and state_label("wz") == "wz [rad/s]"


def test_every_axis_of_the_run_and_scenario_figures_carries_a_unit(tmp_path):
    run = synthetic_result(duration=4.0, rate=50.0)
    figures = [plot_run(run, tmp_path / "run.png"), comparison_figure([run, run], "two", None)]
    for fig in figures:
        labelled = _labelled_axes(fig)
        assert labelled
        for ax, xlabel, ylabel in labelled:
            for label in (xlabel, ylabel):
                assert not label or _UNIT.search(label), label
        bottom = [xlabel for _, xlabel, _ in labelled if xlabel]
        assert bottom and all(x == "t [s]" for x in bottom)


def test_identify_fit_figure_has_residual_panels_with_r2_and_units(tmp_path):
    from ioext_pin.commands.identify import _plot

    t = np.linspace(0.0, 10.0, 200)
    logged = np.stack([np.sin(t * (k + 1)) for k in range(4)], axis=1)
    model = logged + 0.01 * np.cos(t)[:, None]
    channels = ("d2f3", "tau_x", "tau_y", "tau_z")
    r2 = {c: 1.0 - 1e-4 * k for k, c in enumerate(channels)}
    fig = _plot(tmp_path / "fit.png", t, logged, model, channels, r2)
    assert (tmp_path / "fit.png").stat().st_size > 0
    assert len(fig.axes) == 8
    for ax, xlabel, ylabel in _labelled_axes(fig):
        assert _UNIT.search(ylabel), ylabel
    residuals = fig.axes[1::2]
    assert [ax.get_ylabel() for ax in residuals] == [
        "residual d2f3 [N/s^2]", "residual tau_x [N m]", "residual tau_y [N m]",
        "residual tau_z [N m]"]
    assert [ax.get_title() for ax in residuals] == [
        "R² = 1.0000", "R² = 0.9999", "R² = 0.9998", "R² = 0.9997"]
    (line,) = [li for li in residuals[0].get_lines() if len(li.get_xdata()) > 2]
    assert np.allclose(line.get_ydata(), logged[:, 0] - model[:, 0])


def test_every_map_axis_carries_a_unit():
    from ioext_pin.platforms.model import load_platform
    from ioext_pin.platforms.quadrotor import build_problem

    result = compute_map(build_problem(load_platform()), "phi", "f3", res=8, metric="cond")
    for panel in pages.map_panels(result):
        assert panel.xlabel == "phi [rad]" and panel.ylabel == "f3 [N]"
        assert panel.bar_label.endswith("[-]")               # a condition number: a ratio


def test_save_figure_writes_the_png_at_one_dpi_and_svg_pdf_on_request(tmp_path):
    fig = agg_figure(figsize=(2.0, 1.0))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("t [s]")
    assert save_figure(fig, tmp_path / "a.png") == [tmp_path / "a.png"]
    with Image.open(tmp_path / "a.png") as image:
        assert image.size == (2 * DPI, 1 * DPI)
    with extra_formats(["svg", "pdf"]):
        written = save_figure(fig, tmp_path / "b.png")
    assert [p.suffix for p in written] == [".png", ".svg", ".pdf"]
    svg = ET.parse(tmp_path / "b.svg").getroot()                  # well-formed XML
    assert svg.tag.endswith("svg") and "t [s]" in (tmp_path / "b.svg").read_text()
    assert (tmp_path / "b.pdf").read_bytes().startswith(b"%PDF")
    with pytest.raises(ValueError, match="unknown figure format"), extra_formats(["bmp"]):
        pass


def test_map_command_format_svg_and_pdf(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["map", "--x", "phi", "--y", "theta", "--res", "12", "--no-worst-case",
                 "--out", str(out), "--format", "svg", "--format", "pdf"]) == 0
    capsys.readouterr()
    root = ET.parse(out / "gamma_phi_theta.svg").getroot()
    (image,) = [e for e in root.iter() if e.tag.endswith("image")]
    assert image.get("href", "").startswith("data:image/png;base64,")
    assert (out / "gamma_phi_theta.pdf").read_bytes().startswith(b"%PDF")
    assert main(["map", "--x", "phi", "--y", "theta", "--format", "bmp"]) == 2    # bad input


class _Captions(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.inside, self.captions = False, []

    def handle_starttag(self, tag, attrs):
        if tag == "figcaption":
            self.inside = True
            self.captions.append("")

    def handle_endtag(self, tag):
        if tag == "figcaption":
            self.inside = False

    def handle_data(self, data):
        if self.inside:
            self.captions[-1] += data


def test_the_report_captions_every_figure_with_what_it_shows(tmp_path, capsys):
    assert main(["map", "--x", "phi", "--y", "theta", "--res", "12", "--no-worst-case",
                 "--out", str(tmp_path / "maps")]) == 0
    capsys.readouterr()
    fig = agg_figure(figsize=(2, 1))
    fig.subplots().plot(np.arange(3))
    (tmp_path / "verify").mkdir()
    (tmp_path / "verify" / "verify.json").write_text("{}")
    save_figure(fig, tmp_path / "verify" / "poles.png")
    parser = _Captions()
    parser.feed(report.build_report(tmp_path).read_text())
    assert len(parser.captions) == 2
    assert parser.captions[0].startswith("Singularity map over phi and theta")
    assert parser.captions[1].startswith("Designed poles vs eigenvalues of the exact "
                                         "linearization")
    assert all(c.rstrip().endswith(".png)") for c in parser.captions)   # and the file name


def test_flight_envelope_share_counts_only_the_states_gamma_depends_on():
    """A flight 50 m away from the envelope's position box, attitude and thrust inside: Γ does
    not depend on position, so the flight is inside for Condition 2 (the position excursion is
    still listed); a roll beyond the envelope is outside."""
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.flightlog.trajectory import flight_conditioning
    from ioext_pin.platforms.model import load_platform
    from ioext_pin.platforms.quadrotor import build_problem

    problem = build_problem(load_platform())
    envelope = Envelope.default()
    names = problem.state_names
    X = np.zeros((4, len(names)))
    X[:, names.index("f3")] = 22.0725                          # the hover thrust (N)
    X[:, names.index("px")] = 50.0                              # far outside the position box
    X[3, names.index("phi")] = 1.4                              # beyond the +-1.05 rad of roll
    cond = flight_conditioning(problem, envelope, np.arange(4.0), X)
    assert cond.inside.tolist() == [True, True, True, False]
    assert cond.outside_states["px"] == 1.0 and cond.outside_states["phi"] == 0.25


def test_flight_figure_draws_set_points_over_estimates_and_a_thrust_panel(tmp_path):
    from _flightlog import flight_figure

    fig, record = flight_figure(tmp_path / "flight.png")
    assert (tmp_path / "flight.png").stat().st_size > 0
    velocity, _, thrust, _, _ = fig.axes
    for ax, xlabel, ylabel in _labelled_axes(fig):
        assert _UNIT.search(ylabel), ylabel
    dashed = [li for li in velocity.get_lines() if li.get_linestyle() == "--"]
    assert len(dashed) == 3                                   # vx, vy, vz set-points
    assert np.allclose(dashed[1].get_ydata(), record.velocity_setpoint[:, 1])
    assert thrust.get_ylabel() == "thrust [N]"
    assert np.allclose(thrust.get_lines()[0].get_ydata(), record.thrust)


def test_comparison_column_titles_are_wrapped_not_overlapping():
    import dataclasses

    run = synthetic_result(duration=2.0, rate=50.0)
    long = dataclasses.replace(run, status="infeasible: rotor aux_y demanded -1.29..13.4 N "
                               "against [-8, 8] N, outside for 14.6 % of the run, by up to "
                               "5.37 N (34 % of the range) (tolerance: limits.x = 0.02)")
    fig = comparison_figure([long, long], "two", None)
    titles = [fig.axes[i].get_title() for i in (0, 1)]          # the first row, row-major
    for title in titles:
        lines = title.splitlines()
        assert 1 <= len(lines) <= 2 and all(len(line) <= 64 for line in lines), title
    renderer = fig.canvas.get_renderer()
    a, b = (fig.axes[i].title.get_window_extent(renderer) for i in (0, 1))
    assert a.x1 <= b.x0                                       # side by side, not overlapping
