"""Issue 26: ``ioext map`` of Γ over an aerial manipulator's states (joint angles among them).

The compiled map at grid points against NumPy's SVD of the engine's Γ (CasADi VM), and the
stretched elbow of Borinot's arm (``q_j2 = 0``) found as the singular line of the map.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.platforms.manipulator_problem import load_manipulator_problem


def test_map_over_joint_and_attitude_finds_the_stretched_elbow(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["map", "borinot_fa2_com", "--x", "q_j2", "--y", "theta", "--range-x",
                 "-0.5:1.6", "--range-y", "-0.5:0.5", "--res", "43", "--no-worst-case",
                 "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["x"] == "q_j2" and data["y"] == "theta"
    grid = np.load(out / data["files"]["npz"])
    xs, ys, gamma = grid["xs"], grid["ys"], grid["gamma"]          # gamma[iy, ix]
    problem = load_manipulator_problem("borinot_fa2_com")
    x0 = grid["base_state"]
    names = list(grid["state_names"])
    ix, iy = names.index("q_j2"), names.index("theta")
    for i, j in [(0, 0), (10, 30), (21, 21), (42, 5)]:
        x = x0.copy()
        x[ix], x[iy] = xs[j], ys[i]
        s = np.linalg.svd(problem.Gamma(x), compute_uv=False)
        assert gamma[i, j] == pytest.approx(s[-1], rel=1e-9)
    column = np.argmin(np.abs(xs))                      # the stretched elbow q_j2 = 0
    assert abs(xs[column]) < 1e-12
    # the stretched arm: sigma_min four orders below the map's median (Gamma is not exactly
    # singular there: the base's inputs still reach the arm's direction, weakly)
    assert gamma[:, column].max() < 1e-4 * np.median(gamma)
    assert np.unravel_index(np.argmin(gamma), gamma.shape)[1] == column
    assert gamma[:, xs > 0.3].min() > 1e-2 * np.median(gamma)


def test_map_manipulator_refuses_mount(capsys):
    assert main(["map", "borinot_fa2_com", "--mount"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--mount" in err
