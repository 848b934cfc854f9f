"""URDFs into Pinocchio: bounded, checked, with rotor and gimbal joints locked.

The URDF text (a ``.urdf``, or a ``.urdf.xacro`` expanded by
:mod:`~ioext_pin.platforms.xacro_files`) is read and checked on the XML before Pinocchio parses it:
at most :data:`MAX_URDF_LINKS` links and a kinematic tree at most :data:`MAX_URDF_DEPTH` joints deep
(deeper chains crash the URDF parser), no entity declarations, every joint naming existing links, no
link with two parent joints, every ``<mass value>`` a finite number >= 0. These checks are linear in
the size of the file.

A platform is one rigid body. Movable joints (rotors spinning on ``continuous`` joints, a gimbal,
a landing gear) are locked with Pinocchio's ``buildReducedModel`` at a declared configuration
(``lock_joints`` and ``[lock_configuration]`` of the platform file); a movable joint that is not
locked is refused in one line that names it and proposes the ``lock_joints`` line.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.inputs import read_text_file
from ioext_pin.schema import did_you_mean

__all__ = ["MAX_URDF_LINKS", "MAX_URDF_DEPTH", "UrdfText", "check_urdf_structure", "build_model",
           "joint_axis", "lock_joints", "check_bodies", "movable_joints"]

#: Most links a URDF may have (a multirotor has tens; a rigged URDF thousands at most).
MAX_URDF_LINKS = 100_000
#: Deepest kinematic chain a URDF may have (joints from the root): Pinocchio's URDF parser
#: recurses once per joint and crashes (a C++ stack overflow) on chains of a few thousand.
MAX_URDF_DEPTH = 512


def _error(urdf: Path, problem: str) -> PlatformError:
    """The one-line error about ``urdf`` (the file the message names first)."""
    return PlatformError(urdf, problem)


@dataclass(frozen=True)
class UrdfText:
    """A URDF's XML and where it came from.

    ``path`` is the file the platform names (a ``.urdf`` or a ``.urdf.xacro``); ``text`` the
    URDF Pinocchio reads (for a xacro: the expansion, with ``xacro_args`` its arguments).
    """

    path: Path
    text: str
    xacro_args: Mapping[str, str] | None = None


def check_urdf_structure(urdf: Path, text: str) -> None:
    """What Pinocchio's URDF parser hides or crashes on, checked on the XML in linear time
    (structure only; the physics is read by Pinocchio): size and depth bounds, every joint
    names existing links, no link has two parent joints, every ``<mass value>`` is a finite
    number >= 0.

    Raises
    ------
    PlatformError
        One line naming the URDF and the problem.
    """
    if "<!ENTITY" in text:
        raise _error(urdf, "malformed URDF: entity declarations (<!ENTITY) are not accepted")
    try:
        robot = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise _error(urdf, f"malformed URDF: {exc}") from None
    if robot.tag != "robot":
        raise _error(urdf, f"malformed URDF: the root element is <{robot.tag}>, not <robot>")
    link_elements = robot.findall("link")
    if len(link_elements) > MAX_URDF_LINKS:
        raise _error(urdf, f"{len(link_elements)} links: more than the {MAX_URDF_LINKS} a URDF "
                           "may have here")
    links = [link.get("name", "") for link in link_elements]
    known = set(links)
    parent_of: dict[str, str] = {}
    joint_of: dict[str, str] = {}
    for joint in robot.findall("joint"):
        name = joint.get("name", "?")
        ends: dict[str, str] = {}
        for role in ("parent", "child"):
            element = joint.find(role)
            target = None if element is None else element.get("link")
            if target is None or target not in known:
                raise _error(urdf, f"joint '{name}': {role} link {target!r} is not a link of the "
                                   f"URDF{did_you_mean(str(target), links)}")
            ends[role] = target
        child = ends["child"]
        if child in joint_of:
            raise _error(urdf, f"link '{child}' has two parent joints ('{joint_of[child]}' and "
                               f"'{name}'): a URDF is a tree")
        joint_of[child] = name
        parent_of[child] = ends["parent"]
    _check_depth(urdf, parent_of)
    for link in link_elements:
        mass = link.find("inertial/mass")
        if mass is None:
            continue
        try:
            value = float(mass.get("value", ""))
        except ValueError:
            raise _error(urdf, f"link '{link.get('name')}': mass value {mass.get('value')!r} is "
                               "not a number") from None
        if not math.isfinite(value) or value < 0.0:
            raise _error(urdf, f"link '{link.get('name')}' has mass {value}: a mass must be a "
                               "finite number >= 0 kg")


def _check_depth(urdf: Path, parent_of: dict[str, str]) -> None:
    """Refuse a cycle or a chain deeper than :data:`MAX_URDF_DEPTH` (each link visited once)."""
    depth: dict[str, int] = {}
    for start in parent_of:
        path: list[str] = []
        on_path: set[str] = set()
        link = start
        while link in parent_of and link not in depth:
            if link in on_path:
                raise _error(urdf, f"joints form a loop through link '{link}': a URDF is a tree")
            path.append(link)
            on_path.add(link)
            link = parent_of[link]
        base = depth.get(link, 0)
        for offset, seen in enumerate(reversed(path), start=1):
            depth[seen] = base + offset
        if depth.get(start, 0) > MAX_URDF_DEPTH:
            deepest = next(seen for seen in reversed(path) if depth[seen] > MAX_URDF_DEPTH)
            raise _error(urdf, f"a chain of joints deeper than {MAX_URDF_DEPTH} (at link "
                               f"'{deepest}'): more than a URDF may have here (Pinocchio's "
                               "parser would crash)")


def build_model(source: UrdfText) -> pin.Model:
    """The Pinocchio model (free-flyer root) of a checked URDF text."""
    check_urdf_structure(source.path, source.text)
    try:
        return pin.buildModelFromXML(source.text, pin.JointModelFreeFlyer())
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with multi-line text
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise _error(source.path, f"malformed URDF: {first}") from None


def read_urdf(urdf: Path, named_by: Path) -> str:
    """The text of the URDF file ``urdf`` (named by the platform file ``named_by``)."""
    if not urdf.is_file():
        raise _error(urdf, f"URDF file not found (named by {named_by})")
    try:
        return read_text_file(urdf, "URDF")
    except ConfigError as exc:
        raise _error(urdf, str(exc).removeprefix(f"URDF {urdf}: ")) from None


def movable_joints(model: pin.Model) -> list[str]:
    """Names of the joints below the free-flyer root (every joint a rigid platform locks)."""
    return [model.names[j] for j in range(2, model.njoints)]


def joint_axis(model: pin.Model, joint_id: int) -> np.ndarray | None:
    """Unit rotation axis of a one-degree-of-freedom revolute joint in its own frame (= the
    child link's frame), from Pinocchio's motion subspace; ``None`` for any other joint."""
    joint = model.joints[joint_id]
    if joint.nv != 1:
        return None
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    column = pin.getJointJacobian(model, data, joint_id, pin.ReferenceFrame.LOCAL)[:, joint.idx_v]
    if np.linalg.norm(column[:3]) > 1e-12 or np.linalg.norm(column[3:]) < 1e-12:
        return None
    return np.array(column[3:] / np.linalg.norm(column[3:]))


def _lock_position(urdf: Path, model: pin.Model, joint_id: int, value: float,
                   q: np.ndarray) -> None:
    """Write the position ``value`` (rad or m) of the 1-dof joint ``joint_id`` into ``q``."""
    joint = model.joints[joint_id]
    name = model.names[joint_id]
    if joint.nv != 1:
        raise _error(urdf, f"[lock_configuration] {name}: only one-degree-of-freedom joints take "
                           "a position (others lock at their neutral configuration)")
    if joint.nq == 2:  # continuous joint: (cos, sin)
        q[joint.idx_q:joint.idx_q + 2] = [math.cos(value), math.sin(value)]
        return
    lower = model.lowerPositionLimit[joint.idx_q]
    upper = model.upperPositionLimit[joint.idx_q]
    if not lower <= value <= upper:
        raise _error(urdf, f"[lock_configuration] {name} = {value} is outside the joint's "
                           f"limits [{lower:g}, {upper:g}]")
    q[joint.idx_q] = value


def _rotor_like(model: pin.Model, joint_id: int) -> bool:
    """A joint that spins freely about an axis: continuous, or revolute with a range of a turn
    or more (Gazebo exports rotors as revolute joints with limits of +-1e16)."""
    joint = model.joints[joint_id]
    if joint_axis(model, joint_id) is None:
        return False
    if joint.nq == 2:
        return True
    lower = model.lowerPositionLimit[joint.idx_q]
    upper = model.upperPositionLimit[joint.idx_q]
    return bool(upper - lower >= 2.0 * math.pi)


def lock_joints(urdf: Path, platform_file: Path, model: pin.Model, names: Sequence[str],
                configuration: Mapping[str, object], keep_free: Sequence[str] = ()
                ) -> tuple[pin.Model, np.ndarray]:
    """The rigid model with the joints ``names`` locked at ``configuration`` (rad or m; 0 or
    the neutral configuration when absent), and the full model's lock configuration ``q_lock``.

    Every movable joint must be locked, except those of ``keep_free`` (an aerial manipulator's
    actuated joints): one that stays free is refused in one line naming it and proposing the
    ``lock_joints`` line (spinning rotor joints marked as such).
    """
    movable = movable_joints(model)
    for name in names:
        if name not in movable:
            choices = movable or ["(the URDF has no movable joint)"]
            raise _error(platform_file, f"lock_joints: '{name}' is not a movable joint of "
                                        f"{urdf.name}{did_you_mean(name, movable)} (movable: "
                                        f"{', '.join(choices)})")
    positions: dict[str, float] = {}
    for name, value in configuration.items():
        if name not in names:
            raise _error(platform_file, f"[lock_configuration] names '{name}', which is not "
                                        "in lock_joints")
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise _error(platform_file, f"[lock_configuration] {name} must be a finite number "
                                        "(rad or m)")
        positions[name] = float(value)
    free = [name for name in movable if name not in names and name not in keep_free]
    if free:
        rotors = [n for n in free if _rotor_like(model, model.getJointId(n))]
        kind = f" ({len(rotors)} spin freely: rotor joints)" if rotors else ""
        proposal = ", ".join(f'"{n}"' for n in list(names) + free)
        raise _error(urdf, f"movable joints stay free: {', '.join(free)}{kind}; a platform is "
                           f"one rigid body: lock them with lock_joints = [{proposal}] in "
                           f"{platform_file.name} (free joints are not supported yet)")
    q_lock = pin.neutral(model)
    for name, value in positions.items():
        _lock_position(platform_file, model, model.getJointId(name), value, q_lock)
    if not names:
        return model, q_lock
    ids = [model.getJointId(name) for name in names]
    reduced = pin.buildReducedModel(model, ids, q_lock)
    return reduced, q_lock


def check_bodies(urdf: Path, model: pin.Model) -> None:
    """Every frame's inertia finite and positive definite when it has mass; total mass > 0."""
    if model.njoints != 2:
        raise _error(urdf, f"a platform must be one rigid body, found movable joints "
                           f"{', '.join(movable_joints(model))}")
    for frame in model.frames:
        mass = frame.inertia.mass
        if mass < 0.0 or not np.isfinite(mass):
            raise _error(urdf, f"link '{frame.name}' has non-positive mass {mass}")
        if mass > 0.0:
            eig = np.linalg.eigvalsh(frame.inertia.inertia)
            if eig.min() <= 0.0:
                raise _error(urdf, f"inertia of link '{frame.name}' is not positive definite "
                                   f"(eigenvalues {np.array2string(eig, precision=4)})")
    if model.inertias[1].mass <= 0.0:
        raise _error(urdf, f"non-positive total mass {model.inertias[1].mass}")
