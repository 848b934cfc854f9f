"""The step of a controller with PX4's multicopter controller inside (``[internal] kind =
"px4"``): the controller's law gives the reference slots (and the records, the auxiliary
command), :class:`~ioext_pin.px4.loop.Px4Loop` turns the slots and the plant's state into the
plant's ``v1`` in place of the law's (whose ``v1`` output is a placeholder for this kind).
PX4's allocator is configured for the model platform's legacy rotors (the airframe the user
names; the true plant may differ in mass and inertia, which PX4 does not use)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ioext_pin.errors import ConfigError
from ioext_pin.px4.loop import Airframe, Px4Loop

if TYPE_CHECKING:
    from ioext_pin.sim.controllers import Controller
    from ioext_pin.sim.stepping import ControlOutputs, LawStep

__all__ = ["Px4Step", "slot_offsets"]

PRIMARY = ("vx", "vy", "vz", "psi")


def slot_offsets(output_names: tuple[str, ...], rho1: tuple[int, ...]) -> tuple[int, ...]:
    """Index of order 0 of ``vx, vy, vz, psi`` in the reference slots (output-major, orders
    ``0 .. r`` of every primary output)."""
    names = output_names[:len(rho1)]
    if tuple(names) != PRIMARY or min(rho1) < 1:
        raise ConfigError(f"the px4 internal controller needs the primary outputs "
                          f"{', '.join(PRIMARY)}, got {', '.join(names)}")
    starts = np.concatenate([[0], np.cumsum([r + 1 for r in rho1])[:-1]])
    return tuple(int(s) for s in starts)


class Px4Step:
    """``(t, x, z, delta, contact_force) -> ControlOutputs`` with PX4's ``v1`` (a fresh
    :class:`Px4Loop` per run: PX4 boots with the run)."""

    def __init__(self, controller: Controller, law: LawStep) -> None:
        spec = controller.internal
        assert spec is not None and spec.px4 is not None
        problem = controller.model.problem
        self.law = law
        fastest = min(1.0 / spec.px4.get("IMU_GYRO_RATEMAX"), 1.0 / spec.px4.get("IMU_INTEG_RATE"),
                      spec.px4.get("EKF2_PREDICT_US") * 1e-6)
        if fastest < law.dt * (1.0 - 1e-9):
            raise ConfigError(f"PX4's fastest loop runs every {fastest * 1e3:g} ms, faster than "
                              f"the simulator step dt = {law.dt * 1e3:g} ms: lower dt (or "
                              "IMU_GYRO_RATEMAX)")
        self.loop = Px4Loop(spec.px4, Airframe.from_platform(controller.model.platform),
                            slot_offsets(problem.output_names, tuple(problem.rho1)),
                            spec.motor_time_constant)

    def __call__(self, t: float, x: np.ndarray, z: np.ndarray, delta: np.ndarray,
                 contact_force: np.ndarray) -> ControlOutputs:
        out = self.law(t, x, z, delta, contact_force)
        return out._replace(v1=self.loop.step(float(t), x, out.refs))
