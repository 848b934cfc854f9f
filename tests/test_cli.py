"""The ``ioext`` entry point: discovery of sub-commands, one-line usage errors, exit codes."""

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
