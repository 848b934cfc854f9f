"""The exported playback in a real browser (headless Chromium, software WebGL, network blocked)."""

from __future__ import annotations

import io
import json

import numpy as np
import pinocchio as pin
import pytest
from _runs import PLAYBACK_READY, page_clips, write_arm_run

from ioext_pin import viz

pytestmark = pytest.mark.browser

_MATRICES = """([time, paths]) => {
  viewer.animator.seek(time);
  viewer.scene.updateMatrixWorld(true);
  const find = (p) => viewer.scene_tree.find(p.split("/").filter((s) => s.length)).object;
  return paths.map((p) => Array.from(find(p).matrixWorld.elements));
}"""


@pytest.fixture(scope="module")
def exported(run_pair, tmp_path_factory):
    path, layout = viz.write_playback_html(run_pair, tmp_path_factory.mktemp("html") / "play.html")
    return path, layout, [viz.playback_run(r) for r in run_pair]


@pytest.fixture(scope="module")
def page(browser, exported):
    """The exported file opened from disk with every http(s) request blocked and recorded."""
    context = browser.new_context(viewport={"width": 800, "height": 500})
    page = context.new_page()
    page.requests, page.errors = [], []
    page.on("request", lambda request: page.requests.append(request.url))
    page.on("pageerror", lambda error: page.errors.append(str(error)))
    context.route("http://**/*", lambda route: route.abort())
    context.route("https://**/*", lambda route: route.abort())
    page.goto(exported[0].as_uri())
    page.wait_for_function(PLAYBACK_READY, timeout=30_000)
    page.evaluate("viewer.animator.pause()")
    yield page
    context.close()


def _pose(matrix: list[float]) -> np.ndarray:
    return np.array(matrix).reshape(4, 4).T      # three.js stores column-major


def test_loads_offline_without_errors(page, exported):
    assert page.errors == []
    assert page.requests == [exported[0].as_uri()]        # the file itself, nothing else
    clips = page_clips(exported[0].read_text())
    assert page.evaluate("viewer.animator.actions.length") == len(clips)


def test_duration_equals_the_run(page, exported):
    _, layout, runs = exported
    assert page.evaluate("viewer.animator.duration") == pytest.approx(
        max(r.duration for r in runs), abs=1e-5)


def test_seeking_puts_the_airframe_at_the_saved_pose(page, exported):
    _, layout, runs = exported
    for entry, run in zip(layout.runs, runs):
        keys = entry["key_samples"]
        for k in (1, len(keys) // 3, 2 * len(keys) // 3, len(keys) - 2):
            # keyframe times are float32 in three.js: seek to the stored value exactly
            time = float(np.float32(entry["key_times"][k]))
            root, airframe = page.evaluate(_MATRICES, [time, ["/meshcat", entry["airframe"]]])
            pose = np.linalg.inv(_pose(root)) @ _pose(airframe)     # in the /meshcat frame
            sample = keys[k]
            expected = np.eye(4)
            expected[:3, :3] = pin.rpy.rpyToMatrix(run.rpy[sample])
            expected[:3, 3] = run.position[sample] + entry["offset"]
            assert np.abs(pose - expected).max() < 1e-6, (entry["label"], time)


def test_contact_arrow_points_along_the_force(page, exported):
    _, layout, runs = exported
    entry, run = layout.runs[0], runs[0]
    keys = np.array(entry["key_samples"])
    k = int(np.argmax(np.linalg.norm(run.contact_force[keys], axis=1)))
    base = entry["airframe"].removesuffix("/airframe")
    root, arrow, head = page.evaluate(_MATRICES, [float(np.float32(entry["key_times"][k])),
                                                  ["/meshcat", base + "/contact",
                                                   base + "/contact/head"]])
    tail = np.linalg.inv(_pose(root)) @ _pose(arrow)
    tip = np.linalg.inv(_pose(root)) @ _pose(head)
    force = run.contact_force[keys[k]]
    assert np.allclose(tail[:3, 3], run.tip[keys[k]] + entry["offset"], atol=1e-5)
    assert np.allclose(tip[:3, 3] - tail[:3, 3], force * layout.arrow_scale, atol=1e-5)


def test_screenshots_differ_and_are_not_blank(page, exported):
    from PIL import Image, ImageChops

    _, layout, _ = exported
    shots = []
    for time in (0.5, 0.8 * layout.duration):
        page.evaluate("(t) => { viewer.animator.seek(t); viewer.render(); }", time)
        shots.append(Image.open(io.BytesIO(page.screenshot())).convert("RGB"))
    for shot in shots:
        pixels = np.asarray(shot, dtype=float)
        assert pixels.std() > 10.0                       # not a flat colour
        assert len(set(map(tuple, pixels.reshape(-1, 3)[::97].astype(int)))) > 50
    difference = np.asarray(ImageChops.difference(*shots), dtype=float)
    assert (difference.max(axis=2) > 30).mean() > 0.01  # more than 1 % of the pixels changed


def test_live_viewer_in_the_browser(browser, run_pair):
    """The loopback server feeds a browser the same animated scene (only 127.0.0.1 allowed)."""
    context = browser.new_context()
    page = context.new_page()
    errors, foreign = [], []
    page.on("pageerror", lambda error: errors.append(str(error)))

    def gate(route):
        if route.request.url.startswith(("http://127.0.0.1:", "ws://127.0.0.1:")):
            route.continue_()
        else:
            foreign.append(route.request.url)
            route.abort()

    context.route("**/*", gate)
    try:
        with viz.LiveViewer() as live:
            layout = live.show([run_pair[0]])
            page.goto(live.web_url)
            page.wait_for_function(PLAYBACK_READY, timeout=30_000)
            assert page.evaluate("viewer.animator.duration") == pytest.approx(layout.duration,
                                                                              abs=1e-5)
            names = page.evaluate("Object.keys(viewer.scene_tree.find(['meshcat', 'runs'])"
                                  ".children)")
            assert names == ["r0"]
    finally:
        context.close()
    assert errors == [] and foreign == []
    restored = json.loads(json.dumps(layout.to_dict(), allow_nan=False))
    assert restored["duration"] == pytest.approx(layout.duration)   # what the page animated
    assert [run["airframe"] for run in restored["runs"]] == ["/meshcat/runs/r0/airframe"]


def test_report_embeds_the_playback(browser, run_pair, tmp_path):
    """The report opens offline; its iframe runs the playback from the same folder."""
    from ioext_pin.report import build_report

    viz.write_playback_html(run_pair, tmp_path / "playback.html")
    context = browser.new_context(viewport={"width": 1000, "height": 900})
    page = context.new_page()
    errors, requests = [], []
    page.on("pageerror", lambda error: errors.append(str(error)))
    context.on("request", lambda request: requests.append(request.url))
    context.route("http://**/*", lambda route: route.abort())
    context.route("https://**/*", lambda route: route.abort())
    try:
        page.goto(build_report(tmp_path).as_uri())
        frame = page.frame_locator("iframe.playback")
        frame.locator("#ioext-legend").wait_for(timeout=30_000)
        (playback,) = [f for f in page.frames if f.url.endswith("playback.html")]
        playback.wait_for_function(PLAYBACK_READY, timeout=30_000)
        assert playback.evaluate("viewer.animator.duration") == pytest.approx(12.0, abs=1e-5)
        assert "Quad-IO" in frame.locator("#ioext-legend").inner_text()
    finally:
        context.close()
    assert errors == []
    assert sorted(requests) == sorted([(tmp_path / "report.html").as_uri(),
                                       (tmp_path / "playback.html").as_uri()])


@pytest.mark.slow
def test_report_reads_as_a_report(browser, run_pair, tmp_path):
    """A full report: no raw data before the first figure, images decode, relative paths only,
    no network request."""
    from test_report import build_artifacts

    from ioext_pin.report import build_report

    out = build_artifacts(tmp_path / "demo", run_pair)
    context = browser.new_context(viewport={"width": 1200, "height": 900})
    page = context.new_page()
    requests = []
    context.on("request", lambda request: requests.append(request.url))
    context.route("http://**/*", lambda route: route.abort())
    context.route("https://**/*", lambda route: route.abort())
    try:
        page.goto(build_report(out).as_uri())
        page.wait_for_load_state("load")
        images = page.evaluate("Array.from(document.images).map(i => [i.alt, i.naturalWidth])")
        assert len(images) >= 5 and all(width > 0 for _, width in images), images
        before = page.evaluate("""() => {
            const first = document.querySelector('figure');
            const range = document.createRange();
            range.setStart(document.body, 0);
            range.setEndBefore(first);
            const div = document.createElement('div');
            div.appendChild(range.cloneContents());
            div.querySelectorAll('details').forEach(d => d.remove());
            return div.innerText;
        }""")
        assert "{" not in before and "[[" not in before, before
        text = page.evaluate("document.body.innerText")
        links = page.evaluate("Array.from(document.querySelectorAll('a[href],iframe[src]'))"
                              ".map(e => e.getAttribute('href') || e.getAttribute('src'))")
    finally:
        context.close()
    assert str(out.resolve()) not in text and str(tmp_path) not in text
    assert all(not link.startswith(("/", "file:", "http")) for link in links), links
    assert all(url.startswith("file://") for url in requests), requests


def test_a_failing_report_opens_with_its_failure_in_red(browser, tmp_path):
    """The first screen of a failing demo's report, as Chromium draws it: the red banner is the
    first thing under the title, every stage's row is on the screen, Theorem 1's line is red."""
    from test_report_first_screen import _failing_folder

    from ioext_pin import pipeline
    from ioext_pin.report import build_report

    context = browser.new_context(viewport={"width": 1280, "height": 1000})
    page = context.new_page()
    try:
        page.goto(build_report(_failing_folder(tmp_path)).as_uri())
        page.wait_for_load_state("load")
        banner = page.locator("#failures").bounding_box()
        assert banner is not None and banner["y"] < 200               # right under the title
        colour = page.evaluate("getComputedStyle(document.querySelector('#failures')).color")
        assert colour == "rgb(180, 35, 24)"
        theorem = page.evaluate("getComputedStyle(document.querySelector('#theorem')).color")
        assert theorem == "rgb(180, 35, 24)"
        rows = page.locator("#stages tr")
        assert rows.count() == len(pipeline.STAGES)       # a header, every stage but the report
        last = rows.nth(len(pipeline.STAGES) - 1).bounding_box()
        assert last is not None and last["y"] + last["height"] <= 1000    # on the first screen
        page.screenshot(path=str(tmp_path / "first_screen.png"))
    finally:
        context.close()


def test_map_and_mount_pages_read_in_the_browser(browser, tmp_path, capsys):
    """The pages ``ioext map`` writes: the figure decodes, the map says its numbers are samples
    (the bound is ``check --prove``'s), the mount page names the failing set and the best
    mounting, and no Python or JSON repr reaches the text."""
    from ioext_pin.cli import main

    assert main(["map", "--x", "phi", "--y", "theta", "--res", "16", "--no-worst-case",
                 "--out", str(tmp_path / "m")]) == 0
    assert main(["map", "--mount", "--res", "7", "--samples", "16",
                 "--out", str(tmp_path / "mount")]) == 0
    capsys.readouterr()
    context = browser.new_context(viewport={"width": 1200, "height": 900})
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    try:
        texts = {}
        for name, path in (("map", tmp_path / "m" / "gamma_phi_theta.html"),
                           ("mount", tmp_path / "mount" / "mount.html")):
            page.goto(path.as_uri())
            page.wait_for_load_state("load")
            widths = page.evaluate("Array.from(document.images).map(i => i.naturalWidth)")
            assert widths and all(w > 0 for w in widths), (name, widths)
            texts[name] = page.evaluate("document.body.innerText")
    finally:
        context.close()
    assert errors == []
    assert "samples, not a bound" in texts["map"] and "what ioext check gives" in texts["map"]
    assert "Where Condition 2 fails" in texts["mount"] and "coplanar" in texts["mount"]
    assert "Best mounting" in texts["mount"]
    for text in texts.values():
        assert "{" not in text and "True" not in text and "False" not in text


def test_manipulator_links_in_the_browser(browser, tmp_path):
    """An aerial manipulator's page, opened offline: no errors, and seeking puts each arm
    link's mesh where Pinocchio's forward kinematics puts it at the saved joint angles and
    base pose (world matrices read from three.js)."""
    from ioext_pin.platforms.manipulator import load_manipulator
    from ioext_pin.sim.result import SimResult

    run_file = write_arm_run(tmp_path / "arm.npz")
    path, layout = viz.write_playback_html([run_file], tmp_path / "arm.html")
    result, manip = SimResult.load(run_file), load_manipulator("borinot_fa2_com")
    model = manip.model
    data, geometry = model.createData(), pin.buildGeomFromUrdf(
        model, str(manip.vehicle.urdf_path), pin.GeometryType.VISUAL,
        package_dirs=list(manip.vehicle.package_dirs))
    geometry_data = geometry.createData()
    context = browser.new_context(viewport={"width": 800, "height": 500})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    context.route("http://**/*", lambda route: route.abort())
    context.route("https://**/*", lambda route: route.abort())
    try:
        page.goto(path.as_uri())
        page.wait_for_function(PLAYBACK_READY, timeout=30_000)
        page.evaluate("viewer.animator.pause()")
        (entry,) = layout.runs
        links = entry["links"]
        keys = entry["key_samples"]
        run = viz.playback_run(run_file)
        names = result.state_names
        for k in (1, len(keys) // 2, len(keys) - 2):
            time = float(np.float32(entry["key_times"][k]))
            paths = ["/meshcat", *links.values()]
            root, *meshes = page.evaluate(_MATRICES, [time, paths])
            key = keys[k]
            q = np.r_[run.position[key], pin.Quaternion(pin.rpy.rpyToMatrix(run.rpy[key]))
                      .coeffs(), [result.x[key, names.index(f"q_{j.alias}")]
                                  for j in manip.joints]]
            pin.forwardKinematics(model, data, q)
            pin.updateGeometryPlacements(model, data, geometry, geometry_data)
            for joint, mesh in zip(links, meshes):
                gid = next(i for i, g in enumerate(geometry.geometryObjects)
                           if g.parentJoint == model.getJointId(joint))
                pose = np.linalg.inv(_pose(root)) @ _pose(mesh)
                assert np.abs(pose - geometry_data.oMg[gid].homogeneous).max() < 1e-5, joint
    finally:
        context.close()
    assert errors == []
