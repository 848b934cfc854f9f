"""Platforms: a platform file (TOML) plus its URDF, loaded into Pinocchio.

A URDF has no notion of a rotor, so a small platform file next to it names the URDF, its root
link, the legacy and auxiliary rotor frames (thrust along each frame's z axis unless ``axis`` is
given in the rotor frame), rotor constants and limits, and the tool-tip frame. A platform file may
``extends = "other.toml"`` to inherit every key it does not set (tables merge, lists replace).

Everything physical is derived from Pinocchio, not by re-reading the XML: total mass, CoM and
inertia about the CoM of the (single) rigid body, the tool-tip placement, and every rotor's
position and axis in the body frame. Frames: the body frame is the root link's frame.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from importlib import metadata
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pinocchio as pin

from ioext_pin.errors import ConfigError, PlatformError

__all__ = [
    "Rotor",
    "Platform",
    "load_platform",
    "bundled_platform",
    "BUNDLED_PLATFORMS",
    "package_dirs",
]

URDF_DIR = Path(__file__).resolve().parents[2] / "urdf"
BUNDLED_PLATFORMS = {
    "quad_io": "quad_io.toml",
    "quad_io_tool": "quad_io_tool.toml",
    "quad_io_tool_tip": "quad_io_tool_tip.toml",
}
_SPINS = {"ccw": 1, "cw": -1}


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
    model : the Pinocchio model with a free-flyer root (treat as read-only).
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

    def __post_init__(self) -> None:
        object.__setattr__(self, "com", _frozen(self.com, (3,)))
        object.__setattr__(self, "inertia", _frozen(self.inertia, (3, 3)))
        if self.tip is not None:
            object.__setattr__(self, "tip", _frozen(self.tip, (3,)))
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))

    @cached_property
    def legacy_wrench(self) -> np.ndarray:
        """(6, n_legacy) body-frame wrench about the CoM per unit thrust of each legacy rotor."""
        return _wrench_matrix(self.legacy_rotors, self.com)

    @cached_property
    def auxiliary_wrench(self) -> np.ndarray:
        """(6, n_aux) body-frame wrench about the CoM per unit thrust of each auxiliary rotor."""
        return _wrench_matrix(self.auxiliary_rotors, self.com)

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
            "urdf": str(self.urdf_path),
            "mass_kg": self.mass,
            "com_m": self.com.tolist(),
            "inertia_kgm2": self.inertia.tolist(),
            "gravity_mps2": self.gravity,
            "tool_tip_m": None if self.tip is None else self.tip.tolist(),
            "rotors": [rotor_row(r) for r in self.legacy_rotors + self.auxiliary_rotors],
        }


def _wrench_matrix(rotors: tuple[Rotor, ...], about: np.ndarray) -> np.ndarray:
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
    """Path of a bundled platform file: ``quad_io``, ``quad_io_tool`` or ``quad_io_tool_tip``."""
    try:
        return URDF_DIR / BUNDLED_PLATFORMS[name]
    except KeyError:
        raise ConfigError(f"unknown bundled platform {name!r}; choose one of "
                          f"{', '.join(BUNDLED_PLATFORMS)}") from None


def _read_toml(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    if path in chain:
        raise PlatformError(path, "'extends' forms a cycle")
    if not path.is_file():
        raise PlatformError(path, "platform file not found")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise PlatformError(path, f"malformed TOML: {exc}") from None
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


def _build_model(path: Path, urdf: Path) -> pin.Model:
    if not urdf.is_file():
        raise PlatformError(urdf, f"URDF file not found (named by {path})")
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


def _rotors(path: Path, model: pin.Model, data: pin.Data, entries: Any, role: str) -> tuple[Rotor, ...]:
    table = f"{role}_rotors"
    if not isinstance(entries, list):
        raise PlatformError(path, f"'{table}' must be an array of tables")
    rotors = []
    for index, entry in enumerate(entries):
        where = f" in [[{table}]] #{index + 1}"
        frame = _require(path, entry, "frame", str, where)
        placement = _frame_placement(path, model, data, frame, f"[[{table}]]")
        local_axis = np.asarray(entry.get("axis", [0.0, 0.0, 1.0]), dtype=float)
        norm = np.linalg.norm(local_axis) if local_axis.shape == (3,) else 0.0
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
            drag_torque_per_thrust=float(entry.get("drag_torque_per_thrust", 0.0)),
            thrust_min=lo, thrust_max=hi,
        ))
    return tuple(rotors)


def load_platform(path: str | Path | None = None) -> Platform:
    """Load a platform file (default: the bundled nominal Quad-IO, ``urdf/quad_io.toml``).

    Raises
    ------
    PlatformError
        Missing or malformed file, unknown frame, non-positive mass, inertia not positive
        definite, zero-length rotor axis; the message names the file and the problem.
    """
    path = bundled_platform() if path is None else Path(path)
    path = path.resolve()
    settings = _read_toml(path)
    urdf = (path.parent / _require(path, settings, "urdf", str)).resolve()
    model = _build_model(path, urdf)
    _check_bodies(urdf, model)
    gravity = float(settings.get("gravity", 9.81))
    if not gravity > 0.0:
        raise PlatformError(path, f"gravity must be positive, got {gravity}")
    model.gravity = pin.Motion(np.array([0.0, 0.0, -gravity]), np.zeros(3))
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))

    base = _require(path, settings, "base_link", str)
    if not model.existFrame(base) or model.frames[model.getFrameId(base)].parentJoint != 1:
        raise PlatformError(path, f"base_link '{base}' is not the root link of the URDF")
    if not np.allclose(data.oMf[model.getFrameId(base)].homogeneous, np.eye(4)):
        raise PlatformError(path, f"base_link '{base}' must coincide with the root joint frame")

    body = model.inertias[1]
    inertia = np.array(body.inertia)
    _check_inertia(urdf, inertia, "total inertia about the CoM")
    tool = settings.get("tool", {})
    tip_frame = tool.get("tip_frame") if isinstance(tool, dict) else None
    tip = None
    if tip_frame is not None:
        tip = _frame_placement(path, model, data, str(tip_frame), "[tool]").translation.copy()

    legacy = _rotors(path, model, data, settings.get("legacy_rotors", []), "legacy")
    auxiliary = _rotors(path, model, data, settings.get("auxiliary_rotors", []), "auxiliary")
    if not legacy:
        raise PlatformError(path, "no [[legacy_rotors]] given")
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
        tip_frame=None if tip_frame is None else str(tip_frame),
        package_dirs=package_dirs(),
        model=model,
        settings=settings,
    )
