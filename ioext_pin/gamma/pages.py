"""Pictures and pages of the Γ analyses: singularity maps and the mounting study.

:func:`save_map` writes ``<stem>.png`` (Γ and the internal A side by side, drawn by
:mod:`ioext_pin.gamma.raster`: log colour scale when the values span more than a decade, constant
colour when they are flat to rounding, undefined points grey, singular points red, the envelope
box dashed, the closed-form zero sets dotted),
``<stem>.npz`` (the raw grid), ``<stem>.html`` and ``closed_form.json``. :func:`save_mount`
writes ``mount.png/.npz/.json/.html``. The data come from :mod:`ioext_pin.gamma.maps` and
:mod:`ioext_pin.gamma.mounting`; nothing here computes a result.
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.outputs import strict_json_dumps, write_json
from ioext_pin.engine.conditioning import SINGULAR_RTOL
from ioext_pin.gamma.maps import ANGLES, METRICS, MapResult, constant_reading, map_statistics
from ioext_pin.gamma import raster
from ioext_pin.gamma.mounting import MountStudy

__all__ = ["save_map", "plot_map", "map_panels", "map_html", "save_mount", "plot_mount", "mount_html"]

_STYLE = ("<style>body{font-family:sans-serif;max-width:1200px;margin:1em auto}"
          "td,th{border:1px solid #ccc;padding:2px 6px}table{border-collapse:collapse}</style>")


def _page(title: str, body: str) -> str:
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title>{_STYLE}</head><body>{body}</body></html>")


#: the metrics as written on figures
_SYMBOLS = {"sigma_min": "σ_min", "cond": "cond", "det": "|det|"}


def _axis_label(name: str) -> str:
    return f"{name} [rad]" if name in ANGLES else name


# -- singularity maps --------------------------------------------------------------------------
def save_map(result: MapResult, out_dir: str | Path, *, compress: bool = False
             ) -> dict[str, Path]:
    """Write ``<stem>.png``, ``<stem>.npz`` (zip-compressed when ``compress``: ~3x smaller,
    ~0.5 s slower at 1000x1000), ``<stem>.html`` (and ``closed_form.json`` when a closed form is
    attached) into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = result.stem
    files = {"png": out / f"{stem}.png", "npz": out / f"{stem}.npz", "html": out / f"{stem}.html"}
    (np.savez_compressed if compress else np.savez)(
        files["npz"], xs=result.xs, ys=result.ys, x_name=result.x_name, y_name=result.y_name,
        metric=result.metric, gamma=result.gamma, internal_A=result.internal_A,
        gamma_det=result.gamma_det, gamma_singular=result.gamma_singular,
        A_singular=result.A_singular, base_state=result.base_state,
        state_names=np.array(result.state_names), summary=strict_json_dumps(result.to_dict()))
    plot_map(result, files["png"])
    if result.closed_form is not None:
        files["closed_form"] = out / "closed_form.json"
        write_json(files["closed_form"], result.closed_form)
    files["html"].write_text(map_html(result, files))
    return files


def plot_map(result: MapResult, path: str | Path) -> None:
    """Two heatmaps side by side (Γ and the internal A) into a PNG (:mod:`ioext_pin.gamma.raster`:
    each pixel shows the worst grid value it covers; singular red, undefined grey)."""
    panels = map_panels(result)
    legend = [("undefined", "undefined"), ("singular", "singular"), ("box", "envelope")]
    if any(p.zero_sets for p in panels):
        legend.append(("zero", "closed-form zero set"))
    raster.render(panels, path, f"{result.description}: {result.y_name} vs {result.x_name}, "
                  f"{result.xs.size}x{result.ys.size} grid", legend)


def map_panels(result: MapResult) -> list[raster.Panel]:
    """The panels of :func:`plot_map`: a metric constant to rounding gets the flat colour scale,
    ``constant`` in its title and :func:`~ioext_pin.gamma.maps.constant_reading` written on it."""
    from ioext_pin.gamma import closed_form_summary as cf

    values = {n: v for n, v in zip(result.state_names, result.base_state)}
    values[result.x_name], values[result.y_name] = raster.pixel_axes(result.xs, result.ys)
    panels = []
    for label, grid, singular, key in (
            ("Γ", result.gamma, result.gamma_singular, "gamma_factors"),
            ("internal A", result.internal_A, result.A_singular, "A_factors")):
        zero_sets = []
        closed_form = result.closed_form or {}
        for factor in closed_form.get(key, []):
            f = cf.evaluate(closed_form, factor, values)
            if np.nanmin(f) < 0 < np.nanmax(f) or np.any(f == 0):
                zero_sets.append(f)
        title = f"{METRICS[result.metric]} of {label}"
        if label == "Γ" and result.everywhere_singular:
            title += ": singular everywhere"
        note = constant_reading(_SYMBOLS[result.metric], grid) or ""
        if note:
            title += ": constant"
        panels.append(raster.Panel(
            xs=result.xs, ys=result.ys, values=grid, singular=singular, title=title,
            xlabel=_axis_label(result.x_name), ylabel=_axis_label(result.y_name),
            bar_label=f"{METRICS[result.metric]} of {label}",
            scale=raster.Scale.for_values(grid, bool(note)),
            worst="max" if result.metric == "cond" else "min", reverse=result.metric == "cond",
            box=result.envelope_box, zero_sets=zero_sets, note=note))
    return panels


def map_html(result: MapResult, files: Mapping[str, Path]) -> str:
    """The map's HTML page (settings, statistics, closed form, links to the data)."""
    d = result.to_dict()
    rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>"
                   for k, v in (("swept", f"{result.x_name} x {result.y_name}"),
                                ("range x", d["range_x"]), ("range y", d["range_y"]),
                                ("resolution", d["resolution"]), ("metric", result.metric),
                                ("fixed states", d["fixed"]),
                                ("evaluation time", f"{result.elapsed:.3f} s")))
    stats = "".join(
        f"<tr><td>{k}</td><td>{v.get('min', 'n/a')}</td><td>{v.get('max', 'n/a')}</td>"
        f"<td>{html.escape(str(v.get('worst', 'n/a')))}</td>"
        f"<td>{v['undefined_fraction']:.4f}</td><td>{v['singular_fraction']:.4f}</td></tr>"
        for k, v in map_statistics(result).items())
    verdict = "".join(f"<p><b>{'Γ' if k == 'Gamma' else 'internal A'}</b>: "
                      f"{html.escape(v['constant_reading'])}</p>"
                      for k, v in map_statistics(result).items() if v["constant_reading"])
    if result.everywhere_singular:
        verdict += (f"<p><b>Γ is singular everywhere on this map</b>: "
                   f"{html.escape(result.singular_reason or '')}</p>")
    closed = ""
    if result.closed_form:
        c = result.closed_form
        zero = ""
        if c.get("grid_points_where_zero"):
            zero = (f"; where the closed form is exactly 0 ({c['grid_points_where_zero']} points)"
                    f" the numeric |det Γ| is at most {c['grid_max_abs_det_where_zero']:.3g}"
                    f" (rounding; largest |det Γ| elsewhere: {c.get('grid_det_scale')})")
        closed = (
            "<h2>Closed form (sympy, independent derivation)</h2><ul>"
            f"<li>det Γ = <code>{html.escape(c['det_gamma'])}</code></li>"
            f"<li>det A = <code>{html.escape(c['det_A'])}</code></li>"
            f"<li>Γ singular where: <code>{html.escape(c['singular_set'])}</code></li>"
            f"<li>Γ undefined where: <code>{html.escape(c['undefined_set'])}</code></li>"
            f"<li>check on this grid: max relative difference between the closed-form det Γ"
            f" and the compiled numeric det Γ = <b>{c.get('grid_max_rel_error', 'n/a')}</b>"
            f" where the closed form is nonzero{zero}; {c.get('grid_points_compared', 0)}"
            " defined points</li></ul>")
    body = (
        f"<h1>Singularity map: {html.escape(result.y_name)} vs {html.escape(result.x_name)}</h1>"
        f"<p>{html.escape(result.description)}</p>{verdict}"
        f"<p>Regenerate: <code>{html.escape(result.command)}</code></p>"
        f"<img src='{files['png'].name}' style='max-width:100%'>"
        f"<h2>Settings</h2><table>{rows}</table>"
        "<h2>Results</h2><table><tr><th>matrix</th><th>min</th><th>max</th><th>worst point"
        "</th><th>undefined</th><th>singular</th></tr>" + stats + "</table>" + closed +
        f"<p>Raw grid: <a href='{files['npz'].name}'>{files['npz'].name}</a> (keys xs, ys, "
        "gamma, internal_A, gamma_det, gamma_singular, A_singular, base_state).</p>"
        "<p>Undefined: the matrix has a non-finite entry (Γ needs A<sup>-1</sup>). Singular: "
        f"σ<sub>min</sub> ≤ {SINGULAR_RTOL:g} σ<sub>max</sub>.</p>")
    return _page(f"Singularity map {result.stem}", body)


# -- mounting study ----------------------------------------------------------------------------
def save_mount(study: MountStudy, out_dir: str | Path) -> dict[str, Path]:
    """Write ``mount.png``, ``mount.npz``, ``mount.json`` and ``mount.html``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {k: out / f"mount.{k}" for k in ("png", "npz", "json", "html")}
    np.savez_compressed(files["npz"], xs=study.xs, ys=study.ys, x=study.x.name, y=study.y.name,
                        hover_sigma_min=study.hover_sigma_min, hover_cond=study.hover_cond,
                        worst_sigma_min=study.worst_sigma_min, worst_cond=study.worst_cond,
                        axis_det=study.axis_det, fails=study.fails, undefined=study.undefined,
                        summary=strict_json_dumps(study.to_dict()))
    write_json(files["json"], study.to_dict())
    plot_mount(study, files["png"])
    files["html"].write_text(mount_html(study, files))
    return files


def plot_mount(study: MountStudy, path: str | Path) -> None:
    """Three panels: σ_min at hover, worst σ_min over the envelope, the closed form's factor."""
    markers = [raster.Marker(study.nominal["params"][study.x.name],
                             study.nominal["params"][study.y.name], "o", "platform file")]
    if study.best is not None:
        markers.append(raster.Marker(study.best["params"][study.x.name],
                                     study.best["params"][study.y.name], "*", "best"))
    panels = []
    for values, title, symbol in (
            (study.hover_sigma_min, "σ_min(Γ) at hover", "σ_min"),
            (study.worst_sigma_min, f"worst σ_min(Γ), {study.samples} states", "worst σ_min"),
            (np.abs(study.axis_det), "|e3·(a1 × a2)| (factor of det Γ)", "|e3·(a1 × a2)|")):
        v = np.where(study.fails, np.nan, values)
        note = constant_reading(symbol, v) or ""
        panels.append(raster.Panel(
            xs=study.xs, ys=study.ys, values=v, singular=study.fails,
            title=title + (": constant, no effect" if note else ""),
            xlabel=f"{study.x.name} [{study.x.unit}]", ylabel=f"{study.y.name} [{study.y.unit}]",
            bar_label=title.split(",")[0], scale=raster.Scale.for_values(v, bool(note)),
            markers=markers, note=note))
    legend = [("singular", "Condition 2 fails"), *((m.shape, m.label) for m in markers)]
    raster.render(panels, path, "Auxiliary-rotor mounting study", legend)


def _number(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4g}"


def mount_html(study: MountStudy, files: Mapping[str, Path]) -> str:
    """The mounting study's HTML page."""
    def row(label: str, entry: Mapping[str, Any]) -> str:
        return (f"<tr><td>{html.escape(label)}</td>"
                f"<td>{html.escape(json.dumps(entry.get('params', {})))}</td>"
                f"<td>{_number(entry['hover_sigma_min'])}</td>"
                f"<td>{_number(entry['worst_sigma_min'])}</td>"
                f"<td>{_number(entry['worst_cond'])}</td><td>{_number(entry['axis_det'])}</td>"
                f"<td>{'fails' if entry['fails'] else 'holds'}</td></tr>")

    rows = row("platform file", study.nominal)
    if study.best is not None:
        rows += row("best on grid", study.best)
    rows += "".join(row(k, v) for k, v in study.named.items())
    wc_html = ""
    for label, entry in (("platform file", study.nominal), ("best", study.best)):
        wc = (entry or {}).get("worst_case")
        if wc:
            state = json.dumps({k: round(v, 4) for k, v in wc["state"].items()})
            wc_html += (f"<h2>Mounting '{label}': optimised worst case over the envelope</h2>"
                        f"<p>{html.escape(wc['summary'])}</p><p>worst state: <code>"
                        f"{html.escape(state)}</code></p>")
    effect = ("<p><b>No effect</b>: the worst σ<sub>min</sub> is the same at every mounting of "
              "the grid to rounding, so no mounting is better than another.</p>"
              if study.flat else "")
    body = (
        "<h1>Where to mount the auxiliary rotors</h1>"
        f"<p>Regenerate: <code>{html.escape(study.command)}</code></p>"
        f"<img src='{files['png'].name}' style='max-width:100%'>{effect}"
        f"<p>Swept {html.escape(study.x.name)} [{study.x.unit}] x {html.escape(study.y.name)} "
        f"[{study.y.unit}] on a {study.xs.size}x{study.ys.size} grid; worst case over hover and "
        f"{study.samples} envelope states (seed {study.seed}); Condition 2 fails on "
        f"{100 * study.fails.mean():.2f}% of the grid (red). {study.elapsed:.2f} s.</p>"
        "<p><b>Closed form</b> (two rotors): det Γ = e<sub>3</sub>·(a<sub>1</sub> × "
        "a<sub>2</sub>) / (f<sub>3</sub><sup>2</sup> cos φ), with a<sub>i</sub> the auxiliary "
        "thrust directions: Condition 2 fails exactly when the two thrust axes and body z are "
        "coplanar (e.g. both rotors along the same axis, or one along z); position offsets and "
        "torques do not enter Γ.</p>"
        "<table><tr><th>mounting</th><th>parameters</th><th>σ_min hover</th><th>worst σ_min"
        "</th><th>worst cond</th><th>e3·(a1×a2)</th><th>Condition 2</th></tr>"
        f"{rows}</table>{wc_html}"
        f"<p>Data: <a href='{files['npz'].name}'>{files['npz'].name}</a>, "
        f"<a href='{files['json'].name}'>{files['json'].name}</a></p>")
    return _page("Mounting study", body)
