"""What a platform file declares on top of its URDF: rotors, the tool tip, their added masses and
the auxiliary outputs.

A rotor (``[[legacy_rotors]]``, ``[[auxiliary_rotors]]``) is declared either

- by frame: ``frame = "FRAME"`` of the URDF; thrust along the frame's z axis, or ``axis = [x, y,
  z]`` expressed in that frame;
- by link: ``link = "LINK"``, a URDF link (typically a propeller on a locked ``continuous``
  joint); thrust along that joint's axis, or ``axis`` in the link's frame; or
- by placement, for vendor URDFs that have no rotor frames: ``parent = "LINK"``, ``xyz = [x, y,
  z]`` (m, in the parent link's frame) and ``axis = [ax, ay, az]`` (in the parent link's frame,
  default +z); the tool adds a frame named after the rotor (``name``, default
  ``legacy_1``/``auxiliary_1``...) to the Pinocchio model, with its z axis along the thrust.

The tool tip likewise: ``[tool] tip_frame = "FRAME"`` or ``[tool] parent = "LINK"``, ``xyz = [...]``
(adds the frame ``tool_tip``). Parts declared by placement take ``mass`` (kg) and optional
principal moments ``inertia = [ixx, iyy, izz]`` (kg m^2, about the part's centre, parent link's
axes); Pinocchio adds them to the parent link's body (``Model.appendBodyToJoint``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ioext_pin.errors import PlatformError
from ioext_pin.platforms.files import AUXILIARY_OUTPUTS, SPINS, TIP_OUTPUTS
from ioext_pin.platforms.rotors import Rotor, frozen
from ioext_pin.schema import did_you_mean

__all__ = ["AddedPart", "DEFAULT_AUXILIARY_OUTPUTS", "require", "rotor_entries",
           "add_rotor_frames", "rotors", "tip_frame", "add_part_masses", "outputs",
           "check_output_names", "frame_placement", "check_inertia"]

DEFAULT_AUXILIARY_OUTPUTS = ("phi", "theta")


@dataclass(frozen=True)
class AddedPart:
    """A part the platform file adds by placement: ``mass`` (kg) at ``position`` (m, body
    frame) with ``inertia`` (3x3, kg m^2, about its own centre, body axes)."""

    name: str
    mass: float
    position: np.ndarray
    inertia: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", frozen(self.position, (3,)))
        object.__setattr__(self, "inertia", frozen(self.inertia, (3, 3)))

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "mass_kg": self.mass, "position_m": self.position.tolist(),
                "inertia_kgm2": self.inertia.tolist()}


def require(path: Path, table: Mapping[str, Any], key: str, kind: type | tuple[type, ...],
            where: str = "") -> Any:
    """``table[key]`` of the type ``kind``, or a one-line :class:`PlatformError`."""
    if key not in table:
        raise PlatformError(path, f"missing key '{key}'{where}")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, kind):
        raise PlatformError(path, f"key '{key}'{where} has the wrong type ({type(value).__name__})")
    return value


def check_inertia(path: Path, inertia: np.ndarray, what: str) -> None:
    """A finite, symmetric, positive-definite 3x3 inertia, or a one-line error."""
    if not np.all(np.isfinite(inertia)) or not np.allclose(inertia, inertia.T, atol=1e-12):
        raise PlatformError(path, f"{what} is not a finite symmetric matrix")
    eig = np.linalg.eigvalsh(inertia)
    if eig.min() <= 0.0:
        raise PlatformError(path, f"{what} is not positive definite (eigenvalues "
                                  f"{np.array2string(eig, precision=4)})")


def frame_placement(path: Path, model: pin.Model, data: pin.Data, name: str,
                    where: str) -> pin.SE3:
    """World placement of the frame ``name`` (after forward kinematics in ``data``)."""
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


def _link_frame(path: Path, model: pin.Model, link: str, where: str,
                what: str = "link") -> int:
    """The BODY frame of the URDF link ``link`` (``what`` names its role in the message)."""
    if not model.existFrame(link, pin.FrameType.BODY):
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise PlatformError(path, f"{where}: {what} '{link}' is not in the URDF"
                                  f"{did_you_mean(link, links)}")
    return int(model.getFrameId(link, pin.FrameType.BODY))


def _add_frame(path: Path, model: pin.Model, name: str, parent: str, xyz: np.ndarray,
               rotation: np.ndarray, where: str) -> None:
    """Add the operational frame ``name`` at ``xyz`` (m) in the link ``parent``'s frame."""
    if model.existFrame(name):
        raise PlatformError(path, f"{where}: a frame named '{name}' already exists in the URDF "
                                  "(give the rotor another name, or declare it by frame)")
    parent_id = _link_frame(path, model, parent, where, "parent link")
    parent_frame = model.frames[parent_id]
    placement = parent_frame.placement * pin.SE3(rotation, xyz)
    model.addFrame(pin.Frame(name, parent_frame.parentJoint, parent_id, placement,
                             pin.FrameType.OP_FRAME), False)


def rotor_entries(path: Path, entries: Any, role: str) -> list[Mapping[str, Any]]:
    """The ``[[ROLE_rotors]]`` tables (validated to be a list of tables)."""
    table = f"{role}_rotors"
    if not isinstance(entries, list) or not all(isinstance(e, Mapping) for e in entries):
        raise PlatformError(path, f"'{table}' must be an array of tables")
    return entries


def _rotor_frame(entry: Mapping[str, Any], role: str, index: int) -> str:
    """The frame a rotor entry reads: its ``frame`` or ``link``, or the one added for its
    placement."""
    for key in ("frame", "link"):
        if key in entry:
            return str(entry[key])
    return str(entry.get("name", f"{role}_{index + 1}"))


def add_rotor_frames(path: Path, model: pin.Model, entries: list[Mapping[str, Any]],
                     role: str) -> None:
    """Add a frame for every placement-declared rotor (``parent``, ``xyz``, ``axis``)."""
    for index, entry in enumerate(entries):
        where = f"[[{role}_rotors]] #{index + 1}"
        given = [k for k in ("frame", "link", "parent") if k in entry]
        if len(given) > 1 or ("xyz" in entry and "parent" not in entry):
            raise PlatformError(path, f"{where}: declare a rotor by 'frame', by 'link' or by "
                                      "'parent' and 'xyz', only one of them")
        if not given:
            raise PlatformError(path, f"{where}: needs 'frame' (a URDF frame), 'link' (a URDF "
                                      "link) or 'parent' and 'xyz' (a placement)")
        if "parent" not in entry:
            if "mass" in entry or "inertia" in entry:
                raise PlatformError(path, f"{where}: 'mass'/'inertia' are for rotors declared "
                                          "by placement (the URDF holds the mass of its links)")
            if "link" in entry:
                _link_frame(path, model, str(entry["link"]), where)
            continue
        parent = require(path, entry, "parent", str, f" in {where}")
        xyz = _vector(path, entry, "xyz", f" in {where}")
        axis = _vector(path, entry, "axis", f" in {where}", [0.0, 0.0, 1.0])
        if np.linalg.norm(axis) < 1e-9:
            raise PlatformError(path, f"rotor '{_rotor_frame(entry, role, index)}' has an axis "
                                      "of zero length")
        _add_frame(path, model, _rotor_frame(entry, role, index), parent, xyz,
                   _frame_with_z(axis), where)


def rotors(path: Path, model: pin.Model, data: pin.Data, entries: list[Mapping[str, Any]],
           role: str, link_axes: Mapping[str, np.ndarray]) -> tuple[Rotor, ...]:
    """The rotors of ``entries`` in the body frame (``data`` after forward kinematics).

    ``link_axes`` maps a link on a locked revolute joint to that joint's axis in the link's
    frame: the default thrust axis of a rotor declared by link.
    """
    table = f"{role}_rotors"
    out = []
    for index, entry in enumerate(entries):
        where = f" in [[{table}]] #{index + 1}"
        frame = _rotor_frame(entry, role, index)
        placement = frame_placement(path, model, data, frame, f"[[{table}]]")
        # by placement the added frame's z axis is the thrust axis already
        if "parent" in entry:
            local_axis = np.array([0.0, 0.0, 1.0])
        elif "link" in entry and "axis" not in entry:
            local_axis = np.array(link_axes.get(frame, [0.0, 0.0, 1.0]), dtype=float)
        else:
            local_axis = _vector(path, entry, "axis", where, [0.0, 0.0, 1.0])
        norm = np.linalg.norm(local_axis)
        if not np.isfinite(norm) or norm < 1e-9:
            raise PlatformError(path, f"rotor '{frame}' has an axis of zero length")
        spin = require(path, entry, "spin", str, where)
        if spin not in SPINS:
            raise PlatformError(path, f"rotor '{frame}' spin must be 'ccw' or 'cw', got {spin!r}")
        lo = float(require(path, entry, "thrust_min", (int, float), where))
        hi = float(require(path, entry, "thrust_max", (int, float), where))
        if not lo < hi:
            raise PlatformError(path, f"rotor '{frame}' needs thrust_min < thrust_max")
        out.append(Rotor(
            name=str(entry.get("name", frame)), frame=frame, role=role,
            position=placement.translation.copy(),
            axis=placement.rotation @ (local_axis / norm),
            spin=SPINS[spin],
            drag_torque_per_thrust=float(entry["drag_torque_per_thrust"]),
            thrust_min=lo, thrust_max=hi,
        ))
    names = [r.name for r in out]
    if len(set(names)) != len(names):
        raise PlatformError(path, f"[[{table}]]: rotor names must be unique, got {names}")
    return tuple(out)


def tip_frame(path: Path, model: pin.Model, tool: Any) -> str | None:
    """The tool-tip frame: ``[tool] tip_frame``, or the frame added for ``[tool] parent/xyz``."""
    if "tip_frame" in tool:
        if "parent" in tool:
            raise PlatformError(path, "[tool]: give 'tip_frame' or 'parent' and 'xyz', not both")
        if "mass" in tool or "inertia" in tool:
            raise PlatformError(path, "[tool]: 'mass'/'inertia' are for a tool declared by "
                                      "placement (the URDF holds the mass of its links)")
        return str(tool["tip_frame"])
    if "parent" not in tool:
        return None
    parent = require(path, tool, "parent", str, " in [tool]")
    _add_frame(path, model, "tool_tip", parent, _vector(path, tool, "xyz", " in [tool]"),
               np.eye(3), "[tool]")
    return "tool_tip"


def _part_inertia(path: Path, entry: Mapping[str, Any], where: str) -> pin.Inertia | None:
    """The added part's inertia about its centre (``None`` when it has no mass)."""
    mass = float(entry.get("mass", 0.0))
    if "inertia" in entry and mass <= 0.0:
        raise PlatformError(path, f"{where}: 'inertia' needs a 'mass' > 0")
    if mass <= 0.0:
        return None
    moments = _vector(path, entry, "inertia", f" in {where}", [0.0, 0.0, 0.0])
    if np.any(moments < 0.0) or any(2.0 * m > moments.sum() * (1 + 1e-12) for m in moments):
        raise PlatformError(path, f"{where}: inertia {moments.tolist()} is not physical (each "
                                  "principal moment >= 0 and at most the sum of the other two)")
    return pin.Inertia(mass, np.zeros(3), np.diag(moments))


def add_part_masses(path: Path, model: pin.Model, parts: list[tuple[str, str, Mapping[str, Any]]]
                    ) -> tuple[AddedPart, ...]:
    """Add the mass of every placement-declared part to its parent link's body.

    ``parts`` holds ``(name, where, entry)`` with the entry's ``parent``, ``xyz``, ``mass`` and
    optional ``inertia``; each massive part is appended to the parent link's joint by
    ``Model.appendBodyToJoint`` at ``parent_frame.placement * SE3(I, xyz)``. Returns the parts in
    the body frame (the root link), for the summary.
    """
    added = []
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    for name, where, entry in parts:
        inertia = _part_inertia(path, entry, where)
        if inertia is None:
            continue
        parent_id = _link_frame(path, model, str(entry["parent"]), where, "parent link")
        parent_frame = model.frames[parent_id]
        local = pin.SE3(np.eye(3), _vector(path, entry, "xyz", f" in {where}"))
        model.appendBodyToJoint(parent_frame.parentJoint, inertia,
                                parent_frame.placement * local)
        world = data.oMf[parent_id] * local
        rotation = world.rotation
        added.append(AddedPart(name, inertia.mass, world.translation.copy(),
                               rotation @ inertia.inertia @ rotation.T))
    return tuple(added)


def outputs(path: Path, table: Any, n_aux: int, has_tip: bool) -> tuple[tuple[str, ...], str]:
    """Declared auxiliary outputs and the allocation of ``[outputs]`` (validated)."""
    allocation = table["allocation"]
    if "auxiliary" not in table:
        if n_aux not in (0, 2):
            raise PlatformError(path, f"{n_aux} auxiliary rotor{'s' if n_aux != 1 else ''}: "
                                      "declare the auxiliary outputs, e.g. [outputs] auxiliary "
                                      "= [\"theta\"] (the default [\"phi\", \"theta\"] needs "
                                      "exactly 2)")
        return (DEFAULT_AUXILIARY_OUTPUTS if n_aux == 2 else ()), str(allocation)
    names = table["auxiliary"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise PlatformError(path, "[outputs] auxiliary must be a non-empty list of output names")
    vocabulary = [n for n in AUXILIARY_OUTPUTS if has_tip or n not in TIP_OUTPUTS]
    for name in names:
        if name in TIP_OUTPUTS and not has_tip:
            raise PlatformError(path, f"[outputs] auxiliary: '{name}' needs a tool tip ([tool] "
                                      "tip_frame, or parent and xyz)")
    return check_output_names(path, names, vocabulary), str(allocation)


def check_output_names(path: Path, names: list[str], vocabulary: Sequence[str]
                       ) -> tuple[str, ...]:
    """``[outputs] auxiliary`` names, each of ``vocabulary`` (one line with "did you mean"
    otherwise) and none twice."""
    for name in names:
        if name not in vocabulary:
            raise PlatformError(path, f"[outputs] auxiliary: unknown output '{name}'"
                                      f"{did_you_mean(name, list(vocabulary))} (choose from "
                                      f"{', '.join(vocabulary)})")
    if len(set(names)) != len(names):
        raise PlatformError(path, f"[outputs] auxiliary: duplicate names in {names}")
    return tuple(str(n) for n in names)
