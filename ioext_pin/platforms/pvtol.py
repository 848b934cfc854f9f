"""PVTOL: a planar bi-rotor in the paper's four-subsystem form (a second, different instance).

Plant ``z = [px, pz, vx, vz, theta, omega]`` in the vertical x-z plane (z up, gravity ``-g``,
pitch ``theta`` about the y axis, body z axis ``(sin theta, cos theta)``, body x axis
``(cos theta, -sin theta)``): ``v' = (f b_z + f_lat b_x) / m - g e_z``, ``theta' = omega``,
``omega' = tau / J``. The certified internal controller tracks ``y1 = (vx, vz)`` through
``v1 = [d2f, tau]`` (``xi_a1 = [f, df]``, ``rho1 = (3, 3)``); an auxiliary lateral thruster along
body x with a double integrator (``xi_a2 = [f_lat, df_lat]``, ``u2 = d2f_lat``) makes the pitch
``y2 = theta`` (relative degree 2) an output. Inputs ``u = [snap_x, snap_z, d2f_lat]``.
"""

from __future__ import annotations

import casadi as ca

from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.systems import Actuation, AuxiliaryOutput, Plant, compose
from ioext_pin.engine.theorem import IOExtProblem

__all__ = ["load_pvtol", "STATE_NAMES", "MASS", "INERTIA", "GRAVITY"]

MASS, INERTIA, GRAVITY = 1.5, 0.02, 9.81  # kg, kg m^2, m/s^2
STATE_NAMES = ("px", "pz", "vx", "vz", "theta", "omega", "f", "df", "f_lat", "df_lat")


def _envelope() -> Envelope:
    return Envelope.from_mapping({"state": {
        "px": [-10.0, 10.0], "pz": [0.0, 20.0], "vx": [-5.0, 5.0], "vz": [-3.0, 3.0],
        "theta": {"range": [-60.0, 60.0], "unit": "deg"}, "omega": [-3.0, 3.0],
        "f": {"range": [0.3, 2.0], "unit": "weight"}, "df": [-20.0, 20.0],
        "f_lat": [-5.0, 5.0], "df_lat": [-20.0, 20.0]}}, "PVTOL default envelope")


def load_pvtol(mass: float = MASS, inertia: float = INERTIA,
               gravity: float = GRAVITY) -> IOExtProblem:
    """The PVTOL problem with mass (kg), pitch inertia (kg m^2) and gravity (m/s^2)."""
    z = ca.SX.sym("z", 6)
    c1, c2 = ca.SX.sym("c1", 2), ca.SX.sym("c2", 1)
    theta = z[4]
    bz = ca.vertcat(ca.sin(theta), ca.cos(theta))
    bx = ca.vertcat(ca.cos(theta), -ca.sin(theta))
    acc = (c1[0] * bz + c2[0] * bx) / mass - ca.vertcat(0, gravity)
    zdot = ca.vertcat(z[2:4], acc, z[5], c1[1] / inertia)
    plant = Plant.from_dynamics(z, c1, c2, zdot, z[2:4], STATE_NAMES[:6], ("vx", "vz"))
    primary = Actuation.integrator_chains(("f", "tau"), (2, 0))
    auxiliary = Actuation.integrator_chains(("f_lat",), (2,))
    system = compose(plant, primary, auxiliary,
                     AuxiliaryOutput.from_expression(z, z[4], ("theta",)),
                     reference_names=("snap_x", "snap_z"), name="PVTOL (aux: double_integrator)")
    return IOExtProblem(system, weight=mass * gravity, default_envelope=_envelope(),
                        description=system.name)
