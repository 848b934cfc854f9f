"""The force task over PX4, linearized along the wall normal: why the contact mode grew.

In contact the exact loop over PX4 makes the normal velocity's error polynomial ``(s + pole)^4``
act on the force law's slots (:class:`ioext_pin.sim.reference.ForceReference`); the vehicle
is the mass ``m`` on the wall's linearized Hunt-Crossley stiffness ``K = 1.5 k_c d^0.5`` at
the held force. States: penetration ``x``, normal velocity ``v``, the actuator (thrust)
acceleration ``a`` and its two derivatives, the force integral ``zeta_F`` and the thrust
integral ``zeta_T``; the mirror's order-3 derivative has no ``F''`` and ``l`` no ``F'''`` (the
force a ramp over the tick), the slots are the law's with the loop's ``n (n . F) / m`` and
``n (n . F') / m`` shares. The order-3 slot's damping term ``- D / m`` times the model's
(actuator) jerk ``a'`` (``old``), or the true jerk ``a' - K v / m`` (``fixed``, what
:mod:`ioext_pin.sim.px4_outer` adds). Prints the rightmost eigenvalue per pole.

Run: ``python analysis/px4_contact_mode.py`` (the defaults: Scenario 2's ``quad_io_tool``
(2.3 kg), its wall ``k_c = 1e4 N/m^1.5``, 5 N, the ``[force_task]`` law).
"""

from __future__ import annotations

import argparse

import numpy as np


def contact_matrix(pole: float, fixed: bool, mass: float = 2.3, stiffness: float = 1.0e4,
                   force: float = 5.0, damping: float = 20.0, force_gain: float = 1.0,
                   thrust_factor: float = 0.25) -> np.ndarray:
    """The linear closed loop along the normal (module docstring), states ``[x, v, a, a',
    a'', zeta_F, zeta_T]`` (m, m/s, m/s^2, m/s^3, m/s^4, N s, m/s)."""
    k = 1.5 * stiffness * (force / stiffness) ** (1.0 / 3.0)      # dF/dx at F = force (N/m)
    wk, d = k / mass, damping / mass
    l0, l1, l2, l3 = np.poly(np.full(4, -pole))[1:][::-1]
    k_t = thrust_factor * (l3 * l2 - l1) / l3 ** 2
    A = np.zeros((7, 7))
    A[0, 1], A[1, 0], A[1, 2], A[2, 3], A[3, 4] = 1.0, -wk, 1.0, 1.0, 1.0
    A[5, 0], A[6, 5], A[6, 2] = -k, force_gain / mass, -1.0
    e1 = np.zeros(7)                  # y' - yd': a - F/m - (push + k_T zeta_T - d v - F/m)
    e1[[2, 5, 6, 1]] = 1.0, -force_gain / mass, -k_t, d
    e2 = np.zeros(7)                  # y'' - yd'': a' - F'/m - (-d (a - F/m) - F'/m)
    e2[[3, 2, 0]] = 1.0, d, -d * wk
    e3 = np.zeros(7)                  # y''' (no F'') - yd''': a'' + d jerk
    e3[[4, 3]] = 1.0, d
    if fixed:
        e3[1] -= d * wk               # the true jerk a' - K v / m
    A[4] = -l3 * e3 - l2 * e2 - l1 * e1          # a''' = w (yd'''' = 0 at a held command)
    return A


def main(poles: list[float]) -> None:
    for pole in poles:
        for fixed in (False, True):
            ev = np.linalg.eigvals(contact_matrix(pole, fixed))
            top = ev[np.argmax(ev.real)]
            print(f"pole {pole:5.1f} {'fixed' if fixed else 'old  '}: rightmost "
                  f"{top.real:+.3f} 1/s at {abs(top.imag):5.2f} rad/s")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poles", type=float, nargs="+", default=[6.0, 8.0, 12.0, 20.0])
    main(parser.parse_args().poles)
