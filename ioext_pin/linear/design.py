"""Designed error dynamics: the linear system the tracking gains promise (paper eq. control2).

With ``y^(rho) = w`` (Theorem 1) and the tracking law of :mod:`ioext_pin.engine.tracking`, every
output
error ``e_i = yd_i - y_i`` obeys ``e^(r) + L_{r-1} e^(r-1) + ... + L_0 e (+ L_I zeta) = 0``.
:func:`designed_error_dynamics` turns :func:`ioext_pin.engine.tracking.error_dynamics_matrices` into
a
``control.StateSpace`` whose state per output is ``[zeta_i (integral outputs only), e_i, ...,
e_i^(r_i - 1)]``, whose input ``d`` (one per output) is an additive disturbance on ``y^(rho)``
(``y^(rho) = w + d``) and whose outputs are the errors ``e_i``. Non-Hurwitz gains never get this
far: :class:`~ioext_pin.engine.tracking.TrackingGains` raises :class:`~ioext_pin.errors.GainError`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np

from ioext_pin.engine.systems import derivative_name
from ioext_pin.engine.tracking import TrackingGains, error_dynamics_matrices

__all__ = ["DesignedErrorDynamics", "designed_error_dynamics", "error_state_names"]


def error_state_names(gains: TrackingGains) -> tuple[str, ...]:
    """Names of the error states in block order: ``zeta_vx`` (integral), ``e_vx, de_vx, d2e_vx``."""
    names: list[str] = []
    for name, r, li in zip(gains.output_names, gains.relative_degree, gains.integral):
        if li:
            names.append(f"zeta_{name}")
        names += [derivative_name(f"e_{name}", k) for k in range(r)]
    return tuple(names)


@dataclass(frozen=True, eq=False)
class DesignedErrorDynamics:
    """The designed (ideal) error system of one set of tracking gains.

    Attributes
    ----------
    gains : the tracking gains (Hurwitz by construction).
    system : ``control.StateSpace`` ``eps' = A eps + B d``, ``e = C eps`` (module docstring).
    """

    gains: TrackingGains
    system: control.StateSpace

    @property
    def state_names(self) -> tuple[str, ...]:
        """Error state names in block order (see :func:`error_state_names`)."""
        return error_state_names(self.gains)

    @property
    def poles(self) -> np.ndarray:
        """Designed poles (1/s), sorted by real part then imaginary part."""
        return np.sort_complex(np.linalg.eigvals(self.system.A))

    def damping(self) -> list[dict[str, float | list[float]]]:
        """``control.damp``: per pole its natural frequency ``wn`` (rad/s) and damping ``zeta``."""
        wn, zeta, poles = control.damp(self.system, doprint=False)
        order = sorted(zip(wn, zeta, poles), key=lambda r: (float(r[2].real), float(r[2].imag)))
        return [{"pole": [float(p.real), float(p.imag)], "wn": float(w), "zeta": float(z)}
                for w, z, p in order]

    def step(self, timepts: Sequence[float] | np.ndarray) -> control.TimeResponseData:
        """Error response ``e(t)`` to unit steps of the disturbance ``d`` (one per output)."""
        return control.step_response(self.system, timepts=np.asarray(timepts, float))

    def initial(self, timepts: Sequence[float] | np.ndarray,
                error: Sequence[float] | None = None) -> control.TimeResponseData:
        """Error response from an initial output error ``e(0) = error`` (default 1 on every
        output; ``zeta`` and the error derivatives start at 0)."""
        p = len(self.gains.output_names)
        e0 = np.ones(p) if error is None else np.asarray(error, float)
        x0 = np.asarray(self.system.C).T @ e0
        return control.initial_response(self.system, timepts=np.asarray(timepts, float),
                                        initial_state=x0)


def designed_error_dynamics(gains: TrackingGains) -> DesignedErrorDynamics:
    """The designed error system of ``gains`` as a :class:`DesignedErrorDynamics`."""
    A, B, C = error_dynamics_matrices(gains)
    names = error_state_names(gains)
    system = control.StateSpace(A, B, C, np.zeros((C.shape[0], B.shape[1])),
                                states=list(names),
                                inputs=[f"d_{n}" for n in gains.output_names],
                                outputs=[f"e_{n}" for n in gains.output_names],
                                name="designed_error_dynamics")
    return DesignedErrorDynamics(gains=gains, system=system)
