"""Issue 26 (play) and issue 27 (Meshcat playback): an aerial manipulator's run in meshcat, read
back from the exported page's command stream (no browser), and the page-wide playback fixes.

- the arm's links move with the run's joint angles: the rotation between consecutive links'
  animated poses turns about the joint axis by exactly the change of the saved ``q``, and the end
  effector placed through the animated poses lands on the simulator's recorded end effector;
- the base follows the run: the animated base pose with the saved joints puts the robot's
  centre of mass on the saved state (the ``_com`` platform regulates the CoM);
- the meshes are example-robot-data's, inlined; a URDF naming a mesh outside its folders
  (absolute, ``..``, a link out) gets a box, and the outside file's bytes are not in the page;
- the camera frames every vehicle, ``--loop`` / ``--paused`` reach meshcat, one arrow scale;
- the hector mesh's rotors sit on the platform's rotor placements (one set drawn).
"""

from __future__ import annotations

import dataclasses
import json
import math
import struct
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
import pytest
from _runs import page_clips, page_commands, write_arm_run

import ioext_pin
from ioext_pin import viz
from ioext_pin.cli import main
from ioext_pin.platforms.manipulator import load_manipulator
from ioext_pin.platforms.model import URDF_DIR, load_platform
from ioext_pin.sim.result import SimResult
from ioext_pin.viz.runs import run_platforms

NAME = "borinot_fa2_com"
#: the worktree's own bundled files (an installed copy resolves ``ioext_pin.urdf`` elsewhere)
OWN_URDF = Path(ioext_pin.__file__).resolve().parents[1] / "urdf"


@pytest.fixture(scope="module")
def arm_run(tmp_path_factory):
    return write_arm_run(tmp_path_factory.mktemp("arm") / "arm.npz")


@pytest.fixture(scope="module")
def arm_page(arm_run, tmp_path_factory):
    path, layout = viz.write_playback_html([arm_run], tmp_path_factory.mktemp("page") / "a.html",
                                           options=viz.PlaybackOptions(fps=20))
    return path.read_text(), layout


def _poses(track: dict, keys_n: int) -> list[np.ndarray]:
    positions = [k["value"] for k in track[".position"]]
    quats = [k["value"] for k in track[".quaternion"]]
    assert len(positions) == len(quats) == keys_n
    out = []
    for p, (x, y, z, w) in zip(positions, quats):
        T = np.eye(4)
        T[:3, :3] = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
        T[:3, 3] = p
        out.append(T)
    return out


@pytest.mark.xdist_group("arm-run")   # one arm_run fixture
def test_links_turn_by_the_saved_joint_angles(arm_run, arm_page):
    page, layout = arm_page
    (entry,) = layout.runs
    result = SimResult.load(arm_run)
    manip = load_manipulator(NAME)
    keys = np.array(entry["key_samples"])
    clips = page_clips(page)
    links = entry["links"]
    assert set(links) == {j.name for j in manip.joints}
    q = {j.name: result.x[keys, result.state_names.index(f"q_{j.alias}")] for j in manip.joints}
    assert min(np.ptp(v) for v in q.values()) > 0.05            # the arm really moves
    base = [np.eye(4)] * len(keys)                               # the base link's frame
    previous = base
    for joint in manip.joints:                                   # ordered base -> tip
        poses = _poses(clips[links[joint.name]], len(keys))
        relative = [np.linalg.inv(a) @ b for a, b in zip(previous, poses)]
        for k in range(len(keys)):
            turn = relative[0][:3, :3].T @ relative[k][:3, :3]   # about the joint axis
            angle = np.linalg.norm(pin.log3(turn))
            assert angle == pytest.approx(abs(q[joint.name][k] - q[joint.name][0]), abs=1e-9)
        previous = poses


@pytest.mark.xdist_group("arm-run")   # one arm_run fixture
def test_end_effector_through_the_animation_is_the_recorded_one(arm_run, arm_page):
    """Animated base pose (world) o animated last-link visual o the model's constant placements
    = the end effector the simulator recorded (``tip_position``, Pinocchio's ``oMf``)."""
    page, layout = arm_page
    (entry,) = layout.runs
    result = SimResult.load(arm_run)
    manip = load_manipulator(NAME)
    model = manip.model
    keys = np.array(entry["key_samples"])
    clips = page_clips(page)
    base = _poses(clips[entry["airframe"]], len(keys))
    last = manip.joints[-1].name
    link = _poses(clips[entry["links"][last]], len(keys))
    geometry = pin.buildGeomFromUrdf(model, str(manip.vehicle.urdf_path), pin.GeometryType.VISUAL,
                                     package_dirs=list(manip.vehicle.package_dirs))
    visual = next(g for g in geometry.geometryObjects
                  if g.parentJoint == model.getJointId(last))
    ee = model.frames[model.getFrameId(manip.end_effector)]
    assert ee.parentJoint == model.getJointId(last)
    joint_to_ee = ee.placement.homogeneous
    joint_to_visual = visual.placement.homogeneous
    for k, key in enumerate(keys):
        world = base[k].copy()
        world[:3, 3] += layout.anchor
        T = world @ link[k] @ np.linalg.inv(joint_to_visual) @ joint_to_ee
        assert np.allclose(T[:3, 3], result.tip_position[key], rtol=0, atol=1e-7)


@pytest.mark.xdist_group("arm-run")   # one arm_run fixture
def test_base_pose_puts_the_centre_of_mass_on_the_state(arm_run, arm_page):
    page, layout = arm_page
    (entry,) = layout.runs
    result = SimResult.load(arm_run)
    manip = load_manipulator(NAME)
    model, data = manip.model, manip.model.createData()
    keys = np.array(entry["key_samples"])
    base = _poses(page_clips(page)[entry["airframe"]], len(keys))
    names = result.state_names
    for k, key in enumerate(keys):
        q = np.r_[base[k][:3, 3] + layout.anchor, pin.Quaternion(base[k][:3, :3]).coeffs(),
                  [result.x[key, names.index(f"q_{j.alias}")] for j in manip.joints]]
        com = pin.centerOfMass(model, data, q)
        assert np.allclose(com, result.x[key, :3], rtol=0, atol=1e-7)
        assert np.allclose(pin.rpy.matrixToRpy(base[k][:3, :3]), result.x[key, 6:9], atol=1e-9)


@pytest.mark.xdist_group("arm-run")   # one arm_run fixture
def test_meshes_are_example_robot_data_inlined(arm_page):
    page, _ = arm_page
    meshes = [c for c in page_commands(page) if c["type"] == "set_object"
              and "/visuals/" in c["path"]]
    assert len(meshes) == 3                                  # base, link 1, link 2
    for c in meshes:
        obj = c["object"]["object"]
        assert obj["type"] == "_meshfile_object" and "COLLADA" in obj["data"]
    assert not any(c["object"]["geometries"] and c["object"]["geometries"][0]["type"]
                   == "BoxGeometry" for c in meshes)
    assert viz.external_references(page) == []


ELBOW = "flying_arm_2__j_link1_link2"
MARKUP = '</script><b>x</b><script>alert(1)</script> "elbow" & co'


def page_layout(page: str) -> dict:
    """The layout JSON a playback page embeds (``<script id="ioext-layout">``)."""
    text = page.split('<script type="application/json" id="ioext-layout">', 1)[1]
    return json.loads(text.split("</script>", 1)[0])


def _hostile_platform(folder: Path) -> tuple[Path, dict[str, bytes]]:
    """Borinot's platform and URDF copied into ``folder``, its three meshes named outside the
    platform's folders: an absolute path, a ``..`` path and a link out of the URDF's folder;
    its elbow joint named with markup (:data:`MARKUP`).
    Returns the platform file and the outside files' contents."""
    manip = load_manipulator(NAME)
    outside = folder / "outside"
    outside.mkdir()
    secrets = {}
    for name in ("absolute", "dotdot", "linked"):
        secrets[name] = f"<COLLADA>SECRET-{name}-MESH</COLLADA>".encode()
        (outside / f"{name}.dae").write_bytes(secrets[name])
    robot = folder / "robot" / "urdf"
    robot.mkdir(parents=True)
    (robot / "evil.dae").symlink_to(outside / "linked.dae")
    tree = ElementTree.parse(manip.vehicle.urdf_path)
    uris = [str(outside / "absolute.dae"), "../../outside/dotdot.dae", "evil.dae"]
    meshes = tree.getroot().findall("link/visual/geometry/mesh")
    assert len(meshes) == 3
    for mesh, uri in zip(meshes, uris):
        mesh.set("filename", uri)
    for joint in tree.getroot().iter("joint"):          # a joint name that is markup
        if joint.get("name") == ELBOW:
            joint.set("name", MARKUP)
    urdf = robot / "borinot.urdf"
    tree.write(urdf)
    text = (URDF_DIR / "borinot_fa2.toml").read_text()
    own = text.split('urdf = "', 1)[1].split('"', 1)[0]
    text = text.replace(f'urdf = "{own}"', f'urdf = "{urdf}"').replace(
        'internal_velocity = "base"', 'internal_velocity = "com"\n'
                                      'end_effector = "flying_arm_2__ee"')
    text = text.replace(f'name = "{ELBOW}"', f"name = {json.dumps(MARKUP)}")
    platform = folder / "hostile.toml"
    platform.write_text(text)
    return platform, secrets


@pytest.mark.xdist_group("arm-run")   # one arm_run fixture
def test_meshes_outside_the_platform_folders_are_not_embedded(arm_run, tmp_path, capsys):
    platform, secrets = _hostile_platform(tmp_path)
    result = SimResult.load(arm_run)
    moved = dataclasses.replace(result, config={**result.config, "platform": str(platform)})
    run = moved.save(tmp_path / "hostile.npz")
    out = tmp_path / "hostile.html"
    assert main(["play", str(run), "--html", str(out)]) == 0
    err = capsys.readouterr().err
    assert "3 mesh file(s) not found (or outside the platform's folders), drawn as boxes" in err
    page = out.read_text()
    for secret in secrets.values():
        assert secret.decode() not in page
    assert "<script>alert" not in page and "</script><b>" not in page   # the joint: data only
    (entry,) = page_layout(page)["runs"]
    assert MARKUP in entry["links"]
    boxes = [c for c in page_commands(page) if c["type"] == "set_object" and "/visuals/" in
             c["path"] and c["object"]["geometries"][0]["type"] == "BoxGeometry"]
    assert len(boxes) == 3


@pytest.mark.xdist_group("arm-run")   # one arm_run fixture
def test_cli_plays_a_manipulator_looping_and_paused(arm_run, tmp_path, capsys):
    out = tmp_path / "loop.html"
    assert main(["play", str(arm_run), "--html", str(out), "--loop", "--paused"]) == 0
    assert "Quad-IO" in capsys.readouterr().out
    page = out.read_text()
    (animation,) = [c for c in page_commands(page) if c["type"] == "set_animation"]
    assert animation["options"]["play"] is False
    assert animation["options"]["repetitions"] == math.inf
    assert "looping, starts paused" in page
    once = tmp_path / "once.html"
    assert main(["play", str(arm_run), "--html", str(once)]) == 0
    (animation,) = [c for c in page_commands(once.read_text()) if c["type"] == "set_animation"]
    assert animation["options"] == {"play": True, "repetitions": 1}


@pytest.mark.xdist_group("arm-run")   # one arm_run fixture
def test_camera_frames_every_vehicle(run_pair, arm_run, tmp_path):
    """At t = 0 the sphere around each vehicle (its base plus rotors and tool) lies inside the
    camera's view cone (vertical field of view, the narrower one in a landscape page), and the
    camera is where the page puts it (meshcat's camera node, y-up)."""
    for runs in ([run_pair[0], run_pair[1]], [arm_run]):
        path, layout = viz.write_playback_html(runs, tmp_path / "cam.html")
        camera = layout.camera
        eye = np.array(camera["position"])
        half = math.radians(camera["fov_deg"]) / 2
        for entry, run_file in zip(layout.runs, runs):
            run = viz.playback_run(run_file)
            centre = run.position[0] + entry["offset"] - np.array(camera["target"])
            # what is drawn reaches at least the tool tip / end effector and the rotor discs
            flown = run_platforms([run])[0]
            vehicle = getattr(flown, "vehicle", flown)             # an arm: its vehicle
            rotors = max(np.linalg.norm(r.position) + 0.1 for r in vehicle.legacy_rotors)
            least = max(np.linalg.norm(run.tip - run.position, axis=1).max(), rotors)
            assert entry["reach"] >= least - 1e-12
            reach = entry["reach"]
            to_centre = centre - eye
            distance = np.linalg.norm(to_centre)
            off_axis = math.acos(np.clip(to_centre @ -eye / (distance * np.linalg.norm(eye)),
                                         -1, 1))
            assert off_axis + math.asin(min(1.0, reach / distance)) <= half, entry["label"]
            assert distance < 12.0                                  # not lost in the distance
        sets = [c for c in page_commands(path.read_text()) if c["type"] == "set_property"
                and c["path"].endswith("/Cameras/default/rotated/<object>")
                and c["property"] == "position"]
        assert np.allclose(sets[-1]["value"], [eye[0], eye[2], -eye[1]])


def _stl_vertices(path: Path) -> np.ndarray:
    data = path.read_bytes()
    count = struct.unpack("<I", data[80:84])[0]
    rows = np.frombuffer(data[84:84 + 50 * count], dtype=np.dtype(
        [("normal", "<3f4"), ("v", "<9f4"), ("attr", "<u2")]))
    return np.unique(rows["v"].reshape(-1, 3).astype(float).round(6), axis=0)


@pytest.mark.parametrize("name", ["quad_io", "quad_io_tool", "quad_io_tool_tip", "quad_io_single"])
def test_airframe_mesh_rotors_sit_on_the_platform_rotors(name):
    """The hector airframe mesh (its STL sibling, read here) placed as the URDF's visual says:
    its four propeller hubs (the topmost vertices off its central body) lie on the platform's
    legacy rotors (within 2 mm in the rotor plane, 1 cm in height), and no other visual is
    drawn at a legacy rotor: one set of rotors, the platform's."""
    platform = load_platform(OWN_URDF / f"{name}.toml")
    robot = ElementTree.parse(platform.urdf_path).getroot()
    (visual,) = [v for v in robot.iter("visual") if v.find("geometry/mesh") is not None]
    mesh = visual.find("geometry/mesh")
    stl = platform.resolve_mesh(mesh.get("filename")).with_suffix(".stl")
    vertices = _stl_vertices(stl)
    arms = vertices[np.hypot(vertices[:, 0], vertices[:, 1]) > 0.15]     # off the body
    hubs = arms[arms[:, 2] > arms[:, 2].max() - 1e-6]
    assert len(hubs) == 4
    origin = visual.find("origin")
    scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
    placement = pin.SE3(pin.rpy.rpyToMatrix(*map(float, origin.get("rpy").split())),
                        np.array([float(v) for v in origin.get("xyz").split()]))
    drawn = np.array([placement.act(h * scale) for h in hubs])
    rotors = np.array([r.position for r in platform.legacy_rotors])
    assert len(rotors) == 4
    for rotor in rotors:
        gap = np.linalg.norm(drawn[:, :2] - rotor[:2], axis=1)
        nearest = int(np.argmin(gap))
        assert gap[nearest] < 2e-3 and abs(drawn[nearest, 2] - rotor[2]) < 1e-2, rotor
    geometry = pin.buildGeomFromUrdf(platform.model, str(platform.urdf_path),
                                     pin.GeometryType.VISUAL,
                                     package_dirs=list(platform.package_dirs))
    data = platform.model.createData()
    pin.framesForwardKinematics(platform.model, data, pin.neutral(platform.model))
    for g in geometry.geometryObjects:
        if g.meshPath.endswith((".dae", ".stl")):
            continue
        centre = g.placement.translation
        assert np.linalg.norm(rotors - centre, axis=1).min() > 0.05, g.name


@pytest.mark.xdist_group("arm-run")   # one arm_run fixture
def test_runs_of_different_vehicles_name_them(run_pair, arm_run, tmp_path):
    """An aerial manipulator beside a rigid Quad-IO: each legend line names its platform (the
    controller alone would read "Quad-IO" twice); one platform keeps the controller alone."""
    path, layout = viz.write_playback_html([arm_run, run_pair[0]], tmp_path / "mixed.html")
    labels = [r["label"] for r in layout.runs]
    rigid = load_platform(viz.playback_run(run_pair[0]).platform_file).name
    assert labels == ["Quad-IO (Borinot-FA2 (CoM velocity))", f"Quad-IO ({rigid})"]
    assert "Borinot-FA2 (CoM velocity)" in path.read_text()
    _, alone = viz.write_playback_html([run_pair[0], run_pair[1]], tmp_path / "same.html")
    assert [r["label"] for r in alone.runs] == ["Quad-IO", "Quad"]
