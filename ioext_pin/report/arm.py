"""The sections of an aerial manipulator's report (:data:`ioext_pin.pipeline.ARM_STAGES`): the
map over two joint angles (``arm_maps``), the noise-free Scenario 1 run (``arm_run``), its
playback (``arm_playback``) and the C export with its closed-loop check (``export``).
Each reader returns a :class:`~ioext_pin.report.part.Part`, None when its files are missing."""

from __future__ import annotations

from pathlib import Path

from ioext_pin.report.maps import search_readings
from ioext_pin.report.part import Part, declared, loaded_object, present, stage_files
from ioext_pin.report.stages import stage_log
from ioext_pin.report.summary import quick_note
from ioext_pin.report.text import as_dict, as_list, num, text

__all__ = ["read_maps", "read_run", "read_playback", "read_export"]


def read_maps(out: Path) -> Part | None:
    """The map of Γ over two joint angles (the other states at the hover trim), the local
    search's worst case over the envelope (a sample) and the proof of ``check.json``."""
    part = Part()
    part.figures = stage_files(out, "arm_maps", "*.png", part)
    if not part.figures:
        return None
    part.reading.append("Γ over the arm's joint angles, every other state at the hover trim "
                        "(a grid of samples, not a bound).")
    search_readings(part, out, "arm_maps")
    part.data += [p for p in stage_files(out, "arm_maps", "*.json", part) if p not in part.data]
    part.data += stage_files(out, "arm_maps", "*.html", part)
    return part


def read_run(out: Path) -> Part | None:
    """The noise-free Scenario 1 run: its status, its largest tracking errors and figures."""
    part = Part()
    part.figures = stage_files(out, "arm_run", "*.png", part)
    summary = (loaded_object(part, declared(out, "arm_run"), out)
               if present(out, "arm_run") else None)
    if summary is None and not part.figures:
        return None
    log = stage_log(out)
    quick = " (QUICK run)" if quick_note(log) is not None else ""
    for run in as_list(as_dict(summary).get("runs"))[:1]:
        run = as_dict(run)
        status = text(run.get("status"), out, default="?")
        errors = as_dict(run.get("errors"))
        means = ", ".join(f"{text(k, out)} {num(as_dict(v), 'mean')}"
                          for k, v in errors.items() if isinstance(v, dict))
        part.reading.append(f"One noise-free run of {num(run, 't_end')} s{quick} (the aerial "
                            f"manipulator's simulation: Pinocchio's multibody plant, the "
                            f"certified controller untouched): {status}.")
        if means:
            part.reading.append(f"Mean tracking errors |y - yd|: {means} (m/s, rad, m).")
        part.facts.append((f"Scenario 1 (aerial manipulator){quick}", status))
    part.data += [p for p in stage_files(out, "arm_run", "*.npz", part)]
    return part


def read_playback(out: Path) -> Part | None:
    """The playback of the Scenario 1 run (``ioext play --html``), in an iframe."""
    if not present(out, "arm_playback"):
        return None
    return Part(reading=["The Scenario 1 run: the arm's links drawn with the URDF's meshes, "
                         "moving with the run's joint angles (drag to orbit, use the timeline "
                         "to scrub)."], pages=[declared(out, "arm_playback")])


def read_export(out: Path) -> Part | None:
    """The C export (``ioext export --verify --json``): refused (the verdict), or exported
    with its open- and closed-loop comparison against the in-process law."""
    if not present(out, "export"):
        return None
    part = Part()
    data = loaded_object(part, declared(out, "export"), out)
    if data is None:
        return part
    if data.get("exported") is not True and "verify" not in data:
        check = as_dict(data.get("check"))
        part.reading.append("Not exported: Theorem 1 does not hold ("
                            f"{text(check.get('verdict'), out, default='see check.json')}).")
        part.facts.append(("C export", "refused: Theorem 1 does not hold"))
        return part
    rows = [as_dict(d) for d in as_list(data.get("verify"))]
    for d in rows:
        part.reading.append(
            f"{text(d.get('kind'), out)} {text(d.get('scenario'), out)}: largest deviation "
            f"{num(d, 'max_rel_deviation')} relative (tolerance {num(d, 'tolerance')})"
            f" -> {'ok' if d.get('passed') is True else 'FAILED'}.")
    passed = data.get("verify_passed") is True
    part.facts.append(("C export", ("verified against the in-process law" if passed
                                    else "FAILED its check") if rows else "exported"))
    return part
