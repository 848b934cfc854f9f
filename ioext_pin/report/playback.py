"""The playback section: the playback stage's self-contained page (``ioext play --html``),
shown in an iframe."""

from __future__ import annotations

from pathlib import Path

from ioext_pin.report.part import Part, declared, present

__all__ = ["read"]


def read(out: Path) -> Part | None:
    """The playback section of output folder ``out``; None without ``playback.html``."""
    if not present(out, "playback"):
        return None
    return Part(reading=["Both controllers of Scenario 2 side by side (drag to orbit, use the "
                         "timeline to scrub)."], pages=[declared(out, "playback")])
