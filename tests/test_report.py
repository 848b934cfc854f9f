"""The one-page report: built from an artifact folder, degrading gracefully when parts are missing."""

from __future__ import annotations

import html
import json
import re

import matplotlib
import pytest
from _runs import synthetic_result

from ioext_pin import report, viz
from ioext_pin.cli import main
from ioext_pin.errors import ConfigError

matplotlib.use("Agg")


def _png(path, title):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1], [0, 1])
    ax.set_title(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory, run_pair):
    """A complete output folder: the real check output, stand-ins for the other producers."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("demo")
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        main(["check", "--samples", "200", "--json"])
    (out / "check.json").write_text(buffer.getvalue())
    with contextlib.redirect_stdout(buffer):
        assert main(["map", "--x", "phi", "--y", "theta", "--res", "30", "--no-worst-case",
                     "--out", str(out / "maps")]) == 0
    (out / "mount").mkdir()
    (out / "mount" / "mount.json").write_text(json.dumps({"best": {"aux_y.azimuth": 90.0}}))
    _png(out / "mount" / "mount.png", "mount")
    (out / "verify").mkdir()
    (out / "verify" / "verify.json").write_text(json.dumps(
        {"designed_poles": [[-2.0, 1.5], [-2.0, -1.5]], "linearization_poles": [[-2.0, 1.5]],
         "match_error": 3e-12, "unobservable_modes": [], "robustness": {"mass_mismatch_boundary": 0.8}}))
    _png(out / "verify" / "poles.png", "poles")
    _png(out / "scenario1" / "errors.png", "Lissajous errors")
    (out / "scenario1" / "mc.json").write_text(json.dumps({"seed": 7, "mc": 10}))
    result = synthetic_result()
    result.save(out / "scenario2" / "quad_io.npz")
    result.plot(out / "scenario2" / "quad_io.png")
    (out / "scenario2" / "summary.json").write_text(json.dumps({"runs": [result.summary()]}))
    (out / "scenario2" / "errors.csv").write_text("output,mean\nvx,0.01\nvy,0.02\n")
    viz.write_playback_html(run_pair, out / "playback.html")
    return out


def test_empty_folder_lists_every_part_with_its_command(tmp_path, capsys):
    assert main(["report", "--out", str(tmp_path)]) == 0
    page = (tmp_path / "report.html").read_text()
    assert page.count('class="missing"') == len(report.SECTIONS)
    for section in report.SECTIONS:
        assert html.escape(section.command(tmp_path)) in page
    printed = capsys.readouterr().out
    assert str((tmp_path / "report.html").resolve()) in printed
    assert printed.count("missing:") == len(report.SECTIONS)


def test_complete_folder(artifacts):
    page = report.build_report(artifacts).read_text()
    assert 'class="missing"' not in page and "all parts present" in page
    check = json.loads((artifacts / "check.json").read_text())
    assert f"verdict: {check['verdict']}" in page
    pngs = sorted(artifacts.rglob("*.png"))
    assert page.count('src="data:image/png;base64,') == len(pngs) == 5
    closed = json.loads((artifacts / "maps" / "closed_form.json").read_text())
    assert html.escape(closed["det_gamma"]) in page                 # closed form shown
    assert "-2+1.5j, -2-1.5j" in page                            # poles as complex numbers
    assert '<iframe class="playback" src="playback.html"' in page
    assert "<td>vy</td><td>0.02</td>" in page                    # CSV table
    row = re.search(r"<tr><td>quad-io</td><td>completed</td>.*?</tr>", page)
    assert row is not None                                       # simulate --json runs table
    assert 'href="scenario2/quad_io.npz"' in page
    for section in report.SECTIONS:                              # every part says how to redo it
        assert f"regenerate: <code>{html.escape(section.command(artifacts))}</code>" in page


def test_partial_and_malformed_artifacts(tmp_path):
    (tmp_path / "check.json").write_text("{not json")
    _png(tmp_path / "maps" / "m.png", "m")
    page = report.build_report(tmp_path, tmp_path / "r.html").read_text()
    assert "could not read check.json" in page
    assert "closed forms missing" in page
    missing = {s.key for s in report.missing_sections(tmp_path)}
    assert missing == {"mount", "verify", "scenario1", "scenario2", "playback"}


def test_missing_folder_is_a_user_error(tmp_path, capsys):
    with pytest.raises(ConfigError):
        report.build_report(tmp_path / "nope")
    assert main(["report", "--out", str(tmp_path / "nope")]) == 2
    assert capsys.readouterr().err.startswith("ioext: error:")
