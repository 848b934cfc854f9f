"""The compiled first-order filter of the actuation noise against a loop over Python floats
(IEEE doubles, the recursion as written) and against ``scipy.signal.lfilter``."""

from __future__ import annotations

import numpy as np
import pytest

from ioext_pin.sim.noise_filter import FILTER_ROWS, first_order_filter


def reference(v: np.ndarray, a: float, z: np.ndarray) -> np.ndarray:
    """``y_k = z_k + v_k``, ``z_{k+1} = a y_k`` channel by channel, one Python float at a time."""
    columns = v.T.tolist()
    for column, y in zip(columns, z.tolist()):
        for k, value in enumerate(column):
            y += value
            column[k] = y
            y *= a
    return np.array(columns, dtype=float).reshape(v.shape[::-1]).T


def close(got: np.ndarray, expected: np.ndarray, a: float) -> bool:
    """Within one rounding per step carried by the filter: ``2 eps max|y| / (1 - a)``."""
    scale = float(np.abs(expected).max(initial=0.0))
    bound = 2.0 * float(np.finfo(float).eps) * scale / (1.0 - a)
    return got.shape == expected.shape and float(np.abs(got - expected).max(initial=0.0)) <= bound


@pytest.mark.parametrize("rows", [0, 1, FILTER_ROWS - 1, FILTER_ROWS, FILTER_ROWS + 1,
                                  3 * FILTER_ROWS + 17])
@pytest.mark.parametrize("channels", [4, 6])
def test_filter_is_the_recursion(rows: int, channels: int) -> None:
    rng = np.random.default_rng(rows + channels)
    v, z, a = rng.normal(0.0, 1e-3, (rows, channels)), rng.normal(0.0, 0.1, channels), 0.9999
    got = first_order_filter(v, a, z)
    assert got.shape == (rows, channels)
    assert close(got, reference(v, a, z), a)
    if rows:                     # a decaying state shows through the first rows
        assert got[0].tolist() == pytest.approx((z + v[0]).tolist(), rel=1e-15)


def test_filter_matches_lfilter_with_its_state() -> None:
    from scipy.signal import lfilter

    rng = np.random.default_rng(7)
    x, z = rng.standard_normal((5003, 6)), rng.normal(0.0, 1e-3, (1, 6))
    a, s = 1.0 - 0.3e-3, 1e-3
    expected, state = lfilter([s], [1.0, -a], x, axis=0, zi=z)
    got = first_order_filter(x * s, a, z[0])
    assert close(got, expected, a)
    assert close(a * got[-1:], state, a)


def test_filter_in_pieces_is_one_filter() -> None:
    """Blocks in order, the state ``a y[-1]`` carried, give one call's numbers bit for bit (one
    code path); the input is not written."""
    rng = np.random.default_rng(8)
    v, a = rng.standard_normal((2 * FILTER_ROWS + 5, 6)), 0.999
    keep = v.copy()
    whole = first_order_filter(v, a, np.zeros(6))
    assert np.array_equal(v, keep)
    state, parts = np.zeros(6), []
    for start, stop in ((0, 3), (3, FILTER_ROWS + 9), (FILTER_ROWS + 9, len(v))):
        parts.append(first_order_filter(v[start:stop], a, state))
        state = a * parts[-1][-1]
    assert np.array_equal(np.concatenate(parts), whole)


def test_folds_bring_their_noise_filter() -> None:
    """Building a simulator's folds loads its plant's noise filter too (compiled alongside them:
    a Monte-Carlo parent has it before its workers fork)."""
    from ioext_pin.sim import noise_filter
    from ioext_pin.sim.scenario import load_scenario
    from ioext_pin.sim.simulation import prepare_simulators

    noise_filter._COMPILED.clear()
    assert noise_filter.missing_filters([6]) == [6]
    prepare_simulators([(load_scenario("scenario1", ["duration=0.1"]), "quad-io")])
    assert noise_filter.missing_filters([6, 6]) == []
