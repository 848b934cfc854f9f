"""HTML pages rendered from the package's Jinja2 templates (``ioext_pin/templates/*.j2``).

Every page the tool writes from data (the report, the singularity-map and mounting pages) goes
through :func:`render_page`: the templates are autoescaped, so a string from a file (a platform
name, a closed form read from the cache, a value of ``check.json``) is always text, never
markup. Callers pass plain data (strings, numbers, lists, dicts); no caller builds HTML.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any

__all__ = ["render_page"]


@functools.cache
def _environment() -> Any:
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("ioext_pin", "templates"), autoescape=True,
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)


def render_page(template: str, data: Mapping[str, Any]) -> str:
    """The page of ``templates/<template>`` rendered with ``data`` (autoescaped; a name the
    template uses but ``data`` lacks is an error, not an empty string)."""
    return str(_environment().get_template(template).render(data))
