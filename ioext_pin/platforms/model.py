"""Platforms: a platform file (TOML) plus its URDF, loaded into Pinocchio.

A URDF has no notion of a rotor, so a small platform file next to it names the URDF, its root
link, the legacy and auxiliary rotors, rotor constants and limits, the tool tip and the declared
auxiliary outputs. A platform file may ``extends = "other.toml"`` to inherit every key it does not
set (tables merge, lists replace).

A rotor (``[[legacy_rotors]]``, ``[[auxiliary_rotors]]``) is declared either

- by frame: ``frame = "FRAME"`` of the URDF; thrust along the frame's z axis, or ``axis = [x, y,
  z]`` expressed in that frame; or
- by placement, for vendor URDFs that have no rotor frames: ``parent = "LINK"``, ``xyz = [x, y,
  z]`` (m, in the parent link's frame) and ``axis = [ax, ay, az]`` (in the parent link's frame,
  default +z); the tool adds a frame named after the rotor (``name``, default
  ``legacy_1``/``auxiliary_1``...) to the Pinocchio model, with its z axis along the thrust.

The tool tip likewise: ``[tool] tip_frame = "FRAME"`` or ``[tool] parent = "LINK"``, ``xyz = [...]``
(adds the frame ``tool_tip``).

``[outputs] auxiliary = [...]`` declares the auxiliary outputs ``y2`` from
:data:`AUXILIARY_OUTPUTS` (default ``["phi", "theta"]``, only with exactly two auxiliary rotors);
``[outputs] allocation`` chooses the right inverse used when there are more auxiliary rotors than
auxiliary outputs (:data:`ALLOCATIONS`).

Only kinematics and inertias are read from the URDF (``pinocchio.buildModelFromUrdf``): visual and
collision meshes are never loaded, so a mesh path that does not exist here never stops a command.

Everything physical is derived from Pinocchio, not by re-reading the XML: total mass, CoM and
inertia about the CoM of the (single) rigid body, the tool-tip placement, and every rotor's
position and axis in the body frame. Frames: the body frame is the root link's frame.
"""

from __future__ import annotations

import dataclasses
import math
from xml.etree import ElementTree
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from importlib import metadata, resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.inputs import read_text_file, read_toml_file
from ioext_pin.schema import REQUIRED, Key, Schema, did_you_mean, non_negative, one_of, positive

__all__ = [
    "Rotor",
    "TrimThrust",
    "ThrustDemand",
    "Platform",
    "load_platform",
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
]

#: The bundled robot descriptions: the source tree's top-level ``urdf/`` folder, shipped in the
#: wheel as the package ``ioext_pin.urdf`` (see ``setup.py``).
URDF_DIR = Path(str(resources.files("ioext_pin.urdf")))
BUNDLED_PLATFORMS = {
    "quad_io": "quad_io.toml",
    "quad_io_tool": "quad_io_tool.toml",
    "quad_io_tool_tip": "quad_io_tool_tip.toml",
    "hexa_io": "hexa_io.toml",
    "quad_io_single": "quad_io_single.toml",
}
#: Tool-tip outputs: world position (m) and velocity (m/s) of the tip; need a tool tip.
TIP_OUTPUTS = ("tip_px", "tip_py", "tip_pz", "tip_vx", "tip_vy", "tip_vz")
#: Auxiliary outputs a platform file may declare in ``[outputs] auxiliary`` (name -> meaning).
AUXILIARY_OUTPUTS = {
    "phi": "roll angle (rad)",
    "theta": "pitch angle (rad)",
    **{name: f"tool-tip world {'position' if name[4] == 'p' else 'velocity'} {name[5]} "
             f"({'m' if name[4] == 'p' else 'm/s'})" for name in TIP_OUTPUTS},
}
#: ``[outputs] allocation``: the right inverse of a wide Γ (more auxiliary rotors than outputs).
#: ``"min_norm"``: minimum Euclidean norm of u; ``"thrust_range"``: minimum norm with each
#: auxiliary input scaled by its rotor's half thrust range relative to the mean half range
#: (rotors with a wider range take a larger share; the same as min_norm for equal ranges).
ALLOCATIONS = ("min_norm", "thrust_range")
_DEFAULT_AUXILIARY_OUTPUTS = ("phi", "theta")
_SPINS = {"ccw": 1, "cw": -1}

_ROTOR_SCHEMA = Schema("rotor", (
    Key("frame", "string", doc="URDF frame of the rotor (declared by frame)"),
    Key("name", "string", doc="rotor name (default: its frame; by placement: the added frame)"),
    Key("parent", "string", doc="parent link (declared by placement, with xyz)"),
    Key("xyz", "vector3", unit="m", doc="position in the parent link's frame (by placement)"),
    Key("axis", "vector3", [0.0, 0.0, 1.0], doc="thrust axis: in the rotor frame (by frame) or "
        "the parent link's frame (by placement)"),
    Key("spin", "string", REQUIRED, check=one_of(*_SPINS), doc="'ccw' or 'cw' about the axis"),
    Key("drag_torque_per_thrust", "number", 0.0, "m", check=non_negative,
        doc="k: reaction torque -spin k thrust axis"),
    Key("thrust_min", "number", REQUIRED, "N", doc="lowest thrust"),
    Key("thrust_max", "number", REQUIRED, "N", doc="highest thrust (> thrust_min)"),
))
#: Every key of a platform file (types, units, defaults, docs): ``ioext platform --keys``.
PLATFORM_SCHEMA = Schema("platform file", (
    Key("name", "string", doc="display name (default: the file's stem)"),
    Key("extends", "string", doc="platform file this one inherits from (tables merge, lists "
        "replace)"),
    Key("urdf", "string", REQUIRED, doc="the URDF, relative to this file"),
    Key("base_link", "string", REQUIRED, doc="root link of the URDF: the body frame"),
    Key("gravity", "number", 9.81, "m/s^2", check=positive, doc="along world -z"),
    Key("legacy_rotors", "tables", REQUIRED, schema=_ROTOR_SCHEMA,
        doc="rotors mixed by the certified controller"),
    Key("auxiliary_rotors", "tables", [], schema=_ROTOR_SCHEMA, doc="the added rotors"),
    Key("tool", "table", {}, doc="tool tip (absent: no tool)", schema=Schema("[tool]", (
        Key("tip_frame", "string", doc="URDF frame of the tip"),
        Key("parent", "string", doc="link of the tip (with xyz): adds frame tool_tip"),
        Key("xyz", "vector3", unit="m", doc="tip in the parent link's frame"),
    ))),
    Key("outputs", "table", {}, doc="declared auxiliary outputs", schema=Schema("[outputs]", (
        Key("auxiliary", "strings", doc="auxiliary outputs (default [\"phi\", \"theta\"] "
            "with 2 auxiliary rotors)"),
        Key("allocation", "string", "min_norm", check=one_of(*ALLOCATIONS),
            doc="right inverse of a wide Gamma"),
    ))),
    Key("mount_study", "table", {}, doc="default study of `ioext map --mount`",
        schema=Schema("[mount_study]", (
            Key("x", "string", doc="swept parameter ROTOR.azimuth|elevation|dx|dy|dz"),
            Key("y", "string", doc="second swept parameter"),
            Key("range_x", "range", unit="deg or m", doc="range of x"),
            Key("range_y", "range", unit="deg or m", doc="range of y"),
        ))),
))


def _frozen(array: Any, shape: tuple[int, ...]) -> np.ndarray:
    out = np.array(array, dtype=float).reshape(shape)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Rotor:
    """One rotor: a thrust ``f`` (N) along ``axis`` applied at ``position`` (body frame).

    ``spin`` is +1 for counter-clockwise rotation about ``axis``, -1 for clockwise; the rotor's
    reaction torque is ``-spin * drag_torque_per_thrust * f * axis`` (N m).
    """

    name: str
    frame: str
    role: str
    position: np.ndarray
    axis: np.ndarray
    spin: int
    drag_torque_per_thrust: float
    thrust_min: float
    thrust_max: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _frozen(self.position, (3,)))
        object.__setattr__(self, "axis", _frozen(self.axis, (3,)))

    def wrench_per_thrust(self, about: np.ndarray | None = None) -> np.ndarray:
        """Body-frame wrench ``[force; torque about `about`]`` per newton of thrust (shape (6,))."""
        about = np.zeros(3) if about is None else np.asarray(about, dtype=float)
        torque = np.cross(self.position - about, self.axis)
        torque = torque - self.spin * self.drag_torque_per_thrust * self.axis
        return np.concatenate([self.axis, torque])


@dataclass(frozen=True)
class TrimThrust:
    """One rotor's thrust (N) at hover trim and its range ``[thrust_min, thrust_max]``."""

    name: str
    role: str
    thrust: float
    thrust_min: float
    thrust_max: float

    @property
    def within_limits(self) -> bool:
        return self.thrust_min <= self.thrust <= self.thrust_max

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "role": self.role, "thrust_N": self.thrust,
                "limits_N": [self.thrust_min, self.thrust_max],
                "within_limits": self.within_limits}


@dataclass(frozen=True)
class ThrustDemand:
    """The thrust range (N) a rotor must produce over an envelope, and its own range."""

    name: str
    role: str
    low: float
    high: float
    thrust_min: float
    thrust_max: float

    @property
    def within_limits(self) -> bool:
        return self.thrust_min <= self.low and self.high <= self.thrust_max

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "role": self.role, "demand_N": [self.low, self.high],
                "limits_N": [self.thrust_min, self.thrust_max],
                "within_limits": self.within_limits}


def allocation_rank(rotors: tuple[Rotor, ...], about: np.ndarray) -> int:
    """Rank of the ``[f_z, tau_x, tau_y, tau_z]`` allocation of ``rotors`` about ``about`` (<= 4).

    Rank 4 means the rotors produce collective thrust and roll, pitch and yaw torques
    independently (what the certified internal controller needs).
    """
    if not rotors:
        return 0
    return int(np.linalg.matrix_rank(wrench_matrix(rotors, about)[2:6]))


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
        adds for placement-declared rotors and tool tip (treat as read-only).
    settings : the merged platform file, for sections other modules read (e.g. ``mount_study``).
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
    auxiliary_outputs: tuple[str, ...] = _DEFAULT_AUXILIARY_OUTPUTS
    allocation: str = "min_norm"

    def __post_init__(self) -> None:
        object.__setattr__(self, "com", _frozen(self.com, (3,)))
        object.__setattr__(self, "inertia", _frozen(self.inertia, (3, 3)))
        if self.tip is not None:
            object.__setattr__(self, "tip", _frozen(self.tip, (3,)))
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
            root = ET.parse(self.urdf_path).getroot()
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
        _check_inertia(self.platform_file, inertia, "mismatched inertia")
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
        }


def wrench_matrix(rotors: tuple[Rotor, ...], about: np.ndarray) -> np.ndarray:
    """(6, n) body-frame ``[force; torque about `about`]`` per unit thrust of each rotor."""
    if not rotors:
        return np.zeros((6, 0))
    return np.column_stack([r.wrench_per_thrust(about) for r in rotors])


def package_dirs() -> tuple[str, ...]:
    """Directories that resolve ``package://example-robot-data/...`` mesh URIs."""
    try:
        share = metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
    except metadata.PackageNotFoundError:
        return ()
    return (str(share),) if Path(str(share)).is_dir() else ()


def bundled_platform(name: str = "quad_io") -> Path:
    """Path of a bundled platform file (a key of :data:`BUNDLED_PLATFORMS`)."""
    try:
        return URDF_DIR / BUNDLED_PLATFORMS[name]
    except KeyError:
        raise ConfigError(f"unknown bundled platform {name!r}; choose one of "
                          f"{', '.join(BUNDLED_PLATFORMS)}") from None


def platform_path(name_or_path: str | Path | None, base: str | Path = ".") -> Path:
    """The platform file a user named: a bundled name (``hexa_io``, see
    :data:`BUNDLED_PLATFORMS`) unless a file of that name exists, else a path (relative to
    ``base``); ``None`` is the bundled nominal Quad-IO.

    Examples
    --------
    >>> platform_path("hexa_io").name, platform_path(None).name
    ('hexa_io.toml', 'quad_io.toml')
    """
    if name_or_path is None:
        return bundled_platform()
    path = Path(name_or_path)
    if not path.is_absolute():
        path = Path(base) / path
    if str(name_or_path) in BUNDLED_PLATFORMS and not path.exists():
        return bundled_platform(str(name_or_path))
    return path.resolve()


def _read_toml(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    if path in chain:
        raise PlatformError(path, "'extends' forms a cycle")
    try:
        data = read_toml_file(path, "platform file")
    except ConfigError as exc:  # one line naming the file: keep PlatformError's "<path>: ..."
        raise PlatformError(path, str(exc).removeprefix(f"platform file {path}: ")) from None
    parent = data.pop("extends", None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise PlatformError(path, "'extends' must be a file name")
    base = _read_toml((path.parent / parent).resolve(), chain + (path,))
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            base[key] = {**base[key], **value}
        else:
            base[key] = value
    return base


def _require(path: Path, table: Mapping[str, Any], key: str, kind: type | tuple[type, ...],
             where: str = "") -> Any:
    if key not in table:
        raise PlatformError(path, f"missing key '{key}'{where}")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, kind):
        raise PlatformError(path, f"key '{key}'{where} has the wrong type ({type(value).__name__})")
    return value


def _check_inertia(path: Path, inertia: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(inertia)) or not np.allclose(inertia, inertia.T, atol=1e-12):
        raise PlatformError(path, f"{what} is not a finite symmetric matrix")
    eig = np.linalg.eigvalsh(inertia)
    if eig.min() <= 0.0:
        raise PlatformError(path, f"{what} is not positive definite (eigenvalues "
                                  f"{np.array2string(eig, precision=4)})")


def _check_urdf_structure(urdf: Path) -> None:
    """What Pinocchio's URDF parser hides, checked on the XML (structure only; the physics is
    read by Pinocchio): every joint names existing links, no link has two parent joints, every
    ``<mass value>`` is a finite number >= 0."""
    try:
        text = read_text_file(urdf, "URDF")
    except ConfigError as exc:
        raise PlatformError(urdf, str(exc).removeprefix(f"URDF {urdf}: ")) from None
    try:
        robot = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise PlatformError(urdf, f"malformed URDF: {exc}") from None
    links = [link.get("name", "") for link in robot.findall("link")]
    parents: dict[str, str] = {}
    for joint in robot.findall("joint"):
        name = joint.get("name", "?")
        ends: dict[str, str] = {}
        for role in ("parent", "child"):
            element = joint.find(role)
            target = None if element is None else element.get("link")
            if target is None or target not in links:
                raise PlatformError(urdf, f"joint '{name}': {role} link {target!r} is not a link "
                                          f"of the URDF{did_you_mean(str(target), links)}")
            ends[role] = target
        child = ends["child"]
        if child in parents:
            raise PlatformError(urdf, f"link '{child}' has two parent joints ('{parents[child]}' "
                                      f"and '{name}'): a URDF is a tree")
        parents[child] = name
    for link in robot.findall("link"):
        mass = link.find("inertial/mass")
        if mass is None:
            continue
        try:
            value = float(mass.get("value", ""))
        except ValueError:
            raise PlatformError(urdf, f"link '{link.get('name')}': mass value "
                                      f"{mass.get('value')!r} is not a number") from None
        if not math.isfinite(value) or value < 0.0:
            raise PlatformError(urdf, f"link '{link.get('name')}' has mass {value}: a mass must "
                                      "be a finite number >= 0 kg")


def _build_model(path: Path, urdf: Path) -> pin.Model:
    if not urdf.is_file():
        raise PlatformError(urdf, f"URDF file not found (named by {path})")
    _check_urdf_structure(urdf)
    try:
        return pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with multi-line text
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise PlatformError(urdf, f"malformed URDF: {first}") from None


def _check_bodies(urdf: Path, model: pin.Model) -> None:
    if model.njoints != 2:
        moving = [model.names[j] for j in range(2, model.njoints)]
        raise PlatformError(urdf, f"a platform must be one rigid body, found movable joints "
                                  f"{', '.join(moving)}")
    for frame in model.frames:
        mass = frame.inertia.mass
        if mass < 0.0 or not np.isfinite(mass):
            raise PlatformError(urdf, f"link '{frame.name}' has non-positive mass {mass}")
        if mass > 0.0:
            eig = np.linalg.eigvalsh(frame.inertia.inertia)
            if eig.min() <= 0.0:
                raise PlatformError(urdf, f"inertia of link '{frame.name}' is not positive "
                                          f"definite (eigenvalues {np.array2string(eig, precision=4)})")
    if model.inertias[1].mass <= 0.0:
        raise PlatformError(urdf, f"non-positive total mass {model.inertias[1].mass}")


def _frame_placement(path: Path, model: pin.Model, data: pin.Data, name: str, where: str) -> pin.SE3:
    if not model.existFrame(name):
        raise PlatformError(path, f"frame '{name}' named in {where} is not in the URDF")
    return data.oMf[model.getFrameId(name)]


def _vector(path: Path, entry: Mapping[str, Any], key: str, where: str,
            default: list[float] | None = None) -> np.ndarray:
    value = entry.get(key, default)
    if value is None:
        raise PlatformError(path, f"missing key '{key}'{where}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise PlatformError(path, f"key '{key}'{where} must be three finite numbers")
    return arr


def _frame_with_z(axis: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``axis``."""
    z = axis / np.linalg.norm(axis)
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _add_frame(path: Path, model: pin.Model, name: str, parent: str, xyz: np.ndarray,
               rotation: np.ndarray, where: str) -> None:
    """Add the operational frame ``name`` at ``xyz`` (m) in the link ``parent``'s frame."""
    if model.existFrame(name):
        raise PlatformError(path, f"{where}: a frame named '{name}' already exists in the URDF "
                                  "(give the rotor another name, or declare it by frame)")
    if not model.existFrame(parent, pin.FrameType.BODY):
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise PlatformError(path, f"{where}: parent link '{parent}' is not in the URDF"
                                  f"{did_you_mean(parent, links)}")
    parent_id = model.getFrameId(parent, pin.FrameType.BODY)
    parent_frame = model.frames[parent_id]
    placement = parent_frame.placement * pin.SE3(rotation, xyz)
    model.addFrame(pin.Frame(name, parent_frame.parentJoint, parent_id, placement,
                             pin.FrameType.OP_FRAME), False)


def _rotor_entries(path: Path, entries: Any, role: str) -> list[Mapping[str, Any]]:
    table = f"{role}_rotors"
    if not isinstance(entries, list) or not all(isinstance(e, Mapping) for e in entries):
        raise PlatformError(path, f"'{table}' must be an array of tables")
    return entries


def _rotor_frame(entry: Mapping[str, Any], role: str, index: int) -> str:
    """The frame a rotor entry reads: its ``frame``, or the one added for its placement."""
    return str(entry["frame"]) if "frame" in entry else str(entry.get("name", f"{role}_{index + 1}"))


def _add_rotor_frames(path: Path, model: pin.Model, entries: list[Mapping[str, Any]],
                      role: str) -> None:
    """Add a frame for every placement-declared rotor (``parent``, ``xyz``, ``axis``)."""
    for index, entry in enumerate(entries):
        where = f"[[{role}_rotors]] #{index + 1}"
        if "frame" in entry:
            if "parent" in entry or "xyz" in entry:
                raise PlatformError(path, f"{where}: declare a rotor by 'frame' or by 'parent' "
                                          "and 'xyz', not both")
            continue
        if "parent" not in entry:
            raise PlatformError(path, f"{where}: needs 'frame' (a URDF frame) or 'parent' and "
                                      "'xyz' (a placement)")
        parent = _require(path, entry, "parent", str, f" in {where}")
        xyz = _vector(path, entry, "xyz", f" in {where}")
        axis = _vector(path, entry, "axis", f" in {where}", [0.0, 0.0, 1.0])
        if np.linalg.norm(axis) < 1e-9:
            raise PlatformError(path, f"rotor '{_rotor_frame(entry, role, index)}' has an axis "
                                      "of zero length")
        _add_frame(path, model, _rotor_frame(entry, role, index), parent, xyz,
                   _frame_with_z(axis), where)


def _rotors(path: Path, model: pin.Model, data: pin.Data, entries: list[Mapping[str, Any]],
            role: str) -> tuple[Rotor, ...]:
    table = f"{role}_rotors"
    rotors = []
    for index, entry in enumerate(entries):
        where = f" in [[{table}]] #{index + 1}"
        frame = _rotor_frame(entry, role, index)
        placement = _frame_placement(path, model, data, frame, f"[[{table}]]")
        # by placement the added frame's z axis is the thrust axis already
        local_axis = (_vector(path, entry, "axis", where, [0.0, 0.0, 1.0]) if "frame" in entry
                      else np.array([0.0, 0.0, 1.0]))
        norm = np.linalg.norm(local_axis)
        if not np.isfinite(norm) or norm < 1e-9:
            raise PlatformError(path, f"rotor '{frame}' has an axis of zero length")
        spin = _require(path, entry, "spin", str, where)
        if spin not in _SPINS:
            raise PlatformError(path, f"rotor '{frame}' spin must be 'ccw' or 'cw', got {spin!r}")
        lo = float(_require(path, entry, "thrust_min", (int, float), where))
        hi = float(_require(path, entry, "thrust_max", (int, float), where))
        if not lo < hi:
            raise PlatformError(path, f"rotor '{frame}' needs thrust_min < thrust_max")
        rotors.append(Rotor(
            name=str(entry.get("name", frame)), frame=frame, role=role,
            position=placement.translation.copy(),
            axis=placement.rotation @ (local_axis / norm),
            spin=_SPINS[spin],
            drag_torque_per_thrust=float(entry["drag_torque_per_thrust"]),
            thrust_min=lo, thrust_max=hi,
        ))
    names = [r.name for r in rotors]
    if len(set(names)) != len(names):
        raise PlatformError(path, f"[[{table}]]: rotor names must be unique, got {names}")
    return tuple(rotors)


def _tip_frame(path: Path, model: pin.Model, tool: Any) -> str | None:
    """The tool-tip frame: ``[tool] tip_frame``, or the frame added for ``[tool] parent/xyz``."""
    if "tip_frame" in tool:
        if "parent" in tool:
            raise PlatformError(path, "[tool]: give 'tip_frame' or 'parent' and 'xyz', not both")
        return str(tool["tip_frame"])
    if "parent" not in tool:
        return None
    parent = _require(path, tool, "parent", str, " in [tool]")
    _add_frame(path, model, "tool_tip", parent, _vector(path, tool, "xyz", " in [tool]"),
               np.eye(3), "[tool]")
    return "tool_tip"


def _outputs(path: Path, table: Any, n_aux: int, has_tip: bool) -> tuple[tuple[str, ...], str]:
    """Declared auxiliary outputs and the allocation of ``[outputs]`` (validated)."""
    allocation = table["allocation"]
    if "auxiliary" not in table:
        if n_aux not in (0, 2):
            raise PlatformError(path, f"{n_aux} auxiliary rotor{'s' if n_aux != 1 else ''}: "
                                      "declare the auxiliary outputs, e.g. [outputs] auxiliary = "
                                      "[\"theta\"] (the default [\"phi\", \"theta\"] needs exactly 2)")
        return (_DEFAULT_AUXILIARY_OUTPUTS if n_aux == 2 else ()), str(allocation)
    names = table["auxiliary"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise PlatformError(path, "[outputs] auxiliary must be a non-empty list of output names")
    vocabulary = [n for n in AUXILIARY_OUTPUTS if has_tip or n not in TIP_OUTPUTS]
    for name in names:
        if name in TIP_OUTPUTS and not has_tip:
            raise PlatformError(path, f"[outputs] auxiliary: '{name}' needs a tool tip ([tool] "
                                      "tip_frame, or parent and xyz)")
        if name not in AUXILIARY_OUTPUTS:
            raise PlatformError(path, f"[outputs] auxiliary: unknown output '{name}'"
                                      f"{did_you_mean(name, vocabulary)} (choose from "
                                      f"{', '.join(vocabulary)})")
    if len(set(names)) != len(names):
        raise PlatformError(path, f"[outputs] auxiliary: duplicate names in {names}")
    return tuple(names), str(allocation)


def load_platform(path: str | Path | None = None) -> Platform:
    """Load a platform file or a bundled platform by name (:func:`platform_path`; default: the
    bundled nominal Quad-IO, ``urdf/quad_io.toml``).

    Raises
    ------
    PlatformError
        Missing or malformed file, unknown frame or link, non-positive mass, inertia not positive
        definite, zero-length rotor axis, legacy rotors whose ``[f_z, tau]`` allocation has rank
        < 4, undeclared or unknown auxiliary outputs; the message names the file and the problem.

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
    try:
        settings = PLATFORM_SCHEMA.validate(_read_toml(path))
    except ConfigError as exc:
        raise PlatformError(path, str(exc)) from None
    urdf = (path.parent / _require(path, settings, "urdf", str)).resolve()
    model = _build_model(path, urdf)
    _check_bodies(urdf, model)
    gravity = float(_require(path, settings, "gravity", (int, float)))
    model.gravity = pin.Motion(np.array([0.0, 0.0, -gravity]), np.zeros(3))

    base = _require(path, settings, "base_link", str)
    if not model.existFrame(base) or model.frames[model.getFrameId(base)].parentJoint != 1:
        raise PlatformError(path, f"base_link '{base}' is not the root link of the URDF")
    legacy_entries = _rotor_entries(path, settings["legacy_rotors"], "legacy")
    aux_entries = _rotor_entries(path, settings["auxiliary_rotors"], "auxiliary")
    _add_rotor_frames(path, model, legacy_entries, "legacy")
    _add_rotor_frames(path, model, aux_entries, "auxiliary")
    tip_frame = _tip_frame(path, model, settings["tool"])
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    if not np.allclose(data.oMf[model.getFrameId(base)].homogeneous, np.eye(4)):
        raise PlatformError(path, f"base_link '{base}' must coincide with the root joint frame")

    body = model.inertias[1]
    inertia = np.array(body.inertia)
    _check_inertia(urdf, inertia, "total inertia about the CoM")
    tip = None
    if tip_frame is not None:
        tip = _frame_placement(path, model, data, tip_frame, "[tool]").translation.copy()

    legacy = _rotors(path, model, data, legacy_entries, "legacy")
    auxiliary = _rotors(path, model, data, aux_entries, "auxiliary")
    if not legacy:
        raise PlatformError(path, "no [[legacy_rotors]] given")
    rank = allocation_rank(legacy, np.array(body.lever))
    if rank < 4:
        raise PlatformError(path, f"the {len(legacy)} legacy rotors' [f_z, tau_x, tau_y, tau_z] "
                                  f"allocation has rank {rank} < 4: they cannot produce thrust "
                                  "and roll, pitch and yaw torques independently")
    outputs, allocation = _outputs(path, settings["outputs"], len(auxiliary),
                                   tip is not None)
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
        tip_frame=tip_frame,
        package_dirs=package_dirs(),
        auxiliary_outputs=outputs,
        allocation=allocation,
        model=model,
        settings=settings,
    )
