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

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ioext_pin.engine.conditioning import SINGULAR_RTOL
from ioext_pin.figure_style import axis_label, state_label
from ioext_pin.formatting import format_number, format_value
from ioext_pin.gamma import raster
from ioext_pin.gamma.maps import METRICS, MapResult, constant_reading, map_statistics
from ioext_pin.gamma.mounting import MountStudy
from ioext_pin.html_pages import render_page
from ioext_pin.outputs import strict_json_dumps, write_atomic, write_json, write_with
from ioext_pin.units import state_unit

__all__ = ["save_map", "plot_map", "map_panels", "map_html", "save_mount", "plot_mount",
           "mount_html"]

#: the metrics as written on figures
_SYMBOLS = {"sigma_min": "σ_min", "cond": "cond", "det": "|det|"}
#: units of the metrics: Γ's entries mix the outputs' and inputs' units (SI), its condition
#: number is a ratio
_METRIC_UNITS = {"sigma_min": "SI", "cond": "-", "det": "SI"}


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
    write_with(files["npz"], lambda tmp: (np.savez_compressed if compress else np.savez)(
        tmp, xs=result.xs, ys=result.ys, x_name=result.x_name, y_name=result.y_name,
        metric=result.metric, gamma=result.gamma, internal_A=result.internal_A,
        gamma_det=result.gamma_det, gamma_singular=result.gamma_singular,
        A_singular=result.A_singular, base_state=result.base_state,
        state_names=np.array(result.state_names), summary=strict_json_dumps(result.to_dict())))
    plot_map(result, files["png"])
    if result.closed_form is not None:
        files["closed_form"] = out / "closed_form.json"
        write_json(files["closed_form"], result.closed_form)
    write_atomic(files["html"], map_html(result, files))
    return files


def plot_map(result: MapResult, path: str | Path) -> None:
    """Two heatmaps side by side (Γ and the internal A) into a PNG (:mod:`ioext_pin.gamma.raster`:
    each pixel shows the worst grid value it covers; singular red, undefined grey)."""
    panels = map_panels(result)
    legend = [("undefined", "undefined"), ("singular", "singular"), ("box", "envelope")]
    if any(p.zero_sets for p in panels):
        legend.append(("zero", _zero_set_label(result.closed_form or {})))
    raster.render(panels, path, f"{result.description}: {result.y_name} vs {result.x_name}, "
                  f"{result.xs.size}x{result.ys.size} grid", legend)


def _zero_set_label(closed_form: Mapping[str, Any]) -> str:
    """What the dotted closed-form lines mark: the factors of a determinant's numerator vanish
    where the matrix is singular, those of a denominator where it is undefined (det Γ =
    1/(f3² cos φ) has no zeros: its lines mark cos φ = 0, where Γ is undefined)."""
    undefined = str(closed_form.get("undefined_set", ""))
    drawn = [str(f) for key in ("gamma_factors", "A_factors") for f in closed_form.get(key, [])]
    kinds = {"undefined" if f"{f} = 0" in undefined else "singular" for f in drawn}
    if kinds == {"undefined"}:
        return "closed form: undefined (a denominator is 0)"
    if kinds == {"singular"}:
        return "closed form: singular (det = 0)"
    return "closed form: singular (det = 0) or undefined"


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
            xlabel=state_label(result.x_name), ylabel=state_label(result.y_name),
            bar_label=axis_label(f"{METRICS[result.metric]} of {label}",
                                 _METRIC_UNITS[result.metric]),
            scale=raster.Scale.for_values(grid, bool(note)),
            worst="max" if result.metric == "cond" else "min", reverse=result.metric == "cond",
            box=result.envelope_box, zero_sets=zero_sets, note=note))
    return panels


def _text(value: Any) -> str:
    """A value of a page as plain text (:func:`ioext_pin.formatting.format_value`; a pair or
    list as ``a .. b`` / ``a, b``, a dict as ``name = value`` pairs); ``n/a`` when absent."""
    if value is None:
        return "n/a"
    if isinstance(value, Mapping):
        return _pairs(value) if all(isinstance(v, (int, float)) for v in value.values()) \
            else ", ".join(f"{k} = {_text(v)}" for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return (" .. " if len(value) == 2 else ", ").join(_text(v) for v in value)
    return format_value(value)


def map_html(result: MapResult, files: Mapping[str, Path]) -> str:
    """The map's HTML page (settings, statistics, closed form, links to the data), rendered
    from ``templates/map.html.j2`` (autoescaped: a closed form read from the cache is text)."""
    d = result.to_dict()
    statistics = map_statistics(result)
    settings = [("swept", f"{result.x_name} x {result.y_name}"),
                ("range x", f"{_text(d['range_x'])} {state_unit(result.x_name)[0]}"),
                ("range y", f"{_text(d['range_y'])} {state_unit(result.y_name)[0]}"),
                ("resolution", _text(d["resolution"])),
                ("metric", result.metric), ("fixed states (SI)", _text(d["fixed"])),
                ("evaluation time", f"{result.elapsed:.3f} s")]
    closed = None
    if result.closed_form:
        c = result.closed_form
        zero_scale = c.get("grid_max_abs_det_where_zero")
        closed = {"det_gamma": _text(c.get("det_gamma")), "det_A": _text(c.get("det_A")),
                  "singular_set": _text(c.get("singular_set")),
                  "undefined_set": _text(c.get("undefined_set")),
                  "max_rel_error": _text(c.get("grid_max_rel_error")),
                  "zero_points": c.get("grid_points_where_zero") or 0,
                  "max_abs_det_where_zero": (f"{zero_scale:.3g}" if isinstance(zero_scale, float)
                                             else _text(zero_scale)),
                  "det_scale": _text(c.get("grid_det_scale")),
                  "points_compared": _text(c.get("grid_points_compared", 0))}
    return render_page("map.html.j2", {
        "title": f"Singularity map {result.stem}", "x_name": result.x_name,
        "y_name": result.y_name, "description": result.description, "command": result.command,
        "constant_readings": [("Γ" if k == "Gamma" else "internal A", v["constant_reading"])
                              for k, v in statistics.items() if v["constant_reading"]],
        "everywhere_singular": result.everywhere_singular,
        "singular_reason": result.singular_reason or "",
        "png": files["png"].name, "npz": files["npz"].name,
        "settings": settings,
        "statistics": [[k, _text(v.get("min")), _text(v.get("max")), _text(v.get("worst")),
                        f"{v['undefined_fraction']:.4f}", f"{v['singular_fraction']:.4f}"]
                       for k, v in statistics.items()],
        "closed": closed, "singular_rtol": f"{SINGULAR_RTOL:g}"})


# -- mounting study ----------------------------------------------------------------------------
def save_mount(study: MountStudy, out_dir: str | Path) -> dict[str, Path]:
    """Write ``mount.png``, ``mount.npz``, ``mount.json`` and ``mount.html``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {k: out / f"mount.{k}" for k in ("png", "npz", "json", "html")}
    write_with(files["npz"], lambda tmp: np.savez_compressed(
        tmp, xs=study.xs, ys=study.ys, x=study.x.name, y=study.y.name,
        hover_sigma_min=study.hover_sigma_min, hover_cond=study.hover_cond,
        worst_sigma_min=study.worst_sigma_min, worst_cond=study.worst_cond,
        axis_det=study.axis_det, fails=study.fails, undefined=study.undefined,
        summary=strict_json_dumps(study.to_dict())))
    write_json(files["json"], study.to_dict())
    plot_mount(study, files["png"])
    write_atomic(files["html"], mount_html(study, files))
    return files


def plot_mount(study: MountStudy, path: str | Path) -> None:
    """Three panels: σ_min at hover, worst σ_min over the envelope, the closed form's factor."""
    markers = [raster.Marker(study.nominal["params"][study.x.name],
                             study.nominal["params"][study.y.name], "o", "platform file")]
    if study.best is not None:
        markers.append(raster.Marker(study.best["params"][study.x.name],
                                     study.best["params"][study.y.name], "*", "best (optimiser)"))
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
            xlabel=axis_label(study.x.name, study.x.unit),
            ylabel=axis_label(study.y.name, study.y.unit),
            bar_label=axis_label(title.split(",")[0], "-" if "e3" in symbol else "SI"),
            scale=raster.Scale.for_values(v, bool(note)),
            markers=markers, note=note))
    legend = [("singular", "Condition 2 fails"), *((m.shape, m.label) for m in markers)]
    raster.render(panels, path, "Auxiliary-rotor mounting study", legend)


def _number(value: float | None) -> str:
    return "n/a" if value is None else format_number(float(value))


def _pairs(values: Mapping[str, Any], unit: str = "") -> str:
    """``name = value unit`` pairs of a dict of numbers (no Python or JSON reprs on a page)."""
    return ", ".join(f"{k} = {format_number(float(v))}{unit}" for k, v in values.items())


def mount_html(study: MountStudy, files: Mapping[str, Path]) -> str:
    """The mounting study's HTML page, rendered from ``templates/mount.html.j2``."""
    def row(label: str, entry: Mapping[str, Any]) -> list[str]:
        return [label, _pairs(entry.get("params", {}), "°"), _number(entry["hover_sigma_min"]),
                _number(entry["worst_sigma_min"]), _number(entry["worst_cond"]),
                _number(entry["axis_det"]), "fails" if entry["fails"] else "holds"]

    rows = [row("platform file", study.nominal)]
    if study.best is not None:
        rows.append(row("best (optimiser)", study.best))
    rows += [row(k, v) for k, v in study.named.items()]
    worst_cases = []
    for label, entry in (("platform file", study.nominal), ("best", study.best)):
        wc = (entry or {}).get("worst_case")
        if wc:
            worst_cases.append({"label": label, "summary": str(wc["summary"]),
                                "state": _pairs(wc["state"])})
    return render_page("mount.html.j2", {
        "title": "Mounting study", "command": study.command, "png": files["png"].name,
        "npz": files["npz"].name, "json": files["json"].name, "flat": study.flat,
        "x": {"name": study.x.name, "unit": study.x.unit, "size": study.xs.size},
        "y": {"name": study.y.name, "unit": study.y.unit, "size": study.ys.size},
        "samples": study.samples, "seed": study.seed,
        "failing_set": study.failing_set,
        "distance": "" if study.nominal_distance_deg is None
        else format_number(study.nominal_distance_deg),
        "best": ", ".join(f"{k} = {format_number(float(v))} {unit}" for (k, v), unit in zip(
            (study.best or study.nominal)["params"].items(), (study.x.unit, study.y.unit))),
        "best_note": study.best_note, "seconds": f"{study.elapsed:.2f}",
        "rows": rows, "worst_cases": worst_cases})
