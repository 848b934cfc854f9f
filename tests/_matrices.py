"""Test matrix functions and states for the compiled-code tests (codegen and batch kernels)."""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
import pytest

#: the suite's compile cache, before a module's private one replaces it
SHARED_CACHE = os.environ.get("IOEXT_CACHE")


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    """A private compile cache for the module's test matrices (each built once, cache tests
    isolated from the suite's cache)."""
    mp = pytest.MonkeyPatch()
    path = tmp_path_factory.mktemp("ioext-cache")
    mp.setenv("IOEXT_CACHE", str(path))
    yield path
    mp.undo()


@pytest.fixture
def shared_cache(monkeypatch):
    """The suite's own compile cache again, for the kernels of the bundled platforms: the same
    kernels the command tests build, so built once per suite (and not again when warm)."""
    if SHARED_CACHE is None:
        monkeypatch.delenv("IOEXT_CACHE")
    else:
        monkeypatch.setenv("IOEXT_CACHE", SHARED_CACHE)


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    """An empty compile cache of the test's own (and no private fallback cache left over)."""
    from ioext_pin import codegen

    folder = tmp_path / "cache"
    monkeypatch.setenv("IOEXT_CACHE", str(folder))
    monkeypatch.setattr(codegen, "_private_cache", None)
    return folder


def matrix_function(name: str = "M") -> ca.Function:
    """A 6x6 matrix of 18 inputs using every kind of operation the engine's Gamma uses."""
    x = ca.SX.sym("x", 18)
    rng = np.random.default_rng(3)
    B = ca.DM(rng.normal(size=(6, 6)))
    c, s = ca.cos(x[6]), ca.sin(x[7])
    rows = [ca.horzcat(c, s * x[0], x[1] / (1.5 + ca.sin(x[2])), ca.exp(0.1 * x[3]),
                       ca.sqrt(1 + x[4] ** 2), ca.tan(0.5 * x[8]))]
    for i in range(1, 6):
        rows.append(ca.horzcat(*[x[(i + j) % 18] * B[i, j] + (c if j == i else 0)
                                 for j in range(6)]))
    M = ca.vertcat(*rows)
    M[5, 5] = 0                                   # a structural zero
    return ca.Function(name, [x], [M], ["x"], ["M"])


def small_function(name: str) -> ca.Function:
    """A 3x3 matrix of the same 18 inputs with one structural zero: the cheap kernel (its linear
    algebra compiles in a third of the 6x6 one's time) of the tests of cache behaviour."""
    x = ca.SX.sym("x", 18)
    M = ca.vertcat(ca.horzcat(2.0 + ca.sin(x[0]), x[1], x[2] * x[3]),
                   ca.horzcat(x[4], 2.0 + ca.cos(x[5]), 0),
                   ca.horzcat(ca.exp(0.1 * x[6]), x[7] / (1.5 + ca.sin(x[8])), 2.0 + x[9] ** 2))
    return ca.Function(name, [x], [M], ["x"], ["M"])


def states(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 18))


def vm_matrices(fn: ca.Function, X: np.ndarray) -> np.ndarray:
    return np.stack([np.array(ca.densify(fn(x))) for x in X])
