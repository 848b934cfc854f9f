"""What a section of the report shows (:class:`Part`, plain data) and how a section reader
reads the files a pipeline stage declares (:mod:`ioext_pin.pipeline`, ``Stage.files``):
only regular files inside the output folder, never through a link
(:mod:`ioext_pin.folder_files`); a file that is present but cannot be read, or is skipped,
becomes a line of :attr:`Part.problems`."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ioext_pin.folder_files import read_regular, regular_file, regular_folder
from ioext_pin.pipeline import stage

__all__ = ["Part", "read_json", "declared", "present", "stage_files", "loaded",
           "loaded_object", "ordered"]


@dataclass
class Part:
    """What a section shows, built from the files of one output folder (plain data, no markup).

    Attributes
    ----------
    figures : PNG files in reading order.
    reading : the reading of the figures and numbers, one plain-text line per entry.
    facts : ``(label, value with unit)`` pairs for the opening summary.
    data : the data files behind the part (collapsed tables and links).
    forms : closed forms: ``{"label", "latex", "image" (PNG data URI or ""), "text"}``.
    pages : HTML pages shown in an iframe, with a link (the playback).
    problems : files that were present but could not be read (or were skipped: links).
    """

    figures: list[Path] = field(default_factory=list)
    reading: list[str] = field(default_factory=list)
    facts: list[tuple[str, str]] = field(default_factory=list)
    data: list[Path] = field(default_factory=list)
    forms: list[dict[str, str]] = field(default_factory=list)
    pages: list[Path] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def read_json(path: Path, out: Path) -> Any:
    """The parsed file (a regular file inside ``out``, reached through no link), or ``None``
    when it is absent or cannot be read (the report says so)."""
    data = read_regular(path, out)
    if data is None:
        return None
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None


def declared(out: Path, key: str, name: str | None = None) -> Path:
    """File ``name`` (default: the main file) of pipeline stage ``key`` in output folder
    ``out`` (a name the stage does not declare is a KeyError)."""
    return stage(key).path(out, name)


def present(out: Path, key: str, name: str | None = None) -> bool:
    """Whether stage ``key``'s file ``name`` (default: its main file) is a regular file in
    ``out``."""
    return regular_file(declared(out, key, name), out)


def stage_files(out: Path, key: str, pattern: str, part: Part | None = None) -> list[Path]:
    """The regular files of stage ``key``'s folder (inside ``out``) matching ``pattern`` (one
    the stage declares), sorted; links and other entries are skipped (named in
    ``part.problems``)."""
    folder = declared(out, key, pattern).parent
    if not regular_folder(folder, out):
        return []
    found = []
    for path in sorted(folder.glob(pattern)):
        if regular_file(path, out):
            found.append(path)
        elif part is not None:
            part.problems.append(f"skipped {path.relative_to(out)}: a link or not a regular "
                                 "file (only files inside the folder are read)")
    return found


def loaded(part: Part, path: Path, out: Path) -> Any:
    """The parsed JSON file ``path``, listed in ``part.data`` (a problem when unreadable)."""
    data = read_json(path, out)
    part.data.append(path)
    if data is None:
        part.problems.append(f"could not read {path.name}")
    return data


def loaded_object(part: Part, path: Path, out: Path) -> dict[str, Any] | None:
    """:func:`loaded`, when the file holds a JSON object (else a problem and None)."""
    data = loaded(part, path, out)
    if data is not None and not isinstance(data, dict):
        part.problems.append(f"{path.name}: expected a JSON object, found a "
                             f"{type(data).__name__}")
        return None
    return data


def ordered(paths: list[Path], order: tuple[str, ...]) -> list[Path]:
    """``paths`` sorted by the first keyword of ``order`` their name contains, then by name."""
    def rank(path: Path) -> tuple[int, str]:
        hits = [i for i, word in enumerate(order) if word in path.stem]
        return (hits[0] if hits else len(order), path.name)
    return sorted(paths, key=rank)
