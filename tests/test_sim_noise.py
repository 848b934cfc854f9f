"""Actuation noise discretisations and reference perturbations."""

from __future__ import annotations

import numpy as np
import pytest

from ioext_pin.errors import ConfigError
from ioext_pin.sim.noise import ActuationNoise, ReferencePerturbation


def test_paper_recursion_is_what_is_sampled() -> None:
    """n_{k+1} = n_k + dt (-k n_k + mu_k) with n_0 = 0, replayed from the same draws."""
    noise, dt, steps = ActuationNoise(q=0.4, k=0.1), 1e-3, 500
    sampled = noise.sample(np.random.default_rng(7), steps, dt)
    mu = np.random.default_rng(7).normal(0.0, 0.4, size=(steps, 6))
    n = np.zeros(6)
    for k in range(steps):
        assert np.allclose(sampled[k], n, atol=1e-15)
        n = n + dt * (-0.1 * n + mu[k])


@pytest.mark.parametrize("kind", ["paper", "euler-maruyama", "exact"])
def test_stationary_statistics(kind: str) -> None:
    """Long-run variance and lag-1 correlation of each channel match the AR(1) theory."""
    noise, dt = ActuationNoise(q=0.4, k=5.0, discretisation=kind), 1e-2
    n = noise.sample(np.random.default_rng(0), 200_000, dt)[2000:]
    a, _ = noise.coefficients(dt)
    assert np.allclose(n.std(axis=0), noise.stationary_std(dt), rtol=0.05)
    lag1 = np.mean(n[1:] * n[:-1], axis=0) / n.var(axis=0)
    assert np.allclose(lag1, a, atol=0.01)
    assert np.all(np.abs(n.mean(axis=0)) < 0.1 * noise.stationary_std(dt))


def test_discretisations_differ_as_documented() -> None:
    dt = 1e-3
    paper = ActuationNoise(discretisation="paper").stationary_std(dt)
    em = ActuationNoise(discretisation="euler-maruyama").stationary_std(dt)
    exact = ActuationNoise(discretisation="exact").stationary_std(dt)
    assert paper == pytest.approx(0.4 * np.sqrt(dt / (0.2 - 0.01 * dt)))
    assert em == pytest.approx(exact, rel=1e-3)
    assert exact == pytest.approx(0.4 / np.sqrt(0.2), rel=1e-6)


def test_reference_perturbation_bounds() -> None:
    d = ReferencePerturbation(eps=0.001).sample(np.random.default_rng(1), 10_000, 15)
    assert d.shape == (10_000, 15)
    assert np.abs(d).max() <= 0.001
    assert d.std() == pytest.approx(0.001 / np.sqrt(3), rel=0.02)


@pytest.mark.parametrize("kwargs", [{"q": -1.0}, {"k": 0.0}, {"discretisation": "rk4"}])
def test_bad_noise_settings(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        ActuationNoise(**kwargs)


@pytest.mark.parametrize("steps", [0, 1, 2, 2049, 5000])
@pytest.mark.parametrize("kind", ["paper", "exact"])
def test_noise_is_filtered_normal_draws(steps: int, kind: str) -> None:
    """sample() == lfilter over rng.normal(0, q, (steps, channels)), the generator left where
    that draw leaves it; into ``out`` as well. Within one rounding per step carried by the
    filter (``1 / (1 - a)`` ulps of the largest value): scipy may be built with fused
    multiply-adds; without them (this CPU's wheels) the numbers are the same."""
    from scipy.signal import lfilter

    noise, dt = ActuationNoise(q=0.7, k=0.3, discretisation=kind), 1e-3
    rng, ref = np.random.default_rng(3), np.random.default_rng(3)
    out = np.full((steps, 6), np.nan)
    assert noise.sample(rng, steps, dt, out=out) is out
    mu = ref.normal(0.0, 0.7, size=(steps, 6))
    a, s = noise.coefficients(dt)
    expected = np.zeros((steps, 6))
    if steps > 1:
        expected[1:] = lfilter([s], [1.0, -a], mu[:-1], axis=0)
    assert_filtered(out, expected, a)
    assert rng.random() == ref.random()
    four = noise.sample(np.random.default_rng(3), steps, dt, channels=4)   # one auxiliary rotor
    mu4 = np.random.default_rng(3).normal(0.0, 0.7, size=(steps, 4))
    if steps > 1:
        assert_filtered(four[1:], lfilter([s], [1.0, -a], mu4[:-1], axis=0), a)


def assert_filtered(got: np.ndarray, expected: np.ndarray, a: float) -> None:
    """``got`` is ``expected`` (a first-order filter's output, pole ``a``) within one ulp per
    step carried by the filter: ``2 eps max|y| / (1 - a)``."""
    assert got.shape == expected.shape
    scale = float(np.abs(expected).max(initial=0.0))
    bound = 2.0 * np.finfo(float).eps * scale / (1.0 - a)
    assert float(np.abs(got - expected).max(initial=0.0)) <= bound


@pytest.mark.parametrize("steps", [0, 1, 3000])
def test_perturbation_is_uniform_draws(steps: int) -> None:
    rng, ref = np.random.default_rng(4), np.random.default_rng(4)
    out = ReferencePerturbation(eps=0.02).sample(rng, steps, 15, out=np.empty((steps, 15)))
    assert np.array_equal(out, ref.uniform(-0.02, 0.02, size=(steps, 15)))
    assert rng.random() == ref.random()


@pytest.mark.parametrize("out", [np.empty((10, 5)), np.empty((10, 6), dtype=np.float32),
                                 np.empty((6, 10)).T])
def test_bad_output_arrays(out: np.ndarray) -> None:
    with pytest.raises(ConfigError, match="out must be"):
        ActuationNoise().sample(np.random.default_rng(0), 10, 1e-3, out=out)


def test_noise_filtered_in_blocks_is_one_filter() -> None:
    """filter_rows over uneven blocks, the state carried, gives sample()'s numbers bit for bit
    (one code path: the same operations in the same order), so a run's noise does not depend
    on the simulator's block size."""
    noise, dt = ActuationNoise(q=0.4, k=0.2, discretisation="exact"), 1e-3
    whole = noise.sample(np.random.default_rng(5), 3001, dt)
    blocks = noise.draw(np.random.default_rng(5), 3001)
    state = np.zeros((1, 6))
    for start, stop in ((0, 1), (1, 1), (1, 1000), (1000, 2999), (2999, 3001)):
        noise.filter_rows(blocks, dt, start, stop, state)
    assert np.array_equal(blocks, whole)
    assert np.array_equal(state[0], noise.coefficients(dt)[0] * whole[-1])
