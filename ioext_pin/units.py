"""SI units and meanings of the state, input and output names every layer prints or plots.

One table (:func:`state_unit`) for the exported C header's comments, every figure's axis labels
(:func:`ioext_pin.figure_style.axis_label`) and the pages: positions m, velocities m/s, Euler
angles rad (``R = Rz(psi) Ry(theta) Rx(phi)``), body rates rad/s, the collective thrust ``f3``
N and its rate N/s, auxiliary thrusts ``f<k>``, ``df<k>``, ``d2f<k>`` in N, N/s, N/s^2, an aerial
manipulator's end-effector outputs ``ee_p*`` m, ``ee_v*`` m/s, ``ee_phi/theta/psi`` rad (its joint
states' units depend on the joint: :func:`ioext_pin.export.outer_loop.slot_unit`).
"""

from __future__ import annotations

import re

__all__ = ["state_unit"]

_STATE_UNITS = {
    "px": ("m", "position of the body origin, world frame (z up)"),
    "py": ("m", "position of the body origin, world frame (z up)"),
    "pz": ("m", "position of the body origin, world frame (z up)"),
    "vx": ("m/s", "velocity of the body origin, world frame"),
    "vy": ("m/s", "velocity of the body origin, world frame"),
    "vz": ("m/s", "velocity of the body origin, world frame"),
    "phi": ("rad", "roll, R = Rz(psi) Ry(theta) Rx(phi)"),
    "theta": ("rad", "pitch, R = Rz(psi) Ry(theta) Rx(phi)"),
    "psi": ("rad", "yaw, R = Rz(psi) Ry(theta) Rx(phi)"),
    "wx": ("rad/s", "angular velocity, body frame"),
    "wy": ("rad/s", "angular velocity, body frame"),
    "wz": ("rad/s", "angular velocity, body frame"),
    "f3": ("N", "collective thrust of the legacy rotors along body z"),
    "df3": ("N/s", "rate of the collective thrust"),
    **{f"ee_p{a}": ("m", "position of the end-effector frame, world frame") for a in "xyz"},
    **{f"ee_v{a}": ("m/s", "velocity of the end-effector frame's origin, world frame")
       for a in "xyz"},
    **{f"ee_{a}": ("rad", f"{a} of the end-effector frame, R = Rz(psi) Ry(theta) Rx(phi)")
       for a in ("phi", "theta", "psi")},
}
_RATE = {"": "", "d": "/s", "d2": "/s^2"}


def state_unit(name: str) -> tuple[str, str]:
    """``(unit, meaning)`` of a state or input called ``name`` (auxiliary thrusts ``f<k>``,
    ``df<k>``, ``d2f<k>`` in N, N/s, N/s^2); unknown names get the platform model's SI unit."""
    if name in _STATE_UNITS:
        return _STATE_UNITS[name]
    match = re.fullmatch(r"(d2|d|)f(\d+)", name)
    if match:
        return (f"N{_RATE[match.group(1)]}",
                f"thrust of auxiliary rotor {match.group(2)}"
                + ("" if not match.group(1)
                   else f" ({'first' if match.group(1) == 'd' else 'second'}"
                   " time derivative)"))
    return ("SI", "state of the platform model")
