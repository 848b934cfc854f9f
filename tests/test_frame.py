"""The body-frame rewriting of the proof (ioext_pin.engine.symbolic, ioext_pin.engine.frame):
exact identities reduce to zero and nothing else does, the rewritten matrices have Γ's and A's
singular values (numpy's SVD of the engine's own Γ), the states they no longer depend on are
the yaw (and for the velocity rows roll and pitch), the interval enclosure of a rewritten
matrix contains the original matrix, a rotation that is not orthogonal is refused, and the
proof on the rewriting is below numpy's minimum of the real Γ."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from ioext_pin.engine.certify import certify
from ioext_pin.engine.envelope import Envelope
from ioext_pin.engine.frame import kappa, reduce_frame
from ioext_pin.engine.interval import IntervalProgram
from ioext_pin.engine.operating import hover_state
from ioext_pin.engine.proof import ProofBudget, _polish, depends_on, point_values
from ioext_pin.engine.symbolic import reduce_trig, to_casadi, to_sympy
from ioext_pin.platforms.model import bundled_platform
from ioext_pin.platforms.quadrotor import load_problem
from ioext_pin.platforms.rigid_body import rotation_rpy


@pytest.fixture(scope="module")
def quad():
    return load_problem(bundled_platform("quad_io"))


def _states(problem, n: int, seed: int) -> np.ndarray:
    lo, hi = problem.default_envelope.bounds(problem)
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, lo.size))


def test_exact_identities_reduce_to_zero_and_others_do_not():
    a, b = sp.symbols("a b")
    x = sp.symbols("x0:3")
    R = to_sympy(ca.Function("R", [v := ca.SX.sym("x", 3)], [rotation_rpy(v)]), x)
    assert all(reduce_trig(e) == 0 for e in R.T * R - sp.eye(3))
    assert reduce_trig(sp.tan(a) * sp.cos(a) - sp.sin(a)) == 0
    assert reduce_trig(sp.cos(a) ** 2 - sp.sin(a) ** 2) != 0        # cos 2a, not zero
    assert reduce_trig(sp.sin(a) * sp.cos(b) - sp.sin(b) * sp.cos(a)) != 0
    # a float constant is kept as the exact rational it stores
    f = ca.Function("f", [v], [0.1 * v[0]])
    assert to_sympy(f, x)[0, 0] == sp.Rational(0.1) * x[0] != sp.Rational(1, 10) * x[0]


def test_rewritten_constants_enclose_the_exact_values():
    x = sp.symbols("x0:2")
    third = sp.Rational(1, 3)
    rw = to_casadi(sp.Matrix([[third * x[0], sp.cos(x[1])]]), x, {}, "t")
    assert rw.k_lo.size == 1 and np.nextafter(rw.k_lo[0], 1.0) == rw.k_hi[0]
    from fractions import Fraction
    assert Fraction(rw.k_lo[0]) < Fraction(1, 3) < Fraction(rw.k_hi[0])
    prog = IntervalProgram(rw.fn, rw.constants)
    L, H = prog.evaluate(np.array([[3.0, 0.0]]), np.array([[3.0, 0.0]]))
    assert L[0, 0, 0] < 1.0 < H[0, 0, 0]


def test_body_frame_matrices_have_the_engines_singular_values(quad):
    fr = reduce_frame(quad)
    assert fr is not None and fr.rows == (0, 1, 2)
    X = _states(quad, 5000, seed=3)
    for fn, body in ((quad.Gamma_fn, fr.gamma), (quad.internal_A_fn, fr.internal)):
        s = np.linalg.svd(point_values(fn, X), compute_uv=False)
        sb = np.linalg.svd(point_values(body.point, X), compute_uv=False)
        assert np.max(np.abs(s - sb) / s[:, :1]) < 1e-10   # two float paths, one function
    names = {f: [quad.state_names[i] for i in depends_on(f)] for f in
             (quad.Gamma_fn, fr.gamma.fn, fr.internal.fn)}
    assert "psi" in names[quad.Gamma_fn]
    assert names[fr.gamma.fn] == ["phi", "theta", "f3", "f1", "f2"]
    assert names[fr.internal.fn] == ["phi", "theta", "f3"]
    assert fr.gamma.fn.n_instructions() < quad.Gamma_fn.n_instructions() / 5


def test_interval_enclosure_of_the_rewriting_contains_the_real_gamma(quad):
    fr = reduce_frame(quad)
    prog = IntervalProgram(fr.gamma.fn, fr.gamma.constants)
    rng = np.random.default_rng(4)
    lo, hi = quad.default_envelope.bounds(quad)
    for _ in range(20):
        a = lo + (hi - lo) * rng.random(lo.size)
        b = np.minimum(a + 0.05 * (hi - lo) * rng.random(lo.size), hi)
        L, H = prog.evaluate(a[None], b[None])
        X = a + (b - a) * rng.random((500, lo.size))
        R = point_values(ca.Function("R", [quad.system.x], [rotation_rpy(quad.system.x[6:9])]), X)
        G = point_values(quad.Gamma_fn, X)
        body = G.copy()                       # R^T Γ blockdiag(R, 1, I): the body frame
        body[:, :3] = np.einsum("nji,njk->nik", R, G[:, :3])
        body[:, :, :3] = np.einsum("nij,njk->nik", body[:, :, :3], R)
        tol = 1e-12 * np.abs(G).max()
        assert np.all(body >= L[0] - tol) and np.all(body <= H[0] + tol)


def test_a_rotation_that_is_not_orthogonal_is_refused(quad):
    twice = load_problem(bundled_platform("quad_io"))
    twice.frame_rotation = ((0, 1, 2), 2 * rotation_rpy(twice.system.x[6:9]))
    assert reduce_frame(twice) is None
    none = load_problem(bundled_platform("quad_io"))
    none.frame_rotation = None
    assert reduce_frame(none) is None


def _quarter_turn(x: ca.SX) -> ca.SX:
    return ca.SX(ca.DM([[0, -1, 0], [1, 0, 0], [0, 0, 1]]))


def _roll_by_yaw(x: ca.SX) -> ca.SX:
    return rotation_rpy(ca.vertcat(x[8], 0, 0))


@pytest.mark.parametrize("wrong", [_quarter_turn, _roll_by_yaw], ids=["quarter-turn", "R_x(psi)"])
def test_an_orthogonal_rotation_that_is_not_the_platforms_is_exact_but_useless(wrong):
    """An orthogonal matrix that is not the platform's rotation (constant, or depending on the
    state) is still exact: yaw stays in the graph, and the singular values are still Γ's."""
    other = load_problem(bundled_platform("quad_io"))
    other.frame_rotation = ((0, 1, 2), wrong(other.system.x))
    fr = reduce_frame(other)
    assert fr is not None and "psi" in [other.state_names[i] for i in depends_on(fr.gamma.fn)]
    X = _states(other, 500, seed=5)
    s = np.linalg.svd(point_values(other.Gamma_fn, X), compute_uv=False)
    sb = np.linalg.svd(point_values(fr.gamma.point, X), compute_uv=False)
    assert np.max(np.abs(s - sb) / s[:, :1]) < 1e-6    # longer expressions: more rounding


def test_kappa_is_the_scale_ratio_of_the_rotated_rows():
    assert kappa(np.array([0.25, 0.125, 0.125, 1.0]), (0, 1, 2)) == 0.5
    assert kappa(np.array([0.25, 0.125]), ()) == 1.0


def _numpy_minimum(mc, fn, lo: np.ndarray, hi: np.ndarray, seed: int) -> float:
    """The equilibrated sigma_min of the engine's own matrix (numpy's SVD, the certificate's
    scales) minimised over 10^5 random states and L-BFGS-B from the five smallest: an upper
    bound of its true minimum over the box."""
    r, c = np.array(mc.row_scale), np.array(mc.col_scale)

    def smin(X: np.ndarray) -> np.ndarray:
        mats = r[None, :, None] * point_values(fn, X) * c[None, None, :]
        return np.linalg.svd(mats, compute_uv=False)[:, -1]

    X = lo + (hi - lo) * np.random.default_rng(seed).random((100_000, lo.size))
    vals = smin(X)
    _, polished = _polish(smin, X[np.argsort(vals)[:5]], lo, hi)
    return min(float(vals.min()), polished)


def test_proof_on_the_rewriting_is_below_numpys_minimum_of_the_real_gamma(quad):
    lo, hi = quad.default_envelope.bounds(quad)
    x0, half = hover_state(quad), 0.1 * (hi - lo)
    a, b = np.maximum(lo, x0 - half), np.minimum(hi, x0 + half)
    env = Envelope.from_mapping({"state": {n: [float(p), float(q)] for n, p, q in
                                           zip(quad.state_names, a, b)}}, "around hover")
    cert = certify(quad, env, budget=ProofBudget(seconds=60.0))
    assert cert.status == "proven"
    for mc, fn in ((cert.gamma, quad.Gamma_fn), (cert.internal, quad.internal_A_fn)):
        assert "body-frame" in mc.proof.message
        assert 1e-6 < mc.proof.bound <= _numpy_minimum(mc, fn, a, b, seed=6)


def _with_aux_limits(folder, limit: float):
    """The bundled Quad-IO with both auxiliary rotors limited to +-limit (N): the default
    envelope's f1, f2 ranges follow."""
    import re

    from _platform_files import bundled_text
    text = bundled_text()
    aux = text.index("[[auxiliary_rotors]]")
    head, tail = text[:aux], text[aux:]
    tail, n_min = re.subn(r"thrust_min = -?[0-9.]+", f"thrust_min = {-limit}", tail)
    tail, n_max = re.subn(r"thrust_max = -?[0-9.]+", f"thrust_max = {limit}", tail)
    assert n_min == n_max == 2
    path = folder / f"quad_io_aux{limit:g}.toml"
    path.write_text(head + tail)
    return path


@pytest.mark.slow
@pytest.mark.parametrize("limit", [None, 8.0, 24.0])
def test_default_envelope_is_proven_below_numpys_minimum_for_any_aux_limits(limit, tmp_path):
    problem = load_problem(bundled_platform("quad_io") if limit is None
                           else _with_aux_limits(tmp_path, limit))
    env = problem.default_envelope
    lo, hi = env.bounds(problem)
    if limit is not None:
        assert hi[problem.state_names.index("f1")] == limit
    cert = certify(problem, env, budget=ProofBudget(seconds=120.0))
    assert cert.status == "proven"
    for mc, fn in ((cert.gamma, problem.Gamma_fn), (cert.internal, problem.internal_A_fn)):
        assert "psi" not in mc.proof.depends_on and mc.proof.tight
        true_min = _numpy_minimum(mc, fn, lo, hi, seed=8)
        assert 1e-6 < mc.proof.bound <= true_min <= mc.proof.factor * mc.proof.bound


def test_shared_scales_make_the_equilibrated_sigma_independent_of_yaw(quad):
    cert = certify(quad, quad.default_envelope, prove=False)
    r, c = np.array(cert.gamma.row_scale), np.array(cert.gamma.col_scale)
    assert len(set(r[:3])) == 1 and len(set(c[:3])) == 1
    X = _states(quad, 200, seed=9)
    base = np.linalg.svd(r[None, :, None] * point_values(quad.Gamma_fn, X) * c[None, None, :],
                         compute_uv=False)
    for psi in (-3.0, 0.7, 2.5):
        Y = X.copy()
        Y[:, quad.state_names.index("psi")] = psi
        turned = np.linalg.svd(r[None, :, None] * point_values(quad.Gamma_fn, Y)
                               * c[None, None, :], compute_uv=False)
        assert np.max(np.abs(turned - base) / base[:, :1]) < 1e-10
