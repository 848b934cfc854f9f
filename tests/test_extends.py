"""Issue 25 item 3 and issue 23's hostile platform files: ``extends`` resolves every relative
path against the file that writes it, through folders and bundled names; cycles, a missing
parent, a 3000-file chain and symbolic-link loops are one line each (exit 2)."""

from __future__ import annotations

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.platforms.files import MAX_EXTENDS_DEPTH, URDF_DIR
from ioext_pin.platforms.model import bundled_platform, load_platform


def _one_line(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("ioext: error:") and err.count("\n") == 1, err
    return err


def test_extends_through_two_folders_resolves_each_path_against_its_own_file(tmp_path):
    """grand/base.toml names its URDF beside itself; mid/heavier.toml extends it from another
    folder; top/leaf.toml extends that from a third: the URDF is grand's."""
    grand, mid, top = (tmp_path / n for n in ("grand", "mid", "top"))
    for folder in (grand, mid, top):
        folder.mkdir()
    (grand / "quad.urdf").write_text((URDF_DIR / "quad_io.urdf").read_text())
    (grand / "base.toml").write_text((URDF_DIR / "quad_io.toml").read_text().replace(
        'urdf = "quad_io.urdf"', 'urdf = "quad.urdf"'))
    (mid / "heavier.toml").write_text('extends = "../grand/base.toml"\ngravity = 9.0\n')
    (top / "leaf.toml").write_text('extends = "../mid/heavier.toml"\nname = "leaf"\n'
                                   '[mount_study]\nx = "aux_x.azimuth"\n')
    leaf = load_platform(top / "leaf.toml")
    assert leaf.urdf_path == (grand / "quad.urdf").resolve()
    assert leaf.name == "leaf" and leaf.gravity == 9.0
    assert leaf.settings["mount_study"]["x"] == "aux_x.azimuth"  # tables merge
    assert leaf.settings["mount_study"]["y"] == "aux_y.elevation"
    nominal = load_platform("quad_io")
    assert leaf.mass == nominal.mass and np.array_equal(leaf.inertia, nominal.inertia)


def test_a_child_overrides_the_urdf_relative_to_itself(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mine.urdf").write_text((URDF_DIR / "quad_io.urdf").read_text().replace(
        '<mass value="2.25"/>', '<mass value="3.0"/>'))
    (tmp_path / "sub" / "mine.toml").write_text('extends = "quad_io"\nurdf = "mine.urdf"\n')
    mine = load_platform(tmp_path / "sub" / "mine.toml")
    assert mine.urdf_path == (tmp_path / "sub" / "mine.urdf").resolve() and mine.mass == 3.0


def test_bundled_platforms_extend_by_name(tmp_path):
    (tmp_path / "hexa_light.toml").write_text('extends = "hexa_io"\ngravity = 3.71\n')
    mars = load_platform(tmp_path / "hexa_light.toml")
    hexa = load_platform(bundled_platform("hexa_io"))
    assert mars.gravity == 3.71 and mars.urdf_path == hexa.urdf_path
    assert [r.name for r in mars.legacy_rotors] == [r.name for r in hexa.legacy_rotors]


def test_a_bundled_name_written_as_a_path_is_a_path(tmp_path, capsys):
    (tmp_path / "x.toml").write_text('extends = "./quad_io"\n')
    err = _one_line(capsys, ["platform", str(tmp_path / "x.toml")])
    assert "'extends' names './quad_io': no such file" in err


def test_cycle_through_folders_is_one_line(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "one.toml").write_text('extends = "../b/two.toml"\n')
    (tmp_path / "b" / "two.toml").write_text('extends = "../a/one.toml"\n')
    err = _one_line(capsys, ["platform", str(tmp_path / "a" / "one.toml")])
    assert "'extends' forms a cycle (one.toml -> two.toml -> one.toml)" in err


def test_missing_parent_is_one_line(tmp_path, capsys):
    (tmp_path / "child.toml").write_text('extends = "nowhere/parent.toml"\n')
    err = _one_line(capsys, ["platform", str(tmp_path / "child.toml")])
    assert "child.toml: 'extends' names 'nowhere/parent.toml': no such file" in err


def test_three_thousand_file_chain_is_one_line(tmp_path, capsys):
    for i in range(3000):
        (tmp_path / f"p{i}.toml").write_text(f'extends = "p{i + 1}.toml"\n')
    (tmp_path / "p3000.toml").write_text('extends = "quad_io"\n')
    err = _one_line(capsys, ["platform", str(tmp_path / "p0.toml")])
    assert f"'extends' chains more than {MAX_EXTENDS_DEPTH} files" in err
    assert main(["platform", str(tmp_path / f"p{3000 - MAX_EXTENDS_DEPTH + 2}.toml")]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("where", ["platform", "extends", "urdf"])
def test_symlink_loops_are_one_line(tmp_path, capsys, where):
    (tmp_path / "loop_a").symlink_to(tmp_path / "loop_b")
    (tmp_path / "loop_b").symlink_to(tmp_path / "loop_a")
    target = tmp_path / "p.toml"
    if where == "platform":
        target = tmp_path / "loop_a"
    elif where == "extends":
        target.write_text('extends = "loop_a"\n')
    else:
        target.write_text('extends = "quad_io"\nurdf = "loop_a"\n')
    err = _one_line(capsys, ["platform", str(target)])
    assert "loop" in err.lower() and "Traceback" not in err


def test_deeply_nested_toml_is_one_line(tmp_path, capsys):
    (tmp_path / "deep.toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    err = _one_line(capsys, ["platform", str(tmp_path / "deep.toml")])
    assert "nested deeper than 32 levels" in err
