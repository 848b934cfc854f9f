"""``ioext check`` on platforms with known answers (issue 22): operating points checked exactly,
the proof's three answers, feasibility as a verdict, and the sampled statistics against numpy."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _platform_files import bundled_text, rotor_table

from ioext_pin.cli import main
from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.theorem import check
from ioext_pin.platforms.quadrotor import load_problem


def _run(capsys, *args):
    code = main(["check", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def _without_aux(text: str) -> str:
    return text[:text.index("[[auxiliary_rotors]]")]


@pytest.fixture
def phi_x_only(tmp_path):
    """The paper's quadrotor with only the x-axis auxiliary rotor and outputs [v, psi, phi]:
    Γ is exactly singular at hover (the aux force along body x cannot roll the body)."""
    text = bundled_text("quad_io")
    aux_y = text.index('[[auxiliary_rotors]]\nframe = "aux_y"')
    path = tmp_path / "phi_x.toml"
    path.write_text(text[:aux_y] + '\n[outputs]\nauxiliary = ["phi"]\n')
    return path


@pytest.fixture
def both_along_x(tmp_path):
    """Two auxiliary rotors both along body +x (offset along y): det Γ = e3 . (a1 x a2) / ... = 0
    at every state (the closed form's structural singularity)."""
    text = _without_aux(bundled_text("quad_io"))
    for name, y in (("aux_a", 0.1), ("aux_b", -0.1)):
        text += rotor_table("auxiliary", name, limits=(-8.0, 8.0), parent="base_link",
                            xyz=(0.0, y, 0.0), axis=(1.0, 0.0, 0.0))
    path = tmp_path / "both_x.toml"
    path.write_text(text)
    return path


def test_singular_at_hover_is_violated_with_the_state(capsys, phi_x_only):
    code, out, _ = _run(capsys, str(phi_x_only), "--samples", "200")
    assert code == 1
    assert "hover trim: Gamma singular" in out
    last = [ln for ln in out.splitlines() if ln.startswith("verdict:")][0]
    assert last.startswith("verdict: violated") and "hover trim" in last and "f3=22.07" in last
    code, out, _ = _run(capsys, str(phi_x_only), "--samples", "200", "--json")
    data = json.loads(out)
    assert code == 1 and data["verdict"] == "violated"
    hover = data["condition2"]["operating_points"][0]
    assert hover["name"] == "hover trim" and hover["status"] == "singular"
    # independent: numpy's SVD of Γ at the printed state
    problem = load_problem(phi_x_only)
    x = np.array([hover["state"][n] for n in problem.state_names])
    assert np.linalg.svd(problem.Gamma(x), compute_uv=False)[-1] <= 1e-9


def test_both_rotors_along_x_violated_everywhere(capsys, both_along_x):
    problem = load_problem(both_along_x)
    report = check(problem, samples=500, seed=3)
    assert report.status == "violated" and report.condition2.rank_min < 6
    X = problem.default_envelope.sample(problem, 500, 3)
    mats = np.stack([problem.Gamma(x) for x in X])
    s = np.linalg.svd(mats, compute_uv=False)
    assert np.all(s[:, -1] <= 1e-9 * s[:, 0])   # singular at every sample
    code, out, _ = _run(capsys, str(both_along_x), "--samples", "200", "--prove",
                        "--budget", "2")
    assert code == 1 and "Gamma singular" in out and "verdict: violated" in out


def test_proof_of_pvtol_style_answer_in_json(capsys, phi_x_only):
    """--prove on a violated platform still reports the operating point first; the JSON carries
    status, bound and proof fields."""
    code, out, _ = _run(capsys, str(phi_x_only), "--samples", "100", "--prove", "--budget",
                        "1", "--json")
    data = json.loads(out)
    assert code == 1 and data["method"] == "proof"
    c2 = data["condition2"]
    assert c2["status"] == "violated" and c2["bound"] is None
    assert {"status", "bound", "bound_raw", "proof", "operating_points"} <= set(c2)


def test_sampled_statistics_are_numpys_smallest_singular_values():
    problem = load_problem()
    report = check(problem, samples=300, seed=11)
    X = problem.default_envelope.sample(problem, 300, 11)
    s = np.linalg.svd(np.stack([problem.Gamma(x) for x in X]), compute_uv=False)[:, -1]
    got = report.condition2.sigma_min
    for value, ref in zip(got, (s.min(), np.median(s), s.max())):
        assert abs(value - ref) <= 1e-12 * ref
    a = np.linalg.svd(np.stack([problem.internal_A(x) for x in X]), compute_uv=False)[:, -1]
    assert abs(report.internal.sigma_min[0] - a.min()) <= 1e-12 * a.min()


def test_zero_thrust_envelope_is_violated_not_condition1_alone(capsys, tmp_path):
    """f3 = 0 everywhere: Condition 1 holds, Γ is undefined: violated, exit 1."""
    text = open(str(Envelope.default().source)).read()
    env = tmp_path / "f3_zero.toml"
    env.write_text(text.replace('f3 = { range = [0.3, 2.0], unit = "weight" }', "f3 = [0.0, 0.0]"))
    code, out, _ = _run(capsys, "--envelope", str(env), "--samples", "100")
    assert code == 1 and "verdict: violated" in out
    assert "Condition 1" in out and "-> holds (exactly)" in out


def _feasibility_platform(tmp_path, legacy_limits: tuple[float, float]):
    text = bundled_text("quad_io").replace("thrust_min = 0.0\nthrust_max = 12.0",
                                           f"thrust_min = {legacy_limits[0]}\n"
                                           f"thrust_max = {legacy_limits[1]}")
    path = tmp_path / "limits.toml"
    path.write_text(text)
    return path


def test_legacy_lower_limit_makes_check_infeasible(capsys, tmp_path):
    """Hover trim 5.52 N per legacy rotor against a minimum of 6 N: infeasible, exit 1, the
    rotor and the numbers named; Theorem 1's verdict still readable on its own."""
    path = _feasibility_platform(tmp_path, (6.0, 12.0))
    code, out, _ = _run(capsys, str(path), "--samples", "100")
    assert code == 1
    line = [ln for ln in out.splitlines() if ln.startswith("feasibility:")][0]
    assert "infeasible" in line and "rotor_front_left: hover trim 5.518 N below its minimum 6 N" \
        in line
    assert any(ln.startswith("verdict: proven") for ln in out.splitlines())
    code, out, _ = _run(capsys, str(path), "--samples", "100", "--json")
    data = json.loads(out)
    assert code == 1 and data["verdict"] == "proven"
    assert data["feasibility"]["status"] == "infeasible"


def test_upper_limit_and_feasible_platform(capsys, tmp_path):
    path = _feasibility_platform(tmp_path, (0.0, 5.0))
    code, out, _ = _run(capsys, str(path), "--samples", "100")
    assert code == 1 and "above its maximum 5 N" in out
    code, out, _ = _run(capsys, "--samples", "100")
    assert code == 0 and "feasibility: feasible" in out


def test_operating_points_in_an_envelope_file(capsys, tmp_path):
    text = open(str(Envelope.default().source)).read()
    good = tmp_path / "points.toml"
    good.write_text(text + '\n[operating_points.cruise]\nvx = 4.0\n'
                           'theta = { value = -10, unit = "deg" }\n')
    code, out, _ = _run(capsys, "--envelope", str(good), "--samples", "100")
    assert code == 0 and "cruise: Gamma nonsingular" in out and "theta=-0.1745" in out
    bad = tmp_path / "outside.toml"
    bad.write_text(text + "\n[operating_points.far]\nvx = 40.0\n")
    code, _, err = _run(capsys, "--envelope", str(bad))
    assert code == 2 and "outside the envelope" in err
    typo = tmp_path / "typo.toml"
    typo.write_text(text + "\n[operating_points.p]\nvx = { valu = 1.0 }\n")
    code, _, err = _run(capsys, "--envelope", str(typo))
    assert code == 2 and "unknown key 'valu'" in err


def test_violated_proof_is_strict_json(capsys, tmp_path):
    """A proof that finds a counterexample (envelope f3 reaching 0: the internal A is singular
    there) writes strict JSON with the counterexample's state."""
    text = open(str(Envelope.default().source)).read()
    env = tmp_path / "f3_to_zero.toml"
    env.write_text(text.replace('f3 = { range = [0.3, 2.0], unit = "weight" }',
                                "f3 = [-1.0, 40.0]"))
    code, out, _ = _run(capsys, "--envelope", str(env), "--samples", "50", "--prove",
                        "--budget", "3", "--json")
    data = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    assert code == 1 and data["verdict"] == "violated"
    proofs = [data[k]["proof"] for k in ("condition2", "internal_A") if data[k]["proof"]]
    cex = [p["counterexample"] for p in proofs if p["status"] == "violated"]
    assert cex and abs(cex[0]["state"]["f3"]) < 1.0


def test_exhausted_budget_is_undecided_on_the_cli(capsys):
    """Quad-IO's Γ over the default envelope is not proven in 0.2 CPU s: the verdict is
    undecided (exit 1) with the open volume, never proven."""
    code, out, _ = _run(capsys, "--prove", "--budget", "0.2", "--samples", "100", "--json")
    data = json.loads(out)
    assert code == 1 and data["verdict"] == "undecided"
    c2 = data["condition2"]
    assert c2["status"] == "undecided"
    assert c2["proof"]["status"] == "undecided" and c2["proof"]["open_fraction"] > 0
    code, out, _ = _run(capsys, "--prove", "--budget", "0.2", "--samples", "100")
    last = [ln for ln in out.splitlines() if ln.startswith("verdict:")][0]
    assert code == 1 and last.startswith("verdict: undecided") and "Gamma UNDECIDED" in out


def test_the_proof_is_the_default_and_a_sample_is_never_green(capsys):
    """``check`` proves by default (``--prove`` is an alias that changes nothing); ``--no-prove``
    can only show a violation: no failure on the samples is undecided, exit 1, never proven."""
    code, out, _ = _run(capsys, "--samples", "100", "--json")
    default = json.loads(out)
    assert code == 0 and default["verdict"] == "proven" and default["method"] == "proof"
    code, out, _ = _run(capsys, "--samples", "100", "--prove", "--json")
    alias = json.loads(out)
    assert code == 0 and alias["condition2"]["bound"] == default["condition2"]["bound"]
    code, out, _ = _run(capsys, "--samples", "100", "--no-prove", "--json")
    sampled = json.loads(out)
    assert code == 1 and sampled["verdict"] == "undecided" and sampled["method"] == "samples"
    assert sampled["condition2"]["holds"] is False and sampled["condition2"]["proof"] is None
    code, out, _ = _run(capsys, "--samples", "100", "--no-prove")
    last = [ln for ln in out.splitlines() if ln.startswith("verdict:")][0]
    assert code == 1 and last.startswith("verdict: undecided")
    assert "no failure in 100 samples" in last and "a sample, not a proof" in last
    code, _, err = _run(capsys, "--prove", "--no-prove")
    assert code == 2 and "not allowed with" in err


def test_a_sample_is_singular_by_the_operating_points_criterion():
    """A sampled matrix of condition number 1e7 has full rank by the relative 1e-9 rank test
    but equilibrated sigma_min 1e-7 <= 1e-6: the sampled statistics do not hold (the same
    matrix at an operating point is singular); 1e5 holds. Values against numpy's SVD."""
    import casadi as ca

    from ioext_pin.engine.operating import SINGULAR_SIGMA, check_point
    from ioext_pin.engine.theorem import _matrix_stats

    X = np.zeros((3, 2))
    for small, holds in ((1e-7, False), (1e-5, True)):
        mats = np.stack([np.diag([1.0, small]), np.diag([0.5, 1.0]), np.eye(2)])
        stats = _matrix_stats(mats, X, ("a", "b"), (1.0, 1.0), (1.0, 1.0))
        assert stats.rank_min == 2 and stats.holds is holds
        ref = np.linalg.svd(mats, compute_uv=False)[:, -1].min()
        assert abs(stats.sigma_min_equilibrated - ref) <= 1e-12 * ref
        x = ca.SX.sym("x", 2)
        point = check_point(ca.Function("F", [x], [ca.DM(np.diag([1.0, small]))]), "p", "F",
                            np.zeros(2), ("a", "b"), np.ones(2), np.ones(2))
        assert point.holds is holds and (small > SINGULAR_SIGMA) is holds
    scaled = _matrix_stats(np.stack([np.diag([1.0, 1e-5])]), X[:1], ("a", "b"), (1.0, 1.0),
                           (1.0, 2.0 ** -5))
    assert not scaled.holds       # the scales are applied: 1e-5 / 32 <= 1e-6


def test_envelope_demand_below_a_legacy_minimum_is_infeasible(capsys, tmp_path):
    """Legacy rotors 2..12 N: the hover trim (5.52 N each) is inside, but the shipped envelope
    file's f3 = 0.3 m g (not narrowed: a user envelope) needs 0.3 * 22.07 / 4 = 1.655 N of each:
    infeasible on the lower limit, the rotor and both numbers named."""
    path = _feasibility_platform(tmp_path, (2.0, 12.0))
    envelope = str(Envelope.default().source)
    code, out, _ = _run(capsys, str(path), "--envelope", envelope, "--samples", "100")
    line = [ln for ln in out.splitlines() if ln.startswith("feasibility:")][0]
    weight = load_problem(path).weight
    assert code == 1 and "hover trim" not in line
    assert (f"rotor_front_left: the envelope needs {0.3 * weight / 4:.4g} N, below its minimum "
            "2 N") in line
