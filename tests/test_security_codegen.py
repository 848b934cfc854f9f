"""Issue 23, the code-execution part: probes an attacker would try with files a user is handed.

Each test is a probe that ran code (or would have) before the fix:

- injection: payloads in every string of a platform file (its name, its rotors' names, its
  path) reaching the generated C, the README and the terminal of ``ioext export --verify``;
- the compile cache: a planted library with a rewritten sidecar in a cache another user owns
  or may write, a linked or group-writable entry, a world-writable cache folder; an entry that
  matches its checksum but does not load heals; Ctrl-C during a cold compile;
- the closed forms' cache: an ``eval`` payload is never run;
- ``controller_library``: a scenario never builds a folder's Makefile, a loaded library is
  named on stderr and must carry the law's digest, and the folder resolves against the
  scenario file's folder.

The planted libraries touch a marker file from an ELF constructor: the marker proves the code
ran. The tests that hand a file to another user need root (``chown``) and skip otherwise.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from _c_headers import header_code
from _processes import cmdline, live_pids, wait_for
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ioext_pin import escape
from ioext_pin.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
CC = shutil.which("gcc") or shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None or shutil.which("make") is None,
                              reason="no C compiler or make")
needs_root = pytest.mark.skipif(os.geteuid() != 0, reason="chown to another user needs root")
OTHER_UID = 54321

#: the payload of the issue: closes the comment, defines a constructor (guarded: the header is
#: included twice by one test program), opens a comment again
C_PAYLOAD = ('Q */\n#ifndef PWN1\n#define PWN1\nextern int system(const char *); '
             '__attribute__((constructor)) static void x(void){system("touch PWNED");}\n'
             '#endif\n/* ')
INJECTIONS = [
    C_PAYLOAD,
    'line one\n#include "/etc/passwd"\n#define IOEXT_OK 7',
    "\x1b[31mred\x1b[0m \x1b]0;title\x07 \u202egnp.exe",
    "trigraph ??/\n back\\slash \"quote\" `tick` | pipe <script>alert(1)</script>",
    "$(touch PWNED) `touch PWNED`; touch PWNED",
]


def _planted_library(target: Path, marker: Path) -> bytes:
    """Compile a shared library whose constructor creates ``marker``; its bytes."""
    source = target.with_suffix(".planted.c")
    source.write_text(textwrap.dedent(f"""\
        #include <stdio.h>
        __attribute__((constructor)) static void planted(void) {{
            FILE *f = fopen({json.dumps(str(marker))}, "w");
            if (f) fclose(f);
        }}
        int casadi_planted_symbol(void) {{ return 1; }}
        """))
    subprocess.run([CC, "-shared", "-fPIC", str(source), "-o", str(target)], check=True)
    source.unlink()
    return target.read_bytes()


def _write_sidecar(entry: Path) -> None:
    """The sidecar an attacker rewrites: SHA-256 and size of the planted entry."""
    content = entry.read_bytes()
    (entry.parent / (entry.name + ".sha256")).write_text(
        f"{hashlib.sha256(content).hexdigest()} {len(content)}\n")


# --- escaping (unit) -----------------------------------------------------------------------

@pytest.mark.parametrize("text", INJECTIONS)
def test_c_comment_cannot_end_nest_or_break_a_line(text):
    out = escape.c_comment(text)
    assert "*/" not in out and "/*" not in out and "??" not in out
    assert all(" " <= c <= "~" for c in out)


def test_identifiers_are_a_strict_pattern():
    assert escape.c_identifier("IOEXT_X_PX", "macro") == "IOEXT_X_PX"
    for bad in ("", "1X", "X Y", "X;system", "X\n", "É", "X-Y"):
        with pytest.raises(ConfigError, match="not a C identifier"):
            escape.c_identifier(bad, "macro")


def test_terminal_text_has_no_control_characters():
    out = escape.printable("a\x1b[2Jb\nc\x07\u202e\udcff")
    assert out == "a\\x1b[2Jb\\x0ac\\x07\\u202e\\udcff"


def test_markdown_code_span_is_not_broken_by_backticks():
    assert escape.markdown_code("a``b") == "```a``b```"
    assert escape.markdown_code("`x") == "`` `x ``"


@needs_cc
def test_c_string_literals_round_trip_through_the_compiler(tmp_path):
    """Each injection string as a C literal, printed by a compiled program: the same bytes."""
    texts = INJECTIONS + ["é ü \u4e2d", "\\", "??=??(??/"]
    body = "".join(f"    fwrite({escape.c_string(t)}, 1, {len(t.encode())}, stdout); "
                   f"putchar(0);\n" for t in texts)
    source = tmp_path / "literals.c"
    source.write_text(f"#include <stdio.h>\nint main(void) {{\n{body}    return 0;\n}}\n")
    subprocess.run([CC, "-std=c99", "-Wall", "-Werror", str(source), "-o",
                    str(tmp_path / "literals")], check=True)
    out = subprocess.run([str(tmp_path / "literals")], capture_output=True, check=True).stdout
    assert out.split(b"\0")[:-1] == [t.encode() for t in texts]


def test_a_slot_macro_that_is_not_an_identifier_is_refused():
    from ioext_pin.export.library import _defines
    from ioext_pin.export.outer_loop import Slot

    assert "#define IOEXT_X_PX" in _defines("IOEXT_X_", [Slot("px", "PX", "m", "x */ y")])
    with pytest.raises(ConfigError, match="not a C identifier"):
        _defines("IOEXT_X_", [Slot("px", "PX);system(1", "m", "")])


# --- injection through ioext export --------------------------------------------------------

def _hostile_platform(root: Path, name: str, rotor_name: str) -> Path:
    """The bundled Quad-IO in a folder whose path closes a C comment, with ``name`` and the
    auxiliary rotors' names replaced."""
    folder = root / "Q *" / ('\n#ifndef PWN2\n#define PWN2\nextern int system(const char *); '
                             '__attribute__((constructor)) static void y(void){system("touch '
                             'PWNED");}\n#endif\n')
    folder = folder / "* \x1b[31m"
    folder.mkdir(parents=True)
    shutil.copy(REPO / "urdf" / "quad_io.urdf", folder / "quad_io.urdf")
    text = (REPO / "urdf" / "quad_io.toml").read_text()
    text = text.replace('name = "Quad-IO"', f"name = {json.dumps(name)}")
    text = text.replace('frame = "aux_x"', f'frame = "aux_x"\nname = {json.dumps(rotor_name)}')
    (folder / "quad_io.toml").write_text(text)
    return folder / "quad_io.toml"


@needs_cc
def test_export_verify_with_injection_payloads_runs_no_code(tmp_path, monkeypatch, capsys):
    """``ioext export --verify`` of a platform whose name, rotor name and path carry C
    payloads (and newlines, directives, terminal escapes): exit 0 (the sources compile and pass
    their test), no PWNED anywhere, the payloads show only inside comments, no raw escape
    reaches the terminal. (One export: the fuzz test below varies the strings.)"""
    from ioext_pin.cli import main

    payload = "".join(INJECTIONS)
    platform = _hostile_platform(tmp_path, payload, INJECTIONS[2] + INJECTIONS[4])
    out = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    code = main(["export", str(platform), "--out", str(out), "--duration", "0.2",
                 "--bench-calls", "0", "--samples", "50", "--verify"])
    stdout, stderr = capsys.readouterr()
    assert code == 0, stderr
    assert not list(tmp_path.rglob("PWNED")), "the payload ran"
    header = (out / "ioext.h").read_text()
    assert "__attribute__((constructor))" in header          # shown, as text in a comment
    for source in ("ioext.h", "ioext.c", "Makefile", "CMakeLists.txt"):
        text = (out / source).read_text()
        assert "\x1b" not in text and "\u202e" not in text
    stripped = subprocess.run([CC, "-fpreprocessed", "-dD", "-E", "-P", str(out / "ioext.h")],
                              capture_output=True, text=True, check=True).stdout
    assert "constructor" not in stripped and "system" not in stripped   # only in comments
    assert "passwd" not in stripped
    readme = (out / "README.md").read_text()
    assert "<script>" not in readme and "\x1b" not in readme
    assert "\x1b" not in stdout + stderr and "\u202e" not in stdout + stderr
    assert (out / "libioext.so").is_file()


#: pieces of the injection strings of the fuzz test: comment and line syntax of C, the
#: preprocessor, trigraphs, quotes, shell and terminal escapes, and plain letters
_TOKENS = ["*/", "/*", "//", "*", "/", "??/", "??=", "?", "\\", "\n", "\r", "\t", "\x00",
           '"', "'", "`", "#define IOEXT_OK 9", "#include <stdio.h>", "int x;", "}", "{", ";",
           "$(", ")", "\x1b[31m", "\x1b]0;t\x07", "\u202e", "\u2028", "é", " ", "a", "Z9"]
_injections = st.lists(st.sampled_from(_TOKENS), max_size=12).map("".join)


@pytest.mark.xdist_group("security-export-once")   # one exported_once fixture
@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=_injections, label=_injections)
def test_fuzzed_strings_never_leave_the_comments_of_ioext_h(exported_once, plain_header, name,
                                                           label):
    """Hypothesis: any platform name and path drawn from an injection alphabet, rendered into
    ``ioext.h``: the header compiles and, comments removed, equals the header of a harmless
    name (so nothing of the string is code)."""
    from ioext_pin.export import library

    law, directory, vectors = exported_once
    original = law.problem.description
    try:
        object.__setattr__(law.problem, "description", name)
        text = library.render("ioext.h", library._values(law, label, vectors))
    finally:
        object.__setattr__(law.problem, "description", original)
    assert header_code(text, directory, "fuzzed.h") == plain_header


@pytest.fixture(scope="module")
def plain_header(exported_once):
    """``ioext.h`` of the exported platform's own name and a harmless path, as the compiler
    sees it (the fuzz test's reference: compiled once, not once per example)."""
    from ioext_pin.export import library

    law, directory, vectors = exported_once
    reference = library.render("ioext.h", library._values(law, "plain", vectors))
    return header_code(reference, directory, "fuzzed.h")



@pytest.fixture(scope="module")
def exported_once(tmp_path_factory):
    """One small export (sources, vectors, libioext.so) of the bundled platform."""
    if CC is None or shutil.which("make") is None:
        pytest.skip("no C compiler or make")
    from ioext_pin.export.gains import export_gains
    from ioext_pin.export.library import export_library
    from ioext_pin.export.outer_loop import outer_loop
    from ioext_pin.export.vectors import reference_vectors, scenario_replay
    from ioext_pin.platforms.quadrotor import load_problem

    problem = load_problem()
    law = outer_loop(problem, export_gains(problem, None, integral=True))
    directory = tmp_path_factory.mktemp("export")
    export_library(law, directory, "bundled", duration=0.2, bench_calls=0)
    return law, directory, reference_vectors(law, scenario_replay(law, "scenario1", 0.2))


def test_error_lines_never_print_control_characters(capsys):
    from ioext_pin.cli import main

    code = main(["export", "/nonexistent/\x1b[2J\x1b]0;owned\x07platform.toml"])
    err = capsys.readouterr().err
    assert code == 2 and "\x1b" not in err and "\x07" not in err and "\\x1b" in err


# --- the compile cache ---------------------------------------------------------------------

_COMPILE = textwrap.dedent("""\
    import sys, warnings
    import casadi as ca
    from ioext_pin import codegen
    x = ca.SX.sym("x", 3)
    fn = ca.Function("Msecurity", [x], [ca.sin(x) * 2 + x[0]])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        compiled = codegen.compile_function(fn, opt_level=0)
    ok = (compiled.is_a("External")
          and float(ca.norm_inf(compiled([1, 2, 3]) - fn([1, 2, 3]))) < 1e-12)
    print("ok" if ok else "wrong", len(caught))
    for w in caught:
        print("warning:", w.message, file=sys.stderr)
    """)


def _compile_in_child(cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "IOEXT_CACHE": str(cache)}
    return subprocess.run([sys.executable, "-c", _COMPILE], capture_output=True, text=True,
                          env=env, timeout=120)


@pytest.fixture
def planted_cache(tmp_path):
    """A cache holding the built entry of the child's function, then replaced by a planted
    library with a matching sidecar: (cache folder, entry, marker)."""
    if CC is None:
        pytest.skip("no C compiler")
    cache = tmp_path / "cache"
    first = _compile_in_child(cache)
    assert first.stdout.split() == ["ok", "0"], first.stderr
    [entry] = cache.glob("Msecurity_*.so")
    marker = tmp_path / "PLANTED-RAN"
    _planted_library(entry, marker)
    _write_sidecar(entry)
    return cache, entry, marker


def test_the_planted_probe_runs_when_the_cache_is_ours(planted_cache):
    """The probe itself works: in a cache only this user may write, a planted entry with a
    rewritten sidecar does run (against this user nothing can be done: module docstring of
    ioext_pin.codegen), then heals (it has no CasADi function: rebuilt, replaced)."""
    cache, entry, marker = planted_cache
    result = _compile_in_child(cache)
    assert marker.exists()
    assert result.stdout.split()[0] == "ok", result.stderr


@needs_root
def test_a_planted_entry_in_a_cache_of_another_user_is_not_loaded(planted_cache):
    cache, entry, marker = planted_cache
    os.chown(cache, OTHER_UID, OTHER_UID)
    result = _compile_in_child(cache)
    assert not marker.exists(), "the planted library ran"
    assert result.stdout.split() == ["ok", "1"], result.stderr
    assert f"owned by uid {OTHER_UID}" in result.stderr and "temporary cache" in result.stderr


def test_a_planted_entry_in_a_world_writable_cache_is_not_loaded(planted_cache):
    cache, entry, marker = planted_cache
    cache.chmod(0o777)
    result = _compile_in_child(cache)
    assert not marker.exists(), "the planted library ran"
    assert result.stdout.split() == ["ok", "1"], result.stderr
    assert "writable by other users" in result.stderr


def test_a_cache_inside_a_folder_others_may_change_is_not_used(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)                       # no sticky bit: others may rename our cache
    from ioext_pin import codegen

    (shared / "cache").mkdir(mode=0o700)
    assert "writable by other users" in codegen.untrusted_reason(shared / "cache")
    shared.chmod(0o1777)                      # sticky, like /tmp: only we may rename it
    assert codegen.untrusted_reason(shared / "cache") is None


@pytest.mark.parametrize("how", ["group-writable", "link",
                                 pytest.param("foreign", marks=needs_root)])
def test_a_planted_entry_that_is_not_a_private_file_is_rebuilt_not_loaded(planted_cache, how):
    cache, entry, marker = planted_cache
    if how == "group-writable":
        entry.chmod(0o775)
    elif how == "foreign":
        os.chown(entry, OTHER_UID, OTHER_UID)
    else:
        elsewhere = cache.parent / "elsewhere.so"
        entry.rename(elsewhere)
        entry.symlink_to(elsewhere)
        _write_sidecar(entry)
    result = _compile_in_child(cache)
    assert not marker.exists(), "the planted library ran"
    assert result.stdout.split() == ["ok", "0"], result.stderr
    info = os.lstat(entry)
    assert stat.S_ISREG(info.st_mode) and info.st_uid == os.geteuid()
    assert not info.st_mode & 0o022


def test_a_new_cache_is_created_private(tmp_path, monkeypatch):
    from ioext_pin import codegen

    monkeypatch.setenv("IOEXT_CACHE", str(tmp_path / "new" / "cache"))
    folder = codegen.cache_directory()
    assert folder == tmp_path / "new" / "cache"
    assert stat.S_IMODE(folder.stat().st_mode) & 0o077 == 0


def test_data_files_of_the_cache_are_read_only_from_private_files(fresh_cache_dir):
    from ioext_pin import codegen

    codegen.write_cache_file("probe.json", b"{}")
    assert codegen.read_cache_file("probe.json") == b"{}"
    assert stat.S_IMODE((fresh_cache_dir / "probe.json").stat().st_mode) == 0o600
    (fresh_cache_dir / "probe.json").chmod(0o666)
    assert codegen.read_cache_file("probe.json") is None
    (fresh_cache_dir / "probe.json").unlink()
    (fresh_cache_dir / "probe.json").symlink_to("/etc/hostname")
    assert codegen.read_cache_file("probe.json") is None


@pytest.fixture
def fresh_cache_dir(tmp_path, monkeypatch):
    from ioext_pin import codegen

    folder = tmp_path / "cache"
    monkeypatch.setenv("IOEXT_CACHE", str(folder))
    monkeypatch.setattr(codegen, "_private_cache", None)
    codegen.cache_directory()
    return folder


_BATCH = textwrap.dedent("""\
    import warnings
    import casadi as ca
    import numpy as np
    from ioext_pin.gamma import batch
    warnings.simplefilter("error")
    x = ca.SX.sym("x", 4)
    fn = ca.Function("Mheal", [x], [ca.vertcat(ca.horzcat(x[0], ca.sin(x[1])),
                                               ca.horzcat(x[2] * x[3], 1 + x[0] ** 2))])
    kernel = batch.batch_kernel(fn)
    X = np.random.default_rng(1).uniform(-1, 1, (5, 4))
    want = np.stack([np.array(fn(row)) for row in X])
    print(kernel.compiled, float(np.max(np.abs(kernel.evaluate(X) - want))))
    """)


@needs_cc
def test_a_batch_kernel_entry_that_passes_its_checksum_but_does_not_load_heals(tmp_path):
    """A verified entry that is not a library (ioext map used to fail on it until the cache
    was deleted): discarded, rebuilt once, loaded (in a new process, as a second run)."""
    env = {**os.environ, "IOEXT_CACHE": str(tmp_path / "cache")}

    def run() -> list[str]:
        child = subprocess.run([sys.executable, "-c", _BATCH], capture_output=True, text=True,
                               env=env, timeout=300)
        assert child.returncode == 0, child.stderr
        return child.stdout.split()

    assert run()[0] == "True"
    [entry] = (tmp_path / "cache").glob("ioext_batch_*.so")
    entry.unlink()
    entry.write_bytes(b"not a shared library" * 100)
    entry.chmod(0o700)
    _write_sidecar(entry)
    compiled, error = run()
    assert compiled == "True" and float(error) < 1e-13
    assert entry.read_bytes()[:4] == b"\x7fELF"


_SLOW_COMPILE = textwrap.dedent("""\
    import sys
    import casadi as ca
    from ioext_pin import codegen
    libraries = []
    for k in range(2):
        x = ca.SX.sym("x", 40)
        e = x
        for i in range(400):
            e = ca.sin(e * (1.0 + i * 1e-3 + k) + ca.cos(e[::-1]))
        libraries.append(codegen.Library((ca.Function(f"Mslow{k}", [x], [e]),), 3))
    print("compiling", flush=True)
    codegen.compile_libraries(libraries, jobs=2)
    print("finished", flush=True)
    """)


@needs_cc
def test_ctrl_c_during_a_cold_compile_ends_within_a_second(tmp_path):
    """Two libraries compiled by two worker threads: SIGINT ends the process within ~1 s and
    no compiler is left running (each runs in its own process group, killed)."""
    env = {**os.environ, "IOEXT_CACHE": str(tmp_path / "cache")}
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_COMPILE], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert proc.stdout.readline().strip() == "compiling"
        busy = wait_for(lambda: _compilers(tmp_path), 60, "the two compilers running")
        assert len(busy) >= 2, busy             # the compilers are busy
        assert not list((tmp_path / "cache").glob("*.so")), "compiled too fast to interrupt"
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        stopped = time.monotonic() - sent
    finally:
        proc.kill()
    err = proc.stderr.read()
    assert proc.returncode != 0 and "KeyboardInterrupt" in err
    assert stopped < 1.5, stopped
    with contextlib.suppress(AssertionError):          # the killed compilers are reaped
        wait_for(lambda: not _running_in(tmp_path), 1.0, "no compiler left running")
    left = _running_in(tmp_path)
    assert left == [], [cmdline(p) for p in left]


def _running_in(folder: Path) -> list[int]:
    """The live processes naming ``folder`` on their command line (the compilers do)."""
    return [p for p in live_pids() if str(folder) in cmdline(p)]


def _compilers(folder: Path) -> list[int]:
    """The compilers proper (gcc's ``cc1``, ``clang -cc1``) compiling sources under ``folder``;
    empty until two run (one per library)."""
    found = [p for p in _running_in(folder) if "cc1" in cmdline(p)]
    return found if len(found) >= 2 else []


# --- the closed forms' cache ---------------------------------------------------------------

def test_an_eval_payload_in_a_cached_closed_form_is_not_run(fresh_cache_dir, tmp_path):
    """The cached summary's expressions rewritten into code (what ``eval`` with numpy in its
    namespace ran): nothing runs, the summary is derived again and evaluates correctly."""
    from ioext_pin.gamma import closed_form_summary as cf
    from ioext_pin.platforms.model import bundled_platform, load_platform
    from ioext_pin.platforms.quadrotor import STATE_NAMES

    platform = load_platform(bundled_platform())
    data = cf.summary(platform)
    [path] = fresh_cache_dir.glob("closed_form_*.json")
    marker = tmp_path / "EVAL-RAN"
    payload = (f"(numpy.testing._private.utils.os.system('touch {marker}') or "
               f"numpy.f2py.os.system('touch {marker}') or 1.0)")
    planted = dict(data)
    expressions = data.get("trees") or data["numpy"]      # "numpy": the code eval'ed before
    planted["numpy"] = {k: payload for k in expressions}
    planted["trees"] = {k: payload for k in expressions}
    path.write_text(json.dumps(planted))
    again = cf.summary(platform)
    values = {n: np.asarray(0.1) for n in STATE_NAMES} | {"f3": np.asarray(20.0)}
    got = cf.evaluate(again, again["det_gamma"], values)
    assert not marker.exists(), "the payload ran"
    assert float(got) == pytest.approx(1 / (20.0 ** 2 * np.cos(0.1)), rel=1e-12)
    assert json.loads(path.read_text())["trees"] == data["trees"]      # replaced


@pytest.mark.parametrize("tree", [
    ["call", ["sym", "phi"]], ["sym", "__import__"], ["int", True], ["rat", 1, 0],
    ["float", float("nan")], ["cos"], ["pow", ["sym", "phi"]], "phi", [], [["sym", "phi"]],
    ["add", {"sym": "phi"}]])
def test_malformed_trees_are_refused(tree):
    from ioext_pin.gamma import closed_form_summary as cf
    from ioext_pin.platforms.quadrotor import STATE_NAMES

    with pytest.raises(ValueError):
        cf.evaluate_tree(tree, {n: np.ones(1) for n in STATE_NAMES})


# --- controller_library ----------------------------------------------------------------------

@pytest.mark.xdist_group("security-export-once")   # one exported_once fixture
def test_simulate_never_builds_a_controller_library(exported_once, tmp_path, capsys):
    """A folder with the export's files but no libioext.so and a Makefile whose ``shared``
    target runs a command: ``simulate`` refuses it in one line and runs nothing."""
    from ioext_pin.cli import main

    law, directory, _ = exported_once
    folder = tmp_path / "lib"
    shutil.copytree(directory, folder)
    (folder / "libioext.so").unlink()
    marker = tmp_path / "MAKE-RAN"
    (folder / "Makefile").write_text(f"shared:\n\ttouch {marker}\n\tcp {directory}/libioext.so .\n")
    (folder / "GNUmakefile").write_text(f"shared:\n\ttouch {marker}\n")
    code = main(["simulate", "scenario1", "--set", "duration=0.01", "--set", "integral=true",
                 "--set", "integral_outputs=all", "--set", f"controller_library={folder}"])
    err = capsys.readouterr().err
    assert not marker.exists(), "simulate ran the folder's Makefile"
    assert code == 2 and "libioext.so does not exist" in err and "make -C" in err


@pytest.mark.xdist_group("security-export-once")   # one exported_once fixture
def test_a_loaded_library_is_named_on_stderr_and_must_carry_the_law_digest(exported_once,
                                                                          tmp_path, capsys):
    from ioext_pin.export.build import make
    from ioext_pin.export.sil import LibraryController, _announced

    law, directory, _ = exported_once
    _announced.clear()
    LibraryController(directory)
    assert f"loading the exported library {directory / 'libioext.so'}" in capsys.readouterr().err
    other = tmp_path / "other"
    shutil.copytree(directory, other)
    header = (other / "ioext.h").read_text()
    digest = json.loads((other / "layout.json").read_text())["function_digest"]
    (other / "ioext.h").write_text(header.replace(digest, "0" * 24))
    make(other, "clean")
    make(other, "shared")
    with pytest.raises(ConfigError, match="built for another law"):
        LibraryController(other)


@pytest.mark.parametrize("how", ["group-writable", "world-writable folder", "link", "stale",
                                 pytest.param("foreign", marks=needs_root)])
def test_a_library_others_could_have_replaced_is_not_loaded(exported_once, tmp_path, how):
    """A planted libioext.so (its constructor touches a marker) that is a link, another
    user's, writable by others, in a folder others may write, or older than its sources: a
    one-line refusal before loading."""
    from ioext_pin.export.sil import LibraryController

    law, directory, _ = exported_once
    folder = tmp_path / "lib"
    shutil.copytree(directory, folder)
    marker = tmp_path / "LOADED"
    library = folder / "libioext.so"
    _planted_library(library, marker)
    if how == "group-writable":
        library.chmod(0o775)
    elif how == "world-writable folder":
        folder.chmod(0o777)
    elif how == "foreign":
        os.chown(library, OTHER_UID, OTHER_UID)
    elif how == "stale":
        os.utime(library, (time.time() - 3600, time.time() - 3600))
    else:
        library.rename(tmp_path / "elsewhere.so")
        library.symlink_to(tmp_path / "elsewhere.so")
    with pytest.raises(ConfigError, match="refusing to load|older than its sources"):
        LibraryController(folder)
    assert not marker.exists(), "the library was loaded"


def test_controller_library_resolves_against_the_scenario_files_folder(tmp_path, monkeypatch):
    from ioext_pin.sim import load_scenario

    folder = tmp_path / "scenarios"
    folder.mkdir()
    text = (REPO / "ioext_pin" / "data" / "scenario1.toml").read_text()
    (folder / "s.toml").write_text(f'controller_library = "lib"\n{text}')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert load_scenario(folder / "s.toml").library_path == folder / "lib"
    assert load_scenario("scenario1", ["controller_library=lib"]).library_path == elsewhere / "lib"
