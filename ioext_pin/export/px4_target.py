"""``ioext export --target px4``: the PX4 offboard adapter's files beside the outer-loop library.

:func:`px4_files` writes ``ioext_px4.h``, ``ioext_px4.c``, ``ioext_px4_frames.h``,
``ioext_px4_test.c``, ``px4_vectors.bin`` and ``README_PX4.md``, and returns the Makefile's
additions (``make test`` runs the adapter's test too). Two outer loops (:attr:`Px4Target.
outer_loop`): ``"certified"`` wraps the library's certified-class law (``ioext_step``; vectors
:mod:`ioext_pin.export.px4_vectors` on a PX4-alone flight), ``"exact"`` generates the exact loop
over PX4 (:mod:`ioext_pin.export.px4_exact_target`: ``ioext_px4_loop.c/.h`` too). Every name
from the platform file that reaches the C is checked as a C identifier or escaped for a comment
(:mod:`ioext_pin.escape`), the README's for Markdown; files are written atomically.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ioext_pin.escape import c_comment, c_identifier, markdown_code, markdown_text
from ioext_pin.export.outer_loop import OuterLoop, _macro
from ioext_pin.export.px4_adapter import AdapterLayout, MotorModel, platform_of
from ioext_pin.export.px4_vectors import px4_flight, px4_vectors, write_px4_vectors
from ioext_pin.outputs import write_atomic

__all__ = ["Px4Target", "px4_files", "NO_PX4", "PX4_FILES", "SHARED_SOURCES", "OUTER_LOOPS",
           "make_values"]

#: the Makefile placeholders of the plain export (no adapter)
NO_PX4 = {"px4_objs": "", "px4_test_deps": "", "px4_test_run": "", "px4_clean": "",
          "px4_rules": "", "px4_section": "", "px4_cmake_sources": "", "px4_cmake_test": ""}
PX4_FILES = ("ioext_px4.h", "ioext_px4.c", "ioext_px4_frames.h", "ioext_px4_io.h",
             "ioext_px4_records.h", "ioext_px4_test.c", "px4_vectors.bin", "README_PX4.md")
#: the adapter's sources rendered from templates of the same name, either outer loop
SHARED_SOURCES = ("ioext_px4_frames.h", "ioext_px4_io.h", "ioext_px4_records.h")
#: the outer loops of ``--outer-loop``
OUTER_LOOPS = ("exact", "certified")
_CORE_NAMES = ("px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi", "wx", "wy", "wz", "f3",
               "df3")
_RULES = """
ioext_px4.o: ioext_px4.c ioext_px4.h ioext_px4_io.h ioext_px4_frames.h ioext.h@{loop_header}
\t$(CC) $(CFLAGS) -c ioext_px4.c -o $@

ioext_px4_test: ioext_px4_test.c ioext_px4.h ioext_px4_io.h ioext_px4_records.h ioext_compare.h \
        libioext.a
\t$(CC) $(CFLAGS) ioext_px4_test.c libioext.a -o $@ $(LDLIBS)
"""


@dataclass(frozen=True)
class Px4Target:
    """The adapter's settings.

    Attributes
    ----------
    motor : the motor model (thrust scale ``m g / hover_thrust``). hover_thrust : PX4's
    MPC_THR_HOVER used. hover_source : where it comes from (shown in the README).
    outer_loop : ``"certified"`` or ``"exact"`` (:data:`OUTER_LOOPS`). internal : the exact
    loop's flights' ``[internal]`` overrides (PX4's parameters: ``internal.parameters...``).
    pole, rate : the exact loop's poles (1/s) and rate (Hz); None: the scenario's.
    """

    motor: MotorModel
    hover_thrust: float
    hover_source: str
    outer_loop: str = "certified"
    internal: tuple[str, ...] = ()
    pole: float | None = None
    rate: float | None = None

    @classmethod
    def of(cls, law: OuterLoop, hover_thrust: float, time_constant: float,
           hover_source: str, **exact: object) -> Px4Target:
        """Settings for ``law``'s platform (its mass and gravity give the thrust scale);
        ``exact``: the exact loop's fields (``outer_loop``, ``internal``, ``pole``, ``rate``)."""
        platform = platform_of(law)
        return cls(MotorModel(time_constant, float(platform.mass * platform.gravity)
                              / hover_thrust), float(hover_thrust), hover_source,
                   **exact)  # type: ignore[arg-type]


def _defines(prefix: str, names: list[str], what: str, notes: list[str] | None = None) -> str:
    """``#define`` lines of ``names`` (identifiers checked), ``notes`` (the platform file's
    names) escaped into their comments."""
    notes = notes or [""] * len(names)
    return "".join(f"#define {c_identifier(prefix + _macro(n), what)} {i}  /* {c_comment(n)}"
                   f"{c_comment(note)} */\n"
                   for i, (n, note) in enumerate(zip(names, notes))) or "/* (none) */\n"


def px4_files(law: OuterLoop, directory: Path, values: dict[str, str], platform: str,
              target: Px4Target, scenario: str,
              duration: float | None) -> tuple[dict[str, str], dict[str, object]]:
    """Fly ``scenario`` with PX4 inside, write the adapter's files into ``directory``; the
    Makefile's placeholders and a summary (records, f3 error). ``values`` are the library's
    placeholders (:func:`ioext_pin.export.library.render`), ``platform`` its label."""
    from ioext_pin.export.library import render

    if target.outer_loop == "exact":
        from ioext_pin.export.px4_exact_target import exact_files

        return exact_files(law, directory, values, platform, target, scenario, duration)
    layout = AdapterLayout.of(law)
    flight = px4_flight(law, scenario, duration, target.hover_thrust,
                        target.motor.time_constant)
    vectors = px4_vectors(law, target.motor, flight)
    write_px4_vectors(directory / "px4_vectors.bin", vectors)
    valid = (vectors.status == 0) & (vectors.t > 0.1) & np.isfinite(vectors.motor[:, 0])
    f3_error = float(np.abs(vectors.thrust[valid, 0] - vectors.motor[valid, 0]).max(initial=0.0))
    rotors = [str(r) for r in getattr(law.problem, "auxiliary_rotor_names", ())]
    rotors = rotors if len(rotors) == len(layout.aux) else [""] * len(layout.aux)
    core = [*_CORE_NAMES, *layout.aux, *("d" + a for a in layout.aux)]
    mine = {**values, "n_aux": str(len(layout.aux)), "tau": repr(target.motor.time_constant),
            "thrust_scale": repr(target.motor.thrust_scale),
            "hover_thrust": repr(target.hover_thrust),
            "aux_layout": _defines("IOEXT_PX4_AUX_", list(layout.aux), "auxiliary rotor macro",
                                   [f": rotor {r}" if r else "" for r in rotors]),
            "state_map": "".join(f"/*   x[{i}] = {c_comment(law.problem.state_names[i])} <- "
                                 f"{c_comment(core[j])} */\n"
                                 for i, j in enumerate(layout.state_index)),
            "slots": ", ".join(str(s) for s in layout.slots),
            "state_index": ", ".join(str(j) for j in layout.state_index),
            "source": c_comment(flight.source)}
    for name in ("ioext_px4.h", "ioext_px4.c", "ioext_px4_test.c", *SHARED_SOURCES):
        write_atomic(directory / name, render(name, mine))
    readme = {**mine, "problem": markdown_text(law.problem.description),
              "platform": markdown_code(platform),
              "version": markdown_text(values["version_raw"]),
              "n_px4_records": str(len(vectors.t)), "px4_source": markdown_text(flight.source),
              "aux_names": ", ".join(markdown_code(a) + (f" (rotor {markdown_code(r)})"
                                                         if r else "")
                                     for a, r in zip(layout.aux, rotors)) or "none",
              "hover_source": markdown_text(f", {target.hover_source}"),
              "f3_error": f"{f3_error:.3g}",
              "px4_example": render("ioext_px4_example.c", {
                  **mine, "example_period": "4 ms", "rate": "250", "yd_macro": "IOEXT_YD_",
                  "n_yd_macro": "IOEXT_N_YD", "example_dt": "0.004",
                  "jerk_note": "logged by PX4, not read",
                  "status_note": "on an error the set-point is the law's safe command"
              }).rstrip("\n")}
    readme["px4_inputs"] = render("README_PX4_inputs.md", {**readme, "yd_macros": "`IOEXT_YD_*`"})
    write_atomic(directory / "README_PX4.md", render("README_PX4.md", readme))
    return make_values(""), {
        "px4_records": len(vectors.t), "px4_error_records": int((vectors.status != 0).sum()),
        "px4_source": flight.source, "f3_error_newton": f3_error,
        "thrust_scale": target.motor.thrust_scale, "hover_thrust": target.hover_thrust,
        "motor_time_constant": target.motor.time_constant, "outer_loop": "certified"}


def make_values(loop: str) -> dict[str, str]:
    """The Makefile and CMake placeholders of the adapter; ``loop``: the generated exact loop's
    base name (``""`` for the certified adapter)."""
    rules = _RULES.replace("@{loop_header}", f" {loop}.h" if loop else "")
    if loop:
        rules += (f"\n{loop}.o: {loop}.c {loop}.h\n"
                  f"\t$(CC) $(CFLAGS) -c {loop}.c -o $@\n")
    return {"px4_objs": " ioext_px4.o" + (f" {loop}.o" if loop else ""),
            "px4_test_deps": " ioext_px4_test",
            "px4_test_run": "\n\t./ioext_px4_test px4_vectors.bin", "px4_clean": " ioext_px4_test",
            "px4_rules": rules,
            "px4_cmake_sources": " ioext_px4.c" + (f" {loop}.c" if loop else ""),
            "px4_cmake_test": "add_executable(ioext_px4_test ioext_px4_test.c)\n"
                              "target_link_libraries(ioext_px4_test ioext)\n"
                              "add_test(NAME ioext_px4_vectors COMMAND ioext_px4_test "
                              "${CMAKE_CURRENT_SOURCE_DIR}/px4_vectors.bin)\n",
            "px4_section": "\n## PX4 offboard adapter\n\n`README_PX4.md`: `ioext_px4.h` reads "
                           "PX4's estimates and writes its `trajectory_setpoint`"
                           + (" (the exact outer loop over PX4's controller, "
                              f"`{loop}.c`)" if loop else "") + ".\n"}
