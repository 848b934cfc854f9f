"""The generator of ``ioext export``: a standalone C99 library of the outer loop in a folder.

:func:`write_library` writes, from an :class:`~ioext_pin.export.outer_loop.OuterLoop` and its
:class:`~ioext_pin.export.vectors.ReferenceVectors`:

- ``ioext_outer_loop.c/.h``: the law, by :class:`casadi.CodeGenerator` (``with_header``,
  ``casadi_real = double``; an SX Function generates straight-line code with static constant
  tables only: no CasADi runtime, no allocation, no mutable globals);
- ``ioext.h`` / ``ioext.c``: the context struct (work arrays sized by the generated function's
  ``sz_arg, sz_res, sz_iw, sz_w``, checked at compile time) and ``ioext_init`` / ``ioext_step``,
  every layout spelt out by name (``IOEXT_X_*``, ``IOEXT_YD_*``, ``IOEXT_REF_*``, ``IOEXT_U2_*``,
  ``IOEXT_ZETA_*``) with units and frames;
- ``Makefile``, ``CMakeLists.txt``, ``ioext_test.c``, ``ioext_vectors.h``, ``ioext_compare.h``,
  ``vectors.bin``,
  ``ioext_bench.c``, ``ioext_example.c``, ``layout.json``;
- ``README.md`` (:func:`write_readme`, once the cost is measured).

The static parts are files in ``templates/`` with ``@{name}`` placeholders.
:func:`export_library` does all of it and runs the library's own test.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import casadi as ca

from ioext_pin.codegen import find_compiler
from ioext_pin.errors import ConfigError
from ioext_pin.escape import (
    c_comment,
    c_identifier,
    c_string,
    markdown_code,
    markdown_text,
    printable,
)
from ioext_pin.export.build import build_shared, make
from ioext_pin.export.cost import clock_hz, cpu_model, flop_bound_ns, operation_counts, run_bench
from ioext_pin.export.outer_loop import FUNCTION_NAME, OuterLoop, Slot
from ioext_pin.export.px4_target import NO_PX4, PX4_FILES, Px4Target, px4_files
from ioext_pin.export.vectors import (
    ReferenceVectors,
    reference_vectors,
    scenario_replay,
    write_vectors,
)
from ioext_pin.outputs import write_atomic

__all__ = ["export_library", "write_library", "write_readme", "render", "STATIC_FILES",
           "function_digest", "DEFAULT_BENCH_CALLS", "CODEGEN_OPTIONS", "generate_sources"]

#: Calls of the cost measurement :func:`export_library` writes into the README.
DEFAULT_BENCH_CALLS = 100_000

#: Template files copied with their placeholders filled (README.md is rendered separately).
STATIC_FILES = ("ioext.h", "ioext.c", "ioext_vectors.h", "ioext_compare.h", "ioext_test.c",
                "ioext_bench.c", "ioext_example.c", "Makefile", "CMakeLists.txt")


def _version() -> str:
    try:
        return metadata.version("ioext-pin")
    except metadata.PackageNotFoundError:
        return "unknown"


def render(template: str, values: dict[str, str]) -> str:
    """Fill every ``@{name}`` of the template file ``template`` (a KeyError names a missing one)."""
    text = resources.files("ioext_pin.export").joinpath("templates", template).read_text()
    return re.sub(r"@\{(\w+)\}", lambda m: values[m.group(1)], text)


def _defines(prefix: str, slots: list[Slot]) -> str:
    """``#define`` lines of a layout: macro names checked as C identifiers, the rest as
    comments (:mod:`ioext_pin.escape`)."""
    if not slots:
        return "/* (none) */\n"
    macros = [c_identifier(prefix + s.macro, f"macro of the slot {s.name}") for s in slots]
    twice = next((m for m in macros if macros.count(m) > 1), None)
    if twice is not None:          # names differing only in case or punctuation (j1 and J1)
        names = " and ".join(printable(s.name) for s, m in zip(slots, macros) if m == twice)
        raise ConfigError(f"the slots {names} would share the C macro {twice}: rename one "
                          "(an aerial manipulator's [[joints]] alias)")
    width = max(len(m) for m in macros) + 8
    return "".join(f"{f'#define {m}':<{width}} {i:>3}  /* {c_comment(s.name)} "
                   f"[{c_comment(s.unit)}]: {c_comment(s.meaning)} */\n"
                   for i, (m, s) in enumerate(zip(macros, slots)))


def _table(slots: list[Slot], macro: str) -> str:
    if not slots:
        return "(none)"
    rows = [f"| {i} | {markdown_code(macro + s.macro)} | {markdown_text(s.name)} | "
            f"{markdown_text(s.unit)} | {markdown_text(s.meaning)} |"
            for i, s in enumerate(slots)]
    return "\n".join(["| index | macro | name | unit | meaning |", "|---|---|---|---|---|", *rows])


def _gains_text(law: OuterLoop) -> tuple[str, str]:
    g = law.gains
    tracking = "; ".join(f"{n} {list(row)}" for n, row in zip(g.output_names, g.gains))
    integral = "; ".join(f"{g.output_names[i]} {g.integral[i]:.17g}"
                         for i in g.integral_indices) or "none"
    return tracking, integral


def _values(law: OuterLoop, platform: str, vectors: ReferenceVectors) -> dict[str, str]:
    """The placeholders of the C sources and build files: every string from a user file (the
    platform's name and path, slot names) escaped for a C comment, identifiers checked."""
    fn = law.function
    tracking, integral = _gains_text(law)
    sizes = law.sizes
    first_ok = int(next(i for i, s in enumerate(vectors.status) if s == 0))
    return {
        "problem": c_comment(law.problem.description), "platform": c_comment(platform),
        "version": c_comment(_version()), "version_raw": _version(), **NO_PX4,
        "casadi": c_comment(ca.__version__),  # type: ignore[attr-defined]  # not in the stubs
        "function": c_identifier(FUNCTION_NAME, "the generated function"),
        "law_digest": c_string(function_digest(law)),
        **{k: str(int(v)) for k, v in sizes.items()},
        "max_condition": repr(float(law.max_condition)),
        "sz_arg": str(fn.sz_arg()), "sz_res": str(fn.sz_res()), "sz_iw": str(fn.sz_iw()),
        "sz_w": str(fn.sz_w()),
        "integral_term": "+ L_I zeta" if sizes["n_zeta"] else "",
        "gains": c_comment(tracking), "integral_gains": c_comment(integral),
        "state_layout": _defines("IOEXT_X_", law.state_slots),
        "desired_layout": _defines("IOEXT_YD_", law.desired_slots),
        "reference_layout": _defines("IOEXT_REF_", law.reference_slots),
        "auxiliary_layout": _defines("IOEXT_U2_", law.auxiliary_slots),
        "integral_layout": _defines("IOEXT_ZETA_", law.integral_slots),
        "example_state": ", ".join(f"{v:.17g}" for v in vectors.inputs.x[first_ok]),
    }


#: CasADi's code-generator options of every generated source of an export: a header, doubles
CODEGEN_OPTIONS: dict[str, Any] = {"with_header": True, "casadi_real": "double"}


def generate_sources(name: str, functions: list[ca.Function], directory: Path) -> None:
    """Write ``name.c`` and ``name.h``, CasADi's C of ``functions`` (:data:`CODEGEN_OPTIONS`),
    into ``directory`` atomically (generated in a private folder there, then moved)."""
    generator = ca.CodeGenerator(f"{name}.c", dict(CODEGEN_OPTIONS))
    for fn in functions:
        generator.add(fn)
    with tempfile.TemporaryDirectory(prefix=".ioext-codegen-", dir=directory) as tmp:
        generator.generate(tmp + "/")
        for part in (f"{name}.c", f"{name}.h"):
            write_atomic(Path(directory) / part, (Path(tmp) / part).read_text())


def _cannot_write(directory: Path, exc: OSError) -> ConfigError:
    return ConfigError(f"--out {directory}: cannot write there ({exc.strerror or exc})")


def function_digest(law: OuterLoop) -> str:
    """SHA-256 (hex, 24 digits) of the outer loop's serialized Function and threshold: the
    identity of an export (``layout.json``)."""
    text = law.function.serialize() + repr(law.max_condition)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def write_library(law: OuterLoop, directory: Path, vectors: ReferenceVectors,
                  platform: str, extra: dict[str, str] | None = None) -> list[str]:
    """Write every file but README.md into ``directory`` (created); the file names. ``extra``
    overrides placeholders (the PX4 target's Makefile rules, :mod:`ioext_pin.export.px4_target`).

    Raises :class:`ConfigError` when ``directory`` cannot be created or written.
    """
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        generate_sources(FUNCTION_NAME, [law.function], directory)
        values = {**_values(law, platform, vectors), **(extra or {})}
        for name in STATIC_FILES:
            write_atomic(directory / name, render(name, values))
        write_vectors(directory / "vectors.bin", vectors)
        layout = {**law.to_dict(), "platform": platform, "function": FUNCTION_NAME,
                  "function_digest": function_digest(law),
                  "records": len(vectors.status), "vectors_source": vectors.inputs.source}
        write_atomic(directory / "layout.json", json.dumps(layout, indent=2, allow_nan=False))
    except OSError as exc:
        raise _cannot_write(directory, exc) from None
    return [f"{FUNCTION_NAME}.c", f"{FUNCTION_NAME}.h", *STATIC_FILES, "vectors.bin",
            "layout.json", "README.md"]


def _cost_text(cost: dict[str, Any] | None) -> str:
    if not cost:
        return "Not measured (no C compiler at export time): run `make bench`."
    ops = cost["operations"]
    bench = cost["bench"]
    bound = cost.get("flop_bound_ns")
    lines = [
        f"Measured by `ioext export` on the exporting machine ({markdown_text(cost['cpu'])}), "
        f"`make bench` over {bench['calls']} calls with a `clock_gettime` around each:",
        "",
        f"- time per `ioext_step`: median {bench['median_ns'] / 1000:.3f} us, 99th percentile "
        f"{bench['p99_ns'] / 1000:.3f} us (timer read {bench['timer_ns']:.0f} ns included); "
        f"{bench['batch_mean_ns'] / 1000:.3f} us mean per call over a loop without timers "
        f"(best of 5 loops; unlike the median it includes preemption by other processes: load "
        f"average {cost['load_average']:.2f} at the time);",
        f"- operations of the generated function: {ops['flops']} floating-point operations "
        f"({ops['add']} add/sub, {ops['mul']} mul, {ops['div']} div, {ops['transcendental']} "
        f"sin/cos/sqrt/...) and {ops['other']} others (fabs, min/max, comparisons) in "
        f"{ops['instructions']} instructions;",
    ]
    if bound:
        lines.append(f"- flop bound (2 scalar operations per cycle at {cost['clock_ghz']:.2f} "
                     f"GHz): {bound:.0f} ns, i.e. the measured median is "
                     f"{bench['median_ns'] / bound:.1f}x the bound.")
    lines.append(f"- memory: `sizeof(ioext_ctx)` = {bench['ctx_bytes']} bytes; the generated "
                 f"function keeps its {cost['sz_w']} intermediates in local variables (at most "
                 f"{8 * int(cost['sz_w'])} bytes of stack before register allocation; CasADi's "
                 "`avoid_stack` option would move them into the context's `w`, measured 1.7x "
                 "slower here).")
    lines.append("")
    lines.append("A 1 kHz loop has 1000 us per period.")
    return "\n".join(lines)


def write_readme(law: OuterLoop, directory: Path, vectors: ReferenceVectors, platform: str,
                 cost: dict[str, Any] | None, extra: dict[str, str] | None = None) -> None:
    """Write ``directory/README.md`` with the measured ``cost`` (None: not measured); ``extra``
    as in :func:`write_library`."""
    values = {**_values(law, platform, vectors), **(extra or {})}
    example = render("ioext_example.c", values).rstrip("\n")
    integral = _table(law.integral_slots, "IOEXT_ZETA_")
    values.update({            # the README is Markdown: its user strings escaped for it
        "problem": markdown_text(law.problem.description), "platform": markdown_code(platform),
        "version": markdown_text(_version()),
        "integral_word": " (with integral action)" if law.sizes["n_zeta"] else "",
        "instructions": str(law.function.n_instructions()),
        "n_records": str(len(vectors.status)),
        "vectors_source": markdown_text(vectors.inputs.source),
        "example_code": example,
        "state_table": _table(law.state_slots, "IOEXT_X_"),
        "desired_table": _table(law.desired_slots, "IOEXT_YD_"),
        "reference_table": _table(law.reference_slots, "IOEXT_REF_"),
        "aux_table": _table(law.auxiliary_slots, "IOEXT_U2_"),
        "integral_table": "none (exported without integral action)" if integral == "(none)"
        else "\n\n" + integral,
        "cost": _cost_text(cost),
    })
    try:
        write_atomic(Path(directory) / "README.md", render("README.md", values))
    except OSError as exc:
        raise _cannot_write(directory, exc) from None


def _writable(directory: Path) -> None:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / ".ioext-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise _cannot_write(directory, exc) from None


def export_library(law: OuterLoop, directory: Path, platform: str, *,
                   scenario: str = "scenario1", duration: float | None = None,
                   bench_calls: int = DEFAULT_BENCH_CALLS,
                   px4: Px4Target | None = None) -> dict[str, object]:
    """Export ``law`` into ``directory``: vectors from ``scenario`` (``duration`` s, None = as
    shipped), the sources, then -- with a C compiler and make -- ``make test`` and the cost
    measurement (``bench_calls`` calls; 0 skips it) for the README. ``px4``: also the PX4
    offboard adapter (:mod:`ioext_pin.export.px4_target`, its vectors from a PX4 flight of
    ``scenario``). Returns a JSON-ready summary.

    Raises :class:`ConfigError` (unwritable directory) and :class:`SimulationError` (the
    library's own test fails).
    """
    directory = Path(directory)
    _writable(directory)
    vectors = reference_vectors(law, scenario_replay(law, scenario, duration))
    extra: dict[str, str] = {}
    px4_summary: dict[str, object] = {}
    if px4 is not None:
        try:
            extra, px4_summary = px4_files(law, directory, _values(law, platform, vectors),
                                           platform, px4, scenario, duration)
        except OSError as exc:
            raise _cannot_write(directory, exc) from None
    files = write_library(law, directory, vectors, platform, extra)
    if px4 is not None:
        files += [str(f) for f in px4_summary.pop("px4_files", PX4_FILES)]  # type: ignore[attr-defined]
    summary: dict[str, Any] = {
        "directory": str(directory), "files": files, "records": len(vectors.status),
        "error_records": int((vectors.status != 0).sum()), "vectors_source": vectors.inputs.source,
        "layout": law.to_dict(), "operations": operation_counts(law.function),
        "test": None, "cost": None, **px4_summary}
    built = find_compiler() is not None and shutil.which("make") is not None
    if built:               # the Makefile just written; no build product left from before
        make(directory, "clean")
        summary["test"] = make(directory, "test").strip()
        build_shared(directory)          # the library the ctypes binding loads (never builds)
    cost = None
    if built and bench_calls:
        clock = clock_hz()
        cost = {"bench": run_bench(directory, bench_calls), "operations": summary["operations"],
                "cpu": cpu_model(),
                "clock_ghz": clock / 1e9 if clock else None,
                "flop_bound_ns": flop_bound_ns(summary["operations"]["flops"], clock),
                "sz_w": law.function.sz_w(), "load_average": os.getloadavg()[0]}
        summary["cost"] = cost
    write_readme(law, directory, vectors, platform, cost, extra)
    return summary
