"""The layer contract (``[tool.importlinter]`` in pyproject.toml): the package imports only
downward, function-level imports counted, and the contract breaks on an upward import."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytest.importorskip("importlinter")


def _lint(config: Path, cwd: Path, pythonpath: Path) -> subprocess.CompletedProcess[str]:
    """``lint-imports`` on ``config`` (a fresh process: grimp imports nothing, it reads files),
    with no cache so that every run reads the sources as they are."""
    code = ("import sys; from importlinter.cli import lint_imports; "
            f"sys.exit(lint_imports(config_filename={str(config)!r}, no_cache=True, "
            "no_logo=True))")
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True,
                          env={"PYTHONPATH": str(pythonpath), "PATH": "/usr/bin:/bin"},
                          timeout=300)


def test_the_package_imports_only_downward():
    done = _lint(ROOT / "pyproject.toml", ROOT, ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "KEPT" in done.stdout and "BROKEN" not in done.stdout


def test_a_function_level_upward_import_breaks_the_contract(tmp_path):
    """The same kind of contract on a two-layer toy package whose lower layer imports the upper
    one inside a function (what the cycles of issue 24 were made of)."""
    package = tmp_path / "toy"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "high.py").write_text("from toy import low\n")
    (package / "low.py").write_text(textwrap.dedent("""\
        def late():
            from toy import high
            return high
        """))
    config = tmp_path / "pyproject.toml"
    config.write_text(textwrap.dedent("""\
        [tool.importlinter]
        root_package = "toy"
        [[tool.importlinter.contracts]]
        name = "toy layers"
        type = "layers"
        containers = ["toy"]
        layers = ["high", "low"]
        """))
    done = _lint(config, tmp_path, tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "BROKEN" in done.stdout and "toy.low -> toy.high" in done.stdout
    (package / "low.py").write_text("def late():\n    return None\n")
    assert _lint(config, tmp_path, tmp_path).returncode == 0


def test_every_module_of_the_package_has_a_layer():
    """A module the contract does not name is not checked at all: every top-level module and
    subpackage of ioext_pin must sit in one layer."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    layers = config["tool"]["importlinter"]["contracts"][0]["layers"]
    named = {name.strip() for layer in layers for name in layer.split("|")}
    package = ROOT / "ioext_pin"
    present = {p.stem for p in package.glob("*.py") if p.stem != "__init__"}
    present |= {p.name for p in package.iterdir() if (p / "__init__.py").is_file()
                and any(m.stem != "__init__" for m in p.glob("*.py"))}   # not data folders
    assert present - named == set(), "modules without a layer in pyproject.toml"
