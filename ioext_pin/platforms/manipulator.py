"""Aerial manipulators: a platform file with ``[[joints]]``, loaded as one free-flyer multibody.

A platform file that declares ``[[joints]]`` describes a multirotor carrying an arm. Every
declared joint stays free (a 1-dof revolute or prismatic URDF joint, actuated as ``"torque"``:
the outer loop commands its torque, or ``"servo"``: a position loop ``ddq = wn^2 (q_ref - q) -
2 zeta wn dq`` of bandwidth ``wn`` whose reference the outer loop commands); every other movable
joint must be locked (``lock_joints``) as for a rigid platform. Position limits and efforts come
from the URDF (a ``[[joints]]`` entry may narrow them, never widen them); the home configuration
from the SRDF's ``home`` group state (``../srdf/STEM.srdf`` beside the URDF, example-robot-data's
layout) unless ``home`` is given, and the end-effector frame from its ``<end_effector>`` unless
``[manipulator] end_effector`` names one.

Two models come out of one file:

- :attr:`Manipulator.vehicle`: the rigid :class:`~ioext_pin.platforms.model.Platform` with the
  arm locked at home. Its mass and inertia are the certified flight controller's ``m_c, J_c``
  (the paper's internal controller, untouched) and its rotors, mixer and hover trim are the
  vehicle's;
- :attr:`Manipulator.model`: the Pinocchio model with a free-flyer root and the declared joints
  free, with the masses the file adds by placement; the symbolic dynamics
  (:mod:`ioext_pin.platforms.multibody`) and the true plant (``pin.aba``) are both this model.

Rotors must sit on the base link (they are declared as for a rigid platform). The auxiliary
outputs ``[outputs] auxiliary`` take names of :func:`output_vocabulary`: the base's ``phi``,
``theta``; the end-effector frame's world position ``ee_px, ee_py, ee_pz`` (m), velocity
``ee_vx, ee_vy, ee_vz`` (m/s) and roll/pitch/yaw ``ee_phi, ee_theta, ee_psi`` (rad); joint
positions ``q_ALIAS``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from ioext_pin.errors import PlatformError
from ioext_pin.inputs import read_text_file
from ioext_pin.platforms.files import platform_path
from ioext_pin.platforms.model import (
    Platform,
    placed_parts,
    platform_from_settings,
    read_settings,
    urdf_source,
)
from ioext_pin.platforms.parts import (
    add_part_masses,
    add_rotor_frames,
    check_output_names,
    rotor_entries,
)
from ioext_pin.platforms.urdf import build_model, lock_joints, movable_joints
from ioext_pin.schema import did_you_mean

__all__ = ["Joint", "Manipulator", "load_manipulator", "is_manipulator", "output_vocabulary",
           "default_alias", "EE_OUTPUTS", "BASE_OUTPUTS"]

#: End-effector outputs: world position (m), world velocity of the origin (m/s), roll-pitch-yaw
#: of the frame (rad, ``R = Rz Ry Rx``).
EE_OUTPUTS = ("ee_px", "ee_py", "ee_pz", "ee_vx", "ee_vy", "ee_vz", "ee_phi", "ee_theta",
              "ee_psi")
#: Outputs of the base (rad).
BASE_OUTPUTS = ("phi", "theta")
_ALIAS = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,63}$")
#: Largest SRDF read (bytes).
_MAX_SRDF_BYTES = 4 * 1024 * 1024


@dataclass(frozen=True)
class Joint:
    """One actuated joint of the arm.

    Attributes
    ----------
    name : the URDF joint. alias : its name in states and outputs (``q_ALIAS``).
    actuator : ``"torque"`` or ``"servo"``. bandwidth, damping_ratio : the servo loop's
        natural frequency (rad/s) and damping (None / unused for a torque joint).
    lower, upper : position limits (rad or m). effort : torque limit (N m or N).
    max_velocity : joint speed of the operating envelope (rad/s or m/s). home : home position.
    revolute : False for a prismatic joint.
    integrators : integrators on the command (0: the torque / reference is the input).
    """

    name: str
    alias: str
    actuator: str
    bandwidth: float | None
    damping_ratio: float
    lower: float
    upper: float
    effort: float
    max_velocity: float
    home: float
    revolute: bool
    integrators: int = 0

    @property
    def channel(self) -> str:
        """The auxiliary actuation channel: ``tau_ALIAS`` (torque, N m) or ``qr_ALIAS`` (the
        servo's position reference, rad)."""
        return f"{'tau' if self.actuator == 'torque' else 'qr'}_{self.alias}"

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "alias": self.alias, "actuator": self.actuator,
                "bandwidth_radps": self.bandwidth, "damping_ratio": self.damping_ratio,
                "limits": [self.lower, self.upper], "effort": self.effort,
                "max_velocity": self.max_velocity, "home": self.home,
                "type": "revolute" if self.revolute else "prismatic",
                "integrators": self.integrators}


@dataclass(frozen=True)
class Manipulator:
    """An aerial manipulator loaded from a platform file (module docstring).

    Attributes
    ----------
    vehicle : the rigid platform with the arm locked at home (``m_c, J_c``, rotors, mixer).
    model : free-flyer Pinocchio model with the arm's joints free (treat as read-only).
    joints : the actuated joints, in the order of ``q`` in ``model``.
    end_effector : frame of the ``ee_*`` outputs. internal_velocity : ``"base"`` or ``"com"``.
    auxiliary_outputs : the declared auxiliary outputs.
    """

    name: str
    platform_file: Path
    vehicle: Platform
    model: pin.Model = field(compare=False, repr=False)
    joints: tuple[Joint, ...] = ()
    end_effector: str = ""
    internal_velocity: str = "base"
    auxiliary_outputs: tuple[str, ...] = ()

    @property
    def mass(self) -> float:
        """Total mass (kg)."""
        return self.vehicle.mass

    @property
    def gravity(self) -> float:
        """g (m/s^2) along world -z."""
        return self.vehicle.gravity

    def home_configuration(self) -> np.ndarray:
        """Pinocchio configuration of :attr:`model` at rest at the origin with the arm at home."""
        q = pin.neutral(self.model)
        for joint in self.joints:
            q[self.model.joints[self.model.getJointId(joint.name)].idx_q] = joint.home
        return q

    def summary(self) -> dict[str, Any]:
        """A JSON-ready description: the vehicle's summary plus the joints and outputs."""
        out = self.vehicle.summary()
        out.update({"name": self.name, "platform_file": str(self.platform_file),
                    "joints": [j.to_dict() for j in self.joints],
                    "end_effector": self.end_effector,
                    "internal_velocity": self.internal_velocity,
                    "auxiliary_outputs": list(self.auxiliary_outputs),
                    "link_masses_kg": {str(self.model.names[i]): float(self.model.inertias[i].mass)
                                       for i in range(1, self.model.njoints)}})
        return out


def is_manipulator(path: str | Path | None) -> bool:
    """True when the platform file (or bundled name) declares ``[[joints]]``."""
    return bool(read_settings(platform_path(path))["joints"])


def output_vocabulary(joints: tuple[Joint, ...]) -> tuple[str, ...]:
    """Every auxiliary output name an aerial manipulator with ``joints`` may declare."""
    return BASE_OUTPUTS + EE_OUTPUTS + tuple(f"q_{j.alias}" for j in joints)


def default_alias(name: str) -> str:
    """The alias of a joint without one: its URDF name with every character outside
    ``[A-Za-z0-9_]`` replaced by ``_``, ``j_`` in front when it does not start with a letter, at
    most 64 characters (a URDF name is any string; an alias names states, outputs and C
    macros)."""
    alias = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return (alias if alias[:1].isascii() and alias[:1].isalpha() else f"j_{alias}")[:64]


def _srdf(path: Path, urdf: Path) -> tuple[str | None, dict[str, float]]:
    """``(end-effector link, home joint values)`` of the SRDF beside the URDF, if any."""
    srdf = urdf.parent.parent / "srdf" / f"{urdf.stem}.srdf"
    if not srdf.is_file():
        return None, {}
    text = read_text_file(srdf, "SRDF", max_bytes=_MAX_SRDF_BYTES)
    if "<!ENTITY" in text or "<!DOCTYPE" in text:
        raise PlatformError(srdf, "malformed SRDF: document type or entity declarations are "
                                  "not accepted")
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise PlatformError(srdf, f"malformed SRDF: {exc}") from None
    ee = next((e.get("parent_link") for e in root.iter("end_effector")), None)
    home: dict[str, float] = {}
    for state in root.iter("group_state"):
        if state.get("name") != "home":
            continue
        for joint in state.iter("joint"):
            try:
                home[str(joint.get("name"))] = float(joint.get("value", "nan"))
            except ValueError:
                raise PlatformError(srdf, f"home value of joint {joint.get('name')!r} is not "
                                          "a number") from None
    return ee, home


def _joint(path: Path, full: pin.Model, entry: Mapping[str, Any], index: int,
           home: Mapping[str, float]) -> Joint:
    """One validated ``[[joints]]`` entry against the full model."""
    where = f"[[joints]] #{index + 1}"
    name = str(entry["name"])
    movable = movable_joints(full)
    if name not in movable:
        raise PlatformError(path, f"{where}: '{name}' is not a movable joint of the URDF"
                                  f"{did_you_mean(name, movable)}")
    jid = full.getJointId(name)
    jm = full.joints[jid]
    data = full.createData()
    pin.forwardKinematics(full, data, pin.neutral(full))
    S = np.asarray(data.joints[jid].S).reshape(6)
    if jm.nq != 1 or jm.nv != 1:
        raise PlatformError(path, f"{where}: '{name}' ({jm.shortname()}) is not a revolute or "
                                  "prismatic joint with limits")
    revolute = bool(np.linalg.norm(S[3:]) > 0.5)
    alias = str(entry.get("alias", default_alias(name)))
    if not _ALIAS.match(alias):
        raise PlatformError(path, f"{where}: alias {alias!r} must be a letter then letters, "
                                  "digits or '_' (at most 64)")
    lo_urdf = float(full.lowerPositionLimit[jm.idx_q])
    hi_urdf = float(full.upperPositionLimit[jm.idx_q])
    lo, hi = (float(v) for v in entry.get("limits", [lo_urdf, hi_urdf]))
    if not (lo_urdf <= lo <= hi <= hi_urdf) or not (math.isfinite(lo) and math.isfinite(hi)):
        raise PlatformError(path, f"{where}: limits [{lo:g}, {hi:g}] must be finite and inside "
                                  f"the URDF's [{lo_urdf:g}, {hi_urdf:g}]")
    effort_urdf = float(full.effortLimit[jm.idx_v])
    if effort_urdf <= 0.0 and "effort" not in entry:
        raise PlatformError(path, f"{where}: the URDF gives '{name}' no effort: give 'effort'")
    effort = float(entry.get("effort", effort_urdf))
    if effort_urdf > 0.0 and effort > effort_urdf:
        raise PlatformError(path, f"{where}: effort {effort:g} must be at most the URDF's "
                                  f"{effort_urdf:g}")
    velocity = min(float(entry["max_velocity"]), float(full.velocityLimit[jm.idx_v]))
    actuator = str(entry["actuator"])
    bandwidth = entry.get("bandwidth")
    if actuator == "servo" and bandwidth is None:
        raise PlatformError(path, f"{where}: a servo needs 'bandwidth' (rad/s)")
    if actuator == "torque" and bandwidth is not None:
        raise PlatformError(path, f"{where}: 'bandwidth' is for a servo (actuator = \"servo\")")
    q_home = float(entry.get("home", home.get(name, 0.0)))
    if not lo <= q_home <= hi:
        raise PlatformError(path, f"{where}: home {q_home:g} is outside the limits "
                                  f"[{lo:g}, {hi:g}]")
    return Joint(name, alias, actuator, None if bandwidth is None else float(bandwidth),
                 float(entry["damping_ratio"]), lo, hi, effort, velocity, q_home, revolute,
                 int(entry["integrators"]))


def load_manipulator(path: str | Path | None) -> Manipulator:
    """Load an aerial manipulator's platform file (or a bundled name).

    Raises
    ------
    PlatformError
        One line naming the file and the problem: no ``[[joints]]``, a joint that is not a free
        1-dof joint of the URDF (did you mean), limits or effort beyond the URDF's, a servo
        without bandwidth, duplicate joints or aliases, a rotor off the base link, a ``[tool]``
        (the end effector is the tool), an unknown end-effector frame or output (did you mean).
    """
    path = platform_path(path)
    settings = read_settings(path)
    entries = cast(list, settings["joints"])
    if not entries:
        raise PlatformError(path, "no [[joints]]: not an aerial manipulator")
    if settings["tool"]:
        raise PlatformError(path, "[tool] is for rigid platforms: an aerial manipulator's tool "
                                  "is its end effector ([manipulator] end_effector)")
    names = [str(e["name"]) for e in entries]
    if len(set(names)) != len(names):
        raise PlatformError(path, f"[[joints]] names a joint twice: {names}")
    locked = [str(n) for n in cast(list, settings["lock_joints"])]
    both = sorted(set(locked) & set(names))
    if both:
        raise PlatformError(path, f"{', '.join(both)} both locked and in [[joints]]")

    source = urdf_source(path, settings)
    urdf_path = source.path
    ee_srdf, home = _srdf(path, urdf_path)
    full = build_model(source)
    joints = tuple(_joint(path, full, e, i, home) for i, e in enumerate(entries))
    aliases = [j.alias for j in joints]
    if len(set(aliases)) != len(aliases):
        raise PlatformError(path, f"[[joints]] aliases must be unique, got {aliases}")
    vehicle_settings = dict(settings)
    vehicle_settings["lock_joints"] = locked + names
    vehicle_settings["lock_configuration"] = {
        **cast(Mapping[str, Any], settings["lock_configuration"]),
        **{j.name: j.home for j in joints}}
    vehicle = platform_from_settings(path, vehicle_settings, declared_outputs=False)

    # the multibody model: the same URDF, the arm's joints free, the placed parts' masses
    model, _ = lock_joints(urdf_path, path, full, locked,
                           cast(Mapping[str, Any], settings["lock_configuration"]),
                           keep_free=names)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -vehicle.gravity]), np.zeros(3))
    legacy_entries = rotor_entries(path, settings["legacy_rotors"], "legacy")
    aux_entries = rotor_entries(path, settings["auxiliary_rotors"], "auxiliary")
    add_rotor_frames(path, model, legacy_entries, "legacy")
    add_rotor_frames(path, model, aux_entries, "auxiliary")
    for rotor in vehicle.legacy_rotors + vehicle.auxiliary_rotors:
        if model.frames[model.getFrameId(rotor.frame)].parentJoint != 1:
            raise PlatformError(path, f"rotor '{rotor.name}' is not on the base link "
                                      f"{vehicle.base_frame} (rotors on the arm are not "
                                      "supported)")
    add_part_masses(path, model, placed_parts(settings, legacy_entries, aux_entries))
    total = sum(model.inertias[i].mass for i in range(1, model.njoints))
    if not math.isclose(total, vehicle.mass, rel_tol=1e-12):
        raise PlatformError(path, f"internal: multibody mass {total} != vehicle mass "
                                  f"{vehicle.mass}")
    ordered = sorted(joints, key=lambda j: model.getJointId(j.name))

    table = cast(Mapping[str, Any], settings["manipulator"])
    ee = str(table.get("end_effector", ee_srdf or ""))
    frames = [f.name for f in model.frames]
    if not ee:
        raise PlatformError(path, "no end-effector frame: give [manipulator] end_effector (no "
                                  "SRDF end_effector beside the URDF)")
    if not model.existFrame(ee):
        raise PlatformError(path, f"[manipulator] end_effector: no frame '{ee}' in the URDF"
                                  f"{did_you_mean(ee, frames)}")
    outputs = _outputs(path, settings["outputs"], tuple(ordered))
    return Manipulator(
        name=str(settings.get("name", path.stem)), platform_file=path, vehicle=vehicle,
        model=model, joints=tuple(ordered), end_effector=ee,
        internal_velocity=str(table["internal_velocity"]), auxiliary_outputs=outputs)


def _outputs(path: Path, table: Any, joints: tuple[Joint, ...]) -> tuple[str, ...]:
    """The declared ``[outputs] auxiliary`` of an aerial manipulator (validated)."""
    vocabulary = output_vocabulary(joints)
    names = table.get("auxiliary")
    if not isinstance(names, list) or not names:
        raise PlatformError(path, "[outputs] auxiliary: an aerial manipulator declares its "
                                  f"auxiliary outputs (choose from {', '.join(vocabulary)})")
    return check_output_names(path, names, vocabulary)
