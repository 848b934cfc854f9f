"""A platform whose Γ is singular on a thin slab inside its envelope (issue 22): 10^4 random
samples miss it, the proof (``ioext check``'s default) finds it.

``tests/data/quad_io_single_yawed.toml``: Quad-IO single with its auxiliary rotor yawed 45°
towards body +y, ``a = (cos α, sin α, 0)``, α = 45°, and the auxiliary output φ (the issue's
x-rotor design ``[v, psi, phi]``, tilted). The closed form of det Γ: Γ = [M1 A^-1, M2]
(:mod:`ioext_pin.engine.theorem`), so det Γ = det M / det A, and A is proven nonsingular on the
envelope. In the open loop (inputs ``d2f3``, τ, ``d2f1``; body force F = f3 e3 + f1 a) the
velocity rows of M are ``R [e3, -[F]x J^-1, a] / m`` (from ``m v''' = R (ω' x F + F'' + ...)``)
and the ψ and φ rows are ``[0, E J^-1, 0]``, E the ψ and φ rows of the Euler-rate map. A null
vector needs ``J^-1 τ`` in ker E = span(k), k = (0, cos φ, -sin φ) (the body axis of a pure θ
rate), and then e3, a and k x F coplanar:

    det M ∝ det[e3, a, k x F] = -(f1 sin φ + f3 sin α cos φ).

So Γ is singular exactly on the surface ``g = f1 sin φ + f3 sin α cos φ = 0``. At the hover trim
(φ = 0, f1 = 0) g = f3 sin α > 0. Inside the envelope (|φ| ≤ 60°, f3 ≥ 0.3 m g = 5.3 N,
|f1| ≤ 6 N) the surface needs ``|tan φ| = f3 sin α / |f1| ≥ 0.62``: it cuts a corner (large |φ|,
low f3, |f1| near its limit, about 0.8 % of the box on its far side).

Why thin: σ_min grows linearly with the distance from a smooth surface, so the states with
equilibrated σ_min ≤ 1e-6 (the singularity threshold) form a slab of width ~1e-6 around it.
Sampled, the share of states with σ_min ≤ t is about 0.2 t near 0 (1.9e-4 at t = 1e-3), i.e.
about 2e-7 at the threshold: 10^4 samples land in the slab with a probability of about 0.2 %.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ioext_pin.cli import main
from ioext_pin.platforms.quadrotor import load_problem

PLATFORM = Path(__file__).parent / "data" / "quad_io_single_yawed.toml"
SIN_ALPHA = math.sin(math.radians(45.0))


@pytest.fixture(scope="module")
def problem():
    return load_problem(PLATFORM)


def _g(problem, X: np.ndarray) -> np.ndarray:
    """The closed form's factor ``f1 sin φ + f3 sin α cos φ`` at the rows of ``X``."""
    col = {n: X[..., i] for i, n in enumerate(problem.state_names)}
    return col["f1"] * np.sin(col["phi"]) + col["f3"] * SIN_ALPHA * np.cos(col["phi"])


def test_the_closed_form_singular_set_crosses_the_envelope_not_the_hover(problem):
    """det Γ has the sign of g at every sampled state (both signs occur: the surface g = 0 is
    inside the box), and g > 0 at the hover trim."""
    lo, hi = problem.default_envelope.bounds(problem)
    X = lo + (hi - lo) * np.random.default_rng(7).random((20_000, lo.size))
    det = np.linalg.det(np.stack([problem.Gamma(x) for x in X[:4000]]))
    g = _g(problem, X[:4000])
    assert np.all(np.sign(det) == np.sign(g))
    share = float(np.mean(_g(problem, X) < 0))
    assert 0.001 < share < 0.02                                  # a corner of the envelope
    names = problem.state_names
    hover = np.zeros(len(names))
    hover[names.index("f3")] = 17.66
    assert _g(problem, hover) == pytest.approx(17.66 * SIN_ALPHA)


def test_samples_miss_the_slab_and_the_proof_finds_it(problem, capsys):
    assert main(["check", str(PLATFORM), "--no-prove", "--samples", "10000", "--json"]) == 1
    sampled = json.loads(capsys.readouterr().out)
    c2 = sampled["condition2"]
    assert sampled["verdict"] == "undecided" and sampled["samples"] == 10_000
    assert c2["operating_points"][0]["status"] == "nonsingular"          # the hover trim
    threshold = c2["equilibration"]["singular_sigma"]
    assert c2["sigma_min_equilibrated"] > threshold                      # no sample in the slab

    assert main(["check", str(PLATFORM), "--budget", "60", "--json"]) == 1
    proved = json.loads(capsys.readouterr().out)
    c2 = proved["condition2"]
    assert proved["verdict"] == "violated" and c2["status"] == "violated"
    state = c2["proof"]["counterexample"]["state"]
    x = np.array([state[n] for n in problem.state_names])
    lo, hi = problem.default_envelope.bounds(problem)
    assert np.all(lo <= x) and np.all(x <= hi)                           # inside the envelope
    # independently: numpy's SVD of Γ there, with the check's equilibration and without
    G = problem.Gamma(x)
    rows, cols = (np.array(c2["equilibration"][k]) for k in ("row_scale", "col_scale"))
    assert np.linalg.svd(rows[:, None] * G * cols[None, :], compute_uv=False)[-1] <= threshold
    s = np.linalg.svd(G, compute_uv=False)
    assert s[-1] <= 1e-9 * s[0]
    # on the closed form's surface, away from the hover trim
    assert abs(_g(problem, x)) <= 1e-6 * (abs(state["f1"]) + state["f3"])
    assert abs(state["phi"]) > 0.5 and abs(state["f1"]) > 1.0
