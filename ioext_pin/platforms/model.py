"""Platforms: a platform file (TOML) plus its URDF, loaded into Pinocchio.

A URDF has no notion of a rotor, so a small platform file next to it names the URDF (or a
``.urdf.xacro`` with ``xacro_args``), its root link, the joints to lock, the legacy and auxiliary
rotors, rotor constants and limits, the tool tip and the declared auxiliary outputs.

- the file, where it is found and ``extends``: :mod:`~ioext_pin.platforms.files`;
- the URDF, its checks and joint locking: :mod:`~ioext_pin.platforms.urdf` (xacro:
  :mod:`~ioext_pin.platforms.xacro_files`);
- rotors, tool tip, added masses, outputs: :mod:`~ioext_pin.platforms.parts`;
- the rotor values and wrenches: :mod:`~ioext_pin.platforms.rotors`.

Only kinematics and inertias are read from the URDF (Pinocchio's URDF parser): visual and
collision meshes are never loaded by the commands, so a mesh path that does not exist here never
stops one; :attr:`Platform.visual_model` / :attr:`Platform.collision_model` build Pinocchio
``GeometryModel``s on demand (:mod:`~ioext_pin.platforms.geometry`).

Everything physical is derived from Pinocchio, not by re-reading the XML: total mass, CoM and
inertia about the CoM of the (single, after locking) rigid body, the tool-tip placement, and every
rotor's position and axis in the body frame. Frames: the body frame is the root link's frame.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any, cast

import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.platforms.files import (
    ALLOCATIONS,
    AUXILIARY_OUTPUTS,
    BUNDLED_PLATFORMS,
    PLATFORM_SCHEMA,
    TIP_OUTPUTS,
    URDF_DIR,
    bundled_platform,
    package_dirs,
    platform_path,
    read_platform_file,
    resolve_uri,
    resolved,
)
from ioext_pin.platforms.parts import (
    DEFAULT_AUXILIARY_OUTPUTS,
    AddedPart,
    add_part_masses,
    add_rotor_frames,
    check_inertia,
    frame_placement,
    outputs,
    require,
    rotor_entries,
    rotors,
    tip_frame,
)
from ioext_pin.platforms.rotors import (
    Rotor,
    ThrustDemand,
    TrimThrust,
    allocation_rank,
    frozen,
    wrench_matrix,
)
from ioext_pin.platforms.urdf import (
    UrdfText,
    build_model,
    check_bodies,
    joint_axis,
    lock_joints,
    read_urdf,
)
from ioext_pin.platforms.xacro_files import expand_xacro, is_xacro

__all__ = [
    "Rotor",
    "TrimThrust",
    "ThrustDemand",
    "Platform",
    "MassProperties",
    "AddedPart",
    "load_platform",
    "read_settings",
    "platform_from_settings",
    "urdf_source",
    "placed_parts",
    "bundled_platform",
    "platform_path",
    "allocation_rank",
    "wrench_matrix",
    "BUNDLED_PLATFORMS",
    "AUXILIARY_OUTPUTS",
    "TIP_OUTPUTS",
    "ALLOCATIONS",
    "URDF_DIR",
    "package_dirs",
    "PLATFORM_SCHEMA",
    "file_sha256",
]


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass(frozen=True)
class MassProperties:
    """Mass (kg), CoM (m, body frame) and inertia about the CoM (kg m^2, body axes) of a body."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @classmethod
    def of(cls, inertia: pin.Inertia) -> MassProperties:
        """The values of a Pinocchio spatial inertia expressed in the body frame."""
        return cls(float(inertia.mass), frozen(inertia.lever, (3,)),
                   frozen(inertia.inertia, (3, 3)))

    def to_dict(self) -> dict[str, Any]:
        return {"mass_kg": self.mass, "com_m": self.com.tolist(),
                "inertia_kgm2": self.inertia.tolist()}


@dataclass(frozen=True)
class Platform:
    """An immutable rigid multirotor platform loaded from a platform file through Pinocchio.

    Attributes
    ----------
    mass : total mass (kg).
    com : centre of mass in the body frame (m).
    inertia : 3x3 inertia about the CoM in body axes (kg m^2).
    gravity : magnitude g (m/s^2), acting along world ``-z``.
    legacy_rotors, auxiliary_rotors : rotors driven by the certified controller / by the outer loop.
    tip : tool-tip position in the body frame (m), or ``None`` when the platform has no tool.
    auxiliary_outputs : the declared auxiliary outputs ``y2`` (names of :data:`AUXILIARY_OUTPUTS`).
    allocation : right inverse for more auxiliary rotors than outputs (:data:`ALLOCATIONS`).
    model : the Pinocchio model with a free-flyer root, including the frames the platform file
        adds for placement-declared rotors and tool tip and their masses, with the locked joints
        fixed (treat as read-only).
    settings : the merged platform file, for sections other modules read (e.g. ``mount_study``).
    urdf_text : the URDF Pinocchio read (for a ``.urdf.xacro``: its expansion).
    xacro_args : the arguments a xacro was expanded with (``None`` for a plain URDF).
    locked_joints : ``(joint, position)`` of every URDF joint held fixed (rad or m).
    added_parts : the masses the platform file adds by placement (rotors, tool).
    airframe : mass, CoM and inertia of the URDF's body alone (without ``added_parts``).
    """

    name: str
    platform_file: Path
    urdf_path: Path
    base_frame: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    gravity: float
    legacy_rotors: tuple[Rotor, ...]
    auxiliary_rotors: tuple[Rotor, ...]
    tip: np.ndarray | None
    tip_frame: str | None
    package_dirs: tuple[str, ...]
    model: pin.Model = field(compare=False, repr=False)
    settings: Mapping[str, Any] = field(compare=False, repr=False, default_factory=dict)
    auxiliary_outputs: tuple[str, ...] = DEFAULT_AUXILIARY_OUTPUTS
    allocation: str = "min_norm"
    urdf_text: str = field(default="", compare=False, repr=False)
    xacro_args: Mapping[str, str] | None = field(default=None, compare=False, repr=False)
    locked_joints: tuple[tuple[str, float], ...] = ()
    added_parts: tuple[AddedPart, ...] = ()
    airframe: MassProperties | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "com", frozen(self.com, (3,)))
        object.__setattr__(self, "inertia", frozen(self.inertia, (3, 3)))
        if self.tip is not None:
            object.__setattr__(self, "tip", frozen(self.tip, (3,)))
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))

    @cached_property
    def legacy_wrench(self) -> np.ndarray:
        """(6, n_legacy) body-frame wrench about the CoM per unit thrust of each legacy rotor."""
        return wrench_matrix(self.legacy_rotors, self.com)

    @cached_property
    def auxiliary_wrench(self) -> np.ndarray:
        """(6, n_aux) body-frame wrench about the CoM per unit thrust of each auxiliary rotor
        (columns in the order of the channels ``f1, f2, f4, ...``)."""
        return wrench_matrix(self.auxiliary_rotors, self.com)

    def legacy_allocation(self, about: np.ndarray | None = None) -> np.ndarray:
        """(4, n_legacy) ``[f_z, tau_x, tau_y, tau_z]`` per unit thrust of each legacy rotor,
        body frame, torques about ``about`` (default the CoM; the simulator uses the origin)."""
        return wrench_matrix(self.legacy_rotors, self.com if about is None else about)[2:6]

    def mixer(self, about: np.ndarray | None = None) -> np.ndarray:
        """(n_legacy, 4) minimum-norm map from ``[f3, tau]`` (torque about ``about``, default
        the CoM) to legacy rotor thrusts: the pseudo-inverse of :meth:`legacy_allocation`."""
        return np.linalg.pinv(self.legacy_allocation(about))

    def hover_trim(self) -> tuple[TrimThrust, ...]:
        """Every rotor's thrust at hover: weight along body z, no torque about the CoM.

        Legacy thrusts are ``mixer() @ [m g, 0, 0, 0]`` (the minimum-norm solution);
        auxiliary thrusts are zero (attitude level, no lateral force).
        """
        legacy = self.mixer() @ np.array([self.weight, 0, 0, 0])
        thrusts = list(legacy) + [0.0] * len(self.auxiliary_rotors)
        return tuple(TrimThrust(r.name, r.role, float(t), r.thrust_min, r.thrust_max)
                     for r, t in zip(self.legacy_rotors + self.auxiliary_rotors, thrusts))

    def visual_meshes(self) -> tuple[tuple[str, str, Path | None], ...]:
        """Every ``<visual>`` mesh of the URDF as ``(link, uri, file or None when missing)``.

        For viewers that draw a primitive where a mesh does not exist here (the models of this
        package never load visuals). Reads only the ``<visual><geometry><mesh>`` elements.
        """
        import xml.etree.ElementTree as ET

        try:
            root = (ET.fromstring(self.urdf_text) if self.urdf_text
                    else ET.parse(self.urdf_path).getroot())
        except (ET.ParseError, OSError):
            return ()
        return tuple((link.get("name", ""), mesh.get("filename", ""),
                      self.resolve_mesh(mesh.get("filename", "")))
                     for link in root.iter("link") for mesh in link.findall("visual/geometry/mesh"))

    def thrust_demand(self, f3_range: tuple[float, float],
                      aux_ranges: tuple[tuple[float, float], ...]) -> tuple[ThrustDemand, ...]:
        """Each rotor's thrust range over an envelope: legacy rotors for the collective thrust
        ``f3`` in ``f3_range`` (N) at zero torque (``mixer() @ [f3, 0, 0, 0]``, linear in f3, so
        the extremes are at the ends), auxiliary rotors over their own envelope ranges."""
        ends = self.mixer() @ np.array([[f, 0.0, 0.0, 0.0] for f in f3_range]).T   # (n, 2)
        legacy = [ThrustDemand(r.name, r.role, float(ends[i].min()), float(ends[i].max()),
                               r.thrust_min, r.thrust_max)
                  for i, r in enumerate(self.legacy_rotors)]
        aux = [ThrustDemand(r.name, r.role, float(lo), float(hi), r.thrust_min, r.thrust_max)
               for r, (lo, hi) in zip(self.auxiliary_rotors, aux_ranges)]
        return tuple(legacy + aux)

    def resolve_mesh(self, uri: str) -> Path | None:
        """The file a URDF mesh URI names (``package://`` through :attr:`package_dirs`, relative
        paths against the URDF's folder), or ``None`` when it does not exist here."""
        if uri.startswith("package://"):
            candidates = [Path(d) / uri[len("package://"):] for d in self.package_dirs]
        else:
            path = Path(uri[len("file://"):] if uri.startswith("file://") else uri)
            candidates = [path if path.is_absolute() else self.urdf_path.parent / path]
        return next((c for c in candidates if c.is_file()), None)

    @property
    def weight(self) -> float:
        """Weight ``m g`` (N)."""
        return self.mass * self.gravity

    @cached_property
    def visual_model(self) -> pin.GeometryModel:
        """The URDF's ``<visual>`` elements as a ``pinocchio.GeometryModel`` on :attr:`model`
        (meshes from example-robot-data where the URDF names them, a box for a mesh missing
        here: :func:`ioext_pin.platforms.geometry.geometry_model`)."""
        from ioext_pin.platforms.geometry import geometry_model

        return geometry_model(self, "visual")

    @cached_property
    def collision_model(self) -> pin.GeometryModel:
        """The URDF's ``<collision>`` elements as a ``pinocchio.GeometryModel`` on
        :attr:`model` (empty when the URDF declares none)."""
        from ioext_pin.platforms.geometry import geometry_model

        return geometry_model(self, "collision")

    def robot_wrapper(self) -> pin.RobotWrapper:
        """A ``pinocchio.RobotWrapper`` of :attr:`model`, :attr:`visual_model` and
        :attr:`collision_model` (``.initViewer``, ``.display(q)``, ``.play(q, dt)``)."""
        return pin.RobotWrapper(self.model, self.collision_model, self.visual_model)

    def _facts(self) -> list[tuple[str, object]]:
        return [("mass [kg]", self.mass), ("legacy rotors", len(self.legacy_rotors)),
                ("auxiliary rotors", [r.name for r in self.auxiliary_rotors]),
                ("auxiliary outputs", self.auxiliary_outputs),
                ("tool tip [m]", "none" if self.tip is None else list(self.tip)),
                ("file", self.platform_file.name)]

    def __repr__(self) -> str:
        from ioext_pin.reprs import one_line

        return one_line("Platform", self.name, self._facts())

    def _repr_html_(self) -> str:
        from ioext_pin.reprs import html_table

        return html_table(f"Platform {self.name}", self._facts()[:1] + [
            ("inertia about the CoM [kg m^2]", [f"{v:.4g}" for v in self.inertia.ravel()]),
            ("tool tip [m]", "none" if self.tip is None else list(self.tip)),
            ("file", str(self.platform_file))],
            columns=("rotor", "role", "position [m]", "thrust range [N]"),
            table=[(r.name, r.role, [float(v) for v in r.position],
                    [r.thrust_min, r.thrust_max])
                   for r in self.legacy_rotors + self.auxiliary_rotors])

    def with_mismatch(self, delta_m: float, delta_J: np.ndarray | None = None) -> Platform:
        """Return the platform with ``m = (1 + delta_m) m`` and ``J = (I + delta_J) J``.

        ``delta_J`` must be symmetric with spectral norm < 1 and ``|delta_m| < 1`` (physical
        feasibility, as in the paper); the product is symmetrised. The Pinocchio model is updated
        too, so every back-end flies the same body.
        """
        delta_J = np.zeros((3, 3)) if delta_J is None else np.asarray(delta_J, dtype=float)
        if not np.isfinite(delta_m) or abs(delta_m) >= 1.0:
            raise ConfigError(f"mass mismatch must satisfy |delta_m| < 1, got {delta_m}")
        if delta_J.shape != (3, 3) or not np.allclose(delta_J, delta_J.T, atol=1e-12):
            raise ConfigError("inertia mismatch delta_J must be a symmetric 3x3 matrix")
        if not np.all(np.isfinite(delta_J)) or np.linalg.norm(delta_J, 2) >= 1.0:
            raise ConfigError(f"inertia mismatch must satisfy ||delta_J|| < 1, got "
                              f"{np.linalg.norm(delta_J, 2):.3g}")
        mass = (1.0 + delta_m) * self.mass
        inertia = (np.eye(3) + delta_J) @ self.inertia
        inertia = 0.5 * (inertia + inertia.T)
        check_inertia(self.platform_file, inertia, "mismatched inertia")
        model = pin.Model(self.model)
        model.inertias[1] = pin.Inertia(mass, self.com.copy(), inertia)
        return dataclasses.replace(self, mass=mass, inertia=inertia, model=model)

    def with_auxiliary_rotors(self, rotors: tuple[Rotor, ...]) -> Platform:
        """Return the platform with other auxiliary rotors (mounting studies); model unchanged."""
        return dataclasses.replace(self, auxiliary_rotors=tuple(rotors))

    def summary(self) -> dict[str, Any]:
        """A JSON-ready description: masses, inertia, rotor table, tool tip."""
        def rotor_row(r: Rotor) -> dict[str, Any]:
            return {
                "name": r.name, "role": r.role, "position_m": r.position.tolist(),
                "axis": r.axis.tolist(), "spin": "ccw" if r.spin > 0 else "cw",
                "drag_torque_per_thrust_m": r.drag_torque_per_thrust,
                "thrust_limits_N": [r.thrust_min, r.thrust_max],
                "wrench_per_thrust": r.wrench_per_thrust(self.com).tolist(),
            }

        return {
            "name": self.name,
            "platform_file": str(self.platform_file),
            "auxiliary_outputs": list(self.auxiliary_outputs),
            "allocation": self.allocation,
            "legacy_allocation_rank": allocation_rank(self.legacy_rotors, self.com),
            "urdf": str(self.urdf_path),
            "mass_kg": self.mass,
            "com_m": self.com.tolist(),
            "inertia_kgm2": self.inertia.tolist(),
            "gravity_mps2": self.gravity,
            "tool_tip_m": None if self.tip is None else self.tip.tolist(),
            "rotors": [rotor_row(r) for r in self.legacy_rotors + self.auxiliary_rotors],
            "locked_joints": {name: value for name, value in self.locked_joints},
            "added_parts": [part.to_dict() for part in self.added_parts],
            "without_added_parts": None if not self.added_parts or self.airframe is None
            else self.airframe.to_dict(),
        }

    def record(self) -> dict[str, Any]:
        """``{"file", "sha256", "urdf", "urdf_sha256"}`` of the platform (recorded with every
        run); a xacro adds ``xacro_args`` and ``expanded_urdf_sha256`` (of the URDF it expanded
        to, the text Pinocchio read)."""
        out: dict[str, Any] = {
            "file": str(self.platform_file), "sha256": file_sha256(self.platform_file),
            "urdf": str(self.urdf_path), "urdf_sha256": file_sha256(self.urdf_path)}
        if self.xacro_args is not None:
            out["xacro_args"] = dict(self.xacro_args)
            out["expanded_urdf_sha256"] = hashlib.sha256(self.urdf_text.encode()).hexdigest()
        return out



def urdf_source(path: Path, settings: Mapping[str, Any]) -> UrdfText:
    """The URDF the platform file ``path`` names: read, or expanded from a xacro."""
    urdf = resolved(resolve_uri(str(require(path, settings, "urdf", str)), path.parent))
    args = settings.get("xacro_args") or {}
    if not is_xacro(urdf):
        if args:
            raise PlatformError(path, f"xacro_args given but the URDF {urdf.name} is not a "
                                      ".xacro file")
        return UrdfText(urdf, read_urdf(urdf, path))
    text = read_urdf(urdf, path)  # bounded read: existence, size, UTF-8
    if "<!ENTITY" in text:
        raise PlatformError(urdf, "malformed xacro: entity declarations (<!ENTITY) are not "
                                  "accepted")
    return UrdfText(urdf, expand_xacro(urdf, args),
                    {str(k): str(v) for k, v in args.items()})


def _link_axes(model: pin.Model) -> dict[str, np.ndarray]:
    """Each link on a movable revolute joint -> the joint's axis in the link's frame."""
    axes = {}
    for frame in model.frames:
        if frame.type != pin.FrameType.BODY or frame.parentJoint < 2:
            continue
        axis = joint_axis(model, frame.parentJoint)
        if axis is not None:
            axes[frame.name] = frame.placement.rotation.T @ axis
    return axes


def placed_parts(settings: Mapping[str, Any], legacy: list[Mapping[str, Any]],
                  aux: list[Mapping[str, Any]]) -> list[tuple[str, str, Mapping[str, Any]]]:
    """``(name, where, entry)`` of every placement-declared rotor and tool."""
    parts = []
    for role, entries in (("legacy", legacy), ("auxiliary", aux)):
        for index, entry in enumerate(entries):
            if "parent" in entry:
                parts.append((str(entry.get("name", f"{role}_{index + 1}")),
                              f"[[{role}_rotors]] #{index + 1}", entry))
    if "parent" in settings["tool"]:
        parts.append(("tool", "[tool]", settings["tool"]))
    return parts


def load_platform(path: str | Path | None = None) -> Platform:
    """Load a platform file or a bundled platform by name (:func:`platform_path`; default: the
    bundled nominal Quad-IO, ``urdf/quad_io.toml``).

    Raises
    ------
    PlatformError
        Missing or malformed file, unknown frame or link, a movable joint not locked,
        non-positive mass, inertia not positive definite, zero-length rotor axis, legacy rotors
        whose ``[f_z, tau]`` allocation has rank < 4, undeclared or unknown auxiliary outputs;
        the message names the file and the problem.

    Examples
    --------
    >>> hexa = load_platform(bundled_platform("hexa_io"))
    >>> hexa.mass, len(hexa.legacy_rotors), [r.name for r in hexa.auxiliary_rotors]
    (3.2, 6, ['aux_front', 'aux_left'])
    >>> hexa.auxiliary_outputs, allocation_rank(hexa.legacy_rotors, hexa.com)
    (('phi', 'theta'), 4)
    >>> [round(t.thrust, 3) for t in hexa.hover_trim()][:2]  # m g / 6 per legacy rotor (N)
    [5.232, 5.232]
    """
    path = platform_path(path)
    settings = read_settings(path)
    if settings["joints"]:
        raise PlatformError(path, "declares [[joints]]: an aerial manipulator, not one rigid "
                                  "body; `ioext platform` and `ioext check` take it, this "
                                  "command takes rigid platforms only so far")
    return platform_from_settings(path, settings)


def read_settings(path: Path) -> dict[str, Any]:
    """The platform file ``path`` (and what it ``extends``) validated against
    :data:`PLATFORM_SCHEMA`, defaults filled in (one-line :class:`PlatformError`)."""
    try:
        return PLATFORM_SCHEMA.validate(read_platform_file(path))
    except ConfigError as exc:
        raise PlatformError(path, str(exc)) from None


def platform_from_settings(path: Path, settings: Mapping[str, Any], *,
                           declared_outputs: bool = True) -> Platform:
    """The rigid :class:`Platform` of validated ``settings`` read from ``path`` (see
    :func:`load_platform`); ``declared_outputs=False`` leaves ``[outputs] auxiliary`` to the
    caller (an aerial manipulator's outputs have a vocabulary of their own)."""
    source = urdf_source(path, settings)
    urdf = source.path
    full = build_model(source)
    link_axes = _link_axes(full)
    locked = tuple(str(n) for n in cast(list, settings["lock_joints"]))
    if len(set(locked)) != len(locked):
        raise PlatformError(path, f"lock_joints names a joint twice: {list(locked)}")
    positions = cast(Mapping[str, Any], settings["lock_configuration"])
    model, _ = lock_joints(urdf, path, full, locked, positions)
    lock_values = tuple((name, float(positions.get(name, 0.0))) for name in locked)
    check_bodies(urdf, model)
    gravity = float(require(path, settings, "gravity", (int, float)))
    model.gravity = pin.Motion(np.array([0.0, 0.0, -gravity]), np.zeros(3))

    base = require(path, settings, "base_link", str)
    if not model.existFrame(base) or model.frames[model.getFrameId(base)].parentJoint != 1:
        raise PlatformError(path, f"base_link '{base}' is not the root link of the URDF")
    legacy_entries = rotor_entries(path, settings["legacy_rotors"], "legacy")
    aux_entries = rotor_entries(path, settings["auxiliary_rotors"], "auxiliary")
    add_rotor_frames(path, model, legacy_entries, "legacy")
    add_rotor_frames(path, model, aux_entries, "auxiliary")
    tip_name = tip_frame(path, model, settings["tool"])
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    if not np.allclose(data.oMf[model.getFrameId(base)].homogeneous, np.eye(4)):
        raise PlatformError(path, f"base_link '{base}' must coincide with the root joint frame")
    airframe = MassProperties.of(model.inertias[1])
    added = add_part_masses(path, model, placed_parts(settings, legacy_entries, aux_entries))

    body = model.inertias[1]
    inertia = np.array(body.inertia)
    check_inertia(urdf, inertia, "total inertia about the CoM")
    tip = None
    if tip_name is not None:
        tip = frame_placement(path, model, data, tip_name, "[tool]").translation.copy()

    legacy = rotors(path, model, data, legacy_entries, "legacy", link_axes)
    auxiliary = rotors(path, model, data, aux_entries, "auxiliary", link_axes)
    if not legacy:
        raise PlatformError(path, "no [[legacy_rotors]] given")
    rank = allocation_rank(legacy, np.array(body.lever))
    if rank < 4:
        raise PlatformError(path, f"the {len(legacy)} legacy rotors' [f_z, tau_x, tau_y, tau_z] "
                                  f"allocation has rank {rank} < 4: they cannot produce thrust "
                                  "and roll, pitch and yaw torques independently")
    if declared_outputs:
        auxiliary_outputs, allocation = outputs(path, settings["outputs"], len(auxiliary),
                                                tip is not None)
    else:
        auxiliary_outputs, allocation = (), str(settings["outputs"]["allocation"])
    return Platform(
        name=str(settings.get("name", path.stem)),
        platform_file=path,
        urdf_path=urdf,
        base_frame=base,
        mass=float(body.mass),
        com=np.array(body.lever),
        inertia=inertia,
        gravity=gravity,
        legacy_rotors=legacy,
        auxiliary_rotors=auxiliary,
        tip=tip,
        tip_frame=tip_name,
        package_dirs=package_dirs(),
        auxiliary_outputs=auxiliary_outputs,
        allocation=allocation,
        model=model,
        settings=settings,
        urdf_text=source.text,
        xacro_args=source.xacro_args,
        locked_joints=lock_values,
        added_parts=added,
        airframe=airframe,
    )
