"""A fuzz suite of file contents: mutated bundled platform, scenario and envelope files.

Each case takes a bundled file, applies one to three line mutations drawn by hypothesis (a line
deleted, a key misspelt, a value replaced by a wrong type, NaN/inf, a huge number, a string or
an injection payload (C, shell, HTML, terminal escapes: ``test_security_codegen.INJECTIONS``),
garbage bytes inserted) and runs the CLI in-process on it with the checks of
:func:`test_fuzz_cli.run_cli` (exit code in {0, 1, 2}, at most one error line, no traceback,
strict JSON on stdout, nothing written outside ``--out``). Same fixed derandomized profile; the
number of cases run is printed at the end and stored in pytest's cache under
``ioext-pin/file-fuzz``.
"""

from __future__ import annotations

import json
import re
import shutil
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_fuzz_cli import fuzz, report_counts, run_cli
from test_security_codegen import INJECTIONS

REPO = Path(__file__).resolve().parents[1]
PLATFORM = REPO / "urdf" / "quad_io.toml"
SCENARIO = REPO / "ioext_pin" / "data" / "scenario1.toml"
ENVELOPE = REPO / "ioext_pin" / "data" / "quad_io_envelope.toml"

FILE_CASES: Counter[str] = Counter()

_KEY_LINE = re.compile(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*)(\s*=\s*)(.*)$")
values = st.sampled_from([
    "nan", "inf", "-inf", "1e308", "-1e308", "0", "-1", "1e-320", "\"9.81\"", "\"z\"", "true",
    "[]", "[1, 2]", "[nan, 0, 1]", "{ a = 1 }", "\"../../escaped\"", "\"/tmp/abs\"", "12345678901",
    "[[1]]", "\"\"", "\"tip\""] + [json.dumps(text) for text in INJECTIONS])
garbage = st.binary(min_size=1, max_size=8)


@st.composite
def mutated_text(draw, text: str) -> bytes:
    """``text`` with one to three line mutations."""
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        keyed = [i for i, line in enumerate(lines) if _KEY_LINE.match(line)]
        kind = draw(st.sampled_from(["delete", "misspell", "value", "value", "garbage"]))
        if kind == "garbage" or not keyed:
            i = draw(st.integers(0, len(lines)))
            lines.insert(i, draw(garbage).decode("latin-1"))
            continue
        i = draw(st.sampled_from(keyed))
        indent, key, eq, _ = _KEY_LINE.match(lines[i]).groups()
        if kind == "delete":
            del lines[i]
        elif kind == "misspell":
            j = draw(st.integers(0, len(key)))
            lines[i] = f"{indent}{key[:j]}{draw(st.sampled_from('xsy_'))}{key[j:]}{eq}" \
                       + _KEY_LINE.match(lines[i]).group(4)
        else:
            lines[i] = f"{indent}{key}{eq}{draw(values)}"
    text = "\n".join(lines) + "\n"
    # garbage lines were decoded as latin-1: write them back as those raw bytes
    return text.encode("latin-1", errors="replace") if all(ord(c) < 256 for c in text) \
        else text.encode("utf-8")


@pytest.fixture(scope="module", autouse=True)
def report_case_count(request):
    yield
    report_counts(request, "file fuzz", "ioext-pin/file-fuzz", FILE_CASES)


def _case(tmp_path_factory, name: str, data: bytes, *companions: Path) -> Path:
    folder = tmp_path_factory.mktemp("input", numbered=True)
    for companion in companions:
        shutil.copy(companion, folder / companion.name)
    path = folder / name
    path.write_bytes(data)
    return path


def _run(kind: str, argv: list[str], capsys, tmp_path_factory) -> None:
    FILE_CASES[kind] += 1
    run_cli(argv, capsys, tmp_path_factory, kind)


@fuzz(120)
@given(data=mutated_text(PLATFORM.read_text()))
def test_fuzz_platform_file(data, capsys, tmp_path_factory):
    path = _case(tmp_path_factory, "quad_io.toml", data, REPO / "urdf" / "quad_io.urdf")
    _run("file:platform", ["platform", str(path), "--json"], capsys, tmp_path_factory)


@pytest.mark.slow
@fuzz(80)
@given(data=mutated_text(ENVELOPE.read_text()))
def test_fuzz_envelope_file(data, capsys, tmp_path_factory):
    path = _case(tmp_path_factory, "envelope.toml", data)
    _run("file:envelope", ["check", "--envelope", str(path), "--samples", "20", "--json"],
         capsys, tmp_path_factory)


@pytest.mark.slow
@fuzz(60)
@given(data=mutated_text(SCENARIO.read_text()))
def test_fuzz_scenario_file(data, capsys, tmp_path_factory):
    """Short runs (the appended ``--set`` keep each case cheap; the file's keys stay fuzzed)."""
    path = _case(tmp_path_factory, "scenario.toml", data)
    _run("file:scenario", ["simulate", str(path), "--set", "duration=0.02", "--set",
                           "backend=pinocchio", "--json", "--out", "{out}"],
         capsys, tmp_path_factory)
