"""``ioext check``: exit codes, human output, JSON keys, counterexamples, bad envelope files."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib

import pytest

from ioext_pin.cli import main
from ioext_pin.engine.envelope import DEFAULT_ENVELOPE


def _run(capsys, *args):
    code = main(["check", "--samples", "200", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_nominal_human_output(capsys):
    code, out, _ = _run(capsys)
    assert code == 0
    assert "relative degree  primary (vx, vy, vz, psi) = (3, 3, 3, 2)" in out
    assert "auxiliary (phi, theta) = (2, 2)" in out
    assert "Condition 1" in out and "Condition 2" in out
    assert out.strip().splitlines()[-2].startswith("verdict: satisfied")
    assert out.strip().splitlines()[-1].startswith("feasibility: feasible")


def test_json_keys(capsys):
    code, out, _ = _run(capsys, "--json", "--seed", "7")
    data = json.loads(out)
    assert code == 0 and data["verdict"] == "satisfied"
    assert data["relative_degree"]["primary"] == [3, 3, 3, 2]
    assert data["relative_degree"]["auxiliary"] == [2, 2]
    assert data["condition1"]["holds"] is True and data["condition1"]["violations"] == []
    c2 = data["condition2"]
    assert {"holds", "rank_min", "sigma_min", "cond_max", "worst_state"} <= set(c2)
    assert c2["rank_min"] == 6 and c2["sigma_min"] > 0
    assert set(c2["worst_state"]) == set(data["envelope"]["state"])
    assert data["samples"] == 200 and data["seed"] == 7
    assert data["envelope"]["state"]["phi"][1] == pytest.approx(1.0471975511965976)


@pytest.mark.parametrize("aux, order, inputs", [("static", 0, ("f1", "f2")),
                                                ("single_integrator", 1, ("df1", "df2"))])
def test_counterexample_fails(capsys, aux, order, inputs):
    code, out, _ = _run(capsys, "--aux", aux, "--json")
    data = json.loads(out)
    assert code == 1 and data["verdict"] == "violated"
    viol = data["condition1"]["violations"]
    assert {(v["output"], v["input"], v["order"]) for v in viol} == {
        (o, j, order) for o in ("vx", "vy", "vz") for j in inputs}
    assert all(v["value"] > 0.1 and "integrator" in v["repair"] for v in viol)
    code, out, _ = _run(capsys, "--aux", aux)
    assert code == 1 and "verdict: violated" in out and f"enters vx at order {order}" in out


def _envelope_text(**changes):
    text = DEFAULT_ENVELOPE.read_text()
    data = tomllib.loads(text)
    for key, value in changes.items():
        if value is None:
            del data["state"][key]
        else:
            data["state"][key] = value
    lines = ["[state]"] + [f"{k} = {json.dumps(v) if isinstance(v, list) else _inline(v)}"
                           for k, v in data["state"].items()]
    return "\n".join(lines) + "\n"


def _inline(table):
    return "{ " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in table.items()) + " }"


@pytest.mark.parametrize("text, message", [
    (_envelope_text(vx=None), "no range for state(s) vx"),
    (_envelope_text(vx=[1.0, -1.0]), "lo > hi"),
    (_envelope_text(bogus=[0.0, 1.0]), "unknown state name(s) bogus"),
    (_envelope_text(phi={"range": [-1, 1], "unit": "grad"}), "unknown unit"),
    (_envelope_text(vx=[0.0]), "range must be [lo, hi]"),
    ("[state\nvx = 1", "malformed TOML"),
])
def test_bad_envelope(capsys, tmp_path, text, message):
    path = tmp_path / "env.toml"
    path.write_text(text)
    code, _, err = _run(capsys, "--envelope", str(path))
    assert code == 2
    assert err.startswith("ioext: error: ") and message in err
    assert len(err.strip().splitlines()) == 1


def test_missing_files(capsys, tmp_path):
    code, _, err = _run(capsys, "--envelope", str(tmp_path / "nope.toml"))
    assert code == 2 and "not found" in err
    code, _, err = _run(capsys, str(tmp_path / "nope_platform.toml"))
    assert code == 2 and err.startswith("ioext: error: ")


def test_subprocess_exit_code():
    proc = subprocess.run([sys.executable, "-m", "ioext_pin", "check", "--aux", "static",
                           "--samples", "50"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "verdict: violated" in proc.stdout


def test_static_counterexample_prints_the_rho_gamma_is_built_at(capsys):
    """The Remark counterexample (static auxiliary inputs): its outputs have relative degree
    (1, 1, 1, 2) over the envelope, Theorem 1 builds Γ at the internal design's rho1
    (3, 3, 3, 2) and rho2; the printout names the rho Γ is evaluated at, and Γ's rows are the
    Lie derivatives L_G L_f^(r_i - 1) h_i at exactly that rho (second derivation with CasADi
    jacobians, not the engine's Lie chains)."""
    import casadi as ca
    import numpy as np

    from ioext_pin.platforms.quadrotor import load_problem

    code, out, _ = _run(capsys, "--aux", "static")
    assert code == 1
    assert "primary (vx, vy, vz, psi) = (1, 1, 1, 2)" in out       # over the envelope
    printed = re.search(r"Theorem 1 uses rho = \(([\d, ]+)\)", out).group(1)
    rho = tuple(int(r) for r in printed.split(","))
    assert f"Condition 2 (Gamma at rho = ({printed}) nonsingular)" in out
    problem = load_problem(None, aux="static")
    system = problem.system
    G = ca.horzcat(system.G1, system.G2)
    x0 = np.asarray(problem.default_envelope.sample(problem, 3, 1), float)
    gamma = ca.Function("g", [system.x], [problem.Gamma_fn(system.x)])
    for i, r in enumerate(rho):
        lie = system.h[i]
        for _ in range(r - 1):
            lie = ca.mtimes(ca.jacobian(lie, system.x), system.f)
        row = ca.Function("row", [system.x], [ca.mtimes(ca.jacobian(lie, system.x), G)])
        for x in x0:
            want = np.asarray(row(x)).ravel()
            got = np.asarray(gamma(x))[i]
            assert np.allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(want).max()))
    assert rho == (3, 3, 3, 2, 2, 2)
