"""Simulation results as data: arrays, status, configuration; NPZ save/load and a plot.

The NPZ layout is the project's run-file contract (read by playback, report and verification):
``t`` (N,) s; ``x`` (N, 18) true-plant state; ``state_names`` (18,); ``y``, ``yd`` (N, 6) outputs
and desired outputs in the order ``vx, vy, vz, psi, phi, theta``; ``u`` (N, 6) outer-loop inputs;
``contact_force`` (N, 3) world-frame force ON the robot at the tool tip; ``tip_position`` (N, 3)
world; ``aux_thrust`` (N, 2) applied auxiliary thrusts (N); ``status`` (str); ``config`` (JSON str).
Arrays are truncated at the first bad step, so a saved run never contains NaN.
"""

from __future__ import annotations

import json
from dataclasses import InitVar, dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.errors import SimulationError

__all__ = ["SimResult", "OUTPUT_NAMES", "ANGLE_OUTPUTS", "wrap_angle", "shade_phase"]

OUTPUT_NAMES = ("vx", "vy", "vz", "psi", "phi", "theta")
ANGLE_OUTPUTS = (3, 4, 5)
_ARRAYS = ("t", "x", "y", "yd", "u", "contact_force", "tip_position", "aux_thrust")


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to [-pi, pi): ``atan2(sin a, cos a)`` computed as
    ``a - 2 pi round(a / 2 pi)`` (same values, no trigonometry)."""
    return angle - (2.0 * np.pi) * np.round(np.asarray(angle) / (2.0 * np.pi))


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run.

    Attributes
    ----------
    t : (N,) sample times (s); sample ``k`` is the state at ``t[k]`` and the inputs held on
        ``[t[k], t[k] + dt)``.
    x : (N, 18) true-plant state (layout of ``state_names``).
    y, yd : (N, 6) outputs and desired outputs (``output_names``; m/s and rad).
    u : (N, 6) outer-loop inputs (zeros for the plain Quad).
    contact_force : (N, 3) force on the robot at the tool tip, world frame (N).
    tip_position : (N, 3) tool-tip position, world frame (m).
    aux_thrust : (N, 2) applied auxiliary thrusts (N), noise and limits included.
    status : ``"completed"``, ``"diverged at t = ... s: <reason>"`` or ``"singular at t = ... s"``.
    config : the full configuration of the run (platform file, controller, scenario, seed, ...).
    verified : (constructor only) True when the caller has already proven every array finite,
        as the simulator's per-block status checks do; skips the O(N) scan, never the shape
        checks. :meth:`load` and other callers leave it False.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    u: np.ndarray
    contact_force: np.ndarray
    tip_position: np.ndarray
    aux_thrust: np.ndarray
    status: str
    config: dict[str, Any] = field(default_factory=dict)
    state_names: tuple[str, ...] = ("px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi",
                                    "wx", "wy", "wz", "f3", "df3", "f1", "f2", "df1", "df2")
    output_names: tuple[str, ...] = OUTPUT_NAMES
    verified: InitVar[bool] = False

    def __post_init__(self, verified: bool) -> None:
        n = len(self.t)
        for name in _ARRAYS:
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape[:1] != (n,):
                raise SimulationError(f"SimResult.{name} has {value.shape[0]} rows, t has {n}")
            if not verified and not np.isfinite(value).all():
                raise SimulationError(f"SimResult.{name} contains non-finite values")
            object.__setattr__(self, name, value)

    @property
    def completed(self) -> bool:
        """True when the run reached its horizon."""
        return self.status == "completed"

    @property
    def t_end(self) -> float:
        """Time of the last valid sample (s)."""
        return float(self.t[-1]) if len(self.t) else 0.0

    @cached_property
    def errors(self) -> np.ndarray:
        """(N, 6) tracking errors ``y - yd`` (read-only); angle differences wrapped to [-pi, pi)."""
        e = self.y - self.yd
        e[:, ANGLE_OUTPUTS] = wrap_angle(e[:, ANGLE_OUTPUTS])
        e.setflags(write=False)
        return e

    @property
    def contact_normal_force(self) -> np.ndarray:
        """(N,) magnitude of the contact force (N)."""
        fx, fy, fz = self.contact_force.T      # np.linalg.norm(axis=1)'s values, 6x faster
        return np.sqrt(fx * fx + fy * fy + fz * fz)

    @property
    def in_contact(self) -> np.ndarray:
        """(N,) boolean contact phase (non-zero contact force)."""
        return self.contact_normal_force > 0.0

    @property
    def peak_contact_force(self) -> float:
        """Largest contact-force magnitude over the run (N)."""
        f = self.contact_normal_force
        return float(f.max()) if len(f) else 0.0

    def error_stats(self, last: float = 10.0) -> dict[str, dict[str, float]]:
        """Per output: mean and standard deviation of ``|e|`` over the run and the mean of ``|e|``
        over the last ``last`` seconds (units of the output)."""
        if len(self.t) == 0:
            return {name: dict.fromkeys(("mean", "std", "mean_last_10s"), float("nan"))
                    for name in self.output_names}
        # one contiguous row per output: the same reductions as on each column, in one call each
        e = np.abs(self.errors.T, order="C")
        tail = int(np.searchsorted(self.t, self.t_end - last))     # first t >= t_end - last
        mean, std, mean_tail = e.mean(axis=1), e.std(axis=1), e[:, tail:].mean(axis=1)
        return {name: {"mean": float(mean[i]), "std": float(std[i]),
                       "mean_last_10s": float(mean_tail[i])}
                for i, name in enumerate(self.output_names)}

    def summary(self) -> dict[str, Any]:
        """The JSON record of the run used by the CLI (``controller``, ``status``, ``t_end``,
        ``errors``, ``peak_contact_force``)."""
        return {"controller": self.config.get("controller"), "status": self.status,
                "t_end": self.t_end, "errors": self.error_stats(),
                "peak_contact_force": self.peak_contact_force}

    def save(self, path: str | Path) -> Path:
        """Write the run file (NPZ, compressed) and return its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        np.savez_compressed(path, **arrays, state_names=np.array(self.state_names),
                            output_names=np.array(self.output_names),
                            status=np.array(self.status), config=np.array(json.dumps(self.config)))
        return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a run file written by :meth:`save`."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                fields = {name: np.array(data[name]) for name in _ARRAYS}
                return cls(**fields, status=str(data["status"]),
                           config=json.loads(str(data["config"])),
                           state_names=tuple(str(s) for s in data["state_names"]),
                           output_names=tuple(str(s) for s in data["output_names"]))
        except (OSError, KeyError, ValueError) as exc:
            raise SimulationError(f"{path}: not a run file ({exc})") from None

    def plot(self, path: str | Path | None = None, *, title: str | None = None) -> Any:
        """Outputs vs desired, attitude (deg), contact force and auxiliary thrusts over time, the
        contact phase shaded. Returns the matplotlib Figure; saves it when ``path`` is given."""
        import matplotlib
        if path is not None:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
        t = self.t
        ax = axes[0, 0]
        for i, name in enumerate(self.output_names[:3]):
            line, = ax.plot(t, self.y[:, i], label=name)
            ax.plot(t, self.yd[:, i], "--", color=line.get_color(), lw=0.8)
        ax.set_ylabel("velocity (m/s)")
        ax.legend(loc="best", fontsize=8)
        ax = axes[0, 1]
        for i, name in ((4, "roll"), (5, "pitch"), (3, "yaw")):
            ax.plot(t, np.degrees(self.y[:, i]), label=name)
        ax.set_ylabel("attitude (deg)")
        ax.legend(loc="best", fontsize=8)
        ax = axes[1, 0]
        ax.plot(t, self.contact_normal_force, color="k")
        ax.set_ylabel("|contact force| (N)")
        ax.set_xlabel("t (s)")
        ax = axes[1, 1]
        ax.plot(t, self.aux_thrust[:, 0], label="f1")
        ax.plot(t, self.aux_thrust[:, 1], label="f2")
        ax.set_ylabel("auxiliary thrust (N)")
        ax.set_xlabel("t (s)")
        ax.legend(loc="best", fontsize=8)
        if self.in_contact.any():
            for a in axes.ravel():
                shade_phase(a, t, self.in_contact)
        fig.suptitle(title or f"{self.config.get('scenario', '')} / "
                              f"{self.config.get('controller', '')}: {self.status}")
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=120)
            plt.close(fig)
        return fig


def shade_phase(ax: Any, t: np.ndarray, mask: np.ndarray, color: str = "lightblue") -> None:
    """Shade the time intervals where ``mask`` is true on a matplotlib axis."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[start], t[min(stop, len(t) - 1)], color=color, alpha=0.4, lw=0)
