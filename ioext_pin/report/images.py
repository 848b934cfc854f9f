"""The report's embedded images: PNG data URIs, the summary's thumbnails and closed forms
rendered from LaTeX by matplotlib's mathtext."""

from __future__ import annotations

import base64
import io

__all__ = ["png_uri", "thumbnail", "math_image", "THUMB_WIDTH"]

THUMB_WIDTH = 260           # px, summary thumbnails
_MAX_LATEX = 2000           # longer LaTeX is not rendered (shown as text only)


def png_uri(data: bytes) -> str:
    """PNG bytes as a ``data:`` URI."""
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def thumbnail(data: bytes) -> bytes | None:
    """A PNG thumbnail (:data:`THUMB_WIDTH` px wide at most) of the image ``data``; None when it
    is not an image PIL can read."""
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as image:
            image.thumbnail((THUMB_WIDTH, 4 * THUMB_WIDTH))
            buffer = io.BytesIO()
            image.save(buffer, format="PNG", optimize=True)
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError):
        return None
    return buffer.getvalue()


def math_image(latex: str) -> str | None:
    """A LaTeX expression rendered by matplotlib's mathtext as a PNG data URI (``None`` if it
    cannot parse it)."""
    import matplotlib.mathtext as mathtext

    if len(latex) > _MAX_LATEX:
        return None
    buffer = io.BytesIO()
    try:
        mathtext.math_to_image(f"${latex}$", buffer, dpi=150, format="png")
    except (ValueError, RuntimeError, OverflowError, RecursionError):
        return None
    return png_uri(buffer.getvalue())
