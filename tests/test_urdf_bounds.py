"""Issue 23's hostile URDFs: a 5000-joint chain (which crashes Pinocchio's URDF parser) is refused
before parsing with one line and exit 2; the structure check is linear (30k links); entity
declarations and joint loops are one line."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ioext_pin.cli import main
from ioext_pin.errors import PlatformError
from ioext_pin.platforms.model import URDF_DIR
from ioext_pin.platforms.urdf import MAX_URDF_DEPTH, check_urdf_structure

INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
            'izz="0.01"/></inertial>')


def chain_urdf(n: int) -> str:
    """A root link and ``n`` links each hanging on the previous one by a fixed joint."""
    parts = [f'<robot name="chain"><link name="l0">{INERTIAL}</link>']
    parts += [f'<link name="l{i}"/><joint name="j{i}" type="fixed"><parent link="l{i - 1}"/>'
              f'<child link="l{i}"/></joint>' for i in range(1, n + 1)]
    return "".join(parts) + "</robot>"


def star_urdf(n: int) -> str:
    """A root link with ``n`` child links (fixed joints)."""
    parts = [f'<robot name="star"><link name="l0">{INERTIAL}</link>']
    parts += [f'<link name="l{i}"/><joint name="j{i}" type="fixed"><parent link="l0"/>'
              f'<child link="l{i}"/></joint>' for i in range(1, n + 1)]
    return "".join(parts) + "</robot>"


def _platform(tmp_path: Path, urdf_text: str) -> Path:
    (tmp_path / "hostile.urdf").write_text(urdf_text)
    path = tmp_path / "hostile.toml"
    path.write_text('extends = "quad_io"\nurdf = "hostile.urdf"\nbase_link = "l0"\n')
    return path


def test_5000_joint_chain_is_exit_2_one_line_not_a_crash(tmp_path):
    """Run as the user runs it (installed entry point, another folder): Pinocchio would
    segfault (exit 139) on this chain."""
    path = _platform(tmp_path, chain_urdf(5000))
    ioext = shutil.which("ioext") or str(Path(sys.executable).with_name("ioext"))
    done = subprocess.run([ioext, "check", str(path)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert done.returncode == 2, (done.returncode, done.stderr[-500:])
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert f"a chain of joints deeper than {MAX_URDF_DEPTH} (at link 'l{MAX_URDF_DEPTH + 1}')" \
        in done.stderr


def test_chain_at_the_bound_loads():
    check_urdf_structure(Path("chain.urdf"), chain_urdf(MAX_URDF_DEPTH))
    with pytest.raises(PlatformError, match=f"a chain of joints deeper than {MAX_URDF_DEPTH}"):
        check_urdf_structure(Path("chain.urdf"), chain_urdf(MAX_URDF_DEPTH + 1))


def test_structure_check_of_30k_links_passes():
    """30k links under one root are checked (was 25 s: a list membership test per joint,
    quadratic). Its speed against the XML parse of the same text is a benchmark figure,
    ``analysis/bench/bench_urdf.py``, not a timed test (it failed on a loaded machine)."""
    check_urdf_structure(Path("big.urdf"), star_urdf(30_000))


def test_many_deep_branches_are_visited_once():
    """200 chains of 150 joints below the root (30k links): the depth walk memoises."""
    parts = [f'<robot name="b"><link name="r">{INERTIAL}</link>']
    for b in range(200):
        prev = "r"
        for i in range(150):
            name = f"b{b}_{i}"
            parts.append(f'<link name="{name}"/><joint name="j{name}" type="fixed"><parent '
                         f'link="{prev}"/><child link="{name}"/></joint>')
            prev = name
    check_urdf_structure(Path("deep.urdf"), "".join(parts) + "</robot>")   # speed: bench_urdf


def test_joint_loop_is_one_line(tmp_path, capsys):
    urdf = (URDF_DIR / "quad_io.urdf").read_text().replace("</robot>", (
        '<link name="a"/><link name="b"/><joint name="ab" type="fixed"><parent link="a"/>'
        '<child link="b"/></joint><joint name="ba" type="fixed"><parent link="b"/>'
        '<child link="a"/></joint></robot>'))
    (tmp_path / "loop.urdf").write_text(urdf)
    (tmp_path / "p.toml").write_text('extends = "quad_io"\nurdf = "loop.urdf"\n')
    assert main(["platform", str(tmp_path / "p.toml")]) == 2
    err = capsys.readouterr().err
    assert "joints form a loop through link" in err and err.count("\n") == 1


def test_entity_declarations_are_refused(tmp_path, capsys):
    laughs = ('<?xml version="1.0"?><!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa">'
              '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]>' + chain_urdf(1).replace(
                  'name="chain"', 'name="&b;"'))
    path = _platform(tmp_path, laughs)
    assert main(["platform", str(path)]) == 2
    err = capsys.readouterr().err
    assert "entity declarations (<!ENTITY) are not accepted" in err and err.count("\n") == 1
