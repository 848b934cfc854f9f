"""Singularity maps: a conditioning metric of Γ and of the internal A over two state coordinates.

The other states are fixed (at hover by default: ``f3 = m g``, everything else 0, or at given
values). Both matrices are evaluated on an N x N grid by the compiled batch kernels of
:mod:`ioext_pin.gamma.batch` (the states are generated inside the kernel). A grid point is

- *undefined* where the matrix has a non-finite entry (Γ needs ``A^-1``; both need
  ``cos(theta) != 0``), and
- *singular* where ``sigma_min <= SINGULAR_RTOL * sigma_max`` (numerically rank deficient;
  the one definition of :mod:`ioext_pin.engine.conditioning`).

A map on which every defined point is singular reports Γ as **singular everywhere**
(:attr:`MapResult.everywhere_singular`), with the reason from the closed form when there is one
(for two auxiliary rotors ``det Γ = e3·(a1 × a2) / (f3² cos φ)``, so both thrust axes and body z
coplanar make Γ structurally singular); ``ioext map`` exits 1 then.

A metric whose finite values spread by at most :data:`FLAT_RTOL` of their magnitude is
*constant to rounding* (:func:`is_flat`; the internal A's σ_min at hover-thrust, 0.4444...
to ±4e-16, is one): it is drawn as one colour and said in words, :func:`constant_reading`
("constant: sigma_min = 0.444 over the whole map (spread 4e-16)"), in the figure, the page, the
CLI line and the statistics.

Results: :class:`MapResult` (data) and :func:`map_statistics`; pictures and pages (PNG heatmap,
NPZ, HTML) are written by :func:`ioext_pin.gamma.pages.save_map`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from ioext_pin.engine.conditioning import SINGULAR_RTOL, condition_number, singular_mask
from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.operating import hover_state
from ioext_pin.engine.theorem import IOExtProblem
from ioext_pin.errors import ConfigError
from ioext_pin.platforms.model import Platform

__all__ = ["METRICS", "SINGULAR_RTOL", "ANGLES", "FLAT_RTOL", "MapResult", "map_statistics",
           "is_flat", "constant_reading",
           "compute_map", "grid_values", "parse_range", "default_range", "parse_fixed"]

#: metric name -> label for plots
METRICS = {"sigma_min": "sigma_min", "cond": "condition number", "det": "|det|"}
#: state coordinates in rad (full circle by default)
ANGLES = ("phi", "theta", "psi")
#: A metric whose spread over the grid is at most this times its magnitude is "flat to rounding".
FLAT_RTOL = 1e-9


def is_flat(values: np.ndarray) -> bool:
    """True when the finite ``values`` spread by at most ``FLAT_RTOL`` of their magnitude."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return True
    return bool(v.max() - v.min() <= FLAT_RTOL * max(np.abs(v).max(), np.finfo(float).tiny))


def constant_reading(label: str, values: np.ndarray) -> str | None:
    """``"constant: <label> = 0.444 over the whole map (spread 4e-16)"`` when the finite
    ``values`` are flat to rounding (:func:`is_flat`; spread = max - min, in the metric's unit),
    else None (also when no value is finite)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0 or not is_flat(v):
        return None
    return (f"constant: {label} = {np.median(v):.3g} over the whole map "
            f"(spread {v.max() - v.min():.1g})")


def parse_range(text: str, what: str) -> tuple[float, float]:
    """``"A:B"`` -> (A, B) with A < B; :class:`ConfigError` otherwise."""
    parts = str(text).split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise ConfigError(f"{what}: expected A:B with numbers A < B, got {text!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ConfigError(f"{what}: expected A:B with finite A < B, got {text!r}")
    return lo, hi


def default_range(problem: IOExtProblem, name: str,
                  envelope: Envelope | None) -> tuple[float, float]:
    """The envelope's range of ``name`` (the map shows the states the vehicle flies: the
    verdicts are about the envelope); without an envelope, the full circle [-pi, pi] for attitude
    angles. ``--range-x -3.1416:3.1416`` shows the Euler singularities (``cos = 0``) beyond it."""
    if envelope is None and name in ANGLES:
        return -np.pi, np.pi
    if envelope is None:
        raise ConfigError(f"{problem.description}: no envelope to take the range of {name} "
                          "from: give its range")
    lo, hi = envelope.bounds(problem)
    i = problem.state_names.index(name)
    if lo[i] == hi[i]:
        return lo[i] - 1.0, hi[i] + 1.0
    return float(lo[i]), float(hi[i])


@dataclass
class MapResult:
    """One singularity map (arrays indexed ``[j, i]`` = (``ys[j]``, ``xs[i]``)).

    Attributes
    ----------
    x_name, y_name : the swept state coordinates; xs, ys their grid values (SI, rad).
    metric : ``"sigma_min"``, ``"cond"`` or ``"det"`` (absolute determinant).
    gamma, internal_A : the metric of Γ and of the internal A on the grid (NaN = undefined).
    gamma_det : det Γ on the grid (signed; used to check the closed form; NaN when Γ is not
        square).
    gamma_singular, A_singular : boolean masks of numerically singular points.
    base_state : the fixed state (18,) the sweep starts from.
    envelope_box : ((x_lo, x_hi), (y_lo, y_hi)) of the operating envelope, or None.
    closed_form : :func:`ioext_pin.gamma.closed_form.summary` plus the grid check, or None.
    elapsed : seconds spent evaluating the grid.
    """

    x_name: str
    y_name: str
    xs: np.ndarray
    ys: np.ndarray
    metric: str
    gamma: np.ndarray
    internal_A: np.ndarray
    gamma_det: np.ndarray
    gamma_singular: np.ndarray
    A_singular: np.ndarray
    base_state: np.ndarray
    state_names: tuple[str, ...]
    description: str = ""
    envelope_box: tuple[tuple[float, float], tuple[float, float]] | None = None
    closed_form: dict[str, Any] | None = None
    elapsed: float = 0.0
    command: str = ""

    @property
    def stem(self) -> str:
        return f"gamma_{self.x_name}_{self.y_name}"

    @property
    def everywhere_singular(self) -> bool:
        """Γ is singular at every defined grid point (and defined somewhere)."""
        defined = np.isfinite(self.gamma) | self.gamma_singular
        return bool(defined.any() and self.gamma_singular[defined].all())

    @property
    def singular_reason(self) -> str | None:
        """Why Γ is singular everywhere (closed form's reason when known), or None."""
        if not self.everywhere_singular:
            return None
        cf = self.closed_form or {}
        return cf.get("structural_reason") or (
            f"sigma_min(Gamma) <= {SINGULAR_RTOL:g} sigma_max at every defined point of the map")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no arrays)."""
        fixed = {n: float(v) for n, v in zip(self.state_names, self.base_state)
                 if n not in (self.x_name, self.y_name)}
        return {"x": self.x_name, "y": self.y_name, "metric": self.metric,
                "range_x": [float(self.xs[0]), float(self.xs[-1])],
                "range_y": [float(self.ys[0]), float(self.ys[-1])],
                "resolution": [int(self.xs.size), int(self.ys.size)], "fixed": fixed,
                "singular_rtol": SINGULAR_RTOL, "stats": map_statistics(self),
                "everywhere_singular": self.everywhere_singular,
                "singular_reason": self.singular_reason,
                "closed_form": self.closed_form, "elapsed_s": self.elapsed,
                "description": self.description, "command": self.command}


def map_statistics(result: MapResult) -> dict[str, Any]:
    """Per matrix (``"Gamma"``, ``"A"``): min / median / max of the defined values, their
    spread (max - min) and relative spread, where the minimum is (``min_at``) and the worst
    point (``worst``: the minimum, the maximum for ``cond``), undefined and singular fractions,
    and ``constant`` with ``constant_reading`` (:func:`constant_reading`, else None)."""
    out: dict[str, Any] = {}
    for label, values, singular in (("Gamma", result.gamma, result.gamma_singular),
                                    ("A", result.internal_A, result.A_singular)):
        finite = np.isfinite(values)
        entry: dict[str, Any] = {
            "undefined_fraction": float(1 - finite.mean()),
            "singular_fraction": float(singular.mean()),
        }
        if finite.any():
            masked = np.where(finite, values, np.nan)
            pick = np.nanargmax if result.metric == "cond" else np.nanargmin
            j, i = np.unravel_index(pick(masked), values.shape)
            jm, im = np.unravel_index(np.nanargmin(masked), values.shape)
            lo, hi = float(values[finite].min()), float(values[finite].max())
            entry.update(min=lo, median=float(np.median(values[finite])), max=hi,
                         spread=hi - lo, relative_spread=(hi - lo) / max(abs(lo), abs(hi))
                         if hi > lo else 0.0,
                         min_at={result.x_name: float(result.xs[im]),
                                 result.y_name: float(result.ys[jm])},
                         worst={result.x_name: float(result.xs[i]),
                                result.y_name: float(result.ys[j]),
                                "value": float(values[j, i])})
        reading = constant_reading(METRICS[result.metric], values)
        entry.update(constant=reading is not None, constant_reading=reading)
        out[label] = entry
    return out


def compute_map(problem: IOExtProblem, x_name: str, y_name: str, *,
                x_range: tuple[float, float] | None = None,
                y_range: tuple[float, float] | None = None, res: int = 400,
                metric: str = "sigma_min", fix: Mapping[str, float] | None = None,
                envelope: Envelope | None = None, platform: Platform | None = None,
                command: str = "") -> MapResult:
    """Evaluate the map.

    Parameters
    ----------
    problem : an :class:`ioext_pin.engine.theorem.IOExtProblem` (``Gamma_fn``, ``internal_A_fn``).
    x_name, y_name : state names to sweep (``problem.state_names``; angles in rad).
    x_range, y_range : (lo, hi); default :func:`default_range`.
    res : grid points per axis (>= 2).
    metric : ``"sigma_min"``, ``"cond"`` or ``"det"``.
    fix : values of other states (SI); unspecified states stay at hover.
    envelope : :class:`ioext_pin.engine.envelope.Envelope` for default ranges and the dashed box
        (default: ``problem.default_envelope``).
    platform : the :class:`ioext_pin.platforms.model.Platform` behind the problem: attaches the
        closed
        forms (:func:`ioext_pin.gamma.closed_form.summary`) and checks them on the grid.
    """
    from ioext_pin.gamma.batch import BatchKernel, batch_kernel

    names = tuple(problem.state_names)
    for what, name in (("--x", x_name), ("--y", y_name)):
        if name not in names:
            raise ConfigError(f"{what}: unknown state {name!r} (states: {', '.join(names)})")
    if x_name == y_name:
        raise ConfigError(f"--x and --y must differ (both {x_name!r})")
    if metric not in METRICS:
        raise ConfigError(f"unknown metric {metric!r} (one of {', '.join(METRICS)})")
    if problem.defect is not None:
        raise ConfigError(f"{problem.description}: no map of Gamma: {problem.defect}")
    if metric == "det" and problem.p != problem.m:
        raise ConfigError(f"--metric det needs a square Gamma, this one is {problem.p}x"
                          f"{problem.m} (use sigma_min or cond)")
    if int(res) < 2:
        raise ConfigError(f"--res must be >= 2, got {res}")
    x0 = hover_state(problem)
    for name, value in (fix or {}).items():
        if name not in names:
            raise ConfigError(f"--fix: unknown state {name!r} (states: {', '.join(names)})")
        if name in (x_name, y_name):
            raise ConfigError(f"--fix {name}: {name} is swept")
        if not np.isfinite(value):
            raise ConfigError(f"--fix {name}: value must be finite")
        x0[names.index(name)] = float(value)
    envelope = envelope if envelope is not None else problem.default_envelope
    xr = x_range or default_range(problem, x_name, envelope)
    yr = y_range or default_range(problem, y_name, envelope)
    xs, ys = np.linspace(*xr, int(res)), np.linspace(*yr, int(res))
    ix, iy = names.index(x_name), names.index(y_name)

    with ThreadPoolExecutor(max_workers=2) as pool:   # a cold cache compiles both at once
        gamma_k, a_k = pool.map(batch_kernel, (problem.Gamma_fn, problem.internal_A_fn))
    if a_k.n_in != len(names):
        raise ConfigError(f"internal_A_fn takes {a_k.n_in} states, expected {len(names)}")
    start = time.perf_counter()
    square = gamma_k.shape[0] == gamma_k.shape[1]
    masks: dict[str, np.ndarray] = {}

    def metric_of(kernel: BatchKernel, label: str, det: Future | None) -> np.ndarray:
        """The metric on the grid; the singular mask into ``masks[label]``."""
        if metric == "sigma_min":     # the kernel's sigma_min path: no sigma_max needed
            smin, singular = kernel.grid_sigma_min(x0, ix, xs, iy, ys)
            masks[label] = singular == 1.0
            return smin
        smin, smax = kernel.grid_singular_values(x0, ix, xs, iy, ys)
        masks[label] = singular_mask(smin, smax)
        if metric == "cond":
            return condition_number(smin, smax)
        return np.abs(det.result() if det is not None else kernel.grid_det(x0, ix, xs, iy, ys))

    # The kernels release the GIL: Γ's metric, det Γ and A's metric run on two threads.
    with ThreadPoolExecutor(max_workers=2) as pool:
        g_det_job = pool.submit(gamma_k.grid_det, x0, ix, xs, iy, ys) if square else None
        a_job = pool.submit(metric_of, a_k, "A", None)
        gamma = metric_of(gamma_k, "Gamma", g_det_job)
        internal_A = a_job.result()
        g_det = (g_det_job.result() if g_det_job is not None
                 else np.full((ys.size, xs.size), np.nan))
    elapsed = time.perf_counter() - start

    box = None
    if envelope is not None:
        lo, hi = envelope.bounds(problem)
        box = ((float(lo[ix]), float(hi[ix])), (float(lo[iy]), float(hi[iy])))
    result = MapResult(
        x_name=x_name, y_name=y_name, xs=xs, ys=ys, metric=metric,
        gamma=gamma, internal_A=internal_A, gamma_det=g_det,
        gamma_singular=masks["Gamma"], A_singular=masks["A"],
        base_state=x0, state_names=names, description=getattr(problem, "description", ""),
        envelope_box=box, elapsed=elapsed, command=command)
    from ioext_pin.gamma.closed_form_parameters import applies

    if platform is not None and applies(platform, names):
        result.closed_form = _closed_form_check(platform, result)
    return result


def grid_values(result: MapResult) -> dict[str, np.ndarray]:
    """State name -> value on the map's grid as broadcastable arrays: the x axis (1, nx), the
    y axis (ny, 1), the fixed states as scalars (for :func:`closed_form_summary.evaluate`)."""
    values = {n: np.asarray(v) for n, v in zip(result.state_names, result.base_state)}
    values[result.x_name] = result.xs[None, :]
    values[result.y_name] = result.ys[:, None]
    return values


def _closed_form_check(platform: Platform, result: MapResult) -> dict[str, Any]:
    """The closed forms (cached, :func:`ioext_pin.gamma.closed_form_summary.summary`) plus their
    agreement with the numeric det Γ on this grid.

    Relative difference where the closed form is nonzero; where it is exactly zero (a singular
    set, or everywhere when Γ is structurally singular) the numeric ``|det Γ|`` and the largest
    ``|det Γ|`` elsewhere (rounding: ~1e-16 of it), reported separately.
    """
    from ioext_pin.gamma import closed_form_summary as cf

    data = dict(cf.summary(platform))
    closed = cf.evaluate(data, data["det_gamma"], grid_values(result))
    ok = np.isfinite(closed) & np.isfinite(result.gamma_det)
    nonzero, zero = ok & (closed != 0.0), ok & (closed == 0.0)
    rel = np.abs(result.gamma_det[nonzero] - closed[nonzero]) / np.abs(closed[nonzero])
    data["grid_max_rel_error"] = float(rel.max()) if rel.size else None
    data["grid_points_compared"] = int(ok.sum())
    data["grid_points_where_zero"] = int(zero.sum())
    if zero.any():
        kernel_scale = np.abs(result.gamma_det[nonzero]).max() if nonzero.any() else None
        data["grid_max_abs_det_where_zero"] = float(np.abs(result.gamma_det[zero]).max())
        data["grid_det_scale"] = None if kernel_scale is None else float(kernel_scale)
    return data


def parse_fixed(items: Sequence[str]) -> dict[str, float]:
    """Parse ``NAME=VALUE`` strings (``--fix``) into a dict; :class:`ConfigError` on bad items."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = str(item).partition("=")
        if not sep:
            raise ConfigError(f"--fix: expected NAME=VALUE, got {item!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ConfigError(f"--fix {name}: {value!r} is not a number") from None
    return out
