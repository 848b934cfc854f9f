"""Heatmap figures drawn as pixels with Pillow: panels of 2-D grids with axes, ticks and a colour
bar.

matplotlib's import (~0.6 s) and its per-pixel image pipeline dominated a 1000x1000 map; here a
grid is reduced to the panel's pixels first and coloured with numpy, and only the frame, ticks
and text are drawn (Pillow, DejaVu Sans from matplotlib's data folder, no matplotlib import).
Reduction keeps what matters on a map: each pixel shows the *worst* value of the grid points it
covers (``worst="min"`` or ``"max"``), is red where any of them is singular and grey where any
is undefined (NaN), so thin singular or undefined sets never vanish between pixels.

:func:`render` takes :class:`Panel` objects and writes one PNG. Colour scales (:class:`Scale`):
``"log"``, ``"linear"`` or ``"flat"`` (a constant colour: values flat to rounding). The viridis
table comes from matplotlib once and is then kept in the compiled-code cache.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ioext_pin.outputs import write_with

if TYPE_CHECKING:
    from PIL import Image

__all__ = ["Scale", "Marker", "Panel", "render", "reduce_grid", "pixel_axes", "nice_ticks",
           "box_edges"]

PIXELS = 400                       # side of a panel's heatmap (px)
_GREY, _RED, _WHITE, _BLACK = (153, 153, 153), (255, 0, 0), (255, 255, 255), (0, 0, 0)
_LEFT, _RIGHT, _TOP, _BOTTOM, _BAR = 62, 118, 34, 46, 16


@dataclass(frozen=True)
class Scale:
    """Colour scale: ``kind`` ``"log"``, ``"linear"`` or ``"flat"`` over [lo, hi]."""

    kind: str
    lo: float
    hi: float

    @staticmethod
    def for_values(values: np.ndarray, flat: bool) -> Scale:
        """Log when the positive finite values span more than a decade, constant when
        ``flat``, else linear."""
        v = values[np.isfinite(values)]
        if v.size == 0:
            return Scale("linear", 0.0, 1.0)
        if flat:
            return Scale("flat", float(np.median(v)), float(np.median(v)))
        lo, hi = float(v.min()), float(v.max())
        if lo > 0 and hi > 10 * lo:
            return Scale("log", lo, hi)
        return Scale("linear", lo, hi if hi > lo else lo + 1.0)

    def fraction(self, values: np.ndarray) -> np.ndarray:
        """Position of values in the scale, 0..1 (NaN stays NaN)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.kind == "flat":
                return np.where(np.isfinite(values), 0.5, np.nan)
            if self.kind == "log":
                f = (np.log(values) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
            else:
                f = (values - self.lo) / (self.hi - self.lo)
        return np.clip(f, 0.0, 1.0)

    def ticks(self) -> list[tuple[float, str]]:
        """(fraction, label) of the colour-bar ticks."""
        if self.kind == "flat":
            return [(0.5, f"{self.lo:.4g}")]
        if self.kind == "log":
            a, b = math.floor(math.log10(self.lo)), math.ceil(math.log10(self.hi))
            mult = (1,) if math.log10(self.hi / self.lo) >= 3 else (1, 2, 5)
            vals = [m * 10.0**e for e in range(a, b + 1) for m in mult
                    if self.lo <= m * 10.0**e <= self.hi]
        else:
            vals = nice_ticks(self.lo, self.hi)
        digits = 3                              # enough digits to tell the ticks of a narrow range
        while digits < 15 and len({f"{v:.{digits}g}" for v in vals}) < len(vals):
            digits += 1
        ticks: list[tuple[float, str]] = []
        for v in vals:                          # no repeated labels (a range at rounding level)
            if not ticks or ticks[-1][1] != f"{v:.{digits}g}":
                ticks.append((float(self.fraction(np.array(v))), f"{v:.{digits}g}"))
        return ticks


@dataclass(frozen=True)
class Marker:
    """A point drawn on a panel: ``shape`` ``"o"`` (circle) or ``"*"`` (star), legend label."""

    x: float
    y: float
    shape: str
    label: str


@dataclass
class Panel:
    """One heatmap: ``values[j, i]`` at (xs[i], ys[j]).

    Attributes
    ----------
    values : the metric (NaN = undefined); singular : boolean mask drawn red.
    worst : ``"min"`` or ``"max"``: which value a pixel shows of the points it covers.
    scale : colour scale; reverse : reversed colour map (small = yellow).
    box : ((x0, x1), (y0, y1)) drawn dashed white, or None.
    zero_sets : arrays on the pixels (:func:`pixel_axes`) whose zero sets are drawn dotted.
    note : a sentence written across the panel's top on white (e.g. "constant: ..."), or "".
    """

    xs: np.ndarray
    ys: np.ndarray
    values: np.ndarray
    singular: np.ndarray
    title: str
    xlabel: str
    ylabel: str
    bar_label: str
    scale: Scale
    worst: str = "min"
    reverse: bool = False
    box: tuple[tuple[float, float], tuple[float, float]] | None = None
    zero_sets: Sequence[np.ndarray] = field(default_factory=list)
    markers: Sequence[Marker] = field(default_factory=list)
    note: str = ""


def nice_ticks(lo: float, hi: float, count: int = 6) -> list[float]:
    """Round tick values (1, 2, 2.5 or 5 times a power of ten) inside [lo, hi]."""
    if not hi > lo:
        return [lo]
    raw = (hi - lo) / max(count - 1, 1)
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1, 2, 2.5, 5, 10) if m * power >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    return [round(first + k * step, 12) for k in range(int((hi - first) / step + 1e-9) + 1)]


def _pixel_index(n: int, pixels: int) -> tuple[np.ndarray, bool]:
    """Grid indices of the pixels along one axis, the grid's n points spanning the pixels'
    range: (first index of each pixel, True) when every pixel covers at least one point, else
    (the nearest point to each pixel's centre, False)."""
    if n - 1 >= pixels:
        return -((-np.arange(pixels) * (n - 1)) // pixels), True
    return np.rint((np.arange(pixels) + 0.5) * (n - 1) / pixels).astype(np.intp), False


def reduce_grid(values: np.ndarray, rows: int, cols: int, worst: str) -> np.ndarray:
    """(rows, cols) pixels from the grid ``values`` (ny, nx): each pixel the worst (``"min"``,
    ``"max"``, or ``"any"`` for booleans) of the points it covers, the nearest point where it
    covers none; NaN where any is NaN."""
    op: np.ufunc
    if worst == "any":
        op, values = np.logical_or, values.astype(bool)
    else:
        op = np.fmin if worst == "min" else np.fmax
    out = values
    for axis, pixels in ((0, rows), (1, cols)):
        index, blocks = _pixel_index(out.shape[axis], pixels)
        out = op.reduceat(out, index, axis=axis) if blocks else np.take(out, index, axis=axis)
    if worst == "any":
        return out
    finite = np.isfinite(values)
    if finite.all():
        return out
    return np.where(reduce_grid(~finite, rows, cols, "any"), np.nan, out)


def pixel_axes(xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates of the pixel centres of a panel over [xs[0], xs[-1]] x [ys[0], ys[-1]]
    (x as (1, PIXELS), y as (PIXELS, 1), bottom row first): where to evaluate an analytic
    zero set so that it is drawn exactly at any grid resolution."""
    centres = (np.arange(PIXELS) + 0.5) / PIXELS
    return ((xs[0] + centres * (xs[-1] - xs[0]))[None, :],
            (ys[0] + centres * (ys[-1] - ys[0]))[:, None])


def _viridis() -> np.ndarray:
    """(256, 3) uint8 viridis table (from matplotlib once, then from the cache: a private file
    of this user, :func:`ioext_pin.codegen.read_cache_file`; no pickles)."""
    import io

    from ioext_pin.codegen import read_cache_file, write_cache_file

    cached = read_cache_file("viridis_256.npy")
    if cached is not None:
        try:
            table = np.load(io.BytesIO(cached), allow_pickle=False)
            if table.shape == (256, 3) and table.dtype == np.uint8:
                return table
        except (OSError, ValueError):
            pass
    import matplotlib

    table = (matplotlib.colormaps["viridis"](np.linspace(0, 1, 256))[:, :3] * 255).round()
    table = table.astype(np.uint8)
    buffer = io.BytesIO()
    np.save(buffer, table)
    write_cache_file("viridis_256.npy", buffer.getvalue())
    return table


def _font(size: int):
    from PIL import ImageFont

    spec = importlib.util.find_spec("matplotlib")
    if spec and spec.submodule_search_locations:
        ttf = Path(spec.submodule_search_locations[0]) / "mpl-data/fonts/ttf/DejaVuSans.ttf"
        if ttf.exists():
            return ImageFont.truetype(str(ttf), size)
    return ImageFont.load_default(size)


def _text(draw, xy: tuple[float, float], text: str, font, anchor: str = "la") -> None:
    draw.text(xy, text, fill=_BLACK, font=font, anchor=anchor)


def _vertical_text(image, xy: tuple[int, int], text: str, font) -> None:
    """``text`` rotated by 90 degrees, centred at ``xy``."""
    from PIL import Image, ImageDraw

    left, top, right, bottom = font.getbbox(text)
    tile = Image.new("RGBA", (right - left + 4, bottom - top + 4), (255, 255, 255, 0))
    ImageDraw.Draw(tile).text((2 - left, 2 - top), text, fill=_BLACK, font=font)
    tile = tile.rotate(90, expand=True)
    image.paste(tile, (xy[0] - tile.width // 2, xy[1] - tile.height // 2), tile)


def _colours(panel: Panel, table: np.ndarray) -> np.ndarray:
    """(PIXELS, PIXELS, 3) uint8 heatmap, row 0 at the top (largest y)."""
    values = reduce_grid(panel.values, PIXELS, PIXELS, panel.worst)
    singular = reduce_grid(panel.singular, PIXELS, PIXELS, "any")
    f = panel.scale.fraction(values)
    f = 1.0 - f if panel.reverse else f
    index = np.nan_to_num(f * 255, nan=0.0).round().astype(np.intp)
    rgb = table[index]
    rgb[~np.isfinite(values)] = _GREY
    for zeros in panel.zero_sets:
        z = np.broadcast_to(zeros, (PIXELS, PIXELS))
        s = np.sign(np.nan_to_num(z, nan=0.0))
        edge = (s == 0) & np.isfinite(z)
        edge[:, 1:] |= s[:, 1:] * s[:, :-1] < 0
        edge[1:, :] |= s[1:, :] * s[:-1, :] < 0
        dots = (np.add.outer(np.arange(PIXELS), np.arange(PIXELS)) // 2) % 2 == 0
        rgb[edge & dots] = _BLACK
    rgb[singular] = _RED
    return rgb[::-1]


def _star(x: float, y: float, r: float) -> list[tuple[float, float]]:
    return [(x + (r if k % 2 == 0 else 0.45 * r) * math.sin(k * math.pi / 5),
             y - (r if k % 2 == 0 else 0.45 * r) * math.cos(k * math.pi / 5)) for k in range(10)]


def _marker(draw, shape: str, x: float, y: float) -> None:
    if shape == "*":
        draw.polygon(_star(x, y, 9), fill=_WHITE, outline=_BLACK)
    else:
        draw.ellipse((x - 7, y - 7, x + 7, y + 7), fill=_WHITE, outline=_BLACK, width=1)


def box_edges(box: tuple[tuple[float, float], tuple[float, float]],
              xs: tuple[float, float], ys: tuple[float, float]
              ) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The edges of the envelope ``box`` ((x0, x1), (y0, y1)) that lie on the panel spanning
    ``xs`` by ``ys``, clipped to it (data coordinates): an edge off the panel is not drawn, so
    a panel much smaller than the box draws at most its few visible pieces."""
    (bx0, bx1), (by0, by1) = box
    xlo, xhi = sorted(xs)
    ylo, yhi = sorted(ys)
    edges = []
    for y in (by0, by1):                                       # horizontal edges
        lo, hi = max(min(bx0, bx1), xlo), min(max(bx0, bx1), xhi)
        if ylo <= y <= yhi and lo < hi:
            edges.append(((lo, y), (hi, y)))
    for x in (bx0, bx1):                                       # vertical edges
        lo, hi = max(min(by0, by1), ylo), min(max(by0, by1), yhi)
        if xlo <= x <= xhi and lo < hi:
            edges.append(((x, lo), (x, hi)))
    return edges


def _panel(image, draw, panel: Panel, left: int, top: int, table: np.ndarray, fonts) -> None:
    from PIL import Image

    small, normal = fonts
    image.paste(Image.fromarray(_colours(panel, table)), (left, top))
    x0, x1, y0, y1 = (float(panel.xs[0]), float(panel.xs[-1]),
                      float(panel.ys[0]), float(panel.ys[-1]))

    def px(x: float) -> float:
        return left + (x - x0) / (x1 - x0) * PIXELS

    def py(y: float) -> float:
        return top + PIXELS - (y - y0) / (y1 - y0) * PIXELS

    edges = box_edges(panel.box, (x0, x1), (y0, y1)) if panel.box is not None else []
    for (ex0, ey0), (ex1, ey1) in edges:                   # dashed, 6 px a dash
        (ax, ay), (bx, by) = (px(ex0), py(ey0)), (px(ex1), py(ey1))
        n = max(int(math.hypot(bx - ax, by - ay) / 6), 1)
        for k in range(0, n, 2):
            draw.line([(ax + (bx - ax) * k / n, ay + (by - ay) * k / n),
                       (ax + (bx - ax) * (k + 1) / n, ay + (by - ay) * (k + 1) / n)],
                      fill=_WHITE, width=2)
    for m in panel.markers:
        _marker(draw, m.shape, px(m.x), py(m.y))
    draw.rectangle((left - 1, top - 1, left + PIXELS, top + PIXELS), outline=_BLACK)
    for t in nice_ticks(x0, x1):
        draw.line([(px(t), top + PIXELS), (px(t), top + PIXELS + 4)], fill=_BLACK)
        _text(draw, (px(t), top + PIXELS + 6), f"{t:g}", small, "mt")
    for t in nice_ticks(y0, y1):
        draw.line([(left - 5, py(t)), (left - 1, py(t))], fill=_BLACK)
        _text(draw, (left - 7, py(t)), f"{t:g}", small, "rm")
    _text(draw, (left + PIXELS / 2, top + PIXELS + 24), panel.xlabel, normal, "mt")
    _vertical_text(image, (left - 48, top + PIXELS // 2), panel.ylabel, normal)
    _text(draw, (left + PIXELS / 2, top - 8), panel.title, normal, "md")
    if panel.note:                                         # near the top, clear of markers
        at = (left + PIXELS / 2, top + 24)
        x0n, y0n, x1n, y1n = draw.textbbox(at, panel.note, font=small, anchor="mm")
        draw.rectangle((x0n - 6, y0n - 4, x1n + 6, y1n + 4), fill=_WHITE, outline=_BLACK)
        _text(draw, at, panel.note, small, "mm")
    bar = left + PIXELS + 12                               # colour bar
    ramp = np.linspace(1.0, 0.0, PIXELS)
    ramp = 1.0 - ramp if panel.reverse else ramp
    colours = table[(ramp * 255).round().astype(np.intp)]
    if panel.scale.kind == "flat":
        colours[:] = table[128]
    image.paste(Image.fromarray(np.repeat(colours[:, None], _BAR, axis=1)), (bar, top))
    draw.rectangle((bar - 1, top - 1, bar + _BAR, top + PIXELS), outline=_BLACK)
    for frac, label in panel.scale.ticks():
        y = top + PIXELS - frac * PIXELS
        draw.line([(bar + _BAR, y), (bar + _BAR + 4, y)], fill=_BLACK)
        _text(draw, (bar + _BAR + 6, y), label, small, "lm")
    _vertical_text(image, (bar + _BAR + 62, top + PIXELS // 2), panel.bar_label, normal)


def render(panels: Sequence[Panel], path: str | Path, title: str,
           legend: Sequence[tuple[str, str]] = ()) -> None:
    """Write the panels side by side into the PNG ``path``, with ``title`` above and a legend
    below: (kind, label) with kind ``"undefined"``, ``"singular"``, ``"box"`` (dashed),
    ``"zero"`` (dotted) or a marker shape."""
    from PIL import Image, ImageDraw

    table = _viridis()
    fonts = (_font(11), _font(13))
    width = len(panels) * (_LEFT + PIXELS + _RIGHT) + 10
    height = _TOP + 22 + PIXELS + _BOTTOM + 30
    image = Image.new("RGB", (width, height), _WHITE)
    draw = ImageDraw.Draw(image)
    _text(draw, (width / 2, 8), title, fonts[1], "mt")
    for k, panel in enumerate(panels):
        _panel(image, draw, panel, 10 + _LEFT + k * (_LEFT + PIXELS + _RIGHT), _TOP + 22, table,
               fonts)
    widths = [28 + fonts[0].getlength(label) + 24 for _, label in legend]
    x, y = width / 2 - sum(widths) / 2, height - 22
    for (kind, label), step in zip(legend, widths):
        if kind in ("undefined", "singular"):
            draw.rectangle((x, y - 6, x + 22, y + 6), fill=_GREY if kind == "undefined" else _RED)
        elif kind in ("box", "zero"):                   # dashed (envelope) or dotted
            for k in range(0, 22, 6 if kind == "box" else 3):
                draw.line([(x + k, y), (x + k + (3 if kind == "box" else 1), y)], fill=_BLACK,
                          width=2 if kind == "box" else 1)
        else:
            _marker(draw, kind, x + 11, y)
        _text(draw, (x + 28, y), label, fonts[0], "lm")
        x += step
    write_with(path, lambda tmp: image.save(tmp, optimize=False, compress_level=3))
    _other_formats(image, Path(path))


def _write_text(path: Path, text: str) -> None:
    write_with(path, lambda tmp: Path(tmp).write_text(text))


def _other_formats(image: Image.Image, path: Path) -> None:
    """The copies :func:`ioext_pin.figure_style.requested_formats` asks for: PDF (Pillow, at
    the figures' dpi) and SVG (the PNG embedded in an ``<image>`` of its size: a raster map
    stays a raster)."""
    import base64
    import io

    from ioext_pin.figure_style import DPI, requested_formats

    for fmt in requested_formats():
        other = path.with_suffix(f".{fmt}")
        if fmt == "pdf":
            write_with(other, lambda tmp: image.convert("RGB").save(tmp, format="PDF",
                                                                    resolution=float(DPI)))
            continue
        buffer = io.BytesIO()
        image.save(buffer, format="PNG", compress_level=3)
        uri = "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")
        w, h = image.size
        text = (f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
                f'viewBox="0 0 {w} {h}"><image width="{w}" height="{h}" href="{uri}"/></svg>\n')
        _write_text(other, text)
