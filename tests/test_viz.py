"""Playback scene and export (no browser): poses, arrows, decimation, size, inlining, live
server."""

from __future__ import annotations

import subprocess
import sys
import urllib.request

import numpy as np
import pinocchio as pin
import pytest
from _runs import page_clips, page_commands, synthetic_result, unpack_command, write_run

from ioext_pin import viz
from ioext_pin.cli import main
from ioext_pin.errors import ConfigError, SimulationError
from ioext_pin.viz import scene


def test_rpy_quaternion_matches_pinocchio():
    rng = np.random.default_rng(3)
    rpy = rng.uniform(-np.pi, np.pi, size=(50, 3))
    for angles, (x, y, z, w) in zip(rpy, viz.rpy_to_quaternion(rpy)):
        expected = pin.rpy.rpyToMatrix(*angles)
        assert np.allclose(pin.Quaternion(w, x, y, z).toRotationMatrix(), expected, atol=1e-12)


def test_arrow_rotation_turns_y_onto_vector():
    vectors = np.array([[0.0, 2.0, 0.0], [0.0, -3.0, 0.0], [1.0, 1.0, -1.0], [0.0, 0.0, 0.0],
                        [-5.0, 0.0, 0.0], [1e-6, -1.0, 0.0]])   # last: nearly antiparallel
    quat, length = scene._y_to(vectors)
    assert np.allclose(length, np.linalg.norm(vectors, axis=1))
    for q, v, n in zip(quat, vectors, length):
        turned = pin.Quaternion(q[3], *q[:3]).toRotationMatrix() @ [0.0, 1.0, 0.0]
        assert np.allclose(turned * n, v, rtol=0.0, atol=1e-12)
    assert np.allclose(quat[3], [0.0, 0.0, 0.0, 1.0])   # zero vector: identity


def test_frame_indices_decimate_to_the_frame_rate():
    t = np.arange(0.0, 40.0 + 1e-9, 1e-3)
    idx = viz.frame_indices(t, 30.0)
    assert idx[0] == 0 and idx[-1] == len(t) - 1
    assert np.all(np.diff(idx) > 0)
    steps = np.diff(t[idx])[:-1]
    assert np.allclose(steps, 1 / 30, atol=1e-3)
    assert len(idx) == 1201
    assert np.array_equal(viz.frame_indices(t[:5], 1e6), np.arange(5))   # never upsample
    with pytest.raises(ConfigError):
        viz.frame_indices(t, 0.0)


def test_playback_run_reference_and_label(run_pair):
    run = viz.playback_run(run_pair[0])
    result = synthetic_result()
    assert run.label == "Quad-IO" and viz.playback_run(run_pair[1]).label == "Quad"
    assert run.duration == pytest.approx(12.0)
    # The desired velocity is 3 m/s along y: the reference is a straight line from p(0).
    assert np.allclose(run.reference[:, 1], 3.0 * run.t, atol=1e-12)
    assert np.allclose(run.reference[:, [0, 2]], result.x[0, [0, 2]], atol=1e-12)
    assert np.allclose(run.position, result.x[:, :3]) and np.allclose(run.rpy, result.x[:, 6:9])
    assert run.wall[1] == 24.6 and np.allclose(run.wall[0], [0, 1, 0])


def test_playback_run_rejects_bad_files(tmp_path):
    bogus = tmp_path / "bogus.npz"
    np.savez(bogus, t=np.arange(3.0))
    with pytest.raises(SimulationError, match="not a run file"):
        viz.playback_run(bogus)
    short = synthetic_result(duration=0.001, rate=100.0)
    with pytest.raises(SimulationError, match="at least two samples"):
        viz.playback_run(short)


@pytest.fixture(scope="module")
def long_export(tmp_path_factory):
    """Two 40 s runs sampled at 1 kHz, exported at the default 30 fps."""
    folder = tmp_path_factory.mktemp("long")
    runs = [write_run(folder / "a.npz", duration=40.0, rate=1000.0),
            write_run(folder / "b.npz", duration=40.0, rate=1000.0, controller="quad", phase=1.0)]
    path, layout = viz.write_playback_html(runs, folder / "play.html")
    return runs, path, layout


def test_export_of_40s_runs_is_bounded_and_self_contained(long_export):
    _, path, layout = long_export
    size = path.stat().st_size
    assert size < 10e6, f"{size / 1e6:.1f} MB"
    page = path.read_text()
    assert viz.external_references(page) == []
    assert "<script src" not in page.lower() and "<link" not in page.lower()
    assert "new MeshCat.Viewer" in page            # meshcat's bundle is inlined
    assert layout.duration == pytest.approx(40.0)
    assert len(layout.runs[0]["key_samples"]) == 1201
    meshes = [c["object"]["object"] for c in page_commands(page) if c["type"] == "set_object"
              and c["object"]["object"].get("type") == "_meshfile_object"]
    assert len(meshes) == 2 and all("COLLADA" in m["data"] for m in meshes)   # DAE inlined


def test_baked_airframe_track_is_the_saved_pose(long_export):
    runs, path, layout = long_export
    clips = page_clips((path.read_text()))
    for entry, run_file in zip(layout.runs, runs):
        run = viz.playback_run(run_file)
        keys = np.array(entry["key_samples"])
        track = clips[entry["airframe"]]
        times = np.array([k["time"] for k in track[".position"]])
        assert np.allclose(times, run.t[keys] - run.t[0], atol=1e-12)
        position = np.array([k["value"] for k in track[".position"]]) + layout.anchor
        assert np.allclose(position, run.position[keys], atol=1e-9)
        quat = np.array([k["value"] for k in track[".quaternion"]])
        assert np.allclose(quat, viz.rpy_to_quaternion(run.rpy[keys]), atol=1e-12)
    # side by side: the two runs are 2 m apart along the wall (world x)
    offsets = np.array([r["offset"] for r in layout.runs])
    assert np.allclose(offsets[1] - offsets[0], [2.0, 0.0, 0.0])


def test_contact_arrow_scaled_by_magnitude(run_pair, tmp_path):
    path, layout = viz.write_playback_html([run_pair[0]], tmp_path / "one.html")
    run = viz.playback_run(run_pair[0])
    keys = np.array(layout.runs[0]["key_samples"])
    clips = page_clips((path.read_text()))
    base = layout.runs[0]["airframe"].removesuffix("/airframe")
    length = np.array([k["value"][1] for k in clips[base + "/contact/shaft"][".scale"]])
    magnitude = np.linalg.norm(run.contact_force[keys], axis=1)
    assert magnitude.max() > 0
    assert np.allclose(length, magnitude * layout.arrow_scale, atol=1e-12)
    # one scale for every arrow of the page: its largest force (over all samples, not just
    # keys; the auxiliary rotors' thrust limits count) is _ARROW_M long, and the page says so
    peak = max(np.linalg.norm(run.contact_force, axis=1).max(), 8.0)
    assert layout.arrow_scale == pytest.approx(scene._ARROW_M / peak)
    assert f"1 m = {peak:.3g} N" in path.read_text()
    origin = np.array([k["value"] for k in clips[base + "/contact"][".position"]]) + layout.anchor
    assert np.allclose(origin, run.tip[keys], atol=1e-9)
    thrust = np.array([k["value"][1] for k in clips[base + "/airframe/aux/a0/shaft"][".scale"]])
    assert np.allclose(thrust, np.abs(run.aux_thrust[keys, 0]) * layout.arrow_scale, atol=1e-12)
    # no arrowhead without a force: the head is a point where the shaft has no length
    head = np.array([k["value"] for k in clips[base + "/contact/head"][".scale"]])
    assert np.all((head[:, 0] == 1.0) == (length > scene._MIN_ARROW_M))
    assert (length <= scene._MIN_ARROW_M).any() and np.all(head[length <= 1e-4] < 1e-5)


def test_ghost_overlays_translucent_runs(run_pair, tmp_path):
    options = viz.PlaybackOptions(ghost=True, speed=2.0)
    path, layout = viz.write_playback_html(run_pair, tmp_path / "ghost.html", options=options)
    assert [r["ghost"] for r in layout.runs] == [False, True]
    assert np.allclose([r["offset"] for r in layout.runs], 0.0)
    assert layout.duration == pytest.approx(6.0)          # 12 s at double speed
    commands = page_commands(path.read_text())
    ghost_meshes = [c for c in commands if c["type"] == "set_object"
                    and "/runs/r1/airframe/robot/visuals" in c["path"]]
    assert ghost_meshes and all(c["object"]["materials"][0]["transparent"] for c in ghost_meshes)
    formats = {c["object"]["geometries"][0].get("format") for c in ghost_meshes
               if c["object"]["geometries"]}
    assert "stl" in formats                               # the DAE's STL sibling, in colour


def test_external_references_finds_loads_not_namespaces():
    page = ('<script src="https://cdn.example.org/x.js"></script><div style="background:'
            'url(http://a.b/c.png)"></div><svg xmlns="http://www.w3.org/2000/svg"></svg>'
            '<script>fetch("//evil.example/x")</script>')
    assert viz.external_references(page) == ["//evil.example/x", "http://a.b/c.png",
                                             "https://cdn.example.org/x.js"]


def test_options_are_validated():
    with pytest.raises(ConfigError, match="--speed"):
        viz.PlaybackOptions(speed=0.0)
    with pytest.raises(ConfigError, match="--fps"):
        viz.PlaybackOptions(fps=float("nan"))
    with pytest.raises(ConfigError, match="loopback"):
        viz.LiveViewer(host="0.0.0.0")


def test_live_viewer_is_loopback_only(run_pair):
    with viz.LiveViewer() as live:
        assert live.web_url.startswith("http://127.0.0.1:")
        assert live.zmq_url.startswith("tcp://127.0.0.1:")
        assert live.addresses() and all(host == "127.0.0.1" for host, _ in live.addresses())
        with urllib.request.urlopen(live.web_url, timeout=5) as response:
            assert "MeshCat" in response.read().decode()
        layout = live.show([run_pair[0]])
        static = live.visualizer.static_html()     # the server holds the scene for browsers
        assert static.count("handle_command_bytearray") > 100
        assert layout.runs[0]["label"] == "Quad-IO"
    assert not live.running and live.addresses() == []     # closed cleanly, sockets released
    live.close()                                             # idempotent


def test_cli_html(run_pair, tmp_path, capsys):
    out = tmp_path / "play.html"
    assert main(["play", str(run_pair[0]), str(run_pair[1]), "--html", str(out),
                 "--fps", "20"]) == 0
    text = capsys.readouterr().out
    assert str(out) in text and "Quad-IO, Quad" in text and "self-contained" in text
    assert out.stat().st_size > 1e6


def test_cli_errors(tmp_path, capsys):
    assert main(["play", str(tmp_path / "missing.npz"), "--html", str(tmp_path / "x.html")]) == 2
    assert capsys.readouterr().err.startswith("ioext: error:")
    assert main(["play", "x.npz", "--speed", "-1"]) == 2
    assert "--speed" in capsys.readouterr().err


def test_cli_live_says_loopback(run_pair, capsys, monkeypatch):
    from ioext_pin.commands import play

    def interrupt() -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(play, "_wait_for_interrupt", interrupt)
    assert main(["play", str(run_pair[0])]) == 0
    out = capsys.readouterr().out
    assert "http://127.0.0.1:" in out and "reachable from this machine only" in out


def test_cli_subprocess(run_pair, tmp_path):
    out = tmp_path / "sub.html"
    proc = subprocess.run([sys.executable, "-m", "ioext_pin", "play", str(run_pair[0]),
                           "--html", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and "wrote" in proc.stdout


def test_show_plays_in_a_given_visualizer_or_inline(run_pair):
    """``viz.show``: into an existing meshcat.Visualizer (here one without a server), or an
    inline player whose iframe holds the self-contained page."""
    import meshcat

    from ioext_pin.sim.result import SimResult
    from ioext_pin.viz.export import _CommandRecorder

    result = SimResult.load(run_pair[0])
    recorder = _CommandRecorder()
    layout = viz.show(result, meshcat.Visualizer(window=recorder))
    assert [r["label"] for r in layout.runs] == ["Quad-IO"] and recorder.commands
    inline = viz.show([result, run_pair[1]])
    assert [r["label"] for r in inline.layout.runs] == ["Quad-IO", "Quad"]
    cell = inline._repr_html_()
    assert cell.startswith("<iframe srcdoc=") and "&lt;script" in cell
    assert viz.external_references(inline.page) == []


def test_recorded_stream_is_meshcats_own_packing(run_pair):
    """The playback page's command bytes (msgpack's C packer) equal what meshcat's own packer
    (umsgpack) writes for the same commands: scene objects, meshes, arrays and the animation."""
    import meshcat
    import umsgpack

    from ioext_pin.sim.result import SimResult
    from ioext_pin.viz.export import _CommandRecorder

    class Keeping(_CommandRecorder):
        def __init__(self) -> None:
            super().__init__()
            self.lowered: list = []

        def send(self, command) -> None:
            super().send(command)
            self.lowered.append(command.lower())

    recorder = Keeping()
    viz.show([SimResult.load(p) for p in run_pair], meshcat.Visualizer(window=recorder))
    kinds = {c["type"] for c in recorder.lowered}
    assert {"set_object", "set_animation"} <= kinds, kinds
    assert recorder.commands == [umsgpack.packb(c) for c in recorder.lowered]
    # and the pages' reader (msgpack's C unpacker) gives back what umsgpack reads
    assert [unpack_command(c) for c in recorder.commands] == \
        [umsgpack.unpackb(c) for c in recorder.commands]
