"""Where to mount the auxiliary rotors: conditioning of Γ over the rotors' mounting parameters.

Mount parameters (``ROTOR.PARAM``, ROTOR an auxiliary rotor name of the platform file):

- ``azimuth`` (deg): direction of the thrust axis in the body x-y plane, from body +x towards +y;
- ``elevation`` (deg): angle of the thrust axis above the body x-y plane;
- ``dx``, ``dy``, ``dz`` (m): offset of the rotor position from the platform file's.

The rest of each rotor stays as in the platform file. A platform file may name the default study
in a ``[mount_study]`` table (``x``, ``y``: parameter names; ``range_x``, ``range_y``: [lo, hi],
used only for those two parameters). Default ranges: the whole sphere of directions for angles;
for offsets ``±`` the airframe's size (the largest rotor distance from the CoM,
:func:`default_range`).

Γ depends on the mounting only through the auxiliary wrench ``W`` (6 x k, per unit thrust, about
the CoM), which :func:`mounted_gamma_function` makes a parameter of the model: one engine build,
one compiled kernel for every mounting. The closed form (:mod:`ioext_pin.gamma.closed_form`) says
more for two rotors: ``det Γ = e3 . (a1 x a2) / (f3^2 cos(phi))`` with ``a_i`` the force
directions, so the offsets and the torque part never matter and Condition 2 fails exactly when the
two thrust axes and body z are coplanar (e.g. both rotors along one axis).

A study whose metric is flat to rounding over the grid (relative spread below :data:`FLAT_RTOL`)
reports the parameters as having **no effect**, names no best mounting, and is drawn as constant.
Data and statistics live here; pictures and pages in :mod:`ioext_pin.gamma.pages`.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ioext_pin.engine.conditioning import condition_number, singular_mask
from ioext_pin.engine.envelope import Envelope
from ioext_pin.errors import ConfigError
from ioext_pin.gamma.maps import FLAT_RTOL, is_flat
from ioext_pin.gamma.worst_case import WorstCase, find_worst_case
from ioext_pin.platforms.model import Platform, Rotor

__all__ = ["MOUNT_PARAMS", "FLAT_RTOL", "MountParameter", "MountStudy", "parse_parameter",
           "mounted_rotors", "mounted_gamma_function", "mount_study",
           "default_study_axes", "default_range", "is_flat", "coplanar_distance"]

MOUNT_PARAMS = {"azimuth": "deg", "elevation": "deg", "dx": "m", "dy": "m", "dz": "m"}
_ANGLE_RANGES = {"azimuth": (-180.0, 180.0), "elevation": (-90.0, 90.0)}
_CHUNK = 2048


@dataclass(frozen=True)
class MountParameter:
    """One mounting parameter: rotor index/name and which quantity (see the module docstring)."""

    rotor: int
    rotor_name: str
    quantity: str

    @property
    def name(self) -> str:
        return f"{self.rotor_name}.{self.quantity}"

    @property
    def unit(self) -> str:
        return MOUNT_PARAMS[self.quantity]


def parse_parameter(platform: Platform, text: str) -> MountParameter:
    """``"ROTOR.PARAM"`` -> :class:`MountParameter` (:class:`ConfigError` naming the choices)."""
    names = [r.name for r in platform.auxiliary_rotors]
    rotor, sep, quantity = str(text).rpartition(".")
    if not sep or rotor not in names or quantity not in MOUNT_PARAMS:
        raise ConfigError(f"unknown mount parameter {text!r} (ROTOR.PARAM with ROTOR in "
                          f"{', '.join(names)} and PARAM in {', '.join(MOUNT_PARAMS)})")
    return MountParameter(names.index(rotor), rotor, quantity)


def default_range(platform: Platform, parameter: MountParameter) -> tuple[float, float]:
    """Angles: the whole sphere (deg). Offsets (m): ``±L`` with ``L`` the airframe's size, the
    largest distance of a rotor from the CoM (rounded up to the cm)."""
    if parameter.quantity in _ANGLE_RANGES:
        return _ANGLE_RANGES[parameter.quantity]
    rotors = platform.legacy_rotors + platform.auxiliary_rotors
    size = max(float(np.linalg.norm(r.position - platform.com)) for r in rotors)
    size = max(np.ceil(size * 100.0) / 100.0, 0.01)
    return -size, size


def default_study_axes(platform: Platform, x: str | None = None, y: str | None = None
                       ) -> tuple[str, str, tuple[float, float] | None, tuple[float, float] | None]:
    """(x, y, range_x, range_y): the swept parameters (given, else the platform file's
    ``[mount_study]``, else the last auxiliary rotor's azimuth and elevation) and the file's
    ranges, which apply only to the parameter the file names for them (else None: the
    parameter's :func:`default_range`)."""
    table = dict(platform.settings.get("mount_study", {}) or {})
    last = platform.auxiliary_rotors[-1].name
    file_x = str(table.get("x", f"{last}.azimuth"))
    file_y = str(table.get("y", f"{last}.elevation"))

    def rng(key: str, name: str, file_name: str) -> tuple[float, float] | None:
        value = table.get(key)
        if value is None or name != file_name:
            return None
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ConfigError(f"{platform.platform_file}: mount_study.{key} must be "
                              "[lo, hi]") from None
        return lo, hi

    x, y = x or file_x, y or file_y
    return x, y, rng("range_x", x, file_x), rng("range_y", y, file_y)


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _angles(axis: np.ndarray) -> tuple[float, float]:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    azimuth = np.degrees(np.arctan2(a[1], a[0]))
    return float(azimuth), float(np.degrees(np.arcsin(np.clip(a[2], -1.0, 1.0))))


def mounted_rotors(platform: Platform, values: Mapping[MountParameter, float]) -> tuple[Rotor, ...]:
    """The auxiliary rotors with the given mounting parameters applied (others as in the file)."""
    rotors = list(platform.auxiliary_rotors)
    for index, rotor in enumerate(rotors):
        mine = {p.quantity: v for p, v in values.items() if p.rotor == index}
        if not mine:
            continue
        az, el = _angles(rotor.axis)
        axis = _direction(mine.get("azimuth", az), mine.get("elevation", el))
        offset = np.array([mine.get(q, 0.0) for q in ("dx", "dy", "dz")])
        rotors[index] = dataclasses.replace(rotor, axis=axis, position=rotor.position + offset)
    return tuple(rotors)


def mounted_gamma_function(platform: Platform, *, aux: str = "double_integrator") -> ca.Function:
    """``Gamma_mounted(xw)`` with ``xw = [x; vec(W)]`` (``vec`` column-major, 6 k entries) -> Γ.

    One build of the engine with the auxiliary wrench ``W`` as a parameter of the model
    (:func:`ioext_pin.platforms.quadrotor.build_system` with ``wrench_as_states``), so a single
    compiled kernel evaluates Γ of every mounting.
    """
    from ioext_pin.platforms.quadrotor import build_problem

    problem = build_problem(platform, aux=aux, wrench_as_states=True)
    n_w = 6 * len(platform.auxiliary_rotors)
    xw = ca.SX.sym("xw", problem.n)
    x, w = xw[:problem.n - n_w], xw[problem.n - n_w:]
    gamma = problem.Gamma_fn(ca.vertcat(x[:12], w, x[12:]))
    return ca.Function("Gamma_mounted", [xw], [gamma], ["xw"], ["Gamma"])


@dataclass
class MountStudy:
    """Conditioning of Γ over a grid of two mounting parameters (arrays ``[j, i]``).

    Attributes
    ----------
    x, y : the swept parameters; xs, ys their values (deg or m).
    hover_sigma_min, hover_cond : at hover (``f3 = m g``, all else 0).
    worst_sigma_min, worst_cond : over hover, the nominal mounting's optimised worst state
        (with ``worst_case``) and ``samples`` seeded envelope states.
    axis_det : ``e3 . (a1 x a2)`` of the unit thrust directions (the closed form's factor; NaN
        unless there are exactly two auxiliary rotors).
    fails : Condition 2 fails (Γ singular, :mod:`ioext_pin.engine.conditioning`, at some
        evaluated state) at these mountings; undefined states are counted in ``undefined``.
    flat : the worst σ_min is flat to rounding over the grid (:func:`is_flat`): the parameters
        have no effect on Γ, and ``best`` is None.
    nominal, best : the platform file's mounting and the best-conditioned one on the grid,
        each with parameters, rotor axes/positions and metrics (best also with its optimised
        worst case over the envelope).
    named : a few telling mountings (e.g. both rotors along one axis) with their metrics.
    failing_set, nominal_distance_deg : where Condition 2 fails, in words from the closed form
        (two rotors, outputs phi and theta: iff a1, a2 and e3 are coplanar), and the smallest
        rotation (deg) of one nominal thrust axis that reaches that set (:func:`coplanar_distance`;
        None when the closed form does not apply). ``fail_fraction`` (the share of grid
        cells) measures the grid, not the set (which has measure zero).
    best_note : set when ``best`` is the nominal mounting because the optimised one (the grid's
        best cell polished by Nelder-Mead) is rated below it by the worst-case search.
    """

    x: MountParameter
    y: MountParameter
    xs: np.ndarray
    ys: np.ndarray
    hover_sigma_min: np.ndarray
    hover_cond: np.ndarray
    worst_sigma_min: np.ndarray
    worst_cond: np.ndarray
    axis_det: np.ndarray
    fails: np.ndarray
    undefined: np.ndarray
    samples: int
    seed: int
    nominal: dict[str, Any]
    best: dict[str, Any] | None
    named: dict[str, dict[str, Any]]
    elapsed: float
    command: str = ""
    failing_set: str = ""
    nominal_distance_deg: float | None = None
    best_note: str = ""

    @property
    def flat(self) -> bool:
        return self.best is None

    def to_dict(self) -> dict[str, Any]:
        return {"x": self.x.name, "y": self.y.name, "units": [self.x.unit, self.y.unit],
                "range_x": [float(self.xs[0]), float(self.xs[-1])],
                "range_y": [float(self.ys[0]), float(self.ys[-1])],
                "resolution": [int(self.xs.size), int(self.ys.size)],
                "samples": self.samples, "seed": self.seed,
                "fail_fraction": float(self.fails.mean()),
                "undefined_evaluations": int(self.undefined.sum()),
                "effect": "none (flat to rounding)" if self.flat else "varies",
                "flat_rtol": FLAT_RTOL, "nominal": self.nominal,
                "best": self.best, "named": self.named, "elapsed_s": self.elapsed,
                "command": self.command,
                "failing_set": self.failing_set,
                "nominal_distance_deg": self.nominal_distance_deg,
                "best_note": self.best_note,
                "closed_form": "det Γ = e3·(a1 × a2) / (f3² cos φ): Condition 2 fails iff the "
                               "thrust axes a1, a2 and body z are coplanar; offsets do not matter"}


def mount_study(platform: Platform, x: str, y: str, *, x_range: tuple[float, float] | None = None,
                y_range: tuple[float, float] | None = None, res: int = 121, samples: int = 64,
                seed: int = 0, envelope: Envelope | None = None, aux: str = "double_integrator",
                worst_case: bool = True, command: str = "") -> MountStudy:
    """Sweep two mounting parameters and evaluate Γ's conditioning at each mounting.

    Parameters
    ----------
    platform : :class:`ioext_pin.platforms.model.Platform` (its auxiliary rotors are re-mounted).
    x, y : mount parameter names (``ROTOR.PARAM``).
    x_range, y_range : (lo, hi) in deg or m (defaults: :func:`default_range`).
    res : grid points per axis; samples : envelope states per mounting (seeded by ``seed``).
    envelope : :class:`ioext_pin.engine.envelope.Envelope` (default: the problem's).
    worst_case : also run the multi-start worst-case search for the best mounting.
    """
    from ioext_pin.gamma.batch import batch_kernel
    from ioext_pin.platforms.quadrotor import build_problem

    px, py = parse_parameter(platform, x), parse_parameter(platform, y)
    if px == py:
        raise ConfigError(f"the two mount parameters must differ (both {px.name})")
    if int(res) < 2 or int(samples) < 0:
        raise ConfigError("--res must be >= 2 and --samples >= 0")
    xr = x_range or default_range(platform, px)
    yr = y_range or default_range(platform, py)
    for name, (low, high) in ((px.name, xr), (py.name, yr)):
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise ConfigError(f"{name}: range must be finite with lo < hi, got {low}:{high}")
    xs, ys = np.linspace(*xr, int(res)), np.linspace(*yr, int(res))
    problem = build_problem(platform, aux=aux)
    if problem.defect is not None:
        raise ConfigError(f"{problem.description}: no mounting study: {problem.defect}")
    envelope = envelope if envelope is not None else problem.default_envelope
    if envelope is None:
        raise ConfigError(f"{problem.description}: no envelope given and no default envelope")
    hover = np.zeros(problem.n)
    hover[problem.state_names.index("f3")] = problem.weight
    start = time.perf_counter()
    lo, hi = envelope.bounds(problem)
    mounted = mounted_gamma_function(platform, aux=aux)
    kernel = batch_kernel(mounted)      # the one compiled kernel: every mounting, every search
    names = tuple(problem.state_names)
    searches: dict[str, Any] = {}
    adversarial = np.empty((0, problem.n))
    if worst_case:   # the nominal mounting's worst state joins the states every mounting faces
        searches["nominal"] = _mounted_worst_case(mounted, _wrench(platform, {}), lo, hi, names,
                                                  seed)
        adversarial = np.array([list(searches["nominal"].state.values())])
    sampled = envelope.sample(problem, int(samples), seed) if samples else adversarial[:0]
    states = np.vstack([hover[None], adversarial, sampled])
    k = len(platform.auxiliary_rotors)

    def evaluate(wrenches: np.ndarray) -> dict[str, np.ndarray]:
        """Metrics of the mountings with these wrenches (M, 6 k) over ``states``."""
        chunks = [wrenches[c:c + _CHUNK] for c in range(0, len(wrenches), _CHUNK)]
        with ThreadPoolExecutor(max_workers=2) as pool:   # the kernel releases the GIL
            parts = list(pool.map(lambda w: kernel.pair_singular_values(states, w), chunks))
        smin = np.hstack([lo for lo, _ in parts])
        smax = np.hstack([hi for _, hi in parts])
        cond = condition_number(smin, smax)
        undefined = ~np.isfinite(smin) | ~np.isfinite(smax)
        axes = wrenches.reshape(-1, k, 6)[:, :, :3]
        axes = axes / np.linalg.norm(axes, axis=2, keepdims=True)
        axis_det = (np.cross(axes[:, 0], axes[:, 1])[:, 2] if k == 2
                    else np.full(len(wrenches), np.nan))
        return {"hover_sigma_min": smin[0], "hover_cond": cond[0],
                "worst_sigma_min": np.nanmin(np.where(undefined, np.inf, smin), axis=0),
                "worst_cond": np.nanmax(np.where(undefined, -np.inf, cond), axis=0),
                "axis_det": axis_det, "fails": singular_mask(smin, smax).any(axis=0),
                "undefined": undefined.sum(axis=0)}

    gx, gy = np.meshgrid(xs, ys)
    grid = {key: v.reshape(ys.size, xs.size)
            for key, v in evaluate(_wrench(platform, {px: gx.ravel(), py: gy.ravel()})).items()}
    nominal_params = {px: _current(platform, px), py: _current(platform, py)}
    flat = is_flat(np.where(grid["fails"], 0.0, grid["worst_sigma_min"]))
    best_params = None
    if not flat:
        score = np.where(grid["fails"], -np.inf, grid["worst_sigma_min"])
        j, i = np.unravel_index(int(np.argmax(score)), score.shape)
        best_params = {px: float(xs[i]), py: float(ys[j])}
    named_params = _named_mountings(platform, px, py)
    points = [nominal_params, *([best_params] if best_params else []), *named_params.values()]
    point_values = evaluate(np.vstack([_wrench(platform, p) for p in points]))

    def entry(index: int, params: Mapping[MountParameter, float]) -> dict[str, Any]:
        rotors = mounted_rotors(platform, params)
        return {"params": {p.name: float(v) for p, v in params.items()},
                "axes": [r.axis.round(6).tolist() for r in rotors],
                "positions": [r.position.round(6).tolist() for r in rotors],
                **{key: (bool(v[index]) if key == "fails" else
                         int(v[index]) if key == "undefined" else _finite(v[index]))
                   for key, v in point_values.items()}}

    nominal = entry(0, nominal_params)
    best = entry(1, best_params) if best_params else None
    if best_params is not None:   # polish the grid's best cell with the optimiser
        polished = _optimise_mounting(lambda p: float(evaluate(_wrench(platform, p))[
            "worst_sigma_min"][0]), best_params, px, py, xr, yr)
        points[1] = polished
        point_values = evaluate(np.vstack([_wrench(platform, p) for p in points]))
        best_params = polished
        best = entry(1, best_params)
    first_named = 2 if best_params else 1
    named = {label: entry(first_named + n, params)
             for n, (label, params) in enumerate(named_params.items())}
    if worst_case and best_params and best is not None and not best["fails"]:
        searches["best"] = _mounted_worst_case(mounted, _wrench(platform, best_params), lo, hi,
                                               names, seed)
    for key, target in (("nominal", nominal), ("best", best)):
        if key in searches and target is not None:
            target["worst_case"] = {**searches[key].to_dict(),
                                    "summary": searches[key].summary_text()}
    note = ""
    if best is not None and (best["fails"] or (
            "best" in searches and "nominal" in searches
            and searches["best"].value < searches["nominal"].value)):
        note = ("the nominal mounting: the worst-case search rates no optimised mounting above "
                "it" if not best["fails"] else "the nominal mounting: the optimised one fails "
                "Condition 2")
        best = dict(nominal)
    failing, distance = _failing_set(platform)
    return MountStudy(x=px, y=py, xs=xs, ys=ys, samples=int(samples), seed=int(seed),
                      nominal=nominal, best=best, named=named,
                      elapsed=time.perf_counter() - start, command=command,
                      failing_set=failing, nominal_distance_deg=distance, best_note=note, **grid)


def coplanar_distance(a1: np.ndarray, a2: np.ndarray) -> float:
    """Smallest rotation (deg) of one of the two thrust directions that makes ``a1``, ``a2``
    and ``e3`` coplanar: ``asin(|e3 . (a1 x a2)| / max(|a1 x e3|, |a2 x e3|))`` for unit axes
    (the angle of ``a2`` from the plane of ``a1`` and ``e3``, or of ``a1`` from that of ``a2``;
    0 when an axis is along ``e3``)."""
    a1, a2 = (np.asarray(a, float) / np.linalg.norm(a) for a in (a1, a2))
    e3 = np.array([0.0, 0.0, 1.0])
    t = abs(float(np.dot(e3, np.cross(a1, a2))))
    lever = max(np.linalg.norm(np.cross(a1, e3)), np.linalg.norm(np.cross(a2, e3)))
    if lever == 0.0:
        return 0.0
    return float(np.degrees(np.arcsin(min(1.0, t / lever))))


def _failing_set(platform: Platform) -> tuple[str, float | None]:
    """The failing set in words and the nominal mounting's distance from it (deg)."""
    from ioext_pin.gamma.closed_form_parameters import applies

    if not applies(platform):
        return ("no closed form for this platform (it covers two auxiliary rotors with outputs "
                "phi, theta): see the grid and the worst-case search", None)
    W = np.asarray(platform.auxiliary_wrench, float)
    distance = coplanar_distance(W[:3, 0], W[:3, 1])
    return ("Condition 2 fails iff the thrust axes a1, a2 and body z (e3) are coplanar "
            "(det Γ = e3·(a1 × a2) / (f3² cos φ)); rotor offsets and torques never matter",
            distance)


def _optimise_mounting(worst_sigma: Any, start: Mapping[MountParameter, float],
                       px: MountParameter, py: MountParameter, xr: tuple[float, float],
                       yr: tuple[float, float]) -> dict[MountParameter, float]:
    """Maximise the worst sigma_min over the two parameters from ``start`` (Nelder-Mead inside
    the ranges); the start when the optimiser finds nothing better."""
    from scipy.optimize import minimize

    lo, hi = np.array([xr[0], yr[0]]), np.array([xr[1], yr[1]])

    def params(v: np.ndarray) -> dict[MountParameter, float]:
        v = np.clip(v, lo, hi)
        return {px: float(v[0]), py: float(v[1])}

    def cost(v: np.ndarray) -> float:
        value = worst_sigma(params(v))
        return -value if np.isfinite(value) else 0.0

    x0 = np.array([start[px], start[py]], float)
    res = minimize(cost, x0, method="Nelder-Mead",
                   options={"maxiter": 120, "xatol": 1e-3 * float(np.max(hi - lo))})
    return params(res.x) if cost(res.x) < cost(x0) else dict(start)


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _mounted_worst_case(mounted: ca.Function, wrench: np.ndarray, lo: np.ndarray,
                        hi: np.ndarray, names: tuple[str, ...], seed: int) -> WorstCase:
    """:func:`find_worst_case` of one mounting: the mounted Γ with its wrench coordinates fixed
    (equal bounds), so the study's one compiled kernel serves the search too."""
    w = np.asarray(wrench, float).reshape(-1)
    wnames = tuple(f"W{i}" for i in range(w.size))
    found = find_worst_case(mounted, np.concatenate([lo, w]), np.concatenate([hi, w]),
                            names=names + wnames, samples=4000, starts=8, seed=seed)
    return dataclasses.replace(
        found, state={n: found.state[n] for n in names},
        sampled_state={n: found.sampled_state[n] for n in names})


def _wrench(platform: Platform, values: Mapping[MountParameter, float | np.ndarray]
            ) -> np.ndarray:
    """Auxiliary wrench per unit thrust (about the CoM, ``vec`` column-major: 6 k entries) of the
    mountings with these parameter values: (6 k,) for scalars, (M, 6 k) for arrays of M values
    (the vectorised form of :func:`mounted_rotors` + :meth:`Rotor.wrench_per_thrust`)."""
    arrays = {p: np.asarray(v, float) for p, v in values.items()}
    shape = np.broadcast_shapes(*(a.shape for a in arrays.values())) if arrays else ()
    columns = []
    for index, rotor in enumerate(platform.auxiliary_rotors):
        mine = {p.quantity: a for p, a in arrays.items() if p.rotor == index}
        axis, position = np.broadcast_to(rotor.axis, (*shape, 3)), rotor.position
        if "azimuth" in mine or "elevation" in mine:
            az0, el0 = _angles(rotor.axis)
            az = np.radians(np.broadcast_to(mine.get("azimuth", az0), shape))
            el = np.radians(np.broadcast_to(mine.get("elevation", el0), shape))
            axis = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
        offset = np.stack([np.broadcast_to(mine.get(q, 0.0), shape) for q in ("dx", "dy", "dz")],
                          -1)
        torque = (np.cross(position + offset - platform.com, axis)
                  - rotor.spin * rotor.drag_torque_per_thrust * axis)
        columns.append(np.concatenate([axis, torque], axis=-1))
    return np.concatenate(columns, axis=-1)


def _current(platform: Platform, p: MountParameter) -> float:
    rotor = platform.auxiliary_rotors[p.rotor]
    if p.quantity in ("azimuth", "elevation"):
        return _angles(rotor.axis)[0 if p.quantity == "azimuth" else 1]
    return 0.0


def _named_mountings(platform: Platform, px: MountParameter,
                     py: MountParameter) -> dict[str, dict[MountParameter, float]]:
    """Telling mountings expressible with the two swept parameters."""
    first = platform.auxiliary_rotors[0]
    az0, el0 = _angles(first.axis)
    out: dict[str, dict[MountParameter, float]] = {}
    swept = {(p.rotor, p.quantity): p for p in (px, py)}
    other = next((p.rotor for p in (px, py)
                  if p.rotor != 0 and p.quantity in ("azimuth", "elevation")), None)
    if other is not None and (other, "azimuth") in swept:
        pa = swept[(other, "azimuth")]
        pe = swept.get((other, "elevation"))
        collinear = {pa: az0, **({pe: el0} if pe else {})}
        out[f"both along the axis of {first.name} (collinear)"] = collinear
        out["perpendicular in the x-y plane"] = {pa: az0 + 90.0, **({pe: 0.0} if pe else {})}
        if pe:
            out[f"{pa.rotor_name} along body z"] = {pa: 0.0, pe: 90.0}
    return out
