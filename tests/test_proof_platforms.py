"""The proof on every kind of platform (issue 22 item 5): one auxiliary rotor (k = 1, Γ 5x5),
six legacy rotors, three auxiliary rotors for two auxiliary outputs (a wide 6x7 Γ: full row
rank, its p-th singular value, the right inverse), a tool-tip output -- the last two written
here, not bundled. Each is proven over a small envelope around its hover trim, and each bound
is checked against numpy's SVD of the same (equilibrated) matrix at random and locally
minimised states of that envelope; ``ioext check --prove`` says the same on the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _platform_files import bundled_text, rotor_table
from scipy.optimize import minimize

from ioext_pin.cli import main
from ioext_pin.engine.certify import certify
from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.operating import SINGULAR_SIGMA, hover_state
from ioext_pin.engine.proof import ProofBudget, point_values
from ioext_pin.platforms.model import bundled_platform
from ioext_pin.platforms.quadrotor import load_problem

BASE = bundled_text()
LEGACY_ONLY = BASE.replace(BASE[BASE.index("[[auxiliary_rotors]]"):BASE.index("[mount_study]")],
                           "")
WIDE = (LEGACY_ONLY + rotor_table("auxiliary", "aux_x", frame="aux_x", limits=(-8, 8))
        + rotor_table("auxiliary", "aux_y", frame="aux_y", limits=(-4, 4))
        + rotor_table("auxiliary", "aux_tilted", parent="base_link", xyz=(0.05, -0.1, 0.1),
                      axis=(1, 1, 0.3), limits=(-2, 2))
        + '\n[outputs]\nauxiliary = ["phi", "theta"]\nallocation = "min_norm"\n')
TIP = bundled_text(urdf="quad_io_tool.urdf") + (
    '\n[tool]\ntip_frame = "tool_tip"\n\n[outputs]\nauxiliary = ["tip_pz", "theta"]\n')
#: half width of the small envelope, as a share of each default range
SHARE = 0.005


def _platform(case: str, folder: Path) -> Path:
    if case in ("wide", "tip"):
        path = folder / f"{case}.toml"
        path.write_text(WIDE if case == "wide" else TIP)
        return path
    return bundled_platform(case)


def _small_envelope(problem) -> Envelope:
    lo, hi = problem.default_envelope.bounds(problem)
    x0, half = hover_state(problem), SHARE * (hi - lo)
    a, b = np.maximum(lo, x0 - half), np.minimum(hi, x0 + half)
    return Envelope.from_mapping({"state": {n: [float(p), float(q)] for n, p, q in
                                            zip(problem.state_names, a, b)}}, "near hover")


def _sampled_minimum(fn, lo, hi, r, c, seed: int) -> float:
    """min of the equilibrated sigma_min (numpy SVD, p-th value) over 10^4 random states and
    Nelder-Mead from the three smallest: an upper bound of the true minimum."""
    def smin(X: np.ndarray) -> np.ndarray:
        mats = r[None, :, None] * point_values(fn, X) * c[None, None, :]
        return np.linalg.svd(mats, compute_uv=False)[:, -1]

    X = lo + (hi - lo) * np.random.default_rng(seed).random((10_000, lo.size))
    vals = smin(X)
    best = float(vals.min())
    for i in np.argsort(vals)[:3]:
        res = minimize(lambda v: float(smin(np.clip(v, lo, hi)[None])[0]), X[i],
                       method="Nelder-Mead", options={"maxiter": 200})
        best = min(best, float(smin(np.clip(res.x, lo, hi)[None])[0]))
    return best


@pytest.mark.parametrize("case, shape", [("quad_io_single", (5, 5)), ("hexa_io", (6, 6)),
                                         ("wide", (6, 7)), ("tip", (6, 6))])
def test_every_platform_is_proven_near_hover_below_numpys_minimum(case, shape, tmp_path):
    problem = load_problem(_platform(case, tmp_path))
    envelope = _small_envelope(problem)
    cert = certify(problem, envelope, budget=ProofBudget(seconds=120.0, max_boxes=20_000))
    assert cert.status == "proven"
    assert problem.Gamma(hover_state(problem)).shape == shape
    lo, hi = envelope.bounds(problem)
    for mc, fn in ((cert.gamma, problem.Gamma_fn), (cert.internal, problem.internal_A_fn)):
        assert mc.proof is not None and mc.proof.bound is not None
        r, c = np.array(mc.row_scale), np.array(mc.col_scale)
        true_min = _sampled_minimum(fn, lo, hi, r, c, seed=1)
        assert SINGULAR_SIGMA < mc.proof.bound <= true_min
        if mc.proof.tight:
            assert true_min <= mc.proof.factor * mc.proof.bound
        raw = np.linalg.svd(point_values(fn, lo + (hi - lo) * np.random.default_rng(2).random(
            (2000, lo.size))), compute_uv=False)[:, -1].min()
        assert mc.raw_bound is not None and mc.raw_bound <= raw


def test_check_prove_on_the_wide_platform_says_proven(tmp_path, capsys):
    platform = _platform("wide", tmp_path)
    problem = load_problem(platform)
    envelope = _small_envelope(problem)
    lo, hi = envelope.bounds(problem)
    path = tmp_path / "near_hover.toml"
    path.write_text('name = "near hover"\n[state]\n' + "".join(
        f"{n} = [{float(p)!r}, {float(q)!r}]\n" for n, p, q in zip(problem.state_names, lo, hi)))
    code = main(["check", str(platform), "--envelope", str(path), "--prove", "--samples", "100",
                 "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["verdict"] == "proven"
    assert data["condition2"]["status"] == "proven" and data["condition2"]["bound"] > 1e-6
    assert data["condition2"]["shape"] == [6, 7]
    code = main(["check", str(platform), "--envelope", str(path), "--prove", "--samples", "100"])
    out = capsys.readouterr().out
    assert code == 0 and "Gamma proven: sigma_min >= " in out and "verdict: proven" in out


def test_the_hovercraft_example_is_proven_with_constant_matrices():
    """analysis/custom_system.py's hovercraft with a lagged bow thruster: its internal A depends
    on no state (read from the graph), so its proof is one exact evaluation (it used to crash on
    the empty state set) within rounding of the sampled value; Γ's bound lies below the sampled
    check's equilibrated minimum and within the proof's stated factor 3 of it."""
    import importlib.util
    from pathlib import Path

    from ioext_pin.engine.proof import ProofBudget, depends_on
    from ioext_pin.engine.theorem import check

    path = Path(__file__).resolve().parents[1] / "analysis" / "custom_system.py"
    spec = importlib.util.spec_from_file_location("custom_system", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    problem = module.build_problem()
    assert len(depends_on(problem.internal_A_fn)) == 0
    proven = check(problem, module.ENVELOPE, prove=True, budget=ProofBudget(seconds=20))
    sampled = check(problem, module.ENVELOPE, samples=500, seed=1, prove=False)
    assert proven.status == "proven" and sampled.status == "undecided"       # a sample, not a proof
    for part, factor in (("condition2", 1 / 3), ("internal_A", 1 - 1e-9)):
        bound = proven.to_dict()[part]["bound"]
        smallest = sampled.to_dict()[part]["sigma_min_equilibrated"]
        assert smallest * factor <= bound <= smallest, part
