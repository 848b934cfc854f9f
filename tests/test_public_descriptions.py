"""A public multirotor description as it is (issue 25): RotorS's AscTec Firefly hexacopter
(``tests/data/rotors_description``, Apache-2.0, see its NOTICE), a xacro with a ``namespace``
argument and six propellers on ``continuous`` joints, with two auxiliary rotors by placement
(``tests/data/firefly_io.toml``)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ioext_pin.cli import main
from ioext_pin.outputs import strict_json_loads
from ioext_pin.platforms.model import load_platform
from ioext_pin.platforms.xacro_files import expand_xacro

DATA = Path(__file__).parent / "data"


@pytest.fixture()
def firefly(tmp_path: Path) -> Path:
    """The platform file and the description package copied into a folder of their own."""
    shutil.copytree(DATA / "rotors_description", tmp_path / "rotors_description")
    shutil.copy(DATA / "firefly_io.toml", tmp_path / "firefly_io.toml")
    return tmp_path / "firefly_io.toml"


def test_unlocked_rotor_joints_are_named_with_the_line_that_locks_them(firefly, capsys):
    text = "\n".join(line for line in firefly.read_text().splitlines()
                     if not line.startswith("lock_joints"))
    firefly.write_text(text + "\n")
    assert main(["check", str(firefly)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "6 spin freely: rotor joints" in err
    assert 'lock_joints = ["firefly/rotor_0_joint", ' in err


def test_locked_firefly_matches_pinocchios_full_model(firefly):
    """Mass, CoM and inertia of the locked model (URDF only) against Pinocchio's full model of
    the expanded URDF (free flyer + six propeller joints) at the lock configuration q = 0, to 12
    digits; the file's own numbers: 1.5 kg body + 6 x 5 g propellers on a 0.215 m arm."""
    platform = load_platform(firefly)
    urdf = expand_xacro(firefly.parent / "rotors_description/urdf/firefly.xacro",
                        {"namespace": "firefly"})
    full = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    data = full.createData()
    q = pin.neutral(full)
    assert full.nv == 12 and len(platform.locked_joints) == 6
    com = pin.centerOfMass(full, data, q)
    pin.ccrba(full, data, q, np.zeros(full.nv))
    airframe = platform.airframe
    assert airframe is not None
    assert math.isclose(pin.computeTotalMass(full), 1.53, rel_tol=1e-12)
    assert math.isclose(airframe.mass, pin.computeTotalMass(full), rel_tol=1e-12)
    np.testing.assert_allclose(airframe.com, com, rtol=0, atol=1e-12)
    np.testing.assert_allclose(airframe.inertia, data.Ig.inertia, rtol=1e-12, atol=1e-15)
    axes = np.array([r.axis for r in platform.legacy_rotors])
    np.testing.assert_allclose(axes, np.tile([0.0, 0.0, 1.0], (6, 1)), atol=1e-15)
    radii = [np.hypot(*r.position[:2]) for r in platform.legacy_rotors]
    np.testing.assert_allclose(radii, 0.215, rtol=1e-9)


def test_firefly_checks_and_flies_scenario1(firefly, tmp_path, capsys):
    assert main(["check", str(firefly), "--json"]) == 0
    data = strict_json_loads(capsys.readouterr().out)
    assert data["verdict"] == "proven" and data["feasibility"]["status"] == "feasible"
    # 6.003 N per rotor (motor_constant 8.54858e-06 x 838^2): the envelope's f3 stops where the
    # most loaded rotor reaches it
    top = max(r["demand_N"][1] for r in data["envelope_thrust"]["rotors"][:6])
    assert 6.003 * (1 - 1e-9) < top <= 6.003
    out = tmp_path / "run"
    assert main(["simulate", "scenario1", "--set", f"platform={firefly}", "--set", "duration=5",
                 "--json", "--out", str(out)]) == 0
    run = strict_json_loads(capsys.readouterr().out)
    assert [r["status"] for r in run["runs"]] == ["completed"]
