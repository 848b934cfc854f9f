"""The ``ioext`` entry point: discovery of sub-commands, one-line usage errors, exit codes."""

import os
import subprocess
import sys

import pytest

from ioext_pin.cli import build_parser, main

COMMANDS = {"check", "demo", "export", "identify", "log", "map", "platform", "play", "report",
            "simulate", "verify"}


def test_every_command_is_registered(capsys):
    assert main(["--help"]) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in COMMANDS)
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) == COMMANDS


@pytest.mark.parametrize("argv, needle", [
    (["nope"], "invalid choice: 'nope'"),
    (["check", "--samples", "0"], "--samples: must be >= 1, got 0"),
    (["check", "--seed", "-3"], "--seed: must be >= 0, got -3"),
    (["simulate", "scenario1", "--mc", "x"], "expected an integer, got 'x'"),
    (["map", "--metric", "bogus"], "--metric: invalid choice"),
])
def test_usage_errors_are_one_line_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("ioext: error:") and needle in err
    assert err.count("\n") == 1 and "usage:" not in err


def test_version(capsys):
    from ioext_pin import __version__
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"ioext-pin {__version__}\n"


def test_help_documents_every_exit_code(capsys):
    assert main(["--help"]) == 0
    epilog = capsys.readouterr().out.split("exit codes:")[1]
    for code in ("0", "1", "2", "3", "130", "141"):
        assert f"\n  {code} " in epilog


# --- values that start with "-" ------------------------------------------------------------


def _synthetic_parser():
    from ioext_pin.cli import _Parser
    parser = _Parser(prog="ioext synthetic")
    parser.add_argument("file", nargs="?")
    parser.add_argument("--span")
    parser.add_argument("--gain", type=float)
    parser.add_argument("--tag", action="append", default=[])
    parser.add_argument("--flag", action="store_true")
    return parser


@pytest.mark.parametrize("argv, expected", [
    (["--span", "-0.3:0.3"], {"span": "-0.3:0.3"}),
    (["--span=-0.3:0.3"], {"span": "-0.3:0.3"}),
    (["--span", "-pi:pi", "f.toml"], {"span": "-pi:pi", "file": "f.toml"}),
    (["--sp", "-1:-0.5"], {"span": "-1:-0.5"}),                  # an abbreviation
    (["--gain", "-2.5e-3"], {"gain": -2.5e-3}),
    (["--gain", "-inf"], {"gain": float("-inf")}),
    (["--tag", "-a", "--tag", "-b", "--flag"], {"tag": ["-a", "-b"], "flag": True}),
    (["--", "-file"], {"file": "-file"}),
])
def test_single_value_options_take_values_that_start_with_a_dash(argv, expected):
    args = vars(_synthetic_parser().parse_args(argv))
    assert {k: args[k] for k in expected} == expected


@pytest.mark.parametrize("argv, needle", [
    (["--span"], "argument --span: expected one argument"),
    (["--span", "--flag"], "argument --span: expected one argument"),
    (["--span", "--gain", "-1"], "argument --span: expected one argument"),
    (["--bogus", "-1"], "unrecognized arguments: --bogus"),
])
def test_missing_values_are_still_usage_errors(argv, needle, capsys):
    with pytest.raises(SystemExit) as info:
        _synthetic_parser().parse_args(argv)
    assert info.value.code == 2 and needle in capsys.readouterr().err


def test_map_takes_negative_ranges_and_repeated_fix_without_swallowing_the_platform():
    args = build_parser().parse_args(["map", "--x", "phi", "--y", "theta", "--range-x",
                                      "-0.3:0.3", "--range-y=-0.2:-0.1", "--fix", "f3=-1",
                                      "--fix", "psi=0.5", "my.toml"])
    assert (args.range_x, args.range_y) == ("-0.3:0.3", "-0.2:-0.1")
    assert args.fix == ["f3=-1", "psi=0.5"] and args.platform == "my.toml"


def test_a_negative_integer_reaches_its_own_check(capsys):
    assert main(["map", "--res", "-3"]) == 2
    assert "--res: must be >= 2, got -3" in capsys.readouterr().err


# --- OS errors, broken pipes ----------------------------------------------------------------


def _failing_platform_command(monkeypatch, exc):
    from ioext_pin.commands import platform

    def run(args):
        raise exc
    monkeypatch.setattr(platform, "run", run)


@pytest.mark.parametrize("exc_type, errno_, text", [
    (PermissionError, 13, "permission denied"),
    (IsADirectoryError, 21, "is a directory"),
    (NotADirectoryError, 20, "not a directory"),
    (FileExistsError, 17, "file exists"),
])
def test_os_errors_on_a_path_the_user_named_are_bad_input(exc_type, errno_, text, tmp_path,
                                                          monkeypatch, capsys):
    user_file = tmp_path / "mine" / "p.toml"
    beside = tmp_path / "mine" / "p.urdf"        # read through the user's file
    _failing_platform_command(monkeypatch, exc_type(errno_, text.capitalize(), str(beside)))
    user_file.parent.mkdir()
    user_file.write_text("")
    assert main(["platform", str(user_file)]) == 2
    assert capsys.readouterr().err == f"ioext: error: {beside}: {text}\n"


def test_os_errors_elsewhere_stay_internal_errors(monkeypatch, capsys):
    _failing_platform_command(monkeypatch, PermissionError(13, "Permission denied",
                                                           "/usr/lib/not-the-users"))
    assert main(["platform", "p.toml"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("ioext: internal error: PermissionError") and err.count("\n") == 1


def test_a_file_that_is_not_utf8_is_named(tmp_path, monkeypatch, capsys):
    garbage = tmp_path / "scenario.toml"
    garbage.write_bytes(b"name = '\xff'\n")
    from ioext_pin.commands import platform
    monkeypatch.setattr(platform, "run", lambda args: garbage.read_text(encoding="utf-8"))
    assert main(["platform", str(garbage)]) == 2
    assert capsys.readouterr().err == (f"ioext: error: input file {garbage}: not UTF-8 text "
                                       "(invalid byte 0xff at offset 8)\n")


def test_a_closed_output_pipe_is_quiet():
    """`ioext platform | head -1` where the reader has gone: no message, the SIGPIPE code."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    proc = subprocess.run([sys.executable, "-m", "ioext_pin", "platform"], stdout=write_end,
                          stderr=subprocess.PIPE, text=True, timeout=120)
    os.close(write_end)
    assert (proc.returncode, proc.stderr) == (141, "")


def test_running_out_of_memory_is_bad_input_not_a_bug(monkeypatch, capsys):
    """The safety net behind the up-front estimates (ioext_pin.limits)."""
    _failing_platform_command(monkeypatch, MemoryError("Unable to allocate 74.5 GiB"))
    assert main(["platform"]) == 2
    assert capsys.readouterr().err == ("ioext: error: out of memory (Unable to allocate 74.5 GiB): "
                                       "ask for less (--res, --samples, --mc) or use a larger "
                                       "machine\n")


def test_shared_argument_types_and_output_options(capsys):
    from ioext_pin.cli import _Parser
    from ioext_pin.commands._args import add_output_arguments, finite_float
    parser = _Parser(prog="ioext synthetic")
    parser.add_argument("--speed", type=finite_float)
    add_output_arguments(parser)
    args = parser.parse_args(["--speed", "-1.5e-3"])
    assert (args.speed, args.out, args.force) == (-1.5e-3, None, False)   # a fresh folder
    assert parser.parse_args(["--out", "-dash-folder", "--force"]).out == "-dash-folder"
    for bad, needle in (("nan", "must be finite, got 'nan'"), ("-inf", "must be finite"),
                        ("x", "expected a number, got 'x'")):
        with pytest.raises(SystemExit):
            parser.parse_args(["--speed", bad])
        assert needle in capsys.readouterr().err


def test_an_empty_memory_error_still_says_what_happened(monkeypatch, capsys):
    _failing_platform_command(monkeypatch, MemoryError())
    assert main(["platform"]) == 2
    assert capsys.readouterr().err.startswith("ioext: error: out of memory (allocation failed)")


def test_the_regenerate_line_of_map_parses_back_to_the_same_arguments():
    from ioext_pin.commands.map import _argv
    argv = ["map", "p.toml", "--x", "phi", "--y", "theta", "--range-x", "-0.3:0.3", "--fix",
            "f3=20", "--fix", "psi=-0.1"]
    args = build_parser().parse_args(argv)
    again = build_parser().parse_args(["map", *_argv(args)])
    assert (again.platform, again.range_x, again.fix) == ("p.toml", "-0.3:0.3",
                                                           ["f3=20", "psi=-0.1"])


@pytest.mark.parametrize("argv", [
    ["map", "--x", "phi", "--y", "theta", "--res", "4", "--no-worst-case", "--json"],
    ["map", "hexa_io", "--mount", "--res", "3", "--samples", "2", "--no-worst-case"],
    ["simulate", "scenario1", "--set", "duration=0.1", "--set", "backend=pinocchio", "--json"],
], ids=["map", "mount", "simulate"])
def test_without_out_a_command_writes_into_a_fresh_folder(argv, tmp_path, monkeypatch, capsys):
    """One default scheme: ``$IOEXT_RUNS_DIR/<command>-<subject>-<UTC time>``, said on stderr;
    with --json, stdout is only the JSON object, naming the folder."""
    from ioext_pin.outputs import strict_json_loads

    monkeypatch.setenv("IOEXT_RUNS_DIR", str(tmp_path / "base"))
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 0
    captured = capsys.readouterr()
    (folder,) = (tmp_path / "base").iterdir()
    subject = {"map": "hexa_io" if "hexa_io" in argv else "quad_io", "simulate": "scenario1"}
    assert folder.name.startswith(f"{argv[0]}-{subject[argv[0]]}-2")
    assert f"writing into {folder}" in captured.err
    assert len([p for p in folder.iterdir() if p.name != ".ioext-output"]) >= 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["base"]   # nothing in the cwd
    if "--json" in argv:
        assert strict_json_loads(captured.out)["out"] == str(folder)


def test_debug_is_accepted_before_and_after_the_command():
    from ioext_pin.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["--debug", "platform"]).debug is True
    assert parser.parse_args(["platform", "--debug"]).debug is True
    assert parser.parse_args(["platform"]).debug is False


def test_progress_bars_only_on_a_terminal(monkeypatch):
    import io

    from ioext_pin.cli import build_parser
    from ioext_pin.terminal import QUIET, VERBOSE, no_progress, progress_enabled, verbosity_level

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.delenv("NO_COLOR", raising=False)
    monkeypatch.delenv("IOEXT_NO_PROGRESS", raising=False)
    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert progress_enabled() is False                      # a pipe or a log file
    monkeypatch.setattr("sys.stderr", Tty())
    assert progress_enabled() is True
    with no_progress():
        assert progress_enabled() is False                  # --no-progress
    with verbosity_level(QUIET):
        assert progress_enabled() is False                  # -q, even on a terminal
    with verbosity_level(VERBOSE):
        assert progress_enabled() is True
    monkeypatch.setenv("NO_COLOR", "1")
    assert progress_enabled() is False
    assert build_parser().parse_args(["map", "--no-progress"]).no_progress is True


def test_a_typo_leaves_no_output_folder(tmp_path, capsys):
    from ioext_pin.cli import main

    out = tmp_path / "maps"
    assert main(["map", "--x", "phi", "--y", "thetaa", "--out", str(out)]) == 2
    assert "unknown state 'thetaa'" in capsys.readouterr().err
    assert not out.exists()                                  # created for it, then removed
    out.mkdir()                                              # the user's own empty folder stays
    assert main(["map", "--x", "phi", "--y", "thetaa", "--out", str(out)]) == 2
    assert out.is_dir()


def test_progress_can_be_asked_for_on_a_pipe(monkeypatch):
    import io

    from ioext_pin.terminal import no_progress, progress_enabled

    monkeypatch.delenv("NO_COLOR", raising=False)
    monkeypatch.delenv("IOEXT_NO_PROGRESS", raising=False)
    monkeypatch.setattr("sys.stderr", io.StringIO())
    monkeypatch.setenv("IOEXT_PROGRESS", "1")
    assert progress_enabled() is True
    with no_progress():
        assert progress_enabled() is False
