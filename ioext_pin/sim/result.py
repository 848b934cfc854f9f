"""Simulation results as data: arrays, status, configuration; NPZ save/load and a plot.

The NPZ layout is the project's run-file contract (read by playback, report and verification):
``t`` (N,) s; ``x`` (N, n) true-plant state; ``state_names`` (n,); ``y``, ``yd`` (N, p) outputs
and desired outputs named by ``output_names`` (p,; ``vx, vy, vz, psi, phi, theta`` for the
paper's platform); ``u`` (N, p) outer-loop inputs; ``contact_force`` (N, 3) world-frame force ON
the robot at the tool tip; ``tip_position`` (N, 3) world; ``aux_thrust`` (N, k) applied auxiliary
thrusts (N); ``rotor_thrust`` (N, r) demanded thrust of every rotor, legacy then auxiliary
(before clipping, noise included; N), named by ``rotor_names`` (r,) with their ranges
``rotor_limits`` (r, 2); ``v1`` (N, 4) the internal controller's output ``[d2f3 (N/s^2),
tau (N m, body)]`` and ``internal_reference`` (N, s) the reference slots it received (after the
assignment and the perturbation; output-major ``y1^(0..rho1)``), both absent from run files
written before they were recorded (loaded as None); ``status`` (str); ``config`` (JSON str: the
scenario, the seed, the
model and plant platform files with their SHA-256, the mismatch applied). Arrays are truncated
at the first bad step, so a saved run never contains NaN.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import InitVar, dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.engine.angles import wrap_angle
from ioext_pin.errors import SimulationError
from ioext_pin.npz_stream import StreamedNpz
from ioext_pin.outputs import strict_json_dumps, write_with
from ioext_pin.schema import did_you_mean

__all__ = ["SimResult", "RecordLayout", "RunFileStream", "ANGLE_OUTPUTS", "actuator_usage",
           "force_magnitude"]

#: outputs that are angles (their errors are wrapped)
ANGLE_OUTPUTS = ("psi", "phi", "theta")
_ARRAYS = ("t", "x", "y", "yd", "u", "contact_force", "tip_position", "aux_thrust",
           "rotor_thrust")
#: recorded arrays that old run files lack (None when absent)
_OPTIONAL_ARRAYS = ("v1", "internal_reference")


def _all_finite(a: np.ndarray) -> bool:
    """Whether every entry is finite: a finite sum proves it (NaN and inf propagate); a sum that
    overflowed is decided entry by entry."""
    with np.errstate(over="ignore", invalid="ignore"):
        return bool(np.isfinite(a.sum()) or np.isfinite(a).all())


class _FiniteViews:
    """Finiteness of arrays that are column views of a few larger arrays (the simulator's
    record block): one contiguous pass over each base proves all its views finite (5-7x faster
    than summing strided views); a base that is not all finite (rows past a truncated run)
    leaves the decision to the view itself."""

    def __init__(self) -> None:
        self._bases: dict[int, bool] = {}

    def __call__(self, a: np.ndarray) -> bool:
        base = a.base
        if isinstance(base, np.ndarray) and base.dtype == np.float64 and base.flags.c_contiguous:
            if id(base) not in self._bases:
                self._bases[id(base)] = _all_finite(base)
            if self._bases[id(base)]:
                return True
        return _all_finite(a)


@dataclass(frozen=True)
class RecordLayout:
    """Columns of one step's record: ``y``, ``yd`` (p outputs each), ``u`` (m inputs: ``p1 +
    k``, more than p on an over-actuated platform), ``contact_force``, ``tip_position`` (3 each),
    ``aux_thrust`` (k), ``rotor_thrust`` (r), ``v1`` (v: the internal controller's output),
    ``refs`` (s: the reference slots it received), ``joint_torque`` (j: an aerial manipulator's
    joint torques, N m or N)."""

    p: int
    m: int
    k: int
    r: int
    v: int = 0
    s: int = 0
    j: int = 0

    @cached_property
    def slices(self) -> dict[str, slice]:
        """Column slice of each recorded quantity."""
        out, start = {}, 0
        for name, width in (("y", self.p), ("yd", self.p), ("u", self.m), ("contact_force", 3),
                            ("tip_position", 3), ("aux_thrust", self.k),
                            ("rotor_thrust", self.r), ("v1", self.v), ("refs", self.s),
                            ("joint_torque", self.j)):
            out[name] = slice(start, start + width)
            start += width
        return out

    @cached_property
    def fields(self) -> dict[str, slice]:
        """Column slice of each recorded :class:`SimResult` field (``y`` .. ``rotor_thrust``,
        ``v1``, ``internal_reference``: the ``refs`` columns)."""
        return {name: self.slices["refs" if name == "internal_reference" else name]
                for name in _ARRAYS[2:] + _OPTIONAL_ARRAYS}

    @property
    def width(self) -> int:
        """Number of columns."""
        return 2 * self.p + self.m + 6 + self.k + self.r + self.v + self.s + self.j


class RunFileStream:
    """A run file (the layout of :meth:`SimResult.save`, uncompressed) written while the run
    proceeds: ``t`` at once, then every block of states and records (the simulator's rows: the
    record columns of ``layout``) as it is computed (:class:`ioext_pin.npz_stream.StreamedNpz`),
    so a long run is neither held twice in memory nor written after it ends. :meth:`arrays`
    maps the written samples back; :meth:`finish` completes the file with the result's named
    arrays, or rewrites it from the result when the run stopped early (the file was laid out
    for every sample)."""

    def __init__(self, path: str | Path, times: np.ndarray, n_state: int,
                 layout: RecordLayout) -> None:
        self.path = Path(path)
        self.n_state = n_state
        self.columns = layout.fields
        self.npz = StreamedNpz(self.path)
        steps = self.steps = len(times)
        self.npz.reserve("t", (steps,))
        self.npz.reserve("x", (steps, n_state))
        for name, columns in self.columns.items():
            self.npz.reserve(name, (steps, columns.stop - columns.start))
        self.npz.write_rows("t", 0, times)

    def __call__(self, offset: int, xs: np.ndarray, recs: np.ndarray) -> None:
        """Write one block: ``xs`` its rows of ``[x, ...]``, ``recs`` its records, from sample
        ``offset``."""
        self.npz.write_rows("x", offset, xs[:, :self.n_state])
        for name, columns in self.columns.items():
            self.npz.write_rows(name, offset, recs[:, columns])

    def arrays(self, rows: int) -> dict[str, np.ndarray]:
        """The first ``rows`` samples of every per-sample array, mapped from the file
        (copy-on-write), keyed as :class:`SimResult`'s fields."""
        return {name: value[:rows] for name, value in self.npz.mapped().items()}

    def finish(self, result: SimResult) -> None:
        """Complete the file for ``result`` (every sample written: its named arrays appended;
        a run that stopped early: the file rewritten by :meth:`SimResult.save`)."""
        if len(result.t) == self.steps:
            self.npz.close(result.named_arrays())
            return
        self.npz.abort()
        self.path.unlink()
        result.save(self.path)

    def abort(self) -> None:
        """Close the file unfinished (the caller removes it)."""
        self.npz.abort()


def force_magnitude(force: np.ndarray) -> np.ndarray:
    """(N,) magnitudes of the forces ``force`` (N, 3) (N)."""
    fx, fy, fz = force.T                  # np.linalg.norm(axis=1)'s values, 6x faster
    return np.sqrt(fx * fx + fy * fy + fz * fz)


def actuator_usage(thrust: np.ndarray, limits: np.ndarray, names: tuple[str, ...]
                   ) -> list[dict[str, Any]]:
    """Per rotor: ``name``, range ``[thrust_min, thrust_max]`` (N), ``peak_thrust`` (largest
    ``|f|`` demanded, signed, N), ``min_thrust``/``max_thrust`` (N), ``fraction_outside``
    (share of samples outside the range, below ``thrust_min`` or above ``thrust_max``) and
    ``excess`` (N, the largest distance of a demand beyond the range); empty runs give zeros."""
    n = len(names)
    if len(thrust):
        fmin, fmax = thrust.min(axis=0), thrust.max(axis=0)
        peak = np.where(np.abs(fmax) >= np.abs(fmin), fmax, fmin)     # the largest |f|
        outside = np.count_nonzero((thrust < limits[:, 0]) | (thrust > limits[:, 1]),
                                   axis=0) / len(thrust)
        excess = np.maximum(np.maximum(limits[:, 0] - fmin, fmax - limits[:, 1]), 0.0)
    else:
        peak = outside = fmin = fmax = excess = np.zeros(n)
    return [{"name": name, "range": [float(limits[i, 0]), float(limits[i, 1])],
             "peak_thrust": float(peak[i]), "min_thrust": float(fmin[i]),
             "max_thrust": float(fmax[i]), "fraction_outside": float(outside[i]),
             "excess": float(excess[i])}
            for i, name in enumerate(names)]


def _array(data: dict[str, np.ndarray], name: str) -> np.ndarray:
    if name not in data:
        raise ValueError(f"no array '{name}'")
    return data[name]


def _numeric(data: dict[str, np.ndarray], name: str) -> np.ndarray:
    """Array ``name`` of a run file as floats: integer or real data of any shape (the shapes
    are checked by :class:`SimResult`)."""
    value = _array(data, name)
    if value.dtype.kind not in "fiu":
        raise ValueError(f"array '{name}' holds {value.dtype} data, expected real numbers")
    return value.astype(float)


def _strings(data: dict[str, np.ndarray], name: str) -> tuple[str, ...]:
    value = _array(data, name)
    if value.dtype.kind != "U" or value.ndim != 1:
        raise ValueError(f"array '{name}' must be a list of names, got {value.ndim}-d "
                         f"{value.dtype} data")
    return tuple(str(s) for s in value)


def _text(data: dict[str, np.ndarray], name: str) -> str:
    value = _array(data, name)
    if value.dtype.kind != "U" or value.ndim != 0:
        raise ValueError(f"array '{name}' must be one text, got {value.ndim}-d {value.dtype} "
                         "data")
    return str(value)


#: per-sample arrays -> number of columns they must have (None: any, but two-dimensional)
_WIDTHS: dict[str, int | None] = {"u": None, "contact_force": 3, "tip_position": 3,
                                  "aux_thrust": None, "v1": None, "internal_reference": None}


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run.

    Attributes
    ----------
    t : (N,) sample times (s); sample ``k`` is the state at ``t[k]`` and the inputs held on
        ``[t[k], t[k] + dt)``.
    x : (N, n) true-plant state (layout of ``state_names``).
    y, yd : (N, p) outputs and desired outputs (``output_names``; m/s and rad).
    u : (N, m) outer-loop inputs (``[yd^(rho1), 0]`` for the plain Quad).
    contact_force : (N, 3) force on the robot at the tool tip, world frame (N).
    tip_position : (N, 3) tool-tip position, world frame (m).
    aux_thrust : (N, k) applied auxiliary thrusts (N), noise and limits included.
    rotor_thrust : (N, r) demanded thrust of every rotor (N), ``rotor_names``, ranges
        ``rotor_limits`` (r, 2).
    v1 : (N, 4) or None: the internal controller's output (thrust acceleration ``d2f3``
        N/s^2, body torque N m).
    internal_reference : (N, s) or None: the reference slots the internal controller received.
    status : the run's status in the vocabulary of :mod:`ioext_pin.sim.status` (``completed``,
        ``diverged ...``, ``stopped by limits.X ...``, ``infeasible: ...``, ``singular ...``).
    config : the full configuration of the run (platform files, controller, scenario, seed, ...).
    usage : (init only) the rows of :func:`actuator_usage` of ``rotor_thrust`` when the caller
        has them already (a completed run judged for feasibility); computed on demand otherwise.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    u: np.ndarray
    contact_force: np.ndarray
    tip_position: np.ndarray
    aux_thrust: np.ndarray
    rotor_thrust: np.ndarray
    status: str
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    rotor_names: tuple[str, ...]
    rotor_limits: np.ndarray
    config: dict[str, Any] = field(default_factory=dict)
    v1: np.ndarray | None = None
    internal_reference: np.ndarray | None = None
    usage: InitVar[list[dict[str, Any]] | None] = None

    def __post_init__(self, usage: list[dict[str, Any]] | None) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1:
            raise SimulationError(f"SimResult.t must be one-dimensional, has shape {t.shape}")
        n = len(t)
        finite = _FiniteViews()
        for name in _ARRAYS + _OPTIONAL_ARRAYS:
            if getattr(self, name) is None:
                continue
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape[:1] != (n,):
                rows = value.shape[0] if value.ndim else "no"
                raise SimulationError(f"SimResult.{name} has {rows} rows, t has {n}")
            if not finite(value):
                raise SimulationError(f"SimResult.{name} contains non-finite values")
            object.__setattr__(self, name, value)
        widths = {"x": len(self.state_names), "y": len(self.output_names),
                  "yd": len(self.output_names), "rotor_thrust": len(self.rotor_names)}
        for name, width in list(widths.items()) + list(_WIDTHS.items()):
            value = getattr(self, name)
            if value is None:
                continue
            if value.ndim != 2:
                raise SimulationError(f"SimResult.{name} must be two-dimensional (one row per "
                                      f"sample), has shape {value.shape}")
            if width is not None and value.shape[1] != width:
                what = "names" if name in widths else "expected"
                raise SimulationError(f"SimResult.{name} has {value.shape[1]} columns, "
                                      f"{width} {what}")
        object.__setattr__(self, "rotor_limits", np.asarray(self.rotor_limits, dtype=float))
        if usage is not None:           # the cache of _usage (cached_property's own slot)
            self.__dict__["_usage"] = usage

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
        """(N, p) tracking errors ``y - yd`` (read-only); angle outputs wrapped
        (:func:`wrap_angle`)."""
        e = self.y - self.yd
        angles = [i for i, n in enumerate(self.output_names) if n in ANGLE_OUTPUTS]
        e[:, angles] = wrap_angle(e[:, angles])
        e.setflags(write=False)
        return e

    @property
    def contact_normal_force(self) -> np.ndarray:
        """(N,) magnitude of the contact force (N)."""
        return force_magnitude(self.contact_force)

    @property
    def in_contact(self) -> np.ndarray:
        """(N,) boolean contact phase (non-zero contact force)."""
        return self.contact_normal_force > 0.0

    @property
    def peak_contact_force(self) -> float:
        """Largest contact-force magnitude over the run (N)."""
        f = self.contact_normal_force
        return float(f.max()) if len(f) else 0.0

    def error_stats(self, last: float = 10.0) -> dict[str, dict[str, float | None]]:
        """Per output: mean and standard deviation of ``|e|`` over the run and the mean of ``|e|``
        over the last ``last`` seconds (units of the output; None for an empty run and, for
        ``mean_last_10s``, for a run shorter than ``last``)."""
        if len(self.t) == 0:
            return {name: dict.fromkeys(("mean", "std", "mean_last_10s"))
                    for name in self.output_names}
        # one contiguous row per output: the same reductions as on each column, in one call each
        e = np.abs(self.errors.T, order="C")
        tail = int(np.searchsorted(self.t, self.t_end - last))     # first t >= t_end - last
        mean, std, mean_tail = e.mean(axis=1), e.std(axis=1), e[:, tail:].mean(axis=1)
        covers = self.t_end - float(self.t[0]) >= last     # else the tail would be the run
        return {name: {"mean": float(mean[i]), "std": float(std[i]),
                       "mean_last_10s": float(mean_tail[i]) if covers else None}
                for i, name in enumerate(self.output_names)}

    @cached_property
    def _usage(self) -> list[dict[str, Any]]:
        return actuator_usage(self.rotor_thrust, self.rotor_limits, self.rotor_names)

    def actuators(self) -> list[dict[str, Any]]:
        """Per rotor (legacy then auxiliary): range, peak demanded thrust and the fraction of
        samples outside the range (:func:`actuator_usage`; one pass per run, fresh rows per
        call)."""
        return [row | {"range": list(row["range"])} for row in self._usage]

    def summary(self) -> dict[str, Any]:
        """The JSON record of the run used by the CLI (``controller``, ``status``, ``t_end``,
        ``errors``, ``peak_contact_force``, ``actuators``)."""
        return {"controller": self.config.get("controller"), "status": self.status,
                "t_end": self.t_end, "errors": self.error_stats(),
                "peak_contact_force": self.peak_contact_force, "actuators": self.actuators()}

    def save(self, path: str | Path, compress: bool = False) -> Path:
        """Write the run file (NPZ; ``compress``: deflated, ~3x smaller and ~10x slower to
        write, for archives) atomically and return its path (``.npz`` appended if missing)."""
        path = Path(path)
        path = path if path.suffix == ".npz" else path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: getattr(self, name) for name in _ARRAYS + _OPTIONAL_ARRAYS
                  if getattr(self, name) is not None}
        arrays |= self.named_arrays()
        write = np.savez_compressed if compress else np.savez
        return write_with(path, lambda tmp: write(tmp, **arrays))

    def named_arrays(self) -> dict[str, np.ndarray]:
        """The run file's arrays after the per-sample ones: the names, ``rotor_limits``, the
        status and the configuration (JSON text)."""
        return {"state_names": np.array(self.state_names),
                "output_names": np.array(self.output_names),
                "rotor_names": np.array(self.rotor_names), "rotor_limits": self.rotor_limits,
                "status": np.array(self.status),
                "config": np.array(strict_json_dumps(self.config))}

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a run file written by :meth:`save` (files without the rotor records, written
        before they existed, load with zero rotor columns).

        Raises
        ------
        SimulationError
            ``<path>: not a run file (<problem>)``: not an NPZ archive (or a corrupt, truncated,
            oversized one: :func:`ioext_pin.inputs.read_npz_file`), a missing array, an array
            of the wrong type or shape, non-finite samples, a ``config`` that is not a JSON
            object.
        """
        from ioext_pin.errors import ConfigError
        from ioext_pin.inputs import parse_json, read_npz_file

        path = Path(path)
        try:
            data = read_npz_file(path, "run file")
        except ConfigError as exc:
            raise SimulationError(str(exc)) from None
        try:
            fields = {name: _numeric(data, name) for name in _ARRAYS + _OPTIONAL_ARRAYS
                      if name in data or name in _ARRAYS[:-1]}
            if "rotor_thrust" not in data:        # run files written before rotor records
                fields["rotor_thrust"] = np.zeros((len(fields["t"]), 0))
            names, limits = ((_strings(data, "rotor_names"), _numeric(data, "rotor_limits"))
                             if "rotor_names" in data or "rotor_limits" in data
                             else ((), np.zeros((0, 2))))
            if limits.shape != (len(names), 2) or not np.isfinite(limits).all():
                raise ValueError(f"rotor_limits must be one finite [min, max] row per rotor "
                                 f"({len(names)} rotor_names), has shape {limits.shape}")
            config = parse_json(_text(data, "config"), "array 'config'")
            if not isinstance(config, dict):
                raise ValueError("array 'config' is not a JSON object")
            return cls(**fields, status=_text(data, "status"), config=config,
                       state_names=_strings(data, "state_names"),
                       output_names=_strings(data, "output_names"),
                       rotor_names=names, rotor_limits=limits, usage=None)
        except (ValueError, ConfigError, SimulationError) as exc:
            problem = str(exc).removeprefix("SimResult.")
            raise SimulationError(f"{path}: not a run file ({problem})") from None

    # ----------------------------------------------------------------- interop

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the columns of :attr:`u`: the problem's inputs (``snap_x, snap_y, snap_z,
        yaw_acc, d2f1, d2f2`` for the paper's platform; m/s^4, rad/s^2, N/s^2) as the run
        recorded them (``config["input_names"]``); ``u[i]`` for a run file written before they
        were recorded."""
        recorded = self.config.get("input_names")
        if (isinstance(recorded, list) and len(recorded) == self.u.shape[1]
                and all(isinstance(n, str) for n in recorded)):
            return tuple(recorded)
        return tuple(f"u[{i}]" for i in range(self.u.shape[1]))

    @property
    def q(self) -> np.ndarray:
        """(N, 7) configurations in Pinocchio's free-flyer convention: ``[p (m, world),
        quaternion x, y, z, w]`` of the body frame (``R = Rz(psi) Ry(theta) Rx(phi)``), so that
        ``pinocchio.forwardKinematics(platform.model, data, q[k])`` and
        ``MeshcatVisualizer.play(q, dt)`` work on the run directly; positions relative to
        another origin: :meth:`configurations`."""
        from scipy.spatial.transform import Rotation

        rpy = self._states("phi", "theta", "psi")
        quat = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat()      # scalar last: x y z w
        return np.column_stack([self._states("px", "py", "pz"), quat])

    def configurations(self, origin: str | Sequence[float] = "start") -> np.ndarray:
        """:attr:`q` with the positions relative to ``origin`` (world axes, m): ``"start"``
        (the first sample's position: the vehicle starts at the viewer's origin, where a
        Pinocchio viewer looks), ``"world"`` (:attr:`q` itself) or a point ``(x, y, z)``.
        The floating base only (7 entries): an aerial manipulator's joints are not in it."""
        q = self.q
        if isinstance(origin, str):
            if origin not in ("start", "world"):
                from ioext_pin.errors import ConfigError
                raise ConfigError(f"origin must be 'start', 'world' or a point (x, y, z), got "
                                  f"{origin!r}{did_you_mean(origin, ('start', 'world'))}")
            point = (q[0, :3] if len(q) else np.zeros(3)) if origin == "start" else np.zeros(3)
        else:
            point = np.asarray(origin, dtype=float)
            if point.shape != (3,) or not np.all(np.isfinite(point)):
                from ioext_pin.errors import ConfigError
                raise ConfigError(f"origin must be a finite point (x, y, z) in m, got shape "
                                  f"{point.shape}")
        q[:, :3] -= point
        return q

    @property
    def v(self) -> np.ndarray:
        """(N, 6) free-flyer velocities: body-frame (local) linear velocity of the body origin
        (m/s, ``R^T v_world``) and body angular velocity (rad/s), Pinocchio's ``v`` layout."""
        from scipy.spatial.transform import Rotation

        rotation = Rotation.from_euler("ZYX", self._states("psi", "theta", "phi"))
        local = rotation.inv().apply(self._states("vx", "vy", "vz"))
        return np.column_stack([local, self._states("wx", "wy", "wz")])

    def _states(self, *names: str) -> np.ndarray:
        return self.x[:, [self.state_names.index(n) for n in names]]

    def to_timeresp(self) -> Any:
        """The run as a :class:`control.TimeResponseData`: outputs are the tracked outputs and
        their references (``<name>_ref``; m/s, rad), inputs the outer-loop inputs named by
        :attr:`input_names`, states ``state_names``; so ``.plot()`` and ``.to_pandas()``
        (pandas installed) work. The arrays are the run's own (``outputs[i] = y[:, i]``)."""
        import control

        return control.TimeResponseData(
            self.t, np.vstack([self.y.T, self.yd.T]), states=self.x.T, inputs=self.u.T,
            output_labels=list(self.output_names) + [f"{n}_ref" for n in self.output_names],
            state_labels=list(self.state_names), input_labels=list(self.input_names),
            title=self._title(), sysname=str(self.config.get("controller", "run")))

    def to_dataframe(self) -> Any:
        """The run as a ``pandas.DataFrame`` indexed by ``t`` (s): the outputs, their
        references (``<name>_ref``), the inputs (:attr:`input_names`) and the states (columns
        ``x_<name>``, SI). Needs pandas (``pip install 'ioext-pin[pandas]'``)."""
        try:
            import pandas as pd
        except ImportError:
            from ioext_pin.errors import ConfigError
            raise ConfigError("to_dataframe needs pandas: pip install 'ioext-pin[pandas]' (or "
                              "pip install pandas)") from None
        columns = {**{n: self.y[:, i] for i, n in enumerate(self.output_names)},
                   **{f"{n}_ref": self.yd[:, i] for i, n in enumerate(self.output_names)},
                   **{n: self.u[:, i] for i, n in enumerate(self.input_names)},
                   **{f"x_{n}": self.x[:, i] for i, n in enumerate(self.state_names)}}
        return pd.DataFrame(columns, index=pd.Index(self.t, name="t"))

    def plot(self, path: str | Path | None = None, *, title: str | None = None) -> Any:
        """The run's figure (:func:`ioext_pin.sim.run_figure.plot_run`): velocities (m/s) and
        attitude (deg) over their references, the contact force (N, runs with a wall) and the
        auxiliary thrusts (N, limits dashed), the contact phase shaded; returns the matplotlib
        Figure (with ``path``: saved there, pyplot untouched)."""
        from ioext_pin.sim.run_figure import plot_run

        return plot_run(self, path, title=title)

    # ----------------------------------------------------------------- notebooks

    def _title(self) -> str:
        return f"{self.config.get('scenario', '')} / {self.config.get('controller', '')}"

    def _facts(self) -> list[tuple[str, object]]:
        stats = self.error_stats()
        return ([("status", self.status), ("t_end [s]", self.t_end), ("samples", len(self.t))]
                + ([("peak contact force [N]", self.peak_contact_force)]
                   if self.config.get("wall") else [])
                + [(f"mean |e_{n}| [{'rad' if n in ANGLE_OUTPUTS else 'm/s'}]",
                    "none" if stats[n]["mean"] is None else stats[n]["mean"])
                   for n in self.output_names if n in ("vx", "vy", "vz", *ANGLE_OUTPUTS)])

    def __repr__(self) -> str:
        from ioext_pin.reprs import one_line

        return one_line("SimResult", self._title(), self._facts()[:3])

    def _repr_html_(self) -> str:
        from ioext_pin.reprs import html_table

        return html_table(f"run {self._title()}", self._facts())
