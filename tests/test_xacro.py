"""Issue 25 item 2: ``.urdf.xacro`` files load as they are with ``xacro_args``, through ROS's
``xacro`` in a sandbox that runs no Python from the file; the expanded URDF is recorded with the
run (its SHA-256 and the arguments)."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.cli import main
from ioext_pin.errors import PlatformError
from ioext_pin.outputs import strict_json_loads
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.xacro_files import check_expression, expand_xacro

HEXA_XACRO = """<?xml version="1.0"?>
<robot name="hexa_xacro" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="arm_length" default="0.3"/>
  <xacro:arg name="body_mass" default="1.8"/>
  <xacro:arg name="with_camera" default="false"/>
  <xacro:property name="arm" value="$(arg arm_length)"/>
  <xacro:include filename="$(find hexa_description)/urdf/rotor.xacro"/>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="$(arg body_mass)"/>
      <inertia ixx="${0.03 * 1.0}" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="${0.03 + 0.02}"/>
    </inertial>
  </link>
  <xacro:rotor index="0" angle="0"/>
  <xacro:rotor index="1" angle="${pi / 3}"/>
  <xacro:rotor index="2" angle="${2 * pi / 3}"/>
  <xacro:rotor index="3" angle="${pi}"/>
  <xacro:rotor index="4" angle="${4 * pi / 3}"/>
  <xacro:rotor index="5" angle="${5 * pi / 3}"/>
  <xacro:if value="$(arg with_camera)">
    <link name="camera">
      <inertial><origin xyz="0 0 0"/><mass value="0.25"/>
        <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    </link>
    <joint name="camera_joint" type="fixed">
      <parent link="base_link"/><child link="camera"/><origin xyz="0.1 0 -0.05"/>
    </joint>
  </xacro:if>
</robot>
"""
ROTOR_XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="rotor" params="index angle">
    <link name="rotor_${index}">
      <inertial><origin xyz="0 0 0"/><mass value="0.01"/>
        <inertia ixx="1e-6" ixy="0" ixz="0" iyy="2e-5" iyz="0" izz="2e-5"/></inertial>
    </link>
    <joint name="rotor_${index}_joint" type="continuous">
      <parent link="base_link"/><child link="rotor_${index}"/>
      <origin xyz="${arm * cos(angle)} ${arm * sin(angle)} 0.04" rpy="0 0 0"/>
      <axis xyz="0 0 1"/>
    </joint>
  </xacro:macro>
</robot>
"""


def _package(tmp_path: Path) -> Path:
    """A ROS-style description package: hexa_description/{package.xml, urdf/*.xacro}."""
    root = tmp_path / "hexa_description"
    (root / "urdf").mkdir(parents=True)
    (root / "package.xml").write_text("<package><name>hexa_description</name></package>\n")
    (root / "urdf" / "hexa.urdf.xacro").write_text(HEXA_XACRO)
    (root / "urdf" / "rotor.xacro").write_text(ROTOR_XACRO)
    return root


def _platform_text(args: str) -> str:
    text = (f'urdf = "hexa_description/urdf/hexa.urdf.xacro"\nxacro_args = {args}\n'
            'base_link = "base_link"\n'
            f"lock_joints = {[f'rotor_{i}_joint' for i in range(6)]}\n".replace("'", '"'))
    for i in range(6):
        text += (f'\n[[legacy_rotors]]\nlink = "rotor_{i}"\nspin = "{"ccw" if i % 2 else "cw"}"\n'
                 "drag_torque_per_thrust = 0.016\nthrust_min = 0.0\nthrust_max = 15.0\n")
    return text


def test_xacro_with_arguments_loads_as_it_is(tmp_path):
    _package(tmp_path)
    path = tmp_path / "hexa.toml"
    path.write_text(_platform_text('{ arm_length = 0.42, body_mass = 2.5, with_camera = true }'))
    platform = load_platform(path)
    assert platform.urdf_path.name == "hexa.urdf.xacro"
    assert platform.xacro_args == {"arm_length": "0.42", "body_mass": "2.5",
                                   "with_camera": "True"}
    # the expansion, read by Pinocchio on its own: the same body
    full = pin.buildModelFromXML(platform.urdf_text, pin.JointModelFreeFlyer())
    assert full.njoints == 8 and full.existFrame("camera")
    assert platform.mass == pytest.approx(pin.computeTotalMass(full), rel=1e-15)
    assert platform.mass == pytest.approx(2.5 + 6 * 0.01 + 0.25, rel=1e-15)
    angle = 2 * math.pi / 3
    np.testing.assert_allclose(platform.legacy_rotors[2].position,
                               [0.42 * math.cos(angle), 0.42 * math.sin(angle), 0.04],
                               rtol=0, atol=1e-15)


def test_xacro_defaults_and_the_run_record(tmp_path):
    _package(tmp_path)
    path = tmp_path / "hexa.toml"
    path.write_text(_platform_text("{}"))
    platform = load_platform(path)
    assert not platform.model.existFrame("camera") and platform.mass == pytest.approx(1.86)
    record = platform.record()
    xacro_file = tmp_path / "hexa_description" / "urdf" / "hexa.urdf.xacro"
    assert record["urdf"] == str(xacro_file.resolve())
    assert record["urdf_sha256"] == hashlib.sha256(xacro_file.read_bytes()).hexdigest()
    assert record["expanded_urdf_sha256"] == hashlib.sha256(
        platform.urdf_text.encode()).hexdigest()
    assert record["xacro_args"] == {}


def test_xacro_platform_checks_from_the_cli(tmp_path, capsys):
    _package(tmp_path)
    (tmp_path / "hexa.toml").write_text(_platform_text("{ arm_length = 0.35 }"))
    assert main(["platform", str(tmp_path / "hexa.toml"), "--json"]) == 0
    summary = strict_json_loads(capsys.readouterr().out)
    assert len(summary["locked_joints"]) == 6 and summary["urdf"].endswith("hexa.urdf.xacro")


def test_xacro_args_on_a_plain_urdf_are_refused(tmp_path, capsys):
    (tmp_path / "p.toml").write_text('extends = "quad_io"\nxacro_args = { a = 1 }\n')
    assert main(["platform", str(tmp_path / "p.toml")]) == 2
    assert "xacro_args given but the URDF quad_io.urdf is not a .xacro file" in \
        capsys.readouterr().err


@pytest.mark.parametrize("expression", [
    "'{0}'.format(1)", "vars(python)", "python.type(1)", "[x for x in range(3)]",
    "lambda: 1", "xacro.load_yaml('a.yaml')", "load_yaml('a.yaml')", "a.__class__",
    "__import__('os')", "python.vars(1)", "(1).real", "getattr",
])
def test_expressions_that_reach_python_objects_are_refused(expression):
    assert check_expression(expression) is not None


@pytest.mark.parametrize("expression", [
    "pi / 3", "2 * arm * cos(angle)", "math.radians(30)", "python.abs(-1)", "x > 0.2 and y",
    "[1, 2][0]", "'a' + name", "1 if a else 2", "xacro.arg('mass')", "max(1, 2) ** 2",
])
def test_arithmetic_expressions_are_accepted(expression):
    assert check_expression(expression) is None


def _xacro(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "e.urdf.xacro"
    path.write_text('<?xml version="1.0"?>\n<robot name="e" '
                    f'xmlns:xacro="http://www.ros.org/wiki/xacro">{body}</robot>\n')
    return path


@pytest.mark.parametrize("body, needle", [
    ('<link name="$(env HOME)"/>', "$(env HOME) is not accepted: pass the value in xacro_args"),
    ("<link name=\"$(eval open('/etc/hostname').read())\"/>", "$(eval ...) is not accepted"),
    ('<link name="${vars(python)}"/>', "name 'vars' is not accepted"),
    ('<xacro:include filename="/etc/hostname"/>', "include '/etc/hostname' refused"),
    ('<xacro:include filename="../outside.xacro"/>', "outside.xacro' refused"),
    ('<link name="$(find nowhere_pkg)"/>', "$(find nowhere_pkg): no package 'nowhere_pkg'"),
    ('<xacro:undefined_macro/>', "undefined_macro"),
    ('<link name="${1/0}"/>', "division by zero"),
])
def test_sandbox_refusals_are_one_line(tmp_path, body, needle):
    (tmp_path / "inner").mkdir()
    (tmp_path / "outside.xacro").write_text('<robot xmlns:xacro="http://www.ros.org/wiki/xacro"'
                                            '><link name="secret"/></robot>')
    path = _xacro(tmp_path / "inner", body)
    with pytest.raises(PlatformError) as info:
        expand_xacro(path, {})
    message = str(info.value)
    assert needle in message and "\n" not in message, message


def test_the_environment_does_not_reach_the_expansion(tmp_path, monkeypatch):
    """``$(optenv NAME default)`` is its default even when NAME is set here."""
    monkeypatch.setenv("IOEXT_SECRET", "leaked")
    path = _xacro(tmp_path, '<link name="$(optenv IOEXT_SECRET safe)"/>')
    text = expand_xacro(path, {})
    assert 'name="safe"' in text and "leaked" not in text
