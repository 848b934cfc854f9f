"""Where to mount the auxiliary rotors: conditioning of Γ over the rotors' mounting parameters.

Mount parameters (``ROTOR.PARAM``, ROTOR an auxiliary rotor name of the platform file):

- ``azimuth`` (deg): direction of the thrust axis in the body x-y plane, from body +x towards +y;
- ``elevation`` (deg): angle of the thrust axis above the body x-y plane;
- ``dx``, ``dy``, ``dz`` (m): offset of the rotor position from the platform file's.

The rest of each rotor stays as in the platform file. A platform file may name the default study
in a ``[mount_study]`` table (``x``, ``y``: parameter names; ``range_x``, ``range_y``: [lo, hi]).

Γ depends on the mounting only through the auxiliary wrench ``W`` (6x2, per unit thrust, about
the CoM) and is affine in it (``W`` enters the plant linearly, through ``R W_force c2`` and
``J^-1 W_torque c2``; Γ collects the coefficients of the highest derivatives, which are linear in
``W``). :func:`mounted_gamma_function` builds ``Γ(x, vec W)`` from the engine's Γ of 13 platforms
(the nominal one and one per entry of ``W``) and checks it against a direct build with a random
``W``, so a single compiled kernel evaluates every mounting. The closed form
(:mod:`ioext_pin.gamma.closed_form`) says more: ``det Γ = e3 . (a1 x a2) / (f3^2 cos(phi))`` with
``a_i`` the force directions, so the offsets and the torque part never matter and Condition 2
fails exactly when the two thrust axes and body z are coplanar (e.g. both rotors along one axis).
"""

from __future__ import annotations

import dataclasses
import html
import json
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from tqdm import tqdm

from ioext_pin.errors import ConfigError

__all__ = ["MOUNT_PARAMS", "MountParameter", "MountStudy", "parse_parameter", "mounted_rotors",
           "mounted_gamma_function", "mount_study", "default_study_axes"]

MOUNT_PARAMS = {"azimuth": "deg", "elevation": "deg", "dx": "m", "dy": "m", "dz": "m"}
_DEFAULT_RANGES = {"azimuth": (-180.0, 180.0), "elevation": (-90.0, 90.0), "dx": (-0.3, 0.3),
                   "dy": (-0.3, 0.3), "dz": (-0.3, 0.3)}
_SINGULAR_RTOL = 1e-10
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


def parse_parameter(platform: Any, text: str) -> MountParameter:
    """``"ROTOR.PARAM"`` -> :class:`MountParameter` (:class:`ConfigError` naming the choices)."""
    names = [r.name for r in platform.auxiliary_rotors]
    rotor, sep, quantity = str(text).rpartition(".")
    if not sep or rotor not in names or quantity not in MOUNT_PARAMS:
        raise ConfigError(f"unknown mount parameter {text!r} (ROTOR.PARAM with ROTOR in "
                          f"{', '.join(names)} and PARAM in {', '.join(MOUNT_PARAMS)})")
    return MountParameter(names.index(rotor), rotor, quantity)


def default_study_axes(platform: Any) -> tuple[str, str, tuple[float, float] | None,
                                                 tuple[float, float] | None]:
    """(x, y, range_x, range_y) from the platform file's ``[mount_study]`` table, else the
    azimuth and elevation of the last auxiliary rotor over the whole sphere of directions."""
    table = dict(platform.settings.get("mount_study", {}) or {})
    last = platform.auxiliary_rotors[-1].name
    x = str(table.get("x", f"{last}.azimuth"))
    y = str(table.get("y", f"{last}.elevation"))

    def rng(key: str) -> tuple[float, float] | None:
        value = table.get(key)
        if value is None:
            return None
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ConfigError(f"{platform.platform_file}: mount_study.{key} must be "
                              "[lo, hi]") from None
        return lo, hi

    return x, y, rng("range_x"), rng("range_y")


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _angles(axis: np.ndarray) -> tuple[float, float]:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    azimuth = np.degrees(np.arctan2(a[1], a[0]))
    return float(azimuth), float(np.degrees(np.arcsin(np.clip(a[2], -1.0, 1.0))))


def mounted_rotors(platform: Any, values: Mapping[MountParameter, float]) -> tuple[Any, ...]:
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


class _WrenchPlatform:
    """A platform seen by the engine with another auxiliary wrench (all else delegated)."""

    def __init__(self, platform: Any, wrench: np.ndarray) -> None:
        self._platform = platform
        self.auxiliary_wrench = np.asarray(wrench, float)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._platform, name)


def mounted_gamma_function(platform: Any, *, aux: str = "double_integrator",
                           seed: int = 0) -> ca.Function:
    """``Gamma_mounted(xw)`` with ``xw = [x (18); vec(W) (12, column-major)]`` -> Γ (6x6).

    Built from the engine (:func:`ioext_pin.platforms.quadrotor.build_problem`) by affine interpolation in
    ``W`` and verified against a direct build for a random ``W`` at random states; raises
    :class:`ConfigError` if the engine's Γ is not affine in ``W`` (then this study does not apply).
    """
    from ioext_pin.platforms.quadrotor import build_problem

    W0 = np.asarray(platform.auxiliary_wrench, float)
    if W0.shape != (6, 2):
        raise ConfigError(f"the mounting study needs 2 auxiliary rotors, found {W0.shape[1]}")

    def gamma(W: np.ndarray) -> ca.Function:
        return build_problem(_WrenchPlatform(platform, W), aux=aux).Gamma_fn

    base = gamma(W0)
    n = base.nnz_in(0)
    x, w = ca.SX.sym("x", n), ca.SX.sym("w", 12)
    G0 = base(x)
    G = G0
    for k in range(12):
        E = np.zeros(12)
        E[k] = 1.0
        G = G + (w[k] - W0.ravel(order="F")[k]) * (gamma(W0 + E.reshape(2, 6).T)(x) - G0)
    xw = ca.vertcat(x, w)
    fn = ca.Function("Gamma_mounted", [xw], [ca.cse(G)], ["xw"], ["Gamma"])
    rng = np.random.default_rng(seed)
    W = rng.normal(size=(6, 2))
    direct = gamma(W)
    for _ in range(6):
        xs = rng.uniform(-1.0, 1.0, n)
        xs[12] = rng.uniform(5.0, 40.0)
        ref = np.array(direct(xs))
        got = np.array(fn(np.concatenate([xs, W.ravel(order="F")])))
        if not np.allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max()):
            raise ConfigError("Γ is not affine in the auxiliary wrench for this engine/platform: "
                              "the mounting study does not apply")
    return fn


@dataclass
class MountStudy:
    """Conditioning of Γ over a grid of two mounting parameters (arrays ``[j, i]``).

    Attributes
    ----------
    x, y : the swept parameters; xs, ys their values (deg or m).
    hover_sigma_min, hover_cond : at hover (``f3 = m g``, all else 0).
    worst_sigma_min, worst_cond : over hover, the nominal mounting's optimised worst state
        (with ``worst_case``) and ``samples`` seeded envelope states.
    axis_det : ``e3 . (a1 x a2)`` of the unit thrust directions (the closed form's factor).
    fails : Condition 2 fails (Γ singular at some evaluated state) at these mountings.
    nominal, best : the platform file's mounting and the best-conditioned one on the grid,
        each with parameters, rotor axes/positions and metrics (best also with its optimised
        worst case over the envelope).
    named : a few telling mountings (e.g. both rotors along one axis) with their metrics.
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
    samples: int
    seed: int
    nominal: dict[str, Any]
    best: dict[str, Any]
    named: dict[str, dict[str, Any]]
    elapsed: float
    command: str = ""
    files: dict[str, Path] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"x": self.x.name, "y": self.y.name, "units": [self.x.unit, self.y.unit],
                "range_x": [float(self.xs[0]), float(self.xs[-1])],
                "range_y": [float(self.ys[0]), float(self.ys[-1])],
                "resolution": [int(self.xs.size), int(self.ys.size)],
                "samples": self.samples, "seed": self.seed,
                "fail_fraction": float(self.fails.mean()), "nominal": self.nominal,
                "best": self.best, "named": self.named, "elapsed_s": self.elapsed,
                "command": self.command,
                "closed_form": "det Γ = e3·(a1 × a2) / (f3² cos φ): Condition 2 fails iff the "
                               "thrust axes a1, a2 and body z are coplanar; offsets do not matter"}

    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write ``mount.png``, ``mount.npz``, ``mount.json`` and ``mount.html``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = {k: out / f"mount.{k}" for k in ("png", "npz", "json", "html")}
        np.savez_compressed(files["npz"], xs=self.xs, ys=self.ys, x=self.x.name, y=self.y.name,
                            hover_sigma_min=self.hover_sigma_min, hover_cond=self.hover_cond,
                            worst_sigma_min=self.worst_sigma_min, worst_cond=self.worst_cond,
                            axis_det=self.axis_det, fails=self.fails,
                            summary=json.dumps(self.to_dict()))
        files["json"].write_text(json.dumps(self.to_dict(), indent=1))
        self.plot(files["png"])
        files["html"].write_text(self._html(files))
        self.files = files
        return files

    def plot(self, path: str | Path) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.colors import ListedColormap, LogNorm
        from matplotlib.patches import Patch

        fig, axes = plt.subplots(1, 3, figsize=(17, 5), constrained_layout=True)
        extent = (self.xs[0], self.xs[-1], self.ys[0], self.ys[-1])
        red = ListedColormap(["red"]).with_extremes(bad=(0.0, 0.0, 0.0, 0.0))
        panels = ((self.hover_sigma_min, "σ_min(Γ) at hover"),
                  (self.worst_sigma_min, f"worst σ_min(Γ) over {self.samples} envelope states"),
                  (np.abs(self.axis_det), "|e3·(a1 × a2)| (closed-form factor of det Γ)"))
        for ax, (values, title) in zip(axes, panels):
            v = np.where(self.fails, np.nan, values)
            pos = v[np.isfinite(v) & (v > 0)]
            spans = pos.size and pos.max() > 10 * pos.min()
            norm = LogNorm(pos.min(), pos.max()) if spans else None
            cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.6")
            im = ax.imshow(v, origin="lower", extent=extent, aspect="auto", cmap=cmap, norm=norm,
                           interpolation="nearest")
            fig.colorbar(im, ax=ax)
            ax.imshow(np.where(self.fails, 1.0, np.nan), origin="lower", extent=extent,
                      aspect="auto", cmap=red, vmin=0, vmax=1, interpolation="nearest")
            for point, marker, label in ((self.nominal, "o", "platform file"),
                                         (self.best, "*", "best")):
                px, py = point["params"][self.x.name], point["params"][self.y.name]
                ax.plot(px, py, marker, ms=12, mfc="white", mec="black", label=label)
            ax.set_xlabel(f"{self.x.name} [{self.x.unit}]")
            ax.set_ylabel(f"{self.y.name} [{self.y.unit}]")
            ax.set_title(title)
        axes[0].legend(handles=[*axes[0].get_legend_handles_labels()[0],
                                Patch(color="red", label="Condition 2 fails")], loc="upper right",
                       fontsize=8)
        fig.suptitle("Auxiliary-rotor mounting study")
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)

    def _html(self, files: Mapping[str, Path]) -> str:
        def row(label: str, entry: Mapping[str, Any]) -> str:
            return (f"<tr><td>{html.escape(label)}</td>"
                    f"<td>{html.escape(json.dumps(entry.get('params', {})))}</td>"
                    f"<td>{entry['hover_sigma_min']:.4g}</td>"
                    f"<td>{entry['worst_sigma_min']:.4g}</td>"
                    f"<td>{entry['worst_cond']:.4g}</td><td>{entry['axis_det']:.4g}</td>"
                    f"<td>{'fails' if entry['fails'] else 'holds'}</td></tr>")

        rows = row("platform file", self.nominal) + row("best on grid", self.best)
        rows += "".join(row(k, v) for k, v in self.named.items())
        wc_html = ""
        for label, entry in (("platform file", self.nominal), ("best", self.best)):
            wc = entry.get("worst_case")
            if wc:
                state = json.dumps({k: round(v, 4) for k, v in wc["state"].items()})
                wc_html += (f"<h2>Mounting '{label}': optimised worst case over the envelope</h2>"
                            f"<p>{html.escape(wc['summary'])}</p><p>worst state: <code>"
                            f"{html.escape(state)}</code></p>")
        return (
            "<!doctype html><html><head><meta charset='utf-8'><title>Mounting study</title>"
            "<style>body{font-family:sans-serif;max-width:1200px;margin:1em auto}"
            "td,th{border:1px solid #ccc;padding:2px 6px}table{border-collapse:collapse}</style>"
            "</head><body><h1>Where to mount the auxiliary rotors</h1>"
            f"<p>Regenerate: <code>{html.escape(self.command)}</code></p>"
            f"<img src='{files['png'].name}' style='max-width:100%'>"
            f"<p>Swept {html.escape(self.x.name)} [{self.x.unit}] x {html.escape(self.y.name)} "
            f"[{self.y.unit}] on a {self.xs.size}x{self.ys.size} grid; worst case over hover and "
            f"{self.samples} envelope states (seed {self.seed}); Condition 2 fails on "
            f"{100 * self.fails.mean():.2f}% of the grid (red). {self.elapsed:.2f} s.</p>"
            "<p><b>Closed form</b>: det Γ = e<sub>3</sub>·(a<sub>1</sub> × a<sub>2</sub>) / "
            "(f<sub>3</sub><sup>2</sup> cos φ), with a<sub>i</sub> the auxiliary thrust directions"
            ": Condition 2 fails exactly when the two thrust axes and body z are coplanar (e.g. "
            "both rotors along the same axis, or one along z); position offsets and torques do not"
            " enter Γ.</p>"
            "<table><tr><th>mounting</th><th>parameters</th><th>σ_min hover</th><th>worst σ_min"
            "</th><th>worst cond</th><th>e3·(a1×a2)</th><th>Condition 2</th></tr>"
            f"{rows}</table>{wc_html}"
            f"<p>Data: <a href='{files['npz'].name}'>{files['npz'].name}</a>, "
            f"<a href='{files['json'].name}'>{files['json'].name}</a></p></body></html>")


def _svals(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    bad = ~np.isfinite(M).all(axis=(-2, -1))
    s = np.linalg.svd(np.where(bad[..., None, None], 0.0, M), compute_uv=False)
    s[bad] = np.nan
    return s[..., -1], s[..., 0]


def mount_study(platform: Any, x: str, y: str, *, x_range: tuple[float, float] | None = None,
                y_range: tuple[float, float] | None = None, res: int = 121, samples: int = 64,
                seed: int = 0, envelope: Any = None, aux: str = "double_integrator",
                worst_case: bool = True, command: str = "") -> MountStudy:
    """Sweep two mounting parameters and evaluate Γ's conditioning at each mounting.

    Parameters
    ----------
    platform : :class:`ioext_pin.platforms.model.Platform` (its auxiliary rotors are re-mounted).
    x, y : mount parameter names (``ROTOR.PARAM``).
    x_range, y_range : (lo, hi) in deg or m (defaults: the full sphere for angles, ±0.3 m).
    res : grid points per axis; samples : envelope states per mounting (seeded by ``seed``).
    envelope : :class:`ioext_pin.engine.envelope.Envelope` (default: the problem's).
    worst_case : also run the multi-start worst-case search for the best mounting.
    """
    from ioext_pin.gamma.batch import batch_kernel
    from ioext_pin.platforms.quadrotor import build_problem
    from ioext_pin.gamma.worst_case import find_worst_case

    px, py = parse_parameter(platform, x), parse_parameter(platform, y)
    if px == py:
        raise ConfigError(f"the two mount parameters must differ (both {px.name})")
    if int(res) < 2 or int(samples) < 0:
        raise ConfigError("--res must be >= 2 and --samples >= 0")
    xr = x_range or _DEFAULT_RANGES[px.quantity]
    yr = y_range or _DEFAULT_RANGES[py.quantity]
    for name, (lo, hi) in ((px.name, xr), (py.name, yr)):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ConfigError(f"{name}: range must be finite with lo < hi, got {lo}:{hi}")
    xs, ys = np.linspace(*xr, int(res)), np.linspace(*yr, int(res))
    problem = build_problem(platform, aux=aux)
    envelope = envelope if envelope is not None else problem.default_envelope
    hover = np.zeros(problem.n)
    hover[problem.state_names.index("f3")] = problem.weight
    start = time.perf_counter()
    lo, hi = envelope.bounds(problem)
    searches: dict[str, Any] = {}
    adversarial = np.empty((0, problem.n))
    if worst_case:   # the nominal mounting's worst state joins the states every mounting faces
        searches["nominal"] = find_worst_case(problem.Gamma_fn, lo, hi,
                                              names=tuple(problem.state_names), samples=4000,
                                              starts=8, seed=seed)
        adversarial = np.array([list(searches["nominal"].state.values())])
    sampled = envelope.sample(problem, int(samples), seed) if samples else adversarial[:0]
    states = np.vstack([hover[None], adversarial, sampled])
    kernel = batch_kernel(mounted_gamma_function(platform, aux=aux, seed=seed))

    def evaluate(values: Sequence[Mapping[MountParameter, float]],
                 progress: bool = False) -> dict[str, np.ndarray]:
        wrenches = np.array([_wrench(platform, v) for v in values])          # (M, 12)
        smin = np.empty((states.shape[0], len(values)))
        smax = np.empty_like(smin)
        bar = tqdm(total=len(values), desc="mounting study", unit="mount", file=sys.stderr,
                   disable=None if progress else True, leave=False)  # None: only on a terminal
        for c in range(0, len(values), _CHUNK):                              # bounded memory
            W = wrenches[c:c + _CHUNK]
            XW = np.hstack([np.repeat(states, len(W), axis=0), np.tile(W, (states.shape[0], 1))])
            lo, hi = kernel.singular_values(XW)
            smin[:, c:c + len(W)] = lo.reshape(states.shape[0], -1)
            smax[:, c:c + len(W)] = hi.reshape(states.shape[0], -1)
            bar.update(len(W))
        bar.close()
        with np.errstate(divide="ignore", invalid="ignore"):
            cond = np.where(smin > 0, smax / smin, np.inf)
        singular = ~(smin > _SINGULAR_RTOL * smax)
        axes = wrenches.reshape(-1, 2, 6)[:, :, :3]
        axes = axes / np.linalg.norm(axes, axis=2, keepdims=True)
        return {"hover_sigma_min": smin[0], "hover_cond": cond[0],
                "worst_sigma_min": smin.min(axis=0), "worst_cond": cond.max(axis=0),
                "axis_det": np.cross(axes[:, 0], axes[:, 1])[:, 2], "fails": singular.any(axis=0)}

    grid_values = [{px: a, py: b} for b in ys for a in xs]
    grid = {k: v.reshape(ys.size, xs.size) for k, v in evaluate(grid_values, True).items()}
    nominal_params = {px: _current(platform, px), py: _current(platform, py)}
    score = np.where(grid["fails"], -np.inf, grid["worst_sigma_min"])
    j, i = np.unravel_index(int(np.argmax(score)), score.shape)
    best_params = {px: float(xs[i]), py: float(ys[j])}
    named_params = _named_mountings(platform, px, py)
    points = [nominal_params, best_params, *named_params.values()]
    point_values = evaluate(points)

    def entry(k: int, params: Mapping[MountParameter, float]) -> dict[str, Any]:
        rotors = mounted_rotors(platform, params)
        return {"params": {p.name: float(v) for p, v in params.items()},
                "axes": [r.axis.round(6).tolist() for r in rotors],
                "positions": [r.position.round(6).tolist() for r in rotors],
                **{key: (bool(v[k]) if key == "fails" else float(v[k]))
                   for key, v in point_values.items()}}

    nominal, best = entry(0, nominal_params), entry(1, best_params)
    named = {label: entry(2 + n, params) for n, (label, params) in enumerate(named_params.items())}
    if worst_case and not best["fails"]:
        remounted = platform.with_auxiliary_rotors(mounted_rotors(platform, best_params))
        searches["best"] = find_worst_case(build_problem(remounted, aux=aux).Gamma_fn, lo, hi,
                                           names=tuple(problem.state_names), samples=4000,
                                           starts=8, seed=seed)
    for key, target in (("nominal", nominal), ("best", best)):
        if key in searches:
            target["worst_case"] = {**searches[key].to_dict(), "summary": searches[key].summary()}
    return MountStudy(x=px, y=py, xs=xs, ys=ys, samples=int(samples), seed=int(seed),
                      nominal=nominal, best=best, named=named,
                      elapsed=time.perf_counter() - start, command=command, **grid)


def _wrench(platform: Any, values: Mapping[MountParameter, float]) -> np.ndarray:
    rotors = mounted_rotors(platform, values)
    W = np.column_stack([r.wrench_per_thrust(platform.com) for r in rotors])
    return W.ravel(order="F")


def _current(platform: Any, p: MountParameter) -> float:
    rotor = platform.auxiliary_rotors[p.rotor]
    if p.quantity in ("azimuth", "elevation"):
        return _angles(rotor.axis)[0 if p.quantity == "azimuth" else 1]
    return 0.0


def _named_mountings(platform: Any, px: MountParameter,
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
