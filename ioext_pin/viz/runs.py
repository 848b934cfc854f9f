"""Saved runs reduced to what playback draws, and the keyframe decimation of their timeline.

A run file (the NPZ written by :meth:`~ioext_pin.sim.result.SimResult.save`) becomes a
:class:`PlaybackRun`: body-origin pose, tool tip, contact force, auxiliary thrusts, the reference
path (the integral of the desired velocity from the initial position) and the contact wall, all
in the world frame; for an aerial manipulator also its joint positions, and the base origin's
position recovered from the state (which holds the point the flight controller regulates: the
base origin or the robot's centre of mass). :func:`frame_indices` picks the saved samples shown as
keyframes, so every keyframe of an animation is a saved sample.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ioext_pin.errors import ConfigError, SimulationError

if TYPE_CHECKING:
    from ioext_pin.platforms.manipulator import Manipulator
    from ioext_pin.platforms.model import Platform
    from ioext_pin.sim.result import SimResult

__all__ = ["PlaybackRun", "playback_run", "as_playback_runs", "run_platforms", "load_flown",
           "frame_indices"]

_CONTROLLER_LABELS = {"quad-io": "Quad-IO", "quad": "Quad"}


@dataclass(frozen=True)
class PlaybackRun:
    """One saved run reduced to what playback draws (world frame, SI units).

    Attributes
    ----------
    label : name shown in the legend (controller, else file name).
    t : (N,) sample times (s), strictly increasing.
    position : (N, 3) body-origin position (m).
    rpy : (N, 3) roll, pitch, yaw (rad); ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
    tip : (N, 3) tool-tip position (m).
    contact_force : (N, 3) force on the robot at the tool tip (N).
    aux_thrust : (N, n_aux) auxiliary rotor thrusts (N).
    reference : (N, 3) reference path: initial position plus the integral of the desired
        velocity (m).
    wall : ``(normal (3,), offset)`` of the wall ``normal . p = offset``, or ``None``.
    platform_file : platform file named by the run's configuration, or ``None``.
    status : the run's status string.
    joints : (N, n_joints) positions of an aerial manipulator's actuated joints (rad or m),
        ``(N, 0)`` for a rigid platform.
    joint_names : the URDF names of those joints (column order of ``joints``).
    """

    label: str
    t: np.ndarray
    position: np.ndarray
    rpy: np.ndarray
    tip: np.ndarray
    contact_force: np.ndarray
    aux_thrust: np.ndarray
    reference: np.ndarray
    wall: tuple[np.ndarray, float] | None
    platform_file: str | None
    status: str
    joints: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    joint_names: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        """Length of the run (s)."""
        return float(self.t[-1] - self.t[0])


def playback_run(result: SimResult | str | Path, label: str | None = None) -> PlaybackRun:
    """Prepare a run for playback.

    Parameters
    ----------
    result : a :class:`~ioext_pin.sim.result.SimResult` or the path of a run file (NPZ).
    label : legend name; default the controller ("Quad-IO", "Quad"), else the file stem.

    Raises
    ------
    SimulationError
        The file is not a run file, has fewer than two samples, or its time is not increasing.
    """
    from ioext_pin.sim.result import SimResult

    source = None
    if not isinstance(result, SimResult):
        source = Path(result)
        result = SimResult.load(source)
    where = f"{source}: " if source is not None else ""
    t = np.asarray(result.t, dtype=float)
    if len(t) < 2:
        raise SimulationError(f"{where}a run needs at least two samples to play, got {len(t)}")
    if not np.all(np.diff(t) > 0):
        raise SimulationError(f"{where}sample times are not strictly increasing")
    names = tuple(result.state_names)
    try:
        cols = [names.index(n) for n in ("px", "py", "pz", "phi", "theta", "psi")]
    except ValueError:
        raise SimulationError(f"{where}state_names lack px/py/pz/phi/theta/psi") from None
    x = np.asarray(result.x, dtype=float)
    position, rpy = x[:, cols[:3]], x[:, cols[3:]]
    config = dict(result.config)
    platform_file = config.get("platform")
    if platform_file is not None and not isinstance(platform_file, str):
        raise SimulationError(f"{where}config 'platform' must be a file name, got "
                              f"{type(platform_file).__name__}")
    joints, joint_names = np.zeros((len(t), 0)), cast(tuple[str, ...], ())
    if config.get("manipulator"):
        position, joints, joint_names = _manipulator_pose(x, names, platform_file, where)
    vd = np.asarray(result.yd, dtype=float)[:, :3]
    steps = 0.5 * (vd[1:] + vd[:-1]) * np.diff(t)[:, None]
    reference = position[0] + np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
    wall = _wall(config.get("wall"), where)
    controller = config.get("controller")
    if label is None:
        label = (_CONTROLLER_LABELS.get(controller, controller)
                 if isinstance(controller, str) else controller) or (
            source.stem if source is not None else "run")
    return PlaybackRun(
        label=str(label), t=t, position=position, rpy=rpy,
        tip=np.asarray(result.tip_position, dtype=float),
        contact_force=np.asarray(result.contact_force, dtype=float),
        aux_thrust=np.asarray(result.aux_thrust, dtype=float).reshape(len(t), -1),
        reference=reference, wall=wall,
        platform_file=platform_file, status=str(result.status),
        joints=joints, joint_names=joint_names,
    )


def _manipulator_pose(x: np.ndarray, names: tuple[str, ...], platform_file: str | None,
                      where: str) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """An aerial manipulator's run: the base origin's world position (m, (N, 3)), the joint
    positions ((N, n_joints)) and the joints' URDF names, from the saved states ``x`` (columns
    ``names``) and the run's platform file (:meth:`ManipulatorPlant.configuration`)."""
    from ioext_pin.platforms.manipulator import load_manipulator
    from ioext_pin.platforms.manipulator_plant import ManipulatorPlant
    from ioext_pin.platforms.manipulator_problem import plant_state_names

    if platform_file is None:
        raise SimulationError(f"{where}an aerial manipulator's run names no platform file")
    plant = ManipulatorPlant(load_manipulator(platform_file))
    wanted = plant_state_names(plant.manip)
    missing = [n for n in wanted if n not in names]
    if missing:
        raise SimulationError(f"{where}state_names lack {', '.join(missing[:3])} of the "
                              f"aerial manipulator {platform_file}")
    z = x[:, [names.index(n) for n in wanted]]
    base = np.array([plant.configuration(row)[0][:3] if np.all(np.isfinite(row))
                     else np.full(3, np.nan) for row in z])
    nj = len(plant.manip.joints)
    return base, z[:, 12:12 + nj], tuple(j.name for j in plant.manip.joints)


def _wall(wall: Any, where: str) -> tuple[np.ndarray, float] | None:
    """A run configuration's ``wall`` (``{"normal": [3 numbers], "offset": number}``) as a unit
    normal and an offset (m), or None; a one-line error for anything else."""
    if wall is None:
        return None
    try:
        normal = np.asarray(wall["normal"], dtype=float)
        offset = float(wall["offset"])
    except (TypeError, KeyError, ValueError, IndexError):
        normal, offset = np.zeros(0), 0.0
    length = float(np.linalg.norm(normal)) if normal.shape == (3,) else 0.0
    if not (np.isfinite(normal).all() and np.isfinite(offset) and 0.0 < length < np.inf):
        raise SimulationError(f"{where}config 'wall' must be {{\"normal\": three finite "
                              "numbers, not all 0, \"offset\": a finite number}")
    return normal / length, offset


def as_playback_runs(runs: Sequence[Any]) -> list[PlaybackRun]:
    """``runs`` (run files, :class:`~ioext_pin.sim.result.SimResult` or :class:`PlaybackRun`
    objects) as :class:`PlaybackRun` objects, in order."""
    return [r if isinstance(r, PlaybackRun) else playback_run(r) for r in runs]


def load_flown(platform_file: str | None) -> Platform | Manipulator:
    """The platform a run flew: an aerial manipulator
    (:func:`~ioext_pin.platforms.manipulator.load_manipulator`) when its file declares
    ``[[joints]]``, else :func:`~ioext_pin.platforms.model.load_platform` (``None`` = the
    bundled Quad-IO)."""
    from ioext_pin.platforms.manipulator import is_manipulator, load_manipulator
    from ioext_pin.platforms.model import load_platform

    return (load_manipulator(platform_file) if is_manipulator(platform_file)
            else load_platform(platform_file))


def run_platforms(runs: Sequence[PlaybackRun],
                  loader: Callable[[str | None], Any] | None = None
                  ) -> list[Platform | Manipulator]:
    """The platform flown in each run (same order), each platform file loaded once.

    Parameters
    ----------
    runs : prepared runs.
    loader : maps a run's platform file (or ``None``) to a Platform or Manipulator; default
        :func:`load_flown`.
    """
    loader = loader or load_flown
    cache: dict[str | None, Platform | Manipulator] = {}
    for run in runs:
        if run.platform_file not in cache:
            cache[run.platform_file] = loader(run.platform_file)
    return [cache[r.platform_file] for r in runs]


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the samples shown at ``fps`` frames per second of run time.

    The first sample at or after each multiple of ``1/fps``, plus the last sample, so the
    animation starts and ends with the run and every keyframe is a saved sample.
    """
    if not fps > 0:
        raise ConfigError(f"frame rate must be positive, got {fps}")
    t = np.asarray(t, dtype=float)
    span = t[-1] - t[0]
    if len(t) < 2 or 1.0 / fps <= np.diff(t).min():     # a frame time in every sample step
        return np.arange(len(t))
    if not span * fps <= 4 * len(t):
        # more frames than samples: sample k is a keyframe when a frame time falls in
        # (t[k-1], t[k]] (frame counts per sample, no grid of span * fps times)
        frames = np.floor((t - t[0]) * fps)
        return np.unique(np.r_[0, np.flatnonzero(np.diff(frames) > 0) + 1, len(t) - 1])
    grid = t[0] + np.arange(0.0, span, 1.0 / fps)
    idx = np.searchsorted(t, grid, side="left")
    return np.unique(np.r_[idx[idx < len(t)], len(t) - 1])
