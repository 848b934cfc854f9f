"""One style and one unit convention for every figure ioext writes.

- :data:`STYLE`: the matplotlib settings of every figure (font sizes, grid, line widths), applied
  with :func:`styled` around drawing; the Pillow maps (:mod:`ioext_pin.gamma.raster`) use the
  same font family and :data:`DPI`-equivalent sizes.
- :func:`axis_label`: ``"name [unit]"``, the one unit convention (``[-]`` for a ratio); every
  axis of every figure carries one. :func:`state_label` labels a state or input by its SI unit
  (:func:`ioext_pin.units.state_unit`).
- :func:`save_figure`: the PNG the report embeds, plus SVG / PDF copies on request (``ioext
  ... --format svg``, :data:`FORMATS`), each written atomically.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import TYPE_CHECKING, Any, ParamSpec, TypeVar

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["STYLE", "DPI", "FORMATS", "axis_label", "state_label", "styled", "drawn_in_style",
           "save_figure",
           "extra_formats", "requested_formats"]

#: dots per inch of every PNG (the report shows them at full width)
DPI = 110
#: the formats a figure may be written in besides its PNG
FORMATS = ("svg", "pdf")
STYLE: dict[str, Any] = {
    "font.family": "DejaVu Sans", "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9,
    "xtick.labelsize": 8, "ytick.labelsize": 8, "legend.fontsize": 8, "axes.grid": True,
    "grid.alpha": 0.3, "lines.linewidth": 1.2, "savefig.dpi": DPI, "figure.dpi": DPI,
    "svg.fonttype": "none", "pdf.fonttype": 42,
    # titles at a fixed height above their axes (no figure has top tick labels): matplotlib
    # otherwise measures the tick labels of every titled axes on each draw to lift them
    "axes.titley": 1.0,
}
_PNG_OPTIONS = {"compress_level": 3}
P = ParamSpec("P")
R = TypeVar("R")
_requested: ContextVar[tuple[str, ...]] = ContextVar("ioext_figure_formats", default=())


def axis_label(name: str, unit: str) -> str:
    """``"name [unit]"`` (an empty unit reads ``[-]``: a ratio)."""
    return f"{name} [{unit or '-'}]"


def state_label(name: str) -> str:
    """A state or input by its unit: ``"f3 [N]"``, ``"phi [rad]"``."""
    from ioext_pin.units import state_unit

    return axis_label(name, state_unit(name)[0])


def drawn_in_style(draw: Callable[P, R]) -> Callable[P, R]:
    """Decorator: ``draw`` (a function that makes a figure) runs inside :func:`styled`."""
    @functools.wraps(draw)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with styled():
            return draw(*args, **kwargs)
    return wrapper


@contextmanager
def styled() -> Iterator[None]:
    """Draw inside :data:`STYLE` (matplotlib's ``rc_context``; the caller's settings return
    afterwards)."""
    from matplotlib import rc_context

    settings: Any = STYLE            # matplotlib types its keys as a closed set of literals
    with rc_context(settings):
        yield


@contextmanager
def extra_formats(formats: Sequence[str]) -> Iterator[None]:
    """Within the block, :func:`save_figure` also writes ``formats`` (of :data:`FORMATS`)."""
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ValueError(f"unknown figure format {unknown[0]!r}: one of {', '.join(FORMATS)}")
    token = _requested.set(tuple(formats))
    try:
        yield
    finally:
        _requested.reset(token)


def requested_formats() -> tuple[str, ...]:
    """The extra formats asked for (:func:`extra_formats`), none by default."""
    return _requested.get()


def save_figure(fig: Figure, path: str | Path, formats: Sequence[str] | None = None,
                **savefig: Any) -> list[Path]:
    """Write ``fig`` to ``path`` (a PNG at :data:`DPI`) and beside it in each of ``formats``
    (default :func:`requested_formats`): same stem, suffix ``.svg`` / ``.pdf``. Returns the
    paths written, the PNG first."""
    from ioext_pin.outputs import write_with

    path = Path(path)
    written = []
    options = {"dpi": DPI, **savefig}
    write_with(path, lambda tmp: fig.savefig(tmp, pil_kwargs=_PNG_OPTIONS, **options))
    written.append(path)
    def write(fmt: str) -> Path:
        other = path.with_suffix(f".{fmt}")
        write_with(other, lambda tmp: fig.savefig(tmp, format=fmt, **options))
        return other
    written += [write(fmt) for fmt in (requested_formats() if formats is None else formats)]
    return written
