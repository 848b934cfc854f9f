"""The same fact with the same word and exit code on every command, for two platforms that are
not ours, written here:

- the paper's quadrotor with only the x-axis auxiliary rotor and the outputs ``[v, psi, phi]``:
  Γ is exactly singular at hover (``det Γ = 0``), so every command that evaluates the design
  says ``singular`` and exits 1 (never 2, the bad-input code, nor 3);
- a Crazyflie-sized vehicle (30 g, rotors 0..0.15 N, auxiliary rotors +-0.05 N) carrying
  auxiliary motors: its design holds (``check``, ``map``, ``verify`` positive) but under the
  scenarios' actuation noise (sized for the 2.25 kg Quad-IO) its flights are stopped by the
  attitude limit after 0.12 s, and every command that flies it says ``stopped by
  limits.max_attitude_deg`` and exits 1 (the demo records it among its failures)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from _platform_files import bundled_text

from ioext_pin.cli import main

CRAZYFLIE_URDF = """<?xml version="1.0"?>
<robot name="crazyflie_io">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="1.4e-5" ixy="0" ixz="0" iyy="1.4e-5" iyz="0" izz="2.2e-5"/>
    </inertial>
  </link>
</robot>
"""


def _rotor(role: str, name: str, xyz: list[float], axis: list[float], spin: str, drag: float,
           limits: tuple[float, float]) -> str:
    return (f'\n[[{role}_rotors]]\nname = "{name}"\nparent = "base_link"\nxyz = {xyz}\n'
            f'axis = {axis}\nspin = "{spin}"\ndrag_torque_per_thrust = {drag}\n'
            f"thrust_min = {limits[0]}\nthrust_max = {limits[1]}\n")


def crazyflie_platform(folder: Path) -> Path:
    """A 30 g quadrotor (arms 46 mm) with two auxiliary motors through its CoM (+x, +y)."""
    (folder / "crazyflie_io.urdf").write_text(CRAZYFLIE_URDF)
    text = ('name = "Crazyflie-IO"\nurdf = "crazyflie_io.urdf"\nbase_link = "base_link"\n'
            "gravity = 9.81\n")
    for name, x, y, spin in (("m1", 0.0325, 0.0325, "ccw"), ("m2", -0.0325, 0.0325, "cw"),
                             ("m3", -0.0325, -0.0325, "ccw"), ("m4", 0.0325, -0.0325, "cw")):
        text += _rotor("legacy", name, [x, y, 0.0], [0.0, 0.0, 1.0], spin, 0.006, (0.0, 0.15))
    text += _rotor("auxiliary", "aux_x", [-0.04, 0.0, 0.0], [1.0, 0.0, 0.0], "ccw", 0.0,
                   (-0.05, 0.05))
    text += _rotor("auxiliary", "aux_y", [0.0, -0.04, 0.0], [0.0, 1.0, 0.0], "ccw", 0.0,
                   (-0.05, 0.05))
    path = folder / "crazyflie_io.toml"
    path.write_text(text)
    return path


def singular_platform(folder: Path) -> Path:
    """The bundled one-auxiliary-rotor quadrotor (thrust along +x) with the output phi."""
    text = bundled_text("quad_io_single").replace('auxiliary = ["theta"]', 'auxiliary = ["phi"]')
    assert 'auxiliary = ["phi"]' in text
    path = folder / "x_rotor_phi.toml"
    path.write_text(text)
    return path


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("verdicts")


# -- fast: the design commands ----------------------------------------------------------------
def test_singular_design_verify_and_export_say_singular_exit_1(folder, capsys) -> None:
    platform = str(singular_platform(folder))
    code, out, err = _run(capsys, "verify", platform, "--quick", "--out", str(folder / "v"))
    assert code == 1 and "singular at hover" in err and "FAILED" in out
    report = json.loads((folder / "v" / "verify.json").read_text())
    assert report["passed"] is False and report["status"].startswith("singular at hover")
    assert "phi 0" in report["status"] and "f3 17.66" in report["status"]
    code, out, err = _run(capsys, "export", platform, "--json", "--out", str(folder / "e"))
    assert code == 1 and "singular at the hover trim" in err
    payload = json.loads(out)
    assert payload["exported"] is False and payload["check"]["verdict"] == "violated"
    hover = [p for p in payload["check"]["condition2"]["operating_points"]
             if p["name"] == "hover trim"]
    assert {p["matrix"]: p["status"] for p in hover} == {"Gamma": "singular"}
    assert hover[0]["state"]["f3"] == pytest.approx(17.658, rel=1e-12)
    code, out, err = _run(capsys, "map", platform, "--x", "phi", "--y", "theta", "--res", "16",
                          "--no-worst-case", "--out", str(folder / "m"))
    assert code == 1 and "singular" in out + err


def test_singular_design_simulate_says_singular_at_t0_exit_1(folder, capsys) -> None:
    platform = str(singular_platform(folder))
    code, out, err = _run(capsys, "simulate", "scenario1", "--set", f"platform={platform}",
                          "--set", "duration=0.5", "--json", "--out", str(folder / "s"))
    assert code == 1
    run = json.loads(out)["runs"][0]
    assert run["status"].startswith("singular at t = 0.000 s: cond(Gamma)")
    assert "non-finite" not in run["status"] and "singular at t = 0.000 s" in err


def test_singular_design_check_says_violated_singular_at_the_hover_trim_exit_1(folder, capsys):
    code, out, err = _run(capsys, "check", str(singular_platform(folder)), "--json")
    assert code == 1
    data = json.loads(out)
    assert data["verdict"] == "violated" and data["condition2"]["status"] == "violated"
    hover = data["condition2"]["operating_points"][0]
    assert hover["name"] == "hover trim" and hover["status"] == "singular"
    assert hover["state"]["f3"] == pytest.approx(17.658, rel=1e-12)
    code, out, err = _run(capsys, "check", str(singular_platform(folder)))
    assert code == 1 and "Gamma singular at the hover trim" in out


def test_hover_verdict_is_the_checks_for_both_matrices(folder) -> None:
    """verify's and export's hover verdict (:func:`hover_checks`) is the check's first operating
    point, for Γ and for the internal A, with numpy's smallest singular values there."""
    import numpy as np

    from ioext_pin.engine.hover_trim import hover_checks, hover_singularity
    from ioext_pin.engine.theorem import check
    from ioext_pin.platforms.quadrotor import load_problem

    problem = load_problem(singular_platform(folder))
    gamma, internal = hover_checks(problem)
    cert = check(problem, samples=50, seed=0).certificate
    for pt, ref in ((gamma, cert.gamma.points[0]), (internal, cert.internal.points[0])):
        assert (pt.name, pt.matrix, pt.status, pt.state) == (ref.name, ref.matrix, ref.status,
                                                             ref.state)
    assert (gamma.matrix, gamma.status) == ("Gamma", "singular")
    assert (internal.matrix, internal.status) == ("internal A", "nonsingular")
    x = np.array([internal.state[n] for n in problem.state_names])
    s = np.linalg.svd(problem.internal_A(x), compute_uv=False)[-1]
    assert abs(internal.sigma_min - s) <= 1e-12 * s
    assert np.linalg.svd(problem.Gamma(x), compute_uv=False)[-1] <= 1e-12
    assert hover_singularity(problem).startswith("singular at hover: Gamma equilibrated")
    assert hover_singularity(load_problem()) is None


def test_demo_check_stage_quotes_the_checks_verdicts(folder, capsys) -> None:
    """The demo's check stage reads ``check.json`` (its standard output, JSON: no last line to
    quote): Theorem 1's failing operating point and feasibility's rotor, in the check's words."""
    from ioext_pin.stage_verdicts import stage_verdict

    code, out, _ = _run(capsys, "check", str(singular_platform(folder)), "--json")
    (folder / "check.json").write_text(out)
    verdict = stage_verdict("check", code, folder, ["}"])
    assert verdict["status"] == "failed"
    assert len(verdict["reasons"]) == 1 and verdict["reasons"][0].startswith(
        "Theorem 1 violated: Gamma singular at the hover trim (f3=17.66")
    heavy = bundled_text("quad_io").replace("thrust_min = 0.0\nthrust_max = 12.0",
                                            "thrust_min = 6.0\nthrust_max = 12.0")
    (folder / "heavy.toml").write_text(heavy)
    code, out, _ = _run(capsys, "check", str(folder / "heavy.toml"), "--json")
    (folder / "check.json").write_text(out)
    reasons = stage_verdict("check", code, folder, ["}"])["reasons"]
    assert code == 1 and len(reasons) == 1 and reasons[0].startswith("infeasible: rotor ")
    assert "below its minimum 6 N" in reasons[0]


# -- slow: the flights, export --verify and the demo -------------------------------------------
def _short_demo(monkeypatch: pytest.MonkeyPatch, keys: tuple[str, ...]) -> None:
    """The demo with only the stages ``keys`` (and its report): the same command, fewer parts
    (the others are scheduled as if done; the report lists them as missing)."""
    from ioext_pin import pipeline

    keep = set(keys) | {"report"}
    skipped = {s.key for s in pipeline.STAGES} - keep
    schedule = pipeline.schedule
    monkeypatch.setattr(pipeline, "schedule", lambda done, started, *plan: [
        s for s in schedule(done | skipped, started | skipped, *plan) if s.key in keep])


@pytest.mark.slow
def test_singular_design_every_command_gives_the_same_fact(folder, capsys, monkeypatch):
    """Issue 22: the singular-at-hover design through check, map, verify, simulate, export
    --verify and demo in one test: each says singular (at the hover trim / at hover / at t = 0)
    with exit 1, none exits 2 or 3 (the fast tests above read each command's details)."""
    platform = str(singular_platform(folder))
    code, out, err = _run(capsys, "check", platform)
    assert code == 1 and "Gamma singular at the hover trim" in out
    code, out, err = _run(capsys, "map", platform, "--x", "phi", "--y", "theta", "--res", "16",
                          "--no-worst-case", "--out", str(folder / "all_m"))
    assert code == 1 and "singular" in out + err
    code, out, err = _run(capsys, "verify", platform, "--quick", "--out", str(folder / "all_v"))
    assert code == 1 and "singular at hover" in err
    code, out, err = _run(capsys, "simulate", "scenario1", "--set", f"platform={platform}",
                          "--set", "duration=0.5", "--out", str(folder / "all_s"))
    assert code == 1 and "singular at t = 0.000 s" in out + err
    code, out, err = _run(capsys, "export", platform, "--verify", "--duration", "1",
                          "--bench-calls", "0", "--out", str(folder / "ev"))
    assert code == 1 and "singular at the hover trim" in err
    _short_demo(monkeypatch, ("check", "verify", "scenario1"))
    code, out, err = _run(capsys, "demo", platform, "--quick", "--jobs", "1", "--out",
                          str(folder / "d"))
    assert code == 1 and "internal error" not in err
    log = json.loads((folder / "d" / "logs" / "stages.json").read_text())
    assert log["failed"] is True and (folder / "d" / "report.html").is_file()
    stages = log["stages"]
    assert stages["check"]["status"] == "failed" and stages["check"]["exit"] == 1
    assert stages["check"]["reasons"][0].startswith(
        "Theorem 1 violated: Gamma singular at the hover trim (f3=17.66")
    assert stages["verify"]["status"] == "failed" and stages["verify"]["exit"] == 1
    assert "singular at hover" in stages["verify"]["reasons"][0]
    s1 = stages["scenario1"]
    assert s1["status"] == "failed" and s1["runs"]["quad-io"] == {"singular": 10}
    assert any("singular at t = 0.000 s" in r for r in s1["reasons"])
    assert {f["stage"] for f in log["failures"]} >= {"verify", "scenario1"}
    page = (folder / "d" / "report.html").read_text()         # the failure opens the report
    banner = page[page.index('id="failures"'):page.index('id="theorem"')]
    assert "stage verify failed: the design is singular at hover" in banner
    assert 'class="verdict bad" id="theorem"' in page and "singular at the hover trim" in page


@pytest.mark.slow
def test_crazyflie_flights_are_stopped_by_the_attitude_limit_everywhere(folder, capsys,
                                                                        monkeypatch):
    platform = str(crazyflie_platform(folder))
    code, out, err = _run(capsys, "check", platform)
    assert code == 0 and "verdict: proven" in out
    code, out, err = _run(capsys, "map", platform, "--x", "phi", "--y", "theta", "--res", "16",
                          "--no-worst-case", "--out", str(folder / "cm"))
    assert code == 0 and "singular 0.00%" in out and "singular set: empty" in out
    code, out, err = _run(capsys, "verify", platform, "--quick", "--out", str(folder / "cv"))
    assert code == 0 and "verdict: PASSED" in out
    code, out, err = _run(capsys, "simulate", "scenario1", "--set", f"platform={platform}",
                          "--set", "duration=2", "--json", "--out", str(folder / "cs"))
    status = json.loads(out)["runs"][0]["status"]
    assert code == 1 and status.startswith("stopped by limits.max_attitude_deg at t = 0.1")
    code, out, err = _run(capsys, "export", platform, "--verify", "--duration", "2",
                          "--bench-calls", "0", "--out", str(folder / "ce"))
    assert code == 1 and "-> FAILED: the closed loop is stopped by limits.max_attitude_deg" in out
    assert "ioext: verify: closed loop scenario1 stopped by limits.max_attitude_deg" in err
    _short_demo(monkeypatch, ("scenario1",))
    code, out, err = _run(capsys, "demo", platform, "--quick", "--jobs", "1", "--out",
                          str(folder / "cd"))
    assert code == 1 and "internal error" not in err
    log = json.loads((folder / "cd" / "logs" / "stages.json").read_text())
    s1 = log["stages"]["scenario1"]
    assert s1["status"] == "failed" and s1["runs"]["quad-io"] == {"stopped": 10}
    assert "stopped by limits.max_attitude_deg" in s1["reasons"][1]
