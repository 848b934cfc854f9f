"""The one-page HTML report, assembled from the files the pipeline stages write into a folder.

Each stage of :mod:`ioext_pin.pipeline` declares the folder it writes into and the files it
writes there (``Stage.folder``, ``Stage.files``), and each section of the report reads them
from there: one small module per section reader (:mod:`~ioext_pin.report.check`,
:mod:`~ioext_pin.report.maps`, :mod:`~ioext_pin.report.mount`,
:mod:`~ioext_pin.report.verify`, :mod:`~ioext_pin.report.scenario1`,
:mod:`~ioext_pin.report.scenario2`, :mod:`~ioext_pin.report.playback`; the stage log and the
first screen: :mod:`~ioext_pin.report.stages`, :mod:`~ioext_pin.report.summary`), each
returning a :class:`~ioext_pin.report.part.Part` of plain data, and one rendering module
(:mod:`~ioext_pin.report.render`) that turns the parts into the data of the Jinja2 template.
The folder, as the stages write it (each part is optional; a missing part is named in the
report together with the command that produces it, the stage's line; ``ioext demo`` runs them
all)::

    check.json                        ioext check --json > DIR/check.json
    maps/*.png, maps/closed_form.json ioext map --x phi --y theta --out DIR/maps --force
    mount/mount.json, mount/*.png     ioext map --mount --out DIR/mount --force
    verify/verify.json, verify/*.png  ioext verify --out DIR/verify --force
    scenario1/*.{png,json,csv}        ioext simulate scenario1 --study --out DIR/scenario1 --force
    scenario2/*.{png,json,csv,npz}    ioext simulate scenario2 --study --out DIR/scenario2 --force
    playback.html                     ioext play DIR/scenario2/*.npz --html DIR/playback.html
    logs/stages.json                  written by ``ioext demo``: which arguments each stage used

The page opens with a summary (verdict, the numbers that matter, a thumbnail per section); each
section leads with its figures and a short reading computed from the data; the data files are
collapsed behind ``<details>`` and linked. Figures are embedded (data URIs); the playback is an
iframe loading ``playback.html``. Paths are shown relative to the folder (files outside it by
their name only) and the regenerate lines are meant to be run from inside it; a report written
elsewhere (``ioext report DIR --out OTHER``) links to the artifacts relative to its own folder.

The folder may come from someone else: only regular files inside it are read, never through a
symbolic link (:mod:`ioext_pin.folder_files`; a link is named in the report and skipped), and
the page is rendered by one Jinja2 template with autoescape (``templates/report.html.j2``) from
plain data: each section's reader returns a :class:`Part` of strings, numbers and paths, and
:func:`report_data` turns the parts into the dict the template shows. No value read from a file
is markup.
"""

from __future__ import annotations

from ioext_pin.formatting import format_complex, format_number
from ioext_pin.pipeline import STAGE_LOG
from ioext_pin.report.part import Part
from ioext_pin.report.render import (
    REPORT_NAME,
    build_report,
    has_results,
    missing_sections,
    report_data,
)
from ioext_pin.report.sections import SECTIONS, Section
from ioext_pin.report.stages import stage_commands

__all__ = ["Section", "Part", "SECTIONS", "build_report", "missing_sections", "has_results",
           "stage_commands", "format_number", "format_complex", "report_data", "REPORT_NAME",
           "STAGE_LOG"]
