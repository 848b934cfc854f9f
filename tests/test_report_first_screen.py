"""The report cannot mislead: its first screen says what failed (red, first), every stage's
status, Theorem 1's proof status, the paper's headline result and how quick the run was; the
numbers it quotes say where they come from. Each test parses the generated HTML (stdlib
``html.parser``) as a reader would see it."""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import pytest

from ioext_pin import pipeline, report
from ioext_pin.formatting import format_decibel, format_value
from ioext_pin.report.summary import paper_headline, proof_reading, quick_note


class _Page(HTMLParser):
    """Text and classes of the elements carrying an ``id``, and the text of the whole page."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: dict[str, dict[str, object]] = {}
        self.order: list[str] = []
        self.open: list[tuple[str, str | None]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        found = dict(attrs)
        if tag in ("br", "img", "meta", "input"):
            return
        key = found.get("id")
        if key:
            self.ids[key] = {"tag": tag, "cls": (found.get("class") or "").split(), "text": ""}
            self.order.append(key)
        self.open.append((tag, key))

    def handle_endtag(self, tag: str) -> None:
        while self.open:
            name, _ = self.open.pop()
            if name == tag:
                break

    def handle_data(self, data: str) -> None:
        self.text.append(data)
        for _, key in self.open:
            if key:
                self.ids[key]["text"] = str(self.ids[key]["text"]) + data


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text())
    return page


def _write(path: Path, data: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, allow_nan=False))


def _failing_folder(out: Path) -> Path:
    """A demo folder of a singular design: check violated at a state, verify failed, a study
    error, the other stages passed."""
    _write(out / "check.json", {
        "verdict": "violated", "samples": 200, "seed": 0,
        "condition1": {"holds": True},
        "condition2": {"holds": False, "sigma_min": 0.0, "status": "violated",
                       "proof": {"status": "violated", "boxes": 1,
                                 "counterexample": {"state": {"phi": 0.0, "f3": 17.658},
                                                    "sigma_min": 0.0}}},
        "internal_A": {"status": "proven", "bound": 0.25, "proof": {"boxes": 40}}})
    stages = {s.key: {"command": s.command(".", True), "exit": 0, "seconds": 1.0,
                      "status": "passed", "reasons": []} for s in pipeline.STAGES}
    stages["check"] |= {"exit": 1, "status": "failed",
                        "reasons": ["Gamma singular at the hover trim: phi 0, f3 17.66"]}
    stages["verify"] |= {"exit": 1, "status": "failed", "reasons": ["singular at hover"]}
    stages["playback"] |= {"exit": 2, "status": "error",
                           "reasons": ["a run needs two samples", "after stage scenario2 failed"]}
    failures = [{"stage": k, "status": e["status"], "reasons": e["reasons"]}
                for k, e in stages.items() if e["status"] != "passed"]
    _write(out / report.STAGE_LOG, {"quick": True, "failed": True, "failures": failures,
                                    "stages": stages})
    return out


def test_a_failing_demo_says_so_first_in_red_with_every_stage(tmp_path):
    page = _parse(report.build_report(_failing_folder(tmp_path)))
    assert page.order.index("failures") < page.order.index("theorem") < page.order.index(
        "stages") < page.order.index("facts")           # the failure opens the page
    failures = page.ids["failures"]
    assert "alarm" in failures["cls"] and "FAILED: 3" in str(failures["text"])
    for stage, reason in (("check", "singular at the hover trim"), ("verify", "singular at hover"),
                          ("playback", "a run needs two samples")):
        assert f"stage {stage}" in str(failures["text"]) and reason in str(failures["text"])
    theorem = page.ids["theorem"]
    assert "bad" in theorem["cls"]
    assert "violated at f3 = 17.7 (every other state 0)" in str(theorem["text"])
    rows = str(page.ids["stages"]["text"])
    for stage in pipeline.STAGES[:-1]:                 # every stage's status is visible
        assert stage.key in rows
    assert rows.count("passed") == len(pipeline.STAGES) - 4 and "error" in rows


def test_theorem_is_green_only_when_proven_and_quotes_the_bound(tmp_path):
    _write(tmp_path / "check.json", {
        "verdict": "proven", "condition1": {"holds": True},
        "condition2": {"status": "proven", "bound": 0.00040307, "sigma_min": 0.0156,
                       "proof": {"status": "proven", "boxes": 1234}},
        "internal_A": {"status": "proven", "bound": 0.25, "proof": {"boxes": 40}}})
    _write(tmp_path / "maps" / "worst_case.json", {"metric": "sigma_min", "value": 0.0149})
    page = _parse(report.build_report(tmp_path))
    theorem = page.ids["theorem"]
    assert "good" in theorem["cls"] and "σ_min(Γ) ≥ 0.000403" in str(theorem["text"])
    assert "failures" not in page.ids                   # nothing failed: no banner
    text = "".join(page.text)
    section = text[text.index("Singularity maps"):]
    assert "σ_min(Γ) ≥ 0.000403 for every state of the envelope: proven" in section
    assert "a sample, not a bound" in section           # the map's own minimum is labelled
    assert "min σ(Γ) over the envelope" not in text     # the old sampled headline is gone
    # a sampled check alone (check --no-prove) is undecided: red like check's exit 1, never
    # green, and says it is a sample
    _write(tmp_path / "check.json", {"verdict": "undecided", "method": "samples",
                                     "condition2": {"sigma_min": 0.0156, "status": "unproven"}})
    theorem = _parse(report.build_report(tmp_path)).ids["theorem"]
    assert "bad" in theorem["cls"] and "a sample, not a bound" in str(theorem["text"])
    assert "Theorem 1: undecided" in str(theorem["text"])


@pytest.mark.parametrize("status, words", [
    ("undecided", "50 % of the envelope left open when the proof's budget ran out"),
    ("violated", "violated at theta = 1"),
])
def test_proof_reading_names_what_is_open_or_where_it_fails(status, words):
    entry = {"status": status, "proof": {"status": status, "open_fraction": 0.5,
                                         "smallest_sigma_min_seen": 0.05,
                                         "counterexample": {"state": {"theta": 1.0, "px": 0.0},
                                                            "sigma_min": 1e-12}}}
    assert words in proof_reading("Γ", entry)
    assert "proven" not in proof_reading("Γ", entry).replace("not proven", "")


def test_a_quick_run_says_so_on_the_page_and_beside_each_study_number(tmp_path):
    stages = {s.key: {"command": s.command(".", True), "status": "passed"}
              for s in pipeline.STAGES}
    _write(tmp_path / report.STAGE_LOG, {"quick": True, "stages": stages})
    _write(tmp_path / "scenario1" / "scenario1_robustness.json", {
        "seed": 0, "runs": 2, "bounds": {"mass": 0.1, "inertia": 0.3},
        "statuses": {"mass/integral": {"completed": 2}, "mass/no integral": {"completed": 1,
                                                                             "diverged": 1}},
        "table": {"mass/integral": {"vz": {"mean": 0.187}},
                  "mass/no integral": {"vz": {"mean": 0.586}}}})
    page = _parse(report.build_report(tmp_path))
    quick = str(page.ids["quick"]["text"])
    assert "QUICK RUN" in quick and "Scenario 1 2 runs per case × 6 s" in quick
    assert "Scenario 2 5 seeds per variant × 12 s" in quick
    facts = str(page.ids["facts"]["text"])
    assert "(QUICK run: 2 runs per case × 6 s)" in facts
    assert "from 2 of 2 / 1 of 2 completed runs" in facts   # a diverged run is named
    assert quick_note({"quick": False}) is None


def _seed_rows(quad: list[str], quad_io: list[str]) -> dict[str, object]:
    rows = [{"controller": "quad", "status": s, "t_end": 10.0} for s in quad]
    rows += [{"controller": "quad-io", "status": s, "t_end": 40.0} for s in quad_io]
    return {"seeds": len(quad), "rows": rows}


def test_the_papers_headline_result_is_in_the_summary(tmp_path):
    _write(tmp_path / "scenario2" / "scenario2.json", {
        "wall": [{"controller": "quad-io", "status": "completed", "peak_contact_force": 12.0}],
        "seed_study": _seed_rows(["diverged at t = 9 s: non-finite state"] * 4,
                                 ["completed"] * 4)})
    page = _parse(report.build_report(tmp_path))
    headline = page.ids["headline"]
    assert "good" in headline["cls"]
    assert "Quad lost the wall (diverged or stopped) in 4 of 4 runs" in str(headline["text"])
    assert "Quad-IO completed 4 of 4" in str(headline["text"]) and "40 s each" in str(
        headline["text"])
    # a Quad that merely had not diverged yet when a short run ended is said to be one
    text, cls = paper_headline(_seed_rows(["completed", "diverged at t = 3 s"],
                                          ["completed", "infeasible: rotor aux_y"]))
    assert cls == "bad" and "had not diverged when they stopped" in text
    assert "1 infeasible" in text and "NOT the paper's result" in text


def test_mount_study_quotes_the_failing_set_and_the_optimisers_best(tmp_path):
    _write(tmp_path / "mount" / "mount.json", {
        "x": "aux_y.azimuth", "y": "aux_y.elevation", "fail_fraction": 0.19,
        "failing_set": "Condition 2 fails iff the thrust axes a1, a2 and body z (e3) are coplanar",
        "nominal_distance_deg": 90.0,
        "best_note": "the nominal mounting: the worst-case search rates no optimised mounting "
                     "above it",
        "nominal": {"params": {"aux_y.azimuth": 90.0}, "worst_sigma_min": 0.0149},
        "best": {"params": {"aux_y.azimuth": 90.0}, "worst_sigma_min": 0.0149}})
    text = "".join(_parse(report.build_report(tmp_path)).text)
    assert "fails iff the thrust axes a1, a2 and body z (e3) are coplanar" in text
    assert "distance from the failing set" in text and "90°" in text
    assert "rates no optimised mounting above it" in text
    assert "19 %" not in text and "fraction of mounts" not in text


def test_formulas_keep_their_slashes_and_only_path_fields_are_rewritten(tmp_path):
    formula = "numpy.cos(phi)/numpy.cos(theta) + a/b"
    _write(tmp_path / "maps" / "closed_form.json", {
        "det_gamma": formula, "numpy": formula, "singular_set": "x/y = 1",
        "file": "/home/someone/robots/my.toml"})
    page = report.build_report(tmp_path).read_text()
    assert "numpy.cos(phi)/numpy.cos(theta) + a/b" in page
    assert "numpy.cos(phi)numpy.cos(theta)" not in page and "x/y = 1" in page
    assert "my.toml" in page and "/home/someone" not in page


def test_margin_channels_are_named_and_the_sensitivity_peak_is_in_db(tmp_path):
    _write(tmp_path / "check.json", {"verdict": "proven",
                                     "inputs": ["snap_x", "snap_y", "snap_z", "yaw_acc",
                                                "d2f1", "d2f2"]})
    channels = {f"v1_{n}": {"phase_margin_deg": 70.0 + i, "gain_margin_db": None}
                for i, n in enumerate(("vx", "vy", "vz", "psi"))}
    channels |= {"u2_1": {"phase_margin_deg": 68.9, "gain_margin_db": -14.0},
                 "u2_2": {"phase_margin_deg": 81.0, "gain_margin_db": None}}
    _write(tmp_path / "verify" / "verify.json", {"loops": {"quad-io": {"plant_input_margins": {
        "channels": channels, "input_sensitivity_peak": 508.8}}}})
    text = "".join(_parse(report.build_report(tmp_path)).text)
    for name in ("d²f3 (v1_vx)", "τx (v1_vy)", "τy (v1_vz)", "τz (v1_psi)", "d2f1 (u2_1)"):
        assert name in text
    assert "68.9° at d2f1 (u2_1)" in text and "gain margin -14 dB" in text
    assert "54.1 dB" in text and "mixes units" in text   # 20 log10(508.8), with its reading
    assert "input sensitivity peak (hover)" not in text   # the bare number is gone
    assert format_decibel(1.0) == "0 dB" and format_value(False) == "no"
    assert format_decibel(0.9999919) == "0 dB" and format_decibel(0.0) == "-inf dB"
    _write(tmp_path / "verify" / "verify.json", {"loops": {"quad-io": {"plant_input_margins": {
        "channels": channels, "input_sensitivity_peak": 508.8,
        "input_sensitivity_peak_scaled": 1.0}}}})
    text = "".join(_parse(report.build_report(tmp_path)).text)
    assert "input sensitivity peak (hover, inputs scaled)0 dB" in text.replace("\n", "")
    assert "unscaled 54.1 dB, a units artefact" in text


def test_a_report_sent_alone_says_which_folder_to_send(tmp_path):
    (tmp_path / "blob.bin").write_bytes(b"x" * 2_500_000)
    page = _parse(report.build_report(tmp_path))
    alone = str(page.ids["alone"]["text"])
    assert "send the whole folder, not report.html alone" in alone
    assert tmp_path.name in alone and "2.5 MB" in alone


def _strict(text: str) -> object:
    """JSON as a strict parser reads it: NaN / Infinity refused."""
    def refuse(name: str) -> object:
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


def test_a_stage_that_cannot_run_still_leaves_a_report_with_every_stage(tmp_path, monkeypatch,
                                                                         capsys):
    """An internal error (exit 3) in one stage: the demo starts no further stage, writes the
    report anyway (its banner names the stage), and its JSON parses strictly."""
    import argparse

    from ioext_pin.commands import demo

    def broken_main(argv):
        if argv[0] == "report":
            from ioext_pin.cli import _run_command

            return _run_command(argv)
        print("ioext: internal error: boom", file=__import__("sys").stderr)
        return 3 if argv[0] == "check" else 0

    monkeypatch.setattr("ioext_pin.cli.main", broken_main)
    out = tmp_path / "demo"
    from ioext_pin import cli

    assert demo.run(argparse.Namespace(_main=lambda argv: cli.main(argv), out=str(out), quick=True,
                                   platform=None, jobs=1)) == 3
    log = _strict((out / report.STAGE_LOG).read_text())
    assert isinstance(log, dict) and set(log["stages"]) == {"platform", "check", "report"}
    page = _parse(out / "report.html")
    banner = str(page.ids["failures"]["text"])
    assert "stage check error: internal error: boom" in banner
    rows = str(page.ids["stages"]["text"])
    assert "not run" in rows and "maps" in rows               # the stages it never started
    assert "demo stage 'check' failed (exit 3)" in capsys.readouterr().err


def test_hostile_stage_reasons_and_statuses_are_text(tmp_path):
    """A demo log from someone else: its reasons reach the first screen as text, never markup."""
    hostile = '<script>alert(1)</script><img src=x onerror=alert(2)>'
    _write(tmp_path / report.STAGE_LOG, {
        "quick": False, "failures": [{"stage": hostile, "status": "failed", "reasons": [hostile]}],
        "stages": {"check": {"status": hostile, "exit": 1, "reasons": [hostile]}}})
    page = report.build_report(tmp_path).read_text()
    assert "<script>" not in page and "<img src=x" not in page
    parsed = _parse(tmp_path / "report.html")
    assert hostile in str(parsed.ids["failures"]["text"])
    assert hostile in str(parsed.ids["stages"]["text"])
