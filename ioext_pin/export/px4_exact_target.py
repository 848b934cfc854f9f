"""``ioext export --target px4 --outer-loop exact``: the exact loop over PX4's controller in C.

:func:`exact_files` flies the reference flights (Scenario 1 for ``--duration`` and the first
:data:`SCENARIO2_SECONDS` s of Scenario 2, ``controller = "quad-io-px4"`` over the simulated
PX4: :mod:`ioext_pin.export.px4_exact_vectors`), builds the loop of their composite
(:func:`~ioext_pin.export.px4_exact.exact_loop`, the flights' ``[px4_outer]`` poles, rate and
substeps), generates its
C with :class:`casadi.CodeGenerator` (``ioext_px4_loop.c/.h``: ``ioext_px4_start``,
``ioext_px4_tick``; the same options as the library's law, :mod:`ioext_pin.export.library`),
and writes ``ioext_px4.h/.c`` (the adapter: mirror in its context), ``ioext_px4_frames.h``,
``ioext_px4_test.c``, ``px4_vectors.bin`` and ``README_PX4.md``. Every name from the platform
file that reaches the C is checked as a C identifier or escaped for a comment
(:mod:`ioext_pin.escape`), the README's for Markdown; files are written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ioext_pin.escape import c_comment, markdown_code, markdown_text, toml_string
from ioext_pin.export.outer_loop import OuterLoop, output_unit, slot_unit
from ioext_pin.export.px4_adapter import platform_of
from ioext_pin.export.px4_exact import N_SENT, ExactLoop
from ioext_pin.export.px4_exact_vectors import exact_flights, exact_vectors, write_exact_vectors
from ioext_pin.export.px4_target import (
    PX4_FILES,
    SHARED_SOURCES,
    Px4Target,
    _defines,
    make_values,
)
from ioext_pin.export.px4_vectors import thrust_per_command
from ioext_pin.outputs import write_atomic
from ioext_pin.px4.loop import Airframe

__all__ = ["exact_files", "LOOP_NAME", "SCENARIO2_SECONDS", "TEST_TOLERANCE",
           "generate_loop"]

#: base name of the generated exact loop
LOOP_NAME = "ioext_px4_loop"
#: seconds of Scenario 2 in the test data (the line towards the wall; it is reached at ~8 s)
SCENARIO2_SECONDS = 2.0
#: the C test's relative bound (IOEXT_PX4_TEST_TOL): 9 digits (measured 10.5 over 40 s here)
TEST_TOLERANCE = 1e-9


def generate_loop(loop: ExactLoop, directory: Path) -> None:
    """Write ``ioext_px4_loop.c/.h`` (CasADi's C of ``loop.start`` and ``loop.tick``, the
    library's generator: :func:`ioext_pin.export.library.generate_sources`) into ``directory``."""
    from ioext_pin.export.library import generate_sources

    generate_sources(LOOP_NAME, [loop.start, loop.tick], directory)


def _layouts(loop: ExactLoop) -> dict[str, str]:
    """The ``#define`` layouts of the mirror, the desired slots and ``u`` (names escaped)."""
    c = loop.composite
    units = [slot_unit(c, n) for n in c.state_names]
    desired = [f"{n}^({k})" for n, r in zip(c.output_names, c.defined_relative_degree())
               for k in range(int(r) + 1)]
    desired_units = [output_unit(n, k) for n, r in zip(c.output_names, c.defined_relative_degree())
                     for k in range(int(r) + 1)]
    return {
        "mirror_layout": _defines("IOEXT_PX4_M_", list(c.state_names), "mirror macro",
                                  [f" [{u}]: {m}" for u, m in units]),
        "px4_desired_layout": _defines("IOEXT_PX4_YD_", [d.replace("^", "_") for d in desired],
                                       "desired-slot macro",
                                       [f" ({d}) [{u}]" for d, u in zip(desired, desired_units)]),
        "u_layout": _defines("IOEXT_PX4_U_", list(c.input_names), "input macro",
                             [f" ({label})" for label in _input_labels(loop)]),
    }


def _input_labels(loop: ExactLoop) -> list[str]:
    c = loop.composite
    first = ["rate of the acceleration setpoint x (m/s^3, ENU)", "... y", "... z",
             "rate of the yaw-rate setpoint (rad/s^2)"]
    return first + [f"{u} of rotor {r} (N/s^3)" for u, r in
                    zip(c.input_names[4:], c.auxiliary_rotor_names)]


def exact_files(law: OuterLoop, directory: Path, values: dict[str, str], platform: str,
                target: Px4Target, scenario: str,
                duration: float | None) -> tuple[dict[str, str], dict[str, object]]:
    """Fly, generate and write the exact adapter (module docstring); the Makefile's placeholders
    and a summary (records, agreement of the replay with the flights, f3 error)."""
    from ioext_pin.export.library import render

    plat = platform_of(law)
    scale = thrust_per_command(Airframe.from_platform(plat))
    overrides = [f"platform={toml_string(str(plat.platform_file))}", *target.internal,
                 *(f"px4_outer.{key}={value!r}" for key, value in (("pole", target.pole),
                                                                  ("rate_hz", target.rate))
                   if value is not None)]
    scenarios = [(scenario, duration),
                 ("scenario2", min(duration, SCENARIO2_SECONDS) if duration
                  else SCENARIO2_SECONDS)]
    flights, loop = exact_flights(scenarios, overrides, scale, target.motor.time_constant,
                                  law.max_condition)
    vectors = exact_vectors(loop, target.motor, flights)
    write_exact_vectors(directory / "px4_vectors.bin", vectors)
    generate_loop(loop, directory)
    records = vectors.records
    valid = vectors.status == 0
    k = loop.n_aux
    width = records.shape[1]               # ..., f3, df3, mirror (n), f3_true, df3_true
    f3_est, f3_true = records[:, width - loop.composite.n - 4], records[:, width - 2]
    ok = valid & (records[:, 0] > 0.1) & ~np.isnan(f3_true)
    f3_error = float(abs(f3_est[ok] - f3_true[ok]).max(initial=0.0))
    c = loop.composite
    rotors = list(c.auxiliary_rotor_names)
    sizes = [(f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()) for f in (loop.start, loop.tick)]
    mine = {**values, **_layouts(loop),
            "n_aux": str(k), "n_mirror": str(c.n), "n_u": str(c.m),
            "n_px4_yd": str(sum(r + 1 for r in c.defined_relative_degree())),
            "n_meas": str(loop.n_meas), "n_sent": str(N_SENT + k),
            "period": repr(loop.period), "pole": repr(loop.pole), "rate": f"{1.0 / loop.period:g}",
            "px4_max_condition": repr(loop.max_condition),
            "tau": repr(target.motor.time_constant),
            "thrust_scale": repr(target.motor.thrust_scale),
            "hover_thrust": repr(target.hover_thrust),
            **{f"px4_sz_{key}": str(max(s[i] for s in sizes))
               for i, key in enumerate(("arg", "res", "iw", "w"))},
            "px4_test_tol": repr(TEST_TOLERANCE),
            "px4_release": c_comment(_release()),
            "aux_layout": _defines("IOEXT_PX4_AUX_", [n[2:] for n in c.input_names[4:]],
                                   "auxiliary rotor macro", [f": rotor {r}" for r in rotors]),
            "source": c_comment(vectors.source)}
    for name, template in (("ioext_px4.h", "ioext_px4_exact.h"),
                           ("ioext_px4.c", "ioext_px4_exact.c"),
                           ("ioext_px4_test.c", "ioext_px4_exact_test.c"),
                           *((n, n) for n in SHARED_SOURCES)):
        write_atomic(directory / name, render(template, mine))
    readme = {**mine, "problem": markdown_text(law.problem.description),
              "composite": markdown_text(c.description),
              "platform": markdown_code(platform),
              "version": markdown_text(values["version_raw"]),
              "n_px4_records": str(len(records)), "n_valid": str(vectors.n_valid),
              "px4_source": markdown_text(vectors.source),
              "aux_names": ", ".join(f"{markdown_code(a[2:])} (rotor {markdown_code(r)})"
                                     for a, r in zip(c.input_names[4:], rotors)) or "none",
              "hover_source": markdown_text(f", {target.hover_source}"),
              "f3_error": f"{f3_error:.3g}", "rk4_steps": str(2 * loop.substeps),
              "limits_share": f"{100.0 * vectors.limits_inactive:.1f}",
              "flight_deviation": f"{vectors.flight_deviation:.2g}",
              "rho": ", ".join(str(int(r)) for r in c.defined_relative_degree()),
              "instructions": str(loop.tick.n_instructions()),
              "px4_example": render("ioext_px4_example.c", {
                  **mine, "example_period": "IOEXT_PX4_PERIOD s", "yd_macro": "IOEXT_PX4_YD_",
                  "n_yd_macro": "IOEXT_PX4_N_YD", "example_dt": "IOEXT_PX4_PERIOD",
                  "jerk_note": "NaN: not sent",
                  "status_note": "IOEXT_ESINGULAR: Gamma is singular at the mirror (the last "
                                 "setpoint is repeated): hand over to PX4 alone (position hold)"
              }).rstrip("\n")}
    readme["px4_inputs"] = render("README_PX4_inputs.md",
                                  {**readme, "yd_macros": "`IOEXT_PX4_YD_*`"})
    write_atomic(directory / "README_PX4.md", render("README_PX4_exact.md", readme))
    return make_values(LOOP_NAME), {
        "px4_records": len(records), "px4_error_records": int(((vectors.status != 0)
                                                                & (vectors.status != -1)).sum()),
        "px4_source": vectors.source, "f3_error_newton": f3_error,
        "thrust_scale": target.motor.thrust_scale, "hover_thrust": target.hover_thrust,
        "motor_time_constant": target.motor.time_constant, "outer_loop": "exact",
        "px4_files": [*PX4_FILES, f"{LOOP_NAME}.c", f"{LOOP_NAME}.h"],
        "exact_loop": loop.to_dict(), "flight_deviation": vectors.flight_deviation,
        "limits_inactive_share": vectors.limits_inactive}


def _release() -> str:
    from ioext_pin.px4 import PX4_RELEASE

    return PX4_RELEASE
