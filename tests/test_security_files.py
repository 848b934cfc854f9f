"""Issue 23, files: reports, links, writes under faults, concurrent writers, signals, a tiny map.

Each test is a probe an attacker (or a full disk) would try, with files a user may be handed:
a run folder whose strings are HTML, whose files are links out of it, a platform whose meshes
lie elsewhere; a disk that fills up; two commands writing into one folder; SIGTERM to a
Monte-Carlo study. Every probe failed on the code before issue 23.
"""

from __future__ import annotations

import base64
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from _platform_files import bundled_text
from _processes import (
    alive,
    busy_children,
    cmdline,
    flock_holders,
    inside,
    live_pids,
    state,
    wait_for,
)
from _runs import PLAYBACK_READY, page_commands, synthetic_result

from ioext_pin import viz
from ioext_pin.cli import main
from ioext_pin.errors import ConfigError
from ioext_pin.outputs import OUTPUT_MARKER, prepare_output_dir, write_atomic
from ioext_pin.platforms.model import URDF_DIR, load_platform

SCRIPT = "<script>alert(1)</script>"
ATTRIBUTE = '"><img src=x onerror=alert(1)>'
PAYLOADS = (SCRIPT, ATTRIBUTE, "</style><script>alert(2)</script>", "'><svg onload=alert(3)>",
            "javascript:alert(4)", "<!--", "]]>", "{{ 7*7 }}")
SECRET = "SECRET-ioext-issue23-0xC0FFEE"


def _ioext(*argv: str, cwd: Path | None = None, fsize: int | None = None, timeout: float = 300,
           ) -> subprocess.CompletedProcess:
    """``python -m ioext_pin ARGV`` as a user runs it (another folder; ``fsize``: ``ulimit -f``
    in bytes)."""
    def limit() -> None:
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run([sys.executable, "-m", "ioext_pin", *argv], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, preexec_fn=limit)


def _one_line_error(proc: subprocess.CompletedProcess, code: int = 2) -> str:
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == code, (proc.returncode, proc.stderr[-2000:])
    assert err and err[-1].startswith("ioext: error:"), proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr
    return err[-1]


# ------------------------------------------------------------------ 1. stored XSS in the report

class _Markup(HTMLParser):
    """Every tag and attribute of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, list[tuple[str, str | None]]]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, attrs))

    def handle_data(self, data):
        self.text.append(data)


def _markup(page: str) -> _Markup:
    parser = _Markup()
    parser.feed(page)
    return parser


def _assert_inert(page: str) -> None:
    """No script, no event handler, no image but our data URIs, no javascript: link."""
    for payload in (SCRIPT, ATTRIBUTE, "<svg", "<img src=x"):
        assert payload not in page
    for tag, attrs in _markup(page).tags:
        assert tag not in ("script", "svg", "object", "embed"), tag
        for name, value in attrs:
            assert not name.startswith("on"), (tag, name, value)
            if name in ("src", "href"):
                assert not (value or "").lower().startswith("javascript"), (tag, value)
            if tag == "img" and name == "src":                # embedded, or a file beside
                assert re.fullmatch(r"data:image/png;base64,[\w+/=]+|[\w.-]+\.png",
                                    value or ""), value


def _png(path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGB", (8, 6), (10, 200, 30)).save(path)


def hostile_artifacts(out: Path, payload: str) -> Path:
    """A complete artifacts folder with ``payload`` in every string field of every artefact
    (values, keys, CSV cells and headers, the stage log) and in the numbers' places too."""
    out.mkdir(parents=True, exist_ok=True)
    p = payload
    (out / "check.json").write_text(json.dumps({
        "verdict": p, "samples": p, "seed": p, "platform": p, p: p,
        "condition1": {"holds": p}, "condition2": {"holds": True, "sigma_min": p, p: [p, 1]},
        "internal_A": {"sigma_min": p}}))
    _png(out / "maps" / "phi_theta.png")
    (out / "maps" / "closed_form.json").write_text(json.dumps({
        "det_gamma": p, "det_gamma_latex": p, "det_A": p, "det_A_latex": p, "singular_set": p,
        "undefined_set": p, "grid_max_rel_error": p, "grid_points_compared": p}))
    (out / "maps" / "worst_case.json").write_text(json.dumps({
        "metric": p, "value": p, "seed": p, "at_bounds": [p, p]}))
    _png(out / "mount" / "mount.png")
    (out / "mount" / "mount.json").write_text(json.dumps({
        "x": p, "y": p, "fail_fraction": p, "closed_form": p,
        "nominal": {"params": {p: p}, "worst_sigma_min": p}, "best": {"params": {p: 1.0}}}))
    _png(out / "verify" / "poles.png")
    (out / "verify" / "verify.json").write_text(json.dumps({
        "designed_poles": [[p, 1]], "match_error": p, "crosscheck_error": p,
        "robustness": {"mass_mismatch_boundary": {"searched": [p, p], "stable_over_range": p},
                       "mass_mismatch_boundary_extended": {"lower": p},
                       "inertia_mismatch": {"stable": p, "norms": [p]}},
        "loops": {"quad-io": {"plant_input_margins": {
            "channels": {p: {"phase_margin_deg": p}}, "input_sensitivity_peak": p}}}}))
    _png(out / "scenario1" / "scenario1_mass.png")
    (out / "scenario1" / "scenario1_robustness.json").write_text(json.dumps({
        "runs": p, "seed": p, "draw": p, "bounds": {"mass": p, "inertia": p},
        "table": {"mass/integral": {p: {"mean": p}}, "mass/no integral": {"vz": {"mean": p}}}}))
    _png(out / "scenario2" / "scenario2_comparison.png")
    (out / "scenario2" / "summary.json").write_text(json.dumps({
        "wall": [{"controller": p, "status": p, "peak_contact_force": p}],
        "force_task": [{"controller": "quad-io", "held": p, "force_setpoint": p,
                        "settling_time": p}]}))
    (out / "scenario2" / "errors.csv").write_text(f"{p},mean\n{p},{p}\nvx,0.1\n")
    (out / "logs").mkdir(exist_ok=True)
    (out / "logs" / "stages.json").write_text(json.dumps({"quick": p, "seed": p, "platform": p}))
    return out


@pytest.mark.parametrize("payload", PAYLOADS)
def test_strings_of_every_artefact_are_escaped(tmp_path, payload, capsys):
    out = hostile_artifacts(tmp_path / "run", payload)
    assert main(["report", str(out)]) == 0, capsys.readouterr().err
    page = (out / "report.html").read_text()
    _assert_inert(page)
    assert page.count("<script") == 0
    text = "".join(_markup(page).text)
    assert text.count(payload) >= 10                # shown as text, field after field


def _wrong_types(out: Path) -> None:
    """Artefacts of the wrong JSON types everywhere the report reads a field."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "check.json").write_text(json.dumps([1, 2, {"verdict": "proven"}]))
    (out / "maps").mkdir()
    (out / "maps" / "closed_form.json").write_text(json.dumps(["det_gamma", 3]))
    (out / "maps" / "worst_case.json").write_text(json.dumps({"metric": {"a": 1}, "value": [1],
                                                              "at_bounds": 7}))
    (out / "mount").mkdir()
    (out / "mount" / "mount.json").write_text(json.dumps({"nominal": [1], "best": "x",
                                                          "fail_fraction": "1"}))
    (out / "verify").mkdir()
    (out / "verify" / "verify.json").write_text(json.dumps({
        "robustness": {"mass_mismatch_boundary": {"searched": ["a", "b"]},
                       "mass_mismatch_boundary_extended": {"lower": "0.5"},
                       "inertia_mismatch": {"stable": True, "norms": ["x", 1]}},
        "loops": {"quad-io": {"plant_input_margins": {"channels": [1, 2]}}},
        "designed_poles": "none", "match_error": 10 ** 400}))
    (out / "scenario1").mkdir()
    (out / "scenario1" / "s.json").write_text(json.dumps({"table": {"mass/integral": [1, 2]},
                                                          "bounds": [1], "runs": {"n": 1}}))
    (out / "scenario2").mkdir()
    (out / "scenario2" / "a.json").write_text(json.dumps({"runs": 5, "force_task": "x"}))
    (out / "scenario2" / "b.json").write_text(json.dumps({"wall": {"controller": "quad-io"}}))
    (out / "scenario2" / "c.json").write_text("[" * 100000 + "]" * 100000)    # too deep
    (out / "scenario2" / "d.json").write_text("1" * 5000)                     # too many digits
    nested: object = "leaf"
    for _ in range(200):
        nested = {"k": [nested]}
    (out / "scenario2" / "e.json").write_text(json.dumps(nested))
    (out / "scenario2" / "f.csv").write_bytes(b"\xff\xfe,\x00\n")
    (out / "logs").mkdir()
    (out / "logs" / "stages.json").write_text(json.dumps(["quick"]))


def test_artefacts_of_the_wrong_types_are_rendered_not_a_crash(tmp_path):
    out = tmp_path / "run"
    _wrong_types(out)
    proc = _ioext("report", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    page = (out / "report.html").read_text()
    assert "check.json: expected a JSON object, found a list" in page
    assert "could not read c.json" in page and "could not read d.json" in page
    _markup(page)                                         # well-formed enough to parse


_TWO_TURNS = "() => new Promise((done) => setTimeout(() => setTimeout(done, 0), 0))"


def _settled(page) -> None:
    """Wait (after the load event: images decoded, frames loaded) until every playback on
    ``page`` or in its frames has built its scene from the run's labels, then two turns of
    each frame's event loop (the tasks those queued ran): what a payload needs to fire."""
    for frame in page.frames:
        if frame.url.endswith("playback.html"):
            frame.wait_for_function(PLAYBACK_READY, timeout=30_000)
    for frame in page.frames:
        frame.evaluate(_TWO_TURNS)


@pytest.mark.browser
def test_no_payload_fires_in_a_browser(browser, tmp_path):
    """Chromium opens the report of a folder with both payloads in every string field (and
    a playback whose run labels are payloads, in the report's iframe): no dialog opens."""
    payload = ATTRIBUTE + SCRIPT + "'><svg onload=alert(3)>"
    out = hostile_artifacts(tmp_path / "run", payload)
    result = synthetic_result(duration=2.0, rate=50.0)
    result.config["controller"] = result.config["scenario"] = payload
    run = result.save(out / "scenario2" / "hostile.npz")
    viz.write_playback_html([run], out / "playback.html")
    assert main(["report", str(out)]) == 0
    dialogs: list[str] = []
    context = browser.new_context()
    page = context.new_page()
    page.on("dialog", lambda dialog: (dialogs.append(dialog.message), dialog.dismiss()))
    context.route("http://**/*", lambda route: route.abort())
    context.route("https://**/*", lambda route: route.abort())
    try:
        report = out / "report.html"
        page.goto(report.as_uri(), wait_until="load")
        _settled(page)                               # images decoded, the iframe's playback built
        # the reading shows the payload as text (up to its "/script", shown as a path's name)
        assert payload.split("</")[0] in page.inner_text("#check")
        for html_file in sorted(set(out.rglob("*.html")) - {report}):     # the others, alone
            page.goto(html_file.as_uri(), wait_until="load")
            _settled(page)
    finally:
        context.close()
    assert dialogs == []


def test_analysis_pages_escape_closed_forms_read_from_the_cache(tmp_path):
    """The singularity-map page renders a closed form that may come from a planted cache
    entry: its strings are text."""
    from ioext_pin.gamma import pages

    class _Result:
        stem, x_name, y_name, metric = "phi_theta", "phi", "theta", "sigma_min"
        description, command = SCRIPT, ATTRIBUTE
        everywhere_singular, singular_reason, elapsed = True, SCRIPT, 0.1
        closed_form = {k: SCRIPT for k in ("det_gamma", "det_A", "singular_set",
                                           "undefined_set", "grid_max_rel_error",
                                           "grid_det_scale", "grid_points_compared")}
        closed_form["grid_points_where_zero"] = ATTRIBUTE

        def to_dict(self):
            return {"range_x": SCRIPT, "range_y": [1, 2], "resolution": 3, "fixed": {"a": SCRIPT}}

    import ioext_pin.gamma.pages as module

    original = module.map_statistics
    module.map_statistics = lambda r: {"Gamma": {"min": SCRIPT, "max": 1, "worst": ATTRIBUTE,
                                                 "undefined_fraction": 0.0,
                                                 "singular_fraction": 1.0,
                                                 "constant_reading": SCRIPT}}
    try:
        page = pages.map_html(_Result(), {"png": tmp_path / "a.png", "npz": tmp_path / "a.npz"})
    finally:
        module.map_statistics = original
    _assert_inert(page)


# ------------------------------------------------------------------ 2. links out of folders

@pytest.fixture
def secret(tmp_path) -> Path:
    """A file outside every folder the tool is given, holding a marker."""
    path = tmp_path / "elsewhere" / "secret.txt"
    path.parent.mkdir()
    path.write_text(f"name,value\n{SECRET},1\n")
    return path


def test_report_reads_no_file_through_a_link(tmp_path, secret):
    out = tmp_path / "run"
    (out / "scenario2").mkdir(parents=True)
    _png(out / "scenario2" / "own.png")                                   # the folder's own
    (out / "scenario2" / "errors.csv").symlink_to(secret)                 # a table
    (out / "scenario2" / "plot.png").symlink_to(secret)                   # a figure
    (out / "check.json").symlink_to(secret.parent / "check.json")
    (secret.parent / "check.json").write_text(json.dumps({"verdict": SECRET}))
    (secret.parent / "scenario1").mkdir()
    (secret.parent / "scenario1" / "mc.json").write_text(json.dumps({"seed": SECRET}))
    _png(secret.parent / "scenario1" / "a.png")
    (out / "scenario1").symlink_to(secret.parent / "scenario1")           # a whole folder
    (out / "playback.html").symlink_to(secret)
    (out / "scenario2" / "env.csv").symlink_to("/proc/self/environ")
    os.mkfifo(out / "scenario2" / "fifo.csv")                             # would block a read
    proc = _ioext("report", str(out), cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    page = (out / "report.html").read_text()
    encoded = base64.b64encode(secret.read_bytes()).decode()
    assert SECRET not in page and encoded not in page
    assert "PATH=" not in page and str(os.environ.get("HOME", "/root")) + "\x00" not in page
    assert "skipped scenario2/errors.csv: a link" in page
    assert "<iframe" not in page                                          # no linked playback


def test_report_replaces_a_linked_report_html_instead_of_writing_through(tmp_path, secret):
    out = tmp_path / "run"
    out.mkdir()
    (out / "check.json").write_text('{"verdict": "proven"}')       # a folder with results
    before = secret.read_text()
    (out / "report.html").symlink_to(secret)
    assert main(["report", str(out)]) == 0
    assert secret.read_text() == before
    assert not (out / "report.html").is_symlink() and "ioext-pin report" in (
        out / "report.html").read_text()


def test_a_linked_marker_is_not_written_through_nor_trusted(tmp_path, secret):
    before = secret.read_text()
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / OUTPUT_MARKER).symlink_to(secret)
    prepare_output_dir(folder)
    assert secret.read_text() == before
    assert (folder / OUTPUT_MARKER).is_file() and not (folder / OUTPUT_MARKER).is_symlink()
    # a folder of someone else's files with a marker that is a link: --force deletes nothing
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "thesis.tex").write_text("years of work")
    (theirs / OUTPUT_MARKER).symlink_to(folder / OUTPUT_MARKER)
    with pytest.raises(ConfigError, match="not written by ioext"):
        prepare_output_dir(theirs, force=True)
    assert (theirs / "thesis.tex").read_text() == "years of work"


def _platform_with_mesh(folder: Path, filename: str) -> Path:
    """A copy of the bundled tool-tip Quad-IO whose body mesh is ``filename``."""
    folder.mkdir(parents=True, exist_ok=True)
    urdf = (URDF_DIR / "quad_io_tool_tip.urdf").read_text()
    old = urdf.split('<mesh filename="', 1)[1].split('"', 1)[0]
    (folder / "robot.urdf").write_text(urdf.replace(old, filename))
    toml = bundled_text("quad_io_tool_tip").replace(
        str(URDF_DIR / "quad_io_tool_tip.urdf"), str(folder / "robot.urdf")).replace(
        'extends = "quad_io.toml"', f'extends = "{URDF_DIR / "quad_io.toml"}"')
    (folder / "robot.toml").write_text(toml)
    return folder / "robot.toml"


def _stl(path: Path, name: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"solid {name}\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                    "vertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid\n")
    return path


def _page_meshes(page: str) -> str:
    """Every string and byte string the page's scene objects carry (mesh data included)."""
    found: list[str] = []

    def walk(value: object) -> None:
        if isinstance(value, dict):
            for item in value.values():
                walk(item)
        elif isinstance(value, (list, tuple)):
            for item in value:
                walk(item)
        elif isinstance(value, (bytes, str)):
            found.append(value.decode("latin-1") if isinstance(value, bytes) else value)
        elif hasattr(value, "data"):                          # msgpack extension types
            walk(value.data)
    walk([c for c in page_commands(page) if c["type"] == "set_object"])
    return "\n".join(found)


@pytest.mark.parametrize("how", ["absolute", "file-uri", "dotdot", "link"])
def test_playback_embeds_no_mesh_from_outside_the_platform_folders(tmp_path, run_pair, how):
    outside = _stl(tmp_path / "elsewhere" / "secret.stl", SECRET)
    robot = tmp_path / "robot"
    robot.mkdir()
    filename = {"absolute": str(outside), "file-uri": outside.as_uri(),
                "dotdot": "../elsewhere/secret.stl", "link": "meshes/body.stl"}[how]
    if how == "link":
        (robot / "meshes").mkdir()
        (robot / "meshes" / "body.stl").symlink_to(outside)
    platform = load_platform(_platform_with_mesh(robot, filename))
    page, _ = viz.playback_html([viz.playback_run(run_pair[0])], [platform])
    assert SECRET not in _page_meshes(page)
    # ... while a mesh inside the URDF's folder is drawn
    _stl(robot / "meshes" / "own.stl", "OWN-MESH")
    platform = load_platform(_platform_with_mesh(robot, "meshes/own.stl"))
    page, _ = viz.playback_html([viz.playback_run(run_pair[0])], [platform])
    assert "OWN-MESH" in _page_meshes(page)


def test_playback_embeds_no_collada_texture_from_outside(tmp_path, run_pair):
    secret_png = tmp_path / "elsewhere" / "secret.png"
    secret_png.parent.mkdir()
    secret_png.write_bytes(b"\x89PNG" + SECRET.encode())
    robot = tmp_path / "robot"
    dae = (Path(load_platform().package_dirs[0]) / "example-robot-data" / "robots" /
           "hector_description" / "meshes" / "quadrotor" / "quadrotor_base.dae").read_text()
    images = ('<library_images><image id="t"><init_from>' + str(secret_png) +
              "</init_from></image></library_images>")
    robot.mkdir()
    (robot / "body.dae").write_text(dae.replace("<library_geometries>",
                                                images + "<library_geometries>", 1))
    platform = load_platform(_platform_with_mesh(robot, "body.dae"))
    page, _ = viz.playback_html([viz.playback_run(run_pair[0])], [platform])
    meshes = _page_meshes(page)
    assert base64.b64encode(secret_png.read_bytes()).decode() not in meshes
    assert "COLLADA" not in meshes                       # the mesh itself is refused (a box)


# ------------------------------------------------------------------ 3. results under faults

def _no_partial_results(folder: Path) -> None:
    """Every file in ``folder`` is complete (loads) and no temporary file is left."""
    from PIL import Image

    for path in folder.rglob("*"):
        assert ".tmp" not in path.name, path
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                [data[k] for k in data.files]
        elif path.suffix == ".png":
            with Image.open(path) as image:
                image.load()
        elif path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".html":
            assert path.read_text().rstrip().endswith("</html>"), path


def test_map_under_ulimit_f_is_one_line_and_leaves_no_truncated_file(tmp_path):
    out = tmp_path / "maps"
    proc = _ioext("map", "--x", "phi", "--y", "theta", "--res", "300", "--no-worst-case",
                  "--out", str(out), cwd=tmp_path, fsize=200_000)
    line = _one_line_error(proc)
    assert "no space left on" in line and "ulimit -f" in line, line
    _no_partial_results(out)


def test_play_html_under_ulimit_f(tmp_path, run_pair):
    target = tmp_path / "play.html"
    proc = _ioext("play", str(run_pair[0]), "--html", str(target), cwd=tmp_path,
                  fsize=300_000)
    line = _one_line_error(proc)
    assert "no space left on" in line and "bytes needed" in line, line
    assert not target.exists() and not list(tmp_path.glob(".*tmp*"))


def test_monte_carlo_run_files_under_ulimit_f(tmp_path):
    out = tmp_path / "mc"
    proc = _ioext("simulate", "scenario2", "--set", "duration=1", "--mc", "2", "--workers", "1",
                  "--out", str(out), cwd=tmp_path, fsize=20_000)
    line = _one_line_error(proc)
    assert "no space left on" in line, line
    _no_partial_results(out)


def test_write_atomic_on_a_full_disk_keeps_the_old_file(tmp_path):
    """A small tmpfs filled up (skipped where this user may not mount one)."""
    mount = tmp_path / "small"
    mount.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.strip()}")
    try:
        write_atomic(mount / "a.json", "\"old\"")
        with pytest.raises(ConfigError, match=r"no space left on .*a.json \(200000 bytes needed"):
            write_atomic(mount / "a.json", "x" * 200_000)
        assert (mount / "a.json").read_text() == "\"old\"" and os.listdir(mount) == ["a.json"]
        proc = _ioext("map", "--x", "phi", "--y", "theta", "--res", "300", "--no-worst-case",
                      "--out", str(mount / "maps"), cwd=tmp_path)
        assert "no space left on" in _one_line_error(proc)
        _no_partial_results(mount)
    finally:
        subprocess.run(["umount", str(mount)], check=False)


# ------------------------------------------------------------------ 4. concurrent writers

def test_a_second_command_into_a_folder_in_use_is_refused(tmp_path):
    out = tmp_path / "D"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from ioext_pin.outputs import "
         "prepare_output_dir; prepare_output_dir(sys.argv[1]); print('ready', flush=True); "
         "time.sleep(60)", str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "ready"
        proc = _ioext("map", "--x", "phi", "--y", "theta", "--res", "8", "--no-worst-case",
                      "--out", str(out), "--force", cwd=tmp_path)
        assert "another ioext command is writing into this folder" in _one_line_error(proc)
        assert sorted(os.listdir(out)) == [OUTPUT_MARKER]                  # nothing mixed in
    finally:
        holder.kill()
        holder.wait()
    proc = _ioext("map", "--x", "phi", "--y", "theta", "--res", "8", "--no-worst-case",
                  "--out", str(out), "--force", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


def _stopped_holding(proc: subprocess.Popen, folder: Path) -> bool:
    """Stop ``proc`` (SIGSTOP) at a moment it holds the lock of ``folder``: True, or False when
    it ended first. Once the folder exists, polls: stop, look at ``/proc/locks``, go on if it
    does not hold it yet."""
    wait_for(lambda: folder.exists() or proc.poll() is not None, 120, "the map's folder")
    while proc.poll() is None:
        proc.send_signal(signal.SIGSTOP)
        wait_for(lambda: state(proc.pid) in ("T", "Z", ""), 10, "the map stopped", 0.001)
        if proc.pid in flock_holders(folder):
            return True
        proc.send_signal(signal.SIGCONT)
        time.sleep(0.005)
    return False


def test_two_concurrent_maps_into_one_folder_one_is_refused(tmp_path):
    """Two maps into one folder: the second, run while the first holds the folder (the first
    stopped there, so that the overlap does not depend on the machine's load), is refused in
    one line; the first then completes."""
    out = tmp_path / "D"
    argv = [sys.executable, "-m", "ioext_pin", "map", "--x", "phi", "--y", "theta", "--res",
            "150", "--no-worst-case", "--out", str(out), "--force"]
    for _ in range(5):                                 # the first may end before it is caught
        first = subprocess.Popen(argv + ["--seed", "1"], stderr=subprocess.PIPE,
                                 stdout=subprocess.DEVNULL, text=True, cwd=tmp_path)
        try:
            if _stopped_holding(first, out):
                second = subprocess.run(argv + ["--seed", "2"], stderr=subprocess.PIPE,
                                        stdout=subprocess.DEVNULL, text=True, cwd=tmp_path,
                                        timeout=300)
                break
        finally:
            first.send_signal(signal.SIGCONT)
        first.wait(timeout=300)
        shutil.rmtree(out, ignore_errors=True)
    else:
        pytest.fail("the first map never held its folder when looked at")
    assert first.wait(timeout=300) == 0, first.stderr.read()
    assert second.returncode == 2, second.stderr
    assert "another ioext command" in _one_line_error(second)


def test_the_lock_is_released_after_each_in_process_command(tmp_path):
    from ioext_pin import outputs

    out = tmp_path / "D"
    held = outputs.held_output_locks()           # other tests' direct prepare_output_dir calls
    assert main(["map", "--x", "phi", "--y", "theta", "--res", "6", "--no-worst-case",
                 "--out", str(out)]) == 0
    assert outputs.held_output_locks() == held
    proc = _ioext("map", "--x", "phi", "--y", "theta", "--res", "6", "--no-worst-case",
                  "--out", str(out), "--force", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr


# ------------------------------------------------------------------ 5. SIGTERM / SIGHUP on --mc

def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


@pytest.mark.parametrize("signum, code", [                # one handler for both signals
    (signal.SIGTERM, 143), pytest.param(signal.SIGHUP, 129, marks=pytest.mark.slow)])
def test_termination_stops_the_workers_and_writes_nothing_after(tmp_path, signum, code):
    out = tmp_path / "D"
    proc = subprocess.Popen(
        [sys.executable, "-m", "ioext_pin", "simulate", "scenario1", "--mc", "20", "--set",
         "duration=2000", "--workers", "2", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        env={**os.environ, "IOEXT_PROGRESS": "1"})      # the bar on a pipe: the runs started
    try:
        started = ""
        while "runs:" not in started and proc.poll() is None:
            started += proc.stderr.read(1)
        workers = busy_children(proc.pid, 2)       # the workers are busy flying
        assert len(workers) >= 2, workers
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    err = started + err
    assert proc.returncode == code, err
    assert "Traceback" not in err and "interrupted after" in err
    deadline = time.monotonic() + 2.0               # the workers end within 2 s of the study
    while any(alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [w for w in workers if alive(w)], "workers outlived the study"
    # nothing can write into --out afterwards: no process of the study is left (the forks of
    # the study run in tmp_path or name it), and nothing was written meanwhile
    before = _snapshot(out)
    left = [p for p in live_pids() if p != os.getpid() and inside(p, tmp_path)]
    assert left == [], [cmdline(p) for p in left]
    time.sleep(0.2)
    assert _snapshot(out) == before
    summary = json.loads((out / "summary.json").read_text())
    assert summary["partial"] is True and summary["runs_requested"] == 20
    shutil.rmtree(out)


# ------------------------------------------------------------------ 6. a map smaller than the box

def test_a_map_much_smaller_than_the_envelope_box_finishes(tmp_path):
    proc = _ioext("map", "--x", "phi", "--y", "theta", "--range-x", "0:1e-5", "--res", "20",
                  "--no-worst-case", "--out", str(tmp_path / "m"), cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    _no_partial_results(tmp_path / "m")


def test_box_edges_are_clipped_to_the_panel():
    from ioext_pin.gamma.raster import box_edges

    box = ((-0.5, 0.5), (-0.4, 0.4))
    assert box_edges(box, (0.0, 1e-5), (0.0, 1e-5)) == []            # no edge on the panel
    assert box_edges(box, (0.0, 1e-5), (-1.0, 1.0)) == [((0.0, -0.4), (1e-5, -0.4)),
                                                        ((0.0, 0.4), (1e-5, 0.4))]
    inside = box_edges(box, (-1.0, 1.0), (-1.0, 1.0))                 # the whole box
    assert sorted(inside) == sorted([((-0.5, -0.4), (0.5, -0.4)), ((-0.5, 0.4), (0.5, 0.4)),
                                     ((-0.5, -0.4), (-0.5, 0.4)), ((0.5, -0.4), (0.5, 0.4))])
    assert box_edges(box, (0.0, 1.0), (-1.0, 0.0)) == [((0.0, -0.4), (0.5, -0.4)),
                                                       ((0.5, -0.4), (0.5, 0.0))]
