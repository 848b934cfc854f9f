"""Escaping of strings from user files for the languages the tool writes (issue 23).

A platform, scenario or gains file may come from someone else: no string read from one reaches
generated C, a README, a build file or the terminal as it is. One function per destination:

- :func:`printable`: for the terminal and every other text: control characters (C0, C1, DEL:
  ANSI escape sequences start with ESC), format characters (bidirectional overrides), line and
  paragraph separators and unassigned code points become ``\\xNN`` / ``\\uNNNN`` escapes;
- :func:`c_comment`: text inside a C ``/* ... */`` comment: printable ASCII only (everything else
  escaped as above, non-ASCII as ``\\uNNNN``), ``*/`` and ``/*`` split by a space, ``??``
  (trigraphs) split too -- the comment can neither end early nor nest;
- :func:`c_identifier`: a C identifier or macro name, refused unless it matches
  ``[A-Za-z_][A-Za-z0-9_]*`` (:class:`~ioext_pin.errors.ConfigError`);
- :func:`c_string`: a C string literal (quotes included), every byte outside printable ASCII
  and ``"``, ``\\``, ``?`` written as an octal escape;
- :func:`markdown_text` and :func:`markdown_code`: running text (HTML and Markdown syntax
  escaped) and an inline code span of a README;
- :func:`toml_string`: a TOML basic string (quotes included) of a path the tool passes in a
  scenario override (``platform = "..."``): every character outside printable ASCII and ``"``,
  ``\\`` as a ``\\uXXXX`` / ``\\UXXXXXXXX`` escape.

Build files (Makefile, CMakeLists.txt) take no string from a user file: only identifiers
checked with :func:`c_identifier`.
"""

from __future__ import annotations

import html
import re
import unicodedata

from ioext_pin.errors import ConfigError

__all__ = ["printable", "c_comment", "c_identifier", "c_string", "markdown_text",
           "markdown_code", "toml_string"]

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_MARKDOWN_SPECIAL = re.compile(r"([\\`*_\[\]|#!~])")


def _escape_char(char: str) -> str:
    code = ord(char)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 \
        else f"\\U{code:08x}"


def _safe(char: str, ascii_only: bool) -> bool:
    if ascii_only:
        return " " <= char <= "~"
    return unicodedata.category(char)[0] != "C" and unicodedata.category(char) not in ("Zl", "Zp")


def printable(text: object) -> str:
    """``str(text)`` on one line with every non-printable character escaped (module
    docstring): safe to print on a terminal."""
    return "".join(c if _safe(c, False) else _escape_char(c) for c in str(text))


def c_comment(text: object) -> str:
    """``str(text)`` for the inside of a C block comment (module docstring)."""
    ascii_text = "".join(c if _safe(c, True) else _escape_char(c) for c in str(text))
    return re.sub(r"\*(?=/)|/(?=\*)|\?(?=\?)", lambda m: m.group() + " ", ascii_text)


def c_identifier(text: str, what: str) -> str:
    """``text`` when it is a C identifier; else a :class:`ConfigError` naming ``what``."""
    if not isinstance(text, str) or not _IDENTIFIER.fullmatch(text):
        raise ConfigError(f"{what}: {printable(text)!r} is not a C identifier "
                          "([A-Za-z_][A-Za-z0-9_]*)")
    return text


def c_string(text: str) -> str:
    """``text`` (UTF-8) as a C string literal, quotes included (module docstring)."""
    return '"' + "".join(chr(b) if 0x20 <= b <= 0x7e and chr(b) not in '"\\?' else f"\\{b:03o}"
                         for b in text.encode("utf-8", "surrogateescape")) + '"'


def markdown_text(text: object) -> str:
    """``str(text)`` for running Markdown text (a heading, a table cell): printable, HTML
    special characters as entities, Markdown syntax backslash-escaped."""
    return html.escape(_MARKDOWN_SPECIAL.sub(r"\\\1", printable(text)), quote=False)


def markdown_code(text: object) -> str:
    """``str(text)`` as a Markdown inline code span (backticks included): printable, fenced
    by more backticks than the longest run inside."""
    body = printable(text)
    fence = "`" * (max((len(run) for run in re.findall(r"`+", body)), default=0) + 1)
    pad = " " if body.startswith("`") or body.endswith("`") else ""
    return f"{fence}{pad}{body}{pad}{fence}"


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string, quotes included (module docstring); a lone surrogate
    (an undecodable file name byte) is refused: TOML cannot carry it."""
    if any(0xD800 <= ord(c) <= 0xDFFF for c in text):
        raise ConfigError(f"{printable(text)!r}: not representable in TOML (undecodable bytes)")
    return '"' + "".join(c if 0x20 <= ord(c) <= 0x7e and c not in '"\\' else
                         (f"\\u{ord(c):04X}" if ord(c) <= 0xFFFF else f"\\U{ord(c):08X}")
                         for c in text) + '"'
