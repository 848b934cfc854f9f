"""Platform files: the TOML a user writes beside a URDF, where it is found and how it inherits.

A platform file may ``extends = "other.toml"`` (a path relative to the file that says it) or
``extends = "quad_io"`` (a bundled platform by name) to inherit every key it does not set (tables
merge, lists replace). Every relative path of a file (``urdf``) is resolved against that file's
own folder before the files merge, so a chain may cross folders at any depth up to
:data:`MAX_EXTENDS_DEPTH`. A ``urdf`` may also be a ``package://PKG/...`` URI, resolved through
:func:`package_dirs` (e.g. the robots of ``example-robot-data``, used as they are installed).
"""

from __future__ import annotations

from importlib import metadata, resources
from pathlib import Path
from typing import Any

from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.inputs import read_toml_file
from ioext_pin.schema import REQUIRED, Key, Schema, did_you_mean, non_negative, one_of, positive

__all__ = [
    "URDF_DIR", "BUNDLED_PLATFORMS", "BUNDLED_MANIPULATORS", "AUXILIARY_OUTPUTS", "TIP_OUTPUTS",
    "ALLOCATIONS", "SPINS", "JOINT_ACTUATORS", "INTERNAL_VELOCITIES", "PLATFORM_SCHEMA",
    "MAX_EXTENDS_DEPTH", "bundled_platform", "platform_path",
    "package_dirs", "resolve_uri", "resolved", "read_platform_file",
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
    "iris_io": "iris_io.toml",
}
#: The bundled aerial manipulators (platform files with ``[[joints]]``), by name as above.
BUNDLED_MANIPULATORS = {
    "borinot_fa2": "borinot_fa2.toml",
    "borinot_fa2_com": "borinot_fa2_com.toml",
    "hextilt_fa5": "hextilt_fa5.toml",
    "hextilt_fa5_com": "hextilt_fa5_com.toml",
}
_BUNDLED = {**BUNDLED_PLATFORMS, **BUNDLED_MANIPULATORS}
#: Longest ``extends`` chain (files): deeper chains are refused in one line.
MAX_EXTENDS_DEPTH = 32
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
#: ``spin`` of a rotor: +1 counter-clockwise about its thrust axis, -1 clockwise.
SPINS = {"ccw": 1, "cw": -1}

_MASS_KEYS = (
    Key("mass", "number", unit="kg", check=non_negative,
        doc="mass of the added part (placement only; default 0): enters the Pinocchio model"),
    Key("inertia", "vector3", unit="kg m^2", doc="principal moments [ixx, iyy, izz] of the added "
        "part about its own centre, in the parent link's axes (default: a point mass)"),
)
_ROTOR_SCHEMA = Schema("rotor", (
    Key("frame", "string", doc="URDF frame of the rotor (declared by frame)"),
    Key("link", "string", doc="URDF link of the rotor on a locked joint (declared by link; "
        "axis default: the joint's axis)"),
    Key("name", "string", doc="rotor name (default: its frame; by placement: the added frame)"),
    Key("parent", "string", doc="parent link (declared by placement, with xyz)"),
    Key("xyz", "vector3", unit="m", doc="position in the parent link's frame (by placement)"),
    Key("axis", "vector3", doc="thrust axis: in the rotor frame (by frame/link) or the parent "
        "link's frame (by placement); default +z (by link: the joint's axis)"),
    Key("spin", "string", REQUIRED, check=one_of(*SPINS), doc="'ccw' or 'cw' about the axis"),
    Key("drag_torque_per_thrust", "number", 0.0, "m", check=non_negative,
        doc="k: reaction torque -spin k thrust axis"),
    Key("thrust_min", "number", REQUIRED, "N", doc="lowest thrust"),
    Key("thrust_max", "number", REQUIRED, "N", doc="highest thrust (> thrust_min)"),
    *_MASS_KEYS,
))
#: ``[[joints]] actuator``: ``"torque"`` (the outer loop commands the joint torque) or
#: ``"servo"`` (a position loop of stated bandwidth: the outer loop commands its reference).
JOINT_ACTUATORS = ("torque", "servo")
#: ``[manipulator] internal_velocity``: the velocity the certified flight controller regulates
#: (``"base"``: its own frame's origin, where its IMU is; ``"com"``: the whole robot's CoM).
INTERNAL_VELOCITIES = ("base", "com")
_JOINT_SCHEMA = Schema("joint", (
    Key("name", "string", REQUIRED, doc="URDF joint (revolute or prismatic) that stays free"),
    Key("alias", "string", doc="short name in states and outputs (q_ALIAS; default: name)"),
    Key("actuator", "string", REQUIRED, check=one_of(*JOINT_ACTUATORS),
        doc="'torque' (the joint torque is commanded) or 'servo' (a position loop)"),
    Key("bandwidth", "number", unit="rad/s", check=positive,
        doc="servo: natural frequency of the position loop (required for a servo)"),
    Key("damping_ratio", "number", 1.0, check=positive, doc="servo: damping ratio of the loop"),
    Key("integrators", "integer", 0, check=lambda v: None if v in (0, 1, 2) else
        f"must be 0, 1 or 2, got {v}", doc="integrators on the joint's command (0: the "
        "torque or servo reference is the input; 2: its second derivative)"),
    Key("limits", "range", unit="rad or m",
        doc="position range (default and bound: the URDF's limits)"),
    Key("effort", "number", unit="N m or N", check=positive,
        doc="torque limit (default and bound: the URDF's effort)"),
    Key("max_velocity", "number", 3.0, "rad/s or m/s", check=positive,
        doc="joint speed of the operating envelope (bounded by the URDF's velocity limit)"),
    Key("home", "number", unit="rad or m",
        doc="home position (default: the SRDF's 'home' group state, else 0)"),
))
#: Every key of a platform file (types, units, defaults, docs): ``ioext platform --keys``.
PLATFORM_SCHEMA = Schema("platform file", (
    Key("name", "string", doc="display name (default: the file's stem)"),
    Key("extends", "string", doc="platform file this one inherits from, relative to this file, "
        "or a bundled name (tables merge, lists replace)"),
    Key("urdf", "string", REQUIRED, doc="the URDF or .urdf.xacro, relative to this file, or "
        "package://PKG/..."),
    Key("xacro_args", "table", {}, doc="arguments of a .urdf.xacro (name = value)"),
    Key("base_link", "string", REQUIRED, doc="root link of the URDF: the body frame"),
    Key("gravity", "number", 9.81, "m/s^2", check=positive, doc="along world -z"),
    Key("lock_joints", "strings", [], doc="movable URDF joints held fixed (rotors, gimbal, "
        "landing gear), at 0 unless [lock_configuration] says otherwise"),
    Key("lock_configuration", "table", {}, unit="rad or m",
        doc="position of a locked joint (name = value)"),
    Key("legacy_rotors", "tables", REQUIRED, schema=_ROTOR_SCHEMA,
        doc="rotors mixed by the certified controller"),
    Key("auxiliary_rotors", "tables", [], schema=_ROTOR_SCHEMA, doc="the added rotors"),
    Key("tool", "table", {}, doc="tool tip (absent: no tool)", schema=Schema("[tool]", (
        Key("tip_frame", "string", doc="URDF frame of the tip"),
        Key("parent", "string", doc="link of the tip (with xyz): adds frame tool_tip"),
        Key("xyz", "vector3", unit="m", doc="tip in the parent link's frame"),
        *_MASS_KEYS,
    ))),
    Key("joints", "tables", [], schema=_JOINT_SCHEMA,
        doc="actuated joints of an aerial manipulator's arm (they stay free in the model)"),
    Key("manipulator", "table", {}, doc="aerial manipulator settings",
        schema=Schema("[manipulator]", (
            Key("end_effector", "string", doc="frame of the ee_* outputs (default: the SRDF's "
                "end effector)"),
            Key("internal_velocity", "string", "base", check=one_of(*INTERNAL_VELOCITIES),
                doc="velocity the flight controller regulates: 'base' (its frame) or 'com'"),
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
#: Keys of a platform file that hold a path (resolved against the folder of the file that sets
#: them, before ``extends`` merges the files).
_PATH_KEYS = ("urdf",)


def package_dirs() -> tuple[str, ...]:
    """Directories that resolve ``package://example-robot-data/...`` URIs (meshes, URDFs)."""
    try:
        share = metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
    except metadata.PackageNotFoundError:
        return ()
    return (str(share),) if Path(str(share)).is_dir() else ()


def resolve_uri(uri: str, folder: Path) -> Path:
    """The path a file names: ``package://PKG/rel`` through :func:`package_dirs` (the first
    existing candidate, else the first candidate), a relative path against ``folder``."""
    if uri.startswith("package://"):
        rel = uri[len("package://"):]
        candidates = [Path(d) / rel for d in package_dirs()] or [Path(rel)]
        return next((c for c in candidates if c.exists()), candidates[0])
    path = Path(uri[len("file://"):] if uri.startswith("file://") else uri)
    return path if path.is_absolute() else folder / path


def bundled_platform(name: str = "quad_io") -> Path:
    """Path of a bundled platform file (a key of :data:`BUNDLED_PLATFORMS` or
    :data:`BUNDLED_MANIPULATORS`)."""
    try:
        return URDF_DIR / _BUNDLED[name]
    except KeyError:
        raise ConfigError(f"unknown bundled platform {name!r}{did_you_mean(name, tuple(_BUNDLED))}"
                          f"; choose one of {', '.join(_BUNDLED)}") from None


def resolved(path: Path) -> Path:
    """``path`` made absolute with its links resolved; a link loop is one line."""
    try:
        return path.resolve()
    except (RuntimeError, OSError):  # RuntimeError: "Symlink loop" before Python 3.13
        raise PlatformError(path, "cannot resolve the path: symbolic-link loop (too many levels "
                            "of symbolic links)") from None


def platform_path(name_or_path: str | Path | None, base: str | Path = ".") -> Path:
    """The platform file a user named: a bundled name (``hexa_io``, see
    :data:`BUNDLED_PLATFORMS`, given as a string) is the bundled platform whatever the current
    folder holds (a file or folder of that name there does not replace it: write a path,
    ``./hexa_io.toml``, for a file of your own), else a path (relative to ``base``); ``None`` is
    the bundled nominal Quad-IO.

    Examples
    --------
    >>> platform_path("hexa_io").name, platform_path(None).name
    ('hexa_io.toml', 'quad_io.toml')
    """
    if name_or_path is None:
        return bundled_platform()
    if isinstance(name_or_path, str) and name_or_path in _BUNDLED:
        return bundled_platform(name_or_path)
    path = Path(name_or_path)
    if not path.is_absolute():
        path = Path(base) / path
    if isinstance(name_or_path, str) and not path.exists() and Path(name_or_path).name == \
            name_or_path and not Path(name_or_path).suffix:
        hint = did_you_mean(name_or_path, tuple(_BUNDLED))
        if hint:                            # a bare word close to a bundled name: a typo
            raise PlatformError(path, f"no such file, and no bundled platform {name_or_path!r}"
                                f"{hint}")
    return resolved(path)


def _parent_file(path: Path, parent: str) -> Path:
    """The file ``extends = parent`` in ``path`` names: a bundled name, else a path relative to
    ``path``'s folder."""
    if parent in _BUNDLED:
        return resolved(bundled_platform(parent))
    return resolved(path.parent / parent)


def read_platform_file(path: Path) -> dict[str, Any]:
    """The merged table of the platform file ``path`` and the files it ``extends`` (not yet
    validated), each file's path keys resolved against that file's own folder.

    Raises
    ------
    PlatformError
        One line: an unreadable file or invalid TOML, an ``extends`` that is not a string, names
        a missing file, forms a cycle, or chains more than :data:`MAX_EXTENDS_DEPTH` files.
    """
    chain: list[tuple[Path, dict[str, Any]]] = []
    current: Path | None = resolved(path)
    while current is not None:
        if any(current == seen for seen, _ in chain):
            names = " -> ".join(p.name for p, _ in chain) + f" -> {current.name}"
            raise PlatformError(path, f"'extends' forms a cycle ({names})")
        if len(chain) == MAX_EXTENDS_DEPTH:
            raise PlatformError(path, f"'extends' chains more than {MAX_EXTENDS_DEPTH} files")
        try:
            data = read_toml_file(current, "platform file")
        except ConfigError as exc:  # one line naming the file: keep PlatformError's "<path>: ..."
            raise PlatformError(current, str(exc).removeprefix(
                f"platform file {current}: ")) from None
        for key in _PATH_KEYS:
            value = data.get(key)
            if isinstance(value, str) and not value.startswith("package://"):
                data[key] = str(resolve_uri(value, current.parent))
        parent = data.pop("extends", None)
        chain.append((current, data))
        if parent is None:
            current = None
        elif not isinstance(parent, str):
            raise PlatformError(current, "'extends' must be a file name or a bundled platform")
        else:
            nxt = _parent_file(current, parent)
            if not nxt.is_file():
                raise PlatformError(current, f"'extends' names {parent!r}: no such file "
                                             f"({nxt})")
            current = nxt
    merged: dict[str, Any] = {}
    for _, data in reversed(chain):
        for key, value in data.items():
            if isinstance(value, dict) and isinstance(merged.get(key), dict):
                merged[key] = {**merged[key], **value}
            else:
                merged[key] = value
    return merged
