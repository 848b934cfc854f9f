"""The one-page report: built from an artifact folder, degrading gracefully when parts are
missing."""

from __future__ import annotations

import html
import json
import re

import matplotlib
import pytest
from _runs import synthetic_result

from ioext_pin import pipeline, report, viz
from ioext_pin.cli import main
from ioext_pin.errors import ConfigError
from ioext_pin.studies.figures import plot_run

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
    return build_artifacts(tmp_path_factory.mktemp("demo"), run_pair)


def build_artifacts(out, run_pair):
    """Write a complete output folder into ``out`` (see :func:`artifacts`)."""
    import contextlib
    import io

    out.mkdir(parents=True, exist_ok=True)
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
         "match_error": 3e-12, "unobservable_modes": [],
         "robustness": {"mass_mismatch_boundary": 0.8},
         "loops": {"quad-io": {"plant_input_margins": {
             "channels": {"v1_vx": {"phase_margin_deg": 68.934},
                          "u2_1": {"phase_margin_deg": 81.9}},
             "input_sensitivity_peak": 508.8}}}}))
    _png(out / "verify" / "poles.png", "poles")
    _png(out / "scenario1" / "errors.png", "Lissajous errors")
    (out / "scenario1" / "mc.json").write_text(json.dumps({"seed": 7, "mc": 10}))
    result = synthetic_result()
    result.save(out / "scenario2" / "quad_io.npz")
    plot_run(result, out / "scenario2" / "quad_io.png")
    (out / "scenario2" / "summary.json").write_text(json.dumps({"runs": [result.summary()]}))
    (out / "scenario2" / "errors.csv").write_text("output,mean\nvx,0.01\nvy,0.02\n")
    viz.write_playback_html(run_pair, out / "playback.html")
    return out


def test_empty_folder_is_refused_and_a_demo_folder_lists_every_part(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2                    # a typo or the wrong folder
    err = capsys.readouterr().err
    assert err.startswith("ioext: error:") and "no ioext results here" in err
    assert not (tmp_path / "report.html").exists()
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "stages.json").write_text(json.dumps({"quick": False, "stages": {}}))
    assert main(["report", str(tmp_path)]) == 0                    # a demo ran here
    page = (tmp_path / "report.html").read_text()
    assert page.count('class="missing"') == len(report.SECTIONS)
    for section in report.SECTIONS:
        assert html.escape(section.command(".")) in page
    printed = capsys.readouterr().out
    assert str((tmp_path / "report.html").resolve()) in printed
    assert printed.count("missing:") == len(report.SECTIONS)


def test_complete_folder(artifacts):
    page = report.build_report(artifacts).read_text()
    assert 'class="missing"' not in page and "all parts present" in page
    check = json.loads((artifacts / "check.json").read_text())
    assert f"Theorem 1: {check['verdict']}" in page
    pngs = sorted(artifacts.rglob("*.png"))
    assert page.count("<figure>") == len(pngs) == 5
    assert page.count('class="thumbs"') == 1
    closed = json.loads((artifacts / "maps" / "closed_form.json").read_text())
    assert html.escape(closed["det_gamma"]) in page                 # closed form shown
    assert 'class="math"' in page                                   # ... and its LaTeX rendered
    assert closed["det_gamma_latex"] not in page.split('alt="')[0]
    assert "-2 ± 1.5j" in page                                      # poles as a ± bj
    assert "<td>68.9° at v1_vx</td>" in page                         # margins in the summary
    assert "Peak of the input sensitivity 54.1 dB" in page           # in dB, with its reading
    assert '<iframe class="playback" src="playback.html"' in page
    assert "<td>vy</td><td>0.02</td>" in page                       # CSV table
    assert "quad-io: completed" in page                             # simulate --json runs
    assert 'href="scenario2/quad_io.npz"' in page
    for section in report.SECTIONS:                                 # every part says how to redo it
        assert f"<code>{html.escape(section.command('.'))}</code>" in page
    assert str(artifacts.resolve()) not in page and str(artifacts) not in page
    head = page[page.index("</style>"):page.index("<figure>")]       # before the first figure
    head = re.sub(r"<details>.*?</details>", "", head, flags=re.S)  # collapsed data only
    assert "{" not in head and "<table><tr>" not in head
    sections = [page.index(f'id="{s.key}"') for s in report.SECTIONS]
    assert sections == sorted(sections)


def test_sections_lead_with_figures_in_a_meaningful_order(tmp_path):
    for name in ("scenario1_inertia", "scenario1_mass"):
        _png(tmp_path / "scenario1" / f"{name}.png", name)
    (tmp_path / "scenario1" / "scenario1_robustness.json").write_text(json.dumps(
        {"seed": 3, "runs": 2, "bounds": {"mass": 0.1, "inertia": 0.3},
         "table": {"mass/integral": {"vz": {"mean": 0.123456}},
                   "mass/no integral": {"vz": {"mean": 0.5}}}}))
    page = report.build_report(tmp_path).read_text()
    section = page[page.index('id="scenario1"'):page.index('id="scenario2"')]
    assert section.index("scenario1_mass.png") < section.index("scenario1_inertia.png")
    assert section.index("<figure>") < section.index('class="reading"') < section.index("<details>")
    assert "seed 3" in section and "0.123 / 0.5 m/s" in page        # rounded, with units


def test_regenerate_lines_show_the_arguments_the_demo_used(tmp_path):
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "stages.json").write_text(json.dumps({"quick": True, "stages": {}}))
    page = report.build_report(tmp_path).read_text()
    quick = pipeline.stage("scenario1").command(".", quick=True)
    assert "--set duration=6" in quick and html.escape(quick) in page
    (tmp_path / "logs" / "stages.json").write_text(json.dumps({"quick": False, "stages": {}}))
    page = report.build_report(tmp_path).read_text()
    assert "duration=6" not in page


def test_numbers_are_rounded_and_complex_numbers_read_a_plus_minus_bj():
    assert report.format_number(1.2722218725854067e-14) == "0"      # rounding noise
    assert report.format_number(0.44444444444444403) == "0.444"
    assert report.format_number(1.5987e-14, "match_error") == "1.6e-14"   # the result itself
    assert report.format_complex([[-12.42, 0.0]]) == "-12.4"
    assert report.format_complex([[-2.0, 1.5], [-2.0, -1.5], [-1.0, 0.0]]) == "-2 ± 1.5j, -1"
    # a repeated pole split numerically is one pole of multiplicity 2, not a spread
    assert report.format_complex([[-2.0000001, 3e-6], [-1.9999999, -3e-6]]) == "-2 (×2)"


def test_paths_outside_the_folder_show_by_name(tmp_path):
    (tmp_path / "check.json").write_text(json.dumps(
        {"verdict": "proven", "platform": "/home/someone/robots/my.toml",
         "out": f"{tmp_path.resolve()}/maps"}))
    page = report.build_report(tmp_path).read_text()
    assert "my.toml" in page and "/home/someone" not in page
    assert str(tmp_path.resolve()) not in page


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
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert capsys.readouterr().err.startswith("ioext: error:")


def test_report_json_and_seeded_regenerate_lines(tmp_path, capsys):
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "stages.json").write_text(json.dumps({"quick": False, "seed": 7}))
    assert main(["report", str(tmp_path), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["report"] == str((tmp_path / "report.html").resolve())
    assert [m["section"] for m in printed["missing"]] == [s.key for s in report.SECTIONS]
    page = (tmp_path / "report.html").read_text()
    assert html.escape(pipeline.stage("verify").command(".", seed=7)) in page
    assert "ioext verify --out ./verify --force --seed 7" in page
    assert "ioext play" in page and "play ./scenario2/scenario2_quad.npz" in page
    assert "--seed 7" not in pipeline.stage("playback").command(".", seed=7)   # not seeded


def test_report_of_the_current_folder_and_written_elsewhere(artifacts, tmp_path, monkeypatch,
                                                            capsys):
    """``ioext report`` reads the current folder by default; ``--out OTHER`` puts report.html
    there, every link still reaching its file (relative, from OTHER), and its own regenerate line
    says where."""
    from urllib.parse import unquote

    monkeypatch.chdir(artifacts)
    assert main(["report"]) == 0
    assert (artifacts / "report.html").is_file()
    other = tmp_path / "reports" / "today"
    assert main(["report", str(artifacts), "--out", str(other)]) == 0
    page = (other / "report.html").read_text()
    links = re.findall(r'(?:href|src)="([^"#][^"]*)"', page)
    files = [unquote(html.unescape(link)) for link in links if not link.startswith("data:")]
    assert files and "playback.html" not in files                  # not from the same folder
    for link in files:
        assert not link.startswith("/") and (other / link).resolve().is_file(), link
    assert "regenerate this page (from the artifacts folder" in page
    assert main(["report", str(artifacts), "--out", str(other)]) == 2   # the output policy
    assert "--force" in capsys.readouterr().err
    assert main(["report", str(artifacts), "--out", str(other), "--force"]) == 0
