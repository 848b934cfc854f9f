"""The documentation: the site built from ``docs/`` with warnings as errors, an API reference that
lists every module, and the README's newcomer path (its platform file through ``ioext platform``
and ``ioext check`` as steps 2 and 3 say)."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ioext_pin.cli import main

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"


def _missing_doc_tools() -> list[str]:
    return [name for name in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers")
            if importlib.util.find_spec(name) is None]


# the whole site built by mkdocs (~3 s): in make test-slow; the fast tests below check the pages
@pytest.mark.slow
def test_docs_build_strict(tmp_path: Path) -> None:
    missing = _missing_doc_tools()
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (the [test] extra of pyproject.toml "
                    "installs them): the documentation site cannot be built")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    command = [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "--config-file",
               str(ROOT / "mkdocs.yml"), "--site-dir", str(tmp_path / "site")]
    done = subprocess.run(command, check=False, cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "site" / "api" / "engine" / "index.html").is_file()
    engine = (tmp_path / "site" / "api" / "engine" / "index.html").read_text()
    assert 'id="ioext_pin.engine.theorem.check"' in engine  # generated from the docstrings


def _modules() -> list[str]:
    names = []
    for path in sorted((ROOT / "ioext_pin").rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if "templates" in parts or parts == ["ioext_pin", "data"]:
            continue
        names.append(".".join(parts))
    return names


def test_api_reference_lists_every_module() -> None:
    listed = set()
    for page in (DOCS / "api").glob("*.md"):
        listed.update(re.findall(r"^::: (\S+)$", page.read_text(), re.MULTILINE))
    modules = _modules()
    assert len(modules) > 100
    assert sorted(set(modules) - listed) == []
    assert sorted(listed - set(modules)) == []  # no page for a module that is gone


def test_readme_is_short_and_links_resolve() -> None:
    text = README.read_text()
    assert len(text.splitlines()) <= 200
    assert "make demo" in text and "make test" in text
    links = re.findall(r"\]\((docs/[^)#]+)", text)
    assert len(links) >= 15
    assert [link for link in links if not (ROOT / link).is_file()] == []


def test_readme_own_vehicle_steps(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Steps 1-3 of the README on its own platform file (a public URDF from example-robot-data)."""
    text = README.read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.DOTALL)
    assert block is not None
    monkeypatch.chdir(tmp_path)
    file = tmp_path / "my_iris.toml"
    file.write_text(block.group(1))

    assert main(["platform", str(file)]) == 2  # step 2: the rotor joints are free
    err = capsys.readouterr().err.strip()
    lock = re.search(r"lock_joints = \[[^\]]*\]", err)
    assert lock is not None and len(err.splitlines()) == 1, err
    assert lock.group(0) in " ".join(text.split())  # the line the README says to paste
    file.write_text(block.group(1).replace('base_link = "iris__base_link"\n',
                                           f'base_link = "iris__base_link"\n{lock.group(0)}\n'))
    assert main(["platform", str(file)]) == 0
    out = capsys.readouterr().out
    assert "1.5350 kg" in out and "1.6550 kg" in out  # 1.535 kg + 0.12 kg added

    assert main(["check", str(file)]) == 0  # step 3
    out = capsys.readouterr().out
    assert "(vx, vy, vz, psi) = (3, 3, 3, 2)" in out and "(phi, theta) = (2, 2)" in out
    assert "-> holds (exactly)" in out
    assert "sigma_min min/median/max = 0.0255 /" in out
    assert "verdict: proven" in out and "feasibility: feasible" in out


def test_the_vz_bias_formula_evaluates_to_the_quoted_number() -> None:
    """The docs' formula for Scenario 1's vz bias (``L1 g Δm / L0`` with the shipped vz gains)
    gives the 0.654 m/s it quotes, and the gains it names are the scenario's (an earlier text's
    formula gave 0.030)."""
    from ioext_pin.sim.scenario import Gains

    text = " ".join((ROOT / "docs" / "simulate.md").read_text().split())
    quoted = re.search(r"\*\*([\d.]+) m/s\*\* = `L1 g Δm / L0` with the vz gains of "
                       r"`s³ \+ ([\d.]+) s² \+ ([\d.]+) s \+ ([\d.]+)`, i\.e\. "
                       r"([\d.]+) · ([\d.]+) · ([\d.]+) / ([\d.]+)", text)
    assert quoted is not None
    value, l2, l1, l0, a, g, dm, b = (float(x) for x in quoted.groups())
    assert (l0, l1, l2) == Gains().velocity                   # the shipped vz gains
    assert (a, b) == (l1, l0) and g == 9.81 and dm == 0.1
    assert round(l1 * g * dm / l0, 3) == value == 0.654
