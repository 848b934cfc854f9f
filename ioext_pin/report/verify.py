"""The verification section: the linearization against the design, the robustness of the
linear loop, the plant-input margins and the input sensitivity, from the verify stage's
``verify.json`` and figures (``ioext verify``); the margins' auxiliary inputs are named from
``check.json``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ioext_pin.formatting import format_complex, format_decibel, format_number
from ioext_pin.report.check import check_data
from ioext_pin.report.part import Part, declared, loaded_object, ordered, present, stage_files
from ioext_pin.report.text import as_dict, as_list, get, is_complex_list, is_number, num, numbers

__all__ = ["read", "channel_names", "V1_INPUTS"]


def _robustness_reading(robust: object, boundary: float | None) -> str:
    """One sentence on the linear robustness: the searched mass range, where the loop turns
    unstable (from the extended search), and the inertia study."""
    searched = numbers(get(robust, "mass_mismatch_boundary", "searched"))
    span = (f" dm in [{format_number(100 * searched[0])}, {format_number(100 * searched[1])}] %"
            if searched is not None and len(searched) == 2 else "")
    stable = get(robust, "mass_mismatch_boundary", "stable_over_range")
    text = (f"Mass mismatch: {'stable' if stable is True else 'NOT stable'} over"
            f"{span or ' the searched range'}")
    text += (f"; the loop turns unstable at dm = {format_number(100 * boundary)} %"
             if boundary is not None else "")
    inertia = get(robust, "inertia_mismatch", "stable")
    norms = numbers(get(robust, "inertia_mismatch", "norms"))
    top = f" up to ||dJ|| = {format_number(max(norms))}" if norms else ""
    return text + (f". Inertia mismatch: {'stable' if inertia is True else 'NOT stable'}{top} "
                   "(sampled directions)." if inertia is not None else ".")


#: the internal inputs ``v1`` of the multirotor internal model (``d²f3`` and the body torques),
#: in the order of the ``v1_*`` slots of :func:`ioext_pin.linear.margins.closed_loop_system`
#: (which names each slot after the output it is designed for)
V1_INPUTS = ("d²f3", "τx", "τy", "τz")


def channel_names(channels: list[str], inputs: list[Any]) -> dict[str, str]:
    """Reader names of the plant-input margin channels: ``v1_*`` slots as the internal inputs
    (:data:`V1_INPUTS`, when there are four), ``u2_i`` as the i-th auxiliary input of
    ``inputs`` (check.json's input names, auxiliary last), the slot name in brackets."""
    v1 = [c for c in channels if c.startswith("v1_")]
    u2 = [c for c in channels if c.startswith("u2_")]
    aux = [str(n) for n in inputs[len(inputs) - len(u2):]] if len(inputs) >= len(u2) else []
    names = {}
    for i, c in enumerate(v1):
        if len(v1) == len(V1_INPUTS):
            names[c] = f"{V1_INPUTS[i]} ({c})"
    for i, c in enumerate(u2):
        if len(aux) == len(u2):
            names[c] = f"{aux[i]} ({c})"
    return names


def read(out: Path) -> Part | None:
    """The verification section of output folder ``out``; None without ``verify.json``."""
    if not present(out, "verify"):
        return None
    part = Part()
    part.figures = ordered(stage_files(out, "verify", "*.png", part),
                            ("poles", "designed", "sensitivity", "zeros", "mass", "inertia",
                             "steady"))
    data = loaded_object(part, declared(out, "verify"), out)
    if data is None:
        return part
    robust = as_dict(data.get("robustness"))
    lower = get(robust, "mass_mismatch_boundary_extended", "lower")
    boundary = float(lower) if is_number(lower) and math.isfinite(float(lower)) else None
    errors = numbers(data.get("pole_errors"))       # an aerial manipulator's verify.json
    part.facts.append(("max |pole error|, linearization vs design (1/s)",
                       num(data, "match_error") if errors is None or "match_error" in data
                       else format_number(max(errors, default=math.nan), "error")))
    if boundary is not None:
        part.facts.append(("model mass error at which the loop turns unstable",
                           f"{format_number(100 * boundary)} %"))
    margins = as_dict(get(data, "loops", "quad-io", "plant_input_margins"))
    check = check_data(out)
    names = channel_names(list(as_dict(margins.get("channels"))), as_list(get(check, "inputs")))
    lines = []
    for channel, m in as_dict(margins.get("channels")).items():
        if not isinstance(m, dict):
            continue
        gm, pm = m.get("gain_margin_db"), m.get("phase_margin_deg")
        lines.append(f"{names.get(channel, channel)}: gain margin "
                     + (f"{format_number(float(gm))} dB" if is_number(gm) else "none (stable "
                        "for every gain)")
                     + ", phase margin "
                     + (f"{format_number(float(pm))}°" if is_number(pm) else "none"))
    phases = [(float(m["phase_margin_deg"]), c) for c, m in as_dict(margins.get("channels")).items()
              if isinstance(m, dict) and is_number(m.get("phase_margin_deg"))]
    if phases:
        pm, channel = min(phases)
        part.facts.append(("Quad-IO smallest plant-input phase margin (hover, loop at a time)",
                           f"{format_number(pm)}° at {names.get(channel, channel)}"))
    peak = margins.get("input_sensitivity_peak")
    scaled = margins.get("input_sensitivity_peak_scaled")
    sensitivity = ""
    if is_number(scaled):
        part.facts.append(("Quad-IO input sensitivity peak (hover, inputs scaled)",
                           format_decibel(float(scaled))))
        sensitivity = (f"Peak of the input sensitivity with the plant inputs in commensurate "
                       f"units (one diagonal scaling): {format_decibel(float(scaled))} "
                       f"({format_number(float(scaled))}; 0 dB: an input disturbance is not "
                       "amplified at any frequency)"
                       + (f"; unscaled {format_decibel(float(peak))}, a units artefact (d²f3 in "
                          "N/s², torques in N m)" if is_number(peak) else "") + ".")
    elif is_number(peak):
        sensitivity = (f"Peak of the input sensitivity {format_decibel(float(peak))} (max "
                       "singular value over frequency, unscaled inputs: d²f3 in N/s², torques "
                       "in N m, so its size mixes units and is not a robustness margin; the "
                       "loop-at-a-time margins above are unit-free).")
    poles = data.get("designed_poles")
    part.reading = [
        f"Designed poles {format_complex(poles) if is_complex_list(poles) else '?'}; the "
        f"linearized closed loop matches them to {num(data, 'match_error')}"
        f" (finite-difference cross-check {num(data, 'crosscheck_error')}).",
        _robustness_reading(robust, boundary)]
    if lines:
        part.reading.append("Plant-input margins at hover (one channel opened at a time): "
                            + "; ".join(lines) + ".")
    if sensitivity:
        part.reading.append(sensitivity)
    part.data += stage_files(out, "verify", "*.npz", part)
    return part
