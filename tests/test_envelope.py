"""Envelope files: units, validation, seeded sampling."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from ioext_pin.engine.envelope import Envelope
from ioext_pin.errors import ConfigError

PROB = SimpleNamespace(state_names=("a", "phi", "f"), ignored_state_names=("gone",), weight=20.0)


def _env(**state):
    return Envelope.from_mapping({"state": state}, "test.toml")


def test_units_and_fixed_state():
    env = _env(a=[1.0, 1.0], phi={"range": [-30, 60], "unit": "deg"},
               f={"range": [0.5, 2], "unit": "weight"}, gone=[0, 1])
    lo, hi = env.bounds(PROB)
    np.testing.assert_allclose(lo, [1.0, -math.pi / 6, 10.0])
    np.testing.assert_allclose(hi, [1.0, math.pi / 3, 40.0])
    X = env.sample(PROB, 500, seed=3)
    assert X.shape == (500, 3) and np.all(X[:, 0] == 1.0)
    assert np.all((X >= lo) & (X <= hi))
    np.testing.assert_array_equal(X, env.sample(PROB, 500, seed=3))
    assert not np.array_equal(X, env.sample(PROB, 500, seed=4))
    assert env.to_dict(PROB)["state"]["f"] == [10.0, 40.0]


@pytest.mark.parametrize("state, message", [
    ({"a": [0, 1], "phi": [0, 1]}, "no range for state(s) f"),
    ({"a": [0, 1], "phi": [0, 1], "f": [0, 1], "b": [0, 1]}, "unknown state name(s) b"),
    ({"a": [2, 1], "phi": [0, 1], "f": [0, 1]}, "lo > hi"),
    ({"a": [0, "x"], "phi": [0, 1], "f": [0, 1]}, "two numbers"),
    ({"a": {"range": [0, 1], "units": "deg"}, "phi": [0, 1], "f": [0, 1]}, "expected {"),
    ({"a": [0, float("inf")], "phi": [0, 1], "f": [0, 1]}, "finite"),
])
def test_invalid(state, message):
    with pytest.raises(ConfigError, match=None) as err:
        _env(**state).bounds(PROB)
    assert message in str(err.value) and str(err.value).startswith("test.toml")


def test_weight_unit_needs_weight_and_file_errors(tmp_path):
    env = _env(a=[0, 1], phi=[0, 1], f={"range": [0, 1], "unit": "weight"})
    with pytest.raises(ConfigError, match="needs a problem with a weight"):
        env.bounds(SimpleNamespace(**{**vars(PROB), "weight": None}))
    with pytest.raises(ConfigError, match="missing \\[state\\]"):
        Envelope.from_mapping({"name": "x"})
    bad = tmp_path / "bad.toml"
    bad.write_text("[state]\na = [0, 1")
    with pytest.raises(ConfigError, match="malformed TOML"):
        Envelope.load(bad)
    with pytest.raises(ConfigError, match="samples must be >= 1"):
        _env(a=[0, 1], phi=[0, 1], f=[0, 1]).sample(PROB, 0, seed=0)
