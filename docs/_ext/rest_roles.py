"""Griffe extension for the API reference: the docstrings are written with reST roles
(``:func:`~ioext_pin.x.f```, ``:class:`Platform```); mkdocstrings renders Markdown, so each role
becomes the inline code it names (``~`` keeps the last component, as Sphinx does)."""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const|ref|term):"
                   r"`(~?)([^`]+)`")


def _code(match: re.Match[str]) -> str:
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"


class RestRoles(griffe.Extension):
    """Rewrites the roles of every docstring when griffe loads it."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(_code, obj.docstring.value)
