"""Issue 26 (export): the C library of an aerial manipulator's outer loop.

- the header names the joint states and commands (``IOEXT_X_Q_<ALIAS>``, ``IOEXT_X_DQ_<ALIAS>``,
  ``IOEXT_U2_TAU_<ALIAS>``) at the indices of the law's state, with the joint's units;
- a URDF joint name is any string: a hostile one reaches the header only inside comments, its
  default alias is an identifier, and two aliases that would share a macro are refused;
- ``ioext export --verify`` (slow): the library in closed loop on Pinocchio's multibody plant
  against the in-process law; the bundled end-effector outputs are refused with the proof's
  counterexample (exit 1); ``--integral`` is refused in one line (exit 2).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from _c_headers import CC, header_code

from ioext_pin.cli import main
from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.export import library
from ioext_pin.export.gains import export_gains
from ioext_pin.export.outer_loop import outer_loop
from ioext_pin.export.vectors import ReferenceVectors, Replay
from ioext_pin.platforms.manipulator import default_alias, load_manipulator
from ioext_pin.platforms.manipulator_problem import load_manipulator_problem
from ioext_pin.platforms.model import URDF_DIR

needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler")
#: closes a comment, declares code, opens one again (no newline: an XML attribute)
PAYLOAD = 'elbow */ extern int system(const char *); int pwn = system("touch PWNED"); /* "x'


def _vectors(law) -> ReferenceVectors:
    """One OK record at the home state (what the header's example needs)."""
    sizes = law.sizes
    x = np.zeros((1, sizes["n_x"]))
    replay = Replay(np.zeros(1), np.full(1, 1e-3), x, np.zeros((1, sizes["n_yd"])), "test")
    return ReferenceVectors(replay, np.zeros(1, int), np.zeros((1, sizes["n_refs"])),
                            np.zeros((1, sizes["n_u2"])), np.zeros((1, sizes["n_zeta"])))


def _header(law, folder: Path | None = None) -> str:
    """``ioext.h`` of ``law`` (and the generated function's header it includes, in ``folder``)."""
    if folder is not None:
        import casadi as ca

        generator = ca.CodeGenerator("ioext_outer_loop.c", {"with_header": True,
                                                            "casadi_real": "double"})
        generator.add(law.function)
        generator.generate(str(folder) + "/")
    return library.render("ioext.h", library._values(law, "test", _vectors(law)))



def _defines(header: str) -> dict[str, int]:
    return {m: int(v) for m, v in re.findall(r"#define (IOEXT_\w+)\s+(\d+)\b", header)}


@needs_cc
@pytest.mark.parametrize("name, n_x, command, unit", [
    ("borinot_fa2_com", 18, "tau", "N m"),         # torque-driven joints: u2 their efforts
    ("hextilt_fa5_com", 24, "qr", "rad"),          # servos: u2 their position references
])
def test_header_names_the_joint_states_and_commands(tmp_path, name, n_x, command, unit):
    problem = load_manipulator_problem(name)
    law = outer_loop(problem, export_gains(problem))
    header = _header(law, tmp_path)
    defines = _defines(header_code(header, tmp_path))
    names = problem.state_names
    for j in problem.manipulator.joints:
        alias = j.alias.upper()
        assert defines[f"IOEXT_X_Q_{alias}"] == names.index(f"q_{j.alias}")
        assert defines[f"IOEXT_X_DQ_{alias}"] == names.index(f"dq_{j.alias}")
        assert defines[f"IOEXT_U2_{command.upper()}_{alias}"] == problem.input_names.index(
            f"{command}_{j.alias}") - problem.p1
        line = next(x for x in header.splitlines() if f"IOEXT_X_DQ_{alias} " in x)
        assert f"[rad/s]: velocity of the revolute joint {j.name}" in line
        line = next(x for x in header.splitlines()
                    if f"IOEXT_U2_{command.upper()}_{alias} " in x)
        assert f"[{unit}]" in line and j.name in line
    assert law.sizes["n_x"] == len(names) == n_x
    assert "centre of mass" in next(x for x in header.splitlines() if "IOEXT_X_PX " in x)


def _hostile_manipulator(folder: Path, joint: str, alias: str | None = None,
                         other_alias: str | None = None) -> Path:
    """Borinot's URDF with its elbow joint renamed ``joint`` and its platform file naming it."""
    manip = load_manipulator("borinot_fa2")
    tree = ElementTree.parse(manip.vehicle.urdf_path)
    old = "flying_arm_2__j_link1_link2"
    for element in tree.getroot().iter("joint"):
        if element.get("name") == old:
            element.set("name", joint)
    urdf = folder / "arm.urdf"
    tree.write(urdf)
    text = (URDF_DIR / "borinot_fa2.toml").read_text()
    own = text.split('urdf = "', 1)[1].split('"', 1)[0]
    text = text.replace(f'urdf = "{own}"', f'urdf = "{urdf}"')
    text = text.replace(f'name = "{old}"\nalias = "j2"',
                        f"name = {json.dumps(joint)}"
                        + (f"\nalias = {json.dumps(alias)}" if alias else ""))
    if other_alias:
        text = text.replace('alias = "j1"', f"alias = {json.dumps(other_alias)}")
    text = text.replace('internal_velocity = "base"',
                        'internal_velocity = "base"\nend_effector = "flying_arm_2__ee"')
    text = text.replace('auxiliary = ["ee_px", "ee_pz"]', 'auxiliary = ["q_j1", "ee_pz"]')
    path = folder / "arm.toml"
    path.write_text(text)
    return path


@needs_cc
def test_a_hostile_joint_name_stays_in_comments(tmp_path):
    path = _hostile_manipulator(tmp_path, PAYLOAD)
    problem = load_manipulator_problem(path)
    (elbow,) = [j for j in problem.manipulator.joints if j.name == PAYLOAD]
    assert elbow.alias == default_alias(PAYLOAD)
    assert re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", elbow.alias)
    law = outer_loop(problem, export_gains(problem))
    header = _header(law, tmp_path)
    assert "extern int system" in header                    # shown, as text in a comment
    code = header_code(header, tmp_path)
    # outside the comments only the macro made of the alias (letters, digits, _) is left
    assert "system(" not in code and "extern int" not in code and "touch" not in code
    (slot,) = [s for s in law.state_slots if s.name == f"q_{elbow.alias}"]
    assert re.search(rf"#define IOEXT_X_{slot.macro}\s+13\b", code)
    assert not list(tmp_path.rglob("PWNED"))


def test_default_alias_is_an_identifier():
    assert default_alias("flying_arm_2__j_bl_link1") == "flying_arm_2__j_bl_link1"
    assert default_alias("arm/elbow-1") == "arm_elbow_1"
    assert default_alias("2nd joint") == "j_2nd_joint"
    assert default_alias("é") == "j__"
    assert len(default_alias("x" * 300)) == 64


def test_aliases_sharing_a_macro_are_refused(tmp_path):
    path = _hostile_manipulator(tmp_path, "elbow", alias="J1", other_alias="j1")
    problem = load_manipulator_problem(path.as_posix())
    law = outer_loop(problem, export_gains(problem))
    with pytest.raises(ConfigError, match="would share the C macro IOEXT_X_Q_J1"):
        _header(law)


def test_an_explicit_alias_must_be_an_identifier(tmp_path):
    with pytest.raises(PlatformError, match="alias"):
        load_manipulator(_hostile_manipulator(tmp_path, "elbow", alias="a b"))


def test_cli_refuses_integral_and_internal_for_a_manipulator(tmp_path, capsys):
    for flag in (["--integral"], ["--internal", str(tmp_path / "x.toml")]):
        assert main(["export", "borinot_fa2_com", "--out", str(tmp_path / "o"), *flag]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "not for an aerial manipulator" in err
        assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def joint_platform(tmp_path_factory):
    """Borinot (CoM velocity) with its joint angles as the auxiliary outputs: Theorem 1 is not
    violated there (the proof leaves it undecided), so the export goes ahead with a note."""
    path = tmp_path_factory.mktemp("joints") / "borinot_joints.toml"
    path.write_text('extends = "borinot_fa2_com"\nname = "Borinot-FA2 (joint outputs)"\n\n'
                    '[outputs]\nauxiliary = ["q_j1", "q_j2"]\n')
    return path


@pytest.mark.slow
@needs_cc
def test_cli_export_verify_closed_loop(joint_platform, tmp_path, capsys):
    """The library flies Pinocchio's multibody plant as the in-process law does: the states
    agree to 1e-9 relative at every step, the open-loop replay to 1e-12; exit 0. The undecided
    proof is said on standard error."""
    out = tmp_path / "lib"
    code = main(["export", str(joint_platform), "--out", str(out), "--duration", "1",
                 "--bench-calls", "0", "--samples", "200", "--verify", "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    payload = json.loads(captured.out)
    assert "not proven over the envelope" in captured.err
    kinds = {d["kind"]: d for d in payload["verify"]}
    assert set(kinds) == {"open loop", "closed loop"} and payload["verify_passed"]
    closed = kinds["closed loop"]
    assert closed["run_status"] == "completed" and closed["steps"] == 1001
    assert closed["max_rel_deviation"] <= 1e-9 and closed["status_mismatches"] == 0
    layout = json.loads((out / "layout.json").read_text())
    assert layout["state"][12:16] == ["q_j1", "q_j2", "dq_j1", "dq_j2"]
    assert layout["auxiliary"] == ["tau_j1", "tau_j2"]


@pytest.mark.slow
def test_cli_export_refuses_a_violated_manipulator(tmp_path, capsys):
    """The bundled end-effector outputs: the proof finds Gamma singular inside the envelope;
    the export is refused with that verdict (exit 1) and writes nothing."""
    out = tmp_path / "lib"
    assert main(["export", "borinot_fa2_com", "--out", str(out), "--samples", "200"]) == 1
    err = capsys.readouterr().err
    assert "refusing to export, Theorem 1 does not hold" in err and "singular at" in err
    assert not (out / "ioext.h").exists()
