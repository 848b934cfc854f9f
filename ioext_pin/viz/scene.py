"""The meshcat scene of one or more runs: airframes, arrows, trails, walls, and one animation.

The airframe comes from the platform's URDF through Pinocchio's
:class:`~pinocchio.visualize.MeshcatVisualizer` (meshes resolved with the platform's
``package_dirs``, only from inside the platform's folders:
:func:`ioext_pin.platforms.geometry.mesh_folders`). An aerial manipulator's airframe is the
visual model of its multibody model (the arm's joints free), each link's meshes placed by
Pinocchio's forward kinematics at the run's joint positions. Everything that moves is baked into
one :class:`meshcat.animation.Animation` (so the timeline is part of the scene and survives
export): the airframe pose, the arm's links relative to the base, the contact force at the tool
tip (arrow, length proportional to magnitude), the auxiliary rotor thrusts (arrows in the body
frame), and the growing tool-tip trail. Every arrow of a page has one scale (m per N, stated in
the legend), and an arrow shorter than :data:`_MIN_ARROW_M` has no head. The wall and each run's
reference path are static. The initial camera frames every vehicle (:func:`camera_distance`);
the animation plays once, in a loop or starts paused (:class:`PlaybackOptions`).

Scene layout (meshcat paths under ``/meshcat``)::

    runs/r<i>                   static translation: scene anchor + side-by-side offset (world)
    runs/r<i>/airframe          animated base pose relative to the anchor (body frame)
    runs/r<i>/airframe/robot    Pinocchio's visuals (an arm's links animated in the base frame);
                                aux/<j> thrust arrows; halo (run colour)
    runs/r<i>/contact           animated contact-force arrow at the tool tip
    runs/r<i>/trail/s<k>        tool-tip trail pieces, each shown once its time has passed
    runs/r<i>/reference         reference path
    walls/w<k>                  the contact wall(s)
    ground                      1 m grid on z = 0

The ``/meshcat`` node itself is animated to keep the first completed run at the viewer origin
(meshcat 0.3.2's orbit camera always aims at the origin), so poses are read in its frame.

Positions inside a run group are relative to a common anchor (the centre of the scene) so that
the viewer's float32 keyframes keep sub-micrometre resolution. Rotations (body attitude, arrow
directions) are computed with :class:`scipy.spatial.transform.Rotation`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from ioext_pin.errors import ConfigError
from ioext_pin.viz.runs import PlaybackRun, frame_indices

if TYPE_CHECKING:
    import meshcat

    from ioext_pin.platforms.manipulator import Manipulator
    from ioext_pin.platforms.model import Platform

__all__ = ["PlaybackOptions", "SceneLayout", "rpy_to_quaternion", "build_scene",
           "camera_distance", "CAMERA_FOV_DEG"]

PALETTE = (0x1F77B4, 0xFF7F0E, 0x2CA02C, 0xD62728, 0x9467BD, 0x8C564B, 0xE377C2, 0x17BECF)
_ARROW_M = 1.0            # the largest force of a page (contact, or a thrust at its limit), m
_TRAIL_PIECES = 150       # the tool-tip trail grows in at most this many steps
_GHOST_OPACITY = 0.35


#: Most keyframes per second of run time (a simulator step is 1 ms: every sample at 1000).
MAX_FPS = 1000.0
#: Fastest playback speed factor (and 1 / slowest): the page's clock stays a finite number.
MAX_SPEED = 1.0e4
#: Vertical field of view of meshcat's default camera (three.js PerspectiveCamera, degrees).
CAMERA_FOV_DEG = 75.0


@dataclass(frozen=True)
class PlaybackOptions:
    """How runs are drawn.

    Attributes
    ----------
    fps : keyframes per second of run time (frame decimation).
    speed : playback speed factor; the timeline runs ``speed`` times faster than the run.
    ghost : overlay all runs in place and draw every run after the first as a translucent ghost
        in its colour (default: side by side, ``spacing`` apart along the wall).
    spacing : side-by-side distance between runs (m).
    loop : replay the animation endlessly (default: once, then back to the start).
    paused : open the page paused at t = 0 (meshcat's controls start it).
    """

    fps: float = 30.0
    speed: float = 1.0
    ghost: bool = False
    spacing: float = 2.0
    loop: bool = False
    paused: bool = False

    def __post_init__(self) -> None:
        if not 0 < self.fps <= MAX_FPS:
            raise ConfigError(f"--fps must be a number in (0, {MAX_FPS:g}] keyframes per second "
                              f"of run time, got {self.fps:g}")
        if not 1.0 / MAX_SPEED <= self.speed <= MAX_SPEED:
            raise ConfigError(f"--speed must be a factor in [{1 / MAX_SPEED:g}, {MAX_SPEED:g}], "
                              f"got {self.speed:g}")
        if not (np.isfinite(self.spacing) and self.spacing >= 0):
            raise ConfigError(f"spacing must be non-negative, got {self.spacing}")


@dataclass(frozen=True)
class SceneLayout:
    """What :func:`build_scene` drew, for legends and tests.

    Attributes
    ----------
    duration : animation length (s of playback time).
    anchor : world point the run groups are placed relative to (m). The world frame is the
        frame of the ``/meshcat`` node, which is moved to follow the first completed run.
    runs : per run: ``label`` (with the platform's name when the runs fly different ones),
        ``colour`` (``#rrggbb``), ``airframe`` (meshcat path), ``offset``
        (side-by-side world offset, m), ``key_times`` (playback s) and ``key_samples`` (indices
        into the run), ``status``, ``ghost``, ``links`` (an arm's joints: the meshcat path of
        the first visual of each joint's child link), ``reach`` (m: how far what is drawn of the
        vehicle extends from its base origin, the camera's framing).
    arrow_scale : length per newton of every arrow of the page (contact force and auxiliary
        thrusts, m/N); 0 when the page has no force to draw.
    speed : playback speed factor the timeline was built with.
    walls : the walls drawn (``normal``, ``offset``).
    camera : the initial camera: ``position`` (world axes, m from the viewer origin, which
        holds ``target``), ``target`` (the scene's world point it looks at at t = 0),
        ``radius`` (m, the sphere around ``target`` holding every vehicle at t = 0),
        ``fov_deg``.
    loop, paused : how the animation starts (:class:`PlaybackOptions`).
    """

    duration: float
    anchor: list[float]
    runs: list[dict[str, Any]]
    arrow_scale: float
    speed: float = 1.0
    walls: list[dict[str, Any]] = field(default_factory=list)
    camera: dict[str, Any] = field(default_factory=dict)
    loop: bool = False
    paused: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return {"duration": self.duration, "anchor": self.anchor, "runs": self.runs,
                "arrow_scale": self.arrow_scale, "speed": self.speed, "walls": self.walls,
                "camera": self.camera, "loop": self.loop, "paused": self.paused}


def rpy_to_quaternion(rpy: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions ``(x, y, z, w)`` of ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    ``rpy`` is (N, 3) or (3,) roll, pitch, yaw (rad).
    """
    rpy = np.asarray(rpy, dtype=float).reshape(-1, 3)
    return Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat()


def _y_to(vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions (x, y, z, w) turning +y onto each vector, and the vectors' lengths.

    The rotation about ``+y x v`` by the angle between +y and ``v``; zero vectors keep +y, and
    antiparallel vectors turn by pi about x.
    """
    v = np.asarray(vectors, dtype=float).reshape(-1, 3)
    length = np.linalg.norm(v, axis=1)
    d = np.where(length[:, None] > 1e-12, v / np.maximum(length, 1e-300)[:, None], [0.0, 1.0, 0.0])
    axis = np.column_stack([d[:, 2], np.zeros(len(d)), -d[:, 0]])     # +y x d
    sine = np.linalg.norm(axis, axis=1)
    unit = np.where(sine[:, None] > 1e-12, axis / np.maximum(sine, 1e-300)[:, None],
                    [1.0, 0.0, 0.0])
    angle = np.arctan2(sine, d[:, 1])
    return Rotation.from_rotvec(unit * angle[:, None]).as_quat(), length


def _homogeneous(rotation: np.ndarray | None = None,
                 translation: Any = (0.0, 0.0, 0.0)) -> np.ndarray:
    out = np.eye(4)
    if rotation is not None:
        out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def _colour_hex(colour: int) -> str:
    return f"#{colour:06x}"


def _rgba(colour: int, alpha: float) -> np.ndarray:
    return np.array([(colour >> 16 & 255) / 255, (colour >> 8 & 255) / 255, (colour & 255) / 255,
                     alpha])


def _material(colour: int, opacity: float = 1.0) -> Any:
    import meshcat.geometry as mg

    if opacity < 1.0:
        return mg.MeshPhongMaterial(color=colour, transparent=True, opacity=opacity)
    return mg.MeshPhongMaterial(color=colour)


def _track(name: str, jstype: str, times: Sequence[float], values: Sequence[Any]) -> Any:
    from meshcat.animation import AnimationTrack

    return AnimationTrack(name, jstype, frames=[float(s) for s in times], values=list(values))


def _clip(*tracks: Any) -> Any:
    from meshcat.animation import AnimationClip

    # fps = 1: keyframe "frames" are seconds, so sample times go through unscaled.
    return AnimationClip(tracks={tr.name: tr for tr in tracks}, fps=1)


def _vec_values(a: np.ndarray) -> list[list[float]]:
    return np.asarray(a, dtype=float).tolist()


def _draw_arrow(vis: meshcat.Visualizer, colour: int, shaft_radius: float, head_radius: float,
                head_length: float, opacity: float = 1.0) -> None:
    """A unit arrow along local +y at ``vis``: ``shaft`` (scale y = length), ``head``."""
    import meshcat.geometry as mg

    material = _material(colour, opacity)
    vis["shaft"].set_object(mg.Cylinder(1.0, shaft_radius), material)
    vis["shaft/<object>"].set_transform(_homogeneous(translation=(0.0, 0.5, 0.0)))
    vis["head"].set_object(mg.Cylinder(head_length, radiusTop=0.0, radiusBottom=head_radius),
                           material)
    vis["head/<object>"].set_transform(_homogeneous(translation=(0.0, 0.5 * head_length, 0.0)))


def _arrow_clips(path: Any, times: Sequence[float], vectors: np.ndarray,
                 origins: np.ndarray | None = None) -> dict[Any, Any]:
    """Animation clips turning the arrow at ``path`` onto ``vectors`` (already scaled, m)."""
    quat, length = _y_to(vectors)
    tracks = [_track("quaternion", "quaternion", times, _vec_values(quat))]
    if origins is not None:
        tracks.append(_track("position", "vector3", times, _vec_values(origins)))
    ones = np.ones_like(length)
    # no arrowhead where there is no force: the head shrinks to a point (three.js needs a
    # nonzero scale) wherever the arrow is shorter than :data:`_MIN_ARROW_M`
    head = np.where(length > _MIN_ARROW_M, 1.0, 1e-6)
    return {
        path: _clip(*tracks),
        path.append("shaft"): _clip(_track("scale", "vector3", times,
                                           _vec_values(np.column_stack([ones, length, ones])))),
        path.append("head"): _clip(
            _track("position", "vector3", times,
                   _vec_values(np.column_stack([0 * ones, length, 0 * ones]))),
            _track("scale", "vector3", times, _vec_values(np.column_stack([head] * 3)))),
    }


#: arrows shorter than this (m) are drawn without a head: no force, no arrowhead
_MIN_ARROW_M = 1e-4


_WARNED_MISSING: set[str] = set()   # URDFs whose missing meshes were reported (once each)


def _visual_urdf(platform: Platform) -> str:
    """The platform's URDF text with every visual mesh URI resolved to its file here, and a
    box in place of each mesh that does not exist or lies outside the platform's folders
    (:func:`ioext_pin.platforms.geometry.geometry_urdf`; one warning line)."""
    import sys

    from ioext_pin.platforms.geometry import geometry_urdf

    text, missing = geometry_urdf(platform, "visual")
    if missing and str(platform.urdf_path) not in _WARNED_MISSING:
        _WARNED_MISSING.add(str(platform.urdf_path))
        print(f"ioext: warning: {platform.urdf_path}: {len(missing)} mesh file(s) not found "
              f"(or outside the platform's folders), drawn as boxes ({'; '.join(missing[:3])}"
              f"{'; ...' if len(missing) > 3 else ''})",
              file=sys.stderr)
    return text


def _load_airframe(vis: meshcat.Visualizer, platform: Platform, node: str, colour: int,
                   ghost: bool, model: Any = None,
                   configuration: np.ndarray | None = None) -> Any:
    """The platform's URDF visuals through Pinocchio's MeshcatVisualizer under ``node``
    (missing meshes drawn as boxes, :func:`_visual_urdf`), on ``model`` (default the platform's
    rigid model; an aerial manipulator's multibody model) at ``configuration`` (default its
    neutral one); returns the MeshcatVisualizer."""
    import warnings

    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    from ioext_pin.folder_files import inside
    from ioext_pin.platforms.geometry import mesh_folders

    model = platform.model if model is None else model
    visual_model = pin.buildGeomFromUrdfString(model, _visual_urdf(platform),
                                               pin.GeometryType.VISUAL)
    if ghost:
        for geom in visual_model.geometryObjects:
            # meshcat's viewer keeps a Collada file's own materials, so a translucent ghost
            # draws the mesh's STL sibling (same geometry, no materials) when there is one.
            stl = Path(geom.meshPath).with_suffix(".stl")
            if geom.meshPath.lower().endswith(".dae") and stl.is_file() and inside(
                    stl, mesh_folders(platform)):
                geom.meshPath = str(stl)
    viewer = MeshcatVisualizer(model, None, visual_model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)   # "no get_image" on a recording window
        viewer.initViewer(viewer=vis)
    viewer.loadViewerModel(rootNodeName=node,
                           visual_color=list(_rgba(colour, _GHOST_OPACITY)) if ghost else None)
    viewer.display(pin.neutral(model) if configuration is None else configuration)
    return viewer


def _base_configuration(model: Any, joint_names: Sequence[str],
                        joints: np.ndarray) -> np.ndarray:
    """Pinocchio configuration of a free-flyer ``model`` with the base at the origin (identity
    attitude) and the joints ``joint_names`` at ``joints``."""
    import pinocchio as pin

    q = pin.neutral(model)
    for name, value in zip(joint_names, joints):
        q[model.joints[model.getJointId(name)].idx_q] = value
    return q


def _arm_clips(vis: meshcat.Visualizer, viewer: Any, run: PlaybackRun, keys: np.ndarray,
               times: Any) -> tuple[dict[Any, Any], dict[str, str]]:
    """Clips placing every visual of the arm's links (geometry objects not on the base) in the
    base frame at each keyframe: Pinocchio's forward kinematics at the run's joint positions.
    Also ``{joint: meshcat path of the first visual of its child link}``."""
    import pinocchio as pin

    model, data = viewer.model, viewer.data
    geometry, geometry_data = viewer.visual_model, viewer.visual_data
    moving = [i for i, g in enumerate(geometry.geometryObjects) if g.parentJoint > 1]
    position = np.zeros((len(moving), len(keys), 3))
    quaternion = np.zeros((len(moving), len(keys), 4))
    for k, key in enumerate(keys):
        pin.forwardKinematics(model, data, _base_configuration(model, run.joint_names,
                                                               run.joints[key]))
        pin.updateGeometryPlacements(model, data, geometry, geometry_data)
        for m, i in enumerate(moving):
            placement = geometry_data.oMg[i]
            position[m, k] = placement.translation
            quaternion[m, k] = pin.Quaternion(placement.rotation).coeffs()   # x, y, z, w
    clips: dict[Any, Any] = {}
    links: dict[str, str] = {}
    for m, i in enumerate(moving):
        obj = geometry.geometryObjects[i]
        path = vis[viewer.getViewerNodeName(obj, pin.GeometryType.VISUAL)].path
        for k in range(1, len(keys)):       # q and -q are one rotation: no flips between keys
            if quaternion[m, k] @ quaternion[m, k - 1] < 0:
                quaternion[m, k] *= -1.0
        clips[path] = _clip(_track("position", "vector3", times, _vec_values(position[m])),
                            _track("quaternion", "quaternion", times,
                                   _vec_values(quaternion[m])))
        links.setdefault(str(model.names[obj.parentJoint]), path.lower())
    return clips, links


def _scene_anchor(runs: Sequence[PlaybackRun]) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-extent of the flown region (robust to the tail of a diverged run)."""
    points = np.vstack([r.position for r in runs])
    lo, hi = np.percentile(points, 2, axis=0), np.percentile(points, 98, axis=0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def _side_direction(runs: Sequence[PlaybackRun]) -> np.ndarray:
    """Horizontal direction along every wall (world x unless a wall faces x)."""
    normals = [r.wall[0] for r in runs if r.wall is not None]
    for candidate in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        if all(abs(n @ candidate) < 0.5 for n in normals):
            return candidate
    return np.array([1.0, 0.0, 0.0])


def _draw_wall(vis: meshcat.Visualizer, normal: np.ndarray, offset: float, centre: np.ndarray,
               half: np.ndarray) -> dict[str, Any]:
    import meshcat.geometry as mg

    up = np.array([0.0, 0.0, 1.0]) - normal[2] * normal
    up = up / np.linalg.norm(up) if np.linalg.norm(up) > 1e-6 else np.array([1.0, 0.0, 0.0])
    side = np.cross(normal, up)
    thickness = 0.05
    size_side = 2.0 * max(3.0, abs(float(half @ side)) + 2.0)
    size_up = 2.0 * max(3.0, abs(float(half @ up)) + 2.0)
    on_plane = centre - (normal @ centre - offset) * normal
    vis.set_object(mg.Box([size_side, thickness, size_up]),
                   mg.MeshPhongMaterial(color=0xB0A090, transparent=True, opacity=0.6))
    vis.set_transform(_homogeneous(np.column_stack([side, normal, up]),
                                   on_plane + 0.5 * thickness * normal))
    return {"normal": normal.tolist(), "offset": offset}


def _draw_run(vis: meshcat.Visualizer, run: PlaybackRun, flown: Platform | Manipulator,
              index: int, anchor: np.ndarray, offset: np.ndarray, opts: PlaybackOptions,
              arrow_scale: float, animation: Any) -> dict[str, Any]:
    import meshcat.geometry as mg

    from ioext_pin.platforms.manipulator import Manipulator

    colour = PALETTE[index % len(PALETTE)]
    ghost = opts.ghost and index > 0
    group = vis["runs"][f"r{index}"]
    group.set_transform(_homogeneous(translation=anchor + offset))
    keys = frame_indices(run.t, opts.fps)
    times = (run.t[keys] - run.t[0]) / opts.speed

    airframe = group["airframe"]
    arm = flown if isinstance(flown, Manipulator) else None
    platform = _vehicle(flown)
    node = f"{airframe.path.lower().removeprefix('/meshcat/')}/robot"
    if arm is None:
        viewer = _load_airframe(vis, platform, node, colour, ghost)
    else:
        if tuple(j.name for j in arm.joints) != run.joint_names:
            raise ConfigError(f"{run.label}: the run's joints {list(run.joint_names)} are not "
                              f"those of {arm.platform_file.name}")
        start = _base_configuration(arm.model, run.joint_names, run.joints[keys[0]])
        viewer = _load_airframe(vis, platform, node, colour, ghost, arm.model, start)
    airframe["halo"].set_object(mg.Cylinder(0.01, 0.35), _material(colour, 0.35))
    airframe["halo"].set_transform(_homogeneous(
        np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]), (0.0, 0.0, -0.06)))
    clips = {airframe.path: _clip(
        _track("position", "vector3", times, _vec_values(run.position[keys] - anchor)),
        _track("quaternion", "quaternion", times, _vec_values(rpy_to_quaternion(run.rpy[keys]))),
    )}

    for j, rotor in enumerate(platform.auxiliary_rotors[: run.aux_thrust.shape[1]]):
        arrow = airframe["aux"][f"a{j}"]
        _draw_arrow(arrow, colour, 0.01, 0.03, 0.06)
        arrow.set_transform(_homogeneous(translation=np.asarray(rotor.position, dtype=float)))
        vectors = run.aux_thrust[keys, j, None] * arrow_scale * np.asarray(rotor.axis, dtype=float)
        clips.update(_arrow_clips(arrow.path, times, vectors))
    links: dict[str, str] = {}
    if arm is not None:
        arm_clips, links = _arm_clips(vis, viewer, run, keys, times)
        clips.update(arm_clips)

    if np.any(run.contact_force):
        contact = group["contact"]
        _draw_arrow(contact, 0xD62728 if not ghost else colour, 0.02, 0.06, 0.15)
        clips.update(_arrow_clips(contact.path, times, run.contact_force[keys] * arrow_scale,
                                  origins=run.tip[keys] - anchor))

    # the trail follows the tool tip (an arm's end effector); without a tool, the body origin
    trail = run.tip if platform.tip is not None or arm is not None else run.position
    trail_material = mg.LineBasicMaterial(color=colour, linewidth=2)
    pieces = np.array_split(np.arange(len(keys)), min(_TRAIL_PIECES, len(keys) - 1) or 1)
    for k, piece in enumerate(pieces):
        lo, hi = piece[0], min(piece[-1] + 1, len(keys) - 1)   # pieces share end points
        segment = group["trail"][f"s{k}"]
        points = _viewer_points(trail[keys[lo:hi + 1]] - anchor, run.label)
        segment.set_object(mg.Line(mg.PointsGeometry(points), trail_material))
        clips[segment.path] = _clip(_track("visible", "boolean", [0.0, times[hi]], [False, True]))

    reference = _viewer_points(run.reference[keys] - anchor, run.label)
    group["reference"].set_object(mg.Line(mg.PointsGeometry(reference),
                                          mg.LineBasicMaterial(color=0x333333, linewidth=1)))
    animation.clips.update(clips)
    return {
        "label": run.label, "colour": _colour_hex(colour), "ghost": ghost,
        "airframe": airframe.path.lower(), "offset": offset.tolist(),
        "key_times": times.tolist(), "key_samples": keys.tolist(), "status": run.status,
        "links": links, "reach": _vehicle_radius(run, platform, viewer),
    }


def _viewer_points(points: np.ndarray, label: str) -> np.ndarray:
    """``points`` (N, 3; m, relative to the page's anchor) as the viewer's float32 (3, N); a
    coordinate beyond float32's range is refused (ConfigError) rather than drawn as infinity."""
    with np.errstate(over="ignore"):
        out = np.asarray(points, dtype=np.float64).T.astype(np.float32)
    if not np.all(np.isfinite(out)):
        raise ConfigError(f"{label}: a path coordinate ({np.nanmax(np.abs(points)):.3g} m) is "
                          "beyond what the viewer can draw (float32)")
    return out


def _set_camera(vis: meshcat.Visualizer, eye_offset: np.ndarray) -> None:
    """Place the orbit camera at ``eye_offset`` (world axes, m) from the viewer origin.

    meshcat 0.3.2 lacks the ``set_cam_*`` methods Pinocchio's camera helpers call, and its orbit
    controls always aim at the viewer origin; so the camera stays put and the scene is moved
    (see :func:`build_scene`). The camera sits in a y-up frame: ``(x, z, -y)``.
    """
    camera = vis["/Cameras/default/rotated/<object>"]
    camera.set_property("position", [float(eye_offset[0]), float(eye_offset[2]),
                                     float(-eye_offset[1])])
    camera.set_property("far", float(20.0 * np.linalg.norm(eye_offset) + 200.0))


def _draw_ground(vis: meshcat.Visualizer, centre: np.ndarray, half: np.ndarray) -> None:
    """A 1 m grid on the ground plane ``z = 0`` under the scene (world frame)."""
    import meshcat.geometry as mg

    lo = np.floor(centre[:2] - half[:2] - 10.0)
    hi = np.ceil(centre[:2] + half[:2] + 10.0)
    xs, ys = np.arange(lo[0], hi[0] + 1.0), np.arange(lo[1], hi[1] + 1.0)
    segments = [[(x, lo[1], 0.0), (x, hi[1], 0.0)] for x in xs]
    segments += [[(lo[0], y, 0.0), (hi[0], y, 0.0)] for y in ys]
    points = np.asarray(segments, dtype=np.float32).reshape(-1, 3).T
    vis.set_object(mg.LineSegments(mg.PointsGeometry(points),
                                   mg.LineBasicMaterial(color=0x8899AA, linewidth=1)))


def camera_distance(radius: float, fov_deg: float = CAMERA_FOV_DEG) -> float:
    """Distance (m) from which a camera of vertical field of view ``fov_deg`` sees the whole
    sphere of ``radius`` (m) around the point it looks at: ``radius / sin(fov / 2)`` (the
    sphere's tangent cone), at least 0.5 m."""
    return max(0.5, float(radius) / float(np.sin(np.radians(fov_deg) / 2.0)))


def _vehicle(flown: Platform | Manipulator) -> Platform:
    """The rigid vehicle of what was flown (an aerial manipulator's: its arm locked at home)."""
    from ioext_pin.platforms.manipulator import Manipulator

    return flown.vehicle if isinstance(flown, Manipulator) else flown


def _visual_reach(viewer: Any) -> float:
    """Largest distance (m) from the base origin of the airframe's visuals as first drawn: each
    geometry's bounding sphere (coal's local AABB, scaled), 0 for one without."""
    reach = 0.0
    for g, placement in zip(viewer.visual_model.geometryObjects, viewer.visual_data.oMg):
        try:
            g.geometry.computeLocalAABB()
            centre = np.asarray(g.geometry.aabb_center) * g.meshScale
            radius = float(g.geometry.aabb_radius) * float(np.max(g.meshScale))
        except (AttributeError, RuntimeError):
            continue
        reach = max(reach, float(np.linalg.norm(placement.act(centre))) + radius)
    return reach


def _vehicle_radius(run: PlaybackRun, platform: Platform, viewer: Any) -> float:
    """Largest distance (m) of what is drawn of the vehicle from its base origin: its visuals
    (:func:`_visual_reach`), the rotors (their discs, 0.1 m) and the tool tip or end effector
    over the run."""
    rotors = [float(np.linalg.norm(r.position)) + 0.1
              for r in (*platform.legacy_rotors, *platform.auxiliary_rotors)]
    reach = np.linalg.norm(run.tip - run.position, axis=1)
    return max(rotors + [float(np.max(reach[np.isfinite(reach)], initial=0.0)),
                         _visual_reach(viewer), 0.3])


def build_scene(vis: meshcat.Visualizer, runs: Sequence[PlaybackRun],
                platforms: Sequence[Platform | Manipulator],
                options: PlaybackOptions | None = None) -> SceneLayout:
    """Draw ``runs`` into the meshcat visualizer ``vis`` and start their common animation.

    Parameters
    ----------
    vis : a :class:`meshcat.Visualizer` (live, or recording for export).
    runs : runs from :func:`playback_run`.
    platforms : the :class:`~ioext_pin.platforms.model.Platform` (or aerial manipulator,
        :class:`~ioext_pin.platforms.manipulator.Manipulator`) flown in each run (same order).
    options : drawing options.
    """
    from meshcat.animation import Animation

    options = options or PlaybackOptions()
    if not runs:
        raise ConfigError("nothing to play: give at least one run file")
    if len(platforms) != len(runs):
        raise ConfigError(f"{len(runs)} runs but {len(platforms)} platforms")
    anchor, half = _scene_anchor(runs)
    side = _side_direction(runs)
    spacing = 0.0 if options.ghost else options.spacing
    offsets = [(i - 0.5 * (len(runs) - 1)) * spacing * side for i in range(len(runs))]
    # one arrow scale for the page: its largest force (a contact force, an auxiliary thrust,
    # or an auxiliary rotor's thrust limit) is drawn _ARROW_M long
    limits = [max(abs(rot.thrust_min), abs(rot.thrust_max)) for p in platforms
              for rot in _vehicle(p).auxiliary_rotors]
    peak = max(limits + [float(np.abs(r.aux_thrust).max(initial=0.0)) for r in runs]
               + [float(np.linalg.norm(r.contact_force, axis=1).max()) for r in runs] + [0.0])
    arrow_scale = _ARROW_M / peak if peak > 0 else 0.0      # 0: no arrow on the page

    vis.delete()
    animation = Animation(default_framerate=1)
    walls: list[dict[str, Any]] = []
    seen = set()
    for run in runs:
        if (run.wall is not None
                and (key := (tuple(np.round(run.wall[0], 9)), run.wall[1])) not in seen):
            seen.add(key)
            walls.append(_draw_wall(vis["walls"][f"w{len(walls)}"], run.wall[0], run.wall[1],
                                    anchor, half + np.abs(offsets[-1])))
    drawn = [_draw_run(vis, run, platform, i, anchor, offsets[i], options, arrow_scale,
                       animation)
             for i, (run, platform) in enumerate(zip(runs, platforms))]
    if len({r.platform_file for r in runs}) > 1:        # runs of different vehicles: say which
        for entry, flown in zip(drawn, platforms):
            entry["label"] += f" ({flown.name})"
    _draw_ground(vis["ground"], anchor, half + np.abs(offsets[-1]))
    # Follow camera: meshcat's orbit controls aim at the viewer origin, so the whole scene
    # (/meshcat) is shifted to keep the first completed run there; orbit/zoom with the mouse.
    for helper in ("/Grid", "/Axes"):
        vis[helper].set_property("visible", False)
    lead = next((r for r in runs if r.status == "completed"), runs[0])
    keys = frame_indices(lead.t, options.fps)
    centre = lead.position[keys] + np.mean(offsets, axis=0)
    # the initial camera frames every vehicle at t = 0: the sphere around the viewer origin
    # (the scene's point centre[0]) holding each base and what it carries
    radius = max(float(np.linalg.norm(run.position[0] + offsets[i] - centre[0]))
                 + drawn[i]["reach"] for i, run in enumerate(runs))
    # looking across the side-by-side direction (the runs left to right), from behind and above
    view = -np.cross([0.0, 0.0, 1.0], side) - 0.35 * side + np.array([0.0, 0.0, 0.45])
    eye = 1.1 * camera_distance(radius) * view / np.linalg.norm(view)
    _set_camera(vis, eye)
    vis.set_transform(_homogeneous(translation=-centre[0]))
    animation.clips[vis.path] = _clip(_track(
        "position", "vector3", (lead.t[keys] - lead.t[0]) / options.speed, _vec_values(-centre)))
    vis.set_animation(animation, play=not options.paused,
                      repetitions=float("inf") if options.loop else 1)
    duration = max(r.duration for r in runs) / options.speed
    return SceneLayout(duration=duration, anchor=anchor.tolist(), runs=drawn,
                       arrow_scale=arrow_scale, speed=options.speed, walls=walls,
                       camera={"position": eye.tolist(), "target": centre[0].tolist(),
                               "radius": radius, "fov_deg": CAMERA_FOV_DEG},
                       loop=options.loop, paused=options.paused)
