"""Platform files written by tests: the bundled Quad-IO file with absolute URDF paths, and rotor
tables as TOML text."""

from __future__ import annotations

from collections.abc import Sequence

from ioext_pin.platforms.model import URDF_DIR


def bundled_text(name: str = "quad_io", urdf: str | None = None) -> str:
    """A bundled platform file's text with its URDF (or ``urdf``) as an absolute path."""
    text = (URDF_DIR / f"{name}.toml").read_text()
    own = text.split('urdf = "', 1)[1].split('"', 1)[0]
    return text.replace(f'urdf = "{own}"', f'urdf = "{URDF_DIR / (urdf or own)}"')


def rotor_table(role: str, name: str, *, limits: tuple[float, float], spin: str = "ccw",
                frame: str | None = None, parent: str | None = None,
                xyz: Sequence[float] | None = None, axis: Sequence[float] | None = None) -> str:
    """One ``[[<role>_rotors]]`` table, declared by frame or by placement."""
    lines = [f"[[{role}_rotors]]", f'name = "{name}"']
    if frame is not None:
        lines.append(f'frame = "{frame}"')
    if parent is not None:
        lines += [f'parent = "{parent}"', f"xyz = {list(map(float, xyz))}"]
    if axis is not None:
        lines.append(f"axis = {list(map(float, axis))}")
    lines += [f'spin = "{spin}"', f"thrust_min = {limits[0]}", f"thrust_max = {limits[1]}"]
    return "\n" + "\n".join(lines) + "\n"
