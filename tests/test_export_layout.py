"""The exported ``ioext.h`` layout against the problem: every ``IOEXT_X_*``, ``IOEXT_YD_*``,
``IOEXT_REF_*`` and ``IOEXT_U2_*`` index parsed from the header and compared with the index the
problem's own names and relative degrees give, then a C program that fills ``x`` and ``yd``
through the macros only (by name), calls ``ioext_step`` as ``ioext_example.c`` does and prints
``refs`` and ``u2`` through the macros, compared by name with the in-process law."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest

from ioext_pin.export.controller import InProcessController
from ioext_pin.export.gains import export_gains
from ioext_pin.export.library import export_library
from ioext_pin.export.outer_loop import outer_loop
from ioext_pin.platforms.quadrotor import load_problem

needs_cc = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                              reason="no C compiler or make")


def _upper(name: str) -> str:
    return re.sub(r"[^0-9A-Za-z]+", "_", name).strip("_").upper()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    problem = load_problem()
    law = outer_loop(problem, export_gains(problem, None, integral=False))
    directory = tmp_path_factory.mktemp("layout")
    export_library(law, directory, "bundled", duration=0.2, bench_calls=0)
    return problem, law, directory


def _header_macros(text: str, prefix: str) -> dict[str, int]:
    found = dict(re.findall(rf"#define\s+IOEXT_{prefix}_(\w+)\s+(\d+)\b", text))
    return {k: int(v) for k, v in found.items()}


def _expected(problem) -> dict[str, dict[str, int]]:
    """The layouts from the problem's names: the state in ``state_names`` order; ``yd``
    output-major with orders 0..r_i (r the relative degree); ``refs`` the primary outputs with
    orders 0..rho1_j; ``u2`` the inputs after the primary ones."""
    rho = problem.defined_relative_degree()
    yd = [f"{_upper(n)}_{k}" for n, r in zip(problem.output_names, rho) for k in range(r + 1)]
    refs = [f"{_upper(n)}_{k}" for n, r in zip(problem.output_names[:problem.p1], problem.rho1)
            for k in range(r + 1)]
    return {"X": {_upper(n): i for i, n in enumerate(problem.state_names)},
            "YD": {n: i for i, n in enumerate(yd)}, "REF": {n: i for i, n in enumerate(refs)},
            "U2": {_upper(n): i for i, n in enumerate(problem.input_names[problem.p1:])}}


@pytest.mark.xdist_group("layout-export")   # one exported fixture
def test_every_header_index_is_the_problems(exported) -> None:
    problem, _, directory = exported
    header = (directory / "ioext.h").read_text()
    expected = _expected(problem)
    for prefix, layout in expected.items():
        assert _header_macros(header, prefix) == layout, prefix
    sizes = dict(re.findall(r"#define\s+IOEXT_N_(X|YD|REFS|U2)\s+(\d+)", header))
    assert {k: int(v) for k, v in sizes.items()} == {
        "X": problem.n, "YD": len(expected["YD"]), "REFS": len(expected["REF"]),
        "U2": len(expected["U2"])}


@needs_cc
@pytest.mark.xdist_group("layout-export")   # one exported fixture
def test_a_program_written_against_the_macros_gets_the_laws_command(exported, tmp_path) -> None:
    problem, law, directory = exported
    layout = _expected(problem)
    rng = np.random.default_rng(7)
    x = {name: 0.0 for name in layout["X"]}
    x.update(VX=0.4, VY=-0.3, VZ=0.2, PHI=0.05, THETA=-0.04, PSI=0.3, WX=0.1, WY=-0.2, WZ=0.05,
             F3=problem.weight * 1.05, DF3=0.3, F1=0.2, DF1=-0.1, F2=-0.3, DF2=0.05, PZ=10.0)
    yd = {name: float(v) for name, v in zip(layout["YD"], rng.normal(size=len(layout["YD"])))}
    lines = ['#include <stdio.h>', '#include "ioext.h"', "int main(void) {",
             "    static ioext_ctx ctx;",
             "    double x[IOEXT_N_X] = {0}, yd[IOEXT_N_YD] = {0};",
             "    double refs[IOEXT_N_REFS], u2[IOEXT_N_U2];", "    int status;"]
    lines += [f"    x[IOEXT_X_{n}] = {v!r};" for n, v in x.items()]
    lines += [f"    yd[IOEXT_YD_{n}] = {v!r};" for n, v in yd.items()]
    lines += ["    ioext_init(&ctx);",
              "    status = ioext_step(&ctx, 0.0, x, yd, 1e-3, refs, u2);",
              '    printf("status %d\\n", status);']
    lines += [f'    printf("REF_{n} %.17g\\n", refs[IOEXT_REF_{n}]);' for n in layout["REF"]]
    lines += [f'    printf("U2_{n} %.17g\\n", u2[IOEXT_U2_{n}]);' for n in layout["U2"]]
    lines += ["    return status;", "}"]
    source = tmp_path / "by_name.c"
    source.write_text("\n".join(lines) + "\n")
    exe = tmp_path / "by_name"
    subprocess.run(["cc", "-std=c99", "-O2", f"-I{directory}", str(source),
                    str(directory / "libioext.a"), "-lm", "-o", str(exe)], check=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True, check=True)
    got = {k: float(v) for k, v in (line.split() for line in proc.stdout.splitlines())}
    assert got.pop("status") == 0
    # the in-process law, its vectors filled from the problem's own names
    state = np.array([x[_upper(n)] for n in problem.state_names])
    desired = np.array([yd[n] for n in layout["YD"]])
    want = InProcessController(law).step(0.0, state, desired, 1e-3)
    assert want.status == 0
    for name, i in layout["REF"].items():
        assert got[f"REF_{name}"] == pytest.approx(want.refs[i], rel=1e-12, abs=1e-12), name
    for name, i in layout["U2"].items():
        assert got[f"U2_{name}"] == pytest.approx(want.u2[i], rel=1e-12, abs=1e-12), name
    # the values differ from slot to slot: a shifted index cannot go unnoticed
    assert len(set(np.round(want.refs, 12))) == len(want.refs)
