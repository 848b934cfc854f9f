"""The certificate of the batch kernel's sigma_min path (``block_sigma_min`` in
ioext_pin.gamma.batch) in a slow numpy reference: its two bounds hold on adversarial spectra and
planes, the reference algorithm settles the lanes the kernel's comment claims, and the compiled
kernel agrees with the reference and with numpy's SVD on adversarial matrices."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from test_sigma_min import check

from ioext_pin.gamma import batch

CERT_TOL = 2e-12          # the kernel's CERT_TOL on mu_1
RND = 1e-14               # the kernel's rounding allowance of beta_2, beta_3 (tr T = 1)
NIT_MAX = 12
ROUNDING_ULPS = 4         # per dimension n: the rounding allowance of a computed bound,
                          # ulps of mu_1


def plane_bound(T: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Top Ritz value theta_1 of T (N, n, n) on the orthonormal planes Q (N, n, 2) and the
    smaller of the two bounds on |mu_1 - theta_1| (inf where neither applies): the plane's
    quadratic residual bound |R|_F^2 / (theta_2 - beta_3) and Kato-Temple for the Ritz vector,
    |R z|^2 / (theta_1 - beta_2)."""
    W = T @ Q
    H = np.swapaxes(Q, 1, 2) @ W
    H = 0.5 * (H + np.swapaxes(H, 1, 2))
    R = W - Q @ H
    G = np.swapaxes(R, 1, 2) @ R
    theta, Z = np.linalg.eigh(H)
    theta1, theta2, z = theta[:, 1], theta[:, 0], Z[:, :, 1]
    trace = np.trace(T, axis1=1, axis2=2)
    beta2 = trace - theta1 + RND
    beta3 = trace - np.trace(H, axis1=1, axis2=2) + RND
    with np.errstate(divide="ignore", invalid="ignore"):
        plane = np.where(theta2 > beta3, np.trace(G, axis1=1, axis2=2) / (theta2 - beta3), np.inf)
        rz = np.einsum("ni,nij,nj->n", z, G, z)
        vector = np.where(theta1 > beta2, rz / (theta1 - beta2), np.inf)
    return theta1, np.minimum(plane, vector)


def orthonormal_planes(W: np.ndarray) -> np.ndarray:
    """Gram-Schmidt of the column pairs W (N, n, 2), twice against the first (the kernel's
    orthonormal_pair)."""
    q1 = W[:, :, 0] / np.linalg.norm(W[:, :, 0], axis=1)[:, None]
    u = W[:, :, 1].copy()
    for _ in range(2):
        u -= np.sum(q1 * u, axis=1)[:, None] * q1
    norm = np.linalg.norm(u, axis=1)[:, None]
    q2 = np.divide(u, norm, out=np.zeros_like(u), where=norm > 0)
    return np.stack([q1, q2], axis=2)


def reference_sigma_min(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slow reference of the kernel's algorithm on finite matrices M (N, rows, cols): sigma_min
    where certified, the certified mask and the number of plane steps taken (QR by numpy; the
    kernel's own row and column order only changes the start)."""
    A = M if M.shape[1] >= M.shape[2] else np.swapaxes(M, 1, 2)
    R = np.linalg.qr(A, mode="r")
    X = np.linalg.inv(R)
    T, traces = X @ np.swapaxes(X, 1, 2), []                # S, unscaled

    def square(T: np.ndarray) -> np.ndarray:
        T = T @ T
        traces.append(np.trace(T, axis1=1, axis2=2))
        return T / traces[-1][:, None, None]

    T = square(T)
    d = np.diagonal(T, axis1=1, axis2=2)            # the start: T's column with the largest
    top = np.argmax(d, axis=1)                      # diagonal (the first of equal ones), T d^2
    V = np.stack([np.take_along_axis(T, top[:, None, None], axis=2)[:, :, 0],
                  np.einsum("nij,nj->ni", T, d * d)], axis=2)
    W = T @ V
    lam, done, steps = np.zeros(len(M)), np.zeros(len(M), bool), np.zeros(len(M), int)
    for step in range(1, NIT_MAX + 1):
        if step > 2 and step % 2:
            T = square(T)
        Q = orthonormal_planes(W)
        W = T @ Q
        theta1, bound = plane_bound(T, Q)
        new = ~done & (bound <= CERT_TOL * theta1)
        for tr in traces[::-1]:                              # mu_1 of T -> lambda_1 of S
            theta1 = np.sqrt(theta1 * tr)
        lam[new], steps[new] = theta1[new], step
        done |= new
    return np.where(done, 1.0 / np.sqrt(np.where(done, lam, 1.0)), np.nan), done, steps


def _spd(spectrum: list[float], rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """V diag(spectrum) V^T / sum(spectrum) with a random orthogonal V, and V."""
    V, _ = np.linalg.qr(rng.normal(size=(len(spectrum), len(spectrum))))
    d = np.asarray(spectrum) / np.sum(spectrum)
    return (V * d) @ V.T, V


SPECTRA = {                                       # mu_1 >= mu_2 >= ... (normalised to tr 1)
    "generic": [1.0, 0.6, 1e-3, 5e-4, 1e-4, 1e-6],
    "equal_top_two": [1.0, 1.0, 1e-3, 1e-4, 1e-5, 1e-6],
    "top_two_1e-9_apart": [1.0, 1.0 - 1e-9, 1e-3, 1e-4, 1e-5, 1e-6],
    "second_lost": [1.0, 1e-10, 1e-10, 1e-10, 1e-10, 1e-10],
    "second_and_third_equal": [1.0, 0.5, 0.5, 1e-3, 1e-4, 1e-5],
    "all_equal": [1.0] * 6,
    "flat_tail": [1.0, 0.9, 0.4, 0.4, 0.4, 0.4],
}


@pytest.mark.parametrize("name", SPECTRA)
@pytest.mark.parametrize("angle", [0.3, 1e-2, 1e-4, 1e-7, 0.0])
def test_the_bounds_hold_on_adversarial_spectra(name, angle):
    """|mu_1 - theta_1| <= bound for planes at a given distance from the top two eigenvectors
    (random tilts, 200 matrices per case); the certificate settles a plane that is exact up to
    rounding whenever either bound can apply (not for three or more equal top values, nor a
    flat tail, which the kernel leaves to the Jacobi SVD)."""
    rng = np.random.default_rng([list(SPECTRA).index(name), int(1e8 * angle)])
    pairs = [_spd(SPECTRA[name], rng) for _ in range(200)]
    T = np.stack([t for t, _ in pairs])
    top = np.stack([v[:, :2] for _, v in pairs])
    Q = orthonormal_planes(top + angle * rng.normal(size=top.shape))
    theta1, bound = plane_bound(T, Q)
    mu1 = np.linalg.eigvalsh(T)[:, -1]
    finite = np.isfinite(bound)
    # the bounds are exact-arithmetic ones: mu1 (LAPACK's eigvalsh, backward stable), theta1
    # and the residual in the bound each carry ~n ulps of |T|_2 = mu1 of rounding, which
    # differs between BLAS/LAPACK builds and instruction sets (seen: up to 6.4 ulps)
    rounding = ROUNDING_ULPS * T.shape[1] * np.finfo(float).eps * mu1
    assert np.all(np.abs(mu1 - theta1)[finite] <= bound[finite] * (1 + 1e-6) + rounding[finite])
    if angle == 0.0 and name not in ("all_equal", "flat_tail", "second_and_third_equal"):
        assert np.all(bound <= CERT_TOL * theta1)


def _scaled(diag: list[float], rng: np.random.Generator, shape: tuple[int, int] = (6, 6)
            ) -> np.ndarray:
    """U diag V^T of the given shape with random orthogonal U, V."""
    U, _ = np.linalg.qr(rng.normal(size=(shape[0], shape[0])))
    V, _ = np.linalg.qr(rng.normal(size=(shape[1], shape[1])))
    D = np.zeros(shape)
    D[np.arange(len(diag)), np.arange(len(diag))] = diag
    return U @ D @ V.T


ADVERSARIAL = {                                   # singular values, largest first
    "generic": [3.0, 1.2, 0.9, 0.5, 0.04, 0.03],
    "equal_smallest": [3.0, 1.2, 0.9, 0.5, 0.03, 0.03],
    "three_equal_smallest": [3.0, 1.2, 0.9, 0.03, 0.03, 0.03],
    "one_tiny": [3.0, 1.2, 0.9, 0.5, 0.4, 1e-5],
    "cond_1e5_pair": [1.0, 1.0, 1.0, 1.0, 1e-5, 1e-5],
    "spread_out": [1.5, 1.4, 1.3, 1.2, 1.1, 1.0],
}


@pytest.mark.parametrize("name", ADVERSARIAL)
def test_reference_algorithm_settles_what_the_kernel_claims(name):
    """The reference algorithm on constant matrices with adversarial singular values: every
    certified value is numpy's to 5e-13 beyond the rounding of the input (~eps cond); the pair
    cases and one tiny value are settled within three steps (the plane bound and Kato-Temple), a
    spread-out spectrum after further squarings; three equal smallest values are settled only
    where the rounding of the input has split them (else the kernel takes the Jacobi SVD)."""
    rng = np.random.default_rng(len(name))
    M = np.stack([_scaled(ADVERSARIAL[name], rng) for _ in range(64)])
    smin, done, steps = reference_sigma_min(M)
    s = np.linalg.svd(M, compute_uv=False)
    rtol = 5e-13 + 10 * np.finfo(float).eps * (s[:, 0] / s[:, -1]).max()
    np.testing.assert_allclose(smin[done], s[done, -1], rtol=rtol)
    if name == "three_equal_smallest":
        assert not done.all()
    elif name == "spread_out":
        assert done.all() and steps.min() > 2
    else:
        assert done.all() and steps.max() <= 3


def _constant_function(name: str, M: np.ndarray) -> ca.Function:
    """x -> (1 + x[1]) M[x[0]] for a stack M (K, r, c): one kernel serves K constant matrices
    (the zero matrix for any other x[0]); x[1] = NaN or inf makes the entries non-finite."""
    x = ca.SX.sym("x", 2)
    expr = ca.SX.zeros(M.shape[1], M.shape[2])
    for k in range(M.shape[0]):
        expr += ca.if_else(x[0] == k, 1.0, 0.0) * ca.DM(M[k])
    return ca.Function(name, [x], [(1 + x[1]) * expr])


@pytest.mark.parametrize("shape", [(6, 6), (7, 4), (4, 7)], ids=["square", "tall", "wide"])
def test_kernel_on_adversarial_matrices(shape):
    """The compiled sigma_min path on every adversarial case (and NaN/inf lanes, a zero column,
    exact singularity, the 1e-9 threshold from both sides), interleaved in the same blocks:
    numpy's values and singular verdicts, and the reference's values where it certifies."""
    rng = np.random.default_rng(17)
    n = min(shape)
    cases = [v[-n:] for v in ADVERSARIAL.values()]
    cases += [[1.0] * (n - 1) + [0.0], [1.0] * (n - 1) + [0.9e-9], [1.0] * (n - 1) + [1.1e-9]]
    M = np.stack([_scaled(c, rng, shape) for c in cases for _ in range(3)])
    if shape[0] >= shape[1]:
        M[0, :, 1] = 0.0                                       # a zero column: singular
    else:
        M[0, 1, :] = 0.0                                       # a zero row: singular
    kernel = batch.batch_kernel(_constant_function(f"adversarial_{shape[0]}x{shape[1]}", M))
    X = np.zeros((2 * len(M) + 3, 2))
    X[:, 0] = np.arange(len(X)) % len(M)                       # each matrix in two blocks
    X[-3:] = [[1.0, np.nan], [2.0, np.inf], [len(M) + 1.0, 0.0]]    # undefined x 2, M = 0
    check(kernel, X, rtol=2e-7)            # numpy: ~eps cond relative at the threshold (1e9)
    smin, flag = kernel.sigma_min(X)
    s = np.linalg.svd(np.nan_to_num(kernel.evaluate(X)), compute_uv=False)
    regular = (flag == 0) & (s[:, -1] > 1e-6 * s[:, 0])
    np.testing.assert_allclose(smin[regular], s[regular, -1], rtol=1e-10)
    ref_min, done, _ = reference_sigma_min(kernel.evaluate(X[regular]))
    np.testing.assert_allclose(smin[regular][done], ref_min[done], rtol=1e-10)
    assert flag[0] == 1 and np.isnan(flag[-3:-1]).all() and flag[-1] == 1


def test_quad_io_lanes_are_settled_by_the_plane_within_three_steps():
    """Quad-IO's Γ on envelope states: the reference algorithm settles every state within three
    steps (most after the first), as the kernel's comment states, and agrees with numpy."""
    quadrotor = pytest.importorskip("ioext_pin.platforms.quadrotor")
    problem = quadrotor.load_problem()
    kernel = batch.batch_kernel(problem.Gamma_fn)
    X = problem.default_envelope.sample(problem, 4000, 3)
    G = kernel.evaluate(X)
    smin, done, steps = reference_sigma_min(G)
    assert done.all() and steps.max() <= 3 and (steps == 1).mean() > 0.9
    np.testing.assert_allclose(smin, np.linalg.svd(G, compute_uv=False)[:, -1], rtol=5e-13)
    np.testing.assert_allclose(kernel.sigma_min(X)[0], smin, rtol=1e-12)


@pytest.mark.parametrize("columns", [1, 2])
def test_one_and_two_columns(columns):
    """A plane in a space of one or two dimensions (NK = 1: no second direction; NK = 2: the plane
    is the whole space): numpy's values and verdicts, the zero matrix singular."""
    x = ca.SX.sym("x", 2)
    first = ca.vertcat(x[0], ca.sin(x[1]), 2.0 * x[0] * x[1])
    M = first if columns == 1 else ca.horzcat(first, ca.vertcat(1.0, x[1], ca.cos(x[0])))
    kernel = batch.batch_kernel(ca.Function(f"columns_{columns}", [x], [M]))
    X = np.random.default_rng(columns).uniform(-1.0, 1.0, (37, 2))
    X[3] = 0.0
    check(kernel, X)
    if columns == 1:
        assert kernel.sigma_min(X)[1][3] == 1
