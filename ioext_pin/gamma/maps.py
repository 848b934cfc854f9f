"""Singularity maps: a conditioning metric of Γ and of the internal A over two state coordinates.

The other states are fixed (at hover by default: ``f3 = m g``, everything else 0, or at given
values). Both matrices are evaluated on an N x N grid by the compiled batch kernels of
:mod:`ioext_pin.gamma.batch` (the states are generated inside the kernel). A grid point is

- *undefined* where the matrix has a non-finite entry (Γ needs ``A^-1``; both need
  ``cos(theta) != 0``), and
- *singular* where ``sigma_min <= SINGULAR_RTOL * sigma_max`` (numerically rank deficient).

Results: :class:`MapResult` with :meth:`~MapResult.save` writing a PNG heatmap (log colour scale
when the values span more than a decade; undefined points grey, singular points red, the
envelope box dashed, the closed-form singular/undefined sets drawn as lines), the raw grid (NPZ)
and a short HTML report.
"""

from __future__ import annotations

import html
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.errors import ConfigError

__all__ = ["METRICS", "SINGULAR_RTOL", "MapResult", "hover_state", "compute_map", "parse_range",
           "default_range", "parse_fixed"]

#: metric name -> label for plots
METRICS = {"sigma_min": "sigma_min", "cond": "condition number", "det": "|det|"}
#: relative singular-value threshold below which a matrix counts as singular
SINGULAR_RTOL = 1e-10
_ANGLES = ("phi", "theta", "psi")


def hover_state(problem: Any) -> np.ndarray:
    """Hover: every state 0 except the collective thrust ``f3 = m g`` (N)."""
    x = np.zeros(len(problem.state_names))
    if "f3" in problem.state_names and problem.weight is not None:
        x[problem.state_names.index("f3")] = float(problem.weight)
    return x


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


def default_range(problem: Any, name: str, envelope: Any) -> tuple[float, float]:
    """The envelope's range of ``name``; the full circle [-pi, pi] for attitude angles, so that
    their singular sets (``cos = 0``) are on the map."""
    if name in _ANGLES:
        return -np.pi, np.pi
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
    gamma_det : det Γ on the grid (signed; used to check the closed form).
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
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def stem(self) -> str:
        return f"gamma_{self.x_name}_{self.y_name}"

    def stats(self) -> dict[str, Any]:
        """Extremes of the maps, the worst grid point, and undefined/singular fractions."""
        out: dict[str, Any] = {}
        for label, values, singular in (("Gamma", self.gamma, self.gamma_singular),
                                        ("A", self.internal_A, self.A_singular)):
            finite = np.isfinite(values)
            entry: dict[str, Any] = {
                "undefined_fraction": float(1 - finite.mean()),
                "singular_fraction": float(singular.mean()),
            }
            if finite.any():
                worst = np.nanargmax(values) if self.metric == "cond" else np.nanargmin(values)
                j, i = np.unravel_index(worst, values.shape)
                entry.update(min=float(np.nanmin(values)), max=float(np.nanmax(values)),
                             worst={self.x_name: float(self.xs[i]), self.y_name: float(self.ys[j]),
                                    "value": float(values[j, i])})
            out[label] = entry
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no arrays)."""
        fixed = {n: float(v) for n, v in zip(self.state_names, self.base_state)
                 if n not in (self.x_name, self.y_name)}
        return {"x": self.x_name, "y": self.y_name, "metric": self.metric,
                "range_x": [float(self.xs[0]), float(self.xs[-1])],
                "range_y": [float(self.ys[0]), float(self.ys[-1])],
                "resolution": [int(self.xs.size), int(self.ys.size)], "fixed": fixed,
                "singular_rtol": SINGULAR_RTOL, "stats": self.stats(),
                "closed_form": self.closed_form, "elapsed_s": self.elapsed,
                "description": self.description, "command": self.command}

    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write ``<stem>.png``, ``<stem>.npz``, ``<stem>.html`` (and ``closed_form.json`` when
        a closed form is attached) into ``out_dir``; returns the paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        files = {"png": out / f"{self.stem}.png", "npz": out / f"{self.stem}.npz",
                 "html": out / f"{self.stem}.html"}
        np.savez_compressed(
            files["npz"], xs=self.xs, ys=self.ys, x_name=self.x_name, y_name=self.y_name,
            metric=self.metric, gamma=self.gamma, internal_A=self.internal_A,
            gamma_det=self.gamma_det, gamma_singular=self.gamma_singular,
            A_singular=self.A_singular, base_state=self.base_state,
            state_names=np.array(self.state_names), summary=json.dumps(self.to_dict()))
        self.plot(files["png"])
        if self.closed_form is not None:
            files["closed_form"] = out / "closed_form.json"
            files["closed_form"].write_text(json.dumps(self.closed_form, indent=1))
        files["html"].write_text(self._html(files))
        self.files = files
        return files

    # -- rendering ------------------------------------------------------------------------
    def plot(self, path: str | Path) -> None:
        """Two heatmaps side by side (Γ and the internal A) into a PNG."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import Patch, Rectangle

        fig, axes = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
        extent = (self.xs[0], self.xs[-1], self.ys[0], self.ys[-1])
        for ax, label, values, singular in (
                (axes[0], "Γ", self.gamma, self.gamma_singular),
                (axes[1], "internal A", self.internal_A, self.A_singular)):
            image = ax.imshow(values, origin="lower", extent=extent, aspect="auto",
                              norm=_norm(values), cmap=_cmap(self.metric), interpolation="nearest")
            fig.colorbar(image, ax=ax, label=f"{METRICS[self.metric]} of {label}")
            ax.imshow(np.where(singular, 1.0, np.nan), origin="lower", extent=extent,
                      aspect="auto", cmap=_solid("red"), vmin=0, vmax=1, interpolation="nearest")
            if self.envelope_box is not None:
                (x0, x1), (y0, y1) = self.envelope_box
                ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--",
                                       lw=1.2, ec="white"))
            self._closed_form_lines(ax, label)
            ax.set_xlabel(_axis_label(self.x_name))
            ax.set_ylabel(_axis_label(self.y_name))
            ax.set_title(f"{METRICS[self.metric]} of {label}")
            ax.set_facecolor("0.6")
        handles = [Patch(color="0.6", label="undefined"), Patch(color="red", label="singular"),
                   Patch(fill=False, ls="--", ec="k", label="envelope")]
        fig.legend(handles=handles, loc="lower center", ncol=3, frameon=False,
                   bbox_to_anchor=(0.5, -0.06))
        fig.suptitle(f"{self.description}: {self.y_name} vs {self.x_name}, "
                     f"{self.xs.size}x{self.ys.size} grid")
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)

    def _closed_form_lines(self, ax: Any, label: str) -> None:
        """Zero sets of the closed-form factors (only those depending on the two coordinates)."""
        if not self.closed_form:
            return
        from ioext_pin.gamma import closed_form as cf

        key = "gamma_factors" if label == "Γ" else "A_factors"
        X, Y = np.meshgrid(self.xs, self.ys)
        states = np.repeat(self.base_state[None], X.size, axis=0)
        states[:, self.state_names.index(self.x_name)] = X.ravel()
        states[:, self.state_names.index(self.y_name)] = Y.ravel()
        for factor in self.closed_form.get(key, []):
            values = cf.evaluate(factor, states).reshape(X.shape)
            if np.nanmin(values) < 0 < np.nanmax(values) or np.any(values == 0):
                ax.contour(X, Y, values, levels=[0.0], colors="black", linewidths=1.0,
                           linestyles=":")

    def _html(self, files: Mapping[str, Path]) -> str:
        d = self.to_dict()
        rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>"
                       for k, v in (("swept", f"{self.x_name} x {self.y_name}"),
                                    ("range x", d["range_x"]), ("range y", d["range_y"]),
                                    ("resolution", d["resolution"]), ("metric", self.metric),
                                    ("fixed states", d["fixed"]),
                                    ("evaluation time", f"{self.elapsed:.3f} s")))
        stats = "".join(
            f"<tr><td>{k}</td><td>{v.get('min', 'n/a')}</td><td>{v.get('max', 'n/a')}</td>"
            f"<td>{html.escape(str(v.get('worst', 'n/a')))}</td>"
            f"<td>{v['undefined_fraction']:.4f}</td><td>{v['singular_fraction']:.4f}</td></tr>"
            for k, v in d["stats"].items())
        closed = ""
        if self.closed_form:
            c = self.closed_form
            closed = (
                "<h2>Closed form (sympy, independent derivation)</h2><ul>"
                f"<li>det Γ = <code>{html.escape(c['det_gamma'])}</code></li>"
                f"<li>det A = <code>{html.escape(c['det_A'])}</code></li>"
                f"<li>Γ singular where: <code>{html.escape(c['singular_set'])}</code></li>"
                f"<li>Γ undefined where: <code>{html.escape(c['undefined_set'])}</code></li>"
                f"<li>check on this grid: max relative difference between the closed-form det Γ"
                f" and the compiled numeric det Γ = <b>{c.get('grid_max_rel_error', 'n/a')}</b>"
                f" over {c.get('grid_points_compared', 0)} defined points</li></ul>")
        return (
            "<!doctype html><html><head><meta charset='utf-8'>"
            f"<title>Singularity map {html.escape(self.stem)}</title>"
            "<style>body{font-family:sans-serif;max-width:1100px;margin:1em auto}"
            "td,th{border:1px solid #ccc;padding:2px 6px}table{border-collapse:collapse}</style>"
            f"</head><body><h1>Singularity map: {html.escape(self.y_name)} vs "
            f"{html.escape(self.x_name)}</h1><p>{html.escape(self.description)}</p>"
            f"<p>Regenerate: <code>{html.escape(self.command)}</code></p>"
            f"<img src='{files['png'].name}' style='max-width:100%'>"
            f"<h2>Settings</h2><table>{rows}</table>"
            "<h2>Results</h2><table><tr><th>matrix</th><th>min</th><th>max</th><th>worst point"
            "</th><th>undefined</th><th>singular</th></tr>" + stats + "</table>" + closed +
            f"<p>Raw grid: <a href='{files['npz'].name}'>{files['npz'].name}</a> (keys xs, ys, "
            "gamma, internal_A, gamma_det, gamma_singular, A_singular, base_state).</p>"
            "<p>Undefined: the matrix has a non-finite entry (Γ needs A<sup>-1</sup>). Singular: "
            f"σ<sub>min</sub> ≤ {SINGULAR_RTOL:g} σ<sub>max</sub>.</p></body></html>")


def _axis_label(name: str) -> str:
    return f"{name} [rad]" if name in _ANGLES else name


def _cmap(metric: str) -> Any:
    import matplotlib

    name = "viridis" if metric != "cond" else "viridis_r"
    return matplotlib.colormaps[name].with_extremes(bad="0.6")


def _solid(color: str) -> Any:
    from matplotlib.colors import ListedColormap

    return ListedColormap([color]).with_extremes(bad=(0.0, 0.0, 0.0, 0.0))


def _norm(values: np.ndarray) -> Any:
    """Log scale when the positive finite values span more than a decade, else linear."""
    from matplotlib.colors import LogNorm, Normalize

    v = values[np.isfinite(values) & (values > 0)]
    if v.size == 0:
        return Normalize(0.0, 1.0)
    lo, hi = float(v.min()), float(v.max())
    if hi > 10 * lo:
        return LogNorm(lo, hi)
    return Normalize(lo, hi if hi > lo else lo + 1.0)


def _singular_mask(smin: np.ndarray, smax: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.isfinite(smin) & (smin <= SINGULAR_RTOL * smax)


def compute_map(problem: Any, x_name: str, y_name: str, *,
                x_range: tuple[float, float] | None = None,
                y_range: tuple[float, float] | None = None, res: int = 400,
                metric: str = "sigma_min", fix: Mapping[str, float] | None = None,
                envelope: Any = None, platform: Any = None, command: str = "") -> MapResult:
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
    platform : the :class:`ioext_pin.platforms.model.Platform` behind the problem: attaches the closed
        forms (:func:`ioext_pin.gamma.closed_form.summary`) and checks them on the grid.
    """
    from ioext_pin.gamma.batch import batch_kernel

    names = tuple(problem.state_names)
    for what, name in (("--x", x_name), ("--y", y_name)):
        if name not in names:
            raise ConfigError(f"{what}: unknown state {name!r} (states: {', '.join(names)})")
    if x_name == y_name:
        raise ConfigError(f"--x and --y must differ (both {x_name!r})")
    if metric not in METRICS:
        raise ConfigError(f"unknown metric {metric!r} (one of {', '.join(METRICS)})")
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

    gamma_k = batch_kernel(problem.Gamma_fn)
    a_k = batch_kernel(problem.internal_A_fn)
    if a_k.n_in != len(names):
        raise ConfigError(f"internal_A_fn takes {a_k.n_in} states, expected {len(names)}")
    start = time.perf_counter()
    g_min, g_max = gamma_k.grid_singular_values(x0, ix, xs, iy, ys)
    g_det = gamma_k.grid_det(x0, ix, xs, iy, ys)
    a_min, a_max = a_k.grid_singular_values(x0, ix, xs, iy, ys)
    a_det = a_k.grid_det(x0, ix, xs, iy, ys) if metric == "det" else None
    elapsed = time.perf_counter() - start

    def pick(smin: np.ndarray, smax: np.ndarray, det: np.ndarray | None) -> np.ndarray:
        if metric == "sigma_min":
            return smin
        if metric == "cond":
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(smin == 0, np.inf, smax / smin)
        return np.abs(det)

    box = None
    if envelope is not None:
        lo, hi = envelope.bounds(problem)
        box = ((float(lo[ix]), float(hi[ix])), (float(lo[iy]), float(hi[iy])))
    result = MapResult(
        x_name=x_name, y_name=y_name, xs=xs, ys=ys, metric=metric,
        gamma=pick(g_min, g_max, g_det), internal_A=pick(a_min, a_max, a_det), gamma_det=g_det,
        gamma_singular=_singular_mask(g_min, g_max), A_singular=_singular_mask(a_min, a_max),
        base_state=x0, state_names=names, description=getattr(problem, "description", ""),
        envelope_box=box, elapsed=elapsed, command=command)
    if platform is not None and len(names) == 18:
        result.closed_form = _closed_form_check(platform, result)
    return result


def _closed_form_check(platform: Any, result: MapResult) -> dict[str, Any]:
    """The closed forms plus their agreement with the numeric det Γ on this grid."""
    import sympy as sp

    from ioext_pin.gamma import closed_form as cf

    data = dict(cf.summary(platform))
    X, Y = np.meshgrid(result.xs, result.ys)
    states = np.repeat(result.base_state[None], X.size, axis=0)
    states[:, result.state_names.index(result.x_name)] = X.ravel()
    states[:, result.state_names.index(result.y_name)] = Y.ravel()
    closed = cf.evaluate(data["det_gamma"], states).reshape(X.shape)
    ok = np.isfinite(closed) & np.isfinite(result.gamma_det)
    rel = np.abs(result.gamma_det[ok] - closed[ok]) / np.maximum(np.abs(closed[ok]), 1e-300)
    data["grid_max_rel_error"] = float(rel.max()) if rel.size else None
    data["grid_points_compared"] = int(ok.sum())

    def factors(key: str) -> list[str]:
        expr = sp.sympify(data[key], locals={n: sp.Symbol(n, real=True) for n in cf.STATE_NAMES})
        num, den = sp.fraction(sp.together(expr))
        return [sp.sstr(f) for part in (num, den) for f, _ in sp.factor_list(part)[1]
                if f.free_symbols]

    data["gamma_factors"] = factors("det_gamma") + [
        s for s in factors("det_A") if s not in factors("det_gamma")]
    data["A_factors"] = factors("det_A")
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
