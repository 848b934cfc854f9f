"""Issue 26: ``ioext verify`` of an aerial manipulator (:mod:`ioext_pin.linear.arm`).

The hover linearization of the simulator's closed loop (Pinocchio's plant, central
differences) has the designed error poles and a neutral zero dynamics; its Jacobian agrees with
the symbolic model's exact one (CasADi AD over the multibody code), an independent derivation.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.errors import ConfigError
from ioext_pin.linear.arm import linearize_arm
from ioext_pin.sim.scenario import load_scenario


def _scenario(platform: str):
    return load_scenario("scenario1", [f"platform={platform}", "noise=false",
                                       "ref_perturbation=false"])


@pytest.mark.parametrize("name, n, designed", [("borinot_fa2_com", 18, 15),
                                               ("hextilt_fa5_com", 24, 21)])
def test_cli_verify_manipulator(tmp_path, capsys, name, n, designed):
    out = tmp_path / "v"
    assert main(["verify", name, "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["verdict"] == "verified" and report["poles_matched"]
    assert len(report["designed_poles"]) == designed
    assert len(report["zero_dynamics"]) == n - designed
    assert max(report["pole_errors"]) < 1e-6
    assert report["jacobian_crosscheck"] < 1e-8
    assert all(abs(re) < 1e-6 for re, _ in report["zero_dynamics"])    # neutral: positions
    for f in report["files"]:
        assert (out / f).stat().st_size > 0
    arrays = np.load(out / "verify.npz")
    assert arrays["A"].shape == (n, n)


def test_arm_elsewhere_keeps_the_designed_poles():
    """The arm at another configuration (at rest, hovering): the same designed poles (the
    feedback linearization is exact wherever Gamma is regular)."""
    lin = linearize_arm(_scenario("hextilt_fa5_com"), joints={"j1": 0.3, "j2": 1.2, "j4": 0.3})
    assert lin.poles_matched and lin.crosscheck < 1e-8
    assert np.all(np.abs(lin.zero_dynamics.real) < 1e-6)
    with pytest.raises(ConfigError, match="did you mean 'j4'"):
        linearize_arm(_scenario("hextilt_fa5_com"), joints={"j44": 0.1})


def test_base_velocity_reading_has_no_hover_equilibrium(tmp_path, capsys):
    """Borinot's base-velocity reading (Condition 1 violated): the loop has no hover
    equilibrium with the arm at home; verify says so (undefined), exit 1."""
    assert main(["verify", "borinot_fa2", "--out", str(tmp_path / "v"), "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["verdict"].startswith("FAILED: undefined:")
    assert "not an equilibrium" in report["status"]


def test_verify_manipulator_refuses_plant(capsys):
    assert main(["verify", "borinot_fa2_com", "--plant", "quad_io"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--plant" in err
