"""Pole matching, mode identification and observability of a linearized closed loop.

Pole matching: the designed poles are assigned one-to-one to the linearization's eigenvalues
(:func:`scipy.optimize.linear_sum_assignment` on the distances). Designed poles that coincide
(``(s + 2)^3`` of the commercial platform's internal controller, the three identical velocity
chains) are compared as a cluster through the MEAN of their assigned eigenvalues: a Jordan block
of size ``k`` scatters its computed eigenvalues by ``O(u^(1/k))`` (``u`` the unit round-off,
``~5e-6`` for ``k = 3``), whereas their mean (a trace) is perturbed by ``O(u |A|)`` only. The
largest individual distance is reported too (``spread``). Clusters are formed on the designed
side (poles closer than ``cluster_tol`` relative, default ``1e-4``: the computed roots of
``(s + 2)^3`` themselves scatter by ``~1e-5``).

Observability from the tracked outputs: the PBH test, ``rank [lambda I - A; C] < n`` for an
eigenvalue ``lambda`` (rank by SVD, relative tolerance), gives the unobservable modes and their
number; an independent count is ``n - rank O`` with ``O`` the observability matrix of the scaled
pair ``(A / rho(A), C)`` (same rank as ``(A, C)``, powers bounded).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from scipy.optimize import linear_sum_assignment

from ioext_pin.linear.loop import Linearization

__all__ = ["PoleMatch", "match_poles", "Mode", "remaining_modes", "unobservable_dimension",
           "pbh_unobservable", "complex_pairs"]


def complex_pairs(values: np.ndarray) -> list[list[float]]:
    """``[[re, im], ...]`` (JSON-ready)."""
    return [[float(v.real), float(v.imag)] for v in np.asarray(values, complex).ravel()]


@dataclass(frozen=True)
class PoleMatch:
    """Designed poles found among the linearization eigenvalues.

    Attributes
    ----------
    error : max over clusters of coincident designed poles of ``|mean(assigned) - pole|`` (1/s).
    spread : max individual ``|assigned - designed|`` (1/s).
    matched : indices of the eigenvalues assigned to designed poles.
    remaining : indices of the other eigenvalues.
    """

    error: float
    spread: float
    matched: tuple[int, ...]
    remaining: tuple[int, ...]


def match_poles(designed: np.ndarray, eigenvalues: np.ndarray, *,
                cluster_tol: float = 1e-4) -> PoleMatch:
    """Assign ``designed`` poles to ``eigenvalues`` (see the module docstring)."""
    designed = np.asarray(designed, complex)
    eig = np.asarray(eigenvalues, complex)
    rows, cols = linear_sum_assignment(np.abs(designed[:, None] - eig[None, :]))
    assigned = np.empty(len(designed), complex)
    assigned[rows] = eig[cols]
    error = 0.0
    done = np.zeros(len(designed), bool)
    for i, pole in enumerate(designed):
        if done[i]:
            continue
        cluster = np.abs(designed - pole) <= cluster_tol * max(1.0, abs(pole))
        done |= cluster
        error = max(error, float(abs(assigned[cluster].mean() - designed[cluster].mean())))
    spread = float(np.max(np.abs(assigned - designed))) if len(designed) else 0.0
    remaining = tuple(int(j) for j in range(len(eig)) if j not in set(cols.tolist()))
    return PoleMatch(error=error, spread=spread, matched=tuple(int(c) for c in cols),
                     remaining=remaining)


def _rank(M: np.ndarray, rtol: float) -> int:
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > rtol * max(1.0, s[0] if s.size else 0.0)))


def pbh_unobservable(A: np.ndarray, C: np.ndarray, eigenvalue: complex, *,
                     rtol: float = 1e-9) -> int:
    """Number of unobservable modes at ``eigenvalue``: ``n - rank [lambda I - A; C]``."""
    n = A.shape[0]
    M = np.vstack([eigenvalue * np.eye(n) - A, C.astype(complex)])
    return n - _rank(M, rtol)


def unobservable_dimension(A: np.ndarray, C: np.ndarray, *, rtol: float = 1e-9) -> int:
    """``n - rank obsv(A / rho(A), C)``: dimension of the unobservable subspace."""
    rho = max(1.0, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return A.shape[0] - _rank(np.asarray(control.obsv(A / rho, C)), rtol)


@dataclass(frozen=True)
class Mode:
    """A group of non-designed modes of the linearization at one eigenvalue.

    Attributes
    ----------
    eigenvalue : the eigenvalue (1/s).
    dimension : number of directions in the group.
    states : loop states spanning them (row norm of the basis ``>= 10 %`` of the largest,
        largest first), in the loop's state chart ``X``.
    coordinates : the same in the error-coordinate chart ``xi``.
    unobservable : ``True`` for the PBH-unobservable eigenvectors at ``eigenvalue``, ``False``
        for the rest of its generalized eigenspace.
    """

    eigenvalue: complex
    dimension: int
    states: tuple[str, ...]
    coordinates: tuple[str, ...]
    unobservable: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {"eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)],
                "dimension": self.dimension, "states": list(self.states),
                "coordinates": list(self.coordinates), "unobservable": self.unobservable}


def _dominant(basis: np.ndarray, names: tuple[str, ...]) -> tuple[str, ...]:
    """Names whose rows of ``basis`` (columns = directions) carry >= 10 % of the largest norm."""
    mag = np.linalg.norm(np.atleast_2d(basis.T).T, axis=1)
    keep = np.flatnonzero(mag >= 0.1 * mag.max())
    return tuple(names[i] for i in keep[np.argsort(-mag[keep])])


def _null(M: np.ndarray, rtol: float) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of ``M``."""
    _, s, vh = np.linalg.svd(M)
    s = np.concatenate([s, np.zeros(vh.shape[0] - s.size)])
    return vh[s <= rtol * max(1.0, s[0])].conj().T


def remaining_modes(lin: Linearization, match: PoleMatch, state_names: tuple[str, ...], *,
                    rtol: float = 1e-9, cluster_tol: float = 1e-6) -> list[Mode]:
    """The non-designed modes of ``lin``: where they live and whether ``y`` sees them.

    Remaining eigenvalues closer than ``cluster_tol`` are one eigenvalue of algebraic
    multiplicity ``m`` (Jordan blocks scatter). For each: the PBH-unobservable eigenvectors
    (null space of ``[lambda I - A; C]``) form one unobservable :class:`Mode`; the rest of the
    generalized eigenspace (null space of ``(lambda I - A)^m``, orthogonal to those) one
    observable :class:`Mode`.
    """
    A, C = lin.A, lin.C.astype(complex)
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    rest = [complex(eig[j]) for j in match.remaining]
    modes: list[Mode] = []
    while rest:
        group = [z for z in rest if abs(z - rest[0]) <= cluster_tol * max(1.0, abs(rest[0]))]
        rest = [z for z in rest if z not in group]
        lam = complex(np.mean(group))
        if abs(lam.imag) <= cluster_tol:
            lam = complex(lam.real, 0.0)
        shifted = lam * np.eye(n) - A
        blind = _null(np.vstack([shifted, C]), rtol)
        general = _null(np.linalg.matrix_power(shifted, len(group)), 1e-7)
        if blind.shape[1]:
            general = general - blind @ (blind.conj().T @ general)
        u, s, _ = np.linalg.svd(general, full_matrices=False)
        general = u[:, s > 1e-7]
        for basis, unobservable in ((blind, True), (general, False)):
            if basis.shape[1]:
                modes.append(Mode(eigenvalue=lam, dimension=int(basis.shape[1]),
                                  states=_dominant(lin.to_state(basis), state_names),
                                  coordinates=_dominant(basis, lin.coordinate_names),
                                  unobservable=unobservable))
    return modes
