"""The sections of the report, in page order: each names its reader (one module of
:mod:`ioext_pin.report` per section), the :mod:`ioext_pin.pipeline` stages that regenerate it
and the stage files it is built from (shown, with the stages' command, when they are
missing)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ioext_pin.folder_files import regular_folder
from ioext_pin.pipeline import stage
from ioext_pin.report import arm, check, maps, mount, playback, scenario1, scenario2, verify
from ioext_pin.report.part import Part
from ioext_pin.report.stages import stage_log

__all__ = ["Section", "SECTIONS", "ARM_SECTIONS", "sections_for"]


@dataclass(frozen=True)
class Section:
    """One part of the report.

    Attributes
    ----------
    key : anchor name.
    title : heading.
    stages : keys of the :mod:`ioext_pin.pipeline` stages that regenerate the part.
    files : the files of the first stage the part is built from (names or patterns that the
        stage declares).
    render : ``render(out_dir) -> Part | None``; ``None`` when the files are missing.
    """

    key: str
    title: str
    stages: tuple[str, ...]
    files: tuple[str, ...]
    render: Callable[[Path], Part | None]

    @property
    def needs(self) -> str:
        """The files the part is built from, relative to the output folder (shown when they
        are missing)."""
        return ", ".join(stage(self.stages[0]).shown(name) for name in self.files)

    def command(self, out: str | Path = ".", quick: bool = False) -> str:
        """The command line that regenerates this part into output folder ``out``."""
        return " && ".join(stage(key).command(out, quick) for key in self.stages)


SECTIONS: tuple[Section, ...] = (
    Section("check", "Condition check (Theorem 1)", ("check",), ("check.json",), check.read),
    Section("maps", "Singularity maps and closed forms", ("maps", "maps_thrust"),
            ("*.png", "closed_form.json"), maps.read),
    Section("mount", "Where to mount the auxiliary rotors", ("mount",),
            ("mount.json", "*.png"), mount.read),
    Section("verify", "Verification (linearization, poles, robustness, zeros)", ("verify",),
            ("verify.json", "*.png"), verify.read),
    Section("scenario1", "Scenario 1: Lissajous path and robustness", ("scenario1",),
            ("*.png", "*.json"), scenario1.read),
    Section("scenario2", "Scenario 2: wall contact, Quad vs Quad-IO", ("scenario2",),
            ("*.png", "*.json", "*.csv"), scenario2.read),
    Section("playback", "Playback (Scenario 2)", ("playback",), ("playback.html",),
            playback.read),
)

#: The sections of an aerial manipulator's report (:data:`ioext_pin.pipeline.ARM_STAGES`).
_SHARED = {s.key: s for s in SECTIONS}
ARM_SECTIONS: tuple[Section, ...] = (
    _SHARED["check"],
    Section("arm_maps", "Singularity map over the joint angles", ("arm_maps",), ("*.png",),
            arm.read_maps),
    _SHARED["verify"],
    Section("arm_run", "Scenario 1: the aerial manipulator flies the Lissajous path",
            ("arm_run",), ("summary.json", "*.png"), arm.read_run),
    Section("arm_playback", "Playback (Scenario 1, the arm's meshes)", ("arm_playback",),
            ("playback.html",), arm.read_playback),
    Section("export", "C export and its closed-loop check", ("export",), ("export.json",),
            arm.read_export),
)


def sections_for(out: Path) -> tuple[Section, ...]:
    """The sections of the report of output folder ``out``: :data:`ARM_SECTIONS` when the demo
    ran an aerial manipulator (its stage log says so; without a log, an ``arm_run`` folder),
    else :data:`SECTIONS`."""
    log = stage_log(out)
    arm_demo = log.get("arm") is True if log else regular_folder(out / "arm_run", out)
    return ARM_SECTIONS if arm_demo else SECTIONS
