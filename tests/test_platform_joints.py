"""Issue 25 items 1, 4, 7: public multirotor URDFs with rotor and gimbal joints load as they are
(joints locked by Pinocchio's buildReducedModel), rotors declared by link, masses of the parts
added by placement; the locked model checked against Pinocchio's full model at the lock
configuration; the bundled Iris-IO on example-robot-data's iris.urdf."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.cli import main
from ioext_pin.errors import PlatformError
from ioext_pin.outputs import strict_json_loads
from ioext_pin.platforms.files import package_dirs
from ioext_pin.platforms.model import bundled_platform, load_platform
from ioext_pin.platforms.urdf import UrdfText, build_model, lock_joints

RTOL = 1e-12  # relative: ~4500 ulps of double precision, for sums over a dozen bodies


def _inertial(mass: float, ixx: float, iyy: float, izz: float, xyz: str = "0 0 0") -> str:
    return (f'<inertial><origin xyz="{xyz}" rpy="0 0 0"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def hexacopter_urdf(gimbal: bool = False) -> str:
    """A hexacopter as public descriptions write it: 6 propellers on continuous joints (axes
    along the arm's z, one tilted 10 degrees), optionally a 2-axis gimbal with a camera."""
    parts = ['<?xml version="1.0"?>\n<robot name="hexa_public">',
             f'<link name="base_link">{_inertial(2.1, 0.04, 0.041, 0.07, "0.002 -0.001 0.01")}'
             '</link>']
    for i in range(6):
        angle = i * math.pi / 3
        x, y = 0.35 * math.cos(angle), 0.35 * math.sin(angle)
        tilt = 0.1745 if i == 0 else 0.0
        parts.append(f'<link name="prop_{i}">{_inertial(0.012, 2e-6, 4e-4, 4e-4, "0.001 0 0")}'
                     '</link>')
        parts.append(f'<joint name="prop_{i}_joint" type="continuous"><parent link="base_link"/>'
                     f'<child link="prop_{i}"/><origin xyz="{x} {y} 0.06" rpy="{tilt} 0 '
                     f'{angle}"/><axis xyz="0 0 1"/></joint>')
    if gimbal:
        parts += [
            f'<link name="gimbal_yaw">{_inertial(0.08, 1e-4, 1e-4, 1e-4, "0 0 -0.02")}</link>',
            '<joint name="gimbal_yaw_joint" type="revolute"><parent link="base_link"/>'
            '<child link="gimbal_yaw"/><origin xyz="0.05 0 -0.08"/><axis xyz="0 0 1"/>'
            '<limit lower="-3.1" upper="3.1" effort="1" velocity="1"/></joint>',
            f'<link name="camera">{_inertial(0.2, 2e-4, 3e-4, 2e-4, "0.03 0 -0.01")}</link>',
            '<joint name="gimbal_pitch_joint" type="revolute"><parent link="gimbal_yaw"/>'
            '<child link="camera"/><origin xyz="0 0 -0.04"/><axis xyz="0 1 0"/>'
            '<limit lower="-1.6" upper="0.5" effort="1" velocity="1"/></joint>',
        ]
    parts.append("</robot>\n")
    return "\n".join(parts)


def hexacopter_toml(urdf: str, *, lock: bool = True, gimbal: bool = False,
                    extra: str = "") -> str:
    joints = [f"prop_{i}_joint" for i in range(6)]
    if gimbal:
        joints += ["gimbal_yaw_joint", "gimbal_pitch_joint"]
    lines = [f'urdf = "{urdf}"', 'base_link = "base_link"']
    if lock:
        lines.append(f"lock_joints = {joints}".replace("'", '"'))
    if gimbal and lock:
        lines.append("[lock_configuration]\ngimbal_yaw_joint = 0.7\ngimbal_pitch_joint = -0.9")
    text = "\n".join(lines) + "\n" + extra
    for i in range(6):
        text += (f'\n[[legacy_rotors]]\nlink = "prop_{i}"\nspin = "{"ccw" if i % 2 else "cw"}"\n'
                 "drag_torque_per_thrust = 0.016\nthrust_min = 0.0\nthrust_max = 15.0\n")
    return text


def _write(tmp_path: Path, gimbal: bool = False, **kwargs: object) -> Path:
    (tmp_path / "hexa_public.urdf").write_text(hexacopter_urdf(gimbal))
    path = tmp_path / "hexa_public.toml"
    path.write_text(hexacopter_toml("hexa_public.urdf", gimbal=gimbal, **kwargs))
    return path


def _assert_close(a: np.ndarray | float, b: np.ndarray | float, what: str) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(float(np.max(np.abs(b))), 1e-300)
    assert float(np.max(np.abs(a - b))) <= RTOL * scale, (what, a, b)


def _full_model_at_lock(platform_path: Path, urdf: Path) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, CoM and centroidal rotational inertia of the full (unlocked) model at the lock
    configuration, by Pinocchio's own algorithms: an independent computation."""
    platform = load_platform(platform_path)
    full = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    q = pin.neutral(full)
    for name, value in platform.locked_joints:
        joint = full.joints[full.getJointId(name)]
        if joint.nq == 2:
            q[joint.idx_q:joint.idx_q + 2] = [math.cos(value), math.sin(value)]
        else:
            q[joint.idx_q] = value
    data = full.createData()
    mass = pin.computeTotalMass(full)
    com = pin.centerOfMass(full, data, q)
    pin.ccrba(full, data, q, np.zeros(full.nv))
    return mass, np.array(com), np.array(data.Ig.inertia)


@pytest.mark.parametrize("gimbal", [False, True], ids=["rotors", "rotors+gimbal"])
def test_locked_hexacopter_matches_pinocchios_full_model(tmp_path, gimbal):
    path = _write(tmp_path, gimbal=gimbal)
    platform = load_platform(path)
    mass, com, inertia = _full_model_at_lock(path, tmp_path / "hexa_public.urdf")
    _assert_close(platform.mass, mass, "mass")
    _assert_close(platform.com, com, "com")
    _assert_close(platform.inertia, inertia, "inertia about the CoM")
    assert platform.model.njoints == 2 and len(platform.locked_joints) == (8 if gimbal else 6)
    if gimbal:  # the lock configuration moves the camera: the CoM is not the neutral one
        neutral = pin.buildModelFromUrdf(str(tmp_path / "hexa_public.urdf"),
                                         pin.JointModelFreeFlyer())
        data = neutral.createData()
        assert not np.allclose(pin.centerOfMass(neutral, data, pin.neutral(neutral)),
                               platform.com, atol=1e-6)


def test_rotor_by_link_takes_its_joint_axis(tmp_path):
    platform = load_platform(_write(tmp_path))
    first = platform.legacy_rotors[0]  # prop_0: its joint is tilted 10 degrees about x
    np.testing.assert_allclose(first.axis, [0.0, -math.sin(0.1745), math.cos(0.1745)],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(first.position, [0.35, 0.0, 0.06], rtol=0, atol=1e-15)
    for i, rotor in enumerate(platform.legacy_rotors[1:], start=1):
        np.testing.assert_allclose(rotor.axis, [0, 0, 1], atol=1e-15)
        angle = i * math.pi / 3
        np.testing.assert_allclose(rotor.position[:2], [0.35 * math.cos(angle),
                                                        0.35 * math.sin(angle)], atol=1e-15)


def test_free_rotor_joints_refused_in_one_line_proposing_the_lock(tmp_path, capsys):
    path = _write(tmp_path, lock=False)
    assert main(["platform", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "movable joints stay free: prop_0_joint" in err and "6 spin freely" in err
    assert 'lock_joints = ["prop_0_joint", ' in err and "hexa_public.toml" in err


def test_free_gimbal_joint_named_and_not_called_a_rotor(tmp_path, capsys):
    text = hexacopter_toml("hexa_public.urdf", gimbal=True).replace(
        ', "gimbal_pitch_joint"]', "]").replace("gimbal_pitch_joint = -0.9", "")
    (tmp_path / "hexa_public.urdf").write_text(hexacopter_urdf(True))
    (tmp_path / "g.toml").write_text(text)
    assert main(["platform", str(tmp_path / "g.toml")]) == 2
    err = capsys.readouterr().err
    assert "stay free: gimbal_pitch_joint;" in err and "spin freely" not in err


@pytest.mark.parametrize("case, edit, needle", [
    ("unknown joint", ('"gimbal_pitch_joint"]', '"gimbal_pitch_joint", "prop_6_joint"]'),
     "lock_joints: 'prop_6_joint' is not a movable joint"),
    ("outside limits", ("gimbal_pitch_joint = -0.9", "gimbal_pitch_joint = -2.0"),
     "gimbal_pitch_joint = -2.0 is outside the joint's limits [-1.6, 0.5]"),
    ("not locked", ("gimbal_yaw_joint = 0.7", "gimbal_yaw_joint = 0.7\nprop_9 = 1.0"),
     "[lock_configuration] names 'prop_9', which is not in lock_joints"),
    ("string", ("gimbal_yaw_joint = 0.7", 'gimbal_yaw_joint = "0.7"'),
     "[lock_configuration] gimbal_yaw_joint must be a finite number"),
])
def test_lock_declaration_errors(tmp_path, capsys, case, edit, needle):
    (tmp_path / "hexa_public.urdf").write_text(hexacopter_urdf(True))
    text = hexacopter_toml("hexa_public.urdf", gimbal=True)
    assert edit[0] in text
    (tmp_path / "p.toml").write_text(text.replace(edit[0], edit[1], 1))
    assert main(["platform", str(tmp_path / "p.toml")]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err


def test_continuous_lock_configuration_is_an_angle(tmp_path):
    """A continuous joint (Pinocchio's (cos, sin) configuration) locked at 90 degrees: the
    propeller's off-axis CoM turns with it."""
    urdf = tmp_path / "hexa_public.urdf"
    urdf.write_text(hexacopter_urdf())
    full = build_model(UrdfText(urdf, urdf.read_text()))
    names = [f"prop_{i}_joint" for i in range(6)]
    reduced, q = lock_joints(urdf, tmp_path / "p.toml", full, names, {"prop_1_joint": math.pi / 2})
    joint = full.joints[full.getJointId("prop_1_joint")]
    np.testing.assert_allclose(q[joint.idx_q:joint.idx_q + 2], [0.0, 1.0], atol=1e-16)
    data = full.createData()
    _assert_close(reduced.inertias[1].lever, pin.centerOfMass(full, data, q), "com")


def _placed_aux(mass: str = "", inertia: str = "") -> str:
    return ("\n[[auxiliary_rotors]]\nname = \"aux_x\"\nparent = \"base_link\"\n"
            "xyz = [-0.3, 0.05, 0.02]\naxis = [1.0, 0.0, 0.0]\nspin = \"ccw\"\n"
            f"thrust_min = -5.0\nthrust_max = 5.0\n{mass}\n{inertia}\n"
            "\n[[auxiliary_rotors]]\nname = \"aux_y\"\nparent = \"prop_2\"\n"
            "xyz = [0.0, 0.0, 0.1]\naxis = [0.0, 1.0, 0.0]\nspin = \"ccw\"\n"
            "thrust_min = -5.0\nthrust_max = 5.0\nmass = 0.05\n")


def test_masses_of_parts_by_placement_enter_the_model(tmp_path):
    """Two auxiliary rotors with mass (one with an inertia, one on a locked propeller link)
    and a tool by placement: Pinocchio's model holds them; checked against the full model
    with the parts written into the URDF as links."""
    (tmp_path / "hexa_public.urdf").write_text(hexacopter_urdf())
    tool = "\n[tool]\nparent = \"base_link\"\nxyz = [0.4, 0.0, -0.2]\nmass = 0.3\n"
    text = hexacopter_toml("hexa_public.urdf") + _placed_aux(
        "mass = 0.07", "inertia = [1e-5, 2e-5, 2.5e-5]") + tool
    text += '\n[outputs]\nauxiliary = ["phi", "theta"]\n'
    (tmp_path / "p.toml").write_text(text)
    platform = load_platform(tmp_path / "p.toml")
    assert [p.name for p in platform.added_parts] == ["aux_x", "aux_y", "tool"]
    bare = load_platform(_write(tmp_path))
    _assert_close(platform.airframe.mass, bare.mass, "mass without the parts")
    _assert_close(platform.mass, bare.mass + 0.07 + 0.05 + 0.3, "mass with the parts")
    # the same parts written as URDF links on fixed joints: Pinocchio's own composite inertia
    extra = (f'<link name="m_x">{_inertial(0.07, 1e-5, 2e-5, 2.5e-5)}</link>'
             '<joint name="m_xj" type="fixed"><parent link="base_link"/><child link="m_x"/>'
             '<origin xyz="-0.3 0.05 0.02"/></joint>'
             f'<link name="m_y">{_inertial(0.05, 0, 0, 0)}</link>'
             '<joint name="m_yj" type="fixed"><parent link="prop_2"/><child link="m_y"/>'
             '<origin xyz="0 0 0.1"/></joint>'
             f'<link name="m_t">{_inertial(0.3, 0, 0, 0)}</link>'
             '<joint name="m_tj" type="fixed"><parent link="base_link"/><child link="m_t"/>'
             '<origin xyz="0.4 0 -0.2"/></joint></robot>')
    full = pin.buildModelFromXML(hexacopter_urdf().replace("</robot>", extra),
                                 pin.JointModelFreeFlyer())
    q, data = pin.neutral(full), full.createData()  # the propellers are locked at 0
    mass, com = pin.computeTotalMass(full), pin.centerOfMass(full, data, q)
    inertia = pin.ccrba(full, data, q, np.zeros(full.nv)) is not None and data.Ig.inertia
    _assert_close(platform.mass, mass, "mass")
    _assert_close(platform.com, com, "com")
    _assert_close(platform.inertia, inertia, "inertia")


def test_mass_only_by_placement(tmp_path, capsys):
    text = hexacopter_toml("hexa_public.urdf").replace('link = "prop_0"',
                                                        'link = "prop_0"\nmass = 0.1')
    (tmp_path / "hexa_public.urdf").write_text(hexacopter_urdf())
    (tmp_path / "p.toml").write_text(text)
    with pytest.raises(PlatformError, match="'mass'/'inertia' are for rotors declared by"):
        load_platform(tmp_path / "p.toml")


def test_platform_prints_mass_with_and_without_added_parts(capsys):
    assert main(["platform", "iris_io"]) == 0
    out = capsys.readouterr().out
    assert "without the added parts (URDF only, 2 parts by placement):" in out
    assert "mass      1.5350 kg" in out and "mass      1.6550 kg" in out
    assert "+ aux_x: 0.06 kg at [-0.250, 0.000, 0.000] m" in out
    assert main(["platform", "iris_io", "--json"]) == 0
    summary = strict_json_loads(capsys.readouterr().out)
    assert summary["without_added_parts"]["mass_kg"] == pytest.approx(1.535, rel=1e-15)
    assert summary["locked_joints"] == {f"iris__rotor_{i}_joint": 0.0 for i in range(4)}


def _iris_urdf() -> Path:
    (share,) = package_dirs()
    return Path(share) / "example-robot-data/robots/iris_description/robots/iris.urdf"


def test_iris_from_example_robot_data_as_it_is():
    iris = load_platform(bundled_platform("iris_io"))
    assert iris.urdf_path == _iris_urdf().resolve()
    assert iris.urdf_text == _iris_urdf().read_text()  # used as it is, not a copy
    mass, com, inertia = _full_model_at_lock(bundled_platform("iris_io"), _iris_urdf())
    airframe = iris.airframe
    _assert_close(airframe.mass, mass, "Iris mass")  # 1.5 + 0.015 IMU + 4 x 0.005 propellers
    _assert_close(airframe.mass, 1.535, "Iris mass from the URDF's numbers")
    _assert_close(airframe.com, com, "Iris CoM")
    _assert_close(airframe.inertia, inertia, "Iris inertia")
    assert [r.name for r in iris.legacy_rotors] == [f"iris__rotor_{i}" for i in range(4)]
    for rotor in iris.legacy_rotors:
        np.testing.assert_array_equal(rotor.axis, [0.0, 0.0, 1.0])
    assert iris.mass == pytest.approx(1.535 + 0.12, rel=1e-14)


def test_iris_urdf_without_locks_is_refused_naming_the_rotor_joints(tmp_path, capsys):
    text = bundled_platform("iris_io").read_text()
    start = text.index("\nlock_joints =")
    end = text.index("]", start) + 1
    (tmp_path / "iris.toml").write_text(text[:start] + text[end:])
    assert main(["check", str(tmp_path / "iris.toml")]) == 2
    err = capsys.readouterr().err
    assert "movable joints stay free: iris__rotor_0_joint" in err and "4 spin freely" in err


def test_iris_check_is_proven(capsys):
    assert main(["check", "iris_io"]) == 0
    out = capsys.readouterr().out
    assert "verdict: proven" in out


def test_default_envelope_asks_the_iris_for_no_more_than_its_rotors_give():
    """The Iris (7.07 N per rotor, thrust-to-weight 1.74) cannot give the shipped 2 weights: the
    default envelope's f3 stops where its most loaded rotor reaches its maximum (the mixer's own
    shares at zero torque), and Quad-IO's stays the shipped file's."""
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.platforms.model import bundled_platform, load_platform
    from ioext_pin.platforms.quadrotor import default_envelope

    iris = load_platform(bundled_platform("iris_io"))
    f3 = default_envelope(iris).ranges["f3"]
    top = iris.mixer() @ np.array([f3.hi * iris.weight, 0.0, 0.0, 0.0])
    assert f3.unit == "weight" and f3.lo == Envelope.default().ranges["f3"].lo
    assert max(top / 7.07) <= 1.0 and max(top / 7.07) > 1.0 - 1e-9
    assert 1.5 < f3.hi < 1.6
    assert default_envelope(load_platform(bundled_platform("quad_io"))).ranges["f3"] == \
        Envelope.default().ranges["f3"]
