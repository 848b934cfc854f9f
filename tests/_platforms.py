"""Platform files that are not ours, written into a temporary folder (copies of the bundled
Quad-IO with the URDF edited): tilted and offset auxiliary rotors, a heavier airframe."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

from ioext_pin.platforms.model import bundled_platform

AUX_X = '<origin xyz="-0.25 0 0" rpy="0 1.5707963267948966 0"/>'
AUX_Y = '<origin xyz="0 -0.25 0" rpy="-1.5707963267948966 0 0"/>'
INERTIAL = ('<mass value="2.25"/>\n'
            '      <inertia ixx="0.0207" ixy="0" ixz="0" iyy="0.0207" iyz="0" izz="0.0207"/>')


def write_platform(folder: Path, name: str, replacements: dict[str, str]) -> Path:
    """A copy of ``urdf/quad_io.{toml,urdf}`` named ``name`` with URDF text replaced."""
    source = bundled_platform("quad_io")
    urdf = source.with_suffix(".urdf").read_text()
    for old, new in replacements.items():
        assert old in urdf, old
        urdf = urdf.replace(old, new)
    (folder / f"{name}.urdf").write_text(urdf)
    toml = source.read_text().replace('urdf = "quad_io.urdf"', f'urdf = "{name}.urdf"')
    toml = toml.replace('name = "Quad-IO"', f'name = "{name}"')
    path = folder / f"{name}.toml"
    path.write_text(toml)
    for mesh in source.parent.glob("*.dae"):
        shutil.copy(mesh, folder)
    return path


def tilted_platform(folder: Path) -> Path:
    """Auxiliary rotors tilted (aux_x 30 deg from +x toward body +z, aux_y 20 deg in azimuth)
    and mounted a few cm off the CoM."""
    pitch = math.radians(90.0 - 30.0)
    yaw = math.radians(20.0)
    return write_platform(folder, "tilted", {
        AUX_X: f'<origin xyz="-0.25 0.03 0.02" rpy="0 {pitch!r} 0"/>',
        AUX_Y: f'<origin xyz="0.02 -0.25 -0.03" rpy="-1.5707963267948966 0 {yaw!r}"/>'})


def heavy_platform(folder: Path) -> Path:
    """A 3.5 kg airframe with inertia diag(0.03, 0.04, 0.06) kg m^2."""
    return write_platform(folder, "heavy", {INERTIAL: (
        '<mass value="3.5"/>\n'
        '      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.06"/>')})


def offset_com_platform(folder: Path) -> Path:
    """The nominal airframe with its CoM 3 cm forward and 2 cm below the base-link origin."""
    return write_platform(folder, "offset_com", {
        '<origin xyz="0 0 0" rpy="0 0 0"/>\n      <mass value="2.25"/>':
        '<origin xyz="0.03 0 -0.02" rpy="0 0 0"/>\n      <mass value="2.25"/>'})
