"""Platform loading: quantities derived through Pinocchio, and one clear error per bad input."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.errors import ConfigError, PlatformError
from ioext_pin.platforms.model import URDF_DIR, bundled_platform, load_platform


def test_bundled_nominal_platform():
    p = load_platform()
    assert p.mass == pytest.approx(2.25)
    assert np.allclose(p.inertia, 0.0207 * np.eye(3))
    assert np.allclose(p.com, 0.0) and p.tip is None
    assert len(p.legacy_rotors) == 4 and len(p.auxiliary_rotors) == 2
    # legacy rotors: thrust along body +z, X layout (one per quadrant), alternating spin
    assert all(np.allclose(r.axis, [0, 0, 1]) for r in p.legacy_rotors)
    quadrants = {(np.sign(r.position[0]), np.sign(r.position[1])) for r in p.legacy_rotors}
    assert len(quadrants) == 4
    assert sum(r.spin for r in p.legacy_rotors) == 0
    # auxiliary wrench is exactly the paper's f1 e1 + f2 e2 (force, no torque about the CoM)
    # (to 8 ulps of the unit force: the columns come through the mounting's rotations)
    assert np.allclose(p.auxiliary_wrench, np.vstack([np.eye(3)[:, :2], np.zeros((3, 2))]),
                       rtol=0, atol=8 * np.finfo(float).eps)
    # yaw torques of the legacy rotors come from the drag coefficient with alternating signs
    assert np.allclose(np.abs(p.legacy_wrench[5]), 0.016)


@pytest.mark.parametrize("variant,com_y",
                         [("quad_io_tool", 0.0), ("quad_io_tool_tip", 0.025 / 2.3)])
def test_tool_variants(variant, com_y):
    p = load_platform(bundled_platform(variant))
    assert p.mass == pytest.approx(2.30)
    assert np.allclose(p.tip, [0, 0.5, 0])
    assert np.allclose(p.com, [0, com_y, 0], atol=1e-12)
    # parallel-axis theorem, computed by hand for the tip variant: a point mass 0.05 kg at 0.5 m
    if variant == "quad_io_tool_tip":
        d_tip, d_base = 0.5 - com_y, com_y
        ixx = 0.0207 + 1e-6 + 0.05 * d_tip**2 + 2.25 * d_base**2
        assert p.inertia[0, 0] == pytest.approx(ixx, rel=1e-12)
        assert p.inertia[1, 1] == pytest.approx(0.0207 + 1e-6, rel=1e-12)


def test_wrench_per_thrust_definition():
    p = load_platform()
    r = p.legacy_rotors[0]
    w = r.wrench_per_thrust(np.zeros(3))
    assert np.allclose(w[:3], r.axis)
    assert np.allclose(w[3:], np.cross(r.position, r.axis) - r.spin * 0.016 * r.axis)


def test_mismatch_is_validated_and_applied():
    p = load_platform()
    q = p.with_mismatch(0.1, np.diag([0.2, -0.1, 0.0]))
    assert q.mass == pytest.approx(2.475)
    assert np.allclose(np.diag(q.inertia), 0.0207 * np.array([1.2, 0.9, 1.0]))
    assert q.model.inertias[1].mass == pytest.approx(2.475)
    assert p.mass == pytest.approx(2.25)  # immutable original
    for bad in [(1.0, None), (0.1, np.array([[0, 1.0, 0], [0, 0, 0], [0, 0, 0]])),
                (0.0, 1.5 * np.eye(3))]:
        with pytest.raises(ConfigError):
            p.with_mismatch(*bad)


def _write_platform(tmp_path: Path, urdf_text: str | None = None,
                    toml_text: str | None = None) -> Path:
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(urdf_text if urdf_text is not None else (URDF_DIR / "quad_io.urdf").read_text())
    toml = (URDF_DIR / "quad_io.toml").read_text().replace('urdf = "quad_io.urdf"',
                                                            'urdf = "robot.urdf"')
    path = tmp_path / "robot.toml"
    path.write_text(toml if toml_text is None else toml_text(toml))
    return path


BASE_URDF = (URDF_DIR / "quad_io.urdf").read_text()
BAD_CASES = {
    "missing platform file": (None, None, "no such file"),
    "malformed toml": (None, lambda t: t + "\n[[[broken", "invalid TOML"),
    "missing urdf key": (None, lambda t: re.sub(r'(?m)^urdf = .*$', "", t), "missing key 'urdf'"),
    "missing urdf file": (None, lambda t: t.replace("robot.urdf", "absent.urdf"),
                          "URDF file not found"),
    "malformed urdf": ("<robot name='x'><link name=", None, "malformed URDF"),
    "unknown frame": (None, lambda t: t.replace('"aux_y"', '"aux_z"'), "frame 'aux_z'"),
    "non-positive mass": (BASE_URDF.replace('<mass value="2.25"/>', '<mass value="-1"/>'), None,
                          "link 'base_link' has mass -1.0"),
    "inertia not positive definite": (
        BASE_URDF.replace('ixx="0.0207"', 'ixx="-0.0207"'), None, "not positive definite"),
    "zero-length axis": (None, lambda t: t.replace('frame = "aux_x"',
                                                   'frame = "aux_x"\naxis = [0, 0, 0]'),
                         "axis of zero length"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_input_gives_one_clear_line(tmp_path, case, capsys):
    urdf_text, toml_edit, needle = BAD_CASES[case]
    path = _write_platform(tmp_path, urdf_text, toml_edit)
    if case == "missing platform file":
        path = tmp_path / "absent.toml"
    with pytest.raises(PlatformError) as info:
        load_platform(path)
    message = str(info.value)
    assert needle in message and "\n" not in message
    assert str(tmp_path) in message  # names the file
    assert main(["platform", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ioext: error:") and needle in err and "Traceback" not in err


def test_platform_cli_json_and_subprocess():
    out = subprocess.run([sys.executable, "-m", "ioext_pin", "platform", "--json",
                          str(bundled_platform("quad_io_tool"))], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout)
    assert summary["mass_kg"] == pytest.approx(2.3)
    assert summary["tool_tip_m"] == pytest.approx([0, 0.5, 0])
    assert len(summary["rotors"]) == 6
    bad = subprocess.run([sys.executable, "-m", "ioext_pin", "platform", "nowhere.toml"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
